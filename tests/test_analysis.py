"""Linearisation about a rest state (pamsim.studies.analysis) against hand-derived Jacobians.

Every expected number below comes from the laws written out by hand (Tondu-Lopez
force, braid-geometry volume, isothermal chamber, orifice flow, joint equation), not
from pamsim's kernels.
"""
import math

import numpy as np
import pytest

from pamsim.params import KneeParams
from pamsim.run.simulation import equilibrium_state
from pamsim.studies.analysis import input_names, linear_state_names, linearise

GAUGE_MEAN = 3.0e5  # Pa: half the default supply's gauge pressure


def hand_terms(plant: KneeParams, theta: float, x0: np.ndarray) -> dict:
    """The Jacobian entries of the closed-valve knee at rest, from the laws by hand."""
    m, j, g = plant.muscle, plant.joint, plant.pneumatics
    r0, l0, rp, k = m.radius, m.rest_length, j.pulley_radius, m.correction_k
    alpha = m.braid_angle
    a, b = 3.0 / math.tan(alpha) ** 2, 1.0 / math.sin(alpha) ** 2
    # a rod about its end, plus the payload as a point mass at its far end
    inertia = j.shank_mass_kg * j.shank_length_m ** 2 / 3.0 + j.payload_kg * j.shank_length_m ** 2
    area = math.pi * r0 ** 2
    eps = (j.initial_contraction + rp * theta / l0, j.initial_contraction - rp * theta / l0)
    p_abs = (x0[2], x0[3])
    p_gauge = [p - g.atmospheric_pressure for p in p_abs]
    force_per_pa = [area * (a * (1 - k * e) ** 2 - b) for e in eps]          # f = g p
    dforce_deps = [area * pg * a * 2 * (1 - k * e) * (-k) for pg, e in zip(p_gauge, eps)]
    scale = area / math.sin(alpha) ** 2
    cos2 = math.cos(alpha) ** 2

    def volume(e):
        length = l0 * (1 - e)
        return scale * (length - cos2 * length ** 3 / l0 ** 2)

    def dvolume_deps(e):
        return -scale * l0 * (1 - 3 * cos2 * (1 - e) ** 2)

    # contraction rates per joint rate: +rp/l0 for the flexor, -rp/l0 for the extensor
    sign = (1.0, -1.0)
    n = g.polytropic_index
    out = {
        "inertia": inertia,
        "w_theta": (rp * (dforce_deps[0] * rp / l0 + dforce_deps[1] * rp / l0)
                    - (0.5 * j.shank_mass_kg + j.payload_kg) * j.gravity_m_s2
                    * j.shank_length_m * math.cos(theta)) / inertia,
        "w_p1": rp * force_per_pa[0] / inertia,
        "w_p2": -rp * force_per_pa[1] / inertia,
        "p1_omega": -n * p_abs[0] / volume(eps[0]) * dvolume_deps(eps[0]) * sign[0] * rp / l0,
        "p2_omega": -n * p_abs[1] / volume(eps[1]) * dvolume_deps(eps[1]) * sign[1] * rp / l0,
        "volumes": (volume(eps[0]), volume(eps[1])),
        "rate_per_omega": rp / l0,
    }
    return out


def hand_orifice_flow(p_up, p_down, plant: KneeParams) -> float:
    """Isentropic orifice mass flow at full opening [kg/s] (choked or subsonic)."""
    v, g = plant.valve, plant.pneumatics
    gamma, r = g.heat_capacity_ratio, p_down / p_up
    r_crit = (2 / (gamma + 1)) ** (gamma / (gamma - 1))
    if r <= r_crit:
        psi = (2 / (gamma + 1)) ** (1 / (gamma - 1)) * math.sqrt(gamma / (gamma + 1))
    else:
        assert r < g.laminar_ratio
        psi = math.sqrt(gamma / (gamma - 1) * (r ** (2 / gamma) - r ** ((gamma + 1) / gamma)))
    return (v.max_area * v.discharge_coefficient * p_up * psi
            * math.sqrt(2 / (g.gas_constant_J_kgK * g.temperature_K)))


