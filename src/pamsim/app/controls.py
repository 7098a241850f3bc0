"""What the page lets a user change: each control a scenario field, its unit and valid range.

Nothing here is a second copy of a bound: unit, description and the ``ge``/``gt``/``le``/``lt``
bounds are read from the pydantic field of :mod:`pamsim.params` and
:mod:`pamsim.references`, so a control always allows exactly what a scenario file
allows. What the page adds is only the span a slider covers by default (a few times
the starting value, inside the valid range); the number box beside it takes any
valid value.

Controllers are a registry, :data:`CONTROLLERS`: one entry per controller a scenario
can name (:data:`pamsim.controllers.SCENARIO_CONTROLLERS`), each naming its parameter
set, its scenario section and the fields the page shows, nested tables included
(``controller.pid.kp_per_rad``, ``controller.sliding.switching_gain``). The
disturbances a scenario supports (:mod:`pamsim.disturbances`) are
:data:`DISTURBANCE_FIELDS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from pydantic import BaseModel

from pamsim.controllers import controllers_for
from pamsim.disturbances import (
    PayloadChange,
    SensorModel,
    SupplyChange,
    TorqueDisturbance,
    ValveDelay,
)
from pamsim.params import STATIC_LAW_FIELDS, Params, SimulationParams, quantity
from pamsim.params.base import field_bounds as bounds
from pamsim.params.base import field_owner
from pamsim.references import (
    GaitReference,
    SineReference,
    SquareReference,
    TableReference,
    TriangleReference,
)
from pamsim.scenarios import Scenario, field_range

#: Reference shapes a user may pick. ``table`` is offered only when the scenario the page was
#: started with has one (the page never takes a file name from the browser).
REFERENCE_KINDS = {"square": SquareReference, "triangle": TriangleReference,
                   "sine": SineReference, "gait": GaitReference, "table": TableReference}
#: Fields of a reference never shown as controls: the shape itself and data file names.
REFERENCE_HIDDEN = ("kind", "file", "column")

#: The main plant parameters, as ``(scenario path, field)``.
PLANT_FIELDS = (
    ("plant.pneumatics", "supply_pressure_bar_abs"),
    ("plant.valve", "max_area_mm2"),
    ("plant.muscle", "viscous_friction_Ns"),
    ("plant.muscle", "coulomb_friction_N"),
    ("plant.joint", "shank_mass_kg"),
    ("plant.muscle", "rest_length_m"),
    ("plant.muscle", "radius_mm"),
    ("plant.joint", "initial_contraction"),
    ("plant.muscle", "braid_angle_deg"),
    ("plant.muscle", "correction_k"),
)
SIMULATION_FIELDS = (("simulation", "duration_s"),)


#: The valve layout: a choice of its own (the ``stiffness`` controller needs the 3/3 pair).
LAYOUT_PATH = "plant.valve.layout"

#: The muscles' static force law: a choice of its own, whose coefficients follow it.
STATIC_LAW_PATH = "plant.muscle.static_law"
#: The coefficients of the static laws shown beside the law, each only for the laws that use
#: it (the braid angle, which also sets the muscle's volume, is shown for every law).
LAW_FIELDS = tuple(dict.fromkeys(
    field for fields in STATIC_LAW_FIELDS.values() for field in fields.values()
    if field != "braid_angle_deg"))


def law_fields_used(law: str) -> set[str]:
    """The coefficient fields (of :data:`LAW_FIELDS`) that static law ``law`` reads."""
    return set(STATIC_LAW_FIELDS[law].values()) & set(LAW_FIELDS)

#: Disturbance sections of a scenario and their parameter sets, in the page's order.
DISTURBANCE_SECTIONS = (("disturbances.torque", TorqueDisturbance),
                        ("disturbances.payload", PayloadChange),
                        ("disturbances.supply", SupplyChange),
                        ("disturbances.sensors", SensorModel),
                        ("disturbances.valve", ValveDelay))



class ModelControls(Params):
    """The controller's model of the plant as the page offers it: the ``[model]`` section's
    most asked mismatches (:class:`~pamsim.disturbances.ModelMismatch`), which the page
    writes as ``scale`` and ``values`` entries. The PID uses no model."""

    viscous_friction_factor: float = quantity(
        1.0, "-", "The model's viscous friction Cv over the plant's (model.scale)", "user",
        gt=0.0, le=10.0)
    valve_area_factor: float = quantity(
        1.0, "-", "The model's valve area over the plant's (model.scale)", "user",
        gt=0.0, le=10.0)
    payload_kg: float | None = quantity(
        None, "kg", "Payload the model assumes; empty: the plant's (model.values)", "user",
        ge=0.0, le=100.0)


#: Each :class:`ModelControls` field as ``("scale" | "values", plant path)`` of ``[model]``.
MODEL_ENTRIES = {"viscous_friction_factor": ("scale", "muscle.viscous_friction_Ns"),
                 "valve_area_factor": ("scale", "valve.max_area_mm2"),
                 "payload_kg": ("values", "joint.payload_kg")}
#: What each entry is when absent (a factor of 1, the plant's own value).
MODEL_NEUTRAL = {"viscous_friction_factor": 1.0, "valve_area_factor": 1.0, "payload_kg": None}


def model_entry(data: dict, name: str):
    """The value of :class:`ModelControls` field ``name`` in scenario dict ``data``."""
    table, key = MODEL_ENTRIES[name]
    entries = lookup(data, f"model.{table}")
    if isinstance(entries, dict) and key in entries:
        return entries[key]
    return MODEL_NEUTRAL[name]


def set_model_entry(data: dict, name: str, value) -> None:
    """Write :class:`ModelControls` field ``name`` into ``data["model"]`` (removed when it
    is neutral, so that a scenario without mismatch stays without one)."""
    table, key = MODEL_ENTRIES[name]
    model = data.setdefault("model", {})
    entries = dict(model.get(table) or {})
    if value is None or value == MODEL_NEUTRAL[name]:
        entries.pop(key, None)
    else:
        entries[key] = value
    model[table] = entries


def model_controls(data: dict) -> list[NumberControl]:
    """Controls of :class:`ModelControls` (paths ``model.<field>``)."""
    return [number_control(ModelControls, name, "model", model_entry(data, name))
            for name in MODEL_ENTRIES]


#: The torque disturbance's fields that each of its kinds uses (the others are hidden).
TORQUE_FIELDS = {"none": (), "step": ("torque_Nm", "start_s"),
                 "pulse": ("torque_Nm", "start_s", "duration_s"),
                 "stance": ("torque_Nm", "start_s", "period_s", "stance_fraction")}

#: Controller fields never shown as gains: the kind (a chooser of its own), the sample rate
#: and the output limits (which the run's time step and the valve's range tie down).
CONTROLLER_HIDDEN = ("kind", "sample_rate_hz", "output_min", "output_max")


@dataclass(frozen=True)
class ControllerChoice:
    """A controller the page offers: its parameter set, scenario section and shown fields.

    ``fields`` are dotted names below ``section``: ``"kp_per_rad"``, or ``"pid.kp_per_rad"``
    for a field of a nested table.
    """

    label: str
    params: type[BaseModel]
    section: str
    fields: tuple[str, ...]


def numeric_fields(model: type[BaseModel], hidden=CONTROLLER_HIDDEN, prefix: str = ""):
    """Dotted names of the numeric fields of ``model``, nested parameter tables included."""
    names = []
    for name, info in model.model_fields.items():
        if name in hidden:
            continue
        annotation = info.annotation
        if isinstance(annotation, type) and issubclass(annotation, Params):
            names += numeric_fields(annotation, hidden, f"{prefix}{name}.")
        elif choices(model, name) is None and _is_number(annotation):
            names.append(f"{prefix}{name}")
    return tuple(names)


def _is_number(annotation) -> bool:
    """Whether a field holds a number (``float``, ``int``, or either or None), not a bool,
    a text or a table."""
    kinds = set(get_args(annotation) or (annotation,)) - {type(None)}
    return bool(kinds) and kinds <= {float, int}


def _controller_label(kind: str, params: type[BaseModel]) -> str:
    lines = (params.__doc__ or "").strip().splitlines()  # a class of yours may have none
    summary = lines[0].rstrip(".").replace("``", "") if lines else ""
    return f"{kind}: {summary}" if summary else kind


@dataclass(frozen=True)
class NumberControl:
    """One numeric scenario field as a control.

    ``low``/``high`` are the valid bounds (None: unbounded on that side) and
    ``low_open``/``high_open`` say whether the bound itself is excluded;
    ``slider_start``/``slider_end`` the span a slider covers, inside the valid range.
    """

    path: str  # dotted scenario path, e.g. "plant.muscle.radius_mm"
    label: str
    unit: str  # "-" when dimensionless
    description: str
    allowed: str  # e.g. "(0.0, 100.0] mm", the text `pamsim check` prints
    low: float | None
    high: float | None
    low_open: bool
    high_open: bool
    optional: bool  # the field may be empty (None)
    integer: bool  # the field holds whole numbers (a seed)
    slider_start: float
    slider_end: float
    step: float

    @property
    def title(self) -> str:
        """Label with the unit: ``"radius_mm [mm]"``."""
        return self.label if self.unit == "-" else f"{self.label} [{self.unit}]"

    def admits(self, value: float) -> bool:
        """Whether ``value`` lies in the valid range."""
        if not math.isfinite(value):
            return False
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return not (self.high is not None and
                    (value > self.high or (self.high_open and value == self.high)))


def _nice_step(span: float) -> float:
    """The power of ten at or below a thousandth of ``span``: the slider's step."""
    return 10.0 ** math.floor(math.log10(span / 1000.0)) if span > 0 else 1.0


