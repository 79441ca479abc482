"""The occupant: a mass restrained in the vehicle, driven by the vehicle's pulse.

The occupant (per unit mass: only accelerations matter) moves relative to
the vehicle by δ(t), forward positive, starting at rest relative to it,
δ(0) = δ'(0) = 0. The restraint (belt and airbag) acts on the occupant only:
the occupant's own acceleration is minus the restraint force per unit mass
f, and relative to the vehicle

    δ'' = −f(δ, δ') − a(t),

with a(t) the vehicle's acceleration (negative while it is stopped, so the
occupant moves forward relative to it). The chest deceleration is f.

Restraint laws (`Occupant`), both with slack: no force over a gap g (the
free flight); a restraint only holds the occupant back, f >= 0.

- ``"kelvin"``: f = max(ω² (δ − g) + 2ζω δ', 0) for δ >= g, with ω² the
  stiffness per unit occupant mass and ζ the damping ratio; when the force
  falls to zero the occupant flies free again.
- ``"two-phase"``: the same Kelvin law while the restraint loads (δ' > 0 at
  a new maximum excursion), then elastic unloading and reloading along
  f = ω_u² (δ − δ_p) about a permanent set δ_p (f = 0 below it) that
  continues the force at the maximum excursion δ_m,
  ω_u² (δ_m − δ_p) = ω² (δ_m − g); loading resumes past δ_m. ω_u >= ω so
  the unloading returns no more than the spring's energy.

`Occupant.response` is the event-exact response to a sampled vehicle pulse
taken linear between samples (the first-order hold python-control's
`forced_response` assumes): each phase is linear, solved exactly from
sample to sample, and each change of phase (engagement, release, the
maximum excursion) is located to rounding inside its sample step.
`Occupant.ss` is the engaged phase as a `control.StateSpace`,
`Occupant.nlsys` the whole law as a `control.NonlinearIOSystem`, both with
the vehicle acceleration as input. `fit_occupant` identifies a restraint
from a test's vehicle and chest pulses.
"""

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.signal import lfilter, lfiltic

from .datasets.occupants import CHEST_CFC
from .errors import CrashDataError, FitError, ModelError
from .filters import cfc_filter
from .kinematics import Kinematics
from .metrics import _peak
from .pulse import UNIFORM_TOLERANCE, Pulse, uniform_grid_deviation
from .units import G0

__all__ = ["LAWS", "Occupant", "OccupantResponse", "OccupantFit", "fit_occupant",
           "CHEST_CFC"]

#: restraint law names and their aliases
LAWS = {"kelvin": "kelvin", "two-phase": "two-phase", "kelvin+unloading": "two-phase",
        "two_phase": "two-phase"}
# phase codes
_FREE, _ENGAGED, _LOADING, _ELASTIC = "free", "engaged", "loading", "unloading"
# more changes of phase than this in one response is chattering, not a crash
_MAX_EVENTS = 10000


def _nonnegative(name, value, *, positive=False):
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(value) or value < 0 or (positive and value == 0):
        need = "a finite positive number" if positive else "a finite number >= 0"
        raise ModelError(f"{name} must be {need}, got {value!r}")
    return value


def _law(law):
    try:
        return LAWS[str(law).lower()]
    except KeyError:
        raise ModelError(f"unknown restraint law {law!r}; expected one of "
                         f"{', '.join(LAWS)}") from None


