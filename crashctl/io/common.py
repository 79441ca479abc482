"""What the format readers share: channel units, text files, numbers and time bases.

Every function here raises `crashctl.errors.CrashDataError` naming the file
and, where there is one, the line, so that each reader reports malformed
input the same way.
"""

import math
from pathlib import Path

import numpy as np

from .._validation import positive_scalar
from ..errors import CrashDataError
from ..pulse import UNIFORM_TOLERANCE, uniform_grid_deviation
from ..units import G0, parse_quantity


class _MissingFileError(CrashDataError, FileNotFoundError):
    """A data file that does not exist (also a FileNotFoundError)."""


# ---------------------------------------------------------------------------
# units

def _unit_key(unit):
    return (str(unit).strip().lower().replace(" ", "").replace("²", "2")
            .replace("\u2212", "-").replace("·", "*"))


_ACCEL_UNITS = {}
for _spelling in ("g", "gs", "g's", "g'", "gn", "g0", "gravity"):
    _ACCEL_UNITS[_spelling] = G0
for _spelling in ("m/s2", "m/s^2", "m/s**2", "m/sec2", "m/sec^2", "m/sec**2", "m/s/s",
                  "ms-2", "ms^-2", "ms**-2", "m*s-2", "m*s^-2", "m*s**-2", "mps2", "m/(s*s)",
                  "m/(s^2)", "m/(s2)", "meter/second2", "meters/second^2"):
    _ACCEL_UNITS[_spelling] = 1.0
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "secs": 1.0, "second": 1.0, "seconds": 1.0,
               "ms": 1e-3, "msec": 1e-3, "millisecond": 1e-3, "milliseconds": 1e-3,
               "us": 1e-6, "µs": 1e-6, "μs": 1e-6, "usec": 1e-6, "microsecond": 1e-6,
               "microseconds": 1e-6}


def _accel_factor(unit, path=None, line=None, given=""):
    """Factor to m/s² of an acceleration unit, or CrashDataError."""
    factor = _ACCEL_UNITS.get(_unit_key(unit))
    if factor is None:
        raise CrashDataError(f"unknown acceleration unit {unit!r}{given}; expected g (G'S, G) "
                             f"or m/s² (m/s2, m/s^2, m/s**2)", path, line)
    return factor


def _time_factor(unit, path=None, line=None, what="time unit", given=""):
    factor = _TIME_UNITS.get(_unit_key(unit))
    if factor is None:
        raise CrashDataError(f"unknown {what} {unit!r}{given}; expected s or ms", path, line)
    return factor


# ---------------------------------------------------------------------------
# text sources: files on disk and members of zip archives

def _decode(data, name):
    if b"\x00" in data[:4096]:
        raise CrashDataError("binary content (NUL bytes): not a text data file", name)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # older ISO-MME and NHTSA files are Latin-1 / Windows-1252; latin-1 maps every byte
        return data.decode("latin-1")


def _read_bytes(path):
    path = Path(path)
    if not path.exists():
        raise _MissingFileError("no such file or folder", path)
    if path.is_dir():
        raise CrashDataError("is a folder, expected a file", path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise CrashDataError(f"cannot be read ({exc.strerror or exc})", path) from None


def _read_text(path):
    return _decode(_read_bytes(path), str(path))


def _listdir(folder):
    """The entries of a folder, sorted; CrashDataError if it cannot be listed."""
    try:
        return sorted(Path(folder).iterdir())
    except OSError as exc:
        raise CrashDataError(f"cannot list the folder ({exc.strerror or exc})", folder) from None


def _number(text, path, line, what="value"):
    """Parse a finite float, or raise naming the file and line."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CrashDataError(f"{what} {text!r} is not a number", path, line) from None
    if not math.isfinite(value):
        raise CrashDataError(f"{what} is {text!r} (not finite); NaN or infinite samples "
                             f"must be removed or interpolated", path, line)
    return value


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_time(time, lines, path):
    """Strictly increasing, uniformly sampled time, or an error at the offending line."""
    if time.size < 2:
        raise CrashDataError(f"holds {time.size} sample(s); a pulse needs at least 2", path)
    steps = np.diff(time)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise CrashDataError(f"time does not increase: t = {time[i]:.9g} s follows "
                             f"t = {time[i - 1]:.9g} s", path, int(lines[i]))
    dt, i, dev = uniform_grid_deviation(time)
    if dev > UNIFORM_TOLERANCE:
        # report the first sample off the grid, not the worst, as that is where it starts
        grid = time[0] + dt * np.arange(time.size)
        first = int(np.argmax(np.abs(time - grid) / dt > UNIFORM_TOLERANCE))
        raise CrashDataError(f"time is not uniformly sampled: t = {time[first]:.9g} s is "
                             f"{abs(time[first] - grid[first]) / dt:.3g} steps off the grid of "
                             f"step {dt:.6g} s (a dropped, repeated or shifted sample?)",
                             path, int(lines[first]))
    return dt


def _split(line, delimiter):
    if delimiter is None:
        return line.split()
    return [cell.strip() for cell in line.split(delimiter)]


def _user_quantity(name, value, quantity, unit):
    """A speed or mass given by the caller: a number in SI units or text with a unit."""
    if isinstance(value, str):
        return parse_quantity(value, quantity, unit)
    return positive_scalar(name, value)
