"""Rig records in the user's own columns and units: a column map, from the command line or TOML.

A data logger writes what it writes: ``voltage`` in volts, ``stroke`` in mm,
``pressure`` in gauge bar, a ``dt`` column in ms instead of a time. A column map
says which column is which signal, in which unit, so pamsim reads the record as
it is. On the command line (``pamsim fit-dynamic --columns ...``)::

    command=voltage:V,stroke=stroke:mm,pressure=pressure:bar:gauge,sample_period=dt:ms

each entry ``signal=column:unit`` (pressures add ``:gauge`` or ``:absolute``); or in a
small TOML file (``--columns-file map.toml``)::

    [columns]
    command = { column = "voltage", unit = "V" }
    stroke = { column = "stroke", unit = "mm" }
    pressure = { column = "pressure", unit = "bar", reference = "gauge" }
    sample_period = { column = "dt", unit = "ms" }
    # atmospheric_pressure_bar = 1.013   (for gauge pressures; default the scenario's)
    # command_before = 0.0   (the command held before the record starts; default its first)

A sensor that reads off its quantity by an offset or a gain is declared with it, in the
column's unit: ``pressure = { column = "p", unit = "bar", reference = "gauge", offset =
-0.29 }`` for a transducer that reads -0.29 bar at rest (``reading = gain x value +
offset``; ``gain`` 1 and ``offset`` 0 by default), so that the atmospheric pressure is not
misused to carry a sensor's offset; and ``observed_above = 0.0`` declares that readings at or
below it (as the column reads) are a clipped sensor's, not observations: fits and scores
leave them out (:attr:`TimeSeries.observed <pamsim.identify.timeseries.TimeSeries>`).

============== ============================== =========================================
signal         units                          meaning
============== ============================== =========================================
time           s, ms                          time of each sample
sample_period  s, ms                          or: the interval since the previous sample
                                              (the first sample is at t = 0)
command        V, - (a fraction)              set point of a pressure regulator [V], or
                                              a valve command in [-1, 1], held to the
                                              next sample
stroke         m, mm                          shortening from the rest length
length         m, mm                          or: the muscle's length
pressure       Pa, kPa, bar, MPa, psi;        muscle pressure
               gauge or absolute
supply_pressure as pressure                   measured supply pressure (optional)
============== ============================== =========================================

One of ``time`` / ``sample_period`` and one of ``stroke`` / ``length`` are needed;
blank lines and lines starting with ``#`` are skipped.
The record becomes a :class:`~pamsim.identify.timeseries.TimeSeries` of kind
``rig`` in SI (absolute pressures, ``length`` and ``stroke`` both, the command as
given), checked like every record (:mod:`pamsim.identify.timeseries`); each
problem is a :class:`ValueError` naming the file, the column and the entry of the map.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pamsim.identify.timeseries import (
    TimeSeries,
    _column_floats,
    _line_list,
    _read_rows,
    checked_timeseries,
)
from pamsim.units import BAR

TIME_UNITS = {"s": 1.0, "ms": 1.0e-3}
LENGTH_UNITS = {"m": 1.0, "mm": 1.0e-3}
PRESSURE_UNITS = {"Pa": 1.0, "kPa": 1.0e3, "bar": BAR, "MPa": 1.0e6, "psi": 6894.757293168}
COMMAND_UNITS = {"V": 1.0, "-": 1.0}
SIGNALS = {"time": TIME_UNITS, "sample_period": TIME_UNITS, "command": COMMAND_UNITS,
           "stroke": LENGTH_UNITS, "length": LENGTH_UNITS, "pressure": PRESSURE_UNITS,
           "supply_pressure": PRESSURE_UNITS}
REFERENCES = ("gauge", "absolute")


@dataclass(frozen=True)
class MappedColumn:
    """One entry of a column map: the file's column, its unit and (pressures) its reference."""

    signal: str
    column: str
    unit: str
    reference: str | None = None
    offset: float = 0.0   # the reading at a zero value, in the column's unit
    gain: float = 1.0     # readings per unit of the value
    observed_above: float | None = None  # readings at or below it are not observations

    @property
    def factor(self) -> float:
        """Multiplier from the column's unit to SI."""
        return SIGNALS[self.signal][self.unit]


@dataclass(frozen=True)
class ColumnMap:
    """Which column of a record holds which signal, in which unit."""

    columns: dict
    atmospheric_pressure: float | None = None  # Pa, for gauge pressures
    source: str = "--columns"
    command_before: float | None = None  # the command held before the record starts

    def __post_init__(self):
        where = self.source
        entries = self.columns
        if not entries:
            raise ValueError(f"{where}: no column given; name at least time (or sample_period) "
                             "and stroke (or length)")
        for one, other in (("time", "sample_period"), ("stroke", "length")):
            if one in entries and other in entries:
                raise ValueError(f"{where}: give {one} or {other}, not both")
            if one not in entries and other not in entries:
                raise ValueError(f"{where}: a rig record needs {one} (or {other})")
        for entry in entries.values():
            if entry.signal in ("pressure", "supply_pressure") and entry.reference is None:
                raise ValueError(f"{where}: {entry.signal}: say whether {entry.column!r} is "
                                 "gauge or absolute (e.g. pressure=p:bar:gauge)")

    @property
    def commanded(self) -> bool:
        """Whether the record has a command column."""
        return "command" in self.columns


