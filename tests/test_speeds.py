"""Models across impact speeds: recovery of known laws, selection, predictions, refusals.

Synthetic series are exact crash responses (`model.crash(v0, t)`) of models
whose parameters follow known laws of the impact speed. Noise-free, the
laws are recovered to 1e-6 (relative for p_ref, absolute for exponents);
with 1 mm Gaussian noise on the crush (fixed seeds), p_ref within 1 % and
the exponents within 0.03, each within 5 standard errors.
"""

import numpy as np
import pytest

import crashctl as cc
from crashctl.datasets.camry import CAMRY_TESTS, camry_8545, camry_9692
from crashctl.fitting.speeds import SpeedFit, fit_speeds
from crashctl.metrics import COMPARED

V_REF = 12.0
SPEEDS = (9.0, 12.0, 15.0)
T = np.arange(0.0, 0.25, 5e-4)


def kelvin_at(v):
    """k softens with speed, k ∝ v0^-0.6; c is constant."""
    return cc.Kelvin(k=4e5 * (v / V_REF) ** -0.6, c=2e4, m=1500.0)


def hybrid_at(v):
    """k1 follows a power law, c a linear law, k2 is constant."""
    return cc.Hybrid1(k1=1.2e5 * (v / V_REF) ** -0.8, k2=1.4e6,
                      c=3.4e4 * (1 + 0.5 * (v / V_REF - 1)), m=1700.0)


def series(model_at, speeds=SPEEDS, noise=0.0, seed=0, t=T):
    rng = np.random.default_rng(seed)
    tests = []
    for v in speeds:
        r = model_at(v).crash(v, t=t)
        crush = r.crush + rng.normal(0.0, noise, t.size) if noise else r.crush
        tests.append(cc.Kinematics(r.time, crush, r.velocity, r.acceleration, v0=v, mass=r.mass))
    return tests


@pytest.fixture(scope="module")
def noisy_kelvin():
    return series(kelvin_at, noise=1e-3, seed=3)


# ---------------------------------------------------------------------------
# recovery of known laws

def test_noise_free_power_law_is_recovered():
    fit = fit_speeds("kelvin", series(kelvin_at), laws={"k": "power"}, v_ref=V_REF)
    assert isinstance(fit, SpeedFit) and fit.laws == {"k": "power", "c": "constant"}
    k, c = fit.parameters["k"], fit.parameters["c"]
    assert k.reference == pytest.approx(4e5, rel=1e-6)
    assert k.exponent == pytest.approx(-0.6, abs=1e-6)
    assert c.reference == pytest.approx(2e4, rel=1e-6) and c.exponent is None
    for v in (9.0, 10.5, 15.0):
        model = fit.model_at(v, 1500.0)
        assert model.k == pytest.approx(kelvin_at(v).k, rel=1e-6)


def test_noise_free_power_and_linear_laws_of_a_hybrid_are_recovered():
    fit = fit_speeds("hybrid1", series(hybrid_at), laws={"k1": "power", "c": "linear"},
                     v_ref=V_REF)
    p = fit.parameters
    assert p["k1"].reference == pytest.approx(1.2e5, rel=1e-6)
    assert p["k1"].exponent == pytest.approx(-0.8, abs=1e-6)
    assert p["k2"].reference == pytest.approx(1.4e6, rel=1e-6)
    assert p["c"].law == "linear" and p["c"].reference == pytest.approx(3.4e4, rel=1e-6)
    assert p["c"].exponent == pytest.approx(0.5, abs=1e-6)
    assert fit.statistics.rmse < 1e-9


def test_noisy_power_law_is_recovered_within_its_standard_errors(noisy_kelvin):
    fit = fit_speeds("kelvin", noisy_kelvin, laws={"k": "power"}, v_ref=V_REF)
    k, c = fit.parameters["k"], fit.parameters["c"]
    assert k.reference == pytest.approx(4e5, rel=0.01)
    assert k.exponent == pytest.approx(-0.6, abs=0.03)
    assert c.reference == pytest.approx(2e4, rel=0.01)
    assert abs(k.reference - 4e5) < 5 * k.reference_se
    assert abs(k.exponent + 0.6) < 5 * k.exponent_se
    assert abs(c.reference - 2e4) < 5 * c.reference_se
    assert fit.statistics.rmse == pytest.approx(1e-3, rel=0.05)


