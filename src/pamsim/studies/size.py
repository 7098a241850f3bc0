"""Sizing the knee for a motion: which muscle, rest length, pulley and valve reach it.

``pamsim size SCENARIO --out DIR`` searches, for the scenario's reference, the muscle of a
catalogue (the paper's, the two Festo muscles whose measured force maps pamsim ships, each
fitted with the Tondu-Lopez law, and any ``muscle.toml`` a user fitted), its rest length
``l0``, the pulley radius ``Rp`` and the muscles' contraction at 0 deg ``eps0``, then the
valve. A design is **feasible** when, over one period of the reference (its stride or
period; else the whole run):

1. **Torque**: at every sample the static-force difference the motion needs (the knee's
   inverse dynamics, paper Eq. 7, ``(I + m_p l^2) theta'' + (m/2 + m_p) g l sin theta -
   tau_ext``, over ``Rp``, plus the braid friction at the sample's rate, Eq. 3) lies
   within ``1 - margin`` of what the muscles give at full supply (one muscle at the
   supply's gauge pressure, the other at atmosphere, Eq. 2 or the muscle's own law);
2. **Reach**: the joint holds every angle from 0 deg to the reference's extremes, widened
   by :data:`ANGLE_MARGIN_DEG`, against gravity with the same margin, and no muscle is
   stretched past its rest length there (contraction below 0); so ``pamsim check`` gives
   no reach warning.

Among the feasible designs the one of least **cost** is chosen: the muscles' volume at
rest (``volume``, the default: the smallest muscle, ``pi r0^2 l0``), or the air they take
from the supply per period (``air``). The air is that of the model-based controllers' rule
(the pressure sum held at the supply's gauge pressure, the start state's, and the pressures
that give the needed force difference,
:func:`pamsim.controllers.inverse.desired_pressures`), each muscle's inflow
``m' = (V P' / n + P V') / (R T)`` (Eq. 6) summed where it is positive; it favours long
muscles at small contractions, whose pressures and volumes swing least. The pulley is the
scenario's unless a range is given (``pulley_mm``): a small pulley needs the least muscle,
but leaves the joint soft. The **valve** is then sized to the demand: its area (orifice
law) or sonic conductance (ISO 6358) grown, if needed, so that the demanded flow takes at
most :data:`VALVE_SHARE` of its full opening at every sample (the rest is the feedback's),
with the scenario's own flow law at the demanded pressures; a valve that suffices is kept.

A leg's one-joint pairs are sized the same way for their joints' demand, from the chain's
inverse dynamics (:func:`size_leg`).

The search is a grid (:data:`REST_LENGTHS_M`, pulleys every :data:`PULLEY_STEP_MM`, contractions
in steps of :data:`CONTRACTION_STEP`), evaluated in arrays; the chosen design is checked
by the same reach test ``pamsim check`` runs, and run once with the scenario's controller.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pamsim.laws.geometry import (
    volume_coefficients,
    volume_from_coefficients,
    volume_rate_from_coefficients,
)
from pamsim.laws.static_models import get_law
from pamsim.params import MuscleParams

#: Rest lengths searched [m]: 10 mm steps (pneumatic muscles are cut to length).
REST_LENGTHS_M = np.round(np.arange(0.10, 1.0001, 0.01), 3)
#: Step of the pulley radii searched within ``pulley_mm`` [mm].
PULLEY_STEP_MM = 1.0
#: Widest pulley range searched [mm].
PULLEY_LIMITS_MM = (5.0, 200.0)
#: Step of the contraction at 0 deg searched [-], from one step to the slack contraction.
CONTRACTION_STEP = 0.01
#: Default torque margin: the motion needs at most 1 - margin of the full-supply torque.
DEFAULT_MARGIN = 0.2
#: The leg's default margin: its model-based controller tracks a design sized with 20 %
#: worse than the default leg at the ankle (7 % NRMSE on the shipped gait), with 40 % as well.
LEG_MARGIN = 0.4
#: The reference's extremes are widened by this for the reach test [deg].
ANGLE_MARGIN_DEG = 5.0
#: Share of the valve's full opening the demanded flow may take (the rest is feedback's).
VALVE_SHARE = 0.5
#: Samples of the reference's period the demand is evaluated at.
SAMPLES = 250
COSTS = ("air", "volume")
FESTO_SOURCE = ("M. Martens, I. Boblan, Modeling the Static Force of a Festo Pneumatic Muscle "
                "Actuator, Actuators 6(4), 33, 2017, Appendix {appendix} (measured force map "
                "shipped with pamsim)")


@dataclass(frozen=True)
class CatalogueMuscle:
    """A muscle the search may choose: its law and radius; its rest length is searched."""

    name: str
    muscle: MuscleParams
    source: str


def catalogue(files=(), friction_from: MuscleParams | None = None) -> list[CatalogueMuscle]:
    """The muscles :func:`size_knee` chooses from.

    The paper's Table I muscle, the Festo DMSP-20-300 and DMSP-10-250 with the
    Tondu-Lopez law fitted to their shipped force maps (:func:`pamsim.identify.static.fit_static`,
    as ``pamsim fit-static --model tondu-lopez`` does), and each TOML file in ``files``
    holding a ``[plant.muscle]`` table (what ``pamsim fit-static`` writes as
    ``muscle.toml``), or a ``[muscle]`` table. Their friction is ``friction_from``'s (the
    scenario's muscle): the maps are static.
    """
    from pamsim.identify.data import (
        FESTO_DMSP_10_250_RADIUS,
        FESTO_DMSP_20_300_RADIUS,
        festo_dmsp_10_250,
        festo_dmsp_20_300,
    )
    from pamsim.identify.static import fit_static

    base = friction_from or MuscleParams()
    friction = {name: getattr(base, name) for name in
                ("viscous_friction_Ns", "coulomb_friction_N", "friction_rate_width_per_s")}
    out = [CatalogueMuscle("paper", MuscleParams(**friction),
                           "paper Table I (r0 = 10 mm, alpha0 = 20 deg, k = 1.3)")]
    for name, force_map, radius, appendix in (
            ("festo-dmsp-20", festo_dmsp_20_300, FESTO_DMSP_20_300_RADIUS, "A1"),
            ("festo-dmsp-10", festo_dmsp_10_250, FESTO_DMSP_10_250_RADIUS, "A2")):
        fit = fit_static(force_map(), "tondu-lopez", radius)
        fields = fit.muscle_fields(0.3)
        out.append(CatalogueMuscle(
            name, MuscleParams(**{**fields, **friction}),
            f"Tondu-Lopez law fitted by pamsim fit-static ({fit.parameter_text()}, NRMSE "
            f"{fit.in_sample.nrmse_pct:.2f} % of the force range) to "
            + FESTO_SOURCE.format(appendix=appendix)))
    for path in files:
        out.append(_muscle_file(Path(path), friction))
    names = [m.name for m in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"--muscle: two muscles are named {repeated[0]!r} (a file's name is "
                         "its stem); rename one file")
    return out


def _muscle_file(path: Path, friction: dict) -> CatalogueMuscle:
    from pydantic import ValidationError

    from pamsim.config_io import ConfigError, describe_error, read_toml

    class MuscleFileError(ConfigError):
        kind = "muscle file (--muscle)"

    data = read_toml(path, MuscleFileError)
    table = data.get("plant", {}).get("muscle") if isinstance(data.get("plant"), dict) else None
    table = table if table is not None else data.get("muscle")
    if not isinstance(table, dict):
        raise ValueError(f"{path}: no [plant.muscle] (or [muscle]) table: a muscle file is "
                         "what pamsim fit-static writes as muscle.toml")
    try:
        muscle = MuscleParams(**{**friction, **table})
    except ValidationError as error:
        problems = "; ".join(describe_error(e, MuscleParams) for e in error.errors())
        raise ValueError(f"{path}: [plant.muscle]: {problems}") from None
    return CatalogueMuscle(path.stem, muscle, f"{path.name} (a muscle of your own)")


@dataclass(frozen=True)
class Demand:
    """What a reference asks of the knee over one period (SI).

    ``theta`` is the smooth motion the reference's rate and acceleration describe (the
    integral of the rate, for a reference held in samples), ``sent`` the angles the
    controller is sent."""

    time: np.ndarray
    theta: np.ndarray
    sent: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    torque: np.ndarray
    period_s: float
    period_kind: str

    @property
    def dt(self) -> float:
        return float(self.time[1] - self.time[0])


def reference_period(scenario) -> tuple[float, str]:
    """One period of the reference [s] and what it is (stride, period, or the whole run)."""
    reference = scenario.reference
    duration = scenario.simulation.duration_s
    for name, what in (("stride_s", "stride"), ("period_s", "period")):
        value = getattr(reference, name, None)
        if value is not None and value <= duration:
            return float(value), what
    return float(duration), "run"


def demand(scenario, samples: int = SAMPLES) -> Demand:
    """The reference's angle, rate and acceleration over one period and the muscles' torque
    the motion needs (the knee's inverse dynamics, without the muscles' friction)."""
    from pamsim.laws.joint import loaded_joint_torque

    period, kind = reference_period(scenario)
    time = np.arange(samples) * (period / samples)
    sent = np.asarray(scenario.reference.sample(time), dtype=np.float64)
    omega, alpha = (np.asarray(v, dtype=np.float64) for v in scenario.reference.derivatives(time))
    theta = sent
    if np.any(omega != 0.0):  # the smooth motion: the rate integrated, centred on the samples
        step = period / samples
        integral = np.concatenate(([0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * step)))
        theta = integral + np.mean(sent - integral)
    j = scenario.plant.joint
    torque = np.vectorize(loaded_joint_torque)(theta, alpha, j.shank_mass_kg, j.shank_length_m,
                                                 j.inertia, j.gravity_m_s2, j.payload_kg,
                                                 j.external_torque_Nm)
    return Demand(time, theta, sent, omega, alpha, np.asarray(torque, dtype=np.float64), period,
                  kind)


def _force(muscle: MuscleParams, p_gauge, eps):
    """Static force [N] of ``muscle`` (its own law), clamped at 0 where it is slack."""
    law = get_law(muscle.static_law)
    return np.maximum(law.force(p_gauge, eps, muscle.law_coefficients(), muscle.radius), 0.0)


def _friction(muscle: MuscleParams, eps_rate):
    """Braid friction [N] at contraction rates ``eps_rate`` (an array): paper Eq. 3, as
    :func:`pamsim.laws.muscle.friction_force`."""
    rate = np.asarray(eps_rate, dtype=np.float64)
    return (muscle.viscous_friction_Ns * rate
            + muscle.coulomb_friction_N * np.tanh(rate / muscle.friction_rate_width_per_s))


@dataclass
class Design:
    """One design: muscle, rest length [m], pulley radius [m], contraction at 0 deg."""

    muscle: CatalogueMuscle
    rest_length: float
    pulley_radius: float
    eps0: float
    air_kg: float = math.nan
    volume_m3: float = math.nan
    torque_use: float = math.nan
    extra: dict = field(default_factory=dict)


def _held_sum_pressures(muscle, eps1, eps2, needed, total):
    """Gauge pressures with ``p1 + p2 = total`` whose static forces differ by ``needed``,
    by bisection on p1 (any static law, monotonic in pressure), each within [0, total]."""
    low = np.zeros(np.broadcast(eps1, needed).shape)
    high = np.full_like(low, total)
    for _ in range(40):
        middle = 0.5 * (low + high)
        more = _force(muscle, middle, eps1) - _force(muscle, total - middle, eps2) < needed
        low = np.where(more, middle, low)
        high = np.where(more, high, middle)
    p1 = 0.5 * (low + high)
    return p1, total - p1


def _pressures(muscle, eps1, eps2, needed, total, linear):
    if not linear:
        return _held_sum_pressures(muscle, eps1, eps2, needed, total)
    g1, g2 = _force(muscle, total, eps1) / total, _force(muscle, total, eps2) / total
    both = g1 + g2
    with np.errstate(invalid="ignore", divide="ignore"):
        p1 = np.where(both > 0.0, (needed + g2 * total) / np.where(both > 0, both, 1.0),
                      0.5 * total)
    p1 = np.clip(p1, 0.0, total)
    return p1, total - p1


def _is_linear(muscle: MuscleParams, total: float) -> bool:
    """Whether the law's force is proportional to the gauge pressure (Tondu-Lopez,
    Chou-Hannaford): then the held-sum pressures are solved in closed form."""
    eps = np.linspace(0.0, muscle.slack_contraction, 7)
    full, half, none = (_force(muscle, p, eps) for p in (total, 0.5 * total, 0.0))
    scale = max(float(np.max(full)), 1e-9)
    return bool(np.max(np.abs(full - 2.0 * half)) < 1e-9 * scale and np.max(none) == 0.0)


def _air_and_volumes(muscle, scenario, d: Demand, l0, rp, eps0, needed, total, linear):
    """Air per period [kg] of the held-sum rule and its parts, for arrays of designs
    (broadcast against the samples on the last axis)."""
    g = scenario.plant.pneumatics
    tube = _tube_volume(scenario.plant.valve)
    scale, cos2 = volume_coefficients.py_func(muscle.radius, muscle.braid_angle)
    shift = rp * d.theta / l0
    rate = rp * d.omega / l0
    eps = (eps0 + shift, eps0 - shift)
    p1, p2 = _pressures(muscle, eps[0], eps[1], needed, total, linear)
    rt = g.gas_constant_J_kgK * g.temperature_K
    air = 0.0
    flows = []
    for eps_i, rate_i, p_i in ((eps[0], rate, p1), (eps[1], -rate, p2)):
        volume = volume_from_coefficients.py_func(eps_i, scale, cos2, l0) + tube
        volume_rate = volume_rate_from_coefficients.py_func(eps_i, rate_i, scale, cos2, l0)
        pressure = p_i + g.atmospheric_pressure
        pressure_rate = (np.roll(p_i, -1, axis=-1) - np.roll(p_i, 1, axis=-1)) / (2.0 * d.dt)
        if d.period_kind == "run":  # not periodic: one-sided at the ends
            pressure_rate = np.gradient(p_i, d.dt, axis=-1)
        flow = (volume * pressure_rate / g.polytropic_index + pressure * volume_rate) / rt
        flows.append(flow)
        air = air + np.sum(np.maximum(flow, 0.0), axis=-1) * d.dt
    return air, (p1, p2), flows, eps


def _tube_volume(valve) -> float:
    length, bore = valve.tube_length_m, valve.tube_bore_mm
    if not length or not bore:
        return 0.0
    return math.pi * (0.5e-3 * bore) ** 2 * length


def _envelope(muscle, l0, rp, eps0, theta, total):
    """Most and least static force difference the muscles give at ``theta`` [N]."""
    shift = rp * theta / l0
    eps1, eps2 = eps0 + shift, eps0 - shift
    most = _force(muscle, total, eps1) - _force(muscle, 0.0, eps2)
    least = _force(muscle, 0.0, eps1) - _force(muscle, total, eps2)
    return most, least, eps1, eps2


def _reach_angles(d: Demand) -> np.ndarray:
    """Angles [rad] the joint must hold: from 0 to each extreme, widened."""
    widen = math.radians(ANGLE_MARGIN_DEG)
    low = min(0.0, float(np.min(d.theta)), float(np.min(d.sent))) - widen
    high = max(0.0, float(np.max(d.theta)), float(np.max(d.sent))) + widen
    return np.linspace(low, high, 121)


@dataclass
class SizeResult:
    """What :func:`size_knee` found."""

    chosen: Design
    given: dict
    demand: Demand
    margin: float
    cost: str
    candidates: int
    feasible: int
    by_muscle: dict
    valve: dict
    catalogue: list
    pulley_range_mm: tuple = ()
    notes: list = field(default_factory=list)
    scenario: object = None
    check: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        c = self.chosen
        return {
            "cost": self.cost,
            "margin": self.margin,
            "angle_margin_deg": ANGLE_MARGIN_DEG,
            "valve_share": VALVE_SHARE,
            "period_s": self.demand.period_s,
            "period_kind": self.demand.period_kind,
            "reference_range_deg": [math.degrees(float(np.min(self.demand.sent))),
                                    math.degrees(float(np.max(self.demand.sent)))],
            "peak_muscle_torque_Nm": float(np.max(np.abs(self.demand.torque))),
            "pulley_range_mm": list(self.pulley_range_mm),
            "rest_length_range_m": [float(REST_LENGTHS_M[0]), float(REST_LENGTHS_M[-1])],
            "candidates": self.candidates,
            "feasible": self.feasible,
            "chosen": {"muscle": c.muscle.name, "muscle_source": c.muscle.source,
                       "rest_length_m": c.rest_length, "pulley_radius_mm": 1e3 * c.pulley_radius,
                       "initial_contraction": c.eps0, "air_g_per_period": 1e3 * c.air_kg,
                       "muscle_volume_cm3": 1e6 * c.volume_m3,
                       "torque_use": c.torque_use, **self.valve},
            "given": self.given,
            "best_by_muscle": self.by_muscle,
            "catalogue": [{"name": m.name, "source": m.source} for m in self.catalogue],
            "notes": self.notes,
            "check": self.check,
        }


def _evaluate(scenario, d: Demand, muscle: CatalogueMuscle, l0, rp, eps0, total, margin,
              linear, reach):
    """Feasibility, air and torque use of designs at one pulley radius: ``l0`` and ``eps0``
    flat arrays of candidates (or scalars); the samples on the last axis."""
    m = muscle.muscle
    l0, eps0 = np.atleast_1d(l0)[:, None], np.atleast_1d(eps0)[:, None]
    rate = rp * d.omega / l0
    needed = d.torque / rp + _friction(m, rate) - _friction(m, -rate)
    most, least, eps1, eps2 = _envelope(m, l0, rp, eps0, d.theta, total)
    with np.errstate(invalid="ignore", divide="ignore"):
        use = np.maximum(np.where(needed > 0, needed / np.where(most > 0, most, np.nan), 0.0),
                         np.where(needed < 0, needed / np.where(least < 0, least, np.nan), 0.0))
    use = np.where(np.isnan(use), np.inf, use)
    worst = np.max(use, axis=-1)
    ok = worst <= 1.0 - margin
    j = scenario.plant.joint
    hold = ((0.5 * j.shank_mass_kg + j.payload_kg) * j.gravity_m_s2 * j.shank_length_m
            * np.sin(reach) - j.external_torque_Nm) / rp
    most_r, least_r, e1, e2 = _envelope(m, l0, rp, eps0, reach, total)
    ok &= np.all((hold <= (1.0 - margin) * most_r) & (hold >= (1.0 - margin) * least_r), axis=-1)
    ok &= np.all((e1 >= 0.0) & (e2 >= 0.0), axis=-1)
    air = np.full(ok.shape, np.inf)
    if np.any(ok):
        a, *_ = _air_and_volumes(m, scenario, d, l0[ok], rp, eps0[ok], needed[ok], total,
                                 linear)
        air[ok] = a
    return ok, air, worst


def _travel_ok(l0, eps0, rp, reach, eps_max):
    """Designs whose muscles stay between rest length and slack over ``reach`` (cheap: its
    extremes only), as a mask over flat candidates."""
    low, high = float(reach[0]), float(reach[-1])
    return ((eps0 + rp * low / l0 >= 0.0) & (eps0 - rp * high / l0 >= 0.0)
            & (eps0 + rp * high / l0 < eps_max) & (eps0 - rp * low / l0 < eps_max))


def pulley_radii(scenario, pulley_mm=None) -> np.ndarray:
    """The pulley radii searched [mm]: the scenario's own, or every
    :data:`PULLEY_STEP_MM` of ``pulley_mm = (low, high)``."""
    if pulley_mm is None and scenario is not None:
        return np.array([scenario.plant.joint.pulley_radius_mm])
    low, high = (float(v) for v in pulley_mm)
    if not PULLEY_LIMITS_MM[0] <= low <= high <= PULLEY_LIMITS_MM[1]:
        raise ValueError(f"--pulley-mm must be LOW:HIGH with {PULLEY_LIMITS_MM[0]:g} <= LOW <= "
                         f"HIGH <= {PULLEY_LIMITS_MM[1]:g} [mm]; got {low:g}:{high:g}")
    return np.arange(low, high + 0.5 * PULLEY_STEP_MM, PULLEY_STEP_MM)


def size_knee(scenario, *, margin: float = DEFAULT_MARGIN, cost: str = "volume",
              muscles=(), pulley_mm=None, progress=None) -> SizeResult:
    """Search the catalogue and grid for the knee design of least cost that reaches the
    scenario's reference (module docstring); the valve sized to its demand.

    ``pulley_mm`` is ``(low, high)`` [mm] to search the pulley too; None keeps the
    scenario's (the pulley is often the mechanism's)."""
    if cost not in COSTS:
        raise ValueError(f"--cost must be one of {', '.join(COSTS)}; got {cost!r}")
    if not 0.0 <= margin < 0.9:
        raise ValueError(f"--margin must be in [0, 0.9) (a fraction of the full-supply "
                         f"torque); got {margin}")
    plant = scenario.plant
    g = plant.pneumatics
    total = g.supply_pressure - g.atmospheric_pressure
    d = demand(scenario)
    reach = _reach_angles(d)
    radii = pulley_radii(scenario, pulley_mm)
    entries = catalogue(muscles, friction_from=plant.muscles[0])
    best, by_muscle, candidates, feasible = None, {}, 0, 0
    for k, entry in enumerate(entries):
        m = entry.muscle
        linear = _is_linear(m, total)
        eps_max = m.slack_contraction
        contractions = np.round(np.arange(CONTRACTION_STEP, eps_max - 0.5 * CONTRACTION_STEP,
                                          CONTRACTION_STEP), 4)
        if contractions.size == 0:
            continue
        grid_l0, grid_eps0 = (a.ravel() for a in np.meshgrid(REST_LENGTHS_M, contractions,
                                                              indexing="ij"))
        entry_best = None
        for rp_mm in radii:
            rp = 1e-3 * float(rp_mm)
            candidates += grid_l0.size
            keep = _travel_ok(grid_l0, grid_eps0, rp, reach, eps_max)
            if not np.any(keep):
                continue
            l0s, eps0s = grid_l0[keep], grid_eps0[keep]
            ok, air, worst = _evaluate(scenario, d, entry, l0s, rp, eps0s, total, margin,
                                       linear, reach)
            feasible += int(np.count_nonzero(ok))
            if not np.any(ok):
                continue
            volume = math.pi * m.radius ** 2 * l0s
            score = np.where(ok, air if cost == "air" else volume + 1e-12 * air, np.inf)
            i = int(np.argmin(score))
            design = Design(entry, float(l0s[i]), rp, float(eps0s[i]), air_kg=float(air[i]),
                            volume_m3=float(volume[i]), torque_use=float(worst[i]))
            key = design.air_kg if cost == "air" else (design.volume_m3, design.air_kg)
            if entry_best is None or key < entry_best[0]:
                entry_best = (key, design)
        if progress is not None:
            progress(k + 1, len(entries), entry.name)
        if entry_best is None:
            by_muscle[entry.name] = None
            continue
        design = entry_best[1]
        by_muscle[entry.name] = {"rest_length_m": design.rest_length,
                                 "pulley_radius_mm": 1e3 * design.pulley_radius,
                                 "initial_contraction": design.eps0,
                                 "air_g_per_period": 1e3 * design.air_kg,
                                 "muscle_volume_cm3": 1e6 * design.volume_m3}
        if best is None or entry_best[0] < best[0]:
            best = entry_best
    if best is None:
        raise ValueError(
            f"no design of the catalogue ({', '.join(e.name for e in entries)}; rest lengths "
            f"{REST_LENGTHS_M[0]:g}..{REST_LENGTHS_M[-1]:g} m, pulleys "
            f"{radii[0]:g}..{radii[-1]:g} mm) reaches this reference with "
            f"a {100 * margin:g} % torque margin at {g.supply_pressure_bar_abs:g} bar absolute: "
            f"it needs up to {np.max(np.abs(d.torque)):.3g} N m; raise the supply pressure, "
            "lower --margin, or add a stronger muscle (--muscle)")
    chosen = best[1]
    valve = size_valve(scenario, d, chosen, total)
    notes = []
    for name, value, values, unit in (
            ("rest length", chosen.rest_length, REST_LENGTHS_M, "m"),
            ("pulley radius", 1e3 * chosen.pulley_radius, radii, "mm")):
        if values.size > 1 and value in (values[0], values[-1]):
            side = "lower" if value == values[0] else "upper"
            notes.append(f"the {name} ({value:g} {unit}) is at the {side} end of the range "
                         f"searched ({values[0]:g}..{values[-1]:g} {unit}): a design beyond it "
                         "may cost less")
    result = SizeResult(chosen=chosen, given=_given(scenario, d, total, margin), demand=d,
                        margin=margin, cost=cost, candidates=candidates, feasible=feasible,
                        by_muscle=by_muscle, valve=valve, catalogue=entries,
                        pulley_range_mm=(float(radii[0]), float(radii[-1])), notes=notes)
    result.scenario = sized_scenario(scenario, result)
    return result


def _given(scenario, d: Demand, total: float, margin: float) -> dict:
    """The scenario's own design on the same tests."""
    plant = scenario.plant
    flexor = plant.muscles[0]
    j = plant.joint
    entry = CatalogueMuscle("scenario", flexor, "the scenario's")
    ok, air, worst = _evaluate(scenario, d, entry, flexor.rest_length, j.pulley_radius,
                               j.initial_contraction, total, margin,
                               _is_linear(flexor, total), _reach_angles(d))
    ok, air, worst = bool(ok[0]), float(air[0]), float(worst[0])
    reach = _reach_angles(d)
    *_, e1, e2 = _envelope(flexor, flexor.rest_length, j.pulley_radius, j.initial_contraction,
                           reach, total)
    stretched = reach[(e1 < 0.0) | (e2 < 0.0)]
    why = []
    if stretched.size:
        beyond = stretched[np.argmin(np.abs(stretched))]
        why.append(f"a muscle is stretched past its rest length from {math.degrees(beyond):.1f} "
                   "deg")
    if not math.isfinite(worst):
        why.append("a muscle is slack (past its largest contraction) where the motion needs "
                   "its pull")
    elif worst > 1.0 - margin:
        why.append(f"the motion needs {100 * worst:.0f} % of its full-supply torque")
    if not ok and not why:
        why.append("the joint does not hold the reference's angles against gravity")
    return {"rest_length_m": flexor.rest_length, "pulley_radius_mm": j.pulley_radius_mm,
            "initial_contraction": j.initial_contraction, "feasible": ok,
            "torque_use": worst if math.isfinite(worst) else None,
            "air_g_per_period": 1e3 * air if math.isfinite(air) else None,
            "identical_muscles": plant.flexor is None and plant.extensor is None,
            "why_not": why}


