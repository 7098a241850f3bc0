"""``pamsim compare`` on a plant scenario: controllers x references x cases of any plant.

A comparison file whose ``scenario`` is a plant scenario (:mod:`pamsim.scenarios.plant`, e.g.
the leg) compares as a knee comparison does (:mod:`pamsim.studies.compare`), with two
differences of form: a reference is a table of one shape per tracked coordinate, and a
case changes ``plant``, ``start`` or ``simulation`` (the knee's disturbances and model
mismatch are the knee's)::

    scenario = "../leg_gait.toml"

    [controllers]
    pid-joints = { kind = "pid-joints" }
    feedforward = { kind = "leg-feedforward" }

    [references.gait]                  # empty: the scenario's own references
    [references.slow]
    q_hip = { kind = "gait", column = "hip_flexion_r", stride_s = 2.2 }
    q_knee = { kind = "gait", column = "knee_angle_r", stride_s = 2.2 }
    q_ankle = { kind = "gait", column = "ankle_angle_r", stride_s = 2.2 }

    [cases.heavy]
    plant = { body_mass_kg = 90.0 }

``compare.csv`` has a row per run and tracked coordinate, and one more per run for their
aggregate (``coordinate = all``): RMSE and maximum error in the coordinate's display unit
(``unit``), NRMSE, the valves' saturation and the commands' RMS rate. ``compare.png``
draws each coordinate's NRMSE, ``compare_traces.png`` every controller's coordinates on
each reference, and ``winners/`` holds each (case, reference)'s scenario
with the lowest aggregate NRMSE.
"""
from __future__ import annotations

import csv
import io as _io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pamsim.config_io import ConfigError
from pamsim.metrics import command_rms_rate, saturation_share
from pamsim.scenarios import resolve_relative
from pamsim.scenarios.plant import PlantScenario, dump_plant_scenario, validate_plant_scenario
from pamsim.studies.compare import realtime_factor

COLUMNS = ("controller", "reference", "disturbance", "coordinate", "rmse", "max_abs_error",
           "unit", "nrmse_pct", "valve_saturation_pct", "air_use_NL", "command_rms_rate",
           "realtime_factor")
CASE_KEYS = ("plant", "start", "simulation")
#: Most samples of one trace kept for ``compare_traces.png``; most (reference, case) rows.
TRACE_POINTS, MAX_TRACE_ROWS = 4000, 6


@dataclass(frozen=True)
class PlantRun:
    """One controller on one reference in one case, of a plant scenario."""

    controller: str
    reference: str
    case: str
    scenario: PlantScenario


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and "kind" not in value:
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_plant_runs(spec, base: PlantScenario, folder: Path, source: str) -> list[PlantRun]:
    """Every run of a comparison on the plant scenario ``base``, each checked as ``pamsim
    run`` checks it (:func:`pamsim.checks.preflight.preflight_plant`).

    Raises
    ------
    ConfigError
        Naming, for each problem of a run, its controller, reference and case labels.
    """
    from pamsim.checks.preflight import preflight_plant
    from pamsim.studies.compare import CompareError, run_label

    base_data = base.model_dump(mode="json")
    runs, problems = [], []
    for case, changes in (spec.cases or {"none": {}}).items():
        unknown = set(changes) - set(CASE_KEYS)
        if unknown:
            problems.append(f"cases.{case}: unknown keys {sorted(unknown)}; allowed for a plant "
                            f"scenario: {', '.join(CASE_KEYS)}")
            continue
        for label, controller in spec.controllers.items():
            for ref_label, reference in spec.references.items():
                data = _merge(base_data, changes)
                data["controller"] = controller
                if reference:
                    data["reference"] = {
                        name: ({**table, "file": resolve_relative(table["file"], folder)}
                               if isinstance(table, dict) and isinstance(table.get("file"), str)
                               else table) for name, table in reference.items()}
                data["name"] = f"{label}-{ref_label}-{case}"
                where = run_label(label, ref_label, case)
                try:
                    scenario = validate_plant_scenario(data, source)
                    preflight_plant(scenario, source)
                except ConfigError as error:
                    problems += [f"{where}: {p}" for p in error.problems]
                    continue
                runs.append(PlantRun(label, ref_label, case, scenario))
    if problems:
        raise CompareError(source, list(dict.fromkeys(problems)))
    return runs


def _air_use(scenario, states, commands) -> float:
    """Air drawn from the supply over a run [NL, ISO 8778] by the plant's own rule (its
    module's ``air_drawn``); NaN for a plant that declares none."""
    from pamsim.app.air import KG_PER_NORMAL_LITRE
    from pamsim.run.simulation import plant_module_of

    module = plant_module_of(scenario.plant)
    rule = getattr(module, "air_drawn", None)
    if rule is None:
        return math.nan
    return float(np.sum(rule(states, commands, module.pack(scenario.plant)))) / KG_PER_NORMAL_LITRE


