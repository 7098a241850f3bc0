"""Gain-scheduled LQR: the state feedback of the knee's linearisations, around the model's
feedforward.

At ``schedule_points`` rest angles spread over ``[angle_low_deg, angle_high_deg]`` the knee
is linearised (:func:`pamsim.studies.analysis.linearise`, the co-contraction mode removed:
states angle, rate and the torque of the pressures, :meth:`~pamsim.studies.analysis.
Linearisation.motion_model`), held over the control period (zero-order hold), and given the
integral of the angle error as a fourth state; the discrete-time LQR gain of each point
minimises ``sum(x' Q x + u' R u)`` with Bryson's rule for the weights (each state and the
command divided by the largest value one accepts for it: ``angle_tolerance_deg``,
``rate_tolerance_deg_s``, ``torque_tolerance_Nm``, ``integral_tolerance_deg_s``, one full
valve command) [1]_, [2]_. One point is the plain LQR at the middle of the range.

At each control instant the gains are interpolated linearly at the reference's angle
(clamped to the range), and the command is

``u = w u_ff - K(r) [theta - r, omega - r', tau_p - tau_r, z]``

where ``u_ff`` is the model's feedforward (the command whose muscle-force rate follows
the reference, :func:`pamsim.controllers.inverse.five_three_command`, without its own
force loop), ``tau_p - tau_r`` the pressures' torque error (pulley radius times the
static-force difference at the measured pressures less the one the reference needs, both
at the reference's contractions: the linearisation's ``pressure_torque`` state), and
``z`` the integral of the angle error (held while the command saturates the way the error
pushes). ``feedforward_weight = 0`` leaves the LQR alone, a regulator with integral action.
On a pair of 3/3 valves the command is mirrored (``+u`` fills the flexor and vents the
extensor), as the PID drives it. The pressure sum the feedforward holds is the one
measured at the start.

:func:`schedule` gives the operating points, their discrete models, gains and closed-loop
poles (what ``pamsim analyse`` prints for an ``lqr`` scenario).

References
----------
.. [1] A. E. Bryson, Y.-C. Ho, *Applied Optimal Control*, Hemisphere, 1975 (ch. 5:
   the weights by the largest acceptable values).
.. [2] K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton University
   Press, 2021, ch. 7 (state feedback, integral action) and §8.5 (feedforward).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit
from pydantic import model_validator

from pamsim.controllers.inverse import (
    five_three_command,
    force_difference,
    measured_pressure_sum,
    require_invertible,
    static_gain,
)
from pamsim.params import Params, quantity
from pamsim.params.base import SampleRate
from pamsim.plants.knee import (
    EXTENSOR,
    FLEXOR,
    P_ATM,
    PAYLOAD,
    PULLEY_RADIUS,
    joint_kinematics,
)

KIND = "lqr"
#: Written for the knee (it linearises and inverts its model); one command, mirrored on a
#: pair of 3/3 valves.
PLANTS, COMMANDS_WRITTEN = ("knee",), 1
TUNABLE = ("angle_tolerance_deg", "torque_tolerance_Nm", "integral_tolerance_deg_s")
#: ``pack`` designs from the plant's parameter set, not only its packed vector.
PACK_TAKES_PLANT_PARAMS = True
SOURCE = "pamsim: Bryson's rule, chosen on the paper's sine and gait with the default knee"

# packed gains: header, then the points' angles, then their gains (4 each)
TS, FF_WEIGHT, U_MIN, U_MAX, N_POINTS = range(5)
HEADER = 5
N_FEEDBACK = 4
# state: the integral of the angle error [rad s], the pressure sum held [Pa]
INTEGRAL, PRESSURE_SUM = range(2)


class LQRParams(Params, SampleRate):
    """Gain-scheduled LQR of the knee's linearisations, around the model's feedforward."""

    kind: Literal["lqr"] = quantity(KIND, "-", "Controller",
                                    "Bryson & Ho 1975; Åström & Murray 2021, ch. 7")
    schedule_points: int = quantity(7, "-", "Rest angles the gains are designed at (1: one "
                                    "LQR at the middle of the range)", SOURCE, ge=1, le=41)
    angle_low_deg: float = quantity(-50.0, "deg", "Lowest design angle", SOURCE,
                                    ge=-170.0, le=170.0)
    angle_high_deg: float = quantity(50.0, "deg", "Highest design angle", SOURCE,
                                     ge=-170.0, le=170.0)
    angle_tolerance_deg: float = quantity(0.5, "deg", "Largest angle error accepted "
                                          "(Bryson's rule)", SOURCE, gt=0.0, le=90.0)
    rate_tolerance_deg_s: float = quantity(30.0, "deg/s", "Largest rate error accepted",
                                           SOURCE, gt=0.0, le=1.0e4)
    torque_tolerance_Nm: float = quantity(1.0, "N m", "Largest error of the pressures' "
                                          "torque accepted", SOURCE, gt=0.0, le=1.0e3)
    integral_tolerance_deg_s: float = quantity(0.5, "deg s", "Largest integral of the angle "
                                               "error accepted", SOURCE, gt=0.0, le=1.0e3)
    feedforward_weight: float = quantity(1.0, "-", "Weight of the model's feedforward "
                                         "(0: the LQR alone)", "pamsim", ge=0.0, le=2.0)
    mean_gauge_pressure_bar: float | None = quantity(
        None, "bar", "Mean gauge pressure of the muscles at the design points; empty for "
        "half the supply's gauge pressure", "the start's default", gt=0.0, le=20.0)
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "as the PID's: 1 kHz", ge=1.0, le=1.0e5)
    output_min: float = quantity(-1.0, "-", "Lower output limit (valve command)", "valve range",
                                 ge=-1.0, le=0.0)
    output_max: float = quantity(1.0, "-", "Upper output limit (valve command)", "valve range",
                                 ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _range(self):
        if self.schedule_points > 1 and not self.angle_high_deg > self.angle_low_deg:
            raise ValueError(f"angle_high_deg ({self.angle_high_deg:g}) must exceed "
                             f"angle_low_deg ({self.angle_low_deg:g}) for a schedule")
        return self


PARAMS = LQRParams


@dataclass(frozen=True)
class OperatingDesign:
    """One design point: the rest angle [rad], the discrete model ``x+ = A x + B u`` over
    ``theta, omega, pressure_torque, integral`` (rad, rad/s, N m, rad s), the gain ``K``
    (u = -K x) and the closed loop's poles (eigenvalues of ``A - B K``, in the z-plane)."""

    angle: float
    a: np.ndarray
    b: np.ndarray
    k: np.ndarray
    poles: np.ndarray
    period: float  # the control period [s]

    @property
    def s_poles(self) -> np.ndarray:
        """The poles as continuous-time ones [1/s] (``log(z) / Ts``)."""
        return np.log(self.poles.astype(complex)) / self.period


