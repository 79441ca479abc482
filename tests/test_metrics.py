"""Crash metrics (crashctl.metrics) on kinematics whose metrics are known in closed form.

Spring-mass and Kelvin models have analytic kinematics; the metrics are derived in this
file from the equations of motion, not from the code. The metric functions locate events
between samples (cubic Hermite for the velocity zero, linear interpolation for the end of
deceleration); the tolerances below are the interpolation error bounds for the grid used,
so a test on a coarse grid shows the sub-sample accuracy and would catch a lost order.
"""

import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq, minimize_scalar

from crashctl import G0
from crashctl.metrics import (CrashMetrics, crash_metrics, hermite_interpolate, separation_time,
                              time_of_max_crush)

FIELDS = ["v0", "mass", "max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
          "restitution", "delta_v", "peak_deceleration", "time_of_peak_deceleration",
          "mean_deceleration", "energy_absorbed", "energy_dissipated"]


# -- analytic kinematics ---------------------------------------------------------------

def spring_mass(w, v0, t):
    return v0 / w * np.sin(w * t), v0 * np.cos(w * t), -v0 * w * np.sin(w * t)


class KelvinClosedForm:
    """m x'' + c x' + k x = 0, x(0) = 0, x'(0) = v0, for any damping except critical.

    With the roots r1, r2 of m s^2 + c s + k: x = v0 (e^{r1 t} - e^{r2 t}) / (r1 - r2)
    (real for both real and complex-conjugate roots), so every derivative is explicit and
    |x^(n)(t)| <= M_n = v0 (|r1|^n + |r2|^n) / |r1 - r2| for t >= 0 (Re r < 0).
    """

    def __init__(self, k, c, m, v0):
        self.k, self.c, self.m, self.v0 = k, c, m, v0
        disc = complex(c * c - 4 * k * m) ** 0.5
        self.r1, self.r2 = (-c + disc) / (2 * m), (-c - disc) / (2 * m)
        self.w = math.sqrt(k / m)
        self.zeta = c / (2 * math.sqrt(k * m))

    def derivative(self, n, t):
        t = np.asarray(t, dtype=float)
        r1, r2 = self.r1, self.r2
        return (self.v0 * (r1 ** n * np.exp(r1 * t) - r2 ** n * np.exp(r2 * t)) / (r1 - r2)).real

    def kinematics(self, t):
        return self.derivative(0, t), self.derivative(1, t), self.derivative(2, t)

    def bound(self, n, t=0.0):
        """M_n(t) >= max |x^(n)(s)| over s >= t (the modes decay)."""
        r1, r2 = self.r1, self.r2
        return self.v0 * (abs(r1) ** n * math.exp(r1.real * t) + abs(r2) ** n * math.exp(r2.real * t)) \
            / abs(r1 - r2)

    # --- the metrics, derived here ---
    @property
    def t_m(self):
        """v = 0: r1 e^{r1 t} = r2 e^{r2 t}. Underdamped (zeta < 1), with sigma = zeta w and
        wd = w sqrt(1 - zeta^2): v ~ e^{-sigma t} (cos wd t - sigma/wd sin wd t), so
        tan(wd t_m) = wd / sigma. Overdamped: t_m = ln(r2 / r1) / (r1 - r2)."""
        if self.zeta < 1:
            sigma, wd = self.zeta * self.w, self.w * math.sqrt(1 - self.zeta ** 2)
            return math.atan2(wd, sigma) / wd
        r1, r2 = self.r1.real, self.r2.real
        return math.log(r2 / r1) / (r1 - r2)

    @property
    def max_crush(self):
        return float(self.derivative(0, self.t_m))

    @property
    def t_sep(self):
        """First t > t_m with c v + k x = 0 (the spring and damper force vanish: a = 0),
        found by root bracketing on the closed form."""
        f = lambda t: self.c * self.derivative(1, t) + self.k * self.derivative(0, t)  # noqa: E731
        lo = self.t_m
        step = 0.05 * self.t_m
        hi = lo + step
        while f(hi) > 0:  # c v + k x > 0 while decelerating
            lo, hi = hi, hi + step
        return brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)

    @property
    def rebound_velocity(self):
        return float(self.derivative(1, self.t_sep))

    def peak(self, t_end):
        """Largest deceleration on [0, t_end]: dense scan, then Brent in the best bracket."""
        grid = np.linspace(0.0, t_end, 100001)
        a = self.derivative(2, grid)
        i = int(np.argmin(a))
        if i == 0:
            return float(-a[0]), 0.0
        f = lambda t: float(self.derivative(2, t))  # noqa: E731
        res = minimize_scalar(f, bracket=(grid[i - 1], grid[i], grid[i + 1]), method="brent",
                              options={"xtol": 1e-14})
        return float(-res.fun), float(res.x)


