"""The Gymnasium environments: API checks, the PID through the env equals simulate, seeding, vector."""
import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from pamsim.app.air import air_use  # noqa: E402
from pamsim.envs import ENV_ID, KneeTracking, KneeTrackingVector, PIDPolicy  # noqa: E402
from pamsim.plants import knee  # noqa: E402
from pamsim.scenarios import ConfigError, parse_scenario  # noqa: E402

SHORT = parse_scenario("[simulation]\nduration_s = 0.05\n")
# a torque that the extensor alone holds: venting it (command +1) stretches it within 0.1 s
FAILING = parse_scenario("""
[plant.joint]
external_torque_Nm = 15.0
[start]
angle_deg = 30.0
[simulation]
duration_s = 0.15
""")
RANDOMIZE = {"monte_carlo": {"all_plant_parameters": True, "relative": 0.1}}


class FirstOfVector(gym.Env):
    """Sub-environment 0 of a one-knee vector env as a gym.Env, so check_env runs its code path."""

    def __init__(self, vector):
        self.vector = vector
        self.action_space = vector.single_action_space
        self.observation_space = vector.single_observation_space
        self.metadata = {"render_modes": []}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed)
        return obs[0], {}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.vector.step(np.asarray(action)[None])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}


def test_check_env_passes_on_the_env_and_on_the_vector_env():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning but the unbounded rate's
        warnings.filterwarnings("ignore", message=".*infinity.*")
        check_env(KneeTracking(SHORT, randomize=RANDOMIZE), skip_render_check=True)
        check_env(gym.make(ENV_ID, scenario=SHORT).unwrapped, skip_render_check=True)
        vector = gym.make_vec(ENV_ID, num_envs=1, scenario=SHORT)
        assert isinstance(vector, KneeTrackingVector)
        check_env(FirstOfVector(vector), skip_render_check=True)
    vector = KneeTrackingVector(3, scenario=SHORT)
    assert vector.observation_space == gym.vector.utils.batch_space(
        vector.single_observation_space, 3)
    obs, _ = vector.reset(seed=0)
    assert obs.shape == (3, 10) and vector.observation_space.contains(obs)


@pytest.mark.parametrize("layout", ["5/3", "3/3-pair"])
def test_the_pid_through_the_env_is_pamsim_simulate_with_that_pid(layout):
    """With a torque pulse, sensor noise, an encoder's resolution and a valve delay."""
    scenario = parse_scenario(f"""
[plant.valve]
layout = "{layout}"
[reference]
kind = "square"
period_s = 0.4
[simulation]
duration_s = 0.6
[disturbances.torque]
kind = "pulse"
torque_Nm = 2.0
start_s = 0.05
duration_s = 0.1
[disturbances.sensors]
angle_noise_deg = 0.05
pressure_noise_bar = 0.01
angle_resolution_deg = 0.01
seed = 7
[disturbances.valve]
delay_s = 0.002
""")
    expected = scenario.run()
    env = KneeTracking(scenario, resample_noise=False)
    policy = PIDPolicy(scenario.controller, env.task.n_commands)
    obs, _ = env.reset(seed=0)
    policy.reset(obs, angle=env.state[knee.THETA])  # simulate's PID starts from the true angle
    angles, commands, air, done = [env.state[knee.THETA]], [], 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        angles.append(env.state[knee.THETA])
        commands.append(info["command"])
        air += info["air_used_NL"]
        done = terminated or truncated
    assert truncated and not terminated and len(angles) == expected.time.size
    np.testing.assert_allclose(np.degrees(angles), np.degrees(expected["theta"]), rtol=0,
                               atol=1e-9)
    n = env.task.n_commands  # a 5/3 valve reads the first command only
    np.testing.assert_allclose(np.array(commands)[:, :n], expected.commands[:-1, :n], rtol=0,
                               atol=1e-12)
    assert np.ptp(np.degrees(angles)) > 20.0  # it did track the square wave
    assert air == pytest.approx(air_use(expected).total_normal_litres, rel=1e-9)


