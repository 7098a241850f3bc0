"""Every command and snippet of README.md and of the documentation pages runs as written,
and writes what the pages say it writes.

The fenced ``sh`` blocks of :data:`PAGES` are split into commands (``#`` starts a comment)
and run in page order, in one scratch folder that holds the repository's ``examples/`` and
``src/`` (links), so that relative paths and outputs that later commands read
(``fit-knee/fitted.toml`` ...) behave as in a clone. ``pamsim`` commands run in this
process through :func:`pamsim.cli.main` (the compiled kernels are reused); each must exit
with 0, print something, and write the files its page names: each is read back (JSON
strictly, CSV with its rows, PNG by its signature, scenarios through ``pamsim check``).
Where a page states a figure that a command's output holds (Table II, the comparison
tables, the force-law fits, the loop analysis, the floor), the figure is compared with the
output at the precision the page prints. ``python`` commands run as scripts there; the
``python`` blocks are executed there too, and the ``toml`` blocks must be valid scenarios.

Some lines are not run here, for a reason each: ``make test`` is this test suite, ``make
run`` is checked to be ``pamsim paper --out results`` (``make -n``), which a page also
lists and which runs here, and ``. .venv/bin/activate`` is what makes ``pamsim`` a command
in a shell (this test calls it in process). The slowest commands (the paper, the
benchmark, the Monte Carlo sweep, the comparison on the paper's references, the
walkthrough's fit and its replay) run in a test of their own, marked ``slow``
(``pytest -m "not slow"`` leaves it out; ``make test`` runs it). The Gymnasium and FMI page
is run by ``tests/test_readme_interop.py``.
"""
from __future__ import annotations

import contextlib
import csv
import importlib
import io
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from pamsim.checks.files import check_file
from pamsim.cli import main
from pamsim.scenarios import parse_scenario

ROOT = Path(__file__).resolve().parents[1]
#: The pages whose commands and snippets run here, in this order.
PAGES = ("README.md", "docs/cli.md", "docs/usage.md", "docs/model.md", "docs/controllers.md",
         "docs/fitting.md", "docs/dynamic_fitting.md", "docs/analysis.md", "docs/studies.md",
         "docs/engine.md", "docs/app.md", "docs/testing.md", "docs/leg.md",
         "docs/sizing.md")
#: The page that tests/test_readme_interop.py runs (it needs the gym and fmi extras).
INTEROP_PAGES = ("docs/interop.md",)
#: Pages whose code another test runs, as files of a user's own (by the test file).
ELSEWHERE = {"docs/extending.md": "tests/test_extensions.py"}
FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```", re.S | re.M)
#: Commands that take long: run by the slow test.
SLOW = ("pamsim paper", "pamsim bench", "pamsim sweep examples/sweeps/sweep_uncertainty.toml",
        "pamsim compare examples/compare/paper.toml",
        "pamsim fit-dynamic examples/data/rig_dmsp10_vppm_synthetic.csv",
        "pamsim replay fit/fitted.toml")
#: Commands that serve until stopped: started, asked for their page, and stopped.
SERVERS = ("pamsim app",)
NOT_RUN = {"make test": "the test suite itself",
           "make run": "checked with make -n to be `pamsim paper --out results`, run below",
           ". .venv/bin/activate": "puts pamsim on PATH in a shell; here pamsim runs in process"}
#: What each subcommand writes into its --out folder (a page names these files).
OUTPUTS = {
    "run": ("timeseries.csv", "metrics.json", "figure.png"),
    "paper": ("fig5_static_force.png", "validation_rig.png", "fig6_tracking.png",
              "fig7_gait.png", "table2.csv", "report.md", "params.toml"),
    "compare": ("compare.csv", "compare.png", "compare_traces.png", "winners"),
    "floor": ("floor.json", "floor_commands.csv", "floor.png"),
    "fit-static": ("fit.json", "fit_static.png", "muscle.toml"),
    "fit-dynamic": ("fit_dynamic.json", "fit_dynamic.png", "fitted.toml"),
    "rig": ("timeseries.csv", "metrics.json", "figure.png"),
    "replay": ("replay.json", "replay.csv", "replay.png"),
    "analyse": ("analysis.json", "bode.png", "poles.png"),
    "tune": ("tune.json", "tuned.toml", "tune.png"),
    "sweep": ("sweep.json", "results.csv", "summary.json", "nrmse.png"),
}
#: Files that are scenarios: ``pamsim check`` must accept them as they are written.
SCENARIO_FILES = ("params.toml", "fitted.toml", "tuned.toml")


def page_text(page: str) -> str:
    return (ROOT / page).read_text(encoding="utf-8")


def blocks(language: str, pages=PAGES) -> list[tuple[str, str]]:
    """``(page, body)`` of every fenced block of ``language``, in page order."""
    return [(page, body) for page in pages for lang, body in FENCE.findall(page_text(page))
            if lang == language]


def commands(pages=PAGES) -> list[list[str]]:
    """Every command of the ``sh`` blocks, as argv lists, in page order."""
    out = []
    for _, body in blocks("sh", pages):
        for line in body.splitlines():
            argv = shlex.split(line, comments=True)
            if argv:
                out.append(argv)
    return out


def text_of(argv: list[str]) -> str:
    return " ".join(argv)


def is_slow(argv: list[str]) -> bool:
    return any(text_of(argv).startswith(prefix) for prefix in SLOW)


def is_server(argv: list[str]) -> bool:
    return any(text_of(argv).startswith(prefix) for prefix in SERVERS)


def not_run(argv: list[str]) -> bool:
    return any(text_of(argv).startswith(prefix) for prefix in NOT_RUN)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A scratch folder that looks like the root of a clone."""
    work = tmp_path_factory.mktemp("readme")
    for name in ("examples", "src"):
        os.symlink(ROOT / name, work / name)
    return work


# --------------------------------------------------------------------------- the tables the pages state


def md_table(text: str, header: str) -> list[list[str]]:
    """The body rows (cells, stripped) of the Markdown table whose header row starts with
    ``header``; a page that has none gives []."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(header):
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append([cell.strip() for cell in row.strip().strip("|").split("|")])
            return rows
    return []


def stated_tables(header: str) -> list[tuple[str, list[str], list[list[str]]]]:
    """``(page, header cells, rows)`` of every table of the pages with that header."""
    out = []
    for page in PAGES:
        text = page_text(page)
        rows = md_table(text, header)
        if rows:
            head = next(line for line in text.splitlines() if line.startswith(header))
            out.append((page, [c.strip().strip("`") for c in head.strip().strip("|").split("|")],
                        rows))
    return out


