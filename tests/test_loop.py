"""The one loop source, its rendered kernels, the generated layout and the plant protocol."""
import inspect
import math
import typing

import numpy as np
import pytest

from pamsim.controllers.pid import PIDParams
from pamsim.engine import codegen, dispatch
from pamsim.engine.tableau import TABLEAUS
from pamsim.params import BAR, JointParams, KneeParams, MuscleParams, ValveParams
from pamsim.plants import knee
from pamsim.plants.layout import Layout
from pamsim.references import SineReference, SquareReference
from pamsim.run.open_loop import simulate_open_loop
from pamsim.run.simulation import equilibrium_state, prepare_closed_loop, simulate

SHORT = dict(duration=0.5)


# --- the generated layout --------------------------------------------------------------------

def test_every_numeric_field_of_a_muscle_has_a_slot_in_si():
    numeric = [n for n, f in MuscleParams.model_fields.items()
               if f.annotation in (float, int, float | None)
               or typing.get_origin(f.annotation) is typing.Literal]  # a choice packs its index
    assert [s.field for s in knee.MUSCLE.slots if s.field] == numeric
    p = knee.pack(KneeParams(muscle=MuscleParams(radius_mm=12.5, braid_angle_deg=25.0)))
    for base in (knee.FLEXOR, knee.EXTENSOR):
        assert p[base + knee.RADIUS] == pytest.approx(0.0125)
        assert p[base + knee.BRAID_ANGLE] == pytest.approx(math.radians(25.0))
        assert p[base + knee.REST_AREA] == pytest.approx(math.pi * 0.0125**2)
        assert p[base + knee.TL_A] == pytest.approx(3.0 / math.tan(math.radians(25.0)) ** 2)
    assert p[knee.P_SUPPLY] == pytest.approx(7.0 * BAR)
    assert p[knee.INERTIA] == pytest.approx(1.0 * 0.4**2 / 3.0)  # derived: m l^2 / 3


def test_layout_names_units_and_choices():
    layout = knee.LAYOUT
    assert len(set(layout.names)) == len(layout) == knee.N_PARAMS
    table = {name: unit for _, name, unit, _ in layout.table()}
    assert table["flexor.radius"] == "m" and table["joint.pulley_radius"] == "m"
    assert table["pneumatics.supply_pressure"] == "Pa" and table["valve.time_constant"] == "s"
    assert table["flexor.braid_angle"] == "rad"
    assert layout.choice("valve.flow_law", "iso6358") == knee.ISO6358_LAW != knee.ORIFICE_LAW
    with pytest.raises(KeyError, match="no slot 'radius_mm'"):
        layout["radius_mm"]


def test_a_new_field_gets_a_slot_without_numbering():
    from pamsim.params import Params, quantity

    class Toy(Params):
        length_mm: float = quantity(5.0, "mm", "a length", "test", gt=0.0)
        gain: float = quantity(2.0, "-", "a gain", "test")

        @property
        def length(self):
            return self.length_mm * 1e-3

    layout = Layout.of(Toy, derived=(("twice", "m", "2 length"),))
    assert layout.names == ("length", "gain", "twice")
    p = np.zeros(len(layout))
    layout.fill(p, Toy(length_mm=7.0))
    assert p.tolist() == [pytest.approx(7e-3), 2.0, 0.0]


# --- one source for every kernel --------------------------------------------------------------

def test_kernels_are_rendered_from_the_loop_file_itself():
    """A kernel is the loop file rebound to its plant, controller and step module; a step
    module is the tableau's stepper (or the generic stepper file) bound to the plant."""
    _, _, body = codegen.split_bindings(codegen.LOOP_SOURCE.read_text(encoding="utf-8"))
    for controller in ("pid", "table"):
        text = codegen.render_kernel("knee", "rhs_into_orifice", controller, "some.step_module")
        assert text.endswith(body)
        assert f"from pamsim.controllers.{controller} import update as controller_update" in text
        assert "from some.step_module import step\n" in text
    _, _, stepper = codegen.split_bindings(codegen.STEPPER_SOURCE.read_text(encoding="utf-8"))
    generic = codegen.render_step("knee", "rhs_into", None)
    assert stepper in generic and generic.endswith("step = rk_step\n")
    rk4 = codegen.render_step("knee", "rhs_into_orifice", TABLEAUS["rk4"])
    # the knee's rhs_into as written, its laws bound to the variant's
    assert "orifice_flows as flows, tondu_lopez_derivatives_into as derivatives" in rk4
    assert inspect.getsource(knee.rhs_into.py_func) in rk4
    assert inspect.getsource(knee.outputs_into.py_func) in rk4
    assert rk4.endswith(codegen.render_stepper(TABLEAUS["rk4"]))


