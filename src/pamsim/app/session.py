"""One browser tab's state, without the page: the scenario being edited, its runs, its files.

A :class:`Session` keeps the scenario as the nested dict a TOML file would hold,
changes one dotted field at a time, and turns it into a run the way the command line
does: :func:`pamsim.scenarios.validate_scenario` (the same messages as ``pamsim check``),
then :meth:`pamsim.scenarios.Scenario.run` (the same ``simulate`` as ``pamsim run``).
Values from the browser are never trusted: anything, of any type, goes through that
validation, and the page's only reply to a bad value is the message. A session never
opens a file: a reference's data file is whatever the scenario the server was started
with named, and no control can change it.
"""
from __future__ import annotations

import copy
import dataclasses
import re
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError

from pamsim.app.air import AirUse, air_use
from pamsim.app.controls import (
    CONTROLLERS,
    LAW_FIELDS,
    MODEL_ENTRIES,
    REFERENCE_KINDS,
    STATIC_LAW_PATH,
    ModelControls,
    assign,
    law_fields_used,
    lookup,
    model_entry,
    set_model_entry,
)
from pamsim.checks.preflight import preflight
from pamsim.metrics import TrackingMetrics
from pamsim.params import BAR, STATIC_LAW_FIELDS, MuscleParams
from pamsim.run.result import SimulationResult
from pamsim.run.simulation import SimulationError
from pamsim.scenarios import ConfigError, Scenario, describe_error, dump_scenario, validate_scenario

#: Largest run the page simulates: control samples and physics steps. Beyond them a run takes
#: seconds and its plot megabytes; ``pamsim run`` has no such limit.
MAX_SAMPLES = 120_000
MAX_STEPS = 2_000_000

@dataclass(frozen=True)
class Run:
    """A finished run: the validated scenario, its result, metrics, air use and the warnings
    ``pamsim run`` prints for it (:func:`run_warnings`)."""

    number: int
    scenario: Scenario
    result: SimulationResult
    metrics: TrackingMetrics
    air: AirUse
    seconds: float  # wall time of validation and simulation [s]
    warnings: tuple[str, ...] = ()


def run_warnings(scenario: Scenario, result: SimulationResult) -> list[str]:
    """The warnings ``pamsim run`` prints for ``scenario`` and its ``result``, in its words and
    order: a reference beyond the joint's reach, then the loop's health (valve saturation,
    oscillation), from :mod:`pamsim.checks.diagnostics`."""
    from pamsim.checks.diagnostics import loop_health, reference_warnings

    return reference_warnings(scenario) + loop_health(result, scenario.controller).warnings()


@dataclass(frozen=True)
class Outcome:
    """What one evaluation gave: a run, or the problems that stopped it (each one line)."""

    run: Run | None
    problems: list[str] = field(default_factory=list)


#: The plotted signals, in display units (s, deg, bar absolute, -, N). ``command`` is the 5/3
#: valve's or the flexor's 3/3 valve's, ``command_extensor`` the extensor's 3/3 valve's (NaN,
#: drawn as nothing, with a 5/3 valve).
PLOT_COLUMNS = ("time_s", "theta_deg", "reference_deg", "error_deg", "p_flexor_bar",
                "p_extensor_bar", "command", "command_extensor", "force_flexor_N",
                "force_extensor_N")


#: The plots of the page and of its PNG, top to bottom: (y label, [(column, legend, colour)]).
PANELS = (
    ("knee angle [deg]", [("reference_deg", "reference", "#555555"),
                          ("theta_deg", "angle", "#1f77b4")]),
    ("error [deg]", [("error_deg", "error", "#d62728")]),
    ("pressure [bar abs]", [("p_flexor_bar", "flexor", "#d62728"),
                            ("p_extensor_bar", "extensor", "#2ca02c")]),
    ("valve command [-]", [("command", "5/3 or flexor 3/3", "#ff7f0e"),
                           ("command_extensor", "extensor 3/3", "#9467bd")]),
    ("muscle force [N]", [("force_flexor_N", "flexor", "#d62728"),
                          ("force_extensor_N", "extensor", "#2ca02c")]),
)
PINNED_COLOUR = "#999999"  # a pinned run: dashed, in grey, behind the current one


