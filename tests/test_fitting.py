"""Fitting: recovery of known parameters, real-test fits, statistics and bad requests."""

import numpy as np
import pytest

import crashctl as cc
from crashctl import fitting
from crashctl.fitting.problem import _Problem

from model_cases import CASES, example
from model_cases import V0 as CASE_V0

V0 = cc.kmh(56.0)
T = np.arange(0.0, 0.3, 1e-4)  # 10 kHz, like an NHTSA record

TRUTHS = [
    cc.SpringMass(k=7.5e5, m=1700.0),
    cc.Kelvin(k=3.0e5, c=2.5e4, m=1700.0),
    cc.Maxwell(k=1.0e6, c=6.0e4, m=1700.0),
    cc.Hybrid1(k1=1.2e5, k2=1.4e6, c=3.5e4, m=1700.0),
    cc.Hybrid2(k1=1.2e5, k2=1.4e6, c=3.5e4, m=1700.0),
    cc.TwoMass(m1=700.0, m2=1000.0, k1=1.5e5, k2=1.2e6, c1=3.5e4, c2=4.0e3),
]


def synthetic(model, noise=0.0, seed=0):
    r = model.crash(V0, t=T)
    x = r.crush + noise * np.random.default_rng(seed).standard_normal(T.size)
    return cc.Kinematics(T, x, r.velocity, r.acceleration, v0=V0, mass=model.total_mass)


@pytest.mark.parametrize("record", ["default grid", "10 kHz at 56 km/h"])
@pytest.mark.parametrize("name", CASES)
def test_recovers_known_parameters_without_noise(name, record):
    # every registered model's parameters are identifiable from one crush history
    truth = example(name)
    data = truth.crash(CASE_V0) if record == "default grid" else synthetic(truth)
    result = cc.fit(name, data)
    assert type(result.model) is type(truth)
    # where several parameter sets share the response (two-mass), the truth is one of them
    same = [m for m in result.model.equivalents().values() if type(m) is type(truth)]
    candidates = same or [result.model]
    assert any(all(m.parameters[k] == pytest.approx(v, rel=1e-6) for k, v in truth.parameters.items())
               for m in candidates), (result.model, candidates)
    assert result.statistics.rmse < 1e-8


@pytest.mark.parametrize("truth", TRUTHS[1:4], ids=lambda m: m.name)
def test_recovers_known_parameters_with_noise(truth):
    # 1 mm of white noise on a 0.7 m crush: the crush-only fit identifies every
    # element within 2 % (3 standard errors of the noisy fit, see below)
    result = cc.fit(truth.name, synthetic(truth, noise=1e-3, seed=3))
    for name, value in truth.parameters.items():
        if name == "m":
            continue
        assert result.parameters[name] == pytest.approx(value, rel=0.02), name
        assert abs(result.parameters[name] - value) < 4 * result.standard_errors[name] + 1e-9 * value
    assert result.statistics.rmse == pytest.approx(1e-3, rel=0.05)


@pytest.mark.parametrize("truth, v0", [
    # heavily damped: a slow pole far longer than the record, a long narrow valley
    # that takes the optimiser some 500 iterations
    (cc.Hybrid1(k1=87511.64130378341, k2=190168.51592596094, c=158313.5560722,
                m=726.9316166836566), 12.388368817251576),
    (cc.Hybrid2(k1=42563.56, k2=417248.33, c=196.74, m=2869.34), 22.075),
])
def test_recovery_along_a_narrow_valley(truth, v0):
    result = cc.fit(truth.name, truth.crash(v0))
    for k, v in truth.parameters.items():
        assert result.parameters[k] == pytest.approx(v, rel=1e-6), k


def test_two_mass_with_a_given_mass_split():
    truth = TRUTHS[-1]
    result = cc.fit("two-mass", synthetic(truth), mass_split=0.7 / 1.7)
    assert result.parameters["m1"] == pytest.approx(700.0, rel=1e-12)
    for name in ("k1", "k2", "c1", "c2"):
        assert result.parameters[name] == pytest.approx(truth.parameters[name], rel=1e-6)


