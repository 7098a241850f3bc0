"""Plant scenarios: a plant of your own, its controller and references, in a TOML file.

A plant written to pamsim's protocol (``docs/extending.md``) is named in ``[plant]`` by its
``kind`` (an import path or a registered name, :mod:`pamsim.plants.external`); each
coordinate its spec tracks takes one reference shape in its display unit
(:mod:`pamsim.shapes`), and may take a start value::

    name = "lift-sine"
    [plant]
    kind = "toy_plant:LiftParams"     # package.module:ParamsClass
    mass_kg = 5.0                     # any field of that class
    [controller]
    kind = "toy_controller:LiftPDParams"
    [reference.x]                     # one table per tracked coordinate, in its display unit
    kind = "sine"
    low = 20.0
    high = 40.0
    period_s = 2.0
    [simulation]                      # SimulationParams
    duration_s = 4.0
    [start]                           # per coordinate, display unit; else the reference's first
    x = 20.0

``pamsim check`` validates it and ``pamsim run`` runs it; :func:`load_plant_scenario`
reads it in Python. An invalid value is refused with the file, the field, its unit and
its range, as for the knee's scenarios.
"""
from __future__ import annotations

import typing
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import (
    BaseModel,
    Field,
    PlainSerializer,
    ValidationError,
    WrapValidator,
    model_validator,
)

from pamsim.config_io import (
    MAX_DESCRIPTION_LENGTH,
    MAX_NAME_LENGTH,
    ConfigError,
    parse_toml,
    read_config_text,
    shown,
)
from pamsim.config_io import describe_error as _describe_error
from pamsim.params.base import Params, quantity
from pamsim.params.simulation import SimulationParams
from pamsim.plants import external as plant_external
from pamsim.scenarios import AnyController, resolve_relative, toml_value
from pamsim.shapes import MAX_VALUE, CoordinateReferences, Shape

PLANT_SCHEMA_VERSION = 1


def _any_plant(value, handler):
    """A ``[plant]`` table whose ``kind`` names a plant of your own, or its parameter set."""
    if isinstance(value, BaseModel):
        if isinstance(getattr(type(value), "PLANT_MODULE", None), str):
            return value
        raise ValueError(f"{type(value).__name__} is not a plant's parameter set (its class "
                         "names no PLANT_MODULE)")
    if not isinstance(value, dict):
        raise ValueError("must be a table: kind = \"package.module:ParamsClass\" and the "
                         "plant's fields")
    kind = value.get("kind")
    if not isinstance(kind, str):
        raise ValueError("kind: required: the plant's parameter set, by import path "
                         "('package.module:ParamsClass') or registered name")
    cls = plant_external.params_class(kind)
    try:
        return cls.model_validate({k: v for k, v in value.items() if k != "kind"})
    except ValidationError as error:
        raise ValueError("; ".join(_describe_error(e, cls) for e in error.errors())) from None


def _plant_table(value, info):
    """A plant as a table: the kind a file names it by, then its fields."""
    return {"kind": plant_external.kind_text(value), **value.model_dump(mode=info.mode)}


#: A plant scenario's plant: a parameter set whose class names its module in PLANT_MODULE.
AnyPlant = Annotated[Any, WrapValidator(_any_plant), PlainSerializer(_plant_table)]
#: A start value, in its coordinate's display unit.
StartValue = Annotated[float, Field(ge=-MAX_VALUE, le=MAX_VALUE)]


