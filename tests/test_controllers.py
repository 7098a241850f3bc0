"""Each controller's behaviour, checked against what its design promises (never its speed)."""
import math

import numpy as np
import pytest

from pamsim.controllers import CONTROLLERS, SCENARIO_CONTROLLERS, controllers_for
from pamsim.controllers.adaptive import AdaptiveParams
from pamsim.controllers.feedforward import FeedforwardParams
from pamsim.controllers.inverse import desired_pressures, five_three_command, required_torque
from pamsim.controllers.pid import PIDParams
from pamsim.controllers.sliding_mode import SlidingModeParams
from pamsim.controllers.stiffness import StiffnessParams, reachable_stiffness
from pamsim.controllers.velocity_ff import VelocityFeedforwardParams
from pamsim.params import BAR, JointParams, KneeParams, ValveParams
from pamsim.plants import knee
from pamsim.references import SineReference
from pamsim.run.simulation import equilibrium_state, simulate
from pamsim.scenarios import Scenario, dump_scenario, parse_scenario

PAIR = KneeParams(valve=ValveParams(layout="3/3-pair"))


def _run(controller, plant=None, reference=None, **kw):
    return simulate(plant or KneeParams(), controller, reference or SineReference(), **kw)


def test_every_controller_module_follows_the_protocol():
    for kind, module in CONTROLLERS.items():
        assert module.KIND == kind
        # a compiled update, or (a Python policy, run by a loop in Python) a policy per run
        runs = "make_policy" if getattr(module, "PYTHON_LOOP", False) else "update"
        for name in (runs, "pack", "initial_state", "TUNABLE"):
            assert hasattr(module, name), f"{kind} lacks {name}"
    for kind, module in controllers_for("knee").items():
        params = module.PARAMS()
        assert params.kind == kind and params.sample_period > 0.0
        scenario = Scenario(controller=params, plant=PAIR if kind == "stiffness" else KneeParams())
        assert parse_scenario(dump_scenario(scenario)).controller == params


def test_the_inverse_model_at_rest_gives_the_equilibrium_pressures():
    """At rest the desired pressures are those equilibrium_state finds: two independent routes."""
    plant = KneeParams()
    p = knee.pack(plant)
    for angle in (-0.4, 0.0, 0.3):
        x = equilibrium_state(plant, angle, 2.5 * BAR)
        torque = required_torque(np.array([angle, 0.0, 0.0]), p, 0.0)
        assert torque == pytest.approx(0.5 * 1.0 * 9.81 * 0.4 * math.sin(angle))
        p1, p2 = desired_pressures(np.array([angle, 0.0, 0.0]), p, torque, 5.0 * BAR)
        assert p1 == pytest.approx(x[knee.P_FLEXOR] - BAR, rel=1e-9)
        assert p2 == pytest.approx(x[knee.P_EXTENSOR] - BAR, rel=1e-9)
        measurement = x[:4].copy()
        assert five_three_command(np.array([angle, 0.0, 0.0]), measurement, p, 0.0, 1e-3,
                                  2 * math.pi * 20) == pytest.approx(0.0, abs=1e-9)


def test_feedforward_alone_on_the_exact_model_tracks_a_slow_sine():
    no_pid = PIDParams(kp_per_rad=0.0, ki_per_rad_s=0.0, kd_s_per_rad=0.0)
    ff = FeedforwardParams(pid=no_pid)
    slow = SineReference(period_s=8.0)
    result = _run(ff, reference=slow, duration=8.0)
    assert np.sqrt(np.mean(np.degrees(result["error"]) ** 2)) < 0.1
    nothing = _run(FeedforwardParams(pid=no_pid, feedforward_weight=0.0), reference=slow,
                   duration=8.0)
    assert np.max(np.abs(np.degrees(nothing["error"]))) > 10.0  # without it, no tracking


def test_velocity_feedforward_beats_its_pid_on_the_sine():
    vff = VelocityFeedforwardParams()
    with_ff = _run(vff).metrics().nrmse_pct
    without = _run(vff.model_copy(update={"velocity_gain_s_per_rad": 0.0})).metrics().nrmse_pct
    assert with_ff < 0.5 * without


def test_the_sliding_surface_is_reached_and_held():
    """From 40 deg off, s = e' + lambda e enters the boundary layer within 0.3 s and stays."""
    smc = SlidingModeParams()
    result = _run(smc, start_angle=math.radians(-40.0), duration=2.0)
    s = (np.gradient(result["reference"], result.time) - result["omega"]
         + smc.surface_slope_per_s * result["error"])
    assert abs(s[0]) > 1.5 * smc.boundary_layer_rad_s
    after = result.time > 0.3
    assert np.max(np.abs(s[after])) < smc.boundary_layer_rad_s
    assert np.max(np.abs(np.degrees(result["error"][result.time > 1.0]))) < 0.2


