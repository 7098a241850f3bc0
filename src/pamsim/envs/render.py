"""Frames of the knee for ``render_mode="rgb_array"``: a stick figure drawn with numpy.

The thigh is fixed and upright, the knee's pulley at its lower end; the shank hangs
from the knee at the joint angle (theta = 0 straight down, as in the equation of
motion, :mod:`pamsim.laws.joint`; a positive angle swings it to the right of the
image). The two muscles run along the thigh, the flexor on the right, each from an
anchor near the hip to a cable that wraps the pulley: each is drawn at its length
``l0 (1 - eps)`` and its radius ``r0 sin(alpha) / sin(alpha0)`` (the inextensible
braid, ``cos(alpha) = cos(alpha0) (1 - eps)``) for its contraction ``eps`` at the
angle, and coloured by its gauge pressure from blue (atmosphere) to red (supply).
The reference angle is a faint green line from the knee, a little longer than the
shank (its end shows past the ankle when the tracking is exact).

Lengths are to scale; the picture is a schematic of the model (a pulley and two
straight muscles), not of a particular rig. Drawing is plain numpy (anti-aliased
capsules within their bounding boxes), about a millisecond a frame at 320 x 320.
"""
from __future__ import annotations

import math

import numpy as np

from pamsim.plants import knee

#: Frame size [pixels]: height, width.
FRAME_SHAPE = (320, 320)
BACKGROUND = np.array([255.0, 255.0, 255.0], dtype=np.float32)
THIGH, SHANK, PULLEY, CABLE = ((150.0, 150.0, 150.0), (60.0, 60.0, 70.0), (30.0, 30.0, 35.0),
                               (90.0, 90.0, 90.0))
REFERENCE = (20.0, 150.0, 60.0)
#: Muscle colours at atmosphere and at supply pressure (linear in between).
AT_ATMOSPHERE = np.array([70.0, 110.0, 220.0], dtype=np.float32)
AT_SUPPLY = np.array([220.0, 35.0, 30.0], dtype=np.float32)
#: Length of the reference line [shank lengths].
REFERENCE_REACH = 1.15
#: Room between a muscle's anchor and the pulley besides the muscle's rest length [m].
CABLE_ROOM = 0.04


def pressure_colour(pressure: float, atmosphere: float, supply: float) -> np.ndarray:
    """RGB (0..255) of a muscle at an absolute ``pressure`` [Pa]: blue at ``atmosphere``,
    red at ``supply``, linear in the gauge pressure between them (clipped)."""
    share = (pressure - atmosphere) / max(supply - atmosphere, 1e-9)
    share = 0.0 if math.isnan(share) else min(max(share, 0.0), 1.0)
    return AT_ATMOSPHERE + share * (AT_SUPPLY - AT_ATMOSPHERE)


def _capsule(image: np.ndarray, a, b, radius: float, colour, alpha: float = 1.0) -> None:
    """Blend a segment from ``a`` to ``b`` (pixels, x right and y down) of half-width
    ``radius`` [pixels] into ``image``, anti-aliased over one pixel (nothing for a
    non-finite end or radius)."""
    height, width = image.shape[:2]
    (ax, ay), (bx, by) = a, b
    if not all(math.isfinite(v) for v in (ax, ay, bx, by, radius)):
        return
    reach = radius + 1.0
    x0 = max(int(math.floor(min(ax, bx) - reach)), 0)
    x1 = min(int(math.ceil(max(ax, bx) + reach)) + 1, width)
    y0 = max(int(math.floor(min(ay, by) - reach)), 0)
    y1 = min(int(math.ceil(max(ay, by) + reach)) + 1, height)
    if x0 >= x1 or y0 >= y1:
        return
    px = np.arange(x0, x1, dtype=np.float32)[None, :] - ax
    py = np.arange(y0, y1, dtype=np.float32)[:, None] - ay
    dx, dy = bx - ax, by - ay
    length2 = dx * dx + dy * dy
    if length2 > 0.0:
        t = np.clip((px * dx + py * dy) / length2, 0.0, 1.0)
        ex, ey = px - t * dx, py - t * dy
    else:
        ex, ey = px, py
    cover = np.clip(radius + 0.5 - np.sqrt(ex * ex + ey * ey), 0.0, 1.0) * alpha
    patch = image[y0:y1, x0:x1]
    patch += (np.asarray(colour, dtype=np.float32) - patch) * cover[:, :, None]


class Drawing:
    """A frame's size and its two buffers (the background, the image being drawn), which a
    plant's drawing reuses from frame to frame.

    Parameters
    ----------
    shape : (int, int)
        Frame height and width [pixels].
    """

    def __init__(self, shape: tuple[int, int] = FRAME_SHAPE):
        self.shape = (int(shape[0]), int(shape[1]))
        self._background = np.empty((*self.shape, 3), dtype=np.float32)
        self._background[:] = BACKGROUND
        self._image = np.empty_like(self._background)


