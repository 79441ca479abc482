"""Pulse severity metrics: how hard a crash pulse is on an occupant.

Engineers compare vehicles' crash pulses by a few numbers besides the peak
deceleration. All of them are pure functions of the vehicle's motion from
first contact (``time[0]``), in SI units and the DESIGN conventions (velocity
toward the barrier starting at ``v0 > 0``, acceleration negative while the car
is stopped):

- `occupant_load_criterion` (OLC), Euro NCAP's measure of how hard an ideally
  restrained occupant is loaded by the pulse;
- `equivalent_square_wave` (ESW), the constant deceleration that stops the
  car from ``v0`` within the same maximum dynamic crush, ``v0² / (2 C)``;
- `mean_deceleration_to_stop`, the constant deceleration that stops the car
  from ``v0`` at the same time t_m, ``v0 / t_m``;
- `time_to_zero_velocity`, t_m itself.

Each takes ``(time, acceleration, v0)``, or the velocity (and displacement)
when they are at hand, through the keywords ``velocity=`` and
``displacement=``. Without them the velocity is ``v0 + ∫a dt`` and the
displacement ``∫v dt``, both by the cumulative trapezoidal rule exactly as
`crashctl.Pulse.integrate` does, so a test gives the same numbers from its
pulse and from its `Kinematics`. Between samples the velocity is the cubic
Hermite interpolant with the acceleration as its slope and the displacement
the one with the velocity as its slope, as in `crashctl.metrics`: events are
located between samples, not at them. `pulse_severity` computes them all
from a `Kinematics` (a test's or a model response's alike).
"""

from dataclasses import asdict, dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import brentq

from ._validation import sample_array, time_array
from .errors import CrashDataError, ModelError
from .metrics import hermite_interpolate, time_of_max_crush
from .units import G0

__all__ = ["OLC_FREE_FLIGHT", "OLC_RESTRAINT", "OLCResult", "PulseSeverity",
           "occupant_load_criterion", "olc", "equivalent_square_wave",
           "mean_deceleration_to_stop", "time_to_zero_velocity", "pulse_severity"]

#: Euro NCAP's free-flight distance of the virtual occupant [m]
OLC_FREE_FLIGHT = 0.065
#: Euro NCAP's restraint distance of the virtual occupant [m]
OLC_RESTRAINT = 0.235


class _Motion:
    """Validated vehicle motion (t, x, v, a) with Hermite interpolants between samples."""

    def __init__(self, time, acceleration, v0, velocity, displacement):
        t = time_array(time)
        if acceleration is None and velocity is None:
            raise CrashDataError("give the vehicle's acceleration (with v0) or its velocity")
        a = None if acceleration is None else sample_array("acceleration", acceleration, t.size)
        if velocity is None:
            if v0 is None:
                raise CrashDataError("the impact speed v0 [m/s] is needed to integrate the "
                                     "acceleration to a velocity; give v0= or velocity=")
            v0 = _speed(v0)
            v = v0 + cumulative_trapezoid(a, t, initial=0.0)
        else:
            v = sample_array("velocity", velocity, t.size)
            v0 = float(v[0]) if v0 is None else _speed(v0)
        if not v0 > 0:
            raise CrashDataError(f"the velocity starts at {v0!r} m/s, but a crash record starts "
                                 "at the impact speed v0 > 0 (toward the barrier)")
        if a is None:
            # the slope of the sampled velocity, for the Hermite interpolant
            a = np.gradient(v, t)
        if displacement is None:
            x = cumulative_trapezoid(v, t, initial=0.0)
        else:
            x = sample_array("displacement", displacement, t.size)
            x = x - x[0]
        self.t, self.x, self.v, self.a, self.v0 = t, x, v, a, v0

    def _step(self, t):
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2))

    def velocity(self, t):
        i = self._step(t)
        return float(hermite_interpolate(self.t[i], self.t[i + 1], self.v[i], self.v[i + 1],
                                         self.a[i], self.a[i + 1], t))

    def displacement(self, t):
        i = self._step(t)
        return float(hermite_interpolate(self.t[i], self.t[i + 1], self.x[i], self.x[i + 1],
                                         self.v[i], self.v[i + 1], t))

    def first_root(self, f, values, start):
        """First t >= start where f rises to >= 0, between samples; None if it does not.

        `values` are f at the samples after `start`; f(start) < 0.
        """
        later = np.flatnonzero(self.t > start)
        hit = np.flatnonzero(values >= 0)
        if hit.size == 0:
            return None
        k = int(later[hit[0]])
        lo = max(self.t[k - 1], start)
        return float(brentq(f, lo, self.t[k], xtol=1e-15, rtol=4 * np.finfo(float).eps))


