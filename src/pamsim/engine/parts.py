"""Runs of a batch split over threads: compiled serial parts, each releasing the GIL.

A batch kernel is a serial compiled function of ``(part, parts, ...)`` that runs
the runs ``part, part + parts, ...`` (interleaved, so that runs ending early do not
leave one thread idle), compiled with ``nogil=True``; :func:`run_in_parts` calls it
on ``parts`` threads of a pool kept for the process. This costs a fraction of the
compile time of numba's ``parallel=True`` (no parfor lowering, no gufunc), and no
threading layer is started.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

_POOLS: dict[int, ThreadPoolExecutor] = {}
_LOCK = threading.Lock()


def default_threads() -> int:
    """Cores available to this process."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def parts_for(runs: int, threads: int | None) -> int:
    """How many parts (threads) a batch of ``runs`` uses: never more than its runs."""
    wanted = default_threads() if threads is None else int(threads)
    return max(1, min(runs, wanted))


def _pool(size: int) -> ThreadPoolExecutor:
    with _LOCK:
        pool = _POOLS.get(size)
        if pool is None:
            pool = _POOLS[size] = ThreadPoolExecutor(size, thread_name_prefix="pamsim-batch")
        return pool


def run_in_parts(function, args: tuple, parts: int) -> None:
    """``function(part, parts, *args)`` for every part, on ``parts`` threads; the first
    error raised in a part is raised here once every part has ended."""
    if parts <= 1:
        function(0, 1, *args)
        return
    pool = _pool(parts - 1)
    futures = [pool.submit(function, k, parts, *args) for k in range(1, parts)]
    error = None
    try:
        function(0, parts, *args)  # the calling thread runs part 0
    except BaseException as problem:  # noqa: BLE001 - re-raised after the others end
        error = problem
    for future in futures:
        try:
            future.result()
        except BaseException as problem:  # noqa: BLE001
            error = error or problem
    if error is not None:
        raise error


__all__ = ["default_threads", "parts_for", "run_in_parts"]
