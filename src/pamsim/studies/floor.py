"""``pamsim floor``: how low a square reference's RMSE can go on a plant, whatever the controller.

A square reference scores mostly the moves after its steps, and on a pneumatic
joint those are limited by the valve: the muscles must fill and vent before the
shank moves. This study asks the plant itself. For each step of the scenario's
square it searches the valve command that minimises the integrated squared error
over the step's hold (the squared error integrated until the next step), by
direct optimisation: the command is held over each control period, as any
controller's is, and is free on intervals that are short after the step and
longer later (:func:`command_intervals`); L-BFGS-B searches it within [-1, 1] (for
a pair of 3/3 valves, each valve's command on its own).
Each step starts at rest at the angle held before it, with the mean muscle
pressure of a small grid that gives the lowest error (a controller may have left
any of them there), so the steps are solved independently and each gets its best
start. The run's RMSE floor follows from the steps' errors as Table II scores a
run (:func:`square_floor`).

What it is and is not: the best command *found* on the nominal plant (the
scenario's disturbances and model mismatch are left out), a number that a
controller without preview of the reference cannot be expected to beat, not a
proof that none can (the optimiser finds a local minimum). Controllers that come
within a few percent of it are valve-limited, not badly tuned; a lower floor
needs a larger valve or a higher supply pressure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pamsim.controllers import table
from pamsim.engine.dispatch import kernel
from pamsim.plants import knee
from pamsim.references import SquareReference
from pamsim.run.simulation import (
    SimulationError,
    equilibrium_state,
    no_disturbances,
    resolve_method,
    steps_of,
)
from pamsim.units import BAR

#: Largest physics step [s] of the search (RK3); the best command is scored on the scenario's.
SEARCH_TIME_STEP_S = 1.0e-3

#: The score of a command under which the run fails (a pressure out of range, say).
FAILED_SCORE = 1.0e12

#: Mean gauge pressures [bar] tried at the start of each step (those within supply).
DEFAULT_MEAN_PRESSURES_BAR = (0.5, 1.0, 2.0)


def command_intervals(horizon: float, sample_period: float, fine: int = 30,
                      fine_span: float = 0.25, coarse: int = 8) -> np.ndarray:
    """Edges [s] of the intervals on which the command is free: ``fine`` of them over
    the first ``fine_span`` s after the step (where the move happens), ``coarse`` over
    the rest; each edge on a control instant."""
    fine_span = min(fine_span, horizon)
    edges = np.concatenate([np.linspace(0.0, fine_span, fine + 1),
                            np.linspace(fine_span, horizon, coarse + 1)[1:]])
    edges = np.unique(np.round(edges / sample_period) * sample_period)
    return edges[edges <= horizon + 1e-12]


@dataclass
class StepFloor:
    """The best command found for one step, and what it gives.

    Attributes
    ----------
    start_deg, target_deg : float
        Angle held before the step and the step's target [deg].
    horizon_s : float
        Time from the step to the next one (or the end of the run) [s].
    ise_deg2s : float
        Integrated squared error over the horizon [deg^2 s], as the run's RMSE counts it.
    mean_gauge_pressure_bar : float
        Mean muscle gauge pressure at rest before the step that gave it [bar].
    times, commands, angles_deg : ndarray
        The control instants from the step [s], the command [-] (two columns for a
        3/3 pair, each valve searched on its own) and the angle [deg].
    """

    start_deg: float
    target_deg: float
    horizon_s: float
    ise_deg2s: float
    mean_gauge_pressure_bar: float
    times: np.ndarray = field(repr=False)
    commands: np.ndarray = field(repr=False)
    angles_deg: np.ndarray = field(repr=False)

    @property
    def direction(self) -> str:
        """``"down"`` or ``"up"``."""
        return "down" if self.target_deg < self.start_deg else "up"


@dataclass
class SquareFloor:
    """The RMSE floor of a square-reference run (see the module docstring).

    Attributes
    ----------
    rmse_deg : float
        The run's RMSE [deg] if every step were followed as the best command found does.
    duration_s : float
        The run's length [s] (the RMSE is over all of it).
    step_times : ndarray
        When the reference steps [s].
    steps : list of StepFloor
        One per distinct step (direction and horizon); ``step_of[k]`` indexes it for
        the k-th step of the run.
    step_of : list of int
    """

    rmse_deg: float
    duration_s: float
    step_times: np.ndarray
    steps: list[StepFloor]
    step_of: list[int]

    def summary(self) -> str:
        """Lines for the terminal."""
        lines = [f"RMSE floor of the square run: {self.rmse_deg:.2f} deg over "
                 f"{self.duration_s:g} s ({self.step_times.size} steps)"]
        for s in self.steps:
            lines.append(f"  step {s.start_deg:+.1f} -> {s.target_deg:+.1f} deg: squared error "
                         f"{s.ise_deg2s:.1f} deg^2 s over {s.horizon_s:g} s, from rest at a mean "
                         f"gauge pressure of {s.mean_gauge_pressure_bar:g} bar")
        return "\n".join(lines)

    def to_csv_text(self) -> str:
        """The best command and the angle of each step, one row per control instant from
        the step: ``time_s`` then, per step, its command(s) [-] and angle [deg]."""
        times = self.steps[0].times
        columns, names = [times], ["time_s"]
        for step in self.steps:
            label = f"{step.direction}_{step.horizon_s:g}s" if len(
                {s.direction for s in self.steps}) < len(self.steps) else step.direction
            commands = step.commands.reshape(step.times.size, -1)
            valves = ["command"] if commands.shape[1] == 1 else ["command_flexor",
                                                                 "command_extensor"]
            for k, valve in enumerate(valves):
                columns.append(_padded(commands[:, k], times.size))
                names.append(f"{label}_{valve}")
            columns.append(_padded(step.angles_deg, times.size))
            names.append(f"{label}_theta_deg")
        rows = np.column_stack(columns)
        lines = [",".join(names)] + [",".join("" if np.isnan(v) else f"{v:.9g}" for v in row)
                                     for row in rows]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """The figures, for ``floor.json``."""
        return {"rmse_floor_deg": self.rmse_deg, "duration_s": self.duration_s,
                "step_times_s": self.step_times.tolist(),
                "steps": [{"start_deg": s.start_deg, "target_deg": s.target_deg,
                           "horizon_s": s.horizon_s, "ise_deg2_s": s.ise_deg2s,
                           "mean_gauge_pressure_bar": s.mean_gauge_pressure_bar}
                          for s in self.steps],
                "method": "best valve command found by direct optimisation (L-BFGS-B) on the "
                          "nominal plant, each step from rest at its best mean pressure"}


def _padded(values: np.ndarray, n: int) -> np.ndarray:
    """``values`` then NaN up to length ``n`` (a shorter, last step)."""
    out = np.full(n, np.nan)
    out[: values.size] = values[:n]
    return out


class _StepProblem:
    """One step's command search: the packed run, re-run with each trial command."""

    def __init__(self, plant, start: float, target: float, horizon: float, sample_period: float,
                 time_step: float, method, edges: np.ndarray, pressure_margin: float):
        self.target = target
        self.times = np.arange(int(round(horizon / sample_period)) + 1) * sample_period
        self.steps, self.dts = steps_of(self.times, time_step)
        self.p = knee.pack(plant)
        self.plant = plant
        self.start = start
        m = self.times.size - 1
        self.disturbances = no_disturbances(m)
        self.tableau = resolve_method(method)
        rhs = knee.RHS_BY_LAW[knee.flow_law_name(self.p)]
        self.kernel = kernel("knee", rhs, "table", self.tableau)
        # which free interval each control instant belongs to
        self.which = np.minimum(np.searchsorted(edges, self.times + 1e-12, side="right") - 1,
                                edges.size - 2)
        self.states = np.empty((m + 1, knee.N_STATES))
        self.commands = np.empty((m + 1, knee.N_INPUTS))
        self.x0 = None
        self.pressure_margin = pressure_margin

    def rest(self, mean_gauge_pressure: float) -> None:
        self.x0 = equilibrium_state(self.plant, self.start, mean_gauge_pressure, self.p)

    @property
    def valves(self) -> int:
        """Free commands per instant: 1 (a 5/3 valve) or 2 (a 3/3 pair, each its own)."""
        return 2 if self.p[knee.VALVE_LAYOUT] == knee.THREE_THREE_PAIR else 1

    def command(self, z: np.ndarray) -> np.ndarray:
        """The command at each control instant [-] from the parameters ``z`` (the
        intervals of each valve in turn): shape (m + 1,), or (m + 1, 2) for a 3/3 pair."""
        per_valve = np.clip(z, -1.0, 1.0).reshape(self.valves, -1)[:, self.which]
        return per_valve[0] if self.valves == 1 else per_valve.T

    def _tables(self, zs: np.ndarray) -> np.ndarray:
        return np.stack([table.pack(self.command(z)) for z in zs])

    def run(self, z: np.ndarray):
        """One run under command parameters ``z``: ``(failure code, time)``; states in
        ``self.states``."""
        slots, values, noise, quantum, delay = self.disturbances
        t = self.tableau
        code, _, t_end = self.kernel.run_loop(
            self.x0, self.p, self.p, self.times, self.steps, self.dts, t.a, t.b, t.c,
            np.zeros((self.times.size, 3)), self._tables(z[None])[0], table.initial_state(),
            slots, values, noise, quantum, delay, self.pressure_margin, self.states,
            self.commands)
        return code, t_end

    def _score(self, theta: np.ndarray) -> float:
        error = np.degrees(theta[:-1] - self.target)
        return float(np.sum(error ** 2) * (self.times[1] - self.times[0]))

    def ise(self, z: np.ndarray) -> float:
        """Squared error integrated over the horizon [deg^2 s] (rectangle rule on the
        control instants, as the run's RMSE weighs them); a failed run scores 1e12."""
        code, _ = self.run(z)
        return FAILED_SCORE if code else self._score(self.states[:, knee.THETA])

    def ise_and_gradient(self, z: np.ndarray, h: float = 1.0e-4):
        """:meth:`ise` and its gradient by finite differences (one-sided, inside the
        bounds), the n + 1 runs on the batch engine in parallel."""
        n = z.size
        zs = np.repeat(z[None], n + 1, axis=0)
        signs = np.where(z + h <= 1.0, 1.0, -1.0)
        zs[1 + np.arange(n), np.arange(n)] += signs * h
        runs, m = n + 1, self.times.size - 1
        slots, values, noise, quantum, delay = self.disturbances
        t = self.tableau
        trajectories = np.empty((runs, m + 1, knee.N_STATES))
        codes = np.zeros(runs, dtype=np.int64)
        self.kernel.run_batch(
            np.repeat(self.x0[None], runs, 0), np.repeat(self.p[None], runs, 0),
            np.repeat(self.p[None], runs, 0), self.times, self.steps, self.dts, t.a, t.b, t.c,
            np.zeros((1, m + 1, 3)), np.zeros(runs, dtype=np.int64), self._tables(zs),
            np.zeros((runs, table.N_STATES)), slots, np.repeat(values[None], runs, 0),
            np.repeat(noise[None], runs, 0), quantum, delay, self.pressure_margin, True,
            trajectories, np.empty((runs, m + 1, knee.N_INPUTS)), np.empty((runs, 3)), codes,
            np.zeros(runs))
        scores = np.array([FAILED_SCORE if codes[r] else
                           self._score(trajectories[r, :, knee.THETA]) for r in range(runs)])
        return scores[0], (scores[1:] - scores[0]) / (signs * h)