def tolerances(model, h):
    """Error bounds of the metrics for sample spacing h (margin 2 on the first-order terms).

    - t_m is the root of the cubic Hermite interpolant of v (slopes a): |v - H| <=
      h^4/384 max|v''''| = h^4 M_5 / 384, so |dt_m| <= that / |a(t_m)|.
    - C is the Hermite interpolant of x (slopes v) at t_m: h^4 M_4 / 384, plus
      |a| dt_m^2 / 2 because x' = 0 there.
    - t_sep is the zero of the linear interpolant of a: |a - L| <= h^2/8 max|a''| =
      h^2 M_4 / 8, so |dt_sep| <= that / |a'(t_sep)|.
    - v' is the Hermite interpolant of v at t_sep: h^4 M_5 / 384, plus
      |a'| dt_sep^2 / 2 because v' is a minimum (a = 0 there).
    - the peak deceleration is the vertex of the parabola through the lowest sample and its
      neighbours: |a - P| <= max|a^(3)| max|(t - t0)(t - t1)(t - t2)| / 6 = h^3 M_5 / (9 sqrt 3),
      its time to about h^2 M_5 / |a''(t_peak)|. A peak on the first sample (t = 0) is the
      sample itself; a purely sampled peak would be off by up to h^2 max|a''| / 8.
    """
    a_tm = abs(float(model.derivative(2, model.t_m)))
    da_sep = abs(float(model.derivative(3, model.t_sep)))
    M = model.bound
    at_m, at_sep = max(model.t_m - h, 0.0), max(model.t_sep - h, 0.0)   # the bracketing intervals
    dt_m = 2 * h ** 4 * M(5, at_m) / 384 / a_tm
    dC = 2 * h ** 4 * M(4, at_m) / 384 + M(2, at_m) * dt_m ** 2
    dt_sep = 2 * h ** 2 * M(4, at_sep) / 8 / da_sep
    dv = 2 * h ** 4 * M(5, at_sep) / 384 + M(3, at_sep) * dt_sep ** 2
    _, t_peak = model.peak(model.t_sep)
    at_p = max(t_peak - h, 0.0)
    peak = 2 * h ** 3 * M(5, at_p) / (9 * math.sqrt(3))
    dt_peak = 2 * h ** 2 * M(5, at_p) / max(abs(float(model.derivative(4, t_peak))), 1e-300)
    return dict(t_m=dt_m, C=dC, t_sep=dt_sep, v=dv, peak=peak, t_peak=dt_peak,
                peak_sampled=h ** 2 * M(4) / 8)


# -- spring-mass -------------------------------------------------------------------------

