"""Fit several models to one test and rank them.

The models a comparison fits by default come from the registry: every
registered model that takes part in comparisons on its own
(`CrashModel.in_compare`), in registration order, then the two-phase model
of every model compared as a loading law (`CrashModel.compare_two_phase`):
the linear Kelvin and hybrids, and the staged and power-law laws. Those
are compared with unloading only: a single-phase fit of a nonlinear law
over the whole record is slow (seconds for an integrated law), and an
elastic law misses a real car's rebound anyway.

A comparison can also record the models that could not be fitted
(``failures="record"``), each with the reason, so that one model that fails
on a test does not cost the others' fits.

Models are ranked by an information criterion of the crush from impact to
the test's separation, the span every model (single- or two-phase) is held
against, so that a model with more parameters ranks higher only where the
test carries the evidence for them. A crash fit's residuals are strongly
correlated, and the criteria count the test's independent samples, not its
samples (see `compare`).
"""

from dataclasses import dataclass

import numpy as np

from .. import modal
from ..errors import CrashctlError, FitError, ModelError
from ..kinematics import _html_table, require_pandas
from ..metrics import COMPARED
from ..models import MODELS, TwoPhase
from ..models.registry import resolve, spec_name
from .problem import filter_class
from .result import CRITERIA, contact_span, effective_samples, information_criterion

#: the metrics of `Comparison.table`, with their column headings and widths
_TABLE = (("max_crush", "C err", 8), ("time_of_max_crush", "t_m err", 9),
          ("rebound_velocity", "v′ err", 8), ("peak_deceleration", "peak err", 9),
          ("time_of_peak_deceleration", "t_peak err", 11))
#: the compared metrics' short names, for the columns of `Comparison.to_pandas`
_SYMBOLS = {"max_crush": "C", "time_of_max_crush": "t_m", "rebound_velocity": "v′",
            "restitution": "e", "peak_deceleration": "peak deceleration",
            "time_of_peak_deceleration": "t_peak"}
#: the criteria's names in tables
_CRITERION_NAMES = {"aic": "AIC", "aicc": "AICc", "bic": "BIC"}
#: the default criterion of `compare`
DEFAULT_CRITERION = "bic"


def _default_models():
    classes = MODELS.all_models().values()
    return (tuple(cls.name for cls in classes if cls.in_compare)
            + tuple(TwoPhase(cls).name for cls in classes if cls.compare_two_phase))


#: the models `compare` fits by default (names), from the registry
DEFAULT_MODELS = _default_models()


@dataclass(frozen=True)
class FitFailure:
    """A model a comparison could not fit, and why.

    Attributes
    ----------
    name : str
        The model's name.
    reason : str
        Why, as a sentence.
    """

    name: str
    reason: str

    def as_dict(self):
        """``{"model": name, "reason": reason}``."""
        return {"model": self.name, "reason": self.reason}


def _reason(exc):
    """Why a fit failed, as a sentence: the message of an error raised on purpose."""
    if isinstance(exc, CrashctlError):
        text = str(exc)
    else:
        # not raised on purpose: the type says more than the message alone
        text = f"the fit failed unexpectedly ({type(exc).__name__}: {exc})"
    return text if text.endswith(".") else text + "."


