"""The ``pamsim analyse`` subcommand: a thin layer over :mod:`pamsim.interop.analyse`.

``pamsim analyse SCENARIO.toml --out DIR [--angle-deg A] [--valve-side mean|positive|negative]``
writes ``DIR/analysis.json`` (open- and closed-loop poles, margins, bandwidth, and the
oscillation verdict measured on a run of the scenario, as ``pamsim run`` gives it),
``DIR/bode.png`` and ``DIR/poles.png``, and prints one line per friction model and one on
how the linear and the measured verdicts relate. It checks ``--out`` before any
computation and writes nothing until everything is computed and drawn; each file is written
under a temporary name and moved into place.

This module imports nothing heavy at import time (python-control only when the command
runs): :func:`pamsim.cli.build_parser` calls :func:`add_analyse_parser` for every command.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

FILES = ("analysis.json", "bode.png", "poles.png")


def add_analyse_parser(subparsers) -> None:
    """Register the ``analyse`` subcommand on ``subparsers`` (from ``add_subparsers``)."""
    parser = subparsers.add_parser(
        "analyse", help="poles, margins and bandwidth of a scenario's PID loop (linearised)",
        description="Linearise the scenario's knee about a rest state, close its discrete PID "
                    "(sampled at its rate, derivative filter included) and report open- and "
                    "closed-loop poles, gain and phase margins and bandwidth, for the knee at "
                    "rest and in motion (Coulomb friction smoothed or saturated). Needs "
                    "python-control: pip install -e '.[control]'.")
    parser.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (TOML)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--angle-deg", type=float, default=None, metavar="A",
                        help="joint angle of the rest state [deg] (default: the scenario's "
                             "start angle)")
    parser.add_argument("--valve-side", choices=("mean", "positive", "negative"), default="mean",
                        help="slope of the valve at its closed centre: mean of filling and "
                             "exhausting (default), or one side")
    parser.set_defaults(func=run_analyse_command)


def check_output_folder(out: Path, files=FILES) -> None:
    """Raise a ValueError naming ``--out`` unless the files can be written into ``out``."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    for name in files:
        if (out / name).is_dir():
            raise ValueError(f"--out {out}: {out / name} is a folder; cannot write {name} there")
    existing = out
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"--out {out}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: cannot write into {existing}")


def run_analyse_command(args) -> int:
    """Run ``pamsim analyse`` with parsed ``args``; return the exit status."""
    from pamsim.scenarios import load_scenario

    out = Path(args.out)
    check_output_folder(out)
    if args.angle_deg is not None and not (math.isfinite(args.angle_deg)
                                           and -90.0 <= args.angle_deg <= 90.0):
        raise ValueError(f"--angle-deg must be in [-90, 90] deg; got {args.angle_deg}")
    scenario = load_scenario(args.scenario)
    if scenario.controller.kind != "pid":
        raise ValueError(f"{args.scenario}: [controller] kind = {scenario.controller.kind!r}: "
                         "pamsim analyse studies the PID loop (kind = \"pid\"); for the plant "
                         "alone, see pamsim.interop.control.linearise")
    try:
        from pamsim.interop.analyse import (
            analyse_loop,
            bode_figure,
            png_bytes,
            pole_figure,
            summary_lines,
        )
    except ImportError as error:
        raise ValueError(f"pamsim analyse needs python-control ({error}); install it with "
                         "pip install -e '.[control]'") from None
    from pamsim.checks.preflight import preflight
    from pamsim.io import atomic_write, atomic_write_text, json_text

    preflight(scenario, str(args.scenario))  # the run that measures the oscillation
    angle = None if args.angle_deg is None else math.radians(args.angle_deg)
    analysis = analyse_loop(scenario, angle, valve_side=args.valve_side, measure=True)
    document = json_text(analysis.document)
    bode, poles = png_bytes(bode_figure(analysis)), png_bytes(pole_figure(analysis))
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "analysis.json", document)
    atomic_write(out / "bode.png", lambda tmp: tmp.write_bytes(bode))
    atomic_write(out / "poles.png", lambda tmp: tmp.write_bytes(poles))
    print("\n".join(summary_lines(analysis)))
    print(f"-> {out}/analysis.json, bode.png, poles.png")
    return 0
