"""The result of a simulation: named signals with units, metrics, table and plot."""
from __future__ import annotations

import importlib
import io
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pamsim.io import atomic_write
from pamsim.metrics import TrackingMetrics, tracking_metrics
from pamsim.plants import knee
from pamsim.plants.spec import PlantSpec


def tracking_names(spec: PlantSpec) -> tuple[tuple[str, str], ...]:
    """``(reference, error)`` signal names of each tracked coordinate: ``reference`` and
    ``error`` for a plant that tracks one, ``reference_<name>`` and ``error_<name>`` for
    each of several."""
    if len(spec.tracked) == 1:
        return (("reference", "error"),)
    return tuple((f"reference_{t.name}", f"error_{t.name}") for t in spec.tracked)


def signal_units(spec: PlantSpec) -> dict[str, str]:
    """SI unit of every signal of a result of a ``spec`` plant, by name."""
    tracking = {}
    for tracked, names in zip(spec.tracked, tracking_names(spec)):
        unit = spec.states[tracked.state].unit
        tracking.update(dict.fromkeys(names, unit))
    return {"time": "s", **{c.name: c.unit for c in spec.commands}, **tracking,
            **dict(zip(spec.state_names, spec.state_units)),
            **dict(zip(spec.output_names, spec.output_units))}


#: The knee's signals' units (see :func:`signal_units` for any plant).
UNITS = signal_units(knee.SPEC)


@dataclass(frozen=True)
class CoordinateMetrics:
    """Table II's metrics of a tracked coordinate in its display unit (``unit``): RMSE,
    maximum absolute error and NRMSE [%] (None for a constant reference)."""

    rmse: float
    max_abs_error: float
    nrmse_pct: float | None
    unit: str

    def as_dict(self) -> dict:
        """The metrics by name, the unit in the names: ``rmse_mm``, ``max_abs_error_mm``,
        ``nrmse_pct`` (None for a constant reference)."""
        unit = self.unit.replace("/", "_per_").replace(" ", "")
        return {f"rmse_{unit}": self.rmse, f"max_abs_error_{unit}": self.max_abs_error,
                "nrmse_pct": self.nrmse_pct}


@dataclass(frozen=True)
class PlantMetrics:
    """Table II's metrics of every tracked coordinate of a plant, and their aggregate.

    ``coordinates`` holds each coordinate's :class:`CoordinateMetrics` by name. The
    aggregate is the batch engine's (:func:`pamsim.engine.loop.tracking_metrics_into`):
    ``nrmse_pct`` the mean of the NRMSEs of the coordinates whose reference moves (a
    locked joint's constant reference has none; None when none moves), ``rmse`` the root mean square of their RMSEs and ``max_abs_error`` the
    largest, both in ``unit``, the coordinates' common display unit (None when their
    units differ: then only the NRMSE aggregates them meaningfully). A plant that tracks
    one coordinate has that coordinate's metrics as its aggregate.
    """

    coordinates: dict
    rmse: float
    max_abs_error: float
    nrmse_pct: float | None
    unit: str | None

    def as_dict(self) -> dict:
        """Per coordinate its metrics (``{"x": {"rmse_mm": ...}}``), then the aggregate."""
        return {"coordinates": {name: m.as_dict() for name, m in self.coordinates.items()},
                "rmse": self.rmse, "max_abs_error": self.max_abs_error,
                "nrmse_pct": self.nrmse_pct, "unit": self.unit}

    def nrmse_text(self) -> str:
        """The aggregate NRMSE for a line of text ("n/a" for a constant reference)."""
        return "n/a" if self.nrmse_pct is None else f"{self.nrmse_pct:.3f} %"


