"""The one rule for the air drawn from the supply (pamsim.metrics), against hand-counted
intervals, and the step-wise count of the Gymnasium environments and the FMU against it."""
import numpy as np
import pytest

from pamsim.metrics import air_drawn, interval_openings, on_supply

# cumulative air_in_flexor, air_in_extensor [kg] at four instants: three intervals
AIR_IN = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [3.0, 2.5]])


def test_a_five_three_valve_feeds_the_flexor_above_zero_and_the_extensor_below():
    # one command: +0.5 (flexor on supply), -0.2 (extensor), +0.1 (flexor); the second
    # column is not read for a 5/3 valve
    openings = np.array([[0.5, np.nan], [-0.2, np.nan], [0.1, np.nan]])
    assert on_supply(openings, False).tolist() == [[True, False], [False, True], [True, False]]
    # flexor: 1 (first interval) + 2 (third); extensor: 2 (second interval)
    assert air_drawn(AIR_IN, openings, False) == (3.0, 2.0)


def test_each_valve_of_a_three_three_pair_feeds_its_own_muscle():
    openings = np.array([[0.5, -1.0], [-0.2, 1.0], [0.0, 0.3]])
    # flexor only in the first interval (0.0 is closed); extensor in the second and third
    assert air_drawn(AIR_IN, openings, True) == (1.0, 2.5)


def test_air_pushed_back_into_the_supply_counts_as_negative():
    air_in = np.array([[0.0, 0.0], [-0.5, 0.0]])
    assert air_drawn(air_in, np.array([[1.0, 0.0]]), False) == (-0.5, 0.0)


def test_an_ideal_valve_is_judged_by_its_held_command_a_lagged_one_by_its_mean_opening():
    start, end = np.array([[0.2, 0.0]]), np.array([[-0.6, 0.0]])
    held = np.array([[3.0, -2.0]])
    assert interval_openings(start, end, held, False).tolist() == [[1.0, -1.0]]  # clipped
    np.testing.assert_allclose(interval_openings(start, end, held, True), [[-0.2, 0.0]])
    # per run: the first of two runs lagged, the second ideal
    both = interval_openings(np.repeat(start, 2, 0), np.repeat(end, 2, 0),
                             np.repeat(held, 2, 0), np.array([True, False]))
    np.testing.assert_allclose(both, [[-0.2, 0.0], [1.0, -1.0]])


def test_the_step_wise_count_sums_to_the_whole_run_count():
    from pamsim.interop.air import AIR, OPENINGS, supply_draw
    from pamsim.plants import knee

    rng = np.random.default_rng(3)
    n = 50
    states = np.zeros((n + 1, knee.N_STATES))
    states[:, AIR] = np.cumsum(rng.normal(size=(n + 1, 2)), axis=0)
    states[:, OPENINGS] = rng.uniform(-1, 1, size=(n + 1, 2))
    commands = rng.uniform(-1.5, 1.5, size=(n + 1, 2))
    for lag, pair in ((0.0, False), (0.01, False), (0.0, True), (0.01, True)):
        p = np.zeros(knee.N_PARAMS)
        p[knee.VALVE_TIME_CONSTANT] = lag
        p[knee.VALVE_LAYOUT] = knee.THREE_THREE_PAIR if pair else knee.FIVE_THREE
        steps = sum(float(supply_draw(states[k, AIR][None], states[k, OPENINGS][None],
                                      states[k + 1][None], commands[k][None], p[None])[0])
                    for k in range(n))
        openings = interval_openings(states[:-1, OPENINGS], states[1:, OPENINGS], commands[:-1],
                                     lag > 0.0)
        assert steps == pytest.approx(sum(air_drawn(states[:, AIR], openings, pair)), rel=1e-12)
