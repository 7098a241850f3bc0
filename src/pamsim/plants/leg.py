"""A leg of PAM pairs: hip, knee and ankle, with mono- and bi-articular muscles.

The mechanics are the planar chain of :mod:`pamsim.laws.chain` (thigh, shank, foot
hanging from a fixed hip); each joint is free or locked (held at its start angle), with
viscous friction and a one-sided spring-damper at each end of its range. Up to
:data:`~pamsim.params.leg.MAX_PAIRS` muscle pairs drive it, each on one 5/3 valve; a
muscle spans one or two joints on pulleys, its contraction

    ``eps = eps0 + sum_j r_j (q_j - q_neutral_j) / l0``

(``r_j`` its signed moment arm at joint j), its tension (paper Eqs. 2-3, or any static
law the muscle names) turning joint j by ``r_j F``. Every muscle's pressure follows the
chamber law (paper Eq. 6) with its braid volume (Eqs. 8-13) and its valve's tube, every
valve path the
orifice law (Eqs. 4-5) or ISO 6358, exactly as the knee's (:mod:`pamsim.plants.knee`):
with hip and ankle locked and one pair on the knee, the leg is that knee.

State (flat float64 vector, SI; pair k is the k-th of ``LegParams.pairs``, its muscles
``a`` (filled by a positive command) and ``b``)::

    q_hip, q_knee, q_ankle            joint angles [rad]
    qd_hip, qd_knee, qd_ankle         joint rates [rad/s]
    p_0a, p_0b, ..., p_3a, p_3b       absolute muscle pressures [Pa]
    air_0a, ..., air_3b               net air mass into each muscle since t = 0 [kg]
    valve_0 .. valve_3                lagged spool openings [-] (held at 0 for an ideal valve):
                                      the pair's 5/3 valve, or its muscle a's 3/3 valve
    valve_0b .. valve_3b              muscle b's 3/3 spool opening [-] (0 for a 5/3 pair)
    hyst_0a_1 .. hyst_3b_4            each muscle's hysteresis elements [N] (Maxwell-slip;
                                      Bouc-Wen uses the first), opposing its motion, as the
                                      rig's (:mod:`pamsim.plants.rig`); 0 without hysteresis
    creep_0a .. creep_3b              each muscle's creep contraction [-] (Kelvin-Voigt): it
                                      pulls as at ``eps - creep``; 0 without creep

Slots of pairs a leg does not have hold still (no flow, no torque). Commands, each in
[-1, 1], pair by pair: one for a pair on a 5/3 valve (positive fills ``a`` and vents
``b``), two for a pair on one 3/3 valve per muscle (``valve.layout = "3/3-pair"``: ``a``'s,
then ``b``'s, each positive filling its muscle and negative venting it), as the knee's. Measurements: the joint angles and rates and the pressures.
Tracked coordinates: the three joint angles, shown in degrees.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pamsim.laws.bouc_wen import bouc_wen_rate
from pamsim.laws.chain import bias_into, inverse_dynamics_into, mass_matrix_into
from pamsim.laws.chamber import pressure_rate
from pamsim.laws.creep import creep_rate
from pamsim.laws.flow import flow_constants, orifice_mass_flow_from_constants
from pamsim.laws.geometry import volume_from_coefficients, volume_rate_from_coefficients
from pamsim.laws.iso6358 import iso6358_mass_flow
from pamsim.laws.maxwell_slip import clamp_element, element_parameters, element_rate
from pamsim.laws.muscle import dynamic_force_from_static
from pamsim.laws.valve import dead_band_opening, valve_areas
from pamsim.params.knee import PneumaticParams, ValveParams
from pamsim.params.leg import JOINTS, MAX_PAIRS, LegJointParams, LegMuscleParams, LegParams
from pamsim.params.rig import CreepParams, HysteresisParams
from pamsim.plants import muscle as muscle_block
from pamsim.plants.layout import Layout
from pamsim.plants.spec import PlantSpec, Tracked, signals

KIND = "leg"
N_JOINTS = 3
N_MUSCLES = 2 * MAX_PAIRS
#: Maxwell-slip elements per muscle (the rig's).
N_HYSTERESIS = 4
MUSCLE_NAMES = tuple(f"{k}{side}" for k in range(MAX_PAIRS) for side in "ab")
STATE_NAMES = (tuple(f"q_{j}" for j in JOINTS) + tuple(f"qd_{j}" for j in JOINTS)
               + tuple(f"p_{m}" for m in MUSCLE_NAMES) + tuple(f"air_{m}" for m in MUSCLE_NAMES)
               + tuple(f"valve_{k}" for k in range(MAX_PAIRS))
               + tuple(f"valve_{k}b" for k in range(MAX_PAIRS))
               + tuple(f"hyst_{m}_{i + 1}" for m in MUSCLE_NAMES for i in range(N_HYSTERESIS))
               + tuple(f"creep_{m}" for m in MUSCLE_NAMES))
STATE_UNITS = ("rad",) * 3 + ("rad/s",) * 3 + ("Pa",) * N_MUSCLES + ("kg",) * N_MUSCLES + (
    "-",) * (2 * MAX_PAIRS) + ("N",) * (N_MUSCLES * N_HYSTERESIS) + ("-",) * N_MUSCLES
Q, QD, P0, AIR0, VALVE0 = 0, 3, 6, 6 + N_MUSCLES, 6 + 2 * N_MUSCLES
VALVE0B = VALVE0 + MAX_PAIRS
HYST0 = VALVE0B + MAX_PAIRS
CREEP0 = HYST0 + N_MUSCLES * N_HYSTERESIS
N_STATES = len(STATE_NAMES)
#: Command slots: two per pair at most (a pair on 3/3 valves takes two).
N_INPUTS = 2 * MAX_PAIRS
N_MEASUREMENTS = 6 + N_MUSCLES
#: The foot's angle in the chain at ankle angle 0: at right angles to the shank, forward.
FOOT_OFFSET = 0.5 * math.pi

MUSCLE = muscle_block.MUSCLE
ATTACH = Layout.of(LegMuscleParams, derived=tuple(
    (f"lever_{what}_{j}", unit, f"{doc} at the {j} (0 without a lever)")
    for j in JOINTS for what, unit, doc in (
        ("flag", "-", "1 for a lever"), ("proximal", "m", "distance a of one attachment"),
        ("distal", "m", "distance b of the other"), ("angle", "rad", "angle at the axis at "
                                                    "the neutral angle"),
        ("sign", "-", "+1 when the muscle shortens as the angle grows, else -1"),
        ("path0", "m", "path length across the joint at the neutral angle"))))
JOINT = Layout.of(LegJointParams, derived=(("locked_flag", "-", "1 for a locked joint"),))
VALVE_BLOCK = Layout.of(ValveParams, derived=(
    ("flow_gain", "s/m", "C sqrt(2 / (R T)) of the orifice law"),
    ("active", "-", "1 for a pair the leg has, 0 for an empty slot"),
    ("three_three", "-", "1 for one 3/3 valve per muscle, 0 for one 5/3 valve"),
    ("command_offset", "-", "index of the pair's first command"),
    ("tube_volume", "m^3", "air volume of the tube from the valve to each of its muscles")))
PNEUMATICS = Layout.of(PneumaticParams)
HYSTERESIS_BLOCK = Layout.of(HysteresisParams, derived=tuple(
    (f"{what}_{i + 1}", unit, f"{doc} of Maxwell-slip element {i + 1}")
    for what, unit, doc in (("element_stiffness", "N/m", "stiffness"),
                            ("element_slip_force", "N", "slip force"))
    for i in range(N_HYSTERESIS)))
CREEP_BLOCK = Layout.of(CreepParams)
_blocks = {}
for _m in MUSCLE_NAMES:
    _blocks[f"muscle_{_m}"] = MUSCLE
    _blocks[f"attach_{_m}"] = ATTACH
    _blocks[f"hysteresis_{_m}"] = HYSTERESIS_BLOCK
    _blocks[f"creep_{_m}"] = CREEP_BLOCK
for _k in range(MAX_PAIRS):
    _blocks[f"valve_{_k}"] = VALVE_BLOCK
for _j in JOINTS:
    _blocks[_j] = JOINT
_blocks["pneumatics"] = PNEUMATICS
#: The leg's packed vector.
LAYOUT = Layout.compose(_blocks, derived=(
    *((f"{what}_{s}", unit, f"{what} of the {s}") for what, unit in (
        ("length", "m"), ("mass", "kg"), ("com", "m"), ("inertia", "kg m^2"))
      for s in ("thigh", "shank", "foot")),
    ("gravity", "m/s^2", "gravitational acceleration"),
    ("r_crit", "-", "critical pressure ratio of the orifice"),
    ("psi_choked", "-", "orifice flow function when choked"),
    ("psi_laminar", "-", "orifice flow function at the laminar ratio"),
    ("pressure_limit", "Pa", "supply pressure: a muscle above it (with the margin) is a "
     "failure"),
    ("n_pairs", "-", "number of muscle pairs"),
    ("n_commands", "-", "number of valve commands (one per 5/3 pair, two per 3/3 pair)")))
N_PARAMS = len(LAYOUT)

MUSCLE_BASES = tuple(LAYOUT.offset(f"muscle_{m}") for m in MUSCLE_NAMES)
ATTACH_BASES = tuple(LAYOUT.offset(f"attach_{m}") for m in MUSCLE_NAMES)
VALVE_BASES = tuple(LAYOUT.offset(f"valve_{k}") for k in range(MAX_PAIRS))
JOINT_BASES = tuple(LAYOUT.offset(j) for j in JOINTS)
HYSTERESIS_BASES = tuple(LAYOUT.offset(f"hysteresis_{m}") for m in MUSCLE_NAMES)
CREEP_BASES = tuple(LAYOUT.offset(f"creep_{m}") for m in MUSCLE_NAMES)
HYSTERESIS_LAW, SLIP_FORCE, HYSTERESIS_STIFFNESS, BOUC_WEN_EXPONENT = HYSTERESIS_BLOCK.get(
    "law", "slip_force_N", "stiffness", "bouc_wen_exponent")
ELEMENT_STIFFNESS, ELEMENT_SLIP = (HYSTERESIS_BLOCK["element_stiffness_1"],
                                   HYSTERESIS_BLOCK["element_slip_force_1"])
BOUC_WEN = HYSTERESIS_BLOCK.choice("law", "bouc-wen")
COMPLIANCE, RETARDATION = CREEP_BLOCK.get("compliance", "retardation_time_s")
#: A muscle without hysteresis or creep: no slip force, no compliance (its states stay 0).
NO_HYSTERESIS, NO_CREEP = HysteresisParams(slip_force_N=0.0), CreepParams(compliance_per_bar=0.0)
ARM_HIP, ARM_KNEE, ARM_ANKLE, EPS0 = ATTACH.get("arm_hip", "arm_knee", "arm_ankle",
                                                 "initial_contraction")
#: Offset of each joint's lever block in a muscle's attachment block: flag, a, b, angle at
#: the neutral angle, sign, path length at the neutral angle.
LEVER = tuple(ATTACH[f"lever_flag_{j}"] for j in JOINTS)
LEVER_A, LEVER_B, LEVER_ANGLE, LEVER_SIGN, LEVER_PATH0 = 1, 2, 3, 4, 5
LOW, HIGH, NEUTRAL, VISCOUS, STOP_K, STOP_D, LOCKED = JOINT.get(
    "low", "high", "neutral", "viscous_Nms", "stop_stiffness_Nm", "stop_damping_Nms",
    "locked_flag")
(MAX_AREA, DISCHARGE, FLOW_LAW, SONIC_CONDUCTANCE, CRITICAL_RATIO, SUBSONIC_EXPONENT,
 TIME_CONSTANT, DEAD_BAND, FLOW_GAIN, ACTIVE, TUBE_LENGTH, TUBE_BORE, TUBE_VOLUME,
 THREE_THREE, COMMAND_OFFSET) = (
    VALVE_BLOCK.get("max_area", "discharge_coefficient", "flow_law", "sonic_conductance",
                    "critical_ratio", "subsonic_exponent", "time_constant", "dead_band",
                    "flow_gain", "active", "tube_length_m", "tube_bore", "tube_volume",
                    "three_three", "command_offset"))
ISO6358_LAW = VALVE_BLOCK.choice("flow_law", "iso6358")
P_SUPPLY, P_ATM, TEMPERATURE, GAS_CONSTANT, GAMMA, POLYTROPIC, LAMINAR_RATIO = LAYOUT.get(
    "pneumatics.supply_pressure", "pneumatics.atmospheric_pressure", "pneumatics.temperature_K",
    "pneumatics.gas_constant_J_kgK", "pneumatics.heat_capacity_ratio",
    "pneumatics.polytropic_index", "pneumatics.laminar_ratio")
LENGTHS = LAYOUT["length_thigh"]
MASSES = LAYOUT["mass_thigh"]
COMS = LAYOUT["com_thigh"]
INERTIAS = LAYOUT["inertia_thigh"]
GRAVITY, R_CRIT, PSI_CHOKED, PSI_LAMINAR, PRESSURE_LIMIT, N_PAIRS, N_COMMANDS = LAYOUT.get(
    "gravity", "r_crit", "psi_choked", "psi_laminar", "pressure_limit", "n_pairs",
    "n_commands")
REST_LENGTH, VOLUME_SCALE, COS2 = MUSCLE.get("rest_length", "volume_scale", "cos2")


def pack(leg: LegParams) -> np.ndarray:
    """Flatten a :class:`~pamsim.params.leg.LegParams` into the kernel's SI vector."""
    p = np.zeros(N_PARAMS)
    for k, pair in enumerate(leg.pairs):
        for side, muscle in (("a", pair.a), ("b", pair.b)):
            name = f"{k}{side}"
            MUSCLE.fill(p, muscle.muscle, LAYOUT.offset(f"muscle_{name}"))
            ATTACH.fill(p, muscle, LAYOUT.offset(f"attach_{name}"))
            HYSTERESIS_BLOCK.fill(p, muscle.hysteresis or NO_HYSTERESIS,
                                  LAYOUT.offset(f"hysteresis_{name}"))
            CREEP_BLOCK.fill(p, muscle.creep or NO_CREEP, LAYOUT.offset(f"creep_{name}"))
            for j, lever in enumerate(muscle.levers):
                if lever is not None:
                    base = LAYOUT.offset(f"attach_{name}") + LEVER[j]
                    p[base:base + 6] = (1.0, 1e-3 * lever.proximal_mm, 1e-3 * lever.distal_mm,
                                        math.radians(lever.angle_deg), lever.sign,
                                        lever.path(0.0))
                    p[LAYOUT.offset(f"attach_{name}") + ARM_HIP + j] = lever.arm(0.0)
        VALVE_BLOCK.fill(p, pair.valve, VALVE_BASES[k])
        p[VALVE_BASES[k] + ACTIVE] = 1.0
        p[VALVE_BASES[k] + THREE_THREE] = float(pair.valve.layout == "3/3-pair")
        p[VALVE_BASES[k] + COMMAND_OFFSET] = p[N_COMMANDS]
        p[N_COMMANDS] += 2.0 if pair.valve.layout == "3/3-pair" else 1.0
    for k in range(len(leg.pairs), MAX_PAIRS):  # empty slots: a valid muscle that never moves
        for side in "ab":
            base = LAYOUT.offset(f"muscle_{k}{side}")
            MUSCLE.fill(p, leg.pairs[0].a.muscle, base)
            p[LAYOUT.offset(f"attach_{k}{side}") + EPS0] = leg.pairs[0].a.initial_contraction
            HYSTERESIS_BLOCK.fill(p, NO_HYSTERESIS, LAYOUT.offset(f"hysteresis_{k}{side}"))
            CREEP_BLOCK.fill(p, NO_CREEP, LAYOUT.offset(f"creep_{k}{side}"))
    for j, joint in zip(JOINTS, leg.joints):
        JOINT.fill(p, joint, LAYOUT.offset(j))
        p[LAYOUT.offset(j) + LOCKED] = float(joint.locked)
    PNEUMATICS.fill(p, leg.pneumatics, LAYOUT.offset("pneumatics"))
    lengths, masses, coms, inertias = leg.segment_values()
    p[LENGTHS:LENGTHS + 3], p[MASSES:MASSES + 3] = lengths, masses
    p[COMS:COMS + 3], p[INERTIAS:INERTIAS + 3] = coms, inertias
    p[GRAVITY] = leg.gravity_m_s2
    p[N_PAIRS] = len(leg.pairs)
    derive(p)
    return p


