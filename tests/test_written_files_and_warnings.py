"""Files pamsim writes stay editable, and valid runs that will mislead are reported.

- A written scenario keeps derived values derived (comments), so it reloads to the same
  run and an edit of what they derive from still takes effect; fitted and tuned values
  say where they came from.
- The reachable range of the joint (static model, full supply) against a run of the
  saturated valve and against the torque balance by hand; ``check`` and ``run`` warn
  when the reference leaves it.
- Saturation share and oscillation of a run in ``metrics.json``, with a warning.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import re
import tomllib

import numpy as np
import pytest

from pamsim.checks.diagnostics import loop_health, reachable_range
from pamsim.cli import main
from pamsim.params import BAR, KneeParams
from pamsim.plants.knee import INERTIA, pack
from pamsim.references import SineReference, TableReference
from pamsim.scenarios import Scenario, dump_scenario, load_scenario, parse_scenario


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


# --------------------------------------------------------------------------- written files


def setting(text: str, key: str):
    """The value of ``key = ...`` in TOML text if it is a setting (not a comment), else None."""
    for line in text.splitlines():
        if re.match(rf"\s*{key}\s*=", line):
            return tomllib.loads(line.split("  #")[0])[key]
    return None


def test_defaults_write_derived_values_as_comments_that_follow_an_edit(tmp_path):
    code, text, _ = run_cli(["defaults", "--reference", "sine"])
    assert code == 0
    for key in ("inertia_kgm2", "angle_deg", "mean_gauge_pressure_bar",
                "sonic_conductance_dm3_s_bar"):
        assert setting(text, key) is None, f"{key} is frozen as a setting"
        assert re.search(rf"^# {key} = [0-9.e+-]+  \(derived: ", text, re.M), key
    plant = KneeParams()
    shown = float(re.search(r"^# inertia_kgm2 = ([0-9.e+-]+)", text, re.M).group(1))
    assert shown == pytest.approx(plant.joint.shank_mass_kg * plant.joint.shank_length_m ** 2
                                  / 3.0, rel=1e-12)
    # reload: the same scenario, so the same run
    path = tmp_path / "params.toml"
    path.write_text(text, encoding="utf-8")
    again = load_scenario(path)
    assert again.plant == Scenario().plant and again.start == Scenario().start
    # edit the shank's mass: the inertia follows (m l^2 / 3), the start pressure too
    path.write_text(text.replace("shank_mass_kg = 1.0", "shank_mass_kg = 3.0"), encoding="utf-8")
    heavier = load_scenario(path)
    l = heavier.plant.joint.shank_length_m
    assert pack(heavier.plant)[INERTIA] == pytest.approx(3.0 * l ** 2 / 3.0, rel=1e-12)
    path.write_text(text.replace("supply_pressure_bar_abs = 7.0", "supply_pressure_bar_abs = 9.0"),
                    encoding="utf-8")
    assert load_scenario(path).start.mean_gauge_pressure(load_scenario(path).plant) == \
        pytest.approx(0.5 * (9.0 - 1.0) * BAR)


def test_a_value_set_by_the_user_is_written_as_a_setting():
    scenario = Scenario(plant={"joint": {"inertia_kgm2": 0.07}}, start={"angle_deg": 5.0})
    text = dump_scenario(scenario)
    assert setting(text, "inertia_kgm2") == 0.07 and setting(text, "angle_deg") == 5.0
    assert parse_scenario(text) == scenario


def test_sources_replace_the_defaults_reasoning():
    text = dump_scenario(Scenario(), {"plant.muscle.viscous_friction_Ns": "fitted to x.csv"})
    line = next(l for l in text.splitlines() if l.startswith("viscous_friction_Ns"))
    default_source = KneeParams.model_fields["muscle"].annotation.model_fields[
        "viscous_friction_Ns"].json_schema_extra["source"]
    assert line.endswith("; fitted to x.csv") and default_source not in line


def test_control_characters_are_escaped_and_a_lone_surrogate_refused():
    name = "del \x7f bell \x07 quote \" backslash \\ tab \t end"
    text = dump_scenario(Scenario(name=name))
    assert tomllib.loads(text)["name"] == name
    from pamsim.scenarios import toml_string

    with pytest.raises(ValueError, match="lone surrogate"):  # no TOML file can hold one
        toml_string("bad \ud800")


def test_fitted_toml_says_which_record_each_value_came_from(tmp_path):
    from pamsim.run.rig import simulate_rig
    from pamsim.scenarios.rig import dump_rig_scenario, paper_rig_scenarios

    start = paper_rig_scenarios()["rig_30kg_4bar"]
    truth = start.rig.model_copy(update={"muscle": start.rig.muscle.model_copy(
        update={"viscous_friction_Ns": 450.0})})
    t = np.arange(401) * 1e-3
    clean = simulate_rig(truth, times=t)
    record = tmp_path / "rig_record.csv"
    record.write_text("# a synthetic record\ntime_s,length_m\n" + "\n".join(
        f"{a:.6g},{b:.9g}" for a, b in zip(t, clean.length)) + "\n")
    scenario = tmp_path / "start.toml"
    scenario.write_text(dump_rig_scenario(start))
    out = tmp_path / "fit"
    code, _, err = run_cli(["fit-dynamic", record, "--scenario", scenario, "--out", out,
                            "--fit", "cv"])
    assert code == 0, err
    text = (out / "fitted.toml").read_text()
    line = next(l for l in text.splitlines() if l.startswith("viscous_friction_Ns"))
    assert "fitted by pamsim fit-dynamic to" in line and "rig_record.csv" in line
    assert "95 % interval" in line and "start value 300" in line
    assert "not in the paper" not in line  # the default's reasoning is gone
    assert setting(text, "viscous_friction_Ns") == pytest.approx(450.0, rel=1e-3)


def test_tune_uses_the_scenarios_single_reference_and_reports_robustness(tmp_path):
    scenario = tmp_path / "triangle.toml"
    scenario.write_text('[reference]\nkind = "triangle"\n[simulation]\nduration_s = 2.0\n'
                        'time_step_s = 0.001\nmethod = "rk3"\n')
    out = tmp_path / "tuned"
    code, printed, err = run_cli(["tune", scenario, "--iterations", "1", "--population", "6",
                                  "--out", out])
    assert code == 0, err
    assert printed.startswith("tuning on triangle (the scenario's reference)")
    report = json.loads((out / "tune.json").read_text())
    assert report["references"] == ["triangle"]
    assert set(report["default_robustness_worst"]) == {"triangle"}
    assert report["default_robustness_worst"]["triangle"] >= report["default_nrmse"]["triangle"]
    assert (out / "tune.png").read_bytes().startswith(b"\x89PNG")
    text = (out / "tuned.toml").read_text()
    for gain in ("kp_per_rad", "ki_per_rad_s", "kd_s_per_rad"):
        line = next(l for l in text.splitlines() if l.startswith(gain))
        assert "tuned by pamsim tune on triangle" in line and "start value" in line
        assert "four Table II trajectories" not in line


# --------------------------------------------------------------------------- reach


def test_reachable_range_is_where_a_saturated_valve_holds_the_joint(tmp_path):
    """Independent check: a run with the valve driven to +1 (a far reference) settles at
    the computed limit; and at the limit the static torque of a muscle at full supply
    balances gravity, from the Tondu-Lopez law written out here."""
    plant = KneeParams()
    low, high = reachable_range(plant)
    assert low == pytest.approx(-high, abs=1e-9)  # the knee is symmetric about theta = 0
    table = tmp_path / "far.csv"
    table.write_text("time_s,angle_deg\n0,0\n0.001,85\n")
    from pamsim import PIDParams, simulate

    run = simulate(plant, PIDParams(), TableReference(file=str(table)), duration=4.0)
    assert run["command"][-1] == 1.0
    assert math.degrees(run["theta"][-1]) == pytest.approx(math.degrees(high), abs=0.01)
    m, j, g = plant.muscle, plant.joint, plant.pneumatics
    eps = j.initial_contraction + j.pulley_radius * high / m.rest_length
    a, b = 3.0 / math.tan(m.braid_angle) ** 2, 1.0 / math.sin(m.braid_angle) ** 2
    force = math.pi * m.radius ** 2 * (g.supply_pressure - g.atmospheric_pressure) * (
        a * (1.0 - m.correction_k * eps) ** 2 - b)
    gravity = 0.5 * j.shank_mass_kg * j.gravity_m_s2 * j.shank_length_m * math.sin(high)
    assert force * j.pulley_radius == pytest.approx(gravity, rel=1e-6)


def test_check_and_run_warn_about_a_reference_beyond_reach(tmp_path):
    path = tmp_path / "far_sine.toml"
    path.write_text('[reference]\nkind = "sine"\nlow_deg = -80.0\nhigh_deg = 80.0\n'
                    '[simulation]\nduration_s = 2.0\n')
    high = math.degrees(reachable_range(KneeParams())[1])
    code, _, err = run_cli(["check", path])
    assert code == 0
    assert "warning: the reference reaches 80.0 deg" in err and f"{high:.1f} deg" in err
    assert "reaches -80.0 deg" in err
    code, _, err = run_cli(["run", path, "--out", tmp_path / "out"])
    assert code == 0 and "reaches 80.0 deg" in err
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["reachable_range_deg"] == pytest.approx([-high, high])
    assert any("80.0 deg" in w for w in metrics["warnings"])


def test_a_reference_within_reach_gives_no_warning(tmp_path):
    path = tmp_path / "sine.toml"
    path.write_text('[reference]\nkind = "sine"\n')
    code, _, err = run_cli(["check", path])
    assert code == 0 and "warning" not in err


# --------------------------------------------------------------------------- loop health


def test_a_saturated_oscillating_loop_is_reported(tmp_path):
    path = tmp_path / "kp200.toml"
    path.write_text('[controller]\nkp_per_rad = 200.0\n[reference]\nkind = "square"\n'
                    '[simulation]\nduration_s = 4.0\n')
    code, _, err = run_cli(["run", path, "--out", tmp_path / "out"])
    assert code == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["saturation_share"] > 0.5 and metrics["oscillating"] is True
    assert metrics["command_reversals_per_s"] > 5 * metrics["reference_reversals_per_s"]
    assert "warning: the valve command sat at a limit" in err
    assert "warning: the loop oscillates" in err
    assert len(metrics["warnings"]) == 2


def test_the_default_loop_does_not_saturate():
    """Its small limit cycle is the oscillation verdict's (tests/test_health_signals.py)."""
    scenario = Scenario(reference=SineReference(), simulation={"duration_s": 4.0})
    health = loop_health(scenario.run(), scenario.controller)
    assert health.saturation_share < 0.05
    assert not any("sat at a limit" in w for w in health.warnings())
    # the reference's direction changes: a 0.5 Hz sine turns twice a period
    assert health.reference_reversals_per_s == pytest.approx(1.0, abs=0.3)


