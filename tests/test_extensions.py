"""A plant and a controller from outside the package, as the docs write them
(docs/extending.md), through simulate, simulate_batch and the reference path."""
import importlib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from pamsim.engine.dispatch import external_sources

PAGE = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def page_files() -> dict[str, str]:
    """The page's code blocks, by the file name on their first line."""
    blocks = re.findall(r"```(?:python|toml)\n# file: (\S+)\n(.*?)```",
                        PAGE.read_text(encoding="utf-8"), re.DOTALL)
    return {name: code for name, code in blocks}


@pytest.fixture(scope="module")
def lift(tmp_path_factory):
    """The page's modules written into a folder on sys.path, and its script run there."""
    folder = tmp_path_factory.mktemp("extension")
    files = page_files()
    assert set(files) == {"toy_plant.py", "toy_controller.py", "run_lift.py", "knee_p.py",
                          "knee_p.toml", "lift.toml"}
    for name, code in files.items():
        (folder / name).write_text(code, encoding="utf-8")
    sys.path.insert(0, str(folder))
    try:
        namespace = {"__name__": "run_lift"}
        exec(compile(files["run_lift.py"], str(folder / "run_lift.py"), "exec"), namespace)
        yield folder, namespace
    finally:
        sys.path.remove(str(folder))
        for name in ("toy_plant", "toy_controller", "knee_p", "twin_lift", "twin_pd"):
            sys.modules.pop(name, None)


