"""Adaptive robust control: sliding mode on a model whose payload is learnt on line.

The controller does not know the mass it carries at the end of the shank. It
runs :mod:`pamsim.controllers.sliding_mode` on its model with the payload set to
its estimate ``m^``, and adapts the estimate by the gradient law of the sliding
variable and the payload's regressor (the torque per kilogram of payload the
reference needs)::

    Y = l (g sin r + l r'')        [N m / kg]
    m^' = w gamma s Y,             projected onto [0, m_max]

which makes ``V = s^2 / 2 + (m - m^)^2 / (2 gamma)`` non-increasing on the sliding
dynamics (a Lyapunov design) [1]_, so the estimate converges when the motion
excites the regressor and the tracking error does not drift with an unknown load.
The projection keeps the estimate physical (the adaptive robust control of Yao)
[2]_, [3]_.

That argument holds only where the error obeys the error model the law was
derived on: ``s`` driven by the payload's torque ``Y (m - m^)`` through the
designed, unsaturated command. After a step of the reference neither holds: the
state is far from the surface (the reaching phase, ``|s| >> phi``) and the valve
is at its limit, so ``s`` is the step's transient, which no payload explains; the
plain law integrates it (on the paper's 60 deg square, to about 6 kg in 0.1 s on
a knee carrying none, and 8.4 deg of overshoot). As the robust modifications of
adaptive control do (the dead zone and the projection of Ioannou & Sun [4]_ and
Slotine & Li [5]_: adapt only where the error model holds), the weight ``w``
switches the adaptation off

- outside a band about the surface, ``|s| >= adaptation_band * phi`` (``w = 0``):
  the estimate learns on the sliding dynamics in the boundary layer only, and
  holds through each step's reaching phase;
- optionally, while a valve command is at its limit (``w =
  saturated_adaptation_scale``, 0 freezes the estimate): there the applied
  command differs from the designed one by the saturation's deficit, which the
  gradient law would read as payload [6]_, [7]_.

With the defaults (band 0.5 of the boundary layer; no scaling under saturation,
which on the paper's gait costs a little tracking and is not needed on the
square once the band holds the estimate) the square overshoots 0.51 deg, the
gait's tracking is unchanged and the estimate still converges on a known
payload.

``estimator = "torque"`` learns the payload from the joint's equation of motion instead
(:func:`torque_estimate`): with the muscles' torque computed from the measured pressures,
angle and rate by the plant's force law, the equation is linear in the payload, and its
filtered sides give the payload by least squares with forgetting (a prediction-error
estimate [5]_, sec. 8.7; [8]_). It does not read the tracking error, so a step's transient
does not move it, and the steps can then be shaped to the estimated inertia
(``sliding.step_acceleration_deg_s2``). What else the model misses in the equation of
motion (a torque on the joint, friction) it reads as payload.

References
----------
.. [1] J.-J. E. Slotine, W. Li, "On the adaptive control of robot manipulators",
   Int. J. Robotics Research 6(3), 49-59, 1987.
.. [2] B. Yao, M. Tomizuka, "Adaptive robust control of SISO nonlinear systems in a
   semi-strict feedback form", Automatica 33(5), 893-900, 1997.
.. [3] X. Zhu, G. Tao, B. Yao, J. Cao, "Adaptive robust posture control of a parallel
   manipulator driven by pneumatic muscles", Automatica 44(9), 2248-2257, 2008.
.. [4] P. A. Ioannou, J. Sun, "Robust Adaptive Control", Prentice Hall, 1996, ch. 8
   (robust adaptive laws: dead zone, projection).
.. [5] J.-J. E. Slotine, W. Li, "Applied Nonlinear Control", Prentice Hall, 1991,
   ch. 7 (boundary layer) and ch. 8 (robustness of adaptive control, dead zone).
.. [6] S. P. Karason, A. M. Annaswamy, "Adaptive control in the presence of input
   constraints", IEEE Trans. Automatic Control 39(11), 2325-2330, 1994.
.. [7] K. J. Astrom, B. Wittenmark, "Adaptive Control", 2nd ed., Addison-Wesley,
   1995, ch. 11 (practical issues: saturation and conditional updating).
.. [8] L. Ljung, "System Identification: Theory for the User", 2nd ed., Prentice Hall,
   1999, ch. 11 (recursive least squares with forgetting).
"""
from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np
from numba import njit
from pydantic import model_validator

