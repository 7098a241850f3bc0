"""Dynamic fitting: friction, discharge coefficient or valve area, and k, from a time series.

Two experiments, chosen by the scenario:

- **rig** (a rig scenario, :mod:`pamsim.scenarios.rig`): the single-muscle rig of the
  paper's Section III, simulated by :func:`pamsim.run.rig.simulate_rig` at the record's
  times; fitted to the measured length and, if given, the muscle pressure. The valve
  opens at t = 0; the supply is the scenario's, or the record's
  ``supply_pressure_bar_abs`` column, interpolated linearly.
- **knee** (a knee scenario, :mod:`pamsim.scenarios`): the knee in open loop under the
  record's valve command, held from each sample to the next
  (:func:`pamsim.run.open_loop.simulate_open_loop`, the scenario's ``[simulation]``
  method, largest step and pressure margin); fitted to the measured angle and any
  measured muscle pressures. The run starts at rest at the first measured angle
  with pressures that hold the joint there; their mean is the measured mean when
  both pressures are measured, else the scenario's ``[start]`` mean pressure. When
  the record opens with the valve closed (command 0: the joint rests, in the data
  and in the model), the start angle and mean pressure are averaged over those
  leading samples, so that their noise does not bias the fit: record a short rest
  (0.1-0.5 s) before the excitation.

Columns and data checks: :mod:`pamsim.identify.timeseries`.

**Parameters** (short names, :data:`FIT_PARAMETERS`): ``cv`` (viscous friction Cv),
``cc`` (Coulomb friction Cc), ``cd`` (discharge coefficient C), ``area`` (valve area
A_max), ``k`` (Tondu-Lopez correction). The orifice flow depends on C and A_max only
through their product, so ``cd`` and ``area`` cannot be fitted together; with an
ISO 6358 valve whose sonic conductance is given, neither has any effect. Each
parameter keeps the bounds of its pydantic field (a bound at 0 becomes 1e-6 of the
start value, since the fit works in log space). For the knee, ``k`` is also kept below
the value at which a muscle would be slack at the starting angle.

**Method**: :func:`scipy.optimize.least_squares` (trust region reflective, bounded,
2-point finite differences of relative step 1e-3) in the log of each parameter
relative to its start value, ``z = ln(value / start)``. Each residual is a sample of
one measured signal's error divided by that signal's range (max - min), so every
signal weighs the same whatever its unit, and the NRMSE reported per signal,
``100 RMSE / (max - min)``, is the same quantity the fit minimises. A simulation
that fails during the search (a trial value that drives the model out of its
validity) scores a large constant residual, so the search turns away from it.

**Confidence intervals**: from the Jacobian J (in z) at the optimum, covariance
``s^2 (J^T J)^-1`` with ``s^2 = SSR / (n - p)`` (n residuals, p parameters), through
an SVD. With several measured signals each keeps its own ``s_j^2`` (an angle and a
pressure are not measured equally well even after normalising), and the covariance
is the sandwich ``(J^T J)^-1 (sum_j s_j^2 J_j^T J_j) (J^T J)^-1``, which reduces to the
former for one signal or equal ``s_j``. 95 % intervals ``z +- t(0.975, n - p) sigma_z``
are mapped back by ``exp``, so they are multiplicative, ``value x/ exp(t sigma_z)``
(asymmetric in physical units; ``sigma_z`` is about the relative standard error).
They assume independent errors (of equal normalised variance within each signal)
and a correct model: with correlated noise or model error they are too narrow. A
parameter is flagged

- ``not identifiable`` when J^T J is singular in its direction (it lies in a null
  direction of J) or its interval spans more than a factor of 10 either way;
- ``poorly determined`` when its interval is wider than a factor of 1.25 either way
  (about +-25 %);
- ``at bound`` when it ended on a bound (the data want it beyond);
- ``ok`` otherwise.

Pairs of parameters correlated beyond 0.99 are noted: only a combination of them
is determined.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

# the experiments, the uncertainty and the figure, importable from here as well
from pamsim.identify.experiments import (
    FIT_PARAMETERS,
    START_SAMPLES,
    FitParameter,
    KneeExperiment,
    RigExperiment,
    Signal,
    Window,
    _Experiment,
    experiment_for,
    parse_window,
)
from pamsim.identify.uncertainty import (
    NOT_IDENTIFIABLE_FACTOR,
    POORLY_DETERMINED_FACTOR,
    SINGULAR_TOLERANCE,
    _covariance,
    _determination,
    _from_z,
    _interval,
    _to_z,
    interval,
)
from pamsim.params import BAR

#: Most local fits one call runs (``n_starts``).
MAX_STARTS = 50
#: Points of score-window NRMSE by which the best two starts may differ before a note says so.
START_DISAGREEMENT_PCT = 1.0
#: Relative finite-difference step in log-parameter space (0.1 % of each value).
DIFF_STEP = 1e-3
#: Residual of every sample when a trial simulation fails (a normalised error of 10 = 1000 %).
FAILED_RESIDUAL = 10.0
#: ``|correlation|`` above this is noted.
CORRELATION_NOTE = 0.99
MAX_EVALUATIONS = 200
DEFAULT_FIT = ("cv", "cc", "cd")


def parse_fit_names(text: str | Sequence[str]) -> tuple[str, ...]:
    """Short names from ``"cv,cc,cd"`` (or a sequence), checked.

    Raises
    ------
    ValueError
        For an unknown or repeated name, none at all, or ``cd`` with ``area``.
    """
    names = [n.strip().lower() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names:
        raise ValueError(f"--fit: name at least one parameter of {', '.join(FIT_PARAMETERS)}")
    for name in names:
        if name not in FIT_PARAMETERS:
            listing = ", ".join(f"{n} ({p.section}.{p.field})" for n, p in FIT_PARAMETERS.items())
            raise ValueError(f"--fit: unknown parameter {name!r}; choose from {listing}")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"--fit: {', '.join(repeated)} given more than once")
    if "cd" in names and "area" in names:
        raise ValueError("--fit: cd and area cannot be fitted together: the orifice flow depends "
                         "only on their product C A_max (the effective area); fit one of them")
    return tuple(names)


@dataclass(frozen=True)
class FittedParameter:
    """One fitted parameter with its 95 % interval and how well the data determine it.

    Values are in the field's unit (``unit``), as in scenario files.
    """

    name: str
    path: str
    unit: str
    description: str
    start: float
    value: float
    ci95_low: float
    ci95_high: float
    relative_std_error: float
    status: str
    lower_bound: float
    upper_bound: float

    def to_json_dict(self) -> dict:
        return {"path": self.path, "unit": self.unit, "description": self.description,
                "start": self.start, "value": self.value,
                "ci95": [_finite_or_none(self.ci95_low), _finite_or_none(self.ci95_high)],
                "relative_std_error": _finite_or_none(self.relative_std_error),
                "status": self.status, "bounds": [self.lower_bound, self.upper_bound]}


def _finite_or_none(value: float):
    return float(value) if math.isfinite(value) else None


def nrmse_pct(simulated: np.ndarray, measured: np.ndarray) -> float:
    """``100 RMSE / (max - min)`` of the measured signal [%].

    Raises
    ------
    ValueError
        If the measured signal is constant (NRMSE is undefined).
    """
    span = float(np.max(measured) - np.min(measured))
    if not span > 0.0:
        raise ValueError("a measured signal is constant over the record: its NRMSE is undefined "
                         "(drop the column, or record a motion)")
    return 100.0 * float(np.sqrt(np.mean((simulated - measured) ** 2))) / span


@dataclass(frozen=True, eq=False)
class DynamicFit:
    """Result of :func:`fit_dynamic`.

    Attributes
    ----------
    kind : str
        ``"rig"`` or ``"knee"``.
    parameters : tuple of FittedParameter
        The fitted parameters, in the order asked.
    start_scenario, fitted_scenario
        The scenario as given, and with the fitted values.
    signals : tuple of Signal
        The measured signals compared.
    time : numpy.ndarray
        Sample times [s].
    measured, before, after : dict
        Measured signals, and the simulated ones at the start values and at the
        fit, by signal name (SI).
    nrmse_before, nrmse_after : dict
        NRMSE [%] of each signal, keyed by its column name.
    n_points : int
        Residuals fitted (samples x signals).
    residual_std : float
        ``s``, the standard deviation of the normalised residuals at the fit [-].
    correlation : numpy.ndarray
        Correlation matrix of the parameters (in log space); NaN where undefined.
    condition_number : float
        Of J (in log space); inf when singular.
    success, message, evaluations, failed_evaluations
        From least squares; evaluations include the finite differences.
    notes : tuple of str
        Things the user should know (strong correlations, data oddities).
    extra : dict
        Experiment-specific facts for the report (supply, start state).
    inputs : dict
        What drove the experiment, for the figure (label -> display values, on the
        record's times).
    windows : dict
        :class:`WindowScore` by name (``fit``, and ``score`` if asked): each window
        simulated from the record's state at its start, scored on its own spans.
    record_time, record : numpy.ndarray, dict
        The whole record's times and measured signals (SI).
    data_source, scenario_source : str
        Where the record and the scenario came from.
    """

    kind: str
    parameters: tuple[FittedParameter, ...]
    start_scenario: object
    fitted_scenario: object
    signals: tuple[Signal, ...]
    time: np.ndarray
    measured: dict
    before: dict
    after: dict
    nrmse_before: dict
    nrmse_after: dict
    n_points: int
    residual_std: float
    correlation: np.ndarray
    condition_number: float
    success: bool
    message: str
    evaluations: int
    failed_evaluations: int
    notes: tuple[str, ...] = field(default_factory=tuple)
    data_source: str = ""
    scenario_source: str = ""
    extra: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    windows: dict = field(default_factory=dict)
    record_time: np.ndarray | None = None
    record: dict = field(default_factory=dict)

    @property
    def values(self) -> dict[str, float]:
        """Fitted values by short name, in each field's unit."""
        return {p.name: p.value for p in self.parameters}

    def parameter_text(self) -> str:
        """``cv = 301.2 N s [295.1, 307.4], ...``."""
        return ", ".join(f"{p.name} = {p.value:.5g} {p.unit} [{p.ci95_low:.4g}, {p.ci95_high:.4g}]"
                         for p in self.parameters)

    def sources(self) -> dict[str, str]:
        """Where each fitted value came from, by dotted key, for the written scenario."""
        out = {}
        for p in self.parameters:
            span = (f"95 % interval [{p.ci95_low:.4g}, {p.ci95_high:.4g}] {p.unit}"
                    if math.isfinite(p.ci95_high) else "95 % interval unbounded")
            status = "" if p.status == "ok" else f", {p.status}"
            out[p.path] = (f"fitted by pamsim fit-dynamic to {self.data_source} "
                           f"({self.time.size} samples; {span}{status}; start value "
                           f"{p.start:.6g})")
        return out

    def fitted_toml(self) -> str:
        """The fitted scenario as TOML its loader accepts; each fitted value says where it
        came from (the record, its interval) instead of the default's reasoning."""
        if self.kind == "rig":
            from pamsim.scenarios.rig import dump_rig_scenario

            return dump_rig_scenario(self.fitted_scenario, self.sources())
        from pamsim.scenarios import dump_scenario

        return dump_scenario(self.fitted_scenario, self.sources())

    def to_json_dict(self) -> dict:
        """Plain dict for ``fit_dynamic.json`` (no NaN or infinity: those are null)."""
        names = [p.name for p in self.parameters]
        return {
            "kind": self.kind,
            "scenario": self.scenario_source,
            "data": {"path": self.data_source, "n_samples": int(self.time.size),
                     "time_span_s": [float(self.time[0]), float(self.time[-1])],
                     "signals": {s.column: s.label for s in self.signals}},
            "fitted": {p.name: p.to_json_dict() for p in self.parameters},
            "start": {p.name: p.start for p in self.parameters},
            "nrmse_pct": {"before": self.nrmse_before, "after": self.nrmse_after},
            "n_points": self.n_points,
            "n_parameters": len(self.parameters),
            "residual_std": self.residual_std,
            "correlation": {"names": names,
                            "matrix": [[_finite_or_none(v) for v in row]
                                       for row in self.correlation]},
            "confidence": ("95 % intervals from the Jacobian J at the optimum: covariance "
                           "s^2 (J^T J)^-1 with s^2 = SSR / (n - p) (with several signals, "
                           "the sandwich with each signal's own s_j^2), in z = ln(value / "
                           "start), mapped back by exp: value x/ exp(t sigma_z); they assume "
                           "independent errors and a correct model"),
            "fit": {"success": self.success, "message": self.message,
                    "evaluations": self.evaluations,
                    "failed_evaluations": self.failed_evaluations,
                    "condition_number": _finite_or_none(self.condition_number)},
            "windows": {name: w.to_json_dict() for name, w in self.windows.items()},
            "paper_band_pct": list(PAPER_BAND_PCT),
            "notes": list(self.notes),
            **self.extra,
        }


def _search_bounds(experiment: _Experiment, parameter: FitParameter, start: float):
    """The range [low, high] the fit searches for a parameter, in the field's unit."""
    low, high, low_open, high_open = parameter.bounds()
    high = min(high, experiment.upper_limit(parameter))
    if parameter.space == "log" and low <= 0.0:
        low, low_open = 1e-6 * start, False
    size = parameter.scale if parameter.space == "linear" else 1.0
    if low_open:
        low += 1e-9 * max(abs(low), size)
    if high_open:
        high -= 1e-9 * max(abs(high), size)
    return low, high


def fit_dynamic(scenario, data, fit: Sequence[str] = DEFAULT_FIT, *,
                scenario_source: str = "", max_evaluations: int = MAX_EVALUATIONS,
                fit_window: tuple[float, float] | None = None,
                score_window: tuple[float, float] | None = None, n_starts: int = 1,
                seed: int = 0) -> DynamicFit:
    """Fit parameters of a scenario (:data:`FIT_PARAMETERS`) to a measured record.

    Parameters
    ----------
    scenario : RigScenario or Scenario
        The experiment and the start values of the parameters (a rig scenario,
        :mod:`pamsim.scenarios.rig`, or a knee scenario, :mod:`pamsim.scenarios`).
    data : TimeSeries
        The record, of the scenario's kind (:func:`pamsim.identify.timeseries.read_timeseries`).
    fit : sequence of str
        Short names of the parameters to fit (:data:`FIT_PARAMETERS`).
    scenario_source : str
        Where the scenario came from, for the report.
    max_evaluations : int
        Most least-squares iterations' function evaluations (finite differences not counted).
    fit_window, score_window : (float, float), optional
        Rig records: the spans [s] to fit and to score (see :class:`RigExperiment`);
        by default the whole record is fitted, and nothing else scored.
    n_starts : int
        Local fits to run: from the scenario's values, and ``n_starts - 1`` more from values
        drawn (seeded by ``seed``) within a factor e of them (a scale; an offset within one
        ``scale`` of it), inside the fields' bounds; the best fit is kept, every start is
        reported (``starts`` in the JSON), and a note says when the best two predict the
        score window differently by more than :data:`START_DISAGREEMENT_PCT` points.
    seed : int
        Seed of the drawn starts.

    Returns
    -------
    DynamicFit

    Raises
    ------
    ValueError
        For bad parameter names, a start value of 0, a constant measured signal, a
        record that does not match the scenario.
    SimulationError
        If the model fails at the start values.
    """
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    names = parse_fit_names(fit)
    experiment = experiment_for(scenario, data, fit_window, score_window)
    experiment.check_parameters(names)
    parameters = [FIT_PARAMETERS[n] for n in names]
    starts = np.array([experiment.value(p) for p in parameters])
    for p, start in zip(parameters, starts):
        if p.space == "log" and not start > 0.0:
            raise ValueError(f"{experiment.path(p)} = {start:g} {p.unit} in the scenario: a fitted "
                             "scale needs a positive start value (the fit works in its log)")
    bounds = [_search_bounds(experiment, p, start) for p, start in zip(parameters, starts)]
    for p, start, (low, high) in zip(parameters, starts, bounds):
        if not low <= start <= high:
            raise ValueError(f"{experiment.path(p)} = {start:g} {p.unit}: the start value is "
                             f"outside the range the fit allows, [{low:.6g}, {high:.6g}] {p.unit}")
    z_low = np.array([_to_z(p, s0, low) for p, s0, (low, _) in zip(parameters, starts, bounds)])
    z_high = np.array([_to_z(p, s0, high) for p, s0, (_, high) in zip(parameters, starts, bounds)])
    fit_index = experiment.windows["fit"].index
    measured = {s.name: np.asarray(data[s.name])[fit_index] for s in experiment.signals}
    kept = {s.name: data.observed_of(s.name)[fit_index] for s in experiment.signals}
    spans = {}
    for s in experiment.signals:
        if not kept[s.name].any():
            raise ValueError(f"{data.kind} record {data.source}: column {s.column!r} has no "
                             "observed reading in the fit window (observed_above)")
        span = float(np.ptp(measured[s.name][kept[s.name]]))
        if not span > 0.0:
            raise ValueError(f"{data.kind} record {data.source}: column {s.column!r} is constant "
                             f"({measured[s.name][0]:g} throughout the fit window): nothing to "
                             "fit, and its NRMSE is undefined")
        spans[s.name] = span
    n_points = sum(int(k.sum()) for k in kept.values())
    if n_points <= len(parameters):
        raise ValueError(f"{n_points} measured values cannot determine {len(parameters)} "
                         "parameters")
    counters = {"evaluations": 0, "failed": 0}

    def values_at(z) -> dict[str, float]:
        return {p.name: float(_from_z(p, start, zi))
                for p, start, zi in zip(parameters, starts, z)}

    def simulated_at(z):
        return experiment.simulate(experiment.with_values(values_at(z)))

    def residuals_of(simulated) -> np.ndarray:  # observed samples only
        return np.concatenate([(simulated[s.name] - measured[s.name])[kept[s.name]]
                               / spans[s.name] for s in experiment.signals])

    def residuals(z) -> np.ndarray:
        counters["evaluations"] += 1
        try:
            r = residuals_of(simulated_at(z))
        except (ValueError, RuntimeError, ArithmeticError):  # SimulationError is a RuntimeError
            r = None
        if r is None or not np.all(np.isfinite(r)):
            counters["failed"] += 1
            return np.full(n_points, FAILED_RESIDUAL)
        return r

    z0 = np.zeros(len(parameters))
    before = simulated_at(z0)  # raises if the start values fail: the user must know
    if isinstance(n_starts, bool) or not (isinstance(n_starts, int)
                                          and 1 <= n_starts <= MAX_STARTS):
        raise ValueError(f"n_starts = {n_starts!r}: give a whole number of starts in [1, "
                         f"{MAX_STARTS}]")
    rng = np.random.default_rng(seed)
    tried = []
    for k in range(n_starts):
        z_start = z0 if k == 0 else np.clip(rng.uniform(-1.0, 1.0, len(parameters)),
                                             z_low, z_high)
        with np.errstate(over="ignore", invalid="ignore"):
            attempt = least_squares(residuals, z_start, bounds=(z_low, z_high), method="trf",
                                    diff_step=DIFF_STEP, x_scale=1.0, ftol=1e-10, xtol=1e-10,
                                    gtol=1e-10, max_nfev=max_evaluations)
        tried.append((float(attempt.cost), k, z_start, attempt))
    tried.sort(key=lambda item: item[0])
    solution = tried[0][3]
    z = np.clip(solution.x, z_low, z_high)
    fitted_values = values_at(z)
    fitted_scenario = experiment.with_values(fitted_values)
    after = experiment.simulate(fitted_scenario)
    final_residuals = residuals_of(after)
    sigma, correlation, condition, null, s2 = _covariance(
        np.asarray(solution.jac), final_residuals,
        [int(kept[s.name].sum()) for s in experiment.signals])
    quantile = float(student_t.ppf(0.975, max(n_points - len(parameters), 1)))
    fitted = []
    notes = list(experiment.notes)
    for i, (p, start) in enumerate(zip(parameters, starts)):
        half = quantile * sigma[i]
        value = fitted_values[p.name]
        low, high = bounds[i]
        status = _determination(p, value, half, bool(null[i]))
        if status != "not identifiable" and min(z[i] - z_low[i], z_high[i] - z[i]) <= 1e-6:
            status = "at bound"
        ci_low, ci_high = _interval(p, value, half)
        relative = sigma[i] if p.space == "log" else (
            sigma[i] * p.scale / max(abs(value), p.scale))
        fitted.append(FittedParameter(
            name=p.name, path=experiment.path(p), unit=p.unit, description=p.description,
            start=float(start), value=value, ci95_low=ci_low, ci95_high=ci_high,
            relative_std_error=float(relative), status=status, lower_bound=float(low),
            upper_bound=float(high)))
        if status == "not identifiable":
            notes.append(f"{p.name} ({experiment.path(p)}) is not identifiable: the record does "
                         "not determine it"
                         + (f" (its 95 % interval is [{ci_low:.4g}, {ci_high:.4g}] {p.unit})"
                            if math.isfinite(ci_high) else " (it has no effect on the "
                            "fitted signals)")
                         + "; fix it in the scenario, or record what moves it")
        elif status != "ok":
            notes.append(f"{p.name} ({experiment.path(p)}) is {status}"
                         + (f": its 95 % interval is [{ci_low:.4g}, {ci_high:.4g}] {p.unit}"
                            if status != "at bound" else
                            f" {value:.4g} {p.unit}: the data want it beyond the field's range"))
    for i in range(len(parameters)):
        for j in range(i + 1, len(parameters)):
            if abs(correlation[i, j]) > CORRELATION_NOTE:
                notes.append(f"{names[i]} and {names[j]} are correlated "
                             f"({correlation[i, j]:+.3f}): the data determine a combination of "
                             "them better than either")
    if counters["failed"]:
        notes.append(f"{counters['failed']} of {counters['evaluations']} trial simulations failed "
                     "(trial values outside the model's validity) and were scored as misfits")
    column = {s.name: s.column for s in experiment.signals}
    windows = {}
    for name, window in experiment.windows.items():
        simulated = after if name == "fit" else experiment.simulate(fitted_scenario, name)
        windows[name] = _window_score(experiment, window, simulated, notes)
    report = []
    for rank, (cost, k, z_start, attempt) in enumerate(tried):
        entry = {"start": values_at(z_start),
                 "fitted": values_at(np.clip(attempt.x, z_low, z_high)),
                 "cost": cost, "evaluations": int(attempt.nfev), "kept": rank == 0}
        if rank == 1 and "score" in experiment.windows:  # does the runner-up predict alike?
            second = experiment.with_values(entry["fitted"])
            other = _window_score(experiment, experiment.windows["score"],
                                  experiment.simulate(second, "score"), [])
            entry["score_nrmse_pct"] = dict(other.nrmse_pct)
            gaps = [abs(a - b) for a, b in zip(other.nrmse_pct.values(),
                                               windows["score"].nrmse_pct.values())
                    if a is not None and b is not None]
            if gaps and max(gaps) > START_DISAGREEMENT_PCT:
                notes.append(f"the best and the second-best of {n_starts} starts predict the score "
                             f"window differently, by {max(gaps):.2g} points of NRMSE: the "
                             "optimum depends on where the fit starts; look at the starts in "
                             "the JSON, and fit fewer parameters or a richer record")
        report.append(entry)
    return DynamicFit(
        kind=experiment.kind, parameters=tuple(fitted), start_scenario=scenario,
        fitted_scenario=fitted_scenario, signals=experiment.signals,
        time=np.asarray(data.time)[fit_index],
        measured=measured, before={s.name: before[s.name] for s in experiment.signals},
        after={s.name: after[s.name] for s in experiment.signals},
        nrmse_before={column[s]: nrmse_pct(before[s][kept[s]], measured[s][kept[s]])
                      for s in measured},
        nrmse_after={column[s]: nrmse_pct(after[s][kept[s]], measured[s][kept[s]])
                     for s in measured},
        n_points=int(n_points), residual_std=math.sqrt(s2), correlation=correlation,
        condition_number=condition, success=bool(solution.success), message=str(solution.message),
        evaluations=counters["evaluations"], failed_evaluations=counters["failed"],
        notes=tuple(notes), data_source=data.source, scenario_source=scenario_source,
        extra={**_extra(experiment, data), "starts": report, "seed": int(seed)},
        inputs=experiment.inputs(), windows=windows,
        record_time=np.asarray(data.time),
        record={s.name: np.asarray(data[s.name]) for s in experiment.signals})


#: The paper's validation band of NRMSE [%] (Section III): 3.39 % (length) to 6.46 % (pressure).
PAPER_BAND_PCT = (3.39, 6.46)


@dataclass(frozen=True)
class WindowScore:
    """A window of the record, simulated from its own start with the fitted parameters.

    ``nrmse_pct`` holds, per measured column, 100 RMSE / (the signal's span within
    the window) [%]; None where the signal is constant in the window.
    """

    name: str
    span_s: tuple[float, float]
    time: np.ndarray
    measured: dict
    simulated: dict
    nrmse_pct: dict

    def to_json_dict(self) -> dict:
        return {"span_s": list(self.span_s), "n_samples": int(self.time.size),
                "nrmse_pct": dict(self.nrmse_pct),
                "within_paper_band": {c: (v is not None and v <= PAPER_BAND_PCT[1])
                                      for c, v in self.nrmse_pct.items()}}


def _window_score(experiment: _Experiment, window: Window, simulated: dict, notes) -> WindowScore:
    measured, scores = {}, {}
    for s in experiment.signals:
        values = np.asarray(experiment.data[s.name])[window.index]
        measured[s.name] = values
        kept = experiment.data.observed_of(s.name)[window.index]  # observed samples only
        if kept.any() and np.ptp(values[kept]) > 0.0:
            scores[s.column] = nrmse_pct(np.asarray(simulated[s.name])[kept], values[kept])
        else:
            scores[s.column] = None
            notes.append(f"column {s.column!r} is constant over the {window.name} window: its "
                         "NRMSE there is undefined")
    return WindowScore(window.name, window.span, np.asarray(experiment.data.time)[window.index],
                       measured, {s.name: simulated[s.name] for s in experiment.signals}, scores)


def _extra(experiment: _Experiment, data) -> dict:
    if experiment.kind == "rig":
        start = ("the record's state at each window's start (mean of its first "
                 f"{START_SAMPLES} samples)" if experiment.windowed else
                 "the scenario's start (the valve opens at t = 0)")
        return {"supply": "measured (column " + repr(data.columns["supply_pressure"]) + ")"
                if experiment.supply is not None else "constant, from the scenario",
                "start": start,
                "command": (f"recorded (column {data.columns['command']!r})"
                            if experiment.commanded else "the scenario's, from t = 0")}
    return {"initial_state": {"angle_deg": math.degrees(experiment.start_angle),
                      "mean_gauge_pressure_bar": experiment.mean_gauge_pressure / BAR,
                      "rest_samples": experiment.rest_samples,
                      "from": experiment.start_source}}
