"""Identify model parameters from a measured crash pulse.

`fit` adjusts a model's physical parameters so that its crash response
matches the test's kinematics over a window; `compare` fits several models
and ranks them. Parameters are searched in log space, so every fit is
physically realizable (positive springs, dampers and masses) by
construction.

The search is a Levenberg–Marquardt iteration run on several starting
points at once: each iteration evaluates every start's cost, gradient and
Gauss–Newton matrix in one compiled call (`crashctl._kernels`), without
storing the residuals. The Jacobian is analytic: with the crush
``X(s) = v0 N(s)/D(s)`` of the model, its derivative with respect to a
parameter is ``v0 (N' D - N D') / D²``, whose inverse Laplace transform is
``sum_i (a_i t + b_i) exp(p_i t)`` over the poles; the polynomial
derivatives come from complex steps, exact to rounding. Near-repeated poles
fall back to the state-space kernel with central differences.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from . import modal
from .kinematics import Kinematics
from .errors import FitError
from .models import get_model
from .sweep import model_metrics
from .units import G0

__all__ = ["fit", "fit_two_phase", "model_name", "compare", "DEFAULT_MODELS", "FitResult", "Comparison", "GoodnessOfFit", "goodness_of_fit"]

_SIGNALS = ("crush", "velocity", "acceleration")
_OBJECTIVES = {"crush": {"crush": 1.0},
               "kinematics": {"crush": 1.0, "velocity": 1.0},
               "all": {"crush": 1.0, "velocity": 1.0, "acceleration": 1.0}}
_LOG_BOUNDS = (np.log(1e-6), np.log(1e13))
_STEP = 1e-30  # complex step
# the residue expansion serves while its terms' initial velocities cancel by
# less than this (poles about 1e-3 apart); the Jacobian's cancel by its square
_MAX_CANCELLATION = 1e3


# ---------------------------------------------------------------------------
# statistics

@dataclass(frozen=True)
class GoodnessOfFit:
    """Goodness of fit with MATLAB's ``gof`` definitions (DESIGN §6).

    Attributes
    ----------
    sse : float
        Σ (y − ŷ)².
    rsquare : float
        1 − SSE/SST.
    adjrsquare : float
        1 − SSE (n − 1) / (SST (n − p)).
    rmse : float
        √(SSE / (n − p)).
    n : int
        Number of samples.
    p : int
        Number of fitted parameters.
    """

    sse: float
    rsquare: float
    adjrsquare: float
    rmse: float
    n: int
    p: int

    def as_dict(self):
        return {"sse": self.sse, "rsquare": self.rsquare, "adjrsquare": self.adjrsquare,
                "rmse": self.rmse, "n": self.n}


def goodness_of_fit(y, yhat, p):
    """`GoodnessOfFit` of a model `yhat` with `p` fitted parameters to data `y`.

    Examples
    --------
    >>> g = goodness_of_fit([1.0, 2.0, 3.0, 4.0], [1.1, 1.9, 3.2, 3.9], p=1)
    >>> round(g.sse, 4), round(g.rsquare, 4), round(g.rmse, 4)
    (0.07, 0.986, 0.1528)
    """
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    n = y.size
    sse = float(np.sum((y - yhat) ** 2))
    sst = float(np.sum((y - y.mean()) ** 2))
    dof = n - p
    return GoodnessOfFit(sse=sse, rsquare=1 - sse / sst, adjrsquare=1 - sse * (n - 1) / (sst * dof),
                         rmse=float(np.sqrt(sse / dof)), n=n, p=p)


# ---------------------------------------------------------------------------
# the residual/Jacobian kernel

def _rational_response(num, den, dnum, dden, t, orders, dt=None, gain=None, target=None,
                       store=True):
    """Derivatives `orders` of x(t) (per unit v0), their parameter Jacobian and the
    normal equations of the residuals ``gain Y - target``.

    num (N, a), den (N, n+1) monic; dnum (N, p, a), dden (N, p, n+1) their
    derivatives. Returns Y (N, O, T) and J (N, p, O, T) (one set's worth,
    overwritten, unless `store`), J_r^T J_r (N, p, p), J_r^T r (N, p), the
    cost r.r (N,) and a status per set: 0 done, 1 near-repeated poles, 2 a
    non-finite coefficient (neither filled, cost inf).
    """
    # compiled on first use (cached on disk), so importing crashctl stays light
    from . import _kernels

    N, P = dnum.shape[:2]
    O = len(orders)
    rows = N if store else 1
    Y, J = np.empty((rows, O, t.size)), np.empty((rows, P, O, t.size))
    A, g = np.zeros((N, P, P)), np.zeros((N, P))
    cost, status = np.empty(N), np.empty(N, np.int8)
    gain = np.ones(O) if gain is None else gain
    target = np.zeros((O, t.size)) if target is None else target
    num, den, dnum, dden, t, gain, target = (_c_array(a) for a in
                                             (num, den, dnum, dden, t, gain, target))
    _kernels.fit_normal(num, den, dnum, dden, t, 0.0 if dt is None else float(dt),
                        np.asarray(orders, np.int64), _MAX_CANCELLATION, gain, target, A, g,
                        cost, status, Y, J, bool(store))
    return Y, J, A, g, cost, status


def _c_array(a):
    """`a` as a writeable C-contiguous float array (one compiled signature for every caller)."""
    if (type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable):
        return a
    return np.require(a, float, "CW")


def _normal_equations(r, J):
    """J J^T (N, p, p), J r (N, p) and r.r (N,) (inf where not finite) of stored residuals."""
    with np.errstate(over="ignore", invalid="ignore"):
        cost = np.einsum("sn,sn->s", r, r)
    return (np.einsum("spn,sqn->spq", J, J), np.einsum("spn,sn->sp", J, r),
            np.where(np.isfinite(cost), cost, np.inf))


# ---------------------------------------------------------------------------
# problems: free parameters in log space for each model

class _Problem:
    """Maps free log-parameters to a model's parameters; residuals and Jacobians."""

    def __init__(self, cls, data, v0, mass, weights, mass_split=None):
        self.cls = cls
        self.v0 = v0
        self.mass = mass
        self.t = data.time
        self.dt = modal._uniform_step(self.t)
        self.weights = weights
        self.signals = [s for s in _SIGNALS if weights.get(s, 0) > 0]
        self.orders = [_SIGNALS.index(s) for s in self.signals]
        self.data = np.stack([getattr(data, s) for s in self.signals])
        if set(self.signals) == {"crush"}:
            # the paper's objective: residuals in metres, so SSE and RMSE are MATLAB's
            self.scale = np.ones(1)
        else:
            self.scale = np.array([weights[s] / max(np.sqrt(np.mean(getattr(data, s) ** 2)), 1e-300)
                                   for s in self.signals])
        specs = cls.parameter_specs()
        names = [s.name for s in specs if not s.fixed]
        self.roles = {s.name: s.role for s in specs}
        # the test gives the total mass; where a model has two, their split is fitted
        self.masses = cls.parameters_with_role("mass")
        self.fit_split = len(self.masses) == 2 and mass_split is None
        self.mass_split = mass_split
        self.split_name = f"{self.masses[0]}/M" if len(self.masses) == 2 else None
        if self.fit_split:
            names.append(self.split_name)
            self.roles[self.split_name] = "split"
        self.names = names
        lo, hi = zip(*[(np.log(0.02 / 0.98), np.log(0.98 / 0.02)) if n == self.split_name
                       else _LOG_BOUNDS for n in names])
        self.lower, self.upper = np.array(lo), np.array(hi)
        P = len(names)
        self._steps = np.concatenate([np.zeros((1, P)), np.eye(P)]) * (1j * _STEP)
        self._cache = {}

    def params(self, theta):
        """Model parameters for free log-parameters theta (..., p) (complex allowed)."""
        p = {}
        for j, name in enumerate(self.names):
            if name == self.split_name:
                s = 1.0 / (1.0 + np.exp(-theta[..., j]))
                p[self.masses[0]], p[self.masses[1]] = self.mass * s, self.mass * (1 - s)
            else:
                p[name] = np.exp(theta[..., j])
        ones = np.ones(theta.shape[:-1])
        if len(self.masses) == 2 and not self.fit_split:
            p[self.masses[0]] = self.mass * self.mass_split * ones
            p[self.masses[1]] = self.mass * (1 - self.mass_split) * ones
        elif len(self.masses) == 1:
            p[self.masses[0]] = self.mass * ones
        return p

    def _polynomials(self, theta, jacobian):
        """num, den (N, a), (N, n+1) at theta (N, p) and their derivatives (N, p, ...)."""
        N = theta.shape[0]
        if jacobian:
            th = theta[:, None, :] + self._steps[None]  # (N, 1+P, P)
        else:
            th = theta[:, None, :].astype(complex)
        num, den = self.cls.crash_polynomials(**self.params(th))
        dnum = num[:, 1:].imag / _STEP if jacobian else np.zeros((N, 0, num.shape[-1]))
        dden = den[:, 1:].imag / _STEP if jacobian else np.zeros((N, 0, den.shape[-1]))
        # C arrays: one compiled signature of the kernels
        return (np.ascontiguousarray(num[:, 0].real), np.ascontiguousarray(den[:, 0].real),
                dnum, dden)

    def _thinned(self, stride):
        """Times, their step (None if not uniform) and the weighted data at every `stride`-th sample."""
        cached = self._cache.get(stride)
        if cached is None:
            t = np.ascontiguousarray(self.t[::stride])
            target = np.ascontiguousarray(self.data[:, ::stride] * self.scale[:, None])
            cached = self._cache[stride] = (t, None if self.dt is None else self.dt * stride, target)
        return cached

    def evaluate(self, theta, jacobian=True, stride=1):
        """Model signals Y (N, O, T) and dY/dtheta (N, p, O, T) at every `stride`-th sample."""
        theta = np.atleast_2d(theta)
        t, dt, _ = self._thinned(stride)
        num, den, dnum, dden = self._polynomials(theta, jacobian)
        Y, J, *_, status = _rational_response(num, den, dnum, dden, t, self.orders, dt=dt)
        if status.any():
            clustered = np.flatnonzero(status == 1)
            if clustered.size:
                Y[clustered], Jc = self._state_space(theta[clustered], jacobian, t)
                if jacobian:
                    J[clustered] = Jc
            # a step that overflowed: infinite cost, so it is never taken
            Y[status == 2] = np.inf
            J[status == 2] = 0.0
        return self.v0 * Y, self.v0 * J

    def normal(self, theta, jacobian=True, stride=1):
        """J^T J (N, p, p), J^T r (N, p) and the cost r.r (N,) of the weighted residuals.

        The same quantities as from `residuals`, without storing the
        signals: one compiled pass per parameter set.
        """
        theta = np.atleast_2d(theta)
        t, dt, target = self._thinned(stride)
        num, den, dnum, dden = self._polynomials(theta, jacobian)
        *_, A, g, cost, status = _rational_response(num, den, dnum, dden, t, self.orders, dt=dt,
                                                    gain=self.v0 * self.scale, target=target,
                                                    store=False)
        clustered = np.flatnonzero(status == 1)
        if clustered.size:
            r, J = self.residuals(theta[clustered], jacobian, stride)
            if not jacobian:
                J = np.zeros((clustered.size, 0, r.shape[1]))
            A[clustered], g[clustered], cost[clustered] = _normal_equations(r, J)
        return A, g, cost

    def _state_space(self, theta, jacobian, t):
        """Exact state-space kernel; central differences for the Jacobian."""
        N, P = theta.shape
        h = 1e-6
        pts = [theta]
        if jacobian:
            for j in range(P):
                for sign in (1, -1):
                    q = theta.copy()
                    q[:, j] += sign * h
                    pts.append(q)
        allp = np.concatenate(pts)
        Y = self.cls.crash_batch(1.0, t, outputs=tuple(self.signals), **self.params(allp))
        Y = Y.reshape(len(pts), N, len(self.signals), t.size)
        if not jacobian:
            return Y[0], None
        J = np.stack([(Y[1 + 2 * j] - Y[2 + 2 * j]) / (2 * h) for j in range(P)], axis=1)
        return Y[0], J

    def residuals(self, theta, jacobian=True, stride=1):
        """Weighted residuals (N, n) and their Jacobian (N, p, n)."""
        Y, J = self.evaluate(theta, jacobian, stride)
        s = self.scale[None, :, None]
        r = (Y * s - self._thinned(stride)[2][None]).reshape(Y.shape[0], -1)
        if not jacobian:
            return r, None
        Jr = (J * s[:, None]).reshape(J.shape[0], J.shape[1], -1)
        return r, Jr

    def cost(self, theta, stride=1):
        return self.normal(theta, jacobian=False, stride=stride)[2]


