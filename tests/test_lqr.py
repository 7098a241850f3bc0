"""The gain-scheduled LQR: its design against python-control, its schedule, its loop.

The discrete model is checked against ``control.c2d`` (zero-order hold) and the gains
against ``control.dlqr`` on the same matrices; the interpolation by hand at and between
the design points; the pressures' torque error is zero at the rest state the reference
needs; the compiled loop agrees with the ``solve_ivp`` reference path; and the tracking
targets of the paper's sine and gait hold for the default knee.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pamsim import GaitReference, KneeParams, PIDParams, SineReference, SquareReference, simulate
from pamsim.cli import EXIT_INPUT, main
from pamsim.controllers import lqr
from pamsim.controllers.lqr import LQRParams, interpolated_gain, pressure_torque_error, schedule
from pamsim.metrics import step_response
from pamsim.params import BAR, StartParams
from pamsim.plants import knee
from pamsim.run.simulation import equilibrium_state


def test_the_design_is_python_controls_dlqr_on_the_held_linearisation():
    ct = pytest.importorskip("control")
    from pamsim.studies import analysis

    params, plant = LQRParams(schedule_points=3), KneeParams()
    designs = schedule(params, plant)
    assert [math.degrees(d.angle) for d in designs] == pytest.approx([-50.0, 0.0, 50.0])
    q = np.diag([1.0 / math.radians(0.5) ** 2, 1.0 / math.radians(30.0) ** 2, 1.0,
                 1.0 / math.radians(0.5) ** 2])
    for d in designs:
        state = equilibrium_state(plant, d.angle, StartParams().mean_gauge_pressure(plant))
        a, b, _, _ = analysis.linearise(plant, state, coulomb="sliding").motion_model()
        held = ct.c2d(ct.ss(a, b[:, :1], np.eye(3), 0.0), params.sample_period, "zoh")
        np.testing.assert_allclose(d.a[:3, :3], held.A, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(d.b[:3, 0], held.B[:, 0], rtol=1e-9, atol=1e-15)
        assert d.a[3].tolist() == [params.sample_period, 0.0, 0.0, 1.0]  # the integral
        k, _, poles = ct.dlqr(d.a, d.b, q, np.eye(1))
        np.testing.assert_allclose(d.k, k[0], rtol=1e-7)
        np.testing.assert_allclose(np.sort_complex(d.poles), np.sort_complex(poles), rtol=1e-7,
                                   atol=1e-9)
        assert np.all(np.abs(d.poles) < 1.0)
    # symmetric knee, symmetric schedule
    np.testing.assert_allclose(designs[0].k, designs[2].k, rtol=1e-6)


def test_the_gains_are_interpolated_between_the_design_points_and_held_beyond():
    gains = lqr.pack(LQRParams(schedule_points=3), knee.pack(KneeParams()), KneeParams())
    angles = gains[lqr.HEADER:lqr.HEADER + 3]
    k = gains[lqr.HEADER + 3:].reshape(3, 4)
    for j in range(4):
        for i in range(3):
            assert interpolated_gain(gains, angles[i], j) == k[i, j]
        assert interpolated_gain(gains, 0.5 * (angles[0] + angles[1]), j) == pytest.approx(
            0.5 * (k[0, j] + k[1, j]), rel=1e-12)
        assert interpolated_gain(gains, -3.0, j) == k[0, j]
        assert interpolated_gain(gains, 3.0, j) == k[2, j]
    single = lqr.pack(LQRParams(schedule_points=1), knee.pack(KneeParams()), KneeParams())
    assert single[lqr.N_POINTS] == 1 and single[lqr.HEADER] == 0.0  # the middle of -50..50


def test_the_torque_error_is_zero_at_the_rest_state_the_reference_needs():
    plant = KneeParams()
    p = knee.pack(plant)
    for angle in (-0.5, 0.0, 0.4):
        x = equilibrium_state(plant, angle, 2.5 * BAR)
        measurement = np.empty(knee.N_MEASUREMENTS)
        knee.measure_into(x, p, measurement)
        reference = np.array([angle, 0.0, 0.0])
        assert abs(pressure_torque_error(reference, measurement, p, p[knee.PAYLOAD])) < 1e-9
        # one bar more in the flexor: Rp g1 x 1 bar, by hand from the Tondu-Lopez law
        measurement[2] += BAR
        eps1 = p[knee.EPS0] + p[knee.PULLEY_RADIUS] * angle / plant.muscle.rest_length_m
        m = plant.muscle
        a = 3.0 / math.tan(math.radians(m.braid_angle_deg)) ** 2
        b = 1.0 / math.sin(math.radians(m.braid_angle_deg)) ** 2
        g1 = math.pi * (m.radius_mm * 1e-3) ** 2 * (a * (1 - m.correction_k * eps1) ** 2 - b)
        assert pressure_torque_error(reference, measurement, p, p[knee.PAYLOAD]) == pytest.approx(
            p[knee.PULLEY_RADIUS] * g1 * BAR, rel=1e-9)


@pytest.fixture(scope="module")
def tracked():
    """The default LQR on the paper's sine and gait, and the square (10 s each)."""
    return {name: simulate(KneeParams(), LQRParams(), reference, duration=10.0)
            for name, reference in (("sine", SineReference()), ("gait", GaitReference()),
                                    ("square", SquareReference()))}


