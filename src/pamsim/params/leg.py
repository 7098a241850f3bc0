"""The leg's parameter sets: segments, joints, muscles spanning one or two joints, valves.

A :class:`LegParams` is a planar leg hanging from a fixed hip (an exoskeleton test bench, a
hanging robot leg): thigh, shank and foot (:mod:`pamsim.laws.chain`), each joint free or
locked, with viscous friction and a stiff, damped end stop at each end of its range. Up to
four pairs of McKibben muscles drive it, each pair fed by one 5/3 valve (a positive command
fills the pair's first muscle and vents its second) or by one 3/3 valve per muscle and each muscle spanning one or two
joints on pulleys (a constant, signed moment arm per joint).

Angles are relative joint angles, counter-clockwise positive with the leg facing +x (the
chain's convention), so that they read as OpenSim's coordinates: hip flexion positive,
knee angle negative in flexion (``knee_angle_r``), ankle dorsiflexion positive, the foot
at right angles to the shank at 0.

Segment masses, lengths, centres of mass and inertias are derived from the body's mass and
height by Winter's table (:func:`pamsim.laws.chain.winter_segments`) unless a field gives
them; derived values stay derived (a file pamsim writes shows them as comments).
"""
from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import field_validator, model_validator

from pamsim.params.base import Params, quantity
from pamsim.params.knee import MuscleParams, PneumaticParams, ValveParams
from pamsim.params.rig import CreepParams, HysteresisParams

JOINTS = ("hip", "knee", "ankle")
SEGMENTS = ("thigh", "shank", "foot")
#: Most muscle pairs a leg holds (each its valve): the kernels' state has a slot for each.
MAX_PAIRS = 4
WINTER = ("Winter (2009), Biomechanics and Motor Control of Human Movement, 4th ed., "
          "Table 4.1 and Fig. 4.1, for the body's mass and height")
SIZING = ("not from a source: chosen by hand (a few dozen runs of examples/leg_gait.toml) "
          "so that the default leg follows the shipped OpenSim gait (hip -17..25 deg, knee "
          "-58..-2 deg, ankle -14..11 deg) under the default joint PID, each muscle within "
          "its contraction range")


class SegmentParams(Params):
    """One segment; an empty field is derived from the body by Winter's table."""

    mass_kg: float | None = quantity(None, "kg", "Segment mass; empty for Winter's", WINTER,
                                     ge=0.0, le=100.0)
    length_m: float | None = quantity(None, "m", "Segment length, proximal to distal joint; "
                                      "empty for Winter's", WINTER, gt=0.0, le=2.0)
    com_fraction: float | None = quantity(None, "-", "Centre of mass from the proximal joint, "
                                          "as a fraction of the length; empty for Winter's",
                                          WINTER, ge=0.0, le=1.0)
    inertia_kgm2: float | None = quantity(None, "kg m^2", "Moment of inertia about the centre "
                                          "of mass; empty for Winter's", WINTER, ge=0.0,
                                          le=100.0)


class LegJointParams(Params):
    """One joint: locked or free, its range, end stops and friction."""

    locked: bool = quantity(False, "-", "Held at its start angle (a braced joint)",
                            "chosen in the scenario")
    low_deg: float = quantity(-90.0, "deg", "Lower end of the range of motion",
                              "chosen: beyond the gait's range", ge=-180.0, le=180.0)
    high_deg: float = quantity(90.0, "deg", "Upper end of the range of motion",
                               "chosen: beyond the gait's range", ge=-180.0, le=180.0)
    neutral_deg: float = quantity(0.0, "deg", "Angle at which the muscles spanning this "
                                  "joint are at their initial contraction", SIZING,
                                  ge=-180.0, le=180.0)
    viscous_Nms: float = quantity(0.5, "N m s/rad", "Viscous friction of the joint",
                                  "not from a source: a bearing's, small against the muscles'",
                                  ge=0.0, le=1.0e3)
    stop_stiffness_Nm: float = quantity(2000.0, "N m/rad", "Stiffness of each end stop",
                                        "not from a source: a stiff rubber stop", ge=0.0,
                                        le=1.0e6)
    stop_damping_Nms: float = quantity(20.0, "N m s/rad", "Damping of each end stop while "
                                       "pressed", "not from a source", ge=0.0, le=1.0e4)

    @model_validator(mode="after")
    def _ordered(self):
        if self.high_deg <= self.low_deg:
            raise ValueError(f"high_deg ({self.high_deg}) must exceed low_deg ({self.low_deg})")
        return self

    @property
    def low(self) -> float:
        """Lower end of the range [rad]."""
        return math.radians(self.low_deg)

    @property
    def high(self) -> float:
        """Upper end of the range [rad]."""
        return math.radians(self.high_deg)

    @property
    def neutral(self) -> float:
        """Neutral angle [rad]."""
        return math.radians(self.neutral_deg)