def test_the_adaptive_estimate_converges_on_a_known_payload():
    from pamsim.controllers import adaptive
    from pamsim.run.simulation import prepare_closed_loop, run_prepared

    plant = KneeParams(joint=JointParams(payload_kg=1.5))
    run = prepare_closed_loop(plant, AdaptiveParams(), SineReference(), duration=10.0,
                              time_step=2.5e-4)
    result = run_prepared(run)
    assert run.controller_state[adaptive.ESTIMATE] == 0.0  # the run works on a copy
    final = _estimate_after(run)
    assert final == pytest.approx(1.5, rel=0.05)
    late = result.time > 5.0
    assert np.sqrt(np.mean(np.degrees(result["error"][late]) ** 2)) < 0.1
    wrong = _estimate_after(prepare_closed_loop(
        KneeParams(joint=JointParams(payload_kg=0.5)), AdaptiveParams(initial_payload_kg=3.0),
        SineReference(), duration=10.0, time_step=2.5e-4))
    assert wrong == pytest.approx(0.5, rel=0.1)  # from above as from below


def _estimate_after(run):
    from pamsim.controllers import adaptive
    from pamsim.engine.dispatch import kernel
    from pamsim.engine.tableau import TABLEAUS

    rk4 = TABLEAUS["rk4"]
    state = run.controller_state.copy()
    m = run.times.size - 1
    kernel("knee", run.rhs, "adaptive", rk4).run_loop(
        run.x0, run.p, run.model, run.times, run.steps, run.dts, rk4.a, rk4.b, rk4.c,
        run.reference, run.gains, state, run.schedule_slots, run.schedule_values, run.noise,
        run.quantum, run.delay, 0.02, np.empty((m + 1, 8)), np.empty((m + 1, 2)))
    return state[adaptive.ESTIMATE]


def test_reachable_stiffness_by_hand():
    """At 0 deg: gravity's m g l / 2 at the bottom, both muscles at supply at the top."""
    low, high = reachable_stiffness(PAIR)
    assert low == pytest.approx(0.5 * 1.0 * 9.81 * 0.4, rel=1e-6)
    area, a, k, eps0 = math.pi * 0.01**2, 3 / math.tan(math.radians(20)) ** 2, 1.3, 0.15
    slope = 2 * area * a * k * (1 - k * eps0)  # |d gain / d eps| [N/Pa]
    muscles = 0.04**2 * slope * 2 * 6.0 * BAR / 0.30
    assert high == pytest.approx(muscles + low, rel=1e-6)


@pytest.mark.parametrize("stiffness", [12.0, 48.0])
def test_commanded_stiffness_is_realised_under_a_small_torque_step(stiffness):
    base = f"""
[plant.valve]
layout = "3/3-pair"
[controller]
kind = "stiffness"
stiffness_Nm_per_rad = {stiffness}
[reference]
kind = "sine"
low_deg = -0.001
high_deg = 0.001
period_s = 1000.0
[simulation]
duration_s = 40.0
[start]
angle_deg = 0.0
"""
    quiet = parse_scenario(base).run()
    pushed = parse_scenario(base + '[disturbances.torque]\nkind = "step"\ntorque_Nm = 0.3\n'
                            'start_s = 1.0\n').run()
    deflection = pushed["theta"][-1] - quiet["theta"][-1]
    assert 0.3 / deflection == pytest.approx(stiffness, rel=0.02)


def test_stiffness_needs_two_valves():
    with pytest.raises(ValueError, match="3/3-pair"):
        _run(StiffnessParams(), plant=KneeParams(), duration=0.1)


def test_a_higher_stiffness_raises_both_pressures():
    soft = _run(StiffnessParams(stiffness_Nm_per_rad=16.0), plant=PAIR)
    stiff = _run(StiffnessParams(stiffness_Nm_per_rad=64.0), plant=PAIR)
    sums = [np.mean(r["p_flexor"] + r["p_extensor"]) for r in (soft, stiff)]
    assert sums[1] > sums[0] + 4 * BAR
    pid = _run(PIDParams()).metrics().nrmse_pct
    assert soft.metrics().nrmse_pct < pid and stiff.metrics().nrmse_pct < pid


def _high_frequency_share(command, fs=1000.0, above_hz=5.0):
    u = command[-4000:] - np.mean(command[-4000:])
    spectrum = np.abs(np.fft.rfft(u * np.hanning(u.size))) ** 2
    frequency = np.fft.rfftfreq(u.size, 1 / fs)
    return math.sqrt(spectrum[frequency > above_hz].sum() / spectrum.sum())


