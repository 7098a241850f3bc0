"""Warnings about a scenario or a run that is valid but will not do what it seems to.

- :func:`reachable_range`: the joint angles the knee can hold at rest with one
  muscle at full supply and the other at atmosphere (the static model: the valve
  fully open one way). A reference beyond it cannot be tracked: the response
  flattens at the limit. :func:`reference_warnings` compares a scenario's reference
  over its run with that range.
- :func:`oscillation`: whether a run oscillates, measured from its trajectory (a
  sustained ripple of the joint angle that the reference does not ask for), the one
  definition ``pamsim run``, ``pamsim analyse`` and ``pamsim compare`` report; its
  docstring says how it relates to the linearised loop's verdict.
- :func:`loop_health`: how much of a run the valve command sat at a limit
  (saturation share), and the oscillation verdict.

``pamsim check`` and ``pamsim run`` print these warnings; ``metrics.json`` holds the
figures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Share of the run with the command at a limit above which a run is reported.
SATURATION_WARNING = 0.25
#: Oscillation (:func:`oscillation`): the smallest ripple of the joint angle reported
#: [deg], about the resolution of a 12-bit joint encoder (0.088 deg).
RIPPLE_FLOOR_DEG = 0.1
#: ... how many times the ripple must exceed the reference's content in its band and
#: the tracking error an octave below [-].
RIPPLE_FACTOR = 2.0
#: ... the lowest ripple frequency looked for [Hz]: slower than this is tracking, not ripple.
RIPPLE_MIN_HZ = 1.0
#: ... the share of the second half of the run during which a ripple must be present to be
#: sustained [-]: a ripple in bursts (after each reversal of a gait) is a transient.
SUSTAINED_SHARE = 0.5
#: ... the shortest second half of a run that is judged in motion [s].
RIPPLE_MIN_WINDOW_S = 0.5
#: ... the shortest stretch of a constant reference judged as a hold [s]: its second half
#: starts half a second or more after the step, when a well-damped knee has settled.
HOLD_MIN_S = 1.0
#: Samples of the reference taken to find its extremes (every control instant up to this).
MAX_REFERENCE_SAMPLES = 1_000_000


def _net_torque(plant, theta: float, p_flexor_gauge: float, p_extensor_gauge: float,
                p=None) -> float:
    """Static torque on the joint at rest at ``theta`` [N m] (positive raises theta).

    Each muscle's force is its own static law (``muscle.static_law``, any law of
    :mod:`pamsim.laws.static_models`) evaluated at its gauge pressure [Pa] and
    contraction, so a law that is not proportional to pressure (a threshold stress,
    a pressure-dependent k) is taken at the pressure it holds, not extrapolated from
    another; gravity acts on the shank and the payload at its end, and the plant's
    constant external torque is added (paper Eq. 7 at rest).
    """
    from pamsim.plants.knee import EXTENSOR, FLEXOR, contractions, pack, static_law_of

    j = plant.joint
    p = pack(plant) if p is None else p
    eps1, eps2 = contractions(theta, p)
    law = static_law_of(p)
    muscles = (law(p, FLEXOR, p_flexor_gauge, eps1)
               - law(p, EXTENSOR, p_extensor_gauge, eps2)) * j.pulley_radius
    weight = (0.5 * j.shank_mass_kg + j.payload_kg) * j.gravity_m_s2 * j.shank_length_m
    return muscles + j.external_torque_Nm - weight * math.sin(theta)


def _travel(plant, direction: int) -> float:
    """Farthest angle [rad] in ``direction`` (+1 or -1) before a muscle is slack or stretched.

    Raising theta shortens the flexor (contraction up to its eps_max, where it is
    slack) and lengthens the extensor (down to contraction 0: stretched past its rest
    length); lowering it does the opposite. Each muscle's own rest length and eps_max
    count (``plant.muscles``); at most 90 deg.
    """
    j = plant.joint
    flexor, extensor = plant.muscles
    shortened, lengthened = (flexor, extensor) if direction > 0 else (extensor, flexor)
    slack = (shortened.slack_contraction - j.initial_contraction) * shortened.rest_length
    stretch = j.initial_contraction * lengthened.rest_length
    return min(slack / j.pulley_radius, stretch / j.pulley_radius, math.pi / 2)


def _limit(plant, direction: int) -> float:
    """The farthest angle [rad] in ``direction`` (+1 or -1) the joint holds at full supply."""
    from scipy.optimize import brentq

    from pamsim.plants.knee import pack

    g = plant.pneumatics
    supply = g.supply_pressure - g.atmospheric_pressure
    end = _travel(plant, direction)
    pressures = (supply, 0.0) if direction > 0 else (0.0, supply)
    p = pack(plant)

    def holds(theta: float) -> float:
        return direction * _net_torque(plant, direction * theta, *pressures, p=p)

    grid = np.linspace(0.0, end, 721)
    values = np.array([holds(t) for t in grid])
    if values[0] < 0.0:
        return 0.0
    below = np.flatnonzero(values < 0.0)
    if below.size == 0:
        return direction * end
    k = int(below[0])
    return direction * brentq(holds, grid[k - 1], grid[k], xtol=1e-9)


def reachable_range(plant) -> tuple[float, float]:
    """Lowest and highest joint angle [rad] the knee can hold at rest.

    The static model (paper Eqs. 2 and 7 with no motion): one muscle at the supply's
    gauge pressure, the other at atmosphere, so the net muscle torque is the largest
    the valve can give. Each muscle's force is its own static law at that pressure
    (the law ``pamsim fit-static`` fitted, whether or not it is proportional to
    pressure). The limit is where the torque no longer balances gravity (shank and
    payload) and the plant's external torque, or where a muscle would be slack
    (contraction at its eps_max) or stretched (contraction 0).

    Returns
    -------
    (low, high) : tuple of float
        Angles [rad], ``low <= 0 <= high``.
    """
    return _limit(plant, -1), _limit(plant, +1)


def reference_extremes(scenario) -> tuple[float, float]:
    """Lowest and highest reference angle [rad] over the scenario's run."""
    period = scenario.controller.sample_period
    n = int(round(scenario.simulation.duration_s / period))
    if n + 1 <= MAX_REFERENCE_SAMPLES:
        times = np.arange(n + 1) * period
    else:
        times = np.linspace(0.0, scenario.simulation.duration_s, MAX_REFERENCE_SAMPLES)
    values = np.asarray(scenario.reference.sample(times), dtype=np.float64)
    return float(np.min(values)), float(np.max(values))


