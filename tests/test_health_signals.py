"""One definition of oscillation, the same verdict from ``run``, ``analyse`` and ``compare``.

:func:`pamsim.checks.diagnostics.oscillation` is checked on signals built by hand (a ripple of
known amplitude and frequency on a reference, a reference that asks for that frequency
itself, the harmonics of tracking, a ripple that does not settle in a hold), then on
closed loops: a PID with kp = 73 /rad that saturates the valve is flagged by every
command, a soft PID (kp = 2 /rad, kd = 0.05 s/rad: damping ratio 0.24 in motion) by none,
and the default scenario gets one verdict from ``run`` and ``analyse``: its loop,
linearised in motion, is unstable, and its run settles into a small limit cycle.
"""
from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest

from pamsim.checks.diagnostics import (
    HOLD_MIN_S,
    RIPPLE_FACTOR,
    RIPPLE_FLOOR_DEG,
    loop_health,
    oscillation,
)
from pamsim.cli import main
from pamsim.scenarios import Scenario, dump_scenario
from pamsim.studies.compare import Run, run_compare

RATE = 1000.0
T = np.arange(int(8.0 * RATE) + 1) / RATE
SINE = np.radians(30.0 * np.sin(2 * np.pi * 0.5 * T))


def _verdict(reference_deg, angle_deg, command=None):
    command = np.zeros(T.size) if command is None else command
    return oscillation(T, np.radians(reference_deg), np.radians(angle_deg), command)


# --------------------------------------------------------------------------- by hand


def test_a_ripple_of_known_amplitude_and_frequency_is_measured():
    ripple = 0.3 * np.sin(2 * np.pi * 11.0 * T)
    command = 0.05 * np.sin(2 * np.pi * 11.0 * T)
    v = _verdict(np.degrees(SINE), np.degrees(SINE) + ripple, command)
    assert v.oscillating and v.judged and v.measured_in == "motion"
    assert v.frequency_hz == pytest.approx(11.0, abs=0.25)  # 0.25 Hz bins over the 4 s half
    assert v.ripple_deg == pytest.approx(0.3, rel=0.03)
    assert v.command_ripple == pytest.approx(0.05, rel=0.03) 
    assert v.sustained_share > 0.95  # all of the half but the filter's ends
    assert v.reference_deg < 0.01 and v.window_s == (4.0, 8.0)  # the sine leaks a little


def test_a_ripple_under_the_floor_is_named_but_not_an_oscillation():
    small = 0.5 * RIPPLE_FLOOR_DEG
    v = _verdict(np.degrees(SINE), np.degrees(SINE) + small * np.sin(2 * np.pi * 11.0 * T))
    assert not v.oscillating and v.ripple_deg == pytest.approx(small, rel=0.03)
    assert "under 0.1 deg" in v.describe()


def test_a_ripple_in_bursts_is_a_transient_not_an_oscillation():
    """The same ripple, present a quarter of each second (as friction rings after each
    reversal of a gait), is not sustained; present three quarters of it, it is."""
    phase = np.mod(T, 1.0)
    ripple = 0.6 * np.sin(2 * np.pi * 11.0 * T)
    bursts = _verdict(np.degrees(SINE), np.degrees(SINE) + np.where(phase < 0.25, ripple, 0.0))
    assert not bursts.oscillating and bursts.ripple_deg > RIPPLE_FLOOR_DEG
    assert 0.1 < bursts.sustained_share < 0.45 and "comes in bursts" in bursts.describe()
    mostly = _verdict(np.degrees(SINE), np.degrees(SINE) + np.where(phase < 0.75, ripple, 0.0))
    assert mostly.oscillating and mostly.sustained_share > 0.55