class PlantScenario(Params):
    """A closed-loop run of a plant of your own: plant, controller, references, integration."""

    schema_version: int = quantity(PLANT_SCHEMA_VERSION, "-", "Version of the plant scenario "
                                   "format", "pamsim", ge=1, le=PLANT_SCHEMA_VERSION)
    name: str = quantity("plant", "-", "Name of the scenario", "user",
                         max_length=MAX_NAME_LENGTH)
    description: str = quantity("", "-", "What the scenario is for", "user",
                                max_length=MAX_DESCRIPTION_LENGTH)
    plant: AnyPlant = Field(..., description="The plant: kind and its parameter set's fields")
    controller: AnyController = Field(..., description="The controller: kind and its fields")
    reference: dict[str, Shape] = Field(
        ..., description="One reference shape per tracked coordinate, in its display unit")
    simulation: SimulationParams = SimulationParams()
    start: dict[str, StartValue] = Field(
        default_factory=dict, description="Start value per tracked coordinate, in its display "
        "unit; a coordinate left out starts at its reference's first value")

    @model_validator(mode="after")
    def _coordinates(self):
        spec = self.spec
        tracked = {t.name: t.display_unit for t in spec.tracked}
        listed = ", ".join(f"{name} [{unit}]" for name, unit in tracked.items())
        problems = [f"reference.{_key(name)}: unknown coordinate; plant {spec.kind!r} tracks "
                    f"{listed}" for name in self.reference if name not in tracked]
        problems += [f"reference.{name}: required: plant {spec.kind!r} tracks {name} [{unit}]"
                     for name, unit in tracked.items() if name not in self.reference]
        problems += [f"start.{_key(name)}: unknown coordinate; plant {spec.kind!r} tracks "
                     f"{listed}" for name in self.start if name not in tracked]
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @property
    def spec(self):
        """The plant's :class:`~pamsim.plants.spec.PlantSpec`."""
        from pamsim.run.simulation import plant_module_of

        return plant_module_of(self.plant).SPEC

    def references(self) -> CoordinateReferences:
        """The tracked coordinates' references, in the spec's order."""
        tracked = self.spec.tracked
        return CoordinateReferences(tuple(t.name for t in tracked),
                                    tuple(self.reference[t.name] for t in tracked),
                                    tuple(t.display_scale for t in tracked))

    def start_values(self) -> np.ndarray:
        """Each tracked coordinate's start value [SI]: the ``[start]`` value, else its
        reference's first."""
        first = self.references().rows(np.zeros(1))[0, 0::3]
        return np.array([self.start[t.name] / t.display_scale if t.name in self.start
                         else first[c] for c, t in enumerate(self.spec.tracked)])

    def run(self, engine: str = "compiled", **overrides):
        """Simulate this scenario; keyword ``overrides`` go to
        :func:`~pamsim.run.simulation.simulate`."""
        from pamsim.run.simulation import simulate

        s = self.simulation
        kwargs = dict(duration=s.duration_s, time_step=s.time_step_s, method=s.method,
                      start_angle=self.start_values(), pressure_margin=s.pressure_margin,
                      engine=engine)
        kwargs.update(overrides)
        return simulate(self.plant, self.controller, self.references(), **kwargs)

    def plant_commands(self) -> int:
        """How many valve commands the plant takes (its module's ``n_commands``)."""
        from pamsim.run.simulation import plant_module_of

        module = plant_module_of(self.plant)
        return int(module.n_commands(module.pack(self.plant)))

    def batch_key(self) -> tuple:
        """What runs of one batch must share: the controller's kind and rate."""
        return (self.controller.kind, self.controller.sample_rate_hz)

    def table(self) -> dict:
        """The scenario as the nested tables of its file (kinds as the file names them)."""
        return self.model_dump(mode="json")

    def with_values(self, values: typing.Mapping[str, typing.Any],
                    source: str | None = None) -> PlantScenario:
        """A copy with fields changed by dotted key (``"plant.mass_kg"``,
        ``"reference.x.period_s"``, ``"start.x"``), in the file's units, validated as a
        file is.

        Raises
        ------
        ConfigError
            Naming each invalid key or value, with its unit and allowed range.
        """
        source = source or f"{self.name} (with_values)"
        if not isinstance(values, typing.Mapping):
            raise ConfigError(source, ["with_values takes a mapping of dotted keys to values, "
                                       f"not {type(values).__name__}"])
        data, problems = self.table(), []
        for key, value in values.items():
            parts = key.split(".") if isinstance(key, str) else []
            if not parts or not all(parts):
                problems.append(f"{shown(key)}: not a dotted key (e.g. \"plant.mass_kg\")")
                continue
            node = data
            for depth, part in enumerate(parts[:-1]):
                child = node.setdefault(part, {})
                if not isinstance(child, dict):
                    problems.append(f"{key}: {'.'.join(parts[:depth + 1])} is a value, not a "
                                    "table (no key below it)")
                    break
                node = child
            else:
                node[parts[-1]] = value
        if problems:
            raise ConfigError(source, problems)
        return validate_plant_scenario(data, source)


def _key(name: str) -> str:
    """A key for a message: as written if it is a plain name, else quoted and shortened."""
    return name if name.isidentifier() and len(name) <= 64 else shown(name)


def is_plant_scenario(data: dict) -> bool:
    """Whether parsed TOML is a plant scenario: its ``[plant]`` table names a ``kind``."""
    return isinstance(data.get("plant"), dict) and "kind" in data["plant"]


def validate_plant_scenario(data: dict, source: str = "<dict>") -> PlantScenario:
    """Validate a plant scenario given as nested dicts.

    Raises
    ------
    ConfigError
        Naming every invalid field, its unit and its allowed range.
    """
    try:
        return PlantScenario.model_validate(data)
    except ValidationError as error:
        problems = []
        for e in error.errors():
            if not e["loc"] and e["type"] == "value_error":  # the coordinates' check: a line each
                problems += e["msg"].removeprefix("Value error, ").split("\n")
            else:
                problems.append(_describe_error(e, PlantScenario))
        raise ConfigError(source, problems) from None