def design_angles(params: LQRParams) -> np.ndarray:
    """The design angles [rad]: evenly spread over the range, or its middle for one point."""
    low, high = math.radians(params.angle_low_deg), math.radians(params.angle_high_deg)
    if params.schedule_points == 1:
        return np.array([0.5 * (low + high)])
    angles = np.linspace(low, high, params.schedule_points)
    angles[np.abs(angles) < 1e-12] = 0.0  # the middle of a symmetric range: 0, not -6e-17
    return angles


def schedule(params: LQRParams, plant) -> list[OperatingDesign]:
    """The operating points of ``plant`` (a :class:`~pamsim.params.KneeParams`), their
    models and LQR gains.

    Raises
    ------
    ValueError
        If the knee has no rest state at a design angle (narrow the range), its valve a dead
        band or an opening lag (no linearisation at the closed centre, or a state the
        controller does not measure), or the LQR has no stabilising solution.
    """
    from scipy.linalg import expm, solve_discrete_are

    from pamsim.run.simulation import equilibrium_state
    from pamsim.studies import analysis

    if plant.valve.time_constant > 0.0:
        raise ValueError("controller kind 'lqr' feeds back angle, rate and pressures; a valve "
                         "with an opening lag (valve.bandwidth_hz set) has a state it does not "
                         "measure: leave bandwidth_hz empty (an ideal valve), or choose "
                         "another controller")
    from pamsim.params import BAR, StartParams

    ts = params.sample_period

    mean = (params.mean_gauge_pressure_bar * BAR if params.mean_gauge_pressure_bar is not None
            else StartParams().mean_gauge_pressure(plant))
    q = np.diag([1.0 / math.radians(params.angle_tolerance_deg) ** 2,
                 1.0 / math.radians(params.rate_tolerance_deg_s) ** 2,
                 1.0 / params.torque_tolerance_Nm ** 2,
                 1.0 / math.radians(params.integral_tolerance_deg_s) ** 2])
    r = np.array([[1.0]])
    designs = []
    for angle in design_angles(params):
        try:
            state = equilibrium_state(plant, float(angle), mean)
        except ValueError as error:
            raise ValueError(f"controller 'lqr': no rest state at the design angle "
                             f"{math.degrees(angle):.4g} deg ({error}); narrow "
                             "angle_low_deg .. angle_high_deg to the knee's reach") from None
        lin = analysis.linearise(plant, state, coulomb="sliding")
        a, b, _, names = lin.motion_model()
        assert names == ("theta", "omega", "pressure_torque"), names  # an ideal valve's
        b = b[:, 0] - b[:, 1] if plant.valve.layout == "3/3-pair" else b[:, 0]
        # zero-order hold of (A, b) over Ts, then the integral of the angle (forward Euler,
        # as the controller sums it)
        n = a.shape[0]
        block = np.zeros((n + 1, n + 1))
        block[:n, :n], block[:n, n] = a * ts, b * ts
        held = expm(block)
        ad = np.zeros((4, 4))
        ad[:3, :3] = held[:n, :n]
        ad[3, 0], ad[3, 3] = ts, 1.0
        bd = np.zeros((4, 1))
        bd[:3, 0] = held[:n, n]
        try:
            p = solve_discrete_are(ad, bd, q, r)
        except (np.linalg.LinAlgError, ValueError) as error:
            raise ValueError(f"controller 'lqr': no LQR solution at "
                             f"{math.degrees(angle):.4g} deg ({error})") from None
        k = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
        designs.append(OperatingDesign(float(angle), ad, bd, k[0].copy(),
                                       np.linalg.eigvals(ad - bd @ k), ts))
    return designs


