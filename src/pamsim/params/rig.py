"""Parameter sets of the single-muscle rig: the test, its load and its stop.

The rig of the paper's Section III is a vertical muscle whose free end carries a
load. :class:`RigParams` describes one test: the muscle, the air, the valve that
feeds the muscle, the load (a mass, a preload, a linear spring, or their sum), an
optional stop that holds the load at a given stroke, and the state the test
starts from. Fields carry their unit, bounds, default and source like every
parameter set of :mod:`pamsim.params`; :mod:`pamsim.plants.rig` packs them.

Conventions: the *stroke* is the shortening of the muscle from its rest length l0
(positive when the muscle shortens), ``stroke = l0 eps`` with the contraction
ratio ``eps``. Every load force pulls the muscle towards its rest length.
"""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from pamsim.params.base import Params, quantity
from pamsim.params.knee import MuscleParams, PneumaticParams, ValveParams, iso6358_ratio_problem
from pamsim.units import BAR, MM


def si_quantity(default, unit: str, doc: str, source: str, *, si: str, si_unit: str,
                **bounds):
    """:func:`~pamsim.params.quantity` whose SI value is the property ``si`` (in ``si_unit``)."""
    return Field(default, description=doc,
                 json_schema_extra={"unit": unit, "source": source, "si": si,
                                    "si_unit": si_unit}, **bounds)


VPPM = ("typical of a Festo VPPM-6L proportional pressure regulator (set point 0-10 V, "
        "regulation range 0-6 bar, nominal flow about 1400 l/min); not checked against the "
        "current datasheet: take the values of yours")
NOT_ON_DATASHEET = ("not on the datasheet: the order a VPPM-class regulator shows on a small "
                    "muscle; fit it to your record (pamsim fit-dynamic)")


