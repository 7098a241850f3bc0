"""Scenarios: TOML files loaded strictly into typed parameter sets, and written back.

A scenario names the plant, the controller, the reference, how to integrate and
where to start::

    name = "knee-sine"
    [plant.muscle]        # any field of MuscleParams; omitted fields take their default
    radius_mm = 10.0
    [controller]          # PIDParams
    kp_per_rad = 3.3
    [reference]           # kind = square | triangle | sine | gait | table
    kind = "sine"
    [simulation]          # SimulationParams
    duration_s = 10.0
    [start]               # StartParams

An unknown key, a wrong type or an out-of-range value raises :class:`ConfigError`
naming the field, its unit and its allowed range. A loaded scenario is changed by
:meth:`Scenario.with_values`, with the same keys and the same validation.
"""
from __future__ import annotations

import json
import math
import typing
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import (
    BaseModel,
    PlainSerializer,
    ValidationError,
    WrapValidator,
    model_validator,
)

from pamsim.config_io import (
    MAX_DESCRIPTION_LENGTH,
    MAX_NAME_LENGTH,
    MAX_PATH_LENGTH,
    ConfigError,
    field_range,
    model_classes,
    parse_toml,
    read_config_text,
    shorten,
    shown,
)
from pamsim.config_io import describe_error as _describe_error
from pamsim.controllers import SCENARIO_CONTROLLERS, ControllerParams, external
from pamsim.controllers.pid import PIDParams
from pamsim.disturbances import Disturbances, ModelMismatch
from pamsim.params import BAR, KneeParams, Params, SimulationParams, StartParams, quantity
from pamsim.references import (
    GaitReference,
    Reference,
    SineReference,
    SquareReference,
    TriangleReference,
)
from pamsim.run.simulation import simulate

SCHEMA_VERSION = 1


def _any_controller(value, handler):
    """A ``[controller]`` of pamsim's kinds, or of a controller of your own named by its
    import path or a registered name (:mod:`pamsim.controllers.external`)."""
    if isinstance(value, dict) and isinstance(value.get("kind"), str) and (
            value["kind"] not in SCENARIO_CONTROLLERS):
        cls = external.params_class(value["kind"])
        try:
            return cls.model_validate({k: v for k, v in value.items() if k != "kind"})
        except ValidationError as error:
            raise ValueError("; ".join(_describe_error(e, cls)
                                       for e in error.errors())) from None
    if isinstance(value, BaseModel) and external.is_external(value) and isinstance(
            getattr(type(value), "CONTROLLER_MODULE", None), str):
        return value
    if isinstance(value, dict) and "kind" in value and not isinstance(value["kind"], str):
        # said here: pydantic's own message would print the value, which may be any size
        raise ValueError(f"kind must be a text: one of {', '.join(SCENARIO_CONTROLLERS)}, or "
                         "a controller of your own by import path; got a "
                         f"{type(value['kind']).__name__}")
    return handler(value)


def _controller_table(value, info):
    """A controller as a table: its fields, and the kind a file names it by."""
    table = value.model_dump(mode=info.mode)
    table["kind"] = external.kind_text(value)
    return table


#: A scenario's controller: one of :data:`pamsim.controllers.ControllerParams`, or a
#: parameter set of your own (:mod:`pamsim.controllers.external`).
AnyController = Annotated[ControllerParams, WrapValidator(_any_controller),
                          PlainSerializer(_controller_table)]


