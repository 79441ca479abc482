"""NHTSA crash tests: the EV5 ASCII download, its channel files and the TSV download.

``vNNNNN.EV5`` is a pipe-delimited test specification with sections
``----- TEST -----``, ``----- VEHICLE -----``, ...,
``----- INSTRUMENTATION -----``; each channel ``vNNNNN.CCC`` (or the TSV
download ``vNNNNNtsv.CCC``) holds two columns, time [s] and value. A channel
file may also be read without its specification (`read_nhtsa`'s `unit`).
"""

import os
import re
from array import array
from pathlib import Path

import numpy as np

from ..errors import CrashDataError
from ..pulse import ChannelInfo, Pulse
from ..units import kmh
from .common import (_ACCEL_UNITS, MAX_MASS, MAX_SPEED, _accel_factor, _check_quantity,
                     _check_samples, _check_time, _integer, _is_number, _lines, _listdir,
                     _MissingFileError, _number, _read_text, _split, _stat_regular,
                     _time_factor, _unit_key, _user_quantity)

__all__ = ["read_nhtsa", "nhtsa_vehicles"]


def _parse_xy(text, path, *, delimiter=None):
    """Two numeric columns, an optional header line; returns time, value, line numbers."""
    # 8 bytes a value, where a list of float pairs would take some 100 bytes a row
    times, values, lines = array("d"), array("d"), array("q")
    header_allowed = True
    for lineno, line in _lines(text, path):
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
        times.append(_number(cells[0], path, lineno, "time"))
        values.append(_number(cells[1], path, lineno, "value"))
        lines.append(lineno)
    if not times:
        raise CrashDataError("holds no data (empty or truncated file)", path)
    return np.asarray(times), np.asarray(values), np.asarray(lines)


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
        self.initial_velocity = _check_quantity(
            self._float(f[13], "initial velocity (field 14)"), MAX_SPEED * 3.6, "km/h",
            "initial velocity (field 14)", path, line)
        self.first_point = self._int(f[14], "first point (field 15)")
        self.last_point = self._int(f[15], "last point (field 16)")
        self.time_step_us = self._float(f[16], "time step (field 17)")
        self.status = f[18]
        self.description = "|".join(f[19:]).strip()

    def _int(self, text, what):
        return _integer(text, self.path, self.line, what)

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
        for lineno, line in _lines(text, path):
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
        self.closing_speed_kmh = _check_quantity(
            _number(text, path, lineno, "closing speed (field 15)") if text else None,
            MAX_SPEED * 3.6, "km/h", "closing speed (field 15)", path, lineno)
        self.test_line = lineno
        self.vehicle_mass, self.vehicle_speed = {}, {}
        for lineno, fields in sections["VEHICLE"]:
            if len(fields) < 11:
                raise CrashDataError(f"VEHICLE row has {len(fields)} fields, expected at least "
                                     f"11 (field 11 is the test weight in kg)", path, lineno)
            vehicle = _integer(fields[0], path, lineno, "vehicle number")
            text = fields[10].strip()
            mass = _check_quantity(
                _number(text, path, lineno, "test weight (field 11)") if text else None,
                MAX_MASS, "kg", "test weight (field 11)", path, lineno)
            self.vehicle_mass[vehicle] = (mass, lineno)
            # field 42 is the vehicle's own impact speed (VEHSPD, km/h)
            speed = fields[41].strip() if len(fields) > 41 else ""
            self.vehicle_speed[vehicle] = _check_quantity(
                _number(speed, path, lineno, "vehicle speed (field 42)") if speed else None,
                MAX_SPEED * 3.6, "km/h", "vehicle speed (field 42)", path, lineno)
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


