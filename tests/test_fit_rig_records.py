"""Fitting a single-muscle record over time: load, regulator, hysteresis and creep.

Synthetic records of a known model (a DMSP-10-250 on a VPPM-class regulator, with a
preload and a spring, dead time, hysteresis, creep and sensor noise, 100 Hz, random
set-point steps) are fitted on their first three steps from start values 30-60 % off,
and the fitted model predicts the following, unseen steps from the record's state
there. The fit must recover every parameter within its 95 % interval; on a record
made with a different hysteresis law (Bouc-Wen, fitted as Maxwell-slip) the
prediction is worse and the hysteresis parameters are biased.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pamsim.cli import main
from pamsim.identify.dynamic import FIT_PARAMETERS, fit_dynamic, parse_window
from pamsim.identify.records import load_column_map, parse_column_map, read_mapped_record
from pamsim.identify.synthetic import (
    RECORD_COLUMNS,
    dmsp10_vppm_rig,
    step_commands,
    synthetic_rig_record,
    write_record,
)
from pamsim.identify.uncertainty import _interval
from pamsim.run.rig import simulate_rig
from pamsim.scenarios.rig import RigScenario, dump_rig_scenario

FITTED = ("preload", "spring", "dead_time", "tau_fill", "tau_exhaust", "dead_zone", "slip",
          "creep", "creep_time")
TRUTH = {"preload": 15.0, "spring": 1.5, "dead_time": 0.08, "tau_fill": 0.05,
         "tau_exhaust": 0.09, "dead_zone": 0.3, "slip": 6.0, "creep": 0.003,
         "creep_time": 1.5}


def start_rig(**changes):
    """The truth's structure with every fitted value 30-70 % off (``changes`` replace tables)."""
    start = dict(preload_N=10.0, spring_rate_N_mm=1.1,
                 regulator={"dead_time_s": 0.05, "fill_time_constant_s": 0.035,
                            "exhaust_time_constant_s": 0.06, "dead_zone_V": 0.1},
                 hysteresis={"slip_force_N": 3.0, "stiffness_N_mm": 8.0},
                 creep={"compliance_per_bar": 0.002, "retardation_time_s": 1.0})
    start.update(changes)
    return dmsp10_vppm_rig(**start)


@pytest.fixture(scope="module")
def steps():
    return step_commands(6.0, seed=3)


def record_of(truth, steps, path):
    t, u = steps
    write_record(path, synthetic_rig_record(truth, t, u))
    return read_mapped_record(path, parse_column_map(RECORD_COLUMNS), rest_length=0.25,
                              atmospheric_pressure=1e5)


def prediction_error(result, truth, steps) -> dict:
    """NRMSE [%] of the score window's prediction against the noise-free truth."""
    t, u = steps
    clean = simulate_rig(truth, times=t, commands=u, command_before=0.0)
    window = result.windows["score"]
    inside = (t >= window.span_s[0] - 1e-9) & (t <= window.span_s[1] + 1e-9)
    out = {}
    for name, true in (("stroke", clean.stroke), ("pressure", clean.pressure)):
        error = window.simulated[name] - true[inside]
        out[name] = 100 * math.sqrt(np.mean(error**2)) / np.ptp(true[inside])
    return out


@pytest.fixture(scope="module")
def matched(steps, tmp_path_factory):
    truth = dmsp10_vppm_rig()
    data = record_of(truth, steps, tmp_path_factory.mktemp("rec") / "record.csv")
    result = fit_dynamic(RigScenario(rig=start_rig()), data, FITTED, fit_window=(0.0, 3.0),
                         score_window=(3.0, 6.0))
    return truth, result


def test_fit_on_three_steps_recovers_the_truth_within_its_intervals(matched):
    _, result = matched
    assert result.success
    for p in result.parameters:
        assert p.ci95_low <= TRUTH[p.name] <= p.ci95_high, (p.name, p.value, p.ci95_low,
                                                           p.ci95_high)
        assert p.status in ("ok", "poorly determined"), p
    assert result.windows["fit"].span_s == (0.0, 3.0)


