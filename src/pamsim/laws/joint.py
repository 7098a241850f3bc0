"""Equation of motion of a joint driven by an antagonistic pair (paper Eq. 7).

``I theta'' = (F1 - F2) Rp - 1/2 m g l sin(theta)``, theta = 0 with the shank
hanging down; the shank is a uniform rod of mass m and length l.
"""
import math

from numba import njit


@njit(cache=True, error_model="numpy")
def gravity_torque(theta, shank_mass, shank_length, gravity):
    """Gravity torque on the shank about the knee [N m], ``1/2 m g l sin(theta)``.

    Parameters
    ----------
    theta : float
        Joint angle [rad].
    shank_mass : float
        m [kg].
    shank_length : float
        l [m] (centre of mass at l / 2).
    gravity : float
        g [m/s^2].
    """
    return 0.5 * shank_mass * gravity * shank_length * math.sin(theta)


@njit(cache=True, error_model="numpy")
def joint_acceleration(theta, force_flexor, force_extensor, pulley_radius, shank_mass,
                       shank_length, inertia, gravity):
    """Angular acceleration of the joint [rad/s^2] (paper Eq. 7).

    Parameters
    ----------
    theta : float
        Joint angle [rad].
    force_flexor, force_extensor : float
        Tensile forces F1, F2 of the muscles [N]; F1 raises theta.
    pulley_radius : float
        Rp [m].
    shank_mass, shank_length, gravity : float
        As in :func:`gravity_torque`.
    inertia : float
        Rotational inertia about the joint I [kg m^2].
    """
    torque = (force_flexor - force_extensor) * pulley_radius
    return (torque - gravity_torque(theta, shank_mass, shank_length, gravity)) / inertia


@njit(cache=True, error_model="numpy")
def loaded_joint_acceleration(theta, force_flexor, force_extensor, pulley_radius, shank_mass,
                              shank_length, inertia, gravity, payload_mass, external_torque):
    """Eq. 7 with a point mass at the end of the shank and an external torque [rad/s^2].

    ``(I + m_p l^2) theta'' = (F1 - F2) Rp - (m/2 + m_p) g l sin(theta) + tau_ext``.
    With ``m_p = 0`` and ``tau_ext = 0`` it is :func:`joint_acceleration`.

    Parameters
    ----------
    theta, force_flexor, force_extensor, pulley_radius, shank_mass, shank_length, inertia, gravity
        As in :func:`joint_acceleration`.
    payload_mass : float
        Point mass m_p at distance l from the joint [kg].
    external_torque : float
        tau_ext [N m], positive as theta grows.
    """
    torque = (force_flexor - force_extensor) * pulley_radius + external_torque
    torque -= (0.5 * shank_mass + payload_mass) * gravity * shank_length * math.sin(theta)
    return torque / (inertia + payload_mass * shank_length * shank_length)


@njit(cache=True, error_model="numpy")
def loaded_joint_torque(theta, acceleration, shank_mass, shank_length, inertia, gravity,
                        payload_mass, external_torque):
    """The muscles' torque ``(F1 - F2) Rp`` that gives ``acceleration`` [N m]:
    :func:`loaded_joint_acceleration` solved for the torque (inverse dynamics).

    ``(I + m_p l^2) theta'' + (m/2 + m_p) g l sin(theta) - tau_ext``.

    Parameters
    ----------
    theta : float
        Joint angle [rad].
    acceleration : float
        theta'' [rad/s^2].
    shank_mass, shank_length, inertia, gravity, payload_mass, external_torque
        As in :func:`loaded_joint_acceleration`.
    """
    total_inertia = inertia + payload_mass * shank_length * shank_length
    weight = (0.5 * shank_mass + payload_mass) * gravity * shank_length * math.sin(theta)
    return total_inertia * acceleration + weight - external_torque
