"""What a fit returns: goodness of fit, the metrics compared, the fitted model.

`GoodnessOfFit` holds MATLAB's ``gof`` statistics and the information
criteria of a least-squares fit; `FitResult` the fitted
model with its standard errors, statistics, response, the metrics of
`crashctl.metrics.COMPARED` for test and model, and whatever the model
derives from itself (coefficients, constraints, dynamically equivalent
models, notes on degenerate limits). `_result` builds one at the optimum
of a `_Problem`.
"""

from dataclasses import dataclass, field
from html import escape as _escape

import numpy as np

from .. import modal
from ..errors import FitError
from ..filters import cfc_bandwidth, cfc_filter_from_rest
from ..kinematics import _html_table, _number, require_pandas
from ..metrics import COMPARED, metric
from ..sweep import model_metrics
from ..units import G0
from .problem import _LOG_BOUNDS, _SIGNALS, UNITS

#: the information criteria of `GoodnessOfFit.criterion` and `crashctl.compare`
CRITERIA = ("aic", "aicc", "bic")


# ---------------------------------------------------------------------------
# statistics

def information_criterion(sse, n, k, criterion="bic", n_eff=None):
    """An information criterion of a least-squares fit (Gaussian residuals).

    With the residuals' variance estimated as SSE/n, −2 log L is
    n log(SSE/n) up to a constant that cancels between models fitted to the
    same samples, so that

    - AIC = n log(SSE/n) + 2k,
    - AICc = AIC + 2k(k + 1)/(n − k − 1) (infinite where n <= k + 1),
    - BIC = n log(SSE/n) + k log n,

    k the number of free parameters and n the number of samples. Where the
    residuals are correlated, `n_eff` independent samples carry the
    evidence of the n: the log-likelihood of n_eff samples of the same mean
    square, n_eff log(SSE/n), with n_eff in the penalties too. Only
    differences between models fitted to the same samples mean anything.

    Parameters
    ----------
    sse : float
        Sum of squared residuals.
    n : int
        Number of samples.
    k : int
        Number of free parameters.
    criterion : {'aic', 'aicc', 'bic'}, optional
    n_eff : float, optional
        Effective number of independent samples (default n).

    Returns
    -------
    float

    Examples
    --------
    >>> round(information_criterion(2.0, 100, 3, "aic"), 3)
    -385.202
    >>> round(information_criterion(2.0, 100, 3, "bic", n_eff=20), 3)
    -69.253
    """
    if criterion not in CRITERIA:
        raise FitError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)}")
    n_eff = float(n) if n_eff is None else float(n_eff)
    # an exact fit: the criteria tie at the floor, and the fewer parameters win
    loglik = n_eff * np.log(max(float(sse), 1e-300) / n)
    if criterion == "bic":
        return float(loglik + k * np.log(n_eff))
    aic = loglik + 2 * k
    if criterion == "aic":
        return float(aic)
    dof = n_eff - k - 1
    return float(aic + 2 * k * (k + 1) / dof) if dof > 0 else np.inf


def effective_samples(n, dt, cfc):
    """The number of independent samples among `n` of a test filtered at class `cfc`.

    A channel filtered at CFC has no content above its bandwidth F_H
    (`crashctl.filters.cfc_bandwidth`, 100 Hz for CFC 60), and a record of
    duration T = n dt of such a signal holds 2 F_H T independent samples
    (Nyquist): n_eff = min(n, 2 F_H n dt). An unfiltered test (`cfc`
    None) or one without a uniform step (`dt` None) counts every sample.

    Parameters
    ----------
    n : int
        Samples in the span.
    dt : float or None
        Sample interval [s].
    cfc : float or None
        Filter class of the test.

    Returns
    -------
    float

    Examples
    --------
    >>> effective_samples(3000, 1e-4, 60), effective_samples(3000, 1e-4, None)
    (60.0, 3000.0)
    """
    if cfc is None or dt is None:
        return float(n)
    return float(n * min(1.0, 2.0 * cfc_bandwidth(cfc) * float(dt)))


