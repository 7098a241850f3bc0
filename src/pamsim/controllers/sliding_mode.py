"""Sliding-mode control with a boundary layer, on the model's feedforward.

The sliding variable ``s = (r' - omega) + lambda (r - theta)`` [rad/s] is zero on
the surface where the error decays as ``exp(-lambda t)``. The command is the
model's feedforward (:func:`pamsim.controllers.inverse.five_three_command`, the
equivalent control) plus a switching term ``k sat(s / phi)``: it drives the state
onto the surface from anywhere within the valve's authority, in a time bounded by
``|s(0)| / (k_eff)``, and the boundary layer ``phi`` replaces the sign by a
saturation so that the valve command does not chatter (inside the layer the
term is linear, a proportional-derivative action of gain ``k / phi``). A small
integral of ``s`` removes the steady error that a boundary layer leaves against a
constant load.

References
----------
.. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall, 1991,
   ch. 7 (sliding surfaces, boundary layers).
.. [2] J. E. Bobrow, B. W. McDonell, "Modeling, identification, and control of a
   pneumatically actuated, force controllable robot", IEEE Trans. Robotics and
   Automation 14(5), 732-742, 1998.
.. [3] T. Kosaki, M. Sano, "Control of a parallel manipulator driven by pneumatic
   muscle actuators based on a hysteresis model", J. Environment and Engineering
   6(2), 2011 (sliding-mode control of McKibben muscles).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit

from pamsim.controllers.inverse import (
    feedforward,
    five_three_command,
    measured_pressure_sum,
    require_invertible,
    write_commands,
)
from pamsim.params import Params, SampleRate, quantity
from pamsim.plants.knee import (
    INERTIA,
    PAYLOAD,
    SHANK_LENGTH,
    THREE_THREE_PAIR,
    VALVE_LAYOUT,
)

KIND = "sliding-mode"
#: Written for the knee (it inverts its model), and writes both of its valve commands.
PLANTS, COMMANDS_WRITTEN = ("knee",), 2
TUNABLE = ("surface_slope_per_s", "switching_gain", "boundary_layer_rad_s")
LAMBDA, GAIN, PHI, INTEGRAL_GAIN, FORCE_RATE, SAMPLE_PERIOD, STEP_ACCELERATION = range(7)
N_GAINS = 7
#: The state: the integral of s, the pressure sum held, and the shaped reference's angle
#: [rad] and rate [rad/s] (:func:`shaped_reference`).
INTEGRAL, PRESSURE_SUM, SHAPED_ANGLE, SHAPED_RATE = range(4)
N_STATES = 4


class SlidingModeParams(Params, SampleRate):
    """Sliding surface, switching gain, boundary layer and the feedforward's force loop."""

    kind: Literal["sliding-mode"] = quantity(KIND, "-", "Controller", "Slotine & Li 1991, ch. 7")
    surface_slope_per_s: float = quantity(
        40.0, "1/s", "Slope lambda of the surface s = e' + lambda e (error time constant 1/lambda)",
        "pamsim: tuned on the paper's square and gait with the default knee", gt=0.0, le=1000.0)
    switching_gain: float = quantity(
        1.0, "-", "Switching gain k (valve command at |s| >= phi)", "pamsim: the full valve",
        ge=0.0, le=2.0)
    boundary_layer_rad_s: float = quantity(
        15.0, "rad/s", "Boundary layer phi: inside it the switching is linear in s",
        "pamsim: tuned on the paper's square and gait with the default knee", gt=0.0, le=1000.0)
    integral_gain_per_s: float = quantity(
        2.0, "1/s", "Gain of the integral of s (per boundary layer)", "pamsim", ge=0.0, le=1000.0)
    force_bandwidth_hz: float = quantity(
        20.0, "Hz", "Bandwidth of the muscle-force loop of the feedforward", "pamsim",
        gt=0.0, le=500.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "not in the paper: 1 kHz, as the PID", gt=0.0, le=1.0e5)
    step_acceleration_deg_s2: float | None = quantity(
        None, "deg/s^2", "Largest acceleration of the reference the loop follows, for the "
        "model's inertia: a step is shaped to full acceleration, then full braking "
        "(time-optimal); empty: the reference as it is",
        "Zanasi, Guarino Lo Bianco & Tonielli 2000 (acceleration-limited filters)",
        gt=0.0, le=1.0e7)


PARAMS = SlidingModeParams


@njit(cache=True, error_model="numpy")
def switching_function(e, de, accel, ts):
    """Where the error ``e`` [rad] and its rate ``de`` [rad/s] lie against the braking curve
    of a filter stepped as the loop steps it (``v += ts a; x += ts v``): zero on the curve,
    whose braking distance at full ``accel`` is ``de^2 / (2 accel) - |de| ts / 2`` (none
    below a period's worth of braking, ``|de| <= accel ts``); positive beyond it on the side
    of positive ``e``."""
    distance = max(0.0, de * de / (2.0 * accel) - 0.5 * ts * abs(de))
    return e + distance if de > 0.0 else e - distance


