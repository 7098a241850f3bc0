"""Figures (matplotlib's object API, no global state): display units, labelled axes.

Every function returns a :class:`matplotlib.figure.Figure`; :func:`save_figure`
writes one atomically.
"""
from __future__ import annotations

import numpy as np

from pamsim.io import atomic_write
from pamsim.units import BAR


def _figure(rows: int, cols: int = 1, size=(8.0, 6.0), sharex=True):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes


def save_figure(fig, path, dpi: int = 130):
    """Write a figure to PNG atomically."""
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))


def plot_result(result, title: str | None = None):
    """Joint angle and reference [deg], muscle pressures [bar abs], valve command."""
    fig, ax = _figure(3, size=(8.0, 7.0))
    t = result.time
    if "reference" in result.names:
        ax[0, 0].plot(t, np.degrees(result["reference"]), color="0.3", lw=1.2, label="reference")
    ax[0, 0].plot(t, np.degrees(result["theta"]), "C0--", lw=1.2, label="response")
    ax[0, 0].set_ylabel("knee angle [deg]")
    ax[0, 0].legend(loc="upper right")
    ax[1, 0].plot(t, result["p_flexor"] / BAR, "C3", lw=1.0, label="flexor")
    ax[1, 0].plot(t, result["p_extensor"] / BAR, "C2", lw=1.0, label="extensor")
    ax[1, 0].set_ylabel("pressure [bar abs]")
    ax[1, 0].legend(loc="upper right")
    ax[2, 0].plot(t, result["command"], "C1", lw=0.8)
    ax[2, 0].set_ylabel("valve command [-]")
    ax[2, 0].set_xlabel("time [s]")
    for a in ax[:, 0]:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def plot_plant_result(result, title: str | None = None):
    """Any plant's run: each tracked coordinate and its reference in its display unit,
    the pressures [bar abs] (every state in Pa) and the valve commands."""
    spec = result.spec
    pressures = [s.name for s in spec.states if s.unit == "Pa"]
    rows = len(spec.tracked) + (1 if pressures else 0) + 1
    fig, ax = _figure(rows, size=(8.0, 2.2 * rows + 0.6))
    t = result.time
    from pamsim.run.result import tracking_names

    for c, (tracked, names) in enumerate(zip(spec.tracked, tracking_names(spec))):
        scale = tracked.display_scale
        if names[0] in result.names:
            ax[c, 0].plot(t, scale * result[names[0]], color="0.3", lw=1.2, label="reference")
        ax[c, 0].plot(t, scale * result[tracked.name], "C0--", lw=1.2, label="response")
        ax[c, 0].set_ylabel(f"{tracked.name} [{tracked.display_unit}]")
        ax[c, 0].legend(loc="upper right")
    row = len(spec.tracked)
    if pressures:
        for k, name in enumerate(pressures):
            ax[row, 0].plot(t, result[name] / BAR, f"C{(k + 2) % 10}", lw=1.0, label=name)
        ax[row, 0].set_ylabel("pressure [bar abs]")
        ax[row, 0].legend(loc="upper right")
        row += 1
    for k, name in enumerate(n for n in result.names if n in {c.name for c in spec.commands}):
        ax[row, 0].plot(t, result[name], f"C{(k + 1) % 10}", lw=0.8, label=name)
    ax[row, 0].set_ylabel("valve command [-]")
    ax[row, 0].set_xlabel("time [s]")
    for a in ax[:, 0]:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def plot_leg_poses(result, frames: int = 9, span_s: float | None = None):
    """The leg's poses at ``frames`` instants of its last ``span_s`` seconds (default: the
    last 1.1 s, a stride), side by side, beside the reference's poses (grey, dashed)."""
    from pamsim.plants import leg
    from pamsim.run.result import tracking_names

    t = result.time
    span = min(span_s or 1.1, float(t[-1] - t[0]))
    picks = np.searchsorted(t, np.linspace(t[-1] - span, t[-1], frames))
    picks = np.clip(picks, 0, t.size - 1)
    names = [t.name for t in result.spec.tracked]
    q = np.column_stack([result[n] for n in names])[picks]
    have_reference = all(r[0] in result.names for r in tracking_names(result.spec))
    fig, ax = _figure(1, size=(11.0, 2.9))
    axes = ax[0, 0]
    points = leg.joint_positions(result.params, q)
    width = 1.1 * float(np.sum(result.params[leg.LENGTHS:leg.LENGTHS + 3]))
    if have_reference:
        q_ref = np.column_stack([result[r[0]] for r in tracking_names(result.spec)])[picks]
        ghosts = leg.joint_positions(result.params, q_ref)
    for k in range(frames):
        dx = k * width * 0.6
        if have_reference:
            axes.plot(ghosts[k, :, 0] + dx, ghosts[k, :, 1], color="0.6", lw=1.5, ls="--")
        axes.plot(points[k, :, 0] + dx, points[k, :, 1], "C0-o", lw=2.0, ms=3.5)
        axes.plot([dx - 0.05, dx + 0.05], [0.0, 0.0], color="0.2", lw=3.0)  # the fixed hip
        axes.text(dx, 0.05, f"{t[picks[k]]:.2f} s", ha="center", va="bottom", fontsize=8)
    axes.set_aspect("equal")
    axes.set_xlabel("x [m] (poses shifted apart)")
    axes.set_ylabel("y [m]")
    axes.set_title("leg poses over the last stride: response (blue), reference (grey)",
                   fontsize=10, pad=16)
    axes.grid(alpha=0.3)
    return fig