@dataclass(frozen=True)
class GoodnessOfFit:
    """Goodness of fit with MATLAB's ``gof`` definitions (DESIGN §6) and information criteria.

    Attributes
    ----------
    sse : float
        Σ (y − ŷ)².
    rsquare : float
        1 − SSE/SST.
    adjrsquare : float
        Adjusted R², 1 − SSE (n − 1) / (SST (n − p)).
    rmse : float
        √(SSE / (n − p)).
    n : int
        Number of samples.
    p : int
        Number of fitted parameters.
    n_eff : float
        Effective number of independent samples among the n
        (`effective_samples`: 2 F_H T for a test filtered at a CFC class
        of bandwidth F_H over a span T); NaN where not known.
    aic, aicc, bic : float
        Akaike's criterion n log(SSE/n) + 2p, its small-sample correction
        AIC + 2p(p + 1)/(n − p − 1), and Schwarz's Bayesian criterion
        n log(SSE/n) + p log n, over the n samples
        (`information_criterion`). A crash fit's residuals are strongly
        correlated, so these take every sample for independent evidence;
        `criterion` with ``effective=True`` counts n_eff instead, as
        `crashctl.compare` does.
    """

    sse: float
    rsquare: float
    adjrsquare: float
    rmse: float
    n: int
    p: int
    n_eff: float = np.nan

    @property
    def aic(self):
        return self.criterion("aic", effective=False)

    @property
    def aicc(self):
        return self.criterion("aicc", effective=False)

    @property
    def bic(self):
        return self.criterion("bic", effective=False)

    def criterion(self, name="bic", effective=True):
        """The information criterion `name` of the fit (`information_criterion`).

        Parameters
        ----------
        name : {'aic', 'aicc', 'bic'}, optional
        effective : bool, optional
            Count the effective samples `n_eff` (where known) rather than
            every sample (default True).

        Examples
        --------
        >>> g = GoodnessOfFit(2.0, 0.9, 0.89, 0.14, 100, 3, n_eff=20.0)
        >>> round(g.criterion("bic"), 3), round(g.criterion("bic", effective=False), 3)
        (-69.253, -377.387)
        """
        n_eff = self.n_eff if effective and np.isfinite(self.n_eff) else None
        return information_criterion(self.sse, self.n, self.p, name, n_eff=n_eff)

    def as_dict(self):
        """The statistics as a dict (JSON-ready; NaN where a value does not exist)."""
        return {"sse": self.sse, "rsquare": self.rsquare, "adjrsquare": self.adjrsquare,
                "rmse": self.rmse, "n": self.n, "p": self.p, "aic": self.aic,
                "aicc": self.aicc, "bic": self.bic, "n_eff": float(self.n_eff)}


def goodness_of_fit(y, yhat, p, n_eff=np.nan):
    """`GoodnessOfFit` of a model `yhat` with `p` fitted parameters to data `y`.

    Parameters
    ----------
    y, yhat : array_like
        Data and model, sample by sample.
    p : int
        Number of fitted parameters.
    n_eff : float, optional
        Effective number of independent samples (`effective_samples`);
        unknown (NaN) by default.

    Examples
    --------
    >>> g = goodness_of_fit([1.0, 2.0, 3.0, 4.0], [1.1, 1.9, 3.2, 3.9], p=1)
    >>> round(g.sse, 4), round(g.rsquare, 4), round(g.rmse, 4), round(g.aic, 4)
    (0.07, 0.986, 0.1528, -14.1822)
    """
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    n = y.size
    sse = float(np.sum((y - yhat) ** 2))
    sst = float(np.sum((y - y.mean()) ** 2))
    dof = n - p
    return GoodnessOfFit(sse=sse, rsquare=1 - sse / sst, adjrsquare=1 - sse * (n - 1) / (sst * dof),
                         rmse=float(np.sqrt(sse / dof)), n=n, p=p, n_eff=float(n_eff))


def _gof(y, yhat, p, n_eff=np.nan):
    if np.ptp(y) == 0:
        return GoodnessOfFit(float(np.sum((y - yhat) ** 2)), np.nan, np.nan, np.nan, y.size, p,
                             float(n_eff))
    return goodness_of_fit(y, yhat, p, n_eff)


