"""The knee tracking a reference, as a Gymnasium environment and as a vector of N of them.

One step is one control period of the scenario's controller (1 ms at its default
1 kHz): the action is the valve command(s), held over the period (zero-order
hold), and the plant is integrated by pamsim's own compiled loop
(:func:`pamsim.engine.loop.advance_batch`, driven by the table controller), with
every disturbance of the scenario applied as ``pamsim run`` applies it. The
vector environment steps its N knees in one call of that compiled function,
parallel over the cores.

Spaces, reward and episode (all SI unless a name says otherwise):

action
    ``Box(-1, 1, (n,), float64)``: the command of the 5/3 valve (n = 1), or of the
    flexor's and the extensor's 3/3 valves (n = 2, ``valve.layout = "3/3-pair"``).
    Values outside [-1, 1] are clipped; a non-finite one is an error.
observation
    ``Box(float64)`` of ``4 + preview + 1`` entries: what the controller's sensors
    read (angle [rad], angular rate [rad/s], flexor and extensor absolute pressures
    [Pa], with the scenario's sensor noise and encoder resolution), then the
    reference angle [rad] now and at ``preview`` later control instants spaced by
    ``preview_stride`` periods (held at its last value past the end). Bounds: angle
    and reference in [-pi, pi] rad; pressures in [0, (1 + pressure_margin) x the
    highest supply], where a valid state keeps them; the rate unbounded, and so is
    a channel with sensor noise.
reward
    ``-(e / 1 deg)^2 - air_penalty * V`` per step, with ``e`` the tracking error of
    the true angle at the end of the step and ``V`` the air [NL, ISO 8778] drawn
    from the supply during it, as :mod:`pamsim.app.air` counts it: the net inflow
    of each muscle that the valve connects to the supply (by the sign of its
    opening: the held command, or the mean opening of a lagged spool). The
    mean reward of an episode without air penalty is minus the mean square tracking
    error [deg^2]: the square of Table II's RMSE, bar the first instant.
termination
    A model failure (a non-finite state, a pressure outside (0, supply], a
    stretched muscle): ``terminated`` with ``info["failure"]`` (the reason),
    ``info["failure_code"]`` and ``info["failure_time_s"]``; that step's reward is
    ``-failure_cost`` for each control period left, so a failure never pays, and the
    observation is the last valid one.
truncation
    At the scenario's duration (``duration / control period`` steps).

``info`` of a step holds ``time_s``, ``error_deg``, ``air_used_NL`` and ``command``
(what the valves received, after any transport delay); after a reset with domain
randomisation, ``randomized`` holds the drawn plant values by dotted path.

rendering
    ``render_mode="rgb_array"``: :meth:`KneeTracking.render` returns the knee now as an
    (320, 320, 3) uint8 RGB image (:mod:`pamsim.envs.render`: the thigh fixed, the
    shank at the true angle, the two muscles at their lengths and coloured by pressure,
    the reference angle as a faint line). ``metadata["render_fps"]`` is one frame per
    step (1 / the control period), the frame rate of a video of every step. The
    default ``render_mode=None`` draws nothing and allocates nothing.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pamsim.controllers import table
from pamsim.controllers.pid import PID, PIDParams, pid_update
from pamsim.engine.dispatch import kernel
from pamsim.envs.randomization import PlantRandomization
from pamsim.envs.render import KneeDrawing
from pamsim.interop.air import AIR, OPENINGS, supply_draw
from pamsim.params import BAR
from pamsim.plants import knee
from pamsim.run.simulation import PreparedRun, prepare_closed_loop, resolve_method
from pamsim.scenarios import Scenario, load_scenario
from pamsim.units import normal_litres

#: Default cost of a failure per control period left [deg^2]: a 90 deg error to the end.
FAILURE_COST = 90.0**2
#: Highest supply pressure a scenario accepts [Pa] (``pneumatics.supply_pressure_bar_abs``).
MAX_SUPPLY = 20.0 * BAR
N_SENSED = knee.N_MEASUREMENTS
RENDER_MODES = ("rgb_array",)


def _check_render_mode(render_mode) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None (no rendering) or one of "
                         f"{', '.join(map(repr, RENDER_MODES))}; got {render_mode!r}")



def prepare_scenario(scenario: Scenario) -> PreparedRun:
    """The loop's arrays for ``scenario``, as :meth:`Scenario.run` would integrate it."""
    s, start = scenario.simulation, scenario.start
    return prepare_closed_loop(
        scenario.plant, scenario.controller, scenario.reference, duration=s.duration_s,
        time_step=s.time_step_s,
        start_angle=None if start.angle_deg is None else math.radians(start.angle_deg),
        mean_gauge_pressure=start.mean_gauge_pressure(scenario.plant),
        model=scenario.model.model_of(scenario.plant) if scenario.model.active else None,
        disturbances=scenario.disturbances if scenario.disturbances.active else None,
        pressure_margin=s.pressure_margin)