def size_valve(scenario, d: Demand, design: Design, total: float) -> dict:
    """Scale the scenario's valve so the design's demanded flows take at most
    :data:`VALVE_SHARE` of its full opening (module docstring)."""
    from pamsim.plants.knee import P_EXTENSOR, P_FLEXOR, VALVE, VALVE_2, muscle_flows, pack

    m = design.muscle.muscle
    rp, l0, eps0 = design.pulley_radius, design.rest_length, design.eps0
    rate = rp * d.omega / l0
    needed = d.torque / rp + _friction(m, rate) - _friction(m, -rate)
    air, (p1, p2), flows, _ = _air_and_volumes(m, scenario, d, l0, rp, eps0, needed, total,
                                               _is_linear(m, total))
    valve = scenario.plant.valve
    p = pack(_with_design(scenario.plant, design))
    atm = scenario.plant.pneumatics.atmospheric_pressure
    x = np.zeros(8)
    worst = 0.0
    for k in range(d.time.size):
        x[P_FLEXOR], x[P_EXTENSOR] = p1[k] + atm, p2[k] + atm
        x[VALVE], x[VALVE_2] = 1.0, -1.0
        fill1, vent2 = muscle_flows(x, (1.0, -1.0), p)
        x[VALVE], x[VALVE_2] = -1.0, 1.0
        vent1, fill2 = muscle_flows(x, (-1.0, 1.0), p)
        for flow, into, out in ((flows[0][k], fill1, vent1), (flows[1][k], fill2, vent2)):
            full = into if flow >= 0.0 else out
            if flow != 0.0:
                worst = max(worst, abs(flow) / abs(full) if full != 0.0 else math.inf)
    if not math.isfinite(worst):
        raise ValueError("the demanded pressures reach the supply's: no valve passes the "
                         "flow there; lower the margin's use (a larger --margin)")
    scale = max(worst / VALVE_SHARE, 1.0)  # grown when needed, never shrunk
    out = {"valve_flow_law": valve.flow_law, "valve_scale": scale,
           "demanded_opening_with_given_valve": worst}
    grow = _round_up if scale > 1.0 else (lambda value: value)
    if valve.flow_law == "orifice":
        out["max_area_mm2"] = grow(valve.max_area_mm2 * scale)
        out["given_max_area_mm2"] = valve.max_area_mm2
    else:
        conductance = valve.sonic_conductance_dm3_s_bar
        if conductance is None:
            raise ValueError("the valve's ISO 6358 conductance is derived from its area: size "
                             "it by the area (set flow_law = 'orifice' to size it), or give "
                             "sonic_conductance_dm3_s_bar")
        out["sonic_conductance_dm3_s_bar"] = grow(conductance * scale)
        out["given_sonic_conductance_dm3_s_bar"] = conductance
    return out


