"""The single-muscle rig as a plant of the compiled engine: its stop, its loads, its start.

Checked against an independent event-located solution (``rig_event_oracle``, the
former solver), against the engine's own solve_ivp oracle on the same plant, and
against hand-computed equilibria, lift-off times and mass balances.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import rig_event_oracle
from pamsim.params import BAR, RigParams
from pamsim.plants import rig as plant
from pamsim.run.rig import RigSimulationError, paper_rig_tests, rest_state, simulate_rig


def braid(m):
    return 3 / math.tan(m.braid_angle) ** 2, 1 / math.sin(m.braid_angle) ** 2


def tondu_lopez(m, p_gauge, eps):
    a, b = braid(m)
    return math.pi * m.radius**2 * p_gauge * (a * (1 - m.correction_k * eps) ** 2 - b)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_paper_tests_agree_with_the_event_located_solution(index):
    """The paper's three tests: lengths within 1e-5 mm, pressures within 1e-6 bar and lift-off
    within 1e-7 of the event-located solve_ivp solution (rtol 1e-9)."""
    test = paper_rig_tests()[index]
    new, old = simulate_rig(test), rig_event_oracle.simulate_rig(test)
    np.testing.assert_array_equal(new.time, old.time)
    np.testing.assert_allclose(new.length, old.length, rtol=0, atol=1e-8)
    np.testing.assert_allclose(new.pressure, old.pressure, rtol=0, atol=1e-6 * BAR)
    assert new.lift_off_time == pytest.approx(old.lift_off_time, rel=1e-7)
    assert np.all(new.contraction >= 0.0)


def test_lift_off_with_a_preload_by_hand():
    """Choked flow into the rest volume until f(p, 0) = M g + F_pre: the lift-off time is
    (p_lift - p_atm) V0 / (R T mdot*), and the stop holds the load until then."""
    rig = RigParams(load_kg=5.0, preload_N=400.0, duration_s=0.05)
    m, g = rig.muscle, rig.pneumatics
    a, b = braid(m)
    p_lift = (5.0 * 9.81 + 400.0) / (math.pi * m.radius**2 * (a - b))
    assert p_lift + g.atmospheric_pressure < 0.528 * g.supply_pressure
    psi = (2 / 2.4) ** (1 / 0.4) * math.sqrt(1.4 / 2.4)
    rt = g.gas_constant_J_kgK * g.temperature_K
    mdot = rig.valve.max_area * rig.valve.discharge_coefficient * psi * g.supply_pressure * \
        math.sqrt(2 / rt)
    expected = p_lift * math.pi * m.radius**2 * m.rest_length / (rt * mdot)
    result = simulate_rig(rig, samples=501)
    assert result.lift_off_time == pytest.approx(expected, rel=1e-9)
    assert np.all(result.contraction[result.time < expected] == 0.0)
    assert np.all(result.contraction[result.time > expected + 1e-3] > 0.0)


def test_spring_and_preload_equilibrium_by_hand():
    """At rest, static force = M g + F_pre + K l0 eps; Tondu-Lopez makes it a quadratic in
    s = 1 - k eps, and the run settles there (at its final pressure, near supply, still
    creeping up as the laminar flow tops the muscle up: viscous friction keeps it 4e-5 short)."""
    rig = RigParams(load_kg=2.0, preload_N=50.0, spring_rate_N_mm=5.0, duration_s=2.0,
                    muscle={"viscous_friction_Ns": 600.0, "coulomb_friction_N": 0.0})
    m, g = rig.muscle, rig.pneumatics
    a, b = braid(m)
    area, k, l0 = math.pi * m.radius**2, m.correction_k, m.rest_length
    result = simulate_rig(rig)
    pg = result.pressure[-1] - g.atmospheric_pressure
    assert pg == pytest.approx(g.supply_pressure - g.atmospheric_pressure, rel=1e-4)
    spring = rig.spring_rate
    # area pg (a s^2 - b) = W + K l0 (1 - s) / k
    qa, qb = area * pg * a, spring * l0 / k
    qc = -(area * pg * b + 2 * 9.81 + 50.0 + spring * l0 / k)
    s = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    eps = (1 - s) / k
    assert result.contraction[-1] == pytest.approx(eps, rel=1e-4)
    assert result["load_force"][-1] == pytest.approx(2 * 9.81 + 50.0 + spring * l0 * eps, rel=1e-6)
    start = rest_state(rig, pg)
    assert start[plant.EPS] == pytest.approx(eps, rel=1e-10)


def test_start_from_a_loaded_equilibrium_stays_there():
    """A hanging mass without a stop, started at rest at 2 bar with the valve closed."""
    rig = RigParams(load_kg=10.0, spring_rate_N_mm=2.0, stop=False, start_gauge_pressure_bar=2.0)
    x0 = rest_state(rig)
    assert tondu_lopez(rig.muscle, 2 * BAR, x0[plant.EPS]) == pytest.approx(
        rig.load_force(rig.muscle.rest_length * x0[plant.EPS]), rel=1e-10)
    t = np.linspace(0.0, 0.5, 51)
    result = simulate_rig(rig, times=t, commands=np.zeros(t.size))
    np.testing.assert_allclose(result.contraction, x0[plant.EPS], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.pressure, x0[plant.PRESSURE], rtol=1e-12)
    with pytest.raises(RigSimulationError, match="stretched beyond its rest length"):
        simulate_rig(rig, times=t, commands=np.full(t.size, -1.0))  # vented: the load falls


def test_landing_is_inelastic_and_matches_the_oracle_path():
    """Fill for 0.3 s, then vent through a lagged proportional valve: the load falls back onto
    its stop and stays there at rest. The compiled loop and solve_ivp on the same plant agree."""
    rig = RigParams(load_kg=8.0, preload_N=100.0, valve={"bandwidth_hz": 30.0},
                    muscle={"viscous_friction_Ns": 100.0})
    t = np.linspace(0.0, 0.8, 161)
    command = np.where(t < 0.3, 0.6, -1.0)
    compiled = simulate_rig(rig, times=t, commands=command)
    oracle = simulate_rig(rig, times=t, commands=command, engine="reference", rtol=1e-9)
    assert compiled.contraction.max() > 0.05
    late = t > 0.6
    assert np.all(compiled.contraction[late] == 0.0) and np.all(compiled["eps_rate"][late] == 0.0)
    assert np.all(compiled["held"][late] == 1.0)
    np.testing.assert_allclose(compiled.length, oracle.length, rtol=0, atol=1e-7)
    # the pressures differ only where the landing falls inside a sample interval
    landing = t[np.flatnonzero((t > 0.3) & (compiled.contraction == 0.0))[0]]
    near = (t >= landing) & (t <= landing + 0.01)
    np.testing.assert_allclose(compiled.pressure[~near], oracle.pressure[~near], rtol=0,
                               atol=1e-5 * BAR)
    np.testing.assert_allclose(compiled.pressure, oracle.pressure, rtol=0, atol=1e-3 * BAR)
    assert compiled.lift_off_time == pytest.approx(oracle.lift_off_time, rel=1e-6)


def test_air_mass_balance_and_a_measured_supply():
    """Isothermal: the air that flowed in equals the change of p V / (R T); a supply trace
    that stays at the constant supply gives the same run."""
    rig = paper_rig_tests()[0].model_copy(update={"dead_volume_cm3": 20.0})
    result = simulate_rig(rig, samples=201)
    g = rig.pneumatics
    mass = result.pressure * result["volume"] / (g.gas_constant_J_kgK * g.temperature_K)
    np.testing.assert_allclose(result["air_in"], mass - mass[0], rtol=1e-7,
                               atol=1e-9 * mass[-1])
    constant = (np.array([-1.0, 5.0]), np.full(2, g.supply_pressure))
    same = simulate_rig(rig, samples=201, supply=constant)
    np.testing.assert_allclose(same.length, result.length, rtol=0, atol=1e-12)
    ramp = (np.array([0.0, 0.5]), np.array([g.supply_pressure, 0.8 * g.supply_pressure]))
    lower = simulate_rig(rig, samples=201, supply=ramp)
    assert lower.pressure[-1] == pytest.approx(0.8 * g.supply_pressure, rel=1e-3)


def test_rest_state_from_a_measured_stroke():
    rig = RigParams(load_kg=10.0)
    x = rest_state(rig, stroke=0.02)
    assert tondu_lopez(rig.muscle, x[plant.PRESSURE] - rig.pneumatics.atmospheric_pressure,
                       0.02 / rig.muscle.rest_length) == pytest.approx(98.1, rel=1e-9)
    assert rest_state(rig, stroke=0.0)[plant.PRESSURE] == rig.pneumatics.atmospheric_pressure
    with pytest.raises(ValueError, match="outside the muscle's range"):
        rest_state(rig, stroke=0.2)


def test_rig_parameters_are_checked():
    with pytest.raises(ValueError, match="stop = false needs a start_gauge_pressure_bar"):
        RigParams(stop=False)
    with pytest.raises(ValueError, match="exceeds the supply"):
        RigParams(start_gauge_pressure_bar=9.0)
    with pytest.raises(ValueError, match="slack stroke"):
        RigParams(stop_stroke_mm=100.0)
    with pytest.raises(ValueError, match="one value per time"):
        simulate_rig(RigParams(), times=[0.0, 0.1], commands=[1.0])


def test_load_law_hand_values():
    from pamsim.laws.load import load_force

    assert load_force(0.01, 20.0, 5.0, 1000.0, 0.0, 0.005) == pytest.approx(35.0)
    # F_sat (1 - 1/e) one saturation stroke in, and levelled off far beyond it
    assert load_force(0.005, 0.0, 0.0, 0.0, 40.0, 0.005) == pytest.approx(40.0 * (1 - math.exp(-1)))
    assert load_force(0.5, 0.0, 0.0, 0.0, 40.0, 0.005) == pytest.approx(40.0)
    assert load_force(0.0, 20.0, 0.0, 0.0, 40.0, 0.005) == pytest.approx(20.0)


def test_a_saturating_load_is_balanced_at_rest_and_off_by_default():
    """At rest at a pressure the muscle's static force equals the saturating load at the
    stroke it settles at; with the saturating spring's force 0 the rig is the plain one."""
    from pamsim.plants import rig as plant
    from pamsim.run.rig import rest_state

    rig = RigParams(load_kg=2.0, saturating_force_N=60.0, saturation_stroke_mm=4.0,
                    stop=False, start_gauge_pressure_bar=3.0)
    x = rest_state(rig)
    p = plant.pack(rig)
    stroke = x[plant.EPS] * rig.muscle.rest_length
    assert plant.force(x, p) == pytest.approx(rig.load_force(stroke), rel=1e-9)
    assert rig.load_force(stroke) == pytest.approx(
        2.0 * 9.81 + 60.0 * (1.0 - math.exp(-stroke / 4e-3)), rel=1e-12)
    plain = RigParams(load_kg=2.0, stop=False, start_gauge_pressure_bar=3.0)
    off = RigParams(load_kg=2.0, stop=False, start_gauge_pressure_bar=3.0,
                    saturation_stroke_mm=9.0)
    np.testing.assert_array_equal(simulate_rig(off, samples=51).states,
                                  simulate_rig(plain, samples=51).states)
