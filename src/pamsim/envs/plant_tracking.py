"""Any plant of a plant scenario tracking its references, as a Gymnasium environment.

``pamsim/LegTracking-v0`` is this environment on the leg (:mod:`pamsim.plants.leg`): by
default the leg of ``pamsim defaults --plant leg`` on the shipped OpenSim gait (hip, knee
and ankle, Delp et al. 2007) at a 1.1 s stride for 11 s. Any plant scenario
(:mod:`pamsim.scenarios.plant`, a plant of your own included) makes one the same way.

One step is one control period of the scenario's controller (1 ms at its default 1 kHz):
the action is the plant's valve commands, held over the period, and the plant is
integrated by pamsim's own compiled loop (:func:`pamsim.engine.loop.advance_batch`,
driven by the table controller), as ``pamsim run`` integrates it.

Spaces, reward and episode (SI unless a name says otherwise):

action
    ``Box(-1, 1, (n,), float64)``: one command per valve the plant has (the leg: one per
    muscle pair). Values outside [-1, 1] are clipped; a non-finite one is an error.
observation
    ``Box(float64)``: the plant's measurements (its ``SPEC.measurements``: for the leg the
    joint angles [rad], their rates [rad/s] and every muscle slot's absolute pressure
    [Pa]), then for each tracked coordinate its reference now and at ``preview`` later
    control instants spaced by ``preview_stride`` periods (held past the end). Unbounded:
    a plant of your own declares no ranges.
reward
    ``-mean_c (e_c / 1 display unit)^2 - air_penalty * V`` per step: the mean over the
    tracked coordinates of the square tracking error at the end of the step, in each
    coordinate's display unit (degrees for the leg's joints), and, for a plant that declares
    its air rule (``air_drawn``, as the leg does), the air ``V`` [NL, ISO 8778] drawn from
    the supply during the step (``info["air_used_NL"]``). Without the penalty an episode's
    mean reward is minus the mean square error averaged over the coordinates.
termination
    A model failure (a non-finite state, a pressure outside (0, supply], a stretched
    muscle): ``terminated`` with ``info["failure"]``, ``info["failure_code"]`` and
    ``info["failure_time_s"]``; that step's reward is ``-failure_cost`` for each control
    period left, and the observation is the last valid one.
truncation
    At the scenario's duration.

``info`` of a step holds ``time_s``, ``error`` (each tracked coordinate's error in its
display unit, by name) and ``command`` (what the valves received).

rendering
    ``render_mode="rgb_array"``: :meth:`PlantTracking.render` returns the plant now as an
    (320, 320, 3) uint8 image, drawn by the plant module's ``drawing`` hook (the leg: a
    stick figure of thigh, shank and foot at the true angles over the reference's pose,
    :class:`pamsim.envs.render.LegDrawing`). A plant without the hook takes no render mode.

:class:`PlantTrackingVector` (``gym.make_vec("pamsim/LegTracking-v0", num_envs=N)``) steps N
of them in one compiled call, parallel over the cores, with Gymnasium's next-step autoreset.
"""
from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from pamsim.controllers import table
from pamsim.engine.dispatch import kernel
from pamsim.envs.knee_tracking import (
    FAILURE_COST,
    RENDER_MODES,
    SeededVectorEnv,
    _actions,
    check_vector_arguments,
)
from pamsim.envs.randomization import PlantRandomization
from pamsim.run.simulation import (
    _prepare_other_plant,
    plant_module_of,
    resolve_method,
)

#: The scenario of ``pamsim/LegTracking-v0`` when none is given.
DEFAULT = "the leg of pamsim defaults --plant leg on the shipped gait"


def default_leg_scenario():
    """The leg of ``pamsim defaults --plant leg``: the default leg on the shipped gait."""
    from pamsim.scenarios.plant import leg_defaults

    return leg_defaults()


