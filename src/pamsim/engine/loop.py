"""The simulation loop, written once: a plant stepped by a tableau, a controller sampled.

Every run of pamsim, closed loop or open loop, single or batch, goes through the
functions of this file. The loop visits the control instants ``times[0..m]``; at
each one :func:`control_instant`

1. applies the parameter schedules to the true plant (a payload picked up, a
   torque pulse, a supply drop: ``p_live[slot] = value`` from that instant on),
2. reads the sensors (:func:`measure_into` of the plant), adds the seeded noise
   drawn beforehand and quantises (an encoder's resolution),
3. calls the controller's ``update`` with the time, the reference with its first
   and second derivatives, the measurements, its own state, its gains and its
   *model* of the plant (a packed plant vector that may differ from the true one),
4. delays the command by a whole number of control periods (transport delay),

and the plant is integrated over the interval with the command held (zero-order
hold), in ``steps[i]`` equal steps of ``dts[i]`` (a whole number, computed and
checked by the caller). A recorded command is a controller too (a table), so the
open loop is this loop.

The block between ``# <bindings>`` and ``# </bindings>`` names the stepper, the
plant and the controller. :mod:`pamsim.engine.codegen` renders this file with
other bindings into a kernel per tableau x plant x flow law x controller, and a
test checks that rendering it with the bindings below gives this file back: it is
the one source of every kernel, and it runs as it is (the knee, the PID, the
generic stepper). The reference path (:mod:`pamsim.engine.oracle`) calls the same
:func:`control_instant` between its ``solve_ivp`` intervals.
"""
import math

import numpy as np
from numba import njit

# <bindings>
from pamsim.controllers.pid import update as controller_update
from pamsim.engine.parts import parts_for, run_in_parts
from pamsim.engine.stepper import rk_step as step
from pamsim.plants.knee import (
    N_INPUTS,
    N_MEASUREMENTS,
    N_REFERENCE,
    N_STATES,
    TRACKED_SCALES,
    TRACKED_STATES,
    check_state,
    constrain,
    inputs_of,
    measure_into,
)

# </bindings>


@njit(cache=True, error_model="numpy", inline="always")
def control_instant(i, t, x, p_live, model, reference, gains, controller_state, schedule_slots,
                    schedule_values, noise, quantum, history, delay, measurement, command,
                    applied, row):
    """Everything that happens at control instant ``i`` (time ``t``): see the module docstring.

    ``p_live`` (the true plant) is updated in place by the schedules; the
    controller's output is written into ``command``, and the command the valve
    receives (``delay`` instants later) into ``applied``. ``history`` (delay + 1,
    N_INPUTS) holds the commands in flight. ``row`` (N_REFERENCE,) receives the reference
    sample ``reference[i]`` the controller reads: a copy, since a view of the
    reference (shared by the runs of a batch) would touch its reference count,
    from every thread, at every instant.
    """
    for k in range(schedule_slots.size):
        p_live[schedule_slots[k]] = schedule_values[i, k]
    measure_into(x, p_live, measurement)
    if noise.shape[0] > 0:
        for k in range(N_MEASUREMENTS):
            measurement[k] += noise[i, k]
    for k in range(N_MEASUREMENTS):
        q = quantum[k]
        if q > 0.0:
            measurement[k] = q * math.floor(measurement[k] / q + 0.5)
    for k in range(N_REFERENCE):
        row[k] = reference[i, k]
    controller_update(t, row, measurement, controller_state, gains, model, command)
    if delay == 0:
        for k in range(N_INPUTS):
            applied[k] = command[k]
        return
    slot = i % (delay + 1)
    for k in range(N_INPUTS):
        history[slot, k] = command[k]
    if i < delay:  # nothing has arrived yet: the valve stays closed
        for k in range(N_INPUTS):
            applied[k] = 0.0
    else:
        source = (i - delay) % (delay + 1)
        for k in range(N_INPUTS):
            applied[k] = history[source, k]


