"""Identify model parameters from a measured crash pulse.

`fit` adjusts a model's physical parameters so that its crash response
matches the test's kinematics over a window; `compare` fits several models
and ranks them. Parameters are searched in log space, so every fit is
physically realizable (positive springs, dampers and masses) by
construction. The fit asks the model for everything model-specific — which
parameters are free and their roles (`CrashModel.parameter_specs`), its
derived quantities and notes — and the registry for what a name means
(`crashctl.models.registry.resolve`).

==============  ============================================================
module          what it holds
==============  ============================================================
``problem``     the test, window and objective; free log-parameters of a model
``optimiser``   Levenberg–Marquardt on several starting points at once
``starts``      the grid of starting points and the pick of the best few
``result``      `GoodnessOfFit`, `goodness_of_fit`, `FitResult`
``compare``     `compare`, `Comparison`, `DEFAULT_MODELS`
``two_phase``   `fit_two_phase`: a loading law, then its unloading law
``speeds``      `fit_speeds`: one model across impact speeds
``nonlinear``   `fit_nonlinear`: the nonlinear and staged laws
==============  ============================================================

A linear model's fit is a grid of starts about the test's own scales, a few
Levenberg–Marquardt iterations from the best of them on a thinned record,
then the leader polished to convergence on every sample; each iteration
evaluates every start's cost, gradient and Gauss–Newton matrix in one
compiled call, with an analytic Jacobian.
"""

from dataclasses import dataclass
from functools import singledispatch

import numpy as np

from ..errors import FitError, ModelError
from ..models import TwoPhase
from ..models.registry import resolve, spec_name
from .compare import DEFAULT_MODELS, Comparison, FitFailure, compare
from .optimiser import _levenberg_marquardt
from .problem import (_Problem, as_kinematics, filter_class, fit_window, measured_signals,
                      objective_weights, signal_weights)
from .result import FitResult, GoodnessOfFit, _result, goodness_of_fit
from .starts import _candidates, _pick_starts
from .speeds import CrossValidation, LawFit, SpeedFit, SpeedPrediction, fit_speeds
from .two_phase import fit_two_phase

__all__ = ["fit", "fit_two_phase", "model_name", "compare", "DEFAULT_MODELS", "FitResult",
           "Comparison", "FitFailure", "GoodnessOfFit", "goodness_of_fit", "fit_speeds", "SpeedFit", "LawFit",
           "SpeedPrediction", "CrossValidation"]

#: the options of `fit` and their defaults
_OPTIONS = {"window": "end", "objective": "crush", "weights": None, "initial": None,
            "mass": None, "v0": None, "mass_split": None, "prepare": True, "force": None,
            "channels": None}


def model_name(model):
    """The canonical name of any model specification, two-phase ones included.

    Parameters
    ----------
    model : str, model class, model or TwoPhase
        As for `fit`.

    Examples
    --------
    >>> model_name("Hybrid_1+unloading"), model_name("twomass")
    ('hybrid1+unloading', 'two-mass')
    """
    return spec_name(model)


