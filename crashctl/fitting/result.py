"""What a fit returns: goodness of fit, the metrics compared, the fitted model.

`GoodnessOfFit` holds MATLAB's ``gof`` statistics; `FitResult` the fitted
model with its standard errors, statistics, response, the metrics of
`crashctl.metrics.COMPARED` for test and model, and whatever the model
derives from itself (coefficients, constraints, dynamically equivalent
models, notes on degenerate limits). `_result` builds one at the optimum
of a `_Problem`.
"""

from dataclasses import dataclass, field
from html import escape as _escape

import numpy as np

from ..kinematics import _html_table, _number, require_pandas
from ..metrics import COMPARED, metric
from ..sweep import model_metrics
from .problem import _LOG_BOUNDS, _SIGNALS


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

    Parameters
    ----------
    y, yhat : array_like
        Data and model, sample by sample.
    p : int
        Number of fitted parameters.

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


def _gof(y, yhat, p):
    if np.ptp(y) == 0:
        return GoodnessOfFit(float(np.sum((y - yhat) ** 2)), np.nan, np.nan, np.nan, y.size, p)
    return goodness_of_fit(y, yhat, p)


def _contact_gof(kin, response, p):
    """Crush goodness of fit from impact to the test's separation (or the whole record)."""
    stop = kin.metrics.separation_time
    inside = kin.time <= (stop if np.isfinite(stop) else kin.time[-1])
    return _gof(kin.crush[inside], response.crush[inside], p)


def bound_notes(names, theta, bounds, values):
    """A note for each search variable that ended at (or next to) a bound of its search.

    A variable at its bound means the data did not decide it: the fit ran
    the model towards a limit (a stiffness to infinity, a permanent set to
    zero, ...), and the value is the bound's, not an estimate.

    Parameters
    ----------
    names : sequence of str
        The fitted quantities, one per search variable.
    theta : array_like
        The search variables at the optimum.
    bounds : (float, float)
        The search's lower and upper bound, the same for every variable.
    values : sequence of float
        The fitted quantities' values, for the notes.

    Returns
    -------
    list of str

    Examples
    --------
    >>> bound_notes(["k", "c"], [2.0, 30.0], (-30.0, 30.0), [7.4, 1e13])
    ['c ran to its search bound (1e+13)']
    """
    lo, hi = bounds
    return [f"{name} ran to its search bound ({value:.3g})"
            for name, q, value in zip(names, np.asarray(theta, float), values)
            if q <= lo + 1e-6 or q >= hi - 1e-6]


def _metric_errors(test_metrics, model_metrics):
    """For each compared metric: test, model and the model's error in percent of the test."""
    out = {}
    for key in COMPARED:
        a, b = getattr(test_metrics, key), model_metrics[key]
        err = 100 * (b - a) / abs(a) if np.isfinite(a) and np.isfinite(b) and a != 0 else np.nan
        out[key] = {"test": float(a), "model": float(b), "error_percent": float(err)}
    return out


# ---------------------------------------------------------------------------
# the result

#: the compared metrics' names in the report's narrow column (units and scale from the table)
_SHORT_LABELS = {"max_crush": "max crush", "time_of_max_crush": "time of max crush",
                 "rebound_velocity": "rebound velocity", "restitution": "restitution",
                 "peak_deceleration": "peak deceleration"}

