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
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["README.md", "v10146.093", "v10146.094", "v10146.095", "v10146.099",
                     "v10146.100", "v10146.EV5"]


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
