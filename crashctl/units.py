"""Unit constants and conversions used throughout crashctl.

Everything inside crashctl is SI (kg, m, s, N/m, N·s/m, m/s, m/s²). These
helpers convert the units crash engineers quote: km/h (and mph) for impact
speed, t (and lb) for mass and the standard acceleration of gravity ``g0``
for decelerations; `parse_quantity` reads a value typed with its unit.
"""

import re

import numpy as np

from .errors import ModelError

__all__ = ["G0", "kmh", "to_kmh", "g_to_ms2", "ms2_to_g", "parse_quantity", "accepted_units"]

#: Standard acceleration of gravity [m/s²] (ISO 80000-3).
G0 = 9.80665

_KMH = 1.0 / 3.6
#: international mile per hour [m/s] and avoirdupois pound [kg], both exact by definition
_MPH = 0.44704
_LB = 0.45359237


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
    "m/s": ("speed", 1.0), "mps": ("speed", 1.0), "mph": ("speed", _MPH),
    "g": ("acceleration", G0), "m/s2": ("acceleration", 1.0), "m/s^2": ("acceleration", 1.0),
    "kg": ("mass", 1.0), "t": ("mass", 1000.0), "lb": ("mass", _LB), "lbs": ("mass", _LB),
    "m": ("length", 1.0), "mm": ("length", 1e-3), "cm": ("length", 1e-2),
    "s": ("time", 1.0), "ms": ("time", 1e-3),
    "n/m": ("stiffness", 1.0), "kn/m": ("stiffness", 1e3),
    "ns/m": ("damping", 1.0), "n*s/m": ("damping", 1.0), "n.s/m": ("damping", 1.0),
    "kns/m": ("damping", 1e3),
}
#: the units a message names for each quantity, and values spelled with them
_ACCEPTED = {
    "speed": (("km/h", "m/s", "mph"), ("56.5kmh", "15.7m/s", "35mph")),
    "mass": (("kg", "t", "lb"), ("1719kg", "1.719t", "3790lb")),
    "time": (("s", "ms"), ("0.15s", "150ms")),
    "length": (("m", "cm", "mm"), ("0.75m", "75cm", "750mm")),
    "acceleration": (("g", "m/s2"), ("45g", "441m/s2")),
    "stiffness": (("N/m", "kN/m"), ("400000N/m", "400kN/m")),
    "damping": (("Ns/m", "kNs/m"), ("20000Ns/m", "20kNs/m")),
}
_QUANTITY_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*)?$")


def _or(items):
    items = list(items)
    return items[0] if len(items) == 1 else f"{', '.join(items[:-1])} or {items[-1]}"


def accepted_units(quantity):
    """The units of a quantity, as a phrase for messages: ``'km/h, m/s or mph'``.

    Parameters
    ----------
    quantity : str
        ``"speed"``, ``"mass"``, ``"time"``, ...

    Examples
    --------
    >>> accepted_units("mass")
    'kg, t or lb'
    """
    if quantity in _ACCEPTED:
        return _or(_ACCEPTED[quantity][0])
    return _or(sorted(u for u, (q, _) in _SUFFIXES.items() if q == quantity))


def _examples(quantity, default_unit):
    if quantity in _ACCEPTED:
        return _or(_ACCEPTED[quantity][1])
    return f"12.5{default_unit or ''}"


def parse_quantity(text, quantity, default_unit=None):
    """Parse a number with a unit suffix into SI.

    Parameters
    ----------
    text : str
        For example ``"57.09kmh"``, ``"35 mph"``, ``"3790lb"``, ``"45g"``.
    quantity : str
        What the value is (``"speed"``, ``"acceleration"``, ``"mass"``,
        ``"time"``, ...); a suffix of another quantity is an error.
    default_unit : str, optional
        The unit assumed when `text` has no suffix. Without one a bare
        number is an error that names the units accepted: ``"56.5"`` is no
        speed until it says km/h, m/s or mph.

    Returns
    -------
    float
        The value in SI units.

    Raises
    ------
    ModelError
        For text that is not a number with a unit of `quantity`, and for a
        bare number when there is no `default_unit`.

    Examples
    --------
    >>> round(parse_quantity("57.09kmh", "speed"), 4)
    15.8583
    >>> round(parse_quantity("35mph", "speed"), 4), round(parse_quantity("3790lb", "mass"), 1)
    (15.6464, 1719.1)
    >>> parse_quantity("15.86", "speed", "m/s")
    15.86
    >>> parse_quantity("56.5", "speed")
    Traceback (most recent call last):
    ...
    crashctl.errors.ModelError: '56.5' has no unit: a speed takes km/h, m/s or mph, e.g. 56.5kmh, 15.7m/s or 35mph
    """
    match = _QUANTITY_RE.match(str(text))
    if not match:
        raise ModelError(f"cannot read {text!r} as a {quantity}: expected a number "
                         f"with a unit, e.g. {_examples(quantity, default_unit)}")
    if match.group(2) is None and default_unit is None:
        raise ModelError(f"{text!r} has no unit: a {quantity} takes {accepted_units(quantity)}, "
                         f"e.g. {_examples(quantity, default_unit)}")
    unit = (match.group(2) or default_unit).strip().lower().replace(" ", "")
    if unit not in _SUFFIXES or _SUFFIXES[unit][0] != quantity:
        raise ModelError(f"unknown unit {match.group(2)!r} for a {quantity} in {text!r}; "
                         f"expected {accepted_units(quantity)}")
    value = float(match.group(1)) * _SUFFIXES[unit][1]
    if not np.isfinite(value):
        raise ModelError(f"{quantity} {text!r} is not finite")
    return value