def _levenberg_marquardt(problem, theta0, max_iter=200, tol=1e-10, stride=1):
    """Minimise ||r(theta)||² from several starts at once (theta0: (S, p)).

    Marquardt's scaled damping with Nielsen's update of the damping from the
    ratio of actual to predicted reduction; a step is accepted only where it
    lowers the cost. Returns theta (S, p), cost (S,), iterations and J J^T
    (S, p, p) at theta.
    """
    from . import _kernels

    theta = np.clip(np.array(theta0, dtype=float), problem.lower, problem.upper)
    S, P = theta.shape
    A, g, cost = problem.normal(theta, stride=stride)
    lam = np.full(S, 1e-3)
    nu = np.full(S, 2.0)
    active = np.isfinite(cost)
    it = 0
    while it < max_iter:
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        it += 1
        trial, predicted = _kernels.propose(theta, A, g, lam, problem.lower, problem.upper, idx)
        A_new, g_new, c_new = problem.normal(trial, stride=stride)
        _kernels.accept(idx, trial, predicted, c_new, A_new, g_new, theta, cost, A, g, lam, nu,
                        active, tol)
    return theta, cost, it, A


# ---------------------------------------------------------------------------
# starting points: a coarse grid about the test's own scales

def _kelvin_guess(v0, c_max, t_m, m):
    """Kelvin k, c whose closed-form maximum crush and its time match the test's.

    For an underdamped Kelvin model C/(v0 t_m) = exp(-ζφ/√(1-ζ²)) sin φ / φ
    with φ = atan2(√(1-ζ²), ζ), decreasing from 2/π (ζ = 0) to 1/e (ζ → 1);
    the test's ratio is clipped into that range and solved for ζ.
    """
    from scipy.optimize import brentq

    def ratio(z):
        # scalar math: brentq calls this some thirty times
        s = math.sqrt(1 - z * z)
        phi = math.atan2(s, z)
        return math.exp(-z * phi / s) * math.sin(phi) / phi

    target = min(max(c_max / (v0 * t_m), ratio(0.98) + 1e-9), 2 / math.pi - 1e-6)
    zeta = brentq(lambda z: ratio(z) - target, 1e-6, 0.98)
    s = math.sqrt(1 - zeta ** 2)
    wn = math.atan2(s, zeta) / (s * t_m)
    return m * wn ** 2, 2 * zeta * wn * m