@pytest.mark.parametrize("n", [50, 101, 200])
def test_spring_mass_metrics_on_a_coarse_grid(n):
    w, v0, m = 20.0, 10.0, 1200.0
    t = np.linspace(0.0, 1.3 * np.pi / w, n)
    h = t[1]
    met = crash_metrics(t, *spring_mass(w, v0, t), mass=m)
    assert isinstance(met, CrashMetrics)
    # Hermite bounds (|x^(n)| <= v0 w^(n-1)): t_m to h^4 w^2 / 384 (margin 2). Separation:
    # the linear interpolation error of a is |a''(xi)| h^2 / 8 with a'' = v0 w^3 sin(w t),
    # which vanishes at pi / w, so |a''(xi)| <= v0 w^4 h and |dt_sep| <= w^2 h^3 / 8 (margin 8)
    tol_tm = 2 * h ** 4 * w ** 2 / 384
    tol_v = 2 * h ** 4 * w ** 4 * v0 / 384
    assert met.time_of_max_crush == pytest.approx(np.pi / (2 * w), abs=tol_tm)
    assert met.max_crush == pytest.approx(v0 / w, abs=2 * h ** 4 * w ** 3 * v0 / 384)
    assert met.separation_time == pytest.approx(np.pi / w, abs=h ** 3 * w ** 2)
    assert met.rebound_velocity == pytest.approx(-v0, abs=tol_v + 1e-13)
    assert met.restitution == pytest.approx(1.0, abs=tol_v / v0 + 1e-14)
    assert met.delta_v == pytest.approx(2 * v0, abs=tol_v + 1e-13)
    assert met.mean_deceleration == pytest.approx(2 * v0 / (np.pi / w),
                                                  rel=tol_v / v0 + h ** 3 * w ** 3 / np.pi)
    # peak v0 w at pi / (2 w), from the parabola through three samples: third order in h
    # (|a^(3)| <= v0 w^4), its time second order
    tol_peak = 2 * h ** 3 * v0 * w ** 4 / (9 * math.sqrt(3))
    assert met.peak_deceleration == pytest.approx(v0 * w, abs=tol_peak)
    assert met.time_of_peak_deceleration == pytest.approx(np.pi / (2 * w), abs=2 * h ** 2 * w)
    assert abs(met.peak_deceleration - v0 * w) < 1e-2 * h ** 2 * v0 * w ** 3 / 8  # not a sample
    assert met.peak_deceleration_g == pytest.approx(met.peak_deceleration / 9.80665, rel=1e-15)
    assert met.energy_absorbed == pytest.approx(0.5 * m * v0 ** 2, rel=1e-15)
    assert met.energy_dissipated == pytest.approx(0.0, abs=2.5 * tol_v / v0 * met.energy_absorbed)
    # sub-sample: errors far below the sample spacing
    assert abs(met.time_of_max_crush - np.pi / (2 * w)) < 1e-4 * h


def test_spring_mass_docstring_example_fine_grid():
    w, v0 = 20.0, 10.0
    t = np.linspace(0, 0.3, 3001)
    met = crash_metrics(t, *spring_mass(w, v0, t), mass=1000.0)
    assert met.max_crush == pytest.approx(0.5, abs=1e-12)
    assert met.time_of_max_crush == pytest.approx(np.pi / 40, abs=1e-12)
    assert met.separation_time == pytest.approx(np.pi / 20, abs=1e-9)
    assert met.restitution == pytest.approx(1.0, abs=1e-12)


# -- Kelvin, closed form ---------------------------------------------------------------------

KELVINS = [
    dict(k=4e5, c=8e3, m=1000.0, v0=10.0),          # zeta = 0.2
    dict(k=5e5, c=1.5e4, m=1000.0, v0=15.6),        # zeta = 0.34
    dict(k=1e6, c=6e4, m=1500.0, v0=9.7),           # zeta = 0.77, peak at t = 0
    dict(k=2e5, c=8e4, m=1000.0, v0=12.0),          # zeta = 2.8, overdamped
]


