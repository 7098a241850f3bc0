"""The knee in python-control: linearisation, nonlinear I/O system, PID, `pamsim analyse`.

References are pamsim's own nonlinear engines (open and closed loop), the PID's own
update function, and python-control's independent algorithms (stability_margins).
"""
import json
import math
import warnings

import numpy as np
import pytest

ct = pytest.importorskip("control")

from pamsim.cli import main  # noqa: E402
from pamsim.controllers.pid import PID, pid_update  # noqa: E402
from pamsim.interop.analyse import analyse_loop, margins  # noqa: E402
from pamsim.interop.control import (  # noqa: E402
    as_nlsys,
    closed_loop,
    linearise,
    operating_point,
    pid_system,
    single_command,
)
from pamsim.params import KneeParams  # noqa: E402
from pamsim.plants.knee import STATE_NAMES  # noqa: E402
from pamsim.run.open_loop import simulate_open_loop  # noqa: E402
from pamsim.scenarios import load_scenario, validate_scenario  # noqa: E402

SINE = "examples/knee_sine.toml"
LAG_VALVE = "examples/knee_datasheet_valve.toml"  # ISO 6358 valve with a 100 Hz opening lag
#: A pair of 3/3 valves with a 100 Hz opening lag, one command per muscle.
LAG_PAIR = {"plant": {"valve": {"layout": "3/3-pair", "bandwidth_hz": 100.0}}}


def with_zeros(values, rows):
    """Input rows for a system: ``values`` first, the remaining rows zero."""
    values = np.atleast_2d(values)
    return np.vstack([values, np.zeros((rows - values.shape[0], values.shape[1]))])


def relative_error(linear, nonlinear):
    return np.max(np.abs(linear - nonlinear)) / np.max(np.abs(nonlinear))


def test_linearisation_is_named_and_about_a_true_rest_state():
    scenario = load_scenario(SINE)
    sys = linearise(scenario, 0.2)
    assert sys.state_labels == ["theta", "omega", "p_flexor", "p_extensor"]
    assert sys.input_labels == ["valve_command", "external_torque"]
    assert sys.output_labels == ["theta", "omega", "p_flexor", "p_extensor", "force_flexor",
                                 "force_extensor"]
    assert sys.isctime()
    point = operating_point(scenario, 0.2)
    assert point.state[1] == 0.0 and point.command == 0.0
    assert point.input_names == tuple(sys.input_labels)
    assert np.all(point.input_vector() == 0.0) and point.input_vector().size == 2
    lag = linearise(load_scenario(LAG_VALVE), 0.2)
    assert lag.state_labels[-1] == "valve_opening"
    pair = linearise(validate_scenario(LAG_PAIR), 0.2)
    assert pair.input_labels == ["command_flexor", "command_extensor", "external_torque"]
    assert pair.state_labels[-2:] == ["valve_opening", "valve_opening_extensor"]
    mirrored = single_command(pair)
    assert mirrored.input_labels == ["valve_command", "external_torque"]
    assert np.allclose(mirrored.B[:, 0], pair.B[:, 0] - pair.B[:, 1])
    motion = linearise(scenario, 0.2, co_contraction=False)
    assert motion.state_labels == ["theta", "omega", "pressure_torque"]
    assert motion.output_labels == ["theta", "omega"]


@pytest.mark.parametrize("path, angle, step, side", [
    (SINE, 0.2, 2e-4, "positive"),
    (SINE, 0.2, -2e-4, "negative"),
    (SINE, 0.0, 2e-4, "mean"),        # symmetric knee: the angle does not see the kink
    (LAG_VALVE, 0.2, 2e-4, "positive"),
])
def test_small_step_response_matches_the_nonlinear_model(path, angle, step, side):
    """A valve command step small enough that the joint stays far below w l0 / Rp."""
    scenario = load_scenario(path)
    t = np.arange(0.0, 0.3 + 1e-12, 1e-3)
    command = np.full(t.size, step)
    nonlinear = simulate_open_loop(scenario.plant, t, command, start_angle=angle)
    assert np.degrees(np.abs(nonlinear["omega"]).max()) < 0.5  # deg/s, the rest model holds
    sys = linearise(scenario, angle, valve_side=side)
    linear = ct.forced_response(sys, t, with_zeros(command, sys.ninputs)).outputs
    names = ["theta", "omega"] if side == "mean" else sys.output_labels[:4]  # mean: angle only
    for name in names:
        change = nonlinear[name] - nonlinear[name][0]
        assert relative_error(linear[sys.output_labels.index(name)], change) < 0.02, name
    if side != "mean":  # the forces barely change (pressure and contraction nearly cancel)
        for name in ("force_flexor", "force_extensor"):
            error = linear[sys.output_labels.index(name)] - (nonlinear[name] - nonlinear[name][0])
            assert np.max(np.abs(error)) < 1e-5 * nonlinear[name][0], name
    if side == "positive":  # the wrong side of the kink is visibly wrong: the test can fail
        wrong = ct.forced_response(linearise(scenario, angle, valve_side="negative"), t,
                                   with_zeros(command, sys.ninputs)).outputs
        assert relative_error(wrong[0], nonlinear["theta"] - nonlinear["theta"][0]) > 0.1