@njit(cache=True, error_model="numpy")
def shaped_reference(reference, state, accel, ts):
    """The reference the loop follows now, ``[r, r', r'']``, and the shaped state one period on.

    With ``accel`` [rad/s^2] > 0, a reference held still (its rate and acceleration zero: a
    square, a table held between rows) is followed by a second-order filter whose
    acceleration stays within ``[-accel, accel]``: each period it takes the acceleration
    that puts its error on the braking curve of :func:`switching_function` (found by
    bisection, the curve being monotonic in it), or the limit when the curve is out of
    reach. A step becomes full acceleration, then full braking that stops on it
    (time-optimal to a period). A moving reference (its rate or acceleration given) passes
    as it is, the filter riding on it; so does any reference with ``accel <= 0``.
    """
    out = np.empty(3)
    if accel <= 0.0 or reference[1] != 0.0 or reference[2] != 0.0:
        # no limit, or a moving reference (its own rate given): as it is, the filter on it
        out[0], out[1], out[2] = reference[0], reference[1], reference[2]
        state[SHAPED_ANGLE], state[SHAPED_RATE] = reference[0] + ts * reference[1], reference[1]
        return out
    x, v = state[SHAPED_ANGLE], state[SHAPED_RATE]
    e, de = x - reference[0], v - reference[1]
    low, high = -accel, accel
    if switching_function(e + ts * (de + ts * low), de + ts * low, accel, ts) >= 0.0:
        u = low
    elif switching_function(e + ts * (de + ts * high), de + ts * high, accel, ts) <= 0.0:
        u = high
    else:
        for _ in range(48):
            mid = 0.5 * (low + high)
            if switching_function(e + ts * (de + ts * mid), de + ts * mid, accel, ts) > 0.0:
                high = mid
            else:
                low = mid
        u = 0.5 * (low + high)
    a = reference[2] + u
    out[0], out[1], out[2] = x, v, a
    v_next = v + ts * a
    state[SHAPED_RATE] = v_next
    state[SHAPED_ANGLE] = x + ts * v_next
    return out


@njit(cache=True, error_model="numpy")
def sliding_command(reference, measurement, state, gains, model, payload, command):
    """Equivalent control from the model (with ``payload``) plus the saturated switching.

    Returns the sliding variable s [rad/s], and the angle [rad] and acceleration [rad/s^2]
    of the reference it followed (the shaped one, with ``step_acceleration_deg_s2``).
    """
    ts = gains[SAMPLE_PERIOD]
    accel = gains[STEP_ACCELERATION]
    if accel > 0.0:  # the limit is the model's inertia's: scaled to the payload assumed
        arm = model[SHANK_LENGTH] * model[SHANK_LENGTH]
        accel *= (model[INERTIA] + model[PAYLOAD] * arm) / (model[INERTIA] + payload * arm)
    reference = shaped_reference(reference, state, accel, ts)
    s = (reference[1] - measurement[1]) + gains[LAMBDA] * (reference[0] - measurement[0])
    ratio = s / gains[PHI]
    switching = gains[GAIN] * min(max(ratio + state[INTEGRAL], -1.0), 1.0)
    if abs(ratio) < 1.0:  # integrate inside the layer only (no wind-up on the way in)
        state[INTEGRAL] += gains[INTEGRAL_GAIN] * ts * ratio
    if model[VALVE_LAYOUT] == THREE_THREE_PAIR:
        o1, o2, _, _ = feedforward(reference, measurement, model, payload, state[PRESSURE_SUM],
                                   ts)
        write_commands(o1, o2, model, -1.0, 1.0, command)
        command[0] = min(max(command[0] + switching, -1.0), 1.0)
        command[1] = min(max(command[1] - switching, -1.0), 1.0)
    else:
        u = five_three_command(reference, measurement, model, payload, ts, gains[FORCE_RATE])
        command[0] = min(max(u + switching, -1.0), 1.0)
        command[1] = -command[0]
    return s, reference[0], reference[2]


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """The model's equivalent control plus ``k sat(s / phi)``."""
    sliding_command(reference, measurement, state, gains, model, model[PAYLOAD], command)


def pack(params: SlidingModeParams, plant=None) -> np.ndarray:
    """``[lambda, k, phi, k_i, force rate [1/s], Ts, step acceleration [rad/s^2] (0: off)]``."""
    require_invertible(KIND, plant)
    accel = params.step_acceleration_deg_s2
    return np.array([params.surface_slope_per_s, params.switching_gain,
                     params.boundary_layer_rad_s, params.integral_gain_per_s,
                     2.0 * math.pi * params.force_bandwidth_hz, params.sample_period,
                     0.0 if accel is None else math.radians(accel)])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """No integral; the pressure sum to hold (two-valve layout) is the measured one [Pa];
    the shaped reference starts on the reference."""
    return np.array([0.0, measured_pressure_sum(measurement, plant), float(reference[0]),
                     float(reference[1])])
