"""ISO-MME (ISO/TS 13499) as laboratories and other programs write it, and as crashctl writes it.

The header of the standard has no ``Data format`` key: the test file starts
with ``Data format edition number``, the impact speed and mass are the test
object's ``Velocity test object 1`` (m/s) and ``Mass test object 1`` (kg),
values may carry units and ``NOVALUE`` stands for a missing one. These tests
read files written by an independent program (pyisomme), a header typed the
way laboratories type it, and check that crashctl writes the standard header
and still reads the tests it wrote before.
"""

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest

from crashctl import datasets
from crashctl.errors import CrashDataError
from crashctl.io import read_mme, read_test, write_mme
from crashctl.pulse import Pulse
from crashctl.units import G0

# ---- a test written by pyisomme 1.1.0 (Isomme.write), byte for byte -------------
# Two channels of 12 samples: X in g with 'Channel frequency class :60', Y in
# 'm / s2' (astropy's spelling) without one; the channel files end without a
# newline; the speed is given with its unit, the mass without.

PYISOMME_MME = """\
Data format edition number  :1.6
Laboratory name             :Lab
Number of test objects      :1
Velocity test object 1      :56 km/h
Mass test object 1          :1719
"""

PYISOMME_CHN = """\
Instrumentation standard    :SAE J211
Number of channels          :2
Name of channel 001         :10VEHC0000CGACXD / Vehicle CG acceleration X
Name of channel 002         :10VEHC0000CGACY0 / Vehicle CG acceleration Y
"""

PYISOMME_001 = """\
Name of the channel         :Vehicle CG acceleration X
Reference channel           :implicit
Channel frequency class     :60
Test object number          :1
Channel code                :10VEHC0000CGACXD
Unit                        :g
Number of samples           :12
Time of first sample        :-0.0003
Sampling interval           :0.0001
First global maximum value  :-0.0
Time of maximum value       :-0.0003
First global minimum value  :-20.0
Time of minimum value       :0.0003
-0.000000
-0.000000
-0.000000
-0.000000
-10.000000
-17.320508
-20.000000
-17.320508
-10.000000
-0.000000
-0.000000
-0.000000"""

PYISOMME_002 = """\
Name of the channel         :Vehicle CG acceleration Y
Reference channel           :implicit
Channel code                :10VEHC0000CGACY0
Unit                        :m / s2
Number of samples           :12
Time of first sample        :-0.0003
Sampling interval           :0.0001
First global maximum value  :-0.0
Time of maximum value       :-0.0003
First global minimum value  :-196.13299999999998
Time of minimum value       :0.0003
-0.00000
-0.00000
-0.00000
-0.00000
-98.06650
-169.85616
-196.13300
-169.85616
-98.06650
-0.00000
-0.00000
-0.00000"""

PYISOMME = {"PYI01.mme": PYISOMME_MME, "Channel/PYI01.chn": PYISOMME_CHN,
            "Channel/PYI01.001": PYISOMME_001, "Channel/PYI01.002": PYISOMME_002}
PYISOMME_G = [0.0, 0.0, 0.0, 0.0, -10.0, -17.320508, -20.0, -17.320508, -10.0, 0.0, 0.0, 0.0]


def write_files(root, files, newline="\n"):
    for rel, text in files.items():
        target = root / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(text.replace("\n", newline).encode("latin-1"))
    return root


def write_zip(archive, files, folder=""):
    """An archive as shutil.make_archive writes one: a 'Channel/' entry, deflated members."""
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(f"{folder}Channel/", b"")
        for rel, text in files.items():
            zf.writestr(folder + rel, text.encode("latin-1"))
    return archive


@pytest.fixture(params=["folder", "zip"])
def pyisomme_test(request, tmp_path):
    if request.param == "folder":
        return write_files(tmp_path / "PYI01", PYISOMME)
    return write_zip(tmp_path / "PYI01.zip", PYISOMME)


def test_reads_a_test_written_by_pyisomme(pyisomme_test):
    x = read_mme(pyisomme_test)                      # the vehicle CG X channel by default
    assert x.channel.code == "10VEHC0000CGACXD" and x.channel.unit == "g"
    assert x.channel.name == "Vehicle CG acceleration X" and x.channel.test == "PYI01"
    np.testing.assert_allclose(x.time, -3e-4 + 1e-4 * np.arange(12), atol=1e-15)
    np.testing.assert_allclose(x.acceleration, np.array(PYISOMME_G) * G0)
    assert x.v0 == pytest.approx(56 / 3.6) and x.mass == 1719.0
    assert x.channel.filter_class == 60.0            # its 'Channel frequency class' key
    y = read_mme(pyisomme_test, "10VEHC0000CGACY")
    np.testing.assert_allclose(y.acceleration, np.array(PYISOMME_G) * G0, atol=1e-5)
    assert y.channel.unit == "m / s2" and y.channel.filter_class is None    # code letter 0
    assert read_mme(pyisomme_test, 2).channel.code == "10VEHC0000CGACY0"


