"""Dynamic fitting (``pamsim fit-dynamic``), the open-loop engine, rig scenarios and ``pamsim rig``.

Round trips: records simulated with known parameters, with Gaussian noise of a fixed
seed, are fitted from start values about 30 % off; the fit must recover the truth
within 5 % and its 95 % intervals must contain it. Data errors go through the
command line: exit status 2, one message naming the column, no traceback.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pamsim.cli import EXIT_INPUT, EXIT_NUMERICAL, main
from pamsim.identify.dynamic import fit_dynamic, parse_fit_names
from pamsim.identify.timeseries import read_timeseries
from pamsim.identify.uncertainty import _covariance
from pamsim.params import BAR, KneeParams, RigParams
from pamsim.references import SineReference
from pamsim.run.open_loop import simulate_open_loop
from pamsim.run.rig import paper_rig_tests, simulate_rig
from pamsim.run.simulation import SimulationError, simulate, steps_of
from pamsim.scenarios import ConfigError, Scenario, load_scenario, parse_scenario
from pamsim.scenarios.rig import (
    dump_rig_scenario,
    load_rig_scenario,
    paper_rig_scenarios,
    parse_rig_scenario,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RIG_EXAMPLES = EXAMPLES / "rig"  # beside, not among, the knee scenarios that test_scenarios loads
RIG_EXAMPLE = RIG_EXAMPLES / "rig_30kg_4bar.toml"
KNEE_EXAMPLE = EXAMPLES / "knee_sine.toml"


def write_csv(path: Path, columns: dict, fmt: str = "%.9g") -> Path:
    names = list(columns)
    table = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=fmt)
    return path


def assert_clean_error(err: str, *needles: str) -> None:
    assert err.startswith("pamsim: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


def multisine(t: np.ndarray, rest: float = 0.3, amplitude: float = 0.3) -> np.ndarray:
    """A valve command: rest (0) for ``rest`` s, then five sines summed, clipped to +-amplitude."""
    frequencies = (0.7, 1.9, 3.7, 6.1, 9.3)
    phases = (0.0, 1.0, 2.3, 4.1, 5.5)
    tau = np.clip(t - rest, 0.0, None)
    u = sum(0.1 * np.sin(2 * np.pi * f * tau + ph) for f, ph in zip(frequencies, phases))
    u = np.clip(u - u[0], -amplitude, amplitude)
    u[t < rest] = 0.0
    return u


# --- rig: scenarios, simulation, round trip -----------------------------------------------------

def test_example_rig_scenarios_are_the_papers_tests():
    for stem, scenario in paper_rig_scenarios().items():
        loaded = load_rig_scenario(RIG_EXAMPLES / f"{stem}.toml")
        assert loaded.rig == scenario.rig
        assert parse_rig_scenario(dump_rig_scenario(loaded)) == loaded  # the dump loads back
    assert [s.rig for s in paper_rig_scenarios().values()] == paper_rig_tests()


def test_rig_scenario_is_strict_and_keeps_the_rigs_defaults():
    partial = parse_rig_scenario("[rig.muscle]\nviscous_friction_Ns = 500.0\n")
    assert partial.rig.muscle.radius_mm == RigParams().muscle.radius_mm == 7.0  # not 10 mm
    assert partial.rig.valve == RigParams().valve
    with pytest.raises(ConfigError) as caught:
        parse_rig_scenario("[rig]\nload_kg = -1.0\n[rig.muscle]\nradius_mm = 700.0\nfoo = 1\n",
                           "bad.toml")
    text = str(caught.value)
    assert "rig.load_kg = -1.0: out of range; allowed [0.01, 1000.0] kg" in text
    assert "rig.muscle.radius_mm = 700.0: out of range; allowed [0.5, 100.0] mm" in text
    assert "rig.muscle.foo: unknown key" in text
    lagged = parse_rig_scenario("[rig.valve]\nbandwidth_hz = 100.0\n")  # an opening lag
    assert lagged.rig.valve.time_constant == pytest.approx(1.0 / (2.0 * math.pi * 100.0))


def test_simulate_rig_at_given_times_matches_its_grid():
    rig = paper_rig_tests()[0]
    grid = simulate_rig(rig)
    times = np.concatenate([[-0.01, 0.0], grid.time[1::50]])
    at = simulate_rig(rig, times=times)
    assert np.array_equal(at.time, times)
    assert at.length[0] == rig.muscle.rest_length  # before the valve opens: at rest
    assert at.pressure[0] == rig.pneumatics.atmospheric_pressure
    np.testing.assert_allclose(at.length[2:], grid.length[1::50], rtol=0, atol=1e-7)
    np.testing.assert_allclose(at.pressure[2:], grid.pressure[1::50], rtol=1e-6)
    constant = (np.array([0.0, 1.0]), np.full(2, rig.pneumatics.supply_pressure))
    np.testing.assert_allclose(simulate_rig(rig, times=times, supply=constant).length, at.length,
                               atol=1e-9)


def test_rig_iso6358_valve_of_the_same_choked_flow_lifts_at_the_same_time():
    """A conductance from the orifice has the orifice's choked flow; the rig is choked until
    lift-off, so both lift off together."""
    rig = paper_rig_tests()[0]
    iso = rig.model_copy(update={"valve": rig.valve.model_copy(update={"flow_law": "iso6358"})})
    assert simulate_rig(iso).lift_off_time == pytest.approx(simulate_rig(rig).lift_off_time,
                                                            rel=1e-6)


def test_rig_round_trip_recovers_cv_cd_k_through_the_command_line(tmp_path, capsys):
    truth = RigParams(name="round trip", load_kg=30.0,
                      muscle={"radius_mm": 7.0, "viscous_friction_Ns": 500.0,
                              "correction_k": 1.2},
                      pneumatics={"supply_pressure_bar_abs": 5.0},
                      valve={"max_area_mm2": 10.0, "discharge_coefficient": 0.7})
    t = np.arange(801) * 1e-3
    clean = simulate_rig(truth, times=t)
    rng = np.random.default_rng(7)
    data = write_csv(tmp_path / "rig.csv", {
        "time_s": t, "length_m": clean.length + rng.normal(0.0, 0.2e-3, t.size),
        "pressure_bar_abs": clean.pressure / BAR + rng.normal(0.0, 0.02, t.size)})
    start = (tmp_path / "start.toml")
    start.write_text(dump_rig_scenario(paper_rig_scenarios()["rig_30kg_4bar"].model_copy(
        update={"rig": truth.model_copy(update={
            "muscle": truth.muscle.model_copy(update={"viscous_friction_Ns": 350.0,
                                                      "correction_k": 0.84}),
            "valve": truth.valve.model_copy(update={"discharge_coefficient": 0.91})})})))
    out = tmp_path / "fit"
    assert main(["fit-dynamic", str(data), "--scenario", str(start), "--out", str(out),
                 "--fit", "cv,cd,k"]) == 0
    printed = capsys.readouterr().out
    assert "5.2 %" in printed and "6.46 %" in printed  # the paper's bars
    document = json.loads((out / "fit_dynamic.json").read_text())
    assert document["kind"] == "rig" and document["fit"]["success"]
    expected = {"cv": 500.0, "cd": 0.7, "k": 1.2}
    for name, true_value in expected.items():
        entry = document["fitted"][name]
        assert entry["value"] == pytest.approx(true_value, rel=0.05), name
        low, high = entry["ci95"]
        assert low <= true_value <= high, (name, entry)
        assert entry["status"] == "ok"
    nrmse = document["nrmse_pct"]
    assert nrmse["after"]["length_m"] < 1.0 < nrmse["before"]["length_m"]
    assert (out / "fit_dynamic.png").read_bytes().startswith(b"\x89PNG")
    fitted = load_rig_scenario(out / "fitted.toml")  # the same loader reads the fitted scenario
    assert fitted.rig.muscle.viscous_friction_Ns == pytest.approx(document["fitted"]["cv"]["value"])

    check = tmp_path / "check"
    assert main(["rig", str(out / "fitted.toml"), "--out", str(check), "--data", str(data)]) == 0
    metrics = json.loads((check / "metrics.json").read_text())
    assert metrics["nrmse_pct"]["length_m"] == pytest.approx(
        document["nrmse_pct"]["after"]["length_m"], rel=1e-6)
    assert "NRMSE against" in capsys.readouterr().out


def test_rig_coulomb_friction_is_flagged_as_poorly_determined(tmp_path):
    """On the rig, Cc trades against k (correlation about -0.99): fitted together with cv, cd
    and k it is flagged, not reported as if known; with k fixed it is determined."""
    truth = paper_rig_scenarios()["rig_30kg_4bar"]
    t = np.arange(601) * 1e-3
    clean = simulate_rig(truth.rig, times=t)
    rng = np.random.default_rng(3)
    path = write_csv(tmp_path / "rig.csv", {
        "time_s": t, "length_m": clean.length + rng.normal(0.0, 0.2e-3, t.size)})
    data = read_timeseries(path, "rig")
    result = fit_dynamic(truth, data, ["cv", "cc", "cd", "k"])
    status = {p.name: p.status for p in result.parameters}
    assert status["cc"] in ("poorly determined", "not identifiable")
    assert any("cc" in note for note in result.notes)
    with_k_known = fit_dynamic(truth, data, ["cv", "cc", "cd"])  # the default
    cc = with_k_known.parameters[1]
    assert cc.status == "ok" and cc.ci95_low <= truth.rig.muscle.coulomb_friction_N <= cc.ci95_high


def test_rig_command_against_its_own_output_scores_zero(tmp_path, capsys):
    first = tmp_path / "first"
    assert main(["rig", str(RIG_EXAMPLES / "rig_1p5kg_5bar.toml"), "--out", str(first)]) == 0
    assert (first / "figure.png").read_bytes().startswith(b"\x89PNG")
    second = tmp_path / "second"
    assert main(["rig", str(RIG_EXAMPLES / "rig_1p5kg_5bar.toml"), "--out", str(second), "--data",
                 str(first / "timeseries.csv")]) == 0
    metrics = json.loads((second / "metrics.json").read_text())
    assert set(metrics["nrmse_pct"]) == {"length_m", "pressure_Pa"}
    assert max(metrics["nrmse_pct"].values()) < 1e-6
    assert "3.39 %" in capsys.readouterr().out


@pytest.mark.parametrize("stem", ["rig_30kg_4bar", "rig_20kg_3bar"])
def test_example_rig_scenarios_run(tmp_path, stem):
    assert main(["rig", str(RIG_EXAMPLES / f"{stem}.toml"), "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert 0.0 < metrics["lift_off_time_s"] < 0.05
    assert 0.0 < metrics["final_contraction"] < 0.297


# --- knee: open-loop engine and round trip ----------------------------------------------------

def test_open_loop_compiled_agrees_with_solve_ivp_on_jittered_samples():
    rng = np.random.default_rng(0)
    t = np.cumsum(np.concatenate([[0.0], 1e-3 + rng.uniform(-2e-4, 2e-4, 1500)]))  # uneven
    u = multisine(t)
    plant = KneeParams()
    compiled = simulate_open_loop(plant, t, u, start_angle=0.1)
    reference = simulate_open_loop(plant, t, u, start_angle=0.1, engine="reference", rtol=1e-9)
    assert np.max(np.abs(np.degrees(compiled["theta"] - reference["theta"]))) < 1e-4
    assert np.max(np.abs(compiled["p_flexor"] - reference["p_flexor"])) < 1.0  # Pa


def test_whole_steps_per_sample():
    def steps_in(span, max_step):
        counts, dts = steps_of(np.array([0.0, span]), max_step)
        assert dts[0] * counts[0] == pytest.approx(span, rel=1e-15)
        return int(counts[0])

    assert steps_in(1e-3, 2.5e-4) == 4
    assert steps_in(1e-3 * (1 + 1e-9), 2.5e-4) == 4  # timestamp jitter adds no step
    assert steps_in(1.1e-3, 2.5e-4) == 5
    assert steps_in(1e-5, 2.5e-4) == 1


def test_open_loop_replays_a_closed_loop_run():
    """The closed loop's command, replayed, gives back its states: the two engines agree."""
    run = simulate(KneeParams(), Scenario().controller, SineReference(), duration=1.0)
    replay = simulate_open_loop(KneeParams(), run.time, run["command"],
                                start_angle=float(run["theta"][0]))
    assert np.max(np.abs(replay.states[:, :4] - run.states[:, :4]) /
                  np.array([1.0, 1.0, BAR, BAR])) < 1e-9


