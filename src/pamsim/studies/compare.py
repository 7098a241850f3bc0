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

Relative paths in the file (``scenario``, a reference's ``file``) resolve from the
file's folder, as in scenarios and sweeps. A ``scenario`` that is a plant scenario (the
leg, a plant of your own) is compared by :mod:`pamsim.studies.compare_plant`. Every run is checked before any is
integrated, as ``pamsim run`` checks a scenario (:func:`pamsim.checks.preflight.preflight`:
a controller that does not fit the valve layout, a start the muscles cannot hold, a
duration that is no whole number of control periods), each problem named by its
controller, reference and case; ``pamsim check`` runs the same checks on a
comparison file. :func:`compare_warnings` gives the reach warnings ``pamsim run``
prints, once per distinct warning with the runs it concerns. Then runs of one
controller kind and one kind of disturbance go to the batch engine together; a
group that fails is reported on its runs' rows and the others still finish.

The results are ``compare.csv`` (one row per run, its ``coordinate`` ``knee`` as a plant
scenario's rows name theirs, with Table II's metrics, the step
response, the valve's saturation, the air drawn from the supply, the command's
roughness and the oscillation verdict of :func:`pamsim.checks.diagnostics.oscillation`, the
one ``pamsim run`` reports), ``compare.png`` (NRMSE and air, as bars),
``compare_traces.png`` (every controller's angle over each reference and case,
overlaid on the reference) and, for each reference and case, the winner's scenario
(lowest RMSE) in ``winners/``, whose reference file is written relative to the
winners folder, so that ``pamsim run winners/<case>-<reference>.toml`` runs from any
folder. Each file is written whole (:func:`pamsim.io.atomic_write`) once every group
has run or failed.
"""
from __future__ import annotations

import csv
import io as _io
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from pamsim.config_io import read_toml
from pamsim.io import name_problem
from pamsim.metrics import (
    air_drawn,
    command_rms_rate,
    interval_openings,
    saturation_share,
    step_response,
)
from pamsim.params import Params, quantity
from pamsim.plants import knee
from pamsim.scenarios import (
    ConfigError,
    Scenario,
    describe_error,
    dump_scenario,
    load_scenario,
    resolve_relative,
    validate_scenario,
)
from pamsim.scenarios.plant import is_plant_scenario, load_plant_scenario
from pamsim.units import normal_litres

#: The tracked coordinate of every row: the knee's angle (a plant scenario's compare.csv has
#: a row per coordinate and ``all``, :mod:`pamsim.studies.compare_plant`).
COORDINATE = "knee"
COLUMNS = ("controller", "reference", "disturbance", "coordinate", "rmse_deg", "mae_deg", "nrmse_pct",
           "overshoot_deg", "settling_s", "valve_saturation_pct", "air_use_NL",
           "command_rms_rate", "oscillating", "ripple_hz", "ripple_deg", "realtime_factor")
#: Most samples of one angle trace kept for ``compare_traces.png``.
TRACE_POINTS = 4000
#: Most (reference, case) panels of ``compare_traces.png``; the first ones are drawn (every
#: run's figures are in ``compare.csv``).
MAX_TRACE_PANELS = 24


class CompareError(ConfigError):
    """An invalid comparison file."""

    kind = "comparison file"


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
    return load_compare_spec(path)[1]


def load_compare_spec(path: str | Path) -> tuple[CompareSpec, list[Run]]:
    """The comparison file's table and its runs, every run checked as ``pamsim run``
    checks a scenario before integrating (:func:`pamsim.checks.preflight.preflight`).

    Raises
    ------
    ConfigError
        Naming the file and, for each problem of a run, its controller, reference and
        case labels.
    """
    from pamsim.checks.preflight import preflight

    path = Path(path)
    source = str(path)
    data = read_toml(path, CompareError)
    try:
        spec = CompareSpec.model_validate(data)
    except ValidationError as error:
        raise CompareError(source, [describe_error(e, CompareSpec) for e in error.errors()]) \
            from None
    label_problems = _label_problems(spec)
    if label_problems:
        raise CompareError(source, label_problems)
    base = Scenario()
    if spec.scenario is not None:
        base_path = Path(resolve_relative(spec.scenario, path.parent))
        try:
            if is_plant_scenario(read_toml(base_path, CompareError)):
                from pamsim.studies.compare_plant import load_plant_runs

                plant = load_plant_scenario(base_path)
                return spec, load_plant_runs(spec, plant, path.parent, source)
            base = load_scenario(base_path)
        except CompareError:
            raise
        except ConfigError as error:
            raise CompareError(source, [f"scenario = {spec.scenario!r} ({base_path}): {p}"
                                        for p in error.problems]) from None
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
                where = run_label(label, ref_label, case)
                try:
                    scenario = validate_scenario(data, source)
                    preflight(scenario, source)
                except ConfigError as error:
                    problems += [f"{where}: {p}" for p in error.problems]
                    continue
                runs.append(Run(label, ref_label, case, scenario))
    if problems:
        raise CompareError(source, list(dict.fromkeys(problems)))
    return spec, runs


def counts_text(runs: list[Run]) -> str:
    """``"5 controllers x 7 references x 1 case"``: the shape of a comparison."""
    parts = []
    for name in ("controller", "reference", "case"):
        n = len(dict.fromkeys(getattr(r, name) for r in runs))
        parts.append(f"{n} {name}{'' if n == 1 else 's'}")
    return " x ".join(parts)


def run_label(controller: str, reference: str, case: str) -> str:
    """How messages name one run: its three labels, as the file's tables hold them."""
    return f"controllers.{controller} / references.{reference} / cases.{case}"


