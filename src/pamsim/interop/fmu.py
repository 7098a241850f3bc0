"""The knee as an FMI 2.0 co-simulation FMU, built with pythonfmu (the ``fmi`` extra).

:func:`export_fmu` packs a scenario's plant into ``knee.fmu``; ``pamsim export-fmu
SCENARIO --out knee.fmu`` is the same from the command line. The FMU runs pamsim
itself: every ``fmi2DoStep`` integrates the plant over the communication step with
pamsim's compiled loop (:func:`pamsim.engine.loop.advance_batch`, the inputs held
over the step as the table controller holds a recorded command), in the fewest
equal steps no longer than ``simulation.time_step_s``, as
:func:`pamsim.run.open_loop.simulate_open_loop` integrates a recorded command. So the
FMU needs a Python with pamsim installed (and, in a host that is not itself Python,
that Python's ``libpython`` loadable: see the README).

Variables (names are the scenario's dotted paths or carry their unit, and every
one declares its unit):

parameters (fixed)
    Every number of the scenario's ``[plant...]`` tables that has a value (an empty
    one, such as a derived inertia, stays derived), ``start.angle_deg``,
    ``start.mean_gauge_pressure_bar`` and ``simulation.time_step_s``. They are
    validated together at ``fmi2ExitInitializationMode``, with the scenario's
    messages (field, unit, allowed range); the valve's layout and flow law are
    fixed at export.
inputs
    ``command`` (the 5/3 valve) or ``command_flexor`` and ``command_extensor`` (a
    3/3 pair), in [-1, 1] (clipped); ``external_torque_Nm``, added to the plant's
    own ``joint.external_torque_Nm`` [N m].
outputs
    ``angle_deg``, ``rate_deg_s``, ``p_flexor_bar_abs``, ``p_extensor_bar_abs``,
    ``force_flexor_N``, ``force_extensor_N`` and ``air_used_NL``: the air drawn
    from the supply since the start [normal litres, ISO 8778], counted step by step
    as :mod:`pamsim.app.air` counts it (each muscle's net inflow while the valve
    connects it to the supply).

The run starts at rest at ``start.angle_deg`` under the plant's own load (the input
torque acts from t = 0 on). A model failure (a non-finite state, a pressure outside
(0, supply], a stretched muscle) makes ``fmi2DoStep`` return ``fmi2Discard`` with
the reason logged; an invalid parameter makes ``fmi2ExitInitializationMode`` fail
with the message (pythonfmu reports a Python exception as ``fmi2Fatal``).
"""
from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.builder import FmuBuilder
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from pamsim import __version__
from pamsim.controllers import table
from pamsim.engine.dispatch import kernel
from pamsim.interop.air import supply_draw
from pamsim.io import atomic_write, json_text
from pamsim.params import BAR
from pamsim.plants import knee
from pamsim.run.simulation import WHOLE_STEP_TOLERANCE, equilibrium_state, resolve_method
from pamsim.scenarios import ConfigError, Scenario, validate_scenario
from pamsim.units import ANR_DENSITY, DEG, normal_litres

#: Name of the FMU's model (and of its binaries) and of the scenario file it carries.
MODEL_NAME = "PamsimKnee"
SCENARIO_FILE = "pamsim_scenario.json"  # JSON: derived values (inertia) stay derived
SCRIPT = "pamsim_knee"

#: FMI units of the units pamsim writes: SI base-unit exponents and the factor to SI.
UNITS = {
    "m": ({"m": 1}, 1.0), "mm": ({"m": 1}, 1e-3), "mm^2": ({"m": 2}, 1e-6),
    "deg": ({"rad": 1}, DEG), "deg/s": ({"rad": 1, "s": -1}, DEG),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0), "N s": ({"kg": 1, "m": 1, "s": -1}, 1.0),
    "N m": ({"kg": 1, "m": 2, "s": -2}, 1.0), "1/s": ({"s": -1}, 1.0), "Hz": ({"s": -1}, 1.0),
    "s": ({"s": 1}, 1.0), "kg": ({"kg": 1}, 1.0), "kg m^2": ({"kg": 1, "m": 2}, 1.0),
    "m/s^2": ({"m": 1, "s": -2}, 1.0), "K": ({"K": 1}, 1.0),
    "J/(kg K)": ({"m": 2, "s": -2, "K": -1}, 1.0),
    "bar": ({"kg": 1, "m": -1, "s": -2}, BAR),
    "dm^3/(s bar)": ({"kg": -1, "m": 4, "s": 1}, 1e-3 / BAR),
    "NL": ({"kg": 1}, ANR_DENSITY * 1e-3),
}
#: pamsim's unit texts that name an FMI unit otherwise (absolute or gauge is in the name).
UNIT_ALIASES = {"bar (absolute)": "bar", "bar (gauge)": "bar"}
OUTPUTS = (("angle_deg", "deg", "Joint angle"), ("rate_deg_s", "deg/s", "Joint rate"),
           ("p_flexor_bar_abs", "bar", "Absolute pressure in the flexor"),
           ("p_extensor_bar_abs", "bar", "Absolute pressure in the extensor"),
           ("force_flexor_N", "N", "Tensile force of the flexor"),
           ("force_extensor_N", "N", "Tensile force of the extensor"),
           ("air_used_NL", "NL", "Air that flowed into the muscles since the start "
                                 "(normal litres, ISO 8778)"))
