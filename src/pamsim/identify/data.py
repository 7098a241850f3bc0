"""Reading and checking a measured static force map of a McKibben muscle.

A force map is a CSV table with a header row and one measured point per row. The
columns pamsim reads (others are ignored) are, in SI units:

=============== ===============================================================
``L_m``         length of the muscle held during the test [m]
``L_nominal_m`` nominal (rest) length l0 [m]; one value for the whole map
``p_gauge_Pa``  gauge pressure in the muscle [Pa]
``F_N``         tensile force [N]; 0 where the muscle is slack
=============== ===============================================================

The contraction ratio is ``eps = (L_nominal - L) / L_nominal``.

What :func:`read_force_map` and :func:`force_map_from_arrays` check, each failure
a :class:`ValueError` whose message names the column and the problem:

- the file is UTF-8 CSV that :mod:`csv` reads (a field over 131,072 characters, the
  csv module's limit, is refused with its line), every row as many fields as the header;
- every required column is present, every value a finite number (no NaN, no
  empty field, no text);
- lengths are plausible in metres: positive and at most 5 m (a value of 300 is a
  length in mm given in metres), ``L_m`` at most 25 % longer than ``L_nominal_m``
  (a McKibben muscle stretches a few per cent at most), and one nominal length
  per map (a map describes one muscle);
- pressures are gauge pressures in Pa: at least one above zero gauge (a map whose
  pressures are all at or below zero gauge is absolute-minus-something or has the
  wrong sign), none below -1 atm (below vacuum), the largest at least 1 kPa (a
  smaller one is bar or MPa given as Pa) and at most 500 bar;
- forces: at least one above zero, none below -1 % of the largest (a muscle
  cannot push; a small negative reading from the load cell's offset is accepted);
- **unique**: one force per (``L_m``, ``p_gauge_Pa``) point; average repeated
  measurements first;
- **monotonic**: at each length the force does not fall as the pressure rises,
  and at each pressure it does not rise as the muscle shortens, beyond a tolerance
  of 2 % of the map's force range (measurement noise and hysteresis). A larger
  violation means swapped or mislabelled columns. Rows may come in any order.

Negative gauge pressures above -1 atm are accepted (every law gives zero force
there), and so are zero forces: a slack point is data, and a law must predict
slack there too.

The shipped maps of a Festo DMSP-20-300 (:func:`festo_dmsp_20_300`) and a Festo
DMSP-10-250 (:func:`festo_dmsp_10_250`) are the measured force maps of M. Martens,
I. Boblan, "Modeling the Static Force of a Festo Pneumatic Muscle Actuator: A New
Approach and a Comparison to Existing Models", Actuators 6(4), 33, 2017,
doi:10.3390/act6040033, Appendices A1 and A2, CC BY 4.0: cite it wherever its data
are used.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from pamsim.io import csv_rows
from pamsim.units import BAR

ATMOSPHERE = 101325.0  # Pa

REQUIRED_COLUMNS = ("L_m", "L_nominal_m", "p_gauge_Pa", "F_N")
MAX_LENGTH = 5.0               # m, the bound of MuscleParams.rest_length_m
MAX_STRETCH = 0.25             # L_m at most 25 % longer than L_nominal_m
MIN_MAX_PRESSURE = 1.0e3       # Pa: a largest pressure below 1 kPa is bar or MPa given as Pa
MAX_PRESSURE = 5.0e7           # Pa, 500 bar
NEGATIVE_FORCE_FRACTION = 0.01  # of the largest force: load-cell offset
MONOTONIC_TOLERANCE = 0.02     # of the force range
HOLDOUT_TOLERANCE = 0.25 * BAR  # Pa: a requested holdout pressure selects a level this close

FESTO_DMSP_10_250_FILE = "festo_dmsp_10_250_force_map.csv"
FESTO_DMSP_10_250_RADIUS = 0.005  # m: 10 mm nominal inner diameter
FESTO_DMSP_20_300_FILE = "festo_dmsp_20_300_force_map.csv"
FESTO_DMSP_20_300_RADIUS = 0.010  # m: 20 mm nominal inner diameter
FESTO_DMSP_20_300_CITATION = (
    "M. Martens, I. Boblan, Modeling the Static Force of a Festo Pneumatic Muscle Actuator: "
    "A New Approach and a Comparison to Existing Models, Actuators 6(4), 33, 2017, "
    "doi:10.3390/act6040033 (Appendix A1, CC BY 4.0)")


@dataclass(frozen=True)
class ForceMap:
    """A checked static force map: one measured point per entry, SI units.

    Build one with :func:`read_force_map` or :func:`force_map_from_arrays`; the
    arrays are read-only.

    Attributes
    ----------
    length : numpy.ndarray
        Length L held during the test [m].
    nominal_length : float
        Nominal (rest) length l0 [m].
    p_gauge : numpy.ndarray
        Gauge pressure [Pa].
    force : numpy.ndarray
        Tensile force [N].
    lines : numpy.ndarray
        Where each point came from: the line of the file (header = line 1), or
        the row (from 1) of the arrays.
    source : str
        The file, or a description of the arrays.
    """

    length: np.ndarray
    nominal_length: float
    p_gauge: np.ndarray
    force: np.ndarray
    lines: np.ndarray
    source: str

    def __len__(self) -> int:
        return int(self.force.size)

    @property
    def contraction(self) -> np.ndarray:
        """Contraction ratio ``eps = (L_nominal - L) / L_nominal`` [-]."""
        return (self.nominal_length - self.length) / self.nominal_length

    @property
    def pressure_levels(self) -> np.ndarray:
        """The distinct gauge pressures of the map, ascending [Pa]."""
        return np.unique(self.p_gauge)

    @property
    def force_range(self) -> float:
        """``max F - min F`` over the map [N], the span NRMSE is normalised by."""
        return float(np.max(self.force) - np.min(self.force))

    def select(self, mask: np.ndarray) -> ForceMap:
        """The points where ``mask`` is true, as a new map (not re-checked)."""
        mask = np.asarray(mask, dtype=bool)
        return ForceMap(_frozen(self.length[mask]), self.nominal_length,
                        _frozen(self.p_gauge[mask]), _frozen(self.force[mask]),
                        _frozen(self.lines[mask]), self.source)


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.array(array)
    array.setflags(write=False)
    return array


def check_lengths(where: str, name: str, array: np.ndarray, at) -> None:
    """Lengths [m] must be positive and plausible for a muscle (at most ``MAX_LENGTH``).

    ``at(i)`` names the place of value ``i`` in the file (e.g. ``"line 12"``).
    """
    i = int(np.argmin(array))
    if array[i] <= 0.0:
        raise ValueError(f"{where}: column {name!r}, {at(i)}: length {array[i]:g} m is not "
                         "positive")
    i = int(np.argmax(array))
    if array[i] > MAX_LENGTH:
        raise ValueError(
            f"{where}: column {name!r}, {at(i)}: {array[i]:g} m is not a plausible muscle "
            f"length (at most {MAX_LENGTH:g} m); the column must be in metres (was it given "
            "in mm?)")


def read_force_map(path: str | os.PathLike) -> ForceMap:
    """Read and check a force-map CSV (see the module for the columns and checks).

    Parameters
    ----------
    path : str or path-like
        CSV file, UTF-8, comma separated, with a header row. Columns other than
        ``L_m, L_nominal_m, p_gauge_Pa, F_N`` are ignored; blank lines are skipped.

    Returns
    -------
    ForceMap

    Raises
    ------
    ValueError
        If a column is missing, a value is not a finite number, or the map fails
        a check, or the file cannot be read; the message names the file, the column
        and the problem.
    """
    path = Path(path)
    where = f"force map {path}"
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{where}: not a UTF-8 text (CSV) file") from None
    except OSError as error:
        raise ValueError(f"cannot read {where}: {error.strerror}") from None
    header = None
    columns: dict[str, list[str]] = {}
    lines: list[int] = []
    for line_number, row in csv_rows(text, where):
        if not any(field.strip() for field in row):
            continue
        if header is None:
            header = [name.strip() for name in row]
            missing = [name for name in REQUIRED_COLUMNS if name not in header]
            if missing:
                raise ValueError(
                    f"{where}: missing column{'s' if len(missing) > 1 else ''} "
                    + ", ".join(repr(name) for name in missing)
                    + f" (required: {', '.join(REQUIRED_COLUMNS)}; found: {', '.join(header)})")
            index = {name: header.index(name) for name in REQUIRED_COLUMNS}
            columns = {name: [] for name in REQUIRED_COLUMNS}
            continue
        if len(row) != len(header):
            raise ValueError(f"{where}, line {line_number}: {len(row)} fields, but the header "
                             f"has {len(header)} (a decimal comma, or a missing field?)")
        for name in REQUIRED_COLUMNS:
            columns[name].append(row[index[name]])
        lines.append(line_number)
    if header is None:
        raise ValueError(f"{where}: the file is empty (no header row)")
    values = {name: _parse_column(name, columns[name], lines, where, "line")
              for name in REQUIRED_COLUMNS}
    return _checked(values, np.array(lines, dtype=np.int64), str(path), "line")


def force_map_from_arrays(length, nominal_length, p_gauge, force,
                          source: str = "arrays") -> ForceMap:
    """A checked force map from arrays in SI units (the checks of :func:`read_force_map`).

    Parameters
    ----------
    length : array_like
        Length L held during the test [m].
    nominal_length : float or array_like
        Nominal length l0 [m], one value or one per point.
    p_gauge : array_like
        Gauge pressure [Pa].
    force : array_like
        Tensile force [N].
    source : str
        What the arrays are, for messages.

    Returns
    -------
    ForceMap

    Raises
    ------
    ValueError
        As :func:`read_force_map`; rows are counted from 1.
    """
    length = np.atleast_1d(np.asarray(length, dtype=np.float64))
    values = {"L_m": length,
              "L_nominal_m": np.broadcast_to(np.asarray(nominal_length, dtype=np.float64),
                                             length.shape).copy(),
              "p_gauge_Pa": np.atleast_1d(np.asarray(p_gauge, dtype=np.float64)),
              "F_N": np.atleast_1d(np.asarray(force, dtype=np.float64))}
    sizes = {name: array.size for name, array in values.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"force map {source}: columns differ in length: "
                         + ", ".join(f"{name} {size}" for name, size in sizes.items()))
    rows = np.arange(1, length.size + 1, dtype=np.int64)
    where = f"force map {source}"
    for name, array in values.items():
        bad = np.flatnonzero(~np.isfinite(array))
        if bad.size:
            plural = "s" if bad.size > 1 else ""
            raise ValueError(f"{where}: column {name!r}, row {rows[bad[0]]}: {array[bad[0]]} is "
                             f"not a finite number ({bad.size} such row{plural})")
    return _checked(values, rows, source, "row")


def _parse_column(name: str, texts: list[str], lines: list[int], where: str,
                  word: str) -> np.ndarray:
    values = np.empty(len(texts))
    for i, text in enumerate(texts):
        text = text.strip()
        try:
            value = float(text)
        except ValueError:
            problem = "is empty" if not text else f"{text!r} is not a number"
            raise ValueError(f"{where}: column {name!r}, {word} {lines[i]}: {problem}") from None
        if not math.isfinite(value):
            raise ValueError(f"{where}: column {name!r}, {word} {lines[i]}: {text!r} is not a "
                             "finite number (NaN or infinite)")
        values[i] = value
    return values


def _checked(values: dict[str, np.ndarray], lines: np.ndarray, source: str,
             word: str) -> ForceMap:
    """Check the columns (all finite) as the module describes and build the map."""
    where = f"force map {source}"
    length, nominal = values["L_m"], values["L_nominal_m"]
    p_gauge, force = values["p_gauge_Pa"], values["F_N"]

    def at(i: int) -> str:
        return f"{word} {lines[i]}"

    if force.size == 0:
        raise ValueError(f"{where}: no data rows")
    for name, array in (("L_nominal_m", nominal), ("L_m", length)):
        check_lengths(where, name, array, at)
    if np.ptp(nominal) > 1e-9 * np.max(nominal):
        found = ", ".join(f"{value:g}" for value in np.unique(nominal)[:5])
        raise ValueError(f"{where}: column 'L_nominal_m' holds {np.unique(nominal).size} different "
                         f"nominal lengths ({found} m); a force map describes one muscle")
    nominal_length = float(nominal[0])
    stretch = length / nominal_length - 1.0
    i = int(np.argmax(stretch))
    if stretch[i] > MAX_STRETCH:
        raise ValueError(
            f"{where}: column 'L_m', {at(i)}: {length[i]:g} m is {100 * stretch[i]:.0f} % longer "
            f"than L_nominal_m = {nominal_length:g} m; a McKibben muscle stretches a few per cent "
            f"at most (limit {100 * MAX_STRETCH:.0f} %): are L_m and L_nominal_m swapped?")

    if np.max(p_gauge) <= 0.0:
        raise ValueError(
            f"{where}: column 'p_gauge_Pa': every pressure is at or below zero gauge (from "
            f"{np.min(p_gauge):g} to {np.max(p_gauge):g} Pa); the column must hold gauge pressure "
            "(absolute minus atmospheric) in Pa, and a muscle pulls only above zero gauge")
    i = int(np.argmin(p_gauge))
    if p_gauge[i] < -ATMOSPHERE:
        raise ValueError(f"{where}: column 'p_gauge_Pa', {at(i)}: {p_gauge[i]:g} Pa is below "
                         f"vacuum (-{ATMOSPHERE:g} Pa gauge)")
    i = int(np.argmax(p_gauge))
    if p_gauge[i] < MIN_MAX_PRESSURE:
        raise ValueError(
            f"{where}: column 'p_gauge_Pa': the largest pressure is {p_gauge[i]:g} Pa "
            f"({p_gauge[i] / BAR:g} bar), too small for a force map; the column must be in Pa "
            "(were the values given in bar or MPa?)")
    if p_gauge[i] > MAX_PRESSURE:
        raise ValueError(
            f"{where}: column 'p_gauge_Pa', {at(i)}: {p_gauge[i]:g} Pa ({p_gauge[i] / BAR:g} bar) "
            f"is above {MAX_PRESSURE / BAR:g} bar, not a pneumatic muscle's pressure; the column "
            "must be in Pa")

    largest = float(np.max(force))
    if largest <= 0.0:
        raise ValueError(f"{where}: column 'F_N': no force above zero (largest {largest:g} N); "
                         "there is nothing to fit")
    i = int(np.argmin(force))
    if force[i] < -NEGATIVE_FORCE_FRACTION * largest:
        raise ValueError(
            f"{where}: column 'F_N', {at(i)}: {force[i]:g} N is negative; a muscle cannot push "
            f"(readings down to -{100 * NEGATIVE_FORCE_FRACTION:g} % of the largest force are "
            "accepted as load-cell offset)")

    _check_unique(length, p_gauge, lines, where, word)
    _check_monotonic(length, p_gauge, force, lines, where, word)
    return ForceMap(_frozen(length), nominal_length, _frozen(p_gauge), _frozen(force),
                    _frozen(lines), source)


def _check_unique(length, p_gauge, lines, where, word) -> None:
    order = np.lexsort((p_gauge, length))
    same = (np.diff(length[order]) == 0.0) & (np.diff(p_gauge[order]) == 0.0)
    if np.any(same):
        j = int(np.flatnonzero(same)[0])
        first, second = sorted((int(order[j]), int(order[j + 1])))
        raise ValueError(
            f"{where}: {word}s {lines[first]} and {lines[second]} both hold the point "
            f"L_m = {length[first]:g} m, p_gauge_Pa = {p_gauge[first]:g} Pa; a force map has one "
            "F_N per length and pressure (average repeated measurements first)")


def _check_monotonic(length, p_gauge, force, lines, where, word) -> None:
    tolerance = MONOTONIC_TOLERANCE * float(np.max(force) - np.min(force))
    # at each length, force must not fall as pressure rises
    for value in np.unique(length):
        index = np.flatnonzero(length == value)
        index = index[np.argsort(p_gauge[index], kind="stable")]
        drop = np.diff(force[index])
        if drop.size and np.min(drop) < -tolerance:
            j = int(np.argmin(drop))
            i0, i1 = index[j], index[j + 1]
            raise ValueError(
                f"{where}: column 'F_N' is not monotonic in pressure: at L_m = {value:g} m the "
                f"force falls from {force[i0]:g} N ({word} {lines[i0]}, p_gauge_Pa = "
                f"{p_gauge[i0]:g}) to {force[i1]:g} N ({word} {lines[i1]}, p_gauge_Pa = "
                f"{p_gauge[i1]:g}) as the pressure rises (tolerance {tolerance:.3g} N, "
                f"{100 * MONOTONIC_TOLERANCE:g} % of the force range); are columns swapped?")
    # at each pressure, force must not rise as the muscle shortens (L falls)
    for value in np.unique(p_gauge):
        index = np.flatnonzero(p_gauge == value)
        index = index[np.argsort(-length[index], kind="stable")]
        rise = np.diff(force[index])
        if rise.size and np.max(rise) > tolerance:
            j = int(np.argmax(rise))
            i0, i1 = index[j], index[j + 1]
            raise ValueError(
                f"{where}: column 'F_N' is not monotonic in length: at p_gauge_Pa = {value:g} the "
                f"force rises from {force[i0]:g} N ({word} {lines[i0]}, L_m = {length[i0]:g}) to "
                f"{force[i1]:g} N ({word} {lines[i1]}, L_m = {length[i1]:g}) as the muscle "
                f"shortens (tolerance {tolerance:.3g} N, {100 * MONOTONIC_TOLERANCE:g} % of the "
                "force range); are columns swapped?")


def split_by_pressure(force_map: ForceMap, pressures,
                      tolerance: float = HOLDOUT_TOLERANCE) -> tuple[ForceMap, ForceMap, tuple]:
    """Split a map into the points to fit and the points at held-out pressures.

    Each requested pressure selects the measured pressure level nearest to it, which
    must lie within ``tolerance``; so ``3.5 bar`` picks a level measured at 3.4375
    bar.

    Parameters
    ----------
    force_map : ForceMap
        The whole map.
    pressures : sequence of float
        Gauge pressures to hold out [Pa].
    tolerance : float
        Largest distance [Pa] from a requested pressure to the level it selects.

    Returns
    -------
    fit_map, holdout_map : ForceMap
        The points to fit on, and the points at the selected levels.
    levels : tuple of float
        The selected (measured) pressure levels [Pa], ascending.

    Raises
    ------
    ValueError
        If a pressure has no measured level within ``tolerance``, two pressures
        select the same level, or no level would be left to fit on.
    """
    levels = force_map.pressure_levels
    if len(pressures) == 0:
        raise ValueError("holdout pressures: none given")
    chosen = []
    for pressure in pressures:
        nearest = float(levels[int(np.argmin(np.abs(levels - pressure)))])
        if not abs(nearest - pressure) <= tolerance:
            listed = ", ".join(f"{level / BAR:g}" for level in levels)
            raise ValueError(
                f"holdout pressure {pressure / BAR:g} bar: no pressure of {force_map.source} lies "
                f"within {tolerance / BAR:g} bar of it (p_gauge_Pa levels, bar: {listed})")
        if nearest in chosen:
            raise ValueError(f"holdout pressure {pressure / BAR:g} bar selects the level "
                             f"{nearest / BAR:g} bar, which another holdout pressure already "
                             "selects")
        chosen.append(nearest)
    held = np.isin(force_map.p_gauge, chosen)
    if np.all(held):
        raise ValueError("holdout pressures: every pressure level of the map is held out; "
                         "none is left to fit on")
    return force_map.select(~held), force_map.select(held), tuple(sorted(chosen))


def festo_dmsp_20_300() -> ForceMap:
    """The measured static force map of a Festo DMSP-20-300 shipped with pamsim.

    126 points: 21 gauge pressures from 0.35 to 6.75 bar at 6 lengths from 0.296 to
    0.222 m (nominal length 0.300 m, 1.3 to 26 % contraction), forces up to
    1653.5 N. The nominal inner diameter is 20 mm: the rest radius is
    :data:`FESTO_DMSP_20_300_RADIUS` = 10 mm.

    References
    ----------
    M. Martens, I. Boblan, "Modeling the Static Force of a Festo Pneumatic Muscle
    Actuator: A New Approach and a Comparison to Existing Models", Actuators 6(4),
    33, 2017, doi:10.3390/act6040033, Appendix A1. CC BY 4.0: cite it wherever the
    data are used. See ``pamsim/data/festo_dmsp_20_300.PROVENANCE.txt``.
    """
    resource = resources.files("pamsim").joinpath("data", FESTO_DMSP_20_300_FILE)
    with resources.as_file(resource) as path:
        return read_force_map(path)


def festo_dmsp_10_250() -> ForceMap:
    """The measured static force map of a Festo DMSP-10-250 shipped with pamsim.

    85 points: 17 gauge pressures from 0.5 to 6.5 bar at 5 lengths from 0 to
    20.8 % contraction (nominal length 0.250 m); 45 of them are slack (zero force),
    so score laws on the loaded points too. The nominal inner diameter is 10 mm:
    the rest radius is :data:`FESTO_DMSP_10_250_RADIUS` = 5 mm.

    References
    ----------
    M. Martens, I. Boblan, "Modeling the Static Force of a Festo Pneumatic Muscle
    Actuator: A New Approach and a Comparison to Existing Models", Actuators 6(4),
    33, 2017, doi:10.3390/act6040033, Appendix A2. CC BY 4.0: cite it wherever the
    data are used. See ``pamsim/data/festo_dmsp_10_250.PROVENANCE.txt``.
    """
    resource = resources.files("pamsim").joinpath("data", FESTO_DMSP_10_250_FILE)
    with resources.as_file(resource) as path:
        return read_force_map(path)
