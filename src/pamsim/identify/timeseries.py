"""Reading and checking measured time series for dynamic fitting (CSV).

A record is a CSV table with a header row and one sample per row; columns other
than those below are ignored, blank lines and lines starting with ``#`` (comments, e.g.
where the record came from) are skipped. Two kinds:

**Rig** (the single-muscle rig of the paper's Section III; the valve opens at t = 0):

=========================== ======== ===========================================
column                      needed   meaning
=========================== ======== ===========================================
``time_s``                  yes      time [s] from the valve's opening; rows
                                     before 0 are the rest state
``length_m``                yes      measured muscle length [m]
``pressure_bar_abs``        no       muscle pressure [bar, absolute]
                                     (or ``pressure_Pa``, absolute)
``supply_pressure_bar_abs`` no       measured supply pressure [bar, absolute]
                                     (or ``supply_pressure_Pa``); without it the
                                     scenario's constant supply is used
=========================== ======== ===========================================

**Knee** (open loop: the valve command is given, the joint responds):

====================== ======== ====================================================
column                 needed   meaning
====================== ======== ====================================================
``time_s``             yes      time [s]; the record must start at rest
``command``            yes      valve command [-] in [-1, 1], held from each sample
                                to the next
``angle_deg``          yes      measured knee angle [deg] (or ``theta_rad``)
``p_flexor_bar_abs``   no       flexor pressure [bar, absolute] (or ``p_flexor_Pa``)
``p_extensor_bar_abs`` no       extensor pressure [bar, absolute]
                                (or ``p_extensor_Pa``)
====================== ======== ====================================================

The ``_Pa`` and ``theta_rad`` spellings are those pamsim itself writes (``pamsim rig``
and ``pamsim run`` time series), so its own output can be read back as a record.

Checks, each failure a :class:`ValueError` whose message names the file, the
column and the problem:

- the file is UTF-8 CSV that :mod:`csv` reads (a field over 131,072 characters, the
  csv module's limit, is refused with its line), every row as many fields as the header;
- every needed column is present (the message lists what is needed and what was
  found), no column twice, no two spellings of one signal;
- every value of a read column is a finite number (the message gives the lines:
  header = line 1);
- ``time_s`` increases strictly; a rig record reaches past t = 0;
- lengths are positive and plausible in metres (at most 5 m: a length of 300 is
  in mm);
- angles within +-180 deg (+-pi rad);
- absolute pressures: some value at or above atmospheric (1 bar; if every value
  is below, they look gauge, or in another unit), none below half an atmosphere (a
  muscle exhausts to the atmosphere, so such a value is a gauge reading), none
  above 25 bar;
- commands within [-1, 1].
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pamsim.identify.data import check_lengths
from pamsim.io import csv_rows
from pamsim.units import BAR

ATMOSPHERE = 1.0e5       # Pa: a muscle record has some pressure above this (it pulls only above it)
HALF_ATMOSPHERE = 0.5e5   # Pa: an absolute muscle pressure below this is a gauge reading
MAX_PRESSURE = 25.0e5     # Pa: above the largest supply pamsim accepts (20 bar) with margin
MIN_ROWS = 3
LISTED_LINES = 8          # lines named in a message before "..."


@dataclass(frozen=True)
class Column:
    """One signal of a record: its name inside pamsim and the spellings a file may use."""

    signal: str                        # name inside pamsim (SI values)
    spellings: tuple[tuple[str, float], ...]  # (column name, factor to SI)
    required: bool
    check: str                         # time | length | angle | pressure | command
    description: str                   # what it is, for messages


RIG_COLUMNS = (
    Column("time", (("time_s", 1.0),), True, "time", "time"),
    Column("length", (("length_m", 1.0),), True, "length", "muscle length"),
    Column("pressure", (("pressure_bar_abs", BAR), ("pressure_Pa", 1.0)), False, "pressure",
           "muscle pressure"),
    Column("supply_pressure", (("supply_pressure_bar_abs", BAR), ("supply_pressure_Pa", 1.0)),
           False, "pressure", "supply pressure"),
)
KNEE_COLUMNS = (
    Column("time", (("time_s", 1.0),), True, "time", "time"),
    Column("command", (("command", 1.0),), True, "command", "valve command"),
    Column("theta", (("angle_deg", math.pi / 180.0), ("theta_rad", 1.0)), True, "angle",
           "knee angle"),
    Column("p_flexor", (("p_flexor_bar_abs", BAR), ("p_flexor_Pa", 1.0)), False, "pressure",
           "flexor pressure"),
    Column("p_extensor", (("p_extensor_bar_abs", BAR), ("p_extensor_Pa", 1.0)), False,
           "pressure", "extensor pressure"),
)
COLUMNS = {"rig": RIG_COLUMNS, "knee": KNEE_COLUMNS}


@dataclass(frozen=True)
class TimeSeries:
    """A checked record: SI signals by name, and where each came from.

    Attributes
    ----------
    kind : str
        ``"rig"`` or ``"knee"``.
    time : numpy.ndarray
        Sample times [s].
    signals : dict
        Every signal read besides time, by pamsim name (``length``, ``pressure``,
        ``supply_pressure``; ``command``, ``theta``, ``p_flexor``, ``p_extensor``), SI.
    columns : dict
        The file's column name of each signal (and of ``time``).
    lines : numpy.ndarray
        Line of the file of each sample (header = line 1).
    source : str
        The file.
    observed : dict
        For a signal whose sensor does not observe part of its range (readings clipped
        at a limit), a boolean array: False where the sample is not an observation, which
        fits and scores leave out. Absent: every sample is observed.
    command_before : float or None
        The command held before the record starts (what a regulator's dead time brings
        into its first samples); None: the first sample's command, as if at rest on it.
    """

    kind: str
    time: np.ndarray
    signals: dict
    columns: dict
    lines: np.ndarray
    source: str
    observed: dict = field(default_factory=dict)
    command_before: float | None = None

    def observed_of(self, signal: str) -> np.ndarray:
        """Which samples of ``signal`` are observations (all, unless declared otherwise)."""
        mask = self.observed.get(signal)
        return np.ones(self.time.size, dtype=bool) if mask is None else mask

    def __len__(self) -> int:
        return int(self.time.size)

    def __contains__(self, signal: str) -> bool:
        return signal in self.signals

    def __getitem__(self, signal: str) -> np.ndarray:
        if signal == "time":
            return self.time
        return self.signals[signal]


def _needed_text(spec: tuple[Column, ...]) -> str:
    def spelled(column: Column) -> str:
        first, *others = (name for name, _ in column.spellings)
        return first + (f" (or {', '.join(others)})" if others else "")

    needed = ", ".join(spelled(c) for c in spec if c.required)
    optional = ", ".join(spelled(c) for c in spec if not c.required)
    return f"needs {needed}" + (f"; may have {optional}" if optional else "")


def _line_list(lines, texts=None) -> str:
    shown = []
    for k, line in enumerate(lines[:LISTED_LINES]):
        shown.append(f"{line}" if texts is None else f"{line} ({texts[k]})")
    more = len(lines) - LISTED_LINES
    return ", ".join(shown) + (f" and {more} more" if more > 0 else "")


def _read_rows(path: Path, where: str) -> tuple[list[str], list[list[str]], list[int]]:
    """A CSV record's header, its data rows and the line of each row (header = line 1).

    Blank lines and lines starting with ``#`` are skipped; ``where`` starts each message.

    Raises
    ------
    ValueError
        If the file is not UTF-8 text, has no header row, a row has a number of
        fields other than the header's, or the CSV cannot be read (a field over
        :func:`csv.field_size_limit` characters); the message names the line.
    OSError
        If the file cannot be read.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not a UTF-8 text (CSV) file") from None
    header, rows, lines = None, [], []
    for line_number, row in csv_rows(text, where):
        if not any(field.strip() for field in row) or row[0].lstrip().startswith("#"):
            continue  # blank lines and comments
        if header is None:
            header = [name.strip() for name in row]
            continue
        if len(row) != len(header):
            raise ValueError(f"{where}, line {line_number}: {len(row)} fields, but the header "
                             f"has {len(header)} (a decimal comma, or a missing field?)")
        rows.append(row)
        lines.append(line_number)
    if header is None:
        raise ValueError(f"{where}: the file is empty (no header row)")
    return header, rows, lines


