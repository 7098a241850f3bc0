"""Joint stiffness by co-contraction: two 3/3 valves set the angle *and* the stiffness.

An antagonistic pair has two pressures for one angle: their difference sets the
torque, their level the stiffness. At the reference the controller solves, for
the gauge pressures ``p1``, ``p2`` of its model::

    torque:     g1 p1 - g2 p2 = (f1 - f2)_needed           (paper Eqs. 2, 3, 7)
    stiffness:  Rp^2 (|g1'| p1 / l1 + |g2'| p2 / l2) = K - K_gravity

where ``g_i(eps_i)`` is each muscle's static force per pascal, ``g_i'`` its slope
in the contraction (Tondu-Lopez: ``-2 pi r0^2 a k (1 - k eps)``), ``K`` the
commanded joint stiffness [N m/rad] and ``K_gravity = (m / 2 + m_p) g l cos r``
the stiffness gravity adds. Each valve then drives its muscle's pressure to its
set point through the chamber law inverted (a first-order pressure loop of the
stated bandwidth, with the flow that the reference's volume change needs fed
forward), so that at rest the joint behaves as a spring of stiffness ``K`` about
the reference: the muscles, not an angle loop, hold it there. The reachable
range of ``K`` is limited by the pressures in [0, supply] (:func:`reachable_stiffness`).

References
----------
.. [1] B. Tondu, S. Ippolito, J. Guiochet, A. Daidie, "A seven-degrees-of-freedom
   robot-arm driven by pneumatic artificial muscles for humanoid robots",
   Int. J. Robotics Research 24(4), 257-274, 2005 (stiffness by co-contraction).
.. [2] B. Vanderborght, B. Verrelst, R. Van Ham, D. Lefeber, "Controlling a bipedal
   walking robot actuated by pleated pneumatic artificial muscles", Robotica 24(4),
   401-410, 2006.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit

from pamsim.controllers.inverse import (
    force_difference,
    needed_flows,
    openings_for_flows,
    require_invertible,
    static_gain,
    static_gain_slope,
    write_commands,
)
from pamsim.params import Params, SampleRate, quantity
from pamsim.plants.knee import (
    EXTENSOR,
    FLEXOR,
    GRAVITY,
    P_ATM,
    P_SUPPLY,
    PAYLOAD,
    PULLEY_RADIUS,
    REST_LENGTH,
    SHANK_LENGTH,
    SHANK_MASS,
    THREE_THREE_PAIR,
    VALVE_LAYOUT,
    contractions,
)

KIND = "stiffness"
#: Written for the knee (it inverts its model), and writes both of its valve commands.
PLANTS, COMMANDS_WRITTEN = ("knee",), 2
TUNABLE = ("pressure_bandwidth_hz",)
STIFFNESS, PRESSURE_RATE, SAMPLE_PERIOD = range(3)


class StiffnessParams(Params, SampleRate):
    """Commanded joint stiffness and the pressure loops that realise it (3/3 pair only)."""

    kind: Literal["stiffness"] = quantity(KIND, "-", "Controller",
                                          "Tondu et al. 2005; Vanderborght et al. 2006")
    stiffness_Nm_per_rad: float = quantity(
        30.0, "N m/rad", "Joint stiffness to hold about the reference (muscles and gravity)",
        "user", gt=0.0, le=1.0e4)
    pressure_bandwidth_hz: float = quantity(
        15.0, "Hz", "Bandwidth of each muscle's pressure loop", "pamsim", gt=0.0, le=500.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "not in the paper: 1 kHz, as the PID", gt=0.0, le=1.0e5)


PARAMS = StiffnessParams


@njit(cache=True, error_model="numpy")
def unclipped_pressures(reference, model, stiffness):
    """Gauge pressures ``(p1, p2)`` [Pa] that solve the torque and stiffness balances."""
    rp = model[PULLEY_RADIUS]
    l1, l2 = model[FLEXOR + REST_LENGTH], model[EXTENSOR + REST_LENGTH]
    eps1, eps2 = contractions(reference[0], model)  # the plant's geometry
    g1, g2 = static_gain(model, FLEXOR, eps1), static_gain(model, EXTENSOR, eps2)
    c1 = rp * rp * abs(static_gain_slope(model, FLEXOR, eps1)) / l1
    c2 = rp * rp * abs(static_gain_slope(model, EXTENSOR, eps2)) / l2
    weight = (0.5 * model[SHANK_MASS] + model[PAYLOAD]) * model[GRAVITY] * model[SHANK_LENGTH]
    muscles = stiffness - weight * math.cos(reference[0])
    difference = force_difference(reference, model, model[PAYLOAD])
    det = g1 * c2 + g2 * c1
    if det <= 0.0:
        return 0.0, 0.0
    return (difference * c2 + g2 * muscles) / det, (g1 * muscles - c1 * difference) / det


@njit(cache=True, error_model="numpy")
def set_pressures(reference, model, stiffness):
    """Gauge pressures ``(p1, p2)`` [Pa] for the torque and the stiffness at ``reference``.

    Each is kept within [0, supply gauge]; where that clips, the stiffness (or the
    torque) asked for is out of reach.
    """
    p1, p2 = unclipped_pressures(reference, model, stiffness)
    p_max = model[P_SUPPLY] - model[P_ATM]
    return min(max(p1, 0.0), p_max), min(max(p2, 0.0), p_max)


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """Both pressures to their set points: the set points' rate and the volumes' change fed
    forward, the pressure error fed back."""
    ts = gains[SAMPLE_PERIOD]
    p1, p2 = set_pressures(reference, model, gains[STIFFNESS])
    ahead = (reference[0] + reference[1] * ts + 0.5 * reference[2] * ts * ts,
             reference[1] + reference[2] * ts, reference[2])
    a1, a2 = set_pressures(ahead, model, gains[STIFFNESS])
    p_atm = model[P_ATM]
    k = gains[PRESSURE_RATE]
    rate1 = (a1 - p1) / ts + k * (p1 + p_atm - measurement[2])
    rate2 = (a2 - p2) / ts + k * (p2 + p_atm - measurement[3])
    flows = needed_flows(reference, model, measurement[2], measurement[3], rate1, rate2)
    o1, o2 = openings_for_flows(flows, measurement, model)
    write_commands(o1, o2, model, -1.0, 1.0, command)


def pack(params: StiffnessParams, plant) -> np.ndarray:
    """``[K, pressure loop rate [1/s], Ts]``; the plant must have two 3/3 valves."""
    require_invertible(KIND, plant)
    if plant is not None and plant[VALVE_LAYOUT] != THREE_THREE_PAIR:
        raise ValueError("controller kind 'stiffness' needs plant.valve.layout = '3/3-pair' "
                         "(one valve per muscle sets the pressure sum); a 5/3 valve cannot")
    return np.array([params.stiffness_Nm_per_rad, 2.0 * math.pi * params.pressure_bandwidth_hz,
                     params.sample_period])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """Stateless (one unused entry)."""
    return np.zeros(1)


def reachable_stiffness(plant, angle: float = 0.0) -> tuple[float, float]:
    """Smallest and largest joint stiffness [N m/rad] at rest at ``angle`` [rad].

    The stiffness set points are linear in the pressures, so the range is found
    at its ends: the pressures that hold the joint with one muscle empty, and
    with one at supply pressure.
    """
    from pamsim.plants.knee import pack as pack_plant

    p = pack_plant(plant)
    reference = np.array([angle, 0.0, 0.0])
    low, high = 0.0, 1.0e4
    for _ in range(80):  # bisection on K: the largest with both pressures inside the range
        middle = 0.5 * (low + high)
        p1, p2 = unclipped_pressures(reference, p, middle)
        p_max = p[P_SUPPLY] - p[P_ATM]
        if p1 <= p_max and p2 <= p_max:
            low = middle
        else:
            high = middle
    largest = low
    low, high = 0.0, largest
    for _ in range(80):  # the smallest with both pressures >= 0
        middle = 0.5 * (low + high)
        p1, p2 = unclipped_pressures(reference, p, middle)
        if p1 >= 0.0 and p2 >= 0.0:
            high = middle
        else:
            low = middle
    return high, largest