def test_loop_health_counts_by_hand():
    """A command that swings between the limits every sample is saturated and oscillating;
    a constant command at 0.2 is neither."""
    from pamsim.controllers.pid import PIDParams

    t = np.arange(1001) * 1e-3
    ref = np.radians(30 * np.sin(2 * np.pi * 0.5 * t))
    bang = np.where(np.arange(t.size) % 20 < 10, 1.0, -1.0)  # 50 Hz, 100 reversals/s
    fake = {"time": t, "command": bang, "reference": ref,
            "theta": ref + np.radians(0.5) * np.sin(2 * np.pi * 50.0 * t)}  # the joint ripples
    health = loop_health(_Signals(fake), PIDParams())
    assert health.saturation_share == 1.0
    assert health.command_reversals_per_s == pytest.approx(99.0 / 1.0, abs=1.0)
    assert health.oscillating
    calm = loop_health(_Signals({**fake, "command": np.full(t.size, 0.2), "theta": ref}),
                       PIDParams())
    assert calm.saturation_share == 0.0 and calm.command_reversals_per_s == 0.0
    assert not calm.oscillating


class _Signals:
    def __init__(self, signals):
        self.signals = signals

    def __getitem__(self, name):
        return self.signals[name]


def test_user_facing_text_cites_the_paper_and_literature_not_internal_documents():
    code, text, _ = run_cli(["defaults", "--reference", "gait"])
    assert code == 0
    for word in ("SPEC", "DESIGN", "issue"):
        assert word not in text, word
    assert "; user\n" not in text  # a source says where a value comes from


def test_the_timeseries_csv_is_what_pandas_writes_with_missing_values_left_empty(tmp_path):
    """``SimulationResult.to_csv`` formats with numpy; the file is the one
    ``to_pandas().to_csv`` writes (nine significant digits, empty cells for NaN)."""
    import pandas as pd

    from pamsim.controllers.pid import PIDParams
    from pamsim.run.simulation import simulate

    result = simulate(KneeParams(), PIDParams(), SineReference(), duration=0.3)
    for hole in (False, True):
        if hole:
            result.states[2, 2:4] = np.nan  # two missing cells side by side
            result.states[0, 0] = np.nan  # and one in the first column
            result.__dict__.pop("outputs", None)
        ours = tmp_path / f"ours{hole}.csv"
        result.to_csv(ours)
        theirs = result.to_pandas().to_csv(index=False, float_format="%.9g", lineterminator="\n")
        assert ours.read_text(encoding="utf-8") == theirs
        back = pd.read_csv(ours)
        assert back.shape == (result.time.size, len(result.names))
        missing = np.isnan(np.column_stack([result[n] for n in result.names]))
        assert missing.any() == hole
        np.testing.assert_array_equal(back.isna().to_numpy(), missing)