def _plant_scenario(scenario):
    from pamsim.scenarios.plant import PlantScenario, load_plant_scenario

    if scenario is None:
        return default_leg_scenario()
    if isinstance(scenario, PlantScenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        from pamsim.checks.files import file_kind

        if file_kind(scenario) == "knee":
            raise ValueError(f"{scenario}: a knee scenario; pamsim/KneeTracking-v0 takes it "
                             "(this environment takes plant scenarios, as the leg's)")
        return load_plant_scenario(scenario)
    raise TypeError("scenario must be a PlantScenario or a plant scenario file; got "
                    f"{type(scenario).__name__}")


class PlantTask:
    """What every episode of a plant tracking environment shares (its arguments are
    :class:`PlantTracking`'s)."""

    def __init__(self, scenario=None, *, preview: int = 5, preview_stride: int = 10,
                 failure_cost: float = FAILURE_COST, render_mode: str | None = None,
                 randomize=None, air_penalty: float = 0.0):
        for name, value, low in (("preview", preview, 0), ("preview_stride", preview_stride, 1)):
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}; got {value!r}")
        for name, value in (("failure_cost", failure_cost), ("air_penalty", air_penalty)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0; got {value!r}")
        self.air_penalty = float(air_penalty)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}; "
                             f"got {render_mode!r}")
        self.scenario = _plant_scenario(scenario)
        plant_mod = plant_module_of(self.scenario.plant)
        self.plant_spec = spec = plant_mod.SPEC
        if render_mode is not None and not hasattr(plant_mod, "drawing"):
            raise ValueError(f"plant {spec.kind!r} has no drawing hook (drawing(shape) in "
                             f"{plant_mod.__name__}): make the environment without a render mode")
        self.plant_module = plant_mod
        self.air_rule = getattr(plant_mod, "air_drawn", None)
        if self.air_penalty > 0.0 and self.air_rule is None:
            raise ValueError(f"air_penalty: plant {spec.kind!r} declares no air rule "
                             f"(air_drawn in {plant_mod.__name__})")
        self.run = run = self.prepare(self.scenario)
        self.randomization = (None if randomize is None
                              else PlantRandomization(randomize, self.scenario))
        self.tableau = resolve_method(self.scenario.simulation.method)
        self.module = kernel(run.plant, run.rhs, table.KIND, self.tableau)
        self.n_commands = int(plant_mod.n_commands(run.p))
        self.n_inputs = len(spec.commands)
        self.m = run.times.size - 1
        self.control_period = float(run.times[1] - run.times[0])
        self.failure_cost = float(failure_cost)
        self.preview_offsets = np.arange(preview + 1, dtype=np.int64) * int(preview_stride)
        self.value_columns = np.array([t.columns[0] for t in spec.tracked], dtype=np.int64)
        self.tracked_states = np.array([t.state for t in spec.tracked], dtype=np.int64)
        self.scales = np.array([t.display_scale for t in spec.tracked])
        self.names = tuple(t.name for t in spec.tracked)
        size = spec.n_measurements + self.value_columns.size * self.preview_offsets.size
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_commands,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float64)

    def prepare(self, scenario):
        """The loop's arrays for a plant scenario of this plant."""
        s = scenario.simulation
        return _prepare_other_plant(
            self.plant_module, scenario.plant, scenario.controller, scenario.references(),
            duration=s.duration_s, time_step=s.time_step_s, start=scenario.start_values(),
            model=None, mean_gauge_pressure=None, disturbances=None,
            pressure_margin=s.pressure_margin)

    def draw(self, rng) -> tuple:
        """One episode's run and its info: the plant drawn from ``rng`` when randomised
        (``info["randomized"]``: the drawn values by dotted path), else the scenario's."""
        if self.randomization is None:
            return self.run, {}
        run, values = self.randomization.draw(rng, self.prepare)
        nominal = self.run
        if (run.p.shape != nominal.p.shape or run.rhs != nominal.rhs
                or not np.array_equal(run.times, nominal.times)
                or int(self.plant_module.n_commands(run.p)) != self.n_commands):
            raise ValueError("domain randomisation changed what every episode must share (the "
                             "flow law, the control instants, the valve commands)")
        return run, {"randomized": values}


