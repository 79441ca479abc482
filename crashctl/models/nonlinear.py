"""Nonlinear and staged loading laws: power-law, piecewise-linear, rate-dependent, tabulated.

A real front end loads in stages (bumper beam, crash boxes, rails, engine
block), and linear laws underestimate the peak deceleration of a measured
pulse. The laws here push the car back with a contact force

    F(x, x') = F_s(x) + F_d(x'),   m x'' = -F,

from x(0) = 0, x'(0) = v0, while that force is positive: contact ends when
it returns to zero (or the crush returns to zero), and the car then moves
freely at its rebound velocity. The laws:

=================  ==========================================  =====================
class (name)       contact force                               solution
=================  ==========================================  =====================
`PowerLaw`         k x^n + c x'                                ODE, events located
`TwoStage`         piecewise-linear k1, k2 (knot d1) + c x'     exact, segment by segment
`ThreeStage`       k1, k2, k3 (knots d1 < d2) + c x'           exact, segment by segment
`RateDamper`       k x + c |x'|^m sign(x')                     ODE, events located
`Tabulated`        F(x) interpolated in a measured curve        exact, segment by segment
=================  ==========================================  =====================

n = 1, a single stage (k1 = k2) and m = 1 are the Kelvin model up to
separation. They are `NonlinearModel` subclasses: declared parameters,
registered names, immutable, JSON round trip like every crashctl model, but
no state space — ``ss``, ``tf``, poles, ``crash_batch`` and `crashctl.sweep`
refuse them with a `ModelError`; ``crash`` and ``nlsys`` (a python-control
`NonlinearIOSystem`) are theirs, `crashctl.fit` fits them and
`crashctl.TwoPhase` takes them as loading laws.

A piecewise-linear law is linear in each segment between knots, so its
response is the closed-form solution of m x'' + c x' + k_i x + b_i = 0,
joined at the knots, the maximum crush and separation, each found exactly
(a first zero of a damped exponential in closed form, a knot crossing by
safeguarded Newton on a monotone function). That kernel is compiled with
numba on first use (cached per user, like `crashctl._kernels`) and is also
what a fit of a staged law evaluates; the power law and the rate damper are
integrated by `scipy.integrate.solve_ivp` (DOP853) with their events located
on the dense output.
"""

import math
import os
import sys
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from .._validation import positive_scalar, time_array
from ..errors import ModelError
from ..kinematics import Kinematics
from . import events as _events
from .base import CrashModel, parameter

__all__ = ["NonlinearModel", "NonlinearResponse", "PowerLaw", "TwoStage", "ThreeStage",
           "RateDamper", "Tabulated"]

#: relative tolerance of the ODE laws' integration in `crash`
_RTOL = 1e-12


# ---------------------------------------------------------------------------
# the compiled piecewise-linear kernel
#
# The functions below are plain Python on scalars (and so run without numba
# too); `_compiled` compiles them on first use. numba is imported only then,
# so importing crashctl stays light, and its cache goes to the per-user folder
# of `crashctl._kernels`: keyed by this file, which holds every function the
# kernel calls.

def _modes(p, w, tau):
    """Impulse response h, its derivative h1 and its integral H of u'' + p u' + w u = 0.

    Stable for every sign of w when p = 0 (a tabulated spring), and for
    w > 0 with damping (a staged law's stiffness).
    """
    if p == 0.0:
        if w > 0.0:
            r = math.sqrt(w)
            th = r * tau
            s = math.sin(0.5 * th) / r
            return math.sin(th) / r, math.cos(th), 2.0 * s * s
        if w < 0.0:
            r = math.sqrt(-w)
            th = r * tau
            s = math.sinh(0.5 * th) / r
            return math.sinh(th) / r, math.cosh(th), -2.0 * s * s
        return tau, 1.0, 0.5 * tau * tau
    a = -0.5 * p
    q = a * a - w
    if q > 0.0:
        r = math.sqrt(q)
        if r * tau < 1.0:
            e = math.exp(a * tau)
            ec = e * math.cosh(r * tau)
            h = e * math.sinh(r * tau) / r
        else:
            # the decaying exponentials one by one: cosh alone would overflow
            e1 = math.exp((a + r) * tau)
            e2 = math.exp((a - r) * tau)
            ec = 0.5 * (e1 + e2)
            h = 0.5 * (e1 - e2) / r
    elif q < 0.0:
        r = math.sqrt(-q)
        e = math.exp(a * tau)
        ec = e * math.cos(r * tau)
        h = e * math.sin(r * tau) / r
    else:
        e = math.exp(a * tau)
        ec = e
        h = e * tau
    return h, ec + a * h, (1.0 - ec + a * h) / w


def _first_zero(p, w, y0, dy0):
    """First tau > 0 where the free solution of u'' + p u' + w u = 0 with y(0) = y0,
    y'(0) = dy0 is zero (inf if never): in closed form."""
    a = -0.5 * p
    q = a * a - w
    beta = dy0 - a * y0
    if y0 == 0.0:
        return 0.0
    if q < 0.0:
        r = math.sqrt(-q)
        # y0 r cos(r tau) + beta sin(r tau) = 0: the direction (beta, -y0 r) in (0, pi)
        X, Y = beta, -y0 * r
        if Y < 0.0:
            X, Y = -X, -Y
        return math.atan2(Y, X) / r
    if beta == 0.0:
        return math.inf
    if q > 0.0:
        r = math.sqrt(q)
        z = -y0 * r / beta
        if z <= 0.0 or z >= 1.0:
            return math.inf
        return math.atanh(z) / r
    z = -y0 / beta
    return z if z > 0.0 else math.inf


def _state(p, w, g, v, tau):
    """Crush change, velocity and acceleration at tau into a segment (start velocity v,
    spring force g per unit mass at its start)."""
    h, h1, H = _modes(p, w, tau)
    h2 = -p * h1 - w * h
    return v * h - g * H, v * h1 - g * h, v * h2 - g * h1


def _crossing(p, w, g, v, du, hi):
    """tau in (0, hi] at which the crush change reaches du (monotone there), by safeguarded Newton."""
    lo = 0.0
    if not hi < math.inf:
        hi = abs(du / v) if v != 0.0 else 1.0
        for _ in range(200):
            u = _state(p, w, g, v, hi)[0]
            if (u - du) * (1.0 if du > 0 else -1.0) >= 0.0:
                break
            lo = hi
            hi *= 2.0
    tau = min(max(du / v, lo), hi) if v != 0.0 else 0.5 * (lo + hi)
    sign = 1.0 if du > 0 else -1.0
    for _ in range(100):
        u, du_dt, _ = _state(p, w, g, v, tau)
        f = (u - du) * sign
        if f == 0.0:
            return tau
        if f < 0.0:
            lo = tau
        else:
            hi = tau
        new = tau - (u - du) / du_dt if du_dt != 0.0 else 0.5 * (lo + hi)
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - tau) <= 1e-15 * tau or hi - lo <= 1e-15 * hi:
            return new
        tau = new
    return tau


