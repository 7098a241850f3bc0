"""A Python callable as the controller (``kind = "python"``), through the environments' loop.

The Python loop is checked against the compiled one: pamsim's PID as a policy gives the run
of ``kind = "pid"`` (every state, 1e-9 relative), with disturbances too; a user's
proportional policy with an option gives the compiled PID's run at the same gain. Bad
policies (what they return, what they raise, what cannot be imported) get one clear line.
"""
from __future__ import annotations

import json
import sys
import textwrap

import numpy as np
import pytest

from pamsim import KneeParams, PIDParams, SineReference, SquareReference, simulate
from pamsim.cli import EXIT_INPUT, main
from pamsim.controllers.python_policy import PythonPolicyParams
from pamsim.disturbances import Disturbances, PayloadChange, SensorModel, ValveDelay
from pamsim.run.batch import simulate_batch
from pamsim.scenarios import Scenario, dump_scenario, parse_scenario

POLICY_MODULE = '''
import math

import numpy as np


class Proportional:
    """u = gain (r - y), clipped by the loop."""

    def __init__(self, gain=1.0):
        self.gain = gain
        self.calls = 0

    def __call__(self, t, reference, measurement):
        self.calls += 1
        return self.gain * (reference[0] - measurement[0])


def zero(t, reference, measurement):
    return 0.0


def nan_at_half_a_second(t, reference, measurement):
    return math.nan if t >= 0.5 else 0.0


def two(t, reference, measurement):
    return np.zeros(2)


def raises(t, reference, measurement):
    raise RuntimeError("the network is not loaded")


def leg_zeros(t, reference, measurement):
    return np.zeros(4)
'''


