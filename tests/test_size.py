"""pamsim size: the knee's muscle, rest length, pulley and valve for a motion.

Each piece against a hand computation or an independent path (the law's own functions,
the model-based controller's inversion, the mass in the muscle), the search's invariants
(the given design is in the grid, so the chosen one is never worse; a larger margin never
needs less muscle), and the shipped example end to end: the default knee cannot reach a
70 deg swing, the sized one can, and tracks it within 3 % NRMSE.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pamsim.cli import main
from pamsim.params import MuscleParams
from pamsim.references import GaitReference, SineReference
from pamsim.scenarios import Scenario, load_scenario
from pamsim.studies import size as sizing

EXAMPLE = "examples/size_knee_70deg.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(EXAMPLE)


@pytest.fixture(scope="module")
def result(scenario):
    return sizing.size_knee(scenario)


def _paper(**fields) -> sizing.CatalogueMuscle:
    return sizing.CatalogueMuscle("paper", MuscleParams(**fields), "paper Table I")


def test_peak_deg_scales_the_gait_and_keeps_its_shape():
    own = GaitReference().samples_deg()
    tall = GaitReference(peak_deg=70.0).samples_deg()
    assert tall.max() == pytest.approx(70.0, rel=1e-12)
    np.testing.assert_allclose(tall / own, 70.0 / own.max(), rtol=1e-12)
    with pytest.raises(ValueError, match="never flexes"):  # the pelvis height: -0.96 always
        GaitReference(column="pelvis_ty", peak_deg=10.0)


def test_envelope_is_the_tondu_lopez_law_by_hand():
    """At 0 deg both muscles sit at eps0: the most torque is Rp pi r0^2 p [a (1 - k eps)^2 - b]
    (paper Eq. 2) of the flexor at the supply's gauge pressure, the extensor at atmosphere."""
    m = MuscleParams()
    alpha, k, r0 = math.radians(20.0), 1.3, 0.010
    a, b = 3.0 / math.tan(alpha) ** 2, 1.0 / math.sin(alpha) ** 2
    p = 6.0e5
    for eps0 in (0.05, 0.15):
        by_hand = math.pi * r0 ** 2 * p * (a * (1.0 - k * eps0) ** 2 - b)
        most, least, eps1, eps2 = sizing._envelope(m, 0.3, 0.04, eps0, np.array([0.0]), p)
        assert most[0] == pytest.approx(by_hand, rel=1e-12)
        assert least[0] == pytest.approx(-by_hand, rel=1e-12)
    # at 0.5 rad the flexor shortens by Rp theta / l0, the extensor lengthens by as much
    *_, eps1, eps2 = sizing._envelope(m, 0.3, 0.04, 0.15, np.array([0.5]), p)
    assert eps1[0] == pytest.approx(0.15 + 0.04 * 0.5 / 0.3)
    assert eps2[0] == pytest.approx(0.15 - 0.04 * 0.5 / 0.3)


def test_friction_is_the_laws():
    from pamsim.laws.muscle import friction_force

    m = MuscleParams(viscous_friction_Ns=300.0, coulomb_friction_N=5.0)
    rates = np.array([-2.0, -0.01, 0.0, 0.003, 1.5])
    expected = [friction_force(r, 300.0, 5.0, m.friction_rate_width_per_s) for r in rates]
    np.testing.assert_allclose(sizing._friction(m, rates), expected, rtol=1e-12, atol=1e-15)


def test_demand_is_the_knees_inverse_dynamics_by_hand():
    """A sine: theta = c + A sin(w t), theta'' = -A w^2 sin(w t); the torque
    (I + m_p l^2) theta'' + (m/2 + m_p) g l sin(theta) with I = m l^2 / 3 (a rod)."""
    s = Scenario(reference=SineReference())
    d = sizing.demand(s)
    j = s.plant.joint
    inertia = j.shank_mass_kg * j.shank_length_m ** 2 / 3.0
    expected = (inertia * d.alpha + 0.5 * j.shank_mass_kg * j.gravity_m_s2 * j.shank_length_m
                * np.sin(d.theta))
    np.testing.assert_allclose(d.torque, expected, rtol=1e-12, atol=1e-12)
    assert d.period_kind == "period" and d.period_s == s.reference.period_s
    w = 2.0 * math.pi / s.reference.period_s
    amplitude = 0.5 * math.radians(s.reference.high_deg - s.reference.low_deg)
    assert np.max(np.abs(d.alpha)) == pytest.approx(amplitude * w * w, rel=1e-3)


