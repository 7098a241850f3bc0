"""Tests of ``pamsim app`` on a plant scenario: the leg's page, its session and its stick figure.

The page's runs are compared with :meth:`PlantScenario.run` on the same values, its messages
with ``pamsim check``'s on a file holding the same value, its downloads with ``pamsim run``'s
files, and its stick figure with :func:`pamsim.plants.leg.joint_positions` at the run's states
and at the reference's angles. The browser test opens the leg's page in headless Chromium,
drags the pose's time and presses Play: the figure in the browser is the frame of the slider's
time, and it moves while the page plays. Without a browser it is skipped, except in CI.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from pamsim.app.browser import browser_missing
from pamsim.app.plant_session import PlantSession, lookup, plot_columns, pose_frames
from pamsim.cli import EXIT_INPUT, main
from pamsim.plants import leg
from pamsim.scenarios.plant import dump_plant_scenario, load_plant_scenario

ROOT = Path(__file__).parents[1]
LEG_GAIT = ROOT / "examples" / "leg_gait.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_plant_scenario(LEG_GAIT)


@pytest.fixture(scope="module")
def page(scenario):
    """One page of the leg's gait, built without a server (its runs happen in place)."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document

    doc = Document()
    return build_document(doc, scenario)


def check_problems(tmp_path: Path, text: str, capsys) -> list[str]:
    path = tmp_path / "check.toml"
    path.write_text(text, encoding="utf-8")
    capsys.readouterr()
    assert main(["check", str(path)]) == EXIT_INPUT
    err = capsys.readouterr().err
    return [line.removeprefix("  - ") for line in err.splitlines() if line.startswith("  - ")]


def test_the_leg_page_opens_on_the_run_of_pamsim_run(page, scenario):
    from bokeh.core.validation.check import check_integrity

    from pamsim.app.plant_page import PlantPage

    assert isinstance(page, PlantPage)
    issues = check_integrity(page.doc.models)
    assert issues.error == [] and issues.warning == []
    run = page.session.current
    expected = scenario.run()
    assert run.metrics == expected.metrics()
    assert run.air_NL == pytest.approx(float(np.sum(expected.air_drawn())) / 1.185e-3,
                                       rel=1e-3)  # ISO 8778: 1.185 g a normal litre
    # one plot per joint, then the errors, pressures, commands and forces; the four pairs'
    # eight muscles, each labelled by its pair
    titles = [ylabel for ylabel, _ in page.panels]
    assert titles == ["q_hip [deg]", "q_knee [deg]", "q_ankle [deg]", "error [deg]",
                      "pressure [bar abs]", "valve command [-]", "muscle force [N]"]
    pressures = dict(page.panels[4][1])
    assert pressures["p_0a"] == "hip a" and pressures["p_3b"] == "rectus-hamstrings b"
    assert len(pressures) == 8 and len(dict(page.panels[5][1])) == 4
    # the plotted data are samples of the run, in degrees, every extreme among them
    data = page.source.data
    index = np.searchsorted(expected.time, data["time_s"])
    np.testing.assert_array_equal(expected.time[index], data["time_s"])
    for name in ("q_hip", "q_knee", "q_ankle"):
        full = np.degrees(expected[name])
        np.testing.assert_allclose(data[name], full[index], rtol=1e-12, atol=1e-12)
        assert (np.max(data[name]), np.min(data[name])) == (full.max(), full.min())
        np.testing.assert_allclose(data[f"reference_{name}"],
                                   np.degrees(expected[f"reference_{name}"])[index], rtol=1e-12)
    # the summary: a row per joint and their aggregate, as compare.csv has them
    text = page.summary.text
    m = run.metrics
    for name, c in m.coordinates.items():
        assert f"data-row='{name}' data-metric='nrmse' style='text-align:right;padding:0 8px'>" \
               f"{c.nrmse_pct:.3f}<" in text
    assert f"data-metric='nrmse' style='text-align:right;padding:0 8px'>{m.nrmse_pct:.3f}<" in text


def test_the_stick_figure_is_the_legs_pose_at_each_frame(page, scenario):
    run = page.session.current.result
    frames = page.frames.data
    t = np.asarray(frames["t"])
    assert t[0] == 0.0 and t[-1] == pytest.approx(run.time[-1], abs=0.04)
    np.testing.assert_allclose(np.diff(t), 0.04, rtol=1e-9)
    for i in (0, 57, len(t) - 1):
        k = np.searchsorted(run.time, t[i] + 1e-12, side="right") - 1  # the sample at or before
        points = leg.joint_positions(run.params, run.states[k, leg.Q:leg.Q + 3])
        ghost = leg.joint_positions(run.params, run.reference[k])
        for j in range(4):
            assert (frames[f"x{j}"][i], frames[f"y{j}"][i]) == tuple(points[j])
            assert (frames[f"rx{j}"][i], frames[f"ry{j}"][i]) == tuple(ghost[j])
    # the hip stays at the origin, the segments keep their lengths
    lengths = run.params[leg.LENGTHS:leg.LENGTHS + 3]
    xs = np.column_stack([frames[f"x{j}"] for j in range(4)])
    ys = np.column_stack([frames[f"y{j}"] for j in range(4)])
    assert np.all(xs[:, 0] == 0.0) and np.all(ys[:, 0] == 0.0)
    np.testing.assert_allclose(np.hypot(np.diff(xs), np.diff(ys)), np.tile(lengths, (len(t), 1)),
                               rtol=1e-12)
    # the page opens on frame 0; the browser draws the others
    assert page.pose.data["x"] == [frames[f"x{j}"][0] for j in range(4)]
    assert page.pose_time.end == t[-1] and page.pose_time.step == pytest.approx(0.04)
    # a plant without the hook draws none
    assert pose_frames(type("NoPoses", (), {"_plant": object(), "reference": None})()) is None