class Scenario(Params):
    """A complete, runnable description of one closed-loop knee simulation."""

    @model_validator(mode="before")
    @classmethod
    def _controller_kind_defaults_to_pid(cls, data):
        """A ``[controller]`` table without ``kind`` is the PID, the paper's controller."""
        if isinstance(data, dict) and isinstance(data.get("controller"), dict):
            if "kind" not in data["controller"]:
                data = {**data, "controller": {"kind": "pid", **data["controller"]}}
        return data

    schema_version: int = quantity(SCHEMA_VERSION, "-", "Version of the scenario format",
                                   "pamsim", ge=1, le=SCHEMA_VERSION)
    name: str = quantity("knee", "-", "Name of the scenario", "user",
                         max_length=MAX_NAME_LENGTH)
    description: str = quantity("", "-", "What the scenario is for", "user",
                                max_length=MAX_DESCRIPTION_LENGTH)
    plant: KneeParams = KneeParams()
    controller: AnyController = PIDParams()
    reference: Reference = SineReference()
    simulation: SimulationParams = SimulationParams()
    start: StartParams = StartParams()
    disturbances: Disturbances = Disturbances()
    model: ModelMismatch = ModelMismatch()

    def controller_model(self):
        """The controller's model of the plant, or None when it is the plant itself."""
        return self.model.model_of(self.plant) if self.model.active else None

    def active_disturbances(self):
        """The disturbances, or None when there are none."""
        return self.disturbances if self.disturbances.active else None

    def batch_key(self) -> tuple:
        """What runs of one batch must share: controller kind and rate, disturbance kinds."""
        d = self.disturbances
        return (self.controller.kind, self.controller.sample_rate_hz, d.torque.kind != "none",
                d.payload.mass_kg is not None, d.supply.pressure_bar_abs is not None,
                d.sensors.angle_noise_deg + d.sensors.rate_noise_deg_s
                + d.sensors.pressure_noise_bar > 0.0, d.sensors.angle_resolution_deg,
                d.valve.delay_s)

    def with_values(self, values: typing.Mapping[str, typing.Any],
                    source: str | None = None) -> Scenario:
        """A copy of this scenario with fields changed by their dotted keys, validated.

        The keys are those of a scenario file (``"plant.muscle.viscous_friction_Ns"``,
        ``"controller.kp_per_rad"``, ``"reference.period_s"``; a key of a table of
        plant values such as ``[model.values]`` keeps its dots:
        ``"model.values.joint.payload_kg"``), and the values are given in the file's
        units (mm, deg, bar as the field names say). The changed scenario is
        validated as a file is, so a value out of range is refused with the field,
        its unit and its allowed range, never run. A value that is a dict replaces
        that whole table, as a table in a file does: fields it omits take their
        defaults (``{"reference": {"kind": "gait", "stride_s": 0.9}}`` switches the
        reference's kind).

        Parameters
        ----------
        values : mapping of str to value
            ``{dotted key: value}``, applied in order.
        source : str, optional
            What the error message names as the source (default: the scenario's
            name and ``with_values``).

        Returns
        -------
        Scenario
            A new scenario; this one is unchanged (scenarios are frozen).

        Raises
        ------
        ConfigError
            If a key names no field or a value is invalid; one line per problem.

        Examples
        --------
        >>> from pamsim import load_scenario
        >>> sine = load_scenario("examples/knee_sine.toml")
        >>> fast = sine.with_values({"plant.muscle.viscous_friction_Ns": 450.0,
        ...                          "reference.period_s": 1.0})
        >>> fast.plant.muscle.viscous_friction_Ns
        450.0
        """
        return with_values(self, values, source)

    def run(self, engine: str = "compiled", **overrides):
        """Simulate this scenario; keyword ``overrides`` go to :func:`~pamsim.run.simulation.simulate`."""
        s, start = self.simulation, self.start
        kwargs = dict(duration=s.duration_s, time_step=s.time_step_s, method=s.method,
                      start_angle=None if start.angle_deg is None else math.radians(start.angle_deg),
                      mean_gauge_pressure=start.mean_gauge_pressure(self.plant),
                      pressure_margin=s.pressure_margin, engine=engine,
                      disturbances=self.active_disturbances(), model=self.controller_model())
        kwargs.update(overrides)
        return simulate(self.plant, self.controller, self.reference, **kwargs)