class LeverParams(Params):
    """A muscle crossing a joint between two attachment points instead of on a pulley.

    One point is ``proximal_mm`` from the joint's axis on one segment, the other
    ``distal_mm`` from it on the other; ``angle_deg`` is the angle at the axis between them
    at the joint's neutral angle. The muscle's path across the joint is the straight line
    between them, ``L = sqrt(a^2 + b^2 - 2 a b cos(gamma))``, with ``gamma = angle -
    s (q - q_neutral)`` (``s`` = +1 for ``direction = "positive"``: the muscle shortens as
    the joint angle grows), and its moment arm ``-dL/dq = s a b sin(gamma) / L`` changes
    with the angle (the law of cosines: e.g. Hawkins & Hull 1990 for muscle paths between
    attachment points). ``gamma`` must stay within 0..180 deg over the joint's range (the
    line may not cross the axis).
    """

    proximal_mm: float = quantity(300.0, "mm", "Distance of one attachment from the joint's "
                                  "axis", "chosen in the scenario", gt=0.0, le=1000.0)
    distal_mm: float = quantity(50.0, "mm", "Distance of the other attachment from the axis",
                                "chosen in the scenario", gt=0.0, le=1000.0)
    angle_deg: float = quantity(90.0, "deg", "Angle at the axis between the attachments at "
                                "the joint's neutral angle", "chosen in the scenario", gt=0.0,
                                lt=180.0)
    direction: Literal["positive", "negative"] = quantity(
        "positive", "-", "The muscle shortens as the joint angle grows (positive: a hip "
        "flexor, a knee extensor, an ankle dorsiflexor) or falls (negative)",
        "chosen in the scenario")

    @property
    def sign(self) -> float:
        """+1 for ``positive``, -1 for ``negative``."""
        return 1.0 if self.direction == "positive" else -1.0

    def path(self, offset: float) -> float:
        """Length [m] of the path across the joint at ``offset = q - q_neutral`` [rad]."""
        a, b = 1e-3 * self.proximal_mm, 1e-3 * self.distal_mm
        gamma = math.radians(self.angle_deg) - self.sign * offset
        return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(gamma))

    def arm(self, offset: float) -> float:
        """Signed moment arm [m] at ``offset = q - q_neutral`` [rad]: ``-dL/dq``."""
        a, b = 1e-3 * self.proximal_mm, 1e-3 * self.distal_mm
        gamma = math.radians(self.angle_deg) - self.sign * offset
        return self.sign * a * b * math.sin(gamma) / self.path(offset)


