"""Nonlinear and staged laws: protocol, exactness against ODE solvers, limits, fits."""

import dataclasses

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.models.nonlinear import (NonlinearModel, PowerLaw, RateDamper, Tabulated,
                                       ThreeStage, TwoStage)

from model_cases import NONLINEAR_CASES, V0, nonlinear_example
from strategies import dampings, log_uniform, masses, speeds, stiffnesses

NAMES = list(NONLINEAR_CASES)


def reference(model, v0, t_end):
    """x, v of an independent ODE integration (Radau, rtol 1e-11) with its own contact logic."""
    m = model.m

    def rhs(t, z):
        return [z[1], -float(model.contact_force(z[0], z[1])) / m]

    def stop(t, z):
        return z[1]

    stop.terminal, stop.direction = True, -1

    def release(t, z):
        return float(model.contact_force(z[0], z[1])) if z[0] > 0 else -1.0

    release.terminal, release.direction = True, -1

    def phase(span, y0, event):
        # Radau needs the Jacobian, which a velocity exponent below 1 makes infinite
        # at v = 0, where the unloading starts: LSODA then starts on Adams steps
        for method in ("Radau", "LSODA"):
            sol = solve_ivp(rhs, span, y0, method=method, rtol=1e-11, atol=1e-13, events=event,
                            dense_output=True)
            if sol.status == 1:
                return sol
        raise AssertionError(f"the reference ODE of {model!r} at v0 = {v0} m/s reached no "
                             f"{event.__name__} event in {span} s: {sol.message}")

    first = phase((0, t_end), [0.0, v0], stop)
    t_m = first.t_events[0][0]
    second = phase((t_m, t_end), [first.y_events[0][0][0], 0.0], release)
    t_s = second.t_events[0][0]
    x_s, v_s = second.sol(t_s)

    def at(t):
        t = np.asarray(t, float)
        x, v = np.empty_like(t), np.empty_like(t)
        for mask, sol in ((t <= t_m, first), ((t > t_m) & (t <= t_s), second)):
            x[mask], v[mask] = sol.sol(t[mask])
        free = t > t_s
        x[free], v[free] = x_s + v_s * (t[free] - t_s), v_s
        return x, v

    return at, t_m, t_s, v_s


# ---------------------------------------------------------------------------
# the protocol

@pytest.mark.parametrize("name", NAMES)
def test_laws_are_registered_declared_and_immutable(name):
    model = nonlinear_example(name)
    cls = type(model)
    assert isinstance(model, NonlinearModel) and not cls.linear
    assert cc.get_model(name) is cls and cc.resolve(name) is cls
    assert name not in list(cc.MODELS)  # the linear tools iterate the registry
    assert model.parameters == {k: v for k, v in NONLINEAR_CASES[name].items()
                                if k in cls.parameter_names()}
    for spec in cls.parameter_specs():
        assert spec.description and spec.role in cc.ROLES
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.m = 1.0
    heavier = model.replace(m=2000.0)
    assert heavier.m == 2000.0 and model.m == 1500.0 and type(heavier) is cls
    with pytest.raises(cc.ModelError, match="must be a finite positive number"):
        model.replace(m=-1.0)
    assert cc.load_model(model.to_json()) == model
    assert cc.load_model(cc.TwoPhase(model, k_u=5e6).to_json()) == cc.TwoPhase(model, k_u=5e6)


@pytest.mark.parametrize("name", NAMES)
def test_linear_tools_refuse_a_nonlinear_law(name):
    model = nonlinear_example(name)
    for call in (model.ss, model.tf, model.poles):
        with pytest.raises(cc.ModelError, match=f"{type(model).__name__} is a nonlinear law.*crash"):
            call()
    params = model.parameters
    with pytest.raises(cc.ModelError, match="sweep needs a linear model.*nonlinear"):
        cc.sweep(name, 15.0, **params)
    with pytest.raises(cc.ModelError, match="crash_batch is defined for linear models only"):
        type(model).crash_batch(15.0, [0.0, 0.01], **params)
    with pytest.raises(cc.ModelError, match="crash_polynomials"):
        type(model).crash_polynomials(**params)


def test_knots_must_increase():
    with pytest.raises(cc.ModelError, match="d1 = 0.5 m must lie below d2 = 0.4 m"):
        ThreeStage(k1=3e5, k2=1e6, k3=4e5, d1=0.5, d2=0.4, c=8e3, m=1500.0)


