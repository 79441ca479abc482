"""NHTSA test 10146 as shipped: files, metadata and the crash metrics it gives.

Reference values for the left rear-seat crossmember X channel 093 (bias
removed, CFC 60, v0 = 57.09 km/h): maximum crush 0.75 m at 74 ms, peak
deceleration 45 g, rebound velocity about 2.5 m/s. The tolerances are stated
with each test; the values are measured from the shipped data each run.
"""

from pathlib import Path

import numpy as np
import pytest

import crashctl.datasets
from crashctl import datasets
from crashctl.io import read_nhtsa
from crashctl.units import G0

CROSSMEMBER = (93, 94, 99, 100)


@pytest.fixture(scope="module")
def pulses():
    return {c: datasets.nhtsa_10146(c) for c in CROSSMEMBER}


@pytest.fixture(scope="module")
def metrics(pulses):
    return {c: p.metrics for c, p in pulses.items()}


def test_files_are_package_resources():
    folder = datasets.path()
    assert folder.is_dir()
    assert folder.parent == Path(crashctl.datasets.__file__).parent
    names = {p.name for p in folder.iterdir()}
    assert {"README.md", "v10146.093", "v10146.094", "v10146.095", "v10146.099",
            "v10146.100", "v10146.EV5"} <= names
    # nothing but the README and channels of test 10146 (occupant channels may sit beside)
    assert all(n == "README.md" or n.startswith("v10146.") for n in names)


def test_prepared_pulse_metadata():
    p = datasets.nhtsa_10146()
    assert p.v0 == pytest.approx(57.09 / 3.6, rel=1e-12) and p.mass == 1719.0
    assert p.channel.code == "093" and p.channel.filter_class == 60.0
    assert p.time[0] == pytest.approx(0.0, abs=1e-12) and p.time[-1] == pytest.approx(0.2999)
    assert len(p) == 3000 and p.sampling_rate == 10000.0
    assert [h.split()[0] for h in p.channel.history[1:]] == ["bias", "CFC", "trimmed"]


def test_raw_pulse():
    raw = datasets.nhtsa_10146(prepared=False)
    assert len(raw) == 3500 and raw.time[0] == pytest.approx(-0.05)
    assert raw.channel.filter_class is None
    # the pre-impact offset of channel 093 is small (a few mg)
    assert abs(raw.acceleration_g[raw.time < 0].mean()) < 0.01


def test_channel_093_reference_values(metrics, pulses):
    m = metrics[93]
    assert m.max_crush == pytest.approx(0.75, abs=0.01)                  # ± 1 cm
    assert m.time_of_max_crush == pytest.approx(0.074, abs=0.001)        # ± 1 ms
    assert m.peak_deceleration / G0 == pytest.approx(45.0, abs=1.0)      # ± 1 g
    # rebound velocity, ± 0.15 m/s: at separation (first end of deceleration
    # after t_m, 95.6 ms) and as the most negative velocity (112 ms) -- a
    # second small deceleration lobe at 102-112 ms lies between the two
    assert -m.rebound_velocity == pytest.approx(2.5, abs=0.15)
    kin = pulses[93].integrate()
    assert -kin.velocity[kin.time < 0.2].min() == pytest.approx(2.5, abs=0.15)
    assert m.separation_time == pytest.approx(0.0956, abs=0.002)
    assert m.v0 == pytest.approx(15.858, abs=1e-3) and m.restitution == pytest.approx(0.15, abs=0.02)


def test_crossmember_channels_agree(metrics, pulses):
    # Left (093, 099) and right (094, 100) crossmember X, primary and redundant.
    crush = np.array([metrics[c].max_crush for c in CROSSMEMBER])
    t_m = np.array([metrics[c].time_of_max_crush for c in CROSSMEMBER])
    peak = {c: metrics[c].peak_deceleration / G0 for c in CROSSMEMBER}
    rebound = np.array([metrics[c].rebound_velocity for c in CROSSMEMBER])
    assert np.ptp(crush) <= 0.025                 # max crush within 2.5 cm (3 %)
    assert np.ptp(t_m) <= 0.0025                  # t_m within 2.5 ms
    assert np.ptp(rebound) <= 0.5                 # rebound velocity within 0.5 m/s
    # a primary and its redundant twin on the same side: peaks within 3 g;
    # left and right sides differ more (yaw, local structure): all within 10 g
    assert abs(peak[93] - peak[99]) <= 3.0 and abs(peak[94] - peak[100]) <= 3.0
    assert max(peak.values()) - min(peak.values()) <= 10.0
    # whole traces up to 120 ms: velocity within 0.5 m/s, crush within 2.5 cm of the mean
    kins = [pulses[c].integrate() for c in CROSSMEMBER]
    keep = kins[0].time <= 0.12
    v = np.array([k.velocity[keep] for k in kins])
    x = np.array([k.crush[keep] for k in kins])
    assert np.abs(v - v.mean(axis=0)).max() <= 0.5
    assert np.abs(x - x.mean(axis=0)).max() <= 0.025


