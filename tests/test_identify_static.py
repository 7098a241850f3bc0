"""Static force laws for fitting, force-map checks, fitting with holdout, ``pamsim fit-static``.

The measured map is the Festo DMSP-20-300 force map of M. Martens, I. Boblan,
"Modeling the Static Force of a Festo Pneumatic Muscle Actuator: A New Approach
and a Comparison to Existing Models", Actuators 6(4), 33, 2017,
doi:10.3390/act6040033, Appendix A1 (CC BY 4.0), read from pamsim's shipped copy
through importlib.resources.
"""
from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from pamsim.cli import EXIT_INPUT, main
from pamsim.identify import (
    FESTO_DMSP_20_300_RADIUS,
    festo_dmsp_20_300,
    fit_all_static,
    fit_static,
    force_map_from_arrays,
    read_force_map,
    split_by_pressure,
)
from pamsim.identify.cli import parse_holdout_pressures
from pamsim.identify.static import score
from pamsim.laws.muscle import chou_hannaford_force, tondu_lopez_force
from pamsim.laws.static_models import (
    STATIC_LAWS,
    chou_hannaford,
    get_law,
    reynolds,
    tondu_lopez,
    tondu_lopez_elastic,
    tondu_lopez_pressure_k,
)
from ulps import assert_within_ulps

DEG = math.pi / 180.0
BAR = 1.0e5
R0 = 0.01  # m
AREA = math.pi * R0**2  # 3.14159e-4 m^2
ALPHA30 = 30.0 * DEG    # a = 3 / tan^2 30 = 9, b = 1 / sin^2 30 = 4: round numbers by hand
RICHER = ("tondu-lopez-elastic", "tondu-lopez-pressure-k", "reynolds")
HEADER = "muscle,L_nominal_m,L_m,p_gauge_Pa,F_N,note\n"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def shipped_csv():
    return resources.as_file(
        resources.files("pamsim").joinpath("data/festo_dmsp_20_300_force_map.csv"))


@pytest.fixture(scope="module")
def festo():
    return festo_dmsp_20_300()


@pytest.fixture(scope="module")
def festo_fits(festo):
    return fit_all_static(festo, FESTO_DMSP_20_300_RADIUS)


@pytest.fixture(scope="module")
def festo_holdout_fits(festo):
    return fit_all_static(festo, FESTO_DMSP_20_300_RADIUS,
                          holdout_pressures=[1.5 * BAR, 3.5 * BAR, 5.5 * BAR])