def _scenario(scenario) -> Scenario:
    if scenario is None:
        return Scenario()
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return load_scenario(scenario)
    raise TypeError(f"scenario must be a Scenario or a scenario file; got {type(scenario).__name__}")


class TrackingTask:
    """What every episode of a tracking environment shares, and how one is drawn.

    Parameters are those of :class:`KneeTracking`.
    """

    def __init__(self, scenario=None, *, preview: int = 5, preview_stride: int = 10,
                 air_penalty: float = 0.0, failure_cost: float = FAILURE_COST,
                 randomize=None, resample_noise: bool = True):
        for name, value, low in (("preview", preview, 0), ("preview_stride", preview_stride, 1)):
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}; got {value!r}")
        for name, value in (("air_penalty", air_penalty), ("failure_cost", failure_cost)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0; got {value!r}")
        self.scenario = _scenario(scenario)
        self.nominal = prepare_scenario(self.scenario)
        self.randomization = (None if randomize is None
                              else PlantRandomization(randomize, self.scenario))
        self.resample_noise = bool(resample_noise)
        self.preview_offsets = np.arange(preview + 1, dtype=np.int64) * int(preview_stride)
        self.air_penalty, self.failure_cost = float(air_penalty), float(failure_cost)
        run = self.nominal
        self.tableau = resolve_method(self.scenario.simulation.method)
        self.module = kernel(run.plant, run.rhs, table.KIND, self.tableau)
        self.n_commands = knee.n_commands(run.p)
        self.m = run.times.size - 1
        self.control_period = float(run.times[1] - run.times[0])
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_commands,), np.float64)
        self.observation_space = self._observation_space()

    def _observation_space(self) -> spaces.Box:
        run = self.nominal
        noisy = np.array(self._sigma()) > 0.0
        # a valid state's pressures lie in (0, highest supply x (1 + margin)]
        supply = MAX_SUPPLY if self.randomization is not None else run.p[knee.PRESSURE_LIMIT]
        p_high = supply * (1.0 + run.pressure_margin)
        low = np.array([-math.pi, -np.inf, 0.0, 0.0])
        high = np.array([math.pi, np.inf, p_high, p_high])
        low[noisy], high[noisy] = -np.inf, np.inf
        size = self.preview_offsets.size
        bound = math.pi if np.all(np.abs(run.reference[:, 0]) <= math.pi) else np.inf
        return spaces.Box(np.concatenate([low, np.full(size, -bound)]),
                          np.concatenate([high, np.full(size, bound)]), dtype=np.float64)

    def _sigma(self):
        s = self.scenario.disturbances.sensors
        return (s.angle_noise_deg, s.rate_noise_deg_s, s.pressure_noise_bar, s.pressure_noise_bar)

    def draw(self, rng: np.random.Generator) -> tuple[PreparedRun, dict]:
        """One episode's run: the plant drawn (if randomised), the sensor noise drawn afresh."""
        info: dict[str, Any] = {}
        scenario, run = self.scenario, self.nominal
        if self.randomization is not None:
            (scenario, run), info["randomized"] = self.randomization.draw(
                rng, lambda s: (s, prepare_scenario(s)))
            self._check_compatible(run)
        if self.resample_noise and run.noise.shape[0]:
            d = scenario.disturbances
            sensors = d.sensors.model_copy(update={"seed": int(rng.integers(0, 2**63 - 1))})
            arrays = d.model_copy(update={"sensors": sensors}).arrays(
                scenario.plant, run.times, run.reference, scenario.reference)
            run = replace(run, noise=arrays[2])
        return run, info

    def _check_compatible(self, run: PreparedRun) -> None:
        nominal = self.nominal
        if (run.rhs != nominal.rhs or run.delay != nominal.delay
                or run.noise.shape != nominal.noise.shape
                or not np.array_equal(run.schedule_slots, nominal.schedule_slots)
                or not np.array_equal(run.times, nominal.times)):
            raise ValueError("domain randomisation changed what every episode must share (the "
                             "flow law, the control instants, the disturbances' kinds)")