def test_unseen_steps_are_predicted_within_the_papers_band(matched, steps):
    truth, result = matched
    score = result.windows["score"].nrmse_pct
    assert score["stroke"] < 1.0 and score["pressure"] < 1.0  # the paper's band is 3.39-6.46 %
    error = prediction_error(result, truth, steps)
    assert error["stroke"] < 0.5 and error["pressure"] < 0.2


def test_a_different_hysteresis_law_biases_the_fit_and_its_prediction(matched, steps, tmp_path):
    """Bouc-Wen (n = 1) in the record, Maxwell-slip in the model: the fit still ends near
    the noise, but its slip force is biased beyond its interval and its prediction of the
    unseen steps, against the noise-free truth, is worse than the matched fit's."""
    bouc_wen = dmsp10_vppm_rig(hysteresis={"law": "bouc-wen", "slip_force_N": 6.0,
                                           "stiffness_N_mm": 3.0})
    data = record_of(bouc_wen, steps, tmp_path / "bouc_wen.csv")
    result = fit_dynamic(RigScenario(rig=start_rig()), data, FITTED, fit_window=(0.0, 3.0),
                         score_window=(3.0, 6.0))
    slip = {p.name: p for p in result.parameters}["slip"]
    assert not slip.ci95_low <= 6.0 <= slip.ci95_high  # the wrong law pays in its parameters
    mismatched = prediction_error(result, bouc_wen, steps)
    matched_error = prediction_error(matched[1], matched[0], steps)
    assert mismatched["stroke"] > 1.5 * matched_error["stroke"]  # 0.55 % against 0.22 %
    assert result.windows["score"].nrmse_pct["stroke"] < 6.46


def test_fit_dynamic_command_line_with_a_column_map_and_windows(tmp_path, steps, capsys):
    truth = dmsp10_vppm_rig()
    t, u = steps
    record = write_record(tmp_path / "record.csv", synthetic_rig_record(truth, t, u))
    scenario = tmp_path / "start.toml"
    scenario.write_text(dump_rig_scenario(RigScenario(rig=start_rig())))
    columns = tmp_path / "columns.toml"
    columns.write_text('[columns]\ncommand = { column = "voltage", unit = "V" }\n'
                       'stroke = { column = "stroke", unit = "mm" }\n'
                       'pressure = { column = "pressure", unit = "bar", reference = "gauge" }\n'
                       'sample_period = { column = "dt", unit = "ms" }\n')
    out = tmp_path / "fit"
    # fill_flow has no effect on this small muscle: flagged, not a crash
    assert main(["fit-dynamic", str(record), "--scenario", str(scenario), "--out", str(out),
                 "--columns-file", str(columns), "--fit", "dead_time,tau_fill,fill_flow",
                 "--fit-window", "0:2", "--score-window", "2:end"]) == 0
    printed = capsys.readouterr().out
    assert "score window 2-6 s" in printed and "3.39-6.46 %" in printed
    document = json.loads((out / "fit_dynamic.json").read_text())
    assert document["fitted"]["fill_flow"]["status"] == "not identifiable"
    assert document["fitted"]["fill_flow"]["ci95"][1] is None  # unbounded: null in JSON
    assert document["windows"]["score"]["span_s"] == [2.0, 6.0]
    assert set(document["windows"]["score"]["nrmse_pct"]) == {"stroke", "pressure"}
    assert document["paper_band_pct"] == [3.39, 6.46]
    assert any("fill_flow" in note and "not identifiable" in note for note in document["notes"])
    fitted = (out / "fitted.toml").read_text()
    assert "[rig.regulator]" in fitted and "[rig.hysteresis]" in fitted
    assert (out / "fit_dynamic.png").stat().st_size > 0


NO_HYSTERESIS = {"hysteresis": None}


