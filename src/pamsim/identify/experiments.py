"""The experiments a dynamic fit simulates against a record, and the parameters each one has.

:func:`experiment_for` picks, from the scenario, the single-muscle rig
(:class:`RigExperiment`) or the knee in open loop (:class:`KneeExperiment`); each knows
its measured signals (:class:`Signal`), the spans of the record it runs (:class:`Window`),
the fittable parameters it has (:data:`FIT_PARAMETERS`) and how to simulate the scenario
with trial values. The method of the fit: :mod:`pamsim.identify.dynamic`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel

from pamsim.params import BAR, MuscleParams, ValveParams


@dataclass(frozen=True)
class FitParameter:
    """A fittable parameter: short name, where it lives, its field's metadata, how it is searched.

    ``space`` is ``"log"`` for a positive scale (searched in ``z = ln(value / start)``,
    intervals multiplicative) or ``"linear"`` for an offset that may be 0 (searched in
    ``z = (value - start) / scale``, intervals symmetric; ``scale`` is a typical size).
    ``experiments`` are the experiments that have it.
    """

    name: str
    section: str       # "muscle", "valve", "regulator", "hysteresis", "creep" or "rig"
    field: str
    symbol: str
    space: str = "log"
    scale: float = 1.0
    experiments: tuple[str, ...] = ("rig", "knee")

    @property
    def model(self) -> type[BaseModel]:
        """The parameter set the field belongs to."""
        from pamsim.params.rig import CreepParams, HysteresisParams, RegulatorParams, RigParams

        return {"muscle": MuscleParams, "valve": ValveParams, "regulator": RegulatorParams,
                "hysteresis": HysteresisParams, "creep": CreepParams,
                "rig": RigParams}[self.section]

    @property
    def info(self):
        return self.model.model_fields[self.field]

    @property
    def unit(self) -> str:
        """Unit of the field (the unit of values in scenarios and results)."""
        return (self.info.json_schema_extra or {}).get("unit", "-")

    @property
    def description(self) -> str:
        return self.info.description or self.field

    def bounds(self) -> tuple[float, float, bool, bool]:
        """``(low, high, low_open, high_open)`` of the field (inf when unbounded)."""
        low, high, low_open, high_open = -math.inf, math.inf, False, False
        for item in self.info.metadata:
            if getattr(item, "gt", None) is not None:
                low, low_open = float(item.gt), True
            if getattr(item, "ge", None) is not None:
                low, low_open = float(item.ge), False
            if getattr(item, "lt", None) is not None:
                high, high_open = float(item.lt), True
            if getattr(item, "le", None) is not None:
                high, high_open = float(item.le), False
        return low, high, low_open, high_open


_RIG = ("rig",)
FIT_PARAMETERS = {
    "cv": FitParameter("cv", "muscle", "viscous_friction_Ns", "Cv"),
    "cc": FitParameter("cc", "muscle", "coulomb_friction_N", "Cc"),
    "cd": FitParameter("cd", "valve", "discharge_coefficient", "C"),
    "area": FitParameter("area", "valve", "max_area_mm2", "A_max"),
    "k": FitParameter("k", "muscle", "correction_k", "k"),
    "braid": FitParameter("braid", "muscle", "braid_angle_deg", "alpha0"),
    "threshold": FitParameter("threshold", "muscle", "threshold_stress_bar", "s0", "linear", 0.5),
    # the rig's load and tube
    "mass": FitParameter("mass", "rig", "load_kg", "M", experiments=_RIG),
    "preload": FitParameter("preload", "rig", "preload_N", "F_pre", "linear", 10.0, _RIG),
    "spring": FitParameter("spring", "rig", "spring_rate_N_mm", "K", "linear", 1.0, _RIG),
    "saturating_force": FitParameter("saturating_force", "rig", "saturating_force_N", "F_sat",
                                     experiments=_RIG),
    "saturation_stroke": FitParameter("saturation_stroke", "rig", "saturation_stroke_mm",
                                      "s_sat", experiments=_RIG),
    "dead_volume": FitParameter("dead_volume", "rig", "dead_volume_cm3", "V_dead", "linear",
                                10.0, _RIG),
    # the pressure regulator
    "gain": FitParameter("gain", "regulator", "set_pressure_gain_bar_V", "G", experiments=_RIG),
    "dead_zone": FitParameter("dead_zone", "regulator", "dead_zone_V", "u0", "linear", 0.5, _RIG),
    "dead_time": FitParameter("dead_time", "regulator", "dead_time_s", "T_d", "linear", 0.05,
                              _RIG),
    "tau_fill": FitParameter("tau_fill", "regulator", "fill_time_constant_s", "tau_fill",
                             experiments=_RIG),
    "tau_exhaust": FitParameter("tau_exhaust", "regulator", "exhaust_time_constant_s",
                                "tau_exhaust", experiments=_RIG),
    "rise_rate": FitParameter("rise_rate", "regulator", "rise_rate_bar_s", "r_rise",
                              experiments=_RIG),
    "empty_dead_time": FitParameter("empty_dead_time", "regulator", "empty_dead_time_s",
                                    "T_e", experiments=_RIG),
    "empty_pressure": FitParameter("empty_pressure", "regulator", "empty_pressure_bar", "p_e",
                                   experiments=_RIG),
    "reg_hysteresis": FitParameter("reg_hysteresis", "regulator", "hysteresis_bar", "h_reg",
                                   experiments=_RIG),
    "drift_time": FitParameter("drift_time", "regulator", "drift_time_s", "tau_drift",
                               experiments=_RIG),
    "fall_rate": FitParameter("fall_rate", "regulator", "fall_rate_bar_s", "r_fall",
                              experiments=_RIG),
    "fill_flow": FitParameter("fill_flow", "regulator", "fill_flow_l_min", "q_fill",
                              experiments=_RIG),
    "exhaust_flow": FitParameter("exhaust_flow", "regulator", "exhaust_flow_l_min", "q_exhaust",
                                 experiments=_RIG),
    "tau_main": FitParameter("tau_main", "regulator", "main_stage_time_constant_s", "tau_m",
                             experiments=_RIG),
    # hysteresis and creep of the muscle
    "slip": FitParameter("slip", "hysteresis", "slip_force_N", "F_h", "linear", 5.0, _RIG),
    "hysteresis_stiffness": FitParameter("hysteresis_stiffness", "hysteresis", "stiffness_N_mm",
                                         "K_h", experiments=_RIG),
    "creep": FitParameter("creep", "creep", "compliance_per_bar", "J", "linear", 0.002, _RIG),
    "creep_time": FitParameter("creep_time", "creep", "retardation_time_s", "tau_c",
                               experiments=_RIG),
}


@dataclass(frozen=True)
class Signal:
    """A measured signal the fit compares: pamsim name, file column, display unit."""

    name: str
    column: str
    label: str
    display_unit: str
    display_factor: float   # SI value x factor = display value
    display_offset: float = 0.0  # SI value x factor - offset = display value (gauge pressure)

    def shown(self, values: np.ndarray) -> np.ndarray:
        """Values in the display unit."""
        return np.asarray(values) * self.display_factor - self.display_offset


def _updated(model: BaseModel, path: tuple[str, ...], value: float) -> BaseModel:
    """``model`` with the field at ``path`` set to ``value``, validated again."""
    data = model.model_dump()
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = float(value)
    return type(model).model_validate(data)


def parse_window(text: str | None, option: str) -> tuple[float, float] | None:
    """``(start, end)`` [s] from ``"START:END"`` (``end`` for the record's last sample).

    Raises
    ------
    ValueError
        Naming the option, for anything but two times with start < end.
    """
    if text is None:
        return None
    first, colon, second = str(text).partition(":")
    try:
        start = float(first)
        end = math.inf if second.strip().lower() == "end" else float(second)
    except ValueError:
        start = end = math.nan
    if not colon or math.isnan(start) or math.isnan(end) or not end > start:
        raise ValueError(f"{option}: {text!r} is not START:END in seconds with START < END "
                         "(END may be 'end'), e.g. 0:3 or 3:end")
    return start, end


@dataclass(frozen=True)
class Window:
    """A span of a record: its name, times [s] and the samples in it."""

    name: str
    start: float
    end: float
    index: np.ndarray

    @property
    def span(self) -> tuple[float, float]:
        return self.start, self.end


def _window(name: str, span, data, option: str) -> Window:
    time = np.asarray(data.time)
    start, end = span
    index = np.flatnonzero((time >= start - 1e-12) & (time <= end + 1e-12))
    if index.size < 3:
        raise ValueError(f"{option}: the window {start:g}:{end:g} s holds {index.size} samples "
                         f"of the record (which spans {time[0]:g} to {time[-1]:g} s); it needs "
                         "at least 3")
    return Window(name, float(time[index[0]]), float(time[index[-1]]), index)


class _Experiment:
    """What the fit needs of an experiment (rig or knee); concrete classes below."""

    kind: str
    prefix: tuple[str, ...]
    signals: tuple[Signal, ...]

    def __init__(self, scenario, data):
        self.scenario, self.data = scenario, data
        self.notes: list[str] = []
        self.windows: dict[str, Window] = {}

    @property
    def params_root(self) -> BaseModel:
        raise NotImplementedError

    def _where(self, parameter: FitParameter) -> tuple[str, ...]:
        return (parameter.field,) if parameter.section == "rig" else (
            parameter.section, parameter.field)

    def path(self, parameter: FitParameter) -> str:
        return ".".join((*self.prefix, *self._where(parameter)))

    def value(self, parameter: FitParameter) -> float:
        node = self.params_root
        for part in self._where(parameter):
            node = getattr(node, part)
        return float(node)

    def with_values(self, values: dict[str, float]):
        """The scenario with the fitted parameters set (the parameter set validated again)."""
        root = self.params_root
        for name, value in values.items():
            root = _updated(root, self._where(FIT_PARAMETERS[name]), value)
        return self.scenario.model_copy(update={self.prefix[0]: root})

    def inputs(self) -> dict[str, np.ndarray]:
        """What drives the experiment, for the figure: label -> signal (display units)."""
        return {}

    def upper_limit(self, parameter: FitParameter) -> float:
        """A tighter upper bound than the field's, where the experiment needs one."""
        return math.inf

    def simulate(self, scenario, window: str = "fit") -> dict[str, np.ndarray]:
        raise NotImplementedError

    def check_parameters(self, names: Sequence[str]) -> None:
        for name in names:
            parameter = FIT_PARAMETERS[name]
            if self.kind not in parameter.experiments:
                raise ValueError(f"--fit: {name} ({parameter.section}.{parameter.field}) is a "
                                 f"parameter of the {' and '.join(parameter.experiments)} only, "
                                 f"not of a {self.kind} scenario")
        valve = self.params_root.valve
        if (valve.flow_law == "iso6358" and valve.sonic_conductance_dm3_s_bar is not None
                and any(n in ("cd", "area") for n in names)):
            raise ValueError(
                f"--fit: {' and '.join(n for n in names if n in ('cd', 'area'))} has no effect: "
                f"{'.'.join(self.prefix + ('valve',))} uses the ISO 6358 law with a given "
                "sonic_conductance_dm3_s_bar; fit the orifice law, or leave the conductance empty")


def _command_check(data, rig) -> None:
    """The record's command fits what feeds the muscle (a regulator's volts, a valve's [-1, 1])."""
    command = np.asarray(data["command"])
    column = data.columns["command"]
    regulator = rig.regulator
    low, high, what = ((0.0, regulator.command_range_V, "a regulator set point in V "
                        "(rig.regulator.command_range_V)") if regulator is not None else
                       (-1.0, 1.0, "a valve command (no [rig.regulator] table: the valve "
                        "is driven; add one for a pressure regulator)"))
    outside = np.flatnonzero((command < low) | (command > high))
    if outside.size:
        i = int(outside[0])
        raise ValueError(f"{data.kind} record {data.source}: column {column!r}, line "
                         f"{data.lines[i]}: {command[i]:g} is outside [{low:g}, {high:g}], the "
                         f"range of {what}; {outside.size} such samples")


#: Samples averaged for the state at a window's start (30 ms at 100 Hz): they damp the noise.
START_SAMPLES = 3


class RigExperiment(_Experiment):
    """The single-muscle rig under its record: stroke (or length), and pressure if measured.

    Without a command column and without windows this is the paper's test: the valve
    opens at t = 0 and the run starts at rest at the scenario's start. With a
    recorded command (a regulator's set point or a valve command) or with windows,
    each window is run from the record's state at its start (the mean of its first
    :data:`START_SAMPLES` samples: stroke and pressure at rest; the creep from the
    pressures recorded before, :func:`pamsim.run.rig.creep_from_pressures`; the
    hysteresis carrying what the static law leaves unbalanced), under the record's
    command (a regulator's dead time reaching back before the window).
    """

    kind = "rig"
    prefix = ("rig",)

    def __init__(self, scenario, data, fit_window=None, score_window=None):
        super().__init__(scenario, data)
        rig = scenario.rig
        stroke = "stroke" in data
        first = Signal("stroke", data.columns["stroke"], "stroke", "mm", 1e3) if stroke else \
            Signal("length", data.columns["length"], "muscle length", "mm", 1e3)
        signals = [first]
        if "pressure" in data:
            atmosphere = rig.pneumatics.atmospheric_pressure
            signals.append(Signal("pressure", data.columns["pressure"], "muscle pressure",
                                  "bar gauge", 1.0 / BAR, atmosphere / BAR) if stroke else
                           Signal("pressure", data.columns["pressure"], "muscle pressure",
                                  "bar abs", 1.0 / BAR))
        self.signals = tuple(signals)
        self.supply = None
        if "supply_pressure" in data:
            self.supply = (data.time, data["supply_pressure"])
        self.commanded = "command" in data
        self.windowed = self.commanded or fit_window is not None or score_window is not None
        time = np.asarray(data.time)
        if self.windowed:
            self.windows["fit"] = _window("fit", fit_window or (time[0], time[-1]), data,
                                          "--fit-window")
            if score_window is not None:
                self.windows["score"] = _window("score", score_window, data, "--score-window")
            if self.commanded:
                _command_check(data, rig)
                self.commands = np.asarray(data["command"], dtype=np.float64)
            else:  # the paper's test: the valve (or the regulator's set point) from t = 0
                on = 1.0 if rig.regulator is None else rig.regulator.command_V
                self.commands = np.where(time >= 0.0, on, 0.0)
        else:
            self.windows["fit"] = Window("fit", float(time[0]), float(time[-1]),
                                         np.arange(time.size))
            rest, length = rig.muscle.rest_length_m, float(data["length"][0])
            column = data.columns["length"]
            if abs(length - rest) > 0.1 * rest:
                raise ValueError(
                    f"{data.kind} record {data.source}: column {column!r}, line {data.lines[0]}: "
                    f"the first length, {length:g} m, is not the scenario's rest length "
                    f"rig.muscle.rest_length_m = {rest:g} m (within 10 %); the rig starts with "
                    "the load on its stop at the rest length (or give the record's command, or "
                    "a --fit-window, to start from the record's state)")
        supply = rig.pneumatics.supply_pressure
        if "pressure" in data and np.max(data["pressure"]) > 1.05 * supply and self.supply is None:
            self.notes.append(
                f"column {data.columns['pressure']!r} reaches {np.max(data['pressure']) / BAR:.4g} "
                f"bar, above the scenario's supply ({supply / BAR:.4g} bar absolute): is "
                "rig.pneumatics.supply_pressure_bar_abs absolute?")

    @property
    def params_root(self):
        return self.scenario.rig

    def check_parameters(self, names: Sequence[str]) -> None:
        super().check_parameters(names)
        rig = self.params_root
        for name in names:
            section = FIT_PARAMETERS[name].section
            if section in ("regulator", "hysteresis", "creep") and getattr(rig, section) is None:
                raise ValueError(f"--fit: {name} is a parameter of [rig.{section}], which the "
                                 f"scenario does not have; add a [rig.{section}] table (its "
                                 "values are the start of the fit)")
        if rig.regulator is not None and any(n in ("cd", "area") for n in names):
            raise ValueError("--fit: cd and area have no effect: the scenario's muscle is fed by "
                             "its [rig.regulator]; fit its fill_flow and exhaust_flow instead")

    def inputs(self) -> dict[str, np.ndarray]:
        out = {}
        if self.commanded:
            unit = "V" if self.scenario.rig.regulator is not None else "-"
            out[f"command [{unit}]"] = self.commands
        if self.supply is not None:
            out["supply pressure [bar abs]"] = self.supply[1] / BAR
        return out

    def start_state(self, rig, window: Window) -> np.ndarray:
        """The record's state at a window's start (see the class)."""
        from pamsim.run.rig import creep_from_pressures, rest_state

        first = window.index[:START_SAMPLES]
        stroke = float(np.mean(self.data["stroke"][first])) if "stroke" in self.data else \
            rig.muscle.rest_length - float(np.mean(self.data["length"][first]))
        gauge = (float(np.mean(self.data["pressure"][first]))
                 - rig.pneumatics.atmospheric_pressure) if "pressure" in self.data else None
        if gauge is not None:
            gauge = max(gauge, 0.0)
        slack = rig.muscle.slack_contraction * rig.muscle.rest_length
        stroke = min(max(stroke, 0.0), 0.999 * slack)
        creep = None
        if rig.creep is not None and "pressure" in self.data and window.index[0] > 0:
            before = slice(0, int(window.index[0]) + 1)
            creep = creep_from_pressures(rig, self.data.time[before],
                                         self.data["pressure"][before])
        return rest_state(rig, gauge, stroke=stroke, creep=creep)

    def simulate(self, scenario, window: str = "fit") -> dict[str, np.ndarray]:
        from pamsim.run.rig import regulator_commands, simulate_rig

        rig = scenario.rig
        if not self.windowed:
            result = simulate_rig(rig, times=self.data.time, supply=self.supply)
        else:
            span = self.windows[window]
            commands = self.commands
            if rig.regulator is not None:  # over the whole record, then the window's part
                before = self.data.command_before  # held before the record; else its first
                commands = regulator_commands(self.data.time, commands, rig.regulator,
                                              float(commands[0]) if before is None else before)
            result = simulate_rig(rig, times=self.data.time[span.index],
                                  commands=commands[span.index], supply=self.supply,
                                  initial_state=self.start_state(rig, span), delay_applied=True)
        return {"length": result.length, "stroke": result.stroke, "pressure": result.pressure}


class KneeExperiment(_Experiment):
    """The knee in open loop under its record: angle, and any measured pressures."""

    kind = "knee"
    prefix = ("plant",)

    def __init__(self, scenario, data):
        super().__init__(scenario, data)
        signals = [Signal("theta", data.columns["theta"], "knee angle", "deg", 180.0 / math.pi)]
        for name, label in (("p_flexor", "flexor pressure"), ("p_extensor", "extensor pressure")):
            if name in data:
                signals.append(Signal(name, data.columns[name], label, "bar abs", 1.0 / BAR))
        self.signals = tuple(signals)
        self.windows["fit"] = Window("fit", float(data.time[0]), float(data.time[-1]),
                                     np.arange(len(data)))
        plant = scenario.plant
        # the start: the mean over the leading samples with the valve closed (command 0),
        # where the joint rests and the noise averages out; else the first sample
        command = np.asarray(data["command"])
        moving = np.flatnonzero(command != 0.0)
        self.rest_samples = int(moving[0]) if moving.size else command.size
        rest = slice(0, max(self.rest_samples, 1))
        self.start_angle = float(np.mean(data["theta"][rest]))
        if "p_flexor" in data and "p_extensor" in data:
            self.mean_gauge_pressure = (0.5 * float(np.mean(data["p_flexor"][rest])
                                               + np.mean(data["p_extensor"][rest]))
                                        - plant.pneumatics.atmospheric_pressure)
            self.start_source = "the measured pressures"
        else:
            self.mean_gauge_pressure = scenario.start.mean_gauge_pressure(plant)
            self.start_source = "the scenario's [start]"
        self.start_source += (f", over the first {self.rest_samples} samples (command 0)"
                              if self.rest_samples > 1 else ", at the first sample")
        from pamsim.run.simulation import equilibrium_state

        try:
            equilibrium_state(plant, self.start_angle, self.mean_gauge_pressure)
        except ValueError as error:
            raise ValueError(f"{data.kind} record {data.source}: column {data.columns['theta']!r}, "
                             f"line {data.lines[0]}: {error}") from None

    @property
    def params_root(self):
        return self.scenario.plant

    def inputs(self) -> dict[str, np.ndarray]:
        return {"valve command [-]": np.asarray(self.data["command"])}

    def upper_limit(self, parameter: FitParameter) -> float:
        if parameter.name != "k":
            return math.inf
        # k below the value that makes a muscle slack at theta = 0 or at the start angle
        plant = self.scenario.plant
        m, j = plant.muscle, plant.joint
        eps = j.initial_contraction + j.pulley_radius * abs(self.start_angle) / m.rest_length
        return 0.999 * m.slack_contraction * m.correction_k / eps  # eps_max = (...) / k

    def simulate(self, scenario, window: str = "fit") -> dict[str, np.ndarray]:
        from pamsim.run.open_loop import simulate_open_loop

        s = scenario.simulation
        result = simulate_open_loop(scenario.plant, self.data.time, self.data["command"],
                                    start_angle=self.start_angle,
                                    mean_gauge_pressure=self.mean_gauge_pressure,
                                    time_step=s.time_step_s, method=s.method,
                                    pressure_margin=s.pressure_margin)
        return {"theta": result["theta"], "p_flexor": result["p_flexor"],
                "p_extensor": result["p_extensor"]}


def experiment_for(scenario, data, fit_window=None, score_window=None) -> _Experiment:
    """The experiment of a scenario (rig or knee) and a record of the same kind.

    ``fit_window`` and ``score_window`` (``(start, end)`` [s]) are for rig records.
    """
    from pamsim.scenarios.rig import RigScenario

    kind = "rig" if isinstance(scenario, RigScenario) else "knee"
    if data.kind != kind:
        raise ValueError(f"a {kind} scenario needs a {kind} record; got a {data.kind} record")
    if kind == "rig":
        return RigExperiment(scenario, data, fit_window, score_window)
    if fit_window is not None or score_window is not None:
        raise ValueError("--fit-window and --score-window are for rig records; a knee record "
                         "is fitted whole, from rest at its start")
    return KneeExperiment(scenario, data)


__all__ = ["FIT_PARAMETERS", "START_SAMPLES", "FitParameter", "KneeExperiment", "RigExperiment",
           "Signal", "Window", "experiment_for", "parse_window"]