def with_values(params: BaseModel, values: typing.Mapping[str, typing.Any],
                source: str | None = None):
    """``params`` (a scenario, a rig scenario or any parameter set) with fields changed by
    dotted key, validated as a file of its kind is; see :meth:`Scenario.with_values`.

    Raises
    ------
    ConfigError
        Naming each invalid key or value, with its unit and allowed range.
    """
    model = type(params)
    if source is None:
        name = getattr(params, "name", None)
        source = (f"{shorten(name, 80)} " if isinstance(name, str) and name else "") + \
            "(with_values)"
    if not isinstance(values, typing.Mapping):
        raise ConfigError(source, [f"with_values takes a mapping of dotted keys to values, "
                                   f"not {type(values).__name__}"])
    data = {name: getattr(params, name) for name in params.model_fields_set}
    problems = []
    for key, value in values.items():
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            problems.append(f"{shown(key)}: not a dotted key (e.g. \"plant.muscle.radius_mm\")")
            continue
        problem = _set_dotted(data, params, model, key.split("."), value, key)
        if problem is not None:
            problems.append(problem)
    if problems:
        raise ConfigError(source, problems)
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise ConfigError(source, [describe_error(e, model) for e in error.errors()]) from None


def _set_dotted(data: dict, current, model, parts: list[str], value, key: str) -> str | None:
    """Set ``parts`` in ``data`` (the fields of ``current``, a ``model``), copying each
    table on the way as a dict of its fields; a problem that validation cannot name, or
    None. Unknown keys are set as given, for validation to name."""
    part, rest = parts[0], parts[1:]
    if not rest:
        data[part] = value
        return None
    fields = model.model_fields if model is not None else {}
    info = fields.get(part)
    candidates = model_classes(info.annotation) if info is not None else []
    if info is not None and not candidates:
        if typing.get_origin(info.annotation) is dict or info.annotation is dict:
            table = data.get(part, getattr(current, part, None))
            data[part] = {**(table if isinstance(table, dict) else {}), ".".join(rest): value}
            return None
        done = key[:len(key) - len(".".join(rest)) - 1]
        return f"{key}: {done} is a value, not a table (no key below it)"
    node = data[part] if part in data else getattr(current, part, None)
    inner = node if isinstance(node, BaseModel) else None
    if isinstance(node, BaseModel):
        node = node.model_dump()
        if "kind" in node and hasattr(type(inner), "CONTROLLER_MODULE"):
            node["kind"] = external.kind_text(inner)  # a controller of your own: its path
    node = dict(node) if isinstance(node, dict) else {}
    sub = None
    if len(candidates) == 1:
        sub = candidates[0]
    elif candidates:  # a discriminated union: the table's kind chooses
        by_tag = {c.model_fields["kind"].default: c for c in candidates}
        sub = by_tag.get(node.get("kind"))
    data[part] = node
    return _set_dotted(node, inner, sub, rest, value, key)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ConfigError
        If the file is missing, is not valid TOML, or any value is invalid.
    """
    path = Path(path)
    return parse_scenario(read_config_text(path), source=str(path), base=path.parent)


def parse_scenario(text: str, source: str = "<string>", base: Path | None = None) -> Scenario:
    """Validate scenario TOML text; relative table files resolve against ``base``."""
    data = parse_toml(text, source)
    reference = data.get("reference")
    if base is not None and isinstance(reference, dict) and isinstance(reference.get("file"), str):
        reference["file"] = resolve_relative(reference["file"], base)
    return validate_scenario(data, source)


def resolve_relative(file: str, base: Path) -> str:
    """``file`` resolved against the folder ``base`` unless absolute; a path that no
    file can have (a NUL, too long) is returned as given, for its field to reject."""
    if "\x00" in file or len(file) > MAX_PATH_LENGTH:
        return file
    path = Path(file)
    if path.is_absolute():
        return file
    try:
        return str((base / path).resolve())
    except (OSError, ValueError, RuntimeError):
        return str(base / path)


#: What a command that takes knee scenarios says of a plant scenario.
PLANT_SCENARIO_HERE = ("a plant scenario (kind {kind}): pamsim run, check, sweep, compare "
                       "and tune take it; this command takes the knee's scenarios (a [plant] "
                       "table without kind)")


def validate_scenario(data: dict, source: str = "<dict>") -> Scenario:
    """Validate a scenario given as nested dicts.

    Raises
    ------
    ConfigError
        Naming every invalid field, or saying that ``data`` is a plant scenario
        (:mod:`pamsim.scenarios.plant`: its ``[plant]`` names a ``kind``).
    """
    plant = data.get("plant") if isinstance(data, dict) else None
    if isinstance(plant, dict) and "kind" in plant:
        raise ConfigError(source, ["plant.kind: " + PLANT_SCENARIO_HERE.format(
            kind=shown(plant["kind"]))])
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        raise ConfigError(source, [describe_error(e) for e in error.errors()]) from None


def describe_error(error: dict, root: type[BaseModel] | None = None) -> str:
    """One line for one pydantic error: where, what was given, what is allowed.

    ``root`` is the model that was validated (default: :class:`Scenario`); see
    :func:`pamsim.config_io.describe_error`.
    """
    return _describe_error(error, Scenario if root is None else root)


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n",
                 "\f": "\\f", "\r": "\\r"}


def toml_string(text: str) -> str:
    """A TOML basic string holding ``text`` exactly.

    TOML forbids the control characters U+0000-U+001F and U+007F in a string: they
    are escaped (``\\uXXXX``), as are the quote and the backslash.

    Raises
    ------
    ValueError
        For a lone surrogate (U+D800-U+DFFF), which no TOML file can hold.
    """
    out = []
    for char in text:
        code = ord(char)
        if char in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[char])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise ValueError(f"{shown(text)}: a lone surrogate (U+{code:04X}) cannot be written "
                             "to a TOML file")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def toml_value(value) -> str:
    """A TOML literal for a float, int, bool or string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return toml_string(str(value))


