"""A crash test from any file or folder, and the pulse prepared for fitting.

`read_test` tells the format (NHTSA, ISO-MME, a table) by extension and
content and reads the test; `prepare_test` sets the impact speed and mass,
the sign, removes the bias, filters and trims. They are what the command
line and `crashctl.fit_many` read tests with.
"""

import dataclasses
import os
import re
import tempfile
from pathlib import Path, PurePosixPath

import numpy as np

from ..errors import CrashDataError
from . import builtin
from .builtin import BUILTIN
from .common import _Archive, _listdir, _MissingFileError, _read_bytes, _stat_regular
from .mme import read_mme
from .nhtsa import nhtsa_vehicles, read_nhtsa
from .table import read_csv

__all__ = ["read_test", "prepare_test", "BUILTIN", "BUILTIN_TESTS"]


def _first_line(path):
    """The first non-blank line of a file, from its first 4 KiB only."""
    for raw in _read_bytes(path, head=4096).splitlines():
        line = raw.decode("latin-1").strip()
        if line:
            return line
    return ""


_NHTSA_CHANNEL = re.compile(r"^v\d+(tsv)?\.\d{3}$", re.IGNORECASE)
_MME_FIRST_LINE = re.compile(r"^data\s+format(\s+edition\s+number)?\s*:", re.IGNORECASE)


def _is_nhtsa_file(name):
    name = PurePosixPath(name).name
    return name.lower().endswith(".ev5") or bool(_NHTSA_CHANNEL.match(name))


def _holds_mme(folder):
    """Whether a folder holds a <test>.mme, or one of its folders does (as `read_mme` looks)."""
    entries = _listdir(folder)
    if any(e.suffix.lower() == ".mme" and e.is_file() for e in entries):
        return True
    return any(e.is_dir() and any(f.suffix.lower() == ".mme" and f.is_file()
                                  for f in _listdir(e)) for e in entries)


def _read_nhtsa_archive(archive, names, channel, average, unit, vehicle=None, what=None):
    """An NHTSA test from the files `names` of an archive, unpacked into a temporary folder.

    ``what(folder)`` is what is read there (default: the pulse, by
    `read_nhtsa`). Errors name the files inside the archive,
    ``archive.zip!v10146/v10146.093``.
    """
    with tempfile.TemporaryDirectory(prefix="crashctl-zip-") as tmp:
        files = archive.extract(names, tmp)
        specs = sorted(f for f in files if f.suffix.lower() == ".ev5")
        target = (specs or sorted(files))[0].parent
        try:
            if what is not None:
                return what(target)
            return read_nhtsa(target, channel, average=average, unit=unit, vehicle=vehicle)
        except CrashDataError as exc:
            raise _in_archive(exc, tmp, archive) from None


def vehicles_of(path):
    """The vehicles an NHTSA test lists, for a folder, an ``.EV5`` or a .zip of one.

    As `crashctl.io.nhtsa.nhtsa_vehicles` (vehicle number → mass, speed,
    whether its pulse is on disk); None for a path that is no NHTSA test
    with a specification (another format, a single channel file, the
    built-in word).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict or None

    Examples
    --------
    >>> from crashctl import datasets
    >>> list(vehicles_of(datasets.path()))
    [1]
    >>> vehicles_of("builtin") is None
    True
    """
    if path is None or str(path).lower().startswith(BUILTIN):
        return None
    p = Path(path)
    if p.is_dir():
        if not any(e.suffix.lower() == ".ev5" and e.is_file() for e in _listdir(p)):
            return None
        return nhtsa_vehicles(p)
    suffix = p.suffix.lower()
    if suffix == ".ev5" and p.is_file():
        return nhtsa_vehicles(p)
    if suffix == ".zip" and p.is_file():
        with _Archive(p) as archive:
            if any(n.lower().endswith(".mme") for n in archive.members):
                return None
            names = [n for n in archive.members if _is_nhtsa_file(n)]
            if not any(n.lower().endswith(".ev5") for n in names):
                return None
            return _read_nhtsa_archive(archive, names, None, False, None, what=nhtsa_vehicles)
    return None