def contact_span(kin):
    """The samples from impact to the test's separation (the whole record if it has none)."""
    stop = kin.metrics.separation_time
    return kin.time <= (stop if np.isfinite(stop) else kin.time[-1])


def _contact_gof(kin, response, p, cfc=None):
    """Crush goodness of fit from impact to the test's separation (or the whole record)."""
    inside = contact_span(kin)
    n_eff = effective_samples(int(inside.sum()), modal._uniform_step(kin.time), cfc)
    return _gof(kin.crush[inside], response.crush[inside], p, n_eff)


def filtered_acceleration(response, cfc):
    """The model's acceleration filtered like a test's at class `cfc` (None: as it is).

    The response is taken to start at impact, its acceleration zero before
    (`crashctl.filters.cfc_filter_from_rest`).

    Parameters
    ----------
    response : Kinematics
        A model's response on a uniform time base from impact on.
    cfc : float or None
        The test's filter class.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> import crashctl as cc
    >>> r = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    >>> a = filtered_acceleration(r, 60)
    >>> round(float(r.acceleration[0]) / cc.G0, 2), round(float(a[0]) / cc.G0, 2)
    (-20.39, -10.53)
    """
    if cfc is None:
        return response.acceleration
    dt = modal._uniform_step(response.time)
    if dt is None:
        raise FitError(f"a model's acceleration is filtered like the test's (CFC {cfc:g}) only on "
                       "uniformly sampled times; the response's are not evenly spaced")
    return cfc_filter_from_rest(response.acceleration, dt, cfc)


def measured_model_signal(response, measured):
    """The model's counterpart of a further measured signal, as the fit compared it.

    The response's ``barrier_force`` for the force, its output of the
    channel's name otherwise, filtered with the record's class where it has
    one (as if zero before impact).

    Parameters
    ----------
    response : CrashResponse
        On a uniform time base from impact on (where the record is filtered).
    measured : crashctl.fitting.problem.Measured

    Returns
    -------
    ndarray
    """
    if measured.kind == "force":
        values = response.barrier_force
    else:
        values = response.outputs[list(response.output_labels).index(measured.name)]
    if measured.cfc is None:
        return values
    dt = modal._uniform_step(response.time)
    if dt is None:
        raise FitError(f"the model's {measured.name} is filtered like the measured one (CFC "
                       f"{measured.cfc:g}) only on uniformly sampled times")
    return cfc_filter_from_rest(values, dt, measured.cfc)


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
    bounds : (float, float) or (array_like, array_like)
        The search's lower and upper bound, the same for every variable or
        one per variable.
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
    theta = np.asarray(theta, float)
    lo, hi = (np.broadcast_to(np.asarray(b, float), theta.shape) for b in bounds)
    return [f"{name} ran to its search bound ({value:.3g})"
            for name, q, a, b, value in zip(names, theta, lo, hi, values)
            if q <= a + 1e-6 or q >= b - 1e-6]


#: a standard error above this fraction of its parameter's value: the data do not determine it
_UNDETERMINED = 1.0