class RegulatorParams(Params):
    """A proportional pressure regulator (Festo VPPM / VPPE class) feeding the muscle.

    The set-point signal ``u`` [V] sets ``p_set = G (u - u0)`` (gauge) above the
    dead zone ``u0``, saturated at ``max_set_pressure_bar`` and at supply; it acts
    after a transport delay, through a pilot lag (different time constants for
    filling and exhausting, and optional slew-rate limits of its own each way), and a
    main stage that brings the outlet to the pilot's
    pressure with its own time constant, passing at most the regulator's flow
    capacity, rated in normal litres per minute from 6 to 5 bar gauge as catalogues
    do (:mod:`pamsim.laws.regulator`).
    """

    command_range_V: float = quantity(10.0, "V", "Full scale of the set-point signal", VPPM,
                                      ge=0.1, le=100.0)
    set_pressure_gain_bar_V: float = si_quantity(
        0.6, "bar/V", "Set (gauge) pressure per volt of set point above the dead zone", VPPM,
        si="set_pressure_gain", si_unit="Pa/V", ge=1.0e-3, le=100.0)
    dead_zone_V: float = quantity(
        0.0, "V", "Set point below which the regulator vents fully (zero-point suppression)",
        "ideal; a VPPM's zero-point suppression is a small fraction of full scale: fit it",
        ge=0.0, le=100.0)
    max_set_pressure_bar: float = si_quantity(
        6.0, "bar (gauge)", "Top of the regulation range: the set pressure saturates here",
        VPPM, si="max_set_pressure", si_unit="Pa", ge=0.01, le=19.0)
    dead_time_s: float = quantity(0.0, "s", "Transport delay from set point to pilot",
                                  NOT_ON_DATASHEET + " (single-muscle records show 30-200 ms)",
                                  ge=0.0, le=2.0)
    empty_dead_time_s: float = quantity(
        0.0, "s", "Dead time added to a step that starts from an empty regulator (0 bar "
        "set): it decays with the set pressure held before the step, as exp(-p / "
        "empty_pressure_bar) (0: the dead time is the same from any pressure)",
        "off by default; records of a DMSP-10 on a VPPM-class regulator show 30-180 ms, the "
        "longest from 0 bar: a stated model to fit (pamsim fit-dynamic)", ge=0.0, le=2.0)
    empty_pressure_bar: float = quantity(
        0.5, "bar", "Set pressure over which the added dead time of an empty regulator decays "
        "(by 1/e)", "a stated model: fit it with empty_dead_time_s", gt=0.0, le=20.0)
    fill_time_constant_s: float = quantity(
        0.02, "s", "Time constant of the pilot stage while the set pressure rises",
        NOT_ON_DATASHEET, ge=1.0e-3, le=10.0)
    exhaust_time_constant_s: float = quantity(
        0.04, "s", "Time constant of the pilot stage while the set pressure falls",
        NOT_ON_DATASHEET + "; regulators usually vent slower than they fill", ge=1.0e-3,
        le=10.0)
    rise_rate_bar_s: float = si_quantity(
        0.0, "bar/s", "Slew-rate limit of the pilot pressure while it rises (0: none)",
        "off by default; records of a DMSP-10 on a VPPM-class regulator climb at about 6 bar/s "
        "whatever the step's size: fit it (pamsim fit-dynamic)", si="rise_rate",
        si_unit="Pa/s", ge=0.0, le=1.0e3)
    fall_rate_bar_s: float = si_quantity(
        0.0, "bar/s", "Slew-rate limit of the pilot pressure while it falls (0: none)",
        "off by default: fit it to your record", si="fall_rate", si_unit="Pa/s", ge=0.0,
        le=1.0e3)
    hysteresis_bar: float = quantity(
        0.0, "bar", "Width of the band of the static map: a set pressure reached from above "
        "settles this much above one reached from below (0: none)",
        "off by default; records of a DMSP-10 on a VPPM-class regulator settle 0.03-0.1 bar "
        "above the map after falling steps: fit it (pamsim fit-dynamic)", ge=0.0, le=2.0)
    drift_time_s: float = quantity(
        0.0, "s", "Time constant with which a set point held off the map by the hysteresis "
        "drifts back to it (0: it stays)", "off by default: fit it to a record's slow "
        "drift after a falling step", ge=0.0, le=1.0e3)
    fill_flow_l_min: float = si_quantity(
        1400.0, "l/min", "Flow capacity of the fill path 1 -> 2: standard nominal flow (ANR, "
        "6 -> 5 bar gauge)", VPPM, si="fill_conductance", si_unit="m^3/(s Pa)", ge=1.0,
        le=1.0e5)
    exhaust_flow_l_min: float = si_quantity(
        1400.0, "l/min", "Flow capacity of the exhaust path 2 -> 3: standard nominal flow (ANR, "
        "6 -> 5 bar gauge)", VPPM + "; check the exhaust rating of your unit",
        si="exhaust_conductance", si_unit="m^3/(s Pa)", ge=1.0, le=1.0e5)
    critical_ratio: float = quantity(
        0.3, "-", "ISO 6358 critical pressure ratio b of the main stage",
        "not on the datasheet: typical of a regulator's poppet (0.2-0.4)", ge=0.0, lt=0.99)
    main_stage_time_constant_s: float = quantity(
        0.002, "s", "Time constant with which the outlet follows the control pressure while "
        "the flow it takes is within the regulator's capacity",
        "not on the datasheet: a poppet main stage settles in a few ms; fit it (at least 0.3 ms, "
        "three of the rig's 0.1 ms steps)", ge=3.0e-4, le=1.0)
    command_V: float = quantity(
        5.0, "V", "Set point applied from t = 0 when no recorded command drives the run",
        "user (3 bar gauge with the default map)", ge=0.0, le=100.0)

    @property
    def set_pressure_gain(self) -> float:
        """G [Pa/V]."""
        return self.set_pressure_gain_bar_V * BAR

    @property
    def max_set_pressure(self) -> float:
        """Top of the range [Pa, gauge]."""
        return self.max_set_pressure_bar * BAR

    @property
    def rise_rate(self) -> float:
        """Rising slew-rate limit [Pa/s] (0: none)."""
        return self.rise_rate_bar_s * BAR

    @property
    def fall_rate(self) -> float:
        """Falling slew-rate limit [Pa/s] (0: none)."""
        return self.fall_rate_bar_s * BAR

    @property
    def fill_conductance(self) -> float:
        """ISO 6358 C of the fill path [m^3/(s Pa)]."""
        from pamsim.laws.regulator import conductance_from_nominal_flow

        return conductance_from_nominal_flow(self.fill_flow_l_min, self.critical_ratio)

    @property
    def exhaust_conductance(self) -> float:
        """ISO 6358 C of the exhaust path [m^3/(s Pa)]."""
        from pamsim.laws.regulator import conductance_from_nominal_flow

        return conductance_from_nominal_flow(self.exhaust_flow_l_min, self.critical_ratio)

    @model_validator(mode="after")
    def _command_within_range(self) -> RegulatorParams:
        for name in ("command_V", "dead_zone_V"):
            if getattr(self, name) > self.command_range_V:
                raise ValueError(f"{name} = {getattr(self, name):g} V exceeds command_range_V "
                                 f"= {self.command_range_V:g} V")
        return self


