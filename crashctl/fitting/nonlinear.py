"""Fit a nonlinear law (`crashctl.models.nonlinear`) to a measured crash pulse.

The same problem as a linear fit — the test from impact on, a window, the
weights of crush, velocity and acceleration, the test's mass — solved by
Levenberg–Marquardt (MINPACK, `scipy.optimize.least_squares`) over search
variables that make every point realizable: the log of each positive
parameter, an exponent log-uniform between bounds through a logistic, a
knot through a logistic between the knot before it (or 0) and the test's
maximum crush (so d1 < d2 by construction, and no stage lies where the
crush never goes). The starting points come from the test's own loading
curve, F = −m a against the crush up to its maximum: stage stiffnesses and
damping fitted to it by linear least squares for a grid of knots, a power
law fitted in log–log, the Kelvin stiffness and damping of
`crashctl.fitting.starts`. As for a linear fit, the starts are ranked and
refined on a thinned record and the leader polished on every sample. A
staged law is evaluated by its exact compiled kernel, an integrated law by
DOP853 at a relative tolerance of 1e-9. `Tabulated` has nothing to search:
its fit is the test's own loading curve.
"""

import math

import numpy as np

from ..errors import FitError, ModelError
from ..metrics import COMPARED
from .. import modal
from ..filters import _memory, cfc_filter_from_rest
from .problem import _SIGNALS, as_kinematics, filter_class, fit_window, objective_weights
from .result import (FitResult, _contact_gof, _gof, _metric_errors, determination_notes,
                     filtered_acceleration)
from .starts import _kelvin_guess

__all__ = ["fit_nonlinear"]

#: bounds of a log-space search variable (as the linear fit's)
_LOG = (np.log(1e-6), np.log(1e13))
#: bound of a knot's logistic variable: its share stays within 1e-11 of 0 and of 1
_KNOT = 25.0


class _Search:
    """Search variables theta <-> the free parameters of a nonlinear law.

    A knot lies between the knot before it (or 0) and the test's maximum
    crush `crush`, as a logistic of its share of that interval: beyond the
    crush a stage is never reached, its stiffness has no effect on the fit,
    and Levenberg–Marquardt wanders along that flat valley until it runs
    out of evaluations.
    """

    def __init__(self, cls, mass, crush):
        self.cls = cls
        self.mass = mass
        self.crush = float(crush)
        self.spec = cls._search()
        self.names = [name for name, _ in self.spec]
        self._mass_name = cls.parameters_with_role("mass")[0]
        self._order = cls.parameter_names()

    def params(self, theta):
        # scalar math: a fit calls this once per residual evaluation
        p = {}
        for (name, kind), q in zip(self.spec, theta):
            q = float(q)
            if kind == "log":
                p[name] = math.exp(min(max(q, _LOG[0]), _LOG[1]))
            elif kind[0] == "range":
                lo, hi = kind[1], kind[2]
                p[name] = lo * (hi / lo) ** _logistic(q)
            elif kind[0] == "knot":
                # clipped, so that a knot stays strictly inside its interval
                lo = 0.0 if kind[1] is None else p[kind[1]]
                p[name] = lo + (self.crush - lo) * _logistic(min(max(q, -_KNOT), _KNOT))
            else:
                p[name] = p[kind[1]] + math.exp(min(max(q, _LOG[0]), _LOG[1]))
        p[self._mass_name] = self.mass
        return {k: p[k] for k in self._order}

    def theta(self, params):
        out = []
        for name, kind in self.spec:
            value = float(params[name])
            if not np.isfinite(value) or value <= 0:
                raise FitError(f"initial {name} must be a finite positive number, got "
                               f"{params[name]!r}")
            if kind == "log":
                out.append(np.log(value))
            elif kind[0] == "range":
                lo, hi = kind[1], kind[2]
                s = np.clip(np.log(value / lo) / np.log(hi / lo), 1e-6, 1 - 1e-6)
                out.append(np.log(s / (1 - s)))
            elif kind[0] == "knot":
                lo = 0.0 if kind[1] is None else float(params[kind[1]])
                if not lo < value < self.crush:
                    below = "0 m" if kind[1] is None else f"{kind[1]} = {lo:.6g} m"
                    raise FitError(f"initial {name} = {value!r} m must lie between {below} and "
                                   f"the test's maximum crush {self.crush:.6g} m: a stage the "
                                   "crush never reaches cannot be fitted")
                s = min(max((value - lo) / (self.crush - lo), 1e-9), 1 - 1e-9)
                out.append(np.log(s / (1 - s)))
            else:
                step = value - float(params[kind[1]])
                if step <= 0:
                    raise FitError(f"initial {name} = {value!r} must exceed {kind[1]} = "
                                   f"{params[kind[1]]!r}")
                out.append(np.log(step))
        return np.array(out)


