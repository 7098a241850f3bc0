"""``simulate_open_loop``: the knee under a given valve command (no controller).

The command is a sampled signal held between its samples, as a data logger records
it; the run starts at rest at a given angle with pressures that hold the joint
there (:func:`pamsim.run.simulation.equilibrium_state`), so a record that begins at rest
can be replayed through the model. Each sample interval is integrated by a whole
number of equal steps of at most ``time_step`` (the fewest whose size does not
exceed it; a ratio within 1e-6 of a whole number counts as whole, so timestamp
jitter does not add a step): data sampled every 1 ms with a 0.25 ms step are
integrated with exactly four steps per sample, and unevenly sampled data are
honoured interval by interval without resampling the command. The command table
is a controller (:mod:`pamsim.controllers.table`) on the one loop of
:mod:`pamsim.engine.loop`. This is what :mod:`pamsim.identify.dynamic` fits a knee to.
"""
from __future__ import annotations

from typing import Literal

import numpy as np

from pamsim.controllers import table
from pamsim.engine.tableau import ButcherTableau
from pamsim.params import DEFAULT_PRESSURE_MARGIN, DEFAULT_TIME_STEP_S, KneeParams, StartParams
from pamsim.plants.knee import N_STATES, STATE_NAMES, pack
from pamsim.run.result import SimulationResult
from pamsim.run.simulation import (
    PreparedRun,
    equilibrium_state,
    no_disturbances,
    run_prepared,
    steps_of,
)

#: An open-loop run is a :class:`~pamsim.run.result.SimulationResult` without a reference.
OpenLoopResult = SimulationResult


def _checked_inputs(times, commands) -> tuple[np.ndarray, np.ndarray]:
    times = np.ascontiguousarray(times, dtype=np.float64)
    commands = np.ascontiguousarray(commands, dtype=np.float64)
    if times.ndim != 1 or times.size < 2:
        raise ValueError("times must be a 1-D array of at least two sample times [s]")
    if commands.shape[:1] != times.shape or commands.ndim > 2 or (
            commands.ndim == 2 and commands.shape[1] not in (1, 2)):
        raise ValueError(f"commands must have one value (or one per valve: two) per sample "
                         f"time; got {commands.shape} for {times.shape} times")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(commands))):
        raise ValueError("times and commands must be finite")
    if np.any(np.diff(times) <= 0.0):
        i = int(np.flatnonzero(np.diff(times) <= 0.0)[0])
        raise ValueError(f"times must increase strictly; sample {i + 1} ({times[i + 1]:.9g} s) "
                         f"does not follow sample {i} ({times[i]:.9g} s)")
    if np.any(np.abs(commands) > 1.0):
        i = int(np.argmax(np.abs(commands)))
        raise ValueError(f"commands must lie in [-1, 1]; sample {i} is {commands[i]:.6g}")
    return times, commands


def simulate_open_loop(plant: KneeParams, times, commands, *, start_angle: float | None = None,
                       mean_gauge_pressure: float | None = None, initial_state=None,
                       time_step: float = DEFAULT_TIME_STEP_S, method: str | ButcherTableau = "rk4",
                       engine: Literal["compiled", "reference"] = "compiled",
                       rtol: float = 1e-8, atol=None, ivp_method: str = "RK45",
                       pressure_margin: float = DEFAULT_PRESSURE_MARGIN) -> OpenLoopResult:
    """Simulate the knee under a valve command held between its samples.

    Parameters
    ----------
    plant : KneeParams
        The plant.
    times : array_like (m + 1,)
        Sample times [s], strictly increasing; the run starts at ``times[0]``.
    commands : array_like (m + 1,) or (m + 1, 2)
        Valve command [-] in [-1, 1] from each sample time on (the last is not used);
        two columns for the two 3/3 valves of ``valve.layout = "3/3-pair"``.
    start_angle : float
        Angle [rad] at which the run starts at rest, with pressures that hold it
        (:func:`~pamsim.run.simulation.equilibrium_state`); required unless
        ``initial_state`` is given.
    mean_gauge_pressure : float or None
        Mean gauge pressure of the two muscles at the start [Pa]; None for half the
        supply's gauge pressure.
    initial_state : array_like, optional
        A full initial state instead of the rest state.
    time_step : float
        Largest physics step [s] of the compiled engine; each sample interval is a
        whole number of equal steps no larger than this.
    method : str or ButcherTableau
        Tableau of the compiled engine, run by the generic stepper.
    engine : {"compiled", "reference"}
        The compiled fixed-step kernel, or solve_ivp between samples.
    rtol, atol, ivp_method
        Tolerances and method of the reference engine.
    pressure_margin : float
        Fraction above supply pressure at which a muscle pressure is a failure.

    Returns
    -------
    OpenLoopResult

    Raises
    ------
    SimulationError
        If the state becomes non-finite, a pressure leaves (0, supply] (with the
        margin), or a muscle is stretched past its rest length; with the time and
        the named state.
    ValueError
        For bad times or commands, or when no rest state exists at the start angle.
    """
    times, commands = _checked_inputs(times, commands)
    if not (np.isfinite(time_step) and time_step > 0.0):
        raise ValueError(f"time_step must be a positive number of seconds; got {time_step}")
    p = pack(plant)
    if initial_state is not None:
        x0 = np.array(initial_state, dtype=np.float64)
        if x0.shape != (N_STATES,):
            raise ValueError(f"initial_state must have {N_STATES} entries "
                             f"({', '.join(STATE_NAMES)})")
    else:
        if start_angle is None:
            raise ValueError("give start_angle (or initial_state)")
        if mean_gauge_pressure is None:
            mean_gauge_pressure = StartParams().mean_gauge_pressure(plant)
        x0 = equilibrium_state(plant, float(start_angle), float(mean_gauge_pressure))
    steps, dts = steps_of(times, float(time_step))
    m = times.size - 1
    slots, values, noise, quantum, delay = no_disturbances(m)
    run = PreparedRun(x0, p, p, times, steps, dts, np.zeros((m + 1, 3)), table.pack(commands),
                      table.initial_state(), "table", slots, values, noise, quantum, delay,
                      float(pressure_margin))
    result = run_prepared(run, method, engine=engine, rtol=rtol, atol=atol,
                          ivp_method=ivp_method, closed_loop=False)
    if engine == "compiled":
        result.stats["max_time_step_s"] = result.stats.pop("time_step_s")
    return result