def _round_up(value: float) -> float:
    """Up to two significant digits (a valve is bought by size, not by the digit)."""
    if value <= 0.0:
        return value
    step = 10.0 ** (math.floor(math.log10(value)) - 1)
    return round(math.ceil(value / step - 1e-9) * step, 12)


def _with_design(plant, design: Design, valve: dict | None = None):
    """``plant`` with the design's muscles (both alike), pulley and contraction."""
    muscle = design.muscle.muscle.model_copy(update={"rest_length_m": design.rest_length})
    joint = plant.joint.model_copy(update={"pulley_radius_mm": 1e3 * design.pulley_radius,
                                           "initial_contraction": design.eps0})
    update = {"muscle": muscle, "flexor": None, "extensor": None, "joint": joint}
    if valve:
        update["valve"] = plant.valve.model_copy(update=valve)
    return type(plant).model_validate({**plant.model_dump(), **{
        k: (v.model_dump() if hasattr(v, "model_dump") else v) for k, v in update.items()}})


def sized_scenario(scenario, result: SizeResult):
    """``scenario`` with the chosen muscle, rest length, pulley, contraction and valve."""
    valve = {k: result.valve[k] for k in ("max_area_mm2", "sonic_conductance_dm3_s_bar")
             if k in result.valve}
    plant = _with_design(scenario.plant, result.chosen, valve=valve)
    return scenario.model_copy(update={"plant": plant})


