"""Tests of the Pulse type: validation, immutability, processing, integration, plots."""

import dataclasses

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from crashctl.filters import cfc_filter  # noqa: E402
from crashctl.kinematics import Kinematics  # noqa: E402
from crashctl.metrics import crash_metrics  # noqa: E402
from crashctl.pulse import ChannelInfo, Pulse  # noqa: E402
from crashctl.units import G0  # noqa: E402

DT = 1e-4


def half_sine(peak_g=20.0, duration=0.1, pre=0.01, post=0.05, bias_g=0.0):
    """A half-sine deceleration pulse with pre-trigger samples, in g."""
    t = np.arange(-round(pre / DT), round((duration + post) / DT)) * DT
    a = np.where((t >= 0) & (t <= duration), -peak_g * np.sin(np.pi * t / duration), 0.0)
    return t, a + bias_g


@pytest.fixture
def pulse():
    t, a = half_sine()
    return Pulse.from_g(t, a, v0=10.0, mass=1500.0,
                        channel=ChannelInfo(code="001", name="test X", unit="g"))


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ---- construction and validation ----------------------------------------------

def test_si_inside_and_units_in_strings():
    p = Pulse.from_g([0.0, 0.001], [0.0, -2.0], v0="36 km/h", mass="1.5 t")
    assert p.acceleration[1] == pytest.approx(-2 * G0)
    assert p.acceleration_g[1] == pytest.approx(-2.0)
    assert p.v0 == pytest.approx(10.0) and p.mass == pytest.approx(1500.0)