class PlantRuns:
    """N runs of one task, stepped together by the compiled ``advance_batch``."""

    def __init__(self, task: PlantTask, n: int, threads: int | None = None):
        run, spec = task.run, task.plant_spec
        self.task, self.n, self.threads = task, n, threads
        self.instants = np.zeros(n, dtype=np.int64)
        self.x = np.zeros((n, spec.n_states))
        self.p_live = np.zeros((n, run.p.size))
        self.models = np.zeros((n, run.model.size))
        self.references = np.zeros((n, *run.reference.shape))
        self.gains = np.zeros((n, task.n_inputs))  # a one-row command table per run
        self.controller_states = np.zeros((n, table.N_STATES))
        self.schedule_values = np.zeros((n, *run.schedule_values.shape))
        self.noise = np.zeros((n, *run.noise.shape))
        self.history = np.zeros((n, run.delay + 1, task.n_inputs))
        self.measurements = np.zeros((n, spec.n_measurements))
        self.applied = np.zeros((n, task.n_inputs))
        self.codes = np.zeros(n, dtype=np.int64)
        self.failed_times = np.zeros(n)
        self.loaded = np.zeros(n, dtype=bool)
        self.air = np.zeros(n)  # the last step's air drawn [NL], with an air penalty
        self._rows = np.arange(n)

    def load(self, r: int, run=None) -> None:
        """Start run ``r`` at ``run``'s start (the scenario's by default), its sensors read
        at instant 0."""
        run = self.task.run if run is None else run
        self.instants[r] = 0
        self.loaded[r] = True
        self.x[r] = run.x0
        self.p_live[r] = run.p
        self.models[r] = run.model
        self.references[r] = run.reference
        for array in (self.history, self.gains, self.controller_states, self.applied):
            array[r] = 0.0
        self.codes[r], self.failed_times[r] = 0, 0.0
        self.task.plant_module.measure_into(self.x[r], self.p_live[r], self.measurements[r])

    def advance(self, actions: np.ndarray, skip: np.ndarray | None = None):
        """Step every run (but those where ``skip`` is True) one control period:
        ``(reward, terminated, truncated, errors)``, ``errors`` (n, coordinates) in each
        coordinate's display unit (meaningless where skipped or failed)."""
        task, run, tableau = self.task, self.task.run, self.task.tableau
        self.gains[:, : task.n_commands] = actions
        before = self.instants.copy()
        start = self.x.copy() if task.air_penalty > 0.0 else None
        if skip is not None:
            self.codes[skip] = -1  # advance_batch leaves a run with a code alone
        task.module.advance_batch(
            self.instants, run.times, run.steps, run.dts, tableau.a, tableau.b, tableau.c,
            self.x, self.p_live, self.models, self.references, self.gains,
            self.controller_states, run.schedule_slots, self.schedule_values, self.noise,
            run.quantum, self.history, run.delay, run.pressure_margin, self.measurements,
            self.applied, self.codes, self.failed_times, threads=self.threads)
        if skip is not None:
            self.codes[skip] = 0
        failed = self.codes > 0
        references = self.references[self._rows[:, None], self.instants[:, None],
                                     task.value_columns[None, :]]
        errors = (references - self.x[:, task.tracked_states]) * task.scales
        reward = -np.mean(errors * errors, axis=1)
        self.air = np.zeros(self.n)
        if start is not None:
            from pamsim.app.air import KG_PER_NORMAL_LITRE

            stepped = np.flatnonzero(~failed if skip is None else ~failed & ~skip)
            for r in stepped:
                held = np.stack([self.applied[r], self.applied[r]])
                self.air[r] = float(np.sum(task.air_rule(np.stack([start[r], self.x[r]]), held,
                                                         self.p_live[r]))) / KG_PER_NORMAL_LITRE
            reward -= task.air_penalty * self.air
        if failed.any():
            reward[failed] = -task.failure_cost * (task.m - before[failed])
            errors[failed] = np.nan
        truncated = (self.instants == task.m) & ~failed
        return reward, failed, truncated, errors

    def observations(self) -> np.ndarray:
        """Every run's observation, shape (n, size)."""
        task = self.task
        index = np.minimum(self.instants[:, None] + task.preview_offsets[None, :], task.m)
        previews = self.references[self._rows[:, None, None], index[:, :, None],
                                   task.value_columns[None, None, :]]  # (n, preview, k)
        return np.concatenate([self.measurements, previews.transpose(0, 2, 1).reshape(
            self.n, -1)], axis=1)

    def info(self, r: int, errors: np.ndarray) -> dict:
        """The step's ``info`` of run ``r``."""
        task = self.task
        out = {"time_s": float(task.run.times[self.instants[r]]),
               "error": dict(zip(task.names, (float(e) for e in errors[r]))),
               "command": self.applied[r, : task.n_commands].copy()}
        if task.air_penalty > 0.0:
            out["air_used_NL"] = float(self.air[r])
        if self.codes[r] > 0:
            code = int(self.codes[r])
            out.update(failure=task.plant_spec.failures.get(code, f"failure {code}"),
                       failure_code=code, failure_time_s=float(self.failed_times[r]))
            out["time_s"] = out["failure_time_s"]
        return out

    def frame(self, r: int, drawing) -> np.ndarray:
        """Run ``r`` now as an RGB image (the scenario's start before its first reset)."""
        run = self.task.run
        if not self.loaded[r]:
            x, p, now = run.x0, run.p, 0
        else:
            x, p, now = self.x[r], self.p_live[r], int(self.instants[r])
        return drawing.frame(x, p, run.reference[now, self.task.value_columns])