def test_noisy_hybrid_laws_are_recovered():
    fit = fit_speeds("hybrid1", series(hybrid_at, noise=1e-3, seed=1),
                     laws={"k1": "power", "c": "linear"}, v_ref=V_REF)
    p = fit.parameters
    assert p["k1"].reference == pytest.approx(1.2e5, rel=0.01)
    assert p["k1"].exponent == pytest.approx(-0.8, abs=0.03)
    assert p["c"].exponent == pytest.approx(0.5, abs=0.03)
    assert p["k2"].reference == pytest.approx(1.4e6, rel=0.01)


def test_two_mass_model_with_its_split_held_constant():
    def two_mass_at(v):
        return cc.TwoMass(m1=450, m2=900, c1=13300, c2=9800, k1=1.1e6 * (v / V_REF) ** -0.5,
                          k2=6.9e5)
    fit = fit_speeds("two-mass", series(two_mass_at, t=np.arange(0.0, 0.25, 1e-3)),
                     laws={"k1": "power"}, v_ref=V_REF, mass_split=1 / 3)
    assert fit.parameters["k1"].exponent == pytest.approx(-0.5, abs=1e-6)
    assert fit.model_at(V_REF, 1350.0).m1 == pytest.approx(450.0)


# ---------------------------------------------------------------------------
# one test: the single fit, speed-independent

def test_a_single_test_reproduces_crashctl_fit():
    pulse = cc.datasets.nhtsa_10146()
    for name in ("kelvin", "hybrid1"):
        single = cc.fit(name, pulse)
        fit = fit_speeds(name, [pulse])
        assert fit.laws == dict.fromkeys(single.parameters.keys() - {"m"}, "constant")
        for key, value in single.parameters.items():
            assert fit.tests[0].parameters[key] == pytest.approx(value, rel=1e-6), (name, key)
            if key != "m":
                assert fit.parameters[key].reference == pytest.approx(value, rel=1e-6)
        assert fit.tests[0].statistics.sse == pytest.approx(single.statistics.sse, rel=1e-9)
        assert any("speed-independent" in note for note in fit.notes)


def test_a_single_test_predicts_linear_scaling():
    fit = fit_speeds("kelvin", [cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(12.0, t=T)])
    slow, fast = fit.predict(10.0), fit.predict(20.0)
    assert fast.metrics["max_crush"] == pytest.approx(2 * slow.metrics["max_crush"], rel=1e-9)
    assert fast.metrics["time_of_max_crush"] == pytest.approx(slow.metrics["time_of_max_crush"],
                                                              rel=1e-9)
    assert fast.metrics["restitution"] == pytest.approx(slow.metrics["restitution"], rel=1e-9)


# ---------------------------------------------------------------------------
# the laws chosen by the criterion

def test_auto_picks_constant_and_power_laws(noisy_kelvin):
    fit = fit_speeds("kelvin", noisy_kelvin, v_ref=V_REF)
    assert fit.laws == {"k": "power", "c": "constant"}
    assert fit.criterion == "bic" and fit.evidence[0]["laws"] == "k power"
    assert sum(row["weight"] for row in fit.evidence) == pytest.approx(1.0)
    # three tests: every set with at most two laws, each of k and c in three laws
    assert len(fit.evidence) == 9
    assert fit.evidence[0]["delta"] == 0.0 and all(row["delta"] >= 0 for row in fit.evidence)
    assert "chosen by BIC" in fit.report()


def test_auto_tells_a_power_law_from_a_linear_one():
    fit = fit_speeds("hybrid1", series(hybrid_at, noise=1e-3, seed=2), v_ref=V_REF)
    assert fit.laws == {"k1": "power", "k2": "constant", "c": "linear"}


def test_aic_is_available(noisy_kelvin):
    fit = fit_speeds("kelvin", noisy_kelvin, criterion="aic")
    assert fit.criterion == "aic" and fit.laws["c"] == "constant" and fit.laws["k"] != "constant"


def test_two_tests_cannot_tell_power_from_linear():
    tests = series(kelvin_at, speeds=(9.0, 15.0))
    fit = fit_speeds("kelvin", tests)
    assert fit.laws == {"k": "power", "c": "constant"}
    assert fit.evidence[0]["laws"] == "k power"
    assert {row["laws"] for row in fit.evidence} == {"k power", "c power", "all constant"}
    assert any("linear law through the same two values" in note for note in fit.notes)
    linear = fit_speeds("kelvin", tests, laws={"k": "linear"})
    for v in (9.0, 15.0):
        assert linear.model_at(v).k == pytest.approx(fit.model_at(v).k, rel=1e-6)


