"""Tests of ``pamsim app``: the controls, the tab's session, air use, and the page in a browser.

The browser test starts ``pamsim app --port 0`` on the loopback interface and works the
page in headless Chromium (Debian's ``chromium`` and ``chromium-driver``, through
Selenium) as a person would: it types a gain, picks a reference and types its period, pins
a run, downloads the scenario, the time series and the figure, and types invalid values.
What the page plots and shows is compared with :func:`pamsim.simulate` run here on the
same parameters, the downloaded scenario is run again with ``pamsim run``, and the
messages with those of ``pamsim check``; a half-typed number is shown not to run. Without a
browser the test is skipped, except in CI (``CI`` set), where that is a failure.

The server test starts ``pamsim app`` too and opens several sessions at once over Bokeh's
protocol (:mod:`pamsim.app.probe`), some leaving early, then reads the server's log.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import pytest
from pydantic import TypeAdapter

from pamsim import KneeParams, PIDParams, SineReference, TriangleReference, simulate
from pamsim.app.air import KG_PER_NORMAL_LITRE, air_use
from pamsim.app.browser import browser_missing
from pamsim.app.controls import (
    CONTROLLER_HIDDEN,
    CONTROLLERS,
    REFERENCE_KINDS,
    ModelControls,
    controller_controls,
    disturbance_controls,
    law_controls,
    model_at,
    model_controls,
    plant_controls,
    reference_controls,
    simulation_controls,
)
from pamsim.app.figure import figure_png
from pamsim.app.session import MAX_SAMPLES, Session, plot_data, problem_target, run_warnings
from pamsim.cli import EXIT_INPUT, main
from pamsim.controllers import SCENARIO_CONTROLLERS
from pamsim.controllers.sliding_mode import SlidingModeParams
from pamsim.controllers.stiffness import StiffnessParams
from pamsim.disturbances import Disturbances, TorqueDisturbance
from pamsim.params import SimulationParams
from pamsim.scenarios import dump_scenario, parse_scenario
from pamsim.studies.paper import paper_scenarios

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def all_controls(data: dict):
    """``(control, parameter set)`` of every number control the page has."""
    pairs = [(c, model_at(c.path.rsplit(".", 1)[0]))
             for c in plant_controls(data) + law_controls(data)]
    from pamsim.app.controls import CONTROLLERS as PAGE_CONTROLLERS

    for kind, module in SCENARIO_CONTROLLERS.items():
        if kind not in PAGE_CONTROLLERS:  # written for another plant (the leg's)
            continue
        for control in controller_controls(kind, {}):
            tables = control.path.split(".")[1:-1]  # controller.pid.kp_per_rad: ["pid"]
            model = module.PARAMS
            for table in tables:
                model = model.model_fields[table].annotation
            pairs.append((control, model))
    pairs += [(c, model_at(c.path.rsplit(".", 1)[0])) for c in disturbance_controls(data)]
    pairs += [(c, SimulationParams) for c in simulation_controls(data)]
    pairs += [(c, ModelControls) for c in model_controls(data)]
    for kind, model in REFERENCE_KINDS.items():
        if kind != "table":
            pairs += [(c, model) for c in reference_controls(kind, {})]
    return pairs


def expected_texts(result) -> dict[str, str]:
    """The metrics the page should show for ``result``, formatted here."""
    m = result.metrics()
    return {"rmse": f"{m.rmse_deg:.3f}", "max_error": f"{m.mae_deg:.3f}",
            "nrmse": f"{m.nrmse_pct:.3f}",
            "air": f"{air_use(result).total_kg / KG_PER_NORMAL_LITRE:.2f}"}


def check_problems(tmp_path: Path, toml: str, capsys) -> list[str]:
    """The problem lines ``pamsim check`` prints for scenario text ``toml``."""
    path = tmp_path / "check.toml"
    path.write_text(toml, encoding="utf-8")
    capsys.readouterr()
    assert main(["check", str(path)]) == EXIT_INPUT
    err = capsys.readouterr().err
    return [line.removeprefix("  - ") for line in err.splitlines() if line.startswith("  - ")]


# ----------------------------------------------------------------- controls and session


def test_the_static_law_is_chosen_on_the_page_with_its_own_coefficients():
    """Every law fit-static fits; only its coefficients shown; the run is the scenario's."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.params import STATIC_LAW_FIELDS, MuscleParams

    base = paper_scenarios()["sine"].model_copy(
        update={"simulation": SimulationParams(duration_s=2.0)})
    doc = Document()
    page = build_document(doc, base)
    law = doc.get_model_by_name("input:plant.muscle.static_law")
    assert law.options == list(STATIC_LAW_FIELDS)

    def shown():
        return {path.rsplit(".", 1)[1] for path in page.rows
                if path.startswith("plant.muscle.") and page.shown(path)
                and path.rsplit(".", 1)[1] in set(MuscleParams.model_fields) - {
                    "braid_angle_deg", "rest_length_m", "radius_mm", "viscous_friction_Ns",
                    "coulomb_friction_N", "static_law", "friction_rate_width_per_s"}}

    assert shown() == {"correction_k"}
    law.value = "reynolds"
    assert shown() == {"force_stress_bar", "force_gain", "stiffness_stress_bar",
                       "stiffness_gain"}
    doc.get_model_by_name("input:plant.muscle.force_gain").value = 16.0
    page._evaluate()
    current = page.session.current
    muscle = current.scenario.plant.muscle
    assert (muscle.static_law, muscle.force_gain) == ("reynolds", 16.0)
    assert current.metrics == current.scenario.run().metrics()
    # back to Tondu-Lopez: Reynolds' coefficients return to their defaults (a muscle may
    # not hold another law's), so the change is accepted, not refused
    law.value = "tondu-lopez"
    page._evaluate()
    muscle = page.session.current.scenario.plant.muscle
    assert (muscle.static_law, muscle.force_gain) == ("tondu-lopez", 14.0)
    assert shown() == {"correction_k"}
    assert doc.get_model_by_name("input:plant.muscle.force_gain") is None  # off the page
    assert page.session.current.metrics == base.run().metrics()
    law.value = "reynolds"  # on show again: at the default, not at the 16 typed before
    assert doc.get_model_by_name("input:plant.muscle.force_gain").value == 14.0


