"""The base of every parameter set (:class:`Params`) and of every field (:func:`quantity`)."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from pamsim.config_io import ConfigError


class ParameterError(ConfigError):
    """An invalid value given to a parameter set from Python (:meth:`Params.model_copy`)."""

    kind = "parameter set"


def quantity(default: Any, unit: str, doc: str, source: str, *, si: str | None = None,
             si_unit: str | None = None, **bounds: Any) -> Any:
    """A pydantic field with a unit, a one-line doc, the source of its default and bounds.

    ``si`` names the property that gives the field's value in SI when it is not the
    field's name without its unit suffix (see :mod:`pamsim.plants.layout`), and
    ``si_unit`` that value's unit.
    """
    extra = {"unit": unit, "source": source}
    if si is not None:
        extra["si"] = si
    if si_unit is not None:
        extra["si_unit"] = si_unit
    return Field(default, description=doc, json_schema_extra=extra, **bounds)


class Params(BaseModel):
    """Base of every parameter set: frozen, strict about unknown keys and about types.

    Strict types: a TOML ``true`` or ``"4"`` where a number is expected is an error,
    not silently 1.0 or 4.0 (an integer is accepted for a float).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True, strict=True)

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False):
        """A copy; with ``update``, validated again as a new parameter set.

        pydantic's ``model_copy`` skips validation; here ``update`` (field name to
        value, one level: use :meth:`pamsim.Scenario.with_values` for dotted keys)
        goes through the same checks as a file, so an out-of-range value is refused.

        Raises
        ------
        ParameterError
            A :class:`~pamsim.config_io.ConfigError` naming each invalid field with its
            unit and allowed range.
        """
        if not update:
            return super().model_copy(deep=deep)
        data = {name: getattr(self, name) for name in self.model_fields_set}
        data.update(update)
        try:
            copied = type(self).model_validate(data)
        except ValidationError as error:
            from pamsim.config_io import describe_error

            raise ParameterError(f"{type(self).__name__}.model_copy",
                                 [describe_error(e, type(self)) for e in error.errors()]) from None
        return super(Params, copied).model_copy(deep=True) if deep else copied


def tables_start_from_defaults(cls, data, names):
    """For a ``before`` validator: each given table among ``names`` starts from that
    field's own default (so ``[controller.pid] ki_per_rad_s = 2`` keeps the other
    gains of the controller's default PID, not of a bare one)."""
    if not isinstance(data, dict):
        return data
    data = dict(data)
    for name in names:
        given = data.get(name)
        if isinstance(given, dict):
            default = cls.model_fields[name].default
            data[name] = {**default.model_dump(), **given}
    return data


class SampleRate:
    """Mixin of a controller's parameter set with a ``sample_rate_hz`` field [Hz]: its period."""

    @property
    def sample_period(self) -> float:
        """Control period [s]."""
        return 1.0 / self.sample_rate_hz


class SampleRateOfTable:
    """Mixin of a controller's parameter set that runs at the rate of one of its tables.

    The class attribute ``sample_rate_table`` names that table (the ``pid`` of a PID
    with feedforward, the ``sliding`` mode of the adaptive controller).
    """

    sample_rate_table: ClassVar[str]

    @property
    def sample_period(self) -> float:
        """Control period [s]."""
        return getattr(self, self.sample_rate_table).sample_period

    @property
    def sample_rate_hz(self) -> float:
        """Controller sample rate [Hz]."""
        return getattr(self, self.sample_rate_table).sample_rate_hz


__all__ = ["ParameterError", "Params", "SampleRate", "SampleRateOfTable", "quantity",
           "tables_start_from_defaults"]


def field_owner(model: type[BaseModel], dotted: str) -> tuple[type[BaseModel], str]:
    """``(parameter set, field name)`` of dotted field ``dotted`` below ``model``."""
    *tables, name = dotted.split(".")
    for table in tables:
        model = model.model_fields[table].annotation
    return model, name


def field_bounds(model: type[BaseModel], name: str) -> tuple[Any, bool, Any, bool]:
    """``(low, low_open, high, high_open)`` of a field, from its pydantic metadata (None:
    unbounded on that side)."""
    low = high = None
    low_open = high_open = False
    # a whole-number field keeps whole bounds: float(2**63 - 1) would round past its maximum
    annotation = model.model_fields[name].annotation
    number = int if int in (annotation, *get_args(annotation)) else float
    for item in model.model_fields[name].metadata:
        for attr, is_open in (("ge", False), ("gt", True)):
            if getattr(item, attr, None) is not None:
                low, low_open = number(getattr(item, attr)), is_open
        for attr, is_open in (("le", False), ("lt", True)):
            if getattr(item, attr, None) is not None:
                high, high_open = number(getattr(item, attr)), is_open
    return low, low_open, high, high_open
