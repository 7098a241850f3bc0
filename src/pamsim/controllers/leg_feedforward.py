"""The leg's model-based controller: inverse dynamics, each pair's static law, feedback.

At each control instant, with the reference's angles, rates and accelerations
``(q_r, q_r', q_r'')`` and the measured angles and pressures:

1. **Torques**: the muscles' torques that give the chain ``q_r''`` at ``(q_r, q_r')``,
   ``tau_r = M(q_r) q_r'' + h(q_r, q_r') - tau_joints(q_r, q_r')``: the plant's own inverse
   dynamics (:func:`pamsim.plants.leg.muscle_torques_needed_into`).
2. **Pressures**: each pair k changes its pressure difference ``delta_k = (p_a - p_b) / 2``
   (a 5/3 valve fills one muscle as it vents the other); about the measured pressures and
   angles, the pairs' torques change by ``A (delta - delta_measured)`` with
   ``A_jk = r_aj g_a - r_bj g_b`` (``g = dF/dp`` of each muscle's static law, its moment
   arms ``r``). The difference that gives ``tau_r`` is the least-squares solution of
   smallest norm (``A^T (A A^T + lambda I)^-1``, ``lambda`` a small regularisation): the
   stated allocation rule for the bi-articular pair. Locked joints ask for nothing.
3. **Commands**: ``u_k = sat( k_p (delta_k* - delta_k) / p_s + sum_j W_kj v_j )``: a
   proportional pressure loop (``p_s`` the supply's gauge pressure) plus the joint PID's
   feedback ``v_j`` allocated as :mod:`pamsim.controllers.joint_pid` allocates it.

Every law is the plant's (its kinematics, static laws, friction and chain), read from the
controller's model of the plant, so a change of geometry cannot make the model drift.

References
----------
.. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall, 1991, sec. 9.1
   (computed torque).
.. [2] B. Tondu, P. Lopez, "Modeling and control of McKibben artificial muscle robot
   actuators", IEEE Control Systems Magazine 20(2), 2000 (the static law inverted).
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from pamsim.controllers import joint_pid
from pamsim.controllers.joint_pid import JointGains
from pamsim.controllers.pid import N_CONTROLLER_STATES, N_GAINS, SAMPLE_PERIOD, pid_update
from pamsim.params import Params, SampleRate, quantity, tables_start_from_defaults
from pamsim.plants import leg
from pamsim.plants import muscle as muscle_block

KIND = "leg-feedforward"
PLANTS, COMMANDS_WRITTEN = ("leg",), 8
TUNABLE = ("pressure_gain",) + joint_pid.TUNABLE
SOURCE = ("not from a source: chosen by hand on the default leg and the shipped gait "
          "(pamsim tune searches them)")
N_JOINTS, N_PAIRS = 3, 4
ALLOCATION, PID_GAINS, VELOCITY = joint_pid.ALLOCATION, joint_pid.PID_GAINS, joint_pid.VELOCITY
PRESSURE_GAIN = joint_pid.N_PACKED
REGULARISATION = PRESSURE_GAIN + 1
N_PACKED = REGULARISATION + 1


class LegFeedforwardParams(Params, SampleRate):
    """Inverse dynamics and static laws as feedforward, joint PIDs as feedback."""

    @model_validator(mode="before")
    @classmethod
    def _given_tables_start_from_defaults(cls, data):
        return tables_start_from_defaults(cls, data, ("hip", "knee", "ankle"))

    kind: Literal["leg-feedforward"] = quantity("leg-feedforward", "-", "Controller",
                                                "computed torque through the static laws")
    pressure_gain: float = quantity(
        20.0, "-", "Valve command per supply gauge pressure of pressure-difference error",
        SOURCE, ge=0.0, le=1.0e3)
    regularisation: float = quantity(
        1.0e-6, "-", "Tikhonov weight lambda of the pressure allocation, relative to the "
        "largest diagonal of A A^T", "small: the least-squares answer, kept finite when A "
        "loses rank", ge=0.0, le=1.0)
    hip: JointGains = quantity(JointGains(kp_per_rad=2.0, velocity_gain_s_per_rad=0.3), "-",
                               "The hip's feedback gains (the joint PID's)", SOURCE)
    knee: JointGains = quantity(JointGains(), "-", "The knee's feedback gains (the joint "
                                "PID's)", SOURCE)
    ankle: JointGains = quantity(JointGains(), "-", "The ankle's feedback gains (the joint "
                                 "PID's)", SOURCE)
    derivative_filter_hz: float = quantity(200.0, "Hz", "Cut-off of the derivative's filter",
                                           "as the knee's PID", ge=0.1, le=1.0e5)
    biarticular_weight: float = quantity(
        0.5, "-", "Share of each spanned joint's feedback in a two-joint pair's command",
        "as the joint PID's", ge=0.0, le=1.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate", "as the knee's PID",
                                     ge=1.0, le=1.0e5)

    @property
    def joints(self) -> tuple[JointGains, JointGains, JointGains]:
        """Hip, knee, ankle feedback gains."""
        return (self.hip, self.knee, self.ankle)


PARAMS = LegFeedforwardParams


def pack(params: LegFeedforwardParams, plant) -> np.ndarray:
    """The joint PID's gains (its layout), then the pressure gain and regularisation."""
    gains = np.zeros(N_PACKED)
    gains[:joint_pid.N_PACKED] = joint_pid.pack(params, plant)
    gains[PRESSURE_GAIN] = params.pressure_gain
    gains[REGULARISATION] = params.regularisation
    return gains


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """The joint PIDs' state at rest."""
    return joint_pid.initial_state(params, reference, measurement, plant)


