"""Exact modal solution of linear crash models, vectorised over models and times.

A free linear model ``z' = A z`` started from ``z(0) = z0`` has the output
``y(t) = C exp(A t) z0``. With the eigenvalues ``p_1 .. p_n`` of ``A`` this is
the residue (partial-fraction) expansion

    y(t) = sum_i R_i exp(p_i t),  R_i = C prod_{j != i} (A - p_j I) z0 / prod_{j != i} (p_i - p_j),

which is exact but loses accuracy as two poles approach each other and breaks
down at a repeated pole. For those models the same interpolation is written in
Newton form,

    y(t) = sum_k g[p_1 .. p_k](t) C prod_{j < k} (A - p_j I) z0,

with divided differences ``g[...]`` of ``s -> exp(s t)`` computed stably (a
Taylor series about the cluster's centre where poles are closer than ``1/t``),
which is exact for every pole configuration: distinct, complex, repeated.

The functions here are pure numpy; every array argument may carry leading
batch dimensions (one per parameter set), so thousands of models are
evaluated at once.
"""

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import ModelError

__all__ = ["eigenvalues", "modal_response", "residues", "pole_case", "exp_divided_differences"]

#: how nearly repeated poles may be for the residue expansion: a relative gap
#: below it, or an eigen-expansion cancelling by more than its inverse, takes the
#: Newton (confluent-safe) form
CLUSTER_TOL = 1e-3
_TAYLOR_TERMS = 30
_WORKERS = min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


def eigenvalues(A):
    """Eigenvalues of (a stack of) real matrices, sorted by real then imaginary part."""
    return np.sort(np.linalg.eigvals(np.asarray(A, dtype=float)), axis=-1)


def _shifted_products(A, z0, poles, skip=None):
    """Vectors prod_{j < k} (A - p_j I) z0 for k = 0..n-1 (skip: leave pole `skip` out)."""
    n = A.shape[-1]
    vecs = []
    z = z0.astype(complex)
    order = [j for j in range(n) if j != skip]
    for j in order:
        vecs.append(z)
        z = np.einsum("...ij,...j->...i", A, z) - poles[..., j, None] * z
    vecs.append(z)
    return vecs


def residues(A, z0, C, poles=None):
    """Residues R_i (shape ``(..., n_out, n)``) of ``C (sI - A)^-1 z0`` at distinct poles.

    From the eigenvectors, R_i = (C v_i) (V^-1 z0)_i, with the eigenvalues
    matched to `poles` (nearest first). The Lagrange–Sylvester products
    prod_{j != i} (A - p_j I) z0 / prod (p_i - p_j) would need no
    eigenvectors, but lose digits in proportion to ||A||^(n-1) over the
    pole gaps: about 1 % for a slow mode of a very stiff model.
    """
    A = np.asarray(A, dtype=float)
    poles = eigenvalues(A) if poles is None else np.asarray(poles)
    z0 = np.broadcast_to(np.asarray(z0, dtype=float), A.shape[:-1])
    V, coef = _eigen_expansion(A, z0, poles)
    if not np.isfinite(coef).all():
        raise ModelError("residues need distinct poles (a diagonalisable A); this A has a "
                         "repeated eigenvalue: use modal_response")
    CV = np.einsum("...oi,...ip->...op", np.asarray(C, dtype=float), V)
    return CV * coef[..., None, :]


def _eigen_expansion(A, z0, poles):
    """Unit eigenvectors V (..., n, n) matched to `poles` and the coefficients of z0 in them.

    A set whose eigenvectors are singular to working precision (a defective
    A) gets NaN coefficients.
    """
    lam, V = np.linalg.eig(A)
    V = np.take_along_axis(V, _match(poles, lam)[..., None, :], axis=-1)
    rhs = np.broadcast_to(z0, A.shape[:-1])[..., None].astype(complex)
    try:
        coef = np.linalg.solve(V, rhs)[..., 0]
    except np.linalg.LinAlgError:
        flat_V, flat_b = V.reshape((-1,) + V.shape[-2:]), rhs.reshape((-1,) + rhs.shape[-2:])
        coef = np.full(flat_b.shape[:-1], np.nan, complex)
        for i in range(flat_V.shape[0]):
            try:
                coef[i] = np.linalg.solve(flat_V[i], flat_b[i])[:, 0]
            except np.linalg.LinAlgError:
                pass
        coef = coef.reshape(rhs.shape[:-1])
    return V, coef


