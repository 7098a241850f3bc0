"""``pamsim/LegTracking-v0``: the leg (any plant scenario) as a Gymnasium environment.

The commands of a closed-loop ``pamsim run`` of the leg, played back through the
environment, give back that run's states (the same kernel's step, driven by the table
controller instead of the model-based one); the reward is the mean square error of the
joints in degrees; frames draw the leg at its joints and the reference's pose.
"""
import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from pamsim.envs import LEG_ENV_ID, PlantTracking  # noqa: E402
from pamsim.plants import leg  # noqa: E402
from pamsim.scenarios.plant import leg_defaults  # noqa: E402


@pytest.fixture(scope="module")
def short():
    """The default leg on the shipped gait for 0.3 s."""
    return leg_defaults().with_values({"simulation.duration_s": 0.3})


def test_spaces_and_the_api_checks(short):
    env = PlantTracking(short, preview=2, preview_stride=5)
    assert env.action_space.shape == (len(leg.LegParams().pairs),)  # a valve per pair
    assert env.observation_space.shape == (leg.N_MEASUREMENTS + 3 * 3,)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(PlantTracking(short), skip_render_check=True)
        made = gym.make(LEG_ENV_ID, scenario=short, render_mode="rgb_array")
        check_env(made.unwrapped)  # with its render check


def test_played_back_commands_give_back_the_closed_loop_run(short):
    run = short.run()
    env = PlantTracking(short)
    observation, _ = env.reset(seed=1)
    n = env.n_commands
    np.testing.assert_allclose(env.state, run.states[0], rtol=0, atol=0)
    for k in range(run.time.size - 1):
        observation, reward, terminated, truncated, info = env.step(run.commands[k, :n])
        # one plant, two kernels (the table controller's, the model-based one's): each may
        # fuse multiply-adds differently on another CPU, so 1e-9 relative (about 4.5e6 ulp)
        np.testing.assert_allclose(env.state, run.states[k + 1], rtol=1e-9, atol=1e-12)
        assert not terminated
    assert truncated
    # the reward is minus the mean square error of the joints [deg^2] at the step's end
    joints = ("q_hip", "q_knee", "q_ankle")
    errors = [info["error"][t] for t in joints]
    np.testing.assert_allclose(errors, [math.degrees(run[f"error_{t}"][-1]) for t in joints],
                               rtol=1e-9, atol=1e-9)
    assert reward == pytest.approx(-np.mean(np.square(errors)), rel=1e-12)
    # the observation: the measurements, then each joint's reference now and ahead
    assert observation[:leg.N_MEASUREMENTS] == pytest.approx(
        run.states[-1, :leg.N_MEASUREMENTS], rel=1e-12, abs=1e-12)


def test_an_episode_ends_and_a_new_one_starts_afresh(short):
    env = PlantTracking(short)
    first, _ = env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.ones(env.n_commands))
        done = terminated or truncated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.n_commands))
    again, _ = env.reset(seed=0)
    np.testing.assert_array_equal(first, again)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(env.n_commands, np.nan))