def sized_sources(result: SizeResult) -> dict[str, str]:
    """Where each sized value came from, by dotted key, for ``sized.toml``."""
    c = result.chosen
    what = (f"sized by pamsim size (cost: {result.cost}; torque margin "
            f"{100 * result.margin:g} %; {result.feasible} of {result.candidates} designs "
            f"feasible)")
    sources = {"plant.joint.pulley_radius_mm": what, "plant.joint.initial_contraction": what,
               "plant.muscle.rest_length_m": what}
    for name in MuscleParams.model_fields:
        if name not in ("rest_length_m", "viscous_friction_Ns", "coulomb_friction_N",
                        "friction_rate_width_per_s"):
            sources[f"plant.muscle.{name}"] = f"the {c.muscle.name} muscle: {c.muscle.source}"
    share = 100 * result.valve["demanded_opening_with_given_valve"]
    for key in ("max_area_mm2", "sonic_conductance_dm3_s_bar"):
        if key in result.valve:
            sources[f"plant.valve.{key}"] = (
                f"kept by pamsim size: the motion's flow takes {share:.0f} % of its opening "
                f"(at most {100 * VALVE_SHARE:g} % is allowed)" if result.valve["valve_scale"] == 1.0
                else f"{what}: the demanded flow takes at most {100 * VALVE_SHARE:g} % of the "
                f"opening (it took {share:.0f} % of the given valve's)")
    return sources


