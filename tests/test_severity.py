"""Pulse severity metrics: OLC, ESW, v0/t_m and t_m against closed forms and a brute force.

The square pulse. A vehicle decelerated at a constant A for a time T from v0 (velocity
v0 − A t, then v0 − A T), with the free-flight and restraint distances d1 = 65 mm and
d2 = 235 mm:

- Free flight. The occupant moves on at v0, so its displacement relative to the vehicle
  is ½ A t²: t1 = √(2 d1 / A), if t1 <= T.
- Restraint within the pulse (t2 <= T). Relative to the vehicle the occupant starts at
  the velocity A t1 and decelerates at OLC − A until the relative velocity is zero:
  (OLC − A)(t2 − t1) = A t1, over the relative distance ½ A t1 (t2 − t1) = d2. So
  t2 − t1 = 2 d2 / (A t1) and OLC = A + A² t1² / (2 d2) = A (1 + d1 / d2) = A · 300/235,
  with t2 = t1 (1 + d2 / d1). This holds while t2 <= T, i.e. A T² >= 2 (d1 + d2)² / d1.
- The pulse ends during the restraint (t1 <= T < t2). The vehicle then moves at
  V_f = v0 − A T; with u = t2 − t1, OLC u = A T and the relative distance over [t1, t2]
  is ½ A (T u − (T − t1)²) = d2, so u = (2 d2 / A + (T − t1)²) / T and
  OLC = A T / u = A T² / (2 d2 / A + (T − t1)²); at t2 = T the two forms agree.
- The pulse ends during the free flight (T < t1). The relative displacement grows at
  A T after T: t1 = T + (d1 − ½ A T²) / (A T), and the restraint takes the occupant from
  v0 to V_f over d2 at a constant deceleration: OLC = (A T)² / (2 d2) = ΔV² / (2 d2).
"""

import numpy as np
import pytest
from scipy.optimize import brentq

import crashctl as cc
from crashctl import severity
from crashctl.errors import CrashDataError, ModelError
from crashctl.severity import (OLC_FREE_FLIGHT as D1, OLC_RESTRAINT as D2, equivalent_square_wave,
                               mean_deceleration_to_stop, occupant_load_criterion,
                               pulse_severity, time_to_zero_velocity)


def square_olc(A, T):
    """OLC [m/s²], t1, t2 of a square pulse of deceleration A over T (module docstring)."""
    t1 = np.sqrt(2 * D1 / A)
    if t1 > T:
        t1 = T + (D1 - 0.5 * A * T * T) / (A * T)
        u = 2 * D2 / (A * T)
        return A * T / u, t1, t1 + u
    if A * T * T >= 2 * (D1 + D2) ** 2 / D1:
        return A * (1 + D1 / D2), t1, t1 * (1 + D2 / D1)
    u = (2 * D2 / A + (T - t1) ** 2) / T
    return A * T / u, t1, t1 + u


def square_motion(A, T, v0, t):
    """Exact velocity, displacement and acceleration of the square pulse at times t."""
    inside = t <= T
    v = np.where(inside, v0 - A * t, v0 - A * T)
    x = np.where(inside, v0 * t - 0.5 * A * t * t, v0 * T - 0.5 * A * T * T + (v0 - A * T) * (t - T))
    a = np.where(inside, -A, 0.0)
    return v, x, a


G = cc.G0
# (A, T): restraint inside the pulse, the pulse ending during the restraint, during free flight
SQUARE_CASES = [(30 * G, 0.12), (20 * G, 0.060), (15 * G, 0.012)]


@pytest.mark.parametrize("A, T", SQUARE_CASES)
def test_olc_of_square_pulses_matches_the_closed_form(A, T):
    v0 = 20.0
    expected, t1, t2 = square_olc(A, T)
    # a grid on which T is a sample and neither t1 nor t2 falls in the step after T, where
    # the sampled acceleration's jump would spoil the velocity's interpolant
    t = np.linspace(0.0, 0.4, 40001)
    assert not (T < t1 < T + 1e-5 or T < t2 < T + 1e-5)
    v, x, a = square_motion(A, T, v0, t)
    r = occupant_load_criterion(t, a, velocity=v, displacement=x)
    assert r.value == pytest.approx(expected, rel=1e-10)
    assert r.t1 == pytest.approx(t1, rel=1e-10) and r.t2 == pytest.approx(t2, rel=1e-10)
    assert r.value_g == pytest.approx(expected / G, rel=1e-10) and r.defined