SMALL_PRECONTRACTION = KneeParams(joint={"initial_contraction": 0.02})  # stretched at -8.6 deg


def test_open_loop_failure_raises_with_time_and_state():
    """With eps0 = 0.02 the flexor is stretched past its rest length at -8.6 deg."""
    t = np.arange(2001) * 1e-3
    with pytest.raises(SimulationError) as caught:
        simulate_open_loop(SMALL_PRECONTRACTION, t, np.full(t.size, -1.0), start_angle=0.0)
    error = caught.value
    assert 0.0 < error.time < 2.0
    assert math.radians(-10.0) < error.state["theta"] < math.radians(-8.59)  # just past it
    assert "t = " in str(error) and "stretched" in str(error) and "theta = " in str(error)


@pytest.fixture(scope="module")
def knee_record(tmp_path_factory):
    """4 s of the knee under a multisine within +-0.3, sampled at 1 kHz, with noise."""
    truth = KneeParams(muscle={"viscous_friction_Ns": 400.0, "coulomb_friction_N": 15.0},
                       valve={"discharge_coefficient": 0.7})
    t = np.arange(4001) * 1e-3
    u = multisine(t)
    mean = 0.5 * (truth.pneumatics.supply_pressure - truth.pneumatics.atmospheric_pressure)
    clean = simulate_open_loop(truth, t, u, start_angle=0.0, mean_gauge_pressure=mean)
    rng = np.random.default_rng(11)
    folder = tmp_path_factory.mktemp("knee")
    path = write_csv(folder / "knee.csv", {
        "time_s": t, "command": u,
        "angle_deg": np.degrees(clean["theta"]) + rng.normal(0.0, 0.05, t.size),
        "p_flexor_bar_abs": clean["p_flexor"] / BAR + rng.normal(0.0, 0.01, t.size),
        "p_extensor_bar_abs": clean["p_extensor"] / BAR + rng.normal(0.0, 0.01, t.size)})
    angle_only = write_csv(folder / "knee_angle.csv", {
        "time_s": t, "command": u,
        "angle_deg": np.degrees(clean["theta"]) + rng.normal(0.0, 0.05, t.size)})
    start = folder / "start.toml"
    start.write_text('name = "knee start"\n[plant.muscle]\nviscous_friction_Ns = 280.0\n'
                     'coulomb_friction_N = 19.5\n[plant.valve]\ndischarge_coefficient = 0.91\n')
    return {"truth": {"cv": 400.0, "cc": 15.0, "cd": 0.7}, "data": path,
            "angle_only": angle_only, "start": start}