def check_sized(result: SizeResult) -> dict:
    """The sized scenario's reach warnings (as ``pamsim check``) and its run's NRMSE."""
    from pamsim.checks.diagnostics import reachable_range, reference_warnings

    sized = result.scenario
    low, high = reachable_range(sized.plant)
    warnings = reference_warnings(sized)
    run = sized.run()
    metrics = run.metrics()
    result.check = {"reach_warnings": warnings,
                    "reachable_range_deg": [math.degrees(low), math.degrees(high)],
                    "controller": sized.controller.kind, "nrmse_pct": metrics.nrmse_pct,
                    "rmse_deg": metrics.rmse_deg, "run": run}
    return result.check


def plot_size(scenario, result: SizeResult):
    """The torque the reference needs against the angle, inside each design's full-supply
    envelope (and its margin): the given design and the sized one."""
    from pamsim.plots import _figure

    d = result.demand
    total = scenario.plant.pneumatics.supply_pressure - scenario.plant.pneumatics.atmospheric_pressure
    fig, axes = _figure(1, size=(7.5, 4.6))
    ax = axes[0, 0]
    angles = _reach_angles(d)
    wide = np.linspace(min(angles[0], -math.radians(90)), max(angles[-1], math.radians(90)), 361)
    flexor = scenario.plant.muscles[0]
    j = scenario.plant.joint
    designs = (("given", CatalogueMuscle("given", flexor, ""), flexor.rest_length,
                j.pulley_radius, j.initial_contraction, "0.55", "--"),
               ("sized", result.chosen.muscle, result.chosen.rest_length,
                result.chosen.pulley_radius, result.chosen.eps0, "C0", "-"))
    for label, entry, l0, rp, eps0, color, style in designs:
        most, least, e1, e2 = _envelope(entry.muscle, l0, rp, eps0, wide, total)
        inside = (e1 >= 0.0) & (e2 >= 0.0)
        top = np.where(inside, most * rp, np.nan)
        bottom = np.where(inside, least * rp, np.nan)
        name = (f"{label}: {entry.name if label == 'sized' else 'scenario'} muscle, "
                f"l0 {1e3 * l0:.0f} mm, Rp {1e3 * rp:.0f} mm, eps0 {eps0:.2f}")
        ax.plot(np.degrees(wide), top, color=color, ls=style, lw=1.4, label=name)
        ax.plot(np.degrees(wide), bottom, color=color, ls=style, lw=1.4)
        if label == "sized":
            ax.fill_between(np.degrees(wide), (1 - result.margin) * bottom,
                            (1 - result.margin) * top, color=color, alpha=0.10,
                            label=f"sized, within the {100 * result.margin:g} % margin")
    m = result.chosen.muscle.muscle
    rp, l0 = result.chosen.pulley_radius, result.chosen.rest_length
    rate = rp * d.omega / l0
    needed = d.torque + rp * (_friction(m, rate) - _friction(m, -rate))
    ax.plot(np.degrees(d.theta), needed, color="C3", lw=1.6,
            label=f"needed over one {d.period_kind} (inverse dynamics and friction)")
    ax.set_xlabel("knee angle [deg]")
    ax.set_ylabel("muscle torque [N m]")
    ax.axhline(0.0, color="0.8", lw=0.8)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    g = scenario.plant.pneumatics
    ax.set_title(f"full-supply torque ({g.supply_pressure_bar_abs:g} bar absolute in one muscle, "
                 "atmosphere in the other) against the reference's demand", fontsize=8,
                 loc="left")
    return fig