SECTIONS = ("muscle", "flexor", "extensor", "joint", "pneumatics", "valve")
#: pythonfmu 0.7's loader runs the FMU's script and then releases one reference to the
#: script's namespace that it does not own; the script hands its namespace to
#: :func:`keep_namespace` each time it runs, so that the namespace is never freed under
#: the module that holds it (the host would crash).
_NAMESPACES: list = []


def keep_namespace(namespace: dict) -> None:
    """Keep a reference to the FMU script's namespace (see :data:`_NAMESPACES`)."""
    _NAMESPACES.append(namespace)


class UnitReal(Real):
    """pythonfmu's Real with the FMI attributes ``unit``, ``min`` and ``max``."""

    def __init__(self, name: str, unit: str | None = None, low: float | None = None,
                 high: float | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit, self.low, self.high = unit, low, high

    def to_xml(self) -> Element:
        node = super().to_xml()
        real = node.find("Real")
        for key, value in (("unit", self.unit), ("min", self.low), ("max", self.high)):
            if value is not None:
                real.set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


def _unit(text: str) -> str | None:
    name = UNIT_ALIASES.get(text, text)
    return name if name in UNITS else None


def _inclusive_bounds(info) -> tuple[float | None, float | None]:
    low = high = None
    for item in info.metadata:
        if getattr(item, "ge", None) is not None:
            low = float(item.ge)
        if getattr(item, "le", None) is not None:
            high = float(item.le)
    return low, high


def parameters_of(scenario: Scenario) -> list[tuple[str, float, str, str, float | None,
                                                     float | None]]:
    """``(path, value, pamsim unit, description, min, max)`` of the FMU's parameters."""
    rows = []
    plant = scenario.plant
    sections = [(f"plant.{name}", getattr(plant, name)) for name in SECTIONS
                if getattr(plant, name) is not None]
    sections += [("start", scenario.start), ("simulation", scenario.simulation)]
    for prefix, model in sections:
        for name, info in type(model).model_fields.items():
            if prefix == "simulation" and name != "time_step_s":
                continue
            value = getattr(model, name)
            if prefix == "start":
                value = resolved_start(scenario)[name]
            if not isinstance(value, float) or isinstance(value, bool):
                continue
            unit = (info.json_schema_extra or {}).get("unit", "-")
            rows.append((f"{prefix}.{name}", value, unit, info.description or name,
                         *_inclusive_bounds(info)))
    return rows


def resolved_start(scenario: Scenario) -> dict[str, float]:
    """The start angle [deg] and mean gauge pressure [bar] that a run of ``scenario`` uses."""
    start = scenario.start
    angle = start.angle_deg
    if angle is None:
        angle = math.degrees(float(scenario.reference.sample(np.zeros(1))[0]))
    return {"angle_deg": float(angle),
            "mean_gauge_pressure_bar": start.mean_gauge_pressure(scenario.plant) / BAR}


class KneeSlave(Fmi2Slave):
    """The FMU's slave: the knee of the scenario file in the FMU's resources."""

    author = "pamsim"
    version = __version__

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = MODEL_NAME
        path = Path(self.resources) / SCENARIO_FILE
        self.base = validate_scenario(json.loads(path.read_text(encoding="utf-8")), str(path))
        self.description = " ".join(
            f"pamsim knee (two antagonistic McKibben muscles), scenario {self.base.name!r}. "
            f"{self.base.description}".split())
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=self.base.simulation.duration_s,
            step_size=self.base.controller.sample_period)
        self.two_valves = self.base.plant.valve.layout == "3/3-pair"
        self._values: dict[str, float] = {}
        self._initialised = False
        for path_, value, unit, doc, low, high in parameters_of(self.base):
            self._values[path_] = value
            self.register_variable(UnitReal(
                path_, unit=_unit(unit), low=low, high=high, start=value, description=doc,
                causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.exact, getter=self._getter(path_),
                setter=self._setter(path_)))
        commands = ("command_flexor", "command_extensor") if self.two_valves else ("command",)
        self._inputs = dict.fromkeys((*commands, "external_torque_Nm"), 0.0)
        for name in commands:
            self.register_variable(UnitReal(
                name, low=-1.0, high=1.0, start=0.0, causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous, getter=self._input_getter(name),
                setter=self._input_setter(name),
                description="Valve command (held over each step; clipped to [-1, 1])"))
        self.register_variable(UnitReal(
            "external_torque_Nm", unit="N m", start=0.0, causality=Fmi2Causality.input,
            variability=Fmi2Variability.continuous,
            getter=self._input_getter("external_torque_Nm"),
            setter=self._input_setter("external_torque_Nm"),
            description="External torque on the joint, added to joint.external_torque_Nm"))
        self._outputs = dict.fromkeys((name for name, _, _ in OUTPUTS), 0.0)
        for name, unit, doc in OUTPUTS:
            self.register_variable(UnitReal(
                name, unit=unit, causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous, description=doc,
                getter=self._output_getter(name)))
        self._start(self.base)

    # ------------------------------------------------------------------ variables
    def _getter(self, name):
        return lambda: self._values[name]

    def _setter(self, name):
        def set_value(value):
            if self._initialised:
                raise ValueError(f"{name} is a fixed parameter: set it before initialisation")
            self._values[name] = float(value)
        return set_value

    def _input_getter(self, name):
        return lambda: self._inputs[name]

    def _input_setter(self, name):
        def set_value(value):
            self._inputs[name] = float(value)
        return set_value

    def _output_getter(self, name):
        return lambda: self._outputs[name]

    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's model description with the units the variables use defined."""
        root = super().to_xml(model_options or {})
        used = sorted({v.unit for v in self.vars.values() if getattr(v, "unit", None)})
        definitions = Element("UnitDefinitions")
        for name in used:
            exponents, factor = UNITS[name]
            unit = SubElement(definitions, "Unit", name=name)
            base = {k: str(e) for k, e in exponents.items()}
            if factor != 1.0:
                base["factor"] = f"{factor:.16g}"
            SubElement(unit, "BaseUnit", base)
        index = list(root).index(root.find("CoSimulation")) + 1
        root.insert(index, definitions)
        # the outputs are calculated at initialisation (from the parameters): say so
        structure = root.find("ModelStructure")
        unknowns = SubElement(structure, "InitialUnknowns")
        for i, v in enumerate(self.vars.values()):
            if v.causality == Fmi2Causality.output:
                SubElement(unknowns, "Unknown", index=str(i + 1))
        return root

    # ------------------------------------------------------------------ the run
    def _scenario(self) -> Scenario:
        """The base scenario with the parameters as set, validated, or a one-line error."""
        data = self.base.model_dump()
        for name, value in self._values.items():
            *tables, leaf = name.split(".")
            node = data
            for key in tables:
                node = node[key]
            node[leaf] = value
        try:
            return validate_scenario(data, "the FMU's parameters")
        except ConfigError as error:
            raise ValueError("invalid parameters: " + "; ".join(error.problems)) from None

    def _start(self, scenario: Scenario) -> None:
        plant = scenario.plant
        start = scenario.start
        self.x = equilibrium_state(plant, math.radians(start.angle_deg),
                                   start.mean_gauge_pressure(plant))[None, :].copy()
        self.p = knee.pack(plant)
        self.p_live = self.p[None, :].copy()
        self.time_step = scenario.simulation.time_step_s
        self.tableau = resolve_method(scenario.simulation.method)
        self.module = kernel("knee", knee.RHS_BY_LAW[knee.flow_law_name(self.p)], table.KIND,
                             self.tableau)
        self.margin = scenario.simulation.pressure_margin
        self.gains = np.zeros((1, 2))
        self.air_used = 0.0
        self.failed = False
        self._update_outputs(np.zeros(knee.N_INPUTS))

    def _update_outputs(self, u: np.ndarray) -> None:
        x = self.x[0]
        y = np.empty(knee.N_OUTPUTS)
        knee.outputs_into(x, u, self.p_live[0], y)
        out = self._outputs
        out["angle_deg"] = math.degrees(x[knee.THETA])
        out["rate_deg_s"] = math.degrees(x[knee.OMEGA])
        out["p_flexor_bar_abs"] = x[knee.P_FLEXOR] / BAR
        out["p_extensor_bar_abs"] = x[knee.P_EXTENSOR] / BAR
        out["force_flexor_N"], out["force_extensor_N"] = float(y[2]), float(y[3])
        out["air_used_NL"] = normal_litres(self.air_used)

    def exit_initialization_mode(self):
        """Validate the parameters and start at rest (ValueError with the reason if not)."""
        scenario = self._scenario()
        try:
            self._start(scenario)
        except ValueError as error:
            raise ValueError(f"cannot start: {error}") from None
        self._initialised = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Integrate over ``[current_time, current_time + step_size]``; False on a failure."""
        if self.failed:
            self.log("the model failed at an earlier step; reset the FMU", Fmi2Status.error)
            return False
        if step_size <= 0.0:
            return True
        inputs = self._inputs
        names = ("command_flexor", "command_extensor") if self.two_valves else ("command",)
        commands = [inputs[name] for name in names]
        if not all(math.isfinite(v) for v in [*commands, inputs["external_torque_Nm"]]):
            self.log(f"t = {current_time:.9g} s: an input is not finite: {inputs}",
                     Fmi2Status.error)
            return False
        self.gains[0, : len(commands)] = np.clip(commands, -1.0, 1.0)
        torque = self.p[knee.EXTERNAL_TORQUE] + inputs["external_torque_Nm"]
        steps = max(math.ceil(step_size / self.time_step - WHOLE_STEP_TOLERANCE), 1)
        air_before = self.x[0, knee.AIR_FLEXOR:knee.AIR_EXTENSOR + 1].copy()
        openings_before = self.x[0, knee.VALVE:knee.VALVE_2 + 1].copy()
        codes, failed_times, applied = np.zeros(1, dtype=np.int64), np.zeros(1), np.zeros((1, 2))
        tableau = self.tableau
        self.module.advance_batch(
            np.zeros(1, dtype=np.int64), np.array([current_time, current_time + step_size]),
            np.array([steps], dtype=np.int64), np.array([step_size / steps]), tableau.a,
            tableau.b, tableau.c, self.x, self.p_live, self.p_live.copy(), np.zeros((1, 2, 3)),
            self.gains, np.zeros((1, table.N_STATES)),
            np.array([knee.EXTERNAL_TORQUE], dtype=np.int64), np.full((1, 2, 1), torque),
            np.zeros((1, 0, knee.N_MEASUREMENTS)), np.zeros(knee.N_MEASUREMENTS),
            np.zeros((1, 1, knee.N_INPUTS)), 0, self.margin,
            np.zeros((1, knee.N_MEASUREMENTS)), applied, codes, failed_times, threads=1)
        if codes[0]:
            self.failed = True
            self.log(f"t = {failed_times[0]:.9g} s: the model failed: "
                     f"{knee.FAILURES[int(codes[0])]}", Fmi2Status.error)
            return False
        self.air_used += float(supply_draw(air_before[None], openings_before[None], self.x,
                                           applied, self.p_live)[0])
        self._update_outputs(applied[0])
        return True


SCRIPT_TEXT = '''"""The slave of a pamsim knee FMU: pamsim.interop.fmu.KneeSlave (needs pamsim installed)."""
from pamsim.interop.fmu import KneeSlave, keep_namespace

keep_namespace(globals())


class {name}(KneeSlave):
    """The knee of the scenario in this FMU's resources."""