def _column_floats(rows: list[list[str]], index: int, factor: float, lines):
    """Field ``index`` of every row as a number times ``factor``, and the lines (with their
    text) of the fields that are not finite numbers: ``(array, bad lines, bad texts)``."""
    array = np.empty(len(rows))
    bad_lines, bad_texts = [], []
    for i, row in enumerate(rows):
        entry = row[index].strip()
        try:
            value = float(entry)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            bad_lines.append(int(lines[i]))
            bad_texts.append("empty" if not entry else repr(entry))
        array[i] = value * factor
    return array, bad_lines, bad_texts


def read_timeseries(path: str | os.PathLike, kind: str) -> TimeSeries:
    """Read and check a rig or knee record (see the module for columns and checks).

    Parameters
    ----------
    path : str or path-like
        CSV file, UTF-8, comma separated, with a header row.
    kind : {"rig", "knee"}
        Which record.

    Returns
    -------
    TimeSeries

    Raises
    ------
    ValueError
        If a column is missing, a value is not a finite number, or a check fails;
        the message names the file, the column and the problem.
    OSError
        If the file cannot be read.
    """
    if kind not in COLUMNS:
        raise ValueError(f"kind must be one of {', '.join(COLUMNS)}; got {kind!r}")
    spec = COLUMNS[kind]
    path = Path(path)
    where = f"{kind} record {path}"
    header, rows, lines = _read_rows(path, where)
    repeated = sorted({name for name in header if header.count(name) > 1 and name})
    if repeated:
        raise ValueError(f"{where}: column {', '.join(repr(n) for n in repeated)} appears more "
                         "than once in the header")
    chosen: dict[str, tuple[str, float, int]] = {}
    missing = []
    for column in spec:
        present = [(name, factor) for name, factor in column.spellings if name in header]
        if len(present) > 1:
            raise ValueError(f"{where}: columns {' and '.join(repr(n) for n, _ in present)} both "
                             f"hold the {column.description}; keep one")
        if present:
            name, factor = present[0]
            chosen[column.signal] = (name, factor, header.index(name))
        elif column.required:
            missing.append(column.spellings[0][0])
    if missing:
        raise ValueError(
            f"{where}: missing column{'s' if len(missing) > 1 else ''} "
            + ", ".join(repr(name) for name in missing)
            + f" (a {kind} record {_needed_text(spec)}; found: {', '.join(header) or 'nothing'})")
    if len(rows) < MIN_ROWS:
        raise ValueError(f"{where}: {len(rows)} data row{'s' if len(rows) != 1 else ''}; a record "
                         f"needs at least {MIN_ROWS}")
    lines = np.asarray(lines, dtype=np.int64)
    values, problems = {}, []
    for signal, (name, factor, index) in chosen.items():
        array, bad_lines, bad_texts = _column_floats(rows, index, factor, lines)
        if bad_lines:
            many = len(bad_lines) > 1
            problems.append(f"column {name!r}: {len(bad_lines)} "
                            + ("values are not finite numbers" if many
                               else "value is not a finite number")
                            + f" (NaN, empty or text), at line{'s' if many else ''} "
                            + _line_list(bad_lines, bad_texts))
        values[signal] = array
    if problems:
        raise ValueError(f"{where}: " + "; ".join(problems) + "; remove or fill those rows")
    columns = {signal: name for signal, (name, _, _) in chosen.items()}
    return checked_timeseries(kind, values, columns, lines, str(path))


