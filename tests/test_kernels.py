"""The compiled kernels against numpy/LAPACK and against the independent state-space path."""

import numpy as np
import pytest
from scipy.linalg import expm
from hypothesis import given, settings
from hypothesis import strategies as st

import crashctl as cc
from crashctl import _kernels, modal
from crashctl.fitting.problem import _normal_equations, _Problem, _rational_response
from crashctl.sweep import model_metrics

from strategies import any_model, hybrids_by_roots, speeds


def roots_of(den):
    out = np.empty(len(den) - 1, complex)
    _kernels.monic_roots(np.asarray(den, float), out)
    return out


def assert_same_roots(ours, reference, rtol):
    scale = max(np.abs(reference).max(), 1e-300)
    left = list(reference)
    for r in ours:
        j = int(np.argmin([abs(r - q) for q in left]))
        assert abs(r - left[j]) <= rtol * scale, (ours, reference)
        left.pop(j)


def assert_exact_symmetry(roots):
    """Each root is exactly real, or its exact conjugate is among the roots."""
    for r in roots:
        if r.imag != 0:
            assert np.conj(r) in list(roots), roots


root = st.floats(0.01, 1e3)


@st.composite
def monic_polynomials(draw):
    """Monic real polynomials of degree 1-4 from chosen roots: real, complex pairs,
    near-repeated, and an exact zero root (the Maxwell model's permanent set)."""
    degree = draw(st.integers(1, 4))
    roots = []
    while len(roots) < degree:
        kind = draw(st.sampled_from(["real", "pair", "near", "zero"]))
        a = -draw(root)
        if kind == "pair" and len(roots) <= degree - 2:
            b = draw(root)
            roots += [complex(a, b), complex(a, -b)]
        elif kind == "near" and len(roots) <= degree - 2:
            roots += [a, a * (1 + draw(st.floats(1e-6, 1e-2)))]
        elif kind == "zero" and 0 not in roots:
            roots.append(0.0)
        else:
            roots.append(a)
    return np.poly(roots).real, np.array(roots, complex)


@settings(max_examples=300, deadline=None)
@given(monic_polynomials())
def test_monic_roots_agree_with_the_chosen_roots_and_are_exactly_symmetric(case):
    den, truth = case
    ours = roots_of(den)
    n = truth.size
    eps = np.finfo(float).eps
    scale = max(np.abs(truth).max(), 1e-300)
    left = list(ours)
    for i, r in enumerate(truth):
        # the perturbation of a root of multiplicity k by rounded coefficients:
        # (eps sum|c_j r^j| / prod |r - other roots|) ** (1/k)
        gaps = np.abs(r - np.delete(truth, i))
        same = gaps <= 1e-12 * scale
        k = 1 + int(same.sum())
        size = np.abs(den) @ np.abs(r) ** np.arange(n, -1, -1)
        tol = 1e-10 * scale + 30 * (eps * size / max(np.prod(gaps[~same]), 1e-300)) ** (1 / k)
        j = int(np.argmin(np.abs(np.array(left) - r)))
        assert abs(left[j] - r) <= tol, (ours, truth)
        left.pop(j)
    assert_exact_symmetry(ours)
    if den[-1] == 0:
        assert 0j in list(ours)


@settings(max_examples=200, deadline=None)
@given(hybrids_by_roots())
def test_cubic_roots_of_awkward_hybrids(case):
    model, kind = case
    den = model.characteristic_polynomial()
    ours = roots_of(den)
    # against np.roots, itself only as accurate as the roots are conditioned: a
    # root of multiplicity k is determined to about eps**(1/k)
    rtol = {"double": 1e-6, "triple": 1e-4, "near-double": 1e-6, "near-complex": 1e-6}.get(kind, 1e-10)
    assert_same_roots(ours, model.poles(), rtol=rtol)
    assert_exact_symmetry(ours)
    if kind == "real":
        assert (ours.imag == 0).all()


def test_degree_four_pairs_are_made_exactly_conjugate():
    model = cc.TwoMass(m1=300.0, m2=800.0, k1=1.3e3, k2=1.4e3, c1=2.3e3, c2=160.0)
    ours = roots_of(model.characteristic_polynomial())
    assert_exact_symmetry(ours)
    assert (ours.imag != 0).sum() == 2 and (ours.imag == 0).sum() == 2
    assert_same_roots(ours, np.roots(model.characteristic_polynomial()), rtol=1e-12)