@dataclass(frozen=True)
class Occupant:
    """An occupant restrained by slack, then a Kelvin or two-phase law (per unit mass).

    Parameters
    ----------
    omega : float
        Restraint natural frequency ω = √(k/m) [rad/s]: ω² is the stiffness
        per unit occupant mass [N/m/kg].
    zeta : float
        Damping ratio ζ = c / (2√(km)) (>= 0) of the loading restraint.
    gap : float, default 0
        Slack g [m]: the free flight before the restraint engages.
    omega_u : float, optional
        Unloading frequency ω_u [rad/s], ω_u >= ω: gives the two-phase law
        (elastic unloading); None, the default, is the Kelvin law.

    Examples
    --------
    >>> from crashctl.occupant import Occupant
    >>> belt = Occupant(omega=60.0, zeta=0.3, gap=0.05)
    >>> belt.law, belt.ss().nstates
    ('kelvin', 2)
    >>> Occupant.from_restraint(k=2.88e5, c=2880.0, m=80.0, gap=0.05) == belt
    True
    """

    omega: float
    zeta: float
    gap: float = 0.0
    omega_u: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "omega", _nonnegative("omega", self.omega, positive=True))
        object.__setattr__(self, "zeta", _nonnegative("zeta", self.zeta))
        object.__setattr__(self, "gap", _nonnegative("gap", self.gap))
        if self.omega_u is not None:
            w_u = _nonnegative("omega_u", self.omega_u, positive=True)
            if w_u < self.omega:
                raise ModelError(f"omega_u = {w_u:g} rad/s must be at least omega = "
                                 f"{self.omega:g} rad/s: an unloading line softer than the "
                                 "loading spring would return more energy than it stored")
            object.__setattr__(self, "omega_u", w_u)

    @classmethod
    def from_restraint(cls, k, c, m, gap=0.0, k_u=None):
        """The occupant of mass m [kg] on a restraint of stiffness k [N/m], damping c [N·s/m].

        Parameters
        ----------
        k, c, m : float
            Stiffness, damping, occupant mass.
        gap : float, optional
            Slack [m].
        k_u : float, optional
            Unloading stiffness [N/m] (the two-phase law).
        """
        for name, value in (("k", k), ("m", m)):
            _nonnegative(name, value, positive=True)
        _nonnegative("c", c)
        omega = float(np.sqrt(k / m))
        return cls(omega=omega, zeta=float(c / (2 * np.sqrt(k * m))), gap=gap,
                   omega_u=None if k_u is None else float(np.sqrt(_nonnegative(
                       "k_u", k_u, positive=True) / m)))

    @property
    def law(self):
        """``"kelvin"`` or ``"two-phase"``."""
        return "kelvin" if self.omega_u is None else "two-phase"

    @property
    def parameters(self):
        """The parameters by name (SI units): omega, zeta, gap (and omega_u)."""
        out = {"omega": self.omega, "zeta": self.zeta, "gap": self.gap}
        if self.omega_u is not None:
            out["omega_u"] = self.omega_u
        return out

    def replace(self, **changes):
        """A new, validated occupant with some parameters changed.

        Parameters
        ----------
        **changes : float
            New values by name.
        """
        return dataclasses.replace(self, **changes)

    def __repr__(self):
        args = ", ".join(f"{k}={v:.6g}" for k, v in self.parameters.items())
        return f"Occupant({args})"

    # -- python-control systems ---------------------------------------------------------
    def ss(self):
        """The engaged (loading) phase as a `control.StateSpace`.

        States: the restraint deflection δ − g [m] and the relative velocity
        δ' [m/s]; input: the vehicle acceleration [m/s²]; outputs: the chest
        acceleration −f [m/s²] (negative while restrained), the deflection
        and the relative velocity. Valid while the restraint is engaged and
        loading; `nlsys` is the whole law.

        Returns
        -------
        control.StateSpace

        Examples
        --------
        >>> import control as ct
        >>> from crashctl.occupant import Occupant
        >>> G = Occupant(omega=60.0, zeta=0.3).ss()
        >>> [round(float(abs(p)), 6) for p in ct.poles(G)]     # |p| = omega
        [60.0, 60.0]
        """
        w, z = self.omega, self.zeta
        A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        B = np.array([[0.0], [-1.0]])
        C = np.array([[-w * w, -2 * z * w], [1.0, 0.0], [0.0, 1.0]])
        return ct.ss(A, B, C, np.zeros((3, 1)), states=["deflection", "relative_velocity"],
                     inputs=["vehicle_acceleration"],
                     outputs=["chest_acceleration", "deflection", "relative_velocity"],
                     name="occupant")

    def initial_state(self):
        """The initial state of `nlsys`: at rest relative to the vehicle (and δ_m = g)."""
        return np.array([0.0, 0.0] + ([] if self.omega_u is None else [self.gap]))

    def _force(self, d, v, dmax=None):
        """Restraint force per unit mass f >= 0 at relative displacement d, velocity v."""
        w, z, g = self.omega, self.zeta, self.gap
        kelvin = w * w * (d - g) + 2 * z * w * v
        if self.omega_u is None:
            return max(kelvin, 0.0) if d >= g else 0.0
        if v > 0 and d >= dmax:
            return max(kelvin, 0.0)
        d_p = dmax - (w / self.omega_u) ** 2 * (dmax - g)
        return self.omega_u ** 2 * max(d - d_p, 0.0)

    def nlsys(self):
        """The occupant as a `control.NonlinearIOSystem` (slack and unloading included).

        Input ``vehicle_acceleration`` [m/s²]; states ``relative_displacement``
        δ [m] and ``relative_velocity`` δ' [m/s] (and for the two-phase law
        ``max_excursion`` δ_m [m], starting at the gap); outputs
        ``chest_acceleration`` [m/s²], ``relative_displacement``,
        ``relative_velocity``. Start it from `initial_state`. An ODE solver
        steps over the law's switches; `response` locates them exactly.
        The switches are jumps of the right-hand side: an explicit
        Runge-Kutta pair (python-control's default RK45, for example with
        ``rtol=1e-8``) crosses them by rejecting and shrinking steps, while
        LSODA at tight tolerances can stall there for minutes.

        Returns
        -------
        control.NonlinearIOSystem

        Examples
        --------
        >>> import numpy as np, control as ct
        >>> from crashctl.occupant import Occupant
        >>> occ = Occupant(omega=60.0, zeta=0.3, gap=0.05)
        >>> t = np.linspace(0.0, 0.1, 101)
        >>> r = ct.input_output_response(occ.nlsys(), t, -200.0, X0=occ.initial_state())
        >>> round(float(-r.outputs[0].min() / 200.0), 2)    # a step, overshot after the slack
        1.84
        """
        two_phase = self.omega_u is not None

        def update(t, x, u, params):
            d, v = x[0], x[1]
            dmax = x[2] if two_phase else None
            f = self._force(d, v, dmax)
            dx = [v, -f - float(np.atleast_1d(u)[0])]
            if two_phase:
                dx.append(v if (v > 0 and d >= dmax) else 0.0)
            return np.array(dx)

        def output(t, x, u, params):
            f = self._force(x[0], x[1], x[2] if two_phase else None)
            return np.array([-f, x[0], x[1]])

        states = ["relative_displacement", "relative_velocity"] + (
            ["max_excursion"] if two_phase else [])
        return ct.nlsys(update, output, inputs=["vehicle_acceleration"],
                        outputs=["chest_acceleration", "relative_displacement",
                                 "relative_velocity"], states=states, name="occupant")

    # -- the exact response -----------------------------------------------------------
    def response(self, vehicle):
        """The occupant's event-exact response to a vehicle pulse.

        Parameters
        ----------
        vehicle : Kinematics or Pulse
            The vehicle's motion from first contact: a test's kinematics
            (``pulse.integrate()``), any model response (``model.crash(v0)``,
            ``cc.fit(...).response``) or a `Pulse` (its samples at t >= 0, as
            they are). Uniformly sampled; the acceleration is taken linear
            between samples.

        Returns
        -------
        OccupantResponse

        Examples
        --------
        >>> import crashctl as cc
        >>> from crashctl.occupant import Occupant
        >>> car = cc.TwoPhase(cc.Kelvin(k=7e5, c=2e4, m=1700.0), k_u=3e7)
        >>> r = Occupant(omega=55.0, zeta=0.25, gap=0.06).response(car.crash(cc.kmh(56)))
        >>> round(r.peak_chest_deceleration_g, 1), round(1e3 * r.engagement_time, 1)
        (48.1, 23.9)
        """
        t, a, v_vehicle = _vehicle_samples(vehicle)
        return OccupantResponse(self, t, a, v_vehicle, *_simulate(self, t, a))


