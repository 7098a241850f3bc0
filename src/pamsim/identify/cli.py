"""The ``pamsim fit-static`` subcommand: fit static force laws to a measured force map.

``pamsim fit-static DATA.csv --out DIR --radius-mm R [--model NAME|all]
[--holdout-pressures 1.5,3.5,5.5]`` writes ``DIR/fit.json`` and
``DIR/fit_static.png``, and ``DIR/muscle.toml``: the ``[plant.muscle]`` table of
the best law (static law, its coefficients, radius and rest length), ready to paste
into a knee scenario (or, renamed ``[rig.muscle]``, a rig scenario); each file is
written atomically and only once every fit has succeeded.
Bad input raises :class:`ValueError` with one clear message, which
:func:`pamsim.cli.main` turns into exit status 2.

``fit.json`` has one shape whatever ``--model``: ``results``, a list with one object
per fitted law, best first (see :meth:`pamsim.identify.static.StaticFit.to_json_dict`:
``model``, ``params`` in SI with their ``units``, ``rmse_N``, ``nrmse_pct``,
``n_points``, and ``holdout`` when pressures are held out), ``best``, ``ranked_by``,
``radius_mm``, ``data`` and ``warnings`` (an implausible radius for the map,
parameters that ended on their bounds; also printed).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

#: Names of the static laws (:data:`pamsim.laws.static_models.STATIC_LAWS`), spelled out
#: here so that building the parser does not compile them; a test keeps the two equal.
STATIC_LAW_NAMES = ("chou-hannaford", "tondu-lopez", "tondu-lopez-elastic",
                    "tondu-lopez-pressure-k", "reynolds")

from pamsim.units import BAR

MAX_RADIUS_MM = 100.0  # the bound of MuscleParams.radius_mm


def add_fit_static_parser(subparsers) -> None:
    """Register the ``fit-static`` subcommand on ``subparsers`` (from ``add_subparsers``)."""
    parser = subparsers.add_parser(
        "fit-static", help="fit static force laws to a measured force map (CSV)",
        description="Fit static force laws of a McKibben muscle to a measured force map with "
                    "columns L_m, L_nominal_m, p_gauge_Pa, F_N (others are ignored); write "
                    "fit.json, fit_static.png and muscle.toml (the [plant.muscle] table of the "
                    "best law, for a scenario).")
    parser.add_argument("data", metavar="DATA", help="force map CSV (SI units, gauge pressure)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--radius-mm", type=float, required=True,
                        help="rest (nominal) radius r0 of the muscle [mm], e.g. 10 for a "
                             "20 mm inner diameter")
    parser.add_argument("--model", choices=("all", *STATIC_LAW_NAMES), default="all",
                        help="static law to fit, or 'all' to fit and rank every law (default)")
    parser.add_argument("--holdout-pressures", metavar="BAR,BAR,...",
                        help="gauge pressures [bar] to hold out, comma separated, e.g. "
                             "1.5,3.5,5.5: each selects the nearest measured pressure (within "
                             "0.25 bar); the laws are fitted on the others and scored on these")
    parser.set_defaults(func=run_fit_static)


def parse_holdout_pressures(text: str) -> list[float]:
    """Gauge pressures [Pa] from ``"1.5,3.5,5.5"`` (bar, comma separated).

    Raises
    ------
    ValueError
        If an entry is empty or not a finite number; the message names the option.
    """
    pressures = []
    for entry in text.split(","):
        entry = entry.strip()
        try:
            value = float(entry)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ValueError(f"--holdout-pressures: {entry!r} is not a pressure in bar; give "
                             "comma separated gauge pressures in bar, e.g. 1.5,3.5,5.5")
        pressures.append(value * BAR)
    return pressures


def radius_from_mm(radius_mm: float) -> float:
    """Rest radius [m] from ``--radius-mm``, checked to lie in (0, 100] mm."""
    if not (math.isfinite(radius_mm) and 0.0 < radius_mm <= MAX_RADIUS_MM):
        raise ValueError(f"--radius-mm must be in (0, {MAX_RADIUS_MM:g}] mm (the rest radius "
                         f"r0 of the muscle); got {radius_mm:g}")
    return radius_mm * 1e-3


#: Smallest braid angle taken as plausible when judging a radius against a map [deg].
PLAUSIBLE_MIN_BRAID_DEG = 10.0


def radius_warning(force_map, radius: float) -> str | None:
    """Why ``radius`` [m] cannot be this map's muscle's, or None.

    At rest (contraction 0) the Tondu-Lopez force is ``pi r0^2 p (a - b)`` with
    ``a - b = (3 cos^2 alpha0 - 1) / sin^2 alpha0``, which grows as the braid angle
    shrinks, and the force falls as the muscle contracts. So the largest force per
    pressure of the map, ``max F / p``, needs ``r0 >= sqrt(max F / p / (pi (a - b)))``
    with ``a - b`` at a braid angle of :data:`PLAUSIBLE_MIN_BRAID_DEG`, smaller than any
    working McKibben muscle's: a radius below that cannot be right (often metres given
    as millimetres).
    """
    import numpy as np

    pressure, force = np.asarray(force_map.p_gauge), np.asarray(force_map.force)
    used = pressure >= 0.1 * np.max(pressure)
    if not np.any(used & (pressure > 0.0)):
        return None
    per_pressure = float(np.max(force[used] / pressure[used]))
    alpha = math.radians(PLAUSIBLE_MIN_BRAID_DEG)
    gain = (3.0 * math.cos(alpha) ** 2 - 1.0) / math.sin(alpha) ** 2
    smallest = math.sqrt(per_pressure / (math.pi * gain))
    if radius >= smallest:
        return None
    return (f"--radius-mm {1e3 * radius:g} is implausible for this map: its largest force per "
            f"pressure, {per_pressure * BAR:.4g} N/bar, needs a rest radius of at least "
            f"{1e3 * smallest:.3g} mm even with a braid angle of {PLAUSIBLE_MIN_BRAID_DEG:g} deg "
            f"(was the radius given in metres? {radius:g} m = {1e3 * radius:g} mm)")


def fit_warnings(force_map, radius: float, fits) -> list[str]:
    """Warnings for the printed table and fit.json: an implausible radius, parameters at
    their bounds."""
    out = []
    warning = radius_warning(force_map, radius)
    if warning:
        out.append(warning)
    for fit in fits:
        if fit.at_bounds:
            out.append(f"{fit.model}: {', '.join(fit.at_bounds)} ended on the law's bound(s): "
                       "the data want a value outside the law's range, so its fit is not to be "
                       "trusted (check the radius and the units of the map)")
    return out


def run_fit_static(args) -> int:
    """Handler of ``pamsim fit-static``: fit, then write fit.json and fit_static.png."""
    from pamsim.identify.data import read_force_map
    from pamsim.identify.static import fit_all_static, fit_static, plot_static_fit
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure

    radius = radius_from_mm(args.radius_mm)
    holdout = (parse_holdout_pressures(args.holdout_pressures)
               if args.holdout_pressures is not None else None)
    force_map = read_force_map(args.data)
    if args.model == "all":
        fits = fit_all_static(force_map, radius, holdout_pressures=holdout)
    else:
        fits = [fit_static(force_map, args.model, radius, holdout_pressures=holdout)]
    data = {
        "path": str(args.data),
        "n_points": len(force_map),
        "nominal_length_m": force_map.nominal_length,
        "pressures_bar": [level / BAR for level in force_map.pressure_levels],
        "force_range_N": force_map.force_range,
    }
    warnings = fit_warnings(force_map, radius, fits)
    document = {
        "results": [fit.to_json_dict() for fit in fits],
        "best": fits[0].model,
        "ranked_by": "holdout.nrmse_pct" if holdout is not None else "nrmse_pct",
        "radius_mm": args.radius_mm,
        "data": data,
        "warnings": warnings,
    }
    figure = plot_static_fit(force_map, fits)
    try:
        muscle_table = fits[0].muscle_table(force_map.nominal_length)
        document["muscle_table"] = {"section": "plant.muscle",
                                    "fields": fits[0].muscle_fields(force_map.nominal_length)}
    except ValueError as error:  # a fit the plants cannot run (a radius beyond their bounds)
        muscle_table = None
        reason = str(error).splitlines()[-1].strip() if str(error) else "out of range"
        warnings.append(f"muscle.toml not written: the best law is not a valid "
                        f"[plant.muscle] table ({reason})")
        document["warnings"] = warnings

    out = Path(args.out)
    atomic_write_text(out / "fit.json", json_text(document))
    save_figure(figure, out / "fit_static.png")
    if muscle_table is not None:
        atomic_write_text(out / "muscle.toml", muscle_table)

    name_width = max(len(fit.model) for fit in fits)
    print(f"{args.data}: {len(force_map)} points at {force_map.pressure_levels.size} pressures, "
          f"r0 = {args.radius_mm:g} mm")
    header = f"{'law':<{name_width}}  params  NRMSE %"
    if holdout is not None:
        header += "  holdout NRMSE %"
    print(header + "  at bounds")
    for fit in fits:
        line = (f"{fit.model:<{name_width}}  {fit.law.n_parameters:>6}  "
                f"{fit.in_sample.nrmse_pct:7.3f}")
        if fit.holdout is not None:
            line += f"  {fit.holdout.nrmse_pct:15.3f}"
        print(line + "  " + (", ".join(fit.at_bounds) or "-"))
    if holdout is not None:
        print("held out: " + ", ".join(f"{p / BAR:g}" for p in fits[0].holdout_pressures) + " bar")
    print(f"best: {fits[0].model} ({fits[0].parameter_text()})  -> {out}/fit.json, "
          "fit_static.png" + (", muscle.toml" if muscle_table is not None else ""))
    if muscle_table is not None:
        print(f"paste {out}/muscle.toml into a scenario ([plant.muscle], or [rig.muscle] for a "
              "rig) to simulate with this law")
    for warning in warnings:
        print(f"pamsim: warning: {warning}", file=sys.stderr)
    return 0