def _peak_in(p, w, g, v, T, best, t_best, t0):
    """The largest deceleration on [0, T] of a segment (its ends and jerk zeros), against `best`."""
    for tau in (0.0, T):
        dec = -_state(p, w, g, v, tau)[2]
        if dec > best:
            best, t_best = dec, t0 + tau
    acc0 = -(g + p * v)
    jerk0 = -w * v - p * acc0
    snap0 = -w * acc0 - p * jerk0
    tau = _first_zero(p, w, jerk0, snap0)
    a = -0.5 * p
    q = a * a - w
    for _ in range(64):
        if not 0.0 < tau < T:
            break
        dec = -_state(p, w, g, v, tau)[2]
        if dec > best:
            best, t_best = dec, t0 + tau
        if q >= 0.0:
            break
        tau += math.pi / math.sqrt(-q)
    return best, t_best


def _pwl_kernel(X, F, S, c, m, v0, t, dt, out, ev, seg):
    """Exact response of m x'' = -(F_s(x) + c x') with F_s piecewise linear, until separation.

    X (K,) knots from X[0] = 0, F (K,) spring force there, S (K,) slope of
    each segment [X[j], X[j+1]) (the last one unbounded). Fills out (3, T)
    with crush, velocity, acceleration at times t (increasing, >= 0; dt > 0:
    uniform step, sampled by recurrence), ev with t_m, C, t_sep, v_sep, peak
    deceleration and its time, the peak of the loading phase and its time,
    a status (0 done, 1 never stops, 2 never separates) and the number of
    segments, and seg (rows of t0, x0, v0, segment, phase) with the segments.
    """
    p = c / m
    K = X.size
    n = t.size
    i = 0
    ts, xs, vs, j, phase = 0.0, 0.0, v0, 0, 0
    best, t_best, best_load, t_best_load = -math.inf, 0.0, -math.inf, 0.0
    t_m = C = t_sep = v_sep = math.nan
    status = 0
    nseg = 0
    for _ in range(seg.shape[0]):
        w = S[j] / m
        g = (F[j] + S[j] * (xs - X[j])) / m
        acc0 = -(g + p * vs)
        seg[nseg, 0], seg[nseg, 1], seg[nseg, 2] = ts, xs, vs
        seg[nseg, 3], seg[nseg, 4] = j, phase
        nseg += 1
        if phase == 0:
            tau = _first_zero(p, w, vs, acc0)
            event = 1
            if j + 1 < K:
                du = X[j + 1] - xs
                if not tau < math.inf or _state(p, w, g, vs, tau)[0] >= du:
                    tau = _crossing(p, w, g, vs, du, tau)
                    event = 2
            if not tau < math.inf:
                status = 1
                break
        else:
            if acc0 >= 0.0:
                tau, event = 0.0, 3
            else:
                jerk0 = -w * vs - p * acc0
                tau = _first_zero(p, w, acc0, jerk0)
                event = 3
                du = X[j] - xs
                if not tau < math.inf or _state(p, w, g, vs, tau)[0] <= du:
                    tau = _crossing(p, w, g, vs, du, tau) if du < 0.0 else 0.0
                    event = 4
                if not tau < math.inf:
                    status = 2
                    break
        best, t_best = _peak_in(p, w, g, vs, tau, best, t_best, ts)
        if phase == 0:
            best_load, t_best_load = best, t_best
        end = ts + tau
        # the samples of this segment: the first from its start, then by recurrence
        if i < n and t[i] <= end:
            u, v, a = _state(p, w, g, vs, t[i] - ts)
            out[0, i], out[1, i], out[2, i] = xs + u, v, a
            i += 1
            if dt > 0.0:
                h, h1, H = _modes(p, w, dt)
                while i < n and t[i] <= end:
                    gi = g + w * u
                    u, v = u + v * h - gi * H, v * h1 - gi * h
                    out[0, i], out[1, i], out[2, i] = xs + u, v, -(g + w * u + p * v)
                    i += 1
            else:
                while i < n and t[i] <= end:
                    u, v, a = _state(p, w, g, vs, t[i] - ts)
                    out[0, i], out[1, i], out[2, i] = xs + u, v, a
                    i += 1
        du, v_end, _ = _state(p, w, g, vs, tau)
        ts = end
        if event == 1:
            xs, vs, phase = xs + du, 0.0, 1
            t_m, C = ts, xs
        elif event == 2:
            j += 1
            xs, vs = X[j], v_end
        elif event == 3:
            xs, vs = xs + du, v_end
            t_sep, v_sep = ts, vs
            break
        else:
            if j == 0:
                xs, vs = 0.0, v_end
                t_sep, v_sep = ts, vs
                break
            xs, vs = X[j], v_end
            j -= 1
    if status == 0 and not t_sep == t_sep:
        status = 2
    # free flight after separation
    while i < n:
        if status != 0:
            out[0, i] = out[1, i] = out[2, i] = math.nan
        else:
            out[0, i], out[1, i], out[2, i] = xs + v_sep * (t[i] - t_sep), v_sep, 0.0
        i += 1
    ev[0], ev[1], ev[2], ev[3] = t_m, C, t_sep, v_sep
    ev[4], ev[5], ev[6], ev[7] = best, t_best, best_load, t_best_load
    ev[8], ev[9] = status, nseg


_KERNELS = ("_modes", "_first_zero", "_state", "_crossing", "_peak_in", "_pwl_kernel")


def _cache_locator():
    """Put this module's compiled kernels into crashctl's per-user numba cache."""
    from numba.core import caching, config

    from .. import _kernels

    base = getattr(_kernels, "_UserCacheLocator", None)
    if base is None or config.CACHE_DIR:
        return None
    here = os.path.abspath(__file__)

    class _Locator(base):
        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR or os.path.abspath(py_file) != here:
                return None
            return caching._SourceFileBackedLocatorMixin.from_function.__func__(cls, py_func,
                                                                                py_file)

    caching.CacheImpl._locator_classes.insert(1, _Locator)
    return _Locator(_pwl_kernel, here).get_cache_path()


@lru_cache(maxsize=None)
def _compiled():
    """The compiled piecewise-linear kernel (compiled once per installation, then cached)."""
    from numba import njit

    path = _cache_locator()
    if path is not None and not any(f.startswith("nonlinear._pwl_kernel")
                                    for f in (os.listdir(path) if os.path.isdir(path) else ())):
        print("crashctl: compiling the piecewise-linear kernel once (later runs load it)...",
              file=sys.stderr, flush=True)
    g = globals()
    # callees first: a compiled caller resolves them through this module's globals
    for name in _KERNELS:
        g[name] = njit(cache=True, nogil=True, error_model="numpy")(g[name])
    return g["_pwl_kernel"]