@pytest.mark.parametrize("arguments, needle, changes", [
    (["--fit-window", "3:1"], "--fit-window: '3:1' is not START:END", {}),
    (["--score-window", "7:9"], "--score-window: the window 7:9 s holds 0 samples", {}),
    (["--columns", "stroke=stroke:mm,sample_period=dt:ms,pressure=pressure:bar"],
     "say whether 'pressure' is gauge or absolute", {}),
    (["--columns", "stroke=stroke:inch,sample_period=dt:ms"], "unit 'inch' is not one of m, mm",
     {}),
    (["--columns", "stroke=nope:mm,sample_period=dt:ms"], "no column 'nope'", {}),
    (["--fit", "slip"], "slip is a parameter of [rig.hysteresis], which the scenario does not "
     "have", NO_HYSTERESIS),
    (["--fit", "cd"], "cd and area have no effect", {}),
    (["--fit", "dead_time", "--columns", "stroke=stroke:mm,sample_period=dt:ms,"
      "command=voltage:-"], "outside [-1, 1], the range of a valve command", {"regulator": None}),
])
def test_fit_dynamic_errors_exit_2_with_one_line(tmp_path, steps, capsys, arguments, needle,
                                                 changes):
    t, u = steps
    record = write_record(tmp_path / "record.csv", synthetic_rig_record(dmsp10_vppm_rig(), t, u))
    scenario = tmp_path / "start.toml"
    scenario.write_text(dump_rig_scenario(RigScenario(rig=start_rig(**changes))))
    base = ["fit-dynamic", str(record), "--scenario", str(scenario), "--out", str(tmp_path / "o")]
    if "--columns" not in arguments:
        arguments = arguments + ["--columns", RECORD_COLUMNS]
    if "--fit" not in arguments:
        arguments = arguments + ["--fit", "dead_time"]
    assert main(base + arguments) == 2
    err = capsys.readouterr().err
    assert err.startswith("pamsim: ") and "Traceback" not in err and err.count("\n") == 1
    assert needle in err, err
    assert not (tmp_path / "o").exists()


