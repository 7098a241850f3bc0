"""Plant invariants, integrator order, engine parity, PID behaviour, failures."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pamsim.controllers.pid import PID, PIDParams, pid_update
from pamsim.engine.tableau import TABLEAUS, ButcherTableau
from pamsim.params import BAR, JointParams, KneeParams, MuscleParams
from pamsim.plants.knee import (
    AIR_EXTENSOR,
    AIR_FLEXOR,
    OMEGA,
    P_EXTENSOR,
    P_FLEXOR,
    THETA,
    outputs_along,
    pack,
    rhs,
)
from pamsim.references import SineReference, SquareReference
from pamsim.run.simulation import SimulationError, equilibrium_state, simulate
from pamsim.scenarios import Scenario

PLANT = KneeParams()
ZERO_GAINS = PIDParams(kp_per_rad=0.0, ki_per_rad_s=0.0, kd_s_per_rad=0.0)


def open_loop(plant, x0, duration, dt, method, control_period=1e-3):
    """Run the compiled loop with the valve closed (u = 0) throughout."""
    from pamsim.run.open_loop import simulate_open_loop

    n = round(duration / control_period)
    times = np.arange(n + 1) * control_period
    result = simulate_open_loop(plant, times, np.zeros(n + 1), initial_state=np.array(x0, float),
                                time_step=dt, method=method)
    return result.states


def displaced_state(plant, theta=0.2, extra_bar=0.8):
    """Rest state at 0 with the flexor over-pressurised and the joint moved: it oscillates."""
    x0 = equilibrium_state(plant, 0.0, 2.0 * BAR)
    x0[THETA] = theta
    x0[P_FLEXOR] += extra_bar * BAR
    return x0


# --- tableaus ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(TABLEAUS))
def test_tableau_invariants(name):
    t = TABLEAUS[name]
    assert np.allclose(t.a.sum(axis=1), t.c)
    assert t.b.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.triu(t.a) == 0.0)


def test_tableau_rejects_wrong_order_claim():
    with pytest.raises(ValueError, match="order condition of order 2"):
        ButcherTableau("bad", [[0.0, 0.0], [1.0, 0.0]], [1.0, 0.0], [0.0, 1.0], 2)
    with pytest.raises(ValueError, match="row sums"):
        ButcherTableau("bad", [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.5], [0.0, 0.5], 1)


@pytest.mark.parametrize("method, order", [("euler", 1), ("heun", 2), ("rk3", 3), ("rk4", 4),
                                           ("rk38", 4)])
def test_convergence_order_on_the_knee(method, order):
    """Halving the step divides the error by about 2^order (smooth closed-valve motion)."""
    plant = KneeParams(muscle=MuscleParams(coulomb_friction_N=0.0))
    x0 = displaced_state(plant)
    exact = open_loop(plant, x0, 0.2, 1e-3 / 64, "rk4")[-1]
    errors = []
    for dt in (1e-3, 1e-3 / 2, 1e-3 / 4):
        final = open_loop(plant, x0, 0.2, dt, method)[-1]
        errors.append(abs(final[THETA] - exact[THETA]))
    observed = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert observed == pytest.approx([order, order], abs=0.35)


# --- plant invariants ----------------------------------------------------------------------

def test_equilibrium_state_is_at_rest():
    for theta_deg in (-30.0, 0.0, 17.0, 58.0):
        x0 = equilibrium_state(PLANT, math.radians(theta_deg), 2.5 * BAR)
        dx = rhs(0.0, x0, 0.0, pack(PLANT))
        assert dx[OMEGA] == pytest.approx(0.0, abs=1e-9)
        assert dx[THETA] == 0.0 and dx[P_FLEXOR] == 0.0 and dx[P_EXTENSOR] == 0.0
        gauge = (x0[P_FLEXOR] + x0[P_EXTENSOR]) / 2 - PLANT.pneumatics.atmospheric_pressure
        assert gauge == pytest.approx(2.5 * BAR)


def test_equilibrium_outside_range_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot start at rest at 80 deg"):
        equilibrium_state(PLANT, math.radians(80.0), 2.5 * BAR)


def test_energy_is_conserved_without_friction_and_flow():
    """k = 1 (force = -p dV/dL), no friction, closed valves, isothermal: a conservative system.

    E = I w^2 / 2 + m g l (1 - cos th) / 2 + sum_i (p_atm V_i - m_i R T ln V_i).
    """
    plant = KneeParams(muscle=MuscleParams(correction_k=1.0, viscous_friction_Ns=0.0,
                                           coulomb_friction_N=0.0),
                       joint=JointParams(initial_contraction=0.15))
    x0 = displaced_state(plant, theta=0.3, extra_bar=1.0)
    states = open_loop(plant, x0, 1.0, 1e-4, "rk4")
    p = pack(plant)
    outputs = outputs_along(states, np.zeros(len(states)), p)
    j, g = plant.joint, plant.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    v1, v2 = outputs[:, 6], outputs[:, 7]
    m1, m2 = states[:, P_FLEXOR] * v1 / rt, states[:, P_EXTENSOR] * v2 / rt
    energy = (0.5 * j.inertia * states[:, OMEGA] ** 2
              + 0.5 * j.shank_mass_kg * j.gravity_m_s2 * j.shank_length_m * (1 - np.cos(states[:, THETA]))
              + g.atmospheric_pressure * (v1 + v2) - rt * (m1 * np.log(v1) + m2 * np.log(v2)))
    kinetic_peak = np.max(0.5 * j.inertia * states[:, OMEGA] ** 2)
    assert kinetic_peak > 1e-3  # it really moves (about 1 mJ)
    print(np.ptp(energy) / kinetic_peak)
    assert np.ptp(energy) < 1e-6 * kinetic_peak
    assert np.ptp(m1) < 1e-12 * m1[0]  # closed valves keep the air in


def test_friction_dissipates_energy():
    plant = KneeParams(muscle=MuscleParams(correction_k=1.0))
    states = open_loop(plant, displaced_state(plant, theta=0.3), 1.0, 2.5e-4, "rk4")
    assert np.max(np.abs(states[-100:, OMEGA])) < 0.2 * np.max(np.abs(states[:, OMEGA]))


@settings(max_examples=50, deadline=None)
@given(theta=st.floats(-1.0, 1.0), omega=st.floats(-5, 5), p1=st.floats(1.0, 7.0),
       p2=st.floats(1.0, 7.0), u=st.floats(-1.0, 1.0))
def test_mirror_symmetry_without_gravity(theta, omega, p1, p2, u):
    """With g = 0 the knee is symmetric: (th, w, p1, p2, u) -> (-th, -w, p2, p1, -u)."""
    plant = KneeParams(joint=JointParams(gravity_m_s2=0.0))
    p = pack(plant)
    x = np.array([theta, omega, p1 * BAR, p2 * BAR, 0.0, 0.0, 0.0, 0.0])
    mirrored = np.array([-theta, -omega, p2 * BAR, p1 * BAR, 0.0, 0.0, 0.0, 0.0])
    dx, dm = rhs(0.0, x, u, p), rhs(0.0, mirrored, -u, p)
    expected = np.array([-dx[0], -dx[1], dx[3], dx[2], dx[5], dx[4], -dx[6], -dx[7]])
    assert np.allclose(dm, expected, rtol=1e-12, atol=1e-12)


def test_mass_balance_of_each_muscle():
    """Integrated mass flow equals the change of P V / (R T), to 1e-6 of the air moved."""
    result = Scenario().run()
    g = PLANT.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    for muscle, air in (("flexor", AIR_FLEXOR), ("extensor", AIR_EXTENSOR)):
        mass = result[f"p_{muscle}"] * result[f"volume_{muscle}"] / rt
        flowed = result.states[:, air]
        moved = np.sum(np.abs(np.diff(flowed)))
        assert moved > 10 * mass[0]  # air really went in and out
        assert np.max(np.abs((mass - mass[0]) - flowed)) < 1e-6 * np.max(np.abs(mass - mass[0]))
        # an independent check on the recorded flows (control-rate samples, so coarse):
        integral = np.concatenate([[0.0], np.cumsum(result[f"mdot_{muscle}"][:-1]) * 1e-3])
        assert np.max(np.abs(integral - flowed)) < 0.05 * np.max(np.abs(flowed))


# --- engines -------------------------------------------------------------------------------

def test_compiled_and_reference_paths_agree_on_the_sine_scenario():
    scenario = Scenario(reference=SineReference())
    fast = scenario.run()
    slow = scenario.run(engine="reference", rtol=1e-8)
    assert np.max(np.abs(np.degrees(fast["theta"] - slow["theta"]))) < 0.01
    assert np.max(np.abs(fast["p_flexor"] - slow["p_flexor"])) < 50.0  # Pa
    assert fast.metrics().nrmse_pct == pytest.approx(slow.metrics().nrmse_pct, rel=1e-3)


def test_deterministic():
    a, b = Scenario().run(), Scenario().run()
    assert np.array_equal(a.states, b.states)


def test_control_period_must_be_whole_number_of_steps():
    with pytest.raises(ValueError, match="whole number"):
        simulate(PLANT, PIDParams(), SineReference(), duration=1.0, time_step=3e-4)
    with pytest.raises(ValueError, match="whole number"):
        simulate(PLANT, PIDParams(), SineReference(), duration=1.0005)


#: eps0 = 0.05: the extensor reaches its rest length at 21.5 deg, long before the flexor is slack
SHORT_PLANT = KneeParams(joint=JointParams(initial_contraction=0.05))


def test_stretched_muscle_stops_the_run_with_time_and_state():
    with pytest.raises(SimulationError) as info:
        simulate(SHORT_PLANT, PIDParams(), SquareReference(low_deg=0.0, high_deg=40.0),
                 duration=3.0, start_angle=0.0)
    error = info.value
    assert "stretched beyond its rest length" in str(error)
    assert "t = " in str(error) and "theta = " in str(error) and "p_flexor = " in str(error)
    assert 0.0 < error.time < 3.0
    assert set(error.state) >= {"theta", "omega", "p_flexor", "p_extensor"}


def test_reference_engine_reports_failures_too():
    with pytest.raises(SimulationError, match="stretched"):
        simulate(SHORT_PLANT, PIDParams(), SquareReference(low_deg=0.0, high_deg=40.0),
                 duration=3.0, start_angle=0.0, engine="reference")


def test_slack_muscle_is_a_valid_state():
    """Asking for 85 deg: the flexor goes slack near 63 deg and the joint stops there."""
    result = simulate(PLANT, PIDParams(), SquareReference(low_deg=0.0, high_deg=85.0),
                      duration=1.0, start_angle=0.0)
    eps_max = PLANT.muscle.slack_contraction
    assert np.max(result["eps_flexor"]) > eps_max - 0.01
    slack = result["eps_flexor"] >= eps_max
    assert np.all(result["force_flexor"][slack] == 0.0)
    assert np.degrees(np.max(result["theta"])) < 66.0


# --- PID -----------------------------------------------------------------------------------

def gains(**kw):
    return PID(PIDParams(**kw)).packed_gains()


def test_pid_proportional_and_saturation():
    g = gains(kp_per_rad=2.0, ki_per_rad_s=0.0, kd_s_per_rad=0.0)
    state = np.zeros(3)
    assert pid_update(0.1, 0.0, state, g, 1e-3) == pytest.approx(0.2)
    assert pid_update(5.0, 0.0, state, g, 1e-3) == 1.0
    assert pid_update(-5.0, 0.0, state, g, 1e-3) == -1.0


def test_pid_integral_and_anti_windup():
    g = gains(kp_per_rad=0.0, ki_per_rad_s=10.0, kd_s_per_rad=0.0)
    state = np.zeros(3)
    for _ in range(10):
        pid_update(0.1, 0.0, state, g, 1e-3)
    assert state[0] == pytest.approx(10 * 10.0 * 1e-3 * 0.1)
    g = gains(kp_per_rad=100.0, ki_per_rad_s=10.0, kd_s_per_rad=0.0)
    state = np.zeros(3)
    for _ in range(1000):
        assert pid_update(1.0, 0.0, state, g, 1e-3) == 1.0
    assert state[0] == 0.0  # saturated: the integral did not wind up


def test_pid_derivative_on_measurement_ignores_reference_steps_and_is_filtered():
    pid = PID(PIDParams(kp_per_rad=0.0, ki_per_rad_s=0.0, kd_s_per_rad=0.5,
                        derivative_filter_hz=50.0))
    g, ts = pid.packed_gains(), 1e-3
    state = pid.initial_state(0.0, 0.0)
    assert pid_update(1.0, 0.0, state, g, ts) == 0.0  # reference step: no kick
    outputs = [pid_update(1.0, 0.002 * k, state, g, ts) for k in range(1, 400)]  # ramp 2 rad/s
    assert outputs[-1] == pytest.approx(-0.5 * 2.0, rel=1e-6)  # -kd * slope
    assert abs(outputs[0]) < 0.5 * abs(outputs[-1])  # filtered: no full jump at once


def test_warm_compiles_what_it_is_asked_for_and_refuses_unknown_parts():
    from pamsim.engine.dispatch import _LOADED, kernel_key
    from pamsim.warm import warm

    lines = []
    warm(controllers=("pid",), methods=("rk4",), entry_points=("simulate",), report=lines.append)
    assert lines == [lines[0]] and lines[0].startswith("  orifice flow, rk4, pid: ")
    assert kernel_key("knee", "rhs_into_orifice", "pid", TABLEAUS["rk4"]) in _LOADED
    with pytest.raises(ValueError, match="unknown controller kind 'nmpc'"):
        warm(controllers=("nmpc",), methods=("rk4",), entry_points=("simulate",))
    with pytest.raises(ValueError, match="unknown entry points"):
        warm(entry_points=("run_everything",))


@pytest.mark.parametrize("flow_law, static_law", [
    ("orifice", "tondu-lopez"), ("iso6358", "tondu-lopez"), ("orifice", "reynolds"),
    ("iso6358", "reynolds")])
def test_a_runs_outputs_are_compiled_with_its_laws_and_equal_the_generic_outputs(flow_law,
                                                                               static_law):
    """A result's forces, flows and volumes come from outputs_into rendered with the laws
    its step compiles (pamsim.engine.dispatch.outputs_along); they equal those of
    outputs_into as written (any law, chosen at each call), to a few ulps."""
    import sys
    from pathlib import Path

    from pamsim.engine import dispatch
    from pamsim.params import ValveParams
    from pamsim.plants import knee

    sys.path.insert(0, str(Path(__file__).parent))
    from ulps import assert_within_ulps

    plant = KneeParams(muscle=MuscleParams(static_law=static_law),
                       valve=ValveParams(flow_law=flow_law))
    result = simulate(plant, PIDParams(), SineReference(), duration=0.5)
    rhs = knee.RHS_BY_LAW[knee.flow_law_name(result.params)]
    generic = knee.outputs_along(result.states, result.commands, result.params)
    assert_within_ulps(result.outputs, generic, 4, err_msg=rhs)
    assert f"outputs_knee_{rhs}" in dispatch._LOADED
    rendered = dispatch._LOADED[f"outputs_knee_{rhs}"]
    bound = knee.VARIANTS[rhs]
    assert rendered.flows is getattr(knee, bound["flows"])
    assert rendered.muscle_forces is getattr(knee, bound["muscle_forces"])