import pamsim.controllers.sliding_mode as sliding_mode
from pamsim.controllers.inverse import require_invertible
from pamsim.controllers.sliding_mode import sliding_command
from pamsim.params import Params, SampleRateOfTable, quantity, tables_start_from_defaults
from pamsim.plants.knee import (
    EXTERNAL_TORQUE,
    GRAVITY,
    INERTIA,
    P_EXTENSOR,
    P_FLEXOR,
    PULLEY_RADIUS,
    SHANK_LENGTH,
    SHANK_MASS,
    forces,
    joint_kinematics,
)
from pamsim.plants.knee import N_STATES as N_PLANT_STATES

KIND = "adaptive"
#: Written for the knee (it inverts its model), and writes both of its valve commands.
PLANTS, COMMANDS_WRITTEN = ("knee",), 2
TUNABLE = ("sliding.surface_slope_per_s", "sliding.boundary_layer_rad_s", "adaptation_rate")
N_SLIDING_GAINS = sliding_mode.N_GAINS
ADAPTATION, MAX_PAYLOAD, ADAPTATION_BAND, SATURATED_SCALE = range(N_SLIDING_GAINS,
                                                             N_SLIDING_GAINS + 4)
#: The torque estimator's gains: on (1) or off (0), its filter's step ``1 - exp(-c Ts)``
#: and cut-off ``c`` [rad/s], its forgetting factor per period.
TORQUE_ON, FILTER_STEP, FILTER_CUTOFF, FORGETTING = range(N_SLIDING_GAINS + 4,
                                                          N_SLIDING_GAINS + 8)
ESTIMATE = sliding_mode.N_STATES  # after the sliding mode's states
#: The torque estimator's state: the filtered acceleration [rad/s^2], muscles' torque [N m]
#: and sin(theta) [-], the least squares' covariance [kg^2 / (N m)^2], and the rate, torque
#: and sine of the instant before (the acceleration is the rate's difference over a period,
#: the torque and sine their mean over it: the three at the same half period).
(FILTERED_ACCELERATION, FILTERED_TORQUE, FILTERED_SINE, COVARIANCE, LAST_RATE, LAST_TORQUE,
 LAST_SINE) = range(ESTIMATE + 1, ESTIMATE + 8)
#: The covariance at the start and its largest value (no wind-up while nothing excites it).
INITIAL_COVARIANCE, MAX_COVARIANCE = 1.0, 100.0
COMMAND_LIMIT = 1.0  # every valve command lies in [-1, 1]


