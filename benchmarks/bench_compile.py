"""Compile cost from an empty kernel cache: what a new user pays, part by part.

Every case runs as its own process against one kernel cache that starts empty
(``NUMBA_CACHE_DIR`` in a temporary folder), in this order, so each case pays only
for what the cases before it did not compile:

1. ``pamsim run`` of the sine scenario: the first result, compilation included;
2. the same again: a second process, every kernel loaded from the cache;
3. each further controller kind, flow law, tableau and entry point, once cold and
   once warm: the difference is what that part adds to compile.

Prints a table (seconds of wall time; the machine's load average beside it, since a
shared machine is noisy). Nothing is asserted: this is a measurement.

    python benchmarks/bench_compile.py            # every case
    python benchmarks/bench_compile.py --quick    # the first three rows
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SINE = ROOT / "examples" / "knee_sine.toml"

CONTROLLERS = ("pid-velocity-ff", "pid-feedforward", "sliding-mode", "adaptive")
SNIPPET_BATCH = ("from pamsim import KneeParams, PIDParams, SineReference\n"
                 "from pamsim.run.batch import simulate_batch\n"
                 "simulate_batch([KneeParams()] * 4, PIDParams(), SineReference(), duration=1.0)\n")
SNIPPET_ENV = ("import numpy as np\nfrom pamsim.envs import KneeTrackingVector\n"
               "env = KneeTrackingVector(4)\nenv.reset(seed=0)\n"
               "for _ in range(10):\n    env.step(np.zeros((4, 1)))\n")


def scenario(folder: Path, name: str, text: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(text + "\n[simulation]\nduration_s = 1.0\n", encoding="utf-8")
    return path


def timed(argv: list[str], env: dict) -> float:
    started = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the first result rows")
    args = parser.parse_args()
    pamsim = [sys.executable, "-m", "pamsim.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache")}
        out = str(folder / "out")
        rows = []
        first = timed(pamsim + ["run", str(SINE), "--out", out], env)
        rows.append(("first result: pamsim run examples/knee_sine.toml, empty cache", first, None))
        again = timed(pamsim + ["run", str(SINE), "--out", out], env)
        rows.append(("the same, a second process (kernels from the cache)", again, None))
        cases = []
        if not args.quick:
            for kind in CONTROLLERS:
                cases.append((f"controller {kind}", pamsim + [
                    "run", str(scenario(folder, kind, f'[controller]\nkind = "{kind}"')),
                    "--out", out]))
            cases.append(("flow law iso6358", pamsim + ["run", str(scenario(
                folder, "iso", '[plant.valve]\nflow_law = "iso6358"')), "--out", out]))
            rk3 = folder / "rk3.toml"
            rk3.write_text('[simulation]\nmethod = "rk3"\nduration_s = 1.0\n', encoding="utf-8")
            cases.append(("tableau rk3", pamsim + ["run", str(rk3), "--out", out]))
            cases.append(("entry point simulate_batch", [sys.executable, "-c", SNIPPET_BATCH]))
            cases.append(("entry point advance_batch (vector Gymnasium env)",
                          [sys.executable, "-c", SNIPPET_ENV]))
        for label, argv in cases:
            cold = timed(argv, env)
            warm = timed(argv, env)
            rows.append((label, cold, cold - warm))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"compile cost from an empty kernel cache ({os.cpu_count()} cores, load average "
          f"{load:.1f} at the end)")
    print(f"{'case':72s} {'wall [s]':>9s} {'adds [s]':>9s}")
    for label, wall, adds in rows:
        shown = "" if adds is None else f"{adds:9.1f}"
        print(f"{label:72s} {wall:9.1f} {shown}")
    total = rows[0][1] + sum(a for _, _, a in rows[2:] if a is not None)
    print(f"{'compile total of these cases (first result + each addition)':72s} {total:9.1f}")


if __name__ == "__main__":
    main()