def derive(p: np.ndarray) -> None:
    """Fill the derived slots from the independent ones (in place)."""
    for base in MUSCLE_BASES:
        muscle_block.derive_muscle(p, base)
    for base in HYSTERESIS_BASES:
        stiffnesses, slips = element_parameters(p[base + SLIP_FORCE],
                                                p[base + HYSTERESIS_STIFFNESS], N_HYSTERESIS)
        p[base + ELEMENT_STIFFNESS:base + ELEMENT_STIFFNESS + N_HYSTERESIS] = stiffnesses
        p[base + ELEMENT_SLIP:base + ELEMENT_SLIP + N_HYSTERESIS] = slips
    for base in VALVE_BASES:
        p[base + FLOW_GAIN] = p[base + DISCHARGE] * math.sqrt(
            2.0 / (p[GAS_CONSTANT] * p[TEMPERATURE]))
        p[base + TUBE_VOLUME] = math.pi * (0.5 * p[base + TUBE_BORE]) ** 2 * p[base + TUBE_LENGTH]
    p[R_CRIT], p[PSI_CHOKED], p[PSI_LAMINAR] = flow_constants(p[GAMMA], p[LAMINAR_RATIO])
    p[PRESSURE_LIMIT] = p[P_SUPPLY]


def n_commands(p) -> int:
    """One valve command per 5/3 pair, two per pair on 3/3 valves."""
    return int(p[N_COMMANDS])


