"""Linearisation of the knee about a rest state: the matrices a control designer starts from.

``dx/dt ~ A (x - x0) + B (u - u0)`` about a rest state ``x0`` of
:func:`~pamsim.run.simulation.equilibrium_state` with the valve(s) closed, by central
differences of the same compiled right-hand side the engines integrate
(:func:`pamsim.plants.knee.rhs_into`), each state perturbed by a step scaled to it.

Inputs, in order: the valve command(s), ``valve_command`` for the 5/3 valve or
``command_flexor, command_extensor`` for a pair of 3/3 valves (``valve.layout =
"3/3-pair"``), then ``external_torque`` [N m], a torque on the joint (positive as
theta grows) added to the plant's constant ``joint.external_torque_Nm``: the input
a load or a ground reaction enters by.

States kept: ``theta, omega, p_flexor, p_extensor`` and, for a valve with an
opening lag, ``valve_opening`` (and ``valve_opening_extensor`` for a lagged pair).
Left out, because each is an integrator of a flow that feeds nothing back (a zero
row-and-column pair, i.e. an eigenvalue exactly at zero that no input or output of
interest sees), or a state held at zero:

- ``air_in_flexor``, ``air_in_extensor``: the air mass moved, kept by the plant only
  to report air use;
- ``valve_opening`` of an ideal valve, held at 0 (the command is the opening), and
  ``valve_opening_extensor`` unless the valves are a lagged pair.

Two zero eigenvalues remain, and they are physics, not numerics: with the valves
closed each muscle keeps its air mass, so the rest states form a two-parameter family
(any angle the air can hold, at any co-contraction). One of them is the integrator
from valve command to joint angle (a held command keeps filling one muscle); the
other is the co-contraction (mean pressure) mode, which the angle does not see at
theta = 0. :meth:`Linearisation.mechanical_mode` therefore reads the mechanical mode
from the motion at constant air mass, not from the smallest eigenvalue.

Three properties of the model make the linearisation a choice, or impossible:

- **Coulomb friction** ``Cc tanh(eps_rate / w)`` is smooth, so at rest its slope
  ``Cc / w`` adds to the viscous ``Cv``: with the defaults (Cc = 10 N, w = 0.01 1/s)
  that is 1000 N s on the contraction rate beside Cv = 300 N s, valid only while
  ``|eps_rate| << w`` (a joint rate well below ``w l0 / Rp``, 4.3 deg/s for the
  default knee). ``coulomb="sliding"`` drops that slope (everything else still taken
  at rest): the linear model of small deviations of a joint moving faster than that,
  where the Coulomb force is a constant of magnitude Cc that shifts the balance but
  damps nothing (the regime of tracking).
- **The closed-centre valve** fills a muscle from supply and empties it to the
  atmosphere through different flows, so the flow is piecewise linear in the
  command with a kink at 0. ``valve_side="mean"`` (central differences) gives the
  mean of the two slopes, which is the exact first-harmonic (describing-function)
  gain of a small sinusoidal command about the closed centre; ``"positive"`` and
  ``"negative"`` give the one-sided slopes, exact for a small step of that sign. A
  pair of 3/3 valves takes one side per valve.
- **A dead band** (``valve.dead_band > 0``) opens nothing for a small command: the
  small-signal gain at the closed centre is zero, so there is no linearisation
  there, and :func:`linearise` refuses it.

References
----------
.. [1] J. Nocedal, S. J. Wright, "Numerical Optimization", 2nd ed., Springer, 2006,
   sec. 8.1 (finite-difference Jacobians and the choice of step).
.. [2] A. Gelb, W. E. Vander Velde, "Multiple-Input Describing Functions and Nonlinear
   System Design", McGraw-Hill, 1968 (the describing function of a gain with a kink).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence, Union

import numpy as np

from pamsim.params import KneeParams
from pamsim.plants.knee import (
    COULOMB,
    EXTENSOR,
    EXTERNAL_TORQUE,
    FLEXOR,
    INERTIA,
    N_INPUTS,
    N_OUTPUTS,
    N_STATES,
    OMEGA,
    OUTPUT_NAMES,
    P_EXTENSOR,
    P_FLEXOR,
    PAYLOAD,
    PULLEY_RADIUS,
    RATE_WIDTH,
    REST_LENGTH,
    SHANK_LENGTH,
    STATE_NAMES,
    STATE_UNITS,
    THETA,
    VALVE,
    VALVE_2,
    n_commands,
    outputs_into,
    pack,
    rhs_into,
)

#: Step of the central differences relative to each state's scale: about the cube root
#: of the float64 epsilon, which balances truncation (h^2) against rounding (eps / h).
RELATIVE_STEP = 6.0e-6
#: Step in the valve opening [-]: the flows are linear in the opening on each side of 0,
#: so any step below the saturation is exact; this one keeps rounding small.
OPENING_STEP = 1.0e-3
#: Step in the external torque [N m]: the joint's acceleration is linear in it.
TORQUE_STEP = 1.0

#: Input names: the 5/3 valve's command, a 3/3 pair's two commands, the external torque.
VALVE_COMMAND = "valve_command"
PAIR_COMMANDS = ("command_flexor", "command_extensor")
EXTERNAL_TORQUE_INPUT = "external_torque"
INPUT_UNITS = {VALVE_COMMAND: "-", PAIR_COMMANDS[0]: "-", PAIR_COMMANDS[1]: "-",
               EXTERNAL_TORQUE_INPUT: "N m"}

ValveSide = Literal["mean", "positive", "negative"]
Coulomb = Literal["rest", "sliding"]
#: One side for every valve, or one per valve (a pair of 3/3 valves: flexor's, extensor's).
ValveSides = Union[ValveSide, Sequence[ValveSide]]
SIDES = ("mean", "positive", "negative")


def command_names(plant: KneeParams) -> tuple[str, ...]:
    """The valve command input(s) of the plant: one for a 5/3 valve, two for a 3/3 pair."""
    return PAIR_COMMANDS if plant.valve.layout == "3/3-pair" else (VALVE_COMMAND,)


def input_names(plant: KneeParams) -> tuple[str, ...]:
    """Names of a linearisation's inputs, in order: the command(s), the external torque."""
    return command_names(plant) + (EXTERNAL_TORQUE_INPUT,)