@pytest.mark.parametrize("record", ["data", "angle_only"])
def test_knee_round_trip_recovers_cv_cc_cd(knee_record, record):
    scenario = load_scenario(knee_record["start"])
    data = read_timeseries(knee_record[record], "knee")
    result = fit_dynamic(scenario, data, ["cv", "cc", "cd"])
    assert result.success
    for p in result.parameters:
        true_value = knee_record["truth"][p.name]
        assert p.value == pytest.approx(true_value, rel=0.05), p
        assert p.ci95_low <= true_value <= p.ci95_high, p
        assert p.status == "ok", p
    assert all(v < 0.5 for v in result.nrmse_after.values()), result.nrmse_after
    assert result.extra["initial_state"]["rest_samples"] == 301  # t <= 0.3 s: the rest


def test_knee_fit_through_the_command_line_writes_a_loadable_scenario(knee_record, tmp_path,
                                                                     capsys):
    out = tmp_path / "fit"
    assert main(["fit-dynamic", str(knee_record["data"]), "--scenario",
                 str(knee_record["start"]), "--out", str(out)]) == 0  # default: cv,cc,cd
    document = json.loads((out / "fit_dynamic.json").read_text())
    assert set(document["fitted"]) == {"cv", "cc", "cd"}
    assert set(document["nrmse_pct"]["after"]) == {"angle_deg", "p_flexor_bar_abs",
                                                    "p_extensor_bar_abs"}
    fitted = load_scenario(out / "fitted.toml")
    assert fitted.plant.valve.discharge_coefficient == pytest.approx(
        document["fitted"]["cd"]["value"])
    assert parse_scenario((out / "fitted.toml").read_text()).plant == fitted.plant
    assert "NRMSE angle_deg" in capsys.readouterr().out


