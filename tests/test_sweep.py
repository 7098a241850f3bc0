"""Tests of parameter sweeps (:mod:`pamsim.studies.sweep`, ``pamsim sweep``).

Run tables are checked against their definition (counts, order, bounds, determinism),
results against the same scenarios built independently from TOML and run one by one
with :meth:`Scenario.run`, resuming against interruptions (a truncated last row, a run
limit, an interrupt in the middle), and the Dask path against the local one on an
in-process ``distributed.LocalCluster``. Scenarios are 0.5 s long to keep this fast.
"""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import pamsim.studies.sweep.run as sweep_module
from pamsim.cli import EXIT_INPUT, main
from pamsim.params import PneumaticParams
from pamsim.scenarios import parse_scenario
from pamsim.studies.sweep import (
    FIGURE_FILE,
    RESULTS_FILE,
    SPEC_FILE,
    SUMMARY_FILE,
    SweepConfigError,
    load_sweep,
    parse_sweep,
    run_sweep,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SCENARIO = """\
name = "short-sine"
[simulation]
duration_s = 0.5
[reference]
kind = "sine"
low_deg = -20.0
high_deg = 20.0
period_s = 1.0
"""
# The same scenario inline in a sweep file (after the sweep's own top-level keys).
INLINE = """
[scenario]
name = "short-sine"
simulation.duration_s = 0.5
reference.kind = "sine"
reference.low_deg = -20.0
reference.high_deg = 20.0
reference.period_s = 1.0
"""
GRID = """\
name = "grid"
kind = "grid"
""" + INLINE + """
[[parameters]]
name = "plant.valve.max_area_mm2"
values = [20.0, 41.5, 80.0]
[[parameters]]
name = "controller.kp_per_rad"
low = 4.0
high = 10.0
count = 4
"""


def write(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def read_rows(out: Path) -> list[dict]:
    with open(out / RESULTS_FILE, newline="", encoding="utf-8") as file:
        return list(csv.DictReader(file))


def by_run(rows: list[dict]) -> dict[int, dict]:
    return {int(row["run"]): row for row in rows}


def random_sweep(samples: int, seed: int = 3, extra: str = "") -> str:
    return f"""\
kind = "random"
samples = {samples}
seed = {seed}
{INLINE}
[[parameters]]
name = "plant.muscle.viscous_friction_Ns"
low = 100.0
high = 600.0
[[parameters]]
name = "plant.valve.max_area_mm2"
low = 10.0
high = 160.0
scale = "log"
{extra}"""


MONTE_CARLO = """\
kind = "monte-carlo"
samples = 400
seed = 7
""" + INLINE + """
[monte_carlo]
all_plant_parameters = true
relative = 0.1
exclude = ["plant.joint.gravity_m_s2"]
[[parameters]]
name = "controller.kd_s_per_rad"
relative = 0.2
distribution = "normal"
"""


# --------------------------------------------------------------------------- run tables


def test_grid_is_every_combination_with_the_last_parameter_fastest():
    sweep = parse_sweep(GRID)
    assert sweep.n_runs == 12
    assert sweep.names == ["plant.valve.max_area_mm2", "controller.kp_per_rad"]
    areas, gains = sweep.columns["plant.valve.max_area_mm2"], sweep.columns["controller.kp_per_rad"]
    np.testing.assert_array_equal(areas, np.repeat([20.0, 41.5, 80.0], 4))
    np.testing.assert_allclose(gains, np.tile([4.0, 6.0, 8.0, 10.0], 3), rtol=1e-15)
    scenario = sweep.scenario(7)
    assert scenario.plant.valve.max_area_mm2 == 41.5
    assert scenario.controller.kp_per_rad == pytest.approx(10.0, rel=1e-15)
    assert scenario.simulation.duration_s == 0.5  # the rest is the base scenario's
    log = parse_sweep(GRID.replace("count = 4", "count = 3\nscale = \"log\"").replace(
        "low = 4.0", "low = 1.0").replace("high = 10.0", "high = 100.0"))
    np.testing.assert_allclose(np.unique(log.columns["controller.kp_per_rad"]), [1.0, 10.0, 100.0])


def test_random_runs_are_deterministic_within_bounds_and_per_parameter():
    a, b = parse_sweep(random_sweep(60)), parse_sweep(random_sweep(60))
    assert a.n_runs == 60
    for name in a.names:
        np.testing.assert_array_equal(a.columns[name], b.columns[name])
    friction = a.columns["plant.muscle.viscous_friction_Ns"]
    area = a.columns["plant.valve.max_area_mm2"]
    assert friction.min() >= 100.0 and friction.max() < 600.0
    assert area.min() >= 10.0 and area.max() <= 160.0
    assert np.mean(area < 40.0) == pytest.approx(0.5, abs=0.2)  # log-uniform: median 40
    assert a.definition_hash == b.definition_hash and a.runs_hash == b.runs_hash
    other_seed = parse_sweep(random_sweep(60, seed=4))
    assert not np.array_equal(other_seed.columns["plant.valve.max_area_mm2"], area)
    assert other_seed.definition_hash != a.definition_hash
    # Each parameter draws from its own stream: more samples keep the first runs, and a
    # parameter added to the sweep leaves the others' values alone.
    longer = parse_sweep(random_sweep(90, extra='[[parameters]]\nname = "controller.kp_per_rad"'
                                                '\nvalues = [5.0, 7.0, 9.0]\n'))
    for name in a.names:
        np.testing.assert_array_equal(longer.columns[name][:60], a.columns[name])
    assert set(longer.columns["controller.kp_per_rad"]) == {5.0, 7.0, 9.0}


def test_monte_carlo_perturbs_every_plant_number_within_its_relative_band_and_bounds():
    sweep = parse_sweep(MONTE_CARLO)
    base = sweep.base
    assert sweep.n_runs == 400
    assert sweep.names[0] == "controller.kd_s_per_rad"  # explicit entries first
    plant_names = set(sweep.names[1:])
    assert "plant.muscle.viscous_friction_Ns" in plant_names
    assert "plant.pneumatics.supply_pressure_bar_abs" in plant_names
    assert "plant.joint.gravity_m_s2" not in plant_names  # excluded
    assert "plant.joint.inertia_kgm2" not in plant_names  # empty (derived) in the scenario
    assert all(name.startswith("plant.") for name in plant_names)
    for p in sweep.parameters[1:]:
        section, field = p.name.split(".")[1:]
        nominal = getattr(getattr(base.plant, section), field)
        assert p.nominal == nominal
        values = sweep.columns[p.name]
        assert values.min() >= nominal * 0.9 - 1e-12 and values.max() <= nominal * 1.1 + 1e-12
    # Draws outside a field's range are clipped onto it, and counted.
    assert PneumaticParams.model_fields["polytropic_index"].metadata[0].ge == 1.0
    index = sweep.columns["plant.pneumatics.polytropic_index"]
    clipped = next(p.clipped for p in sweep.parameters if p.name.endswith("polytropic_index"))
    assert index.min() == 1.0 and clipped == np.count_nonzero(index == 1.0) > 100
    laminar = sweep.columns["plant.pneumatics.laminar_ratio"]
    assert laminar.max() < 1.0  # an open bound (lt 1.0) stays open
    # Normal: the relative spread is the standard deviation.
    kd = sweep.columns["controller.kd_s_per_rad"]
    assert np.std(kd) == pytest.approx(0.2 * base.controller.kd_s_per_rad, rel=0.15)
    assert np.mean(kd) == pytest.approx(base.controller.kd_s_per_rad, rel=0.05)
    assert parse_sweep(MONTE_CARLO).runs_hash == sweep.runs_hash


def test_combinations_a_field_alone_cannot_check_are_invalid_runs_not_a_crash(tmp_path):
    text = """kind = "grid"\n""" + INLINE + """
[[parameters]]
name = "reference.low_deg"
values = [-10.0, 30.0]
"""
    out = tmp_path / "out"
    summary = run_sweep(parse_sweep(text), out)
    rows = by_run(read_rows(out))
    assert rows[0]["failed"] == "False" and float(rows[0]["nrmse_pct"]) > 0
    assert rows[1]["failed"] == "True" and rows[1]["nrmse_pct"] == ""
    assert rows[1]["message"].startswith("invalid scenario: ")
    assert "high_deg" in rows[1]["message"]
    assert summary.failed == summary.invalid == 1 and summary.best["run"] == 0


# --------------------------------------------------------------------------- results


def test_results_equal_the_same_scenarios_run_one_by_one(tmp_path):
    sweep = parse_sweep(GRID)
    out = tmp_path / "out"
    summary = run_sweep(sweep, out, chunk_size=5)
    rows = read_rows(out)
    assert [r["run"] for r in rows] != [] and sorted(int(r["run"]) for r in rows) == list(range(12))
    assert list(rows[0]) == ["run", "plant.valve.max_area_mm2", "controller.kp_per_rad",
                             "rmse_deg", "mae_deg", "nrmse_pct", "air_use_NL",
                             "valve_saturation_pct", "oscillating", "failed", "message"]
    # 0.5 s runs: air and saturation counted, the oscillation not judged (second half < 0.5 s)
    assert all(float(r["air_use_NL"]) > 0.0 and r["oscillating"] == "" for r in rows)
    rows = by_run(rows)
    for run in (0, 7, 11):
        overrides = sweep.overrides(run)
        area, kp = overrides["plant.valve.max_area_mm2"], overrides["controller.kp_per_rad"]
        row = rows[run]
        assert float(row["plant.valve.max_area_mm2"]) == area
        assert float(row["controller.kp_per_rad"]) == kp
        scenario = parse_scenario(SCENARIO + f"[plant.valve]\nmax_area_mm2 = {area!r}\n"
                                             f"[controller]\nkp_per_rad = {kp!r}\n")
        metrics = scenario.run().metrics()
        assert row["failed"] == "False" and row["message"] == ""
        assert [float(row[k]) for k in ("rmse_deg", "mae_deg", "nrmse_pct")] == pytest.approx(
            [metrics.rmse_deg, metrics.mae_deg, metrics.nrmse_pct], rel=1e-9)
    best = min(rows.values(), key=lambda r: float(r["nrmse_pct"]))
    assert summary.best["run"] == int(best["run"]) and summary.complete
    assert summary.done == 12 and summary.skipped == 0 and summary.failed == 0
    written = json.loads((out / SUMMARY_FILE).read_text())
    assert written["best"]["run"] == summary.best["run"] and written["complete"] is True
    assert (out / FIGURE_FILE).read_bytes().startswith(PNG_SIGNATURE)
    spec = json.loads((out / SPEC_FILE).read_text())
    assert spec["definition_hash"] == sweep.definition_hash and spec["runs"] == 12


# Long enough (1.2 s) for the oscillation verdict; kp 4 tracks, 10 and 20 ring (20 also
# drives the valve to its limits).
RINGING = """\
name = "ringing"
kind = "grid"
[scenario]
simulation.duration_s = 1.2
reference.kind = "sine"
reference.low_deg = -20.0
reference.high_deg = 20.0
reference.period_s = 1.0
[[parameters]]
name = "controller.kp_per_rad"
values = [4.0, 10.0, 20.0]
"""


def test_air_saturation_and_oscillation_equal_compare_and_run_for_the_same_runs(tmp_path):
    from pamsim.checks.diagnostics import loop_health
    from pamsim.studies.compare import Run, run_compare

    sweep = parse_sweep(RINGING)
    out = tmp_path / "out"
    summary = run_sweep(sweep, out, chunk_size=2, figure=False)
    rows = by_run(read_rows(out))
    runs = [Run("pid", "sine", f"kp{i}", sweep.scenario(i)) for i in range(sweep.n_runs)]
    compared = run_compare(runs, progress=False)
    for i, row in rows.items():
        assert row["failed"] == "False"
        assert float(row["air_use_NL"]) == pytest.approx(compared[i]["air_use_NL"], rel=1e-12)
        assert float(row["valve_saturation_pct"]) == pytest.approx(
            compared[i]["valve_saturation_pct"], rel=1e-12, abs=1e-12)
        scenario = sweep.scenario(i)
        health = loop_health(scenario.run(), scenario.controller)  # as pamsim run flags it
        assert health.oscillation.judged
        assert row["oscillating"] == str(health.oscillating)
        if "oscillating" in compared[i]:  # compare's own column, where it has one
            assert row["oscillating"] == str(bool(compared[i]["oscillating"]))
    assert [rows[i]["oscillating"] for i in range(3)] == ["False", "True", "True"]
    saturation = [float(rows[i]["valve_saturation_pct"]) for i in range(3)]
    assert saturation[0] == 0.0 and saturation[2] > 50.0  # kp 20 bangs the valve
    air = [float(rows[i]["air_use_NL"]) for i in range(3)]
    assert air[0] < air[1] < air[2]  # a ringing loop blows air through the valve
    assert summary.oscillating == 2 and "2 oscillating" in summary.line()
    written = json.loads((out / SUMMARY_FILE).read_text())
    assert written["oscillating"] == 2 and written["best"]["oscillating"] is False
    assert written["best"]["air_use_NL"] == pytest.approx(air[written["best"]["run"]], rel=1e-15)


def test_a_chunk_too_large_for_its_trajectories_runs_in_parts(tmp_path, monkeypatch):
    import pamsim.run.batch

    sweep = parse_sweep(GRID)
    whole = tmp_path / "whole"
    run_sweep(sweep, whole, chunk_size=6, figure=False)
    real, sizes = pamsim.run.batch.simulate_batch, []

    def counted(plants, *args, **kwargs):
        sizes.append(len(plants))
        return real(plants, *args, **kwargs)

    monkeypatch.setattr(pamsim.run.batch, "simulate_batch", counted)
    monkeypatch.setattr(sweep_module, "MAX_TRAJECTORY_ROWS", 1100)  # 0.5 s: 501 instants a run
    parts = tmp_path / "parts"
    run_sweep(sweep, parts, chunk_size=6, figure=False)
    assert sizes == [1, 2, 1, 2, 1, 2, 1, 2]  # 6 -> 3 + 3 -> (1 + 2) + (1 + 2), twice
    a, b = by_run(read_rows(whole)), by_run(read_rows(parts))
    assert sorted(b) == list(range(12))
    for run, row in a.items():
        for key in ("rmse_deg", "air_use_NL", "valve_saturation_pct"):
            assert float(b[run][key]) == pytest.approx(float(row[key]), rel=1e-12, abs=1e-12)


def test_a_results_file_of_an_earlier_pamsim_is_refused_with_what_changed(tmp_path, capsys):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--max-runs", "0", "--quiet"]) == 0
    old = ("run,plant.valve.max_area_mm2,controller.kp_per_rad,rmse_deg,mae_deg,nrmse_pct,"
           "failed,message\n0,20.0,4.0,3.4,5.5,16.9,False,\n")
    (out / RESULTS_FILE).write_text(old)
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "written by an earlier pamsim, without the columns air_use_NL" in err
    assert "use another --out folder" in err and "Traceback" not in err
    assert (out / RESULTS_FILE).read_text() == old


# --------------------------------------------------------------------------- progress


def test_progress_is_plain_lines_when_stderr_is_not_a_terminal(tmp_path, capsys):
    """Under pytest stderr is captured, not a terminal: the lines a log or CI shows."""
    import re

    path = write(tmp_path, GRID)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--chunk-size", "3"]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == "sweep grid: 0/12 runs (0 %), 12 to run"
    pattern = re.compile(r"sweep grid: (\d+)/12 runs \((\d+) %\), 0 failed, [\d.]+ s so far"
                         r"(, about [\d.]+ s left)?$")
    matches = [pattern.match(line) for line in lines[1:]]
    assert all(matches), lines
    done = [int(m.group(1)) for m in matches]
    assert done == [3, 6, 9, 12]  # chunks of 3 each cross a tenth of 12 runs
    assert [int(m.group(2)) for m in matches] == [25, 50, 75, 100]
    assert all(m.group(3) for m in matches[:-1]) and matches[-1].group(3) is None
    # --quiet: nothing; a rerun with nothing left: nothing either
    assert main(["sweep", str(path), "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 0
    assert capsys.readouterr().err == ""


def test_progress_lines_every_tenth_or_interval_with_the_time_left():
    import io

    from pamsim.studies.sweep.run import ProgressLines

    now = [100.0]
    stream = io.StringIO()
    lines = ProgressLines("mc", 200, 20, 180, stream=stream, interval_s=30.0,
                          clock=lambda: now[0])
    for t, n in ((10.0, 1), (20.0, 1), (35.0, 1), (40.0, 17), (50.0, 1)):
        now[0] = 100.0 + t
        lines.update(n)
    lines.set_postfix(failed=2)
    now[0] = 160.0
    lines.close()
    assert stream.getvalue().splitlines() == [
        "sweep mc: 20/200 runs (10 %), 180 to run",
        # 30 s passed (no tenth crossed): 35 s for 3 runs, 177 left -> 2065 s
        "sweep mc: 23/200 runs (12 %), 0 failed, 35 s so far, about 34 min 25 s left",
        # the second tenth (40 of 200), 5 s later: 40 s for 20 runs, 160 left -> 320 s
        "sweep mc: 40/200 runs (20 %), 0 failed, 40 s so far, about 5 min 20 s left",
        # 41 runs at 50 s: neither; the end: 60 s for 21 runs, 159 left -> 454 s
        "sweep mc: 41/200 runs (20 %), 2 failed, 1 min 00 s so far, about 7 min 34 s left",
    ]


def test_progress_is_a_bar_on_a_terminal(monkeypatch):
    from tqdm import tqdm

    from pamsim.studies.sweep.run import ProgressLines, _progress_bar

    sweep = parse_sweep(GRID)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    bar = _progress_bar(sweep, 0, 12, True)
    assert isinstance(bar, tqdm)
    bar.close()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert isinstance(_progress_bar(sweep, 0, 12, True), ProgressLines)
    assert _progress_bar(sweep, 0, 12, False) is None


@pytest.mark.slow
def test_progress_lines_of_a_sweep_in_a_process_whose_stderr_is_a_pipe(tmp_path):
    import subprocess

    path = write(tmp_path, GRID)
    done = subprocess.run([sys.executable, "-m", "pamsim.cli", "sweep", str(path), "--out",
                           str(tmp_path / "out"), "--chunk-size", "6"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("sweep grid: ")]
    assert lines[0] == "sweep grid: 0/12 runs (0 %), 12 to run"
    assert lines[-1].startswith("sweep grid: 12/12 runs (100 %), 0 failed, ")
    assert "\r" not in done.stderr  # no bar redrawn in place
    assert "12 done" in done.stdout


# --------------------------------------------------------------------------- resuming


def test_resume_after_a_truncated_append_keeps_earlier_rows_and_runs_the_rest(tmp_path):
    sweep = parse_sweep(GRID)
    full, out = tmp_path / "full", tmp_path / "out"
    run_sweep(sweep, full, chunk_size=4)
    lines = (full / RESULTS_FILE).read_bytes().splitlines(keepends=True)
    keep = 1 + 5  # the header and five rows; then an append cut in the middle of a row
    prefix = b"".join(lines[:keep])
    out.mkdir()
    (out / SPEC_FILE).write_bytes((full / SPEC_FILE).read_bytes())
    (out / RESULTS_FILE).write_bytes(prefix + lines[keep][:17])
    summary = run_sweep(sweep, out, chunk_size=4)
    data = (out / RESULTS_FILE).read_bytes()
    assert data.startswith(prefix)  # earlier rows untouched
    runs = [int(r["run"]) for r in read_rows(out)]
    assert sorted(runs) == list(range(12))  # every run exactly once
    assert summary.skipped == 5 and summary.done == 7 and summary.dropped_bytes == 17
    assert by_run(read_rows(out)) == by_run(read_rows(full))
    again = run_sweep(sweep, out)  # nothing left to do
    assert again.done == 0 and again.skipped == 12 and (out / RESULTS_FILE).read_bytes() == data
    # Interrupted while writing the header: started afresh.
    (out / RESULTS_FILE).write_bytes(lines[0][:10])
    assert run_sweep(sweep, out).done == 12
    assert by_run(read_rows(out)) == by_run(read_rows(full))


def test_max_runs_stops_early_and_a_rerun_finishes(tmp_path, capsys):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--max-runs", "5", "--chunk-size", "2",
                 "--quiet"]) == 0
    line = capsys.readouterr().out
    assert "5 done" in line and "7 left" in line
    first = (out / RESULTS_FILE).read_bytes()
    assert len(read_rows(out)) == 5 and not (out / FIGURE_FILE).exists()
    assert json.loads((out / SUMMARY_FILE).read_text())["complete"] is False
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    assert "7 done, 5 skipped" in capsys.readouterr().out
    assert (out / RESULTS_FILE).read_bytes().startswith(first)
    assert sorted(int(r["run"]) for r in read_rows(out)) == list(range(12))
    assert (out / FIGURE_FILE).exists()


def test_an_interrupt_keeps_finished_chunks_and_the_rerun_completes(tmp_path, capsys,
                                                                   monkeypatch):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    real, calls = sweep_module.run_chunk, []

    def interrupted(chunk):
        calls.append(chunk)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(chunk)

    monkeypatch.setattr(sweep_module, "run_chunk", interrupted)
    assert main(["sweep", str(path), "--out", str(out), "--chunk-size", "3", "--quiet"]) == 130
    err = capsys.readouterr().err
    assert "6 of 12 runs are saved" in err and "rerun the same command" in err
    assert len(read_rows(out)) == 6
    monkeypatch.setattr(sweep_module, "run_chunk", real)
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    assert "6 done, 6 skipped" in capsys.readouterr().out
    assert sorted(int(r["run"]) for r in read_rows(out)) == list(range(12))


def test_a_different_sweep_into_the_same_folder_is_refused(tmp_path, capsys):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    before = (out / RESULTS_FILE).read_bytes()
    capsys.readouterr()
    changed = write(tmp_path, GRID.replace("80.0]", "90.0]"), "changed.toml")
    assert main(["sweep", str(changed), "--out", str(out), "--quiet"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("pamsim: ") and "Traceback" not in err
    assert "different sweep" in err and "parameters" in err and "another --out" in err
    other_scenario = write(tmp_path, GRID.replace("duration_s = 0.5", "duration_s = 0.6"),
                           "other.toml")
    assert main(["sweep", str(other_scenario), "--out", str(out), "--quiet"]) == EXIT_INPUT
    assert "scenario.simulation.duration_s" in capsys.readouterr().err
    assert (out / RESULTS_FILE).read_bytes() == before
    # A new name or comment is the same sweep: everything is skipped.
    renamed = write(tmp_path, "# a comment\n" + GRID.replace('name = "grid"', 'name = "g2"'),
                    "renamed.toml")
    assert main(["sweep", str(renamed), "--out", str(out), "--quiet"]) == 0
    assert "0 done, 12 skipped" in capsys.readouterr().out


def test_a_damaged_results_file_is_refused_not_overwritten(tmp_path, capsys):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--max-runs", "6", "--quiet"]) == 0
    lines = (out / RESULTS_FILE).read_text().splitlines(keepends=True)
    damaged = "".join(lines[:3] + ["not,a,row\n"] + lines[3:])
    (out / RESULTS_FILE).write_text(damaged)
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "line 4" in err and "Traceback" not in err
    assert (out / RESULTS_FILE).read_text() == damaged


# --------------------------------------------------------------------------- invalid files


@pytest.mark.parametrize("text, needles", [
    (GRID.replace('kind = "grid"', 'kind = "grid"\ncolour = "red"'),
     ["colour: unknown key", "allowed keys here: name, description, scenario, kind"]),
    (GRID.replace("values = [20.0", "valuez = [20.0"),
     ["parameters[0].valuez: unknown key", "values, low, high"]),
    (GRID.replace("plant.valve.max_area_mm2", "plant.valve.area_mm2"),
     ["parameters[0].name", "unknown parameter 'plant.valve.area_mm2'", "max_area_mm2"]),
    (GRID.replace("values = [20.0, 41.5, 80.0]", ""),
     ["parameters[0] (plant.valve.max_area_mm2)", "grid needs values"]),
    (GRID.replace('kind = "grid"', 'kind = "latin-hypercube"'),
     ["kind = 'latin-hypercube'", "'grid', 'random' or 'monte-carlo'"]),
    (GRID.replace('kind = "grid"', 'kind = "random"'),
     ["samples: required", "parameters[1] (controller.kp_per_rad): count not allowed"]),
    (GRID.replace("[20.0,", "[-5.0,"),
     ["parameters[0].values[0] = -5.0", "out of range", "allowed [0.01, 2000.0] mm^2"]),
    (GRID.replace("\n[scenario]", '\nseed = 2\n[scenario]'), ["seed: only for random"]),
    (MONTE_CARLO.replace('relative = 0.2\n', ''), ["parameters[0] (controller.kd_s_per_rad)",
                                                    "relative is required"]),
    ('kind = "grid"\n[[parameters]]\nname = "controller.kp_per_rad"\nvalues = [1.0]\n',
     ["scenario: required"]),
    ('kind = "grid', ["not valid TOML"]),
])
def test_invalid_sweep_files_exit_2_naming_the_field(tmp_path, capsys, text, needles):
    path = write(tmp_path, text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == EXIT_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    assert err.startswith(f"pamsim: invalid sweep {path}:"), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    assert not (tmp_path / "out").exists()  # nothing written for an invalid sweep
    with pytest.raises(SweepConfigError):
        load_sweep(path)


def test_a_scenario_file_relative_to_the_sweep_file_and_its_errors(tmp_path, capsys):
    (tmp_path / "knee.toml").write_text(SCENARIO + "[plant.valve]\nmax_area_mm2 = 30.0\n")
    text = 'kind = "grid"\nscenario = "knee.toml"\n[[parameters]]\nname = "controller.kp_per_rad"'\
           '\nvalues = [5.0, 9.0]\n'
    sub = tmp_path / "sub"
    sub.mkdir()
    sweep = load_sweep(write(tmp_path, text))
    assert sweep.base.plant.valve.max_area_mm2 == 30.0 and sweep.n_runs == 2
    assert main(["sweep", str(write(tmp_path, text.replace("knee.toml", "missing.toml"))),
                 "--out", str(tmp_path / "out")]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert "missing.toml" in err and "cannot read the file" in err


def test_dry_run_lists_the_runs_and_writes_nothing(tmp_path, capsys):
    path = write(tmp_path, MONTE_CARLO)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "valid monte-carlo sweep" in out and "400 runs" in out
    assert "plant.pneumatics.polytropic_index" in out and "clipped" in out
    assert not (tmp_path / "out").exists()


EXAMPLE_SWEEPS = sorted((Path(__file__).parent.parent / "examples" / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLE_SWEEPS, ids=lambda p: p.name)
def test_example_sweeps_load(path):
    sweep = load_sweep(path)
    assert sweep.n_runs > 1 and sweep.base.name == "knee-sine"
    if sweep.kind == "monte-carlo":
        assert sweep.n_runs == 200 and len(sweep.parameters) > 10
        assert all(p.clipped == 0 for p in sweep.parameters)  # excluded what would clip


# --------------------------------------------------------------------------- Dask


def test_a_sweep_on_a_local_dask_cluster_equals_the_local_run(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    # Some runs are invalid (low_deg 30 above high_deg 20): those rows never go to a worker.
    path = write(tmp_path, random_sweep(10, extra='[[parameters]]\nname = "reference.low_deg"\n'
                                                  'values = [-20.0, -10.0, 30.0]\n'))
    local, remote = tmp_path / "local", tmp_path / "dask"
    assert main(["sweep", str(path), "--out", str(local), "--chunk-size", "3", "--quiet"]) == 0
    # A worker in its own process: the chunks and their results cross a process boundary
    # as they would to another machine (about 3 s with the compiled kernels cached).
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main(["sweep", str(path), "--out", str(remote), "--chunk-size", "3", "--quiet",
                     "--scheduler", cluster.scheduler_address]) == 0
    assert "10 done" in capsys.readouterr().out
    summary = json.loads((remote / SUMMARY_FILE).read_text())
    assert summary["scheduler"] == cluster.scheduler_address and summary["complete"]
    local_rows, remote_rows = by_run(read_rows(local)), by_run(read_rows(remote))
    assert sorted(remote_rows) == list(range(10))
    assert {row["failed"] for row in local_rows.values()} == {"True", "False"}
    for run, row in local_rows.items():
        other = remote_rows[run]
        assert (other["failed"], other["message"]) == (row["failed"], row["message"])
        assert other["plant.valve.max_area_mm2"] == row["plant.valve.max_area_mm2"]
        if row["failed"] == "False":
            assert [float(other[k]) for k in ("rmse_deg", "mae_deg", "nrmse_pct")] == \
                pytest.approx([float(row[k]) for k in ("rmse_deg", "mae_deg", "nrmse_pct")],
                              rel=1e-12)


def test_without_dask_the_scheduler_option_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    path = write(tmp_path, random_sweep(4))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet",
                 "--scheduler", "tcp://127.0.0.1:1"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("pamsim: ") and "pip install -e '.[dask]'" in err
    assert "Traceback" not in err


def test_a_full_disk_while_appending_names_the_results_file():
    import errno

    from pamsim.studies.sweep.store import _append

    class FullDisk:
        name = "/somewhere/results.csv"

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

    sweep = parse_sweep(GRID)
    with pytest.raises(OSError) as error:
        _append(FullDisk(), sweep, [])
    assert error.value.errno == errno.ENOSPC
    assert "cannot append to /somewhere/results.csv" in str(error.value)
    assert "resumes" in str(error.value)
