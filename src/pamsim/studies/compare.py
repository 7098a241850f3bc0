"""``pamsim compare``: every chosen controller on every reference and disturbance case.

A comparison file names a base scenario, the controllers (each a ``[controller]``
table under its own label), the references and the cases (each a set of
changes to the plant, its disturbances and the controller's model)::

    scenario = "../knee_sine.toml"        # optional: the base (default: the paper's knee)

    [controllers]
    pid = { kind = "pid" }
    sliding-mode = { kind = "sliding-mode" }

    [references]
    sine = { kind = "sine" }
    gait = { kind = "gait" }

    [cases.robust]                        # optional: none means one undisturbed case
    plant = { joint = { payload_kg = 1.2 } }
    disturbances = { torque = { kind = "stance", torque_Nm = 5.0 } }
    model = { values = { "joint.payload_kg" = 1.0 } }

Every run is checked before any is integrated, then runs of one controller kind
and one kind of disturbance go to the batch engine together. The results are
``compare.csv`` (one row per run, with Table II's metrics, the step response, the
valve's saturation, the air drawn from the supply and the command's roughness),
``compare.png`` and, for each reference and case, the winner's scenario (lowest
RMSE) in ``winners/``; all written only when every run has finished.
"""
from __future__ import annotations

import csv
import io as _io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from pamsim.config_io import read_toml
from pamsim.io import name_problem
from pamsim.metrics import air_drawn, command_rms_rate, saturation_share, step_response
from pamsim.params import Params, quantity
from pamsim.scenarios import (
    ConfigError,
    Scenario,
    describe_error,
    dump_scenario,
    load_scenario,
    resolve_relative,
    validate_scenario,
)
from pamsim.units import normal_litres

COLUMNS = ("controller", "reference", "disturbance", "rmse_deg", "mae_deg", "nrmse_pct",
           "overshoot_deg", "settling_s", "valve_saturation_pct", "air_use_NL",
           "command_rms_rate")


class CompareSpec(Params):
    """A comparison file (see the module docstring)."""

    name: str = quantity("compare", "-", "Name of the comparison", "user", max_length=200)
    scenario: str | None = quantity(None, "-", "Base scenario file (relative to this file); "
                                    "empty for the paper's knee", "user", max_length=4096)
    controllers: dict[str, dict] = quantity(..., "-", "Controllers by label", "user",
                                            min_length=1, max_length=50)
    references: dict[str, dict] = quantity(..., "-", "References by label", "user",
                                           min_length=1, max_length=50)
    cases: dict[str, dict] = quantity({}, "-", "Disturbance cases by label (none: undisturbed)",
                                      "user", max_length=50)


@dataclass(frozen=True)
class Run:
    """One controller on one reference in one case."""

    controller: str
    reference: str
    case: str
    scenario: Scenario


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_compare(path: str | Path) -> list[Run]:
    """Read a comparison file and build (and check) every run; ConfigError names the file."""
    path = Path(path)
    source = str(path)
    data = read_toml(path)
    try:
        spec = CompareSpec.model_validate(data)
    except ValidationError as error:
        raise ConfigError(source, [describe_error(e, CompareSpec) for e in error.errors()]) \
            from None
    label_problems = _label_problems(spec)
    if label_problems:
        raise ConfigError(source, label_problems)
    base = Scenario()
    if spec.scenario is not None:
        base_path = (path.parent / spec.scenario)
        base = load_scenario(base_path)
    base_data = base.model_dump(exclude_none=True)
    cases = spec.cases or {"none": {}}
    runs, problems = [], []
    for case, changes in cases.items():
        unknown = set(changes) - {"plant", "disturbances", "model", "start", "simulation"}
        if unknown:
            problems.append(f"cases.{case}: unknown keys {sorted(unknown)}; allowed: plant, "
                            "disturbances, model, start, simulation")
            continue
        for label, controller in spec.controllers.items():
            for ref_label, reference in spec.references.items():
                data = _merge(base_data, changes)
                data["controller"] = controller
                data["reference"] = _resolved_reference(reference, path.parent)
                data["name"] = f"{label}-{ref_label}-{case}"
                try:
                    scenario = validate_scenario(data, source)
                except ConfigError as error:
                    where = f"controllers.{label} / references.{ref_label} / cases.{case}"
                    problems += [f"{where}: {p}" for p in error.problems]
                    continue
                runs.append(Run(label, ref_label, case, scenario))
    if problems:
        raise ConfigError(source, sorted(set(problems)))
    return runs


