"""The least-squares problem a fit solves, built from a model's declared parameters.

What is fitted — the test as kinematics from impact on, the window and the
objective's weights of crush, velocity and acceleration — and how: the
model's free parameters (those not ``fixed``) searched in log space, the
masses taken from the test and, where a model has two, their split searched
as a logit, so that every point of the search is a physical model. The
residuals, their Jacobian and the normal equations come from one compiled
pass per parameter set (`crashctl._kernels`) over the crush
``X(s) = v0 N(s)/D(s)``: its derivative with respect to a parameter is
``v0 (N' D - N D') / D²``, the polynomial derivatives come from complex
steps, exact to rounding. Near-repeated poles fall back to the state-space
kernel with central differences.

Where the test's acceleration was filtered (a CFC class) and the objective
weighs the acceleration, the model's acceleration is filtered the same way
before it is compared (`crashctl.filters.cfc_filter_from_rest`): the
filter is linear, so the rows of the residuals and the columns of their
Jacobian are filtered after the compiled pass, exactly.

Further measured signals (`Measured`: the barrier force, a further
accelerometer such as the engine's) are outputs ``c·z(t)`` of the model's
state, whose transforms ``v0 c (sI - A)^-1 z1`` have the same denominator
and a numerator of their own (`crashctl.models.base.state_space_polynomials`,
complex-step exact too); each goes through the same compiled pass and, where
it was filtered, through its own class's filter.
"""

import numpy as np

from .. import modal
from ..defaults import CFC
from dataclasses import dataclass

from ..errors import FitError
from ..filters import _memory, cfc_filter_from_rest
from ..kinematics import Kinematics
from ..models.base import state_space_polynomials
from ..plausibility import check_test, check_time

_SIGNALS = ("crush", "velocity", "acceleration")
#: the weights of each objective; apart from crush only, each signal's
#: residual is divided by the signal's RMS over the window first
_OBJECTIVES = {"crush": {"crush": 1.0},
               "kinematics": {"crush": 1.0, "velocity": 1.0},
               "all": {"crush": 1.0, "velocity": 1.0, "acceleration": 1.0}}
_LOG_BOUNDS = (np.log(1e-6), np.log(1e13))
_STEP = 1e-30  # complex step
# the residue expansion serves while its terms' initial velocities cancel by
# less than this (poles about 1e-3 apart); the Jacobian's cancel by its square
_MAX_CANCELLATION = 1e3


# ---------------------------------------------------------------------------
# the test, the window and the objective

def as_kinematics(data, *, v0=None, mass=None, prepare=True):
    """The test's kinematics from impact on (t >= 0) at impact speed `v0`.

    A `Pulse` not yet prepared (`Pulse.is_prepared`) is prepared as the
    command line prepares it
    (`crashctl.io.prepare_test`: bias removal where there are samples before
    impact, the CFC 60 filter unless the channel is already filtered at that
    class or lower, the sign that decelerates the car, t >= 0), unless
    `prepare` is False, and integrated at `v0` — so that a file read with
    `crashctl.read_nhtsa` and fitted gives the command line's answer, and
    the test is always compared at the speed the model is simulated at.
    `Kinematics` are taken as they are, re-integrated from their
    acceleration where `v0` differs from theirs. A measured test (a Pulse)
    must pass `crashctl.plausibility.check_test`.

    Parameters
    ----------
    data : Pulse or Kinematics
        The test.
    v0 : float, optional
        Impact speed [m/s]; default the test's.
    mass : float, optional
        Test mass [kg]; default the test's.
    prepare : bool, optional
        Prepare a Pulse before integrating it (default True).
    """
    from ..io import prepare_test
    from ..pulse import Pulse

    for name, value, unit in (("v0", v0, "impact speed in m/s"), ("mass", mass, "mass in kg")):
        if value is not None and (isinstance(value, bool) or not np.isfinite(float(value))
                                  or float(value) <= 0):
            raise FitError(f"{name} must be a finite positive {unit}, got {value!r}")
    if isinstance(data, Kinematics):
        kin = data
        if v0 is not None and kin.v0 is not None and float(v0) != kin.v0:
            kin = Pulse(kin.time, kin.acceleration, v0=float(v0), mass=kin.mass).integrate()
    elif isinstance(data, Pulse):
        pulse = data
        if pulse.v0 is None and v0 is None:
            raise FitError("the test has no impact speed; give v0= (m/s)")
        if pulse.mass is None and mass is None:
            raise FitError("the test has no mass; give mass= (kg)")
        check_time(pulse.time, source=pulse.source)
        if prepare and not pulse.is_prepared:
            pulse = prepare_test(pulse, v0=v0, mass=mass, sign="auto", cfc=CFC)
        else:
            pulse = pulse if v0 is None else pulse.with_v0(v0)
            pulse = pulse if mass is None else pulse.with_mass(mass)
        kin = pulse.integrate()
        # a measured test is held against real crashes before anything is fitted to it
        check_test(kin.window(0.0, None) if kin.time[0] < 0 else kin, source=pulse.source)
    else:
        raise TypeError(f"fit needs a Pulse or Kinematics, got {type(data).__name__}")
    if kin.time[0] < 0:
        kin = kin.window(0.0, None)
    return kin


