"""The result of a simulation: named signals with units, metrics, table and plot."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pamsim.io import atomic_write
from pamsim.metrics import TrackingMetrics, tracking_metrics
from pamsim.plants.knee import (
    OUTPUT_NAMES,
    OUTPUT_UNITS,
    STATE_NAMES,
    STATE_UNITS,
    THREE_THREE_PAIR,
    VALVE_LAYOUT,
    outputs_along,
)

_EXTRA_UNITS = {"time": "s", "command": "-", "command_extensor": "-", "reference": "rad",
                "error": "rad"}
UNITS = {**_EXTRA_UNITS, **dict(zip(STATE_NAMES, STATE_UNITS)),
         **dict(zip(OUTPUT_NAMES, OUTPUT_UNITS))}


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run sampled at the control instants.

    Signals (SI; see :data:`UNITS`): ``time``, the states ``theta``, ``omega``,
    ``p_flexor``, ``p_extensor`` (absolute), ``air_in_flexor``, ``air_in_extensor``,
    the valve openings, the valve ``command`` applied from each instant on (of the
    5/3 valve, or of the flexor's 3/3 valve, with ``command_extensor`` for the
    other one), the ``reference`` and the
    ``error = reference - theta``, and the outputs ``eps_*``, ``force_*``,
    ``mdot_*`` (into each muscle) and ``volume_*``. Index by name:
    ``result["theta"]``. The outputs are computed from the states, by the plant's
    own laws, the first time one is asked for.
    """

    time: np.ndarray
    states: np.ndarray
    commands: np.ndarray  # (n, 2): the command(s) applied from each instant on
    reference: np.ndarray | None  # None for an open-loop run
    params: np.ndarray
    engine: str
    stats: dict = field(default_factory=dict)

    @property
    def command(self) -> np.ndarray:
        """The (first) valve command from each instant on [-]."""
        return self.commands[:, 0]

    @property
    def two_valves(self) -> bool:
        """True for the 3/3 pair (two commands)."""
        return self.params[VALVE_LAYOUT] == THREE_THREE_PAIR

    def __repr__(self) -> str:
        """One line: engine, method, samples, time span and, in closed loop, the NRMSE."""
        n = int(self.time.size)
        span = f"{self.time[0]:g}..{self.time[-1]:g} s" if n else "empty"
        method = self.stats.get("method")
        text = (f"SimulationResult(engine={self.engine!r}"
                + (f", method={method!r}" if method else "")
                + f", samples={n}, time={span}")
        if self.reference is not None and n:
            try:
                text += f", nrmse_pct={self.metrics().nrmse_pct:.4g}"
            except ValueError:  # a constant reference has no NRMSE
                pass
        return text + ")"

    @cached_property
    def outputs(self) -> np.ndarray:
        """Plant outputs at every sample, shape (n, len(OUTPUT_NAMES))."""
        return outputs_along(self.states, self.commands, self.params)

    @property
    def names(self) -> tuple[str, ...]:
        """Every signal name (an open-loop run has no ``reference`` and ``error``)."""
        tracking = ("reference", "error") if self.reference is not None else ()
        commands = ("command", "command_extensor") if self.two_valves else ("command",)
        return ("time",) + STATE_NAMES + commands + tracking + OUTPUT_NAMES

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        if name in STATE_NAMES:
            return self.states[:, STATE_NAMES.index(name)]
        if name == "command":
            return self.command
        if name == "command_extensor" and self.two_valves:
            return self.commands[:, 1]
        if name in ("reference", "error") and self.reference is not None:
            return self.reference if name == "reference" else self.reference - self.states[:, 0]
        if name in OUTPUT_NAMES:
            return self.outputs[:, OUTPUT_NAMES.index(name)]
        raise KeyError(f"no signal {name!r}; signals are {', '.join(self.names)}")

    def unit(self, name: str) -> str:
        """SI unit of a signal."""
        self[name]  # raise a clear KeyError for an unknown name
        return UNITS[name]

    def metrics(self) -> TrackingMetrics:
        """RMSE, maximum absolute error [deg] and NRMSE [%] over the whole run."""
        if self.reference is None:
            raise ValueError("an open-loop run has no reference to score against")
        return tracking_metrics(self.reference, self["theta"])

    def to_pandas(self):
        """A DataFrame with one column per signal, named ``<signal>_<unit>``."""
        import pandas as pd

        return pd.DataFrame({column_name(n, UNITS[n]): self[n] for n in self.names})

    def to_csv(self, path) -> Path:
        """Write the signals to CSV (SI, unit in each column name), atomically."""
        frame = self.to_pandas()
        return atomic_write(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.9g"))

    def plot(self, title: str | None = None):
        """Figure: angle and reference [deg], pressures [bar], valve command."""
        from pamsim.plots import plot_result

        return plot_result(self, title=title)


def column_name(name: str, unit: str) -> str:
    """Column name carrying the unit: ``theta_rad``, ``p_flexor_Pa``, ``volume_flexor_m3``."""
    unit = unit.replace("/", "_per_").replace("^", "").replace(" ", "")
    return name if unit == "-" else f"{name}_{unit}"
