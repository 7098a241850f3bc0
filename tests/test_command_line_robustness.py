"""Command-line behaviour that is not a file format: outputs checked before work, sweep
locks, check of every file kind, undetermined fit parameters, quick start-up, the
compile notice, scoped numba settings, defaults from one place."""
from __future__ import annotations

import contextlib
import inspect
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pamsim.cli import EXIT_INPUT, main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


# --------------------------------------------------------------------------- --out


@pytest.mark.parametrize("argv", [
    ["paper"],
    ["run", EXAMPLES / "knee_sine.toml"],
    ["rig", EXAMPLES / "rig" / "rig_30kg_4bar.toml"],
    ["sweep", EXAMPLES / "sweeps" / "sweep_valve_friction.toml"],
    ["fit-static", ROOT / "src/pamsim/data/festo_dmsp_20_300_force_map.csv", "--radius-mm", "10"],
    ["replay", EXAMPLES / "knee_sine.toml", "--data",
     EXAMPLES / "data" / "knee_steps_synthetic.csv"],
], ids=lambda a: str(a[0]))
def test_an_out_that_is_a_file_is_refused_before_any_work(tmp_path, monkeypatch, argv):
    import pamsim.scenarios
    import pamsim.studies.paper

    def no_work(*args, **kwargs):
        raise AssertionError("the command started its work before checking --out")

    monkeypatch.setattr(pamsim.studies.paper, "run_paper", no_work)
    monkeypatch.setattr(pamsim.scenarios, "load_scenario", no_work)
    existing = tmp_path / "README.md"
    existing.write_text("not a folder")
    for out in (existing, existing / "below"):
        code, _, err = run_cli([*argv, "--out", out])
        assert code == EXIT_INPUT, err
        assert err.startswith(f"pamsim: --out {out}") and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
    assert existing.read_text() == "not a folder"


# --------------------------------------------------------------------------- sweep lock


def test_a_second_sweep_into_a_busy_folder_is_refused(tmp_path):
    from pamsim.studies.sweep import LOCK_FILE, load_sweep, run_sweep
    from pamsim.studies.sweep.store import _lock_folder, _unlock

    out = tmp_path / "sweep"
    out.mkdir()
    sweep = load_sweep(EXAMPLES / "sweeps" / "sweep_valve_friction.toml")
    held = _lock_folder(out)  # as another process running into the folder would
    try:
        with pytest.raises(ValueError, match="another pamsim sweep is running into this folder"):
            run_sweep(sweep, out, max_runs=0, figure=False)
        code, _, err = run_cli(["sweep", EXAMPLES / "sweeps" / "sweep_valve_friction.toml",
                                "--out", out, "--max-runs", "0"])
        assert code == EXIT_INPUT and "another pamsim sweep" in err and str(out) in err
    finally:
        _unlock(held)
    summary = run_sweep(sweep, out, max_runs=0, figure=False)  # free again
    assert summary.done == 0 and (out / LOCK_FILE).exists()


def test_monte_carlo_summary_has_the_nrmse_percentiles(tmp_path):
    import pandas as pd

    from pamsim.studies.sweep import parse_sweep, run_sweep

    text = ('kind = "monte-carlo"\nsamples = 12\nseed = 2\n[scenario.simulation]\n'
            'duration_s = 1.0\n[[parameters]]\nname = "plant.muscle.viscous_friction_Ns"\n'
            'relative = 0.3\n')
    sweep = parse_sweep(text)
    summary = run_sweep(sweep, tmp_path / "mc", figure=False)
    document = json.loads((tmp_path / "mc" / "summary.json").read_text())
    frame = pd.read_csv(tmp_path / "mc" / "results.csv")
    ok = frame.loc[frame["failed"].astype(str) == "False", "nrmse_pct"].to_numpy(float)
    assert ok.size == 12 and np.ptp(ok) > 0.0
    for q in (5, 50, 95):
        assert document["nrmse_percentiles"][str(q)] == pytest.approx(np.percentile(ok, q))
    assert "percentiles" in summary.line()


# --------------------------------------------------------------------------- check / run kinds


@pytest.mark.parametrize("path,kind,command", [
    (EXAMPLES / "knee_sine.toml", "valid scenario", "sine reference"),
    (EXAMPLES / "rig" / "rig_30kg_4bar.toml", "valid rig scenario", "pamsim rig"),
    (EXAMPLES / "sweeps" / "sweep_valve_friction.toml", "valid grid sweep", "pamsim sweep"),
    (EXAMPLES / "sweeps" / "sweep_uncertainty.toml", "valid monte-carlo sweep", "pamsim sweep"),
], ids=["knee", "rig", "grid", "monte-carlo"])
def test_check_validates_every_file_kind(path, kind, command):
    code, out, err = run_cli(["check", path])
    assert code == 0, err
    assert kind in out and command in out