def command_offsets(p) -> list[int]:
    """Index of each pair's first command (pairs in order)."""
    return [int(p[VALVE_BASES[k] + COMMAND_OFFSET]) for k in range(int(p[N_PAIRS]))]


@njit(cache=True, error_model="numpy", inline="always")
def inputs_of(applied):
    """The valves' commands as the plant's input tuple."""
    return (applied[0], applied[1], applied[2], applied[3], applied[4], applied[5],
            applied[6], applied[7])


@njit(cache=True, error_model="numpy", inline="always")
def lever_path_and_arm(p, lever, offset):
    """Path length [m] across a joint between a lever's attachment points and its signed
    moment arm ``-dL/dq`` [m], at ``offset = q - q_neutral`` [rad] (the law of cosines,
    :class:`pamsim.params.leg.LeverParams`); ``lever`` is the slot of its flag."""
    a, b = p[lever + LEVER_A], p[lever + LEVER_B]
    sign = p[lever + LEVER_SIGN]
    gamma = p[lever + LEVER_ANGLE] - sign * offset
    path = math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(gamma))
    return path, sign * a * b * math.sin(gamma) / path


@njit(cache=True, error_model="numpy", inline="always")
def muscle_arm(p, m, j, qj):
    """Signed moment arm [m] of muscle slot ``m`` at joint ``j`` at angle ``qj``: its
    pulley's, or its lever's at that angle (0 where it does not span the joint)."""
    a = ATTACH_BASES[m]
    lever = a + LEVER[j]
    if p[lever] != 0.0:
        return lever_path_and_arm(p, lever, qj - p[JOINT_BASES[j] + NEUTRAL])[1]
    return p[a + ARM_HIP + j]