def _select_nhtsa(spec, on_disk, channel, vehicle=None):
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
                      if ch.is_pulse_candidate and c in on_disk
                      and (vehicle is None or ch.vehicle == vehicle)]
        if not candidates:
            of = "a vehicle" if vehicle is None else f"vehicle {vehicle}"
            raise CrashDataError(f"no rear-seat, crossmember or CG X accelerometer of {of} "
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
    _check_samples(time, value, factor, lines, path, ch.y_unit)
    # a dropped sample shows as a gap in the time base, at its own line: before the count
    dt = _check_time(time, lines, path) if time.size >= 2 else None
    expected = ch.last_point - ch.first_point + 1
    if time.size != expected:
        hint = " (truncated file?)" if time.size < expected else ""
        raise CrashDataError(f"holds {time.size} samples but the spec ({spec.path.name}, "
                             f"line {ch.line}) declares {expected} (points {ch.first_point} to "
                             f"{ch.last_point}){hint}", path, int(lines[-1]))
    if dt is None:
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
        # with two vehicles the TEST row's closing speed is neither vehicle's own speed
        closing = spec.closing_speed_kmh if len(spec.vehicle_mass) < 2 else None
        for speed in (ch.initial_velocity, spec.vehicle_speed.get(ch.vehicle), closing):
            if speed is not None and speed > 0:
                v0 = kmh(speed)
                break
    if mass is None:
        vehicle_mass = spec.vehicle_mass.get(ch.vehicle, (None, None))[0]
        if vehicle_mass is not None and vehicle_mass > 0:
            mass = vehicle_mass
    where = (f", vehicle {ch.vehicle} of {len(spec.vehicle_mass)}"
             if len(spec.vehicle_mass) > 1 else "")
    info = ChannelInfo(code=ch.code, name=ch.description, unit=ch.y_unit,
                       location=ch.attachment, axis=ch.axis, sample_interval=dt,
                       test=spec.test_number, status=ch.status,
                       history=(f"read from {Path(path).name} ({spec.title}{where})",))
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


def read_nhtsa(path, channel=None, *, average=False, v0=None, mass=None, unit=None,
               vehicle=None):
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
        redundant R ones if no primary is there), or of `vehicle`.
    average : bool, default False
        With several selected channels, return their sample-by-sample mean
        (they must share a time base); otherwise the lowest curve number.
    v0 : float, optional
        Impact speed [m/s]; default the channel's initial velocity in the
        spec, else its vehicle's own speed (VEHICLE field 42), else, for a
        test of one vehicle, the TEST closing speed (all in km/h there). In
        a test of two vehicles each pulse has its own vehicle's speed,
        never the closing speed.
    mass : float, optional
        Test mass [kg]; default the VEHICLE test weight of the spec.
    unit : str, optional
        Acceleration unit of a bare channel file without spec, default
        ``'g'`` (``"G'S"``, ``'m/s**2'``, ... are accepted). With a spec the
        unit is the spec's; a different `unit` is an error.
    vehicle : int, optional
        The vehicle number (VEHNO: 1, 2 in a vehicle-to-vehicle test) whose
        pulse is read by default, and whose test weight and speed it takes;
        a `channel` of another vehicle is an error. Default: the first
        vehicle with a pulse on disk.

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
    if not path.is_dir():
        _stat_regular(path)         # a FIFO or device is refused before anything opens it
    if vehicle is not None and (isinstance(vehicle, bool) or not isinstance(vehicle, (int, np.integer))):
        raise ValueError(f"vehicle must be a vehicle number (1, 2, ...), got {vehicle!r}")
    spec_path, channel_file = None, None
    if path.is_dir():
        specs = [p for p in _listdir(path) if p.suffix.lower() == ".ev5" and p.is_file()]
        if len(specs) > 1:
            raise CrashDataError(f"holds {len(specs)} EV5 specifications "
                                 f"({', '.join(p.name for p in specs)}); give one of them", path)
        if specs:
            spec_path = specs[0]
        else:
            # a TSV download has no spec: channels by curve number, averaged like EV5 ones
            curves = [_plain_curve(c, path) for c in
                      (channel if isinstance(channel, (list, tuple)) else [channel])]
            files = []
            for curve in sorted(dict.fromkeys(curves)):
                hits = [p for p in _listdir(path) if p.is_file() and _channel_curve(p) == curve]
                if not hits:
                    raise CrashDataError(f"no .EV5 specification and no file for channel "
                                         f"{curve:03d} in the folder", path)
                files.append(hits[0])
            if not average:
                files = files[:1]
            pulses = [_bare_channel(f, v0=v0, mass=mass, unit="g" if unit is None else unit)
                      for f in files]
            return pulses[0] if len(pulses) == 1 else _mean_pulse(pulses)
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
    if vehicle is not None and vehicle not in spec.vehicle_mass:
        raise CrashDataError(f"has no vehicle {vehicle!r}; its VEHICLE section lists "
                             f"{', '.join(map(str, sorted(spec.vehicle_mass)))}", spec.path)
    curves = _select_nhtsa(spec, on_disk, channel, vehicle)
    if vehicle is not None:
        other = [c for c in curves if spec.channels[c].vehicle != vehicle]
        if other:
            raise CrashDataError(f"channel {spec.channels[other[0]].label} is of vehicle "
                                 f"{spec.channels[other[0]].vehicle}, not vehicle {vehicle}",
                                 spec.path)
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
                         f"looked up by description; give curve numbers", path)


def _bare_channel(path, *, v0, mass, unit):
    """A two-column NHTSA channel file read without its spec."""
    factor = _accel_factor(unit, given=" (unit=)")
    time, value, lines = _parse_xy(_read_text(path), path)
    _check_samples(time, value, factor, lines, path, unit)
    dt = _check_time(time, lines, path)
    curve = _channel_curve(path)
    info = ChannelInfo(code="" if curve is None else f"{curve:03d}", unit=str(unit),
                       sample_interval=dt, history=(f"read from {Path(path).name} (no spec)",))
    return Pulse(time, value * factor, v0=v0, mass=mass, channel=info, source=str(path))


def nhtsa_vehicles(path):
    """The vehicle numbers an NHTSA test lists, and whether each has a pulse on disk.

    Parameters
    ----------
    path : str or path-like
        The test folder or its ``.EV5`` specification.

    Returns
    -------
    dict
        Vehicle number → ``{"mass": kg or None, "speed": m/s or None,
        "pulse": bool}`` in the order of the VEHICLE section; two entries
        for a vehicle-to-vehicle test.

    Examples
    --------
    >>> from crashctl import datasets
    >>> found = nhtsa_vehicles(datasets.path())
    >>> list(found), found[1]["mass"], round(found[1]["speed"] * 3.6, 2), found[1]["pulse"]
    ([1], 1719.0, 57.09, True)
    """
    path = Path(path)
    if path.is_dir():
        specs = [p for p in _listdir(path) if p.suffix.lower() == ".ev5" and p.is_file()]
        if len(specs) != 1:
            raise CrashDataError(f"holds {len(specs)} EV5 specifications; give one", path)
        path = specs[0]
    spec = _Ev5Spec(path)
    on_disk = _nhtsa_files(path.parent, path.stem)
    out = {}
    for vehicle, (mass, _) in spec.vehicle_mass.items():
        speed = spec.vehicle_speed.get(vehicle)
        out[vehicle] = {"mass": mass, "speed": None if speed is None else kmh(speed),
                        "pulse": any(ch.vehicle == vehicle and ch.is_pulse_candidate
                                     and c in on_disk for c, ch in spec.channels.items())}
    return out