def piecewise_response(X, F, S, c, m, v0, t, dt=0.0):
    """Crush, velocity, acceleration (3, T) and the events of a piecewise-linear law.

    Parameters
    ----------
    X, F, S : array_like
        Knots [m] from 0, spring force there [N], slope of each segment [N/m]
        (the last one continues beyond the last knot).
    c, m : float
        Linear damping [N·s/m] (0, or with every slope positive) and mass [kg].
    v0 : float
        Impact speed [m/s].
    t : array_like
        Times [s], increasing, >= 0.
    dt : float, optional
        The step of a uniform `t` (samples then follow by recurrence), 0 if not uniform.

    Returns
    -------
    out : ndarray, shape (3, T)
    ev : dict
        ``t_m``, ``C``, ``t_sep``, ``v_sep``, ``peak``, ``t_peak``,
        ``peak_loading``, ``t_peak_loading``, ``status``, and ``segments``
        (rows of start time, crush, velocity, segment index, phase).
    """
    kernel = _compiled()
    X, F, S = (np.ascontiguousarray(a, dtype=float) for a in (X, F, S))
    t = np.ascontiguousarray(t, dtype=float)
    out = np.empty((3, t.size))
    ev = np.empty(10)
    seg = np.empty((4 * X.size + 8, 5))
    kernel(X, F, S, float(c), float(m), float(v0), t, float(dt), out, ev, seg)
    keys = ("t_m", "C", "t_sep", "v_sep", "peak", "t_peak", "peak_loading", "t_peak_loading")
    events = dict(zip(keys, ev[:8].tolist()))
    events["status"] = int(ev[8])
    events["segments"] = seg[:int(ev[9])].copy()
    return out, events


# ---------------------------------------------------------------------------
# the models

def _linear_only(model, what):
    name = model.__name__ if isinstance(model, type) else type(model).__name__
    return ModelError(f"{what} is defined for linear models only; {name} is a nonlinear law "
                      f"with no state space: use crash(v0) for its response, nlsys(v0) for a "
                      f"python-control NonlinearIOSystem, or crashctl.fit to fit it")


class NonlinearModel(CrashModel):
    """The protocol of the nonlinear single-mass laws (not instantiated directly).

    A subclass declares its parameters with `parameter` (the mass ``m``
    among them), a ``name``, and its contact force: `spring_force`,
    `spring_energy` (the work of the spring from 0 to x) and `damper_force`;
    `contact_force` is their sum.
    A piecewise-linear law gives `_table` and is solved exactly; any other
    law is integrated (`_integrate`). Everything that needs a state space
    (``ss``, ``tf``, poles, ``crash_batch``, `crashctl.sweep`) raises a
    `ModelError` that says what works instead.
    """

    linear = False
    in_compare = False
    #: a piecewise-linear law (exact segment solution) or an integrated one
    piecewise = False
    state_names = ("crush", "velocity")

    # -- what a linear model has and a nonlinear one has not -------------------------------
    @classmethod
    def _arrays(cls, p):
        raise _linear_only(cls, "a state-space form (_arrays)")

    @classmethod
    def _elements(cls, p):
        raise _linear_only(cls, "the element list (_elements)")

    @classmethod
    def crash_polynomials(cls, **params):
        """Not defined: a nonlinear law has no transfer function (raises `ModelError`).

        Parameters
        ----------
        **params
            Ignored: there are no polynomials to form.
        """
        raise _linear_only(cls, "crash_polynomials")

    @classmethod
    def crash_batch(cls, v0, t, outputs=("crush", "velocity", "acceleration"), **params):
        """Not defined for a nonlinear law (raises `ModelError`): use `crash` per design.

        Parameters
        ----------
        v0, t, outputs, **params
            As for a linear model's `crash_batch`; ignored here.
        """
        raise _linear_only(cls, "crash_batch")

    def ss(self):
        """Not defined: a nonlinear law has no state-space matrices; see `nlsys`."""
        raise _linear_only(self, "ss()")

    def tf(self):
        """Not defined: a nonlinear law has no transfer function; see `nlsys`."""
        raise _linear_only(self, "tf()")

    def crush_tf(self):
        """Not defined: a nonlinear law has no transfer function; see `nlsys`."""
        raise _linear_only(self, "crush_tf()")

    def characteristic_polynomial(self):
        """Not defined for a nonlinear law (raises `ModelError`)."""
        raise _linear_only(self, "characteristic_polynomial()")

    def poles(self):
        """Not defined for a nonlinear law (raises `ModelError`)."""
        raise _linear_only(self, "poles()")

    @property
    def pole_case(self):
        raise _linear_only(self, "pole_case")

    # -- the contact force --------------------------------------------------------------
    def spring_force(self, x):
        """The elastic part of the contact force [N] at crush x (zero for x <= 0).

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        raise NotImplementedError

    def spring_energy(self, x):
        """The work of the elastic force from 0 to crush x [J].

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        raise NotImplementedError

    def damper_force(self, v):
        """The rate-dependent part of the contact force [N] at crush rate v.

        Parameters
        ----------
        v : array_like
            Crush rate x' [m/s].
        """
        raise NotImplementedError

    def contact_force(self, x, v):
        """The contact force F(x, x') [N] while in contact (no clipping).

        Not named ``force``: that is the force column of a `Tabulated` law.

        Parameters
        ----------
        x : array_like
            Crush [m].
        v : array_like
            Crush rate x' [m/s].
        """
        return self.spring_force(x) + self.damper_force(v)

    # -- responses ---------------------------------------------------------------------
    def _solution(self, v0, t, rtol=_RTOL):
        """Crush, velocity, acceleration (3, T) at times t, the events and the damper work."""
        return _integrate(self, v0, t, rtol)

    def events(self, v0):
        """The exact events of a crash at `v0` [m/s], whatever a response's time grid.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].

        Returns
        -------
        dict
            ``max_crush`` [m], ``time_of_max_crush`` [s], ``separation_time``
            [s], ``rebound_velocity`` [m/s], ``restitution``,
            ``peak_deceleration`` [m/s²] and ``time_of_peak_deceleration`` [s]
            (of the contact phase), ``peak_loading_deceleration`` and its time
            (up to the maximum crush).
        """
        return _event_metrics(self, positive_scalar("v0", v0))

    def default_time(self, v0, n=2001):
        """Impact through separation and on to 1.25 × the separation time.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        n : int, optional
            Number of samples.
        """
        return np.linspace(0.0, 1.25 * self.events(v0)["separation_time"], n)

    def crash(self, v0, t=None):
        """Crash response at impact speed `v0` [m/s], events found exactly.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        t : array_like, optional
            Times [s], increasing, ``t >= 0``. Default: `default_time`.

        Returns
        -------
        NonlinearResponse
        """
        v0 = positive_scalar("v0", v0)
        t = self.default_time(v0) if t is None else time_array(t)
        if t[0] < 0:
            raise ModelError(f"crash times must be >= 0 (t = 0 is first contact), got t[0] = {t[0]}")
        return NonlinearResponse(self, v0, t)

    def initial_state(self, v0):
        """The `nlsys` state at impact: no crush, velocity v0.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        """
        return np.array([0.0, positive_scalar("v0", v0)])

    def nlsys(self, v0=None):
        """The law as a `control.NonlinearIOSystem` (force in, kinematics out).

        Input ``F`` [N], an external force on the car toward the barrier;
        states ``crush``, ``velocity``; outputs ``crush`` [m], ``velocity``
        [m/s], ``acceleration`` [m/s²]. The barrier pushes with the law's
        force while the crush is not negative and that force is positive,
        and not at all otherwise (contact ends when the force returns to
        zero). Start it from `initial_state`.

        Parameters
        ----------
        v0 : float, optional
            Unused (the law does not depend on the impact speed); accepted so
            that every crashctl model's ``nlsys`` takes it.

        Examples
        --------
        >>> import control as ct
        >>> from crashctl.models.nonlinear import PowerLaw
        >>> sys = PowerLaw(k=8e5, n=1.5, c=5e3, m=1500.0).nlsys()
        >>> sys.ninputs, sys.noutputs, sys.nstates
        (1, 3, 2)
        """
        import control as ct

        m = self.m

        def contact(x, v):
            if x < 0.0:
                return 0.0
            return max(float(self.contact_force(x, v)), 0.0)

        def update(t, z, u, params):
            F = float(np.atleast_1d(u)[0])
            return np.array([z[1], (F - contact(z[0], z[1])) / m])

        def output(t, z, u, params):
            F = float(np.atleast_1d(u)[0])
            return np.array([z[0], z[1], (F - contact(z[0], z[1])) / m])

        return ct.nlsys(update, output, inputs=["F"], outputs=["crush", "velocity", "acceleration"],
                        states=list(self.state_names), name=self.name)

    # -- what a fit asks -----------------------------------------------------------------
    def _signals(self, v0, t, dt=0.0):
        """Crush, velocity, acceleration (3, T) at the times of a fit (fast; NaN if no
        solution)."""
        # a fit needs the signals alone: the peaks are searched for when asked
        return _integrate(self, v0, t, 1e-9, peaks=False)[0]

    @classmethod
    def _search(cls):
        """How a fit searches each free parameter: ``(name, kind)`` with kind ``"log"``,
        ``("range", lo, hi)`` (log-uniform between bounds, through a logistic),
        ``("after", name)`` (the log of the increment over another parameter) or
        ``("knot", name)`` (a crush between another knot, or 0 if name is None,
        and the test's maximum crush, through a logistic: a knot the crush
        never reaches leaves its stage unidentified)."""
        return tuple((s.name, "log") for s in cls.parameter_specs() if not s.fixed)

    @classmethod
    def _signals_of(cls, params, v0, t, dt=0.0):
        """`_signals` of the law with these parameters (a fit's trial point, already valid)."""
        return cls(**params)._signals(v0, t, dt)

    @classmethod
    def _starts(cls, x, F, v, v0, mass, k0, c0):
        """Starting points of a fit (dicts of the free parameters), from the test's
        loading curve (crush x [m], force F [N], velocity v [m/s] up to its maximum
        crush), its Kelvin stiffness k0 and the critical damping c0 of that stiffness."""
        raise NotImplementedError