def reference_warnings(scenario) -> list[str]:
    """Warnings for a reference that leaves the reachable range, each with the range."""
    low, high = reachable_range(scenario.plant)
    ref_low, ref_high = reference_extremes(scenario)
    supply = scenario.plant.pneumatics.supply_pressure_bar_abs
    law = ", ".join(dict.fromkeys(m.static_law for m in scenario.plant.muscles))
    reach = (f"the joint holds {math.degrees(low):.1f} .. {math.degrees(high):.1f} deg at "
             f"full supply ({supply:g} bar absolute in one muscle, atmosphere in the other; "
             f"static model, {law} law)")
    margin = math.radians(0.05)
    out = []
    for beyond, limit, extreme in ((ref_high > high + margin, high, ref_high),
                                   (ref_low < low - margin, low, ref_low)):
        if beyond:
            out.append(f"the reference reaches {math.degrees(extreme):.1f} deg, but {reach}: "
                       f"the response will flatten near {math.degrees(limit):.1f} deg (a fast "
                       "swing may pass it on its momentum, but cannot stay there)")
    return out


def _reversals(signal: np.ndarray, low: float, high: float) -> int:
    """Swings from at or below ``low`` to at or above ``high``, or back (hysteresis)."""
    above, below = signal >= high, signal <= low
    sides = np.where(above, 1, -1)[above | below]
    return int(np.count_nonzero(np.diff(sides)))


def _direction_changes(values: np.ndarray, tolerance: float) -> int:
    """Changes of direction of a signal; steps no larger than ``tolerance`` are ignored."""
    steps = np.diff(values)
    signs = np.sign(steps[np.abs(steps) > tolerance])
    return int(np.count_nonzero(np.diff(signs)))