def linear_state_names(plant: KneeParams) -> tuple[str, ...]:
    """Names of the states a linearisation keeps, in order (see the module docstring)."""
    names = STATE_NAMES[:4]
    if plant.valve.time_constant > 0.0:
        names += (STATE_NAMES[VALVE],)
        if plant.valve.layout == "3/3-pair":
            names += (STATE_NAMES[VALVE_2],)
    return names


def valve_sides(plant: KneeParams, valve_side: ValveSides) -> tuple[str, ...]:
    """One side per valve command (see the module docstring); raise a ValueError if unknown."""
    n = len(command_names(plant))
    sides = (valve_side,) * n if isinstance(valve_side, str) else tuple(valve_side)
    if len(sides) != n or any(s not in SIDES for s in sides):
        per = "" if n == 1 else f", or {n} of them (one per valve: flexor's, extensor's)"
        raise ValueError(f"valve_side must be 'mean', 'positive' or 'negative'{per}; "
                         f"got {valve_side!r}")
    return sides


def effective_inertia(p: np.ndarray) -> float:
    """Inertia of the joint with its payload, ``I + m_p l^2`` [kg m^2]."""
    return float(p[INERTIA] + p[PAYLOAD] * p[SHANK_LENGTH] ** 2)


def _state_steps(x0: np.ndarray, p: np.ndarray, relative_step: float) -> np.ndarray:
    """A central-difference step for every state, scaled to what that state varies on [SI].

    theta: 1 rad (the geometry and gravity vary on it); omega: the joint rate at which
    the smoothed Coulomb sign bends, ``w l0 / Rp`` (the smaller of the two muscles'); a
    pressure: its own value; a valve opening: :data:`OPENING_STEP` (the flows are linear
    in it on each side).
    """
    bend = min(p[base + RATE_WIDTH] * p[base + REST_LENGTH] for base in (FLEXOR, EXTENSOR))
    steps = np.empty(N_STATES)
    steps[THETA] = relative_step * 1.0
    steps[OMEGA] = relative_step * bend / p[PULLEY_RADIUS]
    steps[P_FLEXOR] = relative_step * abs(x0[P_FLEXOR])
    steps[P_EXTENSOR] = relative_step * abs(x0[P_EXTENSOR])
    steps[4:6] = 1e-9  # air masses [kg]: nothing depends on them (never differentiated)
    steps[VALVE] = steps[VALVE_2] = OPENING_STEP
    return steps