def test_rebinding_the_loop_with_its_own_bindings_gives_it_back():
    text = codegen.LOOP_SOURCE.read_text(encoding="utf-8")
    _, block, _ = codegen.split_bindings(text)
    assert codegen.rebind(text, block) == text
    with pytest.raises(ValueError, match="bindings"):
        codegen.split_bindings("no block here")


def test_the_loop_as_written_agrees_with_its_rendered_kernels():
    """engine/loop.py runs as it is (knee, PID, generic stepper): it is the kernels' oracle."""
    from pamsim.engine import loop

    run = prepare_closed_loop(KneeParams(), PIDParams(), SineReference(), duration=0.5,
                              time_step=2.5e-4)
    rk4 = TABLEAUS["rk4"]
    m = run.times.size - 1

    def run_with(module):
        states, commands = np.empty((m + 1, knee.N_STATES)), np.empty((m + 1, knee.N_INPUTS))
        code, steps, _ = module.run_loop(
            run.x0, run.p, run.model, run.times, run.steps, run.dts, rk4.a, rk4.b, rk4.c,
            run.reference, run.gains, run.controller_state.copy(), run.schedule_slots,
            run.schedule_values, run.noise, run.quantum, run.delay, 0.02, states, commands)
        assert code == 0 and steps == 4 * m
        return states, commands

    written = run_with(loop)
    rendered = run_with(dispatch.kernel("knee", "rhs_into_orifice", "pid", rk4))
    np.testing.assert_allclose(written[0], rendered[0], rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(written[1], rendered[1], rtol=0, atol=1e-9)


def test_the_table_controller_replays_a_closed_loop_exactly():
    closed = simulate(KneeParams(), PIDParams(), SquareReference(), duration=1.0)
    replay = simulate_open_loop(KneeParams(), closed.time, closed.command,
                                start_angle=closed["theta"][0])
    np.testing.assert_allclose(replay.states, closed.states, rtol=1e-12, atol=1e-12)


# --- plant: two valves, two muscles, dead band, loads -----------------------------------------

def test_a_mirrored_pair_of_3_3_valves_is_the_5_3_valve():
    """u = (c, -c) on two 3/3 valves opens the same paths as c on the 5/3 valve (other
    branches of the compiled valve law: equal to rounding, not bit for bit)."""
    five = simulate(KneeParams(), PIDParams(), SineReference(), **SHORT)
    pair = simulate(KneeParams(valve=ValveParams(layout="3/3-pair")), PIDParams(),
                    SineReference(), **SHORT)
    np.testing.assert_allclose(pair.states, five.states, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(pair["command_extensor"], -pair["command"])
    assert "command_extensor" not in five.names


def test_two_3_3_valves_set_the_pressure_sum():
    """Both valves filling raise both pressures: co-contraction, impossible with a 5/3 valve."""
    plant = KneeParams(valve=ValveParams(layout="3/3-pair"))
    times = np.arange(201) * 1e-3
    both = np.tile([0.5, 0.5], (201, 1))
    result = simulate_open_loop(plant, times, both, start_angle=0.0, mean_gauge_pressure=1.0 * BAR)
    assert result["p_flexor"][-1] > 5.0 * BAR and result["p_extensor"][-1] > 5.0 * BAR
    assert abs(math.degrees(result["theta"][-1])) < 2.0  # symmetric filling: little motion


def test_swapping_the_muscles_mirrors_the_knee():
    """Different flexor and extensor: swapping them and mirroring angle and command mirrors the run."""
    thin, thick = {"radius_mm": 8.0, "viscous_friction_Ns": 200.0}, {"radius_mm": 11.0}
    plant = KneeParams(flexor=thin, extensor=thick)
    swapped = KneeParams(flexor=thick, extensor=thin)
    assert plant.muscles[0].radius_mm == 8.0 and plant.muscles[1].radius_mm == 11.0
    assert plant.muscles[1].viscous_friction_Ns == MuscleParams().viscous_friction_Ns
    times = np.arange(301) * 1e-3
    command = 0.6 * np.sin(2 * math.pi * 3.0 * times)
    a = simulate_open_loop(plant, times, command, start_angle=0.1)
    b = simulate_open_loop(swapped, times, -command, start_angle=-0.1)
    np.testing.assert_allclose(b["theta"], -a["theta"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b["p_extensor"], a["p_flexor"], rtol=1e-9)
    assert np.ptp(a["theta"]) > 0.05


def test_a_command_inside_the_dead_band_moves_no_air():
    plant = KneeParams(valve=ValveParams(dead_band=0.2))
    times = np.arange(101) * 1e-3
    inside = simulate_open_loop(plant, times, np.full(101, 0.19), start_angle=0.0)
    assert np.all(inside["air_in_flexor"] == 0.0) and np.all(inside["air_in_extensor"] == 0.0)
    beyond = simulate_open_loop(plant, times, np.full(101, 0.6), start_angle=0.0)
    ideal = simulate_open_loop(KneeParams(), times, np.full(101, 0.5), start_angle=0.0)
    np.testing.assert_allclose(beyond.states, ideal.states, rtol=1e-12)  # (0.6 - 0.2) / 0.8


@pytest.mark.parametrize("joint", [dict(payload_kg=2.0), dict(external_torque_Nm=3.0),
                                   dict(payload_kg=1.0, external_torque_Nm=-2.0)])
def test_the_rest_state_holds_a_payload_and_a_torque(joint):
    plant = KneeParams(joint=JointParams(**joint))
    x0 = equilibrium_state(plant, math.radians(20.0), 2.0 * BAR)
    dx = knee.rhs(0.0, x0, 0.0, knee.pack(plant))
    assert dx[knee.OMEGA] == pytest.approx(0.0, abs=1e-9)
    unloaded = equilibrium_state(KneeParams(), math.radians(20.0), 2.0 * BAR)
    assert not np.allclose(x0, unloaded)


def test_a_payload_adds_its_weight_and_inertia_by_hand():
    plant = KneeParams(joint=JointParams(payload_kg=2.0, gravity_m_s2=9.81))
    p = knee.pack(plant)
    x = equilibrium_state(KneeParams(), 0.0, 2.0 * BAR)  # balanced without payload at 0 ...
    x[knee.THETA] = math.radians(30.0)  # ... and moved: gravity of shank and payload pulls back
    bare = knee.rhs(0.0, x, 0.0, knee.pack(KneeParams()))
    loaded = knee.rhs(0.0, x, 0.0, p)
    muscle_torque = bare[knee.OMEGA] * (1.0 * 0.4**2 / 3) + 0.5 * 1.0 * 9.81 * 0.4 * 0.5
    expected = (muscle_torque - (0.5 * 1.0 + 2.0) * 9.81 * 0.4 * 0.5) / (0.4**2 / 3 + 2.0 * 0.4**2)
    assert loaded[knee.OMEGA] == pytest.approx(expected, rel=1e-12)


# --- disturbances, sensors and model mismatch -------------------------------------------------

def _scenario(text):
    from pamsim.scenarios import parse_scenario

    return parse_scenario(text)


def test_disturbances_apply_identically_on_the_compiled_and_the_oracle_paths():
    sc = _scenario('''
[reference]
kind = "gait"
[simulation]
duration_s = 2.0
[disturbances.torque]
kind = "stance"
torque_Nm = 5.0
[disturbances.payload]
mass_kg = 0.5
at_s = 0.7
[disturbances.supply]
pressure_bar_abs = 6.0
at_s = 1.2
[disturbances.sensors]
angle_noise_deg = 0.1
pressure_noise_bar = 0.01
seed = 7
[disturbances.valve]
delay_s = 0.003
[model.scale]
"muscle.viscous_friction_Ns" = 1.2
''')
    compiled, oracle = sc.run(), sc.run(engine="reference")
    assert np.max(np.abs(np.degrees(compiled["theta"] - oracle["theta"]))) < 0.01
    # (an encoder's quantisation is left out here: it turns tiny path differences into
    # whole counts, which the loop then amplifies; it is checked on its own below)
    again = sc.run()
    np.testing.assert_array_equal(again.states, compiled.states)  # seeded: deterministic
    quiet = _scenario('[reference]\nkind = "gait"\n[simulation]\nduration_s = 2.0\n').run()
    assert not np.allclose(quiet["theta"], compiled["theta"])


def test_a_torque_pulse_and_a_delay_act_when_stated():
    base = '[simulation]\nduration_s = 0.4\n[start]\nangle_deg = 0.0\n[reference]\nkind = "sine"\n'
    quiet = _scenario(base).run()
    pulsed = _scenario(base + '[disturbances.torque]\nkind = "pulse"\ntorque_Nm = 4.0\n'
                       'start_s = 0.2\nduration_s = 0.05\n').run()
    before = quiet.time < 0.2
    np.testing.assert_array_equal(pulsed.states[before], quiet.states[before])
    assert np.max(np.abs(pulsed["theta"] - quiet["theta"])) > math.radians(0.05)
    delayed = _scenario(base + '[disturbances.valve]\ndelay_s = 0.005\n').run()
    assert np.all(delayed.commands[:5] == 0.0)  # nothing arrives in the first 5 ms
    assert delayed.command[5] == pytest.approx(quiet.command[0], abs=1e-12)


def test_sensor_noise_has_the_stated_rms_and_the_encoder_quantises():
    from pamsim.disturbances import Disturbances

    d = Disturbances(sensors={"angle_noise_deg": 0.1, "seed": 1})
    times = np.arange(20001) * 1e-3
    _, _, noise, quantum, _ = d.arrays(KneeParams(), times, np.zeros((times.size, 3)))
    assert np.degrees(noise[:, 0].std()) == pytest.approx(0.1, rel=0.03)
    assert np.all(noise[:, 1:] == 0.0) and np.all(quantum == 0.0)
    d = Disturbances(sensors={"angle_resolution_deg": 0.5})
    _, _, noise, quantum, _ = d.arrays(KneeParams(), times, np.zeros((times.size, 3)))
    assert noise.shape[0] == 0 and quantum[0] == pytest.approx(math.radians(0.5))
    with pytest.raises(ValueError, match="whole number of control periods"):
        Disturbances(valve={"delay_s": 0.0015}).arrays(KneeParams(), times, None)


def test_model_mismatch_scales_and_sets_named_parameters():
    from pamsim.disturbances import ModelMismatch

    mismatch = ModelMismatch(scale={"muscle.viscous_friction_Ns": 1.2, "valve.max_area_mm2": 0.8},
                             values={"joint.payload_kg": 0.5})
    model = mismatch.model_of(KneeParams())
    assert model.muscle.viscous_friction_Ns == pytest.approx(360.0)
    assert model.valve.max_area_mm2 == pytest.approx(33.2) and model.joint.payload_kg == 0.5
    with pytest.raises(ValueError, match="no plant parameter 'muscle.radius'"):
        ModelMismatch(scale={"muscle.radius": 2.0}).model_of(KneeParams())


def test_a_scenario_with_every_new_section_round_trips_through_its_file():
    from pamsim.scenarios import dump_scenario, parse_scenario

    text = '''
[plant.flexor]
radius_mm = 9.0
[plant.valve]
layout = "3/3-pair"
dead_band = 0.05
[controller]
kind = "adaptive"
[controller.sliding]
switching_gain = 0.8
[reference]
kind = "gait"
[disturbances.torque]
kind = "stance"
torque_Nm = 5.0
[disturbances.sensors]
angle_noise_deg = 0.1
seed = 4
[model.scale]
"muscle.viscous_friction_Ns" = 1.2
[model.values]
"joint.payload_kg" = 0.5
'''
    scenario = parse_scenario(text)
    again = parse_scenario(dump_scenario(scenario))
    assert again == scenario
    assert again.controller.sliding.switching_gain == 0.8
    assert again.controller.sliding.surface_slope_per_s == 40.0  # the rest from its defaults
