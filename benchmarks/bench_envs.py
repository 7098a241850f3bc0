"""Benchmark of the Gymnasium environments: environment steps per second, side by side.

Run ``python benchmarks/bench_envs.py`` (``--num-envs``, ``--steps``, ``--json``). At
N knees it measures, in this one run and on the same scenario (pamsim's default
knee, 1 kHz control, four RK4 steps per period):

- ``KneeTrackingVector``: N knees stepped in one compiled call per step, on all of
  numba's threads and on one;
- ``gymnasium.vector.SyncVectorEnv`` over N ``KneeTracking``: one call per knee;
- the batch engine (``pamsim.run.batch.simulate_batch``, PID closed loops) on the same
  physics: its kernel time per control period of N runs.

and prints the vector env's speed-up over the synchronous one (goal: at least 10)
and its cost per step over the batch engine's (goal: at most 1.5, the Python of the
step API amortised away). Figures are printed, never asserted: they depend on the
machine and its load.
"""
import argparse
import json
import time

import numpy as np
from gymnasium.vector import SyncVectorEnv

from pamsim.envs import KneeTracking, KneeTrackingVector
from pamsim.run.batch import simulate_batch
from pamsim.scenarios import Scenario


def steps_per_second(env, actions: np.ndarray, steps: int) -> float:
    """Environment steps per second of ``steps`` vector steps (after a warm-up)."""
    env.reset(seed=0)
    for _ in range(5):
        env.step(actions)
    started = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return actions.shape[0] * steps / (time.perf_counter() - started)


def batch_steps_per_second(scenario: Scenario, n: int, steps: int) -> float:
    """Control periods x runs per second of the batch engine's kernel (PID closed loops)."""
    period = scenario.controller.sample_period
    kwargs = dict(duration=steps * period, time_step=scenario.simulation.time_step_s,
                  method=scenario.simulation.method)
    simulate_batch(scenario.plant, scenario.controller, scenario.reference, **kwargs)  # compile
    plants = [scenario.plant] * n
    result = simulate_batch(plants, scenario.controller, scenario.reference, **kwargs)
    return n * steps / result.wall_time_s


def main(num_envs: int = 256, steps: int = 500, json_output: bool = False) -> dict:
    scenario = Scenario()
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (num_envs, 1))
    vector = steps_per_second(KneeTrackingVector(num_envs, scenario=scenario), actions, steps)
    single_thread = steps_per_second(KneeTrackingVector(num_envs, threads=1, scenario=scenario),
                                     actions, steps)
    sync_env = SyncVectorEnv([lambda: KneeTracking(scenario) for _ in range(num_envs)])
    sync = steps_per_second(sync_env, actions, max(5, steps // 10))
    batch = batch_steps_per_second(scenario, num_envs, steps)
    figures = {"num_envs": num_envs, "vector_env_steps_per_s": vector,
               "vector_env_one_thread_steps_per_s": single_thread,
               "sync_vector_env_steps_per_s": sync, "batch_engine_steps_per_s": batch,
               "speedup_vs_sync": vector / sync, "cost_vs_batch_engine": batch / vector}
    if json_output:
        print(json.dumps(figures))
        return figures
    print(f"environment steps per second at N = {num_envs} (1 kHz control, "
          f"{scenario.simulation.method}, {scenario.simulation.time_step_s * 1e3:g} ms step)")
    print(f"  KneeTrackingVector (one compiled call a step) {vector:14,.0f}")
    print(f"  the same on one thread (threads=1)            {single_thread:14,.0f}")
    print(f"  SyncVectorEnv over KneeTracking               {sync:14,.0f}")
    print(f"  batch engine kernel, same physics             {batch:14,.0f}")
    print(f"vector env vs SyncVectorEnv: {vector / sync:.1f}x faster (goal >= 10x)")
    print(f"vector env cost per step vs the batch engine's: {batch / vector:.2f}x "
          f"(goal <= 1.5x); on one thread {batch / single_thread:.2f}x")
    print("(every step synchronises the threads: when other work keeps the cores busy, "
          "threads=1 can be the faster)")
    return figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=256, help="knees N (256)")
    parser.add_argument("--steps", type=int, default=500, help="vector steps timed (500)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    main(args.num_envs, args.steps, args.json)