@dataclass(frozen=True)
class Comparison:
    """Fits of several models to one test, ranked by an information criterion of the contact crush.

    Index it by any model specification (``comparison["hybrid-1"]``,
    ``comparison[cc.TwoPhase(cc.Kelvin)]``); iterating gives the fits, best
    first.

    Attributes
    ----------
    results : tuple of FitResult
        The fits, best first.
    failures : tuple of FitFailure
        The models that could not be fitted, in the order they were asked
        for (only when `compare` recorded failures).
    criterion : {'bic', 'aicc', 'aic'} or None
        The criterion that ranks the fits (see `compare`); None: ranked by
        the contact RMSE alone.
    n_eff : float
        The test's effective number of independent samples from impact to
        separation, which the criterion counts (NaN when no model was fitted).
    scores : tuple of float
        The criterion of each fit, in the order of `results` (empty without
        a criterion).
    """

    results: tuple
    failures: tuple = ()
    criterion: str | None = None
    n_eff: float = np.nan
    scores: tuple = ()

    def __iter__(self):
        return iter(self.results)

    def __len__(self):
        return len(self.results)

    def __getitem__(self, name):
        fits = {r.name: r for r in self.results}
        try:
            return fits[spec_name(name)]
        except (KeyError, ModelError):
            raise KeyError(f"no fit of {name!r}; have {', '.join(fits)}") from None

    @property
    def best(self):
        """The fit the criterion picks (None when no model could be fitted).

        The lowest criterion; without a criterion, the lowest contact RMSE.
        """
        return self.results[0] if self.results else None

    @property
    def deltas(self):
        """Each fit's criterion less the best's (ΔIC), in the order of `results`.

        Examples
        --------
        >>> import crashctl as cc
        >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
        >>> ranking = cc.compare(test, models=("spring-mass", "kelvin"))
        >>> ranking.deltas[0], ranking.deltas[1] > 100
        (0.0, True)
        """
        if not self.scores:
            return ()
        return tuple(float(s - self.scores[0]) for s in self.scores)

    def rows(self):
        """One dict per fitted model: statistics, the criterion and ΔIC, metric errors.

        ``k`` is the number of fitted parameters, ``criterion`` the
        criterion's value and ``delta`` its difference from the best's (NaN
        without a criterion).
        """
        out = []
        deltas = self.deltas or (np.nan,) * len(self.results)
        scores = self.scores or (np.nan,) * len(self.results)
        for rank, (r, score, delta) in enumerate(zip(self.results, scores, deltas), 1):
            row = {"rank": rank, "model": r.name, **r.statistics.as_dict(),
                   "contact_rmse": r.contact_statistics.rmse, "k": r.contact_statistics.p,
                   "criterion": score, "delta": delta}
            row.update({f"{k}_error_percent": r.metrics[k]["error_percent"] for k in COMPARED})
            row.update({f"model_{k}": r.metrics[k]["model"] for k in
                        ("peak_deceleration", "time_of_peak_deceleration")})
            out.append(row)
        return out

    def _criterion_heading(self):
        return _CRITERION_NAMES.get(self.criterion, "IC")

    def table(self):
        """The ranking as text: fit, criterion and ΔIC, metric errors.

        Examples
        --------
        >>> import crashctl as cc
        >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
        >>> print(cc.compare(test, models=("kelvin",)).table().splitlines()[0])
        rank  model              k  contact RMSE [mm]        R²         BIC   ΔBIC   C err  t_m err  v′ err peak err t_peak err
        """
        name = self._criterion_heading()
        head = (f"{'rank':>4}  {'model':<17}{'k':>3}{'contact RMSE [mm]':>19}{'R²':>10}"
                f"{name:>12}{'Δ' + name:>7}"
                + "".join(f"{heading:>{width}}" for _, heading, width in _TABLE))
        lines = [head]
        for row in self.rows():
            errs = [(row[f"{k}_error_percent"], width) for k, _, width in _TABLE]
            ic = (f"{row['criterion']:12.1f}{row['delta']:7.1f}" if np.isfinite(row["criterion"])
                  else f"{'—':>12}{'—':>7}")
            lines.append(f"{row['rank']:>4}  {row['model']:<17}{row['k']:>3}"
                         f"{row['contact_rmse'] * 1e3:19.2f}{row['rsquare']:10.5f}{ic}" + "".join(
                             f"{e:{w - 1}.1f}%" if np.isfinite(e) else f"{'—':>{w}}"
                             for e, w in errs))
        for failure in self.failures:
            lines.append(f"{'—':>4}  {failure.name:<17}not fitted: {failure.reason}")
        if self.criterion is not None and np.isfinite(self.n_eff):
            lines.append(f"ranked by {name} of the crush from impact to separation, counting "
                         f"n_eff = {self.n_eff:.4g} independent samples")
        return "\n".join(lines)

    def to_pandas(self):
        """The ranking as a `pandas.DataFrame`, one row per model, best first (SI units).

        Columns ``rank``, contact RMSE, the crush's RMSE, R² and adj. R² over
        the fitted window, SSE, n, the number of fitted parameters ``k``, the
        criterion of the ranking and its difference from the best
        (``BIC``, ``ΔBIC``, ..., over the contact crush with the test's
        effective samples), each compared metric's error in percent of the
        test, and ``failure``: empty for a fit, the reason for a model that
        could not be fitted (whose other columns are missing values).

        Returns
        -------
        pandas.DataFrame
            Indexed by model name.

        Raises
        ------
        ImportError
            If pandas is not installed.

        Examples
        --------
        >>> import crashctl as cc
        >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
        >>> df = cc.compare(test, models=("spring-mass", "kelvin")).to_pandas()
        >>> df.index.tolist(), df["rank"].tolist()
        (['kelvin', 'spring-mass'], [1, 2])
        >>> df.columns[1]
        'contact RMSE [m]'
        """
        pandas = require_pandas("to_pandas")
        rows = self.rows()
        data = {"rank": pandas.array([r["rank"] for r in rows] + [None] * len(self.failures),
                                     dtype="Int64")}
        nan = [np.nan] * len(self.failures)
        for column, key in (("contact RMSE [m]", "contact_rmse"), ("RMSE [m]", "rmse"),
                            ("R²", "rsquare"), ("adj. R²", "adjrsquare"), ("SSE [m²]", "sse")):
            data[column] = [r[key] for r in rows] + nan
        data["n"] = pandas.array([r["n"] for r in rows] + [None] * len(self.failures), dtype="Int64")
        data["k"] = pandas.array([r["k"] for r in rows] + [None] * len(self.failures), dtype="Int64")
        name = self._criterion_heading()
        data[name] = [r["criterion"] for r in rows] + nan
        data["Δ" + name] = [r["delta"] for r in rows] + nan
        for key in COMPARED:
            data[f"{_SYMBOLS[key]} error [%]"] = [r[f"{key}_error_percent"] for r in rows] + nan
        data["failure"] = [""] * len(rows) + [f.reason for f in self.failures]
        names = [r["model"] for r in rows] + [f.name for f in self.failures]
        return pandas.DataFrame(data, index=pandas.Index(names, name="model"))

    def __repr__(self):
        if self.scores:
            name = self._criterion_heading()
            fits = ", ".join(f"{r.name} Δ{name} {d:.3g}" for r, d in zip(self.results, self.deltas))
            how = f"by {name}"
        else:
            fits = ", ".join(f"{r.name} {r.contact_statistics.rmse * 1e3:.3g} mm" for r in self.results)
            how = "by contact RMSE"
        text = (f"Comparison({len(self.results)} fit{'s' if len(self.results) != 1 else ''}"
                + (f", best first {how}: {fits}" if fits else ""))
        if self.failures:
            text += "; not fitted: " + ", ".join(f.name for f in self.failures)
        return text + ")"

    def _repr_html_(self):
        name = self._criterion_heading()
        head = ("rank", "model", "k", "contact RMSE [mm]", "R²", name, "Δ" + name,
                *(h for _, h, _ in _TABLE))
        rows = []
        for row in self.rows():
            errs = [row[f"{k}_error_percent"] for k, _, _ in _TABLE]
            ic = ((f"{row['criterion']:.1f}", f"{row['delta']:.1f}")
                  if np.isfinite(row["criterion"]) else ("—", "—"))
            rows.append((row["rank"], row["model"], row["k"], f"{row['contact_rmse'] * 1e3:.2f}",
                         f"{row['rsquare']:.5f}", *ic,
                         *(f"{e:+.1f} %" if np.isfinite(e) else "—" for e in errs)))
        for failure in self.failures:
            rows.append(("—", failure.name, "", f"not fitted: {failure.reason}", "",
                         *([""] * (len(_TABLE) + 2))))
        caption = (f"Fits ranked by the {name} of the crush from impact to the test's separation "
                   f"(n_eff = {self.n_eff:.4g})" if self.scores else
                   "Fits ranked by the crush RMSE from impact to the test's separation")
        return _html_table(caption, head, rows)


