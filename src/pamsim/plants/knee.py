"""The paper's knee: two antagonistic muscles on a pulley, driven by one 5/3 valve or two 3/3 valves.

State (flat float64 vector, SI, names in :data:`STATE_NAMES`)::

    theta        joint angle [rad]
    omega        joint rate [rad/s]
    p_flexor     absolute pressure in muscle 1 (shortens as theta grows) [Pa]
    p_extensor   absolute pressure in muscle 2 [Pa]
    air_in_flexor, air_in_extensor
                 net air mass that has flowed into each muscle since t = 0 [kg]
                 (quadrature states: they close the mass balance and give air use)
    valve_opening
                 opening of the 5/3 spool (or of the flexor's 3/3 valve) behind a
                 first-order lag [-]; held at 0, and unused, for an ideal valve (no
                 ``bandwidth_hz``), whose opening is the command
    valve_opening_extensor
                 the same for the extensor's 3/3 valve; held at 0 with a 5/3 valve

Inputs: the valve command(s) ``u`` (a tuple of two floats, in [-1, 1], passed by
value so that the compiled code keeps them in registers): ``u[0]`` drives
the 5/3 valve (``u[1]`` unused), or ``u[0]`` and ``u[1]`` the flexor's and the
extensor's 3/3 valves. Parameters: the vector from :func:`pack`, whose layout
:data:`LAYOUT` is generated from the parameter sets' fields (see
:mod:`pamsim.plants.layout`): a block per muscle, then the joint, the air and the
valve, then the derived constants; the kernel reads nothing else.

The plant protocol (what every engine loop and the oracle call):
``rhs_into(t, x, u, p, dx)``, ``outputs_into(x, u, p, y)``,
``measure_into(x, p, y)`` (what a controller's sensors see: angle, rate and the
two pressures), ``check_state(x, p, margin)`` with :data:`FAILURES`, and
``constrain(x, p)`` after each step (nothing for the knee).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pamsim.laws.chamber import pressure_rate
from pamsim.laws.flow import flow_constants, orifice_mass_flow_from_constants
from pamsim.laws.geometry import (
    volume_coefficients,
    volume_from_coefficients,
    volume_rate_from_coefficients,
)
from pamsim.laws.iso6358 import iso6358_mass_flow
from pamsim.laws.joint import loaded_joint_acceleration, loaded_joint_torque
from pamsim.laws.muscle import braid_coefficients, dynamic_force_from_static, friction_force
from pamsim.laws.valve import dead_band_opening, three_way_openings, valve_areas
from pamsim.params import JointParams, KneeParams, PneumaticParams, ValveParams
from pamsim.plants import muscle as muscle_block
from pamsim.plants.inputs import two_commands as inputs_of  # noqa: F401  (bound by the loop)
from pamsim.plants.layout import Layout
from pamsim.plants.muscle import static_force as muscle_static_force
from pamsim.plants.muscle import tondu_lopez_static_force
from pamsim.plants.spec import PlantSpec, Tracked, signals

KIND = "knee"
STATE_NAMES = ("theta", "omega", "p_flexor", "p_extensor", "air_in_flexor", "air_in_extensor",
               "valve_opening", "valve_opening_extensor")
STATE_UNITS = ("rad", "rad/s", "Pa", "Pa", "kg", "kg", "-", "-")
THETA, OMEGA, P_FLEXOR, P_EXTENSOR, AIR_FLEXOR, AIR_EXTENSOR, VALVE, VALVE_2 = range(8)
N_STATES = 8
N_INPUTS = 2
MEASUREMENT_NAMES = ("theta", "omega", "p_flexor", "p_extensor")
MEASUREMENT_UNITS = ("rad", "rad/s", "Pa", "Pa")
N_MEASUREMENTS = 4
#: The tracked state (the angle), and the factor to its display unit in metrics (degrees).
TRACKED = THETA
TRACKED_SCALE = 180.0 / math.pi
TRACKED_UNIT = "deg"

OUTPUT_NAMES = ("eps_flexor", "eps_extensor", "force_flexor", "force_extensor",
                "mdot_flexor", "mdot_extensor", "volume_flexor", "volume_extensor")
OUTPUT_UNITS = ("-", "-", "N", "N", "kg/s", "kg/s", "m^3", "m^3")
N_OUTPUTS = 8

#: One muscle's block (:mod:`pamsim.plants.muscle`): its fields, then what the right-hand
#: side derives from them.
MUSCLE = muscle_block.MUSCLE
JOINT, PNEUMATICS, VALVE_BLOCK = (Layout.of(JointParams), Layout.of(PneumaticParams),
                                  Layout.of(ValveParams))
#: The knee's packed vector.
LAYOUT = Layout.compose(
    {"flexor": MUSCLE, "extensor": MUSCLE, "joint": JOINT, "pneumatics": PNEUMATICS,
     "valve": VALVE_BLOCK},
    derived=(("flow_gain", "s/m", "C sqrt(2 / (R T)) of the orifice law"),
             ("r_crit", "-", "critical pressure ratio of the orifice"),
             ("psi_choked", "-", "orifice flow function when choked"),
             ("psi_laminar", "-", "orifice flow function at the laminar ratio"),
             ("pressure_limit", "Pa", "highest supply pressure of the run: a muscle above it "
              "(with the margin) is a failure"),
             ("same_friction", "-", "1 if both muscles have the same rest length and friction "
              "(the extensor's friction is then minus the flexor's)"),
             ("tube_volume", "m^3", "air volume of the tube from the valve to each muscle")))
N_PARAMS = len(LAYOUT)

# Slots within a muscle block, and the blocks' first slots.
(REST_LENGTH, RADIUS, BRAID_ANGLE, CORRECTION_K, VISCOUS, COULOMB, RATE_WIDTH, REST_AREA, TL_A,
 TL_B, VOLUME_SCALE, COS2) = MUSCLE.get(
    "rest_length", "radius", "braid_angle", "correction_k", "viscous_friction_Ns",
    "coulomb_friction_N", "friction_rate_width_per_s", "rest_area", "tl_a", "tl_b",
    "volume_scale", "cos2")
FLEXOR, EXTENSOR = LAYOUT.offset("flexor"), LAYOUT.offset("extensor")
(PULLEY_RADIUS, SHANK_MASS, SHANK_LENGTH, INERTIA, PAYLOAD, EXTERNAL_TORQUE, GRAVITY,
 EPS0) = LAYOUT.get(
    "joint.pulley_radius", "joint.shank_mass_kg", "joint.shank_length_m", "joint.inertia",
    "joint.payload_kg", "joint.external_torque_Nm", "joint.gravity_m_s2",
    "joint.initial_contraction")
P_SUPPLY, P_ATM, TEMPERATURE, GAS_CONSTANT, GAMMA, POLYTROPIC, LAMINAR_RATIO = LAYOUT.get(
    "pneumatics.supply_pressure", "pneumatics.atmospheric_pressure", "pneumatics.temperature_K",
    "pneumatics.gas_constant_J_kgK", "pneumatics.heat_capacity_ratio",
    "pneumatics.polytropic_index", "pneumatics.laminar_ratio")
(MAX_AREA, DISCHARGE, FLOW_LAW, SONIC_CONDUCTANCE, CRITICAL_RATIO, SUBSONIC_EXPONENT,
 VALVE_TIME_CONSTANT, VALVE_LAYOUT, DEAD_BAND) = LAYOUT.get(
    "valve.max_area", "valve.discharge_coefficient", "valve.flow_law", "valve.sonic_conductance",
    "valve.critical_ratio", "valve.subsonic_exponent", "valve.time_constant", "valve.layout",
    "valve.dead_band")
FLOW_GAIN, R_CRIT, PSI_CHOKED, PSI_LAMINAR, PRESSURE_LIMIT, SAME_FRICTION, TUBE_VOLUME = (
    LAYOUT.get("flow_gain", "r_crit", "psi_choked", "psi_laminar", "pressure_limit",
               "same_friction", "tube_volume"))
TUBE_LENGTH, TUBE_BORE = LAYOUT.get("valve.tube_length_m", "valve.tube_bore")
ORIFICE_LAW, ISO6358_LAW = LAYOUT.choice("valve.flow_law", "orifice"), LAYOUT.choice(
    "valve.flow_law", "iso6358")
FIVE_THREE, THREE_THREE_PAIR = LAYOUT.choice("valve.layout", "5/3"), LAYOUT.choice(
    "valve.layout", "3/3-pair")
#: Flow laws by name, for kernels specialised to one of them.
FLOW_LAWS = {"orifice": ORIFICE_LAW, "iso6358": ISO6358_LAW}


def derive(p: np.ndarray) -> None:
    """Fill the derived slots of a packed vector from its independent ones (in place)."""
    for base in (FLEXOR, EXTENSOR):
        p[base + REST_AREA] = math.pi * p[base + RADIUS] ** 2
        p[base + TL_A], p[base + TL_B] = braid_coefficients(p[base + BRAID_ANGLE])
        p[base + VOLUME_SCALE], p[base + COS2] = volume_coefficients(p[base + RADIUS],
                                                                     p[base + BRAID_ANGLE])
    p[FLOW_GAIN] = p[DISCHARGE] * math.sqrt(2.0 / (p[GAS_CONSTANT] * p[TEMPERATURE]))
    p[R_CRIT], p[PSI_CHOKED], p[PSI_LAMINAR] = flow_constants(p[GAMMA], p[LAMINAR_RATIO])
    p[PRESSURE_LIMIT] = p[P_SUPPLY]
    p[SAME_FRICTION] = float(all(p[FLEXOR + k] == p[EXTENSOR + k]
                                 for k in (REST_LENGTH, VISCOUS, COULOMB, RATE_WIDTH)))
    p[TUBE_VOLUME] = math.pi * (0.5 * p[TUBE_BORE]) ** 2 * p[TUBE_LENGTH]


def pack(plant: KneeParams) -> np.ndarray:
    """Flatten a :class:`~pamsim.params.KneeParams` into the kernel's SI vector."""
    p = np.zeros(N_PARAMS)
    flexor, extensor = plant.muscles
    MUSCLE.fill(p, flexor, FLEXOR)
    MUSCLE.fill(p, extensor, EXTENSOR)
    JOINT.fill(p, plant.joint, LAYOUT.offset("joint"))
    PNEUMATICS.fill(p, plant.pneumatics, LAYOUT.offset("pneumatics"))
    VALVE_BLOCK.fill(p, plant.valve, LAYOUT.offset("valve"))
    derive(p)
    return p


