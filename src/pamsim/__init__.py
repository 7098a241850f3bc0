"""pamsim: models, simulation and control of joints driven by pneumatic artificial muscles.

The laws live in :mod:`pamsim.laws`, typed parameter sets in :mod:`pamsim.params`,
the assembled plant in :mod:`pamsim.plants`; :func:`simulate` runs one closed loop
and returns a :class:`SimulationResult`; :mod:`pamsim.scenarios` reads and writes
TOML scenarios; :mod:`pamsim.studies.paper` reproduces the paper.

The names below are imported on first use, so that ``import pamsim`` (and
``pamsim --help``) stays quick.
"""

__version__ = "0.1.0"

import importlib

from pamsim import _jit_cache  # noqa: F401  (before any compiled law is defined)

_EXPORTS = {
    "ConfigError": "pamsim.scenarios", "Scenario": "pamsim.scenarios",
    "load_scenario": "pamsim.scenarios",
    "GaitReference": "pamsim.references", "SineReference": "pamsim.references",
    "SquareReference": "pamsim.references", "TableReference": "pamsim.references",
    "TriangleReference": "pamsim.references",
    "JointParams": "pamsim.params", "KneeParams": "pamsim.params",
    "MuscleParams": "pamsim.params", "PIDParams": "pamsim.controllers.pid",
    "PneumaticParams": "pamsim.params", "ValveParams": "pamsim.params",
    "SimulationResult": "pamsim.run.result",
    "SimulationError": "pamsim.run.simulation", "simulate": "pamsim.run.simulation",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pamsim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
