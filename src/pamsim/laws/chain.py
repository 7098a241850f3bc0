"""Equations of motion of a planar serial chain of rigid segments hanging from a fixed pivot.

``M(q) q'' + h(q, q') = tau``: the leg of an exoskeleton test bench, n = 1, 2 or 3
segments (thigh, shank, foot) joined by revolute joints (hip, knee, ankle), the hip
on a fixed base, gravity g along -y.

Conventions
-----------
- Plane (x, y), y up, the hip at the origin; angles counter-clockwise positive
  (about +z, out of the plane).
- Joint coordinates are relative angles: ``q[0]`` is the thigh's angle from hanging
  straight down, ``q[i]`` (i >= 1) segment i's angle relative to segment i - 1, so
  ``q = 0`` is the whole chain hanging straight down. Segment i's absolute angle is
  ``phi_i = q[0] + ... + q[i]`` and its unit vector, proximal to distal joint, is
  ``u_i = (sin phi_i, -cos phi_i)``.
- Segment i has length ``L_i`` (proximal to distal joint) [m], mass ``m_i`` [kg],
  centre of mass at ``c_i`` [m] from its proximal joint along ``u_i``, and moment of
  inertia ``I_i`` [kg m^2] about its centre of mass (out-of-plane axis). Joint i sits
  at ``o_i = sum_{k<i} L_k u_k`` and the centre of mass at ``p_i = o_i + c_i u_i``.
- ``tau[i]`` [N m] is the torque of joint i on segment i (and its reaction on
  segment i - 1; the hip's on the fixed base), counter-clockwise positive.
- The potential energy is zero at the pivot's height: ``V = g sum_i m_i p_i,y``.

Formulation
-----------
Lagrange's equations with the Jacobians of the centres of mass ([1]_ Ch. 7, whose
planar elbow manipulator is the case n = 2). A revolute joint j moves the centre of
mass of every segment i >= j with the velocity ``z x (p_i - o_j) q'_j`` ([1]_ Ch. 4,
the manipulator Jacobian), so the column j of its 2 x n Jacobian is

    ``J_i[:, j] = z x (p_i - o_j) = (-(p_i - o_j)_y, (p_i - o_j)_x)``  (j <= i, else 0),

and its angular velocity is ``phi'_i = sum_{j<=i} q'_j``. Then

    ``M_jl = sum_{i >= max(j, l)} (m_i J_i[:, j] . J_i[:, l] + I_i)``,
    ``h_j  = sum_{i >= j} J_i[:, j] . m_i (a_i + g y)``,
    ``a_i  = J_i' q' = -sum_{k<i} L_k phi'_k^2 u_k - c_i phi'_i^2 u_i``,

``a_i`` being the acceleration of centre of mass i at ``q'' = 0`` (centripetal, the
velocity-product terms). This ``J^T m (J q'' + J' q')`` form is the Lagrangian one
(``d/dt dT/dq' - dT/dq``, with ``dJ_i[:, j]/dq_k = dJ_i[:, k]/dq_j``) and the
projection of Newton-Euler's equations on the joint axes ([2]_ Ch. 3, 5); planar
rotation about a principal axis has no gyroscopic term. Inverse dynamics applies it
with ``q''``: ``tau_j = sum_{i>=j} (J_i[:, j] . m_i (pdd_i + g y) + I_i phi''_i)``.
Forward dynamics solves ``M q'' = tau - h`` by Cholesky (M is symmetric positive
definite for positive masses and inertias). For n = 2 the terms reduce to the
two-link closed form of [1]_ (with the hanging angle convention; 1-based there,
``q_1 = q[0]``, ``q_2 = q[1]``: gravity's terms ``g (m_1 c_1 + m_2 L_1) sin q_1 +
g m_2 c_2 sin(q_1 + q_2)`` and ``g m_2 c_2 sin(q_1 + q_2)``).

Each public function allocates its few small scratch arrays (positions and
accelerations, shape (n, 6); the n x n matrix of :func:`forward_dynamics_into`) once
per call, none inside its loops.

References
----------
.. [1] Spong, M. W., Hutchinson, S. and Vidyasagar, M. (2006), Robot Modeling and
   Control, Wiley, Ch. 4 (velocity kinematics, the Jacobian) and Ch. 7 (dynamics,
   Euler-Lagrange equations, the planar elbow manipulator).
.. [2] Featherstone, R. (2008), Rigid Body Dynamics Algorithms, Springer, Ch. 3
   (dynamics of rigid-body systems) and Ch. 5 (inverse dynamics).
.. [3] Winter, D. A. (2009), Biomechanics and Motor Control of Human Movement, 4th ed.,
   Wiley, Table 4.1 and Figure 4.1 (anthropometry, :func:`winter_segments`).
"""
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: Columns of the kinematics scratch array of :func:`_kinematics_into`.
_OX, _OY, _PX, _PY, _AX, _AY = 0, 1, 2, 3, 4, 5
_KIN_COLUMNS = 6