@njit(cache=True, error_model="numpy")
def pressure_differences(reference, measurement, model, regularisation, target):
    """Each pair's pressure difference ``delta*`` [Pa] that gives the reference's torques
    (steps 1 and 2 of the module docstring) into ``target``."""
    n = int(model[leg.N_PAIRS])
    q_r = np.empty(N_JOINTS)
    qd_r = np.empty(N_JOINTS)
    qdd_r = np.empty(N_JOINTS)
    q = np.empty(N_JOINTS)
    for j in range(N_JOINTS):
        q_r[j], qd_r[j], qdd_r[j] = reference[3 * j], reference[3 * j + 1], reference[3 * j + 2]
        q[j] = measurement[j]
    needed = np.empty(N_JOINTS)
    leg.muscle_torques_needed_into(model, q_r, qd_r, qdd_r, needed)
    A = np.zeros((N_JOINTS, N_PAIRS))
    atm = model[leg.P_ATM]
    step = 1.0e3  # Pa: the static laws' slopes by central differences
    for k in range(n):
        for side in range(2):
            m = 2 * k + side
            base = leg.MUSCLE_BASES[m]
            eps, rate = leg.muscle_kinematics(model, m, q, qd_r)
            gauge = measurement[6 + m] - atm
            force = muscle_block.muscle_force(model, base, gauge, eps, rate)
            slope = (muscle_block.static_force(model, base, gauge + step, eps)
                     - muscle_block.static_force(model, base, gauge - step, eps)) / (2.0 * step)
            for j in range(N_JOINTS):
                if (model[leg.JOINT_BASES[j] + leg.LOCKED] != 0.0
                        or model[leg.ATTACH_BASES[m] + leg.ARM_HIP + j] == 0.0):
                    continue
                arm = leg.muscle_arm(model, m, j, q[j])
                needed[j] -= arm * force
                A[j, k] += arm * slope if side == 0 else -arm * slope
    for j in range(N_JOINTS):
        if model[leg.JOINT_BASES[j] + leg.LOCKED] != 0.0:
            needed[j] = 0.0
    # minimum-norm least squares: delta - delta_measured = A^T (A A^T + lambda I)^-1 needed
    G = A @ A.T
    largest = 0.0
    for j in range(N_JOINTS):
        largest = max(largest, G[j, j])
    for j in range(N_JOINTS):
        G[j, j] += regularisation * largest if G[j, j] > 0.0 else 1.0
    y = np.linalg.solve(G, needed)
    change = A.T @ y
    for k in range(N_PAIRS):
        measured = 0.5 * (measurement[6 + 2 * k] - measurement[6 + 2 * k + 1])
        target[k] = measured + change[k] if k < n else 0.0


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """One control instant: the module docstring's three steps."""
    target = np.empty(N_PAIRS)
    pressure_differences(reference, measurement, model, gains[REGULARISATION], target)
    v = np.zeros(N_JOINTS)
    for j in range(N_JOINTS):
        s = state[j * N_CONTROLLER_STATES:(j + 1) * N_CONTROLLER_STATES]
        g = gains[PID_GAINS + j * N_GAINS:PID_GAINS + (j + 1) * N_GAINS]
        v[j] = (pid_update(reference[3 * j], measurement[j], s, g, g[SAMPLE_PERIOD])
                + gains[VELOCITY + j] * reference[3 * j + 1])
    scale = model[leg.P_SUPPLY] - model[leg.P_ATM]
    n = int(model[leg.N_PAIRS])
    for k in range(n):
        measured = 0.5 * (measurement[6 + 2 * k] - measurement[6 + 2 * k + 1])
        u = gains[PRESSURE_GAIN] * (target[k] - measured) / scale
        row = ALLOCATION + k * N_JOINTS
        u += gains[row] * v[0] + gains[row + 1] * v[1] + gains[row + 2] * v[2]
        slot = int(model[leg.VALVE_BASES[k] + leg.COMMAND_OFFSET])
        command[slot] = min(max(u, -1.0), 1.0)
        if model[leg.VALVE_BASES[k] + leg.THREE_THREE] != 0.0:  # its second muscle's valve
            command[slot + 1] = -command[slot]


__all__ = ["KIND", "LegFeedforwardParams", "PARAMS", "pack", "pressure_differences", "update"]
