"""The leg: its mechanics against MuJoCo, its pneumatics against the knee, its rest state,
the joint PID's allocation by hand, and the shipped gait scenario."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pamsim.params.leg import (
    LegJointParams,
    LegMuscleParams,
    LegPairParams,
    LegParams,
    SegmentParams,
)
from pamsim.plants import leg

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

FREE = dict(viscous_Nms=0.0, low_deg=-180.0, high_deg=180.0)
SHAPES_TO_THE_KNEE = {  # pamsim's Table II references as shapes of the leg's knee angle [deg]
    "square": {"kind": "square", "low": -30.0, "high": 30.0, "period_s": 2.0},
    "triangle": {"kind": "triangle", "low": 0.0, "high": 30.0, "period_s": 2.0},
    "sine": {"kind": "sine", "low": -30.0, "high": 30.0, "period_s": 2.0},
    "gait": {"kind": "gait", "column": "knee_angle_r", "sign": -1, "stride_s": 1.1},
}


def knee_as_leg(layout: str = "5/3"):
    """The paper's knee as a leg: hip and ankle locked, a massless foot, the knee's shank
    (its inertia about the knee m l^2 / 3) and one pair on a 40 mm pulley, on one 5/3 valve
    or (``layout = "3/3-pair"``) one 3/3 valve per muscle."""
    from pamsim import KneeParams
    from pamsim.params import ValveParams

    j = KneeParams().joint
    muscle = dict(initial_contraction=j.initial_contraction)
    return LegParams(
        thigh=SegmentParams(mass_kg=5.0, length_m=0.4, com_fraction=0.5, inertia_kgm2=0.1),
        shank=SegmentParams(mass_kg=j.shank_mass_kg, length_m=j.shank_length_m,
                            com_fraction=0.5,
                            inertia_kgm2=j.shank_mass_kg * j.shank_length_m ** 2 / 12.0),
        foot=SegmentParams(mass_kg=0.0, length_m=0.1, com_fraction=0.5, inertia_kgm2=0.0),
        hip=LegJointParams(locked=True, **FREE), knee=LegJointParams(**FREE),
        ankle=LegJointParams(locked=True, **FREE),
        pairs=(LegPairParams(name="knee",
                             a=LegMuscleParams(arm_knee_mm=j.pulley_radius_mm, **muscle),
                             b=LegMuscleParams(arm_knee_mm=-j.pulley_radius_mm, **muscle),
                             valve=ValveParams(layout=layout)),),
        gravity_m_s2=j.gravity_m_s2)


def test_the_leg_with_hip_and_ankle_locked_is_the_paper_knee():
    """Over pamsim's four Table II runs, the leg's knee follows the knee plant's angle to
    1e-9 deg under the same PID: the same muscles, valve, pressures and equation of motion
    (the chain reduced to one segment), written apart."""
    from pamsim import simulate
    from pamsim.app.air import air_use
    from pamsim.controllers.joint_pid import JointGains, JointPIDParams
    from pamsim.scenarios import paper_scenarios
    from pamsim.shapes import (
        ConstantShape,
        CoordinateReferences,
        GaitShape,
        SineShape,
        SquareShape,
        TriangleShape,
    )

    kinds = {"square": SquareShape, "triangle": TriangleShape, "sine": SineShape,
             "gait": GaitShape}
    plant = knee_as_leg()
    pid = paper_scenarios()["sine"].controller
    gains = JointGains(kp_per_rad=pid.kp_per_rad, ki_per_rad_s=pid.ki_per_rad_s,
                       kd_s_per_rad=pid.kd_s_per_rad, velocity_gain_s_per_rad=0.0)
    controller = JointPIDParams(hip=gains, knee=gains, ankle=gains)
    for name, scenario in paper_scenarios().items():
        knee = scenario.run()
        table = dict(SHAPES_TO_THE_KNEE[name])
        shape = kinds[table.pop("kind")](**table)
        references = CoordinateReferences(
            ("q_hip", "q_knee", "q_ankle"), (ConstantShape(value=0.0), shape,
                                             ConstantShape(value=0.0)), (180.0 / math.pi,) * 3)
        result = simulate(plant, controller, references, duration=scenario.simulation.duration_s)
        np.testing.assert_allclose(result["reference_q_knee"], knee["reference"], rtol=0,
                                   atol=1e-15)
        assert np.degrees(np.max(np.abs(result["q_knee"] - knee["theta"]))) < 1e-9, name
        # written and compiled apart: 1e-9 relative (about 4.5e6 ulp), robust to a CPU that
        # fuses multiply-adds in one plant and not the other
        np.testing.assert_allclose(result["p_0a"], knee["p_flexor"], rtol=1e-9)
        np.testing.assert_allclose(result["p_0b"], knee["p_extensor"], rtol=1e-9)
        assert np.all(result["q_hip"] == 0.0) and np.all(result["q_ankle"] == 0.0)
        drawn = air_use(knee)  # the air drawn from the supply, by the knee's rule
        np.testing.assert_allclose(result.air_drawn()[:2], [drawn.flexor_kg, drawn.extensor_kg],
                                   rtol=1e-9, atol=1e-12)
        assert np.all(result.air_drawn()[2:] == 0.0)


def test_a_pair_on_two_3_3_valves_is_the_knees_3_3_pair():
    """With one 3/3 valve per muscle (two commands: u on the first muscle's, -u on the
    second's, as the knee's PID drives its 3/3 pair), the leg's knee follows the knee plant
    on its "3/3-pair" valves to 1e-9 deg on the sine and the square; the commands are two,
    each the knee's."""
    from pamsim import simulate
    from pamsim.app.air import air_use
    from pamsim.controllers.joint_pid import JointGains, JointPIDParams
    from pamsim.scenarios import paper_scenarios
    from pamsim.shapes import ConstantShape, CoordinateReferences, SineShape, SquareShape

    plant = knee_as_leg("3/3-pair")
    assert leg.n_commands(leg.pack(plant)) == 2
    for name, kind in (("sine", SineShape), ("square", SquareShape)):
        scenario = paper_scenarios()[name].with_values({"plant.valve.layout": "3/3-pair"})
        pid = scenario.controller
        gains = JointGains(kp_per_rad=pid.kp_per_rad, ki_per_rad_s=pid.ki_per_rad_s,
                           kd_s_per_rad=pid.kd_s_per_rad, velocity_gain_s_per_rad=0.0)
        knee = scenario.run()
        table = dict(SHAPES_TO_THE_KNEE[name])
        table.pop("kind")
        references = CoordinateReferences(
            ("q_hip", "q_knee", "q_ankle"), (ConstantShape(value=0.0), kind(**table),
                                             ConstantShape(value=0.0)), (180.0 / math.pi,) * 3)
        result = simulate(plant, JointPIDParams(hip=gains, knee=gains, ankle=gains),
                          references, duration=scenario.simulation.duration_s)
        assert np.degrees(np.max(np.abs(result["q_knee"] - knee["theta"]))) < 1e-9, name
        # two plants written apart, compiled apart: a CPU that fuses multiply-adds in one and
        # not the other moves the last bits, so 1e-9 relative (about 4.5e6 ulp), not exact
        np.testing.assert_allclose(result["p_0b"], knee["p_extensor"], rtol=1e-9)
        np.testing.assert_allclose(result.commands[:, :2], knee.commands[:, :2], atol=1e-9)
        assert np.ptp(knee.commands[:, 1]) > 0.1  # the second valve does move
        # the air each muscle draws from the supply: the knee's rule, on the leg's states
        drawn = air_use(knee)
        np.testing.assert_allclose(result.air_drawn()[:2], [drawn.flexor_kg, drawn.extensor_kg],
                                   rtol=1e-9)


