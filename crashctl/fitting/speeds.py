"""Models across impact speeds: one model fitted jointly to tests at several speeds.

A linear model's crash scales with the impact speed — its crush is
``v0 x1(t)``, so the maximum crush grows in proportion to v0 while t_m and
the restitution stay put. A measured car need not follow that (the two
Camry tests of `crashctl.datasets.camry` crush less than in proportion to
their speeds and rebound more slowly from the faster one). `fit_speeds` fits one model to the tests of one vehicle at several
speeds at once, each parameter following a law of the impact speed:

==============  ==============================================  ==========
law             p(v0)                                           unknowns
==============  ==============================================  ==========
``constant``    p_ref                                           1
``linear``      p_ref (1 + a (v0/v_ref − 1))                    2
``power``       p_ref (v0/v_ref)^n                              2
==============  ==============================================  ==========

The search is in log space, as for single fits, so every parameter is
positive at every speed of the fitted range: a constant or power law is
``log p = log p_ref + n log(v0/v_ref)``, linear in its unknowns, and a
linear law is searched through the logarithms of its values at the slowest
and the fastest test, so that it stays positive between them. The joint
residual is the concatenation of each test's residual — the objective and
window of `crashctl.fit`, the masses each test's own — and its Gauss–Newton
matrix is that of each test's compiled normal equations chained through the
law, ``J_law = J_theta · d theta / d law``, so a joint iteration costs one
compiled pass per test. The iterations start from the single-test fits,
whose parameters give the laws' starting points.
"""

import copy
import itertools
from dataclasses import dataclass, field, replace
from statistics import NormalDist

import numpy as np

from ..errors import FitError, ModelError
from ..metrics import COMPARED, SWEPT, metric
from ..models import TwoPhase
from ..models.registry import resolve
from ..sweep import model_metrics
from ..units import to_kmh
from .optimiser import _levenberg_marquardt
from .problem import _LOG_BOUNDS, _Problem, as_kinematics, fit_window, objective_weights
from .result import GoodnessOfFit, goodness_of_fit, _result
from .starts import _candidates, _pick_starts

__all__ = ["fit_speeds", "SpeedFit", "TwoPhaseSpeedFit", "LawFit", "SpeedPrediction", "CrossValidation", "LAWS",
           "CRITERIA", "MASS_TOLERANCE"]

#: the laws a parameter may follow across impact speeds
LAWS = ("constant", "linear", "power")
#: the information criteria that choose the laws when ``laws="auto"``
CRITERIA = ("bic", "aic")
#: the largest relative spread of the tests' masses, (max − min) / mean, taken as one vehicle
MASS_TOLERANCE = 0.05
#: two tests whose speeds differ by less than this fraction are the same speed
_SAME_SPEED = 0.01
#: the search range of a power law's exponent
_EXPONENT_BOUNDS = (-10.0, 10.0)
#: the candidate laws of ``laws="auto"``, in the order a tie is settled
_AUTO_LAWS = ("constant", "power", "linear")
#: a residual this small relative to the data is an exact fit's rounding
_EXACT = 1e-10
#: criteria this close are a tie (the rounding of the costs)
_TIE = 1e-6
#: the step of the central differences of the metrics in the law's unknowns
_METRIC_STEP = 1e-5
_ONE_TEST_NOTE = ("one test: the model is speed-independent, so at another impact speed it "
                  "scales linearly (crush and peak deceleration in proportion to v0, t_m and "
                  "restitution unchanged)")


# ---------------------------------------------------------------------------
# the laws: the unknowns of each parameter and the log-parameters they give

class _Layout:
    """Where each parameter's law sits in the vector of unknowns, and what it gives.

    The unknowns of a parameter are: ``constant`` log p_ref; ``power``
    log p_ref and n; ``linear`` log p(v_lo) and log p(v_hi), p interpolated
    linearly in v0 between the slowest test (v_lo) and the fastest (v_hi).
    """

    def __init__(self, names, roles, laws, v_ref, v_lo, v_hi, split_bounds):
        self.names = tuple(names)
        self.laws = tuple(laws[n] for n in names)
        self.v_ref, self.v_lo, self.v_hi = float(v_ref), float(v_lo), float(v_hi)
        self.blocks, lower, upper = [], [], []
        for name, law in zip(self.names, self.laws):
            start = len(lower)
            base = split_bounds if roles[name] == "split" else _LOG_BOUNDS
            if law == "constant":
                lower.append(base[0])
                upper.append(base[1])
            elif law == "power":
                lower += [base[0], _EXPONENT_BOUNDS[0]]
                upper += [base[1], _EXPONENT_BOUNDS[1]]
            else:
                lower += [base[0]] * 2
                upper += [base[1]] * 2
            self.blocks.append(slice(start, len(lower)))
        self.lower, self.upper = np.array(lower), np.array(upper)
        self.size = len(lower)

    def theta(self, phi, speeds):
        """Log-parameters (S, V, P) at `speeds` (V,) and their derivatives (S, V, P, Q)."""
        phi = np.atleast_2d(phi)
        v = np.asarray(speeds, float)
        S, V, P = phi.shape[0], v.size, len(self.names)
        theta = np.empty((S, V, P))
        D = np.zeros((S, V, P, self.size))
        for j, (law, block) in enumerate(zip(self.laws, self.blocks)):
            q = block.start
            if law == "constant":
                theta[:, :, j] = phi[:, q, None]
                D[:, :, j, q] = 1.0
            elif law == "power":
                x = np.log(v / self.v_ref)
                theta[:, :, j] = phi[:, q, None] + phi[:, q + 1, None] * x
                D[:, :, j, q] = 1.0
                D[:, :, j, q + 1] = x
            else:
                w = (v - self.v_lo) / (self.v_hi - self.v_lo)
                b_lo, b_hi = phi[:, q, None], phi[:, q + 1, None]
                # about the larger end value, so that neither exponential overflows
                top = np.maximum(b_lo, b_hi)
                lo, hi = np.exp(b_lo - top) * (1 - w), np.exp(b_hi - top) * w
                total = lo + hi
                with np.errstate(divide="ignore", invalid="ignore"):
                    theta[:, :, j] = np.where(total > 0, top + np.log(np.abs(total)), np.nan)
                    D[:, :, j, q] = lo / total
                    D[:, :, j, q + 1] = hi / total
        return theta, D

    def starts(self, thetas, speeds):
        """Starting unknowns from single-test log-parameters `thetas` (V, P).

        First the laws through the single fits (least squares in the law's
        own terms); then, for each test, its single fit held at every speed.
        """
        v = np.asarray(speeds, float)
        rows = [np.empty(self.size) for _ in range(1 + len(v))]
        for j, (law, block) in enumerate(zip(self.laws, self.blocks)):
            q, col = block.start, thetas[:, j]
            if law == "constant":
                rows[0][q] = col.mean()
            elif law == "power":
                slope, icpt = np.polyfit(np.log(v / self.v_ref), col, 1)
                rows[0][q:q + 2] = icpt, np.clip(slope, *_EXPONENT_BOUNDS)
            else:
                p = np.exp(col)
                slope, icpt = np.polyfit(v, p, 1)
                floor = 1e-3 * p.min()
                ends = np.maximum(icpt + slope * np.array([self.v_lo, self.v_hi]), floor)
                rows[0][q:q + 2] = np.log(ends)
            for i in range(len(v)):
                rows[1 + i][q:q + block.stop - block.start] = (
                    [col[i]] if law == "constant" else [col[i], 0.0] if law == "power"
                    else [col[i], col[i]])
        return np.clip(np.array(rows), self.lower, self.upper)

    def law_values(self, j, block):
        """(reference value, exponent) of parameter j as a function of its unknowns."""
        law = self.laws[j]
        if law == "constant":
            return block[0], None
        if law == "power":
            return block[0], block[1]
        p_lo, p_hi = np.exp(block[0]), np.exp(block[1])
        w = (self.v_ref - self.v_lo) / (self.v_hi - self.v_lo)
        ref = p_lo * (1 - w) + p_hi * w
        slope = (p_hi - p_lo) / (self.v_hi - self.v_lo) * self.v_ref / ref
        return np.log(ref) if ref > 0 else np.nan, slope


class _SpeedProblem:
    """The joint least-squares problem of several tests in the unknowns of the laws.

    Offers what `_levenberg_marquardt` asks of a problem: the bounds of the
    unknowns and their normal equations, summed over the tests from each
    test's compiled pass (`_Problem.normal`) chained through the law.
    """

    def __init__(self, problems, speeds, layout):
        self.problems = problems
        self.speeds = np.asarray(speeds, float)
        self.layout = layout
        self.lower, self.upper = layout.lower, layout.upper
        self.n_residuals = sum(p.data.size for p in problems)

    def normal(self, phi, jacobian=True, stride=1):
        """J^T J (S, Q, Q), J^T r (S, Q) and the cost r.r (S,) of the joint residual."""
        phi = np.atleast_2d(phi)
        S, Q = phi.shape
        theta, D = self.layout.theta(phi, self.speeds)
        A, g, cost = np.zeros((S, Q, Q)), np.zeros((S, Q)), np.zeros(S)
        ok = np.isfinite(theta).all(axis=(1, 2))
        cost[~ok] = np.inf
        if not ok.any():
            return A, g, cost
        for i, problem in enumerate(self.problems):
            Ai, gi, ci = problem.normal(np.ascontiguousarray(theta[ok, i]), jacobian, stride)
            Di = D[ok, i]
            cost[ok] += ci
            if jacobian:
                with np.errstate(invalid="ignore", over="ignore"):
                    A[ok] += np.einsum("spa,spq,sqb->sab", Di, Ai, Di)
                    g[ok] += np.einsum("spa,sp->sa", Di, gi)
        return A, g, np.where(np.isfinite(cost), cost, np.inf)