def determination_notes(names, values, errors, skip=()):
    """A note for each fitted parameter whose standard error exceeds its value.

    Such a parameter is not determined by the data: any value within a
    factor of e or so fits as well (typically a fit running towards a
    limit of the model without reaching its search bound, or two
    parameters that trade off against each other).

    Parameters
    ----------
    names : sequence of str
        The fitted parameters.
    values, errors : dict
        Their values and standard errors (None or NaN: no standard error).
    skip : collection of str
        Parameters already explained (at a search bound, or shared with an
        equivalent set).

    Returns
    -------
    list of str

    Examples
    --------
    >>> determination_notes(["k1", "k2"], {"k1": 1e5, "k2": 3e9}, {"k1": 6e2, "k2": 3.2e9})
    ['not determined by the data: k2 = 3e+09 ± 3.2e+09 (107 % of its value)']
    """
    notes = []
    for name in names:
        value, se = values.get(name), errors.get(name)
        if name in skip or value is None or se is None or not np.isfinite(se) or value == 0:
            continue
        if se > _UNDETERMINED * abs(value):
            notes.append(f"not determined by the data: {name} = {value:.3g} ± {se:.2g} "
                         f"({100 * se / abs(value):.3g} % of its value)")
    return notes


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
                 "peak_deceleration": "peak deceleration",
                 "time_of_peak_deceleration": "time of peak decel."}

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
        Of the crush over the window (MATLAB definitions, information
        criteria).
    statistics_by_signal : dict
        GoodnessOfFit of crush, velocity and acceleration over the window,
        and of each further measured signal fitted (``"force"``, channels
        such as ``"a1"``), each in its own unit (`signal_units`: RMSE in m,
        m/s, m/s², N); the acceleration's is that of the model's
        acceleration filtered like the test's (`filter_class`), a further
        signal's that of the model's filtered like its record.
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
    signal_units : dict
        The SI unit of each signal of `statistics_by_signal`.
    filter_class : float or None
        The CFC class of the test's acceleration, with which the model's
        acceleration was filtered before it was compared (in the objective,
        where it weighs the acceleration, and in the statistics); None
        where the test records no class, and the model's exact acceleration
        was compared.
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
    filter_class: float | None = None
    signal_units: dict = field(default_factory=dict)

    @property
    def name(self):
        return self.model.name

    @property
    def compared_acceleration(self):
        """The model's acceleration as it was compared with the test's [m/s²].

        Filtered with the test's class (`filter_class`) as if zero before
        impact, or the exact acceleration where the test has no class.
        """
        return filtered_acceleration(self.response, self.filter_class)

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
        lines.append(f"information criteria (k = {st.p}, n = {st.n}): AIC = {st.aic:.6g}, "
                     f"AICc = {st.aicc:.6g}, BIC = {st.bic:.6g}")
        if np.isfinite(st.n_eff) and st.n_eff < st.n:
            lines.append(f"  with n_eff = {st.n_eff:.4g} independent samples (CFC "
                         f"{self.filter_class:g} bandwidth): AIC = {st.criterion('aic'):.6g}, "
                         f"AICc = {st.criterion('aicc'):.6g}, BIC = {st.criterion('bic'):.6g}")
        acc = self.statistics_by_signal.get("acceleration")
        if acc is not None and np.isfinite(acc.rmse):
            how = ("the model's filtered at CFC " f"{self.filter_class:g} like the test's"
                   if self.filter_class is not None else "the model's exact")
            lines.append(f"acceleration: RMSE = {acc.rmse / G0:.4g} g, R² = {acc.rsquare:.5f} "
                         f"({how})")
        for name, g in self.statistics_by_signal.items():
            if name in _SIGNALS or not np.isfinite(g.rmse):
                continue
            unit = self.signal_units.get(name, "")
            scale, shown = (1e3, "kN") if unit == "N" else (G0, "g") if unit == "m/s²" else (1.0, unit)
            lines.append(f"{name}: RMSE = {g.rmse / scale:.4g} {shown}, R² = {g.rsquare:.5f}")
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
            separation (``contact crush``), by signal, with the number of
            fitted parameters ``k``, the information criteria over the n
            samples and the effective sample count ``n_eff``.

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
            units = {"crush": "m", "velocity": "m/s", "acceleration": "m/s²", "contact crush": "m",
                     **self.signal_units}
            frame = pandas.DataFrame(
                {"SSE": [g.sse for g in stats.values()],
                 "R²": [g.rsquare for g in stats.values()],
                 "adj. R²": [g.adjrsquare for g in stats.values()],
                 "RMSE": [g.rmse for g in stats.values()],
                 "unit": [units.get(k, "") for k in stats],
                 "n": [g.n for g in stats.values()],
                 "k": [g.p for g in stats.values()],
                 "AIC": [g.aic for g in stats.values()],
                 "AICc": [g.aicc for g in stats.values()],
                 "BIC": [g.bic for g in stats.values()],
                 "n_eff": [g.n_eff for g in stats.values()]},
                index=pandas.Index(list(stats), name="signal"))
        return frame

    def as_dict(self):
        """JSON-ready summary (SI units)."""
        return {"model": self.model.name, "parameters": dict(self.parameters),
                "standard_errors": dict(self.standard_errors),
                "coefficients": None if self.coefficients is None else list(self.coefficients),
                "statistics": self.statistics.as_dict(),
                "window": list(self.window), "objective": dict(self.objective),
                "filter_class": self.filter_class,
                "metrics": {"test": {k: self.metrics[k]["test"] for k in COMPARED},
                            "model": {k: self.metrics[k]["model"] for k in COMPARED}},
                "notes": list(self.notes)}