def test_held_sum_pressures_are_the_controllers_and_the_bisections():
    """The closed form for a law linear in pressure, the bisection any law takes and the
    model-based controller's own inversion give one answer, and it gives the force asked."""
    from pamsim.controllers.inverse import desired_pressures
    from pamsim.params import KneeParams
    from pamsim.plants.knee import pack

    m = MuscleParams()
    total = 6.0e5
    eps1, eps2 = np.array([0.10, 0.18, 0.05]), np.array([0.20, 0.12, 0.25])
    needed = np.array([300.0, -150.0, 40.0])
    closed = sizing._pressures(m, eps1, eps2, needed, total, linear=True)
    bisected = sizing._pressures(m, eps1, eps2, needed, total, linear=False)
    np.testing.assert_allclose(closed, bisected, rtol=1e-9)
    given = sizing._force(m, closed[0], eps1) - sizing._force(m, closed[1], eps2)
    np.testing.assert_allclose(given, needed, rtol=1e-9)
    # the controller's inversion at the same contractions (theta from eps1, eps0 = mean)
    knee = KneeParams(muscle={"viscous_friction_Ns": 0.0, "coulomb_friction_N": 0.0})
    p = pack(knee)
    rp, l0 = knee.joint.pulley_radius, knee.muscle.rest_length
    theta = (0.12 - knee.joint.initial_contraction) * l0 / rp
    eps1, eps2 = knee.joint.initial_contraction + rp * theta / l0, \
        knee.joint.initial_contraction - rp * theta / l0
    ours = sizing._pressures(knee.muscle, np.array([eps1]), np.array([eps2]),
                             np.array([250.0]), total, linear=True)
    theirs = desired_pressures(np.array([theta, 0.0, 0.0]), p, 250.0 * rp, total)
    assert ours[0][0] == pytest.approx(theirs[0], rel=1e-9)
    assert ours[1][0] == pytest.approx(theirs[1], rel=1e-9)


def test_linearity_is_detected():
    assert sizing._is_linear(MuscleParams(), 6.0e5)
    assert sizing._is_linear(MuscleParams(static_law="chou-hannaford"), 6.0e5)
    assert not sizing._is_linear(MuscleParams(static_law="tondu-lopez-elastic",
                                              elastic_stress_bar=0.5), 6.0e5)


def test_air_is_the_mass_the_muscles_gain(scenario):
    """Isothermal (n = 1): each muscle's inflow is d(PV/RT)/dt, so the air per period is
    the sum of the increases of the mass PV/(RT) from sample to sample."""
    assert scenario.plant.pneumatics.polytropic_index == 1.0
    d = sizing.demand(scenario)
    m = MuscleParams()
    l0, rp, eps0 = 0.41, 0.04, 0.13
    rate = rp * d.omega / l0
    needed = d.torque / rp + sizing._friction(m, rate) - sizing._friction(m, -rate)
    total = 6.0e5
    air, (p1, p2), flows, (e1, e2) = sizing._air_and_volumes(
        m, scenario, d, l0, rp, eps0, needed, total, True)
    from pamsim.laws.geometry import volume

    g = scenario.plant.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    gained = 0.0
    for p_i, e_i in ((p1, e1), (p2, e2)):
        v = np.array([volume(e, m.radius, m.braid_angle, l0) for e in e_i])
        mass = (p_i + g.atmospheric_pressure) * v / rt
        steps = np.diff(np.append(mass, mass[0]))
        gained += np.sum(np.maximum(steps, 0.0))
        # over a period the muscle ends with the air it started with
        assert abs(np.sum(flows[0 if p_i is p1 else 1]) * d.dt) < 1e-3 * np.sum(np.abs(steps))
    assert float(air) == pytest.approx(gained, rel=0.05)