# =========================================================================== laws by hand
class TestLawsByHand:
    def test_chou_hannaford(self):
        # alpha0 = 30 deg: a = 9, b = 4. eps = 0: 5 pi r0^2 p = 5 * pi * 1e-4 * 2e5 = 100 pi N
        assert chou_hannaford(2e5, 0.0, R0, ALPHA30) == pytest.approx(100.0 * math.pi, rel=1e-12)
        # eps = 0.1: 9 * 0.81 - 4 = 3.29 -> 3.29 * 20 pi = 65.8 pi N
        assert chou_hannaford(2e5, 0.1, R0, ALPHA30) == pytest.approx(65.8 * math.pi, rel=1e-12)

    def test_chou_hannaford_slack(self):
        # eps_max = 1 - sqrt(b / a) = 1/3; past the second root 5/3 the quadratic rises again
        assert chou_hannaford(2e5, 1.0 / 3.0 - 1e-6, R0, ALPHA30) > 0.0
        for eps in (1.0 / 3.0 + 1e-9, 0.5, 1.0, 1.8, 3.0):
            assert chou_hannaford(2e5, eps, R0, ALPHA30) == 0.0

    def test_tondu_lopez(self):
        # k = 1.5, eps = 0.1: 9 * 0.85^2 - 4 = 2.5025 -> 2.5025 * pi * 1e-4 * 2e5 = 50.05 pi N
        assert tondu_lopez(2e5, 0.1, R0, ALPHA30, 1.5) == pytest.approx(50.05 * math.pi, rel=1e-12)
        # the paper's Fig. 5 numbers: alpha0 = 20 deg, k = 1.3, eps = 0.1, p = 3 bar, r0 = 10 mm
        # a = 22.64590, b = 8.54863, a * 0.87^2 - b = 8.59205 -> 94.24778 * 8.59205 = 809.78 N
        assert tondu_lopez(3e5, 0.1, R0, 20.0 * DEG, 1.3) == pytest.approx(809.78, rel=1e-5)
        # slack from eps_max = (1 - 2/3) / 1.5 = 2/9 on
        assert tondu_lopez(2e5, 2.0 / 9.0 + 1e-9, R0, ALPHA30, 1.5) == 0.0

    def test_tondu_lopez_elastic(self):
        # stress = 2e5 * 2.5025 - (1e5 + 1e6 * 0.1) = 300500 Pa -> 30.05 pi N
        force = tondu_lopez_elastic(2e5, 0.1, R0, ALPHA30, 1.5, 1e5, 1e6)
        assert force == pytest.approx(30.05 * math.pi, rel=1e-12)
        # below the threshold pressure (s0 + s1 eps) / shape = 2e5 / 2.5025 = 79920 Pa: slack
        assert tondu_lopez_elastic(7.9e4, 0.1, R0, ALPHA30, 1.5, 1e5, 1e6) == 0.0
        assert tondu_lopez_elastic(8.0e4, 0.1, R0, ALPHA30, 1.5, 1e5, 1e6) > 0.0

    def test_tondu_lopez_pressure_k(self):
        # k_inf = 1, dk = e/2, p_k = p = 2e5: k = 1 + (e/2) e^-1 = 1.5 -> shape 2.5025
        # stress = 2e5 * 2.5025 - 1e5 = 400500 Pa -> 40.05 pi N
        force = tondu_lopez_pressure_k(2e5, 0.1, R0, ALPHA30, 1.0, math.e / 2.0, 2e5, 1e5)
        assert force == pytest.approx(40.05 * math.pi, rel=1e-12)
        # far above p_k, k -> k_inf: Tondu-Lopez with k_inf minus the threshold
        high = tondu_lopez_pressure_k(6e5, 0.1, R0, ALPHA30, 1.5, 3.0, 1e3, 1e5)
        assert high == pytest.approx(tondu_lopez(6e5, 0.1, R0, ALPHA30, 1.5) - AREA * 1e5,
                                     rel=1e-12)

    def test_tondu_lopez_pressure_k_slacks_earlier_at_low_pressure(self):
        # k(0.5 bar) = 1 + 2 e^-0.5 = 2.2131 -> eps_max = (1/3) / 2.2131 = 0.1506
        args = (R0, ALPHA30, 1.0, 2.0, 1e5, 0.0)
        assert tondu_lopez_pressure_k(0.5e5, 0.150, *args) > 0.0
        assert tondu_lopez_pressure_k(0.5e5, 0.151, *args) == 0.0
        assert tondu_lopez_pressure_k(6e5, 0.151, *args) > 0.0

    def test_reynolds(self):
        # (-1e5 + 5 * 2e5) - (1e6 + 20 * 2e5) * 0.1 = 9e5 - 5e5 = 4e5 Pa -> 40 pi N
        assert reynolds(2e5, 0.1, R0, -1e5, 5.0, 1e6, 20.0) == pytest.approx(40.0 * math.pi,
                                                                            rel=1e-12)
        # zero crossing at eps = 9e5 / 5e6 = 0.18, slack beyond
        assert reynolds(2e5, 0.1801, R0, -1e5, 5.0, 1e6, 20.0) == 0.0

    @pytest.mark.parametrize("name", list(STATIC_LAWS))
    def test_zero_at_nonpositive_pressure_and_never_negative(self, name):
        law = get_law(name)
        rng = np.random.default_rng(3)
        p = rng.uniform(-1e5, 8e5, 500)
        eps = rng.uniform(-0.1, 1.5, 500)
        for start in law.starts:
            force = law.force(p, eps, start, R0)
            assert np.all(force >= 0.0)
            assert np.all(force[p <= 0.0] == 0.0)

    @pytest.mark.parametrize("name", list(STATIC_LAWS))
    def test_nan_is_not_hidden(self, name):
        law = get_law(name)
        assert np.isnan(law.force(np.nan, 0.1, law.starts[0], R0))

    def test_vectorised_broadcast(self):
        force = tondu_lopez(np.array([[1e5], [2e5]]), np.array([0.0, 0.1, 0.2]), R0, ALPHA30, 1.5)
        assert force.shape == (2, 3)
        assert force[1, 1] == pytest.approx(50.05 * math.pi, rel=1e-12)