def test_hybrid_fit_gives_both_equivalent_hybrids():
    result = cc.fit("hybrid1", synthetic(TRUTHS[3]))
    assert isinstance(result.hybrid1, cc.Hybrid1) and isinstance(result.hybrid2, cc.Hybrid2)
    np.testing.assert_allclose(result.hybrid2.coefficients, result.hybrid1.coefficients, rtol=1e-12)
    np.testing.assert_allclose(result.coefficients, TRUTHS[3].coefficients, rtol=1e-6)
    x1 = result.hybrid1.crash(V0, t=T).crush
    x2 = result.hybrid2.crash(V0, t=T).crush
    assert np.abs(x1 - x2).max() < 1e-10
    assert result.constraints["u*t < v < 0"]


@pytest.mark.parametrize("name", CASES)
def test_analytic_jacobian_matches_central_differences(name):
    truth = example(name)
    kin = synthetic(TRUTHS[3])
    problem = _Problem(type(truth), kin, V0, 1700.0, {"crush": 1.0, "velocity": 1.0})
    row = [np.log(truth.parameters[n]) for n in problem.names if n != problem.split_name]
    if problem.fit_split:
        share = truth.parameters[problem.masses[0]] / truth.total_mass
        row.append(np.log(share / (1 - share)))
    theta = np.array([row])
    _, J = problem.residuals(theta)
    h = 1e-6
    for j in range(theta.shape[1]):
        up, down = theta.copy(), theta.copy()
        up[0, j] += h
        down[0, j] -= h
        fd = (problem.residuals(up, False)[0] - problem.residuals(down, False)[0]) / (2 * h)
        assert np.abs(J[0, j] - fd[0]).max() <= 1e-6 * np.abs(fd).max(), (name, j)


def test_goodness_of_fit_against_hand_computation():
    y = np.array([0.0, 0.1, 0.25, 0.4, 0.45])
    yhat = np.array([0.01, 0.09, 0.26, 0.38, 0.46])
    g = cc.fitting.goodness_of_fit(y, yhat, p=2)
    sse = 0.01 ** 2 + 0.01 ** 2 + 0.01 ** 2 + 0.02 ** 2 + 0.01 ** 2
    sst = sum((v - 0.24) ** 2 for v in y)
    assert g.sse == pytest.approx(sse, rel=1e-12)
    assert g.rsquare == pytest.approx(1 - sse / sst, rel=1e-12)
    assert g.adjrsquare == pytest.approx(1 - sse * 4 / (sst * 3), rel=1e-12)
    assert g.rmse == pytest.approx(np.sqrt(sse / 3), rel=1e-12)
    assert g.n == 5


def test_fit_statistics_are_those_of_the_reported_response():
    kin = cc.datasets.nhtsa_10146().integrate()
    result = cc.fit("kelvin", kin)
    resid = kin.crush - result.response.crush
    assert result.statistics.sse == pytest.approx(float(resid @ resid), rel=1e-9)
    assert result.statistics.n == kin.time.size


@pytest.fixture(scope="module")
def nhtsa():
    return cc.datasets.nhtsa_10146()


def test_every_model_fits_nhtsa_10146(nhtsa):
    comparison = cc.compare(nhtsa, models=tuple(cc.MODELS))
    names = [r.model.name for r in comparison]
    assert sorted(names) == sorted(cc.MODELS)
    rmse = {r.model.name: r.statistics.rmse for r in comparison}
    # both hybrids are one family of transfer functions: the same optimum
    assert rmse["hybrid1"] == pytest.approx(rmse["hybrid2"], rel=1e-6)
    # three energy absorbers beat two, and the two-mass model beats the hybrids
    assert rmse["hybrid1"] < min(rmse["kelvin"], rmse["maxwell"]) < rmse["spring-mass"]
    assert rmse["two-mass"] < rmse["hybrid1"]
    assert comparison.best.model.name == "two-mass"
    # the whole-record hybrid fit is late at maximum crush, as the paper's is
    h = comparison["hybrid1"]
    assert 10 < h.metrics["time_of_max_crush"]["error_percent"] < 30
    assert abs(h.metrics["max_crush"]["error_percent"]) < 5
    assert "model" in comparison.table()