def n_commands(p: np.ndarray) -> int:
    """How many valve commands the plant takes: 1 (5/3 valve) or 2 (3/3 pair)."""
    return 2 if p[VALVE_LAYOUT] == THREE_THREE_PAIR else 1


@njit(cache=True, error_model="numpy")
def path_openings(x, u, p):
    """Open fractions ``(supply->1, 1->exhaust, supply->2, 2->exhaust)`` of the valve paths."""
    lagged = p[VALVE_TIME_CONSTANT] > 0.0
    dead_band = p[DEAD_BAND]
    o1 = x[VALVE] if lagged else u[0]
    if dead_band > 0.0:
        o1 = dead_band_opening(o1, dead_band)
    if p[VALVE_LAYOUT] == FIVE_THREE:
        return valve_areas(o1, 1.0)
    o2 = x[VALVE_2] if lagged else u[1]
    if dead_band > 0.0:
        o2 = dead_band_opening(o2, dead_band)
    s1, e1 = three_way_openings(o1)
    s2, e2 = three_way_openings(o2)
    return s1, e1, s2, e2


@njit(cache=True, error_model="numpy")
def orifice_flows(x, u, p):
    """Net mass flows into the two muscles through orifice paths (paper Eqs. 4-5) [kg/s]."""
    s1, e1, s2, e2 = path_openings(x, u, p)
    area = p[MAX_AREA]
    args = (p[FLOW_GAIN], p[GAMMA], p[LAMINAR_RATIO], p[R_CRIT], p[PSI_CHOKED], p[PSI_LAMINAR])
    mdot1 = (orifice_mass_flow_from_constants(p[P_SUPPLY], x[P_FLEXOR], s1 * area, *args)
             + orifice_mass_flow_from_constants(p[P_ATM], x[P_FLEXOR], e1 * area, *args))
    mdot2 = (orifice_mass_flow_from_constants(p[P_SUPPLY], x[P_EXTENSOR], s2 * area, *args)
             + orifice_mass_flow_from_constants(p[P_ATM], x[P_EXTENSOR], e2 * area, *args))
    return mdot1, mdot2


