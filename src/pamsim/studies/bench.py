"""Benchmark: the compiled engine against the usual solve_ivp approach, in one run.

Times the 10 s sine tracking scenario on the reference path (solve_ivp RK45,
rtol 1e-6, command held between control samples) with the laws as plain Python
(numba disabled, in a child process): the way this model is usually written in
Python. Times the same run on the compiled fixed-step path, checks that the two
agree to 0.01 deg, prints the ratio; also the reference path with the compiled
laws, for scale. Then times a batch of runs with different parameters on all
cores and prints runs per second. With a C compiler on the machine it builds the same
run as plain C (:mod:`pamsim.studies.c_bench`, one thread) and prints the ratios of the
compiled path and of the batch to it. Everything is measured side by side in one
invocation; absolute times depend on the machine and its load.

The compiled configuration is a step equal to the 1 ms control period and a
third-order Runge-Kutta method: the cheapest that keeps the answer within
0.01 deg of the reference (it is about 3e-4 deg); RK4 at the same step is also
reported.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pamsim.io import json_text
from pamsim.run.batch import simulate_batch
from pamsim.studies.paper import paper_scenarios

AGREEMENT_DEG = 0.01


def _best_of(repeats: int, run):
    best, result = float("inf"), None
    for _ in range(repeats):
        started = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - started)
    return best, result


_PLAIN_PYTHON_REFERENCE = """
import json, sys, time
import numpy as np
from pamsim.studies.paper import paper_scenarios
scenario = paper_scenarios()["sine"]
started = time.perf_counter()
result = scenario.run(engine="reference", rtol=1e-6)
seconds = time.perf_counter() - started
np.save(sys.argv[1], result["theta"])
print(json.dumps({"seconds": seconds}))
"""


def plain_python_reference() -> tuple[float, np.ndarray]:
    """Time the reference path with every law as plain Python (NUMBA_DISABLE_JIT=1)."""
    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / "theta.npy"
        env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
        done = subprocess.run([sys.executable, "-c", _PLAIN_PYTHON_REFERENCE, str(target)],
                              env=env, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"plain-Python reference run failed:\n{done.stderr}")
        seconds = json.loads(done.stdout.strip().splitlines()[-1])["seconds"]
        return seconds, np.load(target)


_SECOND_PROCESS = """
import time
started = time.perf_counter()
from pamsim import KneeParams, PIDParams, SineReference, simulate
simulate(KneeParams(), PIDParams(), SineReference())
print(time.perf_counter() - started)
"""


def second_process_first_result() -> float:
    """Seconds from a new process's ``import pamsim`` to its first 10 s result (disk cache warm)."""
    done = subprocess.run([sys.executable, "-c", _SECOND_PROCESS], capture_output=True,
                          text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"second-process run failed:\n{done.stderr}")
    return float(done.stdout.strip().splitlines()[-1])


def run_benchmark(batch_runs: int = 1000, repeats: int = 5, time_step: float = 1e-3,
                  method: str = "rk3", seed: int = 0, threads: int | None = None) -> dict:
    """Measure and return the benchmark's figures (see the module docstring)."""
    scenario = paper_scenarios()["sine"]
    duration = scenario.simulation.duration_s
    for warm in (method, "rk4"):
        scenario.run(time_step=time_step, method=warm)  # compile, or load from the disk cache
    scenario.run()
    reference_s, reference_theta = plain_python_reference()
    compiled_reference_s, _ = _best_of(1, lambda: scenario.run(engine="reference", rtol=1e-6))
    compiled_s, compiled = _best_of(repeats, lambda: scenario.run(time_step=time_step,
                                                                  method=method))
    rk4_s, rk4 = _best_of(repeats, lambda: scenario.run(time_step=time_step, method="rk4"))
    default_s, default = _best_of(repeats, lambda: scenario.run())

    def difference(result) -> float:
        return float(np.max(np.abs(np.degrees(result["theta"] - reference_theta))))

    rng = np.random.default_rng(seed)
    plant, pid = scenario.plant, scenario.controller
    plants, controllers = [], []
    for _ in range(batch_runs):
        f = rng.uniform(0.9, 1.1, size=4)
        plants.append(plant.model_copy(update={
            "muscle": plant.muscle.model_copy(update={
                "viscous_friction_Ns": plant.muscle.viscous_friction_Ns * f[0]}),
            "valve": plant.valve.model_copy(update={
                "max_area_mm2": plant.valve.max_area_mm2 * f[1]})}))
        controllers.append(pid.model_copy(update={"kp_per_rad": pid.kp_per_rad * f[2],
                                                  "kd_s_per_rad": pid.kd_s_per_rad * f[3]}))
    simulate_batch(plants[:2], controllers[:2], scenario.reference, duration=duration,
                   time_step=time_step, method=method, threads=threads)  # compile
    started = time.perf_counter()
    batch = simulate_batch(plants, controllers, scenario.reference, duration=duration,
                           time_step=time_step, method=method, threads=threads)
    batch_s = time.perf_counter() - started
    second_process_s = second_process_first_result()
    c_figures = c_benchmark(scenario, time_step, method, repeats, compiled)
    return {
        **c_figures,
        "speedup_vs_reference": reference_s / compiled_s,
        "second_process_first_result_s": second_process_s,
        "batch_runs_per_s": batch_runs / batch_s,
        "max_angle_diff_deg": difference(compiled),
        "agrees": difference(compiled) <= AGREEMENT_DEG,
        "reference_s": reference_s,
        "compiled_laws_reference_s": compiled_reference_s,
        "compiled_s": compiled_s,
        "compiled_method": f"{method}, {time_step * 1e3:g} ms step",
        "rk4_s": rk4_s,
        "rk4_max_angle_diff_deg": difference(rk4),
        "default_step_s": default_s,
        "default_step_max_angle_diff_deg": difference(default),
        "batch_runs": batch_runs,
        "batch_failed": int(batch.failed.sum()),
        "batch_s": batch_s,
        "batch_kernel_s": batch.wall_time_s,
        "threads": batch.threads,
        "simulated_s_per_run": duration,
    }


