"""Command line: thin subcommands over the library.

Exit status: 0 success, 2 invalid input (scenario, file, option), 3 numerical
failure of a simulation. Errors are one readable message, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from pamsim.io import check_out_folder

EXIT_INPUT, EXIT_NUMERICAL = 2, 3


def _warn(lines) -> None:
    for line in lines:
        print(f"pamsim: warning: {line}", file=sys.stderr)


def _cmd_run(args) -> int:
    from pamsim.checks.diagnostics import loop_health, reachable_range, reference_warnings
    from pamsim.checks.files import file_kind, refuse_other_kind
    from pamsim.checks.preflight import preflight
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.scenarios import load_scenario

    if file_kind(args.scenario) == "plant":
        return _run_plant(args)
    refuse_other_kind(args.scenario, "knee")
    scenario = load_scenario(args.scenario)
    preflight(scenario, str(args.scenario))
    warnings = reference_warnings(scenario)
    _warn(warnings)
    result = scenario.run(engine=args.engine)
    metrics = result.metrics()
    health = loop_health(result, scenario.controller)
    _warn(health.warnings())
    warnings += health.warnings()
    figure = result.plot(title=f"{scenario.name}: NRMSE {metrics.nrmse_text()}")
    out = Path(args.out)
    low, high = reachable_range(scenario.plant)
    summary = {"scenario": scenario.name, "engine": args.engine, **metrics.as_dict(),
               **health.as_dict(),
               "reachable_range_deg": [math.degrees(low), math.degrees(high)],
               "warnings": warnings, "stats": result.stats}
    result.to_csv(out / "timeseries.csv")
    atomic_write_text(out / "metrics.json", json_text(summary))
    save_figure(figure, out / "figure.png")
    print(f"{scenario.name}: RMSE {metrics.rmse_deg:.3f} deg, max |e| {metrics.mae_deg:.3f} deg, "
          f"NRMSE {metrics.nrmse_text()}  -> {out}/timeseries.csv, metrics.json, figure.png")
    return 0


def _run_plant(args) -> int:
    """``pamsim run`` on a plant scenario: a plant of your own (:mod:`pamsim.scenarios.plant`)."""
    from pamsim.checks.preflight import preflight_plant
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.scenarios.plant import load_plant_scenario

    scenario = load_plant_scenario(args.scenario)
    preflight_plant(scenario, str(args.scenario))
    result = scenario.run(engine=args.engine)
    metrics = result.metrics()
    out = Path(args.out)
    figure = result.plot(title=f"{scenario.name}: NRMSE {metrics.nrmse_text()}")
    summary = {"scenario": scenario.name, "plant": scenario.spec.kind, "engine": args.engine,
               **metrics.as_dict(), "stats": result.stats}
    air = result.air_drawn()
    if air is not None:  # ISO 8778 normal litres, as the knee's
        from pamsim.app.air import KG_PER_NORMAL_LITRE

        summary["air_used_NL"] = float(sum(air)) / KG_PER_NORMAL_LITRE
    from pamsim.io import inside, name_problem
    from pamsim.run.simulation import plant_module_of

    extra = getattr(plant_module_of(scenario.plant), "extra_figures", None)
    figures = {"figure.png": figure, **(extra(result) if extra is not None else {})}
    for name in figures:  # a plant module's names: checked as user text, before any write
        problem = name_problem(name) or (None if name.endswith(".png") else
                                         f"{name!r} is not a .png file name")
        if problem is not None:
            raise ValueError(f"plant {scenario.spec.kind!r}: extra_figures: {problem}")
    result.to_csv(out / "timeseries.csv")
    atomic_write_text(out / "metrics.json", json_text(summary))
    for name, fig in figures.items():
        save_figure(fig, inside(out, name))
    per = "; ".join(f"{name}: RMSE {m.rmse:.4g} {m.unit}, max |e| {m.max_abs_error:.4g} {m.unit}"
                    for name, m in metrics.coordinates.items())
    print(f"{scenario.name}: {per}; NRMSE {metrics.nrmse_text()}  -> {out}/timeseries.csv, "
          f"metrics.json, {', '.join(figures)}")
    return 0


def _cmd_paper(args) -> int:
    from pamsim.studies.paper import TRAJECTORIES, run_paper

    run = run_paper(args.out)
    print(f"{'trajectory':<10} {'RMSE deg':>9} {'max|e| deg':>11} {'NRMSE %':>8}")
    for name in TRAJECTORIES:
        m = run.metrics[name]
        print(f"{name:<10} {m.rmse_deg:9.3f} {m.mae_deg:11.3f} {m.nrmse_pct:8.3f}")
    print(f"wrote {len(run.files)} files to {Path(args.out)}/ in {run.seconds:.1f} s: "
          + ", ".join(f.name for f in run.files))
    return 0


def _cmd_check(args) -> int:
    from pamsim.checks.files import check_file

    report = check_file(args.scenario)
    summary = report.summary
    if report.kind == "knee" and "pamsim run" not in summary:
        from pamsim.checks.files import RUN_COMMANDS

        summary += f" (run it with `{RUN_COMMANDS['knee'].format(path=args.scenario)}`)"
    print(summary)
    _warn(report.warnings)
    return 0


def _cmd_defaults(args) -> int:
    from pamsim.scenarios import dump_defaults

    if args.plant == "leg":
        from pamsim.scenarios.plant import dump_leg_defaults

        if args.reference != "sine":
            raise ValueError("--reference: the leg's defaults follow the shipped gait at every "
                             "joint; change [reference.q_*] in the file it writes")
        sys.stdout.write(dump_leg_defaults())
        return 0
    sys.stdout.write(dump_defaults(args.reference))
    return 0


def _cmd_bench(args) -> int:
    from pamsim.studies.bench import main as bench_main

    if args.batch_runs < 1:
        raise ValueError(f"--batch-runs must be at least 1; got {args.batch_runs}")
    bench_main(json_output=args.json, batch_runs=args.batch_runs, threads=args.threads)
    return 0


def _cmd_tune(args) -> int:
    from pamsim.checks.files import file_kind
    from pamsim.scenarios import load_scenario
    from pamsim.studies.tune import (
        STANDARD_REFERENCES,
        report_lines,
        span_problem,
        tune_pid,
        write_outputs,
    )

    if file_kind(args.scenario) == "plant":
        from pamsim.scenarios.plant import load_plant_scenario

        scenario = load_plant_scenario(args.scenario)
        if args.references not in (None, "scenario"):
            raise ValueError("--references: a plant scenario is tuned on its own references "
                             "(--references scenario); Table II's are the knee's")
        args.references = "scenario"
    else:
        scenario = load_scenario(args.scenario)
    references = {}
    chosen = args.references
    if chosen is None:  # the scenario's own reference if it names one, else Table II's four
        chosen = "scenario" if "reference" in scenario.model_fields_set else \
            ",".join(STANDARD_REFERENCES)
    for name in [n.strip() for n in chosen.split(",") if n.strip()]:
        if name == "scenario" and hasattr(scenario, "references"):
            references["scenario"] = scenario.references()
        elif name == "scenario":
            references[scenario.reference.kind] = scenario.reference
        elif name in STANDARD_REFERENCES:
            references[name] = STANDARD_REFERENCES[name]
        else:
            raise ValueError(f"--references: unknown reference {name!r}; choose from "
                             f"{', '.join(STANDARD_REFERENCES)} or 'scenario'")
    if not references:
        raise ValueError("--references: name at least one reference")
    if args.iterations < 1 or args.population < 4:
        raise ValueError("--iterations must be at least 1 and --population at least 4")
    problem = span_problem(args.span)
    if problem is not None:
        raise ValueError(f"--span {problem}")
    print(f"tuning on {', '.join(references)}"
          + (" (the scenario's reference)" if args.references is None and chosen == "scenario"
             else ""))
    result = tune_pid(scenario, references, objective=args.objective, iterations=args.iterations,
                      population=args.population, seed=args.seed, span=args.span)
    print("\n".join(report_lines(result)))
    if args.out:
        files = write_outputs(Path(args.out), scenario, result, references)
        print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _cmd_size(args) -> int:
    from pamsim.checks.files import file_kind
    from pamsim.checks.preflight import preflight
    from pamsim.scenarios import load_scenario
    from pamsim.studies.size import check_sized, report_lines, size_knee, write_outputs

    if file_kind(args.scenario) == "plant":
        return _size_leg(args)
    scenario = load_scenario(args.scenario)
    preflight(scenario, str(args.scenario))

    def progress(done, total, name):
        print(f"  searched {name} ({done}/{total} muscles)", file=sys.stderr, flush=True)

    print(f"sizing {scenario.name}: every muscle of the catalogue, rest length, pulley and "
          "contraction at 0 deg, then the valve", file=sys.stderr)
    from pamsim.studies.size import DEFAULT_MARGIN

    margin = DEFAULT_MARGIN if args.margin is None else args.margin
    result = size_knee(scenario, margin=margin, cost=args.cost, muscles=args.muscle or (),
                       pulley_mm=args.pulley_mm, progress=None if args.quiet else progress)
    if not args.no_check:
        print(f"checking the sized knee: the reach test of pamsim check and a run with its "
              f"{scenario.controller.kind} controller", file=sys.stderr)
        check_sized(result)
        _warn(result.check["reach_warnings"])
    print("\n".join(report_lines(result)))
    files = write_outputs(Path(args.out), scenario, result)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _size_leg(args) -> int:
    """``pamsim size`` on a plant scenario: the leg's one-joint pairs."""
    from pamsim.scenarios.plant import load_plant_scenario
    from pamsim.studies.size import check_sized_leg, leg_report_lines, size_leg, write_leg_outputs

    scenario = load_plant_scenario(args.scenario)
    if scenario.spec.kind != "leg":
        raise ValueError(f"{args.scenario}: plant {scenario.spec.kind!r}; pamsim size sizes the "
                         "knee and the leg")
    if args.cost != "volume":
        raise ValueError("--cost: the leg is sized for the smallest muscles (volume)")

    def progress(done, total, name):
        print(f"  sized pair {name} ({done}/{total})", file=sys.stderr, flush=True)

    print(f"sizing {scenario.name}: each one-joint pair's muscle, rest length and contraction",
          file=sys.stderr)
    from pamsim.studies.size import LEG_MARGIN

    margin = LEG_MARGIN if args.margin is None else args.margin
    result = size_leg(scenario, margin=margin, muscles=args.muscle or (),
                      pulley_mm=args.pulley_mm, progress=None if args.quiet else progress)
    if not args.no_check:
        print(f"checking the sized leg: a run with its {scenario.controller.kind} controller",
              file=sys.stderr)
        check_sized_leg(result)
    print("\n".join(leg_report_lines(result)))
    files = write_leg_outputs(Path(args.out), scenario, result)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _compare_plant(args, runs, out: Path) -> int:
    """``pamsim compare`` on a plant scenario (:mod:`pamsim.studies.compare_plant`)."""
    from pamsim.studies.compare import run_label
    from pamsim.studies.compare_plant import run_plant_compare, write_plant_compare

    rows = run_plant_compare(runs, progress=not args.quiet)
    files = write_plant_compare(out, runs, rows, Path(args.compare).stem)
    print(f"{'controller':<18} {'reference':<10} {'case':<10} {'coordinate':<10} "
          f"{'RMSE':>9} {'unit':<5} {'NRMSE %':>8}")
    for row in rows:
        print(f"{row['controller']:<18} {row['reference']:<10} {row['disturbance']:<10} "
              f"{row['coordinate']:<10} {row['rmse']:9.3f} {row['unit']:<5} "
              f"{row['nrmse_pct']:8.3f}" + (f"  FAILED: {row['failed']}" if row["failed"]
                                            else ""))
    print(f"wrote {len(files)} files to {out}/: compare.csv, compare.png, compare_traces.png, "
          "winners/")
    failed = [row for row in rows if row["failed"]]
    if failed:
        print(f"pamsim: {len(failed)} of {len(runs)} runs failed:", file=sys.stderr)
        for row in failed:
            label = run_label(row["controller"], row["reference"], row["disturbance"])
            print(f"  - {label}: {row['failed']}", file=sys.stderr)
        return EXIT_NUMERICAL
    return 0