def _label_problems(spec: CompareSpec) -> list[str]:
    """Labels name the winners' files: each must be a safe name, and no two
    (case, reference) pairs may name the same file (compared without case, as
    macOS and Windows do)."""
    problems = []
    for table in ("controllers", "references", "cases"):
        for label in getattr(spec, table):
            problem = name_problem(label)
            if problem is not None:
                problems.append(f"{table}: the label {problem}")
    if problems:
        return problems
    seen: dict[str, str] = {}
    for case in spec.cases or {"none": {}}:
        for reference in spec.references:
            name = winner_name(case, reference)
            where = f"cases.{case} / references.{reference}"
            if name.lower() in seen:
                problems.append(f"{where}: writes the same winners file {name!r} as "
                                f"{seen[name.lower()]}; rename one of the labels")
            seen.setdefault(name.lower(), where)
    return problems


def winner_name(case: str, reference: str) -> str:
    """The file name of a (case, reference) winner's scenario in ``winners/``."""
    return f"{case}-{reference}.toml"


def _resolved_reference(reference: dict, folder: Path) -> dict:
    """A reference table whose ``file`` is resolved from the comparison file's folder."""
    if isinstance(reference, dict) and isinstance(reference.get("file"), str):
        return {**reference, "file": resolve_relative(reference["file"], folder)}
    return reference


def _batches(runs: list[Run]) -> dict[tuple, list[int]]:
    groups: dict[tuple, list[int]] = {}
    for i, run in enumerate(runs):
        s = run.scenario.simulation
        key = (s.duration_s, s.time_step_s, s.method, s.pressure_margin,
               *run.scenario.batch_key())
        groups.setdefault(key, []).append(i)
    return groups


def run_compare(runs: list[Run], progress: bool = True) -> list[dict]:
    """Run every comparison on the batch engine; one row of :data:`COLUMNS` per run."""
    from tqdm import tqdm

    from pamsim.batch import simulate_batch

    rows: list[dict | None] = [None] * len(runs)
    bar = tqdm(total=len(runs), unit="run", disable=not progress, desc="compare")
    for indices in _batches(runs).values():
        scenarios = [runs[i].scenario for i in indices]
        first = scenarios[0].simulation
        batch = simulate_batch(
            [s.plant for s in scenarios], [s.controller for s in scenarios],
            [s.reference for s in scenarios], start=[s.start for s in scenarios],
            duration=first.duration_s, time_step=first.time_step_s, method=first.method,
            pressure_margin=first.pressure_margin, trajectories=True,
            models=[s.controller_model() for s in scenarios],
            disturbances=[s.active_disturbances() for s in scenarios])
        for j, i in enumerate(indices):
            rows[i] = _row(runs[i], batch, j)
        bar.update(len(indices))
    bar.close()
    return rows


def _row(run: Run, batch, j: int) -> dict:
    row = {"controller": run.controller, "reference": run.reference, "disturbance": run.case}
    if batch.failed[j]:
        return {**row, **{c: math.nan for c in COLUMNS[3:]}, "failed": batch.messages[j]}
    time = batch.time
    states, commands = batch.trajectories[j], batch.commands[j]
    reference = run.scenario.reference.sample(time)
    overshoot, settling = step_response(time, reference, states[:, 0])
    two = run.scenario.plant.valve.layout == "3/3-pair"
    used = commands if two else commands[:, :1]
    if run.scenario.plant.valve.bandwidth_hz is not None:
        openings = 0.5 * (states[:-1, 6:8] + states[1:, 6:8])
    else:
        openings = commands[:-1]
    second = openings[:, 1] if two else -openings[:, 0]
    flexor, extensor = air_drawn(states[:, 4], states[:, 5], openings[:, 0], second)
    rmse_deg, mae_deg, nrmse_pct = (float(v) for v in batch.metrics[j])
    return {**row, "rmse_deg": rmse_deg, "mae_deg": mae_deg, "nrmse_pct": nrmse_pct,
            "overshoot_deg": overshoot, "settling_s": settling,
            "valve_saturation_pct": saturation_share(used),
            "air_use_NL": normal_litres(flexor + extensor),
            "command_rms_rate": command_rms_rate(time, used), "failed": ""}


