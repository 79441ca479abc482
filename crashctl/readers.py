"""Readers (and an ISO-MME writer) for crash-test data: NHTSA EV5, ISO-MME, CSV.

Every reader returns a `crashctl.pulse.Pulse`: acceleration in m/s² on a
uniformly sampled time base [s], impact speed [m/s] and test mass [kg] where
the source gives them (arguments override the file), and a
`crashctl.pulse.ChannelInfo` saying which channel it is and in which unit it
was stored. Malformed input of any kind raises `CrashDataError` (a
`ValueError`) naming the file and, where there is one, the line.

Formats
-------
NHTSA EV5 ASCII (`read_nhtsa`)
    ``vNNNNN.EV5`` is a pipe-delimited test specification with sections
    ``----- TEST -----``, ``----- VEHICLE -----``, ...,
    ``----- INSTRUMENTATION -----``; each channel ``vNNNNN.CCC`` (or the TSV
    download ``vNNNNNtsv.CCC``) holds two columns, time [s] and value.
ISO-MME 1.6, ISO/TS 13499 (`read_mme`, `write_mme`)
    ``<test>.mme`` at the root, ``Channel/<test>.chn`` and one file per
    channel ``Channel/<test>.001 ...``, as a folder or a .zip. Header lines
    are ``Name<spaces>:value`` (``NOVALUE`` when missing), then one value per
    line.
CSV and other delimited tables (`read_csv`)
    A header line naming the columns, then one sample per line.
"""

import dataclasses
import math
import os
import re
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np

from .errors import CrashDataError
from ._validation import positive_scalar
from .pulse import UNIFORM_TOLERANCE, ChannelInfo, Pulse, uniform_grid_deviation
from .units import G0, kmh, parse_quantity

__all__ = ["CrashDataError", "read_nhtsa", "read_mme", "write_mme", "read_csv", "read_test",
           "prepare_test", "BUILTIN"]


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


def _parse_xy(text, path, *, delimiter=None):
    """Two numeric columns, an optional header line; returns time, value, line numbers."""
    rows, lines = [], []
    header_allowed = True
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        cells = _split(line, delimiter)
        if header_allowed and not all(_is_number(c) for c in cells if c):
            header_allowed = False
            continue          # the column names of a TSV download
        header_allowed = False
        if len(cells) != 2:
            raise CrashDataError(f"expected 2 columns (time, value) separated by tabs or "
                                 f"spaces, got {len(cells)}: {line[:60]!r}"
                                 + (" (truncated file?)" if len(cells) == 1 else ""),
                                 path, lineno)
        rows.append((_number(cells[0], path, lineno, "time"),
                     _number(cells[1], path, lineno, "value")))
        lines.append(lineno)
    if not rows:
        raise CrashDataError("holds no data (empty or truncated file)", path)
    data = np.array(rows, dtype=float)
    return data[:, 0], data[:, 1], np.array(lines)


# ---------------------------------------------------------------------------
# NHTSA EV5

_EV5_SECTION = re.compile(r"^-{3,}\s*([A-Z0-9 ]+?)\s*-{3,}", re.IGNORECASE)
# vehicle structure accelerometers used for the crash pulse, by description
_EV5_PULSE_WORDS = re.compile(r"REAR SEAT|CROSS ?MEMBER|\bC\.?G\.?\b|CENT(ER|RE) OF GRAVITY")


class _Ev5Channel:
    """One INSTRUMENTATION row of an EV5 spec (fields are 1-based in the docs)."""

    def __init__(self, fields, path, line):
        self.line = line
        self.path = path
        if len(fields) < 20:
            raise CrashDataError(f"INSTRUMENTATION row has {len(fields)} fields, expected 20 "
                                 f"(vehicle|curve|sensor|location|attachment|axis|x unit|"
                                 f"y unit|...|description)", path, line)
        f = [x.strip() for x in fields]
        self.vehicle = self._int(f[0], "vehicle number")
        self.curve = self._int(f[1], "curve number")
        self.sensor, self.location, self.attachment, self.axis = f[2], f[3], f[4], f[5]
        self.x_unit, self.y_unit = f[6], f[7]
        self.initial_velocity = self._float(f[13], "initial velocity (field 14)")
        self.first_point = self._int(f[14], "first point (field 15)")
        self.last_point = self._int(f[15], "last point (field 16)")
        self.time_step_us = self._float(f[16], "time step (field 17)")
        self.status = f[18]
        self.description = "|".join(f[19:]).strip()

    def _int(self, text, what):
        try:
            return int(text)
        except ValueError:
            raise CrashDataError(f"{what} {text!r} is not an integer",
                                 self.path, self.line) from None

    def _float(self, text, what):
        if text == "":
            return None
        return _number(text, self.path, self.line, what)

    @property
    def code(self):
        return f"{self.curve:03d}"

    @property
    def label(self):
        return f"{self.code} ({self.description})"

    @property
    def is_pulse_candidate(self):
        occupant = self.location.isdigit() and int(self.location) != 0
        return (self.vehicle != 0 and self.sensor.upper() == "AC"
                and self.axis.upper().startswith("X") and not occupant
                and bool(_EV5_PULSE_WORDS.search(self.description.upper())))


class _Ev5Spec:
    """The parts of an EV5 specification file the reader needs."""

    def __init__(self, path):
        self.path = Path(path)
        text = _read_text(path)
        sections, current = {}, None
        self.test_number = ""
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line:
                continue
            if line.startswith("#"):
                match = re.search(r"Test\s+Number\s*:\s*(\S+)", line, re.IGNORECASE)
                if match:
                    self.test_number = match.group(1)
                continue
            match = _EV5_SECTION.match(line)
            if match:
                current = match.group(1).strip().upper()
                sections.setdefault(current, [])
                # a missing final newline can glue the END marker to the last row
                continue
            if current is None:
                raise CrashDataError(f"data before the first '----- SECTION -----' line: "
                                     f"{line[:60]!r}; not an EV5 specification", path, lineno)
            sections[current].append((lineno, line.split("|")))
        for name in ("TEST", "VEHICLE", "INSTRUMENTATION"):
            if name not in sections:
                raise CrashDataError(f"no '----- {name} -----' section: not an EV5 "
                                     f"specification (or a truncated one)", path)
            if not sections[name]:
                raise CrashDataError(f"the {name} section is empty (truncated file?)", path)
        if not self.test_number:
            match = re.match(r"v?0*(\d+)", self.path.stem, re.IGNORECASE)
            self.test_number = match.group(1) if match else self.path.stem
        lineno, fields = sections["TEST"][0]
        self.title = fields[1].strip() if len(fields) > 1 else ""
        if len(fields) < 15:
            raise CrashDataError(f"TEST row has {len(fields)} fields, expected at least 15 "
                                 f"(field 15 is the closing speed in km/h)", path, lineno)
        text = fields[14].strip()
        self.closing_speed_kmh = (_number(text, path, lineno, "closing speed (field 15)")
                                  if text else None)
        self.test_line = lineno
        self.vehicle_mass = {}
        for lineno, fields in sections["VEHICLE"]:
            if len(fields) < 11:
                raise CrashDataError(f"VEHICLE row has {len(fields)} fields, expected at least "
                                     f"11 (field 11 is the test weight in kg)", path, lineno)
            try:
                vehicle = int(fields[0])
            except ValueError:
                raise CrashDataError(f"vehicle number {fields[0]!r} is not an integer",
                                     path, lineno) from None
            text = fields[10].strip()
            mass = _number(text, path, lineno, "test weight (field 11)") if text else None
            self.vehicle_mass[vehicle] = (mass, lineno)
        self.channels = {}
        for lineno, fields in sections["INSTRUMENTATION"]:
            channel = _Ev5Channel(fields, path, lineno)
            self.channels.setdefault(channel.curve, channel)


