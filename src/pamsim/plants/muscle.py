"""One muscle's block of a packed plant vector, shared by every plant that has muscles.

:data:`MUSCLE` is the layout of one :class:`~pamsim.params.MuscleParams` (its fields,
then the constants derived from them); a plant composes one block per muscle and
reads it through the compiled functions below, given the block's first slot
``base``: :func:`derive_muscle` fills the derived slots, :func:`static_force` is the
static force law of the muscle (paper Eq. 2), :func:`muscle_force` adds the braid
friction (Eq. 3), and :func:`muscle_volume` / :func:`muscle_volume_rate` the braid
geometry (Eqs. 8-13).
"""
from __future__ import annotations

import math

from numba import njit

from pamsim.laws.geometry import (
    volume_coefficients,
    volume_from_coefficients,
    volume_rate_from_coefficients,
)
from pamsim.laws.muscle import (
    braid_coefficients,
    dynamic_force_from_static,
    friction_force,
    tondu_lopez_force_from_coefficients,
)
from pamsim.laws.static_compiled import (
    reynolds_force,
    tondu_lopez_elastic_force,
    tondu_lopez_pressure_k_force,
)
from pamsim.params import MuscleParams
from pamsim.plants.layout import Layout

#: One muscle's block: its fields, then what the right-hand side derives from them.
MUSCLE = Layout.of(MuscleParams, derived=(
    ("rest_area", "m^2", "pi r0^2"),
    ("tl_a", "-", "Tondu-Lopez a = 3 / tan^2(alpha0)"),
    ("tl_b", "-", "Tondu-Lopez b = 1 / sin^2(alpha0)"),
    ("volume_scale", "m^2", "pi r0^2 / sin^2(alpha0) of the braid volume"),
    ("cos2", "-", "cos^2(alpha0) of the braid volume"),
))

(REST_LENGTH, RADIUS, BRAID_ANGLE, CORRECTION_K, VISCOUS, COULOMB, RATE_WIDTH, REST_AREA, TL_A,
 TL_B, VOLUME_SCALE, COS2) = MUSCLE.get(
    "rest_length", "radius", "braid_angle", "correction_k", "viscous_friction_Ns",
    "coulomb_friction_N", "friction_rate_width_per_s", "rest_area", "tl_a", "tl_b",
    "volume_scale", "cos2")
(STATIC_LAW, ELASTIC_STRESS, ELASTIC_SLOPE, K_EXCESS, K_PRESSURE, THRESHOLD, FORCE_STRESS,
 FORCE_GAIN, STIFFNESS_STRESS, STIFFNESS_GAIN) = MUSCLE.get(
    "static_law", "elastic_stress", "elastic_stress_slope", "correction_k_excess",
    "correction_pressure", "threshold_stress", "force_stress", "force_gain", "stiffness_stress",
    "stiffness_gain")
#: Packed value of each static law in the ``static_law`` slot.
TONDU_LOPEZ, CHOU_HANNAFORD, ELASTIC, PRESSURE_K, REYNOLDS = (
    MUSCLE.choice("static_law", name) for name in (
        "tondu-lopez", "chou-hannaford", "tondu-lopez-elastic", "tondu-lopez-pressure-k",
        "reynolds"))


def derive_muscle(p, base: int) -> None:
    """Fill the derived slots of the muscle block starting at ``base`` (in place)."""
    p[base + REST_AREA] = math.pi * p[base + RADIUS] ** 2
    p[base + TL_A], p[base + TL_B] = braid_coefficients(p[base + BRAID_ANGLE])
    p[base + VOLUME_SCALE], p[base + COS2] = volume_coefficients(p[base + RADIUS],
                                                                 p[base + BRAID_ANGLE])