# the Python policy's default is the PID itself, through the Python loop
@pytest.mark.parametrize("kind", [k for k in controllers_for("knee") if k not in ("pid", "python")])
def test_no_new_controller_inherits_the_pid_ripple(kind):
    """The default PID's lightly damped mode shows as command energy above 5 Hz on the sine."""
    plant = PAIR if kind == "stiffness" else KneeParams()
    assert _high_frequency_share(_run(PIDParams()).command) > 0.3
    result = _run(SCENARIO_CONTROLLERS[kind].PARAMS(), plant=plant)
    assert _high_frequency_share(result.command) < 0.15


def test_check_refuses_stiffness_on_a_5_3_valve(tmp_path, capsys):
    from pamsim.cli import main

    path = tmp_path / "bad.toml"
    path.write_text('[controller]\nkind = "stiffness"\n', encoding="utf-8")
    assert main(["check", str(path)]) == 2
    assert "3/3-pair" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["pid-feedforward", "sliding-mode", "adaptive", "stiffness"])
def test_a_model_based_controller_refuses_a_model_it_cannot_invert(kind, tmp_path, capsys):
    """The inversion is written for the Tondu-Lopez law: another static law in the
    controller's model is refused before any run, naming the controller and the law."""
    from pamsim.cli import main

    layout = '[plant.valve]\nlayout = "3/3-pair"\n' if kind == "stiffness" else ""
    path = tmp_path / "s.toml"
    path.write_text(f'[plant.muscle]\nstatic_law = "reynolds"\n{layout}'
                    f'[controller]\nkind = "{kind}"\n[simulation]\nduration_s = 0.1\n',
                    encoding="utf-8")
    assert main(["check", str(path)]) != 0
    err = capsys.readouterr().err
    assert f"controller kind {kind!r} inverts the Tondu-Lopez static law" in err
    assert "static_law = 'reynolds'" in err and "Traceback" not in err
    # a generic controller takes the same plant
    path.write_text(f'[plant.muscle]\nstatic_law = "reynolds"\n{layout}'
                    '[controller]\nkind = "pid"\n[simulation]\nduration_s = 0.1\n',
                    encoding="utf-8")
    assert main(["check", str(path)]) == 0


@pytest.mark.parametrize("extensor_length_m, payload_kg, radius_mm", [
    (None, 0.0, 40.0), (0.28, 1.5, 31.0)])
def test_the_inversion_is_the_plants_forward_model_run_backwards(extensor_length_m, payload_kg,
                                                                 radius_mm):
    """The model-based controllers' inversion calls the plant's own geometry, laws and
    equation of motion: the pressures it asks for, put through the plant's forward static
    forces, friction and joint law at the reference, give back the reference's acceleration
    (also with muscles of two rest lengths, a payload and another pulley)."""
    from pamsim.controllers.inverse import desired_pressures, required_torque
    from pamsim.laws.joint import loaded_joint_acceleration
    from pamsim.params import JointParams, KneeParams, MuscleParams
    from pamsim.plants import knee

    extensor = None if extensor_length_m is None else MuscleParams(
        rest_length_m=extensor_length_m)
    plant = KneeParams(extensor=extensor, joint=JointParams(
        payload_kg=payload_kg, pulley_radius_mm=radius_mm))
    p = knee.pack(plant)
    total = 2.0 * 2.5e5
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(50):
        reference = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-2.0, 2.0),
                              rng.uniform(-20.0, 20.0)])
        torque = required_torque(reference, p, payload_kg)
        p1, p2 = desired_pressures(reference, p, torque, total)
        if min(p1, p2) <= 0.0:  # clipped at a limit: the balance cannot hold
            continue
        eps1, eps2, rate1, rate2 = knee.joint_kinematics(reference[0], reference[1], p)
        x = np.array([reference[0], reference[1], p[knee.P_ATM] + p1, p[knee.P_ATM] + p2,
                      0.0, 0.0, 0.0, 0.0])
        f1, f2 = knee.forces(x, p, eps1, eps2, rate1, rate2)
        acceleration = loaded_joint_acceleration(
            reference[0], f1, f2, p[knee.PULLEY_RADIUS], p[knee.SHANK_MASS],
            p[knee.SHANK_LENGTH], p[knee.INERTIA], p[knee.GRAVITY], payload_kg,
            p[knee.EXTERNAL_TORQUE])
        assert acceleration == pytest.approx(reference[2], rel=1e-9, abs=1e-9)
        checked += 1
    assert checked >= 40