def compare(data, models=DEFAULT_MODELS, *, failures="raise", criterion=DEFAULT_CRITERION,
            cfc=None, **options):
    """Fit several models to one test and rank them by an information criterion.

    Every model is ranked on the same span, the crush from impact to the
    test's separation, so single-phase fits (over the window asked for) and
    two-phase fits compare fairly. Each fit takes the options that apply to
    it (a two-phase fit chooses its own windows and objective).

    The ranking is by an information criterion of that span's crush SSE
    with k the model's fitted parameters (`information_criterion`): BIC by
    default, n_eff log(SSE/n) + k log n_eff. A model with more parameters
    ranks higher only where its SSE falls by more than its penalty; on
    equal fit the simpler model wins. The residuals of a crash fit are
    strongly correlated (the crush is a smooth, twice-integrated signal,
    and a misfit is a smooth curve, not noise), so counting its thousands
    of samples as independent would pick the bigger model on any gain:
    the criterion counts the test's independent samples instead,
    ``n_eff = 2 F_H T`` for a test filtered at a CFC class of bandwidth
    F_H (100 Hz for CFC 60) over the span's duration T
    (`effective_samples`; e.g. 19 for NHTSA 10146's 96 ms of contact),
    every sample for an unfiltered test. The bandwidth, not the residuals'
    own autocorrelation, sets it, so that every model is judged on the
    same count. BIC rather than AIC or AICc: its penalty grows with the
    evidence and it picks the model that generated the data when that
    model is among those compared, rather than the one that predicts best
    (AIC), which at a few tens of independent samples leans to the bigger
    model.

    Parameters
    ----------
    data : Pulse or Kinematics
    models : sequence of model specifications, optional
        Names (``"kelvin"``, ``"hybrid1+unloading"``), model classes or
        `crashctl.TwoPhase` templates; default `DEFAULT_MODELS`.
    failures : {'raise', 'record'}, optional
        What a model that cannot be fitted does: raise its error (default),
        or become a `FitFailure` in ``Comparison.failures``, with the
        reason, while the other models are fitted. A model specification
        that names no model is an error either way.
    criterion : {'bic', 'aicc', 'aic'} or None, optional
        The criterion of the ranking (default ``'bic'``); None ranks by the
        contact RMSE alone.
    cfc : float, optional
        The filter class of the test's acceleration where `data` does not
        record it (`Kinematics` of a filtered pulse); default what the test
        records (`crashctl.fitting.problem.filter_class`). It sets the
        effective sample count, and is passed to fits that take it.
    **options
        Passed to `crashctl.fit` (window, objective, weights, mass, v0).

    Returns
    -------
    Comparison

    Examples
    --------
    >>> import crashctl as cc
    >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    >>> ranking = cc.compare(test, models=("spring-mass", "kelvin"))
    >>> ranking.best.name
    'kelvin'

    A model that adds a parameter without fitting better ranks below the
    simpler one (a Kelvin test, which the hybrids reach in a limit):

    >>> [r.name for r in cc.compare(test, models=("hybrid1", "kelvin"))]
    ['kelvin', 'hybrid1']

    A test that ends before the car rebounds has no unloading phase to fit:

    >>> short = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0, t=np.linspace(0.0, 0.1, 1001))
    >>> ranking = cc.compare(short, models=("kelvin", "kelvin+unloading"), failures="record")
    >>> [r.name for r in ranking], [f.name for f in ranking.failures]
    (['kelvin'], ['kelvin+unloading'])
    """
    # the package's dispatch, defined once this module is imported
    from . import _fitter, fit

    if failures not in ("raise", "record"):
        raise ValueError(f"failures must be 'raise' or 'record', got {failures!r}")
    if criterion is not None and criterion not in CRITERIA:
        raise FitError(f"unknown criterion {criterion!r}; expected one of {', '.join(CRITERIA)} "
                       "or None (rank by the contact RMSE)")
    cfc = filter_class(data, cfc, prepare=options.get("prepare", True))
    if cfc is not None:
        options["cfc"] = cfc
    results, failed = [], []
    for m in models:
        spec = resolve(m)
        accepted = _fitter(spec).options
        try:
            results.append(fit(spec, data, **{k: v for k, v in options.items() if k in accepted}))
        except Exception as exc:  # recorded, like a batch's failures, when asked to
            if failures == "raise":
                raise
            failed.append(FitFailure(spec_name(spec), _reason(exc)))
    return _ranked(results, failed, criterion, cfc)


def _ranked(results, failed, criterion, cfc):
    """The `Comparison` of `results`, best first by `criterion` (None: by contact RMSE)."""
    if not results:
        return Comparison((), tuple(failed), criterion)
    kin = results[0].test
    n = int(contact_span(kin).sum())
    n_eff = effective_samples(n, modal._uniform_step(kin.time), cfc)
    if criterion is None:
        ranked = sorted(results, key=lambda r: r.contact_statistics.rmse)
        return Comparison(tuple(ranked), tuple(failed), None, n_eff)
    scores = [_score(r.contact_statistics, criterion, n_eff) for r in results]
    # ties (equivalent models) keep the order asked for; then the better fit
    order = sorted(range(len(results)),
                   key=lambda i: (scores[i], results[i].contact_statistics.rmse))
    return Comparison(tuple(results[i] for i in order), tuple(failed), criterion, n_eff,
                      tuple(scores[i] for i in order))


def _score(stats, criterion, n_eff):
    """The criterion of one fit's contact statistics with the comparison's sample count."""
    return information_criterion(stats.sse, stats.n, stats.p, criterion, n_eff=n_eff)