def test_kelvin_closed_forms_are_self_consistent():
    """Independent checks of the reference itself (equation of motion, derived identities)."""
    for p in KELVINS:
        kc = KelvinClosedForm(**p)
        t = np.linspace(0, 0.3, 7)
        x, v, a = kc.kinematics(t)
        np.testing.assert_allclose(p["m"] * a + p["c"] * v + p["k"] * x, 0,
                                   atol=1e-9 * p["k"] * np.abs(x).max())
        assert kc.derivative(0, 0.0) == pytest.approx(0, abs=1e-15)
        assert kc.derivative(1, 0.0) == pytest.approx(p["v0"])
        assert abs(kc.derivative(1, kc.t_m)) < 1e-12 * p["v0"]
        # for every Kelvin model the deceleration ends at exactly twice t_m
        assert kc.t_sep == pytest.approx(2 * kc.t_m, rel=1e-12)
        if kc.zeta < 1:  # textbook: C = (v0 / w) e^{-zeta w t_m}, e = e^{-zeta w t_sep}
            sigma = kc.zeta * kc.w
            assert kc.max_crush == pytest.approx(p["v0"] / kc.w * np.exp(-sigma * kc.t_m), rel=1e-12)
            assert -kc.rebound_velocity / p["v0"] == pytest.approx(np.exp(-sigma * kc.t_sep), rel=1e-12)


@pytest.mark.parametrize("n", [50, 100, 200])
@pytest.mark.parametrize("params", KELVINS, ids=["zeta0.2", "zeta0.34", "zeta0.77", "overdamped"])
def test_kelvin_metrics_on_coarse_grids_are_sub_sample_accurate(params, n):
    kc = KelvinClosedForm(**params)
    t = np.linspace(0.0, 1.4 * kc.t_sep, n)
    h = t[1] - t[0]
    tol = tolerances(kc, h)
    met = crash_metrics(t, *kc.kinematics(t), mass=params["m"])
    v0 = params["v0"]
    assert abs(met.time_of_max_crush - kc.t_m) <= tol["t_m"]
    assert abs(met.max_crush - kc.max_crush) <= tol["C"]
    assert abs(met.separation_time - kc.t_sep) <= tol["t_sep"]
    assert abs(met.rebound_velocity - kc.rebound_velocity) <= tol["v"]
    e = -kc.rebound_velocity / v0
    assert abs(met.restitution - e) <= tol["v"] / v0
    assert met.delta_v == pytest.approx(v0 * (1 + e), abs=tol["v"])
    assert met.mean_deceleration == pytest.approx(v0 * (1 + e) / kc.t_sep,
                                                  rel=tol["t_sep"] / kc.t_sep + tol["v"] / v0)
    peak, t_peak = kc.peak(kc.t_sep)
    if kc.zeta >= 0.5:  # a'(0) = v0 (c^2/m - k)/m >= 0: the deceleration is largest at impact
        assert t_peak == 0.0 and met.time_of_peak_deceleration == 0.0
        assert met.peak_deceleration == pytest.approx(params["c"] * v0 / params["m"], rel=1e-14)
    else:
        assert abs(met.peak_deceleration - peak) <= tol["peak"]
        assert abs(met.time_of_peak_deceleration - t_peak) <= tol["t_peak"]
        assert tol["peak"] < 0.1 * tol["peak_sampled"]
    energy = 0.5 * params["m"] * v0 ** 2
    assert met.energy_absorbed == pytest.approx(energy, rel=1e-15)
    assert met.energy_dissipated == pytest.approx((1 - met.restitution ** 2) * energy, rel=1e-14)
    assert met.energy_dissipated == pytest.approx((1 - e * e) * energy, abs=2 * energy * tol["v"] / v0)
    # the events are located far inside a sample interval: the Hermite zero to better than
    # 1e-3 of a sample on the coarsest grid, the linear one to better than 1e-1
    assert tol["t_m"] < 1e-3 * h and tol["t_sep"] < 0.1 * h


