"""Crash metrics computed from kinematics, for measured pulses and models alike.

All functions take sampled kinematics (time, crush, velocity, acceleration in
SI units, DESIGN conventions: crush toward the barrier, velocity starting at
the impact speed ``v0 > 0``, acceleration negative while the car is stopped).
Events are located between samples: the velocity zero (time of maximum crush)
by a cubic Hermite interpolant that uses the acceleration as the velocity's
slope, the end of deceleration (separation) by linear interpolation, so the
metrics do not jump from sample to sample.
"""

from dataclasses import asdict, dataclass

import numpy as np

from .units import G0

__all__ = ["CrashMetrics", "crash_metrics", "time_of_max_crush", "separation_time",
           "hermite_interpolate", "Metric", "METRICS", "COMPARED", "SWEPT", "metric"]


@dataclass(frozen=True)
class Metric:
    """One crash metric: its key, a label, its SI unit and how it is shown.

    Attributes
    ----------
    key : str
        The `CrashMetrics` attribute.
    label : str
    unit : str
        SI unit ("" for a ratio).
    display_unit : str
        The unit reports show it in.
    factor : float
        display value = factor × SI value.
    """

    key: str
    label: str
    unit: str
    display_unit: str
    factor: float = 1.0

    def display(self, value):
        """`value` (SI) in the display unit."""
        return value * self.factor


#: every metric of `CrashMetrics`, in the order reports list them
METRICS = (
    Metric("max_crush", "maximum dynamic crush C", "m", "m"),
    Metric("time_of_max_crush", "time of maximum crush t_m", "s", "ms", 1e3),
    Metric("separation_time", "separation (end of contact)", "s", "ms", 1e3),
    Metric("rebound_velocity", "rebound velocity v′", "m/s", "m/s"),
    Metric("restitution", "coefficient of restitution e", "", ""),
    Metric("delta_v", "velocity change ΔV", "m/s", "m/s"),
    Metric("peak_deceleration", "peak deceleration", "m/s²", "g", 1 / G0),
    Metric("time_of_peak_deceleration", "time of peak deceleration", "s", "ms", 1e3),
    Metric("mean_deceleration", "mean deceleration ΔV/t_sep", "m/s²", "g", 1 / G0),
    Metric("energy_absorbed", "crush energy ΔE = ½mv0²", "J", "kJ", 1e-3),
    Metric("energy_dissipated", "dissipated energy ΔE′ = (1 − e²)ΔE", "J", "kJ", 1e-3),
)
_BY_KEY = {m.key: m for m in METRICS}
#: the metrics a fit compares between test and model
COMPARED = ("max_crush", "time_of_max_crush", "rebound_velocity", "restitution",
            "peak_deceleration", "time_of_peak_deceleration")
#: the metrics a sweep returns for every design
SWEPT = ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
         "restitution", "peak_deceleration", "time_of_peak_deceleration")


def metric(key):
    """The `Metric` of a key.

    Examples
    --------
    >>> m = metric("time_of_max_crush")
    >>> m.display_unit, m.display(0.0742)
    ('ms', 74.2)
    """
    try:
        return _BY_KEY[key]
    except KeyError:
        raise KeyError(f"unknown metric {key!r}; expected one of {', '.join(_BY_KEY)}") from None


@dataclass(frozen=True)
class CrashMetrics:
    """Metrics of one crash (DESIGN §4). SI units; NaN where an event does not occur.

    Attributes
    ----------
    v0 : float
        Impact speed [m/s].
    mass : float or None
        Mass [kg] used for the energies (None if unknown).
    max_crush : float
        Maximum dynamic crush C [m]: the crush at the first velocity zero.
    time_of_max_crush : float
        t_m [s].
    separation_time : float
        First time after t_m where the deceleration ends [s].
    rebound_velocity : float
        Velocity at separation [m/s] (negative: away from the barrier).
    restitution : float
        e = |v'| / v0.
    delta_v : float
        v0 + |v'| [m/s].
    peak_deceleration : float
        Largest deceleration (positive) over the contact phase [m/s²].
    time_of_peak_deceleration : float
        Its time [s].
    mean_deceleration : float
        delta_v / separation_time [m/s²].
    energy_absorbed : float
        ΔE = ½ m v0² [J] (NaN if the mass is unknown).
    energy_dissipated : float
        ΔE' = (1 − e²) ΔE [J].
    """

    v0: float
    mass: float | None
    max_crush: float
    time_of_max_crush: float
    separation_time: float
    rebound_velocity: float
    restitution: float
    delta_v: float
    peak_deceleration: float
    time_of_peak_deceleration: float
    mean_deceleration: float
    energy_absorbed: float
    energy_dissipated: float

    @property
    def peak_deceleration_g(self):
        """Peak deceleration in g."""
        return self.peak_deceleration / G0

    def as_dict(self):
        """The metrics as a plain dict of floats (JSON-ready; NaN stays NaN)."""
        return asdict(self)