# ---------------------------------------------------------------------------
# predictions, their intervals, leave-one-out

def test_prediction_intervals_cover_the_truth(noisy_kelvin):
    fit = fit_speeds("kelvin", noisy_kelvin, laws={"k": "power"}, v_ref=V_REF)
    p = fit.predict(13.5)
    truth = kelvin_at(13.5).crash(13.5)
    assert not p.extrapolated and fit.predict(20.0).extrapolated
    for key in ("max_crush", "time_of_max_crush", "rebound_velocity", "restitution",
                "peak_deceleration"):
        lo, hi = p.intervals[key]
        assert lo < p.metrics[key] < hi
        # 5 standard errors: the interval's width is that of the noise, not a tolerance
        assert abs(p.metrics[key] - getattr(truth, key)) < 5 * p.standard_errors[key], key
    assert p.response.max_crush == pytest.approx(p.metrics["max_crush"], rel=1e-3)
    lo, hi = p.intervals["max_crush"]
    narrow = fit.predict(13.5, level=0.5).intervals["max_crush"]
    assert narrow[1] - narrow[0] == pytest.approx((hi - lo) * 0.6745 / 1.9600, rel=1e-3)


def test_model_at_takes_a_mass():
    fit = fit_speeds("kelvin", series(kelvin_at), laws={"k": "power"})
    assert fit.model_at(12.0).m == pytest.approx(1500.0)
    assert fit.model_at(12.0, 1600.0).m == 1600.0
    with pytest.raises(cc.ModelError, match="v0"):
        fit.model_at(-1.0)


def test_a_linear_law_refuses_speeds_where_it_is_not_positive():
    def steep(v):
        return cc.Kelvin(k=4e5 * (1 - 1.5 * (v / V_REF - 1)), c=2e4, m=1500.0)
    fit = fit_speeds("kelvin", series(steep), laws={"k": "linear"}, v_ref=V_REF)
    assert fit.parameters["k"].exponent == pytest.approx(-1.5, abs=1e-6)
    assert fit.model_at(15.0).k > 0
    with pytest.raises(cc.ModelError, match="not positive"):
        fit.model_at(25.0)


def test_cross_validation_predicts_left_out_tests():
    tests = series(kelvin_at, speeds=(9.0, 11.0, 13.0, 15.0))
    fit = fit_speeds("kelvin", tests, laws={"k": "power"})
    cv = fit.cross_validate()
    assert len(cv.rows) == 4 * len(COMPARED) and len(cv.fits) == 4
    for row in cv.rows:
        # a measured peak's time is a sample of the test's 0.5 ms grid, the model's exact
        tol = 0.1 if row["metric"] == "time_of_peak_deceleration" else 1e-4
        assert abs(row["error_percent"]) < tol, row
    # the speed-independent baseline misses what the law knows
    crush = [r for r in cv.rows if r["metric"] == "time_of_max_crush"]
    assert max(abs(r["baseline_error_percent"]) for r in crush) > 1.0
    frame = cv.to_pandas()
    assert frame.loc[("32.40 km/h", "max_crush"), "measured"] == pytest.approx(
        tests[0].metrics.max_crush)
    assert "left out" in cv.table()


def test_leave_one_out_reduces_given_laws_to_what_the_folds_identify():
    tests = series(hybrid_at, noise=1e-3, seed=4)
    fit = fit_speeds("hybrid1", tests, laws={"k1": "power", "c": "linear"}, v_ref=V_REF)
    cv = fit.cross_validate()
    for fold in cv.fits:
        # two tests: one law, the given one of k1 or c, chosen by the criterion
        assert sum(law != "constant" for law in fold.laws.values()) == 1
        assert fold.laws["k2"] == "constant" and fold.evidence
        assert fold.laws["k1"] in ("power", "constant") and fold.laws["c"] in ("linear",
                                                                              "constant")
    assert fit.cross_validate() is cv


def test_two_tests_leave_one_out_is_the_baseline():
    cv = fit_speeds("kelvin", series(kelvin_at, speeds=(9.0, 15.0))).cross_validate()
    for row in cv.rows:
        assert row["predicted"] == pytest.approx(row["baseline"], rel=1e-6)
        assert row["laws"] == "all constant"