def test_kelvin_metrics_converge_at_the_interpolation_orders():
    """Halving h must cut the t_m / C error by ~16 (Hermite) and the t_sep error by ~4 (linear)."""
    kc = KelvinClosedForm(k=4e5, c=8e3, m=1000.0, v0=10.0)
    errs = []
    for n in (41, 81, 161, 321):
        t = np.linspace(0.0, 1.5 * kc.t_sep, n)
        met = crash_metrics(t, *kc.kinematics(t))
        errs.append([abs(met.time_of_max_crush - kc.t_m), abs(met.max_crush - kc.max_crush),
                     abs(met.separation_time - kc.t_sep)])
    errs = np.array(errs)
    # the error constants depend on where the event falls in its interval: compare the
    # errors with the h^p envelope rather than step by step
    h_ratio = 8.0  # first grid vs last grid
    assert errs[-1, 0] <= errs[0, 0] / h_ratio ** 4 * 30
    assert errs[-1, 1] <= errs[0, 1] / h_ratio ** 4 * 30
    assert errs[-1, 2] <= errs[0, 2] / h_ratio ** 2 * 5
    assert errs[:, 2].max() > 1e3 * errs[:, 0].max()  # the linear estimate is the coarser one


@st.composite
def kelvin_on_random_grid(draw):
    w = draw(st.floats(1.0, 150.0))                  # sqrt(k/m) for k 1e3..1e7, m 500..3000
    zeta = draw(st.one_of(st.floats(0.02, 0.95), st.floats(1.05, 3.0)))
    m = draw(st.floats(500.0, 3000.0))
    v0 = draw(st.floats(2.0, 40.0))
    k = m * w * w
    c = 2 * zeta * math.sqrt(k * m)
    n = draw(st.integers(40, 400))
    factor = draw(st.floats(1.1, 3.0))
    return KelvinClosedForm(k=k, c=c, m=m, v0=v0), n, factor


@settings(max_examples=80, deadline=None)
@given(kelvin_on_random_grid())
def test_kelvin_metrics_converge_to_fine_grid_values(drawn):
    kc, n, factor = drawn
    t_end = factor * kc.t_sep
    coarse_t = np.linspace(0.0, t_end, n)
    fine_t = np.linspace(0.0, t_end, 20001)
    h, hf = coarse_t[1], fine_t[1]
    assume(h < 0.25 * kc.t_m)  # at least a few samples before the maximum crush
    coarse = crash_metrics(coarse_t, *kc.kinematics(coarse_t), mass=kc.m)
    fine = crash_metrics(fine_t, *kc.kinematics(fine_t), mass=kc.m)
    tc, tf = tolerances(kc, h), tolerances(kc, hf)
    for name, key in [("time_of_max_crush", "t_m"), ("max_crush", "C"),
                      ("separation_time", "t_sep"), ("rebound_velocity", "v")]:
        a, b = getattr(coarse, name), getattr(fine, name)
        assert abs(a - b) <= tc[key] + tf[key] + 1e-13 * abs(b), name
    # and the fine grid is right
    assert fine.time_of_max_crush == pytest.approx(kc.t_m, abs=tf["t_m"] + 1e-14 * kc.t_m)
    assert fine.separation_time == pytest.approx(kc.t_sep, abs=tf["t_sep"] + 1e-14 * kc.t_sep)
    assert abs(coarse.restitution - fine.restitution) <= (tc["v"] + tf["v"]) / kc.v0 + 1e-13
    peak, t_peak = kc.peak(kc.t_sep)
    # interpolated (third order) when the peak is interior, else the first sample
    tol_peak = (tc["peak"] + tf["peak"]) if t_peak > 2 * h else (tc["peak_sampled"] + tc["peak"])
    assert abs(coarse.peak_deceleration - fine.peak_deceleration) <= tol_peak + 1e-12 * peak


# -- events that do not happen -----------------------------------------------------------------

