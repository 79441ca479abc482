"""Model selection in comparisons: information criteria, effective samples, the ranking."""

import numpy as np
import pytest

import crashctl as cc
from crashctl.errors import FitError
from crashctl.fitting.result import GoodnessOfFit, effective_samples, information_criterion

from model_cases import example

V0 = cc.kmh(56.0)
T = np.arange(0.0, 0.3, 1e-4)
SELECTED = ("kelvin", "hybrid1", "hybrid2", "burgers")


@pytest.fixture(scope="module")
def nhtsa():
    return cc.datasets.nhtsa_10146()


def noisy(model, noise, seed):
    """A synthetic test: the model's exact response, white noise on the crush."""
    r = model.crash(V0, t=T)
    x = r.crush + noise * np.random.default_rng(seed).standard_normal(T.size)
    return cc.Kinematics(T, x, r.velocity, r.acceleration, v0=V0, mass=model.total_mass)


def test_criteria_follow_their_least_squares_definitions():
    sse, n, k = 0.37, 250, 4
    base = n * np.log(sse / n)
    assert information_criterion(sse, n, k, "aic") == pytest.approx(base + 2 * k, rel=1e-14)
    assert information_criterion(sse, n, k, "aicc") == pytest.approx(
        base + 2 * k + 2 * k * (k + 1) / (n - k - 1), rel=1e-14)
    assert information_criterion(sse, n, k, "bic") == pytest.approx(base + k * np.log(n), rel=1e-14)
    # n_eff independent samples of the same mean square
    assert information_criterion(sse, n, k, "bic", n_eff=20) == pytest.approx(
        20 * np.log(sse / n) + k * np.log(20), rel=1e-14)
    assert information_criterion(sse, 5, 4, "aicc") == np.inf
    g = GoodnessOfFit(sse, 0.9, 0.89, 0.04, n, k, n_eff=20.0)
    assert (g.aic, g.bic) == (information_criterion(sse, n, k, "aic"),
                              information_criterion(sse, n, k, "bic"))
    assert g.criterion("aicc") == information_criterion(sse, n, k, "aicc", n_eff=20)
    with pytest.raises(FitError, match="unknown criterion 'hqc'"):
        information_criterion(sse, n, k, "hqc")


def test_effective_samples_count_the_filter_bandwidth():
    # CFC 60 keeps 100 Hz: 2 x 100 Hz x 0.3 s = 60 of 3000 samples at 10 kHz
    assert effective_samples(3000, 1e-4, 60) == pytest.approx(60.0, rel=1e-12)
    assert effective_samples(300, 1e-3, 180) == pytest.approx(180.0, rel=1e-12)
    # never more than the samples, and every sample of an unfiltered test
    assert effective_samples(300, 1e-3, 1000) == 300.0
    assert effective_samples(3000, 1e-4, None) == 3000.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_kelvin_test_selects_kelvin_over_the_bigger_models(seed):
    # 1 mm of white noise: the hybrids reach Kelvin only in a limit and fit
    # no better, so their extra parameter costs them log n each
    comparison = cc.compare(noisy(cc.Kelvin(k=3.0e5, c=2.5e4, m=1700.0), 1e-3, seed),
                            models=SELECTED)
    assert comparison.criterion == "bic" and comparison.best.name == "kelvin"
    n = comparison.best.contact_statistics.n
    assert comparison.n_eff == n  # unfiltered: every sample counts
    delta = dict(zip((r.name for r in comparison), comparison.deltas))
    for hybrid in ("hybrid1", "hybrid2"):
        # equal SSE to 1e-3: the difference is the penalty of one parameter
        assert delta[hybrid] == pytest.approx(np.log(n), abs=1.0)
    assert delta["burgers"] > np.log(n)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_hybrid_test_selects_a_hybrid(seed):
    comparison = cc.compare(noisy(cc.Hybrid1(k1=1.2e5, k2=1.4e6, c=3.5e4, m=1700.0), 1e-3, seed),
                            models=SELECTED)
    delta = dict(zip((r.name for r in comparison), comparison.deltas))
    # the two hybrids have one transfer function: they tie, ahead of the others
    assert comparison.best.name in ("hybrid1", "hybrid2")
    assert abs(delta["hybrid1"] - delta["hybrid2"]) < 1e-3
    assert delta["burgers"] > 3.0 and delta["kelvin"] > 1000.0


