"""The single-muscle rig of the paper's Section III: a vertical muscle lifting a load off a stop.

The muscle hangs from a frame; its free end carries a load that pulls it towards
its rest length with ``F_load = M g + F_pre + K s`` (a mass, a preload, a linear
spring, or their sum; ``s = l0 eps`` is the stroke). A valve feeds the muscle from
the supply. The motion of the load (mass M) is::

    M l0 eps'' = F(p, eps, eps') - F_load(l0 eps)

with ``F`` the muscle's static force minus its braid friction (paper Eqs. 2-3) and
the pressure from Eq. 6 with the volume of the braid geometry (Eqs. 8-13) plus
the dead volume of the tube.

**The stop** is a constraint, not an event: while the load rests on it
(``eps <= eps_stop`` and not rising) and the muscle's force does not exceed the
load, the load is held (``eps' = eps'' = 0``, the volume is constant and only the
pressure moves); the moment the force exceeds the load the acceleration
``(F - F_load) / (M l0)`` grows from zero, so the load lifts off at the instant the
force balance says, with no event to locate; a load that falls back onto the stop
is projected onto it by :func:`constrain` after the step (an inelastic landing:
position on the stop, no downward rate).

State (SI, :data:`STATE_NAMES`)::

    eps           contraction ratio (l0 - L) / l0 [-]
    eps_rate      its rate [1/s]
    pressure      absolute pressure in the muscle [Pa]
    air_in        net air mass that has flowed in since the start [kg]
    valve_opening opening of the valve behind a first-order lag [-] (held at 0, unused,
                  for an ideal valve whose opening is the command)
    control_pressure
                  the pressure regulator's pilot (control) pressure, gauge [Pa]: the
                  outlet pressure it drives the muscle to (held, unused, with a valve)
    creep         creep contraction of the muscle [-] (Kelvin-Voigt, :mod:`pamsim.laws.creep`):
                  the muscle pulls as at ``eps - creep``; 0 without creep
    hysteresis_1 .. hysteresis_4
                  forces of the hysteresis elements [N] (Maxwell-slip,
                  :mod:`pamsim.laws.maxwell_slip`; Bouc-Wen uses the first), opposing the
                  motion; 0 without hysteresis

Input: ``u[0]``, the valve command in [-1, 1] (``u > 0`` connects the muscle to
supply through ``u`` of the valve's area, ``u < 0`` to exhaust; the paper's on/off
valve opened at t = 0 is ``u = 1`` from t = 0), or with a pressure regulator
(:mod:`pamsim.laws.regulator`) its set-point signal [V]; ``u[1]`` is not used. The
regulator's transport delay acts on the command signal before it reaches the
plant (:func:`pamsim.run.rig.delayed_commands`). The plant protocol is that of
:mod:`pamsim.plants.knee`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pamsim.laws.bouc_wen import bouc_wen_rate
from pamsim.laws.chamber import pressure_rate
from pamsim.laws.creep import creep_rate
from pamsim.laws.flow import flow_constants, orifice_mass_flow_from_constants
from pamsim.laws.iso6358 import iso6358_mass_flow
from pamsim.laws.load import load_force as rig_load_force
from pamsim.laws.maxwell_slip import clamp_element, element_parameters, element_rate
from pamsim.laws.muscle import dynamic_force_from_static
from pamsim.laws.regulator import pilot_rate, regulator_mass_flow, set_pressure, slew_limited
from pamsim.laws.valve import dead_band_opening, three_way_openings
from pamsim.params import PneumaticParams, ValveParams
from pamsim.params.rig import CreepParams, HysteresisParams, RegulatorParams, RigParams
from pamsim.plants.inputs import two_commands as inputs_of  # noqa: F401  (bound by the loop)
from pamsim.plants.layout import Layout
from pamsim.plants.muscle import (
    MUSCLE,
    REST_LENGTH,
    derive_muscle,
    friction,
    muscle_volume,
    muscle_volume_rate,
    static_force,
)
from pamsim.plants.spec import PlantSpec, Tracked, signals

KIND = "rig"
#: Elements of the Maxwell-slip hysteresis (a compile-time constant of the state vector).
N_HYSTERESIS = 4
STATE_NAMES = ("eps", "eps_rate", "pressure", "air_in", "valve_opening", "control_pressure",
               "creep") + tuple(f"hysteresis_{i + 1}" for i in range(N_HYSTERESIS))
STATE_UNITS = ("-", "1/s", "Pa", "kg", "-", "Pa", "-") + ("N",) * N_HYSTERESIS
EPS, RATE, PRESSURE, AIR, VALVE, CONTROL, CREEP, HYSTERESIS = range(8)
N_STATES = 7 + N_HYSTERESIS
N_INPUTS = 2
MEASUREMENT_NAMES = ("eps", "eps_rate", "pressure")
MEASUREMENT_UNITS = ("-", "1/s", "Pa")
N_MEASUREMENTS = 3
#: The tracked state (the contraction), and the factor to its display unit in metrics (%).
TRACKED = EPS
TRACKED_SCALE = 100.0
TRACKED_UNIT = "%"

OUTPUT_NAMES = ("stroke", "length", "force", "load_force", "mdot", "volume", "held",
                "set_pressure", "hysteresis_force")
OUTPUT_UNITS = ("m", "m", "N", "N", "kg/s", "m^3", "-", "Pa", "N")
N_OUTPUTS = 9

RIG_BLOCK = Layout.of(RigParams, derived=(
    ("has_stop", "-", "1 if a stop holds the load, else 0"),
    ("stop_contraction", "-", "contraction ratio of the stop"),
))
PNEUMATICS, VALVE_BLOCK = Layout.of(PneumaticParams), Layout.of(ValveParams)
REGULATOR_BLOCK = Layout.of(RegulatorParams)
HYSTERESIS_BLOCK = Layout.of(HysteresisParams, derived=tuple(
    (f"{what}_{i + 1}", unit, f"{doc} of Maxwell-slip element {i + 1}")
    for what, unit, doc in (("element_stiffness", "N/m", "stiffness"),
                            ("element_slip_force", "N", "slip force"))
    for i in range(N_HYSTERESIS)))
CREEP_BLOCK = Layout.of(CreepParams)
#: The rig's packed vector.
LAYOUT = Layout.compose(
    {"muscle": MUSCLE, "pneumatics": PNEUMATICS, "valve": VALVE_BLOCK,
     "regulator": REGULATOR_BLOCK, "hysteresis": HYSTERESIS_BLOCK, "creep": CREEP_BLOCK,
     "rig": RIG_BLOCK},
    derived=(("fed_by_regulator", "-", "1 if a pressure regulator feeds the muscle, else 0"),
             ("flow_gain", "s/m", "C sqrt(2 / (R T)) of the orifice law"),
             ("r_crit", "-", "critical pressure ratio of the orifice"),
             ("psi_choked", "-", "orifice flow function when choked"),
             ("psi_laminar", "-", "orifice flow function at the laminar ratio"),
             ("pressure_limit", "Pa", "highest supply pressure of the run: a muscle above it "
              "(with the margin) is a failure")))
N_PARAMS = len(LAYOUT)

BASE = LAYOUT.offset("muscle")
P_SUPPLY, P_ATM, TEMPERATURE, GAS_CONSTANT, GAMMA, POLYTROPIC, LAMINAR_RATIO = LAYOUT.get(
    "pneumatics.supply_pressure", "pneumatics.atmospheric_pressure", "pneumatics.temperature_K",
    "pneumatics.gas_constant_J_kgK", "pneumatics.heat_capacity_ratio",
    "pneumatics.polytropic_index", "pneumatics.laminar_ratio")
(MAX_AREA, DISCHARGE, FLOW_LAW, SONIC_CONDUCTANCE, CRITICAL_RATIO, SUBSONIC_EXPONENT,
 VALVE_TIME_CONSTANT, DEAD_BAND) = LAYOUT.get(
    "valve.max_area", "valve.discharge_coefficient", "valve.flow_law", "valve.sonic_conductance",
    "valve.critical_ratio", "valve.subsonic_exponent", "valve.time_constant", "valve.dead_band")
(MASS, PRELOAD, SPRING_RATE, DEAD_VOLUME, GRAVITY, HAS_STOP, STOP) = LAYOUT.get(
    "rig.load_kg", "rig.preload_N", "rig.spring_rate", "rig.dead_volume", "rig.gravity_m_s2",
    "rig.has_stop", "rig.stop_contraction")
SATURATING_FORCE, SATURATION_STROKE = LAYOUT.get("rig.saturating_force_N",
                                                 "rig.saturation_stroke")
(GAIN, DEAD_ZONE, MAX_SET, FILL_TAU, EXHAUST_TAU, RISE_RATE, FALL_RATE, FILL_C, EXHAUST_C,
 REG_CRITICAL, MAIN_TAU, REGULATED) = LAYOUT.get(
    "regulator.set_pressure_gain", "regulator.dead_zone_V", "regulator.max_set_pressure",
    "regulator.fill_time_constant_s", "regulator.exhaust_time_constant_s",
    "regulator.rise_rate", "regulator.fall_rate",
    "regulator.fill_conductance", "regulator.exhaust_conductance", "regulator.critical_ratio",
    "regulator.main_stage_time_constant_s", "fed_by_regulator")
HYSTERESIS_LAW, SLIP_FORCE, HYSTERESIS_STIFFNESS, BOUC_WEN_EXPONENT = LAYOUT.get(
    "hysteresis.law", "hysteresis.slip_force_N", "hysteresis.stiffness",
    "hysteresis.bouc_wen_exponent")
ELEMENT_STIFFNESS, ELEMENT_SLIP = (LAYOUT["hysteresis.element_stiffness_1"],
                                   LAYOUT["hysteresis.element_slip_force_1"])
BOUC_WEN = LAYOUT.choice("hysteresis.law", "bouc-wen")
COMPLIANCE, RETARDATION = LAYOUT.get("creep.compliance", "creep.retardation_time_s")
FLOW_GAIN, R_CRIT, PSI_CHOKED, PSI_LAMINAR, PRESSURE_LIMIT = LAYOUT.get(
    "flow_gain", "r_crit", "psi_choked", "psi_laminar", "pressure_limit")
ISO6358_LAW = LAYOUT.choice("valve.flow_law", "iso6358")


def derive(p: np.ndarray) -> None:
    """Fill the derived slots of a packed vector from its independent ones (in place)."""
    derive_muscle(p, BASE)
    p[STOP] = p[LAYOUT["rig.stop_stroke"]] / p[BASE + REST_LENGTH]
    p[FLOW_GAIN] = p[DISCHARGE] * math.sqrt(2.0 / (p[GAS_CONSTANT] * p[TEMPERATURE]))
    p[R_CRIT], p[PSI_CHOKED], p[PSI_LAMINAR] = flow_constants(p[GAMMA], p[LAMINAR_RATIO])
    p[PRESSURE_LIMIT] = p[P_SUPPLY]
    stiffnesses, slips = element_parameters(p[SLIP_FORCE], p[HYSTERESIS_STIFFNESS], N_HYSTERESIS)
    p[ELEMENT_STIFFNESS:ELEMENT_STIFFNESS + N_HYSTERESIS] = stiffnesses
    p[ELEMENT_SLIP:ELEMENT_SLIP + N_HYSTERESIS] = slips


def pack(rig: RigParams) -> np.ndarray:
    """Flatten a :class:`~pamsim.params.rig.RigParams` into the kernel's SI vector."""
    p = np.zeros(N_PARAMS)
    MUSCLE.fill(p, rig.muscle, BASE)
    PNEUMATICS.fill(p, rig.pneumatics, LAYOUT.offset("pneumatics"))
    VALVE_BLOCK.fill(p, rig.valve, LAYOUT.offset("valve"))
    REGULATOR_BLOCK.fill(p, rig.regulator or RegulatorParams(), LAYOUT.offset("regulator"))
    # no hysteresis: no slip force, so every element stays at 0; no creep: no compliance
    HYSTERESIS_BLOCK.fill(p, rig.hysteresis or HysteresisParams(slip_force_N=0.0),
                          LAYOUT.offset("hysteresis"))
    CREEP_BLOCK.fill(p, rig.creep or CreepParams(compliance_per_bar=0.0), LAYOUT.offset("creep"))
    RIG_BLOCK.fill(p, rig, LAYOUT.offset("rig"))
    p[HAS_STOP] = 1.0 if rig.stop else 0.0
    p[REGULATED] = 0.0 if rig.regulator is None else 1.0
    derive(p)
    return p