def test_read_test_finds_the_pyisomme_test(tmp_path, pyisomme_test):
    pulse, source = read_test(pyisomme_test)
    assert pulse.channel.code == "10VEHC0000CGACXD" and source == str(pyisomme_test)
    if pyisomme_test.is_dir():
        assert read_test(pyisomme_test / "PYI01.mme")[0].channel.code == "10VEHC0000CGACXD"
        assert read_test(pyisomme_test / "Channel" / "PYI01.002")[0].channel.unit == "m / s2"
        assert read_test(tmp_path)[0].v0 == pytest.approx(56 / 3.6)   # the folder above


# ---- a header exactly as a laboratory types it -------------------------------------
# Tabs around the colon, units in the values, NOVALUE, keys in another order than
# the standard's, optional keys missing, keys crashctl does not know, CRLF line ends.

LAB_MME = """\
Data format edition number\t:\t1.6
Laboratory name\t:\tCrash Lab GmbH
Laboratory test ref. number\t:\tCL-2024-017
Title\t:\tFull width rigid barrier 56 km/h
Medium No./number of media\t:\t1/1
Timestamp\t:\t2024-03-14 10:22:05
Type of the test\t:\tVEHICLE INTO BARRIER
Date of the test\t:\t2024-03-14
Number of test objects\t:\t1
Mass test object 1\t:\t1719 kg
Name of test object 1\t:\tSedan
Driver position object 1\t:\tNOVALUE
Velocity test object 1\t:\t15.6 m/s
Impact side test object 1\t:\tNOVALUE
Comments\t:\tNOVALUE
"""

LAB_CHN = """\
Instrumentation standard   :  SAE J211/1 MAR95
Number of channels         :  2
Name of channel 001        :  10SILLLE00ACXP / Left sill X
Name of channel 002        :  10VEHC000000ACXC / Vehicle CG X
"""

LAB_002 = """\
Channel code\t:\t10VEHC000000ACXC
Data format edition number\t:\t1.6
Laboratory channel code\t:\tNOVALUE
Name of the channel\t:\tVehicle CG X
Test object number\t:\t1
Unit\t:\tm/s**2
Location\t:\tVEHC
Direction\t:\tX
Number of samples\t:\t6
Time of first sample\t:\t-0.0002
Sampling interval\t:\t1.0E-04
Channel frequency class\t:\tNOVALUE
Reference channel\t:\timplicit
Dimension\t:\tAC
Data status\t:\tOK
0.0
-120.5
-250.25
-120.5
-40.0
0.0
"""

LAB_001 = LAB_002.replace("10VEHC000000ACXC", "10SILLLE00ACXP").replace("Vehicle CG X",
                                                                          "Left sill X")

LAB = {"CL17.mme": LAB_MME, "Channel/CL17.chn": LAB_CHN, "Channel/CL17.001": LAB_001,
       "Channel/CL17.002": LAB_002}


@pytest.mark.parametrize("newline", ["\r\n", "\n"])
def test_reads_a_laboratory_header(tmp_path, newline):
    root = write_files(tmp_path / "CL17", LAB, newline)
    assert b"\r\n" in (root / "CL17.mme").read_bytes() or newline == "\n"
    p = read_mme(root)                                  # the VEHC X channel, not the sill
    assert p.channel.code == "10VEHC000000ACXC" and p.channel.name == "Vehicle CG X"
    np.testing.assert_allclose(p.time, [-2e-4, -1e-4, 0.0, 1e-4, 2e-4, 3e-4], atol=1e-15)
    np.testing.assert_allclose(p.acceleration, [0.0, -120.5, -250.25, -120.5, -40.0, 0.0])
    assert p.v0 == pytest.approx(15.6) and p.mass == 1719.0
    assert p.channel.filter_class == 180.0              # NOVALUE: the code's letter C
    assert p.channel.location == "VEHC" and p.channel.axis == "X"
    assert read_mme(root, "left sill").channel.filter_class is None    # letter P: prefiltered
    assert read_test(root / "Channel" / "CL17.002")[0].channel.code == "10VEHC000000ACXC"


def lab_test(tmp_path, *, mme=LAB_MME, channel=LAB_002):
    files = dict(LAB, **{"CL17.mme": mme, "Channel/CL17.002": channel})
    return write_files(tmp_path / "CL17", files, "\r\n")


