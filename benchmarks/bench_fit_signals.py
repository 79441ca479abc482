"""Joint crush + barrier-force two-mass fit: crashctl.fit vs scipy least_squares.

crashctl.fit with ``force=`` (grid of starts, batched Levenberg-Marquardt,
analytic Jacobian of every signal, the model's force filtered like the
record) is timed against a baseline of ``scipy.optimize.least_squares``
(``method="lm"``, numerical Jacobian) on the same residuals — crush and
force, each divided by its RMS over the window — of the same log-parameters
and mass split, computed from ``ct.initial_response`` of the model's state
space, started from the point crashctl's own polishing begins from. The
data are either a synthetic two-mass response (``--data synthetic``, the
default: the exact crush of m2 and force on 2 001 samples) or NHTSA test
10146 (``--data 10146``: channel 093 and the 176 load cells, 3 000 samples,
CFC 60). The two are timed in interleaved rounds after a warm-up; prints
the medians, their ratio, the ratio per round and both optima.

Run: ``python benchmarks/bench_fit_signals.py`` (``--data``, ``--repeat``, ``--rounds``).
"""

import argparse
import statistics
import time
import warnings

import control as ct
import numpy as np
from scipy.optimize import least_squares

import crashctl as cc
from crashctl.fitting.problem import _Problem, measured_signals, signal_weights
from crashctl.fitting.starts import _candidates, _pick_starts


def _data(which):
    if which == "synthetic":
        truth = cc.TwoMass(m1=300.0, m2=1200.0, k1=8e5, k2=1.5e6, c1=1.2e4, c2=2e4)
        kin = truth.crash(15.0)
        return kin, cc.BarrierForce(kin.time, kin.barrier_force)
    return cc.datasets.nhtsa_10146().integrate(), cc.datasets.nhtsa_10146_barrier_force()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", choices=("synthetic", "10146"), default="synthetic")
    ap.add_argument("--repeat", type=int, default=10, help="crashctl fits per round")
    ap.add_argument("--rounds", type=int, default=5, help="rounds, each of one baseline fit")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", RuntimeWarning)

    kin, force = _data(args.data)
    v0, m = kin.v0, kin.mass
    measured = measured_signals(cc.TwoMass, kin, kin, force)
    weights = signal_weights("crush", None, ["force"])
    problem = _Problem(cc.TwoMass, kin, v0, m, weights, None, measured=measured)
    start = _pick_starts(problem, _candidates(problem, kin.metrics))[0]
    data = problem.data * problem.scale[:, None]
    cfc = measured[0].cfc
    dt = kin.time[1] - kin.time[0]
    calls = [0]

    def residuals(theta):
        calls[0] += 1
        p = problem.physical(theta)
        model = cc.TwoMass(**p)
        sys = ct.ss(*model._system[0:1], np.zeros((4, 1)), np.eye(4), np.zeros((4, 1)))
        z = ct.initial_response(sys, kin.time, v0 * model._system[2]).states
        f = p["k1"] * z[0] + p["c1"] * z[1]
        if cfc is not None:
            f = cc.filters.cfc_filter_from_rest(f, dt, cfc)
        return (np.stack([z[2], f]) * problem.scale[:, None] - data).ravel()

    def baseline():
        calls[0] = 0
        return least_squares(residuals, start, method="lm", max_nfev=20000).x

    result = cc.fit("two-mass", kin, force=force)  # loads the compiled kernels
    popt = baseline()
    times, base_times, ratios = [], [], []
    for _ in range(args.rounds):
        ours = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = cc.fit("two-mass", kin, force=force)
            ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        popt = baseline()
        base_times.append(time.perf_counter() - t0)
        times += ours
        ratios.append(base_times[-1] / statistics.median(ours))
    ours = statistics.median(times)
    base = statistics.median(base_times)
    cost_base = float(np.sum(residuals(popt) ** 2))
    cost_ours = float(problem.cost(np.atleast_2d(problem.theta_of(result.parameters)))[0])

    print(f"two-mass fit to crush + barrier force ({args.data}), {kin.time.size} samples, "
          f"window 0-{kin.time[-1]:.4f} s, force CFC {cfc}")
    print(f"  crashctl.fit(force=)                    median {ours * 1e3:8.2f} ms over "
          f"{len(times)} fits ({result.starts} candidates, {result.iterations} LM iterations)")
    print(f"  least_squares + ct.initial_response     median {base * 1e3:8.2f} ms over "
          f"{len(base_times)} fits ({calls[0]} model evaluations)")
    print(f"  ratio of the medians                    {base / ours:8.1f}x")
    print(f"  ratio per round                         median {statistics.median(ratios):.1f}x, "
          f"range {min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} rounds")
    print(f"  normalised cost crashctl {cost_ours:.6g}, baseline {cost_base:.6g}")
    names = ("m1", "k1", "k2", "c1", "c2")
    print("  crashctl  " + ", ".join(f"{k} = {result.parameters[k]:.6g}" for k in names))
    base_p = problem.physical(popt)
    print("  baseline  " + ", ".join(f"{k} = {base_p[k]:.6g}" for k in names))


if __name__ == "__main__":
    main()