@njit(cache=True, error_model="numpy")
def valve_opening(x, u, p):
    """Opening of the valve [-]: the lagged state, or the command for an ideal valve."""
    o = x[VALVE] if p[VALVE_TIME_CONSTANT] > 0.0 else u[0]
    return dead_band_opening(o, p[DEAD_BAND])


@njit(cache=True, error_model="numpy")
def orifice_flow(x, u, p):
    """Net mass flow into the muscle through orifice paths (paper Eqs. 4-5) [kg/s]."""
    s, e = three_way_openings(valve_opening(x, u, p))
    area = p[MAX_AREA]
    args = (p[FLOW_GAIN], p[GAMMA], p[LAMINAR_RATIO], p[R_CRIT], p[PSI_CHOKED], p[PSI_LAMINAR])
    return (orifice_mass_flow_from_constants(p[P_SUPPLY], x[PRESSURE], s * area, *args)
            + orifice_mass_flow_from_constants(p[P_ATM], x[PRESSURE], e * area, *args))


@njit(cache=True, error_model="numpy")
def iso6358_flow(x, u, p):
    """Net mass flow into the muscle through ISO 6358 paths [kg/s]."""
    s, e = three_way_openings(valve_opening(x, u, p))
    c = p[SONIC_CONDUCTANCE]
    args = (p[CRITICAL_RATIO], p[LAMINAR_RATIO], p[TEMPERATURE], p[SUBSONIC_EXPONENT])
    return (iso6358_mass_flow(p[P_SUPPLY], x[PRESSURE], s * c, *args)
            + iso6358_mass_flow(p[P_ATM], x[PRESSURE], e * c, *args))