'''


def export_fmu(scenario: Scenario | str | Path, out: str | Path) -> Path:
    """Write an FMI 2.0 co-simulation FMU of ``scenario``'s plant to ``out``.

    Parameters
    ----------
    scenario : Scenario, str or Path
        The scenario (or its TOML file); its plant, start and time step become the
        FMU's parameters, its duration and control period the default experiment.
    out : str or Path
        The FMU file to write (``knee.fmu``); written under a temporary name and
        moved into place (:func:`pamsim.io.atomic_write`), with the mode of every file
        pamsim writes (0666 less the umask: 0644 under the usual umask 022).

    Returns
    -------
    Path
        ``out``.
    """
    from pamsim.scenarios import load_scenario

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    out = Path(out)
    if out.suffix != ".fmu":
        raise ValueError(f"--out must name a .fmu file; got {str(out)!r}")
    start = scenario.start.model_copy(update=resolved_start(scenario))
    carried = Scenario(name=scenario.name, description=scenario.description,
                       plant=scenario.plant, controller=scenario.controller,
                       simulation=scenario.simulation, start=start)
    with tempfile.TemporaryDirectory(prefix="pamsim_fmu_") as folder:
        folder = Path(folder)
        script = folder / f"{SCRIPT}.py"
        script.write_text(SCRIPT_TEXT.format(name=MODEL_NAME), encoding="utf-8")
        (folder / SCENARIO_FILE).write_text(json_text(carried.model_dump(mode="json"), indent=1,
                                                      nulls=False, where=SCENARIO_FILE),
                                            encoding="utf-8")
        try:
            built = FmuBuilder.build_FMU(script, dest=folder / "build" / f"{MODEL_NAME}.fmu",
                                         project_files=[folder / SCENARIO_FILE])
        finally:  # the builder imports the script from its folder: forget both
            sys.modules.pop(SCRIPT, None)
            while str(folder) in sys.path:
                sys.path.remove(str(folder))
        # under a temporary name, then renamed; with the usual mode (0666 less the umask)
        atomic_write(out, lambda temporary: shutil.copyfile(built, temporary))
    return out