@pytest.mark.parametrize("time, acc, match", [
    ([0.0, 0.002, 0.001], [0, 0, 0], "strictly increasing"),
    ([0.0, 0.001, 0.001], [0, 0, 0], "strictly increasing"),
    ([0.0, np.nan, 0.002], [0, 0, 0], "non-finite"),
    ([0.0, 0.001, 0.002], [0, np.nan, 0], "acceleration.*non-finite"),
    ([0.0, 0.001, 0.002], [0, 0], "2 samples, expected 3"),
    ([0.0], [0.0], "at least 2"),
    ([[0.0, 1.0]], [[0.0, 1.0]], "1-D"),
])
def test_bad_arrays(time, acc, match):
    with pytest.raises(ValueError, match=match):
        Pulse(time, acc)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(v0=-1.0), ValueError, "v0"), (dict(v0=0.0), ValueError, "v0"),
    (dict(mass=np.inf), ValueError, "mass"), (dict(v0="fast"), ValueError, "speed"),
    (dict(v0="10 kg"), ValueError, "unknown unit"), (dict(mass=True), TypeError, "mass"),
    (dict(channel="093"), TypeError, "ChannelInfo"), (dict(source=3), TypeError, "source"),
])
def test_bad_scalars(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        Pulse([0.0, 0.001], [0.0, 0.0], **kwargs)


def test_channel_info_validation():
    with pytest.raises(TypeError, match="code"):
        ChannelInfo(code=93)
    with pytest.raises(ValueError, match="filter_class"):
        ChannelInfo(filter_class=-60)
    with pytest.raises(TypeError, match="history"):
        ChannelInfo(history="CFC 60")
    assert ChannelInfo(code="093", name="X").label == "093 X"


def test_immutable(pulse):
    with pytest.raises(dataclasses.FrozenInstanceError):
        pulse.v0 = 3.0
    with pytest.raises(ValueError):
        pulse.acceleration[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        pulse.channel.code = "x"
    # the pulse does not share memory with the caller's arrays
    t, a = np.array([0.0, 0.001]), np.array([1.0, 2.0])
    p = Pulse(t, a)
    a[0] = 99.0
    assert p.acceleration[0] == 1.0


def test_sampling_properties(pulse):
    assert pulse.dt == pytest.approx(DT)
    assert pulse.sampling_rate == 10000.0
    assert pulse.is_uniform and len(pulse) == 1600
    assert "1600 samples" in repr(pulse) and "v0 = 10 m/s" in repr(pulse)


def test_non_uniform_sampling_is_reported():
    t = np.array([0.0, 1e-4, 2e-4, 4e-4, 5e-4])
    p = Pulse(t, np.zeros(5))
    assert not p.is_uniform
    with pytest.raises(ValueError, match="not uniformly sampled.*resample"):
        p.dt
    with pytest.raises(ValueError, match="not uniformly sampled"):
        p.filter(60)
    # rounding of printed times is not non-uniformity
    t = np.round(np.arange(300) / 30000.0, 6)
    assert Pulse(t, np.zeros(300)).is_uniform


# ---- processing ------------------------------------------------------------------

def test_remove_bias():
    t, a = half_sine(bias_g=0.3)
    p = Pulse.from_g(t, a).remove_bias()
    assert p.acceleration_g[t < 0] == pytest.approx(0.0, abs=1e-12)
    assert p.acceleration_g.min() == pytest.approx(-20.0, abs=1e-9)
    assert "bias +0.3 g removed (mean of 100 samples" in p.channel.history[-1]
    with pytest.raises(ValueError, match="no samples before t = -0.5 s"):
        p.remove_bias(until=-0.5)


def test_filter_records_class_and_matches_cfc_filter(pulse):
    f = pulse.filter(60)
    assert f.channel.filter_class == 60.0 and "CFC 60" in f.channel.history[-1]
    np.testing.assert_array_equal(f.acceleration, cfc_filter(pulse.acceleration, DT, 60))
    assert f.filter(180).channel.filter_class == 60.0      # the lower class stays
    assert pulse.channel.filter_class is None               # the original is untouched
    with pytest.raises(ValueError, match="below 10 x CFC"):
        pulse.filter(2000)


def test_trim(pulse):
    p = pulse.trim()
    assert p.time[0] == pytest.approx(0.0, abs=1e-12) and len(p) == 1500
    p = pulse.trim(0.00015)
    assert p.time[0] == pytest.approx(0.0002)               # first sample at/after start
    p = pulse.trim(0.0, 0.05)
    assert p.time[-1] == pytest.approx(0.05) and len(p) == 501
    with pytest.raises(ValueError, match="leaves 0 sample"):
        pulse.trim(1.0)
    with pytest.raises(ValueError, match="must be after start"):
        pulse.trim(0.1, 0.05)


def test_sign(pulse):
    rear = pulse.with_sign(-1)
    assert rear.acceleration.max() > 0 and rear.channel.history[-1] == "sign flipped"
    assert rear.with_sign("auto").acceleration.min() < 0
    assert pulse.with_sign("auto") is pulse and pulse.with_sign(1) is pulse
    for bad in (2, 0, "flip", True, None):
        with pytest.raises(ValueError, match="sign must be"):
            pulse.with_sign(bad)


def test_with_v0_and_mass(pulse):
    p = pulse.with_v0(15.0).with_mass(2000)
    assert (p.v0, p.mass) == (15.0, 2000.0) and (pulse.v0, pulse.mass) == (10.0, 1500.0)
    with pytest.raises(ValueError, match="v0"):
        pulse.with_v0(None)
    with pytest.raises(ValueError, match="v0"):
        pulse.with_v0(-3)
    with pytest.raises(ValueError, match="mass"):
        pulse.with_mass(None)


def test_prepare(pulse):
    t, a = half_sine(bias_g=0.2)
    p = Pulse.from_g(t, a, v0=10.0).prepare(cfc=60)
    assert p.time[0] == pytest.approx(0.0, abs=1e-12)
    assert p.channel.filter_class == 60.0
    assert [h.split()[0] for h in p.channel.history] == ["bias", "CFC", "trimmed"]
    # the filter ran before trimming, over the bias-free record
    expected = cfc_filter(Pulse.from_g(t, a).remove_bias().acceleration, DT, 60)[t >= -1e-12]
    np.testing.assert_allclose(p.acceleration, expected)
    # no pre-trigger data: no bias step
    q = p.prepare(cfc=None)
    assert not any(h.startswith("bias") for h in q.channel.history[3:])


# ---- integration and metrics ------------------------------------------------------

def test_integrate_constant_deceleration_exactly():
    # trapezoidal integration is exact for constant a and linear v:
    # v = v0 - A t, x = v0 t - A t^2 / 2, C = v0^2 / (2 A) at t_m = v0 / A
    v0, dec = 12.0, 150.0
    t = np.arange(-50, 1500) * DT
    p = Pulse(t, np.where(t < 0, 0.0, -dec), v0=v0, mass=1000.0)
    kin = p.integrate()
    assert isinstance(kin, Kinematics)
    assert kin.time[0] == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(kin.velocity, v0 - dec * kin.time, atol=1e-9)
    np.testing.assert_allclose(kin.crush, v0 * kin.time - dec * kin.time ** 2 / 2, atol=1e-9)
    assert kin.max_crush == pytest.approx(v0 ** 2 / (2 * dec), rel=1e-9)
    assert kin.time_of_max_crush == pytest.approx(v0 / dec, rel=1e-9)
    assert kin.mass == 1000.0 and kin.v0 == v0


def test_integrate_half_sine_against_closed_form():
    # a(t) = -A sin(w t): v = v0 - (A/w)(1 - cos w t), x = (v0 - A/w) t + (A/w^2) sin w t
    t, a_g = half_sine(peak_g=20.0, duration=0.1, pre=0.0, post=0.0)
    amp, w, v0 = 20 * G0, np.pi / 0.1, 10.0
    kin = Pulse.from_g(t, a_g, v0=v0).integrate()
    np.testing.assert_allclose(kin.velocity, v0 - amp / w * (1 - np.cos(w * t)), atol=1e-4)
    np.testing.assert_allclose(kin.crush, (v0 - amp / w) * t + amp / w ** 2 * np.sin(w * t),
                               atol=1e-6)
    t_m = np.arccos(1 - v0 * w / amp) / w
    assert kin.time_of_max_crush == pytest.approx(t_m, abs=1e-6)


def test_metrics_are_crash_metrics_of_the_kinematics(pulse):
    kin = pulse.integrate()
    direct = crash_metrics(kin.time, kin.crush, kin.velocity, kin.acceleration,
                           v0=pulse.v0, mass=pulse.mass)
    assert pulse.metrics == direct
    assert pulse.metrics is pulse.metrics                   # computed once
    assert pulse.metrics.energy_absorbed == pytest.approx(0.5 * 1500 * 10.0 ** 2)


def test_integrate_errors(pulse):
    with pytest.raises(ValueError, match="no impact speed.*with_v0"):
        Pulse(pulse.time, pulse.acceleration).integrate()
    with pytest.raises(ValueError, match="starts at t = 0.01 s"):
        pulse.trim(0.01).integrate()
    with pytest.raises(ValueError, match="fewer than 2 samples at t >= 0"):
        Pulse([-0.002, -0.001], [0.0, 0.0], v0=1.0).integrate()


# ---- plotting -------------------------------------------------------------------

def test_plot_three_panels(pulse):
    fig, axes = pulse.prepare().plot()
    assert len(axes) == 3 and fig is axes[0].figure
    assert [ax.get_ylabel() for ax in axes] == ["acceleration [g]", "velocity [m/s]", "crush [m]"]
    line = axes[0].get_lines()[0]
    assert line.get_ydata().min() == pytest.approx(pulse.prepare().acceleration_g.min())
    # overlay a second pulse on the same axes
    pulse.with_v0(9.0).plot(axes, label="slower")
    assert len([ln for ln in axes[1].get_lines() if ln.get_label() == "slower"]) == 1


def test_plot_without_v0_is_acceleration_only(pulse):
    fig, axes = Pulse(pulse.time, pulse.acceleration).plot()
    assert len(axes) == 1
    _, three = plt.subplots(3)
    with pytest.raises(ValueError, match="need v0"):
        Pulse(pulse.time, pulse.acceleration).plot(three)


# ---- properties -------------------------------------------------------------------

@settings(max_examples=30, deadline=None)
@given(st.floats(5.0, 60.0), st.floats(0.04, 0.15), st.floats(3.0, 30.0))
def test_energy_and_impulse_balance(peak_g, duration, v0):
    # the velocity change is the area under the pulse, whatever its shape
    t, a = half_sine(peak_g, duration, pre=0.0, post=0.02)
    kin = Pulse.from_g(t, a, v0=v0).integrate()
    area = -2 * peak_g * G0 * duration / np.pi
    assert kin.velocity[-1] - v0 == pytest.approx(area, rel=1e-4)
    flipped = Pulse.from_g(t, a, v0=v0).with_sign(-1).with_sign(-1)
    np.testing.assert_array_equal(flipped.acceleration, Pulse.from_g(t, a).acceleration)
