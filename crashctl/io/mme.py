"""ISO-MME 1.6 crash tests (ISO/TS 13499): `read_mme` and `write_mme`.

A test is ``<test>.mme`` at the root, ``Channel/<test>.chn`` and one file per
channel ``Channel/<test>.001 ...``, as a folder or a .zip; names are matched
whatever their case (``T1.MME``, ``CHANNEL/T1.CHN``). Header lines are
``Name :value``, the colon with tabs or spaces around it, keys in any order
and optional ones left out; ``NOVALUE`` stands for a missing value, and a
number may carry its unit (``1719 kg``, ``56 km/h``). A channel file then
holds one value per line. Lines may end in LF or CRLF.

The test file starts with ``Data format edition number :1.6``. Tests crashctl
wrote before it followed the standard start with ``Data format :ISO-MME``
and give the speed as ``Impact velocity`` in km/h; they are still read.
"""

import re
import zipfile
from array import array
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import CrashDataError
from ..pulse import ChannelInfo, Pulse
from ..units import G0, parse_quantity
from .atomic import atomic_file, replace_folder
from .common import (_ACCEL_UNITS, MAX_MASS, MAX_SPEED, MAX_TIME, MIN_SAMPLE_INTERVAL, _Archive,
                     _check_accelerations, _check_quantity, _check_time, _check_times, _is_number,
                     _lines, _listdir, _MissingFileError, _number, _read_head, _read_text,
                     _stat_regular, _time_factor, _unit_key)

__all__ = ["read_mme", "write_mme"]


_NOVALUE = "NOVALUE"
_EDITION = "1.6"
# the last character of a channel code: its filter class (CFC), None for unfiltered
_FILTER_LETTERS = {"A": 1000.0, "B": 600.0, "C": 180.0, "D": 60.0,
                   # the same classes after ISO 6487:1987 / SAE J211 OCT88
                   "E": 1000.0, "F": 600.0, "G": 180.0, "H": 60.0,
                   "L": 20.0,
                   # 0 unfiltered, P prefiltered above CFC 1000: both as recorded
                   "0": None, "P": None}
_LETTER_OF_CLASS = {1000.0: "A", 600.0: "B", 180.0: "C", 60.0: "D"}
# a test object's velocity without a unit is in m/s, the unit ISO/TS 13499 gives it;
# above 50 m/s (180 km/h), faster than any vehicle crash test, it can only be km/h
_BARE_SPEED_LIMIT = 50.0
# an ISO-MME header has some hundred keys (a .chn one per channel): more lines
# with a colon are not a header, and each would be kept in memory
_MAX_HEADER_LINES = 100_000


def _key(name):
    return " ".join(name.lower().split())