@njit(cache=True, error_model="numpy")
def target_pressure(u, p):
    """The regulator's set (gauge) pressure for the set-point signal ``u[0]`` [Pa]."""
    return set_pressure(u[0], p[GAIN], p[DEAD_ZONE],
                        min(p[MAX_SET], p[P_SUPPLY] - p[P_ATM]))


@njit(cache=True, error_model="numpy")
def regulator_flow(x, u, p):
    """Net mass flow into the muscle through the pressure regulator's main stage [kg/s]."""
    volume = muscle_volume(p, BASE, x[EPS]) + p[DEAD_VOLUME]
    return regulator_mass_flow(x[PRESSURE], x[CONTROL] + p[P_ATM], volume, p[MAIN_TAU],
                               p[GAS_CONSTANT], p[P_SUPPLY], p[P_ATM], p[FILL_C], p[EXHAUST_C],
                               p[REG_CRITICAL], p[LAMINAR_RATIO], p[TEMPERATURE])


@njit(cache=True, error_model="numpy")
def mass_flow(x, u, p):
    """Net mass flow into the muscle by the regulator, or the valve's flow law [kg/s]."""
    if p[REGULATED] != 0.0:
        return regulator_flow(x, u, p)
    if p[FLOW_LAW] == ISO6358_LAW:
        return iso6358_flow(x, u, p)
    return orifice_flow(x, u, p)


