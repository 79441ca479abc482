"""What the format readers share: limits, channel units, files, archives, numbers, time bases.

Every function here raises `crashctl.errors.CrashDataError` naming the file
and, where there is one, the line, so that each reader reports malformed
input the same way.

Limits
------
Reading never blocks, never holds more than a bounded amount of data in
memory and never writes outside a temporary folder of its own. A file that
is not a regular file (a FIFO, a device, a socket) is refused before it is
opened; a file or archive member larger than `MAX_FILE_BYTES` is refused,
and no more than that limit plus one byte of it is ever read; a value whose
magnitude no crash test can produce is refused with its file and line. The
limits are the module constants below.

Examples
--------
>>> from crashctl.io import common
>>> common.MAX_FILE_BYTES // 2**20, common.MAX_ACCELERATION, common.MAX_TIME
(200, 1000000.0, 10000.0)
"""

import math
import os
import re
import stat
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .._validation import positive_scalar
from ..errors import CrashDataError
from ..pulse import UNIFORM_TOLERANCE, uniform_grid_deviation
from ..units import G0, parse_quantity

try:
    from lzma import LZMAError
except ImportError:            # Python built without lzma: such members cannot occur
    class LZMAError(Exception):
        pass


# ---------------------------------------------------------------------------
# limits

#: largest data file, or unpacked archive member, read [bytes]. A crash channel
#: of a million samples is about 25 MB of text; 200 MiB leaves room for long
#: tables with many columns while a file or a zip bomb cannot exhaust memory.
MAX_FILE_BYTES = 200 * 2**20
#: most bytes unpacked from one zip archive for one test, all its members
#: together: the files of a test are megabytes, and the bound keeps an archive
#: of many large members from filling the temporary folder.
MAX_ARCHIVE_BYTES = 2**30
#: largest central directory of a zip archive [bytes]: its entries are held in
#: memory while the archive is open (some 500 bytes each); 32 MiB is several
#: hundred thousand members, far more than a test with its photos and films has.
MAX_ZIP_DIRECTORY_BYTES = 32 * 2**20
#: most non-blank lines in one text data file. A channel holds 10^3 to 10^6
#: samples (1 s at 1 MHz); the bound keeps the time to read a file to seconds.
MAX_LINES = 5_000_000
#: largest acceleration magnitude [m/s²], about 100 000 g: shock accelerometers
#: end there, structures and occupants stay below a few thousand g, so a larger
#: value is corrupted or in a wrong unit, and would overflow when squared or
#: integrated twice.
MAX_ACCELERATION = 1e6
#: largest time magnitude [s]: a crash record lasts well under a minute, so a
#: time beyond 10^4 s (2.8 h) is a wrong unit, an absolute clock or corrupted.
MAX_TIME = 1e4
#: smallest sample interval [s], 1 GHz sampling: crash data acquisition runs
#: at 10 kHz to 1 MHz, and a smaller step is a wrong time unit or corrupted.
MIN_SAMPLE_INTERVAL = 1e-9
#: largest impact speed a file may give [m/s] (360 km/h): crash tests run
#: below 120 km/h.
MAX_SPEED = 100.0
#: largest test mass a file may give [kg]: the heaviest trucks and rail
#: vehicles crash-tested weigh well under 100 t.
MAX_MASS = 1e5


class _MissingFileError(CrashDataError, FileNotFoundError):
    """A data file that does not exist (also a FileNotFoundError)."""


def _mib(nbytes):
    return f"{nbytes / 2**20:.4g} MiB"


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
# files on disk: regular files only, read up to a limit