def test_velocity_never_reaching_zero_gives_nan_metrics_without_error():
    w, v0 = 20.0, 10.0
    t = np.linspace(0.0, 0.9 * np.pi / (2 * w), 40)      # stops before the maximum crush
    met = crash_metrics(t, *spring_mass(w, v0, t), mass=1000.0)
    for name in ["max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                 "restitution", "delta_v", "mean_deceleration", "energy_dissipated"]:
        assert math.isnan(getattr(met, name)), name
    assert met.energy_absorbed == pytest.approx(0.5 * 1000.0 * v0 ** 2)
    assert met.peak_deceleration == pytest.approx(-spring_mass(w, v0, t)[2].min())
    assert met.time_of_peak_deceleration == t[-1]
    tm, i = time_of_max_crush(t, spring_mass(w, v0, t)[1])
    assert math.isnan(tm) and i is None


def test_record_ending_before_separation():
    w, v0 = 20.0, 10.0
    t = np.linspace(0.0, 0.8 * np.pi / w, 80)             # past t_m, before the rebound
    met = crash_metrics(t, *spring_mass(w, v0, t), mass=1000.0)
    assert met.time_of_max_crush == pytest.approx(np.pi / (2 * w), abs=1e-9)
    h = t[1]
    assert met.max_crush == pytest.approx(v0 / w, abs=2 * h ** 4 * v0 * w ** 3 / 384)
    for name in ["separation_time", "rebound_velocity", "restitution", "delta_v",
                 "mean_deceleration", "energy_dissipated"]:
        assert math.isnan(getattr(met, name)), name
    assert math.isfinite(met.energy_absorbed) and math.isfinite(met.peak_deceleration)


def test_constant_velocity_and_zero_acceleration():
    t = np.linspace(0.0, 0.1, 11)
    met = crash_metrics(t, 5.0 * t, np.full(11, 5.0), np.zeros(11))
    assert math.isnan(met.time_of_max_crush) and math.isnan(met.restitution)
    assert met.peak_deceleration == 0.0
    assert met.mass is None and math.isnan(met.energy_absorbed) and math.isnan(met.energy_dissipated)


# -- time_of_max_crush, separation_time ------------------------------------------------------

@settings(max_examples=100, deadline=None)
@given(st.floats(0.1, 1.7), st.integers(3, 40), st.floats(1.8, 3.0), st.floats(0.5, 20.0))
def test_time_of_max_crush_exact_for_cubic_velocity(root, n, t_end, gain):
    """v = g (r - t)(1 + t^2) is a cubic, decreasing for r < sqrt(3): its Hermite interpolant
    is itself, so the located zero is r to rounding, whatever the sampling."""
    t = np.linspace(0.0, t_end, n)
    v = gain * (root - t) * (1 + t * t)
    a = gain * (-3 * t * t + 2 * root * t - 1)
    tm, i = time_of_max_crush(t, v, a)
    assert tm == pytest.approx(root, abs=1e-13)
    assert t[i] <= tm <= t[i + 1]


def test_time_of_max_crush_linear_without_acceleration():
    t = np.array([0.0, 0.1, 0.25, 0.4, 0.6])
    v = 3.0 - 10.0 * t                            # zero at 0.3, exact for linear interpolation
    tm, i = time_of_max_crush(t, v)
    assert tm == pytest.approx(0.3, abs=1e-15) and i == 2
    # cos sampled coarsely: linear is second order, Hermite (with a = -sin) fourth order
    t = np.linspace(0.0, 2.0, 11)
    lin, _ = time_of_max_crush(t, np.cos(t))
    her, _ = time_of_max_crush(t, np.cos(t), -np.sin(t))
    h = t[1]
    assert abs(lin - np.pi / 2) <= h ** 2 / 8 / 0.99 and abs(lin - np.pi / 2) > 1e-6
    assert abs(her - np.pi / 2) <= 2 * h ** 4 / 384
    assert abs(her - np.pi / 2) < abs(lin - np.pi / 2) / 100


def test_time_of_max_crush_zero_on_a_sample():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    v = np.array([2.0, 1.0, 0.0, -1.0])
    tm, i = time_of_max_crush(t, v, np.full(4, -2.0))
    assert tm == pytest.approx(1.0, abs=1e-15) and i == 1


def test_separation_time_behaviour():
    t = np.linspace(0.0, 4.0, 41)
    a = -np.sin(t)       # rises through zero at pi (falls through zero at 0 and 2 pi: ignored)
    ts, j = separation_time(t, a)
    assert t[j] <= ts <= t[j + 1]
    assert ts == pytest.approx(np.pi, abs=t[1] ** 2 / 8 / 0.99)   # |a''| <= 1, |a'| >= 0.99 there
    # exact for piecewise-linear data
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    a = np.array([-1.0, -3.0, -1.0, 1.0, -1.0, 3.0])  # rises through 0 at 2.5 and at 4.25
    assert separation_time(t, a) == (pytest.approx(2.5, abs=1e-15), 2)
    assert separation_time(t, a, start=3) == (pytest.approx(4.25, abs=1e-15), 4)
    ts, j = separation_time(t, -np.ones(6))
    assert math.isnan(ts) and j is None
    ts, j = separation_time(t, np.ones(6))            # never decelerates: no rising crossing
    assert math.isnan(ts) and j is None


# -- hermite_interpolate -------------------------------------------------------------------------

@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10.0, 10.0), min_size=4, max_size=4), st.floats(-5.0, 5.0),
       st.floats(0.01, 10.0))