def _in_archive(exc, tmp, archive):
    """`exc` about a file unpacked into `tmp`, naming that file inside the archive."""
    def inside(text):
        text = text.replace(tmp + os.sep, f"{archive.path}!")
        return text.replace(tmp, str(archive.path))

    path = exc.path
    if path is not None and path.startswith(tmp):
        one = os.pathsep not in path[len(tmp):]
        path = archive.display(Path(path).relative_to(tmp).as_posix()) if one else inside(path)
    return CrashDataError(inside(exc.reason), path, exc.line)


def read_test(path, *, channel=None, average=False, unit=None, time_unit="s", time_column="time",
              vehicle=None):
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
    vehicle : int, optional
        For an NHTSA test of two vehicles, the vehicle whose pulse is read
        (as `crashctl.read_nhtsa`); other formats hold one.

    Returns
    -------
    pulse : Pulse
        As read (unfiltered unless the file says otherwise).
    source : str
        A description of where it came from.

    Raises
    ------
    CrashDataError
        For a missing file, one that is not a regular file (a FIFO, a
        device), a format that cannot be told or read, or a damaged archive.
        From a .zip only the test's own files are unpacked, into a temporary
        folder, within the limits of `crashctl.io.common`; errors name them
        inside the archive (``test.zip!v10146/v10146.093``).

    Examples
    --------
    >>> pulse, source = read_test("builtin")
    >>> pulse.channel.code, source.startswith("built-in")
    ('093', True)
    """
    if path is None or str(path) == BUILTIN:
        ch = 93 if channel is None else channel
        return read_nhtsa(builtin.folder(), ch, average=average, vehicle=vehicle), builtin.LABEL
    if isinstance(path, str) and path.lower().startswith(BUILTIN + ":"):
        if vehicle not in (None, 1):
            raise CrashDataError(f"{path} is a test of one vehicle; vehicle = {vehicle!r}")
        return _builtin_test(path, channel, average)
    source = str(path)
    p = Path(path)
    if not p.exists():
        raise _MissingFileError("no such file or folder", p)
    if vehicle is not None and vehicles_of(p) is None:
        raise CrashDataError(f"vehicle = {vehicle!r} picks a vehicle of an NHTSA test with its "
                             "specification (a folder, .EV5 or .zip with one), and this is none "
                             "(a channel file or a table holds one vehicle)", p)
    table = dict(time=time_column, unit="g" if unit is None else unit, time_unit=time_unit)
    if p.is_dir():
        names = [c.name for c in _listdir(p) if c.is_file()]
        lower = [n.lower() for n in names]
        if any(n.endswith(".ev5") for n in lower):
            return read_nhtsa(p, channel, average=average, unit=unit, vehicle=vehicle), source
        if any(n.endswith(".mme") for n in lower):
            return read_mme(p, channel), source
        if any(_NHTSA_CHANNEL.match(n) for n in names):
            return read_nhtsa(p, channel, average=average, unit=unit, vehicle=vehicle), source
        if _holds_mme(p):
            return read_mme(p, channel), source
        raise CrashDataError("cannot tell the format of this folder: it holds no NHTSA test "
                             "(vNNNNN.EV5 or vNNNNN.CCC files) and no ISO-MME test (<test>.mme)", p)
    _stat_regular(p)            # a FIFO or a device is refused before anything opens it
    suffix = p.suffix.lower()
    if suffix == ".ev5":
        return read_nhtsa(p, channel, average=average, unit=unit, vehicle=vehicle), source
    if suffix == ".mme":
        return read_mme(p, channel), source
    if suffix == ".zip":
        with _Archive(p) as archive:
            is_mme = any(n.lower().endswith(".mme") for n in archive.members)
            nhtsa = [n for n in archive.members if _is_nhtsa_file(n)]
            if not is_mme and nhtsa:
                pulse = _read_nhtsa_archive(archive, nhtsa, channel, average, unit, vehicle)
                return dataclasses.replace(pulse, source=source), source
            if not is_mme:
                raise CrashDataError(f"the zip archive holds neither an ISO-MME test (.mme) "
                                     f"nor an NHTSA test (.EV5){archive.ignored()}", p)
        return read_mme(p, channel), source
    first = _first_line(p)
    if re.fullmatch(r"\.\d{3}", suffix):
        if ":" in first and not re.match(r"^[-+0-9.eE\s,;\t]+$", first):
            # an ISO-MME channel file Channel/<test>.NNN: read the test it belongs to
            root = p.parent.parent if p.parent.name.lower() == "channel" else p.parent
            return read_mme(root, int(suffix[1:]) if channel is None else channel), source
        return read_nhtsa(p, channel, average=average, unit=unit, vehicle=vehicle), source
    if suffix in (".csv", ".tsv", ".txt", ".dat", ".tab"):
        col = "acceleration" if channel is None else channel
        if isinstance(col, list):
            raise CrashDataError("a table has one acceleration column; give one channel (channel=)", p)
        return read_csv(p, acceleration=col, **table), source
    if first.startswith("-----") or "|" in first:
        return read_nhtsa(p, channel, average=average, unit=unit, vehicle=vehicle), source
    if _MME_FIRST_LINE.match(first):
        return read_mme(p, channel), source
    col = "acceleration" if channel is None else channel
    return read_csv(p, acceleration=col, **table), source


#: the built-in tests by name (``builtin:NAME``): NHTSA test number, and Camry dataset or None
BUILTIN_TESTS = {"nhtsa-10146": None, "camry-9692": 9692, "camry-8545": 8545}


def _builtin_test(path, channel, average):
    """A built-in test named ``builtin:NAME`` (`BUILTIN_TESTS`)."""
    name = path[len(BUILTIN) + 1:].strip().lower()
    if name not in BUILTIN_TESTS:
        raise CrashDataError(f"unknown built-in test {path!r}; the built-in tests are "
                             + ", ".join(f"{BUILTIN}:{n}" for n in BUILTIN_TESTS)
                             + f" ({BUILTIN} alone is {BUILTIN}:nhtsa-10146)")
    number = BUILTIN_TESTS[name]
    if number is None:
        ch = 93 if channel is None else channel
        return read_nhtsa(builtin.folder(), ch, average=average), builtin.LABEL
    if channel is not None:
        raise CrashDataError(f"{path} holds one channel (the rear-seat crossmember X pulse, "
                             "mean of left and right); give no channel")
    # the Camry curves were filtered and had their bias removed at the source over a
    # longer span than the 10 ms of record kept: from impact on they are prepared
    from ..datasets import camry

    pulse = getattr(camry, f"camry_{number}")(prepared=True)
    return pulse, f"{path}: {pulse.source}"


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

    Raises
    ------
    ValueError
        If the impact speed or the mass is unknown.
    CrashDataError
        If a step cannot be done on the pulse (too few samples at t >= 0, no
        samples before t = 0 to remove the bias from, ...); the message
        names the pulse's file.

    Examples
    --------
    >>> pulse, _ = read_test("builtin")
    >>> prepare_test(pulse).channel.filter_class
    60.0
    """
    try:
        return _prepare(pulse, v0, mass, sign, cfc, progress or (lambda msg: None))
    except CrashDataError as exc:
        if exc.path is not None or not pulse.source:
            raise
        # the pulse's methods do not know its file: name it, as the readers do
        raise CrashDataError(exc.reason, pulse.source, exc.line) from None


def _prepare(pulse, v0, mass, sign, cfc, progress):
    if v0 is not None:
        pulse = pulse.with_v0(v0)
    if mass is not None:
        pulse = pulse.with_mass(mass)
    if pulse.v0 is None:
        raise ValueError(f"{pulse.source or 'the test'}: no impact speed in the file; give one "
                         "(v0=, in m/s)")
    if pulse.mass is None:
        raise ValueError(f"{pulse.source or 'the test'}: no test mass in the file; give one "
                         "(mass=, in kg)")
    before = len(pulse.channel.history)
    pulse = pulse.with_sign(sign)
    if len(pulse.channel.history) > before:
        progress("sign flipped so that the pulse decelerates the car (sign=)")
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