class TestAgreeWithSimulatorLaw:
    """The fitted Tondu-Lopez and Chou-Hannaford are the law the simulator runs: the same
    operations, numpy against numba, so within 4 ulps of the largest force (the compiled
    path may fuse multiply-adds on one CPU and not on another), slack points exactly."""

    GRID_P = np.concatenate([[-2e5, -1.0, 0.0], np.linspace(1e3, 9e5, 37)])
    GRID_EPS = np.concatenate([np.linspace(-0.2, 0.7, 61), [0.2966128, 1.0, 1.5, 2.0]])

    @pytest.mark.parametrize("radius,deg,k", [(0.01, 20.0, 1.3), (0.007, 20.0, 1.3),
                                              (0.005, 33.0, 0.8), (0.02, 12.0, 2.4)])
    def test_tondu_lopez_equals_muscle(self, radius, deg, k):
        p, eps = np.meshgrid(self.GRID_P, self.GRID_EPS)
        ours = tondu_lopez(p, eps, radius, deg * DEG, k)
        simulator = np.vectorize(tondu_lopez_force)(p, eps, radius, deg * DEG, k)
        assert_within_ulps(ours, simulator, ulps=4)
        assert np.count_nonzero(ours) > 0.2 * ours.size  # the grid covers pulling and slack

    @pytest.mark.parametrize("deg", [15.0, 20.0, 30.0, 45.0])
    def test_chou_hannaford_equals_muscle(self, deg):
        p, eps = np.meshgrid(self.GRID_P, self.GRID_EPS)
        assert_within_ulps(chou_hannaford(p, eps, R0, deg * DEG),
                           np.vectorize(chou_hannaford_force)(p, eps, R0, deg * DEG), ulps=4)

    def test_registry_entries_are_these_laws(self):
        p, eps = 3e5, np.linspace(0, 0.3, 31)
        np.testing.assert_array_equal(STATIC_LAWS["tondu-lopez"].force(p, eps, (0.4, 1.3), R0),
                                      tondu_lopez(p, eps, R0, 0.4, 1.3))
        np.testing.assert_array_equal(STATIC_LAWS["chou-hannaford"].force(p, eps, (0.4,), R0),
                                      tondu_lopez(p, eps, R0, 0.4, 1.0))


class TestRegistry:
    @pytest.mark.parametrize("name", list(STATIC_LAWS))
    def test_entry_is_complete(self, name):
        law = get_law(name)
        assert law.name == name and law.title and law.references
        assert "References" in law.function.__doc__
        for parameter in law.parameters:
            assert parameter.unit and parameter.doc and parameter.lower < parameter.upper
        for start in law.starts:
            assert np.all(law.lower <= start) and np.all(np.asarray(start) <= law.upper)

    def test_more_than_the_papers_law(self):
        assert {"tondu-lopez", "chou-hannaford"} < set(STATIC_LAWS)
        assert len(STATIC_LAWS) >= 3
        assert get_law("tondu-lopez").n_parameters == 2
        assert get_law("chou-hannaford").n_parameters == 1

    def test_own_generalisations_say_so(self):
        for name in ("tondu-lopez-elastic", "tondu-lopez-pressure-k"):
            assert "pamsim's generalisation" in get_law(name).references
            assert "pamsim's own generalisation" in " ".join(get_law(name).function.__doc__.split())

    @pytest.mark.parametrize("name", ["tondu-lopez-elastic", "tondu-lopez-pressure-k"])
    def test_nested_laws_contain_tondu_lopez(self, name):
        law = get_law(name)
        p, eps = np.meshgrid(np.linspace(-1e5, 7e5, 17), np.linspace(-0.1, 0.6, 29))
        np.testing.assert_allclose(law.force(p, eps, law.from_tondu_lopez(0.45, 1.6), R0),
                                   tondu_lopez(p, eps, R0, 0.45, 1.6), rtol=1e-13, atol=1e-12)

    def test_unknown_law(self):
        with pytest.raises(ValueError, match="unknown static law 'hill'.*tondu-lopez"):
            get_law("hill")

    def test_wrong_parameter_count(self):
        with pytest.raises(ValueError, match="takes 2 parameters"):
            get_law("tondu-lopez").force(1e5, 0.1, (0.4,), R0)


# =========================================================================== fitting
TRUTH = {
    "chou-hannaford": (24.0 * DEG,),
    "tondu-lopez": (22.0 * DEG, 1.35),
    "tondu-lopez-elastic": (25.0 * DEG, 0.9, 2.5e5, 5.0e6),
    "tondu-lopez-pressure-k": (25.0 * DEG, 1.4, 10.0, 1.2e5, 1.3e5),
    "reynolds": (-2.5e5, 8.0, 9.0e6, 18.0),
}


def synthetic_map(name: str, noise: float, seed: int = 1):
    """A 14 x 10 grid (0.5..7 bar, -2..30 % contraction) of one law, noise on pulling points."""
    pressure, contraction = np.meshgrid(np.linspace(0.5e5, 7e5, 14), np.linspace(-0.02, 0.3, 10))
    pressure, contraction = pressure.ravel(), contraction.ravel()
    force = get_law(name).force(pressure, contraction, TRUTH[name], R0)
    rng = np.random.default_rng(seed)
    noisy = np.where(force > 0.0, force + noise * force.max() * rng.standard_normal(force.size),
                     0.0)
    return force_map_from_arrays(0.3 * (1.0 - contraction), 0.3, pressure,
                                 np.maximum(noisy, 0.0), source=f"synthetic {name}")


