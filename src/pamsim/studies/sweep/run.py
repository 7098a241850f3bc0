"""Running a sweep: chunks of runs, in-process or on a Dask cluster, into the sweep folder.

:func:`run_sweep` locks and claims the folder, runs the runs missing from its results in
chunks (:func:`run_chunk`, one call of :func:`pamsim.run.batch.simulate_batch` each) and writes
the summary and, once the sweep is complete, the figure.
"""
from __future__ import annotations

import dataclasses
import math
import re
import sys
import threading
import time as _time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from pamsim.config_io import ConfigError
from pamsim.io import atomic_write_text, json_text
from pamsim.metrics import saturation_share
from pamsim.scenarios import Scenario
from pamsim.scenarios.plant import PlantScenario
from pamsim.studies.sweep.spec import Sweep
from pamsim.studies.sweep.store import (
    FAILED_INDEX,
    FIGURE_FILE,
    RESULTS_FILE,
    SPEC_FILE,
    SUMMARY_FILE,
    _append,
    _claim_folder,
    _lock_folder,
    _open_results,
    _unlock,
)
from pamsim.studies.sweep.summary import SweepSummary, _best, _percentiles, _plain, _read_results

DEFAULT_CHUNK_SIZE = 64
INVALID_PREFIX, CANNOT_RUN_PREFIX = "invalid scenario: ", "cannot run: "
#: Most control instants x runs of one batch: a chunk keeps its runs' trajectories (80 bytes
#: an instant) for the air and valve columns, so a larger chunk is run in parts.
MAX_TRAJECTORY_ROWS = 2_000_000
#: Plain progress lines (stderr not a terminal): one per tenth of the sweep, and one at
#: least every PROGRESS_INTERVAL_S seconds while chunks complete.
PROGRESS_INTERVAL_S = 30.0