def hermite_interpolate(t0, t1, y0, y1, d0, d1, tq):
    """Evaluate the cubic Hermite interpolant of (y, dy/dt) on [t0, t1] at `tq`."""
    h = t1 - t0
    s = (tq - t0) / h
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s * s * (3 - 2 * s)
    h11 = s * s * (s - 1)
    return h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1


def _first_crossing(y, start, rising):
    """Index i >= start with y[i] -> y[i+1] the first sign change (None if there is none).

    Only a change that goes from beyond 1e-10 of the signal's peak on one side
    to beyond it on the other counts: a model creeping to rest dithers about
    zero by rounding, which is not an event. The crossing itself is the last
    sign change before the signal clears that band.
    """
    z = -np.asarray(y[start:]) if rising else np.asarray(y[start:])
    floor = 1e-13 * np.abs(y).max()
    # an exact zero counts as reaching the other side (free flight after
    # separation has zero acceleration); dither within the band does not
    pos, neg = z > floor, (z < -floor) | (z == 0)
    seen_pos = np.maximum.accumulate(pos)
    q = np.flatnonzero(neg & np.concatenate([[False], seen_pos[:-1]]))
    if q.size == 0:
        return None
    q = int(q[0])
    i = q - 1 - int(np.argmax(z[q - 1::-1] > 0))
    return start + i


def time_of_max_crush(time, velocity, acceleration=None):
    """Time of the first velocity zero (maximum dynamic crush) and its sample index.

    Parameters
    ----------
    time, velocity : array_like
        Samples [s], [m/s]; the velocity starts positive.
    acceleration : array_like, optional
        dv/dt [m/s²]; when given, the zero is located on the cubic Hermite
        interpolant of the velocity, otherwise by linear interpolation.

    Returns
    -------
    t_m : float
        NaN if the velocity never reaches zero in the record.
    index : int or None
        The sample i with time[i] <= t_m < time[i + 1].

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2, 21)
    >>> round(time_of_max_crush(t, np.cos(t), -np.sin(t))[0], 6)
    1.570796
    """
    time = np.asarray(time, dtype=float)
    v = np.asarray(velocity, dtype=float)
    i = _first_crossing(v, 0, rising=False)
    if i is None:
        return np.nan, None
    t0, t1, v0, v1 = time[i], time[i + 1], v[i], v[i + 1]
    tz = t0 + (t1 - t0) * v0 / (v0 - v1)
    if acceleration is not None and v0 != v1:
        a = np.asarray(acceleration, dtype=float)
        # Newton on the Hermite cubic, bracketed in [t0, t1]; it is monotone there
        # for any smooth signal sampled finely enough, a few steps reach machine precision.
        lo, hi = t0, t1
        for _ in range(30):
            h = t1 - t0
            s = (tz - t0) / h
            f = hermite_interpolate(t0, t1, v0, v1, a[i], a[i + 1], tz)
            df = ((6 * s * s - 6 * s) * v0 + (3 * s * s - 4 * s + 1) * h * a[i]
                  + (6 * s - 6 * s * s) * v1 + (3 * s * s - 2 * s) * h * a[i + 1]) / h
            if f > 0:
                lo = tz
            else:
                hi = tz
            step = f / df if df != 0 else 0.0
            new = tz - step
            if not (lo <= new <= hi) or df == 0:
                new = 0.5 * (lo + hi)
            if abs(new - tz) <= 1e-15 * max(abs(tz), 1e-300):
                tz = new
                break
            tz = new
    return float(tz), i


