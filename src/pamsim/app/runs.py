"""The server's simulations: one bounded pool of worker threads for every tab, and the run every
tab opens with, made once.

Plain Python (no Bokeh), so that it can be tested on its own.

- :class:`RunPool`: the worker threads every tab's runs go to, their number from the cores
  this process may use (:func:`worker_count`). The event loop that serves the pages never
  simulates: a tab's run is queued here and the loop goes on reading every tab's messages.
- :class:`Latest`: the values a tab wants run next. A run takes the newest values when it
  starts, not when it was asked for, so that values superseded while it waited in the queue
  are never run; a tab has at most one run in the pool at a time.
- :func:`start_run`: the run of the scenario the server was started with, made once when
  the server starts (loading its compiled kernel into the process, where every tab's runs
  find it, :func:`pamsim.engine.dispatch.kernel`); every new tab shows it at once.
- :func:`compute_run`: one run; the first run of each kind of kernel waits for the other
  first runs, so that two workers never load or compile the same kernel at once.
"""
from __future__ import annotations

import logging
import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor

from pamsim.app.session import Outcome, Session, plot_columns

log = logging.getLogger(__name__)

#: Most worker threads, whatever the cores: a run holds the interpreter while the compiled
#: loop integrates, so threads beyond the cores only wait.
MAX_WORKERS = 4


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def worker_count(cores: int | None = None) -> int:
    """Worker threads for ``cores`` cores (default: :func:`available_cores`).

    One per core, at least two and at most :data:`MAX_WORKERS`. A run holds the interpreter
    while the compiled loop integrates, so more threads than cores would not run more at
    once; two at least, so that one tab's run of a controller whose kernel is not compiled
    yet (tens of seconds) does not hold up every other tab.
    """
    cores = available_cores() if cores is None else int(cores)
    return max(2, min(cores, MAX_WORKERS))


class RunPool:
    """The worker threads that run every tab's simulations.

    Parameters
    ----------
    workers : int or None
        Number of threads (default: :func:`worker_count`).
    """

    def __init__(self, workers: int | None = None):
        self.workers = worker_count() if workers is None else max(1, int(workers))
        self._executor = ThreadPoolExecutor(max_workers=self.workers,
                                            thread_name_prefix="pamsim-run")

    def submit(self, function, *args) -> Future:
        """Queue ``function(*args)``; the future holds what it returns."""
        return self._executor.submit(function, *args)

    def shutdown(self) -> None:
        """Drop the queued runs and let the running ones finish."""
        self._executor.shutdown(wait=False, cancel_futures=True)


class Latest:
    """The newest values a tab asked to run, taken by the run that starts next.

    :meth:`put` (from the event loop) replaces what is waiting; :meth:`take` (from a worker,
    when the run starts) empties it. Values put and replaced before a run took them are
    never run: :attr:`dropped` counts them.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._data = None
        self.dropped = 0

    def put(self, data) -> None:
        """Wait with ``data`` (not None) for the next run, replacing what waited."""
        with self._lock:
            if self._data is not None:
                self.dropped += 1
            self._data = data

    def take(self):
        """What waits (None: nothing), no longer waiting."""
        with self._lock:
            data, self._data = self._data, None
            return data

    @property
    def waiting(self) -> bool:
        """Whether values wait for a run."""
        with self._lock:
            return self._data is not None


#: Runs of a kind this process has not run yet wait for each other here: the first run of a
#: kind loads (or compiles) its kernel, and two workers must not both do it.
_FIRST_RUNS = threading.Lock()
_RUN_KINDS: set[tuple] = set()


def run_kind(data) -> tuple:
    """What picks the compiled kernel of scenario dict ``data``, or more: the controller's
    kind, the integration method and every named option of the plant (valve layout and flow
    law, static laws), as found in the (not yet validated) dict."""
    def named(node, path=""):
        if isinstance(node, dict):
            for key, value in node.items():
                yield from named(value, f"{path}.{key}")
        elif isinstance(node, str):
            yield path, node

    def field(section: str, name: str) -> str:
        table = data.get(section) if isinstance(data, dict) else None
        return repr(table.get(name)) if isinstance(table, dict) else ""

    plant = data.get("plant") if isinstance(data, dict) else None
    return (field("controller", "kind"), field("simulation", "method"),
            *sorted(named(plant)))


def compute_run(data: dict, evaluate=None) -> tuple[Outcome, dict | None]:
    """A run of scenario dict ``data`` and its plotted signals (in a worker thread):
    ``evaluate(data) -> (Outcome, columns)``, by default the knee's
    (:meth:`~pamsim.app.session.Session.compute` and
    :func:`~pamsim.app.session.plot_columns`).

    The first run of a kind (:func:`run_kind`) in this process waits for other first runs,
    so that a kernel is loaded or compiled once; later runs of it go at once. An unexpected
    error (a defect of pamsim, never the user's values, which
    :meth:`~pamsim.app.session.Session.compute` answers with messages) is logged with its
    traceback and shown on the page as one line, and the page stays alive.
    """
    kind = run_kind(data)
    if kind in _RUN_KINDS:
        return _compute(data, evaluate or _knee_run)
    with _FIRST_RUNS:
        computed = _compute(data, evaluate or _knee_run)
        if computed[0].run is not None:
            _RUN_KINDS.add(kind)
        return computed


def _knee_run(data: dict) -> tuple[Outcome, dict | None]:
    outcome = Session.compute(data)
    return outcome, (plot_columns(outcome.run.result) if outcome.run else None)


def _compute(data: dict, evaluate) -> tuple[Outcome, dict | None]:
    try:
        return evaluate(data)
    except Exception as error:  # a defect of pamsim: say so, keep the page alive
        log.exception("pamsim app: evaluation failed")
        return Outcome(None, [f"internal error ({type(error).__name__}): {error}"]), None


def start_run(scenario, session_class=Session, evaluate=None) -> tuple[Outcome, dict | None]:
    """The run of ``scenario`` every new tab opens with, computed once (``session_class``
    and ``evaluate`` as the page's: the knee's by default).

    The first evaluation loads the compiled kernel (from numba's disk cache, or compiles
    it); the second, whose wall time the page shows, is the run every tab is given.
    """
    data = session_class(scenario).snapshot()
    compute_run(data, evaluate)
    outcome, columns = compute_run(data, evaluate)
    for values in (columns or {}).values():
        values.flags.writeable = False  # shared by every tab: none of them may change it
    return outcome, columns