def report_lines(result: SizeResult) -> list[str]:
    """The choice for the terminal."""
    c, d, given = result.chosen, result.demand, result.given
    lines = [f"reference over one {d.period_kind} ({d.period_s:g} s): "
             f"{math.degrees(float(np.min(d.sent))):.1f} .. "
             f"{math.degrees(float(np.max(d.sent))):.1f} deg, muscle torque up to "
             f"{np.max(np.abs(d.torque)):.3g} N m",
             f"given design: l0 {given['rest_length_m']:g} m, Rp {given['pulley_radius_mm']:g} "
             f"mm, eps0 {given['initial_contraction']:g}: "
             + ("reaches it" if given["feasible"] else
                f"does not reach it ({'; '.join(given['why_not'])})"),
             f"searched {result.candidates} designs, {result.feasible} feasible (torque margin "
             f"{100 * result.margin:g} %, angles widened by {ANGLE_MARGIN_DEG:g} deg); cost: "
             f"{result.cost}"]
    for name, best in result.by_muscle.items():
        lines.append(f"  {name:<16} " + ("none feasible" if best is None else
                     f"l0 {best['rest_length_m']:.2f} m, Rp {best['pulley_radius_mm']:.0f} mm, "
                     f"eps0 {best['initial_contraction']:.2f}: "
                     f"{best['air_g_per_period']:.3g} g of air per {d.period_kind}, "
                     f"{best['muscle_volume_cm3']:.0f} cm^3 per muscle"))
    valve = (f"max_area_mm2 {result.valve['max_area_mm2']:g}" if "max_area_mm2" in result.valve
             else f"sonic_conductance_dm3_s_bar {result.valve['sonic_conductance_dm3_s_bar']:g}")
    valve += " (kept)" if result.valve["valve_scale"] == 1.0 else " (grown)"
    lines.append(f"chosen: {c.muscle.name}, l0 {c.rest_length:.2f} m, Rp "
                 f"{1e3 * c.pulley_radius:.0f} mm, eps0 {c.eps0:.2f}, {valve} (the demand took "
                 f"{100 * result.valve['demanded_opening_with_given_valve']:.0f} % of the given "
                 "valve's opening)")
    lines += [f"note: {n}" for n in result.notes]
    if result.check:
        ch = result.check
        lines.append(f"check: reach {ch['reachable_range_deg'][0]:.1f} .. "
                     f"{ch['reachable_range_deg'][1]:.1f} deg, "
                     + ("no reach warning" if not ch["reach_warnings"] else
                        f"{len(ch['reach_warnings'])} reach warning(s)")
                     + f"; {ch['controller']}: NRMSE {ch['nrmse_pct']:.2f} % over the run")
    return lines


def write_outputs(out: Path, scenario, result: SizeResult) -> list[Path]:
    """``sized.toml``, ``size.json`` and ``size.png``, each complete or not at all."""
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.scenarios import dump_scenario

    text = dump_scenario(result.scenario, sized_sources(result))
    summary = result.as_dict()
    summary["check"] = {k: v for k, v in result.check.items() if k != "run"}
    figure = plot_size(scenario, result)
    return [atomic_write_text(out / "sized.toml", text),
            atomic_write_text(out / "size.json", json_text(summary)),
            save_figure(figure, out / "size.png")]


# --------------------------------------------------------------------------- the leg


@dataclass
class LegSizeResult:
    """What :func:`size_leg` found: a design per one-joint pair it sized."""

    pairs: dict
    kept: dict
    demand_time: np.ndarray
    demand_q: np.ndarray
    demand_torque: np.ndarray
    demand_qd: np.ndarray
    period_s: float
    margin: float
    cost: str
    catalogue: list
    chosen: dict = field(default_factory=dict)
    scenario: object = None
    check: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"plant": "leg", "cost": self.cost, "margin": self.margin,
                "angle_margin_deg": ANGLE_MARGIN_DEG, "period_s": self.period_s,
                "peak_muscle_torque_Nm": {j: float(np.max(np.abs(self.demand_torque[:, c])))
                                          for c, j in enumerate(("hip", "knee", "ankle"))},
                "pairs": self.pairs, "kept": self.kept,
                "catalogue": [{"name": m.name, "source": m.source} for m in self.catalogue],
                "notes": self.notes, "check": {k: v for k, v in self.check.items()
                                               if k != "run"}}


def leg_demand(scenario, samples: int = SAMPLES):
    """The references' angles (smooth: each rate integrated) and the muscles' torques the
    chain's inverse dynamics needs at every joint over one period (the first shape's
    stride or period, else the run)."""
    from pamsim.plants import leg

    shapes = list(scenario.reference.values())
    period = next((float(getattr(s, name)) for s in shapes for name in ("stride_s", "period_s")
                   if getattr(s, name, None) is not None), scenario.simulation.duration_s)
    period = min(period, scenario.simulation.duration_s)
    time = np.arange(samples) * (period / samples)
    rows = scenario.references().rows(time)
    q, qd, qdd = rows[:, 0::3].copy(), rows[:, 1::3].copy(), rows[:, 2::3].copy()
    step = period / samples
    for c in range(q.shape[1]):
        if np.any(qd[:, c] != 0.0):
            integral = np.concatenate(([0.0], np.cumsum(0.5 * (qd[1:, c] + qd[:-1, c]) * step)))
            q[:, c] = integral + np.mean(q[:, c] - integral)
    p = leg.pack(scenario.plant)
    torque = np.empty_like(q)
    for i in range(samples):
        leg.muscle_torques_needed_into(p, q[i], qd[i], qdd[i], torque[i])
    return time, rows[:, 0::3], q, qd, torque, period


