"""PID plus velocity feedforward: ``u = PID + k_v r'``, the simplest feedforward.

A valve command sets a flow, and a flow sets a pressure *rate*, so at a given
speed the joint needs a command roughly in proportion to the reference's rate;
``k_v`` (s/rad) supplies it, so that the PID need not build an error to make it.
It knows nothing else of the plant: the comparison baseline that shows what the
model-based controllers (:mod:`pamsim.controllers.feedforward` and after) add.

References
----------
.. [1] K. J. Astrom, R. M. Murray, "Feedback Systems", 2nd ed., Princeton, 2021,
   sec. 8.5 (feedforward design).
"""
from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from pamsim.controllers.pid import N_GAINS, PID, SAMPLE_PERIOD, U_MAX, U_MIN, PIDParams, pid_update
from pamsim.params import Params, SampleRateOfTable, quantity, tables_start_from_defaults

KIND = "pid-velocity-ff"
#: Any plant whose first measurement is its tracked coordinate (see pid); one command.
PLANTS, COMMANDS_WRITTEN = None, 1
TUNABLE = ("pid.kp_per_rad", "pid.ki_per_rad_s", "pid.kd_s_per_rad", "velocity_gain_s_per_rad")
VELOCITY_GAIN = N_GAINS


class VelocityFeedforwardParams(Params, SampleRateOfTable):
    """PID (``[controller.pid]``) plus a velocity feedforward gain."""

    sample_rate_table: ClassVar[str] = "pid"

    @model_validator(mode="before")
    @classmethod
    def _given_tables_start_from_defaults(cls, data):
        return tables_start_from_defaults(cls, data, ("pid",))

    kind: Literal["pid-velocity-ff"] = quantity(KIND, "-", "Controller",
                                                "Astrom & Murray 2021, sec. 8.5")
    pid: PIDParams = quantity(
        PIDParams(kp_per_rad=5.0), "-", "The PID (kp = 5 /rad: the default's 7 /rad leaves a "
        "lightly damped 10 Hz mode in motion)", "pamsim")
    velocity_gain_s_per_rad: float = quantity(
        0.12, "s/rad", "Command per rad/s of the reference's rate",
        "pamsim: a grid search on the paper's sine, triangle and gait with the default knee and "
        "PID", ge=0.0, le=10.0)


PARAMS = VelocityFeedforwardParams


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """``u = PID + k_v r'``, limited to the PID's output range; mirrored for a 3/3 pair."""
    u = pid_update(reference[0], measurement[0], state, gains, gains[SAMPLE_PERIOD])
    u = min(max(u + gains[VELOCITY_GAIN] * reference[1], gains[U_MIN]), gains[U_MAX])
    command[0] = u
    if command.size > 1:  # a 3/3 pair: mirrored
        command[1] = -u


def pack(params: VelocityFeedforwardParams, plant=None) -> np.ndarray:
    """The PID's gains, then ``k_v``."""
    return np.append(PID(params.pid).packed_gains(), params.velocity_gain_s_per_rad)


def initial_state(params, reference, measurement, plant=None) -> np.ndarray:
    """The PID's state at rest."""
    return PID(params.pid).initial_state(float(reference[0]), float(measurement[0]))