class PlantTracking(gym.Env):
    """A plant scenario's plant tracking its references, one control period a step.

    Parameters
    ----------
    scenario : PlantScenario, str or Path, optional
        The plant scenario (or its TOML file): plant, references, duration, control rate
        and integration (its controller's kind is not used: the policy is the controller).
        Default: the leg on the shipped gait (:func:`default_leg_scenario`).
    preview : int
        Future reference samples of each coordinate in the observation (besides the
        present).
    preview_stride : int
        Control periods between two preview samples.
    failure_cost : float
        Cost of a model failure per control period left [display unit^2].
    render_mode : {None, "rgb_array"}
        None (default): no rendering. ``"rgb_array"``: :meth:`render` returns the plant
        now as an (H, W, 3) uint8 image.
    randomize : str, Path, Sweep or dict, optional
        Domain randomisation: a Monte Carlo sweep specification
        (:class:`~pamsim.envs.randomization.PlantRandomization`, as for the knee) from
        which every reset draws the plant; ``info["randomized"]`` holds the values.
    air_penalty : float
        Weight of the air drawn from the supply in the reward [display unit^2 per normal
        litre], for a plant that declares its air rule.

    See the module's documentation for the spaces, the reward and the episode.
    """

    metadata = {"render_modes": list(RENDER_MODES)}

    def __init__(self, scenario=None, *, preview: int = 5, preview_stride: int = 10,
                 failure_cost: float = FAILURE_COST, render_mode: str | None = None,
                 randomize=None, air_penalty: float = 0.0):
        self.task = task = PlantTask(scenario, preview=preview, preview_stride=preview_stride,
                                     failure_cost=failure_cost, render_mode=render_mode,
                                     randomize=randomize, air_penalty=air_penalty)
        self.scenario, self.plant_spec, self.run = task.scenario, task.plant_spec, task.run
        self.n_commands, self.m = task.n_commands, task.m
        self.control_period = task.control_period
        self.action_space, self.observation_space = task.action_space, task.observation_space
        self.metadata = {**self.metadata, "render_fps": 1.0 / task.control_period}
        self.render_mode = render_mode
        self._drawing = task.plant_module.drawing() if render_mode == "rgb_array" else None
        self._runs = PlantRuns(task, 1, threads=1)
        self._done = True

    @property
    def time(self) -> float:
        """Time of the present control instant [s]."""
        return float(self.run.times[self._runs.instants[0]])

    @property
    def state(self) -> np.ndarray:
        """The plant's true state now (a copy; names in ``env.plant_spec.states``, SI)."""
        return self._runs.x[0].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at the scenario's start (at rest at the references' first values)."""
        super().reset(seed=seed)
        run, info = self.task.draw(self.np_random)
        self._runs.load(0, run)
        self._done = False
        return self._runs.observations()[0], info

    def step(self, action):
        """Apply the valve commands for one control period; see the module's documentation."""
        if self._done:
            raise RuntimeError("the episode is over (or was never started): call reset()")
        runs = self._runs
        reward, terminated, truncated, errors = runs.advance(
            _actions(action, (1, self.n_commands)))
        self._done = bool(terminated[0] or truncated[0])
        return (runs.observations()[0], float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), runs.info(0, errors))

    def render(self) -> np.ndarray | None:
        """The plant now as an (H, W, 3) uint8 RGB image (``render_mode="rgb_array"``), or
        None without a render mode; before the first reset, the scenario's start."""
        if self._drawing is None:
            gym.logger.warn("render() was called without a render mode: make the environment "
                            "with render_mode=\"rgb_array\" to get frames")
            return None
        return self._runs.frame(0, self._drawing)


