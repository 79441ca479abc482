"""Reading stays bounded and robust: special files, sizes, archives, absurd values, line numbers.

Whatever the input, a reader returns a pulse or raises `CrashDataError` naming
the file (and line): it never blocks on a FIFO, never reads more than the
per-file limit into memory, never unpacks outside a temporary folder of its
own, and refuses values no crash test can produce. The limits are the
constants of `crashctl.io.common`; tests that need a file beyond one lower
the limit instead of writing hundreds of megabytes.
"""

import os
import shutil
import signal
import struct
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from crashctl import datasets
from crashctl.errors import CrashDataError
from crashctl.io import common, prepare_test, read_csv, read_mme, read_nhtsa, read_test, write_mme
from crashctl.pulse import Pulse

DATA = datasets.path()
posix_only = pytest.mark.skipif(sys.platform == "win32", reason="FIFOs and devices are POSIX")


@pytest.fixture(autouse=True)
def never_hang():
    """Fail a test that blocks (on a FIFO, say) instead of hanging the suite."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def timeout(signum, frame):
        raise TimeoutError("the reader blocked")

    old = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(10)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def copy_nhtsa(folder, curves=(93,), spec=True, case=str):
    folder.mkdir(parents=True, exist_ok=True)
    if spec:
        shutil.copy(DATA / "v10146.EV5", folder / case("v10146.EV5"))
    for c in curves:
        shutil.copy(DATA / f"v10146.{c:03d}", folder / case(f"v10146.{c:03d}"))
    return folder


def csv_file(path, accel=(0.0, -1.0, -2.0, -1.0, 0.0), step=1e-3, t0=0.0):
    path.write_text("time,acceleration\n" + "".join(
        f"{t0 + i * step:.6f},{a}\n" for i, a in enumerate(accel)))
    return path


def raises(match, where=None, line=None):
    """pytest.raises for CrashDataError, then check the file (and line) it names."""
    class _Check:
        def __enter__(self):
            self.ctx = pytest.raises(CrashDataError, match=match)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self.ctx.__exit__(*exc)
            err = self.info.value
            if where is not None:
                assert str(where) in str(err) and str(where) in err.path, str(err)
            if line is not None:
                assert err.line == line, str(err)
            return handled
    return _Check()


# ---- special files are refused before they are opened --------------------------------

@posix_only
@pytest.mark.parametrize("name, reader", [
    ("pulse.csv", read_csv), ("v10146.093", read_nhtsa), ("v10146.EV5", read_nhtsa),
    ("T1.mme", read_mme), ("T1.zip", read_mme),
    ("pulse.csv", read_test), ("v10146.093", read_test), ("T1.mme", read_test),
    ("T1.zip", read_test), ("notes.txt", read_test), ("data.001", read_test),
])
def test_a_fifo_is_refused_not_waited_on(tmp_path, name, reader):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    with raises("is a FIFO \\(named pipe\\), not a regular file", fifo):
        reader(fifo)


@posix_only
def test_a_link_to_a_device_is_refused(tmp_path):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    for name in ("zero.csv", "v10146.093", "T1.mme", "T1.zip"):
        link = tmp_path / name
        link.symlink_to("/dev/zero")
        with raises("is a character device, not a regular file", link):
            read_test(link)
    with raises("is a character device"):
        read_csv(tmp_path / "zero.csv")


@posix_only
def test_folders_searched_skip_special_files(tmp_path):
    # an NHTSA test whose channel file is a FIFO: not there, rather than a reader that waits
    nhtsa = copy_nhtsa(tmp_path / "v10146", curves=())
    os.mkfifo(nhtsa / "v10146.093")
    with raises("listed in the spec but its file v10146.093 is not in"):
        read_nhtsa(nhtsa, 93)
    with raises("listed in the spec but its file v10146.093 is not in"):
        read_test(nhtsa, channel=93)
    # an ISO-MME test whose .mme or channel file is a FIFO
    mme = write_mme(datasets.nhtsa_10146(93), tmp_path / "T1")
    (mme / "Channel" / "T1.001").unlink()
    os.mkfifo(mme / "Channel" / "T1.001")
    with raises("its file Channel/T1.001 is missing"):
        read_mme(mme)
    (mme / "T1.mme").unlink()
    os.mkfifo(mme / "T1.mme")
    with raises("holds no <test>.mme file"):
        read_mme(mme)
    other = tmp_path / "other"
    other.mkdir()
    os.mkfifo(other / "v10146.EV5")
    os.mkfifo(other / "pulse.mme")
    with raises("cannot tell the format of this folder"):
        read_test(other)


# ---- the size of a file -------------------------------------------------------------

def test_the_limit_is_stated():
    assert common.MAX_FILE_BYTES == 200 * 2**20


def test_a_file_larger_than_the_limit_is_refused_unread(tmp_path):
    big = tmp_path / "v10146.093"
    with open(big, "wb") as fh:          # sparse: nothing is written to the disk
        fh.truncate(common.MAX_FILE_BYTES + 1)
    for reader in (read_nhtsa, read_test):
        with raises("is larger than 200 MiB .* the limit for one data file", big):
            reader(big)


def test_files_are_read_up_to_the_limit(tmp_path, monkeypatch):
    f = csv_file(tmp_path / "pulse.csv", accel=[0.0] * 200)
    assert read_csv(f).time.size == 200
    monkeypatch.setattr(common, "MAX_FILE_BYTES", f.stat().st_size - 1)
    with raises("is larger than", f):
        read_csv(f)
    spec = copy_nhtsa(tmp_path / "n") / "v10146.EV5"
    with raises("is larger than", spec):
        read_nhtsa(spec.parent, 93)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs /proc")
def test_a_file_that_reports_no_size_is_read_up_to_the_limit(monkeypatch):
    # /proc files say they are empty and are not: only the bounded read can tell
    status = Path("/proc/self/status")
    assert status.stat().st_size == 0 and len(status.read_bytes()) > 100
    monkeypatch.setattr(common, "MAX_FILE_BYTES", 100)
    seen = []
    real = common._open_regular

    def spy(path):
        fh, st = real(path)
        read = fh.read

        def bounded(n=-1):
            seen.append(n)
            return read(n)
        fh.read = bounded
        return fh, st

    monkeypatch.setattr(common, "_open_regular", spy)
    with raises("is larger than", status):
        read_csv(status)
    assert seen == [101]                    # the limit and one byte, never the whole file


def test_too_many_lines(tmp_path, monkeypatch):
    f = csv_file(tmp_path / "pulse.csv", accel=[0.0] * 50)
    f.write_text(f.read_text().replace("\n", "\n\n\n"))       # blank lines do not count
    monkeypatch.setattr(common, "MAX_LINES", 51)
    assert read_csv(f).time.size == 50
    monkeypatch.setattr(common, "MAX_LINES", 40)
    with raises("has more than 40 lines, the limit for one data file", f, 121):
        read_csv(f)


# ---- zip archives -----------------------------------------------------------------------

def nhtsa_zip(path, names=None):
    names = names or {"v10146/v10146.EV5": "v10146.EV5", "v10146/v10146.093": "v10146.093"}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for member, name in names.items():
            zf.write(DATA / name, member)
    return path


def patch_headers(path, name, *, size=None, method=None, flags=None):
    """Rewrite the stored size, compression method or flags of a member, in both its
    local header and the central directory, as a forged archive would have them."""
    data = bytearray(path.read_bytes())
    encoded = name.encode()
    for signature, at_flags, at_method, at_size, at_name in (
            (b"PK\x03\x04", 6, 8, 22, 30), (b"PK\x01\x02", 8, 10, 24, 46)):
        start = 0
        while (start := data.find(signature, start)) >= 0:
            if data[start + at_name:start + at_name + len(encoded)] == encoded:
                if size is not None:
                    struct.pack_into("<L", data, start + at_size, size)
                if method is not None:
                    struct.pack_into("<H", data, start + at_method, method)
                if flags is not None:
                    struct.pack_into("<H", data, start + at_flags, flags)
            start += 4
    path.write_bytes(bytes(data))


def test_nhtsa_zip_reads_and_names_members(tmp_path):
    archive = nhtsa_zip(tmp_path / "t.zip")
    pulse, source = read_test(archive)
    assert pulse.channel.code == "093" and pulse.source == str(archive) == source
    bad = tmp_path / "bad.zip"
    lines = (DATA / "v10146.093").read_text().splitlines(keepends=True)
    lines[9] = "-0.049100\t0.1x3\n"
    edited = "".join(lines)
    with zipfile.ZipFile(bad, "w") as zf:
        zf.write(DATA / "v10146.EV5", "v10146/v10146.EV5")
        zf.writestr("v10146/v10146.093", edited)
    with pytest.raises(CrashDataError, match="value '0.1x3' is not a number") as info:
        read_test(bad)
    assert info.value.path == f"{bad}!v10146/v10146.093" and info.value.line == 10


def test_zip_members_are_size_checked_before_unpacking(tmp_path, private_tmp, monkeypatch):
    archive = nhtsa_zip(tmp_path / "t.zip")
    monkeypatch.setattr(common, "MAX_FILE_BYTES", 70_000)    # the spec is 86 kB
    with raises("t.zip!v10146/v10146.EV5: is larger than"):
        read_test(archive)
    monkeypatch.setattr(common, "MAX_FILE_BYTES", 200 * 2**20)
    monkeypatch.setattr(common, "MAX_ARCHIVE_BYTES", 100_000)     # both files: 152 kB
    with raises("unpack to .* more than the .* read from one archive", archive):
        read_test(archive)
    assert list(private_tmp.iterdir()) == []          # nothing unpacked, nothing left


@pytest.mark.parametrize("reader", [read_test, read_mme])
def test_a_zip_bomb_is_caught(tmp_path, monkeypatch, reader):
    # 50 MB of zeros pack into 50 kB; with the limit lowered they are a bomb
    monkeypatch.setattr(common, "MAX_FILE_BYTES", 2**20)
    archive = tmp_path / "bomb.zip"
    member = "v10146.093" if reader is read_test else "Channel/T1.001"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        if reader is read_test:
            zf.write(DATA / "v10146.EV5", "v10146.EV5")
        else:
            zf.writestr("T1.mme", "Data format edition number :1.6\n")
        zf.writestr(member, b"0" * 50_000_000)
    assert archive.stat().st_size < 200_000
    with raises(f"bomb.zip!{member}: is larger than"):           # its stored size
        reader(archive)
    patch_headers(archive, member, size=1000)                     # a stored size that lies
    with raises(f"bomb.zip!{member}: .*(Bad CRC-32|larger than)"):
        reader(archive)


def test_the_table_of_contents_is_bounded(tmp_path, monkeypatch):
    archive = nhtsa_zip(tmp_path / "t.zip")
    monkeypatch.setattr(common, "MAX_ZIP_DIRECTORY_BYTES", 64)
    with raises("its table of contents is .* more than", archive):
        read_test(archive)
    with raises("its table of contents"):
        read_mme(archive)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """The temporary folder archives are unpacked in, inside this test's own folder."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.mark.parametrize("names", [["../v10146.EV5", "../v10146.093"],
                                   ["/tmp/v10146.EV5", "..\\..\\v10146.093"],
                                   ["a/../../v10146.EV5", "C:/v10146.093"]])
