"""Tests of the ``pamsim`` command line (:mod:`pamsim.cli`) and of atomic file output.

The subcommands are called through :func:`pamsim.cli.main` in-process (output
captured with ``capsys``); one test runs the installed console script. Exit codes:
0 success, 2 invalid input, 3 numerical failure. No default parameter value is
hard-coded: the scenarios here set what they depend on.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pamsim import __version__
from pamsim.cli import EXIT_INPUT, EXIT_NUMERICAL, main
from pamsim.io import atomic_write, atomic_write_text
from pamsim.run.result import UNITS, column_name
from pamsim.scenarios import load_scenario, parse_scenario

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
CONSOLE_SCRIPT = Path(sys.executable).with_name("pamsim")
PAPER_FILES = {"fig5_static_force.png", "validation_rig.png", "fig6_tracking.png",
               "fig7_gait.png", "table2.csv", "report.md", "params.toml"}

SHORT = """\
name = "short-sine"
[simulation]
duration_s = 0.5
[reference]
kind = "sine"
"""


def scenario_file(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def leftover_parts(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".part")]


def assert_clean_error(err: str, *needles: str) -> None:
    """One readable paragraph on stderr, prefixed by the program's name, no traceback."""
    assert err.startswith("pamsim: "), err
    assert "Traceback" not in err
    assert "\n\n" not in err.strip(), "the message should be a single paragraph"
    for needle in needles:
        assert needle in err, (needle, err)


@contextlib.contextmanager
def umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


# --------------------------------------------------------------------------- run


