"""The knee's model inverted: the valve command that makes the joint follow a reference.

Shared by the model-based controllers (:mod:`pamsim.controllers.feedforward`,
:mod:`pamsim.controllers.sliding_mode`, :mod:`pamsim.controllers.adaptive`). From
the reference ``[r, r', r'']`` and the controller's model of the plant:

1. the torque the muscles must give: ``tau = I_tot r'' + (m/2 + m_p) g l sin r -
   tau_ext``, and the static-force difference that gives it once the braid
   friction at the reference's rate is added back (paper Eqs. 2, 3, 7);
2. the pressures that give that difference at the reference's contractions with
   the pressure sum held (the static law is linear in pressure,
   ``f_i = g_i(eps_i) p_i``), and their rates, by differencing successive samples;
3. the mass flow each muscle needs for that pressure rate while its volume
   changes with the reference (paper Eq. 6, ``m' = (V P' / n + P V') / (R T)``);
4. the valve opening that passes that flow at the measured pressures (the
   model's own flow law at full opening, scaled: the flow is proportional to the
   opening) and, through the dead band, the command (:func:`write_commands`).

This is the feedforward of the pneumatic-muscle literature (e.g. Tondu & Lopez
2000, Sec. "control"; Caldwell et al. 1995), written for pamsim's plant. The geometry, the
equation of motion, the static law, the friction, the volumes and the flow law are the
plant's own functions (:mod:`pamsim.plants.knee`, :mod:`pamsim.plants.muscle`), called on
the controller's model, so that the model cannot drift from the plant it describes.
"""
import math

import numpy as np
from numba import njit

from pamsim.plants.knee import (
    CORRECTION_K,
    DEAD_BAND,
    EXTENSOR,
    FLEXOR,
    GAS_CONSTANT,
    P_ATM,
    P_EXTENSOR,
    P_FLEXOR,
    POLYTROPIC,
    PULLEY_RADIUS,
    REST_AREA,
    TEMPERATURE,
    THREE_THREE_PAIR,
    TL_A,
    TL_B,
    TUBE_VOLUME,
    VALVE,
    VALVE_2,
    VALVE_LAYOUT,
    joint_kinematics,
    muscle_flows,
    muscle_torque_needed,
)
from pamsim.plants.muscle import (
    MUSCLE,
    STATIC_LAW,
    TONDU_LOPEZ,
    friction,
    muscle_volume,
    muscle_volume_rate,
    tondu_lopez_static_force,
)


def model_problem(kind: str, model) -> str | None:
    """Why the controller kind ``kind`` cannot invert its model ``model`` (a packed knee),
    or None when it can.

    The inversion below is written for the Tondu-Lopez law (paper Eq. 2), the force
    proportional to the gauge pressure, ``f = pi r0^2 p [a (1 - k eps)^2 - b]``; with
    another static law in the model its feedforward would assume a force the muscles
    do not give, so such a model is refused rather than inverted wrongly.
    """
    if model is None:
        return None
    slot = MUSCLE.slots[STATIC_LAW]
    for base, muscle in ((FLEXOR, "flexor"), (EXTENSOR, "extensor")):
        law = model[base + STATIC_LAW]
        if law != TONDU_LOPEZ:
            name = slot.choices[int(law)]
            return (f"controller kind {kind!r} inverts the Tondu-Lopez static law (paper "
                    f"Eq. 2), but its model's {muscle} muscle has static_law = {name!r}: set "
                    f"plant.muscle.static_law = 'tondu-lopez' (or [model] for the controller's "
                    f"model), or choose a controller without a force model (pid, "
                    f"pid-velocity-ff)")
    return None


def require_invertible(kind: str, model) -> None:
    """:func:`model_problem` as a ValueError (what ``pack`` of a model-based kind raises)."""
    problem = model_problem(kind, model)
    if problem is not None:
        raise ValueError(problem)


@njit(cache=True, error_model="numpy")
def required_torque(reference, model, payload):
    """Torque the muscles must give to follow ``reference`` [N m] (paper Eq. 7 inverted:
    :func:`pamsim.plants.knee.muscle_torque_needed`)."""
    return muscle_torque_needed(reference[0], reference[2], model, payload)


@njit(cache=True, error_model="numpy")
def static_gain(model, base, eps):
    """Static force per gauge pascal of one muscle at contraction ``eps`` [N/Pa]: the
    plant's Tondu-Lopez law at 1 Pa (it is linear in pressure)."""
    return tondu_lopez_static_force(model, base, 1.0, eps)


