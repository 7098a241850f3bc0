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

import numpy as np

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
    if scenario.controller.kind == "lqr":
        return _analyse_lqr(scenario, out, args)
    if scenario.controller.kind != "pid":
        raise ValueError(f"{args.scenario}: [controller] kind = {scenario.controller.kind!r}: "
                         "pamsim analyse studies the PID loop (kind = \"pid\") and the LQR's "
                         "(kind = \"lqr\"); for the plant alone, see "
                         "pamsim.interop.control.linearise")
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


LQR_FILES = FILES


def lqr_loop_response(design, frequency_hz: np.ndarray) -> np.ndarray:
    """The LQR's loop gain broken at the valve command, ``L = K (zI - A)^-1 B`` at
    ``z = exp(j 2 pi f Ts)``, complex, over ``frequency_hz``."""
    n = design.a.shape[0]
    z = np.exp(2j * np.pi * np.asarray(frequency_hz) * design.period)
    return np.array([design.k @ np.linalg.solve(zi * np.eye(n) - design.a, design.b[:, 0])
                     for zi in z])


def lqr_bode_figure(document: dict, designs):
    """The loop gain at the valve command of each design point: magnitude and phase."""
    from matplotlib.figure import Figure

    from pamsim.interop.analyse import frequency_grid

    fig = Figure(figsize=(7.5, 6.0), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    f = frequency_grid(document["sample_period_s"])
    for k, design in enumerate(designs):
        loop = lqr_loop_response(design, f)
        label = f"{math.degrees(design.angle):.3g} deg"
        ax_m.semilogx(f, 20.0 * np.log10(np.abs(loop)), color=f"C{k % 10}", lw=1.0, label=label)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(loop))), color=f"C{k % 10}", lw=1.0)
    ax_m.axhline(0.0, color="0.3", lw=0.6)
    ax_m.set_ylabel("|K (zI - A)^-1 B| [dB]")
    ax_m.set_title("LQR loop gain at the valve command, each design angle", fontsize=10)
    ax_m.legend(fontsize=7, ncols=2)
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", lw=0.3)
    return fig


def lqr_document(scenario) -> dict:
    """The LQR's design points of ``scenario``: per point the angle [deg], the gains on
    angle [1/rad], rate [s/rad], pressures' torque [1/(N m)] and integral [1/(rad s)], and
    the closed loop's poles (z-plane, their continuous-time equivalents, the least damped)."""
    from pamsim.controllers.lqr import schedule
    from pamsim.interop.analyse import least_damped, pole_table

    model = scenario.controller_model() or scenario.plant
    designs = schedule(scenario.controller, model)
    points = []
    for d in designs:
        s_poles = d.s_poles
        points.append({
            "angle_deg": math.degrees(d.angle),
            "gains": dict(zip(("angle_per_rad", "rate_s_per_rad", "pressure_torque_per_Nm",
                               "integral_per_rad_s"), d.k.tolist())),
            "closed_loop_z": [{"real": complex(z).real, "imag": complex(z).imag,
                               "magnitude": abs(complex(z))} for z in d.poles],
            "closed_loop_s": pole_table(s_poles),
            "least_damped": least_damped(s_poles),
            "stable": bool(np.all(np.abs(d.poles) < 1.0))})
    return {"scenario": scenario.name, "controller": "lqr",
            "sample_period_s": scenario.controller.sample_period,
            "model": "the knee linearised at rest at each angle (co-contraction removed), held "
                     "over the control period, with the angle error's integral",
            "points": points}


def lqr_pole_figure(document: dict):
    """The closed loop's z-plane poles at each design angle, coloured by the angle."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    ax = fig.subplots()
    circle = np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 400))
    ax.plot(circle.real, circle.imag, color="0.3", lw=0.8, label="unit circle")
    for k, point in enumerate(document["points"]):
        z = np.array([(p["real"], p["imag"]) for p in point["closed_loop_z"]])
        ax.plot(z[:, 0], z[:, 1], "o", mfc="none", color=f"C{k % 10}", ms=7,
                label=f"{point['angle_deg']:.3g} deg")
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(f"LQR closed-loop poles at each design angle (Ts = "
                 f"{document['sample_period_s'] * 1e3:g} ms)", fontsize=10)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, ncols=2)
    return fig


def _analyse_lqr(scenario, out: Path, args) -> int:
    """``pamsim analyse`` of an ``lqr`` scenario: its design points' gains and poles."""
    from pamsim.checks.preflight import preflight
    from pamsim.interop.analyse import png_bytes
    from pamsim.io import atomic_write, atomic_write_text, json_text

    check_output_folder(out, LQR_FILES)
    preflight(scenario, str(args.scenario))
    from pamsim.controllers.lqr import schedule

    document = lqr_document(scenario)
    designs = schedule(scenario.controller, scenario.controller_model() or scenario.plant)
    figure = png_bytes(lqr_pole_figure(document))
    bode = png_bytes(lqr_bode_figure(document, designs))
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "analysis.json", json_text(document))
    atomic_write(out / "bode.png", lambda tmp: tmp.write_bytes(bode))
    atomic_write(out / "poles.png", lambda tmp: tmp.write_bytes(figure))
    for point in document["points"]:
        g, weak = point["gains"], point["least_damped"]
        slowest = max(p["magnitude"] for p in point["closed_loop_z"])
        damping = weak.get("damping_ratio")
        print(f"LQR at {point['angle_deg']:6.1f} deg: K = [{g['angle_per_rad']:.4g} /rad, "
              f"{g['rate_s_per_rad']:.4g} s/rad, {g['pressure_torque_per_Nm']:.4g} /(N m), "
              f"{g['integral_per_rad_s']:.4g} /(rad s)]; closed loop "
              f"{'stable' if point['stable'] else 'UNSTABLE'}, slowest |z| = {slowest:.4f}, "
              "least damped pole "
              + (f"{weak['frequency_hz']:.3g} Hz, damping {damping:.3g}" if damping is not None
                 else "none"))
    print(f"-> {out}/analysis.json, bode.png, poles.png")
    return 0
