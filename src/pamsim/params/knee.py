"""Parameter sets of the paper's knee: the muscles, the joint, the air, the valve, the PID.

The muscle, air and valve sets serve the single-muscle rig too (:mod:`pamsim.params.rig`).
"""
from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, model_validator

from pamsim.params.base import Params, quantity
from pamsim.units import BAR

#: Each static law's coefficients (its :class:`~pamsim.laws.static_models.StaticLaw`
#: parameters, in order) and the :class:`MuscleParams` field that holds each.
STATIC_LAW_FIELDS = {
    "tondu-lopez": {"braid_angle": "braid_angle_deg", "correction_k": "correction_k"},
    "chou-hannaford": {"braid_angle": "braid_angle_deg"},
    "tondu-lopez-elastic": {"braid_angle": "braid_angle_deg", "correction_k": "correction_k",
                            "elastic_stress": "elastic_stress_bar",
                            "elastic_stress_slope": "elastic_stress_slope_bar"},
    "tondu-lopez-pressure-k": {"braid_angle": "braid_angle_deg",
                               "correction_k_high": "correction_k",
                               "correction_k_excess": "correction_k_excess",
                               "correction_pressure": "correction_pressure_bar",
                               "threshold_stress": "threshold_stress_bar"},
    "reynolds": {"force_stress": "force_stress_bar", "force_gain": "force_gain",
                 "stiffness_stress": "stiffness_stress_bar", "stiffness_gain": "stiffness_gain"},
}
#: Fields that only some static laws read (the geometry fields are read by every plant).
_LAW_ONLY_FIELDS = ("correction_k", "elastic_stress_bar", "elastic_stress_slope_bar",
                    "correction_k_excess", "correction_pressure_bar", "threshold_stress_bar",
                    "force_stress_bar", "force_gain", "stiffness_stress_bar", "stiffness_gain")
_STRESS = "a stress on the rest cross section pi r0^2"
_FIT_STATIC = "pamsim fit-static writes it for your muscle (0: the law is Tondu-Lopez)"