@njit(cache=True, nogil=True, error_model="numpy")
def run_loop(x0, p, model, times, steps, dts, a, b, c, reference, gains, controller_state,
             schedule_slots, schedule_values, noise, quantum, delay, pressure_margin, states,
             commands):
    """Run the loop over the ``m = times.size - 1`` intervals of ``times``.

    Parameters
    ----------
    x0 : ndarray (n,)
        Initial plant state.
    p, model : ndarray
        Packed true plant, and the controller's model of it (may be the same array).
    times : ndarray (m + 1,)
        Control instants [s].
    steps : ndarray of int (m,), dts : ndarray (m,)
        Physics steps of each interval and their size [s] (``steps[i] dts[i]`` spans it).
    a, b, c : ndarray
        Butcher tableau (read by the generic stepper; literals in a specialised one).
    reference : ndarray (m + 1, 3)
        Reference, its rate and its acceleration at the control instants.
    gains, controller_state : ndarray
        The controller's packed gains, and its state (updated in place).
    schedule_slots : ndarray of int (k,), schedule_values : ndarray (m + 1, k)
        Parameter schedules of the true plant (k = 0: none).
    noise : ndarray (m + 1, N_MEASUREMENTS) or (0, N_MEASUREMENTS)
        Sensor noise added at each instant (none if empty).
    quantum : ndarray (N_MEASUREMENTS,)
        Quantisation step of each sensor (0: none).
    delay : int
        Transport delay of the command [control periods].
    pressure_margin : float
        Allowed excess of a muscle pressure over supply, as a fraction.
    states : ndarray (m + 1, n)
        Output: the state at each control instant.
    commands : ndarray (m + 1, N_INPUTS)
        Output: the command applied from each instant on.

    Compiled without the GIL: runs on other threads (a page's workers, a batch's parts)
    proceed at once.

    Returns
    -------
    (int, int, float)
        ``(failure code, physics steps, time)``: ``(0, total steps, times[m])`` on
        success; on failure the time at the end of the failing step, whose state is
        left in ``states[m]`` (the rows before the failing interval are valid).
    """
    n = x0.size
    m = times.size - 1
    stages = np.empty((b.size, n))
    x_stage = np.empty(n)
    x = x0.copy()
    x_new = np.empty(n)
    p_live = p.copy()
    measurement = np.empty(N_MEASUREMENTS)
    command = np.zeros(N_INPUTS)
    history = np.zeros((delay + 1, N_INPUTS))
    applied = np.empty(N_INPUTS)
    row = np.empty(N_REFERENCE)
    # element by element, here and below: a slice would be a view to count references of,
    # and a slice assignment compiles numba's shape-mismatch message (seconds of compile)
    for k in range(n):
        states[0, k] = x[k]
    total = 0
    for i in range(m):
        control_instant(i, times[i], x, p_live, model, reference, gains, controller_state,
                        schedule_slots, schedule_values, noise, quantum, history, delay,
                        measurement, command, applied, row)
        for k in range(N_INPUTS):
            commands[i, k] = applied[k]
        u = inputs_of(applied)  # by value (a tuple): registers, not memory
        dt = dts[i]
        t0 = times[i]
        for j in range(steps[i]):
            step(t0 + j * dt, x, u, p_live, dt, a, b, c, stages, x_stage, x_new)
            constrain(x_new, p_live)
            total += 1
            code = check_state(x_new, p_live, pressure_margin)
            if code != 0:
                for k in range(n):
                    states[m, k] = x_new[k]
                return code, total, t0 + (j + 1) * dt
            for k in range(n):
                x[k] = x_new[k]
        for k in range(n):
            states[i + 1, k] = x[k]
    control_instant(m, times[m], x, p_live, model, reference, gains, controller_state,
                    schedule_slots, schedule_values, noise, quantum, history, delay, measurement,
                    command, applied, row)
    for k in range(N_INPUTS):
        commands[m, k] = applied[k]
    return 0, total, times[m]