def _nhtsa_files(folder, stem):
    """Channel files beside a spec: curve number -> path (plain form preferred over TSV)."""
    pattern = re.compile(rf"^{re.escape(stem)}(tsv)?\.(\d{{3,4}})$", re.IGNORECASE)
    found = {}
    for entry in _listdir(folder):
        match = pattern.match(entry.name)
        if match and entry.is_file():
            curve = int(match.group(2))
            if curve not in found or not match.group(1):
                found[curve] = entry
    return found


def _channel_curve(path):
    match = re.search(r"\.(\d{1,4})$", Path(path).name)
    return int(match.group(1)) if match else None


def _select_nhtsa(spec, on_disk, channel):
    """Curve numbers selected by `channel` (sorted), all of them on disk."""
    def describe():
        listed = [spec.channels[c].label if c in spec.channels else f"{c:03d}"
                  for c in sorted(on_disk)]
        return ", ".join(listed) or "none"

    def by_curve(curve):
        if curve not in spec.channels:
            raise CrashDataError(f"channel {curve} is not in the INSTRUMENTATION section; "
                                 f"channels on disk: {describe()}", spec.path)
        if curve not in on_disk:
            raise CrashDataError(f"channel {spec.channels[curve].label} is listed in the spec "
                                 f"but its file {spec.path.stem}.{curve:03d} is not in "
                                 f"{spec.path.parent}; channels on disk: {describe()}", spec.path)
        return [curve]

    def one(sel):
        if isinstance(sel, (int, np.integer)) and not isinstance(sel, bool):
            return by_curve(int(sel))
        if isinstance(sel, str):
            text = sel.strip()
            if text.isdigit():
                return by_curve(int(text))
            hits = [c for c, ch in spec.channels.items() if text.upper() in ch.description.upper()]
            found = [c for c in hits if c in on_disk]
            if not found:
                extra = (f" ({len(hits)} in the spec, none of them on disk)" if hits else "")
                raise CrashDataError(f"no channel description contains {sel!r}{extra}; "
                                     f"channels on disk: {describe()}", spec.path)
            return found
        raise TypeError(f"channel must be a curve number, a description substring or a "
                        f"list of them, got {sel!r}")

    if channel is None:
        candidates = [c for c, ch in spec.channels.items()
                      if ch.is_pulse_candidate and c in on_disk]
        if not candidates:
            raise CrashDataError("no rear-seat, crossmember or CG X accelerometer of a vehicle "
                                 f"is on disk; choose channel= from: {describe()}", spec.path)
        vehicle = min(spec.channels[c].vehicle for c in candidates)
        candidates = [c for c in candidates if spec.channels[c].vehicle == vehicle]
        primary = [c for c in candidates if spec.channels[c].status.upper() == "P"]
        return sorted(primary or candidates)
    if isinstance(channel, (list, tuple)):
        if not channel:
            raise ValueError("channel is an empty list")
        selected = set()
        for sel in channel:
            selected.update(one(sel))
        return sorted(selected)
    return sorted(set(one(channel)))


def _nhtsa_channel(spec, curve, path, v0, mass):
    """Read one channel file described by the spec into a Pulse."""
    ch = spec.channels[curve]
    factor = _ACCEL_UNITS.get(_unit_key(ch.y_unit))
    if factor is None:
        raise CrashDataError(f"channel {ch.label} is in {ch.y_unit!r}, not an acceleration "
                             f"(expected G'S or m/s²)", spec.path, ch.line)
    t_factor = _time_factor(ch.x_unit, spec.path, ch.line, "x unit (field 7)")
    time, value, lines = _parse_xy(_read_text(path), path)
    time = time * t_factor
    expected = ch.last_point - ch.first_point + 1
    if time.size != expected:
        hint = " (truncated file?)" if time.size < expected else ""
        raise CrashDataError(f"holds {time.size} samples but the spec ({spec.path.name}, "
                             f"line {ch.line}) declares {expected} (points {ch.first_point} to "
                             f"{ch.last_point}){hint}", path, int(lines[-1]))
    dt = _check_time(time, lines, path)
    if ch.time_step_us:
        step = ch.time_step_us * 1e-6
        if abs(dt - step) > 1e-3 * step:
            raise CrashDataError(f"time step {dt:.6g} s differs from the spec's "
                                 f"{ch.time_step_us:g} µs (line {ch.line})", path)
        if abs(time[0] - ch.first_point * step) > 0.5 * step:
            raise CrashDataError(f"first time {time[0]:.6g} s differs from the spec's first "
                                 f"point {ch.first_point} x {ch.time_step_us:g} µs "
                                 f"(line {ch.line})", path, int(lines[0]))
    if v0 is None:
        for speed in (ch.initial_velocity, spec.closing_speed_kmh):
            if speed is not None and speed > 0:
                v0 = kmh(speed)
                break
    if mass is None:
        vehicle_mass = spec.vehicle_mass.get(ch.vehicle, (None, None))[0]
        if vehicle_mass is not None and vehicle_mass > 0:
            mass = vehicle_mass
    info = ChannelInfo(code=ch.code, name=ch.description, unit=ch.y_unit,
                       location=ch.attachment, axis=ch.axis, sample_interval=dt,
                       test=spec.test_number, status=ch.status,
                       history=(f"read from {Path(path).name} ({spec.title})",))
    return Pulse(time, value * factor, v0=v0, mass=mass, channel=info, source=str(path))