def number(cell: str) -> float:
    return float(cell.replace("−", "-").replace("*", "").split()[0])


def decimals(cell: str) -> int:
    text = cell.replace("*", "").split()[0]
    return len(text.split(".")[1]) if "." in text else 0


def assert_stated(stated: str, value: float, where: str) -> None:
    """``value`` rounds to the figure a page prints (half a unit of its last digit, and a
    little more for a figure that lands on a rounding boundary)."""
    tolerance = 0.5 * 10.0 ** -decimals(stated) + 1e-9 + 1e-6 * abs(value)
    assert abs(number(stated) - value) <= tolerance * 1.2, f"{where}: page says {stated}, " \
                                                            f"the command wrote {value}"


def read_csv(path: Path) -> list[dict]:
    lines = [line for line in path.read_text(encoding="utf-8").splitlines()
             if not line.startswith("#")]
    return list(csv.DictReader(lines))


#: Table II of the README, its trajectories by the first word of each row.
def check_table2(out: Path) -> None:
    measured = {row["trajectory"]: row for row in read_csv(out / "table2.csv")}
    [(_, _, rows)] = stated_tables("| trajectory | RMSE [deg]")
    assert [row[0].split()[0] for row in rows] == ["square", "triangle", "sine", "gait"]
    for row in rows:
        got = measured[row[0].split()[0]]
        for cell, column in zip(row[1:4], ("rmse_deg", "mae_deg", "nrmse_pct")):
            assert_stated(cell, float(got[column]), f"README Table II, {row[0]} {column}")
    report = (out / "report.md").read_text(encoding="utf-8")
    [(_, _, changes)] = stated_tables("| change | gait NRMSE")
    for change, stated in changes:
        label = "none" if change.startswith("none") else change.split(" (")[0]
        line = next(line for line in report.splitlines() if line.startswith(f"| {label}"))
        value = re.findall(r"\d+\.\d+", line.split("|")[-2])[-1]
        assert_stated(stated, float(value), f"README, gait NRMSE with {change}")


#: The comparison tables' rows: (comparison file, reference label, case label).
COMPARE_ROWS = {
    "square (±30°, 0.5 Hz)": ("paper", "square", "none"),
    "triangle (0..30°, 0.5 Hz)": ("paper", "triangle", "none"),
    "sine (±30°, 0.5 Hz)": ("paper", "sine", "none"),
    "gait (1.1 s stride)": ("paper", "gait", "none"),
    "sine (±20°, 1 Hz)": ("paper", "sine-1Hz", "none"),
    "gait (0.9 s stride)": ("paper", "gait-fast", "none"),
    "gait (1.4 s stride)": ("paper", "gait-slow", "none"),
    "gait, robustness case": ("robust", "gait", "robust"),
}