def filter_class(data, cfc=None, *, prepare=True):
    """The CFC class of the test's acceleration as a fit compares it (None: unfiltered).

    The class the test's acceleration carries once `as_kinematics` has
    prepared it: for a `Pulse` the class its channel records
    (``channel.filter_class``), after the preparation where it is prepared
    (CFC 60, or the channel's own class where that is lower); for
    `Kinematics`, which record no class, None unless `cfc` gives it. A fit
    filters the model's acceleration with this class before comparing it
    with the test's, and a comparison counts the test's independent samples
    by its bandwidth.

    Parameters
    ----------
    data : Pulse or Kinematics
        The test.
    cfc : float, optional
        The class, where the caller knows it (e.g. kinematics integrated
        from a CFC 60 pulse); it overrides what `data` records.
    prepare : bool, optional
        Whether the fit prepares a Pulse (as `as_kinematics`).

    Examples
    --------
    >>> import crashctl as cc
    >>> filter_class(cc.datasets.nhtsa_10146(prepared=False))
    60.0
    >>> filter_class(cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)) is None
    True
    """
    from ..pulse import Pulse

    if cfc is not None:
        if isinstance(cfc, bool) or not isinstance(cfc, (int, float, np.number)) \
                or not np.isfinite(float(cfc)) or float(cfc) <= 0:
            raise FitError(f"cfc must be a positive channel frequency class (60, 180, 600, 1000) "
                           f"or None, got {cfc!r}")
        return float(cfc)
    if not isinstance(data, Pulse):
        return None
    old = data.channel.filter_class
    if prepare and not data.is_prepared:
        # as `crashctl.io.prepare_test`: a channel filtered at CFC or lower is not filtered again
        return float(old) if old is not None and old <= CFC else float(CFC)
    return None if old is None else float(old)


def fit_window(kin, window):
    """The fitted span ``(start, stop)`` [s] and the rule that chose it.

    Parameters
    ----------
    kin : Kinematics
        The test from impact on.
    window : {'end', 'separation', 'tm'} or (start, stop)
        As for `crashctl.fit`.
    """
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
            raise FitError(f"unknown window {window!r}; expected 'tm', 'separation', 'end' "
                           "or (start, stop) in seconds")
        if not np.isfinite(stop):
            event = "maximum crush" if window == "tm" else "separation"
            raise FitError(f"window {window!r}: the test has no {event} in its record "
                           f"(0–{kin.time[-1]:.4f} s); use window='end' or explicit times")
        return (0.0, float(stop)), rule
    try:
        start, stop = (float(w) for w in window)
    except (TypeError, ValueError):
        raise FitError(f"window must be 'tm', 'separation', 'end' or (start, stop) in seconds, "
                       f"got {window!r}") from None
    if not (0 <= start < stop) or start > kin.time[-1] or stop < kin.time[0]:
        raise FitError(f"window ({start}, {stop}) s is outside the data (0–{kin.time[-1]:.4f} s) "
                       "or empty")
    return (start, stop), "explicit"