@njit(cache=True, error_model="numpy")
def _kinematics_into(q, qd, lengths, coms, kin):
    """Joint positions, centre-of-mass positions and velocity-product accelerations.

    Row i of ``kin`` (shape (n, 6)) receives ``(o_x, o_y, p_x, p_y, a_x, a_y)`` of
    segment i: its proximal joint ``o_i`` [m], its centre of mass ``p_i`` [m] and
    ``a_i = J_i' q'`` [m/s^2], the acceleration of ``p_i`` when ``q'' = 0``.
    """
    n = q.shape[0]
    phi = 0.0
    phid = 0.0
    ox = 0.0
    oy = 0.0
    aox = 0.0  # velocity-product acceleration of joint i
    aoy = 0.0
    for i in range(n):
        phi += q[i]
        phid += qd[i]
        ux = math.sin(phi)
        uy = -math.cos(phi)
        w2 = phid * phid
        kin[i, _OX] = ox
        kin[i, _OY] = oy
        kin[i, _PX] = ox + coms[i] * ux
        kin[i, _PY] = oy + coms[i] * uy
        kin[i, _AX] = aox - coms[i] * w2 * ux
        kin[i, _AY] = aoy - coms[i] * w2 * uy
        ox += lengths[i] * ux
        oy += lengths[i] * uy
        aox -= lengths[i] * w2 * ux
        aoy -= lengths[i] * w2 * uy


@njit(cache=True, error_model="numpy")
def _mass_matrix_from(kin, masses, inertias, M):
    """``M_jl = sum_{i>=max(j,l)} (m_i J_i[:, j] . J_i[:, l] + I_i)`` from :func:`_kinematics_into`.

    ``J_i[:, j] . J_i[:, l] = (p_i - o_j) . (p_i - o_l)`` (a rotation by 90 degrees
    keeps dot products).
    """
    n = masses.shape[0]
    for j in range(n):
        for l in range(j, n):
            total = 0.0
            for i in range(l, n):
                djx = kin[i, _PX] - kin[j, _OX]
                djy = kin[i, _PY] - kin[j, _OY]
                dlx = kin[i, _PX] - kin[l, _OX]
                dly = kin[i, _PY] - kin[l, _OY]
                total += masses[i] * (djx * dlx + djy * dly) + inertias[i]
            M[j, l] = total
            M[l, j] = total