def _expansion_residues(A, z0, C, poles):
    """Residues (P, n_out, n) of the eigen-expansion of P sets, and the mask of sets
    where it cannot serve: it cancels by more than 1/CLUSTER_TOL (nearly repeated
    poles, nearly parallel eigenvectors) or poles coincide. Those need the Newton
    (confluent-safe) form, whatever the poles' sizes."""
    V, coef = _eigen_expansion(A, z0, poles)
    clustered = (_cancellation(coef, z0) > 1 / CLUSTER_TOL) | (_relative_gap(poles) < 1e-9)
    R = np.einsum("poi,pik->pok", np.asarray(C, dtype=float), V) * coef[:, None, :]
    return R, clustered


def _cancellation(coef, z0):
    """sum |c_i| / |z0| of the eigen-expansion z0 = sum c_i v_i (unit v_i): how much it cancels."""
    size = np.abs(coef).sum(axis=-1)
    norm = np.linalg.norm(np.broadcast_to(z0, coef.shape), axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(size), np.where(norm > 0, size / norm, 1.0), np.inf)


def _match(poles, lam):
    """Index of the eigenvalue in lam (..., n) nearest to each pole, each taken once."""
    n = poles.shape[-1]
    nearest = np.argmin(np.abs(lam[..., None, :] - poles[..., :, None]), axis=-1)
    if (np.sort(nearest, axis=-1) == np.arange(n)).all():
        return nearest  # the usual case: distinct nearest eigenvalues
    free = np.ones(lam.shape, bool)
    idx = np.empty(poles.shape, np.intp)
    for i in range(n):
        dist = np.where(free, np.abs(lam - poles[..., i, None]), np.inf)
        j = np.argmin(dist, axis=-1)
        idx[..., i] = j
        np.put_along_axis(free, j[..., None], False, axis=-1)
    return idx


def _relative_gap(poles, norm=None):
    """How nearly repeated the poles are: min |p_i - p_j| / max(|p_i|, |p_j|, floor).

    Poles far below the set's largest are compared on the floor
    1e-3 max|p| (two poles near zero are as inaccurate as the largest pole
    is large) and, given the matrix norm, 1e-4 ||A|| (a defective block
    splits by ~sqrt(eps ||A||) even when all its poles are tiny).
    """
    n = poles.shape[-1]
    if n < 2:
        return np.full(poles.shape[:-1], np.inf)
    a, b = poles[..., :, None], poles[..., None, :]
    floor = 1e-3 * np.abs(poles).max(axis=-1)
    if norm is not None:
        floor = np.maximum(floor, 1e-4 * norm)
    floor = floor[..., None, None]
    scale = np.maximum(np.maximum(np.maximum(np.abs(a), np.abs(b)), floor), np.finfo(float).tiny)
    gap = np.abs(a - b) / scale
    gap[..., np.arange(n), np.arange(n)] = np.inf
    return gap.min(axis=(-1, -2))


def _uniform_step(t):
    """The step of a uniform grid `t` (every time within 1e-13 of t[-1] of t0 + k dt), or None."""
    if t.size < 3:
        return None
    dt = float((t[-1] - t[0]) / (t.size - 1))
    drift = np.abs(t - (t[0] + dt * np.arange(t.size))).max()
    return dt if drift <= 1e-13 * max(abs(t[-1]), abs(t[0])) else None