def plot_static_force(curves: dict, eps: np.ndarray, title: str):
    """Isobaric static force curves: ``curves`` maps a label to forces [N] over ``eps``."""
    fig, ax = _figure(1, size=(7.0, 4.8))
    for label, force in curves.items():
        ax[0, 0].plot(100.0 * eps, force, lw=1.5, label=label)
    ax[0, 0].set_xlabel("contraction ratio [%]")
    ax[0, 0].set_ylabel("static force [N]")
    ax[0, 0].set_title(title, fontsize=10)
    ax[0, 0].grid(alpha=0.3)
    ax[0, 0].legend(title="gauge pressure")
    ax[0, 0].set_xlim(left=0.0)
    ax[0, 0].set_ylim(bottom=0.0)
    return fig


def plot_rig(results: list, names: list[str]):
    """Length [mm] and pressure [bar abs] against time for each rig test."""
    fig, ax = _figure(2, len(results), size=(4.0 * len(results), 5.5), sharex=False)
    for col, (res, name) in enumerate(zip(results, names)):
        ax[0, col].plot(res.time, 1e3 * res.length, "C0", lw=1.4)
        ax[0, col].set_title(name)
        ax[0, col].set_ylabel("muscle length [mm]")
        ax[1, col].plot(res.time, res.pressure / BAR, "C3", lw=1.4)
        ax[1, col].set_ylabel("pressure [bar abs]")
        ax[1, col].set_xlabel("time [s]")
        for a in ax[:, col]:
            a.grid(alpha=0.3)
    fig.suptitle("Single-muscle rig (paper Section III): load on a stop, valve opened at t = 0")
    return fig


def plot_tracking(results: dict, metrics: dict):
    """Reference and response [deg] for each named run (the paper's Fig. 6)."""
    fig, ax = _figure(len(results), size=(8.0, 2.6 * len(results)), sharex=False)
    for row, (name, res) in enumerate(results.items()):
        a = ax[row, 0]
        a.plot(res.time, np.degrees(res["reference"]), color="goldenrod", lw=1.6, label="reference")
        a.plot(res.time, np.degrees(res["theta"]), "C0--", lw=1.2, label="response")
        m = metrics[name]
        a.set_title(f"{name}: RMSE {m.rmse_deg:.2f} deg, max |e| {m.mae_deg:.2f} deg, "
                    f"NRMSE {m.nrmse_pct:.2f} %", fontsize=10)
        a.set_ylabel("knee angle [deg]")
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8)
    ax[-1, 0].set_xlabel("time [s]")
    return fig


def plot_gait(res, metrics):
    """Gait tracking: reference and response [deg], and the error [deg] (the paper's Fig. 7)."""
    fig, ax = _figure(2, size=(8.0, 5.5))
    ax[0, 0].plot(res.time, np.degrees(res["reference"]), color="goldenrod", lw=1.6,
                  label="reference (held gait samples)")
    ax[0, 0].plot(res.time, np.degrees(res["theta"]), "C0--", lw=1.2, label="response")
    ax[0, 0].set_ylabel("knee flexion [deg]")
    ax[0, 0].legend(loc="upper right", fontsize=8)
    ax[0, 0].set_title(f"Human gait (1.1 s stride): RMSE {metrics.rmse_deg:.2f} deg, max |e| "
                       f"{metrics.mae_deg:.2f} deg, NRMSE {metrics.nrmse_pct:.2f} %", fontsize=10)
    ax[1, 0].plot(res.time, np.degrees(res["error"]), "C3", lw=1.0)
    ax[1, 0].set_ylabel("error [deg]")
    ax[1, 0].set_xlabel("time [s]")
    for a in ax[:, 0]:
        a.grid(alpha=0.3)
    return fig
