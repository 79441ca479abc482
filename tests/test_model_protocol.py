"""The model protocol, checked for every registered model from one table of cases.

Each model states its dynamics once (state-space arrays); these tests derive
everything else independently — polynomials by Faddeev–LeVerrier, responses
by a stiff ODE solver — and hold the model's own forms against them.
"""

import dataclasses

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.models.base import state_space_polynomials

from model_cases import CASES, NONLINEAR_CASES, V0, example


def test_every_registered_model_has_a_case():
    assert set(CASES) == set(cc.MODELS), "add a row to tests/model_cases.py for a new model"
    assert set(NONLINEAR_CASES) == set(cc.MODELS.nonlinear), \
        "add a row to NONLINEAR_CASES in tests/model_cases.py for a new nonlinear law"
    assert not set(CASES) & set(NONLINEAR_CASES)


def test_registry_iterates_linear_models_and_finds_nonlinear_ones():
    assert all(cls.linear for cls in cc.MODELS.values())
    for name, cls in cc.MODELS.nonlinear.items():
        assert not cls.linear and name not in list(cc.MODELS)
        assert cc.MODELS[name] is cls and cc.get_model(name) is cls
        assert cc.MODELS.all_models()[name] is cls


@pytest.mark.parametrize("name", CASES)
def test_registry_finds_names_aliases_and_classes(name):
    cls = cc.MODELS[name]
    assert cc.get_model(name) is cls
    assert cc.get_model(cls) is cls
    assert cc.get_model(example(name)) is cls
    assert cc.get_model(name.upper().replace("-", "_")) is cls
    for alias in cls.aliases:
        assert cc.MODELS[alias] is cls


def test_unknown_model_names_the_registered_ones():
    with pytest.raises(cc.ModelError, match="unknown model 'hybrid3'; expected one of .*burgers"):
        cc.get_model("hybrid3")


@pytest.mark.parametrize("name", CASES)
def test_parameters_are_declared_with_roles_and_units(name):
    model = example(name)
    specs = model.parameter_specs()
    assert [s.name for s in specs] == list(CASES[name])
    assert model.parameters == CASES[name]
    units = {"stiffness": "N/m", "damping": "N·s/m", "mass": "kg"}
    for s in specs:
        assert s.role in units and s.unit == units[s.role] and s.description
        assert s.fixed == (s.role == "mass")
    assert model.total_mass == pytest.approx(sum(CASES[name][n]
                                                 for n in model.parameters_with_role("mass")))


@pytest.mark.parametrize("name", CASES)
def test_replace_returns_a_new_validated_model(name):
    model = example(name)
    first = model.parameter_names()[0]
    changed = model.replace(**{first: 2 * CASES[name][first]})
    assert type(changed) is type(model) and changed is not model
    assert getattr(changed, first) == 2 * CASES[name][first]
    assert getattr(model, first) == CASES[name][first]
    with pytest.raises(cc.ModelError, match=f"{first} must be a finite positive number"):
        model.replace(**{first: -1.0})
    with pytest.raises(cc.ModelError, match="has no parameter zeta"):
        model.replace(zeta=1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(model, first, 1.0)


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("bad", [0.0, -3.0, np.nan, np.inf])
def test_every_parameter_is_checked(name, bad):
    for param in CASES[name]:
        with pytest.raises(ValueError, match=param):
            cc.MODELS[name](**{**CASES[name], param: bad})


@pytest.mark.parametrize("name", CASES)
def test_polynomials_agree_with_the_state_space_source(name):
    cls = cc.MODELS[name]
    p = {k: np.float64(v) for k, v in CASES[name].items()}
    num, den = cls.crash_polynomials(**p)
    A, _, z1, C, _ = cls._arrays(p)
    num_ss, den_ss = state_space_polynomials(A, z1, C[cls._crash_output_rows[0]])
    np.testing.assert_allclose(den, np.array(den_ss, float), rtol=1e-12)
    np.testing.assert_allclose(num, np.array(num_ss, float), rtol=1e-12)
    # and against numpy's characteristic polynomial of A
    np.testing.assert_allclose(den, np.poly(A), rtol=1e-9, atol=1e-9 * np.abs(den).max())


@pytest.mark.parametrize("name", CASES)
def test_complex_steps_differentiate_the_polynomials(name):
    cls = cc.MODELS[name]
    p = {k: np.float64(v) for k, v in CASES[name].items()}
    key = cls.parameters_with_role("stiffness")[0]
    h = 1e-30
    _, den_c = cls.crash_polynomials(**{**p, key: p[key] + 1j * h})
    rel = 1e-6
    _, hi = cls.crash_polynomials(**{**p, key: p[key] * (1 + rel)})
    _, lo = cls.crash_polynomials(**{**p, key: p[key] * (1 - rel)})
    central = (hi - lo) / (2 * rel * p[key])
    np.testing.assert_allclose(den_c.imag / h, central, rtol=1e-6, atol=1e-9 * np.abs(central).max())


@pytest.mark.parametrize("name", CASES)
def test_transfer_function_agrees_with_state_space(name):
    model = example(name)
    G = model.crush_tf()
    S = model.ss()
    row = S.output_labels.index("x2" if model.measured else "crush")
    col = S.input_labels.index(G.input_labels[0])
    for s in (1j * 3.0, 1j * 30.0, 2.0 + 10j):
        assert complex(G(s)) == pytest.approx(complex(S(s)[row, col]), rel=1e-9)


@pytest.mark.parametrize("name", CASES)
def test_crash_agrees_with_an_ode_and_python_control(name):
    model = example(name)
    r = model.crash(V0)
    A, _, z1, C, _ = model._system
    sol = solve_ivp(lambda t, z: A @ z, (0, r.time[-1]), V0 * z1, t_eval=r.time,
                    method="Radau", rtol=1e-11, atol=1e-13)
    rows = C[list(model._crash_output_rows)[:3]] @ sol.y
    scale = np.abs(r.crush).max()
    np.testing.assert_allclose(r.crush, rows[0], atol=1e-7 * scale)
    np.testing.assert_allclose(r.velocity, rows[1], atol=1e-7 * V0)
    init = ct.initial_response(model.ss(), r.time, V0 * z1)
    np.testing.assert_allclose(r.crush, init.outputs[list(model.output_names).index(
        "x2" if model.measured else "crush")], atol=1e-9 * scale)


@pytest.mark.parametrize("name", CASES)
def test_energy_balance_per_element(name):
    r = example(name).crash(V0)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-8)
    assert set(r.spring_energy) == set(example(name).parameters_with_role("stiffness"))
    assert set(r.damper_energy) == set(example(name).parameters_with_role("damping"))
    for history in r.damper_energy.values():
        assert np.all(np.diff(history) >= -1e-9 * r.initial_energy)


