"""Tests of the SAE J211-1 CFC filter: coefficients, measured response, ends, errors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from crashctl.filters import cfc_coefficients, cfc_filter, cfc_magnitude, cfc_padding

# (CFC class, sample interval [s]) pairs used across the tests: the common
# classes at rates from 10x to 167x the class
CLASSES = [(60, 1e-4), (180, 1e-4), (600, 1e-4), (1000, 1e-5), (60, 5e-5), (1000, 1e-4)]


def _steady_amplitude_phase(signal, t, freq):
    """Amplitude and phase of the `freq` component of `signal` by least squares."""
    basis = np.column_stack([np.sin(2 * np.pi * freq * t), np.cos(2 * np.pi * freq * t)])
    (s, c), *_ = np.linalg.lstsq(basis, signal, rcond=None)
    return np.hypot(s, c), np.arctan2(c, s)


def _direct_recursion(x, dt, cfc):
    """The J211-1 Appendix C difference equation written out sample by sample."""
    wd = 2 * np.pi * cfc * 2.0775
    wa = np.tan(wd * dt / 2)
    d = 1 + np.sqrt(2) * wa + wa ** 2
    a0 = wa ** 2 / d
    a1, a2 = 2 * a0, a0
    b1 = -2 * (wa ** 2 - 1) / d
    b2 = (-1 + np.sqrt(2) * wa - wa ** 2) / d

    def one_pass(u):
        # start at rest at the level of the first sample (steady state of a constant)
        y = np.empty_like(u)
        xm1 = xm2 = u[0]
        ym1 = ym2 = u[0]
        for n, xn in enumerate(u):
            y[n] = a0 * xn + a1 * xm1 + a2 * xm2 + b1 * ym1 + b2 * ym2
            xm2, xm1, ym2, ym1 = xm1, xn, ym1, y[n]
        return y

    n_pad = max(int(round(0.01 / dt, 9)), 100)
    n_pad = min(n_pad, len(x) - 1)
    padded = np.concatenate([2 * x[0] - x[n_pad:0:-1], x, 2 * x[-1] - x[-2:-n_pad - 2:-1]])
    y = one_pass(one_pass(padded)[::-1])[::-1]
    return y[n_pad:n_pad + len(x)]


def test_coefficients_follow_j211_appendix_c():
    # the recursion written out by hand agrees with the vectorised filter,
    # padding and initial state included
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(size=700))
    for cfc, dt in [(60, 1e-4), (180, 1e-4), (1000, 1e-5)]:
        np.testing.assert_allclose(cfc_filter(x, dt, cfc), _direct_recursion(x, dt, cfc),
                                   rtol=0, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("cfc, dt", CLASSES)
def test_unit_dc_gain_and_minus_3db_at_fh(cfc, dt):
    b, a = cfc_coefficients(dt, cfc)
    assert b.sum() / a.sum() == pytest.approx(1.0, abs=1e-12)
    assert cfc_magnitude(0.0, dt, cfc) == pytest.approx(1.0, abs=1e-12)
    # J211-1: the two-pass filter is -3 dB at F_H = 1.667 CFC (nominal). The
    # bilinear transform warps frequencies as the rate falls toward 10 x CFC
    # (-2.45 dB at F_H there), so the nominal value is checked at >= 50 x CFC
    gain_db = 20 * np.log10(cfc_magnitude(1.667 * cfc, dt, cfc))
    if 1 / dt >= 50 * cfc:
        assert gain_db == pytest.approx(-3.0, abs=0.1)
    assert -4.0 < gain_db < -2.0


@pytest.mark.parametrize("cfc, dt", CLASSES)
def test_measured_sine_response_matches_analytic(cfc, dt):
    # filter long tones; their steady-state amplitude in the middle of the
    # record is the two-pass gain, and the phase is zero
    t = np.arange(int(0.5 / dt)) * dt
    middle = slice(len(t) // 4, 3 * len(t) // 4)
    for ratio in (0.1, 0.5, 1.0, 1.667, 2.5, 4.0):
        f = ratio * cfc
        y = cfc_filter(np.sin(2 * np.pi * f * t), dt, cfc)
        amp, phase = _steady_amplitude_phase(y[middle], t[middle], f)
        assert amp == pytest.approx(cfc_magnitude(f, dt, cfc), rel=2e-3, abs=2e-5), (cfc, f)
        if amp > 1e-3:
            assert abs(phase) < 1e-3, (cfc, f, phase)


@pytest.mark.parametrize("cfc, dt", CLASSES)
def test_measured_impulse_response_spectrum(cfc, dt):
    # the spectrum of the filtered impulse is the frequency response; the
    # impulse response of a forward-backward filter is symmetric (zero phase)
    n = 1 << 14
    x = np.zeros(n)
    x[n // 2] = 1.0
    h = cfc_filter(x, dt, cfc)
    np.testing.assert_allclose(h[n // 2 - 200:n // 2], h[n // 2 + 200:n // 2:-1], atol=1e-12)
    spectrum = np.fft.rfft(np.roll(h, -n // 2))
    freq = np.fft.rfftfreq(n, dt)
    np.testing.assert_allclose(np.abs(spectrum), cfc_magnitude(freq, dt, cfc), atol=1e-9)
    assert np.abs(spectrum.imag).max() < 1e-9


@pytest.mark.parametrize("cfc, dt", CLASSES)
def test_within_j211_corridor_up_to_cfc(cfc, dt):
    # J211-1 corridor: +0.5 / -1 dB from 0.1 Hz to CFC; checked on the
    # analytic response densely and on measured tones at a few frequencies
    freq = np.linspace(0.1, cfc, 400)
    gain_db = 20 * np.log10(cfc_magnitude(freq, dt, cfc))
    assert gain_db.max() <= 0.5 and gain_db.min() >= -1.0
    t = np.arange(int(0.5 / dt)) * dt
    middle = slice(len(t) // 4, 3 * len(t) // 4)
    for f in (0.2 * cfc, 0.6 * cfc, cfc):
        amp, _ = _steady_amplitude_phase(cfc_filter(np.sin(2 * np.pi * f * t), dt, cfc)[middle],
                                         t[middle], f)
        assert -1.0 <= 20 * np.log10(amp) <= 0.5


def test_cfc60_attenuates_above_fh():
    # at the J211 stop frequencies the CFC 60 filter removes what it must:
    # below -9 dB at 2.5 CFC and still falling
    dt = 1e-4
    gains = 20 * np.log10(cfc_magnitude([2.5 * 60, 5 * 60, 10 * 60], dt, 60))
    assert gains[0] < -9 and gains[1] < gains[0] - 10 and gains[2] < gains[1] - 10


def test_sampling_below_ten_times_cfc_is_an_error():
    with pytest.raises(ValueError, match=r"1000 Hz.*1800 Hz.*CFC 180"):
        cfc_filter(np.zeros(100), 1e-3, 180)
    with pytest.raises(ValueError, match="below 10 x CFC"):
        cfc_magnitude(10.0, 1e-3, 180)
    # exactly ten times the class is allowed
    assert cfc_filter(np.ones(300), 1e-3, 100) == pytest.approx(np.ones(300))


@pytest.mark.parametrize("bad", [[1.0, np.nan, 2.0], [np.inf, 0.0, 1.0]])
def test_non_finite_signal_is_an_error(bad):
    with pytest.raises(ValueError, match="NaN or infinite.*index"):
        cfc_filter(bad, 1e-4, 60)


@pytest.mark.parametrize("dt", [0.0, -1e-4, np.nan])
def test_dt_must_be_positive(dt):
    with pytest.raises(ValueError, match="dt"):
        cfc_filter(np.zeros(10), dt, 60)


def test_other_argument_errors():
    with pytest.raises(ValueError, match="cfc"):
        cfc_filter(np.zeros(10), 1e-4, 0)
    with pytest.raises(ValueError, match="1-D"):
        cfc_filter(np.zeros((3, 3)), 1e-4, 60)
    with pytest.raises(ValueError, match="empty"):
        cfc_filter([], 1e-4, 60)
    with pytest.raises(ValueError, match="non-negative"):
        cfc_magnitude(-1.0, 1e-4, 60)


def test_any_positive_class_is_allowed():
    t = np.arange(2000) * 1e-4
    y = cfc_filter(np.sin(2 * np.pi * 30 * t), 1e-4, 77.5)
    amp, _ = _steady_amplitude_phase(y[500:1500], t[500:1500], 30)
    assert amp == pytest.approx(cfc_magnitude(30, 1e-4, 77.5), rel=2e-3)


def test_padding_length():
    assert cfc_padding(3500, 1e-4) == 100        # 10 ms is 100 samples
    assert cfc_padding(3500, 1e-5) == 1000       # 10 ms is 1000 samples
    assert cfc_padding(3500, 1e-3) == 100        # at least 100
    assert cfc_padding(40, 1e-4) == 39           # capped at len - 1
    assert cfc_padding(1, 1e-4) == 0


def test_ends_keep_level_and_slope():
    # the point reflection continues a straight line across the ends, so a
    # ramp comes out unchanged, ends included; a constant is exact
    t = np.arange(1000) * 1e-4
    ramp = 3.0 - 40.0 * t
    np.testing.assert_allclose(cfc_filter(ramp, 1e-4, 60), ramp, atol=1e-3)
    np.testing.assert_allclose(cfc_filter(np.full(50, -7.5), 1e-4, 60), -7.5, atol=1e-12)


def test_short_signals():
    assert cfc_filter([2.0], 1e-4, 60) == pytest.approx([2.0], rel=1e-12)
    y = cfc_filter([0.0, 1.0, 0.0, -1.0, 0.0], 1e-4, 60)
    assert y.shape == (5,) and np.all(np.isfinite(y))


def test_phaseless_peak_stays_in_place():
    t = np.arange(-0.05, 0.25, 1e-4)
    pulse = -np.exp(-0.5 * ((t - 0.07) / 0.012) ** 2)
    y = cfc_filter(pulse, 1e-4, 60)
    assert t[np.argmin(y)] == pytest.approx(0.07, abs=1e-4)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=300), st.sampled_from([60, 180, 600]))
def test_linear_and_bounded(values, cfc):
    x = np.array(values)
    y = cfc_filter(x, 1e-4, cfc)
    assert y.shape == x.shape and np.all(np.isfinite(y))
    np.testing.assert_allclose(cfc_filter(2.5 * x + 1.0, 1e-4, cfc), 2.5 * y + 1.0,
                               atol=1e-9 * (1 + np.abs(x).max()))


# ---------------------------------------------------------------------------
# a response from impact on, filtered as if preceded by zeros

@pytest.mark.parametrize("cfc, dt", [(60, 1e-4), (180, 1e-4), (60, 1e-3), (1000, 1e-5)])
@pytest.mark.parametrize("n", [30, 150, 2500])
def test_filter_from_rest_equals_filtering_after_zeros(cfc, dt, n):
    # the zeros must outlast the reflection at the start (the padding, 100+ samples)
    from crashctl.filters import cfc_filter_from_rest

    rng = np.random.default_rng(n)
    x = rng.normal(size=n) - 3.0
    zeros = cfc_padding(10 ** 6, dt) + 5
    expected = cfc_filter(np.concatenate([np.zeros(zeros), x]), dt, cfc)[zeros:]
    np.testing.assert_allclose(cfc_filter_from_rest(x, dt, cfc), expected, rtol=0, atol=1e-12)


def test_filter_from_rest_works_along_an_axis_and_is_linear():
    from crashctl.filters import cfc_filter_from_rest

    rng = np.random.default_rng(5)
    X = rng.normal(size=(3, 4, 600))
    Y = cfc_filter_from_rest(X, 1e-4, 60)
    for i in range(3):
        for j in range(4):
            np.testing.assert_allclose(Y[i, j], cfc_filter_from_rest(X[i, j], 1e-4, 60),
                                       rtol=0, atol=1e-13)
    np.testing.assert_allclose(cfc_filter_from_rest(np.moveaxis(X, -1, 0), 1e-4, 60, axis=0),
                               np.moveaxis(Y, -1, 0), rtol=0, atol=1e-13)
    a, b = X[0, 0], X[1, 1]
    np.testing.assert_allclose(cfc_filter_from_rest(2 * a - 3 * b, 1e-4, 60),
                               2 * Y[0, 0] - 3 * Y[1, 1], rtol=0, atol=1e-12)


def test_the_filter_forgets_within_its_memory():
    # a record cut `_memory` samples past a point is filtered there as the whole record
    from crashctl.filters import _memory, cfc_filter_from_rest

    t = np.arange(0.0, 0.3, 1e-4)
    x = np.sin(40 * t) * np.exp(-5 * t) + 0.2 * np.sin(900 * t)
    full = cfc_filter_from_rest(x, 1e-4, 60)
    stop = 800
    cut = cfc_filter_from_rest(x[:stop + _memory(1e-4, 60)], 1e-4, 60)
    np.testing.assert_allclose(cut[:stop + 1], full[:stop + 1], rtol=0, atol=1e-11)


def test_bandwidth_is_j211_table_1():
    from crashctl.filters import cfc_bandwidth

    assert [cfc_bandwidth(c) for c in (60, 180, 600, 1000)] == [100.0, 300.0, 1000.0, 1650.0]
    assert cfc_bandwidth(30) == pytest.approx(50.0)
    # the two-pass filter is close to -3 dB there
    assert 20 * np.log10(cfc_magnitude(cfc_bandwidth(60), 1e-4, 60)) == pytest.approx(-3.0, abs=0.1)