def compare_warnings(runs: list[Run]) -> list[str]:
    """The reach warnings ``pamsim run`` prints (:func:`pamsim.checks.diagnostics.reference_warnings`),
    once per distinct warning, each with the runs it concerns.

    The reach depends on the plant (the case) and the reference, not on the controller,
    so a warning names the reference and case, and the controllers only where not
    every one is concerned.
    """
    from pamsim.checks.diagnostics import reference_warnings

    runs = [r for r in runs if isinstance(r, Run)]  # a plant scenario's runs have none yet
    controllers = list(dict.fromkeys(r.controller for r in runs))
    found: dict[str, dict[tuple[str, str], list[str]]] = {}
    cache: dict[tuple, list[str]] = {}
    for run in runs:
        key = (run.case, run.reference, run.scenario.controller.sample_period)
        if key not in cache:
            cache[key] = reference_warnings(run.scenario)
        for text in cache[key]:
            found.setdefault(text, {}).setdefault((run.reference, run.case), []).append(
                run.controller)
    out = []
    for text, pairs in found.items():
        where = []
        for (reference, case), names in pairs.items():
            who = "" if names == controllers else f" ({', '.join(names)})"
            where.append(f"references.{reference} / cases.{case}{who}")
        out.append(f"{'; '.join(where)}: {text}")
    return out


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
    """Run every comparison on the batch engine; one row of :data:`COLUMNS` per run.

    A group of runs (one controller kind, one kind of disturbance) whose batch fails
    as a whole (an error before or while integrating) does not stop the others: each
    of its rows says so in ``failed``, as does a run that fails on its own. A row of a
    finished run also holds its angle trace under ``"trace"`` (time [s], angle [deg],
    at most :data:`TRACE_POINTS` samples), for :func:`plot_traces`.
    """
    from tqdm import tqdm

    from pamsim.run.batch import simulate_batch

    rows: list[dict | None] = [None] * len(runs)
    traced = set(traced_pairs(runs))
    bar = tqdm(total=len(runs), unit="run", disable=not progress, desc="compare")
    for indices in _batches(runs).values():
        scenarios = [runs[i].scenario for i in indices]
        first = scenarios[0].simulation
        try:
            for duration in (scenarios[0].controller.sample_period, first.duration_s):
                # one period first: the kernel is loaded (or compiled) before the batch is
                # timed, so that its real-time factor is the runs' alone
                batch = simulate_batch(
                    [s.plant for s in scenarios], [s.controller for s in scenarios],
                    [s.reference for s in scenarios], start=[s.start for s in scenarios],
                    duration=duration, time_step=first.time_step_s, method=first.method,
                    pressure_margin=first.pressure_margin, trajectories=True,
                    models=[s.controller_model() for s in scenarios],
                    disturbances=[s.active_disturbances() for s in scenarios])
        except Exception as error:  # any: the group's rows say why, the others still run
            for j, i in enumerate(indices):
                rows[i] = _failed_row(runs[i], _group_failure(error, runs, indices, j))
        else:
            for j, i in enumerate(indices):
                rows[i] = metrics_row(runs[i], batch, j,
                               trace=(runs[i].reference, runs[i].case) in traced)
        bar.update(len(indices))
    bar.close()
    return rows