class _MmeHeader:
    """``Name :value`` lines of an ISO-MME file, then (for channels) the values.

    With `header_only`, reading stops at the first value: the header of a
    channel file without its samples.
    """

    def __init__(self, text, name, *, data, header_only=False):
        self.name = name
        self.entries = {}
        values, value_lines = array("d"), array("q")
        in_data = False
        for lineno, line in _lines(text, name):
            if not in_data and ":" in line:
                key, value = line.split(":", 1)
                key = _key(key)
                if not key:
                    raise CrashDataError(f"header line {line[:60]!r} has no name before ':'",
                                         name, lineno)
                value = value.strip()
                missing = value.upper() == _NOVALUE or not value
                self.entries.setdefault(key, (None if missing else value, lineno))
                if len(self.entries) > _MAX_HEADER_LINES:
                    raise CrashDataError(f"has more than {_MAX_HEADER_LINES:,} header lines: "
                                         f"not an ISO-MME file", name, lineno)
                continue
            if not data:
                raise CrashDataError(f"{line[:60]!r} is not a header line ('Name :value')",
                                     name, lineno)
            if not in_data and not _is_number(line):
                raise CrashDataError(f"{line[:60]!r} is neither a header line ('Name :value') "
                                     f"nor a number", name, lineno)
            if header_only:
                break
            in_data = True
            values.append(_number(line, name, lineno))
            value_lines.append(lineno)
        self.values = np.asarray(values)
        self.value_lines = np.asarray(value_lines)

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
        self.archive = None
        if not path.is_dir():
            _stat_regular(path)         # a FIFO or device is refused before it is opened
        if not path.is_dir() and path.suffix.lower() == ".zip":
            self.archive = _Archive(path)
            names = list(self.archive.members)
            self.members = {n.lower(): n for n in names}
            mmes = sorted((n for n in names if n.lower().endswith(".mme")),
                          key=lambda n: (n.count("/"), n))
            if not mmes:
                note = self.archive.ignored()
                self.archive.close()
                raise CrashDataError(f"holds no .mme file: not an ISO-MME test archive{note}",
                                     path)
            self.mme = mmes[0]
            self.root = str(PurePosixPath(self.mme).parent)
        else:
            if not path.is_dir():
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
        if self.archive is not None:
            return self.archive.display(member)
        return str(member)

    def find(self, *parts):
        """The stored name (zip) or path (folder) of root/parts, matched case-insensitively."""
        if self.archive is not None:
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
        pattern = re.compile(rf"^{re.escape(self.stem)}\.(\d{{3,4}})$", re.IGNORECASE)
        found = {}
        if self.archive is not None:
            root = (self.root + "/") if self.root not in ("", ".") else ""
            prefix = (root + "channel/").lower()
            for low, name in self.members.items():
                if low.startswith(prefix):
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
        if self.archive is not None:
            return self.archive.text(member)
        return _read_text(member)

    def head(self, member):
        """The start of a file, enough for its header."""
        if self.archive is not None:
            return self.archive.head(member)
        return _read_head(member)

    def close(self):
        if self.archive is not None:
            self.archive.close()


def _mme_channel_list(src):
    """[(number, code, name)] from Channel/<test>.chn, else from the channel files."""
    chn = src.find("Channel", f"{src.stem}.chn")
    listing = []
    if chn is not None:
        header = _MmeHeader(src.text(chn), src.display(chn), data=False)
        for key, (value, lineno) in header.entries.items():
            match = re.fullmatch(r"name of channel (\d+)", key, re.ASCII)
            if not match:
                continue
            code, _, name = (value or "").partition("/")
            listing.append((int(match.group(1)), code.strip(), name.strip(), lineno))
        listing.sort()
        declared = header.get("Number of channels")
        if declared is not None and _is_number(declared):
            count = _number(declared, src.display(chn), header.line("Number of channels"),
                            "'Number of channels'")
            if count != len(listing):
                raise CrashDataError(f"'Number of channels' is {declared} but {len(listing)} "
                                     f"'Name of channel' lines follow (truncated file?)",
                                     src.display(chn), header.line("Number of channels"))
        return [(n, c, nm) for n, c, nm, _ in listing], src.display(chn)
    for number, member in sorted(src.channel_files().items()):
        header = _MmeHeader(src.head(member), src.display(member), data=True, header_only=True)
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


def _header_quantity(header, key, quantity, unit, limit):
    """A header value with an optional unit, in SI; None if missing, NOVALUE or zero.

    Returns ``(value, note)``, the note saying how a bare speed too large for
    m/s was read ('' otherwise).
    """
    text = header.get(key)
    if text is None:
        return None, ""
    try:
        value = parse_quantity(text, quantity, unit)
    except ValueError as exc:
        raise CrashDataError(f"{key!r}: {exc}", header.name, header.line(key)) from None
    if value < 0 and quantity == "mass":
        raise CrashDataError(f"{key!r} is negative: {text!r}", header.name, header.line(key))
    value = abs(value)          # a velocity against the axis of the test: its speed
    note = ""
    if quantity == "speed" and unit == "m/s" and _is_number(text) and value > _BARE_SPEED_LIMIT:
        note = (f"{key} {text.strip()} has no unit and is more than {_BARE_SPEED_LIMIT:g} m/s, "
                f"faster than any crash test: taken as km/h")
        value /= 3.6
    _check_quantity(value, limit, "m/s" if quantity == "speed" else "kg", repr(key),
                    header.name, header.line(key))
    return (value or None), note