class PlantTrackingVector(SeededVectorEnv):
    """N :class:`PlantTracking` environments stepped together in one compiled call.

    Equal to ``gymnasium.vector.SyncVectorEnv`` over N :class:`PlantTracking` with the same
    arguments (the same observations, rewards, flags and infos for the same actions), with
    the next-step autoreset of Gymnasium's vector environments: the step after a
    sub-environment's episode ends resets it (its action is ignored, its reward is 0).

    Parameters
    ----------
    num_envs : int
        N.
    threads : int, optional
        Threads of the compiled step (default: the cores available).
    **kwargs
        As for :class:`PlantTracking`; with ``render_mode="rgb_array"``, :meth:`render`
        returns a tuple of N frames.
    """

    metadata = {"render_modes": list(RENDER_MODES), "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, threads: int | None = None, **kwargs):
        check_vector_arguments(num_envs, threads)
        render_mode = kwargs.get("render_mode")
        self.task = task = PlantTask(kwargs.pop("scenario", None), **kwargs)
        self.num_envs = int(num_envs)
        self.scenario, self.plant_spec = task.scenario, task.plant_spec
        self.single_action_space = task.action_space
        self.single_observation_space = task.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": 1.0 / task.control_period}
        self.render_mode = render_mode
        self._drawing = task.plant_module.drawing() if render_mode == "rgb_array" else None
        self._runs = PlantRuns(task, self.num_envs, threads)
        self._generators = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    def step(self, actions):
        """Step the N plants one control period (autoresetting those whose episode ended)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        runs, n = self._runs, self.num_envs
        resetting = self._autoreset.copy()
        reward, terminated, truncated, errors = runs.advance(
            _actions(actions, (n, self.task.n_commands)), skip=resetting)
        infos: dict = {}
        for r in range(n):
            if resetting[r]:
                infos = self._reset_one(r, None, infos)
            else:
                infos = self._add_info(infos, runs.info(r, errors), r)
        reward[resetting] = 0.0
        terminated[resetting] = False
        truncated[resetting] = False
        self._autoreset = terminated | truncated
        return runs.observations(), reward, terminated, truncated, infos


__all__ = ["DEFAULT", "PlantTracking", "PlantTrackingVector", "default_leg_scenario"]