@njit(cache=True, error_model="numpy")
def desired_pressures(reference, model, torque, pressure_sum):
    """Gauge pressures ``(p1, p2)`` [Pa] that give ``torque`` at the reference.

    The static forces must differ by ``torque / Rp`` plus the braid friction at the
    reference's rate (it opposes the motion in both muscles), with ``p1 + p2``
    held at ``pressure_sum``; each is kept within [0, pressure_sum].
    """
    rp = model[PULLEY_RADIUS]
    eps1, eps2, rate1, rate2 = joint_kinematics(reference[0], reference[1], model)
    friction1, friction2 = friction(model, FLEXOR, rate1), friction(model, EXTENSOR, rate2)
    difference = torque / rp + friction1 - friction2  # f1 - f2 of the static laws
    g1, g2 = static_gain(model, FLEXOR, eps1), static_gain(model, EXTENSOR, eps2)
    if g1 + g2 <= 0.0:
        return 0.5 * pressure_sum, 0.5 * pressure_sum
    p1 = (difference + g2 * pressure_sum) / (g1 + g2)
    p1 = min(max(p1, 0.0), pressure_sum)
    return p1, pressure_sum - p1


@njit(cache=True, error_model="numpy")
def needed_flows(reference, model, p1_abs, p2_abs, rate_p1, rate_p2):
    """Mass flows [kg/s] into each muscle for the pressure rates ``rate_p*`` [Pa/s] while
    the volumes follow the reference (paper Eq. 6 solved for the flow)."""
    eps1, eps2, eps_rate1, eps_rate2 = joint_kinematics(reference[0], reference[1], model)
    rt = model[GAS_CONSTANT] * model[TEMPERATURE]
    n = model[POLYTROPIC]
    flows = np.empty(2)
    for k in range(2):
        base = FLEXOR if k == 0 else EXTENSOR
        eps, eps_rate = (eps1, eps_rate1) if k == 0 else (eps2, eps_rate2)
        volume = muscle_volume(model, base, eps) + model[TUBE_VOLUME]  # with the tube's
        volume_rate = muscle_volume_rate(model, base, eps, eps_rate)
        pressure, rate = (p1_abs, rate_p1) if k == 0 else (p2_abs, rate_p2)
        flows[k] = (volume * rate / n + pressure * volume_rate) / rt
    return flows


@njit(cache=True, error_model="numpy")
def through_dead_band(opening, dead_band):
    """The command that gives ``opening`` through the valve's dead band (its inverse) [-]."""
    if opening == 0.0 or dead_band <= 0.0:
        return min(max(opening, -1.0), 1.0)
    magnitude = min(abs(opening), 1.0)
    return math.copysign(dead_band + (1.0 - dead_band) * magnitude, opening)


@njit(cache=True, error_model="numpy")
def openings_for_flows(flows, measurement, model):
    """Openings ``(o1, o2)`` of each muscle's supply (> 0) or exhaust (< 0) path that pass
    ``flows`` [kg/s] at the measured pressures, each in [-1, 1].

    The flow is proportional to the opening in both of pamsim's flow laws, so the
    opening is the needed flow over the flow at full opening in that direction.
    """
    x = np.zeros(8)
    x[P_FLEXOR], x[P_EXTENSOR] = measurement[2], measurement[3]
    x[VALVE], x[VALVE_2] = 1.0, -1.0
    fill1, vent2 = muscle_flows(x, (1.0, -1.0), model)
    x[VALVE], x[VALVE_2] = -1.0, 1.0
    vent1, fill2 = muscle_flows(x, (-1.0, 1.0), model)
    o1 = _opening(flows[0], fill1, vent1)
    o2 = _opening(flows[1], fill2, vent2)
    return o1, o2


@njit(cache=True, error_model="numpy")
def _opening(flow, into, out):
    if flow >= 0.0:
        wish = flow / into if into > 0.0 else 1.0
    else:
        wish = -flow / out if out < 0.0 else -1.0
    return min(max(wish, -1.0), 1.0)


@njit(cache=True, error_model="numpy")
def feedforward(reference, measurement, model, payload, pressure_sum, sample_period):
    """The model's feedforward: ``(o1, o2, p1_desired, p2_desired)``.

    ``o1``, ``o2`` are the openings each muscle's path needs (+ fill, - vent) [-];
    ``p*_desired`` the gauge pressures that hold the reference [Pa]. ``payload`` is
    the payload the controller assumes [kg] (an adaptive controller's estimate);
    ``pressure_sum`` the sum of gauge pressures to hold [Pa].
    """
    ts = sample_period
    torque = required_torque(reference, model, payload)
    p1, p2 = desired_pressures(reference, model, torque, pressure_sum)
    ahead = (reference[0] + reference[1] * ts + 0.5 * reference[2] * ts * ts,
             reference[1] + reference[2] * ts, reference[2])
    p1_ahead, p2_ahead = desired_pressures(ahead, model, required_torque(ahead, model, payload),
                                           pressure_sum)
    flows = needed_flows(reference, model, measurement[2], measurement[3],
                         (p1_ahead - p1) / ts, (p2_ahead - p2) / ts)
    o1, o2 = openings_for_flows(flows, measurement, model)
    return o1, o2, p1, p2