# --- uncertainty ---------------------------------------------------------------------------------

def test_covariance_flags_a_singular_direction_without_crashing():
    rng = np.random.default_rng(0)
    column = rng.normal(size=200)
    jac = np.column_stack([column, 2.0 * column, rng.normal(size=200)])  # 1 and 2 collinear
    sigma, correlation, condition, null, _ = _covariance(jac, rng.normal(0, 0.01, 200), [200])
    assert list(null) == [True, True, False]
    assert math.isinf(sigma[0]) and math.isinf(sigma[1]) and math.isfinite(sigma[2])
    assert math.isinf(condition) or condition > 1e12


def test_fit_names():
    assert parse_fit_names("cv, CC,cd") == ("cv", "cc", "cd")
    for bad, needle in (("cv,xx", "unknown parameter 'xx'"), ("cd,area", "product"),
                        ("cv,cv", "more than once"), (",", "at least one")):
        with pytest.raises(ValueError, match=needle):
            parse_fit_names(bad)


# --- data errors through the command line --------------------------------------------------------

RIG_ERRORS = {
    "missing": ("time_s,len_m\n0,0.3\n0.1,0.29\n0.2,0.28\n",
                ["'length_m'", "found: time_s, len_m"]),
    "time not increasing": ("time_s,length_m\n0,0.3\n0.1,0.29\n0.1,0.28\n0.3,0.27\n",
                            ["'time_s'", "line 4", "increase strictly"]),
    "NaN rows": ("time_s,length_m\n0,0.3\n0.1,nan\n0.2,\n0.3,0.27\n",
                 ["'length_m'", "lines 3 ('nan'), 4 (empty)"]),
    "length in mm": ("time_s,length_m\n0,300\n0.1,290\n0.2,280\n", ["'length_m'", "mm"]),
    "pressure all gauge": ("time_s,length_m,pressure_bar_abs\n0,0.3,0\n0.1,0.29,0.3\n"
                           "0.2,0.28,0.5\n", ["'pressure_bar_abs'", "below atmospheric", "gauge"]),
    "pressure rising from zero gauge": (
        "time_s,length_m,pressure_bar_abs\n0,0.3,0\n0.1,0.29,2\n0.2,0.28,4\n",
        ["'pressure_bar_abs'", "line 2", "gauge"]),
    "text": ("time_s,length_m\n0,0.3\n0.1,abc\n0.2,0.28\n", ["'length_m'", "line 3 ('abc')"]),
    "supply in Pa as bar": ("time_s,length_m,supply_pressure_bar_abs\n0,0.3,5e5\n0.1,0.29,5e5\n"
                            "0.2,0.28,5e5\n", ["'supply_pressure_bar_abs'", "25 bar"]),
    "not the rest length": ("time_s,length_m\n0,0.2\n0.1,0.19\n0.2,0.18\n",
                            ["'length_m'", "rest_length_m"]),
}
KNEE_ERRORS = {
    "missing": ("time_s,command\n0,0\n0.1,0\n0.2,0\n", ["'angle_deg'", "found: time_s, command"]),
    "command outside": ("time_s,command,angle_deg\n0,0,0\n0.1,1.5,1\n0.2,-2,2\n",
                        ["'command'", "outside [-1, 1]", "lines 3 (1.5), 4 (-2)"]),
    "pressure in bar as Pa": ("time_s,command,angle_deg,p_flexor_Pa\n0,0,0,4\n0.1,0.1,1,4\n"
                              "0.2,0,2,5\n", ["'p_flexor_Pa'", "below atmospheric"]),
    "angle in an impossible unit": ("time_s,command,angle_deg\n0,0,0\n0.1,0.1,400\n0.2,0,2\n",
                                    ["'angle_deg'", "400"]),
    "start out of range": ("time_s,command,angle_deg\n0,0,80\n0.1,0.1,80\n0.2,0,80\n",
                           ["'angle_deg'", "line 2", "cannot start at rest"]),
}