def test_the_leg_moves_as_mujocos_chain_under_its_muscles_torques():
    """At random states of the default leg, its joint accelerations are those MuJoCo gives
    the same chain driven by the leg's muscle, friction and stop torques (1e-9 relative)."""
    mujoco = pytest.importorskip("mujoco")
    from test_chain import mujoco_model

    params = LegParams()
    p = leg.pack(params)
    lengths, masses, coms, inertias = (np.array(v) for v in params.segment_values())
    model, data = mujoco_model((lengths, masses, coms, inertias))
    rng = np.random.default_rng(4)
    for _ in range(12):
        x = leg.start_state(params, p, np.radians([4.0, -30.0, -2.0]))
        x[leg.Q:leg.Q + 3] += rng.uniform(-0.3, 0.3, 3)
        x[leg.QD:leg.QD + 3] = rng.uniform(-3.0, 3.0, 3)
        x[leg.P0:leg.P0 + 8] = rng.uniform(1.5e5, 6.5e5, 8)
        dx = np.empty(leg.N_STATES)
        leg.rhs_into(0.0, x, (0.0, 0.0, 0.0, 0.0), p, dx)
        tau = np.empty(3)
        leg.joint_torques_into(x, p, tau)
        data.qpos[:] = x[leg.Q:leg.Q + 3] + np.array([0.0, 0.0, leg.FOOT_OFFSET])
        data.qvel[:] = x[leg.QD:leg.QD + 3]
        data.qfrc_applied[:] = tau
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(dx[leg.QD:leg.QD + 3], data.qacc, rtol=1e-9,
                                   atol=1e-9 * np.max(np.abs(data.qacc)))


