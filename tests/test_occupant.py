"""The occupant model: exact against an ODE solver and python-control, identified from tests."""

import dataclasses

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.datasets.occupants import nhtsa_10146_chest
from crashctl.errors import CrashDataError, ModelError
from crashctl.filters import cfc_filter
from crashctl.occupant import Occupant, fit_occupant


@pytest.fixture(scope="module")
def vehicle():
    return cc.datasets.nhtsa_10146().integrate()


def reference(occ, t, a):
    """The occupant by scipy's solve_ivp, sample step by sample step, switches by events.

    The vehicle acceleration is linear over each step (np.interp), the first-order hold
    of the exact solution; each step is integrated with DOP853 at tight tolerances, and a
    change of the restraint law inside it is located by a terminal event and restarted.
    The law is written here anew from its definition: slack, Kelvin with no pulling force,
    for the two-phase law loading at a new maximum excursion, elastic about the permanent
    set below it.
    """
    w, z, g, wu = occ.omega, occ.zeta, occ.gap, occ.omega_u

    def kelvin(d, v):
        return w * w * (d - g) + 2 * z * w * v

    def permanent_set(dmax):
        return dmax - (w / wu) ** 2 * (dmax - g)

    # phase: "free", "kelvin", "elastic"; each with its force and its exits (event, next)
    def force(phase, d, v, dmax):
        if phase == "kelvin":
            return kelvin(d, v)
        if phase == "elastic":
            return wu * wu * (d - permanent_set(dmax))
        return 0.0

    def exits(phase, dmax):
        if wu is None:
            if phase == "free":
                return [(lambda d, v: min(d - g, kelvin(d, v)), "kelvin")]
            return [(lambda d, v: -kelvin(d, v), "free")]
        if phase == "kelvin":
            return [(lambda d, v: -v, "elastic")]
        if phase == "elastic":
            return [(lambda d, v: permanent_set(dmax) - d, "free"),
                    (lambda d, v: min(d - dmax, v), "kelvin")]
        return [(lambda d, v: d - (g if dmax <= g else permanent_set(dmax)),
                 "kelvin" if dmax <= g else "elastic")]

    phase, dmax, y = "free", g, np.zeros(2)
    out = np.zeros((3, t.size))
    events = []
    for k in range(t.size - 1):
        t0 = t[k]
        while True:
            def rhs(s, x):
                return [x[1], -force(phase, x[0], x[1], dmax) - np.interp(s, t, a)]

            fns = []
            for fn, _ in exits(phase, dmax):
                def ev(s, x, fn=fn):
                    return fn(x[0], x[1])
                ev.terminal, ev.direction = True, 1
                fns.append(ev)
            sol = solve_ivp(rhs, (t0, t[k + 1]), y, method="DOP853", rtol=1e-13, atol=1e-15,
                            events=fns)
            hit = [(float(te[0]), i) for i, te in enumerate(sol.t_events)
                   if te.size and te[0] > t0 + 1e-14]
            if not hit:
                y = sol.y[:, -1]
                break
            te, i = min(hit)
            y = sol.y_events[i][0]
            new = exits(phase, dmax)[i][1]
            if phase == "kelvin" and new == "elastic":
                dmax = y[0]
            phase, t0 = new, te
            events.append((te, phase))
        out[:, k + 1] = y[0], y[1], max(force(phase, y[0], y[1], dmax), 0.0)
    return out, events


CASES = [Occupant(omega=40.0, zeta=0.5, gap=0.03), Occupant(omega=40.0, zeta=0.5),
         Occupant(omega=38.0, zeta=0.45, gap=0.02, omega_u=110.0)]