@njit(cache=True, error_model="numpy")
def _generalized_forces(kin, qdd, masses, inertias, gravity, use_qdd, tau):
    """``tau_j = sum_{i>=j} (J_i[:, j] . m_i (pdd_i + g y) + I_i phi''_i)``.

    ``pdd_i = a_i + J_i q''`` and ``phi''_i = sum_{j<=i} q''_j`` if ``use_qdd``, else
    ``q'' = 0`` (``qdd`` is not read): then ``tau`` is the bias h.
    """
    n = masses.shape[0]
    for j in range(n):
        tau[j] = 0.0
    phidd = 0.0
    for i in range(n):
        # Newton's force on centre of mass i and Euler's torque about it (plus gravity's share).
        fx = kin[i, _AX]
        fy = kin[i, _AY] + gravity
        if use_qdd:
            phidd += qdd[i]
            for j in range(i + 1):  # J_i q''
                fx -= (kin[i, _PY] - kin[j, _OY]) * qdd[j]
                fy += (kin[i, _PX] - kin[j, _OX]) * qdd[j]
        fx *= masses[i]
        fy *= masses[i]
        torque = inertias[i] * phidd
        for j in range(i + 1):  # J_i^T f_i + j_i^T torque
            tau[j] += -(kin[i, _PY] - kin[j, _OY]) * fx + (kin[i, _PX] - kin[j, _OX]) * fy
            tau[j] += torque


@njit(cache=True, error_model="numpy")
def _cholesky_solve_inplace(A, b):
    """Solve ``A x = b`` for symmetric positive definite A by Cholesky, in place.

    The lower triangle of A is overwritten with the factor L (``A = L L^T``), b with x.
    """
    n = b.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):  # L y = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]


@njit(cache=True, error_model="numpy")
def mass_matrix_into(q, lengths, masses, coms, inertias, M):
    """Joint-space mass matrix M(q) of the chain [kg m^2], written into ``M``.

    Parameters
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad] (relative; see the module's conventions).
    lengths : ndarray, shape (n,)
        Segment lengths L_i, proximal to distal joint [m].
    masses : ndarray, shape (n,)
        Segment masses m_i [kg].
    coms : ndarray, shape (n,)
        Distances c_i of the centres of mass from the proximal joints [m].
    inertias : ndarray, shape (n,)
        Moments of inertia I_i about the centres of mass, out-of-plane axis [kg m^2].
    M : ndarray, shape (n, n)
        Output, symmetric positive definite.
    """
    kin = np.empty((q.shape[0], _KIN_COLUMNS))
    _kinematics_into(q, q, lengths, coms, kin)  # velocities unused: any array will do
    _mass_matrix_from(kin, masses, inertias, M)


@njit(cache=True, error_model="numpy")
def bias_into(q, qd, lengths, masses, coms, inertias, gravity, h):
    """Coriolis, centrifugal and gravity generalized forces h(q, q') [N m], into ``h``.

    ``M(q) q'' + h(q, q') = tau``; ``h`` is the torque that holds the chain at
    ``q'' = 0``. One segment: ``h = m g c sin(q)``.

    Parameters
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    qd : ndarray, shape (n,)
        Joint angular velocities [rad/s].
    lengths, masses, coms, inertias : ndarray, shape (n,)
        As in :func:`mass_matrix_into`.
    gravity : float
        g [m/s^2], along -y.
    h : ndarray, shape (n,)
        Output [N m].
    """
    kin = np.empty((q.shape[0], _KIN_COLUMNS))
    _kinematics_into(q, qd, lengths, coms, kin)
    _generalized_forces(kin, qd, masses, inertias, gravity, False, h)


@njit(cache=True, error_model="numpy")
def inverse_dynamics_into(q, qd, qdd, lengths, masses, coms, inertias, gravity, tau):
    """Joint torques ``tau = M(q) q'' + h(q, q')`` [N m] that give ``qdd``, into ``tau``.

    Computed in one pass (the accelerations of the centres of mass, then their
    forces projected on the joints), not by forming M.

    Parameters
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    qd : ndarray, shape (n,)
        Joint angular velocities [rad/s].
    qdd : ndarray, shape (n,)
        Joint angular accelerations [rad/s^2].
    lengths, masses, coms, inertias : ndarray, shape (n,)
        As in :func:`mass_matrix_into`.
    gravity : float
        g [m/s^2], along -y.
    tau : ndarray, shape (n,)
        Output [N m]; may not be ``qdd`` itself.
    """
    kin = np.empty((q.shape[0], _KIN_COLUMNS))
    _kinematics_into(q, qd, lengths, coms, kin)
    _generalized_forces(kin, qdd, masses, inertias, gravity, True, tau)