def test_the_given_design_is_in_the_grid_so_the_choice_is_never_larger():
    """The default knee reaches the shipped gait scaled to a 45 deg peak, and its muscle,
    length and contraction are on the grid: the smallest muscle found is no larger."""
    s = Scenario(reference=GaitReference(peak_deg=45.0))
    r = sizing.size_knee(s)
    assert r.given["feasible"]
    given_volume = math.pi * s.plant.muscle.radius ** 2 * s.plant.muscle.rest_length
    assert r.chosen.volume_m3 <= given_volume * (1 + 1e-12)
    assert r.chosen.torque_use <= 1.0 - r.margin
    tighter = sizing.size_knee(s, margin=0.5)
    assert tighter.chosen.volume_m3 >= r.chosen.volume_m3 * (1 - 1e-12)
    assert tighter.feasible <= r.feasible


def test_sized_example_reaches_where_the_default_cannot(scenario, result):
    from pamsim.checks.diagnostics import reference_warnings

    assert reference_warnings(scenario), "the default knee should not reach a 70 deg swing"
    assert not result.given["feasible"]
    assert any("stretched" in why for why in result.given["why_not"])
    assert reference_warnings(result.scenario) == []
    c = result.chosen
    # every angle of the reference, widened, keeps both muscles between rest length and slack
    angles = sizing._reach_angles(result.demand)
    shift = c.pulley_radius * angles / c.rest_length
    assert np.all(c.eps0 - shift >= 0) and np.all(c.eps0 + shift >= 0)
    assert np.all(c.eps0 + shift < c.muscle.muscle.slack_contraction)
    assert math.degrees(angles[-1]) >= 70.0 + sizing.ANGLE_MARGIN_DEG


def test_the_valve_is_grown_to_the_share_and_a_sufficient_one_kept(scenario, result):
    v = result.valve
    assert v["valve_scale"] >= 1.0
    if v["valve_scale"] > 1.0:
        # the demand over the grown valve takes at most the share (rounded up: a bit less)
        assert v["demanded_opening_with_given_valve"] / (
            v["max_area_mm2"] / v["given_max_area_mm2"]) <= sizing.VALVE_SHARE + 1e-12
    big = scenario.model_copy(update={"plant": scenario.plant.model_copy(update={
        "valve": scenario.plant.valve.model_copy(update={"max_area_mm2": 400.0})})})
    kept = sizing.size_valve(big, result.demand, result.chosen,
                             scenario.plant.pneumatics.supply_pressure
                             - scenario.plant.pneumatics.atmospheric_pressure)
    assert kept["valve_scale"] == 1.0 and kept["max_area_mm2"] == 400.0


def test_catalogue_fits_the_shipped_maps_and_reads_a_users_muscle(tmp_path):
    table = tmp_path / "my_muscle.toml"
    table.write_text("[plant.muscle]\nradius_mm = 8.0\nbraid_angle_deg = 24.0\n"
                     "correction_k = 1.5\nrest_length_m = 0.2\n")
    entries = sizing.catalogue([table])
    names = [e.name for e in entries]
    assert names == ["paper", "festo-dmsp-20", "festo-dmsp-10", "my_muscle"]
    festo = entries[1]
    assert festo.muscle.radius_mm == 10.0 and festo.muscle.static_law == "tondu-lopez"
    assert "Martens" in festo.source and "A1" in festo.source
    assert entries[3].muscle.radius_mm == 8.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nname = 1\n")
    with pytest.raises(ValueError, match="bad.toml: no \\[plant.muscle\\]"):
        sizing.catalogue([bad])
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[plant.muscle]\nradius_mm = -3.0\n")
    with pytest.raises(ValueError, match="wrong.toml.*radius_mm"):
        sizing.catalogue([wrong])


def test_pulley_range_is_searched_and_its_end_noted(scenario):
    r = sizing.size_knee(scenario, pulley_mm=(20.0, 30.0))
    assert r.candidates > sizing.size_knee(scenario).candidates
    assert 20.0 <= 1e3 * r.chosen.pulley_radius <= 30.0
    if 1e3 * r.chosen.pulley_radius in (20.0, 30.0):
        assert any("pulley radius" in note for note in r.notes)
    with pytest.raises(ValueError, match="--pulley-mm"):
        sizing.pulley_radii(scenario, (50.0, 10.0))


def test_no_feasible_design_is_a_clear_error():
    s = Scenario(reference=GaitReference(), plant={"joint": {"payload_kg": 100.0}})
    with pytest.raises(ValueError, match="no design of the catalogue.*N m"):
        sizing.size_knee(s)


