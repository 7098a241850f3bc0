"""Many sessions of the interactive page at once: each one's time to first plot, and the log.

Run ``python benchmarks/bench_app_sessions.py`` (needs the ``app`` extra). It starts
``pamsim app`` on a free port of 127.0.0.1 (this computer only), its log going to a file,
and opens ``--sessions`` sessions (20) at once, plus ``--leavers`` (5) that leave early
(after the page request, after opening the websocket, or right after asking for the
document), as closed tabs do. Each session does on the wire what a browser tab does
(:mod:`pamsim.app.probe`: the page over HTTP, then Bokeh's websocket protocol), without
a browser's drawing, so the figures are the server's: the time from a session's page
request to the arrival of its plotted data; then each session enters a Kp (``--kp``) at
once with the others, and the time to its run's plot is printed too. It prints each session's time, their median
and maximum, the CPU time the server used for them (which other work on the machine does
not change), the server's threads, the tracebacks found in the server's log (there should
be none) and the machine's load average: other work on a shared machine slows the server,
so read the times beside it. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from pamsim.app.browser import start_server
from pamsim.app.probe import run_sessions, tracebacks


def cpu_seconds(pid: int) -> float | None:
    """CPU time process ``pid`` has used so far, user and system [s] (Linux), or None."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def threads_of(pid: int) -> int | None:
    """Threads of process ``pid`` now (Linux), or None."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=20,
                        help="sessions that wait for their first plot (20)")
    parser.add_argument("--leavers", type=int, default=5,
                        help="further sessions that leave early (5)")
    parser.add_argument("--spread", type=float, default=0.0, metavar="S",
                        help="start the sessions over S seconds instead of at once (0)")
    parser.add_argument("--kp", type=float, default=5.0, metavar="K",
                        help="after its first plot, each session enters this Kp [1/rad] and "
                             "waits for the run's plot (5; 0 for none)")
    parser.add_argument("--timeout", type=float, default=300.0, metavar="S",
                        help="longest wait for a first plot [s] (300)")
    parser.add_argument("--scenario", help="scenario file the server starts from (default: "
                                           "the paper's knee, sine reference)")
    args = parser.parse_args()
    try:
        import bokeh  # noqa: F401
    except ImportError:
        raise SystemExit("bench_app_sessions: needs the app extra (pip install -e '.[app]')")

    log = Path(tempfile.mkdtemp(prefix="pamsim-bench-")) / "server.log"
    started = time.perf_counter()
    process, url = start_server(args.scenario, log=log)
    try:
        print(f"server up at {url} in {time.perf_counter() - started:.1f} s "
              f"(log: {log})")
        print("  load average before (1, 5, 15 min): "
              + ", ".join(f"{x:.2f}" for x in os.getloadavg()))
        cpu_before, wall_before = cpu_seconds(process.pid), time.perf_counter()
        change = ("input:controller.kp_per_rad", args.kp) if args.kp else None
        stayed, left = run_sessions(url, args.sessions, args.leavers, timeout=args.timeout,
                                    spread_s=args.spread, change=change)
        wall = time.perf_counter() - wall_before
        cpu_after = cpu_seconds(process.pid)
        load = os.getloadavg()
        threads = threads_of(process.pid)
        time.sleep(1.0)  # let the server log what the leavers' closing caused
    finally:
        process.terminate()
        process.wait(timeout=30)
    text = log.read_text(encoding="utf-8", errors="replace")

    print(f"{len(stayed)} sessions at once (+ {len(left)} leaving early), time from the page "
          "request to the first plot [s]:")
    for k, t in enumerate(stayed):
        shown = (f"{t.first_plot_s:6.2f}" if t.first_plot_s is not None else "  none")
        page = f"{t.page_s:6.2f}" if t.page_s is not None else "  none"
        doc = f"{t.document_s:6.2f}" if t.document_s is not None else "  none"
        rerun = f", Kp entered -> plot {t.rerun_s:5.2f}" if t.rerun_s is not None else ""
        print(f"  session {k + 1:3d}: first plot {shown}  (page {page}, document {doc}{rerun})"
              + (f"  {t.error}" if t.error else ""))
    done = [t.first_plot_s for t in stayed if t.first_plot_s is not None]
    if done:
        print(f"  median {statistics.median(done):.2f} s, max {max(done):.2f} s, "
              f"{len(done)} of {len(stayed)} plotted")
    reruns = [t.rerun_s for t in stayed if t.rerun_s is not None]
    if reruns:
        print(f"  then Kp entered in each at once -> its run's plot: median "
              f"{statistics.median(reruns):.2f} s, max {max(reruns):.2f} s "
              f"({len(reruns)} runs through the server's worker pool)")
    failed = [t for t in left if t.error]
    print(f"  leavers: {len(left)} ({', '.join(sorted({t.left for t in left})) or 'none'})"
          + (f", {len(failed)} with errors: {failed[0].error}" if failed else ""))
    if cpu_before is not None and cpu_after is not None:
        used = cpu_after - cpu_before
        print(f"  server CPU time for them: {used:.1f} s in {wall:.1f} s of wall time "
              f"({used / max(1, len(stayed) + len(left)):.2f} s per session)")
    print(f"  server threads after the sessions: {threads}")
    print("  load average after (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in load)
          + f"  on {os.cpu_count()} cores (a shared machine: other work slows the server)")
    found = tracebacks(text)
    print(f"tracebacks in the server log: {len(found)}")
    for block in found[:3]:
        print("  " + block.replace("\n", "\n  "))
    warm = [line for line in text.splitlines() if "warm" in line.lower()]
    if warm:
        print("server log: " + warm[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
