"""``simulate``: one closed-loop run of the knee, on the compiled or the reference path.

Model (plant parameters), controller, reference, integration method, step,
control period and engine are orthogonal keyword arguments; the result is a
:class:`~pamsim.run.result.SimulationResult`. A numerical failure raises
:class:`SimulationError` with the time and the named state.
"""
from __future__ import annotations

import functools
import importlib
import math
import time as _time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pamsim.controllers import CONTROLLERS, fit_problem
from pamsim.controllers.pid import PIDParams
from pamsim.engine.codegen import module_path
from pamsim.engine.dispatch import kernel
from pamsim.engine.tableau import TABLEAUS, ButcherTableau
from pamsim.laws.joint import gravity_torque
from pamsim.params import (
    BAR,
    DEFAULT_DURATION_S,
    DEFAULT_PRESSURE_MARGIN,
    DEFAULT_TIME_STEP_S,
    KneeParams,
    StartParams,
)
from pamsim.plants import knee
from pamsim.plants.knee import (
    N_STATES,
    P_EXTENSOR,
    P_FLEXOR,
    STATE_NAMES,
    STATE_UNITS,
    THETA,
    contractions,
    pack,
    static_force_gain,
)
from pamsim.references import reference_rows
from pamsim.run.result import SimulationResult


class SimulationError(RuntimeError):
    """The integration produced a state outside the model's validity.

    Attributes
    ----------
    time : float
        When it happened [s].
    state : dict
        The state at that time, by name (SI).
    """

    def __init__(self, reason: str, time: float, state: dict, units: dict | None = None):
        self.reason, self.time, self.state = reason, time, state
        units = dict(zip(STATE_NAMES, STATE_UNITS)) if units is None else units
        shown = ", ".join(_format_state(name, value, units.get(name, ""))
                          for name, value in state.items())
        super().__init__(f"simulation failed at t = {time:.6g} s: {reason}. State: {shown}")


def _format_state(name: str, value: float, unit: str) -> str:
    """A state for a message, in the unit people read: angles in deg, pressures in bar."""
    if unit == "rad":
        return f"{name} = {math.degrees(value):.4g} deg"
    if unit == "rad/s":
        return f"{name} = {math.degrees(value):.4g} deg/s"
    if unit == "Pa" and name.startswith("p"):
        return f"{name} = {value / BAR:.5g} bar (absolute)"
    return f"{name} = {value:.4g} {unit}".rstrip()


def equilibrium_state(plant: KneeParams, theta: float, mean_gauge_pressure: float,
                      p: np.ndarray | None = None) -> np.ndarray:
    """State at rest at ``theta`` [rad] whose pressures balance the load.

    Solves ``g1 p1 - g2 p2 = (tau_gravity - tau_external) / Rp`` and
    ``p1 + p2 = 2 p_mean`` for the gauge pressures (a Tondu-Lopez law is linear in
    pressure, ``f_i = g_i p_i``; for any other static law the balance
    ``f1(p1) - f2(2 p_mean - p1) = load`` is solved numerically); the load is the shank's
    and the payload's weight and the constant external torque.

    Raises
    ------
    ValueError
        If no such pressures exist within [0, supply]: a muscle is slack or
        stretched there, or the mean pressure cannot hold the load.

    ``p`` is the plant's packed vector (:func:`pamsim.plants.knee.pack`), if the
    caller has it already.
    """
    j, g = plant.joint, plant.pneumatics
    p = pack(plant) if p is None else p
    eps1, eps2 = contractions(theta, p)
    angle = f"{math.degrees(theta):.4g} deg"
    for name, eps, muscle in (("flexor", eps1, plant.muscles[0]),
                              ("extensor", eps2, plant.muscles[1])):
        eps_max = muscle.slack_contraction
        if not 0.0 <= eps < eps_max:
            raise ValueError(
                f"cannot start at rest at {angle}: the {name} muscle's contraction would be "
                f"{eps:.4f}, outside [0, {eps_max:.4f}) where it can hold the joint")
    g1, g2 = static_force_gain(plant, theta, p)
    weight = gravity_torque(theta, j.shank_mass_kg, j.shank_length_m, j.gravity_m_s2)
    if j.payload_kg:
        weight += j.payload_kg * j.gravity_m_s2 * j.shank_length_m * math.sin(theta)
    load = (weight - j.external_torque_Nm) / j.pulley_radius
    total = 2.0 * mean_gauge_pressure
    p_supply_gauge = g.supply_pressure - g.atmospheric_pressure
    if knee.linear_static_laws(p):
        p1 = (load + g2 * total) / (g1 + g2)
    else:  # a law not proportional to pressure: the balance solved for p1
        p1 = knee.balancing_pressure(p, theta, load, total, p_supply_gauge)
        if p1 is None:
            raise ValueError(
                f"cannot start at rest at {angle} with a mean gauge pressure of "
                f"{mean_gauge_pressure / BAR:.3g} bar: no pair of pressures within [0, "
                f"{p_supply_gauge / BAR:.3g}] bar (gauge) holds the load")
    p2 = total - p1
    if not (0.0 <= p1 <= p_supply_gauge and 0.0 <= p2 <= p_supply_gauge):
        raise ValueError(
            f"cannot start at rest at {angle} with a mean gauge pressure of "
            f"{mean_gauge_pressure / BAR:.3g} bar: the muscles would need {p1 / BAR:.3g} and "
            f"{p2 / BAR:.3g} bar (gauge), outside [0, {p_supply_gauge / BAR:.3g}] bar")
    x0 = np.zeros(N_STATES)
    x0[THETA] = theta
    x0[P_FLEXOR] = p1 + g.atmospheric_pressure
    x0[P_EXTENSOR] = p2 + g.atmospheric_pressure
    return x0


