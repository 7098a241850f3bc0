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
    ``-mean_c (e_c / 1 display unit)^2`` per step: the mean over the tracked coordinates
    of the square tracking error at the end of the step, in each coordinate's display
    unit (degrees for the leg's joints). An episode's mean reward is minus the mean
    square error averaged over the coordinates.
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
"""
from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pamsim.controllers import table
from pamsim.engine.dispatch import kernel
from pamsim.envs.knee_tracking import FAILURE_COST, RENDER_MODES, _actions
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

    See the module's documentation for the spaces, the reward and the episode.
    """

    metadata = {"render_modes": list(RENDER_MODES)}

    def __init__(self, scenario=None, *, preview: int = 5, preview_stride: int = 10,
                 failure_cost: float = FAILURE_COST, render_mode: str | None = None):
        for name, value, low in (("preview", preview, 0), ("preview_stride", preview_stride, 1)):
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be a whole number >= {low}; got {value!r}")
        if not (np.isfinite(failure_cost) and failure_cost >= 0.0):
            raise ValueError(f"failure_cost must be a finite number >= 0; got {failure_cost!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}; "
                             f"got {render_mode!r}")
        self.scenario = _plant_scenario(scenario)
        plant_mod = plant_module_of(self.scenario.plant)
        self.plant_spec = spec = plant_mod.SPEC
        if render_mode is not None and not hasattr(plant_mod, "drawing"):
            raise ValueError(f"plant {spec.kind!r} has no drawing hook (drawing(shape) in "
                             f"{plant_mod.__name__}): make the environment without a render mode")
        s = self.scenario.simulation
        self.run = run = _prepare_other_plant(
            plant_mod, self.scenario.plant, self.scenario.controller,
            self.scenario.references(), duration=s.duration_s, time_step=s.time_step_s,
            start=self.scenario.start_values(), model=None, mean_gauge_pressure=None,
            disturbances=None, pressure_margin=s.pressure_margin)
        self.plant_module = plant_mod
        self.tableau = resolve_method(s.method)
        self.module = kernel(run.plant, run.rhs, table.KIND, self.tableau)
        self.n_commands = int(plant_mod.n_commands(run.p))
        self.n_inputs = len(spec.commands)
        self.m = run.times.size - 1
        self.control_period = float(run.times[1] - run.times[0])
        self.failure_cost = float(failure_cost)
        self.preview_offsets = np.arange(preview + 1, dtype=np.int64) * int(preview_stride)
        self._value_columns = np.array([t.columns[0] for t in spec.tracked], dtype=np.int64)
        self._tracked_states = np.array([t.state for t in spec.tracked], dtype=np.int64)
        self._scales = np.array([t.display_scale for t in spec.tracked])
        size = spec.n_measurements + self._value_columns.size * self.preview_offsets.size
        self.action_space = spaces.Box(-1.0, 1.0, (self.n_commands,), np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float64)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.control_period}
        self.render_mode = render_mode
        self._drawing = plant_mod.drawing() if render_mode == "rgb_array" else None
        self._allocate()
        self._done = True

    def _allocate(self) -> None:
        run, spec = self.run, self.plant_spec
        self.instants = np.zeros(1, dtype=np.int64)
        self.x = np.zeros((1, spec.n_states))
        self.p_live = np.zeros((1, run.p.size))
        self.models = np.zeros((1, run.model.size))
        self.references = np.zeros((1, *run.reference.shape))
        self.gains = np.zeros((1, self.n_inputs))  # a one-row command table
        self.controller_states = np.zeros((1, table.N_STATES))
        self.schedule_values = np.zeros((1, *run.schedule_values.shape))
        self.noise = np.zeros((1, *run.noise.shape))
        self.history = np.zeros((1, run.delay + 1, self.n_inputs))
        self.measurements = np.zeros((1, spec.n_measurements))
        self.applied = np.zeros((1, self.n_inputs))
        self.codes = np.zeros(1, dtype=np.int64)
        self.failed_times = np.zeros(1)

    @property
    def time(self) -> float:
        """Time of the present control instant [s]."""
        return float(self.run.times[self.instants[0]])

    @property
    def state(self) -> np.ndarray:
        """The plant's true state now (a copy; names in ``env.plant_spec.states``, SI)."""
        return self.x[0].copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at the scenario's start (at rest at the references' first values)."""
        super().reset(seed=seed)
        run = self.run
        self.instants[0] = 0
        self.x[0] = run.x0
        self.p_live[0] = run.p
        self.models[0] = run.model
        self.references[0] = run.reference
        for array in (self.history, self.gains, self.controller_states, self.applied):
            array[0] = 0.0
        self.codes[0], self.failed_times[0] = 0, 0.0
        self.plant_module.measure_into(self.x[0], self.p_live[0], self.measurements[0])
        self._done = False
        return self._observation(), {}

    def _observation(self) -> np.ndarray:
        index = np.minimum(self.instants[0] + self.preview_offsets, self.m)
        previews = self.references[0][index][:, self._value_columns]  # (preview + 1, k)
        return np.concatenate([self.measurements[0], previews.T.ravel()])

    def step(self, action):
        """Apply the valve commands for one control period; see the module's documentation."""
        if self._done:
            raise RuntimeError("the episode is over (or was never started): call reset()")
        run = self.run
        self.gains[:, : self.n_commands] = _actions(action, (1, self.n_commands))
        before = int(self.instants[0])
        self.module.advance_batch(
            self.instants, run.times, run.steps, run.dts, self.tableau.a, self.tableau.b,
            self.tableau.c, self.x, self.p_live, self.models, self.references, self.gains,
            self.controller_states, run.schedule_slots, self.schedule_values, self.noise,
            run.quantum, self.history, run.delay, run.pressure_margin, self.measurements,
            self.applied, self.codes, self.failed_times, threads=1)
        now = int(self.instants[0])
        errors = (self.references[0, now, self._value_columns]
                  - self.x[0, self._tracked_states]) * self._scales
        info = {"time_s": self.time, "error": dict(zip((t.name for t in self.plant_spec.tracked),
                                                        errors.tolist())),
                "command": self.applied[0, : self.n_commands].copy()}
        terminated = bool(self.codes[0] > 0)
        if terminated:
            code = int(self.codes[0])
            info.update(failure=self.plant_spec.failures.get(code, f"failure {code}"),
                        failure_code=code, failure_time_s=float(self.failed_times[0]))
            info["time_s"] = info["failure_time_s"]
            reward = -self.failure_cost * (self.m - before)
            info["error"] = {name: math.nan for name in info["error"]}
        else:
            reward = -float(np.mean(errors * errors))
        truncated = (now == self.m) and not terminated
        self._done = terminated or truncated
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The plant now as an (H, W, 3) uint8 RGB image (``render_mode="rgb_array"``), or
        None without a render mode; before the first reset, the scenario's start."""
        if self._drawing is None:
            gym.logger.warn("render() was called without a render mode: make the environment "
                            "with render_mode=\"rgb_array\" to get frames")
            return None
        run = self.run
        if self._done and self.instants[0] == 0 and not self.x[0].any():
            x, p, now = run.x0, run.p, 0
        else:
            x, p, now = self.x[0], self.p_live[0], int(self.instants[0])
        reference = run.reference[now, self._value_columns]
        return self._drawing.frame(x, p, reference)


__all__ = ["DEFAULT", "PlantTracking", "default_leg_scenario"]