def test_tabulated_checks_and_cleans_its_curve():
    with pytest.raises(cc.ModelError, match="increase strictly"):
        Tabulated(crush=[0.0, 0.3, 0.2], force=[0.0, 1e5, 2e5], m=1000.0)
    with pytest.raises(cc.ModelError, match="force must be >= 0"):
        Tabulated(crush=[0.0, 0.3], force=[0.0, -1.0], m=1000.0)
    law = Tabulated.from_curve([0.0, 0.1, 0.05, 0.2], [0.0, 2e4, 9e9, -5.0], m=1000.0)
    assert law.crush == (0.0, 0.1, 0.2) and law.force == (0.0, 2e4, 0.0)
    assert Tabulated(crush=[0.1, 0.2], force=[1e4, 2e4], m=1000.0).crush[0] == 0.0


# ---------------------------------------------------------------------------
# exactness

@pytest.mark.parametrize("name", NAMES)
def test_crash_agrees_with_an_independent_ode(name):
    model = nonlinear_example(name)
    v0 = 10.0 if name == "tabulated" else V0
    r = model.crash(v0)
    at, t_m, t_s, v_s = reference(model, v0, 2.0 * r.time[-1])
    x, v = at(r.time)
    peak = r.max_crush
    np.testing.assert_allclose(r.crush, x, atol=1e-6 * peak)
    np.testing.assert_allclose(r.velocity, v, atol=1e-6 * v0)
    assert r.time_of_max_crush == pytest.approx(t_m, rel=1e-6)
    assert r.separation_time == pytest.approx(t_s, rel=1e-6)
    assert r.rebound_velocity == pytest.approx(v_s, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_python_control_nlsys_agrees_with_crash(name):
    model = nonlinear_example(name)
    v0 = 10.0 if name == "tabulated" else V0
    r = model.crash(v0)
    res = ct.input_output_response(model.nlsys(v0=v0), r.time, 0.0, X0=model.initial_state(v0),
                                   solve_ivp_method="Radau",
                                   solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12, max_step=1e-3))
    np.testing.assert_allclose(res.outputs[0], r.crush, atol=1e-6 * r.max_crush)
    np.testing.assert_allclose(res.outputs[1], r.velocity, atol=1e-5 * v0)


@pytest.mark.parametrize("name", NAMES)
def test_energy_balance(name):
    model = nonlinear_example(name)
    r = model.crash(10.0 if name == "tabulated" else V0)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-8)
    assert np.all(np.diff(r.dissipated_energy) >= -1e-9 * r.initial_energy)


def kelvin_pair(k=4e5, c=2e4, m=1500.0):
    return cc.Kelvin(k=k, c=c, m=m)


@pytest.mark.parametrize("law", [PowerLaw(k=4e5, n=1.0, c=2e4, m=1500.0),
                                 TwoStage(k1=4e5, k2=4e5, d1=0.3, c=2e4, m=1500.0),
                                 ThreeStage(k1=4e5, k2=4e5, k3=4e5, d1=0.1, d2=0.3, c=2e4, m=1500.0),
                                 RateDamper(k=4e5, c=2e4, alpha=1.0, m=1500.0)])
def test_the_kelvin_limits(law):
    kelvin = kelvin_pair().crash(V0)
    r = law.crash(V0, t=kelvin.time)
    contact = kelvin.time <= kelvin.separation_time
    tol = 1e-12 if law.piecewise else 1e-9
    np.testing.assert_allclose(r.crush[contact], kelvin.crush[contact], atol=tol * kelvin.max_crush)
    for key in ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                "restitution", "peak_deceleration"):
        assert getattr(r, key) == pytest.approx(getattr(kelvin, key), rel=1e-8), key


def test_tabulated_law_of_a_linear_spring_is_the_spring():
    k, m = 4e5, 1500.0
    x = np.linspace(0.0, 1.0, 7)
    r = Tabulated(crush=x, force=k * x, m=m).crash(V0)
    w = np.sqrt(k / m)
    assert r.max_crush == pytest.approx(V0 / w, rel=1e-12)
    assert r.separation_time == pytest.approx(np.pi / w, rel=1e-12)
    assert r.restitution == 1.0


def test_a_stiffening_stage_raises_the_peak():
    soft = TwoStage(k1=4e5, k2=4e5, d1=0.3, c=2e4, m=1500.0).crash(V0)
    stiff = TwoStage(k1=4e5, k2=2e6, d1=0.3, c=2e4, m=1500.0).crash(V0)
    assert stiff.max_crush < soft.max_crush
    # beyond d1 the force grows by (k2 - k1)(x - d1) more
    extra = (2e6 - 4e5) * (stiff.max_crush - 0.3) / 1500.0
    assert stiff.peak_deceleration > soft.peak_deceleration + 0.5 * extra


@settings(max_examples=30, deadline=None)
@given(k1=log_uniform(1e4, 1e8), k2=log_uniform(1e4, 1e8), f=st.floats(0.05, 0.95),
       c=log_uniform(1e1, 1e6), m=masses, v0=speeds)
