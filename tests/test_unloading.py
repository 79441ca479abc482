"""Two-phase models: exact piecewise solution, ODE with events, NonlinearIOSystem, energies, fits."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashctl as cc

KELVIN = cc.Kelvin(k=4e5, c=2.5e4, m=1500.0)
HYBRID = cc.Hybrid2(k1=1e5, k2=1e6, c=2e4, m=1000.0)
V0 = 15.0


def cars():
    return [cc.TwoPhase(KELVIN, k_u=2e6), cc.TwoPhase(KELVIN, x_p=0.3),
            cc.TwoPhase(KELVIN, k_u=3e6, x_p=0.4), cc.TwoPhase(HYBRID, k_u=3e6),
            cc.TwoPhase(cc.Maxwell(k=8e5, c=6e4, m=1200.0), x_p=0.45)]


@pytest.mark.parametrize("car", cars(), ids=repr)
def test_crush_and_velocity_are_continuous_at_the_switch(car):
    s = car.switch(V0)
    eps = 1e-9
    before = car.evaluate(V0, np.array([s["t_m"] - eps]))
    after = car.evaluate(V0, np.array([s["t_m"] + eps]))
    assert abs(before[0][0] - after[0][0]) < 1e-6 * s["C"]
    assert abs(before[1][0] - after[1][0]) < 1e-6 * V0
    x, v, a = car.evaluate(V0, np.array([s["t_sep"] - eps, s["t_sep"] + eps]))
    assert abs(v[0] - v[1]) < 1e-6 * V0 and a[1] == 0.0


@pytest.mark.parametrize("car", cars(), ids=repr)
def test_piecewise_solution_matches_an_ode_integration_with_events(car):
    """Loading ODE until v = 0 (event), then m x'' = -k_u (x - x_p) until x = x_p (event)."""
    s = car.switch(V0)
    law = car.loading
    A = law._system[0]
    crush = law._system[3][0]

    def stop(t, z):
        return z[1]
    stop.terminal, stop.direction = True, -1
    z0 = V0 * law._system[2]
    load = solve_ivp(lambda t, z: A @ z, (0, 5.0), z0, events=stop, rtol=1e-12, atol=1e-14,
                     method="Radau", dense_output=True)
    t_m = load.t_events[0][0]
    C = crush @ load.y_events[0][0]
    assert t_m == pytest.approx(s["t_m"], rel=1e-8)
    assert C == pytest.approx(s["C"], rel=1e-8)

    def separate(t, y):
        return y[0] - s["x_p"]
    separate.terminal, separate.direction = True, -1
    k_u, m = s["k_u"], car.m
    unl = solve_ivp(lambda t, y: [y[1], -k_u * (y[0] - s["x_p"]) / m], (t_m, t_m + 5.0), [C, 0.0],
                    events=separate, rtol=1e-12, atol=1e-14, dense_output=True)
    t_sep = unl.t_events[0][0]
    v_reb = unl.y_events[0][0][1]
    assert t_sep == pytest.approx(s["t_sep"], rel=1e-8)
    assert v_reb == pytest.approx(s["v_rebound"], rel=1e-8)
    t = np.linspace(0, t_sep, 400)
    x, v, _ = car.evaluate(V0, t)
    ref = np.where(t <= t_m, crush @ load.sol(np.minimum(t, t_m)), unl.sol(np.maximum(t, t_m))[0])
    assert np.abs(x - ref).max() < 1e-8 * s["C"]


@pytest.mark.parametrize("car", cars()[:4], ids=repr)
def test_nonlinear_io_system_agrees_with_the_exact_solution(car):
    r = car.crash(V0)
    sys = car.nlsys(v0=V0)
    assert isinstance(sys, ct.NonlinearIOSystem)
    res = ct.input_output_response(sys, r.time, 0.0, X0=car.initial_state(V0),
                                   solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12, method="LSODA"))
    # tolerance: the integrator meets the switch and separation kinks to ~1e-8 here
    assert np.abs(res.outputs[0] - r.crush).max() < 1e-6 * r.max_crush
    assert np.abs(res.outputs[1] - r.velocity).max() < 1e-6 * V0


def test_nonlinear_system_connects_to_other_blocks():
    # a constant pull away from the barrier after impact lowers the maximum crush
    car = cc.TwoPhase(KELVIN, k_u=2e6)
    t = np.linspace(0, 0.2, 2001)
    free = ct.input_output_response(car.nlsys(V0), t, 0.0, X0=car.initial_state(V0))
    pulled = ct.input_output_response(car.nlsys(V0), t, -2e4 * np.ones_like(t),
                                      X0=car.initial_state(V0))
    assert pulled.outputs[0].max() < free.outputs[0].max()


@pytest.mark.parametrize("car", cars() + [cc.TwoPhase.purely_plastic(KELVIN)], ids=repr)
def test_energy_bookkeeping_over_both_phases(car):
    r = car.crash(V0)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-9)
    m = r.metrics
    assert r.returned_energy == pytest.approx(0.5 * car.m * m.rebound_velocity ** 2, rel=1e-9)
    assert m.energy_dissipated == pytest.approx((1 - m.restitution ** 2) * m.energy_absorbed, rel=1e-12)
    assert r.plastic_work >= 0


def test_limiting_cases():
    plastic = cc.TwoPhase.purely_plastic(KELVIN).crash(V0)
    assert plastic.restitution == 0.0 and plastic.rebound_velocity == 0.0
    assert plastic.crush[-1] == pytest.approx(plastic.max_crush)
    sm = cc.SpringMass(k=4e5, m=1500.0)
    elastic = cc.TwoPhase.purely_elastic(sm)
    assert elastic.switch(V0)["k_u"] == pytest.approx(sm.k, rel=1e-9)
    r = elastic.crash(V0)
    assert r.restitution == pytest.approx(1.0, rel=1e-9)
    single = sm.crash(V0)
    assert r.separation_time == pytest.approx(single.separation_time, rel=1e-9)


def test_unloading_sharpens_rebound_relative_to_the_loading_law():
    car = cc.TwoPhase(KELVIN, k_u=2e6)
    assert car.crash(V0).restitution < KELVIN.crash(V0).restitution
    assert car.crash(V0).separation_time < KELVIN.crash(V0).separation_time


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(), ValueError, "give k_u"),
    (dict(k_u=-1.0), ValueError, "k_u must be a finite positive number"),
    (dict(x_p=-0.1), ValueError, "x_p must be a finite crush >= 0"),
    (dict(x_p=float("nan")), ValueError, "x_p must be a finite crush"),
])
def test_bad_two_phase_parameters(kwargs, error, message):
    with pytest.raises(error, match=message):
        cc.TwoPhase(KELVIN, **kwargs)


def test_bad_two_phase_requests():
    with pytest.raises(ValueError, match="must lie below the maximum crush"):
        cc.TwoPhase(KELVIN, x_p=5.0).crash(V0)
    with pytest.raises(ValueError, match="more than the"):
        cc.TwoPhase(KELVIN, k_u=1e9, x_p=0.0).crash(V0)
    with pytest.raises(ValueError, match="two-mass loading law is not supported"):
        cc.TwoPhase(cc.TwoMass(m1=450, m2=900, c1=13300, c2=9800, k1=1.1e6, k2=6.9e5), k_u=1e6)
    with pytest.raises(TypeError, match="crashctl model"):
        cc.TwoPhase("kelvin", k_u=1e6)
    with pytest.raises(ValueError, match="give v0"):
        cc.TwoPhase(KELVIN, k_u=2e6).nlsys()


@pytest.fixture(scope="module")
def nhtsa_comparison():
    return cc.compare(cc.datasets.nhtsa_10146())


def test_two_phase_fit_meets_the_targets_on_nhtsa_10146(nhtsa_comparison):
    """Ch 093, CFC 60, v0 = 57.09 km/h: the best two-phase model against the test."""
    two_phase = [r for r in nhtsa_comparison if r.model.name.endswith("+unloading")]
    best = min(two_phase, key=lambda r: r.contact_statistics.rmse)
    err = {k: abs(v["error_percent"]) for k, v in best.metrics.items()}
    assert err["max_crush"] < 1.0
    assert err["time_of_max_crush"] < 3.0
    assert err["rebound_velocity"] < 10.0
    assert best.contact_statistics.rmse <= 5e-3
    # against about 19 % late for the single-phase hybrid fitted over the whole record
    assert nhtsa_comparison["hybrid1"].metrics["time_of_max_crush"]["error_percent"] > 15.0
    # and compare ranks the two-phase models with the single-phase ones
    assert nhtsa_comparison.best.model.name.endswith("+unloading")


def test_two_phase_fit_recovers_a_synthetic_test():
    truth = cc.TwoPhase(KELVIN, k_u=3e6, x_p=0.4)
    r = truth.crash(V0, t=np.arange(0.0, 0.25, 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=V0, mass=KELVIN.m)
    fit = cc.fit("kelvin+unloading", kin)
    for name, value in (("k", 4e5), ("c", 2.5e4), ("k_u", 3e6), ("x_p", 0.4)):
        assert fit.parameters[name] == pytest.approx(value, rel=1e-4), name
    assert fit.contact_statistics.rmse < 1e-6
    assert "unloading on" in fit.report()