def _solve(joint, starts):
    """The joint optimum from several starts: unknowns, cost, J^T J there, iterations."""
    shortest = min(p.t.size for p in joint.problems)
    # a few iterations from every start on a thinned record, then the best
    # two polished to convergence on every sample
    phi, cost, it1, _ = _levenberg_marquardt(joint, starts, max_iter=4,
                                             stride=max(1, shortest // 300))
    cost = np.where(np.isfinite(cost), cost, np.inf)
    order = np.argsort(cost)
    lead = [order[0]] + [i for i in order[1:2] if np.isfinite(cost[i])
                         and np.abs(phi[i] - phi[order[0]]).max() > 1e-3]
    phi, cost, it2, A = _levenberg_marquardt(joint, phi[lead], max_iter=3000)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    best = int(np.argmin(cost))
    if not np.isfinite(cost[best]):
        raise RuntimeError("the joint fit found no finite cost from its starting points")
    return phi[best], float(cost[best]), A[best], it1 + it2


# ---------------------------------------------------------------------------
# what a fit returns

@dataclass(frozen=True)
class LawFit:
    """One parameter's law across impact speeds, with standard errors.

    Attributes
    ----------
    law : {'constant', 'linear', 'power'}
    reference : float
        p_ref, the value at the reference speed `SpeedFit.v_ref` (SI units;
        for a mass split, the first mass's share).
    reference_se : float
        Its standard error (delta method from the log-space covariance).
    exponent : float or None
        n of a power law, a of a linear law, None for a constant.
    exponent_se : float or None
    unit : str
    """

    law: str
    reference: float
    reference_se: float
    exponent: float | None
    exponent_se: float | None
    unit: str

    def __str__(self):
        text = f"{self.reference:.6g} ± {self.reference_se:.3g} {self.unit}".rstrip()
        if self.law == "power":
            text += f" × (v0/v_ref)^({self.exponent:.4g} ± {self.exponent_se:.2g})"
        elif self.law == "linear":
            text += (f" × (1 + ({self.exponent:.4g} ± {self.exponent_se:.2g}) "
                     "(v0/v_ref − 1))")
        return text


def _share(q):
    return 1.0 / (1.0 + np.exp(-q))


@dataclass(frozen=True, eq=False)
class SpeedPrediction:
    """A speed model's crash at one impact speed, with intervals for its metrics.

    Attributes
    ----------
    v0, mass : float
        Impact speed [m/s] and mass [kg].
    model : CrashModel
        The model at that speed (`SpeedFit.model_at`).
    response : CrashResponse
        Its exact crash response.
    metrics : dict
        The `crashctl.metrics.SWEPT` metrics (max crush, its time,
        separation, rebound velocity, restitution, peak deceleration and its
        time; SI units, NaN where an event does not occur).
    standard_errors : dict
        Of each metric, from the covariance of the laws' unknowns by the
        delta method (first-order propagation through central differences).
    intervals : dict
        ``(lower, upper)`` of each metric at `level`, metric ± z·s.e.
        They hold the fit's parameter uncertainty only, not the scatter of
        repeated tests, and measured residuals are correlated in time, so on
        a real test they are narrower than a test-to-test spread.
    level : float
    extrapolated : bool
        Whether `v0` lies outside the fitted range of speeds.
    """

    v0: float
    mass: float
    model: object
    response: object = field(repr=False)
    metrics: dict = field(repr=False)
    standard_errors: dict = field(repr=False)
    intervals: dict = field(repr=False)
    level: float = 0.95
    extrapolated: bool = False

    def report(self):
        """The metrics and their intervals as text.

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> from crashctl.fitting.speeds import fit_speeds
        >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
        >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
        >>> print(fit_speeds("kelvin", tests).predict(12.0).report().splitlines()[0])
        Kelvin(k=400000, c=20000, m=1500) at 43.2 km/h, 1500 kg
        """
        lines = [f"{self.model!r} at {to_kmh(self.v0):.1f} km/h, {self.mass:.0f} kg"
                 + (" (extrapolated beyond the fitted speeds)" if self.extrapolated else "")]
        pct = f"{100 * self.level:g} %"
        lines.append(f"{'metric':<34}{'value':>12}{pct + ' interval':>26}  unit")
        for key in SWEPT:
            m = metric(key)
            lo, hi = self.intervals[key]
            lines.append(f"{m.label:<34}{m.display(self.metrics[key]):12.4g}"
                         f"{m.display(lo):13.4g}{m.display(hi):13.4g}  {m.display_unit}")
        return "\n".join(lines)

    def to_pandas(self):
        """The metrics, standard errors and intervals as a `pandas.DataFrame` (SI units).

        Returns
        -------
        pandas.DataFrame
            Indexed by metric key.
        """
        from ..kinematics import require_pandas

        pandas = require_pandas("to_pandas")
        return pandas.DataFrame(
            {"label": [metric(k).label for k in SWEPT], "unit": [metric(k).unit for k in SWEPT],
             "value": [self.metrics[k] for k in SWEPT],
             "standard error": [self.standard_errors[k] for k in SWEPT],
             "lower": [self.intervals[k][0] for k in SWEPT],
             "upper": [self.intervals[k][1] for k in SWEPT]},
            index=pandas.Index(list(SWEPT), name="metric"))


@dataclass(frozen=True, eq=False)
class CrossValidation:
    """Leave-one-out predictions of a speed model against the left-out tests.

    Each test is left out in turn; the model is fitted to the others (the
    same laws where they identify them, see `SpeedFit.cross_validate`) and
    its metrics at the left-out test's speed and mass are compared with the
    test's. Beside it, the speed-independent baseline: the single-test fit
    of the remaining test nearest in speed, simulated at the left-out speed.

    Attributes
    ----------
    rows : tuple of dict
        One per left-out test and compared metric: ``test``, ``v0``,
        ``mass``, ``laws`` (of the fold's fit), ``metric``, ``measured``,
        ``predicted``, ``error_percent``, ``baseline``,
        ``baseline_error_percent``, ``baseline_from``.
    fits : tuple of SpeedFit
        The fit of each fold.
    """

    rows: tuple
    fits: tuple = field(repr=False)

    def table(self):
        """The predictions as a text table (display units, errors in % of the test).

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> from crashctl.fitting.speeds import fit_speeds
        >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
        >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
        >>> print(fit_speeds("kelvin", tests).cross_validate().table().splitlines()[0])
        left out      metric                  measured   predicted   error    baseline   error
        """
        lines = [f"{'left out':<14}{'metric':<22}{'measured':>10}{'predicted':>12}{'error':>8}"
                 f"{'baseline':>12}{'error':>8}"]
        for row in self.rows:
            m = metric(row["metric"])
            label = row["metric"].replace("_", " ") + (f" [{m.display_unit}]" if m.display_unit
                                                     else "")
            lines.append(f"{row['test']:<14}{label:<22}{m.display(row['measured']):10.4g}"
                         f"{m.display(row['predicted']):12.4g}{_pct(row['error_percent']):>8}"
                         f"{m.display(row['baseline']):12.4g}"
                         f"{_pct(row['baseline_error_percent']):>8}")
        return "\n".join(lines)

    def to_pandas(self):
        """The rows as a `pandas.DataFrame` (SI units), indexed by left-out test and metric.

        Returns
        -------
        pandas.DataFrame
        """
        from ..kinematics import require_pandas

        pandas = require_pandas("to_pandas")
        frame = pandas.DataFrame(list(self.rows))
        return frame.set_index(["test", "metric"])


def _pct(value):
    return f"{value:+.1f}%" if np.isfinite(value) else "—"


@dataclass(frozen=True, eq=False)
class SpeedFit:
    """One model fitted jointly to tests at several impact speeds (see `fit_speeds`).

    Attributes
    ----------
    model_class : type
        The model's class.
    laws : dict
        The law of each free parameter (``constant``, ``linear``, ``power``).
    parameters : dict
        `LawFit` of each free parameter: p_ref and the exponent, with
        standard errors from the joint fit.
    v_ref : float
        Reference speed [m/s] of the laws.
    speeds, masses : tuple of float
        Each test's impact speed [m/s] and mass [kg], slowest first.
    labels : tuple of str
        The tests' names, in the same order.
    tests : tuple of FitResult
        The fitted model at each test's speed and mass, against that test:
        statistics, metrics, response; its standard errors are the joint
        fit's, propagated to that speed.
    statistics : GoodnessOfFit
        Of the joint residual (for the crush objective: crush in metres,
        MATLAB's definitions), p the number of the laws' unknowns.
    covariance : ndarray
        Of the laws' unknowns (log-space), σ² (J^T J)⁻¹.
    criterion : str
        The information criterion of the evidence (``bic`` or ``aic``).
    evidence : tuple of dict
        With ``laws="auto"``, every set of laws tried: ``laws``, ``k``
        (unknowns), ``sse``, ``aic``, ``bic``, ``delta`` (of the criterion
        from the best) and ``weight`` (Akaike or Schwarz weight), best first;
        empty for given laws.
    notes : tuple of str
    """

    model_class: type
    laws: dict
    parameters: dict
    v_ref: float
    speeds: tuple
    masses: tuple
    labels: tuple
    tests: tuple = field(repr=False)
    statistics: object = field(repr=False)
    covariance: np.ndarray = field(repr=False)
    criterion: str = "bic"
    evidence: tuple = field(default=(), repr=False)
    notes: tuple = ()
    _phi: np.ndarray = field(default=None, repr=False)
    _layout: object = field(default=None, repr=False)
    _series: object = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def name(self):
        return self.model_class.name

    def __repr__(self):
        lo, hi = self.speed_range
        span = f"{to_kmh(lo):.4g}" + (f"–{to_kmh(hi):.4g}" if hi > lo else "")
        n = len(self.speeds)
        return (f"SpeedFit({self.name} over {n} test{'s' if n != 1 else ''} at {span} km/h: "
                f"{_laws_text(self.laws)}; joint RMSE {self.statistics.rmse:.4g})")

    @property
    def speed_range(self):
        """(slowest, fastest) fitted impact speed [m/s]."""
        return self.speeds[0], self.speeds[-1]

    def _model(self, phi, v0, mass):
        theta = self._layout.theta(phi, [v0])[0][0, 0]
        if not np.isfinite(theta).all():
            bad = [n for n, q in zip(self._layout.names, theta) if not np.isfinite(q)]
            raise ModelError(f"the linear law of {', '.join(bad)} is not positive at "
                             f"{to_kmh(v0):.1f} km/h, outside the fitted speeds "
                             f"{to_kmh(self.speeds[0]):.1f}–{to_kmh(self.speeds[-1]):.1f} km/h")
        problem = copy.copy(self._series.problems[0])
        problem.mass = mass
        return self.model_class(**problem.physical(theta))

    def _speed_and_mass(self, v0, mass):
        v0 = float(v0)
        if not np.isfinite(v0) or v0 <= 0:
            raise ModelError(f"v0 must be a finite positive impact speed in m/s, got {v0!r}")
        mass = float(np.mean(self.masses)) if mass is None else float(mass)
        if not np.isfinite(mass) or mass <= 0:
            raise ModelError(f"mass must be a finite positive mass in kg, got {mass!r}")
        return v0, mass

    def model_at(self, v0, mass=None):
        """The crashctl model of the fitted laws at impact speed `v0`.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        mass : float, optional
            Mass [kg] (of a two-mass model: the total, split as fitted);
            default the mean of the tests' masses.

        Returns
        -------
        CrashModel

        Raises
        ------
        ModelError
            For a speed or mass that is not positive, or a linear law that
            is not positive at a speed outside the fitted range.

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> t = np.arange(0, 0.25, 1e-3)
        >>> tests = [cc.Kelvin(k=4e5 * (v / 12) ** -0.5, c=2e4, m=1500.0).crash(v, t=t)
        ...          for v in (9.0, 12.0, 15.0)]
        >>> fit = fit_speeds("kelvin", tests, laws={"k": "power"}, v_ref=12.0)
        >>> fit.model_at(12.0)
        Kelvin(k=400000, c=20000, m=1500)
        """
        v0, mass = self._speed_and_mass(v0, mass)
        return self._model(self._phi, v0, mass)

    def predict(self, v0, mass=None, *, t=None, level=0.95):
        """The crash at impact speed `v0`, its metrics and their intervals.

        The intervals propagate the covariance of the laws' unknowns to each
        metric by the delta method: the metric's gradient in the unknowns by
        central differences, its variance g Σ gᵀ, the interval value ±
        z·s.e. with z the normal quantile of `level`.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        mass : float, optional
            As for `model_at`.
        t : array_like, optional
            Times of the response [s]; default the model's own grid.
        level : float, optional
            Coverage of the intervals, between 0 and 1 (default 0.95).

        Returns
        -------
        SpeedPrediction

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
        >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
        >>> p = fit_speeds("kelvin", tests).predict(20.0)
        >>> round(p.metrics["max_crush"], 4) == round(truth.crash(20.0).max_crush, 4)
        True
        >>> p.extrapolated
        True
        """
        v0, mass = self._speed_and_mass(v0, mass)
        if not 0 < float(level) < 1:
            raise ModelError(f"level must lie strictly between 0 and 1, got {level!r}")
        model = self._model(self._phi, v0, mass)
        values = _metrics_of(model, v0)
        z = NormalDist().inv_cdf(0.5 + float(level) / 2)
        grads = np.empty((len(SWEPT), self._phi.size))
        for q in range(self._phi.size):
            step = np.zeros(self._phi.size)
            step[q] = _METRIC_STEP
            up = _metrics_of(self._model(self._phi + step, v0, mass), v0)
            down = _metrics_of(self._model(self._phi - step, v0, mass), v0)
            grads[:, q] = [(up[k] - down[k]) / (2 * _METRIC_STEP) for k in SWEPT]
        var = np.einsum("kq,qr,kr->k", grads, self.covariance, grads)
        se = dict(zip(SWEPT, np.sqrt(np.clip(var, 0, None)).tolist()))
        intervals = {k: (values[k] - z * se[k], values[k] + z * se[k]) for k in SWEPT}
        lo, hi = self.speed_range
        outside = not lo * (1 - 1e-9) <= v0 <= hi * (1 + 1e-9)
        return SpeedPrediction(v0=v0, mass=mass, model=model, response=model.crash(v0, t=t),
                               metrics=values, standard_errors=se, intervals=intervals,
                               level=float(level), extrapolated=outside)

    def cross_validate(self):
        """Leave each test out in turn and predict it from the others.

        The fold's laws: with ``laws="auto"`` chosen again from the
        remaining tests by the same criterion; with given laws, those laws
        where the remaining tests identify them, else chosen by the
        criterion between each given law and a constant. With two tests
        each fold keeps a single test, whose model is speed-independent:
        its prediction is then the baseline's (for a two-phase model the
        same loading law; its unloading law comes from the speed fit's own
        objective, crush and velocity scaled by their RMS, so its rebound
        can differ from the baseline's by a few percent).

        Returns
        -------
        CrossValidation

        Raises
        ------
        FitError
            With a single test.

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> t = np.arange(0, 0.25, 1e-3)
        >>> tests = [cc.Kelvin(k=4e5 * (v / 12) ** -0.5, c=2e4, m=1500.0).crash(v, t=t)
        ...          for v in (9.0, 12.0, 15.0)]
        >>> cv = fit_speeds("kelvin", tests, laws={"k": "power"}).cross_validate()
        >>> max(abs(r["error_percent"]) for r in cv.rows if r["metric"] == "max_crush") < 1e-4
        True
        """
        cached = self._cache.get("cross_validation")
        if cached is not None:
            return cached
        n = len(self.speeds)
        if n < 2:
            raise FitError("leave-one-out needs at least two tests; this fit has one")
        rows, fits = [], []
        for i in range(n):
            rest = [j for j in range(n) if j != i]
            if self.evidence:
                laws = "auto"
            else:
                varying = [k for k, law in self.laws.items() if law != "constant"]
                laws = (dict(self.laws) if len(varying) <= len(rest) - 1 else
                        {k: law if law == "constant" else (law, "constant")
                         for k, law in self.laws.items()})
            fold = self._fold(rest, laws)
            fits.append(fold)
            v0, mass = self.speeds[i], self.masses[i]
            predicted = _metrics_of_safe(lambda: fold.model_at(v0, mass), v0)
            near = min(rest, key=lambda j: abs(np.log(self.speeds[j] / v0)))
            baseline = _metrics_of_safe(lambda: self._baseline(near, v0, mass), v0)
            measured = self._kinematics(i).metrics
            laws_text = _laws_text(fold.laws)
            for key in COMPARED:
                a = float(getattr(measured, key))
                rows.append({"test": self.labels[i], "v0": v0, "mass": mass, "laws": laws_text,
                             "metric": key, "measured": a, "predicted": float(predicted[key]),
                             "error_percent": _error(predicted[key], a),
                             "baseline": float(baseline[key]),
                             "baseline_error_percent": _error(baseline[key], a),
                             "baseline_from": self.labels[near]})
        result = CrossValidation(rows=tuple(rows), fits=tuple(fits))
        self._cache["cross_validation"] = result
        return result

    def _fold(self, rest, laws):
        """The fit of the tests `rest` (indices) under `laws`, for leave-one-out."""
        return _fit_series(self._series.subset(rest), laws, self.criterion, self.v_ref)

    def _baseline(self, near, v0, mass):
        """The single-test fit of test `near` in a car of `mass`, the speed-independent model at `v0`."""
        problem = copy.copy(self._series.problems[near])
        problem.mass = mass
        return self.model_class(**problem.physical(self._series.singles[near]))

    def _kinematics(self, i):
        """The measured test i, as fitted."""
        return self._series.kins[i]

    def report(self):
        """A readable text report: laws, parameters, the fit at each test, the evidence.

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
        >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
        >>> print(fit_speeds("kelvin", tests).report().splitlines()[0])
        Kelvin fitted to 2 tests at 36.0–54.0 km/h (v_ref = 44.1 km/h)
        """
        lo, hi = self.speed_range
        lines = [f"{self.model_class.__name__} fitted to {len(self.speeds)} test"
                 f"{'s' if len(self.speeds) != 1 else ''} at {to_kmh(lo):.1f}"
                 + (f"–{to_kmh(hi):.1f}" if hi > lo else "")
                 + f" km/h (v_ref = {to_kmh(self.v_ref):.1f} km/h)"]
        how = (f"chosen by {self.criterion.upper()}" if self.evidence else "given")
        lines.append(f"laws ({how}): " + _laws_text(self.laws))
        lines.append("parameters:")
        for name, law in self.parameters.items():
            lines.append(f"  {name:>5} = {law}")
        st = self.statistics
        if set(self._series.weights) == {"crush"}:
            rmse = f"{st.rmse * 1e3:.4g} mm"
        else:
            rmse = f"{st.rmse:.4g} (residuals scaled by each signal's RMS)"
        lines.append(f"joint fit: SSE = {st.sse:.6g}, R² = {st.rsquare:.6f}, RMSE = {rmse}, "
                     f"n = {st.n}, {st.p} unknowns")
        lines.append(f"{'test':<14}{'v0 [km/h]':>10}{'mass [kg]':>10}{'RMSE [mm]':>10}"
                     + "".join(f"{_SHORT.get(k, k):>9}" for k in COMPARED))
        for label, v0, mass, res in zip(self.labels, self.speeds, self.masses, self.tests):
            lines.append(f"{label:<14}{to_kmh(v0):10.2f}{mass:10.0f}"
                         f"{res.statistics.rmse * 1e3:10.2f}"
                         + "".join(f"{_pct(res.metrics[k]['error_percent']):>9}" for k in COMPARED))
        if self.evidence:
            lines.append(f"evidence ({self.criterion.upper()}, best first):")
            for row in self.evidence[:8]:
                lines.append(f"  {row['laws']:<40} k = {row['k']:2d}  SSE = {row['sse']:.4g}  "
                             f"Δ = {row['delta']:8.2f}  weight = {row['weight']:.3f}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_pandas(self, table="parameters"):
        """One of the fit's tables as a `pandas.DataFrame` (SI units).

        Parameters
        ----------
        table : {'parameters', 'tests', 'evidence', 'cross_validation'}, optional
            ``'parameters'``: law, p_ref, exponent and their standard errors
            by parameter; ``'tests'``: speed, mass, crush RMSE and the
            compared metrics of test and model by test; ``'evidence'``: the
            sets of laws tried by ``laws="auto"``; ``'cross_validation'``:
            `cross_validate`'s rows.

        Returns
        -------
        pandas.DataFrame

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
        >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
        >>> fit_speeds("kelvin", tests).to_pandas()["reference"].round().to_dict()
        {'k': 400000.0, 'c': 20000.0}
        """
        from ..kinematics import require_pandas

        tables = ("parameters", "tests", "evidence", "cross_validation")
        if table not in tables:
            raise ValueError(f"table must be one of {', '.join(tables)}, got {table!r}")
        pandas = require_pandas("to_pandas")
        if table == "parameters":
            names = list(self.parameters)
            laws = [self.parameters[k] for k in names]
            nan = float("nan")
            return pandas.DataFrame(
                {"law": [f.law for f in laws], "reference": [f.reference for f in laws],
                 "reference s.e.": [f.reference_se for f in laws],
                 "exponent": [nan if f.exponent is None else f.exponent for f in laws],
                 "exponent s.e.": [nan if f.exponent_se is None else f.exponent_se for f in laws],
                 "unit": [f.unit for f in laws]},
                index=pandas.Index(names, name="parameter"))
        if table == "tests":
            data = {"v0": list(self.speeds), "mass": list(self.masses),
                    "crush RMSE": [r.statistics.rmse for r in self.tests]}
            for key in COMPARED:
                data[f"{key} test"] = [r.metrics[key]["test"] for r in self.tests]
                data[f"{key} model"] = [r.metrics[key]["model"] for r in self.tests]
                data[f"{key} error [%]"] = [r.metrics[key]["error_percent"] for r in self.tests]
            return pandas.DataFrame(data, index=pandas.Index(list(self.labels), name="test"))
        if table == "evidence":
            return pandas.DataFrame(list(self.evidence))
        return self.cross_validate().to_pandas()


def _metrics_of(model, v0):
    """The `SWEPT` metrics of a model at `v0`: exact events for linear and two-phase models."""
    if isinstance(model, TwoPhase):
        met = model.crash(float(v0)).metrics
        return {k: float(getattr(met, k)) for k in SWEPT}
    return model_metrics(model, v0)


def _metrics_of_safe(make, v0):
    """`_metrics_of` the model `make()` builds; NaN where there is none at that speed.

    A law fitted elsewhere may leave no model at `v0` (a linear law not
    positive there, an unloading law whose permanent crush exceeds the
    maximum crush): that prediction does not exist.
    """
    try:
        return _metrics_of(make(), v0)
    except ModelError:
        return dict.fromkeys(SWEPT, float("nan"))


_SHORT = {"max_crush": "C", "time_of_max_crush": "t_m", "rebound_velocity": "v′",
          "restitution": "e", "peak_deceleration": "peak", "time_of_peak_deceleration": "t_peak"}


def _error(model, test):
    model, test = float(model), float(test)
    if np.isfinite(model) and np.isfinite(test) and test != 0:
        return 100 * (model - test) / abs(test)
    return float("nan")


def _laws_text(laws):
    varying = [f"{k} {law}" for k, law in laws.items() if law != "constant"]
    return ", ".join(varying) if varying else "all constant"


# ---------------------------------------------------------------------------
# the series of tests

@dataclass(eq=False)
class _Series:
    """The tests of a speed fit, their problems and single fits, slowest first."""

    cls: type
    kins: list
    problems: list
    singles: np.ndarray  # (V, P) single-test log-parameters
    windows: list
    labels: list
    weights: dict

    @property
    def speeds(self):
        return np.array([p.v0 for p in self.problems])

    @property
    def masses(self):
        return np.array([p.mass for p in self.problems])

    def subset(self, idx):
        return _Series(self.cls, [self.kins[i] for i in idx], [self.problems[i] for i in idx],
                       self.singles[idx], [self.windows[i] for i in idx],
                       [self.labels[i] for i in idx], self.weights)


def _series(cls, pulses, *, window, objective, weights, mass_split, prepare, mass_tolerance,
            labels, laws):
    """Check the tests and `laws`, integrate the tests, set up their problems, fit each alone."""
    if not isinstance(pulses, (list, tuple)):
        pulses = [pulses]
    if not pulses:
        raise FitError("fit_speeds needs at least one test")
    if labels is not None and len(labels) != len(pulses):
        raise FitError(f"{len(labels)} labels for {len(pulses)} tests")
    kins = [as_kinematics(p, prepare=prepare) for p in pulses]
    for i, kin in enumerate(kins):
        if kin.v0 is None or not np.isfinite(kin.v0) or kin.v0 <= 0:
            raise FitError(f"test {i + 1} has no impact speed; give it one (Pulse.with_v0)")
        if kin.mass is None:
            raise FitError(f"test {i + 1} has no mass; give it one (Pulse.with_mass)")
    order = np.argsort([k.v0 for k in kins], kind="stable")
    kins = [kins[i] for i in order]
    labels = ([str(labels[i]) for i in order] if labels is not None
              else [f"{to_kmh(k.v0):.2f} km/h" for k in kins])
    speeds = np.array([k.v0 for k in kins])
    close = np.flatnonzero(np.diff(speeds) / speeds[:-1] < _SAME_SPEED)
    if close.size:
        i = close[0]
        raise FitError(f"two tests are at the same speed ({to_kmh(speeds[i]):.2f} and "
                       f"{to_kmh(speeds[i + 1]):.2f} km/h, within {100 * _SAME_SPEED:g} %): a "
                       "speed law needs each test at its own speed; fit repeated tests with "
                       "crashctl.fit, or average them first")
    masses = np.array([float(k.mass) for k in kins])
    spread = (masses.max() - masses.min()) / masses.mean()
    if mass_tolerance is not None and spread > float(mass_tolerance):
        raise FitError(f"the tests' masses differ by {100 * spread:.1f} % ({masses.min():.0f}–"
                       f"{masses.max():.0f} kg), more than mass_tolerance = "
                       f"{100 * float(mass_tolerance):g} %: tests of different vehicles? To fit "
                       "one structure at different masses, give a larger mass_tolerance")
    weights = objective_weights(objective, weights)
    masses_of = cls.parameters_with_role("mass")
    if mass_split is not None and (len(masses_of) != 2 or not 0 < float(mass_split) < 1):
        raise FitError(f"mass_split applies to models with two masses and lies strictly between "
                       f"0 and 1; {cls.__name__} has {len(masses_of)}, got {mass_split!r}")
    problems, singles, windows = [], [], []
    for kin in kins:
        (start, stop), rule = fit_window(kin, window)
        seg = kin.window(start, stop)
        problem = _Problem(cls, seg, float(kin.v0), float(kin.mass), weights, mass_split)
        if seg.time.size < len(problem.names) + 2:
            raise FitError(f"the window {start:.4f}–{stop:.4f} s of the test at "
                           f"{to_kmh(kin.v0):.2f} km/h holds {seg.time.size} samples; "
                           f"{cls.__name__} needs at least {len(problem.names) + 2}")
        problems.append(problem)
        windows.append(((start, stop), rule, seg))
    # the laws are checked before the single fits are spent on a refusal
    _law_requests(problems[0], laws, len(problems))
    for kin, problem, (_, _, seg) in zip(kins, problems, windows):
        singles.append(_single_fit(problem, kin, seg))
    return _Series(cls, kins, problems, np.array(singles, float), windows, labels, weights)


def _single_fit(problem, kin, seg):
    """The log-parameters of `crashctl.fit` on one test: its search, without its report.

    The same grid of starts, the same iterations on a thinned record, the
    same polish of the leader (and, for a free mass split, of the seeds at
    fixed splits) as `crashctl.fit`, so a single test's speed fit is its
    single fit; only the `FitResult`, not needed for a starting point, is
    not built.
    """
    # the package's helpers, defined once this module is imported
    from . import _split_seeds

    starts = _pick_starts(problem, _candidates(problem, kin.metrics))
    theta, cost, _, _ = _levenberg_marquardt(problem, starts, max_iter=3,
                                             stride=max(1, problem.t.size // 300))
    lead = int(np.argmin(cost))
    polish = theta[lead:lead + 1]
    if problem.fit_split:
        polish = np.vstack([polish, _split_seeds(problem.cls, seg, problem.v0, problem.mass,
                                                 problem.weights, kin)])
    theta, cost, _, _ = _levenberg_marquardt(problem, polish, max_iter=3000)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    if not np.isfinite(cost.min()):
        raise RuntimeError(f"fitting {problem.cls.__name__} to the test at "
                           f"{to_kmh(problem.v0):.2f} km/h found no finite cost")
    return theta[int(np.argmin(cost))]


# ---------------------------------------------------------------------------
# the laws asked for

def _law_requests(problem, laws, n_tests):
    """Candidate laws of each free parameter, from `laws` (``"auto"``, a law, or a dict).

    A dict's value may be a law or a tuple of candidate laws; parameters it
    does not name are constant.
    """
    names, roles = problem.names, problem.roles
    fixed = [s.name for s in problem.cls.parameter_specs() if s.fixed]
    if isinstance(laws, str):
        if laws == "auto":
            # through two points a linear and a power law are the same fit
            auto = _AUTO_LAWS if n_tests > 2 else ("constant", "power")
            requests = {n: auto if roles[n] != "split" else ("constant",) for n in names}
            return requests, True
        laws = {n: laws for n in names if roles[n] != "split"}
    if not isinstance(laws, dict):
        raise FitError(f"laws must be 'auto', a law name or a dict of parameter → law, got "
                       f"{laws!r}")
    unknown = [k for k in laws if k not in names]
    if unknown:
        held = [k for k in unknown if k in fixed]
        if held:
            raise FitError(f"{', '.join(held)} is held at each test's own mass, not fitted; "
                           f"the free parameters of {problem.cls.__name__} are "
                           f"{', '.join(names)}")
        raise FitError(f"{problem.cls.__name__} has no free parameter "
                       f"{', '.join(map(repr, unknown))}; its free parameters are "
                       f"{', '.join(names)}")
    requests = {}
    for name in names:
        wanted = laws.get(name, "constant")
        options = (wanted,) if isinstance(wanted, str) else tuple(wanted)
        bad = [w for w in options if w not in LAWS]
        if bad or not options:
            raise FitError(f"unknown law {bad[0] if bad else wanted!r} for {name}; expected one "
                           f"of {', '.join(LAWS)} (or laws='auto')")
        if roles[name] == "split" and set(options) != {"constant"}:
            raise FitError(f"the mass split {name} is a property of the vehicle, constant "
                           "across speeds; give it no law")
        requests[name] = options
    choice = any(len(o) > 1 for o in requests.values())
    if not choice:
        _check_identified({n: o[0] for n, o in requests.items()}, n_tests)
    return requests, choice


def _check_identified(laws, n_tests):
    varying = [n for n, law in laws.items() if law != "constant"]
    if n_tests == 1 and varying:
        raise FitError(f"one test identifies no speed law: {', '.join(varying)} cannot follow "
                       f"a {laws[varying[0]]} law; fit tests at two speeds at least, or give "
                       "every parameter a constant law")
    if len(varying) > n_tests - 1:
        raise FitError(f"{n_tests} tests at distinct speeds identify a speed law for at most "
                       f"{n_tests - 1} parameter{'s' if n_tests > 2 else ''}; "
                       f"{len(varying)} were asked ({', '.join(varying)})")


def _candidate_sets(requests, n_tests):
    """Every assignment of the candidate laws the tests identify, simplest first."""
    names = list(requests)
    sets = []
    for combo in itertools.product(*(requests[n] for n in names)):
        if sum(law != "constant" for law in combo) <= n_tests - 1:
            sets.append(dict(zip(names, combo)))
    sets.sort(key=lambda s: sum(law != "constant" for law in s.values()))
    return sets


def _criteria(cost, n, k, floor):
    """AIC and BIC of a least-squares fit (Gaussian residuals, variance estimated).

    A cost below `floor` is the rounding of an exact fit: counted as the
    floor, so that exact fits tie and the one with fewer unknowns wins.
    """
    loglik = n * np.log(max(cost, floor, 1e-300) / n)
    return loglik + 2 * k, loglik + k * np.log(n)


# ---------------------------------------------------------------------------
# fitting

def _layout(series, laws, v_ref):
    problem = series.problems[0]
    split = (problem.lower[-1], problem.upper[-1]) if problem.fit_split else None
    speeds = series.speeds
    return _Layout(problem.names, problem.roles, laws, v_ref, speeds.min(), speeds.max(), split)


def _fit_laws(series, laws, v_ref):
    """The joint optimum under given laws: layout, unknowns, cost, J^T J, iterations."""
    layout = _layout(series, laws, v_ref)
    joint = _SpeedProblem(series.problems, series.speeds, layout)
    starts = layout.starts(series.singles, series.speeds)
    if len(series.problems) == 1:
        # constant laws on one test are its single fit's problem, solved already
        phi = starts[0]
        A, _, cost = joint.normal(phi)
        return layout, joint, phi, float(cost[0]), A[0], (1, 0)
    phi, cost, A, iterations = _solve(joint, starts)
    return layout, joint, phi, cost, A, (len(starts), iterations)


def _fit_series(series, laws, criterion, v_ref):
    """A `SpeedFit` of `series` under `laws` (``"auto"``, a law, or a dict)."""
    n = len(series.problems)
    requests, choose = _law_requests(series.problems[0], laws, n)
    evidence, tie_note = (), None
    if choose:
        sets = _candidate_sets(requests, n)
        fits = [(s, *_fit_laws(series, s, v_ref)) for s in sets]
        N = fits[0][2].n_residuals
        # residuals below 1e-10 of the data's RMS are rounding
        floor = _EXACT ** 2 * sum(np.sum(p._thinned(1)[2] ** 2) for p in series.problems)
        scores = []
        for s, layout, joint, phi, cost, A, it in fits:
            aic, bic = _criteria(cost, N, layout.size, floor)
            scores.append({"laws": _laws_text(s), "k": layout.size, "sse": cost, "aic": aic,
                           "bic": bic})
        key = np.array([row[criterion] for row in scores])
        # a tie (two tests: a power and a linear law both pass through both)
        # keeps the set listed first: fewer laws, power before linear
        best = int(np.flatnonzero(key <= key.min() + _TIE)[0])
        delta = key - key[best]
        weight = np.exp(-0.5 * delta)
        weight /= weight.sum()
        for row, d, w in zip(scores, delta, weight):
            row["delta"], row["weight"] = float(d), float(w)
        order = np.argsort(delta, kind="stable")
        evidence = tuple(scores[i] for i in order)
        chosen, layout, joint, phi, cost, A, iterations = fits[best]
        tied = [scores[i]["laws"] for i in np.flatnonzero(np.abs(delta) <= _TIE) if i != best]
        if tied:
            tie_note = (f"{', '.join(tied)} fit{'s' if len(tied) == 1 else ''} as well as "
                        f"{scores[best]['laws']}; the tests do not tell the laws apart, "
                        f"{scores[best]['laws']} is kept")
    else:
        chosen = {k: v[0] for k, v in requests.items()}
        layout, joint, phi, cost, A, iterations = _fit_laws(series, chosen, v_ref)
    fit = _speed_fit(series, chosen, layout, joint, phi, cost, A, iterations, criterion, evidence)
    extra = [tie_note] if tie_note else []
    if choose and n == 2 and any(law == "power" for law in chosen.values()):
        extra.append("two tests: a linear law through the same two values fits as well as the "
                     "power law; they differ only between and beyond the tests' speeds")
    return replace(fit, notes=fit.notes + tuple(extra)) if extra else fit


def _law_fits(layout, phi, cov, laws, units, split_name=None):
    """`LawFit` of each parameter of `layout` at the unknowns `phi` with covariance `cov`."""
    parameters = {}
    for j, (name, block) in enumerate(zip(layout.names, layout.blocks)):
        values = lambda b, j=j: layout.law_values(j, b)  # noqa: E731
        ref_log, exponent = values(phi[block])
        grad = np.zeros((2, block.stop - block.start))
        for q in range(block.stop - block.start):
            e = np.zeros(block.stop - block.start)
            e[q] = 1e-6
            up, down = values(phi[block] + e), values(phi[block] - e)
            grad[0, q] = (up[0] - down[0]) / 2e-6
            if exponent is not None:
                grad[1, q] = (up[1] - down[1]) / 2e-6
        C = cov[block, block]
        se_log = float(np.sqrt(max(grad[0] @ C @ grad[0], 0)))
        se_exp = None if exponent is None else float(np.sqrt(max(grad[1] @ C @ grad[1], 0)))
        if name == split_name:
            s = _share(ref_log)
            ref, se_ref, unit = s, s * (1 - s) * se_log, ""
        else:
            ref, se_ref, unit = np.exp(ref_log), np.exp(ref_log) * se_log, units.get(name, "")
        parameters[name] = LawFit(law=laws[name], reference=float(ref), reference_se=float(se_ref),
                                  exponent=None if exponent is None else float(exponent),
                                  exponent_se=se_exp, unit=unit)
    return parameters


def _speed_fit(series, laws, layout, joint, phi, cost, A, iterations, criterion, evidence):
    """Assemble the `SpeedFit` at the joint optimum."""
    cls = series.cls
    N, Q = joint.n_residuals, phi.size
    sigma2 = cost / max(N - Q, 1)
    try:
        cov = np.linalg.inv(A) * sigma2
    except np.linalg.LinAlgError:
        cov = np.full((Q, Q), np.nan)
    units = {s.name: s.unit for s in cls.parameter_specs()}
    problem0 = series.problems[0]
    parameters = _law_fits(layout, phi, cov, laws, units, problem0.split_name)

    thetas, D = layout.theta(phi, series.speeds)
    tests, notes, y, yhat = [], [], [], []
    for i, problem in enumerate(series.problems):
        theta = thetas[0, i]
        (start, stop), rule, seg = series.windows[i]
        Ai, _, ci = problem.normal(theta[None])
        res = _result(problem, theta, ci[0], Ai[0], series.kins[i], seg, (start, stop), rule,
                      series.weights, *iterations)
        cov_theta = D[0, i] @ cov @ D[0, i].T
        se_theta = np.sqrt(np.clip(np.diag(cov_theta), 0, None))
        se = problem.standard_errors(res.parameters, se_theta)
        tests.append(replace(res, standard_errors=se))
        for note in res.notes:
            text = f"at {series.labels[i]}: {note}"
            if text not in notes:
                notes.append(text)
        r, _ = problem.residuals(theta[None], jacobian=False)
        target = problem._thinned(1)[2].ravel()
        y.append(target)
        yhat.append(r[0] + target)
    statistics = goodness_of_fit(np.concatenate(y), np.concatenate(yhat), Q)
    n = len(series.problems)
    if n == 1:
        notes.insert(0, _ONE_TEST_NOTE)
    if not np.isfinite(cov).all() or np.linalg.cond(A) > 1e14:
        notes.append("the joint Gauss–Newton matrix is singular: some law's unknowns are "
                     "not identified by these tests (standard errors unreliable)")
    exp_at_bound = [layout.names[j] for j, b in enumerate(layout.blocks)
                    if layout.laws[j] == "power"
                    and abs(abs(phi[b.start + 1]) - _EXPONENT_BOUNDS[1]) < 1e-6]
    notes += [f"the exponent of {name} ran to its search bound ({_EXPONENT_BOUNDS[1]:g})"
              for name in exp_at_bound]
    fit = SpeedFit(model_class=cls, laws=dict(laws), parameters=parameters, v_ref=layout.v_ref,
                   speeds=tuple(float(v) for v in series.speeds),
                   masses=tuple(float(m) for m in series.masses), labels=tuple(series.labels),
                   tests=tuple(tests), statistics=statistics, covariance=cov, criterion=criterion,
                   evidence=evidence, notes=tuple(notes), _phi=phi, _layout=layout,
                   _series=series)
    # the physical bounds hold at both ends of the range, so between them
    # (every law is monotone in v0)
    for v0, mass in ((series.speeds[0], series.masses[0]), (series.speeds[-1], series.masses[-1])):
        try:
            fit.model_at(v0, mass)
        except ModelError as exc:
            raise FitError(f"the fitted laws leave the physical bounds at {to_kmh(v0):.1f} "
                           f"km/h: {exc}") from None
    return fit


def fit_speeds(model, pulses, laws="auto", *, v_ref=None, criterion="bic", window="end",
               objective="crush", weights=None, mass_split=None, mass_tolerance=MASS_TOLERANCE,
               labels=None, prepare=True):
    """Fit one model jointly to tests of one vehicle at different impact speeds.

    Each free parameter follows a law of the impact speed (see the module's
    table): constant, linear ``p_ref (1 + a (v0/v_ref − 1))`` (kept positive
    over the fitted speeds) or power ``p_ref (v0/v_ref)^n``. The residual is
    the concatenation of each test's residual under `crashctl.fit`'s window
    and objective, each test at its own speed and mass (held, as in a single
    fit), solved by Levenberg–Marquardt in the laws' log-space unknowns,
    started from each test's single fit.

    Parameters
    ----------
    model : str or model class
        Any linear model `crashctl.fit` takes (``"kelvin"``, ``"maxwell"``,
        ``"hybrid1"``, ``"hybrid2"``, ``"burgers"``, ``"two-mass"``, ...).
    pulses : sequence of Pulse or Kinematics
        The tests, each with its impact speed and mass; a Pulse is prepared
        as for `crashctl.fit`. At most one test per speed.
    laws : 'auto', str or dict, optional
        ``"auto"`` (default): the set of laws with the smallest information
        criterion among all the tests identify, each parameter constant,
        linear or power; a law name: that law for every parameter; a dict
        parameter → law (or a tuple of candidate laws to choose from by the
        criterion), parameters not named constant. n tests identify a law
        for at most n − 1 parameters; a two-mass model's split is constant.
    v_ref : float, optional
        Reference speed of the laws [m/s]; default the geometric mean of the
        tests' speeds (p_ref and the exponents are then least correlated).
    criterion : {'bic', 'aic'}, optional
        The information criterion of ``laws="auto"`` (default BIC,
        n log(SSE/n) + k log n, with n the number of residuals and k the
        laws' unknowns; AIC has 2k). Measured residuals are correlated in
        time, so both count more independent samples than a test holds and
        favour an extra law more readily than white noise would.
    window, objective, weights : optional
        As for `crashctl.fit`, for every test.
    mass_split : float, optional
        As for `crashctl.fit` (two-mass models); otherwise fitted, constant
        across speeds.
    mass_tolerance : float or None, optional
        The largest spread of the tests' masses, (max − min)/mean, taken as
        one vehicle (default 5 %); a larger value (or None) states that
        tests at different masses are meant.
    labels : sequence of str, optional
        Names of the tests (default their speeds in km/h).
    prepare : bool, optional
        As for `crashctl.fit`.

    Returns
    -------
    SpeedFit

    Raises
    ------
    FitError
        For laws the tests do not identify (a speed law from one test, more
        laws than tests less one), unknown laws or parameters, tests at the
        same speed, masses that differ beyond `mass_tolerance`, tests
        without speed or mass, and what `crashctl.fit` refuses.

    Examples
    --------
    A stiffness that softens with speed as a power law is recovered from
    synthetic tests at three speeds:

    >>> import numpy as np
    >>> import crashctl as cc
    >>> t = np.arange(0, 0.25, 1e-3)
    >>> tests = [cc.Kelvin(k=4e5 * (v / 12) ** -0.5, c=2e4, m=1500.0).crash(v, t=t)
    ...          for v in (9.0, 12.0, 15.0)]
    >>> fit = fit_speeds("kelvin", tests, laws={"k": "power"}, v_ref=12.0)
    >>> law = fit.parameters["k"]
    >>> law.law, round(law.reference), round(law.exponent, 6)
    ('power', 400000, -0.5)
    >>> round(fit.parameters["c"].reference)
    20000
    """
    spec = resolve(model)
    if not isinstance(spec, (type, TwoPhase)):
        raise FitError(f"cannot fit {spec!r} across speeds: expected a linear model class")
    if criterion not in CRITERIA:
        raise FitError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)}")
    if mass_tolerance is not None and not (np.isfinite(float(mass_tolerance))
                                           and float(mass_tolerance) >= 0):
        raise FitError(f"mass_tolerance must be a non-negative fraction or None, got "
                       f"{mass_tolerance!r}")
    if isinstance(laws, str) and laws != "auto" and laws not in LAWS:
        raise FitError(f"unknown law {laws!r}; expected 'auto', one of {', '.join(LAWS)} or a "
                       "dict of parameter → law")
    if v_ref is not None and not (np.isfinite(float(v_ref)) and float(v_ref) > 0):
        raise FitError(f"v_ref must be a finite positive speed in m/s, got {v_ref!r}")
    if isinstance(spec, TwoPhase):
        if window != "end" or objective != "crush" or weights is not None:
            raise FitError(f"a two-phase model is fitted stage by stage, each with its own window "
                           f"and objective (as crashctl.fit fits {spec.name}); give no window, "
                           "objective or weights")
        return _fit_two_phase_speeds(spec, pulses, laws, v_ref=v_ref, criterion=criterion,
                                     mass_split=mass_split, mass_tolerance=mass_tolerance,
                                     labels=labels, prepare=prepare)
    series = _series(spec, pulses, window=window, objective=objective, weights=weights,
                     mass_split=mass_split, prepare=prepare, mass_tolerance=mass_tolerance,
                     labels=labels, laws=laws)
    if v_ref is None:
        v_ref = np.exp(np.mean(np.log(series.speeds)))
    return _fit_series(series, laws, criterion, float(v_ref))


# ---------------------------------------------------------------------------
# two-phase models across speeds

#: the unloading law's parameters and their units
_UNLOADING_UNITS = {"k_u": "N/m", "x_p": "m"}
_UNLOADING_ROLES = {"k_u": "stiffness", "x_p": "other"}
#: the residual of a trial unloading law outside the physical range
_OUTSIDE = 1e3


def _split_laws(laws):
    """(loading laws, unloading laws) of a two-phase request."""
    if isinstance(laws, str):
        return laws, laws
    if not isinstance(laws, dict):
        raise FitError(f"laws must be 'auto', a law name or a dict of parameter → law, got "
                       f"{laws!r}")
    return ({k: v for k, v in laws.items() if k not in _UNLOADING_UNITS},
            {k: v for k, v in laws.items() if k in _UNLOADING_UNITS})


def _unloading_requests(laws, n_tests):
    """Candidate laws of k_u and x_p, as `_law_requests` gives those of the loading law."""
    names = tuple(_UNLOADING_UNITS)
    if isinstance(laws, str):
        if laws == "auto":
            auto = _AUTO_LAWS if n_tests > 2 else ("constant", "power")
            return {n: auto for n in names}, True
        laws = dict.fromkeys(names, laws)
    requests = {}
    for name in names:
        wanted = laws.get(name, "constant")
        options = (wanted,) if isinstance(wanted, str) else tuple(wanted)
        bad = [w for w in options if w not in LAWS]
        if bad or not options:
            raise FitError(f"unknown law {bad[0] if bad else wanted!r} for {name}; expected one "
                           f"of {', '.join(LAWS)} (or laws='auto')")
        requests[name] = options
    choice = any(len(o) > 1 for o in requests.values())
    if not choice:
        _check_identified({n: o[0] for n, o in requests.items()}, n_tests)
    return requests, choice


class _UnloadingStage:
    """The tests' unloading phases under the loading laws' models, and their joint residual.

    Each test's residual is that of `crashctl.fit`'s unloading stage: crush
    and velocity from the test's t_m to its separation, each scaled by its
    RMS, the model unloading from its own maximum crush.
    """

    def __init__(self, kins, laws, speeds):
        from ..models.twophase import unloading_of

        self.speeds = np.asarray(speeds, float)
        self.items = []
        for kin, law, v0 in zip(kins, laws, self.speeds):
            phases = unloading_of(law)
            loaded = phases.loaded(float(v0))
            met = kin.metrics
            seg = kin.window(met.time_of_max_crush, met.separation_time)
            self.items.append(dict(
                law=law, kin=kin, seg=seg, phases=phases, loaded=loaded,
                tau=seg.time - loaded["t_m"],
                sx=max(float(np.sqrt(np.mean(seg.crush ** 2))), 1e-12),
                sv=max(float(np.sqrt(np.mean(seg.velocity ** 2))), 1e-12)))
        self.n_residuals = sum(2 * it["tau"].size for it in self.items)
        self.data_norm = sum(float(np.sum((it["seg"].crush / it["sx"]) ** 2)
                                   + np.sum((it["seg"].velocity / it["sv"]) ** 2))
                             for it in self.items)

    def residuals(self, layout, psi):
        theta, _ = layout.theta(psi, self.speeds)
        out = []
        for i, it in enumerate(self.items):
            n = 2 * it["tau"].size
            with np.errstate(over="ignore", invalid="ignore"):
                k_u, x_p = np.exp(theta[0, i])
            d, stored = it["loaded"]["deflection"], it["loaded"]["stored"]
            # outside the physical range (a permanent crush beyond the maximum, more
            # energy returned than stored) no unloading law exists
            if not (np.isfinite(k_u) and np.isfinite(x_p) and x_p < d
                    and 0.5 * k_u * (d - x_p) ** 2 <= stored * (1 + 1e-9)):
                out.append(np.full(n, _OUTSIDE))
                continue
            try:
                x, v = it["phases"].unloading(it["loaded"], it["tau"], k_u, x_p)
            except ValueError:
                out.append(np.full(n, _OUTSIDE))
                continue
            out.append(np.concatenate([(x - it["seg"].crush) / it["sx"],
                                       (v - it["seg"].velocity) / it["sv"]]))
        return np.concatenate(out)

    def singles(self):
        """log (k_u, x_p) of each test's own unloading fit (`crashctl.fit`'s second stage)."""
        from .two_phase import _fit_unloading

        rows = []
        for it, v0 in zip(self.items, self.speeds):
            best, unloading, *_ = _fit_unloading(it["law"], it["kin"], it["seg"], float(v0))
            rows.append(np.log(unloading(best.x)))
        return np.array(rows)


def _jacobian(fun, x, step=1e-7):
    """Central-difference Jacobian of `fun` at `x`."""
    cols = []
    for q in range(x.size):
        e = np.zeros(x.size)
        e[q] = step
        cols.append((fun(x + e) - fun(x - e)) / (2 * step))
    return np.column_stack(cols)


def _fit_unloading_laws(stage, laws, v_ref, singles):
    """The joint unloading optimum under given laws: layout, unknowns, SSE, Jacobian."""
    from scipy.optimize import least_squares

    speeds = stage.speeds
    layout = _Layout(tuple(_UNLOADING_UNITS), _UNLOADING_ROLES, laws, v_ref, speeds.min(),
                     speeds.max(), None)
    starts = layout.starts(singles, speeds)

    def fun(q):
        return stage.residuals(layout, q)

    if speeds.size == 1:
        # constant laws on one test are its single unloading fit, solved already
        psi = starts[0]
        r = fun(psi)
        return layout, psi, float(r @ r), _jacobian(fun, psi)
    best = None
    for q0 in starts:
        sol = least_squares(fun, q0, bounds=(layout.lower, layout.upper), xtol=1e-14,
                            ftol=1e-14, gtol=1e-14, max_nfev=2000)
        if best is None or sol.cost < best.cost:
            best = sol
    return layout, best.x, float(2 * best.cost), best.jac


def _covariance(J, sse, n):
    Q = J.shape[1]
    try:
        return np.linalg.inv(J.T @ J) * (sse / max(n - Q, 1))
    except np.linalg.LinAlgError:
        return np.full((Q, Q), np.nan)


def _fit_unloading_series(stage, laws, criterion, v_ref, singles):
    """The unloading laws (chosen by the criterion where asked) and their evidence."""
    n = stage.speeds.size
    requests, choose = _unloading_requests(laws, n)
    if not choose:
        chosen = {k: v[0] for k, v in requests.items()}
        fit = _fit_unloading_laws(stage, chosen, v_ref, singles)
        if not np.all(stage.residuals(fit[0], fit[1]) != _OUTSIDE):
            raise FitError(f"the unloading laws {_laws_text(chosen)} fit no unloading at every "
                           "test: they leave a permanent crush beyond the maximum crush, or more "
                           "energy returned than the loading law stores, at some test's speed; "
                           "let x_p follow a law of v0 (or laws='auto')")
        return chosen, fit, (), None
    N = stage.n_residuals
    floor = _EXACT ** 2 * stage.data_norm
    fits, scores = [], []
    infeasible = []
    for s in _candidate_sets(requests, n):
        fit = _fit_unloading_laws(stage, s, v_ref, singles)
        aic, bic = _criteria(fit[2], N, fit[0].size, floor)
        if not np.all(stage.residuals(fit[0], fit[1]) != _OUTSIDE):
            # the laws leave no unloading at some test: not a fit, whatever its residual
            fit = (fit[0], fit[1], np.inf, fit[3])
            aic = bic = np.inf
            infeasible.append(_laws_text(s))
        fits.append((s, fit))
        scores.append({"stage": "unloading", "laws": _laws_text(s), "k": fit[0].size,
                       "sse": fit[2], "aic": aic, "bic": bic})
    key = np.array([row[criterion] for row in scores])
    if not np.isfinite(key).any():
        raise FitError("no unloading law of those asked fits every test: "
                       + "; ".join(infeasible) + " leave a permanent crush beyond the maximum "
                       "crush, or more energy returned than the loading law stores, at some "
                       "test's speed")
    best = int(np.flatnonzero(key <= key.min() + _TIE)[0])
    delta = key - key[best]
    weight = np.exp(-0.5 * delta)
    weight /= weight.sum()
    for row, d, w in zip(scores, delta, weight):
        row["delta"], row["weight"] = float(d), float(w)
    evidence = tuple(scores[i] for i in np.argsort(delta, kind="stable"))
    tied = [scores[i]["laws"] for i in np.flatnonzero(np.abs(delta) <= _TIE) if i != best]
    notes = []
    if tied:
        notes.append(f"unloading: {', '.join(tied)} fit{'s' if len(tied) == 1 else ''} as well "
                     f"as {scores[best]['laws']}; the tests do not tell the laws apart, "
                     f"{scores[best]['laws']} is kept")
    if infeasible:
        notes.append(f"unloading: {', '.join(infeasible)} leave{'s' if len(infeasible) == 1 else ''}"
                     " no unloading law at some test (a permanent crush beyond its maximum "
                     "crush, or more energy returned than stored); not a fit")
    note = notes or None
    chosen, fit = fits[best]
    return chosen, fit, evidence, note


def _two_phase_result(model, kin, loading_result, se, n_par):
    """The `FitResult` of a two-phase model at one test, as `crashctl.fit` reports one."""
    from .problem import _SIGNALS
    from .result import FitResult, _gof, _metric_errors

    v0 = kin.v0
    response = model.crash(v0, t=kin.time)
    sep = kin.metrics.separation_time
    contact = kin.time <= sep
    stats = {s: _gof(getattr(kin, s)[contact], getattr(response, s)[contact], n_par)
             for s in _SIGNALS}
    met = response.metrics
    metrics = _metric_errors(kin.metrics, {k: getattr(met, k) for k in COMPARED})
    params = {**model.loading.parameters, "k_u": float(model.k_u), "x_p": float(model.x_p)}
    return FitResult(model=model, parameters=params, standard_errors=se,
                     statistics=stats["crush"], statistics_by_signal=stats,
                     window=(0.0, float(sep)), window_rule="two-phase",
                     objective={"crush": 1.0, "velocity": 1.0},
                     coefficients=loading_result.coefficients,
                     equivalents=loading_result.equivalents,
                     constraints=loading_result.constraints, notes=(), response=response,
                     test=kin, metrics=metrics, starts=loading_result.starts,
                     iterations=loading_result.iterations, contact_statistics=stats["crush"])


@dataclass(frozen=True, eq=False)
class TwoPhaseSpeedFit(SpeedFit):
    """A two-phase model fitted to tests at several impact speeds (see `fit_speeds`).

    Fitted stage by stage, as `crashctl.fit` fits a two-phase model to one
    test: the loading law jointly over every test's loading phase (0 to its
    t_m, crush and velocity), its parameters following laws of v0; then the
    unloading law jointly over every test's unloading phase (t_m to
    separation, crush and velocity), k_u and x_p following laws of v0 too,
    each test unloading from the maximum crush of the loading laws' model at
    its speed. A `SpeedFit` whose `laws` and `parameters` hold both stages'.

    Attributes
    ----------
    loading_fit : SpeedFit
        The loading law across speeds (window ``tm``, objective
        ``kinematics``), with its own evidence and statistics.
    unloading_statistics : GoodnessOfFit
        Of the joint unloading residual (crush and velocity scaled by their
        RMS per test).

    Notes
    -----
    `covariance` is block-diagonal: each stage's from its own residual, the
    unloading law's conditional on the loading laws (as the standard errors
    of a single two-phase fit are). Prediction intervals therefore leave out
    how the loading law's uncertainty moves the fitted unloading law.
    """

    loading_fit: SpeedFit = field(default=None, repr=False)
    unloading_statistics: object = field(default=None, repr=False)
    _unloading: object = field(default=None, repr=False)

    def _model(self, phi, v0, mass):
        n = self.loading_fit._phi.size
        law = self.loading_fit._model(phi[:n], v0, mass)
        layout = self._unloading["layout"]
        theta = layout.theta(phi[n:], [v0])[0][0, 0]
        if not np.isfinite(theta).all():
            bad = [k for k, q in zip(layout.names, theta) if not np.isfinite(q)]
            raise ModelError(f"the linear law of {', '.join(bad)} is not positive at "
                             f"{to_kmh(v0):.1f} km/h, outside the fitted speeds "
                             f"{to_kmh(self.speeds[0]):.1f}–{to_kmh(self.speeds[-1]):.1f} km/h")
        k_u, x_p = np.exp(theta)
        if len(self.speeds) == 1:
            # one test: the speed-independent model, whose crash scales with v0 (a linear
            # loading law's maximum crush does), keeps the permanent crush in proportion
            x_p = x_p * v0 / self.speeds[0]
        return TwoPhase(law, k_u=float(k_u), x_p=float(x_p))

    def model_at(self, v0, mass=None):
        """The two-phase model of the fitted laws at impact speed `v0`.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        mass : float, optional
            Mass [kg]; default the mean of the tests' masses.

        Returns
        -------
        TwoPhase

        Raises
        ------
        ModelError
            Also where the unloading laws leave no unloading at `v0` (a
            permanent crush at or beyond the maximum crush there, more
            energy returned than the loading law stores).
        """
        v0, mass = self._speed_and_mass(v0, mass)
        model = self._model(self._phi, v0, mass)
        # the unloading law is checked against the maximum crush at this speed
        model.switch(v0)
        return model

    def _fold(self, rest, laws):
        kins = [self._kinematics(j) for j in rest]
        return _fit_two_phase_speeds(self.model_class, kins, laws, v_ref=self.v_ref,
                                     criterion=self.criterion, mass_split=None,
                                     mass_tolerance=None,
                                     labels=[self.labels[j] for j in rest], prepare=False)

    def _baseline(self, near, v0, mass):
        # a linear loading law's crash scales with v0; the unloading law that scales with
        # it keeps k_u and the permanent crush in proportion to the maximum crush
        law = self.loading_fit._baseline(near, v0, mass)
        k_u, x_p = np.exp(self._unloading["singles"][near])
        return TwoPhase(law, k_u=float(k_u), x_p=float(x_p * v0 / self.speeds[near]))

    def _kinematics(self, i):
        return self.loading_fit._series.kins[i]

    def report(self):
        """A readable text report: each stage's laws and evidence, the fit at each test.

        Examples
        --------
        >>> import numpy as np
        >>> import crashctl as cc
        >>> t = np.arange(0.0, 0.25, 1e-4)
        >>> tests = [cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=3e6,
        ...                      x_p=0.03 * v).crash(v, t=t) for v in (10.0, 15.0)]
        >>> fit = fit_speeds("kelvin+unloading", tests, laws={"x_p": "power"})
        >>> print(fit.report().splitlines()[0])
        kelvin+unloading fitted to 2 tests at 36.0–54.0 km/h (v_ref = 44.1 km/h)
        """
        lo, hi = self.speed_range
        lines = [f"{self.name} fitted to {len(self.speeds)} test"
                 f"{'s' if len(self.speeds) != 1 else ''} at {to_kmh(lo):.1f}"
                 + (f"–{to_kmh(hi):.1f}" if hi > lo else "")
                 + f" km/h (v_ref = {to_kmh(self.v_ref):.1f} km/h)"]
        how = (f"chosen by {self.criterion.upper()}" if self.evidence else "given")
        loading = {k: v for k, v in self.laws.items() if k not in _UNLOADING_UNITS}
        unloading = {k: v for k, v in self.laws.items() if k in _UNLOADING_UNITS}
        lines.append(f"laws ({how}): loading {_laws_text(loading)}; unloading "
                     f"{_laws_text(unloading)}")
        lines.append("parameters:")
        for name, law in self.parameters.items():
            lines.append(f"  {name:>5} = {law}")
        st, lt, ut = self.statistics, self.loading_fit.statistics, self.unloading_statistics
        lines.append(f"loading (0 to t_m, crush and velocity scaled by their RMS): SSE = "
                     f"{lt.sse:.6g}, n = {lt.n}, {lt.p} unknowns")
        lines.append(f"unloading (t_m to separation, crush and velocity scaled by their RMS): "
                     f"SSE = {ut.sse:.6g}, n = {ut.n}, {ut.p} unknowns")
        lines.append(f"crush from impact to separation: R² = {st.rsquare:.6f}, RMSE = "
                     f"{st.rmse * 1e3:.4g} mm, n = {st.n}, {st.p} unknowns")
        lines.append(f"{'test':<14}{'v0 [km/h]':>10}{'mass [kg]':>10}{'RMSE [mm]':>10}"
                     + "".join(f"{_SHORT.get(k, k):>9}" for k in COMPARED))
        for label, v0, mass, res in zip(self.labels, self.speeds, self.masses, self.tests):
            lines.append(f"{label:<14}{to_kmh(v0):10.2f}{mass:10.0f}"
                         f"{res.statistics.rmse * 1e3:10.2f}"
                         + "".join(f"{_pct(res.metrics[k]['error_percent']):>9}" for k in COMPARED))
        if self.evidence:
            for stage in ("loading", "unloading"):
                rows = [r for r in self.evidence if r.get("stage") == stage]
                if not rows:
                    continue
                lines.append(f"evidence, {stage} ({self.criterion.upper()}, best first):")
                for row in rows[:8]:
                    lines.append(f"  {row['laws']:<40} k = {row['k']:2d}  SSE = {row['sse']:.4g}  "
                                 f"Δ = {row['delta']:8.2f}  weight = {row['weight']:.3f}")
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _fit_two_phase_speeds(spec, pulses, laws, *, v_ref, criterion, mass_split, mass_tolerance,
                          labels, prepare):
    """`fit_speeds` of a two-phase template `spec`: the loading stage, then the unloading one."""
    if not spec.is_template:
        raise FitError(f"cannot fit {spec!r} across speeds: it has its parameters; give the "
                       f"model family, {spec.name!r} or TwoPhase({type(spec.loading).__name__})")
    cls = spec.loading
    loading_laws, unloading_laws = _split_laws(laws)
    if not isinstance(pulses, (list, tuple)):
        pulses = [pulses]
    kins = [as_kinematics(p, prepare=prepare) for p in pulses]
    for i, kin in enumerate(kins):
        met = kin.metrics
        if not (np.isfinite(met.time_of_max_crush) and np.isfinite(met.separation_time)):
            raise FitError(f"test {i + 1}: a two-phase fit needs a test that stops and separates "
                           f"in its record (t_m = {1e3 * met.time_of_max_crush:.4g} ms, "
                           f"separation = {1e3 * met.separation_time:.4g} ms)")
    # the unloading request is checked before any fit is spent on a refusal
    _unloading_requests(unloading_laws, len(kins))
    series = _series(cls, kins, window="tm", objective="kinematics", weights=None,
                     mass_split=mass_split, prepare=False, mass_tolerance=mass_tolerance,
                     labels=labels, laws=loading_laws)
    if v_ref is None:
        v_ref = float(np.exp(np.mean(np.log(series.speeds))))
    loading = _fit_series(series, loading_laws, criterion, float(v_ref))
    speeds, masses = series.speeds, series.masses
    laws_at = [loading.model_at(v, m) for v, m in zip(speeds, masses)]
    try:
        stage = _UnloadingStage(series.kins, laws_at, speeds)
    except ModelError as exc:
        raise FitError(f"the loading laws leave no unloading phase: {exc}") from None
    singles = stage.singles()
    chosen, (layout, psi, sse, J), evidence_u, tie_note = _fit_unloading_series(
        stage, unloading_laws, criterion, float(v_ref), singles)
    cov_u = _covariance(J, sse, stage.n_residuals)
    unloading_params = _law_fits(layout, psi, cov_u, chosen, _UNLOADING_UNITS)
    nl = loading._phi.size
    Q = nl + psi.size
    cov = np.zeros((Q, Q))
    cov[:nl, :nl], cov[nl:, nl:] = loading.covariance, cov_u
    evidence_l = tuple({"stage": "loading", **row} for row in loading.evidence)
    notes = [f"loading: {n}" for n in loading.notes]
    notes += tie_note or []
    if not np.isfinite(cov_u).all() or np.linalg.cond(J.T @ J) > 1e14:
        notes.append("unloading: the joint Jacobian is singular: some law's unknowns are not "
                     "identified by these tests (standard errors unreliable)")
    fit = TwoPhaseSpeedFit(
        model_class=spec, laws={**loading.laws, **chosen},
        parameters={**loading.parameters, **unloading_params}, v_ref=loading.v_ref,
        speeds=loading.speeds, masses=loading.masses, labels=loading.labels, tests=(),
        statistics=None, covariance=cov, criterion=criterion,
        evidence=evidence_l + evidence_u, notes=tuple(notes), _phi=np.concatenate([loading._phi, psi]),
        _layout=None, _series=None, loading_fit=loading,
        unloading_statistics=GoodnessOfFit(sse, np.nan, np.nan,
                                           float(np.sqrt(sse / max(stage.n_residuals - psi.size, 1))),
                                           stage.n_residuals, psi.size),
        _unloading={"layout": layout, "psi": psi, "singles": singles})
    # each test's two-phase fit: the model at its speed, standard errors by the delta method
    tests, y, yhat = [], [], []
    thetas, D = layout.theta(psi, speeds)
    for i, (kin, v0, mass) in enumerate(zip(series.kins, speeds, masses)):
        try:
            model = fit.model_at(v0, mass)
        except ModelError as exc:
            raise FitError(f"the fitted laws leave no two-phase model at "
                           f"{to_kmh(v0):.1f} km/h: {exc}") from None
        cov_theta = D[0, i] @ cov_u @ D[0, i].T
        se_log = np.sqrt(np.clip(np.diag(cov_theta), 0, None))
        se = {**loading.tests[i].standard_errors,
              "k_u": float(model.k_u * se_log[0]), "x_p": float(model.x_p * se_log[1])}
        result = _two_phase_result(model, kin, loading.tests[i], se, Q)
        tests.append(result)
        sep = kin.metrics.separation_time
        inside = kin.time <= sep
        y.append(kin.crush[inside])
        yhat.append(result.response.crush[inside])
    statistics = goodness_of_fit(np.concatenate(y), np.concatenate(yhat), Q)
    return replace(fit, tests=tuple(tests), statistics=statistics)
