"""Plausibility of a measured crash test, checked before anything is fitted to it.

A wrong unit, speed or sign does not make a crash pulse unreadable; it makes
it describe a crash no road vehicle has, and every number fitted to it is
then nonsense with a straight face. `check_test` holds the integrated test
against the ranges of real frontal crash tests and says what is likely wrong:
an error where no real test can look like this, a `PlausibilityWarning` where
an unusual test might.

==========================  ===========  ===========  ==========================
quantity                    warning      error        a likely cause beyond it
==========================  ===========  ===========  ==========================
impact speed v0             > 120 km/h   > 360 km/h   km/h or mph given as m/s
peak deceleration           > 150 g      > 500 g      m/s² labelled as g
maximum dynamic crush C     > 1.5 m      > 3 m        speed too high, unit wrong
record length               —            > 10 s       times in ms read as s
stop within the record      —            required     speed, unit or sign wrong
rebound speed               —            > v0         m/s² labelled as g
==========================  ===========  ===========  ==========================

Vehicle pulses of frontal barrier tests peak at some 20–80 g and crush the
front by 0.3–1.2 m at 25–64 km/h (NHTSA NCAP 56 km/h, IIHS 64 km/h); the
limits leave a wide margin around them.
"""

import warnings

import numpy as np

from .errors import CrashDataError
from .units import G0

__all__ = ["check_test", "check_time", "PlausibilityWarning", "LIMITS"]

#: (warning, error) thresholds, SI units; see the module's table
LIMITS = {"v0": (120 / 3.6, 360 / 3.6), "peak_deceleration": (150 * G0, 500 * G0),
          "max_crush": (1.5, 3.0), "duration": (None, 10.0)}


class PlausibilityWarning(UserWarning):
    """A test that is unusual for a road-vehicle crash, but may be meant."""


def check_test(kin, source=None):
    """Raise or warn when an integrated test cannot be (or is unlikely to be) a real crash.

    Parameters
    ----------
    kin : Kinematics
        The test from impact on (t >= 0), with its impact speed.
    source : str, optional
        The file, for the messages.

    Returns
    -------
    list of str
        The warnings given (each also issued as a `PlausibilityWarning`).

    Raises
    ------
    CrashDataError
        For a test no road vehicle's crash looks like, naming the likely cause.

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> t = np.linspace(0, 0.1, 101)
    >>> stops = cc.Kinematics(t, 10 * t - 50 * t ** 2, 10 - 100 * t, np.full(101, -100.0), v0=10.0)
    >>> check_test(stops)
    []
    >>> never = cc.Kinematics(t, 10 * t - 0.5 * t ** 2, 10 - t, np.full(101, -1.0), v0=10.0)
    >>> check_test(never)
    Traceback (most recent call last):
    ...
    crashctl.errors.CrashDataError: the test does not stop within its record (0–100 ms): ...
    """
    where = f"{source}: " if source else ""
    found = []

    def fail(message):
        raise CrashDataError(message, source)

    def warn(message):
        found.append(message)
        warnings.warn(where + message, PlausibilityWarning, stacklevel=3)

    v0 = kin.v0
    t, v, a = kin.time, kin.velocity, kin.acceleration
    check_time(t, source)
    duration = float(t[-1] - t[0])
    if v0 is not None:
        kmh = 3.6 * v0
        if v0 > LIMITS["v0"][1]:
            fail(f"an impact speed of {v0:.4g} m/s ({kmh:.4g} km/h) is beyond any vehicle crash "
                 "test: was a speed in km/h or mph given as m/s?")
        if v0 > LIMITS["v0"][0]:
            warn(f"an impact speed of {kmh:.4g} km/h is far above crash-test speeds "
                 "(25–64 km/h): is its unit right?")
    peak = float(-np.min(a))
    if peak > LIMITS["peak_deceleration"][1]:
        fail(f"the peak deceleration is {peak / G0:.4g} g; vehicle pulses peak at some 20–80 g: "
             "is an acceleration in m/s² labelled as g?")
    if not np.any(a < 0):
        fail("the pulse never decelerates the car: is its sign wrong (SAE J211 X points "
             "forward, so a frontal pulse is negative)?")
    stop = np.flatnonzero(v <= 0)
    if stop.size == 0:
        fail(f"the test does not stop within its record (0–{1e3 * duration:.4g} ms): its "
             f"velocity only falls from {v[0]:.4g} to {v[-1]:.4g} m/s. The impact speed may be too "
             "high, the acceleration's unit or sign wrong, or the record cut before the "
             "maximum crush")
    rebound = float(-np.min(v))
    if v0 is not None and rebound > v0:
        fail(f"the car leaves at {rebound:.4g} m/s, faster than it came ({v0:.4g} m/s): a "
             "barrier returns at most the energy it took. Is an acceleration in m/s² labelled as "
             "g, or the impact speed too low?")
    if peak > LIMITS["peak_deceleration"][0]:
        warn(f"the peak deceleration is {peak / G0:.4g} g, high for a vehicle pulse (20–80 g): "
             "is its unit right?")
    crush = float(np.max(kin.crush))
    if crush > LIMITS["max_crush"][1]:
        fail(f"the maximum crush is {crush:.4g} m; a car's front crushes by at most about 1.5 m: "
             "is the impact speed or the acceleration's unit wrong?")
    if crush > LIMITS["max_crush"][0]:
        warn(f"the maximum crush is {crush:.4g} m, deep for a car's front (0.3–1.2 m)")
    return found


def check_time(time, source=None):
    """Raise when a record's time base cannot be a crash's (checked before filtering it).

    Parameters
    ----------
    time : array_like
        Sample times [s].
    source : str, optional
        The file, for the message.

    Examples
    --------
    >>> check_time([0.0, 0.0001, 0.0002])
    >>> check_time([0.0, 100.0, 300.0])
    Traceback (most recent call last):
    ...
    crashctl.errors.CrashDataError: the record lasts 300 s; a crash lasts well under a second: are the times in ms read as s?
    """
    t = np.asarray(time, dtype=float)
    duration = float(t[-1] - t[0])
    if duration > LIMITS["duration"][1]:
        raise CrashDataError(f"the record lasts {duration:.4g} s; a crash lasts well under a "
                             "second: are the times in ms read as s?", source)