def test_pid_system_equals_pid_update_sample_for_sample():
    scenario = validate_scenario({"controller": {"derivative_setpoint_weight": 0.4}})
    pid = PID(scenario.controller)
    gains, ts = pid.packed_gains(), pid.sample_period
    rng = np.random.default_rng(3)
    n = 200
    reference = 0.01 * np.cumsum(rng.normal(size=n)) * 0.05
    measured = reference + 0.002 * rng.normal(size=n)
    state = pid.initial_state(0.0, 0.0)
    updates = np.array([pid_update(r, y, state, gains, ts) for r, y in zip(reference, measured)])
    assert np.abs(updates).max() < 1.0  # inside the limits, where the PID is linear
    sys = pid_system(scenario)
    assert sys.dt == ts and sys.input_labels == ["theta_ref", "theta"]
    linear = ct.forced_response(sys, np.arange(n) * ts, np.vstack([reference, measured])).outputs
    assert np.max(np.abs(linear - updates)) < 1e-12


def test_closed_loop_of_a_valve_pair_rejects_a_torque_step_as_pamsim_simulate(tmp_path):
    """The PID drives the 3/3 pair mirrored; the engine's torque step enters as an input.

    The torque is small enough that the joint stays well below w l0 / Rp (the rest model
    of the friction; 0.5 N m, at 1.8 deg/s, is already 2.5 % off).
    """
    table = tmp_path / "hold.csv"
    table.write_text("time_s,angle_deg\n0,0\n1,0\n")
    scenario = validate_scenario({
        "plant": {"valve": {"layout": "3/3-pair"}},
        "reference": {"kind": "table", "file": str(table)},
        "disturbances": {"torque": {"kind": "step", "torque_Nm": 0.1, "start_s": 0.05}},
        "simulation": {"duration_s": 0.6}})
    run = scenario.run()
    assert np.allclose(run["command_extensor"], -run["command"])
    loop = closed_loop(linearise(scenario, 0.0, co_contraction=False), pid_system(scenario),
                       external_torque=True)
    assert loop.input_labels == ["theta_ref", "external_torque"]
    torque = np.where(run.time >= 0.05 - 1e-12, 0.1, 0.0)
    linear = ct.forced_response(loop, run.time, np.vstack([run["reference"], torque])).outputs
    assert np.degrees(np.abs(run["theta"]).max()) > 0.005  # a real deflection to agree on
    assert np.degrees(np.abs(run["omega"]).max()) < 0.5
    assert relative_error(linear[0], run["theta"]) < 0.02
    assert relative_error(linear[1], run["command"]) < 0.02


def test_closed_loop_step_matches_pamsim_simulate(tmp_path):
    """The discrete PID around the zero-order-hold plant, as pamsim's engine samples it."""
    table = tmp_path / "step.csv"
    table.write_text("time_s,angle_deg\n0,0\n0.05,0.01\n")
    scenario = validate_scenario({"reference": {"kind": "table", "file": str(table)},
                                  "simulation": {"duration_s": 0.6}})
    run = scenario.run()
    loop = closed_loop(linearise(scenario, 0.0, co_contraction=False), pid_system(scenario))
    linear = ct.forced_response(loop, run.time, run["reference"]).outputs
    assert relative_error(linear[0], run["theta"]) < 0.02
    assert relative_error(linear[1], run["command"]) < 0.02
    assert np.max(np.abs(linear[0] - run["theta"])) < 2e-3 * np.max(np.abs(run["theta"]))


