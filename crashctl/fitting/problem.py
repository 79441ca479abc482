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
"""

import numpy as np

from .. import modal
from ..defaults import CFC
from ..errors import FitError
from ..kinematics import Kinematics
from ..plausibility import check_test, check_time

_SIGNALS = ("crush", "velocity", "acceleration")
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
    """

    def __init__(self, cls, data, v0, mass, weights, mass_split=None):
        self.cls = cls
        self.v0 = v0
        self.mass = mass
        self.t = data.time
        self.dt = modal._uniform_step(self.t)
        self.weights = weights
        self.signals = [s for s in _SIGNALS if weights.get(s, 0) > 0]
        self.orders = [_SIGNALS.index(s) for s in self.signals]
        self.data = np.stack([getattr(data, s) for s in self.signals])
        if set(self.signals) == {"crush"}:
            # the paper's objective: residuals in metres, so SSE and RMSE are MATLAB's
            self.scale = np.ones(1)
        else:
            self.scale = np.array([weights[s] / max(np.sqrt(np.mean(getattr(data, s) ** 2)), 1e-300)
                                   for s in self.signals])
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

    def _thinned(self, stride):
        """Times, their step (None if not uniform) and the weighted data at every `stride`-th sample."""
        cached = self._cache.get(stride)
        if cached is None:
            t = np.ascontiguousarray(self.t[::stride])
            target = np.ascontiguousarray(self.data[:, ::stride] * self.scale[:, None])
            cached = self._cache[stride] = (t, None if self.dt is None else self.dt * stride, target)
        return cached

    def evaluate(self, theta, jacobian=True, stride=1):
        """Model signals Y (N, O, T) and dY/dtheta (N, p, O, T) at every `stride`-th sample."""
        theta = np.atleast_2d(theta)
        t, dt, _ = self._thinned(stride)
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
        t, dt, target = self._thinned(stride)
        num, den, dnum, dden = self._polynomials(theta, jacobian)
        *_, A, g, cost, status = _rational_response(num, den, dnum, dden, t, self.orders, dt=dt,
                                                    gain=self.v0 * self.scale, target=target,
                                                    store=False)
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