def traced_pairs(runs: list[Run]) -> list[tuple[str, str]]:
    """The (reference, case) pairs ``compare_traces.png`` draws, in order: case by case,
    at most :data:`MAX_TRACE_PANELS`."""
    cases = list(dict.fromkeys(r.case for r in runs))
    references = list(dict.fromkeys(r.reference for r in runs))
    return [(reference, case) for case in cases for reference in references][:MAX_TRACE_PANELS]


def _group_failure(error: Exception, runs: list[Run], indices: list[int], j: int) -> str:
    """What a run's row says when its whole batch failed: the error, with the batch's
    "run <k>" replaced by that run's labels."""
    text = str(error) or type(error).__name__

    def label(match):
        k = int(match.group(1))
        if 0 <= k < len(indices):
            r = runs[indices[k]]
            return f"{run_label(r.controller, r.reference, r.case)}: "
        return match.group(0)

    text = re.sub(r"\brun (\d+): ", label, text)
    kind = runs[indices[j]].scenario.controller.kind
    return (f"its batch of {len(indices)} run(s) of controller kind {kind!r} failed before "
            f"finishing: {text}")


def _failed_row(run: Run, message: str) -> dict:
    row = {"controller": run.controller, "reference": run.reference, "disturbance": run.case,
           "coordinate": COORDINATE}
    return {**row, **{c: math.nan for c in COLUMNS[4:]}, "oscillating": None,
            "failed": message}


def _run_message(batch, j: int) -> str:
    """The batch's message on its failed run ``j``, without the batch's run index."""
    k = int(np.count_nonzero(batch.failed[:j]))  # messages list the failed runs in order
    message = batch.messages[k] if k < len(batch.messages) else "failed"
    return re.sub(r"^run \d+: ", "", message)


def metrics_row(run: Run, batch, j: int, trace: bool = False) -> dict:
    """The row of ``run``, the ``j``-th of ``batch`` (run with trajectories): the columns of
    :data:`COLUMNS` (tracking, step response, saturation, air drawn by
    :func:`pamsim.metrics.air_drawn`, command rate, the oscillation verdict of
    :func:`pamsim.checks.diagnostics.oscillation`); with ``trace``, its angle trace too.
    ``pamsim sweep`` reads its rows from here too."""
    from pamsim.checks.diagnostics import oscillation

    if batch.failed[j]:
        return _failed_row(run, _run_message(batch, j))
    row = {"controller": run.controller, "reference": run.reference, "disturbance": run.case,
           "coordinate": COORDINATE}
    time = batch.time
    states, commands = batch.trajectories[j], batch.commands[j]
    reference = run.scenario.reference.sample(time)
    verdict = oscillation(time, reference, states[:, 0], commands[:, 0])
    stride = max(1, math.ceil(time.size / TRACE_POINTS))
    overshoot, settling = step_response(time, reference, states[:, 0])
    two = run.scenario.plant.valve.layout == "3/3-pair"
    used = commands if two else commands[:, :1]
    valve = states[:, knee.VALVE:knee.VALVE_2 + 1]
    openings = interval_openings(valve[:-1], valve[1:], commands[:-1],
                                 run.scenario.plant.valve.bandwidth_hz is not None)
    flexor, extensor = air_drawn(states[:, knee.AIR_FLEXOR:knee.AIR_EXTENSOR + 1], openings, two)
    rmse_deg, mae_deg, nrmse_pct = (float(v) for v in batch.metrics[j])
    return {**row, "rmse_deg": rmse_deg, "mae_deg": mae_deg, "nrmse_pct": nrmse_pct,
            "overshoot_deg": overshoot, "settling_s": settling,
            "valve_saturation_pct": saturation_share(used),
            "air_use_NL": normal_litres(flexor + extensor),
            "command_rms_rate": command_rms_rate(time, used),
            "oscillating": verdict.oscillating if verdict.judged else None,
            "ripple_hz": (verdict.frequency_hz if verdict.oscillating else math.nan),
            "ripple_deg": (verdict.ripple_deg if verdict.oscillating else math.nan),
            "realtime_factor": realtime_factor(batch, j),
            "failed": "",
            "trace": (time[::stride], np.degrees(states[::stride, 0])) if trace else None}