def _hinge_fit(x, F, knots, v=None):
    """Stage stiffnesses and damping of the law closest to a loading curve, for given knots.

    The continuous piecewise-linear spring through the origin plus a linear
    damper, F ≈ F_s(x) + c v, is linear in the stiffness increments at the
    knots and in c: one linear least-squares solve. Fitting the spring alone
    would take the damper's force, largest at impact, for stiffness.

    Returns
    -------
    k : ndarray
        Positive stiffness of each stage [N/m].
    c : float
        Damping [N·s/m]: NaN if the fit asks for a negative one, or without `v`.
    """
    basis = [x] + [np.maximum(x - d, 0.0) for d in knots] + ([] if v is None else [v])
    coef, *_ = np.linalg.lstsq(np.stack(basis, axis=1), F, rcond=None)
    c = np.nan if v is None or not coef[-1] > 0 else float(coef[-1])
    k = np.cumsum(coef[:len(knots) + 1])
    return np.maximum(k, 1e-3 * max(np.abs(k).max(), 1.0)), c


def _staged_starts(x, F, v, c0, knot_sets, names):
    """Starting points of a staged law: for each set of knots (as shares of the test's
    maximum crush), the stages and damping fitted to the loading curve together, and
    the stages under fixed shares of the critical damping c0 (a measured curve's
    noise can make the fitted damping negative, or absurd; a fit ranks them all
    on a thinned record, at some 20 µs a start)."""
    C = x.max()
    out = []
    for shares in knot_sets:
        knots = [f * C for f in shares]
        k, c = _hinge_fit(x, F, knots, v)
        if np.isfinite(c):
            out.append(dict(zip(names, [*k, *knots, max(c, 1.0)])))
        for damping in (0.02 * c0, 0.2 * c0, 0.6 * c0):
            spring = _hinge_fit(x, F - damping * v, knots)[0]
            out.append(dict(zip(names, [*spring, *knots, max(damping, 1.0)])))
    return out


class _PiecewiseLinear(NonlinearModel):
    """A piecewise-linear spring with a linear damper: solved exactly between knots."""

    piecewise = True

    def _table(self):
        """Knots X [m] from 0, spring force F [N] there, slopes S [N/m] and the damping [N·s/m]."""
        raise NotImplementedError

    @cached_property
    def _tables(self):
        X, F, S, c = self._table()
        return (np.asarray(X, float), np.asarray(F, float), np.asarray(S, float), float(c))

    def _segment(self, x):
        X = self._tables[0]
        return np.clip(np.searchsorted(X, x, side="right") - 1, 0, X.size - 1)

    def spring_force(self, x):
        x = np.asarray(x, dtype=float)
        X, F, S, _ = self._tables
        j = self._segment(x)
        return np.where(x > 0, F[j] + S[j] * (x - X[j]), 0.0)

    def spring_energy(self, x):
        x = np.asarray(x, dtype=float)
        X, F, S, _ = self._tables
        E = np.concatenate([[0.0], np.cumsum(0.5 * (F[:-1] + F[1:]) * np.diff(X))])
        j = self._segment(x)
        d = x - X[j]
        return np.where(x > 0, E[j] + F[j] * d + 0.5 * S[j] * d * d, 0.0)

    def damper_force(self, v):
        return self._tables[3] * np.asarray(v, dtype=float)

    def _solution(self, v0, t, rtol=_RTOL):
        from .. import modal

        X, F, S, c = self._tables
        t = np.asarray(t, dtype=float)
        dt = modal._uniform_step(t) if t.size > 2 else None
        out, ev = piecewise_response(X, F, S, c, self.m, v0, t, 0.0 if dt is None else dt)
        _check_status(self, v0, ev["status"])
        return out, ev, lambda: _damper_work(self, v0, t, ev)

    def _signals(self, v0, t, dt=0.0):
        X, F, S, c = self._tables
        return piecewise_response(X, F, S, c, self.m, v0, t, dt)[0]

    @classmethod
    def _signals_of(cls, params, v0, t, dt=0.0):
        # a fit evaluates thousands of trial points, each valid by construction of
        # its search variables: the table straight from the numbers, no model object
        X, F, S, c = (np.array(a, dtype=float) for a in cls._table(_Values(params)))
        t = np.ascontiguousarray(t, dtype=float)
        out = np.empty((3, t.size))
        _compiled()(X, F, S, float(c), float(params["m"]), float(v0), t, float(dt), out,
                    np.empty(10), np.empty((4 * X.size + 8, 5)))
        # a law that never stops or never separates leaves NaN samples: a bad trial point
        return out


