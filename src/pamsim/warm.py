"""Compile the kernels a command will need before it needs them (``pamsim warm``).

Every kernel compiles the first time it is asked for on a machine and is loaded
from the disk cache after that (:mod:`pamsim._jit_cache`). :func:`warm` asks for
the kernels of the paper's knee with each controller kind, flow law and tableau
chosen, on each entry point (a single run, a batch, a step of the vector
environment), so that a test suite, a page server or a first tutorial finds them
compiled. Each is run for a few control periods only.
"""
from __future__ import annotations

import time
from collections.abc import Iterable

#: What :func:`warm` compiles by default: what ``pamsim paper``, ``run``, ``compare``,
#: ``sweep``, ``tune`` and the Gymnasium environment need for the default knee.
DEFAULT_CONTROLLERS = ("pid", "pid-velocity-ff", "pid-feedforward", "sliding-mode", "adaptive")
DEFAULT_FLOW_LAWS = ("orifice",)
DEFAULT_METHODS = ("rk4", "rk3")
ENTRY_POINTS = ("simulate", "simulate_batch", "advance_batch")


def warm(controllers: Iterable[str] = DEFAULT_CONTROLLERS,
         flow_laws: Iterable[str] = DEFAULT_FLOW_LAWS,
         methods: Iterable[str] = DEFAULT_METHODS,
         entry_points: Iterable[str] = ENTRY_POINTS, report=print) -> float:
    """Compile (or load) the kernels of every combination given; returns the seconds taken.

    Parameters
    ----------
    controllers, flow_laws, methods : iterable of str
        Controller kinds (:data:`pamsim.controllers.CONTROLLERS`), valve flow laws
        (``"orifice"``, ``"iso6358"``) and Runge-Kutta tableaus (``"rk4"``, ...).
    entry_points : iterable of str
        Any of :data:`ENTRY_POINTS`.
    report : callable
        Called with one line per combination.
    """
    import numpy as np

    from pamsim.controllers import CONTROLLERS
    from pamsim.params import KneeParams, ValveParams
    from pamsim.references import SineReference
    from pamsim.run.batch import simulate_batch
    from pamsim.run.simulation import simulate

    started = time.perf_counter()
    controllers, methods = tuple(controllers), tuple(methods)
    entry_points = tuple(entry_points)
    unknown = set(entry_points) - set(ENTRY_POINTS)
    if unknown:
        raise ValueError(f"unknown entry points {sorted(unknown)}; allowed: {ENTRY_POINTS}")
    for law in flow_laws:
        plant = KneeParams(valve=ValveParams(flow_law=law))
        for method in methods:
            for kind in controllers:
                if kind not in CONTROLLERS or kind == "table":
                    raise ValueError(f"unknown controller kind {kind!r}; allowed: "
                                     f"{sorted(k for k in CONTROLLERS if k != 'table')}")
                begun = time.perf_counter()
                gains = CONTROLLERS[kind].PARAMS()
                if "simulate" in entry_points:
                    result = simulate(plant, gains, SineReference(), duration=0.01,
                                      method=method)
                    result.outputs  # forces, flows, volumes: compiled with the run's laws
                if "simulate_batch" in entry_points:
                    simulate_batch([plant], gains, SineReference(), duration=0.01, method=method)
                report(f"  {law} flow, {method}, {kind}: {time.perf_counter() - begun:.1f} s")
            if "advance_batch" in entry_points:
                from pamsim.envs.knee_tracking import KneeTrackingVector
                from pamsim.scenarios import Scenario

                begun = time.perf_counter()
                scenario = Scenario.model_validate({"plant": plant.model_dump(),
                                                    "simulation": {"method": method}})
                env = KneeTrackingVector(1, scenario=scenario)
                env.reset(seed=0)
                env.step(np.zeros((1, env.single_action_space.shape[0])))
                report(f"  {law} flow, {method}, the vector environment's step: "
                       f"{time.perf_counter() - begun:.1f} s")
    return time.perf_counter() - started


__all__ = ["DEFAULT_CONTROLLERS", "DEFAULT_FLOW_LAWS", "DEFAULT_METHODS", "ENTRY_POINTS", "warm"]