@pytest.mark.parametrize("theta, joint", [
    (0.0, {}),
    (0.35, {}),
    (0.35, {"payload_kg": 2.0, "external_torque_Nm": 5.0}),  # a load held at rest
])
def test_jacobian_matches_the_laws_by_hand(theta, joint):
    plant = KneeParams(joint=joint)
    x0 = equilibrium_state(plant, theta, GAUGE_MEAN)
    lin = linearise(plant, x0, valve_side="positive")
    h = hand_terms(plant, theta, x0)
    a, i = lin.a, {name: k for k, name in enumerate(lin.state_names)}
    assert lin.state_names == ("theta", "omega", "p_flexor", "p_extensor")
    assert lin.input_names == ("valve_command", "external_torque")
    assert lin.inertia == pytest.approx(h["inertia"], rel=1e-12)
    m = plant.muscle
    damping = 2 * h["rate_per_omega"] * plant.joint.pulley_radius * (
        m.viscous_friction_Ns + m.coulomb_friction_N / m.friction_rate_width_per_s)
    expected = {("theta", "omega"): 1.0,
                ("omega", "theta"): h["w_theta"],
                ("omega", "omega"): -damping / h["inertia"],
                ("omega", "p_flexor"): h["w_p1"],
                ("omega", "p_extensor"): h["w_p2"],
                ("p_flexor", "omega"): h["p1_omega"],
                ("p_extensor", "omega"): h["p2_omega"]}
    for (row, col), value in expected.items():
        assert a[i[row], i[col]] == pytest.approx(value, rel=1e-7), (row, col)
    others = [(r, c) for r in i for c in i if (r, c) not in expected]
    for row, col in others:  # at rest nothing else moves: no flow, no volume change
        assert a[i[row], i[col]] == 0.0, (row, col)
    # input: a positive command fills the flexor from supply, empties the extensor
    g = plant.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    fill = hand_orifice_flow(g.supply_pressure, x0[2], plant)
    empty = -hand_orifice_flow(x0[3], g.atmospheric_pressure, plant)
    v1, v2 = h["volumes"]
    assert lin.b[i["p_flexor"], 0] == pytest.approx(rt * fill / v1, rel=1e-9)
    assert lin.b[i["p_extensor"], 0] == pytest.approx(rt * empty / v2, rel=1e-9)
    assert lin.b[i["omega"], 0] == 0.0 and lin.b[i["theta"], 0] == 0.0
    # external torque: (I + m_p l^2) theta'' gains tau, and nothing else sees it
    torque = lin.b[:, 1]
    assert torque[i["omega"]] == pytest.approx(1.0 / h["inertia"], rel=1e-9)
    assert np.count_nonzero(torque) == 1 and np.all(lin.d[:, 1] == 0.0)


def test_valve_sides_are_the_one_sided_slopes_and_their_mean():
    plant = KneeParams()
    x0 = equilibrium_state(plant, 0.35, GAUGE_MEAN)
    sides = {s: linearise(plant, x0, valve_side=s).b[:, 0] for s in ("positive", "negative",
                                                                      "mean")}
    assert np.allclose(sides["mean"], 0.5 * (sides["positive"] + sides["negative"]), rtol=1e-12)
    # a negative command fills the extensor and empties the flexor: different flows
    g = plant.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    v1 = hand_terms(plant, 0.35, x0)["volumes"][0]
    assert sides["negative"][2] == pytest.approx(
        rt * hand_orifice_flow(x0[2], g.atmospheric_pressure, plant) / v1, rel=1e-9)
    assert not np.isclose(sides["positive"][2], sides["negative"][2], rtol=0.05)


def test_symmetric_knee_sees_the_same_differential_slope_on_either_side():
    plant = KneeParams()
    x0 = equilibrium_state(plant, 0.0, GAUGE_MEAN)
    diffs = [np.diff(linearise(plant, x0, valve_side=s).b[2:4, 0])[0]
             for s in ("positive", "negative", "mean")]
    assert diffs == pytest.approx([diffs[2]] * 3, rel=1e-12)


def test_central_differences_converge():
    plant = KneeParams()
    x0 = equilibrium_state(plant, 0.35, GAUGE_MEAN)
    fine, coarse = linearise(plant, x0), linearise(plant, x0, relative_step=6e-5)
    assert np.allclose(fine.a, coarse.a, rtol=1e-6, atol=1e-9 * np.abs(fine.a).max())