def test_tables():
    fit = fit_speeds("kelvin", series(kelvin_at, noise=1e-3), v_ref=V_REF)
    params = fit.to_pandas()
    assert list(params.index) == ["k", "c"] and params.loc["k", "law"] == "power"
    assert np.isnan(params.loc["c", "exponent"])
    tests = fit.to_pandas("tests")
    assert list(tests["v0"]) == list(SPEEDS)
    assert abs(tests["max_crush error [%]"]).max() < 1.0
    assert len(fit.to_pandas("evidence")) == len(fit.evidence)
    assert fit.to_pandas("cross_validation").shape[0] == 3 * len(COMPARED)
    with pytest.raises(ValueError, match="table"):
        fit.to_pandas("nonsense")
    assert "k = " in fit.report() and "evidence" in fit.report()


# ---------------------------------------------------------------------------
# requests the data cannot answer

@pytest.mark.parametrize("laws, match", [
    ({"k": "power"}, "one test identifies no speed law"),
    ({"k": "linear"}, "one test identifies no speed law"),
])
def test_one_test_and_a_speed_law_is_refused(laws, match):
    with pytest.raises(cc.FitError, match=match):
        fit_speeds("kelvin", series(kelvin_at, speeds=(12.0,)), laws=laws)


def test_more_laws_than_the_tests_identify_are_refused():
    two = series(kelvin_at, speeds=(9.0, 15.0))
    with pytest.raises(cc.FitError, match=r"2 tests .* at most 1 parameter; 2 were asked"):
        fit_speeds("kelvin", two, laws={"k": "power", "c": "power"})
    with pytest.raises(cc.FitError, match="2 were asked"):
        fit_speeds("kelvin", two, laws="power")


def test_duplicated_speeds_are_refused():
    tests = series(kelvin_at, speeds=(12.0, 12.05, 15.0))
    with pytest.raises(cc.FitError, match="same speed"):
        fit_speeds("kelvin", tests, laws={"k": "power"})


def test_masses_that_differ_are_refused_unless_meant():
    light = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(10.0, t=T)
    heavy = cc.Kelvin(k=4e5, c=2e4, m=1800.0).crash(14.0, t=T)
    with pytest.raises(cc.FitError, match="masses differ by 18.2 %"):
        fit_speeds("kelvin", [light, heavy])
    fit = fit_speeds("kelvin", [light, heavy], mass_tolerance=0.25, laws="constant")
    assert fit.masses == (1500.0, 1800.0)
    assert fit.parameters["k"].reference == pytest.approx(4e5, rel=1e-6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(laws={"k": "exponential"}), "unknown law 'exponential'"),
    (dict(laws="quadratic"), "unknown law 'quadratic'"),
    (dict(laws={"q": "power"}), "no free parameter 'q'"),
    (dict(laws={"m": "power"}), "held at each test's own mass"),
    (dict(laws=["power"]), "laws must be"),
    (dict(criterion="dic"), "unknown criterion"),
    (dict(v_ref=-3.0), "v_ref"),
    (dict(mass_tolerance=-0.1), "mass_tolerance"),
])
def test_bad_requests(kwargs, match):
    with pytest.raises(cc.FitError, match=match):
        fit_speeds("kelvin", series(kelvin_at), **kwargs)


def test_a_mass_split_law_and_other_models_are_refused():
    tests = series(kelvin_at)
    with pytest.raises(cc.FitError, match="property of the vehicle"):
        fit_speeds("two-mass", tests, laws={"m1/M": "power"})
    with pytest.raises(cc.FitError, match="it has its parameters"):
        fit_speeds(cc.TwoPhase(cc.Kelvin(k=4e5, c=2e4, m=1500.0), k_u=3e6), tests)
    with pytest.raises(cc.FitError, match="at least one test"):
        fit_speeds("kelvin", [])
    with pytest.raises(cc.ModelError):
        fit_speeds("no-such-model", tests)


# ---------------------------------------------------------------------------
# the Camry pair

def test_camry_loaders():
    slow, fast = camry_9692(), camry_8545()
    assert slow.v0 == pytest.approx(cc.kmh(39.6)) and slow.mass == 1690.0
    assert fast.v0 == pytest.approx(cc.kmh(56.71)) and fast.mass == 1664.0
    for pulse in (slow, fast):
        assert pulse.is_prepared and pulse.channel.filter_class == 60.0
        assert pulse.time[0] == 0.0 and pulse.sampling_rate == pytest.approx(1000.0)
    raw = camry_8545(prepared=False)
    assert raw.time[0] == pytest.approx(-0.01) and len(raw) == 261
    assert set(CAMRY_TESTS) == {9692, 8545}
    # the source's processing is kept: fitting prepares nothing again
    assert cc.fit("kelvin", slow).test.crush[-1] == pytest.approx(slow.integrate().crush[-1])


