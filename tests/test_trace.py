"""The controller's state along a run (pamsim.run.trace): the replay is the run's.

Every compiled controller's update, called again over a run's recorded sensors, gives the
run's commands (the trace refuses otherwise), with noise, quantisation and valve delay;
the PID's integral is the sum of its error samples by hand; the adaptive controller's
payload estimate is what docs/controllers.md states.
"""
from __future__ import annotations

import numpy as np
import pytest

from pamsim import GaitReference, KneeParams, PIDParams, SineReference
from pamsim.controllers import pid
from pamsim.controllers.adaptive import ESTIMATE, AdaptiveParams
from pamsim.controllers.feedforward import FeedforwardParams
from pamsim.controllers.lqr import LQRParams
from pamsim.controllers.python_policy import PythonPolicyParams
from pamsim.controllers.sliding_mode import SlidingModeParams
from pamsim.disturbances import Disturbances, PayloadChange, SensorModel, ValveDelay
from pamsim.run.trace import controller_trace


@pytest.mark.parametrize("controller", [
    PIDParams(), FeedforwardParams(), SlidingModeParams(step_acceleration_deg_s2=20000.0),
    AdaptiveParams(), LQRParams()], ids=lambda c: c.kind)
def test_the_replay_gives_the_runs_commands(controller):
    disturbances = Disturbances(sensors=SensorModel(angle_noise_deg=0.05, seed=2,
                                                    angle_resolution_deg=0.01),
                                valve=ValveDelay(delay_s=0.002),
                                payload=PayloadChange(mass_kg=0.5, at_s=0.5))
    result, states = controller_trace(KneeParams(), controller, SineReference(), duration=1.0,
                                      disturbances=disturbances)  # raises if they differ
    assert states.shape[0] == result.time.size and np.all(np.isfinite(states))


def test_the_pids_integral_is_the_sum_of_its_errors():
    gains = PIDParams(kp_per_rad=3.0, ki_per_rad_s=2.0, kd_s_per_rad=0.0)
    result, states = controller_trace(KneeParams(), gains, SineReference(), duration=2.0)
    error = result["reference"] - result["theta"]
    assert np.all(np.abs(result.command) < 1.0)  # never saturated: no anti-windup hold
    by_hand = np.cumsum(gains.ki_per_rad_s * gains.sample_period * error)
    np.testing.assert_allclose(states[:, pid.INTEGRAL], by_hand, rtol=1e-9, atol=1e-15)


def test_the_adaptive_estimate_as_the_docs_state_it():
    pickup = Disturbances(payload=PayloadChange(mass_kg=3.0, at_s=4.0))
    result, states = controller_trace(KneeParams(), AdaptiveParams(), GaitReference(),
                                      duration=10.0, disturbances=pickup)
    estimate = states[:, ESTIMATE]
    at = {t: estimate[int(round(t / 1e-3))] for t in (3.9, 6.0, 10.0)}
    assert at[3.9] == pytest.approx(0.09, abs=0.005)  # docs/controllers.md
    assert at[6.0] == pytest.approx(6.20, abs=0.005)
    assert at[10.0] == pytest.approx(10.0, abs=0.005)  # its projection bound


def test_a_policy_has_no_compiled_state_to_trace():
    with pytest.raises(ValueError, match="keeps its own state"):
        controller_trace(KneeParams(), PythonPolicyParams(), SineReference(), duration=0.1)