def _kind(mode):
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _stat_regular(path):
    """The os.stat of a regular file (symbolic links followed), or CrashDataError.

    Called before a file is opened: opening a FIFO blocks until a writer
    comes, and a device such as /dev/zero never ends.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise _MissingFileError("no such file or folder", path) from None
    except (OSError, ValueError) as exc:
        raise CrashDataError(f"cannot be read ({getattr(exc, 'strerror', None) or exc})",
                             path) from None
    if stat.S_ISDIR(st.st_mode):
        raise CrashDataError("is a folder, expected a file", path)
    if not stat.S_ISREG(st.st_mode):
        raise CrashDataError(f"is {_kind(st.st_mode)}, not a regular file; only files are "
                             f"read", path)
    return st


def _open_regular(path):
    """A regular file opened for binary reading, and its os.stat."""
    _stat_regular(path)
    # O_NONBLOCK: should the path become a FIFO between the check and the
    # open, the open returns at once instead of waiting for a writer
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise _MissingFileError("no such file or folder", path) from None
    except OSError as exc:
        raise CrashDataError(f"cannot be read ({exc.strerror or exc})", path) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise CrashDataError(f"is {_kind(st.st_mode)}, not a regular file; only files are "
                             f"read", path)
    return os.fdopen(fd, "rb"), st


def _too_large(where, size=None):
    size = f" ({_mib(size)})" if size is not None else ""
    return CrashDataError(f"is larger than {_mib(MAX_FILE_BYTES)}{size}, the limit for one "
                          f"data file", where)


def _read_bytes(path, head=None):
    """The bytes of a regular file, at most `MAX_FILE_BYTES` (else CrashDataError).

    With `head`, only the first `head` bytes, whatever the size of the file.
    """
    path = Path(path)
    fh, st = _open_regular(path)
    with fh:
        try:
            if head is not None:
                return fh.read(head)
            limit = MAX_FILE_BYTES
            if st.st_size > limit:
                raise _too_large(path, st.st_size)
            # a file may grow after the stat, or report no size (/proc): read one byte more
            data = fh.read(limit + 1)
        except OSError as exc:
            raise CrashDataError(f"cannot be read ({exc.strerror or exc})", path) from None
    if len(data) > limit:
        raise _too_large(path)
    return data


def _decode(data, name, *, partial=False):
    if b"\x00" in data[:4096]:
        raise CrashDataError("binary content (NUL bytes): not a text data file", name)
    if partial:
        # the start of a file: end it at a line end, not inside a UTF-8 character
        data = data[:data.rfind(b"\n") + 1]
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        # older ISO-MME and NHTSA files are Latin-1 / Windows-1252; latin-1 maps every byte
        return data.decode("latin-1")


def _read_text(path):
    return _decode(_read_bytes(path), str(path))


def _read_head(path, nbytes=65536):
    """The first lines of a text file (its header), at most `nbytes` of it."""
    return _decode(_read_bytes(path, head=nbytes), str(path), partial=True)


def _listdir(folder):
    """The entries of a folder, sorted; CrashDataError if it cannot be listed."""
    try:
        return sorted(Path(folder).iterdir())
    except OSError as exc:
        raise CrashDataError(f"cannot list the folder ({exc.strerror or exc})", folder) from None


# ---------------------------------------------------------------------------
# zip archives: safe member names, bounded reads, bounded extraction

# what zipfile and its decompressors raise for a damaged archive or member
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, LZMAError, EOFError, OSError, RuntimeError,
               NotImplementedError, ValueError, OverflowError, struct.error)


def _reason(exc):
    return str(exc) or type(exc).__name__


def _zip_directory_size(fh, size):
    """Size of a zip's central directory from its end record, or None if not found.

    Read before `zipfile` parses the directory, which it holds in memory whole.
    """
    tail = min(size, 22 + 65535)
    fh.seek(size - tail)
    data = fh.read(tail)
    at = data.rfind(b"PK\x05\x06")
    if at < 0 or len(data) - at < 22:
        return None
    entries, directory = struct.unpack("<10xHL6x", data[at:at + 22])
    if entries != 0xFFFF and directory != 0xFFFFFFFF:
        return directory
    # a Zip64 archive: the sizes are in the Zip64 end record the locator points to
    locator = data[at - 20:at] if at >= 20 else b""
    if locator[:4] != b"PK\x06\x07":
        return None
    (offset,) = struct.unpack("<8xQ4x", locator)
    if offset + 56 > size:
        return None
    fh.seek(offset)
    record = fh.read(56)
    if record[:4] != b"PK\x06\x06":
        return None
    return struct.unpack("<40xQ8x", record)[0]


def _safe_member(name):
    """A member name as a relative POSIX path, or None if it leaves the archive's folder."""
    name = name.replace("\\", "/")
    if name.startswith("/") or re.match(r"[A-Za-z]:", name) or "\x00" in name:
        return None
    parts = [p for p in name.split("/") if p not in ("", ".")]
    if not parts or ".." in parts:
        return None
    return "/".join(parts)


