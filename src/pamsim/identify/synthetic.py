"""Synthetic rig records: a known model driven like a real experiment, with sensor noise.

To trust a fit, run it first on a record whose truth you know.
:func:`step_commands` makes the excitation of a typical single-muscle experiment
(random set-point steps, each held about a second); :func:`synthetic_rig_record`
simulates a rig scenario under it and samples stroke and pressure as a logger
would, with seeded Gaussian noise and the logger's own units (volts, mm, gauge
bar, a sample-period column in ms); :func:`write_record` writes the CSV. The
column map that reads it back is :data:`RECORD_COLUMNS`.

:func:`dmsp10_vppm_rig` is such a truth: a Festo DMSP-10-250 (its static law fitted
to its measured force map, Martens & Boblan 2017) on a VPPM-class regulator,
lifting a mass with a preload and a spring, with hysteresis and creep.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pamsim.params.rig import RigParams
from pamsim.units import BAR

#: How :func:`write_record` names and scales its columns (the ``--columns`` text).
RECORD_COLUMNS = ("command=voltage:V,stroke=stroke:mm,pressure=pressure:bar:gauge,"
                  "sample_period=dt:ms")


def step_commands(duration: float, sample_period: float = 0.01, *, hold: float = 1.0,
                  low: float = 1.0, high: float = 8.0, rest: float = 0.2,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Random set-point steps ``(times [s], commands [V])``, each held ``hold`` s +-20 %.

    The record opens with ``rest`` s at 0 V; levels are uniform in [low, high] V,
    each at least a fifth of the range from the one before (a step worth recording).
    """
    rng = np.random.default_rng(seed)
    times = np.round(np.arange(0.0, duration + 0.5 * sample_period, sample_period), 12)
    commands = np.zeros(times.size)
    t, level = rest, None
    while t < duration:
        span = hold * rng.uniform(0.8, 1.2)
        while True:
            candidate = rng.uniform(low, high)
            if level is None or abs(candidate - level) > 0.2 * (high - low):
                break
        level = candidate
        commands[(times >= t) & (times < t + span)] = level
        t += span
    return times, commands


def dmsp10_vppm_rig(**changes) -> RigParams:
    """A Festo DMSP-10-250 on a VPPM-class regulator, lifting 2 kg with a preload and a spring.

    The static law is ``tondu-lopez-pressure-k`` fitted by ``pamsim fit-static`` to the
    DMSP-10-250's measured map (Martens & Boblan 2017, Appendix A2); the regulator
    has a dead time, slower exhaust than fill and a dead zone; the muscle has
    Maxwell-slip hysteresis and Kelvin-Voigt creep. ``changes`` update any field.
    """
    base = {
        "name": "DMSP-10-250 on a VPPM regulator (synthetic truth)",
        "muscle": {"rest_length_m": 0.25, "radius_mm": 5.0,
                   "static_law": "tondu-lopez-pressure-k", "braid_angle_deg": 22.521437715561,
                   "correction_k": 1.501595558969, "correction_k_excess": 19.647333268254,
                   "correction_pressure_bar": 1.589686796684,
                   "threshold_stress_bar": 2.876667731002, "viscous_friction_Ns": 150.0,
                   "coulomb_friction_N": 2.0},
        "load_kg": 2.0, "preload_N": 15.0, "spring_rate_N_mm": 1.5, "dead_volume_cm3": 5.0,
        "regulator": {"dead_time_s": 0.08, "fill_time_constant_s": 0.05,
                      "exhaust_time_constant_s": 0.09, "dead_zone_V": 0.3,
                      "exhaust_flow_l_min": 1000.0},
        "hysteresis": {"slip_force_N": 6.0, "stiffness_N_mm": 8.0},
        "creep": {"compliance_per_bar": 0.003, "retardation_time_s": 1.5},
    }
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            base[key] = {**base[key], **value}
        else:
            base[key] = value
    return RigParams(**base)


def synthetic_rig_record(rig: RigParams, times: np.ndarray, commands: np.ndarray, *,
                         stroke_noise_mm: float = 0.05, pressure_noise_bar: float = 0.01,
                         seed: int = 1, pressure_offset_bar: float = 0.0,
                         pressure_clipped_at_bar: float | None = None) -> dict[str, np.ndarray]:
    """The record a logger would write: ``dt`` [ms], ``voltage`` [V], ``stroke`` [mm],
    ``pressure`` [bar gauge], noisy (seeded), from the rig at rest at atmospheric pressure.

    ``pressure_offset_bar`` is added to the pressure readings (a transducer that reads off
    at rest), and readings below ``pressure_clipped_at_bar`` read as it (a sensor that
    cannot show them)."""
    from pamsim.run.rig import simulate_rig

    run = simulate_rig(rig, times=times, commands=commands, command_before=0.0)
    rng = np.random.default_rng(seed)
    gauge = (run.pressure - rig.pneumatics.atmospheric_pressure) / BAR
    dt = np.concatenate([[0.0], np.diff(times)]) * 1e3
    return {"dt": dt, "voltage": np.asarray(commands, dtype=float),
            "stroke": 1e3 * run.stroke + rng.normal(0.0, stroke_noise_mm, times.size),
            "pressure": _clipped(gauge + rng.normal(0.0, pressure_noise_bar, times.size)
                                 + pressure_offset_bar, pressure_clipped_at_bar)}


def _clipped(values: np.ndarray, low: float | None) -> np.ndarray:
    return values if low is None else np.maximum(values, low)


def write_record(path: str | Path, record: dict[str, np.ndarray], comment: str = "") -> Path:
    """Write a record (columns by name) as CSV, atomically; ``comment`` lines open it (``#``)."""
    from pamsim.io import atomic_write

    names = list(record)
    table = np.column_stack([record[name] for name in names])
    header = "".join(f"# {line}\n" for line in comment.splitlines()) + ",".join(names)
    return atomic_write(Path(path), lambda tmp: np.savetxt(
        tmp, table, delimiter=",", header=header, comments="", fmt="%.6f"))