def test_the_rest_state_holds_the_leg_against_gravity():
    """At the gait's first angles the pairs' static torques equal gravity's at each joint
    (the bi-articular pair shared by the minimum-norm rule), so the leg starts at rest;
    every pair stays within [0, supply] gauge."""
    params = LegParams()
    p = leg.pack(params)
    q = np.radians([24.61, -3.94, -1.7])
    x = leg.start_state(params, p, q)
    dx = np.empty(leg.N_STATES)
    leg.rhs_into(0.0, x, (0.0, 0.0, 0.0, 0.0), p, dx)
    assert np.max(np.abs(dx[leg.QD:leg.QD + 3])) < 1e-8
    np.testing.assert_allclose(leg.static_torques(p, x), leg.gravity_torques(p, q), rtol=1e-9)
    gauge = x[leg.P0:leg.P0 + 8] - 1e5
    assert np.all(gauge > 0.0) and np.all(gauge < 6e5)
    np.testing.assert_allclose(gauge[0::2] + gauge[1::2], 6e5, rtol=1e-12)  # mean 3 bar


def test_a_leg_that_cannot_hold_its_start_is_refused():
    params = LegParams()
    with pytest.raises(ValueError, match="muscle [ab] of pair 'hip' would be at contraction"):
        leg.start_state(params, leg.pack(params), np.radians([80.0, -30.0, 0.0]))


def test_the_joint_pid_allocation_by_hand():
    """Mono-articular pairs take their joint's output, signed by their first muscle's arm;
    the bi-articular pair half of the hip's and half of the knee's; a locked joint none."""
    from pamsim.controllers.joint_pid import allocation

    p = leg.pack(LegParams())
    expected = [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0]]
    np.testing.assert_array_equal(allocation(p, 0.5), expected)
    locked = leg.pack(LegParams(knee=LegJointParams(locked=True, low_deg=-120, high_deg=5,
                                                    neutral_deg=-30)))
    np.testing.assert_array_equal(allocation(locked, 0.5), [[1, 0, 0], [0, 0, 0], [0, 0, 1],
                                                            [0.5, 0, 0]])