def parse_plant_scenario(text: str, source: str = "<string>",
                         base: Path | None = None) -> PlantScenario:
    """Validate plant scenario TOML text; a reference's relative ``file`` resolves against
    ``base`` (the scenario's folder)."""
    data = parse_toml(text, source)
    references = data.get("reference")
    if base is not None and isinstance(references, dict):
        for table in references.values():
            if isinstance(table, dict) and isinstance(table.get("file"), str):
                table["file"] = resolve_relative(table["file"], base)
    return validate_plant_scenario(data, source)


def load_plant_scenario(path: str | Path) -> PlantScenario:
    """Read and validate a plant scenario TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not valid TOML, or any value is invalid.
    """
    path = Path(path)
    return parse_plant_scenario(read_config_text(path), str(path), base=path.parent)


def dump_plant_scenario(scenario: PlantScenario, sources: dict[str, str] | None = None) -> str:
    """The scenario as TOML that :func:`load_plant_scenario` reads back to the same run; a
    value the plant derives (its ``derived_values()``, e.g. the leg's segments from the
    body) is a comment with its value, so that it stays derived. ``sources`` (``{dotted
    key: text}``) says where a value came from, as a comment on its line (``pamsim tune``
    writes its gains so)."""
    sources = sources or {}
    data = scenario.table()
    derive = getattr(scenario.plant, "derived_values", None)
    derived = {f"plant.{key}": value for key, value in (derive() if derive else {}).items()}
    lines = [f"schema_version = {data['schema_version']}", f"name = {toml_value(data['name'])}",
             f"description = {toml_value(data['description'])}"]

    def is_tables(value) -> bool:
        return isinstance(value, list) and bool(value) and all(isinstance(v, dict)
                                                               for v in value)

    def table(name, values, array=False):
        lines.append(f"\n[[{name}]]" if array else f"\n[{name}]")
        if "kind" in values:
            values = {"kind": values["kind"], **values}
        for key, value in values.items():
            if isinstance(value, dict) or is_tables(value):
                continue
            if value is None and f"{name}.{key}" in derived:  # stays derived: a comment
                number, how = derived[f"{name}.{key}"]
                lines.append(f"# {key} = {toml_value(float(number))}  ({how})")
            elif value is None:
                lines.append(f"# {key} =   (empty)")
            else:
                note = sources.get(f"{name}.{key}")
                lines.append(f"{key} = {toml_value(value)}" + (f"  # {note}" if note else ""))
        for key, value in values.items():
            if isinstance(value, dict):
                table(f"{name}.{key}", value)
            elif is_tables(value):  # an array of tables: [[plant.pairs]]
                for item in value:
                    table(f"{name}.{key}", item, array=True)

    for section in ("plant", "controller"):
        table(section, data[section])
    for name, shape in data["reference"].items():
        table(f"reference.{name}", shape)
    table("simulation", data["simulation"])
    if data["start"]:
        table("start", data["start"])
    return "\n".join(lines) + "\n"


def leg_defaults() -> PlantScenario:
    """The default leg under its model-based controller on the shipped gait (hip, knee and
    ankle columns, 1.1 s strides) for ten strides after the first: ``examples/leg_gait.toml``,
    which ``pamsim defaults --plant leg`` prints."""
    from pamsim.controllers.leg_feedforward import LegFeedforwardParams
    from pamsim.params.leg import LegParams
    from pamsim.shapes import GaitShape

    return PlantScenario(
        name="leg-gait", description="The default leg on the shipped OpenSim gait",
        plant=LegParams(), controller=LegFeedforwardParams(),
        reference={"q_hip": GaitShape(column="hip_flexion_r"),
                   "q_knee": GaitShape(column="knee_angle_r"),
                   "q_ankle": GaitShape(column="ankle_angle_r")},
        simulation=SimulationParams(duration_s=11.0))


def dump_leg_defaults() -> str:
    """The scenario ``pamsim defaults --plant leg`` prints: :func:`leg_defaults`, every
    field written out (the segments derived from the body as comments)."""
    scenario = leg_defaults()
    return ("# pamsim plant scenario: the leg, every parameter written out (pamsim defaults "
            "--plant leg).\n" + dump_plant_scenario(scenario))


__all__ = ["AnyPlant", "PlantScenario", "dump_leg_defaults", "dump_plant_scenario",
           "is_plant_scenario", "leg_defaults",
           "load_plant_scenario", "parse_plant_scenario", "validate_plant_scenario"]