def test_global_optimum_is_reached_from_a_poor_initial_guess(nhtsa):
    best = cc.fit("hybrid1", nhtsa)
    poor = cc.fit("hybrid1", nhtsa, initial={"k1": 1e3, "k2": 1e7, "c": 1e6})
    assert poor.statistics.sse == pytest.approx(best.statistics.sse, rel=1e-6)
    # and the optimum is a minimum: perturbing any parameter raises the SSE
    for name in ("k1", "k2", "c"):
        for f in (0.99, 1.01):
            p = dict(best.parameters)
            p[name] *= f
            x = cc.Hybrid1(**p).crash(best.test.v0, t=best.test.time).crush
            assert np.sum((x - best.test.crush) ** 2) > best.statistics.sse


def test_objectives_and_windows(nhtsa):
    crush_only = cc.fit("kelvin", nhtsa)
    kin = cc.fit("kelvin", nhtsa, objective="kinematics")
    assert kin.objective == {"crush": 1.0, "velocity": 1.0}
    assert (kin.statistics_by_signal["velocity"].sse < crush_only.statistics_by_signal["velocity"].sse)
    tm = cc.fit("kelvin", nhtsa, window="tm")
    assert tm.window[1] == pytest.approx(nhtsa.metrics.time_of_max_crush)
    explicit = cc.fit("kelvin", nhtsa, window=(0.0, 0.1))
    assert explicit.statistics.n == np.count_nonzero(nhtsa.integrate().time <= 0.1)


def test_report_and_dict(nhtsa):
    result = cc.fit("hybrid2", nhtsa)
    text = result.report()
    assert "Hybrid2" in text and "RMSE" in text and "max crush" in text
    d = result.as_dict()
    assert set(d["statistics"]) == {"sse", "rsquare", "adjrsquare", "rmse", "n", "p", "aic",
                                    "aicc", "bic", "n_eff"}
    assert set(d["metrics"]["test"]) == {"max_crush", "time_of_max_crush", "rebound_velocity",
                                         "restitution", "peak_deceleration",
                                         "time_of_peak_deceleration"}
    assert d["filter_class"] == result.filter_class
    st = result.statistics
    # the information criteria of the crush over the window, by hand
    n, k = st.n, 3
    assert (st.p, n) == (k, 3000)
    assert d["statistics"]["aic"] == pytest.approx(n * np.log(st.sse / n) + 2 * k, rel=1e-12)
    assert d["statistics"]["bic"] == pytest.approx(n * np.log(st.sse / n) + k * np.log(n), rel=1e-12)
    assert d["statistics"]["aicc"] == pytest.approx(d["statistics"]["aic"] + 24 / (n - 4), rel=1e-12)
    assert f"BIC = {st.bic:.6g}" in text
    assert st.adjrsquare == pytest.approx(1 - st.sse * (n - 1) / (
        np.sum((result.test.crush - result.test.crush.mean()) ** 2) * (n - k)), rel=1e-12)
    stats = result.to_pandas("statistics")
    assert {"k", "AIC", "AICc", "BIC", "n_eff"} <= set(stats.columns)
    assert stats.loc["crush", "BIC"] == st.bic


def test_degenerate_hybrid_is_reported():
    # data from a Kelvin model: the best hybrid has a Maxwell arm that acts as a damper
    truth = cc.Kelvin(k=3.0e5, c=2.5e4, m=1700.0)
    result = cc.fit("hybrid1", synthetic(truth))
    assert any("degenerates to a Kelvin model" in n for n in result.notes)
    assert result.statistics.rmse < 1e-4


def test_parameters_the_data_do_not_determine_are_reported():
    # with 1 mm of noise on a Kelvin test, the hybrid's k2 runs far out but not to
    # its bound, and its standard error exceeds its value
    truth = cc.Kelvin(k=3.0e5, c=2.5e4, m=1700.0)
    result = cc.fit("hybrid1", synthetic(truth, noise=1e-3, seed=3))
    se, k2 = result.standard_errors["k2"], result.parameters["k2"]
    assert se > k2
    notes = [n for n in result.notes if n.startswith("not determined by the data")]
    assert len(notes) == 1 and "k2 = " in notes[0]
    assert f"note: {notes[0]}" in result.report()
    # k1 and c are determined within 0.1 %
    assert result.standard_errors["k1"] < 1e-3 * result.parameters["k1"]
    assert not any("k1 =" in n or "c =" in n for n in notes)
    # a mass split at its bound is reported by the mass it gives
    two = cc.fit("two-mass", synthetic(truth, noise=1e-3, seed=3))
    share = two.parameters["m1"] / 1700.0
    if abs(share - 0.02) < 1e-4:
        assert any(n.startswith("m1 ran to its search bound") for n in two.notes)
    else:
        assert not any(n.startswith("m1 ran to") for n in two.notes)


