"""Crash metrics of very many designs at once, exactly, without a loop per design.

`sweep` takes broadcastable parameter arrays (say a million hybrid designs)
and returns arrays of metrics. For every design the poles come from closed
forms (quadratic formula, Cardano / trigonometric cubic, polished by Newton),
the crush from its residue expansion ``x(t) = Re sum_i R_i exp(p_i t)``, and
each event from a root finder run per design in compiled code (see
`crashctl._events`): a coarse bracket on a design-scaled grid, then
safeguarded Newton steps on the exact expansion (velocity zero for the
maximum crush, acceleration zero for separation, jerk zero for the peak
deceleration). Designs are processed in chunks that bound the memory, on
one thread per core.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import modal
from ._validation import positive_array
from .models import get_model

__all__ = ["sweep", "SweepResult"]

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
    # compiled on first use (cached on disk), so importing crashctl stays light
    from . import _events

    cls = get_model(model)
    params = cls._batch_params(parameters)
    v0 = positive_array("v0", v0)
    shape = np.broadcast_shapes(v0.shape, *(a.shape for a in params.values()))
    flat = {k: np.broadcast_to(a, shape).ravel() for k, a in params.items()}
    v0f = np.broadcast_to(v0, shape).ravel()
    n = v0f.size
    results = np.empty((len(_METRICS), n))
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
        # one pole of each conjugate pair, twice its residue, first in each row
        upper = p.imag >= 0
        R = R * np.where(p.imag > 0, 2.0, 1.0)
        order = np.argsort(~upper, axis=1, kind="stable")
        p, R = np.take_along_axis(p, order, axis=1), np.take_along_axis(R, order, axis=1)
        out = np.empty((len(_METRICS), den.shape[0]))
        _events.metrics(np.ascontiguousarray(R), np.ascontiguousarray(p),
                        upper.sum(axis=1), np.ascontiguousarray(v0f[sl]), out)
        results[:, sl] = out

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
        results[:, i] = [getattr(met, k) for k in _METRICS]
    return SweepResult(**{k: v.reshape(shape) for k, v in zip(_METRICS, results)},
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
