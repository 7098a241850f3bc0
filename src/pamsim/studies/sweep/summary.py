"""What a sweep did and where it stands: :class:`SweepSummary`, the best run, percentiles."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from pamsim.studies.sweep.spec import Sweep
from pamsim.studies.sweep.store import SUMMARY_FILE


@dataclasses.dataclass(frozen=True)
class SweepSummary:
    """What a call of :func:`run_sweep` did and where the sweep stands.

    ``done`` runs were simulated by this call, ``skipped`` were already in the results;
    ``failed`` and ``invalid`` count every row of the results; ``best`` is the run with
    the smallest NRMSE (by RMSE if no run has an NRMSE) with its parameter values;
    ``dropped_bytes`` is the size of the incomplete last row an interruption had left;
    ``nrmse_percentiles`` the 5th, 50th and 95th percentiles of NRMSE [%] over the runs
    that did not fail (the lines of the histogram of ``nrmse.png``), None if none has one;
    ``oscillating`` counts the runs whose loop oscillated (column ``oscillating``).
    """

    name: str
    out: str
    runs: int
    done: int
    skipped: int
    completed: int
    failed: int
    invalid: int
    best: dict | None
    wall_time_s: float
    scheduler: str
    files: tuple[str, ...]
    dropped_bytes: int = 0
    nrmse_percentiles: dict | None = None
    oscillating: int = 0

    @property
    def complete(self) -> bool:
        """Whether every run of the sweep is in the results."""
        return self.completed == self.runs

    def as_dict(self) -> dict:
        """Plain dict, for JSON."""
        return {**dataclasses.asdict(self), "files": list(self.files), "complete": self.complete,
                "left": self.runs - self.completed}

    def line(self) -> str:
        """One line for the terminal."""
        text = (f"sweep {self.name}: {self.runs} runs, {self.done} done, {self.skipped} skipped, "
                f"{self.failed} failed")
        if self.invalid:
            text += f" ({self.invalid} invalid)"
        if self.oscillating:
            text += f", {self.oscillating} oscillating"
        if self.dropped_bytes:
            text += " (an incomplete last row, left by an interruption, was dropped and rerun)"
        if not self.complete:
            text += f", {self.runs - self.completed} left (rerun to continue)"
        if self.nrmse_percentiles is not None and self.runs > 1:
            p = self.nrmse_percentiles
            text += f"; NRMSE 5/50/95th percentiles {p['5']:.3f} / {p['50']:.3f} / {p['95']:.3f} %"
        if self.best is not None:
            key = self.best["ranked_by"]
            unit = " %" if key == "nrmse_pct" else (
                " deg" if key == "rmse_deg" else " " + key.removeprefix("rmse").lstrip("_"))
            parameters = self.best["parameters"]
            values = (", ".join(f"{k} = {_short(v)}" for k, v in parameters.items())
                      if len(parameters) <= 3 else f"{SUMMARY_FILE} has its parameters")
            text += (f"; best run {self.best['run']}: {key.split('_')[0].upper()} "
                     f"{self.best[key]:.3f}{unit} ({values})")
        return text + f"  -> {self.out}/" + ", ".join(self.files)


def _short(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _read_results(path: Path, sweep: Sweep):
    import pandas as pd

    frame = pd.read_csv(path, keep_default_na=False, na_values=[""],
                        dtype={"message": str, "failed": str, "oscillating": str})
    frame["failed"] = frame["failed"] == "True"
    frame["oscillating"] = frame["oscillating"].map({"True": True, "False": False})
    return frame.sort_values("run").reset_index(drop=True)


def _best(frame, sweep: Sweep) -> dict | None:
    ok = frame[~frame["failed"]]
    names = sweep.metric_names
    for key in ("nrmse_pct", names[0]):
        ranked = ok[ok[key].notna()]
        if len(ranked):
            row = ranked.loc[ranked[key].idxmin()]
            return {"run": int(row["run"]), "ranked_by": key,
                    **{m: float(row[m]) for m in names},
                    "air_use_NL": float(row["air_use_NL"]),
                    "valve_saturation_pct": float(row["valve_saturation_pct"]),
                    "oscillating": _flag(row["oscillating"]),
                    "parameters": {name: _plain(row[name]) for name in sweep.names}}
    return None


PERCENTILES = (5, 50, 95)


def _percentiles(frame) -> dict | None:
    """5th, 50th, 95th percentiles of NRMSE [%] over the runs that did not fail."""
    values = frame.loc[~frame["failed"], "nrmse_pct"].dropna().to_numpy(float)
    if values.size == 0:
        return None
    return {str(q): float(np.percentile(values, q)) for q in PERCENTILES}


def _flag(value) -> bool | None:
    """A True/False cell as a bool; an empty one (not judged, or failed) as None."""
    return None if value is None or (isinstance(value, float) and np.isnan(value)) else bool(
        value)


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


__all__ = ["PERCENTILES", "SweepSummary"]