def _candidates(problem, test_metrics):
    """A coarse grid of starting points (log space) spanning plausible scales.

    Stiffness is scaled by the spring-mass stiffness m (v0/C)² of the test,
    damping by the critical damping of that stiffness; every element spans
    orders of magnitude around them (the grid also reaches the two-element
    limits of the hybrids and the two-mass model).
    """
    v0, m = problem.v0, problem.mass
    c_max, t_m = test_metrics.max_crush, test_metrics.time_of_max_crush
    if not (np.isfinite(c_max) and np.isfinite(t_m)):
        t_m = problem.t[-1] / 2
        c_max = 0.55 * v0 * t_m
    k0, c0 = _kelvin_guess(v0, c_max, t_m, m)
    k0 = max(k0, 1e-3)
    ccrit = 2 * np.sqrt(k0 * m)
    # points per axis: dense for one parameter (an oscillator's cost has many
    # local minima in its stiffness), coarser as the dimension grows
    per_axis = {1: 41, 2: 9, 3: 5}.get(len(problem.names), 4)
    axes = []
    for name in problem.names:
        role = problem.roles[name]
        if role == "split":
            axes.append(np.log(np.array([0.15, 0.3, 0.5]) / np.array([0.85, 0.7, 0.5])))
        elif role == "stiffness":
            axes.append(np.log(k0 * np.logspace(-2 if per_axis > 9 else -1.5,
                                                2 if per_axis > 9 else 1.5, per_axis)))
        else:
            axes.append(np.log(ccrit * np.logspace(-2.5, 1.0, per_axis + (per_axis < 9))))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
    kelvin = []
    for name in problem.names:
        role = problem.roles[name]
        kelvin.append(np.log(0.3 / 0.7) if role == "split"
                      else np.log(k0 if role == "stiffness" else max(c0, 1e-3)))
    return np.vstack([kelvin, grid])