@njit(cache=True, error_model="numpy")
def iso6358_flows(x, u, p):
    """Net mass flows into the two muscles through ISO 6358 paths [kg/s]."""
    s1, e1, s2, e2 = path_openings(x, u, p)
    c = p[SONIC_CONDUCTANCE]
    args = (p[CRITICAL_RATIO], p[LAMINAR_RATIO], p[TEMPERATURE], p[SUBSONIC_EXPONENT])
    mdot1 = (iso6358_mass_flow(p[P_SUPPLY], x[P_FLEXOR], s1 * c, *args)
             + iso6358_mass_flow(p[P_ATM], x[P_FLEXOR], e1 * c, *args))
    mdot2 = (iso6358_mass_flow(p[P_SUPPLY], x[P_EXTENSOR], s2 * c, *args)
             + iso6358_mass_flow(p[P_ATM], x[P_EXTENSOR], e2 * c, *args))
    return mdot1, mdot2


@njit(cache=True, error_model="numpy")
def muscle_flows(x, u, p):
    """Net mass flows into the two muscles by the valve's flow law [kg/s]."""
    if p[FLOW_LAW] == ISO6358_LAW:
        return iso6358_flows(x, u, p)
    return orifice_flows(x, u, p)


@njit(cache=True, error_model="numpy")
def contractions(theta, p):
    """Contraction ratios ``(eps1, eps2)`` of the flexor and the extensor at ``theta`` [-]."""
    travel = p[PULLEY_RADIUS] * theta
    l1, l2 = p[FLEXOR + REST_LENGTH], p[EXTENSOR + REST_LENGTH]
    d1 = travel / l1
    d2 = d1 if l2 == l1 else travel / l2
    return p[EPS0] + d1, p[EPS0] - d2


