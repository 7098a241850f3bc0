"""Compiled (scalar, numba) forms of the static force laws that ``pamsim fit-static`` fits.

The vectorised laws of :mod:`pamsim.laws.static_models` are what the fit
evaluates over a force map; the plants evaluate the same laws, one muscle at one
state, with these functions, so a fitted law drives a simulation. Each takes the
gauge pressure ``p_gauge`` [Pa], the contraction ratio ``eps`` [-], the rest cross
section ``rest_area = pi r0^2`` [m^2] and the law's coefficients in SI (the braid
coefficients ``a = 3 / tan^2(alpha0)``, ``b = 1 / sin^2(alpha0)`` precomputed), and
returns the tensile force [N], clamped at zero where the muscle is slack, with the
operations of its vectorised form (a test checks that they agree to 4 ulps).
Tondu-Lopez and Chou-Hannaford are
:func:`pamsim.laws.muscle.tondu_lopez_force_from_coefficients`.

References
----------
.. [1] B. Tondu, P. Lopez, "Modeling and control of McKibben artificial muscle robot
   actuators", IEEE Control Systems Magazine 20(2), 15-38, 2000.
.. [2] D. B. Reynolds, D. W. Repperger, C. A. Phillips, G. Bandry, "Modeling the dynamic
   characteristics of pneumatic muscle", Annals of Biomedical Engineering 31(3),
   310-317, 2003.
"""
import math

from numba import njit


@njit(cache=True, error_model="numpy")
def tondu_lopez_elastic_force(p_gauge, eps, rest_area, a, b, correction_k, elastic_stress,
                              elastic_stress_slope):
    """``pi r0^2 {p [a (1 - k eps)^2 - b] - (s0 + s1 eps)}``, clamped at zero [N].

    Zero at a gauge pressure <= 0 and from the Tondu-Lopez slack contraction on
    (:func:`pamsim.laws.static_models.tondu_lopez_elastic`, pamsim's generalisation
    of Tondu and Lopez [1]_). ``elastic_stress`` s0 and ``elastic_stress_slope`` s1
    are in Pa.
    """
    if p_gauge <= 0.0:
        return 0.0
    shortening = 1.0 - correction_k * eps
    if shortening <= 0.0:
        return 0.0
    shape = a * shortening * shortening - b
    if shape <= 0.0:
        return 0.0
    force = rest_area * (p_gauge * shape - (elastic_stress + elastic_stress_slope * eps))
    return force if force > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def tondu_lopez_pressure_k_force(p_gauge, eps, rest_area, a, b, correction_k_high,
                                 correction_k_excess, correction_pressure, threshold_stress):
    """``pi r0^2 {p [a (1 - k(p) eps)^2 - b] - s0}``, ``k(p) = k_inf + dk exp(-p / p_k)`` [N].

    Clamped at zero, and zero at a gauge pressure <= 0 and from the slack
    contraction ``(1 - sqrt(b / a)) / k(p)`` on
    (:func:`pamsim.laws.static_models.tondu_lopez_pressure_k`, pamsim's
    generalisation of Tondu and Lopez [1]_). ``correction_pressure`` p_k and
    ``threshold_stress`` s0 are in Pa.
    """
    if p_gauge <= 0.0:
        return 0.0
    k = correction_k_high + correction_k_excess * math.exp(-p_gauge / correction_pressure)
    shortening = 1.0 - k * eps
    if shortening <= 0.0:
        return 0.0
    shape = a * shortening * shortening - b
    if shape <= 0.0:
        return 0.0
    force = rest_area * (p_gauge * shape - threshold_stress)
    return force if force > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def reynolds_force(p_gauge, eps, rest_area, force_stress, force_gain, stiffness_stress,
                   stiffness_gain):
    """``pi r0^2 [(s_F + g_F p) - (s_K + g_K p) eps]``, clamped at zero [N].

    The static part of Reynolds et al. [2]_ with its coefficients on the rest cross
    section (:func:`pamsim.laws.static_models.reynolds`); zero at a gauge pressure
    <= 0. ``force_stress`` s_F and ``stiffness_stress`` s_K are in Pa.
    """
    if p_gauge <= 0.0:
        return 0.0
    force = rest_area * ((force_stress + force_gain * p_gauge)
                         - (stiffness_stress + stiffness_gain * p_gauge) * eps)
    return force if force > 0.0 else 0.0