def _vehicle_samples(vehicle):
    """Uniform time [s], acceleration [m/s²] and velocity (or None) from t = 0 on."""
    if isinstance(vehicle, Pulse):
        keep = vehicle.time >= -1e-9 * (vehicle.time[1] - vehicle.time[0])
        t, a = vehicle.time[keep], vehicle.acceleration[keep]
        v = None
    elif isinstance(vehicle, Kinematics):
        t, a, v = vehicle.time, vehicle.acceleration, vehicle.velocity
    else:
        raise TypeError(f"the vehicle must be a crashctl Kinematics (a test's or a model's) "
                        f"or a Pulse, got {type(vehicle).__name__}")
    if t.size < 3:
        raise CrashDataError(f"the vehicle pulse has {t.size} samples from t = 0; need at least 3")
    dt, i, dev = uniform_grid_deviation(t)
    if dev > UNIFORM_TOLERANCE:
        raise CrashDataError(f"the vehicle pulse is not uniformly sampled: sample {i} "
                             f"(t = {t[i]:.6g} s) is {dev:.3g} steps off the uniform grid of "
                             f"step {dt:.6g} s; resample it (for example with numpy.interp)")
    if abs(t[0]) > 1e-6 * dt:
        raise CrashDataError(f"the vehicle pulse starts at t = {t[0]:.6g} s; the occupant "
                             "response starts at first contact, t = 0")
    # the uniform grid the response is computed on
    return t[0] + dt * np.arange(t.size), np.asarray(a, float), v


# -- exact piecewise-linear solution ------------------------------------------------------

def _matrix(omega2, two_zeta_omega):
    return np.array([[0.0, 1.0], [-omega2, -two_zeta_omega]])


