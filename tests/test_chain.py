"""Tests of the planar segment chain's mechanics (:mod:`pamsim.laws.chain`).

Against hand-computed values (a compound pendulum, the two-link arm's closed form,
energies of simple poses), invariants (symmetry and positive definiteness of M,
forward and inverse dynamics, power balance, energy conservation of a passive swing)
and MuJoCo as an independent oracle (accelerations, mass matrix, bias forces,
energies and a 10 s passive swing of the same chain built in MJCF).

Mapping to MuJoCo: pamsim's plane (x, y), y up, is MuJoCo's (x, z), z up, gravity
along -z; pamsim's counter-clockwise axis, +z = x cross y, is then x cross z = -y, so
every hinge has ``axis="0 -1 0"`` and MuJoCo's ``qpos`` equals pamsim's ``q``
(asserted on the centres of mass, :func:`test_mujoco_qpos_is_pamsim_q`).
"""
import math

import numpy as np
import pytest
from numba import njit

from pamsim.laws.chain import (
    WINTER_TABLE_4_1,
    bias_into,
    energy,
    forward_dynamics_into,
    inverse_dynamics_into,
    mass_matrix_into,
    winter_segments,
)

try:  # the oracle of the MuJoCo tests (the "test" extra); the others run without it
    import mujoco
except ImportError:  # pragma: no cover - the test extra installs it
    mujoco = None
needs_mujoco = pytest.mark.skipif(mujoco is None, reason="needs mujoco (pip install .[test])")

G = 9.81  # m/s^2
RTOL = 1e-9
SWING_SECONDS = 10.0
#: RK4 step of the passive swings [s]. Measured energy drift over the 10 s swing, relative
#: to the swing's energy: 1.8e-10 at 1e-3 s, 9e-12 at 5e-4 s, 2e-13 at 2e-4 s.
SWING_DT = 5e-4


def leg(n=3):
    """A 75 kg, 1.75 m person's leg (Winter's table), first n segments, as writable arrays."""
    s = winter_segments(75.0, 1.75).first(n)
    return tuple(np.array(a) for a in (s.lengths, s.masses, s.coms, s.inertias))


def random_chain(rng, n):
    """Segment parameters of no particular person (centre of mass anywhere on the segment)."""
    lengths = rng.uniform(0.1, 0.6, n)
    masses = rng.uniform(0.5, 10.0, n)
    coms = lengths * rng.uniform(0.1, 0.9, n)
    inertias = masses * (lengths * rng.uniform(0.1, 0.5, n)) ** 2
    return lengths, masses, coms, inertias


def random_state(rng, n):
    return rng.uniform(-math.pi, math.pi, n), rng.uniform(-5.0, 5.0, n)


def mass_matrix(q, chain):
    M = np.empty((q.size, q.size))
    mass_matrix_into(q, *chain, M)
    return M


def bias(q, qd, chain, gravity=G):
    h = np.empty(q.size)
    bias_into(q, qd, *chain, gravity, h)
    return h


def forward(q, qd, tau, chain, gravity=G):
    qdd = np.empty(q.size)
    forward_dynamics_into(q, qd, tau, *chain, gravity, qdd)
    return qdd


def inverse(q, qd, qdd, chain, gravity=G):
    tau = np.empty(q.size)
    inverse_dynamics_into(q, qd, qdd, *chain, gravity, tau)
    return tau