class TestRecovery:
    @pytest.mark.parametrize("name", list(TRUTH))
    def test_exact_data_gives_exact_parameters(self, name):
        fit = fit_static(synthetic_map(name, noise=0.0), name, R0)
        np.testing.assert_allclose(fit.parameters, TRUTH[name], rtol=1e-5)
        assert fit.in_sample.nrmse_pct < 1e-5

    @pytest.mark.parametrize("name", list(TRUTH))
    def test_noisy_data(self, name):
        force_map = synthetic_map(name, noise=1e-3)
        fit = fit_static(force_map, name, R0)
        np.testing.assert_allclose(fit.parameters, TRUTH[name], rtol=3e-2)
        # the residual is the noise: 0.1 % of the largest force, a little less for slack points
        assert 0.03 < fit.in_sample.nrmse_pct < 0.1
        assert fit.success and not fit.at_bounds

    @pytest.mark.parametrize("name", ["tondu-lopez-elastic", "tondu-lopez-pressure-k"])
    def test_law_containing_tondu_lopez_fits_its_data_as_well(self, name):
        force_map = synthetic_map("tondu-lopez", noise=1e-3)
        base = fit_static(force_map, "tondu-lopez", R0)
        assert fit_static(force_map, name, R0).in_sample.rmse_N <= base.in_sample.rmse_N * 1.000001


class TestFestoMap:
    """Martens & Boblan 2017 (Actuators 6(4) 33, CC BY 4.0): DMSP-20-300, r0 = 10 mm."""

    def test_shipped_map(self, festo):
        assert len(festo) == 126
        assert festo.pressure_levels.size == 21
        assert festo.nominal_length == 0.300
        assert festo.force_range == pytest.approx(1653.5)
        provenance = resources.files("pamsim").joinpath("data/festo_dmsp_20_300.PROVENANCE.txt")
        text = provenance.read_text(encoding="utf-8")
        assert "Martens" in text and "10.3390/act6040033" in text and "CC BY 4.0" in text

    def test_shipped_copy_is_the_shared_file(self):
        shared = Path(__file__).resolve().parents[2] / "shared/data/festo-dmsp-20-300/force_map.csv"
        if not shared.exists():
            pytest.skip("the shared data folder is not next to this checkout")
        with shipped_csv() as path:
            assert path.read_bytes() == shared.read_bytes()

    def test_tondu_lopez_leaves_about_six_percent(self, festo_fits):
        fit = next(f for f in festo_fits if f.model == "tondu-lopez")
        assert 5.0 < fit.in_sample.nrmse_pct < 7.0
        assert 20.0 < fit.params["braid_angle"] / DEG < 35.0

    def test_best_richer_law_within_three_percent(self, festo_fits):
        best = festo_fits[0]
        assert best.model in RICHER
        assert best.in_sample.nrmse_pct <= 3.0
        tondu_lopez_nrmse = next(f for f in festo_fits
                                 if f.model == "tondu-lopez").in_sample.nrmse_pct
        for fit in festo_fits:
            if fit.model in RICHER:
                assert fit.in_sample.nrmse_pct < 0.5 * tondu_lopez_nrmse

    def test_ranked_best_first(self, festo_fits):
        scores = [fit.in_sample.nrmse_pct for fit in festo_fits]
        assert scores == sorted(scores)
        assert [fit.model for fit in festo_fits].count("tondu-lopez") == 1
        assert len(festo_fits) == len(STATIC_LAWS)

    def test_slack_points_predicted_slack(self, festo, festo_fits):
        best = festo_fits[0]
        slack = festo.force == 0.0
        assert best.in_sample.slack_points == np.count_nonzero(slack) == 66
        predicted = best.predict(festo.p_gauge[slack], festo.contraction[slack])
        assert np.count_nonzero(predicted) <= 3          # nearly every slack point exactly 0
        assert best.in_sample.slack_max_N == pytest.approx(np.max(predicted))
        assert best.in_sample.slack_max_N < 0.01 * festo.force_range

    def test_scores_recomputed_by_hand(self, festo, festo_fits):
        for fit in festo_fits:
            error = fit.predict(festo.p_gauge, festo.contraction) - festo.force
            rmse = math.sqrt(float(np.mean(error**2)))
            assert fit.in_sample.rmse_N == pytest.approx(rmse, rel=1e-12)
            assert fit.in_sample.nrmse_pct == pytest.approx(100 * rmse / 1653.5, rel=1e-12)
            assert fit.in_sample.n_points == 126