def test_the_lqr_tracks_the_papers_references(tracked):
    pid = {name: simulate(KneeParams(), PIDParams(), reference, duration=10.0).metrics()
           for name, reference in (("sine", SineReference()), ("gait", GaitReference()))}
    assert tracked["gait"].metrics().nrmse_pct <= 3.0  # target: scheduled LQR on the gait
    assert tracked["gait"].metrics().nrmse_pct < 0.5 * pid["gait"].nrmse_pct
    assert tracked["sine"].metrics().nrmse_pct < 0.1 * pid["sine"].nrmse_pct
    square = tracked["square"]
    overshoot, _ = step_response(square.time, square["reference"], square["theta"])
    assert overshoot < 1.0  # deg


def test_the_compiled_lqr_loop_is_the_reference_paths():
    compiled = simulate(KneeParams(), LQRParams(), SineReference(), duration=1.0)
    oracle = simulate(KneeParams(), LQRParams(), SineReference(), duration=1.0,
                      engine="reference", rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(np.degrees(compiled["theta"] - oracle["theta"]))) < 1e-6


def test_a_knee_the_lqr_cannot_design_for_is_refused_by_check(tmp_path, capsys):
    cases = {
        "valve.bandwidth_hz = 20.0": "opening lag",
        "valve.dead_band = 0.05": "dead band",
        "muscle.static_law = \"chou-hannaford\"": "Tondu-Lopez",
    }
    for line, expected in cases.items():
        section, assignment = line.split(".", 1)
        path = tmp_path / "lqr.toml"
        path.write_text(f'[controller]\nkind = "lqr"\n[plant.{section}]\n{assignment}\n',
                        encoding="utf-8")
        capsys.readouterr()
        assert main(["check", str(path)]) == EXIT_INPUT, line
        err = capsys.readouterr().err
        assert expected in err and "Traceback" not in err, (line, err)
    path.write_text('[controller]\nkind = "lqr"\nangle_low_deg = -80.0\n', encoding="utf-8")
    assert main(["check", str(path)]) == EXIT_INPUT
    assert "no rest state at the design angle -80" in capsys.readouterr().err


def test_pamsim_analyse_prints_the_poles_at_each_design_point(tmp_path, capsys):
    pytest.importorskip("control")
    path = tmp_path / "lqr.toml"
    path.write_text('[controller]\nkind = "lqr"\nschedule_points = 3\n[reference]\n'
                    'kind = "gait"\n', encoding="utf-8")
    capsys.readouterr()
    assert main(["analyse", str(path), "--out", str(tmp_path / "an")]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("LQR at")]
    assert len(lines) == 3 and all("stable" in line for line in lines)
    document = json.loads((tmp_path / "an" / "analysis.json").read_text())
    designs = schedule(LQRParams(schedule_points=3), KneeParams())
    for point, design in zip(document["points"], designs):
        assert point["angle_deg"] == pytest.approx(math.degrees(design.angle))
        assert sorted(p["magnitude"] for p in point["closed_loop_z"]) == pytest.approx(
            sorted(np.abs(design.poles)))
    assert (tmp_path / "an" / "poles.png").read_bytes().startswith(b"\x89PNG")