@njit(cache=True, error_model="numpy", inline="always")
def muscle_kinematics(p, m, q, qd):
    """``(eps, eps_rate)`` of muscle slot ``m`` at joint angles ``q`` and rates ``qd``: the
    shortening of its path over each joint it spans (a pulley's ``r (q - q_neutral)``, a
    lever's ``L(q_neutral) - L(q)``) over its rest length."""
    a = ATTACH_BASES[m]
    length = p[MUSCLE_BASES[m] + REST_LENGTH]
    travel = 0.0
    travel_rate = 0.0
    for j in range(N_JOINTS):
        arm = p[a + ARM_HIP + j]
        if arm != 0.0:
            lever = a + LEVER[j]
            if p[lever] != 0.0:
                path, arm = lever_path_and_arm(p, lever, q[j] - p[JOINT_BASES[j] + NEUTRAL])
                travel += p[lever + LEVER_PATH0] - path
            else:
                travel += arm * (q[j] - p[JOINT_BASES[j] + NEUTRAL])
            travel_rate += arm * qd[j]
    return p[a + EPS0] + travel / length, travel_rate / length


@njit(cache=True, error_model="numpy", inline="always")
def muscle_tension(x, p, m, eps, rate):
    """Tension of muscle slot ``m`` [N]: its static law at ``eps`` less its creep, minus its
    braid friction and hysteresis (paper Eqs. 2-3; the rig's laws), clamped at zero."""
    base = MUSCLE_BASES[m]
    static = muscle_block.static_force(p, base, x[P0 + m] - p[P_ATM], eps - x[CREEP0 + m])
    hysteresis = 0.0
    for i in range(N_HYSTERESIS):
        hysteresis += x[HYST0 + N_HYSTERESIS * m + i]
    return dynamic_force_from_static(static, muscle_block.friction(p, base, rate) + hysteresis)


@njit(cache=True, error_model="numpy")
def joint_torques_into(x, p, tau):
    """The joints' torques from muscles, friction and end stops [N m] into ``tau``."""
    q, qd = x[Q:Q + N_JOINTS], x[QD:QD + N_JOINTS]
    passive_torques_into(p, q, qd, tau)
    n_active = 2 * int(p[N_PAIRS])
    for m in range(n_active):
        eps, rate = muscle_kinematics(p, m, q, qd)
        force = muscle_tension(x, p, m, eps, rate)
        a = ATTACH_BASES[m]
        for j in range(N_JOINTS):
            if p[a + ARM_HIP + j] != 0.0:
                tau[j] += muscle_arm(p, m, j, q[j]) * force