@dataclass(frozen=True)
class Oscillation:
    """The measured verdict on a run's oscillation (:func:`oscillation`).

    Attributes
    ----------
    oscillating : bool
        A sustained ripple of the joint angle that the reference does not ask for.
    judged : bool
        False when the run is too short to judge (its second half under
        :data:`RIPPLE_MIN_WINDOW_S` and no hold of the reference long enough);
        ``oscillating`` is then False.
    measured_in : str
        ``"motion"``: the spectrum of the second half of the run; ``"holds"``: the
        second half of each stretch where the reference holds still.
    frequency_hz : float or None
        The ripple's frequency [Hz]: the oscillation's if ``oscillating``, else that of
        the largest ripple the reference does not ask for, too small or not sustained
        (None if there is none, or the run is not judged). From holds, it is counted
        from the ripple's zero crossings.
    ripple_deg : float
        Amplitude of the ripple of the angle [deg]: of a sinusoid with the mean square of
        the angle in the ripple's band (motion), or of what a parabola does not follow
        (holds; the median over the holds).
    reference_deg : float
        Amplitude of the reference in the ripple's band [deg] (0 in holds).
    octave_below_deg : float or None
        Amplitude of the tracking error in the band an octave below [deg] (motion only).
    command_ripple : float
        Amplitude of the (first) valve command in the same band or holds [-] (the
        command spans -1..1).
    window_s : tuple of float
        The second half of the run, ``(start, end)`` [s].
    sustained_share : float
        Share of that half [-] during which the ripple is present (in motion: its
        envelope at least :data:`RIPPLE_FLOOR_DEG` and :data:`RIPPLE_FACTOR` times the
        reference's); in holds, the share of the holds whose ripple reaches the floor.
    """

    oscillating: bool
    judged: bool
    measured_in: str
    frequency_hz: float | None
    ripple_deg: float
    reference_deg: float
    octave_below_deg: float | None
    command_ripple: float
    window_s: tuple[float, float]
    sustained_share: float = 0.0

    def as_dict(self) -> dict:
        """Plain dict, for JSON."""
        return {"oscillating": self.oscillating, "judged": self.judged,
                "sustained_share": self.sustained_share,
                "measured_in": self.measured_in, "frequency_hz": self.frequency_hz,
                "ripple_deg": self.ripple_deg, "reference_deg": self.reference_deg,
                "octave_below_deg": self.octave_below_deg,
                "command_ripple": self.command_ripple, "window_s": list(self.window_s),
                "definition": OSCILLATION_DEFINITION}

    def describe(self) -> str:
        """The measured verdict in one phrase, with its figures."""
        if not self.judged:
            return (f"not judged: the run's second half ({self.window_s[0]:g} .. "
                    f"{self.window_s[1]:g} s) is shorter than {RIPPLE_MIN_WINDOW_S:g} s")
        if self.frequency_hz is None:
            return "no ripple that the reference does not ask for"
        figures = (f"{self.frequency_hz:.3g} Hz ripple of +-{self.ripple_deg:.2g} deg in the "
                   f"angle and +-{self.command_ripple:.2g} in the valve command")
        if not self.oscillating:
            if self.ripple_deg >= RIPPLE_FLOOR_DEG:
                return (f"no sustained ripple: the largest the reference does not ask for, a "
                        f"{figures}, comes in bursts (present {100 * self.sustained_share:.0f} "
                        f"% of the time, under the {100 * SUSTAINED_SHARE:.0f} % of a "
                        "sustained one)")
            return (f"no sustained ripple: the largest the reference does not ask for, a "
                    f"{figures}, is under {RIPPLE_FLOOR_DEG:g} deg")
        if self.measured_in == "holds":
            return (f"a {figures} that does not settle while the reference holds still "
                    f"(over {self.window_s[0]:g} .. {self.window_s[1]:g} s)")
        asked = ("where the reference has none" if self.reference_deg < 1e-3 * self.ripple_deg
                 else f"{self.ripple_deg / self.reference_deg:.3g} times the reference's "
                      "content there")
        return (f"a sustained {figures} over {self.window_s[0]:g} .. {self.window_s[1]:g} s, "
                f"{asked}")


