"""The adaptive controller's payload estimate: where it learns, and where it must hold."""
import math

import numpy as np
import pytest

from pamsim.controllers import adaptive
from pamsim.controllers.adaptive import AdaptiveParams
from pamsim.controllers.sliding_mode import SlidingModeParams
from pamsim.engine.dispatch import kernel
from pamsim.engine.tableau import TABLEAUS
from pamsim.metrics import step_response
from pamsim.params import KneeParams
from pamsim.plants import knee
from pamsim.references import SquareReference
from pamsim.run.simulation import equilibrium_state, prepare_closed_loop
from pamsim.scenarios import Scenario

SQUARE = SquareReference()  # the paper's square: 60 deg steps every second
PLAIN = {"adaptation_band": 1.0e3, "saturated_adaptation_scale": 1.0}  # the bare gradient law


def _estimates(run, instants):
    """The payload estimate [kg] after each of the control ``instants`` of ``run``."""
    rk4 = TABLEAUS["rk4"]
    loop = kernel("knee", run.rhs, "adaptive", rk4).run_loop
    out = []
    for k in instants:
        state = run.controller_state.copy()
        loop(run.x0, run.p, run.model, run.times[:k + 1], run.steps[:k], run.dts[:k],
             rk4.a, rk4.b, rk4.c, run.reference[:k + 1], run.gains, state, run.schedule_slots,
             run.schedule_values[:k + 1], run.noise, run.quantum, run.delay, 0.02,
             np.empty((k + 1, knee.N_STATES)), np.empty((k + 1, knee.N_INPUTS)))
        out.append(state[adaptive.ESTIMATE])
    return np.array(out)


def _square(controller):
    """Overshoot [deg] and RMSE [deg] on the square, and the estimates [kg] through its steps."""
    scenario = Scenario(controller=controller, reference=SQUARE)
    result = scenario.run()
    overshoot, _ = step_response(result.time, result["reference"], result["theta"])
    rmse = math.sqrt(np.mean(np.degrees(result["error"]) ** 2))
    if controller.kind != "adaptive":
        return overshoot, rmse, None
    run = prepare_closed_loop(scenario.plant, controller, SQUARE,
                              duration=scenario.simulation.duration_s,
                              time_step=scenario.simulation.time_step_s)
    # 50 ms and 0.3 s after the steps at 1, 2 and 3 s, and at the end of each hold
    period = controller.sample_period
    instants = [round(t / period) for t in (1.05, 1.3, 1.99, 2.05, 2.3, 2.99, 3.05, 3.3)]
    return overshoot, rmse, _estimates(run, instants)


def test_on_the_square_the_estimate_holds_through_the_steps():
    """The knee carries no payload: the estimate must stay near 0, not chase the steps."""
    controller = AdaptiveParams()
    overshoot, rmse, estimates = _square(controller)
    assert np.all(estimates >= 0.0) and np.all(estimates <= controller.max_payload_kg)
    assert np.max(estimates) < 1.0  # kg, a tenth of the admissible range
    assert overshoot < 1.0  # deg
    _, sliding_rmse, _ = _square(SlidingModeParams())  # the same law knowing the payload
    assert rmse <= 1.02 * sliding_rmse
    # the bare gradient law on the same run: the estimate runs away after each step
    plain_overshoot, _, plain = _square(AdaptiveParams(**PLAIN))
    assert np.max(plain) > 5.0 and plain_overshoot > 5.0


def _at_rest(angle):
    """Packed knee, its measurement at rest at ``angle`` [rad], and the controller's state."""
    plant = KneeParams()
    p = knee.pack(plant)
    measurement = np.empty(knee.N_MEASUREMENTS)
    knee.measure_into(equilibrium_state(plant, angle, 2.5e5, p), p, measurement)
    return p, measurement


def _step(controller, reference, measurement, p, estimate=2.0):
    """One call of the compiled update; returns the new estimate and the command."""
    state = adaptive.initial_state(controller, reference, measurement, p)
    state[adaptive.ESTIMATE] = estimate
    command = np.zeros(2)
    adaptive.update(0.0, reference, measurement, state, adaptive.pack(controller, p), p, command)
    return state[adaptive.ESTIMATE], command