def _mme_speed(header, test_object):
    """Impact speed [m/s] and a note: 'Velocity test object N' (m/s unless a unit is
    given), else 'Impact velocity' (km/h unless a unit is given) of older crashctl tests."""
    value, note = _header_quantity(header, f"Velocity test object {test_object}", "speed",
                                   "m/s", MAX_SPEED)
    if value is None:
        value, note = _header_quantity(header, "Impact velocity", "speed", "km/h", MAX_SPEED)
    return value, note


def _mme_mass(header, test_object):
    return _header_quantity(header, f"Mass test object {test_object}", "mass", "kg",
                            MAX_MASS)[0]


def _check_format(mme):
    """Only the key 'Data format' of tests crashctl wrote before 'Data format edition
    number' can say that a file is not ISO-MME."""
    fmt = mme.get("Data format")
    if fmt is not None and "MME" not in fmt.upper():
        raise CrashDataError(f"'Data format' is {fmt!r}, not ISO-MME", mme.name,
                             mme.line("Data format"))


def _filter_class(header, code, name):
    """CFC from 'Channel frequency class' ('60', 'CFC 60'), else from the code's last letter."""
    text = header.get("Channel frequency class")
    if text is not None:
        number = re.sub(r"^cfc\s*", "", text.strip(), flags=re.IGNORECASE)
        if not _is_number(number):
            raise CrashDataError(f"'Channel frequency class' {text!r} is not a number", name,
                                 header.line("Channel frequency class"))
        value = _number(number, name, header.line("Channel frequency class"),
                        "'Channel frequency class'")
        if value > 0:
            return value
    return _FILTER_LETTERS.get(code[15:16].upper()) if len(code) >= 16 else None


def _test_object(header, code):
    """The test object of a channel: its 'Test object number', else its code's first digit."""
    text = (header.get("Test object number") or "").strip()
    if re.fullmatch(r"\d+", text, re.ASCII):
        return str(int(text))
    return code[:1] if code[:1].isdigit() else "1"


def _implicit_time(header, count, name):
    """The time base of 'Time of first sample' and 'Sampling interval', within the limits."""
    dt = header.number("Sampling interval")
    if dt <= 0:
        raise CrashDataError(f"'Sampling interval' is {dt:g}; must be positive [s]",
                             name, header.line("Sampling interval"))
    if not MIN_SAMPLE_INTERVAL <= dt <= MAX_TIME:
        raise CrashDataError(f"'Sampling interval' is {dt:g} s, outside {MIN_SAMPLE_INTERVAL:g} "
                             f"to {MAX_TIME:g} s: a wrong time unit or a corrupted value",
                             name, header.line("Sampling interval"))
    t0 = header.number("Time of first sample")
    _check_times(np.array([t0]), [header.line("Time of first sample")], name)
    time = t0 + dt * np.arange(count)
    if abs(time[-1]) > MAX_TIME:
        raise CrashDataError(f"{count} samples of {dt:g} s from t = {t0:g} s end at "
                             f"t = {time[-1]:.6g} s, beyond ±{MAX_TIME:g} s; a crash record "
                             f"lasts seconds", name, header.line("Number of samples"))
    return time, dt


