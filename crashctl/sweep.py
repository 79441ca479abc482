"""Crash metrics of very many designs at once, exactly, without a loop per design.

`sweep` takes broadcastable parameter arrays (say a million hybrid designs)
and returns arrays of metrics. For every design the poles come from closed
forms (quadratic formula, Cardano / trigonometric cubic, polished by Newton),
the crush from its residue expansion ``x(t) = Re sum_i R_i exp(p_i t)``, and
each event from a vectorised root finder: a coarse bracket on a
design-scaled grid, then safeguarded Newton steps on the exact expansion
(velocity zero for the maximum crush, acceleration zero for separation,
jerk zero for the peak deceleration). Designs are processed in chunks that
bound the memory, on one thread per core.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import modal
from ._validation import positive_array
from .models import get_model

__all__ = ["sweep", "SweepResult"]

_GRID = 24
_NEWTON = 40
_MAX_LOBES = 256  # local maxima of the deceleration visited for the peak, at most
_METRICS = ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
            "restitution", "peak_deceleration", "time_of_peak_deceleration")


@dataclass(frozen=True)
class SweepResult:
    """Metrics of a parameter sweep, as arrays of the parameters' broadcast shape (SI units).

    Attributes
    ----------
    max_crush, time_of_max_crush, separation_time, rebound_velocity, restitution,
    peak_deceleration, time_of_peak_deceleration : ndarray
        As `crashctl.CrashMetrics`; NaN where the event does not occur. The
        peak deceleration is that of the contact phase, NaN for a design that
        never separates.
    fallback : int
        Designs with near-repeated poles, evaluated one by one with the
        state-space kernel instead.
    """

    max_crush: np.ndarray
    time_of_max_crush: np.ndarray
    separation_time: np.ndarray
    rebound_velocity: np.ndarray
    restitution: np.ndarray
    peak_deceleration: np.ndarray
    time_of_peak_deceleration: np.ndarray
    fallback: int = 0

    def as_dict(self):
        return {k: getattr(self, k) for k in _METRICS}


# -- poles in closed form ------------------------------------------------------------

def _polish(den, r, steps=2):
    """Newton steps on the monic polynomial den (P, n+1) at roots r (P, n)."""
    dd = den[:, :-1] * np.arange(den.shape[1] - 1, 0, -1)
    for _ in range(steps):
        f = np.zeros_like(r)
        df = np.zeros_like(r)
        for j in range(den.shape[1]):
            f = f * r + den[:, j, None]
        for j in range(dd.shape[1]):
            df = df * r + dd[:, j, None]
        ok = np.abs(df) > 0
        r = np.where(ok, r - f / np.where(ok, df, 1.0), r)
    return r


def _roots(den):
    """Roots of monic polynomials of degree 1–4, (P, n) complex.

    A zero constant term gives an exact zero root (the Maxwell model's
    permanent set), the others from the deflated polynomial.
    """
    n = den.shape[1] - 1
    structural = den[:, -1] == 0
    if structural.any() and n > 1:
        out = np.empty(den.shape[:1] + (n,), complex)
        out[structural, :-1] = _roots(den[structural, :-1])
        out[structural, -1] = 0.0
        if (~structural).any():
            out[~structural] = _roots(den[~structural])
        return out
    if n == 1:
        return -den[:, 1:].astype(complex)
    if n == 2:
        b, c = den[:, 1], den[:, 2]
        disc = b * b - 4 * c
        sq = np.sqrt(np.abs(disc))
        # stable real pair: q = -(b + sign(b) sqrt(disc))/2, roots q and c/q
        q = -0.5 * (b + np.copysign(sq, b))
        real = disc >= 0
        safe_q = np.where(q == 0, 1.0, q)
        r1 = np.where(real, q, -0.5 * b + 0.5j * sq)
        r2 = np.where(real, np.where(q == 0, 0.0, c / safe_q), -0.5 * b - 0.5j * sq)
        return np.stack([r1, r2], axis=1).astype(complex)
    if n == 3:
        a, b, c = den[:, 1], den[:, 2], den[:, 3]
        p = b - a * a / 3
        q = 2 * a ** 3 / 27 - a * b / 3 + c
        disc = (q / 2) ** 2 + (p / 3) ** 3
        one = disc > 0
        # one real root (Cardano, the cancellation-free branch)
        sq = np.sqrt(np.where(one, disc, 0.0))
        u = np.cbrt(-q / 2 - np.copysign(sq, q))
        y1 = np.where(u != 0, u - p / (3 * np.where(u != 0, u, 1.0)), 0.0)
        r_real = y1 - a / 3
        s = -a - r_real  # sum of the pair
        # product of the pair by Vieta, from whichever relation does not cancel
        by_b = b - r_real * s
        by_c = -c / np.where(r_real != 0, r_real, 1.0)
        prod = np.where((np.abs(r_real * s) < 0.5 * np.abs(b)) | (r_real == 0), by_b, by_c)
        half = s / 2
        im = np.sqrt(np.maximum(prod - half * half, 0.0))
        pair_re = np.sqrt(np.maximum(half * half - prod, 0.0))
        # three real roots (trigonometric form)
        mp = np.where(one, 1.0, -p / 3)
        rad = 2 * np.sqrt(np.maximum(mp, 0.0))
        arg = np.clip(np.where(one, 0.0, (3 * q / (2 * np.where(p == 0, -1.0, p)))
                               * np.sqrt(1 / np.maximum(mp, 1e-300))), -1, 1)
        phi = np.arccos(arg) / 3
        t3 = [rad * np.cos(phi - 2 * np.pi * k / 3) - a / 3 for k in range(3)]
        roots = np.where(one[:, None],
                         np.stack([r_real + 0j, half + pair_re + 1j * im, half - pair_re - 1j * im], 1),
                         np.stack(t3, axis=1) + 0j)
        return _polish(den, roots)
    N = den.shape[0]
    comp = np.zeros((N, n, n))
    comp[:, 0, :] = -den[:, 1:]
    comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(comp)


# -- the expansion at per-design times ---------------------------------------------------

def _at(R, p, t, order):
    """Re sum_i R_i p_i^order exp(p_i t) at one time t (P,) per design."""
    return _real_sum(R * _pow(p, order) * np.exp(p * t[:, None]))


def _pow(p, order):
    """p ** order for a small integer order, by products (complex pow is slow)."""
    out = np.ones_like(p)
    for _ in range(order):
        out = out * p
    return out


def _real_sum(z):
    """Re z summed over its few columns (faster than a reduction along a short axis)."""
    out = z[:, 0].real.copy()
    for k in range(1, z.shape[1]):
        out += z[:, k].real
    return out


def _on_grid(R, p, t0, h, order, points=_GRID):
    """The expansion's `order`-th derivative on the grids t0 + j h, j < points: (P, points).

    Powers of exp(p h) by repeated products over (P, K) arrays, one grid point
    at a time, so no (P, K, points) temporary is formed.
    """
    w = R * _pow(p, order) * np.exp(p * t0[:, None])
    step = np.exp(p * h[:, None])
    out = np.empty((points, R.shape[0]))
    out[0] = _real_sum(w)
    for j in range(1, points):
        np.multiply(w, step, out=w)
        out[j] = _real_sum(w)
    return out.T


def _first_crossing(R, p, t0, h, order, rising, limit, h_max=None):
    """Bracket [lo, hi] of the first zero of the `order`-th derivative after t0.

    Scans a grid of _GRID points of spacing h per design; designs without a
    sign change scan the next stretch, with the spacing quadrupled, until `limit`.
    Returns lo, hi (NaN where no zero before limit).
    """
    P = t0.size
    lo = np.full(P, np.nan)
    hi = np.full(P, np.nan)
    todo = np.arange(P)
    start, step = t0.copy(), h.copy()
    while todo.size:
        y = _on_grid(R[todo], p[todo], start[todo], step[todo], order)
        s0, s1 = y[:, :-1], y[:, 1:]
        hit = (s0 < 0) & (s1 >= 0) if rising else (s0 > 0) & (s1 <= 0)
        found = hit.any(axis=1)
        j = np.argmax(hit, axis=1)
        idx = todo[found]
        lo[idx] = start[idx] + j[found] * step[idx]
        hi[idx] = lo[idx] + step[idx]
        rest = todo[~found]
        start[rest] += (_GRID - 1) * step[rest]
        step[rest] = step[rest] * 4 if h_max is None else np.minimum(step[rest] * 4, h_max[rest])
        todo = rest[start[rest] < limit[rest]]
    return lo, hi


def _newton(R, p, lo, hi, order):
    """Zero of the `order`-th derivative in [lo, hi] (a sign change), safeguarded Newton.

    Started from the secant through the bracket's ends; each design stops on
    its own convergence (a step below 1e-14 of t, or a value within the
    rounding of the sum), so a design's result does not depend on the other
    designs of its chunk. NaN where [lo, hi] holds no sign change.
    """
    c = R * _pow(p, order)
    c1 = c * p
    f_lo = _real_sum(c * np.exp(p * lo[:, None]))
    f_hi = _real_sum(c * np.exp(p * hi[:, None]))
    valid = (np.sign(f_lo) != np.sign(f_hi)) | (f_lo == 0) | (f_hi == 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(f_hi != f_lo, lo - f_lo * (hi - lo) / (f_hi - f_lo), 0.5 * (lo + hi))
    t = np.where((t > lo) & (t < hi), t, 0.5 * (lo + hi))
    t[~valid] = np.nan
    # the sum's rounding at the bracket's start (the terms only decay after it):
    # below it Newton only dithers
    noise = 64 * np.finfo(float).eps * (np.abs(c) * np.exp(p.real * lo[:, None])).sum(axis=1)
    live = np.flatnonzero(valid)
    everyone = live.size == t.size
    for _ in range(_NEWTON):
        tl = t[live]
        # while every design is still iterating, skip the gathers
        pl, cl, c1l = (p, c, c1) if everyone else (p[live], c[live], c1[live])
        e = np.exp(pl * tl[:, None])
        f = _real_sum(cl * e)
        df = _real_sum(c1l * e)
        same = np.sign(f) == np.sign(f_lo[live])
        lo[live] = np.where(same, tl, lo[live])
        hi[live] = np.where(same, hi[live], tl)
        f_lo[live] = np.where(same, f, f_lo[live])
        with np.errstate(divide="ignore", invalid="ignore"):
            new = tl - f / df
        bad = ~np.isfinite(new) | (new <= lo[live]) | (new >= hi[live])
        new = np.where(bad, 0.5 * (lo[live] + hi[live]), new)
        quiet = np.abs(f) <= noise[live]
        new = np.where(quiet, tl, new)
        t[live] = new
        live = live[(np.abs(new - tl) > 1e-14 * np.abs(tl))
                    & (hi[live] - lo[live] > 1e-14 * np.abs(tl)) & ~quiet]
        everyone = live.size == t.size
        if live.size == 0:
            break
    return t


def _chunk_metrics(R, p, v0):
    """Metrics for designs with expansion (R, p): dict of (P,) arrays.

    R, p hold one pole of each conjugate pair (with twice its residue) and
    the real poles, so every evaluation is the real part of a short sum.
    """
    P = R.shape[0]
    mod = np.abs(p)
    scale = mod.max(axis=1)
    live_pole = mod > 1e-9 * scale[:, None]
    nonzero = np.where(live_pole, mod, np.inf).min(axis=1)
    # the first scan spans one period at the geometric mean of the poles' moduli
    typical = np.exp(np.where(live_pole, np.log(np.where(live_pole, mod, 1.0)), 0.0).sum(axis=1)
                     / live_pole.sum(axis=1))
    # ... but never coarser than a sixth of the fastest oscillation's period,
    # so the first event of an oscillating response is not stepped over
    h_osc = np.pi / (3 * np.maximum(np.abs(p.imag).max(axis=1), 1e-300))
    h = np.minimum((2 * np.pi / typical) / (_GRID - 1), h_osc)
    limit = 60.0 / nonzero
    zero = np.zeros(P)
    out = {k: np.full(P, np.nan) for k in _METRICS}
    lo, hi = _first_crossing(R, p, zero, h, 1, rising=False, limit=limit, h_max=h_osc)
    ok = np.flatnonzero(np.isfinite(lo))
    if ok.size == 0:
        return out
    Ro, po = R[ok], p[ok]
    t_m = _newton(Ro, po, lo[ok], hi[ok], 1)
    out["time_of_max_crush"][ok] = t_m
    out["max_crush"][ok] = _at(Ro, po, t_m, 0)
    lo2, hi2 = _first_crossing(Ro, po, t_m, h[ok], 2, rising=True, limit=t_m + limit[ok],
                               h_max=h_osc[ok])
    sep = np.isfinite(lo2)
    idx = ok[sep]
    Rs, ps = Ro[sep], po[sep]
    t_s = _newton(Rs, ps, lo2[sep], hi2[sep], 2)
    v_r = _at(Rs, ps, t_s, 1)
    out["separation_time"][idx] = t_s
    out["rebound_velocity"][idx] = v_r
    out["restitution"][idx] = np.abs(v_r) / v0[idx]
    # peak deceleration of the contact phase: the deceleration at impact or at
    # a local maximum (jerk rising through zero) before separation; every
    # maximum is visited (an oscillation has one a period)
    best_t = np.zeros(idx.size)
    best_a = _at(Rs, ps, best_t, 2)
    start = np.zeros(idx.size)
    live = np.arange(idx.size)
    hp = np.minimum(h[ok][sep], t_s / (_GRID - 1))
    h_lobe = h_osc[ok][sep]
    for lobe in range(_MAX_LOBES):
        # the first maximum on the fine grid (a fast mode's early peak is short);
        # after it, one stretch to the separation unless an oscillation asks for finer steps
        step = hp[live] if lobe == 0 else np.minimum(
            h_lobe[live], np.maximum((t_s[live] - start[live]) / (_GRID - 1), hp[live]))
        lo3, hi3 = _first_crossing(Rs[live], ps[live], start[live], step, 3, rising=True,
                                   limit=t_s[live], h_max=h_lobe[live])
        found = np.isfinite(lo3) & (lo3 < t_s[live])
        live, lo3, hi3 = live[found], lo3[found], np.minimum(hi3[found], t_s[live[found]])
        if live.size == 0:
            break
        tz = _newton(Rs[live], ps[live], lo3, hi3, 3)
        inside = np.isfinite(tz)
        live, tz = live[inside], tz[inside]
        hi3 = hi3[inside]
        az = _at(Rs[live], ps[live], tz, 2)
        better = az < best_a[live]
        best_t[live[better]], best_a[live[better]] = tz[better], az[better]
        start[live] = hi3
    out["peak_deceleration"][idx] = -best_a
    out["time_of_peak_deceleration"][idx] = best_t
    return out


def sweep(model, v0, *, chunk=32768, workers=None, **parameters):
    """Exact crash metrics of many designs at once.

    Parameters
    ----------
    model : str or model class
        Any crashctl model (`TwoMass`: the metrics of m2).
    v0 : float or array_like
        Impact speed(s) [m/s], broadcast with the parameters.
    chunk : int, optional
        Designs per chunk (bounds the memory: about 2 kB per design).
    workers : int, optional
        Threads (default: one per core, at most 4).
    **parameters : array_like
        The model's parameters (SI units), broadcastable.

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> k = np.array([2e5, 4e5, 8e5])
    >>> res = cc.sweep("kelvin", v0=15.0, k=k, c=2e4, m=1500.0)
    >>> res.max_crush.round(3)
    array([0.661, 0.549, 0.442])
    >>> bool(np.isclose(res.max_crush[1], cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0).max_crush))
    True
    """
    cls = get_model(model)
    params = cls._batch_params(parameters)
    v0 = positive_array("v0", v0)
    shape = np.broadcast_shapes(v0.shape, *(a.shape for a in params.values()))
    flat = {k: np.broadcast_to(a, shape).ravel() for k, a in params.items()}
    v0f = np.broadcast_to(v0, shape).ravel()
    n = v0f.size
    results = {k: np.empty(n) for k in _METRICS}
    fallback = np.zeros(n, bool)

    def run(start):
        sl = slice(start, min(start + chunk, n))
        num, den = cls.crash_polynomials(**{k: a[sl] for k, a in flat.items()})
        num = np.broadcast_to(num, (den.shape[0], num.shape[-1]))
        p = _roots(den)
        dp = _derivative_at_roots(p)
        nval = np.zeros_like(p)
        for j in range(num.shape[1]):
            nval = nval * p + num[:, j, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            # an exactly repeated root divides by zero here; its design falls back below
            R = v0f[sl, None] * nval / dp
        fallback[sl] = modal._relative_gap(p) < 1e-7
        # one pole of each conjugate pair, twice its residue; designs grouped
        # by how many poles remain
        upper = p.imag >= 0
        R = R * np.where(p.imag > 0, 2.0, 1.0)
        order = np.argsort(~upper, axis=1, kind="stable")
        p, R = np.take_along_axis(p, order, axis=1), np.take_along_axis(R, order, axis=1)
        kept = upper.sum(axis=1)
        rows = np.arange(sl.start, sl.stop)
        for count in np.unique(kept):
            g = np.flatnonzero(kept == count)
            m = _chunk_metrics(R[g, :count], p[g, :count], v0f[rows[g]])
            for k in _METRICS:
                results[k][rows[g]] = m[k]

    starts = range(0, n, chunk)
    workers = modal._WORKERS if workers is None else int(workers)
    if workers > 1 and n > chunk:
        with ThreadPoolExecutor(workers) as pool:
            list(pool.map(run, starts))
    else:
        for s in starts:
            run(s)
    for i in np.flatnonzero(fallback):
        # near-repeated poles: the residue expansion cancels; use the exact kernel
        model_i = cls(**{k: float(a[i]) for k, a in flat.items()})
        met = model_i.crash(float(v0f[i])).metrics
        for k in _METRICS:
            results[k][i] = getattr(met, k)
    return SweepResult(**{k: v.reshape(shape) for k, v in results.items()},
                       fallback=int(fallback.sum()))


def _derivative_at_roots(p):
    """prod_{j != i} (p_i - p_j) for each root: D'(p_i) of the monic polynomial."""
    n = p.shape[1]
    out = np.ones_like(p)
    for i in range(n):
        for j in range(n):
            if i != j:
                out[:, i] *= p[:, i] - p[:, j]
    return out