def whole_ratio(numerator: float, denominator: float, what: str) -> int:
    """``numerator / denominator`` as an int, or a ValueError saying it is not whole."""
    ratio = numerator / denominator
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"{what} must be a whole number; got {ratio:.9g} "
                         f"({numerator:.9g} / {denominator:.9g})")
    return int(n)


def resolve_method(method: str | ButcherTableau) -> ButcherTableau:
    """The tableau named ``method`` (a key of TABLEAUS), or ``method`` itself."""
    if isinstance(method, ButcherTableau):
        return method
    if method not in TABLEAUS:
        raise ValueError(f"method must be one of {sorted(TABLEAUS)} or a ButcherTableau; "
                         f"got {method!r}")
    return TABLEAUS[method]


#: A step ratio this close to a whole number counts as whole (timestamp jitter).
WHOLE_STEP_TOLERANCE = 1e-6


def steps_of(times: np.ndarray, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Physics steps and their size for each interval of ``times``.

    Each interval takes the fewest equal steps no larger than ``max_step`` (a
    ratio within :data:`WHOLE_STEP_TOLERANCE` of a whole number counts as whole, so
    timestamp jitter does not add a step).
    """
    spans = np.diff(times)
    counts = np.maximum(np.ceil(spans / max_step - WHOLE_STEP_TOLERANCE), 1.0).astype(np.int64)
    return counts, spans / counts


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """Everything one run hands the loop, checked and packed (see :mod:`pamsim.engine.loop`)."""

    x0: np.ndarray
    p: np.ndarray
    model: np.ndarray
    times: np.ndarray
    steps: np.ndarray
    dts: np.ndarray
    reference: np.ndarray          # (m + 1, 3)
    gains: np.ndarray
    controller_state: np.ndarray
    controller: str                # the controller's module under pamsim.controllers
    schedule_slots: np.ndarray
    schedule_values: np.ndarray    # (m + 1, k)
    noise: np.ndarray              # (m + 1, n_measurements) or (0, n_measurements)
    quantum: np.ndarray
    delay: int
    pressure_margin: float
    plant: str = "knee"
    #: A Python policy's parameter set (``kind = "python"``): run by
    #: :func:`pamsim.run.policy.run_policy`, not the compiled loop; None otherwise.
    policy: object = None

    @property
    def rhs(self) -> str:
        """The plant's right-hand side specialised to the packed flow law (a plant without
        variants: its ``rhs_into``)."""
        module = plant_module(self.plant)
        if not hasattr(module, "RHS_BY_LAW"):
            return "rhs_into"
        return module.RHS_BY_LAW[module.flow_law_name(self.p)]


def plant_module(name: str):
    """The plant module ``pamsim.plants.<name>`` (``"knee"``, ``"rig"``), or the module of
    that import path (a user's plant)."""
    return importlib.import_module(module_path(name, "pamsim.plants"))


def _short(module_name: str, package: str) -> str:
    """A module's name as the engine names it: short for pamsim's own, else its path."""
    prefix = package + "."
    return module_name[len(prefix):] if module_name.startswith(prefix) else module_name


def plant_module_of(plant):
    """The compiled module of a plant parameter set: the knee's for a
    :class:`~pamsim.params.KneeParams`; for any other, the module its class names in
    ``PLANT_MODULE`` (a user's plant: see the docs' "Write your own plant and
    controller")."""
    if isinstance(plant, KneeParams):
        return knee
    name = getattr(type(plant), "PLANT_MODULE", None)
    if not isinstance(name, str):
        raise TypeError(f"{type(plant).__name__} is not a plant's parameter set: a plant of "
                        "your own names its compiled module in the class attribute "
                        "PLANT_MODULE")
    return importlib.import_module(name)


def controller_module_of(controller):
    """The module of a controller parameter set: pamsim's kind
    (:data:`pamsim.controllers.CONTROLLERS`), or the module its class names in
    ``CONTROLLER_MODULE`` (a user's controller)."""
    kind = getattr(controller, "kind", None)
    if kind in CONTROLLERS:
        return CONTROLLERS[kind]
    name = getattr(type(controller), "CONTROLLER_MODULE", None)
    if isinstance(name, str):
        return importlib.import_module(name)
    raise ValueError(f"unknown controller kind {kind!r}; pamsim's kinds are "
                     f"{sorted(CONTROLLERS)}, and a controller of your own names its module "
                     "in the class attribute CONTROLLER_MODULE")


#: pamsim's own controllers, each written for the knee (checked once, not per run).
_FITTING_KNEE = frozenset(m.__name__ for m in CONTROLLERS.values())


def no_disturbances(m: int, n_measurements: int = knee.N_MEASUREMENTS):
    """The loop's disturbance arrays for an undisturbed run of ``m`` intervals."""
    return (np.zeros(0, dtype=np.int64), np.zeros((m + 1, 0)),
            np.zeros((0, n_measurements)), np.zeros(n_measurements), 0)


@functools.lru_cache(maxsize=32)
def _cached_reference_rows(reference, n_control: int, control_period: float) -> np.ndarray:
    rows = np.ascontiguousarray(reference_rows(reference, np.arange(n_control + 1)
                                               * control_period))
    rows.flags.writeable = False  # shared by every run of this reference
    return rows


def _reference_rows(reference, times, n_control: int, control_period: float) -> np.ndarray:
    """The reference's rows at the control instants, sampled once per process for a
    reference seen before (a table's file is read again: it may have changed)."""
    if getattr(reference, "kind", None) != "table":
        try:
            return _cached_reference_rows(reference, n_control, control_period)
        except TypeError:  # not hashable
            pass
    return np.ascontiguousarray(reference_rows(reference, times))


def prepare_closed_loop(plant: KneeParams, controller, reference, *, duration: float,
                        time_step: float, start_angle: float | None = None,
                        mean_gauge_pressure: float | None = None, model: KneeParams | None = None,
                        disturbances=None, pressure_margin: float = DEFAULT_PRESSURE_MARGIN,
                        cache: dict | None = None) -> PreparedRun:
    """Check and pack one closed-loop run (no integration yet).

    ``controller`` is any controller's parameter set (its ``kind`` picks the
    module, :data:`pamsim.controllers.CONTROLLERS`); ``model`` is the controller's
    model of the plant (default: the plant itself); ``disturbances`` a
    :class:`pamsim.disturbances.Disturbances` (default: none). ``cache`` (a dict
    kept across calls, as a batch does) reuses packed plants, sampled references and
    rest states of objects seen before.
    """
    cache = {} if cache is None else cache

    def once(key, make):
        if key not in cache:
            cache[key] = make()
        return cache[key]

    plant_mod = plant_module_of(plant)
    if plant_mod is not knee:
        return _prepare_other_plant(plant_mod, plant, controller, reference, duration=duration,
                                    time_step=time_step, start=start_angle, model=model,
                                    mean_gauge_pressure=mean_gauge_pressure,
                                    disturbances=disturbances, pressure_margin=pressure_margin)
    module = controller_module_of(controller)
    if module.__name__ not in _FITTING_KNEE:
        problem = fit_problem(module, knee.SPEC)
        if problem is not None:
            raise ValueError(problem)
    control_period = controller.sample_period
    n_control = whole_ratio(duration, control_period, "duration / control period")
    steps_per_control = whole_ratio(control_period, time_step, "control period / time_step")
    times = once(("times", n_control, control_period),
                 lambda: np.arange(n_control + 1) * control_period)
    rows = once(("reference", id(reference), n_control, control_period),
                lambda: _reference_rows(reference, times, n_control, control_period))
    cache.setdefault("alive", []).extend((reference, plant, model))  # ids stay unique
    p = once(("plant", id(plant)), lambda: pack(plant))
    model_p = p if model is None else once(("plant", id(model)), lambda: pack(model))
    theta0 = float(rows[0, 0]) if start_angle is None else float(start_angle)
    if mean_gauge_pressure is None:
        mean_gauge_pressure = StartParams().mean_gauge_pressure(plant)
    x0 = once(("rest", id(plant), theta0, mean_gauge_pressure),
              lambda: equilibrium_state(plant, theta0, mean_gauge_pressure, p))
    measurement = np.empty(knee.N_MEASUREMENTS)
    knee.measure_into(x0, p, measurement)
    if disturbances is None:
        slots, values, noise, quantum, delay = no_disturbances(n_control)
    else:
        slots, values, noise, quantum, delay = disturbances.arrays(plant, times, rows, reference)
        if knee.P_SUPPLY in slots.tolist():  # failures are judged against the highest supply
            column = slots.tolist().index(knee.P_SUPPLY)
            p = p.copy()
            p[knee.PRESSURE_LIMIT] = max(p[knee.P_SUPPLY], float(values[:, column].max()))
    steps, dts = once(("steps", n_control, steps_per_control, float(time_step)),
                      lambda: (np.full(n_control, steps_per_control, dtype=np.int64),
                               np.full(n_control, float(time_step))))
    return PreparedRun(x0, p, model_p, times, steps, dts, rows,
                       pack_controller(module, controller, model_p,
                                       plant if model is None else model),
                       module.initial_state(controller, rows[0], measurement, model_p),
                       _short(module.__name__, "pamsim.controllers"), slots, values, noise,
                       quantum, int(delay), float(pressure_margin),
                       policy=_policy_of(module, controller))


def _prepare_other_plant(plant_mod, plant, controller, reference, *, duration, time_step, start,
                         model, mean_gauge_pressure, disturbances,
                         pressure_margin) -> PreparedRun:
    """:func:`prepare_closed_loop` for a plant other than the knee: its module packs it
    (``pack``) and gives its start state (``start_state(plant, p, value)``, at rest at the
    tracked coordinate's ``value`` [SI]); disturbances are the knee's, so none here."""
    spec = plant_mod.SPEC
    module = controller_module_of(controller)
    problem = fit_problem(module, spec)
    if problem is not None:
        raise ValueError(problem)
    if disturbances is not None or mean_gauge_pressure is not None:
        raise ValueError(f"plant {spec.kind!r}: disturbances and a start pressure are defined "
                         "for the knee; this plant takes neither")
    control_period = controller.sample_period
    n_control = whole_ratio(duration, control_period, "duration / control period")
    steps_per_control = whole_ratio(control_period, time_step, "control period / time_step")
    times = np.arange(n_control + 1) * control_period
    rows = _reference_rows(reference, times, n_control, control_period)
    if rows.shape[1] != spec.n_reference_columns:
        raise ValueError(f"plant {spec.kind!r} tracks {len(spec.tracked)} coordinates "
                         f"({spec.n_reference_columns} reference columns); the reference "
                         f"gives {rows.shape[1]}")
    p = plant_mod.pack(plant)
    model_p = p if model is None else plant_mod.pack(model)
    x0 = np.asarray(plant_mod.start_state(plant, p, start_values(spec, rows, start)),
                    dtype=np.float64)
    if x0.shape != (spec.n_states,):
        raise ValueError(f"plant {spec.kind!r}: start_state gave shape {x0.shape}, not "
                         f"({spec.n_states},)")
    measurement = np.empty(spec.n_measurements)
    plant_mod.measure_into(x0, p, measurement)
    slots, values, noise, quantum, delay = no_disturbances(n_control, spec.n_measurements)
    return PreparedRun(x0, p, model_p, times, np.full(n_control, steps_per_control,
                                                      dtype=np.int64),
                       np.full(n_control, float(time_step)), rows,
                       module.pack(controller, model_p),
                       module.initial_state(controller, rows[0], measurement, model_p),
                       _short(module.__name__, "pamsim.controllers"), slots, values, noise,
                       quantum, delay, float(pressure_margin),
                       _short(plant_mod.__name__, "pamsim.plants"),
                       policy=_policy_of(module, controller))


def pack_controller(module, controller, packed_plant, plant_params=None) -> np.ndarray:
    """The controller's packed gains for the plant it models: ``module.pack(controller,
    packed_plant)``, and the plant's parameter set too for a controller that designs from it
    (``PACK_TAKES_PLANT_PARAMS``, as the LQR linearises it)."""
    if getattr(module, "PACK_TAKES_PLANT_PARAMS", False):
        return module.pack(controller, packed_plant, plant_params=plant_params)
    return module.pack(controller, packed_plant)


def _policy_of(module, controller):
    """``controller`` when its module's loop runs in Python (a policy), else None."""
    return controller if getattr(module, "PYTHON_LOOP", False) else None


def start_values(spec, rows: np.ndarray, start=None):
    """What a plant's ``start_state`` takes: the tracked coordinate's start value [SI] (a
    float), or for a plant that tracks several an array of one value each; ``start`` (a
    float, or a sequence of one per coordinate) or else the reference's first row."""
    first = [float(rows[0, t.columns[0]]) for t in spec.tracked]
    if start is not None:
        given = np.atleast_1d(np.asarray(start, dtype=np.float64))
        if given.shape != (len(first),):
            raise ValueError(f"plant {spec.kind!r} tracks {len(first)} coordinate(s) "
                             f"({', '.join(t.name for t in spec.tracked)}); the start gives "
                             f"{given.size} value(s)")
        first = given.tolist()
    return first[0] if len(first) == 1 else np.array(first)


def reference_values(spec, rows: np.ndarray) -> np.ndarray:
    """The tracked coordinates' reference values from the loop's rows: shape (n,) for a
    plant that tracks one coordinate, (n, k) for k of them."""
    columns = [t.columns[0] for t in spec.tracked]
    if len(columns) == 1:
        return np.ascontiguousarray(rows[:, columns[0]])
    return np.ascontiguousarray(rows[:, columns])


def run_prepared(run: PreparedRun, method: str | ButcherTableau = "rk4", *,
                 engine: Literal["compiled", "reference"] = "compiled", rtol: float = 1e-6,
                 atol=None, ivp_method: str = "RK45", closed_loop: bool = True) -> SimulationResult:
    """Integrate a :class:`PreparedRun` on the compiled loop or the ``solve_ivp`` oracle."""
    m = run.times.size - 1
    if run.policy is not None:  # a Python policy: the loop the environments step
        if engine != "compiled":
            raise ValueError("a Python policy (controller kind 'python') runs on the "
                             f"compiled plant only; engine {engine!r} is not available to it")
        from pamsim.controllers.python_policy import make_policy
        from pamsim.run.policy import run_policy

        result = run_policy(run, make_policy(run.policy), resolve_method(method))
        if not closed_loop:
            return SimulationResult(result.time, result.states, result.commands, None,
                                    result.params, result.engine, result.stats, result.spec)
        return result
    started = _time.perf_counter()
    gains, controller_state = run.gains, run.controller_state.copy()
    plant = plant_module(run.plant)
    spec = plant.SPEC
    if engine == "compiled":
        tableau = resolve_method(method)
        module = kernel(run.plant, run.rhs, run.controller, tableau)
        states = np.empty((m + 1, spec.n_states))
        commands = np.empty((m + 1, spec.n_commands))
        code, steps, t_end = module.run_loop(
            run.x0, run.p, run.model, run.times, run.steps, run.dts, tableau.a, tableau.b,
            tableau.c, run.reference, gains, controller_state, run.schedule_slots,
            run.schedule_values, run.noise, run.quantum, run.delay, run.pressure_margin, states,
            commands)
        if code:
            raise SimulationError(spec.failures[code], t_end,
                                  dict(zip(spec.state_names, states[-1])), spec.units())
        stats = {"method": tableau.name, "time_step_s": float(run.dts.max()) if m else 0.0,
                 "steps": int(steps), "rhs_evaluations": int(steps) * tableau.stages}
    elif engine == "reference":
        module = kernel(run.plant, run.rhs, run.controller, TABLEAUS["rk4"])
        from pamsim.engine import oracle  # scipy.integrate: only for the oracle

        states, commands, code, t_fail, x_fail, nfev = oracle.run_oracle(
            module, plant, run.x0, run.p, run.model, run.times, run.reference, gains,
            controller_state, run.schedule_slots, run.schedule_values, run.noise, run.quantum,
            run.delay, method=ivp_method, rtol=rtol, atol=atol,
            pressure_margin=run.pressure_margin)
        if code:
            raise SimulationError(spec.failures[code], t_fail,
                                  dict(zip(spec.state_names, x_fail)), spec.units())
        stats = {"method": ivp_method, "rtol": rtol, "rhs_evaluations": nfev}
    else:
        raise ValueError(f"engine must be 'compiled' or 'reference'; got {engine!r}")
    stats["wall_time_s"] = _time.perf_counter() - started
    reference = reference_values(spec, run.reference) if closed_loop else None
    return SimulationResult(run.times, states, commands, reference, run.p, engine, stats, spec)


def simulate(plant: KneeParams, controller: PIDParams, reference, *, duration: float = DEFAULT_DURATION_S,
             time_step: float = DEFAULT_TIME_STEP_S, method: str | ButcherTableau = "rk4",
             start_angle: float | None = None, mean_gauge_pressure: float | None = None,
             engine: Literal["compiled", "reference"] = "compiled", rtol: float = 1e-6,
             atol=None, ivp_method: str = "RK45", pressure_margin: float = DEFAULT_PRESSURE_MARGIN,
             model: KneeParams | None = None, disturbances=None) -> SimulationResult:
    """Simulate the knee under any controller tracking ``reference``.

    Parameters
    ----------
    plant : KneeParams
        The plant.
    controller
        The controller's parameter set: :class:`~pamsim.controllers.pid.PIDParams` or any
        other of :data:`pamsim.controllers.CONTROLLERS` (picked by its ``kind``).
    reference
        Any reference of :mod:`pamsim.references` (``sample(t)`` in rad, and
        ``derivatives(t)``).
    duration : float
        Length of the run [s]; a whole number of control periods.
    time_step : float
        Physics step of the compiled engine [s]; the control period must be a
        whole number of steps.
    method : str or ButcherTableau
        Tableau of the compiled engine: a key of :data:`pamsim.engine.TABLEAUS` (run
        by a kernel specialised to it) or any explicit :class:`ButcherTableau` (run by
        the generic stepper).
    start_angle : float or None
        Initial angle [rad]; None starts at the reference's first value.
    mean_gauge_pressure : float or None
        Mean gauge pressure of the muscles at the start [Pa]; None for half the
        supply's gauge pressure.
    engine : {"compiled", "reference"}
        Fixed-step compiled loop, or solve_ivp between control instants.
    rtol, atol, ivp_method
        Tolerances and method of the reference engine.
    pressure_margin : float
        Fraction above supply pressure at which a muscle pressure is a failure.
    model : KneeParams, optional
        The controller's model of the plant, for model-based controllers (default:
        the plant itself; give another to study model mismatch).
    disturbances : pamsim.disturbances.Disturbances, optional
        Torques, payload and supply changes, sensor noise and valve delay.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        If the state becomes non-finite, a pressure leaves (0, supply] (with the
        margin), or a muscle is stretched past its rest length.
    ValueError
        If the step, control period and duration do not divide, or no rest state
        exists at the start angle.
    """
    run = prepare_closed_loop(plant, controller, reference, duration=duration,
                              time_step=time_step, start_angle=start_angle,
                              mean_gauge_pressure=mean_gauge_pressure, model=model,
                              disturbances=disturbances, pressure_margin=pressure_margin)
    return run_prepared(run, method, engine=engine, rtol=rtol, atol=atol, ivp_method=ivp_method)