class KneeRuns:
    """N knee runs of one task, stepped together by the compiled ``advance_batch``.

    Holds each run's state between steps; :meth:`load` starts run ``r`` afresh and
    :meth:`advance` steps every run not masked out by one control period.
    """

    def __init__(self, task: TrackingTask, n: int, threads: int | None = None):
        run, m = task.nominal, task.m
        self.task, self.n, self.m, self.threads = task, n, m, threads
        self.instants = np.zeros(n, dtype=np.int64)
        self.x = np.zeros((n, knee.N_STATES))
        self.p_live = np.zeros((n, run.p.size))
        self.models = np.zeros((n, run.model.size))
        self.references = np.zeros((n, m + 1, 3))
        self.gains = np.zeros((n, 2))  # a one-row command table per run
        self.controller_states = np.zeros((n, table.N_STATES))
        self.schedule_values = np.zeros((n, *run.schedule_values.shape))
        self.noise = np.zeros((n, *run.noise.shape))
        self.history = np.zeros((n, run.delay + 1, knee.N_INPUTS))
        self.measurements = np.zeros((n, N_SENSED))
        self.applied = np.zeros((n, knee.N_INPUTS))
        self.codes = np.zeros(n, dtype=np.int64)
        self.failed_times = np.zeros(n)
        self._rows = np.arange(n)
        self.loaded = np.zeros(n, dtype=bool)

    def load(self, r: int, run: PreparedRun) -> None:
        """Start run ``r`` at ``run``'s initial state, reading its sensors at instant 0."""
        self.instants[r] = 0
        self.loaded[r] = True
        self.x[r] = run.x0
        self.p_live[r] = run.p
        self.models[r] = run.model
        self.references[r] = run.reference
        self.schedule_values[r] = run.schedule_values
        self.noise[r] = run.noise
        for array in (self.history, self.gains, self.controller_states, self.applied):
            array[r] = 0.0
        self.codes[r], self.failed_times[r] = 0, 0.0
        # the sensors at instant 0, as the loop's control_instant reads them
        self.p_live[r, run.schedule_slots] = run.schedule_values[0]
        y = self.measurements[r]
        knee.measure_into(self.x[r], self.p_live[r], y)
        if run.noise.shape[0]:
            y += run.noise[0]
        q = run.quantum
        on = q > 0.0
        y[on] = q[on] * np.floor(y[on] / q[on] + 0.5)

    def advance(self, actions: np.ndarray, skip: np.ndarray | None = None):
        """Step every run (but those where ``skip`` is True) by one control period.

        Returns ``(reward, terminated, truncated, error_deg, air_NL)``, arrays of n
        (meaningless where skipped).
        """
        task, tableau, run = self.task, self.task.tableau, self.task.nominal
        self.gains[:, : task.n_commands] = actions
        air_before = self.x[:, AIR].copy()
        openings_before = self.x[:, OPENINGS].copy()
        before = self.instants.copy()
        if skip is not None:
            self.codes[skip] = -1  # advance_batch leaves a run with a code alone
        task.module.advance_batch(
            self.instants, run.times, run.steps, run.dts, tableau.a, tableau.b, tableau.c,
            self.x, self.p_live, self.models, self.references, self.gains,
            self.controller_states, run.schedule_slots, self.schedule_values, self.noise,
            run.quantum, self.history, run.delay, run.pressure_margin, self.measurements,
            self.applied, self.codes, self.failed_times, threads=self.threads)
        failed = self.codes > 0
        error = self.references[self._rows, self.instants, 0] - self.x[:, knee.THETA]
        error_deg = knee.TRACKED_SCALE * error
        air = normal_litres(supply_draw(air_before, openings_before, self.x, self.applied,
                                        self.p_live))
        reward = -error_deg * error_deg - task.air_penalty * air
        if failed.any():
            reward[failed] = -task.failure_cost * (self.m - before[failed])
            error_deg[failed], air[failed] = np.nan, np.nan
        truncated = (self.instants == self.m) & ~failed
        return reward, failed, truncated, error_deg, air

    def observations(self) -> np.ndarray:
        """The observation of every run, shape (n, 4 + preview + 1)."""
        offsets = self.task.preview_offsets
        out = np.empty((self.n, N_SENSED + offsets.size))
        out[:, :N_SENSED] = self.measurements
        index = np.minimum(self.instants[:, None] + offsets[None, :], self.m)
        out[:, N_SENSED:] = self.references[self._rows[:, None], index, 0]
        return out

    def frame(self, r: int, drawing: KneeDrawing) -> np.ndarray:
        """Run ``r`` now (its true state, its plant, its reference) as an RGB image; the
        scenario's start before the first reset."""
        if not self.loaded[r]:
            nominal = self.task.nominal
            return drawing.frame(nominal.x0, nominal.p, float(nominal.reference[0, 0]))
        reference = float(self.references[r, self.instants[r], 0])
        return drawing.frame(self.x[r], self.p_live[r], reference)

    def failure_info(self, r: int) -> dict:
        """The failure of run ``r``: reason, code and time [s]."""
        code = int(self.codes[r])
        return {"failure": knee.FAILURES[code], "failure_code": code,
                "failure_time_s": float(self.failed_times[r])}