def _identifiability(model, se, problem=None):
    """Standard errors and notes for a model whose response other parameter sets share.

    Where another set of the same model gives the same response
    (`CrashModel.equivalents`, e.g. the two-mass model's second set), the
    test cannot tell the sets apart: the parameters that differ between them
    get no standard error (NaN), and a note names the other set.
    """
    alternatives = [m for m in model.equivalents().values()
                    if type(m) is type(model) and m != model]
    measured = getattr(problem, "measured", ())
    if measured:
        # a further signal (the barrier force, m1's motion) may tell the sets apart
        mine = model.crash(problem.v0, t=problem.t)
        alternatives = [alt for alt in alternatives
                        if all(np.allclose(measured_model_signal(alt.crash(problem.v0, t=problem.t), m),
                                           measured_model_signal(mine, m), rtol=1e-6,
                                           atol=1e-9 * np.abs(m.values).max())
                               for m in measured)]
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
    lower = getattr(problem, "lower", _LOG_BOUNDS[0])
    upper = getattr(problem, "upper", _LOG_BOUNDS[1])
    # a mass split is reported by the first mass it gives
    split = getattr(problem, "split_name", None)
    shown = [problem.masses[0] if name == split else name for name in problem.names]
    notes = bound_notes(shown, theta, (lower, upper), [params.get(name, np.nan) for name in shown])
    at_bound = {n.split(" ran to")[0] for n in notes}
    notes += model.fit_notes()
    se, unidentified = _identifiability(model, se, problem)
    notes += unidentified
    notes += determination_notes(shown, params, se, skip=at_bound)

    response = model.crash(problem.v0, t=kin.time)
    inside = (kin.time >= seg.time[0]) & (kin.time <= seg.time[-1])
    # the test's acceleration is filtered: the model's is compared after the same filter
    cfc = getattr(problem, "test_cfc", None)
    if cfc is not None and modal._uniform_step(kin.time) is None:
        cfc = None
    model_signals = {"crush": response.crush, "velocity": response.velocity,
                     "acceleration": filtered_acceleration(response, cfc)}
    n_eff = effective_samples(int(inside.sum()), modal._uniform_step(kin.time), cfc)
    stats = {s: _gof(getattr(seg, s), model_signals[s][inside], p, n_eff) for s in _SIGNALS}
    units = {s: UNITS[s] for s in _SIGNALS}
    for m in getattr(problem, "measured", ()):
        # in the measured signal's own unit, the model's after the record's filter
        stats[m.name] = _gof(m.values, measured_model_signal(response, m)[inside], p,
                             effective_samples(int(inside.sum()), modal._uniform_step(kin.time),
                                               m.cfc))
        units[m.name] = m.unit
    # the model's events on its exact expansion, also when they fall after
    # the end of the test's record
    model_m = model_metrics(model, problem.v0)
    if not np.isfinite(model_m["separation_time"]):
        met = model.crash(problem.v0).metrics
        model_m = {key: getattr(met, key) for key in COMPARED}
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     contact_statistics=_contact_gof(kin, response, p, cfc), filter_class=cfc,
                     statistics_by_signal=stats, window=tuple(window), window_rule=rule,
                     objective=dict(weights), coefficients=model.coefficients,
                     equivalents=dict(model.equivalents()), constraints=model.constraints,
                     notes=tuple(notes), response=response, test=kin,
                     metrics=_metric_errors(kin.metrics, model_m), starts=n_starts,
                     iterations=iterations, signal_units=units)