def test_the_lift_tracks_on_the_compiled_path_as_on_the_reference_path(lift):
    _, ns = lift
    result, slow = ns["result"], ns["slow"]
    assert result.spec.kind == "lift" and result.names[:4] == ("time", "x", "v", "p")
    assert result.unit("x") == "m" and result.unit("p") == "Pa"
    metrics = result.metrics()
    assert metrics.unit == "mm" and 0.0 < metrics.rmse < 0.5 and metrics.nrmse_pct < 2.0
    # fixed-step RK4 at 0.25 ms against RK45 at rtol 1e-6: the same loop, other integration
    np.testing.assert_allclose(result["x"], slow["x"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(result["p"], slow["p"], rtol=1e-5)


def test_the_batch_runs_the_same_loop(lift):
    _, ns = lift
    batch, result = ns["batch"], ns["result"]
    assert not batch.failed.any()
    metrics = result.metrics()
    np.testing.assert_allclose(batch.metrics[1], [metrics.rmse, metrics.max_abs_error,
                                                  metrics.nrmse_pct], rtol=1e-9)
    heavier = batch.metrics[:, 0]
    assert heavier[0] != heavier[2]  # the masses differ, and so do the runs


def test_the_start_state_holds_the_lift_at_rest(lift):
    """At rest with a constant reference the PD commands nothing, and the start state is
    an equilibrium of the plant's own right-hand side: the lift stays where it started."""
    from pamsim import simulate

    plant = importlib.import_module("toy_plant")
    controller = importlib.import_module("toy_controller")

    class Hold:
        def sample(self, t):
            return np.full(np.shape(t), 0.03)

        def derivatives(self, t):
            return np.zeros(np.shape(t)), np.zeros(np.shape(t))

    held = simulate(plant.LiftParams(), controller.LiftPDParams(), Hold(), duration=0.5)
    assert np.max(np.abs(held["x"] - 0.03)) < 1e-9
    assert np.max(np.abs(held["command"])) < 1e-6


def test_a_users_module_keys_its_kernels_by_its_source(lift):
    folder, _ = lift
    before = external_sources("toy_plant", "toy_controller")
    assert before.startswith("# external sources: toy_plant=")
    source = folder / "toy_controller.py"
    text = source.read_text(encoding="utf-8")
    try:
        source.write_text(text.replace("kp_per_m: float = 400.0", "kp_per_m: float = 300.0"),
                          encoding="utf-8")
        assert external_sources("toy_plant", "toy_controller") != before
    finally:
        source.write_text(text, encoding="utf-8")
    assert external_sources("pamsim.plants.knee") == ""  # pamsim's own: the folder's key


def test_a_plant_without_its_module_is_refused():
    from pydantic import BaseModel

    from pamsim import PIDParams, SineReference, simulate

    class NotAPlant(BaseModel):
        mass_kg: float = 1.0

    with pytest.raises(TypeError, match="PLANT_MODULE"):
        simulate(NotAPlant(), PIDParams(), SineReference(), duration=0.1)


def test_pamsims_controllers_say_whether_they_fit_a_users_plant(lift):
    """The generic PID drives the lift's one valve; a controller written for the knee is
    refused with both names, before anything is compiled."""
    from pamsim import PIDParams, simulate
    from pamsim.controllers.sliding_mode import SlidingModeParams

    plant = importlib.import_module("toy_plant")
    _, ns = lift
    pid = simulate(plant.LiftParams(), PIDParams(kp_per_rad=400.0, ki_per_rad_s=0.0,
                                                 kd_s_per_rad=20.0), ns["Lift"](), duration=1.0)
    assert np.all(np.isfinite(pid["x"])) and pid.commands.shape[1] == 1
    with pytest.raises(ValueError, match="'sliding-mode' is written for the knee plant"):
        simulate(plant.LiftParams(), SlidingModeParams(), ns["Lift"](), duration=0.1)


def test_a_users_controller_declares_what_it_fits(lift):
    from pamsim.controllers import fit_problem
    from pamsim.plants import knee

    controller = importlib.import_module("toy_controller")
    plant = importlib.import_module("toy_plant")
    assert fit_problem(controller, plant.SPEC) is None
    assert "written for the lift plant" in fit_problem(controller, knee.SPEC)


# --- a controller of your own named in a scenario file (the page's knee_p files) ---


def test_a_scenario_names_a_controller_of_your_own_by_its_import_path(lift, capsys):
    """The page's TOML runs as ``pamsim run`` runs it, the same as simulate with the class;
    the file pamsim writes back names the controller as the user did, and reloads."""
    from pamsim import KneeParams, SineReference, simulate
    from pamsim.cli import main
    from pamsim.scenarios import dump_scenario, load_scenario, parse_scenario

    folder, _ = lift
    knee_p = importlib.import_module("knee_p")
    scenario = load_scenario(folder / "knee_p.toml")
    assert type(scenario.controller) is knee_p.KneePParams
    assert scenario.controller.kp_per_rad == 4.0
    direct = simulate(KneeParams(), knee_p.KneePParams(kp_per_rad=4.0), SineReference(),
                      duration=2.0)
    assert scenario.run().metrics() == direct.metrics()  # one kernel, one answer
    text = dump_scenario(scenario)
    assert 'kind = "knee_p:KneePParams"' in text
    assert parse_scenario(text).controller == scenario.controller
    assert scenario.with_values({"controller.kp_per_rad": 2.0}).controller.kp_per_rad == 2.0
    assert main(["run", str(folder / "knee_p.toml"), "--out", str(folder / "run")]) == 0
    written = (folder / "run" / "metrics.json").read_text(encoding="utf-8")
    assert f"{direct.metrics().nrmse_pct:.6g}"[:5] in written


@pytest.mark.parametrize("kind, table, expected", [
    ("no_such_module:Params", "", "no module named 'no_such_module'.*PYTHONPATH"),
    ("knee_p:NoSuchClass", "", "module 'knee_p' has no 'NoSuchClass'"),
    ("knee_p:KIND", "", "not a parameter set"),
    ("knee_p:KneePParams", "kp_per_rad = 500.0", r"kp_per_rad = 500.0: out of range; allowed "
                                                 r"\[0.0, 100.0\] 1/rad"),
    ("knee_p:KneePParams", "gain = 1.0", "gain: unknown key"),
    ("toy_controller:LiftPDParams", "", "'lift-pd' is written for the lift plant.*'knee'"),
    ("knee_p:KneePParams; import os", "", "is not an import path"),
    ("knee-q", "", "unknown controller kind 'knee-q'.*import path"),
    ("antigravity:Params", "", "standard library"),  # opens a web browser when imported
    ("this:Params", "", "standard library"),
    ("pamsim.cli.__main__:Params", "", "__main__ or private module"),
])
def test_a_controller_of_your_own_that_cannot_run_is_refused_by_check(lift, kind, table,
                                                                       expected, capsys):
    from pamsim.cli import main

    folder, _ = lift
    path = folder / "refused.toml"
    path.write_text(f'[controller]\nkind = "{kind}"\n{table}\n', encoding="utf-8")
    assert main(["check", str(path)]) != 0
    err = capsys.readouterr().err
    assert "refused.toml" in err and re.search(expected, err), err
    assert "Traceback" not in err
    assert not {"antigravity", "this", "pamsim.cli.__main__"} & set(sys.modules)  # not imported


def test_an_installed_package_registers_a_controller_kind(lift, monkeypatch):
    """A distribution on the path whose entry points name the controller in the group
    ``pamsim.controllers``: its name is a kind, and files pamsim writes use that name."""
    import importlib.metadata

    from pamsim.controllers import external
    from pamsim.scenarios import dump_scenario, parse_scenario

    folder, _ = lift
    info = folder / "kneep_pkg-1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: kneep-pkg\nVersion: 1.0\n",
                                   encoding="utf-8")
    (info / "entry_points.txt").write_text(
        "[pamsim.controllers]\nknee-p = knee_p:KneePParams\n", encoding="utf-8")
    importlib.invalidate_caches()
    try:
        assert "knee-p" in external.registered()
        scenario = parse_scenario('[controller]\nkind = "knee-p"\nkp_per_rad = 3.0\n')
        assert type(scenario.controller).__name__ == "KneePParams"
        assert 'kind = "knee-p"' in dump_scenario(scenario)
    finally:
        for child in info.iterdir():
            child.unlink()
        info.rmdir()
        importlib.invalidate_caches()
    assert "knee-p" not in external.registered()


def test_sweep_and_compare_take_a_controller_of_your_own(lift, capsys):
    from pamsim.cli import main

    folder, _ = lift
    (folder / "vs.toml").write_text(
        'name = "vs"\n[controllers]\npid = { kind = "pid" }\n'
        'mine = { kind = "knee_p:KneePParams", kp_per_rad = 3.0 }\n'
        '[references]\nsine = { kind = "sine" }\n'
        '[cases.none]\nsimulation = { duration_s = 1.0 }\n', encoding="utf-8")
    assert main(["compare", str(folder / "vs.toml"), "--out", str(folder / "vs")]) == 0
    rows = (folder / "vs" / "compare.csv").read_text(encoding="utf-8").splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["pid", "mine"]
    (folder / "grid.toml").write_text(
        'kind = "grid"\nscenario = "knee_p.toml"\n[[parameters]]\n'
        'name = "controller.kp_per_rad"\nvalues = [2.0, 3.0]\n', encoding="utf-8")
    assert main(["sweep", str(folder / "grid.toml"), "--out", str(folder / "grid")]) == 0
    results = (folder / "grid" / "results.csv").read_text(encoding="utf-8").splitlines()
    assert len(results) == 3 and results[0].startswith("run,controller.kp_per_rad")


def test_the_page_offers_a_scenarios_own_controller_with_its_fields(lift):
    """A scenario with the page's knee_p controller opens in the page: its kind is offered
    beside pamsim's, its gain is a row, and the run is the scenario's."""
    pytest.importorskip("bokeh")
    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.scenarios import load_scenario

    folder, _ = lift
    scenario = load_scenario(folder / "knee_p.toml")
    doc = Document()
    page = build_document(doc, scenario)
    kind = doc.get_model_by_name("controller_kind")
    assert kind.value == "knee_p:KneePParams"
    assert [value for value, _ in kind.options][-1] == "knee_p:KneePParams"
    gain = doc.get_model_by_name("input:controller.kp_per_rad")
    assert gain.value == 4.0
    page._evaluate()
    assert page.session.current.metrics == scenario.run().metrics()
    gain.value = 2.0
    page._evaluate()
    assert page.session.current.scenario.controller.kp_per_rad == 2.0
    kind.value = "pid"  # and back: what was set for it is kept
    kind.value = "knee_p:KneePParams"
    assert doc.get_model_by_name("input:controller.kp_per_rad").value == 2.0


# --- a plant of your own named in a scenario file (the page's lift.toml) ---


def test_a_plant_scenario_runs_as_simulate_runs_its_plant(lift, capsys):
    """``pamsim check`` and ``pamsim run`` on the page's lift.toml: the run is simulate's
    with the page's classes and a sine in mm, its files hold the coordinate's metrics."""
    import json

    from pamsim import simulate
    from pamsim.cli import main
    from pamsim.scenarios.plant import (
        dump_plant_scenario,
        load_plant_scenario,
        parse_plant_scenario,
    )
    from pamsim.shapes import CoordinateReferences, SineShape

    folder, _ = lift
    assert main(["check", str(folder / "lift.toml")]) == 0
    assert "valid plant scenario 'lift-sine' (plant 'lift'" in capsys.readouterr().out
    scenario = load_plant_scenario(folder / "lift.toml")
    plant, controller = importlib.import_module("toy_plant"), importlib.import_module(
        "toy_controller")
    sine = CoordinateReferences(("x",), (SineShape(low=20.0, high=40.0, period_s=2.0),),
                                (1000.0,))
    direct = simulate(plant.LiftParams(), controller.LiftPDParams(), sine, duration=4.0)
    # the sine by hand: 30 mm + 10 mm sin(pi t), in m
    t = np.linspace(0.0, 4.0, 9)
    np.testing.assert_allclose(sine.sample(t), 0.03 + 0.01 * np.sin(np.pi * t), atol=1e-15)
    assert scenario.run().metrics() == direct.metrics()
    out = folder / "lift-run"
    assert main(["run", str(folder / "lift.toml"), "--out", str(out)]) == 0
    written = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    x = written["coordinates"]["x"]
    assert x["rmse_mm"] == pytest.approx(direct.metrics().rmse, rel=1e-12)
    assert written["plant"] == "lift" and written["unit"] == "mm"
    header = (out / "timeseries.csv").read_text(encoding="utf-8").splitlines()[0]
    assert header == "time_s,x_m,v_m_per_s,p_Pa,command,reference_m,error_m"
    assert (out / "figure.png").stat().st_size > 10_000
    assert parse_plant_scenario(dump_plant_scenario(scenario)) == scenario
    heavier = scenario.with_values({"plant.mass_kg": 6.0, "reference.x.period_s": 1.0})
    assert heavier.plant.mass_kg == 6.0 and heavier.reference["x"].period_s == 1.0
    started = scenario.with_values({"start.x": 25.0})
    assert started.run()["x"][0] == pytest.approx(0.025, abs=1e-15)


@pytest.mark.parametrize("edit, expected", [
    (("[reference.x]", "[reference.y]"),
     r"reference\.y: unknown coordinate; plant 'lift' tracks x \[mm\]"),
    (("[reference.x]", "[reference.y]"), r"reference\.x: required: plant 'lift' tracks x"),
    (('kind = "sine"', 'kind = "spiral"'), r"'kind' must be one of constant, square"),
    (("high = 40.0", "high = 10.0"), r"high \(10\.0\) must exceed low"),
    (("low = 20.0", "low = nan"), r"low = nan: out of range"),
    (('"toy_plant:LiftParams"', '"toy_plant:Nothing"'), "module 'toy_plant' has no 'Nothing'"),
    (('"toy_plant:LiftParams"', '"toy_plant:X"'), "names 0, not a parameter set"),
    (('"toy_plant:LiftParams"', '"toy_controller:LiftPDParams"'),
     "LiftPDParams names no compiled module in the class attribute PLANT_MODULE"),
    (('"toy_plant:LiftParams"', '"antigravity:Lift"'), "plant kind .*standard library"),
    (('"toy_plant:LiftParams"', '"hoist"'), "unknown plant kind 'hoist'.*import path"),
    (("mass_kg = 5.0", "mass = 5.0"), r"plant: mass: unknown key"),
    (('kind = "toy_controller:LiftPDParams"', 'kind = "sliding-mode"'),
     "controller: controller kind 'sliding-mode' is written for the knee plant"),
    (("duration_s = 4.0", "duration_s = 4.0005"), "simulation.duration_s = 4.0005 s must be a "
                                                  "whole number of control periods"),
    (("duration_s = 4.0", "duration_s = 1.0\n[start]\nx = -5.0"),
     r"start: the muscle cannot hold the mass at a lift of -5 mm"),
])
def test_a_plant_scenario_that_cannot_run_is_refused_by_check(lift, edit, expected, capsys):
    from pamsim.cli import main

    folder, _ = lift
    text = (folder / "lift.toml").read_text(encoding="utf-8").replace(*edit)
    path = folder / "refused_plant.toml"
    path.write_text(text, encoding="utf-8")
    for command in (["check", str(path)], ["run", str(path), "--out", str(folder / "no")]):
        assert main(command) != 0
        err = capsys.readouterr().err
        assert "refused_plant.toml" in err and re.search(expected, err), err
        assert "Traceback" not in err
    assert not (folder / "no").exists()
    assert "antigravity" not in sys.modules


def test_an_installed_package_registers_a_plant_kind(lift):
    import importlib.metadata

    from pamsim.plants import external
    from pamsim.scenarios.plant import dump_plant_scenario, parse_plant_scenario

    folder, _ = lift
    info = folder / "lift_pkg-1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lift-pkg\nVersion: 1.0\n",
                                   encoding="utf-8")
    (info / "entry_points.txt").write_text("[pamsim.plants]\nlift = toy_plant:LiftParams\n",
                                           encoding="utf-8")
    importlib.invalidate_caches()
    try:
        text = (folder / "lift.toml").read_text(encoding="utf-8").replace(
            '"toy_plant:LiftParams"', '"lift"')
        scenario = parse_plant_scenario(text)
        assert type(scenario.plant).__name__ == "LiftParams"
        assert 'kind = "lift"' in dump_plant_scenario(scenario)
    finally:
        for child in info.iterdir():
            child.unlink()
        info.rmdir()
        importlib.invalidate_caches()
    assert "lift" not in external.registered()


