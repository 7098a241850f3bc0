"""Sliding-mode control with a boundary layer, on the model's feedforward.

The sliding variable ``s = (r' - omega) + lambda (r - theta)`` [rad/s] is zero on
the surface where the error decays as ``exp(-lambda t)``. The command is the
model's feedforward (:func:`pamsim.controllers.inverse.five_three_command`, the
equivalent control) plus a switching term ``k sat(s / phi)``: it drives the state
onto the surface from anywhere within the valve's authority, in a time bounded by
``|s(0)| / (k_eff)``, and the boundary layer ``phi`` replaces the sign by a
saturation so that the valve command does not chatter (inside the layer the
term is linear, a proportional-derivative action of gain ``k / phi``). A small
integral of ``s`` removes the steady error that a boundary layer leaves against a
constant load.

References
----------
.. [1] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall, 1991,
   ch. 7 (sliding surfaces, boundary layers).
.. [2] J. E. Bobrow, B. W. McDonell, "Modeling, identification, and control of a
   pneumatically actuated, force controllable robot", IEEE Trans. Robotics and
   Automation 14(5), 732-742, 1998.
.. [3] T. Kosaki, M. Sano, "Control of a parallel manipulator driven by pneumatic
   muscle actuators based on a hysteresis model", J. Environment and Engineering
   6(2), 2011 (sliding-mode control of McKibben muscles).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit

from pamsim.controllers.inverse import (
    feedforward,
    five_three_command,
    measured_pressure_sum,
    require_invertible,
    write_commands,
)
from pamsim.params import Params, SampleRate, quantity
from pamsim.plants.knee import PAYLOAD, THREE_THREE_PAIR, VALVE_LAYOUT

KIND = "sliding-mode"
#: Written for the knee (it inverts its model), and writes both of its valve commands.
PLANTS, COMMANDS_WRITTEN = ("knee",), 2
TUNABLE = ("surface_slope_per_s", "switching_gain", "boundary_layer_rad_s")
LAMBDA, GAIN, PHI, INTEGRAL_GAIN, FORCE_RATE, SAMPLE_PERIOD = range(6)
INTEGRAL, PRESSURE_SUM = 0, 1


class SlidingModeParams(Params, SampleRate):
    """Sliding surface, switching gain, boundary layer and the feedforward's force loop."""

    kind: Literal["sliding-mode"] = quantity(KIND, "-", "Controller", "Slotine & Li 1991, ch. 7")
    surface_slope_per_s: float = quantity(
        40.0, "1/s", "Slope lambda of the surface s = e' + lambda e (error time constant 1/lambda)",
        "pamsim: tuned on the paper's square and gait with the default knee", gt=0.0, le=1000.0)
    switching_gain: float = quantity(
        1.0, "-", "Switching gain k (valve command at |s| >= phi)", "pamsim: the full valve",
        ge=0.0, le=2.0)
    boundary_layer_rad_s: float = quantity(
        15.0, "rad/s", "Boundary layer phi: inside it the switching is linear in s",
        "pamsim: tuned on the paper's square and gait with the default knee", gt=0.0, le=1000.0)
    integral_gain_per_s: float = quantity(
        2.0, "1/s", "Gain of the integral of s (per boundary layer)", "pamsim", ge=0.0, le=1000.0)
    force_bandwidth_hz: float = quantity(
        20.0, "Hz", "Bandwidth of the muscle-force loop of the feedforward", "pamsim",
        gt=0.0, le=500.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "not in the paper: 1 kHz, as the PID", gt=0.0, le=1.0e5)


PARAMS = SlidingModeParams


@njit(cache=True, error_model="numpy")
def sliding_command(reference, measurement, state, gains, model, payload, command):
    """Equivalent control from the model (with ``payload``) plus the saturated switching.

    Returns the sliding variable s [rad/s].
    """
    ts = gains[SAMPLE_PERIOD]
    s = (reference[1] - measurement[1]) + gains[LAMBDA] * (reference[0] - measurement[0])
    ratio = s / gains[PHI]
    switching = gains[GAIN] * min(max(ratio + state[INTEGRAL], -1.0), 1.0)
    if abs(ratio) < 1.0:  # integrate inside the layer only (no wind-up on the way in)
        state[INTEGRAL] += gains[INTEGRAL_GAIN] * ts * ratio
    if model[VALVE_LAYOUT] == THREE_THREE_PAIR:
        o1, o2, _, _ = feedforward(reference, measurement, model, payload, state[PRESSURE_SUM],
                                   ts)
        write_commands(o1, o2, model, -1.0, 1.0, command)
        command[0] = min(max(command[0] + switching, -1.0), 1.0)
        command[1] = min(max(command[1] - switching, -1.0), 1.0)
    else:
        u = five_three_command(reference, measurement, model, payload, ts, gains[FORCE_RATE])
        command[0] = min(max(u + switching, -1.0), 1.0)
        command[1] = -command[0]
    return s


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """The model's equivalent control plus ``k sat(s / phi)``."""
    sliding_command(reference, measurement, state, gains, model, model[PAYLOAD], command)


def pack(params: SlidingModeParams, plant=None) -> np.ndarray:
    """``[lambda, k, phi, k_i, force rate [1/s], Ts]``."""
    require_invertible(KIND, plant)
    return np.array([params.surface_slope_per_s, params.switching_gain,
                     params.boundary_layer_rad_s, params.integral_gain_per_s,
                     2.0 * math.pi * params.force_bandwidth_hz, params.sample_period])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """No integral; the pressure sum to hold (two-valve layout) is the measured one [Pa]."""
    return np.array([0.0, measured_pressure_sum(measurement, plant)])
