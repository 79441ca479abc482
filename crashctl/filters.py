"""SAE J211-1 channel frequency class (CFC) filters for crash-test signals.

The CFC filter of SAE J211-1 Appendix C is a second-order Butterworth
low-pass designed by the bilinear transform, run once forward and once
backward over the record so that the result has no phase shift. Because the
two passes multiply, the magnitude response of the filter as applied is the
square of the one-pass biquad's magnitude; `cfc_magnitude` gives it
analytically, for checks against the J211 corridor.
"""

import numbers

import numpy as np
from scipy.signal import lfilter, lfilter_zi

from ._validation import positive_scalar
from .errors import CrashDataError

__all__ = ["cfc_coefficients", "cfc_filter", "cfc_filter_from_rest", "cfc_magnitude",
           "cfc_padding", "cfc_bandwidth"]

# Prewarp factor of J211-1 Appendix C: each pass has its Butterworth corner at
# 2.0775 CFC so that the two-pass response is -3 dB at about 1.667 CFC (F_H).
_CORNER_FACTOR = 2.0775
# The J211 corridor is specified for sampling at least ten times the class.
_MIN_RATE_FACTOR = 10.0


def _check_rate(dt, cfc):
    dt = positive_scalar("dt", dt)
    cfc = positive_scalar("cfc", cfc)
    rate = 1.0 / dt
    if rate < _MIN_RATE_FACTOR * cfc:
        raise CrashDataError(
            f"sampling rate {rate:g} Hz (dt = {dt:g} s) is below 10 x CFC = "
            f"{_MIN_RATE_FACTOR * cfc:g} Hz for CFC {cfc:g}; SAE J211-1 needs at least "
            f"{_MIN_RATE_FACTOR * cfc:g} Hz: use a lower class or resample faster data")
    return dt, cfc


def cfc_coefficients(dt, cfc):
    """Coefficients of the one-pass SAE J211-1 CFC biquad.

    Parameters
    ----------
    dt : float
        Sample interval T [s].
    cfc : float
        Channel frequency class (60, 180, 600 and 1000 are the common ones);
        any positive class is accepted.

    Returns
    -------
    b, a : ndarray
        Numerator ``[a0, a1, a2]`` and denominator ``[1, -b1, -b2]`` in the
        convention of `scipy.signal.lfilter`, for the J211 recursion
        ``Y[n] = a0 X[n] + a1 X[n-1] + a2 X[n-2] + b1 Y[n-1] + b2 Y[n-2]``.

    Raises
    ------
    ValueError
        If `dt` or `cfc` is not positive, or the sampling rate ``1/dt`` is
        below ``10 * cfc``.

    Examples
    --------
    The filter passes a constant unchanged (unit gain at 0 Hz):

    >>> b, a = cfc_coefficients(1e-4, 60)
    >>> round(float(b.sum() / a.sum()), 12)
    1.0
    """
    dt, cfc = _check_rate(dt, cfc)
    wd = 2.0 * np.pi * cfc * _CORNER_FACTOR
    wa = np.tan(wd * dt / 2.0)
    d = 1.0 + np.sqrt(2.0) * wa + wa ** 2
    a0 = wa ** 2 / d
    a1 = 2.0 * a0
    a2 = a0
    b1 = -2.0 * (wa ** 2 - 1.0) / d
    b2 = (-1.0 + np.sqrt(2.0) * wa - wa ** 2) / d
    return np.array([a0, a1, a2]), np.array([1.0, -b1, -b2])


def cfc_padding(n_samples, dt):
    """Number of samples reflected at each end of a record before filtering.

    ISO 6487 Annex A: ``N = max(int(0.01 / dt), 100)``, that is 10 ms of
    signal but at least 100 samples, capped at ``n_samples - 1`` because a
    record cannot be reflected further than its own length.

    Examples
    --------
    >>> cfc_padding(3500, 1e-4), cfc_padding(3500, 1e-5), cfc_padding(50, 1e-4)
    (100, 1000, 49)
    """
    n = _padding(positive_scalar("dt", dt))
    return max(0, min(n, int(n_samples) - 1))


def _padding(dt):
    """ISO 6487 Annex A padding length before the cap by the record's length."""
    # round first: 0.01 / 1e-4 is 99.99999999999999 in floating point
    return max(int(np.floor(round(0.01 / dt, 9))), 100)