def separation_time(time, acceleration, start=0):
    """First time at or after sample `start` where the acceleration rises through zero.

    This is the end of contact with the barrier: the deceleration has ended.
    Returns ``(t_sep, index)``; ``(nan, None)`` if it does not happen in the record.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 4, 41)
    >>> round(separation_time(t, -np.sin(t))[0], 3)
    3.142
    """
    time = np.asarray(time, dtype=float)
    a = np.asarray(acceleration, dtype=float)
    i = _first_crossing(a, start, rising=True)
    if i is None:
        return np.nan, None
    tz = time[i] + (time[i + 1] - time[i]) * (-a[i]) / (a[i + 1] - a[i])
    return float(tz), i


def _peak(time, a):
    """Largest deceleration −min(a) and its time, between samples.

    The extremum of the parabola through the lowest sample and its two
    neighbours (on uniform or non-uniform spacing), kept only when it lies
    between them: a peak is not quantised to the sampling interval.
    """
    k = int(np.argmin(a))
    if 0 < k < a.size - 1:
        t0, t1, t2 = time[k - 1:k + 2]
        y0, y1, y2 = a[k - 1:k + 2]
        d01, d12 = (y1 - y0) / (t1 - t0), (y2 - y1) / (t2 - t1)
        curv = (d12 - d01) / (t2 - t0)
        if curv > 0:
            tv = 0.5 * (t0 + t1) - d01 / (2 * curv)
            if t0 <= tv <= t2:
                yv = y1 + d01 * (tv - t1) + curv * (tv - t0) * (tv - t1)
                return float(-min(yv, y1)), float(tv if yv < y1 else t1)
    return float(-a[k]), float(time[k])


def crash_metrics(time, crush, velocity, acceleration, v0=None, mass=None):
    """Compute the crash metrics of DESIGN §4 from sampled kinematics.

    Parameters
    ----------
    time : array_like
        Time [s], increasing, starting at first contact.
    crush, velocity, acceleration : array_like
        Crush [m], velocity [m/s], acceleration [m/s²] at `time`.
    v0 : float, optional
        Impact speed [m/s]; default ``velocity[0]``.
    mass : float, optional
        Mass [kg] for the energies.

    Returns
    -------
    CrashMetrics

    Examples
    --------
    A spring-mass model, x = (v0/w) sin(w t), rebounds elastically:

    >>> import numpy as np
    >>> w, v0 = 20.0, 10.0
    >>> t = np.linspace(0, 0.3, 3001)
    >>> m = crash_metrics(t, v0 / w * np.sin(w * t), v0 * np.cos(w * t),
    ...                   -v0 * w * np.sin(w * t), mass=1000.0)
    >>> round(m.max_crush, 6), round(m.time_of_max_crush, 6), round(m.restitution, 4)
    (0.5, 0.07854, 1.0)
    """
    time = np.asarray(time, dtype=float)
    x = np.asarray(crush, dtype=float)
    v = np.asarray(velocity, dtype=float)
    a = np.asarray(acceleration, dtype=float)
    v0 = float(v[0]) if v0 is None else float(v0)
    t_m, i = time_of_max_crush(time, v, a)
    if i is None:
        c_max = t_sep = v_reb = np.nan
        j = None
    else:
        # crush at t_m on the Hermite interpolant of x with slope v (same order as t_m itself)
        c_max = float(hermite_interpolate(time[i], time[i + 1], x[i], x[i + 1], v[i], v[i + 1], t_m))
        t_sep, j = separation_time(time, a, start=i)
        if j is None:
            v_reb = np.nan
        else:
            v_reb = float(hermite_interpolate(time[j], time[j + 1], v[j], v[j + 1],
                                              a[j], a[j + 1], t_sep))
    e = abs(v_reb) / v0 if np.isfinite(v_reb) else np.nan
    stop = len(time) if j is None else j + 2
    peak, t_peak = _peak(time[:stop], a[:stop])
    dv = v0 + abs(v_reb) if np.isfinite(v_reb) else np.nan
    mean_dec = dv / (t_sep - time[0]) if np.isfinite(t_sep) else np.nan
    e_abs = 0.5 * float(mass) * v0 ** 2 if mass is not None else np.nan
    return CrashMetrics(
        v0=v0, mass=None if mass is None else float(mass), max_crush=c_max,
        time_of_max_crush=t_m, separation_time=t_sep, rebound_velocity=v_reb,
        restitution=e, delta_v=dv, peak_deceleration=peak, time_of_peak_deceleration=t_peak,
        mean_deceleration=mean_dec, energy_absorbed=e_abs,
        energy_dissipated=(1 - e ** 2) * e_abs if np.isfinite(e) else np.nan)