def test_a_change_on_the_page_is_the_run_of_the_changed_file(page, scenario, tmp_path, capsys):
    doc = page.doc
    doc.get_model_by_name("input:plant.pneumatics.supply_pressure_bar_abs").value = 6.0
    page._evaluate()
    assert page._status.startswith("Run ")
    changed = scenario.with_values({"plant.pneumatics.supply_pressure_bar_abs": 6.0})
    assert page.session.current.metrics == changed.run().metrics()
    # an item of the pairs' list, named by its pair
    assert doc.get_model_by_name("input:plant.pairs.1.valve.max_area_mm2") is not None
    assert "knee: valve.max_area_mm2" in page.rows["plant.pairs.1.valve.max_area_mm2"].label.text
    # a bad value: pamsim check's message for a file holding it, beside the control
    area = page.session.value("plant.pairs.1.valve.max_area_mm2")
    doc.get_model_by_name("input:plant.pairs.1.valve.max_area_mm2").value = -1.0
    page._evaluate()
    message = doc.get_model_by_name("error:plant.pairs.1.valve.max_area_mm2").text
    # the same value in a file: the second pair's valve ([[plant.pairs]] in order)
    head, *pairs = dump_plant_scenario(page.session.current.scenario).split("[[plant.pairs]]")
    pairs[1] = pairs[1].replace(f"max_area_mm2 = {area!r}", "max_area_mm2 = -1.0")
    lines = check_problems(tmp_path, "[[plant.pairs]]".join([head, *pairs]), capsys)
    assert lines == [message] and "allowed [0.01, 2000.0] mm^2" in message, (message, lines)
    assert page._status.startswith("Not run: 1 problem(s)")
    doc.get_model_by_name("input:plant.pairs.1.valve.max_area_mm2").value = area
    page._evaluate()
    assert doc.get_model_by_name("error:plant.pairs.1.valve.max_area_mm2").visible is False
    # the downloads: pamsim run reproduces the scenario, its metrics and its time series
    name, toml = page.session.scenario_toml()
    path = tmp_path / name
    path.write_text(toml, encoding="utf-8")
    out = tmp_path / "rerun"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    written = json.loads((out / "metrics.json").read_text())
    assert written["nrmse_pct"] == page.session.current.metrics.nrmse_pct
    assert (out / "timeseries.csv").read_text() == page.session.timeseries_csv()[1]
    assert page.session.figure_png()[1].startswith(b"\x89PNG\r\n\x1a\n")


def test_shapes_and_controllers_are_chosen_per_coordinate(page):
    doc, session = page.doc, page.session
    # a sine on the knee starts over the knee's present reference, not a default far off it
    doc.get_model_by_name("reference_kind:q_knee").value = "sine"
    shape = session.data["reference"]["q_knee"]
    gait = page.signals["reference_q_knee"]
    assert shape["kind"] == "sine" and shape["low"] == pytest.approx(gait.min(), abs=0.01)
    assert shape["high"] == pytest.approx(gait.max(), abs=0.01)
    assert page.shown("reference.q_knee.period_s") and not page.shown("reference.q_knee.column")
    doc.get_model_by_name("input:reference.q_knee.period_s").value = 1.5
    page._evaluate()
    run = page.session.current
    assert run.scenario.reference["q_knee"].period_s == 1.5
    assert run.metrics == run.scenario.run().metrics()
    # back to the gait: what was set for it in this tab comes back
    doc.get_model_by_name("reference_kind:q_knee").value = "gait"
    assert session.data["reference"]["q_knee"]["column"] == "knee_angle_r"
    # another controller: its gains replace the others, per joint
    doc.get_model_by_name("controller_kind").value = "pid-joints"
    assert page.shown("controller.knee.kp_per_rad")
    assert not page.shown("controller.pressure_gain")
    doc.get_model_by_name("input:controller.knee.kp_per_rad").value = 12.0
    page._evaluate()
    assert page.session.current.scenario.controller.knee.kp_per_rad == 12.0
    # a joint locked from the page: held at its start angle
    doc.get_model_by_name("input:plant.ankle.locked").value = "true"
    page._evaluate()
    result = page.session.current.result
    assert np.ptp(result["q_ankle"]) == 0.0 and np.ptp(result["q_knee"]) > 0.1
    doc.get_model_by_name("input:plant.ankle.locked").value = "false"