def test_a_saturating_error_leaves_the_estimate_unchanged():
    """At rest 30 deg below the reference, s = lambda e = 40 * 0.52 = 21 rad/s: the valve
    is full open and |s| is past the band (0.5 * 15 rad/s), so no step is taken."""
    p, measurement = _at_rest(0.0)
    reference = np.array([math.radians(30.0), 0.0, 0.0])
    controller = AdaptiveParams()
    estimate, command = _step(controller, reference, measurement, p)
    assert command[0] == 1.0  # saturated
    assert estimate == 2.0
    # the bare law on the same sample moves it by gamma Ts s Y, Y = l g sin(r) [N m/kg]
    moved, _ = _step(AdaptiveParams(**PLAIN), reference, measurement, p)
    s = 40.0 * math.radians(30.0)
    assert moved - 2.0 == pytest.approx(2.0 * 1e-3 * s * 0.4 * 9.81 * math.sin(reference[0]),
                                        rel=1e-12)


def test_within_the_band_the_gradient_step_by_hand_and_frozen_when_saturated():
    """0.2 deg below the reference (s = 0.14 rad/s) the estimate takes the gradient step;
    a reference acceleration the valve cannot give saturates it, and a scale of 0 freezes."""
    p, measurement = _at_rest(0.3)
    error = math.radians(0.2)
    controller = AdaptiveParams()
    s, length, g = 40.0 * error, 0.4, 9.81
    for acceleration in (0.0, 500.0):  # rad/s^2: unsaturated, then saturated
        reference = np.array([0.3 + error, 0.0, acceleration])
        regressor = length * (g * math.sin(reference[0]) + length * acceleration)
        estimate, command = _step(controller, reference, measurement, p)
        assert (abs(command[0]) == 1.0) == (acceleration > 0.0)
        assert estimate - 2.0 == pytest.approx(2.0 * 1e-3 * s * regressor, rel=1e-12)
        frozen = AdaptiveParams(saturated_adaptation_scale=0.0)
        held, _ = _step(frozen, reference, measurement, p)
        assert held == (2.0 if acceleration > 0.0 else estimate)


def test_the_initial_estimate_must_be_admissible():
    with pytest.raises(ValueError, match="initial_payload_kg = 12 kg exceeds max_payload_kg"):
        AdaptiveParams(initial_payload_kg=12.0)


def test_the_torque_estimator_finds_the_payload_it_is_not_told():
    """From the joint's equation of motion with the muscles' torque from the measured
    pressures: 1 kg from the start and a 3 kg pick-up at 4 s, each within 1 % 2 s on."""
    from pamsim import GaitReference
    from pamsim.controllers.adaptive import ESTIMATE
    from pamsim.disturbances import Disturbances, PayloadChange
    from pamsim.run.trace import controller_trace

    params = AdaptiveParams(estimator="torque", estimate_filter_hz=15.0, estimate_memory_s=0.05)
    heavy = KneeParams(joint=KneeParams().joint.model_copy(update={"payload_kg": 1.0}))
    _, states = controller_trace(heavy, params, GaitReference(), duration=3.0,
                                 model=KneeParams())
    assert states[2000, ESTIMATE] == pytest.approx(1.0, rel=0.01)
    pickup = Disturbances(payload=PayloadChange(mass_kg=3.0, at_s=4.0))
    _, states = controller_trace(KneeParams(), params, GaitReference(), duration=6.5,
                                 disturbances=pickup)
    assert abs(states[3900, ESTIMATE]) < 0.05 and states[6000, ESTIMATE] == pytest.approx(
        3.0, rel=0.01)


def test_shaped_steps_with_the_torque_estimator_stop_a_payload_it_is_not_told():
    from pamsim import SquareReference, simulate

    heavy = KneeParams(joint=KneeParams().joint.model_copy(update={"payload_kg": 1.0}))
    plain = simulate(heavy, AdaptiveParams(), SquareReference(), duration=6.0,
                     model=KneeParams())
    shaped = simulate(heavy, AdaptiveParams(
        estimator="torque", estimate_filter_hz=15.0, estimate_memory_s=0.05,
        sliding=SlidingModeParams(step_acceleration_deg_s2=40000.0)), SquareReference(),
        duration=6.0, model=KneeParams())
    overshoot_plain, _ = step_response(plain.time, plain["reference"], plain["theta"])
    overshoot_shaped, _ = step_response(shaped.time, shaped["reference"], shaped["theta"])
    assert overshoot_plain > 5.0 and overshoot_shaped < 1.0
    assert shaped.metrics().rmse_deg <= 1.02 * plain.metrics().rmse_deg
