"""ISO-MME 1.6 crash tests (ISO/TS 13499): `read_mme` and `write_mme`.

A test is ``<test>.mme`` at the root, ``Channel/<test>.chn`` and one file per
channel ``Channel/<test>.001 ...``, as a folder or a .zip. Header lines are
``Name<spaces>:value`` (``NOVALUE`` when missing), then one value per line.
"""

import re
import zipfile
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import CrashDataError
from ..pulse import ChannelInfo, Pulse
from ..units import G0, parse_quantity
from .atomic import atomic_file, replace_folder
from .common import (_ACCEL_UNITS, _MissingFileError, _check_time, _decode, _is_number,
                     _listdir, _number, _read_text, _time_factor, _unit_key)

__all__ = ["read_mme", "write_mme"]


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