def test_the_shipped_gait_scenario(tmp_path, capsys):
    """``pamsim run examples/leg_gait.toml``: the default leg follows the shipped OpenSim
    gait at each joint (hip, knee, ankle), and its files say so per joint."""
    from pathlib import Path

    from pamsim.cli import main

    scenario = Path(__file__).resolve().parents[1] / "examples" / "leg_gait.toml"
    assert main(["check", str(scenario)]) == 0
    assert main(["run", str(scenario), "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"))
    per = metrics["coordinates"]
    assert set(per) == {"q_hip", "q_knee", "q_ankle"} and metrics["unit"] == "deg"
    for name, values in per.items():  # each joint tracks: far below the gait's span
        assert 0.0 < values["nrmse_pct"] < 10.0, (name, values)
    assert metrics["nrmse_pct"] == pytest.approx(np.mean([v["nrmse_pct"] for v in per.values()]))
    header = (tmp_path / "timeseries.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "reference_q_knee_rad" in header and "p_3b_Pa" in header
    for figure in ("figure.png", "poses.png"):
        assert (tmp_path / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_poses_are_the_chains_joints():
    """Hip at the origin, knee one thigh below it when hanging, the foot forward at 0."""
    params = LegParams()
    p = leg.pack(params)
    lengths = params.segment_values()[0]
    points = leg.joint_positions(p, np.zeros(3))
    np.testing.assert_allclose(points, [[0, 0], [0, -lengths[0]],
                                        [0, -lengths[0] - lengths[1]],
                                        [lengths[2], -lengths[0] - lengths[1]]], atol=1e-15)
    flexed = leg.joint_positions(p, np.array([math.pi / 2, 0.0, 0.0]))  # thigh forward
    np.testing.assert_allclose(flexed[1], [lengths[0], 0.0], atol=1e-15)


def test_a_table_with_one_column_per_joint_drives_the_leg(tmp_path):
    """A CSV table of the user's, one column per joint in degrees, read from the scenario's
    folder: linear between rows (or held), its rate the spline's, a missing column named."""
    from pamsim.config_io import ConfigError
    from pamsim.scenarios.plant import load_plant_scenario
    from pamsim.shapes import TableShape

    (tmp_path / "joints.csv").write_text(
        "time_s,hip_deg,knee_deg,ankle_deg\n0,10,-20,0\n1,20,-40,5\n2,10,-20,0\n",
        encoding="utf-8")
    table = TableShape(file=str(tmp_path / "joints.csv"), column="knee_deg")
    value, rate, _ = table.values(np.array([0.0, 0.5, 1.0, 1.5, 3.0]))
    np.testing.assert_allclose(value, [-20.0, -30.0, -40.0, -30.0, -20.0])
    assert rate[1] < 0.0 < rate[3]
    held = TableShape(file=str(tmp_path / "joints.csv"), column="knee_deg",
                      interpolation="hold")
    np.testing.assert_array_equal(held.values(np.array([0.5, 1.5]))[0], [-20.0, -40.0])
    text = "".join(f'[reference.q_{j}]\nkind = "table"\nfile = "joints.csv"\n'
                   f'column = "{j}_deg"\nrepeat = true\n' for j in ("hip", "knee", "ankle"))
    (tmp_path / "leg.toml").write_text('[plant]\nkind = "leg"\n[controller]\n'
                                       f'kind = "pid-joints"\n{text}[simulation]\n'
                                       'duration_s = 2.0\n', encoding="utf-8")
    scenario = load_plant_scenario(tmp_path / "leg.toml")
    np.testing.assert_allclose(np.degrees(scenario.start_values()), [10.0, -20.0, 0.0])
    assert 0.0 < scenario.run().metrics().nrmse_pct < 10.0
    (tmp_path / "leg.toml").write_text(
        (tmp_path / "leg.toml").read_text(encoding="utf-8").replace('"ankle_deg"', '"toe_deg"'),
        encoding="utf-8")
    with pytest.raises(ConfigError, match=r"reference\.q_ankle: .*missing column\(s\) "
                                          r"\['toe_deg'\]"):
        load_plant_scenario(tmp_path / "leg.toml")


def test_the_model_based_controller_holds_the_rest_state_and_beats_the_joint_pid():
    """At rest at the start state with a still reference, the pressure differences it asks
    for are the measured ones (the start holds the leg); on the shipped gait over ten
    strides it tracks each joint within 3 % NRMSE (hip, knee) and 5 % (ankle), below the
    joint PIDs' on the same run."""
    from pathlib import Path

    from pamsim.controllers.leg_feedforward import pressure_differences
    from pamsim.scenarios.plant import load_plant_scenario

    params = LegParams()
    p = leg.pack(params)
    q = np.radians([24.61, -3.94, -1.7])
    x = leg.start_state(params, p, q)
    reference = np.zeros(9)
    reference[0::3] = q
    target = np.empty(4)
    pressure_differences(reference, x[:leg.N_MEASUREMENTS], p, 1e-6, target)
    measured = 0.5 * (x[leg.P0:leg.P0 + 8:2] - x[leg.P0 + 1:leg.P0 + 8:2])
    np.testing.assert_allclose(target, measured, rtol=0, atol=1e-6 * 6e5)
    examples = Path(__file__).resolve().parents[1] / "examples"
    best = load_plant_scenario(examples / "leg_gait.toml").run().metrics().coordinates
    pid = load_plant_scenario(examples / "leg_gait_pid.toml").run().metrics().coordinates
    for joint, bound in (("q_hip", 3.0), ("q_knee", 3.0), ("q_ankle", 5.0)):
        assert best[joint].nrmse_pct < bound, (joint, best[joint])
        assert best[joint].nrmse_pct < pid[joint].nrmse_pct, joint


def test_compare_takes_the_leg_per_joint(tmp_path, capsys):
    """A comparison on the leg's scenario: a row per run and joint plus one for their
    aggregate, each joint's metrics those of the run alone, and winners that reload."""
    import csv
    from pathlib import Path

    from pamsim.cli import main
    from pamsim.scenarios.plant import load_plant_scenario

    examples = Path(__file__).resolve().parents[1] / "examples"
    (tmp_path / "leg.toml").write_text(
        f'scenario = "{examples / "leg_gait.toml"}"\n'
        '[controllers]\npid = { kind = "pid-joints" }\nff = { kind = "leg-feedforward" }\n'
        '[references.gait]\n[cases.short]\nsimulation = { duration_s = 2.2 }\n',
        encoding="utf-8")
    assert main(["check", str(tmp_path / "leg.toml")]) == 0
    assert main(["compare", str(tmp_path / "leg.toml"), "--out", str(tmp_path / "out")]) == 0
    with open(tmp_path / "out" / "compare.csv", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    assert [(r["controller"], r["coordinate"]) for r in rows] == [
        (c, j) for c in ("pid", "ff") for j in ("q_hip", "q_knee", "q_ankle", "all")]
    alone = load_plant_scenario(examples / "leg_gait.toml").with_values(
        {"controller": {"kind": "pid-joints"}, "simulation.duration_s": 2.2}).run().metrics()
    for row in rows[:3]:
        expected = alone.coordinates[row["coordinate"]]
        assert float(row["nrmse_pct"]) == pytest.approx(expected.nrmse_pct, rel=1e-5)
        assert row["unit"] == "deg"
    assert float(rows[3]["nrmse_pct"]) == pytest.approx(alone.nrmse_pct, rel=1e-5)
    winner = tmp_path / "out" / "winners" / "short-gait.toml"
    assert main(["check", str(winner)]) == 0
    assert "controller 'ff'" in winner.read_text(encoding="utf-8").splitlines()[0]
    for figure in ("compare.png", "compare_traces.png"):
        assert (tmp_path / "out" / figure).read_bytes()[:4] == b"\x89PNG"


def test_energy_is_conserved_with_closed_valves_and_no_friction():
    """Closed valves (no flow), no friction, isothermal air and the Chou-Hannaford law (the
    braid's virtual work, consistent with its volume law): the chain's energy plus each
    muscle's air energy ``p_atm V - m R T ln V`` stays constant to 1e-9 relative of the
    energy exchanged while the leg swings (RK4 at 0.1 ms, 1 s)."""
    from pamsim.params.leg import DEFAULT_PAIRS

    joints = {j: LegJointParams(**FREE, neutral_deg=getattr(LegParams(), j).neutral_deg)
              for j in ("hip", "knee", "ankle")}
    _assert_energy_conserved(LegParams(pairs=DEFAULT_PAIRS, **joints))


def _assert_energy_conserved(params):
    """Closed valves, no friction, isothermal air, Chou-Hannaford (the body of the test
    above, for any leg whose joints are free over +-180 deg or whose levers allow less)."""
    start, values, kinetic, hip = _swing(params)
    drift = max(abs(v - start) for v in values)
    assert kinetic > 0.1 and np.ptp(hip) > np.radians(2.0)  # the leg swings, and trades it
    assert drift < 1e-9 * kinetic, (drift, kinetic)


def _swing(params):
    """A 1 s swing from a push, valves closed, friction off, Chou-Hannaford, RK4 at 0.1 ms:
    ``(start energy, energy at each step, the push's kinetic energy, the hip's angles)``."""
    from pamsim.laws.chain import energy
    from pamsim.params import MuscleParams
    from pamsim.plants.muscle import muscle_volume

    smooth = MuscleParams(static_law="chou-hannaford",
                          viscous_friction_Ns=0.0, coulomb_friction_N=0.0)

    def frictionless(side):
        return side.model_copy(update={"muscle": smooth.model_copy(
            update={"radius_mm": side.muscle.radius_mm})})

    params = params.model_copy(update={
        "pairs": tuple(pair.model_copy(update={"a": frictionless(pair.a),
                                               "b": frictionless(pair.b)})
                       for pair in params.pairs),
        **{j: getattr(params, j).model_copy(update={"viscous_Nms": 0.0})
           for j in ("hip", "knee", "ankle")}})
    p = leg.pack(params)
    x = leg.start_state(params, p, np.radians([4.0, -30.0, -2.0]))
    x[leg.QD:leg.QD + 3] = (0.8, -1.0, 1.2)
    lengths, masses, coms, inertias = (np.array(v) for v in params.segment_values())
    rt = params.pneumatics.gas_constant_J_kgK * params.pneumatics.temperature_K
    atm = params.pneumatics.atmospheric_pressure

    def volumes(state):
        return np.array([muscle_volume(p, leg.MUSCLE_BASES[m], leg.muscle_kinematics(
            p, m, state[leg.Q:leg.Q + 3], state[leg.QD:leg.QD + 3])[0]) for m in range(8)])

    air = x[leg.P0:leg.P0 + 8] * volumes(x) / rt  # the air in each muscle, kept

    element_k = np.array([[p[leg.HYSTERESIS_BASES[m] + leg.ELEMENT_STIFFNESS + i]
                           for i in range(leg.N_HYSTERESIS)] for m in range(8)]).ravel()

    def total(state):
        q = state[leg.Q:leg.Q + 3] + np.array([0.0, 0.0, leg.FOOT_OFFSET])
        v = volumes(state)
        elements = state[leg.HYST0:leg.HYST0 + 8 * leg.N_HYSTERESIS]  # their elastic energy
        return (energy(q, state[leg.QD:leg.QD + 3], lengths, masses, coms, inertias,
                       params.gravity_m_s2) + np.sum(atm * v - air * rt * np.log(v))
                + np.sum(elements ** 2 / (2.0 * element_k)))

    u, dt = (0.0,) * 4, 1e-4
    k = [np.empty(leg.N_STATES) for _ in range(4)]
    start, values, hip = total(x), [], []
    for _ in range(10_000):
        leg.rhs_into(0.0, x, u, p, k[0])
        leg.rhs_into(0.0, x + 0.5 * dt * k[0], u, p, k[1])
        leg.rhs_into(0.0, x + 0.5 * dt * k[1], u, p, k[2])
        leg.rhs_into(0.0, x + dt * k[2], u, p, k[3])
        x = x + dt / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
        leg.constrain(x, p)
        values.append(total(x))
        hip.append(x[leg.Q])
    assert np.max(np.abs(x[leg.AIR0:leg.AIR0 + 8])) == 0.0  # no air moved
    kinetic = energy(np.radians([4.0, -30.0, -2.0]) + [0.0, 0.0, leg.FOOT_OFFSET],
                     np.array([0.8, -1.0, 1.2]), lengths, masses, coms, inertias, 0.0)
    return start, np.array(values), kinetic, hip


@pytest.mark.parametrize("command", [["analyse", "--out", "{tmp}/a"],
                                     ["floor", "--out", "{tmp}/f"]])
def test_commands_of_the_knee_say_what_takes_a_plant_scenario(command, tmp_path, capsys):
    from pathlib import Path

    from pamsim.cli import main

    scenario = str(Path(__file__).resolve().parents[1] / "examples" / "leg_gait.toml")
    argv = [command[0], scenario] + [a.format(tmp=tmp_path) for a in command[1:]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "plant scenario" in err and "pamsim run" in err and "Traceback" not in err


def test_tune_takes_the_leg_on_its_own_references(tmp_path, capsys):
    """The best candidate is kept from one iteration to the next, so the tuned gains are
    never worse than the start; tuned.toml is the leg's scenario with them, each saying
    where it came from."""
    from pamsim.cli import main
    from pamsim.scenarios.plant import load_plant_scenario
    from pamsim.studies.tune import tune

    scenario = load_plant_scenario(EXAMPLES / "leg_gait_pid.toml").with_values(
        {"simulation.duration_s": 1.1})
    result = tune(scenario, iterations=2, population=6, seed=3)
    assert list(result.tuned_gains) == [f"{j}.{g}" for j in ("hip", "knee", "ankle") for g in (
        "kp_per_rad", "ki_per_rad_s", "kd_s_per_rad", "velocity_gain_s_per_rad")]
    assert result.tuned_nrmse["scenario"] <= result.default_nrmse["scenario"] + 1e-12
    assert result.default_nrmse["scenario"] == pytest.approx(
        scenario.run().metrics().nrmse_pct, rel=1e-9)
    assert main(["tune", str(EXAMPLES / "leg_gait_pid.toml"), "--references", "square"]) == 2
    assert "own references" in capsys.readouterr().err
    from pamsim.studies.tune import write_outputs

    files = write_outputs(tmp_path, scenario, result, {"scenario": scenario.references()})
    assert [f.name for f in files] == ["tune.json", "tuned.toml", "tune.png"]
    tuned = load_plant_scenario(tmp_path / "tuned.toml")
    assert tuned.controller.knee.kp_per_rad == pytest.approx(result.tuned_gains["knee.kp_per_rad"])
    assert "tuned by pamsim tune" in (tmp_path / "tuned.toml").read_text()


def test_the_legs_defaults_are_the_shipped_example(capsys):
    """``pamsim defaults --plant leg`` writes every field; the file loads to the run of
    examples/leg_gait.toml, with the segments left derived (comments)."""
    from pathlib import Path

    from pamsim.cli import main
    from pamsim.scenarios.plant import load_plant_scenario, parse_plant_scenario

    assert main(["defaults", "--plant", "leg"]) == 0
    text = capsys.readouterr().out
    assert "# mass_kg = 7.5  (derived: Winter's table" in text
    example = Path(__file__).resolve().parents[1] / "examples" / "leg_gait.toml"
    written, shipped = parse_plant_scenario(text), load_plant_scenario(example)
    assert written.plant == shipped.plant and written.controller == shipped.controller
    assert written.simulation == shipped.simulation
    assert written.references().rows(np.linspace(0.0, 2.0, 9)).tolist() == \
        shipped.references().rows(np.linspace(0.0, 2.0, 9)).tolist()


def _levers():
    """examples/leg_levers.toml: the default leg, its knee pair on levers (the extensor
    250 mm up the thigh to 50 mm on the shank at 80 deg, the flexor to 64 mm at 120 deg)."""
    from pamsim.scenarios.plant import load_plant_scenario

    scenario = load_plant_scenario(EXAMPLES / "leg_levers.toml")
    default = LegParams().pairs
    assert [scenario.plant.pairs[k] == default[k] for k in range(4)] == [True, False, True, True]
    return scenario


def test_a_lever_by_hand_and_its_arm_is_the_paths_derivative():
    """a = 300 mm, b = 50 mm, 90 deg at neutral: the path is sqrt(a^2 + b^2) and the arm
    a b / sqrt(a^2 + b^2); 30 deg further (60 deg at the axis) sqrt(a^2 + b^2 - a b) and
    a b sin(60 deg) / L; the compiled plant's arm and path are those, and the arm is
    -dL/dq (central differences)."""
    from pamsim.params.leg import LeverParams

    lever = LeverParams(proximal_mm=300.0, distal_mm=50.0, angle_deg=90.0)
    a, b = 0.3, 0.05
    assert lever.path(0.0) == pytest.approx(math.hypot(a, b), rel=1e-14)
    assert lever.arm(0.0) == pytest.approx(a * b / math.hypot(a, b), rel=1e-14)
    at = math.radians(30.0)
    path = math.sqrt(a * a + b * b - a * b)
    assert lever.path(at) == pytest.approx(path, rel=1e-14)
    assert lever.arm(at) == pytest.approx(a * b * math.sin(math.radians(60.0)) / path,
                                          rel=1e-14)
    for direction in ("positive", "negative"):
        lever = LeverParams(proximal_mm=250.0, distal_mm=64.0, angle_deg=120.0,
                            direction=direction)
        for offset in (-1.0, -0.2, 0.0, 0.4):
            h = 1e-6
            slope = (lever.path(offset + h) - lever.path(offset - h)) / (2 * h)
            assert lever.arm(offset) == pytest.approx(-slope, rel=1e-8)
    plant = _levers().plant
    p = leg.pack(plant)
    flexor = plant.pairs[1].b.lever_knee
    neutral = plant.knee.neutral
    for q in (-1.8, -0.6, 0.05):
        assert leg.muscle_arm(p, 3, 1, q) == pytest.approx(flexor.arm(q - neutral), rel=1e-13)
        eps, _ = leg.muscle_kinematics(p, 3, np.array([0.0, q, 0.0]), np.zeros(3))
        rest = plant.pairs[1].b.muscle.rest_length_m
        expected = plant.pairs[1].b.initial_contraction + (
            flexor.path(0.0) - flexor.path(q - neutral)) / rest
        assert eps == pytest.approx(expected, rel=1e-12)


def test_levers_are_checked():
    from pamsim.params import MuscleParams
    from pamsim.params.leg import LegMuscleParams, LeverParams

    with pytest.raises(ValueError, match="pulley or a lever, not both"):
        LegMuscleParams(muscle=MuscleParams(), arm_knee_mm=50.0, lever_knee=LeverParams())
    pairs = list(LegParams().pairs)
    extensor = pairs[1].a.model_copy(update={"arm_knee_mm": 0.0, "lever_knee": LeverParams(
        angle_deg=90.0)})
    pairs[1] = pairs[1].model_copy(update={"a": extensor})
    with pytest.raises(ValueError, match="lever_knee: at the knee's low end .* cross the joint"):
        LegParams.model_validate({**LegParams().model_dump(), "pairs": [
            p.model_dump() for p in pairs]})


def test_a_leg_on_levers_keeps_its_energy_and_tracks_the_gait():
    """The lever's arm is its path's derivative, so with closed valves and no friction the
    energy of a leg whose knee pair is on levers is conserved (as on pulleys); under the
    model-based controller, which reads the arms at the measured angles, it tracks the
    shipped gait as the pulleys do (mean NRMSE within 0.5 % of theirs)."""
    from pamsim.scenarios.plant import load_plant_scenario

    pulleys = load_plant_scenario(EXAMPLES / "leg_gait.toml")
    levers = _levers()
    _assert_energy_conserved(levers.plant)
    short = {"simulation.duration_s": 3.3}
    on_levers = levers.with_values(short).run().metrics().nrmse_pct
    on_pulleys = pulleys.with_values(short).run().metrics().nrmse_pct
    assert abs(on_levers - on_pulleys) < 0.5, (on_levers, on_pulleys)


def _muscle_stiffness(plant, x) -> np.ndarray:
    """Each joint's stiffness from the muscles at constant pressures, -d tau_j / d q_j of
    the plant's own static torques by central differences (independent of the controller's
    formula)."""
    p = leg.pack(plant)
    rest = x.copy()
    rest[leg.QD:leg.QD + 3] = 0.0
    out = []
    for j in range(3):
        h = 1e-5
        up, down = rest.copy(), rest.copy()
        up[j] += h
        down[j] -= h
        out.append(-(leg.static_torques(p, up)[j] - leg.static_torques(p, down)[j]) / (2 * h))
    return np.array(out)


def test_the_stiffness_controller_holds_each_joints_stiffness_by_co_contraction():
    """examples/leg_stiffness.toml's leg (every pair on 3/3 valves) holding a pose: the
    muscles' stiffness at each joint, measured on the plant, is the one asked for (to 1 %)
    while the angles hold; a stiffer ankle than its muscles can give stops at the supply;
    on the gait it tracks as the model-based controller does."""
    from pamsim.scenarios.plant import load_plant_scenario

    example = load_plant_scenario(EXAMPLES / "leg_stiffness.toml")
    hold = {"reference.q_hip": {"kind": "constant", "value": 10.0},
            "reference.q_knee": {"kind": "constant", "value": -40.0},
            "reference.q_ankle": {"kind": "constant", "value": 0.0},
            "simulation.duration_s": 2.0}
    asked = np.array(example.controller.stiffness)
    run = example.with_values(hold).run()
    x = run.states[-1]
    np.testing.assert_allclose(np.degrees(x[:3]), [10.0, -40.0, 0.0], atol=0.01)
    np.testing.assert_allclose(_muscle_stiffness(example.plant, x), asked, rtol=0.01)
    stiffer = example.with_values({**hold, "controller.ankle_stiffness_Nm_per_rad": 60.0})
    x = stiffer.run().states[-1]
    ankle = _muscle_stiffness(stiffer.plant, x)[2]
    assert asked[2] < ankle < 60.0  # out of reach: as stiff as the supply allows
    supply = stiffer.plant.pneumatics.supply_pressure
    assert max(x[leg.P0 + 4], x[leg.P0 + 5]) > 0.99 * supply
    gait = example.with_values({"simulation.duration_s": 3.3}).run().metrics().nrmse_pct
    plain = load_plant_scenario(EXAMPLES / "leg_gait.toml").with_values(
        {"simulation.duration_s": 3.3}).run().metrics().nrmse_pct
    assert gait < plain + 0.5, (gait, plain)


def test_the_stiffness_controller_needs_a_3_3_pair():
    from pamsim.scenarios.plant import load_plant_scenario

    five_three = load_plant_scenario(EXAMPLES / "leg_gait.toml").with_values(
        {"controller": {"kind": "leg-stiffness"}, "simulation.duration_s": 0.1})
    with pytest.raises(ValueError, match="3/3-pair"):
        five_three.run()
    from pamsim.checks.preflight import preflight_plant
    from pamsim.scenarios import ConfigError

    with pytest.raises(ConfigError, match="controller: .*3/3-pair"):  # pamsim check says so
        preflight_plant(five_three, "five_three.toml")


def test_hysteresis_only_dissipates_and_creep_follows_its_law():
    """Maxwell-slip hysteresis on every muscle of the swinging leg (valves closed, no
    friction): the energy, the elements' elastic energy ``H^2 / 2k`` included, never rises
    (beyond 1e-9 of the push's) and a share of the push is lost in slip. Creep with every joint locked (so each muscle's pressure and contraction hold):
    its state is ``J p (1 - exp(-t / tau))`` (Kelvin-Voigt at constant gauge pressure), and
    the tension is the static law at ``eps - creep``."""
    from pamsim.params.leg import DEFAULT_PAIRS
    from pamsim.params.rig import CreepParams, HysteresisParams
    from pamsim.plants.muscle import static_force

    hysteresis = HysteresisParams(slip_force_N=20.0, stiffness_N_mm=50.0)

    def with_(side, **fields):
        return side.model_copy(update=fields)

    joints = {j: LegJointParams(**FREE, neutral_deg=getattr(LegParams(), j).neutral_deg)
              for j in ("hip", "knee", "ankle")}
    pairs = tuple(pair.model_copy(update={"a": with_(pair.a, hysteresis=hysteresis),
                                          "b": with_(pair.b, hysteresis=hysteresis)})
                  for pair in DEFAULT_PAIRS)
    start, values, kinetic, _ = _swing(LegParams(pairs=pairs, **joints))
    assert np.max(np.diff(np.concatenate(([start], values)))) < 1e-9 * kinetic
    assert start - values[-1] > 0.05 * kinetic
    creep = CreepParams(compliance_per_bar=0.004, retardation_time_s=0.3)
    locked = {j: LegJointParams(**{**FREE, "locked": True},
                                neutral_deg=getattr(LegParams(), j).neutral_deg)
              for j in ("hip", "knee", "ankle")}
    pairs = tuple(pair.model_copy(update={"a": with_(pair.a, creep=creep),
                                          "b": with_(pair.b, creep=creep)})
                  for pair in DEFAULT_PAIRS)
    params = LegParams(pairs=pairs, **locked)
    p = leg.pack(params)
    x = leg.start_state(params, p, np.radians([4.0, -30.0, -2.0]))
    gauges = x[leg.P0:leg.P0 + 8] - params.pneumatics.atmospheric_pressure
    u, dt, k = (0.0,) * 8, 1e-3, [np.empty(leg.N_STATES) for _ in range(4)]
    for _ in range(600):
        leg.rhs_into(0.0, x, u, p, k[0])
        leg.rhs_into(0.0, x + 0.5 * dt * k[0], u, p, k[1])
        leg.rhs_into(0.0, x + 0.5 * dt * k[1], u, p, k[2])
        leg.rhs_into(0.0, x + dt * k[2], u, p, k[3])
        x = x + dt / 6.0 * (k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3])
    expected = creep.compliance * gauges * (1.0 - math.exp(-0.6 / 0.3))
    np.testing.assert_allclose(x[leg.CREEP0:leg.CREEP0 + 8], expected, rtol=1e-9)
    np.testing.assert_allclose(x[leg.P0:leg.P0 + 8] - params.pneumatics.atmospheric_pressure,
                               gauges, rtol=1e-12)
    q = x[leg.Q:leg.Q + 3]
    for m in range(8):
        eps, _ = leg.muscle_kinematics(p, m, q, np.zeros(3))
        by_hand = static_force(p, leg.MUSCLE_BASES[m], gauges[m], eps - x[leg.CREEP0 + m])
        assert leg.muscle_tension(x, p, m, eps, 0.0) == pytest.approx(max(by_hand, 0.0),
                                                                       rel=1e-12)
