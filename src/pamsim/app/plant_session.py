"""One browser tab's state for a plant scenario (the leg, or a plant of your own), without the
page: the scenario being edited, its runs, its files, its signals and its poses.

A :class:`PlantSession` is the :class:`~pamsim.app.session.Session` of a plant scenario
(:mod:`pamsim.scenarios.plant`): the scenario as the nested tables of its file, changed one
dotted field at a time (``plant.pneumatics.supply_pressure_bar_abs``,
``plant.pairs.0.valve.max_area_mm2``, ``reference.q_knee.stride_s``), validated as
``pamsim check`` validates the file and run as ``pamsim run`` runs it. What the page offers
of the plant is the plant module's choice (``PAGE_FIELDS``, dotted paths below
``[plant]``, ``*`` standing for each item of a list such as the leg's pairs); a plant that
names none offers the numbers and switches of its parameter set's top level. Values from the
browser are never trusted: only the fields the page shows can be set, each through that
validation; no control names a file.

Plain Python (no Bokeh), so that it can be tested on its own.
"""
from __future__ import annotations

import copy
import io
import time
import typing
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel

from pamsim.app.controls import _controller_label, numeric_fields
from pamsim.app.session import Outcome, RunBook, file_stem, run_size_problem
from pamsim.config_io import ConfigError
from pamsim.run.simulation import SimulationError
from pamsim.shapes import (
    ConstantShape,
    GaitShape,
    SineShape,
    SquareShape,
    TableShape,
    TriangleShape,
)
from pamsim.units import BAR

#: The shapes a coordinate's reference may take on the page (``table`` only for a coordinate
#: whose reference the started scenario gives as a table: the page never takes a file name).
SHAPES = {"constant": ConstantShape, "square": SquareShape, "triangle": TriangleShape,
          "sine": SineShape, "gait": GaitShape, "table": TableShape}
#: Fields of a shape never shown as controls: the shape itself, data files, their columns and
#: the sign a column is read with (a file's convention, not a value to slide).
SHAPE_HIDDEN = ("kind", "file", "column", "sign")
#: Frames per second of the stick figure's animation.
POSE_FPS = 25.0
#: Sections of a plant scenario the page changes.
SECTIONS = ("plant", "controller", "reference", "simulation")


@dataclass(frozen=True)
class PlantRun:
    """A finished run: the validated scenario, its result and metrics (each tracked
    coordinate's and their aggregate), the air drawn from the supply [NL] (None for a plant
    that declares no rule for it) and the wall time of validation and simulation [s]."""

    number: int
    scenario: typing.Any  # PlantScenario
    result: typing.Any  # SimulationResult
    metrics: typing.Any  # PlantMetrics
    air_NL: float | None
    seconds: float


# ------------------------------------------------------------------ dotted paths with lists


