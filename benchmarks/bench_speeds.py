"""Joint fit of three tests across impact speeds: fit_speeds vs scipy least_squares over ct.impulse_response.

Three synthetic tests of one hybrid-1 structure at 40, 48 and 56 km/h
(10 kHz, 0.3 s, 3 000 samples each, like an NHTSA channel; 1 mm Gaussian
noise on the crush, fixed seed), whose k1 softens as a power law of the
impact speed. `fit_speeds` with the law given (``{"k1": "power"}``) is the
whole job — each test's own fit (grid of starts, compiled Levenberg–Marquardt),
then the joint Levenberg–Marquardt on the laws' unknowns from those fits,
then the results at each test. The baseline is ``scipy.optimize.least_squares``
(trust-region reflective, its numerical Jacobian) on the same unknowns and the
same joint residual, whose model function is the crush from
``ct.impulse_response`` of each test's transfer function, started where
fit_speeds's joint iterations start (so the baseline is spared the single
fits and the search). The two are timed in interleaved rounds after a
warm-up; prints the medians, their ratio, the ratio per round, the fit with
``laws="auto"`` and both optima.

Run: ``python benchmarks/bench_speeds.py`` (``--repeat``, ``--rounds``).
"""

import argparse
import statistics
import time

import control as ct
import numpy as np
from scipy.optimize import least_squares

import crashctl as cc
from crashctl.fitting.speeds import fit_speeds

SPEEDS_KMH = (40.0, 48.0, 56.0)
V_REF = cc.kmh(48.0)


def structure(v0):
    return cc.Hybrid1(k1=1.2e5 * (v0 / V_REF) ** -0.8, k2=1.45e6, c=3.4e4, m=1700.0)


def tests(seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(3000) * 1e-4
    out = []
    for v in map(cc.kmh, SPEEDS_KMH):
        r = structure(v).crash(v, t=t)
        out.append(cc.Kinematics(t, r.crush + rng.normal(0.0, 1e-3, t.size), r.velocity,
                                 r.acceleration, v0=v, mass=r.mass))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="fit_speeds calls per round")
    ap.add_argument("--rounds", type=int, default=5, help="rounds, each of one baseline fit")
    args = ap.parse_args(argv)

    data = tests()
    laws = {"k1": "power"}
    fit = fit_speeds("hybrid1", data, laws=laws, v_ref=V_REF)  # loads the compiled kernels
    # the baseline starts where the joint iterations start: the laws through the single fits
    series = fit._series
    start = fit._layout.starts(series.singles, series.speeds)[0]
    m = data[0].mass
    calls = [0]

    def residual(q):
        # unknowns: log k1_ref, n, log k2, log c
        calls[0] += 1
        out = []
        for kin in data:
            k1 = np.exp(q[0] + q[1] * np.log(kin.v0 / V_REF))
            G = cc.Hybrid1(k1=k1, k2=np.exp(q[2]), c=np.exp(q[3]), m=m).tf()
            out.append(m * kin.v0 * ct.impulse_response(G, kin.time).outputs - kin.crush)
        return np.concatenate(out)

    def baseline():
        calls[0] = 0
        return least_squares(residual, start, method="trf", x_scale="jac")

    sol = baseline()
    times, base_times, ratios = [], [], []
    for _ in range(args.rounds):
        ours = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            fit = fit_speeds("hybrid1", data, laws=laws, v_ref=V_REF)
            ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sol = baseline()
        base_times.append(time.perf_counter() - t0)
        times += ours
        ratios.append(base_times[-1] / statistics.median(ours))
    ours = statistics.median(times)
    base = statistics.median(base_times)
    auto_times = []
    for _ in range(max(3, args.repeat // 4)):
        t0 = time.perf_counter()
        auto = fit_speeds("hybrid1", data, v_ref=V_REF)
        auto_times.append(time.perf_counter() - t0)

    n = sum(k.time.size for k in data)
    print(f"hybrid-1 across speeds: 3 tests at {', '.join(f'{v:g}' for v in SPEEDS_KMH)} km/h, "
          f"{n} crush samples, k1 power law")
    print(f"  fit_speeds (laws given)               median {ours * 1e3:8.2f} ms over {len(times)} fits")
    print(f"  least_squares + ct.impulse_response   median {base * 1e3:8.2f} ms over "
          f"{len(base_times)} fits ({calls[0]} residual evaluations)")
    print(f"  ratio of the medians                  {base / ours:8.1f}x")
    print(f"  ratio per round                       median {statistics.median(ratios):.1f}x, "
          f"range {min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} rounds")
    print(f"  fit_speeds (laws='auto', {len(auto.evidence)} sets)    median "
          f"{statistics.median(auto_times) * 1e3:8.2f} ms over {len(auto_times)} fits; "
          f"chose {auto.laws}")
    sse_base = float(np.sum(residual(sol.x) ** 2))
    print(f"  SSE fit_speeds {fit.statistics.sse:.6g} m^2, baseline {sse_base:.6g} m^2")
    k1 = fit.parameters["k1"]
    print(f"  fit_speeds  k1_ref, n, k2, c = {k1.reference:.6g}, {k1.exponent:.5f}, "
          f"{fit.parameters['k2'].reference:.6g}, {fit.parameters['c'].reference:.6g}")
    print(f"  baseline    k1_ref, n, k2, c = {np.exp(sol.x[0]):.6g}, {sol.x[1]:.5f}, "
          f"{np.exp(sol.x[2]):.6g}, {np.exp(sol.x[3]):.6g}")


if __name__ == "__main__":
    main()
