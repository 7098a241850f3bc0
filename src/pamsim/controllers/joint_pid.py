"""Decentralised PID for the leg: one PID per joint, its output shared among the pairs.

Each free joint j has a discrete PID on its angle (:func:`pamsim.controllers.pid.pid_update`:
derivative on the measurement, filtered, conditional integration) plus a velocity
feedforward ``k_v r'_j`` (as :mod:`pamsim.controllers.velocity_ff`), giving ``v_j``. Pair
k's valve command is

    ``u_k = sat( sum_j w_kj s_kj v_j )``

over the joints j its muscles span, each ``v_j`` limited to [-1, 1] (with the PID's
conditional integration): ``s_kj`` is the sign of the moment arm of the pair's
first muscle at j (filling that muscle turns j towards larger angles when ``s_kj > 0``),
and ``w_kj`` is 1 for a pair that spans one joint and ``biarticular_weight`` for each joint
of a pair that spans two (the stated allocation rule for bi-articular muscles: a fixed
ratio, the same for both joints by default). A locked joint has no PID. A pair on one 3/3
valve per muscle gets ``u_k`` on its first muscle's valve and ``-u_k`` on its second's, as
the knee's PID drives its two 3/3 valves.

References
----------
.. [1] K. J. Astrom, T. Hagglund, "Advanced PID Control", ISA, 2006, ch. 3.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from pamsim.controllers.pid import N_CONTROLLER_STATES, N_GAINS, SAMPLE_PERIOD, pid_update
from pamsim.params import Params, SampleRate, quantity, tables_start_from_defaults

KIND = "pid-joints"
PLANTS, COMMANDS_WRITTEN = ("leg",), 8
TUNABLE = tuple(f"{joint}.{gain}" for joint in ("hip", "knee", "ankle") for gain in (
    "kp_per_rad", "ki_per_rad_s", "kd_s_per_rad", "velocity_gain_s_per_rad"))
GAINS_SOURCE = ("not from a source: chosen by hand on the default leg and the shipped gait "
                "(pamsim tune searches them)")
N_JOINTS, N_PAIRS = 3, 4
#: Packed gains: the allocation matrix (pairs x joints), then each joint's PID gains and
#: its velocity feedforward gain.
ALLOCATION, PID_GAINS = 0, N_PAIRS * N_JOINTS
VELOCITY = PID_GAINS + N_JOINTS * N_GAINS
#: Then each pair's first command slot (-1 for an empty pair) and 1 for a pair on 3/3 valves.
COMMAND_SLOTS = VELOCITY + N_JOINTS
THREE_THREE = COMMAND_SLOTS + N_PAIRS
N_PACKED = THREE_THREE + N_PAIRS


class JointGains(Params):
    """One joint's PID gains and velocity feedforward gain."""

    kp_per_rad: float = quantity(10.0, "1/rad", "Proportional gain", GAINS_SOURCE,
                                 ge=0.0, le=1.0e4)
    ki_per_rad_s: float = quantity(1.0, "1/(rad s)", "Integral gain", GAINS_SOURCE,
                                   ge=0.0, le=1.0e5)
    kd_s_per_rad: float = quantity(0.2, "s/rad", "Derivative gain, on the measurement",
                                   GAINS_SOURCE, ge=0.0, le=1.0e3)
    velocity_gain_s_per_rad: float = quantity(
        0.2, "s/rad", "Velocity feedforward: command per rad/s of the reference's rate",
        GAINS_SOURCE, ge=0.0, le=1.0e2)


class JointPIDParams(Params, SampleRate):
    """One PID per joint of the leg (``[controller.hip]``, ``.knee``, ``.ankle``), shared
    among its pairs."""

    @model_validator(mode="before")
    @classmethod
    def _given_tables_start_from_defaults(cls, data):
        return tables_start_from_defaults(cls, data, ("hip", "knee", "ankle"))

    kind: Literal["pid-joints"] = quantity("pid-joints", "-", "Controller",
                                           "decentralised joint PID")
    hip: JointGains = quantity(
        JointGains(kp_per_rad=2.0, velocity_gain_s_per_rad=0.3), "-", "The hip's gains",
        GAINS_SOURCE + ": the swinging leg's inertia about the hip asks for a lower "
        "proportional gain and more feedforward than the knee's")
    knee: JointGains = quantity(JointGains(), "-", "The knee's gains", GAINS_SOURCE)
    ankle: JointGains = quantity(JointGains(), "-", "The ankle's gains", GAINS_SOURCE)
    derivative_filter_hz: float = quantity(200.0, "Hz", "Cut-off of the derivative's filter",
                                           "as the knee's PID", ge=0.1, le=1.0e5)
    biarticular_weight: float = quantity(
        0.5, "-", "Share of each spanned joint's PID output in a two-joint pair's command",
        "a fixed ratio, equal for both joints (the allocation rule of the module docstring)",
        ge=0.0, le=1.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate", "as the knee's PID",
                                     ge=1.0, le=1.0e5)

    @property
    def joints(self) -> tuple[JointGains, JointGains, JointGains]:
        """Hip, knee, ankle gains."""
        return (self.hip, self.knee, self.ankle)