@njit(cache=True, error_model="numpy")
def kinematics(x, p):
    """``(eps1, eps2, rate1, rate2)``: both muscles' contractions [-] and their rates [1/s]
    at the state ``x`` (:func:`joint_kinematics` of its angle and rate)."""
    return joint_kinematics(x[THETA], x[OMEGA], p)


@njit(cache=True, error_model="numpy")
def joint_kinematics(theta, omega, p):
    """``(eps1, eps2, rate1, rate2)`` at joint angle ``theta`` [rad] and rate ``omega``
    [rad/s]: the pulley's geometry, which the model-based controllers invert too.

    With muscles of one rest length (the usual case) the extensor's values follow
    from the flexor's without a division.
    """
    eps1, eps2 = contractions(theta, p)
    travel_rate = p[PULLEY_RADIUS] * omega
    l1, l2 = p[FLEXOR + REST_LENGTH], p[EXTENSOR + REST_LENGTH]
    rate1 = travel_rate / l1
    rate2 = -rate1 if l2 == l1 else -travel_rate / l2
    return eps1, eps2, rate1, rate2


@njit(cache=True, error_model="numpy")
def muscle_torque_needed(theta, acceleration, p, payload):
    """The muscles' torque [N m] that gives the joint ``acceleration`` at ``theta`` with a
    point mass ``payload`` [kg] at the shank's end: the plant's equation of motion
    (:func:`pamsim.laws.joint.loaded_joint_torque`) solved for the torque."""
    return loaded_joint_torque(theta, acceleration, p[SHANK_MASS], p[SHANK_LENGTH],
                               p[INERTIA], p[GRAVITY], payload, p[EXTERNAL_TORQUE])


@njit(cache=True, error_model="numpy")
def static_force(p, base, p_gauge, eps):
    """Static force of the muscle whose block starts at ``base`` (paper Eq. 2, or the
    muscle's ``static_law``) [N]."""
    return muscle_static_force(p, base, p_gauge, eps)