def _search(problem: _StepProblem, edges: np.ndarray, max_iterations: int):
    from scipy.optimize import minimize

    n = edges.size - 1
    toward = -1.0 if problem.target < problem.start else 1.0
    z0 = np.zeros((problem.valves, n))  # fully open toward the target, first tenth of the time
    z0[0, : max(1, n // 10)] = toward
    if problem.valves == 2:  # the extensor's 3/3 valve: vent while the flexor fills
        z0[1, : max(1, n // 10)] = -toward
    z0 = z0.ravel()
    return minimize(problem.ise_and_gradient, z0, jac=True, method="L-BFGS-B",
                    bounds=[(-1.0, 1.0)] * z0.size,
                    options={"maxiter": max_iterations, "ftol": 1e-7})


def square_floor(scenario, *, mean_pressures_bar=DEFAULT_MEAN_PRESSURES_BAR,
                 fine_intervals: int = 30, coarse_intervals: int = 8,
                 max_iterations: int = 200, progress=None) -> SquareFloor:
    """The RMSE floor of ``scenario``'s square-reference run (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        A knee scenario whose reference is a square; its plant, duration, time step,
        tableau and controller sample rate are used (its controller, disturbances and
        model are not).
    mean_pressures_bar : sequence of float
        Mean gauge pressures [bar] tried at rest before each step; those the supply
        cannot give, or that cannot hold the joint, are skipped.
    fine_intervals, coarse_intervals : int
        Free command intervals after the step and over the rest of the hold.
    max_iterations : int
        L-BFGS-B iterations per search.
    progress : callable, optional
        Called with ``(done, total)`` after each search.

    Raises
    ------
    ValueError
        If the reference is not a square, or no mean pressure can hold the joint.
    """
    reference = scenario.reference
    if not isinstance(reference, SquareReference):
        raise ValueError(f"the floor is computed for a square reference; this scenario's is "
                         f"{reference.kind!r}")
    duration = scenario.simulation.duration_s
    ts = 1.0 / scenario.controller.sample_rate_hz
    half = 0.5 * reference.period_s
    step_times = np.arange(half, duration - 1e-9, half)
    if step_times.size == 0:
        raise ValueError(f"the square does not step within the run ({duration:g} s, period "
                         f"{reference.period_s:g} s)")
    high, low = math.radians(reference.high_deg), math.radians(reference.low_deg)
    supply_bar = (scenario.plant.pneumatics.supply_pressure
                  - scenario.plant.pneumatics.atmospheric_pressure) / BAR
    pressures = [float(b) for b in mean_pressures_bar if 0.0 < b < supply_bar]
    if not pressures:
        raise ValueError(f"no mean pressure of {list(mean_pressures_bar)} bar lies within the "
                         f"supply's {supply_bar:g} bar (gauge)")
    # distinct steps: (direction, horizon)
    keys, step_of = [], []
    for k, t in enumerate(step_times):
        down = k % 2 == 0  # the square starts high
        horizon = round(min(half, duration - t) / ts) * ts
        key = (down, horizon)
        if key not in keys:
            keys.append(key)
        step_of.append(keys.index(key))
    total = len(keys) * len(pressures)
    done = 0
    steps = []
    for down, horizon in keys:
        start, target = (high, low) if down else (low, high)
        edges = command_intervals(horizon, ts, fine_intervals, coarse=coarse_intervals)
        sim = scenario.simulation
        # searched on RK3 at 1 ms (or the scenario's step, if coarser), scored on the scenario's
        problem = _StepProblem(scenario.plant, start, target, horizon, ts,
                               max(sim.time_step_s, SEARCH_TIME_STEP_S), "rk3", edges,
                               sim.pressure_margin)
        scored = _StepProblem(scenario.plant, start, target, horizon, ts, sim.time_step_s,
                              sim.method, edges, sim.pressure_margin)
        best = None
        for bar in pressures:
            try:
                problem.rest(bar * BAR)
            except ValueError:
                done += 1
                continue
            result = _search(problem, edges, max_iterations)
            if best is None or result.fun < best[0].fun:
                best = (result, bar)
            done += 1
            if progress is not None:
                progress(done, total)
        if best is None:
            raise ValueError(f"no mean pressure of {pressures} bar holds the joint at rest at "
                             f"{math.degrees(start):.4g} deg")
        result, bar = best
        scored.rest(bar * BAR)
        code, t_end = scored.run(result.x)
        if code:
            raise SimulationError(knee.FAILURES[code], t_end,
                                  dict(zip(knee.STATE_NAMES, scored.states[-1])))
        degrees = ((reference.high_deg, reference.low_deg) if down
                   else (reference.low_deg, reference.high_deg))
        steps.append(StepFloor(*degrees, horizon,
                               scored.ise(result.x), bar, scored.times.copy(),
                               scored.command(result.x), np.degrees(scored.states[:, 0])))
    squared = sum(steps[i].ise_deg2s for i in step_of)
    return SquareFloor(math.sqrt(squared / duration), duration, step_times, steps, step_of)


def plot_floor(floor: SquareFloor, compare: dict | None = None, note: str = ""):
    """Angle and command of the best command found for each step.

    ``compare`` maps a label to a closed-loop run's ``(times [s], angle [deg])`` over
    each of ``floor.steps`` (the time measured from that step), drawn beside it;
    ``note`` is a line under the title (say which values of the plant were chosen).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(floor.steps), figsize=(5.5 * len(floor.steps), 5.5),
                             sharex=True, squeeze=False)
    for column, step in enumerate(floor.steps):
        top, bottom = axes[0, column], axes[1, column]
        top.axhline(step.target_deg, color="0.6", lw=1, label="reference")
        top.plot(step.times, step.angles_deg, color="C0", lw=1.6,
                 label=f"best command found ({step.ise_deg2s:.0f} deg$^2$ s)")
        for i, (label, windows) in enumerate((compare or {}).items()):
            t, angle = windows[column]
            top.plot(t, angle, lw=1.0, color=f"C{i + 1}", label=label)
        top.set_ylabel("angle [deg]")
        top.set_title(f"step {step.start_deg:+.0f} -> {step.target_deg:+.0f} deg "
                      f"(rest at {step.mean_gauge_pressure_bar:g} bar mean)")
        top.legend(fontsize=8)
        commands = step.commands.reshape(step.times.size, -1)
        labels = ["5/3 valve"] if commands.shape[1] == 1 else ["flexor's 3/3", "extensor's 3/3"]
        for k, label in enumerate(labels):
            bottom.step(step.times, commands[:, k], where="post", color=f"C{k}", label=label)
        if commands.shape[1] > 1:
            bottom.legend(fontsize=8)
        bottom.set_ylim(-1.1, 1.1)
        bottom.set_ylabel("valve command [-]")
        bottom.set_xlabel("time after the step [s]")
    fig.suptitle(f"Square RMSE floor {floor.rmse_deg:.2f} deg: the best valve command found "
                 f"(nominal plant)" + (f"\n{note}" if note else ""), fontsize=11)
    fig.tight_layout()
    return fig