@njit(cache=True, error_model="numpy")
def passive_torques_into(p, q, qd, tau):
    """The joints' own torques [N m]: viscous friction and the end stops."""
    for j in range(N_JOINTS):
        jb = JOINT_BASES[j]
        torque = -p[jb + VISCOUS] * qd[j]
        if q[j] > p[jb + HIGH]:
            torque -= p[jb + STOP_K] * (q[j] - p[jb + HIGH]) + p[jb + STOP_D] * qd[j]
        elif q[j] < p[jb + LOW]:
            torque -= p[jb + STOP_K] * (q[j] - p[jb + LOW]) + p[jb + STOP_D] * qd[j]
        tau[j] = torque


@njit(cache=True, error_model="numpy")
def muscle_torques_needed_into(p, q, qd, qdd, tau):
    """The muscles' torques [N m] that give the chain the accelerations ``qdd`` at angles
    ``q`` and rates ``qd``: its inverse dynamics less the joints' own torques (the plant's
    equation of motion solved for the muscles, as the model-based controllers need it)."""
    chain_q = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        chain_q[j] = q[j]
    chain_q[2] += FOOT_OFFSET
    inverse_dynamics_into(chain_q, qd, qdd, p[LENGTHS:LENGTHS + 3], p[MASSES:MASSES + 3],
                          p[COMS:COMS + 3], p[INERTIAS:INERTIAS + 3], p[GRAVITY], tau)
    own = np.empty(N_JOINTS)
    passive_torques_into(p, q, qd, own)
    for j in range(N_JOINTS):
        tau[j] -= own[j]


@njit(cache=True, error_model="numpy")
def accelerations_into(x, p, tau, qdd):
    """Joint accelerations from the torques: ``M q'' = tau - h`` with locked joints held."""
    q = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        q[j] = x[Q + j]
    q[2] += FOOT_OFFSET
    qd = x[QD:QD + N_JOINTS]
    lengths, masses = p[LENGTHS:LENGTHS + 3], p[MASSES:MASSES + 3]
    coms, inertias = p[COMS:COMS + 3], p[INERTIAS:INERTIAS + 3]
    M = np.empty((N_JOINTS, N_JOINTS))
    h = np.empty(N_JOINTS)
    mass_matrix_into(q, lengths, masses, coms, inertias, M)
    bias_into(q, qd, lengths, masses, coms, inertias, p[GRAVITY], h)
    b = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        b[j] = tau[j] - h[j]
    for j in range(N_JOINTS):
        if p[JOINT_BASES[j] + LOCKED] != 0.0:
            for k in range(N_JOINTS):
                M[j, k] = 0.0
                M[k, j] = 0.0
            M[j, j] = 1.0
            b[j] = 0.0
    # Gaussian elimination without pivoting: M is symmetric positive definite
    for i in range(N_JOINTS):
        for r in range(i + 1, N_JOINTS):
            f = M[r, i] / M[i, i]
            if f != 0.0:
                for c in range(i, N_JOINTS):
                    M[r, c] -= f * M[i, c]
                b[r] -= f * b[i]
    for i in range(N_JOINTS - 1, -1, -1):
        total = b[i]
        for c in range(i + 1, N_JOINTS):
            total -= M[i, c] * qdd[c]
        qdd[i] = total / M[i, i]


@njit(cache=True, error_model="numpy")
def pair_flows(x, u, p, k):
    """Net mass flows into pair ``k``'s muscles through its 5/3 valve, or its two 3/3
    valves [kg/s]."""
    vb = VALVE_BASES[k]
    c = int(p[vb + COMMAND_OFFSET])
    lagged = p[vb + TIME_CONSTANT] > 0.0
    opening = x[VALVE0 + k] if lagged else u[c]
    if p[vb + DEAD_BAND] > 0.0:
        opening = dead_band_opening(opening, p[vb + DEAD_BAND])
    s1, e1, s2, e2 = valve_areas(opening, 1.0)
    if p[vb + THREE_THREE] != 0.0:  # muscle b on a valve of its own: its opening fills it
        opening_b = x[VALVE0B + k] if lagged else u[c + 1]
        if p[vb + DEAD_BAND] > 0.0:
            opening_b = dead_band_opening(opening_b, p[vb + DEAD_BAND])
        s2, e2, _, _ = valve_areas(opening_b, 1.0)
    pa, pb = x[P0 + 2 * k], x[P0 + 2 * k + 1]
    if p[vb + FLOW_LAW] == ISO6358_LAW:
        c = p[vb + SONIC_CONDUCTANCE]
        args = (p[vb + CRITICAL_RATIO], p[LAMINAR_RATIO], p[TEMPERATURE],
                p[vb + SUBSONIC_EXPONENT])
        return (iso6358_mass_flow(p[P_SUPPLY], pa, s1 * c, *args)
                + iso6358_mass_flow(p[P_ATM], pa, e1 * c, *args),
                iso6358_mass_flow(p[P_SUPPLY], pb, s2 * c, *args)
                + iso6358_mass_flow(p[P_ATM], pb, e2 * c, *args))
    area = p[vb + MAX_AREA]
    args = (p[vb + FLOW_GAIN], p[GAMMA], p[LAMINAR_RATIO], p[R_CRIT], p[PSI_CHOKED],
            p[PSI_LAMINAR])
    return (orifice_mass_flow_from_constants(p[P_SUPPLY], pa, s1 * area, *args)
            + orifice_mass_flow_from_constants(p[P_ATM], pa, e1 * area, *args),
            orifice_mass_flow_from_constants(p[P_SUPPLY], pb, s2 * area, *args)
            + orifice_mass_flow_from_constants(p[P_ATM], pb, e2 * area, *args))