@njit(cache=True, error_model="numpy")
def forces(x, p, eps1, eps2, rate1, rate2):
    """Tensile forces of the two muscles, static law minus friction (paper Eq. 3) [N]."""
    return forces_from_static(x, p, rate1, rate2,
                              static_force(p, FLEXOR, x[P_FLEXOR] - p[P_ATM], eps1),
                              static_force(p, EXTENSOR, x[P_EXTENSOR] - p[P_ATM], eps2))


@njit(cache=True, error_model="numpy", inline="always")
def tondu_lopez_forces(x, p, eps1, eps2, rate1, rate2):
    """:func:`forces` of two Tondu-Lopez muscles (the law known: no choice at each call) [N]."""
    return forces_from_static(
        x, p, rate1, rate2, tondu_lopez_static_force(p, FLEXOR, x[P_FLEXOR] - p[P_ATM], eps1),
        tondu_lopez_static_force(p, EXTENSOR, x[P_EXTENSOR] - p[P_ATM], eps2))


@njit(cache=True, error_model="numpy", inline="always")
def forces_from_static(x, p, rate1, rate2, static1, static2):
    """The muscles' tensile forces from their static forces: minus braid friction [N]."""
    friction1 = friction_force(rate1, p[FLEXOR + VISCOUS], p[FLEXOR + COULOMB],
                               p[FLEXOR + RATE_WIDTH])
    if p[SAME_FRICTION] != 0.0:
        friction2 = -friction1  # the extensor's rate is -rate1 and friction is odd in it
    else:
        friction2 = friction_force(rate2, p[EXTENSOR + VISCOUS], p[EXTENSOR + COULOMB],
                                   p[EXTENSOR + RATE_WIDTH])
    return dynamic_force_from_static(static1, friction1), dynamic_force_from_static(static2,
                                                                                     friction2)


@njit(cache=True, error_model="numpy")
def derivatives_into(x, u, p, mdot1, mdot2, dx):
    """Everything of the right-hand side but the valve flows, which are given [kg/s].

    The openings' rates are left at 0: the right-hand sides write them.
    """
    eps1, eps2, rate1, rate2 = kinematics(x, p)
    f1, f2 = forces(x, p, eps1, eps2, rate1, rate2)
    motion_into(x, p, eps1, eps2, rate1, rate2, f1, f2, mdot1, mdot2, dx)


@njit(cache=True, error_model="numpy", inline="always")
def tondu_lopez_derivatives_into(x, u, p, mdot1, mdot2, dx):
    """:func:`derivatives_into` of two Tondu-Lopez muscles."""
    eps1, eps2, rate1, rate2 = kinematics(x, p)
    f1, f2 = tondu_lopez_forces(x, p, eps1, eps2, rate1, rate2)
    motion_into(x, p, eps1, eps2, rate1, rate2, f1, f2, mdot1, mdot2, dx)


@njit(cache=True, error_model="numpy", inline="always")
def motion_into(x, p, eps1, eps2, rate1, rate2, f1, f2, mdot1, mdot2, dx):
    """The right-hand side from the muscles' kinematics, forces [N] and flows [kg/s].

    Every value is computed before ``dx`` is written, so that the compiler need not
    reload the parameters after each store (``dx`` could alias them).
    """
    l1, l2 = p[FLEXOR + REST_LENGTH], p[EXTENSOR + REST_LENGTH]
    gas = (p[GAS_CONSTANT], p[TEMPERATURE], p[POLYTROPIC])
    acceleration = loaded_joint_acceleration(x[THETA], f1, f2, p[PULLEY_RADIUS], p[SHANK_MASS],
                                             p[SHANK_LENGTH], p[INERTIA], p[GRAVITY],
                                             p[PAYLOAD], p[EXTERNAL_TORQUE])
    geo1 = (p[FLEXOR + VOLUME_SCALE], p[FLEXOR + COS2], l1)
    geo2 = (p[EXTENSOR + VOLUME_SCALE], p[EXTENSOR + COS2], l2)
    tube = p[TUBE_VOLUME]  # the tube's air, a dead volume beside each muscle's
    rate_p1 = pressure_rate(x[P_FLEXOR], volume_from_coefficients(eps1, *geo1) + tube,
                            volume_rate_from_coefficients(eps1, rate1, *geo1),
                            mdot1, *gas)
    rate_p2 = pressure_rate(x[P_EXTENSOR], volume_from_coefficients(eps2, *geo2) + tube,
                            volume_rate_from_coefficients(eps2, rate2, *geo2),
                            mdot2, *gas)
    omega = x[OMEGA]
    dx[THETA] = omega
    dx[OMEGA] = acceleration
    dx[P_FLEXOR] = rate_p1
    dx[P_EXTENSOR] = rate_p2
    dx[AIR_FLEXOR] = mdot1
    dx[AIR_EXTENSOR] = mdot2
    dx[VALVE] = 0.0  # the valve's lag, if any: the right-hand sides, after
    dx[VALVE_2] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def valve_lag_into(x, u, p, dx):
    """Rates of the lagged valve openings into ``dx`` (nothing for an ideal valve).

    Called last by each right-hand side and inlined there: inside
    :func:`derivatives_into`, or as a plain call, it slowed the ideal valve.
    """
    tau = p[VALVE_TIME_CONSTANT]
    if tau > 0.0:
        dx[VALVE] = (min(max(u[0], -1.0), 1.0) - x[VALVE]) / tau
        if p[VALVE_LAYOUT] == THREE_THREE_PAIR:
            dx[VALVE_2] = (min(max(u[1], -1.0), 1.0) - x[VALVE_2]) / tau