def test_camry_pair_joint_fit():
    fit = fit_speeds("hybrid1", [camry_8545(), camry_9692()], labels=["8545", "9692"])
    assert fit.labels == ("9692", "8545")  # slowest first
    assert sum(law != "constant" for law in fit.laws.values()) == 1
    constant = fit_speeds("hybrid1", [camry_9692(), camry_8545()], laws="constant")
    assert fit.statistics.sse < constant.statistics.sse
    cv = fit.cross_validate()
    assert {r["test"] for r in cv.rows} == {"9692", "8545"}


def test_the_readme_camry_leave_one_out_figures():
    # README "Across impact speeds": hybrid 1 fitted at one speed, predicting the other
    fit = fit_speeds("hybrid1", [camry_9692(), camry_8545()], labels=["9692", "8545"])
    table = fit.cross_validate().to_pandas()
    err = table["error_percent"]
    assert err[("8545", "max_crush")] == pytest.approx(-0.5, abs=0.1)
    assert err[("8545", "time_of_max_crush")] == pytest.approx(12.0, abs=0.5)
    assert err[("8545", "rebound_velocity")] == pytest.approx(-102.5, abs=1.0)
    assert err[("9692", "max_crush")] == pytest.approx(-1.8, abs=0.1)
    assert err[("9692", "time_of_max_crush")] == pytest.approx(21.0, abs=0.5)
    assert err[("8545", "peak_deceleration")] == pytest.approx(-33.4, abs=0.5)
    # with two tests leaving one out leaves one: the prediction is the speed-independent one
    assert (table["predicted"] == table["baseline"]).all()


def test_the_readme_two_phase_leave_one_out_figures():
    # README "Across impact speeds": kelvin+unloading fitted at one speed, predicting the other
    fit = fit_speeds("kelvin+unloading", [camry_9692(), camry_8545()], labels=["9692", "8545"])
    assert fit.laws == {"k": "constant", "c": "power", "k_u": "constant", "x_p": "power"}
    table = fit.cross_validate().to_pandas()
    err = table["error_percent"]
    assert err[("8545", "max_crush")] == pytest.approx(2.1, abs=0.1)
    assert err[("9692", "max_crush")] == pytest.approx(-1.6, abs=0.1)
    assert err[("8545", "time_of_max_crush")] == pytest.approx(-3.3, abs=0.2)
    assert err[("9692", "time_of_max_crush")] == pytest.approx(0.5, abs=0.2)
    assert err[("8545", "rebound_velocity")] == pytest.approx(-14.8, abs=0.5)
    assert err[("9692", "rebound_velocity")] == pytest.approx(18.4, abs=0.5)
    assert err[("8545", "peak_deceleration")] == pytest.approx(-11.1, abs=0.5)
    assert err[("9692", "peak_deceleration")] == pytest.approx(-32.6, abs=0.5)
    # one test left: the speed-independent model (x_p in proportion to v0); its loading law
    # is the baseline's, its unloading law the speed fit's objective (crush and velocity
    # scaled by their RMS), not crashctl.fit's, so the rebound differs by a few percent
    loading = table.xs("max_crush", level="metric"), table.xs("time_of_max_crush", level="metric")
    for rows in loading:
        np.testing.assert_allclose(rows["predicted"], rows["baseline"], rtol=2e-3)
    rebound = table.xs("rebound_velocity", level="metric")
    np.testing.assert_allclose(rebound["predicted"], rebound["baseline"], rtol=0.1)


def test_one_test_two_phase_model_scales_its_permanent_crush_with_v0():
    fit = fit_speeds("kelvin+unloading", [camry_8545()])
    slow, fast = fit.model_at(11.0), fit.model_at(2 * 11.0)
    assert fast.x_p == pytest.approx(2 * slow.x_p, rel=1e-12)
    assert fast.k_u == slow.k_u and fast.loading == slow.loading
    a, b = slow.crash(11.0).metrics, fast.crash(22.0).metrics
    assert b.max_crush == pytest.approx(2 * a.max_crush, rel=1e-9)
    assert b.time_of_max_crush == pytest.approx(a.time_of_max_crush, rel=1e-9)
    assert b.restitution == pytest.approx(a.restitution, rel=1e-9)


