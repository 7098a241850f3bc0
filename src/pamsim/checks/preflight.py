"""What a run would refuse, found before it runs.

:func:`~pamsim.run.simulation.simulate` refuses, before it integrates anything, a
duration that is not a whole number of control periods, a control period that is not
a whole number of physics steps, and a start angle at which no muscle pressures hold
the joint at rest. :func:`preflight` makes the same computations (the same functions:
:func:`~pamsim.run.simulation.whole_ratio` and :func:`~pamsim.run.simulation.equilibrium_state`)
on a scenario and reports every refusal as a :class:`~pamsim.config_io.ConfigError`
naming the fields involved, so that ``pamsim check`` rejects exactly what ``pamsim run``
would reject before integrating. It also refuses runs too long to hold in memory
(more than :data:`MAX_CONTROL_SAMPLES` control samples).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pamsim.config_io import ConfigError

#: Most control samples of one run: the states of every sample are kept in memory
#: (for the knee: 8 float64 states, 2 valve commands, the time and the reference with its
#: two derivatives, 112 bytes a sample).
MAX_CONTROL_SAMPLES = 10_000_000


@dataclass(frozen=True)
class StartState:
    """The checked start of a run: its angle [rad], mean gauge pressure [Pa] and state."""

    angle: float
    mean_gauge_pressure: float
    state: np.ndarray
    control_samples: int


def _start_angle(scenario) -> float:
    if scenario.start.angle_deg is not None:
        return math.radians(scenario.start.angle_deg)
    return float(np.asarray(scenario.reference.sample(np.zeros(1)), dtype=np.float64)[0])


def preflight(scenario, source: str = "<scenario>") -> StartState:
    """Check that ``scenario`` can start, and return its start state.

    Raises
    ------
    ConfigError
        With every reason :func:`~pamsim.run.simulation.simulate` would refuse the run
        before integrating, each naming the fields involved.
    """
    from pamsim.run.simulation import equilibrium_state

    sim, controller = scenario.simulation, scenario.controller
    problems, samples = _timing_problems(sim, controller)
    state = angle = mean = None
    try:
        angle = _start_angle(scenario)
        mean = scenario.start.mean_gauge_pressure(scenario.plant)
        state = equilibrium_state(scenario.plant, angle, mean)
    except (ValueError, ArithmeticError) as error:
        given = ("start.angle_deg" if scenario.start.angle_deg is not None
                 else "the reference's first value (start.angle_deg empty)")
        problems.append(f"start: {error} (start at {given}, start.mean_gauge_pressure_bar; "
                        "the muscles and joint of [plant])")
    if state is not None and not np.all(np.isfinite(state)):
        problems.append("start: the rest state is not finite (check the [plant] values)")
    try:  # the controller's model: [model] applied to [plant]
        scenario.controller_model()
    except ValueError as error:
        problems.append(f"model: {error}")
    try:  # what the controller refuses when it is packed (e.g. stiffness on a 5/3 valve)
        from pamsim.controllers import fit_problem
        from pamsim.plants.knee import SPEC, pack
        from pamsim.run.simulation import controller_module_of, pack_controller

        module = controller_module_of(controller)
        problem = fit_problem(module, SPEC)
        if problem is not None:
            raise ValueError(problem)
        model = scenario.controller_model() or scenario.plant
        pack_controller(module, controller, pack(model), model)
    except ValueError as error:
        problems.append(f"controller: {error}")
    if problems:
        raise ConfigError(source, problems)
    return StartState(angle, mean, state, samples)


def _timing_problems(sim, controller) -> tuple[list[str], int]:
    """Problems of a run's duration, control period and step, and its control samples."""
    from pamsim.run.simulation import whole_ratio

    problems = []
    period = controller.sample_period
    samples = 0
    try:
        samples = whole_ratio(sim.duration_s, period, "duration / control period")
    except ValueError as error:
        problems.append(f"simulation.duration_s = {sim.duration_s:g} s must be a whole number of "
                        f"control periods (1 / controller.sample_rate_hz = {period:.6g} s): "
                        f"{error}")
    if samples > MAX_CONTROL_SAMPLES:
        problems.append(f"simulation.duration_s x controller.sample_rate_hz = {samples} control "
                        f"samples; at most {MAX_CONTROL_SAMPLES} (every sample is kept in "
                        "memory): shorten the run or lower the sample rate")
    try:
        whole_ratio(period, sim.time_step_s, "control period / time_step")
    except ValueError as error:
        problems.append(f"simulation.time_step_s = {sim.time_step_s:g} s must divide the control "
                        f"period (1 / controller.sample_rate_hz = {period:.6g} s) a whole number "
                        f"of times: {error}")
    return problems, samples


def preflight_plant(scenario, source: str = "<scenario>") -> None:
    """Check that a plant scenario (:mod:`pamsim.scenarios.plant`) can start: its timing,
    that its controller fits its plant, and that the plant has a start state there.

    Raises
    ------
    ConfigError
        With every reason the run would be refused before integrating.
    """
    from pamsim.controllers import fit_problem
    from pamsim.run.simulation import controller_module_of, plant_module_of

    problems, _ = _timing_problems(scenario.simulation, scenario.controller)
    plant = plant_module_of(scenario.plant)
    fits = False
    try:
        problem = fit_problem(controller_module_of(scenario.controller), plant.SPEC)
        if problem is not None:
            problems.append(f"controller: {problem}")
        fits = problem is None
    except ValueError as error:
        problems.append(f"controller: {error}")
    if fits:  # what the controller reads of the plant (e.g. its valves' layout)
        try:
            controller_module_of(scenario.controller).pack(scenario.controller,
                                                           plant.pack(scenario.plant))
        except ValueError as error:
            problems.append(f"controller: {error}")
    values = scenario.start_values()
    try:
        p = plant.pack(scenario.plant)
        state = np.asarray(plant.start_state(scenario.plant, p, float(values[0])
                                             if values.size == 1 else values), dtype=np.float64)
        if state.shape != (plant.SPEC.n_states,) or not np.all(np.isfinite(state)):
            problems.append(f"start: the plant's start state is {shown_state(state)}, not "
                            f"{plant.SPEC.n_states} finite values (check the [plant] values)")
    except (ValueError, ArithmeticError) as error:
        problems.append(f"start: {error} (at the [start] values, or else the references' "
                        "first values, with the [plant] values)")
    if problems:
        raise ConfigError(source, problems)


def shown_state(state: np.ndarray) -> str:
    """A state vector for a message: its shape, and its values if short."""
    return (np.array2string(state, precision=4) if state.size <= 12
            else f"an array of shape {state.shape}")