@njit(cache=True, error_model="numpy")
def load_force(eps, p):
    """Force of the load pulling the muscle towards its rest length [N]
    (:func:`pamsim.laws.load.load_force` at the stroke of ``eps``)."""
    return rig_load_force(p[BASE + REST_LENGTH] * eps, p[MASS] * p[GRAVITY], p[PRELOAD],
                          p[SPRING_RATE], p[SATURATING_FORCE], p[SATURATION_STROKE])


@njit(cache=True, error_model="numpy")
def hysteresis_force(x, p):
    """The hysteresis force opposing the motion: the elements' sum [N]."""
    total = 0.0
    for i in range(N_HYSTERESIS):
        total += x[HYSTERESIS + i]
    return total


@njit(cache=True, error_model="numpy")
def force(x, p):
    """Tensile force of the muscle at the state [N].

    The static force at the contraction less the creep, minus friction and
    hysteresis (paper Eqs. 2-3 with :mod:`pamsim.laws.maxwell_slip` or
    :mod:`pamsim.laws.bouc_wen` and :mod:`pamsim.laws.creep`), clamped at zero.
    """
    static = static_force(p, BASE, x[PRESSURE] - p[P_ATM], x[EPS] - x[CREEP])
    return dynamic_force_from_static(static, friction(p, BASE, x[RATE]) + hysteresis_force(x, p))