@pytest.mark.parametrize("kind,case", [("rig", c) for c in RIG_ERRORS] +
                         [("knee", c) for c in KNEE_ERRORS])
def test_data_errors_exit_2_naming_the_column(tmp_path, capsys, kind, case):
    text, needles = (RIG_ERRORS if kind == "rig" else KNEE_ERRORS)[case]
    data = tmp_path / "data.csv"
    data.write_text(text)
    scenario = RIG_EXAMPLE if kind == "rig" else KNEE_EXAMPLE
    out = tmp_path / "out"
    status = main(["fit-dynamic", str(data), "--scenario", str(scenario), "--out", str(out)])
    assert status == EXIT_INPUT
    assert_clean_error(capsys.readouterr().err, *needles)
    assert not out.exists()  # nothing written


def test_rig_command_errors(tmp_path, capsys):
    assert main(["rig", str(KNEE_EXAMPLE), "--out", str(tmp_path)]) == EXIT_INPUT
    assert_clean_error(capsys.readouterr().err, "not a rig scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("[rig]\nload_kg = 0.0\n")
    assert main(["rig", str(bad), "--out", str(tmp_path)]) == EXIT_INPUT
    assert_clean_error(capsys.readouterr().err, "rig.load_kg = 0.0", "kg")
    assert main(["fit-dynamic", str(bad), "--scenario", str(RIG_EXAMPLE), "--out",
                 str(tmp_path), "--fit", "cd,area"]) == EXIT_INPUT
    assert_clean_error(capsys.readouterr().err, "cd and area")


def test_fit_failing_at_the_start_values_exits_3(tmp_path, capsys):
    """A record the model cannot follow at its start values is a numerical failure,
    reported with time and state (here the flexor is stretched past its rest length)."""
    t = np.arange(2001) * 1e-3
    data = write_csv(tmp_path / "knee.csv", {"time_s": t, "command": np.full(t.size, -1.0),
                                             "angle_deg": np.linspace(0.0, -8.0, t.size)})
    scenario = tmp_path / "knee.toml"
    scenario.write_text("[plant.joint]\ninitial_contraction = 0.02\n")
    assert main(["fit-dynamic", str(data), "--scenario", str(scenario), "--out",
                 str(tmp_path / "out")]) == EXIT_NUMERICAL
    assert_clean_error(capsys.readouterr().err, "simulation failed at t = ", "theta = ")


def test_rig_command_uses_a_measured_supply(tmp_path):
    """A record's supply column drives the model: its own simulation under a drooping
    supply scores 0, the scenario's constant supply does not."""
    rig = paper_rig_tests()[0]
    t = np.arange(401) * 1e-3
    supply = rig.pneumatics.supply_pressure * (1.0 - 0.15 * np.exp(-t / 0.05))
    result = simulate_rig(rig, times=t, supply=(t, supply))
    data = write_csv(tmp_path / "rig.csv", {"time_s": t, "length_m": result.length,
                                            "supply_pressure_Pa": supply})
    assert main(["rig", str(RIG_EXAMPLE), "--out", str(tmp_path / "a"), "--data",
                 str(data)]) == 0
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["data"]["supply"] == "measured"
    assert metrics["nrmse_pct"]["length_m"] < 1e-6
    constant = simulate_rig(rig, times=t)
    assert np.max(np.abs(constant.length - result.length)) > 1e-3  # the droop matters


def test_replay_scores_a_scenario_on_a_record_without_fitting(knee_record, tmp_path, capsys):
    import json as _json

    from pamsim import cli

    truth = tmp_path / "truth.toml"
    truth.write_text('name = "knee truth"\n[plant.muscle]\nviscous_friction_Ns = 400.0\n'
                     'coulomb_friction_N = 15.0\n[plant.valve]\ndischarge_coefficient = 0.7\n')
    assert cli.main(["replay", str(truth), "--data", str(knee_record["data"]),
                     "--out", str(tmp_path / "good")]) == 0
    good = _json.loads((tmp_path / "good" / "replay.json").read_text())["nrmse_pct"]
    assert cli.main(["replay", str(knee_record["start"]), "--data", str(knee_record["data"]),
                     "--out", str(tmp_path / "bad")]) == 0
    bad = _json.loads((tmp_path / "bad" / "replay.json").read_text())["nrmse_pct"]
    assert set(good) == {"angle_deg", "p_flexor_bar_abs", "p_extensor_bar_abs"}
    assert good["angle_deg"] < 0.5 and bad["angle_deg"] > 2 * good["angle_deg"]
    assert (tmp_path / "good" / "replay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "NRMSE angle_deg" in capsys.readouterr().out
    assert cli.main(["replay", str(truth), "--data", str(tmp_path / "nope.csv"),
                     "--out", str(tmp_path / "x")]) == 2
