"""The fitted test: one file gives one answer, the test is compared at the model's speed, and
the model's acceleration after the test's filter."""

import json

import numpy as np
import pytest

import crashctl as cc
from crashctl.cli import main


def test_a_file_read_and_fitted_gives_the_command_lines_answer(capsys):
    path = cc.datasets.path() / "v10146.093"
    api = cc.fit("kelvin", cc.read_nhtsa(path))
    assert main(["fit", str(path), "--model", "kelvin", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    for name, value in api.parameters.items():
        assert cli["parameters"][name] == pytest.approx(value, rel=1e-9)
    # the built-in, prepared pulse is the same test
    builtin = cc.fit("kelvin", cc.datasets.nhtsa_10146())
    assert builtin.parameters == pytest.approx(api.parameters, rel=1e-9)


def test_a_raw_pulse_can_still_be_fitted_as_it_is():
    raw = cc.read_nhtsa(cc.datasets.path() / "v10146.093")
    prepared = cc.fit("kelvin", raw)
    unfiltered = cc.fit("kelvin", raw.trim(0.0), prepare=False)
    assert unfiltered.test.metrics.peak_deceleration > 1.05 * prepared.test.metrics.peak_deceleration


def test_the_test_is_integrated_at_the_speed_the_model_runs_at():
    truth = cc.Kelvin(k=6e5, c=2e4, m=1500.0)
    response = truth.crash(15.0)
    pulse = cc.Pulse(response.time, response.acceleration, v0=15.0, mass=1500.0)
    result = cc.fit("kelvin", pulse, v0=20.0, prepare=False)
    assert result.test.v0 == 20.0
    np.testing.assert_allclose(result.test.velocity[0], 20.0)
    kin = cc.fit("kelvin", response, v0=20.0)
    assert kin.test.v0 == 20.0 and kin.test.velocity[0] == pytest.approx(20.0)


def test_a_free_mass_split_reaches_the_better_two_mass_optimum():
    # on [0, t_m] of the built-in test the usual starts all run into the valley where
    # the coupling goes rigid (cost 0.7485); seeds from fixed splits find 0.6941
    from crashctl.fitting.problem import _Problem, fit_window, objective_weights

    kin = cc.datasets.nhtsa_10146().integrate()
    result = cc.fit("two-mass", kin, window="tm", objective="kinematics")
    (start, stop), _ = fit_window(kin, "tm")
    problem = _Problem(cc.TwoMass, kin.window(start, stop), kin.v0, kin.mass,
                       objective_weights("kinematics", None), None)
    theta = problem.theta_of(result.parameters)
    assert float(problem.cost(np.atleast_2d(theta))[0]) < 0.6942


# ---------------------------------------------------------------------------
# the model's acceleration filtered like the test's

def _filtered_problem(cls, window=None, weights=None):
    from crashctl.fitting.problem import _Problem

    kin = cc.Kelvin(k=4e5, c=2.5e4, m=1500.0).crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    seg = kin if window is None else kin.window(*window)
    weights = weights or {"crush": 1.0, "velocity": 1.0, "acceleration": 1.0}
    return kin, _Problem(cls, seg, 15.0, 1500.0, weights, cfc=60.0,
                         record_end=float(kin.time[-1]))


@pytest.mark.parametrize("window", [None, (0.0, 0.08), (0.02, 0.1)])
def test_the_model_acceleration_is_filtered_over_the_whole_record(window):
    # as the test was: from impact (zero before) to the record's end, then cut to the window
    from crashctl.filters import cfc_filter_from_rest

    kin, problem = _filtered_problem(cc.Kelvin, window)
    theta = np.log([[3e5, 2e4]])
    Y, _ = problem.evaluate(theta, jacobian=False)
    model = cc.Kelvin(k=3e5, c=2e4, m=1500.0).crash(15.0, t=kin.time)
    expected = cfc_filter_from_rest(model.acceleration, 1e-4, 60)
    inside = (kin.time >= problem.t[0]) & (kin.time <= problem.t[-1])
    scale = np.abs(expected).max()
    np.testing.assert_allclose(Y[0, 2], expected[inside], rtol=0, atol=1e-9 * scale)
    # crush and velocity are compared as they are
    np.testing.assert_allclose(Y[0, 0], model.crush[inside], rtol=0, atol=1e-12)
    # the jump at impact is smoothed: the filtered start is about half the exact one
    if window is None:
        assert 0.45 < Y[0, 2, 0] / model.acceleration[0] < 0.6


@pytest.mark.parametrize("cls", [cc.Kelvin, cc.Hybrid1])
def test_the_filtered_jacobian_matches_central_differences(cls):
    kin, problem = _filtered_problem(cls, (0.0, 0.1))
    theta = np.log([3e5, 2e4]) if cls is cc.Kelvin else np.log([1e5, 1.2e6, 3e4])
    r, J = problem.residuals(theta[None])
    h = 1e-6
    for j in range(theta.size):
        step = np.zeros_like(theta)
        step[j] = h
        rp, _ = problem.residuals((theta + step)[None], jacobian=False)
        rm, _ = problem.residuals((theta - step)[None], jacobian=False)
        np.testing.assert_allclose(J[0, j], (rp[0] - rm[0]) / (2 * h), rtol=0,
                                   atol=1e-6 * np.abs(J[0, j]).max())
    A, g, cost = problem.normal(theta[None])
    np.testing.assert_allclose(cost[0], r[0] @ r[0], rtol=1e-12)
    np.testing.assert_allclose(A[0], J[0] @ J[0].T, rtol=1e-12)


def test_a_crush_objective_is_untouched_by_the_filter_class():
    from crashctl.fitting.problem import _Problem

    kin = cc.Kelvin(k=4e5, c=2.5e4, m=1500.0).crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    theta = np.log([[3e5, 2e4], [5e5, 1e4]])
    plain = _Problem(cc.Kelvin, kin, 15.0, 1500.0, {"crush": 1.0})
    told = _Problem(cc.Kelvin, kin, 15.0, 1500.0, {"crush": 1.0}, cfc=60.0)
    assert told.cfc is None and told.test_cfc == 60.0
    for a, b in zip(plain.normal(theta, stride=7), told.normal(theta, stride=7)):
        np.testing.assert_array_equal(a, b)


def test_a_fit_states_the_filtered_acceleration_statistics():
    # the result's acceleration statistics are those of the filtered model,
    # and the weighted sum of the signals' SSEs is the objective's cost
    from crashctl.fitting.result import _result, filtered_acceleration, goodness_of_fit
    from crashctl.fitting.starts import _candidates, _pick_starts
    from crashctl.fitting.optimiser import _levenberg_marquardt

    kin, problem = _filtered_problem(cc.Hybrid1)
    starts = _pick_starts(problem, _candidates(problem, kin.metrics))
    theta, cost, _, normal = _levenberg_marquardt(problem, starts[:1], max_iter=200)
    result = _result(problem, theta[0], cost[0], normal[0], kin, kin, (0.0, kin.time[-1]),
                     "end", problem.weights, len(starts), 0)
    assert result.filter_class == 60.0
    acc = filtered_acceleration(result.response, 60.0)
    np.testing.assert_array_equal(result.compared_acceleration, acc)
    expected = goodness_of_fit(kin.acceleration, acc, 3)
    assert result.statistics_by_signal["acceleration"].sse == pytest.approx(expected.sse, rel=1e-12)
    weighted = sum((problem.scale[i] ** 2) * result.statistics_by_signal[s].sse
                   for i, s in enumerate(problem.signals))
    assert weighted == pytest.approx(cost[0], rel=1e-9)
    text = result.report()
    assert "filtered at CFC 60" in text
    # 2 x 100 Hz x 0.25 s independent samples of the 2500
    assert result.statistics.n_eff == pytest.approx(50.0, rel=1e-9)
    assert "n_eff = 50 independent samples" in text
    assert result.as_dict()["filter_class"] == 60.0


def test_the_filter_class_a_fit_compares_with():
    from crashctl.fitting.problem import filter_class
    from crashctl.errors import FitError

    raw = cc.datasets.nhtsa_10146(prepared=False)
    assert raw.channel.filter_class is None and filter_class(raw) == 60.0
    assert filter_class(raw, prepare=False) is None
    assert filter_class(cc.datasets.nhtsa_10146(cfc=180)) == 180.0
    assert filter_class(cc.datasets.camry_9692()) == 60.0
    kin = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    assert filter_class(kin) is None and filter_class(kin, 60) == 60.0
    for bad in (0, -60, "60", True, float("nan")):
        with pytest.raises(FitError, match="cfc must be a positive"):
            filter_class(kin, bad)


def test_filtering_needs_uniform_samples():
    from crashctl.errors import FitError
    from crashctl.fitting.problem import _Problem

    t = np.concatenate([np.arange(0.0, 0.1, 1e-4), np.arange(0.1, 0.2, 2e-4)])
    kin = cc.Kelvin(k=4e5, c=2.5e4, m=1500.0).crash(15.0, t=t)
    with pytest.raises(FitError, match="uniformly sampled"):
        _Problem(cc.Kelvin, kin, 15.0, 1500.0, {"crush": 1.0, "acceleration": 1.0}, cfc=60.0)