@pytest.mark.parametrize("path", [SINE, LAG_VALVE, "pair"])
def test_nlsys_matches_pamsim_open_loop(path):
    scenario = validate_scenario(LAG_PAIR) if path == "pair" else load_scenario(path)
    sys = as_nlsys(scenario)
    assert isinstance(sys, ct.NonlinearIOSystem)
    edges = [0.0, 0.03, 0.08, 0.12, 0.2]
    levels = [0.4, -0.3, 0.0, 0.6]
    if path == "pair":  # the two valves apart: the co-contraction moves too
        levels = [(0.4, 0.1), (-0.3, 0.5), (0.0, -0.2), (0.6, -0.6)]
        assert sys.input_labels == ["command_flexor", "command_extensor", "external_torque"]
    state = operating_point(scenario, 0.1).state_vector(sys.state_labels)
    angles = [state[0]]
    for start, end, level in zip(edges[:-1], edges[1:], levels):  # commands held, as recorded
        t = np.linspace(start, end, 31)
        inputs = with_zeros(np.outer(level, np.ones(t.size)), sys.ninputs)
        response = ct.input_output_response(
            sys, t, inputs, state, return_states=True, solve_ivp_method="LSODA",
            solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
        state = response.states[:, -1]
        angles.append(response.outputs[0, -1])
    commands = np.array(levels + [np.zeros_like(levels[0])], dtype=float)
    reference = simulate_open_loop(scenario.plant, edges, commands, start_angle=0.1,
                                   time_step=1e-5)
    assert np.degrees(np.abs(reference["theta"]).max()) > 10.0  # a large, nonlinear motion
    assert np.degrees(np.max(np.abs(np.array(angles) - reference["theta"]))) < 1e-6
    keep = [STATE_NAMES.index(n) for n in sys.state_labels]
    assert np.allclose(state, reference.states[-1, keep], rtol=1e-7, atol=1e-12)
    if path == "pair":  # the valves set apart moved the pressure sum (the co-contraction)
        total = reference["p_flexor"] + reference["p_extensor"]
        assert abs(total[-1] - total[0]) > 0.05 * total[0]


def test_external_torque_input_matches_a_loaded_plant():
    """A torque step on the closed-valve knee: the input against a plant that carries it.

    pamsim's open loop of the plant with ``joint.external_torque_Nm = tau`` from the
    unloaded rest state is the reference, for the nonlinear system's torque input
    (to 1e-6 deg) and for the linearisation's (a small torque: the knee sags slowly,
    well inside the rest model of the friction).
    """
    scenario = load_scenario(SINE)
    tau, angle = 0.1, 0.1
    point = operating_point(scenario, angle)
    loaded = scenario.plant.model_copy(update={"joint": scenario.plant.joint.model_copy(
        update={"external_torque_Nm": tau})})
    t = np.arange(0.0, 0.3 + 1e-12, 1e-3)
    reference = simulate_open_loop(loaded, t, np.zeros(t.size), initial_state=point.state,
                                   time_step=1e-4)
    sag = reference["theta"] - angle
    assert np.degrees(sag[-1]) > 0.01 and np.degrees(np.abs(reference["omega"]).max()) < 0.5
    sys = linearise(scenario, angle)
    torque = with_zeros(np.zeros(t.size), sys.ninputs)
    torque[sys.input_labels.index("external_torque")] = tau
    linear = ct.forced_response(sys, t, torque).outputs
    assert relative_error(linear[0], sag) < 0.02
    assert relative_error(-linear[0], sag) > 1.0  # the sign matters: the test can fail
    knee = as_nlsys(scenario)
    response = ct.input_output_response(
        knee, t, torque, point.state_vector(knee.state_labels), solve_ivp_method="LSODA",
        solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    assert np.degrees(np.max(np.abs(response.outputs[0] - reference["theta"]))) < 1e-6


def test_interconnect_closes_nlsys_with_a_python_control_pid():
    """python-control's continuous PID (with filter, on the error) against pamsim's at 100 kHz."""
    kp, ki, kd, cutoff = 3.0, 1.0, 0.04, 200.0
    tf = 1.0 / (2 * math.pi * cutoff)
    scenario = validate_scenario({
        "controller": {"kp_per_rad": kp, "ki_per_rad_s": ki, "kd_s_per_rad": kd,
                       "derivative_filter_hz": cutoff, "derivative_setpoint_weight": 1.0,
                       "sample_rate_hz": 1e5},
        "reference": {"kind": "sine", "low_deg": -10, "high_deg": 10, "period_s": 1.0},
        "simulation": {"duration_s": 0.25, "time_step_s": 1e-5}})
    run = scenario.run()
    plant = as_nlsys(scenario)
    pid = ct.tf([kd + kp * tf, kp + ki * tf, ki], [tf, 1.0, 0.0], inputs="error",
                outputs="valve_command", name="pid")
    error = ct.summing_junction(inputs=["theta_ref", "-theta"], output="error")
    loop = ct.interconnect([plant, pid, error], inputs="theta_ref", outputs="theta",
                           check_unused=False)
    t = np.linspace(0.0, 0.25, 2501)
    x0 = np.concatenate([operating_point(scenario).state_vector(plant.state_labels),
                         np.zeros(loop.nstates - plant.nstates)])
    response = ct.input_output_response(loop, t, scenario.reference.sample(t), x0,
                                        solve_ivp_method="LSODA",
                                        solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-12,
                                                          "max_step": 1e-3})
    theta = np.interp(run.time, t, response.outputs)
    tracking = np.degrees(np.max(np.abs(run["theta"] - run["reference"])))
    assert tracking > 0.5  # a real tracking error to agree on
    assert np.degrees(np.max(np.abs(theta - run["theta"]))) < 2e-3  # O(Ts) of the 100 kHz PID


@pytest.mark.parametrize("regime", ["rest", "motion"])
def test_margins_agree_with_python_control(regime):
    analysis = analyse_loop(load_scenario(SINE), 0.0)
    model = analysis.models[regime]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its fallback from the polynomial method
        gm, pm, _, w_pc, w_gc, _ = ct.stability_margins(model.loop)
    ours = model.report["margins"]
    assert ours["gain_margin"] == pytest.approx(gm, rel=1e-6)
    assert ours["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert ours["phase_crossover_hz"] == pytest.approx(w_pc / (2 * np.pi), rel=1e-6)
    assert ours["gain_crossover_hz"] == pytest.approx(w_gc / (2 * np.pi), rel=1e-6)


def test_gain_margin_puts_a_closed_loop_pole_on_the_unit_circle():
    scenario = load_scenario(SINE)
    analysis = analyse_loop(scenario, 0.0)
    plant = linearise(scenario, 0.0, co_contraction=False)
    gm = analysis.models["rest"].report["margins"]["gain_margin"]
    c = scenario.controller
    scaled = c.model_copy(update={"kp_per_rad": gm * c.kp_per_rad,
                                  "ki_per_rad_s": gm * c.ki_per_rad_s,
                                  "kd_s_per_rad": gm * c.kd_s_per_rad})
    radius = np.abs(closed_loop(plant, pid_system(scaled)).poles()).max()
    assert radius == pytest.approx(1.0, abs=1e-6)


def test_default_pid_finds_the_mode_near_10_hz():
    """In motion (Coulomb saturated) the default loop has a pair near 11 Hz on the edge."""
    analysis = analyse_loop(load_scenario(SINE), 0.0)
    motion = analysis.models["motion"].report
    mode = motion["least_damped_mode"]
    assert 9.0 < mode["frequency_hz"] < 13.0 and abs(mode["damping_ratio"]) < 0.1
    rest = analysis.models["rest"].report
    assert rest["stable"] and 0.1 < rest["least_damped_mode"]["damping_ratio"] < 0.4
    softer = validate_scenario({"controller": {"kp_per_rad": 4.0, "kd_s_per_rad": 0.06}})
    assert analyse_loop(softer, 0.0).models["motion"].report["stable"]


def test_analyse_command_writes_its_files(tmp_path, capsys):
    out = tmp_path / "an"
    assert main(["analyse", SINE, "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json", "bode.png", "poles.png"]
    document = json.loads((out / "analysis.json").read_text())
    assert set(document["models"]) == {"rest", "motion"}
    assert document["friction"]["coulomb_slope_at_rest_Ns"] == 1000.0
    for name in ("bode.png", "poles.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "UNSTABLE" in printed and "analysis.json" in printed


def test_analyse_command_checks_out_before_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["analyse", SINE, "--out", str(blocker)]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["analyse", SINE, "--out", str(tmp_path / "a"), "--angle-deg", "85"]) == 2
    assert "85" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    dead_band = tmp_path / "dead_band.toml"
    dead_band.write_text('[plant.valve]\ndead_band = 0.05\n')
    assert main(["analyse", str(dead_band), "--out", str(tmp_path / "b")]) == 2
    assert "dead_band" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_margins_of_a_known_loop():
    """A discrete integrator with gain k: |L| = 1 where 2 sin(w Ts / 2) = k, PM = 90 - w Ts/2."""
    ts, k = 1e-3, 0.5
    loop = ct.tf([k], [1.0, -1.0], ts)
    m = margins(loop)
    w = 2 * math.asin(k / 2) / ts
    assert m["gain_crossover_hz"] == pytest.approx(w / (2 * math.pi), rel=1e-9)
    assert m["phase_margin_deg"] == pytest.approx(90.0 - math.degrees(w * ts / 2), rel=1e-9)
    assert m["gain_margin"] == pytest.approx(2.0 / k, rel=1e-9)  # at Nyquist, L(-1) = -k / 2
    assert m["phase_crossover_hz"] == pytest.approx(0.5 / ts)


def test_plant_or_scenario_required():
    with pytest.raises(TypeError, match="Scenario or KneeParams"):
        linearise("knee.toml")
    assert linearise(KneeParams()).nstates == 4