def run_plant_compare(runs: list[PlantRun], progress: bool = True) -> list[dict]:
    """Run every comparison on the batch engine, a group per controller kind and
    integration; rows of :data:`COLUMNS` (and ``failed``), a row per run and coordinate
    and one for their aggregate."""
    from tqdm import tqdm

    from pamsim.run.batch import simulate_batch
    from pamsim.run.result import coordinate_metrics

    groups: dict[tuple, list[int]] = {}
    for i, run in enumerate(runs):
        s = run.scenario.simulation
        groups.setdefault((s.duration_s, s.time_step_s, s.method, s.pressure_margin,
                           *run.scenario.batch_key()), []).append(i)
    rows: list[list[dict]] = [[] for _ in runs]
    bar = tqdm(total=len(runs), unit="run", disable=not progress, desc="compare")
    for indices in groups.values():
        scenarios = [runs[i].scenario for i in indices]
        first = scenarios[0].simulation
        try:
            for duration in (scenarios[0].controller.sample_period, first.duration_s):
                # one period first: the kernel is loaded before the batch is timed
                batch = simulate_batch(
                    [s.plant for s in scenarios], [s.controller for s in scenarios],
                    [s.references() for s in scenarios],
                    start=[s.start_values() for s in scenarios], duration=duration,
                    time_step=first.time_step_s, method=first.method,
                    pressure_margin=first.pressure_margin, trajectories=True)
        except Exception as error:  # the group's rows say why, the others still run
            for i in indices:
                rows[i] = [_row(runs[i], "all", failed=str(error) or type(error).__name__)]
            bar.update(len(indices))
            continue
        messages = iter(batch.messages)
        for j, i in enumerate(indices):
            run = runs[i]
            if batch.failed[j]:
                rows[i] = [_row(run, "all", failed=next(messages, "failed"))]
                continue
            spec = run.scenario.spec
            states, commands = batch.trajectories[j], batch.commands[j]
            used = commands[:, :run.scenario.plant_commands()]
            reference = run.scenario.references().rows(batch.time)
            extra = {"valve_saturation_pct": saturation_share(used),
                     "air_use_NL": _air_use(run.scenario, states, commands),
                     "command_rms_rate": command_rms_rate(batch.time, used),
                     "realtime_factor": realtime_factor(batch, j)}
            per = []
            for c, tracked in enumerate(spec.tracked):
                m = coordinate_metrics(reference[:, tracked.columns[0]],
                                       states[:, tracked.state], tracked.display_unit,
                                       tracked.display_scale)
                per.append(m)
                rows[i].append(_row(run, tracked.name, m.rmse, m.max_abs_error, m.unit,
                                    m.nrmse_pct, **extra))
            units = {m.unit for m in per}
            moving = [m.nrmse_pct for m in per if m.nrmse_pct is not None]
            rows[i].append(_row(run, "all", float(np.sqrt(np.mean([m.rmse ** 2 for m in per]))),
                                max(m.max_abs_error for m in per),
                                units.pop() if len(units) == 1 else "",
                                float(np.mean(moving)) if moving else None, **extra))
            stride = max(1, math.ceil(batch.time.size / TRACE_POINTS))
            rows[i][-1]["trace"] = (batch.time[::stride], {
                t.name: (t.display_scale * states[::stride, t.state],
                         t.display_scale * reference[::stride, t.columns[0]], t.display_unit)
                for t in spec.tracked})
        bar.update(len(indices))
    bar.close()
    return [row for run_rows in rows for row in run_rows]


def _row(run: PlantRun, coordinate: str, rmse=math.nan, max_abs_error=math.nan, unit="",
         nrmse_pct=None, valve_saturation_pct=math.nan, command_rms_rate=math.nan,
         air_use_NL=math.nan, realtime_factor=math.nan, failed="") -> dict:
    return {"controller": run.controller, "reference": run.reference, "disturbance": run.case,
            "coordinate": coordinate, "rmse": rmse, "max_abs_error": max_abs_error,
            "unit": unit, "nrmse_pct": math.nan if nrmse_pct is None else nrmse_pct,
            "valve_saturation_pct": valve_saturation_pct, "air_use_NL": air_use_NL,
            "command_rms_rate": command_rms_rate, "realtime_factor": realtime_factor,
            "failed": failed}


def plant_compare_csv(rows: list[dict]) -> str:
    """The rows as CSV; an empty cell where a metric does not apply (a failed run)."""
    buffer = _io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS + ("failed",))
    for row in rows:
        writer.writerow(["" if isinstance(v, float) and not math.isfinite(v) else
                         (f"{v:.6g}" if isinstance(v, float) else v)
                         for v in (row[c] for c in COLUMNS + ("failed",))])
    return buffer.getvalue()


def plant_winners(rows: list[dict]) -> dict[tuple[str, str], dict]:
    """The aggregate row of the lowest-NRMSE run of each (reference, case)."""
    best: dict[tuple[str, str], dict] = {}
    for row in rows:
        if row["coordinate"] != "all" or row["failed"] or not math.isfinite(row["nrmse_pct"]):
            continue
        key = (row["reference"], row["disturbance"])
        if key not in best or row["nrmse_pct"] < best[key]["nrmse_pct"]:
            best[key] = row
    return best