def test_what_the_reference_asks_for_is_no_oscillation():
    """A reference with an 11 Hz part, followed: the angle holds only what is asked."""
    reference = np.degrees(SINE) + 1.0 * np.sin(2 * np.pi * 11.0 * T)
    assert not _verdict(reference, reference).oscillating
    # followed with a resonance gain below the factor: still asked for
    below = np.degrees(SINE) + 0.9 * RIPPLE_FACTOR * np.sin(2 * np.pi * 11.0 * T)
    assert not _verdict(reference, below).oscillating
    above = np.degrees(SINE) + 1.1 * RIPPLE_FACTOR * np.sin(2 * np.pi * 11.0 * T)
    assert _verdict(reference, above).oscillating


def test_the_harmonics_of_tracking_are_no_oscillation():
    """Friction adds odd harmonics of the reference that fall with frequency: no peak."""
    harmonics = sum(0.6 / k * np.sin(2 * np.pi * 0.5 * k * T) for k in range(3, 40, 2))
    v = _verdict(np.degrees(SINE), np.degrees(SINE) + harmonics)
    assert not v.oscillating
    assert harmonics.std() * math.sqrt(2) > RIPPLE_FLOOR_DEG  # well above the floor


def test_in_a_hold_a_ripple_that_does_not_settle_is_an_oscillation():
    square = np.where(np.floor(T / 2.0) % 2 == 0, 20.0, -20.0)
    assert HOLD_MIN_S <= 2.0
    step_times = np.floor(T / 2.0) * 2.0
    ringing = 5.0 * np.exp(-(T - step_times) / 0.05) * np.sin(2 * np.pi * 8.0 * (T - step_times))
    settled = _verdict(square, square + ringing)  # rings after each step, then still
    assert not settled.oscillating and settled.measured_in == "holds"
    ripple = 0.3 * np.sin(2 * np.pi * 10.0 * T)
    kept = _verdict(square, square + ringing + ripple)
    assert kept.oscillating and kept.measured_in == "holds"
    assert kept.ripple_deg == pytest.approx(0.3, rel=0.05)
    assert kept.frequency_hz == pytest.approx(10.0, rel=0.1)  # from zero crossings


def test_a_run_too_short_is_not_judged():
    t = np.arange(401) / RATE  # 0.4 s: a 0.2 s second half
    v = oscillation(t, np.zeros(t.size), 0.01 * np.sin(2 * np.pi * 11 * t), np.zeros(t.size))
    assert not v.judged and not v.oscillating and "not judged" in v.describe()


# --------------------------------------------------------------------------- closed loops


HOT = {"kind": "pid", "kp_per_rad": 73.0}
SOFT = {"kind": "pid", "kp_per_rad": 2.0, "kd_s_per_rad": 0.05}


def _scenario(controller, duration=3.0):
    return Scenario(controller=controller, reference={"kind": "sine"},
                    simulation={"duration_s": duration})


def _cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def commands(tmp_path_factory):
    """``run`` and ``analyse`` on the hot, the soft and the default scenario, and
    ``compare`` on the hot and the soft one."""
    pytest.importorskip("control")
    folder = tmp_path_factory.mktemp("health")
    scenarios = {"hot": _scenario(HOT), "soft": _scenario(SOFT), "default": Scenario()}
    out = {}
    for name, scenario in scenarios.items():
        path = folder / f"{name}.toml"
        path.write_text(dump_scenario(scenario), encoding="utf-8")
        code, _, run_err = _cli(["run", path, "--out", folder / f"run-{name}"])
        assert code == 0, run_err
        code, analyse_out, err = _cli(["analyse", path, "--out", folder / f"analyse-{name}"])
        assert code == 0, err
        out[name] = {
            "metrics": json.loads((folder / f"run-{name}" / "metrics.json").read_text()),
            "analysis": json.loads((folder / f"analyse-{name}" / "analysis.json").read_text()),
            "run_err": run_err, "analyse_out": analyse_out, "scenario": scenario}
    rows = run_compare([Run(name, "sine", "none", scenarios[name]) for name in ("hot", "soft")],
                       progress=False)
    for name, row in zip(("hot", "soft"), rows):
        out[name]["compare"] = row
    return out