def _meta(info) -> tuple[str, str]:
    extra = info.json_schema_extra or {}
    return extra.get("unit", "-"), extra.get("source", "")


def _resolved_sections(scenario: Scenario):
    """``(section, model, {field: resolved value})`` in file order; derived defaults resolved."""
    plant, start = scenario.plant, scenario.start
    start_angle = start.angle_deg
    if start_angle is None:
        start_angle = math.degrees(float(scenario.reference.sample(np.zeros(1))[0]))
    muscles = [(f"plant.{name}", getattr(plant, name), {}) for name in ("flexor", "extensor")
               if getattr(plant, name) is not None]
    extra = []
    if scenario.disturbances.active:
        d = scenario.disturbances
        extra += [(f"disturbances.{name}", getattr(d, name), {})
                  for name in type(d).model_fields if getattr(d, name) != type(getattr(d, name))()]
    return [
        ("plant.muscle", plant.muscle, {}), *muscles,
        ("plant.joint", plant.joint, {"inertia_kgm2": plant.joint.inertia}),
        ("plant.pneumatics", plant.pneumatics, {}),
        ("plant.valve", plant.valve, {}),
        ("controller", scenario.controller, {"kind": external.kind_text(scenario.controller)}),
        *[(f"controller.{name}", getattr(scenario.controller, name), {})
          for name in type(scenario.controller).model_fields
          if isinstance(getattr(scenario.controller, name), BaseModel)],
        ("reference", scenario.reference, {}),
        ("simulation", scenario.simulation, {}),
        ("start", start, {"angle_deg": start_angle,
                          "mean_gauge_pressure_bar": start.mean_gauge_pressure(plant) / BAR}),
        *extra,
    ]


def _fields(model: BaseModel, resolved: dict):
    """``(name, value, FieldInfo)`` of a section, ``kind`` first; an empty optional is None."""
    fields = type(model).model_fields
    names = (["kind"] if "kind" in fields else []) + [n for n in fields if n != "kind"]
    for name in names:
        value = resolved.get(name, getattr(model, name))
        if isinstance(value, (BaseModel, dict)):
            continue
        yield name, value, fields[name]