def _logistic(q):
    if q >= 0:
        return 1.0 / (1.0 + math.exp(-q))
    e = math.exp(q)
    return e / (1.0 + e)


def fit_nonlinear(cls, data, *, window="end", objective="crush", weights=None, initial=None,
                  mass=None, v0=None, prepare=True):
    """Fit a nonlinear law to a test (the body of `crashctl.fit` for one).

    Parameters
    ----------
    cls : NonlinearModel subclass
        The law, e.g. `crashctl.models.nonlinear.ThreeStage`.
    data : Pulse or Kinematics
    window, objective, weights, initial, mass, v0, prepare
        As for `crashctl.fit`.

    Returns
    -------
    FitResult
        Its ``coefficients`` are None and ``equivalents``, ``constraints`` empty.

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> from crashctl.models.nonlinear import TwoStage
    >>> truth = TwoStage(k1=2e5, k2=1.2e6, d1=0.3, c=1e4, m=1500.0)
    >>> result = fit_nonlinear(TwoStage, truth.crash(15.0, t=np.arange(0.0, 0.15, 1e-4)))
    >>> {k: round(v, 3) for k, v in result.parameters.items() if k != "m"}
    {'k1': 200000.0, 'k2': 1200000.0, 'd1': 0.3, 'c': 10000.0}
    """
    kin = as_kinematics(data, v0=v0, mass=mass, prepare=prepare)
    v0 = kin.v0 if v0 is None else float(v0)
    mass = kin.mass if mass is None else float(mass)
    if mass is None:
        raise FitError("the test has no mass; give mass= (kg)")
    weights = objective_weights(objective, weights)
    (start, stop), rule = fit_window(kin, window)
    seg = kin.window(start, stop)
    search = _Search(cls, mass, kin.metrics.max_crush)
    P = len(search.names)
    if seg.time.size < P + 2:
        raise FitError(f"the window {start:.4f}–{stop:.4f} s holds {seg.time.size} samples; "
                       f"{cls.__name__} needs at least {P + 2}")
    signals = [s for s in _SIGNALS if weights.get(s, 0) > 0]
    # a slice when it can be, a view rather than a copy of every trial's signals
    rows = [_SIGNALS.index(s) for s in signals]
    rows = slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) else rows
    target = np.stack([np.asarray(getattr(seg, s), dtype=float) for s in signals])
    if set(signals) == {"crush"}:
        scale = np.ones(1)
    else:
        scale = np.array([weights[s] / max(np.sqrt(np.mean(getattr(seg, s) ** 2)), 1e-300)
                          for s in signals])
    t = np.ascontiguousarray(seg.time)
    dt = modal._uniform_step(t) or 0.0
    # the test's acceleration is filtered: the model's is compared after the same filter,
    # computed from impact to past the window (the filter looks both ways), on every sample
    test_cfc = filter_class(data, prepare=prepare)
    cfc = test_cfc if weights.get("acceleration", 0) > 0 else None
    grid = inside = None
    if cfc is not None:
        if not dt:
            raise FitError(f"the model's acceleration is filtered like the test's (CFC {cfc:g}), "
                           "which needs uniformly sampled data; the test's samples are not "
                           "evenly spaced")
        before = int(round(float(t[0]) / dt))
        after = min(_memory(dt, cfc), int(round((float(kin.time[-1]) - float(t[-1])) / dt)))
        grid = np.ascontiguousarray(np.maximum(float(t[0]) + dt * np.arange(-before, t.size + after),
                                               0.0))
        inside = slice(before, before + t.size)
    accel = signals.index("acceleration") if cfc is not None else None

    def residuals(stride=1):
        """The weighted residuals on every `stride`-th sample, as a function of theta."""
        ts = np.ascontiguousarray(t[::stride])
        goal = target[:, ::stride]
        bad = np.full(goal.size, 1e3)
        # a thinned uniform grid is uniform too, with a longer step
        step = dt * stride
        # the starts are ranked and refined unfiltered on the thinned record, as a linear fit's
        filtered = cfc is not None and stride == 1

        weight = scale[:, None]

        def f(theta):
            try:
                if filtered:
                    y = np.array(cls._signals_of(search.params(theta), v0, grid, dt)[rows])
                    y[accel] = cfc_filter_from_rest(y[accel], dt, cfc)
                    y = y[:, inside]
                else:
                    y = cls._signals_of(search.params(theta), v0, ts, step)[rows]
            except (ModelError, ValueError, ArithmeticError):
                return bad
            r = ((y - goal) * weight).ravel()
            return r if math.isfinite(r @ r) else bad

        return f

    if P == 0:
        model = cls.from_test(kin, mass=mass)
        theta, jac, nfev, n_starts = np.zeros(0), np.zeros((target.size, 0)), 0, 0
    else:
        theta, jac, nfev, n_starts = _solve(cls, search, kin, v0, mass, residuals, t.size,
                                            initial)
        model = cls(**search.params(theta))
    return _nonlinear_result(model, search, theta, jac, residuals()(theta) if P else None, kin,
                             seg, (start, stop), rule, weights, v0, n_starts, nfev, test_cfc)


