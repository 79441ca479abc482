"""Fit a two-phase model (a loading law, then elastic unloading) phase by phase.

The loading law is an ordinary fit up to the test's maximum crush; the
unloading law (k_u, x_p) is then a two-parameter least-squares problem on
the test's unloading phase. What the unloading depends on — the state at
maximum crush, the energy stored there, the response to a trial law — the
loading law's unloading strategy gives (`crashctl.models.twophase.unloading_of`),
so this module knows no model.
"""

import numpy as np

from ..errors import FitError
from ..metrics import COMPARED
from ..models import TwoPhase, get_model
from ..models.twophase import unloading_of
from .problem import _SIGNALS, UNITS, as_kinematics, measured_signals
from .result import FitResult, _gof, _metric_errors, measured_model_signal


def fit_two_phase(loading, data, *, mass=None, v0=None, initial=None, prepare=True,
                  force=None, channels=None):
    """Fit a two-phase model (loading law, then elastic unloading) phase by phase.

    The loading law is fitted on [0, t_m] of the test with equal weights on
    crush and velocity (each scaled by its RMS), so that the model stops
    where the test stops; then the unloading law (k_u, x_p) is fitted on the
    test's unloading phase, t_m to separation, to crush and velocity. The
    unloading law is searched as x_p = s d and a returned energy
    ½ k_u (d − x_p)² = r S_m (d the unloading element's deflection and S_m
    the energy the loading law stores in it at maximum crush), 0 < s, r < 1,
    so every fit is physical (0 <= x_p < d, k_u > 0, no energy created).
    Statistics are over the contact phase, 0 to the test's separation.

    Parameters
    ----------
    loading : str, model class or model
        The loading law. For ``"two-mass"`` the front element unloads (see
        `crashctl.TwoPhase`) and x_p is the front's permanent crush.
    data : Pulse or Kinematics
    mass, v0 : float, optional
        As for `crashctl.fit`.
    initial : dict, optional
        Starting point of the loading law (as for `crashctl.fit`).
    prepare : bool, optional
        Prepare a Pulse as `crashctl.fit` does (default True).
    force, channels : optional
        Further measured signals, as for `crashctl.fit`: the loading law is
        fitted to them too (each weighing 1, scaled by its RMS, beside crush
        and velocity), which is what identifies a two-mass loading law; the
        fit's ``statistics_by_signal`` then hold them over the contact.

    Returns
    -------
    FitResult
        `model` is a `crashctl.TwoPhase`; `parameters` holds the loading
        law's and ``k_u``, ``x_p``.

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> truth = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=3e6, x_p=0.4)
    >>> result = fit_two_phase("kelvin", truth.crash(15.0, t=np.arange(0.0, 0.25, 1e-4)))
    >>> round(result.parameters["k_u"], -3), round(result.parameters["x_p"], 4)
    (3000000.0, 0.4)
    >>> result.name
    'kelvin+unloading'
    """
    # the package's `fit`, defined once this module is imported
    from . import fit

    cls = get_model(loading)
    kin = as_kinematics(data, v0=v0, mass=mass, prepare=prepare)
    tm_test, sep_test = kin.metrics.time_of_max_crush, kin.metrics.separation_time
    if not (np.isfinite(tm_test) and np.isfinite(sep_test)):
        raise FitError("a two-phase fit needs a test that stops and separates in its record "
                       f"(t_m = {1e3 * tm_test:.4g} ms, separation = {1e3 * sep_test:.4g} ms)")
    stage1 = fit(cls, kin, window="tm", objective="kinematics", mass=mass, v0=v0, initial=initial,
                 force=force, channels=channels)
    law = stage1.model
    v0 = stage1.test.v0 if v0 is None else float(v0)
    seg = kin.window(tm_test, sep_test)
    # where several loading laws share the loading response, the unloading tells them apart
    # (unless further signals did already: then the loading fit's notes say what is left)
    joint = force is not None or bool(channels)
    laws = [law] + ([] if joint else [other for other in law.equivalents().values()
                                      if type(other) is type(law) and other != law])
    fits = [_fit_unloading(other, kin, seg, v0) for other in laws]
    pick = min(range(len(fits)), key=lambda i: fits[i][0].cost)
    law = laws[pick]
    best, unloading, d, stored, starts = fits[pick]
    k_u, x_p = unloading(best.x)
    model = TwoPhase(law, k_u=k_u, x_p=x_p)
    response = model.crash(v0, t=kin.time)
    contact = kin.time <= sep_test
    n_par = stage1.statistics.p + 2
    stats = {s: _gof(getattr(kin, s)[contact], getattr(response, s)[contact], n_par)
             for s in _SIGNALS}
    units = {s: UNITS[s] for s in _SIGNALS}
    for m in measured_signals(cls, kin, kin.window(0.0, sep_test), force, channels,
                              prepare=prepare):
        # in the signal's own unit, the model's after the record's filter, over the contact
        stats[m.name] = _gof(m.values, measured_model_signal(response, m)[contact], n_par)
        units[m.name] = m.unit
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
    se_unl = np.sqrt(sum((g / (2 * eps) * dqi) ** 2 for g, dqi in zip(grad, dq)))
    params = {**law.parameters, "k_u": float(k_u), "x_p": float(x_p)}
    se = {**stage1.standard_errors, "k_u": float(se_unl[0]), "x_p": float(se_unl[1])}
    model_m = response.metrics
    metrics = _metric_errors(kin.metrics, {k: getattr(model_m, k) for k in COMPARED})
    notes = [n for n in stage1.notes if joint or not n.startswith("not identified")]
    if len(laws) > 1:
        notes.append(f"{len(laws)} loading laws give the same loading response; the unloading "
                     f"phase fits {law!r} best")
    fitted = [k for k, w in stage1.objective.items() if w]
    signals = ", ".join(fitted[:-1]) + " and " + fitted[-1] if len(fitted) > 1 else fitted[0]
    notes.append(f"loading law fitted on 0–{tm_test:.4f} s ({signals}), unloading on "
                 f"{tm_test:.4f}–{sep_test:.4f} s; x_p = {x_p:.4g} m, returned energy "
                 f"{0.5 * k_u * (d - x_p) ** 2 / stored:.3f} of the energy stored at maximum crush")
    return FitResult(model=model, parameters=params, standard_errors=se, statistics=stats["crush"],
                     statistics_by_signal=stats, signal_units=units, window=(0.0, float(sep_test)),
                     window_rule="two-phase", objective=dict(stage1.objective),
                     coefficients=stage1.coefficients,
                     equivalents=stage1.equivalents, constraints=stage1.constraints,
                     notes=tuple(notes), response=response, test=kin, metrics=metrics,
                     starts=stage1.starts + len(starts), iterations=stage1.iterations + best.nfev,
                     contact_statistics=stats["crush"])


