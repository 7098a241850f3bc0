"""The knee as python-control systems: a linearisation, a nonlinear I/O system, the PID.

Three adapters over pamsim's own compiled plant (:mod:`pamsim.plants.knee`) and
parameter sets, for classical control design with python-control [1]_:

- :func:`linearise`: a :class:`control.StateSpace` about a true rest state of the
  knee (valve closed, pressures that hold the joint, from
  :func:`pamsim.run.simulation.equilibrium_state`), from careful finite differences of
  the plant's right-hand side (:func:`pamsim.studies.analysis.linearise`, whose docstring
  says which states are left out and why, and what the Coulomb friction and the
  valve's closed centre do to a linear model).
- :func:`as_nlsys`: a :class:`control.NonlinearIOSystem` whose update function is the
  compiled right-hand side, which :func:`control.interconnect` can close with
  python-control's own (continuous-time) controllers and
  :func:`control.input_output_response` can simulate.
- :func:`pid_system`: the scenario's discrete PID as a linear discrete-time system at
  its sample period, equal sample for sample to :func:`pamsim.controllers.pid.pid_update`
  while its output stays inside the limits; :func:`closed_loop` closes it around the
  linearisation discretised with a zero-order hold, as pamsim's engine samples it
  (driving a pair of 3/3 valves mirrored, as pamsim's PID does).

Signal names and units (SI; a linear system's signals are deviations from the rest
state and command): inputs ``valve_command`` [-] (a 5/3 valve) or
``command_flexor``, ``command_extensor`` [-] (``valve.layout = "3/3-pair"``), then
``external_torque`` [N m] (on the joint, positive as theta grows, added to the
plant's ``joint.external_torque_Nm``); states ``theta`` [rad], ``omega`` [rad/s],
``p_flexor``, ``p_extensor`` [Pa, absolute], ``valve_opening`` [-] (and
``valve_opening_extensor`` for a pair; valves with an opening lag only) and, in the
nonlinear system, ``air_in_flexor``, ``air_in_extensor`` [kg]; outputs ``theta``,
``omega``, ``p_flexor``, ``p_extensor``, ``force_flexor``, ``force_extensor`` [N].
A valve with a dead band has no linearisation at its closed centre (its small-signal
gain is zero): :func:`linearise` refuses it, :func:`as_nlsys` models it.

References
----------
.. [1] S. Fuller, B. Greiner, J. Moore, R. Murray, R. van Paassen, R. Yorke, "The
   Python Control Systems Library (python-control)", IEEE Conference on Decision and
   Control, 2021.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:
    import control as ct
except ImportError as error:  # pragma: no cover - depends on the environment
    raise ImportError("pamsim.interop.control needs python-control: pip install -e "
                      "'.[control]' from a clone of pamsim (or pip install control)") from error

from pamsim.controllers.pid import PID, PIDParams
from pamsim.params import KneeParams, StartParams
from pamsim.plants.knee import (
    EXTERNAL_TORQUE,
    N_INPUTS,
    N_OUTPUTS,
    N_STATES,
    OUTPUT_NAMES,
    STATE_NAMES,
    STATE_UNITS,
    VALVE,
    VALVE_2,
    outputs_into,
    pack,
    rhs_into,
)
from pamsim.run.simulation import SimulationError, equilibrium_state
from pamsim.studies import analysis
from pamsim.studies.analysis import (
    EXTERNAL_TORQUE_INPUT,
    INPUT_UNITS,
    OUTPUT_UNITS,
    OUTPUTS,
    PAIR_COMMANDS,
    VALVE_COMMAND,
    Coulomb,
    ValveSides,
    input_names,
)

#: The PID's output: the 5/3 valve's command, or the pair's, mirrored (:func:`single_command`).
INPUT = VALVE_COMMAND
#: Unit of every signal name used by the systems of this module.
UNITS = {**dict(zip(STATE_NAMES, STATE_UNITS)), **dict(zip(OUTPUTS, OUTPUT_UNITS)),
         **INPUT_UNITS, "theta_ref": "rad", "pressure_torque": "N m"}


@dataclass(frozen=True)
class OperatingPoint:
    """A rest state of the knee: the point a linearisation is taken about.

    Attributes
    ----------
    plant : KneeParams
        The plant.
    angle : float
        Joint angle [rad].
    mean_gauge_pressure : float
        Mean gauge pressure of the two muscles (co-contraction) [Pa].
    state : ndarray, shape (8,)
        The full state of :mod:`pamsim.plants.knee` (SI), ``omega = 0``, valves closed.
    """

    plant: KneeParams
    angle: float
    mean_gauge_pressure: float
    state: np.ndarray

    @property
    def command(self) -> float:
        """Valve command at rest [-]: the closed centre."""
        return 0.0

    @property
    def input_names(self) -> tuple[str, ...]:
        """The plant's inputs: its valve command(s), then ``external_torque``."""
        return input_names(self.plant)

    def input_vector(self) -> np.ndarray:
        """Inputs at rest, over :attr:`input_names`: valves closed, no torque beyond the
        plant's own ``joint.external_torque_Nm`` (the input adds to it)."""
        return np.zeros(len(self.input_names))

    def state_vector(self, names) -> np.ndarray:
        """The rest state's values for the given state names, e.g. ``sys.state_labels``."""
        try:
            return np.array([self.state[STATE_NAMES.index(n)] for n in names])
        except ValueError:
            raise ValueError(f"unknown state name in {list(names)}; known: "
                             f"{', '.join(STATE_NAMES)}") from None