def check_compare(out: Path, source: str) -> None:
    rows = read_csv(out / "compare.csv")
    assert rows and not any(row["failed"] for row in rows), rows
    measured = {(r["controller"], r["reference"], r["disturbance"]): float(r["nrmse_pct"])
                for r in rows}
    tables = stated_tables("| NRMSE % | tuned on it")
    assert {page for page, _, _ in tables} == {"README.md", "docs/controllers.md"}
    for page, head, table in tables:
        assert {row[0] for row in table} == set(COMPARE_ROWS), page
        held_out = [row[0] for row in table if "held out" in row[1]]
        assert held_out == [label for label in COMPARE_ROWS if label not in
                            ("square (±30°, 0.5 Hz)", "triangle (0..30°, 0.5 Hz)",
                             "sine (±30°, 0.5 Hz)", "gait (1.1 s stride)")], page
        for row in table:
            file, reference, case = COMPARE_ROWS[row[0]]
            if file != source:
                continue
            for controller, cell in zip(head[2:], row[2:]):
                assert_stated(cell, measured[(controller, reference, case)],
                              f"{page}: {row[0]}, {controller}")
    if source == "paper":  # the square's overshoot and air of docs/controllers.md
        square = {r["controller"]: r for r in rows if r["reference"] == "square"}
        assert float(square["sliding-mode"]["overshoot_deg"]) == pytest.approx(0.4, abs=0.05)
        assert float(square["pid"]["overshoot_deg"]) == pytest.approx(2.6, abs=0.05)
        assert float(square["adaptive"]["overshoot_deg"]) == pytest.approx(0.51, abs=0.005)
        assert float(square["adaptive"]["rmse_deg"]) == pytest.approx(12.11, abs=0.005)
        share = float(square["sliding-mode"]["air_use_NL"]) / float(square["pid"]["air_use_NL"])
        assert 0.2 < share < 0.3  # "a quarter of the air"


def check_fit_static_table(out: Path) -> None:
    fitted = json.loads((out / "fit.json").read_text())
    nrmse = {fit["model"]: fit["nrmse_pct"] for fit in fitted["results"]}
    [(_, _, rows)] = stated_tables("| law | free parameters | NRMSE")
    for row in rows:
        law = re.match(r"`([\w-]+)`", row[0]).group(1)
        assert_stated(row[2], nrmse[law], f"docs/fitting.md, {law}")
    assert min(nrmse, key=nrmse.get) == "tondu-lopez-pressure-k"


def check_fit_static_dmsp10(out: Path) -> None:
    """docs/dynamic_fitting.md: it ranks tondu-lopez-pressure-k first (2.6 %, against 6.3 %
    for the paper's Tondu-Lopez)."""
    nrmse = {fit["model"]: fit["nrmse_pct"] for fit in json.loads((out / "fit.json")
                                                                    .read_text())["results"]}
    assert min(nrmse, key=nrmse.get) == "tondu-lopez-pressure-k"
    assert_stated("2.6", nrmse["tondu-lopez-pressure-k"], "dynamic_fitting.md")
    assert_stated("6.3", nrmse["tondu-lopez"], "dynamic_fitting.md")


def check_floor(out: Path) -> None:
    floor = json.loads((out / "floor.json").read_text())
    assert_stated("11.78", floor["rmse_floor_deg"], "the square's floor")
    assert_stated("12.13", floor["controller_rmse_deg"], "the PID on the square")


def check_analysis(out: Path) -> None:
    models = json.loads((out / "analysis.json").read_text())["models"]
    [(_, _, rows)] = stated_tables("| model | least damped closed-loop mode")
    for row in rows:
        report = models[row[0]]
        mode = report["least_damped_mode"]
        hz, zeta = re.match(r"([\d.]+) Hz, damping ratio ([−\-\d.]+)", row[1]).groups()
        assert_stated(hz, mode["frequency_hz"], f"analysis, {row[0]} frequency")
        assert_stated(zeta, mode["damping_ratio"], f"analysis, {row[0]} damping")
        assert report["stable"] == ("unstable" not in row[1])


#: The rows of docs/controllers.md's table of what the controllers are not told: the case.
UNKNOWN_ROWS = {"nothing (nominal)": "nominal", "+1 kg payload from the start": "payload-1kg",
                "+3 kg payload picked up at 4 s": "pickup-3kg",
                "supply from 6 to 5 bar gauge at 3 s": "supply-drop"}


def check_unknown_to_controllers(out: Path) -> None:
    """docs/controllers.md: the gait's NRMSE per case and controller, and the square's with
    1 kg unknown against its floor (14.21 deg) and its overshoots (9 to 15 deg)."""
    rows = read_csv(out / "compare.csv")
    assert rows and not any(row["failed"] for row in rows)
    measured = {(r["controller"], r["reference"], r["disturbance"]): r for r in rows}
    [(page, head, table)] = stated_tables("| gait NRMSE %, unknown to the controllers")
    assert {row[0] for row in table} == set(UNKNOWN_ROWS), page
    for row in table:
        for controller, cell in zip(head[1:], row[1:]):
            value = float(measured[(controller, "gait", UNKNOWN_ROWS[row[0]])]["nrmse_pct"])
            assert_stated(cell, value, f"{page}: {row[0]}, {controller}")
    square = {c: measured[(c, "square", "payload-1kg")] for c in head[1:]}
    for controller, stated in (("pid", "14.29"), ("lqr", "14.41"), ("adaptive", "14.68"),
                               ("adaptive-torque", "14.75")):
        assert_stated(stated, float(square[controller]["rmse_deg"]), f"square, {controller}")
    assert all(float(r["rmse_deg"]) <= 1.05 * 14.21 for r in square.values())
    assert_stated("0.68", float(square["adaptive-torque"]["overshoot_deg"]), "torque overshoot")
    assert all(9.0 - 0.5 <= float(r["overshoot_deg"]) <= 15.0 for c, r in square.items()
               if c != "adaptive-torque")


