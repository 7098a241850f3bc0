"""Static force laws of a McKibben muscle that can be fitted to a measured force map.

Each law is a vectorised numpy function ``law(p_gauge, eps, radius, *parameters)``
of the gauge pressure ``p_gauge`` [Pa] and the contraction ratio
``eps = (l0 - L) / l0`` [-] (arrays that broadcast), the rest radius ``radius``
r0 [m] (given, not fitted) and the law's free parameters, in SI units. It returns
the tensile force [N], clamped at zero: a muscle cannot push, and where a law
predicts no tension (past its slack contraction, or at a gauge pressure <= 0) the
muscle is slack. A NaN input gives NaN, never a silent number.

:data:`STATIC_LAWS` maps a name to a :class:`StaticLaw`: the function, its free
parameters (unit, bounds, a one-line doc), starting points for the fit and its
references. :func:`get_law` looks a name up with a clear error.

Every coefficient that scales a force is written as a stress on the rest cross
section ``pi r0^2`` (Pa) or as a dimensionless gain, so the same starting points
and bounds suit a 5 mm and a 20 mm muscle, and no constant is tuned to any one
muscle: all of a law's muscle-specific numbers are its fitted parameters.

=========================  ===  ==================================================
name                       n    law
=========================  ===  ==================================================
``chou-hannaford``         1    ``pi r0^2 p [a (1 - eps)^2 - b]``
``tondu-lopez``            2    ``pi r0^2 p [a (1 - k eps)^2 - b]``
``tondu-lopez-elastic``    4    Tondu-Lopez minus ``pi r0^2 (s0 + s1 eps)``
``tondu-lopez-pressure-k`` 5    ``k(p) = k_inf + dk exp(-p / p_k)``, minus ``pi r0^2 s0``
``reynolds``               4    ``pi r0^2 [(s_F + g_F p) - (s_K + g_K p) eps]``
=========================  ===  ==================================================

with ``a = 3 / tan^2(alpha0)`` and ``b = 1 / sin^2(alpha0)``. The first two agree
exactly with :func:`pamsim.laws.muscle.tondu_lopez_force`, the law the simulator
runs. ``tondu-lopez-elastic`` and ``tondu-lopez-pressure-k`` contain Tondu-Lopez
(at ``s0 = s1 = 0``, resp. ``dk = s0 = 0``), so fitted from its optimum they never
fit a map worse than it; they are pamsim's own generalisations, said so in their
docstrings. ``reynolds`` is the static part of Reynolds et al. (2003).

References
----------
.. [1] C.-P. Chou, B. Hannaford, "Measurement and modeling of McKibben pneumatic
   artificial muscles", IEEE Trans. Robotics and Automation 12(1), 90-102, 1996.
.. [2] B. Tondu, P. Lopez, "Modeling and control of McKibben artificial muscle
   robot actuators", IEEE Control Systems Magazine 20(2), 15-38, 2000.
.. [3] D. B. Reynolds, D. W. Repperger, C. A. Phillips, G. Bandry, "Modeling the
   dynamic characteristics of pneumatic muscle", Annals of Biomedical
   Engineering 31(3), 310-317, 2003.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from pamsim.units import DEG  # noqa: E402

TONDU_LOPEZ_REFERENCE = ("B. Tondu, P. Lopez, Modeling and control of McKibben artificial muscle "
                         "robot actuators, IEEE Control Systems Magazine 20(2), 15-38, 2000")
CHOU_HANNAFORD_REFERENCE = ("C.-P. Chou, B. Hannaford, Measurement and modeling of McKibben "
                            "pneumatic artificial muscles, IEEE Trans. Robotics and Automation "
                            "12(1), 90-102, 1996")
REYNOLDS_REFERENCE = ("D. B. Reynolds, D. W. Repperger, C. A. Phillips, G. Bandry, Modeling the "
                      "dynamic characteristics of pneumatic muscle, Annals of Biomedical "
                      "Engineering 31(3), 310-317, 2003")


def _braid_coefficients(braid_angle: float) -> tuple[float, float]:
    """``a = 3 / tan^2(alpha0)`` and ``b = 1 / sin^2(alpha0)`` [-] of the braid angle [rad]."""
    return 3.0 / math.tan(braid_angle) ** 2, 1.0 / math.sin(braid_angle) ** 2


def _braid_shape(eps, a: float, b: float, correction_k) -> tuple[np.ndarray, np.ndarray]:
    """``1 - k eps`` and the shape factor ``a (1 - k eps)^2 - b`` [-] of Tondu-Lopez.

    The muscle is slack where either is <= 0: ``shape > 0`` with a positive
    shortening factor is exactly ``eps < eps_max = (1 - sqrt(b / a)) / k``; past the
    second root the quadratic would rise again, which no muscle does. The
    operations are those of :func:`pamsim.laws.muscle.tondu_lopez_force_from_coefficients`.
    """
    shortening = 1.0 - correction_k * np.asarray(eps, dtype=np.float64)
    return shortening, a * shortening * shortening - b


def _clamp(force: np.ndarray, slack: np.ndarray) -> np.ndarray:
    """Zero where ``slack`` is true or the force is negative; NaN passes through."""
    return np.where(slack | (force < 0.0), 0.0, force)


def tondu_lopez(p_gauge, eps, radius: float, braid_angle: float, correction_k: float) -> np.ndarray:
    """Tondu-Lopez static force, vectorised: ``F = pi r0^2 p [a (1 - k eps)^2 - b]``.

    Clamped at zero: the force is 0 at a gauge pressure <= 0 and from the slack
    contraction ``eps_max = (1 - sqrt(b / a)) / k`` on (past it the unclamped
    quadratic would rise again, which no muscle does). Computed with the same
    operations as :func:`pamsim.laws.muscle.tondu_lopez_force`, the law the
    simulator runs, so the two agree to a few ulps (a test checks 4 ulps: the compiled
    form may fuse multiply-adds).

    Parameters
    ----------
    p_gauge : array_like
        Gauge pressure [Pa].
    eps : array_like
        Contraction ratio ``(l0 - L) / l0`` [-].
    radius : float
        Rest radius r0 [m].
    braid_angle : float
        Initial braid angle alpha0 [rad], in (0, pi/2).
    correction_k : float
        Correction factor k [-] of the conical ends, > 0; 1 is Chou-Hannaford.

    Returns
    -------
    numpy.ndarray
        Tensile force [N], >= 0.

    References
    ----------
    B. Tondu, P. Lopez, IEEE Control Systems Magazine 20(2), 2000 (module References).
    """
    p = np.asarray(p_gauge, dtype=np.float64)
    a, b = _braid_coefficients(braid_angle)
    shortening, shape = _braid_shape(eps, a, b, correction_k)
    force = math.pi * radius**2 * p * shape
    return _clamp(force, (p <= 0.0) | (shortening <= 0.0) | (shape <= 0.0))


def chou_hannaford(p_gauge, eps, radius: float, braid_angle: float) -> np.ndarray:
    """Chou-Hannaford static force: :func:`tondu_lopez` with k = 1.

    ``F = pi r0^2 p [3 (1 - eps)^2 / tan^2(alpha0) - 1 / sin^2(alpha0)]``, the
    virtual work of an ideal cylindrical braid, clamped at zero.

    Parameters
    ----------
    p_gauge : array_like
        Gauge pressure [Pa].
    eps : array_like
        Contraction ratio [-].
    radius : float
        Rest radius r0 [m].
    braid_angle : float
        Initial braid angle alpha0 [rad].

    Returns
    -------
    numpy.ndarray
        Tensile force [N], >= 0.

    References
    ----------
    C.-P. Chou, B. Hannaford, IEEE Trans. Robotics and Automation 12(1), 1996
    (module References).
    """
    return tondu_lopez(p_gauge, eps, radius, braid_angle, 1.0)


def tondu_lopez_elastic(p_gauge, eps, radius: float, braid_angle: float, correction_k: float,
                        elastic_stress: float, elastic_stress_slope: float) -> np.ndarray:
    """Tondu-Lopez force minus an elastic term linear in contraction (pamsim's generalisation).

    ``F = pi r0^2 { p [a (1 - k eps)^2 - b] - (s0 + s1 eps) }``, clamped at zero,
    and zero at a gauge pressure <= 0 and from the Tondu-Lopez slack contraction on.

    The elastic term stands for the work the bladder (and, in a Festo muscle, the
    rubber the fibres are embedded in) absorbs as the muscle swells: a force that
    the pressure must overcome before the muscle pulls, written as a stress on the
    rest cross section. It makes the isobaric curves start at a threshold pressure
    ``p = (s0 + s1 eps) / (a (1 - k eps)^2 - b)``, which the pure Tondu-Lopez law
    (zero force only at zero pressure) cannot. This form is pamsim's own
    generalisation of Tondu-Lopez, not a law taken from a paper; at
    ``s0 = s1 = 0`` it is Tondu-Lopez.

    Parameters
    ----------
    p_gauge : array_like
        Gauge pressure [Pa].
    eps : array_like
        Contraction ratio [-].
    radius : float
        Rest radius r0 [m].
    braid_angle : float
        Initial braid angle alpha0 [rad].
    correction_k : float
        Tondu-Lopez correction factor k [-], > 0.
    elastic_stress : float
        Elastic stress s0 [Pa] at rest length (eps = 0), on ``pi r0^2``.
    elastic_stress_slope : float
        Change s1 [Pa] of the elastic stress per unit contraction.

    Returns
    -------
    numpy.ndarray
        Tensile force [N], >= 0.

    References
    ----------
    Built on Tondu and Lopez 2000 (module References); the elastic term is
    pamsim's addition.
    """
    p = np.asarray(p_gauge, dtype=np.float64)
    e = np.asarray(eps, dtype=np.float64)
    a, b = _braid_coefficients(braid_angle)
    shortening, shape = _braid_shape(e, a, b, correction_k)
    stress = p * shape - (elastic_stress + elastic_stress_slope * e)
    return _clamp(math.pi * radius**2 * stress, (p <= 0.0) | (shortening <= 0.0) | (shape <= 0.0))


def tondu_lopez_pressure_k(p_gauge, eps, radius: float, braid_angle: float,
                           correction_k_high: float, correction_k_excess: float,
                           correction_pressure: float, threshold_stress: float) -> np.ndarray:
    """Tondu-Lopez force, pressure-dependent k, threshold stress (pamsim's generalisation).

    ``F = pi r0^2 { p [a (1 - k(p) eps)^2 - b] - s0 }`` with
    ``k(p) = k_inf + dk exp(-p / p_k)``, clamped at zero, and zero at a gauge
    pressure <= 0 and from the slack contraction ``(1 - sqrt(b / a)) / k(p)`` on.

    The correction factor k of Tondu and Lopez accounts for the conical ends of a
    real muscle, which shorten its useful stroke; at low pressure the bladder's
    own stiffness keeps the muscle from swelling into its ideal shape and it goes
    slack at a smaller contraction, i.e. a larger k. ``dk`` (>= 0) is how much
    larger k is at zero pressure than at high pressure, ``p_k`` the pressure over
    which the excess decays. ``s0`` is a constant stress the pressure must first
    overcome (a threshold pressure ``s0 / (a - b)`` at rest length). The
    exponential form and the threshold are pamsim's own generalisation of
    Tondu-Lopez, not a law taken from a paper; at ``dk = s0 = 0`` it is
    Tondu-Lopez.

    Parameters
    ----------
    p_gauge : array_like
        Gauge pressure [Pa].
    eps : array_like
        Contraction ratio [-].
    radius : float
        Rest radius r0 [m].
    braid_angle : float
        Initial braid angle alpha0 [rad].
    correction_k_high : float
        Correction factor k_inf [-] at high pressure, > 0.
    correction_k_excess : float
        Excess dk [-] of k at zero pressure over k_inf, >= 0.
    correction_pressure : float
        Pressure scale p_k [Pa] of the decay of the excess, > 0.
    threshold_stress : float
        Threshold stress s0 [Pa] on ``pi r0^2``.

    Returns
    -------
    numpy.ndarray
        Tensile force [N], >= 0.

    References
    ----------
    Built on Tondu and Lopez 2000 (module References); the pressure dependence
    of k and the threshold are pamsim's additions.
    """
    p = np.asarray(p_gauge, dtype=np.float64)
    a, b = _braid_coefficients(braid_angle)
    k = correction_k_high + correction_k_excess * np.exp(-np.maximum(p, 0.0) / correction_pressure)
    shortening, shape = _braid_shape(eps, a, b, k)
    stress = p * shape - threshold_stress
    return _clamp(math.pi * radius**2 * stress, (p <= 0.0) | (shortening <= 0.0) | (shape <= 0.0))


def reynolds(p_gauge, eps, radius: float, force_stress: float, force_gain: float,
             stiffness_stress: float, stiffness_gain: float) -> np.ndarray:
    """Static part of the Reynolds et al. three-element model: a pressure-dependent spring.

    ``F = F_ce(p) - K(p) x`` with ``F_ce = F0 + F1 p`` and ``K = K0 + K1 p``
    (Reynolds et al. 2003, contractile element and spring in parallel; the damper
    does not act in a static test). Here the contraction is the ratio
    ``eps = x / l0`` and the coefficients are divided by the rest cross section,
    so that they do not depend on the muscle's size:
    ``F = pi r0^2 [(s_F + g_F p) - (s_K + g_K p) eps]``, i.e.
    ``F0 = pi r0^2 s_F``, ``F1 = pi r0^2 g_F``, ``K0 = pi r0^2 s_K / l0``,
    ``K1 = pi r0^2 g_K / l0``. Clamped at zero, and zero at a gauge pressure <= 0.

    Parameters
    ----------
    p_gauge : array_like
        Gauge pressure [Pa].
    eps : array_like
        Contraction ratio [-].
    radius : float
        Rest radius r0 [m].
    force_stress : float
        s_F [Pa]: the contractile force at zero pressure, on ``pi r0^2``.
    force_gain : float
        g_F [-]: the contractile force per unit pressure, on ``pi r0^2``.
    stiffness_stress : float
        s_K [Pa]: the stiffness at zero pressure, force per unit contraction on ``pi r0^2``.
    stiffness_gain : float
        g_K [-]: the stiffness per unit pressure, on ``pi r0^2``.

    Returns
    -------
    numpy.ndarray
        Tensile force [N], >= 0.

    References
    ----------
    D. B. Reynolds, D. W. Repperger, C. A. Phillips, G. Bandry, Annals of
    Biomedical Engineering 31(3), 2003 (module References): the spring and
    contractile elements of their model.
    """
    p = np.asarray(p_gauge, dtype=np.float64)
    e = np.asarray(eps, dtype=np.float64)
    stress = (force_stress + force_gain * p) - (stiffness_stress + stiffness_gain * p) * e
    return _clamp(math.pi * radius**2 * stress, p <= 0.0)


@dataclass(frozen=True)
class LawParameter:
    """One free parameter of a static law: SI unit, bounds for the fit, a one-line doc.

    ``display_unit`` and ``display_factor`` give the unit shown on a command line or
    a plot (``value * display_factor``), e.g. degrees for an angle kept in radians.
    """

    name: str
    unit: str
    doc: str
    lower: float
    upper: float
    display_unit: str = ""
    display_factor: float = 1.0

    def __post_init__(self):
        if not self.lower < self.upper:
            raise ValueError(f"parameter {self.name}: lower bound {self.lower} must be below "
                             f"upper bound {self.upper}")
        if not self.display_unit:
            object.__setattr__(self, "display_unit", self.unit)


@dataclass(frozen=True)
class StaticLaw:
    """A static force law for fitting: its function, free parameters, starting points, references.

    Attributes
    ----------
    name : str
        Registry name, e.g. ``"tondu-lopez"``.
    title : str
        One line for reports and plots.
    function : callable
        ``function(p_gauge, eps, radius, *parameters) -> force [N]`` (see the module).
    parameters : tuple of LawParameter
        The free parameters, in the order ``function`` takes them.
    starts : tuple of tuple of float
        Starting points of the fit [SI], each inside the bounds.
    references : str
        Where the law comes from (or that it is pamsim's own generalisation).
    from_tondu_lopez : callable or None
        ``from_tondu_lopez(braid_angle, correction_k) -> parameters`` for a law
        that contains Tondu-Lopez: the point of this law that *is* that
        Tondu-Lopez law, used as one more starting point, so that the fit never
        ends worse than the Tondu-Lopez fit.
    """

    name: str
    title: str
    function: Callable[..., np.ndarray]
    parameters: tuple[LawParameter, ...]
    starts: tuple[tuple[float, ...], ...]
    references: str
    from_tondu_lopez: Callable[[float, float], tuple[float, ...]] | None = None

    def __post_init__(self):
        lower, upper = self.lower, self.upper
        for start in self.starts:
            if len(start) != len(self.parameters):
                raise ValueError(f"law {self.name}: a start has {len(start)} values for "
                                 f"{len(self.parameters)} parameters")
            if not (np.all(lower <= np.asarray(start)) and np.all(np.asarray(start) <= upper)):
                raise ValueError(f"law {self.name}: start {start} is outside the bounds")

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the free parameters, in order."""
        return tuple(parameter.name for parameter in self.parameters)

    @property
    def n_parameters(self) -> int:
        """Number of free parameters."""
        return len(self.parameters)

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the free parameters [SI]."""
        return np.array([parameter.lower for parameter in self.parameters])

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the free parameters [SI]."""
        return np.array([parameter.upper for parameter in self.parameters])

    def force(self, p_gauge, eps, parameters, radius: float) -> np.ndarray:
        """Tensile force [N] at gauge pressure ``p_gauge`` [Pa] and contraction ``eps`` [-].

        Parameters
        ----------
        p_gauge, eps : array_like
            Gauge pressure [Pa] and contraction ratio [-], broadcast together.
        parameters : sequence of float
            The free parameters [SI], in the order of :attr:`parameters`.
        radius : float
            Rest radius r0 [m].
        """
        values = [float(value) for value in parameters]
        if len(values) != self.n_parameters:
            raise ValueError(f"law {self.name} takes {self.n_parameters} parameters "
                             f"({', '.join(self.names)}); got {len(values)}")
        return self.function(p_gauge, eps, radius, *values)


_BRAID_ANGLE = LawParameter("braid_angle", "rad", "Initial braid angle alpha0",
                            1.0 * DEG, 54.7 * DEG, "deg", 1.0 / DEG)
_CORRECTION_K = LawParameter("correction_k", "-", "Tondu-Lopez correction factor k of the ends",
                             0.2, 5.0)
_STRESS_BOUND = 2.0e6  # Pa, 20 bar on the rest cross section: beyond any pneumatic muscle
_SLOPE_BOUND = 1.0e8   # Pa per unit contraction

STATIC_LAWS = MappingProxyType({
    "chou-hannaford": StaticLaw(
        name="chou-hannaford",
        title="Chou-Hannaford (alpha0; k = 1)",
        function=chou_hannaford,
        parameters=(_BRAID_ANGLE,),
        starts=((15.0 * DEG,), (25.0 * DEG,), (35.0 * DEG,)),
        references=CHOU_HANNAFORD_REFERENCE,
    ),
    "tondu-lopez": StaticLaw(
        name="tondu-lopez",
        title="Tondu-Lopez (alpha0, k)",
        function=tondu_lopez,
        parameters=(_BRAID_ANGLE, _CORRECTION_K),
        starts=((20.0 * DEG, 1.0), (20.0 * DEG, 1.6), (30.0 * DEG, 1.0), (30.0 * DEG, 1.6)),
        references=TONDU_LOPEZ_REFERENCE,
    ),
    "tondu-lopez-elastic": StaticLaw(
        name="tondu-lopez-elastic",
        title="Tondu-Lopez minus elastic stress s0 + s1 eps",
        function=tondu_lopez_elastic,
        parameters=(
            _BRAID_ANGLE, _CORRECTION_K,
            LawParameter("elastic_stress", "Pa", "Elastic stress s0 at rest length, on pi r0^2",
                         -_STRESS_BOUND, _STRESS_BOUND),
            LawParameter("elastic_stress_slope", "Pa",
                         "Elastic stress s1 per unit contraction, on pi r0^2",
                         -_SLOPE_BOUND, _SLOPE_BOUND),
        ),
        starts=((20.0 * DEG, 1.2, 0.0, 0.0), (25.0 * DEG, 1.0, 1.0e5, 1.0e6)),
        references="pamsim's generalisation of " + TONDU_LOPEZ_REFERENCE,
        from_tondu_lopez=lambda braid_angle, k: (braid_angle, k, 0.0, 0.0),
    ),
    "tondu-lopez-pressure-k": StaticLaw(
        name="tondu-lopez-pressure-k",
        title="Tondu-Lopez, k(p) = k_inf + dk exp(-p/p_k), minus threshold stress s0",
        function=tondu_lopez_pressure_k,
        parameters=(
            _BRAID_ANGLE,
            LawParameter("correction_k_high", "-", "Correction factor k_inf at high pressure",
                         0.2, 5.0),
            LawParameter("correction_k_excess", "-", "Excess dk of k at zero pressure", 0.0, 50.0),
            LawParameter("correction_pressure", "Pa", "Pressure scale p_k of the excess of k",
                         1.0e3, 1.0e7, "bar", 1.0e-5),
            LawParameter("threshold_stress", "Pa", "Threshold stress s0, on pi r0^2",
                         -_STRESS_BOUND, _STRESS_BOUND),
        ),
        starts=((20.0 * DEG, 1.2, 0.0, 1.0e5, 0.0), (25.0 * DEG, 1.3, 5.0, 1.0e5, 1.0e5)),
        references="pamsim's generalisation of " + TONDU_LOPEZ_REFERENCE,
        from_tondu_lopez=lambda braid_angle, k: (braid_angle, k, 0.0, 1.0e5, 0.0),
    ),
    "reynolds": StaticLaw(
        name="reynolds",
        title="Reynolds et al. (F0 + F1 p) - (K0 + K1 p) eps",
        function=reynolds,
        parameters=(
            LawParameter("force_stress", "Pa", "Contractile force at zero pressure, on pi r0^2",
                         -_STRESS_BOUND, _STRESS_BOUND),
            LawParameter("force_gain", "-", "Contractile force per unit pressure, on pi r0^2",
                         -100.0, 100.0),
            LawParameter("stiffness_stress", "Pa",
                         "Stiffness at zero pressure (force per unit contraction), on pi r0^2",
                         -_SLOPE_BOUND, _SLOPE_BOUND),
            LawParameter("stiffness_gain", "-", "Stiffness per unit pressure, on pi r0^2",
                         -1000.0, 1000.0),
        ),
        # the slope of Tondu-Lopez at eps = 0 for alpha0 = 20 and 30 deg, k = 1.3
        starts=((0.0, 14.0, 0.0, 59.0), (0.0, 5.0, 0.0, 20.0)),
        references=REYNOLDS_REFERENCE + " (static part; coefficients on pi r0^2)",
        from_tondu_lopez=lambda braid_angle, k: _reynolds_tangent_to_tondu_lopez(braid_angle, k),
    ),
})
"""Name -> :class:`StaticLaw` of every law that ``pamsim fit-static`` can fit."""


def _reynolds_tangent_to_tondu_lopez(braid_angle: float, correction_k: float) -> tuple:
    """Reynolds parameters of the tangent at eps = 0 of a Tondu-Lopez law (a starting point)."""
    a, b = _braid_coefficients(braid_angle)
    return (0.0, a - b, 0.0, 2.0 * a * correction_k)


def get_law(name: str) -> StaticLaw:
    """The static law registered as ``name``.

    Raises
    ------
    ValueError
        If no law has that name; the message lists the names.
    """
    try:
        return STATIC_LAWS[name]
    except KeyError:
        raise ValueError(f"unknown static law {name!r}; choose one of: "
                         + ", ".join(STATIC_LAWS)) from None