def _plant_of(system) -> KneeParams:
    if isinstance(system, KneeParams):
        return system
    plant = getattr(system, "plant", None)
    if isinstance(plant, KneeParams):
        return plant
    raise TypeError(f"expected a pamsim Scenario or KneeParams; got {type(system).__name__}")


def _controller_of(system) -> PIDParams:
    controller = getattr(system, "controller", None)
    if isinstance(controller, PIDParams):
        return controller
    if isinstance(system, PIDParams):
        return system
    if controller is not None:
        raise ValueError(f"the loop analysis is of the PID (controller kind 'pid'); this "
                         f"scenario's controller is {getattr(controller, 'kind', '?')!r} (the "
                         "plant alone: pamsim.interop.control.linearise)")
    raise TypeError(f"expected a pamsim Scenario or PIDParams; got {type(system).__name__}")


def operating_point(system, angle: float | None = None, *,
                    mean_gauge_pressure: float | None = None) -> OperatingPoint:
    """The rest state of a scenario's or a plant's knee at an angle.

    Parameters
    ----------
    system : Scenario or KneeParams
        A scenario (its plant, start angle and start pressure are the defaults) or a plant.
    angle : float or None
        Joint angle [rad]; None for the scenario's start angle (its ``start.angle_deg``,
        else the reference's first value), or 0 for a bare plant.
    mean_gauge_pressure : float or None
        Mean gauge pressure of the muscles [Pa]; None for the scenario's start pressure
        (half the supply's gauge pressure unless set).

    Raises
    ------
    ValueError
        If no pressures within [0, supply] hold the joint at rest there.
    """
    plant = _plant_of(system)
    start = getattr(system, "start", None) or StartParams()
    if angle is None:
        if isinstance(system, KneeParams):
            angle = 0.0
        elif start.angle_deg is not None:
            angle = math.radians(start.angle_deg)
        else:
            angle = float(system.reference.sample(np.zeros(1))[0])
    if mean_gauge_pressure is None:
        mean_gauge_pressure = start.mean_gauge_pressure(plant)
    angle, mean_gauge_pressure = float(angle), float(mean_gauge_pressure)
    state = equilibrium_state(plant, angle, mean_gauge_pressure)
    return OperatingPoint(plant, angle, mean_gauge_pressure, state)


