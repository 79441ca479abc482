"""Collisions with nonlinear laws (crashctl.collision_integrated), checked two independent ways:
against the exact linear collision of the equivalent Kelvin structures, and against each
law's own exact barrier crash; then momentum, energy balance and mirror symmetry."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import crashctl as cc
from crashctl.collision import IntegratedCollisionResponse
from crashctl.collision_integrated import integrates

#: a Kelvin structure and the one-stage staged law that is the same structure
KELVINS = ((6e5, 2e4, 1500.0), (9e5, 3e4, 2200.0))


def _kelvin(k, c, m):
    return cc.Kelvin(k=k, c=c, m=m)


def _staged(k, c, m):
    # one stage (k1 = k2): the Kelvin model, integrated instead of solved
    return cc.TwoStage(k1=k, k2=k, d1=1.0, c=c, m=m)


def _same(linear, integrated, rel=1e-8):
    for name in ("max_mutual_crush", "time_of_common_velocity", "restitution", "energy_absorbed"):
        assert getattr(integrated, name) == pytest.approx(getattr(linear, name), rel=rel), name
    assert integrated.metrics.separation_time == pytest.approx(linear.metrics.separation_time,
                                                               rel=rel)
    for side in "ab":
        lin, non = getattr(linear, side), getattr(integrated, side)
        for name in ("max_crush", "time_of_max_crush", "delta_v", "peak_deceleration",
                     "absorbed_energy", "energy_dissipated"):
            assert getattr(non, name) == pytest.approx(getattr(lin, name), rel=rel), (side, name)


def test_a_one_stage_pair_is_the_exact_kelvin_collision():
    (k1, c1, m1), (k2, c2, m2) = KELVINS
    linear = cc.collide(_kelvin(k1, c1, m1), _kelvin(k2, c2, m2), 14.0, 10.0)
    integrated = cc.collide(_staged(k1, c1, m1), _staged(k2, c2, m2), 14.0, 10.0)
    assert isinstance(integrated, IntegratedCollisionResponse) and integrated.system is None
    _same(linear, integrated)
    t = linear.time
    np.testing.assert_allclose(integrated.a.crush, np.interp(t, linear.time, linear.a.crush),
                               atol=1e-8 * linear.a.max_crush)


def test_a_two_phase_one_stage_pair_is_the_exact_two_phase_kelvin_collision():
    (k1, c1, m1), (k2, c2, m2) = KELVINS
    linear = cc.collide(cc.TwoPhase(_kelvin(k1, c1, m1), k_u=5e6),
                        cc.TwoPhase(_kelvin(k2, c2, m2), k_u=8e6), 14.0, 10.0)
    integrated = cc.collide(cc.TwoPhase(_staged(k1, c1, m1), k_u=5e6),
                            cc.TwoPhase(_staged(k2, c2, m2), k_u=8e6), 14.0, 10.0)
    _same(linear, integrated)
    for side in "ab":
        for key in ("C", "F_m", "k_u", "x_p", "plastic_work"):
            assert integrated.switches[side][key] == pytest.approx(linear.switches[side][key],
                                                                   rel=1e-8), (side, key)


@pytest.mark.parametrize("law", [
    cc.TwoStage(k1=5e5, k2=2e6, d1=0.4, c=1.5e4, m=1500.0),
    cc.ThreeStage(k1=1.1e6, k2=1e3, k3=1.6e6, d1=0.23, d2=0.5, c=1e-3, m=1719.0),
    cc.PowerLaw(k=1.2e6, n=2.4, c=9e3, m=1719.0),
    cc.RateDamper(k=7e5, c=3e4, alpha=0.6, m=1500.0),
    cc.TwoPhase(cc.ThreeStage(k1=1.1e6, k2=1e3, k3=1.6e6, d1=0.23, d2=0.5, c=10.0, m=1719.0),
                k_u=1.5e7),
], ids=["two-stage", "three-stage, c near 0", "power-law", "rate-damper",
        "three-stage+unloading"])
def test_against_the_rigid_barrier_it_is_the_laws_own_crash(law):
    v0 = 15.86
    r = cc.collide(law, cc.RIGID_BARRIER, v0)
    c = law.crash(v0)
    assert r.b is None and integrates(law)
    for name in ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                 "peak_deceleration", "time_of_peak_deceleration"):
        assert getattr(r.metrics, name) == pytest.approx(getattr(c.metrics, name), rel=1e-6), name
    exact = law.crash(v0, t=r.time)
    np.testing.assert_allclose(r.a.crush, exact.crush, atol=1e-7 * c.max_crush)
    np.testing.assert_allclose(r.a.velocity, exact.velocity, atol=1e-7 * v0)


def _balance(r, masses, speeds):
    e0 = sum(0.5 * m * v * v for m, v in zip(masses, speeds))
    total = sum(v.kinetic_energy + v.structure_energy for v in (r.a, r.b))
    momentum = masses[0] * r.a.velocity - masses[1] * r.b.velocity
    # against the momenta's scale: the pair's total can be zero (equal and opposite)
    scale = masses[0] * speeds[0] + masses[1] * speeds[1]
    return np.abs(total - e0).max() / e0, np.abs(momentum - momentum[0]).max() / scale


def test_momentum_energy_and_mirror_of_two_different_laws():
    a = cc.PowerLaw(k=1.2e6, n=2.4, c=9e3, m=1719.0)
    b = cc.TwoPhase(cc.RateDamper(k=7e5, c=3e4, alpha=0.6, m=1500.0), k_u=6e6)
    r = cc.collide(a, b, 12.0, 8.0)
    energy, momentum = _balance(r, (1719.0, 1500.0), (12.0, 8.0))
    assert energy < 1e-8 and momentum < 1e-12
    assert r.a.absorbed_energy + r.b.absorbed_energy == pytest.approx(r.energy_absorbed, rel=1e-7)
    assert 0 < r.restitution < 1 and "b" in r.switches and "unloading_b" in r.events
    mirrored = cc.collide(b, a, 8.0, 12.0)
    assert mirrored.b.max_crush == pytest.approx(r.a.max_crush, rel=1e-9)
    assert mirrored.a.delta_v == pytest.approx(r.b.delta_v, rel=1e-9)
    assert mirrored.restitution == pytest.approx(r.restitution, rel=1e-9)
    # equal and opposite: each vehicle's deceleration is the contact force over its mass
    np.testing.assert_allclose(1719.0 * r.a.acceleration, 1500.0 * r.b.acceleration,
                               atol=1e-9 * 1719.0 * np.abs(r.a.acceleration).max())


@settings(max_examples=8, deadline=None)
@example(k1=2e5, ratio=1.0, d1=0.5, c=100.0, m_b=3000.0, v=5.0)   # zero total momentum
@given(k1=st.floats(2e5, 3e6), ratio=st.floats(0.05, 5.0), d1=st.floats(0.1, 0.6),
       c=st.floats(1e2, 5e4), m_b=st.floats(800.0, 3000.0), v=st.floats(5.0, 25.0))
def test_property_staged_pairs_conserve_momentum_and_energy(k1, ratio, d1, c, m_b, v):
    a = cc.TwoStage(k1=k1, k2=ratio * k1, d1=d1, c=c, m=1500.0)
    b = cc.PowerLaw(k=k1, n=1.5, c=c, m=m_b)
    r = cc.collide(a, b, v, 0.5 * v)
    energy, momentum = _balance(r, (1500.0, m_b), (v, 0.5 * v))
    assert energy < 1e-7 and momentum < 1e-10
    assert 0 <= r.restitution <= 1
    assert r.a.max_crush > 0 and r.b.max_crush > 0


def test_a_car_into_a_heavier_copy_of_itself_splits_the_crush_equally():
    # the same structure on both sides carries the same force at the same crush
    law = cc.ThreeStage(k1=1.1e6, k2=1e3, k3=1.6e6, d1=0.23, d2=0.5, c=1e3, m=1719.0)
    r = cc.collide(law, law.replace(m=2 * 1719.0), cc.kmh(40), cc.kmh(40))
    assert r.a.max_crush == pytest.approx(r.b.max_crush, rel=1e-7)
    assert r.a.peak_deceleration == pytest.approx(2 * r.b.peak_deceleration, rel=1e-9)


def test_bad_partners_are_refused_with_a_reason():
    law = cc.TwoStage(k1=5e5, k2=2e6, d1=0.4, c=1.5e4, m=1500.0)
    with pytest.raises(cc.ModelError, match="Kelvin car k, c, m is cc.TwoStage"):
        cc.collide(law, cc.Kelvin(k=8e5, c=2e4, m=1500.0), 10.0)
    with pytest.raises(cc.ModelError, match="unloads plastically"):
        cc.collide(cc.TwoPhase.purely_plastic(law), cc.RIGID_BARRIER, 10.0)
    with pytest.raises(cc.ModelError, match="a model family to fit"):
        cc.collide(cc.TwoPhase(cc.TwoStage), law, 10.0)
    with pytest.raises(cc.ModelError, match="closing speed"):
        cc.collide(law, law, 0.0, 0.0)
    with pytest.raises(cc.ModelError, match="must be >= 0"):
        cc.collide(law, law, 10.0, t=[-0.01, 0.1])
