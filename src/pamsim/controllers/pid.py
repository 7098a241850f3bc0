"""Discrete PID controller with derivative on the measurement, filtering and anti-windup.

At each sample ``k`` (period Ts), with error ``e = r - y`` and derivative input
``v = c r - y`` (set-point weight c; c = 0 differentiates the measurement only)::

    P_k = kp e_k
    D_k = Tf / (Tf + Ts) D_{k-1} + kd / (Tf + Ts) (v_k - v_{k-1})   (backward Euler,
                                                                      Tf = 1 / (2 pi f_c))
    u_k = sat(P_k + I_k + D_k)
    I_{k+1} = I_k + ki Ts e_k      unless u_k is saturated and e_k drives it further
                                   (conditional integration: no wind-up)

Differentiating the measurement (c = 0, the default) rather than the error keeps
a reference step from kicking the valve; the filter keeps the derivative's gain finite at high
frequency.

References
----------
.. [1] K. J. Astrom, T. Hagglund, "Advanced PID Control", ISA, 2006, ch. 3
   (derivative filter, set-point weighting, integrator anti-windup).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit

from pamsim.params import Params, SampleRate, quantity

TUNING = ("not in the paper: tuned on the four Table II trajectories for the smallest worst "
          "NRMSE / paper NRMSE (0.75) that stays below 0.9 with kp or kd changed by 20 %; "
          "kp / kd above about 105 1/s makes the loop oscillate")


class PIDParams(Params, SampleRate):
    """Discrete PID on the joint angle driving the valve command."""

    kind: Literal["pid"] = quantity("pid", "-", "Controller", "paper Section IV (PID)")
    kp_per_rad: float = quantity(
        7.0, "1/rad", "Proportional gain (valve command per rad)", TUNING, ge=0.0, le=1.0e4)
    ki_per_rad_s: float = quantity(1.0, "1/(rad s)", "Integral gain", TUNING, ge=0.0, le=1.0e5)
    kd_s_per_rad: float = quantity(0.085, "s/rad", "Derivative gain, on the measurement",
                                   TUNING, ge=0.0, le=1.0e3)
    derivative_filter_hz: float = quantity(
        200.0, "Hz", "Cut-off of the first-order filter on the derivative",
        "a fifth of the sample rate: filters sensor noise, adds little lag below 20 Hz",
        ge=0.1, le=1.0e5)
    derivative_setpoint_weight: float = quantity(
        0.0, "-", "Set-point weight c of the derivative, D acts on c r - y (0: measurement only)",
        "Astrom & Hagglund 2006; 0 keeps reference steps from kicking the valve", ge=0.0, le=1.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "not in the paper: 1 kHz, typical of a joint controller",
                                     ge=1.0, le=1.0e5)
    output_min: float = quantity(-1.0, "-", "Lower output limit (valve command)", "valve range",
                                 ge=-1.0, le=0.0)
    output_max: float = quantity(1.0, "-", "Upper output limit (valve command)", "valve range",
                                 ge=0.0, le=1.0)


KIND = "pid"
#: Plant kinds it is written for (None: any whose first measurement is its tracked
#: coordinate), and the valve commands it writes at the most.
PLANTS, COMMANDS_WRITTEN = None, 1
#: The parameter set of a scenario's ``[controller]`` with ``kind = "pid"``.
PARAMS = PIDParams
#: Fields of :class:`~pamsim.controllers.pid.PIDParams` that ``pamsim tune`` searches.
TUNABLE = ("kp_per_rad", "ki_per_rad_s", "kd_s_per_rad")

# Layout of the packed gain vector and of the state vector.
KP, KI, KD, TF, U_MIN, U_MAX, SETPOINT_WEIGHT, SAMPLE_PERIOD = range(8)
N_GAINS = 8
INTEGRAL, DERIVATIVE, LAST_DERIVATIVE_INPUT = range(3)
N_CONTROLLER_STATES = 3


@njit(cache=True, error_model="numpy")
def pid_update(reference, measurement, state, gains, sample_period):
    """One sample of the PID: returns the saturated output and updates ``state`` in place.

    Parameters
    ----------
    reference, measurement : float
        Set point r and measured output y (same unit, e.g. rad).
    state : ndarray, shape (3,)
        ``[integral, filtered derivative term, previous derivative input c r - y]``.
    gains : ndarray, shape (8,)
        ``[kp, ki, kd, Tf, u_min, u_max, c, Ts]`` (see :meth:`PID.packed_gains`).
    sample_period : float
        Ts [s].

    Returns
    -------
    float
        Controller output u in [u_min, u_max].
    """
    error = reference - measurement
    tf = gains[TF]
    derivative_input = gains[SETPOINT_WEIGHT] * reference - measurement
    state[DERIVATIVE] = (tf * state[DERIVATIVE] + gains[KD] * (
        derivative_input - state[LAST_DERIVATIVE_INPUT])) / (tf + sample_period)
    state[LAST_DERIVATIVE_INPUT] = derivative_input
    unsaturated = gains[KP] * error + state[INTEGRAL] + state[DERIVATIVE]
    output = min(max(unsaturated, gains[U_MIN]), gains[U_MAX])
    winding_up = (unsaturated > gains[U_MAX] and error > 0.0) or (
        unsaturated < gains[U_MIN] and error < 0.0)
    if not winding_up:
        state[INTEGRAL] += gains[KI] * sample_period * error
    return output


@njit(cache=True, error_model="numpy", inline="always")
def update(t, reference, measurement, state, gains, model, command):
    """The controller protocol's update: the PID on the angle, one command for both valves.

    ``reference`` is ``[r, r', r'']`` and ``measurement`` starts with the tracked
    coordinate (the knee's ``[theta, omega, p1, p2]``); the command drives a 5/3
    valve (``command[0]``) or, mirrored, a 3/3 pair (``command[1] = -command[0]``:
    fill one muscle while venting the other); a plant of one valve takes ``command[0]``.
    """
    u = pid_update(reference[0], measurement[0], state, gains, gains[SAMPLE_PERIOD])
    command[0] = u
    if command.size > 1:
        command[1] = -u


def pack(params: PIDParams, plant=None) -> np.ndarray:
    """The gain vector read by :func:`update` (``plant`` is not used by the PID)."""
    return PID(params).packed_gains()


def initial_state(params: PIDParams, reference: np.ndarray, measurement: np.ndarray,
                  plant=None) -> np.ndarray:
    """State at rest: no integral, no derivative, the derivative input of now."""
    return PID(params).initial_state(float(reference[0]), float(measurement[0]))


class PID:
    """A discrete PID controller with its own sample period.

    Parameters
    ----------
    params : PIDParams
        Gains, filter, limits and sample rate.
    """

    def __init__(self, params: PIDParams):
        self.params = params

    @property
    def sample_period(self) -> float:
        """Ts [s]."""
        return self.params.sample_period

    def packed_gains(self) -> np.ndarray:
        """The gain vector read by :func:`pid_update`."""
        p = self.params
        return np.array([p.kp_per_rad, p.ki_per_rad_s, p.kd_s_per_rad,
                         1.0 / (2.0 * math.pi * p.derivative_filter_hz), p.output_min, p.output_max,
                         p.derivative_setpoint_weight, p.sample_period])

    def initial_state(self, reference: float, measurement: float) -> np.ndarray:
        """Controller state at rest: no integral, no derivative, derivative input of now."""
        state = np.zeros(N_CONTROLLER_STATES)
        state[LAST_DERIVATIVE_INPUT] = self.params.derivative_setpoint_weight * reference - measurement
        return state
