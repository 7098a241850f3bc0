"""ISO 6358 flow law, conversions to and from the orifice law, and the valve opening lag."""
import math

import numpy as np
import pytest

from pamsim.controllers.pid import PIDParams
from pamsim.laws.flow import critical_pressure_ratio, orifice_mass_flow
from pamsim.laws.iso6358 import (
    ANR_DENSITY,
    DM3_PER_S_BAR,
    effective_area_from_sonic_conductance,
    iso6358_flow_function,
    iso6358_mass_flow,
    sonic_conductance_from_orifice,
    volumetric_flow_anr,
)
from pamsim.params import KneeParams, ValveParams
from pamsim.plants.knee import AIR_FLEXOR, P_FLEXOR, VALVE
from pamsim.references import SineReference, SquareReference
from pamsim.run.simulation import simulate


def test_catalogue_worked_example():
    """SMC's catalogue formula, Q = 600 C (P1 + 0.1) sqrt(1 - ((r - b)/(1 - b))^2) [l/min ANR],
    P in MPa gauge: C = 2 dm^3/(s bar), b = 0.3, 0.5 -> 0.4 MPa gauge, 20 degC gives 466.3."""
    q = volumetric_flow_anr(2.0 * DM3_PER_S_BAR, 0.3, 6.0e5, 5.0e5)
    r = 0.5 / 0.6
    assert q == pytest.approx(600 * 2 * 0.6 * math.sqrt(1 - ((r - 0.3) / 0.7) ** 2), rel=1e-12)
    assert q == pytest.approx(466.34, abs=0.01)
    # choked: Q = 600 C (P1 + 0.1) = 720 l/min, whatever the downstream pressure below b
    assert volumetric_flow_anr(2.0 * DM3_PER_S_BAR, 0.3, 6.0e5, 1.0e5) == pytest.approx(720.0)


def test_iso_flow_function_shape():
    b, r_lam = 0.3, 0.999
    assert iso6358_flow_function(0.0, b, r_lam, 0.5) == 1.0
    assert iso6358_flow_function(b, b, r_lam, 0.5) == 1.0
    assert iso6358_flow_function(b + 1e-9, b, r_lam, 0.5) == pytest.approx(1.0, abs=1e-6)
    assert iso6358_flow_function(1.0, b, r_lam, 0.5) == 0.0
    below = iso6358_flow_function(r_lam - 1e-12, b, r_lam, 0.5)
    above = iso6358_flow_function(r_lam + 1e-12, b, r_lam, 0.5)
    assert above == pytest.approx(below, rel=1e-6)  # continuous at the laminar threshold
    r = np.linspace(0, 1, 2001)
    phi = np.array([iso6358_flow_function(x, b, r_lam, 0.5) for x in r])
    assert np.all(np.diff(phi) <= 1e-15)
    assert np.max(np.abs(np.diff(phi[-50:]) / np.diff(r[-50:]))) < 1e3  # finite slope at r = 1


def test_iso_flow_is_antisymmetric_and_scales():
    c = 5 * DM3_PER_S_BAR
    forward = iso6358_mass_flow(6e5, 3e5, c, 0.4, 0.999, 300.0, 0.5)
    assert iso6358_mass_flow(3e5, 6e5, c, 0.4, 0.999, 300.0, 0.5) == -forward
    assert iso6358_mass_flow(6e5, 3e5, 2 * c, 0.4, 0.999, 300.0, 0.5) == pytest.approx(2 * forward)
    assert iso6358_mass_flow(4e5, 4e5, c, 0.4, 0.999, 300.0, 0.5) == 0.0
    # choked: C rho0 P1 sqrt(T0 / T1)
    assert iso6358_mass_flow(6e5, 1e5, c, 0.4, 0.999, 300.0, 0.5) == pytest.approx(
        c * ANR_DENSITY * 6e5 * math.sqrt(293.15 / 300.0))


