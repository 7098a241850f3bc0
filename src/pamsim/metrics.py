"""Tracking metrics of the paper's Table II.

``rmse`` is the root mean square error, ``max_abs_error`` the largest absolute
error (the paper's "MAE" is this *maximum*, not a mean), ``nrmse`` the RMSE in
percent of the reference's span ``max(r) - min(r)``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


def rmse(error: np.ndarray) -> float:
    """Root mean square of ``error``."""
    error = np.asarray(error, dtype=np.float64)
    return float(np.sqrt(np.mean(error**2)))


def max_abs_error(error: np.ndarray) -> float:
    """Largest absolute value of ``error`` (the paper's "MAE")."""
    return float(np.max(np.abs(np.asarray(error, dtype=np.float64))))


def nrmse(error: np.ndarray, reference: np.ndarray) -> float:
    """RMSE in percent of the span of ``reference``.

    Raises
    ------
    ValueError
        If the reference is constant (its span is zero, NRMSE is undefined).
    """
    reference = np.asarray(reference, dtype=np.float64)
    span = float(np.max(reference) - np.min(reference))
    if span <= 0.0:
        raise ValueError("NRMSE is undefined for a constant reference (span 0)")
    return 100.0 * rmse(error) / span


@dataclass(frozen=True)
class TrackingMetrics:
    """Table II metrics of one run, in degrees and percent.

    ``nrmse_pct`` is None when the reference is constant over the run (its span
    is zero), where a normalised error has no meaning.
    """

    rmse_deg: float
    mae_deg: float
    nrmse_pct: float | None

    def nrmse_text(self) -> str:
        """NRMSE for display: ``"2.13 %"``, or ``"n/a (constant reference)"``."""
        return "n/a (constant reference)" if self.nrmse_pct is None else f"{self.nrmse_pct:.3f} %"

    def as_dict(self) -> dict:
        """Plain dict, for JSON."""
        return asdict(self)


def tracking_metrics(reference_rad: np.ndarray, response_rad: np.ndarray) -> TrackingMetrics:
    """Metrics of a response against its reference, both in rad, reported in deg and %."""
    reference = np.degrees(np.asarray(reference_rad, dtype=np.float64))
    error = reference - np.degrees(np.asarray(response_rad, dtype=np.float64))
    span = float(np.max(reference) - np.min(reference))
    return TrackingMetrics(rmse(error), max_abs_error(error),
                           nrmse(error, reference) if span > 0.0 else None)


# --- beyond Table II: step response, valve use, air use ---------------------------------------

#: A reference jump larger than this between two control instants is a step [rad] (5 deg).
STEP_THRESHOLD = np.radians(5.0)


def reference_steps(reference: np.ndarray, hold: int = 1) -> np.ndarray:
    """Indices ``i`` where the reference jumps between ``i - 1`` and ``i`` (more than 5 deg)
    and then holds its new value for at least ``hold`` samples (a step, not a staircase)."""
    reference = np.asarray(reference, dtype=np.float64)
    jumps = np.flatnonzero(np.abs(np.diff(reference)) > STEP_THRESHOLD) + 1
    return np.array([i for i in jumps
                     if np.all(reference[i:i + hold] == reference[i])
                     and i + hold <= reference.size], dtype=np.int64)


def step_response(time, reference, angle, band: float = 0.02,
                  min_hold_s: float = 0.1) -> tuple[float, float]:
    """Largest overshoot [deg] and mean settling time [s] over the reference's steps.

    After each step (to the next one, or the end), the overshoot is the largest
    excursion past the new reference in the step's direction (0 if none), and the
    settling time the time until the error stays within ``band`` of the step's
    size (2 %: the usual definition, e.g. Ogata, Modern Control Engineering,
    sec. 5-3). A step is a jump of more than 5 deg that the reference then holds
    for ``min_hold_s`` (so a gait's held samples are not steps). NaN for both if
    the reference has no step.
    """
    time, reference, angle = (np.asarray(a, dtype=np.float64) for a in (time, reference, angle))
    period = float(np.median(np.diff(time))) if time.size > 1 else 1.0
    steps = reference_steps(reference, hold=max(1, int(round(min_hold_s / period))))
    if steps.size == 0:
        return float("nan"), float("nan")
    ends = np.append(steps[1:], reference.size)
    overshoots, settling = [], []
    for start, end in zip(steps, ends):
        size = reference[start] - reference[start - 1]
        error = angle[start:end] - reference[start]
        overshoots.append(max(0.0, float(np.max(np.sign(size) * error))))
        outside = np.flatnonzero(np.abs(error) > band * abs(size))
        last = start + (outside[-1] + 1 if outside.size else 0)
        settling.append(time[min(last, end - 1)] - time[start])
    return float(np.degrees(max(overshoots))), float(np.mean(settling))


def saturation_share(commands: np.ndarray, limit: float = 0.999) -> float:
    """Share of control instants [%] with a valve command at its limit (either valve)."""
    commands = np.atleast_2d(np.asarray(commands, dtype=np.float64).T).T
    return float(100.0 * np.mean(np.any(np.abs(commands) >= limit, axis=1)))


def command_rms_rate(time, commands) -> float:
    """RMS rate of change of the valve command(s) [1/s] (the larger of the two valves)."""
    commands = np.atleast_2d(np.asarray(commands, dtype=np.float64).T).T
    rates = np.diff(commands, axis=0) / np.diff(np.asarray(time, dtype=np.float64))[:, None]
    return float(np.max(np.sqrt(np.mean(rates**2, axis=0))))


def interval_openings(opening_start, opening_end, held_command, lagged) -> np.ndarray:
    """The valve openings over control intervals, by which :func:`on_supply` judges them.

    An ideal valve opens to the command it holds over the interval (clipped to
    [-1, 1]); a valve with an opening lag is judged by the mean of its opening at the
    interval's two ends (its spool may cross the centre inside the interval).

    Parameters
    ----------
    opening_start, opening_end : array_like (..., 2)
        The states ``valve_opening``, ``valve_opening_extensor`` at each interval's ends.
    held_command : array_like (..., 2)
        The commands the valves held over it.
    lagged : bool or array_like (...)
        Whether each run's valve has an opening lag.
    """
    lagged = np.asarray(lagged)[..., None]
    return np.where(lagged, 0.5 * (np.asarray(opening_start) + np.asarray(opening_end)),
                    np.clip(held_command, -1.0, 1.0))


def on_supply(openings, three_three_pair) -> np.ndarray:
    """Whether each muscle's valve path is open to the supply over each interval.

    With its own 3/3 valve a muscle is on the supply at opening > 0; with a 5/3 valve
    (one command) the flexor is at ``u > 0`` and the extensor at ``u < 0``.

    Parameters
    ----------
    openings : array_like (..., 2)
        :func:`interval_openings` (the second column is read only for a 3/3 pair).
    three_three_pair : bool or array_like (...)
        Whether each run's valves are a 3/3 pair.

    Returns
    -------
    ndarray of bool (..., 2): flexor, extensor.
    """
    openings = np.asarray(openings, dtype=np.float64)
    first = openings[..., 0]
    extensor = np.where(three_three_pair, openings[..., 1] > 0.0, first < 0.0)
    return np.stack([first > 0.0, extensor], axis=-1)


def air_drawn(air_in, openings, three_three_pair) -> tuple[float, float]:
    """Air drawn from the supply by each muscle over a run [kg].

    Over each control interval a muscle whose valve path is open to the supply
    (:func:`on_supply`) takes all the air that enters it from the supply, so the air
    drawn is the growth of the run's quadrature state ``air_in_*`` over those
    intervals; air pushed back into the supply line counts as negative. This is the
    one rule behind every air figure pamsim reports (``pamsim run``, ``compare``,
    ``sweep``, the page, the Gymnasium environments and the FMU).

    Parameters
    ----------
    air_in : array_like (n + 1, 2)
        ``air_in_flexor``, ``air_in_extensor`` [kg] at the n + 1 instants.
    openings : array_like (n, 2)
        :func:`interval_openings` over the n intervals between them.
    three_three_pair : bool
        Whether the valves are a 3/3 pair.
    """
    gained = np.diff(np.asarray(air_in, dtype=np.float64), axis=0)
    supplied = on_supply(openings, three_three_pair)
    return (float(np.sum(gained[:, 0][supplied[:, 0]])),
            float(np.sum(gained[:, 1][supplied[:, 1]])))