@pytest.mark.parametrize("velocity, v0, note", [
    ("15.6 m/s", 15.6, False), ("56 km/h", 56 / 3.6, False), ("56.0 KM/H", 56 / 3.6, False),
    ("56kmh", 56 / 3.6, False), ("15.6", 15.6, False),     # no unit: m/s, as the standard says
    ("56.0", 56 / 3.6, True),        # no unit, but 56 m/s (202 km/h) is no crash test: km/h
    ("-15.6 m/s", 15.6, False),      # a velocity against the axis: its speed
    ("NOVALUE", None, False), ("0", None, False), ("", None, False),
])
def test_test_object_velocity(tmp_path, velocity, v0, note):
    mme = LAB_MME.replace("15.6 m/s", velocity)
    p = read_mme(lab_test(tmp_path, mme=mme))
    assert p.v0 == (None if v0 is None else pytest.approx(v0))
    assert any("taken as km/h" in step for step in p.channel.history) == note
    assert read_mme(lab_test(tmp_path / "given", mme=mme), v0=10.0).v0 == 10.0


def test_speed_and_mass_of_the_channel_s_test_object(tmp_path):
    mme = LAB_MME + "Velocity test object 2\t:\t8.0\nMass test object 2\t:\t1.5 t\n"
    channel = LAB_002.replace("Test object number\t:\t1", "Test object number\t:\t2")
    p = read_mme(lab_test(tmp_path, mme=mme, channel=channel))
    assert p.v0 == 8.0 and p.mass == pytest.approx(1500.0)
    # without the key, the code's first digit says which test object it is
    channel = LAB_002.replace("Test object number\t:\t1\n", "").replace("10VEHC", "20VEHC")
    chn = LAB_CHN.replace("10VEHC", "20VEHC")
    files = dict(LAB, **{"CL17.mme": mme, "Channel/CL17.chn": chn, "Channel/CL17.002": channel})
    assert read_mme(write_files(tmp_path / "code", files), "20VEHC").mass == pytest.approx(1500)


@pytest.mark.parametrize("mass, expected", [("1719 kg", 1719.0), ("1719", 1719.0),
                                            ("1.719 t", 1719.0), ("NOVALUE", None)])
def test_test_object_mass(tmp_path, mass, expected):
    p = read_mme(lab_test(tmp_path, mme=LAB_MME.replace("1719 kg", mass)))
    assert p.mass == (None if expected is None else pytest.approx(expected))


def test_unreadable_speed_or_mass_names_file_and_line(tmp_path):
    with pytest.raises(CrashDataError, match=r"CL17.mme, line 13: 'Velocity test object 1'"):
        read_mme(lab_test(tmp_path, mme=LAB_MME.replace("15.6 m/s", "fast")))
    with pytest.raises(CrashDataError, match=r"CL17.mme, line 10: 'Mass test object 1'"):
        read_mme(lab_test(tmp_path / "m", mme=LAB_MME.replace("1719 kg", "1719 parsecs")))


@pytest.mark.parametrize("letter, cfc", [("A", 1000.0), ("B", 600.0), ("C", 180.0), ("D", 60.0),
                                         ("E", 1000.0), ("H", 60.0), ("0", None), ("P", None),
                                         ("S", None)])
def test_filter_class_from_the_code_letter(tmp_path, letter, cfc):
    code = "10VEHC000000ACX" + letter
    channel = LAB_002.replace("10VEHC000000ACXC", code)
    files = dict(LAB, **{"Channel/CL17.chn": LAB_CHN.replace("10VEHC000000ACXC", code),
                         "Channel/CL17.002": channel})
    assert read_mme(write_files(tmp_path / "CL17", files), code).channel.filter_class == cfc


@pytest.mark.parametrize("value, cfc", [("180", 180.0), ("CFC 60", 60.0), ("cfc1000", 1000.0)])
def test_filter_class_key_wins_over_the_letter(tmp_path, value, cfc):
    channel = LAB_002.replace("Channel frequency class\t:\tNOVALUE",
                              f"Channel frequency class\t:\t{value}")
    assert read_mme(lab_test(tmp_path, channel=channel)).channel.filter_class == cfc


# ---- what crashctl writes: the standard header, read by crashctl and readable by others --

@pytest.fixture
def pulse():
    return datasets.nhtsa_10146(93)


def header_of(text):
    """Key -> value of 'Name :value' lines, split the way any reader of the format does."""
    out = {}
    for line in text.splitlines():
        if ":" in line:
            key, value = line.split(":", 1)
            out.setdefault(" ".join(key.split()), value.strip())
    return out