@njit(cache=True, error_model="numpy")
def forward_dynamics_into(q, qd, tau, lengths, masses, coms, inertias, gravity, qdd):
    """Joint accelerations ``q'' = M(q)^-1 (tau - h(q, q'))`` [rad/s^2], into ``qdd``.

    Parameters
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    qd : ndarray, shape (n,)
        Joint angular velocities [rad/s].
    tau : ndarray, shape (n,)
        Joint torques [N m] (see the module's conventions).
    lengths, masses, coms, inertias : ndarray, shape (n,)
        As in :func:`mass_matrix_into`.
    gravity : float
        g [m/s^2], along -y.
    qdd : ndarray, shape (n,)
        Output [rad/s^2]; may not be ``tau`` itself.
    """
    n = q.shape[0]
    kin = np.empty((n, _KIN_COLUMNS))
    M = np.empty((n, n))
    _kinematics_into(q, qd, lengths, coms, kin)
    _mass_matrix_from(kin, masses, inertias, M)
    _generalized_forces(kin, qd, masses, inertias, gravity, False, qdd)  # h, into qdd
    for i in range(n):
        qdd[i] = tau[i] - qdd[i]
    _cholesky_solve_inplace(M, qdd)


@njit(cache=True, error_model="numpy")
def energy(q, qd, lengths, masses, coms, inertias, gravity):
    """Kinetic plus potential energy of the chain [J], potential zero at the pivot's height.

    ``T = sum_i (m_i |p_i'|^2 + I_i phi'_i^2) / 2`` with ``p_i' = sum_{k<i} L_k phi'_k
    (cos phi_k, sin phi_k) + c_i phi'_i (cos phi_i, sin phi_i)``, ``V = g sum_i m_i p_i,y``
    (computed from the positions and velocities directly, not from M).

    Parameters
    ----------
    q : ndarray, shape (n,)
        Joint angles [rad].
    qd : ndarray, shape (n,)
        Joint angular velocities [rad/s].
    lengths, masses, coms, inertias : ndarray, shape (n,)
        As in :func:`mass_matrix_into`.
    gravity : float
        g [m/s^2], along -y.
    """
    n = q.shape[0]
    phi = 0.0
    phid = 0.0
    oy = 0.0  # height of joint i
    vox = 0.0  # velocity of joint i
    voy = 0.0
    total = 0.0
    for i in range(n):
        phi += q[i]
        phid += qd[i]
        s = math.sin(phi)
        c = math.cos(phi)
        vx = vox + coms[i] * phid * c
        vy = voy + coms[i] * phid * s
        py = oy - coms[i] * c
        total += 0.5 * (masses[i] * (vx * vx + vy * vy) + inertias[i] * phid * phid)
        total += masses[i] * gravity * py
        vox += lengths[i] * phid * c
        voy += lengths[i] * phid * s
        oy -= lengths[i] * c
    return total


# ---------------------------------------------------------------------------
# Anthropometry (plain Python)
# ---------------------------------------------------------------------------

#: Winter (2009) Table 4.1, per segment: (mass / body mass, centre of mass from the
#: proximal end / segment length, radius of gyration about the centre of mass /
#: segment length); and Figure 4.1 (Drillis and Contini): segment length / height.
#: Table 4.1's segments: thigh greater trochanter to femoral condyles, leg femoral
#: condyles to medial malleolus, foot lateral malleolus to head of metatarsal II.
WINTER_TABLE_4_1 = {
    "thigh": {"mass_fraction": 0.100, "com_fraction": 0.433, "gyration_fraction": 0.323,
              "length_fraction": 0.245},
    "shank": {"mass_fraction": 0.0465, "com_fraction": 0.433, "gyration_fraction": 0.302,
              "length_fraction": 0.246},
    "foot": {"mass_fraction": 0.0145, "com_fraction": 0.50, "gyration_fraction": 0.475,
             "length_fraction": 0.152},
}