def test_mean_of_primary_channels():
    mean = datasets.nhtsa_10146(None, average=True)
    assert mean.channel.code == "093+094"
    p93, p94 = datasets.nhtsa_10146(93), datasets.nhtsa_10146(94)
    # filtering and bias removal are linear, so the mean commutes with them
    np.testing.assert_allclose(mean.acceleration, (p93.acceleration + p94.acceleration) / 2,
                               atol=1e-9)
    m = mean.metrics
    assert min(p93.metrics.max_crush, p94.metrics.max_crush) <= m.max_crush
    assert m.max_crush <= max(p93.metrics.max_crush, p94.metrics.max_crush)


def test_crush_is_insensitive_to_filter_class_and_bias():
    # the peak depends on the filter class, the integral quantities hardly do
    cfc60 = datasets.nhtsa_10146(93, cfc=60).metrics
    cfc180 = datasets.nhtsa_10146(93, cfc=180).metrics
    assert cfc180.peak_deceleration_g > cfc60.peak_deceleration_g + 3
    assert cfc180.max_crush == pytest.approx(cfc60.max_crush, abs=0.002)
    assert cfc180.time_of_max_crush == pytest.approx(cfc60.time_of_max_crush, abs=0.001)
    no_bias = read_nhtsa(datasets.path(), 93).filter(60).trim(0.0).metrics
    assert no_bias.max_crush == pytest.approx(cfc60.max_crush, abs=0.002)


def test_engine_channel_is_a_different_pulse():
    engine = datasets.nhtsa_10146(95).metrics
    assert engine.peak_deceleration_g > 80          # the engine hits the barrier hard, early
    assert engine.time_of_max_crush < 0.05


# ---------------------------------------------------------------------------
# the barrier archive of test 10146: load cells and engine channels

BARRIER_CELLS = tuple(range(107, 633, 3))


def test_barrier_archive_members_are_the_source_files():
    import zipfile

    archive = datasets.barrier_path()
    assert archive.parent.parent == Path(crashctl.datasets.__file__).parent
    # shipped in the package: keep it small (2.50 MB for 12.5 MB of text)
    assert archive.stat().st_size < 3 * 2**20
    with zipfile.ZipFile(archive) as zf:
        names = sorted(zf.namelist())
        expected = sorted(["v10146.EV5", "v10146.095", "v10146.096"]
                          + [f"v10146.{c:03d}" for c in BARRIER_CELLS])
        assert names == expected
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())
        # copied unchanged: the files also shipped as plain files are byte for byte the same
        for name in ("v10146.EV5", "v10146.095"):
            assert zf.read(name) == (datasets.path() / name).read_bytes()
    assert (archive.parent / "README.md").is_file()


def test_engine_channels():
    top = datasets.nhtsa_10146_engine(95)
    np.testing.assert_array_equal(top.acceleration, datasets.nhtsa_10146(95).acceleration)
    assert top.channel.code == "095" and top.v0 == pytest.approx(57.09 / 3.6)
    bottom_raw = datasets.nhtsa_10146_engine(96, prepared=False)
    # the bottom channel's record ends at 66.9 ms: its spec says 'no valid data after 67 ms'
    assert len(bottom_raw) == 1170 and bottom_raw.time[-1] == pytest.approx(0.0669)
    assert bottom_raw.channel.code == "096" and bottom_raw.mass == 1719.0
    bottom = datasets.nhtsa_10146_engine(96)
    # the engine hits the barrier before the cabin: above 80 g within 40 ms, both sensors
    for pulse in (top, bottom):
        assert pulse.acceleration_g.min() < -80
        assert pulse.time[np.argmin(pulse.acceleration)] < 0.04
    with pytest.raises(ValueError, match="95 .* or 96"):
        datasets.nhtsa_10146_engine(93)


def test_barrier_force_datasets():
    force = datasets.nhtsa_10146_barrier_force()
    raw = datasets.nhtsa_10146_barrier_force(prepared=False)
    assert len(force.channels) == 176 and force.filter_class == 60.0
    assert len(raw) == 3500 and len(force) == 3000
    assert datasets.nhtsa_10146_barrier_force(cfc=180).filter_class == 180.0
    # the peak of the CFC 60 sum lies within 10 % of the raw one, its impulse within 0.2 %
    assert 0.9 * raw.peak_force < force.peak_force < raw.peak_force
    assert force.impulse() == pytest.approx(raw.impulse(), rel=2e-3)
    camry = datasets.camry_8545_barrier_force()
    pulse = datasets.camry_8545()
    np.testing.assert_allclose(camry.time, pulse.time, rtol=0, atol=1e-12)
    assert camry.test == "8545" and camry.filter_class == 60.0 and camry.is_prepared
    full = datasets.camry_8545_barrier_force(prepared=False)
    assert len(full) == len(camry) + 10 and full.time[0] == pytest.approx(-0.01)