def slider_span(model: type[BaseModel], name: str, value: float | None) -> tuple[float, float]:
    """The span ``(start, end)`` a slider covers for field ``name`` now at ``value``.

    A compact or signed valid range (supply pressure, braid angle, angles in degrees) is
    covered whole; a range open to large values (gains, friction, masses) from its
    lower bound to three times the value (or the default, where the value is 0).
    Always inside the valid range and always holding ``value``.
    """
    low, _, high, _ = bounds(model, name)
    default = model.model_fields[name].default
    known = [float(v) for v in (value, default) if isinstance(v, (int, float))
             and not isinstance(v, bool) and math.isfinite(v)
             and (low is None or v >= low) and (high is None or v <= high)]
    scale = max([abs(v) for v in known] + [0.0]) or 1.0
    if high is not None and low is not None and (low < 0.0 or high - low <= 10.0 * scale):
        return low, high  # compact or signed: the whole valid range
    start = low if low is not None else -3.0 * scale
    end = 3.0 * scale if high is None else min(high, 3.0 * scale)
    return min([start] + known[:1]), max([end] + known[:1])


def number_control(model: type[BaseModel], name: str, section: str,
                   value: float | None) -> NumberControl:
    """The control of field ``name`` of ``model`` (scenario section ``section``) at ``value``."""
    info = model.model_fields[name]
    unit = (info.json_schema_extra or {}).get("unit", "-")
    low, low_open, high, high_open = bounds(model, name)
    start, end = slider_span(model, name, value)
    step = _nice_step(end - start)
    if low_open and start == low:
        start += step  # the slider stays on valid values; the number box reaches the rest
    if high_open and end == high:
        end -= step
    digits = max(0, -math.floor(math.log10(step)))
    start, end = round(start, digits), round(end, digits)
    if low is not None and (start < low or (low_open and start <= low)):
        start = math.ceil((low + (step if low_open else 0.0)) / step) * step  # on the grid, inside
        start = round(start, digits)
    if high is not None and (end > high or (high_open and end >= high)):
        end = round(math.floor((high - (step if high_open else 0.0)) / step) * step, digits)
    return NumberControl(
        path=f"{section}.{name}", label=name, unit=unit, description=info.description or name,
        allowed=field_range(model, name), low=low, high=high, low_open=low_open,
        high_open=high_open, optional=_optional(info.annotation),
        integer=_integer(info.annotation), slider_start=start,
        slider_end=end, step=step)