def _cmd_compare(args) -> int:
    from pamsim.checks.files import refuse_other_kind
    from pamsim.studies.compare import (
        compare_warnings,
        counts_text,
        load_compare,
        run_compare,
        run_label,
        write_compare,
    )

    check_out_folder(args.out)
    out = Path(args.out)
    refuse_other_kind(args.compare, "compare")
    runs = load_compare(args.compare)  # every run checked as pamsim run checks a scenario
    print(f"{args.compare}: {len(runs)} runs ({counts_text(runs)})")
    _warn(compare_warnings(runs))
    from pamsim.studies.compare_plant import PlantRun

    if runs and isinstance(runs[0], PlantRun):
        return _compare_plant(args, runs, out)
    rows = run_compare(runs, progress=not args.quiet)
    files = write_compare(out, runs, rows, Path(args.compare).stem)
    print(f"{'controller':<18} {'reference':<10} {'case':<10} {'RMSE deg':>9} {'NRMSE %':>8} "
          f"{'air NL':>7}  oscillates")
    for row in rows:
        verdict = {True: "yes", False: "no", None: "-"}[row["oscillating"]]
        print(f"{row['controller']:<18} {row['reference']:<10} {row['disturbance']:<10} "
              f"{row['rmse_deg']:9.3f} {row['nrmse_pct']:8.3f} {row['air_use_NL']:7.2f}  "
              f"{verdict}" + (f"  FAILED: {row['failed']}" if row["failed"] else ""))
    ringing = [r for r in rows if r["oscillating"]]
    if ringing:
        _warn([f"the loop oscillates in {len(ringing)} of {len(rows)} runs (a sustained ripple "
               "of the angle that the reference does not ask for, as pamsim run reports it): "
               + "; ".join(f"{r['controller']} on {r['reference']} / {r['disturbance']} "
                           f"({r['ripple_hz']:.3g} Hz, +-{r['ripple_deg']:.2g} deg)"
                           for r in ringing)])
    print(f"wrote {len(files)} files to {out}/: compare.csv, compare.png, compare_traces.png, "
          "winners/")
    failed = [(run, row) for run, row in zip(runs, rows) if row["failed"]]
    if failed:
        print(f"pamsim: {len(failed)} of {len(rows)} runs failed; the results of the other "
              f"{len(rows) - len(failed)} are written above and in {out}/compare.csv:",
              file=sys.stderr)
        for run, row in failed:
            label = run_label(run.controller, run.reference, run.case)
            text = row["failed"] if label in row["failed"] else f"{label}: {row['failed']}"
            print(f"  - {text}", file=sys.stderr)
        return EXIT_NUMERICAL
    return 0