def checked_timeseries(kind: str, values: dict, columns: dict, lines, source: str) -> TimeSeries:
    """Check finite SI signals (``values`` by pamsim name, ``columns`` their file names) and
    build the record; the checks of the module (besides finiteness, which is assumed)."""
    spec = {column.signal: column for column in COLUMNS[kind]}
    where = f"{kind} record {source}"
    lines = np.asarray(lines, dtype=np.int64)
    time = values["time"]
    name = columns["time"]
    steps = np.diff(time)
    if np.any(steps <= 0.0):
        bad = np.flatnonzero(steps <= 0.0)
        i = int(bad[0])
        raise ValueError(
            f"{where}: column {name!r} must increase strictly, but line {lines[i + 1]} "
            f"(t = {time[i + 1]:.9g} s) does not come after line {lines[i]} "
            f"(t = {time[i]:.9g} s)" + (f"; {bad.size} such rows in all, at lines "
                                        + _line_list([int(lines[j + 1]) for j in bad])
                                        if bad.size > 1 else "")
            + "; sort the rows, or drop repeated samples")
    if kind == "rig" and time[-1] <= 0.0:
        raise ValueError(f"{where}: column {name!r}: every time is at or before 0 (last "
                         f"{time[-1]:.6g} s); the valve opens at t = 0, so a rig record must "
                         "run past it")
    for signal, array in values.items():
        if signal == "time":
            continue
        _check_column(where, columns[signal], spec[signal].check, array, lines)
    frozen = {}
    for signal, array in values.items():
        array = np.array(array, dtype=np.float64)
        array.setflags(write=False)
        frozen[signal] = array
    lines = np.array(lines)
    lines.setflags(write=False)
    time = frozen.pop("time")
    return TimeSeries(kind, time, frozen, dict(columns), lines, source)


