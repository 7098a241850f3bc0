"""Every static law that fit-static fits drives the knee and the rig.

The compiled forms agree with the vectorised laws the fit evaluates; a law fitted
to a shipped Festo map, written by ``pamsim fit-static`` as a ``[plant.muscle]``
table, loads into a scenario and gives the plants the fitted forces; a law that
contains Tondu-Lopez, at its Tondu-Lopez point, runs the knee as Tondu-Lopez does.
"""
from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest

from pamsim import KneeParams, PIDParams, SineReference, simulate
from pamsim.cli import main
from pamsim.identify import FESTO_DMSP_10_250_RADIUS, festo_dmsp_10_250, fit_all_static, fit_static
from pamsim.laws.static_models import STATIC_LAWS
from pamsim.params import BAR, MuscleParams, RigParams
from pamsim.plants import knee, muscle
from pamsim.plants import rig as rig_plant
from pamsim.run.rig import rest_state
from pamsim.run.simulation import equilibrium_state
from pamsim.scenarios import ConfigError, parse_scenario
from ulps import assert_within_ulps

P_GRID = np.array([-0.5, 0.0, 0.3, 1.0, 2.5, 4.0, 6.5]) * BAR
EPS_GRID = np.array([-0.02, 0.0, 0.05, 0.12, 0.2, 0.26, 0.31, 0.5])


@pytest.fixture(scope="module")
def dmsp10_fits():
    return {fit.model: fit for fit in fit_all_static(festo_dmsp_10_250(), FESTO_DMSP_10_250_RADIUS)}


def plant_forces(muscle_params: MuscleParams, p_gauge, eps) -> np.ndarray:
    """The plants' compiled static force of one packed muscle block, over a grid."""
    p = np.zeros(len(muscle.MUSCLE))
    muscle.MUSCLE.fill(p, muscle_params)
    muscle.derive_muscle(p, 0)
    return np.array([[muscle.static_force(p, 0, float(pg), float(e)) for e in eps]
                     for pg in p_gauge])


def test_compiled_laws_equal_the_vectorised_laws(dmsp10_fits):
    """On pressures and contractions that include slack and sub-atmospheric points. Two
    code paths (numba against numpy): the compiled one may fuse multiply-adds, and the
    pressure-dependent k uses exp, whose numpy and libm forms may differ in the last
    bit, so they agree to 4 ulps of the largest force on the grid, slack points exactly."""
    for name, fit in dmsp10_fits.items():
        m = MuscleParams(**fit.muscle_fields(0.25))
        expected = fit.law.force(P_GRID[:, None], EPS_GRID[None, :], fit.parameters, fit.radius)
        got = plant_forces(m, P_GRID, EPS_GRID)
        assert np.any(expected == 0.0) and np.any(expected > 0.0), name
        assert_within_ulps(got, expected, ulps=4, err_msg=name)


def test_fitted_coefficients_round_trip_through_muscle_params(dmsp10_fits):
    for name, fit in dmsp10_fits.items():
        m = MuscleParams(**fit.muscle_fields(0.25))
        assert m.static_law == name
        np.testing.assert_allclose(m.law_coefficients(), fit.parameters, rtol=1e-15)


def test_fit_static_writes_a_muscle_table_a_knee_scenario_loads(tmp_path, capsys):
    out = tmp_path / "fit"
    fs = festo_dmsp_10_250()
    csv = resources.files("pamsim").joinpath("data/festo_dmsp_10_250_force_map.csv")
    assert main(["fit-static", str(csv), "--radius-mm", "5", "--out", str(out),
                 "--model", "tondu-lopez-pressure-k"]) == 0
    assert "muscle.toml" in capsys.readouterr().out
    table = (out / "muscle.toml").read_text()
    assert "[plant.muscle]" in table and 'static_law = "tondu-lopez-pressure-k"' in table
    scenario = parse_scenario(table +
                              "[plant.joint]\ninitial_contraction = 0.05\n")
    m = scenario.plant.muscle
    fit = fit_static(fs, "tondu-lopez-pressure-k", FESTO_DMSP_10_250_RADIUS)
    np.testing.assert_allclose(m.law_coefficients(), fit.parameters, rtol=1e-12)
    assert m.rest_length_m == 0.25 and m.radius_mm == 5.0


def test_stray_coefficient_is_an_error_naming_the_field():
    with pytest.raises(ConfigError, match="threshold_stress_bar: not a coefficient of "
                                          "static_law 'tondu-lopez'"):
        parse_scenario("[plant.muscle]\nthreshold_stress_bar = 0.5\n", "stray.toml")


def test_law_at_its_tondu_lopez_point_runs_the_knee_as_tondu_lopez():
    plain = KneeParams()
    general = KneeParams(muscle={"static_law": "tondu-lopez-pressure-k"})
    elastic = KneeParams(muscle={"static_law": "tondu-lopez-elastic"})
    reference = simulate(plain, PIDParams(), SineReference(), duration=2.0)
    for other in (general, elastic):
        run = simulate(other, PIDParams(), SineReference(), duration=2.0)
        np.testing.assert_allclose(run["theta"], reference["theta"], rtol=0, atol=1e-11)


def test_knee_with_a_fitted_festo_law_starts_at_rest_and_tracks(dmsp10_fits):
    """The DMSP-10-250's best law (a threshold stress: not proportional to pressure) in both
    muscles: the start balances gravity at 20 deg, numerically, and the PID tracks a sine."""
    fields = dmsp10_fits["tondu-lopez-pressure-k"].muscle_fields(0.25)
    plant = KneeParams(muscle=fields, joint={"initial_contraction": 0.08})
    theta = math.radians(20.0)
    x0 = equilibrium_state(plant, theta, 2.5 * BAR)
    p = knee.pack(plant)
    dx = knee.rhs(0.0, x0, 0.0, p)
    assert abs(dx[knee.OMEGA]) < 1e-9  # rad/s^2: at rest
    assert x0[knee.P_FLEXOR] + x0[knee.P_EXTENSOR] == pytest.approx(2 * (2.5 * BAR + 1e5))
    run = simulate(plant, PIDParams(), SineReference(low_deg=-15, high_deg=15), duration=4.0)
    assert run.metrics().nrmse_pct < 10.0


@pytest.mark.parametrize("name", sorted(STATIC_LAWS))
def test_rig_rests_where_each_fitted_law_holds_the_load(dmsp10_fits, name):
    fields = dmsp10_fits[name].muscle_fields(0.25)
    rig = RigParams(load_kg=3.0, muscle=fields)
    x = rest_state(rig, 4.0 * BAR)
    p = rig_plant.pack(rig)
    force = muscle.static_force(p, rig_plant.BASE, 4.0 * BAR, x[rig_plant.EPS])
    assert x[rig_plant.EPS] > 0.0
    assert force == pytest.approx(3.0 * 9.81, rel=1e-9)