def c_benchmark(scenario, time_step: float, method: str, repeats: int, compiled) -> dict:
    """The same run as plain C (:mod:`pamsim.studies.c_bench`), built here: its time, how far
    its angles are from the compiled run's, the compiler; ``c_s`` None without a compiler."""
    from pamsim.run.simulation import prepare_closed_loop, resolve_method
    from pamsim.studies.c_bench import compiler, time_c

    if compiler() is None:
        return {"c_s": None, "c_note": "no C compiler found (set CC, or install cc)"}
    run = prepare_closed_loop(scenario.plant, scenario.controller, scenario.reference,
                              duration=scenario.simulation.duration_s, time_step=time_step)
    timing = time_c(run, resolve_method(method), repeats=repeats)
    return {"c_s": timing.seconds, "c_compiler": timing.compiler,
            "c_max_angle_diff_deg": float(np.max(np.abs(np.degrees(
                timing.theta - compiled["theta"]))))}


def format_report(figures: dict) -> str:
    """Human-readable lines of :func:`run_benchmark`'s figures."""
    f = figures
    ref = f["reference_s"]
    verdict = "agree" if f["agrees"] else "DISAGREE"
    if f.get("c_s") is None:
        c_lines = [f"plain C: {f.get('c_note', 'not run')}"]
    else:
        c_runs = 1.0 / f["c_s"]
        c_lines = [
            f"plain C, the same run ({f['compiled_method']}, {f['c_compiler']}, one thread): "
            f"{f['c_s'] * 1e3:.2f} ms; angles to {f['c_max_angle_diff_deg']:.2g} deg of the "
            "compiled path's",
            f"  compiled path / C, one run: {f['compiled_s'] / f['c_s']:.2f}x the time; batch "
            f"on {f['threads']} threads / one C thread: {f['batch_runs_per_s'] / c_runs:.2f}x "
            f"the runs per second ({c_runs:.0f} runs/s)"]
    return "\n".join([
        "10 s sine tracking scenario",
        f"  reference path, solve_ivp RK45 rtol 1e-6, laws in plain Python: {ref:.3f} s",
        f"  reference path, solve_ivp RK45 rtol 1e-6, laws compiled:        "
        f"{f['compiled_laws_reference_s']:.3f} s ({ref / f['compiled_laws_reference_s']:.1f}x)",
        f"  compiled path, {f['compiled_method']}: {f['compiled_s'] * 1e3:.2f} ms -> "
        f"{f['speedup_vs_reference']:.0f}x faster; angles {verdict} to "
        f"{f['max_angle_diff_deg']:.2g} deg (bar {AGREEMENT_DEG} deg)",
        f"  compiled path, rk4, 1 ms step: {f['rk4_s'] * 1e3:.2f} ms -> {ref / f['rk4_s']:.0f}x; "
        f"angles to {f['rk4_max_angle_diff_deg']:.2g} deg",
        f"  compiled path, rk4, default 0.25 ms step: {f['default_step_s'] * 1e3:.2f} ms -> "
        f"{ref / f['default_step_s']:.0f}x; angles to {f['default_step_max_angle_diff_deg']:.2g} deg",
        f"batch of {f['batch_runs']} runs ({f['compiled_method']}; +-10 % on Cv, valve area, kp, "
        f"kd), {f['threads']} threads: {f['batch_s']:.2f} s incl. setup -> "
        f"{f['batch_runs_per_s']:.0f} runs/s ({f['batch_failed']} failed)",
        f"a second process, from import to its first 10 s result (kernels from the disk cache): "
        f"{f['second_process_first_result_s']:.2f} s",
        *c_lines,
    ])


def main(json_output: bool = False, **kwargs) -> dict:
    """Run the benchmark and print it (as JSON with ``json_output``)."""
    figures = run_benchmark(**kwargs)
    if json_output:
        print(json_text({k: figures[k] for k in ("speedup_vs_reference", "batch_runs_per_s",
                                                 "max_angle_diff_deg")}, indent=None), end="")
    else:
        print(format_report(figures))
    return figures