def realtime_factor(batch, j: int) -> float:
    """Seconds simulated per second of one thread for run ``j`` of ``batch``: its share of
    the batch's wall time on one thread (:attr:`~pamsim.run.batch.BatchResult.run_seconds`);
    a Python policy's, its own run's. Above 1: faster than real time."""
    seconds = None if batch.run_seconds is None else float(batch.run_seconds[j])
    duration = float(batch.time[-1] - batch.time[0])
    return duration / seconds if seconds and seconds > 0.0 else math.nan


def compare_csv(rows: list[dict]) -> str:
    """The rows as CSV (empty cells where a metric does not apply: no step, a failed run,
    no oscillation; ``oscillating`` is True or False, empty for a run too short to judge
    or failed)."""
    buffer = _io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS + ("failed",))
    for row in rows:
        cells = []
        for c in COLUMNS + ("failed",):
            value = row.get(c)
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
        shown = [r["nrmse_pct"] for r in rows if r["disturbance"] == case]
        if any(math.isfinite(v) and v > 0.0 for v in shown):
            axes[0, c].set_yscale("log")
        else:  # every run of the case failed (or tracked perfectly): nothing on a log axis
            axes[0, c].text(0.5, 0.5, "no finished run", transform=axes[0, c].transAxes,
                            ha="center", va="center")
        axes[0, c].set_title(f"case: {case}")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{title}: gains are pamsim's defaults, not the paper's (it gives none)",
                 fontsize=10)
    return fig