@pytest.mark.parametrize("name", CASES)
def test_crash_batch_matches_single_crashes(name):
    cls = cc.MODELS[name]
    key = cls.parameters_with_role("stiffness")[0]
    values = np.array([0.5, 1.0, 2.0]) * CASES[name][key]
    t = np.linspace(0, 0.15, 61)
    y = cls.crash_batch(V0, t, **{**CASES[name], key: values})
    for i, value in enumerate(values):
        r = example(name).replace(**{key: value}).crash(V0, t=t)
        np.testing.assert_allclose(y[i, 0], r.crush, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------------
# the Burgers model's limits

def test_burgers_without_the_kelvin_damper_stroke_is_maxwell():
    k1, c1, m = 1e6, 6e4, 1500.0
    t = np.linspace(0, 0.2, 201)
    burgers = cc.Burgers(k1=k1, c1=c1, k2=5e5, c2=1e12, m=m).crash(V0, t=t)
    maxwell = cc.Maxwell(k=k1, c=c1, m=m).crash(V0, t=t)
    np.testing.assert_allclose(burgers.crush, maxwell.crush, atol=1e-6)
    assert burgers.max_crush == pytest.approx(maxwell.max_crush, rel=1e-5)


def test_burgers_with_a_locked_maxwell_damper_is_hybrid2():
    t = np.linspace(0, 0.2, 201)
    burgers = cc.Burgers(k1=1e6, c1=1e13, k2=5e5, c2=4e4, m=1500.0).crash(V0, t=t)
    hybrid2 = cc.Hybrid2(k1=5e5, k2=1e6, c=4e4, m=1500.0).crash(V0, t=t)
    np.testing.assert_allclose(burgers.crush, hybrid2.crush, atol=1e-6)
    assert burgers.restitution == pytest.approx(hybrid2.restitution, rel=1e-5)


def test_burgers_keeps_a_permanent_crush():
    model = cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0)
    assert model.poles()[-1] == 0.0
    assert np.all(model.poles()[:-1].real < 0)


def test_burgers_says_when_it_is_at_a_limit():
    locked = cc.Burgers(k1=1e6, c1=1e13, k2=5e5, c2=4e4, m=1500.0)
    assert any("hybrid 2 limit" in n for n in locked.fit_notes())
    stiff_kelvin = cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=1e12, m=1500.0)
    assert any("Maxwell limit" in n for n in stiff_kelvin.fit_notes())
    assert cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0).fit_notes() == []
    assert locked.hybrid2_limit() == cc.Hybrid2(k1=5e5, k2=1e6, c=4e4, m=1500.0)


@pytest.mark.parametrize("cls", [cc.Hybrid1, cc.Hybrid2])
def test_hybrid_notes_name_the_right_limit(cls):
    m = 1500.0
    maxwell_like = cc.Hybrid1(k1=1.0, k2=1e6, c=6e4, m=m)
    kelvin_like = cc.Hybrid1(k1=4e5, k2=1e11, c=2e4, m=m)
    plain = cc.Hybrid1(k1=1.2e5, k2=1.4e6, c=3.5e4, m=m)
    as_cls = {h: h.equivalents()[cls.name] for h in (maxwell_like, kelvin_like, plain)}
    assert any("Maxwell model" in n for n in as_cls[maxwell_like].fit_notes())
    assert any("Kelvin model" in n for n in as_cls[kelvin_like].fit_notes())
    assert as_cls[plain].fit_notes() == []