class LegMuscleParams(Params):
    """One muscle of a pair: its muscle, its moment arm at each joint, its contraction.

    A moment arm is signed: positive when the muscle shortens as the joint angle grows, so
    that its tension turns the joint towards larger angles (a hip flexor, a knee
    extensor, an ankle dorsiflexor); zero where it does not span the joint. At a joint
    with a ``lever_<joint>`` table the muscle crosses between attachment points
    (:class:`LeverParams`), its arm changing with the angle, instead of on a pulley.
    """

    muscle: MuscleParams = MuscleParams()
    arm_hip_mm: float = quantity(0.0, "mm", "Moment arm at the hip (pulley radius, signed)",
                                 SIZING, ge=-300.0, le=300.0)
    arm_knee_mm: float = quantity(0.0, "mm", "Moment arm at the knee (signed)", SIZING,
                                  ge=-300.0, le=300.0)
    arm_ankle_mm: float = quantity(0.0, "mm", "Moment arm at the ankle (signed)", SIZING,
                                   ge=-300.0, le=300.0)
    lever_hip: LeverParams | None = quantity(
        None, "-", "Attachment points across the hip instead of a pulley; empty for the "
        "pulley (arm_hip_mm)", "chosen in the scenario")
    lever_knee: LeverParams | None = quantity(
        None, "-", "Attachment points across the knee instead of a pulley; empty for the "
        "pulley (arm_knee_mm)", "chosen in the scenario")
    lever_ankle: LeverParams | None = quantity(
        None, "-", "Attachment points across the ankle instead of a pulley; empty for the "
        "pulley (arm_ankle_mm)", "chosen in the scenario")
    hysteresis: HysteresisParams | None = quantity(
        None, "-", "Hysteresis of the muscle's force (Maxwell-slip or Bouc-Wen, as the rig's); "
        "empty for none", "fit it on the rig (pamsim fit-dynamic)")
    creep: CreepParams | None = quantity(
        None, "-", "Creep of the muscle's contraction (Kelvin-Voigt, as the rig's); empty for "
        "none", "fit it on the rig (pamsim fit-dynamic)")
    initial_contraction: float = quantity(
        0.15, "-", "Contraction at the joints' neutral angles",
        "as the paper's knee: about half the slack contraction, so the muscle pulls over the "
        "whole range", gt=0.0, lt=1.0)

    @property
    def arm_hip(self) -> float:
        """Moment arm at the hip [m]."""
        return self.arm_hip_mm * 1e-3

    @property
    def arm_knee(self) -> float:
        """Moment arm at the knee [m]."""
        return self.arm_knee_mm * 1e-3

    @property
    def arm_ankle(self) -> float:
        """Moment arm at the ankle [m]."""
        return self.arm_ankle_mm * 1e-3

    @property
    def levers(self) -> tuple[LeverParams | None, LeverParams | None, LeverParams | None]:
        """The lever tables at hip, knee and ankle (None: a pulley, or not spanned)."""
        return (self.lever_hip, self.lever_knee, self.lever_ankle)

    @property
    def arms(self) -> tuple[float, float, float]:
        """Moment arms at hip, knee and ankle [m], a lever's at the joint's neutral angle."""
        return tuple(lever.arm(0.0) if lever is not None else arm
                     for lever, arm in zip(self.levers, (self.arm_hip, self.arm_knee,
                                                         self.arm_ankle)))

    @model_validator(mode="after")
    def _spans_a_joint(self):
        for joint, lever, arm in zip(JOINTS, self.levers, (self.arm_hip_mm, self.arm_knee_mm,
                                                           self.arm_ankle_mm)):
            if lever is not None and arm != 0.0:
                raise ValueError(f"lever_{joint} and arm_{joint}_mm: a muscle crosses the "
                                 f"{joint} on a pulley or a lever, not both; set arm_{joint}_mm "
                                 "= 0 or leave lever_" + joint + " out")
        if not any(self.arms):
            raise ValueError("the muscle spans no joint: give at least one of arm_hip_mm, "
                             "arm_knee_mm, arm_ankle_mm or a lever table")
        if not 0.0 < self.initial_contraction < self.muscle.slack_contraction:
            raise ValueError(f"initial_contraction must be in (0, "
                             f"{self.muscle.slack_contraction:.4f}), the slack contraction of "
                             f"this muscle; got {self.initial_contraction}")
        return self


