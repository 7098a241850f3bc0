"""The page's plots as a matplotlib figure, for the PNG download (object API, no global state)."""
from __future__ import annotations

import io

import numpy as np

from pamsim.app.session import PANELS, PINNED_COLOUR, Run, Session, file_stem, plot_columns


def metrics_line(run: Run) -> str:
    """``RMSE 1.278 deg, max |e| 2.698 deg, NRMSE 2.129 %, air 16.3 NL``."""
    m = run.metrics
    return (f"RMSE {m.rmse_deg:.3f} deg, max |e| {m.mae_deg:.3f} deg, NRMSE {m.nrmse_text()}, "
            f"air {run.air.total_normal_litres:.3g} NL")


def page_figure(run: Run, pinned: Run | None = None):
    """Angle and reference, error, pressures, valve command and forces against time.

    A pinned run is drawn dashed and grey behind the current one.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.0, 10.0), layout="constrained")
    axes = fig.subplots(len(PANELS), 1, sharex=True, squeeze=False)[:, 0]
    current = plot_columns(run.result)
    before = plot_columns(pinned.result) if pinned is not None else None
    for ax, (ylabel, lines) in zip(axes, PANELS):
        for column, label, colour in lines:
            if np.all(np.isnan(current[column])) and (
                    before is None or np.all(np.isnan(before[column]))):
                continue  # the extensor's command of a 5/3 valve: there is none
            if before is not None:
                ax.plot(before["time_s"], before[column], color=PINNED_COLOUR, lw=0.9, ls="--",
                        label=f"{label} (pinned)")
            ax.plot(current["time_s"], current[column], color=colour, lw=1.0, label=label)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time [s]")
    title = f"{run.scenario.name}: {metrics_line(run)}"
    if pinned is not None:
        title += f"\npinned: {metrics_line(pinned)}"
    fig.suptitle(title, fontsize=10)
    return fig


def figure_png(session: Session) -> tuple[str, bytes]:
    """``(file name, PNG bytes)`` of the page's plots for the session's current (and pinned)
    run."""
    run = session.require_run()
    buffer = io.BytesIO()
    page_figure(run, session.pinned).savefig(buffer, format="png", dpi=110)
    return f"{file_stem(run.scenario.name)}.png", buffer.getvalue()
