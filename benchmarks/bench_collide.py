"""Collisions: exact piecewise solutions against scipy's solve_ivp with events.

Two measurements, each against a solve_ivp baseline timed in the same run:

- one collision of two two-phase (Kelvin loading, elastic unloading)
  vehicles with `crashctl.collision.collide` (every event exact, the
  response on its default grid of 2001 samples), against an event-driven
  integration of the same equations (rtol 1e-10) that finds the same events;
- the metrics of 10 000 collisions of linear Kelvin vehicles over a grid of
  partner masses and stiffnesses with `collision_metrics`, against a loop of
  event-driven integrations over a subset of them, scaled per collision.

Run: ``python benchmarks/bench_collide.py`` (``--pairs``, ``--baseline-pairs``, ``--repeat``).
Prints medians, the ratios and how far the two agree.
"""

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

import crashctl as cc
from crashctl.collision import collide, collision_metrics


def median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def kelvin_pair_ode(a, b, v_a, v_b, rtol=1e-10):
    """Two (two-phase) Kelvin structures in series: the interface velocity from the force
    balance, each unloading from its own maximum deflection, contact until the force is zero.

    Returns the time of common velocity, the maximum mutual crush, the end of contact, the
    restitution and each vehicle's peak deceleration.
    """
    sides = []
    for model in (a, b):
        law = model.loading if isinstance(model, cc.TwoPhase) else model
        unload = (model.k_u, model.x_p) if isinstance(model, cc.TwoPhase) else None
        sides.append(dict(k=law.k, c=law.c, m=law.m, unload=unload, law=None))

    def structure(i, d):
        s = sides[i]
        if s["law"] is None:
            return s["k"] * d, s["c"]
        k_u, x_p = s["law"]
        return k_u * (d - x_p), 0.0

    def interface(y):
        (pa, qa), (pb, qb) = structure(0, y[0]), structure(1, y[1])
        if qa + qb > 0:
            sd = (pa + qa * y[2] - pb - qb * y[3]) / (qa + qb)
        else:
            ka, kb = sides[0]["law"][0], sides[1]["law"][0]
            sd = (ka * y[2] - kb * y[3]) / (ka + kb)
        return sd, pa + qa * (y[2] - sd)

    def rhs(t, y):
        sd, F = interface(y)
        return [y[2] - sd, y[3] + sd, -F / sides[0]["m"], -F / sides[1]["m"]]

    t, y = 0.0, np.array([0.0, 0.0, v_a, v_b])
    t_c = delta = np.nan
    peak = [0.0, 0.0]
    while True:
        events, names = [], []
        for i in (0, 1):
            if sides[i]["unload"] is not None and sides[i]["law"] is None:
                events.append(lambda t, y, i=i: y[2 + i] - (-1) ** i * interface(y)[0])
                names.append(i)
        events.append((lambda t, y: y[2] + y[3]) if np.isnan(t_c) else
                      (lambda t, y: interface(y)[1]))
        names.append("c" if np.isnan(t_c) else "F")
        for ev in events:
            ev.terminal, ev.direction = True, -1
        sol = solve_ivp(rhs, (t, t + 1.0), y, events=events, rtol=rtol, atol=1e-12 * rtol,
                        method="DOP853", dense_output=True)
        hits = [(sol.t_events[j][0], names[j], sol.y_events[j][0]) for j in range(len(names))
                if sol.t_events[j].size]
        t1, name, y = min(hits, key=lambda h: h[0])
        # the peak force on a fine grid of the dense output, as a sampled response has it
        force = np.array([interface(col)[1] for col in sol.sol(np.linspace(t, t1, 1001)).T])
        peak = [max(peak[i], force.max() / sides[i]["m"]) for i in (0, 1)]
        t = t1
        if name == "c":
            t_c, delta = t, y[0] + y[1]
        elif name == "F":
            return dict(t_c=t_c, delta=delta, t_sep=t, e=-(y[2] + y[3]) / (v_a + v_b),
                        peak=peak)
        else:
            d, F = y[name], interface(y)[1]
            k_u, x_p = sides[name]["unload"]
            k_u = F / (d - x_p) if k_u is None else k_u
            x_p = d - F / k_u if x_p is None else x_p
            sides[name]["law"] = (k_u, x_p)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=10_000, help="collisions of the sweep (10000)")
    ap.add_argument("--baseline-pairs", type=int, default=100,
                    help="collisions of the sweep integrated by solve_ivp (default 100)")
    ap.add_argument("--repeat", type=int, default=21, help="repetitions for the medians")
    args = ap.parse_args(argv)

    # -- one collision of two two-phase vehicles --------------------------------------------
    a = cc.TwoPhase(cc.Kelvin(k=7.2e5, c=1.4e3, m=1719.0), k_u=3.1e7)
    b = cc.TwoPhase(cc.Kelvin(k=1.1e6, c=2.5e4, m=2500.0), x_p=0.1)
    v_a, v_b = cc.kmh(50), cc.kmh(40)
    collide(a, b, v_a, v_b)          # compile and load the kernels first
    kelvin_pair_ode(a, b, v_a, v_b)
    t_ours, r = median_time(lambda: collide(a, b, v_a, v_b), args.repeat)
    t_full, _ = median_time(lambda: collide(a, b, v_a, v_b).metrics, args.repeat)
    t_base, ref = median_time(lambda: kelvin_pair_ode(a, b, v_a, v_b), max(3, args.repeat // 3))
    diff = max(abs(r.time_of_common_velocity / ref["t_c"] - 1),
               abs(r.max_mutual_crush / ref["delta"] - 1),
               abs(r.separation_time / ref["t_sep"] - 1), abs(r.restitution - ref["e"]))
    print(f"one collision of two two-phase vehicles (medians of {args.repeat} runs):")
    print(f"  collide (events, 2001-sample response)  {t_ours * 1e3:8.2f} ms")
    print(f"  collide and its metrics                 {t_full * 1e3:8.2f} ms")
    print(f"  solve_ivp with events (rtol 1e-10)      {t_base * 1e3:8.2f} ms")
    print(f"  ratio                                   {t_base / t_ours:8.1f}x")
    print(f"  largest relative difference of t_c, C, t_sep, e: {diff:.1e}")

    # -- 10 000 mass / stiffness pairs of linear vehicles --------------------------------------
    n = int(np.sqrt(args.pairs))
    mass = np.geomspace(800.0, 3200.0, n)
    stiffness = np.geomspace(2e5, 3e6, args.pairs // n)
    M, K = np.meshgrid(mass, stiffness)
    car = cc.Kelvin(k=7.2e5, c=2e4, m=1719.0)
    params = dict(m=M.ravel(), k=K.ravel(), c=np.full(M.size, 2.5e4))
    v = cc.kmh(45)
    collision_metrics(car, car, v, v, b_params={k: p[:2] for k, p in params.items()})
    t_sweep, res = median_time(lambda: collision_metrics(car, car, v, v, b_params=params),
                               max(3, args.repeat // 3))
    nb = min(args.baseline_pairs, M.size)
    pick = np.linspace(0, M.size - 1, nb).astype(int)

    def baseline():
        return [kelvin_pair_ode(car, cc.Kelvin(k=params["k"][i], c=params["c"][i],
                                               m=params["m"][i]), v, v) for i in pick]
    t_sub, refs = median_time(baseline, 3)
    t_loop = t_sub * M.size / nb
    worst = max(max(abs(res.max_mutual_crush[i] / ref["delta"] - 1),
                    abs(res.separation_time[i] / ref["t_sep"] - 1),
                    abs(res.restitution[i] - ref["e"]),
                    abs(res.b.peak_deceleration[i] / ref["peak"][1] - 1))
                for i, ref in zip(pick, refs))
    print(f"metrics of {M.size} collisions of Kelvin vehicles (partner mass x stiffness grid):")
    print(f"  collision_metrics                       {t_sweep * 1e3:8.1f} ms")
    print(f"  loop of solve_ivp with events           {t_loop * 1e3:8.1f} ms "
          f"({t_sub / nb * 1e3:.2f} ms per collision, timed on {nb})")
    print(f"  ratio                                   {t_loop / t_sweep:8.0f}x")
    print(f"  largest relative difference (C, t_sep, e, peak): {worst:.1e} "
          "(the baseline's peak is its largest of 1001 samples a phase)")


if __name__ == "__main__":
    main()