def _actions(action, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        if a.size == math.prod(shape):
            a = a.reshape(shape)
        else:
            raise ValueError(f"action must have shape {shape} (valve commands in [-1, 1]); "
                             f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite valve commands in [-1, 1]; got {action!r}")
    return np.clip(a, -1.0, 1.0)


class KneeTracking(gym.Env):
    """The paper's knee tracking its scenario's reference, one control period a step.

    Parameters
    ----------
    scenario : Scenario, str or Path, optional
        The scenario (or its TOML file): plant, reference, disturbances, duration,
        control rate (the controller's sample rate) and integration. Default: pamsim's
        defaults (the paper's knee, a +-30 deg sine at 0.5 Hz, 10 s).
    preview : int
        Number of future reference samples in the observation (besides the present).
    preview_stride : int
        Control periods between two preview samples.
    air_penalty : float
        Weight of the air used in the reward [deg^2 per normal litre].
    failure_cost : float
        Cost of a model failure per control period left [deg^2].
    randomize : str, Path, Sweep or dict, optional
        Domain randomisation: a Monte Carlo sweep specification
        (:class:`~pamsim.envs.randomization.PlantRandomization`) from which every
        reset draws the plant.
    resample_noise : bool
        Draw the sensor noise of each episode from the environment's generator (True)
        or keep the scenario's ``disturbances.sensors.seed`` (the noise of ``pamsim run``).
    render_mode : {None, "rgb_array"}
        None (default): no rendering, at no cost. ``"rgb_array"``: :meth:`render`
        returns the knee now as an (H, W, 3) uint8 image (:mod:`pamsim.envs.render`).

    See the module's documentation for the spaces, the reward and the episode.
    """

    metadata = {"render_modes": list(RENDER_MODES)}

    def __init__(self, scenario=None, *, preview: int = 5, preview_stride: int = 10,
                 air_penalty: float = 0.0, failure_cost: float = FAILURE_COST, randomize=None,
                 resample_noise: bool = True, render_mode: str | None = None):
        _check_render_mode(render_mode)
        self.task = TrackingTask(scenario, preview=preview, preview_stride=preview_stride,
                                 air_penalty=air_penalty, failure_cost=failure_cost,
                                 randomize=randomize, resample_noise=resample_noise)
        self.scenario = self.task.scenario
        self.action_space = self.task.action_space
        self.observation_space = self.task.observation_space
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.control_period}
        self.render_mode = render_mode
        self._drawing = KneeDrawing() if render_mode == "rgb_array" else None
        self._runs = KneeRuns(self.task, 1)
        self._done = True

    @property
    def control_period(self) -> float:
        """Length of one step [s]."""
        return self.task.control_period

    @property
    def time(self) -> float:
        """Time of the present control instant [s]."""
        return float(self.task.nominal.times[self._runs.instants[0]])

    @property
    def state(self) -> np.ndarray:
        """The plant's true state now (a copy; names in ``pamsim.plants.knee.STATE_NAMES``, SI)."""
        return self._runs.x[0].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: the plant at rest at the start angle (the plant drawn if randomised)."""
        super().reset(seed=seed)
        run, info = self.task.draw(self.np_random)
        self._runs.load(0, run)
        self._done = False
        return self._runs.observations()[0], info

    def step(self, action):
        """Apply the valve command(s) for one control period; see the module's documentation."""
        if self._done:
            raise RuntimeError("the episode is over (or was never started): call reset()")
        runs = self._runs
        reward, terminated, truncated, error_deg, air = runs.advance(
            _actions(action, (1, self.task.n_commands)))
        info = {"time_s": self.time, "error_deg": float(error_deg[0]),
                "air_used_NL": float(air[0]), "command": runs.applied[0].copy()}
        if terminated[0]:
            info.update(runs.failure_info(0))
            info["time_s"] = info["failure_time_s"]
        self._done = bool(terminated[0] or truncated[0])
        return (runs.observations()[0], float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), info)

    def render(self) -> np.ndarray | None:
        """The knee now as an (H, W, 3) uint8 RGB image (``render_mode="rgb_array"``), or
        None without a render mode.

        The shank is at the true angle and the muscles at the true pressures (what the
        sensors would read before their noise): ``env.state``, after a model failure the
        state in which it was found (a part that is not finite is not drawn). Before the
        first reset: the scenario's start.
        """
        if self._drawing is None:
            gym.logger.warn("render() was called without a render mode: make the environment "
                            "with render_mode=\"rgb_array\" to get frames")
            return None
        return self._runs.frame(0, self._drawing)