def linearise(system, angle: float | None = None, *, mean_gauge_pressure: float | None = None,
              valve_side: ValveSides = "mean", coulomb: Coulomb = "rest",
              co_contraction: bool = True, name: str = "knee") -> ct.StateSpace:
    """The knee linearised about a rest state, as a named :class:`control.StateSpace`.

    Parameters
    ----------
    system : Scenario or KneeParams
        What to linearise; see :func:`operating_point` for ``angle`` [rad] and
        ``mean_gauge_pressure`` [Pa].
    valve_side : {"mean", "positive", "negative"} or a pair of them
        Slope of the valve's kink at the closed centre: the mean (describing-function
        gain of a small sinusoidal command, the default) or the one-sided slope of a
        small positive or negative command step; for a pair of 3/3 valves, one for
        both or ``(flexor's, extensor's)`` (the PID's mirrored step ``+u`` is
        ``("positive", "negative")``).
    coulomb : {"rest", "sliding"}
        ``"rest"`` keeps the smoothed Coulomb term's slope ``Cc / w`` (valid while the
        contraction rate stays well below ``w``); ``"sliding"`` drops it, the linear
        model of a joint in motion (see :mod:`pamsim.studies.analysis`).
    co_contraction : bool
        True (default): the pressure states as they are. False: the co-contraction
        (mean pressure) mode, which neither ``theta`` nor ``omega`` sees, removed
        exactly (:meth:`pamsim.studies.analysis.Linearisation.motion_model`): states ``theta,
        omega, pressure_torque[, valve_opening]`` (``pressure_torque`` [N m] is the
        torque of the pressure change), outputs ``theta, omega``, and one zero
        eigenvalue (the integrator from command to angle) instead of two. Use it for
        loop analysis: the transfer to the angle is the same, without a pole-zero
        pair at the origin that frequency-domain tools resolve poorly.
    name : str
        Name of the system in python-control.

    Returns
    -------
    control.StateSpace
        Continuous time; inputs ``valve_command`` (or ``command_flexor,
        command_extensor``) and ``external_torque``, states ``theta, omega, p_flexor,
        p_extensor[, valve openings]``, outputs ``theta, omega, p_flexor, p_extensor,
        force_flexor, force_extensor``, all deviations from the rest state (SI).
        The air-mass quadrature states and an ideal valve's unused openings are left
        out: integrators of flows that feed nothing back (zero eigenvalues).

    Raises
    ------
    ValueError
        If there is no rest state at the angle, or the valve has a dead band (no
        small-signal gain at its closed centre).
    """
    point = operating_point(system, angle, mean_gauge_pressure=mean_gauge_pressure)
    lin = analysis.linearise(point.plant, point.state, valve_side=valve_side, coulomb=coulomb)
    inputs = list(lin.input_names)
    if not co_contraction:
        a, b, c, names = lin.motion_model()
        return ct.ss(a, b, c, np.zeros((2, len(inputs))), states=list(names), inputs=inputs,
                     outputs=list(OUTPUTS[:2]), name=name)
    return ct.ss(lin.a, lin.b, lin.c, lin.d, states=list(lin.state_names), inputs=inputs,
                 outputs=list(OUTPUTS), name=name)


def single_command(plant_system: ct.StateSpace, *, name: str | None = None) -> ct.StateSpace:
    """A linearised pair of 3/3 valves driven as pamsim's PID drives it: ``(u, -u)``.

    The PID's one command ``u`` fills the flexor through its valve and empties the
    extensor through the other (``command_extensor = -command_flexor``, as
    :func:`pamsim.controllers.pid.update` writes it), which opens the paths a 5/3
    valve opens at ``u``. A system with a 5/3 valve is returned as it is.

    Parameters
    ----------
    plant_system : control.StateSpace
        From :func:`linearise` (continuous or discrete).
    name : str or None
        Name of the result; None for the system's own.

    Returns
    -------
    control.StateSpace
        The same states and outputs; inputs ``valve_command``, ``external_torque``.
        For a one-sided linearisation take ``valve_side=("positive", "negative")``
        (a step of ``+u``) or ``("negative", "positive")``.
    """
    inputs = list(plant_system.input_labels)
    if not set(PAIR_COMMANDS) <= set(inputs):
        return plant_system
    flexor, extensor = (inputs.index(n) for n in PAIR_COMMANDS)
    others = [k for k in range(len(inputs)) if k not in (flexor, extensor)]
    mix = np.zeros((len(inputs), 1 + len(others)))
    mix[flexor, 0], mix[extensor, 0] = 1.0, -1.0
    for column, k in enumerate(others, start=1):
        mix[k, column] = 1.0
    sys = plant_system
    return ct.ss(sys.A, sys.B @ mix, sys.C, sys.D @ mix, sys.dt, states=sys.state_labels,
                 inputs=[INPUT] + [inputs[k] for k in others], outputs=sys.output_labels,
                 name=name or sys.name)


