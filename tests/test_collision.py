"""Collisions between two vehicles: closed forms, independent ODEs, identities, errors."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.collision import (RIGID_BARRIER, CollisionSystem, collide, collision_metrics)

from model_cases import CASES, example

KELVIN_A = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
KELVIN_B = cc.Kelvin(k=4e5, c=3e4, m=1100.0)
TWO_MASS = cc.TwoMass(m1=450.0, m2=900.0, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)


def pairs():
    """Pairs of every kind: linear, two-phase (continuous or not), plastic, two-mass."""
    tp_a = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
    tp_b = cc.TwoPhase(cc.Kelvin(k=8e5, c=1.5e4, m=1200.0), x_p=0.1)
    return [
        (cc.SpringMass(k=1e6, m=1000.0), cc.SpringMass(k=5e5, m=2000.0), 10.0, 0.0),
        (KELVIN_A, KELVIN_B, 12.0, 6.0),
        (KELVIN_A, example("hybrid1"), 14.0, 0.0),
        (example("hybrid2"), example("burgers"), 9.0, 4.0),
        (example("maxwell"), KELVIN_B, 12.0, 3.0),
        (TWO_MASS, KELVIN_A, 15.0, 5.0),
        (tp_a, tp_b, 12.0, 5.0),
        # both unloading parameters given: the force jumps at the switch
        (tp_a, cc.TwoPhase(cc.Kelvin(k=8e5, c=1.5e4, m=1200.0), k_u=3e6, x_p=0.16), 12.0, 5.0),
        (cc.TwoPhase(example("hybrid2"), k_u=3e6), KELVIN_B, 15.0, 2.0),
        (cc.TwoPhase.purely_plastic(KELVIN_A), tp_b, 10.0, 0.0),
        (cc.TwoPhase(TWO_MASS, k_u=5e6), tp_a, 13.0, 3.0),
    ]


IDS = [f"{type(a).__name__}-{type(b).__name__}-{i}" for i, (a, b, _, _) in enumerate(pairs())]


# ---------------------------------------------------------------------------
# closed forms and independent solutions

def test_two_spring_mass_cars_are_springs_in_series_on_the_reduced_mass():
    ka, kb, ma, mb, v = 1e6, 5e5, 1000.0, 2000.0, 10.0
    r = collide(cc.SpringMass(k=ka, m=ma), cc.SpringMass(k=kb, m=mb), v)
    k, mu = ka * kb / (ka + kb), ma * mb / (ma + mb)
    w = np.sqrt(k / mu)
    assert r.max_mutual_crush == pytest.approx(v * np.sqrt(mu / k), rel=1e-13)
    assert r.time_of_common_velocity == pytest.approx(np.pi / 2 / w, rel=1e-13)
    assert r.separation_time == pytest.approx(np.pi / w, rel=1e-13)
    assert r.restitution == 1.0
    contact = r.time <= r.separation_time
    assert np.allclose(r.crush[contact], v / w * np.sin(w * r.time[contact]), rtol=0, atol=1e-14)
    # the force is shared, so each deflects in inverse proportion to its stiffness
    assert r.a.max_crush / r.b.max_crush == pytest.approx(kb / ka, rel=1e-12)
    assert r.a.absorbed_energy / r.b.absorbed_energy == pytest.approx(kb / ka, rel=1e-12)
    assert CollisionSystem(cc.SpringMass(k=ka, m=ma), cc.SpringMass(k=kb, m=mb)).poles() == \
        pytest.approx([-1j * w, 1j * w], rel=1e-12)


def _law(model):
    if isinstance(model, cc.TwoPhase):
        return model.loading, (model.k_u, model.x_p)
    return model, None


def ode_collision(a, b, v_a, v_b):
    """Two Kelvin structures (or two-phase Kelvins) in series, integrated with events.

    States: both deflections and both velocities (ground frame, toward each
    other). The massless interface moves at s': with a damper on a side the
    force balance k_a d_a + c_a (V_a - s') = k_b d_b + c_b (V_b + s') gives it,
    with two unloading springs the balance of the force rates.
    """
    (la, ua), (lb, ub) = _law(a), _law(b)
    laws = {"a": ua, "b": ub}
    phase = {"a": "load", "b": "load"}
    unl = {}
    out = {"segments": [], "switch": {}, "max": {}}

    def side(s, d):
        law = la if s == "a" else lb
        if phase[s] == "load":
            return law.k * d, law.c
        k_u, x_p = unl[s]
        return k_u * (d - x_p), 0.0

    def interface(y):
        da, db, Va, Vb = y
        pa, qa = side("a", da)
        pb, qb = side("b", db)
        if qa + qb > 0:
            sd = (pa + qa * Va - pb - qb * Vb) / (qa + qb)
        else:
            sd = (unl["a"][0] * Va - unl["b"][0] * Vb) / (unl["a"][0] + unl["b"][0])
        return sd, pa + qa * (Va - sd)

    def rhs(t, y):
        sd, F = interface(y)
        return [y[2] - sd, y[3] + sd, -F / la.m, -F / lb.m]

    t, y = 0.0, np.array([0.0, 0.0, v_a, v_b])
    t_c = np.nan
    for _ in range(8):
        events, names = [], []

        def rate(s):
            def ev(t, y):
                sd = interface(y)[0]
                return y[2] - sd if s == "a" else y[3] + sd
            return ev
        for s in "ab":
            if phase[s] == "load" and s not in out["max"]:
                events.append(rate(s))
                names.append(s)
        if np.isnan(t_c):
            events.append(lambda t, y: y[2] + y[3])
            names.append("c")
        else:
            events.append(lambda t, y: interface(y)[1])
            names.append("F")
        for ev in events:
            ev.terminal, ev.direction = True, -1
        sol = solve_ivp(rhs, (t, t + 2.0), y, events=events, rtol=1e-12, atol=1e-14,
                        method="DOP853", dense_output=True)
        hit = [(sol.t_events[i][0], names[i], sol.y_events[i][0]) for i in range(len(names))
               if sol.t_events[i].size]
        t1, _, y = min(hit, key=lambda h: h[0])
        out["segments"].append((t, t1, sol.sol))
        t = t1
        force = interface(y)[1]
        # events at one instant (a symmetric pair reaches everything at once) are one
        for _, name, _ in (h for h in hit if h[0] <= t1 * (1 + 1e-9)):
            if name == "c":
                t_c = t
                out["t_c"], out["delta"] = t, y[0] + y[1]
            elif name == "F":
                out["t_sep"], out["y_sep"] = t, y
                return out
            else:
                d = y[0] if name == "a" else y[1]
                out["max"][name] = (t, d)
                if laws[name] is not None:
                    k_u, x_p = laws[name]
                    if k_u is None:
                        k_u = force / (d - x_p)
                    elif x_p is None:
                        x_p = d - force / k_u
                    unl[name] = (k_u, x_p)
                    phase[name] = "unload"
                    out["switch"][name] = (t, k_u, x_p)
    raise AssertionError("no separation")


ODE_CASES = [
    (KELVIN_A, KELVIN_B, 12.0, 6.0),
    (cc.Kelvin(k=2e6, c=5e3, m=900.0), cc.Kelvin(k=3e5, c=6e4, m=2500.0), 8.0, 8.0),
    (cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6),
     cc.TwoPhase(cc.Kelvin(k=8e5, c=1.5e4, m=1200.0), x_p=0.1), 12.0, 5.0),
    (cc.TwoPhase(cc.Kelvin(k=6e5, c=1e4, m=1300.0), x_p=0.05), KELVIN_B, 15.0, 0.0),
    (cc.TwoPhase(cc.Kelvin(k=6e5, c=1e4, m=1300.0), k_u=4e6),
     cc.TwoPhase(cc.Kelvin(k=6e5, c=1e4, m=1300.0), k_u=4e6), 10.0, 10.0),
]


@pytest.mark.parametrize("a, b, v_a, v_b", ODE_CASES)
def test_kelvin_and_two_phase_pairs_match_an_ode_integration_with_events(a, b, v_a, v_b):
    ref = ode_collision(a, b, v_a, v_b)
    r = collide(a, b, v_a, v_b)
    assert r.time_of_common_velocity == pytest.approx(ref["t_c"], rel=1e-8)
    assert r.max_mutual_crush == pytest.approx(ref["delta"], rel=1e-8)
    assert r.separation_time == pytest.approx(ref["t_sep"], rel=1e-8)
    y = ref["y_sep"]
    e = -(y[2] + y[3]) / (v_a + v_b)
    assert r.restitution == pytest.approx(e, abs=1e-8)
    assert r.a.velocity_after == pytest.approx(y[2], abs=1e-6 * (v_a + v_b))
    assert r.b.velocity_after == pytest.approx(y[3], abs=1e-6 * (v_a + v_b))
    for s, (t_max, d_max) in ref["max"].items():
        vehicle = getattr(r, s)
        assert vehicle.time_of_max_crush == pytest.approx(t_max, rel=1e-8)
        assert vehicle.max_crush == pytest.approx(d_max, rel=1e-8)
    for s, (t_s, k_u, x_p) in ref["switch"].items():
        assert r.switches[s]["time"] == pytest.approx(t_s, rel=1e-8)
        assert r.switches[s]["k_u"] == pytest.approx(k_u, rel=1e-7)
        assert r.switches[s]["x_p"] == pytest.approx(x_p, rel=1e-7, abs=1e-9)
    # the histories agree to 1e-6 of their scale over the whole contact
    for t0, t1, sol in ref["segments"]:
        inside = (r.time >= t0) & (r.time <= t1)
        if not inside.any():
            continue  # events at one instant leave an empty segment
        Y = sol(r.time[inside])
        assert np.abs(r.a.crush[inside] - Y[0]).max() <= 1e-6 * r.max_mutual_crush
        assert np.abs(r.b.crush[inside] - Y[1]).max() <= 1e-6 * r.max_mutual_crush
        assert np.abs(r.a.velocity[inside] - Y[2]).max() <= 1e-6 * (v_a + v_b)
        assert np.abs(r.b.velocity[inside] - Y[3]).max() <= 1e-6 * (v_a + v_b)


def test_linear_pairs_are_python_control_systems():
    """ss() (an interconnection) and tf() give the contact phase, as python-control computes it."""
    for a, b in ((KELVIN_A, KELVIN_B), (cc.SpringMass(k=1e6, m=1000.0), example("hybrid1")),
                 (TWO_MASS, example("burgers")), (KELVIN_A, RIGID_BARRIER)):
        v_a, v_b = 12.0, (0.0 if b is RIGID_BARRIER else 4.0)
        r = collide(a, b, v_a, v_b)
        S = r.system.ss()
        assert isinstance(S, ct.StateSpace) and np.allclose(S.A, r.system.A, rtol=1e-12, atol=1e-9)
        contact = r.time <= r.separation_time
        t = r.time[contact]
        x0 = np.concatenate([v_a * a._system[2]] +
                            ([] if b is RIGID_BARRIER else [v_b * b._system[2]]))
        y = ct.initial_response(S, t, x0)
        scale = np.abs(r.crush).max()
        for name, ours in (("mutual_crush", r.crush), ("closing_velocity", r.velocity),
                           ("contact_force", r.contact_force), ("a_acceleration",
                                                                r.a.acceleration)):
            theirs = y.outputs[S.output_labels.index(name)]
            assert np.abs(theirs - ours[contact]).max() <= 1e-7 * np.abs(ours).max(), name
        # a collision is the impulse mu v of the force pair pressing the vehicles together
        G = r.system.tf()
        imp = ct.impulse_response(r.reduced_mass * r.closing_speed * G, t)
        assert np.abs(imp.outputs - r.crush[contact]).max() <= 1e-8 * scale


# ---------------------------------------------------------------------------
# identities of every pair

@pytest.mark.parametrize("a, b, v_a, v_b", pairs(), ids=IDS)
def test_momentum_is_conserved_and_the_energy_balance_closes(a, b, v_a, v_b):
    r = collide(a, b, v_a, v_b)
    P0 = r.a.mass * v_a - r.b.mass * v_b
    assert np.abs(r.momentum - P0).max() <= 1e-12 * (r.a.mass * v_a + r.b.mass * v_b)
    E0 = r.initial_energy
    energy = r.total_kinetic_energy + r.a.structure_energy + r.b.structure_energy
    assert np.abs(energy - E0).max() <= 1e-10 * E0
    assert np.allclose(r.stored_energy + r.dissipated_energy,
                       r.a.structure_energy + r.b.structure_energy, rtol=0, atol=1e-10 * E0)
    # momentum fixes the velocities after contact
    after = r.a.mass * r.a.velocity_after - r.b.mass * r.b.velocity_after
    assert after == pytest.approx(P0, rel=1e-12, abs=1e-9)


@pytest.mark.parametrize("a, b, v_a, v_b", pairs(), ids=IDS)
def test_the_papers_energies(a, b, v_a, v_b):
    """ΔE = ½ μ v², ΔE' = (1 − e²) ΔE (14)–(16); the vehicles' shares add up to ΔE."""
    r = collide(a, b, v_a, v_b)
    mu = r.a.mass * r.b.mass / (r.a.mass + r.b.mass)
    assert r.reduced_mass == pytest.approx(mu)
    assert r.energy_absorbed == pytest.approx(0.5 * mu * (v_a + v_b) ** 2, rel=1e-14)
    assert r.energy_dissipated == pytest.approx((1 - r.restitution ** 2) * r.energy_absorbed,
                                                rel=1e-12)
    single = all(v.unloads == "structure" and v.mass_velocities == {"m": 1}
                 for v in (_law(a)[0], _law(b)[0]))
    if single:
        # at common velocity all relative kinetic energy is in the structures
        assert r.a.absorbed_energy + r.b.absorbed_energy == pytest.approx(r.energy_absorbed,
                                                                          rel=1e-9)
        assert r.a.energy_dissipated + r.b.energy_dissipated == pytest.approx(
            r.energy_dissipated, rel=1e-9, abs=1e-6)
        # the contact force is shared: each deceleration is F / m
        assert r.a.peak_deceleration * r.a.mass == pytest.approx(r.b.peak_deceleration * r.b.mass,
                                                                rel=1e-9)
        assert r.a.delta_v * r.a.mass == pytest.approx(r.b.delta_v * r.b.mass, rel=1e-9)
    for vehicle in (r.a, r.b):
        assert vehicle.equivalent_barrier_speed == pytest.approx(
            np.sqrt(2 * vehicle.absorbed_energy / vehicle.mass), rel=1e-15)
        assert vehicle.ebs == vehicle.equivalent_barrier_speed
    assert r.delta_v == pytest.approx((1 + r.restitution) * (v_a + v_b), rel=1e-12)
    assert 0 <= r.restitution <= 1


@pytest.mark.parametrize("a, b, v_a, v_b", pairs(), ids=IDS)
def test_swapping_the_vehicles_mirrors_the_collision(a, b, v_a, v_b):
    r = collide(a, b, v_a, v_b)
    m = collide(b, a, v_b, v_a, t=r.time)
    for key in ("max_mutual_crush", "time_of_common_velocity", "separation_time",
                "restitution", "energy_dissipated", "peak_deceleration"):
        tol = 1e-9 * (r.energy_absorbed if key.startswith("energy") else 1e-3)
        assert getattr(m, key) == pytest.approx(getattr(r, key), rel=1e-9, abs=tol), key
    scale = np.abs(r.crush).max()
    assert np.abs(m.crush - r.crush).max() <= 1e-9 * scale
    for mine, theirs in ((r.a, m.b), (r.b, m.a)):
        assert np.abs(mine.crush - theirs.crush).max() <= 1e-9 * scale
        assert np.abs(mine.velocity - theirs.velocity).max() <= 1e-9 * (v_a + v_b)
        for key in ("max_crush", "delta_v", "peak_deceleration", "absorbed_energy"):
            assert getattr(mine, key) == pytest.approx(getattr(theirs, key), rel=1e-8), key
    assert np.allclose(m.contact_force, r.contact_force, rtol=0,
                       atol=1e-9 * np.abs(r.contact_force).max())


@pytest.mark.parametrize("model", [example(n) for n in CASES] +
                         [cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6),
                          cc.TwoPhase(example("hybrid2"), k_u=3e6),
                          cc.TwoPhase.purely_plastic(KELVIN_A),
                          cc.TwoPhase(TWO_MASS, k_u=5e6)], ids=repr)
def test_a_rigid_barrier_reproduces_the_crash(model):
    v0 = 15.0
    r = collide(model, RIGID_BARRIER, v0)
    c = model.crash(v0, t=r.time)
    assert r.b is None and r.reduced_mass == model.total_mass
    linear_two_mass = isinstance(model, cc.TwoMass)
    keys = ["max_crush", "time_of_max_crush", "energy_absorbed"]
    if not linear_two_mass:
        # a linear two-mass crash separates when m2's pulse ends; contact, when the force does
        keys += ["separation_time", "rebound_velocity", "restitution", "delta_v",
                 "energy_dissipated"]
        assert r.metrics.peak_deceleration == pytest.approx(c.metrics.peak_deceleration,
                                                            rel=1e-7)
    for key in keys:
        assert getattr(r.metrics, key) == pytest.approx(getattr(c.metrics, key), rel=1e-9,
                                                        abs=1e-12), key
    # a linear model's response continues past separation; a colliding car flies off
    end = min(r.separation_time, c.separation_time)
    upto = r.time <= end if not isinstance(model, cc.TwoPhase) else r.time >= 0
    peak = np.abs(c.acceleration).max()
    for ours, theirs, scale in ((r.a.crush, c.crush, r.max_crush),
                                (r.a.velocity, c.velocity, v0),
                                (r.a.acceleration, c.acceleration, peak)):
        assert np.abs(ours[upto] - theirs[upto]).max() <= 1e-9 * scale
    assert r.a.max_crush == pytest.approx(c.max_crush, rel=1e-9)
    if _law(model)[0].measured is None:
        # a single mass has all its energy in the structure when it stops
        assert r.a.absorbed_energy == pytest.approx(0.5 * model.total_mass * v0 ** 2, rel=1e-9)
        assert r.a.equivalent_barrier_speed == pytest.approx(v0, rel=1e-9)


@pytest.mark.parametrize("model", [KELVIN_A, example("hybrid1"),
                                   cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)],
                         ids=repr)
def test_an_infinitely_stiff_and_heavy_partner_approaches_the_barrier(model):
    v0 = 15.0
    c = model.crash(v0)
    errors = []
    for scale in (1e2, 1e4):
        wall = cc.SpringMass(k=scale * 1e7, m=scale * 1e5)
        r = collide(model, wall, v0)
        errors.append(max(abs(r.a.max_crush / c.max_crush - 1),
                          abs(r.separation_time / c.separation_time - 1),
                          abs(r.restitution - c.restitution)))
    assert errors[1] < 1e-3 and errors[1] < errors[0]


# ---------------------------------------------------------------------------
# what the issue asks of the trends

def test_the_stiffer_car_absorbs_less_and_the_lighter_one_decelerates_more():
    base = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
    stiff = base.replace(k=1.6e6)
    r = collide(base, stiff, 14.0)
    assert r.b.absorbed_energy < r.a.absorbed_energy and r.b.max_crush < r.a.max_crush
    light = base.replace(m=1000.0)
    r = collide(base, light, 14.0)
    assert r.b.peak_deceleration > r.a.peak_deceleration and r.b.delta_v > r.a.delta_v


def test_response_reports_its_events_and_plots():
    a = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
    r = collide(a, KELVIN_B, 12.0, 5.0)
    assert isinstance(r, cc.Kinematics) and r.system is None
    assert set(r.events) >= {"common_velocity", "separation", "max_crush_a", "unloading_a"}
    assert r.events["unloading_a"] == r.switches["a"]["time"] == r.a.time_of_max_crush
    assert r.time[-1] == pytest.approx(1.25 * r.separation_time)
    assert np.array_equal(r.mutual_crush, r.crush)
    assert np.array_equal(r.closing_velocity, r.velocity)
    assert r.contact_force[r.time > r.separation_time].max() == 0.0
    assert r.max_crush == r.max_mutual_crush and r.time_of_max_crush == r.time_of_common_velocity
    assert "VehicleResponse(a" in repr(r.a) and "CollisionResponse" in repr(r)
    r.plot()
    assert {"a_crush", "b_velocity", "contact_force"} <= set(r.output_labels)


# ---------------------------------------------------------------------------
# many at once

def test_collision_metrics_agree_with_collide():
    rng = np.random.default_rng(7)
    n = 6
    for a, b in ((KELVIN_A, KELVIN_B), (cc.SpringMass(k=8e5, m=1500.0), example("hybrid1")),
                 (KELVIN_A, example("hybrid2")), (example("maxwell"), example("burgers"))):
        params = {k: v * rng.uniform(0.5, 2.0, n) for k, v in b.parameters.items()}
        m = collision_metrics(a, b, 12.0, 3.0, b_params=params)
        assert m.max_mutual_crush.shape == (n,)
        for i in range(n):
            r = collide(a, b.replace(**{k: float(v[i]) for k, v in params.items()}), 12.0, 3.0)
            for key in ("time_of_common_velocity", "max_mutual_crush", "separation_time",
                        "restitution", "energy_absorbed", "energy_dissipated",
                        "peak_deceleration"):
                assert getattr(m, key)[i] == pytest.approx(getattr(r, key), rel=1e-9), key
            for side in "ab":
                for key in ("max_crush", "time_of_max_crush", "peak_deceleration", "delta_v",
                            "absorbed_energy", "equivalent_barrier_speed"):
                    assert getattr(getattr(m, side), key)[i] == pytest.approx(
                        getattr(getattr(r, side), key), rel=1e-8), (side, key)


def test_collision_metrics_broadcast_and_refuse_what_they_cannot_sweep():
    m = collision_metrics(cc.Kelvin, KELVIN_B, [[10.0], [20.0]],
                          a_params=dict(k=[4e5, 8e5, 1.6e6], c=2e4, m=1500.0))
    assert m.restitution.shape == (2, 3) and m.a.absorbed_energy.shape == (2, 3)
    # the stiffer a, the less of the energy it takes
    assert (np.diff(m.a.absorbed_energy, axis=1) < 0).all()
    with pytest.raises(cc.ModelError, match="single-mass"):
        collision_metrics(TWO_MASS, KELVIN_A, 10.0)
    with pytest.raises(cc.ModelError, match="closing speed"):
        collision_metrics(KELVIN_A, KELVIN_B, 0.0)


# ---------------------------------------------------------------------------
# bad input

@pytest.mark.parametrize("v_a, v_b, match", [(-1.0, 0.0, "v_a"), (10.0, -2.0, "v_b"),
                                             (0.0, 0.0, "closing speed"),
                                             (np.nan, 0.0, "v_a"), (np.inf, 0.0, "v_a"),
                                             ("10", 0.0, "v_a"), (True, 0.0, "v_a")])
def test_bad_speeds_are_refused(v_a, v_b, match):
    with pytest.raises(cc.ModelError, match=match):
        collide(KELVIN_A, KELVIN_B, v_a, v_b)


@pytest.mark.parametrize("bad, match", [(cc.TwoPhase(cc.Kelvin), "family to fit"),
                                        (cc.Kelvin, "model class Kelvin"),
                                        ("kelvin", "must be a crashctl model"),
                                        (None, "must be a crashctl model")])
def test_what_is_not_a_model_with_parameters_is_refused(bad, match):
    with pytest.raises(cc.ModelError, match=match):
        collide(bad, KELVIN_B, 10.0)
    with pytest.raises(cc.ModelError, match=match):
        collide(KELVIN_A, bad, 10.0)


def test_barriers_stand_still_and_a_two_phase_law_must_fit_the_collision():
    with pytest.raises(cc.ModelError, match="immovable"):
        collide(KELVIN_A, RIGID_BARRIER, 10.0, 3.0)
    with pytest.raises(cc.ModelError, match="RIGID_BARRIER"):
        collide(RIGID_BARRIER, KELVIN_A, 0.0, 10.0)
    # a permanent set beyond the crush this collision reaches
    with pytest.raises(cc.ModelError, match="vehicle a"):
        collide(cc.TwoPhase(KELVIN_A, x_p=0.6), KELVIN_B, 5.0)
    with pytest.raises(cc.ModelError, match="unloads"):
        CollisionSystem(cc.TwoPhase(KELVIN_A, k_u=3e6), KELVIN_B)
    with pytest.raises(cc.CrashDataError):
        collide(KELVIN_A, KELVIN_B, 10.0, t=[0.0, 0.1, 0.05])


def test_the_compatibility_example_runs_and_saves_its_figures(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "compatibility.py"
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("CRASHCTL_EXAMPLES_OUT", None)
    out = tmp_path / "figures"
    proc = subprocess.run([sys.executable, str(script), "--out", str(out)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["compatibility_collision.png",
                                                     "compatibility_ratios.png"]
    # the scaled partner has the Camry's barrier crash, and takes 1/1.5 of its energy
    lines = proc.stdout.splitlines()
    barrier = [line.split(":", 1)[1] for line in lines if "into a rigid barrier" in line]
    assert len(barrier) == 2 and barrier[0] == barrier[1]
    assert "the lighter Camry takes 1.50 x the partner's energy and 1.50 x its deceleration" \
        in proc.stdout
    assert f"figures: {out}" in proc.stdout


def test_every_public_function_documents_its_parameters():
    import inspect

    import crashctl.collision as collision
    import crashctl.models.serialize as serialize
    from test_docstrings import _missing

    for module in (collision, serialize):
        for name in module.__all__:
            obj = getattr(module, name)
            funcs = [(name, obj)] if inspect.isfunction(obj) else [
                (f"{name}.{attr}", m) for attr, m in vars(obj).items()
                if not attr.startswith("_") and inspect.isfunction(m)] \
                if inspect.isclass(obj) else []
            for label, func in funcs:
                assert not _missing(func), f"{label} does not document {_missing(func)}"