@njit(cache=True, error_model="numpy")
def tracking_metrics_into(reference, states, code, out):
    """RMSE, maximum absolute error and NRMSE [%] of the tracked coordinates into ``out``.

    Each tracked coordinate (``TRACKED_STATES``, whose values are the reference
    columns 0, 3, ...) is scored over every instant, its RMSE and maximum error in
    the plant's display unit (``TRACKED_SCALES`` times SI: degrees for the knee).
    With one coordinate (the knee) ``out`` holds its metrics, Table II's; with more,
    their aggregate: the root mean square of the RMSEs, the largest maximum error and
    the mean NRMSE of the coordinates whose reference moves (a locked joint's constant
    reference has none). NaN for a failed run (``code != 0``), and NRMSE NaN when no
    reference moves; callers report both explicitly.
    """
    if code != 0:
        out[:] = np.nan
        return
    m = reference.shape[0]
    n_tracked = len(TRACKED_STATES)
    squares, largest, nrmse_sum, moving = 0.0, 0.0, 0.0, 0
    for c in range(n_tracked):
        state, scale, column = TRACKED_STATES[c], TRACKED_SCALES[c], 3 * c
        total, worst = 0.0, 0.0
        low, high = reference[0, column], reference[0, column]
        for i in range(m):
            error = reference[i, column] - states[i, state]
            total += error * error
            worst = max(worst, abs(error))
            low, high = min(low, reference[i, column]), max(high, reference[i, column])
        rms = math.sqrt(total / m)
        nrmse = 100.0 * rms / (high - low) if high > low else np.nan
        if n_tracked == 1:
            out[0], out[1], out[2] = scale * rms, scale * worst, nrmse
            return
        squares += (scale * rms) ** 2
        largest = max(largest, scale * worst)
        if high > low:
            nrmse_sum += nrmse
            moving += 1
    out[0] = math.sqrt(squares / n_tracked)
    out[1] = largest
    out[2] = nrmse_sum / moving if moving else np.nan


@njit(cache=True, nogil=True, error_model="numpy")
def run_batch_part(part, parts, x0, params, models, times, steps, dts, a, b, c, references,
                   reference_index, gains, controller_states, schedule_slots, schedule_values,
                   noise, quantum, delay, pressure_margin, keep, trajectories, kept_commands,
                   metrics, codes, failed_times):
    """:func:`run_loop` for the runs ``part, part + parts, ...`` of a batch; metrics per run.

    Row ``r`` of ``x0``, ``params``, ``models``, ``gains``, ``controller_states``,
    ``schedule_values`` and ``noise`` is run ``r``; its reference is
    ``references[reference_index[r]]`` (runs share their references' samples). ``keep``
    stores each run's states and commands in ``trajectories[r]`` and
    ``kept_commands[r]`` (else one scratch array per part, reused by its runs, so
    that a large batch does not allocate, and fault in, the memory of a trajectory
    for every run). Compiled without the GIL: :func:`run_batch` runs the parts on
    threads.
    """
    runs = x0.shape[0]
    m = times.size - 1
    scratch_states = np.empty((0 if keep else m + 1, N_STATES))
    scratch_commands = np.empty((0 if keep else m + 1, N_INPUTS))
    for r in range(part, runs, parts):
        states = trajectories[r] if keep else scratch_states
        commands = kept_commands[r] if keep else scratch_commands
        reference = references[reference_index[r]]
        code, total, t_end = run_loop(x0[r], params[r], models[r], times, steps, dts, a, b, c,
                                      reference, gains[r], controller_states[r], schedule_slots,
                                      schedule_values[r], noise[r], quantum, delay,
                                      pressure_margin, states, commands)
        codes[r], failed_times[r] = code, t_end
        tracking_metrics_into(reference, states, code, metrics[r])