TWIN_LIFT = '''
"""Two of the page's lifts side by side: two tracked coordinates, two valves."""
import numpy as np
from numba import njit

import toy_plant as one
from pamsim.plants.spec import PlantSpec, Tracked, signals



class LiftParams(one.LiftParams):
    PLANT_MODULE: one.ClassVar[str] = "twin_lift"


N_STATES, N_INPUTS, N_MEASUREMENTS, N_REFERENCE = 6, 2, 6, 6
TRACKED_STATES, TRACKED_SCALES = (0, 3), (1000.0, 1000.0)
SPEC = PlantSpec(
    kind="twin-lift", module=__name__,
    states=signals(("x1", "v1", "p1", "x2", "v2", "p2"), ("m", "m/s", "Pa") * 2),
    commands=signals(("command", "command_2"), ("-", "-")),
    measurements=signals(("x1", "v1", "p1", "x2", "v2", "p2"), ("m", "m/s", "Pa") * 2),
    tracked=(Tracked("x1", 0, "mm", 1000.0, (0, 1, 2)), Tracked("x2", 3, "mm", 1000.0, (3, 4, 5))),
    outputs=(), failures=one.FAILURES, layout=None, description="two lifts")


def pack(params):
    return one.pack(params)


def start_state(params, p, values):
    return np.concatenate([one.start_state(params, p, v) for v in values])


def n_commands(p):
    return 2


def state_scale(p):
    return np.concatenate([one.state_scale(p)] * 2)


def outputs_along(states, commands, p):
    return np.zeros((states.shape[0], 0))


@njit(cache=True)
def inputs_of(applied):
    return (applied[0], applied[1])


@njit(cache=True)
def rhs_into(t, x, u, p, dx):
    one.rhs_into(t, x[:3], (u[0],), p, dx[:3])
    one.rhs_into(t, x[3:], (u[1],), p, dx[3:])


@njit(cache=True)
def measure_into(x, p, y):
    y[:] = x


@njit(cache=True)
def constrain(x, p):
    pass


@njit(cache=True)
def check_state(x, p, margin):
    code = one.check_state(x[:3], p, margin)
    return code if code else one.check_state(x[3:], p, margin)


'''


