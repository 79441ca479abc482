"""Fitting several measured signals at once: crush with the barrier force and further
accelerometers, per-signal statistics, and the errors of signals that do not fit the test."""

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import trapezoid

import crashctl as cc
from crashctl.errors import FitError
from crashctl.fitting.problem import _Problem, measured_signals, signal_weights

TRUTH = cc.TwoMass(m1=300.0, m2=1200.0, k1=8e5, k2=1.5e6, c1=1.2e4, c2=2e4)
V0 = 15.0


@pytest.fixture(scope="module")
def synthetic():
    response = TRUTH.crash(V0)
    return response, cc.BarrierForce(response.time, response.barrier_force)


def _relative_errors(result):
    return {k: abs(result.parameters[k] / v - 1) for k, v in TRUTH.parameters.items()}


def test_crush_and_force_recover_a_two_mass_model(synthetic):
    response, force = synthetic
    joint = cc.fit("two-mass", response, force=force)
    assert max(_relative_errors(joint).values()) < 1e-6
    assert joint.objective == {"crush": 1.0, "force": 1.0}
    stats = joint.statistics_by_signal
    assert joint.signal_units["force"] == "N"
    assert stats["force"].rsquare == pytest.approx(1.0, abs=1e-12)
    assert stats["force"].rmse < 1e-6 * force.peak_force
    # the force tells the crush's two equivalent sets apart: every parameter has an error
    assert not any("not identified" in n for n in joint.notes)
    assert all(np.isfinite(v) for v in joint.standard_errors.values())
    assert "force" in joint.to_pandas("statistics").index


def test_crush_alone_does_not_identify_the_two_mass_model(synthetic):
    response, _ = synthetic
    alone = cc.fit("two-mass", response)
    # the same crush, but another parameter set (TwoMass.equivalents) or no standard errors
    assert alone.statistics.rmse < 1e-9
    assert max(_relative_errors(alone).values()) > 1e-2 or any(
        "not identified" in n for n in alone.notes)


def test_a_channel_of_the_front_mass_is_fitted_in_its_own_unit(synthetic):
    response, force = synthetic
    a1 = response.outputs[list(response.output_labels).index("a1")]
    result = cc.fit("two-mass", response, force=force, channels={"a1": a1},
                    weights={"crush": 1.0, "force": 0.5, "a1": 2.0})
    assert result.objective == {"crush": 1.0, "force": 0.5, "a1": 2.0}
    assert max(_relative_errors(result).values()) < 1e-6
    assert result.signal_units["a1"] == "m/s²"
    assert result.statistics_by_signal["a1"].rsquare == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("cfc", [None, 60.0])