def test_command_line_errors(tmp_path, capsys):
    assert main(["size", "examples/leg_gait.toml", "--out", str(tmp_path / "a"),
                 "--cost", "air"]) == 2
    assert "smallest muscles" in capsys.readouterr().err
    assert main(["size", EXAMPLE, "--out", str(tmp_path / "b"), "--margin", "1.5"]) == 2
    assert "--margin" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["size", EXAMPLE, "--out", str(tmp_path / "c"), "--pulley-mm", "abc"])
    assert main(["size", EXAMPLE, "--out", str(tmp_path / "d"), "--muscle",
                 str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert "muscle file (--muscle)" in err and "missing.toml" in err and "Traceback" not in err


@pytest.mark.slow
def test_size_writes_a_scenario_that_tracks_within_3_percent(tmp_path, capsys):
    out = tmp_path / "sized"
    assert main(["size", EXAMPLE, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "no reach warning" in printed
    summary = json.loads((out / "size.json").read_text())
    assert summary["check"]["reach_warnings"] == []
    assert summary["check"]["nrmse_pct"] <= 3.0
    assert (out / "size.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["check", str(out / "sized.toml")]) == 0
    assert "warning" not in capsys.readouterr().err
    sized = load_scenario(out / "sized.toml")
    assert sized.plant.joint.pulley_radius_mm == summary["chosen"]["pulley_radius_mm"]
    assert sized.plant.muscle.rest_length_m == summary["chosen"]["rest_length_m"]
    text = (out / "sized.toml").read_text()
    assert "sized by pamsim size" in text
    assert "# inertia_kgm2" in text  # a derived value stays derived


def test_the_legs_one_joint_pairs_are_sized_for_their_joints_demand(tmp_path, capsys):
    """The default leg on the shipped gait: each one-joint pair's design carries its joint's
    whole demand within the margin (checked here on the plant's own inverse dynamics and
    envelope), the knee pair (the paper's muscle, on the grid) is no larger than given, the
    two-joint pair is kept, and the sized leg tracks each joint within 3 % NRMSE."""
    from pamsim.plants import leg
    from pamsim.scenarios.plant import load_plant_scenario

    scenario = load_plant_scenario("examples/leg_gait.toml")
    result = sizing.size_leg(scenario)
    assert set(result.pairs) == {"hip", "knee", "ankle"}
    assert "two joints" in result.kept["rectus-hamstrings"]
    sized = result.scenario.plant
    assert sized.pairs[3] == scenario.plant.pairs[3]
    p = leg.pack(sized)
    total = sized.pneumatics.supply_pressure - sized.pneumatics.atmospheric_pressure
    for k, name in enumerate(("hip", "knee", "ankle")):
        d = result.pairs[name]
        assert d["torque_use"] <= 1.0 - result.margin
        a = sized.pairs[k].a
        assert a.muscle.rest_length_m == d["rest_length_m"]
        assert abs(a.arms[k]) == pytest.approx(1e-3 * d["pulley_radius_mm"])
        # the envelope at the demand's angles, from the packed plant's own geometry
        for i in range(0, result.demand_q.shape[0], 25):
            q = result.demand_q[i]
            eps_a, _ = leg.muscle_kinematics(p, 2 * k, q, np.zeros(3))
            eps_b, _ = leg.muscle_kinematics(p, 2 * k + 1, q, np.zeros(3))
            pulls = 1.0 if result.demand_torque[i, k] * a.arms[k] > 0 else 0.0  # muscle a?
            full = abs(a.arms[k]) * (pulls * sizing._force(a.muscle, total, eps_a)
                                     + (1.0 - pulls) * sizing._force(a.muscle, total, eps_b))
            # within the margin (the braid friction, which the sizing adds, is small here)
            assert abs(result.demand_torque[i, k]) <= full * (1.0 - result.margin) * 1.02
    knee = result.pairs["knee"]
    assert knee["muscle_volume_cm3"] <= knee["given"]["muscle_volume_cm3"] + 1e-9
    check = sizing.check_sized_leg(result)
    assert max(check["nrmse_pct_by_joint"].values()) <= 3.0
    files = sizing.write_leg_outputs(tmp_path, scenario, result)
    assert [f.name for f in files] == ["sized.toml", "size.json", "size.png"]
    again = load_plant_scenario(tmp_path / "sized.toml")
    assert again.plant == sized
    assert "sized by pamsim size" in (tmp_path / "sized.toml").read_text()
