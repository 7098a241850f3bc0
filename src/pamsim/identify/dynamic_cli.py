"""The ``pamsim fit-dynamic`` and ``pamsim rig`` subcommands.

``pamsim fit-dynamic DATA.csv --scenario SCENARIO.toml --out DIR [--fit cv,cc,cd]``
fits the named parameters (:data:`pamsim.identify.dynamic.FIT_PARAMETERS`) of a rig
scenario (a TOML file with a ``[rig]`` table, :mod:`pamsim.scenarios.rig`) or of a
knee scenario (:mod:`pamsim.scenarios`, run in open loop under the record's valve
command) to a measured record (:mod:`pamsim.identify.timeseries`), and writes

- ``DIR/fit_dynamic.json``: ``kind``, ``fitted`` (per parameter: ``path``, ``unit``,
  ``start``, ``value``, ``ci95``, ``relative_std_error``, ``status``, ``bounds``),
  ``start``, ``nrmse_pct`` ``before`` and ``after`` per measured column,
  ``n_points``, ``correlation``, ``fit`` (``success``, ``message``, evaluations),
  ``notes``;
- ``DIR/fit_dynamic.png``: each measured signal against the simulation before and
  after the fit;
- ``DIR/fitted.toml``: the scenario with the fitted values, which the same loader
  (and ``pamsim rig`` or ``pamsim run``) accepts.

``pamsim rig SCENARIO.toml --out DIR [--data DATA.csv]`` simulates a rig test and
writes ``DIR/timeseries.csv`` (``time_s, length_m, contraction, pressure_Pa``; SI),
``DIR/metrics.json`` and ``DIR/figure.png``; with ``--data`` it runs at the record's
times (and its measured supply, if any) and reports the NRMSE of length and
pressure against it, beside the paper's. Fitting and validating are two commands::

    pamsim fit-dynamic rig.csv --scenario examples/rig/rig_30kg_4bar.toml --out fit/
    pamsim rig fit/fitted.toml --out check/ --data rig.csv

Every file is written atomically, and only once the fit or run has succeeded. Bad
input raises :class:`ValueError` (or :class:`~pamsim.scenarios.ConfigError`) with one
message naming the column or field, which :func:`pamsim.cli.main` turns into exit
status 2; a simulation that fails at the start values exits with 3.
"""
from __future__ import annotations

import math
from pathlib import Path

from pamsim.units import BAR