def _integer(annotation) -> bool:
    return int in (annotation, *get_args(annotation))


def _optional(annotation) -> bool:
    return type(None) in get_args(annotation)


def choices(model: type[BaseModel], name: str) -> tuple[str, ...] | None:
    """The options of a ``Literal`` field (e.g. ``interpolation``), or None."""
    annotation = model.model_fields[name].annotation
    if getattr(annotation, "__origin__", None) is Literal:
        return tuple(str(a) for a in get_args(annotation))
    return None


def model_at(path: str) -> type[BaseModel]:
    """The parameter set of a scenario section: ``"plant.muscle"`` -> MuscleParams."""
    model: type[BaseModel] = Scenario
    for part in path.split("."):
        model = model.model_fields[part].annotation
    return model


def plant_controls(data: dict) -> list[NumberControl]:
    """Controls of :data:`PLANT_FIELDS` at the values of scenario dict ``data``."""
    return [number_control(model_at(section), name, section, lookup(data, f"{section}.{name}"))
            for section, name in PLANT_FIELDS]


def law_controls(data: dict) -> list[NumberControl]:
    """Controls of the static laws' coefficients (:data:`LAW_FIELDS`) not among
    :data:`PLANT_FIELDS` (the correction factor k is one of those)."""
    section = STATIC_LAW_PATH.rsplit(".", 1)[0]
    shown = {name for _, name in PLANT_FIELDS}
    return [number_control(model_at(section), name, section, lookup(data, f"{section}.{name}"))
            for name in LAW_FIELDS if name not in shown]


