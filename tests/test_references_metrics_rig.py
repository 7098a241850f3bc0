"""References, Table II metrics and the single-muscle rig against hand-computed values."""
import math

import numpy as np
import pytest

from pamsim.metrics import max_abs_error, nrmse, rmse, tracking_metrics
from pamsim.params import RigParams
from pamsim.references import GaitReference, SineReference, SquareReference, TriangleReference
from pamsim.run.rig import paper_rig_tests, simulate_rig


def deg(values):
    return np.degrees(np.asarray(values))


# --- metrics ------------------------------------------------------------------------------

def test_metrics_hand_values():
    error = np.array([3.0, -4.0, 0.0, 5.0])
    assert rmse(error) == pytest.approx(math.sqrt((9 + 16 + 0 + 25) / 4))
    assert max_abs_error(error) == 5.0
    reference = np.array([-30.0, 0.0, 10.0, 30.0])  # span 60
    assert nrmse(error, reference) == pytest.approx(100 * math.sqrt(12.5) / 60)


def test_paper_table_ii_is_consistent_with_its_spans():
    """NRMSE = RMSE / span: the paper's rows imply spans of 60, 30, 60 and 56 deg."""
    for rmse_deg, nrmse_pct, span in ((19.21, 32.017, 60), (1.54, 5.133, 30),
                                      (3.593, 5.988, 60), (5.146, 9.193, 56)):
        assert 100 * rmse_deg / span == pytest.approx(nrmse_pct, rel=2e-3)


def test_tracking_metrics_in_degrees_and_constant_reference():
    t = np.linspace(0, 1, 101)
    reference = np.radians(30 * np.sin(2 * np.pi * t))
    m = tracking_metrics(reference, reference - np.radians(1.0))
    assert m.rmse_deg == pytest.approx(1.0) and m.mae_deg == pytest.approx(1.0)
    assert m.nrmse_pct == pytest.approx(100 / 60, rel=1e-3)
    flat = tracking_metrics(np.zeros(5), np.full(5, 0.01))
    assert flat.nrmse_pct is None and "n/a" in flat.nrmse_text()
    with pytest.raises(ValueError, match="constant reference"):
        nrmse(np.ones(3), np.zeros(3))


# --- references ---------------------------------------------------------------------------

def test_square_triangle_sine_values():
    sq, tri, sine = SquareReference(), TriangleReference(), SineReference()
    assert deg(sq.sample([0.0, 0.99, 1.0, 1.99, 2.0])) == pytest.approx([30, 30, -30, -30, 30])
    assert deg(tri.sample([0.0, 0.5, 1.0, 1.5, 2.0])) == pytest.approx([0, 15, 30, 15, 0])
    assert deg(sine.sample([0.0, 0.5, 1.0, 1.5])) == pytest.approx([0, 30, 0, -30], abs=1e-12)


def test_reference_bounds_are_checked():
    with pytest.raises(ValueError, match="must exceed low_deg"):
        SineReference(low_deg=10.0, high_deg=5.0)


def test_gait_matches_the_opensim_key_numbers():
    """PROVENANCE: flexion 3.9 deg at 0 %, 17.0 at 12 %, 2.4 at 40 %, 58.25 at 72 %."""
    gait = GaitReference(stride_s=1.0)
    samples = gait.samples_deg()
    assert samples.size == 50
    assert samples[0] == pytest.approx(3.94)
    assert samples[6] == pytest.approx(17.0, abs=0.05)
    assert samples[20] == pytest.approx(2.4, abs=0.05)
    assert samples[36] == pytest.approx(58.25, abs=0.01)
    assert np.ptp(samples) == pytest.approx(56.0, abs=0.5)
    # each sample is held for stride / 50, and the cycle repeats
    assert deg(gait.sample([0.0, 0.0199, 0.02, 0.72, 1.0, 1.72])) == pytest.approx(
        [samples[0], samples[0], samples[1], samples[36], samples[0], samples[36]])


def test_gait_shipped_equals_shared_data():
    from pathlib import Path

    shared = Path(__file__).resolve().parents[2] / "shared" / "data" / "gait" / "normal_gait.mot"
    if not shared.is_file():
        pytest.skip("../shared is not beside this checkout")
    from importlib import resources

    shipped = resources.files("pamsim").joinpath("data/normal_gait.mot").read_bytes()
    assert shipped == shared.read_bytes()


# --- rig ------------------------------------------------------------------------------------

def test_rig_lift_off_time_by_hand():
    """On the stop the volume is pi r0^2 l0 and the flow is choked until lift-off, so
    t_lift = (p_lift - p_atm) V0 / (R T mdot*) with mdot* = A C psi* P_s sqrt(2 / (R T))."""
    rig = paper_rig_tests()[0]  # 30 kg at 4 bar gauge
    m, g = rig.muscle, rig.pneumatics
    a = 3 / math.tan(m.braid_angle) ** 2
    b = 1 / math.sin(m.braid_angle) ** 2
    p_lift_gauge = rig.load_kg * rig.gravity_m_s2 / (math.pi * m.radius**2 * (a - b))
    assert p_lift_gauge + g.atmospheric_pressure < 0.528 * g.supply_pressure  # choked throughout
    psi = (2 / 2.4) ** (1 / 0.4) * math.sqrt(1.4 / 2.4)
    rt = g.gas_constant_J_kgK * g.temperature_K
    mdot = rig.valve.max_area * rig.valve.discharge_coefficient * psi * g.supply_pressure * \
        math.sqrt(2 / rt)
    v0 = math.pi * m.radius**2 * m.rest_length
    expected = p_lift_gauge * v0 / (rt * mdot)
    result = simulate_rig(rig)
    assert result.lift_off_time == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_rig_settles_where_the_static_force_holds_the_load(index):
    rig = paper_rig_tests()[index]
    m, g = rig.muscle, rig.pneumatics
    result = simulate_rig(rig.model_copy(update={"duration_s": 3.0}))
    a = 3 / math.tan(m.braid_angle) ** 2
    b = 1 / math.sin(m.braid_angle) ** 2
    p_gauge = g.supply_pressure - g.atmospheric_pressure
    weight = rig.load_kg * rig.gravity_m_s2
    eps = (1 - math.sqrt((weight / (math.pi * m.radius**2 * p_gauge) + b) / a)) / m.correction_k
    assert result.contraction[-1] == pytest.approx(eps, rel=1e-3)
    assert result.pressure[-1] == pytest.approx(g.supply_pressure, rel=1e-4)
    assert np.all(np.diff(result.time) > 0)
    assert np.all(result.contraction >= 0.0)


def test_rig_too_heavy_never_lifts():
    result = simulate_rig(RigParams(load_kg=500.0, duration_s=0.5))
    assert result.lift_off_time is None
    assert np.all(result.contraction == 0.0)