class _Phase:
    """One linear phase: z = (δ − offset, δ'), z' = M z + (0, u), u = −a (vehicle)."""

    def __init__(self, name, M, offset, discrete):
        self.name, self.M, self.offset = name, M, offset
        self.Phi, self.G0, self.G1, self.b, self.a = discrete

    @staticmethod
    def discretise(M, h):
        """Φ, Γ0, Γ1 of the exact step for an input linear over [0, h] and its filters."""
        Phi = np.column_stack([_propagate(M, np.array([1.0, 0.0]), 0.0, 0.0, h),
                               _propagate(M, np.array([0.0, 1.0]), 0.0, 0.0, h)])
        P = _propagate(M, np.zeros(2), 1.0, 0.0, h)
        Q = _propagate(M, np.zeros(2), 0.0, 1.0, h) / h
        G0, G1 = P - Q, Q
        tr, det = np.trace(Phi), np.linalg.det(Phi)
        # each state component obeys the 2nd-order recurrence of Φ (Cayley-Hamilton)
        b = np.stack([G1, Phi @ G1 + G0 - tr * G1, Phi @ G0 - tr * G0], axis=1)
        return Phi, G0, G1, b, np.array([1.0, -tr, det])

    def force(self, z):
        return -(self.M[1] @ z)

    def run(self, z0, u):
        """States at the samples of u (u[0] at the state z0), exactly."""
        n = u.size
        Z = np.empty((2, n))
        Z[:, 0] = z0
        if n > 1:
            Z[:, 1] = self.Phi @ z0 + self.G0 * u[0] + self.G1 * u[1]
        if n > 2:
            for row in range(2):
                zi = lfiltic(self.b[row], self.a, y=[Z[row, 1], Z[row, 0]], x=[u[1], u[0]])
                Z[row, 2:] = lfilter(self.b[row], self.a, u[2:], zi=zi)[0]
        return Z


def _propagate(M, z, u, slope, tau):
    """State after tau from z under z' = M z + (0, u + slope·s), in closed form.

    M = [[0, 1], [−w², −c]]: y'' + c y' + w² y = u + slope·s. For w² > 0 the
    particular solution is linear in s and the rest is the free response
    exp(Mτ) = e^{−cτ/2} (C(τ) I + S(τ) (M + c/2 I)), with C, S the cosine
    and sine (or cosh, sinh) of the damped frequency; without a spring (the
    free flight) the solution is the cubic of a linear input.
    """
    w2, c = -M[1, 0], -M[1, 1]
    if w2 == 0.0:
        return np.array([z[0] + z[1] * tau + u * tau ** 2 / 2 + slope * tau ** 3 / 6,
                         z[1] + u * tau + slope * tau ** 2 / 2])
    B = slope / w2
    A = (u - c * B) / w2
    y0, y1 = z[0] - A, z[1] - B
    alpha = c / 2
    q2 = alpha * alpha - w2            # squared damped "frequency": < 0 oscillates
    x = q2 * tau * tau
    if abs(x) < 1e-6:
        # cosh(√x), sinh(√x)/√x by their series, for the nearly critically damped
        C = 1 + x / 2 + x * x / 24
        S = tau * (1 + x / 6 + x * x / 120)
    elif q2 < 0:
        wd = np.sqrt(-q2)
        C, S = np.cos(wd * tau), np.sin(wd * tau) / wd
    else:
        q = np.sqrt(q2)
        C, S = np.cosh(q * tau), np.sinh(q * tau) / q
    e = np.exp(-alpha * tau)
    # (M + alpha I) y
    m0 = alpha * y0 + y1
    m1 = -w2 * y0 + (alpha - c) * y1
    return np.array([e * (C * y0 + S * m0) + A + B * tau,
                     e * (C * y1 + S * m1) + B])


class _Simulation:
    """The phases of one occupant and the rules that move between them."""

    def __init__(self, occ, h):
        self.occ, self.h = occ, h
        w, z = occ.omega, occ.zeta
        self._cache = {}
        self.free = self.phase(_FREE, 0.0, 0.0, 0.0)
        self.kelvin = self.phase(_ENGAGED if occ.omega_u is None else _LOADING,
                                 w * w, 2 * z * w, occ.gap)

    def phase(self, name, omega2, damping, offset):
        key = (omega2, damping)
        if key not in self._cache:
            M = _matrix(omega2, damping)
            self._cache[key] = (M, _Phase.discretise(M, self.h))
        M, disc = self._cache[key]
        return _Phase(name, M, offset, disc)

    def kelvin_force(self, d, v):
        w, z = self.occ.omega, self.occ.zeta
        return w * w * (d - self.occ.gap) + 2 * z * w * v

    def elastic(self, dmax):
        occ = self.occ
        d_p = dmax - (occ.omega / occ.omega_u) ** 2 * (dmax - occ.gap)
        return self.phase(_ELASTIC, occ.omega_u ** 2, 0.0, d_p)

    def exits(self, phase, dmax):
        """Event functions of (δ, δ') that rise through zero when `phase` ends, with
        what follows each."""
        g = self.occ.gap
        if self.occ.omega_u is None:
            if phase.name == _FREE:
                return [(lambda d, v: np.minimum(d - g, self.kelvin_force(d, v)), self.kelvin)]
            return [(lambda d, v: -self.kelvin_force(d, v), self.free)]
        if phase.name == _LOADING:
            return [(lambda d, v: -v, "switch")]
        if phase.name == _ELASTIC:
            d_p = phase.offset
            return [(lambda d, v: d_p - d, "free-unloaded"),
                    (lambda d, v: np.minimum(d - dmax, v), self.kelvin)]
        if dmax <= g:                           # the slack, before the first loading
            return [(lambda d, v: d - g, self.kelvin)]
        d_p = self.elastic(dmax).offset
        return [(lambda d, v: d - d_p, "elastic")]


