"""The FMI 2.0 co-simulation FMU: a valid model description, FMPy runs it as pamsim's open loop."""
import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from pamsim.app.air import air_use  # noqa: E402
from pamsim.cli import main  # noqa: E402
from pamsim.interop.fmu import export_fmu  # noqa: E402
from pamsim.params import BAR  # noqa: E402
from pamsim.plants import knee  # noqa: E402
from pamsim.run.open_loop import simulate_open_loop  # noqa: E402
from pamsim.run.simulation import equilibrium_state  # noqa: E402
from pamsim.scenarios import parse_scenario  # noqa: E402

SCENARIO = parse_scenario("""
name = "fmu-test"
[plant.valve]
bandwidth_hz = 60.0
[start]
angle_deg = 5.0
""")


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return str(export_fmu(SCENARIO, tmp_path_factory.mktemp("fmu") / "knee.fmu"))


def test_the_model_description_is_valid_with_units(fmu):
    assert validate_fmu(fmu) == []
    description = fmpy.read_model_description(fmu, validate=True)
    assert description.fmiVersion == "2.0" and description.coSimulation is not None
    variables = {v.name: v for v in description.modelVariables}
    assert [n for n, v in variables.items() if v.causality == "input"] == [
        "command", "external_torque_Nm"]
    assert {n for n, v in variables.items() if v.causality == "output"} == {
        "angle_deg", "rate_deg_s", "p_flexor_bar_abs", "p_extensor_bar_abs", "force_flexor_N",
        "force_extensor_N", "air_used_NL"}
    radius = variables["plant.muscle.radius_mm"]
    assert (radius.causality, radius.variability, radius.unit) == ("parameter", "fixed", "mm")
    assert float(radius.start) == 10.0 and float(radius.max) == 100.0
    assert float(variables["plant.valve.bandwidth_hz"].start) == 60.0
    assert float(variables["start.angle_deg"].start) == 5.0
    assert "plant.joint.inertia_kgm2" not in variables  # empty: stays derived
    units = {u.name: u for u in description.unitDefinitions}
    assert units["bar"].baseUnit.factor == BAR and units["bar"].baseUnit.kg == 1
    assert units["deg"].baseUnit.factor == pytest.approx(math.pi / 180, rel=1e-15)
    assert variables["p_flexor_bar_abs"].unit == "bar"


def test_fmpy_driven_by_a_command_table_is_pamsims_open_loop(fmu):
    """A recorded command and a constant torque input, with two parameters changed."""
    h, n, torque = 0.005, 120, 1.5
    times = np.arange(n + 1) * h
    commands = np.repeat(np.random.default_rng(0).uniform(-0.8, 0.8, 13), 10)[: n + 1]
    signals = np.array(list(zip(times, commands, np.full(n + 1, torque))),
                       dtype=[("time", float), ("command", float), ("external_torque_Nm", float)])
    result = fmpy.simulate_fmu(
        fmu, stop_time=n * h, step_size=h, output_interval=h, input=signals,
        start_values={"plant.valve.max_area_mm2": 30.0, "start.angle_deg": -10.0},
        output=["angle_deg", "p_flexor_bar_abs", "force_flexor_N", "air_used_NL"])
    plant = SCENARIO.plant.model_copy(update={"valve": SCENARIO.plant.valve.model_copy(
        update={"max_area_mm2": 30.0})})
    x0 = equilibrium_state(plant, math.radians(-10.0), 3.0 * BAR)  # at rest without the input
    loaded = plant.model_copy(update={"joint": plant.joint.model_copy(
        update={"external_torque_Nm": torque})})
    expected = simulate_open_loop(loaded, times, commands, initial_state=x0)
    np.testing.assert_array_equal(result["time"], times)
    np.testing.assert_allclose(result["angle_deg"], np.degrees(expected["theta"]), rtol=0,
                               atol=1e-6)
    np.testing.assert_allclose(result["p_flexor_bar_abs"], expected["p_flexor"] / BAR, rtol=1e-12)
    np.testing.assert_allclose(result["force_flexor_N"], expected["force_flexor"], rtol=1e-9)
    assert np.ptp(result["angle_deg"]) > 10.0
    air = result["air_used_NL"]  # counted step by step as pamsim app counts a whole run
    assert air[0] == 0.0 and air[-1] > 0.1
    assert air[-1] == pytest.approx(air_use(expected).total_normal_litres, rel=1e-9)