class HysteresisParams(Params):
    """Hysteresis of the muscle's force: Maxwell-slip (default) or Bouc-Wen.

    A force ``H`` opposing the motion, rate-independent, with memory: it rises
    with the pre-sliding stiffness from each reversal of the stroke and saturates
    at the slip force, so the quasi-static force of a muscle shortening and
    lengthening differs by ``2 F_h`` (:mod:`pamsim.laws.maxwell_slip`,
    :mod:`pamsim.laws.bouc_wen`). Fit it to a record with rising and falling
    steps.
    """

    law: Literal["maxwell-slip", "bouc-wen"] = quantity(
        "maxwell-slip", "-", "Hysteresis law: a bank of four elasto-slide elements, or Bouc-Wen",
        "Vo-Minh et al. 2011 (Maxwell-slip for a pneumatic muscle); Wen 1976")
    slip_force_N: float = quantity(
        5.0, "N", "Slip (saturation) force F_h: half the height of the force loop",
        "not in the paper: fit it to your record (pamsim fit-dynamic)", ge=0.0, le=1.0e4)
    stiffness_N_mm: float = si_quantity(
        5.0, "N/mm", "Pre-sliding stiffness K_h: the force's slope just after a reversal",
        "not in the paper: fit it to your record (pamsim fit-dynamic)", si="stiffness",
        si_unit="N/m", ge=1.0e-3, le=1.0e5)
    bouc_wen_exponent: float = quantity(
        1.0, "-", "Bouc-Wen exponent n: the sharpness of the loop's corners (bouc-wen only)",
        "Ismail et al. 2009 (n = 1 is the smoothest common choice)", ge=0.5, le=20.0)

    @property
    def stiffness(self) -> float:
        """K_h [N/m]."""
        return self.stiffness_N_mm / MM


class CreepParams(Params):
    """Creep of the muscle: a Kelvin-Voigt element driven by the gauge pressure.

    The muscle's contraction creeps towards ``J p`` more than its static law gives,
    with the retardation time ``tau`` (:mod:`pamsim.laws.creep`).
    """

    compliance_per_bar: float = si_quantity(
        0.002, "1/bar", "Creep compliance J: contraction gained per bar of gauge pressure once "
        "the creep has run its course", "not in the paper: fit it to your record (pamsim "
        "fit-dynamic)", si="compliance", si_unit="1/Pa", ge=0.0, le=0.2)
    retardation_time_s: float = quantity(
        1.0, "s", "Retardation time tau of the creep", "not in the paper: creep runs over "
        "seconds in McKibben muscles; fit it to your record", ge=1.0e-3, le=1.0e4)

    @property
    def compliance(self) -> float:
        """J [1/Pa]."""
        return self.compliance_per_bar / BAR