def test_members_outside_the_archive_folder_are_ignored(tmp_path, private_tmp, names):
    archive = tmp_path / "evil.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for name, source in zip(names, ("v10146.EV5", "v10146.093")):
            zf.writestr(zipfile.ZipInfo(name), (DATA / source).read_bytes())
    with raises("holds neither an ISO-MME test .* member\\(s\\) with absolute paths", archive):
        read_test(archive)
    with raises("holds no .mme file", archive):
        read_mme(archive)
    # beside a test, such members are left where they are: in the archive
    with zipfile.ZipFile(archive, "a") as zf:
        zf.write(DATA / "v10146.EV5", "v10146/v10146.EV5")
        zf.write(DATA / "v10146.093", "v10146/v10146.093")
        zf.writestr(zipfile.ZipInfo("v10146/../../../v10146.094"), b"0 0\n")
    assert read_test(archive)[0].channel.code == "093"
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "evil.zip", "tmp"]


def test_damaged_archives_name_the_archive(tmp_path):
    good = nhtsa_zip(tmp_path / "good.zip")
    data = good.read_bytes()
    cases = {
        "truncated.zip": data[:len(data) // 2],                 # no table of contents
        "garbage.zip": b"PK\x05\x06" + b"\xff" * 18,            # an end record only
        "empty.zip": b"",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        for reader in (read_test, read_mme):
            with raises("is not a readable zip archive", tmp_path / name):
                reader(tmp_path / name)


def corrupt_member(path, name):
    """Overwrite the middle of a member's compressed stream."""
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(name)
    data = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    mid = start + info.compress_size // 2
    data[mid:mid + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("edit, match", [
    (lambda p, n: corrupt_member(p, n), "cannot be read from the archive"),
    (lambda p, n: patch_headers(p, n, method=99), "cannot be read from the archive"),
    (lambda p, n: patch_headers(p, n, flags=1), "cannot be read from the archive .*encrypted"),
])
@pytest.mark.parametrize("kind", ["nhtsa", "mme"])
def test_a_damaged_member_names_archive_and_member(tmp_path, edit, match, kind):
    if kind == "nhtsa":
        archive, member, reader = nhtsa_zip(tmp_path / "t.zip"), "v10146/v10146.093", read_test
    else:
        archive = write_mme(datasets.nhtsa_10146(93), tmp_path / "t.zip")
        member, reader = "Channel/t.001", read_mme
    edit(archive, member)
    with raises(match, f"t.zip!{member}"):
        reader(archive)


# ---- values no crash test produces -------------------------------------------------

@pytest.mark.parametrize("value, match", [
    ("1e300", "acceleration 1e\\+300 g .* beyond ±1e\\+06 m/s²"),
    ("1e308", "acceleration 1e\\+308 g"),           # in m/s² it would overflow to inf
    ("-2e5", "acceleration -200000 g"),             # 2 million m/s²
    ("1e999", "beyond the range of floating-point numbers"),
])
def test_absurd_accelerations(tmp_path, value, match):
    accel = [0.0, -1.0, value, -1.0, 0.0]
    f = csv_file(tmp_path / "pulse.csv", accel=accel)
    with raises(match, f, 4):
        read_csv(f)
    channel = tmp_path / "v00001.001"
    channel.write_text("".join(f"{i * 1e-4:.6f}\t{a}\n" for i, a in enumerate(accel)))
    with raises(match, channel, 3):
        read_nhtsa(channel)
    assert read_csv(csv_file(tmp_path / "ok.csv", accel=[0.0, -9e4, 0.0])).time.size == 3


@pytest.mark.parametrize("t0, step, match, line", [
    (1e300, 1e-3, "time 1e\\+300 s is beyond ±10000 s", 2),
    (0.0, 1e300, "time 1e\\+300 s is beyond", 3),
    (2e4, 1e-3, "time 20000 s is beyond", 2),
    (0.0, 1e-12, "the sample interval is 1e-12 s, below 1e-09 s", 3),
])
def test_absurd_times(tmp_path, t0, step, match, line):
    f = tmp_path / "pulse.csv"
    f.write_text("time,acceleration\n" + "".join(f"{t0 + i * step!r},0\n" for i in range(4)))
    with raises(match, f, line):
        read_csv(f)


MME_HEADER = """Data format edition number  :1.6
Channel code                :10VEHC000000ACX0
Unit                        :g
Sampling interval           :1e-4
Time of first sample        :0
Number of samples           :4
"""


@pytest.mark.parametrize("old, new, match, line", [
    (":1e-4", ":1e300", "'Sampling interval' is 1e\\+300 s, outside", 4),
    (":1e-4", ":1e-15", "'Sampling interval' is 1e-15 s, outside", 4),
    ("sample        :0", "sample        :1e300", "time 1e\\+300 s is beyond", 5),
    ("sample        :0", "sample        :9999.9999", "end at t = 10000 s, beyond", 6),
])
def test_absurd_mme_time_base(tmp_path, old, new, match, line):
    root = tmp_path / "T1"
    (root / "Channel").mkdir(parents=True)
    (root / "T1.mme").write_text("Data format edition number  :1.6\n")
    f = root / "Channel" / "T1.001"
    f.write_text(MME_HEADER.replace(old, new) + "0\n-1\n-1\n0\n")
    with raises(match, f, line):
        read_mme(root)
    f.write_text(MME_HEADER + "0\n-1e300\n-1\n0\n")
    with raises("acceleration -1e\\+300 g", f, 8):
        read_mme(root)


@pytest.mark.parametrize("key, value, match", [
    ("Velocity test object 1", "1e300 km/h",
     "'Velocity test object 1' 2.77778e\\+299 m/s is beyond 100"),
    ("Velocity test object 1", "500 km/h", "'Velocity test object 1' 138.889 m/s is beyond 100"),
    ("Mass test object 1", "1e300", "'Mass test object 1' 1e\\+300 kg is beyond 100000 kg"),
])
def test_absurd_mme_speed_and_mass(tmp_path, key, value, match):
    out = write_mme(Pulse([0.0, 1e-4, 2e-4], [0.0, -1.0, 0.0]), tmp_path / "T1")
    (out / "T1.mme").write_text(f"Data format edition number  :1.6\n{key:<28}:{value}\n")
    with raises(match, out / "T1.mme", 2):
        read_mme(out)


@pytest.mark.parametrize("lineno, old, new, match", [
    (5, "|57.09|", "|1e300|", "closing speed \\(field 15\\) 1e\\+300 km/h is beyond 360 km/h"),
    (7, "|1719|", "|1e300|", "test weight \\(field 11\\) 1e\\+300 kg is beyond"),
])
def test_absurd_nhtsa_spec_values(tmp_path, lineno, old, new, match):
    folder = copy_nhtsa(tmp_path / "v10146")
    spec = folder / "v10146.EV5"
    lines = spec.read_text().splitlines(keepends=True)
    assert old in lines[lineno - 1]
    lines[lineno - 1] = lines[lineno - 1].replace(old, new)
    spec.write_text("".join(lines))
    with raises(match, spec, lineno):
        read_nhtsa(folder, 93)


# ---- numbers as files write them, not as Python reads them ------------------------------

@pytest.mark.parametrize("text", ["-1_0", "1_000.5", "\u0661\u0662", " infinity"])
def test_numbers_are_plain_decimals(tmp_path, text):
    f = csv_file(tmp_path / "pulse.csv", accel=[0.0, text, 0.0])
    with raises("is not a number|not finite", f, 3):
        read_csv(f)
    channel = tmp_path / "v00001.001"
    channel.write_text(f"0.0000\t0\n0.0001\t{text}\n0.0002\t0\n")
    with raises("is not a number|not finite", channel, 2):
        read_nhtsa(channel)


def test_integers_in_a_spec_are_plain_decimals(tmp_path):
    folder = copy_nhtsa(tmp_path / "v10146")
    spec = folder / "v10146.EV5"
    lines = spec.read_text().splitlines(keepends=True)
    lines[112] = lines[112].replace("1|93|", "1|9_3|", 1)
    spec.write_text("".join(lines))
    with raises("curve number '9_3' is not an integer", spec, 113):
        read_nhtsa(folder, 93)


# ---- upper-case file names ----------------------------------------------------------

def test_upper_case_nhtsa_names(tmp_path):
    folder = copy_nhtsa(tmp_path / "V10146", curves=(93, 94),
                        case=lambda n: n.upper().replace("EV5", "Ev5"))
    assert sorted(p.name for p in folder.iterdir()) == ["V10146.093", "V10146.094", "V10146.Ev5"]
    for source in (folder, folder / "V10146.Ev5", folder / "V10146.093"):
        pulse = read_test(source)[0]
        assert pulse.channel.code == "093" and pulse.mass == 1719.0, source
    assert read_nhtsa(folder, average=True).channel.code == "093+094"
    archive = nhtsa_zip(tmp_path / "V10146.ZIP", {"V10146/V10146.EV5": "v10146.EV5",
                                                   "V10146/V10146.093": "v10146.093"})
    assert read_test(archive)[0].mass == 1719.0


def test_upper_case_mme_names(tmp_path):
    out = write_mme(datasets.nhtsa_10146(93), tmp_path / "T1")
    (out / "Channel" / "T1.chn").rename(out / "Channel" / "T1.CHN")
    (out / "Channel").rename(out / "CHANNEL")
    (out / "T1.mme").rename(out / "T1.MME")
    for source in (out, out / "T1.MME", out / "CHANNEL" / "T1.001", tmp_path):
        assert read_test(source)[0].channel.code == "10VEHC000000ACXD", source


# ---- line numbers and file names in errors --------------------------------------------

def test_a_dropped_sample_is_reported_at_its_line(tmp_path):
    folder = copy_nhtsa(tmp_path / "v10146")
    f = folder / "v10146.093"
    lines = f.read_text().splitlines(keepends=True)
    del lines[2000]                                   # the sample of line 2001
    f.write_text("".join(lines))
    for read in (lambda: read_nhtsa(folder, 93), lambda: read_nhtsa(f)):
        with raises("not uniformly sampled: t = 0.1501 s follows t = 0.1499 s", f, 2001):
            read()
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(f, bare)
    with raises("not uniformly sampled", bare / f.name, 2001):
        read_nhtsa(bare / f.name)


def test_a_dropped_csv_sample_is_reported_at_its_line(tmp_path):
    t = np.delete(np.arange(5000) * 1e-4, 3000)
    f = tmp_path / "pulse.csv"
    f.write_text("time,acceleration\n" + "".join(f"{ti:.6f},0\n" for ti in t))
    with raises("not uniformly sampled", f, 3002):        # the sample after the gap
        read_csv(f)


def test_a_short_file_s_errors_name_the_file(tmp_path):
    f = csv_file(tmp_path / "four.csv", accel=[0.0, -1.0, -2.0, -1.0], step=1e-4, t0=-3e-4)
    pulse = read_csv(f, v0=10.0, mass=1000.0)
    assert len(pulse) == 4
    with raises("trim .* leaves 1 sample", f):
        prepare_test(pulse)
    one = csv_file(tmp_path / "one.csv", accel=[0.0])
    with raises("holds 1 sample", one):
        read_csv(one)


@pytest.mark.parametrize("block", [1, 5, 17, 2**22])
@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_line_numbers_do_not_depend_on_how_a_file_is_split(tmp_path, monkeypatch, block, newline):
    monkeypatch.setattr(common, "_BLOCK", block)
    rows = ["# comment", "time,acceleration", "", "0.000,0", "  ", "0.001,-1", "0.002,x"]
    f = tmp_path / "pulse.csv"
    f.write_bytes(newline.join(rows).encode())
    with raises("acceleration 'x' is not a number", f, 7):
        read_csv(f)
    f.write_bytes((newline.join(rows[:-1]) + newline * 3).encode())
    np.testing.assert_allclose(read_csv(f).acceleration_g, [0.0, -1.0])