def _cmd_floor(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from pamsim.checks.files import refuse_other_kind
    from pamsim.checks.preflight import preflight
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.scenarios import load_scenario
    from pamsim.studies.floor import plot_floor, square_floor
    from pamsim.studies.paper import paper_scenarios

    if args.scenario is None:
        scenario, source = paper_scenarios()["square"], "the paper's square"
    else:
        refuse_other_kind(args.scenario, "knee")
        scenario, source = load_scenario(args.scenario), str(args.scenario)
    preflight(scenario, source)
    if scenario.reference.kind != "square":
        raise ValueError(f"{source}: [reference] kind is {scenario.reference.kind!r}; the floor "
                         "is computed for a square reference (kind = \"square\")")
    result = scenario.run()
    rmse = result.metrics().rmse_deg
    with tqdm(total=1, unit="search", desc="floor", disable=args.quiet) as bar:
        def progress(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()

        floor = square_floor(scenario, progress=progress,
                             **({} if args.pressures is None else
                                {"mean_pressures_bar": args.pressures}))
    print(floor.summary())
    kind = scenario.controller.kind
    print(f"the scenario's controller ({kind}): RMSE {rmse:.2f} deg, "
          f"{100.0 * (rmse / floor.rmse_deg - 1.0):+.1f} % above the floor")
    t, angle = result.time, np.degrees(result["theta"])
    windows = []
    for i, step in enumerate(floor.steps):  # the run's first step of each kind
        start = floor.step_times[floor.step_of.index(i)]
        inside = (t >= start - 1e-9) & (t <= start + step.horizon_s + 1e-9)
        windows.append((t[inside] - start, angle[inside]))
    plant, valve = scenario.plant, scenario.plant.valve
    size = (f"{valve.max_area_mm2:g} mm² (orifice law)" if valve.flow_law == "orifice" else
            f"C = {valve.sonic_conductance_dm3_s_bar:g} dm³/(s bar) (ISO 6358)"
            if valve.sonic_conductance_dm3_s_bar is not None else f"{valve.flow_law} law")
    note = (f"valve {size}, supply {plant.pneumatics.supply_pressure_bar_abs:g} bar abs: the "
            "floor moves with them (the paper gives no valve size)")
    figure = plot_floor(floor, {f"{kind} (the scenario's controller)": windows}, note)
    out = Path(args.out)
    atomic_write_text(out / "floor.json", json_text(
        {"scenario": scenario.name, "controller": kind, "controller_rmse_deg": rmse,
         **floor.to_dict()}))
    atomic_write_text(out / "floor_commands.csv", floor.to_csv_text())
    save_figure(figure, out / "floor.png")
    print(f"-> {out}/floor.json, floor_commands.csv, floor.png")
    return 0


def _bar_list(text: str) -> list[float]:
    """``--pressures``: comma-separated positive numbers [bar]."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated pressures in bar, got "
                                         f"{text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0.0 for v in values):
        raise argparse.ArgumentTypeError(f"pressures must be positive numbers of bar, got "
                                         f"{text!r}")
    return values


def _range_mm(text: str) -> tuple[float, float]:
    """``LOW:HIGH`` [mm] of --pulley-mm."""
    parts = text.split(":")
    try:
        low, high = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW:HIGH in mm (e.g. 20:80); got {text!r}")
    if not (math.isfinite(low) and math.isfinite(high)):
        raise argparse.ArgumentTypeError(f"expected finite LOW:HIGH in mm; got {text!r}")
    return low, high


def _note_removed(paths, out: str) -> None:
    if paths:
        print(f"pamsim: removed {len(paths)} incomplete temporary file(s) that an interrupted "
              f"run left in {out}: {', '.join(p.name for p in paths[:5])}"
              + (", ..." if len(paths) > 5 else ""), file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    """The ``pamsim`` argument parser."""
    from pamsim import __version__

    parser = argparse.ArgumentParser(
        prog="pamsim", description="Simulate joints driven by pneumatic artificial muscles.")
    parser.add_argument("--version", action="version", version=f"pamsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario TOML file (the knee's, or a plant "
                                     "scenario naming a plant of your own)")
    run.add_argument("scenario", help="knee scenario or plant scenario file (TOML)")
    run.add_argument("--out", required=True, help="output folder")
    run.add_argument("--engine", choices=("compiled", "reference"), default="compiled",
                     help="fixed-step compiled loop (default) or solve_ivp reference path")
    run.set_defaults(func=_cmd_run)

    paper = sub.add_parser("paper", help="reproduce the paper's figures and Table II")
    paper.add_argument("--out", default="results", help="output folder (default: results)")
    paper.set_defaults(func=_cmd_paper)

    check = sub.add_parser("check", help="validate a scenario, plant scenario, rig scenario, "
                                         "sweep or comparison file without running it")
    check.add_argument("scenario", metavar="FILE", help="knee scenario, plant scenario, rig "
                                                        "scenario, sweep or comparison file "
                                                        "(TOML)")
    check.set_defaults(func=_cmd_check)

    defaults = sub.add_parser("defaults", help="print a scenario with every default written out")
    defaults.add_argument("--reference", choices=("square", "triangle", "sine", "gait", "table"),
                          default="sine",
                          help="the reference of the scenario (default: sine); a table "
                               "reference leaves its file for you to name")
    defaults.add_argument("--plant", choices=("knee", "leg"), default="knee",
                          help="the plant (default: the paper's knee); leg writes the leg's "
                               "plant scenario on the shipped gait, every field written out")
    defaults.set_defaults(func=_cmd_defaults)

    warm = sub.add_parser("warm", help="compile the kernels of the default knee now (each "
                          "compiles once per installed pamsim version and CPU)")
    warm.add_argument("--controllers", nargs="+", metavar="KIND", default=None,
                      help="controller kinds (default: pid, pid-velocity-ff, pid-feedforward, "
                           "sliding-mode, adaptive)")
    warm.add_argument("--methods", nargs="+", metavar="TABLEAU", default=None,
                      help="Runge-Kutta tableaus (default: rk4 rk3)")
    warm.add_argument("--flow-laws", nargs="+", metavar="LAW", default=None,
                      help="valve flow laws (default: orifice)")
    warm.set_defaults(func=_cmd_warm)
    bench = sub.add_parser("bench", help="time the compiled engine against solve_ivp, and a batch")
    bench.add_argument("--json", action="store_true",
                       help="print speedup_vs_reference, batch_runs_per_s, max_angle_diff_deg")
    bench.add_argument("--batch-runs", type=int, default=1000, help="runs in the batch (1000)")
    bench.add_argument("--threads", type=int, default=None, help="threads (default: all cores)")
    bench.set_defaults(func=_cmd_bench)

    tune = sub.add_parser("tune", help="tune the PID gains of a scenario with the batch engine")
    tune.add_argument("scenario", help="scenario file (TOML): plant, settings, starting gains")
    tune.add_argument("--references", default=None,
                      help="comma-separated: square, triangle, sine, gait, scenario (default: "
                           "the scenario's reference if it has a [reference] table, else the "
                           "four Table II references)")
    tune.add_argument("--objective", choices=("mean", "worst"), default="mean",
                      help="minimise the mean (default) or the worst NRMSE")
    tune.add_argument("--iterations", type=int, default=6, help="cross-entropy iterations (6)")
    tune.add_argument("--population", type=int, default=48, help="candidates per iteration (48)")
    tune.add_argument("--seed", type=int, default=0)
    tune.add_argument("--span", type=float, default=10.0,
                      help="search each gain between its start value / SPAN and x SPAN, "
                           "within its field's allowed range; 1.1 to 1000 (default 10)")
    tune.add_argument("--out", help="folder for tune.json, tuned.toml and tune.png")
    tune.set_defaults(func=_cmd_tune)
    size = sub.add_parser("size", help="choose the muscles, rest lengths, pulleys (and the "
                          "knee's valve) that reach a scenario's reference")
    size.add_argument("scenario", help="knee scenario, or the leg's plant scenario (TOML), "
                      "whose reference to reach")
    size.add_argument("--out", required=True, help="folder for sized.toml, size.json and size.png")
    size.add_argument("--margin", type=float, default=None,
                      help="torque margin: the motion may need at most 1 - MARGIN of the "
                           "full-supply torque (default 0.2 for the knee, 0.4 for the leg)")
    size.add_argument("--cost", choices=("volume", "air"), default="volume",
                      help="minimise the muscles' volume (default) or the air per period")
    size.add_argument("--pulley-mm", type=_range_mm, default=None, metavar="LOW:HIGH",
                      help="search the pulley radius too, every 1 mm from LOW to HIGH [mm] "
                           "(default: keep the scenario's)")
    size.add_argument("--muscle", action="append", metavar="TOML",
                      help="a muscle of your own for the catalogue: a [plant.muscle] table, as "
                           "pamsim fit-static writes in muscle.toml (repeatable)")
    size.add_argument("--no-check", action="store_true",
                      help="skip the run of the sized scenario")
    size.add_argument("--quiet", action="store_true", help="no progress lines")
    size.set_defaults(func=_cmd_size)
    from pamsim.identify.cli import add_fit_static_parser
    add_fit_static_parser(sub)
    from pamsim.cli.sweep import add_sweep_parser
    add_sweep_parser(sub)
    from pamsim.identify.dynamic_cli import (
        add_fit_dynamic_parser,
        add_replay_parser,
        add_rig_parser,
    )
    add_fit_dynamic_parser(sub)
    add_rig_parser(sub)
    add_replay_parser(sub)
    compare = sub.add_parser("compare", help="run every controller of a comparison file on "
                             "every reference and disturbance case")
    compare.add_argument("compare", help="comparison file (TOML): controllers, references, cases")
    compare.add_argument("--out", required=True, help="folder for compare.csv, compare.png, "
                         "compare_traces.png and winners/")
    compare.add_argument("--quiet", action="store_true", help="no progress bar")
    compare.set_defaults(func=_cmd_compare)
    floor = sub.add_parser("floor", help="the lowest square-reference RMSE a plant allows: the "
                           "best valve command found for each step")
    floor.add_argument("scenario", nargs="?", default=None,
                       help="knee scenario with a square reference (default: the paper's square)")
    floor.add_argument("--out", required=True, help="folder for floor.json, floor_commands.csv "
                       "(the best commands, to replay) and floor.png")
    floor.add_argument("--pressures", type=_bar_list, default=None, metavar="BAR,...",
                       help="mean muscle gauge pressures at rest before a step to start from "
                            "[bar] (default: 0.5,1,2)")
    floor.add_argument("--quiet", action="store_true", help="no progress bar")
    floor.set_defaults(func=_cmd_floor)
    from pamsim.interop.analyse_cli import add_analyse_parser
    add_analyse_parser(sub)
    from pamsim.app.cli import add_app_parser
    add_app_parser(sub)
    from pamsim.interop.fmu_cli import add_export_fmu_parser
    add_export_fmu_parser(sub)
    return parser


def _cmd_warm(args) -> int:
    from pamsim import warm as warming

    print("pamsim warm: compiling (or loading from the kernel cache) the kernels of the "
          "default knee; each compiles once per installed pamsim version and CPU")
    seconds = warming.warm(args.controllers or warming.DEFAULT_CONTROLLERS,
                           args.flow_laws or warming.DEFAULT_FLOW_LAWS,
                           args.methods or warming.DEFAULT_METHODS)
    print(f"pamsim warm: done in {seconds:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pamsim`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from pamsim.compile_notice import compile_notice
    from pamsim.io import remove_partial_files
    from pamsim.run.simulation import SimulationError
    from pamsim.scenarios import ConfigError

    try:
        out = getattr(args, "out", None)
        if out is not None:
            check_out_folder(out)
            _note_removed(remove_partial_files(out), out)
        with compile_notice():
            return args.func(args)
    except ConfigError as error:
        print(f"pamsim: {error}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationError as error:
        print(f"pamsim: {error}", file=sys.stderr)
        return EXIT_NUMERICAL
    except (ValueError, OSError) as error:
        print(f"pamsim: {error}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("pamsim: interrupted; every file already written is complete (files are written "
              "under a temporary name and moved into place)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