TWIN_PD = '''
"""PD on each of the twin lift's coordinates."""
from typing import ClassVar

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict

KIND = "twin-pd"
PLANTS, COMMANDS_WRITTEN = ("twin-lift",), 2


class TwinPDParams(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    CONTROLLER_MODULE: ClassVar[str] = "twin_pd"
    kind: str = KIND
    kp_per_m: float = 400.0
    kd_s_per_m: float = 20.0
    sample_period: float = 1e-3

    @property
    def sample_rate_hz(self):
        return 1.0 / self.sample_period


def initial_state(params, reference, measurement, plant):
    return np.zeros(1)


def pack(params, plant):
    return np.array([params.kp_per_m, params.kd_s_per_m])


@njit(cache=True)
def update(t, reference, measurement, state, gains, model, command):
    for c in range(2):
        u = (gains[0] * (reference[3 * c] - measurement[3 * c])
             + gains[1] * (reference[3 * c + 1] - measurement[3 * c + 1]))
        command[c] = min(max(u, -1.0), 1.0)
'''


def test_a_plant_that_tracks_two_coordinates_is_scored_per_coordinate(lift):
    """Two independent lifts in one plant, each on its own reference: each coordinate's
    metrics are those of one lift run alone on that reference, the aggregate is their mean
    NRMSE (and the RMS of the RMSEs), and the batch engine's aggregate is the same."""
    from pamsim import simulate
    from pamsim.run.batch import simulate_batch
    from pamsim.scenarios.plant import parse_plant_scenario

    folder, _ = lift
    (folder / "twin_lift.py").write_text(TWIN_LIFT, encoding="utf-8")
    (folder / "twin_pd.py").write_text(TWIN_PD, encoding="utf-8")
    scenario = parse_plant_scenario(
        '[plant]\nkind = "twin_lift:LiftParams"\n'
        '[controller]\nkind = "twin_pd:TwinPDParams"\n'
        '[reference.x1]\nkind = "sine"\nlow = 20.0\nhigh = 40.0\nperiod_s = 2.0\n'
        '[reference.x2]\nkind = "triangle"\nlow = 15.0\nhigh = 30.0\nperiod_s = 1.0\n'
        '[simulation]\nduration_s = 2.0\n')
    assert [name for name in scenario.references().names] == ["x1", "x2"]
    result = scenario.run()
    assert result.commands.shape[1] == 2
    assert {"reference_x1", "error_x1", "reference_x2", "error_x2"} <= set(result.names)
    metrics = result.metrics()
    controller = importlib.import_module("toy_controller")
    plant = importlib.import_module("toy_plant")
    from pamsim.shapes import CoordinateReferences

    for name in ("x1", "x2"):
        alone = simulate(plant.LiftParams(), controller.LiftPDParams(),
                         CoordinateReferences(("x",), (scenario.reference[name],), (1000.0,)),
                         duration=2.0).metrics()
        got = metrics.coordinates[name]
        assert got.unit == "mm"
        np.testing.assert_allclose([got.rmse, got.max_abs_error, got.nrmse_pct],
                                   [alone.rmse, alone.max_abs_error, alone.nrmse_pct],
                                   rtol=1e-9)
    per = list(metrics.coordinates.values())
    assert metrics.nrmse_pct == pytest.approx(0.5 * (per[0].nrmse_pct + per[1].nrmse_pct))
    assert metrics.rmse == pytest.approx(np.sqrt(0.5 * (per[0].rmse ** 2 + per[1].rmse ** 2)))
    assert metrics.max_abs_error == max(per[0].max_abs_error, per[1].max_abs_error)
    batch = simulate_batch([scenario.plant] * 2, scenario.controller, scenario.references(),
                           duration=2.0)
    np.testing.assert_allclose(batch.metrics[0], [metrics.rmse, metrics.max_abs_error,
                                                  metrics.nrmse_pct], rtol=1e-9)