def test_olc_of_a_long_square_pulse_is_a_times_300_over_235():
    A = 25 * G
    assert square_olc(A, 1.0)[0] == pytest.approx(A * 300 / 235, rel=1e-15)
    # the three closed forms join continuously where the cases meet
    T_join = np.sqrt(2 * (D1 + D2) ** 2 / D1 / A)
    below, above = square_olc(A, T_join * (1 - 1e-9)), square_olc(A, T_join * (1 + 1e-9))
    assert below[0] == pytest.approx(above[0], rel=1e-7)
    T_free = np.sqrt(2 * D1 / A)
    assert square_olc(A, T_free * (1 - 1e-9))[0] == pytest.approx(
        square_olc(A, T_free * (1 + 1e-9))[0], rel=1e-7)


def test_olc_from_the_sampled_acceleration_alone():
    """The trapezoidal rule spreads the end of a square pulse over one step h, which moves
    the velocity change by at most A h / 2: the OLC is within a few h / T of the closed
    form."""
    A, T, v0, h = 20 * G, 0.060, 20.0, 1e-5
    t = np.arange(0.0, 0.3 + h / 2, h)
    a = np.where(t <= T, -A, 0.0)
    expected = square_olc(A, T)[0]
    assert occupant_load_criterion(t, a, v0).value == pytest.approx(expected, rel=3 * h / T)


def half_sine(A, T, v0):
    """Velocity and displacement of a = −A sin(π t / T) on [0, T], 0 after (closed form)."""
    w = np.pi / T

    def velocity(t):
        t = np.minimum(t, T) if np.ndim(t) else min(t, T)
        return v0 - A / w * (1 - np.cos(w * t))

    def displacement(t):
        tt = np.minimum(t, T) if np.ndim(t) else min(t, T)
        inside = v0 * tt - A / w * (tt - np.sin(w * tt) / w)
        return inside + velocity(T) * (t - tt)

    return velocity, displacement


def half_sine_olc(A, T, v0):
    V, X = half_sine(A, T, v0)
    t1 = brentq(lambda t: v0 * t - X(t) - D1, 1e-9, 1.0, xtol=1e-16, rtol=1e-15)
    x1 = X(t1)
    t2 = brentq(lambda t: 0.5 * (v0 + V(t)) * (t - t1) - (X(t) - x1) - D2, t1 + 1e-9, 2.0,
                xtol=1e-16, rtol=1e-15)
    return (v0 - V(t2)) / (t2 - t1), t1, t2


@pytest.mark.parametrize("A, T, v0", [(40 * G, 0.10, 15.86), (25 * G, 0.08, 11.0),
                                      (50 * G, 0.05, 13.0)])
def test_olc_of_half_sine_pulses_matches_the_closed_form(A, T, v0):
    expected, t1, t2 = half_sine_olc(A, T, v0)
    V, X = half_sine(A, T, v0)
    t = np.linspace(0.0, 0.4, 4001)
    a = np.where(t <= T, -A * np.sin(np.pi * t / T), 0.0)
    exact = occupant_load_criterion(t, a, velocity=V(t), displacement=X(t))
    # the Hermite interpolants between samples are exact to O(h⁴) of a smooth pulse
    assert exact.value == pytest.approx(expected, rel=1e-8)
    assert exact.t1 == pytest.approx(t1, rel=1e-8) and exact.t2 == pytest.approx(t2, rel=1e-8)
    # from the sampled acceleration: the trapezoidal rule is O(h²) on the smooth pulse
    sampled = occupant_load_criterion(t, a, v0)
    assert sampled.value == pytest.approx(expected, rel=1e-4)


def brute_force_olc(time, velocity, v0, refine=50):
    """OLC on a grid `refine` times finer, by first crossings with linear interpolation.

    The velocity is taken linear between the samples and the displacement is its exact
    integral, the trapezoidal rule that `Pulse.integrate` applies at the samples; no
    Hermite interpolant, no root finder of the implementation under test.
    """
    t = np.interp(np.arange((time.size - 1) * refine + 1) / refine, np.arange(time.size), time)
    v = np.interp(t, time, velocity)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:]) * np.diff(t))])

    def crossing(f, start=0):
        k = start + int(np.argmax(f[start:] >= 0))
        s = -f[k - 1] / (f[k] - f[k - 1])
        return k, t[k - 1] + s * (t[k] - t[k - 1]), s

    k1, t1, s = crossing(v0 * t - x - D1)
    x1 = x[k1 - 1] + s * (x[k1] - x[k1 - 1])
    k2, t2, s = crossing(0.5 * (v0 + v) * (t - t1) - (x - x1) - D2, k1)
    v2 = v[k2 - 1] + s * (v[k2] - v[k2 - 1])
    return (v0 - v2) / (t2 - t1), t1, t2