def test_the_notes_of_a_well_determined_fit_are_empty(nhtsa):
    result = cc.fit("hybrid1", nhtsa)
    assert result.notes == ()
    assert all(result.standard_errors[k] < 0.05 * result.parameters[k] for k in ("k1", "k2", "c"))


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(model="hybrid3"), ValueError, "unknown model 'hybrid3'"),
    (dict(window=(0.5, 0.6)), ValueError, "outside the data"),
    (dict(window="later"), ValueError, "unknown window 'later'"),
    (dict(window=(0.0, 0.0002)), ValueError, "needs at least 5"),
    (dict(objective="jerk"), ValueError, "unknown objective 'jerk'"),
    (dict(weights={"jerk": 1.0}), ValueError, "weights may name"),
    (dict(initial={"k1": -1.0, "k2": 1e6, "c": 1e4}), ValueError, "initial k1 must be"),
    (dict(initial={"k1": 1.0}), ValueError, "initial guess lacks 'k2'"),
])
def test_bad_requests(kwargs, error, message):
    data = synthetic(TRUTHS[3])
    model = kwargs.pop("model", "hybrid1")
    with pytest.raises(error, match=message):
        cc.fit(model, data, **kwargs)


def test_bad_data():
    with pytest.raises(TypeError, match="Pulse or Kinematics"):
        cc.fit("kelvin", np.zeros(10))
    kin = synthetic(TRUTHS[1])
    no_mass = cc.Kinematics(kin.time, kin.crush, kin.velocity, kin.acceleration)
    with pytest.raises(ValueError, match="give mass="):
        cc.fit("kelvin", no_mass)
    with pytest.raises(ValueError, match="mass_split"):
        cc.fit("two-mass", kin, mass_split=1.5)


# -- model specifications, the registry and set-up errors ---------------------------------

def test_default_models_come_from_the_registry():
    classes = cc.MODELS.all_models().values()
    compared = [cls.name for cls in classes if cls.in_compare]
    two_phase = [cls.name for cls in classes if cls.compare_two_phase]
    assert fitting.DEFAULT_MODELS == (tuple(compared)
                                      + tuple(cc.TwoPhase(cc.get_model(n)).name for n in two_phase))
    assert "burgers" in fitting.DEFAULT_MODELS
    assert "kelvin+unloading" in fitting.DEFAULT_MODELS
    # the staged laws are compared with unloading only, the rate damper not at all
    assert "three-stage+unloading" in fitting.DEFAULT_MODELS
    assert "three-stage" not in fitting.DEFAULT_MODELS
    assert not any(n.startswith("rate-damper") for n in fitting.DEFAULT_MODELS)


def test_any_model_specification_fits():
    truth = example("kelvin")
    data = truth.crash(CASE_V0)
    by_name = cc.fit("kelvin", data)
    for spec in (cc.Kelvin, truth, "Kelvin-Voigt"):
        assert cc.fit(spec, data).parameters == by_name.parameters
    assert fitting.model_name(cc.Kelvin) == "kelvin"
    assert fitting.model_name(cc.TwoPhase(cc.Hybrid2)) == "hybrid2+unloading"