def _speed(v0):
    try:
        v0 = float(v0)
    except (TypeError, ValueError):
        raise TypeError(f"v0 must be a speed in m/s, got {v0!r}") from None
    if not np.isfinite(v0) or v0 <= 0:
        raise CrashDataError(f"v0 must be a finite positive impact speed [m/s], got {v0!r}")
    return v0


def _distance(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a distance in m, got {value!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ModelError(f"{name} must be a finite positive distance [m], got {value!r}")
    return value


@dataclass(frozen=True)
class OLCResult:
    """The occupant load criterion of a pulse and the times that define it.

    Attributes
    ----------
    value : float
        OLC [m/s²], the virtual occupant's constant deceleration; NaN when
        it is not defined by the record (`reason` says why).
    t1 : float
        End of the free flight [s] (NaN if it does not end in the record).
    t2 : float
        End of the restraint phase [s], when the occupant has the
        vehicle's velocity (NaN if it does not end in the record).
    velocity_t2 : float
        The vehicle's (and occupant's) velocity at t2 [m/s].
    free_flight, restraint : float
        The distances used [m] (Euro NCAP: 0.065 and 0.235).
    reason : str
        Empty when the OLC is defined, else why it is NaN.
    """

    value: float
    t1: float
    t2: float
    velocity_t2: float
    free_flight: float
    restraint: float
    reason: str = ""

    @property
    def value_g(self):
        """OLC in g (``value / G0``, G0 = 9.80665 m/s²)."""
        return self.value / G0

    @property
    def defined(self):
        """Whether the record defines the OLC."""
        return not self.reason


def occupant_load_criterion(time, acceleration=None, v0=None, *, velocity=None,
                            displacement=None, free_flight=OLC_FREE_FLIGHT,
                            restraint=OLC_RESTRAINT):
    """The occupant load criterion (OLC) of a vehicle crash pulse.

    Definition (Euro NCAP Technical Bulletin TB 027, *MPDB compatibility
    assessment*): a virtual occupant moves on at the impact speed ``v0``,
    unrestrained, while the vehicle slows down, until it has moved
    `free_flight` (65 mm) relative to the vehicle, at t1; from then it is
    restrained with a constant deceleration, the OLC, until it has the
    vehicle's velocity, at t2, having moved a further `restraint` (235 mm)
    relative to the vehicle. With V(t) the vehicle's velocity and X(t) its
    displacement since first contact (t0 = ``time[0]``)::

        v0 (t1 − t0) − X(t1) = free_flight
        ½ (v0 + V(t2)) (t2 − t1) − (X(t2) − X(t1)) = restraint
        OLC = (v0 − V(t2)) / (t2 − t1)

    Euro NCAP applies it to the MPDB trolley's CFC 180 pulse and quotes it
    in g of 9.81 m/s²; `OLCResult.value_g` divides by crashctl's
    G0 = 9.80665 m/s² (0.03 % more).

    Parameters
    ----------
    time : array_like
        Time [s], strictly increasing, from first contact.
    acceleration : array_like, optional
        Vehicle acceleration [m/s²] (negative while it is stopped); needed
        unless `velocity` is given.
    v0 : float, optional
        Impact speed [m/s]; needed with `acceleration` alone, default
        ``velocity[0]``.
    velocity, displacement : array_like, optional
        The vehicle's velocity [m/s] and displacement [m] at `time`, when
        known (a model's exact response); by default integrated.
    free_flight, restraint : float, optional
        The virtual occupant's distances [m].

    Returns
    -------
    OLCResult
        NaN with a `reason` when the free flight or the restraint phase
        does not end within the record (a record cut short, or a pulse too
        mild to stop the occupant within the distances).

    Raises
    ------
    CrashDataError
        For samples that are not finite, times that do not increase, a
        missing v0.
    ModelError
        For distances that are not positive.

    Examples
    --------
    A square pulse of 20 g stops the occupant at 20 g × (1 + 65/235):

    >>> import numpy as np
    >>> t = np.linspace(0.0, 0.15, 1501)
    >>> r = occupant_load_criterion(t, np.full(t.size, -20 * 9.80665), v0=30.0)
    >>> round(r.value_g, 6), round(20 * (1 + 65 / 235), 6)
    (25.531915, 25.531915)
    """
    d1 = _distance("free_flight", free_flight)
    d2 = _distance("restraint", restraint)
    m = _Motion(time, acceleration, v0, velocity, displacement)
    t0 = m.t[0]

    def undefined(reason, t1=np.nan):
        return OLCResult(np.nan, t1, np.nan, np.nan, d1, d2, reason)

    def gap1(t):
        return m.v0 * (t - t0) - m.displacement(t) - d1

    t1 = m.first_root(gap1, m.v0 * (m.t[1:] - t0) - m.x[1:] - d1, t0)
    if t1 is None:
        rel = float(m.v0 * (m.t[-1] - t0) - m.x[-1])
        return undefined(f"the free flight does not end within the record: by its end, "
                         f"t = {m.t[-1]:.6g} s, the virtual occupant has moved "
                         f"{1e3 * rel:.4g} mm relative to the vehicle, not the "
                         f"{1e3 * d1:.4g} mm of the free flight")
    x1 = m.displacement(t1)

    def gap2(t):
        return 0.5 * (m.v0 + m.velocity(t)) * (t - t1) - (m.displacement(t) - x1) - d2

    later = m.t > t1
    values = 0.5 * (m.v0 + m.v[later]) * (m.t[later] - t1) - (m.x[later] - x1) - d2
    t2 = m.first_root(gap2, values, t1)
    if t2 is None:
        return undefined(f"the restraint phase does not end within the record: the virtual "
                         f"occupant, restrained from t1 = {t1:.6g} s, does not reach the "
                         f"vehicle's velocity within {1e3 * d2:.4g} mm before the record ends "
                         f"at t = {m.t[-1]:.6g} s", t1)
    v2 = m.velocity(t2)
    return OLCResult((m.v0 - v2) / (t2 - t1), t1, t2, v2, d1, d2)


#: the usual short name
olc = occupant_load_criterion


def _stop(m):
    """t_m and C of a motion: the first velocity zero and the displacement there."""
    t_m, i = time_of_max_crush(m.t, m.v, m.a)
    if i is None:
        return np.nan, np.nan
    return t_m, float(hermite_interpolate(m.t[i], m.t[i + 1], m.x[i], m.x[i + 1],
                                          m.v[i], m.v[i + 1], t_m))


def time_to_zero_velocity(time, acceleration=None, v0=None, *, velocity=None):
    """The time t_m at which the vehicle's velocity first reaches zero [s].

    For a rigid-barrier test this is the time of maximum dynamic crush.
    Located on the cubic Hermite interpolant of the velocity (slope: the
    acceleration), as `crashctl.metrics.time_of_max_crush` does.

    Parameters
    ----------
    time : array_like
        Time [s] from first contact.
    acceleration : array_like, optional
        Vehicle acceleration [m/s²]; needed unless `velocity` is given.
    v0 : float, optional
        Impact speed [m/s] (with `acceleration`).
    velocity : array_like, optional
        The vehicle's velocity [m/s].

    Returns
    -------
    float
        NaN if the vehicle does not stop within the record.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 0.2, 2001)
    >>> round(time_to_zero_velocity(t, np.full(t.size, -100.0), v0=10.0), 9)
    0.1
    """
    return float(_stop(_Motion(time, acceleration, v0, velocity, None))[0])


def equivalent_square_wave(time, acceleration=None, v0=None, *, velocity=None,
                           displacement=None):
    """The equivalent square wave ESW = v0² / (2 C) [m/s²].

    Huang's ESW (*Vehicle Crash Mechanics*, 2002): the constant deceleration
    that stops the vehicle from ``v0`` within the pulse's own maximum
    dynamic crush C (the displacement at the first velocity zero), so it
    absorbs the same kinetic energy over the same crush. It is the
    displacement-matched square wave; `mean_deceleration_to_stop`, ``v0/t_m``,
    is the time-matched one. For a true square wave the two are equal; for a
    real pulse the ESW is the larger when the pulse is front-loaded.

    Parameters
    ----------
    time : array_like
        Time [s] from first contact.
    acceleration : array_like, optional
        Vehicle acceleration [m/s²]; needed unless `velocity` is given.
    v0 : float, optional
        Impact speed [m/s] (with `acceleration`).
    velocity, displacement : array_like, optional
        The vehicle's velocity [m/s] and displacement [m], when known.

    Returns
    -------
    float
        NaN if the vehicle does not stop within the record.

    Examples
    --------
    A square wave is its own ESW:

    >>> import numpy as np
    >>> t = np.linspace(0.0, 0.2, 2001)
    >>> round(equivalent_square_wave(t, np.full(t.size, -100.0), v0=10.0), 6)
    100.0
    """
    m = _Motion(time, acceleration, v0, velocity, displacement)
    _, c = _stop(m)
    return float(m.v0 ** 2 / (2 * c)) if np.isfinite(c) and c > 0 else np.nan


def mean_deceleration_to_stop(time, acceleration=None, v0=None, *, velocity=None):
    """The mean deceleration from impact to the first velocity zero, v0 / t_m [m/s²].

    The velocity change over [0, t_m] is ``v0``, so this is the mean of the
    deceleration over the loading phase: the time-matched square wave.
    (`crashctl.metrics.CrashMetrics.mean_deceleration` is another mean, the
    velocity change including the rebound over the time to separation.)

    Parameters
    ----------
    time : array_like
        Time [s] from first contact.
    acceleration : array_like, optional
        Vehicle acceleration [m/s²]; needed unless `velocity` is given.
    v0 : float, optional
        Impact speed [m/s] (with `acceleration`).
    velocity : array_like, optional
        The vehicle's velocity [m/s].

    Returns
    -------
    float
        NaN if the vehicle does not stop within the record.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 0.2, 2001)
    >>> round(mean_deceleration_to_stop(t, np.full(t.size, -100.0), v0=10.0), 6)
    100.0
    """
    m = _Motion(time, acceleration, v0, velocity, None)
    t_m, _ = _stop(m)
    return float(m.v0 / (t_m - m.t[0])) if np.isfinite(t_m) else np.nan


@dataclass(frozen=True)
class PulseSeverity:
    """The severity metrics of one crash pulse (SI units; NaN where undefined).

    Attributes
    ----------
    v0 : float
        Impact speed [m/s].
    olc : OLCResult
        The occupant load criterion with its times.
    esw : float
        Equivalent square wave v0² / (2 C) [m/s²].
    max_crush : float
        C [m], the displacement at the first velocity zero.
    time_to_zero_velocity : float
        t_m [s].
    mean_deceleration_to_stop : float
        v0 / t_m [m/s²].
    """

    v0: float
    olc: OLCResult
    esw: float
    max_crush: float
    time_to_zero_velocity: float
    mean_deceleration_to_stop: float

    @property
    def olc_g(self):
        """OLC [g]."""
        return self.olc.value_g

    @property
    def esw_g(self):
        """ESW [g]."""
        return self.esw / G0

    @property
    def mean_deceleration_to_stop_g(self):
        """v0 / t_m [g]."""
        return self.mean_deceleration_to_stop / G0

    def as_dict(self):
        """The metrics as a flat dict of floats (SI), with the OLC's times and reason."""
        out = {k: v for k, v in asdict(self).items() if k != "olc"}
        out.update(olc=self.olc.value, olc_t1=self.olc.t1, olc_t2=self.olc.t2,
                   olc_reason=self.olc.reason)
        return out

    def report(self):
        """The metrics as a small text table (g and ms).

        Examples
        --------
        >>> import numpy as np
        >>> t = np.linspace(0.0, 0.2, 2001)
        >>> s = pulse_severity((t, np.full(t.size, -100.0), 10.0))
        >>> print(s.report().splitlines()[0])
        OLC                                       13.02 g   (t1 = 36.06 ms, t2 = 166.4 ms)
        """
        def g(x):
            return "—" if not np.isfinite(x) else f"{x / G0:.4g} g"

        o = self.olc
        olc_note = (f"(t1 = {1e3 * o.t1:.4g} ms, t2 = {1e3 * o.t2:.4g} ms)" if o.defined
                    else f"({o.reason})")
        rows = [("OLC", g(o.value), olc_note),
                ("equivalent square wave v0²/(2C)", g(self.esw),
                 f"(C = {self.max_crush:.4g} m)" if np.isfinite(self.max_crush) else ""),
                ("mean deceleration to t_m, v0/t_m", g(self.mean_deceleration_to_stop), ""),
                ("time to zero velocity t_m",
                 "—" if not np.isfinite(self.time_to_zero_velocity)
                 else f"{1e3 * self.time_to_zero_velocity:.4g} ms", "")]
        return "\n".join(f"{a:<34}{b:>15}   {c}".rstrip() for a, b, c in rows)


def pulse_severity(kinematics, *, free_flight=OLC_FREE_FLIGHT, restraint=OLC_RESTRAINT):
    """All severity metrics of a crash: OLC, ESW, v0 / t_m and t_m.

    Parameters
    ----------
    kinematics : Kinematics or tuple
        A `crashctl.Kinematics` — a test's (``pulse.integrate()``) or a model
        response, whose exact velocity and crush are then used — or a tuple
        ``(time, acceleration, v0)``.
    free_flight, restraint : float, optional
        The OLC's distances [m].

    Returns
    -------
    PulseSeverity

    Examples
    --------
    >>> import crashctl as cc
    >>> s = pulse_severity(cc.Kelvin(k=7e5, c=2e4, m=1700.0).crash(cc.kmh(56)))
    >>> round(s.olc_g, 2), round(s.esw_g, 2), round(1e3 * s.time_to_zero_velocity, 1)
    (30.5, 23.69, 65.7)
    """
    if isinstance(kinematics, tuple):
        if len(kinematics) != 3:
            raise TypeError("a tuple must be (time, acceleration, v0)")
        time, acceleration, v0 = kinematics
        velocity = displacement = None
    else:
        try:
            time, acceleration, v0 = kinematics.time, kinematics.acceleration, kinematics.v0
            velocity, displacement = kinematics.velocity, kinematics.crush
        except AttributeError:
            raise TypeError(f"pulse_severity needs a Kinematics or (time, acceleration, v0), "
                            f"got {type(kinematics).__name__}") from None
    m = _Motion(time, acceleration, v0, velocity, displacement)
    t_m, c = _stop(m)
    return PulseSeverity(
        v0=m.v0,
        olc=occupant_load_criterion(m.t, m.a, m.v0, velocity=m.v, displacement=m.x,
                                    free_flight=free_flight, restraint=restraint),
        esw=m.v0 ** 2 / (2 * c) if np.isfinite(c) and c > 0 else np.nan,
        max_crush=c, time_to_zero_velocity=t_m,
        mean_deceleration_to_stop=m.v0 / (t_m - m.t[0]) if np.isfinite(t_m) else np.nan)