def _pick_starts(problem, candidates, count=3):
    """The `count` best candidates by cost on a thinned time grid, distinct in log space."""
    # a coarser thinning than the first iterations': only the ranking counts
    stride = max(1, problem.t.size // 150)
    cost = problem.cost(candidates, stride=stride)
    order = np.argsort(cost)
    chosen = []
    for i in order:
        if not np.isfinite(cost[i]):
            break
        if all(np.abs(candidates[i] - candidates[j]).max() > 0.5 for j in chosen):
            chosen.append(i)
        if len(chosen) == count:
            break
    return candidates[chosen] if chosen else candidates[order[:count]]


# ---------------------------------------------------------------------------
# results

_METRIC_KEYS = ("max_crush", "time_of_max_crush", "rebound_velocity", "restitution",
                "peak_deceleration")
_METRIC_LABELS = {"max_crush": ("max crush", "m", 1.0), "time_of_max_crush": ("time of max crush", "ms", 1e3),
                  "rebound_velocity": ("rebound velocity", "m/s", 1.0),
                  "restitution": ("restitution", "", 1.0),
                  "peak_deceleration": ("peak deceleration", "g", 1 / G0)}


@dataclass(frozen=True)
class FitResult:
    """A fitted model with its statistics, response and metrics (see `fit`).

    Attributes
    ----------
    model : CrashModel
        The fitted model (for a hybrid fit, of the class asked for).
    parameters, standard_errors : dict
        Fitted physical parameters and their standard errors (SI units).
    statistics : GoodnessOfFit
        Of the crush over the window (MATLAB definitions).
    statistics_by_signal : dict
        GoodnessOfFit of crush, velocity and acceleration over the window.
    window : tuple of float
        (start, stop) [s].
    window_rule : str
    objective : dict
        Weights of crush, velocity, acceleration.
    coefficients : tuple or None
        (t, u, v) for a hybrid fit, (t, u, v, w) for two-mass.
    hybrid1, hybrid2 : Hybrid1, Hybrid2 or None
        Both equivalent hybrids of a hybrid fit.
    constraints : dict
        The paper's coefficient conditions and whether they hold (hybrids).
    notes : tuple of str
        Parameters at a search bound and degenerate limits.
    response : CrashResponse
        The model's crash response on the test's time base (t >= 0).
    test : Kinematics
        The test's kinematics (t >= 0).
    metrics : dict
        For each metric key: ``{"test": ..., "model": ..., "error_percent": ...}``.
    starts, iterations : int
    contact_statistics : GoodnessOfFit
        Of the crush from impact to the test's separation, the span on which
        `compare` ranks every model (single- and two-phase alike).
    """

    model: object
    parameters: dict
    standard_errors: dict
    statistics: GoodnessOfFit
    statistics_by_signal: dict
    window: tuple
    window_rule: str
    objective: dict
    coefficients: tuple | None
    hybrid1: object
    hybrid2: object
    constraints: dict
    notes: tuple
    response: object = field(repr=False)
    test: object = field(repr=False)
    metrics: dict = field(repr=False)
    starts: int = 0
    iterations: int = 0
    contact_statistics: GoodnessOfFit | None = None

    @property
    def name(self):
        return self.model.name

    def report(self):
        """A readable text report: parameters, statistics, metrics."""
        lines = [f"{type(self.model).__name__} fitted on {self.window[0]:.4f}–{self.window[1]:.4f} s "
                 f"(window {self.window_rule!r}, objective "
                 + ", ".join(f"{k} {v:g}" for k, v in self.objective.items()) + ")"]
        lines.append("parameters:")
        units = {spec.name: spec.unit for spec in self.model.parameter_specs()}
        for k, v in self.parameters.items():
            se = self.standard_errors.get(k)
            unit = units.get(k, "")
            lines.append(f"  {k:>4} = {v:12.6g} {unit:6}" + (f" ± {se:.3g}" if se is not None else ""))
        if self.coefficients is not None:
            lines.append("coefficients: " + ", ".join(f"{n} = {c:.6g}" for n, c in
                                                    zip("tuvw", self.coefficients)))
        if self.hybrid1 is not None:
            lines.append(f"equivalent hybrids: {self.hybrid1!r}, {self.hybrid2!r}")
        st = self.statistics
        lines.append(f"crush fit: SSE = {st.sse:.6g} m², R² = {st.rsquare:.6f}, adj. R² = "
                     f"{st.adjrsquare:.6f}, RMSE = {st.rmse * 1e3:.3f} mm, n = {st.n}")
        lines.append(f"{'metric':<22}{'test':>12}{'model':>12}{'error':>10}")
        for key in _METRIC_KEYS:
            label, unit, f = _METRIC_LABELS[key]
            row = self.metrics[key]
            err = row["error_percent"]
            lines.append(f"{label + (' [' + unit + ']' if unit else ''):<22}{row['test'] * f:12.4g}"
                         f"{row['model'] * f:12.4g}" + (f"{err:9.1f}%" if np.isfinite(err) else f"{'—':>10}"))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def as_dict(self):
        """JSON-ready summary (SI units)."""
        return {"model": self.model.name, "parameters": dict(self.parameters),
                "standard_errors": dict(self.standard_errors),
                "coefficients": None if self.coefficients is None else list(self.coefficients),
                "statistics": self.statistics.as_dict(),
                "window": list(self.window), "objective": dict(self.objective),
                "metrics": {"test": {k: self.metrics[k]["test"] for k in _METRIC_KEYS},
                            "model": {k: self.metrics[k]["model"] for k in _METRIC_KEYS}},
                "notes": list(self.notes)}


def _as_kinematics(data):
    if isinstance(data, Kinematics):
        kin = data
    elif hasattr(data, "kinematics"):
        kin = data.kinematics()
    elif hasattr(data, "integrate"):
        kin = data.integrate()
    else:
        raise TypeError(f"fit needs a Pulse or Kinematics, got {type(data).__name__}")
    if kin.time[0] < 0:
        kin = kin.window(0.0, None)
    return kin


def _window(kin, window):
    m = kin.metrics
    if isinstance(window, str):
        rule = window
        if window == "tm":
            stop = m.time_of_max_crush
        elif window == "separation":
            stop = m.separation_time
        elif window == "end":
            stop = kin.time[-1]
        else:
            raise ValueError(f"unknown window {window!r}; expected 'tm', 'separation', 'end' "
                             "or (start, stop) in seconds")
        if not np.isfinite(stop):
            raise ValueError(f"window {window!r}: the test has no {'maximum crush' if window == 'tm' else 'separation'} "
                             f"in its record (0–{kin.time[-1]:.4f} s); use window='end' or explicit times")
        return (0.0, float(stop)), rule
    try:
        start, stop = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ValueError(f"window must be 'tm', 'separation', 'end' or (start, stop) in seconds, "
                         f"got {window!r}") from None
    if not (0 <= start < stop) or start > kin.time[-1] or stop < kin.time[0]:
        raise ValueError(f"window ({start}, {stop}) s is outside the data (0–{kin.time[-1]:.4f} s) "
                         "or empty")
    return (start, stop), "explicit"


def _objective(objective, weights):
    if weights is not None:
        bad = set(weights) - set(_SIGNALS)
        if bad:
            raise ValueError(f"weights may name {', '.join(_SIGNALS)}; got {', '.join(sorted(bad))}")
        w = {k: float(v) for k, v in weights.items() if float(v) > 0}
        if not w or any(not np.isfinite(v) or v < 0 for v in weights.values()):
            raise ValueError(f"weights must be finite, non-negative and not all zero, got {weights!r}")
        return w
    if objective not in _OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; expected one of "
                         f"{', '.join(_OBJECTIVES)} or weights={{'crush': .., 'velocity': .., "
                         "'acceleration': ..}}")
    return dict(_OBJECTIVES[objective])