@pytest.mark.parametrize("occ", CASES, ids=["kelvin+gap", "kelvin", "two-phase"])
def test_response_is_exact_against_solve_ivp(occ, vehicle):
    kin = vehicle.window(0.0, 0.14)
    r = occ.response(kin)
    ref, events = reference(occ, r.time, kin.acceleration)
    d, v = r.relative_displacement, r.relative_velocity
    # the tolerances of the solver (1e-13) over a record of 0.25 m and 5 m/s
    assert np.abs(d - ref[0]).max() < 1e-9
    assert np.abs(v - ref[1]).max() < 1e-8
    assert np.abs(r.chest_deceleration - ref[2]).max() < 1e-5      # m/s², of some 400
    # the same changes of phase at the same instants
    ours = [(te, name) for te, name, *_ in r.events]
    assert [n for _, n in ours][:len(events)] and len(ours) == len(events)
    assert np.allclose([te for te, _ in ours], [te for te, _ in events], rtol=0, atol=1e-9)
    # in the free flight before the restraint takes hold the occupant keeps v0
    free = r.time < r.engagement_time
    assert np.abs(v[free] - (kin.v0 - kin.velocity[free])).max() < 1e-12


@pytest.mark.parametrize("occ", [CASES[0], CASES[1]], ids=["gap", "no-gap"])
def test_engaged_phase_is_the_state_space_forced_response(occ, vehicle):
    r = occ.response(vehicle)
    # the longest engagement: from an "engaged" event to the next one
    spans = [(r.events[i + 1][0] - e[0], e[0], r.events[i + 1][0])
             for i, e in enumerate(r.events[:-1]) if e[1] == "engaged"]
    _, t_on, t_off = max(spans)
    t = r.time
    on = np.flatnonzero(t > t_on)[0]
    off = np.flatnonzero(t < t_off)[-1]
    G = occ.ss()
    x0 = [r.relative_displacement[on] - occ.gap, r.relative_velocity[on]]
    resp = ct.forced_response(G, t[on:off + 1] - t[on], vehicle.acceleration[on:off + 1], X0=x0)
    chest, deflection, rel_v = resp.outputs
    scale = r.peak_chest_deceleration
    assert np.abs(chest - r.chest_acceleration[on:off + 1]).max() < 1e-9 * scale
    # both are exact for an input linear between samples; what is left is rounding,
    # accumulated over a thousand steps of a lightly damped recurrence
    assert np.abs(deflection + occ.gap - r.relative_displacement[on:off + 1]).max() < 1e-10
    assert np.abs(rel_v - r.relative_velocity[on:off + 1]).max() < 1e-9
    assert ct.poles(G) == pytest.approx(np.roots([1, 2 * occ.zeta * occ.omega, occ.omega ** 2]))


def integrate_nlsys(occ, t, a):
    """The occupant's `nlsys` simulated by python-control with an explicit Runge-Kutta pair.

    The law switches (engagement, release, the maximum excursion) are jumps of the
    right-hand side and the input has a corner at every sample. RK45 rejects the steps
    that straddle them and shrinks until the local error is met, so it crosses thousands
    of them in a fraction of a second, where LSODA at tight tolerances takes minutes.
    """
    return ct.input_output_response(occ.nlsys(), t, a, X0=occ.initial_state(),
                                    solve_ivp_method="RK45",
                                    solve_ivp_kwargs=dict(rtol=1e-8, atol=1e-11))


@pytest.mark.parametrize("occ", [CASES[0], CASES[2]], ids=["kelvin", "two-phase"])
def test_nonlinear_system_agrees_with_the_exact_response(occ, vehicle):
    kin = vehicle.window(0.0, 0.14)
    r = occ.response(kin)
    res = integrate_nlsys(occ, r.time, kin.acceleration)
    peak = r.peak_chest_deceleration
    # the solver's local error is 1e-8 relative; over the record it accumulates to some
    # 1e-7 m, 1e-5 m/s, and 1e-6 of the peak on the chest
    assert np.abs(res.outputs[1] - r.relative_displacement).max() < 2e-6
    assert np.abs(res.outputs[2] - r.relative_velocity).max() < 1e-4
    assert np.abs(res.outputs[0] - r.chest_acceleration).max() < 2e-5 * peak
    # the bounds discriminate: a restraint damped 0.2 % more is outside them
    other = integrate_nlsys(occ.replace(zeta=1.002 * occ.zeta), r.time, kin.acceleration)
    assert np.abs(other.outputs[0] - r.chest_acceleration).max() > 2e-5 * peak


