"""Two-phase models: exact piecewise solution, ODE with events, NonlinearIOSystem, energies, fits."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.models.twophase import _UNLOADS, unloading_of

from model_cases import CASES, example

KELVIN = cc.Kelvin(k=4e5, c=2.5e4, m=1500.0)
TWO_MASS = cc.TwoMass(m1=450, m2=900, c1=13300, c2=9800, k1=1_099_000, k2=693_000)
HYBRID = cc.Hybrid2(k1=1e5, k2=1e6, c=2e4, m=1000.0)
BURGERS = cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0)
V0 = 15.0


def cars():
    return [cc.TwoPhase(KELVIN, k_u=2e6), cc.TwoPhase(KELVIN, x_p=0.3),
            cc.TwoPhase(KELVIN, k_u=3e6, x_p=0.4), cc.TwoPhase(HYBRID, k_u=3e6),
            cc.TwoPhase(cc.Maxwell(k=8e5, c=6e4, m=1200.0), x_p=0.45),
            cc.TwoPhase(BURGERS, x_p=0.75)]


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


@pytest.mark.parametrize("car", cars()[:4] + cars()[-1:], ids=repr)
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
    with pytest.raises(ValueError, match="purely plastic unloading is defined for single-mass"):
        cc.TwoPhase.purely_plastic(TWO_MASS)
    with pytest.raises(ValueError, match="must lie below the front crush"):
        cc.TwoPhase(TWO_MASS, x_p=2.0).crash(V0)
    with pytest.raises(TypeError, match="crashctl model"):
        cc.TwoPhase("kelvin", k_u=1e6)
    with pytest.raises(ValueError, match="give v0"):
        cc.TwoPhase(KELVIN, k_u=2e6).nlsys()
    kin = cc.TwoPhase(KELVIN, k_u=2e6).crash(V0)
    with pytest.raises(ValueError, match="window, objective cannot be set"):
        cc.fit("kelvin+unloading", kin, window="tm", objective="all")


@pytest.fixture(scope="module")
def nhtsa_comparison():
    return cc.compare(cc.datasets.nhtsa_10146())


def test_two_phase_fit_meets_the_targets_on_nhtsa_10146(nhtsa_comparison):
    """Ch 093, CFC 60, v0 = 57.09 km/h: the best two-phase model against the test."""
    two_phase = [r for r in nhtsa_comparison if isinstance(r.model, cc.TwoPhase)]
    best = min(two_phase, key=lambda r: r.contact_statistics.rmse)
    err = {k: abs(v["error_percent"]) for k, v in best.metrics.items()}
    assert err["max_crush"] < 1.0
    assert err["time_of_max_crush"] < 3.0
    assert err["rebound_velocity"] < 10.0
    assert best.contact_statistics.rmse <= 5e-3
    # against about 19 % late for the single-phase hybrid fitted over the whole record
    assert nhtsa_comparison["hybrid1"].metrics["time_of_max_crush"]["error_percent"] > 15.0
    # and compare ranks the two-phase models with the single-phase ones
    assert isinstance(nhtsa_comparison.best.model, cc.TwoPhase)


def test_two_phase_fit_recovers_a_synthetic_test():
    truth = cc.TwoPhase(KELVIN, k_u=3e6, x_p=0.4)
    r = truth.crash(V0, t=np.arange(0.0, 0.25, 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=V0, mass=KELVIN.m)
    fit = cc.fit("kelvin+unloading", kin)
    for name, value in (("k", 4e5), ("c", 2.5e4), ("k_u", 3e6), ("x_p", 0.4)):
        assert fit.parameters[name] == pytest.approx(value, rel=1e-4), name
    assert fit.contact_statistics.rmse < 1e-6
    assert "unloading on" in fit.report()


# -- a two-mass loading law: the front unloads, the coupling stays linear ---------------------

TWO_MASS_CARS = [cc.TwoPhase(TWO_MASS, k_u=5e6), cc.TwoPhase(TWO_MASS, x_p=0.2),
                 cc.TwoPhase(TWO_MASS, k_u=4e6, x_p=0.15)]


def _two_mass_rhs(tm, front):
    """Equations (1), (2) with the front element's force `front(x1, v1)`."""
    def rhs(_, z):
        x1, v1, x2, v2 = z
        coupling = tm.k2 * (x2 - x1) + tm.c2 * (v2 - v1)
        return [v1, (coupling - front(x1, v1)) / tm.m1, v2, -coupling / tm.m2]
    return rhs