def test_staged_law_property_exact_and_balanced(k1, k2, f, c, m, v0):
    kelvin = cc.Kelvin(k=k1, c=c, m=m)
    d1 = f * kelvin.crash(v0).max_crush
    law = TwoStage(k1=k1, k2=k2, d1=d1, c=c, m=m)
    r = law.crash(v0)
    at, t_m, t_s, v_s = reference(law, v0, 4.0 * r.time[-1])
    x, v = at(r.time)
    np.testing.assert_allclose(r.crush, x, atol=1e-6 * r.max_crush)
    assert r.separation_time == pytest.approx(t_s, rel=1e-6)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-7)
    assert 0.0 <= r.restitution <= 1.0


@settings(max_examples=15, deadline=None)
@given(k=stiffnesses, n=st.floats(0.3, 3.0), c=dampings, m=masses, v0=speeds)
def test_power_law_property_exact_and_balanced(k, n, c, m, v0):
    law = PowerLaw(k=k, n=n, c=c, m=m)
    r = law.crash(v0)
    at, t_m, t_s, v_s = reference(law, v0, 4.0 * r.time[-1])
    x, _ = at(r.time)
    np.testing.assert_allclose(r.crush, x, atol=1e-6 * r.max_crush)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-7)


@settings(max_examples=15, deadline=None)
@given(k=stiffnesses, c=dampings, alpha=st.floats(0.3, 2.5), m=masses, v0=speeds)
def test_rate_damper_property_exact(k, c, alpha, m, v0):
    law = RateDamper(k=k, c=c, alpha=alpha, m=m)
    r = law.crash(v0)
    at, t_m, t_s, v_s = reference(law, v0, 4.0 * r.time[-1])
    x, _ = at(r.time)
    np.testing.assert_allclose(r.crush, x, atol=1e-6 * r.max_crush)
    assert r.time_of_max_crush == pytest.approx(t_m, rel=1e-6)


# ---------------------------------------------------------------------------
# fits

@pytest.mark.parametrize("truth", [TwoStage(k1=2e5, k2=1.2e6, d1=0.3, c=1e4, m=1500.0),
                                   ThreeStage(k1=3e5, k2=1e6, k3=4e5, d1=0.2, d2=0.45, c=8e3,
                                              m=1500.0),
                                   PowerLaw(k=8e5, n=1.5, c=5e3, m=1500.0)])
def test_fit_recovers_a_synthetic_test(truth):
    test = truth.crash(V0, t=np.arange(0.0, 0.2, 1e-4))
    result = cc.fit(type(truth), test)
    assert result.name == truth.name and isinstance(result.model, type(truth))
    for key, value in truth.parameters.items():
        assert result.parameters[key] == pytest.approx(value, rel=1e-4), key
    assert result.statistics.rmse < 1e-6


def test_fit_tabulated_is_the_tests_loading_curve():
    test = cc.fitting.problem.as_kinematics(cc.datasets.nhtsa_10146())
    result = cc.fit("tabulated", test)
    assert result.model == Tabulated.from_test(test)
    assert result.metrics["max_crush"]["error_percent"] == pytest.approx(0.0, abs=1.0)


def test_two_phase_staged_fit_of_the_builtin_test():
    result = cc.fit("three-stage+unloading", cc.datasets.nhtsa_10146())
    assert isinstance(result.model, cc.TwoPhase) and result.model.loading.name == "three-stage"
    errors = {k: abs(v["error_percent"]) for k, v in result.metrics.items()}
    assert errors["max_crush"] < 1 and errors["time_of_max_crush"] < 3
    assert errors["rebound_velocity"] < 10
    assert result.contact_statistics.rmse < 2e-3
    kelvin = cc.fit("kelvin+unloading", cc.datasets.nhtsa_10146())
    # the staged law gets closer to the peak than the linear law does
    assert errors["peak_deceleration"] < abs(kelvin.metrics["peak_deceleration"]["error_percent"])


def test_two_phase_nlsys_of_a_nonlinear_law_agrees_with_crash():
    car = cc.TwoPhase(PowerLaw(k=8e5, n=1.5, c=5e3, m=1500.0), k_u=5e6)
    r = car.crash(12.0)
    res = ct.input_output_response(car.nlsys(v0=12.0), r.time, 0.0, X0=car.initial_state(12.0),
                                   solve_ivp_method="Radau",
                                   solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12, max_step=1e-3))
    np.testing.assert_allclose(res.outputs[0], r.crush, atol=1e-5 * r.max_crush)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-8)


def test_fit_refuses_a_mass_split_for_a_nonlinear_law():
    with pytest.raises(cc.FitError, match="single mass; mass_split cannot be set"):
        cc.fit("two-stage", cc.datasets.nhtsa_10146(), mass_split=0.3)