def test_the_shapes_by_hand():
    """Each shape's value, rate and acceleration at hand-picked instants, in its unit."""
    from pamsim.shapes import ConstantShape, CoordinateReferences, SquareShape, TriangleShape

    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    value, rate, acc = ConstantShape(value=7.0).values(t)
    assert value.tolist() == [7.0] * 5 and not rate.any() and not acc.any()
    value, rate, _ = SquareShape(low=-2.0, high=3.0, period_s=1.0).values(t)
    assert value.tolist() == [3.0, 3.0, -2.0, -2.0, 3.0] and not rate.any()
    value, rate, _ = TriangleShape(low=10.0, high=20.0, period_s=1.0).values(t)
    np.testing.assert_allclose(value, [10.0, 15.0, 20.0, 15.0, 10.0], atol=1e-12)
    assert rate.tolist() == [20.0, 20.0, -20.0, -20.0, 20.0]  # 2 x 10 / 1 s
    rows = CoordinateReferences(("a", "b"), (ConstantShape(value=7.0),
                                             TriangleShape(low=10.0, high=20.0, period_s=1.0)),
                                (1000.0, 180.0 / np.pi)).rows(t)
    assert rows.shape == (5, 6)
    np.testing.assert_allclose(rows[:, 0], 0.007, rtol=1e-15)           # mm -> m
    np.testing.assert_allclose(rows[1, 3], np.radians(15.0), rtol=1e-15)  # deg -> rad
    np.testing.assert_allclose(rows[0, 4], np.radians(20.0), rtol=1e-15)