#: The laws :func:`rhs_into` and :func:`outputs_into` call, as written here: any flow law
#: and static law, chosen at each call. :data:`VARIANTS` names the ones each specialised
#: right-hand side binds instead.
flows, derivatives, muscle_forces = muscle_flows, derivatives_into, forces
#: The functions a step module and an outputs module compile with a variant's laws
#: bound (pamsim.engine.codegen.render_variant): written once, here.
SPECIALISED = ("rhs_into", "outputs_into")
#: The plant's variants by name (the kernels' keys): the laws :data:`SPECIALISED` call,
#: bound to the flow law and static laws of a run (Tondu-Lopez known in both muscles, or
#: any law, chosen at each call), so that a run compiles the laws it uses and no others.
VARIANTS = {
    "rhs_into_orifice": {"flows": "orifice_flows", "derivatives": "tondu_lopez_derivatives_into",
                         "muscle_forces": "tondu_lopez_forces"},
    "rhs_into_iso6358": {"flows": "iso6358_flows", "derivatives": "tondu_lopez_derivatives_into",
                         "muscle_forces": "tondu_lopez_forces"},
    "rhs_into_orifice_any_law": {"flows": "orifice_flows", "derivatives": "derivatives_into",
                                 "muscle_forces": "forces"},
    "rhs_into_iso6358_any_law": {"flows": "iso6358_flows", "derivatives": "derivatives_into",
                                 "muscle_forces": "forces"},
}


@njit(cache=True, error_model="numpy", inline="always")
def rhs_into(t, x, u, p, dx):
    """Right-hand side of the knee plant, written into ``dx`` (no allocation).

    Parameters
    ----------
    t : float
        Time [s] (the plant is autonomous; kept for the common signature).
    x : ndarray, shape (N_STATES,)
        State, see the module docstring.
    u : tuple of two floats
        Valve command(s) [-].
    p : ndarray, shape (N_PARAMS,)
        Packed parameters from :func:`pack`.
    dx : ndarray, shape (N_STATES,)
        Output: dx/dt.
    """
    mdot1, mdot2 = flows(x, u, p)
    derivatives(x, u, p, mdot1, mdot2, dx)
    valve_lag_into(x, u, p, dx)


#: The variant (:data:`VARIANTS`) that steps each flow law, by name (the kernels' key).
#: ``-any-law``: with a static law other than Tondu-Lopez in a muscle, chosen at each call.
RHS_BY_LAW = {"orifice": "rhs_into_orifice", "iso6358": "rhs_into_iso6358",
              "orifice-any-law": "rhs_into_orifice_any_law",
              "iso6358-any-law": "rhs_into_iso6358_any_law"}


def flow_law_name(p: np.ndarray) -> str:
    """The name of the packed vector's flow law (and ``-any-law`` unless both muscles are
    Tondu-Lopez), a key of :data:`RHS_BY_LAW`."""
    law = "iso6358" if p[FLOW_LAW] == ISO6358_LAW else "orifice"
    return law if muscle_block.tondu_lopez_only(p, (FLEXOR, EXTENSOR)) else law + "-any-law"