class MuscleParams(Params):
    """A McKibben muscle: geometry, static force law and braid friction.

    ``static_law`` picks any law that ``pamsim fit-static`` fits
    (:mod:`pamsim.laws.static_models`; the paper's Eq. 2 is ``tondu-lopez``), with its
    coefficients in the fields that :data:`STATIC_LAW_FIELDS` names; a coefficient of
    another law may keep its default but not be set to anything else. The braid
    angle and radius also set the muscle's volume, whatever the law.
    """

    rest_length_m: float = quantity(0.30, "m", "Rest (initial) length l0 of the muscle",
                                    "paper Table I", ge=0.01, le=5.0)
    radius_mm: float = quantity(10.0, "mm", "Rest (initial) radius r0 of the muscle",
                                "paper Table I", ge=0.5, le=100.0)
    braid_angle_deg: float = quantity(
        20.0, "deg", "Initial braid angle alpha0 (below 54.74 deg the muscle contracts)",
        "paper Table I", ge=5.0, lt=54.7)
    correction_k: float = quantity(
        1.3, "-", "Tondu-Lopez correction factor k for the conical ends (1 = Chou-Hannaford)",
        "paper Fig. 5 and Tondu & Lopez 2000", ge=0.2, le=5.0)
    static_law: Literal["tondu-lopez", "chou-hannaford", "tondu-lopez-elastic",
                        "tondu-lopez-pressure-k", "reynolds"] = quantity(
        "tondu-lopez", "-", "Static force law (pamsim fit-static fits each; its coefficients "
        "are the fields named for it)", "paper Eq. 2 (Tondu-Lopez)")
    elastic_stress_bar: float = quantity(
        0.0, "bar", f"tondu-lopez-elastic: elastic stress s0 at rest length ({_STRESS})",
        _FIT_STATIC,
        si="elastic_stress", si_unit="Pa", ge=-20.0, le=20.0)
    elastic_stress_slope_bar: float = quantity(
        0.0, "bar", f"tondu-lopez-elastic: elastic stress s1 per unit contraction ({_STRESS})",
        _FIT_STATIC, si="elastic_stress_slope", si_unit="Pa", ge=-1000.0, le=1000.0)
    correction_k_excess: float = quantity(
        0.0, "-", "tondu-lopez-pressure-k: excess dk of k at zero pressure over correction_k "
        "(k(p) = correction_k + dk exp(-p / p_k))", _FIT_STATIC, ge=0.0, le=50.0)
    correction_pressure_bar: float = quantity(
        1.0, "bar", "tondu-lopez-pressure-k: pressure scale p_k of the excess of k",
        "pamsim fit-static writes it for your muscle", si="correction_pressure", si_unit="Pa",
        ge=0.01, le=100.0)
    threshold_stress_bar: float = quantity(
        0.0, "bar", f"tondu-lopez-pressure-k: threshold stress s0 ({_STRESS})", _FIT_STATIC,
        si="threshold_stress", si_unit="Pa", ge=-20.0, le=20.0)
    force_stress_bar: float = quantity(
        0.0, "bar", f"reynolds: contractile force at zero pressure, s_F ({_STRESS})",
        "pamsim fit-static writes it for your muscle", si="force_stress", si_unit="Pa",
        ge=-20.0, le=20.0)
    force_gain: float = quantity(
        14.0, "-", "reynolds: contractile force per unit pressure, on pi r0^2",
        "about the slope of Tondu-Lopez at rest length (alpha0 = 20 deg); pamsim fit-static "
        "writes it for your muscle", ge=-100.0, le=100.0)
    stiffness_stress_bar: float = quantity(
        0.0, "bar", f"reynolds: stiffness at zero pressure (force per unit contraction), s_K "
        f"({_STRESS})", "pamsim fit-static writes it for your muscle", si="stiffness_stress",
        si_unit="Pa", ge=-1000.0, le=1000.0)
    stiffness_gain: float = quantity(
        59.0, "-", "reynolds: stiffness per unit pressure, on pi r0^2",
        "about the slope of Tondu-Lopez at rest length (alpha0 = 20 deg, k = 1.3); pamsim "
        "fit-static writes it for your muscle", ge=-1000.0, le=1000.0)
    viscous_friction_Ns: float = quantity(
        300.0, "N s", "Viscous friction Cv on the contraction rate",
        "not in the paper: 1 kN per m/s of shortening (Cv / l0); alone it gives the "
        "closed-valve knee a damping ratio of 0.8 at theta = 0, which holds with Cc = 0 or "
        "while moving (Coulomb term saturated); at rest the smoothed Coulomb term adds Cc / w "
        "(1000 N s by default), overdamping it (pamsim.studies.analysis.linearise). The parameter "
        "tracking depends on most: fit it to your muscle", ge=0.0, le=1.0e5)
    coulomb_friction_N: float = quantity(
        10.0, "N", "Coulomb friction Cc of the braid",
        "not in the paper: about 1-2 % of the force at mid pressure, the order reported for "
        "braided muscles (Tondu & Lopez 2000)", ge=0.0, le=1.0e4)
    friction_rate_width_per_s: float = quantity(
        0.01, "1/s", "Width w of the smoothed sign tanh(rate / w) of Coulomb friction",
        "numerical: 4.3 deg/s of joint motion, small beside tracked rates, smooth enough "
        "for a 0.25 ms RK4 step", ge=1.0e-6, le=10.0)

    @property
    def rest_length(self) -> float:
        """l0 [m]."""
        return self.rest_length_m

    @property
    def radius(self) -> float:
        """r0 [m]."""
        return self.radius_mm * 1e-3

    @property
    def braid_angle(self) -> float:
        """alpha0 [rad]."""
        return math.radians(self.braid_angle_deg)

    @property
    def elastic_stress(self) -> float:
        """s0 of tondu-lopez-elastic [Pa]."""
        return self.elastic_stress_bar * BAR

    @property
    def elastic_stress_slope(self) -> float:
        """s1 of tondu-lopez-elastic [Pa]."""
        return self.elastic_stress_slope_bar * BAR

    @property
    def correction_pressure(self) -> float:
        """p_k of tondu-lopez-pressure-k [Pa]."""
        return self.correction_pressure_bar * BAR

    @property
    def threshold_stress(self) -> float:
        """s0 of tondu-lopez-pressure-k [Pa]."""
        return self.threshold_stress_bar * BAR

    @property
    def force_stress(self) -> float:
        """s_F of reynolds [Pa]."""
        return self.force_stress_bar * BAR

    @property
    def stiffness_stress(self) -> float:
        """s_K of reynolds [Pa]."""
        return self.stiffness_stress_bar * BAR

    def law_coefficients(self) -> tuple[float, ...]:
        """The static law's coefficients in SI, in the order its function takes them."""
        values = []
        for name, field in STATIC_LAW_FIELDS[self.static_law].items():
            values.append(self.braid_angle if field == "braid_angle_deg" else
                          getattr(self, field.removesuffix("_bar")) if field.endswith("_bar")
                          else getattr(self, field))
        return tuple(values)

    @property
    def slack_contraction(self) -> float:
        """Largest contraction at which the static force can pull, eps_max [-].

        Tondu-Lopez: ``(1 - sqrt(b / a)) / k`` (k = 1 for Chou-Hannaford; the high-pressure
        k for ``tondu-lopez-pressure-k``; the elastic law is slack there too). Reynolds:
        where its stress vanishes, ``(s_F + g_F p) / (s_K + g_K p)``, monotonic in p: the
        larger of its values at 0.01 and 20 bar where the muscle pulls at rest length (1
        where the stress never vanishes).
        """
        if self.static_law == "reynolds":
            ends = [0.0]
            for pressure in (0.01 * BAR, 20.0 * BAR):
                stiffness = self.stiffness_stress + self.stiffness_gain * pressure
                force = self.force_stress + self.force_gain * pressure
                if force > 0.0:
                    ends.append(force / stiffness if stiffness > 0.0 else 1.0)
            return min(max(ends), 1.0)
        a = 3.0 / math.tan(self.braid_angle) ** 2
        b = 1.0 / math.sin(self.braid_angle) ** 2
        k = 1.0 if self.static_law == "chou-hannaford" else self.correction_k
        return (1.0 - math.sqrt(b / a)) / k

    def inactive_fields(self) -> tuple[str, ...]:
        """The coefficients of the static laws this muscle does not use (a sweep over every
        parameter leaves them alone)."""
        used = set(STATIC_LAW_FIELDS[self.static_law].values())
        return tuple(name for name in _LAW_ONLY_FIELDS if name not in used)

    @model_validator(mode="after")
    def _coefficients_of_the_law(self) -> MuscleParams:
        used = set(STATIC_LAW_FIELDS[self.static_law].values())
        defaults = type(self).model_fields
        stray = [name for name in _LAW_ONLY_FIELDS if name in self.model_fields_set
                 and name not in used and getattr(self, name) != defaults[name].default]
        if stray:
            raise ValueError(
                f"{', '.join(stray)}: not a coefficient of static_law '{self.static_law}' (its "
                f"coefficients are {', '.join(STATIC_LAW_FIELDS[self.static_law].values())}); "
                "leave it out or choose the law that uses it")
        return self