def fit(model, data, *, window="end", objective="crush", weights=None, initial=None,
        mass=None, v0=None, mass_split=None):
    """Fit a crash model to a measured pulse.

    Parameters
    ----------
    model : str or model class
        ``"spring-mass"``, ``"kelvin"``, ``"maxwell"``, ``"hybrid1"``, ``"hybrid2"``,
        ``"two-mass"`` or the class; a name with ``"+unloading"`` (e.g.
        ``"hybrid1+unloading"``) fits a two-phase model, see `fit_two_phase`.
    data : Pulse or Kinematics
        The test; its impact speed and mass are used unless given.
    window : {'end', 'separation', 'tm'} or (start, stop), optional
        The fitted time span [s]: the whole record from t = 0 (default, as
        the paper fits the whole crush history), up to the test's separation
        (the contact phase), up to its maximum crush, or explicit times.
    objective : {'crush', 'kinematics', 'all'}, optional
        Crush only (the paper's fit, residuals in metres), crush and
        velocity, or crush, velocity and acceleration. Except for crush only,
        each signal's residual is divided by the signal's RMS over the window,
        so that equal weights mean equal relative importance.
    weights : dict, optional
        Explicit weights of ``crush``, ``velocity``, ``acceleration`` (overrides `objective`).
    initial : dict, optional
        A starting point (physical parameters, SI units) tried before the automatic ones.
    mass : float, optional
        Mass [kg] (`TwoMass`: total m1 + m2); default the test's.
    v0 : float, optional
        Impact speed [m/s]; default the test's.
    mass_split : float, optional
        `TwoMass` only: m1 / (m1 + m2); fitted when not given. The test is
        compared with m2, the passenger compartment, where the accelerometer sits.

    Returns
    -------
    FitResult

    Examples
    --------
    A synthetic test from a known Kelvin model is recovered:

    >>> import crashctl as cc
    >>> truth = cc.Kelvin(k=6e5, c=2e4, m=1500.0)
    >>> result = cc.fit("kelvin", truth.crash(15.0))
    >>> round(result.parameters["k"]), round(result.parameters["c"])
    (600000, 20000)
    """
    if isinstance(model, str) and model.strip().lower().endswith("+unloading"):
        chosen = [name for name, value, default in (
            ("window", window, "end"), ("objective", objective, "crush"),
            ("weights", weights, None), ("mass_split", mass_split, None)) if value != default]
        if chosen:
            raise ValueError(f"a two-phase fit chooses its own windows and objective (loading on "
                             f"[0, t_m], unloading to separation); {', '.join(chosen)} cannot be set")
        return fit_two_phase(model.strip()[:-len("+unloading")], data, mass=mass, v0=v0,
                             initial=initial)
    cls = get_model(model)
    kin = _as_kinematics(data)
    v0 = kin.v0 if v0 is None else float(v0)
    mass = mass if mass is not None else kin.mass
    if mass is None:
        raise ValueError("the test has no mass; give mass= (kg)")
    masses = cls.parameters_with_role("mass")
    if mass_split is not None and len(masses) != 2:
        raise FitError(f"mass_split applies to models with two masses; {cls.__name__} has "
                       f"{len(masses)}")
    if mass_split is not None and not 0 < float(mass_split) < 1:
        raise FitError(f"mass_split is {masses[0]}/({' + '.join(masses)}) and must lie strictly "
                       f"between 0 and 1, got {mass_split!r}")
    if not np.isfinite(v0) or v0 <= 0:
        raise ValueError(f"v0 must be a finite positive impact speed in m/s, got {v0!r}")
    weights = _objective(objective, weights)
    (start, stop), rule = _window(kin, window)
    seg = kin.window(start, stop)
    problem = _Problem(cls, seg, v0, float(mass), weights, mass_split)
    n_free = len(problem.names)
    if seg.time.size < n_free + 2:
        raise ValueError(f"the window {start:.4f}–{stop:.4f} s holds {seg.time.size} samples; "
                         f"{cls.__name__} needs at least {n_free + 2}")
    candidates = _candidates(problem, kin.metrics)
    if initial is not None:
        candidates = np.vstack([_initial_theta(problem, initial), candidates])
    starts = _pick_starts(problem, candidates)
    if initial is not None and not (starts == candidates[0]).all(axis=1).any():
        starts = np.vstack([candidates[0], starts])
    # a few iterations from every start on a thinned record, then the leader
    # polished to convergence on every sample
    theta, cost, it1, _ = _levenberg_marquardt(problem, starts, max_iter=3,
                                               stride=max(1, problem.t.size // 300))
    lead = int(np.argmin(cost))
    theta, cost, it2, normal = _levenberg_marquardt(problem, theta[lead:lead + 1], max_iter=3000)
    iterations = it1 + it2
    best = 0
    if not np.isfinite(cost[best]):
        raise RuntimeError(f"fitting {cls.__name__} failed: no finite cost from {len(starts)} starting "
                           f"points picked among {len(candidates)} (window {start:.4f}–{stop:.4f} s, "
                           f"objective {weights})")
    return _result(cls, problem, theta[best], cost[best], normal[best], kin, seg, (start, stop),
                   rule, weights, len(candidates), iterations)


def model_name(model):
    """The canonical name of a model class or name, two-phase names included.

    Examples
    --------
    >>> model_name("Hybrid_1+unloading"), model_name("twomass")
    ('hybrid1+unloading', 'two-mass')
    """
    if isinstance(model, str) and model.strip().lower().endswith("+unloading"):
        return get_model(model.strip()[:-len("+unloading")]).name + "+unloading"
    return get_model(model).name


def fit_two_phase(loading, data, *, mass=None, v0=None, initial=None):
    """Fit a two-phase model (loading law, then elastic unloading) phase by phase.

    The loading law is fitted on [0, t_m] of the test with equal weights on
    crush and velocity (each scaled by its RMS), so that the model stops
    where the test stops; then the unloading law (k_u, x_p) is fitted on the
    test's unloading phase, t_m to separation, to crush and velocity. The
    unloading law is searched as x_p = s C and a returned energy
    ½ k_u (C − x_p)² = r S_m (S_m the energy the loading law stores at C),
    0 < s, r < 1, so every fit is physical (0 <= x_p < C, k_u > 0, no
    energy created). Statistics are over the contact phase, 0 to the test's
    separation.

    Parameters
    ----------
    loading : str or model class
        The loading law. For ``"two-mass"`` the front element unloads (see
        `crashctl.TwoPhase`) and x_p is the front's permanent crush.
    data : Pulse or Kinematics
    mass, v0 : float, optional
        As for `fit`.
    initial : dict, optional
        Starting point of the loading law (as for `fit`).

    Returns
    -------
    FitResult
        `model` is a `crashctl.TwoPhase`; `parameters` holds the loading
        law's and ``k_u``, ``x_p``.
    """
    from scipy.optimize import least_squares

    from .models import TwoPhase

    cls = get_model(loading)
    kin = _as_kinematics(data)
    tm_test, sep_test = kin.metrics.time_of_max_crush, kin.metrics.separation_time
    if not (np.isfinite(tm_test) and np.isfinite(sep_test)):
        raise ValueError("a two-phase fit needs a test that stops and separates in its record "
                         f"(t_m = {tm_test}, separation = {sep_test})")
    stage1 = fit(cls, kin, window="tm", objective="kinematics", mass=mass, v0=v0, initial=initial)
    law = stage1.model
    v0 = stage1.test.v0 if v0 is None else float(v0)
    seg = kin.window(tm_test, sep_test)
    sx = max(np.sqrt(np.mean(seg.crush ** 2)), 1e-12)
    sv = max(np.sqrt(np.mean(seg.velocity ** 2)), 1e-12)
    m = law.total_mass
    if law.unloads == "front":
        # the front element unloads: x_p and the energy returned refer to the front crush x1
        t_m = law.crash(v0).metrics.time_of_max_crush
        A, _, z1, _, _ = law._system
        z_m = modal.modal_response(A, v0 * z1, np.eye(4), np.array([t_m]))[:, 0]
        C, F_m = z_m[0], law.k1 * z_m[0] + law.c1 * z_m[1]
        stored = 0.5 * law.k1 * C ** 2
        from .models.twophase import _TwoMassPhases
        # only the loading law's matrices are used; the unloading law is the trial's
        phases = _TwoMassPhases(TwoPhase(law, k_u=1.0, x_p=0.0))
        A_f = phases.unloading_matrix(0.0)
    else:
        plastic = TwoPhase.purely_plastic(law).switch(v0)
        C, t_m, F_m = plastic["C"], plastic["t_m"], plastic["F_m"]
        stored = float(law.crash(v0, t=np.array([0.0, t_m])).stored_energy[-1])

    def unloading(q):
        s, r = 1 / (1 + np.exp(-q[0])), 1 / (1 + np.exp(-q[1]))
        x_p = s * C
        k_u = 2 * r * stored / (C - x_p) ** 2
        return k_u, x_p

    tau = seg.time - t_m

    def residuals(q):
        k_u, x_p = unloading(q)
        if law.unloads == "front":
            try:
                A_u, off, tau_s, z_s = phases.unloading_law(z_m, k_u, x_p)
            except ValueError:  # no separation: far from the data
                return np.full(2 * tau.size, 1e3)
            Z = np.empty((4, tau.size))
            unl, free = (tau >= 0) & (tau <= tau_s), tau > tau_s
            Z[:, tau < 0] = z_m[:, None]
            Z[:, unl] = phases.states(A_u, z_m - off, tau[unl]) + off[:, None]
            Z[:, free] = phases.states(A_f, z_s, tau[free] - tau_s)
            return np.concatenate([(Z[2] - seg.crush) / sx, (Z[3] - seg.velocity) / sv])
        # the unloading phase in closed form (TwoPhase.evaluate), from the model's own t_m
        w = np.sqrt(k_u / m)
        amp = C - x_p
        phase = np.clip(w * tau, 0.0, np.pi / 2)
        beyond = np.maximum(w * tau - np.pi / 2, 0.0) / w
        x = np.where(tau <= 0, C, x_p + amp * np.cos(phase) - amp * w * beyond)
        v = np.where(tau <= 0, 0.0, -amp * w * np.sin(phase))
        return np.concatenate([(x - seg.crush) / sx, (v - seg.velocity) / sv])

    # starts: force continuity at a few permanent sets, and the test's rebound energy
    r_test = np.clip(0.5 * m * kin.metrics.rebound_velocity ** 2 / stored, 1e-4, 0.999)
    starts = []
    for s0 in ((0.8,) if law.unloads == "front" else (0.5, 0.8, 0.95)):
        r_cont = np.clip(0.5 * F_m * (1 - s0) * C / stored, 1e-4, 0.999)
        for r0 in (r_test, r_cont):
            starts.append([np.log(s0 / (1 - s0)), np.log(r0 / (1 - r0))])
    best = min((least_squares(residuals, q0, bounds=([-12.0, -12.0], [12.0, 12.0]), xtol=1e-12,
                              ftol=1e-12, gtol=1e-12) for q0 in starts),
               key=lambda sol: sol.cost)
    k_u, x_p = unloading(best.x)
    model = TwoPhase(law, k_u=k_u, x_p=x_p)
    response = model.crash(v0, t=kin.time)
    contact = kin.time <= sep_test
    n_par = len(law.parameters) - 1 + 2
    stats = {s: _gof(getattr(kin, s)[contact], getattr(response, s)[contact], n_par)
             for s in _SIGNALS}
    # standard errors of the unloading law from the Jacobian of its own stage
    J = best.jac
    try:
        cov = np.linalg.inv(J.T @ J) * (2 * best.cost / max(J.shape[0] - 2, 1))
        dq = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        dq = np.full(2, np.nan)
    eps = 1e-6
    grad = [np.array(unloading(best.x + eps * e)) - np.array(unloading(best.x - eps * e))
            for e in np.eye(2)]
    se_unl = np.sqrt(sum((g / (2 * eps) * d) ** 2 for g, d in zip(grad, dq)))
    params = {**law.parameters, "k_u": k_u, "x_p": x_p}
    se = {**stage1.standard_errors, "k_u": float(se_unl[0]), "x_p": float(se_unl[1])}
    model_m, test_m = response.metrics, kin.metrics
    metrics = {}
    for key in _METRIC_KEYS:
        a, b = getattr(test_m, key), getattr(model_m, key)
        err = 100 * (b - a) / abs(a) if np.isfinite(a) and np.isfinite(b) and a != 0 else np.nan
        metrics[key] = {"test": float(a), "model": float(b), "error_percent": float(err)}
    notes = list(stage1.notes)
    notes.append(f"loading law fitted on 0–{tm_test:.4f} s (crush and velocity), unloading on "
                 f"{tm_test:.4f}–{sep_test:.4f} s; x_p = {x_p:.4g} m, returned energy "
                 f"{0.5 * k_u * (C - x_p) ** 2 / stored:.3f} of the energy stored at maximum crush")
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     statistics_by_signal=stats, window=(0.0, float(sep_test)), window_rule="two-phase",
                     objective={"crush": 1.0, "velocity": 1.0}, coefficients=stage1.coefficients,
                     hybrid1=stage1.hybrid1, hybrid2=stage1.hybrid2, constraints=stage1.constraints,
                     notes=tuple(notes), response=response, test=kin, metrics=metrics,
                     starts=stage1.starts + len(starts), iterations=stage1.iterations + best.nfev,
                     contact_statistics=stats["crush"])


def _initial_theta(problem, initial):
    row = []
    for name in problem.names:
        if name == problem.split_name:
            m1 = initial.get(problem.masses[0])
            if m1 is None:
                row.append(np.log(0.3 / 0.7))
            else:
                s = float(m1) / problem.mass
                row.append(np.log(s / (1 - s)))
            continue
        if name not in initial:
            raise ValueError(f"initial guess lacks {name!r}; give {', '.join(problem.names)}")
        value = float(initial[name])
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"initial {name} must be a finite positive number, got {initial[name]!r}")
        row.append(np.log(value))
    return row