def test_hermite_interpolate_reproduces_cubics(coef, t0, h):
    p = np.polynomial.Polynomial(coef)
    dp = p.deriv()
    t1 = t0 + h
    tq = t0 + h * np.linspace(-0.5, 1.5, 17)      # inside and (extrapolating) outside
    got = hermite_interpolate(t0, t1, p(t0), p(t1), dp(t0), dp(t1), tq)
    # (+1e-300: hypothesis draws subnormal coefficients, whose rounding is not relative)
    scale = np.abs(coef).sum() * (1 + abs(t0) + 2 * h) ** 3
    np.testing.assert_allclose(got, p(tq), rtol=0, atol=1e-12 * scale + 1e-300)


def test_hermite_interpolate_end_values_and_slopes():
    y = hermite_interpolate(1.0, 3.0, 2.0, -1.0, 0.5, 4.0, np.array([1.0, 3.0]))
    np.testing.assert_allclose(y, [2.0, -1.0], rtol=0, atol=1e-15)
    eps = 1e-6
    d0 = (hermite_interpolate(1.0, 3.0, 2.0, -1.0, 0.5, 4.0, 1.0 + eps) -
          hermite_interpolate(1.0, 3.0, 2.0, -1.0, 0.5, 4.0, 1.0 - eps)) / (2 * eps)
    d1 = (hermite_interpolate(1.0, 3.0, 2.0, -1.0, 0.5, 4.0, 3.0 + eps) -
          hermite_interpolate(1.0, 3.0, 2.0, -1.0, 0.5, 4.0, 3.0 - eps)) / (2 * eps)
    assert d0 == pytest.approx(0.5, abs=1e-8) and d1 == pytest.approx(4.0, abs=1e-8)


# -- energies, v0, as_dict --------------------------------------------------------------------------

def test_energies_follow_equations_14_to_16():
    kc = KelvinClosedForm(k=4e5, c=8e3, m=1000.0, v0=10.0)
    t = np.linspace(0.0, 1.4 * kc.t_sep, 400)
    met = crash_metrics(t, *kc.kinematics(t), mass=1000.0)
    assert met.energy_absorbed == pytest.approx(0.5 * 1000.0 * 10.0 ** 2, rel=1e-15)
    assert met.energy_dissipated == pytest.approx((1 - met.restitution ** 2) * met.energy_absorbed,
                                                  rel=1e-15)
    assert 0 < met.energy_dissipated < met.energy_absorbed


def test_explicit_v0_overrides_first_sample():
    kc = KelvinClosedForm(k=4e5, c=8e3, m=1000.0, v0=10.0)
    t = np.linspace(0.0, 1.4 * kc.t_sep, 400)
    base = crash_metrics(t, *kc.kinematics(t), mass=1000.0)
    other = crash_metrics(t, *kc.kinematics(t), v0=12.5, mass=1000.0)
    assert other.v0 == 12.5 and base.v0 == pytest.approx(10.0, rel=1e-15)
    assert other.restitution == pytest.approx(abs(base.rebound_velocity) / 12.5, rel=1e-15)
    assert other.delta_v == pytest.approx(12.5 + abs(base.rebound_velocity), rel=1e-15)
    assert other.energy_absorbed == pytest.approx(0.5 * 1000.0 * 12.5 ** 2, rel=1e-15)
    assert other.time_of_max_crush == base.time_of_max_crush