class TestHoldout:
    def test_selects_nearest_levels(self, festo):
        train, test, levels = split_by_pressure(festo, [1.5 * BAR, 3.5 * BAR, 5.5 * BAR])
        assert levels == (146250.0, 343750.0, 525000.0)
        assert len(test) == 18 and len(train) == 108
        assert set(np.unique(test.p_gauge)) == set(levels)
        assert not set(np.unique(train.p_gauge)) & set(levels)

    def test_scores_only_held_out_points(self, festo, festo_holdout_fits):
        held = np.isin(festo.p_gauge, [146250.0, 343750.0, 525000.0])
        for fit in festo_holdout_fits:
            assert fit.holdout.n_points == 18 and fit.in_sample.n_points == 108
            error = fit.predict(festo.p_gauge[held], festo.contraction[held]) - festo.force[held]
            rmse = math.sqrt(float(np.mean(error**2)))
            assert fit.holdout.rmse_N == pytest.approx(rmse, rel=1e-12)
            assert fit.holdout.nrmse_pct == pytest.approx(100 * rmse / festo.force_range,
                                                          rel=1e-12)

    def test_fitted_without_the_held_out_points(self, festo, festo_holdout_fits):
        train = festo.select(~np.isin(festo.p_gauge, [146250.0, 343750.0, 525000.0]))
        for fit in festo_holdout_fits:
            alone = fit_static(train, fit.model, FESTO_DMSP_20_300_RADIUS)
            np.testing.assert_allclose(alone.parameters, fit.parameters, rtol=1e-9)

    def test_holdout_no_better_than_in_sample(self, festo_fits, festo_holdout_fits):
        in_sample = {fit.model: fit.in_sample.nrmse_pct for fit in festo_fits}
        for fit in festo_holdout_fits:
            assert fit.holdout.nrmse_pct > 0.8 * in_sample[fit.model]
        assert festo_holdout_fits[0].holdout.nrmse_pct <= 3.0
        scores = [fit.holdout.nrmse_pct for fit in festo_holdout_fits]
        assert scores == sorted(scores)

    def test_extrapolating_to_the_highest_pressures(self, festo, festo_fits):
        fit = fit_static(festo, festo_fits[0].model, FESTO_DMSP_20_300_RADIUS,
                         holdout_pressures=[6.0 * BAR, 6.75 * BAR])
        assert fit.holdout.nrmse_pct <= 4.0

    @pytest.mark.parametrize("pressures,message", [
        ([10.0 * BAR], "no pressure of .* within 0.25 bar"),
        ([1.45 * BAR, 1.47 * BAR], "already selects"),
        ([], "none given"),
    ])
    def test_bad_holdout(self, festo, pressures, message):
        with pytest.raises(ValueError, match=message):
            split_by_pressure(festo, pressures)

    def test_cannot_hold_out_everything(self):
        force_map = synthetic_map("tondu-lopez", noise=0.0)
        with pytest.raises(ValueError, match="none is left to fit on"):
            split_by_pressure(force_map, list(force_map.pressure_levels))

    def test_too_few_points_left(self):
        force_map = force_map_from_arrays([0.29, 0.28, 0.29, 0.28], 0.3, [1e5, 1e5, 3e5, 3e5],
                                          [100.0, 50.0, 400.0, 200.0])
        with pytest.raises(ValueError, match="only 2 points are left"):
            fit_static(force_map, "tondu-lopez", R0, holdout_pressures=[3e5])

    def test_parse_option(self):
        assert parse_holdout_pressures("1.5, 3.5,5.5") == [1.5e5, 3.5e5, 5.5e5]
        for text in ("1.5,,3", "abc", "nan", "1.5;3.5"):
            with pytest.raises(ValueError, match="--holdout-pressures"):
                parse_holdout_pressures(text)


def test_score_needs_points_and_a_range():
    with pytest.raises(ValueError, match="no points"):
        score(np.array([]), np.array([]), 1.0)
    with pytest.raises(ValueError, match="positive force range"):
        score(np.array([1.0]), np.array([1.0]), 0.0)


def test_radius_is_checked(festo):
    for radius in (0.0, -0.01, 0.5, math.nan):
        with pytest.raises(ValueError, match="radius must be in"):
            fit_static(festo, "tondu-lopez", radius)