def plot_traces(runs: list[Run], rows: list[dict], title: str):
    """Every controller's joint angle over each reference and case, overlaid on the reference.

    One panel per (reference, case): the angle [deg] against time [s], the reference in
    grey and each controller in its colour (the same in every panel), and below it the
    tracking error ``reference - angle`` [deg], where the controllers differ visibly.
    The legend gives each controller's NRMSE; a failed run is named there. Gains are
    pamsim's defaults, as the title says. At most :data:`MAX_TRACE_PANELS` panels are
    drawn (:func:`traced_pairs`), the title saying so when there are more.
    """
    from matplotlib.figure import Figure

    cases = list(dict.fromkeys(r.case for r in runs))
    references = list(dict.fromkeys(r.reference for r in runs))
    controllers = list(dict.fromkeys(r.controller for r in runs))
    colours = {name: f"C{k % 10}" for k, name in enumerate(controllers)}
    panels = traced_pairs(runs)
    cases = list(dict.fromkeys(case for _, case in panels))
    columns = len(cases) if len(cases) > 1 else min(2, len(panels))
    lines = math.ceil(len(panels) / columns)
    fig = Figure(figsize=(7.5 * columns, 3.6 * lines + 0.8), layout="constrained")
    grid = fig.add_gridspec(2 * lines, columns, height_ratios=[2.2, 1.0] * lines)
    for k, (reference, case) in enumerate(panels):
        line, column = (k % lines, k // lines) if len(cases) > 1 else divmod(k, columns)
        ax = fig.add_subplot(grid[2 * line, column])
        error_ax = fig.add_subplot(grid[2 * line + 1, column], sharex=ax)
        shown_reference = False
        for i, run in enumerate(runs):
            if (run.reference, run.case) != (reference, case):
                continue
            row = rows[i]
            trace = row.get("trace")
            if trace is None:
                why = "failed" if row.get("failed") else "no trace"
                ax.plot([], [], color=colours[run.controller], lw=1.0,
                        label=f"{run.controller} ({why})")
                continue
            time, angle = trace
            wanted = np.degrees(run.scenario.reference.sample(time))
            if not shown_reference:
                ax.plot(time, wanted, color="0.55", lw=2.2, label="reference", zorder=1)
                shown_reference = True
            ax.plot(time, angle, color=colours[run.controller], lw=1.0, zorder=2,
                    label=f"{run.controller} (NRMSE {row['nrmse_pct']:.3g} %)")
            error_ax.plot(time, wanted - angle, color=colours[run.controller], lw=0.8)
        ax.set_title(f"reference: {reference}, case: {case}", fontsize=9)
        ax.set_ylabel("knee angle [deg]")
        ax.tick_params(labelbottom=False)
        error_ax.set_ylabel("error [deg]")
        error_ax.set_xlabel("time [s]")
        for a in (ax, error_ax):
            a.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    total = len(references) * len(dict.fromkeys(r.case for r in runs))
    more = (f" (the first {len(panels)} of {total} reference x case pairs; compare.csv holds "
            "every run)" if total > len(panels) else "")
    fig.suptitle(f"{title}: joint angle of every controller against the reference, and its "
                 f"error{more}; gains are pamsim's defaults, not the paper's (it gives none)",
                 fontsize=10)
    return fig


def _portable(text: str, scenario: Scenario, folder: Path) -> str:
    """The dumped ``text`` of ``scenario`` with its reference's file relative to ``folder``
    (where the dump is written, and from where :func:`load_scenario` resolves it), and a
    comment giving the absolute path; unchanged where no relative path reaches the file
    (another drive on Windows)."""
    from pamsim.scenarios import toml_value

    file = getattr(scenario.reference, "file", None)
    if not isinstance(file, str):
        return text
    try:
        relative = os.path.relpath(os.path.abspath(file), os.path.abspath(folder))
    except ValueError:
        return text
    lines, section, done = text.split("\n"), None, False
    for k, line in enumerate(lines):
        if line.startswith("["):
            section = line.split("]")[0] + "]"
        elif section == "[reference]" and line.startswith(f"file = {toml_value(file)}"):
            rest = line[len(f"file = {toml_value(file)}"):]
            note = f"relative to this file's folder: {os.path.abspath(file)}"
            lines[k] = (f"file = {toml_value(relative)}"
                        + (f"{rest}; {note}" if "#" in rest else f"  # {note}"))
            done = True
    return "\n".join(lines) if done else text


def write_compare(out: str | Path, runs: list[Run], rows: list[dict], title: str) -> list[Path]:
    """``compare.csv``, ``compare.png``, ``compare_traces.png`` and ``winners/*.toml``,
    each written atomically; failed runs are rows that say why, and win nothing."""
    from pamsim.io import atomic_write_text, inside
    from pamsim.plots import save_figure

    out = Path(out)
    chosen = winners(runs, rows)
    targets = {key: inside(out, "winners", winner_name(key[1], key[0])) for key in chosen}
    files = [atomic_write_text(out / "compare.csv", compare_csv(rows))]
    files.append(save_figure(plot_compare(rows, title), out / "compare.png"))
    files.append(save_figure(plot_traces(runs, rows, title), out / "compare_traces.png"))
    for (reference, case), i in chosen.items():
        row = rows[i]
        target = targets[(reference, case)]
        header = (f"# Winner of {title!r} on reference {reference!r}, case {case!r}: lowest "
                  f"RMSE ({row['rmse_deg']:.4g} deg, NRMSE {row['nrmse_pct']:.4g} %), "
                  f"controller {row['controller']!r}; written by pamsim compare\n")
        scenario = runs[i].scenario
        text = _portable(dump_scenario(scenario), scenario, target.parent)
        files.append(atomic_write_text(target, header + text))
    return files


def check_out(out: str | Path) -> Path:
    """``--out`` as a folder to write into; refused at once if it is an existing file."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    return out


__all__ = ["COLUMNS", "CompareError", "CompareSpec", "MAX_TRACE_PANELS", "Run", "check_out",
           "compare_csv", "compare_warnings", "counts_text", "load_compare", "load_compare_spec",
           "metrics_row",
           "plot_compare", "plot_traces", "run_compare", "run_label", "traced_pairs",
           "winner_name", "winners", "write_compare"]
