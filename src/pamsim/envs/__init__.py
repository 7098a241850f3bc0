"""pamsim's knee and leg as Gymnasium environments (needs the ``gym`` extra: ``pip install -e '.[gym]'``).

Importing this module registers ``pamsim/KneeTracking-v0`` and ``pamsim/LegTracking-v0``::

    import gymnasium as gym
    import pamsim.envs  # noqa: F401  (registers the environments)

    env = gym.make("pamsim/KneeTracking-v0", scenario="examples/knee_sine.toml")
    vector = gym.make_vec("pamsim/KneeTracking-v0", num_envs=256)  # one compiled call a step
    leg = gym.make("pamsim/LegTracking-v0", render_mode="rgb_array")  # hip, knee and ankle

:class:`KneeTracking` is one knee, :class:`KneeTrackingVector` N of them stepped in
one compiled call (``gym.make_vec`` picks it), :class:`PlantTracking` the plant of any
plant scenario (the leg's by default: ``pamsim/LegTracking-v0``), :class:`PIDPolicy` the scenario's PID
as a policy, and :class:`~pamsim.envs.randomization.PlantRandomization` the domain
randomisation from a Monte Carlo sweep specification.
"""
try:
    import gymnasium as _gym
except ImportError:  # pragma: no cover - depends on the installation
    raise ImportError("pamsim.envs needs gymnasium: install pamsim with its gym extra, "
                      "pip install -e '.[gym]' from a clone") from None

from pamsim.envs.knee_tracking import KneeTracking, KneeTrackingVector, PIDPolicy, TrackingTask
from pamsim.envs.plant_tracking import PlantTracking, PlantTrackingVector
from pamsim.envs.randomization import PlantRandomization

ENV_ID = "pamsim/KneeTracking-v0"
LEG_ENV_ID = "pamsim/LegTracking-v0"

if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="pamsim.envs.knee_tracking:KneeTracking",
                  vector_entry_point="pamsim.envs.knee_tracking:KneeTrackingVector")
if LEG_ENV_ID not in _gym.registry:
    _gym.register(id=LEG_ENV_ID, entry_point="pamsim.envs.plant_tracking:PlantTracking",
                  vector_entry_point="pamsim.envs.plant_tracking:PlantTrackingVector")

__all__ = ["ENV_ID", "KneeTracking", "KneeTrackingVector", "LEG_ENV_ID", "PIDPolicy",
           "PlantRandomization", "PlantTracking", "PlantTrackingVector", "TrackingTask"]