def coordinate_metrics(reference: np.ndarray, response: np.ndarray, unit: str,
                       scale: float) -> CoordinateMetrics:
    """Table II's metrics of one coordinate from its reference and response [SI], shown in
    ``unit`` (``scale`` times SI)."""
    reference = scale * np.asarray(reference, dtype=np.float64)
    error = reference - scale * np.asarray(response, dtype=np.float64)
    span = float(np.max(reference) - np.min(reference))
    rmse = float(np.sqrt(np.mean(error ** 2)))
    return CoordinateMetrics(rmse, float(np.max(np.abs(error))),
                             100.0 * rmse / span if span > 0.0 else None, unit)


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
    spec: PlantSpec = knee.SPEC  # what the plant's vectors hold

    @cached_property
    def _plant(self):
        return importlib.import_module(self.spec.module)

    @property
    def command(self) -> np.ndarray:
        """The (first) valve command from each instant on [-]."""
        return self.commands[:, 0]

    @property
    def two_valves(self) -> bool:
        """True for the 3/3 pair (two commands)."""
        return self._plant.n_commands(self.params) == 2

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

    def air_drawn(self) -> np.ndarray | None:
        """Air drawn from the supply by each muscle [kg], for a plant other than the knee
        that declares the rule (its module's ``air_drawn``, e.g. the leg's); None otherwise
        (the knee's: :func:`pamsim.app.air.air_use`)."""
        rule = getattr(self._plant, "air_drawn", None) if self.spec is not knee.SPEC else None
        return None if rule is None else np.asarray(rule(self.states, self.commands,
                                                          self.params))

    @cached_property
    def outputs(self) -> np.ndarray:
        """Plant outputs at every sample, shape (n, len(OUTPUT_NAMES))."""
        from pamsim.engine.dispatch import outputs_along

        return outputs_along(self._plant, self.states, self.commands, self.params)

    @property
    def _commands(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.spec.commands[:self._plant.n_commands(self.params)])

    @property
    def names(self) -> tuple[str, ...]:
        """Every signal name (an open-loop run has no ``reference`` and ``error``)."""
        tracking = (sum(tracking_names(self.spec), ()) if self.reference is not None
                    else ())
        return (("time",) + self.spec.state_names + self._commands + tracking
                + self.spec.output_names)

    def __getitem__(self, name: str) -> np.ndarray:
        spec = self.spec
        if name == "time":
            return self.time
        if name in spec.state_names:
            return self.states[:, spec.state_index(name)]
        if name in self._commands:
            return self.commands[:, self._commands.index(name)]
        if self.reference is not None:
            for c, names in enumerate(tracking_names(spec)):
                if name in names:
                    reference = (self.reference if self.reference.ndim == 1
                                 else self.reference[:, c])
                    if name == names[0]:
                        return reference
                    return reference - self.states[:, spec.tracked[c].state]
        if name in spec.output_names:
            return self.outputs[:, spec.output_names.index(name)]
        raise KeyError(f"no signal {name!r}; signals are {', '.join(self.names)}")

    def unit(self, name: str) -> str:
        """SI unit of a signal."""
        self[name]  # raise a clear KeyError for an unknown name
        return signal_units(self.spec)[name]

    def metrics(self) -> TrackingMetrics | PlantMetrics:
        """RMSE, maximum absolute error [deg] and NRMSE [%] over the whole run (for a
        plant other than the knee, a :class:`PlantMetrics`: each tracked coordinate's in
        its display unit, and their aggregate)."""
        if self.reference is None:
            raise ValueError("an open-loop run has no reference to score against")
        spec = self.spec
        if spec is knee.SPEC:
            return tracking_metrics(self.reference, self[spec.tracked[0].name])
        per = {t.name: coordinate_metrics(self[names[0]], self[t.name], t.display_unit,
                                          t.display_scale)
               for t, names in zip(spec.tracked, tracking_names(spec))}
        values = list(per.values())
        if len(values) == 1:
            one = values[0]
            return PlantMetrics(per, one.rmse, one.max_abs_error, one.nrmse_pct, one.unit)
        units = {m.unit for m in values}
        nrmse = [m.nrmse_pct for m in values if m.nrmse_pct is not None]
        return PlantMetrics(
            per, float(np.sqrt(np.mean([m.rmse ** 2 for m in values]))),
            max(m.max_abs_error for m in values),
            float(np.mean(nrmse)) if nrmse else None,
            units.pop() if len(units) == 1 else None)

    def to_pandas(self):
        """A DataFrame with one column per signal, named ``<signal>_<unit>``."""
        import pandas as pd

        units = signal_units(self.spec)
        return pd.DataFrame({column_name(n, units[n]): self[n] for n in self.names})

    def to_csv(self, path) -> Path:
        """Write the signals to CSV (SI, unit in each column name, nine significant digits,
        an empty cell for a missing value, as :meth:`to_pandas` then ``to_csv`` writes
        them), atomically."""
        text = self.csv_text()
        return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    def csv_text(self) -> str:
        """The text :meth:`to_csv` writes."""
        units = signal_units(self.spec)
        header = ",".join(column_name(n, units[n]) for n in self.names)
        data = np.column_stack([self[n] for n in self.names])
        buffer = io.StringIO()
        np.savetxt(buffer, data, fmt="%.9g", delimiter=",", header=header, comments="")
        text = buffer.getvalue()
        return _NAN_CELL.sub(r"\1", text) if np.isnan(data).any() else text

    def plot(self, title: str | None = None):
        """Figure: angle and reference [deg], pressures [bar], valve command (for another
        plant: each tracked coordinate in its display unit, its pressures and commands)."""
        from pamsim.plots import plot_plant_result, plot_result

        if self.spec is not knee.SPEC:
            return plot_plant_result(self, title=title)
        return plot_result(self, title=title)


#: A missing value as numpy writes it, to be left empty.
_NAN_CELL = re.compile(r"(^|,)nan(?=,|$)", re.MULTILINE)


def column_name(name: str, unit: str) -> str:
    """Column name carrying the unit: ``theta_rad``, ``p_flexor_Pa``, ``volume_flexor_m3``."""
    unit = unit.replace("/", "_per_").replace("^", "").replace(" ", "")
    return name if unit == "-" else f"{name}_{unit}"