def test_damping_claim_holds_only_without_coulomb_friction():
    """The default Cv = 300 N s gives 0.8 at theta = 0 only with Cc = 0 (or Cc saturated).

    By hand at theta = 0: torque stiffness K = -I (A_wt + A_w1 A_1w + A_w2 A_2w), damping
    c = 2 (Rp^2 / l0) (Cv + Cc / w), wn = sqrt(K / I), zeta = c / (2 sqrt(K I)). With the
    defaults Cc / w = 10 N / 0.01 1/s = 1000 N s of extra viscous friction at rest.
    """
    plant = KneeParams()
    m, j = plant.muscle, plant.joint
    x0 = equilibrium_state(plant, 0.0, GAUGE_MEAN)
    h = hand_terms(plant, 0.0, x0)
    stiffness = -h["inertia"] * (h["w_theta"] + h["w_p1"] * h["p1_omega"]
                                 + h["w_p2"] * h["p2_omega"])
    assert m.coulomb_friction_N / m.friction_rate_width_per_s == 1000.0
    rate_gain = 2 * j.pulley_radius ** 2 / m.rest_length
    zeta_viscous = rate_gain * m.viscous_friction_Ns / (2 * math.sqrt(stiffness * h["inertia"]))
    zeta_rest = rate_gain * 1300.0 / (2 * math.sqrt(stiffness * h["inertia"]))
    wn_hz = math.sqrt(stiffness / h["inertia"]) / (2 * math.pi)
    assert round(zeta_viscous, 1) == 0.8 and zeta_rest > 3.0  # the claim, and what it misses

    no_coulomb = KneeParams(muscle={"coulomb_friction_N": 0.0})
    for lin, zeta in ((linearise(no_coulomb, x0), zeta_viscous),
                      (linearise(plant, x0, coulomb="sliding"), zeta_viscous),
                      (linearise(plant, x0), zeta_rest)):
        frequency, damping = lin.mechanical_mode()
        assert frequency == pytest.approx(wn_hz, rel=1e-7)
        assert damping == pytest.approx(zeta, rel=1e-7)
    # at rest the pair is real: the overdamped poles -254.5 and -5.45 1/s
    c_over_i = rate_gain * 1300.0 / h["inertia"]
    k_over_i = stiffness / h["inertia"]
    poles = np.roots([1.0, c_over_i, k_over_i])
    assert sorted(poles) == pytest.approx([-254.549, -5.45098], rel=1e-5)
    assert sorted(np.linalg.eigvals(linearise(plant, x0).mechanical_matrix()).real) == \
        pytest.approx(sorted(poles), rel=1e-7)


def test_mechanical_mode_is_the_nonzero_pair_not_a_zero_eigenvalue():
    plant = KneeParams(muscle={"coulomb_friction_N": 0.0})
    x0 = equilibrium_state(plant, 0.35, GAUGE_MEAN)
    lin = linearise(plant, x0)
    eig = lin.eigenvalues
    zero = np.abs(eig) < 1e-9 * np.abs(eig).max()
    assert zero.sum() == 2  # the two air masses: command-to-angle and co-contraction
    pair = eig[~zero]
    frequency, damping = lin.mechanical_mode()
    assert frequency > 1.0
    assert frequency == pytest.approx(abs(pair[0]) / (2 * np.pi), rel=1e-7)
    assert damping == pytest.approx(-pair[0].real / abs(pair[0]), rel=1e-7)


def test_motion_model_removes_the_co_contraction_exactly():
    plant = KneeParams()
    x0 = equilibrium_state(plant, 0.35, GAUGE_MEAN)
    lin = linearise(plant, x0)
    a, b, c, names = lin.motion_model()
    assert names == ("theta", "omega", "pressure_torque")
    assert a[1, 2] == pytest.approx(1.0 / hand_terms(plant, 0.35, x0)["inertia"], rel=1e-12)
    assert np.sum(np.abs(np.linalg.eigvals(a)) < 1e-9 * np.abs(a).max()) == 1
    c_full = np.zeros((2, 4))
    c_full[0, 0] = c_full[1, 1] = 1.0
    for s in (0.3j, 5j, 60j, 2000j):
        full = c_full @ np.linalg.solve(s * np.eye(4) - lin.a, lin.b)
        reduced = c @ np.linalg.solve(s * np.eye(3) - a, b)
        assert np.allclose(reduced, full, rtol=1e-9)