class LegPairParams(Params):
    """Two muscles on one 5/3 valve (a positive command fills ``a`` and vents ``b``), or
    with ``valve.layout = "3/3-pair"`` on one 3/3 valve each (two commands, ``a``'s then
    ``b``'s, each positive filling its muscle), the valve's other fields for both."""

    name: str = quantity("pair", "-", "Name of the pair (results and messages)", "user",
                         max_length=40, pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")
    a: LegMuscleParams
    b: LegMuscleParams
    valve: ValveParams = ValveParams()



def _pair(name, arms_a, arms_b, radius_mm):
    def muscle(arms):
        return LegMuscleParams(muscle=MuscleParams(radius_mm=radius_mm), arm_hip_mm=arms[0],
                               arm_knee_mm=arms[1], arm_ankle_mm=arms[2])

    return LegPairParams(name=name, a=muscle(arms_a), b=muscle(arms_b))


#: The default pairs: one antagonistic pair per joint and a bi-articular hip-knee pair
#: (rectus femoris: hip flexor and knee extensor; hamstrings: hip extensor, knee flexor),
#: the paper's muscle (300 mm) with the radius and pulleys of :data:`SIZING`.
DEFAULT_PAIRS = (
    _pair("hip", (80.0, 0.0, 0.0), (-80.0, 0.0, 0.0), 12.0),
    _pair("knee", (0.0, 50.0, 0.0), (0.0, -50.0, 0.0), 10.0),
    _pair("ankle", (0.0, 0.0, 30.0), (0.0, 0.0, -30.0), 8.0),
    _pair("rectus-hamstrings", (40.0, 35.0, 0.0), (-40.0, -35.0, 0.0), 10.0),
)


class LegParams(Params):
    """The leg: body, segments, joints, muscle pairs and air (see the module docstring)."""

    PLANT_MODULE: ClassVar[str] = "pamsim.plants.leg"

    body_mass_kg: float = quantity(75.0, "kg", "Body mass the segments are scaled to",
                                   "an adult (Winter's table is per body mass)", gt=1.0, le=300.0)
    height_m: float = quantity(1.75, "m", "Body height the segments are scaled to",
                               "an adult", gt=0.3, le=2.5)
    thigh: SegmentParams = SegmentParams()
    shank: SegmentParams = SegmentParams()
    foot: SegmentParams = SegmentParams()
    hip: LegJointParams = LegJointParams(low_deg=-30.0, high_deg=60.0, neutral_deg=4.0)
    knee: LegJointParams = LegJointParams(low_deg=-120.0, high_deg=5.0, neutral_deg=-30.0)
    ankle: LegJointParams = LegJointParams(low_deg=-40.0, high_deg=30.0, neutral_deg=-2.0)
    pairs: tuple[LegPairParams, ...] = quantity(
        DEFAULT_PAIRS, "-", f"Muscle pairs, each on its 5/3 valve (1 to {MAX_PAIRS})", SIZING,
        min_length=1, max_length=MAX_PAIRS)
    pneumatics: PneumaticParams = PneumaticParams()
    gravity_m_s2: float = quantity(9.81, "m/s^2", "Gravitational acceleration",
                                   "standard gravity", ge=0.0, le=30.0)

    @field_validator("pairs", mode="before")
    @classmethod
    def _array_of_tables(cls, value):
        """A TOML array of tables (``[[plant.pairs]]``) is a list: the pairs, in order."""
        return tuple(value) if isinstance(value, list) else value

    @model_validator(mode="after")
    def _pairs_named_once(self):
        names = [pair.name for pair in self.pairs]
        if len(set(names)) != len(names):
            raise ValueError(f"pairs: each pair needs its own name; got {names}")
        return self

    @model_validator(mode="after")
    def _levers_clear_the_axis(self):
        """A lever's angle at the axis stays within 0..180 deg over its joint's range."""
        for k, pair in enumerate(self.pairs):
            for side in ("a", "b"):
                muscle = getattr(pair, side)
                for joint, lever, limits in zip(JOINTS, muscle.levers, self.joints):
                    if lever is None:
                        continue
                    for end in (limits.low_deg, limits.high_deg):
                        gamma = lever.angle_deg - lever.sign * (end - limits.neutral_deg)
                        if not 0.0 < gamma < 180.0:
                            raise ValueError(
                                f"pairs[{k}].{side}.lever_{joint}: at the {joint}'s "
                                f"{'low' if end == limits.low_deg else 'high'} end ({end:g} "
                                f"deg) the angle at the axis would be {gamma:g} deg (angle_deg "
                                f"{lever.angle_deg:g} - (q - neutral_deg), for direction "
                                f"{lever.direction}): the muscle's line would cross the joint; "
                                "it must stay within 0..180 deg over the range")
        return self

    def segment_values(self):
        """``(lengths, masses, coms, inertias)`` of thigh, shank, foot [SI]: a field's
        value where given, else Winter's for this body."""
        from pamsim.laws.chain import winter_segments

        winter = winter_segments(self.body_mass_kg, self.height_m)
        lengths, masses, coms, inertias = [], [], [], []
        for i, name in enumerate(SEGMENTS):
            s = getattr(self, name)
            length = s.length_m if s.length_m is not None else float(winter.lengths[i])
            mass = s.mass_kg if s.mass_kg is not None else float(winter.masses[i])
            fraction = s.com_fraction if s.com_fraction is not None else float(
                winter.coms[i] / winter.lengths[i])
            if s.inertia_kgm2 is not None:
                inertia = s.inertia_kgm2
            else:  # Winter's radius of gyration, as a fraction of the length used
                gyration = math.sqrt(float(winter.inertias[i]) / float(winter.masses[i])) / float(
                    winter.lengths[i])
                inertia = mass * (gyration * length) ** 2
            lengths.append(length)
            masses.append(mass)
            coms.append(fraction * length)
            inertias.append(inertia)
        return lengths, masses, coms, inertias

    @property
    def joints(self) -> tuple[LegJointParams, LegJointParams, LegJointParams]:
        """Hip, knee, ankle."""
        return (self.hip, self.knee, self.ankle)

    def derived_values(self) -> dict[str, tuple[float, str]]:
        """``{key under [plant]: (value, how it is derived)}`` of every segment field left
        empty: what a file pamsim writes shows as a comment, never as a setting."""
        lengths, masses, coms, inertias = self.segment_values()
        how = "derived: Winter's table for body_mass_kg and height_m"
        out = {}
        for i, name in enumerate(SEGMENTS):
            segment = getattr(self, name)
            values = {"mass_kg": masses[i], "length_m": lengths[i],
                      "com_fraction": coms[i] / lengths[i], "inertia_kgm2": inertias[i]}
            for field, value in values.items():
                if getattr(segment, field) is None:
                    out[f"{name}.{field}"] = (value, how)
        return out


__all__ = ["DEFAULT_PAIRS", "JOINTS", "MAX_PAIRS", "SEGMENTS", "LegJointParams",
           "LegMuscleParams", "LeverParams", "LegPairParams", "LegParams", "SegmentParams"]