class _Archive:
    """A zip archive of test data: its regular members by safe name, read within the limits.

    Members whose names are absolute or climb out with ``..`` are left out
    (`unsafe` counts them). Every error names the archive, or the member as
    ``archive.zip!member``.
    """

    def __init__(self, path):
        self.path = Path(path)
        fh, st = _open_regular(self.path)
        try:
            directory = _zip_directory_size(fh, st.st_size)
            if directory is not None and directory > MAX_ZIP_DIRECTORY_BYTES:
                raise CrashDataError(f"its table of contents is {_mib(directory)}, more than "
                                     f"the {_mib(MAX_ZIP_DIRECTORY_BYTES)} a test archive may "
                                     f"have", self.path)
            fh.seek(0)
            self.zip = zipfile.ZipFile(fh)
        except CrashDataError:
            fh.close()
            raise
        except _ZIP_ERRORS as exc:
            fh.close()
            raise CrashDataError(f"is not a readable zip archive ({_reason(exc)})",
                                 self.path) from None
        except BaseException:
            fh.close()
            raise
        self._fh = fh
        self.members, self.unsafe = {}, 0
        for info in self.zip.infolist():
            if info.is_dir():
                continue
            name = _safe_member(info.filename)
            if name is None:
                self.unsafe += 1
            else:
                self.members.setdefault(name, info)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        try:
            self.zip.close()
        finally:
            self._fh.close()

    def display(self, name):
        return f"{self.path}!{name}"

    def ignored(self):
        """A note on the members left out, for messages ('' if none)."""
        if not self.unsafe:
            return ""
        return (f" ({self.unsafe} member(s) with absolute paths or '..' in their names, "
                f"which would land outside the archive's folder, were ignored)")

    def _check_size(self, name, limit=None):
        info = self.members[name]
        limit = MAX_FILE_BYTES if limit is None else limit
        if info.file_size > limit:
            raise _too_large(self.display(name), info.file_size)
        return info

    def _open(self, name):
        return self.zip.open(self.members[name])

    def read(self, name, head=None):
        """The unpacked bytes of a member (at most `MAX_FILE_BYTES`), or its first `head`."""
        where = self.display(name)
        if head is None:
            self._check_size(name)
        # the stored size may lie: never unpack more than the limit and a byte
        want = MAX_FILE_BYTES + 1 if head is None else head
        try:
            with self._open(name) as fh:
                data = fh.read(want)
        except _ZIP_ERRORS as exc:
            raise CrashDataError(f"cannot be read from the archive ({_reason(exc)})",
                                 where) from None
        if head is None and len(data) > MAX_FILE_BYTES:
            raise _too_large(where)
        return data

    def text(self, name):
        return _decode(self.read(name), self.display(name))

    def head(self, name, nbytes=65536):
        return _decode(self.read(name, head=nbytes), self.display(name), partial=True)

    def extract(self, names, folder):
        """Unpack members into `folder` (their relative paths kept); the paths written.

        The stored sizes are checked first (each against `MAX_FILE_BYTES`, all
        of them against `MAX_ARCHIVE_BYTES`), then the bytes actually unpacked,
        in chunks, so that a member whose stored size lies cannot fill the disk.
        """
        folder = Path(folder)
        declared = sum(self._check_size(name).file_size for name in names)
        if declared > MAX_ARCHIVE_BYTES:
            raise CrashDataError(f"the {len(names)} data files of the test unpack to "
                                 f"{_mib(declared)}, more than the {_mib(MAX_ARCHIVE_BYTES)} "
                                 f"read from one archive", self.path)
        written, total = [], 0
        for name in names:
            where = self.display(name)
            target = folder.joinpath(*name.split("/"))
            target.parent.mkdir(parents=True, exist_ok=True)
            size = 0
            try:
                with self._open(name) as src, open(target, "wb") as dst:
                    while True:
                        chunk = src.read(min(2**20, MAX_FILE_BYTES + 1 - size))
                        if not chunk:
                            break
                        size += len(chunk)
                        total += len(chunk)
                        if size > MAX_FILE_BYTES:
                            raise _too_large(where)
                        if total > MAX_ARCHIVE_BYTES:
                            raise CrashDataError(f"unpacks to more than the "
                                                 f"{_mib(MAX_ARCHIVE_BYTES)} read from one "
                                                 f"archive", self.path)
                        dst.write(chunk)
            except CrashDataError:
                raise
            except _ZIP_ERRORS as exc:
                raise CrashDataError(f"cannot be read from the archive ({_reason(exc)})",
                                     where) from None
            written.append(target)
        return written


# ---------------------------------------------------------------------------
# lines and numbers

# lines are split a block at a time, so that a large file is never a list of all its lines
_BLOCK = 2**22


def _lines(text, path):
    """``(line number, stripped line)`` of the non-blank lines of `text`, lazily.

    Lines end with LF, CRLF or CR. More than `MAX_LINES` non-blank lines are
    an error.
    """
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    lineno = count = start = 0
    while start < len(text):
        end = text.find("\n", start + _BLOCK)
        end = len(text) if end < 0 else end + 1
        pieces = text[start:end].split("\n")
        if text[end - 1] == "\n":
            pieces.pop()            # the empty piece after the block's last line end
        start = end
        for piece in pieces:
            lineno += 1
            line = piece.strip()
            if line:
                count += 1
                if count > MAX_LINES:
                    raise CrashDataError(f"has more than {MAX_LINES:,} lines, the limit for "
                                         f"one data file", path, lineno)
                yield lineno, line


# plain decimal numbers only: float() would also take '1_0' (10), '١٢' (12) or 'infinity'
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_INTEGER = re.compile(r"[+-]?\d+", re.ASCII)