@njit(cache=True, error_model="numpy")
def rhs_into(t, x, u, p, dx):
    """Right-hand side of the leg, written into ``dx`` (see the module docstring)."""
    tau = np.empty(N_JOINTS)
    qdd = np.empty(N_JOINTS)
    joint_torques_into(x, p, tau)
    accelerations_into(x, p, tau, qdd)
    for j in range(N_JOINTS):
        dx[Q + j] = x[QD + j]
        dx[QD + j] = qdd[j]
    for i in range(P0, N_STATES):
        dx[i] = 0.0
    q, qd = x[Q:Q + N_JOINTS], x[QD:QD + N_JOINTS]
    gas = (p[GAS_CONSTANT], p[TEMPERATURE], p[POLYTROPIC])
    for k in range(int(p[N_PAIRS])):
        flows = pair_flows(x, u, p, k)
        for side in range(2):
            m = 2 * k + side
            base = MUSCLE_BASES[m]
            eps, rate = muscle_kinematics(p, m, q, qd)
            geo = (p[base + VOLUME_SCALE], p[base + COS2], p[base + REST_LENGTH])
            tube = p[VALVE_BASES[k] + TUBE_VOLUME]  # the tube's air, a dead volume
            dx[P0 + m] = pressure_rate(x[P0 + m], volume_from_coefficients(eps, *geo) + tube,
                                       volume_rate_from_coefficients(eps, rate, *geo),
                                       flows[side], *gas)
            dx[AIR0 + m] = flows[side]
            hb = HYSTERESIS_BASES[m]
            if p[hb + SLIP_FORCE] > 0.0:  # without hysteresis its elements stay at 0
                stroke_rate = p[base + REST_LENGTH] * rate
                h = HYST0 + N_HYSTERESIS * m
                if p[hb + HYSTERESIS_LAW] == BOUC_WEN:
                    dx[h] = bouc_wen_rate(x[h], p[hb + HYSTERESIS_STIFFNESS],
                                          p[hb + SLIP_FORCE], p[hb + BOUC_WEN_EXPONENT],
                                          stroke_rate)
                else:
                    for i in range(N_HYSTERESIS):
                        dx[h + i] = element_rate(x[h + i], p[hb + ELEMENT_STIFFNESS + i],
                                                 p[hb + ELEMENT_SLIP + i], stroke_rate)
            cb = CREEP_BASES[m]
            if p[cb + COMPLIANCE] > 0.0:  # without creep it stays at 0
                dx[CREEP0 + m] = creep_rate(x[CREEP0 + m], x[P0 + m] - p[P_ATM],
                                            p[cb + COMPLIANCE], p[cb + RETARDATION])
        tc = p[VALVE_BASES[k] + TIME_CONSTANT]
        if tc > 0.0:
            c = int(p[VALVE_BASES[k] + COMMAND_OFFSET])
            dx[VALVE0 + k] = (min(max(u[c], -1.0), 1.0) - x[VALVE0 + k]) / tc
            if p[VALVE_BASES[k] + THREE_THREE] != 0.0:
                dx[VALVE0B + k] = (min(max(u[c + 1], -1.0), 1.0) - x[VALVE0B + k]) / tc


@njit(cache=True, error_model="numpy")
def measure_into(x, p, y):
    """Angles, rates and pressures: what the controllers' sensors read."""
    for i in range(N_MEASUREMENTS):
        y[i] = x[i]


@njit(cache=True, error_model="numpy")
def constrain(x, p):
    """Hysteresis elements kept within their slip forces after a step that overshot one
    (locked joints are held by their zero acceleration)."""
    for m in range(2 * int(p[N_PAIRS])):
        hb = HYSTERESIS_BASES[m]
        if p[hb + SLIP_FORCE] <= 0.0:
            continue
        h = HYST0 + N_HYSTERESIS * m
        if p[hb + HYSTERESIS_LAW] == BOUC_WEN:
            x[h] = clamp_element(x[h], p[hb + SLIP_FORCE])
        else:
            for i in range(N_HYSTERESIS):
                x[h + i] = clamp_element(x[h + i], p[hb + ELEMENT_SLIP + i])


@njit(cache=True, error_model="numpy")
def check_state(x, p, margin):
    """0 for a valid state, else a key of :data:`FAILURES`."""
    for i in range(N_STATES):
        if not math.isfinite(x[i]):
            return 1
    q, qd = x[Q:Q + N_JOINTS], x[QD:QD + N_JOINTS]
    for m in range(2 * int(p[N_PAIRS])):
        if x[P0 + m] <= 0.0 or x[P0 + m] > p[PRESSURE_LIMIT] * (1.0 + margin):
            return 2
        eps, _ = muscle_kinematics(p, m, q, qd)
        if eps < 0.0:
            return 3
    return 0


FAILURES = {
    1: "a state became NaN or infinite",
    2: "a muscle pressure left the range (0, supply pressure x (1 + pressure_margin)]",
    3: "a muscle was stretched beyond its rest length (contraction < 0), where its force law "
       "does not hold: a joint left the range its muscles' contractions allow",
}


def state_scale(p) -> np.ndarray:
    """Typical magnitudes of the states, for the reference path's tolerances."""
    return np.array([1e-2] * 3 + [1e-1] * 3 + [p[P_ATM]] * N_MUSCLES + [1e-6] * N_MUSCLES
                    + [1e-2] * (2 * MAX_PAIRS)
                    + [max(float(np.max(p[np.array(HYSTERESIS_BASES) + SLIP_FORCE])), 1.0)]
                    * (N_MUSCLES * N_HYSTERESIS) + [1e-3] * N_MUSCLES)


OUTPUT_NAMES = (tuple(f"eps_{m}" for m in MUSCLE_NAMES) + tuple(f"force_{m}" for m in MUSCLE_NAMES)
                + tuple(f"torque_{j}" for j in JOINTS))