def check_floor_1kg(out: Path) -> None:
    """docs/controllers.md: the 1 kg knee's square floor, 14.21 deg, whose best commands
    overshoot by 1.0 to 1.4 deg."""
    assert_stated("14.21", json.loads((out / "floor.json").read_text())["rmse_floor_deg"],
                  "floor, 1 kg")
    rows = read_csv(out / "floor_commands.csv")
    down = -30.0 - min(float(r["down_theta_deg"]) for r in rows)
    up = max(float(r["up_theta_deg"]) for r in rows) - 30.0
    assert_stated("1.0", min(down, up), "floor overshoot, smaller")
    assert_stated("1.4", max(down, up), "floor overshoot, larger")


#: docs/controllers.md's table of the square with 1 kg known: its rows' controller and case.
SHAPED_ROWS = {"`pid`": "pid", "`sliding-mode`": "sliding-mode",
               "`sliding-mode` with steps shaped to 10000 deg/s^2": "sliding-mode-shaped",
               "`lqr`": "lqr"}


def check_shaped_steps(out: Path) -> None:
    rows = read_csv(out / "compare.csv")
    assert rows and not any(row["failed"] for row in rows)
    measured = {(r["controller"], r["disturbance"]): r for r in rows}
    [(page, _, table)] = stated_tables("| square, ±30°, 1 kg payload known to the model")
    for row in table:
        if row[0] not in SHAPED_ROWS:
            continue  # the floor's row: checked with its command
        r = measured[(SHAPED_ROWS[row[0]], "payload-1kg")]
        assert_stated(row[1], float(r["rmse_deg"]), f"{page}: {row[0]} RMSE")
        assert_stated(row[2], float(r["overshoot_deg"]), f"{page}: {row[0]} overshoot")
    assert_stated("14.13", float(measured[("sliding-mode-shaped", "nominal")]["rmse_deg"]),
                  "shaped on the light knee")
    assert_stated("12.12", float(measured[("sliding-mode", "nominal")]["rmse_deg"]),
                  "sliding mode on the light knee")
    shaped = float(measured[("sliding-mode-shaped", "payload-1kg")]["rmse_deg"])
    assert_stated("3.8", 100.0 * (shaped / 14.21 - 1.0), "shaped above the floor")


def check_lqr_analysis(out: Path) -> None:
    """docs/controllers.md: the LQR's seven design points are stable, the least damped pole
    near 7.7 Hz with a damping ratio above 0.9, the slowest at |z| = 0.9991."""
    points = json.loads((out / "analysis.json").read_text())["points"]
    assert len(points) == 7 and all(p["stable"] for p in points)
    for p in points:
        assert 7.5 <= p["least_damped"]["frequency_hz"] <= 7.8
        assert p["least_damped"]["damping_ratio"] > 0.9
        assert_stated("0.9991", max(z["magnitude"] for z in p["closed_loop_z"]), "LQR slowest")


def check_lqr_run(out: Path) -> None:
    """docs/controllers.md: the LQR tracks the gait at 2.72 % NRMSE."""
    check_run_metrics(out)
    assert_stated("2.72", json.loads((out / "metrics.json").read_text())["nrmse_pct"], "LQR gait")


def check_run_metrics(out: Path) -> None:
    metrics = json.loads((out / "metrics.json").read_text())
    if "coordinates" in metrics:  # a plant scenario: each coordinate, and their aggregate
        assert 0.0 < metrics["nrmse_pct"] < 100.0 and 0.0 < metrics["rmse"] < 90.0
        assert metrics["max_abs_error"] >= metrics["rmse"]
        for name, m in metrics["coordinates"].items():
            assert 0.0 < m["nrmse_pct"] < 100.0, name
            assert m["max_abs_error_deg"] >= m["rmse_deg"] > 0.0, name
        return
    assert 0.0 < metrics["nrmse_pct"] < 100.0 and 0.0 < metrics["rmse_deg"] < 90.0
    assert metrics["mae_deg"] >= metrics["rmse_deg"]


