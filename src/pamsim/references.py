"""Reference trajectories for the joint angle: square, triangle, sine, human gait, table.

Each reference is a typed, frozen parameter set (a scenario's ``[reference]``
table, picked by ``kind``) with ``sample(t)`` returning the angle in rad. The
periodic ones follow pamsim's conventions for the paper's Table II: the spans follow
from the paper's RMSE / NRMSE ratios (60, 30, 60 and 56 deg); the paper gives no periods.
"""
from __future__ import annotations

import math
import re
import stat
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from pamsim.config_io import MAX_PATH_LENGTH, shorten
from pamsim.params import Params, quantity

KIND_SOURCE = "chosen in the scenario: square, triangle, sine, gait (paper Table II) or table"
TABLE_II = ("pamsim's Table II convention (the paper gives no periods; its RMSE / NRMSE fix the "
            "spans)")
GAIT_SOURCE = (
    "OpenSim normal gait, opensim-core 'Bindings/Python/tutorials/resources/Tutorial 4/"
    "normal_gait.mot' (Apache-2.0); Delp et al. 2007, IEEE Trans. Biomed. Eng. 54(11)")


class _Periodic(Params):
    low_deg: float = quantity(-30.0, "deg", "Lowest angle", TABLE_II,
                              ge=-90.0, le=90.0)
    high_deg: float = quantity(30.0, "deg", "Highest angle", TABLE_II,
                               ge=-90.0, le=90.0)
    period_s: float = quantity(2.0, "s", "Period (0.5 Hz)", TABLE_II,
                               ge=1.0e-3, le=1.0e4)

    @model_validator(mode="after")
    def _ordered(self):
        if self.high_deg <= self.low_deg:
            raise ValueError(f"high_deg ({self.high_deg}) must exceed low_deg ({self.low_deg})")
        return self

    def _phase(self, t: np.ndarray) -> np.ndarray:
        return np.mod(np.asarray(t, dtype=np.float64), self.period_s) / self.period_s


class SquareReference(_Periodic):
    """Square wave: ``high`` for the first half period, then ``low``."""

    kind: Literal["square"] = quantity("square", "-", "Reference shape", KIND_SOURCE)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Angle [rad] at times ``t`` [s]."""
        return np.radians(np.where(self._phase(t) < 0.5, self.high_deg, self.low_deg))

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate [rad/s] and acceleration [rad/s^2]: zero between the steps."""
        zero = np.zeros_like(np.asarray(t, dtype=np.float64))
        return zero, zero.copy()


class TriangleReference(_Periodic):
    """Triangle wave: from ``low`` up to ``high`` at half period and back."""

    kind: Literal["triangle"] = quantity("triangle", "-", "Reference shape", KIND_SOURCE)
    low_deg: float = quantity(0.0, "deg", "Lowest angle",
                              "pamsim's Table II convention: a 30 deg span (the paper's RMSE / "
                              "NRMSE) from 0 deg", ge=-90.0, le=90.0)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Angle [rad] at times ``t`` [s]."""
        phase = self._phase(t)
        shape = 1.0 - np.abs(2.0 * phase - 1.0)
        return np.radians(self.low_deg + (self.high_deg - self.low_deg) * shape)

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate [rad/s] (+-2 (high - low) / period) and acceleration (0 between the corners)."""
        slope = math.radians(2.0 * (self.high_deg - self.low_deg) / self.period_s)
        rate = np.where(self._phase(t) < 0.5, slope, -slope)
        return rate, np.zeros_like(rate)


class SineReference(_Periodic):
    """Sine wave about the middle of ``[low, high]``, starting at the middle, rising."""

    kind: Literal["sine"] = quantity("sine", "-", "Reference shape", KIND_SOURCE)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Angle [rad] at times ``t`` [s]."""
        mid = 0.5 * (self.high_deg + self.low_deg)
        amp = 0.5 * (self.high_deg - self.low_deg)
        return np.radians(mid + amp * np.sin(2.0 * math.pi * self._phase(t)))

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate [rad/s] and acceleration [rad/s^2], analytic."""
        w = 2.0 * math.pi / self.period_s
        amp = math.radians(0.5 * (self.high_deg - self.low_deg))
        angle = 2.0 * math.pi * self._phase(t)
        return amp * w * np.cos(angle), -amp * w * w * np.sin(angle)


#: Largest reference file read [bytes].
MAX_REFERENCE_BYTES = 64 * 1024 * 1024
#: Largest reference angle of a table or a gait file, either sign [deg]: one full turn.
#: A joint driven by antagonistic muscles turns far less (the default knee reaches about
#: +-60 deg, :func:`pamsim.checks.diagnostics.reachable_range`); a larger value is a unit
#: mistake (mrad, or counts) or a corrupt file, and would overflow the metrics.
MAX_REFERENCE_DEG = 360.0