class JointParams(Params):
    """The knee: pulley, shank and the muscles' contraction at theta = 0."""

    pulley_radius_mm: float = quantity(40.0, "mm", "Pulley radius Rp", "paper Table I",
                                       ge=1.0, le=500.0)
    shank_mass_kg: float = quantity(1.0, "kg", "Shank mass m", "paper Table I", ge=0.01,
                                    le=100.0)
    shank_length_m: float = quantity(0.40, "m", "Shank length l (centre of mass at l/2)",
                                     "paper Table I", ge=0.01, le=3.0)
    inertia_kgm2: float | None = quantity(
        None, "kg m^2", "Rotational inertia I about the knee; empty for a rod about its end",
        "not in the paper: a uniform rod about its end, m l^2 / 3", ge=1.0e-6, le=100.0)
    payload_kg: float = quantity(
        0.0, "kg", "Point mass carried at the end of the shank (a foot, a load)",
        "not in the paper (none)", ge=0.0, le=100.0)
    external_torque_Nm: float = quantity(
        0.0, "N m", "Constant external torque on the joint, positive as theta grows",
        "not in the paper (none)", ge=-1.0e3, le=1.0e3)
    gravity_m_s2: float = quantity(9.81, "m/s^2", "Gravitational acceleration g",
                                   "standard gravity", ge=0.0, le=30.0)
    initial_contraction: float = quantity(
        0.15, "-", "Contraction eps0 of both muscles at theta = 0",
        "not in the paper: half the slack contraction (0.297), so both muscles stay "
        "between 0 and eps_max over +-63 deg, which holds every reference", gt=0.0, lt=1.0)

    @property
    def pulley_radius(self) -> float:
        """Rp [m]."""
        return self.pulley_radius_mm * 1e-3

    @property
    def inertia(self) -> float:
        """I [kg m^2], ``m l^2 / 3`` unless given."""
        if self.inertia_kgm2 is not None:
            return self.inertia_kgm2
        return self.shank_mass_kg * self.shank_length_m**2 / 3.0