def _number(text, path, line, what="value"):
    """Parse a finite decimal number, or raise naming the file and line."""
    try:
        value = float(text) if isinstance(text, str) else None
    except ValueError:
        value = None
    if value is None:
        raise CrashDataError(f"{what} {text!r} is not a number", path, line)
    # float() is the fast parser; what it takes beyond plain decimals is refused after it
    if "_" in text or not text.isascii():
        raise CrashDataError(f"{what} {text!r} is not a number", path, line)
    if not math.isfinite(value):
        if _NUMBER.fullmatch(text.strip()):
            raise CrashDataError(f"{what} {text!r} is beyond the range of floating-point "
                                 f"numbers", path, line)
        raise CrashDataError(f"{what} is {text!r} (not finite); NaN or infinite samples "
                             f"must be removed or interpolated", path, line)
    return value


def _integer(text, path, line, what):
    """Parse a decimal integer, or raise naming the file and line."""
    if not _INTEGER.fullmatch(text.strip()):
        raise CrashDataError(f"{what} {text!r} is not an integer", path, line)
    return int(text)


def _is_number(text):
    cell = text.strip()
    return bool(_NUMBER.fullmatch(cell) or _NOT_FINITE.fullmatch(cell))


def _split(line, delimiter):
    if delimiter is None:
        return line.split()
    return [cell.strip() for cell in line.split(delimiter)]


# ---------------------------------------------------------------------------
# plausible values and time bases

def _check_range(values, limit, path, lines, message):
    """CrashDataError at the first value beyond ±`limit`; ``message(i)`` says why."""
    over = np.flatnonzero(~(np.abs(values) <= limit))
    if over.size:
        i = int(over[0])
        raise CrashDataError(message(i), path, None if lines is None else int(lines[i]))


def _check_times(time, lines, path):
    """Times [s] within ±`MAX_TIME`, or an error at the first line beyond."""
    _check_range(time, MAX_TIME, path, lines,
                 lambda i: f"time {time[i]:.6g} s is beyond ±{MAX_TIME:g} s; a crash record "
                           f"lasts seconds: a corrupted value or a wrong time unit")


def _check_accelerations(raw, factor, lines, path, unit):
    """Accelerations `raw` in `unit` (`factor` to m/s²) within ±`MAX_ACCELERATION`.

    Checked before they are converted, which could overflow; the error is at
    the first line beyond.
    """
    _check_range(raw, MAX_ACCELERATION / factor, path, lines,
                 lambda i: f"acceleration {raw[i]:.6g} {unit} ({float(raw[i]) * factor / G0:.3g} "
                           f"g) is beyond ±{MAX_ACCELERATION:g} m/s² (about 100 000 g), more "
                           f"than any crash accelerometer measures: a corrupted value or a "
                           f"wrong unit")


def _check_samples(time, raw, factor, lines, path, unit):
    """`_check_times` and `_check_accelerations` of samples read line by line."""
    _check_times(time, lines, path)
    _check_accelerations(raw, factor, lines, path, unit)


def _check_quantity(value, limit, unit, what, path, line):
    """A speed or mass from a file, refused beyond `limit` (a corrupted value or wrong unit)."""
    if value is not None and not abs(value) <= limit:
        raise CrashDataError(f"{what} {value:.6g} {unit} is beyond {limit:g} {unit}, more "
                             f"than any crash test has: a corrupted value or a wrong unit",
                             path, line)
    return value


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
    step = float(np.median(steps))
    if step < MIN_SAMPLE_INTERVAL:
        raise CrashDataError(f"the sample interval is {step:.3g} s, below "
                             f"{MIN_SAMPLE_INTERVAL:g} s (1 GHz sampling): a wrong time unit "
                             f"or corrupted times", path, int(lines[1]))
    # a dropped or inserted sample: the first step far from the usual one is where it is
    # (the grid of the mean step drifts by a step over the record and would point earlier)
    jumps = np.flatnonzero(np.abs(steps - step) > 0.5 * step)
    dt, _, dev = uniform_grid_deviation(time)
    if jumps.size or dev > UNIFORM_TOLERANCE:
        i = int(jumps[0] if jumps.size else np.argmax(np.abs(steps - step))) + 1
        raise CrashDataError(f"time is not uniformly sampled: t = {time[i]:.9g} s follows "
                             f"t = {time[i - 1]:.9g} s, a step of {steps[i - 1]:.6g} s where "
                             f"the usual step is {step:.6g} s (a dropped, repeated or shifted "
                             f"sample?)", path, int(lines[i]))
    return dt


def _user_quantity(name, value, quantity, unit):
    """A speed or mass given by the caller: a number in SI units or text with a unit."""
    if isinstance(value, str):
        return parse_quantity(value, quantity, unit)
    return positive_scalar(name, value)
