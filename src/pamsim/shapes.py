"""Reference shapes for any tracked coordinate, in its display unit.

A plant scenario (:mod:`pamsim.scenarios.plant`) gives each coordinate its plant tracks
one shape, in the unit the plant's spec shows that coordinate in (mm for a lift, deg for
a joint): ``constant``, ``square``, ``triangle`` or ``sine``, ``gait`` (a column of an
OpenSim motion file, in degrees) or ``table`` (a column of a CSV file of yours), the
periodic ones with
the conventions of the knee's references (:mod:`pamsim.references`): a square is
``high`` for the first half period, a triangle rises from ``low`` to ``high`` at half
period, a sine starts at the middle of ``[low, high]``, rising.
:class:`CoordinateReferences` joins them into the rows the loop reads, in SI.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from pamsim.params.base import Params, quantity

#: Largest value of a shape, either sign, in its coordinate's display unit.
MAX_VALUE = 1.0e6
UNIT = "display unit"  # the coordinate's: the plant's spec names it
SOURCE = "chosen in the scenario"


class ConstantShape(Params):
    """A constant value (a set point)."""

    kind: Literal["constant"] = quantity("constant", "-", "Reference shape", SOURCE)
    value: float = quantity(0.0, UNIT, "Value held", SOURCE, ge=-MAX_VALUE, le=MAX_VALUE)

    def values(self, t: np.ndarray):
        """Value, rate and acceleration at ``t`` [s], in the display unit (per s, per s^2)."""
        t = np.asarray(t, dtype=np.float64)
        return np.full(t.shape, self.value), np.zeros(t.shape), np.zeros(t.shape)


class _Periodic(Params):
    low: float = quantity(0.0, UNIT, "Lowest value", SOURCE, ge=-MAX_VALUE, le=MAX_VALUE)
    high: float = quantity(1.0, UNIT, "Highest value", SOURCE, ge=-MAX_VALUE, le=MAX_VALUE)
    period_s: float = quantity(2.0, "s", "Period", SOURCE, ge=1.0e-3, le=1.0e4)

    @model_validator(mode="after")
    def _ordered(self):
        if self.high <= self.low:
            raise ValueError(f"high ({self.high}) must exceed low ({self.low})")
        return self

    def _phase(self, t: np.ndarray) -> np.ndarray:
        return np.mod(np.asarray(t, dtype=np.float64), self.period_s) / self.period_s


class SquareShape(_Periodic):
    """``high`` for the first half period, then ``low``."""

    kind: Literal["square"] = quantity("square", "-", "Reference shape", SOURCE)

    def values(self, t: np.ndarray):
        """Value, rate and acceleration at ``t`` [s] (zero rates between the steps)."""
        value = np.where(self._phase(t) < 0.5, self.high, self.low)
        return value, np.zeros(value.shape), np.zeros(value.shape)


class TriangleShape(_Periodic):
    """From ``low`` up to ``high`` at half period and back."""

    kind: Literal["triangle"] = quantity("triangle", "-", "Reference shape", SOURCE)

    def values(self, t: np.ndarray):
        """Value, rate (+-2 (high - low) / period) and acceleration (0 between corners)."""
        phase = self._phase(t)
        value = self.low + (self.high - self.low) * (1.0 - np.abs(2.0 * phase - 1.0))
        slope = 2.0 * (self.high - self.low) / self.period_s
        rate = np.where(phase < 0.5, slope, -slope)
        return value, rate, np.zeros(value.shape)


class SineShape(_Periodic):
    """A sine about the middle of ``[low, high]``, starting at the middle, rising."""

    kind: Literal["sine"] = quantity("sine", "-", "Reference shape", SOURCE)

    def values(self, t: np.ndarray):
        """Value, rate and acceleration at ``t`` [s], analytic."""
        w = 2.0 * math.pi / self.period_s
        mid, amp = 0.5 * (self.high + self.low), 0.5 * (self.high - self.low)
        angle = 2.0 * math.pi * self._phase(t)
        return mid + amp * np.sin(angle), amp * w * np.cos(angle), -amp * w * w * np.sin(angle)


class GaitShape(Params):
    """A column of an OpenSim motion file over a gait cycle, in degrees (the file's unit),
    for a coordinate shown in degrees: its samples held in turn, as the knee's gait
    reference holds them (:class:`pamsim.references.GaitReference`), with the rate and
    acceleration of the periodic spline through them. ``sign = -1`` turns the column's
    sign (OpenSim's ``knee_angle_r`` is negative in flexion)."""

    kind: Literal["gait"] = quantity("gait", "-", "Reference shape", SOURCE)
    column: str = quantity("hip_flexion_r", "-", "Column of the motion file",
                           "the shipped OpenSim normal gait's columns: hip_flexion_r, "
                           "knee_angle_r, ankle_angle_r (and the left side's)", max_length=200)
    sign: Literal[1, -1] = quantity(1, "-", "Factor on the column's values (1 or -1)", SOURCE)
    stride_s: float = quantity(1.1, "s", "Stride period (one gait cycle)",
                               "an adult's normal walking, about 1.1 s", gt=0.05, le=100.0)
    file: str | None = quantity(None, "-", "OpenSim .mot file; empty for the shipped normal "
                                "gait", "OpenSim normal gait (Delp et al. 2007)", max_length=4096)

    @model_validator(mode="after")
    def _readable(self):
        self._reference()
        return self

    def _reference(self):
        from pamsim.references import GaitReference

        return GaitReference(column=self.column, file=self.file, stride_s=self.stride_s)

    def values(self, t: np.ndarray):
        """Value [deg], rate [deg/s] and acceleration [deg/s^2] at ``t`` [s]."""
        reference = self._reference()  # in rad, of minus the column (the knee's flexion)
        factor = -self.sign * 180.0 / math.pi
        rate, acceleration = reference.derivatives(t)
        return factor * reference.sample(t), factor * rate, factor * acceleration


class TableShape(Params):
    """A coordinate's values from a CSV table: a ``time_s`` column [s] and the column
    ``column``, in the coordinate's display unit (a table with one column per joint
    serves every joint). ``hold`` keeps each value until the next row, ``linear``
    interpolates; past the last row the table repeats if ``repeat``, else holds its last
    value. Rate and acceleration are those of a cubic spline through the rows."""

    kind: Literal["table"] = quantity("table", "-", "Reference shape", SOURCE)
    file: str = quantity(..., "-", "CSV file with a time_s column [s] and the column named "
                         "below; a relative path is read from the scenario's folder",
                         "user data", max_length=4096)
    column: str = quantity(..., "-", "Column of the coordinate's values, in its display unit",
                           "user data", max_length=200)
    interpolation: Literal["hold", "linear"] = quantity("linear", "-", "Between rows", SOURCE)
    repeat: bool = quantity(False, "-", "Repeat the table past its last row", SOURCE)

    @model_validator(mode="after")
    def _readable(self):
        self.table()
        return self

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """``(time [s], values)`` of the table, checked (finite, within +-MAX_VALUE)."""
        from pamsim.references import _file_key, _read_table

        times, values = _read_table(*_file_key(self.file), self.column, False)
        worst = int(np.argmax(np.abs(values)))
        if abs(values[worst]) > MAX_VALUE:
            raise ValueError(f"file {self.file!r}: column {self.column}, data row {worst + 1}: "
                             f"{values[worst]:.6g} is beyond +-{MAX_VALUE:g}")
        return times, values

    def _local(self, t, times):
        t = np.asarray(t, dtype=np.float64) - times[0]
        span = times[-1] - times[0]
        if self.repeat and span > 0:
            t = np.mod(t, span)
        return t + times[0]

    def values(self, t: np.ndarray):
        """Value, rate and acceleration at ``t`` [s], in the display unit (per s, per s^2)."""
        from scipy.interpolate import CubicSpline

        times, values = self.table()
        local = self._local(t, times)
        if self.interpolation == "linear":
            value = np.interp(local, times, values)
        else:
            value = values[np.clip(np.searchsorted(times, local, side="right") - 1, 0,
                                   times.size - 1)]
        if times.size < 2:
            return value, np.zeros_like(value), np.zeros_like(value)
        spline = CubicSpline(times, values)
        inside = (local >= times[0]) & (local <= times[-1])
        return (value, np.where(inside, spline(local, 1), 0.0),
                np.where(inside, spline(local, 2), 0.0))


#: One coordinate's shape, chosen by its ``kind``.
Shape = Annotated[Union[ConstantShape, SquareShape, TriangleShape, SineShape, GaitShape,
                        TableShape], Field(discriminator="kind")]
#: The kinds of :data:`Shape`.
SHAPE_KINDS = ("constant", "square", "triangle", "sine", "gait", "table")


@dataclass(frozen=True)
class CoordinateReferences:
    """The references of a plant's tracked coordinates: one shape each, in its display
    unit, and the factor from SI to that unit (:class:`pamsim.plants.spec.Tracked`).

    ``rows(t)`` gives what the loop reads: per coordinate its value, rate and
    acceleration in SI (columns ``3 c .. 3 c + 2``); ``sample(t)`` and
    ``derivatives(t)`` are the first coordinate's.
    """

    names: tuple[str, ...]
    shapes: tuple
    scales: tuple[float, ...]

    def rows(self, t) -> np.ndarray:
        """Shape ``(len(t), 3 k)``: value, rate, acceleration of each coordinate, SI."""
        t = np.asarray(t, dtype=np.float64)
        out = np.empty((t.size, 3 * len(self.shapes)))
        for c, (shape, scale) in enumerate(zip(self.shapes, self.scales)):
            for k, column in enumerate(shape.values(t)):
                out[:, 3 * c + k] = np.asarray(column, dtype=np.float64) / scale
        return out

    def sample(self, t) -> np.ndarray:
        """The first coordinate's value at ``t`` [SI]."""
        return self.rows(t)[:, 0]

    def derivatives(self, t):
        """The first coordinate's rate and acceleration at ``t`` [SI]."""
        rows = self.rows(t)
        return rows[:, 1], rows[:, 2]


__all__ = ["SHAPE_KINDS", "ConstantShape", "CoordinateReferences", "GaitShape", "Shape",
           "SineShape", "TableShape",
           "SquareShape", "TriangleShape"]