def test_check_names_the_field_of_an_invalid_rig_or_sweep(tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text("[rig]\nload_kg = -3.0\n")
    code, _, err = run_cli(["check", rig])
    assert code == EXIT_INPUT and "rig.load_kg = -3.0: out of range" in err
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'kind = "grid"\nscenario = "{(EXAMPLES / "knee_sine.toml").as_posix()}"\n'
                     '[[parameters]]\nname = "plant.valve.max_area"\nvalues = [1.0]\n')
    code, _, err = run_cli(["check", sweep])
    assert code == EXIT_INPUT and "invalid sweep" in err and "plant.valve.max_area" in err


@pytest.mark.parametrize("path,command", [
    (EXAMPLES / "rig" / "rig_30kg_4bar.toml", "pamsim rig"),
    (EXAMPLES / "sweeps" / "sweep_valve_friction.toml", "pamsim sweep"),
], ids=["rig", "sweep"])
def test_run_on_another_kind_of_file_points_to_its_command(tmp_path, path, command):
    code, _, err = run_cli(["run", path, "--out", tmp_path / "out"])
    assert code == EXIT_INPUT
    assert f"run it with `{command} {path} --out DIR`" in err
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- fit-static


def test_fit_static_warns_about_an_implausible_radius_and_bounds(tmp_path):
    data = ROOT / "src/pamsim/data/festo_dmsp_20_300_force_map.csv"
    code, out, err = run_cli(["fit-static", data, "--radius-mm", "0.01", "--model",
                              "tondu-lopez", "--out", tmp_path / "fit"])
    assert code == 0
    document = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert any("--radius-mm 0.01 is implausible" in w for w in document["warnings"])
    assert any("ended on the law's bound" in w for w in document["warnings"])
    assert "warning: --radius-mm 0.01 is implausible" in err and "metres" in err
    assert document["results"][0]["fit"]["at_bounds"]
    header, row = out.splitlines()[1:3]
    assert header.endswith("at bounds") and row.split()[-1] != "-"
    # the muscle's own radius: no warning
    code, _, err = run_cli(["fit-static", data, "--radius-mm", "10", "--model", "tondu-lopez",
                            "--out", tmp_path / "fit10"])
    assert code == 0 and "warning" not in err
    assert json.loads((tmp_path / "fit10" / "fit.json").read_text())["warnings"] == []


def test_the_parsers_law_names_are_the_laws():
    from pamsim.identify.cli import STATIC_LAW_NAMES
    from pamsim.laws.static_models import STATIC_LAWS

    assert tuple(STATIC_LAWS) == STATIC_LAW_NAMES


# --------------------------------------------------------------------------- fit-dynamic


def test_an_undetermined_parameter_is_flagged_not_an_overflow(tmp_path, monkeypatch):
    """A half-width beyond exp's range (about 710 in log space) gave OverflowError."""
    import pamsim.identify.dynamic as dynamic
    from pamsim.identify.timeseries import read_timeseries
    from pamsim.scenarios.rig import load_rig_scenario

    assert dynamic.interval(2.0, 1000.0) == (0.0, math.inf)
    assert dynamic.interval(2.0, math.inf) == (0.0, math.inf)
    low, high = dynamic.interval(2.0, math.log(1.1))
    assert low == pytest.approx(2.0 / 1.1) and high == pytest.approx(2.2)

    real = dynamic._covariance

    def huge_sigma(*args, **kwargs):  # as for a parameter the record hardly moves
        sigma, *rest = real(*args, **kwargs)
        return (np.full_like(sigma, 500.0), *rest)

    monkeypatch.setattr(dynamic, "_covariance", huge_sigma)
    scenario = load_rig_scenario(EXAMPLES / "rig" / "rig_30kg_4bar.toml")
    data = read_timeseries(EXAMPLES / "data" / "rig_30kg_4bar_synthetic.csv", "rig")
    result = dynamic.fit_dynamic(scenario, data, ["cv"], max_evaluations=20)
    cv = result.parameters[0]
    assert cv.status == "not identifiable" and cv.ci95_low == 0.0 and cv.ci95_high == math.inf
    json.dumps(result.to_json_dict(), allow_nan=False)
    assert "95 % interval unbounded" in result.fitted_toml()


# --------------------------------------------------------------------------- start-up


