"""The joint's reach at full supply, for every static law ``pamsim fit-static`` fits.

:func:`pamsim.checks.diagnostics.reachable_range` evaluates each muscle's own static law at the
supply's gauge pressure. Here the limit is found independently: the vectorised laws of
:mod:`pamsim.laws.static_models` (not the compiled ones the plant runs), the torque
balance of paper Eq. 7 at rest written out, and a dense grid of angles instead of a root
finder. A law that is not proportional to pressure (a threshold stress, a
pressure-dependent k) must not shrink the range to nothing, as evaluating it at 1 Pa did.
"""
from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest

from pamsim.checks.diagnostics import reachable_range, reference_warnings
from pamsim.cli import main
from pamsim.laws.static_models import STATIC_LAWS
from pamsim.params import KneeParams, MuscleParams
from pamsim.scenarios import Scenario

#: Coefficients of each law: the tondu-lopez-pressure-k set is what pamsim fit-static fits
#: to the shipped Festo DMSP-20-300 force map; the others make each law differ from
#: Tondu-Lopez (a threshold or an elastic stress) so that none is proportional to pressure
#: except the two that are.
MUSCLES = {
    "tondu-lopez": MuscleParams(),
    "chou-hannaford": MuscleParams(static_law="chou-hannaford", braid_angle_deg=22.0),
    "tondu-lopez-elastic": MuscleParams(static_law="tondu-lopez-elastic", elastic_stress_bar=0.5,
                                        elastic_stress_slope_bar=2.0),
    "tondu-lopez-pressure-k": MuscleParams(
        static_law="tondu-lopez-pressure-k", braid_angle_deg=25.132332039691445,
        correction_k=1.3776054625804328, correction_k_excess=13.830183875410299,
        correction_pressure_bar=1.0238193956937116, threshold_stress_bar=1.247243711745544),
    "reynolds": MuscleParams(static_law="reynolds", force_stress_bar=-0.8, force_gain=14.0,
                             stiffness_stress_bar=2.0, stiffness_gain=59.0),
}
GRID_STEP_DEG = 5e-4


def test_every_law_fit_static_fits_is_covered():
    assert set(MUSCLES) == set(STATIC_LAWS)


def _hand_limit(plant: KneeParams, direction: int) -> float:
    """Farthest angle [deg] the joint holds, from the vectorised laws on a dense grid."""
    j, g = plant.joint, plant.pneumatics
    supply = g.supply_pressure - g.atmospheric_pressure
    theta = direction * np.radians(np.arange(0.0, 90.0 + GRID_STEP_DEG, GRID_STEP_DEG))
    (flexor, extensor) = plant.muscles

    def force(muscle, pressure, eps):
        law = STATIC_LAWS[muscle.static_law]
        return law.function(np.full_like(eps, pressure), eps, muscle.radius,
                            *muscle.law_coefficients())

    eps1 = j.initial_contraction + j.pulley_radius * theta / flexor.rest_length
    eps2 = j.initial_contraction - j.pulley_radius * theta / extensor.rest_length
    p1, p2 = (supply, 0.0) if direction > 0 else (0.0, supply)
    torque = ((force(flexor, p1, eps1) - force(extensor, p2, eps2)) * j.pulley_radius
              + j.external_torque_Nm
              - (0.5 * j.shank_mass_kg + j.payload_kg) * j.gravity_m_s2 * j.shank_length_m
              * np.sin(theta))
    lengthened = eps2 if direction > 0 else eps1
    fails = (direction * torque < 0.0) | (lengthened < 0.0)
    first = int(np.argmax(fails)) if fails.any() else theta.size - 1
    return math.degrees(theta[max(first - 1, 0)])


@pytest.mark.parametrize("law", sorted(MUSCLES))
@pytest.mark.parametrize("joint", [{}, {"payload_kg": 0.5, "external_torque_Nm": 0.3}],
                         ids=["unloaded", "loaded"])
def test_reach_of_each_law_matches_the_torque_balance_by_hand(law, joint):
    plant = KneeParams(muscle=MUSCLES[law], joint=joint)
    low, high = (math.degrees(a) for a in reachable_range(plant))
    assert high == pytest.approx(_hand_limit(plant, +1), abs=2 * GRID_STEP_DEG)
    assert low == pytest.approx(_hand_limit(plant, -1), abs=2 * GRID_STEP_DEG)
    assert low < -10.0 and high > 10.0  # a real range, not the 1 Pa extrapolation's 0


def test_an_external_torque_shifts_the_range():
    """A torque raising theta lets the joint hold higher and not as low."""
    free = reachable_range(KneeParams())
    pushed = reachable_range(KneeParams(joint={"external_torque_Nm": 0.5}))
    assert pushed[1] > free[1] and pushed[0] > free[0]


def test_different_flexor_and_extensor_each_count():
    """A flexor that goes slack sooner (larger k) limits only the raising side."""
    plant = KneeParams(flexor={"correction_k": 2.0})
    low, high = reachable_range(plant)
    symmetric_low, symmetric_high = reachable_range(KneeParams())
    assert high < symmetric_high and low == pytest.approx(symmetric_low, abs=1e-9)
    assert math.degrees(high) == pytest.approx(_hand_limit(plant, +1), abs=2 * GRID_STEP_DEG)


def test_the_fitted_pressure_k_muscle_in_a_gait_scenario_warns_with_its_own_range():
    """The muscle fit-static writes, pasted into the gait scenario: the warning names the
    range its law holds (about +-39 deg: the threshold stress and the larger k at low
    pressure cost reach), not -0.0 .. 0.0 deg."""
    scenario = Scenario(plant={"muscle": MUSCLES["tondu-lopez-pressure-k"]},
                        reference={"kind": "gait"})
    low, high = (math.degrees(a) for a in reachable_range(scenario.plant))
    (warning,) = reference_warnings(scenario)
    assert f"holds {low:.1f} .. {high:.1f} deg" in warning and "-0.0 .. 0.0" not in warning
    assert "tondu-lopez-pressure-k law" in warning
    assert 30.0 < high < 50.0


def test_check_prints_the_range_of_the_pasted_muscle(tmp_path):
    path = tmp_path / "gait.toml"
    m = MUSCLES["tondu-lopez-pressure-k"]
    path.write_text(
        '[reference]\nkind = "gait"\n[plant.muscle]\nstatic_law = "tondu-lopez-pressure-k"\n'
        f"braid_angle_deg = {m.braid_angle_deg!r}\ncorrection_k = {m.correction_k!r}\n"
        f"correction_k_excess = {m.correction_k_excess!r}\n"
        f"correction_pressure_bar = {m.correction_pressure_bar!r}\n"
        f"threshold_stress_bar = {m.threshold_stress_bar!r}\n", encoding="utf-8")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert main(["check", str(path)]) == 0
    high = math.degrees(reachable_range(KneeParams(muscle=m))[1])
    assert f"holds {-high:.1f} .. {high:.1f} deg" in err.getvalue()