#: samples of the thinned record that the starts are ranked and first refined on
_THIN = 300
#: starts refined, their iterations, and the leader's on the thinned record and on
#: every sample (per search variable, and one more)
_TOP, _FEW, _LEAD, _POLISH = 3, 2, 8, 4


def _solve(cls, search, kin, v0, mass, residuals, n_samples, initial):
    """The optimum from the best starting points: theta, Jacobian, evaluations, starts.

    As for a linear fit: the starts ranked and refined on a thinned record
    (some 300 samples), then the leader polished on every sample. A crash
    pulse is smooth on the scale of the thinning, so the thinned optimum
    lies close to the full one and the polish takes a few iterations of
    the full cost instead of hundreds.
    """
    met = kin.metrics
    t_m = met.time_of_max_crush
    if not np.isfinite(t_m):
        raise FitError(f"fitting {cls.__name__} needs a test that stops in its record: its "
                       "starting points come from the loading curve up to the maximum crush")
    load = kin.time <= t_m
    x = np.asarray(kin.crush[load], dtype=float)
    F = -mass * np.asarray(kin.acceleration[load], dtype=float)
    v = np.asarray(kin.velocity[load], dtype=float)
    k0 = _kelvin_guess(v0, met.max_crush, t_m, mass)[0]
    c0 = 2.0 * np.sqrt(k0 * mass)
    starts = [search.theta(s) for s in cls._starts(x, F, v, v0, mass, k0, c0)]
    if initial is not None:
        missing = [n for n in search.names if n not in initial]
        if missing:
            raise FitError(f"initial guess lacks {', '.join(missing)}; give "
                           f"{', '.join(search.names)}")
        starts.insert(0, search.theta(initial))
    P = len(search.names)
    full = residuals()
    stride = max(1, n_samples // _THIN)
    thin = residuals(stride) if stride > 1 else full
    costs = [float(np.sum(thin(q) ** 2)) for q in starts]
    # a few iterations from the best starts, the leader on to convergence on the
    # thinned record (capped: a stage the data does not need lets its stiffness
    # run toward a bound, one small gain of cost per iteration), then polished
    nfev = len(starts)
    trials = []
    for i in np.argsort(costs)[:_TOP]:
        sol = _lm(thin, starts[i], 1e-6, _FEW * (P + 1))
        nfev += sol.nfev
        trials.append(sol)
    best = min(trials, key=lambda sol: sol.cost)
    best = _lm(thin, best.x, 1e-8, _LEAD * (P + 1))
    nfev += best.nfev
    if stride > 1:
        best = _lm(full, best.x, 1e-10, _POLISH * (P + 1))
        nfev += best.nfev
    if not np.isfinite(best.cost):
        raise FitError(f"fitting {cls.__name__} failed: no finite cost from {len(starts)} "
                       "starting points")
    return best.x, best.jac, nfev, len(starts)


def _lm(f, theta, tol, max_nfev):
    """MINPACK Levenberg–Marquardt on the residuals f from theta.

    The Jacobian by forward differences, reusing the residuals MINPACK has
    just evaluated at the same point: a trial law costs some 10 µs on a
    thinned record, and `scipy.optimize.approx_derivative` would cost more
    than the evaluations it makes.
    """
    from scipy.optimize import least_squares

    last = [None, None]

    def fun(q):
        r = f(q)
        last[0], last[1] = q.copy(), r
        return r

    def jac(q):
        r0 = last[1] if last[0] is not None and np.array_equal(last[0], q) else f(q)
        J = np.empty((r0.size, q.size))
        for j in range(q.size):
            h = _STEP * max(1.0, abs(q[j]))
            e = q.copy()
            e[j] += h
            J[:, j] = (f(e) - r0) / (e[j] - q[j])
        return J

    return least_squares(fun, theta, jac=jac, method="lm", x_scale="jac", xtol=tol, ftol=tol,
                         gtol=tol, max_nfev=max_nfev)


#: relative step of the forward differences (the square root of the double epsilon)
_STEP = float(np.sqrt(np.finfo(float).eps))


def _nonlinear_result(model, search, theta, jac, r, kin, seg, window, rule, weights, v0,
                      n_starts, nfev, cfc=None):
    """The FitResult of a nonlinear law at its optimum (standard errors by the delta method)."""
    P = theta.size
    params = dict(model.parameters)
    se = {k: None for k in params}
    if P:
        sigma2 = float(r @ r) / max(r.size - P, 1)
        try:
            cov = np.linalg.inv(jac.T @ jac) * sigma2
            se_theta = np.sqrt(np.clip(np.diag(cov), 0, None))
        except np.linalg.LinAlgError:
            se_theta = np.full(P, np.nan)
        # d params / d theta by central differences of the (smooth) map
        h = 1e-6
        grads = []
        for j in range(P):
            e = np.zeros(P)
            e[j] = h
            hi, lo = search.params(theta + e), search.params(theta - e)
            grads.append({k: (hi[k] - lo[k]) / (2 * h) for k in search.names})
        for k in search.names:
            var = sum((grads[j][k] * se_theta[j]) ** 2 for j in range(P))
            se[k] = float(np.sqrt(var))
    notes = [f"{name} ran to its search bound ({params[name]:.3g})"
             for (name, kind), q in zip(search.spec, theta)
             if kind == "log" and (q <= _LOG[0] + 1e-6 or q >= _LOG[1] - 1e-6)]
    notes += model.fit_notes()
    at_bound = {n.split(" ran to")[0] for n in notes}
    notes += determination_notes(search.names, params, se, skip=at_bound)
    response = model.crash(v0, t=kin.time)
    inside = (kin.time >= seg.time[0]) & (kin.time <= seg.time[-1])
    # the model's acceleration after the test's filter, as the fit compared it
    if cfc is not None and modal._uniform_step(kin.time) is None:
        cfc = None
    model_signals = {"crush": response.crush, "velocity": response.velocity,
                     "acceleration": filtered_acceleration(response, cfc)}
    stats = {s: _gof(getattr(seg, s), model_signals[s][inside], P) for s in _SIGNALS}
    ev = model.events(v0)
    model_m = {k: ev[k] for k in COMPARED}
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     contact_statistics=_contact_gof(kin, response, P),
                     statistics_by_signal=stats, window=tuple(window), window_rule=rule,
                     objective=dict(weights), coefficients=None, equivalents={}, constraints={},
                     notes=tuple(notes), response=response, test=kin,
                     metrics=_metric_errors(kin.metrics, model_m), starts=n_starts,
                     iterations=nfev)
