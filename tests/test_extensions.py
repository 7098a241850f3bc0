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
    blocks = re.findall(r"```python\n# file: (\S+)\n(.*?)```", PAGE.read_text(encoding="utf-8"),
                        re.DOTALL)
    return {name: code for name, code in blocks}


@pytest.fixture(scope="module")
def lift(tmp_path_factory):
    """The page's modules written into a folder on sys.path, and its script run there."""
    folder = tmp_path_factory.mktemp("extension")
    files = page_files()
    assert set(files) == {"toy_plant.py", "toy_controller.py", "run_lift.py"}
    for name, code in files.items():
        (folder / name).write_text(code, encoding="utf-8")
    sys.path.insert(0, str(folder))
    try:
        namespace = {"__name__": "run_lift"}
        exec(compile(files["run_lift.py"], str(folder / "run_lift.py"), "exec"), namespace)
        yield folder, namespace
    finally:
        sys.path.remove(str(folder))
        for name in ("toy_plant", "toy_controller"):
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
