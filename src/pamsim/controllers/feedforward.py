"""PID plus model-based feedforward: the command the model says the reference needs.

``u = u_ff(r, r', r'') + PID(r - theta) + k_p ((p1d - p2d) - (p1 - p2))``. The
feedforward inverts the controller's *model* of the knee
(:func:`pamsim.controllers.inverse.feedforward`: the torque the reference's
acceleration and gravity need, the pressures that give it with the pressure sum
held, the flows that change those pressures while the volumes move, and the
openings that pass the flows); the PID corrects what the model misses, and the
pressure term pulls the measured pressure difference toward the one the model
wants, which damps the loop where the PID alone rings. The pressure sum held is
the one measured at the start.

References
----------
.. [1] B. Tondu, P. Lopez, "Modeling and control of McKibben artificial muscle
   robot actuators", IEEE Control Systems Magazine 20(2), 15-38, 2000.
.. [2] D. G. Caldwell, G. A. Medrano-Cerda, M. Goodwin, "Control of pneumatic muscle
   actuators", IEEE Control Systems Magazine 15(1), 40-48, 1995.
"""
from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from pamsim.controllers.inverse import (
    feedforward,
    five_three_command,
    measured_pressure_sum,
    require_invertible,
    write_commands,
)
from pamsim.controllers.pid import N_GAINS, PID, SAMPLE_PERIOD, U_MAX, U_MIN, PIDParams, pid_update
from pamsim.params import BAR, Params, SampleRateOfTable, quantity, tables_start_from_defaults
from pamsim.plants.knee import PAYLOAD, THREE_THREE_PAIR, VALVE_LAYOUT

KIND = "pid-feedforward"
#: Written for the knee (it inverts its model), and writes both of its valve commands.
PLANTS, COMMANDS_WRITTEN = ("knee",), 2
TUNABLE = ("pid.kp_per_rad", "pid.ki_per_rad_s", "pid.kd_s_per_rad", "pressure_gain_per_bar")
FF_WEIGHT, PRESSURE_GAIN, FORCE_RATE = N_GAINS, N_GAINS + 1, N_GAINS + 2
PRESSURE_SUM = 3  # after the PID's three states


class FeedforwardParams(Params, SampleRateOfTable):
    """PID (``[controller.pid]``) plus the model's feedforward and a pressure term."""

    sample_rate_table: ClassVar[str] = "pid"

    @model_validator(mode="before")
    @classmethod
    def _given_tables_start_from_defaults(cls, data):
        return tables_start_from_defaults(cls, data, ("pid",))

    kind: Literal["pid-feedforward"] = quantity(KIND, "-", "Controller",
                                                "Tondu & Lopez 2000; Caldwell et al. 1995")
    pid: PIDParams = quantity(
        PIDParams(kp_per_rad=2.0, ki_per_rad_s=5.0, kd_s_per_rad=0.0), "-",
        "The PID that corrects what the model misses", "pamsim: tuned on the paper's sine, "
        "triangle and gait with the default knee")
    feedforward_weight: float = quantity(
        1.0, "-", "Weight of the model's feedforward (0: the PID alone)", "pamsim",
        ge=0.0, le=2.0)
    pressure_gain_per_bar: float = quantity(
        0.1, "1/bar", "Command per bar of error in the pressure difference (3/3 pair)",
        "pamsim", ge=0.0, le=10.0)
    force_bandwidth_hz: float = quantity(
        20.0, "Hz", "Bandwidth of the muscle-force loop inside the feedforward (5/3 valve)",
        "pamsim: a fifth of the 100 Hz that the valve's flows allow at mid pressure",
        gt=0.0, le=500.0)


PARAMS = FeedforwardParams


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """Feedforward from the model, plus the PID, plus the pressure term.

    On a 3/3 pair each valve gets its muscle's feedforward, and the correction
    fills one muscle while it vents the other (the pressure sum stays the model's).
    """
    ts = gains[SAMPLE_PERIOD]
    pid = pid_update(reference[0], measurement[0], state, gains, ts)
    if model[VALVE_LAYOUT] == THREE_THREE_PAIR:
        o1, o2, p1, p2 = feedforward(reference, measurement, model, model[PAYLOAD],
                                     state[PRESSURE_SUM], ts)
        write_commands(o1, o2, model, -1.0, 1.0, command)
        measured = measurement[2] - measurement[3]
        correction = pid + gains[PRESSURE_GAIN] * ((p1 - p2) - measured) / BAR
    else:
        command[0] = five_three_command(reference, measurement, model, model[PAYLOAD], ts,
                                        gains[FORCE_RATE])
        command[1] = -command[0]
        correction = pid
    low, high = gains[U_MIN], gains[U_MAX]
    command[0] = min(max(gains[FF_WEIGHT] * command[0] + correction, low), high)
    command[1] = min(max(gains[FF_WEIGHT] * command[1] - correction, low), high)


def pack(params: FeedforwardParams, plant=None) -> np.ndarray:
    """The PID's gains, then the feedforward's weight and the pressure gain [1/Pa x Pa]."""
    require_invertible(KIND, plant)
    return np.append(PID(params.pid).packed_gains(),
                     [params.feedforward_weight, params.pressure_gain_per_bar,
                      2.0 * math.pi * params.force_bandwidth_hz])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """The PID's state at rest, then the pressure sum to hold (the measured one) [Pa]."""
    pid = PID(params.pid).initial_state(float(reference[0]), float(measurement[0]))
    return np.append(pid, measured_pressure_sum(measurement, plant))

