"""Reproduction of the paper: Fig. 5, the Section III rig, Figs. 6-7 and Table II.

:func:`run_paper` computes everything first and writes only when all of it has
succeeded; each file is written under a temporary name and moved into place.
"""
from __future__ import annotations

import csv
import io as _io
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pamsim import __version__
from pamsim.io import atomic_write, atomic_write_text
from pamsim.laws.muscle import tondu_lopez_force
from pamsim.metrics import TrackingMetrics
from pamsim.params import BAR, MuscleParams
from pamsim.references import GaitReference
from pamsim.run.rig import paper_rig_tests, simulate_rig
from pamsim.run.simulation import SimulationError
from pamsim.scenarios import Scenario, dump_scenario, paper_scenarios, parameter_rows

#: The paper's Table II: RMSE [deg], maximum absolute error [deg], NRMSE [%].
PAPER_TABLE_II = {
    "square": (19.21, 60.04, 32.017),
    "triangle": (1.54, 2.2, 5.133),
    "sine": (3.593, 5.305, 5.988),
    "gait": (5.146, 14.66, 9.193),
}
TRAJECTORIES = ("square", "triangle", "sine", "gait")
#: Fig. 5: l0 = 0.30 m, r0 = 7 mm, alpha0 = 20 deg, k = 1.3; five gauge pressures.
FIG5_MUSCLE = MuscleParams(rest_length_m=0.30, radius_mm=7.0, braid_angle_deg=20.0,
                           correction_k=1.3)
FIG5_PRESSURES_BAR = (1.0, 2.0, 3.0, 4.0, 5.0)


@dataclass(frozen=True)
class PaperRun:
    """Everything :func:`run_paper` computed, and the files it wrote."""

    metrics: dict
    results: dict
    rig: list
    files: list
    seconds: float


def _png(fig) -> bytes:
    buffer = _io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()


def table2_csv(metrics: dict[str, TrackingMetrics]) -> str:
    """Table II as CSV: ``trajectory,rmse_deg,mae_deg,nrmse_pct``."""
    buffer = _io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["trajectory", "rmse_deg", "mae_deg", "nrmse_pct"])
    for name in TRAJECTORIES:
        m = metrics[name]
        writer.writerow([name, f"{m.rmse_deg:.4f}", f"{m.mae_deg:.4f}", f"{m.nrmse_pct:.4f}"])
    return buffer.getvalue()


def run_paper(out_dir: str | Path, base: Scenario | None = None) -> PaperRun:
    """Reproduce the paper's results into ``out_dir``.

    Writes ``fig5_static_force.png``, ``validation_rig.png``, ``fig6_tracking.png``,
    ``fig7_gait.png``, ``table2.csv``, ``report.md`` and ``params.toml``.
    """
    from pamsim.plots import plot_gait, plot_rig, plot_static_force, plot_tracking

    started = time.perf_counter()
    out_dir = Path(out_dir)
    scenarios = paper_scenarios(base)
    results, metrics = {}, {}
    for name, scenario in scenarios.items():
        results[name] = scenario.run()
        metrics[name] = results[name].metrics()
    checks = model_checks(scenarios["sine"], results["sine"])
    rig_tests = paper_rig_tests()
    rig_results = [simulate_rig(test) for test in rig_tests]

    m = FIG5_MUSCLE
    eps = np.linspace(0.0, m.slack_contraction, 200)
    curves = {f"{p:g} bar": np.array([tondu_lopez_force(p * BAR, e, m.radius, m.braid_angle,
                                                        m.correction_k) for e in eps])
              for p in FIG5_PRESSURES_BAR}
    figures = {
        "fig5_static_force.png": plot_static_force(
            curves, eps, "Fig. 5: static force, Tondu-Lopez law\nl0 = 0.30 m, r0 = 7 mm "
                         "(rig muscle; knee: 10 mm), alpha0 = 20 deg, k = 1.3"),
        "validation_rig.png": plot_rig(rig_results, [t.name for t in rig_tests]),
        "fig6_tracking.png": plot_tracking({k: results[k] for k in TRAJECTORIES[:3]}, metrics),
        "fig7_gait.png": plot_gait(results["gait"], metrics["gait"]),
    }
    images = {name: _png(fig) for name, fig in figures.items()}
    params_text = dump_scenario(scenarios["sine"])
    seconds = time.perf_counter() - started
    texts = {
        "table2.csv": table2_csv(metrics),
        "params.toml": params_text,
        "report.md": report_markdown(scenarios, results, metrics, rig_tests, rig_results, checks,
                                     seconds),
    }
    files = []
    for name, data in images.items():
        files.append(atomic_write(out_dir / name, lambda tmp, data=data: tmp.write_bytes(data)))
    for name, text in texts.items():
        files.append(atomic_write_text(out_dir / name, text))
    return PaperRun(metrics, results, list(zip(rig_tests, rig_results)), files, seconds)