@settings(deadline=None)  # the first call compiles
@given(st.integers(1, 6), st.integers(0, 2 ** 32 - 1))
def test_small_solve_matches_lapack(n, seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n)) + n * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(_kernels._solve(M, b), np.linalg.solve(M, b), rtol=1e-10, atol=1e-12)


def test_singular_solve_is_nan():
    assert np.isnan(_kernels._solve(np.ones((2, 2)), np.ones(2))).all()


def test_stored_residuals_normal_equations():
    rng = np.random.default_rng(3)
    r, J = rng.normal(size=(4, 50)), rng.normal(size=(4, 3, 50))
    r[2, 7] = np.inf
    A, g, cost = _normal_equations(r, J)
    assert cost[2] == np.inf
    np.testing.assert_allclose(cost[[0, 1, 3]], (r[[0, 1, 3]] ** 2).sum(axis=1), rtol=1e-12)
    for s in (0, 1, 3):
        np.testing.assert_allclose(A[s], J[s] @ J[s].T, rtol=1e-12)
        np.testing.assert_allclose(g[s], J[s] @ r[s], rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(any_model(), st.booleans())
def test_fit_response_matches_the_state_space_kernel(model, uniform):
    """The residue-expansion signals of a fit against crash_batch (matrix exponential path)."""
    cls = type(model)
    names = [n for n in cls.parameter_names()]
    t = np.linspace(0.0, 0.2, 400)
    if not uniform:
        t = np.sort(np.concatenate([[0.0], np.random.default_rng(1).uniform(0, 0.2, 399)]))
    num, den = cls.crash_polynomials(**model.parameters)
    num, den = np.atleast_2d(num).astype(float), np.atleast_2d(den).astype(float)
    dt = modal._uniform_step(t) if uniform else None
    Y, *_, status = _rational_response(num, den, np.zeros((1, 0, num.shape[1])),
                                               np.zeros((1, 0, den.shape[1])), t, [0, 1, 2], dt=dt)
    if status[0] != 0:
        return  # near-repeated poles: the fit itself uses the state-space kernel then
    ref = cls.crash_batch(1.0, t, outputs=("crush", "velocity", "acceleration"),
                          **{k: np.array([v]) for k, v in model.parameters.items()})[0]
    for o in range(3):
        assert np.abs(Y[0, o] - ref[o]).max() <= 1e-8 * np.abs(ref[o]).max(), (model, o)
    assert names


def test_non_finite_coefficients_are_flagged():
    num = np.array([[1.0, np.nan]])
    den = np.array([[1.0, 2.0, 3.0]])
    *_, status = _rational_response(num, den, np.zeros((1, 0, 2)), np.zeros((1, 0, 3)),
                                            np.linspace(0, 1, 10), [0])
    assert status[0] == 2


@settings(max_examples=80, deadline=None)
@given(any_model(), speeds)
def test_model_metrics_satisfy_their_defining_equations(model, v0):
    """Each event checked on the matrix exponential: the velocity vanishes at t_m, the
    acceleration at separation; and the same events as the sampled, refined response."""
    ours = model_metrics(model, v0)
    A, _, z1, C, _ = model._system
    rows = model._crash_output_rows

    def state(t):
        return C[list(rows[:3])] @ (expm(A * t) @ (v0 * z1))

    ref = model.crash(v0).metrics
    if np.isfinite(ref.time_of_max_crush):
        x, v, a = state(ours["time_of_max_crush"])
        assert abs(v) <= 1e-8 * v0
        assert ours["max_crush"] == pytest.approx(x, rel=1e-9)
        # the same (first) maximum: a wrong zero would be far off
        assert ours["time_of_max_crush"] == pytest.approx(ref.time_of_max_crush, rel=1e-4)
    if np.isfinite(ref.separation_time) and np.isfinite(ours["separation_time"]):
        x, v, a = state(ours["separation_time"])
        assert abs(a) <= 1e-8 * ours["peak_deceleration"]
        assert ours["rebound_velocity"] == pytest.approx(v, rel=1e-8, abs=1e-10 * v0)
        assert ours["separation_time"] == pytest.approx(ref.separation_time, rel=1e-4)


@pytest.mark.parametrize("cls", [cc.SpringMass, cc.Kelvin, cc.Maxwell, cc.Hybrid1, cc.Hybrid2,
                                 cc.TwoMass])
def test_fused_normal_equations_match_the_stored_residuals(cls):
    """Problem.normal (one compiled pass per set) against the stored residuals,
    on a thinned record, with two objectives, including a near-repeated-pole set
    (state-space fallback) and an overflowing one."""
    kin = cc.Kelvin(k=5e5, c=2.5e4, m=1400.0).crash(14.0)
    rng = np.random.default_rng(5)
    for weights in ({"crush": 1.0}, {"crush": 1.0, "velocity": 0.5, "acceleration": 0.2}):
        problem = _Problem(cls, kin, 14.0, 1400.0, weights)
        theta = np.log(10 ** rng.uniform(3, 6, (4, len(problem.names))))
        theta[3] = 800.0  # exp overflows
        for stride in (1, 7):
            with np.errstate(over="ignore", invalid="ignore"):
                A, g, cost = problem.normal(theta, stride=stride)
            r, J = problem.residuals(theta[:3], stride=stride)
            A0, g0, c0 = _normal_equations(r, J)
            np.testing.assert_allclose(cost[:3], c0, rtol=1e-10)
            np.testing.assert_allclose(g[:3], g0, rtol=1e-8, atol=1e-10 * np.abs(g0).max())
            np.testing.assert_allclose(A[:3], A0, rtol=1e-8, atol=1e-10 * np.abs(A0).max())
            assert cost[3] == np.inf
            np.testing.assert_allclose(problem.cost(theta[:3], stride=stride), c0, rtol=1e-10)


def test_fused_normal_equations_fall_back_for_repeated_poles():
    # a critically damped Kelvin model: a double pole, fitted through the state-space kernel
    kin = cc.Kelvin(k=4e5, c=2e4, m=1000.0).crash(10.0)
    problem = _Problem(cc.Kelvin, kin, 10.0, 1000.0, {"crush": 1.0})
    k = 4e5
    theta = np.log([[k, 2 * np.sqrt(k * 1000.0)]])
    A, g, cost = problem.normal(theta)
    r, J = problem.residuals(theta)
    A0, g0, c0 = _normal_equations(r, J)
    assert np.isfinite(cost).all()
    np.testing.assert_allclose(cost, c0, rtol=1e-12)
    np.testing.assert_allclose(A, A0, rtol=1e-12)


@pytest.mark.parametrize("truth", [[-1e-3, -2e-3, -1e10], [-0.01 + 1j, -0.01 - 1j, -1e9],
                                   [-1e-4 + 1e-2j, -1e-4 - 1e-2j, -3e8]])
def test_cubic_with_one_root_far_larger_than_the_others(truth):
    # the discriminant loses its digits here: only the large root may come from it
    truth = np.array(truth, complex)
    ours = roots_of(np.poly(truth).real)
    for r in truth:
        assert np.abs(ours - r).min() <= 1e-9 * abs(r), (ours, truth)
    assert_exact_symmetry(ours)


def test_fit_response_takes_the_expansion_for_stiff_well_separated_poles():
    # poles 1e7 apart in size but far from repeated: not a state-space fallback
    kin = cc.Kelvin(k=5e5, c=2.5e4, m=1000.0).crash(14.0)
    problem = _Problem(cc.Hybrid1, kin, 14.0, 1000.0, {"crush": 1.0})
    theta = np.log([[1.2e5, 1.5e11, 1.37]])
    cost = problem.cost(theta)
    r, _ = problem.residuals(theta, jacobian=False)
    assert np.isfinite(cost[0])
    assert cost[0] == pytest.approx(float(r[0] @ r[0]), rel=1e-9)


def test_signal_orders_need_not_be_sorted():
    num, den = cc.Kelvin.crash_polynomials(k=4e5, c=2e4, m=1500.0)
    num, den = np.atleast_2d(num), np.atleast_2d(den)
    t = np.linspace(0, 0.1, 5)
    args = (num, den, np.zeros((1, 0, 1)), np.zeros((1, 0, 3)), t)
    Y_sorted = _rational_response(*args, [0, 2])[0]
    Y_reversed = _rational_response(*args, [2, 0])[0]
    np.testing.assert_array_equal(Y_reversed[0, ::-1], Y_sorted[0])


def test_a_double_complex_pair_stays_complex():
    # the eigensolver splits each double root by ~sqrt(eps); the halves must still pair up
    truth = np.array([-1 + 0.015625j, -1 - 0.015625j] * 2)
    ours = roots_of(np.poly(truth).real)
    assert (ours.imag != 0).all()
    assert_exact_symmetry(ours)
    for r in truth:
        assert np.abs(ours - r).min() <= 1e-5
