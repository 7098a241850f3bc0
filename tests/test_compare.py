"""``pamsim compare``: labels that name files, paths from the file, one reader, every run
checked before any, a failed batch that keeps the others, the reach warnings of ``run``,
the oscillation verdict of ``run``, the traces figure, and ``check`` on comparison files."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pamsim.io import inside, name_problem
from pamsim.scenarios import ConfigError
from pamsim.studies.compare import Run, load_compare, winners, write_compare

BASE = """
[controllers]
pid = { kind = "pid" }

[references]
sine = { kind = "sine" }
"""


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("label", ["../../../x", "/tmp/x", "a/b", "..", ".hidden", "a b",
                                   "", "x" * 65, "a\\b", "nul\x00"])
@pytest.mark.parametrize("table", ["controllers", "references", "cases"])
def test_a_label_that_is_no_safe_file_name_is_refused_naming_file_and_table(
        tmp_path, table, label):
    tables = {"controllers": '{ kind = "pid" }', "references": '{ kind = "sine" }',
              "cases": "{}"}
    text = ""
    for name, value in tables.items():
        text += f"[{name}]\nok = {value}\n"
        if name == table:
            text += f'"{_toml(label)}" = {value}\n'
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as error:
        load_compare(path)
    message = str(error.value)
    assert str(path) in message and f"{table}: the label" in message
    assert "cannot name a file" in message
    assert not any(tmp_path.parent.glob("x-*.toml"))


def _toml(text: str) -> str:
    return text.replace("\\", "\\\\").replace("\x00", "\\u0000")


def test_safe_names_pass():
    for label in ("pid", "sliding-mode", "case_1", "gait.1.2s", "kp+ki", "A9"):
        assert name_problem(label) is None, label


def test_two_pairs_that_name_the_same_winners_file_are_refused(tmp_path):
    path = _write(tmp_path, """
[controllers]
pid = { kind = "pid" }
[references]
c = { kind = "sine" }
b-c = { kind = "sine" }
[cases.a-b]
[cases.a]
""")
    with pytest.raises(ConfigError, match="same winners file 'a-b-c.toml'"):
        load_compare(path)


def test_a_nested_comparison_file_is_refused_without_a_traceback(tmp_path):
    path = _write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n" + BASE)
    with pytest.raises(ConfigError, match="nested"):
        load_compare(path)


def test_a_reference_table_resolves_from_the_comparison_file(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "steps.csv").write_text("time_s,angle_deg\n0,0\n1,10\n2,0\n", encoding="utf-8")
    path = _write(folder, BASE.replace('sine = { kind = "sine" }',
                                       'steps = { kind = "table", file = "steps.csv" }'))
    monkeypatch.chdir(tmp_path)  # not the file's folder
    (run,) = load_compare(path)
    assert Path(run.scenario.reference.file) == folder / "steps.csv"


def test_the_writer_refuses_a_path_outside_out(tmp_path):
    """Labels are checked at load; the writer checks again what it is handed."""
    run = load_compare(_write(tmp_path, BASE))[0]
    bad = Run(run.controller, "sine", "../../escape", run.scenario)
    row = {"controller": "pid", "reference": "sine", "disturbance": "../../escape",
           "rmse_deg": 1.0, "mae_deg": 2.0, "nrmse_pct": 3.0, "overshoot_deg": math.nan,
           "settling_s": math.nan, "valve_saturation_pct": 0.0, "air_use_NL": 0.1,
           "command_rms_rate": 0.0, "failed": ""}
    out = tmp_path / "deep" / "out"
    with pytest.raises(ValueError, match="not inside"):
        write_compare(out, [bad], [row], "t")
    assert not list(tmp_path.rglob("escape*"))


def test_inside_accepts_a_plain_name_and_refuses_escapes(tmp_path):
    assert inside(tmp_path, "winners", "a-b.toml") == tmp_path.resolve() / "winners" / "a-b.toml"
    for parts in (("..", "x"), ("/etc", "x"), ("winners", "..", "..", "x"), (".",)):
        with pytest.raises(ValueError):
            inside(tmp_path, *parts)
    (tmp_path / "link").symlink_to(tmp_path.parent)
    with pytest.raises(ValueError):
        inside(tmp_path, "link", "x")


# --------------------------------------------------------------------------- runs, winners, checks

STUDY = """
name = "study"
[controllers]
soft = { kind = "pid", kp_per_rad = 2.0, kd_s_per_rad = 0.05 }
hot = { kind = "pid", kp_per_rad = 73.0 }
[references]
steps = { kind = "table", file = "data/steps.csv" }
far = { kind = "sine", low_deg = -80.0, high_deg = 80.0 }
[cases.none]
simulation = { duration_s = 2.0 }
"""


def _cli(argv):
    import contextlib
    import io

    from pamsim.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A comparison with a user's table, run once by the library and once by the CLI."""
    from pamsim.studies.compare import run_compare

    folder = tmp_path_factory.mktemp("study")
    (folder / "data").mkdir()
    (folder / "data" / "steps.csv").write_text("time_s,angle_deg\n0,0\n0.2,15\n1.2,-10\n",
                                               encoding="utf-8")
    path = _write(folder, STUDY)
    runs = load_compare(path)
    rows = run_compare(runs, progress=False)
    out = folder / "out"
    files = write_compare(out, runs, rows, "study")
    cli_out = folder / "cli"
    code, printed, err = _cli(["compare", path, "--out", cli_out, "--quiet"])
    return {"folder": folder, "path": path, "runs": runs, "rows": rows, "out": out,
            "files": files, "cli": (code, printed, err, cli_out)}