def test_the_controllers_model_is_set_on_the_page_as_the_model_section(tmp_path, capsys):
    """Factors and a payload written as [model] entries; the run and the TOML are the scenario's."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document

    base = paper_scenarios()["sine"].model_copy(
        update={"simulation": SimulationParams(duration_s=2.0)})
    doc = Document()
    page = build_document(doc, base)
    doc.get_model_by_name("controller_kind").value = "sliding-mode"
    page._evaluate()
    exact = page.session.current.metrics
    doc.get_model_by_name("input:model.viscous_friction_factor").value = 1.5
    doc.get_model_by_name("input:model.payload_kg").value = 0.5
    page._evaluate()
    current = page.session.current
    assert current.scenario.model.scale == {"muscle.viscous_friction_Ns": 1.5}
    assert current.scenario.model.values == {"joint.payload_kg": 0.5}
    assert current.metrics == current.scenario.run().metrics()
    assert current.metrics.rmse_deg > exact.rmse_deg  # the model-based law feels the mismatch
    name, text = page.session.scenario_toml()
    (tmp_path / name).write_text(text)
    assert main(["run", str(tmp_path / name), "--out", str(tmp_path / "run")]) == 0
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["rmse_deg"] == pytest.approx(current.metrics.rmse_deg, abs=1e-12)
    # a neutral factor removes its entry; out of its range, the message is at the control
    doc.get_model_by_name("input:model.viscous_friction_factor").value = 1.0
    page._evaluate()
    assert page.session.current.scenario.model.scale == {}
    doc.get_model_by_name("input:model.valve_area_factor").value = 11.0
    error = doc.get_model_by_name("error:model.valve_area_factor")
    assert error.visible and "allowed (0.0, 10.0]" in error.text


def test_controls_take_unit_and_range_from_the_parameter_schema():
    """Every control's unit and bounds are the field's JSON schema, read a second way."""
    data = paper_scenarios()["sine"].model_dump()
    for control, model in all_controls(data):
        name = control.path.rsplit(".", 1)[1]
        schema = model.model_json_schema()["properties"][name]
        schema = next((s for s in schema.get("anyOf", []) if s.get("type") in ("number",
                                                                                 "integer")),
                      schema)
        assert control.unit == model.model_json_schema()["properties"][name]["unit"]
        low = schema.get("minimum", schema.get("exclusiveMinimum"))
        high = schema.get("maximum", schema.get("exclusiveMaximum"))
        assert (control.low, control.low_open) == (low, "exclusiveMinimum" in schema), control
        assert (control.high, control.high_open) == (high, "exclusiveMaximum" in schema), control
        assert control.unit == "-" or control.unit in control.title
        # the slider stays inside the valid range and covers the value shown
        assert control.admits(control.slider_start) and control.admits(control.slider_end)
        assert control.slider_start < control.slider_end


def test_control_ranges_agree_with_validation():
    """A value a control admits validates; a bound it excludes does not (pydantic decides)."""
    data = paper_scenarios()["sine"].model_dump()
    for control, model in all_controls(data):
        name = control.path.rsplit(".", 1)[1]
        for value, valid in ((control.slider_start, True), (control.slider_end, True),
                             (control.low, not control.low_open),
                             (control.high, not control.high_open)):
            if value is None:
                continue
            info = model.model_fields[name]  # the field alone, without cross-field checks
            field = TypeAdapter(Annotated[info.annotation, *info.metadata])
            try:
                field.validate_python(value)
                validated = True
            except ValueError:
                validated = False
            assert validated == valid == control.admits(value), (control.path, value)


def test_session_answers_bad_values_with_the_messages_of_pamsim_check(tmp_path, capsys):
    """Out of range, empty, wrong type, NaN and a bad combination: a message, never a raise."""
    base = paper_scenarios()["sine"]
    toml = Session(base)
    toml.evaluate()
    text = toml.scenario_toml()[1]
    # values a TOML file can hold: the page's message is pamsim check's
    for path, old, new in (("plant.muscle.radius_mm", "radius_mm = 10.0", "radius_mm = 0.0"),
                           ("plant.joint.initial_contraction", "initial_contraction = 0.15",
                            "initial_contraction = 0.5"),
                           ("reference.high_deg", "high_deg = 30.0", "high_deg = -40.0"),
                           ("controller.kp_per_rad", "kp_per_rad = 7.0", "kp_per_rad = -1.0")):
        assert old in text
        session = Session(base)
        session.set_value(path, float(new.split(" = ")[1]))
        outcome = session.evaluate()
        assert outcome.run is None
        assert outcome.problems == check_problems(tmp_path, text.replace(old, new), capsys)
        assert problem_target(outcome.problems[0], [path, "plant.muscle.correction_k"]) == path
    # values from a crafted request: still one line naming the field, its unit and range
    for value in (None, "7", float("nan"), float("inf"), [1.0], {"a": 1}, True):
        session = Session(base)
        session.set_value("controller.kp_per_rad", value)
        outcome = session.evaluate()
        assert outcome.run is None and len(outcome.problems) == 1, value
        assert outcome.problems[0].startswith("controller.kp_per_rad"), outcome.problems
        assert "[0.0, 10000.0] 1/rad" in outcome.problems[0]
    # a run the page will not do, and a run the model cannot start
    session = Session(base)
    session.set_value("simulation.duration_s", 1.0e4)
    assert str(MAX_SAMPLES) in session.evaluate().problems[0]
    session = Session(base)
    session.set_value("reference.low_deg", -80.0)
    session.set_value("reference.high_deg", -70.0)
    assert "cannot start at rest at -75 deg" in session.evaluate().problems[0]


def test_session_never_takes_a_file_name_or_an_unknown_field():
    session = Session(paper_scenarios()["gait"])
    for path in ("reference.file", "reference.kind", "../../etc/passwd", "", "plant/.."):
        with pytest.raises(ValueError):
            session.set_value(path, "/etc/passwd")
    for kind in ("table", "../x", None, 3):
        with pytest.raises(ValueError, match="reference kind must be one of"):
            session.set_reference_kind(kind)
    with pytest.raises(ValueError, match="controller must be one of pid"):
        session.set_controller("mpc")
    assert session.data["reference"]["file"] is None
    # switching shapes keeps each shape's own values, in this tab only
    session.set_reference_kind("sine")
    session.set_value("reference.period_s", 3.0)
    session.set_reference_kind("gait")
    session.set_reference_kind("sine")
    assert session.value("reference.period_s") == 3.0
    assert Session(paper_scenarios()["gait"]).data["reference"]["kind"] == "gait"


def _numeric(prop: dict) -> bool:
    """Whether a JSON-schema property is a number (or a number or null)."""
    kinds = {prop.get("type")} | {p.get("type") for p in prop.get("anyOf", [])}
    return bool(kinds & {"number", "integer"}) and not kinds & {"string", "object", "boolean"}


def test_every_controller_of_the_engine_is_offered_with_all_its_gains():
    """The chooser lists every kind a knee scenario can name (not the leg's joint PID); each
    shows every numeric field."""
    from pamsim.controllers import controllers_for

    assert list(CONTROLLERS) == list(controllers_for("knee"))
    assert "pid-joints" not in CONTROLLERS and "leg-feedforward" not in CONTROLLERS
    for kind in CONTROLLERS:
        module = SCENARIO_CONTROLLERS[kind]
        shown = {c.path for c in controller_controls(kind, {})}
        # the fields of the kind's parameter set, walked here from its JSON schema
        schema = module.PARAMS.model_json_schema()
        expected = set()
        for name, prop in schema["properties"].items():
            if "$ref" in prop or "allOf" in prop:  # a nested table, e.g. [controller.pid]
                ref = (prop.get("$ref") or prop["allOf"][0]["$ref"]).rsplit("/", 1)[1]
                for inner, inner_prop in schema["$defs"][ref]["properties"].items():
                    if inner not in CONTROLLER_HIDDEN and "const" not in inner_prop \
                            and "enum" not in inner_prop:
                        expected.add(f"controller.{name}.{inner}")
            elif name not in CONTROLLER_HIDDEN and "enum" not in prop and "const" not in prop \
                    and _numeric(prop):  # a number, not a text (a policy's import path)
                expected.add(f"controller.{name}")
        assert shown == expected, kind
        # what `pamsim tune` searches is among them (adaptive names its sliding gains bare)
        assert {t.rsplit(".", 1)[-1] for t in module.TUNABLE} <= {
            p.rsplit(".", 1)[-1] for p in shown}, kind
    assert "controller.pid.kp_per_rad" in {c.path for c in controller_controls("pid-feedforward",
                                                                               {})}
    assert "controller.sliding.switching_gain" in {c.path for c in controller_controls("adaptive",
                                                                                       {})}


def test_session_runs_every_controller_and_disturbance_as_the_scenario_does(tmp_path, capsys):
    """Sliding mode with a torque pulse, then the stiffness controller on a 3/3 valve pair."""
    base = paper_scenarios()["sine"].model_copy(
        update={"simulation": SimulationParams(duration_s=3.0)})
    session = Session(base)
    session.set_value("controller.kp_per_rad", 5.0)
    session.set_controller("sliding-mode")
    assert session.value("controller.kp_per_rad") is None  # the PID's gains are not its own
    assert session.value("controller.switching_gain") == SlidingModeParams().switching_gain
    session.set_value("controller.switching_gain", 0.8)
    for name, value in (("kind", "pulse"), ("torque_Nm", 4.0), ("start_s", 1.0),
                        ("duration_s", 0.5)):
        session.set_value(f"disturbances.torque.{name}", value)
    outcome = session.evaluate()
    assert outcome.problems == [] and outcome.run is not None
    pulse = TorqueDisturbance(kind="pulse", torque_Nm=4.0, start_s=1.0, duration_s=0.5)
    sliding = SlidingModeParams(switching_gain=0.8)
    expected = simulate(base.plant, sliding, base.reference, duration=3.0,
                        disturbances=Disturbances(torque=pulse))
    np.testing.assert_array_equal(outcome.run.result["theta"], expected["theta"])
    assert outcome.run.metrics == expected.metrics()
    undisturbed = simulate(base.plant, sliding, base.reference, duration=3.0)
    during = (expected.time > 1.1) & (expected.time < 1.5)
    assert np.max(np.abs(expected["theta"] - undisturbed["theta"])[during]) > 1e-4  # it acts
    name, text = session.scenario_toml()
    again = parse_scenario(text, source=name)
    assert again == outcome.run.scenario
    assert again.controller == sliding and again.disturbances.torque == pulse
    # back to the PID: the gain set for it in this tab is still there
    session.set_controller("pid")
    assert session.value("controller.kp_per_rad") == 5.0

    # stiffness needs a 3/3 valve pair: with the 5/3 the message of pamsim run, at the layout
    session.set_controller("stiffness")
    problems = session.evaluate().problems
    bad = tmp_path / "stiffness.toml"
    bad.write_text(dump_scenario(session.validate()), encoding="utf-8")  # valid as a file
    capsys.readouterr()
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert len(problems) == 1 and problems[0] in err  # check and run refuse it in these words
    assert problem_target(problems[0], ["controller.stiffness_Nm_per_rad",
                                        "plant.valve.layout"]) == "plant.valve.layout"
    session.set_value("plant.valve.layout", "3/3-pair")
    session.set_value("controller.stiffness_Nm_per_rad", 20.0)
    run = session.evaluate().run
    plant = base.plant.model_copy(update={"valve": base.plant.valve.model_copy(
        update={"layout": "3/3-pair"})})
    expected = parse_scenario(session.scenario_toml()[1]).run()
    direct = simulate(plant, StiffnessParams(stiffness_Nm_per_rad=20.0), base.reference,
                      duration=3.0, disturbances=Disturbances(torque=pulse))
    assert run.result.two_valves
    np.testing.assert_array_equal(run.result.commands, direct.commands)
    assert run.metrics == direct.metrics() == expected.metrics()
    assert run.scenario.plant.valve.layout == "3/3-pair"
    with pytest.raises(ValueError, match="chosen with the controller"):
        session.set_value("controller.kind", "pid")


def test_air_use_is_the_supply_side_inflow():
    """Zero with the valve closed; the supply-side flow integrated independently otherwise."""
    closed = simulate(KneeParams(), PIDParams(kp_per_rad=0.0, ki_per_rad_s=0.0, kd_s_per_rad=0.0),
                      SineReference(), duration=1.0)
    assert np.all(closed["command"] == 0.0)
    assert air_use(closed).total_kg == 0.0
    result = simulate(KneeParams(), PIDParams(), SineReference(), duration=4.0)
    use = air_use(result)
    u, dt = result["command"][:-1], np.diff(result.time)
    # left-rectangle sums of the mass flows into each muscle while it is on the supply side
    flexor = np.sum((result["mdot_flexor"][:-1] * dt)[u > 0])
    extensor = np.sum((result["mdot_extensor"][:-1] * dt)[u < 0])
    assert use.flexor_kg == pytest.approx(flexor, rel=0.02)
    assert use.extensor_kg == pytest.approx(extensor, rel=0.02)
    # drawn minus vented is the net air the muscles gained (mass balance)
    vented = (np.sum(np.diff(result["air_in_flexor"])[u <= 0])
              + np.sum(np.diff(result["air_in_extensor"])[u >= 0]))
    gained = result["air_in_flexor"][-1] + result["air_in_extensor"][-1]
    assert use.total_kg + vented == pytest.approx(gained, rel=1e-9, abs=1e-15)
    assert vented < 0.0 < use.total_kg
    assert use.total_normal_litres == pytest.approx(use.total_kg / 1.185e-3, rel=1e-12)


def test_plotted_data_keeps_every_extreme():
    """The thinned table holds each span's minimum and maximum of every signal, in order."""
    rng = np.random.default_rng(3)
    time = np.arange(10001) * 1e-3
    walk = np.cumsum(rng.standard_normal(time.size))
    walk[4321] += 500.0  # a one-sample spike
    walk[7000:] -= 300.0  # a step
    ripple = np.sin(2 * np.pi * 10.0 * time) + 0.1 * rng.standard_normal(time.size)
    shown = plot_data({"time_s": time, "walk": walk, "ripple": ripple}, spans=250)
    index = np.searchsorted(time, shown["time_s"])
    np.testing.assert_array_equal(time[index], shown["time_s"])
    np.testing.assert_array_equal(walk[index], shown["walk"])
    np.testing.assert_array_equal(ripple[index], shown["ripple"])
    assert 4321 in index and {0, 10000} <= set(index) and np.all(np.diff(index) > 0)
    assert len(index) <= 2 * 2 * 250 + 2
    size = -(-10001 // 250)  # samples per span, rounded up
    for start in range(0, 10001, size):
        inside = index[(index >= start) & (index < start + size)]
        for values in (walk, ripple):
            block = values[start:start + size]
            assert values[inside].max() == block.max() and values[inside].min() == block.min()
    short = plot_data({"time_s": time, "walk": walk}, window=(2.0, 2.4), spans=250)
    np.testing.assert_array_equal(short["walk"], walk[1999:2402])  # few samples: all of them


def test_page_opens_on_every_example_scenario():
    """Gait, table, datasheet valve, slow valve: each page's first run is the file's run."""
    pytest.importorskip("bokeh")
    from bokeh.core.validation.check import check_integrity
    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.scenarios import load_scenario

    examples = sorted((Path(__file__).parents[1] / "examples").glob("knee_*.toml"))
    assert len(examples) >= 4
    for path in examples:
        scenario = load_scenario(path)
        doc = Document()
        page = build_document(doc, scenario)
        assert page.session.current is not None, (path, page._status)
        assert doc.get_model_by_name("error:general") is None  # no message, so none made
        # Bokeh's own checks of a document, which the server skips for every tab
        issues = check_integrity(doc.models)
        assert issues.error == [] and issues.warning == [], (path, issues)
        kind = doc.get_model_by_name("reference_kind")
        assert kind.value == scenario.reference.kind and ("table" in kind.options) == (
            scenario.reference.kind == "table")
        expected = scenario.run().metrics()
        assert page.session.current.metrics == expected, path
        if scenario.reference.kind == "table":  # its own controls, none of them a file name
            assert page.shown("reference.interpolation")
            assert doc.get_model_by_name("input:reference.file") is None


def test_app_without_its_extra_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bokeh", None)  # import bokeh raises ImportError
    assert main(["app"]) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.startswith("pamsim: ") and "pip install -e '.[app]'" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_help_does_not_import_the_page():
    code = ("import sys; from pamsim.cli import build_parser; build_parser().format_help(); "
            "print(sorted(m for m in ('bokeh', 'selenium', 'tornado') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_page_document_rejects_malformed_widget_values():
    """What a crafted websocket message could set on a widget gets a message, never a raise."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document
    from bokeh.events import RangesUpdate
    from bokeh.models import Plot

    from pamsim.app.page import build_document

    doc = Document()
    page = build_document(doc, paper_scenarios()["sine"])
    source = page.sources["current"]
    before = np.array(source.data["theta_deg"])
    kp = doc.get_model_by_name("input:controller.kp_per_rad")
    for value in (float("nan"), -3.0, None):
        kp.value = value
        page._evaluate()  # what the next tick would run
        error = doc.get_model_by_name("error:controller.kp_per_rad")
        assert error.visible and "controller.kp_per_rad = " in error.text, value
        np.testing.assert_array_equal(source.data["theta_deg"], before)  # the plot is kept
    doc.get_model_by_name("reference_kind").value = "../../etc/passwd"
    general = doc.get_model_by_name("error:general")
    assert general.visible and "reference kind must be one of" in general.text
    # a zoom to 2..2.4 s: that window with every sample, then the whole run thinned again
    figure = next(f for f in doc.select({"type": Plot}))
    page._zoomed(RangesUpdate(figure, x0=2.0, x1=2.4))
    page._redraw()
    np.testing.assert_allclose(source.data["time_s"], np.arange(1999, 2402) * 1e-3, rtol=1e-12)
    page._zoomed(RangesUpdate(figure, x0=-1.0, x1=11.0))
    page._redraw()
    assert len(source.data["time_s"]) < 10001 // 2 and source.data["time_s"][-1] == 10.0
    kp.value = 5.0
    page._evaluate()
    assert not doc.get_model_by_name("error:controller.kp_per_rad").visible
    expected = simulate(KneeParams(), PIDParams(kp_per_rad=5.0), SineReference(), duration=10.0)
    shown = np.searchsorted(expected.time, source.data["time_s"])
    np.testing.assert_allclose(source.data["theta_deg"], np.degrees(expected["theta"])[shown],
                               rtol=1e-12, atol=1e-12)


def test_page_rebuilds_the_gains_for_the_chosen_controller():
    """Each kind's own rows, the layout and the torque's fields; both 3/3 commands plotted."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document

    base = paper_scenarios()["sine"].model_copy(
        update={"simulation": SimulationParams(duration_s=2.0)})
    doc = Document()
    page = build_document(doc, base)
    kind = doc.get_model_by_name("controller_kind")
    from pamsim.controllers import controllers_for

    assert [value for value, _ in kind.options] == list(controllers_for("knee"))
    assert np.all(np.isnan(page.sources["current"].data["command_extensor"]))  # a 5/3 valve
    for name in ("input:disturbances.torque.kind", "input:disturbances.payload.mass_kg",
                 "input:disturbances.supply.pressure_bar_abs",
                 "input:disturbances.sensors.angle_noise_deg", "input:disturbances.valve.delay_s"):
        assert doc.get_model_by_name(name) is not None, name
    assert not page.shown("disturbances.torque.torque_Nm")  # kind "none"
    assert doc.get_model_by_name("input:disturbances.torque.torque_Nm") is None  # not made yet
    doc.get_model_by_name("input:disturbances.torque.kind").value = "step"
    assert page.shown("disturbances.torque.torque_Nm")
    assert doc.get_model_by_name("input:disturbances.torque.torque_Nm") is not None
    assert not page.shown("disturbances.torque.duration_s")

    kind.value = "pid-feedforward"
    assert doc.get_model_by_name("input:controller.pid.kp_per_rad").value == 2.0
    assert "controller.kp_per_rad" not in page.rows
    kind.value = "stiffness"
    page._evaluate()
    error = doc.get_model_by_name("error:plant.valve.layout")
    assert error.visible and "needs plant.valve.layout = &#x27;3/3-pair&#x27;" in error.text
    doc.get_model_by_name("input:plant.valve.layout").value = "3/3-pair"
    page._evaluate()
    assert not error.visible and page.session.current.result.two_valves
    plotted = page.sources["current"].data
    result = page.session.current.result
    shown = np.searchsorted(result.time, plotted["time_s"])
    np.testing.assert_array_equal(plotted["command_extensor"], result["command_extensor"][shown])
    assert page.session.current.metrics == page.session.current.scenario.run().metrics()
    assert set(page.rows) >= {"controller.stiffness_Nm_per_rad",
                              "controller.pressure_bandwidth_hz"}
    assert "controller.pid.kp_per_rad" not in page.rows
    assert figure_png(page.session)[1].startswith(PNG_SIGNATURE)


def short_sine(duration: float = 2.0, **controller):
    """The paper's sine scenario over ``duration`` seconds, with PID gains changed."""
    base = paper_scenarios()["sine"]
    return base.model_copy(update={"simulation": SimulationParams(duration_s=duration),
                                   "controller": base.controller.model_copy(update=controller)})


def test_each_disturbance_has_a_heading_over_its_fields():
    """The payload's and the supply's ``at_s`` each sit under the heading of their own table."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.controls import DISTURBANCE_SECTIONS, TORQUE_FIELDS
    from pamsim.app.page import build_document

    doc = Document()
    page = build_document(doc, short_sine())
    doc.get_model_by_name("input:disturbances.torque.kind").value = "stance"  # all its fields
    # the controls' grid line by line, and the disturbance heading last seen above each field
    heading, under, headings = None, {}, []
    for model, *_ in sorted(page.controls.children, key=lambda child: child[1:3]):
        name = model.name or ""
        if name.startswith("heading:"):
            heading = name.split(":", 1)[1]
            headings.append(heading)
            assert f"[{heading}]" in model.text
        elif name.startswith("input:disturbances."):
            under[name.split(":", 1)[1]] = heading
        elif name.startswith("input:") and heading is not None:
            heading = None  # the next section: no disturbance heading over its fields
    assert headings == [section for section, _ in DISTURBANCE_SECTIONS]
    expected = {f"{section}.{name}" for section, model in DISTURBANCE_SECTIONS
                for name in model.model_fields
                if section != "disturbances.torque" or name in ("kind", *TORQUE_FIELDS["stance"])}
    assert set(under) == expected
    assert {"disturbances.payload.at_s", "disturbances.supply.at_s"} <= set(under)
    for path, section in under.items():
        assert section == path.rsplit(".", 1)[0], path
    texts = [doc.get_model_by_name(f"heading:{h}").text for h in headings]
    assert len(set(texts)) == len(texts)  # each says what its disturbance does


def test_worker_pool_size_follows_the_cores():
    from pamsim.app.runs import MAX_WORKERS, RunPool, worker_count

    assert [worker_count(n) for n in (1, 2, 3, 4, 16)] == [2, 2, 3, 4, MAX_WORKERS]
    pool = RunPool()
    try:
        assert pool.workers == worker_count()
    finally:
        pool.shutdown()


def test_first_runs_of_a_kernel_are_told_apart_by_what_picks_the_kernel():
    """Gains and references share a kind (one kernel); a controller, method, valve or law
    does not; any dict a browser could send gives a kind, never an error."""
    import copy

    from pamsim.app.controls import assign
    from pamsim.app.runs import run_kind

    data = paper_scenarios()["sine"].model_dump()
    same = copy.deepcopy(data)
    assign(same, "controller.kp_per_rad", 3.0)
    assign(same, "reference.period_s", 4.0)
    assert run_kind(same) == run_kind(data)
    for path, value in (("controller.kind", "sliding-mode"), ("simulation.method", "euler"),
                        ("plant.valve.layout", "3/3-pair"), ("plant.valve.flow_law", "iso6358"),
                        ("plant.muscle.static_law", "reynolds")):
        other = copy.deepcopy(data)
        assign(other, path, value)
        assert run_kind(other) != run_kind(data), path
    for junk in (None, [], {"controller": [1]}, {"plant": {"valve": [{"layout": 1}]}}):
        hash(run_kind(junk))


def test_a_tabs_runs_go_to_the_pool_with_only_its_newest_values():
    """Values superseded while a run waits are never run; the run that starts takes the newest."""
    pytest.importorskip("bokeh")
    import asyncio
    import threading

    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.app.runs import RunPool, start_run

    base = short_sine()
    start = start_run(base)
    pool = RunPool(2)
    try:
        doc = Document()
        page = build_document(doc, base, runs=pool, start=start)
        # the tab opens with the run made once for every tab, not a run of its own
        first = page.session.current
        assert first.number == 1 and first.result is start[0].run.result
        assert first.metrics == base.run().metrics()
        kp = doc.get_model_by_name("input:controller.kp_per_rad")
        for value in (5.0, 6.0, 6.5):  # typed while the tab's run waits in the pool
            kp.value = value
        assert page._busy and page._latest.waiting
        # what the tab's run does when a worker starts it
        threads = []

        def job():
            threads.append(threading.current_thread().name)
            return page._take_and_compute()

        computed = pool.submit(job).result(timeout=300)
        assert threads[0].startswith("pamsim-run")
        assert page._latest.dropped == 2 and not page._latest.waiting  # 5.0 and 6.0: never run
        page._finish_run(computed)
        current = page.session.current
        assert current.number == 2 and current.scenario.controller.kp_per_rad == 6.5
        assert current.metrics == short_sine(kp_per_rad=6.5).run().metrics()
        assert not page._busy  # nothing waited: no run after it
        # a closed tab's waiting values are dropped, not run, and nothing more is sent to it
        kp.value = 4.0
        page._session_destroyed(None)
        assert pool.submit(page._take_and_compute).result(timeout=300) is None
        callbacks = len(doc.session_callbacks)
        asyncio.run(page._run_in_worker())  # a run that was on its way when the tab closed
        assert len(doc.session_callbacks) == callbacks
    finally:
        pool.shutdown()


def test_the_page_shows_the_warnings_of_pamsim_run(tmp_path, capsys):
    """kp = 73: a limit cycle saturating the valve; the page says what ``pamsim run`` says."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document

    scenario = short_sine(kp_per_rad=73.0)
    path = tmp_path / "kp73.toml"
    path.write_text(dump_scenario(scenario), encoding="utf-8")
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    prefix = "pamsim: warning: "
    printed = [line.removeprefix(prefix) for line in capsys.readouterr().err.splitlines()
               if line.startswith(prefix)]
    assert any("sat at a limit" in line for line in printed)
    assert any("oscillates" in line for line in printed)
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["warnings"] == printed

    doc = Document()
    page = build_document(doc, scenario)
    assert list(page.session.current.warnings) == printed
    assert page.summary.warnings.splitlines() == [f"warning: {line}" for line in printed]
    # a bad value keeps the run on show, and its warnings with it
    doc.get_model_by_name("input:controller.kp_per_rad").value = -1.0
    page._evaluate()
    assert page._stale and page.summary.warnings.splitlines() == [
        f"warning: {line}" for line in printed]
    # a gentler gain: the warnings of that run, again those pamsim run prints for it
    doc.get_model_by_name("input:controller.kp_per_rad").value = 2.0
    page._evaluate()
    path.write_text(dump_scenario(page.session.current.scenario), encoding="utf-8")
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(tmp_path / "gentle")]) == 0
    gentle = [line.removeprefix(prefix) for line in capsys.readouterr().err.splitlines()
              if line.startswith(prefix)]
    assert gentle != printed
    assert page.summary.warnings.splitlines() == [f"warning: {line}" for line in gentle]


@pytest.mark.slow
def test_sessions_leaving_early_leave_no_traceback_in_the_server_log(tmp_path):
    """Tabs that go while the server is busy (before the document, with the connection
    dropped, after sending a change) leave the log clean, and the server serves on."""
    pytest.importorskip("bokeh")
    import time

    from pamsim.app.browser import start_server
    from pamsim.app.probe import LEAVE_POINTS, run_sessions, tracebacks

    log = tmp_path / "server.log"
    process, url = start_server(log=log)
    try:
        change = ("input:controller.kp_per_rad", 5.0)  # entered once the first plot is in
        stayed, left = run_sessions(url, 3, 3 * len(LEAVE_POINTS), timeout=300, change=change)
        time.sleep(2.0)  # the server notices the dropped connections and lets them go
        again, _ = run_sessions(url, 1, 0, timeout=300, change=change)
    finally:
        process.terminate()
        process.wait(timeout=30)
    text = log.read_text(encoding="utf-8")
    assert tracebacks(text) == [], text[-4000:]
    assert "Error" not in text, text[-4000:]
    assert "warmed up" in text  # the kernels were loaded before the first tab
    assert sorted({t.left for t in left}) == sorted(LEAVE_POINTS)
    assert all(t.error is None for t in left), [t.error for t in left]
    for timing in stayed + again:  # each saw its first plot, then its own run's
        assert timing.error is None and timing.first_plot_s is not None, timing
        assert timing.rerun_s is not None, timing


# ----------------------------------------------------------------------------- browser

SKIP_REASON = browser_missing()


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """One server and one headless Chromium for the browser test(s) of this module."""
    if SKIP_REASON is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the browser test must run in CI: {SKIP_REASON}")
        pytest.skip(f"no browser to test the page: {SKIP_REASON}")
    from pamsim.app.browser import PageDriver, chromium, start_server

    downloads = tmp_path_factory.mktemp("downloads")
    process, url = start_server()
    driver = None
    try:
        driver = chromium(downloads)
        yield PageDriver(driver, url, downloads)
    finally:
        if driver is not None:
            driver.quit()
        process.terminate()
        process.wait(timeout=30)


def assert_plotted(page, result, which: str = "current"):
    """The page's plot data are samples of ``result``, the extremes of each signal among them."""
    time = np.array(page.column(which, "time_s"))
    index = np.searchsorted(result.time, time)
    np.testing.assert_array_equal(result.time[index], time)
    assert index[0] == 0 and index[-1] == result.time.size - 1
    for name, expected in (("theta_deg", np.degrees(result["theta"])),
                           ("reference_deg", np.degrees(result["reference"])),
                           ("error_deg", np.degrees(result["error"])),
                           ("p_flexor_bar", result["p_flexor"] / 1e5),
                           ("command", result["command"]),
                           ("force_extensor_N", result["force_extensor"])):
        value = np.array(page.column(which, name))
        np.testing.assert_allclose(value, expected[index], rtol=1e-12, atol=1e-12)
        assert (value.max(), value.min()) == pytest.approx((expected.max(), expected.min()),
                                                           rel=1e-12)


def test_page_in_a_browser(page, tmp_path, capsys):
    run = page.open()
    host = page.url.rstrip("/").split("//")[1]
    assert page.requested_hosts() <= {f"http://{host}", f"ws://{host}", "data", "blob"}

    # the page opens on the paper's knee tracking the sine
    plant, duration = KneeParams(), 10.0
    first = simulate(plant, PIDParams(), SineReference(), duration=duration)
    assert_plotted(page, first)
    assert page.metrics() == expected_texts(first)
    assert page.warnings() == [f"warning: {line}" for line in
                               run_warnings(paper_scenarios()["sine"], first)]
    # a click on a legend entry hides its line, a second click shows it again
    for visible in (False, True):
        page.legend_entry("line:theta_deg", "angle").click()
        assert page.wait_visible("line:theta_deg", visible) == visible
        assert page.wait_visible("line:reference_deg", True)

    # a gain: the plot and the metrics change, to what simulate gives
    page.type_number("controller.kp_per_rad", 5)
    run = page.wait_run(run)
    second = simulate(plant, PIDParams(kp_per_rad=5.0), SineReference(), duration=duration)
    assert_plotted(page, second)
    assert page.metrics() == expected_texts(second) != expected_texts(first)

    # the reference: another shape, then its period
    page.choose("reference_kind", "triangle")
    run = page.wait_run(run)
    page.type_number("reference.period_s", 1.5)
    run = page.wait_run(run)
    triangle = simulate(plant, PIDParams(kp_per_rad=5.0), TriangleReference(period_s=1.5),
                        duration=duration)
    assert_plotted(page, triangle)
    assert page.metrics() == expected_texts(triangle)

    # pin it, change the derivative gain: both runs on the same axes, both in the table
    page.click("pin")
    page.type_number("controller.kd_s_per_rad", 0.05)
    run = page.wait_run(run)
    fourth = simulate(plant, PIDParams(kp_per_rad=5.0, kd_s_per_rad=0.05),
                      TriangleReference(period_s=1.5), duration=duration)
    assert_plotted(page, fourth)
    assert_plotted(page, triangle, "pinned")
    assert page.metrics("pinned") == expected_texts(triangle)
    assert page.metrics() == expected_texts(fourth)

    # downloads: pamsim run reproduces the scenario, its metrics and its time series exactly
    page.click("download_toml")
    toml = page.wait_download(".toml")
    page.click("download_csv")
    csv = page.wait_download(".csv")
    page.click("download_png")
    png = page.wait_download(".png")
    assert png.read_bytes().startswith(PNG_SIGNATURE) and png.stat().st_size > 20_000
    out = tmp_path / "rerun"
    assert main(["run", str(toml), "--out", str(out)]) == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    m = fourth.metrics()
    assert (metrics["rmse_deg"], metrics["mae_deg"], metrics["nrmse_pct"]) == (
        m.rmse_deg, m.mae_deg, m.nrmse_pct)
    assert (out / "timeseries.csv").read_bytes() == csv.read_bytes()
    toml_text = toml.read_text()

    # an out-of-range value, then an invalid combination: pamsim check's message, by the control
    page.type_number("plant.muscle.radius_mm", 0)
    message = page.wait_text("error:plant.muscle.radius_mm")
    assert [message] == check_problems(
        tmp_path, toml_text.replace("radius_mm = 10.0", "radius_mm = 0.0"), capsys)
    assert page.status() == f"Not run: 1 problem(s) in the scenario; the plots show run {run}."
    assert_plotted(page, fourth)  # the last valid run stays on show
    page.type_number("plant.muscle.radius_mm", 10)
    run = page.wait_run(run)
    page.type_number("plant.joint.initial_contraction", 0.5)
    message = page.wait_text("error:plant.joint.initial_contraction")
    assert [message] == check_problems(
        tmp_path, toml_text.replace("initial_contraction = 0.15", "initial_contraction = 0.5"),
        capsys)
    assert page.text("error:plant.muscle.radius_mm") == ""

    # a second tab is a session of its own: the paper's knee, not this tab's changes
    first_tab = page.driver.current_window_handle
    page.driver.switch_to.new_window("tab")
    assert page.open() == 1
    assert page.value("controller.kp_per_rad") == 7
    assert_plotted(page, first)
    page.driver.close()
    page.driver.switch_to.window(first_tab)
    assert page.value("controller.kp_per_rad") == 5
    assert page.text("error:plant.joint.initial_contraction") == message
    assert math.isfinite(page.column("current", "theta_deg")[-1])

    # another controller: its own gains replace the PID's, and the run is simulate's
    page.type_number("plant.joint.initial_contraction", 0.15)
    run = page.wait_run(run)
    page.choose("controller_kind", "sliding-mode")
    run = page.wait_run(run)
    page.type_number("controller.switching_gain", 0.8)
    run = page.wait_run(run)
    sliding = simulate(plant, SlidingModeParams(switching_gain=0.8),
                       TriangleReference(period_s=1.5), duration=duration)
    assert_plotted(page, sliding)
    assert page.metrics() == expected_texts(sliding)

    # a half-typed value runs nothing: one digit of the friction's 300 deleted is not sent
    # until it is committed, and a change made meanwhile elsewhere runs with the 300
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    box = page.element("input:plant.muscle.viscous_friction_Ns")
    box.click()
    ActionChains(page.driver).send_keys(Keys.END + Keys.BACKSPACE).perform()
    assert box.get_attribute("value") == "30"
    page.script("Bokeh.documents[0].get_model_by_name(arguments[0]).value = 0.9;",
                "input:controller.switching_gain")  # set from a script: the box keeps focus
    run = page.wait_run(run)
    assert box.get_attribute("value") == "30"  # still being typed
    assert page.value("plant.muscle.viscous_friction_Ns") == 300
    gain = SlidingModeParams(switching_gain=0.9)
    assert page.metrics() == expected_texts(
        simulate(plant, gain, TriangleReference(period_s=1.5), duration=duration))
    ActionChains(page.driver).send_keys(Keys.ENTER).perform()  # committed: now it runs
    run = page.wait_run(run)
    assert page.value("plant.muscle.viscous_friction_Ns") == 30
    lighter = plant.model_copy(update={"muscle": plant.muscle.model_copy(
        update={"viscous_friction_Ns": 30.0})})
    assert page.metrics() == expected_texts(
        simulate(lighter, gain, TriangleReference(period_s=1.5), duration=duration))