def fit(model, data, *, window="end", objective="crush", weights=None, initial=None,
        mass=None, v0=None, mass_split=None, prepare=True, force=None, channels=None):
    """Fit a crash model to a measured pulse.

    Parameters
    ----------
    model : str, model class or TwoPhase
        Any model specification `crashctl.models.registry.resolve` takes: a
        registered name (``"spring-mass"``, ``"kelvin"``, ``"maxwell"``,
        ``"hybrid1"``, ``"hybrid2"``, ``"two-mass"``, ``"burgers"``, ...) or
        class; a two-phase model to fit phase by phase (see `fit_two_phase`)
        as a template ``TwoPhase(Kelvin)`` or its name
        (``"kelvin+unloading"``).
    data : Pulse or Kinematics
        The test; its impact speed and mass are used unless given. A
        `crashctl.Pulse` (as a reader returns it) is prepared as the command
        line prepares it — bias removed where there are samples before
        impact, CFC 60 unless already filtered at that class or lower, the
        sign that decelerates the car, t >= 0 — so the API and the command
        line give the same answer for the same file. `Kinematics` are used
        as they are.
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
        Explicit weights of ``crush``, ``velocity``, ``acceleration``
        (overrides `objective`), and of ``force`` and each channel where
        they are given; a further signal that is not named weighs 1, and
        weight 0 leaves a signal out.
    initial : dict, optional
        A starting point (physical parameters, SI units) tried before the automatic ones.
    mass : float, optional
        Mass [kg] (of a model with two masses: their total); default the test's.
    v0 : float, optional
        Impact speed [m/s]; default the test's.
    mass_split : float, optional
        For a model with two masses, the first one's share of the total
        (`TwoMass`: m1 / (m1 + m2)); fitted when not given. The test is
        compared with the model's measured mass (`CrashModel.measured`;
        `TwoMass`: m2, the passenger compartment, where the accelerometer sits).
    prepare : bool, optional
        Prepare a Pulse before integrating it (default True); False fits it
        as it is. A force record or channel Pulse is prepared likewise.
    force : BarrierForce, optional
        The measured barrier force, fitted together with the test's
        kinematics against the model's ``barrier_force`` (`TwoMass`: the
        front element's k1 x1 + c1 x1'; a single mass: m·(−a)). A record
        that starts before impact, as read, is prepared
        (`BarrierForce.prepare`) unless it is already or `prepare` is False;
        one that starts at impact is taken as it is;
        taken on the test's samples where it has them, else interpolated
        onto them where it covers the window at a step no coarser than the
        test's. Where it records a filter class, the model's force is
        filtered with that class before it is compared. With the force the
        two masses of `TwoMass` and their split are identified, which the
        crush of m2 alone leaves open (`TwoMass.equivalents`).
    channels : dict, optional
        Further measured signals by the model output each is compared with,
        among the model's ``extra_outputs`` (`TwoMass`: ``"x1"``, ``"v1"``,
        ``"a1"``, the front mass m1, e.g. the engine's accelerometer as
        ``{"a1": pulse}``). A value is a Pulse (prepared as the test is,
        integrated at its impact speed), Kinematics, or an array of samples
        [SI units] on the test's times from impact on; its crush, velocity
        or acceleration is taken as the output's name says (x, v, a). A
        Pulse's filter class is applied to the model's output as for the
        force.

    With more than one signal in the objective — crush with the force or a
    channel, or any objective but crush alone — each signal's residual is
    divided by that signal's RMS over the window before it is weighted, so
    that the weights are dimensionless and equal weights mean equal
    relative importance (the default). The result's
    ``statistics_by_signal`` holds each signal's statistics in its own unit
    (N for the force, m/s² for an acceleration channel); the standard
    errors are those of the weighted, normalised least-squares problem.

    Returns
    -------
    FitResult

    Raises
    ------
    FitError
        A fit that cannot be set up on the data given (window, objective,
        weights, starting point, mass, too few samples).

    Examples
    --------
    A synthetic test from a known Kelvin model is recovered:

    >>> import crashctl as cc
    >>> truth = cc.Kelvin(k=6e5, c=2e4, m=1500.0)
    >>> result = cc.fit("kelvin", truth.crash(15.0))
    >>> round(result.parameters["k"]), round(result.parameters["c"])
    (600000, 20000)
    >>> cc.fit(cc.TwoPhase(cc.Kelvin), cc.TwoPhase(truth, k_u=2e6).crash(15.0)).name
    'kelvin+unloading'

    The crush of m2 and the barrier force identify a two-mass model:

    >>> tm = cc.TwoMass(m1=300.0, m2=1200.0, k1=8e5, k2=1.5e6, c1=1.2e4, c2=2e4)
    >>> r = tm.crash(15.0)
    >>> joint = cc.fit("two-mass", r, force=cc.BarrierForce(r.time, r.barrier_force))
    >>> {k: round(v) for k, v in joint.parameters.items()}
    {'m1': 300, 'm2': 1200, 'k1': 800000, 'k2': 1500000, 'c1': 12000, 'c2': 20000}
    >>> sorted(joint.statistics_by_signal)
    ['acceleration', 'crush', 'force', 'velocity']
    """
    options = dict(window=window, objective=objective, weights=weights, initial=initial,
                   mass=mass, v0=v0, mass_split=mass_split, prepare=prepare, force=force,
                   channels=channels)
    spec = resolve(model)
    fitter = _fitter(spec)
    fixed = [k for k, v in options.items()
             if k not in fitter.options and not _is_default(v, _OPTIONS[k])]
    if fixed:
        raise FitError(f"{fitter.refusal}; {', '.join(fixed)} cannot be set")
    return fitter.run(spec, data, **{k: options[k] for k in fitter.options})


#: fixed shares of the first mass whose fits seed the free-split search
_SPLIT_SEEDS = (0.1, 0.2, 0.35)