def _result(cls, problem, theta, cost, normal, kin, seg, window, rule, weights, n_starts,
            iterations):
    """The FitResult at the optimum theta, with its cost and J J^T there."""
    params = {k: float(np.asarray(v).ravel()[0]) for k, v in problem.params(theta[None]).items()}
    params = {k: params[k] for k in cls.parameter_names()}
    model = cls(**params)
    n_res, p = problem.data.size, theta.size
    sigma2 = float(cost) / max(n_res - p, 1)
    try:
        cov = np.linalg.inv(normal) * sigma2
        se_theta = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se_theta = np.full(p, np.nan)
    se = {}
    for j, name in enumerate(problem.names):
        if name == problem.split_name:
            s = params[problem.masses[0]] / problem.mass
            se[problem.masses[0]] = se[problem.masses[1]] = problem.mass * s * (1 - s) * se_theta[j]
        else:
            se[name] = params[name] * se_theta[j]
    notes = []
    for j, name in enumerate(problem.names):
        if theta[j] <= _LOG_BOUNDS[0] + 1e-6 or theta[j] >= _LOG_BOUNDS[1] - 1e-6:
            notes.append(f"{name} ran to its search bound ({params.get(name, np.nan):.3g})")
    notes += model.fit_notes()

    response = model.crash(problem.v0, t=kin.time)
    inside = (kin.time >= seg.time[0]) & (kin.time <= seg.time[-1])
    stats = {s: _gof(getattr(seg, s), getattr(response, s)[inside], p) for s in _SIGNALS}
    # the model's events on its exact expansion, also when they fall after
    # the end of the test's record
    model_m = model_metrics(model, problem.v0)
    if not np.isfinite(model_m["separation_time"]):
        met = model.crash(problem.v0).metrics
        model_m = {key: getattr(met, key) for key in _METRIC_KEYS}
    test_m = kin.metrics
    metrics = {}
    for key in _METRIC_KEYS:
        a, b = getattr(test_m, key), model_m[key]
        err = 100 * (b - a) / abs(a) if np.isfinite(a) and np.isfinite(b) and a != 0 else np.nan
        metrics[key] = {"test": float(a), "model": float(b), "error_percent": float(err)}
    coefficients = model.coefficients
    equivalents = model.equivalents()
    h1, h2 = equivalents.get("hybrid1"), equivalents.get("hybrid2")
    constraints = model.constraints
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     contact_statistics=_contact_gof(kin, response, p),
                     statistics_by_signal=stats, window=tuple(window), window_rule=rule,
                     objective=dict(weights), coefficients=coefficients, hybrid1=h1, hybrid2=h2,
                     constraints=constraints, notes=tuple(notes), response=response, test=kin,
                     metrics=metrics, starts=n_starts, iterations=iterations)