@njit(cache=True, error_model="numpy")
def held(x, p, net):
    """Whether the stop holds the load: on or below it, not rising, and (if at rest) the
    net upward force ``net`` [N] not positive."""
    if p[HAS_STOP] == 0.0 or x[EPS] > p[STOP]:
        return False
    return x[RATE] < 0.0 or (x[RATE] == 0.0 and net <= 0.0)


@njit(cache=True, error_model="numpy")
def derivatives_into(x, u, p, mdot, dx):
    """Everything of the right-hand side but the valve flow, which is given [kg/s]."""
    eps = x[EPS]
    net = force(x, p) - load_force(eps, p)
    if held(x, p, net):
        dx[EPS] = 0.0
        dx[RATE] = 0.0
        volume_rate = 0.0
    else:
        dx[EPS] = x[RATE]
        dx[RATE] = net / (p[MASS] * p[BASE + REST_LENGTH])
        volume_rate = muscle_volume_rate(p, BASE, eps, x[RATE])
    dx[PRESSURE] = pressure_rate(x[PRESSURE], muscle_volume(p, BASE, eps) + p[DEAD_VOLUME],
                                 volume_rate, mdot, p[GAS_CONSTANT], p[TEMPERATURE],
                                 p[POLYTROPIC])
    dx[AIR] = mdot
    dx[CREEP] = creep_rate(x[CREEP], x[PRESSURE] - p[P_ATM], p[COMPLIANCE], p[RETARDATION])
    stroke_rate = p[BASE + REST_LENGTH] * dx[EPS]
    if p[HYSTERESIS_LAW] == BOUC_WEN:
        dx[HYSTERESIS] = bouc_wen_rate(x[HYSTERESIS], p[HYSTERESIS_STIFFNESS], p[SLIP_FORCE],
                                       p[BOUC_WEN_EXPONENT], stroke_rate)
        for i in range(1, N_HYSTERESIS):
            dx[HYSTERESIS + i] = 0.0
    else:
        for i in range(N_HYSTERESIS):
            dx[HYSTERESIS + i] = element_rate(x[HYSTERESIS + i], p[ELEMENT_STIFFNESS + i],
                                              p[ELEMENT_SLIP + i], stroke_rate)
    if p[REGULATED] != 0.0:
        dx[VALVE] = 0.0
        dx[CONTROL] = slew_limited(
            pilot_rate(x[CONTROL], target_pressure(u, p), p[FILL_TAU], p[EXHAUST_TAU]),
            p[RISE_RATE], p[FALL_RATE])
        return
    tau = p[VALVE_TIME_CONSTANT]
    dx[VALVE] = (min(max(u[0], -1.0), 1.0) - x[VALVE]) / tau if tau > 0.0 else 0.0
    dx[CONTROL] = 0.0