def cfc_bandwidth(cfc):
    """The J211-1 upper frequency F_H [Hz] of a channel frequency class.

    SAE J211-1 Table 1 sets F_H = 100, 300, 1000 and 1650 Hz for CFC 60,
    180, 600 and 1000, about 5/3 of the class; the two-pass filter is
    -3 dB there. This is the bandwidth of a filtered channel: a record of
    duration T holds about 2 F_H T independent samples (Nyquist).

    Parameters
    ----------
    cfc : float
        Channel frequency class.

    Returns
    -------
    float

    Examples
    --------
    >>> cfc_bandwidth(60), cfc_bandwidth(1000)
    (100.0, 1650.0)
    """
    cfc = positive_scalar("cfc", cfc)
    return {60.0: 100.0, 180.0: 300.0, 600.0: 1000.0, 1000.0: 1650.0}.get(cfc, 5.0 * cfc / 3.0)


def cfc_filter(signal, dt, cfc):
    """Filter a signal with the phaseless SAE J211-1 CFC filter.

    Parameters
    ----------
    signal : array_like
        Uniformly sampled 1-D signal (any unit; the output has the same unit).
    dt : float
        Sample interval [s].
    cfc : float
        Channel frequency class, e.g. 60 (vehicle structure, integration to
        velocity and crush), 180, 600 or 1000 (J211-1 Table 1). Any positive
        class is accepted.

    Returns
    -------
    ndarray
        The filtered signal, same length as `signal`.

    Raises
    ------
    ValueError
        If `dt` is not positive, `cfc` is not positive, the sampling rate
        ``1/dt`` is below ``10 * cfc``, `signal` is not 1-D, is empty or
        contains NaN or infinite values.

    Notes
    -----
    The biquad of J211-1 Appendix C (see `cfc_coefficients`) runs forward
    over the record and then backward over the result, which cancels its
    phase and squares its magnitude (`cfc_magnitude`).

    End treatment follows ISO 6487 Annex A. Before filtering, ``N`` samples
    (`cfc_padding`: ``max(int(0.01/dt), 100)``, at most ``len(signal) - 1``)
    are added at each end by point reflection about the end value,
    ``2 x[0] - x[i]`` for i = N ... 1 at the start and ``2 x[-1] - x[-1-i]``
    at the end, and cropped again afterwards. The reflection continues the
    signal's level and slope across the ends, so the filter's start-up
    transient falls in the padding rather than in the data. Each pass also
    starts in the steady state of its first input value (as
    `scipy.signal.filtfilt` does), so a constant signal comes out exactly
    unchanged.

    Examples
    --------
    A 20 Hz tone passes a CFC 60 filter almost unchanged (gain 0.999), a
    1 kHz tone is removed:

    >>> import numpy as np
    >>> t = np.arange(0.0, 0.5, 1e-4)
    >>> low = cfc_filter(np.sin(2 * np.pi * 20 * t), 1e-4, 60)
    >>> high = cfc_filter(np.sin(2 * np.pi * 1000 * t), 1e-4, 60)
    >>> round(float(np.abs(low[1000:4000]).max()), 3), float(np.abs(high[1000:4000]).max()) < 1e-3
    (0.999, True)
    """
    b, a = cfc_coefficients(dt, cfc)
    try:
        x = np.asarray(signal, dtype=float)
    except (TypeError, ValueError):
        raise TypeError("signal must be a 1-D array of real numbers") from None
    if x.ndim != 1:
        raise CrashDataError(f"signal must be 1-D, got an array of shape {x.shape}")
    if x.size == 0:
        raise CrashDataError("signal is empty")
    bad = ~np.isfinite(x)
    if bad.any():
        raise CrashDataError(f"signal contains {int(bad.sum())} NaN or infinite value(s) "
                         f"(first at index {int(np.argmax(bad))}); remove or "
                         f"interpolate them before filtering")
    n_pad = cfc_padding(x.size, dt)
    if n_pad:
        head = 2.0 * x[0] - x[n_pad:0:-1]
        tail = 2.0 * x[-1] - x[-2:-n_pad - 2:-1]
        padded = np.concatenate([head, x, tail])
    else:
        padded = x
    zi = lfilter_zi(b, a)
    y, _ = lfilter(b, a, padded, zi=zi * padded[0])
    y = y[::-1]
    y, _ = lfilter(b, a, y, zi=zi * y[0])
    y = y[::-1]
    return y[n_pad:n_pad + x.size].copy()