def test_a_two_phase_template_fits_as_its_name_does():
    truth = cc.TwoPhase(example("kelvin"), k_u=3e6, x_p=0.4)
    r = truth.crash(CASE_V0, t=np.arange(0.0, 0.25, 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=CASE_V0, mass=truth.m)
    by_name = cc.fit("kelvin+unloading", kin)
    by_template = cc.fit(cc.TwoPhase(cc.Kelvin), kin)
    assert isinstance(by_template.model, cc.TwoPhase)
    assert by_template.name == by_name.name == "kelvin+unloading"
    assert by_template.parameters == by_name.parameters
    # a two-phase model given with its parameters names its family
    assert cc.fit(truth, kin).parameters == by_name.parameters
    assert by_name.parameters["x_p"] == pytest.approx(0.4, rel=1e-4)


def test_results_carry_what_the_model_derives():
    hybrid = cc.fit("hybrid2", synthetic(TRUTHS[4]))
    assert set(hybrid.equivalents) == {"hybrid1", "hybrid2"}
    assert hybrid.hybrid2 is hybrid.equivalents["hybrid2"]
    kelvin = cc.fit("kelvin", synthetic(TRUTHS[1]))
    assert kelvin.equivalents == {} and kelvin.hybrid1 is None and kelvin.hybrid2 is None
    assert kelvin.coefficients is None and kelvin.constraints == {}
    # units in the report come from the parameters' declarations
    assert "N·s/m" in kelvin.report()
    assert set(kelvin.metrics) == set(cc.metrics.COMPARED)


def test_comparison_is_indexed_by_any_specification():
    comparison = cc.compare(synthetic(TRUTHS[3]), models=("kelvin", cc.Hybrid1))
    assert comparison["Hybrid_1"] is comparison[cc.Hybrid1] is comparison.best
    with pytest.raises(KeyError, match="no fit of 'maxwell'"):
        comparison["maxwell"]


def test_burgers_fits_nhtsa_10146(nhtsa):
    burgers = cc.fit("burgers", nhtsa)
    hybrid = cc.fit("hybrid2", nhtsa)
    # hybrid 2 is the Burgers model's limit c1 -> infinity: it fits at least as well
    assert burgers.statistics.sse <= hybrid.statistics.sse * (1 + 1e-6)
    assert set(burgers.parameters) == {"k1", "c1", "k2", "c2", "m"}


@pytest.mark.parametrize("kwargs, message", [
    (dict(window=(0.5, 0.6)), "outside the data"),
    (dict(window="later"), "unknown window"),
    (dict(window=(0.0, 0.0002)), "needs at least"),
    (dict(objective="jerk"), "unknown objective"),
    (dict(weights={"crush": -1.0}), "weights must be"),
    (dict(initial={"k1": 1.0}), "initial guess lacks"),
    (dict(v0=-3.0), "v0 must be"),
    (dict(mass_split=0.5), "mass_split applies to models with two masses"),
])
def test_set_up_problems_are_fit_errors(kwargs, message):
    with pytest.raises(cc.FitError, match=message):
        cc.fit("hybrid1", synthetic(TRUTHS[3]), **kwargs)


def test_a_two_phase_fit_refuses_the_options_it_chooses_itself():
    kin = cc.TwoPhase(TRUTHS[1], k_u=2e6).crash(V0)
    with pytest.raises(cc.FitError, match="weights, mass_split cannot be set"):
        cc.fit(cc.TwoPhase(cc.Kelvin), kin, weights={"crush": 1.0}, mass_split=0.5)
    # an explicit window given as an array is an option set, not a default
    with pytest.raises(cc.FitError, match="window cannot be set"):
        cc.fit("kelvin+unloading", kin, window=np.array([0.0, 0.1]))


def test_library_messages_name_no_command_line_flags():
    kin = synthetic(TRUTHS[1])
    no_mass = cc.Kinematics(kin.time, kin.crush, kin.velocity, kin.acceleration)
    for call in (lambda: cc.fit("kelvin", no_mass), lambda: cc.fit("kelvin", kin, mass_split=0.3),
                 lambda: cc.fit("two-mass", kin, mass_split=2.0),
                 lambda: cc.fit("kelvin+unloading", kin, objective="all")):
        with pytest.raises(cc.FitError) as info:
            call()
        assert "--" not in str(info.value)


def test_a_response_shared_by_two_parameter_sets_is_reported_as_not_identified():
    truth = example("two-mass")
    result = cc.fit("two-mass", truth.crash(CASE_V0))
    notes = [n for n in result.notes if n.startswith("not identified")]
    assert len(notes) == 1
    assert all(np.isnan(result.standard_errors[k]) for k in ("k1", "k2", "c1", "c2"))
    other = [m for m in result.model.equivalents().values() if m != result.model][0]
    np.testing.assert_allclose(other.crash(CASE_V0, t=result.response.time).crush,
                               result.response.crush, rtol=1e-9, atol=1e-12)

