"""Compiled per-design event search for `crashctl.sweep`.

Every design's crush is a short residue expansion ``x(t) = Re sum_k R_k
exp(p_k t)`` (one pole of each conjugate pair, with twice its residue). The
events are zeros of its derivatives: the velocity's for the maximum crush,
the acceleration's for separation, the jerk's for the deceleration's local
maxima. Each is bracketed on a design-scaled grid (powers of ``exp(p h)``
by products) and then found by safeguarded Newton steps on the exact
expansion. The loop runs per design in compiled code because the scans stop
at different points for different designs; vectorised, every design would
pay for the slowest one's scan and for the temporaries.
"""

import numpy as np
from numba import njit

GRID = 24          # points per bracketing scan
NEWTON = 40        # Newton steps per event, at most
MAX_LOBES = 256    # local maxima of the deceleration visited, at most
N_METRICS = 7      # rows of the output, in sweep's _METRICS order

_EPS = np.finfo(float).eps
_JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(**_JIT)
def _value(c, p, K, t):
    """Re sum_k c_k exp(p_k t)."""
    s = 0.0
    for k in range(K):
        s += (c[k] * np.exp(p[k] * t)).real
    return s


@njit(**_JIT)
def _crossing(c, p, K, t0, h, rising, limit, h_max, w, z):
    """Bracket (lo, hi) of the first sign change of Re sum c exp(p t) after t0.

    Scans GRID points of spacing h; without a sign change the next stretch
    follows with the spacing quadrupled (at most h_max), until `limit`.
    (NaN, NaN) when none is found.
    """
    start, step = t0, h
    while True:
        for k in range(K):
            w[k] = c[k] * np.exp(p[k] * start)
            z[k] = np.exp(p[k] * step)
        prev = 0.0
        for k in range(K):
            prev += w[k].real
        for j in range(1, GRID):
            cur = 0.0
            for k in range(K):
                w[k] = w[k] * z[k]
                cur += w[k].real
            if (prev < 0.0 and cur >= 0.0) if rising else (prev > 0.0 and cur <= 0.0):
                lo = start + (j - 1) * step
                return lo, lo + step
            prev = cur
        start += (GRID - 1) * step
        step = min(step * 4.0, h_max)
        if not start < limit:
            return np.nan, np.nan


@njit(**_JIT)
def _newton(c, c1, p, K, lo, hi):
    """Zero of Re sum c exp(p t) in [lo, hi] (c1 = c p: its derivative), safeguarded Newton.

    Started from the secant through the bracket's ends; stops when a step is
    below 1e-14 of t or the value is within the rounding of the sum. NaN
    when [lo, hi] holds no sign change.
    """
    f_lo = _value(c, p, K, lo)
    f_hi = _value(c, p, K, hi)
    if not ((np.sign(f_lo) != np.sign(f_hi)) or f_lo == 0.0 or f_hi == 0.0):
        return np.nan
    t = lo - f_lo * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
    if not (lo < t < hi):
        t = 0.5 * (lo + hi)
    # the sum's rounding at the bracket's start (the terms only decay after it):
    # below it Newton only dithers
    noise = 0.0
    for k in range(K):
        noise += abs(c[k]) * np.exp(p[k].real * lo)
    noise *= 64 * _EPS
    for _ in range(NEWTON):
        f = 0.0
        df = 0.0
        for k in range(K):
            e = np.exp(p[k] * t)
            f += (c[k] * e).real
            df += (c1[k] * e).real
        if np.sign(f) == np.sign(f_lo):
            lo, f_lo = t, f
        else:
            hi = t
        if abs(f) <= noise:
            return t
        new = t - f / df
        if not (np.isfinite(new) and lo < new < hi):
            new = 0.5 * (lo + hi)
        moved = abs(new - t) > 1e-14 * abs(t)
        wide = hi - lo > 1e-14 * abs(t)
        t = new
        if not (moved and wide):
            break
    return t


@njit(**_JIT)
def _design(R, p, K, v0, out, i):
    """The metrics of one design (R, p: its K expansion terms) into out[:, i]."""
    c = np.empty((5, K), np.complex128)
    for k in range(K):
        c[0, k] = R[k]
        for o in range(1, 5):
            c[o, k] = c[o - 1, k] * p[k]
    w = np.empty(K, np.complex128)
    z = np.empty(K, np.complex128)
    scale = 0.0
    for k in range(K):
        scale = max(scale, abs(p[k]))
    nonzero = np.inf
    log_sum = 0.0
    n_live = 0
    max_im = 0.0
    for k in range(K):
        mod = abs(p[k])
        if mod > 1e-9 * scale:
            nonzero = min(nonzero, mod)
            log_sum += np.log(mod)
            n_live += 1
        max_im = max(max_im, abs(p[k].imag))
    # the first scan spans one period at the geometric mean of the poles' moduli,
    # but never coarser than a sixth of the fastest oscillation's period, so
    # the first event of an oscillating response is not stepped over
    typical = np.exp(log_sum / n_live)
    h_osc = np.pi / (3 * max(max_im, 1e-300))
    h = min((2 * np.pi / typical) / (GRID - 1), h_osc)
    limit = 60.0 / nonzero
    for r in range(N_METRICS):
        out[r, i] = np.nan

    lo, hi = _crossing(c[1], p, K, 0.0, h, False, limit, h_osc, w, z)
    if not np.isfinite(lo):
        return
    t_m = _newton(c[1], c[2], p, K, lo, hi)
    out[1, i] = t_m
    out[0, i] = _value(c[0], p, K, t_m)
    if not np.isfinite(t_m):
        return
    lo, hi = _crossing(c[2], p, K, t_m, h, True, t_m + limit, h_osc, w, z)
    if not np.isfinite(lo):
        return
    t_s = _newton(c[2], c[3], p, K, lo, hi)
    if not np.isfinite(t_s):
        return
    v_r = _value(c[1], p, K, t_s)
    out[2, i] = t_s
    out[3, i] = v_r
    out[4, i] = abs(v_r) / v0
    # peak deceleration of the contact phase: at impact or at a local maximum
    # (jerk rising through zero) before separation; every maximum is visited
    # (an oscillation has one a period)
    best_t = 0.0
    best_a = _value(c[2], p, K, 0.0)
    start = 0.0
    hp = min(h, t_s / (GRID - 1))
    for lobe in range(MAX_LOBES):
        # the first maximum on the fine grid (a fast mode's early peak is short);
        # after it, one stretch to the separation unless an oscillation asks for finer steps
        step = hp if lobe == 0 else min(h_osc, max((t_s - start) / (GRID - 1), hp))
        lo, hi = _crossing(c[3], p, K, start, step, True, t_s, h_osc, w, z)
        if not (np.isfinite(lo) and lo < t_s):
            break
        hi = min(hi, t_s)
        tz = _newton(c[3], c[4], p, K, lo, hi)
        if not np.isfinite(tz):
            break
        az = _value(c[2], p, K, tz)
        if az < best_a:
            best_t, best_a = tz, az
        start = hi
    out[5, i] = -best_a
    out[6, i] = best_t


@njit(**_JIT)
def metrics(R, p, K, v0, out):
    """Metrics of designs i (R[i, :K[i]], p[i, :K[i]], impact speed v0[i]) into out[:, i].

    Rows: max crush, its time, separation time, rebound velocity,
    restitution, peak deceleration, its time (NaN where an event does not occur).
    """
    for i in range(R.shape[0]):
        _design(R[i], p[i], K[i], v0[i], out, i)