def nlsys_state_names(plant: KneeParams) -> tuple[str, ...]:
    """States of :func:`as_nlsys`: the plant's, less the valve openings it holds at 0.

    An ideal valve has none (its opening is the command); a lagged 5/3 valve has
    ``valve_opening``, a lagged pair of 3/3 valves both openings.
    """
    unused = set()
    if not plant.valve.time_constant > 0.0:
        unused = {VALVE, VALVE_2}
    elif plant.valve.layout != "3/3-pair":
        unused = {VALVE_2}
    return tuple(n for k, n in enumerate(STATE_NAMES) if k not in unused)


def as_nlsys(system, *, name: str = "knee") -> ct.NonlinearIOSystem:
    """The nonlinear knee as a :class:`control.NonlinearIOSystem` (continuous time).

    The update function is pamsim's compiled right-hand side
    (:func:`pamsim.plants.knee.rhs_into`) on the plant's packed parameters, whose
    external torque is the plant's ``joint.external_torque_Nm`` plus the input
    ``external_torque``; the outputs are those of
    :func:`pamsim.plants.knee.outputs_into`. Signals are absolute (not deviations):
    start it from :meth:`OperatingPoint.state_vector` of :func:`operating_point`, with
    the inputs of :meth:`OperatingPoint.input_vector` to stay at rest.

    Parameters
    ----------
    system : Scenario or KneeParams
        The plant (a scenario's controller and reference are not part of it).
    name : str
        Name of the system in python-control.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``valve_command`` [-] (or ``command_flexor, command_extensor`` for a
        pair of 3/3 valves; saturated to [-1, 1] by the valve, through its dead band
        if it has one) and ``external_torque`` [N m]; states :func:`nlsys_state_names`;
        outputs ``theta, omega, p_flexor, p_extensor, force_flexor, force_extensor``.

    Notes
    -----
    A state where the right-hand side is not finite (a pressure at or below zero)
    raises :class:`~pamsim.run.simulation.SimulationError` naming the state, rather than
    letting NaN flow into the solver. The model's other validity limits (a pressure
    above supply, a stretched muscle) are checked by pamsim's own engines, not here:
    an ODE solver probes states it does not keep.
    """
    plant = _plant_of(system)
    p = pack(plant)
    torque = float(p[EXTERNAL_TORQUE])
    names = nlsys_state_names(plant)
    inputs = input_names(plant)
    n_cmd = len(inputs) - 1
    keep = np.array([STATE_NAMES.index(n) for n in names])
    full = np.zeros(N_STATES)
    command = np.zeros(N_INPUTS)
    dx = np.empty(N_STATES)
    y = np.empty(N_OUTPUTS)
    forces = [OUTPUT_NAMES.index("force_flexor"), OUTPUT_NAMES.index("force_extensor")]

    def expand(x, u):
        full[keep] = x
        u = np.ravel(u)
        command[:n_cmd] = u[:n_cmd]
        p[EXTERNAL_TORQUE] = torque + float(u[n_cmd])
        return full

    def update(t, x, u, params):
        rhs_into(float(t), expand(x, u), command, p, dx)
        if not np.all(np.isfinite(dx)):
            raise SimulationError("the right-hand side is not finite (a pressure at or below "
                                  "zero?)", float(t), dict(zip(names, np.ravel(x))))
        return dx[keep].copy()

    def output(t, x, u, params):
        state = expand(x, u)
        outputs_into(state, command, p, y)
        return np.concatenate([state[:4], y[forces]])

    return ct.nlsys(update, output, inputs=list(inputs), states=list(names),
                    outputs=list(OUTPUTS), name=name)