class _Values:
    """Parameters as attributes, for `_table` without a validated model."""

    def __init__(self, params):
        self.__dict__.update(params)


def _check_status(model, v0, status):
    if status == 1:
        raise ModelError(f"{model!r} never stops at v0 = {v0:g} m/s: its force does not bring "
                         "the car to rest")
    if status == 2:
        raise ModelError(f"{model!r} never separates at v0 = {v0:g} m/s")


def _damper_work(model, v0, t, ev):
    """Energy the linear damper has dissipated at times t [J]: Gauss–Legendre on every
    interval between samples, knots and events, up to separation."""
    X, F, S, c = model._tables
    if c == 0.0:
        return np.zeros_like(t)
    t_sep = ev["t_sep"]
    brk = np.unique(np.concatenate([[0.0], np.minimum(t, t_sep), ev["segments"][:, 0], [t_sep]]))
    nodes, weights = np.polynomial.legendre.leggauss(8)
    a, b = brk[:-1], brk[1:]
    tt = 0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * nodes
    v = piecewise_response(X, F, S, c, model.m, v0, tt.ravel())[0][1].reshape(tt.shape)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (b - a) * ((c * v * v) @ weights))])
    return np.interp(np.minimum(t, t_sep), brk, work)


@dataclass(frozen=True, repr=False)
class TwoStage(_PiecewiseLinear):
    """A two-stage front end: stiffness k1 up to the crush d1, then k2, with a damper c.

    The spring force is continuous, F_s = k1 x for x <= d1 and
    k1 d1 + k2 (x − d1) beyond; contact force F_s(x) + c x' while positive.
    Each stage is linear, so the response is exact segment by segment
    (`crashctl.models.nonlinear`); k1 = k2 is the Kelvin model up to separation.

    Parameters
    ----------
    k1, k2 : float
        Stiffness of the first and second stage [N/m].
    d1 : float
        Crush at which the second stage starts [m].
    c : float
        Damping [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> from crashctl.models.nonlinear import TwoStage
    >>> car = TwoStage(k1=2e5, k2=1.2e6, d1=0.3, c=1e4, m=1500.0)
    >>> r = car.crash(15.0)
    >>> round(r.max_crush, 4), round(1e3 * r.time_of_max_crush, 2)
    (0.6358, 69.51)
    """

    name = "two-stage"
    compare_two_phase = True
    k1: float = parameter("stiffness", "stiffness of the first stage")
    k2: float = parameter("stiffness", "stiffness of the second stage")
    d1: float = parameter("other", "crush at which the second stage starts", unit="m")
    c: float = parameter("damping", "damping")
    m: float = parameter("mass", "mass")

    def _table(self):
        return [0.0, self.d1], [0.0, self.k1 * self.d1], [self.k1, self.k2], self.c

    @classmethod
    def _search(cls):
        return (("k1", "log"), ("k2", "log"), ("d1", ("knot", None)), ("c", "log"))

    @classmethod
    def _starts(cls, x, F, v, v0, mass, k0, c0):
        shares = [(f,) for f in (0.15, 0.3, 0.45, 0.6, 0.75, 0.9)]
        return _staged_starts(x, F, v, c0, shares, ("k1", "k2", "d1", "c"))


@dataclass(frozen=True, repr=False)
class ThreeStage(_PiecewiseLinear):
    """A three-stage front end: k1 up to d1, k2 up to d2, then k3, with a damper c.

    The spring force is continuous and piecewise linear in the crush, the
    knots d1 < d2 are parameters (fitted like the stiffnesses); the contact
    force is F_s(x) + c x' while positive. Exact segment by segment.

    Parameters
    ----------
    k1, k2, k3 : float
        Stiffness of each stage [N/m].
    d1, d2 : float
        Crushes at which the second and third stages start [m], d1 < d2.
    c : float
        Damping [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> from crashctl.models.nonlinear import ThreeStage
    >>> car = ThreeStage(k1=3e5, k2=1e6, k3=4e5, d1=0.2, d2=0.45, c=8e3, m=1500.0)
    >>> r = car.crash(15.0)
    >>> bool(r.max_crush > 0.45), round(r.restitution, 3)
    (True, 0.686)
    """

    name = "three-stage"
    compare_two_phase = True
    k1: float = parameter("stiffness", "stiffness of the first stage")
    k2: float = parameter("stiffness", "stiffness of the second stage")
    k3: float = parameter("stiffness", "stiffness of the third stage")
    d1: float = parameter("other", "crush at which the second stage starts", unit="m")
    d2: float = parameter("other", "crush at which the third stage starts", unit="m")
    c: float = parameter("damping", "damping")
    m: float = parameter("mass", "mass")

    def __post_init__(self):
        super().__post_init__()
        if not self.d1 < self.d2:
            raise ModelError(f"the knots must increase: d1 = {self.d1!r} m must lie below "
                             f"d2 = {self.d2!r} m")

    def _table(self):
        f1 = self.k1 * self.d1
        return ([0.0, self.d1, self.d2], [0.0, f1, f1 + self.k2 * (self.d2 - self.d1)],
                [self.k1, self.k2, self.k3], self.c)

    @classmethod
    def _search(cls):
        return (("k1", "log"), ("k2", "log"), ("k3", "log"), ("d1", ("knot", None)),
                ("d2", ("knot", "d1")), ("c", "log"))

    @classmethod
    def _starts(cls, x, F, v, v0, mass, k0, c0):
        grid = (0.15, 0.3, 0.45, 0.6, 0.75, 0.9)
        shares = [(a, b) for i, a in enumerate(grid) for b in grid[i + 1:]]
        return _staged_starts(x, F, v, c0, shares, ("k1", "k2", "k3", "d1", "d2", "c"))


