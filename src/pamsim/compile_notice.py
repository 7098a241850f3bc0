"""A line on stderr while numba compiles: what it compiles, and that it happens once.

A command compiles the kernels it needs the first time they are asked for on a
machine (a few seconds each: a plant's step, a controller's loop, an entry point);
later runs, in any process, load them from the disk cache (:mod:`pamsim._jit_cache`),
until pamsim, numba or the CPU changes. :func:`compile_notice` listens to numba's
compile events, which fire only when a function is really compiled (not when it is
loaded from the cache), and says so on stderr: on a terminal one line, updated in
place with what is being compiled and the seconds, ending with ``done``; elsewhere
(a log, a pipe) a line for each kernel compiled.
"""
from __future__ import annotations

import contextlib
import sys
import threading
import time

PREFIX = "pamsim: compiling"
WHY = ("once per installed pamsim version and CPU; later runs load it from the kernel "
       "cache")


def describe(py_func) -> str:
    """What a compiled function is, in words: a kernel's own description, or its name."""
    module = getattr(py_func, "__module__", "") or ""
    if module.startswith("pamsim._kernels."):
        from pamsim.engine.dispatch import description

        return description(module)
    return f"{module}.{getattr(py_func, '__qualname__', '?')}"


class _Notice:
    """The state of the line: printed yet, compiling now, since when."""

    def __init__(self, stream, interactive: bool, interval: float):
        self.stream, self.interactive, self.interval = stream, interactive, interval
        self.started: float | None = None
        self.depth = 0
        self.what = ""
        self.said: set[str] = set()
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None

    def begin(self, what: str) -> None:
        with self.lock:
            self.depth += 1
            if self.depth > 1:  # a function the one being compiled calls
                return
            self.what = what
            first = self.started is None
            if first:
                self.started = time.perf_counter()
            if self.interactive:
                self._write_line(time.perf_counter() - self.started)
                if first:
                    self.thread = threading.Thread(target=self._tick, daemon=True)
                    self.thread.start()
            elif what not in self.said:
                self.said.add(what)
                why = f" ({WHY})" if first else ""
                self.stream.write(f"{PREFIX} {what}{why}...\n")
                self.stream.flush()

    def end(self) -> None:
        with self.lock:
            self.depth = max(self.depth - 1, 0)

    def _write_line(self, seconds: float) -> None:
        self.stream.write(f"\r{PREFIX} {self.what} ({WHY})... {seconds:.0f} s\x1b[K")
        self.stream.flush()

    def _tick(self) -> None:
        while not self.stop.wait(self.interval):
            with self.lock:
                self._write_line(time.perf_counter() - self.started)

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
        if self.started is not None and self.interactive:
            seconds = time.perf_counter() - self.started
            self.stream.write(f"\r{PREFIX} kernels: done ({seconds:.0f} s, {WHY})\x1b[K\n")
            self.stream.flush()


@contextlib.contextmanager
def compile_notice(stream=None, interactive: bool | None = None, interval: float = 0.5):
    """Within the block, say on ``stream`` (stderr) when numba starts compiling.

    Parameters
    ----------
    stream : file, optional
        Where to write (default ``sys.stderr``).
    interactive : bool, optional
        Update the line in place (default: whether ``stream`` is a terminal).
    interval : float
        Seconds between updates of an interactive line.
    """
    from numba.core import event

    stream = sys.stderr if stream is None else stream
    if interactive is None:
        interactive = bool(getattr(stream, "isatty", lambda: False)())
    notice = _Notice(stream, interactive, interval)

    class Listener(event.Listener):
        def on_start(self, ev):
            notice.begin(describe(ev.data["dispatcher"].py_func))

        def on_end(self, ev):
            notice.end()

    listener = Listener()
    event.register("numba:compile", listener)
    try:
        yield notice
    finally:
        event.unregister("numba:compile", listener)
        notice.close()