def _mean_pulse(pulses):
    """Sample-by-sample mean of pulses on one time base."""
    first = pulses[0]
    for p in pulses[1:]:
        if p.time.size != first.time.size or not np.allclose(p.time, first.time, rtol=0,
                                                             atol=1e-6 * first.dt):
            raise CrashDataError(f"cannot average channels {first.channel.code} and "
                                 f"{p.channel.code}: their time bases differ "
                                 f"({first.time.size} samples from {first.time[0]:g} s vs "
                                 f"{p.time.size} from {p.time[0]:g} s)", p.source)
    acc = np.mean([p.acceleration for p in pulses], axis=0)
    codes = [p.channel.code for p in pulses]
    units = {p.channel.unit for p in pulses}
    info = first.channel.replace(
        code="+".join(codes),
        name="mean of " + "; ".join(p.channel.label for p in pulses),
        unit=units.pop() if len(units) == 1 else "mixed",
        location="+".join(dict.fromkeys(p.channel.location for p in pulses)),
        status="+".join(dict.fromkeys(p.channel.status for p in pulses)),
        history=first.channel.history + (f"mean of {len(pulses)} channels: {', '.join(codes)}",))
    return Pulse(first.time, acc, v0=first.v0, mass=first.mass, channel=info,
                 source=os.pathsep.join(p.source for p in pulses))


def read_nhtsa(path, channel=None, *, average=False, v0=None, mass=None, unit=None):
    """Read a channel of an NHTSA crash test (EV5 ASCII download).

    Parameters
    ----------
    path : str or path-like
        The test folder, its ``vNNNNN.EV5`` specification, or one channel
        file ``vNNNNN.CCC`` / ``vNNNNNtsv.CCC``. A channel file with the spec
        beside it is read with the spec's metadata; without one it is read
        as a bare two-column file (see `unit`).
    channel : int, str or list, optional
        Curve number (``93`` or ``'093'``), a case-insensitive substring of
        the channel description (``'crossmember x'``), or a list of them.
        Default: the primary (status P) rear-seat / crossmember / CG X
        accelerometers of the first vehicle whose files are on disk (the
        redundant R ones if no primary is there).
    average : bool, default False
        With several selected channels, return their sample-by-sample mean
        (they must share a time base); otherwise the lowest curve number.
    v0 : float, optional
        Impact speed [m/s]; default the channel's initial velocity in the
        spec, else the TEST closing speed (both given there in km/h).
    mass : float, optional
        Test mass [kg]; default the VEHICLE test weight of the spec.
    unit : str, optional
        Acceleration unit of a bare channel file without spec, default
        ``'g'`` (``"G'S"``, ``'m/s**2'``, ... are accepted). With a spec the
        unit is the spec's; a different `unit` is an error.

    Returns
    -------
    Pulse
        Acceleration [m/s²] as recorded (SAE J211 axes, unfiltered apart
        from the acquisition prefilter), with v0, mass and channel metadata.

    Raises
    ------
    CrashDataError
        For a missing file, a malformed spec or channel file (with file and
        line), a channel that is not there or is not an acceleration, or a
        time base that is not strictly increasing and uniform.

    Examples
    --------
    >>> from crashctl import datasets
    >>> pulse = read_nhtsa(datasets.path(), 93)
    >>> pulse.channel.name, pulse.sampling_rate, round(pulse.v0 * 3.6, 2), pulse.mass
    ('LEFT REAR SEAT CROSSMEMBER X', 10000.0, 57.09, 1719.0)
    >>> read_nhtsa(datasets.path(), average=True).channel.code
    '093+094'
    """
    path = Path(path)
    if not path.exists():
        raise _MissingFileError("no such file or folder", path)
    spec_path, channel_file = None, None
    if path.is_dir():
        specs = [p for p in _listdir(path) if p.suffix.lower() == ".ev5" and p.is_file()]
        if len(specs) > 1:
            raise CrashDataError(f"holds {len(specs)} EV5 specifications "
                                 f"({', '.join(p.name for p in specs)}); give one of them", path)
        if specs:
            spec_path = specs[0]
        else:
            curve = _plain_curve(channel, path)
            hits = [p for p in _listdir(path) if p.is_file() and _channel_curve(p) == curve]
            if not hits:
                raise CrashDataError(f"no .EV5 specification and no file for channel "
                                     f"{curve:03d} in the folder", path)
            channel_file = hits[0]
    elif path.suffix.lower() == ".ev5":
        spec_path = path
    else:
        channel_file = path
        curve = _channel_curve(path)
        stem = re.sub(r"tsv$", "", path.name.rsplit(".", 1)[0], flags=re.IGNORECASE)
        beside = [p for p in _listdir(path.parent)
                  if p.is_file() and p.name.lower() == f"{stem}.ev5".lower()]
        if beside and curve is not None:
            if channel is not None and _as_curve(channel) != curve:
                raise CrashDataError(f"is channel {curve:03d}, but channel={channel!r} was "
                                     f"asked for; give the folder or the .EV5 file to choose "
                                     f"other channels", path)
            spec_path, channel = beside[0], curve
    if spec_path is None:
        if (channel is not None and channel_file is path
                and _plain_curve(channel, path) != _channel_curve(path)):
            raise CrashDataError(f"is not channel {channel!r}", path)
        return _bare_channel(channel_file, v0=v0, mass=mass, unit="g" if unit is None else unit)
    spec = _Ev5Spec(spec_path)
    on_disk = _nhtsa_files(spec_path.parent, spec_path.stem)
    curves = _select_nhtsa(spec, on_disk, channel)
    if unit is not None:
        for c in curves:
            spec_factor = _ACCEL_UNITS.get(_unit_key(spec.channels[c].y_unit))
            if _accel_factor(unit, given=" (unit=)") != spec_factor:
                raise CrashDataError(f"unit={unit!r} contradicts the spec, which gives "
                                     f"{spec.channels[c].y_unit!r} for channel "
                                     f"{spec.channels[c].label}", spec.path, spec.channels[c].line)
    v0_si = None if v0 is None else _user_quantity("v0", v0, "speed", "m/s")
    mass_si = None if mass is None else _user_quantity("mass", mass, "mass", "kg")
    if not average:
        curves = curves[:1]
    pulses = [_nhtsa_channel(spec, c, on_disk[c], v0_si, mass_si) for c in curves]
    return pulses[0] if len(pulses) == 1 else _mean_pulse(pulses)


def _as_curve(channel):
    """`channel` as a curve number, or None if it is not one."""
    if isinstance(channel, (int, np.integer)) and not isinstance(channel, bool):
        return int(channel)
    if isinstance(channel, str) and channel.strip().isdigit():
        return int(channel.strip())
    return None