def model_checks(scenario: Scenario, compiled) -> dict:
    """Checks shown in the report: the sine run on the reference path, and air mass balance."""
    reference = scenario.run(engine="reference", rtol=1e-8)
    g = scenario.plant.pneumatics
    rt = g.gas_constant_J_kgK * g.temperature_K
    balance = 0.0
    for muscle in ("flexor", "extensor"):
        mass = compiled[f"p_{muscle}"] * compiled[f"volume_{muscle}"] / rt
        change = mass - mass[0]
        balance = max(balance, float(np.max(np.abs(change - compiled[f"air_in_{muscle}"]))
                                     / np.max(np.abs(change))))
    return {
        "max_angle_difference_deg": float(np.max(np.abs(np.degrees(
            compiled["theta"] - reference["theta"])))),
        "reference_seconds": reference.stats["wall_time_s"],
        "compiled_seconds": compiled.stats["wall_time_s"],
        "mass_balance_relative": balance,
        "sensitivity": sensitivity(scenario),
    }


def sensitivity(scenario: Scenario) -> dict[str, str]:
    """Gait NRMSE with viscous friction or valve area scaled, other parameters as given."""
    plant = scenario.plant
    gait = scenario.model_copy(update={"reference": GaitReference()})
    cases = {"none (defaults)": plant}
    for factor in (0.5, 2.0):
        muscle = plant.muscle.model_copy(
            update={"viscous_friction_Ns": plant.muscle.viscous_friction_Ns * factor})
        valve = plant.valve.model_copy(update={"max_area_mm2": plant.valve.max_area_mm2 * factor})
        cases[f"Cv x {factor:g} ({muscle.viscous_friction_Ns:g} N s)"] = plant.model_copy(
            update={"muscle": muscle})
        cases[f"valve area x {factor:g} ({valve.max_area_mm2:g} mm^2)"] = plant.model_copy(
            update={"valve": valve})
    out = {}
    for label, case in cases.items():
        try:
            out[label] = f"{gait.model_copy(update={'plant': case}).run().metrics().nrmse_pct:.2f}"
        except SimulationError as error:
            out[label] = f"fails at t = {error.time:.3g} s ({error.reason})"
    return out