def test_run_writes_timeseries_metrics_and_figure(tmp_path, capsys):
    path = scenario_file(tmp_path, SHORT)
    out = tmp_path / "out"
    with umask(0o022):
        code = main(["run", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.err == ""
    assert "short-sine" in captured.out and "RMSE" in captured.out
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "metrics.json",
                                                     "timeseries.csv"]

    # timeseries.csv: one column per signal, named <signal>_<unit>
    with open(out / "timeseries.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    scenario = load_scenario(path)
    result = scenario.run()  # deterministic: the same run in-process
    assert header == [column_name(n, UNITS[n]) for n in result.names]
    for column in ("time_s", "theta_rad", "p_flexor_Pa", "command", "reference_rad",
                   "error_rad", "force_flexor_N", "mdot_flexor_kg_per_s"):
        assert column in header
    n = round(scenario.simulation.duration_s * scenario.controller.sample_rate_hz)
    assert data.shape == (n + 1, len(header))
    assert np.all(np.isfinite(data))
    col = {name: data[:, i] for i, name in enumerate(header)}
    for i, name in enumerate(result.names):
        np.testing.assert_allclose(data[:, i], result[name], rtol=1e-8, atol=1e-300,
                                   err_msg=name)
    assert col["time_s"][0] == 0.0
    assert col["time_s"][-1] == pytest.approx(scenario.simulation.duration_s)
    np.testing.assert_allclose(col["error_rad"], col["reference_rad"] - col["theta_rad"],
                               atol=1e-8)

    # metrics.json agrees with the time series it summarises
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("rmse_deg", "mae_deg", "nrmse_pct"):
        assert math.isfinite(metrics[key])
    error_deg = np.degrees(col["error_rad"])
    assert metrics["rmse_deg"] == pytest.approx(np.sqrt(np.mean(error_deg**2)), rel=1e-5,
                                                abs=1e-6)
    assert metrics["mae_deg"] == pytest.approx(np.max(np.abs(error_deg)), rel=1e-5, abs=1e-6)
    span = np.degrees(np.ptp(col["reference_rad"]))
    assert metrics["nrmse_pct"] == pytest.approx(100 * metrics["rmse_deg"] / span, rel=1e-5)
    assert metrics["scenario"] == "short-sine" and metrics["engine"] == "compiled"

    # figure.png is a PNG
    png = (out / "figure.png").read_bytes()
    assert len(png) > len(PNG_SIGNATURE) and png.startswith(PNG_SIGNATURE)

    assert leftover_parts(tmp_path) == []
    for file in out.iterdir():
        assert file.stat().st_mode & 0o044 == 0o044, file


def test_run_with_the_reference_engine(tmp_path, capsys):
    path = scenario_file(tmp_path, SHORT.replace("duration_s = 0.5", "duration_s = 0.05"))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--engine", "reference"])
    assert code == 0, capsys.readouterr().err
    assert json.loads((out / "metrics.json").read_text())["engine"] == "reference"


def test_run_overwrites_earlier_output(tmp_path, capsys):
    path = scenario_file(tmp_path, SHORT)
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("stale")
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert "rmse_deg" in json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("text, needles", [
    ("[plant.muscle]\nradius_mm = -1\n", ("plant.muscle.radius_mm", "mm", "[0.5, 100.0]")),
    ("[controller]\nsample_rate_hz = 0\n", ("controller.sample_rate_hz", "Hz")),
    ("[plant.joint]\nunknown_knob = 1\n", ("plant.joint.unknown_knob", "allowed keys")),
    ('[reference]\nkind = "spiral"\n', ("reference", "kind")),
    ("[simulation\nduration_s = 1\n", ("not valid TOML",)),
])
def test_run_bad_scenario_exits_2(tmp_path, capsys, text, needles):
    path = scenario_file(tmp_path, text)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == EXIT_INPUT == 2
    assert captured.out == ""
    assert_clean_error(captured.err, str(path), *needles)
    assert not out.exists(), "nothing is written for an invalid scenario"


def test_run_missing_scenario_exits_2(tmp_path, capsys):
    path = tmp_path / "no-such-scenario.toml"
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert code == 2
    assert_clean_error(captured.err, str(path), "cannot read")
    assert not (tmp_path / "out").exists()


def test_run_start_angle_the_muscles_cannot_hold_exits_2(tmp_path, capsys):
    # A big pulley turns 89 deg into a contraction change beyond any muscle's slack.
    text = SHORT + ("[plant.joint]\npulley_radius_mm = 100.0\ninitial_contraction = 0.15\n"
                    "[start]\nangle_deg = 89.0\n")
    path = scenario_file(tmp_path, text)
    parse_scenario(text)  # valid as a file: the failure is where the run starts
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert code == 2
    assert_clean_error(captured.err, "cannot start at rest at 89 deg")
    assert not (tmp_path / "out").exists()


# A valve about 50 times a real one's area, a stiff gain and explicit Euler at the
# control period: the pressures overshoot out of (0, supply] within a few steps.
UNSTABLE = """\
name = "unstable"
[simulation]
duration_s = 0.5
time_step_s = 1e-3
method = "euler"
[reference]
kind = "sine"
[plant.valve]
max_area_mm2 = 2000.0
[controller]
kp_per_rad = 50.0
sample_rate_hz = 1000.0
"""


def test_run_numerical_failure_exits_3_with_time_and_state(tmp_path, capsys):
    path = scenario_file(tmp_path, UNSTABLE)
    scenario = parse_scenario(UNSTABLE)
    assert scenario.simulation.method == "euler"
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == EXIT_NUMERICAL == 3
    assert_clean_error(captured.err, "simulation failed at t = ", "State:")
    when = float(re.search(r"t = ([0-9.eE+-]+) s", captured.err).group(1))
    assert 0.0 < when <= scenario.simulation.duration_s
    for state in ("theta = ", "omega = ", "p_flexor = ", "p_extensor = ", "air_in_flexor = ",
                  "air_in_extensor = "):
        assert state in captured.err
    assert re.search(r"theta = \S+ deg", captured.err)
    assert re.search(r"p_flexor = \S+ bar \(absolute\)", captured.err)
    assert not out.exists(), "a failed run writes nothing"


def test_bad_options_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "x.toml"])  # --out is required
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["defaults", "--reference", "spiral"])
    assert info.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"pamsim {__version__}"


# --------------------------------------------------------------------------- check, defaults


def test_check_valid_file(tmp_path, capsys):
    path = scenario_file(tmp_path, SHORT)
    assert main(["check", str(path)]) == 0
    captured = capsys.readouterr()
    assert "valid scenario 'short-sine'" in captured.out and "sine reference" in captured.out
    assert captured.err == ""


def test_check_invalid_file(tmp_path, capsys):
    path = scenario_file(tmp_path, "[simulation]\nduration_s = 0\n")
    assert main(["check", str(path)]) == 2
    assert_clean_error(capsys.readouterr().err, "simulation.duration_s")