def test_help_imports_no_numerical_library():
    code = ("import sys, pamsim.cli; pamsim.cli.build_parser(); "
            "heavy = [m for m in ('numba', 'scipy', 'pandas', 'matplotlib', 'pydantic') "
            "if m in sys.modules]; print(heavy)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"


def test_the_compile_notice_appears_when_numba_compiles_and_only_then(tmp_path):
    import importlib.util

    from pamsim.compile_notice import PREFIX, WHY, compile_notice

    source = tmp_path / "fresh_kernel.py"
    source.write_text("from numba import njit\n@njit\ndef triple(x):\n    return 3 * x\n")
    spec = importlib.util.spec_from_file_location("fresh_kernel", source)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    stream = io.StringIO()
    with compile_notice(stream, interactive=False):
        assert module.triple(2) == 6  # compiles now
        assert module.triple(3) == 9  # already compiled
    # one line, once, saying what and why
    assert stream.getvalue() == f"{PREFIX} fresh_kernel.triple ({WHY})...\n"
    quiet = io.StringIO()
    with compile_notice(quiet, interactive=False):
        assert module.triple(4) == 12
    assert quiet.getvalue() == ""
    live = io.StringIO()
    with compile_notice(live, interactive=True, interval=0.01):
        assert module.triple(2.5) == 7.5  # a new signature: compiles
    assert live.getvalue().startswith(f"\r{PREFIX} fresh_kernel.triple ({WHY})")
    assert "done" in live.getvalue() and live.getvalue().endswith("\n")


def test_the_compile_notice_names_a_kernel_in_words():
    from pamsim.compile_notice import describe
    from pamsim.engine.dispatch import kernel
    from pamsim.engine.tableau import TABLEAUS

    module = kernel("knee", "rhs_into_orifice", "pid", TABLEAUS["rk4"])
    assert describe(module.run_loop.py_func) == (
        "the knee loop with the pid controller (rhs_into_orifice, the rk4 tableau)")
    step = module.step.py_func
    assert describe(step) == "the knee plant's step (rhs_into_orifice, the rk4 tableau)"


def test_simulate_batch_uses_the_threads_asked_for_and_leaves_numba_alone():
    import numba

    from pamsim.controllers.pid import PIDParams
    from pamsim.params import KneeParams
    from pamsim.references import SineReference
    from pamsim.run.batch import simulate_batch

    before = numba.get_num_threads()
    plants = [KneeParams()] * 3
    two = simulate_batch(plants, PIDParams(), SineReference(), duration=0.2, threads=2)
    one = simulate_batch(plants, PIDParams(), SineReference(), duration=0.2, threads=1)
    many = simulate_batch(plants[:2], PIDParams(), SineReference(), duration=0.2, threads=8)
    assert (two.threads, one.threads, many.threads) == (2, 1, 2)  # never more than the runs
    np.testing.assert_array_equal(two.metrics, one.metrics)  # the same code on each thread
    assert numba.get_num_threads() == before


def test_run_defaults_have_one_source():
    from pamsim.engine import oracle
    from pamsim.params import SimulationParams
    from pamsim.run import batch, open_loop, simulation

    defaults = SimulationParams()
    expected = {"duration": defaults.duration_s, "time_step": defaults.time_step_s,
                "pressure_margin": defaults.pressure_margin}
    functions = (simulation.simulate, batch.simulate_batch, open_loop.simulate_open_loop,
                 simulation.prepare_closed_loop, oracle.run_oracle)
    for function in functions:
        parameters = inspect.signature(function).parameters
        for name, value in expected.items():
            if name in parameters and parameters[name].default is not inspect.Parameter.empty:
                assert parameters[name].default == value, (function.__name__, name)


def test_a_result_prints_on_one_line():
    from pamsim import KneeParams, PIDParams, SineReference, simulate

    result = simulate(KneeParams(), PIDParams(), SineReference(), duration=0.5)
    text = repr(result)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("SimulationResult(engine='compiled', method='rk4', samples=501")
    assert f"nrmse_pct={result.metrics().nrmse_pct:.4g}" in text


@pytest.mark.parametrize("make,needle", [
    (lambda tmp: tmp, "it is a folder"),
    (lambda tmp: Path("/dev/null"), "not a regular file"),
    (lambda tmp: tmp / "missing.toml", "No such file"),
], ids=["folder", "device", "missing"])
def test_a_file_that_cannot_be_read_is_named(tmp_path, make, needle):
    path = make(tmp_path)
    if not path.exists() and needle != "No such file":
        pytest.skip(f"{path} does not exist here")
    code, _, err = run_cli(["check", path])
    assert code == EXIT_INPUT and str(path) in err and needle in err
    assert len(err.strip().splitlines()) == 2  # the file, then one problem


def test_a_model_that_is_no_valid_plant_is_refused_by_check_and_run(tmp_path, capsys):
    path = tmp_path / "mismatch.toml"
    path.write_text('[controller]\nkind = "sliding-mode"\n[model.scale]\n'
                    '"valve.max_area_mm2" = 1e6\n')
    for argv in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        assert main(argv) == EXIT_INPUT
        message = capsys.readouterr().err
        assert str(path) in message and "model:" in message
        assert "valve.max_area_mm2 = 41500000.0" in message and "[0.01, 2000.0] mm^2" in message
        assert "Traceback" not in message and "pydantic" not in message
    assert not (tmp_path / "out").exists()
