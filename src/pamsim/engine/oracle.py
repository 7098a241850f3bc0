"""The reference path: the same loop with ``solve_ivp`` between the control instants.

Between control instants the command is held and the plant is integrated by an
adaptive method (RK45 by default) to the requested tolerances, with a terminal
event that stops it the moment the state leaves the model's validity. At each
instant the kernel's own compiled :func:`~pamsim.engine.loop.control_instant`
applies the schedules, reads the (noisy, quantised) sensors, updates the
controller and delays the command, and the right-hand side is the plant's
compiled ``rhs_into``: this path differs from the fixed-step loop only in the
integration. It is the oracle of the agreement tests and the baseline of the
benchmark.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from pamsim.params import DEFAULT_PRESSURE_MARGIN


def run_oracle(kernel, plant, x0, p, model, times, reference, gains, controller_state,
               schedule_slots, schedule_values, noise, quantum, delay, *, method="RK45",
               rtol=1e-6, atol=None, pressure_margin=DEFAULT_PRESSURE_MARGIN):
    """The loop of :func:`pamsim.engine.loop.run_loop` through ``solve_ivp``.

    Parameters
    ----------
    kernel : module
        A kernel module of :mod:`pamsim.engine.dispatch` (its ``control_instant``
        is the one the compiled loop runs).
    plant : module
        The plant module (``rhs_into``, ``check_state``, ``constrain``, ``state_scale``).
    Others
        As in :func:`pamsim.engine.loop.run_loop`.

    Returns
    -------
    (states, commands, code, failure_time, failure_state, n_evaluations)
        ``states`` and ``commands`` have a row per instant reached.
    """
    m = times.size - 1
    atol = plant.state_scale(p) * rtol if atol is None else atol
    states = np.empty((m + 1, plant.N_STATES))
    commands = np.empty((m + 1, plant.N_INPUTS))
    x = np.array(x0, dtype=np.float64)
    p_live = p.copy()
    measurement = np.empty(plant.N_MEASUREMENTS)
    command = np.zeros(plant.N_INPUTS)
    row = np.empty(plant.N_REFERENCE)
    history = np.zeros((delay + 1, plant.N_INPUTS))
    states[0] = x
    dx = np.empty(plant.N_STATES)
    n_evaluations = 0

    def leaves_validity(t, y):
        return -1.0 if plant.check_state(y, p_live, pressure_margin) else 1.0

    leaves_validity.terminal = True

    for i in range(m):
        kernel.control_instant(i, times[i], x, p_live, model, reference, gains,
                               controller_state, schedule_slots, schedule_values, noise, quantum,
                               history, delay, measurement, command, commands[i], row)
        u = tuple(float(v) for v in plant.inputs_of(commands[i]))

        def fun(t, y, u=u):
            plant.rhs_into(t, y, u, p_live, dx)
            return dx.copy()

        solution = solve_ivp(fun, (float(times[i]), float(times[i + 1])), x, method=method,
                             rtol=rtol, atol=atol, events=leaves_validity)
        n_evaluations += solution.nfev
        x = np.array(solution.y[:, -1])
        plant.constrain(x, p_live)
        code = plant.check_state(x, p_live, pressure_margin) if solution.success else 1
        if solution.status == 1 and code == 0:  # stopped on the event: the state just past it
            code = plant.check_state(solution.y_events[0][0], p_live, pressure_margin) or 1
        if code:
            return (states[: i + 1], commands[: i + 1], code, float(solution.t[-1]), x,
                    n_evaluations)
        states[i + 1] = x
    kernel.control_instant(m, times[m], x, p_live, model, reference, gains, controller_state,
                           schedule_slots, schedule_values, noise, quantum, history, delay,
                           measurement, command, commands[m], row)
    return states, commands, 0, float(times[m]), x, n_evaluations