def _mode_sum(R, poles, t, dt):
    """Re sum_i R_i exp(p_i t) for residues R (c, n_out, K) and poles (c, K).

    On a uniform grid t_k = t_0 + (b L + r) dt the exponential factors into a
    block start exp(p (t_0 + b L dt)) and an offset exp(p r dt), so the sum is
    one real matrix product per model, (n_out * blocks, 2K) @ (2K, L), and
    no complex exp or complex array of the full grid size is formed.
    """
    c, n_out, K = R.shape
    T = t.size
    if dt is None:
        return np.einsum("pok,pkt->pot", R, np.exp(poles[:, :, None] * t)).real
    L = max(8, int(np.sqrt(T * n_out / 2)))
    nb = -(-T // L)
    starts = np.exp(poles[:, None, :] * (t[0] + dt * L * np.arange(nb))[None, :, None])
    offsets = np.exp(poles[:, :, None] * (dt * np.arange(L)))
    M = R[:, :, None, :] * starts[:, None, :, :]
    left = np.concatenate([M.real, -M.imag], axis=-1).reshape(c, n_out * nb, 2 * K)
    right = np.concatenate([offsets.real, offsets.imag], axis=1)
    # one model (a fit's iteration) is a single BLAS product; many, a batched one
    prod = np.dot(left[0], right[0])[None] if c == 1 else np.matmul(left, right)
    return prod.reshape(c, n_out, nb * L)[:, :, :T]


_UNSET = object()


def _residue_sum(R, poles, t, out, rows_out, chunk=256, dt=_UNSET):
    """out[rows_out] = Re sum_i R_i exp(p_i t) for (P, n_out, n) residues, in cache-sized chunks.

    The poles of a real system come in exact conjugate pairs whose terms are
    conjugate, so only the pole with positive imaginary part is kept, with
    twice its residue. Sets are grouped by how many poles remain (a hybrid
    with a complex pair keeps two, one with three real roots three), so no
    work is spent on padding. Chunks run on a thread per core: numpy releases
    the interpreter lock inside them.
    """
    if dt is _UNSET:
        dt = _uniform_step(t)
    if R.shape[0] == 1:
        keep = poles[0].imag >= 0
        weight = np.where(poles[0, keep].imag > 0, 2.0, 1.0)
        out[rows_out[0]] = _mode_sum(R[:, :, keep] * weight, poles[:, keep], t, dt)[0]
        return
    upper = poles.imag >= 0
    R = R * np.where(poles.imag > 0, 2.0, 1.0)[:, None, :]
    order = np.argsort(~upper, axis=1, kind="stable")
    poles = np.take_along_axis(poles, order, axis=1)
    R = np.take_along_axis(R, order[:, None, :], axis=2)
    kept = upper.sum(axis=1)
    jobs = []
    for count in np.unique(kept):
        rows = np.flatnonzero(kept == count)
        jobs += [(rows[s:s + chunk], count) for s in range(0, rows.size, chunk)]

    def run(job):
        idx, count = job
        out[rows_out[idx]] = _mode_sum(R[idx, :, :count], poles[idx, :count], t, dt)

    # threads pay off only for large batches (starting a pool costs ~1 ms)
    if _WORKERS > 1 and len(jobs) > 4 and R.size * t.size > 4_000_000:
        with ThreadPoolExecutor(_WORKERS) as pool:
            list(pool.map(run, jobs))
    else:
        for job in jobs:
            run(job)


def _chain_order(poles):
    """Reorder each set's poles as a nearest-neighbour chain from the leftmost one.

    Members of a cluster then follow each other, which the divided differences
    need (sorting by real part can put a complex pair between the two halves
    of a split double pole).
    """
    P, n = poles.shape
    rows = np.arange(P)
    left = np.ones((P, n), bool)
    current = np.argmin(poles.real, axis=1)
    order = [current]
    left[rows, current] = False
    for _ in range(n - 1):
        dist = np.where(left, np.abs(poles - poles[rows, current][:, None]), np.inf)
        current = np.argmin(dist, axis=1)
        order.append(current)
        left[rows, current] = False
    return np.take_along_axis(poles, np.stack(order, axis=1), axis=1)


def exp_divided_differences(nodes, t):
    """Leading divided differences g[p_1 .. p_k](t) of ``s -> exp(s t)``, k = 1..n.

    Parameters
    ----------
    nodes : ndarray, shape (P, n), complex
        Nodes, ordered so that close nodes are neighbours (see `_chain_order`).
    t : ndarray, shape (T,)
        Non-negative times.

    Returns
    -------
    ndarray, shape (P, n, T)

    Notes
    -----
    Where two end nodes of a run are closer than ``1/t`` the recursive
    difference quotient would cancel; there the run is evaluated by the Taylor
    series ``exp(c t) sum_m t^(m+L-1)/(m+L-1)! h_m(p - c)`` about its centre
    ``c`` (``h_m`` the complete homogeneous symmetric polynomials), which is
    exact in the confluent limit.

    Examples
    --------
    A doubled node gives the derivative, t exp(p t):

    >>> import numpy as np
    >>> g = exp_divided_differences(np.array([[-2.0 + 0j, -2.0 + 0j]]), np.array([0.5]))
    >>> bool(np.isclose(g[0, 1, 0].real, 0.5 * np.exp(-1.0)))
    True
    """
    P, n = nodes.shape
    t = np.asarray(t, dtype=float)
    table = {(i, i): np.exp(nodes[:, i, None] * t) for i in range(n)}
    for length in range(2, n + 1):
        for i in range(n - length + 1):
            j = i + length - 1
            d = nodes[:, j] - nodes[:, i]
            safe = np.where(d == 0, 1.0, d)
            rec = (table[(i + 1, j)] - table[(i, j - 1)]) / safe[:, None]
            close = (np.abs(d)[:, None] * t) <= 1.0
            if close.any():
                rec = _taylor_where(close, rec, nodes[:, i:j + 1], t, length)
            table[(i, j)] = rec
    return np.stack([table[(0, k)] for k in range(n)], axis=1)


def _taylor_where(close, rec, run, t, length):
    """`rec`, with the Taylor series of the run's divided difference where `close`.

    The series is evaluated everywhere and kept only where it converges
    fast; elsewhere it may overflow, harmlessly.
    """
    P = run.shape[0]
    c = run.mean(axis=1)
    z = run - c[:, None]
    # h_m is homogeneous of degree m: h_m(z) t^m = h_m(z / s) (s t)^m, with s the
    # run's spread, so that neither factor overflows where the series is used
    # (s t <= |d| t <= 1), however far apart the nodes are
    s = np.abs(z).max(axis=1)
    s = np.where(s > 0, s, 1.0)
    w = z / s[:, None]
    h = np.zeros((P, _TAYLOR_TERMS), complex)
    h[:, 0] = 1.0
    for var in range(length):
        h_prev = h.copy()
        for m in range(1, _TAYLOR_TERMS):
            h[:, m] = h_prev[:, m] + w[:, var] * h[:, m - 1]
    st = s[:, None] * t
    with np.errstate(over="ignore", invalid="ignore"):
        series = np.zeros((P, t.size), complex)
        for m in range(_TAYLOR_TERMS - 1, -1, -1):
            # a float: from 21! on, a Python int would make numpy build an object array
            series = series * st + h[:, m, None] / float(math.factorial(m + length - 1))
        taylor = np.exp(c[:, None] * t) * t ** (length - 1) * series
    return np.where(close, taylor, rec)


def modal_response(A, z0, C, t, poles=None):
    """Exact free response ``y(t) = C exp(A t) z0`` of many linear models at once.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        State matrices (real).
    z0 : array_like, shape (..., n)
        Initial states.
    C : array_like, shape (..., n_out, n)
        Output matrices.
    t : array_like, shape (T,)
        Times [s], ``t >= 0``.
    poles : ndarray, shape (..., n), optional
        Eigenvalues of `A` if already known (sorted as `eigenvalues` does).

    Returns
    -------
    ndarray, shape (..., n_out, T)

    Examples
    --------
    A spring-mass model x'' = -w² x with x(0) = 0, x'(0) = 1:

    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-4.0, 0.0]])
    >>> y = modal_response(A, [0.0, 1.0], [[1.0, 0.0]], np.array([0.25]))
    >>> bool(np.isclose(y[0, 0], np.sin(0.5) / 2))
    True
    """
    A = np.asarray(A, dtype=float)
    t = np.asarray(t, dtype=float).ravel()
    if (t < 0).any():
        raise ModelError("modal_response needs times t >= 0")
    batch = A.shape[:-2]
    n = A.shape[-1]
    C = np.asarray(C, dtype=float)
    z0 = np.broadcast_to(np.asarray(z0, dtype=float), batch + (n,)).reshape(-1, n)
    C = np.broadcast_to(C, batch + C.shape[-2:]).reshape((-1,) + C.shape[-2:])
    A = A.reshape(-1, n, n)
    poles = eigenvalues(A) if poles is None else np.asarray(poles).reshape(-1, n)
    out = np.empty((A.shape[0], C.shape[-2], t.size))
    R, clustered = _expansion_residues(A, z0, C, poles)
    fast = np.flatnonzero(~clustered)
    if fast.size:
        _residue_sum(R[fast], poles[fast], t, out, fast)
    if clustered.any():
        poles_c = _chain_order(poles[clustered])
        vecs = _shifted_products(A[clustered], z0[clustered], poles_c)[:n]
        W = np.einsum("poi,kpi->pok", C[clustered], np.stack(vecs))
        G = exp_divided_differences(poles_c, t)
        out[clustered] = np.matmul(W, G).real
    return out.reshape(batch + out.shape[-2:])


_COUNT = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six"}
_MULT = {1: "simple", 2: "double", 3: "triple", 4: "quadruple"}


def _groups(values, rtol):
    """Cluster poles whose pairwise distance is below rtol of their own size: multiplicities."""
    values = list(values)
    scale = max([abs(v) for v in values] + [0.0])
    floor = 1e-9 * scale
    groups = []
    for v in sorted(values, key=lambda z: (z.real, z.imag)):
        for g in groups:
            if abs(v - g[0]) <= rtol * max(abs(v), abs(g[0]), floor):
                g.append(v)
                break
        else:
            groups.append([v])
    return sorted((len(g) for g in groups), reverse=True)


def _describe(mults, noun):
    """'three distinct real roots', 'a double real root and a simple one', ..."""
    n = sum(mults)
    plural = "roots" if noun == "real root" else "pairs"
    if all(m == 1 for m in mults):
        if n == 1:
            return f"one {noun}" if noun == "real root" else "a complex pair"
        return f"{_COUNT.get(n, n)} distinct {noun.split()[0]} {plural}"
    parts = []
    for m in sorted(set(mults), reverse=True):
        k = mults.count(m)
        word = _MULT.get(m, f"{m}-fold")
        parts.append(f"{'a' if k == 1 else _COUNT.get(k, k)} {word} "
                     f"{noun if k == 1 else noun.split()[0] + ' ' + plural}")
    if len(parts) == 2 and noun == "real root" and "simple" in parts[1] and parts[1].startswith("a "):
        parts[1] = "a simple one"
    return " and ".join(parts)


def pole_case(poles, rtol=3e-5):
    """Describe a pole configuration: real or complex, distinct or repeated.

    Poles closer than `rtol` of their own modulus count as repeated:
    rounding the coefficients splits a p-fold root by about eps**(1/p),
    6e-6 for a triple root.

    Returns
    -------
    str
        For a hybrid's cubic one of ``"one real root and a complex pair"``,
        ``"three distinct real roots"``, ``"a double real root and a simple
        one"``, ``"a triple real root"``; in general the real roots and the
        complex pairs with their multiplicities (``"a double complex pair"``,
        ``"two double real roots"``, ...).

    Examples
    --------
    >>> pole_case([-1.0, -2 + 3j, -2 - 3j])
    'one real root and a complex pair'
    >>> pole_case([-4.0, -4.0, -9.0])
    'a double real root and a simple one'
    >>> pole_case([-1 + 2j, -1 - 2j, -1 + 2j, -1 - 2j])
    'a double complex pair (repeated)'
    """
    p = np.asarray(poles, dtype=complex).ravel()
    scale = max(np.abs(p).max(), np.finfo(float).tiny)
    real = np.abs(p.imag) <= rtol * np.maximum(np.abs(p), 1e-9 * scale)
    real_mults = _groups(p.real[real] + 0j, rtol) if real.any() else []
    upper = p[~real & (p.imag > 0)]
    pair_mults = _groups(upper, rtol) if upper.size else []
    parts = []
    if real_mults:
        parts.append(_describe(real_mults, "real root"))
    if pair_mults:
        text = _describe(pair_mults, "complex pair")
        if any(m > 1 for m in pair_mults):
            text += " (repeated)"
        parts.append(text)
    return " and ".join(parts)


def quadratic_integral(A, z0, Q, t, states):
    """Exact running integral ``int_0^t z(s)^T Q z(s) ds`` of a free linear response.

    Used for the energy dissipated in a damper (``Q = c d d^T`` with ``d^T z``
    the damper's stroke rate). Each interval ``[t_j, t_{j+1}]`` contributes
    ``z(t_j)^T W(h_j) z(t_j)`` with ``W(h) = int_0^h exp(A^T s) Q exp(A s) ds``
    from Van Loan's block exponential, so the result has no quadrature error.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    z0 : ndarray, shape (n,)
        State at t = 0.
    Q : ndarray, shape (n, n)
        Symmetric weight.
    t : ndarray, shape (T,)
        Increasing times, ``t[0] >= 0``.
    states : ndarray, shape (n, T)
        The states at `t` (from `modal_response` with ``C = I``).

    Returns
    -------
    ndarray, shape (T,)
    """
    n = A.shape[0]
    starts = np.concatenate([np.asarray(z0, float)[:, None], states[:, :-1]], axis=1)
    steps = np.diff(np.concatenate([[0.0], t]))
    # group steps equal to 1e-12 of their own length (a uniform grid needs one
    # block exponential, not T); a zero step (t[0] = 0) adds nothing
    keys = np.where(steps > 0, np.round(np.log(np.where(steps > 0, steps, 1.0)), 12), -np.inf)
    uniq, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    W = np.stack([_gramian_increment(A, Q, steps[i]) if steps[i] > 0 else np.zeros((n, n))
                  for i in first])
    inc = np.einsum("it,tij,jt->t", starts, W[inverse.ravel()], starts)
    return np.cumsum(inc)


def _gramian_increment(A, Q, h):
    """W(h) = int_0^h exp(A^T s) Q exp(A s) ds.

    Van Loan's block exponential holds exp(-A^T h) beside exp(A h), so for
    |A| h >> 1 it cancels catastrophically. It is therefore taken over
    h / 2^k with |A| h / 2^k <= 1/2 and doubled k times with
    W(2h) = W(h) + exp(A h)^T W(h) exp(A h), where every term is benign.
    """
    from scipy.linalg import expm

    n = A.shape[0]
    norm = np.abs(A).sum(axis=1).max() * h
    k = max(0, int(np.ceil(np.log2(max(norm, 1e-300) / 0.5))))
    h0 = h / 2.0 ** k
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A.T
    M[:n, n:] = Q
    M[n:, n:] = A
    F = expm(M * h0)
    E = F[n:, n:]
    W = E.T @ F[:n, n:]
    for _ in range(k):
        W = W + E.T @ W @ E
        E = E @ E
    return W