def objective_weights(objective, weights):
    """The weights of crush, velocity, acceleration of an objective or explicit weights.

    ``'crush'`` weighs the crush alone (residuals in metres, the paper's
    fit), ``'kinematics'`` crush and velocity equally, ``'all'`` crush,
    velocity and acceleration equally; with more than one signal each
    signal's residual is divided by its RMS over the window, so equal
    weights mean equal relative importance.

    Parameters
    ----------
    objective : {'crush', 'kinematics', 'all'}
    weights : dict or None
        Explicit weights by signal; they override `objective`.

    Examples
    --------
    >>> objective_weights("kinematics", None)
    {'crush': 1.0, 'velocity': 1.0}
    """
    if weights is not None:
        bad = set(weights) - set(_SIGNALS)
        if bad:
            raise FitError(f"weights may name {', '.join(_SIGNALS)}; got {', '.join(sorted(bad))}")
        w = {k: float(v) for k, v in weights.items() if float(v) > 0}
        if not w or any(not np.isfinite(v) or v < 0 for v in weights.values()):
            raise FitError(f"weights must be finite, non-negative and not all zero, got {weights!r}")
        return w
    if objective not in _OBJECTIVES:
        raise FitError(f"unknown objective {objective!r}; expected one of "
                       f"{', '.join(_OBJECTIVES)} or weights={{'crush': .., 'velocity': .., "
                       "'acceleration': ..}}")
    return dict(_OBJECTIVES[objective])


#: the kind of a model output, by the first letter of its name (x1, v1, a1)
_KINDS = {"x": "crush", "v": "velocity", "a": "acceleration"}
#: units of the signals a fit may compare, by kind
UNITS = {"crush": "m", "velocity": "m/s", "acceleration": "m/s²", "force": "N"}


@dataclass(frozen=True, eq=False)
class Measured:
    """A measured signal other than the test's own kinematics, on the fitted window.

    Attributes
    ----------
    name : str
        ``"force"`` (the barrier force) or the model output it is compared
        with (``"a1"``, the front mass's acceleration of `TwoMass`).
    kind : {'force', 'crush', 'velocity', 'acceleration'}
    values : ndarray
        The measured samples on the window's times, in SI units.
    cfc : float or None
        The filter class of the record: the model's signal is filtered with
        it before it is compared (None: compared as it is).
    """

    name: str
    kind: str
    values: np.ndarray
    cfc: float | None = None

    @property
    def unit(self):
        return UNITS[self.kind]

    def row(self, cls, p, A, C):
        """The output row c (..., n) with signal = c·z of model class `cls` at parameters `p`."""
        if self.kind == "force":
            return barrier_row(cls, p, C)
        return C[..., cls._crash_output_rows[3 + cls.extra_outputs.index(self.name)], :]


def barrier_row(cls, p, C):
    """The row c with barrier force = c·z (per the model's ``barrier_elements``).

    A single-mass model's junctions are massless, so its barrier force is
    the force on the mass, −m·a (as `crashctl.models.response.CrashResponse`
    defines it).
    """
    names = getattr(cls, "barrier_elements", None)
    if names is None:
        if len(cls.parameters_with_role("mass")) > 1:
            raise FitError(f"{cls.__name__} has several masses and declares no barrier_elements, "
                           "so its barrier force is not defined; a force cannot be fitted")
        m = p[cls.parameters_with_role("mass")[0]]
        return -np.asarray(m)[..., None] * C[..., cls._crash_output_rows[2], :]
    springs, dampers = cls._elements(p)
    rows = {name: np.asarray(k)[..., None] * s for name, k, s in springs}
    rows.update({name: np.asarray(c)[..., None] * d for name, c, d in dampers})
    return sum(rows[n] for n in names)