def pid_system(system, *, name: str = "pid") -> ct.StateSpace:
    """The discrete PID of :mod:`pamsim.controllers.pid` as a linear discrete-time system.

    At each sample ``k`` (period Ts), with ``a = Tf / (Tf + Ts)``, ``b = kd / (Tf + Ts)``
    and set-point weight c, the controller of ``pid_update`` is, with the states
    ``I_k`` (integral) and ``q_k = a D_{k-1} - b v_{k-1}`` (filtered derivative less its
    input)::

        u_k     = (kp + b c) r_k - (kp + b) y_k + I_k + q_k
        I_{k+1} = I_k + ki Ts (r_k - y_k)
        q_{k+1} = a q_k + (a - 1) b (c r_k - y_k)

    i.e. ``u = C_r(z) r - C_y(z) y`` with ``C_y(z) = kp + ki Ts / (z - 1) + b (z - 1) /
    (z - a)``, and ``C_r`` the same with ``c b`` in the derivative. It equals
    ``pid_update`` sample for sample while the output stays inside the limits (the
    saturation and the anti-windup are not linear and are left out).

    Parameters
    ----------
    system : Scenario or PIDParams
        The controller.
    name : str
        Name of the system.

    Returns
    -------
    control.StateSpace
        Discrete time (dt = the sample period [s]); inputs ``theta_ref``, ``theta``
        [rad]; states ``integral``, ``derivative``; output ``valve_command`` [-].
    """
    params = _controller_of(system)
    pid = PID(params)
    kp, ki, kd, tf = pid.packed_gains()[:4]
    c = params.derivative_setpoint_weight
    ts = pid.sample_period
    a, b = tf / (tf + ts), kd / (tf + ts)
    return ct.ss([[1.0, 0.0], [0.0, a]],
                 [[ki * ts, -ki * ts], [(a - 1.0) * b * c, -(a - 1.0) * b]],
                 [[1.0, 1.0]], [[kp + b * c, -(kp + b)]], dt=ts,
                 inputs=["theta_ref", "theta"], states=["integral", "derivative"],
                 outputs=[INPUT], name=name)


def closed_loop(plant_system: ct.StateSpace, controller: ct.StateSpace, *,
                external_torque: bool = False, name: str = "closed_loop") -> ct.StateSpace:
    """The PID closed around a linearised knee sampled with a zero-order hold.

    pamsim's engine samples the angle at each control instant, computes the command
    at once and holds it for one period: that is the zero-order-hold discretisation of
    the plant (:func:`control.c2d`, method ``"zoh"``) in feedback with the discrete PID,
    with no computation delay. A pair of 3/3 valves is driven mirrored, as the PID
    drives it (:func:`single_command`). A torque disturbance of the engine
    (``[disturbances.torque]``) is held between control instants too, so it enters
    through the same zero-order hold.

    Parameters
    ----------
    plant_system : control.StateSpace
        A continuous-time linearisation from :func:`linearise`.
    controller : control.StateSpace
        A discrete PID from :func:`pid_system`.
    external_torque : bool
        Also take the external torque [N m] as an input (after ``theta_ref``).

    Returns
    -------
    control.StateSpace
        Discrete time; input ``theta_ref`` [and ``external_torque``], outputs ``theta``
        and ``valve_command``.
    """
    sampled = ct.c2d(single_command(plant_system), controller.dt, method="zoh")
    inputs = ["theta_ref"] + ([EXTERNAL_TORQUE_INPUT] if external_torque else [])
    return ct.interconnect([sampled, controller], inplist=inputs,
                           outlist=["theta", INPUT], inputs=inputs,
                           outputs=["theta", INPUT], check_unused=False, name=name)