def derived_values(scenario: Scenario) -> dict[str, tuple[float, str]]:
    """``{dotted key: (value, how it is derived)}`` of every field left empty to be derived."""
    plant, start = scenario.plant, scenario.start
    out = {}
    if plant.joint.inertia_kgm2 is None:
        out["plant.joint.inertia_kgm2"] = (
            plant.joint.inertia, "derived: m l^2 / 3 from shank_mass_kg and shank_length_m")
    if plant.valve.sonic_conductance_dm3_s_bar is None:
        from pamsim.laws.iso6358 import DM3_PER_S_BAR

        out["plant.valve.sonic_conductance_dm3_s_bar"] = (
            plant.valve.sonic_conductance / DM3_PER_S_BAR,
            "derived: the conductance whose choked flow equals the orifice's, from "
            "max_area_mm2 and discharge_coefficient")
    if start.angle_deg is None:
        first = math.degrees(float(scenario.reference.sample(np.zeros(1))[0]))
        out["start.angle_deg"] = (first, "derived: the reference's first value")
    if start.mean_gauge_pressure_bar is None:
        out["start.mean_gauge_pressure_bar"] = (
            start.mean_gauge_pressure(plant) / BAR,
            "derived: half the supply's gauge pressure, from plant.pneumatics")
    return out


def _split(keyed: dict | None, section: str) -> dict:
    """The entries of ``{dotted key: x}`` under ``section``, by field name."""
    prefix = section + "."
    return {k[len(prefix):]: v for k, v in (keyed or {}).items()
            if k.startswith(prefix) and "." not in k[len(prefix):]}