@dataclass(frozen=True, repr=False)
class PowerLaw(NonlinearModel):
    """A power-law spring with a linear damper: F = k x^n + c x'.

    n > 1 stiffens with the crush, n < 1 softens; n = 1 is the Kelvin model
    up to separation. Integrated by DOP853 with its events (maximum crush,
    separation when F returns to zero) located on the dense output.

    Parameters
    ----------
    k : float
        Stiffness coefficient [N/m^n].
    n : float
        Exponent of the crush (> 0).
    c : float
        Damping [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> from crashctl.models.nonlinear import PowerLaw
    >>> r = PowerLaw(k=8e5, n=1.5, c=5e3, m=1500.0).crash(15.0)
    >>> round(r.max_crush, 4), round(r.restitution, 3)
    (0.6943, 0.771)
    """

    name = "power-law"
    compare_two_phase = True
    aliases = ("powerlaw",)
    k: float = parameter("stiffness", "stiffness coefficient", unit="N/m^n")
    n: float = parameter("other", "exponent of the crush", unit="")
    c: float = parameter("damping", "damping")
    m: float = parameter("mass", "mass")

    def spring_force(self, x):
        """k xⁿ [N] (zero for x <= 0).

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        return self.k * np.maximum(np.asarray(x, dtype=float), 0.0) ** self.n

    def spring_energy(self, x):
        """k xⁿ⁺¹ / (n + 1) [J], the spring's work from 0 to x.

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        return self.k * np.maximum(np.asarray(x, dtype=float), 0.0) ** (self.n + 1) / (self.n + 1)

    def damper_force(self, v):
        """c v [N], a linear damper.

        Parameters
        ----------
        v : array_like
            Crush rate x' [m/s].
        """
        return self.c * np.asarray(v, dtype=float)

    def _crush_scale(self, v0):
        # the crush of the spring alone or of the damper alone, whichever stops the car sooner
        spring = ((self.n + 1) * 0.5 * self.m * v0 ** 2 / self.k) ** (1 / (self.n + 1))
        return min(spring, self.m * v0 / self.c)

    @classmethod
    def _search(cls):
        return (("k", "log"), ("n", ("range", 0.05, 20.0)), ("c", "log"))

    @classmethod
    def _starts(cls, x, F, v, v0, mass, k0, c0):
        keep = (x > 0.05 * x.max()) & (F > 0)
        if keep.sum() >= 2:
            n, logk = np.polyfit(np.log(x[keep]), np.log(F[keep]), 1)
            n = float(np.clip(n, 0.1, 10.0))
        else:
            n, logk = 1.0, np.log(k0)
        C = x.max()
        out = []
        for n0 in (n, 1.0):
            # the stiffness whose spring alone stores the test's energy at its maximum crush
            k = 0.5 * mass * v0 ** 2 * (n0 + 1) / C ** (n0 + 1)
            for c in (0.02 * c0, 0.2 * c0, 0.6 * c0):
                out.append(dict(k=k, n=n0, c=max(c, 1.0)))
        return out


@dataclass(frozen=True, repr=False)
class RateDamper(NonlinearModel):
    """A linear spring with a rate-dependent damper: F = k x + c |x'|^alpha sign(x').

    alpha < 1 is a damper that saturates with the speed (foam, honeycomb),
    alpha > 1 one that grows faster (a hydraulic orifice); alpha = 1 is the
    Kelvin model up to separation.

    Parameters
    ----------
    k : float
        Stiffness [N/m].
    c : float
        Damping coefficient [N·(s/m)^alpha].
    alpha : float
        Exponent of the velocity (> 0).
    m : float
        Mass [kg].

    Examples
    --------
    >>> from crashctl.models.nonlinear import RateDamper
    >>> r = RateDamper(k=4e5, c=2e4, alpha=0.5, m=1500.0).crash(15.0)
    >>> round(r.max_crush, 4), round(r.restitution, 3)
    (0.769, 0.684)
    """

    name = "rate-damper"
    k: float = parameter("stiffness", "stiffness")
    c: float = parameter("damping", "damping coefficient", unit="N·(s/m)^alpha")
    alpha: float = parameter("other", "exponent of the velocity", unit="")
    m: float = parameter("mass", "mass")

    def spring_force(self, x):
        """k x [N] (zero for x <= 0).

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        return self.k * np.maximum(np.asarray(x, dtype=float), 0.0)

    def spring_energy(self, x):
        """½ k x² [J], the spring's work from 0 to x.

        Parameters
        ----------
        x : array_like
            Crush [m].
        """
        return 0.5 * self.k * np.maximum(np.asarray(x, dtype=float), 0.0) ** 2

    def damper_force(self, v):
        """c |v|^α sign(v) [N], the rate-dependent damper.

        Parameters
        ----------
        v : array_like
            Crush rate x' [m/s].
        """
        v = np.asarray(v, dtype=float)
        return self.c * np.abs(v) ** self.alpha * np.sign(v)

    def _crush_scale(self, v0):
        # the crush of the spring alone or, for alpha < 2, of the damper alone
        # (m v dv = -c v^alpha dx), whichever stops the car sooner
        spring = v0 * np.sqrt(self.m / self.k)
        if self.alpha >= 2.0:
            return spring
        return min(spring, self.m * v0 ** (2.0 - self.alpha) / (self.c * (2.0 - self.alpha)))

    @classmethod
    def _search(cls):
        return (("k", "log"), ("c", "log"), ("alpha", ("range", 0.05, 20.0)))

    @classmethod
    def _starts(cls, x, F, v, v0, mass, k0, c0):
        out = []
        for alpha in (0.5, 1.0, 2.0):
            for c in (0.02 * c0, 0.2 * c0, 0.6 * c0):
                # the damping force of the Kelvin guess at half the impact speed
                out.append(dict(k=k0, c=max(c * (0.5 * v0) ** (1 - alpha), 1e-3), alpha=alpha))
        return out


def _as_table(name, values):
    try:
        a = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{name} must be finite, got {a[~np.isfinite(a)][:3].tolist()} among "
                         "its values")
    return a


@dataclass(frozen=True, repr=False)
class Tabulated(_PiecewiseLinear):
    """A force–deflection curve as the law: F = F(x), interpolated linearly between points.

    The data-driven reference: `from_test` reads the curve a test drew in
    its loading phase (F = −m a against the crush, up to the maximum
    crush), and any (crush, force) arrays — a barrier-force curve — are
    taken as they are. Between the points the force is linear in the
    crush, so the response is exact segment by segment; beyond the last
    point the force stays at its last value. Loading and unloading follow
    the same curve (an elastic law): `crashctl.TwoPhase` unloads it
    elastically from the maximum crush instead.

    Parameters
    ----------
    crush : sequence of float
        Crush [m], strictly increasing, >= 0 (a point (0, 0) is put in front
        of a curve that starts later).
    force : sequence of float
        Force [N] at each crush, >= 0.
    m : float
        Mass [kg].

    Examples
    --------
    >>> from crashctl.models.nonlinear import Tabulated
    >>> law = Tabulated(crush=[0.0, 0.2, 0.6], force=[0.0, 1e5, 3e5], m=1500.0)
    >>> r = law.crash(10.0)
    >>> round(r.max_crush, 4), round(r.restitution, 6)
    (0.5477, 1.0)
    """

    name = "tabulated"
    crush: tuple = field(metadata={})
    force: tuple = field(metadata={})
    m: float = parameter("mass", "mass")
    #: the table's fields (model data, saved with the model)
    data_fields = ("crush", "force")

    def __post_init__(self):
        super().__post_init__()
        x, f = _as_table("crush", self.crush), _as_table("force", self.force)
        if x.size != f.size or x.size < 2:
            raise ModelError(f"crush and force must have the same length, at least 2, got "
                             f"{x.size} and {f.size} values")
        if x[0] < 0 or not np.all(np.diff(x) > 0):
            raise ModelError("crush must start at 0 m or above and increase strictly; clean a "
                             "measured curve first (Tabulated.from_curve)")
        if np.any(f < 0):
            raise ModelError(f"force must be >= 0 N (the barrier only pushes), got {f.min():g} N")
        if x[0] > 0:
            x, f = np.concatenate([[0.0], x]), np.concatenate([[0.0], f])
        object.__setattr__(self, "crush", tuple(x.tolist()))
        object.__setattr__(self, "force", tuple(f.tolist()))

    def fit_notes(self):
        """What a fit of this law is: the test's own curve, nothing searched."""
        # `crashctl.fit` builds a tabulated law with `from_test`
        return ["the law is the test's own loading curve (F = -m a against the crush up "
                "to its maximum); nothing was searched"]

    @classmethod
    def from_curve(cls, crush, force, m):
        """The law of a measured curve, cleaned: crush made strictly increasing, force >= 0.

        Samples whose crush does not exceed every earlier one are dropped
        (a force–deflection curve is a function of the crush), a negative
        force is taken as zero (the barrier cannot pull).

        Parameters
        ----------
        crush, force : array_like
            Crush [m] and force [N], sample by sample.
        m : float
            Mass [kg].

        Examples
        --------
        >>> from crashctl.models.nonlinear import Tabulated
        >>> Tabulated.from_curve([0, 0.1, 0.1, 0.3], [0, 5e4, 6e4, -1.0], m=1000.0).force
        (0.0, 50000.0, 0.0)
        """
        x, f = _as_table("crush", crush), _as_table("force", force)
        if x.size != f.size:
            raise ModelError(f"crush and force must have the same length, got {x.size} and "
                             f"{f.size} values")
        x = np.maximum(x, 0.0)
        keep = np.concatenate([[True], x[1:] > np.maximum.accumulate(x)[:-1]])
        return cls(crush=x[keep], force=np.maximum(f[keep], 0.0), m=m)

    @classmethod
    def from_test(cls, kinematics, mass=None):
        """The test's own loading curve, F = −m a against the crush from impact to its maximum crush.

        Parameters
        ----------
        kinematics : Kinematics
            The test (t >= 0 used), with its mass unless `mass` is given.
        mass : float, optional
            Mass [kg].

        Examples
        --------
        >>> import crashctl as cc
        >>> from crashctl.models.nonlinear import Tabulated
        >>> test = cc.datasets.nhtsa_10146().integrate()
        >>> law = Tabulated.from_test(test)
        >>> bool(abs(law.crash(test.v0).max_crush - test.max_crush) < 0.01)
        True
        """
        kin = kinematics
        mass = kin.mass if mass is None else mass
        if mass is None:
            raise ModelError("the test has no mass; give mass= (kg)")
        t_m = kin.metrics.time_of_max_crush
        if not np.isfinite(t_m):
            raise ModelError("the test does not stop in its record: it has no loading phase "
                             "to read a force–deflection curve from")
        load = (kin.time >= 0) & (kin.time <= t_m)
        return cls.from_curve(kin.crush[load], -float(mass) * kin.acceleration[load], m=mass)

    def _table(self):
        X, F = np.asarray(self.crush), np.asarray(self.force)
        S = np.concatenate([np.diff(F) / np.diff(X), [0.0]])
        return X, F, S, 0.0

    def __repr__(self):
        return (f"Tabulated({len(self.crush)} points to {self.crush[-1]:.4g} m, "
                f"max force {max(self.force):.4g} N, m={self.m:.6g})")

    @classmethod
    def _search(cls):
        return ()


