"""Unit constants and conversions used throughout crashctl.

Everything inside crashctl is SI (kg, m, s, N/m, N·s/m, m/s, m/s²). These
helpers convert the units crash engineers quote: km/h for impact speed and the
standard acceleration of gravity ``g0`` for decelerations.
"""

import re

import numpy as np

from .errors import ModelError

__all__ = ["G0", "kmh", "to_kmh", "g_to_ms2", "ms2_to_g", "parse_quantity"]

#: Standard acceleration of gravity [m/s²] (ISO 80000-3).
G0 = 9.80665

_KMH = 1.0 / 3.6


def kmh(speed):
    """Convert a speed in km/h to m/s.

    Parameters
    ----------
    speed : float or array_like
        Speed [km/h].

    Examples
    --------
    >>> round(kmh(36.0), 12)
    10.0
    """
    return np.asarray(speed, dtype=float) * _KMH if np.ndim(speed) else float(speed) * _KMH


def to_kmh(speed):
    """Convert a speed in m/s to km/h.

    Parameters
    ----------
    speed : float or array_like
        Speed [m/s].

    Examples
    --------
    >>> to_kmh(10.0)
    36.0
    """
    return np.asarray(speed, dtype=float) * 3.6 if np.ndim(speed) else float(speed) * 3.6


def g_to_ms2(accel):
    """Convert an acceleration in g (multiples of `G0`) to m/s².

    Parameters
    ----------
    accel : float or array_like
        Acceleration [g].

    Examples
    --------
    >>> g_to_ms2(1.0)
    9.80665
    """
    return np.asarray(accel, dtype=float) * G0 if np.ndim(accel) else float(accel) * G0


def ms2_to_g(accel):
    """Convert an acceleration in m/s² to g.

    Parameters
    ----------
    accel : float or array_like
        Acceleration [m/s²].

    Examples
    --------
    >>> ms2_to_g(9.80665)
    1.0
    """
    return np.asarray(accel, dtype=float) / G0 if np.ndim(accel) else float(accel) / G0


# unit suffix -> (quantity, factor to SI)
_SUFFIXES = {
    "kmh": ("speed", _KMH), "km/h": ("speed", _KMH), "kph": ("speed", _KMH),
    "m/s": ("speed", 1.0), "mps": ("speed", 1.0),
    "g": ("acceleration", G0), "m/s2": ("acceleration", 1.0), "m/s^2": ("acceleration", 1.0),
    "kg": ("mass", 1.0), "t": ("mass", 1000.0),
    "m": ("length", 1.0), "mm": ("length", 1e-3), "cm": ("length", 1e-2),
    "s": ("time", 1.0), "ms": ("time", 1e-3),
    "n/m": ("stiffness", 1.0), "kn/m": ("stiffness", 1e3),
    "ns/m": ("damping", 1.0), "n*s/m": ("damping", 1.0), "n.s/m": ("damping", 1.0),
    "kns/m": ("damping", 1e3),
}
_QUANTITY_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*)?$")


def parse_quantity(text, quantity, default_unit):
    """Parse a number with an optional unit suffix into SI.

    Parameters
    ----------
    text : str
        For example ``"57.09kmh"``, ``"15.86"``, ``"45g"``.
    quantity : str
        What the value is (``"speed"``, ``"acceleration"``, ``"mass"``, ...);
        a suffix of another quantity is an error.
    default_unit : str
        The unit assumed when `text` has no suffix.

    Returns
    -------
    float
        The value in SI units.

    Examples
    --------
    >>> round(parse_quantity("57.09kmh", "speed", "m/s"), 4)
    15.8583
    >>> parse_quantity("15.86", "speed", "m/s")
    15.86
    """
    match = _QUANTITY_RE.match(str(text))
    if not match:
        raise ModelError(f"cannot read {text!r} as a {quantity}: expected a number "
                         f"with an optional unit, e.g. '12.5{default_unit}'")
    unit = (match.group(2) or default_unit).strip().lower().replace(" ", "")
    if unit not in _SUFFIXES or _SUFFIXES[unit][0] != quantity:
        known = sorted(u for u, (q, _) in _SUFFIXES.items() if q == quantity)
        raise ModelError(f"unknown unit {match.group(2)!r} for a {quantity} in {text!r}; "
                         f"expected one of {', '.join(known)}")
    value = float(match.group(1)) * _SUFFIXES[unit][1]
    if not np.isfinite(value):
        raise ModelError(f"{quantity} {text!r} is not finite")
    return value