def run_batch(*args, threads=None):
    """:func:`run_batch_part` over every run (its arguments after ``part, parts``), split
    over ``threads`` threads (default: the cores available); returns the parts used."""
    parts = parts_for(args[0].shape[0], threads)
    run_in_parts(run_batch_part, args, parts)
    return parts


@njit(cache=True, nogil=True, error_model="numpy")
def advance_batch_part(part, parts, instants, times, steps, dts, a, b, c, x, p_live, models,
                       references, gains, controller_states, schedule_slots, schedule_values,
                       noise, quantum, history, delay, pressure_margin, measurements, applied,
                       codes, failed_times):
    """One control interval of the loops ``part, part + parts, ...`` of N: :func:`run_loop`
    stepped from outside (:func:`advance_batch` runs the parts on threads).

    Run ``r``, at instant ``i = instants[r]`` (``i < m``), does what :func:`run_loop`
    does over its interval ``i``: :func:`control_instant`, then ``steps[i]`` steps
    of ``dts[i]`` with the command held, each state checked. It then moves to
    ``instants[r] = i + 1`` and writes into ``measurements[r]`` what the sensors
    read there (that instant's schedules applied, noise added, quantised), as the
    controller will see it. Driven by the table controller with a one-row table
    (``gains[r]`` = the commands), this applies commands given from outside: the
    step of a reinforcement-learning environment or of a co-simulation.

    ``x``, ``p_live``, ``controller_states`` and ``history`` (N, delay + 1,
    N_INPUTS) are each run's state, kept across calls; ``applied`` (N, N_INPUTS)
    receives the command each valve got. A run whose ``codes[r]`` is not 0 is left
    alone; one that fails gets its failure code, the time at the end of the failing
    step in ``failed_times[r]`` and that step's state in ``x[r]``.
    """
    runs = x.shape[0]
    n = x.shape[1]
    stages = np.empty((b.size, n))
    x_stage = np.empty(n)
    x_new = np.empty(n)
    measurement = np.empty(N_MEASUREMENTS)
    command = np.zeros(N_INPUTS)
    row = np.empty(N_REFERENCE)
    for r in range(part, runs, parts):
        if codes[r] != 0:
            continue
        i = instants[r]
        xr, pr, given = x[r], p_live[r], applied[r]
        for k in range(N_INPUTS):
            command[k] = 0.0
        control_instant(i, times[i], xr, pr, models[r], references[r], gains[r],
                        controller_states[r], schedule_slots, schedule_values[r], noise[r],
                        quantum, history[r], delay, measurement, command, given, row)
        u = inputs_of(given)
        dt = dts[i]
        t0 = times[i]
        code = 0
        for j in range(steps[i]):
            step(t0 + j * dt, xr, u, pr, dt, a, b, c, stages, x_stage, x_new)
            constrain(x_new, pr)
            code = check_state(x_new, pr, pressure_margin)
            for k in range(n):
                xr[k] = x_new[k]
            if code != 0:
                codes[r], failed_times[r] = code, t0 + (j + 1) * dt
                break
        if code != 0:
            continue
        i += 1
        instants[r] = i
        for k in range(schedule_slots.size):
            pr[schedule_slots[k]] = schedule_values[r, i, k]
        y = measurements[r]
        measure_into(xr, pr, y)
        if noise.shape[1] > 0:
            for k in range(N_MEASUREMENTS):
                y[k] += noise[r, i, k]
        for k in range(N_MEASUREMENTS):
            q = quantum[k]
            if q > 0.0:
                y[k] = q * math.floor(y[k] / q + 0.5)


def advance_batch(*args, threads=None):
    """:func:`advance_batch_part` over every loop (its arguments after ``part, parts``),
    split over ``threads`` threads (default: the cores available)."""
    parts = parts_for(args[0].shape[0], threads)
    run_in_parts(advance_batch_part, args, parts)
    return parts