class RigParams(Params):
    """One test of the single-muscle rig: muscle, load, stop, supply, valve, start.

    The load pulls the muscle towards its rest length with
    ``F_load = M g + F_pre + K s + F_sat (1 - exp(-s / s_sat))`` at stroke ``s`` (mass
    ``load_kg``, preload ``preload_N``, spring rate ``spring_rate_N_mm``, a saturating
    spring ``saturating_force_N`` over ``saturation_stroke_mm``, off by default;
    :mod:`pamsim.laws.load`); the mass moves with the
    muscle's end. With ``stop = true`` a stop holds the load at
    ``stop_stroke_mm``: the muscle cannot lengthen past it, the load rests there
    while the muscle's force does not exceed the load, lifts off when it does, and
    lands without bouncing.

    A given ``muscle`` / ``pneumatics`` / ``valve`` table starts from the rig's own
    defaults (a 7 mm muscle, a 10 mm^2 valve), not from a bare parameter set's.
    """

    @model_validator(mode="before")
    @classmethod
    def _defaults_inside_given_tables(cls, data):
        """A given ``muscle`` / ``pneumatics`` / ``valve`` table starts from the rig's own
        defaults (7 mm muscle, 10 mm^2 valve), not from a bare parameter set's."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        for name in ("muscle", "pneumatics", "valve"):
            given = data.get(name)
            if isinstance(given, dict):
                default = cls.model_fields[name].default.model_dump()
                data[name] = {**default, **given}
        return data

    name: str = quantity("rig", "-", "Name of the test", "user")
    muscle: MuscleParams = MuscleParams(radius_mm=7.0)
    pneumatics: PneumaticParams = PneumaticParams()
    valve: ValveParams = quantity(
        ValveParams(max_area_mm2=10.0), "-",
        "Valve between supply and muscle, as a 3/3 path: command 1 (fully open to supply) "
        "from t = 0 unless a recorded command drives it (not used with a regulator)",
        "not in the paper: 8 mm^2 effective (C = 0.8), a 1/8 in solenoid valve of about 480 "
        "l/min")
    regulator: RegulatorParams | None = quantity(
        None, "-", "A proportional pressure regulator feeding the muscle instead of the valve "
        "(its set point in V drives the run); empty for the valve", "not in the paper")
    hysteresis: HysteresisParams | None = quantity(
        None, "-", "Hysteresis of the muscle's force; empty for none", "paper (none)")
    creep: CreepParams | None = quantity(
        None, "-", "Creep of the muscle's contraction; empty for none", "paper (none)")
    load_kg: float = quantity(30.0, "kg", "Mass hanging from the muscle (moves with its end)",
                              "paper Section III", ge=0.01, le=1000.0)
    preload_N: float = quantity(
        0.0, "N", "Constant force pulling the muscle towards its rest length besides the "
        "mass's weight (a pretensioned spring or cable)", "not in the paper (none)",
        ge=0.0, le=1.0e5)
    spring_rate_N_mm: float = si_quantity(
        0.0, "N/mm", "Rate K of a linear spring pulling the muscle towards its rest length, "
        "zero force at the rest length (F = K stroke)", "not in the paper (none)",
        si="spring_rate", si_unit="N/m", ge=0.0, le=1.0e4)
    saturating_force_N: float = quantity(
        0.0, "N", "Force F_sat at which a saturating spring levels off: F_sat (1 - exp(-stroke "
        "/ saturation_stroke_mm)) pulls the muscle towards its rest length (0: none)",
        "not in the paper (none); a load a record implies that rises over the first "
        "millimetres of stroke and levels off: fit it (pamsim fit-dynamic)", ge=0.0, le=1.0e5)
    saturation_stroke_mm: float = si_quantity(
        5.0, "mm", "Stroke s_sat over which the saturating spring takes up its force (1 - 1/e "
        "of it)", "not in the paper; fit it with saturating_force_N", si="saturation_stroke",
        si_unit="m", gt=0.0, le=1.0e3)
    stop: bool = quantity(True, "-", "Whether a stop holds the load at stop_stroke_mm",
                          "paper Section III: the load rests on a stop at the rest length")
    stop_stroke_mm: float = quantity(
        0.0, "mm", "Stroke at which the stop holds the load (0: at the rest length)",
        "paper Section III", ge=0.0, le=1000.0)
    dead_volume_cm3: float = si_quantity(
        0.0, "cm^3", "Volume of the tube and fittings between the valve and the muscle, filled "
        "and emptied with it", "not in the paper (none)", si="dead_volume", si_unit="m^3",
        ge=0.0, le=1.0e5)
    start_gauge_pressure_bar: float | None = si_quantity(
        None, "bar (gauge)", "Gauge pressure at which the test starts at rest, at the stroke "
        "that balances the load (on the stop if the muscle cannot lift it); empty for "
        "atmospheric, the load on its stop", "paper Section III: from atmospheric",
        si="start_gauge_pressure", si_unit="Pa", ge=0.0, le=19.0)
    gravity_m_s2: float = quantity(9.81, "m/s^2", "Gravitational acceleration", "standard gravity",
                                   gt=0.0, le=30.0)
    duration_s: float = quantity(1.0, "s", "Length of the test", "long enough to settle",
                                 ge=1.0e-3, le=1000.0)
    time_step_s: float = quantity(
        1.0e-4, "s", "Largest physics step of the compiled engine (each sample interval is a "
        "whole number of equal steps no larger than this, nor than the fastest time constant "
        "of a regulator's pressure loop)",
        "RK4 agrees with an event-located solve_ivp solution of the paper's three tests within "
        "1e-5 mm and 1e-6 bar at this step (0.2 um and 0.1 mbar at 1 ms)", gt=1.0e-7, le=0.01)

    @property
    def spring_rate(self) -> float:
        """K [N/m]."""
        return self.spring_rate_N_mm / MM

    @property
    def saturation_stroke(self) -> float:
        """s_sat [m]."""
        return self.saturation_stroke_mm * MM

    @property
    def dead_volume(self) -> float:
        """Dead volume [m^3]."""
        return self.dead_volume_cm3 * 1.0e-6

    @property
    def stop_stroke(self) -> float:
        """Stroke of the stop [m]."""
        return self.stop_stroke_mm * MM

    @property
    def stop_contraction(self) -> float:
        """Contraction ratio of the stop [-]."""
        return self.stop_stroke / self.muscle.rest_length

    @property
    def start_gauge_pressure(self) -> float:
        """Gauge pressure at the start [Pa] (0: atmospheric)."""
        return 0.0 if self.start_gauge_pressure_bar is None else self.start_gauge_pressure_bar * BAR

    def load_force(self, stroke: float) -> float:
        """Force pulling the muscle towards its rest length at ``stroke`` [m], at rest [N]
        (:func:`pamsim.laws.load.load_force`)."""
        from pamsim.laws.load import load_force

        return load_force(stroke, self.load_kg * self.gravity_m_s2, self.preload_N,
                          self.spring_rate, self.saturating_force_N, self.saturation_stroke)

    @model_validator(mode="after")
    def _iso6358_ratios(self) -> RigParams:
        problem = iso6358_ratio_problem(self.pneumatics, self.valve, "")
        if problem:
            raise ValueError(problem)
        return self

    @model_validator(mode="after")
    def _consistent(self) -> RigParams:
        eps_max = self.muscle.slack_contraction
        if self.stop and not self.stop_contraction < eps_max:
            raise ValueError(
                f"stop_stroke_mm = {self.stop_stroke_mm:g} mm is at or past the muscle's slack "
                f"stroke ({1e3 * eps_max * self.muscle.rest_length:.4g} mm), where it cannot "
                "pull")
        supply_gauge = (self.pneumatics.supply_pressure
                        - self.pneumatics.atmospheric_pressure) / BAR
        if self.start_gauge_pressure_bar is not None and \
                self.start_gauge_pressure_bar > supply_gauge:
            raise ValueError(
                f"start_gauge_pressure_bar = {self.start_gauge_pressure_bar:g} bar exceeds the "
                f"supply's gauge pressure ({supply_gauge:.4g} bar)")
        if not self.stop and not self.start_gauge_pressure_bar:
            raise ValueError(
                "stop = false needs a start_gauge_pressure_bar that holds the load: without a "
                "stop, a muscle at atmospheric pressure cannot hold the load and would be "
                "stretched past its rest length")
        return self


__all__ = ["CreepParams", "HysteresisParams", "RegulatorParams", "RigParams", "si_quantity"]