def compare_csv(rows: list[dict]) -> str:
    """The rows as CSV (empty cells where a metric does not apply: no step, a failed run)."""
    buffer = _io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS + ("failed",))
    for row in rows:
        cells = []
        for c in COLUMNS + ("failed",):
            value = row[c]
            if isinstance(value, float):
                value = "" if not math.isfinite(value) else f"{value:.6g}"
            cells.append(value)
        writer.writerow(cells)
    return buffer.getvalue()


def winners(runs: list[Run], rows: list[dict]) -> dict[tuple[str, str], int]:
    """Index of the lowest-RMSE run of each (reference, case)."""
    best: dict[tuple[str, str], int] = {}
    for i, row in enumerate(rows):
        if not math.isfinite(row["rmse_deg"]):
            continue
        key = (row["reference"], row["disturbance"])
        if key not in best or row["rmse_deg"] < rows[best[key]]["rmse_deg"]:
            best[key] = i
    return best


def plot_compare(rows: list[dict], title: str):
    """NRMSE and air use of every controller on every reference, one panel per case."""
    from matplotlib.figure import Figure

    cases = list(dict.fromkeys(r["disturbance"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    references = list(dict.fromkeys(r["reference"] for r in rows))
    fig = Figure(figsize=(4.5 * len(cases) + 1, 6.5), constrained_layout=True)
    axes = fig.subplots(2, len(cases), squeeze=False)
    width = 0.8 / len(controllers)
    for c, case in enumerate(cases):
        for k, name in enumerate(controllers):
            by_ref = {r["reference"]: r for r in rows
                      if r["disturbance"] == case and r["controller"] == name}
            x = np.arange(len(references)) + (k - (len(controllers) - 1) / 2) * width
            for row_axis, metric in ((0, "nrmse_pct"), (1, "air_use_NL")):
                values = [by_ref[ref][metric] if ref in by_ref else np.nan for ref in references]
                axes[row_axis, c].bar(x, values, width, label=name)
        for row_axis, label in ((0, "NRMSE [%] (log)"), (1, "air drawn [NL]")):
            ax = axes[row_axis, c]
            ax.set_xticks(np.arange(len(references)), references)
            ax.set_ylabel(label)
            ax.grid(axis="y", alpha=0.3)
        axes[0, c].set_yscale("log")
        axes[0, c].set_title(f"case: {case}")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{title}: gains are pamsim's defaults, not the paper's (it gives none)",
                 fontsize=10)
    return fig


def write_compare(out: str | Path, runs: list[Run], rows: list[dict], title: str) -> list[Path]:
    """``compare.csv``, ``compare.png`` and ``winners/*.toml``, each written atomically."""
    from pamsim.io import atomic_write_text, inside
    from pamsim.plots import save_figure

    out = Path(out)
    files = [atomic_write_text(out / "compare.csv", compare_csv(rows))]
    files.append(save_figure(plot_compare(rows, title), out / "compare.png"))
    for (reference, case), i in winners(runs, rows).items():
        row = rows[i]
        header = (f"# Winner of {title!r} on reference {reference!r}, case {case!r}: lowest "
                  f"RMSE ({row['rmse_deg']:.4g} deg, NRMSE {row['nrmse_pct']:.4g} %), "
                  f"controller {row['controller']!r}; written by pamsim compare\n")
        text = header + dump_scenario(runs[i].scenario)
        files.append(atomic_write_text(inside(out, "winners", winner_name(case, reference)),
                                       text))
    return files


def check_out(out: str | Path) -> Path:
    """``--out`` as a folder to write into; refused at once if it is an existing file."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    return out


__all__ = ["COLUMNS", "CompareSpec", "Run", "check_out", "compare_csv", "load_compare",
           "plot_compare", "run_compare", "winner_name", "winners", "write_compare"]
