"""Batch runner, generated kernels and the benchmark's correctness (never its speed)."""
import json

import numpy as np
import pytest

from pamsim import cli
from pamsim.controllers.pid import PIDParams
from pamsim.engine.tableau import TABLEAUS, ButcherTableau
from pamsim.params import KneeParams, MuscleParams, StartParams
from pamsim.references import GaitReference, SineReference, SquareReference
from pamsim.run.batch import simulate_batch
from pamsim.run.simulation import simulate

SHORT = dict(duration=1.0)


@pytest.mark.parametrize("name", sorted(TABLEAUS))
def test_specialised_kernel_equals_generic_stepper(name):
    """The same tableau as a plain ButcherTableau object takes the generic stepper."""
    t = TABLEAUS[name]
    generic = ButcherTableau(t.name + "-generic", t.a, t.b, t.c, t.order)
    kw = dict(duration=0.5, time_step=2.5e-4)
    a = simulate(KneeParams(), PIDParams(), SineReference(), method=name, **kw)
    b = simulate(KneeParams(), PIDParams(), SineReference(), method=generic, **kw)
    assert a.stats["method"] == name and b.stats["method"] == name + "-generic"
    np.testing.assert_allclose(a.states, b.states, rtol=1e-10, atol=1e-9)


def test_batch_equals_one_run_at_a_time():
    plants = [KneeParams(muscle=MuscleParams(viscous_friction_Ns=v)) for v in (250.0, 300.0, 350.0)]
    controllers = [PIDParams(kp_per_rad=k) for k in (6.0, 7.0, 8.0)]
    references = [SineReference(), GaitReference(), SquareReference()]
    batch = simulate_batch(plants, controllers, references, trajectories=True, **SHORT)
    assert not batch.failed.any()
    for i in range(3):
        single = simulate(plants[i], controllers[i], references[i], **SHORT)
        np.testing.assert_allclose(batch.trajectories[i], single.states, rtol=1e-12, atol=1e-12)
        m = single.metrics()
        assert batch.metrics[i] == pytest.approx([m.rmse_deg, m.mae_deg, m.nrmse_pct], rel=1e-9)


def test_batch_broadcasts_and_threads_do_not_change_the_answer():
    plants = [KneeParams(muscle=MuscleParams(viscous_friction_Ns=v)) for v in np.linspace(200, 400, 6)]
    one = simulate_batch(plants, PIDParams(), SineReference(), threads=1, **SHORT)
    two = simulate_batch(plants, PIDParams(), SineReference(), threads=2, **SHORT)
    np.testing.assert_array_equal(one.metrics, two.metrics)
    assert len(one.to_pandas()) == 6


def test_batch_reports_failed_runs_by_index():
    short_plant = KneeParams(joint={"initial_contraction": 0.05})
    batch = simulate_batch([KneeParams(), short_plant], PIDParams(),
                           SquareReference(low_deg=0.0, high_deg=40.0),
                           start=StartParams(angle_deg=0.0), duration=3.0)
    assert batch.failed.tolist() == [False, True]
    assert np.isnan(batch.metrics[1]).all() and np.isfinite(batch.metrics[0]).all()
    assert batch.messages[0].startswith("run 1: failed at t = ")
    assert "stretched" in batch.messages[0]


def test_batch_input_errors_are_clear():
    with pytest.raises(ValueError, match="plants: expected 1 or 3 items, got 2"):
        simulate_batch([KneeParams()] * 2, [PIDParams()] * 3, SineReference(), **SHORT)
    with pytest.raises(ValueError, match="share the sample rate"):
        simulate_batch(KneeParams(), [PIDParams(), PIDParams(sample_rate_hz=500.0)],
                       SineReference(), **SHORT)
    with pytest.raises(ValueError, match="run 1: cannot start at rest"):
        simulate_batch(KneeParams(), PIDParams(), SineReference(),
                       start=[StartParams(), StartParams(angle_deg=80.0)], **SHORT)


def test_bench_json_reports_agreement(capsys):
    assert cli.main(["bench", "--json", "--batch-runs", "8"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(figures) == {"speedup_vs_reference", "batch_runs_per_s", "max_angle_diff_deg"}
    assert figures["max_angle_diff_deg"] < 0.01
    assert figures["speedup_vs_reference"] > 0 and figures["batch_runs_per_s"] > 0


def test_bench_rejects_a_bad_option(capsys):
    assert cli.main(["bench", "--batch-runs", "0"]) == 2
    assert "batch-runs" in capsys.readouterr().err