def lookup(data, path: str):
    """The value at dotted ``path`` of nested dicts and lists (a list item by its index);
    None where absent."""
    node = data
    for part in path.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def assign(data: dict, path: str, value) -> None:
    """Set dotted ``path`` of nested dicts and lists to ``value`` in place (tables on the way
    are made; a list item must exist)."""
    *parents, last = path.split(".")
    node = data
    for part in parents:
        if isinstance(node, list):
            node = node[int(part)]
        else:
            node = node.setdefault(part, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def field_model(root: type[BaseModel], dotted: str) -> tuple[type[BaseModel], str]:
    """``(parameter set, field name)`` of dotted field ``dotted`` below ``root``, through
    nested parameter sets, optional ones and lists of them (an index part)."""
    *tables, name = dotted.split(".")
    model = root
    for part in tables:
        if part.isdigit():
            continue  # the item of a list: the list's item type was taken with its field
        annotation = model.model_fields[part].annotation
        model = _params_in(annotation)
        if model is None:
            raise KeyError(f"{dotted}: {part} is not a table of parameters")
    return model, name


def _params_in(annotation) -> type[BaseModel] | None:
    """The parameter set an annotation holds: itself, of ``X | None``, of ``tuple[X, ...]``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _params_in(arg)
        if found is not None:
            return found
    return None


def plant_fields(plant: BaseModel, module) -> tuple[str, ...]:
    """The plant's fields the page shows, dotted below ``[plant]``: the module's
    ``PAGE_FIELDS`` with ``*`` expanded to each item of its list, else the numbers and
    switches of the parameter set's top level."""
    patterns = getattr(module, "PAGE_FIELDS", None)
    if patterns is None:
        return tuple(name for name, info in type(plant).model_fields.items()
                     if name != "kind" and _is_number_or_switch(info.annotation))
    paths = []
    for pattern in patterns:
        head, star, tail = pattern.partition(".*.")
        if not star:
            paths.append(pattern)
            continue
        items = lookup(plant.model_dump(), head) or []
        paths += [f"{head}.{k}.{tail}" for k in range(len(items))]
    return tuple(paths)


def _is_number_or_switch(annotation) -> bool:
    kinds = set(typing.get_args(annotation) or (annotation,)) - {type(None)}
    return bool(kinds) and kinds <= {float, int, bool}


def shape_fields(kind: str) -> tuple[str, ...]:
    """Fields of shape ``kind`` the page shows."""
    return tuple(n for n in SHAPES[kind].model_fields if n not in SHAPE_HIDDEN)


# ------------------------------------------------------------------ signals and poses


def plot_columns(result) -> dict[str, np.ndarray]:
    """The plotted signals of a plant run, in display units: ``time_s``; per tracked
    coordinate ``<name>``, ``reference_<name>`` and ``error_<name>`` in its display unit; the
    pressures [bar abs] (states in Pa) and forces [N] (outputs in N) that change during the
    run (a pair the plant does not have holds the atmosphere: not shown); the valve commands
    [-] the plant takes."""
    from pamsim.run.result import tracking_names

    spec = result.spec
    columns = {"time_s": np.asarray(result.time)}
    for tracked, (reference, error) in zip(spec.tracked, tracking_names(spec)):
        scale = tracked.display_scale
        columns[tracked.name] = scale * result[tracked.name]
        columns[f"reference_{tracked.name}"] = scale * result[reference]
        columns[f"error_{tracked.name}"] = scale * result[error]
    for signal in spec.states:
        if signal.unit == "Pa" and np.ptp(result[signal.name]) > 0.0:
            columns[signal.name] = result[signal.name] / BAR
    for name in result.names:
        if name in {c.name for c in spec.commands}:
            columns[name] = np.asarray(result[name])
    for signal in spec.outputs:
        if signal.unit == "N" and np.ptp(result[signal.name]) > 0.0:
            columns[signal.name] = np.asarray(result[signal.name])
    return columns


def panels(spec, columns: dict, labels: dict[str, str]) -> list[tuple[str, list[tuple[str, str]]]]:
    """The plots of the page, top to bottom: ``(y label, [(column, legend)])``: each tracked
    coordinate with its reference, the errors, pressures, valve commands and forces."""
    out = [(f"{t.name} [{t.display_unit}]", [(f"reference_{t.name}", "reference"),
                                             (t.name, "response")]) for t in spec.tracked]
    units = {t.display_unit for t in spec.tracked}
    unit = units.pop() if len(units) == 1 else "display unit"
    out.append((f"error [{unit}]", [(f"error_{t.name}", labels.get(t.name, t.name))
                                    for t in spec.tracked]))
    groups = (("pressure [bar abs]", {s.name for s in spec.states if s.unit == "Pa"}),
              ("valve command [-]", {c.name for c in spec.commands}),
              ("muscle force [N]", {s.name for s in spec.outputs if s.unit == "N"}))
    for ylabel, names in groups:
        lines = [(c, labels.get(c, c)) for c in columns if c in names]
        if lines:
            out.append((ylabel, lines))
    return out


def signal_labels(scenario) -> dict[str, str]:
    """Legend labels of the plant's signals (its module's ``signal_labels(params)``, e.g. the
    leg's pair names), by signal name; a signal without one is shown by its name."""
    from pamsim.run.simulation import plant_module_of

    hook = getattr(plant_module_of(scenario.plant), "signal_labels", None)
    return dict(hook(scenario.plant)) if hook is not None else {}


def pose_frames(result, fps: float = POSE_FPS) -> dict[str, list] | None:
    """The stick figure at ``fps`` frames per second over the run, and the reference's pose
    beside it, from the plant module's ``pose_points(p, states)`` (points of the mechanism
    in the plane [m], shape (n, k, 2)); None for a plant that draws none.

    Each frame is the state at the last control instant at or before its time; the
    reference's pose is that state with each tracked coordinate at its reference. Returns
    ``{"t": times [s] (n,), "x", "y", "rx", "ry": coordinates [m], (n, k)}``: the figure's
    points, then the reference's.
    """
    hook = getattr(result._plant, "pose_points", None)
    if hook is None or result.reference is None:
        return None
    times = np.arange(0.0, float(result.time[-1]) + 0.5 / fps, 1.0 / fps)
    index = np.clip(np.searchsorted(result.time, times + 1e-12, side="right") - 1, 0,
                    result.time.size - 1)
    states = np.array(result.states[index], dtype=np.float64)
    ghost = states.copy()
    reference = result.reference.reshape(result.time.size, -1)[index]
    for c, tracked in enumerate(result.spec.tracked):
        ghost[:, tracked.state] = reference[:, c]
    points, shadow = hook(result.params, states), hook(result.params, ghost)
    return {"t": times, "x": points[..., 0], "y": points[..., 1], "rx": shadow[..., 0],
            "ry": shadow[..., 1]}


def figure_extent(frames: dict) -> tuple[float, float, float, float]:
    """``(x0, x1, y0, y1)`` [m] that holds every pose of ``frames`` with a margin."""
    xs = np.concatenate([np.ravel(frames[k]) for k in ("x", "rx")])
    ys = np.concatenate([np.ravel(frames[k]) for k in ("y", "ry")])
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    if xs.size == 0 or ys.size == 0:
        return -1.0, 1.0, -1.0, 1.0
    span = max(float(np.ptp(xs)), float(np.ptp(ys)), 1e-3)
    margin = 0.08 * span
    return (float(xs.min()) - margin, float(xs.max()) + margin,
            float(ys.min()) - margin, float(ys.max()) + margin)


# ------------------------------------------------------------------ the session


class PlantSession(RunBook):
    """The plant scenario a tab edits and its last valid run.

    Parameters
    ----------
    scenario : PlantScenario
        Where the tab starts (the one ``pamsim app`` was given).
    """

    def __init__(self, scenario):
        from pamsim.controllers import controllers_for, fit_problem
        from pamsim.run.simulation import plant_module_of

        self.start = scenario
        self.spec = scenario.spec
        self.module = plant_module_of(scenario.plant)
        self.data = scenario.table()
        self.coordinates = tuple(t.name for t in self.spec.tracked)
        fitting = {kind: m for kind, m in controllers_for(self.spec.kind).items()
                   if fit_problem(m, self.spec) is None}
        self.controller_modules = fitting
        kind = self.controller
        #: The controllers the page offers: those that fit the plant, and the scenario's own.
        self.controller_kinds = tuple(fitting) + (() if kind in fitting else (kind,))
        self._controllers = {kind: copy.deepcopy(self.data["controller"])}
        self._references = {(c, self.data["reference"][c]["kind"]):
                            copy.deepcopy(self.data["reference"][c]) for c in self.coordinates}
        self.plant_paths = tuple(f"plant.{p}" for p in plant_fields(scenario.plant, self.module))
        self.current: PlantRun | None = None
        self._runs = 0

    @property
    def controller(self) -> str:
        """Kind of the controller being edited, as the scenario names it."""
        return self.data["controller"]["kind"]

    def reference_kind(self, coordinate: str) -> str:
        """Shape of ``coordinate``'s reference."""
        return self.data["reference"][coordinate]["kind"]

    def reference_kinds(self, coordinate: str) -> tuple[str, ...]:
        """Shapes ``coordinate`` may take (``table`` only if it started as one)."""
        started = self.start.reference[coordinate].kind
        return tuple(k for k in SHAPES if k != "table" or started == "table")

    def controller_params(self, kind: str | None = None) -> type[BaseModel]:
        """Parameter set of controller ``kind`` (default: the one being edited)."""
        kind = self.controller if kind is None else kind
        if kind in self.controller_modules:
            return self.controller_modules[kind].PARAMS
        from pamsim.controllers.external import params_class

        return params_class(kind)

    def controller_label(self, kind: str) -> str:
        """``kind: first line of its parameter set's docstring``."""
        return _controller_label(kind, self.controller_params(kind))

    def controller_paths(self) -> tuple[str, ...]:
        """The shown fields of the controller being edited (``controller.hip.kp_per_rad``)."""
        return tuple(f"controller.{name}" for name in numeric_fields(self.controller_params()))

    def reference_paths(self, coordinate: str) -> tuple[str, ...]:
        """The shown fields of ``coordinate``'s reference."""
        return tuple(f"reference.{coordinate}.{name}"
                     for name in shape_fields(self.reference_kind(coordinate)))

    def owner(self, path: str) -> tuple[type[BaseModel], str]:
        """``(parameter set, field)`` of a shown field's path."""
        section, rest = path.split(".", 1)
        if section == "plant":
            return field_model(type(self.start.plant), rest)
        if section == "controller":
            return field_model(self.controller_params(), rest)
        if section == "reference":
            coordinate, name = rest.split(".", 1)
            return SHAPES[self.reference_kind(coordinate)], name
        from pamsim.params import SimulationParams

        return field_model(SimulationParams, rest)

    def settable(self) -> set[str]:
        """Every path a control of the page now sets."""
        paths = set(self.plant_paths) | set(self.controller_paths()) | {"simulation.duration_s"}
        for coordinate in self.coordinates:
            paths |= set(self.reference_paths(coordinate))
        return paths

    def value(self, path: str):
        """The value at a dotted scenario path (None where empty)."""
        return lookup(self.data, path)

    def set_value(self, path: str, value) -> None:
        """Set a shown field to ``value`` (validated by :meth:`evaluate`, not here)."""
        if not isinstance(path, str) or path not in self.settable():
            raise ValueError(f"unknown scenario field {path!r}: the page sets only the fields "
                             "it shows")
        assign(self.data, path, value)
        if path.startswith("reference."):
            coordinate = path.split(".")[1]
            self._references[(coordinate, self.reference_kind(coordinate))] = copy.deepcopy(
                self.data["reference"][coordinate])
        if path.startswith("controller."):
            self._controllers[self.controller] = copy.deepcopy(self.data["controller"])

    def set_reference_kind(self, coordinate, kind) -> None:
        """Switch ``coordinate``'s shape, keeping what was set for each shape in this tab; a
        new shape starts from its defaults, a periodic one around the coordinate's current
        reference (its first value, to its peak)."""
        if coordinate not in self.coordinates:
            raise ValueError(f"unknown coordinate {coordinate!r}; the plant tracks "
                             f"{', '.join(self.coordinates)}")
        if kind not in self.reference_kinds(coordinate):
            raise ValueError(f"reference.{coordinate}: kind must be one of "
                             f"{', '.join(self.reference_kinds(coordinate))}; got {kind!r}")
        key = (coordinate, kind)
        if key not in self._references:
            self._references[key] = self._new_shape(coordinate, kind)
        self.data["reference"][coordinate] = copy.deepcopy(self._references[key])

    def _new_shape(self, coordinate: str, kind: str) -> dict:
        """A shape's defaults, a periodic or constant one set over the coordinate's present
        reference's range (so that a joint is not sent outside its reach by a default)."""
        shape = SHAPES[kind]().model_dump()
        try:
            current = self.start.references()
            index = self.coordinates.index(coordinate)
            samples = current.rows(np.linspace(0.0, 10.0, 2001))[:, 3 * index]
            scale = self.spec.tracked[index].display_scale
            low, high = float(scale * samples.min()), float(scale * samples.max())
        except (ValueError, KeyError):
            return shape
        if kind == "constant":
            shape["value"] = round(0.5 * (low + high), 3)
        elif "low" in shape and high > low:
            shape["low"], shape["high"] = round(low, 3), round(high, 3)
        return shape

    def set_controller(self, kind) -> None:
        """Choose the controller; a kind starts from its defaults, what was set for each kind
        in this tab is kept."""
        if not isinstance(kind, str) or kind not in self.controller_kinds:
            raise ValueError(f"controller must be one of {', '.join(self.controller_kinds)}; "
                             f"got {kind!r}")
        if kind not in self._controllers:
            self._controllers[kind] = self.controller_params(kind)().model_dump(mode="json")
        self.data["controller"] = copy.deepcopy(self._controllers[kind])

    def snapshot(self) -> dict:
        """A copy of the edited scenario, for :meth:`compute` to work on."""
        return copy.deepcopy(self.data)

    @staticmethod
    def compute(data: dict) -> Outcome:
        """Validate and simulate plant scenario dict ``data`` (any thread); the run is
        numbered 0 until :meth:`accept` takes it."""
        from pamsim.checks.preflight import preflight_plant
        from pamsim.scenarios.plant import validate_plant_scenario

        started = time.perf_counter()
        try:
            scenario = validate_plant_scenario(data, source="(this page)")
        except ConfigError as error:
            return Outcome(None, list(error.problems))
        problem = run_size_problem(scenario)
        if problem:
            return Outcome(None, [problem])
        try:
            preflight_plant(scenario, "(this page)")
        except ConfigError as error:
            return Outcome(None, list(error.problems))
        try:
            result = scenario.run()
            metrics = result.metrics()
        except (SimulationError, ValueError) as error:
            return Outcome(None, [str(error)])
        air = result.air_drawn()
        if air is not None:
            from pamsim.app.air import KG_PER_NORMAL_LITRE

            air = float(np.sum(air)) / KG_PER_NORMAL_LITRE
        return Outcome(PlantRun(0, scenario, result, metrics, air,
                                time.perf_counter() - started))

    # the downloads: made in memory from the current run, never from a file

    def scenario_toml(self) -> tuple[str, str]:
        """``(file name, text)`` of the current run's scenario, every parameter written out."""
        from pamsim.scenarios.plant import dump_plant_scenario

        run = self.require_run()
        return f"{file_stem(run.scenario.name)}.toml", dump_plant_scenario(run.scenario)

    def timeseries_csv(self) -> tuple[str, str]:
        """``(file name, text)``: the current run's signals, as ``pamsim run`` writes them."""
        run = self.require_run()
        return f"{file_stem(run.scenario.name)}_timeseries.csv", run.result.csv_text()

    def figure_png(self) -> tuple[str, bytes]:
        """``(file name, PNG bytes)``: the figure ``pamsim run`` writes for the current run."""
        run = self.require_run()
        buffer = io.BytesIO()
        figure = run.result.plot(title=f"{run.scenario.name}: NRMSE "
                                       f"{run.metrics.nrmse_text()}")
        figure.savefig(buffer, format="png", dpi=110)
        return f"{file_stem(run.scenario.name)}.png", buffer.getvalue()


def evaluate(data: dict) -> tuple[Outcome, dict | None]:
    """A run of plant scenario dict ``data`` (:meth:`PlantSession.compute`), its plotted
    signals (:func:`plot_columns`) and, for a plant that draws its stick figure, its poses
    (:func:`pose_frames`, keys prefixed ``pose_``): what a worker thread hands the page."""
    outcome = PlantSession.compute(data)
    if outcome.run is None:
        return outcome, None
    columns = plot_columns(outcome.run.result)
    frames = pose_frames(outcome.run.result)
    if frames is not None:
        columns.update({f"pose_{key}": values for key, values in frames.items()})
    return outcome, columns


def metric_rows(run: PlantRun | None, coordinates) -> list[tuple[str, str, str, str]]:
    """The metrics table's rows: ``(coordinate, RMSE, max |e|, NRMSE [%])`` per tracked
    coordinate (with its unit) and ``all`` (their aggregate)."""
    if run is None:
        return [(c, "", "", "") for c in (*coordinates, "all")]
    m = run.metrics
    rows = []
    for name, c in m.coordinates.items():
        rows.append((f"{name} [{c.unit}]", f"{c.rmse:.3f}", f"{c.max_abs_error:.3f}",
                     "n/a" if c.nrmse_pct is None else f"{c.nrmse_pct:.3f}"))
    unit = f" [{m.unit}]" if m.unit else ""
    rows.append((f"all{unit}", f"{m.rmse:.3f}", f"{m.max_abs_error:.3f}",
                 "n/a" if m.nrmse_pct is None else f"{m.nrmse_pct:.3f}"))
    return rows

