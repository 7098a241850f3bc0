"""Step shaping of the sliding-mode controller (``step_acceleration_deg_s2``).

The filter on its own: a step becomes full acceleration, then full braking that stops on it
(within a hundredth of a degree, in the time-optimal ``2 sqrt(d / a)`` to a period), its
acceleration never beyond the limit; a smooth reference within the limit passes through.
In the loop: the knee with a 1 kg payload its model knows stops on the square's steps
instead of overshooting them, at no cost in RMSE; a moving reference is not shaped; the
adaptive controller takes it with its torque estimator only.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from pamsim import KneeParams, SineReference, SquareReference, simulate
from pamsim.controllers.adaptive import AdaptiveParams
from pamsim.controllers.sliding_mode import (
    N_STATES,
    SHAPED_ANGLE,
    SHAPED_RATE,
    SlidingModeParams,
    shaped_reference,
)
from pamsim.metrics import step_response

TS = 1e-3


def run_filter(reference_rows: np.ndarray, accel: float, start: float) -> np.ndarray:
    state = np.zeros(N_STATES)
    state[SHAPED_ANGLE] = start
    return np.array([shaped_reference(row, state, accel, TS) for row in reference_rows])


@pytest.mark.parametrize("accel_deg", [1000.0, 10000.0, 40000.0])
def test_a_step_becomes_a_time_optimal_profile_that_stops_on_it(accel_deg):
    accel = math.radians(accel_deg)
    high, low = math.radians(30.0), math.radians(-30.0)
    rows = np.tile([low, 0.0, 0.0], (2000, 1))
    shaped = run_filter(rows, accel, high)
    angle = np.degrees(shaped[:, 0])
    assert angle.min() >= -30.01 and angle.max() <= 30.0 + 1e-12  # no overshoot to speak of
    assert np.all(np.abs(shaped[:, 2]) <= accel * (1 + 1e-12))
    optimal = 2.0 * math.sqrt((high - low) / accel)
    arrived = np.argmax(np.abs(angle + 30.0) < 0.01) * TS
    # within 0.01 deg a few ms before the full stop (the last braking is slow), never later
    assert optimal - math.sqrt(2.0 * math.radians(0.01) / accel) - 2 * TS <= arrived
    assert arrived <= optimal + 2 * TS
    assert abs(angle[-1] + 30.0) < 1e-4 and abs(shaped[-1, 1]) < 1e-4


def test_a_smooth_reference_within_the_limit_passes_through():
    reference = SineReference()  # +-30 deg at 0.5 Hz: at most about 1200 deg/s^2
    t = np.arange(0.0, 4.0, TS)
    r = reference.sample(t)
    rate, acceleration = reference.derivatives(t)
    rows = np.column_stack([r, rate, acceleration])
    state = np.zeros(N_STATES)
    state[SHAPED_ANGLE], state[SHAPED_RATE] = r[0], rate[0]
    shaped = np.array([shaped_reference(row, state, math.radians(10000.0), TS) for row in rows])
    assert np.max(np.abs(np.degrees(shaped[:, 0] - r))) < 1e-3
    off = np.array([shaped_reference(row, state, 0.0, TS) for row in rows])
    np.testing.assert_array_equal(off, rows)  # no limit: the reference as it is


def test_the_knee_with_a_known_payload_stops_on_the_squares_steps():
    heavy = KneeParams(joint=KneeParams().joint.model_copy(update={"payload_kg": 1.0}))
    square = SquareReference()
    plain = simulate(heavy, SlidingModeParams(), square, duration=6.0)
    shaped = simulate(heavy, SlidingModeParams(step_acceleration_deg_s2=10000.0), square,
                      duration=6.0)
    overshoot_plain, _ = step_response(plain.time, plain["reference"], plain["theta"])
    overshoot_shaped, _ = step_response(shaped.time, shaped["reference"], shaped["theta"])
    assert overshoot_plain > 5.0 and overshoot_shaped < 1.0
    assert shaped.metrics().rmse_deg <= 1.01 * plain.metrics().rmse_deg


def test_the_adaptive_controller_shapes_steps_with_its_torque_estimator_only():
    shaped = SlidingModeParams(step_acceleration_deg_s2=10000.0)
    with pytest.raises(ValidationError, match="with estimator = \"torque\" only"):
        AdaptiveParams(sliding=shaped)
    assert AdaptiveParams(sliding=shaped, estimator="torque").sliding == shaped


def test_a_moving_reference_is_not_shaped():
    """The gait gives its own rate: it passes as it is, whatever the limit."""
    from pamsim import GaitReference

    plain = simulate(KneeParams(), SlidingModeParams(), GaitReference(), duration=2.0)
    limited = simulate(KneeParams(), SlidingModeParams(step_acceleration_deg_s2=1000.0),
                       GaitReference(), duration=2.0)
    np.testing.assert_allclose(limited.states, plain.states, rtol=1e-12, atol=1e-9)