def _entry(signal: str, column: str, unit: str, reference: str | None, where: str,
           offset=0.0, gain=1.0, observed_above=None) -> MappedColumn:
    if signal not in SIGNALS:
        raise ValueError(f"{where}: unknown signal {signal!r}; signals are "
                         + ", ".join(SIGNALS))
    if not column:
        raise ValueError(f"{where}: {signal}: no column name")
    units = SIGNALS[signal]
    if unit not in units:
        raise ValueError(f"{where}: {signal}: unit {unit!r} is not one of "
                         + ", ".join(units))
    if reference is not None and reference not in REFERENCES:
        raise ValueError(f"{where}: {signal}: reference {reference!r} must be gauge or absolute")
    if reference is not None and units is not PRESSURE_UNITS:
        raise ValueError(f"{where}: {signal}: only a pressure is gauge or absolute")
    for name, value, low, high in (("offset", offset, -1e6, 1e6), ("gain", gain, 1e-3, 1e3)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                low <= value <= high):
            raise ValueError(f"{where}: {signal}: {name} = {value!r} must be a number in "
                             f"[{low:g}, {high:g}]" + (f" ({unit})" if name == "offset" else
                                                       " (readings per unit of the value)"))
    if signal in ("time", "sample_period") and (offset != 0.0 or gain != 1.0):
        raise ValueError(f"{where}: {signal}: a clock has no offset or gain to declare")
    if observed_above is not None:
        if signal not in ("stroke", "length", "pressure", "supply_pressure"):
            raise ValueError(f"{where}: {signal}: only a measured signal (stroke, length, "
                             "pressure) has readings that are not observed")
        if isinstance(observed_above, bool) or not isinstance(observed_above, (int, float)) \
                or not abs(observed_above) <= 1e6:
            raise ValueError(f"{where}: {signal}: observed_above = {observed_above!r} must be "
                             f"a number ({unit}, as the column reads)")
        observed_above = float(observed_above)
    return MappedColumn(signal, column, unit, reference, float(offset), float(gain),
                        observed_above)


def parse_column_map(text: str, atmospheric_pressure: float | None = None) -> ColumnMap:
    """A column map from ``signal=column:unit[:gauge|absolute],...`` (the ``--columns`` option).

    Raises
    ------
    ValueError
        For a malformed entry, an unknown signal or unit, a signal given twice, a
        pressure without gauge or absolute, or a missing time or stroke.
    """
    where = "--columns"
    entries = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        signal, equals, rest = item.partition("=")
        parts = rest.split(":")
        if not equals or len(parts) not in (2, 3):
            raise ValueError(f"{where}: {item!r} is not signal=column:unit (a pressure: "
                             "signal=column:unit:gauge or :absolute), e.g. stroke=s:mm")
        signal = signal.strip()
        if signal in entries:
            raise ValueError(f"{where}: {signal} given twice")
        entries[signal] = _entry(signal, parts[0].strip(), parts[1].strip(),
                                 parts[2].strip() if len(parts) == 3 else None, where)
    return ColumnMap(entries, atmospheric_pressure, where)


def load_column_map(path: str | Path) -> ColumnMap:
    """A column map from a TOML file's ``[columns]`` table (see the module).

    Raises
    ------
    ValueError
        If the file cannot be read, is not TOML, or an entry is invalid.
    """
    where = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise ValueError(f"{where}: cannot read the column map: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{where}: not valid TOML: {error}") from None
    table = data.get("columns")
    if not isinstance(table, dict):
        raise ValueError(f"{where}: needs a [columns] table")
    unknown = sorted(set(data) - {"columns"})
    if unknown:
        raise ValueError(f"{where}: unknown key {', '.join(unknown)}; the file holds [columns]")
    command_before = table.pop("command_before", None)
    if command_before is not None and (isinstance(command_before, bool) or not isinstance(
            command_before, (int, float)) or not abs(command_before) <= 1e3):
        raise ValueError(f"{where}: columns.command_before = {command_before!r}: give the "
                         "command held before the record starts, in the command's unit")
    atmosphere = table.pop("atmospheric_pressure_bar", None)
    if atmosphere is not None and not (isinstance(atmosphere, (int, float))
                                       and 0.5 <= atmosphere <= 1.2):
        raise ValueError(f"{where}: columns.atmospheric_pressure_bar = {atmosphere!r}: give "
                         "the atmosphere in bar, within [0.5, 1.2]")
    entries = {}
    for signal, spec in table.items():
        at = f"{where}: columns.{signal}"
        if not isinstance(spec, dict) or not isinstance(spec.get("column"), str):
            raise ValueError(f"{at}: must be {{ column = \"name\", unit = \"...\" }}")
        extra = sorted(set(spec) - {"column", "unit", "reference", "offset", "gain",
                                    "observed_above"})
        if extra:
            raise ValueError(f"{at}: unknown key {', '.join(extra)} (keys: column, unit, "
                             "reference, offset, gain, observed_above)")
        if "unit" not in spec:
            raise ValueError(f"{at}: needs its unit (one of {', '.join(SIGNALS.get(signal, {}))})")
        entries[signal] = _entry(signal, spec["column"], str(spec["unit"]),
                                 spec.get("reference"), where, spec.get("offset", 0.0),
                                 spec.get("gain", 1.0), spec.get("observed_above"))
    if command_before is not None and "command" not in entries:
        raise ValueError(f"{where}: columns.command_before is given, but no command column")
    return ColumnMap(entries, None if atmosphere is None else atmosphere * BAR, where,
                     None if command_before is None else float(command_before))


