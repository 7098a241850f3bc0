"""Hysteresis (Maxwell-slip, Bouc-Wen) and creep (Kelvin-Voigt) of the rig's muscle."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pamsim.params import BAR, RigParams
from pamsim.plants import rig as plant
from pamsim.run.rig import paper_rig_tests, rest_state, simulate_rig

LOAD_KG = 10.0
SLIP_N = 20.0
DAMPED = {"viscous_friction_Ns": 150.0, "coulomb_friction_N": 0.0}  # viscous friction only


def tondu_lopez_contraction(m, p_gauge, force):
    """eps with pi r0^2 p [a (1 - k eps)^2 - b] = force."""
    a, b = 3 / math.tan(m.braid_angle) ** 2, 1 / math.sin(m.braid_angle) ** 2
    s = math.sqrt((force / (math.pi * m.radius**2 * p_gauge) + b) / a)
    return (1 - s) / m.correction_k


def slow_cycle(law: str):
    """The regulator ramps the set point 0 -> 10 V -> 0 over 8 s: a quasi-static loop."""
    rig = RigParams(load_kg=LOAD_KG, muscle=DAMPED, regulator={"fill_time_constant_s": 0.01,
                                                              "exhaust_time_constant_s": 0.01},
                    hysteresis={"law": law, "slip_force_N": SLIP_N, "stiffness_N_mm": 100.0})
    t = np.round(np.arange(0, 8.0, 0.01), 9)
    u = 10.0 * (1.0 - np.abs(t - 4.0) / 4.0)
    return rig, simulate_rig(rig, times=t, commands=u, command_before=0.0)


def branch(run, gauge, rising):
    """Contraction, its rate and acceleration where the rising (or falling) branch crosses a
    gauge pressure."""
    t = run.time
    side = (t > 0.5) & (t < 4.0) if rising else (t > 4.0) & (t < 7.5)
    p = (run.pressure[side] - 1e5)
    order = np.argsort(p)
    signals = (run["eps"], run["eps_rate"], np.gradient(run["eps_rate"], t))
    return tuple(float(np.interp(gauge, p[order], signal[side][order])) for signal in signals)


@pytest.mark.parametrize("law", ["maxwell-slip", "bouc-wen"])
def test_quasi_static_loop_by_hand(law):
    """Shortening, the hysteresis force opposes it at its slip force: f(p, eps) = M g + F_h
    + Cv eps' + M l0 eps''; lengthening, the same with -F_h. Both branches at 2 and 3 bar
    (where both have slipped fully since the reversal), to 0.03 mm."""
    rig, run = slow_cycle(law)
    m = rig.muscle
    tolerance = 0.03e-3 / m.rest_length
    for gauge in (2.0 * BAR, 3.0 * BAR):
        widths = []
        for rising, sign in ((True, 1.0), (False, -1.0)):
            eps, rate, acceleration = branch(run, gauge, rising)
            load = (LOAD_KG * 9.81 + sign * SLIP_N + m.viscous_friction_Ns * rate
                    + LOAD_KG * m.rest_length * acceleration)
            assert eps == pytest.approx(tondu_lopez_contraction(m, gauge, load), abs=tolerance)
            widths.append(eps)
        assert widths[1] - widths[0] > 10 * tolerance  # a loop, several mm wide
    assert np.all(np.abs(run["hysteresis_force"]) <= SLIP_N * (1 + 1e-12))


def test_two_hysteresis_laws_differ_after_a_reversal():
    """Same saturated branches, different shape: from the reversal at the top both unload at
    the full stiffness, then Maxwell-slip bends in four straight pieces and Bouc-Wen (n = 1)
    smoothly, so on the way from +F_h to -F_h (1.5 s as the pressure falls) they part."""
    _, slip = slow_cycle("maxwell-slip")
    _, bouc = slow_cycle("bouc-wen")
    after_top = (slip.time > 4.0) & (slip.time < 6.5)
    difference = np.abs(slip["hysteresis_force"] - bouc["hysteresis_force"])[after_top]
    assert difference.max() > 1.0  # N
    late = (slip.time > 7.0) & (slip.time < 7.5)
    np.testing.assert_allclose(slip["hysteresis_force"][late], -SLIP_N, atol=0.5)


def test_creep_after_a_pressure_step_by_hand():
    """Kelvin-Voigt: after a step from 2 to 4 bar (held on a small muscle by the regulator) the
    creep is J [4 bar + (2 bar - 4 bar) exp(-t / tau)], and the muscle pulls as Tondu-Lopez at
    eps - creep: f(p, eps - creep) = M g + Cv eps' + M l0 eps''."""
    compliance, tau = 0.005, 2.0
    rig = RigParams(load_kg=LOAD_KG, muscle={"coulomb_friction_N": 0.0},
                    start_gauge_pressure_bar=2.0,
                    regulator={"fill_time_constant_s": 0.005},
                    creep={"compliance_per_bar": compliance, "retardation_time_s": tau})
    x0 = rest_state(rig)
    assert x0[plant.CREEP] == pytest.approx(compliance * 2.0)
    t = np.round(np.arange(0, 6.0, 0.01), 9)
    run = simulate_rig(rig, times=t, commands=np.full(t.size, 4.0 / 0.6),
                       command_before=2.0 / 0.6)
    creep = compliance * (4.0 + (2.0 - 4.0) * np.exp(-t / tau))
    settled = t > 0.5
    # within 3e-5 (9 um of stroke): the pressure step itself takes the pilot's 5 ms
    np.testing.assert_allclose(run["creep"][settled], creep[settled], rtol=0, atol=3e-5)
    m = rig.muscle
    acceleration = np.gradient(run["eps_rate"], t)
    for i in np.flatnonzero(settled)[::50]:
        gauge = run.pressure[i] - rig.pneumatics.atmospheric_pressure
        load = (LOAD_KG * 9.81 + m.viscous_friction_Ns * run["eps_rate"][i]
                + LOAD_KG * m.rest_length * acceleration[i])
        assert run.contraction[i] - run["creep"][i] == pytest.approx(
            tondu_lopez_contraction(m, gauge, load), abs=1e-6)
    grew = run.contraction[-1] - run.contraction[np.searchsorted(t, 0.5)]
    assert 1e3 * grew * rig.muscle.rest_length > 2.0  # mm of creep after the pressure settled