def test_a_bad_parameter_is_an_fmi_error_with_a_message(fmu):
    messages = []

    def logger(environment, instance, status, category, message):
        messages.append((status, message.decode()))

    for values, text in (({"plant.muscle.radius_mm": -5.0}, "plant.muscle.radius_mm = -5.0: "
                                                             "out of range; allowed [0.5, 100.0] mm"),
                         ({"start.angle_deg": 80.0}, "cannot start at rest at 80 deg")):
        messages.clear()
        with pytest.raises(FMICallException) as error:
            fmpy.simulate_fmu(fmu, stop_time=0.01, step_size=0.005, start_values=values,
                              logger=logger, debug_logging=True)
        assert error.value.function == "fmi2ExitInitializationMode"
        assert error.value.status >= 3  # fmi2Error or fmi2Fatal: pythonfmu reports fatal
        assert any(status >= 3 and text in message for status, message in messages), messages


def test_a_model_failure_ends_the_step_with_discard(tmp_path):
    failing = parse_scenario("[plant.joint]\nexternal_torque_Nm = 15.0\n[start]\nangle_deg = 30.0\n")
    path = str(export_fmu(failing, tmp_path / "failing.fmu"))
    messages = []
    signals = np.array([(0.0, 1.0)], dtype=[("time", float), ("command", float)])
    result = fmpy.simulate_fmu(path, stop_time=1.0, step_size=0.01, input=signals,
                               debug_logging=True,
                               logger=lambda *args: messages.append(args[4].decode()))
    assert 0.05 < result["time"][-1] < 0.2  # stopped at the last good step
    assert any("the model failed: a muscle was stretched" in m for m in messages)
    assert knee.FAILURES[3].startswith("a muscle was stretched")


def test_the_export_fmu_command(tmp_path, capsys):
    out = tmp_path / "knee.fmu"
    assert main(["export-fmu", "examples/knee_sine.toml", "--out", str(out)]) == 0
    assert out.is_file() and validate_fmu(str(out)) == []
    assert "needs a Python with pamsim installed" in capsys.readouterr().out
    assert main(["export-fmu", "examples/knee_sine.toml", "--out", str(tmp_path / "k.zip")]) == 2
    assert "--out must name a .fmu file" in capsys.readouterr().err


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_the_fmu_file_has_the_mode_of_every_output_under_the_umask(tmp_path, capsys, umask,
                                                                   mode):
    """0666 less the umask, as pamsim.io.atomic_write gives every other output (not the
    0600 of a temporary file); a second export replaces the file, with no leftovers."""
    out = tmp_path / "sub" / "knee.fmu"
    previous = os.umask(umask)
    try:
        assert main(["export-fmu", "examples/knee_sine.toml", "--out", str(out)]) == 0
        assert out.stat().st_mode & 0o777 == mode
        first = out.stat().st_mtime_ns
        assert main(["export-fmu", "examples/knee_sine.toml", "--out", str(out)]) == 0
    finally:
        os.umask(previous)
    assert out.stat().st_mode & 0o777 == mode and out.stat().st_mtime_ns >= first
    assert sorted(p.name for p in out.parent.iterdir()) == ["knee.fmu"]
    assert validate_fmu(str(out)) == []
    capsys.readouterr()
    assert main(["export-fmu", "examples/knee_sine.toml", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is a folder; name the .fmu file to write" in err and "Traceback" not in err


def test_a_host_that_is_not_python_runs_the_fmu(fmu, tmp_path):
    """A C program loads the FMU as Simulink or OpenModelica would, with the README's setup."""
    import shutil
    import subprocess
    import sysconfig
    import xml.etree.ElementTree as ET
    import zipfile

    import pamsim

    library = Path(sysconfig.get_config_var("LIBDIR") or "") / (
        sysconfig.get_config_var("LDLIBRARY") or "")
    if (not sys.platform.startswith("linux") or shutil.which("gcc") is None
            or not sysconfig.get_config_var("Py_ENABLE_SHARED")):
        pytest.skip("needs Linux, gcc and a Python built with its shared library")
    host = tmp_path / "host"
    subprocess.run(["gcc", "-o", str(host), str(Path(__file__).parent / "data" / "fmi_host.c"),
                    "-ldl"], check=True)
    unzipped = tmp_path / "fmu"
    zipfile.ZipFile(fmu).extractall(unzipped)
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    refs = {v.get("name"): v.get("valueReference") for v in root.iter("ScalarVariable")}
    env = {**os.environ, "LD_PRELOAD": str(library), "PYTHONPATH": os.pathsep.join(
        [sysconfig.get_paths()["purelib"], str(Path(pamsim.__file__).parents[1])])}
    done = subprocess.run([str(host), str(unzipped / "binaries" / "linux64" / "PamsimKnee.so"),
                           root.get("guid"), (unzipped / "resources").as_uri(),
                           refs["command"], refs["angle_deg"]], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    angle = float(done.stdout.split("angle after 1 s:")[1].split()[0])
    times = np.arange(101) * 0.01
    expected = simulate_open_loop(SCENARIO.plant, times, np.full(101, 0.5),
                                  start_angle=math.radians(5.0))
    assert angle == pytest.approx(math.degrees(expected["theta"][-1]), abs=1e-6)