SEGMENT_NAMES = ("thigh", "shank", "foot")


@dataclass(frozen=True)
class ChainSegments:
    """Parameters of a segment chain, proximal first, ready for the functions above.

    Attributes
    ----------
    names : tuple of str
        Segment names.
    lengths, masses, coms, inertias : ndarray, shape (n,)
        L_i [m], m_i [kg], c_i [m], I_i [kg m^2] (read-only float64 arrays).
    """

    names: tuple
    lengths: np.ndarray
    masses: np.ndarray
    coms: np.ndarray
    inertias: np.ndarray

    def first(self, n):
        """The chain of the first ``n`` segments (1: thigh, 2: thigh and shank)."""
        if not 1 <= n <= len(self.names):
            raise ValueError(f"n must be between 1 and {len(self.names)}, got {n}")
        return ChainSegments(self.names[:n], *(_frozen(a[:n]) for a in
                                               (self.lengths, self.masses, self.coms,
                                                self.inertias)))


def _frozen(values):
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


def winter_segments(body_mass_kg, height_m):
    """Thigh, shank and foot of a person from Winter's anthropometric table [3]_.

    Mass ``m = f_m M``, length ``L = f_L H``, centre of mass ``c = f_c L`` from the
    proximal joint, inertia about the centre of mass ``I = m (f_rho L)^2``, with the
    fractions of :data:`WINTER_TABLE_4_1`: Table 4.1 of Winter (2009) for f_m (thigh
    0.100, leg 0.0465, foot 0.0145), f_c (0.433, 0.433, 0.50) and f_rho (0.323,
    0.302, 0.475), Figure 4.1 (Drillis and Contini) for f_L: thigh (hip to knee)
    0.245, leg (knee to ankle) 0.246, foot 0.152.

    The foot: the planar segment runs from the ankle (its proximal joint) towards the
    toe, and its length is Figure 4.1's foot length, 0.152 H. That is a choice, and
    an approximation: 0.152 H is the heel-to-toe length, longer than the ankle-to-toe
    distance (Figure 4.1 gives no ankle-to-toe fraction), and Table 4.1's foot
    fractions (c = 0.50 L, rho = 0.475 L) are for a differently defined segment,
    lateral malleolus to the head of metatarsal II. Treat the foot's length, centre of
    mass and inertia as good to a few tens of percent; the thigh and shank fractions
    are the table's (their segments match hip-knee and knee-ankle). The table's
    fractions are quoted to three significant figures; the results carry no more.

    Parameters
    ----------
    body_mass_kg : float
        Body mass M [kg], positive.
    height_m : float
        Body height H [m], positive.

    Returns
    -------
    ChainSegments
        Thigh, shank, foot; pass ``.first(n)`` for a shorter chain.
    """
    if not (body_mass_kg > 0.0 and math.isfinite(body_mass_kg)):
        raise ValueError(f"body_mass_kg must be positive and finite, got {body_mass_kg}")
    if not (height_m > 0.0 and math.isfinite(height_m)):
        raise ValueError(f"height_m must be positive and finite, got {height_m}")
    rows = [WINTER_TABLE_4_1[name] for name in SEGMENT_NAMES]
    lengths = [r["length_fraction"] * height_m for r in rows]
    masses = [r["mass_fraction"] * body_mass_kg for r in rows]
    coms = [r["com_fraction"] * L for r, L in zip(rows, lengths)]
    inertias = [m * (r["gyration_fraction"] * L) ** 2 for r, m, L in zip(rows, masses, lengths)]
    return ChainSegments(SEGMENT_NAMES, _frozen(lengths), _frozen(masses), _frozen(coms),
                         _frozen(inertias))
