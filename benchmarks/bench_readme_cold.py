"""What a new user's first walk through the documentation compiles, from an empty cache.

Runs every command of the ``sh`` blocks of README.md and of the documentation pages, in
page order (the same commands, pages and folder layout as ``tests/test_readme.py`` and
``tests/test_readme_interop.py``), each as a process of its own against one kernel cache
that starts empty (``NUMBA_CACHE_DIR`` in a temporary folder); then runs them all again,
warm. A command's compile time is its cold wall time minus its warm one; their sum is
what the walk compiles. ``make run`` runs as ``pamsim paper --out results`` (what it
runs after installing), ``pamsim app`` (a server), ``make test`` and the ``pip install``
lines of the extras (installed already) are left out.

Prints a table (seconds of wall time) and the machine's load average: a shared machine
is noisy, so read the sum with it. Nothing is asserted: this is a measurement.

    python benchmarks/bench_readme_cold.py            # every command
    python benchmarks/bench_readme_cold.py --limit 5  # the first five
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def page_commands() -> list[list[str]]:
    """The commands the README tests run, in their order (their own parser)."""
    spec = importlib.util.spec_from_file_location("readme_pages", ROOT / "tests" / "test_readme.py")
    pages = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "tests"))
    spec.loader.exec_module(pages)
    out = []
    for argv in pages.commands(pages.PAGES + pages.INTEROP_PAGES):
        text = " ".join(argv)
        if text.startswith("make run"):
            out.append(["pamsim", "paper", "--out", "results"])
        elif not (pages.not_run(argv) or pages.is_server(argv) or argv[0] == "pip"):
            out.append(argv)
    return out


def run(argv: list[str], cwd: Path, env: dict) -> tuple[float, int]:
    command = [sys.executable, "-m", "pamsim.cli", *argv[1:]] if argv[0] == "pamsim" else (
        [sys.executable, *argv[1:]] if argv[0] == "python" else argv)
    started = time.perf_counter()
    done = subprocess.run(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
    return time.perf_counter() - started, done.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="only the first N commands")
    args = parser.parse_args()
    commands = page_commands()[:args.limit]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache"),
               "MPLBACKEND": "Agg"}
        times = {}
        for phase in ("cold", "warm"):
            work = folder / phase
            work.mkdir()
            for name in ("examples", "src"):
                os.symlink(ROOT / name, work / name)
            for i, argv in enumerate(commands):
                seconds, code = run(argv, work, env)
                times.setdefault(i, {})[phase] = (seconds, code)
                print(f"{phase} {i + 1}/{len(commands)} {seconds:6.1f} s  {' '.join(argv)}",
                      file=sys.stderr, flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"a walk through the documentation's commands from an empty kernel cache "
          f"({os.cpu_count()} cores, load average {load:.1f} at the end)")
    print(f"{'command':70s} {'cold [s]':>9s} {'warm [s]':>9s} {'compiles [s]':>12s}")
    total_cold = total_compile = 0.0
    for i, argv in enumerate(commands):
        (cold, code), (warm, _) = times[i]["cold"], times[i]["warm"]
        compiles = max(cold - warm, 0.0)
        total_cold += cold
        total_compile += compiles
        text = " ".join(argv)
        text = text if len(text) <= 68 else text[:65] + "..."
        print(f"{text:70s} {cold:9.1f} {warm:9.1f} {compiles:12.1f}"
              + ("" if code == 0 else f"  (exit {code})"))
    print(f"{'total':70s} {total_cold:9.1f} {'':9s} {total_compile:12.1f}")


if __name__ == "__main__":
    main()