def report_markdown(scenarios, results, metrics, rig_tests, rig_results, checks,
                    seconds) -> str:
    """The reproduction report: Table II beside the paper's, figures, every parameter."""
    lines = [
        "# pamsim: reproduction of the knee-joint paper",
        "",
        f"pamsim {__version__}; `pamsim paper` computed this in {seconds:.1f} s "
        "(compiled RK4 engine, including any JIT compilation).",
        "",
        "## Table II: tracking error",
        "",
        "Metrics over the whole 10 s run, sampled at the 1 kHz controller rate; max |e| is the "
        "paper's \"MAE\" (maximum absolute error); NRMSE is RMSE in % of the reference's span. "
        "Each run starts at rest at the reference's first value with pressures that hold it.",
        "",
        "| trajectory | RMSE [deg] | max abs error [deg] | NRMSE [%] | paper RMSE | paper max | "
        "paper NRMSE | NRMSE at most the paper's |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in TRAJECTORIES:
        m, (pr, pm, pn) = metrics[name], PAPER_TABLE_II[name]
        ok = "yes" if m.nrmse_pct <= pn else "**no**"
        lines.append(f"| {name} | {m.rmse_deg:.3f} | {m.mae_deg:.3f} | {m.nrmse_pct:.3f} | {pr} | "
                     f"{pm} | {pn} | {ok} |")
    ref = scenarios["square"].reference
    tri = scenarios["triangle"].reference
    gait = scenarios["gait"].reference
    lines += [
        "",
        f"References: square and sine {ref.low_deg:g}..{ref.high_deg:g} deg, triangle "
        f"{tri.low_deg:g}..{tri.high_deg:g} deg, all with a {ref.period_s:g} s period; gait: "
        f"OpenSim normal gait knee flexion, {gait.samples_deg().size} samples per "
        f"{gait.stride_s:g} s stride, each held in turn.",
        "",
        "The compiled fixed-step path (RK4, 0.25 ms) and the independent reference path "
        "(solve_ivp RK45, rtol 1e-8, command held between control samples) agree on the sine "
        f"run's joint angle to {checks['max_angle_difference_deg']:.2g} deg; they took "
        f"{checks['compiled_seconds'] * 1e3:.0f} ms and {checks['reference_seconds']:.2f} s. "
        "Each muscle's integrated mass flow equals its change of air mass to "
        f"{checks['mass_balance_relative']:.1g} of that change.",
        "",
        "![Fig. 6](fig6_tracking.png)",
        "",
        "![Fig. 7](fig7_gait.png)",
        "",
        "## Fig. 5: static force",
        "",
        "Drawn, as in the paper, for the rig's muscle (l0 = 0.30 m, r0 = 7 mm, alpha0 = 20 deg, "
        "k = 1.3); the knee's muscles have r0 = 10 mm (Table I), so their forces are "
        "(10 / 7)^2 = 2.04 times these.",
        "",
        "![Fig. 5](fig5_static_force.png)",
        "",
        "## Section III: single-muscle rig",
        "",
        "A vertical muscle (l0 = 0.30 m, r0 = 7 mm) lifts a load resting on a stop; the valve "
        "opens to supply at t = 0. The paper's measured curves are not available as data, so "
        "there is nothing to score here; their NRMSE (5.2 %, 5.3 %, 3.39 % length, 6.46 % "
        "pressure) is the bar for data a user brings (`pamsim fit-dynamic`, `pamsim rig "
        "--data`).",
        "",
        "| test | supply [bar abs] | lift-off [ms] | final length [mm] | final pressure [bar abs] |",
        "|---|---|---|---|---|",
    ]
    for test, res in zip(rig_tests, rig_results):
        lift = "never" if res.lift_off_time is None else f"{1e3 * res.lift_off_time:.2f}"
        lines.append(f"| {test.name} | {test.pneumatics.supply_pressure_bar_abs:g} | {lift} | "
                     f"{1e3 * res.length[-1]:.2f} | {res.pressure[-1] / BAR:.4f} |")
    lines += ["", "![rig](validation_rig.png)", "",
              "## What the results depend on", "",
              "The paper gives neither friction nor valve size nor gains. Gait NRMSE [%] with "
              "the default gains when one of the two parameters it depends on most is changed "
              "(the others at their defaults):", "",
              "| change | gait NRMSE [%] |", "|---|---|"]
    for label, value in checks["sensitivity"].items():
        lines.append(f"| {label} | {value} |")
    lines += ["", "Viscous friction damps the joint, and the PID relies on it: fit Cv to your "
              "muscle (and retune) before trusting a tracking figure.", "",
              "## Every parameter of the knee runs", "",
              "The four runs differ only in `[reference]`; `params.toml` is the sine run, a "
              "scenario file that `pamsim run` accepts.", "",
              "| parameter | value | unit | meaning | source or reasoning |",
              "|---|---|---|---|---|"]
    for key, value, unit, doc, source in parameter_rows(scenarios["sine"]):
        lines.append(f"| `{key}` | {value} | {unit} | {doc} | {source} |")
    lines += [
        "", "## Errata of the paper corrected here", "",
        "- Eq. 3: Coulomb friction opposes the contraction *rate*, `sgn(deps/dt)`, not "
        "`sgn(eps)`; the sign is smoothed by a tanh.",
        "- Eq. 11: the volume cubic's B is `(3 eps0 - 3) Rp^2 cos^2(alpha0) / l0`, not "
        "`2 eps0`; volumes come from the braid geometry directly.",
        "- Table II: \"MAE\" is the maximum absolute error, not the mean.",
        "- Eq. 5: near pressure ratio 1 the flow is laminar (linear), so its slope stays finite.",
        "",
    ]
    return "\n".join(lines)