def _file_key(path: str | None) -> tuple:
    """Cache key of a data file: its path with its size and modification time, so an edited
    file is read again."""
    if path is None:
        return (None, 0, 0)
    shown_path = shorten(repr(path), 200)
    if "\x00" in path:
        raise ValueError("file: the path contains a NUL character")
    try:
        info = Path(path).stat()
    except FileNotFoundError:
        raise ValueError(f"file {shown_path} does not exist") from None
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise ValueError(f"file {shown_path}: cannot read it ({reason})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ValueError(f"file {shown_path} is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"file {shown_path} is not a regular file")
    if info.st_size > MAX_REFERENCE_BYTES:
        raise ValueError(f"file {shown_path}: {info.st_size} bytes, larger than the "
                         f"{MAX_REFERENCE_BYTES // 2**20} MiB a reference file may have")
    return (str(path), info.st_size, info.st_mtime_ns)


@lru_cache(maxsize=16)
def _read_mot(path: str | None, _size: int, _mtime: int, column: str) -> np.ndarray:
    where = "normal_gait.mot" if path is None else f"file {shorten(repr(path), 200)}"
    if path is None:
        text = resources.files("pamsim").joinpath("data/normal_gait.mot").read_text()
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as error:
            raise ValueError(f"{where}: cannot read it ({error.strerror})") from None
        except UnicodeDecodeError:
            raise ValueError(f"{where}: not UTF-8 text (an OpenSim .mot file is text)") from None
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "endheader") + 1
    except StopIteration:
        raise ValueError(f"{where}: not an OpenSim .mot file (no 'endheader' line)") from None
    if start >= len(lines) or not lines[start].split():
        raise ValueError(f"{where}: no row of column names after 'endheader' (line {start}); an "
                         "OpenSim .mot file has one, then one row per sample")
    names = lines[start].split()
    if column not in names:
        listed = ", ".join(shorten(n, 40) for n in names[:40]) + (", ..." if len(names) > 40
                                                                   else "")
        raise ValueError(f"{where}: no column {shorten(repr(column), 60)}; columns are {listed}")
    index = names.index(column)
    shown_column = shorten(repr(column), 60)
    values, numbers = [], []
    for number, line in enumerate(lines[start + 1:], start=start + 2):
        fields = line.split()
        if not fields:
            continue
        try:
            value = float(fields[index])
        except (ValueError, IndexError):
            value = math.nan
        if not math.isfinite(value):
            text = shorten(repr(fields[index]), 40) if index < len(fields) else "missing"
            raise ValueError(f"{where}: column {shown_column}, line {number}: {text} is not a "
                             "finite number; the column must hold one on every row")
        values.append(value)
        numbers.append(number)
    if not values:
        raise ValueError(f"{where}: column {shown_column}: no row of numbers after the column "
                         "names; an OpenSim .mot file has one row per sample")
    values = np.array(values)
    # OpenSim writes rotational coordinates in radians under inDegrees=no (its default)
    header = {line.strip().replace(" ", "").lower() for line in lines[:start]}
    if "indegrees=no" in header:
        values = np.degrees(values)
    _check_angles(where, shown_column, values, lambda i: f"line {numbers[i]}")
    return values


def _check_angles(where: str, column: str, angles: np.ndarray, at) -> None:
    """Refuse a reference angle beyond +-MAX_REFERENCE_DEG; ``at(i)`` names the place of
    ``angles[i]`` in the file (e.g. ``"line 12"``)."""
    i = int(np.argmax(np.abs(angles)))
    if abs(angles[i]) > MAX_REFERENCE_DEG:
        raise ValueError(
            f"{where}: column {column}, {at(i)}: {angles[i]:.6g} deg is outside "
            f"-{MAX_REFERENCE_DEG:g} .. {MAX_REFERENCE_DEG:g} deg, the range of a reference "
            "angle (one turn either way; a muscle-driven joint turns far less): is the column "
            "in another unit?")