PARAMS = JointPIDParams


def allocation(plant_p: np.ndarray, weight: float) -> np.ndarray:
    """The matrix ``w_kj s_kj`` (pairs x joints) of the module docstring, from the leg's
    packed vector: zero for an empty pair slot and for a locked joint."""
    from pamsim.plants import leg

    out = np.zeros((N_PAIRS, N_JOINTS))
    for k in range(int(plant_p[leg.N_PAIRS])):
        a = leg.ATTACH_BASES[2 * k]
        arms = [plant_p[a + leg.ARM_HIP + j] for j in range(N_JOINTS)]
        spanned = [j for j in range(N_JOINTS) if arms[j] != 0.0]
        for j in spanned:
            if plant_p[leg.JOINT_BASES[j] + leg.LOCKED] == 0.0:
                out[k, j] = math.copysign(1.0 if len(spanned) == 1 else weight, arms[j])
    return out


def pack(params: JointPIDParams, plant) -> np.ndarray:
    """Allocation, PID gains (:mod:`pamsim.controllers.pid`'s layout) and feedforward gain."""
    gains = np.zeros(N_PACKED)
    gains[ALLOCATION:PID_GAINS] = allocation(plant, params.biarticular_weight).ravel()
    for j, joint in enumerate(params.joints):
        gains[PID_GAINS + j * N_GAINS:PID_GAINS + (j + 1) * N_GAINS] = (
            joint.kp_per_rad, joint.ki_per_rad_s, joint.kd_s_per_rad,
            1.0 / (2.0 * math.pi * params.derivative_filter_hz), -1.0, 1.0, 0.0,
            params.sample_period)
        gains[VELOCITY + j] = joint.velocity_gain_s_per_rad
    gains[COMMAND_SLOTS:THREE_THREE] = -1.0
    gains[COMMAND_SLOTS:THREE_THREE][:len(command_slots(plant))] = command_slots(plant)
    gains[THREE_THREE:N_PACKED] = three_three(plant)
    return gains


def command_slots(plant_p: np.ndarray) -> list[int]:
    """Each pair's first command slot in the leg's command vector."""
    from pamsim.plants import leg

    return leg.command_offsets(plant_p)


def three_three(plant_p: np.ndarray) -> np.ndarray:
    """1 for each pair on one 3/3 valve per muscle, else 0 (N_PAIRS entries)."""
    from pamsim.plants import leg

    return np.array([plant_p[leg.VALVE_BASES[k] + leg.THREE_THREE] for k in range(N_PAIRS)])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """At rest: no integral, no derivative, the derivative inputs of now."""
    state = np.zeros(N_JOINTS * N_CONTROLLER_STATES)
    for j in range(N_JOINTS):
        state[j * N_CONTROLLER_STATES + 2] = -float(measurement[j])
    return state


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """One control instant: each joint's PID and feedforward, allocated to the pairs."""
    v0 = v1 = v2 = 0.0
    for j in range(N_JOINTS):
        s = state[j * N_CONTROLLER_STATES:(j + 1) * N_CONTROLLER_STATES]
        g = gains[PID_GAINS + j * N_GAINS:PID_GAINS + (j + 1) * N_GAINS]
        v = pid_update(reference[3 * j], measurement[j], s, g, g[SAMPLE_PERIOD])
        v += gains[VELOCITY + j] * reference[3 * j + 1]
        if j == 0:
            v0 = v
        elif j == 1:
            v1 = v
        else:
            v2 = v
    for k in range(N_PAIRS):
        slot = int(gains[COMMAND_SLOTS + k])
        if slot < 0:
            continue
        row = ALLOCATION + k * N_JOINTS
        u = gains[row] * v0 + gains[row + 1] * v1 + gains[row + 2] * v2
        command[slot] = min(max(u, -1.0), 1.0)
        if gains[THREE_THREE + k] != 0.0:
            command[slot + 1] = -command[slot]
