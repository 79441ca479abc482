"""Metrics of a million hybrid designs: crashctl.sweep vs a ct.impulse_response loop.

Times ``crashctl.sweep`` on N random hybrid-1 designs (DESIGN §3 ranges) and,
in the same run, a loop over a subset that takes each design's crush,
velocity and acceleration from ``ct.impulse_response`` on a 2 000-point grid
over its own crash duration and the metrics from those samples
(``crashctl.crash_metrics``), extrapolated to N. Prints both, the ratio, the
peak memory of the sweep and how well the two agree on the subset.

Run: ``python benchmarks/bench_sweep.py`` (``--designs``, ``--baseline``).
"""

import argparse
import resource
import statistics
import time
import tracemalloc
import warnings

import control as ct
import numpy as np

import crashctl as cc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=1_000_000)
    ap.add_argument("--baseline", type=int, default=1000, help="designs timed with python-control")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(7)
    n = args.designs
    p = dict(k1=10 ** rng.uniform(3, 7, n), k2=10 ** rng.uniform(3, 7, n),
             c=10 ** rng.uniform(2, 6, n), m=rng.uniform(500, 3000, n))
    v0 = cc.kmh(50.0)

    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = cc.sweep("hybrid1", v0=v0, **p)
        times.append(time.perf_counter() - t0)
    t_sweep = statistics.median(times)
    tracemalloc.start()
    cc.sweep("hybrid1", v0=v0, **p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()

    nb = min(args.baseline, n)
    agree = []
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="System has direct feedthrough")
        for i in range(nb):
            model = cc.Hybrid1(**{k: float(v[i]) for k, v in p.items()})
            end = res.separation_time[i] * 1.25 if np.isfinite(res.separation_time[i]) else 1.0
            t = np.linspace(0.0, end, 2000)
            y = model.m * v0 * ct.impulse_response(model.ss(), t).outputs.reshape(3, -1)
            met = cc.crash_metrics(t, y[0], y[1], y[2], v0=v0, mass=model.m)
            agree.append((met.max_crush, res.max_crush[i]))
    t_base = (time.perf_counter() - t0) * n / nb
    a = np.array(agree)
    ok = np.isfinite(a).all(axis=1)
    err = np.abs(a[ok, 0] - a[ok, 1]) / np.abs(a[ok, 1])

    print(f"metrics of {n} hybrid-1 designs (max crush, t_m, separation, rebound, restitution, peak)")
    print(f"  crashctl.sweep                 median {t_sweep:8.3f} s ({t_sweep / n * 1e6:.2f} us per design), "
          f"peak traced memory {peak / 2**20:.0f} MiB, max RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(f"  ct.impulse_response loop       {t_base:8.1f} s extrapolated from {nb} designs "
          f"({t_base / n * 1e3:.3f} ms per design)")
    print(f"  ratio                          {t_base / t_sweep:8.0f}x")
    print(f"  designs with near-repeated poles evaluated one by one: {res.fallback}")
    print(f"  max crush, sampled python-control vs sweep: median relative difference "
          f"{np.median(err):.1e}, max {err.max():.1e} (sampling error of the 2000-point grid)")


if __name__ == "__main__":
    main()