def test_a_winner_that_uses_a_user_table_runs_from_any_folder(study, tmp_path, monkeypatch):
    import tomllib

    from pamsim.scenarios import load_scenario

    winner = study["out"] / "winners" / "none-steps.toml"
    written = tomllib.loads(winner.read_text(encoding="utf-8"))["reference"]["file"]
    assert not Path(written).is_absolute()  # relative to the winners folder
    assert (winner.parent / written).resolve() == (study["folder"] / "data" / "steps.csv")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    code, _, err = _cli(["run", winner, "--out", "run"])
    assert code == 0, err
    original = study["runs"][winners(study["runs"], study["rows"])[("steps", "none")]]
    times = np.linspace(0.0, 2.0, 2001)
    np.testing.assert_array_equal(load_scenario(winner).reference.sample(times),
                                  original.scenario.reference.sample(times))


def test_the_command_writes_every_file_and_prints_each_reach_warning_once(study):
    code, printed, err, out = study["cli"]
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.png",
                                                     "compare_traces.png", "winners"]
    from pamsim.checks.diagnostics import reference_warnings

    reach = [line for line in err.splitlines() if "the reference reaches" in line]
    far = next(r for r in study["runs"] if r.reference == "far")
    expected = reference_warnings(far.scenario)  # the words pamsim run prints: high, low
    assert len(expected) == 2 and len(reach) == 2  # once each, not once per controller
    for line, text in zip(reach, expected):
        assert line == f"pamsim: warning: references.far / cases.none: {text}"
    assert "reaches 80.0 deg" in reach[0] and "reaches -80.0 deg" in reach[1]
    assert "oscillates" in printed.splitlines()[1]  # the table's verdict column