def check_leg_gait(out: Path, which: int) -> None:
    """The caption of docs/leg.md: each joint's NRMSE and their mean, as the run wrote them
    (``which``: 0 for the model-based controller's run, 1 for the joint PIDs')."""
    metrics = json.loads((out / "metrics.json").read_text())
    text = " ".join((ROOT / "docs" / "leg.md").read_text(encoding="utf-8").split())
    stated = re.findall(r"NRMSE ([\d.]+) % at the hip, ([\d.]+) % at the knee, ([\d.]+) % "
                        r"at the ankle, ([\d.]+) % on average", text)
    assert len(stated) == 2, "docs/leg.md states the leg's NRMSE per joint, twice"
    readme = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())
    assert re.findall(r"NRMSE ([\d.]+) % at the hip, ([\d.]+) % at the knee, ([\d.]+) % at "
                      r"the ankle, ([\d.]+) % on average", readme) == stated[:1], \
        "the README's caption of the leg states docs/leg.md's figures"
    figures = stated[which]
    for figure, joint in zip(figures, ("q_hip", "q_knee", "q_ankle")):
        assert_stated(figure, metrics["coordinates"][joint]["nrmse_pct"], f"leg, {joint}")
    assert_stated(figures[3], metrics["nrmse_pct"], "leg, mean")


def check_sizing(out: Path) -> None:
    """docs/sizing.md's paragraph on the example: the design, the valve's share, the reach
    and the NRMSE, as pamsim size wrote them."""
    summary = json.loads((out / "size.json").read_text())
    text = " ".join((ROOT / "docs" / "sizing.md").read_text(encoding="utf-8").split())
    stated = re.search(r"rest length of ([\d.]+) m and a contraction of ([\d.]+) at 0 deg, on "
                       r"the scenario's ([\d.]+) mm pulley; .*? needs ([\d.]+) % of its "
                       r"opening\). The reach test of `pamsim check` gives (-?[\d.]+) \.\. "
                       r"(-?[\d.]+) deg, .*? NRMSE ([\d.]+) %", text)
    assert stated, "docs/sizing.md states the sized example's design and NRMSE"
    chosen, check = summary["chosen"], summary["check"]
    assert chosen["muscle"] == "paper" and "kept" in text
    for figure, value, where in zip(stated.groups(), (
            chosen["rest_length_m"], chosen["initial_contraction"], chosen["pulley_radius_mm"],
            100 * chosen["demanded_opening_with_given_valve"], *check["reachable_range_deg"],
            check["nrmse_pct"]), ("l0", "eps0", "pulley", "valve share", "reach low",
                                  "reach high", "NRMSE")):
        assert_stated(figure, value, f"sizing, {where}")
    assert check["reach_warnings"] == []


def check_leg_sizing(out: Path) -> None:
    """docs/sizing.md's paragraph on the leg: each pair's volume, sized and given, and the
    sized leg's NRMSE per joint."""
    summary = json.loads((out / "size.json").read_text())
    text = " ".join((ROOT / "docs" / "sizing.md").read_text(encoding="utf-8").split())
    stated = re.search(r"the smallest muscles are ([\d.]+), ([\d.]+) and ([\d.]+) cm³ at hip, "
                       r"knee and ankle \(the default leg's: ([\d.]+), ([\d.]+) and ([\d.]+) "
                       r"cm³\), and the sized leg tracks at NRMSE ([\d.]+) % at the hip, "
                       r"([\d.]+) % at the knee and ([\d.]+) % at the ankle", text)
    assert stated, "docs/sizing.md states the sized leg's volumes and NRMSE"
    pairs, by_joint = summary["pairs"], summary["check"]["nrmse_pct_by_joint"]
    values = ([pairs[j]["muscle_volume_cm3"] for j in ("hip", "knee", "ankle")]
              + [pairs[j]["given"]["muscle_volume_cm3"] for j in ("hip", "knee", "ankle")]
              + [by_joint[f"q_{j}"] for j in ("hip", "knee", "ankle")])
    for figure, value in zip(stated.groups(), values):
        assert_stated(figure, value, "leg sizing")


#: Figures checked after a command: by its whole line, or by a prefix ending in ``*``.
FIGURES = {
    "pamsim paper --out results/": check_table2,
    "pamsim compare examples/compare/paper.toml --out compare-paper/":
        lambda out: check_compare(out, "paper"),
    "pamsim compare examples/compare/robust.toml --out compare-robust/":
        lambda out: check_compare(out, "robust"),
    "pamsim fit-static src/pamsim/data/festo_dmsp_20_300_force_map.csv --radius-mm 10 --out "
    "fit-static/": check_fit_static_table,
    "pamsim fit-static src/pamsim/data/festo_dmsp_10_250_force_map.csv*": check_fit_static_dmsp10,
    "pamsim floor --pressures 0.5 --out floor/": check_floor,
    "pamsim analyse examples/knee_sine.toml --out analysis/": check_analysis,
    "pamsim analyse examples/knee_gait_lqr.toml --out analyse-lqr/": check_lqr_analysis,
    "pamsim compare examples/compare/adaptive.toml --out compare-adaptive/":
        check_unknown_to_controllers,
    "pamsim floor examples/knee_square_1kg.toml --pressures 1 --out floor-1kg/":
        check_floor_1kg,
    "pamsim compare examples/compare/steps.toml --out compare-steps/": check_shaped_steps,
    "pamsim run examples/knee_gait_lqr.toml --out lqr/": check_lqr_run,
    "pamsim run examples/leg_gait.toml --out leg/": lambda out: check_leg_gait(out, 0),
    "pamsim run examples/leg_gait_pid.toml --out leg-pid/": lambda out: check_leg_gait(out, 1),
    "pamsim size examples/size_knee_70deg.toml --out sized/": check_sizing,
    "pamsim size examples/leg_gait.toml --out sized-leg/": check_leg_sizing,
    "pamsim run *": check_run_metrics,
}