OUTPUT_UNITS = ("-",) * N_MUSCLES + ("N",) * N_MUSCLES + ("N m",) * N_JOINTS


@njit(cache=True, error_model="numpy")
def outputs_into(x, u, p, y):
    """Contractions, tensions and the joints' torques (muscles, friction, stops)."""
    q, qd = x[Q:Q + N_JOINTS], x[QD:QD + N_JOINTS]
    for m in range(N_MUSCLES):
        eps, rate = muscle_kinematics(p, m, q, qd)
        y[m] = eps
        y[N_MUSCLES + m] = muscle_tension(x, p, m, eps, rate) if m < 2 * int(p[N_PAIRS]) else 0.0
    tau = np.empty(N_JOINTS)
    joint_torques_into(x, p, tau)
    for j in range(N_JOINTS):
        y[2 * N_MUSCLES + j] = tau[j]


@njit(cache=True, error_model="numpy")
def _outputs_along(states, commands, p, out):
    u = np.zeros(N_INPUTS)
    for i in range(states.shape[0]):
        outputs_into(states[i], u, p, out[i])


def outputs_along(states, commands, p) -> np.ndarray:
    """The outputs at every sample, shape (n, len(OUTPUT_NAMES))."""
    out = np.empty((states.shape[0], len(OUTPUT_NAMES)))
    _outputs_along(np.ascontiguousarray(states), commands, p, out)
    return out