class GaitReference(Params):
    """Knee flexion over a normal gait cycle, its samples sent in turn and held.

    The shipped OpenSim table has 51 rows over the normalised cycle 0..1 (every
    2 %); knee flexion is ``-knee_angle_r``. The last row closes the cycle (it is
    the next cycle's first), so the 50 others are held for ``stride_s / 50`` each,
    and the cycle repeats. A file's angles are in degrees (or in radians under an
    ``inDegrees=no`` header, as OpenSim writes them then), each within
    +-:data:`MAX_REFERENCE_DEG` (360 deg, one turn); a file beyond it is refused with
    its line.
    """

    kind: Literal["gait"] = quantity("gait", "-", "Reference shape", KIND_SOURCE)
    stride_s: float = quantity(1.1, "s", "Stride period (one gait cycle)",
                               "an adult's normal walking, about 1.1 s (the paper gives none)",
                               gt=0.05, le=100.0)
    file: str | None = quantity(None, "-", "OpenSim .mot file (angles in deg, each within "
                                f"+-{MAX_REFERENCE_DEG:g} deg); empty for the shipped normal "
                                "gait",
                                GAIT_SOURCE, max_length=MAX_PATH_LENGTH)
    column: str = quantity("knee_angle_r", "-", "Column with the knee angle (OpenSim sign)",
                           "OpenSim: negative in flexion", max_length=200)
    peak_deg: float | None = quantity(
        None, "deg", "Largest flexion of the cycle: every sample scaled by this over the "
        "file's largest (the shape kept, a taller or shorter swing); empty for the file's own",
        "chosen in the scenario", gt=0.0, le=MAX_REFERENCE_DEG)

    @model_validator(mode="after")
    def _readable(self):
        self.samples_deg()
        return self

    def samples_deg(self) -> np.ndarray:
        """The held knee flexion samples over one cycle [deg] (50 for the shipped file),
        scaled to ``peak_deg`` when it is given."""
        values = -_read_mot(*_file_key(self.file), self.column)
        values = values[:-1] if values.size > 1 else values
        if self.peak_deg is None:
            return values
        largest = float(np.max(values))
        if largest <= 0.0:
            raise ValueError(
                f"peak_deg scales the cycle by its largest flexion, but column {self.column!r} "
                f"never flexes (its largest flexion is {largest:.3g} deg); leave peak_deg out")
        return values * (self.peak_deg / largest)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Angle [rad] at times ``t`` [s]."""
        samples = self.samples_deg()
        n = samples.size
        index = np.floor(np.mod(np.asarray(t, dtype=np.float64), self.stride_s)
                         / self.stride_s * n + 1e-9).astype(int)
        return np.radians(samples[np.clip(index, 0, n - 1)])

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate [rad/s] and acceleration [rad/s^2] of the gait the held samples come from.

        The held reference is a staircase; its intent is the smooth gait, so the
        derivatives are those of the periodic cubic spline through the middle of
        each stair (each sample at the centre of the interval it is held over: the
        smooth curve closest to the staircase), which a feedforward should follow.
        """
        from scipy.interpolate import CubicSpline

        samples = np.radians(self.samples_deg())
        n = samples.size
        knots = (np.arange(n + 1) + 0.5) * self.stride_s / n
        spline = CubicSpline(knots, np.append(samples, samples[0]), bc_type="periodic")
        local = np.mod(np.asarray(t, dtype=np.float64) - 0.5 * self.stride_s / n, self.stride_s)
        local = local + 0.5 * self.stride_s / n
        return spline(local, 1), spline(local, 2)


