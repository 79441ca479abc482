"""Crash pulses from CSV, TSV and other delimited text tables: `read_csv`.

A header line naming the columns (unless the first line is all numbers),
then one sample per line; lines starting with ``#`` are comments.
"""

import re
from array import array
from pathlib import Path

import numpy as np

from ..errors import CrashDataError
from ..pulse import ChannelInfo, Pulse
from .common import (_ACCEL_UNITS, _TIME_UNITS, _accel_factor, _check_samples, _check_time,
                     _is_number, _lines, _number, _read_text, _split, _time_factor, _unit_key,
                     _user_quantity)

__all__ = ["read_csv"]


def _sniff_delimiter(line):
    for delimiter in ("\t", ";", ","):
        if delimiter in line:
            return delimiter
    return None


def _column(spec, header, path, what):
    """Index of column `spec` (name or 0-based index) in `header` (None: no header)."""
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        width = None if header is None else len(header)
        if spec < 0 or (width is not None and spec >= width):
            raise CrashDataError(f"{what} column index {spec} is out of range"
                                 + ("" if width is None else f" (the header has {width} columns)"),
                                 path, None if header is None else 1)
        return int(spec)
    if not isinstance(spec, str):
        raise TypeError(f"{what} must be a column name or index, got {spec!r}")
    if header is None:
        raise CrashDataError(f"has no header line, so the {what} column {spec!r} cannot be "
                             f"found by name; give its index instead", path, 1)
    names = [h.strip().strip('"').strip("'") for h in header]
    lowered = [n.lower() for n in names]
    want = spec.strip().lower()
    if want in lowered:
        return lowered.index(want)
    # also accept a header that adds a unit: 'time [s]', 'acceleration (g)'
    for i, n in enumerate(lowered):
        if re.fullmatch(rf"{re.escape(want)}\s*[\[(].*[\])]", n):
            return i
    raise CrashDataError(f"no {what} column {spec!r}; the header has {names}", path, 1)


def _check_header_unit(name, factor, units, option, given, path, lineno):
    """Refuse a column whose header states a unit other than the one it is read in.

    A header such as ``acceleration [m/s^2]`` or ``time (ms)`` says what the
    numbers are; read in another unit they would be off by 9.81 or 1000.
    """
    match = re.search(r"[\[(]\s*([^\])]+?)\s*[\])]\s*$", name.strip().strip('"').strip("'"))
    if match is None:
        return
    stated = units.get(_unit_key(match.group(1)))
    if stated is not None and not np.isclose(stated, factor):
        raise CrashDataError(f"the column {name.strip()!r} states its unit as "
                             f"{match.group(1)!r}, but it is read in {given!r}; give "
                             f"{option}={match.group(1)!r}", path, lineno)


def read_csv(path, *, time="time", acceleration="acceleration", unit="g", time_unit="s",
             v0=None, mass=None, delimiter=None):
    """Read a crash pulse from a delimited text table (CSV, TSV, ...).

    Parameters
    ----------
    path : str or path-like
        The file. Lines starting with ``#`` and blank lines are skipped; the
        first other line is the header (unless it is all numbers, then the
        file has no header and columns must be given by index).
    time, acceleration : str or int
        Column names (case-insensitive; ``'time'`` also finds
        ``'time [s]'``) or 0-based indices.
    unit : str, default 'g'
        Acceleration unit: g (``"G'S"``, ``'G'``) or m/s² (``'m/s2'``,
        ``'m/s^2'``, ``'m/s**2'``).
    time_unit : str, default 's'
        ``'s'`` or ``'ms'``.
    v0 : float, optional
        Impact speed [m/s].
    mass : float, optional
        Test mass [kg].
    delimiter : str, optional
        Column separator; default: tab, ';' or ',' as found in the header,
        else any whitespace.

    Returns
    -------
    Pulse

    Raises
    ------
    CrashDataError
        For a missing file, one that is not a regular file or is larger than
        `crashctl.io.common.MAX_FILE_BYTES`, an unknown unit or column, a
        short row, a value that is not a plain decimal number, not finite or
        beyond the limits of `crashctl.io.common` (an acceleration above
        ``MAX_ACCELERATION``, a time above ``MAX_TIME``), or a time that is
        not strictly increasing and uniform (with the line number).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> f = pathlib.Path(tmp.name) / "pulse.csv"
    >>> _ = f.write_text("time [s],accel [g]\\n0.000,0.0\\n0.001,-2.0\\n0.002,-4.0\\n")
    >>> p = read_csv(f, acceleration="accel", v0=10.0)
    >>> p.acceleration_g.tolist(), p.dt
    ([0.0, -2.0, -4.0], 0.001)
    >>> tmp.cleanup()
    """
    factor = _accel_factor(unit, given=" (unit=)")
    t_factor = _time_factor(time_unit, given=" (time_unit=)")
    text = _read_text(path)
    header = None
    times, values, lines = array("d"), array("d"), array("q")
    t_col = a_col = None
    for lineno, line in _lines(text, path):
        if line.startswith("#"):
            continue
        if delimiter is None and t_col is None:
            delimiter = _sniff_delimiter(line)
        cells = _split(line, delimiter)
        if t_col is None:
            if all(_is_number(c) for c in cells if c):
                header = None
                t_col = _column(time, None, path, "time")
                a_col = _column(acceleration, None, path, "acceleration")
            else:
                header = cells
                t_col = _column(time, header, path, "time")
                a_col = _column(acceleration, header, path, "acceleration")
                _check_header_unit(header[t_col], t_factor, _TIME_UNITS, "time_unit",
                                   time_unit, path, lineno)
                _check_header_unit(header[a_col], factor, _ACCEL_UNITS, "unit", unit, path,
                                   lineno)
                continue
        need = max(t_col, a_col) + 1
        if len(cells) < need:
            raise CrashDataError(f"row has {len(cells)} column(s), the time and acceleration "
                                 f"columns need {need}: {line[:60]!r} (truncated file?)",
                                 path, lineno)
        times.append(_number(cells[t_col], path, lineno, "time"))
        values.append(_number(cells[a_col], path, lineno, "acceleration"))
        lines.append(lineno)
    if not times:
        raise CrashDataError("holds no data rows (empty or truncated file)", path)
    t = np.asarray(times) * t_factor
    raw = np.asarray(values)
    lines = np.asarray(lines)
    _check_samples(t, raw, factor, lines, path, unit)
    dt = _check_time(t, lines, path)
    col_name = (header[a_col].strip() if header is not None else f"column {a_col}")
    info = ChannelInfo(code=col_name, unit=str(unit), sample_interval=dt,
                       history=(f"read from {Path(path).name}",))
    v0 = None if v0 is None else _user_quantity("v0", v0, "speed", "m/s")
    mass = None if mass is None else _user_quantity("mass", mass, "mass", "kg")
    return Pulse(t, raw * factor, v0=v0, mass=mass, channel=info, source=str(path))