def test_reward_is_minus_the_squared_error_and_the_air_drawn():
    env = KneeTracking(SHORT, air_penalty=2.0)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        before = env.state
        obs, reward, *_, info = env.step([0.7])
        after = env.state
        error_deg = math.degrees(env.task.nominal.reference[env._runs.instants[0], 0]
                                 - after[knee.THETA])
        air_kg = after[knee.AIR_FLEXOR] - before[knee.AIR_FLEXOR]  # +0.7: the flexor fills
        assert info["error_deg"] == pytest.approx(error_deg, abs=1e-12)
        assert info["air_used_NL"] == pytest.approx(air_kg / 1.185e-3, rel=1e-12)
        assert reward == pytest.approx(-error_deg**2 - 2.0 * info["air_used_NL"], rel=1e-12)
    assert info["air_used_NL"] > 0.0  # the flexor fills from the supply
    np.testing.assert_array_equal(obs[:4], [after[knee.THETA], after[knee.OMEGA],
                                            after[knee.P_FLEXOR], after[knee.P_EXTENSOR]])


def test_a_model_failure_terminates_with_its_reason():
    env = KneeTracking(FAILING)
    obs, _ = env.reset(seed=0)
    steps = 0
    while True:
        last = obs
        obs, reward, terminated, truncated, info = env.step([1.0])  # vent the extensor
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and info["failure_code"] == 3
    assert "stretched" in info["failure"] and 0.0 < info["failure_time_s"] < 0.15
    assert reward == -env.task.failure_cost * (150 - steps + 1)
    np.testing.assert_array_equal(obs[:4], last[:4])  # the last valid reading, no NaN
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0])


def test_seeding_and_domain_randomisation_are_reproducible():
    scenario = parse_scenario("[simulation]\nduration_s = 0.05\n"
                              "[disturbances.sensors]\nangle_noise_deg = 0.1\n")
    env = KneeTracking(scenario, randomize=RANDOMIZE)

    def episode(seed):
        obs, info = env.reset(seed=seed)
        rewards = [env.step([0.3])[1] for _ in range(10)]
        return obs, info["randomized"], rewards, env._runs.p_live[0].copy()

    a, b, c = episode(3), episode(3), episode(4)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[2] == b[2]
    assert a[1] != c[1] and a[2] != c[2]
    nominal = env.scenario.plant
    area = a[1]["plant.valve.max_area_mm2"]
    assert area != nominal.valve.max_area_mm2
    assert abs(area / nominal.valve.max_area_mm2 - 1.0) <= 0.1
    assert a[3][knee.MAX_AREA] == pytest.approx(area * 1e-6, rel=1e-12)  # the plant stepped
    assert len(a[1]) > 10  # every plant number perturbed
    # the sensor noise is drawn per episode: the same plant with another noise
    fixed = KneeTracking(scenario, resample_noise=False)
    assert not np.array_equal(fixed.reset(seed=3)[0], a[0])


def test_the_vector_env_equals_n_single_envs():
    kwargs = dict(scenario=FAILING, randomize=RANDOMIZE)
    n = 3
    vector = KneeTrackingVector(n, **kwargs)
    one_thread = KneeTrackingVector(n, threads=1, **kwargs)
    sync = gym.vector.SyncVectorEnv([lambda: KneeTracking(**kwargs) for _ in range(n)])
    assert vector.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    rng = np.random.default_rng(1)
    got, want = vector.reset(seed=10), sync.reset(seed=10)
    one_thread.reset(seed=10)
    np.testing.assert_array_equal(got[0], want[0])
    events = {"terminated": 0, "truncated": 0}
    for _ in range(400):
        actions = rng.uniform(-1.0, 1.0, (n, 1))
        actions[0] = 1.0  # knee 0 fails again and again; the others run to the end
        got, want, alone = vector.step(actions), sync.step(actions), one_thread.step(actions)
        for g, w, a in zip(got[:4], want[:4], alone[:4]):
            np.testing.assert_array_equal(g, w)
            np.testing.assert_array_equal(a, w)
        for key in ("time_s", "error_deg", "command", "failure_code", "failure"):
            if key in want[4]:
                np.testing.assert_array_equal(got[4][f"_{key}"], want[4][f"_{key}"])
                mask = want[4][f"_{key}"]
                np.testing.assert_array_equal(got[4][key][mask], want[4][key][mask])
        events["terminated"] += got[2].sum()
        events["truncated"] += got[3].sum()
    assert events["terminated"] >= 3 and events["truncated"] >= 2  # both autoresets happened