# ---------------------------------------------------------------------------
# integrated laws: DOP853 with located events

def _run(model, v0, rtol, y0, t0, events):
    """DOP853 from (t0, y0) to the first of `events`, on a horizon doubled until one occurs.

    The absolute tolerances follow the law's crush scale: with a crush far
    below the scale the time of maximum crush, where the velocity crosses
    zero with a small slope, is off by far more than `rtol`.
    """
    from scipy.integrate import solve_ivp

    m = model.m
    scale = model._crush_scale(v0)
    atol = np.array([rtol * scale, rtol * v0, rtol * 0.5 * m * v0 * v0])

    def rhs(t, y):
        x, v = y[0], y[1]
        fd = float(model.damper_force(v))
        return [v, -(float(model.spring_force(x)) + fd) / m, fd * v]

    horizon = 20.0 * scale / v0
    for _ in range(40):
        sol = solve_ivp(rhs, (t0, t0 + horizon), y0, method="DOP853", rtol=rtol, atol=atol,
                        events=events, dense_output=True)
        if sol.status == 1:
            return sol
        horizon *= 2.0
    return None


def _stop(t, y):
    return y[1]


_stop.terminal, _stop.direction = True, -1


@lru_cache(maxsize=64)
def _loading(model, v0, rtol):
    """The dense solution of the loading phase, the time of maximum crush and the state there.

    Cached apart from the unloading, which a fit on the loading phase never asks for.
    """
    load = _run(model, v0, rtol, [0.0, v0, 0.0], 0.0, _stop)
    if load is None:
        raise ModelError(f"{model!r} never stops at v0 = {v0:g} m/s")
    y_m = load.y_events[0][0].copy()
    y_m[1] = 0.0
    return load, float(load.t_events[0][0]), y_m


@lru_cache(maxsize=64)
def _integrated(model, v0, rtol):
    """Dense solutions of the loading and unloading phases and the events (cached)."""
    load, t_m, y_m = _loading(model, v0, rtol)

    def released(t, y):
        return float(model.contact_force(y[0], y[1]))

    def back(t, y):
        return y[0]

    released.terminal = back.terminal = True
    released.direction = back.direction = -1
    unload = _run(model, v0, rtol, y_m, t_m, [released, back])
    if unload is None:
        raise ModelError(f"{model!r} never separates at v0 = {v0:g} m/s")
    hit = [e for e in unload.t_events if e.size]
    t_sep = float(min(e[0] for e in hit))
    y_sep = unload.sol(t_sep)
    return load, unload, dict(t_m=t_m, C=float(y_m[0]), t_sep=t_sep, v_sep=float(y_sep[1]),
                              x_sep=float(y_sep[0]), work_sep=float(y_sep[2]))