class TableReference(Params):
    """A user table: CSV with columns ``time_s`` and ``angle_deg``.

    ``hold`` keeps each value until the next row (samples sent at intervals),
    ``linear`` interpolates. Past the last row the table repeats if ``repeat``,
    else holds its last value. Every angle lies within +-:data:`MAX_REFERENCE_DEG`
    (360 deg, one turn); a table beyond it is refused with its row and line.
    """

    kind: Literal["table"] = quantity("table", "-", "Reference shape", KIND_SOURCE)
    file: str = quantity(..., "-", "CSV file with columns time_s [s], angle_deg [deg]; "
                         f"every angle within +-{MAX_REFERENCE_DEG:g} deg", "user data",
                         max_length=MAX_PATH_LENGTH)
    interpolation: Literal["hold", "linear"] = quantity("hold", "-", "Between rows",
                                                        "paper: samples sent and held")
    repeat: bool = quantity(False, "-", "Repeat the table past its last row", "user choice")

    @model_validator(mode="after")
    def _readable(self):
        self.table()
        return self

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(time [s], angle [deg])`` of the table, checked."""
        return _read_table(*_file_key(self.file))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Angle [rad] at times ``t`` [s]."""
        times, angles = self.table()
        t = np.asarray(t, dtype=np.float64) - times[0]
        span = times[-1] - times[0]
        if self.repeat and span > 0:
            t = np.mod(t, span)
        t = t + times[0]
        if self.interpolation == "linear":
            return np.radians(np.interp(t, times, angles))
        index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1)
        return np.radians(angles[index])

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rate [rad/s] and acceleration [rad/s^2] of the smooth curve through the rows.

        Those of a cubic spline through the table's rows (zero past the last row
        unless it repeats, and for a table of fewer than two rows).
        """
        from scipy.interpolate import CubicSpline

        times, angles = self.table()
        t = np.asarray(t, dtype=np.float64)
        if times.size < 2:
            return np.zeros_like(t), np.zeros_like(t)
        spline = CubicSpline(times, np.radians(angles))
        local = t - times[0]
        span = times[-1] - times[0]
        if self.repeat and span > 0:
            local = np.mod(local, span)
        local = local + times[0]
        inside = (local >= times[0]) & (local <= times[-1])
        return (np.where(inside, spline(local, 1), 0.0), np.where(inside, spline(local, 2), 0.0))


_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()\[\]/%-]{0,63}")


def _looks_like_csv(path: Path) -> bool:
    """Whether a file reads as a CSV table with a header of column names: UTF-8 text whose
    first line is short names separated by commas, and whose next rows have as many
    fields. Only then are its column names shown in a message (a reference file can be
    any file on the machine)."""
    try:
        with path.open(encoding="utf-8-sig", newline="") as handle:
            head = [line for _, line in zip(range(6), handle)]
    except (OSError, UnicodeDecodeError):
        return False
    if not head or len(head[0]) > 2000:
        return False
    names = [n.strip().strip('"').strip() for n in head[0].rstrip("\r\n").split(",")]
    if len(names) < 2 or not all(_COLUMN_NAME.fullmatch(n) for n in names):
        return False
    rows = [line for line in head[1:] if line.strip()]
    return all(line.count(",") == len(names) - 1 for line in rows)


@lru_cache(maxsize=16)
def _read_table(file: str, _size: int, _mtime: int, column: str = "angle_deg",
                angles: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(time [s], values)`` of a CSV table's ``time_s`` and ``column``, checked: finite,
    time strictly increasing, and (``angles``) each value a reference angle in degrees."""
    import pandas as pd

    path = Path(file)
    where = f"file {shorten(repr(file), 200)}"
    if not path.is_file():
        raise ValueError(f"{where} does not exist")
    needed = f"a CSV table with a header row naming columns time_s and {column}"
    if not _looks_like_csv(path):
        raise ValueError(f"{where}: not {needed}")
    try:
        frame = pd.read_csv(path, encoding="utf-8-sig")
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError, ValueError):
        raise ValueError(f"{where}: not {needed}") from None
    missing = [c for c in ("time_s", column) if c not in frame.columns]
    if missing:
        found = [shorten(str(c), 40) for c in frame.columns[:20]]
        raise ValueError(f"{where}: missing column(s) {missing}; found {found}")
    times = pd.to_numeric(frame["time_s"], errors="coerce").to_numpy(float)
    values_of = pd.to_numeric(frame[column], errors="coerce").to_numpy(float)
    for name, values in (("time_s", times), (column, values_of)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{where}: column {name} is not a finite number "
                             f"on data row(s) {[int(i) + 1 for i in bad[:5]]}")
    if times.size < 1 or np.any(np.diff(times) <= 0):
        raise ValueError(f"{where}: column time_s must increase strictly")
    if angles:
        _check_angles(where, column, values_of, lambda i: _table_place(path, i))
    return times, values_of


def _table_place(path: Path, i: int) -> str:
    """Where data row ``i`` (from 0) of a table is: ``"data row 3 (line 4)"``; the line only
    where it is certain (no quoted field, which may span lines)."""
    place = f"data row {i + 1}"
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return place
    if '"' in text:
        return place
    lines = [n for n, line in enumerate(re.split(r"\r\n|\r|\n", text)[1:], start=2)
             if line.strip()]  # the lines pandas reads as rows
    return f"{place} (line {lines[i]})" if i < len(lines) else place


Reference = Annotated[
    Union[SquareReference, TriangleReference, SineReference, GaitReference, TableReference],
    Field(discriminator="kind"),
]


def reference_rows(reference, times: np.ndarray) -> np.ndarray:
    """The reference and its first two derivatives at ``times``: shape (n, 3), SI.

    What the loop hands every controller (``[r, r', r'']``). A reference of several
    coordinates (:class:`pamsim.shapes.CoordinateReferences`) gives its own rows, three
    columns per coordinate.
    """
    times = np.asarray(times, dtype=np.float64)
    if hasattr(reference, "rows"):
        return np.asarray(reference.rows(times), dtype=np.float64)
    rows = np.empty((times.size, 3))
    rows[:, 0] = reference.sample(times)
    rows[:, 1], rows[:, 2] = reference.derivatives(times)
    return rows