def test_the_jacobian_of_several_signals_matches_finite_differences(synthetic, cfc):
    response, _ = synthetic
    force = cc.BarrierForce(response.time, response.barrier_force, filter_class=cfc)
    a1 = response.outputs[list(response.output_labels).index("a1")]
    measured = measured_signals(cc.TwoMass, response, response, force, {"a1": a1})
    weights = signal_weights("kinematics", None, [m.name for m in measured])
    problem = _Problem(cc.TwoMass, response, V0, TRUTH.total_mass, weights, None,
                       measured=measured)
    assert problem.signals == ["crush", "velocity", "force", "a1"]
    theta = np.array(problem.theta_of(TRUTH.parameters)) + 0.05
    r, J = problem.residuals(theta[None])
    h = 1e-6
    for j in range(theta.size):
        step = np.zeros(theta.size)
        step[j] = h
        up = problem.residuals((theta + step)[None], jacobian=False)[0][0]
        down = problem.residuals((theta - step)[None], jacobian=False)[0][0]
        fd = (up - down) / (2 * h)
        assert np.abs(J[0, j] - fd).max() < 1e-6 * np.abs(fd).max()
    # the normal equations the optimiser uses are those of these residuals
    A, g, cost = problem.normal(theta[None])
    np.testing.assert_allclose(A[0], J[0] @ J[0].T, rtol=1e-10, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(g[0], J[0] @ r[0], rtol=1e-10, atol=1e-12 * np.abs(g).max())
    assert cost[0] == pytest.approx(float(r[0] @ r[0]), rel=1e-12)


def test_signals_that_do_not_fit_the_test_are_refused(synthetic):
    response, force = synthetic
    t = response.time
    coarse = cc.BarrierForce(t[::4], response.barrier_force[::4])
    with pytest.raises(FitError, match="more coarsely than the test"):
        cc.fit("two-mass", response, force=coarse)
    short = cc.BarrierForce(t[: t.size // 2], response.barrier_force[: t.size // 2])
    with pytest.raises(FitError, match="not the fitted window"):
        cc.fit("two-mass", response, force=short)
    a1 = response.outputs[list(response.output_labels).index("a1")]
    with pytest.raises(FitError, match="has 10 samples"):
        cc.fit("two-mass", response, channels={"a1": a1[:10]})
    bad = a1.copy()
    bad[7] = np.nan
    with pytest.raises(FitError, match="non-finite"):
        cc.fit("two-mass", response, channels={"a1": bad})
    with pytest.raises(FitError, match="'a3' is not an output of TwoMass: its further outputs "
                                       "are x1, v1, a1"):
        cc.fit("two-mass", response, channels={"a3": a1})
    with pytest.raises(FitError, match="not an output of Kelvin"):
        cc.fit("kelvin", response, channels={"a1": a1})
    with pytest.raises(FitError, match="weights may name"):
        cc.fit("two-mass", response, weights={"crush": 1.0, "force": 1.0})
    with pytest.raises(FitError, match="must be a BarrierForce"):
        cc.fit("two-mass", response, force=response.barrier_force)
    with pytest.raises(FitError, match="force cannot be set"):
        cc.fit("two-stage+unloading", response, force=force)


def test_a_single_mass_model_fits_its_force_as_m_times_deceleration():
    truth = cc.Kelvin(k=6e5, c=2e4, m=1500.0)
    response = truth.crash(V0)
    result = cc.fit("kelvin", response, force=cc.BarrierForce(response.time,
                                                              response.barrier_force))
    assert result.parameters["k"] == pytest.approx(6e5, rel=1e-8)
    assert result.parameters["c"] == pytest.approx(2e4, rel=1e-8)


# ---------------------------------------------------------------------------
# the built-in tests with their barrier forces

def _real(name):
    if name == "10146":
        return cc.datasets.nhtsa_10146(), cc.datasets.nhtsa_10146_barrier_force()
    return cc.datasets.camry_8545(), cc.datasets.camry_8545_barrier_force()


#: the joint crush + force two-mass fits as documented (parameters, per-signal RMSE in SI units)
DOCUMENTED = {
    "10146": {"parameters": {"m1": 433.76, "m2": 1285.24, "k1": 1.41463e6, "k2": 105712.0,
                             "c2": 27415.9},
              "rmse": {"crush": 0.0324353, "force": 59923.1}},
    "8545": {"parameters": {"m1": 397.862, "m2": 1266.14, "k1": 1.75119e6, "k2": 79822.4,
                            "c2": 29501.9},
             "rmse": {"crush": 0.0300374, "force": 84899.9}},
}


@pytest.fixture(scope="module", params=sorted(DOCUMENTED))
def real_fit(request):
    pulse, force = _real(request.param)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return request.param, force, cc.fit("two-mass", pulse, force=force)


def test_the_documented_real_fits_are_what_the_code_computes(real_fit):
    name, _, result = real_fit
    expected = DOCUMENTED[name]
    for k, v in expected["parameters"].items():
        assert result.parameters[k] == pytest.approx(v, rel=1e-3), k
    for k, v in expected["rmse"].items():
        assert result.statistics_by_signal[k].rmse == pytest.approx(v, rel=1e-3), k


def test_real_joint_fits_are_plausible(real_fit):
    _, force, result = real_fit
    stats = result.statistics_by_signal
    assert stats["crush"].rsquare > 0.94
    assert stats["force"].rsquare > 0.8
    # impulse consistency: the model's force over the record carries the measured impulse
    # (within 15 %: 10 % short on 10146, whose model rebounds later than the test)
    t = result.response.time
    model_impulse = trapezoid(result.response.barrier_force, t)
    assert model_impulse == pytest.approx(force.impulse(stop=t[-1]), rel=0.15)
    # the front mass is the lighter, and both are determined
    assert result.parameters["m1"] < result.parameters["m2"]
    assert result.standard_errors["m1"] < 0.15 * result.parameters["m1"]


def test_the_engine_accelerometer_joins_crush_and_force():
    pulse, force = _real("10146")
    engine = cc.datasets.nhtsa_10146_engine()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = cc.fit("two-mass", pulse, force=force, channels={"a1": engine})
    stats = result.statistics_by_signal
    assert set(stats) >= {"crush", "force", "a1"}
    assert result.signal_units["a1"] == "m/s²"
    assert stats["a1"].rsquare > 0.3 and stats["force"].rsquare > 0.8
    assert "a1: RMSE" in result.report()


# ---- two-phase models with a force record ----------------------------------------

def _two_phase_truth():
    return cc.TwoPhase(cc.TwoMass(m1=300.0, m2=1200.0, k1=8e5, k2=1.5e6, c1=1.2e4, c2=2e4),
                       k_u=6e6, x_p=0.3)


def test_a_two_phase_responses_barrier_force_carries_its_momentum():
    # a fine grid: with x_p given the front's force jumps at the switch
    t = np.arange(0.0, 0.3, 1e-6)
    for model in (_two_phase_truth(),
                  cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)):
        r = model.crash(15.0, t=t)
        f = r.barrier_force
        # the barrier's impulse is the change of the total momentum, m ΔV
        assert trapezoid(f, t) == pytest.approx(model.total_mass * r.metrics.delta_v, rel=1e-5)
        assert np.all(f[t > r.metrics.separation_time] == 0.0)
    # the two-mass front: k1 x1 + c1 x1' until m2 stops, then k_u (x1 - x_p)
    t = t[::100]
    r = _two_phase_truth().crash(15.0, t=t)
    s, before = r.switch, t <= r.switch["t_m"]
    np.testing.assert_allclose(r.barrier_force[before],
                               8e5 * r.output("x1")[before] + 1.2e4 * r.output("v1")[before])
    unloading = (t > s["t_m"]) & (t <= s["t_sep"])
    np.testing.assert_allclose(r.barrier_force[unloading],
                               6e6 * (r.output("x1")[unloading] - 0.3))


def test_two_mass_unloading_is_identified_from_crush_and_force():
    truth = _two_phase_truth()
    t = np.arange(0.0, 0.25, 1e-4)
    r = truth.crash(15.0, t=t)
    result = cc.fit("two-mass+unloading", r, force=cc.BarrierForce(t, r.barrier_force))
    expected = {**truth.loading.parameters, "k_u": 6e6, "x_p": 0.3}
    for k, v in expected.items():
        assert result.parameters[k] == pytest.approx(v, rel=1e-6), k
    assert set(result.statistics_by_signal) >= {"crush", "velocity", "force"}
    assert result.statistics_by_signal["force"].rmse < 1e-6 * r.barrier_force.max()
    assert result.signal_units["force"] == "N"
    assert any("(crush, velocity and force)" in n for n in result.notes)
    # the force tells the two equivalent loading sets apart: no note of a second one
    assert not any("loading laws give the same loading response" in n for n in result.notes)


#: the joint crush + force two-mass+unloading fits as the README gives them
DOCUMENTED_TWO_PHASE = {
    "10146": {"k2": 825510.0, "k_u": 8.58681, "rmse_crush": 0.0128452, "force_r2": 0.360365,
              "rebound": 86.6},
    "8545": {"k2": 1e-6, "k_u": 77353.6, "rmse_crush": 0.00869394, "force_r2": 0.554917,
             "rebound": -17.1},
}


@pytest.mark.parametrize("name", sorted(DOCUMENTED_TWO_PHASE))
def test_the_documented_two_phase_joint_fits_degenerate(name):
    pulse, force = _real(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = cc.fit("two-mass+unloading", pulse, force=force)
    expected = DOCUMENTED_TWO_PHASE[name]
    p, stats = result.parameters, result.statistics_by_signal
    # the front releases almost at once (k_u far below k1) and the force is poorly followed
    assert p["k_u"] == pytest.approx(expected["k_u"], rel=1e-2)
    assert p["k_u"] < 0.1 * p["k1"]
    assert stats["crush"].rmse == pytest.approx(expected["rmse_crush"], rel=1e-3)
    assert stats["force"].rsquare == pytest.approx(expected["force_r2"], abs=1e-3)
    assert result.metrics["rebound_velocity"]["error_percent"] == pytest.approx(
        expected["rebound"], abs=0.15)
    if expected["k2"] < 1:
        assert any(n.startswith("k2 ran to its search bound") for n in result.notes)
    else:
        assert p["k2"] == pytest.approx(expected["k2"], rel=1e-3)
    text = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text(
        encoding="utf-8").split())
    assert f"R² {stats['force'].rsquare:.2f}" in text and \
        f"{1e3 * stats['crush'].rmse:.1f} mm" in text, name