def size_leg(scenario, *, margin: float = LEG_MARGIN, cost: str = "volume", muscles=(),
             pulley_mm=None, progress=None) -> LegSizeResult:
    """Size each one-joint pair of a leg (on pulleys) for its joint's whole torque demand.

    For each free joint's pair that spans it alone, the catalogue's muscles, rest lengths
    and contractions at the neutral angle (and pulleys, with ``pulley_mm``) are searched as
    for the knee: at every sample of the references' period the torque the chain's inverse
    dynamics needs at that joint (the other joints following their references), plus the
    braid friction, lies within ``1 - margin`` of the pair's full-supply torque, and the
    joint's reference range widened by :data:`ANGLE_MARGIN_DEG` keeps both muscles between
    rest length and slack. A two-joint pair's help is not counted (it is margin); two-joint
    pairs, levers and valves are kept as given.
    """
    from pamsim.params.leg import JOINTS

    if cost not in COSTS:
        raise ValueError(f"--cost must be one of {', '.join(COSTS)}; got {cost!r}")
    if not 0.0 <= margin < 0.9:
        raise ValueError(f"--margin must be in [0, 0.9) (a fraction of the full-supply "
                         f"torque); got {margin}")
    plant = scenario.plant
    g = plant.pneumatics
    total = g.supply_pressure - g.atmospheric_pressure
    time, sent, q, qd, torque, period = leg_demand(scenario)
    entries = catalogue(muscles, friction_from=plant.pairs[0].a.muscle)
    widen = math.radians(ANGLE_MARGIN_DEG)
    pairs, kept, chosen, notes = {}, {}, {}, []
    for k, pair in enumerate(plant.pairs):
        spans = [j for j, arm in enumerate(pair.a.arms) if arm != 0.0]
        why = None
        if len(spans) != 1:
            why = "spans two joints (kept: its help is margin)"
        elif any(lever is not None for m in (pair.a, pair.b) for lever in m.levers):
            why = "on a lever (the sizing takes pulleys)"
        elif plant.joints[spans[0]].locked:
            why = "its joint is locked"
        if why is not None:
            kept[pair.name] = why
            continue
        j = spans[0]
        joint = plant.joints[j]
        arm_a, arm_b = pair.a.arms[j], pair.b.arms[j]
        if arm_a * arm_b >= 0.0 or pair.a.muscle != pair.b.muscle:
            kept[pair.name] = "not an antagonistic pair of one muscle (kept)"
            continue
        sign = 1.0 if arm_a > 0 else -1.0  # the first muscle pulls towards larger angles
        offsets = sign * (q[:, j] - joint.neutral)
        needed_torque = sign * torque[:, j]
        low = min(float(np.min(sign * (sent[:, j] - joint.neutral))), float(np.min(offsets)))
        high = max(float(np.max(sign * (sent[:, j] - joint.neutral))), float(np.max(offsets)))
        reach = np.linspace(low - widen, high + widen, 121)
        radii = (np.array([abs(arm_a) * 1e3]) if pulley_mm is None
                 else pulley_radii(None, pulley_mm))
        best = None
        for entry in entries:
            m = entry.muscle
            eps_max = m.slack_contraction
            contractions = np.round(np.arange(CONTRACTION_STEP, eps_max - 0.5 * CONTRACTION_STEP,
                                              CONTRACTION_STEP), 4)
            grid_l0, grid_eps0 = (a.ravel() for a in np.meshgrid(REST_LENGTHS_M, contractions,
                                                                  indexing="ij"))
            for rp_mm in radii:
                rp = 1e-3 * float(rp_mm)
                keep = _travel_ok(grid_l0, grid_eps0, rp, reach, eps_max)
                if not np.any(keep):
                    continue
                l0s, eps0s = grid_l0[keep][:, None], grid_eps0[keep][:, None]
                rate = rp * sign * qd[:, j] / l0s
                need = needed_torque / rp + _friction(m, rate) - _friction(m, -rate)
                most, least, *_ = _envelope(m, l0s, rp, eps0s, offsets, total)
                with np.errstate(invalid="ignore", divide="ignore"):
                    use = np.maximum(
                        np.where(need > 0, need / np.where(most > 0, most, np.nan), 0.0),
                        np.where(need < 0, need / np.where(least < 0, least, np.nan), 0.0))
                worst = np.max(np.where(np.isnan(use), np.inf, use), axis=-1)
                ok = worst <= 1.0 - margin
                if not np.any(ok):
                    continue
                volume = math.pi * m.radius ** 2 * l0s[:, 0]
                i = int(np.argmin(np.where(ok, volume, np.inf)))
                design = (float(volume[i]), entry, float(l0s[i, 0]), rp, float(eps0s[i, 0]),
                          float(worst[i]))
                if best is None or design[0] < best[0]:
                    best = design
        if progress is not None:
            progress(len(pairs) + len(kept) + 1, len(plant.pairs), pair.name)
        if best is None:
            raise ValueError(
                f"pair {pair.name!r} ({JOINTS[j]}): no design of the catalogue reaches its "
                f"joint's demand (up to {np.max(np.abs(torque[:, j])):.3g} N m) with a "
                f"{100 * margin:g} % torque margin at {g.supply_pressure_bar_abs:g} bar "
                "absolute; raise the supply, lower --margin, give a pulley range "
                "(--pulley-mm) or a stronger muscle (--muscle)")
        volume, entry, l0, rp, eps0, worst = best
        chosen[k] = (entry, l0, rp, eps0, sign)
        given = pair.a.muscle
        pairs[pair.name] = {
            "joint": JOINTS[j], "muscle": entry.name, "muscle_source": entry.source,
            "rest_length_m": l0, "pulley_radius_mm": 1e3 * rp, "initial_contraction": eps0,
            "muscle_volume_cm3": 1e6 * volume, "torque_use": worst,
            "given": {"rest_length_m": given.rest_length_m, "radius_mm": given.radius_mm,
                      "pulley_radius_mm": abs(arm_a) * 1e3,
                      "initial_contraction": pair.a.initial_contraction,
                      "muscle_volume_cm3": 1e6 * math.pi * given.radius ** 2
                      * given.rest_length}}
        if l0 in (REST_LENGTHS_M[0], REST_LENGTHS_M[-1]):
            notes.append(f"pair {pair.name!r}: the rest length ({l0:g} m) is at an end of the "
                         "range searched")
    result = LegSizeResult(pairs=pairs, kept=kept, demand_time=time, demand_q=q,
                           demand_torque=torque, demand_qd=qd, period_s=period, margin=margin, cost=cost,
                           catalogue=entries, chosen=chosen, notes=notes)
    result.scenario = sized_leg_scenario(scenario, result)
    return result