@njit(cache=True, error_model="numpy")
def write_commands(opening_1, opening_2, model, low, high, command):
    """Command(s) for the model's valve layout from the two muscles' wished openings.

    A 3/3 pair takes each opening through the dead band; a 5/3 valve (``u > 0``
    fills the flexor and vents the extensor) takes their mean ``(o1 - o2) / 2``,
    mirrored into ``command[1]``. Limited to ``[low, high]``.
    """
    dead_band = model[DEAD_BAND]
    if model[VALVE_LAYOUT] == THREE_THREE_PAIR:
        command[0] = min(max(through_dead_band(opening_1, dead_band), low), high)
        command[1] = min(max(through_dead_band(opening_2, dead_band), low), high)
    else:
        u = min(max(through_dead_band(0.5 * (opening_1 - opening_2), dead_band), low), high)
        command[0] = u
        command[1] = -u


@njit(cache=True, error_model="numpy")
def measured_pressure_sum(measurement, model):
    """Measured sum of the two gauge pressures [Pa]."""
    return measurement[2] + measurement[3] - 2.0 * model[P_ATM]


@njit(cache=True, error_model="numpy")
def static_gain_slope(model, base, eps):
    """d(gain)/d(eps) of one muscle [N/Pa]: ``-2 pi r0^2 a k (1 - k eps)`` while it pulls."""
    k = model[base + CORRECTION_K]
    shortening = 1.0 - k * eps
    if shortening <= 0.0 or model[base + TL_A] * shortening * shortening <= model[base + TL_B]:
        return 0.0
    return -2.0 * model[base + REST_AREA] * model[base + TL_A] * k * shortening


@njit(cache=True, error_model="numpy")
def force_difference(reference, model, payload):
    """Static-force difference ``f1 - f2`` [N] the reference needs (friction added back)."""
    torque = required_torque(reference, model, payload)
    _, _, rate1, rate2 = joint_kinematics(reference[0], reference[1], model)
    friction1, friction2 = friction(model, FLEXOR, rate1), friction(model, EXTENSOR, rate2)
    return torque / model[PULLEY_RADIUS] + friction1 - friction2


@njit(cache=True, error_model="numpy")
def five_three_command(reference, measurement, model, payload, sample_period, force_rate):
    """The 5/3 valve's command that makes ``f1 - f2`` follow what the reference needs.

    One command sets one quantity: with ``u > 0`` filling the flexor and venting the
    extensor, the rate of the static-force difference
    ``F = g1(eps1) p1 - g2(eps2) p2`` is affine in ``u`` on each side of 0 (the
    chamber law, paper Eq. 6, with the flows of the model's valve at the measured
    pressures, proportional to the opening). The command is the one whose rate is
    the needed rate (from the reference one sample ahead) plus ``force_rate`` [1/s]
    times the force error, at the reference's contractions and volumes.
    """
    ts = sample_period
    ahead = (reference[0] + reference[1] * ts + 0.5 * reference[2] * ts * ts,
             reference[1] + reference[2] * ts, reference[2])
    wanted = force_difference(reference, model, payload)
    wanted_rate = (force_difference(ahead, model, payload) - wanted) / ts
    eps1, eps2, eps_rate1, eps_rate2 = joint_kinematics(reference[0], reference[1], model)
    rt = model[GAS_CONSTANT] * model[TEMPERATURE]
    n = model[POLYTROPIC]
    p_atm = model[P_ATM]
    x = np.zeros(8)
    x[P_FLEXOR], x[P_EXTENSOR] = measurement[2], measurement[3]
    x[VALVE], x[VALVE_2] = 1.0, -1.0
    fill1, vent2 = muscle_flows(x, (1.0, -1.0), model)
    x[VALVE], x[VALVE_2] = -1.0, 1.0
    vent1, fill2 = muscle_flows(x, (-1.0, 1.0), model)
    force, drift, per_fill, per_vent = 0.0, 0.0, 0.0, 0.0
    for k in range(2):
        base = FLEXOR if k == 0 else EXTENSOR
        sign = 1.0 if k == 0 else -1.0
        eps, eps_rate = (eps1, eps_rate1) if k == 0 else (eps2, eps_rate2)
        volume = muscle_volume(model, base, eps) + model[TUBE_VOLUME]  # with the tube's
        volume_rate = muscle_volume_rate(model, base, eps, eps_rate)
        pressure = measurement[2 + k]
        gain = static_gain(model, base, eps)
        stiffness = n / volume * gain  # d(force)/d(mass flow) / (R T)
        force += sign * gain * (pressure - p_atm)
        drift += sign * (-stiffness * pressure * volume_rate
                         + static_gain_slope(model, base, eps) * eps_rate * (pressure - p_atm))
        flow_fill = fill1 if k == 0 else vent2   # u = +1: flexor fills, extensor vents
        flow_vent = vent1 if k == 0 else fill2   # u = -1
        per_fill += sign * stiffness * rt * flow_fill
        per_vent += sign * stiffness * rt * flow_vent
    need = wanted_rate + force_rate * (wanted - force) - drift
    if need >= 0.0:
        u = need / per_fill if per_fill > 0.0 else 1.0
    else:
        u = -need / per_vent if per_vent < 0.0 else -1.0
    return min(max(u, -1.0), 1.0)