def test_the_session_sets_only_the_fields_the_page_shows(scenario):
    session = PlantSession(scenario)
    for path in ("plant.kind", "reference.q_knee.file", "reference.q_knee.column",
                 "controller.kind", "plant.pairs.9.valve.max_area_mm2", "name", "../x", 3):
        with pytest.raises(ValueError, match="unknown scenario field"):
            session.set_value(path, 1.0)
    with pytest.raises(ValueError, match="kind must be one of"):
        session.set_reference_kind("q_knee", "table")  # it started as a gait: no file name
    with pytest.raises(ValueError, match="unknown coordinate"):
        session.set_reference_kind("q_toe", "sine")
    with pytest.raises(ValueError, match="controller must be one of"):
        session.set_controller("os:system")
    # anything of any type reaches validation, which answers with a message
    for value in ("6", None, [], float("nan"), 1e300):
        session.set_value("plant.pneumatics.supply_pressure_bar_abs", value)
        outcome = session.evaluate()
        assert outcome.run is None and len(outcome.problems) == 1, (value, outcome.problems)
        assert outcome.problems[0].startswith("plant: pneumatics.supply_pressure_bar_abs")
    assert lookup(session.data, "plant.pairs.0.name") == "hip"
    assert lookup(session.data, "plant.pairs.7.name") is None


def test_plotted_signals_leave_out_the_muscles_a_leg_does_not_have(scenario):
    one_pair = scenario.with_values({"plant.pairs": [scenario.table()["plant"]["pairs"][1]],
                                     "plant.hip.locked": True, "plant.ankle.locked": True})
    result = one_pair.run(duration=0.5)
    columns = plot_columns(result)
    assert [c for c in columns if c.startswith("p_")] == ["p_0a", "p_0b"]
    assert [c for c in columns if c.startswith("command")] == ["command_0"]


# ----------------------------------------------------------------------------- browser

SKIP_REASON = browser_missing()


@pytest.fixture(scope="module")
def leg_page(tmp_path_factory):
    if SKIP_REASON is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the browser test must run in CI: {SKIP_REASON}")
        pytest.skip(f"no browser to test the page: {SKIP_REASON}")
    from pamsim.app.browser import PageDriver, chromium, start_server

    downloads = tmp_path_factory.mktemp("downloads")
    process, url = start_server(LEG_GAIT)
    driver = None
    try:
        driver = chromium(downloads)
        yield PageDriver(driver, url, downloads)
    finally:
        if driver is not None:
            driver.quit()
        process.terminate()
        process.wait(timeout=30)


POSE = """
const doc = Bokeh.documents[0];
const data = (name) => doc.get_model_by_name(name).data;
const get = (d, k) => Array.from(d instanceof Map ? d.get(k) : d[k]);
const pose = data("pose"), frames = data("frames");
const slider = doc.get_model_by_name("pose_time");
return {time: slider.value, x: get(pose, "x"), y: get(pose, "y"), t: get(frames, "t"),
        x1: get(frames, "x1"), y1: get(frames, "y1"), label: doc.get_model_by_name("play").label};
"""


def test_the_leg_page_in_a_browser_plays_its_stick_figure(leg_page, scenario):
    leg_page.open(timeout=120)
    host = leg_page.url.rstrip("/").split("//")[1]
    assert leg_page.requested_hosts() <= {f"http://{host}", f"ws://{host}", "data", "blob"}
    expected = scenario.run().metrics()
    shown = leg_page.script("""
        const root = (v => v.el.shadowRoot || v.el)(Bokeh.index.find_one(
            Bokeh.documents[0].get_model_by_name("summary")));
        const out = {};
        for (const cell of root.querySelectorAll("td[data-metric=nrmse]")) {
            out[cell.dataset.row] = cell.textContent;
        }
        return out;""")
    assert shown == {**{n: f"{c.nrmse_pct:.3f}" for n, c in expected.coordinates.items()},
                     "all": f"{expected.nrmse_pct:.3f}"}
    # a time set on the slider: the figure is that frame's
    leg_page.script("Bokeh.documents[0].get_model_by_name('pose_time').value = 2.0;")
    pose = leg_page.script(POSE)
    i = int(round(2.0 / 0.04))
    assert pose["x"][1] == pose["x1"][i] and pose["y"][1] == pose["y1"][i]
    # Play: the time runs on in real time and the figure follows; Pause stops it
    leg_page.script("Bokeh.documents[0].get_model_by_name('pose_time').value = 0.0;")
    leg_page.click("play")
    time.sleep(1.0)
    playing = leg_page.script(POSE)
    assert playing["label"] == "Pause" and playing["time"] > 0.2, playing["time"]
    i = int(round(playing["time"] / 0.04))
    assert playing["x"][1] == playing["x1"][i]
    leg_page.click("play")
    paused = leg_page.script(POSE)
    time.sleep(0.3)
    assert leg_page.script(POSE)["time"] == paused["time"] and paused["label"] == "Play"
