"""Models: the paper's tables, equivalences, and exactness against python-control and an ODE solver."""

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from scipy.integrate import solve_ivp

import crashctl as cc
from strategies import any_model, hybrids_by_roots, speeds

PAPER_T, PAPER_U, PAPER_V, PAPER_M = -32.75, 684.60, -500.00, 873.0
V0_PAPER = cc.kmh(35.0)


def rel_err(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max()


# -- the paper's tables -----------------------------------------------------------

@pytest.mark.parametrize("cls, table3", [
    (cc.Hybrid1, (13328.0, 584330.0, 17842.0)),
    (cc.Hybrid2, (13632.0, 597660.0, 18665.0)),
])
def test_table2_gives_table3(cls, table3):
    model = cls.from_coefficients(PAPER_T, PAPER_U, PAPER_V, m=PAPER_M)
    np.testing.assert_allclose((model.k1, model.k2, model.c), table3, rtol=1e-3)
    np.testing.assert_allclose(model.coefficients, (PAPER_T, PAPER_U, PAPER_V), rtol=1e-12)


def test_table4_model_side():
    response = cc.Hybrid1.from_coefficients(PAPER_T, PAPER_U, PAPER_V, m=PAPER_M).crash(V0_PAPER)
    assert response.max_crush == pytest.approx(0.516, abs=1e-3)
    assert response.time_of_max_crush == pytest.approx(0.1044, abs=5e-4)


def test_hybrid_coefficients_satisfy_paper_constraints():
    h = cc.Hybrid1.from_coefficients(PAPER_T, PAPER_U, PAPER_V, m=PAPER_M)
    assert all(h.constraints.values())


def test_equivalence_matches_equations_7_to_9():
    h2 = cc.Hybrid2(k1=13632.0, k2=597660.0, c=18665.0, m=873.0)
    h1 = h2.equivalent()
    s = h2.k1 + h2.k2
    np.testing.assert_allclose((h1.k1, h1.k2, h1.c),
                               (h2.k1 * h2.k2 / s, h2.k2 ** 2 / s, h2.k2 ** 2 / s ** 2 * h2.c),
                               rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(hybrids_by_roots())
def test_equivalence_round_trip_and_same_transfer_function(drawn):
    model, _ = drawn
    other = model.equivalent()
    assert type(other) is not type(model)
    back = other.equivalent()
    np.testing.assert_allclose(list(back.parameters.values()), list(model.parameters.values()),
                               rtol=1e-9)
    g1, g2 = model.tf(), other.tf()
    np.testing.assert_allclose(g1.num[0][0], g2.num[0][0], rtol=1e-9)
    np.testing.assert_allclose(g1.den[0][0], g2.den[0][0], rtol=1e-9)
    r1, r2 = model.crash(10.0), other.crash(10.0, t=model.crash(10.0).time)
    assert rel_err(r2.crush, r1.crush) < 1e-9


def test_two_mass_example_of_section_2_3():
    tm = cc.TwoMass(m1=450, m2=900, c1=13300, c2=9800, k1=1_099_000, k2=693_000)
    np.testing.assert_allclose(tm.coefficients, (62.22, 5074.0, 49350.9, 1880511), rtol=2e-4)
    np.testing.assert_allclose(tm.characteristic_polynomial()[1:], tm.coefficients, rtol=1e-12)
    v0 = cc.kmh(50.0)
    r = tm.crash(v0)

    def eom(_, z):  # paper (1), (2)
        x1, v1, x2, v2 = z
        a1 = -((13300 + 9800) * v1 + (1_099_000 + 693_000) * x1 - 9800 * v2 - 693_000 * x2) / 450
        a2 = -(9800 * v2 + 693_000 * x2 - 9800 * v1 - 693_000 * x1) / 900
        return [v1, a1, v2, a2]

    sol = solve_ivp(eom, (0, r.time[-1]), [0, v0, 0, v0], t_eval=r.time, rtol=1e-11, atol=1e-13,
                    method="DOP853")
    assert r.output("x1").max() == pytest.approx(sol.y[0].max(), rel=1e-6)
    assert r.crush.max() == pytest.approx(sol.y[2].max(), rel=1e-6)
    # the fore-frame peaks before the passenger compartment (the paper's Fig. 2)
    assert r.time[np.argmax(r.output("x1"))] < r.time[np.argmax(r.crush)]
    np.testing.assert_allclose(r.output("relative_crush"), r.crush - r.output("x1"))


# -- exactness: modal kernel vs python-control vs an ODE solver --------------------

def _equations_of_motion(model, v0):
    """Right-hand sides written from the equations of DESIGN §3, not from the model's matrices."""
    p = model.parameters
    if isinstance(model, cc.SpringMass):
        return (lambda _, z: [z[1], -p["k"] * z[0] / p["m"]]), [0.0, v0], 0
    if isinstance(model, cc.Kelvin):
        return (lambda _, z: [z[1], -(p["c"] * z[1] + p["k"] * z[0]) / p["m"]]), [0.0, v0], 0
    if isinstance(model, cc.Maxwell):
        k, c, m = p["k"], p["c"], p["m"]
        return (lambda _, z: [z[1], -k * (z[0] - z[2]) / m, k * (z[0] - z[2]) / c]), [0, v0, 0], 0
    if isinstance(model, (cc.Hybrid1, cc.Hybrid2)):
        k1, k2, c, m = p["k1"], p["k2"], p["c"], p["m"]
        if isinstance(model, cc.Hybrid1):  # (4)
            a2, a1, a0 = k2 / c, (k1 + k2) / m, k1 * k2 / (c * m)
        else:  # (5)
            a2, a1, a0 = (k1 + k2) / c, k2 / m, k1 * k2 / (c * m)
        return (lambda _, z: [z[1], z[2], -a2 * z[2] - a1 * z[1] - a0 * z[0]]), [0, v0, 0], 0
    m1, m2, k1, k2, c1, c2 = (p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2"))

    def two_mass(_, z):
        x1, v1, x2, v2 = z
        return [v1, -((c1 + c2) * v1 + (k1 + k2) * x1 - c2 * v2 - k2 * x2) / m1,
                v2, -(c2 * v2 + k2 * x2 - c2 * v1 - k2 * x1) / m2]
    return two_mass, [0, v0, 0, v0], 2


@settings(max_examples=80, deadline=None)
@given(any_model(), speeds)
def test_crash_response_matches_ode_integration(model, v0):
    r = model.crash(v0)
    rhs, z0, crush_index = _equations_of_motion(model, v0)
    sol = solve_ivp(rhs, (0.0, r.time[-1]), z0, t_eval=r.time, method="Radau",
                    rtol=1e-11, atol=1e-12 * max(v0 * r.time[-1], 1e-3))
    assert sol.success
    assert rel_err(r.crush, sol.y[crush_index]) < 1e-6
    assert rel_err(r.velocity, sol.y[crush_index + 1]) < 1e-6


@settings(max_examples=80, deadline=None)
@given(any_model(), speeds)
def test_crash_response_matches_python_control(model, v0):
    r = model.crash(v0)
    sys = model.ss()
    z0 = v0 * model._system[2]
    ref = ct.initial_response(sys, r.time, z0)
    rows = [1, 3, 5] if isinstance(model, cc.TwoMass) else [0, 1, 2]
    for row, ours in zip(rows, (r.crush, r.velocity, r.acceleration)):
        assert rel_err(ours, ref.outputs[row]) < 1e-6
    # a crash is the impulse response to the momentum m v0 (single-mass models)
    if not isinstance(model, cc.TwoMass):
        imp = ct.impulse_response(model.tf(), r.time)
        assert rel_err(r.crush, model.m * v0 * imp.outputs) < 1e-6


@settings(max_examples=60, deadline=None)
@given(hybrids_by_roots(), speeds)
def test_hybrid_closed_forms_every_root_case(drawn, v0):
    model, case = drawn
    expected = {"complex": "one real root and a complex pair", "real": "three distinct real roots",
                "double": "a double real root and a simple one", "triple": "a triple real root"}
    if case in expected:
        assert model.pole_case == expected[case]
    r = model.crash(v0)
    x, v, a = model.closed_form(v0, r.time)
    # closed forms are ill-conditioned next to a repeated root; the modal kernel is not
    tol = 1e-6 if case in expected else 1e-3
    assert rel_err(x, r.crush) < tol
    assert rel_err(v, r.velocity) < tol
    assert rel_err(a, r.acceleration) < tol


def test_beta_epsilon_omega_are_the_poles():
    h = cc.Hybrid1.from_coefficients(PAPER_T, PAPER_U, PAPER_V, m=PAPER_M)
    poles = h.poles()
    beta = poles[np.abs(poles.imag) < 1e-9].real
    assert h.beta == pytest.approx(beta[0], rel=1e-10)
    pair = poles[poles.imag > 0][0]
    assert h.epsilon == pytest.approx(pair.real, rel=1e-10)
    assert h.omega == pytest.approx(pair.imag, rel=1e-10)


def test_three_real_roots_have_no_omega():
    h = cc.Hybrid1(k1=3470.0, k2=769000.0, c=12630.0, m=872.0)
    assert h.pole_case == "three distinct real roots"
    assert np.isnan(h.omega)


# -- energy ----------------------------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(any_model(), speeds)
def test_energy_balance_at_every_sample(model, v0):
    r = model.crash(v0)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    assert np.abs(total - r.initial_energy).max() <= 1e-6 * r.initial_energy
    assert (np.diff(r.dissipated_energy) >= -1e-9 * r.initial_energy).all()


def test_energy_balance_on_a_non_uniform_grid():
    model = cc.Hybrid2(k1=2e4, k2=6e5, c=2e4, m=900.0)
    t = np.sort(np.concatenate([[0.0], np.random.default_rng(1).uniform(0, 0.3, 400)]))
    r = model.crash(12.0, t=t)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-9)


def test_spring_mass_is_elastic_and_kelvin_is_not():
    r = cc.SpringMass(k=4e5, m=1000.0).crash(10.0)
    assert r.restitution == pytest.approx(1.0, abs=1e-9)
    assert r.max_crush == pytest.approx(10.0 / np.sqrt(400.0), rel=1e-9)
    assert r.time_of_max_crush == pytest.approx(np.pi / 2 / 20.0, rel=1e-9)
    assert r.dissipated_energy.max() == 0.0
    rk = cc.Kelvin(k=4e5, c=8e3, m=1000.0).crash(10.0)
    assert 0 < rk.restitution < 1
    assert rk.metrics.energy_dissipated == pytest.approx(
        (1 - rk.restitution ** 2) * 0.5 * 1000.0 * 100.0)


# -- systems -----------------------------------------------------------------------------

@pytest.mark.parametrize("model", [
    cc.SpringMass(k=1e6, m=1000.0), cc.Kelvin(k=1e6, c=2e4, m=1000.0),
    cc.Maxwell(k=1e6, c=3e4, m=1000.0), cc.Hybrid1(k1=1e5, k2=1e6, c=2e4, m=1000.0),
    cc.Hybrid2(k1=1e5, k2=1e6, c=2e4, m=1000.0),
    cc.TwoMass(m1=450, m2=900, c1=13300, c2=9800, k1=1_099_000, k2=693_000)])
def test_tf_and_ss_are_plain_python_control_systems(model):
    G, S = model.tf(), model.ss()
    assert type(G) is ct.TransferFunction and type(S) is ct.StateSpace
    assert S.state_labels == list(model.state_names)
    poles = np.sort_complex(model.poles())
    np.testing.assert_allclose(np.sort_complex(np.roots(G.den[0][0])), poles, rtol=1e-8,
                               atol=1e-9 * np.abs(poles).max())
    # the transfer function is the crush output(s) of the state-space model
    rows = [0, 1] if isinstance(model, cc.TwoMass) else [0]
    S_crush = ct.ss2tf(S[rows, :])
    w = np.logspace(0.1, 3.1, 7)
    ours, ref = G.frequency_response(w).complex, S_crush.frequency_response(w).complex
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())


def test_python_control_operations_work_on_the_systems():
    G = cc.Hybrid1.from_coefficients(PAPER_T, PAPER_U, PAPER_V, m=PAPER_M).tf()
    loop = ct.feedback(G, 1e4)
    assert isinstance(loop, ct.TransferFunction)
    assert np.all(loop.poles().real < 0)


# -- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    (dict(k=-1.0, m=1000.0), "k must be a finite positive number, got -1.0"),
    (dict(k=1e5, m=0.0), "m must be a finite positive number"),
    (dict(k=float("nan"), m=1.0), "k must be a finite positive number"),
    (dict(k=float("inf"), m=1.0), "k must be a finite positive number"),
])
def test_bad_parameters_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        cc.SpringMass(**kwargs)