class PneumaticParams(Params):
    """Air, supply and atmosphere. Pressures are absolute."""

    supply_pressure_bar_abs: float = quantity(
        7.0, "bar (absolute)", "Supply pressure set on the regulator",
        "paper Table I gives 6 bar; read as gauge (what a regulator's gauge shows, and the "
        "condition at which valve makers rate nominal flow), i.e. 7 bar absolute",
        gt=1.0, le=20.0)
    atmospheric_pressure_bar_abs: float = quantity(1.0, "bar (absolute)", "Atmospheric pressure",
                                                   "paper Table I", ge=0.5, le=1.2)
    temperature_K: float = quantity(300.0, "K", "Air temperature (supply and muscles)",
                                    "paper Table I", gt=200.0, le=400.0)
    gas_constant_J_kgK: float = quantity(287.0, "J/(kg K)", "Specific gas constant of air",
                                         "paper Table I", ge=50.0, le=1000.0)
    heat_capacity_ratio: float = quantity(1.4, "-", "Ratio of specific heats gamma",
                                          "air", ge=1.05, le=1.7)
    polytropic_index: float = quantity(
        1.0, "-", "Polytropic index n of the muscle's pressure law (1 isothermal, 1.4 adiabatic)",
        "paper Eq. 6 is isothermal", ge=1.0, le=1.7)
    laminar_ratio: float = quantity(
        0.995, "-", "Pressure ratio above which the orifice flow is laminar (linear)",
        "ISO 6358 uses 0.995-0.999; the lower end keeps the model least stiff near set points",
        gt=0.6, le=0.9999)

    @property
    def supply_pressure(self) -> float:
        """Supply pressure [Pa, absolute]."""
        return self.supply_pressure_bar_abs * BAR

    @property
    def atmospheric_pressure(self) -> float:
        """Atmospheric pressure [Pa, absolute]."""
        return self.atmospheric_pressure_bar_abs * BAR

    @model_validator(mode="after")
    def _supply_above_atmosphere(self) -> PneumaticParams:
        if self.supply_pressure_bar_abs <= self.atmospheric_pressure_bar_abs:
            raise ValueError(
                "supply_pressure_bar_abs must exceed atmospheric_pressure_bar_abs "
                f"(got {self.supply_pressure_bar_abs} bar <= {self.atmospheric_pressure_bar_abs} bar)")
        return self