def _plain_curve(channel, path):
    """A single curve number from `channel`, for files read without a spec."""
    if _as_curve(channel) is not None:
        return _as_curve(channel)
    if channel is None:
        raise CrashDataError("no .EV5 specification here, so the channel must be given "
                             "by curve number (channel=93)", path)
    raise CrashDataError(f"no .EV5 specification here, so channel={channel!r} cannot be "
                         f"looked up by description; give a curve number", path)


def _user_quantity(name, value, quantity, unit):
    if isinstance(value, str):
        return parse_quantity(value, quantity, unit)
    return positive_scalar(name, value)


def _bare_channel(path, *, v0, mass, unit):
    """A two-column NHTSA channel file read without its spec."""
    factor = _accel_factor(unit, given=" (unit=)")
    time, value, lines = _parse_xy(_read_text(path), path)
    dt = _check_time(time, lines, path)
    curve = _channel_curve(path)
    info = ChannelInfo(code="" if curve is None else f"{curve:03d}", unit=str(unit),
                       sample_interval=dt, history=(f"read from {Path(path).name} (no spec)",))
    return Pulse(time, value * factor, v0=v0, mass=mass, channel=info, source=str(path))


# ---------------------------------------------------------------------------
# ISO-MME

_NOVALUE = "NOVALUE"
_FILTER_LETTERS = {"A": 1000.0, "B": 600.0, "C": 180.0, "D": 60.0, "0": None}
_LETTER_OF_CLASS = {1000.0: "A", 600.0: "B", 180.0: "C", 60.0: "D"}


def _key(name):
    return " ".join(name.lower().split())


class _MmeHeader:
    """``Name :value`` lines of an ISO-MME file, then (for channels) the values."""

    def __init__(self, text, name, *, data):
        self.name = name
        self.entries = {}
        self.values, self.value_lines = [], []
        in_data = False
        for lineno, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line:
                continue
            if not in_data and ":" in line:
                key, value = line.split(":", 1)
                key = _key(key)
                if not key:
                    raise CrashDataError(f"header line {line[:60]!r} has no name before ':'",
                                         name, lineno)
                value = value.strip()
                self.entries.setdefault(key, (None if value.upper() == _NOVALUE else value, lineno))
                continue
            if not data:
                raise CrashDataError(f"{line[:60]!r} is not a header line ('Name :value')",
                                     name, lineno)
            if not in_data and not _is_number(line):
                raise CrashDataError(f"{line[:60]!r} is neither a header line ('Name :value') "
                                     f"nor a number", name, lineno)
            in_data = True
            self.values.append(_number(line, name, lineno))
            self.value_lines.append(lineno)

    def get(self, key, default=None):
        return self.entries.get(_key(key), (default, None))[0]

    def line(self, key):
        return self.entries.get(_key(key), (None, None))[1]

    def require(self, key):
        if _key(key) not in self.entries:
            raise CrashDataError(f"missing header key {key!r}", self.name)
        value, lineno = self.entries[_key(key)]
        if value is None or value == "":
            raise CrashDataError(f"header key {key!r} has no value (NOVALUE)", self.name, lineno)
        return value

    def number(self, key, *, required=True):
        if not required and self.get(key) is None:
            return None
        return _number(self.require(key), self.name, self.line(key), repr(key))


class _MmeSource:
    """An ISO-MME test as a folder or a zip archive, with case-insensitive lookup."""

    def __init__(self, path):
        path = Path(path)
        self.path = path
        if not path.exists():
            raise _MissingFileError("no such file or folder", path)
        self.zip = None
        if path.is_file() and path.suffix.lower() == ".zip":
            try:
                self.zip = zipfile.ZipFile(path)
                names = [n for n in self.zip.namelist() if not n.endswith("/")]
            except (zipfile.BadZipFile, OSError, RuntimeError) as exc:
                raise CrashDataError(f"is not a readable zip archive ({exc})", path) from None
            self.members = {n.lower(): n for n in names}
            mmes = sorted((n for n in names if n.lower().endswith(".mme")),
                          key=lambda n: (n.count("/"), n))
            if not mmes:
                self.zip.close()
                raise CrashDataError("holds no .mme file: not an ISO-MME test archive", path)
            self.mme = mmes[0]
            self.root = str(PurePosixPath(self.mme).parent)
        else:
            if path.is_file():
                if path.suffix.lower() != ".mme":
                    raise CrashDataError("is not an ISO-MME test: expected a folder holding "
                                         "<test>.mme, the .mme file itself or a .zip", path)
                mme = path
            else:
                mmes = [p for p in _listdir(path) if p.suffix.lower() == ".mme" and p.is_file()]
                if not mmes:
                    mmes = sorted(p for p in path.glob("*/*") if p.suffix.lower() == ".mme"
                                  and p.is_file())
                if not mmes:
                    raise CrashDataError("holds no <test>.mme file: not an ISO-MME test "
                                         "folder", path)
                if len(mmes) > 1:
                    raise CrashDataError(f"holds {len(mmes)} .mme files "
                                         f"({', '.join(p.name for p in mmes)}); give one", path)
                mme = mmes[0]
            self.mme = mme
            self.root = mme.parent
        self.stem = PurePosixPath(str(self.mme).replace("\\", "/")).stem

    def display(self, member):
        if self.zip is not None:
            return f"{self.path}!{member}"
        return str(member)

    def find(self, *parts):
        """The stored name (zip) or path (folder) of root/parts, matched case-insensitively."""
        if self.zip is not None:
            rel = "/".join(p for p in ((self.root if self.root != "." else ""),) + parts if p)
            return self.members.get(rel.lower())
        folder = Path(self.root)
        for i, part in enumerate(parts):
            try:
                names = {p.name.lower(): p for p in folder.iterdir()}
            except OSError:
                return None
            hit = names.get(part.lower())
            if hit is None or (i < len(parts) - 1 and not hit.is_dir()):
                return None
            folder = hit
        return folder if folder.is_file() else None

    def channel_files(self):
        """Channel number -> stored name/path of Channel/<test>.NNN files."""
        pattern = re.compile(rf"^{re.escape(self.stem)}\.(\d{{3}})$", re.IGNORECASE)
        found = {}
        if self.zip is not None:
            prefix = ((self.root + "/") if self.root not in ("", ".") else "") + "channel/"
            for low, name in self.members.items():
                if low.startswith(prefix.lower()):
                    match = pattern.match(name[len(prefix):])
                    if match:
                        found[int(match.group(1))] = name
        else:
            folder = next((p for p in _listdir(self.root)
                           if p.is_dir() and p.name.lower() == "channel"), None)
            if folder is not None:
                for p in _listdir(folder):
                    match = pattern.match(p.name)
                    if match and p.is_file():
                        found[int(match.group(1))] = p
        return found

    def text(self, member):
        if self.zip is not None:
            try:
                data = self.zip.read(member)
            except (zipfile.BadZipFile, OSError, RuntimeError, KeyError) as exc:
                raise CrashDataError(f"cannot be read from the archive ({exc})",
                                     self.display(member)) from None
            return _decode(data, self.display(member))
        return _read_text(member)

    def close(self):
        if self.zip is not None:
            self.zip.close()