def _rhs_and_outputs(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    dx, y = np.empty(N_STATES), np.empty(N_OUTPUTS)
    rhs_into(0.0, x, u, p, dx)
    outputs_into(x, u, p, y)
    return np.concatenate([dx, y])


def _difference(g, step: float, side: str) -> np.ndarray:
    """Derivative at 0 of ``g(h)`` (the model with one quantity shifted by ``h``)."""
    if side == "positive":
        return (g(step) - g(0.0)) / step
    if side == "negative":
        return (g(0.0) - g(-step)) / step
    return (g(step) - g(-step)) / (2.0 * step)


@dataclass(frozen=True)
class Linearisation:
    """``dx/dt = A dx + B du``, ``dy = C dx + D du`` about a rest state (SI units).

    Attributes
    ----------
    a, b : ndarray
        State matrix (n x n) over :attr:`state_names` and input matrix (n x m) over
        :attr:`input_names`.
    c, d : ndarray
        Output matrices over :data:`OUTPUTS` (force outputs included).
    x0 : ndarray
        The rest state, the full state vector of :mod:`pamsim.plants.knee` (SI).
    state_names : tuple of str
        Names of the kept states (rad, rad/s, Pa, Pa[, -[, -]]).
    input_names : tuple of str
        The valve command(s) [-], then ``external_torque`` [N m] (module docstring).
    inertia : float
        Rotational inertia of the joint with its payload [kg m^2] (scales
        :meth:`motion_model`).
    valve_side : tuple of str
        The side of the valve kink taken, one per valve command (module docstring).
    coulomb : str
        The friction model the linearisation was made with (module docstring).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    x0: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    inertia: float
    valve_side: tuple[str, ...] = ("mean",)
    coulomb: str = "rest"

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A [1/s], including the two air-mass zeros (module docstring)."""
        return np.linalg.eigvals(self.a)

    @property
    def state_units(self) -> tuple[str, ...]:
        """Units of :attr:`state_names`."""
        return tuple(STATE_UNITS[STATE_NAMES.index(n)] for n in self.state_names)

    @property
    def input_units(self) -> tuple[str, ...]:
        """Units of :attr:`input_names`."""
        return tuple(INPUT_UNITS[n] for n in self.input_names)

    def mechanical_matrix(self) -> np.ndarray:
        """2 x 2 matrix of (theta, omega) with the valve closed, at constant air mass.

        With each muscle's air mass fixed, a pressure follows the angle: since
        ``dp_i/dt = (dp_i/dtheta)|_m omega`` at rest, ``(dp_i/dtheta)|_m`` is the entry
        ``A[p_i, omega]``, and the air spring adds ``A[omega, p_i] A[p_i, omega]`` to the
        stiffness. The eigenvalues of this matrix are the nonzero eigenvalues of the
        closed-valve pressure-and-motion block of ``A``.
        """
        i = {name: k for k, name in enumerate(self.state_names)}
        a = self.a
        stiffness = a[i["omega"], i["theta"]] + sum(
            a[i["omega"], i[pn]] * a[i[pn], i["omega"]] for pn in ("p_flexor", "p_extensor"))
        return np.array([[0.0, 1.0], [stiffness, a[i["omega"], i["omega"]]]])

    def motion_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """The model seen through the motion: the co-contraction mode removed, exactly.

        Changing both pressures along ``(dp1, dp2) ∝ (-A[omega, p2], A[omega, p1])``
        changes no torque and, at rest, no pressure rate: that direction ``v`` has
        ``A v = 0`` and moves neither ``theta`` nor ``omega``, so it is unobservable from
        them (the co-contraction zero eigenvalue). In the coordinates ``theta, omega,
        pressure_torque`` (the torque the pressure change produces, ``I (A[omega, p1]
        dp1 + A[omega, p2] dp2)`` [N m]) and the co-contraction along ``v``, the latter's
        column of A is zero, and dropping it leaves the transfer from every input to
        ``theta`` and ``omega`` unchanged (a pair of 3/3 valves can drive the
        co-contraction, but the motion still does not see it).

        Returns
        -------
        (a, b, c, state_names)
            ``a`` (k x k), ``b`` (k x m) over :attr:`input_names`, ``c`` (2 x k) with
            outputs theta, omega, over ``theta, omega, pressure_torque[, valve
            openings]`` (rad, rad/s, N m, -).
        """
        i = {name: k for k, name in enumerate(self.state_names)}
        n, p1, p2 = len(self.state_names), i["p_flexor"], i["p_extensor"]
        w1, w2 = self.a[i["omega"], p1], self.a[i["omega"], p2]  # [rad/s^2 per Pa]
        # x = T xi: xi[p1] is the acceleration the pressures give [rad/s^2] (a unit of it
        # along (w1, w2) / |w|^2), xi[p2] the co-contraction along (-w2, w1)
        t = np.eye(n)
        t[[p1, p2], p1] = w1 / (w1 * w1 + w2 * w2), w2 / (w1 * w1 + w2 * w2)
        t[[p1, p2], p2] = -w2, w1
        a_xi = np.linalg.solve(t, self.a @ t)
        b_xi = np.linalg.solve(t, self.b)
        keep = [k for k in range(n) if k != p2]
        scale = np.array([self.inertia if k == p1 else 1.0 for k in keep])  # to N m
        a_r = scale[:, None] * a_xi[np.ix_(keep, keep)] / scale[None, :]
        b_r = scale[:, None] * b_xi[keep]
        c_r = np.zeros((2, len(keep)))
        c_r[0, keep.index(i["theta"])] = 1.0
        c_r[1, keep.index(i["omega"])] = 1.0
        names = tuple("pressure_torque" if k == p1 else self.state_names[k] for k in keep)
        return a_r, b_r, c_r, names

    def mechanical_mode(self) -> tuple[float, float]:
        """Natural frequency [Hz] and damping ratio [-] of the closed-valve joint.

        From the constant-air-mass motion (:meth:`mechanical_matrix`), whose
        characteristic polynomial is ``s^2 + 2 zeta wn s + wn^2``: ``wn`` is the square
        root of its determinant and ``zeta = -trace / (2 wn)``. A damping ratio above 1
        is an overdamped pair of real poles, reported as such (not clipped to 1).

        Raises
        ------
        ValueError
            If the joint has no restoring stiffness at this state (``wn^2 <= 0``).
        """
        m = self.mechanical_matrix()
        wn2 = float(np.linalg.det(m))
        if not wn2 > 0.0:
            raise ValueError("the closed-valve joint has no restoring stiffness at this state "
                             f"(wn^2 = {wn2:.4g} 1/s^2): no mechanical mode")
        wn = np.sqrt(wn2)
        return wn / (2.0 * np.pi), -float(np.trace(m)) / (2.0 * wn)


#: Outputs of :class:`Linearisation`: the four motion and pressure states, then the forces.
OUTPUTS = ("theta", "omega", "p_flexor", "p_extensor", "force_flexor", "force_extensor")
OUTPUT_UNITS = ("rad", "rad/s", "Pa", "Pa", "N", "N")


def linearise(plant: KneeParams, x0: np.ndarray, relative_step: float = RELATIVE_STEP, *,
              valve_side: ValveSides = "mean", coulomb: Coulomb = "rest") -> Linearisation:
    """Jacobians of the plant's right-hand side and outputs at ``x0`` with the valves closed.

    Parameters
    ----------
    plant : KneeParams
        The plant: a 5/3 valve (one command) or a pair of 3/3 valves (two), ideal or
        with an opening lag; without a dead band.
    x0 : array_like, shape (8,)
        A rest state (``omega = 0``, valves closed), e.g. from
        :func:`~pamsim.run.simulation.equilibrium_state`.
    relative_step : float
        Central-difference step relative to each state's scale (see the module).
    valve_side : {"mean", "positive", "negative"} or a pair of them
        Which slope of the valve's kink at the closed centre (module docstring); for a
        pair of 3/3 valves, one for both or ``(flexor's, extensor's)``.
    coulomb : {"rest", "sliding"}
        Keep the smoothed Coulomb term's slope ``Cc / w`` (at rest) or drop it (in motion).

    Returns
    -------
    Linearisation
        Inputs :func:`input_names`, states :func:`linear_state_names`.

    Raises
    ------
    ValueError
        If ``x0`` is not a rest state of this plant with the valves closed, the valve
        has a dead band, or an option is unknown.
    """
    sides = valve_sides(plant, valve_side)
    if coulomb not in ("rest", "sliding"):
        raise ValueError(f"coulomb must be 'rest' or 'sliding'; got {coulomb!r}")
    if not (np.isfinite(relative_step) and 0.0 < relative_step < 1e-2):
        raise ValueError(f"relative_step must be in (0, 0.01); got {relative_step}")
    if plant.valve.dead_band > 0.0:
        raise ValueError(
            f"valve.dead_band = {plant.valve.dead_band:g}: a command inside the dead band opens "
            "nothing, so the valve's small-signal gain at the closed centre is zero and there is "
            "no linearisation there; linearise the plant with dead_band = 0 (and treat the dead "
            "band as a nonlinearity, e.g. by simulation)")
    p = pack(plant)
    if coulomb == "sliding":  # zero at rest either way: the rest state is unchanged
        p[FLEXOR + COULOMB] = p[EXTENSOR + COULOMB] = 0.0
    x0 = np.array(x0, dtype=np.float64)
    if x0.shape != (N_STATES,):
        raise ValueError(f"x0 must have {N_STATES} entries ({', '.join(STATE_NAMES)})")
    check_rest_state(x0, p)
    names = linear_state_names(plant)
    keep = [STATE_NAMES.index(name) for name in names]
    steps = _state_steps(x0, p, relative_step)
    n_cmd = n_commands(p)
    lagged = plant.valve.time_constant > 0.0
    kinked_states = {VALVE: sides[0], VALVE_2: sides[-1]} if lagged else {}
    n, rows = len(keep), keep + list(range(N_STATES, N_STATES + N_OUTPUTS))
    u0 = np.zeros(N_INPUTS)

    def along_state(index):
        def g(h):
            x = x0.copy()
            x[index] += h
            return _rhs_and_outputs(x, u0, p)
        return g

    def along_command(index):
        def g(h):
            u = u0.copy()
            u[index] += h
            return _rhs_and_outputs(x0, u, p)
        return g

    def along_torque(h):
        shifted = p.copy()
        shifted[EXTERNAL_TORQUE] += h
        return _rhs_and_outputs(x0, u0, shifted)

    jac_x = np.empty((len(rows), n))
    for column, index in enumerate(keep):
        side = kinked_states.get(index, "mean")
        jac_x[:, column] = _difference(along_state(index), steps[index], side)[rows]
    columns = [_difference(along_command(k), OPENING_STEP,  # the lag's 1/tau is smooth in u
                           "mean" if lagged else sides[k])[rows] for k in range(n_cmd)]
    columns.append(_difference(along_torque, TORQUE_STEP, "mean")[rows])
    jac_u = np.stack(columns, axis=1)
    # output rows: the first four outputs are states; forces are outputs 2 and 3 of the plant
    force_rows = [n + OUTPUT_NAMES.index("force_flexor"), n + OUTPUT_NAMES.index("force_extensor")]
    c = np.zeros((len(OUTPUTS), n))
    c[:4, :4] = np.eye(4)
    c[4:, :] = jac_x[force_rows, :]
    d = np.zeros((len(OUTPUTS), jac_u.shape[1]))
    d[4:, :] = jac_u[force_rows, :]
    return Linearisation(jac_x[:n], jac_u[:n], c, d, x0, names, input_names(plant),
                         effective_inertia(p), sides, coulomb)


def check_rest_state(x0: np.ndarray, p: np.ndarray) -> None:
    """Raise a ValueError unless ``x0`` is at rest (omega = 0, zero acceleration, valves closed)."""
    dx = np.empty(N_STATES)
    u0 = np.zeros(N_INPUTS)
    rhs_into(0.0, x0, u0, p, dx)
    if not np.all(np.isfinite(dx)):
        raise ValueError("x0 is outside the model (the right-hand side is not finite there)")
    if x0[OMEGA] != 0.0 or x0[VALVE] != 0.0 or x0[VALVE_2] != 0.0:
        raise ValueError(f"x0 must be at rest with the valves closed; got omega = {x0[OMEGA]:.4g} "
                         f"rad/s, valve_opening = {x0[VALVE]:.4g}, valve_opening_extensor = "
                         f"{x0[VALVE_2]:.4g}")
    # acceleration against what one muscle's force alone would give
    y = np.empty(N_OUTPUTS)
    outputs_into(x0, u0, p, y)
    scale = max(abs(y[2]), abs(y[3]), 1.0) * p[PULLEY_RADIUS] / effective_inertia(p)
    if abs(dx[OMEGA]) > 1e-9 * scale or abs(dx[P_FLEXOR]) > 0.0 or abs(dx[P_EXTENSOR]) > 0.0:
        raise ValueError(
            f"x0 is not a rest state: d omega/dt = {dx[OMEGA]:.4g} rad/s^2, dp/dt = "
            f"{dx[P_FLEXOR]:.4g}, {dx[P_EXTENSOR]:.4g} Pa/s (use "
            "pamsim.run.simulation.equilibrium_state)")