class AdaptiveParams(Params, SampleRateOfTable):
    """Sliding mode (``[controller.sliding]``) with an on-line payload estimate."""

    sample_rate_table: ClassVar[str] = "sliding"

    @model_validator(mode="before")
    @classmethod
    def _given_tables_start_from_defaults(cls, data):
        return tables_start_from_defaults(cls, data, ("sliding",))

    kind: Literal["adaptive"] = quantity(KIND, "-", "Controller",
                                         "Slotine & Li 1987; Yao & Tomizuka 1997")
    sliding: sliding_mode.SlidingModeParams = sliding_mode.SlidingModeParams()
    adaptation_rate: float = quantity(
        2.0, "kg^2/(N m rad)", "Adaptation gain gamma of the payload estimate",
        "pamsim: converges in about a second on the paper's gait", ge=0.0, le=1.0e4)
    initial_payload_kg: float = quantity(0.0, "kg", "Payload estimate at the start", "pamsim",
                                         ge=0.0, le=100.0)
    max_payload_kg: float = quantity(10.0, "kg", "Largest payload the estimate may reach",
                                     "pamsim", gt=0.0, le=100.0)
    adaptation_band: float = quantity(
        0.5, "-", "Adapt only while |s| < adaptation_band * phi, a fraction of the sliding "
        "boundary layer (a large value adapts everywhere)",
        "Ioannou & Sun 1996, ch. 8 (adapt where the error model holds); 0.5: pamsim, square "
        "overshoot 0.51 deg with the gait and robustness cases unchanged (0.3: 0.42 deg, "
        "robust gait worse)", gt=0.0, le=1.0e3)
    estimator: Literal["tracking", "torque"] = quantity(
        "tracking", "-", "What the payload estimate learns from: the sliding variable "
        "(tracking, the gradient law above) or the joint's equation of motion with the "
        "muscles' torque from the measured pressures (torque, filtered least squares)",
        "Slotine & Li 1991, sec. 8.7 (prediction-error and composite adaptation); "
        "Ljung 1999 (least squares with forgetting)")
    estimate_filter_hz: float = quantity(
        5.0, "Hz", "Cut-off of the first-order filter on both sides of the torque "
        "estimator's equation of motion (no acceleration is differentiated)", "pamsim",
        gt=0.0, le=500.0)
    estimate_memory_s: float = quantity(
        0.5, "s", "Memory of the torque estimator's least squares (forgetting time)",
        "pamsim", gt=0.0, le=1.0e4)
    saturated_adaptation_scale: float = quantity(
        1.0, "-", "Factor on the adaptation gain while a valve command is at its limit "
        "(0 freezes the estimate, 1 adapts as elsewhere)",
        "Karason & Annaswamy 1994; 1: pamsim, freezing (0) costs 0.6 % of the gait's RMSE "
        "and gains nothing on the square once adaptation_band holds the estimate", ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _no_step_shaping(self) -> AdaptiveParams:
        if self.sliding.step_acceleration_deg_s2 is not None and self.estimator != "torque":
            raise ValueError("sliding.step_acceleration_deg_s2: the adaptive controller "
                             "shapes steps with estimator = \"torque\" only (the tracking "
                             "estimate is taken against the reference as it is); set the "
                             "estimator, or leave step_acceleration_deg_s2 empty")
        return self

    @model_validator(mode="after")
    def _initial_payload_admissible(self) -> AdaptiveParams:
        if self.initial_payload_kg > self.max_payload_kg:
            raise ValueError(f"initial_payload_kg = {self.initial_payload_kg:g} kg exceeds "
                             f"max_payload_kg = {self.max_payload_kg:g} kg (the estimate is "
                             "projected onto [0, max_payload_kg])")
        return self


PARAMS = AdaptiveParams


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """Sliding mode with the payload estimate, then the estimate's gradient step.

    The step is skipped outside the adaptation band (``|s| >= band phi``) and scaled
    by the saturated factor while a valve command is at its limit.
    """
    estimate = state[ESTIMATE]
    s, angle, acceleration = sliding_command(reference, measurement, state, gains, model,
                                             estimate, command)
    if gains[TORQUE_ON] != 0.0:
        torque_estimate(measurement, state, gains, model)
        return
    if abs(s) >= gains[ADAPTATION_BAND] * gains[sliding_mode.PHI]:
        return  # reaching phase: the error is the transient's, not the payload's
    rate = gains[ADAPTATION]
    if abs(command[0]) >= COMMAND_LIMIT or abs(command[1]) >= COMMAND_LIMIT:
        rate *= gains[SATURATED_SCALE]
    length = model[SHANK_LENGTH]
    # the reference the sliding variable was taken against (the shaped one, if shaped)
    regressor = length * (model[GRAVITY] * math.sin(angle) + length * acceleration)
    estimate += rate * gains[sliding_mode.SAMPLE_PERIOD] * s * regressor
    state[ESTIMATE] = min(max(estimate, 0.0), gains[MAX_PAYLOAD])


@njit(cache=True, error_model="numpy")
def torque_estimate(measurement, state, gains, model):
    """One step of the torque estimator: the payload from the joint's equation of motion.

    The model's equation of motion, with the muscles' torque ``tau`` computed from the
    measured pressures, angle and rate by the plant's own force law (static law minus braid
    friction), is linear in the payload:

    ``tau - I theta'' - (m/2) g l sin(theta) + tau_ext = m_p (l^2 theta'' + g l sin(theta))``

    The acceleration is the measured rate's difference over a control period and the torque
    and ``sin(theta)`` their means over it (all three at the same half period), each then
    filtered by one first-order low-pass (cut-off ``estimate_filter_hz``), which smooths the
    difference's noise; the payload is the least-squares ratio of the two sides with
    exponential forgetting (memory ``estimate_memory_s``), its covariance bounded and the
    estimate projected onto ``[0, max_payload_kg]``.
    """
    theta, omega = measurement[0], measurement[1]
    eps1, eps2, rate1, rate2 = joint_kinematics(theta, omega, model)
    x = np.zeros(N_PLANT_STATES)
    x[P_FLEXOR], x[P_EXTENSOR] = measurement[2], measurement[3]
    f1, f2 = forces(x, model, eps1, eps2, rate1, rate2)
    tau = model[PULLEY_RADIUS] * (f1 - f2)
    sine = math.sin(theta)
    step, ts = gains[FILTER_STEP], gains[sliding_mode.SAMPLE_PERIOD]
    state[FILTERED_ACCELERATION] += step * ((omega - state[LAST_RATE]) / ts
                                            - state[FILTERED_ACCELERATION])
    state[FILTERED_TORQUE] += step * (0.5 * (tau + state[LAST_TORQUE]) - state[FILTERED_TORQUE])
    state[FILTERED_SINE] += step * (0.5 * (sine + state[LAST_SINE]) - state[FILTERED_SINE])
    state[LAST_RATE], state[LAST_TORQUE], state[LAST_SINE] = omega, tau, sine
    acceleration = state[FILTERED_ACCELERATION]
    length, g = model[SHANK_LENGTH], model[GRAVITY]
    y = (state[FILTERED_TORQUE] - model[INERTIA] * acceleration
         - 0.5 * model[SHANK_MASS] * g * length * state[FILTERED_SINE] + model[EXTERNAL_TORQUE])
    phi = length * length * acceleration + g * length * state[FILTERED_SINE]
    forget, p = gains[FORGETTING], state[COVARIANCE]
    gain = p * phi / (forget + phi * phi * p)
    estimate = state[ESTIMATE] + gain * (y - phi * state[ESTIMATE])
    state[COVARIANCE] = min((p - gain * phi * p) / forget, MAX_COVARIANCE)
    state[ESTIMATE] = min(max(estimate, 0.0), gains[MAX_PAYLOAD])


def pack(params: AdaptiveParams, plant=None) -> np.ndarray:
    """The sliding mode's gains, then gamma, the largest payload [kg], the adaptation
    band [-] and the factor under saturation [-]."""
    require_invertible(KIND, plant)
    ts = params.sliding.sample_period
    cutoff = 2.0 * math.pi * params.estimate_filter_hz
    return np.append(sliding_mode.pack(params.sliding),
                     [params.adaptation_rate, params.max_payload_kg, params.adaptation_band,
                      params.saturated_adaptation_scale,
                      1.0 if params.estimator == "torque" else 0.0,
                      1.0 - math.exp(-cutoff * ts), cutoff,
                      math.exp(-ts / params.estimate_memory_s)])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """The sliding mode's state, the payload estimate [kg], then the torque estimator's
    filters (at the sensors' first reading, the torque at the start's) and covariance."""
    torque = start_torque(measurement, plant)
    return np.concatenate([
        sliding_mode.initial_state(params.sliding, reference, measurement, plant),
        [params.initial_payload_kg, 0.0, torque, math.sin(float(measurement[0])),
         INITIAL_COVARIANCE, float(measurement[1]), torque, math.sin(float(measurement[0]))]])


def start_torque(measurement, plant) -> float:
    """The muscles' torque at the sensors' reading [N m] (the plant's force law)."""
    eps1, eps2, rate1, rate2 = joint_kinematics(float(measurement[0]), float(measurement[1]),
                                                plant)
    x = np.zeros(N_PLANT_STATES)
    x[P_FLEXOR], x[P_EXTENSOR] = measurement[2], measurement[3]
    f1, f2 = forces(x, plant, eps1, eps2, rate1, rate2)
    return float(plant[PULLEY_RADIUS] * (f1 - f2))
