"""Controllers: one module each, all with the same protocol.

A controller module declares

- ``KIND``: its name in a scenario's ``[controller] kind = ...``;
- ``PARAMS``: its parameter set (a frozen :class:`~pamsim.params.Params` with a
  ``kind`` field), and ``TUNABLE``: the fields ``pamsim tune`` may search;
- ``pack(params, plant)``: its packed gain vector (the plant's packed vector is
  given for controllers that precompute from it);
- ``initial_state(params, reference, measurement, plant)``: its state at the start;
- ``update(t, reference, measurement, state, gains, model, command)``: compiled,
  called at every control instant by the loop (:mod:`pamsim.engine.loop`) with
  the time [s], the reference ``[r, r', r'']``, the measurements of the plant's
  sensors, its state (updated in place), its gains, its *model* of the plant (a
  packed plant vector, which may differ from the true plant's) and the command
  array it writes (two entries: one per valve; a 5/3 valve reads the first).

A controller whose loop runs in Python (``PYTHON_LOOP``: :mod:`pamsim.controllers.python_policy`,
any callable of yours) has ``make_policy(params)`` instead of ``update``: the callable
called at every control instant.

:data:`CONTROLLERS` maps each kind to its module.
"""
from typing import Annotated, Union

from pydantic import Field

from pamsim.controllers import (
                                adaptive,
                                feedforward,
                                joint_pid,
                                leg_feedforward,
                                leg_stiffness,
                                lqr,
                                pid,
                                python_policy,
                                sliding_mode,
                                stiffness,
                                table,
                                velocity_ff,
)
from pamsim.controllers.pid import PID, pid_update

#: Controller modules by kind.
CONTROLLERS = {m.KIND: m for m in (pid, velocity_ff, feedforward, sliding_mode, adaptive,
                                    stiffness, table, joint_pid, leg_feedforward,
                                    leg_stiffness, lqr, python_policy)}
#: Controllers a scenario can name (the table is the open loop's).
SCENARIO_CONTROLLERS = {kind: m for kind, m in CONTROLLERS.items() if kind != table.KIND}
#: Controllers whose loop is compiled (a Python policy's runs in Python, one call a period).
COMPILED_CONTROLLERS = {kind: m for kind, m in CONTROLLERS.items()
                        if not getattr(m, "PYTHON_LOOP", False)}



def controllers_for(plant_kind: str) -> dict:
    """The controllers a scenario can name that are written for ``plant_kind`` or for any
    plant (``PLANTS`` None), by kind: ``controllers_for("knee")`` is all but the leg's."""
    return {kind: m for kind, m in SCENARIO_CONTROLLERS.items()
            if getattr(m, "PLANTS", None) is None or plant_kind in m.PLANTS}


#: A scenario's ``[controller]``: any of them, picked by ``kind`` (``"pid"`` if omitted).
ControllerParams = Annotated[Union[tuple(m.PARAMS for m in SCENARIO_CONTROLLERS.values())],
                             Field(discriminator="kind")]

def fit_problem(module, spec) -> str | None:
    """Why the controller ``module`` cannot drive the plant of ``spec``
    (:class:`pamsim.plants.spec.PlantSpec`), or None when it can.

    A controller module declares the plant kinds it is written for (``PLANTS``; None
    for any whose first measurement is its tracked coordinate, as the PID reads it)
    and how many valve commands it writes (``COMMANDS_WRITTEN``); a user's controller
    that declares neither is taken at its word.
    """
    kind = getattr(module, "KIND", module.__name__)
    plants = getattr(module, "PLANTS", None)
    if plants is not None and spec.kind not in plants:
        return (f"controller kind {kind!r} is written for the {' and '.join(plants)} plant "
                f"(it inverts that plant's model); plant {spec.kind!r} needs a controller "
                "written for it or a generic one (pid, pid-velocity-ff)")
    written = getattr(module, "COMMANDS_WRITTEN", 1)
    if written > spec.n_commands:
        return (f"controller kind {kind!r} writes {written} valve commands; plant "
                f"{spec.kind!r} takes {spec.n_commands}")
    if plants is None and hasattr(module, "PLANTS") and (
            not spec.measurements or spec.measurements[0].name != spec.tracked[0].name):
        return (f"controller kind {kind!r} reads the tracked coordinate as the first "
                f"measurement; plant {spec.kind!r} measures "
                f"{', '.join(m.name for m in spec.measurements)} and tracks "
                f"{spec.tracked[0].name}")
    return None


__all__ = ["CONTROLLERS", "ControllerParams", "PID", "SCENARIO_CONTROLLERS", "controllers_for",
           "fit_problem", "pid_update"]