def check_vector_arguments(num_envs, threads) -> None:
    """A vector environment's size and thread count, or a ValueError saying what they must be."""
    if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be a whole number >= 1; got {num_envs!r}")
    if threads is not None and (not isinstance(threads, (int, np.integer)) or not
                                1 <= threads <= numba.config.NUMBA_NUM_THREADS):
        raise ValueError(f"threads must be a whole number in [1, "
                         f"{numba.config.NUMBA_NUM_THREADS}]; got {threads!r}")


class SeededVectorEnv(VectorEnv):
    """What pamsim's vector environments share: one generator per sub-environment (seeded
    ``s + i`` by ``reset(seed=s)``), the reset that draws each episode's run from its task
    (``task.draw``) into the runs (``_runs.load``), the true states and the frames."""

    @property
    def states(self) -> np.ndarray:
        """The plants' true states now, shape (N, states) (a copy)."""
        return self._runs.x.copy()

    def _reset_one(self, r: int, seed: int | None, infos: dict) -> dict:
        if seed is not None:
            self._generators[r] = seeding.np_random(seed)[0]
        run, info = self.task.draw(self._generators[r])
        self._runs.load(r, run)
        return self._add_info(infos, info, r)

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every sub-environment (``seed``: None, an int s for s, s + 1, ..., or a list)."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: a list of {self.num_envs} seeds is needed; got "
                                 f"{len(seeds)}")
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        infos: dict = {}
        for r, s in enumerate(seeds):
            infos = self._reset_one(r, s, infos)
        self._autoreset[:] = False
        self._started = True
        return self._runs.observations(), infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """The N plants now, one (H, W, 3) uint8 RGB image each (``render_mode="rgb_array"``,
        as ``SyncVectorEnv`` returns its sub-environments' frames), or None without a
        render mode."""
        if self._drawing is None:
            gym.logger.warn("render() was called without a render mode: make the environment "
                            "with render_mode=\"rgb_array\" to get frames")
            return None
        return tuple(self._runs.frame(r, self._drawing) for r in range(self.num_envs))


