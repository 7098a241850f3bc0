"""The single-muscle validation rig of the paper's Section III, on the compiled engine.

A vertical muscle carries a load (a mass, a preload, a spring, or their sum) that
rests on a stop; a valve feeds the muscle from the supply. :func:`simulate_rig`
runs one test through the one loop of :mod:`pamsim.engine.loop` (the plant
:mod:`pamsim.plants.rig`, the recorded-command controller
:mod:`pamsim.controllers.table`), or through the ``solve_ivp`` oracle: the valve
opens at t = 0 (command 1), or a recorded command is played back. The stop is a
constraint of the plant, so the load lifts off the moment the muscle's force
exceeds the load and lands without bouncing; :func:`lift_off_time` recovers that
instant from the run to the accuracy of the pressure's integration.

For identification (:mod:`pamsim.identify.dynamic`) the rig can be sampled at
given times (those of a record), driven by a recorded command and a measured
supply pressure, and started from any state (:func:`rest_state`: the loaded
equilibrium at a pressure, or a measured stroke and pressure).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.optimize import brentq

from pamsim.controllers import table
from pamsim.params import BAR, PneumaticParams
from pamsim.params.rig import RigParams
from pamsim.plants import rig as plant
from pamsim.run.simulation import PreparedRun, SimulationError, run_prepared, steps_of

#: The paper's NRMSE [%] of its model against its measurements (Section III, Figs. 2-3),
#: by test of :func:`paper_rig_tests`: the bar for a fit to a user's own rig.
PAPER_NRMSE_PCT = {
    "30 kg at 4 bar gauge": {"length": 5.2},
    "20 kg at 3 bar gauge": {"length": 5.3},
    "1.5 kg at 5 bar gauge": {"length": 3.39, "pressure": 6.46},
}


class RigSimulationError(SimulationError):
    """A rig test whose integration failed; a :class:`~pamsim.run.simulation.SimulationError`.

    Attributes
    ----------
    test : str
        The test's name.
    reason : str
        What went wrong.
    time : float
        When [s].
    state : dict
        The state at that time, by name (SI), with ``contraction`` and ``pressure``.
    """

    def __init__(self, test: str, reason: str, time: float, state: dict):
        state = dict(state)
        state.setdefault("contraction", state.get("eps", float("nan")))
        self.test, self.reason, self.time, self.state = test, reason, time, state
        shown = (f"contraction = {state['contraction']:.5g}, "
                 f"pressure = {state['pressure'] / BAR:.5g} bar (absolute)")
        RuntimeError.__init__(self, f"rig test {test!r} failed at t = {time:.6g} s: {reason}. "
                                    f"State: {shown}")


_EXTRA_UNITS = {"time": "s", "command": "-", "contraction": "-"}
UNITS = {**_EXTRA_UNITS, **dict(zip(plant.STATE_NAMES, plant.STATE_UNITS)),
         **dict(zip(plant.OUTPUT_NAMES, plant.OUTPUT_UNITS))}


@dataclass(frozen=True, eq=False)
class RigResult:
    """A rig test sampled at its times (SI).

    ``time``, ``contraction``, ``length`` and ``pressure`` (absolute) are arrays;
    ``lift_off_time`` [s] is when the load first left its stop (None if it never
    rested on it or never left it). Every state and output of
    :mod:`pamsim.plants.rig` is available by name (``result["stroke"]``,
    ``result["force"]``, ...), with its unit from :meth:`unit`.
    """

    time: np.ndarray
    contraction: np.ndarray
    length: np.ndarray
    pressure: np.ndarray
    lift_off_time: float | None
    states: np.ndarray | None = None
    commands: np.ndarray | None = None
    params: np.ndarray | None = None
    engine: str = "compiled"
    stats: dict = field(default_factory=dict)

    @property
    def stroke(self) -> np.ndarray:
        """Shortening from the rest length [m]."""
        return self["stroke"]

    @property
    def names(self) -> tuple[str, ...]:
        """Every signal name."""
        return ("time", "contraction") + plant.STATE_NAMES + ("command",) + plant.OUTPUT_NAMES

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        if name in ("contraction", "eps"):
            return self.contraction
        if name == "pressure":
            return self.pressure
        if name == "length":
            return self.length
        if name in plant.STATE_NAMES:
            return self.states[:, plant.STATE_NAMES.index(name)]
        if name == "command":
            return self.commands[:, 0]
        if name in plant.OUTPUT_NAMES:
            outputs = plant.outputs_along(self.states, self.commands, self.params)
            return outputs[:, plant.OUTPUT_NAMES.index(name)]
        raise KeyError(f"no signal {name!r}; signals are {', '.join(self.names)}")

    def unit(self, name: str) -> str:
        """SI unit of a signal."""
        self[name]
        return UNITS[name]

    def to_pandas(self):
        """A DataFrame with one column per signal, named ``<signal>_<unit>``."""
        import pandas as pd

        from pamsim.run.result import column_name

        names = [n for n in self.names if n != "eps"]
        return pd.DataFrame({column_name(n, UNITS[n]): self[n] for n in names})


def _static_net_force(p: np.ndarray, x: np.ndarray, gauge_pressure: float, eps: float,
                      relaxed: bool = False) -> float:
    """Muscle force at rest minus the load, at a gauge pressure and contraction [N].

    The other states are ``x``'s; ``relaxed`` puts the creep where a long rest at
    this pressure leaves it (``J p``).
    """
    y = x.copy()
    y[plant.EPS], y[plant.RATE] = eps, 0.0
    y[plant.PRESSURE] = gauge_pressure + p[plant.P_ATM]
    if relaxed:
        y[plant.CREEP] = p[plant.COMPLIANCE] * max(gauge_pressure, 0.0)
    return plant.force(y, p) - plant.load_force(eps, p)


def hysteresis_states(p: np.ndarray, total: float) -> np.ndarray:
    """Element forces [N] that carry a hysteresis force ``total``, clipped to what they can.

    Maxwell-slip: in proportion to each element's slip force; Bouc-Wen: its one state.
    """
    out = np.zeros(plant.N_HYSTERESIS)
    capacity = p[plant.SLIP_FORCE]
    if capacity <= 0.0:
        return out
    total = min(max(total, -capacity), capacity)
    if p[plant.HYSTERESIS_LAW] == plant.BOUC_WEN:
        out[0] = total
    else:
        out[:] = total * p[plant.ELEMENT_SLIP:plant.ELEMENT_SLIP + plant.N_HYSTERESIS] / capacity
    return out


#: A measured rest this close to the stop (a fraction of the muscle's largest stroke) that
#: nothing can hold up is on the stop.
STOP_TOLERANCE = 0.01


def rest_state(rig: RigParams, gauge_pressure: float | None = None, *,
               stroke: float | None = None, creep: float | None = None,
               p: np.ndarray | None = None) -> np.ndarray:
    """A state at rest: the loaded equilibrium at a pressure, or a measured stroke.

    A regulator, if any, is at rest too (its control pressure is the muscle's), and
    so is the creep (at ``J p``, where a long rest at the pressure leaves it). Given
    both a stroke and a pressure, the hysteresis elements carry what the static law
    leaves unbalanced, as far as their slip force allows: the state a measured rest
    implies; where even they cannot hold the load up within :data:`STOP_TOLERANCE` of
    the stop, it rests on the stop (a stroke a little off it is sensor noise).

    Parameters
    ----------
    rig : RigParams
        The test.
    gauge_pressure : float, optional
        Gauge pressure in the muscle [Pa]; default the rig's
        ``start_gauge_pressure_bar`` (atmospheric if empty).
    stroke : float, optional
        The stroke [m], when measured: with a pressure, the state is the measured
        one (at rest, whether or not it balances the load); without one, the
        pressure is the one whose force holds the load there.
    creep : float, optional
        The creep contraction [-] when known (from the pressure's history, see
        :func:`creep_from_pressures`); default ``J p``, as after a long rest.
    p : ndarray, optional
        The packed rig (default ``pack(rig)``).

    Returns
    -------
    ndarray (N_STATES,)
        With only a pressure: on the stop if the muscle cannot lift the load at it,
        else at the stroke where its static force equals the load.

    Raises
    ------
    ValueError
        If no such state exists (without a stop, the pressure cannot hold the load;
        the stroke is out of the muscle's range).
    """
    p = plant.pack(rig) if p is None else p
    x = _rest_state(rig, gauge_pressure, stroke, p)
    gauge = x[plant.PRESSURE] - p[plant.P_ATM]
    x[plant.CONTROL] = gauge
    x[plant.CREEP] = p[plant.COMPLIANCE] * max(gauge, 0.0) if creep is None else float(creep)
    if stroke is not None and gauge_pressure is not None:
        residual = _static_net_force(p, x, gauge, x[plant.EPS])
        near = p[plant.STOP] + STOP_TOLERANCE * rig.muscle.slack_contraction
        if rig.stop and residual < -p[plant.SLIP_FORCE] and x[plant.EPS] <= near:
            x[plant.EPS] = p[plant.STOP]  # nothing holds the load up: it rests on its stop
        elif not (rig.stop and x[plant.EPS] <= p[plant.STOP]):
            x[plant.HYSTERESIS:plant.HYSTERESIS + plant.N_HYSTERESIS] = hysteresis_states(
                p, residual)
    return x


def _rest_state(rig, gauge_pressure, stroke, p) -> np.ndarray:
    x = np.zeros(plant.N_STATES)
    stop = p[plant.STOP] if rig.stop else 0.0
    low = stop if rig.stop else 0.0
    l0 = rig.muscle.rest_length
    slack = rig.muscle.slack_contraction
    supply_gauge = rig.pneumatics.supply_pressure - rig.pneumatics.atmospheric_pressure
    slack += p[plant.COMPLIANCE] * supply_gauge  # creep lets the muscle shorten further
    if stroke is not None and gauge_pressure is None:
        eps = float(stroke) / l0
        if not low <= eps < slack:
            raise ValueError(f"stroke {1e3 * stroke:.4g} mm is outside the muscle's range "
                             f"[{1e3 * low * l0:.4g}, {1e3 * slack * l0:.4g}) mm")
        if rig.stop and eps <= stop:
            gauge = 0.0
        elif _static_net_force(p, x, supply_gauge, eps, True) < 0.0:
            raise ValueError(f"the supply cannot hold the load at a stroke of "
                             f"{1e3 * stroke:.4g} mm")
        else:
            gauge = brentq(lambda g: _static_net_force(p, x, g, eps, True), 0.0, supply_gauge,
                           xtol=1e-6, rtol=1e-14)
        x[plant.EPS], x[plant.PRESSURE] = eps, gauge + p[plant.P_ATM]
        return x
    gauge = rig.start_gauge_pressure if gauge_pressure is None else float(gauge_pressure)
    x[plant.PRESSURE] = gauge + p[plant.P_ATM]
    if stroke is not None:
        x[plant.EPS] = max(float(stroke) / l0, low) if rig.stop else float(stroke) / l0
        return x
    if _static_net_force(p, x, gauge, low, True) <= 0.0:
        if not rig.stop:
            raise ValueError(
                f"without a stop, a gauge pressure of {gauge / BAR:.4g} bar cannot hold the "
                f"load of {plant.load_force(0.0, p):.4g} N at the rest length: the muscle would "
                "be stretched past it")
        x[plant.EPS] = stop
        return x
    high = min(low + 1e-3, slack)
    while _static_net_force(p, x, gauge, high, True) > 0.0 and high < slack:
        high = min(high + 0.02, slack)
    x[plant.EPS] = brentq(lambda e: _static_net_force(p, x, gauge, e, True), low, high,
                          xtol=1e-14, rtol=1e-14)
    return x


def creep_from_pressures(rig: RigParams, times: np.ndarray, pressures: np.ndarray) -> float:
    """The creep contraction [-] at ``times[-1]`` that a measured pressure history leaves.

    The Kelvin-Voigt creep is driven by the gauge pressure alone
    (:mod:`pamsim.laws.creep`), so a record's pressures give it without the rest of
    the model: integrated exactly for a pressure held over each interval, from
    rest at the first sample (``J p``). 0 without creep.
    """
    if rig.creep is None or len(times) == 0:
        return 0.0
    compliance, tau = rig.creep.compliance, rig.creep.retardation_time_s
    gauge = np.maximum(np.asarray(pressures, dtype=np.float64)
                       - rig.pneumatics.atmospheric_pressure, 0.0)
    creep = compliance * gauge[0]
    decay = np.exp(-np.diff(np.asarray(times, dtype=np.float64)) / tau)
    for k, factor in enumerate(decay):
        creep = creep * factor + compliance * gauge[k] * (1.0 - factor)
    return float(creep)


def lift_off_time(times: np.ndarray, states: np.ndarray, commands: np.ndarray,
                  p: np.ndarray, refine=None) -> float | None:
    """When the load first leaves its stop [s], from a run's samples; None if it never does.

    In the sample interval where the load leaves the stop, the volume is constant
    until lift-off, so the time is the integral of ``dt = dp / (dp/dt)`` from the
    pressure at the interval's start to the pressure at which the muscle's force
    equals the load (8-point Gauss-Legendre, the other states held at the
    interval's start): exact while the flow is choked and the valve open, and
    accurate to the pressure's integration otherwise. ``refine(k)``, if given,
    reruns interval ``k`` sampled at every physics step (``(times, states,
    commands)``), and the integral is taken over the step where the load leaves,
    so that states that move meanwhile (a valve's or a regulator's) are held over
    one step only.
    """
    if p[plant.HAS_STOP] == 0.0 or states.shape[0] < 2:
        return None
    on = (states[:, plant.EPS] <= p[plant.STOP]) & (states[:, plant.RATE] == 0.0)
    leaving = np.flatnonzero(on[:-1] & ~on[1:])
    if leaving.size == 0:
        return None
    k = int(leaving[0])
    if refine is not None:
        fine = refine(k)
        if fine is not None:
            found = lift_off_time(*fine, p)
            if found is not None:
                return found
    t0, t1 = float(times[k]), float(times[k + 1])
    x = states[k].copy()
    atm, stop = p[plant.P_ATM], p[plant.STOP]

    def net(pressure):
        return _static_net_force(p, x, pressure - atm, stop)

    p0 = x[plant.PRESSURE]
    p_high = max(states[k + 1, plant.PRESSURE], p[plant.PRESSURE_LIMIT])
    if net(p0) > 0.0 or net(p_high) <= 0.0:
        return t0 if net(p0) > 0.0 else t1
    p_lift = brentq(net, p0, p_high, xtol=1e-9, rtol=1e-15)
    u = np.ascontiguousarray(commands[k], dtype=np.float64)
    dx = np.empty(plant.N_STATES)
    nodes, weights = np.polynomial.legendre.leggauss(8)
    duration = 0.0
    for node, weight in zip(nodes, weights):
        x[plant.PRESSURE] = p0 + 0.5 * (node + 1.0) * (p_lift - p0)
        plant.rhs_into(t0, x, u, p, dx)
        if not dx[plant.PRESSURE] > 0.0:
            return t1
        duration += 0.5 * weight * (p_lift - p0) / dx[plant.PRESSURE]
    return min(max(t0 + duration, t0), t1)


def checked_supply(supply) -> tuple[np.ndarray, np.ndarray]:
    """A measured supply trace ``(times [s], absolute pressures [Pa])`` as two checked arrays.

    Raises
    ------
    ValueError
        Unless the times are one strictly increasing 1-D array, and the pressures a
        finite, positive array of the same length.
    """
    supply_times, supply_pressures = (np.asarray(a, dtype=np.float64) for a in supply)
    if (supply_times.ndim != 1 or supply_times.shape != supply_pressures.shape
            or supply_times.size < 1):
        raise ValueError("supply must be (times, pressures): two 1-D arrays of the same length")
    if supply_times.size > 1 and np.any(np.diff(supply_times) <= 0.0):
        raise ValueError("supply times must increase strictly")
    if not (np.all(np.isfinite(supply_pressures)) and np.all(supply_pressures > 0.0)):
        raise ValueError("supply pressures must be finite and positive (absolute, Pa)")
    return supply_times, supply_pressures


def _supply_schedule(supply, grid: np.ndarray):
    """Supply pressure [Pa] held over each interval of ``grid``: the interval's mean of the
    linearly interpolated trace (exact for a linear trace), and its highest value."""
    supply_times, supply_pressures = checked_supply(supply)
    at = np.interp(grid, supply_times, supply_pressures)
    values = at.copy()
    values[:-1] = 0.5 * (at[:-1] + at[1:])
    inside = supply_pressures[(supply_times > grid[0]) & (supply_times < grid[-1])]
    return values, float(max(at.max(), inside.max() if inside.size else 0.0))


def delayed_commands(times: np.ndarray, commands: np.ndarray, delay: float,
                     before: float) -> np.ndarray:
    """A command held from each of ``times`` on, delayed by ``delay`` [s], per interval.

    Row ``k`` is the mean of the delayed signal ``c(t - delay)`` over
    ``[times[k], times[k + 1]]`` (the last row repeats the last command), where
    ``c`` is held from each sample to the next and is ``before`` ahead of the first:
    a shift in time that the loop, which holds one command per interval, applies
    without moving its instants, and that depends continuously on ``delay``.
    """
    times = np.asarray(times, dtype=np.float64)
    commands = np.asarray(commands, dtype=np.float64)
    if delay <= 0.0 or times.size < 2:
        return commands.copy()
    spans = np.diff(times)
    reach = delay + 1.0
    knots = np.concatenate([[times[0] - reach], times, [times[-1] + reach]])
    integral = np.concatenate([[-reach * before], [0.0], np.cumsum(commands[:-1] * spans),
                               [0.0]])
    integral[-1] = integral[-2] + reach * commands[-1]
    area = np.interp(times - delay, knots, integral)
    out = np.empty_like(commands)
    out[:-1] = np.diff(area) / spans
    out[-1] = out[-2] if commands.size > 1 else commands[-1]
    return out


def varying_delay_commands(times: np.ndarray, commands: np.ndarray, delays: np.ndarray,
                           before: float) -> np.ndarray:
    """:func:`delayed_commands` with a delay of its own for each change of the command.

    The change at ``times[k]`` (to ``commands[k]``, from ``commands[k - 1]`` or
    ``before``) arrives ``delays[k]`` [s] later, and no later change arrives before an
    earlier one (a change's arrival is the latest of its own and of those before it);
    row ``k`` is the mean of the arrived signal over ``[times[k], times[k + 1]]``, the last
    row repeating the last value.
    """
    times = np.asarray(times, dtype=np.float64)
    commands = np.asarray(commands, dtype=np.float64)
    if times.size < 2:
        return commands.copy()
    arrive = np.maximum.accumulate(times + np.asarray(delays, dtype=np.float64))
    reach = float(np.max(delays)) + 1.0
    knots = np.concatenate([[times[0] - reach], arrive, [max(arrive[-1], times[-1]) + reach]])
    values = np.concatenate([[before], commands])  # on [knots[j], knots[j + 1]]
    integral = np.concatenate([[0.0], np.cumsum(values * np.diff(knots))])
    area = np.interp(times, knots, integral)
    out = np.empty_like(commands)
    out[:-1] = np.diff(area) / np.diff(times)
    out[-1] = out[-2]
    return out


def regulator_commands(times: np.ndarray, commands: np.ndarray, regulator,
                       before: float) -> np.ndarray:
    """The set point a regulator acts on, per interval, from its recorded command signal:
    its set-point hysteresis and drift (:func:`pamsim.laws.regulator.set_point_play`, the
    band converted to volts through the set-point gain), then its dead time
    (:func:`delayed_commands`; with ``empty_dead_time_s``, each change delayed by
    ``dead_time_s + empty_dead_time_s exp(-p / empty_pressure_bar)``, ``p`` the set
    pressure held before it: :func:`varying_delay_commands`). The commands themselves
    when all are off."""
    from pamsim.laws.regulator import set_point_play, set_pressure

    commands = np.asarray(commands, dtype=np.float64)
    if regulator.hysteresis_bar > 0.0:
        half_width = 0.5 * regulator.hysteresis_bar / regulator.set_pressure_gain_bar_V
        commands = set_point_play(times, commands, half_width, regulator.drift_time_s, before)
    if regulator.empty_dead_time_s > 0.0:
        held = np.concatenate([[before], commands[:-1]])  # the set point before each change
        set_bar = np.array([set_pressure(u, regulator.set_pressure_gain, regulator.dead_zone_V,
                                         regulator.max_set_pressure) for u in held]) / BAR
        delays = regulator.dead_time_s + regulator.empty_dead_time_s * np.exp(
            -set_bar / regulator.empty_pressure_bar)
        return varying_delay_commands(times, commands, delays, before)
    if regulator.dead_time_s > 0.0:
        commands = delayed_commands(times, commands, regulator.dead_time_s, before)
    return commands


def _checked_times(times) -> np.ndarray:
    requested = np.asarray(times, dtype=np.float64)
    if requested.ndim != 1 or requested.size == 0 or not np.all(np.isfinite(requested)):
        raise ValueError("times must be a non-empty 1-D array of finite times [s]")
    if np.any(np.diff(requested) <= 0.0):
        raise ValueError("times must increase strictly")
    return requested


def simulate_rig(rig: RigParams, samples: int = 1001, *, times=None, supply=None,
                 commands=None, command_before: float | None = None,
                 delay_applied: bool = False, initial_state=None, method: str = "rk4",
                 engine: Literal["compiled", "reference"] = "compiled", rtol: float = 1e-8,
                 pressure_margin: float = 0.02) -> RigResult:
    """Simulate one rig test; by default the valve opens at t = 0 from the rig's start state.

    Parameters
    ----------
    rig : RigParams
        The test.
    samples : int
        Number of output samples, evenly spaced over ``[0, rig.duration_s]``
        (used when ``times`` is not given).
    times : array_like, optional
        Output times [s], strictly increasing, instead of the even grid. Without
        ``commands`` the valve opens at t = 0 and the run ends at ``times[-1]``
        (``rig.duration_s`` is not used); times before 0 give the start state.
        With ``commands`` the run starts at ``times[0]``.
    supply : (array_like, array_like), optional
        A measured supply pressure ``(times [s], pressures [Pa, absolute])``,
        linearly interpolated and held beyond its ends (each sample interval holds
        its mean), instead of the constant ``rig.pneumatics.supply_pressure``.
    commands : array_like, optional
        The valve command [-] in [-1, 1] at each of ``times``, held to the next
        sample (a recorded proportional valve), or the regulator's set point [V];
        default from t = 0 the valve fully open (1, the paper's test) or the
        regulator's ``command_V``.
    command_before : float, optional
        The command before the first sample, which a regulator's dead time brings
        into the first intervals; default the first command (at rest before the
        record), 0 for the default step at t = 0.
    delay_applied : bool
        The commands have been through the regulator's dead time and set-point
        hysteresis already (:func:`regulator_commands` over a longer record): do not
        apply them again.
    initial_state : array_like, optional
        The state at the start (:data:`pamsim.plants.rig.STATE_NAMES`); default
        :func:`rest_state` at the rig's start pressure.
    method : str
        Tableau of the compiled engine (a key of :data:`pamsim.engine.TABLEAUS`),
        stepped at most ``rig.time_step_s``.
    engine : {"compiled", "reference"}
        The compiled fixed-step loop, or ``solve_ivp`` (RK45) between samples.
    rtol : float
        Relative tolerance of the reference engine.
    pressure_margin : float
        Fraction above supply pressure at which the muscle pressure is a failure.

    Returns
    -------
    RigResult
        At the requested times (or the grid).

    Raises
    ------
    ValueError
        For times that do not increase, commands that do not match them, a bad
        supply trace, or a start state that does not exist.
    RigSimulationError
        If the integration leaves the model's validity (a
        :class:`~pamsim.run.simulation.SimulationError`, so a RuntimeError).
    """
    p = plant.pack(rig)
    regulator = rig.regulator
    if commands is None:
        requested = (np.linspace(0.0, rig.duration_s, samples) if times is None
                     else _checked_times(times))
        after = requested > 0.0
        grid = np.concatenate([[0.0], requested[after]])
        table_commands = np.full(grid.size, 1.0 if regulator is None else regulator.command_V)
        before = 0.0
    else:
        if times is None:
            raise ValueError("commands need their sample times (times=...)")
        requested = _checked_times(times)
        table_commands = np.asarray(commands, dtype=np.float64)
        if table_commands.shape != requested.shape:
            raise ValueError(f"commands must have one value per time; got "
                             f"{table_commands.shape} for {requested.shape} times")
        if regulator is None and not (np.all(np.isfinite(table_commands))
                                      and np.all(np.abs(table_commands) <= 1.0)):
            raise ValueError("valve commands must be finite and lie in [-1, 1]")
        if regulator is not None and not (
                np.all(np.isfinite(table_commands)) and np.all(table_commands >= 0.0)
                and np.all(table_commands <= regulator.command_range_V)):
            raise ValueError(f"regulator set points must be finite and lie in [0, "
                             f"{regulator.command_range_V:g}] V (regulator.command_range_V)")
        after = np.ones(requested.size, dtype=bool)
        grid = requested
        before = float(table_commands[0]) if command_before is None else float(command_before)
    if regulator is not None and not delay_applied:
        table_commands = regulator_commands(grid, table_commands, regulator, before)
    if initial_state is None:
        x0 = rest_state(rig, p=p)
    else:
        x0 = np.array(initial_state, dtype=np.float64)
        if x0.shape != (plant.N_STATES,):
            raise ValueError(f"initial_state must have {plant.N_STATES} entries "
                             f"({', '.join(plant.STATE_NAMES)})")
    m = grid.size - 1
    if supply is None:
        slots, values = np.zeros(0, dtype=np.int64), np.zeros((m + 1, 0))
    else:
        column, highest = _supply_schedule(supply, grid)
        slots, values = np.array([plant.P_SUPPLY], dtype=np.int64), column[:, None].copy()
        p[plant.PRESSURE_LIMIT] = max(p[plant.P_SUPPLY], highest)
    if m == 0:
        states, run_commands = x0[None, :].copy(), table.pack(table_commands).reshape(-1, 2)
        stats = {}
    else:
        # the step stays below the regulator's fastest lag (RK4 is stable to 2.8 of it)
        steps, dts = steps_of(grid, min(rig.time_step_s, plant.fastest_time_constant(p)))
        run = PreparedRun(x0, p, p, grid, steps, dts, np.zeros((m + 1, 3)),
                          table.pack(table_commands), table.initial_state(), table.KIND, slots,
                          values, np.zeros((0, plant.N_MEASUREMENTS)),
                          np.zeros(plant.N_MEASUREMENTS), 0, float(pressure_margin),
                          plant=plant.KIND)
        try:
            result = run_prepared(run, method, engine=engine, rtol=rtol, closed_loop=False)
        except SimulationError as error:
            raise RigSimulationError(rig.name, error.reason, error.time, error.state) from None
        states, run_commands, stats = result.states, result.commands, result.stats

    def refine(k):  # interval k again, sampled at each of its physics steps
        if m == 0 or steps[k] < 2:
            return None
        fine = grid[k] + dts[k] * np.arange(steps[k] + 1)
        fine[-1] = grid[k + 1]
        sub = PreparedRun(states[k].copy(), p, p, fine, np.ones(steps[k], dtype=np.int64),
                          np.diff(fine), np.zeros((fine.size, 3)),
                          table.pack(np.full(fine.size, table_commands[k])),
                          table.initial_state(), table.KIND, slots,
                          np.repeat(values[k:k + 1], fine.size, axis=0),
                          np.zeros((0, plant.N_MEASUREMENTS)), np.zeros(plant.N_MEASUREMENTS),
                          0, float(pressure_margin), plant=plant.KIND)
        try:
            again = run_prepared(sub, method, engine="compiled", closed_loop=False)
        except SimulationError:
            return None
        return fine, again.states, again.commands

    lift = lift_off_time(grid, states, run_commands, p, refine=refine)
    if commands is None and not np.all(after):  # the rows before the valve opens: the start
        full = np.repeat(x0[None, :], requested.size, axis=0)
        full[after] = states[1:]
        full_commands = np.zeros((requested.size, 2))
        full_commands[after] = run_commands[1:]
        if requested[~after][-1] == 0.0:
            full_commands[np.flatnonzero(~after)[-1]] = run_commands[0]
        states, run_commands = full, full_commands
    eps = np.ascontiguousarray(states[:, plant.EPS])
    return RigResult(requested, eps, rig.muscle.rest_length * (1.0 - eps),
                     np.ascontiguousarray(states[:, plant.PRESSURE]), lift, states,
                     run_commands, p, engine, stats)


def paper_rig_tests(pneumatics: PneumaticParams | None = None) -> list[RigParams]:
    """The three tests of Section III: 30 kg at 4 bar, 20 kg at 3 bar, 1.5 kg at 5 bar.

    The quoted supply pressures are read as gauge, like the knee's 6 bar (see
    :class:`~pamsim.params.PneumaticParams`). The second muscle's radius and braid
    are not given; it takes the first's (7 mm, 20 deg, k = 1.3).
    """
    base = pneumatics or PneumaticParams()
    tests = []
    for name, load, quoted_bar in (("30 kg at 4 bar gauge", 30.0, 4.0),
                                   ("20 kg at 3 bar gauge", 20.0, 3.0),
                                   ("1.5 kg at 5 bar gauge", 1.5, 5.0)):
        gas = base.model_copy(update={"supply_pressure_bar_abs":
                                      quoted_bar + base.atmospheric_pressure_bar_abs})
        tests.append(RigParams(name=name, load_kg=load, pneumatics=gas))
    return tests