def add_fit_dynamic_parser(subparsers) -> None:
    """Register the ``fit-dynamic`` subcommand on ``subparsers`` (from ``add_subparsers``)."""
    parser = subparsers.add_parser(
        "fit-dynamic", help="fit friction, valve flow and k to a measured time series (CSV)",
        description="Fit friction (cv, cc), the discharge coefficient (cd) or the valve area "
                    "(area), and optionally k, of a rig or knee scenario to a measured record. "
                    "Rig records have time_s, length_m [, pressure_bar_abs, "
                    "supply_pressure_bar_abs]; knee records time_s, command, angle_deg "
                    "[, p_flexor_bar_abs, p_extensor_bar_abs]. Writes fit_dynamic.json, "
                    "fit_dynamic.png and fitted.toml.")
    parser.add_argument("data", metavar="DATA.csv", help="measured record (CSV)")
    parser.add_argument("--scenario", required=True, metavar="SCENARIO.toml",
                        help="rig scenario (with a [rig] table) or knee scenario; its values "
                             "are the start of the fit")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--fit", default="cv,cc,cd", metavar="NAMES",
                        help="comma-separated parameters to fit: cv (viscous friction), cc "
                             "(Coulomb friction), cd (discharge coefficient) or area (valve "
                             "area), k (Tondu-Lopez correction), braid, threshold; for the rig "
                             "also mass, preload, spring, saturating_force, saturation_stroke, "
                             "dead_volume, the regulator's gain, "
                             "dead_zone, dead_time, tau_fill, tau_exhaust, fill_flow, "
                             "exhaust_flow, tau_main, rise_rate, fall_rate, reg_hysteresis, "
                             "drift_time, empty_dead_time, empty_pressure, the hysteresis' "
                             "slip and "
                             "hysteresis_stiffness, the creep's creep and creep_time; default "
                             "cv,cc,cd")
    add_record_options(parser)
    parser.add_argument("--fit-window", metavar="START:END",
                        help="rig: the span of the record to fit [s], e.g. 0:3; the run starts "
                             "from the record's state at START (default: the whole record)")
    parser.add_argument("--score-window", metavar="START:END",
                        help="rig: a span to predict and score after the fit [s], e.g. 3:end, "
                             "run from the record's state at START")
    parser.add_argument("--starts", type=int, default=1, metavar="N",
                        help="local fits to run: from the scenario's values and N - 1 more "
                             "from values drawn within a factor e of them (seeded); the best "
                             "is kept and every start is reported (default 1)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="seed of the drawn starts (default 0)")
    parser.set_defaults(func=run_fit_dynamic)


def add_record_options(parser) -> None:
    """``--columns`` and ``--columns-file``: a rig record in its own columns and units."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--columns", metavar="MAP",
                       help="rig: which column is which signal, in which unit, e.g. "
                            "command=voltage:V,stroke=stroke:mm,pressure=pressure:bar:gauge,"
                            "sample_period=dt:ms (signals: time or sample_period [s, ms], "
                            "command [V, -], stroke or length [m, mm], pressure and "
                            "supply_pressure [Pa, kPa, bar, MPa, psi; gauge or absolute])")
    group.add_argument("--columns-file", metavar="MAP.toml",
                       help="rig: the same map as a TOML [columns] table")


def read_record(args, scenario, kind: str):
    """The record of ``args.data``: through the column map if one is given, else by name."""
    from pamsim.identify.records import load_column_map, parse_column_map, read_mapped_record
    from pamsim.identify.timeseries import read_timeseries

    text, file = getattr(args, "columns", None), getattr(args, "columns_file", None)
    if text is None and file is None:
        return read_timeseries(args.data, kind)
    if kind != "rig":
        raise ValueError("--columns and --columns-file are for rig records; a knee record uses "
                         "the column names time_s, command, angle_deg, p_flexor_bar_abs, ...")
    mapping = parse_column_map(text) if text is not None else load_column_map(file)
    rig = scenario.rig
    return read_mapped_record(args.data, mapping, rest_length=rig.muscle.rest_length,
                              atmospheric_pressure=rig.pneumatics.atmospheric_pressure)


def add_rig_parser(subparsers) -> None:
    """Register the ``rig`` subcommand on ``subparsers``."""
    parser = subparsers.add_parser(
        "rig", help="simulate the single-muscle rig of Section III, optionally against data",
        description="Simulate one test of the single-muscle rig (load on a stop, valve opened "
                    "to supply at t = 0) from a rig scenario; write timeseries.csv, metrics.json "
                    "and figure.png. With --data, run at the record's times and report the "
                    "NRMSE of length (and pressure) against it.")
    parser.add_argument("scenario", metavar="SCENARIO.toml", help="rig scenario (TOML)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--data", metavar="DATA.csv",
                        help="measured rig record to compare with (time_s, length_m "
                             "[, pressure_bar_abs, supply_pressure_bar_abs])")
    parser.set_defaults(func=run_rig)


def add_replay_parser(subparsers) -> None:
    """Register the ``replay`` subcommand: a scenario against a record, without fitting."""
    parser = subparsers.add_parser(
        "replay", help="replay a record's input through a scenario and score it (no fitting)",
        description="Drive a knee scenario (open loop, the record's valve command) or a rig "
                    "scenario (valve opened at t = 0) as in the record, and report the NRMSE "
                    "of every measured signal: how a fitted scenario is validated on a record "
                    "it was not fitted to. Writes replay.json, replay.csv and replay.png.")
    parser.add_argument("scenario", metavar="SCENARIO.toml", help="knee or rig scenario")
    parser.add_argument("--data", required=True, metavar="DATA.csv", help="measured record")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_record_options(parser)
    parser.set_defaults(func=run_replay)


def run_replay(args) -> int:
    """Handler of ``pamsim replay``."""
    import numpy as np
    import pandas as pd

    from pamsim.identify.dynamic import experiment_for, nrmse_pct
    from pamsim.io import atomic_write, atomic_write_text, json_text
    from pamsim.plots import _figure, save_figure
    from pamsim.scenarios.rig import RigScenario

    scenario = load_any_scenario(args.scenario)
    kind = "rig" if isinstance(scenario, RigScenario) else "knee"
    data = read_record(args, scenario, kind)
    experiment = experiment_for(scenario, data)
    simulated = experiment.simulate(scenario)
    table = {"time_s": data.time}
    scores = {}
    fig, ax = _figure(len(experiment.signals), size=(8.0, 2.8 * len(experiment.signals)))
    for row, signal in enumerate(experiment.signals):
        measured, model = np.asarray(data[signal.name]), np.asarray(simulated[signal.name])
        scores[signal.column] = nrmse_pct(model, measured)
        unit = SI_UNITS.get(signal.name, "")  # the values are SI, whatever the file's unit
        table[f"measured_{signal.name}_{unit}"] = measured
        table[f"simulated_{signal.name}_{unit}"] = model
        a = ax[row, 0]
        a.plot(data.time, signal.shown(measured), "k.", ms=2, label="measured")
        a.plot(data.time, signal.shown(model), "C0", lw=1.3, label="model")
        a.set_ylabel(f"{signal.label} [{signal.display_unit}]")
        a.set_title(f"{signal.label}: NRMSE {scores[signal.column]:.2f} %", fontsize=10)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    ax[-1, 0].set_xlabel("time [s]")
    frame = pd.DataFrame(table)
    out = Path(args.out)
    document = {"kind": kind, "scenario": str(args.scenario), "data": str(args.data),
                "n_points": len(data), "nrmse_pct": scores}
    atomic_write(out / "replay.csv", lambda tmp: frame.to_csv(tmp, index=False,
                                                              float_format="%.9g"))
    atomic_write_text(out / "replay.json", json_text(document))
    save_figure(fig, out / "replay.png")
    print(f"{args.scenario} against {args.data} ({kind}, {len(data)} samples): "
          + ", ".join(f"NRMSE {k} {v:.3f} %" for k, v in scores.items()))
    print(f"-> {out}/replay.json, replay.csv, replay.png")
    return 0


def load_any_scenario(path):
    """A rig scenario if the file has a ``[rig]`` table, else a knee scenario."""
    from pamsim.scenarios import load_scenario
    from pamsim.scenarios.rig import is_rig_scenario_file, load_rig_scenario

    return load_rig_scenario(path) if is_rig_scenario_file(path) else load_scenario(path)


def _status_text(parameter) -> str:
    return "" if parameter.status == "ok" else f"  <- {parameter.status}"


#: The SI unit of each signal replay.csv writes (pressures absolute).
SI_UNITS = {"length": "m", "stroke": "m", "pressure": "Pa", "supply_pressure": "Pa",
            "theta": "rad", "p_flexor": "Pa", "p_extensor": "Pa"}


def run_fit_dynamic(args) -> int:
    """Handler of ``pamsim fit-dynamic``: fit, then write the three files."""
    from pamsim.identify.dynamic import (
        PAPER_BAND_PCT,
        fit_dynamic,
        parse_fit_names,
        parse_window,
    )
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.plots.identify import plot_dynamic_fit
    from pamsim.run.rig import PAPER_NRMSE_PCT
    from pamsim.scenarios.rig import RigScenario

    names = parse_fit_names(args.fit)
    fit_window = parse_window(args.fit_window, "--fit-window")
    score_window = parse_window(args.score_window, "--score-window")
    scenario = load_any_scenario(args.scenario)
    kind = "rig" if isinstance(scenario, RigScenario) else "knee"
    data = read_record(args, scenario, kind)
    result = fit_dynamic(scenario, data, names, scenario_source=str(args.scenario),
                         fit_window=fit_window, score_window=score_window,
                         n_starts=args.starts, seed=args.seed)
    document = result.to_json_dict()
    if kind == "rig":
        document["paper_nrmse_pct"] = PAPER_NRMSE_PCT
    toml_text = result.fitted_toml()
    figure = plot_dynamic_fit(result)

    out = Path(args.out)
    atomic_write_text(out / "fit_dynamic.json", json_text(document))
    save_figure(figure, out / "fit_dynamic.png")
    atomic_write_text(out / "fitted.toml", toml_text)

    print(f"{args.data}: {kind} record, {len(data)} samples over "
          f"{data.time[-1] - data.time[0]:.4g} s; signals "
          + ", ".join(s.column for s in result.signals))
    width = max(len(p.name) for p in result.parameters)
    print(f"{'param':<{width}}  {'start':>10}  {'fitted':>10}  95 % interval           unit")
    for p in result.parameters:
        interval = (f"[{p.ci95_low:.5g}, {p.ci95_high:.5g}]" if math.isfinite(p.ci95_high)
                    else "unbounded")
        print(f"{p.name:<{width}}  {p.start:10.5g}  {p.value:10.5g}  {interval:<22} "
              f"{p.unit}{_status_text(p)}")
    for s in result.signals:
        print(f"NRMSE {s.column}: {result.nrmse_before[s.column]:.3f} % -> "
              f"{result.nrmse_after[s.column]:.3f} %")
    for name, window in result.windows.items():
        if name == "fit" and len(result.windows) == 1:
            continue
        scores = ", ".join(f"{column} " + ("n/a" if value is None else f"{value:.3f} %")
                           for column, value in window.nrmse_pct.items())
        print(f"{name} window {window.span_s[0]:.4g}-{window.span_s[1]:.4g} s (run from the "
              f"record's state at its start): NRMSE {scores}; the paper's band is "
              f"{PAPER_BAND_PCT[0]:g}-{PAPER_BAND_PCT[1]:g} %")
    if kind == "rig":
        print(f"paper's bars: {_paper_bars_text()}")
    if not result.success:
        print(f"least squares did not converge: {result.message}")
    for note in result.notes:
        print(f"note: {note}")
    mapped = "".join(f" --{flag.replace('_', '-')} {getattr(args, flag)}"
                     for flag in ("columns", "columns_file") if getattr(args, flag) is not None)
    follow = (f"; validate with: pamsim rig {out}/fitted.toml --out DIR --data {args.data}"
              if kind == "rig" and not mapped and fit_window is None else
              f"; validate on another record with: pamsim replay {out}/fitted.toml --data "
              f"OTHER.csv{mapped} --out DIR" if kind == "rig" else
              f"; validate on another record with: pamsim replay {out}/fitted.toml --data "
              "OTHER.csv --out DIR")
    print(f"-> {out}/fit_dynamic.json, fit_dynamic.png, fitted.toml{follow}")
    return 0


def _paper_bars_text() -> str:
    from pamsim.run.rig import PAPER_NRMSE_PCT

    length = ", ".join(f"{bars['length']:g} % ({name})" for name, bars in PAPER_NRMSE_PCT.items())
    pressure = ", ".join(f"{bars['pressure']:g} % ({name})"
                         for name, bars in PAPER_NRMSE_PCT.items() if "pressure" in bars)
    return f"length {length}; pressure {pressure}"


def run_rig(args) -> int:
    """Handler of ``pamsim rig``: simulate one rig test, optionally against a record."""
    import numpy as np

    from pamsim.identify.dynamic import RigExperiment, nrmse_pct
    from pamsim.identify.timeseries import read_timeseries
    from pamsim.io import atomic_write, atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.run.rig import PAPER_NRMSE_PCT, simulate_rig
    from pamsim.scenarios.rig import is_rig_scenario_file, load_rig_scenario

    if not is_rig_scenario_file(args.scenario):
        raise ValueError(f"{args.scenario}: not a rig scenario (no [rig] table); a knee scenario "
                         "runs with `pamsim run`")
    scenario = load_rig_scenario(args.scenario)
    rig = scenario.rig
    if args.data is not None and rig.regulator is not None:
        raise ValueError(f"{args.scenario}: pamsim rig --data runs the paper's test (the "
                         "muscle fed from t = 0); a record with its regulator's set point is "
                         "scored by pamsim replay SCENARIO --data DATA --columns ... --out DIR")
    data = measured = None
    supply = None
    if args.data is not None:
        data = read_timeseries(args.data, "rig")
        experiment = RigExperiment(scenario, data)  # checks the record against the scenario
        supply = experiment.supply
        result = simulate_rig(rig, times=data.time, supply=supply)
        measured = {"length": data["length"]}
        if "pressure" in data:
            measured["pressure"] = data["pressure"]
    else:
        result = simulate_rig(rig)
    simulated = {"length": result.length, "pressure": result.pressure}

    columns = {"time_s": result.time, "length_m": result.length,
               "contraction": result.contraction, "pressure_Pa": result.pressure}
    if supply is not None:
        columns["supply_pressure_Pa"] = supply[1]
    metrics = {
        "test": rig.name,
        "scenario": str(args.scenario),
        "lift_off_time_s": result.lift_off_time,
        "final_length_m": float(result.length[-1]),
        "final_contraction": float(result.contraction[-1]),
        "final_pressure_Pa": float(result.pressure[-1]),
        "paper_nrmse_pct": PAPER_NRMSE_PCT,
    }
    nrmse = {}
    if data is not None:
        for name, values in measured.items():
            column = data.columns[name]
            if not np.ptp(values) > 0.0:
                raise ValueError(f"rig record {data.source}: column {column!r} is constant "
                                 f"({values[0]:g} throughout): its NRMSE is undefined")
            nrmse[column] = nrmse_pct(simulated[name], values)
        metrics["data"] = {"path": str(args.data), "n_samples": len(data),
                           "supply": "measured" if supply is not None else "scenario"}
        metrics["nrmse_pct"] = nrmse
    figure = _plot_rig_run(result, rig.name, data, measured, nrmse)

    def write_csv(tmp):
        names = list(columns)
        table = np.column_stack([columns[n] for n in names])
        np.savetxt(tmp, table, delimiter=",", header=",".join(names), comments="", fmt="%.9g")

    out = Path(args.out)
    atomic_write(out / "timeseries.csv", write_csv)
    atomic_write_text(out / "metrics.json", json_text(metrics))
    save_figure(figure, out / "figure.png")

    lift = ("never lifts" if result.lift_off_time is None
            else f"lift-off at {1e3 * result.lift_off_time:.3f} ms")
    print(f"{rig.name}: {lift}, at {result.time[-1]:.4g} s length {1e3 * result.length[-1]:.2f} "
          f"mm (contraction {100 * result.contraction[-1]:.2f} %), pressure "
          f"{result.pressure[-1] / BAR:.4f} bar abs")
    if data is not None:
        print(f"NRMSE against {args.data}: "
              + ", ".join(f"{column} {value:.3f} %" for column, value in nrmse.items()))
        print(f"paper's bars: {_paper_bars_text()}")
    print(f"-> {out}/timeseries.csv, metrics.json, figure.png")
    return 0


def _plot_rig_run(result, name: str, data, measured, nrmse):
    """Length [mm] and pressure [bar abs] against time; the record, if any, beside."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, signal, factor, label in ((axes[0], "length", 1e3, "muscle length [mm]"),
                                      (axes[1], "pressure", 1.0 / BAR, "pressure [bar abs]")):
        if measured is not None and signal in measured:
            column = data.columns[signal]
            ax.plot(data.time, factor * measured[signal], color="0.65", lw=2.6,
                    label=f"measured ({column})")
            ax.set_title(f"{label.split(' [')[0]}: NRMSE {nrmse[column]:.2f} %", fontsize=9)
        ax.plot(result.time, factor * getattr(result, signal), "C0" if signal == "length"
                else "C3", lw=1.1, label="model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[1].set_xlabel("time [s]")
    fig.suptitle(f"Single-muscle rig: {name} (fed from t = 0)", fontsize=10)
    return fig
