"""Wall time of the leg's shipped gait runs (11 s, 1 kHz control, RK4 at 1 ms), warm.

    python benchmarks/bench_leg.py

Each scenario runs once to load (or compile) its kernel, then five times; the best and the
median are printed. Run it in two trees side by side to compare them (a shared machine
drifts: alternate the two).
"""
import statistics
import time
from pathlib import Path

from pamsim.scenarios.plant import load_plant_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

for name in ("leg_gait.toml", "leg_gait_pid.toml"):
    scenario = load_plant_scenario(EXAMPLES / name)
    scenario.run()
    times = []
    for _ in range(5):
        start = time.perf_counter()
        scenario.run()
        times.append(time.perf_counter() - start)
    print(f"{name}: best {min(times):.3f} s, median {statistics.median(times):.3f} s "
          f"of five 11 s runs ({scenario.controller.kind})")