def commands_tuple(u) -> tuple[float, float]:
    """A command or a pair of commands as the plant's input ``(u0, u1)``."""
    flat = np.atleast_1d(np.asarray(u, dtype=np.float64))
    if flat.size not in (1, 2):
        raise ValueError(f"a knee takes one or two valve commands; got {flat.size}")
    return (float(flat[0]), float(flat[1]) if flat.size == 2 else 0.0)


def state_scale(p: np.ndarray) -> np.ndarray:
    """Typical magnitude of each state (rad, rad/s, Pa, Pa, kg, kg, -, -), for tolerances."""
    pressure = p[P_ATM]
    return np.array([1.0, 1.0, pressure, pressure, 1e-3, 1e-3, 1.0, 1.0])


def rhs(t: float, x: np.ndarray, u, p: np.ndarray) -> np.ndarray:
    """Right-hand side ``dx/dt = rhs(t, x, u, p)`` of the knee plant (allocating form).

    ``u`` is one command (a 5/3 valve) or two (a 3/3 pair).
    """
    dx = np.empty(N_STATES)
    rhs_into(t, np.asarray(x, dtype=np.float64), commands_tuple(u), p, dx)
    return dx


@njit(cache=True, error_model="numpy")
def outputs_into(x, u, p, y):
    """Named outputs (:data:`OUTPUT_NAMES`) of the plant at one state, written into ``y``."""
    eps1, eps2, rate1, rate2 = kinematics(x, p)
    f1, f2 = muscle_forces(x, p, eps1, eps2, rate1, rate2)
    mdot1, mdot2 = flows(x, u, p)
    y[0], y[1], y[2], y[3], y[4], y[5] = eps1, eps2, f1, f2, mdot1, mdot2
    y[6] = volume_from_coefficients(eps1, p[FLEXOR + VOLUME_SCALE], p[FLEXOR + COS2],
                                    p[FLEXOR + REST_LENGTH])
    y[7] = volume_from_coefficients(eps2, p[EXTENSOR + VOLUME_SCALE], p[EXTENSOR + COS2],
                                    p[EXTENSOR + REST_LENGTH])


def outputs_along(states, commands, p, rows=None):
    """:func:`outputs_into` for every row of a trajectory; returns shape (n, N_OUTPUTS).

    ``commands`` is (n,) for one valve or (n, 2); ``rows`` is the compiled loop over the
    rows to use (default :func:`outputs_rows`: any flow law and static law;
    ``pamsim.engine.dispatch.outputs_along`` gives the one of the run's variant).
    """
    commands = np.asarray(commands, dtype=np.float64)
    if commands.ndim == 1:
        commands = np.stack([commands, np.zeros_like(commands)], axis=1)
    return (outputs_rows if rows is None else rows)(
        np.ascontiguousarray(states, dtype=np.float64), np.ascontiguousarray(commands), p)


@njit(cache=True, error_model="numpy")
def outputs_rows(states, commands, p):
    n = states.shape[0]
    y = np.empty((n, N_OUTPUTS))
    for i in range(n):
        outputs_into(states[i], (commands[i, 0], commands[i, 1]), p, y[i])
    return y


@njit(cache=True, error_model="numpy", inline="always")
def measure_into(x, p, y):
    """What the sensors read (:data:`MEASUREMENT_NAMES`): angle, rate and both pressures."""
    y[0], y[1], y[2], y[3] = x[THETA], x[OMEGA], x[P_FLEXOR], x[P_EXTENSOR]


@njit(cache=True, error_model="numpy", inline="always")
def constrain(x, p):
    """Project a state onto the plant's constraints after a step (the knee has none)."""
    return


