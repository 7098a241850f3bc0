"""A controller's inner state along a run: what an observer or an adaptive law estimated.

The compiled loop records the plant's states and the commands, not the controller's own
state (an integrator, an adaptive controller's payload estimate, a shaped reference).
:func:`controller_trace` recomputes it: it runs the scenario, then calls the controller's
compiled ``update`` from Python at every control instant with what the loop handed it (the
reference row, the sensors read from the recorded state with the run's schedules, noise and
quantisation), and checks that the commands it gets are the recorded ones (with the run's
valve delay), so that the trace is the run's and not another.

    from pamsim.run.trace import controller_trace
    result, states = controller_trace(plant, AdaptiveParams(), GaitReference(), duration=10.0)
    estimate = states[:, pamsim.controllers.adaptive.ESTIMATE]   # [kg], one per instant
"""
from __future__ import annotations

import math

import numpy as np


def controller_trace(plant, controller, reference, *, duration: float, time_step: float = 2.5e-4,
                     method: str = "rk4", model=None, disturbances=None, start_angle=None,
                     mean_gauge_pressure=None):
    """The run of :func:`~pamsim.run.simulation.simulate` (same arguments) and the
    controller's state after its update at every control instant, shape (m + 1, n).

    Raises
    ------
    ValueError
        For a controller whose loop runs in Python (a policy keeps its own state), or if the
        commands recomputed from the trace differ from the run's (the replay would not be
        the run's; a defect to report).
    """
    from pamsim.run.simulation import (
        controller_module_of,
        plant_module,
        prepare_closed_loop,
        run_prepared,
    )

    module = controller_module_of(controller)
    if getattr(module, "PYTHON_LOOP", False):
        raise ValueError("a Python policy keeps its own state: read it from the policy")
    run = prepare_closed_loop(plant, controller, reference, duration=duration,
                              time_step=time_step, start_angle=start_angle,
                              mean_gauge_pressure=mean_gauge_pressure, model=model,
                              disturbances=disturbances)
    result = run_prepared(run, method)
    plant_mod = plant_module(run.plant)
    spec = plant_mod.SPEC
    n_inputs = spec.n_commands
    state = run.controller_state.copy()
    p_live = run.p.copy()
    measurement = np.empty(spec.n_measurements)
    command = np.zeros(n_inputs)
    issued = np.zeros((run.times.size, n_inputs))
    trace = np.empty((run.times.size, state.size))
    on = run.quantum > 0.0
    for i, t in enumerate(run.times):
        p_live[run.schedule_slots] = run.schedule_values[i]
        plant_mod.measure_into(result.states[i], p_live, measurement)
        if run.noise.shape[0]:
            measurement += run.noise[i]
        measurement[on] = run.quantum[on] * np.floor(measurement[on] / run.quantum[on] + 0.5)
        command[:] = 0.0
        module.update(float(t), run.reference[i].copy(), measurement.copy(), state, run.gains,
                      run.model, command)
        issued[i] = command
        trace[i] = state
    applied = np.zeros_like(issued)
    applied[run.delay:] = issued[:issued.shape[0] - run.delay]
    used = int(plant_mod.n_commands(run.p))
    worst = float(np.max(np.abs(applied[:, :used] - result.commands[:, :used])))
    if not (math.isfinite(worst) and worst <= 1e-9):
        raise ValueError(f"the controller's replay gives commands {worst:.3g} away from the "
                         "run's: the trace would not be this run's")
    return result, trace


__all__ = ["controller_trace"]