def _split_seeds(cls, seg, v0, mass, weights, kin, measured=()):
    """Starting points of a free mass split, from short fits at fixed splits.

    With two masses the cost has wide valleys in which the coupling goes
    rigid and the model acts as one Kelvin model, whatever the split; seen
    from the usual grid, a fit runs into one of them. Fits at a few fixed
    splits first settle the elements for each split, so the free polish
    also starts near minima with a working coupling (on NHTSA 10146, [0, t_m],
    crush and velocity: a cost of 0.6941 instead of 0.7485).
    """
    seeds = []
    for share in _SPLIT_SEEDS:
        fixed = _Problem(cls, seg, v0, mass, weights, share, measured=measured)
        starts = _pick_starts(fixed, _candidates(fixed, kin.metrics))
        theta, cost, _, _ = _levenberg_marquardt(fixed, starts, max_iter=3,
                                                 stride=max(1, fixed.t.size // 300))
        seeds.append(np.append(theta[int(np.argmin(cost))], np.log(share / (1 - share))))
    return np.array(seeds)


def _is_default(value, default):
    return value is default or (isinstance(value, str) and value == default)


# ---------------------------------------------------------------------------
# what fits a resolved specification: registered here, by its type

@dataclass(frozen=True)
class _Fitter:
    """How one kind of model specification is fitted.

    Attributes
    ----------
    run : callable
        ``run(spec, data, **options)``.
    options : tuple of str
        The options of `fit` it takes; the others must keep their defaults.
    refusal : str
        Why it takes no others.
    """

    run: object
    options: tuple = tuple(_OPTIONS)
    refusal: str = ""


@singledispatch
def _fitter(spec):
    raise ModelError(f"cannot fit {spec!r}: expected a model class or a TwoPhase template")


@_fitter.register(type)
def _(spec):
    return _LINEAR if getattr(spec, "linear", True) else _NONLINEAR


@_fitter.register(TwoPhase)
def _(spec):
    return _TWO_PHASE


def _fit_linear(cls, data, *, window, objective, weights, initial, mass, v0, mass_split, prepare,
                force=None, channels=None):
    """Fit the linear model class `cls` (the body of `fit` for a model class)."""
    kin = as_kinematics(data, v0=v0, mass=mass, prepare=prepare)
    v0 = kin.v0 if v0 is None else float(v0)
    mass = mass if mass is not None else kin.mass
    if mass is None:
        raise FitError("the test has no mass; give mass= (kg)")
    masses = cls.parameters_with_role("mass")
    if mass_split is not None and len(masses) != 2:
        raise FitError(f"mass_split applies to models with two masses; {cls.__name__} has "
                       f"{len(masses)}")
    if mass_split is not None and not 0 < float(mass_split) < 1:
        raise FitError(f"mass_split is {masses[0]}/({' + '.join(masses)}) and must lie strictly "
                       f"between 0 and 1, got {mass_split!r}")
    (start, stop), rule = fit_window(kin, window)
    seg = kin.window(start, stop)
    measured = measured_signals(cls, kin, seg, force, channels, prepare=prepare)
    weights = signal_weights(objective, weights, [m.name for m in measured])
    # the model's acceleration is compared after the filter the test's went through
    problem = _Problem(cls, seg, v0, float(mass), weights, mass_split, measured=measured,
                       cfc=filter_class(data, prepare=prepare), record_end=kin.time[-1])
    n_free = len(problem.names)
    if seg.time.size < n_free + 2:
        raise FitError(f"the window {start:.4f}–{stop:.4f} s holds {seg.time.size} samples; "
                       f"{cls.__name__} needs at least {n_free + 2}")
    candidates = _candidates(problem, kin.metrics)
    if initial is not None:
        candidates = np.vstack([problem.theta_of(initial), candidates])
    starts = _pick_starts(problem, candidates)
    if initial is not None and not (starts == candidates[0]).all(axis=1).any():
        starts = np.vstack([candidates[0], starts])
    # a few iterations from every start on a thinned record, then the leader
    # polished to convergence on every sample
    theta, cost, it1, _ = _levenberg_marquardt(problem, starts, max_iter=3,
                                               stride=max(1, problem.t.size // 300))
    lead = int(np.argmin(cost))
    polish = theta[lead:lead + 1]
    if problem.fit_split:
        polish = np.vstack([polish, _split_seeds(cls, seg, v0, float(mass), weights, kin,
                                                 measured)])
    theta, cost, it2, normal = _levenberg_marquardt(problem, polish, max_iter=3000)
    best = int(np.argmin(np.where(np.isfinite(cost), cost, np.inf)))
    theta, cost, normal = theta[best:best + 1], cost[best:best + 1], normal[best:best + 1]
    if not np.isfinite(cost[0]):
        raise FitError(f"fitting {cls.__name__} failed: no finite cost from {len(starts)} starting "
                           f"points picked among {len(candidates)} (window {start:.4f}–{stop:.4f} s, "
                           f"objective {weights})")
    return _result(problem, theta[0], cost[0], normal[0], kin, seg, (start, stop), rule, weights,
                   len(candidates), it1 + it2)


def _fit_two_phase(spec, data, **options):
    return fit_two_phase(spec.loading, data, **options)


def _fit_nonlinear(cls, data, *, window, objective, weights, initial, mass, v0, prepare):
    from .nonlinear import fit_nonlinear

    return fit_nonlinear(cls, data, window=window, objective=objective, weights=weights,
                         initial=initial, mass=mass, v0=v0, prepare=prepare)


_LINEAR = _Fitter(_fit_linear)
_NONLINEAR = _Fitter(_fit_nonlinear, options=tuple(k for k in _OPTIONS
                                                  if k not in ("mass_split", "force", "channels")),
                     refusal="a nonlinear law is fitted to the test's kinematics alone, with "
                             "a single mass")
_TWO_PHASE = _Fitter(_fit_two_phase, options=("initial", "mass", "v0", "prepare", "force",
                                               "channels"),
                     refusal="a two-phase fit chooses its own windows and objective (loading on "
                             "[0, t_m] to crush, velocity and any force or channels, unloading "
                             "to separation)")