# --------------------------------------------------------------------------- running chunks


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Runs that one call of :func:`simulate_batch` can take, or rows already decided.

    ``scenarios`` share everything ``simulate_batch`` needs shared; a chunk of runs whose
    scenario was invalid has no scenarios and its ``rows`` already.
    """

    runs: tuple[int, ...]
    scenarios: tuple[Scenario, ...] = ()
    rows: tuple[tuple, ...] = ()
    threads: int | None = None


_KERNEL_LOCK = threading.Lock()  # one batch at a time per process: each uses every core
_RUN_PREFIX = re.compile(r"^run \d+: ")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def failed_row(run: int, message: str) -> tuple:
    """The row of a run that failed or could not run: no metrics, ``failed`` True."""
    return (run, math.nan, math.nan, math.nan, math.nan, math.nan, None, True, message)


def run_row(run: int, scenario: Scenario, batch, j: int) -> tuple:
    """The row of run ``run``, the ``j``-th of ``batch`` (run with trajectories).

    The metrics are the batch's; ``air_use_NL``, ``valve_saturation_pct`` and
    ``oscillating`` come from the row ``pamsim compare`` writes for it
    (:func:`pamsim.studies.compare.metrics_row`): ``oscillating`` is the verdict of
    :func:`pamsim.checks.diagnostics.oscillation`, the one ``pamsim run`` reports, None
    (an empty cell) when the run is too short to judge.
    """
    from pamsim.studies.compare import Run, metrics_row

    if isinstance(scenario, PlantScenario):  # air and oscillation are the knee's measures
        return (run, *(float(v) for v in batch.metrics[j]), math.nan,
                saturation_share(batch.commands[j]), None, False, "")
    compared = metrics_row(Run("", "", "", scenario), batch, j)
    return (run, *(float(v) for v in batch.metrics[j]), float(compared["air_use_NL"]),
            float(compared["valve_saturation_pct"]), compared["oscillating"], False, "")


def run_chunk(chunk: Chunk) -> list[tuple]:
    """Simulate a chunk: ``(run, rmse_deg, mae_deg, nrmse_pct, air_use_NL,
    valve_saturation_pct, oscillating, failed, message)`` per run.

    Runs on a Dask worker as well as in-process. A chunk that
    :func:`~pamsim.run.batch.simulate_batch` refuses as a whole (a run that cannot start at
    rest, a duration that is not a whole number of control periods) is run one by one so
    that only the runs at fault are recorded as failed. A chunk whose trajectories would
    exceed :data:`MAX_TRAJECTORY_ROWS` instants is run in halves.
    """
    from pamsim.run.batch import simulate_batch

    if not chunk.scenarios:
        return list(chunk.rows)
    first = chunk.scenarios[0].simulation
    instants = first.duration_s * chunk.scenarios[0].controller.sample_rate_hz + 1.0
    if len(chunk.runs) > 1 and len(chunk.runs) * instants > MAX_TRAJECTORY_ROWS:
        half = len(chunk.runs) // 2
        return [row for part in (slice(None, half), slice(half, None))
                for row in run_chunk(Chunk(chunk.runs[part], chunk.scenarios[part],
                                           threads=chunk.threads))]
    try:
        with _KERNEL_LOCK:
            if isinstance(chunk.scenarios[0], PlantScenario):
                result = simulate_batch(
                    [s.plant for s in chunk.scenarios], [s.controller for s in chunk.scenarios],
                    [s.references() for s in chunk.scenarios],
                    start=[s.start_values() for s in chunk.scenarios],
                    duration=first.duration_s, time_step=first.time_step_s,
                    method=first.method, pressure_margin=first.pressure_margin,
                    threads=chunk.threads, trajectories=True)
            else:
                result = simulate_batch(
                    [s.plant for s in chunk.scenarios], [s.controller for s in chunk.scenarios],
                    [s.reference for s in chunk.scenarios], start=[s.start for s in chunk.scenarios],
                    duration=first.duration_s, time_step=first.time_step_s, method=first.method,
                    pressure_margin=first.pressure_margin, threads=chunk.threads,
                    trajectories=True, models=[s.controller_model() for s in chunk.scenarios],
                    disturbances=[s.active_disturbances() for s in chunk.scenarios])
    except ValueError as error:
        if len(chunk.runs) == 1:
            message = CANNOT_RUN_PREFIX + _RUN_PREFIX.sub("", _one_line(error))
            return [failed_row(chunk.runs[0], message)]
        rows = []
        for run, scenario in zip(chunk.runs, chunk.scenarios):
            rows += run_chunk(Chunk((run,), (scenario,), threads=chunk.threads))
        return rows
    messages = dict(zip(np.flatnonzero(result.failed).tolist(), result.messages))
    rows = []
    for i, (run, scenario) in enumerate(zip(chunk.runs, chunk.scenarios)):
        if result.failed[i]:
            rows.append(failed_row(run, _one_line(_RUN_PREFIX.sub("", messages[i]))))
        else:
            rows.append(run_row(run, scenario, result, i))
    return rows


def _group_key(scenario: Scenario) -> tuple:
    s = scenario.simulation
    return (s.duration_s, s.time_step_s, s.method, s.pressure_margin, *scenario.batch_key())


def _chunks(sweep: Sweep, runs: Iterable[int], chunk_size: int,
            threads: int | None) -> Iterator[Chunk]:
    """Chunks of ``runs`` (validated one by one, grouped by what a batch must share)."""
    groups: dict[tuple, list[tuple[int, Scenario]]] = {}
    invalid: list[tuple] = []
    for run in runs:
        try:
            scenario = sweep.scenario(run)
        except ConfigError as error:
            message = INVALID_PREFIX + _one_line("; ".join(error.problems))
            invalid.append(failed_row(run, message))
            if len(invalid) == chunk_size:
                yield Chunk(tuple(r[0] for r in invalid), rows=tuple(invalid))
                invalid = []
            continue
        bucket = groups.setdefault(_group_key(scenario), [])
        bucket.append((run, scenario))
        if len(bucket) == chunk_size:
            yield Chunk(tuple(r for r, _ in bucket), tuple(s for _, s in bucket), threads=threads)
            bucket.clear()
    if invalid:
        yield Chunk(tuple(r[0] for r in invalid), rows=tuple(invalid))
    for bucket in groups.values():
        if bucket:
            yield Chunk(tuple(r for r, _ in bucket), tuple(s for _, s in bucket), threads=threads)


def _run_local(chunks: Iterable[Chunk]) -> Iterator[list[tuple]]:
    for chunk in chunks:
        yield run_chunk(chunk)


def _connect(address: str):
    """A ``distributed.Client`` of the scheduler at ``address``."""
    try:
        from distributed import Client
    except ImportError:
        raise ImportError("running a sweep on a Dask cluster (--scheduler) needs dask and "
                          "distributed: pip install 'pamsim[dask]', or from a clone "
                          "pip install -e '.[dask]'") from None
    try:
        return Client(address)
    except OSError as error:
        raise OSError(f"cannot connect to the Dask scheduler at {address}: {error}") from None


def _run_dask(chunks: Iterable[Chunk], client) -> Iterator[list[tuple]]:
    """Results of ``chunks`` run on the cluster of ``client``, as they complete.

    At most twice as many chunks as the cluster has worker threads are in flight, so a
    large sweep never sits whole in the scheduler's memory.
    """
    from distributed import as_completed

    window = max(2, 2 * sum(client.nthreads().values()))
    source = iter(chunks)
    futures = as_completed()
    ready: list[list[tuple]] = []

    def fill():
        while futures.count() < window:
            chunk = next(source, None)
            if chunk is None:
                return
            if chunk.scenarios:
                futures.add(client.submit(run_chunk, chunk, pure=False))
            else:
                ready.append(list(chunk.rows))

    fill()
    while ready or not futures.is_empty():
        while ready:
            yield ready.pop(0)
        if futures.is_empty():
            fill()
            continue
        future = next(futures)
        rows = future.result()
        future.release()
        yield rows
        fill()


def run_sweep(sweep: Sweep, out: str | Path, *, scheduler: str | None = None,
              chunk_size: int = DEFAULT_CHUNK_SIZE, max_runs: int | None = None,
              threads: int | None = None, progress: bool = False,
              figure: bool = True) -> SweepSummary:
    """Run the runs of ``sweep`` missing from the folder ``out``, appending their results.

    Parameters
    ----------
    sweep : Sweep
        From :func:`load_sweep`.
    out : path
        Output folder: ``sweep.json``, ``results.csv``, ``summary.json`` and, once the
        sweep is complete, ``nrmse.png``. A folder of another sweep is refused.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (``tcp://host:8786``); None runs the
        chunks in this process.
    chunk_size : int
        Runs per call of :func:`~pamsim.run.batch.simulate_batch`, and per append.
    max_runs : int, optional
        Run at most this many of the missing runs, then stop (a later call continues).
    threads : int, optional
        Threads of the batch kernel (default: every core of the process or worker).
    progress : bool
        Show progress on stderr: a bar when stderr is a terminal, else plain lines (one
        per tenth of the sweep, and one at least every 30 s while chunks complete) with
        the runs done of the total, the failures and an estimate of the time left.
    figure : bool
        Write ``nrmse.png`` once the sweep is complete.

    Returns
    -------
    SweepSummary

    Raises
    ------
    ValueError
        If ``out`` holds another sweep or its results file is damaged beyond an
        interrupted last line, or an option is out of range.
    ImportError
        If ``scheduler`` is given and dask.distributed is not installed.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1; got {chunk_size}")
    if max_runs is not None and max_runs < 0:
        raise ValueError(f"max_runs must be at least 0; got {max_runs}")
    started = _time.perf_counter()
    out = Path(out)
    client = None if scheduler is None else _connect(scheduler)  # fail before writing anything
    lock = None
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = _lock_folder(out)
        _claim_folder(sweep, out)
        results_path = out / RESULTS_FILE
        file, done_before, dropped = _open_results(results_path, sweep)
    except BaseException:
        if client is not None:
            client.close()
        _unlock(lock)
        raise
    try:
        return _run_claimed(sweep, out, file, done_before, dropped, client, started,
                            chunk_size=chunk_size, max_runs=max_runs, threads=threads,
                            progress=progress, figure=figure, scheduler=scheduler)
    finally:
        _unlock(lock)


def _run_claimed(sweep, out, file, done_before, dropped, client, started, *, chunk_size,
                 max_runs, threads, progress, figure, scheduler) -> SweepSummary:
    """The part of :func:`run_sweep` that runs once the folder is locked and claimed."""
    results_path = out / RESULTS_FILE
    pending = [run for run in range(sweep.n_runs) if run not in done_before]
    if max_runs is not None:
        pending = pending[:max_runs]
    bar = _progress_bar(sweep, len(done_before), len(pending), progress)
    done = failed_now = 0
    try:
        chunks = _chunks(sweep, pending, chunk_size, threads)
        results = _run_local(chunks) if client is None else _run_dask(chunks, client)
        for rows in results:
            _append(file, sweep, rows)
            done += len(rows)
            failed_now += sum(1 for row in rows if row[FAILED_INDEX])
            if bar is not None:
                bar.set_postfix(failed=failed_now, refresh=False)
                bar.update(len(rows))
    finally:
        file.close()
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
    frame = _read_results(results_path, sweep)
    files = [SPEC_FILE, RESULTS_FILE, SUMMARY_FILE]
    complete = len(frame) == sweep.n_runs
    if figure and complete and (~frame["failed"]).any():
        from pamsim.plots import save_figure
        from pamsim.plots.sweep import plot_sweep

        save_figure(plot_sweep(frame, sweep), out / FIGURE_FILE)
        files.append(FIGURE_FILE)
    summary = SweepSummary(
        name=sweep.name, out=str(out), runs=sweep.n_runs, done=done, skipped=len(done_before),
        completed=len(frame), failed=int(frame["failed"].sum()),
        invalid=int(frame["message"].fillna("").str.startswith(INVALID_PREFIX).sum()),
        best=_best(frame, sweep), wall_time_s=_time.perf_counter() - started,
        scheduler=scheduler or "local", files=tuple(files), dropped_bytes=dropped,
        nrmse_percentiles=_percentiles(frame),
        oscillating=int(frame["oscillating"].eq(True).sum()))  # NaN for a failed run
    atomic_write_text(out / SUMMARY_FILE, json_text(summary.as_dict(), default=_plain))
    return summary


class ProgressLines:
    """Progress as plain lines on a stream that is not a terminal (a log, nohup, CI).

    The interface of the part of ``tqdm`` that :func:`run_sweep` uses (``update``,
    ``set_postfix``, ``close``). A line is printed when the runs done reach another tenth
    of the sweep, or when ``interval_s`` has passed since the last line, and at the end::

        sweep grid: 6/12 runs (50 %), 0 failed, 3.1 s so far, about 3.1 s left

    The time left is the time per run of this call so far times the runs it has left.
    """

    def __init__(self, name: str, total: int, initial: int, pending: int, *, stream=None,
                 interval_s: float = PROGRESS_INTERVAL_S, clock=_time.monotonic):
        self.name, self.total, self.n = name, total, initial
        self.left = pending
        self.stream = sys.stderr if stream is None else stream
        self.interval_s, self.clock = interval_s, clock
        self.started = self.last = clock()
        self.failed = 0
        self._tenth = self._tenths(initial)
        self._done_here = 0
        self._closed = False
        self._write("started")

    def _tenths(self, n: int) -> int:
        return 10 * n // self.total if self.total else 10

    def set_postfix(self, failed: int = 0, refresh: bool = False) -> None:
        """Record the failures so far (this call's)."""
        self.failed = failed

    def update(self, n: int) -> None:
        """``n`` more runs are done."""
        self.n += n
        self._done_here += n
        self.left = max(self.left - n, 0)
        now = self.clock()
        tenth = self._tenths(self.n)
        if tenth > self._tenth or now - self.last >= self.interval_s:
            self._tenth = tenth
            self._write()

    def close(self) -> None:
        """Print the last line, unless the last update printed it."""
        if not self._closed:
            self._closed = True
            if self._done_here and self.n != self._printed:
                self._write()

    def _write(self, note: str | None = None) -> None:
        now = self.clock()
        self.last = now
        self._printed = self.n
        share = 100.0 * self.n / self.total if self.total else 100.0
        text = f"sweep {self.name}: {self.n}/{self.total} runs ({share:.0f} %)"
        if note is not None:
            text += f", {self.left} to run"
        else:
            elapsed = now - self.started
            text += f", {self.failed} failed, {_duration(elapsed)} so far"
            if self.left and self._done_here:
                text += f", about {_duration(elapsed / self._done_here * self.left)} left"
        print(text, file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    """``42 s``, ``3 min 20 s``, ``2 h 05 min``."""
    seconds = max(0.0, float(seconds))
    if seconds < 60.0:
        return f"{seconds:.1f} s" if seconds < 10.0 else f"{seconds:.0f} s"
    minutes = int(seconds // 60.0)
    if minutes < 60:
        return f"{minutes} min {int(seconds - 60 * minutes):02d} s"
    return f"{minutes // 60} h {minutes % 60:02d} min"


def _progress_bar(sweep: Sweep, initial: int, pending: int, enabled: bool):
    """A tqdm bar on a terminal, plain :class:`ProgressLines` otherwise (None: no progress)."""
    if not enabled or not pending:
        return None
    if not sys.stderr.isatty():
        return ProgressLines(sweep.name, sweep.n_runs, initial, pending)
    from tqdm import tqdm

    return tqdm(total=sweep.n_runs, initial=initial, desc=sweep.name, unit="run",
                file=sys.stderr, dynamic_ncols=True)


__all__ = ["CANNOT_RUN_PREFIX", "DEFAULT_CHUNK_SIZE", "INVALID_PREFIX", "Chunk", "run_chunk",
           "run_sweep"]