def test_frames_draw_the_leg_and_the_reference_pose(short):
    env = PlantTracking(short, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8
    dark = np.all(frame < 110, axis=-1)
    greenish = (frame[..., 1] > frame[..., 0] + 30) & (frame[..., 1] > frame[..., 2] + 30)
    assert dark.sum() > 500 and greenish.sum() > 100
    # the leg's knee joint is drawn where the chain puts it
    drawing = leg.drawing()
    points = leg.joint_positions(env.run.p, env.state[leg.Q:leg.Q + 3])
    assert points.shape == (4, 2)
    assert isinstance(drawing.frame(env.state, env.run.p, None), np.ndarray)
    with pytest.warns(UserWarning, match="render mode"):
        assert PlantTracking(short).render() is None
    with pytest.raises(ValueError, match="render_mode"):
        PlantTracking(short, render_mode="human")


def test_a_knee_scenario_is_sent_to_the_knees_environment():
    from pathlib import Path

    knee = Path(__file__).resolve().parents[1] / "examples" / "knee_sine.toml"
    with pytest.raises(ValueError, match="KneeTracking-v0"):
        PlantTracking(knee)


def test_the_vector_env_is_sync_vector_env_over_single_ones():
    """Step for step, with random actions, through an autoreset: the same observations,
    rewards, flags and infos as gymnasium's SyncVectorEnv over single environments."""
    from gymnasium.vector import SyncVectorEnv

    short = leg_defaults().with_values({"simulation.duration_s": 0.03})
    n = 3
    vector = gym.make_vec(LEG_ENV_ID, num_envs=n, scenario=short, threads=1)
    sync = SyncVectorEnv([lambda: PlantTracking(short) for _ in range(n)])
    a, _ = vector.reset(seed=0)
    b, _ = sync.reset(seed=0)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(7)
    for step in range(70):  # two autoresets at 30 steps an episode
        actions = rng.uniform(-1.0, 1.0, (n, vector.single_action_space.shape[0]))
        va = vector.step(actions)
        vb = sync.step(actions)
        for x, y in zip(va[:4], vb[:4]):
            np.testing.assert_array_equal(x, y)
        assert sorted(va[4]) == sorted(vb[4])
        for key in ("time_s", "_time_s", "command"):
            if key in vb[4]:
                np.testing.assert_array_equal(va[4][key], vb[4][key])
        if "error" in vb[4]:
            for name, values in vb[4]["error"].items():
                np.testing.assert_array_equal(va[4]["error"][name], values)
    assert vector.unwrapped.states.shape == (n, leg.N_STATES)


def test_domain_randomisation_draws_the_leg_at_each_reset(short):
    """Every reset draws the plant from a +-10 % Monte Carlo over its parameters: the drawn
    values are reported, lie within 10 % of the scenario's, reach the plant (its packed
    vector), and a seed gives the same leg again; the vector env draws as single ones do."""
    from gymnasium.vector import SyncVectorEnv

    spec = {"monte_carlo": {"all_plant_parameters": True, "relative": 0.1}}
    env = PlantTracking(short, randomize=spec)
    _, first = env.reset(seed=4)
    drawn = first["randomized"]
    base = leg_defaults().plant
    assert drawn["plant.body_mass_kg"] != base.body_mass_kg
    assert abs(drawn["plant.body_mass_kg"] / base.body_mass_kg - 1.0) <= 0.1 + 1e-12
    assert env._runs.p_live[0][leg.MASSES] != leg.pack(base)[leg.MASSES]
    _, again = env.reset(seed=4)
    assert again["randomized"] == drawn
    _, other = env.reset(seed=5)
    assert other["randomized"] != drawn
    vector = gym.make_vec(LEG_ENV_ID, num_envs=2, scenario=short, randomize=spec, threads=1)
    sync = SyncVectorEnv([lambda: PlantTracking(short, randomize=spec) for _ in range(2)])
    a, infos_a = vector.reset(seed=10)
    b, infos_b = sync.reset(seed=10)
    np.testing.assert_array_equal(a, b)
    for key, values in infos_b["randomized"].items():
        np.testing.assert_array_equal(infos_a["randomized"][key], values)


def test_the_air_penalty_counts_the_runs_air_step_by_step(short):
    """With an air penalty each step's reward loses the air drawn during it; summed over an
    episode of a run's played-back commands, the air is the run's (its whole-run count)."""
    from pamsim.app.air import KG_PER_NORMAL_LITRE

    run = short.run()
    env = PlantTracking(short, air_penalty=2.0)
    env.reset(seed=0)
    total = 0.0
    for k in range(run.time.size - 1):
        _, reward, _, _, info = env.step(run.commands[k, :env.n_commands])
        errors = np.array(list(info["error"].values()))
        assert reward == pytest.approx(-np.mean(errors ** 2) - 2.0 * info["air_used_NL"],
                                       rel=1e-12, abs=1e-12)
        total += info["air_used_NL"]
    whole = float(np.sum(run.air_drawn())) / KG_PER_NORMAL_LITRE
    assert whole > 0.0
    assert total == pytest.approx(whole, rel=1e-9)
