"""The square's RMSE floor: the best valve command found for each step (pamsim.studies.floor)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pamsim.cli import EXIT_INPUT, main
from pamsim.run.open_loop import simulate_open_loop
from pamsim.studies.floor import command_intervals, square_floor
from pamsim.studies.paper import paper_scenarios

# a coarse search, to keep the test short (the command line uses finer defaults)
QUICK = dict(mean_pressures_bar=(1.0,), fine_intervals=12, coarse_intervals=4,
             max_iterations=60)


@pytest.fixture(scope="module")
def square():
    return paper_scenarios()["square"]


@pytest.fixture(scope="module")
def floor(square):
    return square_floor(square, **QUICK)


def test_command_intervals_lie_on_control_instants():
    edges = command_intervals(1.0, 1e-3, fine=12, fine_span=0.25, coarse=4)
    assert edges[0] == 0.0 and edges[-1] == pytest.approx(1.0)
    assert np.all(np.diff(edges) > 0.0)
    assert np.allclose(edges / 1e-3, np.round(edges / 1e-3), atol=1e-9)
    assert np.sum(edges <= 0.25 + 1e-12) == 13  # the fine span, then the coarse rest


def test_floor_counts_every_step_of_the_run(floor, square):
    # 10 s, 2 s period: steps at 1, 2, ..., 9 s, each held for 1 s, alternating down and up
    assert np.allclose(floor.step_times, np.arange(1.0, 10.0))
    assert [floor.steps[i].direction for i in floor.step_of] == ["down", "up"] * 4 + ["down"]
    squared = sum(floor.steps[i].ise_deg2s for i in floor.step_of)
    assert floor.rmse_deg == pytest.approx(math.sqrt(squared / 10.0))


def test_mirrored_steps_of_the_symmetric_knee_cost_the_same(floor):
    down, up = floor.steps
    assert (down.start_deg, down.target_deg) == (30.0, -30.0)
    assert up.ise_deg2s == pytest.approx(down.ise_deg2s, rel=0.01)


def test_best_command_beats_the_paper_pid_on_the_same_plant(floor, square):
    pid = square.run().metrics().rmse_deg  # 12.13 deg, most of it the moves after the steps
    assert floor.rmse_deg < pid
    assert floor.rmse_deg > 0.8 * pid  # the valve, not the PID, limits the square


def test_best_command_replayed_on_the_reference_engine_scores_the_same(floor, square):
    """The figure is the plant's, not the search's: solve_ivp under the found command."""
    step = floor.steps[0]
    result = simulate_open_loop(square.plant, step.times, step.commands,
                                start_angle=math.radians(step.start_deg),
                                mean_gauge_pressure=step.mean_gauge_pressure_bar * 1e5,
                                engine="reference", rtol=1e-8)
    error = np.degrees(result["theta"][:-1]) - step.target_deg
    ise = float(np.sum(error ** 2) * 1e-3)
    assert ise == pytest.approx(step.ise_deg2s, rel=2e-3)
    assert np.allclose(np.degrees(result["theta"]), step.angles_deg, atol=0.01)


def test_floor_refuses_other_references(tmp_path, capsys):
    sine = tmp_path / "sine.toml"
    sine.write_text('[reference]\nkind = "sine"\n')
    assert main(["floor", str(sine), "--out", str(tmp_path / "out"), "--quiet"]) == EXIT_INPUT
    message = capsys.readouterr().err
    assert "sine.toml" in message and "square" in message
    assert not (tmp_path / "out").exists()


def test_each_valve_of_a_3_3_pair_is_searched_on_its_own(square):
    valve = square.plant.valve.model_copy(update={"layout": "3/3-pair"})
    pair = square.model_copy(update={"plant": square.plant.model_copy(update={"valve": valve})})
    floor = square_floor(pair, **QUICK)
    down = floor.steps[0]
    assert down.commands.shape == (down.times.size, 2)
    # the shank goes down: the flexor vents while the extensor fills, both fully open
    assert down.commands[0, 0] == -1.0 and down.commands[0, 1] == 1.0
    assert floor.rmse_deg < pair.run().metrics().rmse_deg


def test_floor_csv_holds_each_steps_command_and_angle(floor):
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO(floor.to_csv_text())))
    down, up = floor.steps
    assert len(rows) == down.times.size
    assert [float(r["time_s"]) for r in rows] == pytest.approx(down.times.tolist())
    assert [float(r["down_command"]) for r in rows] == pytest.approx(down.commands.tolist())
    assert [float(r["up_theta_deg"]) for r in rows] == pytest.approx(up.angles_deg.tolist())
