"""Hybrid fit to NHTSA test 10146: crashctl.fit vs scipy curve_fit over ct.impulse_response.

crashctl.fit (grid of starts, batched Levenberg-Marquardt, analytic Jacobian,
vectorised modal kernel) is timed against a baseline of
``scipy.optimize.curve_fit`` with its numerical Jacobian, whose model function
is the crush from ``ct.impulse_response`` of the hybrid's transfer function,
started from the point crashctl's own search begins its polishing from (so
the baseline is spared the global search). Both fit log-parameters of hybrid 1
to the 3 000-sample crush of channel 093 (bias removed, CFC 60, t >= 0).
The two are timed in interleaved rounds (a batch of crashctl fits, then one
baseline fit) after a warm-up; prints the medians, their ratio, the ratio per
round and both optima.

Run: ``python benchmarks/bench_fit.py`` (``--repeat``, ``--rounds``).
"""

import argparse
import statistics
import time

import control as ct
import numpy as np
from scipy.optimize import curve_fit

import crashctl as cc
from crashctl.fitting.problem import _Problem
from crashctl.fitting.starts import _candidates, _pick_starts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=40, help="crashctl fits per round")
    ap.add_argument("--rounds", type=int, default=7,
                    help="rounds, each of one baseline fit")
    args = ap.parse_args(argv)

    kin = cc.datasets.nhtsa_10146().integrate()
    v0, m = kin.v0, kin.mass

    # the baseline starts where crashctl's polishing starts
    problem = _Problem(cc.Hybrid1, kin, v0, m, {"crush": 1.0})
    start = _pick_starts(problem, _candidates(problem, kin.metrics))[0]
    calls = [0]

    def crush(t, lk1, lk2, lc):
        calls[0] += 1
        G = cc.Hybrid1(k1=np.exp(lk1), k2=np.exp(lk2), c=np.exp(lc), m=m).tf()
        return m * v0 * ct.impulse_response(G, t).outputs

    def baseline():
        calls[0] = 0
        popt, _ = curve_fit(crush, kin.time, kin.crush, p0=start, method="lm", maxfev=5000)
        return popt

    result = cc.fit("hybrid1", kin)  # loads the compiled kernels
    popt = baseline()
    # rounds of both, interleaved, so that both see the same state of a noisy machine
    times, base_times, ratios = [], [], []
    for _ in range(args.rounds):
        ours = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = cc.fit("hybrid1", kin)
            ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        popt = baseline()
        base_times.append(time.perf_counter() - t0)
        times += ours
        ratios.append(base_times[-1] / statistics.median(ours))
    ours = statistics.median(times)
    base = statistics.median(base_times)
    sse_base = float(np.sum((crush(kin.time, *popt) - kin.crush) ** 2))

    print(f"hybrid-1 fit to NHTSA 10146 ch 093, {kin.time.size} samples, window 0-{kin.time[-1]:.4f} s")
    print(f"  crashctl.fit                      median {ours * 1e3:8.2f} ms over {len(times)} fits "
          f"({result.starts} candidates, {result.iterations} LM iterations)")
    print(f"  curve_fit + ct.impulse_response   median {base * 1e3:8.2f} ms over {len(base_times)} fits "
          f"({calls[0]} model evaluations)")
    print(f"  ratio of the medians              {base / ours:8.1f}x")
    print(f"  ratio per round                   median {statistics.median(ratios):.1f}x, "
          f"range {min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} rounds")
    print(f"  SSE crashctl {result.statistics.sse:.6g} m^2, baseline {sse_base:.6g} m^2")
    print("  crashctl  k1, k2, c = " + ", ".join(f"{result.parameters[k]:.6g}" for k in ("k1", "k2", "c")))
    print("  baseline  k1, k2, c = " + ", ".join(f"{v:.6g}" for v in np.exp(popt)))


if __name__ == "__main__":
    main()
