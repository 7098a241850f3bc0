"""Disturbances and sensor imperfections of a run, as scenario sections.

Everything here becomes arrays that the loop applies at the control instants
(:mod:`pamsim.engine.loop`), identically on the compiled path and on the oracle:

- ``[disturbances.torque]``: an external torque on the joint: a ``step`` from
  ``start_s`` on, a ``pulse`` of ``duration_s``, or ``stance``: the torque in
  every stance phase of a gait stride (the first ``stance_fraction`` of each
  period, the period being the gait reference's stride unless given), as a
  ground reaction would load the knee;
- ``[disturbances.payload]``: the payload at the shank's end changes to
  ``mass_kg`` at ``at_s`` (an object picked up);
- ``[disturbances.supply]``: the supply pressure changes to ``pressure_bar_abs``
  at ``at_s`` (a compressor that cannot keep up);
- ``[disturbances.sensors]``: Gaussian noise on each sensor (angle, rate,
  pressures), drawn from ``seed`` before the run, and the angle encoder's
  resolution (quantisation);
- ``[disturbances.valve]``: a transport delay of the command (tubing, bus),
  a whole number of control periods.

A schedule holds each value from its control instant to the next (zero-order
hold at the control rate), as a discrete controller would see it.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from pamsim.params import BAR, Params, quantity
from pamsim.plants import knee


class TorqueDisturbance(Params):
    """External torque on the joint, positive as theta grows."""

    kind: Literal["none", "step", "pulse", "stance"] = quantity(
        "none", "-", "Shape: none, a step, one pulse, or a pulse in every stance phase",
        "pamsim")
    torque_Nm: float = quantity(0.0, "N m", "Torque while it acts", "user", ge=-1.0e3, le=1.0e3)
    start_s: float = quantity(0.0, "s", "When the step or the pulse starts", "user",
                              ge=0.0, le=1.0e5)
    duration_s: float = quantity(0.1, "s", "Length of the pulse", "user", gt=0.0, le=1.0e5)
    period_s: float | None = quantity(
        None, "s", "Stride period of the stance torque; empty for the gait reference's stride",
        "user", gt=0.0, le=1.0e4)
    stance_fraction: float = quantity(
        0.6, "-", "Share of each stride in stance (from heel strike)",
        "about 60 % in normal walking (Perry & Burnfield, Gait Analysis, 2010)", gt=0.0, lt=1.0)

    def values(self, times: np.ndarray, reference) -> np.ndarray:
        """The torque at each control instant [N m]."""
        t = np.asarray(times, dtype=np.float64)
        if self.kind == "none":
            return np.zeros_like(t)
        if self.kind == "step":
            return np.where(t >= self.start_s, self.torque_Nm, 0.0)
        if self.kind == "pulse":
            on = (t >= self.start_s) & (t < self.start_s + self.duration_s)
            return np.where(on, self.torque_Nm, 0.0)
        period = self.period_s or getattr(reference, "stride_s", None)
        if period is None:
            raise ValueError("disturbances.torque: a stance torque needs period_s [s] unless "
                             "the reference is a gait")
        phase = np.mod(t - self.start_s, period) / period
        return np.where((t >= self.start_s) & (phase < self.stance_fraction), self.torque_Nm, 0.0)


class PayloadChange(Params):
    """The payload at the end of the shank changes during the run."""

    mass_kg: float | None = quantity(None, "kg", "Payload from at_s on; empty for no change",
                                     "user", ge=0.0, le=100.0)
    at_s: float = quantity(0.0, "s", "When the payload changes", "user", ge=0.0, le=1.0e5)


class SupplyChange(Params):
    """The supply pressure changes during the run."""

    pressure_bar_abs: float | None = quantity(
        None, "bar (absolute)", "Supply pressure from at_s on; empty for no change", "user",
        gt=1.0, le=20.0)
    at_s: float = quantity(0.0, "s", "When the supply changes", "user", ge=0.0, le=1.0e5)


class SensorModel(Params):
    """What the controller's sensors add: seeded Gaussian noise and encoder resolution."""

    angle_noise_deg: float = quantity(0.0, "deg", "RMS noise of the angle", "user",
                                      ge=0.0, le=10.0)
    rate_noise_deg_s: float = quantity(0.0, "deg/s", "RMS noise of the angular rate", "user",
                                       ge=0.0, le=1000.0)
    pressure_noise_bar: float = quantity(0.0, "bar", "RMS noise of each pressure", "user",
                                         ge=0.0, le=1.0)
    angle_resolution_deg: float = quantity(
        0.0, "deg", "Resolution of the angle encoder (0: none); 0.088 deg is 12 bit", "user",
        ge=0.0, le=10.0)
    seed: int = quantity(0, "-", "Seed of the noise", "user", ge=0, le=2**63 - 1)