def figures_for(argv: list[str]):
    line = text_of(argv)
    if line in FIGURES:
        return FIGURES[line]
    return next((check for prefix, check in FIGURES.items()
                 if prefix.endswith("*") and line.startswith(prefix[:-1])), None)


# --------------------------------------------------------------------------- the files a command writes


def _strict_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def check_written(path: Path) -> None:
    """One output file, read back as what its name says it is."""
    assert path.exists(), f"not written: {path}"
    if path.is_dir():
        files = sorted(path.iterdir())
        assert files, f"empty folder {path}"
        for file in files:
            check_written(file)
            if path.name == "winners":
                check_file(file)  # a winner's scenario runs as written
        return
    data = path.read_bytes()
    assert data, f"empty file {path}"
    if path.suffix == ".json":
        json.loads(data.decode("utf-8"), parse_constant=_strict_constant)
    elif path.suffix == ".csv":
        rows = [row for row in csv.reader(io.StringIO(data.decode("utf-8")))
                if row and not row[0].startswith("#")]
        assert len(rows) >= 2, f"{path}: no data rows"
        assert len({len(row) for row in rows}) == 1, f"{path}: rows of different lengths"
    elif path.suffix == ".png":
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000, f"{path}: not a PNG"
    elif path.suffix == ".toml":
        tomllib.loads(data.decode("utf-8"))
        if path.name in SCENARIO_FILES:
            check_file(path)
        if path.name == "muscle.toml":  # pasted into a scenario, it drives the knee
            assert parse_scenario(data.decode("utf-8")).plant.muscle.static_law
    elif path.suffix == ".fmu":
        with zipfile.ZipFile(path) as fmu:
            assert "modelDescription.xml" in fmu.namelist()


def check_outputs(argv: list[str], workdir: Path) -> None:
    """The files the command's page says it writes, each read back, and the page's figures."""
    if "--out" not in argv:
        return
    target = workdir / argv[argv.index("--out") + 1]
    if target.suffix:  # a file (knee.fmu)
        check_written(target)
        return
    assert target.is_dir(), f"{argv} wrote no folder {target}"
    for name in OUTPUTS.get(argv[1], ()):
        check_written(target / name)
    assert any(target.iterdir()), f"{argv} wrote nothing in {target}"
    check = figures_for(argv)
    if check is not None:
        check(target)