@pytest.fixture()
def policies(tmp_path, monkeypatch):
    """A module of policies of a user's own, importable as ``user_policies``."""
    (tmp_path / "user_policies.py").write_text(POLICY_MODULE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("user_policies", None)
    yield "user_policies"
    sys.modules.pop("user_policies", None)


def assert_same_run(a, b):
    scale = np.maximum(np.abs(a.states), 1.0)  # pressures in Pa, angles in rad
    np.testing.assert_allclose(a.states / scale, b.states / scale, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(a.command, b.command, rtol=0.0, atol=1e-9)


def test_the_pid_as_a_policy_is_the_compiled_pid():
    plant, reference = KneeParams(), SineReference()
    compiled = simulate(plant, PIDParams(), reference, duration=3.0)
    python = simulate(plant, PythonPolicyParams(), reference, duration=3.0)
    assert_same_run(compiled, python)
    assert python.metrics().nrmse_pct == pytest.approx(compiled.metrics().nrmse_pct, rel=1e-9)
    assert python.stats["realtime_factor"] > 0.0
    assert 0.0 < python.stats["policy_time_s"] < python.stats["wall_time_s"]
    # its options are the PID's fields
    gains = {"kp_per_rad": 5.0, "kd_s_per_rad": 0.05}
    compiled = simulate(plant, PIDParams(**gains), SquareReference(), duration=3.0)
    python = simulate(plant, PythonPolicyParams(options=gains), SquareReference(), duration=3.0)
    assert_same_run(compiled, python)


def test_a_policy_sees_the_disturbances_as_a_compiled_controller_does(policies):
    disturbances = Disturbances(payload=PayloadChange(mass_kg=1.0, at_s=1.0),
                                sensors=SensorModel(angle_resolution_deg=0.01),
                                valve=ValveDelay(delay_s=0.003))
    kwargs = dict(duration=2.0, disturbances=disturbances)
    compiled = simulate(KneeParams(), PIDParams(), SineReference(), **kwargs)
    python = simulate(KneeParams(), PythonPolicyParams(), SineReference(), **kwargs)
    assert_same_run(compiled, python)
    # sensor noise, on a policy without memory (the compiled PID's state starts from the
    # noise-free first measurement, which no policy is given)
    noisy = Disturbances(sensors=SensorModel(angle_noise_deg=0.05, rate_noise_deg_s=1.0,
                                             pressure_noise_bar=0.01, seed=3),
                         valve=ValveDelay(delay_s=0.002))
    proportional = PIDParams(kp_per_rad=4.0, ki_per_rad_s=0.0, kd_s_per_rad=0.0)
    policy = PythonPolicyParams(policy=f"{policies}:Proportional", options={"gain": 4.0})
    compiled = simulate(KneeParams(), proportional, SineReference(), duration=2.0,
                        disturbances=noisy)
    python = simulate(KneeParams(), policy, SineReference(), duration=2.0, disturbances=noisy)
    assert_same_run(compiled, python)


def test_a_policy_of_your_own_with_options(policies):
    params = PythonPolicyParams(policy=f"{policies}:Proportional", options={"gain": 4.0})
    python = simulate(KneeParams(), params, SineReference(), duration=2.0)
    compiled = simulate(KneeParams(), PIDParams(kp_per_rad=4.0, ki_per_rad_s=0.0,
                                                kd_s_per_rad=0.0), SineReference(), duration=2.0)
    assert_same_run(compiled, python)
    # a scenario file names it, and pamsim writes it back as it was named
    scenario = Scenario(controller=params)
    text = dump_scenario(scenario)
    assert f'policy = "{policies}:Proportional"' in text
    assert parse_scenario(text).controller == params


def test_a_policys_runs_in_a_batch_are_its_single_runs(policies):
    params = [PythonPolicyParams(policy=f"{policies}:Proportional", options={"gain": g})
              for g in (2.0, 6.0)]
    batch = simulate_batch(KneeParams(), params, SineReference(), duration=1.0,
                           trajectories=True)
    for j, p in enumerate(params):
        single = simulate(KneeParams(), p, SineReference(), duration=1.0)
        m = single.metrics()
        np.testing.assert_array_equal(batch.metrics[j], [m.rmse_deg, m.mae_deg, m.nrmse_pct])
        np.testing.assert_array_equal(batch.trajectories[j], single.states)
    assert np.all(batch.run_seconds > 0.0)


@pytest.mark.parametrize("name, message", [
    ("nan_at_half_a_second", "at t = 0.5 s the policy returned a non-finite command [nan]"),
    ("two", "the policy returned 2 command(s); the plant takes 1"),
    ("raises", "the policy raised at t = 0 s: RuntimeError: the network is not loaded"),
])
def test_a_bad_policy_gets_one_line_naming_the_instant(policies, name, message):
    params = PythonPolicyParams(policy=f"{policies}:{name}")
    with pytest.raises(ValueError) as error:
        simulate(KneeParams(), params, SineReference(), duration=1.0)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_policy_that_is_not_there_is_refused_by_check(policies, tmp_path, capsys):
    for policy, expected in ((f"{policies}:missing", "has no 'missing'"),
                             ("no_such_package.policies:Policy", "no module named"),
                             ("os:system", "standard library"),
                             (f"{policies}", "names no object")):
        path = tmp_path / "policy.toml"
        path.write_text(f'[controller]\nkind = "python"\npolicy = "{policy}"\n', encoding="utf-8")
        capsys.readouterr()
        assert main(["check", str(path)]) == EXIT_INPUT
        err = capsys.readouterr().err
        assert "controller.policy" in err and expected in err and "Traceback" not in err, err
    with pytest.raises(ValueError, match="takes no options"):
        simulate(KneeParams(), PythonPolicyParams(policy=f"{policies}:zero", options={"a": 1}),
                 SineReference(), duration=0.1)


def test_pamsim_run_and_compare_take_a_policy(policies, tmp_path, capsys):
    scenario = tmp_path / "policy.toml"
    scenario.write_text(textwrap.dedent(f"""
        [controller]
        kind = "python"
        policy = "{policies}:Proportional"
        [controller.options]
        gain = 4.0
        [simulation]
        duration_s = 2.0
        """), encoding="utf-8")
    assert main(["run", str(scenario), "--out", str(tmp_path / "run")]) == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["nrmse_pct"] > 0.0
    comparison = tmp_path / "compare.toml"
    comparison.write_text(textwrap.dedent(f"""
        scenario = "policy.toml"
        [controllers.pid]
        kind = "pid"
        kp_per_rad = 4.0
        ki_per_rad_s = 0.0
        kd_s_per_rad = 0.0
        [controllers.policy]
        kind = "python"
        policy = "{policies}:Proportional"
        options = {{ gain = 4.0 }}
        [references.sine]
        kind = "sine"
        """), encoding="utf-8")
    capsys.readouterr()
    assert main(["compare", str(comparison), "--out", str(tmp_path / "cmp"), "--quiet"]) == 0, \
        capsys.readouterr().err
    lines = (tmp_path / "cmp" / "compare.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = {line.split(",")[0]: dict(zip(header, line.split(","))) for line in lines[1:]}
    assert float(rows["policy"]["nrmse_pct"]) == pytest.approx(float(rows["pid"]["nrmse_pct"]),
                                                               rel=1e-6)
    for row in rows.values():  # seconds simulated per second of one thread
        assert float(row["realtime_factor"]) > 0.0


def test_a_policy_drives_the_leg(policies):
    from pathlib import Path

    from pamsim.scenarios.plant import load_plant_scenario

    scenario = load_plant_scenario(Path(__file__).parents[1] / "examples" / "leg_gait.toml")
    zeros = scenario.with_values({"controller": {"kind": "python",
                                                 "policy": f"{policies}:leg_zeros"}})
    result = zeros.run(duration=0.2)
    assert result.commands.shape[1] == 8 and np.all(result.commands == 0.0)
    assert np.all(np.isfinite(result.states))
    wrong = scenario.with_values({"controller": {"kind": "python", "policy": f"{policies}:two"}})
    with pytest.raises(ValueError, match="returned 2 command"):
        wrong.run(duration=0.2)