def test_time_origin_shift():
    """Metrics are times of events: a record starting at t0 shifts them and keeps the rest."""
    kc = KelvinClosedForm(k=4e5, c=8e3, m=1000.0, v0=10.0)
    t = np.linspace(0.0, 1.4 * kc.t_sep, 300)
    base = crash_metrics(t, *kc.kinematics(t))
    shifted = crash_metrics(t + 0.5, *kc.kinematics(t))
    assert shifted.time_of_max_crush == pytest.approx(base.time_of_max_crush + 0.5, abs=1e-13)
    assert shifted.separation_time == pytest.approx(base.separation_time + 0.5, abs=1e-13)
    assert shifted.max_crush == pytest.approx(base.max_crush, rel=1e-11)
    assert shifted.mean_deceleration == pytest.approx(base.mean_deceleration, rel=1e-11)


def test_as_dict():
    w, v0 = 20.0, 10.0
    t = np.linspace(0.0, 0.3, 301)
    met = crash_metrics(t, *spring_mass(w, v0, t), mass=1000.0)
    d = met.as_dict()
    assert list(d) == FIELDS
    assert d == {name: getattr(met, name) for name in FIELDS}
    assert all(isinstance(v, float) for v in d.values())
    assert json.loads(json.dumps(d)) == pytest.approx(d)
    nan = crash_metrics(t[:5], *spring_mass(w, v0, t[:5])).as_dict()
    assert nan["mass"] is None and math.isnan(nan["restitution"])
    assert "NaN" in json.dumps(nan)
    with pytest.raises(AttributeError):      # frozen
        met.max_crush = 1.0


def test_peak_deceleration_g():
    t = np.linspace(0.0, 0.3, 301)
    met = crash_metrics(t, *spring_mass(20.0, 10.0, t))
    assert met.peak_deceleration_g == met.peak_deceleration / G0


def test_the_compared_metrics_include_the_peak_and_its_time():
    from crashctl.metrics import COMPARED, METRICS, SWEPT

    assert COMPARED[-2:] == ("peak_deceleration", "time_of_peak_deceleration")
    assert set(COMPARED) <= {m.key for m in METRICS} and set(COMPARED) <= set(SWEPT)
    assert set(COMPARED) <= set(CrashMetrics.__dataclass_fields__)


def test_a_fit_compares_the_time_of_peak_deceleration_for_test_and_model():
    import crashctl as cc

    # a hybrid 1 has no jump at impact: its peak lies inside the record
    truth = cc.Hybrid1(k1=1.2e5, k2=1.4e6, c=3.5e4, m=1700.0)
    test = truth.crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    fitted = cc.Hybrid1(k1=1.0e5, k2=1.6e6, c=3.0e4, m=1700.0)
    result = cc.fit("hybrid1", test, initial=fitted.parameters)
    row = result.metrics["time_of_peak_deceleration"]
    assert row["test"] == test.metrics.time_of_peak_deceleration
    # the fit recovers the truth, so the model's time is the test's to sub-sample accuracy
    assert row["model"] == pytest.approx(row["test"], abs=1e-5)
    assert 0.0 < row["test"] < test.metrics.time_of_max_crush
    exact = result.model.crash(15.0, t=np.arange(0.0, 0.25, 1e-6)).metrics
    assert row["model"] == pytest.approx(exact.time_of_peak_deceleration, abs=2e-6)
    assert result.as_dict()["metrics"]["model"]["time_of_peak_deceleration"] == row["model"]
    assert "time of peak decel. [ms]" in result.report()