def read_mme(path, channel=None, *, v0=None, mass=None):
    """Read one channel of an ISO-MME 1.6 test (ISO/TS 13499), folder or .zip.

    Parameters
    ----------
    path : str or path-like
        The test folder (holding ``<test>.mme`` and ``Channel/``, or one
        folder that does), the .mme file, or a .zip archive of the folder
        (the .mme at the root or in one top folder). File names are matched
        whatever their case.
    channel : str or int, optional
        A channel code, exact (``'10VEHC000000ACXD'``) or a prefix
        (``'10VEHC000000ACX'``, any filter class); else a case-insensitive
        substring of the channel name; or the channel number (1 for
        ``<test>.001``). The first match in channel order is read. Default:
        the first vehicle CG (``VEHC``) or crossmember X acceleration, or the
        only channel of the test.
    v0 : float, optional
        Impact speed [m/s]; default the .mme ``Velocity test object N``: in
        m/s, the unit of ISO/TS 13499, unless the value carries a unit
        (``'56 km/h'``, ``'15.6 m/s'``); a value without a unit above 50
        (faster than any crash test in m/s) is taken as km/h, which the
        channel's history notes. Tests crashctl wrote before it followed the
        standard give ``Impact velocity`` in km/h. Unknown (None) when the
        value is ``NOVALUE``, 0 or missing: then give it.
    mass : float, optional
        Test mass [kg]; default the .mme ``Mass test object N`` (kg unless a
        unit is given, ``'1.72 t'``). N is the channel's ``Test object
        number``, else the first digit of its code.

    Returns
    -------
    Pulse
        Acceleration [m/s²]; ``channel.filter_class`` from
        ``Channel frequency class``, else from the code's last character
        (A = CFC 1000, B = 600, C = 180, D = 60, also E to H of the 1987
        edition, L = 20; 0 and P: unfiltered, None).

    Raises
    ------
    CrashDataError
        For a missing or unreadable file, one that is not a regular file or
        is larger than `crashctl.io.common.MAX_FILE_BYTES`, a damaged
        archive, a missing header key, a value that is not a number or is
        beyond the limits of `crashctl.io.common` (an acceleration above
        ``MAX_ACCELERATION``, a speed above ``MAX_SPEED``, ...), a wrong
        sample count, an unknown unit, a channel that is not there or is not
        an acceleration.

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
        _check_format(mme)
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
        values = header.values
        if values.size != count:
            last = int(header.value_lines[-1]) if header.value_lines.size else None
            hint = " (truncated file?)" if values.size < count else ""
            raise CrashDataError(f"holds {values.size} values but 'Number of samples' (line "
                                 f"{header.line('Number of samples')}) is {count}{hint}",
                                 name, last)
        _check_accelerations(values, factor, header.value_lines, name, unit)
        acceleration = values * factor
        reference = (header.get("Reference channel") or "implicit").strip().lower()
        if reference == "explicit":
            time, t_lines, t_name = _mme_reference_time(src, header, listing, name)
            if time.size != count:
                raise CrashDataError(f"reference time channel has {time.size} samples, this "
                                     f"channel {count}", name,
                                     header.line("Reference channel name"))
            _check_times(time, t_lines, t_name)
            dt = _check_time(time, t_lines, t_name)
        else:
            time, dt = _implicit_time(header, count, name)
        code = header.get("Channel code") or ""
        filter_class = _filter_class(header, code, name)
        test_object = _test_object(header, code)
        notes = ()
        if v0 is None:
            v0, note = _mme_speed(mme, test_object)
            notes = (note,) if note else ()
        if mass is None:
            mass = _mme_mass(mme, test_object)
        info = ChannelInfo(code=code, name=header.get("Name of the channel") or "", unit=unit,
                           location=header.get("Location") or "",
                           axis=header.get("Direction") or "", filter_class=filter_class,
                           sample_interval=dt, test=mme.get("Test number") or src.stem,
                           history=(f"read from {PurePosixPath(str(member)).name}",) + notes)
        return Pulse(time, acceleration, v0=v0, mass=mass, channel=info, source=name)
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
    return ref_header.values * factor, ref_header.value_lines, src.display(member)


def _mme_lines(entries):
    return "".join(f"{key:<28}:{_NOVALUE if value is None else value}\n" for key, value in entries)


def _speed_text(v0):
    """A speed [m/s] as 'Velocity test object 1': bare, in m/s as the standard has it,
    unless a reader would take it for km/h (see `_BARE_SPEED_LIMIT`)."""
    if v0 is None:
        return None
    return f"{v0:.10g}" if v0 <= _BARE_SPEED_LIMIT else f"{v0:.10g} m/s"


def _channel_code(pulse, code):
    if code is None:
        code = pulse.channel.code if len(pulse.channel.code) == 16 else "10VEHC000000ACX0"
        cls = pulse.channel.filter_class
        # S: a special filter, its class given by 'Channel frequency class'
        letter = "0" if cls is None else _LETTER_OF_CLASS.get(float(cls), "S")
        return code[:15] + letter
    if not isinstance(code, str) or len(code) != 16 or not code.isalnum():
        raise ValueError(f"an ISO-MME channel code has 16 letters and digits, got {code!r}")
    return code.upper()


def write_mme(pulses, path, *, test_number=None, code=None, unit="g", overwrite=False):
    """Write pulses as an ISO-MME 1.6 test, a folder or (path ending in .zip) an archive.

    The layout is the one of ISO/TS 13499 that `read_mme` reads:
    ``<test>.mme``, ``Channel/<test>.chn`` and ``Channel/<test>.001``,
    ``.002``, ... one per pulse, with header lines ``Name<padding>:value``
    (``NOVALUE`` where a value is unknown) and one value per line. The
    output is first written to a temporary file or folder beside the target
    and then moved into place, so an error never leaves a partial test
    behind.

    Parameters
    ----------
    pulses : Pulse or sequence of Pulse
        Uniformly sampled pulses; the first one's v0 and mass go into the
        .mme as ``Velocity test object 1`` in m/s and ``Mass test object 1``
        in kg.
    path : str or path-like
        Target folder, or ``*.zip`` for an archive.
    test_number : str, optional
        Test name, used for the file names; default the target's name
        (without ``.zip``).
    code : str, optional
        16-character channel code (single pulse only); default the pulse's
        own ISO code, else ``10VEHC000000ACX`` (vehicle CG, X acceleration)
        plus the filter-class letter (A, B, C, D, 0 unfiltered, S another
        class, which ``Channel frequency class`` gives).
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
        If the target exists (and is not an empty folder) and `overwrite` is
        False, also when files appear in it while the test is written; if a
        folder is to be written where a file is.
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
        ("Data format edition number", _EDITION), ("Laboratory name", None),
        ("Laboratory test ref. number", test_number), ("Title", first.channel.test or None),
        ("Medium No./number of media", "1/1"), ("Type of the test", None),
        ("Date of the test", None), ("Number of test objects", 1),
        ("Name of test object 1", "Vehicle"),
        ("Velocity test object 1", _speed_text(first.v0)),
        ("Mass test object 1", None if first.mass is None else f"{first.mass:.10g}"),
        ("Comments", "velocity in m/s, mass in kg, time in s"),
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
            ("Data format edition number", _EDITION), ("Laboratory channel code", None),
            ("Customer channel code", None), ("Channel code", ch_code),
            ("Name of the channel", name), ("Location", pulse.channel.location or None),
            ("Direction", direction), ("Test object number", 1), ("Unit", unit_text),
            ("Sampling interval", f"{dt:.10E}"), ("Time of first sample", f"{pulse.time[0]:.10E}"),
            ("Number of samples", len(pulse)), ("Reference channel", "implicit"),
            ("Dimension", "AC"),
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
    if is_zip:
        target.parent.mkdir(parents=True, exist_ok=True)
        with (atomic_file(target, "wb") as fh,
              zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf):
            for rel, text in files.items():
                zf.writestr(rel, text.encode("utf-8"))
        return target
    # checked again just before the swap: files saved into the target meanwhile are kept
    with replace_folder(target,
                        replaceable=lambda folder: overwrite or not any(folder.iterdir())) as tmp:
        (tmp / "Channel").mkdir()
        for rel, text in files.items():
            (tmp / rel).write_text(text, encoding="utf-8")
    return target