def _simulate(occ, t, a):
    """Relative displacement, velocity, restraint force at the samples, and the events."""
    n = t.size
    h = t[1] - t[0]
    u = -np.asarray(a, float)
    slope = np.diff(u) / h
    sim = _Simulation(occ, h)
    d = np.empty(n)
    v = np.empty(n)
    f = np.empty(n)
    events = []
    phase = sim.free
    dmax = occ.gap
    # the phase starts at time te inside step k (t[k] <= te < t[k+1]) with state ze
    k, te, ze = 0, t[0], np.zeros(2)
    d[0] = v[0] = f[0] = 0.0
    while True:
        if len(events) > _MAX_EVENTS:
            raise ModelError(f"{occ!r} changes phase more than {_MAX_EVENTS} times: the "
                             "restraint chatters on this pulse")
        # exact state at the next sample, then the phase's recurrence from there on
        tau = t[k + 1] - te
        z_next = _propagate(phase.M, ze, u[k] + slope[k] * (te - t[k]), slope[k], tau)
        Z = phase.run(z_next, u[k + 1:])
        dd, vv = Z[0] + phase.offset, Z[1]
        first, what = None, None
        for event, follow in sim.exits(phase, dmax):
            hit = np.flatnonzero(event(dd, vv) > 0)
            if hit.size and (first is None or hit[0] < first):
                first, what, fn = int(hit[0]), follow, event
        stop = n - (k + 1) if first is None else first
        d[k + 1:k + 1 + stop] = dd[:stop]
        v[k + 1:k + 1 + stop] = vv[:stop]
        f[k + 1:k + 1 + stop] = np.maximum(phase.force(Z[:, :stop]), 0.0)
        if first is None:
            break
        # the event lies in the step before sample j = k + 1 + first
        j = k + 1 + first
        lo_t, lo_z = (te, ze) if first == 0 else (t[j - 1], Z[:, first - 1])

        def g(s, lo_t=lo_t, lo_z=lo_z):
            z = _propagate(phase.M, lo_z, u[j - 1] + slope[j - 1] * (lo_t - t[j - 1]),
                           slope[j - 1], s)
            return float(fn(z[0] + phase.offset, z[1]))

        span = t[j] - lo_t
        s = 0.0 if g(0.0) >= 0 else brentq(g, 0.0, span, xtol=1e-15 * max(t[j], 1e-3),
                                            rtol=4 * np.finfo(float).eps)
        te = lo_t + s
        z = _propagate(phase.M, lo_z, u[j - 1] + slope[j - 1] * (lo_t - t[j - 1]),
                       slope[j - 1], s)
        de, ve = z[0] + phase.offset, z[1]
        if what == "switch":                    # maximum excursion: unload from here
            dmax = de
            phase = sim.elastic(dmax)
        elif what == "free-unloaded":
            phase = sim.free
        elif what == "elastic":
            phase = sim.elastic(dmax)
        else:
            phase = what
        events.append((float(te), phase.name, float(de), float(ve)))
        ze = np.array([de - phase.offset, ve])
        k = j - 1
    return d, v, f, tuple(events)