class ValveParams(Params):
    """Proportional 5/3 closed-centre valve: flow law of each path and opening dynamics.

    ``flow_law = "orifice"`` is the paper's Eqs. 4-5 with ``max_area_mm2`` and
    ``discharge_coefficient``; ``"iso6358"`` uses a datasheet's sonic conductance
    and critical ratio (:mod:`pamsim.laws.iso6358`). A command opens each path in
    proportion in both laws. ``bandwidth_hz`` adds a first-order lag between the
    command and the opening (empty: the spool follows the command at once).
    """

    max_area_mm2: float = quantity(
        41.5, "mm^2", "Orifice area A_max of one path at full opening",
        "not in the paper: with C = 0.8 an effective area of 33.2 mm^2, which passes 1960 "
        "l/min (ANR) from 6 to 5 bar gauge, about the 2000 l/min of a Festo MPYE-5-3/8 "
        "proportional valve (pamsim.laws.flow.nominal_flow)", ge=0.01, le=2000.0)
    discharge_coefficient: float = quantity(
        0.8, "-", "Discharge coefficient C of the orifice",
        "not in the paper: typical of sharp-edged spool ports (0.6-0.9)", ge=0.05, le=1.0)

    flow_law: Literal["orifice", "iso6358"] = quantity(
        "orifice", "-", "Flow law of the valve paths", "paper Eqs. 4-5 (orifice)")
    sonic_conductance_dm3_s_bar: float | None = quantity(
        None, "dm^3/(s bar)", "ISO 6358 sonic conductance C of one path at full opening; empty "
        "for the C whose choked flow equals the orifice's", "valve datasheet", ge=1.0e-3, le=1.0e3)
    critical_ratio: float = quantity(
        0.528, "-", "ISO 6358 critical pressure ratio b", "valve datasheet; 0.528 is an ideal "
        "orifice's", ge=0.0, lt=0.99)
    subsonic_exponent: float = quantity(0.5, "-", "ISO 6358 subsonic index m",
                                        "ISO 6358-1:2013 default", ge=0.1, le=2.0)
    bandwidth_hz: float | None = quantity(
        None, "Hz", "Bandwidth of a first-order lag from command to opening; empty for none",
        "not in the paper (ideal valve); e.g. about 100 Hz for a Festo MPYE", si="time_constant",
        ge=0.1, le=1.0e4)
    layout: Literal["5/3", "3/3-pair"] = quantity(
        "5/3", "-", "Valve layout: one 5/3 valve driving both muscles (one command), or one 3/3 "
        "valve per muscle (two commands, needed to set the pressure sum: co-contraction)",
        "paper Fig. 4 (5/3)")
    dead_band: float = quantity(
        0.0, "-", "Dead band of the spool: commands with |u| below it open nothing, and the "
        "rest of the range opens in proportion", "not in the paper (ideal spool)",
        ge=0.0, le=0.5)
    tube_length_m: float = quantity(
        0.0, "m", "Length of the tube from the valve to each muscle (its air is a dead volume "
        "added to the muscle's)", "not in the paper (the valve at the muscle)", ge=0.0,
        le=50.0)
    tube_bore_mm: float = quantity(
        4.0, "mm", "Inner diameter of that tube", "the bore of a common 6 mm push-in tube",
        gt=0.5, le=50.0)

    @property
    def tube_bore(self) -> float:
        """Bore of the tube [m]."""
        return self.tube_bore_mm * 1e-3

    @property
    def tube_volume(self) -> float:
        """Air volume of one tube, pi (d / 2)^2 L [m^3]."""
        return math.pi * (0.5 * self.tube_bore) ** 2 * self.tube_length_m

    @property
    def max_area(self) -> float:
        """A_max [m^2]."""
        return self.max_area_mm2 * 1e-6

    @property
    def sonic_conductance(self) -> float:
        """ISO 6358 C of one path at full opening [m^3/(s Pa)]."""
        from pamsim.laws.iso6358 import DM3_PER_S_BAR, sonic_conductance_from_orifice

        if self.sonic_conductance_dm3_s_bar is not None:
            return self.sonic_conductance_dm3_s_bar * DM3_PER_S_BAR
        return sonic_conductance_from_orifice(self.max_area * self.discharge_coefficient)

    @property
    def time_constant(self) -> float:
        """Time constant of the opening lag [s]; 0 for an ideal valve."""
        return 0.0 if self.bandwidth_hz is None else 1.0 / (2.0 * math.pi * self.bandwidth_hz)