@pytest.mark.parametrize("seed", [0, 1])
def test_a_burgers_test_selects_burgers(seed):
    truth = example("burgers")
    comparison = cc.compare(noisy(truth, 1e-3, seed), models=SELECTED)
    assert comparison.best.name == "burgers"
    delta = dict(zip((r.name for r in comparison), comparison.deltas))
    assert min(delta["hybrid1"], delta["hybrid2"], delta["kelvin"]) > 1000.0


def test_nhtsa_10146_picks_a_bigger_model_only_where_the_test_carries_it(nhtsa):
    comparison = cc.compare(nhtsa, models=("kelvin", "hybrid1", "burgers", "two-mass"))
    # the test is filtered at CFC 60: 2 x 100 Hz over the 95.6 ms of contact
    kin = comparison.best.test
    span = kin.time <= kin.metrics.separation_time
    assert comparison.n_eff == pytest.approx(2 * 100.0 * span.sum() * 1e-4, rel=1e-9)
    assert 18 < comparison.n_eff < 20
    names = [r.name for r in comparison]
    delta = dict(zip(names, comparison.deltas))
    # two-mass fits 3.4 times closer: worth its two parameters; Burgers runs
    # to its hybrid 2 limit, the same fit for one parameter more
    assert names[0] == "two-mass" and delta["hybrid1"] > 20
    assert delta["burgers"] - delta["hybrid1"] == pytest.approx(np.log(comparison.n_eff), abs=0.05)
    assert names.index("burgers") == names.index("hybrid1") + 1
    assert delta["kelvin"] > delta["burgers"]


def test_ranking_by_rmse_and_bad_criteria():
    test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    by_rmse = cc.compare(test, models=("hybrid1", "kelvin"), criterion=None)
    rmse = [r.contact_statistics.rmse for r in by_rmse]
    assert rmse == sorted(rmse) and by_rmse.scores == () and by_rmse.deltas == ()
    assert "best first by contact RMSE" in repr(by_rmse)
    with pytest.raises(FitError, match="unknown criterion 'r2'"):
        cc.compare(test, models=("kelvin",), criterion="r2")
    with pytest.raises(FitError, match="cfc must be a positive"):
        cc.compare(test, models=("kelvin",), cfc=-60)
    aicc = cc.compare(test, models=("hybrid1", "kelvin"), criterion="aicc")
    assert aicc.best.name == "kelvin" and "ΔAICc" in aicc.table()


def test_the_table_and_frame_carry_criterion_and_peak_time():
    test = noisy(cc.Kelvin(k=3.0e5, c=2.5e4, m=1700.0), 1e-3, 0)
    comparison = cc.compare(test, models=("spring-mass", "kelvin"))
    head = comparison.table().splitlines()[0].split()
    assert {"k", "BIC", "ΔBIC", "peak", "t_peak"} <= set(head)
    frame = comparison.to_pandas()
    assert frame.loc["kelvin", "ΔBIC"] == 0.0 and frame.loc["spring-mass", "ΔBIC"] > 100
    assert frame.loc["kelvin", "k"] == 2 and frame.loc["spring-mass", "k"] == 1
    assert "t_peak error [%]" in frame.columns
    row = comparison.rows()[0]
    best = comparison.best
    assert row["model_time_of_peak_deceleration"] == best.metrics["time_of_peak_deceleration"]["model"]
    assert row["criterion"] == comparison.scores[0]
    assert comparison._repr_html_().count("<tr>") == 3
