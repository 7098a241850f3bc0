"""PID tuning: it improves its objective, is deterministic, and writes valid outputs."""
import json

import pytest

from pamsim import cli
from pamsim.references import SineReference, TriangleReference
from pamsim.scenarios import Scenario, load_scenario
from pamsim.studies.tune import tune_pid

SHORT = Scenario(simulation={"duration_s": 2.0, "time_step_s": 1e-3, "method": "rk3"},
                 controller={"kp_per_rad": 3.0, "ki_per_rad_s": 0.5, "kd_s_per_rad": 0.05})
REFS = {"sine": SineReference(), "triangle": TriangleReference()}


def test_tuning_improves_the_objective_and_is_deterministic():
    a = tune_pid(SHORT, REFS, iterations=2, population=8, seed=3)
    b = tune_pid(SHORT, REFS, iterations=2, population=8, seed=3)
    assert a.tuned_gains == b.tuned_gains
    before = sum(a.default_nrmse.values()) / 2
    after = sum(a.tuned_nrmse.values()) / 2
    assert after <= before
    assert set(a.robustness_worst) == {"sine", "triangle"}


def test_tuning_from_poor_gains_improves_tracking_substantially():
    """From gains far too low, the search must find much better ones (not just keep the
    start, which seeds every population and so can never be worse)."""
    poor = SHORT.model_copy(update={"controller": SHORT.controller.model_copy(
        update={"kp_per_rad": 0.7, "ki_per_rad_s": 0.05, "kd_s_per_rad": 0.005})})
    result = tune_pid(poor, {"sine": SineReference()}, iterations=3, population=12, seed=1)
    assert result.tuned_nrmse["sine"] < 0.6 * result.default_nrmse["sine"]


def test_tuned_gains_stay_in_the_search_range():
    result = tune_pid(SHORT, REFS, iterations=2, population=8, span=2.0)
    for name, value in result.tuned_gains.items():
        start = result.default_gains[name]
        assert start / 2.0 * (1 - 1e-12) <= value <= start * 2.0 * (1 + 1e-12)


def test_bad_objective_is_refused():
    with pytest.raises(ValueError, match="objective"):
        tune_pid(SHORT, REFS, objective="median")


def test_cli_tune_writes_a_scenario_that_runs(tmp_path, capsys):
    from pamsim.scenarios import dump_scenario

    scenario = tmp_path / "s.toml"
    scenario.write_text(dump_scenario(SHORT))
    code = cli.main(["tune", str(scenario), "--references", "sine,scenario", "--iterations", "1",
                     "--population", "6", "--out", str(tmp_path / "out")])
    assert code == 0
    printed = capsys.readouterr().out
    assert "NRMSE %" in printed and "before" in printed and "gains after" in printed
    report = json.loads((tmp_path / "out" / "tune.json").read_text())
    tuned = load_scenario(tmp_path / "out" / "tuned.toml")
    assert tuned.controller.kp_per_rad == pytest.approx(report["tuned_gains"]["kp_per_rad"])
    assert cli.main(["tune", str(scenario), "--references", "zigzag"]) == 2
    assert "unknown reference 'zigzag'" in capsys.readouterr().err


def test_tuning_keeps_every_gain_within_its_allowed_range():
    """The sliding mode's switching gain may not exceed 2: a search from 1 with a span of
    10 (and the +-20 % check about its result) stays inside, rather than failing."""
    from pamsim.controllers.sliding_mode import SlidingModeParams
    from pamsim.params import SimulationParams
    from pamsim.references import SineReference
    from pamsim.scenarios import Scenario
    from pamsim.studies.tune import gain_range, tune_pid

    assert gain_range(SlidingModeParams(), "switching_gain") == (0.0, 2.0)
    scenario = Scenario(controller=SlidingModeParams(switching_gain=1.5),
                        simulation=SimulationParams(duration_s=0.5))
    result = tune_pid(scenario, {"sine": SineReference()}, iterations=2, population=6)
    assert 0.0 <= result.tuned_gains["switching_gain"] <= 2.0
    assert all(v is not None for v in result.robustness_worst.values())