def _mme_channel_list(src):
    """[(number, code, name)] from Channel/<test>.chn, else from the channel files."""
    chn = src.find("Channel", f"{src.stem}.chn")
    files = src.channel_files()
    listing = []
    if chn is not None:
        header = _MmeHeader(src.text(chn), src.display(chn), data=False)
        for key, (value, lineno) in header.entries.items():
            match = re.fullmatch(r"name of channel (\d+)", key)
            if not match:
                continue
            code, _, name = (value or "").partition("/")
            listing.append((int(match.group(1)), code.strip(), name.strip(), lineno))
        listing.sort()
        declared = header.get("Number of channels")
        if declared is not None and _is_number(declared) and int(float(declared)) != len(listing):
            raise CrashDataError(f"'Number of channels' is {declared} but {len(listing)} "
                                 f"'Name of channel' lines follow (truncated file?)",
                                 src.display(chn), header.line("Number of channels"))
        return [(n, c, nm) for n, c, nm, _ in listing], src.display(chn)
    for number, member in sorted(files.items()):
        header = _MmeHeader(src.text(member), src.display(member), data=True)
        listing.append((number, header.get("Channel code") or "",
                        header.get("Name of the channel") or ""))
    return listing, None


def _select_mme(listing, channel, where):
    def describe():
        return ", ".join(f"{n:03d} {c} {nm}".strip() for n, c, nm in listing) or "none"

    if not listing:
        raise CrashDataError("lists no channels", where)
    if channel is None:
        # 16-character codes: test object, position (0 = the vehicle, not an
        # occupant), main location, fine locations, dimension, direction, filter
        acc = [row for row in listing if len(row[1]) >= 15 and row[1][12:14].upper() == "AC"
               and row[1][1:2] == "0"]
        pulse = [row for row in acc if row[1][14:15].upper() == "X"
                 and (row[1][2:6].upper() == "VEHC"
                      or re.search(r"\bcg\b|crossmember|rear seat|c\.g\.", row[2].lower()))]
        if pulse:
            return pulse[0]
        if len(listing) == 1:
            return listing[0]
        raise CrashDataError(f"no vehicle CG X acceleration channel found; choose channel= "
                             f"(code, code prefix, name substring or number) from: {describe()}",
                             where)
    if isinstance(channel, (int, np.integer)) and not isinstance(channel, bool):
        hits = [row for row in listing if row[0] == int(channel)]
    elif isinstance(channel, str):
        text = channel.strip().upper()
        hits = ([row for row in listing if row[1].upper() == text]
                or [row for row in listing if row[1].upper().startswith(text) and text]
                or [row for row in listing if text and text in row[2].upper()])
    else:
        raise TypeError(f"channel must be a channel code, code prefix, name substring or "
                        f"channel number, got {channel!r}")
    if not hits:
        raise CrashDataError(f"no channel matches {channel!r}; channels: {describe()}", where)
    return hits[0]


def _mme_speed(header, test_object):
    """Impact speed [m/s] from a .mme header: 'Impact velocity' (km/h unless a unit is
    given), else 'Velocity test object N' (m/s unless a unit is given)."""
    for key, unit in (("Impact velocity", "km/h"), (f"Velocity test object {test_object}", "m/s")):
        text = header.get(key)
        if text is None:
            continue
        try:
            value = parse_quantity(text, "speed", unit)
        except ValueError as exc:
            raise CrashDataError(f"{key!r}: {exc}", header.name, header.line(key)) from None
        if value > 0:
            return value
    return None


def _mme_mass(header, test_object):
    key = f"Mass test object {test_object}"
    text = header.get(key)
    if text is None:
        return None
    try:
        value = parse_quantity(text, "mass", "kg")
    except ValueError as exc:
        raise CrashDataError(f"{key!r}: {exc}", header.name, header.line(key)) from None
    return value if value > 0 else None


