"""Typed, frozen parameter sets: every parameter, its unit, bounds, default and source.

This package is the one place where pamsim's defaults live. Fields are named with
their unit wherever that unit is not SI (``radius_mm``, ``braid_angle_deg``,
``supply_pressure_bar_abs``) because these are the names people write in scenario
files; each model converts to SI in one property per quantity, and
:func:`pamsim.plants.knee.pack` turns a plant into the flat float64 vector the
compiled kernel reads.

The paper [Table I] fixes the knee geometry and the gas; everything it leaves out
(friction, discharge coefficient, valve area, initial contraction, initial
pressures, inertia, PID gains and rate) has its reasoning in the ``source`` of
its field, repeated in every ``report.md``.

Every set is importable from here; they live in :mod:`pamsim.params.base` (:class:`Params`,
:func:`quantity`), :mod:`pamsim.params.knee` (the knee, its muscles, air and valve),
:mod:`pamsim.params.simulation` (how a run integrates and where it starts) and
:mod:`pamsim.params.rig` (the single-muscle rig). Each controller's set lives beside
its controller (:class:`~pamsim.controllers.pid.PIDParams` in :mod:`pamsim.controllers.pid`,
also ``pamsim.PIDParams``).
"""
from __future__ import annotations

from pamsim.params.base import (
    Params,
    SampleRate,
    SampleRateOfTable,
    quantity,
    tables_start_from_defaults,
)
from pamsim.params.knee import (
    STATIC_LAW_FIELDS,
    JointParams,
    KneeParams,
    MuscleParams,
    PneumaticParams,
    ValveParams,
    iso6358_ratio_problem,
)
from pamsim.params.simulation import (
    DEFAULT_DURATION_S,
    DEFAULT_PRESSURE_MARGIN,
    DEFAULT_TIME_STEP_S,
    SimulationParams,
    StartParams,
)
from pamsim.units import BAR  # noqa: F401  (re-exported: pamsim.params.BAR)


def __getattr__(name: str):
    """``pamsim.params.RigParams``: the rig's parameter sets live in :mod:`pamsim.params.rig`
    (they build on the sets above), imported on first use."""
    if name == "RigParams":
        from pamsim.params.rig import RigParams

        return RigParams
    raise AttributeError(f"module 'pamsim.params' has no attribute {name!r}")