@pytest.mark.parametrize("pulse", [cc.datasets.nhtsa_10146, cc.datasets.camry_9692,
                                   cc.datasets.camry_8545])
def test_olc_of_the_shipped_tests_agrees_with_a_brute_force(pulse):
    p = pulse()
    kin = p.integrate()
    value, t1, t2 = brute_force_olc(kin.time, kin.velocity, kin.v0)
    r = pulse_severity(kin).olc
    # between samples the two interpolate the velocity differently (cubic Hermite, linear),
    # by at most h² max|a'| / 8, which moves the OLC by about that over the velocity change
    h = kin.time[1] - kin.time[0]
    tol = float(h * h * np.abs(np.diff(np.asarray(kin.acceleration)) / h).max() / 8
                / (kin.v0 - r.velocity_t2))
    assert r.value == pytest.approx(value, rel=max(tol, 1e-6))
    assert r.t1 == pytest.approx(t1, rel=max(tol, 1e-6))
    assert r.t2 == pytest.approx(t2, rel=max(tol, 1e-6))
    # the pure function on the raw arrays gives the same, and so does velocity= alone
    assert occupant_load_criterion(p.time, p.acceleration, p.v0).value == pytest.approx(
        r.value, rel=1e-12)
    assert occupant_load_criterion(kin.time, velocity=kin.velocity).value == pytest.approx(
        r.value, rel=1e-4)


def test_severity_of_10146_is_consistent_with_its_crash_metrics():
    kin = cc.datasets.nhtsa_10146().integrate()
    s = pulse_severity(kin)
    m = kin.metrics
    assert s.time_to_zero_velocity == pytest.approx(m.time_of_max_crush, rel=1e-12)
    assert s.max_crush == pytest.approx(m.max_crush, rel=1e-12)
    assert s.esw == pytest.approx(kin.v0 ** 2 / (2 * m.max_crush), rel=1e-12)
    assert s.mean_deceleration_to_stop == pytest.approx(kin.v0 / m.time_of_max_crush, rel=1e-12)
    # the pure functions agree with the convenience
    t, a, v0 = kin.time, kin.acceleration, kin.v0
    assert equivalent_square_wave(t, a, v0) == pytest.approx(s.esw, rel=1e-12)
    assert mean_deceleration_to_stop(t, a, v0) == pytest.approx(s.mean_deceleration_to_stop,
                                                                rel=1e-12)
    assert time_to_zero_velocity(t, a, v0) == pytest.approx(s.time_to_zero_velocity, rel=1e-12)
    # the ordering of a real, front-loaded pulse: its OLC exceeds both square waves, the
    # crush-matched ESW is below the time-matched v0/t_m when C > v0 t_m / 2
    assert s.olc.value > s.mean_deceleration_to_stop
    assert (s.esw < s.mean_deceleration_to_stop) == (m.max_crush > kin.v0 * m.time_of_max_crush / 2)
    d = s.as_dict()
    assert d["olc"] == s.olc.value and d["olc_reason"] == ""


def test_half_sine_esw_mean_deceleration_and_time_to_zero_velocity():
    A, T, v0 = 40 * G, 0.10, 15.0
    V, X = half_sine(A, T, v0)
    w = np.pi / T
    t_m = np.arccos(1 - v0 * w / A) / w          # v0 = A/w (1 − cos(w t_m)), inside the pulse
    C = X(t_m)
    t = np.linspace(0.0, 0.2, 2001)
    a = np.where(t <= T, -A * np.sin(w * t), 0.0)
    assert time_to_zero_velocity(t, a, velocity=V(t)) == pytest.approx(t_m, rel=1e-9)
    assert equivalent_square_wave(t, a, velocity=V(t), displacement=X(t)) == pytest.approx(
        v0 ** 2 / (2 * C), rel=1e-9)
    assert mean_deceleration_to_stop(t, a, velocity=V(t)) == pytest.approx(v0 / t_m, rel=1e-9)


def test_a_model_response_is_measured_with_its_exact_kinematics():
    model = cc.Kelvin(k=7e5, c=2e4, m=1700.0)
    r = model.crash(cc.kmh(56))
    s = pulse_severity(r)
    assert s.time_to_zero_velocity == pytest.approx(r.metrics.time_of_max_crush, rel=1e-9)
    # the same pulse sampled finely and integrated by the trapezoidal rule agrees to O(h²)
    t = np.linspace(0.0, r.time[-1], 20001)
    fine = model.crash(cc.kmh(56), t=t)
    assert occupant_load_criterion(t, fine.acceleration, fine.v0).value == pytest.approx(
        s.olc.value, rel=1e-5)