def _peak_of(model, sol, t0, t1):
    """The largest deceleration on [t0, t1] of a dense solution, and its time."""
    from scipy.optimize import minimize_scalar

    def dec(t):
        y = sol(t)
        return model.contact_force(y[0], y[1]) / model.m

    grid = np.linspace(t0, t1, 2001)
    d = dec(grid)
    k = int(np.argmax(d))
    best, t_best = float(d[k]), float(grid[k])
    if 0 < k < grid.size - 1:
        res = minimize_scalar(lambda t: -float(dec(t)), bounds=(grid[k - 1], grid[k + 1]),
                              method="bounded", options=dict(xatol=1e-14 * max(t1, 1e-300)))
        if -res.fun > best:
            best, t_best = float(-res.fun), float(res.x)
    return best, t_best


def _integrate(model, v0, t, rtol, peaks=True):
    t = np.asarray(t, dtype=float)
    if not peaks:
        load, t_m, _ = _loading(model, float(v0), float(rtol))
        if t.size and t[-1] <= t_m:
            # times (increasing) within the loading phase: a fit of it
            y = load.sol(t)
            return np.stack([y[0], y[1], -model.contact_force(y[0], y[1]) / model.m]), None, None
    load, unload, ev = _integrated(model, float(v0), float(rtol))
    out = np.empty((3, t.size))
    work = np.empty(t.size)
    phases = (t <= ev["t_m"], (t > ev["t_m"]) & (t <= ev["t_sep"]))
    for mask, sol in zip(phases, (load, unload)):
        if mask.any():
            y = sol.sol(t[mask])
            out[0, mask], out[1, mask], work[mask] = y[0], y[1], y[2]
            out[2, mask] = -model.contact_force(y[0], y[1]) / model.m
    free = t > ev["t_sep"]
    out[0, free] = ev["x_sep"] + ev["v_sep"] * (t[free] - ev["t_sep"])
    out[1, free], out[2, free], work[free] = ev["v_sep"], 0.0, ev["work_sep"]
    events = dict(ev)
    if peaks and "peak" not in events:
        p1 = _peak_of(model, load.sol, 0.0, ev["t_m"])
        p2 = _peak_of(model, unload.sol, ev["t_m"], ev["t_sep"])
        events.update(peak_loading=p1[0], t_peak_loading=p1[1])
        events["peak"], events["t_peak"] = max(p1, p2)
        ev.update(events)  # the cached events carry their peaks from now on
    return out, events, lambda: work


@lru_cache(maxsize=256)
def _event_metrics(model, v0):
    _, ev, _ = model._solution(v0, np.zeros(0))
    e = _events.restitution(abs(ev["v_sep"]) / v0)
    return dict(max_crush=ev["C"], time_of_max_crush=ev["t_m"], separation_time=ev["t_sep"],
                rebound_velocity=ev["v_sep"], restitution=e, peak_deceleration=ev["peak"],
                time_of_peak_deceleration=ev["t_peak"],
                peak_loading_deceleration=ev["peak_loading"],
                time_of_peak_loading_deceleration=ev["t_peak_loading"])


# ---------------------------------------------------------------------------
# the response

class NonlinearResponse(Kinematics):
    """Crash response of a `NonlinearModel`: kinematics, exact events, energies.

    A `crashctl.Kinematics` (``.plot()``, ``.to_pandas()``, ``.metrics``,
    ``.max_crush``, ...). After separation the car moves freely at its
    rebound velocity; the structure keeps the energy its spring held then.

    Attributes
    ----------
    model : NonlinearModel
    """

    def __init__(self, model, v0, t):
        out, ev, work = model._solution(v0, t)
        super().__init__(t, out[0], out[1], out[2], v0=v0, mass=model.m,
                         title=f"Crash response of {model!r}", sysname=model.name)
        self.model = model
        self._work = work

    @cached_property
    def metrics(self):
        """Crash metrics with the events of the exact solution (those inside the record)."""
        import dataclasses

        m = Kinematics.metrics.func(self)
        ev = self.model.events(self.v0)
        end = self.time[-1] * (1 + 1e-12)
        nan = float("nan")
        changes = dict(max_crush=nan, time_of_max_crush=nan, separation_time=nan,
                       rebound_velocity=nan, restitution=nan, delta_v=nan,
                       mean_deceleration=nan, energy_dissipated=nan)
        if ev["time_of_max_crush"] <= end:
            changes.update(max_crush=ev["max_crush"], time_of_max_crush=ev["time_of_max_crush"])
            if ev["time_of_peak_loading_deceleration"] <= end:
                changes.update(peak_deceleration=ev["peak_loading_deceleration"],
                               time_of_peak_deceleration=ev["time_of_peak_loading_deceleration"])
        if ev["separation_time"] <= end:
            e = ev["restitution"]
            dv = self.v0 + abs(ev["rebound_velocity"])
            changes.update(separation_time=ev["separation_time"],
                           rebound_velocity=ev["rebound_velocity"], restitution=e, delta_v=dv,
                           mean_deceleration=dv / ev["separation_time"],
                           peak_deceleration=ev["peak_deceleration"],
                           time_of_peak_deceleration=ev["time_of_peak_deceleration"],
                           energy_dissipated=(1 - e * e) * m.energy_absorbed)
        return dataclasses.replace(m, **changes)

    @property
    def initial_energy(self):
        """½ m v0² [J]."""
        return 0.5 * self.model.m * self.v0 ** 2

    @property
    def kinetic_energy(self):
        """½ m v² [J]."""
        return 0.5 * self.model.m * self.velocity ** 2

    @cached_property
    def stored_energy(self):
        """Energy in the spring [J] (after separation, what it held then)."""
        ev = self.model.events(self.v0)
        x = np.where(self.time <= ev["separation_time"], self.crush,
                     self.crush[0] if self.time.size == 0 else np.nan)
        stored = self.model.spring_energy(np.nan_to_num(x))
        after = self.time > ev["separation_time"]
        if after.any():
            x_sep = self.model._solution(self.v0, np.array([ev["separation_time"]]))[0][0, 0]
            stored = np.where(after, self.model.spring_energy(x_sep), stored)
        return stored

    @cached_property
    def dissipated_energy(self):
        """Energy dissipated in the damper so far [J]."""
        return np.asarray(self._work(), dtype=float)

    def columns(self):
        """The samples as named columns with their units, then the energies [J].

        Examples
        --------
        >>> from crashctl.models.nonlinear import PowerLaw
        >>> r = PowerLaw(k=8e5, n=1.5, c=5e3, m=1500.0).crash(15.0, t=[0.0, 0.01])
        >>> list(r.columns())[4:]
        ['kinetic energy [J]', 'stored energy [J]', 'dissipated energy [J]']
        """
        out = super().columns()
        out["kinetic energy [J]"] = self.kinetic_energy
        out["stored energy [J]"] = self.stored_energy
        out["dissipated energy [J]"] = self.dissipated_energy
        return out