class KneeDrawing(Drawing):
    """Draws frames of one knee; geometry and pressures from its packed parameters."""

    def frame(self, x: np.ndarray, p: np.ndarray, reference: float | None) -> np.ndarray:
        """The knee in state ``x`` with parameters ``p`` (SI), and the reference angle
        ``reference`` [rad] (None: not drawn), as an (H, W, 3) uint8 RGB array."""
        height, width = self.shape
        pulley, shank = float(p[knee.PULLEY_RADIUS]), float(p[knee.SHANK_LENGTH])
        rest = {base: float(p[base + knee.REST_LENGTH]) for base in (knee.FLEXOR, knee.EXTENSOR)}
        top = max(rest.values()) + CABLE_ROOM + pulley  # the muscles' anchors [m above the knee]
        hip = top + 0.02
        margin = 0.03 * max(shank, hip)
        below = REFERENCE_REACH * shank  # the reference line's reach
        reach_x = max(below, 2.0 * pulley + max(p[b + knee.RADIUS] for b in rest)) + margin
        scale = min(width / (2.0 * reach_x), height / (hip + below + 2.0 * margin))
        cx, cy = 0.5 * width, 0.5 * height + 0.5 * (hip - below) * scale

        def at(wx: float, wy: float):
            return cx + wx * scale, cy - wy * scale

        image = self._image
        np.copyto(image, self._background)
        px = max(1.0, scale * 0.004)  # a line's half-width: 4 mm, at least a pixel
        _capsule(image, at(0.0, 0.0), at(0.0, hip), 3.0 * px, THIGH)  # the thigh, fixed
        _capsule(image, at(-1.6 * pulley, hip), at(1.6 * pulley, hip), 1.5 * px, THIGH)
        theta = float(x[knee.THETA])
        eps0, travel = float(p[knee.EPS0]), pulley * theta
        atmosphere, supply = float(p[knee.P_ATM]), float(p[knee.P_SUPPLY])
        for base, side, pressure, sign in ((knee.FLEXOR, 1.0, x[knee.P_FLEXOR], 1.0),
                                           (knee.EXTENSOR, -1.0, x[knee.P_EXTENSOR], -1.0)):
            l0 = rest[base]
            eps = eps0 + sign * travel / l0
            cos0 = math.cos(float(p[base + knee.BRAID_ANGLE]))
            cos_alpha = min(max(cos0 * (1.0 - eps), 0.0), 1.0)
            radius = float(p[base + knee.RADIUS]) * math.sqrt(1.0 - cos_alpha**2) / math.sqrt(
                max(1.0 - cos0**2, 1e-12))
            end = top - l0 * (1.0 - eps)
            wx = side * pulley
            _capsule(image, at(wx, max(end, 0.0)), at(wx, 0.0), 0.6 * px, CABLE)
            _capsule(image, at(wx, top), at(wx, end), max(radius * scale, px),
                     pressure_colour(float(pressure), atmosphere, supply))
            _capsule(image, at(wx, top), at(wx, top), 1.6 * px, THIGH)  # its anchor
        _capsule(image, at(0.0, 0.0), at(0.0, 0.0), pulley * scale, PULLEY, 0.85)
        tip = (shank * math.sin(theta), -shank * math.cos(theta))
        _capsule(image, at(0.0, 0.0), at(*tip), 3.0 * px, SHANK)
        _capsule(image, at(*tip), at(*tip), 4.5 * px, SHANK)  # the ankle
        _capsule(image, at(0.0, 0.0), at(0.0, 0.0), 1.5 * px, BACKGROUND)  # the axle
        if reference is not None and math.isfinite(reference):
            reach = REFERENCE_REACH * shank  # past the ankle: seen when tracking is exact
            line = (reach * math.sin(reference), -reach * math.cos(reference))
            _capsule(image, at(0.0, 0.0), at(*line), max(0.6 * px, 0.8), REFERENCE, 0.55)
        return (image + 0.5).astype(np.uint8)  # rounded: every value lies in [0, 255]


class LegDrawing(Drawing):
    """Draws frames of one leg (:mod:`pamsim.plants.leg`): the hip fixed at the top, the
    thigh, shank and foot at the joint angles (:func:`pamsim.plants.leg.joint_positions`,
    the leg facing right), and the reference's pose as a faint green figure behind it."""

    def frame(self, x: np.ndarray, p: np.ndarray, reference=None) -> np.ndarray:
        """The leg in state ``x`` with parameters ``p`` (SI), and the reference's joint
        angles ``reference`` [rad] (hip, knee, ankle; None: not drawn), as an (H, W, 3)
        uint8 RGB array."""
        from pamsim.plants import leg

        height, width = self.shape
        lengths = p[leg.LENGTHS:leg.LENGTHS + 3]
        total = float(np.sum(lengths))
        # hanging, the leg spans its length downwards; swung, mostly forward (right)
        scale = min(0.86 * height / total, width / (1.4 * total))
        cx, cy = 0.4 * width, 0.07 * height

        def at(point):
            return cx + float(point[0]) * scale, cy - float(point[1]) * scale

        image = self._image
        np.copyto(image, self._background)
        px = max(1.0, scale * 0.006)
        _capsule(image, at((-0.12 * total, 0.0)), at((0.12 * total, 0.0)), 2.0 * px, THIGH)
        if reference is not None and np.all(np.isfinite(reference)):
            ghost = leg.joint_positions(p, np.asarray(reference, dtype=np.float64))
            for a, b in zip(ghost[:-1], ghost[1:]):
                _capsule(image, at(a), at(b), 2.4 * px, REFERENCE, 0.35)
        q = np.asarray(x[leg.Q:leg.Q + 3], dtype=np.float64)
        if np.all(np.isfinite(q)):
            points = leg.joint_positions(p, q)
            for a, b in zip(points[:-1], points[1:]):
                _capsule(image, at(a), at(b), 3.0 * px, SHANK)
            for point in points[:3]:
                _capsule(image, at(point), at(point), 4.0 * px, PULLEY)
                _capsule(image, at(point), at(point), 1.5 * px, BACKGROUND)
        return np.clip(image + 0.5, 0.0, 255.0).astype(np.uint8)


__all__ = ["FRAME_SHAPE", "Drawing", "KneeDrawing", "LegDrawing", "pressure_colour"]