def test_writes_the_standard_header(tmp_path, pulse):
    out = write_mme(pulse, tmp_path / "T1")
    mme = (out / "T1.mme").read_text()
    head = header_of(mme)
    assert mme.startswith("Data format edition number  :1.6\n")
    assert "Data format" not in head and "Impact velocity" not in head
    assert float(head["Velocity test object 1"]) == pytest.approx(pulse.v0, rel=1e-9)   # m/s
    assert float(head["Mass test object 1"]) == 1719.0
    assert head["Number of test objects"] == "1" and head["Medium No./number of media"] == "1/1"
    assert head["Laboratory name"] == "NOVALUE"
    channel = header_of((out / "Channel" / "T1.001").read_text())
    assert channel["Data format edition number"] == "1.6"
    assert channel["Channel code"] == "10VEHC000000ACXD"
    assert channel["Channel frequency class"] == "60"
    assert channel["Reference channel"] == "implicit"
    assert float(channel["Sampling interval"]) == pytest.approx(1e-4)
    chn = header_of((out / "Channel" / "T1.chn").read_text())
    assert chn["Name of channel 001"] == "10VEHC000000ACXD / LEFT REAR SEAT CROSSMEMBER X"


@pytest.mark.parametrize("target", ["T1", "T1.zip"])
def test_round_trip_without_speed_or_mass(tmp_path, target):
    p = Pulse(np.arange(5) * 1e-3, [0.0, -10.0, -20.0, -10.0, 0.0])
    out = write_mme(p, tmp_path / target)
    back = read_mme(out)
    assert back.v0 is None and back.mass is None
    np.testing.assert_allclose(back.acceleration, p.acceleration, rtol=1e-9)


def test_a_fast_pulse_keeps_its_speed(tmp_path, pulse):
    # above 50 m/s a bare value would be taken as km/h, so the writer adds the unit
    out = write_mme(pulse.with_v0(60.0), tmp_path / "T1")
    assert "Velocity test object 1      :60 m/s" in (out / "T1.mme").read_text().splitlines()
    assert read_mme(out).v0 == 60.0
    assert read_mme(write_mme(pulse.with_v0(50.0), tmp_path / "T2")).v0 == 50.0


def test_a_special_filter_class_is_in_the_header(tmp_path, pulse):
    odd = dataclasses.replace(pulse, channel=pulse.channel.replace(code="", filter_class=100.0))
    out = write_mme(odd, tmp_path / "T1")
    back = read_mme(out)
    assert back.channel.code == "10VEHC000000ACXS" and back.channel.filter_class == 100.0


# ---- tests crashctl wrote before it wrote the standard header ---------------------

OLD_MME = """\
Data format                 :ISO-MME
Version                     :1.6
Test number                 :T10146
Number of test objects      :1
Name of test object 1       :Vehicle
Impact velocity             :57.09
Mass test object 1          :1719
Comments                    :Impact velocity in km/h, mass in kg, time in s
"""


def test_still_reads_tests_written_with_the_old_header(tmp_path, pulse):
    new = write_mme(pulse, tmp_path / "T10146")
    (new / "T10146.mme").write_text(OLD_MME)
    old = read_mme(new)
    assert old.v0 == pytest.approx(57.09 / 3.6) and old.mass == 1719.0
    np.testing.assert_allclose(old.acceleration, pulse.acceleration, rtol=1e-9, atol=1e-9)
    assert read_test(new / "T10146.mme")[0].channel.test == "T10146"
    (new / "T10146.mme").write_text(OLD_MME.replace(":ISO-MME", ":CSV"))
    with pytest.raises(CrashDataError, match=r"T10146.mme, line 1: 'Data format' is 'CSV'"):
        read_mme(new)


def test_the_standard_speed_wins_over_the_old_key(tmp_path):
    mme = LAB_MME + "Impact velocity\t:\t90\n"
    assert read_mme(lab_test(tmp_path, mme=mme)).v0 == pytest.approx(15.6)
    mme = LAB_MME.replace("15.6 m/s", "NOVALUE") + "Impact velocity\t:\t90\n"
    assert read_mme(lab_test(tmp_path / "old", mme=mme)).v0 == pytest.approx(25.0)


def test_upper_case_names_in_folder_and_zip(tmp_path):
    files = {"PYI01.MME": PYISOMME_MME, "CHANNEL/PYI01.CHN": PYISOMME_CHN,
             "CHANNEL/PYI01.001": PYISOMME_001, "CHANNEL/PYI01.002": PYISOMME_002}
    root = write_files(tmp_path / "PYI01", files)
    archive = write_zip(tmp_path / "PYI01.ZIP", files, folder="PYI01/")
    for source in (root, root / "PYI01.MME", root / "CHANNEL" / "PYI01.001", archive):
        assert read_test(source)[0].channel.code == "10VEHC0000CGACXD", source
    assert read_mme(archive, 2).source == f"{archive}!PYI01/CHANNEL/PYI01.002"
    assert Path(read_mme(root, 2).source).name == "PYI01.002"