class ValveDelay(Params):
    """Transport delay between the controller and the valve."""

    delay_s: float = quantity(0.0, "s", "Delay of the command (a whole number of control "
                              "periods)", "user", ge=0.0, le=1.0)


class Disturbances(Params):
    """Every disturbance of a run (all off by default)."""

    torque: TorqueDisturbance = TorqueDisturbance()
    payload: PayloadChange = PayloadChange()
    supply: SupplyChange = SupplyChange()
    sensors: SensorModel = SensorModel()
    valve: ValveDelay = ValveDelay()

    @property
    def active(self) -> bool:
        """True if anything differs from an undisturbed run."""
        return self != Disturbances()

    def arrays(self, plant, times: np.ndarray, reference_rows: np.ndarray, reference=None):
        """The loop's ``(schedule_slots, schedule_values, noise, quantum, delay)``."""
        m = times.size - 1
        slots, columns = [], []
        if self.torque.kind != "none":
            slots.append(knee.EXTERNAL_TORQUE)
            columns.append(plant.joint.external_torque_Nm + self.torque.values(times, reference))
        if self.payload.mass_kg is not None:
            slots.append(knee.PAYLOAD)
            columns.append(np.where(times >= self.payload.at_s, self.payload.mass_kg,
                                    plant.joint.payload_kg))
        if self.supply.pressure_bar_abs is not None:
            slots.append(knee.P_SUPPLY)
            columns.append(np.where(times >= self.supply.at_s, self.supply.pressure_bar_abs * BAR,
                                    plant.pneumatics.supply_pressure))
        values = np.ascontiguousarray(np.stack(columns, axis=1) if columns else np.zeros((m + 1, 0)))
        s = self.sensors
        sigma = np.array([math.radians(s.angle_noise_deg), math.radians(s.rate_noise_deg_s),
                          s.pressure_noise_bar * BAR, s.pressure_noise_bar * BAR])
        if np.any(sigma > 0.0):
            noise = np.random.default_rng(s.seed).normal(size=(m + 1, knee.N_MEASUREMENTS)) * sigma
        else:
            noise = np.zeros((0, knee.N_MEASUREMENTS))
        quantum = np.array([math.radians(s.angle_resolution_deg), 0.0, 0.0, 0.0])
        period = times[1] - times[0] if m else 1.0
        delay = self.valve.delay_s / period
        if abs(delay - round(delay)) > 1e-6 * max(1.0, delay):
            raise ValueError(f"disturbances.valve.delay_s must be a whole number of control "
                             f"periods ({period:.6g} s); got {self.valve.delay_s} s")
        return (np.array(slots, dtype=np.int64), values, np.ascontiguousarray(noise), quantum,
                int(round(delay)))


class ModelMismatch(Params):
    """How the controller's model of the plant differs from the true plant.

    ``scale`` multiplies plant parameters and ``values`` sets them, both by dotted
    path into the plant's tables (``"muscle.viscous_friction_Ns"``,
    ``"valve.max_area_mm2"``, ``"joint.payload_kg"``); a model-based controller
    computes with the result while the plant runs the true values. Empty: the
    controller knows the plant exactly.
    """

    scale: dict[str, float] = quantity({}, "-", "Factor on each named plant parameter",
                                       "user")
    values: dict[str, float] = quantity({}, "-", "Value of each named plant parameter (in the "
                                        "parameter's own unit)", "user")

    @property
    def active(self) -> bool:
        """True if the model differs from the plant."""
        return bool(self.scale or self.values)

    def model_of(self, plant):
        """The controller's model: ``plant`` with the mismatch applied (validated)."""
        data = plant.model_dump()
        for path, factor in self.scale.items():
            table, value = _lookup(data, path, "model.scale")
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"model.scale: {path!r} is not a number (it is {value!r})")
            table[path.rsplit(".", 1)[-1]] = value * factor
        for path, value in self.values.items():
            table, _ = _lookup(data, path, "model.values")
            table[path.rsplit(".", 1)[-1]] = value
        from pydantic import ValidationError

        try:
            return type(plant).model_validate(data)
        except ValidationError as error:
            from pamsim.config_io import describe_error

            lines = [describe_error(e, type(plant)) for e in error.errors()]
            raise ValueError("the controller's model of the plant ([model] applied to [plant]) "
                             "is not a valid plant: " + "; ".join(lines)) from None


def _lookup(data: dict, path: str, where: str):
    *tables, name = path.split(".")
    node = data
    for key in tables:
        if not isinstance(node.get(key), dict):
            raise ValueError(f"{where}: no plant table {key!r} in {path!r}")
        node = node[key]
    if name not in node:
        raise ValueError(f"{where}: no plant parameter {path!r}")
    return node, node[name]