def pack(params: LQRParams, plant=None, plant_params=None) -> np.ndarray:
    """``[Ts, w, u_min, u_max, n, angles..., K of each point (4 each)...]``, designed on
    ``plant_params`` (the controller's model of the knee)."""
    require_invertible(KIND, plant)
    if plant_params is None:
        raise ValueError("controller kind 'lqr' designs its gains from the knee's parameter "
                         "set: pack(params, packed_plant, plant_params=KneeParams(...))")
    designs = schedule(params, plant_params)
    head = [params.sample_period, params.feedforward_weight, params.output_min,
            params.output_max, float(len(designs))]
    return np.concatenate([head, [d.angle for d in designs],
                           np.concatenate([d.k for d in designs])])


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """No integral yet; the pressure sum to hold (the measured one) [Pa]."""
    return np.array([0.0, measured_pressure_sum(measurement, plant)])


@njit(cache=True, error_model="numpy")
def interpolated_gain(gains, angle, j):
    """Gain ``j`` of the schedule at ``angle`` [rad]: linear between the design points,
    clamped at the ends."""
    n = int(gains[N_POINTS])
    first = HEADER + n
    if n == 1 or angle <= gains[HEADER]:
        return gains[first + j]
    if angle >= gains[HEADER + n - 1]:
        return gains[first + N_FEEDBACK * (n - 1) + j]
    i = 0
    while gains[HEADER + i + 1] < angle:
        i += 1
    low, high = gains[HEADER + i], gains[HEADER + i + 1]
    w = (angle - low) / (high - low)
    return ((1.0 - w) * gains[first + N_FEEDBACK * i + j]
            + w * gains[first + N_FEEDBACK * (i + 1) + j])


@njit(cache=True, error_model="numpy")
def pressure_torque_error(reference, measurement, model, payload):
    """The pressures' torque less the one the reference needs [N m], at the reference's
    contractions: ``Rp (g1 (p1 - p_atm) - g2 (p2 - p_atm) - (f1 - f2)_needed)``."""
    eps1, eps2, _, _ = joint_kinematics(reference[0], reference[1], model)
    p_atm = model[P_ATM]
    force = (static_gain(model, FLEXOR, eps1) * (measurement[2] - p_atm)
             - static_gain(model, EXTENSOR, eps2) * (measurement[3] - p_atm))
    return model[PULLEY_RADIUS] * (force - force_difference(reference, model, payload))


@njit(cache=True, error_model="numpy")
def update(t, reference, measurement, state, gains, model, command):
    """The feedforward, less the scheduled state feedback (module docstring)."""
    ts = gains[TS]
    payload = model[PAYLOAD]
    error = measurement[0] - reference[0]
    feedforward = five_three_command(reference, measurement, model, payload, ts, 0.0)
    torque_error = pressure_torque_error(reference, measurement, model, payload)
    r = reference[0]
    unsaturated = (gains[FF_WEIGHT] * feedforward
                   - interpolated_gain(gains, r, 0) * error
                   - interpolated_gain(gains, r, 1) * (measurement[1] - reference[1])
                   - interpolated_gain(gains, r, 2) * torque_error
                   - interpolated_gain(gains, r, 3) * state[INTEGRAL])
    low, high = gains[U_MIN], gains[U_MAX]
    u = min(max(unsaturated, low), high)
    # the integral pushes u by -K[3] z: hold it while u is stuck on the side it pushes to
    k_integral = interpolated_gain(gains, r, 3)
    push = -k_integral * error
    if not ((unsaturated > high and push > 0.0) or (unsaturated < low and push < 0.0)):
        state[INTEGRAL] += ts * error
    command[0] = u
    if command.size > 1:
        command[1] = -u
