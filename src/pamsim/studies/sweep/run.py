"""Running a sweep: chunks of runs, in-process or on a Dask cluster, into the sweep folder.

:func:`run_sweep` locks and claims the folder, runs the runs missing from its results in
chunks (:func:`run_chunk`, one call of :func:`pamsim.batch.simulate_batch` each) and writes
the summary and, once the sweep is complete, the figure.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import threading
import time as _time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from pamsim.config_io import ConfigError
from pamsim.io import atomic_write_text
from pamsim.scenarios import Scenario
from pamsim.studies.sweep.spec import Sweep
from pamsim.studies.sweep.store import (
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


def run_chunk(chunk: Chunk) -> list[tuple]:
    """Simulate a chunk: ``(run, rmse_deg, mae_deg, nrmse_pct, failed, message)`` per run.

    Runs on a Dask worker as well as in-process. A chunk that
    :func:`~pamsim.batch.simulate_batch` refuses as a whole (a run that cannot start at
    rest, a duration that is not a whole number of control periods) is run one by one so
    that only the runs at fault are recorded as failed.
    """
    from pamsim.batch import simulate_batch

    if not chunk.scenarios:
        return list(chunk.rows)
    first = chunk.scenarios[0].simulation
    try:
        with _KERNEL_LOCK:
            result = simulate_batch(
                [s.plant for s in chunk.scenarios], [s.controller for s in chunk.scenarios],
                [s.reference for s in chunk.scenarios], start=[s.start for s in chunk.scenarios],
                duration=first.duration_s, time_step=first.time_step_s, method=first.method,
                pressure_margin=first.pressure_margin, threads=chunk.threads,
                models=[s.controller_model() for s in chunk.scenarios],
                disturbances=[s.active_disturbances() for s in chunk.scenarios])
    except ValueError as error:
        if len(chunk.runs) == 1:
            message = CANNOT_RUN_PREFIX + _RUN_PREFIX.sub("", _one_line(error))
            return [(chunk.runs[0], math.nan, math.nan, math.nan, True, message)]
        rows = []
        for run, scenario in zip(chunk.runs, chunk.scenarios):
            rows += run_chunk(Chunk((run,), (scenario,), threads=chunk.threads))
        return rows
    messages = dict(zip(np.flatnonzero(result.failed).tolist(), result.messages))
    rows = []
    for i, run in enumerate(chunk.runs):
        if result.failed[i]:
            rows.append((run, math.nan, math.nan, math.nan, True,
                         _one_line(_RUN_PREFIX.sub("", messages[i]))))
        else:
            rows.append((run, *(float(v) for v in result.metrics[i]), False, ""))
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
            invalid.append((run, math.nan, math.nan, math.nan, True, message))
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
        Runs per call of :func:`~pamsim.batch.simulate_batch`, and per append.
    max_runs : int, optional
        Run at most this many of the missing runs, then stop (a later call continues).
    threads : int, optional
        Threads of the batch kernel (default: every core of the process or worker).
    progress : bool
        Show a progress bar on stderr (only when stderr is a terminal).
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
    bar = _progress_bar(sweep, len(done_before), progress)
    done = failed_now = 0
    try:
        chunks = _chunks(sweep, pending, chunk_size, threads)
        results = _run_local(chunks) if client is None else _run_dask(chunks, client)
        for rows in results:
            _append(file, sweep, rows)
            done += len(rows)
            failed_now += sum(1 for row in rows if row[4])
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
        nrmse_percentiles=_percentiles(frame))
    atomic_write_text(out / SUMMARY_FILE, json.dumps(summary.as_dict(), indent=2,
                                                     default=_plain) + "\n")
    return summary


def _progress_bar(sweep: Sweep, initial: int, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=sweep.n_runs, initial=initial, desc=sweep.name, unit="run",
                file=sys.stderr, dynamic_ncols=True)


__all__ = ["CANNOT_RUN_PREFIX", "DEFAULT_CHUNK_SIZE", "INVALID_PREFIX", "Chunk", "run_chunk",
           "run_sweep"]