# ---------------------------------------------------------------------------
# two-phase models across speeds

def two_phase_at(v):
    """Kelvin loading with k ∝ v0^-0.5; k_u ∝ v0^0.3 and x_p ∝ v0^1.2 unloading."""
    return cc.TwoPhase(cc.Kelvin(k=4e5 * (v / V_REF) ** -0.5, c=2.5e4, m=1500.0),
                       k_u=3e6 * (v / V_REF) ** 0.3, x_p=0.3 * (v / V_REF) ** 1.2)


@pytest.fixture(scope="module")
def two_phase_series():
    t = np.arange(0.0, 0.25, 1e-4)
    return [two_phase_at(v).crash(v, t=t) for v in SPEEDS]


def test_two_phase_laws_are_recovered(two_phase_series):
    fit = fit_speeds("kelvin+unloading", two_phase_series, v_ref=V_REF)
    assert fit.laws == {"k": "power", "c": "constant", "k_u": "power", "x_p": "power"}
    truth = {"k": (4e5, -0.5), "c": (2.5e4, None), "k_u": (3e6, 0.3), "x_p": (0.3, 1.2)}
    for name, (ref, exponent) in truth.items():
        law = fit.parameters[name]
        assert law.reference == pytest.approx(ref, rel=1e-6)
        assert (law.exponent is None) if exponent is None else \
            law.exponent == pytest.approx(exponent, abs=1e-6)
    at = fit.model_at(13.5, 1500.0)
    assert isinstance(at, cc.TwoPhase) and at.x_p == pytest.approx(two_phase_at(13.5).x_p, rel=1e-6)
    p = fit.predict(13.5)
    exact = two_phase_at(13.5).crash(13.5).metrics
    for key in ("max_crush", "separation_time", "rebound_velocity", "restitution"):
        assert p.metrics[key] == pytest.approx(getattr(exact, key), rel=1e-6)
    assert {r["stage"] for r in fit.evidence} == {"loading", "unloading"}
    assert "unloading k_u power, x_p power" in fit.report()


def test_two_phase_given_laws_and_the_template_object(two_phase_series):
    fit = fit_speeds(cc.TwoPhase(cc.Kelvin), two_phase_series,
                     laws={"k": "power", "k_u": "power", "x_p": "power"}, v_ref=V_REF)
    assert not fit.evidence and fit.parameters["x_p"].exponent == pytest.approx(1.2, abs=1e-6)
    # every test is fitted to rounding, and leave-one-out predicts the third from two
    assert max(r.statistics.rmse for r in fit.tests) < 1e-9
    cv = fit.cross_validate()
    crush = [r for r in cv.rows if r["metric"] == "max_crush"]
    assert len(crush) == 3 and all(np.isfinite(r["baseline"]) for r in crush)


def test_a_single_speed_two_phase_fit_is_crashctl_fit():
    test = cc.datasets.camry_8545()
    one = fit_speeds("kelvin+unloading", [test])
    ref = cc.fit("kelvin+unloading", test)
    for name, value in ref.parameters.items():
        assert one.tests[0].parameters[name] == pytest.approx(value, rel=1e-9)


@pytest.mark.parametrize("kwargs, match", [
    (dict(laws={"x_p": "cubic"}), "unknown law 'cubic' for x_p"),
    (dict(laws={"k_u": "power", "x_p": "power"}), "identify a speed law for at most 1 parameter"),
    (dict(laws="auto", window="tm"), "fitted stage by stage"),
])
def test_bad_two_phase_requests(two_phase_series, kwargs, match):
    with pytest.raises(cc.FitError, match=match):
        fit_speeds("kelvin+unloading", two_phase_series[:2], **kwargs)


def test_an_unloading_law_that_fits_no_test_is_refused():
    # a permanent crush constant across speeds lies beyond the slower test's maximum crush
    tests = [camry_9692(), camry_8545()]
    with pytest.raises(cc.FitError, match="let x_p follow a law of v0"):
        fit_speeds("kelvin+unloading", tests, laws="constant")
    fit = fit_speeds("kelvin+unloading", tests)
    assert fit.laws["x_p"] == "power"
    assert fit.tests[0].metrics["max_crush"]["error_percent"] == pytest.approx(0.0, abs=1.0)
