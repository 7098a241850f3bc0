"""Sweep files: the format, the checks against the base scenario, the table of runs.

:func:`load_sweep` and :func:`parse_sweep` read a sweep file (the format is documented in
:mod:`pamsim.studies.sweep`) into a :class:`Sweep`: its base scenario and every run's
parameter values, a pure function of the file and its seed.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import math
import typing
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from pamsim.config_io import (
    MAX_DESCRIPTION_LENGTH,
    MAX_NAME_LENGTH,
    ConfigError,
    parse_toml,
    read_config_text,
    shorten,
    shown,
)
from pamsim.params import Params
from pamsim.run.batch import METRIC_NAMES
from pamsim.scenarios import Scenario, field_range, parse_scenario, validate_scenario
from pamsim.scenarios.plant import (
    PlantScenario,
    is_plant_scenario,
    parse_plant_scenario,
    validate_plant_scenario,
)

SWEEP_FORMAT = 1
KINDS = ("grid", "random", "monte-carlo")
#: [[parameters]] entry.
MAX_RUNS, MAX_VALUES = 1_000_000, 10_000


class SweepConfigError(ConfigError):
    """An invalid sweep file: every problem, each naming its key (a :class:`ConfigError`)."""

    kind = "sweep"


# --------------------------------------------------------------------------- the file format


class ParameterSpec(Params):
    """One ``[[parameters]]`` entry: which scenario field, and how it varies."""

    name: str = Field(..., max_length=MAX_NAME_LENGTH,
                      description="dotted path of a scenario field, e.g. "
                                  "plant.valve.max_area_mm2")
    values: list[Any] | None = Field(None, max_length=MAX_VALUES,
                                     description="values of a grid, or to pick from at random")
    low: float | None = Field(None, description="lowest value (grid with count, or random)")
    high: float | None = Field(None, description="highest value (grid with count, or random)")
    count: int | None = Field(None, ge=1, le=MAX_RUNS,
                              description="number of grid values from low to high")
    scale: Literal["linear", "log"] = Field("linear", description="spacing of low..high")
    relative: float | None = Field(None, gt=0.0, le=1.0,
                                   description="monte-carlo: relative spread about the "
                                               "scenario's value, 0.1 for +-10 %")
    distribution: Literal["uniform", "normal"] | None = Field(
        None, description="monte-carlo: uniform within +-relative (default) or normal with "
                          "relative as standard deviation")


class MonteCarloSpec(Params):
    """The ``[monte_carlo]`` shortcut: perturb every number field of the plant."""

    all_plant_parameters: bool = Field(False, description="perturb every number field under "
                                                          "plant")
    relative: float = Field(..., gt=0.0, le=1.0, description="relative spread, 0.1 for +-10 %")
    distribution: Literal["uniform", "normal"] = Field("uniform",
                                                       description="uniform or normal")
    exclude: list[str] = Field([], description="plant fields to leave at their value")


class SweepSpec(Params):
    """A sweep file, as written (the format is documented in :mod:`pamsim.studies.sweep`)."""

    name: str = Field("", max_length=MAX_NAME_LENGTH, description="name of the sweep")
    description: str = Field("", max_length=MAX_DESCRIPTION_LENGTH,
                             description="what the sweep is for")
    scenario: Any = Field(None, description="scenario file relative to the sweep file, or an "
                                            "inline [scenario] table")
    kind: Literal[KINDS] = Field(
        ..., description="grid (every combination), random (draws within low..high or among "
                         "values) or monte-carlo (relative perturbation of the scenario's values)")
    samples: int | None = Field(None, ge=1, le=MAX_RUNS,
                                description="number of runs of a random or monte-carlo sweep")
    seed: int | None = Field(None, ge=0, le=2**63 - 1,
                             description="seed of a random or monte-carlo sweep")
    parameters: list[ParameterSpec] = Field([], description="the swept parameters")
    monte_carlo: MonteCarloSpec | None = Field(None, description="monte-carlo shortcut")


def _models_in(annotation) -> list[type[BaseModel]]:
    """Model classes inside an annotation (through list, Optional, Union)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _location(loc: Iterable) -> str:
    text = ""
    for part in loc:
        part = part if isinstance(part, int) else shorten(str(part), 60)
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _describe_spec_error(error: dict) -> str:
    """One line for one pydantic error of a sweep file: the key, what was given, what is allowed."""
    loc = tuple(error["loc"])
    model, field = SweepSpec, None
    for i, part in enumerate(loc):
        if isinstance(part, int):
            continue
        if part not in model.model_fields:
            break
        field = model.model_fields[part]
        inner = _models_in(field.annotation)
        if inner and i < len(loc) - 1:
            model, field = inner[0], None
    where = _location(loc) or "sweep"
    message = error["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
    if error["type"] == "extra_forbidden":
        return f"{where}: unknown key; allowed keys here: {', '.join(model.model_fields)}"
    if error["type"] == "missing":
        return f"{where}: required ({field.description if field else 'see pamsim.studies.sweep'})"
    given = error.get("input")
    given_text = "" if isinstance(given, (dict, list)) else f" = {shown(given)}"
    doc = f" ({field.description})" if field is not None and field.description else ""
    return f"{where}{given_text}: {message}{doc}"


# --------------------------------------------------------------------------- scenario fields


@dataclasses.dataclass(frozen=True)
class _Field:
    """A leaf field of the base scenario: its model class, name, value and checks."""

    path: str
    model: type[BaseModel]
    name: str
    value: Any

    @property
    def info(self):
        return self.model.model_fields[self.name]

    @property
    def allowed(self) -> str:
        """The field's range (or type) as text, with its unit."""
        return field_range(self.model, self.name)

    @property
    def is_number(self) -> bool:
        annotation = self.info.annotation
        args = typing.get_args(annotation) or (annotation,)
        return float in args

    def bounds(self) -> tuple[float, float]:
        """Closed interval a number of this field may take (open bounds moved inside by one ulp)."""
        low, high = -math.inf, math.inf
        for item in self.info.metadata:
            if getattr(item, "ge", None) is not None:
                low = float(item.ge)
            if getattr(item, "gt", None) is not None:
                low = float(np.nextafter(float(item.gt), math.inf))
            if getattr(item, "le", None) is not None:
                high = float(item.le)
            if getattr(item, "lt", None) is not None:
                high = float(np.nextafter(float(item.lt), -math.inf))
        return low, high

    def check(self, value, where: str) -> str | None:
        """None if ``value`` suits this field by type and range, else a message naming ``where``."""
        info = self.info
        try:
            _adapter(self.model, self.name).validate_python(value)
        except ValidationError as error:
            kind = error.errors()[0]["type"]
            doc = info.description or self.name
            unit = (info.json_schema_extra or {}).get("unit", "-")
            if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
                return (f"{where} = {shown(value)}: out of range for {self.path}; allowed "
                        f"{field_range(self.model, self.name)} ({doc})")
            message = error.errors()[0]["msg"].replace("Input should be", "must be")
            return f"{where} = {shown(value)}: {message} for {self.path} ({doc}; unit {unit})"
        if isinstance(value, str) and ("\n" in value or "\r" in value):
            return f"{where}: a value must be on one line"
        return None


@functools.lru_cache(maxsize=256)
def _adapter(model: type[BaseModel], name: str) -> TypeAdapter:
    """A strict validator of one field of ``model`` (type and bounds)."""
    info = model.model_fields[name]
    annotation = (typing.Annotated[tuple([info.annotation, *info.metadata])]
                  if info.metadata else info.annotation)
    return TypeAdapter(annotation, config=ConfigDict(strict=True))


def _scenario_field(base: Scenario, path: str) -> _Field | str:
    """The leaf field at dotted ``path`` of ``base``, or a message saying why there is none.

    A table of tables by name (a plant scenario's ``reference.<coordinate>``) takes the name
    as the next part of the path."""
    node: BaseModel = base
    parts = path.split(".")
    depth = 0
    while depth < len(parts):
        part = parts[depth]
        fields = type(node).model_fields
        here = ".".join(parts[:depth]) or "the scenario"
        if isinstance(node, BaseModel) and getattr(node, "kind", None) is not None and depth:
            here += f" (kind {node.kind!r})"
        if part not in fields:
            return f"unknown parameter {shown(path)}: {here} has {', '.join(fields)}"
        value = getattr(node, part)
        if depth == len(parts) - 1:
            if isinstance(value, BaseModel):
                return (f"{shown(path)} is a table, not a parameter: name one of its fields, "
                        f"{', '.join(type(value).model_fields)}")
            return _Field(path, type(node), part, value)
        if isinstance(value, dict) and depth < len(parts) - 2:  # a table of tables by name
            depth += 1
            if parts[depth] not in value:
                return (f"unknown parameter {shown(path)}: {'.'.join(parts[:depth])} has "
                        f"{', '.join(value)}")
            value = value[parts[depth]]
        if not isinstance(value, BaseModel):
            return f"unknown parameter {shown(path)}: {'.'.join(parts[:depth + 1])} is not a table"
        node = value
        depth += 1
    return f"unknown parameter {shown(path)}"


def _plant_number_fields(node: BaseModel, prefix: str) -> Iterator[str]:
    inactive = node.inactive_fields() if hasattr(node, "inactive_fields") else ()
    for name in type(node).model_fields:
        if name in inactive:  # e.g. the coefficients of a static law the muscle does not use
            continue
        value = getattr(node, name)
        if isinstance(value, BaseModel):
            yield from _plant_number_fields(value, f"{prefix}.{name}")
        elif isinstance(value, float) and value != 0.0:
            yield f"{prefix}.{name}"


# --------------------------------------------------------------------------- resolved sweep


@dataclasses.dataclass(frozen=True)
class SweptParameter:
    """One swept parameter as resolved: how it varies, about what, within which range.

    ``allowed`` is the field's range with its unit (``"(0.0, 2000.0] mm^2"``);
    ``clipped`` counts the Monte Carlo draws moved onto a bound of that range.
    """

    name: str
    how: str
    nominal: Any
    allowed: str
    clipped: int = 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep: the base scenario and the table of every run's parameter values.

    Attributes
    ----------
    name, kind, source : str
        Name, ``grid | random | monte-carlo``, where it was read from.
    base : Scenario
        The scenario every run starts from.
    parameters : tuple of SweptParameter
        The swept parameters, in column order.
    columns : dict of name -> ndarray
        Every run's value of each parameter (float64 for number fields).
    definition : dict
        The resolved definition that :attr:`definition_hash` hashes.
    """

    name: str
    kind: str
    source: str
    base: Scenario
    parameters: tuple[SweptParameter, ...]
    columns: dict
    definition: dict
    definition_hash: str
    runs_hash: str
    base_data: dict = dataclasses.field(repr=False)  # base.model_dump(), reused by scenario()

    @property
    def n_runs(self) -> int:
        """Number of runs, N (runs are numbered 0..N-1)."""
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self) -> list[str]:
        """The parameters' names (dotted paths), in column order."""
        return [p.name for p in self.parameters]

    def overrides(self, run: int) -> dict[str, Any]:
        """``{dotted path: value}`` of run ``run``."""
        return {name: column[run].item() if isinstance(column[run], np.generic) else column[run]
                for name, column in self.columns.items()}

    def scenario(self, run: int) -> Scenario:
        """The scenario of run ``run``: the base with the run's overrides, validated.

        Raises
        ------
        ConfigError
            If the combination of values is not a valid scenario.
        """
        data = dict(self.base_data)  # copied along each override's path, shared elsewhere
        for name, value in self.overrides(run).items():
            node = data
            *path, leaf = name.split(".")
            for part in path:
                node[part] = dict(node[part])
                node = node[part]
            node[leaf] = value
        if isinstance(self.base, PlantScenario):
            return validate_plant_scenario(data, f"run {run}")
        return validate_scenario(data, f"run {run}")

    @property
    def metric_names(self) -> tuple[str, str, str]:
        """The metric columns: Table II's in deg for the knee; for a plant scenario the RMSE
        and maximum error in the tracked coordinates' common display unit
        (``rmse_mm``, ``max_abs_error_mm``; without a unit when they differ: the
        aggregate of :class:`pamsim.run.result.PlantMetrics`), and the NRMSE [%]."""
        if not isinstance(self.base, PlantScenario):
            return METRIC_NAMES
        units = {t.display_unit for t in self.base.spec.tracked}
        unit = "_" + units.pop().replace("/", "_per_").replace(" ", "") if len(units) == 1 else ""
        return (f"rmse{unit}", f"max_abs_error{unit}", "nrmse_pct")


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep TOML file (the format of :mod:`pamsim.studies.sweep`).

    Raises
    ------
    ConfigError
        :class:`SweepConfigError` for a problem of the sweep file, :class:`ConfigError`
        for one of its scenario.
    """
    text = read_config_text(path, SweepConfigError)
    path = Path(path)
    return parse_sweep(text, source=str(path), base=path.parent, default_name=path.stem)


def parse_sweep(text: str, source: str = "<string>", base: Path | None = None,
                default_name: str = "sweep") -> Sweep:
    """Validate sweep TOML text; a scenario file and table files resolve against ``base``."""
    data = parse_toml(text, source, SweepConfigError)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as error:
        raise SweepConfigError(source, [_describe_spec_error(e) for e in error.errors()]) from None
    base = Path(".") if base is None else Path(base)
    scenario = _base_scenario(spec, source, base)
    return _resolve(spec, scenario, source, spec.name or default_name)


def _base_scenario(spec: SweepSpec, source: str, base: Path) -> Scenario:
    if isinstance(spec.scenario, str):
        file = Path(spec.scenario) if "\x00" not in spec.scenario else None
        path = base / file if file is not None and not file.is_absolute() else file
        try:
            text = read_config_text(path if path is not None else spec.scenario)
        except ConfigError as error:
            raise SweepConfigError(source, [f"scenario = {shown(spec.scenario)}: {problem} (the "
                                            "scenario file, relative to the sweep file)"
                                            for problem in error.problems]) from None
        if is_plant_scenario(parse_toml(text, str(path))):
            return parse_plant_scenario(text, str(path), base=path.parent)
        return parse_scenario(text, source=str(path), base=path.parent)
    if isinstance(spec.scenario, dict):
        data = copy.deepcopy(spec.scenario)
        if is_plant_scenario(data):
            return validate_plant_scenario(data, f"{source} [scenario]")
        reference = data.get("reference")
        if isinstance(reference, dict) and isinstance(reference.get("file"), str):
            file = Path(reference["file"])
            if not file.is_absolute():
                reference["file"] = str(base / file)
        return validate_scenario(data, f"{source} [scenario]")
    raise SweepConfigError(source, [
        "scenario: required: a scenario file name (scenario = \"knee.toml\", relative to the "
        "sweep file) or an inline [scenario] table"
        + ("" if spec.scenario is None else f"; got {shown(spec.scenario)}")])


_ALLOWED_KEYS = {
    "grid": ("values", "low", "high", "count", "scale"),
    "random": ("values", "low", "high", "scale"),
    "monte-carlo": ("relative", "distribution"),
}


def _resolve(spec: SweepSpec, base: Scenario, source: str, name: str) -> Sweep:
    """Check the spec against the scenario and build the run table, or raise with every problem."""
    problems: list[str] = []
    kind = spec.kind
    if kind == "grid":
        for key in ("samples", "seed"):
            if getattr(spec, key) is not None:
                problems.append(f"{key}: only for random and monte-carlo sweeps; a grid has one "
                                "run per combination of values")
    elif spec.samples is None:
        problems.append(f"samples: required for a {kind} sweep (number of runs)")
    if spec.monte_carlo is not None and kind != "monte-carlo":
        problems.append(f"monte_carlo: only for kind = \"monte-carlo\"; this sweep is {kind!r}")

    entries: list[tuple[str, ParameterSpec | MonteCarloSpec, _Field]] = []
    seen: set[str] = set()
    for i, p in enumerate(spec.parameters):
        where = f"parameters[{i}]"
        field = _scenario_field(base, p.name)
        if isinstance(field, str):
            problems.append(f"{where}.name: {field}")
            continue
        if p.name in seen:
            problems.append(f"{where}.name: {shown(p.name)} appears twice")
            continue
        seen.add(p.name)
        before = len(problems)
        _check_entry(kind, p, field, where, problems)
        if len(problems) == before:
            entries.append((p.name, p, field))

    mc = spec.monte_carlo
    if mc is not None and kind == "monte-carlo":
        for j, excluded in enumerate(mc.exclude):
            field = _scenario_field(base, excluded)
            if isinstance(field, str) or not excluded.startswith("plant."):
                problems.append(f"monte_carlo.exclude[{j}]: "
                                + (field if isinstance(field, str) else
                                   f"{shown(excluded)} is not a plant parameter"))
        if mc.all_plant_parameters:
            for path in _plant_number_fields(base.plant, "plant"):
                if path not in seen and path not in mc.exclude:
                    entries.append((path, mc, _scenario_field(base, path)))
                    seen.add(path)
    if not entries and not problems:
        problems.append("parameters: a sweep needs at least one [[parameters]] entry"
                        + (" or [monte_carlo] all_plant_parameters = true"
                           if kind == "monte-carlo" else ""))
    if problems:
        raise SweepConfigError(source, problems)

    seed = 0 if spec.seed is None else spec.seed
    if kind == "grid":
        sizes = [len(p.values) if p.values is not None else p.count for _, p, _ in entries]
        n = math.prod(sizes)
        if n > MAX_RUNS:
            raise SweepConfigError(source, [
                f"parameters: the grid has {' x '.join(map(str, sizes))} = {n} runs; a sweep "
                f"has at most {MAX_RUNS}: use fewer values, or a random sweep"])
        axes = [_grid_values(p, field) for _, p, field in entries]
        columns, parameters, stride = {}, [], n
        for (path, p, field), axis, size in zip(entries, axes, sizes):
            stride //= size
            columns[path] = axis[(np.arange(n) // stride) % size]
            how = "values" if p.values is not None else f"{p.scale} {p.low}..{p.high} x {p.count}"
            parameters.append(SweptParameter(path, how, field.value, field.allowed))
    else:
        columns, parameters = {}, []
        for path, p, field in entries:
            rng = np.random.default_rng([seed, zlib.crc32(path.encode("utf-8"))])
            column, parameter = _draw(kind, path, p, field, rng, spec.samples)
            columns[path], parameters = column, parameters + [parameter]

    definition = {
        "format": SWEEP_FORMAT, "kind": kind, "samples": spec.samples,
        "seed": seed if kind != "grid" else None,
        "parameters": [p.model_dump() for p in spec.parameters],
        "monte_carlo": None if mc is None else mc.model_dump(),
        "scenario": {k: v for k, v in base.model_dump(mode="json").items()
                     if k not in ("name", "description")},
    }
    return Sweep(name, kind, source, base, tuple(parameters), columns, definition,
                 _hash_json(definition), _hash_columns(columns), base.model_dump())


def _check_entry(kind: str, p: ParameterSpec, field: _Field, where: str,
                 problems: list[str]) -> None:
    given = [key for key in ("values", "low", "high", "count", "relative", "distribution")
             if getattr(p, key) is not None] + (["scale"] if p.scale != "linear" else [])
    extra = [key for key in given if key not in _ALLOWED_KEYS[kind]]
    if extra:
        problems.append(f"{where} ({p.name}): {', '.join(extra)} not allowed in a {kind} sweep; "
                        f"allowed: {', '.join(_ALLOWED_KEYS[kind])}")
        return
    ranged = p.low is not None or p.high is not None or p.count is not None
    if kind == "monte-carlo":
        if p.relative is None:
            problems.append(f"{where} ({p.name}): relative is required in a monte-carlo sweep "
                            "(0.1 for +-10 % about the scenario's value)")
        elif not field.is_number or not isinstance(field.value, (int, float)) \
                or isinstance(field.value, bool):
            problems.append(f"{where} ({p.name}): relative needs a number field with a value in "
                            f"the scenario; {p.name} is {shown(field.value)}")
        elif field.value == 0:
            problems.append(f"{where} ({p.name}): the scenario's value is 0, which a relative "
                            "perturbation leaves at 0; sweep it with kind = \"random\" and "
                            "low/high")
        return
    if p.values is not None and ranged:
        problems.append(f"{where} ({p.name}): give either values or low/high"
                        + ("/count" if kind == "grid" else "") + ", not both")
        return
    if p.values is not None:
        if not p.values:
            problems.append(f"{where}.values: empty; give at least one value")
        for k, value in enumerate(p.values):
            message = field.check(value, f"{where}.values[{k}]")
            if message:
                problems.append(message)
        if p.scale != "linear":
            problems.append(f"{where}.scale: applies to low/high, not to values")
        return
    needed = ("low", "high", "count") if kind == "grid" else ("low", "high")
    missing = [key for key in needed if getattr(p, key) is None]
    if missing:
        how = "values = [...] or low, high and count" if kind == "grid" else \
            "low and high (uniform), or values = [...]"
        problems.append(f"{where} ({p.name}): {kind} needs {how}; missing {', '.join(missing)}")
        return
    if not field.is_number:
        problems.append(f"{where} ({p.name}): low/high need a number field; use values")
        return
    for key in ("low", "high"):
        message = field.check(getattr(p, key), f"{where}.{key}")
        if message:
            problems.append(message)
    if p.low > p.high or (p.low == p.high and kind == "random"):
        problems.append(f"{where}: low ({p.low}) must be below high ({p.high})")
    if p.scale == "log" and p.low <= 0.0:
        problems.append(f"{where}: scale = \"log\" needs low > 0; got {p.low}")


def _grid_values(p: ParameterSpec, field: _Field) -> np.ndarray:
    if p.values is not None:
        if field.is_number and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                   for v in p.values):
            return np.array([float(v) for v in p.values])
        out = np.empty(len(p.values), dtype=object)
        out[:] = p.values
        return out
    if p.count == 1:
        return np.array([float(p.low)])
    if p.scale == "log":
        return np.clip(np.geomspace(p.low, p.high, p.count), p.low, p.high)
    return np.linspace(p.low, p.high, p.count)


def _draw(kind: str, path: str, p, field: _Field, rng: np.random.Generator, n: int):
    """``samples`` values of one parameter of a random or monte-carlo sweep, and its record."""
    if kind == "random":
        if p.values is not None:
            values = _grid_values(p, field)
            return values[rng.integers(0, len(values), n)], SweptParameter(
                path, "choice", field.value, field.allowed)
        if p.scale == "log":
            column = np.clip(np.exp(rng.uniform(math.log(p.low), math.log(p.high), n)),
                             p.low, p.high)
        else:
            column = rng.uniform(p.low, p.high, n)
        return column, SweptParameter(path, f"{p.scale}-uniform {p.low}..{p.high}",
                                      field.value, field.allowed)
    distribution = p.distribution or "uniform"
    nominal = float(field.value)
    if distribution == "normal":
        column = nominal * (1.0 + p.relative * rng.standard_normal(n))
    else:
        column = nominal * (1.0 + p.relative * rng.uniform(-1.0, 1.0, n))
    low, high = field.bounds()
    clipped = int(np.count_nonzero((column < low) | (column > high)))
    column = np.clip(column, low, high)
    return column, SweptParameter(path, f"{distribution} relative {p.relative}", nominal,
                                  field.allowed, clipped)


def _hash_json(data) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _hash_columns(columns: dict) -> str:
    digest = hashlib.sha256()
    for name, column in columns.items():
        digest.update(name.encode("utf-8") + b"\0")
        if column.dtype == np.float64:
            digest.update(column.astype("<f8").tobytes())
        else:
            digest.update(json.dumps([repr(v) for v in column]).encode("utf-8"))
    return digest.hexdigest()


__all__ = ["MAX_RUNS", "MAX_VALUES", "KINDS", "SWEEP_FORMAT", "MonteCarloSpec", "ParameterSpec",
           "Sweep", "SweepConfigError", "SweepSpec", "SweptParameter", "load_sweep",
           "parse_sweep"]