def test_olc_is_nan_with_a_reason_when_the_record_ends_too_early():
    A, v0 = 20 * G, 20.0
    t1 = np.sqrt(2 * D1 / A)
    t = np.linspace(0.0, 0.9 * t1, 201)
    r = occupant_load_criterion(t, np.full(t.size, -A), v0)
    assert np.isnan(r.value) and np.isnan(r.t1) and not r.defined
    assert "free flight does not end within the record" in r.reason
    t = np.linspace(0.0, 1.5 * t1, 201)
    r = occupant_load_criterion(t, np.full(t.size, -A), v0)
    assert np.isnan(r.value) and r.t1 == pytest.approx(t1, rel=1e-9)
    assert "restraint phase does not end" in r.reason
    s = pulse_severity((t, np.full(t.size, -A), v0))
    assert "restraint phase" in s.report() and np.isnan(s.olc_g)
    # a pulse that never stops the car has no t_m, ESW or v0/t_m
    assert np.isnan(s.time_to_zero_velocity) and np.isnan(s.esw) and np.isnan(
        s.mean_deceleration_to_stop_g)


def test_bad_inputs_are_named():
    t = np.linspace(0.0, 0.1, 11)
    a = np.full(11, -100.0)
    with pytest.raises(ModelError, match="free_flight must be a finite positive distance"):
        occupant_load_criterion(t, a, 10.0, free_flight=-0.065)
    with pytest.raises(CrashDataError, match="v0"):
        occupant_load_criterion(t, a)
    with pytest.raises(CrashDataError, match="v0 must be a finite positive"):
        occupant_load_criterion(t, a, -10.0)
    bad = a.copy()
    bad[3] = np.nan
    with pytest.raises(CrashDataError, match="non-finite"):
        equivalent_square_wave(t, bad, 10.0)
    with pytest.raises(CrashDataError, match="strictly increasing"):
        time_to_zero_velocity(t[::-1], a, 10.0)
    with pytest.raises(CrashDataError, match="acceleration"):
        severity.mean_deceleration_to_stop(t)
    with pytest.raises(TypeError, match="Kinematics"):
        pulse_severity([1, 2, 3])


@pytest.mark.parametrize("pulse", [cc.datasets.nhtsa_10146, cc.datasets.camry_9692,
                                   cc.datasets.camry_8545])
def test_severity_agrees_with_crashmetrics(pulse):
    """An independent implementation of the Euro NCAP OLC: crashmetrics takes the
    velocity linear between samples (crashctl the cubic Hermite), finds the times by
    bisection (crashctl by Brent's method) and quotes g as 9.81 m/s²."""
    crashmetrics_pulse = pytest.importorskip("crashmetrics.pulse")
    p = pulse()
    theirs = crashmetrics_pulse.olc(p.time, p.acceleration, p.v0)
    ours = occupant_load_criterion(p.time, p.acceleration, p.v0)
    # the two interpolants differ by at most h² max|a'| / 8 between samples; the first
    # order change of the OLC with t2 vanishes, since t2 is where the occupant's relative
    # velocity is zero, so the OLC agrees to rounding and t2 to that bound
    h = p.time[1] - p.time[0]
    tol = float(h * h * np.abs(np.diff(p.acceleration) / h).max() / 8 / (p.v0 - ours.velocity_t2))
    assert ours.value == pytest.approx(theirs.value_si, rel=1e-8)
    assert ours.t1 == pytest.approx(theirs.t1, rel=1e-9)
    assert ours.t2 == pytest.approx(theirs.t2, rel=tol)
    assert ours.value_g == pytest.approx(theirs.value * 9.81 / G, rel=1e-8)
    # the stopping metrics of the same pulse: t_m within a fraction of a step, and so the
    # square waves
    summary = crashmetrics_pulse.pulse_summary(p.time, p.acceleration, p.v0)
    t_m = time_to_zero_velocity(p.time, p.acceleration, p.v0)
    assert t_m == pytest.approx(summary.time_to_zero_velocity, abs=0.1 * h)
    assert mean_deceleration_to_stop(p.time, p.acceleration, p.v0) == pytest.approx(
        summary.mean_deceleration, rel=0.1 * h / t_m)
    assert equivalent_square_wave(p.time, p.acceleration, p.v0) == pytest.approx(
        p.v0 ** 2 / (2 * summary.max_displacement), rel=1e-8)