@dataclass(frozen=True)
class FitResult:
    """A fitted model with its statistics, response and metrics (see `crashctl.fit`).

    Attributes
    ----------
    model : CrashModel or TwoPhase
        The fitted model (of the class asked for).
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
        The model's characteristic coefficients, where it has them
        (`CrashModel.coefficients`: (t, u, v) for a hybrid, (t, u, v, w)
        for two-mass).
    equivalents : dict
        Dynamically equivalent models by name, the fitted one included
        (`CrashModel.equivalents`: both hybrids of a hybrid fit), or empty.
    constraints : dict
        Conditions on the coefficients and whether they hold
        (`CrashModel.constraints`).
    notes : tuple of str
        Parameters at a search bound and degenerate limits.
    response : CrashResponse
        The model's crash response on the test's time base (t >= 0).
    test : Kinematics
        The test's kinematics (t >= 0).
    metrics : dict
        For each key of `crashctl.metrics.COMPARED`:
        ``{"test": ..., "model": ..., "error_percent": ...}``.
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
    equivalents: dict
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

    @property
    def hybrid1(self):
        """The equivalent hybrid 1 of a hybrid fit (None for other models)."""
        return self.equivalents.get("hybrid1")

    @property
    def hybrid2(self):
        """The equivalent hybrid 2 of a hybrid fit (None for other models)."""
        return self.equivalents.get("hybrid2")

    def report(self):
        """A readable text report: parameters, statistics, metrics.

        Examples
        --------
        >>> import crashctl as cc
        >>> result = cc.fit("kelvin", cc.Kelvin(k=6e5, c=2e4, m=1500.0).crash(15.0))
        >>> print(result.report().splitlines()[0])
        Kelvin fitted on 0.0000–0.1632 s (window 'end', objective crush 1)
        """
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
        if self.equivalents:
            lines.append("equivalent models: " + ", ".join(repr(m) for m in self.equivalents.values()))
        st = self.statistics
        lines.append(f"crush fit: SSE = {st.sse:.6g} m², R² = {st.rsquare:.6f}, adj. R² = "
                     f"{st.adjrsquare:.6f}, RMSE = {st.rmse * 1e3:.3f} mm, n = {st.n}")
        lines.append(f"{'metric':<22}{'test':>12}{'model':>12}{'error':>10}")
        for key in COMPARED:
            m = metric(key)
            row = self.metrics[key]
            err = row["error_percent"]
            label = _SHORT_LABELS[key] + (f" [{m.display_unit}]" if m.display_unit else "")
            lines.append(f"{label:<22}{m.display(row['test']):12.4g}{m.display(row['model']):12.4g}"
                         + (f"{err:9.1f}%" if np.isfinite(err) else f"{'—':>10}"))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def __repr__(self):
        units = {spec.name: spec.unit for spec in self.model.parameter_specs()}
        parts = []
        for k, v in self.parameters.items():
            se = self.standard_errors.get(k)
            unit = units.get(k, "")
            parts.append(f"{k} = {v:.4g}" + ("" if se is None else f" ± {se:.2g}")
                         + (f" {unit}" if unit else ""))
        st = self.statistics
        notes = f"; {len(self.notes)} note{'s' if len(self.notes) != 1 else ''}" if self.notes else ""
        return (f"FitResult({self.model.name}: {', '.join(parts)}; crush RMSE "
                f"{st.rmse * 1e3:.4g} mm, R² = {st.rsquare:.5f} over "
                f"{self.window[0] * 1e3:.4g}–{self.window[1] * 1e3:.4g} ms{notes})")

    def _repr_html_(self):
        st = self.statistics
        caption = (f"{self.model!r} fitted on {self.window[0] * 1e3:.4g}–{self.window[1] * 1e3:.4g} "
                   f"ms: crush RMSE {st.rmse * 1e3:.4g} mm, R² = {st.rsquare:.5f}, n = {st.n}")
        units = {spec.name: spec.unit for spec in self.model.parameter_specs()}
        params = [(k, _number(v, 6), "fixed" if self.standard_errors.get(k) is None else
                   _number(self.standard_errors[k], 3), units.get(k, ""))
                  for k, v in self.parameters.items()]
        rows = []
        for key in COMPARED:
            m, row = metric(key), self.metrics[key]
            err = row["error_percent"]
            rows.append((m.label, _number(row["test"], 4, m.factor), _number(row["model"], 4, m.factor),
                         "—" if not np.isfinite(err) else f"{err:+.1f} %", m.display_unit))
        notes = "".join(f"<p>Note: {_escape(n)}</p>" for n in self.notes)
        return (_html_table(caption, ("parameter", "value", "standard error", "unit"), params)
                + _html_table("Metrics", ("metric", "test", "model", "error", "unit"), rows) + notes)

    def to_pandas(self, table="parameters"):
        """One of the fit's tables as a `pandas.DataFrame` (SI units).

        Parameters
        ----------
        table : {'parameters', 'metrics', 'statistics'}, optional
            ``'parameters'``: value, standard error (NaN for a parameter the
            test fixes, such as a mass), unit and whether it was fitted, by
            parameter; ``'metrics'``: the compared metrics of test and model
            and the model's error in percent of the test, by metric key;
            ``'statistics'``: MATLAB's ``gof`` statistics of each signal over
            the fitted window, and of the crush from impact to the test's
            separation (``contact crush``), by signal.

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        ImportError
            If pandas is not installed.
        ValueError
            For another `table`.

        Examples
        --------
        >>> import crashctl as cc
        >>> result = cc.fit("kelvin", cc.Kelvin(k=6e5, c=2e4, m=1500.0).crash(15.0))
        >>> result.to_pandas()["value"].round().to_dict()
        {'k': 600000.0, 'c': 20000.0, 'm': 1500.0}
        >>> list(result.to_pandas("metrics").columns)
        ['label', 'unit', 'test', 'model', 'error [%]']
        """
        if table not in ("parameters", "metrics", "statistics"):
            raise ValueError(f"table must be 'parameters', 'metrics' or 'statistics', got {table!r}")
        pandas = require_pandas("to_pandas")
        if table == "parameters":
            units = {spec.name: spec.unit for spec in self.model.parameter_specs()}
            names = list(self.parameters)
            se = [self.standard_errors.get(k) for k in names]
            frame = pandas.DataFrame(
                {"value": [float(self.parameters[k]) for k in names],
                 "standard error": [np.nan if e is None else float(e) for e in se],
                 "unit": [units.get(k, "") for k in names],
                 "fitted": [e is not None for e in se]},
                index=pandas.Index(names, name="parameter"))
        elif table == "metrics":
            frame = pandas.DataFrame(
                {"label": [metric(k).label for k in COMPARED],
                 "unit": [metric(k).unit for k in COMPARED],
                 "test": [self.metrics[k]["test"] for k in COMPARED],
                 "model": [self.metrics[k]["model"] for k in COMPARED],
                 "error [%]": [self.metrics[k]["error_percent"] for k in COMPARED]},
                index=pandas.Index(list(COMPARED), name="metric"))
        else:
            stats = dict(self.statistics_by_signal)
            if self.contact_statistics is not None:
                stats["contact crush"] = self.contact_statistics
            units = {"crush": "m", "velocity": "m/s", "acceleration": "m/s²", "contact crush": "m"}
            frame = pandas.DataFrame(
                {"SSE": [g.sse for g in stats.values()],
                 "R²": [g.rsquare for g in stats.values()],
                 "adj. R²": [g.adjrsquare for g in stats.values()],
                 "RMSE": [g.rmse for g in stats.values()],
                 "unit": [units.get(k, "") for k in stats],
                 "n": [g.n for g in stats.values()]},
                index=pandas.Index(list(stats), name="signal"))
        return frame

    def as_dict(self):
        """JSON-ready summary (SI units)."""
        return {"model": self.model.name, "parameters": dict(self.parameters),
                "standard_errors": dict(self.standard_errors),
                "coefficients": None if self.coefficients is None else list(self.coefficients),
                "statistics": self.statistics.as_dict(),
                "window": list(self.window), "objective": dict(self.objective),
                "metrics": {"test": {k: self.metrics[k]["test"] for k in COMPARED},
                            "model": {k: self.metrics[k]["model"] for k in COMPARED}},
                "notes": list(self.notes)}


def _identifiability(model, se):
    """Standard errors and notes for a model whose response other parameter sets share.

    Where another set of the same model gives the same response
    (`CrashModel.equivalents`, e.g. the two-mass model's second set), the
    test cannot tell the sets apart: the parameters that differ between them
    get no standard error (NaN), and a note names the other set.
    """
    alternatives = [m for m in model.equivalents().values()
                    if type(m) is type(model) and m != model]
    if not alternatives:
        return se, []
    differ = {k for alt in alternatives for k, v in alt.parameters.items()
              if not np.isclose(v, model.parameters[k], rtol=1e-6)}
    se = {k: (np.nan if k in differ and v is not None else v) for k, v in se.items()}
    return se, [f"not identified: {alt!r} gives the same response, so the test cannot tell it "
                f"from the fitted set; {', '.join(sorted(differ))} have no standard errors"
                for alt in alternatives]


def _result(problem, theta, cost, normal, kin, seg, window, rule, weights, n_starts, iterations):
    """The FitResult at the optimum theta of `problem`, with its cost and J J^T there."""
    params = problem.physical(theta)
    model = problem.cls(**params)
    n_res, p = problem.data.size, theta.size
    sigma2 = float(cost) / max(n_res - p, 1)
    try:
        cov = np.linalg.inv(normal) * sigma2
        se_theta = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se_theta = np.full(p, np.nan)
    se = problem.standard_errors(params, se_theta)
    notes = bound_notes(problem.names, theta, _LOG_BOUNDS,
                        [params.get(name, np.nan) for name in problem.names])
    notes += model.fit_notes()
    se, unidentified = _identifiability(model, se)
    notes += unidentified

    response = model.crash(problem.v0, t=kin.time)
    inside = (kin.time >= seg.time[0]) & (kin.time <= seg.time[-1])
    stats = {s: _gof(getattr(seg, s), getattr(response, s)[inside], p) for s in _SIGNALS}
    # the model's events on its exact expansion, also when they fall after
    # the end of the test's record
    model_m = model_metrics(model, problem.v0)
    if not np.isfinite(model_m["separation_time"]):
        met = model.crash(problem.v0).metrics
        model_m = {key: getattr(met, key) for key in COMPARED}
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     contact_statistics=_contact_gof(kin, response, p),
                     statistics_by_signal=stats, window=tuple(window), window_rule=rule,
                     objective=dict(weights), coefficients=model.coefficients,
                     equivalents=dict(model.equivalents()), constraints=model.constraints,
                     notes=tuple(notes), response=response, test=kin,
                     metrics=_metric_errors(kin.metrics, model_m), starts=n_starts,
                     iterations=iterations)