def test_a_pair_of_3_3_valves_is_two_inputs_each_filling_or_emptying_one_muscle():
    """Each 3/3 valve fills its muscle from supply (u > 0) or empties it (u < 0), by hand.

    Driven mirrored, ``(u, -u)``, the pair opens the same paths as the 5/3 valve at ``u``
    (flexor from supply, extensor to exhaust), so it has the 5/3 valve's input column.
    """
    pair = KneeParams(valve={"layout": "3/3-pair"})
    assert input_names(pair) == ("command_flexor", "command_extensor", "external_torque")
    x0 = equilibrium_state(pair, 0.35, GAUGE_MEAN)
    g = pair.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    v1, v2 = hand_terms(pair, 0.35, x0)["volumes"]
    fill = {k: hand_orifice_flow(g.supply_pressure, x0[k], pair) for k in (2, 3)}
    # a more negative command empties faster: the slope is the outflow, positive
    empty = {k: hand_orifice_flow(x0[k], g.atmospheric_pressure, pair) for k in (2, 3)}
    up = linearise(pair, x0, valve_side="positive")
    down = linearise(pair, x0, valve_side="negative")
    assert up.state_names == ("theta", "omega", "p_flexor", "p_extensor")
    assert up.b[2:4, :2] == pytest.approx(np.diag([rt * fill[2] / v1, rt * fill[3] / v2]),
                                          rel=1e-9)
    assert down.b[2:4, :2] == pytest.approx(np.diag([rt * empty[2] / v1, rt * empty[3] / v2]),
                                            rel=1e-9)
    assert np.all(up.b[:2, :2] == 0.0) and up.b[2, 1] == 0.0 and up.b[3, 0] == 0.0
    five_three = linearise(KneeParams(), x0, valve_side="positive")
    mirrored = linearise(pair, x0, valve_side=("positive", "negative"))
    assert mirrored.b[:, 0] - mirrored.b[:, 1] == pytest.approx(five_three.b[:, 0], rel=1e-12)
    assert mirrored.a == pytest.approx(five_three.a, rel=1e-12)
    with pytest.raises(ValueError, match="one per valve"):
        linearise(pair, x0, valve_side=("positive",))


@pytest.mark.parametrize("layout, openings", [
    ("5/3", ("valve_opening",)),
    ("3/3-pair", ("valve_opening", "valve_opening_extensor")),
])
def test_valve_lag_adds_the_opening_states(layout, openings):
    plant = KneeParams(valve={"bandwidth_hz": 100.0, "layout": layout})
    assert linear_state_names(plant)[4:] == openings
    x0 = equilibrium_state(plant, 0.2, GAUGE_MEAN)
    lin = linearise(plant, x0, valve_side="positive")
    ideal = linearise(KneeParams(valve={"layout": layout}), x0, valve_side="positive")
    for k, name in enumerate(openings):
        i = lin.state_names.index(name)
        assert lin.a[i, i] == pytest.approx(-2 * np.pi * 100.0, rel=1e-9)
        assert lin.b[i, k] == pytest.approx(2 * np.pi * 100.0, rel=1e-9)
        assert lin.a[2:4, i] == pytest.approx(ideal.b[2:4, k], rel=1e-12)  # opening acts as u did
        assert np.count_nonzero(lin.b[:, k]) == 1  # the command acts only through its opening
    assert lin.a[4:, 4:] == pytest.approx(np.diag([-2 * np.pi * 100.0] * len(openings)))


def test_refuses_a_valve_with_a_dead_band():
    plant = KneeParams(valve={"dead_band": 0.05})
    x0 = equilibrium_state(plant, 0.2, GAUGE_MEAN)
    with pytest.raises(ValueError, match="dead_band = 0.05.*no linearisation"):
        linearise(plant, x0)


def test_rejects_a_state_that_is_not_at_rest():
    plant = KneeParams()
    x0 = equilibrium_state(plant, 0.2, GAUGE_MEAN)
    moving = x0.copy()
    moving[1] = 0.1
    with pytest.raises(ValueError, match="at rest"):
        linearise(plant, moving)
    unbalanced = x0.copy()
    unbalanced[2] += 1e4
    with pytest.raises(ValueError, match="not a rest state"):
        linearise(plant, unbalanced)
    with pytest.raises(ValueError, match="valve_side"):
        linearise(plant, x0, valve_side="up")


def test_analyse_refuses_a_scenario_without_a_pid(tmp_path, capsys):
    from pamsim.cli import EXIT_INPUT, main

    path = tmp_path / "sliding.toml"
    path.write_text('[controller]\nkind = "sliding-mode"\n')
    assert main(["analyse", str(path), "--out", str(tmp_path / "out")]) == EXIT_INPUT
    message = capsys.readouterr().err
    assert str(path) in message and "'sliding-mode'" in message and "PID" in message
    assert not (tmp_path / "out").exists()