@njit(cache=True, error_model="numpy", inline="always")
def check_state(x, p, pressure_margin):
    """Validity of a state: 0 if valid, else a failure code (see :data:`FAILURES`).

    A slack muscle (contraction past eps_max) is valid; a stretched one (eps < 0),
    a pressure outside (0, supply (1 + margin)] or a non-finite value is not.
    """
    for i in range(N_STATES):
        if not math.isfinite(x[i]):
            return 1
    p_max = p[PRESSURE_LIMIT] * (1.0 + pressure_margin)
    if x[P_FLEXOR] <= 0.0 or x[P_FLEXOR] > p_max or x[P_EXTENSOR] <= 0.0 or x[P_EXTENSOR] > p_max:
        return 2
    eps1, eps2 = contractions(x[THETA], p)
    if eps1 < 0.0 or eps2 < 0.0:
        return 3
    return 0


FAILURES = {
    1: "a state became NaN or infinite",
    2: "a muscle pressure left the range (0, supply pressure x (1 + pressure_margin)]",
    3: "a muscle was stretched beyond its rest length (contraction < 0), where its force law "
       "does not hold",
}


#: What the knee's vectors hold (:class:`pamsim.plants.spec.PlantSpec`).
SPEC = PlantSpec(
    kind=KIND, module=__name__,
    states=signals(STATE_NAMES, STATE_UNITS),
    commands=signals(("command", "command_extensor"), ("-", "-"), (
        "the 5/3 valve's command, or the flexor's 3/3 valve's",
        "the extensor's 3/3 valve's command (unused with a 5/3 valve)")),
    measurements=signals(MEASUREMENT_NAMES, MEASUREMENT_UNITS),
    tracked=(Tracked("theta", THETA, TRACKED_UNIT, TRACKED_SCALE, (0, 1, 2)),),
    outputs=signals(OUTPUT_NAMES, OUTPUT_UNITS),
    failures=FAILURES, layout=LAYOUT,
    description="the paper's knee: two antagonistic muscles on a pulley")
#: What the loop reads of the spec: the tracked states, their display scales, the
#: reference's columns (value, rate, acceleration of each).
TRACKED_STATES, TRACKED_SCALES = SPEC.tracked_states, SPEC.tracked_scales
N_REFERENCE = SPEC.n_reference_columns


def static_law_of(p: np.ndarray):
    """The compiled static law to call from Python for the muscles of ``p``:
    ``static_force(p, base, p_gauge, eps)`` for any law, or the Tondu-Lopez law itself when
    both muscles hold it (the same arithmetic, and no other law compiled for it)."""
    if muscle_block.tondu_lopez_only(p, (FLEXOR, EXTENSOR)):
        return tondu_lopez_static_force
    return static_force


def static_force_gain(plant: KneeParams, theta: float,
                      p: np.ndarray | None = None) -> tuple[float, float]:
    """Static force per unit gauge pressure of each muscle at a joint angle [N/Pa].

    The static law is linear in pressure, so ``f_i = g_i p_i``; used to find the
    pressures that hold the joint at rest. ``p`` is the plant's packed vector, if
    the caller has it already.
    """
    p = pack(plant) if p is None else p
    eps1, eps2 = contractions(theta, p)
    law = static_law_of(p)
    return law(p, FLEXOR, 1.0, eps1), law(p, EXTENSOR, 1.0, eps2)


def linear_static_laws(p: np.ndarray) -> bool:
    """Whether both muscles' static laws are proportional to pressure (Tondu-Lopez, any k)."""
    return (muscle_block.linear_in_pressure(p, FLEXOR)
            and muscle_block.linear_in_pressure(p, EXTENSOR))


def balancing_pressure(p: np.ndarray, theta: float, load: float, total: float,
                       highest: float) -> float:
    """Flexor gauge pressure [Pa] with ``f1(p1) - f2(total - p1) = load`` at rest at ``theta``.

    The static force grows with pressure, so the balance is monotonic in p1; it is
    bracketed on the pressures that keep both in [0, ``highest``]. None when no
    pressure there balances the load.
    """
    from scipy.optimize import brentq

    eps1, eps2 = contractions(theta, p)
    law = static_law_of(p)

    def balance(p1):
        return law(p, FLEXOR, p1, eps1) - law(p, EXTENSOR, total - p1, eps2) - load

    low, high = max(0.0, total - highest), min(highest, total)
    if low > high or balance(low) > 0.0 or balance(high) < 0.0:
        return None
    return brentq(balance, low, high, xtol=1e-9, rtol=1e-14)