def test_a_saturating_limit_cycle_is_flagged_by_run_analyse_and_compare(commands):
    hot = commands["hot"]
    assert hot["metrics"]["oscillating"] is True
    assert hot["metrics"]["saturation_share"] > 0.25
    assert "warning: the loop oscillates" in hot["run_err"] and "large" in hot["run_err"]
    assert hot["analysis"]["measured"]["oscillating"] is True
    assert "the loop oscillates" in hot["analyse_out"]
    assert hot["compare"]["oscillating"] is True
    # the ripple: near the linear loop's frequency, several degrees, the valve end to end
    frequency = hot["metrics"]["oscillation"]["frequency_hz"]
    assert 5.0 < frequency < 25.0 and hot["metrics"]["oscillation"]["ripple_deg"] > 3.0
    assert hot["metrics"]["oscillation"]["command_ripple"] > 0.5
    assert hot["compare"]["ripple_hz"] == pytest.approx(frequency, abs=0.5)


def test_a_well_damped_loop_is_flagged_by_none(commands):
    soft = commands["soft"]
    assert soft["metrics"]["oscillating"] is False and "oscillates" not in soft["run_err"]
    assert soft["analysis"]["measured"]["oscillating"] is False
    assert all(report["stable"] for report in soft["analysis"]["models"].values())
    assert "does not oscillate" in soft["analyse_out"]
    assert soft["compare"]["oscillating"] is False


def test_the_default_scenario_gets_one_verdict_from_run_and_analyse(commands):
    """Linearised in motion the default loop is unstable; run on its reference it settles
    into a small limit cycle near that frequency: both commands say so."""
    default = commands["default"]
    measured, metrics = default["analysis"]["measured"], default["metrics"]
    motion = default["analysis"]["models"]["motion"]
    assert not motion["stable"] and motion["least_damped_mode"]["damping_ratio"] < 0.0
    assert metrics["oscillating"] is True and measured["oscillating"] is True
    for key in ("frequency_hz", "ripple_deg", "command_ripple"):
        assert measured[key] == metrics["oscillation"][key]  # one run, one function
    linear_hz = motion["least_damped_mode"]["frequency_hz"]
    assert measured["frequency_hz"] == pytest.approx(linear_hz, rel=0.15)
    assert RIPPLE_FLOOR_DEG < measured["ripple_deg"] < 1.0  # small
    assert metrics["saturation_share"] == 0.0 and measured["command_ripple"] < 0.2
    assert "unstable" in default["analyse_out"]
    assert "settles into a limit cycle" in default["analyse_out"]
    assert "limit cycle, small" in default["run_err"]


def test_loop_health_of_a_run_is_the_verdict_on_its_signals():
    scenario = _scenario(HOT, duration=2.0)
    result = scenario.run()
    health = loop_health(result, scenario.controller)
    assert health.oscillation == oscillation(result["time"], result["reference"],
                                             result["theta"], result["command"])
    assert health.as_dict()["oscillating"] is health.oscillating is True


@pytest.mark.parametrize("kp", [5.0, 7.0])
def test_the_measured_verdict_follows_the_sign_of_the_linear_motion_damping(kp):
    """kd = 0.085 s/rad: the motion mode is damped at kp = 5 /rad (damping ratio about
    0.05) and unstable at kp = 7 /rad; every Table II reference agrees."""
    pytest.importorskip("control")
    from pamsim.interop.analyse import analyse_loop

    controller = {"kind": "pid", "kp_per_rad": kp, "kd_s_per_rad": 0.085}
    motion = analyse_loop(Scenario(controller=controller), 0.0).models["motion"].report
    unstable = motion["least_damped_mode"]["damping_ratio"] < 0.0
    assert unstable == (kp == 7.0)
    for kind in ("square", "triangle", "sine", "gait"):
        scenario = Scenario(controller=controller, reference={"kind": kind},
                            simulation={"duration_s": 8.0})
        health = loop_health(scenario.run(), scenario.controller)
        assert health.oscillating == unstable, (kind, health.oscillation)