def plot_columns(result: SimulationResult) -> dict[str, np.ndarray]:
    """The signals of :data:`PLOT_COLUMNS` of a closed-loop run."""
    extensor = (result["command_extensor"] if result.two_valves
                else np.full(result.time.size, np.nan))
    values = (result.time, np.degrees(result["theta"]), np.degrees(result["reference"]),
              np.degrees(result["error"]), result["p_flexor"] / BAR, result["p_extensor"] / BAR,
              result["command"], extensor, result["force_flexor"], result["force_extensor"])
    return dict(zip(PLOT_COLUMNS, values, strict=True))


#: Spans a plot's time axis is cut into when thinned: each keeps every signal's extremes.
PLOT_SPANS = 250


def envelope_indices(signals, first: int, last: int, spans: int = PLOT_SPANS) -> np.ndarray:
    """Sample indices in ``[first, last]`` that keep the look of line plots of ``signals``.

    The window is cut into ``spans`` runs of consecutive samples; each keeps, for every
    signal, the index of its smallest and of its largest value, and the window keeps its
    ends, all in time order. A plot some hundreds of pixels wide then draws every peak,
    trough and step of a 10 s run at 1 kHz from a fraction of its samples, in one table
    for all lines; a window of at most ``2 spans`` samples is kept whole.
    """
    signals = [np.asarray(v) for v in signals]
    size_all = signals[0].size
    first, last = max(0, int(first)), min(size_all - 1, int(last))
    count = last - first + 1
    if count <= 2 * spans:
        return np.arange(first, last + 1)
    size = -(-count // spans)  # samples per span, rounded up
    offsets = first + size * np.arange(spans)
    picks = [np.array([first, last])]
    for values in signals:
        window = values[first:last + 1]
        blocks = np.concatenate([window, np.full(size * spans - count, window[-1])])
        blocks = blocks.reshape(spans, size)
        picks += [offsets + np.argmin(blocks, axis=1), offsets + np.argmax(blocks, axis=1)]
    return np.unique(np.minimum(np.concatenate(picks), last))


def plot_data(columns: dict[str, np.ndarray], window: tuple[float, float] | None = None,
              spans: int = PLOT_SPANS) -> dict[str, np.ndarray]:
    """The plotted signals at the samples :func:`envelope_indices` keeps.

    ``window`` is the visible time span [s] (None: the whole run); one sample beyond each
    of its ends is kept, so that lines run to the edges of the plot.
    """
    time = columns["time_s"]
    if window is None:
        first, last = 0, time.size - 1
    else:
        first = int(np.searchsorted(time, window[0], side="left")) - 1
        last = int(np.searchsorted(time, window[1], side="right"))
    keep = envelope_indices([v for k, v in columns.items()
                             if k != "time_s" and not np.isnan(v[0])], first, last, spans)
    return {name: values[keep] for name, values in columns.items()}


def run_size_problem(scenario: Scenario) -> str | None:
    """Why the page will not run ``scenario`` (too many samples or steps), or None."""
    s, c = scenario.simulation, scenario.controller
    samples = s.duration_s * c.sample_rate_hz
    steps = s.duration_s / s.time_step_s
    if samples > MAX_SAMPLES:
        return (f"simulation.duration_s = {s.duration_s!r}: the page runs at most {MAX_SAMPLES} "
                f"control samples (duration_s x controller.sample_rate_hz = {samples:.6g}); "
                "use `pamsim run` for longer runs")
    if steps > MAX_STEPS:
        return (f"simulation.duration_s = {s.duration_s!r}: the page runs at most {MAX_STEPS} "
                f"physics steps (duration_s / time_step_s = {steps:.6g}); use `pamsim run` "
                "for longer runs")
    return None


def file_stem(name: str) -> str:
    """A download file name from a scenario name: letters, digits, ``-`` and ``_`` only."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")[:60] or "scenario"


class RunBook:
    """A tab's runs: the :attr:`current` one, numbered as they are accepted. A session defines
    ``snapshot()`` (the scenario dict to run) and ``compute(data)`` (its evaluation)."""

    current = None
    _runs = 0

    def accept(self, outcome: Outcome) -> Outcome:
        """Make a computed run the :attr:`current` one, numbered; problems pass through."""
        if outcome.run is None:
            return outcome
        self._runs += 1
        self.current = dataclasses.replace(outcome.run, number=self._runs)
        return Outcome(self.current)

    def evaluate(self) -> Outcome:
        """Validate and simulate the edited scenario; on success it becomes :attr:`current`."""
        return self.accept(self.compute(self.snapshot()))

    def require_run(self):
        if self.current is None:
            raise ValueError("no valid run yet: correct the scenario first")
        return self.current


class Session(RunBook):
    """The scenario a tab edits, its last valid run and its pinned run.

    Parameters
    ----------
    scenario : Scenario
        Where the tab starts (the one ``pamsim app`` was given).
    """

    def __init__(self, scenario: Scenario):
        self.start = scenario
        self.data = scenario.model_dump()
        self._controllers = {self.controller: copy.deepcopy(self.data["controller"])}
        #: The kinds the page offers: pamsim's, and the scenario's own if it is not one.
        self.controller_kinds = tuple(CONTROLLERS) + (
            (self.controller,) if self.controller not in CONTROLLERS else ())
        kind = scenario.reference.kind
        self.reference_kinds = tuple(k for k in REFERENCE_KINDS if k != "table" or kind == "table")
        self._references = {kind: copy.deepcopy(self.data["reference"])}
        self.current: Run | None = None
        self.pinned: Run | None = None
        self._runs = 0

    @property
    def controller(self) -> str:
        """Kind of the controller being edited (a key of ``CONTROLLERS``)."""
        return self.data["controller"]["kind"]

    @property
    def reference_kind(self) -> str:
        """Kind of the reference being edited."""
        return self.data["reference"]["kind"]

    def value(self, path: str):
        """The value at a dotted scenario path (None where empty); ``model.<field>`` of
        :class:`~pamsim.app.controls.ModelControls` read from the ``[model]`` entries."""
        if path.startswith("model.") and path[6:] in MODEL_ENTRIES:
            return model_entry(self.data, path[6:])
        return lookup(self.data, path)

    def set_value(self, path: str, value) -> None:
        """Set a dotted scenario path to ``value`` (validated by :meth:`evaluate`, not here)."""
        if not isinstance(path, str) or not path or path.split(".")[0] not in Scenario.model_fields:
            raise ValueError(f"unknown scenario field {path!r}")
        if path.startswith("reference.") and path.split(".", 1)[1] in ("kind", "file"):
            raise ValueError(f"{path} is chosen with the reference kind, not set")
        if path == "controller.kind":
            raise ValueError(f"{path} is chosen with the controller, not set")
        if path.startswith("model."):
            name = path[6:]
            if name not in MODEL_ENTRIES:
                raise ValueError(f"unknown scenario field {path!r}")
            try:  # the control's own range (the [model] tables take any factor or value)
                ModelControls.model_validate({name: value})
            except ValidationError as error:
                raise ValueError("model." + describe_error(error.errors()[0], ModelControls)
                                 ) from None
            set_model_entry(self.data, name, value)
            return
        assign(self.data, path, value)
        if path == STATIC_LAW_PATH and value in STATIC_LAW_FIELDS:
            # the other laws' coefficients go back to their defaults: a muscle may not hold them
            muscle = lookup(self.data, STATIC_LAW_PATH.rsplit(".", 1)[0])
            fields = MuscleParams.model_fields
            for name in set(LAW_FIELDS) - law_fields_used(value):
                if isinstance(muscle, dict) and name in muscle:
                    muscle[name] = fields[name].default
        if path.startswith("reference."):
            self._references[self.reference_kind] = copy.deepcopy(self.data["reference"])
        if path.startswith("controller."):
            self._controllers[self.controller] = copy.deepcopy(self.data["controller"])

    def set_reference_kind(self, kind) -> None:
        """Switch the reference shape, keeping what was set for each shape in this tab."""
        if kind not in self.reference_kinds:
            raise ValueError(f"reference kind must be one of {', '.join(self.reference_kinds)}; "
                             f"got {kind!r}")
        if kind not in self._references:
            self._references[kind] = REFERENCE_KINDS[kind]().model_dump()
        self.data["reference"] = copy.deepcopy(self._references[kind])

    def set_controller(self, kind) -> None:
        """Choose the controller (a key of :data:`~pamsim.app.controls.CONTROLLERS`).

        A kind starts from its own defaults; what was set for each kind in this tab is kept.
        """
        if not isinstance(kind, str) or kind not in self.controller_kinds:
            raise ValueError(f"controller must be one of {', '.join(self.controller_kinds)}; "
                             f"got {kind!r}")
        if kind not in self._controllers:  # pamsim's: a scenario's own is there from the start
            self._controllers[kind] = CONTROLLERS[kind].params().model_dump()
        self.data["controller"] = copy.deepcopy(self._controllers[kind])

    def validate(self) -> Scenario:
        """The edited scenario, validated; raises ConfigError with every problem."""
        return validate_scenario(self.snapshot(), source="(this page)")

    def snapshot(self) -> dict:
        """A copy of the edited scenario, for :meth:`compute` to work on."""
        return copy.deepcopy(self.data)

    @staticmethod
    def compute(data: dict) -> Outcome:
        """Validate and simulate scenario dict ``data``; changes no session (any thread).

        The run it returns is numbered 0 until :meth:`accept` takes it.
        """
        started = time.perf_counter()
        try:
            scenario = validate_scenario(data, source="(this page)")
        except ConfigError as error:
            return Outcome(None, list(error.problems))
        problem = run_size_problem(scenario)
        if problem:
            return Outcome(None, [problem])
        try:  # what pamsim check and pamsim run refuse before integrating, in their words
            preflight(scenario, "(this page)")
        except ConfigError as error:
            return Outcome(None, list(error.problems))
        try:
            result = scenario.run()
            metrics = result.metrics()
        except (SimulationError, ValueError) as error:
            return Outcome(None, [str(error)])
        seconds = time.perf_counter() - started
        return Outcome(Run(0, scenario, result, metrics, air_use(result), seconds,
                           tuple(run_warnings(scenario, result))))

    def pin(self) -> Run | None:
        """Keep the current run to compare the next ones against."""
        self.pinned = self.current
        return self.pinned

    def unpin(self) -> None:
        """Drop the pinned run."""
        self.pinned = None

    # The three downloads: produced in memory from the current run, never from a file.

    def scenario_toml(self) -> tuple[str, str]:
        """``(file name, text)`` of the current run's scenario, every parameter written out."""
        run = self.require_run()
        return f"{file_stem(run.scenario.name)}.toml", dump_scenario(run.scenario)

    def timeseries_csv(self) -> tuple[str, str]:
        """``(file name, text)``: the current run's signals, as ``pamsim run`` writes them."""
        run = self.require_run()
        text = run.result.to_pandas().to_csv(index=False, float_format="%.9g")
        return f"{file_stem(run.scenario.name)}_timeseries.csv", text

def metric_texts(run: Run | None) -> dict[str, str]:
    """The metrics as the page shows them, by row: RMSE, max error, NRMSE, air use."""
    if run is None:
        return {"rmse": "", "max_error": "", "nrmse": "", "air": ""}
    m = run.metrics
    return {"rmse": f"{m.rmse_deg:.3f}", "max_error": f"{m.mae_deg:.3f}",
            "nrmse": "n/a" if m.nrmse_pct is None else f"{m.nrmse_pct:.3f}",
            "air": f"{run.air.total_normal_litres:.2f}"}


def problem_target(problem: str, paths) -> str | None:
    """The control a problem line is about, so the page can show it there (None: general).

    A line starts with the dotted location of its field (``plant.muscle.radius_mm = 0.0:
    out of range...``), or with a section followed by the field it names (``plant:
    joint.initial_contraction must be...``, ``reference: high_deg (...) must exceed
    low_deg``); the first field a line names is the one it is shown at.
    """
    location = problem.split(":", 1)[0].split(" = ", 1)[0].strip()
    paths = list(paths)
    if location in paths:
        return location
    rest = problem[len(location):]
    named = []
    for path in paths:
        if path.startswith(location + "."):
            found = re.search(rf"(?<![\w.]){re.escape(path[len(location) + 1:])}\b", rest)
            if found:
                named.append((found.start(), path))
    if named:
        return min(named)[1]
    if location == "model":  # the controller's model: at the control of the entry it names
        for name, (_, plant_path) in MODEL_ENTRIES.items():
            if f"model.{name}" in paths and re.search(rf"(?<![\w.]){re.escape(plant_path)}\b",
                                                      rest):
                return f"model.{name}"
    # a line that names a field anywhere, e.g. "controller kind 'stiffness' needs
    # plant.valve.layout = '3/3-pair'": shown at the first field it names
    anywhere = [(found.start(), path) for path in paths
                if (found := re.search(rf"(?<![\w.]){re.escape(path)}(?![\w.])", problem))]
    return min(anywhere)[1] if anywhere else None