def air_drawn(states: np.ndarray, commands: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Air drawn from the supply by each muscle slot over a run [kg], shape (8,).

    The knee's rule (:func:`pamsim.metrics.air_drawn`): over each control interval a
    muscle whose valve path is open to the supply takes all the air that enters it, so its
    draw is the growth of its ``air_<muscle>`` state over those intervals. A 5/3 pair's
    first muscle is on the supply at an opening > 0 and its second at < 0; on 3/3 valves
    each muscle at its own opening > 0; a lagged spool is judged by its mean opening over
    the interval.

    Parameters
    ----------
    states : ndarray (n + 1, N_STATES)
        The states at the control instants.
    commands : ndarray (n + 1, N_INPUTS)
        The commands applied from each instant on.
    p : ndarray
        The packed leg.
    """
    from pamsim.metrics import interval_openings, on_supply

    states, commands = np.asarray(states), np.asarray(commands)
    gained = np.diff(states[:, AIR0:AIR0 + N_MUSCLES], axis=0)
    out = np.zeros(N_MUSCLES)
    for k in range(int(p[N_PAIRS])):
        vb = VALVE_BASES[k]
        c = int(p[vb + COMMAND_OFFSET])
        three = p[vb + THREE_THREE] != 0.0
        spools = states[:, [VALVE0 + k, VALVE0B + k if three else VALVE0 + k]]
        held = commands[:-1, [c, c + 1 if three else c]]
        openings = interval_openings(spools[:-1], spools[1:], held, p[vb + TIME_CONSTANT] > 0.0)
        supplied = on_supply(openings, three)
        for side in range(2):
            out[2 * k + side] = float(np.sum(gained[:, 2 * k + side][supplied[:, side]]))
    return out


def static_torques(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The muscles' (and stops') torques at rest in state ``x`` [N m]."""
    tau = np.empty(N_JOINTS)
    rest = x.copy()
    rest[QD:QD + N_JOINTS] = 0.0
    joint_torques_into(rest, p, tau)
    return tau


def gravity_torques(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The torques that hold the chain at rest at ``q`` against gravity [N m]."""
    chain_q = np.array(q, dtype=np.float64)
    chain_q[2] += FOOT_OFFSET
    h = np.empty(N_JOINTS)
    bias_into(chain_q, np.zeros(N_JOINTS), p[LENGTHS:LENGTHS + 3], p[MASSES:MASSES + 3],
              p[COMS:COMS + 3], p[INERTIAS:INERTIAS + 3], p[GRAVITY], h)
    return h


def start_state(params: LegParams, p: np.ndarray, values) -> np.ndarray:
    """At rest at the joint angles ``values`` [rad]: each pair at a mean gauge pressure of
    half the supply's, its pressure difference chosen so that the muscles hold the leg
    against gravity at every free joint (the least-squares difference of smallest norm
    when pairs outnumber the free joints, as with a bi-articular pair).

    Raises
    ------
    ValueError
        If a muscle is stretched or slack there, or no pressures within [0, supply] hold
        the leg.
    """
    q = np.asarray(values, dtype=np.float64).reshape(N_JOINTS)
    x = np.zeros(N_STATES)
    x[Q:Q + N_JOINTS] = q
    n = int(p[N_PAIRS])
    shown = ", ".join(f"{j} {math.degrees(v):.4g} deg" for j, v in zip(JOINTS, q))
    for m in range(2 * n):
        eps, _ = muscle_kinematics(p, m, q, np.zeros(N_JOINTS))
        pair, side = params.pairs[m // 2], "ab"[m % 2]
        slack = getattr(pair, side).muscle.slack_contraction
        if not 0.0 <= eps < slack:
            raise ValueError(f"cannot start at rest at {shown}: muscle {side} of pair "
                             f"{pair.name!r} would be at contraction {eps:.4f}, outside [0, "
                             f"{slack:.4f}) where it can pull")
    gauge = p[P_SUPPLY] - p[P_ATM]
    mean = 0.5 * gauge
    free = [j for j in range(N_JOINTS) if p[JOINT_BASES[j] + LOCKED] == 0.0]
    needed = gravity_torques(p, q)[free]

    def residual(delta):
        for k in range(n):
            x[P0 + 2 * k] = p[P_ATM] + mean + delta[k]
            x[P0 + 2 * k + 1] = p[P_ATM] + mean - delta[k]
        return static_torques(p, x)[free] - needed

    delta = np.zeros(n)
    if free:
        for _ in range(30):  # Gauss-Newton, minimum-norm steps (exact in one for linear laws)
            r = residual(delta)
            step = 1e-3 * gauge
            jac = np.empty((len(free), n))
            for k in range(n):
                probe = delta.copy()
                probe[k] += step
                jac[:, k] = (residual(probe) - r) / step
            change = np.linalg.lstsq(jac, -r, rcond=None)[0]
            delta = delta + change
            if np.max(np.abs(change)) < 1e-9 * gauge:
                break
        r = residual(delta)
        if np.max(np.abs(r)) > 1e-6 * max(1.0, float(np.max(np.abs(needed)))):
            raise ValueError(f"cannot start at rest at {shown}: the muscle pairs cannot hold "
                             f"the leg there (torque left over {np.abs(r).max():.3g} N m)")
    residual(delta)
    for k in range(n):
        if abs(delta[k]) > mean:
            raise ValueError(
                f"cannot start at rest at {shown}: pair {params.pairs[k].name!r} would need "
                f"{(mean + delta[k]) / 1e5:.3g} and {(mean - delta[k]) / 1e5:.3g} bar (gauge), "
                f"outside [0, {gauge / 1e5:.3g}] bar")
    for m in range(2 * n, N_MUSCLES):
        x[P0 + m] = p[P_ATM]
    return x


def joint_positions(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hip, knee, ankle and toe in the plane [m] at joint angles ``q`` (shape (..., 3)):
    shape (..., 4, 2), the hip at the origin, y up, the leg facing +x."""
    q = np.asarray(q, dtype=np.float64)
    phi = np.cumsum(q, axis=-1)
    phi[..., 2] += FOOT_OFFSET
    lengths = p[LENGTHS:LENGTHS + 3]
    steps = lengths * np.stack([np.sin(phi), -np.cos(phi)], axis=-1).swapaxes(-1, -2)
    points = np.zeros(q.shape[:-1] + (4, 2))
    points[..., 1:, :] = np.cumsum(steps.swapaxes(-1, -2), axis=-2)
    return points


def pose_points(p: np.ndarray, states: np.ndarray) -> np.ndarray:
    """Hip, knee, ankle and toe [m] in each state of ``states`` (shape (n, N_STATES)):
    shape (n, 4, 2), as :func:`joint_positions` (the plant protocol's optional stick-figure
    hook, which the page animates)."""
    return joint_positions(p, np.asarray(states)[:, Q:Q + 3])


#: What the page (``pamsim app``) offers of the leg, dotted below ``[plant]`` (``*``: each
#: pair): the body, the supply, each joint's switch to lock it and its viscous friction, each
#: pair's valve size and its muscles' rest lengths.
PAGE_FIELDS = ("body_mass_kg", "height_m", "pneumatics.supply_pressure_bar_abs",
               *(f"{j}.{name}" for j in JOINTS for name in ("locked", "viscous_Nms")),
               "pairs.*.valve.max_area_mm2", "pairs.*.a.muscle.rest_length_m",
               "pairs.*.b.muscle.rest_length_m")


def signal_labels(params: LegParams) -> dict:
    """Legend labels by signal name: the pairs' names for their muscles' pressures and
    forces (``p_0a``: ``hip a``) and their valves' commands (``hip``, or ``hip a`` and
    ``hip b`` on 3/3 valves), the joints' for their coordinates."""
    labels = {f"q_{j}": j for j in JOINTS}
    command = 0
    for k, pair in enumerate(params.pairs):
        for side in "ab":
            labels[f"p_{k}{side}"] = labels[f"force_{k}{side}"] = f"{pair.name} {side}"
        if pair.valve.layout == "3/3-pair":
            labels[f"command_{command}"] = f"{pair.name} a"
            labels[f"command_{command + 1}"] = f"{pair.name} b"
            command += 2
        else:
            labels[f"command_{command}"] = pair.name
            command += 1
    return labels


def drawing(shape=None):
    """The leg's frames for a Gymnasium environment's ``render_mode="rgb_array"``
    (:class:`pamsim.envs.render.LegDrawing`): the plant protocol's optional drawing hook."""
    from pamsim.envs.render import FRAME_SHAPE, LegDrawing

    return LegDrawing(FRAME_SHAPE if shape is None else shape)


def extra_figures(result) -> dict:
    """``{file name: figure}`` that ``pamsim run`` writes beside ``figure.png``: the leg's
    poses over its last stride, as a chronophotograph."""
    from pamsim.plots import plot_leg_poses

    return {"poses.png": plot_leg_poses(result)}


SPEC = PlantSpec(
    kind=KIND, module=__name__,
    states=signals(STATE_NAMES, STATE_UNITS),
    commands=signals(tuple(f"command_{k}" for k in range(N_INPUTS)), ("-",) * N_INPUTS),
    measurements=signals(STATE_NAMES[:N_MEASUREMENTS], STATE_UNITS[:N_MEASUREMENTS]),
    tracked=tuple(Tracked(f"q_{j}", Q + c, "deg", 180.0 / math.pi, (3 * c, 3 * c + 1, 3 * c + 2))
                  for c, j in enumerate(JOINTS)),
    outputs=signals(OUTPUT_NAMES, OUTPUT_UNITS),
    failures=FAILURES, layout=LAYOUT,
    description="a planar leg (hip, knee, ankle) driven by pairs of mono- and bi-articular "
                "muscles on 5/3 valves, or 3/3 valves per muscle")
TRACKED_STATES, TRACKED_SCALES = SPEC.tracked_states, SPEC.tracked_scales
N_REFERENCE = SPEC.n_reference_columns
