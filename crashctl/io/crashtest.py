"""A crash test from any file or folder, and the pulse prepared for fitting.

`read_test` tells the format (NHTSA, ISO-MME, a table) by extension and
content and reads the test; `prepare_test` sets the impact speed and mass,
the sign, removes the bias, filters and trims. They are what the command
line and `crashctl.fit_many` read tests with.
"""

import dataclasses
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ..errors import CrashDataError
from . import builtin
from .builtin import BUILTIN
from .mme import read_mme
from .nhtsa import read_nhtsa
from .table import read_csv

__all__ = ["read_test", "prepare_test", "BUILTIN"]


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
    if path is None or str(path) == BUILTIN:
        ch = 93 if channel is None else channel
        return read_nhtsa(builtin.folder(), ch, average=average), builtin.LABEL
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
