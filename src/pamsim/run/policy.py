"""A closed loop whose controller is Python: one call of the policy per control instant.

:func:`run_policy` runs a :class:`~pamsim.run.simulation.PreparedRun` of
``kind = "python"`` (:mod:`pamsim.controllers.python_policy`) through the loop the
Gymnasium environments step: the compiled :func:`~pamsim.engine.loop.advance_batch` under
the table controller, one control period at a time, the policy's command held over it,
with the run's disturbances (schedules, sensor noise and resolution, valve delay) applied
by that loop as a compiled run applies them. The result is the compiled loop's: the state
and the command applied at every control instant, so metrics, figures, ``compare`` and
``sweep`` read it as any other run.
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from pamsim.controllers import table
from pamsim.engine.dispatch import kernel


def _command(value, n: int, t: float, kind: str) -> np.ndarray:
    """The policy's return value as ``n`` commands, clipped to [-1, 1]; a ValueError that
    names the instant and what came back otherwise."""
    try:
        command = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"controller {kind!r}: at t = {t:.6g} s the policy returned "
                         f"{type(value).__name__} {value!r:.80}, not a number or {n} of them"
                         ) from None
    if command.size != n:
        raise ValueError(f"controller {kind!r}: at t = {t:.6g} s the policy returned "
                         f"{command.size} command(s); the plant takes {n}")
    if not np.all(np.isfinite(command)):
        raise ValueError(f"controller {kind!r}: at t = {t:.6g} s the policy returned a "
                         f"non-finite command {command.tolist()}")
    return np.clip(command, -1.0, 1.0)


def run_policy(run, policy, tableau):
    """Integrate ``run`` under ``policy`` (a callable ``(t, reference, measurement) ->
    command``) with ``tableau``; returns the :class:`~pamsim.run.result.SimulationResult`.

    Raises
    ------
    SimulationError
        On a numerical failure, with the time and the state.
    ValueError
        If the policy returns anything but finite commands, as many as the plant takes, or
        raises (its exception's type and message, and the instant).
    """
    from pamsim.run.result import SimulationResult
    from pamsim.run.simulation import SimulationError, plant_module, reference_values

    plant = plant_module(run.plant)
    spec = plant.SPEC
    n_inputs = spec.n_commands
    n_commands = int(plant.n_commands(run.p))
    module = kernel(run.plant, run.rhs, table.KIND, tableau)
    m = run.times.size - 1
    instants = np.zeros(1, dtype=np.int64)
    x = run.x0.copy()[None, :]
    p_live = run.p.copy()[None, :]
    models = run.model[None, :]
    references = run.reference[None, :, :]
    gains = np.zeros((1, n_inputs))
    controller_states = np.zeros((1, table.N_STATES))
    schedule_values = run.schedule_values[None, :, :]
    noise = run.noise[None, :, :]
    history = np.zeros((1, run.delay + 1, n_inputs))
    measurements = np.zeros((1, spec.n_measurements))
    applied = np.zeros((1, n_inputs))
    codes = np.zeros(1, dtype=np.int64)
    failed_times = np.zeros(1)
    # the sensors at instant 0, as the loop's control_instant reads them
    p_live[0, run.schedule_slots] = run.schedule_values[0]
    plant.measure_into(x[0], p_live[0], measurements[0])
    if run.noise.shape[0]:
        measurements[0] += run.noise[0]
    on = run.quantum > 0.0
    measurements[0, on] = run.quantum[on] * np.floor(measurements[0, on] / run.quantum[on] + 0.5)

    states = np.empty((m + 1, spec.n_states))
    commands = np.zeros((m + 1, n_inputs))
    given = np.zeros((m + 1, n_inputs))
    states[0] = run.x0
    kind = "python"
    started = _time.perf_counter()
    in_policy = 0.0
    for i in range(m + 1):
        t = float(run.times[i])
        before = _time.perf_counter()
        try:
            value = policy(t, run.reference[i].copy(), measurements[0].copy())
        except Exception as error:  # the user's code: say where and what, no traceback
            raise ValueError(f"controller {kind!r}: the policy raised at t = {t:.6g} s: "
                             f"{type(error).__name__}: {error}") from None
        in_policy += _time.perf_counter() - before
        given[i, :n_commands] = _command(value, n_commands, t, kind)
        if i == m:  # the last instant: what the valves get from it on, nothing integrated
            source = i - run.delay
            commands[m] = given[source] if source >= 0 else 0.0
            break
        gains[0] = given[i]
        module.advance_batch(instants, run.times, run.steps, run.dts, tableau.a, tableau.b,
                             tableau.c, x, p_live, models, references, gains,
                             controller_states, run.schedule_slots, schedule_values, noise,
                             run.quantum, history, run.delay, run.pressure_margin,
                             measurements, applied, codes, failed_times, threads=1)
        commands[i] = applied[0]
        if codes[0] != 0:
            raise SimulationError(spec.failures[int(codes[0])], float(failed_times[0]),
                                  dict(zip(spec.state_names, x[0])), spec.units())
        states[i + 1] = x[0]
    wall = _time.perf_counter() - started
    duration = float(run.times[-1])
    stats = {"method": tableau.name, "time_step_s": float(run.dts.max()) if m else 0.0,
             "steps": int(run.steps.sum()), "rhs_evaluations": int(run.steps.sum()) * tableau.stages,
             "wall_time_s": wall, "policy_time_s": in_policy,
             "realtime_factor": duration / wall if wall > 0.0 else math.inf}
    return SimulationResult(run.times, states, commands, reference_values(spec, run.reference),
                            run.p, "compiled", stats, spec)