def read_mme(path, channel=None, *, v0=None, mass=None):
    """Read one channel of an ISO-MME 1.6 test (ISO/TS 13499), folder or .zip.

    Parameters
    ----------
    path : str or path-like
        The test folder (holding ``<test>.mme`` and ``Channel/``), the .mme
        file, or a .zip archive of the folder (the .mme at the root or in one
        top folder).
    channel : str or int, optional
        A channel code, exact (``'10VEHC000000ACXD'``) or a prefix
        (``'10VEHC000000ACX'``, any filter class); else a case-insensitive
        substring of the channel name; or the channel number (1 for
        ``<test>.001``). The first match in channel order is read. Default:
        the first vehicle CG (``VEHC``) or crossmember X acceleration, or the
        only channel of the test.
    v0 : float, optional
        Impact speed [m/s]; default the .mme ``Impact velocity``, taken in
        km/h unless the value carries a unit (``'15.9 m/s'``), else
        ``Velocity test object N`` (m/s unless a unit is given).
    mass : float, optional
        Test mass [kg]; default the .mme ``Mass test object N`` (kg unless a
        unit is given). N is the channel's ``Test object number`` (default 1).

    Returns
    -------
    Pulse
        Acceleration [m/s²]; ``channel.filter_class`` from
        ``Channel frequency class``, else from the code's last character
        (A = CFC 1000, B = 600, C = 180, D = 60, 0 = unfiltered).

    Raises
    ------
    CrashDataError
        For a missing or unreadable file, a missing header key, a value that
        is not a number, a wrong sample count, an unknown unit, a channel
        that is not there or is not an acceleration.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from crashctl import datasets
    >>> pulse = datasets.nhtsa_10146()
    >>> tmp = tempfile.TemporaryDirectory()
    >>> folder = pathlib.Path(tmp.name) / "T10146"
    >>> _ = write_mme(pulse, folder, test_number="T10146")
    >>> back = read_mme(folder, "10VEHC")
    >>> back.channel.code, back.channel.filter_class, round(back.v0 * 3.6, 2)
    ('10VEHC000000ACXD', 60.0, 57.09)
    >>> tmp.cleanup()
    """
    src = _MmeSource(path)
    try:
        mme_name = src.display(src.mme)
        mme = _MmeHeader(src.text(src.mme), mme_name, data=False)
        fmt = mme.require("Data format")
        if "MME" not in fmt.upper():
            raise CrashDataError(f"'Data format' is {fmt!r}, not ISO-MME", mme_name,
                                 mme.line("Data format"))
        listing, chn_name = _mme_channel_list(src)
        number, _, _ = _select_mme(listing, channel, chn_name or mme_name)
        member = src.channel_files().get(number)
        if member is None:
            raise CrashDataError(f"channel {number:03d} is listed but its file "
                                 f"Channel/{src.stem}.{number:03d} is missing",
                                 chn_name or mme_name)
        name = src.display(member)
        header = _MmeHeader(src.text(member), name, data=True)
        unit = header.require("Unit")
        factor = _ACCEL_UNITS.get(_unit_key(unit))
        if factor is None:
            dim = header.get("Dimension") or "?"
            raise CrashDataError(f"unit {unit!r} (dimension {dim}) is not an acceleration "
                                 f"unit; expected g or m/s**2", name, header.line("Unit"))
        count = header.number("Number of samples")
        if count != int(count) or count < 2:
            raise CrashDataError(f"'Number of samples' is {count:g}; expected an integer >= 2",
                                 name, header.line("Number of samples"))
        count = int(count)
        values = np.asarray(header.values, dtype=float)
        if values.size != count:
            last = header.value_lines[-1] if header.value_lines else None
            hint = " (truncated file?)" if values.size < count else ""
            raise CrashDataError(f"holds {values.size} values but 'Number of samples' (line "
                                 f"{header.line('Number of samples')}) is {count}{hint}",
                                 name, last)
        reference = (header.get("Reference channel") or "implicit").strip().lower()
        if reference == "explicit":
            time, t_lines, t_name = _mme_reference_time(src, header, listing, name)
            if time.size != count:
                raise CrashDataError(f"reference time channel has {time.size} samples, this "
                                     f"channel {count}", name,
                                     header.line("Reference channel name"))
            dt = _check_time(time, t_lines, t_name)
        else:
            dt = header.number("Sampling interval")
            if dt <= 0:
                raise CrashDataError(f"'Sampling interval' is {dt:g}; must be positive [s]",
                                     name, header.line("Sampling interval"))
            t0 = header.number("Time of first sample")
            time = t0 + dt * np.arange(count)
        code = header.get("Channel code") or ""
        cfc = header.get("Channel frequency class")
        if cfc is not None and _is_number(cfc) and float(cfc) > 0:
            filter_class = float(cfc)
        elif cfc is not None and not _is_number(cfc):
            raise CrashDataError(f"'Channel frequency class' {cfc!r} is not a number", name,
                                 header.line("Channel frequency class"))
        else:
            filter_class = _FILTER_LETTERS.get(code[15:16].upper()) if len(code) >= 16 else None
        test_object = header.get("Test object number") or (code[:1] if code[:1].isdigit() else "1")
        if v0 is None:
            v0 = _mme_speed(mme, test_object)
        if mass is None:
            mass = _mme_mass(mme, test_object)
        info = ChannelInfo(code=code, name=header.get("Name of the channel") or "", unit=unit,
                           location=header.get("Location") or "",
                           axis=header.get("Direction") or "", filter_class=filter_class,
                           sample_interval=dt, test=mme.get("Test number") or src.stem,
                           history=(f"read from {PurePosixPath(str(member)).name}",))
        return Pulse(time, values * factor, v0=v0, mass=mass, channel=info, source=name)
    finally:
        src.close()


def _mme_reference_time(src, header, listing, name):
    """Time values of the channel named in 'Reference channel name' (explicit time base)."""
    ref = header.require("Reference channel name")
    hits = [row for row in listing if row[1].upper() == ref.strip().upper()]
    if not hits:
        raise CrashDataError(f"reference time channel {ref!r} is not in the channel list",
                             name, header.line("Reference channel name"))
    member = src.channel_files().get(hits[0][0])
    if member is None:
        raise CrashDataError(f"the file of reference time channel {ref!r} is missing", name)
    ref_header = _MmeHeader(src.text(member), src.display(member), data=True)
    factor = _time_factor(ref_header.get("Unit") or "s", src.display(member),
                          ref_header.line("Unit"))
    return (np.asarray(ref_header.values) * factor, np.asarray(ref_header.value_lines),
            src.display(member))


def _mme_lines(entries):
    return "".join(f"{key:<28}:{_NOVALUE if value is None else value}\n" for key, value in entries)


def _channel_code(pulse, code):
    if code is None:
        code = pulse.channel.code if len(pulse.channel.code) == 16 else "10VEHC000000ACX0"
        cls = pulse.channel.filter_class
        letter = "0" if cls is None else _LETTER_OF_CLASS.get(float(cls), "X")
        return code[:15] + letter
    if not isinstance(code, str) or len(code) != 16 or not code.isalnum():
        raise ValueError(f"an ISO-MME channel code has 16 letters and digits, got {code!r}")
    return code.upper()


