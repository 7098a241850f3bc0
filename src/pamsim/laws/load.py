"""The load a single-muscle rig's muscle lifts: a weight, a preload and springs.

``F_load(s) = M g + F_pre + K s + F_sat (1 - exp(-s / s_sat))`` at stroke ``s`` (the
muscle's shortening from its rest length), pulling the muscle towards its rest length:

- ``M g``: the hanging mass's weight; ``F_pre``: a constant preload (a pretensioned
  cable);
- ``K s``: a linear spring with zero force at the rest length;
- ``F_sat (1 - exp(-s / s_sat))``: a spring that stiffens no further once stretched
  beyond ``s_sat``, its force saturating at ``F_sat`` (an elastic band or cable that
  runs into a stop, or a load taken up gradually): the load a record implies can rise
  steeply over the first millimetres of stroke and level off, which neither a weight nor
  a linear spring describes. ``F_sat = 0`` leaves it out.
"""
import math

from numba import njit


@njit(cache=True, error_model="numpy")
def load_force(stroke, weight, preload, spring_rate, saturating_force, saturation_stroke):
    """Force of the load at ``stroke`` [m] [N] (see the module).

    Parameters
    ----------
    stroke : float
        Shortening of the muscle from its rest length [m].
    weight, preload : float
        ``M g`` and ``F_pre`` [N].
    spring_rate : float
        K [N/m].
    saturating_force : float
        F_sat [N] (0: no saturating spring).
    saturation_stroke : float
        s_sat [m] (> 0).
    """
    force = weight + preload + spring_rate * stroke
    if saturating_force != 0.0:
        force += saturating_force * (1.0 - math.exp(-stroke / saturation_stroke))
    return force