class OccupantResponse(ct.TimeResponseData):
    """The occupant's response to a vehicle pulse, with its chest metrics.

    A python-control `TimeResponseData` (``.time``, ``.outputs``, ``.plot()``,
    ``.to_pandas()``) with outputs ``chest_acceleration`` [m/s²] (the
    occupant's acceleration, negative while it is restrained, as a chest
    accelerometer on the SAE J211 X axis reads it), ``relative_displacement``
    δ [m] (forward relative to the vehicle) and ``relative_velocity`` δ'
    [m/s], and the input ``vehicle_acceleration``.

    Attributes
    ----------
    occupant : Occupant
    chest_deceleration : ndarray
        The restraint force per unit mass f = −chest acceleration [m/s²].
    occupant_velocity : ndarray or None
        The occupant's own velocity V + δ' [m/s], when the vehicle's is known.
    events : tuple of (time, phase, δ, δ')
        Each change of phase, exactly: ``engaged`` / ``loading`` (the
        restraint takes hold), ``free`` (released), ``unloading``.
    engagement_time : float
        When the restraint first takes hold [s] (NaN if it never does).
    engagement_velocity : float
        The occupant's velocity relative to the vehicle then [m/s]: the
        velocity change relative to the vehicle gathered in free flight.
    peak_chest_deceleration, time_of_peak_chest_deceleration : float
        Largest chest deceleration [m/s²] (between samples, by a parabola
        through the largest sample and its neighbours) and its time [s].
    max_relative_displacement, time_of_max_relative_displacement : float
        The forward excursion relative to the vehicle [m] and its time [s].
    peak_relative_velocity : float
        Largest forward velocity relative to the vehicle [m/s].
    """

    def __init__(self, occupant, time, vehicle_acceleration, vehicle_velocity, d, v, f, events):
        self.occupant = occupant
        self.events = events
        self.vehicle_velocity = vehicle_velocity
        super().__init__(time, np.vstack([-f, d, v]), inputs=vehicle_acceleration,
                         output_labels=["chest_acceleration", "relative_displacement",
                                        "relative_velocity"],
                         input_labels=["vehicle_acceleration"], issiso=False,
                         plot_inputs=False, title="Occupant response", sysname="occupant")

    @property
    def chest_acceleration(self):
        """Chest acceleration [m/s²] (negative while restrained)."""
        return self.outputs[0]

    @property
    def chest_deceleration(self):
        """Chest deceleration f [m/s²] (>= 0)."""
        return -self.outputs[0]

    @property
    def relative_displacement(self):
        """δ(t) [m]."""
        return self.outputs[1]

    @property
    def relative_velocity(self):
        """δ'(t) [m/s]."""
        return self.outputs[2]

    @property
    def occupant_velocity(self):
        """The occupant's velocity [m/s] (None when the vehicle's is not known)."""
        if self.vehicle_velocity is None:
            return None
        return self.vehicle_velocity + self.relative_velocity

    @cached_property
    def _engagement(self):
        for te, name, de, ve in self.events:
            if name in (_ENGAGED, _LOADING):
                return te, ve
        return np.nan, np.nan

    @property
    def engagement_time(self):
        """When the restraint first takes hold [s]."""
        return self._engagement[0]

    @property
    def engagement_velocity(self):
        """Relative velocity at engagement [m/s]."""
        return self._engagement[1]

    @cached_property
    def _peak(self):
        return _peak(self.time, self.chest_acceleration)

    @property
    def peak_chest_deceleration(self):
        """Largest chest deceleration [m/s²]."""
        return self._peak[0]

    @property
    def peak_chest_deceleration_g(self):
        """Largest chest deceleration [g]."""
        return self._peak[0] / G0

    @property
    def time_of_peak_chest_deceleration(self):
        """Its time [s]."""
        return self._peak[1]

    @property
    def max_relative_displacement(self):
        """Forward excursion relative to the vehicle [m]."""
        return float(self.relative_displacement.max())

    @property
    def time_of_max_relative_displacement(self):
        """Its time [s] (the sample; for the two-phase law the exact switch is in `events`)."""
        return float(self.time[int(np.argmax(self.relative_displacement))])

    @property
    def peak_relative_velocity(self):
        """Largest forward velocity relative to the vehicle [m/s]."""
        return float(self.relative_velocity.max())

    def report(self):
        """The occupant metrics as short lines of text."""
        rows = [("peak chest deceleration",
                 f"{self.peak_chest_deceleration_g:.4g} g at "
                 f"{1e3 * self.time_of_peak_chest_deceleration:.4g} ms"),
                ("restraint engages", f"{1e3 * self.engagement_time:.4g} ms at "
                 f"{self.engagement_velocity:.4g} m/s relative to the vehicle"),
                ("forward excursion", f"{1e3 * self.max_relative_displacement:.4g} mm at "
                 f"{1e3 * self.time_of_max_relative_displacement:.4g} ms"),
                ("peak relative velocity", f"{self.peak_relative_velocity:.4g} m/s")]
        return "\n".join(f"{a:<26}{b}" for a, b in rows)

    def __repr__(self):
        return (f"OccupantResponse({self.occupant!r}, {self.time.size} samples; peak chest "
                f"deceleration {self.peak_chest_deceleration_g:.4g} g at "
                f"{1e3 * self.time_of_peak_chest_deceleration:.4g} ms)")