def run_server(argv: list[str], workdir: Path) -> None:
    """Start a serving command on a free port, fetch its page, stop it."""
    import select
    import time
    import urllib.request

    argv = list(argv)
    if "--port" in argv:
        argv[argv.index("--port") + 1] = "0"
    else:
        argv += ["--port", "0"]
    process = subprocess.Popen([sys.executable, "-m", "pamsim.cli", *argv[1:]], cwd=workdir,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, seen = time.monotonic() + 120.0, []
        address = None
        while address is None and time.monotonic() < deadline:
            ready, _, _ = select.select([process.stdout], [], [], 1.0)
            if ready:
                line = process.stdout.readline()
                seen.append(line)
                found = re.search(r"http://[\w.:\[\]]+/", line)
                address = found.group(0) if found else None
            assert process.poll() is None, ("".join(seen), argv)
        assert address, ("no address printed", "".join(seen))
        with urllib.request.urlopen(address, timeout=60) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
    finally:
        process.terminate()
        process.wait(timeout=30)


def run_command(argv: list[str], workdir: Path) -> str:
    """Run one page command in ``workdir``: exit 0, output printed, its files written."""
    if argv[0] == "python":
        done = subprocess.run([sys.executable, *argv[1:]], cwd=workdir, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, (argv, done.stderr)
        assert done.stdout.strip(), f"{argv} printed nothing"
        return done.stdout
    assert argv[0] == "pamsim", f"a command this test does not know how to run: {argv}"
    out, err = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    os.chdir(workdir)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv[1:])
    finally:
        os.chdir(previous)
    assert code == 0, (argv, err.getvalue())
    assert out.getvalue().strip(), f"{argv} printed nothing"
    check_outputs(argv, workdir)
    check_printed(argv, out.getvalue())
    return out.getvalue()


def check_printed(argv: list[str], printed: str) -> None:
    """What a command that writes no file promises on the terminal."""
    if argv[1] == "check":
        assert "valid" in printed and f"pamsim run {argv[2]} --out DIR" in printed, printed
    elif argv[1] == "defaults":
        kind = argv[argv.index("--reference") + 1] if "--reference" in argv else "sine"
        if "--plant" in argv and argv[argv.index("--plant") + 1] == "leg":
            from pamsim.scenarios.plant import parse_plant_scenario

            assert parse_plant_scenario(printed).spec.kind == "leg"
        elif kind == "table":  # the file is yours to name: refused until it is
            assert "# file = " in printed
            with pytest.raises(ValueError, match="reference.file: required"):
                parse_scenario(printed)
            filled = printed.replace('# file = "angles.csv"',
                                     f'file = "{ROOT / "examples" / "step_table.csv"}"')
            assert parse_scenario(filled).reference.kind == "table"
        else:
            assert parse_scenario(printed).reference.kind == kind


# --------------------------------------------------------------------------- the tests


def test_the_pages_have_commands_and_every_one_is_handled():
    found = commands()
    assert len(found) >= 25
    heads = {text_of(a[:2]) for a in found if a[0] in ("make", ".")}
    assert heads == {"make test", "make run", ". .venv/bin/activate"}
    assert all(a[0] in ("pamsim", "make", "pip", "python", ".") for a in found), found
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    for argv in found + commands(INTEROP_PAGES):  # pip lines install a declared extra
        if argv[0] == "pip":
            assert argv[1:3] == ["install", "-e"], argv
            match = re.fullmatch(r"\.\[([\w,-]+)\]", argv[3])
            assert match and all(e in extras for e in match.group(1).split(",")), argv
    assert any(is_slow(a) for a in found)
    # the README is a front page: the two commands, with `make test` its test command
    readme = commands(("README.md",))
    assert ["make", "run"] in readme and ["make", "test"] in readme


def test_every_docs_page_with_commands_is_run_by_a_test():
    for page in sorted((ROOT / "docs").glob("*.md")):
        name = f"docs/{page.name}"
        fenced = {lang for lang, _ in FENCE.findall(page.read_text(encoding="utf-8"))}
        if name in ELSEWHERE:  # that test reads the page by its file name
            assert f'"{Path(name).name}"' in (ROOT / ELSEWHERE[name]).read_text(encoding="utf-8")
            continue
        if fenced & {"sh", "python", "toml"}:
            assert name in PAGES + INTEROP_PAGES, f"{name}: its commands are run by no test"


def test_the_pages_name_only_files_and_modules_that_exist():
    """No page points at a file that is not in the repository, or a module that is not in
    pamsim (outputs of the build, ``docs/_build``, aside)."""
    path = re.compile(r"`((?:src|examples|docs|tests|benchmarks|scripts)/[^`\s]*)`"
                      r"|\]\(((?:docs|src|examples)/[^)\s]+)\)")
    dotted = re.compile(r"`(pamsim(?:\.[A-Za-z_]\w*)+)")
    for page in PAGES + INTEROP_PAGES:
        text = page_text(page)
        for match in path.finditer(text):
            name = (match.group(1) or match.group(2)).rstrip(".,;:")
            if name.startswith("docs/_build"):
                continue
            assert (ROOT / name).exists(), f"{page} names {name}, which does not exist"
        for match in dotted.finditer(text):
            parts = match.group(1).split(".")
            for i in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:i]))
                except ImportError:
                    continue
                for attribute in parts[i:]:
                    assert hasattr(obj, attribute), f"{page} names {match.group(1)}"
                    obj = getattr(obj, attribute)
                break
            else:
                pytest.fail(f"{page} names {match.group(1)}, which does not import")


def test_no_page_tells_the_software_history():
    for page in PAGES + INTEROP_PAGES:
        text = page_text(page).lower()
        for phrase in ("previous engine", "earlier session", "today's engine",
                       "src/pamsim/params.py"):
            assert phrase not in text, f"{page}: {phrase!r}"