@njit(cache=True, error_model="numpy")
def static_force(p, base, p_gauge, eps):
    """Static force of the muscle whose block starts at ``base`` (paper Eq. 2) [N].

    Parameters
    ----------
    p : ndarray
        Packed plant vector.
    base : int
        First slot of the muscle's block.
    p_gauge : float
        Gauge pressure in the muscle [Pa].
    eps : float
        Contraction ratio [-].

    The law is the block's ``static_law`` (any law of
    :mod:`pamsim.laws.static_models`, compiled in :mod:`pamsim.laws.static_compiled`);
    Tondu-Lopez is evaluated exactly as it always was, first.
    """
    law = p[base + STATIC_LAW]
    if law == TONDU_LOPEZ:
        return tondu_lopez_force_from_coefficients(p_gauge, eps, p[base + REST_AREA],
                                                   p[base + TL_A], p[base + TL_B],
                                                   p[base + CORRECTION_K])
    area, a, b = p[base + REST_AREA], p[base + TL_A], p[base + TL_B]
    if law == CHOU_HANNAFORD:
        return tondu_lopez_force_from_coefficients(p_gauge, eps, area, a, b, 1.0)
    if law == ELASTIC:
        return tondu_lopez_elastic_force(p_gauge, eps, area, a, b, p[base + CORRECTION_K],
                                         p[base + ELASTIC_STRESS], p[base + ELASTIC_SLOPE])
    if law == PRESSURE_K:
        return tondu_lopez_pressure_k_force(p_gauge, eps, area, a, b, p[base + CORRECTION_K],
                                            p[base + K_EXCESS], p[base + K_PRESSURE],
                                            p[base + THRESHOLD])
    return reynolds_force(p_gauge, eps, area, p[base + FORCE_STRESS], p[base + FORCE_GAIN],
                          p[base + STIFFNESS_STRESS], p[base + STIFFNESS_GAIN])


@njit(cache=True, error_model="numpy", inline="always")
def tondu_lopez_static_force(p, base, p_gauge, eps):
    """:func:`static_force` for a block known to hold the Tondu-Lopez law (no dispatch).

    Plants pass it where every muscle is Tondu-Lopez (the paper's law), so that the
    compiled right-hand side does not pay for choosing the law at each call.
    """
    return tondu_lopez_force_from_coefficients(p_gauge, eps, p[base + REST_AREA], p[base + TL_A],
                                               p[base + TL_B], p[base + CORRECTION_K])


def tondu_lopez_only(p, bases) -> bool:
    """Whether every muscle block (first slots ``bases``) holds the Tondu-Lopez law."""
    return all(p[base + STATIC_LAW] == TONDU_LOPEZ for base in bases)


def linear_in_pressure(p, base: int) -> bool:
    """Whether the block's static law is proportional to the gauge pressure (f = g(eps) p)."""
    return p[base + STATIC_LAW] in (TONDU_LOPEZ, CHOU_HANNAFORD)


@njit(cache=True, error_model="numpy")
def friction(p, base, eps_rate):
    """Braid friction of the muscle at contraction rate ``eps_rate`` [1/s] (Eq. 3) [N]."""
    return friction_force(eps_rate, p[base + VISCOUS], p[base + COULOMB], p[base + RATE_WIDTH])


@njit(cache=True, error_model="numpy")
def muscle_force(p, base, p_gauge, eps, eps_rate):
    """Tensile force of the moving muscle: static force minus friction (Eq. 3) [N]."""
    return dynamic_force_from_static(static_force(p, base, p_gauge, eps),
                                     friction(p, base, eps_rate))


@njit(cache=True, error_model="numpy")
def muscle_volume(p, base, eps):
    """Volume of the muscle at contraction ``eps`` (braid geometry) [m^3]."""
    return volume_from_coefficients(eps, p[base + VOLUME_SCALE], p[base + COS2],
                                    p[base + REST_LENGTH])


@njit(cache=True, error_model="numpy")
def muscle_volume_rate(p, base, eps, eps_rate):
    """dV/dt of the muscle at contraction ``eps`` and rate ``eps_rate`` [m^3/s]."""
    return volume_rate_from_coefficients(eps, eps_rate, p[base + VOLUME_SCALE], p[base + COS2],
                                         p[base + REST_LENGTH])