def dump_scenario(scenario: Scenario, sources: dict[str, str] | None = None) -> str:
    """Every parameter of a scenario as commented TOML that :func:`load_scenario` accepts.

    A value derived from others (the shank's inertia, the start angle and pressure,
    the derived ISO 6358 conductance) stays derived: it is written as a comment with
    its value and how it is derived, so the file reloads to the same run and a later
    edit of what it derives from (``shank_mass_kg``, the reference) still changes it.

    Parameters
    ----------
    scenario : Scenario
    sources : dict, optional
        ``{dotted key: text}``: where a value came from, written instead of the
        default's reasoning (e.g. ``"plant.muscle.viscous_friction_Ns": "fitted by
        pamsim fit-dynamic to rig.csv ..."``).
    """
    lines = ["# pamsim scenario: every parameter written out, with its unit and source.",
             "# Values derived from others are comments; set one to override its derivation.",
             f"schema_version = {scenario.schema_version}",
             f"name = {toml_value(scenario.name)}",
             f"description = {toml_value(scenario.description)}"]
    derived = derived_values(scenario)
    for section, model, resolved in _resolved_sections(scenario):
        kind = {"kind": resolved["kind"]} if "kind" in resolved else None  # a path, as written
        lines += toml_section(section, model, kind, derived=_split(derived, section),
                              sources=_split(sources, section))
    controller = scenario.controller
    for name, info in type(controller).model_fields.items():  # tables of values: options
        table = getattr(controller, name)
        if isinstance(table, dict) and table:
            lines.append(f"\n[controller.{name}]  # {info.description or name}")
            lines += [f"{json.dumps(key)} = {toml_value(value)}" for key, value in table.items()]
    for name in ("scale", "values"):
        table = getattr(scenario.model, name)
        if table:
            lines.append(f"\n[model.{name}]  # the controller's model of the plant: "
                         + ("factors on" if name == "scale" else "values of") + " plant parameters")
            lines += [f"{json.dumps(key)} = {toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


#: Reference kinds ``pamsim defaults --reference`` writes a scenario for.
DEFAULT_KINDS = ("square", "triangle", "sine", "gait", "table")
#: The example table shipped in a clone of pamsim, named in the table template.
EXAMPLE_TABLE = "examples/step_table.csv"


def paper_scenarios(base: Scenario | None = None) -> dict[str, Scenario]:
    """The four Table II scenarios: ``base`` with each reference of pamsim's Table II conventions
    (square, triangle, sine, gait; :mod:`pamsim.studies.paper` runs them)."""
    base = base or Scenario()
    references = {"square": SquareReference(), "triangle": TriangleReference(),
                  "sine": SineReference(), "gait": GaitReference()}
    return {name: base.model_copy(update={"name": f"knee-{name}", "reference": ref,
                                          "description": f"Paper Table II, {name} trajectory"})
            for name, ref in references.items()}


def dump_defaults(kind: str = "sine") -> str:
    """The scenario ``pamsim defaults --reference KIND`` prints: every default written out.

    For ``square``, ``triangle``, ``sine`` and ``gait`` it is the paper's Table II
    scenario of that reference, and loads as it is. A ``table`` reference reads the
    user's own CSV file, which no default can name: its ``file`` line is written as a
    comment that says what the file holds and where a relative path is read from,
    and the file loads once that line names a file (until then ``pamsim check``
    answers ``reference.file: required``). Every other value is the sine scenario's.

    Raises
    ------
    ValueError
        For a kind not in :data:`DEFAULT_KINDS`.
    """
    if kind not in DEFAULT_KINDS:
        raise ValueError(f"--reference: unknown kind {kind!r}; choose from "
                         f"{', '.join(DEFAULT_KINDS)}")
    if kind != "table":
        return dump_scenario(paper_scenarios()[kind])
    from pamsim.references import TableReference

    sine = paper_scenarios()["sine"].model_copy(update={
        "name": "knee-table", "description": "The paper's knee tracking a table of angles"})
    lines = dump_scenario(sine).splitlines()
    start, end = lines.index("[reference]"), lines.index("[simulation]") - 1
    table = ["[reference]"]
    for name, info in TableReference.model_fields.items():
        unit, source = _meta(info)
        comment = f"{info.description}" + (f" [{unit}]" if unit != "-" else "") + \
            (f"; {source}" if source else "")
        if name == "file":
            table += [
                f"# file = \"angles.csv\"  # {comment}",
                "#   required: no default can name your file. Set it to a CSV file with the header",
                "#   row time_s,angle_deg and one row per sample (time in s, knee angle in deg); a",
                "#   relative path is read from this file's folder. A clone of pamsim ships one,",
                f"#   {EXAMPLE_TABLE}, which examples/knee_table.toml runs."]
        else:
            value = info.default
            table.append(f"{name} = {toml_value(value)}  # {comment}")
    lines[start:end] = table
    angle = next(i for i, line in enumerate(lines) if line.startswith("# angle_deg = "))
    description = StartParams.model_fields["angle_deg"].description
    lines[angle] = (f"# angle_deg =   (derived: the table's first angle)  # {description} [deg]; "
                    + _meta(StartParams.model_fields["angle_deg"])[1])
    header = ["# The reference is your table: name its file in [reference] (file = ...) before",
              "# running; `pamsim check` and `pamsim run` answer reference.file: required until then."]
    return "\n".join(lines[:2] + header + lines[2:]) + "\n"


def toml_section(section: str, model: BaseModel, resolved: dict | None = None, *,
                 derived: dict | None = None, sources: dict | None = None) -> list[str]:
    """Lines of one TOML table: every field of ``model`` with its doc, unit and source.

    ``resolved`` overrides field values; ``derived`` is ``{field: (value, how)}`` for
    empty fields, written as comments; ``sources`` is ``{field: text}`` replacing the
    default's source. Nested models are skipped (they are tables of their own); an
    empty optional is a commented line.
    """
    lines = [f"\n[{section}]"]
    derived, sources = derived or {}, sources or {}
    for name, value, info in _fields(model, resolved or {}):
        unit, source = _meta(info)
        comment = info.description or ""
        if unit != "-":
            comment += f" [{unit}]"
        source = sources.get(name, source)
        if source:
            comment += f"; {source}"
        if value is None and name in derived:  # derived: a comment, never a setting
            number, how = derived[name]
            lines.append(f"# {name} = {toml_value(float(number))}  ({how})  # {comment}")
            continue
        if value is None:  # TOML has no null
            lines.append(f"# {name} =   (empty)  # {comment}")
            continue
        line = f"{name} = {toml_value(value)}"
        lines.append(f"{line}  # {comment}" if comment else line)
    return lines


def parameter_rows(scenario: Scenario) -> list[tuple[str, str, str, str, str]]:
    """``(key, value, unit, description, source)`` for every parameter of a scenario."""
    rows = []
    for section, model, resolved in _resolved_sections(scenario):
        for name, value, info in _fields(model, resolved):
            unit, source = _meta(info)
            shown = "(empty)" if value is None else toml_value(value)
            rows.append((f"{section}.{name}", shown, unit, info.description or name, source))
    return rows