def simulation_controls(data: dict) -> list[NumberControl]:
    """Controls of :data:`SIMULATION_FIELDS`."""
    return [number_control(SimulationParams, name, section, lookup(data, f"{section}.{name}"))
            for section, name in SIMULATION_FIELDS]


def controller_choice(kind: str) -> ControllerChoice:
    """The page's entry for controller ``kind``: one of :data:`CONTROLLERS`, or a controller
    of your own named by its import path or a registered name
    (:mod:`pamsim.controllers.external`), with a control for each of its numeric fields."""
    if kind in CONTROLLERS:
        return CONTROLLERS[kind]
    from pamsim.controllers.external import params_class

    params = params_class(kind)
    return ControllerChoice(_controller_label(kind, params), params, "controller",
                            numeric_fields(params))


def controller_controls(kind: str, data: dict) -> list[NumberControl]:
    """Controls of controller ``kind`` (:func:`controller_choice`)."""
    choice = controller_choice(kind)
    controls = []
    for dotted in choice.fields:
        model, name = field_owner(choice.params, dotted)
        section = f"{choice.section}.{dotted}".rsplit(".", 1)[0]
        controls.append(number_control(model, name, section, lookup(data, f"{section}.{name}")))
    return controls


def disturbance_controls(data: dict) -> list[NumberControl]:
    """Numeric controls of every disturbance section (the torque's kind is a choice)."""
    return [number_control(model, name, section, lookup(data, f"{section}.{name}"))
            for section, model in DISTURBANCE_SECTIONS
            for name in numeric_fields(model, hidden=("kind",))]


def reference_fields(kind: str) -> list[str]:
    """Fields of reference ``kind`` the page shows (no file names)."""
    model = REFERENCE_KINDS[kind]
    return [n for n in model.model_fields if n not in REFERENCE_HIDDEN]


def reference_controls(kind: str, data: dict) -> list[NumberControl]:
    """Numeric controls of reference ``kind`` at the values of ``data["reference"]``."""
    model = REFERENCE_KINDS[kind]
    return [number_control(model, name, "reference", lookup(data, f"reference.{name}"))
            for name in reference_fields(kind) if choices(model, name) is None
            and model.model_fields[name].annotation is not bool]


def lookup(data: dict, path: str):
    """The value at dotted ``path`` of nested dict ``data`` (None where absent)."""
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def assign(data: dict, path: str, value) -> None:
    """Set dotted ``path`` of nested dict ``data`` to ``value`` in place."""
    *parents, last = path.split(".")
    node = data
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value



#: Every controller a knee scenario can name, by kind, in the engine's order (not those
#: written for another plant, as the leg's joint PID).
CONTROLLERS = {
    kind: ControllerChoice(
        "pid: PID (derivative on the measurement, filtered, anti-windup)" if kind == "pid"
        else _controller_label(kind, module.PARAMS), module.PARAMS, "controller",
        numeric_fields(module.PARAMS))
    for kind, module in controllers_for("knee").items()}
