"""Compiled numerics of the fits: responses with their Jacobian, Levenberg-Marquardt steps.

The response of a rational model and its parameter Jacobian:

A model's crush per unit impact speed is ``x(s) = N(s) / D(s)`` with monic
D of distinct roots p_k, so ``x(t) = sum_k N(p_k) / D'(p_k) exp(p_k t)`` and
its derivatives of order o carry a factor p_k^o. With Q = N_j D - N D_j
(the subscript j a derivative with respect to parameter j), differentiating
the pole and the residue gives

    dx^(o)/dtheta_j = sum_k (a_jok t + b_jok) exp(p_k t),
    a = p^o Q(p) / D'(p)^2,
    b = (o p^(o-1) Q(p) + p^o Q'(p)) / D'(p)^2 - p^o Q(p) D''(p) / D'(p)^3.

A fit evaluates this for a few parameter sets per iteration, then solves a
few normal equations of a handful of unknowns; in compiled code each is one
call, where numpy needs dozens of small array operations whose overhead
outweighs the arithmetic.
"""

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, error_model="numpy")
_ANCHOR = 64  # samples between exact exponentials on a uniform grid


@njit(**_JIT)
def _horner(coef, x):
    """Value, first and second derivative of the polynomial coef (highest first) at x."""
    f = 0j
    d1 = 0j
    d2 = 0j
    for a in coef:
        d2 = d2 * x + d1
        d1 = d1 * x + f
        f = f * x + a
    return f, d1, 2.0 * d2


@njit(**_JIT)
def _relative_gap(p):
    """min |p_i - p_j| / max(|p_i|, |p_j|, 1e-3 max|p|): how nearly repeated the poles are."""
    n = p.size
    top = 0.0
    for k in range(n):
        top = max(top, abs(p[k]))
    floor = max(1e-3 * top, np.finfo(np.float64).tiny)
    gap = np.inf
    for i in range(n):
        for j in range(i + 1, n):
            gap = min(gap, abs(p[i] - p[j]) / max(abs(p[i]), abs(p[j]), floor))
    return gap


@njit(**_JIT)
def _pair_weights(p):
    """Weights that keep one pole of each conjugate pair, doubled (the sum's real part is taken).

    A pole without a conjugate partner (a real root with a rounding-size
    imaginary part) keeps weight 1.
    """
    n = p.size
    w = np.ones(n)
    for i in range(n):
        if p[i].imag <= 0.0 or w[i] != 1.0:
            continue
        for j in range(n):
            if j != i and w[j] == 1.0 and p[j].imag < 0.0 and \
                    abs(p[j] - np.conj(p[i])) <= 1e-10 * abs(p[i]):
                w[i], w[j] = 2.0, 0.0
                break
    return w


@njit(**_JIT)
def response(poles, num, den, dnum, dden, t, dt, orders, cluster_tol, Y, J, clustered):
    """Signals Y[s, o] = x^(orders[o])(t) and their Jacobian J[s, j, o] for each set s.

    poles (S, n) the roots of den; num (S, a), den (S, n+1) monic; dnum (S, P, a), dden (S, P, n+1) their
    derivatives. dt > 0 marks a uniform grid (powers of exp(p dt), exact
    exponentials every _ANCHOR samples). Sets whose relative pole gap is
    below cluster_tol are flagged in `clustered`, and their Y, J left unset.
    """
    S, P = dnum.shape[0], dnum.shape[1]
    n = den.shape[1] - 1
    O = orders.size
    T = t.size
    ycoef = np.empty((O, n), np.complex128)
    acoef = np.empty((P, O, n), np.complex128)
    bcoef = np.empty((P, O, n), np.complex128)
    er = np.empty(T)
    ei = np.empty(T)
    for s in range(S):
        p = poles[s]
        if n > 1 and _relative_gap(p) < cluster_tol:
            clustered[s] = True
            continue
        clustered[s] = False
        for k in range(n):
            pk = p[k]
            D, D1, D2 = _horner(den[s], pk)
            Nv, N1, _ = _horner(num[s], pk)
            inv = 1.0 / D1
            po = 1.0 + 0j
            for o in range(orders[O - 1] + 1):
                for oi in range(O):
                    if orders[oi] == o:
                        ycoef[oi, k] = po * Nv * inv
                po *= pk
            for j in range(P):
                Nj, Nj1, _ = _horner(dnum[s, j], pk)
                Dj, Dj1, _ = _horner(dden[s, j], pk)
                q = Nj * D - Nv * Dj
                dq = Nj1 * D + Nj * D1 - N1 * Dj - Nv * Dj1
                for oi in range(O):
                    o = orders[oi]
                    po = pk ** o
                    dpo = o * pk ** (o - 1) if o > 0 else 0.0 + 0j
                    acoef[j, oi, k] = po * q * inv * inv
                    bcoef[j, oi, k] = (dpo * q + po * dq) * inv * inv - po * q * D2 * inv * inv * inv
        Y[s] = 0.0
        J[s] = 0.0
        w = _pair_weights(p)
        for k in range(n):
            if w[k] == 0.0:
                continue
            pk = p[k]
            z = np.exp(pk * dt) if dt > 0 else 0j
            e = 0j
            for i in range(T):
                if dt <= 0 or i % _ANCHOR == 0:
                    e = np.exp(pk * t[i])
                else:
                    e *= z
                er[i] = w[k] * e.real
                ei[i] = w[k] * e.imag
            # one contiguous pass per output row (vectorisable)
            for oi in range(O):
                c = ycoef[oi, k]
                row = Y[s, oi]
                for i in range(T):
                    row[i] += c.real * er[i] - c.imag * ei[i]
                for j in range(P):
                    a = acoef[j, oi, k]
                    b = bcoef[j, oi, k]
                    row = J[s, j, oi]
                    for i in range(T):
                        row[i] += (a.real * t[i] + b.real) * er[i] - (a.imag * t[i] + b.imag) * ei[i]