@pytest.mark.parametrize("value", ["1e5", None, True, [1e5]])
def test_wrong_parameter_types_raise_type_error(value):
    with pytest.raises(TypeError, match="k1 must be a real number"):
        cc.Hybrid1(k1=value, k2=1e5, c=1e3, m=1000.0)


def test_models_are_immutable():
    h = cc.Hybrid1(k1=1e5, k2=1e6, c=2e4, m=1000.0)
    with pytest.raises(AttributeError):
        h.k1 = 3.0


@pytest.mark.parametrize("t, u, v, condition", [
    (32.75, 684.6, -500.0, "t < 0"), (-32.75, -684.6, -500.0, "u > 0"),
    (-32.75, 684.6, 500.0, "v < 0"), (-0.5, 684.6, -500.0, r"u\*t < v"),
])
def test_unrealizable_coefficients_name_the_condition(t, u, v, condition):
    for cls in (cc.Hybrid1, cc.Hybrid2):
        with pytest.raises(ValueError, match=condition):
            cls.from_coefficients(t, u, v, m=873.0)


def test_bad_crash_requests():
    h = cc.Kelvin(k=1e5, c=1e3, m=1000.0)
    with pytest.raises(ValueError, match="v0 must be a finite positive number"):
        h.crash(-3.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        h.crash(10.0, t=[0.0, 0.2, 0.1])
    with pytest.raises(ValueError, match=">= 0"):
        h.crash(10.0, t=[-0.1, 0.2])
    with pytest.raises(ValueError, match="unknown model 'hybrid3'"):
        cc.get_model("hybrid3")
    with pytest.raises(TypeError, match="missing c"):
        cc.Kelvin.crash_batch(10.0, [0.0, 0.1], k=1e5, m=1e3)


def test_crash_batch_matches_single_models():
    k = np.array([1e5, 3e5, 1e6])
    t = np.linspace(0, 0.2, 201)
    batch = cc.Hybrid2.crash_batch(12.0, t, k1=2e4, k2=k, c=1.5e4, m=900.0)
    for i, ki in enumerate(k):
        r = cc.Hybrid2(k1=2e4, k2=ki, c=1.5e4, m=900.0).crash(12.0, t=t)
        np.testing.assert_allclose(batch[i], np.vstack([r.crush, r.velocity, r.acceleration]),
                                   rtol=1e-12, atol=1e-12)


def test_response_is_time_response_data():
    r = cc.Kelvin(k=1e5, c=1e3, m=1000.0).crash(10.0)
    assert isinstance(r, ct.TimeResponseData)
    df = r.to_pandas()
    assert list(df.columns) == ["time [s]", "crush [m]", "velocity [m/s]", "acceleration [m/s²]",
                                "kinetic energy [J]", "spring k energy [J]", "damper c energy [J]"]
    np.testing.assert_allclose(df["crush [m]"], r.crush)
    r.plot()


def test_the_default_grid_resolves_a_fast_oscillation():
    # a 2537 rad/s mode over a 2.6 s crash: 2001 samples would see it at 1.3 ms,
    # half its period, and the sampled peak would start in the wrong lobe
    params = dict(m1=400.3918136421067, m2=4288.388140712821, k1=2578292070.6141486,
                  k2=671.5959076857193, c1=1361.9784648896382, c2=13951.350823015915)
    model = cc.TwoMass(**params)
    r = model.crash(3.6058097190464324)
    period = 2 * np.pi / np.abs(model.poles().imag).max()
    assert r.time[1] - r.time[0] <= period / 15
    dense = model.crash(3.6058097190464324, t=np.linspace(0.0, 0.01, 200_001))
    assert r.metrics.peak_deceleration == pytest.approx(-dense.acceleration.min(), rel=1e-6)