#: The law :func:`rhs_into` calls for the muscle's flow, as written here: the regulator's
#: or the valve's, chosen at each call. :data:`VARIANTS` binds each one instead.
flow = mass_flow
#: The functions a step module compiles with a variant's laws bound
#: (pamsim.engine.codegen.render_variant): written once, here.
SPECIALISED = ("rhs_into",)
#: The rig's variants by name (the kernels' keys): the flow law each binds.
VARIANTS = {"rhs_into_orifice": {"flow": "orifice_flow"},
            "rhs_into_iso6358": {"flow": "iso6358_flow"},
            "rhs_into_regulator": {"flow": "regulator_flow"}}


@njit(cache=True, error_model="numpy", inline="always")
def rhs_into(t, x, u, p, dx):
    """Right-hand side of the rig, written into ``dx`` (no allocation).

    Parameters
    ----------
    t : float
        Time [s] (the plant is autonomous; kept for the common signature).
    x : ndarray, shape (N_STATES,)
        State, see the module docstring.
    u : ndarray, shape (N_INPUTS,)
        Valve command [-] (or the regulator's set point [V]) in ``u[0]``.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters from :func:`pack`.
    dx : ndarray, shape (N_STATES,)
        Output: dx/dt.
    """
    derivatives_into(x, u, p, flow(x, u, p), dx)


#: The variant (:data:`VARIANTS`) that steps each flow law, by name (the kernels' key).
RHS_BY_LAW = {"orifice": "rhs_into_orifice", "iso6358": "rhs_into_iso6358",
              "regulator": "rhs_into_regulator"}


def flow_law_name(p: np.ndarray) -> str:
    """The name of what feeds the muscle: the regulator, or the valve's flow law."""
    if p[REGULATED] != 0.0:
        return "regulator"
    return "iso6358" if p[FLOW_LAW] == ISO6358_LAW else "orifice"


def fastest_time_constant(p: np.ndarray) -> float:
    """The shortest time constant of the regulator's pressure loop [s] (inf with a valve):
    its main stage's, which an explicit step must stay below."""
    return p[MAIN_TAU] if p[REGULATED] != 0.0 else math.inf


def state_scale(p: np.ndarray) -> np.ndarray:
    """Typical magnitude of each state, for the oracle's absolute tolerances."""
    return np.array([0.1, 1.0, p[P_ATM], 1e-3, 1.0, p[P_ATM], 0.01]
                    + [max(p[SLIP_FORCE], 1.0)] * N_HYSTERESIS)


@njit(cache=True, error_model="numpy")
def outputs_into(x, u, p, y):
    """Named outputs (:data:`OUTPUT_NAMES`) of the plant at one state, written into ``y``."""
    l0 = p[BASE + REST_LENGTH]
    f = force(x, p)
    load = load_force(x[EPS], p)
    y[0] = l0 * x[EPS]
    y[1] = l0 * (1.0 - x[EPS])
    y[2] = f
    y[3] = load
    y[4] = mass_flow(x, u, p)
    y[5] = muscle_volume(p, BASE, x[EPS]) + p[DEAD_VOLUME]
    y[6] = 1.0 if held(x, p, f - load) else 0.0
    y[7] = target_pressure(u, p) if p[REGULATED] != 0.0 else 0.0
    y[8] = hysteresis_force(x, p)


@njit(cache=True, error_model="numpy")
def _outputs_along(states, commands, p):
    n = states.shape[0]
    y = np.empty((n, N_OUTPUTS))
    for i in range(n):
        outputs_into(states[i], commands[i], p, y[i])
    return y