def _fit_unloading(law, kin, seg, v0):
    """The unloading law (k_u, x_p) of loading law `law` fitted to the test's unloading phase.

    Returns the least-squares solution, the map from its variables to
    (k_u, x_p), the unloading element's deflection and stored energy at the
    switch, and the starts tried.
    """
    from scipy.optimize import least_squares

    sx = max(np.sqrt(np.mean(seg.crush ** 2)), 1e-12)
    sv = max(np.sqrt(np.mean(seg.velocity ** 2)), 1e-12)
    m = law.total_mass
    phases = unloading_of(law)
    loaded = phases.loaded(v0)
    d, F_m, stored = loaded["deflection"], loaded["F_m"], loaded["stored"]

    def unloading(q):
        s, r = 1 / (1 + np.exp(-q[0])), 1 / (1 + np.exp(-q[1]))
        x_p = s * d
        k_u = 2 * r * stored / (d - x_p) ** 2
        return k_u, x_p

    # from the model's own t_m, so that the unloading starts where the loading law stops
    tau = seg.time - loaded["t_m"]

    def residuals(q):
        try:
            x, v = phases.unloading(loaded, tau, *unloading(q))
        except ValueError:  # no separation: far from the data
            return np.full(2 * tau.size, 1e3)
        return np.concatenate([(x - seg.crush) / sx, (v - seg.velocity) / sv])

    # starts: force continuity at a few permanent sets, and the test's rebound energy
    r_test = np.clip(0.5 * m * kin.metrics.rebound_velocity ** 2 / stored, 1e-4, 0.999)
    starts = []
    for s0 in phases.set_starts:
        r_cont = np.clip(0.5 * F_m * (1 - s0) * d / stored, 1e-4, 0.999)
        for r0 in (r_test, r_cont):
            starts.append([np.log(s0 / (1 - s0)), np.log(r0 / (1 - r0))])
    best = min((least_squares(residuals, q0, bounds=([-12.0, -12.0], [12.0, 12.0]), xtol=1e-12,
                              ftol=1e-12, gtol=1e-12) for q0 in starts),
               key=lambda sol: sol.cost)
    return best, unloading, d, stored, starts