# -- identification ----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class OccupantFit:
    """An occupant restraint identified from a test's vehicle and chest pulses.

    Attributes
    ----------
    occupant : Occupant
        The fitted model.
    parameters, standard_errors : dict
        By name, SI units; the errors from the Jacobian of the residuals
        (NaN for a parameter at a bound). The chest's residuals are
        correlated from sample to sample, so they are optimistic.
    sse, rmse, rsquare : float
        Over the window, of the chest acceleration [m/s²]; RMSE = √(SSE/(n − p)).
    n : int
        Samples in the window.
    window : tuple of float
        Fitted span [s].
    cfc : float or None
        The filter class applied to the model's chest output, the chest
        channel's.
    response : OccupantResponse
        The fitted occupant's unfiltered response to the vehicle pulse.
    time, measured, model : ndarray
        The common time base [s], the measured chest acceleration and the
        model's after the chest's filter [m/s²].
    """

    occupant: Occupant
    parameters: dict
    standard_errors: dict
    sse: float
    rmse: float
    rsquare: float
    n: int
    window: tuple
    cfc: float | None
    response: OccupantResponse
    time: np.ndarray
    measured: np.ndarray
    model: np.ndarray

    @property
    def law(self):
        return self.occupant.law

    @cached_property
    def _peaks(self):
        inside = (self.time >= self.window[0]) & (self.time <= self.window[1])
        t = self.time[inside]
        return _peak(t, self.measured[inside]), _peak(t, self.model[inside])

    @property
    def measured_peak(self):
        """(peak chest deceleration [m/s²], its time [s]) of the measured chest."""
        return self._peaks[0]

    @property
    def model_peak(self):
        """(peak chest deceleration [m/s²], its time [s]) of the filtered model."""
        return self._peaks[1]

    def report(self):
        """Parameters ± standard errors, statistics and the peaks, as text."""
        units = {"omega": "rad/s", "zeta": "", "gap": "m", "omega_u": "rad/s"}
        lines = [f"occupant restraint, {self.law} law, fitted over "
                 f"{1e3 * self.window[0]:.4g}–{1e3 * self.window[1]:.4g} ms"
                 + ("" if self.cfc is None else f" (model filtered CFC {self.cfc:g})")]
        for name, value in self.parameters.items():
            lines.append(f"  {name:<8} = {value:.6g} ± {self.standard_errors[name]:.2g} "
                         f"{units[name]}".rstrip())
        lines.append(f"  RMSE {self.rmse / G0:.4g} g, R² {self.rsquare:.5f}, n = {self.n}")
        (pm, tm), (pp, tp) = self.measured_peak, self.model_peak
        lines.append(f"  peak chest deceleration: measured {pm / G0:.4g} g at {1e3 * tm:.4g} ms,"
                     f" model {pp / G0:.4g} g at {1e3 * tp:.4g} ms")
        return "\n".join(lines)


def _chest_samples(chest, prepare):
    if not isinstance(chest, Pulse):
        raise TypeError(f"the chest must be a crashctl Pulse of the chest acceleration, got "
                        f"{type(chest).__name__}")
    if prepare and not chest.is_prepared:
        chest = chest.prepare(CHEST_CFC if chest.channel.filter_class is None
                              else min(CHEST_CFC, chest.channel.filter_class))
    return chest


def _vehicle_kinematics(vehicle, prepare):
    if isinstance(vehicle, Pulse):
        if prepare and not vehicle.is_prepared:
            vehicle = vehicle.prepare(None if (vehicle.channel.filter_class or np.inf) <= 60
                                      else 60)
        return vehicle.integrate() if vehicle.v0 is not None else vehicle
    return vehicle


_BOUNDS = {"omega": (2 * np.pi * 1.0, 2 * np.pi * 100.0), "zeta": (1e-3, 10.0),
           "gap": (0.0, 0.3), "ratio": (1.0, 100.0)}