def read_mapped_record(path: str | Path, mapping: ColumnMap, *, rest_length: float,
                       atmospheric_pressure: float) -> TimeSeries:
    """Read a rig record through a column map, in SI (see the module).

    Parameters
    ----------
    path : str or path-like
        CSV file with a header row.
    mapping : ColumnMap
        Which column is which signal.
    rest_length : float
        The muscle's rest length [m], to turn a stroke into a length (and back).
    atmospheric_pressure : float
        For gauge pressures [Pa], unless the map gives its own.

    Raises
    ------
    ValueError
        Naming the file, the column and the problem.
    """
    path = Path(path)
    where = f"rig record {path}"
    try:
        header, rows, lines = _read_rows(path, where)
    except OSError as error:
        raise ValueError(f"{where}: cannot read the file: {error.strerror}") from None
    missing = [e.column for e in mapping.columns.values() if e.column not in header]
    if missing:
        raise ValueError(f"{where}: no column {', '.join(repr(c) for c in missing)} (named in "
                         f"{mapping.source}); found: {', '.join(header)}")
    if len(rows) < 3:
        raise ValueError(f"{where}: {len(rows)} data rows; a record needs at least 3")
    atmosphere = mapping.atmospheric_pressure or atmospheric_pressure
    raw, problems, observed = {}, [], {}
    for signal, entry in mapping.columns.items():
        values, bad, texts = _column_floats(rows, header.index(entry.column), entry.factor,
                                            lines)
        if bad:
            problems.append(f"column {entry.column!r}: not a finite number at line"
                            f"{'s' if len(bad) > 1 else ''} {_line_list(bad, texts)}")
        if entry.observed_above is not None:  # compared as the column reads
            mask = values > entry.observed_above * entry.factor
            if mask.sum() < 3:
                problems.append(f"column {entry.column!r}: fewer than 3 readings above "
                                f"observed_above = {entry.observed_above:g} {entry.unit}")
            mask.setflags(write=False)
            observed[signal] = mask
        if entry.offset != 0.0 or entry.gain != 1.0:  # the sensor's reading -> the value
            values = (values - entry.offset * entry.factor) / entry.gain
        if entry.reference == "gauge":
            values = values + atmosphere
        raw[signal] = values
    if problems:
        raise ValueError(f"{where}: " + "; ".join(problems) + "; remove or fill those rows")
    columns = {signal: entry.column for signal, entry in mapping.columns.items()}
    if "sample_period" in raw:
        period = raw.pop("sample_period")
        if np.any(period[1:] <= 0.0):
            i = int(np.flatnonzero(period[1:] <= 0.0)[0]) + 1
            raise ValueError(f"{where}: column {columns['sample_period']!r}, line {lines[i]}: "
                             f"a sample period must be positive; got {period[i]:g} s")
        # summed periods, rounded to a picosecond so that 100 x 10 ms is 1 s
        raw["time"] = np.round(np.concatenate([[0.0], np.cumsum(period[1:])]), 12)
        columns["time"] = columns.pop("sample_period")
    if "stroke" in raw:
        raw["length"] = rest_length - raw["stroke"]
        columns["length"] = columns["stroke"]
    else:
        raw["stroke"] = rest_length - raw["length"]
        columns["stroke"] = columns["length"]
    command, stroke = raw.pop("command", None), raw.pop("stroke")
    stroke_column = columns.pop("stroke")
    command_column = columns.pop("command", None)
    try:
        record = checked_timeseries("rig", raw, columns, lines, str(path))
    except ValueError as error:
        raise ValueError(f"{error} (read through {mapping.source})") from None
    signals = dict(record.signals)
    signals["stroke"] = stroke
    record.columns["stroke"] = stroke_column
    if command is not None:
        signals["command"] = command
        record.columns["command"] = command_column
    for array in signals.values():
        array.setflags(write=False)
    if "length" in observed or "stroke" in observed:  # one sensor, two names
        observed["length"] = observed["stroke"] = observed.get("stroke", observed.get("length"))
    return TimeSeries("rig", record.time, signals, record.columns, record.lines, record.source,
                      observed, mapping.command_before)