def synthetic_chest(occ, vehicle, cfc=180.0):
    """The chest pulse the occupant would record, as a prepared chest channel would be."""
    chest = -occ.response(vehicle).chest_deceleration
    chest = cfc_filter(chest, vehicle.time[1] - vehicle.time[0], cfc)
    return cc.Pulse(vehicle.time, chest, v0=vehicle.v0,
                    channel=cc.ChannelInfo(code="chest", filter_class=cfc))


@pytest.mark.parametrize("occ", [Occupant(omega=42.0, zeta=0.45, gap=0.025),
                                 Occupant(omega=36.0, zeta=0.5, gap=0.015, omega_u=95.0)],
                         ids=["kelvin", "two-phase"])
def test_synthetic_identification_recovers_the_parameters(occ, vehicle):
    chest = synthetic_chest(occ, vehicle)
    fit = fit_occupant(vehicle, chest, occ.law, prepare=False)
    for name, value in occ.parameters.items():
        assert fit.parameters[name] == pytest.approx(value, rel=1e-6), name
    assert fit.rsquare == pytest.approx(1.0, abs=1e-10) and fit.cfc == 180.0
    assert fit.model_peak[0] == pytest.approx(fit.measured_peak[0], rel=1e-6)


@pytest.fixture(scope="module")
def fits(vehicle):
    pulse = cc.datasets.nhtsa_10146()
    return {seat: fit_occupant(pulse, nhtsa_10146_chest(seat)) for seat in ("driver", "passenger")}


@pytest.mark.parametrize("seat", ["driver", "passenger"])
def test_fit_to_the_10146_chests(seat, fits):
    """The Kelvin restraint fitted to each chest: targets of 10 % on the peak chest
    deceleration, 10 % of the measured peak's time on its time, R² above 0.9."""
    fit = fits[seat]
    chest = nhtsa_10146_chest(seat)
    peak, t_peak = fit.measured_peak
    # the measured peak is the chest channel's, after its CFC 180 and in the window
    assert peak == pytest.approx(-chest.acceleration.min(), rel=1e-3)
    model_peak, model_t = fit.model_peak
    print(f"\n{seat}: {fit.report()}")
    assert model_peak == pytest.approx(peak, rel=0.10)
    assert model_t == pytest.approx(t_peak, rel=0.10)
    assert fit.rsquare > 0.9 and fit.n == 3000
    for name, value in fit.parameters.items():
        se = fit.standard_errors[name]
        assert np.isfinite(se) and 0 < se < 0.3 * max(value, 0.01), name
    # the fitted occupant engages after a free flight over its gap, and the chest is
    # decelerated, negative as the SAE J211 X axis reads it
    r = fit.response
    assert 0 < r.engagement_time < t_peak and r.engagement_velocity > 0
    assert r.chest_acceleration.min() < 0 <= r.chest_deceleration.min()
    assert 0 < fit.rmse < 0.1 * peak


