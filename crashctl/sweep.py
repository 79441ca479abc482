"""Crash metrics of very many designs at once, exactly, without a loop per design.

`sweep` takes broadcastable parameter arrays (say a million hybrid designs)
and returns arrays of metrics. For every design the poles come from closed
forms (quadratic formula, Cardano / trigonometric cubic, polished by Newton),
the crush from its residue expansion ``x(t) = Re sum_i R_i exp(p_i t)``, and
each event from a root finder run per design in compiled code (see
`crashctl._kernels`): a coarse bracket on a design-scaled grid, then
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
from .metrics import SWEPT
from .models.registry import require_linear
from .models.events import exact_metrics, restitution

__all__ = ["sweep", "SweepResult"]


@dataclass(frozen=True)
class SweepResult:
    """Metrics of a parameter sweep, as arrays of the parameters' broadcast shape (SI units).

    Attributes
    ----------
    max_crush, time_of_max_crush, separation_time, rebound_velocity, restitution,
    peak_deceleration, time_of_peak_deceleration : ndarray
        The metrics of `crashctl.metrics.SWEPT`, as `crashctl.CrashMetrics`;
        NaN where the event does not occur, and for a design whose response
        overflows (e.g. a stiffness of 1e200). The peak deceleration is that
        of the contact phase, NaN for a design that never separates; an
        elastic design's restitution is exactly 1.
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
        return {k: getattr(self, k) for k in SWEPT}


def sweep(model, v0, *, chunk=32768, workers=None, **parameters):
    """Exact crash metrics of many designs at once.

    Parameters
    ----------
    model : str or model class
        Any registered crashctl model (a name or class); the metrics are
        those of its measured mass (`CrashModel.measured`, e.g. m2 of `TwoMass`).
    v0 : float or array_like
        Impact speed(s) [m/s], broadcast with the parameters.
    chunk : int, optional
        Designs per chunk (bounds the working memory: a few hundred bytes per design).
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
    from . import _kernels

    cls = require_linear(model, "sweep", "a loop over model.crash(v0).metrics, or "
                                         "model.events(v0)")
    params = cls._batch_params(parameters)
    v0 = positive_array("v0", v0)
    shape = np.broadcast_shapes(v0.shape, *(a.shape for a in params.values()))
    flat = {k: np.broadcast_to(a, shape).ravel() for k, a in params.items()}
    v0f = np.broadcast_to(v0, shape).ravel()
    n = v0f.size
    results = np.empty((len(SWEPT), n))
    fallback = np.zeros(n, bool)

    def run(start):
        sl = slice(start, min(start + chunk, n))
        with np.errstate(over="ignore", invalid="ignore"):
            # an overflowing design gets NaN metrics from the kernel
            num, den = cls.crash_polynomials(**{k: a[sl] for k, a in flat.items()})
        num = np.broadcast_to(num, (den.shape[0], num.shape[-1]))
        R, p, K, fallback[sl] = _expansion(num, den, v0f[sl])
        out = np.empty((len(SWEPT), den.shape[0]))
        _kernels.event_metrics(R, p, K, np.require(v0f[sl], float, "CW"), out)
        results[:, sl] = _physical(out)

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
        try:
            met = model_i.crash(float(v0f[i])).metrics
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            # a design so extreme that its response overflows: no metrics
            results[:, i] = np.nan
            continue
        results[:, i] = [getattr(met, k) for k in SWEPT]
    return SweepResult(**{k: v.reshape(shape) for k, v in zip(SWEPT, results)},
                       fallback=int(fallback.sum()))


_RESTITUTION = SWEPT.index("restitution")


def _physical(rows):
    """Metric rows (len(SWEPT), N) as a crash response reports them, in place.

    An elastic design's restitution is 1, not 1 + rounding, as a crash
    response reports it, so that the two agree on every design.
    """
    rows[_RESTITUTION] = restitution(rows[_RESTITUTION])
    return rows


def _expansion(num, den, v0):
    """Residues and poles of v0 N/D, one pole of each conjugate pair (twice its
    residue) first in each row: R, p (P, n), the count K (P,) of kept terms and
    the rows whose expansion cancels too much to be trusted (nearly repeated poles)."""
    from . import _kernels

    S, n = den.shape[0], den.shape[1] - 1
    R = np.zeros((S, n), complex)
    p = np.zeros((S, n), complex)
    K = np.empty(S, np.int64)
    repeated = np.empty(S, bool)
    # writeable C arrays: one compiled signature for every caller
    _kernels.residue_expansion(np.require(num, float, "CW"), np.require(den, float, "CW"),
                               np.require(v0, float, "CW"), R, p, K, repeated)
    return R, p, K, repeated


def model_metrics(model, v0):
    """Exact crash metrics of one model, events found on its expansion (any time after impact).

    The same search as `sweep`, without its batching: a dict of the
    `crashctl.metrics.SWEPT` metrics (SI units, NaN where an event does not occur).

    Parameters
    ----------
    model : CrashModel
        Any linear crashctl model.
    v0 : float
        Impact speed [m/s].

    Examples
    --------
    >>> import crashctl as cc
    >>> from crashctl.sweep import model_metrics
    >>> kelvin = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
    >>> m = model_metrics(kelvin, 15.0)
    >>> round(m["max_crush"], 4) == round(kelvin.crash(15.0).max_crush, 4)
    True
    """
    found = exact_metrics(model, float(v0))
    if found is None:
        # near-repeated poles: the residue expansion cancels; use the exact kernel
        met = model.crash(float(v0)).metrics
        return {k: float(getattr(met, k)) for k in SWEPT}
    rows = _physical(np.array([[found[k]] for k in SWEPT]))
    return dict(zip(SWEPT, rows[:, 0].tolist()))