def relative_error(actual, expected):
    """Largest difference over the largest expected magnitude."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    return float(np.max(np.abs(actual - expected)) / np.max(np.abs(expected)))


# ---------------------------------------------------------------------------
# Hand-computed values and closed forms
# ---------------------------------------------------------------------------


def test_one_segment_is_a_compound_pendulum():
    rng = np.random.default_rng(1)
    for _ in range(5):
        chain = random_chain(rng, 1)
        L, m, c, inertia = (float(a[0]) for a in chain)
        q, qd = random_state(rng, 1)
        assert mass_matrix(q, chain)[0, 0] == pytest.approx(inertia + m * c * c, rel=1e-14)
        # h = m g c sin(q): no velocity term for a single segment.
        assert bias(q, qd, chain)[0] == pytest.approx(m * G * c * math.sin(q[0]), rel=1e-13)
        tau = np.array([rng.uniform(-5.0, 5.0)])
        expected = (tau[0] - m * G * c * math.sin(q[0])) / (inertia + m * c * c)
        assert forward(q, qd, tau, chain)[0] == pytest.approx(expected, rel=1e-13)
        total = 0.5 * (inertia + m * c * c) * qd[0] ** 2 - m * G * c * math.cos(q[0])
        assert energy(q, qd, *chain, G) == pytest.approx(total, rel=1e-13)


def test_one_segment_numbers_worked_by_hand():
    # L = 0.4 m, m = 2 kg, c = 0.2 m, I = 0.03 kg m^2, held horizontal (q = pi/2):
    # M = 0.03 + 2 * 0.04 = 0.11 kg m^2, h = 2 * 9.81 * 0.2 = 3.924 N m, and with
    # tau = 0: q'' = -3.924 / 0.11 = -35.672727... rad/s^2.
    chain = (np.array([0.4]), np.array([2.0]), np.array([0.2]), np.array([0.03]))
    q, qd = np.array([math.pi / 2]), np.array([0.0])
    assert mass_matrix(q, chain)[0, 0] == pytest.approx(0.11, rel=1e-15)
    assert bias(q, qd, chain)[0] == pytest.approx(3.924, rel=1e-15)
    assert forward(q, qd, np.zeros(1), chain)[0] == pytest.approx(-35.67272727272727, rel=1e-14)
    # Potential at the pivot's height: zero when horizontal, -m g c hanging down.
    assert energy(q, qd, *chain, G) == pytest.approx(0.0, abs=1e-15)
    assert energy(np.zeros(1), qd, *chain, G) == pytest.approx(-3.924, rel=1e-15)


def two_link_closed_form(q, qd, chain):
    """The two-link planar arm (Spong et al. 2006, Ch. 7) with the hanging convention."""
    (L1, _), (m1, m2), (c1, c2), (I1, I2) = (tuple(float(x) for x in a) for a in chain)
    q1, q2 = q
    qd1, qd2 = qd
    M11 = I1 + I2 + m1 * c1**2 + m2 * (L1**2 + c2**2 + 2 * L1 * c2 * math.cos(q2))
    M12 = I2 + m2 * (c2**2 + L1 * c2 * math.cos(q2))
    M22 = I2 + m2 * c2**2
    k = m2 * L1 * c2 * math.sin(q2)
    h1 = -k * (2 * qd1 * qd2 + qd2**2) + G * ((m1 * c1 + m2 * L1) * math.sin(q1)
                                              + m2 * c2 * math.sin(q1 + q2))
    h2 = k * qd1**2 + G * m2 * c2 * math.sin(q1 + q2)
    return np.array([[M11, M12], [M12, M22]]), np.array([h1, h2])


def test_two_segments_match_the_two_link_arm_closed_form():
    rng = np.random.default_rng(2)
    for _ in range(10):
        chain = random_chain(rng, 2)
        q, qd = random_state(rng, 2)
        M_ref, h_ref = two_link_closed_form(q, qd, chain)
        assert relative_error(mass_matrix(q, chain), M_ref) < 1e-14
        assert relative_error(bias(q, qd, chain), h_ref) < 1e-13
        # Velocity terms alone (no gravity) and gravity alone (at rest).
        _, h_grav = two_link_closed_form(q, np.zeros(2), chain)
        assert relative_error(bias(q, qd, chain, 0.0), h_ref - h_grav) < 1e-13
        assert relative_error(bias(q, np.zeros(2), chain), h_grav) < 1e-14


def test_energies_of_simple_poses():
    chain = leg(3)
    L, m, c, inertia = chain
    # Hanging at rest: every centre of mass below the pivot by sum_{k<i} L_k + c_i.
    depths = np.concatenate(([0.0], np.cumsum(L)[:-1])) + c
    rest = energy(np.zeros(3), np.zeros(3), *chain, G)
    assert rest == pytest.approx(-G * float(np.sum(m * depths)), rel=1e-14)
    # Held straight out horizontally, spinning rigidly about the hip at omega:
    # no potential, T = omega^2 / 2 * sum (I_i + m_i d_i^2).
    omega = 1.7
    spin = energy(np.array([math.pi / 2, 0.0, 0.0]), np.array([omega, 0.0, 0.0]), *chain, G)
    assert spin == pytest.approx(0.5 * omega**2 * float(np.sum(inertia + m * depths**2)),
                                 rel=1e-14)
    # ... which is q'^T M q' / 2 with M from the Jacobians.
    M = mass_matrix(np.array([math.pi / 2, 0.0, 0.0]), chain)
    assert spin == pytest.approx(0.5 * omega**2 * M[0, 0], rel=1e-14)


# ---------------------------------------------------------------------------
# Invariants
# ---------------------------------------------------------------------------


def test_mass_matrix_is_symmetric_positive_definite_and_kinetic_energy():
    rng = np.random.default_rng(3)
    for _ in range(20):
        chain = random_chain(rng, 3)
        q, qd = random_state(rng, 3)
        M = mass_matrix(q, chain)
        assert np.array_equal(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0.0)
        np.linalg.cholesky(M)
        kinetic = energy(q, qd, *chain, 0.0)  # no gravity: kinetic energy alone
        assert kinetic == pytest.approx(0.5 * qd @ M @ qd, rel=1e-13)
        # Without gravity M does not depend on the hip angle (a rotation of the whole chain).
        q_turned = q + np.array([rng.uniform(-3.0, 3.0), 0.0, 0.0])
        assert relative_error(mass_matrix(q_turned, chain), M) < 1e-14


def test_bias_limits():
    rng = np.random.default_rng(4)
    chain = random_chain(rng, 3)
    q, qd = random_state(rng, 3)
    # At rest without gravity nothing is needed; hanging straight down at rest neither.
    assert np.all(bias(q, np.zeros(3), chain, 0.0) == 0.0)
    assert np.all(np.abs(bias(np.zeros(3), np.zeros(3), chain)) < 1e-15)
    # The velocity terms are quadratic in q'.
    vel = bias(q, qd, chain, 0.0)
    assert relative_error(bias(q, 3.0 * qd, chain, 0.0), 9.0 * vel) < 1e-14
    assert relative_error(bias(q, -qd, chain, 0.0), vel) < 1e-14
    # Gravity's terms are linear in g.
    grav = bias(q, np.zeros(3), chain)
    assert relative_error(bias(q, np.zeros(3), chain, 2.0 * G), 2.0 * grav) < 1e-14


def test_a_massless_foot_leaves_thigh_and_shank_unchanged():
    rng = np.random.default_rng(5)
    chain3 = random_chain(rng, 3)
    chain3[1][2] = 0.0  # foot mass
    chain3[3][2] = 0.0  # foot inertia
    chain2 = tuple(a[:2].copy() for a in chain3)
    q, qd = random_state(rng, 3)
    assert relative_error(mass_matrix(q, chain3)[:2, :2], mass_matrix(q[:2], chain2)) < 1e-14
    assert np.all(mass_matrix(q, chain3)[2, :] == 0.0)
    assert relative_error(bias(q, qd, chain3)[:2], bias(q[:2], qd[:2], chain2)) < 1e-14
    assert energy(q, qd, *chain3, G) == pytest.approx(energy(q[:2], qd[:2], *chain2, G),
                                                      rel=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_forward_and_inverse_dynamics_round_trip(n):
    rng = np.random.default_rng(6 + n)
    for _ in range(10):
        chain = random_chain(rng, n)
        q, qd = random_state(rng, n)
        tau = rng.uniform(-20.0, 20.0, n)
        qdd = forward(q, qd, tau, chain)
        assert relative_error(inverse(q, qd, qdd, chain), tau) < 1e-12
        # Inverse dynamics in one pass equals M q'' + h from the matrix and the bias.
        qdd = rng.uniform(-50.0, 50.0, n)
        direct = inverse(q, qd, qdd, chain)
        assert relative_error(direct, mass_matrix(q, chain) @ qdd + bias(q, qd, chain)) < 1e-13
        assert relative_error(forward(q, qd, direct, chain), qdd) < 1e-12
        # ... and the bias is inverse dynamics at q'' = 0.
        assert np.array_equal(inverse(q, qd, np.zeros(n), chain), bias(q, qd, chain))


def test_power_balance():
    """dE/dt = q'^T tau along the motion (h's velocity terms do no work)."""
    rng = np.random.default_rng(9)
    chain = random_chain(rng, 3)
    for _ in range(5):
        q, qd = random_state(rng, 3)
        tau = rng.uniform(-20.0, 20.0, 3)
        qdd = forward(q, qd, tau, chain)
        eps = 1e-5
        rate = (energy(q + eps * qd, qd + eps * qdd, *chain, G)
                - energy(q - eps * qd, qd - eps * qdd, *chain, G)) / (2 * eps)
        assert rate == pytest.approx(qd @ tau, rel=1e-6, abs=1e-6)


@njit
def rk4_passive_swing(q0, qd0, dt, steps, lengths, masses, coms, inertias, gravity):
    """Classical RK4 with tau = 0; the states ``(q, q')`` after every step, ``(steps + 1, 2n)``.

    Written with loops (numba compiles array expressions slowly)."""
    n = q0.shape[0]
    tau = np.zeros(n)
    x = np.empty((4, 2 * n))  # the four stages' states (q, q')
    k = np.empty((4, 2 * n))  # and their derivatives (q', q'')
    weights = (1.0, 2.0, 2.0, 1.0)
    out = np.empty((steps + 1, 2 * n))
    for i in range(n):
        out[0, i] = q0[i]
        out[0, n + i] = qd0[i]
    for s in range(steps):
        for stage in range(4):
            fraction = 0.0 if stage == 0 else (0.5 if stage < 3 else 1.0)
            for i in range(2 * n):
                x[stage, i] = out[s, i] + (fraction * dt * k[stage - 1, i] if stage else 0.0)
            for i in range(n):
                k[stage, i] = x[stage, n + i]
            forward_dynamics_into(x[stage, :n], x[stage, n:], tau, lengths, masses, coms,
                                  inertias, gravity, k[stage, n:])
        for i in range(2 * n):
            total = 0.0
            for stage in range(4):
                total += weights[stage] * k[stage, i]
            out[s + 1, i] = out[s, i] + dt / 6.0 * total
    return out


#: Start of the passive swings: thigh forward, knee bent, all three joints moving (the
#: ankle swings through about +/-1.45 rad). The light foot on the heavy leg makes the
#: chain chaotic at higher energies (a start of (0.9, -1.2, 0.6) rad, (1.5, -2, 3) rad/s
#: amplifies a 1e-12 rad perturbation 2e4 times in 10 s, whirling the foot round); from
#: this start the amplification stays below 10, so comparing two integrators compares
#: their dynamics, not their rounding errors magnified.
SWING_Q0 = np.array([0.3, -0.4, 0.2])  # rad
SWING_QD0 = np.array([0.5, -0.5, 0.5])  # rad/s


@pytest.fixture(scope="module")
def leg_swing():
    """Our RK4's 10 s passive swing of the 3-segment leg, every step."""
    chain = leg(3)
    steps = round(SWING_SECONDS / SWING_DT)
    return rk4_passive_swing(SWING_Q0, SWING_QD0, SWING_DT, steps, *chain, G)


def test_energy_is_conserved_on_a_passive_swing(leg_swing):
    """10 s, tau = 0, RK4 at 5e-4 s: the energy drifts by less than 1e-9 of the swing's
    energy above the hanging rest (a stricter scale than |E|, whose zero is arbitrary)."""
    chain = leg(3)
    n = 3
    energies = np.array([energy(x[:n], x[n:], *chain, G) for x in leg_swing[::50]])
    rest = energy(np.zeros(n), np.zeros(n), *chain, G)
    swing = energies[0] - rest
    assert swing > 1.5  # J: a real swing, not a twitch
    assert np.max(np.abs(energies - energies[0])) < 1e-9 * swing
    assert np.max(np.abs(leg_swing[:, :n])) > 1.0  # the joints really move


# ---------------------------------------------------------------------------
# MuJoCo as the oracle
# ---------------------------------------------------------------------------


def chain_mjcf(chain, gravity=G, timestep=SWING_DT):
    """The chain in MJCF: hinges about -y, centres of mass down the body's -z axis.

    The out-of-plane (y) inertia is I_i; the two in-plane axes, which planar motion
    never excites, get I_i and I_i / 2 (a valid inertia: each at most the sum of the
    other two).
    """
    lengths, masses, coms, inertias = chain
    bodies, closing = [], []
    for i in range(lengths.size):
        offset = 0.0 if i == 0 else -float(lengths[i - 1])
        inertia = float(inertias[i])
        bodies.append(
            f'<body name="segment{i}" pos="0 0 {offset!r}">'
            f'<joint name="joint{i}" type="hinge" axis="0 -1 0" pos="0 0 0" limited="false"'
            f' damping="0" armature="0" stiffness="0" frictionloss="0"/>'
            f'<inertial pos="0 0 {-float(coms[i])!r}" mass="{float(masses[i])!r}"'
            f' diaginertia="{inertia!r} {inertia!r} {0.5 * inertia!r}"/>')
        closing.append("</body>")
    return (f'<mujoco model="chain"><compiler angle="radian"/>'
            f'<option gravity="0 0 {-gravity!r}" timestep="{timestep!r}" integrator="RK4">'
            f'<flag contact="disable" energy="enable"/></option>'
            f'<worldbody>{"".join(bodies)}{"".join(closing)}</worldbody></mujoco>')


def mujoco_model(chain, **kwargs):
    model = mujoco.MjModel.from_xml_string(chain_mjcf(chain, **kwargs))
    assert model.nq == model.nv == chain[0].size
    return model, mujoco.MjData(model)


def centres_of_mass(q, chain):
    """p_i from the module docstring's formula, in the plane (x, y)."""
    lengths, _, coms, _ = chain
    phi = np.cumsum(q)
    u = np.stack([np.sin(phi), -np.cos(phi)], axis=1)
    joints = np.concatenate([[[0.0, 0.0]], np.cumsum(lengths[:, None] * u, axis=0)[:-1]])
    return joints + coms[:, None] * u


@needs_mujoco
@pytest.mark.parametrize("n", [1, 2, 3])
def test_mujoco_qpos_is_pamsim_q(n):
    """The sign conventions: the same qpos puts MuJoCo's centres of mass where pamsim's are
    (x -> x, y -> z, nothing off the plane), and a positive hip angle swings the leg to +x."""
    chain = leg(n)
    model, data = mujoco_model(chain)
    rng = np.random.default_rng(10 + n)
    for q in [np.full(n, 0.3), *(rng.uniform(-math.pi, math.pi, n) for _ in range(5))]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        expected = centres_of_mass(q, chain)
        xipos = data.xipos[1:]
        np.testing.assert_allclose(xipos[:, 0], expected[:, 0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(xipos[:, 1], 0.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(xipos[:, 2], expected[:, 1], rtol=0, atol=1e-14)
    data.qpos[:] = 0.0
    data.qpos[0] = 0.3
    mujoco.mj_kinematics(model, data)
    assert data.xipos[1, 0] > 0.0 and data.xipos[1, 2] < 0.0


@needs_mujoco
@pytest.mark.parametrize("n", [2, 3])
def test_mujoco_accelerations_mass_matrix_and_bias(n):
    rng = np.random.default_rng(20 + n)
    worst = {"qacc": 0.0, "M": 0.0, "bias": 0.0, "tau": 0.0, "energy": 0.0}
    for chain in (leg(n), random_chain(rng, n), random_chain(rng, n)):
        model, data = mujoco_model(chain)
        for _ in range(8):
            q, qd = random_state(rng, n)
            tau = rng.uniform(-30.0, 30.0, n)
            data.qpos[:] = q
            data.qvel[:] = qd
            data.qfrc_applied[:] = tau
            mujoco.mj_forward(model, data)
            full = np.empty((n, n))
            mujoco.mj_fullM(model, data, full)
            errors = {
                "qacc": relative_error(forward(q, qd, tau, chain), data.qacc),
                "M": relative_error(mass_matrix(q, chain), full),
                "bias": relative_error(bias(q, qd, chain), data.qfrc_bias),
                "energy": relative_error(energy(q, qd, *chain, G), data.energy.sum()),
            }
            # MuJoCo's inverse dynamics of its own accelerations: the torques applied.
            qdd = rng.uniform(-50.0, 50.0, n)
            data.qacc[:] = qdd
            mujoco.mj_inverse(model, data)
            errors["tau"] = relative_error(inverse(q, qd, qdd, chain), data.qfrc_inverse)
            for key, value in errors.items():
                worst[key] = max(worst[key], value)
    for key, value in worst.items():
        assert value < RTOL, (key, value)


@needs_mujoco
def test_mujoco_passive_swing_matches_ours(leg_swing):
    """10 s passive swing of the leg, both with classical RK4 at the same step (5e-4 s):
    every joint angle agrees to 1e-6 rad at every step (and the velocities to 1e-5 rad/s)."""
    chain = leg(3)
    model, data = mujoco_model(chain, timestep=SWING_DT)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    data.qpos[:] = SWING_Q0
    data.qvel[:] = SWING_QD0
    steps = leg_swing.shape[0] - 1
    theirs = np.empty_like(leg_swing)
    theirs[0, :3] = data.qpos
    theirs[0, 3:] = data.qvel
    for s in range(steps):
        mujoco.mj_step(model, data)
        theirs[s + 1, :3] = data.qpos
        theirs[s + 1, 3:] = data.qvel
    assert data.time == pytest.approx(SWING_SECONDS, rel=1e-12)
    angle_error = np.max(np.abs(theirs[:, :3] - leg_swing[:, :3]))
    rate_error = np.max(np.abs(theirs[:, 3:] - leg_swing[:, 3:]))
    assert angle_error < 1e-6
    assert rate_error < 1e-5


# ---------------------------------------------------------------------------
# Anthropometry
# ---------------------------------------------------------------------------


def test_winter_segments_worked_by_hand():
    s = winter_segments(75.0, 1.75)
    assert s.names == ("thigh", "shank", "foot")
    # Thigh: 0.100 * 75 = 7.5 kg, 0.245 * 1.75 = 0.42875 m, c = 0.433 * 0.42875 =
    # 0.18564875 m, I = 7.5 * (0.323 * 0.42875)^2 = 7.5 * 0.13848625^2 = 0.1438383108 kg m^2.
    np.testing.assert_allclose(s.masses, [7.5, 3.4875, 1.0875], rtol=1e-15)
    np.testing.assert_allclose(s.lengths, [0.42875, 0.4305, 0.266], rtol=1e-15)
    np.testing.assert_allclose(s.coms, [0.18564875, 0.1864065, 0.133], rtol=1e-15)
    np.testing.assert_allclose(s.inertias[0], 7.5 * 0.13848625**2, rtol=1e-15)
    np.testing.assert_allclose(s.inertias[0], 0.1438383108, rtol=1e-9)
    # Shank: 3.4875 * (0.302 * 0.4305)^2; foot: 1.0875 * (0.475 * 0.266)^2.
    np.testing.assert_allclose(s.inertias[1:], [3.4875 * 0.130011**2, 1.0875 * 0.12635**2],
                               rtol=1e-14)
    # Leg mass fraction 0.161 of the body, length 0.643 H.
    assert s.masses.sum() == pytest.approx(0.161 * 75.0, rel=1e-14)
    assert s.lengths.sum() == pytest.approx(0.643 * 1.75, rel=1e-14)
    assert set(WINTER_TABLE_4_1) == set(s.names)


def test_winter_segments_are_read_only_and_truncate():
    s = winter_segments(60.0, 1.6)
    with pytest.raises(ValueError):
        s.masses[0] = 1.0
    two = s.first(2)
    assert two.names == ("thigh", "shank")
    assert np.array_equal(two.inertias, s.inertias[:2])
    with pytest.raises(ValueError):
        s.first(4)
    with pytest.raises(ValueError):
        s.first(0)
    for bad in [(0.0, 1.7), (70.0, -1.0), (float("nan"), 1.7), (70.0, float("inf"))]:
        with pytest.raises(ValueError):
            winter_segments(*bad)
