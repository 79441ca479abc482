"""Crash responses of many hybrid models: vectorised modal kernel vs python-control.

Times ``Hybrid1.crash_batch`` (crush, velocity and acceleration of N parameter
sets at T time points in one call) against a loop of ``ct.impulse_response``
over the same models' state-space systems (same three outputs), in the same
run; checks that they agree and prints medians and the ratio.

Run: ``python benchmarks/bench_kernel.py`` (``--sets``, ``--points``, ``--repeat``).
The python-control loop is timed on a subset and scaled per model.
"""

import argparse
import statistics
import time
import warnings

import control as ct
import numpy as np

import crashctl as cc


def random_hybrids(n, rng):
    """Plausible hybrid parameters (DESIGN §3 ranges), log-uniform."""
    return dict(k1=10 ** rng.uniform(3, 7, n), k2=10 ** rng.uniform(3, 7, n),
                c=10 ** rng.uniform(2, 6, n), m=rng.uniform(500, 3000, n))


def median_time(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        out = None  # free the previous result first, as a loop over batches would
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=10_000, help="parameter sets (default 10000)")
    ap.add_argument("--points", type=int, default=1000, help="time points (default 1000)")
    ap.add_argument("--baseline-sets", type=int, default=500,
                    help="parameter sets timed with ct.impulse_response (default 500)")
    ap.add_argument("--repeat", type=int, default=5, help="repetitions for the median")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(20261214)
    p = random_hybrids(args.sets, rng)
    v0 = cc.kmh(50.0)
    t = np.linspace(0.0, 0.3, args.points)

    nb = min(args.baseline_sets, args.sets)
    models = [cc.Hybrid1(**{k: float(val[i]) for k, val in p.items()}) for i in range(nb)]
    systems = [mdl.ss() for mdl in models]
    transfer_functions = [mdl.tf() for mdl in models]

    def baseline_all():
        # a crash is the impulse response to the momentum m v0; the acceleration
        # output's feed-through impulse at t = 0 is not part of the crash (t > 0)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="System has direct feedthrough")
            return [mdl.m * v0 * ct.impulse_response(sys, t).outputs.reshape(3, -1)
                    for mdl, sys in zip(models, systems)]

    def baseline_crush():
        return [mdl.m * v0 * ct.impulse_response(G, t).outputs.reshape(1, -1)
                for mdl, G in zip(models, transfer_functions)]

    print(f"crash responses of {args.sets} hybrid-1 parameter sets x {args.points} time points "
          f"(python-control timed on {nb} of them and scaled; medians of {args.repeat} runs)")
    worst = 0.0
    for label, outputs, baseline in (
            ("crush, velocity, acceleration", ("crush", "velocity", "acceleration"), baseline_all),
            ("crush only", ("crush",), baseline_crush)):
        t_kernel, ours = median_time(lambda: cc.Hybrid1.crash_batch(v0, t, outputs=outputs, **p),
                                     args.repeat)
        t_sub, ref = median_time(baseline, max(1, args.repeat // 2))
        t_base = t_sub * args.sets / nb
        ref = np.stack(ref)
        err = (np.abs(ours[:nb] - ref) / np.abs(ref).max(axis=-1, keepdims=True)).max()
        worst = max(worst, err)
        print(f"{label}:")
        print(f"  vectorised modal kernel      {t_kernel * 1e3:9.1f} ms")
        print(f"  loop of ct.impulse_response  {t_base * 1e3:9.1f} ms ({t_sub / nb * 1e3:.3f} ms per model)")
        print(f"  ratio                        {t_base / t_kernel:9.0f}x")
        print(f"  max relative difference      {err:9.2e} (per output, relative to its peak)")
    if worst > 1e-9:
        raise SystemExit(f"kernel and python-control disagree: {worst:.2e} > 1e-9")


if __name__ == "__main__":
    main()
