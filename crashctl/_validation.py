"""Checks shared by every public entry point: clear errors, early."""

import numbers

import numpy as np

from .errors import CrashDataError, ModelError


def positive_scalar(name, value):
    """Return `value` as a float, or raise naming `name` if it is not a finite positive number."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {value!r} of type {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ModelError(f"{name} must be a finite positive number, got {value!r}")
    return value


def positive_array(name, value):
    """Return `value` as a float array, or raise if any element is not finite and positive."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of real numbers, got {value!r}") from None
    bad = ~(np.isfinite(arr) & (arr > 0))
    if bad.any():
        first = arr[bad].flat[0]
        raise ModelError(f"{name} must be finite and positive everywhere; "
                         f"{int(bad.sum())} value(s) are not, e.g. {first!r}")
    return arr


def sample_array(name, value, length=None):
    """Return a finite 1-D float array, or raise naming `name`."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a 1-D array of real numbers") from None
    if arr.ndim != 1:
        raise CrashDataError(f"{name} must be 1-D, got an array of shape {arr.shape}")
    if length is not None and arr.size != length:
        raise CrashDataError(f"{name} has {arr.size} samples, expected {length} (one per time point)")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise CrashDataError(f"{name} contains {int(bad.sum())} non-finite value(s) "
                         f"(first at index {int(np.argmax(bad))})")
    return arr


def time_array(value, name="time", min_samples=2):
    """Return a strictly increasing finite 1-D time array, or raise."""
    arr = sample_array(name, value)
    if arr.size < min_samples:
        raise CrashDataError(f"{name} needs at least {min_samples} samples, got {arr.size}")
    steps = np.diff(arr)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0))
        raise CrashDataError(f"{name} must be strictly increasing; sample {i + 1} "
                         f"({float(arr[i + 1])!r} s) does not follow sample {i} ({float(arr[i])!r} s)")
    return arr
