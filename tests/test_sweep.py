"""Vectorised design sweeps against the per-model exact crash metrics."""

import dataclasses

import numpy as np
import pytest

import crashctl as cc
from crashctl.metrics import SWEPT

from model_cases import CASES, V0, example

COMPARED = ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
            "restitution", "peak_deceleration")


def random_designs(name, n, seed):
    """Random designs of a registered model, drawn by parameter role.

    Stiffnesses 1e3–1e7 N/m, damping 1e2–1e6 N·s/m, a vehicle of 500–3000
    kg (of two masses, the first a third of the second).
    """
    rng = np.random.default_rng(seed)
    draw = {"stiffness": lambda: 10 ** rng.uniform(3, 7, n),
            "damping": lambda: 10 ** rng.uniform(2, 6, n)}
    m = rng.uniform(500, 3000, n)
    cls = cc.get_model(name)
    masses = cls.parameters_with_role("mass")
    shares = {masses[0]: 1.0} if len(masses) == 1 else {masses[0]: 1 / 3, masses[1]: 1.0}
    return {spec.name: m * shares[spec.name] if spec.role == "mass" else draw[spec.role]()
            for spec in cls.parameter_specs()}


def assert_agrees(name, params, v0, result, rel=1e-6):
    cls = cc.get_model(name)
    n = next(iter(params.values())).size
    cases = set()
    for i in range(n):
        model = cls(**{k: float(np.broadcast_to(v, (n,))[i]) for k, v in params.items()})
        cases.add(model.pole_case)
        met = model.crash(float(np.broadcast_to(v0, (n,))[i])).metrics
        for key in COMPARED:
            ours, ref = getattr(result, key)[i], getattr(met, key)
            if key == "peak_deceleration" and np.isnan(met.separation_time):
                # a sweep reports the peak of the contact phase only
                assert np.isnan(ours)
                continue
            if np.isnan(ref):
                assert np.isnan(ours), (key, model)
            else:
                assert ours == pytest.approx(ref, rel=rel, abs=1e-12), (key, model)
    return cases


@pytest.mark.parametrize("name", CASES)
def test_sweep_agrees_with_crash_metrics(name):
    params = random_designs(name, 60, seed=11)
    result = cc.sweep(name, v0=15.0, **params)
    assert_agrees(name, params, 15.0, result)


@pytest.mark.parametrize("name", CASES)
def test_sweep_of_the_example_model_agrees_with_its_crash_metrics(name):
    model = example(name)
    result = cc.sweep(name, v0=V0, **model.parameters)
    met = model.crash(V0).metrics
    checked = 0
    for key in SWEPT:
        ours, ref = float(getattr(result, key)), getattr(met, key)
        if key.endswith("peak_deceleration") and np.isnan(met.separation_time):
            continue  # a sweep reports the peak of the contact phase only
        if np.isfinite(ref):
            assert ours == pytest.approx(ref, rel=1e-6), key
            checked += 1
        else:
            assert np.isnan(ours), key
    assert checked >= 2


def test_sweep_result_holds_the_swept_metrics():
    res = cc.sweep("kelvin", v0=15.0, k=4e5, c=2e4, m=1500.0)
    assert tuple(res.as_dict()) == SWEPT
    assert set(SWEPT) < {f.name for f in dataclasses.fields(res)}


def test_sweep_reaches_three_real_root_hybrids():
    # a subset chosen to contain the awkward corner: three distinct real roots
    params = random_designs("hybrid1", 4000, seed=2)
    cases = np.array([cc.Hybrid1(**{k: float(v[i]) for k, v in params.items()}).pole_case
                      for i in range(4000)])
    pick = np.concatenate([np.flatnonzero(cases == "three distinct real roots")[:25],
                           np.flatnonzero(cases == "one real root and a complex pair")[:25]])
    sub = {k: v[pick] for k, v in params.items()}
    seen = assert_agrees("hybrid1", sub, 12.0, cc.sweep("hybrid1", v0=12.0, **sub))
    assert "three distinct real roots" in seen


def test_a_brief_excursion_across_zero_is_not_stepped_over():
    # a lightly damped fast mode on a slow one: the acceleration first rises
    # through zero for only 8 ms, shorter than the scan's step
    params = dict(m1=666.760716081662, m2=523.2991146814946, k1=1778.2794100389228, k2=1e6,
                  c1=1000.0, c2=100.0)
    model = cc.TwoMass(**params)
    res = cc.sweep("two-mass", v0=2.0, **params)
    ref = model.crash(2.0).metrics
    assert float(res.separation_time) == pytest.approx(ref.separation_time, rel=1e-9)
    assert 1.60 < ref.separation_time < 1.62
    assert float(res.rebound_velocity) == pytest.approx(ref.rebound_velocity, rel=1e-6)