def plot_plant_compare(rows: list[dict], title: str):
    """Each coordinate's NRMSE [%] per run, as grouped bars (the aggregate hatched)."""
    from pamsim.plots import _figure

    runs = list(dict.fromkeys((r["controller"], r["reference"], r["disturbance"])
                              for r in rows))
    coordinates = list(dict.fromkeys(r["coordinate"] for r in rows if not r["failed"]))
    fig, ax = _figure(1, size=(max(6.0, 1.2 * len(runs) + 3.0), 4.2))
    axes = ax[0, 0]
    width = 0.8 / max(1, len(coordinates))
    by = {(r["controller"], r["reference"], r["disturbance"], r["coordinate"]): r for r in rows}
    for c, coordinate in enumerate(coordinates):
        values = [by.get((*run, coordinate), {}).get("nrmse_pct", math.nan) for run in runs]
        axes.bar(np.arange(len(runs)) + (c - (len(coordinates) - 1) / 2) * width, values,
                 width, label=coordinate, hatch="//" if coordinate == "all" else None,
                 color=f"C{c}")
    axes.set_xticks(np.arange(len(runs)), ["\n".join(run) for run in runs], fontsize=8)
    axes.set_ylabel("NRMSE [%]")
    axes.set_title(f"{title}: NRMSE per coordinate (gains and sizing as each field's source "
                   "says)", fontsize=10)
    axes.legend(fontsize=8)
    axes.grid(alpha=0.3, axis="y")
    return fig


def plot_plant_traces(rows: list[dict], title: str):
    """Every controller's coordinates over each (reference, case), on the reference: a row
    of panels per (reference, case) (the first :data:`MAX_TRACE_ROWS`), one per coordinate."""
    from pamsim.plots import _figure

    traced = [r for r in rows if r["coordinate"] == "all" and r.get("trace") is not None]
    pairs = list(dict.fromkeys((r["reference"], r["disturbance"]) for r in traced))
    pairs = pairs[:MAX_TRACE_ROWS] or [("", "")]
    names = list(traced[0]["trace"][1]) if traced else [""]
    fig, ax = _figure(len(pairs), len(names), size=(4.0 * len(names), 2.6 * len(pairs)),
                      sharex=False)
    for p, (reference, case) in enumerate(pairs):
        drawn = False
        for k, row in enumerate(r for r in traced if (r["reference"], r["disturbance"]) ==
                                (reference, case)):
            time, coordinates = row["trace"]
            for c, name in enumerate(names):
                value, target, unit = coordinates[name]
                if not drawn:
                    ax[p, c].plot(time, target, color="0.3", lw=1.2, label="reference")
                    ax[p, c].set_ylabel(f"{name} [{unit}]")
                    ax[p, c].set_title(f"{reference} / {case}", fontsize=9)
                ax[p, c].plot(time, value, f"C{k}--", lw=1.0, label=row["controller"])
            drawn = True
        for c in range(len(names)):
            ax[p, c].grid(alpha=0.3)
            ax[p, c].set_xlabel("time [s]")
    if traced:
        ax[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{title}: each controller on each reference", fontsize=10)
    return fig


def write_plant_compare(out: str | Path, runs: list[PlantRun], rows: list[dict],
                        title: str) -> list[Path]:
    """``compare.csv``, ``compare.png``, ``compare_traces.png`` and ``winners/*.toml``,
    each written atomically."""
    from pamsim.io import atomic_write_text, inside
    from pamsim.plots import save_figure
    from pamsim.studies.compare import winner_name

    out = Path(out)
    chosen = plant_winners(rows)
    by_label = {(r.controller, r.reference, r.case): r for r in runs}
    targets = {key: inside(out, "winners", winner_name(key[1], key[0])) for key in chosen}
    files = [atomic_write_text(out / "compare.csv", plant_compare_csv(rows))]
    files.append(save_figure(plot_plant_compare(rows, title), out / "compare.png"))
    files.append(save_figure(plot_plant_traces(rows, title), out / "compare_traces.png"))
    for (reference, case), row in chosen.items():
        scenario = by_label[(row["controller"], reference, case)].scenario
        header = (f"# Winner of {title!r} on reference {reference!r}, case {case!r}: lowest "
                  f"NRMSE ({row['nrmse_pct']:.4g} % over its coordinates), controller "
                  f"{row['controller']!r}; written by pamsim compare\n")
        files.append(atomic_write_text(targets[(reference, case)],
                                       header + dump_plant_scenario(scenario)))
    return files


__all__ = ["COLUMNS", "PlantRun", "load_plant_runs", "plant_compare_csv", "plant_winners",
           "plot_plant_compare", "plot_plant_traces", "run_plant_compare", "write_plant_compare"]