def test_any_vehicle_model_response_drives_the_occupant(fits):
    occ = fits["driver"].occupant
    pulse = cc.datasets.nhtsa_10146()
    car = cc.fit("kelvin+unloading", pulse).model
    v0 = cc.kmh(57.09)
    t = np.linspace(0.0, 0.2, 2001)
    # the fitted car's unloading law is the test's (k_u and x_p); at 40 km/h its permanent
    # crush would exceed the maximum crush, so the slower crash keeps k_u and continues the
    # force at its own maximum crush
    scalable = dataclasses.replace(car, x_p=None)
    slow, test_speed = occ.response(scalable.crash(cc.kmh(40.0), t=t)), occ.response(
        car.crash(v0, t=t))
    # a slower crash loads the occupant less, and later in the free flight
    assert slow.peak_chest_deceleration < test_speed.peak_chest_deceleration
    assert slow.engagement_time > test_speed.engagement_time
    assert slow.engagement_velocity < test_speed.engagement_velocity
    # the fitted car loads the occupant as the test's own pulse does
    measured = occ.response(pulse.integrate())
    assert test_speed.peak_chest_deceleration == pytest.approx(
        measured.peak_chest_deceleration, rel=0.10)
    # every model family drives it alike
    models = [(cc.Kelvin(k=7e5, c=2e4, m=1700.0), cc.kmh(56.0)),
              (cc.Hybrid1(k1=13328.0, k2=584330.0, c=17842.0, m=873.0), cc.kmh(35.0)),
              (cc.TwoMass(m1=450.0, m2=900.0, k1=1.099e6, k2=6.93e5, c1=13300.0, c2=9800.0),
               cc.kmh(50.0)),
              (car, v0), (scalable, cc.kmh(40.0))]
    for model, speed in models:
        kin = model.crash(speed, t=t)
        r = occ.response(kin)
        assert r.peak_chest_deceleration > 0 and r.chest_deceleration.min() >= 0, model
        # the occupant's own velocity is the vehicle's plus the relative one, v0 at impact
        assert r.occupant_velocity == pytest.approx(kin.velocity + r.relative_velocity)
        assert r.occupant_velocity[0] == pytest.approx(speed)
        # its velocity change relative to the vehicle at engagement is what the vehicle
        # lost in the free flight, while the occupant kept v0
        lost = speed - np.interp(r.engagement_time, kin.time, kin.velocity)
        assert r.engagement_velocity == pytest.approx(lost, rel=1e-4), model


def test_an_occupant_that_never_reaches_the_restraint(vehicle):
    r = Occupant(omega=40.0, zeta=0.5, gap=10.0).response(vehicle)
    assert np.isnan(r.engagement_time) and r.peak_chest_deceleration == 0.0
    # in free flight the occupant keeps v0: its displacement relative to the vehicle is
    # v0 t − crush
    assert r.relative_displacement == pytest.approx(vehicle.v0 * vehicle.time - vehicle.crush,
                                                    abs=1e-6)


def test_bad_values_are_named(vehicle):
    with pytest.raises(ModelError, match="omega must be a finite positive number, got -1.0"):
        Occupant(omega=-1.0, zeta=0.3)
    with pytest.raises(ModelError, match="zeta must be a finite number >= 0"):
        Occupant(omega=40.0, zeta=float("nan"))
    with pytest.raises(ModelError, match="omega_u = 20 rad/s must be at least omega"):
        Occupant(omega=40.0, zeta=0.3, omega_u=20.0)
    with pytest.raises(ModelError, match="unknown restraint law 'maxwell'"):
        fit_occupant(vehicle, nhtsa_10146_chest(), "maxwell")
    chest = nhtsa_10146_chest()
    coarse = dataclasses.replace(chest, time=chest.time[::2], acceleration=chest.acceleration[::2])
    with pytest.raises(CrashDataError, match="chest pulse is sampled every 0.0002 s"):
        fit_occupant(vehicle, coarse)
    with pytest.raises(CrashDataError, match="non-finite"):
        cc.Pulse(chest.time, np.where(chest.time > 0.05, np.nan, chest.acceleration))
    with pytest.raises(CrashDataError, match="not uniformly sampled"):
        Occupant(40.0, 0.3).response(cc.Kinematics(np.r_[0.0, 0.001, 0.003, 0.004],
                                                    np.zeros(4), np.full(4, 10.0), np.zeros(4)))
    with pytest.raises(TypeError, match="Kinematics"):
        Occupant(40.0, 0.3).response([0.0, 1.0])
    with pytest.raises(CrashDataError, match="seat must be one of driver, passenger"):
        nhtsa_10146_chest("rear")
