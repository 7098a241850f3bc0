"""The pressure-regulator valve feeding the rig: set-point map, delay, pilot lag, flow limits."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pamsim.laws.iso6358 import volumetric_flow_anr
from pamsim.laws.regulator import conductance_from_nominal_flow, set_pressure
from pamsim.params import BAR, RigParams
from pamsim.run.rig import delayed_commands, simulate_rig
from pamsim.units import ANR_DENSITY, ANR_TEMPERATURE


def test_set_point_map_dead_zone_and_saturation():
    gain = 0.6 * BAR  # Pa/V
    assert set_pressure(0.4, gain, 0.5, 6 * BAR) == 0.0
    assert set_pressure(2.5, gain, 0.5, 6 * BAR) == pytest.approx(1.2 * BAR)
    assert set_pressure(10.0, gain, 0.5, 5.5 * BAR) == 5.5 * BAR  # saturated
    assert set_pressure(10.0, gain, 0.0, 7 * BAR) == pytest.approx(6 * BAR)


def test_nominal_flow_round_trip():
    """1400 l/min from 6 to 5 bar gauge (a VPPM-6L's rating) is 5.5 dm^3/(s bar) with b = 0.3."""
    c = conductance_from_nominal_flow(1400.0, 0.3)
    assert c / 1e-8 == pytest.approx(5.506, rel=1e-3)
    assert volumetric_flow_anr(c, 0.3, 7e5, 6e5) == pytest.approx(1400.0, rel=1e-12)


def test_delayed_commands_are_interval_means_of_the_shifted_signal():
    t = np.round(np.arange(11) * 0.1, 12)
    u = np.where(t < 0.5, 0.0, 1.0)
    out = delayed_commands(t, u, 0.25, before=0.0)
    expected = np.array([0, 0, 0, 0, 0, 0, 0, 0.5, 1, 1, 1])
    np.testing.assert_allclose(out, expected, atol=1e-12)
    np.testing.assert_array_equal(delayed_commands(t, u, 0.0, 0.0), u)
    # continuous in the delay: a small change moves one interval's mean a little
    assert np.abs(delayed_commands(t, u, 0.26, 0.0) - out).max() == pytest.approx(0.1)


def heavy(**regulator) -> RigParams:
    """A load the muscle cannot lift, in a large dead volume: the regulator's flow limits."""
    return RigParams(load_kg=900.0, dead_volume_cm3=2000.0, duration_s=0.2,
                     regulator={"fill_time_constant_s": 1e-3, **regulator})


def test_fill_and_exhaust_at_the_regulators_flow_capacity():
    """Choked (b = 0.3): filling dp/dt = R T C rho0 P_s sqrt(T0/T) / V, constant; venting
    dp/dt = -R T C_ex rho0 p sqrt(T0/T) / V, an exponential decay of the absolute pressure."""
    rig = heavy(exhaust_flow_l_min=700.0, exhaust_time_constant_s=1e-3)
    g = rig.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    volume = math.pi * rig.muscle.radius ** 2 * rig.muscle.rest_length + 2e-3
    root = math.sqrt(ANR_TEMPERATURE / g.temperature_K)
    fill = rt * rig.regulator.fill_conductance * ANR_DENSITY * g.supply_pressure * root / volume
    t = np.round(np.arange(0, 1.5, 0.005), 9)
    u = np.where(t < 0.6, 10.0, 0.0)
    run = simulate_rig(rig, times=t, commands=u)
    p = run.pressure
    rising = (p > 1.3 * BAR) & (p < 0.3 * g.supply_pressure) & (t < 0.6)
    slope = np.diff(p)[rising[:-1] & rising[1:]] / 0.005
    np.testing.assert_allclose(slope, fill, rtol=2e-3)
    rate = rt * rig.regulator.exhaust_conductance * ANR_DENSITY * root / volume
    falling = (t > 0.61) & (p > 3.5 * BAR)  # choked while p > atmosphere / b
    decay = np.diff(np.log(p))[falling[:-1] & falling[1:]] / 0.005
    np.testing.assert_allclose(-decay, rate, rtol=2e-3)
    assert rate * g.supply_pressure < 0.6 * fill  # half the exhaust capacity: slower venting


def two_lags(t, tau_pilot, tau_main):
    """Step response of the pilot lag followed by the main stage's lag (t >= 0)."""
    t = np.maximum(t, 0.0)
    return 1.0 - (tau_pilot * np.exp(-t / tau_pilot) - tau_main * np.exp(-t / tau_main)) / (
        tau_pilot - tau_main)


def test_small_muscle_follows_delay_pilot_and_main_stage():
    """A 7 mm muscle held on its stop: after the dead time the outlet follows the pilot lag
    (tau_fill) and the main stage's (2 ms) in series, and falls with tau_exhaust."""
    rig = RigParams(load_kg=900.0, regulator={"dead_time_s": 0.08, "fill_time_constant_s": 0.03,
                                              "exhaust_time_constant_s": 0.06})
    t = np.round(np.arange(0, 1.0, 0.002), 9)
    u = np.where(t < 0.5, 5.0, 0.0)
    run = simulate_rig(rig, times=t, commands=u, command_before=0.0)
    gauge = (run.pressure - rig.pneumatics.atmospheric_pressure) / BAR
    rise = 3.0 * two_lags(t - 0.08, 0.03, 0.002)
    fall = 3.0 * (1.0 - two_lags(t - 0.58, 0.06, 0.002))
    expected = np.where(t < 0.58, rise, fall)
    # within 1 % of the set pressure (the main stage's flow is capacity-limited at first)
    np.testing.assert_allclose(gauge, expected, atol=0.03)
    steady = (t > 0.35) & (t < 0.5)
    np.testing.assert_allclose(gauge[steady], expected[steady], atol=1e-3)
    assert np.all(gauge[t <= 0.08] == 0.0)  # nothing before the dead time has passed


def test_regulator_rig_lifts_a_load_and_matches_the_oracle():
    rig = RigParams(load_kg=5.0, regulator={"dead_time_s": 0.05, "command_V": 5.0})
    compiled = simulate_rig(rig, samples=101)
    oracle = simulate_rig(rig, samples=101, engine="reference", rtol=1e-9)
    # lift-off: the pilot reaches the lifting pressure f(p, 0) = M g after the dead time
    m = rig.muscle
    a, b = 3 / math.tan(m.braid_angle) ** 2, 1 / math.sin(m.braid_angle) ** 2
    lifting = 5.0 * 9.81 / (math.pi * m.radius**2 * (a - b)) / BAR
    fine = np.linspace(0.0, 0.05, 50001)
    outlet = 0.05 + fine[np.searchsorted(3.0 * two_lags(fine, 0.02, 0.002), lifting)]
    assert compiled.lift_off_time == pytest.approx(outlet, abs=2e-4)
    assert compiled.lift_off_time == pytest.approx(oracle.lift_off_time, abs=1e-6)
    np.testing.assert_allclose(compiled.length, oracle.length, rtol=0, atol=1e-8)
    np.testing.assert_allclose(compiled.pressure, oracle.pressure, rtol=0, atol=1e-5 * BAR)
    assert compiled.pressure[-1] == pytest.approx(4.0 * BAR, rel=1e-3)  # 3 bar gauge set
    with pytest.raises(ValueError, match=r"regulator set points must be finite and lie in \[0, "
                                         r"10\] V"):
        simulate_rig(rig, times=[0.0, 0.1], commands=[1.0, 11.0])


def test_slew_rate_limit_hand_values():
    from pamsim.laws.regulator import slew_limited

    assert slew_limited(1.0e6, 6.0e5, 0.0) == 6.0e5       # limited while rising
    assert slew_limited(-1.0e6, 6.0e5, 0.0) == -1.0e6     # no limit set falling
    assert slew_limited(-1.0e6, 0.0, 2.0e5) == -2.0e5
    assert slew_limited(3.0e5, 6.0e5, 2.0e5) == 3.0e5     # within the limits: the lag's own
    assert slew_limited(7.0e5, 0.0, 0.0) == 7.0e5         # 0 and 0: no limit at all


def test_a_slew_limited_regulator_climbs_at_its_rate_whatever_the_steps_size():
    """Steps of 0.6 and 2.7 bar on a muscle held on its stop: with a rising limit of
    6 bar/s both climb at 6 bar/s (a lag alone climbs the larger step faster), fall at the
    falling limit, and settle where the unlimited regulator settles; off by default, the
    run is the unlimited one."""
    t = np.round(np.arange(0, 2.5, 0.002), 9)
    u = np.where(t < 0.5, 1.0, np.where(t < 1.2, 4.5, 0.5))  # 0.6 bar, then +2.1, then -2.4

    def gauge(**regulator):
        rig = RigParams(load_kg=900.0, regulator={"fill_time_constant_s": 0.03,
                                                  "exhaust_time_constant_s": 0.06, **regulator})
        run = simulate_rig(rig, times=t, commands=u, command_before=0.0)
        return (run.pressure - rig.pneumatics.atmospheric_pressure) / BAR

    free, limited = gauge(), gauge(rise_rate_bar_s=6.0, fall_rate_bar_s=4.0)
    slope = np.diff(limited) / np.diff(t)
    first, second, third = (t[1:] < 0.5), (t[1:] > 0.5) & (t[1:] < 1.2), t[1:] > 1.2
    assert slope[first].max() == pytest.approx(6.0, rel=0.02)
    assert slope[second].max() == pytest.approx(6.0, rel=0.02)
    assert slope[third].min() == pytest.approx(-4.0, rel=0.02)
    assert (np.diff(free) / np.diff(t))[second].max() > 20.0  # the lag alone: far faster
    for end in (0.5, 1.2, 2.5):  # settled where the unlimited regulator settles
        k = np.searchsorted(t, end) - 1
        assert limited[k] == pytest.approx(free[k], abs=2e-3)
    np.testing.assert_array_equal(gauge(rise_rate_bar_s=0.0, fall_rate_bar_s=0.0), free)


def test_set_point_play_hand_values():
    """A play of half-width 0.5 V: dragged at 0.5 V behind a command that moves beyond it,
    held while the command moves within it; with a drift time the offset decays by
    exp(-dt / tau) over each interval."""
    from pamsim.laws.regulator import set_point_play

    t = np.arange(6.0)
    u = np.array([0.0, 2.0, 2.3, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(set_point_play(t, u, 0.5, 0.0, 0.0),
                               [0.0, 1.5, 1.8, 1.5, 1.5, 1.5])
    drifting = set_point_play(t, u, 0.5, 2.0, 0.0)
    d = math.exp(-0.5)
    first = 2.0 + (1.5 - 2.0) * d       # 1.5 drifts towards 2.0 over t = 1..2
    second = max(first, 2.3 - 0.5)      # then the play clamps at 2.3 - 0.5
    third = 1.0 + 0.5                   # 2.3 + (1.8 - 2.3) d = 2.0 is clamped to 1.5
    np.testing.assert_allclose(drifting[:4], [0.0, 1.5, second, third])
    np.testing.assert_allclose(drifting[4:], [1.0 + 0.5 * d, 1.0 + 0.5 * d * d])
    np.testing.assert_array_equal(set_point_play(t, u, 0.0, 2.0, 0.0), u)  # off


def test_a_regulator_with_hysteresis_settles_off_its_map_and_drifts_back():
    """Up to 3 bar and down to 1.5 bar: with a 0.1 bar band the pressure settles 0.05 bar
    under the map from below and 0.05 bar above it from above; with a drift time of 1 s
    the offset is gone after a few seconds. Off by default: the run without a band."""
    t = np.round(np.arange(0, 7.0, 0.002), 9)
    u = np.where(t < 1.0, 5.0, 2.5)  # 3 bar, then 1.5 bar gauge on the default map

    def gauge(**regulator):
        rig = RigParams(load_kg=900.0, regulator=regulator)
        run = simulate_rig(rig, times=t, commands=u, command_before=0.0)
        return (run.pressure - rig.pneumatics.atmospheric_pressure) / BAR

    free, banded = gauge(), gauge(hysteresis_bar=0.1)
    drifting = gauge(hysteresis_bar=0.1, drift_time_s=1.0)
    at = {s: np.searchsorted(t, s) - 1 for s in (1.0, 1.8, 7.0)}
    assert banded[at[1.0]] == pytest.approx(free[at[1.0]] - 0.05, abs=2e-3)
    assert banded[at[1.8]] == pytest.approx(free[at[1.8]] + 0.05, abs=2e-3)
    assert banded[at[7.0]] == pytest.approx(1.55, abs=2e-3)  # held above the map
    assert drifting[at[1.8]] < banded[at[1.8]]                # drifting back already
    assert drifting[at[7.0]] == pytest.approx(1.5, abs=2e-3)  # back on the map
    np.testing.assert_array_equal(gauge(hysteresis_bar=0.0, drift_time_s=1.0), free)


def test_a_delay_of_its_own_per_change_is_the_fixed_delay_when_they_are_equal():
    from pamsim.run.rig import varying_delay_commands

    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.005, 0.02, 300))
    u = rng.uniform(0.0, 10.0, 300)
    for delay in (0.013, 0.2):
        np.testing.assert_allclose(varying_delay_commands(t, u, np.full(300, delay), 1.5),
                                   delayed_commands(t, u, delay, 1.5), rtol=1e-9, atol=1e-9)


def test_a_step_from_an_empty_regulator_waits_longer():
    """dead_time 30 ms and 120 ms more from empty, decaying over 0.5 bar: the step from
    0 bar arrives 150 ms after the command, the step down from 3 bar 30 ms (+ 0.3 us)
    after it, and with the extra off both arrive 30 ms late."""
    from pamsim.params import RigParams
    from pamsim.run.rig import regulator_commands

    t = np.round(np.arange(0.0, 1.0, 0.001), 9)
    u = np.where(t < 0.2, 0.0, np.where(t < 0.6, 5.0, 2.5))
    rig = RigParams(regulator={"dead_time_s": 0.03, "empty_dead_time_s": 0.12})
    arrived = regulator_commands(t, u, rig.regulator, 0.0)
    first = t[np.argmax(arrived > 2.5)]
    second = t[np.argmax((t > 0.6) & (arrived < 4.9))]
    assert first == pytest.approx(0.2 + 0.15, abs=1.5e-3)
    assert second == pytest.approx(0.6 + 0.03 + 0.12 * math.exp(-3.0 / 0.5), abs=1.5e-3)
    plain = regulator_commands(t, u, RigParams(regulator={"dead_time_s": 0.03}).regulator, 0.0)
    np.testing.assert_array_equal(plain, delayed_commands(t, u, 0.03, 0.0))