def sized_leg_scenario(scenario, result: LegSizeResult):
    """``scenario`` with each sized pair's muscles, rest length, contraction and pulley."""
    plant = scenario.plant
    pairs = list(plant.pairs)
    for k, (entry, l0, rp, eps0, sign) in result.chosen.items():
        pair = pairs[k]
        j = next(i for i, arm in enumerate(pair.a.arms) if arm != 0.0)
        muscle = entry.muscle.model_copy(update={"rest_length_m": l0})
        name = f"arm_{('hip', 'knee', 'ankle')[j]}_mm"
        sides = {side: getattr(pair, side).model_copy(update={
            "muscle": muscle, "initial_contraction": eps0,
            name: (1.0 if side == "a" else -1.0) * sign * 1e3 * rp}) for side in ("a", "b")}
        pairs[k] = pair.model_copy(update=sides)
    data = plant.model_dump()
    data["pairs"] = [p.model_dump() for p in pairs]
    new_plant = type(plant).model_validate(data)
    return scenario.model_copy(update={"plant": new_plant})


def check_sized_leg(result: LegSizeResult) -> dict:
    """The sized leg's run with its controller: NRMSE per joint."""
    run = result.scenario.run()
    metrics = run.metrics()
    result.check = {"controller": result.scenario.controller.kind,
                    "nrmse_pct": metrics.nrmse_pct,
                    "nrmse_pct_by_joint": {name: m.nrmse_pct
                                           for name, m in metrics.coordinates.items()},
                    "run": run}
    return result.check


def plot_leg_size(scenario, result: LegSizeResult):
    """Per sized pair: its joint's torque demand against the angle, inside the given and
    the sized pair's full-supply envelopes."""
    from pamsim.params.leg import JOINTS
    from pamsim.plots import _figure

    g = scenario.plant.pneumatics
    total = g.supply_pressure - g.atmospheric_pressure
    names = list(result.chosen)
    fig, axes = _figure(max(1, len(names)), size=(7.5, 3.2 * max(1, len(names)) + 0.4),
                        sharex=False)
    for ax, k in zip(axes[:, 0], names):
        entry, l0, rp, eps0, sign = result.chosen[k]
        pair = scenario.plant.pairs[k]
        j = next(i for i, arm in enumerate(pair.a.arms) if arm != 0.0)
        neutral = scenario.plant.joints[j].neutral
        q = result.demand_q[:, j]
        wide = np.linspace(np.min(q) - 0.5, np.max(q) + 0.5, 241)
        for label, muscle, length, radius, contraction, color, style in (
                ("given", pair.a.muscle, pair.a.muscle.rest_length, abs(pair.a.arms[j]),
                 pair.a.initial_contraction, "0.55", "--"),
                ("sized", entry.muscle, l0, rp, eps0, "C0", "-")):
            most, least, e1, e2 = _envelope(muscle, length, radius, contraction,
                                            sign * (wide - neutral), total)
            inside = (e1 >= 0.0) & (e2 >= 0.0)
            ax.plot(np.degrees(wide), np.where(inside, sign * most * radius, np.nan), color=color,
                    ls=style, lw=1.3, label=f"{label}: l0 {1e3 * length:.0f} mm, Rp "
                    f"{1e3 * radius:.0f} mm, r0 {muscle.radius_mm:g} mm, eps0 {contraction:.2f}")
            ax.plot(np.degrees(wide), np.where(inside, sign * least * radius, np.nan),
                    color=color, ls=style, lw=1.3)
        rate = rp * sign * result.demand_qd[:, j] / l0
        friction = _friction(entry.muscle, rate) - _friction(entry.muscle, -rate)
        ax.plot(np.degrees(q), result.demand_torque[:, j], color="C3", lw=1.5,
                label="needed over one period (the chain's inverse dynamics)")
        ax.plot(np.degrees(q), result.demand_torque[:, j] + sign * rp * friction, color="C1",
                lw=1.0, ls=":", label="... and the sized muscles' braid friction")
        ax.axhline(0.0, color="0.8", lw=0.8)
        ax.set_title(f"pair {pair.name!r} at the {JOINTS[j]}", fontsize=9, loc="left")
        ax.set_xlabel(f"{JOINTS[j]} angle [deg]")
        ax.set_ylabel("muscle torque [N m]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"full-supply torque ({g.supply_pressure_bar_abs:g} bar absolute in one muscle,"
                 " atmosphere in the other) against each joint's demand", fontsize=9)
    return fig


def leg_report_lines(result: LegSizeResult) -> list[str]:
    """The choice for the terminal."""
    lines = [f"references over one period ({result.period_s:g} s); torque margin "
             f"{100 * result.margin:g} %, angles widened by {ANGLE_MARGIN_DEG:g} deg; cost: "
             f"{result.cost}"]
    for name, d in result.pairs.items():
        given = d["given"]
        lines.append(f"  {name:<18} {d['joint']}: {d['muscle']}, l0 {d['rest_length_m']:.2f} m, "
                     f"Rp {d['pulley_radius_mm']:.0f} mm, eps0 {d['initial_contraction']:.2f} "
                     f"({d['muscle_volume_cm3']:.0f} cm^3 per muscle; given "
                     f"{given['muscle_volume_cm3']:.0f} cm^3), needs "
                     f"{100 * d['torque_use']:.0f} % of its full-supply torque")
    for name, why in result.kept.items():
        lines.append(f"  {name:<18} kept: {why}")
    lines += [f"note: {n}" for n in result.notes]
    if result.check:
        by = ", ".join(f"{k} {v:.2f} %" for k, v in result.check["nrmse_pct_by_joint"].items())
        lines.append(f"check: {result.check['controller']}: NRMSE {by}, mean "
                     f"{result.check['nrmse_pct']:.2f} %")
    return lines


def write_leg_outputs(out: Path, scenario, result: LegSizeResult) -> list[Path]:
    """``sized.toml``, ``size.json`` and ``size.png`` of a leg, each complete or not at all."""
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure
    from pamsim.scenarios.plant import dump_plant_scenario

    header = "".join(
        f"# pair {name!r}: sized by pamsim size ({d['muscle']}: {d['muscle_source']}; torque "
        f"margin {100 * result.margin:g} %, cost {result.cost})\n"
        for name, d in result.pairs.items())
    text = header + dump_plant_scenario(result.scenario)
    figure = plot_leg_size(scenario, result)
    return [atomic_write_text(out / "sized.toml", text),
            atomic_write_text(out / "size.json", json_text(result.as_dict())),
            save_figure(figure, out / "size.png")]
