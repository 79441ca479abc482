"""The one event finder: exact zeros of a response and its derivatives.

A linear response is a residue expansion ``Re Σ c_k exp(p_k t)``; its
events — the first velocity zero (maximum crush), the end of deceleration
(separation), the jerk zero at the peak deceleration, a front's return to
its permanent crush — are zeros of one of its derivatives, refined from a
bracket by the same safeguarded Newton iteration that `crashctl.sweep`
runs per design in compiled code (`crashctl._kernels`). Where poles nearly
repeat the expansion cancels, and `zero_of` refines on any exact
evaluation (the state-space solution) instead, with the same safeguards.
"""

import numpy as np

__all__ = ["expansion_zero", "zero_of", "exact_metrics", "restitution"]

#: a restitution this close above 1 is an elastic crash computed in rounding
_ELASTIC_ROUNDING = 1e-9


def expansion_zero(residues, poles, order, lo, hi):
    """The zero in [lo, hi] of the `order`-th derivative of ``Re Σ R_k exp(p_k t)``.

    Parameters
    ----------
    residues, poles : array_like of complex
        The expansion's terms (all poles, or one of each conjugate pair with
        twice its residue).
    order : int
        Which derivative (0 the function itself).
    lo, hi : float
        A bracket of the zero [s].

    Returns
    -------
    float
        The zero, NaN if [lo, hi] holds no sign change.

    Examples
    --------
    >>> import numpy as np
    >>> # x(t) = sin t as Re(-i e^{it}): its derivative cos t is zero at pi/2
    >>> t = expansion_zero([-1j], [1j], 1, 1.0, 2.0)
    >>> bool(abs(t - np.pi / 2) < 1e-14)
    True
    """
    from .. import _kernels

    p = np.ascontiguousarray(poles, dtype=complex)
    c = np.ascontiguousarray(np.asarray(residues, dtype=complex) * p ** order)
    # one zero: the sweep's own Newton iteration, interpreted (compiling it costs seconds)
    return float(_kernels.interpreted("_newton")(c, np.ascontiguousarray(c * p), p, p.size,
                                                 float(lo), float(hi)))


def zero_of(f, df, lo, hi, guess=None, noise=0.0):
    """The zero in [lo, hi] of an exactly evaluable function, by safeguarded Newton.

    Parameters
    ----------
    f, df : callable
        The function and its derivative, of a float.
    lo, hi : float
        A bracket of the zero.
    guess : float, optional
        Where to start (default the middle of the bracket).
    noise : float, optional
        A value this small counts as zero (the rounding of the evaluation).

    Returns
    -------
    float
        The zero, NaN if [lo, hi] holds no sign change.

    Examples
    --------
    >>> round(zero_of(lambda x: x * x - 2.0, lambda x: 2 * x, 1.0, 2.0), 12)
    1.414213562373
    """
    f_lo, f_hi = f(lo), f(hi)
    if np.sign(f_lo) == np.sign(f_hi) and f_lo != 0 and f_hi != 0:
        return np.nan
    x = guess if guess is not None and lo < guess < hi else 0.5 * (lo + hi)
    for _ in range(60):
        fx = f(x)
        if abs(fx) <= noise:
            return x
        if np.sign(fx) == np.sign(f_lo):
            lo, f_lo = x, fx
        else:
            hi = x
        d = df(x)
        new = x - fx / d if d != 0 else 0.5 * (lo + hi)
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - x) <= 1e-15 * abs(x):
            return new
        x = new
    return x


def exact_metrics(model, v0):
    """The event metrics of a linear model's crash, from its residue expansion.

    The search `crashctl.sweep` runs for each design: the first velocity
    zero (maximum crush), the end of deceleration after it (separation,
    rebound velocity, restitution) and the largest deceleration of the
    contact phase, at any time after impact.

    Parameters
    ----------
    model : CrashModel
    v0 : float
        Impact speed [m/s].

    Returns
    -------
    dict or None
        The `crashctl.metrics.SWEPT` metrics (SI units, NaN where an event
        does not occur), None where the poles nearly repeat and the expansion
        cannot be trusted.

    Examples
    --------
    >>> import crashctl as cc
    >>> m = exact_metrics(cc.Kelvin(k=4e5, c=2e4, m=1500.0), 15.0)
    >>> round(m["max_crush"], 4), round(1e3 * m["time_of_max_crush"], 2)
    (0.5492, 77.16)
    """
    from .. import _kernels
    from ..metrics import SWEPT

    num, den = (np.atleast_2d(np.asarray(a, float)) for a in
                type(model).crash_polynomials(**model.parameters))
    n = den.shape[1] - 1
    R, p = np.zeros((1, n), complex), np.zeros((1, n), complex)
    K, repeated = np.empty(1, np.int64), np.empty(1, bool)
    speed = np.array([float(v0)])
    # one design: the sweep's kernels, interpreted (same numbers, no compilation)
    _kernels.interpreted("residue_expansion")(np.ascontiguousarray(num), np.ascontiguousarray(den),
                                              speed, R, p, K, repeated)
    if repeated[0]:
        return None
    out = np.empty((len(SWEPT), 1))
    _kernels.interpreted("event_metrics")(R, p, K, speed, out)
    return dict(zip(SWEPT, out[:, 0].tolist()))


def restitution(e):
    """Restitution values with the rounding of an elastic crash removed.

    A single-mass structure returns at most the energy it took, so e <= 1;
    an exactly elastic one computes as 1 + a few ulps, which is reported as
    1. Larger values are kept: the measured mass of a multi-mass model can
    leave faster than it came (the front hands it energy).

    Parameters
    ----------
    e : float or ndarray
        |v′| / v0.

    Returns
    -------
    float or ndarray

    Examples
    --------
    >>> float(restitution(1.0000000000000004)), float(restitution(1.11))
    (1.0, 1.11)
    """
    e = np.asarray(e, dtype=float)
    out = np.where((e > 1.0) & (e <= 1.0 + _ELASTIC_ROUNDING), 1.0, e)
    return float(out) if out.ndim == 0 else out