def test_a_sweep_runs_a_plant_scenario(lift):
    """A grid over the lift's mass and its reference's period: each row is the run of the
    scenario with those values, its metrics in the coordinate's unit; a Monte Carlo sweep
    perturbs every number of the user's parameter set."""
    import csv

    from pamsim.cli import main
    from pamsim.scenarios.plant import load_plant_scenario

    folder, _ = lift
    (folder / "lift_grid.toml").write_text(
        'kind = "grid"\nscenario = "lift.toml"\n[[parameters]]\nname = "plant.mass_kg"\n'
        'values = [4.0, 6.0]\n[[parameters]]\nname = "reference.x.period_s"\n'
        'values = [1.0, 2.0]\n', encoding="utf-8")
    assert main(["sweep", str(folder / "lift_grid.toml"), "--out", str(folder / "lift-grid")]) == 0
    with open(folder / "lift-grid" / "results.csv", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0])[:6] == ["run", "plant.mass_kg", "reference.x.period_s", "rmse_mm",
                                 "max_abs_error_mm", "nrmse_pct"]
    base = load_plant_scenario(folder / "lift.toml")
    for row in rows:
        alone = base.with_values({"plant.mass_kg": float(row["plant.mass_kg"]),
                                  "reference.x.period_s": float(row["reference.x.period_s"])})
        metrics = alone.run().metrics()
        assert float(row["rmse_mm"]) == pytest.approx(metrics.rmse, rel=1e-9)
        assert float(row["nrmse_pct"]) == pytest.approx(metrics.nrmse_pct, rel=1e-9)
        assert row["air_use_NL"] == "" and row["failed"] == "False"
    (folder / "lift_mc.toml").write_text(
        'kind = "monte-carlo"\nscenario = "lift.toml"\nsamples = 4\nseed = 1\n'
        '[monte_carlo]\nall_plant_parameters = true\nrelative = 0.05\n', encoding="utf-8")
    assert main(["sweep", str(folder / "lift_mc.toml"), "--out", str(folder / "lift-mc")]) == 0
    header = (folder / "lift-mc" / "results.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "plant.mass_kg" in header and "plant.valve_area_m2" in header
    (folder / "lift_bad.toml").write_text(
        'kind = "grid"\nscenario = "lift.toml"\n[[parameters]]\nname = "reference.y.low"\n'
        'values = [1.0]\n', encoding="utf-8")
    assert main(["check", str(folder / "lift_bad.toml")]) != 0


def test_the_page_takes_a_plant_of_your_own(lift):
    """``pamsim app`` on the page's lift.toml: the plant page, its fields the parameter set's
    top-level numbers, no stick figure (the toy plant draws none), the run the scenario's."""
    pytest.importorskip("bokeh")
    from bokeh.core.validation.check import check_integrity
    from bokeh.document import Document

    from pamsim.app.page import build_document
    from pamsim.app.plant_page import PlantPage
    from pamsim.scenarios.plant import load_plant_scenario

    folder, _ = lift
    scenario = load_plant_scenario(folder / "lift.toml")
    doc = Document()
    page = build_document(doc, scenario)
    assert isinstance(page, PlantPage) and page.frames is None
    issues = check_integrity(doc.models)
    assert issues.error == [] and issues.warning == []
    fields = {name for name, info in type(scenario.plant).model_fields.items()
              if info.annotation in (float, int)}
    assert set(page.session.plant_paths) == {f"plant.{name}" for name in fields}
    assert page.session.current.metrics == scenario.run().metrics()
    assert [ylabel for ylabel, _ in page.panels][:2] == ["x [mm]", "error [mm]"]
