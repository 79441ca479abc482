"""The modal kernel (crashctl.modal) against references computed independently.

References: ``scipy.linalg.expm`` (scaling and squaring, no eigenvalues), eigenvectors,
``scipy.signal`` partial fractions, closed forms of divided differences, 80-digit
``decimal`` arithmetic, a Lyapunov equation and adaptive quadrature.
"""

import math
from decimal import Decimal, localcontext

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sig
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import least_squares

import crashctl as cc
from crashctl import modal


# -- helpers ------------------------------------------------------------------------------

def expm_response(A, z0, C, t):
    """C expm(A t) z0 for each t: the reference (no eigen-decomposition involved)."""
    return np.stack([C @ sla.expm(A * ti) @ z0 for ti in np.ravel(t)], axis=-1)


def companion(roots):
    """Companion matrix of prod (s - r): the most non-normal realization (Jordan if repeated)."""
    c = np.poly(roots).real
    n = c.size - 1
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -c[1:][::-1]
    return A


def orthogonal(n, seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    return q * np.sign(np.diag(r))


def block(kind, lam, mult=1, delta=0.0):
    """Real block with eigenvalue(s) `lam`.

    kind "real": [lam]; "pair": rotation block of lam, conj(lam); "pair2" / "nearpair": two
    coupled rotation blocks of lam and lam (1 + delta) (a double pair if delta = 0);
    "jordan": a real Jordan block of size `mult` (coupling |lam|, or 1 at lam = 0);
    "near": upper-triangular, eigenvalues lam (1 + j delta), j < mult, coupled like a Jordan
    block, so the eigenvectors are nearly parallel (what a companion matrix does).
    """
    lam = complex(lam)
    s = abs(lam) if abs(lam) > 0 else 1.0
    if kind == "pair":
        a, b = lam.real, lam.imag
        return np.array([[a, b], [-b, a]])
    if kind in ("pair2", "nearpair"):   # two pairs lam, lam (1 + delta), coupled by |lam| I
        return np.block([[block("pair", lam), s * np.eye(2)],
                         [np.zeros((2, 2)), block("pair", lam * (1 + delta))]])
    if kind == "real":
        return np.array([[lam.real]])
    diag = lam.real * (1 + delta * np.arange(mult)) if kind == "near" else np.full(mult, lam.real)
    return np.diag(diag) + s * np.eye(mult, k=1)


def rel_err(y, ref):
    return np.abs(np.asarray(y) - ref).max() / np.abs(ref).max()


# -- random stable / marginal matrices with chosen eigen-structure --------------------------

@st.composite
def eigen_structures(draw):
    """(A, eigenvalue list, has_cluster) for 2x2 .. 4x4 real matrices, orthogonally rotated.

    Components: simple real roots, a zero root, complex pairs (some purely imaginary), real
    Jordan blocks (defective: (s+a)^2, (s+a)^3), nearly repeated real roots
    (relative splits 1e-9 .. 1e-2 for pairs, .. 5e-4 for triples, non-normal), a double
    complex pair (defective) and two nearly equal complex pairs. Roots of different
    components are kept apart.
    """
    scale = draw(st.floats(-1.0, 2.0).map(lambda e: 10.0 ** e))
    n_target = draw(st.integers(2, 4))
    comps, size = [], 0
    while size < n_target:
        room = n_target - size
        options = ["real", "zero", "jordan2", "near2"] + (["pair", "imag"] if room >= 2 else [])
        options += ["jordan3", "near3"] if room >= 3 else []
        options += ["pair2", "nearpair"] * 2 if room >= 4 else []
        options = [o for o in options if (o not in ("jordan2", "near2") or room >= 2)]
        kind = draw(st.sampled_from(options))
        r = draw(st.floats(0.05, 1.0))
        if kind == "real":
            comps.append(("real", -scale * r, 1, 0.0))
        elif kind == "zero":
            comps.append(("real", 0.0, 1, 0.0))
        elif kind in ("pair", "imag"):
            w = scale * draw(st.floats(0.1, 1.0))
            sigma = 0.0 if kind == "imag" else -scale * r
            comps.append(("pair", complex(sigma, w), 2, 0.0))
        elif kind in ("pair2", "nearpair"):
            w = scale * draw(st.floats(0.1, 1.0))
            sigma = -scale * r * draw(st.sampled_from([0.0, 1.0]))
            delta = 0.0 if kind == "pair2" else draw(st.floats(-9.0, -3.3).map(lambda e: 10.0 ** e))
            comps.append((kind, complex(sigma, w), 4, delta))
        elif kind.startswith("jordan"):
            m = int(kind[-1])
            comps.append(("jordan", -scale * r, m, 0.0))
        else:
            m = int(kind[-1])
            # near-triples only below CLUSTER_TOL (above it the residue formula loses
            # ~eps / gap^2, 1e-10 at gap 1e-3: see the report)
            delta = draw(st.floats(-9.0, -2.0 if m == 2 else -3.3).map(lambda e: 10.0 ** e))
            comps.append(("near", -scale * r, m, delta))
        size += comps[-1][2]
    assume(size == n_target)
    eig_sets = []
    for kind, lam, m, delta in comps:
        if kind == "pair":
            eig_sets.append([lam, lam.conjugate()])
        elif kind in ("pair2", "nearpair"):
            eig_sets.append([lam, lam.conjugate()] * 2)
        else:
            eig_sets.append([complex(lam)] * m)
    clustered = [i for i, (k, *_r) in enumerate(comps) if k not in ("real", "pair")]
    # roots of different components are well apart (a real root may share the real part
    # of a cluster: see test_modal_response_clusters_whose_members_are_not_neighbours...)
    for i in range(len(comps)):
        for j in range(i):
            for a in eig_sets[i]:
                for b in eig_sets[j]:
                    assume(abs(a - b) >= 0.1 * scale)
    J = sla.block_diag(*[block(k, lam, m, delta) for k, lam, m, delta in comps])
    Q = orthogonal(n_target, draw(st.integers(0, 2 ** 32 - 1)))
    A = Q @ J @ Q.T
    eigs = [e for s in eig_sets for e in s]
    return A, eigs, bool(clustered), scale


@st.composite
def systems(draw):
    A, eigs, clustered, scale = draw(eigen_structures())
    n = A.shape[0]
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    z0 = rng.normal(size=n)
    C = rng.normal(size=(draw(st.integers(1, 3)), n))
    horizon = draw(st.floats(0.5, 15.0)) / scale
    T = draw(st.integers(3, 60))
    if draw(st.booleans()):
        t = np.linspace(0.0, horizon, T)
    else:
        t = np.sort(np.concatenate([[0.0], rng.uniform(0.0, horizon, T - 1)]))
        assume(np.all(np.diff(t) > 0))
    return A, z0, C, t, eigs, clustered


def test_block_helper_builds_the_intended_spectrum():
    # the reference matrices have the spectra the strategy claims (sanity of the test itself)
    J = sla.block_diag(block("jordan", -2.0, 3), block("pair", -1 + 4j))
    Q = orthogonal(5, 3)
    A = Q @ J @ Q.T
    np.testing.assert_allclose(np.poly(A), np.poly([-2, -2, -2, -1 + 4j, -1 - 4j]).real,
                               rtol=1e-10, atol=1e-10)
    assert np.linalg.matrix_rank(A + 2 * np.eye(5), tol=1e-8) == 4  # one Jordan chain: defective


@settings(max_examples=150, deadline=None)
@given(systems())
def test_modal_response_matches_expm(system):
    A, z0, C, t, _, _ = system
    y = modal.modal_response(A, z0, C, t)
    ref = expm_response(A, z0, C, t)
    assert y.shape == ref.shape and y.dtype == float
    scale = np.abs(ref).max(axis=-1, keepdims=True)
    assert np.all(np.abs(y - ref) <= 1e-10 * scale + 1e-300)


@pytest.mark.parametrize("name, roots", [
    ("(s+a)^2 (s+b)", [-1.0, -1.0, -3.0]),
    ("(s+a)^3", [-2.0, -2.0, -2.0]),
    ("(s+a)^3 (s+b)", [-5.0, -5.0, -5.0, -0.5]),
    ("(s+a)^2 (s+b)^2", [-1.0, -1.0, -7.0, -7.0]),
    ("(s+a)^4", [-3.0, -3.0, -3.0, -3.0]),
    ("stiff (s+a)^2 (s+b)", [-1000.0, -1000.0, -1.0]),
    ("stiff (s+a) (s+b)^2", [-1000.0, -1.0, -1.0]),
    ("free mass s^2", [0.0, 0.0]),
    ("s^2 (s+b)", [0.0, 0.0, -2.0]),
    ("s (s^2+w^2)", [0.0, 5j, -5j]),
    ("s (s+a) (s+b)", [0.0, -1.0, -2.0]),
    ("(s^2+w^2)(s+a)", [3j, -3j, -1.0]),
    ("two undamped modes", [2j, -2j, 7j, -7j]),
    ("near double 1e-9", [-1.0, -1.0 - 1e-9, -4.0]),
    ("near double 1e-6", [-1.0, -1.0 - 1e-6, -4.0]),
    ("near double just below CLUSTER_TOL", [-1.0, -1.00099, -4.0]),
    ("near double just above CLUSTER_TOL", [-1.0, -1.00101, -4.0]),
    ("near triple", [-2.0, -2.0 * (1 + 1e-7), -2.0 * (1 + 2e-7)]),
])
def test_companion_matrices_match_expm(name, roots):
    A = companion(roots)
    n = A.shape[0]
    z0 = np.linspace(1.0, -0.5, n)
    C = np.vstack([np.eye(n), np.ones(n)])
    fastest = max([abs(complex(r)) for r in roots] + [1.0])
    slowest = min([abs(complex(r)) for r in roots if abs(complex(r)) > 0], default=1.0)
    t = np.linspace(0.0, 8.0 / slowest, 97)
    t = np.union1d(t, np.linspace(0.0, 8.0 / fastest, 40))  # resolve the fast mode too
    y = modal.modal_response(A, z0, C, t)
    ref = expm_response(A, z0, C, t)
    assert rel_err(y, ref) < 1e-10, name


def test_free_mass_double_zero_pole_is_uniform_motion():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    t = np.linspace(0.0, 3.0, 31)
    y = modal.modal_response(A, [0.2, 1.5], np.eye(2), t)
    np.testing.assert_allclose(y[0], 0.2 + 1.5 * t, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(y[1], 1.5, rtol=1e-13)


def test_spring_mass_closed_form():
    w, v0 = 20.0, 10.0
    A = np.array([[0.0, 1.0], [-w * w, 0.0]])
    t = np.linspace(0.0, 1.0, 1001)
    y = modal.modal_response(A, [0.0, v0], [[1.0, 0.0], [0.0, 1.0]], t)
    np.testing.assert_allclose(y[0], v0 / w * np.sin(w * t), atol=1e-14 * v0 / w * 20)
    np.testing.assert_allclose(y[1], v0 * np.cos(w * t), atol=1e-14 * v0 * 20)


# -- clusters that are not neighbours in (real, imag) order --------------------------------
# The divided differences need close poles next to each other; sorting by real part
# interleaves the halves of a split double complex pair, or puts a pair between the halves
# of a split real double root. (These failed before modal._chain_order was introduced.)

def _double_pair(sigma, w, seed):
    """A defective 4x4 with the complex pair sigma +- i w twice (one 4x4 real Jordan block)."""
    J = np.block([[block("pair", complex(sigma, w)), np.eye(2)],
                  [np.zeros((2, 2)), block("pair", complex(sigma, w))]])
    Q = orthogonal(4, seed)
    return Q @ J @ Q.T


@pytest.mark.parametrize("sigma, w, horizon", [
    (-1.0, 2.0, 3.0),     # (s^2 + 2 s + 5)^2
    (0.0, 3.0, 3.0),      # (s^2 + 9)^2, a resonant undamped pair
    (-0.1, 10.0, 3.0),
])
@pytest.mark.parametrize("seed", [0, 1])
def test_modal_response_repeated_complex_pair(sigma, w, horizon, seed):
    """A double complex pair: rounding splits it by ~1e-8 and moves the real parts apart."""
    A = _double_pair(sigma, w, seed)
    z0 = np.array([1.0, -0.5, 0.25, 2.0])
    t = np.linspace(0.0, horizon, 61)
    assert rel_err(modal.modal_response(A, z0, np.eye(4), t), expm_response(A, z0, np.eye(4), t)) < 1e-9


@pytest.mark.parametrize("delta", [1e-8, 1e-6, 1e-4])
def test_modal_response_nearly_repeated_complex_pairs(delta):
    """Two diagonalizable but nearly equal complex pairs p, p (1 + delta) (companion form)."""
    p = -1.0 + 2.0j
    A = companion([p, p.conjugate(), p * (1 + delta), (p * (1 + delta)).conjugate()])
    z0 = np.array([0.0, 1.0, 0.0, 0.0])
    t = np.linspace(0.0, 6.0, 61)
    assert rel_err(modal.modal_response(A, z0, np.eye(4), t), expm_response(A, z0, np.eye(4), t)) < 1e-9


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_modal_response_clusters_whose_members_are_not_neighbours_after_sorting(seed):
    """A real Jordan block at -2 next to the pair -2 +- 5i: rounding splits the block into
    -2 -+ d, and sorting by real part puts the pair between the two halves of the cluster."""
    J = sla.block_diag(np.array([[-2.0, 2.0], [0.0, -2.0]]), block("pair", -2.0 + 5.0j))
    Q = orthogonal(4, seed)
    A = Q @ J @ Q.T
    z0 = np.array([0.3, 1.0, -0.7, 0.2])
    t = np.linspace(0.0, 4.0, 41)
    assert rel_err(modal.modal_response(A, z0, np.eye(4), t), expm_response(A, z0, np.eye(4), t)) < 1e-10


def _two_mass_with_double_complex_pair():
    """TwoMass parameters whose quartic is (s^2 + 2 a s + w^2)^2, a = 10, w = 24 rad/s."""
    a, w = 10.0, 24.0
    m1, m2 = 1000.0, 500.0
    target = np.array([4 * a, 2 * w * w + 4 * a * a, 4 * a * w * w, w ** 4])

    def coefficients(p):
        k1, k2, c1, c2 = p
        mm = m1 * m2
        return np.array([(m1 * c2 + m2 * (c1 + c2)) / mm, (m1 * k2 + m2 * (k1 + k2) + c1 * c2) / mm,
                         (k1 * c2 + k2 * c1) / mm, k1 * k2 / mm])
    guess = np.array([900.0, 184.0, 4.1, 12.0]) * m1
    sol = least_squares(lambda p: coefficients(p) / target - 1, guess, method="lm",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    k1, k2, c1, c2 = sol.x
    np.testing.assert_allclose(coefficients(sol.x), target, rtol=1e-13)
    return cc.TwoMass(m1=m1, m2=m2, k1=k1, k2=k2, c1=c1, c2=c2), a, w


def test_two_mass_model_with_a_double_complex_pair():
    """A physical model in the corner: a two-mass model whose two modes coincide."""
    model, a, w = _two_mass_with_double_complex_pair()
    pair = complex(-a, np.sqrt(w * w - a * a))
    for pole in model.poles():   # rounding splits the double pair by ~1e-8 relative
        assert min(abs(pole - pair), abs(pole - pair.conjugate())) < 1e-6 * w
    v0 = 10.0
    t = np.linspace(0.0, 0.6, 121)
    r = model.crash(v0, t=t)
    A, _, z1, _, _ = model._system
    ref = expm_response(A, v0 * z1, np.eye(4), t)
    assert rel_err(r.model_states, ref) < 1e-9


@pytest.mark.parametrize("case", ["small pair next to a large pole", "rotated free mass"])
def test_modal_response_clusters_near_zero(case):
    """Poles that are nearly repeated on the scale of the spectrum (gap << |A|) although
    their relative gap |p_i - p_j| / max(|p_i|, |p_j|) is large:

    - poles -1e-9, -2e-9, -1 (relative gap 1/2);
    - a free mass s^2 (double zero, defective) in rotated coordinates: rounding splits the
      pole into +-1.5e-8 |A| (relative gap 2), so the residue formula divides by 3e-8.
    """
    if case == "rotated free mass":
        Q = orthogonal(2, 0)
        A = Q @ np.array([[0.0, 1.0], [0.0, 0.0]]) @ Q.T
        z0 = Q @ np.array([0.0, 1.0])
    else:
        A = companion([-1e-9, -2e-9, -1.0])
        z0 = np.array([0.3, 1.0, -0.5])
    n = A.shape[0]
    t = np.linspace(0.0, 5.0, 51)
    assert rel_err(modal.modal_response(A, z0, np.eye(n), t), expm_response(A, z0, np.eye(n), t)) < 1e-10


# -- shapes, batches, grids ------------------------------------------------------------------

def test_batch_dimensions_match_single_models_and_expm():
    rng = np.random.default_rng(7)
    roots = [[-1.0, -2.0, -3.0], [-1.0, -1.0, -3.0], [-2.0, -2.0, -2.0],
             [-1.0 + 4j, -1.0 - 4j, -0.5], [0.0, 3j, -3j], [-1.0, -1.0 - 1e-7, -6.0]]
    A = np.stack([companion(r) for r in roots]).reshape(2, 3, 3, 3)
    z0 = rng.normal(size=(2, 3, 3))
    C = rng.normal(size=(2, 3))       # broadcast over the batch
    t = np.linspace(0.0, 4.0, 41)
    y = modal.modal_response(A, z0, C, t)
    assert y.shape == (2, 3, 2, 41)
    for idx in np.ndindex(2, 3):
        ref = expm_response(A[idx], z0[idx], C, t)
        assert rel_err(y[idx], ref) < 1e-10, idx
        np.testing.assert_allclose(modal.modal_response(A[idx], z0[idx], C, t), y[idx],
                                   rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    # z0 broadcast from (n,) and a batched C
    Cb = rng.normal(size=(2, 3, 1, 3))
    yb = modal.modal_response(A, [1.0, 0.0, 0.0], Cb, t)
    assert yb.shape == (2, 3, 1, 41)
    for idx in np.ndindex(2, 3):
        assert rel_err(yb[idx], expm_response(A[idx], np.array([1.0, 0, 0]), Cb[idx], t)) < 1e-10


def test_t_zero_gives_C_z0():
    rng = np.random.default_rng(11)
    for roots in ([-1.0, -2.0], [-3.0, -3.0, -0.2], [-1 + 5j, -1 - 5j, 0.0], [-2.0] * 4):
        A = companion(roots)
        n = A.shape[0]
        z0, C = rng.normal(size=n), rng.normal(size=(2, n))
        for t in (np.array([0.0]), np.array([0.0, 0.1]), np.linspace(0.0, 1.0, 11)):
            y = modal.modal_response(A, z0, C, t)
            np.testing.assert_allclose(y[:, 0], C @ z0, rtol=1e-12, atol=1e-12 * np.abs(z0).max())


@st.composite
def fast_path_systems(draw):
    """Models with well separated poles (the residue kernel with the block factorization):
    real blocks and rotation blocks, a random block-upper coupling (non-normal), rotated."""
    n = draw(st.integers(2, 4))
    scale = draw(st.floats(0.0, 2.0).map(lambda e: 10.0 ** e))
    kind = draw(st.sampled_from(["real", "complex", "imag", "mixed"]))
    if kind == "real":
        factors = [draw(st.floats(0.05, 0.5))] + [draw(st.floats(1.3, 3.0)) for _ in range(n - 1)]
        blocks = [block("real", -scale * f) for f in np.cumprod(factors)]
    else:
        sigma = 0.0 if kind == "imag" else -scale * draw(st.floats(0.05, 1.0))
        w = scale * draw(st.floats(0.2, 1.0))
        blocks = [block("pair", complex(sigma, w))]
        if n == 4 and kind != "mixed":
            blocks.append(block("pair", complex(0.5 * sigma, 2.1 * w)))
        while sum(b.shape[0] for b in blocks) < n:
            blocks.append(block("real", -scale * (0.1 + 0.6 * len(blocks))))
    J = sla.block_diag(*blocks)
    rng = np.random.default_rng(draw(st.integers(0, 1000)))
    mask = np.triu(np.ones((n, n)), 1)
    for i, b in enumerate(blocks):  # coupling only above the diagonal blocks
        o = sum(x.shape[0] for x in blocks[:i])
        mask[o:o + b.shape[0], o:o + b.shape[0]] = 0
    J = J + scale * 0.5 * rng.normal(size=(n, n)) * mask
    Q = orthogonal(n, int(rng.integers(1 << 30)))
    return Q @ J @ Q.T, scale


@settings(max_examples=60, deadline=None)
@given(fast_path_systems(), st.integers(3, 3000), st.floats(0.0, 2.0), st.floats(1.0, 30.0))
def test_uniform_grid_block_factorization_equals_general_path(system, T, t0, horizon):
    A, scale = system
    n = A.shape[0]
    z0 = np.arange(1.0, n + 1)
    C = np.vstack([np.eye(n), np.ones(n)])
    t = t0 / scale + np.linspace(0.0, horizon / scale, T)
    dt = t[1] - t[0]
    t_general = np.append(t, t[-1] + 0.37 * dt)     # the same times plus one off-grid point
    assert modal._uniform_step(t) is not None and modal._uniform_step(t_general) is None
    y_uniform = modal.modal_response(A, z0, C, t)
    y_general = modal.modal_response(A, z0, C, t_general)[..., :-1]
    tol = 1e-12 * np.abs(y_general).max(axis=-1, keepdims=True)
    assert np.all(np.abs(y_uniform - y_general) <= tol * max(1.0, (t[-1] * scale) / 30))
    # and both are right
    pick = np.unique(np.linspace(0, T - 1, 7).astype(int))
    ref = expm_response(A, z0, C, t[pick])
    assert rel_err(y_uniform[..., pick], ref) < 1e-10


def test_short_and_single_time_grids():
    A = companion([-1.0, -2.0 + 3j, -2.0 - 3j])
    z0 = np.array([0.0, 1.0, 0.0])
    for t in ([0.7], [0.0, 0.7], [0.1, 0.2, 0.3]):
        y = modal.modal_response(A, z0, np.eye(3), t)
        np.testing.assert_allclose(y, expm_response(A, z0, np.eye(3), t), rtol=1e-12, atol=1e-14)


def test_negative_times_are_rejected():
    with pytest.raises(ValueError, match="t >= 0"):
        modal.modal_response(companion([-1.0, -2.0]), [0.0, 1.0], [[1.0, 0.0]], [-0.1, 0.2])


def test_explicit_poles_give_the_same_answer():
    A = companion([-1.0, -4.0 + 2j, -4.0 - 2j])
    z0, C, t = np.array([0.0, 1.0, 0.5]), np.eye(3), np.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(modal.modal_response(A, z0, C, t, poles=modal.eigenvalues(A)),
                               modal.modal_response(A, z0, C, t), rtol=0, atol=0)


# -- divided differences of exp ------------------------------------------------------------

def dd_explicit(nodes, t):
    """g[p_1..p_k](t) = sum_i exp(p_i t) / prod_{j != i} (p_i - p_j), k = 1..n (distinct nodes)."""
    nodes = np.asarray(nodes, complex)
    out = []
    for k in range(1, nodes.size + 1):
        p = nodes[:k]
        g = 0
        for i in range(k):
            den = np.prod([p[i] - p[j] for j in range(k) if j != i]) if k > 1 else 1.0
            g = g + np.exp(p[i] * t) / den
        out.append(g)
    return np.array(out)


def dd_decimal(nodes, t, digits=80):
    """The same explicit formula in `digits`-digit decimal arithmetic (real nodes)."""
    with localcontext() as ctx:
        ctx.prec = digits
        p = [Decimal(float(x)) for x in nodes]
        out = np.empty((len(p), len(t)))
        for col, ti in enumerate(t):
            T = Decimal(float(ti))
            e = [(x * T).exp() for x in p]
            for k in range(1, len(p) + 1):
                g = Decimal(0)
                for i in range(k):
                    den = Decimal(1)
                    for j in range(k):
                        if j != i:
                            den *= p[i] - p[j]
                    g += e[i] / den
                out[k - 1, col] = float(g)
    return out


def dd_opitz(nodes, t):
    """Opitz: exp(t Z), Z = diag(nodes) + subdiagonal ones, holds g[p_1..p_k] in column 0."""
    n = len(nodes)
    Z = np.diag(np.asarray(nodes, complex)) + np.eye(n, k=-1)
    return np.stack([sla.expm(ti * Z)[:, 0] for ti in t], axis=-1)


def dd(nodes, t):
    return modal.exp_divided_differences(np.asarray(nodes, complex)[None, :], np.asarray(t, float))[0]


@pytest.mark.parametrize("nodes", [
    [-1.0, -3.0],
    [-1.0, -3.0, -7.5],
    [-0.5, -2.0 + 3.0j, -2.0 - 3.0j],
    [0.0, 4j, -4j, -6.0],
    [-10.0, -1.0 + 1.0j, -1.0 - 1.0j, -0.25],
])
def test_divided_differences_distinct_nodes(nodes):
    t = np.array([0.0, 0.05, 0.3, 1.0, 2.5, 6.0])
    g = dd(nodes, t)
    assert g.shape == (len(nodes), t.size)
    ref = dd_explicit(nodes, t)
    np.testing.assert_allclose(g, ref, rtol=1e-11, atol=1e-14 * np.abs(ref).max())
    np.testing.assert_allclose(g, dd_opitz(nodes, t), rtol=1e-10, atol=1e-13 * np.abs(ref).max())


@pytest.mark.parametrize("p", [-2.0, 0.0, -1.0 + 3.0j, 5j, -40.0])
def test_divided_differences_confluent_limits(p):
    t = np.array([0.0, 0.01, 0.5, 1.0, 3.0])
    ept = np.exp(p * t)
    np.testing.assert_allclose(dd([p, p], t)[1], t * ept, rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(dd([p, p, p], t)[2], t ** 2 / 2 * ept, rtol=1e-13, atol=1e-300)
    for n in (4, 5):
        np.testing.assert_allclose(dd([p] * n, t)[n - 1], t ** (n - 1) / math.factorial(n - 1) * ept,
                                   rtol=1e-12, atol=1e-300)


def test_divided_differences_mixed_confluent_against_opitz_and_closed_form():
    a, b = -1.0, -4.0
    t = np.array([0.0, 0.2, 1.0, 2.0, 5.0])
    g = dd([a, a, b], t)
    # g[a, a, b] = (g[a, b] - g[a, a]) / (b - a)
    closed = ((np.exp(b * t) - np.exp(a * t)) / (b - a) - t * np.exp(a * t)) / (b - a)
    np.testing.assert_allclose(g[2], closed, rtol=1e-12, atol=1e-16)
    for nodes in ([a, a, b], [b, a, a], [a, a, b, b], [-1 + 2j, -1 + 2j, -3.0]):
        np.testing.assert_allclose(dd(nodes, t), dd_opitz(nodes, t), rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("n", [2, 3, 4])
@pytest.mark.parametrize("p, direction", [(-2.0, 1.0), (-1.0 + 3.0j, 1.0), (-0.5, 1j),
                                          (-1.0 + 3.0j, 1j)])
def test_divided_differences_continuous_as_nodes_merge(n, p, direction):
    """Equally spaced nodes p + j delta: g = exp(p t) (expm1(delta t) / delta)^(n-1) / (n-1)!,
    exact and cancellation free; delta runs through the switch |delta| t = 1 between the
    difference quotient and the Taylor series."""
    t = np.array([0.1, 0.5, 1.0, 2.0, 4.0])
    for delta in direction * np.logspace(-12, 1, 27):
        nodes = p + delta * np.arange(n)
        g = dd(nodes, t)[n - 1]
        ref = np.exp(p * t) * (np.expm1(delta * t) / delta) ** (n - 1) / math.factorial(n - 1)
        # size of the terms that are combined (the result itself may vanish, e.g. at delta t = 2 pi i)
        terms = np.abs(np.exp(nodes[:, None] * t)).max(axis=0) * np.minimum(t, 1 / abs(delta)) ** (n - 1)
        assert np.all(np.abs(g - ref) <= 1e-11 * np.abs(ref) + 1e-13 * terms), delta


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-20.0, 0.0), min_size=2, max_size=4),
       st.lists(st.floats(-9.0, -1.0), min_size=3, max_size=3), st.floats(0.01, 5.0))
def test_divided_differences_near_confluent_real_nodes_against_80_digits(centres, log_splits, t):
    """Clusters of real nodes split by 1e-9 .. 1e-1 (relative), checked in 80-digit arithmetic."""
    nodes = [centres[0]]
    for i in range(1, len(centres)):   # odd i: a close partner of the previous node
        if i % 2:
            nodes.append(nodes[-1] - 10.0 ** log_splits[i - 1] * (1 + abs(nodes[-1])))
        else:
            nodes.append(centres[i])
    nodes = np.sort(np.asarray(nodes))
    # distinct enough for the 80-digit explicit formula (it loses ~12 digits per close pair)
    assume(np.all(np.diff(nodes) > 1e-12 * (1 + np.abs(nodes).max())))
    ts = np.array([t, 2 * t])
    ref = dd_decimal(nodes, ts)
    g = dd(nodes, ts)
    np.testing.assert_allclose(g.real, ref, rtol=1e-10, atol=1e-15 * np.abs(ref).max())
    assert np.abs(g.imag).max() <= 1e-15 * np.abs(ref).max()


def test_divided_differences_nearly_double_complex_pair():
    """Nodes p -+ d, conj(p) -+ d (a double complex pair split by rounding), close nodes
    neighbours as the docstring asks. Reference: the confluent g[p, p, q, q] (q = conj p) by
    the recurrence on the well separated p, q (the O(d^2) difference is below rounding).
    Opitz/expm is NOT a usable reference here: it loses ~1e-7 on near-confluent nodes."""
    p, d = -0.1 + 10j, 1e-8
    q = np.conj(p)
    t = np.array([0.05, 0.5, 1.0, 3.0])
    g_pq = (np.exp(q * t) - np.exp(p * t)) / (q - p)
    g_ppq = (g_pq - t * np.exp(p * t)) / (q - p)
    g_pqq = (t * np.exp(q * t) - g_pq) / (q - p)
    ref = (g_pqq - g_ppq) / (q - p)
    for nodes in ([p - d, p + d, q - d, q + d], [q + d, q - d, p + d, p - d]):
        np.testing.assert_allclose(dd(nodes, t)[3], ref, rtol=1e-10)


def test_divided_differences_batch_rows_are_independent():
    nodes = np.array([[-1.0, -2.0, -3.0], [-1.0, -1.0, -1.0], [-1 + 1j, -1 - 1j, 0.0]], complex)
    t = np.linspace(0.0, 2.0, 9)
    g = modal.exp_divided_differences(nodes, t)
    assert g.shape == (3, 3, 9)
    for row in range(3):
        np.testing.assert_allclose(g[row], dd_opitz(nodes[row], t), rtol=1e-10, atol=1e-14)


# -- residues ------------------------------------------------------------------------------

def residues_by_eigenvectors(A, z0, C):
    """R_i = (C v_i) (V^-1 z0)_i, ordered as modal.eigenvalues orders the poles."""
    lam, V = np.linalg.eig(A)
    coef = np.linalg.solve(V, z0)
    R = (C @ V) * coef
    order = np.argsort(lam)  # numpy sorts complex numbers by real, then imaginary part
    return lam[order], R[:, order]


@settings(max_examples=60, deadline=None)
@given(fast_path_systems(), st.integers(0, 1000))
def test_residues_against_eigenvectors(system, seed):
    A, _ = system
    n = A.shape[0]
    rng = np.random.default_rng(seed)
    z0, C = rng.normal(size=n), rng.normal(size=(2, n))
    lam, ref = residues_by_eigenvectors(A, z0, C)
    poles = modal.eigenvalues(A)
    np.testing.assert_allclose(poles, lam, rtol=1e-10, atol=1e-12 * np.abs(lam).max())
    R = modal.residues(A, z0, C)
    assert R.shape == (2, n)
    np.testing.assert_allclose(R, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    # identities: sum R = C z0 (t = 0) and sum R p = C A z0 (the slope at t = 0)
    np.testing.assert_allclose(R.sum(axis=-1), C @ z0, rtol=1e-9, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_allclose((R * poles).sum(axis=-1), C @ A @ z0, rtol=1e-9,
                               atol=1e-10 * np.abs(ref * poles).max())


@pytest.mark.parametrize("model", [
    cc.Kelvin(k=4e5, c=8e3, m=1000.0),
    cc.Maxwell(k=5e5, c=5e4, m=1000.0),
    cc.Hybrid1(k1=13328.0, k2=584330.0, c=17842.0, m=873.0),
    cc.Hybrid2(k1=3470.0, k2=769000.0, c=12630.0, m=872.0),
])
def test_residues_against_scipy_partial_fractions(model):
    """C (sI - A)^-1 z0 as a rational function (ss2tf), expanded by scipy.signal.residue."""
    A, _, z1, C, _ = model._system
    z0 = 10.0 * z1
    R = modal.residues(A, z0, C[:1])[0]
    poles = modal.eigenvalues(A)
    b, a = sig.ss2tf(A, z0[:, None], C[:1], np.zeros((1, 1)))
    r, p, _ = sig.residue(b[0], a)
    for pole, res in zip(poles, R):
        j = np.argmin(np.abs(p - pole))
        assert abs(p[j] - pole) <= 1e-6 * np.abs(poles).max()
        assert abs(r[j] - res) <= 1e-6 * np.abs(r).max()


def test_residues_batch_and_conjugate_pairs():
    A = np.stack([companion([-1 + 2j, -1 - 2j, -3.0]), companion([-0.5, -2.0, -9.0])])
    z0 = np.array([0.0, 1.0, 0.0])
    C = np.eye(3)[:2]
    R = modal.residues(A, z0, C)
    assert R.shape == (2, 2, 3)
    for i in range(2):
        np.testing.assert_allclose(R[i], residues_by_eigenvectors(A[i], z0, C)[1], rtol=1e-10,
                                   atol=1e-12)
    poles = modal.eigenvalues(A[0])
    upper, lower = np.argmax(poles.imag), np.argmin(poles.imag)
    np.testing.assert_allclose(R[0][:, upper], np.conj(R[0][:, lower]), rtol=1e-12)


# -- pole_case ------------------------------------------------------------------------------

@pytest.mark.parametrize("poles, label", [
    ([-1.0, -2 + 3j, -2 - 3j], "one real root and a complex pair"),
    ([-1.0, -2.0, -3.0], "three distinct real roots"),
    ([-4.0, -4.0, -9.0], "a double real root and a simple one"),
    ([-4.0, -4.0 * (1 + 1e-5), -9.0], "a double real root and a simple one"),
    ([-4.0, -4.01, -9.0], "three distinct real roots"),
    ([-5.0, -5.0, -5.0], "a triple real root"),
    ([-1.0, -5 + 1e-6j, -5 - 1e-6j], "a double real root and a simple one"),
    ([-1.0, -5 + 1e-2j, -5 - 1e-2j], "one real root and a complex pair"),
    ([0.0, -1 + 2j, -1 - 2j], "one real root and a complex pair"),     # Maxwell, underdamped
    ([-1 + 2j, -1 - 2j], "a complex pair"),                             # Kelvin
    ([3j, -3j], "a complex pair"),                                      # spring-mass
    ([-1.0, -2.0], "two distinct real roots"),
    ([-2.0], "one real root"),
    ([-1 + 2j, -1 - 2j, -3 + 9j, -3 - 9j], "two distinct complex pairs"),  # two-mass
    ([-1.0, -2.0, -3 + 1j, -3 - 1j], "two distinct real roots and a complex pair"),
    ([-1.0, -2.0, -3.0, -4.0], "four distinct real roots"),
])
def test_pole_case_labels(poles, label):
    assert modal.pole_case(poles) == label
    assert modal.pole_case(poles[::-1]) == label


def test_pole_case_of_computed_repeated_roots():
    # rounding splits a triple root by ~eps^(1/3): still "a triple real root"
    assert modal.pole_case(modal.eigenvalues(companion([-2.0, -2.0, -2.0]))) == "a triple real root"
    assert modal.pole_case(modal.eigenvalues(companion([-2.0, -2.0, -7.0]))) == \
        "a double real root and a simple one"
    assert "double" in modal.pole_case(modal.eigenvalues(companion([-1.0, -1.0, -2 + 1j, -2 - 1j])))
    assert "double" not in modal.pole_case([-1.0, -1.5, -2 + 1j, -2 - 1j])


def test_pole_case_of_an_overdamped_maxwell_model():
    """Maxwell(k=1e7, c=100, m=3000) (inside the plausible ranges of DESIGN 3) has the poles
    0, -c/m (about -0.033 1/s, a 30 s creep) and about -k/c = -1e5 1/s: three distinct real
    roots, the slow pair 3 decades apart on its own scale."""
    model = cc.Maxwell(k=1e7, c=100.0, m=3000.0)
    p = np.sort(model.poles().real)
    assert p[1] == pytest.approx(-1 / 30, rel=1e-3) and p[2] == 0.0
    assert model.pole_case == "three distinct real roots"


def test_pole_case_rtol():
    assert modal.pole_case([-4.0, -4.1, -9.0]) == "three distinct real roots"
    assert modal.pole_case([-4.0, -4.1, -9.0], rtol=0.05) == "a double real root and a simple one"


def test_pole_case_says_a_complex_pair_is_repeated():
    label = modal.pole_case(modal.eigenvalues(_double_pair(-1.0, 2.0, 0)))
    assert "complex pair" in label and "repeated" in label, label


# -- quadratic_integral ----------------------------------------------------------------------

def _quad_reference(A, z0, Q, t_points, breaks):
    out = []
    f = lambda s: (lambda z: z @ Q @ z)(sla.expm(A * s) @ z0)  # noqa: E731
    lo, acc = 0.0, 0.0
    for tp in t_points:
        pts = [b for b in breaks if lo < b < tp]
        val, err = quad(f, lo, tp, points=pts or None, limit=400, epsabs=0.0, epsrel=1e-13)
        acc += val
        out.append(acc)
        lo = tp
    return np.array(out)


def _lyapunov_reference(A, z0, Q, t):
    """int_0^t z^T Q z = z0^T X z0 - z(t)^T X z(t) with A^T X + X A = -Q (stable A)."""
    X = sla.solve_continuous_lyapunov(A.T, -Q)
    Z = expm_response(A, z0, np.eye(A.shape[0]), t)
    return z0 @ X @ z0 - np.einsum("it,ij,jt->t", Z, X, Z)


def _quad_case(name):
    """(A, z0, Q, horizon, breakpoints for the quadrature) of a damper-energy integral."""
    if name == "kelvin":      # Kelvin: damper energy c v^2 (Q = c e2 e2^T)
        return (np.array([[0.0, 1.0], [-400.0, -8.0]]), np.array([0.0, 10.0]),
                8e3 * np.diag([0.0, 1.0]), 0.5, [0.01, 0.1])
    if name == "stiff":       # eigenvalues -1e4 and -1, non-normal, rotated
        Q = orthogonal(2, 5)
        return (Q @ np.array([[-1e4, 50.0], [0.0, -1.0]]) @ Q.T, np.array([1.0, -2.0]),
                3.0 * np.outer([1.0, 0.3], [1.0, 0.3]), 4.0, [1e-4, 1e-3, 1e-2])
    # hybrid 2 of the paper (Table 3), damper stroke rate d^T z
    model = cc.Hybrid2(k1=13632.0, k2=597660.0, c=18665.0, m=873.0)
    A, _, z1, _, _ = model._system
    d = np.array([-model.k1 / model.c, 0.0, model.k2 / model.c])
    return A, 9.72 * z1, model.c * np.outer(d, d), 0.2, [1e-3, 1e-2]


@pytest.mark.parametrize("name", ["kelvin", "stiff", "hybrid2"])
@pytest.mark.parametrize("grid", ["uniform", "non-uniform", "offset"])
def test_quadratic_integral_against_lyapunov_and_quadrature(name, grid):
    A, z0, Q, horizon, breaks = _quad_case(name)
    rng = np.random.default_rng(0)
    if grid == "uniform":
        t = np.linspace(0.0, horizon, 201)
    elif grid == "non-uniform":
        t = np.sort(np.concatenate([[0.0], horizon * rng.uniform(size=150) ** 2]))
    else:  # first sample after t = 0: the first increment covers [0, t0]
        t = np.linspace(0.1 * horizon, horizon, 60)
    states = expm_response(A, z0, np.eye(A.shape[0]), t)
    got = modal.quadratic_integral(A, z0, Q, t, states)
    assert got.shape == t.shape
    ref = _lyapunov_reference(A, z0, Q, t)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * ref[-1])
    pick = np.unique(np.linspace(0, t.size - 1, 4).astype(int))
    np.testing.assert_allclose(got[pick], _quad_reference(A, z0, Q, t[pick], breaks),
                               rtol=1e-10, atol=1e-12 * ref[-1])
    assert np.all(np.diff(got) >= -1e-14 * ref[-1])  # Q >= 0: the integral never decreases


def test_quadratic_integral_with_a_zero_pole_against_quadrature():
    """Maxwell (pole at s = 0, no Lyapunov solution): quadrature only."""
    model = cc.Maxwell(k=5e5, c=2e4, m=1000.0)
    A, _, z1, _, _ = model._system
    z0 = 10.0 * z1
    d = np.array([0.0, 0.0, model.k / model.c])
    Q = model.c * np.outer(d, d)
    t = np.sort(np.concatenate([[0.0], np.random.default_rng(3).uniform(0, 0.4, 80)]))
    states = expm_response(A, z0, np.eye(3), t)
    got = modal.quadratic_integral(A, z0, Q, t, states)
    pick = [10, 40, 80]
    np.testing.assert_allclose(got[pick], _quad_reference(A, z0, Q, t[pick], []), rtol=1e-10)


@pytest.mark.parametrize("c2", [9.3e6, 1e9])
def test_residues_of_a_very_stiff_model_keep_their_digits(c2):
    """A damper of 9.3e6 N s/m: a pole at -1.9e4 1/s beside slow ones near 0.2 1/s (with
    1e9, -2e6 1/s: the slow poles then look close on the scale of the fast one). The
    response against the matrix exponential and a stiff ODE solver (Radau)."""
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    model = cc.TwoMass(m1=735.0, m2=1470.0, k1=113.0, k2=4.9e4, c1=77.0, c2=c2)
    A, _, z1, C, _ = model._system
    rows = list(model._crash_output_rows[:3])
    t = np.array([0.0, 0.1, 1.0, 5.92])
    r = model.crash(15.0, t=t)
    ours = np.vstack([r.crush, r.velocity, r.acceleration])
    ref = np.stack([C[rows] @ (expm(A * ti) @ (15.0 * z1)) for ti in t], axis=1)
    sol = solve_ivp(lambda _, z: A @ z, (0.0, t[-1]), 15.0 * z1, method="Radau", jac=A,
                    t_eval=t, rtol=1e-11, atol=1e-13)
    assert sol.success, sol.message
    ode = C[rows] @ sol.y
    for out in (ref, ode):
        np.testing.assert_allclose(ours, out, rtol=1e-8, atol=1e-9 * np.abs(out).max())


def test_divided_differences_of_far_apart_nodes_at_tiny_times():
    # nodes 2.4e11 apart: at t = 0 and t < 1/|d| the Taylor branch is taken, and
    # h_m(z) alone would overflow (NaN from inf * 0); the closed form is 0 and
    # (exp(b t) - exp(a t)) / (b - a)
    a, b = -2.4e11 + 0j, 0.0 + 0j
    t = np.array([0.0, 1e-13, 4e-12, 1e-9])
    g = modal.exp_divided_differences(np.array([[a, b]]), t)[0, 1]
    ref = (np.exp(b * t) - np.exp(a * t)) / (b - a)
    np.testing.assert_allclose(g.real, ref.real, rtol=1e-12, atol=0)
    assert np.isfinite(g).all()


def test_confluent_series_of_a_long_run_stays_numeric():
    # a double root next to a simple one over a long horizon: the Taylor series
    # runs to 32!, which must stay a float (an object array cannot be stored)
    model = cc.Hybrid1(k1=20000.0, k2=180000.0, c=7200.0, m=1000.0)
    t = np.linspace(0, 0.1, 11)
    rows = model._crash_rows(10.0, t)
    assert rows.dtype == float and np.isfinite(rows).all()
    r = model.crash(10.0)
    ref = model.closed_form(10.0, r.time)
    np.testing.assert_allclose(r.crush, ref[0], atol=1e-9 * r.max_crush)