# --------------------------------------------------------------------------- search bounds

# Gains far too low for the sine: with a narrow span the search ends on kp's upper bound.
POOR = SHORT.model_copy(update={"controller": SHORT.controller.model_copy(
    update={"kp_per_rad": 0.7, "ki_per_rad_s": 0.05, "kd_s_per_rad": 0.005})})
AT_EDGE = {"iterations": 6, "population": 12, "seed": 1, "span": 1.3}


@pytest.fixture(scope="module")
def at_edge():
    return tune_pid(POOR, {"sine": SineReference()}, **AT_EDGE)


def test_search_range_is_the_span_about_the_start_or_the_fields_range():
    from pamsim.controllers.pid import PIDParams
    from pamsim.controllers.sliding_mode import SlidingModeParams
    from pamsim.studies.tune import search_range

    pid = search_range(PIDParams(kp_per_rad=0.3, ki_per_rad_s=0.0, kd_s_per_rad=0.05), 3.0)
    assert pid["kp_per_rad"] == {"start": 0.3, "low": 0.1, "high": 0.9, "low_from": "span",
                                 "high_from": "span"}  # 0.9, not 0.3 * 3 = 0.8999999999999999
    assert (pid["ki_per_rad_s"]["start"], pid["ki_per_rad_s"]["high"]) == (1e-3, 3e-3)  # floor
    sliding = search_range(SlidingModeParams(switching_gain=1.5), 10.0)["switching_gain"]
    assert (sliding["low"], sliding["low_from"]) == (0.15, "span")
    assert (sliding["high"], sliding["high_from"]) == (2.0, "allowed range")  # le = 2


def test_at_bound_is_within_one_percent_of_a_bound_and_names_it():
    from pamsim.studies.tune import at_bound, bound_warning

    bounds = {"start": 1.5, "low": 0.15, "high": 2.0, "low_from": "span",
              "high_from": "allowed range"}
    assert at_bound(1.0, bounds) is None
    assert at_bound(2.0 * 0.989, bounds) is None  # 1.1 % below: inside
    assert at_bound(1.99, bounds) == {"side": "upper", "bound": 2.0, "from": "allowed range"}
    assert at_bound(0.1505, bounds) == {"side": "lower", "bound": 0.15, "from": "span"}
    text = bound_warning("switching_gain", 2.0, at_bound(2.0, bounds), bounds, 10.0)
    assert "upper end of its field's allowed range (2)" in text and "--span" not in text
    text = bound_warning("switching_gain", 0.15, at_bound(0.15, bounds), bounds, 10.0)
    assert "lower end of its search range (1.5 / span 10 = 0.15)" in text and "--span" in text


def test_a_gain_found_at_its_span_bound_is_that_bound_exactly_and_reported(at_edge):
    bound = 0.91  # 0.7 x 1.3, whose float product is 0.9099999999999999
    assert at_edge.tuned_gains["kp_per_rad"] == bound
    assert at_edge.at_bound == {"kp_per_rad": {"side": "upper", "bound": bound, "from": "span"}}
    assert any(line.startswith("kp_per_rad = 0.91 is at the upper end of its search range "
                               "(0.7 x span 1.3 = 0.91)") for line in at_edge.warnings)
    for name in ("ki_per_rad_s", "kd_s_per_rad"):  # the others inside their ranges
        low, high = at_edge.search_range[name]["low"], at_edge.search_range[name]["high"]
        assert low * 1.01 < at_edge.tuned_gains[name] < high / 1.01