def test_orifice_and_iso_agree_when_choked_and_convert_both_ways():
    area = 33.2e-6
    c = sonic_conductance_from_orifice(area)
    assert effective_area_from_sonic_conductance(c) == pytest.approx(area, rel=1e-14)
    for temperature in (250.0, 300.0, 350.0):
        orifice = orifice_mass_flow(7e5, 2e5, area, 1.0, 287.0, temperature, 1.4, 0.995)
        iso = iso6358_mass_flow(7e5, 2e5, c, critical_pressure_ratio(1.4), 0.999, temperature,
                                0.5)
        assert iso == pytest.approx(orifice, rel=1e-12)


def test_valve_params_resolve_the_conductance():
    default = ValveParams()
    assert default.sonic_conductance == pytest.approx(
        sonic_conductance_from_orifice(default.max_area * default.discharge_coefficient))
    assert ValveParams(sonic_conductance_dm3_s_bar=4.0).sonic_conductance == pytest.approx(4e-8)
    assert ValveParams().time_constant == 0.0
    assert ValveParams(bandwidth_hz=100.0).time_constant == pytest.approx(1 / (200 * math.pi))


def test_knee_runs_on_the_iso_law_with_mass_balance():
    plant = KneeParams(valve=ValveParams(flow_law="iso6358"))
    result = simulate(plant, PIDParams(), SineReference(), duration=4.0)
    orifice = simulate(KneeParams(), PIDParams(), SineReference(), duration=4.0)
    assert result.metrics().nrmse_pct == pytest.approx(orifice.metrics().nrmse_pct, rel=0.3)
    g = plant.pneumatics
    mass = result["p_flexor"] * result["volume_flexor"] / (g.gas_constant_J_kgK * g.temperature_K)
    assert np.max(np.abs(mass - mass[0] - result.states[:, AIR_FLEXOR])) < 1e-6 * np.ptp(mass)


def test_valve_lag_is_first_order():
    """A saturated command (huge kp, far reference): the opening is 1 - exp(-t / tau)."""
    plant = KneeParams(valve=ValveParams(bandwidth_hz=50.0))
    tau = plant.valve.time_constant
    result = simulate(plant, PIDParams(kp_per_rad=1e4, ki_per_rad_s=0.0, kd_s_per_rad=0.0),
                      SquareReference(low_deg=-40.0, high_deg=40.0, period_s=2.0), duration=0.03,
                      start_angle=0.0)
    assert np.all(result.command[:-1] == 1.0)
    expected = 1.0 - np.exp(-result.time / tau)
    # RK4 at h / tau = 0.08: a global error of order (h / tau)^4 / 24, about 1e-7
    np.testing.assert_allclose(result.states[:, VALVE], expected, atol=1e-6)
    ideal = simulate(KneeParams(), PIDParams(kp_per_rad=1e4, ki_per_rad_s=0.0, kd_s_per_rad=0.0),
                     SquareReference(low_deg=-40.0, high_deg=40.0, period_s=2.0), duration=0.03,
                     start_angle=0.0)
    assert np.all(ideal.states[:, VALVE] == 0.0)
    # the lagged valve fills the flexor later
    assert result.states[5, P_FLEXOR] < ideal.states[5, P_FLEXOR]


def test_a_derived_conductance_follows_the_orifice_and_a_datasheet_one_stays():
    from pamsim.plants.knee import DISCHARGE, MAX_AREA, SONIC_CONDUCTANCE, pack

    p = pack(KneeParams(valve=ValveParams(max_area_mm2=83.0)))
    expected = sonic_conductance_from_orifice(p[MAX_AREA] * p[DISCHARGE])
    assert p[MAX_AREA] == pytest.approx(83.0e-6)
    assert p[SONIC_CONDUCTANCE] == pytest.approx(expected, rel=1e-12)
    given = pack(KneeParams(valve=ValveParams(max_area_mm2=83.0, sonic_conductance_dm3_s_bar=3.0)))
    assert given[SONIC_CONDUCTANCE] == pytest.approx(3.0e-8)  # a datasheet's C stays