def channel_kind(cls, name):
    """The kind (crush, velocity, acceleration) of the further output `name` of `cls`.

    Raises
    ------
    FitError
        If `cls` has no such output.

    Examples
    --------
    >>> import crashctl as cc
    >>> channel_kind(cc.TwoMass, "a1")
    'acceleration'
    """
    outputs = tuple(getattr(cls, "extra_outputs", ()))
    if not isinstance(name, str) or name not in outputs or name[:1] not in _KINDS:
        have = (f"its further outputs are {', '.join(outputs)}" if outputs
                else "it has no outputs besides the measured mass's crush, velocity and "
                     "acceleration")
        raise FitError(f"channel {name!r} is not an output of {cls.__name__}: {have}")
    return _KINDS[name[0]]


def measured_signals(cls, kin, seg, force=None, channels=None, *, prepare=True):
    """The further measured signals of a fit, each on the window's samples (`Measured`).

    Parameters
    ----------
    cls : model class
    kin : Kinematics
        The test from impact on.
    seg : Kinematics
        Its fitted window.
    force : BarrierForce, optional
        As for `crashctl.fit`.
    channels : dict, optional
        As for `crashctl.fit`: output name -> Pulse, Kinematics or samples
        on the test's times ``kin.time``.
    prepare : bool, optional
        Prepare a force record that is not yet prepared and starts before
        impact (`BarrierForce.prepare`), and a channel Pulse that is not yet
        prepared (as the test).

    Returns
    -------
    list of Measured

    Raises
    ------
    FitError
        A signal that cannot be put on the test's samples (another length,
        a record that does not cover the window or is sampled more coarsely
        than the test), a non-finite sample, a channel the model does not
        have.
    """
    from ..forces import BarrierForce

    out = []
    if force is not None:
        if not isinstance(force, BarrierForce):
            raise FitError(f"force must be a BarrierForce (crashctl.read_barrier_force), got "
                           f"{type(force).__name__}")
        if getattr(cls, "barrier_elements", None) is None \
                and len(cls.parameters_with_role("mass")) > 1:
            raise FitError(f"{cls.__name__} has several masses and declares no "
                           "barrier_elements, so its barrier force is not defined; a force "
                           "cannot be fitted to it")
        # a record from before impact is raw, as read; one from impact on is taken as it is
        if prepare and not force.is_prepared and force.time[0] < 0:
            force = force.prepare()
        values = _on_window("force", force.time, force.force, kin, seg)
        out.append(Measured("force", "force", values, force.filter_class))
    if channels is not None:
        if not isinstance(channels, dict):
            raise FitError(f"channels must be a dict of model output -> record, e.g. "
                           f"{{'a1': pulse}}, got {type(channels).__name__}")
        for name, record in channels.items():
            kind = channel_kind(cls, name)
            values, cfc = _channel_samples(name, kind, record, kin, seg, prepare)
            out.append(Measured(name, kind, values, cfc))
    return out


def _channel_samples(name, kind, record, kin, seg, prepare):
    """A channel's samples of `kind` on the window and its filter class."""
    from ..io import prepare_test
    from ..pulse import Pulse

    if isinstance(record, Pulse):
        pulse = record
        if prepare and not pulse.is_prepared:
            pulse = prepare_test(pulse, v0=kin.v0, mass=kin.mass, sign="auto", cfc=CFC)
        else:
            pulse = pulse.with_v0(kin.v0)
        if pulse.mass is None and kin.mass is not None:
            pulse = pulse.with_mass(kin.mass)
        ch = pulse.integrate()
        cfc = pulse.channel.filter_class
        return _on_window(name, ch.time, getattr(ch, kind), kin, seg), \
            (None if kind != "acceleration" or cfc is None else float(cfc))
    if isinstance(record, Kinematics):
        return _on_window(name, record.time, getattr(record, kind), kin, seg), None
    try:
        values = np.asarray(record, dtype=float)
    except (TypeError, ValueError):
        raise FitError(f"channel {name!r} must be a Pulse, Kinematics or an array of samples, "
                       f"got {type(record).__name__}") from None
    if values.ndim != 1 or values.size != kin.time.size:
        raise FitError(f"channel {name!r} has {values.size} samples (shape {values.shape}); an "
                       f"array of samples must hold one per sample of the test from impact on "
                       f"({kin.time.size}, t = 0 ... {kin.time[-1]:.6g} s)")
    return _on_window(name, kin.time, values, kin, seg), None