#: The measured definition of oscillation, written beside the figures.
OSCILLATION_DEFINITION = (
    "over the second half of the run, the joint angle carries a sustained ripple of at least "
    f"{RIPPLE_FLOOR_DEG:g} deg amplitude that the reference does not ask for: in a band a third "
    f"of an octave wide at or above {RIPPLE_MIN_HZ:g} Hz, at least {RIPPLE_FACTOR:g} times both "
    "the reference's content there and the tracking error an octave below, and present "
    f"{100 * SUSTAINED_SHARE:.0f} % of the time or more; or, where the reference holds still "
    f"for {HOLD_MIN_S:g} s or more, in the second half of those holds "
    "(pamsim.checks.diagnostics.oscillation)")


def _power(x: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies [Hz] and one-sided power per bin (mean square) of ``x``.

    Its straight-line fit is removed and a Hann window applied; the bins sum to the
    window-weighted mean square, so a sinusoid of amplitude ``a`` gives ``a^2 / 2``.
    """
    x = np.asarray(x, dtype=np.float64)
    i = np.arange(x.size, dtype=np.float64) - 0.5 * (x.size - 1)
    x = x - x.mean() - i * (np.dot(i, x) / np.dot(i, i))
    w = np.hanning(x.size)
    power = 2.0 * np.abs(np.fft.rfft(x * w)) ** 2 / (x.size * np.dot(w, w))
    power[0] *= 0.5
    return np.fft.rfftfreq(x.size, 1.0 / rate), power


def _band_amplitude(f: np.ndarray, power: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Amplitude [same unit as the signal] of a sinusoid with the mean square of the band
    a third of an octave wide about each centre (at least +-2 bins)."""
    step = f[1] - f[0]
    total = np.concatenate(([0.0], np.cumsum(power)))
    lo = np.minimum(centres * 2.0 ** (-1.0 / 6.0), centres - 2.0 * step)
    hi = np.maximum(centres * 2.0 ** (1.0 / 6.0), centres + 2.0 * step)
    first = np.searchsorted(f, lo, side="left")
    last = np.searchsorted(f, hi, side="right")
    return np.sqrt(2.0 * np.maximum(total[last] - total[first], 0.0))


def _envelope(x: np.ndarray, rate: float, centre: float) -> np.ndarray:
    """Amplitude envelope of ``x`` in the octave about ``centre`` [Hz]: a zero-phase
    second-order Butterworth band-pass from centre / sqrt(2) to centre x sqrt(2) (at most
    0.45 x the sample rate), then the magnitude of its analytic signal."""
    from scipy.signal import butter, hilbert, sosfiltfilt

    high = min(centre * math.sqrt(2.0), 0.45 * rate)
    sos = butter(2, [centre / math.sqrt(2.0), high], btype="bandpass", fs=rate, output="sos")
    return np.abs(hilbert(sosfiltfilt(sos, x)))


def _in_motion(rate, reference, angle, command, window) -> Oscillation | None:
    """The spectral test over the second half of the run, then the test that the ripple
    is sustained (None if the half is too short)."""
    angle_deg, reference_deg = np.degrees(angle), np.degrees(reference)
    f, angle_power = _power(angle_deg, rate)
    _, reference_power = _power(reference_deg, rate)
    _, error_power = _power(reference_deg - angle_deg, rate)
    _, command_power = _power(command, rate)
    searched = (f >= RIPPLE_MIN_HZ) & (f <= 0.4 * rate)
    if f.size < 2 or not searched.any():
        return None
    ripple = _band_amplitude(f, angle_power, f)
    asked = _band_amplitude(f, reference_power, f)
    below = _band_amplitude(f, error_power, 0.5 * f)
    peaks = (searched & (ripple >= RIPPLE_FACTOR * asked) & (ripple >= RIPPLE_FACTOR * below)
             & (ripple >= 0.1 * RIPPLE_FLOOR_DEG))  # a smaller one is not worth naming
    if not peaks.any():
        return Oscillation(False, True, "motion", None, 0.0, 0.0, None, 0.0, window)
    qualifies = peaks & (ripple >= RIPPLE_FLOOR_DEG)
    candidates, best = [], None
    for k in np.argsort(-np.where(qualifies if qualifies.any() else peaks, ripple, -np.inf)):
        if not (qualifies[k] if qualifies.any() else peaks[k]) or len(candidates) == 5:
            break
        if any(abs(math.log2(f[k] / f[c])) <= 1 / 3 for c in candidates):
            continue  # the same line seen by an overlapping band
        # bands overlap, so several centres hold the same line: take its top bin
        inside = np.flatnonzero(peaks & (np.abs(np.log2(np.maximum(f, 1e-300) / f[k])) <= 1 / 6))
        k = int(inside[np.argmax(angle_power[inside])]) if inside.size else int(k)
        candidates.append(k)
        present = _envelope(angle_deg, rate, float(f[k]))
        wanted = _envelope(reference_deg, rate, float(f[k]))
        share = float(np.mean((present >= RIPPLE_FLOOR_DEG) & (present >= RIPPLE_FACTOR * wanted)))
        verdict = Oscillation(
            bool(qualifies[k]) and share >= SUSTAINED_SHARE, True, "motion", float(f[k]),
            float(ripple[k]), float(asked[k]), float(below[k]),
            float(_band_amplitude(f, command_power, f[k:k + 1])[0]), window, share)
        if verdict.oscillating:
            return verdict
        best = best or verdict
    return best


def _parabola_residual(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """What a least-squares parabola in ``t`` does not follow of ``x``."""
    tau = (t - t.mean()) / max(float(np.ptp(t)), 1e-12)
    return x - np.polyval(np.polyfit(tau, x, 2), tau)


def _in_holds(t, reference, angle, command, start, window) -> Oscillation | None:
    """The hold test: the ripple left in the second half of each hold of the reference that
    lies in the run's second half (None if there is no such hold)."""
    n = t.size
    step = float(t[-1] - t[0]) / (n - 1)
    edges = np.concatenate(([0], np.flatnonzero(np.diff(reference) != 0.0) + 1, [n]))
    ripples, commands, frequencies = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if (b - a) * step < HOLD_MIN_S - 0.5 * step:  # held over b - a control periods
            continue
        tail = max(a + (b - a) // 2, start)
        if b - tail < 16 or (b - tail) * step < 0.5 * HOLD_MIN_S - 0.5 * step:
            continue
        span = t[tail:b]
        residual = _parabola_residual(span, np.degrees(angle[tail:b]))
        ripples.append(math.sqrt(2.0 * float(np.mean(residual ** 2))))
        commands.append(math.sqrt(2.0 * float(np.mean(
            _parabola_residual(span, command[tail:b]) ** 2))))
        crossings = np.count_nonzero(np.diff(np.signbit(residual)))
        frequencies.append(0.5 * crossings / float(span[-1] - span[0]))
    if not ripples:
        return None
    k = int(np.argsort(ripples)[len(ripples) // 2])  # the median hold
    share = float(np.mean(np.asarray(ripples) >= RIPPLE_FLOOR_DEG))
    return Oscillation(ripples[k] >= RIPPLE_FLOOR_DEG, True, "holds", frequencies[k], ripples[k],
                       0.0, None, commands[k], window, share)


def oscillation(time, reference, angle, command) -> Oscillation:
    """Whether a closed-loop run oscillates: the one definition pamsim uses.

    ``pamsim run`` (``metrics.json`` and its warnings), ``pamsim analyse`` (beside
    the linear verdict), ``pamsim compare`` and ``pamsim sweep`` (a column per run)
    report this verdict; interactive tools call :func:`loop_health`, which calls this.

    The loop oscillates when, over the **second half of the run** (where the start's
    transient is over: what is left is sustained), the joint angle carries a
    **sustained ripple that the reference does not ask for**, found in either of two
    ways:

    - **in motion**: the spectra of the angle, the reference, the tracking error and
      the command over that half (straight line removed, Hann window). For each band
      a third of an octave wide (at least +-2 bins), centred from
      :data:`RIPPLE_MIN_HZ` to 0.4 x the sample rate, the amplitude of a signal in
      the band is that of a sinusoid of the same mean square. A band is a candidate
      when the angle's amplitude there is at least :data:`RIPPLE_FLOOR_DEG` (0.1 deg,
      about the resolution of a 12-bit joint encoder: a smaller ripple is not seen on
      a real knee); at least :data:`RIPPLE_FACTOR` times the reference's amplitude in
      the band (a well-damped loop reproduces what the reference holds there: a
      second-order loop amplifies it twice or more at its resonance only for a
      damping ratio below about 0.25); and at least :data:`RIPPLE_FACTOR` times the
      tracking error's amplitude an octave below (a peak, as a limit cycle makes,
      not the harmonics that friction and the valve's kink add to tracking, which
      fall with frequency). The candidate is **sustained** when the angle's envelope
      in the octave about it (a band-pass and the analytic signal) stays at least
      :data:`RIPPLE_FLOOR_DEG` and :data:`RIPPLE_FACTOR` times the reference's for
      :data:`SUSTAINED_SHARE` of the half or more: a burst after each reversal of a
      gait, which friction rings and the loop damps, is a transient, not a limit
      cycle. The largest sustained candidate is the oscillation.
    - **in holds**: where the reference holds still for :data:`HOLD_MIN_S` or more
      (a square, a table of steps), its steps put content at every frequency, so
      there the test is in time: in the second half of each hold (within the run's
      second half) a settled loop is still, and the ripple is what a parabola through
      the angle does not follow (a slow settling is a parabola); the median hold's
      ripple must reach :data:`RIPPLE_FLOOR_DEG`.

    **How it relates to the linearised loop** (``pamsim analyse``,
    :func:`pamsim.interop.analyse.analyse_loop`): the linear models say whether
    *small* deviations about a rest state grow, with the Coulomb friction's slope
    counted (at rest) or not (in motion). A negative damping ratio in motion means a
    small ripple grows while the knee moves, until the nonlinearities (the valve's
    limits and its closed-centre kink, the saturated Coulomb friction) bound it: the
    nonlinear loop then settles into a **limit cycle**, whose amplitude the linear
    model cannot give and this measurement does. The pamsim knee with its default
    PID is such a case: linearised in motion it is unstable near 11 Hz (damping
    ratio about -0.03), and its run settles into a small limit cycle near that
    frequency, about 0.2 deg in the angle and a few percent of the valve's range,
    far from its limits; ``run`` and ``analyse`` both say so. For the default knee
    under a PID with kd = 0.085 s/rad on the four references of the paper's Table II,
    every run oscillates where the linear motion mode is unstable (kp of 7 /rad and
    above), none where it is damped (kp up to 5 /rad, damping ratio 0.05 and more),
    and at kp = 6 /rad, on the edge (damping ratio 0.003), the gait and the triangle
    do. The verdicts can part for reasons of physics: a loop that is linearly stable can be
    driven into a large limit cycle through the valve's saturation, which the linear
    models do not see; a mode on the edge of stability rings on when the reference
    keeps exciting it; and a loop unstable in motion settles if the reference lets
    the knee rest long enough for the stable rest model to apply.

    Parameters
    ----------
    time : array_like
        Control instants [s], evenly spaced.
    reference, angle : array_like
        Reference and joint angle at those instants [rad].
    command : array_like
        The (first) valve command at those instants [-].

    Returns
    -------
    Oscillation
    """
    t = np.asarray(time, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    command = np.asarray(command, dtype=np.float64)
    n = t.size
    start = n // 2
    window = (float(t[start]), float(t[-1])) if n else (0.0, 0.0)
    length = window[1] - window[0]
    verdicts = []
    if n - start >= 16 and length >= RIPPLE_MIN_WINDOW_S:
        rate = (n - start - 1) / length
        verdicts.append(_in_motion(rate, reference[start:], angle[start:], command[start:],
                                   window))
    if n >= 32:
        verdicts.append(_in_holds(t, reference, angle, command, start, window))
    verdicts = [v for v in verdicts if v is not None]
    if not verdicts:
        return Oscillation(False, False, "motion", None, 0.0, 0.0, None, 0.0, window)
    found = [v for v in verdicts if v.oscillating]
    if found:
        return max(found, key=lambda v: v.ripple_deg)
    return verdicts[-1]  # the holds, where the reference holds still: their test applies


@dataclass(frozen=True)
class LoopHealth:
    """How a closed-loop run used its valve, and whether it oscillated.

    Attributes
    ----------
    saturation_share : float
        Share of the control samples with the command at its lower or upper limit [-].
    command_reversals_per_s : float
        Swings of the command from below a quarter of its range to above three
        quarters and back, per second [1/s]: how hard the valve is worked (a figure,
        not the verdict on oscillation: a small limit cycle makes none).
    reference_reversals_per_s : float
        Direction changes of the reference per second [1/s].
    oscillation : Oscillation
        The measured verdict (:func:`oscillation`).
    """

    saturation_share: float
    command_reversals_per_s: float
    reference_reversals_per_s: float
    oscillation: Oscillation

    @property
    def oscillating(self) -> bool:
        """Whether the run oscillates (:func:`oscillation`)."""
        return self.oscillation.oscillating

    def as_dict(self) -> dict:
        """Plain dict, for JSON."""
        return {"saturation_share": self.saturation_share,
                "command_reversals_per_s": self.command_reversals_per_s,
                "reference_reversals_per_s": self.reference_reversals_per_s,
                "oscillating": self.oscillating, "oscillation": self.oscillation.as_dict()}

    def warnings(self) -> list[str]:
        """One line per problem: saturation, oscillation."""
        out = []
        if self.saturation_share > SATURATION_WARNING:
            out.append(f"the valve command sat at a limit for {100 * self.saturation_share:.0f} % "
                       "of the run: the loop runs open (gains too high, or the reference beyond "
                       "reach), whatever its NRMSE says")
        if self.oscillating:
            large = (self.saturation_share > SATURATION_WARNING
                     or self.oscillation.command_ripple >= 0.5)
            size = ("large: it drives the valve across its range" if large else
                    "small: the nonlinear loop bounds it far from the valve's limits")
            out.append(f"the loop oscillates: {self.oscillation.describe()} (a limit cycle, "
                       f"{size}; lower the gain on the error, or add damping: for the PID, "
                       "lower kp or raise kd; pamsim analyse says whether the linearised "
                       "loop is unstable there, and its margins)")
        return out


def loop_health(result, controller) -> LoopHealth:
    """Saturation share and oscillation of a closed-loop run.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (with a reference).
    controller : controller parameters
        Its controller, for the output limits (a PID's own; the valve's [-1, 1] for a
        controller without them).
    """
    command = np.asarray(result["command"], dtype=np.float64)
    time = np.asarray(result["time"], dtype=np.float64)
    reference = np.asarray(result["reference"], dtype=np.float64)
    verdict = oscillation(time, reference, result["theta"], command)
    low = getattr(controller, "output_min", None)
    high = getattr(controller, "output_max", None)
    if low is None or high is None:
        low, high = -1.0, 1.0  # every valve command lies in [-1, 1]
    span = high - low
    duration = float(time[-1] - time[0]) or 1.0
    if span <= 0.0:
        return LoopHealth(1.0, 0.0, 0.0, verdict)
    tol = 1e-9 * max(1.0, span)
    saturated = float(np.mean((command >= high - tol) | (command <= low + tol)))
    reversals = _reversals(command, low + 0.25 * span, low + 0.75 * span) / duration
    ref_span = float(np.ptp(reference))
    changes = (_direction_changes(reference, 1e-12 * ref_span) / duration if ref_span > 0.0
               else 0.0)
    return LoopHealth(saturated, reversals, changes, verdict)
