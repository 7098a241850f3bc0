"""Controller tuning with the batch engine: ``tune_pid`` and ``pamsim tune``.

Minimises the NRMSE over a set of references (mean or worst, over the runs)
by the cross-entropy method in log-gain space: each iteration draws a
population of the gains the controller declares tunable (kp, ki, kd for the
PID; see each controller module's ``TUNABLE``), runs every candidate on every
reference in one parallel batch (with the scenario's disturbances and model
mismatch), and refits the sampling distribution to the best fifth. The tuned
gains are reported next to the scenario's own, and checked with each gain
changed by +-20 %, so that a gain on the edge of instability is visible.

Each gain is searched between its start value / ``span`` and x ``span`` (10 by
default), within its field's allowed range. A tuned gain within
:data:`BOUND_TOLERANCE` of a bound of that range is reported with the bound and
where it comes from (the span, or the field's allowed range): the best value may
lie beyond a span's bound. A reference whose +-20 % figure is worse with the tuned
gains than with the start gains is reported too. Both go to the result's ``warnings``,
printed by ``pamsim tune`` and written to ``tune.json``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pamsim.params.base import field_bounds, field_owner
from pamsim.references import GaitReference, SineReference, SquareReference, TriangleReference
from pamsim.run.batch import simulate_batch
from pamsim.run.simulation import SimulationError
from pamsim.scenarios import Scenario, dump_scenario

#: References of the paper's Table II, by name (pamsim's conventions).
STANDARD_REFERENCES = {"square": SquareReference(), "triangle": TriangleReference(),
                       "sine": SineReference(), "gait": GaitReference()}
#: Allowed factors of the search range (``span``, ``--span``) [-], inclusive.
SPAN_RANGE = (1.1, 1000.0)
DEFAULT_SPAN = 10.0
#: A tuned gain within this relative distance of a bound of its search range is at it [-].
BOUND_TOLERANCE = 0.01
#: Relative change of every gain in the robustness check [-].
ROBUSTNESS_STEP = 0.2
SPAN_LIMIT, ALLOWED_LIMIT = "span", "allowed range"


def span_problem(span) -> str | None:
    """Why ``span`` cannot be a search range factor, or None when it can."""
    try:
        value = float(span)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(span, bool) or not math.isfinite(value) or not (
            SPAN_RANGE[0] <= value <= SPAN_RANGE[1]):
        return (f"must be a factor between {SPAN_RANGE[0]:g} and {SPAN_RANGE[1]:g} (each gain "
                f"is searched between its start value / span and x span); got {span!r}")
    return None


def _tidy(value: float) -> float:
    """``value`` rounded to 12 significant digits: a product of two typed numbers without
    its last-bit noise (0.3 x 3 is 0.9, not 0.8999999999999999)."""
    return float(f"{value:.12g}")


def search_range(controller, span: float = DEFAULT_SPAN) -> dict[str, dict]:
    """Where ``tune_pid`` searches each tunable gain of ``controller``.

    Returns
    -------
    dict
        By gain: ``start`` (the controller's value, at least 1e-3 and inside the allowed
        range), ``low`` and ``high`` (the bounds searched), and ``low_from``,
        ``high_from``: ``"span"`` where a bound is start / span or start x span,
        ``"allowed range"`` where the field's own range is the narrower.
    """
    out = {}
    for name in tunable(controller):
        allowed_low, allowed_high = gain_range(controller, name)
        start = min(max(max(gain_of(controller, name), 1e-3), allowed_low), allowed_high)
        low, high = _tidy(start / span), _tidy(start * span)
        low_from = high_from = SPAN_LIMIT
        if allowed_low >= low:
            low, low_from = max(allowed_low, math.ulp(0.0)), ALLOWED_LIMIT
        if allowed_high <= high:
            high, high_from = allowed_high, ALLOWED_LIMIT
        out[name] = {"start": start, "low": low, "high": high, "low_from": low_from,
                     "high_from": high_from}
    return out


def at_bound(value: float, bounds: dict, tolerance: float = BOUND_TOLERANCE) -> dict | None:
    """Whether a tuned gain sits at a bound of its search range (within ``tolerance``,
    relative), and which: ``{"side": "lower"|"upper", "bound": ..., "from": "span"|"allowed
    range"}``, or None."""
    distances = []
    for side in ("low", "high"):
        bound = bounds[side]
        distance = abs(value - bound) / max(abs(bound), 1e-300)
        if distance <= tolerance:
            distances.append((distance, side))
    if not distances:
        return None
    side = min(distances)[1]
    return {"side": "lower" if side == "low" else "upper", "bound": bounds[side],
            "from": bounds[f"{side}_from"]}


def bound_warning(name: str, value: float, where: dict, bounds: dict, span: float) -> str:
    """One line saying that gain ``name`` sits at a bound, which, and what to do."""
    if where["from"] == SPAN_LIMIT:
        how = "/" if where["side"] == "lower" else "x"
        return (f"{name} = {value:.6g} is at the {where['side']} end of its search range "
                f"({bounds['start']:.6g} {how} span {span:g} = {where['bound']:.6g}): the best "
                f"value may lie beyond it; rerun with a larger span (--span), or from tuned.toml")
    return (f"{name} = {value:.6g} is at the {where['side']} end of its field's allowed range "
            f"({where['bound']:.6g}): the search cannot go further")


def robustness_warnings(result) -> list[str]:
    """A line per reference whose worst NRMSE with each gain changed by +-20 % is worse
    with the tuned gains than with the start gains (both figures given)."""
    out = []
    for name in result.references:
        before = result.default_robustness_worst.get(name)
        after = result.robustness_worst.get(name)
        if after is None and before is not None:
            out.append(f"{name}: with each tuned gain changed by +-{100 * ROBUSTNESS_STEP:.0f} %, "
                       f"a run fails (the start gains' worst NRMSE was {before:.3f} %): the tuned "
                       "gains sit near the edge of what the loop tolerates")
        elif after is not None and before is not None and after > before * (1.0 + 1e-9):
            out.append(f"{name}: the worst NRMSE with each gain changed by "
                       f"+-{100 * ROBUSTNESS_STEP:.0f} % rose from {before:.3f} % (start gains) "
                       f"to {after:.3f} % (tuned gains): the tuned gains are more sensitive to a "
                       "gain error than the start gains; weigh the gain in NRMSE against it")
    return out


def tunable(controller) -> tuple[str, ...]:
    """The gains ``pamsim tune`` searches for this controller (its module's ``TUNABLE``;
    none for a controller of your own that declares none)."""
    from pamsim.run.simulation import controller_module_of

    return tuple(getattr(controller_module_of(controller), "TUNABLE", ()))


def gain_of(controller, name: str) -> float:
    """A (possibly dotted: ``pid.kp_per_rad``) gain of a controller's parameter set."""
    value = controller
    for part in name.split("."):
        value = getattr(value, part)
    return float(value)


def gain_range(controller, name: str) -> tuple[float, float]:
    """The allowed range of a (possibly dotted) gain, from its field's bounds (open bounds
    moved inside by a relative 1e-9; no bound: +-inf)."""
    low, low_open, high, high_open = field_bounds(*field_owner(type(controller), name))
    low = -math.inf if low is None else float(low) + (
        1e-9 * max(1.0, abs(low)) if low_open else 0.0)
    high = math.inf if high is None else float(high) - (
        1e-9 * max(1.0, abs(high)) if high_open else 0.0)
    return low, high


def with_gains(controller, values: dict):
    """``controller`` with the (possibly dotted) gains of ``values`` replaced, validated."""
    data = controller.model_dump()
    for name, value in values.items():
        *tables, field_name = name.split(".")
        node = data
        for table in tables:
            node = node[table]
        node[field_name] = float(value)
    return type(controller).model_validate(data)
FAILED_PENALTY = 1.0e3  # NRMSE [%] counted for a run that fails numerically


@dataclass(frozen=True)
class TuneResult:
    """Gains and per-reference NRMSE [%] before and after tuning.

    ``robustness_worst`` and ``default_robustness_worst``: per reference, the worst NRMSE
    [%] with each gain changed by +-20 % about the tuned and about the start gains.
    ``search_range``: by gain, the range searched (:func:`search_range`); ``at_bound``: the
    tuned gains at a bound of it (:func:`at_bound`); ``warnings``: one line per gain at a
    bound and per reference whose +-20 % figure got worse.
    """

    objective: str
    references: tuple[str, ...]
    default_gains: dict
    tuned_gains: dict
    default_nrmse: dict
    tuned_nrmse: dict
    robustness_worst: dict = field(default_factory=dict)
    evaluations: int = 0
    default_robustness_worst: dict = field(default_factory=dict)
    seed: int = 0
    span: float = DEFAULT_SPAN
    search_range: dict = field(default_factory=dict)
    at_bound: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        """Plain dict for JSON."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _score(nrmse: np.ndarray, objective: str) -> np.ndarray:
    values = np.where(np.isfinite(nrmse), nrmse, FAILED_PENALTY)
    return values.max(axis=-1) if objective == "worst" else values.mean(axis=-1)


def is_plant(scenario) -> bool:
    """Whether ``scenario`` is a plant scenario (:mod:`pamsim.scenarios.plant`)."""
    from pamsim.scenarios.plant import PlantScenario

    return isinstance(scenario, PlantScenario)


def _evaluate(scenario: Scenario, gains: np.ndarray, references: list) -> np.ndarray:
    """NRMSE [%] of each candidate (rows of ``gains``) on each reference: (n, r); for a
    plant that tracks several coordinates, the mean NRMSE of those whose reference moves."""
    base = scenario.controller
    names = tunable(base)
    low, high = np.array([gain_range(base, n) for n in names]).T
    controllers, refs = [], []
    for row in np.clip(gains, low, high):  # a +-20 % check stops at a gain's allowed range
        candidate = with_gains(base, dict(zip(names, row)))
        for reference in references:
            controllers.append(candidate)
            refs.append(reference)
    s = scenario.simulation
    if is_plant(scenario):
        batch = simulate_batch(scenario.plant, controllers, refs, duration=s.duration_s,
                               time_step=s.time_step_s, method=s.method,
                               start=scenario.start_values(), pressure_margin=s.pressure_margin)
        return batch.metrics[:, 2].reshape(len(gains), len(references))
    batch = simulate_batch(scenario.plant, controllers, refs, duration=s.duration_s,
                           time_step=s.time_step_s, method=s.method, start=scenario.start,
                           pressure_margin=s.pressure_margin,
                           models=scenario.controller_model(),
                           disturbances=scenario.active_disturbances())
    return batch.metrics[:, 2].reshape(len(gains), len(references))


def tune_pid(scenario: Scenario, references: dict | None = None, *, objective: str = "mean",
             iterations: int = 6, population: int = 48, seed: int = 0,
             span: float = DEFAULT_SPAN) -> TuneResult:
    """Tune the controller's gains (its ``TUNABLE``: kp, ki, kd for the PID) to minimise
    NRMSE over ``references``.

    Parameters
    ----------
    scenario : Scenario
        Plant, integration settings, start and the gains to start from.
    references : dict of name -> reference, optional
        Default: the four Table II references.
    objective : {"mean", "worst"}
        Mean or worst NRMSE over the references.
    iterations, population : int
        Cross-entropy iterations and candidates per iteration.
    seed : int
        Seed of the sampling (the result is deterministic for a seed).
    span : float
        Search range [-]: each gain between its starting value / span and x span
        (ki, kd from a floor of 1e-3 when they start at 0), within its allowed range;
        between 1.1 and 1000 (:data:`SPAN_RANGE`). A gain found at a bound is exactly
        that bound, and reported (``at_bound``, ``warnings``).

    Raises
    ------
    ValueError
        For an unknown objective, a span outside its range, or a controller without
        tunable gains.
    """
    if objective not in ("mean", "worst"):
        raise ValueError(f"objective must be 'mean' or 'worst'; got {objective!r}")
    problem = span_problem(span)
    if problem is not None:
        raise ValueError(f"span {problem}")
    span = float(span)
    if references is None:
        references = ({"scenario": scenario.references()} if is_plant(scenario)
                      else STANDARD_REFERENCES)
    references = dict(references)
    names, refs = tuple(references), list(references.values())
    gains = tunable(scenario.controller)
    if not gains:
        raise ValueError(f"controller {scenario.controller.kind!r} has no gains to tune")
    ranges = search_range(scenario.controller, span)
    start = np.array([ranges[g]["start"] for g in gains])
    low_value = np.array([ranges[g]["low"] for g in gains])
    high_value = np.array([ranges[g]["high"] for g in gains])
    low, high = np.log(low_value), np.log(high_value)
    rng = np.random.default_rng(seed)
    mean, spread = np.log(start), (high - low) / 4.0
    best_gains, best_score, evaluations = start, math.inf, 0
    for _ in range(iterations):
        samples = np.clip(rng.normal(mean, spread, size=(population, len(gains))), low, high)
        samples[0] = np.log(best_gains)  # keep the best so far
        candidates = np.exp(samples)
        # a sample clipped onto a bound is that bound exactly (exp(log(10)) is not 10)
        candidates = np.where(samples <= low, low_value, candidates)
        candidates = np.where(samples >= high, high_value, candidates)
        candidates[0] = best_gains
        scores = _score(_evaluate(scenario, candidates, refs), objective)
        evaluations += population * len(refs)
        order = np.argsort(scores)
        if scores[order[0]] < best_score:
            best_score, best_gains = float(scores[order[0]]), candidates[order[0]]
        elite = samples[order[: max(2, population // 5)]]
        mean, spread = elite.mean(axis=0), np.maximum(elite.std(axis=0), 0.02)

    own = np.array([[gain_of(scenario.controller, g) for g in gains]])
    default = _evaluate(scenario, own, refs)[0]
    tuned = _evaluate(scenario, best_gains[None, :], refs)[0]
    factors = np.ones((2 * len(gains), len(gains)))  # each gain +-20 %
    for i in range(len(gains)):
        factors[2 * i, i] = 1.0 + ROBUSTNESS_STEP
        factors[2 * i + 1, i] = 1.0 - ROBUSTNESS_STEP
    perturbed = _evaluate(scenario, np.vstack([best_gains[None, :] * factors,
                                                own * factors]), refs)
    evaluations += (2 + 2 * len(factors)) * len(refs)

    def worst(block):
        return {n: _finite(v) for n, v in zip(names, np.nanmax(
            np.where(np.isfinite(block), block, np.inf), axis=0))}

    tuned_gains = {g: float(v) for g, v in zip(gains, best_gains)}
    edges = {g: where for g in gains
             if (where := at_bound(tuned_gains[g], ranges[g])) is not None}
    result = TuneResult(
        objective=objective, references=names,
        default_gains={g: gain_of(scenario.controller, g) for g in gains},
        tuned_gains=tuned_gains,
        default_nrmse={n: _finite(v) for n, v in zip(names, default)},
        tuned_nrmse={n: _finite(v) for n, v in zip(names, tuned)},
        robustness_worst=worst(perturbed[:len(factors)]),
        default_robustness_worst=worst(perturbed[len(factors):]),
        evaluations=evaluations, seed=seed, span=span, search_range=ranges, at_bound=edges)
    lines = [bound_warning(g, tuned_gains[g], where, ranges[g], span)
             for g, where in edges.items()]
    return dataclasses.replace(result, warnings=tuple(lines + robustness_warnings(result)))


def _finite(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def tuned_scenario(scenario: Scenario, result: TuneResult) -> Scenario:
    """``scenario`` with the tuned gains."""
    return scenario.model_copy(update={"controller": with_gains(scenario.controller,
                                                                 result.tuned_gains)})


def report_lines(result: TuneResult) -> list[str]:
    """A table of NRMSE before and after, for the terminal."""
    def show(value):
        return "failed" if value is None else f"{value:.3f}"

    lines = [f"{'':<10} {'NRMSE %':>16} {'worst NRMSE %, each gain +-20 %':>31}",
             f"{'reference':<10} {'before':>8} {'after':>7} {'before':>15} {'after':>15}"]
    for name in result.references:
        lines.append(f"{name:<10} {show(result.default_nrmse[name]):>8} "
                     f"{show(result.tuned_nrmse[name]):>7} "
                     f"{show(result.default_robustness_worst.get(name)):>15} "
                     f"{show(result.robustness_worst[name]):>15}")
    before = ", ".join(f"{k} = {v:.4g}" for k, v in result.default_gains.items())
    after = ", ".join(f"{k} = {v:.4g}" for k, v in result.tuned_gains.items())
    lines += [f"gains before: {before}", f"gains after:  {after}"]
    for name, where in result.at_bound.items():
        lines.append(f"  {name} is at the {where['side']} bound of its search range "
                     f"({where['bound']:.6g}, from the {where['from']})")
    lines.append(f"({result.evaluations} runs, objective: {result.objective} NRMSE, search "
                 f"range start / {result.span:g} .. x {result.span:g})")
    lines += [f"warning: {line}" for line in result.warnings]
    return lines


def tuned_sources(result: TuneResult) -> dict[str, str]:
    """Where each tuned gain came from, by dotted key, for ``tuned.toml``."""
    def mean(values):
        finite = [v for v in values.values() if v is not None]
        return sum(finite) / len(finite) if len(finite) == len(values) else math.nan

    text = (f"tuned by pamsim tune on {', '.join(result.references)} (objective: "
            f"{result.objective} NRMSE; mean NRMSE {mean(result.default_nrmse):.3g} -> "
            f"{mean(result.tuned_nrmse):.3g} %; cross-entropy, seed {result.seed}, "
            f"{result.evaluations} runs)")
    def note(g):
        where = result.at_bound.get(g)
        return "" if where is None else (f"; at the {where['side']} bound of its search range "
                                         f"({where['bound']:.6g}, from the {where['from']})")

    return {f"controller.{g}": f"{text}; start value {result.default_gains[g]:.6g}{note(g)}"
            for g in result.tuned_gains}


def plot_tuning(scenario: Scenario, result: TuneResult, references: dict):
    """Each reference tracked with the start gains and with the tuned gains."""
    from pamsim.plots import _figure

    tuned = tuned_scenario(scenario, result)
    fig, axes = _figure(len(references), size=(8.0, 2.4 * len(references) + 0.6))
    for ax, (name, reference) in zip(axes[:, 0], references.items()):
        runs = {}
        for label, case in (("start gains", scenario), ("tuned gains", tuned)):
            try:
                runs[label] = case.model_copy(update={"reference": reference}).run()
            except (SimulationError, ValueError):
                runs[label] = None
        first = next((r for r in runs.values() if r is not None), None)
        if first is not None:
            ax.plot(first.time, np.degrees(first["reference"]), color="0.3", lw=1.2,
                    label="reference")
        for (label, run), style, nrmse in zip(runs.items(), ("C1--", "C0"),
                                              (result.default_nrmse, result.tuned_nrmse)):
            if run is not None:
                value = nrmse.get(name)
                shown = "failed" if value is None else f"{value:.2f} %"
                ax.plot(run.time, np.degrees(run["theta"]), style, lw=1.0,
                        label=f"{label} (NRMSE {shown})")
        ax.set_title(f"{name} reference", fontsize=9, loc="left")
        ax.set_ylabel("knee angle [deg]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    gains = ", ".join(f"{k} = {v:.4g}"
                      + (" (at a search bound)" if k in result.at_bound else "")
                      for k, v in result.tuned_gains.items())
    fig.suptitle(f"{scenario.controller.kind} tuning ({result.objective} NRMSE): {gains}", fontsize=10)
    return fig


def plot_plant_tuning(scenario, result: TuneResult):
    """Each tracked coordinate of a plant scenario with the start and the tuned gains."""
    from pamsim.plots import _figure

    tuned = tuned_scenario(scenario, result)
    tracked = scenario.spec.tracked
    fig, axes = _figure(len(tracked), size=(8.0, 2.2 * len(tracked) + 0.6))
    runs = {}
    for label, case in (("start gains", scenario), ("tuned gains", tuned)):
        try:
            runs[label] = case.run()
        except (SimulationError, ValueError):
            runs[label] = None
    names = [f"error_{t.name}" if len(tracked) > 1 else "error" for t in tracked]
    for ax, t, error_name in zip(axes[:, 0], tracked, names):
        first = next((r for r in runs.values() if r is not None), None)
        if first is not None:
            reference = first[t.name] + first[error_name]
            ax.plot(first.time, t.display_scale * reference, color="0.3", lw=1.2,
                    label="reference")
        for (label, run), style in zip(runs.items(), ("C1--", "C0")):
            if run is not None:
                nrmse = run.metrics().coordinates[t.name].nrmse_pct
                shown = "-" if nrmse is None else f"{nrmse:.2f} %"
                ax.plot(run.time, t.display_scale * run[t.name], style, lw=1.0,
                        label=f"{label} (NRMSE {shown})")
        ax.set_ylabel(f"{t.name} [{t.display_unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{scenario.controller.kind} tuning ({result.objective} NRMSE over the "
                 "coordinates)", fontsize=10)
    return fig


def write_outputs(out: Path, scenario: Scenario, result: TuneResult,
                  references: dict | None = None) -> list[Path]:
    """``tune.json``, ``tuned.toml`` (the scenario with the tuned gains, each saying it was
    tuned) and ``tune.png`` (tracking before and after, when ``references`` are given),
    atomically."""
    from pamsim.io import atomic_write_text, json_text
    from pamsim.plots import save_figure

    if is_plant(scenario):
        from pamsim.scenarios.plant import dump_plant_scenario

        text = dump_plant_scenario(tuned_scenario(scenario, result), tuned_sources(result))
        figure = plot_plant_tuning(scenario, result) if references else None
    else:
        text = dump_scenario(tuned_scenario(scenario, result), tuned_sources(result))
        figure = plot_tuning(scenario, result, references) if references else None
    files = [atomic_write_text(out / "tune.json", json_text(result.as_dict())),
             atomic_write_text(out / "tuned.toml", text)]
    if figure is not None:
        files.append(save_figure(figure, out / "tune.png"))
    return files


#: ``tune_pid`` tunes any controller; this is its general name.
tune = tune_pid