def _on_window(name, time, values, kin, seg):
    """`values` (at `time`) on the window's samples; FitError where they cannot be put there."""
    time = np.asarray(time, float)
    values = np.asarray(values, float)
    if values.shape != time.shape:
        raise FitError(f"the {name} record has {values.size} values for {time.size} times")
    if time.size < 2:
        raise FitError(f"the {name} record has {time.size} sample(s); it needs at least 2")
    step = float(np.median(np.diff(time)))
    tol = 1e-6 * min(step, float(np.median(np.diff(kin.time))))
    t = seg.time
    if t[0] < time[0] - tol or t[-1] > time[-1] + tol:
        raise FitError(f"the {name} record covers {time[0]:.6g} ... {time[-1]:.6g} s and not the "
                       f"fitted window {t[0]:.6g} ... {t[-1]:.6g} s")
    i = np.searchsorted(time, t[0] - tol)
    same = (i + t.size <= time.size
            and np.abs(time[i:i + t.size] - t).max() <= tol)
    if same:
        out = values[i:i + t.size]
    else:
        test_step = float(np.median(np.diff(kin.time)))
        if step > test_step * (1 + 1e-6):
            raise FitError(f"the {name} record is on another time base than the test, sampled "
                           f"every {step:.6g} s, more coarsely than the test ({test_step:.6g} s), "
                           f"so it cannot be resampled onto the test's samples without inventing "
                           f"values; resample the test to its base or give the {name} on the "
                           f"test's times")
        inside = (time >= t[0] - step) & (time <= t[-1] + step)
        bad = ~np.isfinite(values[inside])
        if bad.any():
            raise FitError(f"the {name} record has {int(bad.sum())} non-finite value(s) in the "
                           f"fitted window (first at t = {time[inside][bad][0]:.6g} s)")
        out = np.interp(t, time, values)
    bad = ~np.isfinite(out)
    if bad.any():
        raise FitError(f"the {name} record has {int(bad.sum())} non-finite value(s) in the fitted "
                       f"window (first at t = {t[bad][0]:.6g} s)")
    return np.ascontiguousarray(out)


def signal_weights(objective, weights, measured=()):
    """The weights of the test's kinematics and of the further measured signals.

    As `objective_weights`, with the further signals' names (``"force"``,
    channel names) allowed in `weights`; a further signal that `weights`
    does not name, or every further signal where `weights` is None, weighs
    1 (weight 0 leaves it out).

    Parameters
    ----------
    objective : {'crush', 'kinematics', 'all'}
    weights : dict or None
    measured : sequence of str
        The names of the further signals.

    Examples
    --------
    >>> signal_weights("crush", None, ("force",))
    {'crush': 1.0, 'force': 1.0}
    >>> signal_weights("crush", {"crush": 1, "force": 0.5}, ("force",))
    {'crush': 1.0, 'force': 0.5}
    """
    measured = tuple(measured)
    if not measured:
        return objective_weights(objective, weights)
    if weights is None:
        base = objective_weights(objective, None)
        return {**base, **{name: 1.0 for name in measured}}
    if not isinstance(weights, dict):
        raise FitError(f"weights must be a dict by signal name, got {weights!r}")
    allowed = _SIGNALS + measured
    bad = set(weights) - set(allowed)
    if bad:
        raise FitError(f"weights may name {', '.join(allowed)} (the test's kinematics and the "
                       f"measured signals given); got {', '.join(sorted(map(str, bad)))}")
    try:
        values = {k: float(v) for k, v in weights.items()}
    except (TypeError, ValueError):
        raise FitError(f"weights must be numbers, got {weights!r}") from None
    values = {**{name: 1.0 for name in measured if name not in values}, **values}
    if any(not np.isfinite(v) or v < 0 for v in values.values()) \
            or not any(v > 0 for v in values.values()):
        raise FitError(f"weights must be finite, non-negative and not all zero, got {weights!r}")
    return {k: values[k] for k in allowed if values.get(k, 0) > 0}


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
    from .. import _kernels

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
# the free parameters of a model, in log space