def _contact_gof(kin, response, p):
    """Crush goodness of fit from impact to the test's separation (or the whole record)."""
    stop = kin.metrics.separation_time
    inside = kin.time <= (stop if np.isfinite(stop) else kin.time[-1])
    return _gof(kin.crush[inside], response.crush[inside], p)


def _gof(y, yhat, p):
    if np.ptp(y) == 0:
        return GoodnessOfFit(float(np.sum((y - yhat) ** 2)), np.nan, np.nan, np.nan, y.size, p)
    return goodness_of_fit(y, yhat, p)


# ---------------------------------------------------------------------------
# several models

@dataclass(frozen=True)
class Comparison:
    """Fits of several models to one test, ranked by crush RMSE from impact to separation."""

    results: tuple

    def __iter__(self):
        return iter(self.results)

    def __getitem__(self, name):
        for r in self.results:
            if r.model.name == name:
                return r
        raise KeyError(f"no fit of {name!r}; have {', '.join(r.model.name for r in self.results)}")

    @property
    def best(self):
        return self.results[0]

    def rows(self):
        """One dict per model: statistics and metric errors."""
        out = []
        for rank, r in enumerate(self.results, 1):
            row = {"rank": rank, "model": r.model.name, **r.statistics.as_dict(),
                   "contact_rmse": r.contact_statistics.rmse}
            row.update({f"{k}_error_percent": r.metrics[k]["error_percent"] for k in _METRIC_KEYS})
            out.append(row)
        return out

    def table(self):
        """The ranking as text."""
        head = (f"{'rank':>4}  {'model':<19}{'contact RMSE [mm]':>18}{'R²':>10}{'C err':>8}"
                f"{'t_m err':>9}{'v′ err':>8}{'peak err':>9}")
        lines = [head]
        for row in self.rows():
            errs = [row[f"{k}_error_percent"] for k in ("max_crush", "time_of_max_crush",
                                                        "rebound_velocity", "peak_deceleration")]
            lines.append(f"{row['rank']:>4}  {row['model']:<19}{row['contact_rmse'] * 1e3:18.2f}"
                         f"{row['rsquare']:10.5f}" + "".join(
                             f"{e:7.1f}%" if np.isfinite(e) else f"{'—':>8}" for e in errs))
        return "\n".join(lines)


DEFAULT_MODELS = ("spring-mass", "kelvin", "maxwell", "hybrid1", "hybrid2", "two-mass",
                  "kelvin+unloading", "hybrid1+unloading", "hybrid2+unloading")


def compare(data, models=DEFAULT_MODELS, **options):
    """Fit several models to one test and rank them by crush RMSE over the contact phase.

    Every model is ranked on the same span, impact to the test's separation,
    so single-phase fits (over the window asked for) and two-phase fits
    compare fairly.

    Parameters
    ----------
    data : Pulse or Kinematics
    models : sequence of str or model classes
    **options
        Passed to `fit` (window, objective, weights, mass, v0).

    Returns
    -------
    Comparison
    """
    results = []
    for m in models:
        two_phase = isinstance(m, str) and m.strip().lower().endswith("+unloading")
        opts = {k: v for k, v in options.items() if k in ("mass", "v0")} if two_phase else options
        results.append(fit(m, data, **opts))
    return Comparison(tuple(sorted(results, key=lambda r: r.contact_statistics.rmse)))