def write_mme(pulses, path, *, test_number=None, code=None, unit="g", overwrite=False):
    """Write pulses as an ISO-MME 1.6 test, a folder or (path ending in .zip) an archive.

    The layout is the one `read_mme` reads: ``<test>.mme``, ``Channel/<test>.chn``
    and ``Channel/<test>.001``, ``.002``, ... one per pulse, with header
    lines ``Name<padding>:value`` and one value per line. The output is first
    written to a temporary file or folder beside the target and then moved
    into place, so an error never leaves a partial test behind.

    Parameters
    ----------
    pulses : Pulse or sequence of Pulse
        Uniformly sampled pulses; the first one's v0 and mass go into the
        .mme (``Impact velocity`` in km/h, ``Mass test object 1`` in kg).
    path : str or path-like
        Target folder, or ``*.zip`` for an archive.
    test_number : str, optional
        Test name, used for the file names; default the target's name
        (without ``.zip``).
    code : str, optional
        16-character channel code (single pulse only); default the pulse's
        own ISO code, else ``10VEHC000000ACX`` (vehicle CG, X acceleration)
        plus the filter-class letter (A, B, C, D, 0 unfiltered, X other).
    unit : {'g', 'm/s**2'}
        Unit of the values written.
    overwrite : bool, default False
        Replace an existing non-empty target.

    Returns
    -------
    pathlib.Path
        The folder or archive written.

    Raises
    ------
    FileExistsError
        If the target exists (and is not an empty folder) and `overwrite` is False.
    ValueError
        If a pulse is not uniformly sampled or `unit` or `code` is invalid.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> t = np.arange(-10, 100) * 1e-4
    >>> p = Pulse.from_g(t, -np.sin(np.pi * np.clip(t, 0, 0.01) / 0.01), v0=10.0)
    >>> tmp = tempfile.TemporaryDirectory()
    >>> target = pathlib.Path(tmp.name) / "demo.zip"
    >>> write_mme(p, target).name
    'demo.zip'
    >>> round(float(read_mme(target).acceleration_g.min()), 6)
    -1.0
    >>> tmp.cleanup()
    """
    if isinstance(pulses, Pulse):
        pulses = [pulses]
    pulses = list(pulses)
    if not pulses or not all(isinstance(p, Pulse) for p in pulses):
        raise TypeError("pulses must be a Pulse or a non-empty sequence of Pulse")
    if code is not None and len(pulses) > 1:
        raise ValueError("code= names a single channel; with several pulses set their "
                         "channel codes instead")
    unit_key = _unit_key(unit)
    if unit_key not in ("g", "m/s**2", "m/s2", "m/s^2"):
        raise ValueError(f"unit must be 'g' or 'm/s**2', got {unit!r}")
    unit_text, scale = ("g", 1.0 / G0) if unit_key == "g" else ("m/s**2", 1.0)
    target = Path(path)
    is_zip = target.suffix.lower() == ".zip"
    if test_number is None:
        test_number = target.stem if is_zip else target.name
    test_number = str(test_number)
    if not re.fullmatch(r"[A-Za-z0-9_.\-]+", test_number):
        raise ValueError(f"test_number {test_number!r} is used as a file name; use letters, "
                         f"digits, '_', '-' and '.' only")
    first = pulses[0]
    files = {}
    files[f"{test_number}.mme"] = _mme_lines([
        ("Data format", "ISO-MME"), ("Version", "1.6"), ("Test number", test_number),
        ("Number of test objects", 1), ("Name of test object 1", "Vehicle"),
        ("Impact velocity", None if first.v0 is None else f"{first.v0 * 3.6:.10g}"),
        ("Mass test object 1", None if first.mass is None else f"{first.mass:.10g}"),
        ("Comments", "Impact velocity in km/h, mass in kg, time in s"),
    ])
    chn = [("Instrumentation standard", "SAE J211"), ("Number of channels", len(pulses))]
    for number, pulse in enumerate(pulses, start=1):
        dt = pulse.dt               # ValueError for non-uniform sampling
        ch_code = _channel_code(pulse, code)
        name = pulse.channel.name or "Vehicle acceleration X"
        axis = pulse.channel.axis.strip().upper()
        # ISO direction is X, Y or Z; NHTSA axes carry a frame letter ('XG' global, 'XL' local)
        direction = axis[0] if axis[:1] in ("X", "Y", "Z") else "X"
        chn.append((f"Name of channel {number:03d}", f"{ch_code} / {name}"))
        header = _mme_lines([
            ("Data format edition number", "1.6"), ("Channel code", ch_code),
            ("Name of the channel", name), ("Test object number", 1),
            ("Location", pulse.channel.location or None), ("Direction", direction),
            ("Dimension", "AC"), ("Unit", unit_text),
            ("Reference channel", "implicit"),
            ("Sampling interval", f"{dt:.10E}"), ("Time of first sample", f"{pulse.time[0]:.10E}"),
            ("Number of samples", len(pulse)),
            ("Channel frequency class",
             None if pulse.channel.filter_class is None else f"{pulse.channel.filter_class:g}"),
            ("Data status", "OK"),
        ])
        values = "\n".join(f"{v:.10E}" for v in pulse.acceleration * scale)
        files[f"Channel/{test_number}.{number:03d}"] = header + values + "\n"
    files[f"Channel/{test_number}.chn"] = _mme_lines(chn)

    if target.exists() and not overwrite:
        if not (target.is_dir() and not any(target.iterdir())):
            raise FileExistsError(f"{target} exists; give overwrite=True to replace it")
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    if is_zip:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
                for rel, text in files.items():
                    zf.writestr(rel, text.encode("utf-8"))
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return target
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}."))
    try:
        (tmp / "Channel").mkdir()
        for rel, text in files.items():
            (tmp / rel).write_text(text, encoding="utf-8")
        if target.exists():
            old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.old."))
            old.rmdir()
            os.rename(target, old)
            os.rename(tmp, target)
            if old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
            else:
                old.unlink()
        else:
            os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


# ---------------------------------------------------------------------------
# CSV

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
        For a missing file, an unknown unit or column, a short row, a value
        that is not a number or not finite, or a time that is not strictly
        increasing and uniform (with the line number).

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
    header, rows, lines = None, [], []
    t_col = a_col = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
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
                continue
        need = max(t_col, a_col) + 1
        if len(cells) < need:
            raise CrashDataError(f"row has {len(cells)} column(s), the time and acceleration "
                                 f"columns need {need}: {line[:60]!r} (truncated file?)",
                                 path, lineno)
        rows.append((_number(cells[t_col], path, lineno, "time"),
                     _number(cells[a_col], path, lineno, "acceleration")))
        lines.append(lineno)
    if not rows:
        raise CrashDataError("holds no data rows (empty or truncated file)", path)
    data = np.array(rows, dtype=float)
    t = data[:, 0] * t_factor
    dt = _check_time(t, np.array(lines), path)
    col_name = (header[a_col].strip() if header is not None else f"column {a_col}")
    info = ChannelInfo(code=col_name, unit=str(unit), sample_interval=dt,
                       history=(f"read from {Path(path).name}",))
    v0 = None if v0 is None else _user_quantity("v0", v0, "speed", "m/s")
    mass = None if mass is None else _user_quantity("mass", mass, "mass", "kg")
    return Pulse(t, data[:, 1] * factor, v0=v0, mass=mass, channel=info, source=str(path))


# ---------------------------------------------------------------------------
# any test, by its format; prepared for fitting

#: the name that stands for the built-in NHTSA test 10146
BUILTIN = "builtin"
_BUILTIN_LABEL = "built-in NHTSA test 10146 (crashctl.datasets.nhtsa_10146)"


def _first_line(path):
    try:
        with open(path, "rb") as fh:
            for raw in fh:
                line = raw.decode("latin-1").strip()
                if line:
                    return line
    except OSError:
        return ""
    return ""


_NHTSA_CHANNEL = re.compile(r"^v\d+(tsv)?\.\d{3}$", re.IGNORECASE)