def test_check_missing_file(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert_clean_error(capsys.readouterr().err, "nope.toml")


@pytest.mark.parametrize("reference", ["square", "triangle", "sine", "gait"])
def test_defaults_prints_a_valid_scenario(capsys, reference):
    assert main(["defaults", "--reference", reference]) == 0
    text = capsys.readouterr().out
    scenario = parse_scenario(text)
    assert scenario.reference.kind == reference


def test_defaults_default_reference_is_sine(capsys):
    assert main(["defaults"]) == 0
    assert parse_scenario(capsys.readouterr().out).reference.kind == "sine"


def test_console_script_help():
    assert CONSOLE_SCRIPT.is_file(), f"console script not installed at {CONSOLE_SCRIPT}"
    done = subprocess.run([str(CONSOLE_SCRIPT), "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: pamsim")
    for command in ("run", "paper", "check", "defaults"):
        assert command in done.stdout
    assert done.stderr == ""


# --------------------------------------------------------------------------- paper


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "results"
    stdout, stderr = io.StringIO(), io.StringIO()
    with umask(0o022), contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["paper", "--out", str(out)])
    return code, out, stdout.getvalue(), stderr.getvalue()


def test_paper_exits_0(paper_run):
    code, out, stdout, stderr = paper_run
    assert code == 0, stderr
    assert "Traceback" not in stderr
    for name in ("square", "triangle", "sine", "gait"):
        assert re.search(rf"^{name}\s", stdout, re.MULTILINE), stdout
    assert f"wrote {len(PAPER_FILES)} files" in stdout


def test_paper_writes_exactly_its_files(paper_run):
    _, out, _, _ = paper_run
    assert {p.name for p in out.iterdir()} == PAPER_FILES
    assert leftover_parts(out.parent) == []


def test_paper_files_are_readable_by_others(paper_run):
    _, out, _, _ = paper_run
    for name in PAPER_FILES:
        mode = stat.S_IMODE((out / name).stat().st_mode)
        assert mode & 0o044 == 0o044, f"{name}: mode {mode:o}"


def test_paper_images_are_png(paper_run):
    _, out, _, _ = paper_run
    for name in PAPER_FILES:
        if name.endswith(".png"):
            data = (out / name).read_bytes()
            assert data.startswith(PNG_SIGNATURE) and len(data) > 1000, name


def _table2(out: Path) -> list[list[str]]:
    with open(out / "table2.csv", newline="") as handle:
        return list(csv.reader(handle))


def test_paper_table2(paper_run):
    _, out, _, _ = paper_run
    rows = _table2(out)
    assert rows[0] == ["trajectory", "rmse_deg", "mae_deg", "nrmse_pct"]
    assert [r[0] for r in rows[1:]] == ["square", "triangle", "sine", "gait"]
    for row in rows[1:]:
        rmse, mae, nrmse = map(float, row[1:])
        assert all(math.isfinite(v) and v >= 0 for v in (rmse, mae, nrmse)), row
        assert mae >= rmse, row
    # the spans the paper's RMSE / NRMSE fix (60, 30, 60, 56 deg), and NRMSE = 100 RMSE / span
    from pamsim.studies.paper import PAPER_TABLE_II, paper_scenarios

    spans = {"square": 60.0, "triangle": 30.0, "sine": 60.0, "gait": 56.0}
    for name, (paper_rmse, _, paper_nrmse) in PAPER_TABLE_II.items():
        assert 100.0 * paper_rmse / paper_nrmse == pytest.approx(spans[name], rel=0.005)
    scenarios = paper_scenarios()
    for row in rows[1:]:
        name, (rmse, mae, nrmse) = row[0], map(float, row[1:])
        reference = scenarios[name].reference.sample(np.arange(10001) * 1e-3)
        span = math.degrees(np.ptp(reference))
        assert span == pytest.approx(spans[name], abs=0.6), name
        assert nrmse == pytest.approx(100.0 * rmse / span, abs=2e-4), name
        # the independent solve_ivp reference path gives the same row
        metrics = scenarios[name].run(engine="reference").metrics()
        assert metrics.rmse_deg == pytest.approx(rmse, abs=0.01), name
        assert metrics.nrmse_pct == pytest.approx(nrmse, abs=0.02), name


def test_paper_report_shows_the_table_and_figures(paper_run):
    _, out, _, _ = paper_run
    report = (out / "report.md").read_text()
    for row in _table2(out)[1:]:
        name, rmse = row[0], float(row[1])
        assert f"| {name} | {rmse:.3f} |" in report
    for name in PAPER_FILES:
        if name.endswith(".png"):
            assert f"({name})" in report, name


def test_paper_params_toml_is_accepted_by_run_and_reproduces_the_sine_row(paper_run, tmp_path,
                                                                          capsys):
    _, out, _, _ = paper_run
    params = out / "params.toml"
    assert main(["check", str(params)]) == 0
    run_out = tmp_path / "rerun"
    code = main(["run", str(params), "--out", str(run_out)])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((run_out / "metrics.json").read_text())
    sine = next(r for r in _table2(out) if r[0] == "sine")
    for key, value in zip(("rmse_deg", "mae_deg", "nrmse_pct"), sine[1:]):
        assert metrics[key] == pytest.approx(float(value), abs=1e-4), key
    # derived values are comments, not frozen settings: an edit of the mass reaches the inertia
    text = params.read_text(encoding="utf-8")
    for key in ("inertia_kgm2", "angle_deg", "mean_gauge_pressure_bar"):
        assert re.search(rf"^# {key} = ", text, re.M) and not re.search(rf"^{key} =", text, re.M)
    heavier = tmp_path / "heavier.toml"
    heavier.write_text(re.sub(r"^shank_mass_kg = [0-9.]+", "shank_mass_kg = 3.0", text,
                              flags=re.M), encoding="utf-8")
    joint = load_scenario(heavier).plant.joint
    assert joint.inertia == pytest.approx(3.0 * joint.shank_length_m ** 2 / 3.0, rel=1e-12)


# --------------------------------------------------------------------------- atomic writes


class WriterFailed(Exception):
    pass


def _failing_writer(tmp: Path) -> None:
    tmp.write_text("half a file")
    raise WriterFailed("disk on fire")


def test_atomic_write_failure_leaves_no_file(tmp_path):
    target = tmp_path / "sub" / "data.csv"
    with pytest.raises(WriterFailed):
        atomic_write(target, _failing_writer)
    assert not target.exists()
    assert list(target.parent.iterdir()) == []


def test_atomic_write_failure_keeps_the_old_file(tmp_path):
    target = tmp_path / "data.csv"
    target.write_text("old content")
    before = target.stat()
    with pytest.raises(WriterFailed):
        atomic_write(target, _failing_writer)
    assert target.read_text() == "old content"
    assert target.stat().st_mtime_ns == before.st_mtime_ns
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_write_interrupt_leaves_no_temp_file(tmp_path):
    def interrupted(tmp: Path) -> None:
        tmp.write_text("partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "x.txt", interrupted)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_replaces_and_gives_the_usual_mode(tmp_path):
    target = tmp_path / "data.txt"
    target.write_text("old")
    with umask(0o022):
        assert atomic_write_text(target, "new \u00b0\n") == target
    assert target.read_text(encoding="utf-8") == "new \u00b0\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert list(tmp_path.iterdir()) == [target]


def test_atomic_write_writer_sees_a_temporary_name_in_the_same_folder(tmp_path):
    seen = []

    def writer(tmp: Path) -> None:
        seen.append(tmp)
        assert not (tmp_path / "final.bin").exists()
        tmp.write_bytes(b"\x00\x01")

    atomic_write(tmp_path / "final.bin", writer)
    (tmp,) = seen
    assert tmp.parent == tmp_path and tmp.name.endswith(".part") and tmp != tmp_path / "final.bin"
    assert not tmp.exists()
    assert (tmp_path / "final.bin").read_bytes() == b"\x00\x01"


def test_run_takes_every_controller_a_scenario_can_name(tmp_path, capsys):
    """``pamsim run`` writes its files for each kind (the loop-health check reads the
    output limits a kind has, or the valve's [-1, 1])."""
    from pamsim.controllers import controllers_for

    for kind in controllers_for("knee"):
        layout = '[plant.valve]\nlayout = "3/3-pair"\n' if kind == "stiffness" else ""
        path = tmp_path / f"{kind}.toml"
        path.write_text(f'[controller]\nkind = "{kind}"\n{layout}[simulation]\n'
                        'duration_s = 0.5\n')
        out = tmp_path / kind
        assert main(["run", str(path), "--out", str(out)]) == 0, kind
        written = json.loads((out / "metrics.json").read_text())
        assert 0.0 <= written["saturation_share"] <= 1.0, kind