def test_compare_ranks_the_nonlinear_laws_with_the_linear_ones():
    models = ("kelvin+unloading", "two-stage+unloading", "three-stage+unloading",
              "power-law+unloading")
    comparison = cc.compare(cc.datasets.nhtsa_10146(), models=models)
    assert sorted(r.name for r in comparison) == sorted(models) and not comparison.failures
    assert comparison["three-stage+unloading"].model.loading.name == "three-stage"
    # the staged loading law follows the measured pulse closer than the linear one
    rmse = {r.name: r.contact_statistics.rmse for r in comparison}
    assert rmse["three-stage+unloading"] < rmse["kelvin+unloading"]
    assert comparison.best.name != "kelvin+unloading"


def test_the_linear_collision_tools_refuse_a_nonlinear_law():
    # collide integrates it (tests/test_collision_integrated.py); the linear pair and the
    # collision sweep say what they take
    from crashctl.collision import CollisionSystem, collision_metrics

    law = nonlinear_example("two-stage")
    with pytest.raises(cc.ModelError, match="TwoStage is a nonlinear law.*collide integrates"):
        CollisionSystem(law, cc.RIGID_BARRIER)
    with pytest.raises(cc.ModelError, match="TwoStage is a nonlinear law.*one collision at a"):
        collision_metrics(law, cc.Kelvin(k=8e5, c=2e4, m=1500.0), V0)


@pytest.fixture(scope="module")
def staged_comparison():
    return cc.compare(cc.datasets.nhtsa_10146(),
                      models=("kelvin+unloading", "two-stage+unloading"))


def test_figures_of_a_comparison_show_the_linear_laws_only(staged_comparison):
    import matplotlib
    matplotlib.use("Agg")
    from crashctl import plotting

    items, systems, labels, _ = plotting._systems([staged_comparison], None)
    assert labels == ["kelvin+unloading: loading law"] and len(systems) == 1
    fig, ax = plotting.plot_pole_zero(staged_comparison)
    fig, axes = plotting.plot_bode(staged_comparison)
    staged_only = cc.compare(cc.datasets.nhtsa_10146(), models=("two-stage+unloading",))
    with pytest.raises(ValueError, match="none of the models is a linear time-invariant"):
        plotting.plot_pole_zero(staged_only)


def test_force_deflection_curves_keep_each_models_style(staged_comparison):
    import matplotlib
    matplotlib.use("Agg")
    from crashctl import plotting
    from crashctl.forces import force_deflection, plot_force_deflection

    curves = [force_deflection(r.response, label=r.name) for r in staged_comparison]
    assert [c.model for c in curves] == [r.model for r in staged_comparison]
    fig, ax = plot_force_deflection(None, *curves)
    for line, r in zip(ax.get_lines(), staged_comparison):
        style = plotting._model_style(r.model, 0)
        assert line.get_linestyle() == "-." and matplotlib.colors.same_color(line.get_color(),
                                                                             style["color"])
    # the staged law and the Kelvin law are told apart by colour
    assert not matplotlib.colors.same_color(*[line.get_color() for line in ax.get_lines()[:2]])


def test_a_staged_fit_says_which_parameters_the_data_do_not_determine():
    result = cc.fit("three-stage+unloading", cc.datasets.nhtsa_10146())
    law = result.model.loading
    # the middle stage is a plateau (k2 ≈ 0) and the damping is near zero: both free
    assert law.k2 < 1e-3 * law.k1
    notes = [n for n in result.notes if n.startswith("not determined by the data")]
    assert any(": k2 = " in n for n in notes) and any(": c = " in n for n in notes)
    assert not any(": k1 = " in n or ": d1 = " in n for n in notes)


def test_the_acceleration_is_compared_after_the_tests_filter():
    from crashctl.filters import cfc_filter_from_rest
    from crashctl.fitting.result import _gof

    pulse = cc.datasets.nhtsa_10146()                 # CFC 60
    result = cc.fit("two-stage", pulse, objective="all")
    test = result.test
    model = result.model.crash(test.v0, t=test.time)
    dt = test.time[1] - test.time[0]
    filtered = cfc_filter_from_rest(model.acceleration, dt, 60.0)
    stats = result.statistics_by_signal["acceleration"]
    assert stats.sse == pytest.approx(_gof(test.acceleration, filtered, 4).sse, rel=1e-9)
    # the raw model acceleration would be a different, larger misfit
    assert _gof(test.acceleration, model.acceleration, 4).sse > 1.01 * stats.sse
    # noise-free kinematics record no filter: the truth is recovered with the acceleration
    truth = TwoStage(k1=2e5, k2=1.2e6, d1=0.3, c=1e4, m=1500.0)
    exact = cc.fit("two-stage", truth.crash(15.0, t=np.arange(0.0, 0.15, 1e-4)), objective="all")
    for k, v in truth.parameters.items():
        assert exact.parameters[k] == pytest.approx(v, rel=1e-6), k