def iso6358_ratio_problem(pneumatics: PneumaticParams, valve: ValveParams,
                          prefix: str) -> str | None:
    """Why an ISO 6358 valve's critical ratio does not suit the laminar threshold, or None.

    The ISO 6358 law is choked below the critical ratio b, subsonic from b to the
    laminar threshold, and laminar (linear) above it: b must lie below the threshold,
    or the flow jumps at r = b.
    """
    if valve.flow_law == "iso6358" and not valve.critical_ratio < pneumatics.laminar_ratio:
        return (f"{prefix}valve.critical_ratio ({valve.critical_ratio:g}) must be below "
                f"{prefix}pneumatics.laminar_ratio ({pneumatics.laminar_ratio:g}) for the ISO 6358 "
                "law: the flow is choked below b, subsonic from b to the laminar threshold and "
                "laminar above it, and would jump at r = b")
    return None


class KneeParams(Params):
    """The paper's knee joint: two antagonistic muscles, a pulley, a valve.

    ``muscle`` describes both muscles; a ``flexor`` or ``extensor`` table, when
    given, starts from ``muscle`` and changes only the fields it names, so the two
    muscles may differ (:attr:`muscles` resolves them).
    """

    @model_validator(mode="before")
    @classmethod
    def _muscle_tables_start_from_muscle(cls, data):
        if not isinstance(data, dict):
            return data
        data = dict(data)
        base = data.get("muscle", MuscleParams())
        if isinstance(base, BaseModel):
            base = base.model_dump()
        if not isinstance(base, dict):
            return data  # the muscle table's own error is reported
        for name in ("flexor", "extensor"):
            given = data.get(name)
            if isinstance(given, dict):
                data[name] = {**base, **given}
        return data

    muscle: MuscleParams = MuscleParams()
    flexor: MuscleParams | None = quantity(
        None, "-", "The flexor (muscle 1, shortens as theta grows) where it differs from "
        "`muscle`; empty for `muscle`", "paper Table I (identical muscles)")
    extensor: MuscleParams | None = quantity(
        None, "-", "The extensor (muscle 2) where it differs from `muscle`; empty for `muscle`",
        "paper Table I (identical muscles)")
    joint: JointParams = JointParams()
    pneumatics: PneumaticParams = PneumaticParams()
    valve: ValveParams = ValveParams()

    @property
    def muscles(self) -> tuple[MuscleParams, MuscleParams]:
        """``(flexor, extensor)``, resolved against ``muscle``."""
        return (self.flexor or self.muscle, self.extensor or self.muscle)

    @model_validator(mode="after")
    def _contraction_below_slack(self) -> KneeParams:
        for name, muscle in zip(("flexor", "extensor"), self.muscles):
            eps_max = muscle.slack_contraction
            if not 0.0 < self.joint.initial_contraction < eps_max:
                which = "this muscle" if self.flexor is None and self.extensor is None else (
                    f"the {name}")
                raise ValueError(
                    f"joint.initial_contraction must be in (0, {eps_max:.4f}), the slack "
                    f"contraction of {which} (it depends on braid_angle_deg and correction_k); "
                    f"got {self.joint.initial_contraction}")
        return self

    @model_validator(mode="after")
    def _iso6358_ratios(self) -> KneeParams:
        problem = iso6358_ratio_problem(self.pneumatics, self.valve, "")
        if problem:
            raise ValueError(problem)
        return self


__all__ = ["STATIC_LAW_FIELDS", "JointParams", "KneeParams", "MuscleParams",
           "PneumaticParams", "ValveParams", "iso6358_ratio_problem"]