def cfc_filter_from_rest(signal, dt, cfc, axis=-1):
    """Filter signals that are zero before their first sample, as `cfc_filter` would.

    A model's crash response starts at impact: before it the car moves at
    constant speed and its acceleration is zero, and at impact a damper
    makes it jump. A test is filtered over its whole record, pre-impact
    samples included, and only then cut at impact; this filters a response
    the same way, as if it were preceded by zeros: the forward pass starts
    at rest, the end is padded by ISO 6487 point reflection as in
    `cfc_filter` (with the zeros before the start where the signal is
    shorter than the padding), and the backward pass starts in the steady
    state of its first value. The filter is linear, so it may be applied
    to responses and their parameter derivatives alike.

    Parameters
    ----------
    signal : array_like
        Uniformly sampled signals, time along `axis`; the first sample is
        the first at or after the start (impact).
    dt : float
        Sample interval [s].
    cfc : float
        Channel frequency class.
    axis : int, optional
        The time axis (default the last).

    Returns
    -------
    ndarray
        The filtered signals, the shape of `signal`.

    Raises
    ------
    CrashDataError
        If the sampling rate is below ``10 * cfc``.

    Examples
    --------
    A step at t = 0 is smoothed on both sides of the jump, unlike a step
    given to `cfc_filter`, whose start it would hold level:

    >>> import numpy as np
    >>> step = np.ones(500)
    >>> round(float(cfc_filter_from_rest(step, 1e-4, 60)[0]), 2), round(float(cfc_filter(step, 1e-4, 60)[0]), 9)
    (0.51, 1.0)
    >>> padded = cfc_filter(np.concatenate([np.zeros(200), step]), 1e-4, 60)[200:]
    >>> bool(np.allclose(cfc_filter_from_rest(step, 1e-4, 60), padded, rtol=0, atol=1e-12))
    True
    """
    b, a = cfc_coefficients(dt, cfc)
    x = np.moveaxis(np.asarray(signal, dtype=float), axis, -1)
    n = x.shape[-1]
    if n == 0:
        raise CrashDataError("signal is empty")
    n_pad = _padding(float(dt))
    # the reflection reaches back n_pad samples, into the zeros before a short signal
    lead = max(0, n_pad + 1 - n)
    if lead:
        x = np.concatenate([np.zeros(x.shape[:-1] + (lead,)), x], axis=-1)
    tail = 2.0 * x[..., -1:] - x[..., -2:-n_pad - 2:-1]
    y = lfilter(b, a, np.concatenate([x, tail], axis=-1), axis=-1)
    y = y[..., ::-1]
    y, _ = lfilter(b, a, y, axis=-1, zi=lfilter_zi(b, a) * y[..., :1])
    return np.moveaxis(y[..., ::-1][..., lead:lead + n], -1, axis)


def _memory(dt, cfc, tol=1e-12):
    """Samples after which the one-pass biquad's response has decayed below `tol` of its start."""
    b, a = cfc_coefficients(dt, cfc)
    radius = float(np.max(np.abs(np.roots(a))))
    # a repeated or close pair of poles grows like (1 + k) r^k: a margin of ten
    return int(np.ceil(np.log(tol) / np.log(radius))) + 10


def cfc_magnitude(freq, dt, cfc):
    """Analytic magnitude response of the two-pass CFC filter.

    Parameters
    ----------
    freq : float or array_like
        Frequencies [Hz], from 0 to the Nyquist frequency ``1 / (2 dt)``.
    dt : float
        Sample interval [s].
    cfc : float
        Channel frequency class.

    Returns
    -------
    float or ndarray
        Gain ``|H(exp(j 2 pi f dt))|**2`` (linear, not dB) of the one-pass
        biquad squared, which is the gain of `cfc_filter` (forward plus
        backward pass). ``20 * log10`` of it gives dB.

    Examples
    --------
    Flat at low frequency, about -3 dB at ``F_H = 1.667 CFC``:

    >>> import numpy as np
    >>> gain = cfc_magnitude([0.0, 60.0, 100.0], 1e-4, 60)
    >>> (np.round(20 * np.log10(gain), 2) + 0.0).tolist()
    [0.0, -0.45, -3.01]
    """
    b, a = cfc_coefficients(dt, cfc)
    try:
        f = np.asarray(freq, dtype=float)
    except (TypeError, ValueError):
        raise TypeError("freq must be a real number or an array of real numbers") from None
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise CrashDataError("freq must be finite and non-negative [Hz]")
    z = np.exp(-1j * 2.0 * np.pi * f * dt)
    h = np.polyval(b[::-1], z) / np.polyval(a[::-1], z)
    gain = np.abs(h) ** 2
    return float(gain) if isinstance(freq, numbers.Real) else gain