def test_compare_flags_the_oscillation_run_flags(study):
    """Each row's verdict is pamsim run's on the same scenario (single-run engine)."""
    from pamsim.checks.diagnostics import loop_health

    for run, row in zip(study["runs"], study["rows"]):
        health = loop_health(run.scenario.run(), run.scenario.controller)
        assert row["oscillating"] is health.oscillating, (run.controller, run.reference)
        if health.oscillating:
            assert row["ripple_hz"] == pytest.approx(health.oscillation.frequency_hz, abs=0.5)
    verdicts = {(r["controller"], r["reference"]): r["oscillating"] for r in study["rows"]}
    assert verdicts == {("hot", "steps"): True, ("soft", "steps"): False, ("hot", "far"): False,
                        ("soft", "far"): False}  # beyond reach the valve saturates: no cycle
    text = (study["out"] / "compare.csv").read_text()
    assert text.splitlines()[0].endswith("oscillating,ripple_hz,ripple_deg,realtime_factor,failed")
    # one file format with the leg's: every knee row names its coordinate
    assert text.splitlines()[0].startswith("controller,reference,disturbance,coordinate,")
    assert {line.split(",")[3] for line in text.splitlines()[1:]} == {"knee"}


def test_the_traces_figure_overlays_every_controller_on_its_reference(study):
    from pamsim.studies.compare import plot_traces

    runs, rows = study["runs"], study["rows"]
    fig = plot_traces(runs, rows, "study")
    axes = [ax for ax in fig.axes if ax.get_ylabel() == "knee angle [deg]"]
    errors = [ax for ax in fig.axes if ax.get_ylabel() == "error [deg]"]
    assert len(axes) == len(errors) == 2  # one panel per reference x case
    assert "pamsim's defaults" in fig._suptitle.get_text()
    for ax, error_ax in zip(axes, errors):
        assert error_ax.get_xlabel() == "time [s]"
        reference = ax.get_title().split("reference: ")[1].split(",")[0]
        for line, run in zip(error_ax.get_lines(), [r for r in runs if r.reference == reference]):
            time, angle = rows[runs.index(run)]["trace"]
            np.testing.assert_allclose(line.get_ydata(),
                                       np.degrees(run.scenario.reference.sample(time)) - angle)
        lines = {line.get_label().split(" (")[0]: line for line in ax.get_lines()}
        assert set(lines) == {"reference", "soft", "hot"}
        for run, row in zip(runs, rows):
            if run.reference != reference:
                continue
            time, angle = row["trace"]
            np.testing.assert_array_equal(lines[run.controller].get_ydata(), angle)
            np.testing.assert_allclose(lines["reference"].get_ydata(),
                                       np.degrees(run.scenario.reference.sample(time)))
            assert np.degrees(run.scenario.reference.sample(time)).max() <= 80.0
            assert angle.size <= 4000 and time[-1] == pytest.approx(2.0, abs=2e-3)
    assert (study["out"] / "compare_traces.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_controller_that_does_not_fit_the_valve_is_refused_before_any_run(tmp_path):
    path = _write(tmp_path, BASE.replace('pid = { kind = "pid" }',
                                         'pid = { kind = "pid" }\nstiff = { kind = "stiffness" }'))
    with pytest.raises(ConfigError) as error:
        load_compare(path)
    message = str(error.value)
    assert "controllers.stiff / references.sine / cases.none" in message
    assert "3/3-pair" in message and "run 0" not in message
    assert message.startswith(f"invalid comparison file {path}")
    out = tmp_path / "out"
    code, _, err = _cli(["compare", path, "--out", out])
    assert code == 2 and "controllers.stiff / references.sine / cases.none" in err
    assert not out.exists()  # nothing run, nothing written
    code, _, err = _cli(["check", path])
    assert code == 2 and "controllers.stiff" in err


def test_a_batch_that_fails_keeps_the_others_and_names_its_runs(tmp_path, monkeypatch):
    import pamsim.run.batch
    from pamsim.studies.compare import run_compare

    path = _write(tmp_path, BASE + "[cases.short]\nsimulation = { duration_s = 1.0 }\n"
                                   "[cases.long]\nsimulation = { duration_s = 1.5 }\n")
    real = pamsim.run.batch.simulate_batch

    def fails_when_long(*args, **kwargs):
        if kwargs["duration"] == 1.5:
            raise ValueError("run 0: the valve cannot be packed")
        return real(*args, **kwargs)

    monkeypatch.setattr(pamsim.run.batch, "simulate_batch", fails_when_long)
    runs = load_compare(path)
    rows = run_compare(runs, progress=False)
    short, long = (next(r for r in rows if r["disturbance"] == case) for case in ("short", "long"))
    assert short["failed"] == "" and math.isfinite(short["rmse_deg"])
    assert "controllers.pid / references.sine / cases.long: the valve" in long["failed"]
    assert "run 0" not in long["failed"] and math.isnan(long["rmse_deg"])
    out = tmp_path / "out"
    code, _, err = _cli(["compare", path, "--out", out, "--quiet"])
    assert code == 3
    assert "1 of 2 runs failed" in err and "cases.long" in err
    text = (out / "compare.csv").read_text().splitlines()
    assert len(text) == 3 and any("cases.long" in line for line in text)
    assert sorted(p.name for p in (out / "winners").iterdir()) == ["short-sine.toml"]


def test_a_failed_run_gets_its_own_message():
    """The batch lists messages of its failed runs only, in order."""
    from pamsim.studies.compare import _run_message

    class Batch:
        failed = np.array([False, True, False, True])
        messages = ["run 1: failed at t = 0.1 s: A", "run 3: failed at t = 0.2 s: B"]

    assert _run_message(Batch, 1) == "failed at t = 0.1 s: A"
    assert _run_message(Batch, 3) == "failed at t = 0.2 s: B"


@pytest.mark.parametrize("name", ["paper", "robust"])
def test_check_validates_the_shipped_comparison_files(name):
    from pamsim.checks.files import check_file, file_kind

    path = Path(__file__).parent.parent / "examples" / "compare" / f"{name}.toml"
    assert file_kind(path) == "compare"
    report = check_file(path)
    assert f"valid comparison {name!r}" in report.summary
    assert f"`pamsim compare {path} --out DIR`" in report.summary
    code, printed, _ = _cli(["check", path])
    assert code == 0 and "pamsim compare" in printed


def test_run_and_compare_point_to_each_other(tmp_path):
    comparison = _write(tmp_path, BASE)
    code, _, err = _cli(["run", comparison, "--out", tmp_path / "a"])
    assert code == 2 and f"`pamsim compare {comparison} --out DIR`" in err
    scenario = _write(tmp_path, '[reference]\nkind = "sine"\n', "s.toml")
    code, _, err = _cli(["compare", scenario, "--out", tmp_path / "b"])
    assert code == 2 and f"`pamsim run {scenario} --out DIR`" in err


def test_a_base_scenario_resolves_from_the_comparison_file(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "base.toml").write_text("[plant.joint]\npayload_kg = 0.7\n", encoding="utf-8")
    path = _write(folder, 'scenario = "base.toml"\n' + BASE)
    monkeypatch.chdir(tmp_path)
    (run,) = load_compare(path)
    assert run.scenario.plant.joint.payload_kg == 0.7


def test_the_traces_figure_draws_at_most_its_panels_and_says_so():
    """Many references x cases: the first MAX_TRACE_PANELS pairs are drawn, and traces are
    kept only for them (compare.csv holds every run)."""
    from pamsim.scenarios import Scenario
    from pamsim.studies.compare import MAX_TRACE_PANELS, plot_traces, traced_pairs

    runs = [Run("pid", f"r{k}", "none", Scenario()) for k in range(MAX_TRACE_PANELS + 3)]
    pairs = traced_pairs(runs)
    assert pairs == [(f"r{k}", "none") for k in range(MAX_TRACE_PANELS)]
    rows = [{"nrmse_pct": 1.0, "failed": "", "trace": None} for _ in runs]
    fig = plot_traces(runs, rows, "many")
    assert len([ax for ax in fig.axes if ax.get_ylabel() == "knee angle [deg]"]) == \
        MAX_TRACE_PANELS
    assert f"the first {MAX_TRACE_PANELS} of {MAX_TRACE_PANELS + 3}" in fig._suptitle.get_text()