# =========================================================================== data checks
GOOD_ROWS = (  # L_m, p_gauge_Pa, F_N: a small monotonic map, 3 lengths x 3 pressures
    (0.296, 100000, 150.0), (0.282, 100000, 20.0), (0.267, 100000, 0.0),
    (0.296, 300000, 700.0), (0.282, 300000, 380.0), (0.267, 300000, 220.0),
    (0.296, 600000, 1460.0), (0.282, 600000, 1004.0), (0.267, 600000, 714.8),
)


def write_map(tmp_path: Path, rows=GOOD_ROWS, nominal="0.300", header=HEADER,
              name="map.csv") -> Path:
    lines = [header]
    for length, pressure, force in rows:
        lines.append(f"DMSP-20-300,{nominal},{length},{pressure},{force},x\n")
    path = tmp_path / name
    path.write_text("".join(lines), encoding="utf-8")
    return path


def replace(rows, index, position, value):
    rows = [list(row) for row in rows]
    rows[index][position] = value
    return rows


class TestForceMapChecks:
    def test_good_map_any_order_extra_columns_blank_lines(self, tmp_path):
        path = write_map(tmp_path, rows=GOOD_ROWS[::-1])
        path.write_text("\ufeff" + path.read_text() + "\n\n", encoding="utf-8")
        force_map = read_force_map(path)
        assert len(force_map) == 9
        assert force_map.nominal_length == 0.3
        np.testing.assert_allclose(np.sort(force_map.contraction),
                                   np.sort(np.repeat([0.004 / 0.3, 0.018 / 0.3, 0.033 / 0.3], 3)))
        assert list(force_map.lines) == list(range(2, 11))
        with pytest.raises(ValueError):
            force_map.force[0] = 1.0  # read-only

    def test_missing_column(self, tmp_path):
        path = write_map(tmp_path, header="muscle,L_nominal_m,L_m,p_gauge_Pa,Force,note\n")
        with pytest.raises(ValueError, match=r"missing column 'F_N' \(required: L_m, L_nominal_m"):
            read_force_map(path)

    def test_missing_columns_listed(self, tmp_path):
        path = tmp_path / "map.csv"
        path.write_text("L,p\n0.3,1e5\n", encoding="utf-8")
        with pytest.raises(ValueError, match="missing columns 'L_m', 'L_nominal_m', 'p_gauge_Pa', "
                                             "'F_N'"):
            read_force_map(path)

    @pytest.mark.parametrize("value,problem", [("nan", "not a finite number"),
                                               ("NaN", "not a finite number"),
                                               ("inf", "not a finite number"),
                                               ("", "is empty"),
                                               ("12,5", "fields"),
                                               ("abc", "'abc' is not a number")])
    def test_nan_empty_or_text_force(self, tmp_path, value, problem):
        path = write_map(tmp_path, rows=replace(GOOD_ROWS, 4, 2, value))
        with pytest.raises(ValueError, match=problem) as error:
            read_force_map(path)
        assert "line 6" in str(error.value)
        if problem != "fields":
            assert "column 'F_N'" in str(error.value)

    def test_nan_length(self, tmp_path):
        path = write_map(tmp_path, rows=replace(GOOD_ROWS, 0, 0, "nan"))
        with pytest.raises(ValueError, match="column 'L_m', line 2: 'nan' is not a finite"):
            read_force_map(path)

    def test_lengths_in_mm_given_as_metres(self, tmp_path):
        rows = [(1000 * length, pressure, force) for length, pressure, force in GOOD_ROWS]
        path = write_map(tmp_path, rows=rows, nominal="300")
        with pytest.raises(ValueError, match="column 'L_nominal_m', line 2: 300 m is not a "
                                             "plausible muscle length.*metres.*mm"):
            read_force_map(path)

    def test_length_in_mm_given_as_metres_in_one_column(self, tmp_path):
        rows = replace(GOOD_ROWS, 3, 0, 296)
        with pytest.raises(ValueError, match="column 'L_m', line 5: 296 m is not a plausible"):
            read_force_map(write_map(tmp_path, rows=rows))

    def test_swapped_lengths(self, tmp_path):
        path = write_map(tmp_path, rows=replace(GOOD_ROWS, 0, 0, 0.45))
        with pytest.raises(ValueError, match="column 'L_m', line 2: 0.45 m is 50 % longer than "
                                             "L_nominal_m"):
            read_force_map(path)

    def test_one_nominal_length(self, tmp_path):
        path = write_map(tmp_path)
        path.write_text(path.read_text().replace("DMSP-20-300,0.300,0.296,600000",
                                                 "DMSP-20-300,0.310,0.296,600000"))
        with pytest.raises(ValueError, match="column 'L_nominal_m' holds 2 different"):
            read_force_map(path)

    def test_nonpositive_length(self, tmp_path):
        with pytest.raises(ValueError, match="column 'L_m', line 3: length 0 m is not positive"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 1, 0, 0)))

    def test_all_pressures_below_zero_gauge(self, tmp_path):
        rows = [(length, -pressure / 6, force) for length, pressure, force in GOOD_ROWS]
        with pytest.raises(ValueError, match="column 'p_gauge_Pa': every pressure is at or below "
                                             "zero gauge"):
            read_force_map(write_map(tmp_path, rows=rows))

    def test_pressure_below_vacuum(self, tmp_path):
        with pytest.raises(ValueError, match="column 'p_gauge_Pa', line 2: -200000 Pa is below "
                                             "vacuum"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 0, 1, -200000)))

    def test_pressures_in_bar_given_as_pa(self, tmp_path):
        rows = [(length, pressure / BAR, force) for length, pressure, force in GOOD_ROWS]
        with pytest.raises(ValueError, match="column 'p_gauge_Pa': the largest pressure is 6 Pa.*"
                                             "bar or MPa"):
            read_force_map(write_map(tmp_path, rows=rows))

    def test_pressure_too_high(self, tmp_path):
        with pytest.raises(ValueError, match="column 'p_gauge_Pa', line 8: 6e\\+08 Pa"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 6, 1, 6e8)))

    def test_negative_force(self, tmp_path):
        with pytest.raises(ValueError, match="column 'F_N', line 4: -50 N is negative"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 2, 2, -50.0)))

    def test_small_negative_force_is_offset(self, tmp_path):
        assert len(read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 2, 2, -1.0)))) == 9

    def test_no_force(self, tmp_path):
        rows = [(length, pressure, 0.0) for length, pressure, _ in GOOD_ROWS]
        with pytest.raises(ValueError, match="column 'F_N': no force above zero"):
            read_force_map(write_map(tmp_path, rows=rows))

    def test_duplicate_point(self, tmp_path):
        rows = GOOD_ROWS + ((0.282, 300000, 381.0),)
        with pytest.raises(ValueError, match="lines 6 and 11 both hold the point L_m = 0.282 m, "
                                             "p_gauge_Pa = 300000 Pa.*one F_N"):
            read_force_map(write_map(tmp_path, rows=rows))

    def test_not_monotonic_in_pressure(self, tmp_path):
        with pytest.raises(ValueError, match="column 'F_N' is not monotonic in pressure: at "
                                             "L_m = 0.282 m the force falls from 380 N"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 7, 2, 300.0)))

    def test_not_monotonic_in_length(self, tmp_path):
        with pytest.raises(ValueError, match="column 'F_N' is not monotonic in length: at "
                                             "p_gauge_Pa = 300000 the force rises"):
            read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 5, 2, 600.0)))

    def test_small_violation_is_noise(self, tmp_path):
        # 2 % of the 1460 N range is 29.2 N: a 20 N dip is accepted
        assert len(read_force_map(write_map(tmp_path, rows=replace(GOOD_ROWS, 4, 2, 360.0)))) == 9

    def test_empty_file_and_header_only(self, tmp_path):
        empty = tmp_path / "empty.csv"
        empty.write_text("", encoding="utf-8")
        with pytest.raises(ValueError, match="empty"):
            read_force_map(empty)
        with pytest.raises(ValueError, match="no data rows"):
            read_force_map(write_map(tmp_path, rows=()))

    def test_not_text(self, tmp_path):
        path = tmp_path / "map.csv"
        path.write_bytes(b"\xff\xfe\x00\x01binary")
        with pytest.raises(ValueError, match="not a UTF-8 text"):
            read_force_map(path)

    def test_arrays_are_checked_too(self):
        with pytest.raises(ValueError, match="column 'F_N', row 2: nan is not a finite number"):
            force_map_from_arrays([0.29, 0.28], 0.3, [1e5, 1e5], [10.0, np.nan])
        with pytest.raises(ValueError, match="columns differ in length"):
            force_map_from_arrays([0.29, 0.28], 0.3, [1e5], [10.0, 5.0])
        with pytest.raises(ValueError, match="column 'L_nominal_m', row 1: 300 m"):
            force_map_from_arrays([0.29, 0.28], 300.0, [1e5, 1e5], [10.0, 5.0])