def _check_column(where: str, name: str, check: str, array: np.ndarray, lines) -> None:
    """One column's unit and range checks (values in SI)."""
    bar_column = name.endswith("_bar_abs")

    def shown(value: float) -> str:  # a pressure in the column's own unit
        return f"{value / BAR:.6g} bar" if bar_column else f"{value:.6g} Pa"

    if check == "length":
        check_lengths(where, name, array, lambda i: f"line {lines[i]}")
    elif check == "angle":
        limit = 180.0 if name.endswith("_deg") else math.pi
        factor = 180.0 / math.pi if name.endswith("_deg") else 1.0
        i = int(np.argmax(np.abs(array)))
        if abs(array[i]) * factor > limit * (1.0 + 1e-12):
            unit = "deg" if name.endswith("_deg") else "rad"
            raise ValueError(f"{where}: column {name!r}, line {lines[i]}: "
                             f"{array[i] * factor:g} {unit} is beyond +-{limit:g} {unit}, not a "
                             "knee angle in this unit")
    elif check == "pressure":
        if np.max(array) < ATMOSPHERE:
            raise ValueError(
                f"{where}: column {name!r}: every pressure is below atmospheric (1 bar; from "
                f"{shown(np.min(array))} to {shown(np.max(array))}); the column must hold "
                "absolute pressure: these look like gauge pressures (add the atmospheric "
                "pressure) or values in another unit"
                + (" (MPa given as bar?)" if bar_column else " (bar given as Pa?)"))
        i = int(np.argmin(array))
        if array[i] < HALF_ATMOSPHERE:
            raise ValueError(
                f"{where}: column {name!r}, line {lines[i]}: {shown(array[i])} is below half an "
                "atmosphere, which a muscle exhausting to the atmosphere never reaches; the "
                "column must hold absolute pressure: this looks like a gauge pressure (add the "
                "atmospheric pressure)")
        i = int(np.argmax(array))
        if array[i] > MAX_PRESSURE:
            raise ValueError(
                f"{where}: column {name!r}, line {lines[i]}: {shown(array[i])} is above "
                f"{MAX_PRESSURE / BAR:g} bar, not a pneumatic muscle's pressure; check the unit"
                + (" (kPa or Pa given as bar?)" if bar_column else ""))
    elif check == "command":
        outside = np.flatnonzero(np.abs(array) > 1.0)
        if outside.size:
            raise ValueError(
                f"{where}: column {name!r}: {outside.size} value"
                f"{'s' if outside.size > 1 else ''} outside [-1, 1], at line"
                f"{'s' if outside.size > 1 else ''} "
                + _line_list([int(lines[j]) for j in outside],
                             [f"{array[j]:g}" for j in outside[:LISTED_LINES]])
                + "; a valve command is a fraction of full opening (was it given in % or volts?)")