class _Problem:
    """Maps free log-parameters to a model's parameters; residuals and Jacobians.

    The free parameters are the model's declared parameters that are not
    ``fixed``, in declaration order, each with its role; a model with two
    masses adds their split ``<first mass>/M`` (role ``"split"``) unless
    `mass_split` holds it.

    `cfc` is the filter class of the test's acceleration (`filter_class`),
    None where it is unfiltered. Where it is given and the objective weighs
    the acceleration, the model's acceleration is filtered with it before
    it is compared: computed from impact on the test's time base to
    `record_end` (the end of the test's record, which the test's filter
    reflected about; default the window's end) or until the filter has
    forgotten the samples beyond the window, filtered as if zero before
    impact, then cut to the window. Crush and velocity are compared as
    they are (the filter leaves such smooth signals unchanged). The filter
    needs every sample: on a thinned record (``stride > 1``, the coarse
    stages that rank and settle the starting points) the exact acceleration
    is compared instead, and the polish on every sample minimises the
    filtered objective.
    """

    def __init__(self, cls, data, v0, mass, weights, mass_split=None, *, cfc=None,
                 record_end=None, measured=()):
        self.cls = cls
        self.v0 = v0
        self.mass = mass
        self.t = data.time
        self.dt = modal._uniform_step(self.t)
        self.weights = weights
        kinematic = [s for s in _SIGNALS if weights.get(s, 0) > 0]
        #: the further measured signals weighed, after the test's kinematics
        self.measured = [m for m in measured if weights.get(m.name, 0) > 0]
        for m in self.measured:
            if m.values.shape != self.t.shape:
                raise FitError(f"the measured {m.name} has {m.values.size} samples on the window, "
                               f"the test {self.t.size}")
        self.orders = [_SIGNALS.index(s) for s in kinematic]
        self.signals = kinematic + [m.name for m in self.measured]
        rows = [getattr(data, s) for s in kinematic] + [m.values for m in self.measured]
        self.data = np.stack(rows)
        if self.signals == ["crush"]:
            # the paper's objective: residuals in metres, so SSE and RMSE are MATLAB's
            self.scale = np.ones(1)
        else:
            # each signal in units of its own RMS: the weights are dimensionless
            self.scale = np.array([weights[s] / max(np.sqrt(np.mean(y ** 2)), 1e-300)
                                   for s, y in zip(self.signals, rows)])
        specs = cls.parameter_specs()
        names = [s.name for s in specs if not s.fixed]
        self.roles = {s.name: s.role for s in specs}
        # the test gives the total mass; where a model has two, their split is fitted
        self.masses = cls.parameters_with_role("mass")
        if len(self.masses) > 2:
            raise FitError(f"{cls.__name__} has {len(self.masses)} masses; a fit splits the "
                           "test's mass between at most two")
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
        #: the test's filter class, kept for the result's statistics even where unused here
        self.test_cfc = None if cfc is None else float(cfc)
        self.cfc = None
        #: (row of the signals, class) of each signal filtered before it is compared
        self._filters = []
        if self.test_cfc is not None and "acceleration" in self.signals:
            self._filters.append((self.signals.index("acceleration"), self.test_cfc))
        self._filters += [(len(kinematic) + i, float(m.cfc)) for i, m in enumerate(self.measured)
                          if m.cfc is not None]
        if self._filters:
            self._filter_setup(record_end)

    def _filter_setup(self, record_end):
        """The time base on which the model's acceleration is computed and filtered."""
        if self.dt is None:
            name, cfc = self.signals[self._filters[0][0]], self._filters[0][1]
            raise FitError(f"the model's {name} is filtered like the measured one (CFC "
                           f"{cfc:g}), which needs uniformly sampled data; the "
                           "test's samples are not evenly spaced")
        # the flag of the filtered path; the longest memory sets how far past the window to compute
        self.cfc = min(c for _, c in self._filters)
        t0, n = float(self.t[0]), self.t.size
        # from impact (the response is zero before it) ...
        before = int(np.floor(t0 / self.dt + 1e-6))
        # ... to the record's end or until the backward pass has forgotten what lies beyond
        end = float(self.t[-1]) if record_end is None else float(record_end)
        after = int(np.clip(np.floor((end - float(self.t[-1])) / self.dt + 1e-6), 0,
                            _memory(self.dt, self.cfc)))
        self._grid = np.ascontiguousarray(t0 + self.dt * np.arange(-before, n + after))
        self._grid[:before + 1] = np.maximum(self._grid[:before + 1], 0.0)
        self._inside = slice(before, before + n)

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

    def _families(self, theta, jacobian):
        """Each group of signals one compiled pass gives: (num, den, dnum, dden, orders, rows).

        The test's kinematics are derivatives of the measured crush; each
        further signal is an output row of the state with its own numerator.
        `rows` are the groups' rows among the signals.
        """
        families = []
        if self.orders:
            families.append((*self._polynomials(theta, jacobian), self.orders,
                             slice(0, len(self.orders))))
        if not self.measured:
            return families
        N = theta.shape[0]
        th = theta[:, None, :] + self._steps[None] if jacobian else \
            theta[:, None, :].astype(complex)
        p = self.params(th)
        A, _, z1, C, _ = self.cls._arrays(p)
        n = A.shape[-1]
        for i, m in enumerate(self.measured):
            num, den = state_space_polynomials(A, z1, m.row(self.cls, p, A, C))
            # every numerator n long, so that one compiled signature serves every output
            num = [np.zeros(A.shape[:-2])] * (n - len(num)) + list(num)
            num = np.stack(np.broadcast_arrays(*num), axis=-1)
            den = np.stack(np.broadcast_arrays(*den), axis=-1)
            dnum = num[:, 1:].imag / _STEP if jacobian else np.zeros((N, 0, n))
            dden = den[:, 1:].imag / _STEP if jacobian else np.zeros((N, 0, n + 1))
            k = len(self.orders) + i
            families.append((np.ascontiguousarray(num[:, 0].real),
                             np.ascontiguousarray(den[:, 0].real), np.ascontiguousarray(dnum),
                             np.ascontiguousarray(dden), [0], slice(k, k + 1)))
        return families

    def _thinned(self, stride):
        """Times, their step (None if not uniform) and the weighted data at every `stride`-th sample."""
        cached = self._cache.get(stride)
        if cached is None:
            t = np.ascontiguousarray(self.t[::stride])
            target = np.ascontiguousarray(self.data[:, ::stride] * self.scale[:, None])
            cached = self._cache[stride] = (t, None if self.dt is None else self.dt * stride, target)
        return cached

    def evaluate(self, theta, jacobian=True, stride=1):
        """Model signals Y (N, O, T) and dY/dtheta (N, p, O, T) at every `stride`-th sample.

        The acceleration is filtered where the problem filters it (`cfc`).
        """
        theta = np.atleast_2d(theta)
        if self.cfc is not None and stride == 1:
            return self._filtered(theta, jacobian, stride)
        t, dt, _ = self._thinned(stride)
        return self._evaluate(theta, jacobian, t, dt)

    def _filtered(self, theta, jacobian, stride=1):
        """`evaluate` with the model's acceleration filtered like the test's.

        The signals are computed on the full time base, from impact to past
        the window, filtered and cut to the window (and thinned by
        `stride`); the filter is linear, so the Jacobian's columns are
        filtered as the signals are.
        """
        Y, J = self._evaluate(theta, jacobian, self._grid, self.dt)
        bad = ~np.isfinite(Y).all(axis=(1, 2))
        Y[bad] = 0.0
        for a, cfc in self._filters:
            Y[:, a] = cfc_filter_from_rest(Y[:, a], self.dt, cfc)
        Y[bad] = np.inf
        window = slice(self._inside.start, self._inside.stop, stride)
        Y = np.ascontiguousarray(Y[..., window])
        if not jacobian:
            return Y, np.zeros(Y.shape[:1] + (0,) + Y.shape[1:])
        for a, cfc in self._filters:
            J[:, :, a] = cfc_filter_from_rest(J[:, :, a], self.dt, cfc)
        return Y, np.ascontiguousarray(J[..., window])

    def _evaluate(self, theta, jacobian, t, dt):
        """Model signals and their Jacobian at times `t` (uniform step `dt` or None)."""
        if self.measured:
            parts = [_rational_response(num, den, dnum, dden, t, orders, dt=dt)
                     for num, den, dnum, dden, orders, _ in self._families(theta, jacobian)]
            Y = np.concatenate([q[0] for q in parts], axis=1)
            J = np.concatenate([q[1] for q in parts], axis=2)
            status = np.max([q[5] for q in parts], axis=0)
        else:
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
        if self.cfc is not None and stride == 1:
            # the filter acts on stored signals: the residuals, then their normal equations
            r, J = self.residuals(theta, jacobian, stride)
            if not jacobian:
                J = np.zeros((theta.shape[0], 0, r.shape[1]))
            return _normal_equations(r, J)
        t, dt, target = self._thinned(stride)
        A = g = cost = status = 0
        # the cost and normal equations add up over the signals' groups
        for num, den, dnum, dden, orders, rows in self._families(theta, jacobian):
            *_, A_f, g_f, c_f, s_f = _rational_response(
                num, den, dnum, dden, t, orders, dt=dt, gain=self.v0 * self.scale[rows],
                target=target[rows], store=False)
            A, g, cost, status = A + A_f, g + g_f, cost + c_f, np.maximum(status, s_f)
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
        if self.measured:
            p = self.params(allp)
            A, _, z1, C, _ = self.cls._arrays(p)
            rows = [C[..., self.cls._crash_output_rows[o], :] for o in self.orders]
            rows += [np.broadcast_to(m.row(self.cls, p, A, C), C.shape[:-2] + C.shape[-1:])
                     for m in self.measured]
            Y = modal.modal_response(A, np.broadcast_to(z1, A.shape[:-1]),
                                     np.stack(rows, axis=-2), t)
        else:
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

    def physical(self, theta):
        """The model's parameters (floats, in declaration order) at one theta (p,)."""
        params = {k: float(np.asarray(v).ravel()[0]) for k, v in self.params(theta[None]).items()}
        return {k: params[k] for k in self.cls.parameter_names()}

    def standard_errors(self, params, se_theta):
        """Standard errors of the physical parameters from those of theta (delta method)."""
        se = {}
        for j, name in enumerate(self.names):
            if name == self.split_name:
                s = params[self.masses[0]] / self.mass
                se[self.masses[0]] = se[self.masses[1]] = self.mass * s * (1 - s) * se_theta[j]
            else:
                se[name] = params[name] * se_theta[j]
        return se

    def theta_of(self, initial):
        """Free log-parameters (p,) of a starting point given as physical parameters."""
        row = []
        for name in self.names:
            if name == self.split_name:
                m1 = initial.get(self.masses[0])
                if m1 is None:
                    row.append(np.log(0.3 / 0.7))
                else:
                    s = float(m1) / self.mass
                    row.append(np.log(s / (1 - s)))
                continue
            if name not in initial:
                raise FitError(f"initial guess lacks {name!r}; give {', '.join(self.names)}")
            value = float(initial[name])
            if not np.isfinite(value) or value <= 0:
                raise FitError(f"initial {name} must be a finite positive number, got {initial[name]!r}")
            row.append(np.log(value))
        return row