# =========================================================================== command line
REQUIRED_KEYS = {"model", "params", "rmse_N", "nrmse_pct", "n_points"}


def assert_clean_error(err: str, *needles: str) -> None:
    assert err.startswith("pamsim: "), err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


class TestCommandLine:
    def test_fit_all(self, tmp_path, capsys):
        out = tmp_path / "out"
        with shipped_csv() as csv_path:
            code = main(["fit-static", str(csv_path), "--out", str(out), "--radius-mm", "10"])
        assert code == 0
        document = json.loads((out / "fit.json").read_text(encoding="utf-8"))
        results = document["results"]
        assert [r["model"] for r in results][0] == document["best"]
        assert {r["model"] for r in results} == set(STATIC_LAWS)
        for result in results:
            assert REQUIRED_KEYS <= set(result)
            assert result["n_points"] == 126
            assert set(result["params"]) == set(get_law(result["model"]).names)
        scores = [r["nrmse_pct"] for r in results]
        assert scores == sorted(scores) and scores[0] <= 3.0
        assert document["ranked_by"] == "nrmse_pct"
        assert document["data"]["n_points"] == 126
        assert (out / "fit_static.png").read_bytes().startswith(PNG_SIGNATURE)
        assert not [p for p in out.iterdir() if p.name.endswith(".part")]
        stdout = capsys.readouterr().out
        assert "tondu-lopez" in stdout and "best:" in stdout

    def test_one_model_with_holdout(self, tmp_path):
        out = tmp_path / "out"
        with shipped_csv() as csv_path:
            code = main(["fit-static", str(csv_path), "--out", str(out), "--radius-mm", "10",
                         "--model", "tondu-lopez", "--holdout-pressures", "1.5,3.5,5.5"])
        assert code == 0
        outer = json.loads((out / "fit.json").read_text(encoding="utf-8"))
        assert len(outer["results"]) == 1 and outer["best"] == "tondu-lopez"  # one shape
        assert outer["ranked_by"] == "holdout.nrmse_pct"
        document = outer["results"][0]
        assert REQUIRED_KEYS <= set(document)
        assert document["model"] == "tondu-lopez"
        assert document["n_points"] == 108
        assert document["holdout"]["n_points"] == 18
        assert document["holdout"]["pressures_bar"] == [1.4625, 3.4375, 5.25]
        assert 4.0 < document["holdout"]["nrmse_pct"] < 8.0
        assert document["units"]["braid_angle"] == "rad"
        assert (out / "fit_static.png").read_bytes().startswith(PNG_SIGNATURE)

    def test_missing_column_exits_2(self, tmp_path, capsys):
        path = write_map(tmp_path, header="muscle,L_nominal_m,L_m,p_gauge_Pa,Force,note\n")
        out = tmp_path / "out"
        code = main(["fit-static", str(path), "--out", str(out), "--radius-mm", "10"])
        assert code == EXIT_INPUT
        assert_clean_error(capsys.readouterr().err, "missing column 'F_N'")
        assert not out.exists()

    @pytest.mark.parametrize("options,needle", [
        (["--radius-mm", "0"], "--radius-mm must be in (0, 100] mm"),
        (["--radius-mm", "nan"], "--radius-mm must be in"),
        (["--radius-mm", "10", "--holdout-pressures", "1.5,x"], "--holdout-pressures: 'x'"),
        (["--radius-mm", "10", "--holdout-pressures", "9"], "holdout pressure 9 bar"),
    ])
    def test_bad_options_exit_2(self, tmp_path, capsys, options, needle):
        out = tmp_path / "out"
        code = main(["fit-static", str(write_map(tmp_path)), "--out", str(out), *options])
        assert code == EXIT_INPUT
        assert_clean_error(capsys.readouterr().err, needle)
        assert not out.exists()

    def test_bad_data_exits_2(self, tmp_path, capsys):
        path = write_map(tmp_path, rows=replace(GOOD_ROWS, 4, 2, "nan"))
        code = main(["fit-static", str(path), "--out", str(tmp_path / "out"), "--radius-mm", "10"])
        assert code == EXIT_INPUT
        assert_clean_error(capsys.readouterr().err, "column 'F_N', line 6")

    def test_missing_file_exits_2(self, tmp_path, capsys):
        code = main(["fit-static", str(tmp_path / "none.csv"), "--out", str(tmp_path / "out"),
                     "--radius-mm", "10"])
        assert code == EXIT_INPUT
        assert_clean_error(capsys.readouterr().err, "none.csv")

    def test_unknown_model_is_a_usage_error(self, tmp_path, capsys):
        with pytest.raises(SystemExit) as error:
            main(["fit-static", str(write_map(tmp_path)), "--out", str(tmp_path / "out"),
                  "--radius-mm", "10", "--model", "hill"])
        assert error.value.code == EXIT_INPUT
        err = capsys.readouterr().err
        assert "invalid choice: 'hill'" in err and "Traceback" not in err