@pytest.mark.parametrize("name, params", [
    # one root 1e5 times the others: the cubic's discriminant loses its digits
    ("hybrid2", dict(k1=1e4, k2=5e8, c=0.5, m=1500.0)),
    # a real pole 1e9 times slower than the fastest still decays, it is no permanent set
    ("hybrid1", dict(k1=1e5, k2=1e7, c=5e-4, m=1000.0)),
])
def test_stiff_and_soft_extremes_agree_with_crash_metrics(name, params):
    res = cc.sweep(name, v0=15.0, **params)
    met = cc.get_model(name)(**params).crash(15.0).metrics
    assert np.isfinite(met.max_crush)
    for key in ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity"):
        assert float(getattr(res, key)) == pytest.approx(getattr(met, key), rel=1e-6), key


def test_an_extremely_overdamped_kelvin_model_finds_its_maximum_crush():
    # poles 1e14 apart: the velocity's terms are large at the bracket's start and
    # decay by t_m, so the rounding that stops Newton is measured at the iterate
    k, c, m = 10.3136111080412, 510579087.0332872, 321.34735319899886
    res = cc.sweep("kelvin", v0=3.1843765105242077, k=k, c=c, m=m)
    r1, r2 = np.roots([1.0, c / m, k / m])
    assert float(res.time_of_max_crush) == pytest.approx(np.log(r2 / r1) / (r1 - r2), rel=1e-9)


def test_every_deceleration_maximum_before_separation_is_visited():
    # a lightly damped fast mode puts some 1800 maxima before a late separation
    params = dict(m1=400.0, m2=800.0, k1=5e8, k2=200.0, c1=100.0, c2=50.0)
    model = cc.TwoMass(**params)
    res = cc.sweep("two-mass", v0=20.0, **params)
    t_s = float(res.separation_time)
    t = np.linspace(0.0, t_s, 400_001)
    dense = -model.crash(20.0, t=t).acceleration.min()
    assert float(res.peak_deceleration) == pytest.approx(dense, rel=1e-6)
    assert float(res.peak_deceleration) >= dense


def test_a_design_that_overflows_gets_nan_and_spares_the_others():
    res = cc.sweep("two-mass", v0=15.0, m1=500.0, m2=1000.0, k1=np.array([1e5, 1e200, 1e5]),
                   k2=np.array([1e200, 1e200, 1e5]), c1=1e3, c2=1e3)
    assert np.isnan(res.max_crush[:2]).all()
    ref = cc.TwoMass(m1=500.0, m2=1000.0, k1=1e5, k2=1e5, c1=1e3, c2=1e3).crash(15.0).metrics
    assert float(res.max_crush[2]) == pytest.approx(ref.max_crush, rel=1e-6)


def test_sweep_of_the_paper_hybrid():
    h = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    res = cc.sweep("hybrid1", v0=cc.kmh(35.0), **{k: np.array([v]) for k, v in h.parameters.items()})
    assert res.max_crush[0] == pytest.approx(0.516, abs=1e-3)
    assert res.time_of_max_crush[0] == pytest.approx(0.1044, abs=5e-4)


def test_broadcasting_chunks_and_threads_do_not_change_results():
    k = np.logspace(4, 7, 40)[:, None]
    c = np.logspace(2, 5.5, 30)[None, :]
    one = cc.sweep("kelvin", v0=15.0, k=k, c=c, m=1500.0, chunk=100_000, workers=1)
    many = cc.sweep("kelvin", v0=15.0, k=k, c=c, m=1500.0, chunk=97, workers=2)
    assert one.max_crush.shape == (40, 30)
    for key in SWEPT:
        np.testing.assert_array_equal(getattr(one, key), getattr(many, key))


def test_designs_that_never_stop_or_never_separate_give_nan():
    # an overdamped Maxwell model: the damper yields for good, the crush creeps on
    res = cc.sweep("maxwell", v0=15.0, k=np.array([1e7]), c=np.array([1e2]), m=1000.0)
    met = cc.Maxwell(k=1e7, c=1e2, m=1000.0).crash(15.0).metrics
    assert np.isnan(met.time_of_max_crush)
    for key in SWEPT:
        assert np.isnan(getattr(res, key)[0]), key


def test_repeated_roots_use_the_exact_kernel():
    # a triple root r: t = 3r, u = 3r², v = r³
    r = -30.0
    h = cc.Hybrid1.from_coefficients(3 * r, 3 * r * r, r ** 3, m=1000.0)
    res = cc.sweep("hybrid1", v0=10.0, **{k: np.array([v]) for k, v in h.parameters.items()})
    assert res.fallback == 1
    met = h.crash(10.0).metrics
    assert res.max_crush[0] == pytest.approx(met.max_crush, rel=1e-9)


def test_bad_sweep_requests():
    with pytest.raises(ValueError, match="k must be finite and positive"):
        cc.sweep("kelvin", v0=15.0, k=np.array([1e5, -1.0]), c=1e3, m=1e3)
    with pytest.raises(TypeError, match="missing c"):
        cc.sweep("kelvin", v0=15.0, k=1e5, m=1e3)
    with pytest.raises(ValueError, match="v0 must be finite and positive"):
        cc.sweep("kelvin", v0=np.nan, k=1e5, c=1e3, m=1e3)
    with pytest.raises(ValueError, match="shape mismatch|broadcast"):
        cc.sweep("kelvin", v0=15.0, k=np.ones(3), c=np.ones(4), m=1e3)
