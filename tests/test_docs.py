"""The documentation builds with warnings as errors, and its key pages are there.

Runs the same Sphinx build as ``make docs`` (API reference from the docstrings, the
gallery and the tutorial notebook executed) on a copy of ``docs/`` in a temporary folder,
so that the gallery runs afresh whatever an earlier ``make docs`` left.
"""
import shutil
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_docs_build_without_warnings(tmp_path):
    source, out = tmp_path / "docs", tmp_path / "html"
    shutil.copytree(DOCS, source, ignore=shutil.ignore_patterns(
        "_build", "auto_gallery", "sg_execution_times.rst", "*.ipynb_checkpoints"))
    build = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(source), str(out)],
        capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stderr[-4000:]

    api = (out / "api" / "pamsim.html").read_text(encoding="utf-8")
    assert 'id="pamsim.simulate"' in api and 'id="pamsim.Scenario"' in api
    controllers = (out / "api" / "controllers.html").read_text(encoding="utf-8")
    for module in ("pid", "feedforward", "inverse", "sliding_mode", "adaptive", "stiffness",
                   "table", "velocity_ff"):
        assert f'id="module-pamsim.controllers.{module}"' in controllers, module
    for page, module in (("engine", "pamsim.engine.loop"), ("studies", "pamsim.studies.sweep"),
                         ("identify", "pamsim.identify.static"), ("params", "pamsim.params")):
        assert f'id="module-{module}"' in (out / "api" / f"{page}.html").read_text("utf-8")

    # the parameter reference: each field with its unit, range and source, from its metadata
    parameters = (out / "parameters.html").read_text(encoding="utf-8")
    for text in ("max_area_mm2", "mm^2", "[0.01, 2000.0] mm^2", "paper Table I",
                 "adaptation_band", "switching_gain", "supply_pressure_bar_abs"):
        assert text in parameters, text
    # every reference kind's fields, the table's file marked as required
    for text in ("period_s", "low_deg", "high_deg", "stride_s", "column", "interpolation",
                 "repeat", "one of: hold, linear", "(required)", "[0.001, 10000.0] s",
                 "(0.05, 100.0] s", "step_table.csv"):
        assert text in parameters, text

    # the pages the README links to, built from docs/*.md
    for page in ("usage", "cli", "model", "controllers", "fitting", "dynamic_fitting",
                 "analysis", "studies", "engine", "app", "interop", "testing"):
        assert (out / f"{page}.html").is_file(), page
    assert "with_values" in (out / "usage.html").read_text(encoding="utf-8")
    assert "held out" in (out / "controllers.html").read_text(encoding="utf-8")

    gallery = (out / "auto_gallery" / "index.html").read_text(encoding="utf-8")
    assert "plot_sine_tracking.html" in gallery and "plot_static_force.html" in gallery
    sine = (out / "auto_gallery" / "plot_sine_tracking.html").read_text(encoding="utf-8")
    # executed: its printed output and its figure
    assert '<div class="sphx-glr-script-out' in sine and "RMSE " in sine
    assert (out / "_images" / "sphx_glr_plot_sine_tracking_001.png").is_file()

    tutorial = (out / "tutorial.html").read_text(encoding="utf-8")
    for executed in ("in-sample NRMSE", "gains after", "4 of 4 runs done"):
        assert executed in tutorial, executed