def test_a_measured_rest_is_held_by_the_hysteresis():
    """A measured stroke and pressure that the static law does not balance: the elements
    carry the difference and the rig stays at rest; beyond their slip force it moves."""
    rig = RigParams(load_kg=LOAD_KG, muscle=DAMPED,
                    regulator={}, hysteresis={"slip_force_N": SLIP_N})
    balanced = tondu_lopez_contraction(rig.muscle, 3.0 * BAR, LOAD_KG * 9.81)
    stroke = (balanced + 0.002) * rig.muscle.rest_length  # 0.6 mm longer stroke than balance
    x0 = rest_state(rig, 3.0 * BAR, stroke=stroke)
    assert 0 < -x0[plant.HYSTERESIS:].sum() < SLIP_N
    t = np.round(np.arange(0, 0.5, 0.01), 9)
    run = simulate_rig(rig, times=t, commands=np.full(t.size, 5.0), initial_state=x0)
    np.testing.assert_allclose(run.stroke, stroke, atol=1e-9)
    far = rest_state(rig, 3.0 * BAR, stroke=stroke + 0.01)
    assert far[plant.HYSTERESIS:].sum() == pytest.approx(-SLIP_N)
    moved = simulate_rig(rig, times=t, commands=np.full(t.size, 5.0), initial_state=far)
    assert moved.stroke[-1] < stroke + 0.009


def test_hysteresis_and_creep_agree_with_the_oracle_and_are_off_by_default():
    rig = RigParams(load_kg=5.0, regulator={"dead_time_s": 0.03},
                    hysteresis={"slip_force_N": 8.0, "stiffness_N_mm": 10.0},
                    creep={"compliance_per_bar": 0.004, "retardation_time_s": 0.5})
    t = np.round(np.arange(0, 2.0, 0.01), 9)
    u = np.where(t < 1.0, 7.0, 3.0)
    compiled = simulate_rig(rig, times=t, commands=u, command_before=0.0)
    oracle = simulate_rig(rig, times=t, commands=u, command_before=0.0, engine="reference",
                          rtol=1e-9)
    np.testing.assert_allclose(compiled.stroke, oracle.stroke, rtol=0, atol=2e-6)
    np.testing.assert_allclose(compiled.pressure, oracle.pressure, rtol=0, atol=1e-4 * BAR)
    plain = simulate_rig(paper_rig_tests()[0], samples=101)
    assert np.all(plain["creep"] == 0.0) and np.all(plain["hysteresis_force"] == 0.0)
