"""Joint stiffness by co-contraction on the leg: the model-based controller, and each 3/3
pair's pressure level set so that its joint holds a commanded stiffness.

Steps 1-3 of :mod:`pamsim.controllers.leg_feedforward` give each pair's pressure
difference ``delta_k* = (p_a - p_b) / 2`` and its command ``u_k``. A pair on one 3/3 valve
per muscle (``valve.layout = "3/3-pair"``) has a second freedom, its level ``pbar_k =
(p_a + p_b) / 2`` (co-contraction), which sets the stiffness the muscles give the joint,
the static forces differentiated along the angle at constant pressures:

    ``K_j = sum_m r_mj^2 |dF_m/d eps| / l_m = sum_m w_mj p_m``

(``w = r^2 |dg/d eps| / l`` with ``g = F / p`` the static law's force per pascal: exact for
the Tondu-Lopez and Chou-Hannaford laws, which are linear in the pressure; a first-order
figure at the measured pressure for the others). For each free joint j with a stiffness
``K_j*`` the pairs that span only j make up what the other pairs give it (at their
measured pressures): with ``p_a = pbar + delta``, ``p_b = pbar - delta``,

    ``pbar_k* = ((K_j* - K_others) / n_j - delta_k (w_a - w_b)) / (w_a + w_b)``

shared by the ``n_j`` such pairs, kept in ``[|delta|, p_s - |delta|]`` (both pressures
between atmosphere and supply, ``p_s`` the supply's gauge pressure). A two-joint 3/3 pair
holds its level at half the supply's gauge pressure. Each 3/3 pair's valves then get
``u_k + s_k`` and ``-u_k + s_k`` with ``s_k = k_level (pbar_k* - pbar_k) / p_s``; a 5/3
pair gets ``u_k`` (its level floats). The stiffness is the muscles' alone, at constant
pressure: gravity and the air's compression between samples add their own.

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

from typing import Literal

import numpy as np
from numba import njit

from pamsim.controllers import joint_pid, leg_feedforward
from pamsim.controllers.leg_feedforward import LegFeedforwardParams
from pamsim.controllers.pid import N_CONTROLLER_STATES, N_GAINS, SAMPLE_PERIOD, pid_update
from pamsim.params import quantity
from pamsim.plants import leg
from pamsim.plants import muscle as muscle_block

KIND = "leg-stiffness"
PLANTS, COMMANDS_WRITTEN = ("leg",), 8
TUNABLE = ("pressure_gain", "level_gain") + joint_pid.TUNABLE
N_JOINTS, N_PAIRS = 3, 4
ALLOCATION, PID_GAINS, VELOCITY = joint_pid.ALLOCATION, joint_pid.PID_GAINS, joint_pid.VELOCITY
PRESSURE_GAIN, REGULARISATION = leg_feedforward.PRESSURE_GAIN, leg_feedforward.REGULARISATION
LEVEL_GAIN = leg_feedforward.N_PACKED
STIFFNESS = LEVEL_GAIN + 1
N_PACKED = STIFFNESS + N_JOINTS
#: Contraction step of the static laws' slopes (central differences) [-].
EPS_STEP = 1.0e-4
STIFFNESS_SOURCE = "chosen in the scenario: the joint's stiffness about the reference"


class LegStiffnessParams(LegFeedforwardParams):
    """The model-based controller with a commanded stiffness per joint (3/3 pairs)."""

    kind: Literal["leg-stiffness"] = quantity(
        "leg-stiffness", "-", "Controller", "Tondu et al. 2005; Vanderborght et al. 2006")
    hip_stiffness_Nm_per_rad: float = quantity(
        60.0, "N m/rad", "The muscles' stiffness at the hip", STIFFNESS_SOURCE, ge=0.0,
        le=1.0e4)
    knee_stiffness_Nm_per_rad: float = quantity(
        40.0, "N m/rad", "The muscles' stiffness at the knee", STIFFNESS_SOURCE, ge=0.0,
        le=1.0e4)
    ankle_stiffness_Nm_per_rad: float = quantity(
        20.0, "N m/rad", "The muscles' stiffness at the ankle", STIFFNESS_SOURCE, ge=0.0,
        le=1.0e4)
    level_gain: float = quantity(
        5.0, "-", "Valve command per supply gauge pressure of pressure-level error",
        "not from a source: chosen by hand on the default leg on 3/3 valves", ge=0.0,
        le=1.0e3)

    @property
    def stiffness(self) -> tuple[float, float, float]:
        """Hip, knee, ankle stiffness [N m/rad]."""
        return (self.hip_stiffness_Nm_per_rad, self.knee_stiffness_Nm_per_rad,
                self.ankle_stiffness_Nm_per_rad)


PARAMS = LegStiffnessParams


def pack(params: LegStiffnessParams, plant) -> np.ndarray:
    """The model-based controller's gains, then the level gain and the stiffnesses."""
    if plant is not None and not any(plant[leg.VALVE_BASES[k] + leg.THREE_THREE]
                                     for k in range(int(plant[leg.N_PAIRS]))):
        raise ValueError("controller kind 'leg-stiffness' sets the pressure level of pairs "
                         "on one 3/3 valve per muscle, and this leg has none: set "
                         "valve.layout = '3/3-pair' on a pair (a 5/3 valve fixes the level)")
    gains = np.zeros(N_PACKED)
    gains[:leg_feedforward.N_PACKED] = leg_feedforward.pack(params, plant)
    gains[LEVEL_GAIN] = params.level_gain
    gains[STIFFNESS:N_PACKED] = params.stiffness
    return gains


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """The joint PIDs' state at rest."""
    return joint_pid.initial_state(params, reference, measurement, plant)