def _safe_extract(archive, folder):
    """Extract a zip's regular files into `folder` (no absolute paths or '..')."""
    with zipfile.ZipFile(archive) as zf:
        for info in zf.infolist():
            parts = Path(info.filename.replace("\\", "/")).parts
            if info.is_dir() or not parts or ".." in parts or Path(info.filename).is_absolute():
                continue
            target = folder.joinpath(*parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, open(target, "wb") as dst:
                dst.write(src.read())


def read_test(path, *, channel=None, average=False, unit=None, time_unit="s", time_column="time"):
    """Read a crash test from a file or folder, telling its format by extension and content.

    Parameters
    ----------
    path : str, path-like or None
        An NHTSA test (folder, ``.EV5``, channel ``vNNNNN.CCC`` / TSV
        ``vNNNNNtsv.CCC``, or a .zip holding them), an ISO-MME test (folder
        with a ``.mme``, the ``.mme`` file, a channel file in ``Channel/``, or
        a .zip), or a CSV/TSV/TXT table. None or ``'builtin'``: the
        NHTSA test 10146 shipped with crashctl.
    channel : int, str or list, optional
        NHTSA curve number(s) or description substring; ISO-MME code, name
        substring or channel number; for a table, the acceleration column
        (default ``'acceleration'``).
    average : bool, default False
        Average several NHTSA channels.
    unit : str, optional
        Acceleration unit of a table or bare channel file (default g).
    time_unit : str, default 's'
        Time unit of a table.
    time_column : str or int, default 'time'
        Time column of a table.

    Returns
    -------
    pulse : Pulse
        As read (unfiltered unless the file says otherwise).
    source : str
        A description of where it came from.

    Raises
    ------
    CrashDataError
        For a missing file or a format that cannot be told or read.

    Examples
    --------
    >>> pulse, source = read_test("builtin")
    >>> pulse.channel.code, source.startswith("built-in")
    ('093', True)
    """
    from . import datasets

    if path is None or str(path) == BUILTIN:
        ch = 93 if channel is None else channel
        return datasets.nhtsa_10146(ch, prepared=False, average=average), _BUILTIN_LABEL
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise CrashDataError("no such file or folder", p)
    table = dict(time=time_column, unit="g" if unit is None else unit, time_unit=time_unit)
    if p.is_dir():
        names = [c.name for c in p.iterdir()]
        lower = [n.lower() for n in names]
        if any(n.endswith(".ev5") for n in lower):
            return read_nhtsa(p, channel, average=average, unit=unit), source
        if any(n.endswith(".mme") for n in lower):
            return read_mme(p, channel), source
        if any(_NHTSA_CHANNEL.match(n) for n in names):
            return read_nhtsa(p, channel, average=average, unit=unit), source
        raise CrashDataError("cannot tell the format of this folder: it holds no NHTSA test "
                             "(vNNNNN.EV5 or vNNNNN.CCC files) and no ISO-MME test (<test>.mme)", p)
    suffix = p.suffix.lower()
    if suffix == ".ev5":
        return read_nhtsa(p, channel, average=average, unit=unit), source
    if suffix == ".mme":
        return read_mme(p, channel), source
    if suffix == ".zip":
        try:
            with zipfile.ZipFile(p) as zf:
                members = [n.lower() for n in zf.namelist()]
        except (zipfile.BadZipFile, OSError) as exc:
            raise CrashDataError(f"not a readable zip archive ({exc})", p) from None
        if any(n.endswith(".mme") for n in members):
            return read_mme(p, channel), source
        if any(n.endswith(".ev5") or _NHTSA_CHANNEL.match(Path(n).name) for n in members):
            with tempfile.TemporaryDirectory(prefix="crashctl-zip-") as tmp:
                _safe_extract(p, Path(tmp))
                specs = sorted(Path(tmp).rglob("*.[eE][vV]5"))
                if specs:
                    target = specs[0].parent
                else:
                    target = sorted(f for f in Path(tmp).rglob("*")
                                    if _NHTSA_CHANNEL.match(f.name))[0].parent
                pulse = read_nhtsa(target, channel, average=average, unit=unit)
                return dataclasses.replace(pulse, source=source), source
        raise CrashDataError("the zip archive holds neither an ISO-MME test (.mme) nor an "
                             "NHTSA test (.EV5)", p)
    first = _first_line(p)
    if re.fullmatch(r"\.\d{3}", suffix):
        if ":" in first and not re.match(r"^[-+0-9.eE\s,;\t]+$", first):
            # an ISO-MME channel file Channel/<test>.NNN: read the test it belongs to
            root = p.parent.parent if p.parent.name.lower() == "channel" else p.parent
            return read_mme(root, int(suffix[1:]) if channel is None else channel), source
        return read_nhtsa(p, channel, average=average, unit=unit), source
    if suffix in (".csv", ".tsv", ".txt", ".dat", ".tab"):
        col = "acceleration" if channel is None else channel
        if isinstance(col, list):
            raise CrashDataError("a table has one acceleration column; give one --channel", p)
        return read_csv(p, acceleration=col, **table), source
    if first.startswith("-----") or "|" in first:
        return read_nhtsa(p, channel, average=average, unit=unit), source
    if re.match(r"^data format\s*:", first, re.IGNORECASE):
        return read_mme(p, channel), source
    col = "acceleration" if channel is None else channel
    return read_csv(p, acceleration=col, **table), source


def prepare_test(pulse, *, v0=None, mass=None, sign=1, cfc=60.0, progress=None):
    """Impact speed and mass, sign, bias removal, CFC filter and trim to t >= 0.

    A channel already filtered at `cfc` or lower is not filtered again.

    Parameters
    ----------
    pulse : Pulse
    v0 : float, optional
        Impact speed [m/s] (overrides the file's).
    mass : float, optional
        Test mass [kg] (overrides the file's).
    sign : {1, -1, 'auto'}
        See `Pulse.with_sign`.
    cfc : float or None, default 60
        CFC class; None: no filtering.
    progress : callable, optional
        Called with a line of text for each step.

    Returns
    -------
    Pulse

    Examples
    --------
    >>> pulse, _ = read_test("builtin")
    >>> prepare_test(pulse).channel.filter_class
    60.0
    """
    progress = progress or (lambda msg: None)
    if v0 is not None:
        pulse = pulse.with_v0(v0)
    if mass is not None:
        pulse = pulse.with_mass(mass)
    if pulse.v0 is None:
        raise ValueError(f"{pulse.source or 'the test'}: no impact speed in the file; give one "
                         "with --v0 (e.g. --v0 56kmh)")
    if pulse.mass is None:
        raise ValueError(f"{pulse.source or 'the test'}: no test mass in the file; give one "
                         "with --mass (kg)")
    before = len(pulse.channel.history)
    pulse = pulse.with_sign(sign)
    if len(pulse.channel.history) > before:
        progress("sign flipped so that the pulse decelerates the car (--sign)")
    tol = 1e-6 * float(np.median(np.diff(pulse.time)))
    if (pulse.time < -tol).any():
        pulse = pulse.remove_bias(0.0)
        progress(pulse.channel.history[-1])
    old = pulse.channel.filter_class
    if cfc is not None:
        if old is not None and old <= cfc:
            progress(f"already filtered at CFC {old:g}; not filtered again")
        else:
            pulse = pulse.filter(cfc)
            progress(f"CFC {cfc:g} filter (SAE J211-1, phaseless)")
    return pulse.trim(0.0)