@njit(**_JIT)
def normal_equations(r, J):
    """J J^T (S, P, P), J r (S, P) and the cost r.r (S,), inf where not finite."""
    S, P, n = J.shape
    A = np.empty((S, P, P))
    g = np.empty((S, P))
    cost = np.empty(S)
    for s in range(S):
        c = 0.0
        for i in range(n):
            c += r[s, i] * r[s, i]
        cost[s] = c if np.isfinite(c) else np.inf
        for p in range(P):
            acc = 0.0
            for i in range(n):
                acc += J[s, p, i] * r[s, i]
            g[s, p] = acc
            for q in range(p + 1):
                acc = 0.0
                for i in range(n):
                    acc += J[s, p, i] * J[s, q, i]
                A[s, p, q] = acc
                A[s, q, p] = acc
    return A, g, cost


@njit(**_JIT)
def _solve(M, b):
    """x with M x = b (Gaussian elimination, partial pivoting); NaN if M is singular."""
    P = b.size
    M = M.copy()
    x = b.copy()
    for k in range(P):
        piv = k
        for i in range(k + 1, P):
            if abs(M[i, k]) > abs(M[piv, k]):
                piv = i
        if M[piv, k] == 0.0 or not np.isfinite(M[piv, k]):
            x[:] = np.nan
            return x
        if piv != k:
            for j in range(P):
                M[k, j], M[piv, j] = M[piv, j], M[k, j]
            x[k], x[piv] = x[piv], x[k]
        for i in range(k + 1, P):
            f = M[i, k] / M[k, k]
            for j in range(k, P):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for k in range(P - 1, -1, -1):
        acc = x[k]
        for j in range(k + 1, P):
            acc -= M[k, j] * x[j]
        x[k] = acc / M[k, k]
    return x


@njit(**_JIT)
def propose(theta, A, g, lam, lower, upper, idx):
    """Marquardt steps of the sets idx: trial points (len(idx), P) and predicted reductions.

    The damping scales the diagonal of J J^T (floored at 1e-12 of its
    largest entry); a singular system falls back to a scaled gradient step;
    the trial is clipped to the bounds.
    """
    P = theta.shape[1]
    trial = np.empty((idx.size, P))
    predicted = np.empty(idx.size)
    M = np.empty((P, P))
    diag = np.empty(P)
    for q in range(idx.size):
        s = idx[q]
        top = 0.0
        for p in range(P):
            top = max(top, A[s, p, p])
        for p in range(P):
            diag[p] = max(A[s, p, p], 1e-12 * top + 1e-300)
            for j in range(P):
                M[p, j] = A[s, p, j]
            M[p, p] += lam[s] * diag[p]
        delta = _solve(M, -g[s])
        if not np.isfinite(delta).all():
            for p in range(P):
                delta[p] = -g[s, p] / diag[p] / (1 + lam[s])
        for p in range(P):
            d = delta[p] if np.isfinite(delta[p]) else 0.0
            trial[q, p] = min(max(theta[s, p] + d, lower[p]), upper[p])
        red = 0.0
        for p in range(P):
            step_p = trial[q, p] - theta[s, p]
            red += 2 * g[s, p] * step_p
            for j in range(P):
                red += step_p * A[s, p, j] * (trial[q, j] - theta[s, j])
        predicted[q] = -red
    return trial, predicted


@njit(**_JIT)
def accept(idx, trial, predicted, c_new, A_new, g_new, theta, cost, A, g, lam, nu, active, tol):
    """Take the trials that lower the cost, update the damping (Nielsen's rule); in place.

    A set stops when an accepted step gains less than `tol` of its cost,
    when its damping exceeds 1e12 without progress, or when it no longer moves.
    """
    P = theta.shape[1]
    for q in range(idx.size):
        s = idx[q]
        moved = 0.0
        for p in range(P):
            moved = max(moved, abs(trial[q, p] - theta[s, p]))
        if np.isfinite(c_new[q]) and c_new[q] < cost[s] and moved > 0:
            rho = (cost[s] - c_new[q]) / max(predicted[q], 1e-300)
            gain = (cost[s] - c_new[q]) / max(cost[s], 1e-300)
            theta[s] = trial[q]
            cost[s] = c_new[q]
            A[s] = A_new[q]
            g[s] = g_new[q]
            lam[s] = max(lam[s] * max(1.0 / 3.0, 1 - (2 * min(max(rho, 0.0), 1.0) - 1) ** 3), 1e-15)
            nu[s] = 2.0
            done = gain < tol
        else:
            lam[s] *= nu[s]
            nu[s] *= 2.0
            done = lam[s] > 1e12
        if done or moved < 1e-10:
            active[s] = False