def test_column_map_parsing_and_units(tmp_path):
    mapping = parse_column_map("time=t:ms,length=L:mm,pressure=p:kPa:absolute,command=u:-")
    assert mapping.columns["pressure"].factor == 1e3 and mapping.commanded
    path = tmp_path / "r.csv"
    path.write_text("t,L,p,u\n0,250,100,0\n10,249,150,0.5\n20,248,200,0.5\n")
    record = read_mapped_record(path, mapping, rest_length=0.25, atmospheric_pressure=1e5)
    np.testing.assert_allclose(record.time, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(record["stroke"], [0.0, 1e-3, 2e-3], atol=1e-15)
    np.testing.assert_allclose(record["pressure"], [1e5, 1.5e5, 2e5])
    toml = tmp_path / "m.toml"
    toml.write_text('[columns]\ntime = { column = "t", unit = "ms" }\n'
                    'stroke = { column = "s", unit = "mm" }\natmospheric_pressure_bar = 1.01\n')
    assert load_column_map(toml).atmospheric_pressure == pytest.approx(1.01e5)
    with pytest.raises(ValueError, match="give time or sample_period, not both"):
        parse_column_map("time=t:s,sample_period=dt:ms,stroke=s:mm")
    assert parse_window("3:end", "--w") == (3.0, math.inf)


def test_intervals_never_overflow():
    """A parameter the record barely moves has a huge interval in z: its bounds are 0 and
    infinity, not an OverflowError."""
    log = FIT_PARAMETERS["cv"]
    assert _interval(log, 300.0, 1.0e4) == (0.0, math.inf)
    low, high = _interval(log, 300.0, math.log(2.0))
    assert low == pytest.approx(150.0) and high == pytest.approx(600.0)
    linear = FIT_PARAMETERS["preload"]
    assert _interval(linear, 5.0, 0.5) == (0.0, 10.0)  # +-0.5 x 10 N
    assert _interval(linear, 5.0, math.inf) == (-math.inf, math.inf)


def test_shipped_example_records_are_reproducible_and_replay(tmp_path, capsys):
    """examples/data/rig_dmsp10_vppm_*: the records are what examples/rig/
    make_synthetic_record.py writes (comments aside), and the start scenario replays on them
    through the column map (docs/dynamic_fitting.md)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "examples"
    examples, records = root / "rig", root / "data"

    def data_lines(path):
        return [line for line in path.read_text().splitlines() if not line.startswith("#")]

    for name, steps_seed, noise_seed in (("synthetic", 3, 1), ("validation_synthetic", 5, 2)):
        t, u = step_commands(6.0, seed=steps_seed)
        again = write_record(tmp_path / f"{name}.csv",
                             synthetic_rig_record(dmsp10_vppm_rig(), t, u, seed=noise_seed))
        assert data_lines(again) == data_lines(records / f"rig_dmsp10_vppm_{name}.csv")
    assert main(["replay", str(examples / "dmsp10_vppm_start.toml"), "--data",
                 str(records / "rig_dmsp10_vppm_synthetic.csv"), "--columns-file",
                 str(examples / "columns.toml"), "--out", str(tmp_path / "replay")]) == 0
    assert "NRMSE stroke" in capsys.readouterr().out
    # replay.csv holds SI values, and its column names say so
    header = (tmp_path / "replay" / "replay.csv").read_text().splitlines()[0].split(",")
    assert header == ["time_s", "measured_stroke_m", "simulated_stroke_m",
                      "measured_pressure_Pa", "simulated_pressure_Pa"]


def test_a_sensors_offset_and_gain_are_declared_in_the_column_map(tmp_path):
    """A transducer that reads -0.29 bar at rest and 2 % high, declared in the map: the
    record reads as the true pressure; an offset on a clock, or a gain of 0, is refused."""
    true_bar = np.array([0.0, 1.0, 2.5, 4.0])
    path = tmp_path / "offset.csv"
    path.write_text("t,s,p\n" + "".join(f"{10 * i},{i},{1.02 * v - 0.29:.6f}\n"
                                       for i, v in enumerate(true_bar)))
    toml = tmp_path / "map.toml"
    good = ('[columns]\ntime = { column = "t", unit = "ms" }\n'
            'stroke = { column = "s", unit = "mm" }\n'
            'pressure = { column = "p", unit = "bar", reference = "gauge", '
            'offset = -0.29, gain = 1.02 }\n')
    toml.write_text(good)
    record = read_mapped_record(path, load_column_map(toml), rest_length=0.25,
                                atmospheric_pressure=1e5)
    np.testing.assert_allclose(record["pressure"], 1e5 + true_bar * 1e5, rtol=1e-6)
    for bad, needle in (('time = { column = "t", unit = "ms", offset = 1.0 }',
                         "a clock has no offset or gain"),
                        ('pressure = { column = "p", unit = "bar", reference = "gauge", '
                         'gain = 0 }', r"gain = 0 must be a number in \[0.001, 1000\]")):
        lines = good.splitlines()
        key = bad.split(" ")[0]
        toml.write_text("\n".join(bad if line.startswith(key + " ") else line
                                  for line in lines) + "\n")
        with pytest.raises(ValueError, match=needle):
            load_column_map(toml)


def test_a_regulators_slew_rate_is_fitted_from_its_steps(steps, tmp_path):
    """A record of a slew-limited regulator (6 bar/s rising, 4 bar/s falling) fitted from
    start values 40 % off recovers both rates to 1 %; the same record fitted with the
    pilot lag alone predicts the unseen steps three times worse or more."""
    truth = dmsp10_vppm_rig(regulator={"rise_rate_bar_s": 6.0, "fall_rate_bar_s": 4.0})
    data = record_of(truth, steps, tmp_path / "slew.csv")
    start = dmsp10_vppm_rig(regulator={"rise_rate_bar_s": 3.6, "fall_rate_bar_s": 5.6})
    result = fit_dynamic(RigScenario(rig=start), data, ("rise_rate", "fall_rate"),
                         fit_window=(0.0, 3.0), score_window=(3.0, 6.0))
    fitted = {p.name: p for p in result.parameters}
    for name, true in (("rise_rate", 6.0), ("fall_rate", 4.0)):
        p = fitted[name]
        assert p.value == pytest.approx(true, rel=0.01) and p.status == "ok", p
    lag_only = fit_dynamic(RigScenario(rig=dmsp10_vppm_rig()), data, ("tau_fill",),
                           fit_window=(0.0, 3.0), score_window=(3.0, 6.0))
    worst = max(lag_only.windows["score"].nrmse_pct.values())
    assert worst > 3.0 * max(result.windows["score"].nrmse_pct.values()), (
        lag_only.windows["score"].nrmse_pct, result.windows["score"].nrmse_pct)


def test_a_regulators_set_point_hysteresis_and_drift_are_fitted(steps, tmp_path):
    """A record of a regulator with a 0.08 bar band drifting back in 2 s, fitted from start
    values 40 % off, recovers both to 10 % (the band is a few sensor-noise levels)."""
    truth = dmsp10_vppm_rig(regulator={"hysteresis_bar": 0.08, "drift_time_s": 2.0})
    data = record_of(truth, steps, tmp_path / "band.csv")
    start = dmsp10_vppm_rig(regulator={"hysteresis_bar": 0.048, "drift_time_s": 2.8})
    result = fit_dynamic(RigScenario(rig=start), data, ("reg_hysteresis", "drift_time"))
    fitted = {p.name: p for p in result.parameters}
    assert fitted["reg_hysteresis"].value == pytest.approx(0.08, rel=0.1), fitted
    assert fitted["drift_time"].value == pytest.approx(2.0, rel=0.1), fitted


def test_the_added_dead_time_of_an_empty_regulator_is_fitted(tmp_path):
    """Steps that start from 0 bar and from higher set points: a record with 100 ms more
    dead time from empty (decaying over 0.5 bar), fitted from 60 ms, recovers it to 10 %."""
    t = np.round(np.arange(0.0, 6.0, 0.01), 9)
    u = np.select([t < 0.5, t < 1.5, t < 2.5, t < 3.5, t < 4.5], [0.0, 5.0, 0.0, 3.0, 6.0], 0.0)
    truth = dmsp10_vppm_rig(regulator={"dead_time_s": 0.04, "empty_dead_time_s": 0.1})
    path = tmp_path / "empty.csv"
    write_record(path, synthetic_rig_record(truth, t, u))
    data = read_mapped_record(path, parse_column_map(RECORD_COLUMNS), rest_length=0.25,
                              atmospheric_pressure=1e5)
    start = dmsp10_vppm_rig(regulator={"dead_time_s": 0.04, "empty_dead_time_s": 0.06})
    result = fit_dynamic(RigScenario(rig=start), data, ("empty_dead_time",))
    fitted = result.parameters[0]
    assert fitted.value == pytest.approx(0.1, rel=0.1), fitted


def test_readings_a_sensor_clips_are_left_out_of_the_fit(steps, tmp_path):
    """A pressure transducer that reads 0.29 bar low and clips at 0 (so the start of each
    rise from empty is not observed): declared in the map (offset, observed_above), the fit
    of the pilot's time constants recovers them to 5 %, scored on the observed samples; read
    as if every reading were the pressure, the fit is biased further."""
    truth = dmsp10_vppm_rig()
    t, u = steps
    record = synthetic_rig_record(truth, t, u)
    record["pressure"] = np.maximum(record["pressure"] - 0.29, 0.0)
    path = write_record(tmp_path / "clipped.csv", record)
    honest = tmp_path / "map.toml"
    honest.write_text('[columns]\ncommand = { column = "voltage", unit = "V" }\n'
                      'stroke = { column = "stroke", unit = "mm" }\n'
                      'pressure = { column = "pressure", unit = "bar", reference = "gauge", '
                      'offset = -0.29, observed_above = 0.0 }\n'
                      'sample_period = { column = "dt", unit = "ms" }\n')
    data = read_mapped_record(path, load_column_map(honest), rest_length=0.25,
                              atmospheric_pressure=1e5)
    hidden = ~data.observed_of("pressure")
    assert hidden.any() and data.observed_of("stroke").all()
    start = truth.model_copy(update={"regulator": truth.regulator.model_copy(update={
        "fill_time_constant_s": 0.035, "exhaust_time_constant_s": 0.06})})
    fit = fit_dynamic(RigScenario(rig=start), data, ("tau_fill", "tau_exhaust"))
    values = {p.name: p.value for p in fit.parameters}
    assert values["tau_fill"] == pytest.approx(0.05, rel=0.05), values
    assert values["tau_exhaust"] == pytest.approx(0.09, rel=0.05), values
    assert fit.n_points == int((~hidden).sum()) + len(t)  # pressure's observed + every stroke
    naive = read_mapped_record(path, parse_column_map(RECORD_COLUMNS), rest_length=0.25,
                               atmospheric_pressure=1e5)
    biased = fit_dynamic(RigScenario(rig=start), naive, ("tau_fill", "tau_exhaust"))
    error = {p.name: abs(p.value / {"tau_fill": 0.05, "tau_exhaust": 0.09}[p.name] - 1.0)
             for p in biased.parameters}
    assert max(error.values()) > max(abs(values["tau_fill"] / 0.05 - 1.0),
                                     abs(values["tau_exhaust"] / 0.09 - 1.0))


def test_the_command_before_the_record_is_declared_in_the_column_map(tmp_path):
    """A record that starts with the set point at 5 V, the regulator having rested at 0 V
    before it (80 ms dead time): declared (command_before = 0.0), the truth replays the
    record's first rise; undeclared, the model takes the regulator to have sat at 5 V."""
    from pamsim.identify.experiments import experiment_for

    truth = dmsp10_vppm_rig()
    t = np.round(np.arange(0.0, 1.0, 0.01), 9)
    u = np.full(t.size, 5.0)
    path = write_record(tmp_path / "first.csv", synthetic_rig_record(truth, t, u))
    text = ('[columns]\ncommand = { column = "voltage", unit = "V" }\n'
            'stroke = { column = "stroke", unit = "mm" }\n'
            'pressure = { column = "pressure", unit = "bar", reference = "gauge" }\n'
            'sample_period = { column = "dt", unit = "ms" }\n')
    errors = {}
    for declared in (True, False):
        toml = tmp_path / f"map{declared}.toml"
        toml.write_text(text + ("command_before = 0.0\n" if declared else ""))
        mapping = load_column_map(toml)
        assert mapping.command_before == (0.0 if declared else None)
        data = read_mapped_record(path, mapping, rest_length=0.25, atmospheric_pressure=1e5)
        simulated = experiment_for(RigScenario(rig=truth), data).simulate(RigScenario(rig=truth))
        early = t < 0.3
        errors[declared] = float(np.max(np.abs(simulated["pressure"] - data["pressure"])[early]))
    assert errors[True] < 0.05e5 < errors[False]  # within the noise; off by bars
    toml.write_text('[columns]\ntime = { column = "t", unit = "s" }\n'
                    'stroke = { column = "s", unit = "mm" }\ncommand_before = 0.0\n')
    with pytest.raises(ValueError, match="command_before is given, but no command column"):
        load_column_map(toml)


def test_a_saturating_load_is_fitted(steps, tmp_path):
    """A load that rises over the first millimetres of stroke and levels off (60 N over
    4 mm on top of the truth's): fitted from 40 % off, recovered to 10 %."""
    truth = dmsp10_vppm_rig(saturating_force_N=60.0, saturation_stroke_mm=4.0)
    data = record_of(truth, steps, tmp_path / "saturating.csv")
    start = truth.model_copy(update={"saturating_force_N": 36.0, "saturation_stroke_mm": 5.6})
    result = fit_dynamic(RigScenario(rig=start), data, ("saturating_force", "saturation_stroke"))
    values = {p.name: p.value for p in result.parameters}
    assert values["saturating_force"] == pytest.approx(60.0, rel=0.1), values
    assert values["saturation_stroke"] == pytest.approx(4.0, rel=0.1), values


def test_the_shipped_record_with_every_feature_replays_its_truth(tmp_path):
    """examples/data/rig_dmsp10_vppm_features_synthetic.csv is what the example script
    writes; read through its column map (offset, clipping, command before), its truth
    replays it within its noise, and the rig without those features does not."""
    from pathlib import Path

    from pamsim.identify.experiments import experiment_for

    root = Path(__file__).resolve().parents[1] / "examples"
    features = dict(saturating_force_N=40.0, saturation_stroke_mm=4.0,
                    regulator={"rise_rate_bar_s": 6.0, "fall_rate_bar_s": 4.0,
                               "empty_dead_time_s": 0.1, "hysteresis_bar": 0.06,
                               "drift_time_s": 3.0})
    t, u = step_commands(6.0, seed=7)
    again = write_record(tmp_path / "features.csv", synthetic_rig_record(
        dmsp10_vppm_rig(**features), t, u, seed=3, pressure_offset_bar=-0.29,
        pressure_clipped_at_bar=0.0))
    shipped = root / "data" / "rig_dmsp10_vppm_features_synthetic.csv"
    strip = [line for line in again.read_text().splitlines() if not line.startswith("#")]
    assert strip == [line for line in shipped.read_text().splitlines()
                     if not line.startswith("#")]
    data = read_mapped_record(shipped, load_column_map(root / "rig" / "columns_features.toml"),
                              rest_length=0.25, atmospheric_pressure=1e5)
    assert (~data.observed_of("pressure")).sum() > 10  # the clipped readings
    errors = {}
    for name, rig in (("truth", dmsp10_vppm_rig(**features)), ("plain", dmsp10_vppm_rig())):
        simulated = experiment_for(RigScenario(rig=rig), data).simulate(RigScenario(rig=rig))
        seen = data.observed_of("pressure")
        errors[name] = max(
            100 * np.sqrt(np.mean((simulated[s] - data[s])[seen] ** 2)) / np.ptp(data[s][seen])
            for s in ("stroke", "pressure"))
    assert errors["truth"] < 1.0 < 3.0 < errors["plain"], errors


def test_several_starts_are_seeded_reported_and_keep_the_best(steps, tmp_path):
    """Three starts (the scenario's values and two drawn, seeded): the kept fit has the
    lowest cost of them, every start is in the JSON, and the same seed draws the same
    starts; one start is the single fit of before."""
    truth = dmsp10_vppm_rig()
    data = record_of(truth, steps, tmp_path / "starts.csv")
    start = RigScenario(rig=start_rig())
    names = ("tau_fill", "tau_exhaust", "dead_zone")
    many = fit_dynamic(start, data, names, fit_window=(0.0, 3.0), score_window=(3.0, 6.0),
                       n_starts=3, seed=4)
    report = many.to_json_dict()["starts"]
    assert len(report) == 3 and report[0]["kept"] and not any(r["kept"] for r in report[1:])
    assert report[0]["cost"] == min(r["cost"] for r in report)
    assert any(r["start"] == {p.name: p.start for p in many.parameters} for r in report)
    assert "score_nrmse_pct" in report[1]
    again = fit_dynamic(start, data, names, fit_window=(0.0, 3.0), score_window=(3.0, 6.0),
                        n_starts=3, seed=4).to_json_dict()["starts"]
    assert [r["start"] for r in again] == [r["start"] for r in report]
    one = fit_dynamic(start, data, names, fit_window=(0.0, 3.0), score_window=(3.0, 6.0))
    assert len(one.to_json_dict()["starts"]) == 1
    with pytest.raises(ValueError, match=r"n_starts = 0: give a whole number of starts in "
                                         r"\[1, 50\]"):
        fit_dynamic(start, data, names, n_starts=0)