@pytest.mark.parametrize("car", TWO_MASS_CARS, ids=repr)
def test_two_mass_piecewise_solution_matches_an_ode_integration_with_events(car):
    tm, s = car.loading, car.switch(V0)

    def m2_stops(t, z):
        return z[3]
    m2_stops.terminal, m2_stops.direction = True, -1
    load = solve_ivp(_two_mass_rhs(tm, lambda x1, v1: tm.k1 * x1 + tm.c1 * v1), (0, 5.0),
                     [0, V0, 0, V0], events=m2_stops, rtol=1e-12, atol=1e-14, method="Radau")
    t_m, z_m = load.t_events[0][0], load.y_events[0][0]
    assert t_m == pytest.approx(s["t_m"], rel=1e-8)
    assert z_m[2] == pytest.approx(s["C"], rel=1e-8)
    k_u, x_p = s["k_u"], s["x_p"]

    def front_free(t, z):
        return z[0] - x_p
    front_free.terminal, front_free.direction = True, -1
    unl = solve_ivp(_two_mass_rhs(tm, lambda x1, v1: k_u * (x1 - x_p)), (t_m, t_m + 5.0), z_m,
                    events=front_free, rtol=1e-12, atol=1e-14, method="Radau", dense_output=True)
    t_sep, z_s = unl.t_events[0][0], unl.y_events[0][0]
    assert t_sep == pytest.approx(s["t_sep"], rel=1e-8)
    np.testing.assert_allclose(s["z_s"], z_s, rtol=1e-7, atol=1e-9)
    v_cm = (tm.m1 * z_s[1] + tm.m2 * z_s[3]) / (tm.m1 + tm.m2)
    assert car.crash(V0).rebound_velocity == pytest.approx(v_cm, rel=1e-7)
    free = solve_ivp(_two_mass_rhs(tm, lambda x1, v1: 0.0), (t_sep, t_sep + 0.05), z_s,
                     rtol=1e-12, atol=1e-14, dense_output=True)
    t = np.linspace(t_sep + 1e-4, t_sep + 0.05, 50)
    x, v, _ = car.evaluate(V0, t)
    np.testing.assert_allclose(x, free.sol(t)[2], rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("car", TWO_MASS_CARS[:2], ids=repr)
def test_two_mass_nonlinear_io_system_and_energies(car):
    r = car.crash(V0)
    res = ct.input_output_response(car.nlsys(v0=V0), r.time, 0.0, X0=car.initial_state(V0),
                                   solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12, method="LSODA"))
    assert np.abs(res.outputs[0] - r.crush).max() < 1e-6 * r.max_crush
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-9)
    assert r.plastic_work >= 0
    s = r.switch
    # contact ends with the front back at its permanent crush
    assert np.interp(s["t_sep"], r.time, r.output("x1")) == pytest.approx(s["x_p"], abs=1e-6)


