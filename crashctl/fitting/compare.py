"""Fit several models to one test and rank them.

The models a comparison fits by default come from the registry: every
registered model that takes part in comparisons (`CrashModel.in_compare`),
in registration order, then the two-phase model of each that is also
compared as a loading law (`CrashModel.compare_two_phase`).

A comparison can also record the models that could not be fitted
(``failures="record"``), each with the reason, so that one model that fails
on a test does not cost the others' fits.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import CrashctlError, ModelError
from ..kinematics import _html_table, require_pandas
from ..metrics import COMPARED
from ..models import MODELS, TwoPhase
from ..models.registry import resolve, spec_name

#: the metrics of `Comparison.table`, with their column headings and widths
_TABLE = (("max_crush", "C err", 8), ("time_of_max_crush", "t_m err", 9),
          ("rebound_velocity", "v′ err", 8), ("peak_deceleration", "peak err", 9))
#: the compared metrics' short names, for the columns of `Comparison.to_pandas`
_SYMBOLS = {"max_crush": "C", "time_of_max_crush": "t_m", "rebound_velocity": "v′",
            "restitution": "e", "peak_deceleration": "peak deceleration"}


def _default_models():
    compared = [cls for cls in MODELS.values() if cls.in_compare]
    return (tuple(cls.name for cls in compared)
            + tuple(TwoPhase(cls).name for cls in compared if cls.compare_two_phase))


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
    """Fits of several models to one test, ranked by crush RMSE from impact to separation.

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
    """

    results: tuple
    failures: tuple = ()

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
        """The best fit (None when no model could be fitted)."""
        return self.results[0] if self.results else None

    def rows(self):
        """One dict per fitted model: statistics and metric errors."""
        out = []
        for rank, r in enumerate(self.results, 1):
            row = {"rank": rank, "model": r.name, **r.statistics.as_dict(),
                   "contact_rmse": r.contact_statistics.rmse}
            row.update({f"{k}_error_percent": r.metrics[k]["error_percent"] for k in COMPARED})
            out.append(row)
        return out

    def table(self):
        """The ranking as text."""
        head = (f"{'rank':>4}  {'model':<19}{'contact RMSE [mm]':>18}{'R²':>10}"
                + "".join(f"{heading:>{width}}" for _, heading, width in _TABLE))
        lines = [head]
        for row in self.rows():
            errs = [row[f"{k}_error_percent"] for k, _, _ in _TABLE]
            lines.append(f"{row['rank']:>4}  {row['model']:<19}{row['contact_rmse'] * 1e3:18.2f}"
                         f"{row['rsquare']:10.5f}" + "".join(
                             f"{e:7.1f}%" if np.isfinite(e) else f"{'—':>8}" for e in errs))
        for failure in self.failures:
            lines.append(f"{'—':>4}  {failure.name:<19}not fitted: {failure.reason}")
        return "\n".join(lines)

    def to_pandas(self):
        """The ranking as a `pandas.DataFrame`, one row per model, best first (SI units).

        Columns ``rank``, contact RMSE, the crush's RMSE, R² and adj. R² over
        the fitted window, SSE, n, each compared metric's error in percent of
        the test, and ``failure``: empty for a fit, the reason for a model
        that could not be fitted (whose other columns are missing values).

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
        for key in COMPARED:
            data[f"{_SYMBOLS[key]} error [%]"] = [r[f"{key}_error_percent"] for r in rows] + nan
        data["failure"] = [""] * len(rows) + [f.reason for f in self.failures]
        names = [r["model"] for r in rows] + [f.name for f in self.failures]
        return pandas.DataFrame(data, index=pandas.Index(names, name="model"))

    def __repr__(self):
        fits = ", ".join(f"{r.name} {r.contact_statistics.rmse * 1e3:.3g} mm" for r in self.results)
        text = (f"Comparison({len(self.results)} fit{'s' if len(self.results) != 1 else ''}"
                + (f", best first by contact RMSE: {fits}" if fits else ""))
        if self.failures:
            text += "; not fitted: " + ", ".join(f.name for f in self.failures)
        return text + ")"

    def _repr_html_(self):
        head = ("rank", "model", "contact RMSE [mm]", "R²", *(h for _, h, _ in _TABLE))
        rows = []
        for row in self.rows():
            errs = [row[f"{k}_error_percent"] for k, _, _ in _TABLE]
            rows.append((row["rank"], row["model"], f"{row['contact_rmse'] * 1e3:.2f}",
                         f"{row['rsquare']:.5f}",
                         *(f"{e:+.1f} %" if np.isfinite(e) else "—" for e in errs)))
        for failure in self.failures:
            rows.append(("—", failure.name, f"not fitted: {failure.reason}", "", *([""] * len(_TABLE))))
        return _html_table("Fits ranked by the crush RMSE from impact to the test's separation",
                           head, rows)


def compare(data, models=DEFAULT_MODELS, *, failures="raise", **options):
    """Fit several models to one test and rank them by crush RMSE over the contact phase.

    Every model is ranked on the same span, impact to the test's separation,
    so single-phase fits (over the window asked for) and two-phase fits
    compare fairly. Each fit takes the options that apply to it (a
    two-phase fit chooses its own windows and objective).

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
    return Comparison(tuple(sorted(results, key=lambda r: r.contact_statistics.rmse)), tuple(failed))