def test_make_run_is_the_paper_command_and_says_how_to_reach_pamsim():
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    dry = subprocess.run(["make", "--no-print-directory", "-n", "run"], cwd=ROOT, env=env,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    paper = [line for line in dry if line.split() and line.split()[0].endswith("/pamsim")]
    assert paper[-1].split()[1:] == ["paper", "--out", "results"], dry
    assert ["pamsim", "paper", "--out", "results/"] in commands()
    after = "\n".join(dry[dry.index(paper[-1]) + 1:])
    assert ". .venv/bin/activate" in after, "make run does not say how to put pamsim on PATH"
    # the README says it where pamsim is first used, before the first pamsim command
    readme = commands(("README.md",))
    first = next(i for i, argv in enumerate(readme) if argv[0] == "pamsim")
    assert [".", ".venv/bin/activate"] in readme[:first]


def test_readme_commands(workdir):
    for argv in commands():
        if not_run(argv) or argv[0] == "pip":
            continue
        if argv[0] == "pamsim" and is_server(argv):
            run_server(argv, workdir)
        elif not is_slow(argv):
            run_command(argv, workdir)


@pytest.mark.slow
def test_readme_slow_commands(workdir):
    for argv in commands():
        if is_slow(argv):
            run_command(argv, workdir)


def test_readme_python_snippets(workdir):
    snippets = blocks("python")
    assert len(snippets) >= 3
    previous = os.getcwd()
    os.chdir(workdir)
    try:
        for page, code in snippets:
            with contextlib.redirect_stdout(io.StringIO()):
                exec(compile(code, page, "exec"), {"__name__": "readme"})
    finally:
        os.chdir(previous)


def test_readme_scenario_snippets_are_valid():
    snippets = blocks("toml")
    assert snippets
    from pamsim.scenarios.plant import is_plant_scenario, parse_plant_scenario

    for page, text in snippets:
        first = text.splitlines()[0]
        if first.startswith("# excerpt of "):  # lines of a shipped file, which is valid
            source = ROOT / first.removeprefix("# excerpt of ").strip()
            whole = source.read_text(encoding="utf-8")
            for line in text.splitlines()[1:]:
                assert line in whole.splitlines(), f"{page}: {line!r} is not in {source}"
            text = whole
        if is_plant_scenario(tomllib.loads(text)):  # a plant of pamsim's own (the leg)
            parse_plant_scenario(text, source=page)
        else:
            parse_scenario(text, source=page)


# --------------------------------------------------------------------------- figures stated in prose


@pytest.fixture(scope="module")
def sine():
    from pamsim import load_scenario

    return load_scenario(ROOT / "examples" / "knee_sine.toml")


def test_kp_5_makes_the_motion_mode_stable_as_docs_model_says(sine):
    """docs/model.md: kp = 5 /rad (kd unchanged) makes the pair stable (damping ratio 0.05);
    the default kp = 7 /rad leaves it at -0.03 (11.4 Hz)."""
    pytest.importorskip("control")
    from pamsim.interop.analyse import analyse_loop

    assert sine.controller.kd_s_per_rad == 0.085
    modes = {}
    for kp in (7.0, 5.0):
        report = analyse_loop(sine.with_values({"controller.kp_per_rad": kp}),
                              0.0).models["motion"].report
        modes[kp] = (report["stable"], report["least_damped_mode"])
    assert not modes[7.0][0] and modes[5.0][0]
    assert_stated("-0.03", modes[7.0][1]["damping_ratio"], "damping at kp = 7")
    assert_stated("11.4", modes[7.0][1]["frequency_hz"], "frequency at kp = 7")
    assert_stated("0.05", modes[5.0][1]["damping_ratio"], "damping at kp = 5")


def test_kp_5_keeps_every_table_ii_nrmse_under_the_papers():
    """docs/model.md: with kp = 5 /rad every Table II NRMSE stays under the paper's (gait
    8.8 %)."""
    from pamsim.studies.paper import PAPER_TABLE_II, paper_scenarios

    for name, scenario in paper_scenarios().items():
        nrmse = scenario.with_values({"controller.kp_per_rad": 5.0}).run().metrics().nrmse_pct
        assert nrmse < PAPER_TABLE_II[name][2], name
        if name == "gait":
            assert_stated("8.8", nrmse, "gait NRMSE at kp = 5")


def test_the_gaits_held_samples_floor():
    """docs/controllers.md: the staircase of the gait's 50 held samples is 1.04 deg RMSE
    (1.85 % of its span) from the smooth periodic curve through them, over the 10 s run."""
    import numpy as np
    from scipy.interpolate import CubicSpline

    from pamsim.references import GaitReference

    gait = GaitReference()
    samples, stride = np.radians(gait.samples_deg()), gait.stride_s
    n = samples.size
    smooth = CubicSpline((np.arange(n + 1) + 0.5) * stride / n, np.append(samples, samples[0]),
                         bc_type="periodic")
    t = np.arange(0.0, 10.0 + 5e-4, 1e-3)
    held = gait.sample(t)
    error = np.degrees(held - smooth(np.mod(t - 0.5 * stride / n, stride) + 0.5 * stride / n))
    rmse = math.sqrt(float(np.mean(error**2)))
    assert_stated("1.04", rmse, "the gait's floor")
    assert_stated("1.85", 100.0 * rmse / np.degrees(held.max() - held.min()), "in %")


def test_reachable_stiffness_as_docs_controllers_says():
    from pamsim import KneeParams
    from pamsim.controllers.stiffness import reachable_stiffness

    low, high = reachable_stiffness(KneeParams(valve={"layout": "3/3-pair"}))
    assert_stated("2.0", low, "lowest stiffness")
    assert_stated("97", high, "highest stiffness")