def test_cli_span_reports_the_bound_on_stdout_and_in_tune_json(tmp_path, capsys, at_edge):
    from pamsim.scenarios import dump_scenario

    scenario = tmp_path / "poor.toml"
    scenario.write_text(dump_scenario(POOR))
    out = tmp_path / "out"
    assert cli.main(["tune", str(scenario), "--references", "sine", "--iterations", "6",
                     "--population", "12", "--seed", "1", "--span", "1.3",
                     "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "kp_per_rad is at the upper bound of its search range (0.91, from the span)" in printed
    assert "warning: kp_per_rad = 0.91 is at the upper end" in printed
    assert "0.9099999" not in printed
    text = (out / "tune.json").read_text()
    assert "0.9099999" not in text
    report = json.loads(text)
    assert report["span"] == 1.3 and report["tuned_gains"] == at_edge.tuned_gains
    assert report["at_bound"] == at_edge.at_bound
    assert report["warnings"] == list(at_edge.warnings)
    assert report["search_range"]["kp_per_rad"]["high"] == 0.91
    tuned = (out / "tuned.toml").read_text()
    assert load_scenario(out / "tuned.toml").controller.kp_per_rad == 0.91
    assert "at the upper bound of its search range (0.91, from the span)" in tuned


@pytest.mark.parametrize("span", ["1.0", "0.5", "-3", "5000", "nan", "inf"])
def test_cli_refuses_a_span_outside_its_range(tmp_path, capsys, span):
    from pamsim.scenarios import dump_scenario

    scenario = tmp_path / "s.toml"
    scenario.write_text(dump_scenario(SHORT))
    assert cli.main(["tune", str(scenario), "--references", "sine", "--span", span,
                     "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pamsim: --span must be a factor between 1.1 and 1000") and span in err
    assert "Traceback" not in err and not (tmp_path / "out" / "tune.json").exists()
    with pytest.raises(ValueError, match="span must be a factor between 1.1 and 1000"):
        tune_pid(SHORT, REFS, span=float(span))


# --------------------------------------------------------------------------- robustness


def robustness_case(before: float | None, after: float | None):
    from pamsim.studies.tune import TuneResult

    return TuneResult(objective="mean", references=("sine",), default_gains={}, tuned_gains={},
                      default_nrmse={"sine": 3.0}, tuned_nrmse={"sine": 2.0},
                      robustness_worst={"sine": after},
                      default_robustness_worst={"sine": before})


def test_a_worse_robustness_figure_after_tuning_is_a_warning_with_both_numbers():
    from pamsim.studies.tune import robustness_warnings

    (line,) = robustness_warnings(robustness_case(2.601, 3.072))
    assert line.startswith("sine: the worst NRMSE with each gain changed by +-20 % rose from "
                           "2.601 % (start gains) to 3.072 % (tuned gains)")
    assert robustness_warnings(robustness_case(2.601, 2.601)) == []
    assert robustness_warnings(robustness_case(3.072, 2.601)) == []
    (failed,) = robustness_warnings(robustness_case(2.601, None))
    assert "a run fails" in failed and "2.601 %" in failed
    assert robustness_warnings(robustness_case(None, None)) == []


def test_report_lines_end_with_the_warnings(at_edge):
    import dataclasses

    from pamsim.studies.tune import report_lines, robustness_warnings

    lines = report_lines(at_edge)
    assert at_edge.warnings
    assert lines[-len(at_edge.warnings):] == [f"warning: {w}" for w in at_edge.warnings]
    worse = robustness_case(2.601, 3.072)
    worse = dataclasses.replace(worse, warnings=tuple(robustness_warnings(worse)))
    assert "warning: sine: the worst NRMSE" in "\n".join(report_lines(worse))


# --------------------------------------------------------------------------- figure


def test_the_figure_labels_the_knee_angle_in_degrees_per_reference(at_edge):
    from pamsim.studies.tune import plot_tuning

    figure = plot_tuning(POOR, at_edge, {"sine": SineReference()})
    (ax,) = [a for a in figure.axes if a.lines]
    assert ax.get_ylabel() == "knee angle [deg]" and ax.get_xlabel() == "time [s]"
    assert ax.get_title(loc="left") == "sine reference"
    labels = [line.get_label() for line in ax.lines]
    assert labels[0] == "reference" and any(label.startswith("tuned gains") for label in labels)
