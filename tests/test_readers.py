"""Tests of the data readers: NHTSA EV5, ISO-MME (read and write) and CSV.

Malformed inputs are written by the tests themselves into ``tmp_path``; every
one must raise `CrashDataError` naming the file and, where there is one, the
line.
"""

import dataclasses
import os
import shutil
import stat
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from crashctl import datasets
from crashctl.errors import CrashDataError
from crashctl.io import read_csv, read_mme, read_nhtsa, write_mme
from crashctl.pulse import ChannelInfo, Pulse
from crashctl.units import G0

DATA = datasets.path()
CURVES = (93, 94, 95, 99, 100)


def copy_nhtsa(folder, curves=CURVES, spec=True):
    """Copy test 10146 (the spec and the given channel files) into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    if spec:
        shutil.copy(DATA / "v10146.EV5", folder)
    for c in curves:
        shutil.copy(DATA / f"v10146.{c:03d}", folder)
    return folder


def raw_channel(curve=93):
    data = np.loadtxt(DATA / f"v10146.{curve:03d}")
    return data[:, 0], data[:, 1]


def lines_of(path):
    return Path(path).read_text().splitlines(keepends=True)


def expect_error(match, path=None, line=None):
    """pytest.raises for CrashDataError; afterwards check .path and .line."""
    class _Check:
        def __enter__(self):
            self.ctx = pytest.raises(CrashDataError, match=match)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self.ctx.__exit__(*exc)
            err = self.info.value
            if path is not None:
                assert Path(err.path).name == Path(path).name or str(path) in str(err.path), err
                assert Path(path).name in str(err)
            if line is not None:
                assert err.line == line, str(err)
                assert f"line {line}" in str(err)
            return handled
    return _Check()


# ---- NHTSA: reading -------------------------------------------------------------

def test_nhtsa_folder_default_is_first_primary_crossmember():
    p = read_nhtsa(DATA)
    t, g = raw_channel(93)
    assert p.channel.code == "093" and p.channel.status == "P"
    assert p.channel.name == "LEFT REAR SEAT CROSSMEMBER X"
    assert p.channel.unit == "G'S" and p.channel.location == "FLLR" and p.channel.axis == "XG"
    assert p.channel.test == "10146" and p.channel.filter_class is None
    np.testing.assert_allclose(p.time, t)
    np.testing.assert_allclose(p.acceleration, g * G0)
    assert p.v0 == pytest.approx(57.09 / 3.6) and p.mass == 1719.0
    assert p.dt == pytest.approx(1e-4) and len(p) == 3500
    assert Path(p.source).name == "v10146.093"


def test_nhtsa_spec_file_and_channel_file_paths():
    by_spec = read_nhtsa(DATA / "v10146.EV5", 94)
    by_file = read_nhtsa(DATA / "v10146.094")
    assert by_spec.channel == by_file.channel and by_file.channel.code == "094"
    np.testing.assert_array_equal(by_spec.acceleration, by_file.acceleration)
    assert by_file.v0 == pytest.approx(57.09 / 3.6) and by_file.mass == 1719.0


@pytest.mark.parametrize("channel, code", [
    (100, "100"), ("093", "093"), ("99", "099"), ("engine", "095"),
    ("right rear seat crossmember x", "094"),       # also matches 100 (XR): lowest wins
    ([100, 99], "099"),
])
def test_nhtsa_channel_selection(channel, code):
    assert read_nhtsa(DATA, channel).channel.code == code


def test_nhtsa_average():
    mean = read_nhtsa(DATA, average=True)
    assert mean.channel.code == "093+094"
    expected = (raw_channel(93)[1] + raw_channel(94)[1]) / 2 * G0
    np.testing.assert_allclose(mean.acceleration, expected)
    four = read_nhtsa(DATA, "crossmember x", average=True)
    assert four.channel.code == "093+094+099+100"
    assert "mean of 4 channels" in four.channel.history[-1]


def test_nhtsa_default_falls_back_to_redundant(tmp_path):
    folder = copy_nhtsa(tmp_path / "t", curves=(95, 99, 100))
    p = read_nhtsa(folder)
    assert p.channel.code == "099" and p.channel.status == "R"


def test_nhtsa_user_values_override_spec():
    p = read_nhtsa(DATA, v0=15.0, mass="1.8 t")
    assert p.v0 == 15.0 and p.mass == pytest.approx(1800.0)


def test_nhtsa_tsv_download_with_header(tmp_path):
    folder = copy_nhtsa(tmp_path / "t", curves=())
    text = (DATA / "v10146.093").read_text()
    (folder / "v10146tsv.093").write_text("Time (sec)\tLEFT REAR SEAT CROSSMEMBER X (G's)\n" + text)
    p = read_nhtsa(folder, 93)
    assert p.channel.code == "093" and p.mass == 1719.0
    np.testing.assert_allclose(p.acceleration, raw_channel(93)[1] * G0)


def test_nhtsa_bare_channel_file(tmp_path):
    f = tmp_path / "v10146.093"
    shutil.copy(DATA / "v10146.093", f)
    p = read_nhtsa(f)
    assert p.v0 is None and p.mass is None and p.channel.unit == "g"
    np.testing.assert_allclose(p.acceleration, raw_channel(93)[1] * G0)
    q = read_nhtsa(f, v0=15.86, mass=1719, unit="m/s**2")
    np.testing.assert_allclose(q.acceleration, raw_channel(93)[1])
    assert q.v0 == 15.86 and q.mass == 1719.0
    # a folder without spec needs the curve number
    assert read_nhtsa(tmp_path, 93).channel.code == "093"
    with expect_error("must be given by curve number"):
        read_nhtsa(tmp_path)
    with expect_error("cannot be looked up by description"):
        read_nhtsa(tmp_path, "crossmember")


def test_nhtsa_channel_file_and_channel_argument():
    assert read_nhtsa(DATA / "v10146.094", "094").channel.code == "094"
    with expect_error("is channel 094, but channel=93 was asked for", "v10146.094"):
        read_nhtsa(DATA / "v10146.094", 93)
    with expect_error("is channel 094, but channel='engine' was asked for"):
        read_nhtsa(DATA / "v10146.094", "engine")


def test_nhtsa_unit_must_agree_with_spec():
    assert read_nhtsa(DATA, 93, unit="g").channel.unit == "G'S"
    with expect_error("contradicts the spec", "v10146.EV5", 113):
        read_nhtsa(DATA, 93, unit="m/s2")


# ---- NHTSA: malformed input -----------------------------------------------------

@pytest.fixture
def test10146(tmp_path):
    return copy_nhtsa(tmp_path / "v10146")


def edit_line(path, lineno, new):
    lines = lines_of(path)
    lines[lineno - 1] = new
    Path(path).write_text("".join(lines))


def test_nhtsa_missing_file(tmp_path):
    with expect_error("no such file") as info:
        read_nhtsa(tmp_path / "v99999.EV5")
    assert isinstance(info.value, FileNotFoundError) and "v99999.EV5" in str(info.value)


def test_nhtsa_truncated_channel(test10146):
    f = test10146 / "v10146.093"
    f.write_text("".join(lines_of(f)[:1200]))
    with expect_error(r"holds 1200 samples but the spec .* declares 3500 .*truncated", f, 1200):
        read_nhtsa(test10146, 93)


def test_nhtsa_truncated_mid_line(test10146):
    f = test10146 / "v10146.093"
    f.write_text("".join(lines_of(f)[:2000]) + "0.150000")
    with expect_error(r"expected 2 columns.*truncated", f, 2001):
        read_nhtsa(test10146, 93)


@pytest.mark.parametrize("lineno, new, match", [
    (10, "-0.049100\t0.1x3\n", "value '0.1x3' is not a number"),
    (20, "-0.048100\tnan\n", "not finite"),
    (30, "-0.048200\t0.1\n", "time does not increase"),
    (40, "-0.046130\t0.2\n", "not uniformly sampled"),
    (50, "-0.045100\t0.2\t7\n", "expected 2 columns"),
    (60, "-0.044100,0.2\n", "expected 2 columns"),
])
def test_nhtsa_bad_channel_line(test10146, lineno, new, match):
    f = test10146 / "v10146.093"
    edit_line(f, lineno, new)
    with expect_error(match, f, lineno):
        read_nhtsa(test10146, 93)
    # the same file read bare, without its spec
    bare = test10146.parent / "bare"
    bare.mkdir()
    shutil.copy(f, bare)
    with expect_error(match, f, lineno):
        read_nhtsa(bare / f.name)


def test_nhtsa_time_step_disagrees_with_spec(test10146):
    f = test10146 / "v10146.093"
    t, g = raw_channel(93)
    f.write_text("".join(f"{2 * ti:.6f}\t{gi:.6f}\n" for ti, gi in zip(t, g)))
    with expect_error("differs from the spec's 100 µs", f):
        read_nhtsa(test10146, 93)


@pytest.mark.parametrize("channel, match", [
    (999, "channel 999 is not in the INSTRUMENTATION section"),
    (1, r"listed in the spec but its file v10146.001 is not"),
    ("no such sensor", "no channel description contains 'no such sensor'"),
    ("driver head", r"\(9 in the spec, none of them on disk\)"),
])
def test_nhtsa_channel_not_found(channel, match):
    with expect_error(match, "v10146.EV5") as info:
        read_nhtsa(DATA, channel)
    assert "093 (LEFT REAR SEAT CROSSMEMBER X)" in str(info.value)   # lists what is there


def test_nhtsa_no_default_channel(tmp_path):
    folder = copy_nhtsa(tmp_path / "t", curves=(95,))
    with expect_error("no rear-seat, crossmember or CG X accelerometer.*095", "v10146.EV5"):
        read_nhtsa(folder)


def test_nhtsa_channel_not_an_acceleration(test10146):
    shutil.copy(test10146 / "v10146.093", test10146 / "v10146.007")
    with expect_error(r"007 \(DRIVER NECK FX\) is in 'NWT', not an acceleration", "v10146.EV5", 27):
        read_nhtsa(test10146, 7)


def test_nhtsa_unknown_units(test10146):
    spec = test10146 / "v10146.EV5"
    line = lines_of(spec)[112]
    edit_line(spec, 113, line.replace("|G'S|", "|FURLONGS|"))
    with expect_error("is in 'FURLONGS', not an acceleration", spec, 113):
        read_nhtsa(test10146, 93)
    edit_line(spec, 113, line.replace("|SEC|", "|FORTNIGHT|"))
    with expect_error("unknown x unit", spec, 113):
        read_nhtsa(test10146, 93)
    with expect_error(r"unknown acceleration unit 'furlongs' \(unit=\)"):
        read_nhtsa(test10146 / "v10146.093", unit="furlongs")      # with the spec beside
    bare = test10146.parent / "bare"
    bare.mkdir()
    shutil.copy(test10146 / "v10146.093", bare)
    with expect_error(r"unknown acceleration unit 'furlongs' \(unit=\)"):
        read_nhtsa(bare / "v10146.093", unit="furlongs")           # without


@pytest.mark.parametrize("lineno, edit, match", [
    (113, lambda s: "|".join(s.split("|")[:12]) + "\n", "INSTRUMENTATION row has 12 fields"),
    (113, lambda s: s.replace("1|93|", "1|9x3|"), "curve number '9x3' is not an integer"),
    (113, lambda s: s.replace("|-500|2999|", "|-500|2999.5|"), "last point"),
    (5, lambda s: s.replace("|57.09|", "|fast|"), "closing speed .*'fast' is not a number"),
    (5, lambda s: "V5|NCAP\n", "TEST row has 2 fields"),
    (7, lambda s: s.replace("|1719|", "|heavy|"), "test weight .*'heavy'"),
    (3, lambda s: "garbage line\n", "data before the first '----- SECTION -----' line"),
])
def test_nhtsa_malformed_spec(test10146, lineno, edit, match):
    spec = test10146 / "v10146.EV5"
    edit_line(spec, lineno, edit(lines_of(spec)[lineno - 1]))
    with expect_error(match, spec, lineno):
        read_nhtsa(test10146, 93)


def test_nhtsa_spec_without_sections(test10146):
    spec = test10146 / "v10146.EV5"
    full = lines_of(spec)
    spec.write_text("".join(full[:19]))
    with expect_error("no '----- INSTRUMENTATION -----' section", spec):
        read_nhtsa(test10146, 93)
    spec.write_text("".join(full[:20]))
    with expect_error("the INSTRUMENTATION section is empty", spec):
        read_nhtsa(test10146, 93)
    spec.write_text("hello|world\n")
    with expect_error("data before the first '----- SECTION -----' line", spec, 1):
        read_nhtsa(test10146, 93)


@pytest.mark.parametrize("content", [b"\x00\x01\x02binary", b"\xff\xfe\x81 bad utf-8 \x9d\n",
                                     b"", b"\n\n"])
def test_nhtsa_undecodable_or_empty(tmp_path, content):
    f = tmp_path / "v10146.093"
    f.write_bytes(content)
    with pytest.raises(CrashDataError, match="v10146.093"):
        read_nhtsa(f)


def test_nhtsa_wrong_format(tmp_path):
    csv = tmp_path / "pulse.csv"
    csv.write_text("time,acceleration\n0.0,1.0\n0.001,2.0\n")
    with expect_error("expected 2 columns", csv, 2):
        read_nhtsa(csv)
    mme = write_mme(Pulse([0.0, 1e-4], [0.0, 1.0]), tmp_path / "mme")
    with expect_error("no .EV5 specification"):
        read_nhtsa(mme)
    two = copy_nhtsa(tmp_path / "two", curves=())
    shutil.copy(two / "v10146.EV5", two / "v10147.EV5")
    with expect_error("holds 2 EV5 specifications"):
        read_nhtsa(two)


def test_nhtsa_average_needs_one_time_base(test10146):
    f = test10146 / "v10146.094"
    t, g = raw_channel(94)
    f.write_text("".join(f"{ti + 1e-4:.6f}\t{gi:.6f}\n" for ti, gi in zip(t, g)))
    with pytest.raises(CrashDataError, match="differs from the spec's first point"):
        read_nhtsa(test10146, [93, 94], average=True)


# ---- ISO-MME: round trip through the writer --------------------------------------

@pytest.fixture
def prepared():
    return datasets.nhtsa_10146(93)


@pytest.mark.parametrize("target", ["T10146", "T10146.zip"])
def test_mme_round_trip(tmp_path, prepared, target):
    out = write_mme(prepared, tmp_path / target)
    assert out == tmp_path / target and out.exists()
    back = read_mme(out)
    np.testing.assert_allclose(back.time, prepared.time, atol=1e-12)
    np.testing.assert_allclose(back.acceleration, prepared.acceleration, rtol=1e-9, atol=1e-9)
    assert back.v0 == pytest.approx(prepared.v0, rel=1e-9)
    assert back.mass == pytest.approx(1719.0)
    assert back.channel.code == "10VEHC000000ACXD" and back.channel.filter_class == 60.0
    assert back.channel.name == "LEFT REAR SEAT CROSSMEMBER X" and back.channel.unit == "g"
    assert back.channel.test == "T10146"
    assert back.metrics.max_crush == pytest.approx(prepared.metrics.max_crush, rel=1e-9)
    # no temporary files left next to the target
    assert sorted(p.name for p in tmp_path.iterdir()) == [target]


def test_mme_written_layout(tmp_path, prepared):
    out = write_mme(prepared, tmp_path / "T1", unit="m/s**2")
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == [
        "Channel", "Channel/T1.001", "Channel/T1.chn", "T1.mme"]
    mme = (out / "T1.mme").read_text().splitlines()
    assert mme[0] == "Data format edition number  :1.6"          # ISO/TS 13499, no 'Data format'
    assert not any(line.startswith(("Data format ", "Impact velocity")) for line in mme[1:])
    assert f"Velocity test object 1      :{prepared.v0:.10g}" in mme   # m/s
    assert "Mass test object 1          :1719" in mme
    chn = (out / "Channel" / "T1.001").read_text().splitlines()
    assert "Unit                        :m/s**2" in chn
    assert "Number of samples           :3000" in chn
    values = [ln for ln in chn if ":" not in ln]
    assert len(values) == 3000 and float(values[0]) == pytest.approx(prepared.acceleration[0])
    with zipfile.ZipFile(write_mme(prepared, tmp_path / "T1.zip")) as zf:
        assert sorted(zf.namelist()) == ["Channel/T1.001", "Channel/T1.chn", "T1.mme"]


def test_mme_several_channels_and_selection(tmp_path):
    pulses = [datasets.nhtsa_10146(c) for c in (93, 94)]
    pulses = [dataclasses.replace(p, channel=p.channel.replace(code=code))
              for p, code in zip(pulses, ["10CRSM0000LEACXD", "10CRSM0000RIACXD"])]
    out = write_mme(pulses, tmp_path / "two.zip")
    assert read_mme(out, "10CRSM0000RIACXD").channel.name.startswith("RIGHT")
    assert read_mme(out, "10crsm0000ri").channel.code == "10CRSM0000RIACXD"
    assert read_mme(out, "left rear").channel.code == "10CRSM0000LEACXD"
    assert read_mme(out, 2).channel.code == "10CRSM0000RIACXD"
    assert read_mme(out).channel.code == "10CRSM0000LEACXD"        # crossmember X by default


def test_mme_write_is_atomic(tmp_path, prepared):
    out = write_mme(prepared, tmp_path / "T1")
    before = (out / "Channel" / "T1.001").read_bytes()
    with pytest.raises(FileExistsError):
        write_mme(prepared.with_v0(1.0), out)
    assert (out / "Channel" / "T1.001").read_bytes() == before
    uneven = Pulse([0.0, 1e-4, 3e-4], [0.0, 1.0, 0.0])
    for target in ("T2", "T2.zip", "T1"):
        with pytest.raises(ValueError, match="not uniformly sampled"):
            write_mme([prepared, uneven], tmp_path / target, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["T1"]     # nothing partial
    assert (out / "Channel" / "T1.001").read_bytes() == before
    write_mme(prepared.with_v0(1.0), out, overwrite=True)
    assert read_mme(out).v0 == pytest.approx(1.0)
    with pytest.raises(ValueError, match="16 letters"):
        write_mme(prepared, tmp_path / "T3", code="SHORT")
    with pytest.raises(ValueError, match="unit must be"):
        write_mme(prepared, tmp_path / "T3", unit="ft/s2")


def files_of(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def fail_writing(monkeypatch, suffix, action):
    """Make Path.write_text run `action` instead of writing a file ending in `suffix`."""
    real = Path.write_text

    def write_text(self, *args, **kwargs):
        if self.suffix == suffix:
            return action()
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", write_text)


@pytest.mark.parametrize("error", [OSError, KeyboardInterrupt])
def test_mme_interrupted_write_keeps_old_test(tmp_path, prepared, monkeypatch, error):
    out = write_mme(prepared, tmp_path / "T1")
    before = files_of(out)

    def fail():
        raise error("disk full")

    fail_writing(monkeypatch, ".001", fail)
    with pytest.raises(error):
        write_mme(prepared.with_v0(1.0), out, overwrite=True)
    monkeypatch.undo()
    assert files_of(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["T1"]


def test_mme_keeps_files_saved_into_the_target_meanwhile(tmp_path, prepared, monkeypatch):
    target = tmp_path / "T1"
    target.mkdir()                  # empty, so it may be written without overwrite=True
    real = Path.write_text

    def save_notes():
        real(target / "notes.md", "my notes")

    fail_writing(monkeypatch, ".chn", save_notes)
    with pytest.raises(FileExistsError, match="changed while"):
        write_mme(prepared, target)
    monkeypatch.undo()
    assert files_of(target) == {"notes.md": b"my notes"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["T1"]


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX permission bits")
def test_mme_output_gets_normal_permissions(tmp_path, prepared):
    old = os.umask(0o022)
    try:
        folder = write_mme(prepared, tmp_path / "T1")
        archive = write_mme(prepared, tmp_path / "T1.zip")
    finally:
        os.umask(old)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o755
    assert stat.S_IMODE((folder / "Channel").stat().st_mode) == 0o755
    assert stat.S_IMODE((folder / "T1.mme").stat().st_mode) == 0o644
    assert stat.S_IMODE(archive.stat().st_mode) == 0o644


# ---- ISO-MME: a hand-written layout (independent of the writer) ------------------

MME = """Data format                 :ISO-MME
Version                     :1.6
Test number                 :HW01
Test object                 :Vehicle
Name of test object 1       :Sedan
Velocity test object 1      :NOVALUE
Mass test object 1          :1250 kg
Impact velocity             :{velocity}
Comments                    :hand-written
"""

CHN = """Instrumentation standard    :SAE J211
Number of channels          :3
Name of channel 001         :10VEHC000000ACXC / Vehicle CG acceleration X
Name of channel 002         :10BARR000000FOX0 / Barrier force X
Name of channel 003         :10TIME000000TI00 / Time
"""

ACC_HEADER = """Data format edition number  :1.6
Channel code                :10VEHC000000ACXC
Name of the channel         :Vehicle CG acceleration X
Laboratory channel code     :NOVALUE
Location                    :VEHC
Direction                   :X
Dimension                   :AC
Unit                        :m/s**2
Sampling interval           :0.0005
Time of first sample        :-0.001
Number of samples           :8
Channel frequency class     :NOVALUE
"""
ACC_VALUES = [0.0, 0.0, -10.0, -50.0, -80.0, -50.0, -10.0, 0.0]

FORCE = """Channel code                :10BARR000000FOX0
Name of the channel         :Barrier force X
Dimension                   :FO
Unit                        :N
Sampling interval           :0.0005
Time of first sample        :-0.001
Number of samples           :3
1.0
2.0
3.0
"""


def write_hand_layout(root, velocity="54", acc_header=ACC_HEADER, values=ACC_VALUES,
                      mme=MME, chn=CHN):
    (root / "Channel").mkdir(parents=True)
    (root / "HW01.mme").write_text(mme.format(velocity=velocity))
    (root / "Channel" / "HW01.chn").write_text(chn)
    (root / "Channel" / "HW01.001").write_text(acc_header + "".join(f"{v:.6E}\n" for v in values))
    (root / "Channel" / "HW01.002").write_text(FORCE)
    (root / "Channel" / "HW01.003").write_text("Channel code :10TIME000000TI00\nUnit :s\n"
                                               "Number of samples :8\n"
                                               + "".join(f"{-0.001 + 5e-4 * i}\n" for i in range(8)))
    return root


def test_mme_hand_written_folder(tmp_path):
    root = write_hand_layout(tmp_path / "HW01")
    p = read_mme(root)
    np.testing.assert_allclose(p.time, -0.001 + 0.0005 * np.arange(8))
    np.testing.assert_allclose(p.acceleration, ACC_VALUES)       # m/s**2: no conversion
    assert p.v0 == pytest.approx(54 / 3.6) and p.mass == 1250.0  # km/h by default
    assert p.channel.filter_class == 180.0                       # from code letter C
    assert p.channel.unit == "m/s**2" and p.channel.location == "VEHC"
    assert p.channel.test == "HW01" and Path(p.source).name == "HW01.001"
    for sel in ("10VEHC000000ACXC", "10VEHC", "cg acceleration", 1):
        assert read_mme(root / "HW01.mme", sel).channel.code == "10VEHC000000ACXC"


@pytest.mark.parametrize("velocity, v0", [("15 m/s", 15.0), ("54 km/h", 15.0), ("54kmh", 15.0),
                                          ("NOVALUE", None)])
def test_mme_impact_velocity_units(tmp_path, velocity, v0):
    p = read_mme(write_hand_layout(tmp_path / "HW01", velocity=velocity))
    assert p.v0 == (None if v0 is None else pytest.approx(v0))


def test_mme_hand_written_zip_with_top_folder(tmp_path):
    root = write_hand_layout(tmp_path / "src" / "HW01")
    archive = tmp_path / "HW01.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for f in root.rglob("*"):
            if f.is_file():
                member = "HW01/" + f.relative_to(root).as_posix()
                if f.suffix == ".chn":       # names are matched case-insensitively
                    member = member.upper()
                zf.write(f, member)
    p = read_mme(archive, "10VEHC")
    np.testing.assert_allclose(p.acceleration, ACC_VALUES)
    assert p.source == f"{archive}!HW01/Channel/HW01.001"


def test_mme_explicit_time_channel(tmp_path):
    header = ACC_HEADER.replace("Sampling interval           :0.0005\n", "").replace(
        "Time of first sample        :-0.001\n",
        "Reference channel           :explicit\nReference channel name      :10TIME000000TI00\n")
    p = read_mme(write_hand_layout(tmp_path / "HW01", acc_header=header))
    np.testing.assert_allclose(p.time, -0.001 + 0.0005 * np.arange(8))


def test_mme_default_skips_occupant_channels(tmp_path):
    chn = CHN.replace("10BARR000000FOX0 / Barrier force X", "11HEADCG0000ACXA / Head CG X")
    root = write_hand_layout(tmp_path / "HW01", chn=chn.replace(
        "Name of channel 001         :10VEHC000000ACXC / Vehicle CG acceleration X\n", "")
        .replace(":3\n", ":2\n"))
    with expect_error("no vehicle CG X acceleration channel found; choose channel=.*Head CG X"):
        read_mme(root)


def test_mme_without_chn_scans_channel_files(tmp_path):
    root = write_hand_layout(tmp_path / "HW01")
    (root / "Channel" / "HW01.chn").unlink()
    assert read_mme(root, "cg acc").channel.code == "10VEHC000000ACXC"
    assert read_mme(root).channel.code == "10VEHC000000ACXC"
    with expect_error("not an acceleration", "HW01.002", 4):
        read_mme(root, "barrier")


@pytest.mark.parametrize("edit, match, line", [
    (lambda h: h.replace("Number of samples           :8\n", ""), "missing header key 'Number of samples'", None),
    (lambda h: h.replace(":0.0005", ":NOVALUE"), "'Sampling interval' has no value", 9),
    (lambda h: h.replace(":0.0005", ":half a ms"), "'Sampling interval' 'half a ms' is not a number", 9),
    (lambda h: h.replace(":0.0005", ":-0.0005"), "must be positive", 9),
    (lambda h: h.replace(":m/s**2", ":furlong/fortnight"), "unit 'furlong/fortnight'", 8),
    (lambda h: h.replace(":8\n", ":10\n"), r"holds 8 values but 'Number of samples' \(line 11\) is 10 .*truncated", 20),
    (lambda h: h.replace(":8\n", ":7\n"), "holds 8 values", 20),
    (lambda h: h.replace(":NOVALUE\n", ":sixty\n"), "'Channel frequency class' 'sixty'", 12),
    (lambda h: h.replace("Unit                        :m/s**2", "Unit m/s**2"), "neither a header line", 8),
])
def test_mme_malformed_channel_header(tmp_path, edit, match, line):
    root = write_hand_layout(tmp_path / "HW01", acc_header=edit(ACC_HEADER))
    with expect_error(match, root / "Channel" / "HW01.001", line):
        read_mme(root, 1)


@pytest.mark.parametrize("index, text, match", [
    (3, "-1O.0", "value '-1O.0' is not a number"), (4, "NaN", "not finite"),
    (5, "-80.0 -50.0", "is not a number"),
])
def test_mme_bad_values(tmp_path, index, text, match):
    values = [f"{v:.6E}" for v in ACC_VALUES]
    values[index] = text
    root = write_hand_layout(tmp_path / "HW01", values=[])
    f = root / "Channel" / "HW01.001"
    f.write_text(ACC_HEADER + "\n".join(values) + "\n")
    with expect_error(match, f, 12 + index + 1):
        read_mme(root)


def test_mme_not_an_acceleration_and_not_found(tmp_path):
    root = write_hand_layout(tmp_path / "HW01")
    with expect_error("unit 'N' \\(dimension FO\\) is not an acceleration", "HW01.002", 4):
        read_mme(root, "barrier")
    with expect_error(r"no channel matches 'head'; channels: 001 10VEHC000000ACXC", "HW01.chn"):
        read_mme(root, "head")
    with expect_error("no channel matches 7"):
        read_mme(root, 7)
    (root / "Channel" / "HW01.001").unlink()
    with expect_error("channel 001 is listed but its file Channel/HW01.001 is missing"):
        read_mme(root, 1)


@pytest.mark.parametrize("mme, chn, match, name, line", [
    (MME.replace("ISO-MME", "CSV"), CHN, "'Data format' is 'CSV', not ISO-MME", "HW01.mme", 1),
    (MME + "this line has no colon\n", CHN, "is not a header line", "HW01.mme", 10),
    (MME.replace(":{velocity}", ":fast"), CHN, "'Impact velocity'", "HW01.mme", 8),
    (MME.replace(":1250 kg", ":1250 parsecs"), CHN, "'Mass test object 1'.*unknown unit", "HW01.mme", 7),
    (MME, CHN.replace(":3\n", ":4\n"), "'Number of channels' is 4 but 3", "HW01.chn", 2),
])
def test_mme_malformed_test_files(tmp_path, mme, chn, match, name, line):
    root = write_hand_layout(tmp_path / "HW01", mme=mme, chn=chn)
    with expect_error(match, root / ("Channel/" if name.endswith(".chn") else "") / name, line):
        read_mme(root)


def test_mme_without_the_old_data_format_key(tmp_path):
    # the standard has no 'Data format' key, only tests crashctl wrote before had it
    root = write_hand_layout(tmp_path / "HW01",
                             mme=MME.replace("Data format                 :ISO-MME\n", ""))
    assert read_mme(root).v0 == pytest.approx(54 / 3.6)


def test_mme_wrong_or_missing_containers(tmp_path):
    with expect_error("no such file") as info:
        read_mme(tmp_path / "absent")
    assert isinstance(info.value, FileNotFoundError)
    (tmp_path / "empty").mkdir()
    with expect_error("holds no <test>.mme file"):
        read_mme(tmp_path / "empty")
    bad_zip = tmp_path / "bad.zip"
    bad_zip.write_bytes(b"PK\x03\x04 definitely not a zip")
    with expect_error("not a readable zip archive", bad_zip):
        read_mme(bad_zip)
    with zipfile.ZipFile(tmp_path / "nomme.zip", "w") as zf:
        zf.writestr("readme.txt", "hello")
    with expect_error("holds no .mme file"):
        read_mme(tmp_path / "nomme.zip")
    with expect_error("not an ISO-MME test"):
        read_mme(DATA / "v10146.093")
    root = write_hand_layout(tmp_path / "HW01")
    (root / "HW01.mme").write_bytes(b"\x00\x00\x00")
    with expect_error("binary content", root / "HW01.mme"):
        read_mme(root)


def test_mme_latin1_names(tmp_path):
    root = write_hand_layout(tmp_path / "HW01")
    f = root / "Channel" / "HW01.001"
    f.write_bytes(f.read_bytes().replace(b"Vehicle CG acceleration X", "Fahrzeug Schwerpunkt Beschl. X (ä)".encode("latin-1")))
    assert read_mme(root, 1).channel.name.endswith("(ä)")


# ---- CSV --------------------------------------------------------------------------

def write_csv(path, text):
    path.write_text(text)
    return path


def test_csv_named_columns(tmp_path):
    f = write_csv(tmp_path / "p.csv", "# exported pulse\ntime,acceleration\n"
                  "0.000,0.0\n0.001,-1.5\n0.002,-3.0\n0.003,0.0\n")
    p = read_csv(f, v0=10.0, mass=1000.0)
    np.testing.assert_allclose(p.acceleration_g, [0.0, -1.5, -3.0, 0.0])
    assert p.dt == pytest.approx(0.001) and p.v0 == 10.0 and p.mass == 1000.0
    assert p.channel.code == "acceleration" and p.channel.unit == "g"


@pytest.mark.parametrize("text, kwargs", [
    ("t_ms;a_si\n0;0\n1;-14.71\n2;-29.42\n", dict(time="t_ms", acceleration="a_si",
                                                  time_unit="ms", unit="m/s^2")),
    ("Time [s]\tAcceleration (m/s2)\n0.000\t0\n0.001\t-14.71\n0.002\t-29.42\n",
     dict(unit="m/s2")),
    ("a,b,c\n0.000,5,0\n0.001,5,-1.5\n0.002,5,-3.0\n", dict(time=0, acceleration=2)),
    ("0.000 0\n0.001 -1.5\n0.002 -3.0\n", dict(time=0, acceleration=1)),
    ("time,acceleration\r\n0.000,0\r\n0.001,-1.5\r\n0.002,-3.0\r\n", dict(unit="G'S")),
])
def test_csv_variants(tmp_path, text, kwargs):
    p = read_csv(write_csv(tmp_path / "p.txt", text), **kwargs)
    np.testing.assert_allclose(p.acceleration_g, [0.0, -1.5, -3.0], atol=1e-3)
    np.testing.assert_allclose(p.time, [0.0, 0.001, 0.002])


@pytest.mark.parametrize("text, kwargs, match, line", [
    ("time,accel\n0,0\n0.001,1\n", {}, r"no acceleration column 'acceleration'; the header has \['time', 'accel'\]", 1),
    ("time,acceleration\n0,0\n0.001,x\n", {}, "acceleration 'x' is not a number", 3),
    ("time,acceleration\n0,0\n0.001,nan\n", {}, "not finite", 3),
    ("time,acceleration\n0,0\n0.001\n", {}, r"row has 1 column.*truncated", 3),
    ("time,acceleration\n0,0\n0.002,1\n0.001,1\n", {}, "time does not increase", 4),
    ("time,acceleration\n0,0\n0.001,1\n0.002,1\n0.0035,1\n0.004,1\n", {}, "not uniformly sampled", 5),
    ("time,acceleration\n", {}, "holds no data rows", None),
    ("", {}, "holds no data rows", None),
    ("0,0\n0.001,1\n", {}, "has no header line", 1),
    ("time,acceleration\n0,0\n0.001,1\n", dict(time=5), "column index 5 is out of range", 1),
])
def test_csv_malformed(tmp_path, text, kwargs, match, line):
    f = write_csv(tmp_path / "p.csv", text)
    with expect_error(match, f, line):
        read_csv(f, **kwargs)


def test_csv_bad_arguments(tmp_path):
    f = write_csv(tmp_path / "p.csv", "time,acceleration\n0,0\n0.001,1\n")
    with expect_error(r"unknown acceleration unit 'ft/s2' \(unit=\)"):
        read_csv(f, unit="ft/s2")
    with expect_error(r"unknown time unit 'min' \(time_unit=\)"):
        read_csv(f, time_unit="min")
    with expect_error("no such file"):
        read_csv(tmp_path / "missing.csv")
    with pytest.raises(TypeError, match="column name or index"):
        read_csv(f, time=1.5)


# ---- never anything but CrashDataError on corrupted input ------------------------

SMALL_T = np.arange(-5, 45) * 1e-4
SMALL_A = -20 * np.sin(np.pi * np.clip(SMALL_T, 0, 0.004) / 0.004)
SMALL_NHTSA = "".join(f"{t:.6f}\t{a:.6f}\n" for t, a in zip(SMALL_T, SMALL_A))
SMALL_CSV = "time,acceleration\n" + "".join(f"{t:.6f},{a:.6f}\n" for t, a in zip(SMALL_T, SMALL_A))
SMALL_MME = ACC_HEADER.replace(":8\n", f":{SMALL_T.size}\n") + "".join(f"{a:.6E}\n" for a in SMALL_A)


def corrupt(data, draw):
    kind = draw(st.sampled_from(["truncate", "replace", "insert", "delete_line"]))
    if kind == "truncate":
        return data[:draw(st.integers(0, len(data)))]
    pos = draw(st.integers(0, len(data) - 1))
    if kind == "replace":
        return data[:pos] + bytes([draw(st.integers(0, 255))]) + data[pos + 1:]
    if kind == "insert":
        return data[:pos] + draw(st.binary(min_size=1, max_size=4)) + data[pos:]
    lines = data.split(b"\n")
    del lines[pos % len(lines)]
    return b"\n".join(lines)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), which=st.sampled_from(["nhtsa", "csv", "mme"]))
def test_corrupted_files_raise_only_crash_data_error(tmp_path_factory, data, which):
    folder = tmp_path_factory.mktemp("fuzz")
    if which == "nhtsa":
        f = folder / "v00001.001"
        f.write_bytes(corrupt(SMALL_NHTSA.encode(), data.draw))
        reader = lambda: read_nhtsa(f)  # noqa: E731
    elif which == "csv":
        f = folder / "p.csv"
        f.write_bytes(corrupt(SMALL_CSV.encode(), data.draw))
        reader = lambda: read_csv(f)  # noqa: E731
    else:
        root = write_hand_layout(folder / "HW01")
        f = root / "Channel" / "HW01.001"
        f.write_bytes(corrupt(SMALL_MME.encode(), data.draw))
        reader = lambda: read_mme(root, 1)  # noqa: E731
    try:
        pulse = reader()
    except CrashDataError as err:
        assert err.path is not None and f.name in str(err)
    else:
        assert isinstance(pulse, Pulse) and np.all(np.isfinite(pulse.acceleration))


def test_channel_info_survives_reading():
    p = read_nhtsa(DATA, 95)
    assert isinstance(p.channel, ChannelInfo) and p.channel.name == "TOP OF ENGINE X"


def test_tsv_channels_without_a_spec_average_like_ev5_channels(tmp_path):
    # a TSV download: channel files only, no EV5 specification
    for curve in (93, 94):
        src = datasets.path() / f"v10146.{curve:03d}"
        (tmp_path / f"v10146tsv.{curve:03d}").write_bytes(src.read_bytes())
    both = read_nhtsa(tmp_path, [93, 94], average=True, v0=15.86, mass=1719.0)
    one = read_nhtsa(tmp_path, [93, 94], v0=15.86, mass=1719.0)
    ev5 = read_nhtsa(datasets.path(), [93, 94], average=True)
    np.testing.assert_allclose(both.acceleration, ev5.acceleration, rtol=1e-12, atol=1e-12)
    assert one.channel.code == "093" and both.channel.code == "093+094"
    with pytest.raises(CrashDataError, match="give curve numbers"):
        read_nhtsa(tmp_path, "crossmember")


@pytest.mark.parametrize("header, kwargs, match", [
    ("time [s],acceleration [m/s^2]", {}, r"states its unit as 'm/s\^2', but it is read in 'g'"),
    ("time [ms],acceleration [g]", {}, r"states its unit as 'ms', but it is read in 's'"),
    ("time (s),acceleration (g)", {"unit": "m/s2"}, "give unit='g'"),
])
def test_a_header_unit_that_contradicts_the_reading_is_refused(tmp_path, header, kwargs, match):
    f = tmp_path / "pulse.csv"
    f.write_text(header + "\n0.000,0.0\n0.001,-2.0\n0.002,-4.0\n")
    with pytest.raises(CrashDataError, match=match):
        read_csv(f, v0=10.0, **kwargs)


def test_a_header_unit_that_agrees_is_read():
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "pulse.csv"
        f.write_text("time [ms],acceleration [m/s^2]\n0,0.0\n1,-2.0\n2,-4.0\n")
        p = read_csv(f, unit="m/s^2", time_unit="ms", v0=10.0)
        assert p.dt == pytest.approx(1e-3) and p.acceleration[1] == -2.0


# ---------------------------------------------------------------------------
# a vehicle-to-vehicle test: two vehicles, each with its own speed

def _two_vehicle_test(folder):
    """A synthetic NHTSA vehicle-to-vehicle test in the EV5 format of test 10146."""
    import crashctl as cc

    a, b = cc.Kelvin(k=8e5, c=2e4, m=1500.0), cc.Kelvin(k=1.2e6, c=3e4, m=2000.0)
    r = cc.collide(a, b, cc.kmh(50.0), cc.kmh(30.0), t=np.arange(0.0, 0.2, 1e-4))
    t = np.arange(-100, 2000) * 1e-4
    folder.mkdir()
    spec = Path(cc.datasets.path()) / "v10146.EV5"
    lines = spec.read_text().splitlines()
    vehicle = lines[lines.index("----- VEHICLE -----") + 1].split("|")
    rows = []
    for number, mass, speed in ((1, 1500, "50.0"), (2, 2000, "30.0")):
        f = list(vehicle)
        f[0], f[10], f[41] = str(number), str(mass), speed
        rows.append("|".join(f))
    test = lines[lines.index("----- TEST -----") + 1].split("|")
    test[14] = "80.0"                  # the closing speed
    channel = ("{v}|{c}|AC|NA|FLLR|XG|SEC|G'S|2800|MFG|01/JAN/2020|1000|1||-100|1999|100|AM|P|"
               "LEFT REAR SEAT CROSSMEMBER X")
    text = ["# Source: synthetic - Test Number: 99999", "----- EV5 -----", "----- TEST -----",
            "|".join(test), "----- VEHICLE -----", *rows, "----- INSTRUMENTATION -----",
            channel.format(v=1, c=1), channel.format(v=2, c=2)]
    (folder / "v99999.EV5").write_text("\n".join(text) + "\n")
    for curve, side in ((1, r.a), (2, r.b)):
        acc = np.concatenate([np.zeros(100), side.acceleration / 9.80665])
        np.savetxt(folder / f"v99999.{curve:03d}", np.column_stack([t, acc]), delimiter="\t",
                   fmt="%.7g")
    return r


def test_a_vehicle_to_vehicle_test_gives_each_vehicle_its_own_speed(tmp_path):
    import crashctl as cc
    from crashctl.io.nhtsa import nhtsa_vehicles

    r = _two_vehicle_test(tmp_path / "v99999")
    one = read_nhtsa(tmp_path / "v99999")
    two = read_nhtsa(tmp_path / "v99999", vehicle=2)
    # each its own impact speed and test weight, not the closing speed of 80 km/h
    assert (cc.to_kmh(one.v0), one.mass) == (pytest.approx(50.0), 1500.0)
    assert (cc.to_kmh(two.v0), two.mass) == (pytest.approx(30.0), 2000.0)
    assert two.channel.code == "002" and "vehicle 2 of 2" in two.channel.history[0]
    # the pulse read back integrates to the vehicle's velocity change in the collision
    kin = two.integrate().window(0.0, None)
    assert kin.velocity[-1] == pytest.approx(r.b.velocity[-1], abs=2e-3)
    found = nhtsa_vehicles(tmp_path / "v99999")
    assert [(n, v["mass"], round(cc.to_kmh(v["speed"]), 6), v["pulse"])
            for n, v in found.items()] == [(1, 1500.0, 50.0, True), (2, 2000.0, 30.0, True)]
    with pytest.raises(CrashDataError, match="has no vehicle 3; its VEHICLE section lists 1, 2"):
        read_nhtsa(tmp_path / "v99999", vehicle=3)
    with pytest.raises(CrashDataError, match="is of vehicle 1, not vehicle 2"):
        read_nhtsa(tmp_path / "v99999", 1, vehicle=2)