def test_two_mass_two_phase_fit_follows_a_synthetic_test():
    truth = cc.TwoPhase(TWO_MASS, k_u=5e6, x_p=0.15)
    r = truth.crash(V0, t=np.arange(0.0, 0.25, 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=V0, mass=1350.0)
    fit = cc.fit("two-mass+unloading", kin)
    assert isinstance(fit.model.loading, cc.TwoMass)
    # a single mass's loading curve does not identify all six two-mass parameters (the
    # loading fit is exact, 1e-7 m, with other ones), so the unloading that follows differs;
    # the fitted model still follows the test within 1 cm RMS over the contact phase
    assert fit.contact_statistics.rmse < 1e-2
    assert abs(fit.metrics["max_crush"]["error_percent"]) < 1.0


# -- every model as a loading law: one unloading strategy per what unloads -------------------

def example_two_phase(name):
    """The example model of `name` unloading from 80 % of its element's deflection."""
    law = example(name)
    s = unloading_of(law).loaded(V0)
    d = s["deflection"]
    x_p = 0.8 * d
    k_u = min(0.75 * s["F_m"] / (d - x_p), s["stored"] / (d - x_p) ** 2)
    return cc.TwoPhase(law, k_u=k_u, x_p=x_p)


def test_every_registered_model_has_an_unloading_strategy():
    for cls in cc.MODELS.values():
        assert cls.unloads in _UNLOADS, cls.__name__


@pytest.mark.parametrize("name", CASES)
def test_the_fits_unloading_model_is_the_models_own_trajectory(name):
    car = example_two_phase(name)
    phases = unloading_of(car.loading)
    loaded = phases.loaded(V0)
    s = car.switch(V0)
    tau = np.linspace(-0.01, 1.5 * (s["t_sep"] - s["t_m"]), 301)
    x, v = phases.unloading(loaded, tau, s["k_u"], s["x_p"])
    x_ref, v_ref, _ = car.evaluate(V0, np.maximum(loaded["t_m"] + tau, 0.0))
    held = tau <= 0
    np.testing.assert_allclose(x[~held], x_ref[~held], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(v[~held], v_ref[~held], rtol=1e-9, atol=1e-9)
    # before the switch the unloading model holds the state at maximum crush
    np.testing.assert_allclose(x[held], s["C"], rtol=1e-9)
    np.testing.assert_allclose(v[held], 0.0, atol=1e-9 * V0)


@pytest.mark.parametrize("name", CASES)
def test_energy_bookkeeping_for_every_loading_law(name):
    r = example_two_phase(name).crash(V0)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-9)
    assert r.plastic_work >= 0
    assert r.metrics.restitution < 1


@pytest.mark.parametrize("name", CASES)
def test_a_template_fit_recovers_every_two_phase_model(name):
    truth = example_two_phase(name)
    r = truth.crash(V0, t=np.arange(0.0, 1.5 * truth.switch(V0)["t_sep"], 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=V0, mass=truth.m)
    fit = cc.fit(cc.TwoPhase(cc.get_model(name)), kin)
    assert isinstance(fit.model, cc.TwoPhase) and type(fit.model.loading) is type(truth.loading)
    expected = {**truth.loading.parameters, "k_u": truth.k_u, "x_p": truth.x_p}
    for key, value in expected.items():
        assert fit.parameters[key] == pytest.approx(value, rel=1e-4), key
    assert fit.contact_statistics.rmse < 1e-6


def test_a_template_is_a_family_to_fit():
    template = cc.TwoPhase(cc.Kelvin)
    assert template.is_template and template.name == "kelvin+unloading"
    assert repr(template) == "TwoPhase(Kelvin)"
    assert [p.name for p in template.parameter_specs()] == ["k", "c", "m", "k_u", "x_p"]
    assert cc.models.resolve("kelvin+unloading") == template
    with pytest.raises(ValueError, match="no parameters to simulate"):
        template.crash(V0)
    with pytest.raises(ValueError, match="no parameters to change"):
        template.replace(k=1e5)
    with pytest.raises(ValueError, match="model family to fit"):
        cc.TwoPhase(cc.Kelvin, k_u=1e6)


@pytest.mark.parametrize("name", CASES)
def test_purely_elastic_unloading_returns_the_stored_energy_for_every_loading_law(name):
    law = example(name)
    car = cc.TwoPhase.purely_elastic(law)
    r = car.crash(V0)
    s = r.switch
    assert s["x_p"] >= 0
    # the returned energy is exactly what the loading law's springs hold at maximum crush
    if law.unloads == "structure":
        stored = law.crash(V0, t=[0.0, s["t_m"]]).stored_energy[-1]
        assert r.returned_energy == pytest.approx(stored, rel=1e-9)
        # and the force is continuous at the switch
        assert s["k_u"] * (s["C"] - s["x_p"]) == pytest.approx(s["F_m"], rel=1e-9)
    assert 0 < r.restitution <= 1
    assert cc.load_model(car.to_json()) == car
    assert repr(car).endswith("elastic)")


def test_purely_elastic_keeps_a_spring_mass_elastic_and_a_kelvin_at_its_secant():
    assert cc.TwoPhase.purely_elastic(cc.SpringMass(k=4e5, m=1500.0)).crash(V0).restitution == 1.0
    kelvin = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
    s = cc.TwoPhase.purely_elastic(kelvin).switch(V0)
    assert s["x_p"] == pytest.approx(0.0, abs=1e-12)
    assert s["k_u"] == pytest.approx(s["F_m"] / s["C"], rel=1e-9)
    with pytest.raises(cc.ModelError, match="sets k_u and x_p itself"):
        cc.TwoPhase(kelvin, k_u=1e6, elastic=True)