@njit(cache=True, error_model="numpy")
def stiffness_weight(model, m, j, q, gauge):
    """``w_mj = r^2 |dg/d eps| / l`` of muscle slot ``m`` at joint ``j`` [N m/(rad Pa)]:
    its stiffness at the joint per pascal, at angles ``q`` (the law's slope at ``gauge``,
    or at 1 bar for a muscle near atmosphere)."""
    base = leg.MUSCLE_BASES[m]
    eps, _ = leg.muscle_kinematics(model, m, q, np.zeros(N_JOINTS))
    at = gauge if gauge > 1.0e3 else 1.0e5
    slope = (muscle_block.static_force(model, base, at, eps + EPS_STEP)
             - muscle_block.static_force(model, base, at, eps - EPS_STEP)) / (2.0 * EPS_STEP)
    arm = leg.muscle_arm(model, m, j, q[j])
    return arm * arm * abs(slope) / (at * model[base + leg.REST_LENGTH])


@njit(cache=True, error_model="numpy")
def joint_stiffness(model, q, gauges, j):
    """The muscles' stiffness at joint ``j`` [N m/rad] at angles ``q`` and gauge pressures
    ``gauges`` (every muscle slot), ``sum_m w_mj p_m``."""
    total = 0.0
    for m in range(2 * int(model[leg.N_PAIRS])):
        if model[leg.ATTACH_BASES[m] + leg.ARM_HIP + j] != 0.0:
            total += stiffness_weight(model, m, j, q, gauges[m]) * gauges[m]
    return total


@njit(cache=True, error_model="numpy")
def spanned_joint(model, k):
    """The joint pair ``k`` alone spans (its first muscle's), or -1 for a two-joint pair."""
    found = -1
    for j in range(N_JOINTS):
        if model[leg.ATTACH_BASES[2 * k] + leg.ARM_HIP + j] != 0.0:
            if found >= 0:
                return -1
            found = j
    return found


@njit(cache=True, error_model="numpy")
def levels(measurement, model, stiffness, target_delta, level):
    """Each pair's pressure level ``pbar*`` [Pa] (the module docstring) into ``level``."""
    n = int(model[leg.N_PAIRS])
    q = measurement[:N_JOINTS].copy()
    gauges = np.empty(2 * N_PAIRS)
    for m in range(2 * N_PAIRS):
        gauges[m] = measurement[6 + m] - model[leg.P_ATM] if m < 2 * n else 0.0
    p_max = model[leg.P_SUPPLY] - model[leg.P_ATM]
    owners = np.full(N_PAIRS, -1)
    count = np.zeros(N_JOINTS)
    for k in range(n):
        if model[leg.VALVE_BASES[k] + leg.THREE_THREE] != 0.0:
            owners[k] = spanned_joint(model, k)
            if owners[k] >= 0:
                count[owners[k]] += 1.0
    for k in range(N_PAIRS):
        level[k] = 0.5 * p_max
        j = owners[k]
        if k >= n or j < 0 or model[leg.JOINT_BASES[j] + leg.LOCKED] != 0.0:
            continue
        a, b = 2 * k, 2 * k + 1
        w_a = stiffness_weight(model, a, j, q, gauges[a])
        w_b = stiffness_weight(model, b, j, q, gauges[b])
        own = w_a * gauges[a] + w_b * gauges[b]
        others = joint_stiffness(model, q, gauges, j) - own
        share = (stiffness[j] - others) / count[j]
        delta = target_delta[k]
        wanted = (share - delta * (w_a - w_b)) / (w_a + w_b) if w_a + w_b > 0.0 else 0.5 * p_max
        low, high = abs(delta), p_max - abs(delta)
        level[k] = min(max(wanted, low), high) if low <= high else 0.5 * p_max


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """One control instant: the model-based controller's commands, each 3/3 pair's level."""
    target = np.empty(N_PAIRS)
    leg_feedforward.pressure_differences(reference, measurement, model,
                                         gains[REGULARISATION], target)
    level = np.empty(N_PAIRS)
    levels(measurement, model, gains[STIFFNESS:STIFFNESS + N_JOINTS], target, level)
    v = np.zeros(N_JOINTS)
    for j in range(N_JOINTS):
        s = state[j * N_CONTROLLER_STATES:(j + 1) * N_CONTROLLER_STATES]
        g = gains[PID_GAINS + j * N_GAINS:PID_GAINS + (j + 1) * N_GAINS]
        v[j] = (pid_update(reference[3 * j], measurement[j], s, g, g[SAMPLE_PERIOD])
                + gains[VELOCITY + j] * reference[3 * j + 1])
    scale = model[leg.P_SUPPLY] - model[leg.P_ATM]
    for k in range(int(model[leg.N_PAIRS])):
        pa, pb = measurement[6 + 2 * k], measurement[6 + 2 * k + 1]
        u = gains[PRESSURE_GAIN] * (target[k] - 0.5 * (pa - pb)) / scale
        row = ALLOCATION + k * N_JOINTS
        u += gains[row] * v[0] + gains[row + 1] * v[1] + gains[row + 2] * v[2]
        slot = int(model[leg.VALVE_BASES[k] + leg.COMMAND_OFFSET])
        if model[leg.VALVE_BASES[k] + leg.THREE_THREE] != 0.0:
            measured_level = 0.5 * (pa + pb) - model[leg.P_ATM]
            s = gains[LEVEL_GAIN] * (level[k] - measured_level) / scale
            command[slot] = min(max(u + s, -1.0), 1.0)
            command[slot + 1] = min(max(-u + s, -1.0), 1.0)
        else:
            command[slot] = min(max(u, -1.0), 1.0)


__all__ = ["KIND", "LegStiffnessParams", "PARAMS", "joint_stiffness", "pack", "update"]