class KneeTrackingVector(SeededVectorEnv):
    """N :class:`KneeTracking` environments stepped together in one compiled call.

    Equal to ``gymnasium.vector.SyncVectorEnv`` over N :class:`KneeTracking` with the
    same arguments (the same observations, rewards, flags and infos for the same
    seeds and actions), with the next-step autoreset of Gymnasium's vector
    environments: the step after a sub-environment's episode ends resets it (its
    action is ignored, its reward is 0). ``reset(seed=s)`` seeds sub-environment
    ``i`` with ``s + i``.

    Parameters
    ----------
    num_envs : int
        N, the number of knees.
    threads : int, optional
        Threads of the compiled step (default: the cores available). Every step
        synchronises them, so on a machine that other work keeps busy one thread
        can be the faster (``benchmarks/bench_envs.py`` shows both).
    **kwargs
        As for :class:`KneeTracking`; with ``render_mode="rgb_array"``, :meth:`render`
        returns a tuple of N frames.
    """

    metadata = {"render_modes": list(RENDER_MODES), "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, threads: int | None = None, **kwargs):
        check_vector_arguments(num_envs, threads)
        render_mode = kwargs.pop("render_mode", None)
        _check_render_mode(render_mode)
        self.task = TrackingTask(kwargs.pop("scenario", None), **kwargs)
        self.num_envs = int(num_envs)
        self.scenario = self.task.scenario
        self.single_action_space = self.task.action_space
        self.single_observation_space = self.task.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.control_period}
        self.render_mode = render_mode
        self._drawing = KneeDrawing() if render_mode == "rgb_array" else None
        self._runs = KneeRuns(self.task, self.num_envs, threads)
        self._generators = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    def step(self, actions):
        """Step the N knees one control period (autoresetting those whose episode ended)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        runs, n = self._runs, self.num_envs
        resetting = self._autoreset.copy()
        reward, terminated, truncated, error_deg, air = runs.advance(
            _actions(actions, (n, self.task.n_commands)), skip=resetting)
        stepped = ~resetting
        times = self.task.nominal.times[runs.instants]
        infos = {"time_s": np.where(stepped, times, 0.0), "_time_s": stepped.copy(),
                 "error_deg": np.where(stepped, error_deg, 0.0), "_error_deg": stepped.copy(),
                 "air_used_NL": np.where(stepped, air, 0.0), "_air_used_NL": stepped.copy(),
                 "command": np.where(stepped[:, None], runs.applied, 0.0),
                 "_command": stepped.copy()}
        for r in np.flatnonzero(terminated & stepped):
            failure = runs.failure_info(r)
            infos = self._add_info(infos, failure, r)
            infos["time_s"][r] = failure["failure_time_s"]
        for r in np.flatnonzero(resetting):
            infos = self._reset_one(r, None, infos)
        reward[resetting] = 0.0
        terminated[resetting] = False
        truncated[resetting] = False
        self._autoreset = terminated | truncated
        return runs.observations(), reward, terminated, truncated, infos


class PIDPolicy:
    """The scenario's PID as a policy of the environment: pamsim's own compiled ``pid_update``.

    Stepped through :class:`KneeTracking`, it gives the trajectory of
    :func:`pamsim.simulate` with that PID: it reads the measured angle
    (``observation[0]``) and the reference (``observation[4]``) and returns the
    command (mirrored onto the second valve of a 3/3 pair, as the controller does).

    Parameters
    ----------
    params : PIDParams
        Gains, filter, limits and sample rate (the environment's control rate).
    n_commands : int
        1 (5/3 valve) or 2 (3/3 pair).
    """

    def __init__(self, params: PIDParams, n_commands: int = 1):
        self.pid = PID(params)
        self.gains = self.pid.packed_gains()
        self.n_commands = n_commands
        self.state = None

    def reset(self, observation, angle: float | None = None) -> None:
        """Start at rest: no integral, no derivative, the derivative input of now.

        ``angle`` [rad] is the angle the derivative starts from: by default the
        observed one; :func:`pamsim.simulate` starts its PID from the true angle
        (``env.unwrapped.state[0]``), which differs from it with sensor noise.
        """
        y = float(observation[0]) if angle is None else float(angle)
        self.state = self.pid.initial_state(float(observation[N_SENSED]), y)

    def __call__(self, observation) -> np.ndarray:
        """The command(s) for this observation (updates the PID's state)."""
        if self.state is None:
            self.reset(observation)
        u = pid_update(float(observation[N_SENSED]), float(observation[0]), self.state,
                       self.gains, self.pid.sample_period)
        return np.array([u, -u][: self.n_commands])
