"""Many closed-loop runs at once: ``simulate_batch``, parallel over cores.

The runs share a duration, control period, step and method; each has its own
plant parameters, PID gains and reference. Python validates and packs them
into arrays once; one compiled kernel runs them in parallel (a compiled part per
thread, without the GIL: :mod:`pamsim.engine.parts`)
and returns Table II metrics per run, and the trajectories on request.
"""
from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pamsim.engine.dispatch import kernel
from pamsim.engine.parts import default_threads
from pamsim.params import (
    DEFAULT_DURATION_S,
    DEFAULT_PRESSURE_MARGIN,
    DEFAULT_TIME_STEP_S,
    KneeParams,
    StartParams,
)
from pamsim.run.simulation import plant_module, prepare_closed_loop, resolve_method

METRIC_NAMES = ("rmse_deg", "mae_deg", "nrmse_pct")


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Metrics of every run of a batch; failed runs are listed, never silently NaN.

    Attributes
    ----------
    metrics : ndarray (n, 3)
        ``rmse_deg, mae_deg, nrmse_pct`` per run (NaN only where ``failed`` is True,
        or NRMSE for a constant reference).
    failed : ndarray of bool (n,)
        Runs that stopped on a numerical failure.
    messages : list of str
        One message per failed run, with its index, time and reason.
    time, trajectories : ndarray or None
        Control-instant times (m + 1,) and states (n, m + 1, 8), if asked for.
    commands : ndarray or None
        The commands applied (n, m + 1, 2), if trajectories were asked for.
    wall_time_s : float
        Time spent in the compiled kernel (in the loop, for a Python policy's runs).
    run_seconds : ndarray or None
        Each run's share of that time on one thread [s]: the wall time times the threads
        over the runs (a Python policy's runs, one after the other: each run's own).
    """

    metrics: np.ndarray
    failed: np.ndarray
    messages: list
    time: np.ndarray
    trajectories: np.ndarray | None
    wall_time_s: float
    threads: int
    commands: np.ndarray | None = None
    run_seconds: np.ndarray | None = None

    def to_pandas(self):
        """One row per run: the metrics and a ``failed`` flag."""
        import pandas as pd

        frame = pd.DataFrame(self.metrics, columns=list(METRIC_NAMES))
        frame["failed"] = self.failed
        return frame


def _broadcast(items, n: int, what: str) -> list:
    if isinstance(items, Sequence) and not isinstance(items, (str, bytes)):
        items = list(items)
        if len(items) != n:
            raise ValueError(f"{what}: expected 1 or {n} items, got {len(items)}")
        return items
    return [items] * n


def simulate_batch(plants, controllers, references, *, duration: float = DEFAULT_DURATION_S,
                   time_step: float = DEFAULT_TIME_STEP_S, method: str = "rk4", start=None,
                   pressure_margin: float = DEFAULT_PRESSURE_MARGIN, trajectories: bool = False,
                   threads: int | None = None, models=None, disturbances=None) -> BatchResult:
    """Run many closed loops in parallel.

    Parameters
    ----------
    plants : KneeParams or sequence of KneeParams
        One plant for all runs, or one per run.
    controllers : controller parameter set or sequence of them
        Likewise; all of one kind (:data:`pamsim.controllers.CONTROLLERS`) and one
        sample rate.
    references : reference or sequence of references
        Likewise (see :mod:`pamsim.references`).
    duration, time_step, method, pressure_margin
        As in :func:`~pamsim.run.simulation.simulate`.
    start : StartParams or sequence of StartParams, optional
        Start of each run (default: at rest at the reference's first value). For a plant
        other than the knee, the tracked coordinates' start values [SI] (a float, or an
        array of one per coordinate), or a sequence of those, one per run.
    trajectories : bool
        Also return every run's states and commands at the control instants
        (n x (m+1) x 8 floats: mind the memory for large batches).
    threads : int, optional
        Threads the runs are split over (default: the cores available to the
        process; never more than the runs). Each runs a compiled part of the batch
        without the GIL.
    models : KneeParams or sequence, optional
        The controllers' models of the plants (default: each run's plant).
    disturbances : Disturbances or sequence, optional
        Each run's disturbances (all of the same shape: the same sections).

    Returns
    -------
    BatchResult
    """
    def as_list(v):
        return isinstance(v, Sequence) and not isinstance(v, (str, bytes))

    lengths = [len(v) for v in (plants, controllers, references, start, models, disturbances)
               if as_list(v)]
    n = max(lengths, default=1)
    plants = _broadcast(plants, n, "plants")
    controllers = _broadcast(controllers, n, "controllers")
    references = _broadcast(references, n, "references")
    starts = _broadcast(start if start is not None else StartParams(), n, "start")
    models = _broadcast(models, n, "models")
    disturbances = _broadcast(disturbances, n, "disturbances")
    rates = {c.sample_rate_hz for c in controllers}
    if len(rates) != 1:
        raise ValueError(f"all controllers of a batch must share the sample rate; got {rates}")
    kinds = {c.kind for c in controllers}
    if len(kinds) != 1:
        raise ValueError(f"all controllers of a batch must be of one kind; got {sorted(kinds)}")
    tableau = resolve_method(method)

    runs = []
    cache: dict = {}
    for i in range(n):
        st = starts[i]
        knee_start = isinstance(plants[i], KneeParams)  # another plant starts by its module
        if isinstance(st, StartParams):
            angle = None if st.angle_deg is None else math.radians(st.angle_deg)
        else:  # another plant's start values, SI
            angle, knee_start = st, False
        try:
            run = prepare_closed_loop(
                plants[i], controllers[i], references[i], duration=duration, time_step=time_step,
                start_angle=angle,
                mean_gauge_pressure=st.mean_gauge_pressure(plants[i]) if knee_start else None,
                model=models[i], disturbances=disturbances[i], pressure_margin=pressure_margin,
                cache=cache)
        except ValueError as error:
            raise ValueError(f"run {i}: {error}") from None
        runs.append(run)
    first = runs[0]
    if len({run.plant for run in runs}) != 1:
        raise ValueError("all plants of a batch must be of one kind")
    spec = plant_module(first.plant).SPEC
    if first.policy is not None:  # a Python policy: its runs one after the other
        return _policy_batch(runs, tableau, spec, trajectories)
    laws = {run.rhs for run in runs}
    m = first.times.size - 1
    x0 = np.stack([r.x0 for r in runs])
    params = np.stack([r.p for r in runs])
    model_params = np.stack([r.model for r in runs])
    index_of: dict[int, int] = {}  # runs that share a reference share its samples
    shared = []
    for r in runs:
        if id(r.reference) not in index_of:
            index_of[id(r.reference)] = len(shared)
            shared.append(r.reference)
    reference_index = np.array([index_of[id(r.reference)] for r in runs], dtype=np.int64)
    reference_samples = np.stack(shared)
    # read-only, as a single run's reference: the kernels then share run_loop's compiled code
    reference_samples.flags.writeable = False
    widths = {r.gains.size for r in runs}
    gains = np.zeros((n, max(widths)))
    for i, r in enumerate(runs):
        gains[i, : r.gains.size] = r.gains
    controller_states = np.stack([r.controller_state for r in runs])
    shapes = {(r.schedule_slots.tobytes(), r.noise.shape, r.delay, r.quantum.tobytes())
              for r in runs}
    if len(shapes) != 1:
        raise ValueError("all runs of a batch must have disturbances of the same kinds (the "
                         "same schedules, noise, quantisation and delay)")
    schedule_values = np.stack([r.schedule_values for r in runs])
    noise = np.stack([r.noise for r in runs])

    n_states, n_inputs = spec.n_states, spec.n_commands
    keep_states = np.empty((n, m + 1, n_states) if trajectories else (1, 1, n_states))
    keep_commands = np.empty((n, m + 1, n_inputs) if trajectories else (1, 1, n_inputs))
    metrics = np.empty((n, 3))
    codes = np.zeros(n, dtype=np.int64)
    failed_times = np.zeros(n)
    if len(laws) == 1:
        module = kernel(first.plant, laws.pop(), first.controller, tableau)
    else:  # mixed flow laws: the dispatching right-hand side
        module = kernel(first.plant, "rhs_into", first.controller, tableau)
    started = _time.perf_counter()
    used = module.run_batch(x0, params, model_params, first.times, first.steps, first.dts,
                            tableau.a, tableau.b, tableau.c, reference_samples, reference_index,
                            gains, controller_states, first.schedule_slots, schedule_values,
                            noise, first.quantum, first.delay, pressure_margin, trajectories,
                            keep_states, keep_commands, metrics, codes, failed_times,
                            threads=threads)
    wall = _time.perf_counter() - started
    failed = codes != 0
    messages = [f"run {i}: failed at t = {failed_times[i]:.6g} s: "
                f"{spec.failures[int(codes[i])]}" for i in np.flatnonzero(failed)]
    return BatchResult(metrics, failed, messages, first.times,
                       keep_states if trajectories else None, wall, used,
                       keep_commands if trajectories else None,
                       np.full(n, wall * used / n))


def _policy_batch(runs, tableau, spec, trajectories: bool) -> BatchResult:
    """The runs of a Python policy (:func:`pamsim.run.policy.run_policy`), one after the
    other, as a batch's result; a numerical failure fails its run, an error of the policy
    (what it returned, or raised) the batch, as a compiled controller's error would."""
    from pamsim.controllers.python_policy import make_policy
    from pamsim.run.policy import run_policy
    from pamsim.run.simulation import SimulationError

    n, first = len(runs), runs[0]
    m = first.times.size - 1
    keep_states = np.full((n, m + 1, spec.n_states) if trajectories else (1, 1, spec.n_states),
                          np.nan)
    keep_commands = np.full((n, m + 1, spec.n_commands) if trajectories
                            else (1, 1, spec.n_commands), np.nan)
    metrics = np.full((n, 3), np.nan)
    failed = np.zeros(n, dtype=bool)
    messages, seconds = [], np.zeros(n)
    started = _time.perf_counter()
    for i, run in enumerate(runs):
        try:
            result = run_policy(run, make_policy(run.policy), tableau)
        except SimulationError as error:
            failed[i] = True
            messages.append(f"run {i}: {error}")
            continue
        except ValueError as error:
            raise ValueError(f"run {i}: {error}") from None
        seconds[i] = result.stats["wall_time_s"]
        m_i = result.metrics()
        values = ((m_i.rmse_deg, m_i.mae_deg, m_i.nrmse_pct) if hasattr(m_i, "rmse_deg")
                  else (m_i.rmse, m_i.max_abs_error, m_i.nrmse_pct))
        metrics[i] = [np.nan if v is None else v for v in values]
        if trajectories:
            keep_states[i], keep_commands[i] = result.states, result.commands
    return BatchResult(metrics, failed, messages, first.times,
                       keep_states if trajectories else None, _time.perf_counter() - started,
                       1, keep_commands if trajectories else None, seconds)


__all__ = ["BatchResult", "METRIC_NAMES", "simulate_batch", "default_threads"]
