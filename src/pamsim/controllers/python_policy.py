"""Any Python callable as the controller: a trained policy, an MPC of your own, a script.

``[controller] kind = "python"`` names a policy by import path::

    [controller]
    kind = "python"
    policy = "my_package.policies:Policy"   # package.module:name
    sample_rate_hz = 100.0
    [controller.options]                    # keyword arguments of a class, if it is one
    gain = 2.0

The policy is called at every control instant as ``policy(t, reference, measurement)``
and returns the valve command(s), each in [-1, 1] (clipped there):

- ``t``: the time [s];
- ``reference``: the tracked coordinates' reference, rate and acceleration at ``t``, SI,
  ``[r, r', r'']`` per coordinate (three values for the knee: angle [rad], its rate and
  acceleration);
- ``measurement``: what the controller's sensors read (the plant's spec's measurements;
  the knee's are the angle [rad], the angular rate [rad/s] and the flexor's and the
  extensor's absolute pressures [Pa], with the scenario's sensor noise and resolution);
- the command: a number, or one per valve command of the plant (the knee: one for its 5/3
  valve, two on a 3/3 pair; the leg: one per pair, or two per pair on 3/3 valves).

When the name is a class, an instance is made for each run, with ``[controller.options]``
as its keyword arguments, so a policy with memory (an integrator, an observer, a
recurrent network) starts each run afresh; a function is called as it is.

The run goes through the loop the Gymnasium environments step
(:func:`pamsim.engine.loop.advance_batch` under the table controller, the policy's command
held over each control period, disturbances applied as ``pamsim run`` applies them), one
Python call per control instant: slower than a compiled controller, and
:func:`pamsim.run.policy.run_policy` records how much (``stats["policy_time_s"]``, and
``pamsim compare``'s ``realtime_factor``). The module is imported as any controller of your
own is (:mod:`pamsim.extensions`: installed, or on ``PYTHONPATH``).

:class:`PID` is pamsim's PID as such a policy (``policy = "pamsim.controllers.python_policy:PID"``,
the default): it calls the compiled PID's own update, so a run under it is a run under
``kind = "pid"`` by another loop, which the tests compare.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from pamsim import extensions
from pamsim.params import Params, quantity
from pamsim.params.base import SampleRate

KIND = "python"
#: Any plant (the policy reads the plant's measurements as its spec declares them); the
#: commands it writes are checked against the plant's at every call (one at least).
PLANTS, COMMANDS_WRITTEN = None, 1
TUNABLE = ()
#: Run by a loop in Python (:func:`pamsim.run.policy.run_policy`), not compiled.
PYTHON_LOOP = True
DEFAULT_POLICY = "pamsim.controllers.python_policy:PID"

OptionValue = float | int | str | bool


class PythonPolicyParams(Params, SampleRate):
    """A Python callable (t, reference, measurement) -> command: a trained policy, your MPC."""

    kind: Literal["python"] = quantity(KIND, "-", "Controller", "a policy of your own")
    policy: str = quantity(
        DEFAULT_POLICY, "-", "Import path of the policy (package.module:name): a callable "
        "(t, reference, measurement) -> command, or a class made for each run",
        "the user's", max_length=300)
    options: dict[str, OptionValue] = Field(
        default_factory=dict, description="Keyword arguments of the policy's class (a "
        "policy that is a function takes none)")
    sample_rate_hz: float = quantity(1000.0, "Hz", "Controller sample rate",
                                     "as the PID's: 1 kHz", ge=1.0, le=1.0e5)

    @field_validator("policy")
    @classmethod
    def _importable(cls, value: str) -> str:
        load_policy(value)
        return value

    @field_validator("options")
    @classmethod
    def _names(cls, value: dict) -> dict:
        for name in value:
            if not name.isidentifier():
                raise ValueError(f"option {name!r} is not a Python keyword name")
        return value


PARAMS = PythonPolicyParams


def load_policy(path: str):
    """The object import path ``path`` names (``package.module:name``), checked to be
    callable; a ValueError that says why not."""
    if ":" not in path:
        raise ValueError(f"{path!r} names no object: write 'package.module:name'")
    found = extensions.load_path(KIND, path, "", "policy")
    if not callable(found):
        raise ValueError(f"{path!r} is a {type(found).__name__}, not a callable "
                         "(t, reference, measurement) -> command or a class of them")
    return found


def make_policy(params: PythonPolicyParams):
    """A fresh policy for one run: an instance of the named class, made with the options,
    or the named function itself."""
    found = load_policy(params.policy)
    if isinstance(found, type):
        try:
            return found(**params.options)
        except Exception as error:  # the user's constructor: say which and why
            raise ValueError(f"controller.policy {params.policy!r}: making it with options "
                             f"{params.options} failed: {type(error).__name__}: {error}"
                             ) from None
    if params.options:
        raise ValueError(f"controller.options: {params.policy!r} is a function, which takes "
                         "no options; name a class to pass them")
    return found


def pack(params, plant=None) -> np.ndarray:
    """No gains: the compiled loop never runs this controller."""
    return np.zeros(0)


def initial_state(params, reference, measurement, plant) -> np.ndarray:
    """No compiled state: the policy keeps its own."""
    return np.zeros(0)


class PID:
    """pamsim's PID (:class:`~pamsim.controllers.pid.PIDParams`, its fields as keyword
    arguments) as a Python policy, through the compiled PID's own update: on the knee it
    gives the run of ``kind = "pid"`` by the Python loop. For a plant that takes one
    command (the knee's 5/3 valve). Its state starts at rest at the first measurement it is
    given (with sensor noise, a noisy one; the compiled PID's starts at the true angle)."""

    def __init__(self, **fields):
        from pamsim.controllers import pid

        self.params = pid.PIDParams(**fields)
        self._controller = pid.PID(self.params)
        self._gains = self._controller.packed_gains()
        self._state = None
        self._command = np.zeros(8)
        self._update = pid.update

    def __call__(self, t: float, reference: np.ndarray, measurement: np.ndarray):
        if self._state is None:  # the first instant: at rest there, as the compiled PID
            self._state = self._controller.initial_state(float(reference[0]),
                                                         float(measurement[0]))
        self._update(t, reference, measurement, self._state, self._gains, reference,
                     self._command)
        return self._command[0]