def outputs_along(states, commands, p):
    """:func:`outputs_into` for every row of a trajectory; returns shape (n, N_OUTPUTS)."""
    commands = np.asarray(commands, dtype=np.float64)
    if commands.ndim == 1:
        commands = np.stack([commands, np.zeros_like(commands)], axis=1)
    return _outputs_along(np.ascontiguousarray(states, dtype=np.float64),
                          np.ascontiguousarray(commands), p)


@njit(cache=True, error_model="numpy")
def measure_into(x, p, y):
    """What the sensors read (:data:`MEASUREMENT_NAMES`): contraction, its rate, pressure."""
    y[0], y[1], y[2] = x[EPS], x[RATE], x[PRESSURE]


@njit(cache=True, error_model="numpy")
def constrain(x, p):
    """Project a state onto the plant's constraints after a step.

    A load below the stop lands there, at rest (an inelastic landing: the load is
    put on the stop and its downward rate dropped; a rising load below the stop
    keeps its rate); a hysteresis element that overshot its slip force in the step
    is put back on it.
    """
    if p[HAS_STOP] != 0.0 and x[EPS] <= p[STOP]:
        x[EPS] = p[STOP]
        if x[RATE] < 0.0:
            x[RATE] = 0.0
    if p[HYSTERESIS_LAW] == BOUC_WEN:
        x[HYSTERESIS] = clamp_element(x[HYSTERESIS], p[SLIP_FORCE])
    else:
        for i in range(N_HYSTERESIS):
            x[HYSTERESIS + i] = clamp_element(x[HYSTERESIS + i], p[ELEMENT_SLIP + i])


@njit(cache=True, error_model="numpy")
def check_state(x, p, pressure_margin):
    """Validity of a state: 0 if valid, else a failure code (see :data:`FAILURES`).

    A slack muscle (the load falls back) is valid. Without a stop, a muscle
    stretched past its rest length (eps < 0) is not: its force law does not hold.
    """
    for i in range(N_STATES):
        if not math.isfinite(x[i]):
            return 1
    if x[PRESSURE] <= 0.0 or x[PRESSURE] > p[PRESSURE_LIMIT] * (1.0 + pressure_margin):
        return 2
    if p[HAS_STOP] == 0.0 and x[EPS] < 0.0:
        return 3
    if x[EPS] >= 1.0:
        return 4
    return 0


FAILURES = {
    1: "a state became NaN or infinite",
    2: "the muscle pressure left the range (0, supply pressure x (1 + pressure_margin)]",
    3: "the muscle was stretched beyond its rest length (contraction < 0), where its force law "
       "does not hold: the load needs a stop or more pressure",
    4: "the load rose to the muscle's anchor (contraction >= 1): a slack muscle cannot stop a "
       "flung load; more friction or a lighter drive",
}

#: What the rig's vectors hold (:class:`pamsim.plants.spec.PlantSpec`).
SPEC = PlantSpec(
    kind=KIND, module=__name__,
    states=signals(STATE_NAMES, STATE_UNITS),
    commands=signals(("command", "command_unused"), ("-", "-"), (
        "the valve's command, or the regulator's set point over its range", "unused")),
    measurements=signals(MEASUREMENT_NAMES, MEASUREMENT_UNITS),
    tracked=(Tracked("eps", EPS, TRACKED_UNIT, TRACKED_SCALE, (0, 1, 2)),),
    outputs=signals(OUTPUT_NAMES, OUTPUT_UNITS),
    failures=FAILURES, layout=LAYOUT,
    description="one muscle lifting a load, driven by a valve or a pressure regulator")
#: What the loop reads of the spec: the tracked states, their display scales, the
#: reference's columns (value, rate, acceleration of each).
TRACKED_STATES, TRACKED_SCALES = SPEC.tracked_states, SPEC.tracked_scales
N_REFERENCE = SPEC.n_reference_columns
