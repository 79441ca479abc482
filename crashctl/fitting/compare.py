"""Fit several models to one test and rank them.

The models a comparison fits by default come from the registry: every
registered model that takes part in comparisons (`CrashModel.in_compare`),
in registration order, then the two-phase model of each that is also
compared as a loading law (`CrashModel.compare_two_phase`).
"""

from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from ..metrics import COMPARED
from ..models import MODELS, TwoPhase
from ..models.registry import resolve, spec_name

#: the metrics of `Comparison.table`, with their column headings and widths
_TABLE = (("max_crush", "C err", 8), ("time_of_max_crush", "t_m err", 9),
          ("rebound_velocity", "v′ err", 8), ("peak_deceleration", "peak err", 9))


def _default_models():
    compared = [cls for cls in MODELS.values() if cls.in_compare]
    return (tuple(cls.name for cls in compared)
            + tuple(TwoPhase(cls).name for cls in compared if cls.compare_two_phase))


#: the models `compare` fits by default (names), from the registry
DEFAULT_MODELS = _default_models()


@dataclass(frozen=True)
class Comparison:
    """Fits of several models to one test, ranked by crush RMSE from impact to separation.

    Index it by any model specification (``comparison["hybrid-1"]``,
    ``comparison[cc.TwoPhase(cc.Kelvin)]``).
    """

    results: tuple

    def __iter__(self):
        return iter(self.results)

    def __getitem__(self, name):
        fits = {r.name: r for r in self.results}
        try:
            return fits[spec_name(name)]
        except (KeyError, ModelError):
            raise KeyError(f"no fit of {name!r}; have {', '.join(fits)}") from None

    @property
    def best(self):
        return self.results[0]

    def rows(self):
        """One dict per model: statistics and metric errors."""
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
        return "\n".join(lines)


def compare(data, models=DEFAULT_MODELS, **options):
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
    """
    # the package's dispatch, defined once this module is imported
    from . import _fitter, fit

    results = []
    for m in models:
        spec = resolve(m)
        accepted = _fitter(spec).options
        results.append(fit(spec, data, **{k: v for k, v in options.items() if k in accepted}))
    return Comparison(tuple(sorted(results, key=lambda r: r.contact_statistics.rmse)))