def fit_occupant(vehicle_pulse, chest_pulse, law="kelvin", *, window=None, prepare=True):
    """Identify an occupant restraint from a test's vehicle and chest pulses.

    The occupant model driven by the vehicle pulse is compared with the
    measured chest acceleration after the same CFC filter as the chest
    channel's, by `scipy.optimize.least_squares` in log space of ω, ζ (and
    ω_u / ω) with the gap bounded in [0, 0.3] m, from a grid of starts.

    Parameters
    ----------
    vehicle_pulse : Pulse or Kinematics
        The vehicle's pulse: a `Pulse` is prepared like `crashctl.fit`
        does (bias removed, CFC 60 unless already filtered at 60 or lower,
        t >= 0) unless ``prepare=False``; `Kinematics` are used as they are.
    chest_pulse : Pulse
        The chest X acceleration of the same test, on the same time base, in
        crashctl's sign (negative while the chest is decelerated, as the
        SAE J211 X axis of a dummy facing forward reads a frontal crash).
        Prepared with CFC 180 (SAE J211-1's class for the chest) unless
        already prepared or ``prepare=False``.
    law : {"kelvin", "two-phase"}
        The restraint law (``"kelvin+unloading"`` is the two-phase law).
    window : (float, float), optional
        Span fitted [s]; default the whole common record.
    prepare : bool, default True
        Prepare the pulses as described.

    Returns
    -------
    OccupantFit

    Raises
    ------
    CrashDataError
        If the chest and vehicle pulses are not sampled alike, or the window
        holds too few samples.
    FitError
        If no start gives a finite residual.

    Examples
    --------
    >>> from crashctl.occupant import fit_occupant
    >>> from crashctl.datasets import nhtsa_10146
    >>> from crashctl.datasets.occupants import nhtsa_10146_chest
    >>> fit = fit_occupant(nhtsa_10146(), nhtsa_10146_chest("driver"))
    >>> bool(fit.rsquare > 0.9), fit.law
    (True, 'kelvin')
    """
    law = _law(law)
    kin = _vehicle_kinematics(vehicle_pulse, prepare)
    chest = _chest_samples(chest_pulse, prepare)
    t, a, _ = _vehicle_samples(kin)
    ct_ = chest.time[chest.time >= -1e-9]
    ca = chest.acceleration[chest.time >= -1e-9]
    if ct_.size < 3:
        raise CrashDataError("the chest pulse has fewer than 3 samples from t = 0")
    h = t[1] - t[0]
    hc = (ct_[-1] - ct_[0]) / (ct_.size - 1)
    if abs(hc - h) > 1e-6 * h or abs(ct_[0] - t[0]) > 1e-3 * h:
        raise CrashDataError(f"the chest pulse is sampled every {hc:.6g} s from t = "
                             f"{ct_[0]:.6g} s, the vehicle pulse every {h:.6g} s from "
                             f"t = {t[0]:.6g} s: they must share one time base (resample one "
                             "onto the other, for example with numpy.interp)")
    n = min(t.size, ct_.size)
    t, a, ca = t[:n], a[:n], ca[:n]
    lo, hi = (t[0], t[-1]) if window is None else (float(window[0]), float(window[1]))
    inside = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if inside.sum() < 10:
        raise CrashDataError(f"the window [{lo:g}, {hi:g}] s holds {int(inside.sum())} samples "
                             f"of the common record [0, {t[-1]:g}] s; need at least 10")
    cfc = chest.channel.filter_class
    y = ca[inside]
    names = ["omega", "zeta", "gap"] + (["omega_u"] if law == "two-phase" else [])

    def occupant_of(theta):
        w, z, g = np.exp(theta[0]), np.exp(theta[1]), theta[2]
        return Occupant(w, z, g, None if law == "kelvin" else w * np.exp(theta[3]))

    def model_chest(occ):
        _, _, f = _simulate(occ, t, a)[:3]
        out = -f
        return cfc_filter(out, h, cfc) if cfc is not None else out

    def residual(theta):
        try:
            return model_chest(occupant_of(theta))[inside] - y
        except ModelError:
            return np.full(y.size, 1e6)

    bounds = [np.log(_BOUNDS["omega"]), np.log(_BOUNDS["zeta"]), _BOUNDS["gap"]]
    if law == "two-phase":
        bounds.append(np.log(_BOUNDS["ratio"]))
    lower, upper = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    starts = [np.array([np.log(2 * np.pi * fr), np.log(z), g])
              for fr in (6.0, 12.0, 24.0) for z in (0.1, 0.4, 1.0) for g in (0.0, 0.04, 0.1)]
    if law == "two-phase":
        starts = [np.append(s, r) for s in starts for r in (np.log(1.5), np.log(4.0))]
    sse0 = [float(np.sum(residual(s) ** 2)) for s in starts]
    order = np.argsort(sse0)
    if not np.isfinite(sse0[order[0]]):
        raise FitError("no start gives a finite residual")
    best = None
    for i in order[:3]:
        x0 = np.clip(starts[i], lower + 1e-12, upper - 1e-12)
        sol = least_squares(residual, x0, bounds=(lower, upper), x_scale="jac",
                            ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=2000)
        if best is None or sol.cost < best.cost:
            best = sol
    occ = occupant_of(best.x)
    r = best.fun
    sse = float(r @ r)
    p = len(names)
    m = y.size
    sst = float(np.sum((y - y.mean()) ** 2))
    s2 = sse / max(m - p, 1)
    # central differences at the optimum: the solver's own Jacobian is one-sided
    J = np.empty((m, p))
    for i in range(p):
        step = 1e-6 * max(1.0, abs(best.x[i]))
        up, down = best.x.copy(), best.x.copy()
        up[i] = min(up[i] + step, upper[i])
        down[i] = max(down[i] - step, lower[i])
        J[:, i] = (residual(up) - residual(down)) / (up[i] - down[i])
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        se_theta = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se_theta = np.full(p, np.nan)
    se_theta = np.where(best.active_mask != 0, np.nan, se_theta)
    values = occ.parameters
    # log-space parameters: d(value) = value d(log value); omega_u = omega · ratio
    se = {"omega": values["omega"] * se_theta[0], "zeta": values["zeta"] * se_theta[1],
          "gap": se_theta[2]}
    if law == "two-phase":
        grad = np.array([values["omega_u"], 0.0, 0.0, values["omega_u"]])
        cov_full = s2 * np.linalg.pinv(J.T @ J)
        se["omega_u"] = (float(np.sqrt(grad @ cov_full @ grad))
                         if best.active_mask[3] == 0 else np.nan)
    response = occ.response(kin)
    return OccupantFit(occupant=occ, parameters=values, standard_errors=se, sse=sse,
                       rmse=float(np.sqrt(s2)), rsquare=1 - sse / sst, n=m, window=(lo, hi),
                       cfc=cfc, response=response, time=t, measured=ca,
                       model=model_chest(occ))