def test_bad_input_is_a_clear_error():
    env = KneeTracking(SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(1, 1\)"):
        env.step([0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        env.step([float("nan")])
    with pytest.raises(ConfigError, match="not under plant"):
        KneeTracking(SHORT, randomize={"parameters": [
            {"name": "controller.kp_per_rad", "relative": 0.1}]})
    with pytest.raises(ConfigError, match="unknown parameter"):
        KneeTracking(SHORT, randomize={"parameters": [
            {"name": "plant.valve.area", "relative": 0.1}]})
    with pytest.raises(ValueError, match="threads"):
        KneeTrackingVector(2, threads=0, scenario=SHORT)
    with pytest.raises(ValueError, match="preview"):
        KneeTracking(SHORT, preview=-1)


# --------------------------------------------------------------------------- rendering


def shank_pixels(frame):
    """Rows and columns of the pixels drawn in the shank's own colour (its core)."""
    from pamsim.envs.render import SHANK

    return np.nonzero(np.all(np.abs(frame.astype(int) - np.array(SHANK, dtype=int)) <= 2,
                             axis=2))


def test_rgb_array_frames_are_hxwx3_uint8_with_the_metadata_gymnasium_reads():
    env = KneeTracking(SHORT, render_mode="rgb_array")
    assert env.render_mode == "rgb_array" and env.metadata["render_modes"] == ["rgb_array"]
    assert env.metadata["render_fps"] == pytest.approx(1.0 / env.control_period) == 1000.0
    before = env.render()  # the scenario's start, before any reset
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame, before)  # at rest at the start: the same picture
    for _ in range(30):
        env.step([1.0])  # the flexor fills: the shank swings to positive angles
    assert env.state[knee.THETA] > math.radians(1.0)
    moved = env.render()
    assert moved is not frame and not np.array_equal(moved, frame)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*infinity.*")
        made = gym.make(ENV_ID, scenario=SHORT, render_mode="rgb_array")
        check_env(made.unwrapped)  # with its render check
    made.reset(seed=0)
    assert made.render().shape == (320, 320, 3)
    vector = KneeTrackingVector(2, scenario=SHORT, render_mode="rgb_array")
    vector.reset(seed=0)
    frames = vector.render()
    assert len(frames) == 2 and all(f.shape == (320, 320, 3) and f.dtype == np.uint8
                                    for f in frames)


def test_without_a_render_mode_nothing_is_drawn():
    env = KneeTracking(SHORT)
    assert env.render_mode is None and env._drawing is None
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render mode"):
        assert env.render() is None
    with pytest.raises(ValueError, match="render_mode must be None .* or one of 'rgb_array'; "
                                         "got 'human'"):
        KneeTracking(SHORT, render_mode="human")
    with pytest.raises(ValueError, match="got 'human'"):
        KneeTrackingVector(2, scenario=SHORT, render_mode="human")


def test_the_shank_turns_about_the_knee_with_the_angle():
    """The shank's pixels rotate rigidly about the knee: their centroid moves sideways by
    r sin(theta) and up by r (1 - cos(theta)), positive angles to the right."""
    from pamsim.envs.render import KneeDrawing

    run = KneeTracking(SHORT).task.nominal
    drawing = KneeDrawing()

    def centroid(angle_deg):
        x = run.x0.copy()
        x[knee.THETA] = math.radians(angle_deg)
        rows, cols = shank_pixels(drawing.frame(x, run.p, None))
        assert rows.size > 300  # a shank was drawn
        return cols.mean(), rows.mean()

    (x0, y0), (x30, y30), (xm30, ym30), (x60, y60) = (centroid(a) for a in (0, 30, -30, 60))
    assert x30 > x0 + 20 and xm30 < x0 - 20
    assert x30 + xm30 == pytest.approx(2 * x0, abs=1.0)  # mirror images
    radius = (x30 - x0) / math.sin(math.radians(30))
    assert x60 - x0 == pytest.approx(radius * math.sin(math.radians(60)), rel=0.03)
    assert y0 - y60 == pytest.approx(radius * (1 - math.cos(math.radians(60))), rel=0.05)
    assert y30 == pytest.approx(ym30, abs=1.0)


def test_the_muscles_are_coloured_by_pressure_and_shorten_with_contraction():
    from pamsim.envs.render import AT_ATMOSPHERE, AT_SUPPLY, KneeDrawing, pressure_colour

    np.testing.assert_array_equal(pressure_colour(1e5, 1e5, 7e5), AT_ATMOSPHERE)
    np.testing.assert_array_equal(pressure_colour(9e5, 1e5, 7e5), AT_SUPPLY)  # clipped
    np.testing.assert_allclose(pressure_colour(4e5, 1e5, 7e5), (AT_ATMOSPHERE + AT_SUPPLY) / 2)
    np.testing.assert_array_equal(pressure_colour(math.inf, 1e5, 7e5), AT_SUPPLY)
    np.testing.assert_array_equal(pressure_colour(math.nan, 1e5, 7e5), AT_ATMOSPHERE)
    run = KneeTracking(SHORT).task.nominal
    drawing = KneeDrawing()
    atmosphere, supply = run.p[knee.P_ATM], run.p[knee.P_SUPPLY]

    def muscles(angle_deg):
        x = run.x0.copy()
        x[knee.THETA] = math.radians(angle_deg)
        x[knee.P_FLEXOR], x[knee.P_EXTENSOR] = supply, atmosphere
        frame = drawing.frame(x, run.p, None).astype(int)
        out = {}
        for name, colour in (("flexor", AT_SUPPLY), ("extensor", AT_ATMOSPHERE)):
            rows, cols = np.nonzero(np.all(np.abs(frame - np.rint(colour)) <= 1, axis=2))
            out[name] = (rows.max(), cols.mean())  # its lower end, its side
        return out

    straight, bent = muscles(0.0), muscles(30.0)
    knee_column = drawing.shape[1] / 2  # the knee is drawn at the middle column
    assert straight["flexor"][1] > knee_column > straight["extensor"][1]  # flexor: right
    assert bent["flexor"][0] < straight["flexor"][0]  # the flexor shortens as theta grows
    assert bent["extensor"][0] > straight["extensor"][0]  # and the extensor lengthens


def test_the_reference_is_a_faint_line_on_its_side():
    from pamsim.envs.render import KneeDrawing

    run = KneeTracking(SHORT).task.nominal
    drawing = KneeDrawing()
    x = run.x0.copy()
    x[knee.THETA] = 0.0

    def greenish(frame):
        f = frame.astype(int)
        return np.nonzero((f[:, :, 1] > f[:, :, 0] + 30) & (f[:, :, 1] > f[:, :, 2] + 30))

    assert greenish(drawing.frame(x, run.p, None))[0].size == 0
    _, right = greenish(drawing.frame(x, run.p, math.radians(45.0)))
    _, left = greenish(drawing.frame(x, run.p, math.radians(-45.0)))
    assert right.size > 50 and left.size > 50
    assert right.mean() > drawing.shape[1] / 2 > left.mean()  # the knee's column


def test_a_failed_or_non_finite_state_still_renders():
    from pamsim.envs.render import KneeDrawing

    env = KneeTracking(FAILING, render_mode="rgb_array")
    env.reset(seed=0)
    terminated = False
    while not terminated:
        terminated = env.step([1.0])[2]  # vent the extensor until it is stretched
    frame = env.render()
    assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8
    x = env.state
    x[knee.THETA] = math.nan
    blank = KneeDrawing().frame(x, env._runs.p_live[0], math.nan)
    assert shank_pixels(blank)[0].size == 0 < shank_pixels(frame)[0].size  # no shank drawn
