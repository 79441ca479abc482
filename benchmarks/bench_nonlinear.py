"""Nonlinear laws on NHTSA test 10146: staged-law fits and a comparison, against scipy baselines.

(a) crashctl.fit of a staged law (two-stage, three-stage) to the 3 000-sample
crush of channel 093 (bias removed, CFC 60, t >= 0, the whole record), timed
against ``scipy.optimize.least_squares`` (MINPACK Levenberg-Marquardt, its
numerical Jacobian, log-parameters, ``max_nfev`` from ``--maxfev``) whose
model function is the crush of an independent ``scipy.integrate.solve_ivp``
(LSODA, rtol 1e-9) integration of the same law with its own contact logic
(loading to the stop, unloading to the release, then free flight), started
from the best of crashctl's own starting points (so the baseline is spared
the search for one).

(b) crashctl.compare of kelvin+unloading and the two-stage, three-stage and
power-law loading laws with elastic unloading, warm (after one call), timed
against python-control simulating the four fitted models once each
(``ct.input_output_response`` of their ``nlsys``, RK45, on the test's
3 000 times): the time to fit all four against the time merely to simulate
them. (c) The same for `compare`'s default models (the two-phase ones
simulated with LSODA, as the hybrid loading laws fitted to their Kelvin
limit make RK45 crawl; the linear ones by ``ct.impulse_response`` of their
state space).

Timed in interleaved rounds (a batch of crashctl calls, then one baseline
call) after a warm-up; prints the medians, their ratio, the ratio per round
and the optima.

Run: ``python benchmarks/bench_nonlinear.py`` (``--repeat``, ``--rounds``, ``--maxfev``).
"""

import argparse
import statistics
import time
import warnings

import control as ct
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

import crashctl as cc
from crashctl.fitting.nonlinear import _Search
from crashctl.fitting.starts import _kelvin_guess
from crashctl.models.nonlinear import ThreeStage, TwoStage

COMPARED = ("kelvin+unloading", "two-stage+unloading", "three-stage+unloading",
            "power-law+unloading")


def staged_crush(cls, params, v0, t):
    """Crush of a staged law at times t by solve_ivp, contact logic written out anew
    (None where the integration fails)."""
    law = cls(**params)
    X, F, S, c = law._table()
    X, F, S = (np.asarray(a, dtype=float) for a in (X, F, S))
    m = params["m"]

    def force(x, v):
        j = max(int(np.searchsorted(X, x, side="right")) - 1, 0)
        return F[j] + S[j] * (x - X[j]) + c * v

    def rhs(_, z):
        return [z[1], -force(z[0], z[1]) / m]

    def stop(_, z):
        return z[1]

    def release(_, z):
        return force(z[0], z[1]) if z[0] > 0 else -1.0

    stop.terminal = release.terminal = True
    stop.direction = release.direction = -1
    kw = dict(method="LSODA", rtol=1e-9, atol=1e-12, dense_output=True)
    first = solve_ivp(rhs, (0.0, 10.0), [0.0, v0], events=stop, **kw)
    if first.status != 1:
        return None
    t_m = first.t_events[0][0]
    second = solve_ivp(rhs, (t_m, t_m + 10.0), [first.y_events[0][0][0], 0.0], events=release,
                       **kw)
    if second.status != 1:
        return None
    t_s = second.t_events[0][0]
    x_s, v_s = second.sol(t_s)
    x = np.empty_like(t)
    load, unload = t <= t_m, (t > t_m) & (t <= t_s)
    for mask, sol in ((load, first), (unload, second)):
        if mask.any():
            x[mask] = sol.sol(t[mask])[0]
    x[t > t_s] = x_s + v_s * (t[t > t_s] - t_s)
    return x


def best_start(cls, kin):
    """The best of crashctl's starting points for `cls` (by the full crush SSE), as parameters."""
    met = kin.metrics
    load = kin.time <= met.time_of_max_crush
    x, v = kin.crush[load], kin.velocity[load]
    F = -kin.mass * kin.acceleration[load]
    k0 = _kelvin_guess(kin.v0, met.max_crush, met.time_of_max_crush, kin.mass)[0]
    c0 = 2.0 * np.sqrt(k0 * kin.mass)
    search = _Search(cls, kin.mass, met.max_crush)
    starts = [search.params(search.theta(s))
              for s in cls._starts(x, F, v, kin.v0, kin.mass, k0, c0)]

    def sse(p):
        y = cls._signals_of(p, kin.v0, kin.time)[0]
        return float(np.sum((y - kin.crush) ** 2)) if np.all(np.isfinite(y)) else np.inf

    return min(starts, key=sse)


def rounds(ours, baseline, repeat, n_rounds):
    """Interleaved rounds: `repeat` calls of ours, then one of the baseline."""
    times, base_times, ratios = [], [], []
    for _ in range(n_rounds):
        batch = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            ours()
            batch.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        baseline()
        base_times.append(time.perf_counter() - t0)
        times += batch
        ratios.append(base_times[-1] / statistics.median(batch))
    return statistics.median(times), len(times), statistics.median(base_times), ratios


def bench_fit(cls, kin, args):
    v0, m = kin.v0, kin.mass
    start = best_start(cls, kin)
    names = [n for n in cls.parameter_names() if n != "m"]
    calls = [0]

    def crush(t, *logp):
        calls[0] += 1
        p = dict(zip(names, np.exp(logp)), m=m)
        if "d2" in p and not p["d1"] < p["d2"]:
            return np.full_like(t, 1e3)
        with warnings.catch_warnings():
            # a trial point far off makes LSODA complain before it gives up
            warnings.simplefilter("ignore")
            x = staged_crush(cls, p, v0, t)
        return np.full_like(t, 1e3) if x is None else x

    def baseline():
        calls[0] = 0
        sol = least_squares(lambda q: crush(kin.time, *q) - kin.crush,
                            np.log([start[n] for n in names]), method="lm",
                            max_nfev=args.maxfev)
        return sol.x

    result = cc.fit(cls, kin)
    popt = baseline()
    ours, n, base, ratios = rounds(lambda: cc.fit(cls, kin), baseline, args.repeat, args.rounds)
    sse_base = float(np.sum((crush(kin.time, *popt) - kin.crush) ** 2))
    print(f"(a) {cls.name} fit to NHTSA 10146 ch 093, {kin.time.size} samples, "
          f"window 0-{kin.time[-1]:.4f} s")
    print(f"  crashctl.fit                      median {ours * 1e3:8.2f} ms over {n} fits "
          f"({result.starts} starts, {result.iterations} evaluations of the cost)")
    print(f"  least_squares + solve_ivp (LSODA) median {base * 1e3:8.2f} ms over {len(ratios)} fits "
          f"({calls[0]} model evaluations, max_nfev {args.maxfev})")
    print(f"  ratio of the medians              {base / ours:8.1f}x")
    print(f"  ratio per round                   median {statistics.median(ratios):.1f}x, "
          f"range {min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} rounds")
    print(f"  SSE crashctl {result.statistics.sse:.6g} m^2, baseline {sse_base:.6g} m^2")
    print("  crashctl  " + ", ".join(f"{k} = {result.parameters[k]:.6g}" for k in names))
    print("  baseline  " + ", ".join(f"{k} = {v:.6g}" for k, v in zip(names, np.exp(popt))))
    return ours


def _simulate_once(model, kin, method):
    """One python-control simulation of a fitted model over the test's times."""
    if hasattr(model, "nlsys"):
        ct.input_output_response(model.nlsys(v0=kin.v0), kin.time, 0.0,
                                 X0=model.initial_state(kin.v0), solve_ivp_method=method)
    else:
        with warnings.catch_warnings():
            # the acceleration output's feedthrough; the crush and velocity are what count
            warnings.simplefilter("ignore", UserWarning)
            ct.impulse_response(model.ss(), kin.time, input=0)


def bench_compare(pulse, kin, args, models, label, method="RK45"):
    comparison = cc.compare(pulse, models=models)

    def baseline():
        for r in comparison:
            _simulate_once(r.model, kin, method)

    baseline()
    ours, n, base, ratios = rounds(lambda: cc.compare(pulse, models=models), baseline,
                                   max(1, args.repeat // 8), args.rounds)
    print(f"{label}, warm")
    print(f"  crashctl.compare                  median {ours * 1e3:8.2f} ms over {n} calls")
    print(f"  python-control x {len(comparison):<2}               median {base * 1e3:8.2f} ms "
          f"over {len(ratios)} calls (simulating the fitted models once)")
    print(f"  ratio of the medians              {base / ours:8.1f}x")
    print(f"  ratio per round                   median {statistics.median(ratios):.1f}x, "
          f"range {min(ratios):.1f}-{max(ratios):.1f}x over {len(ratios)} rounds")
    print("  ranking (BIC)                     " + ", ".join(
        f"{r.name} {1e3 * r.contact_statistics.rmse:.3g} mm" for r in list(comparison)[:4])
          + (", ..." if len(comparison) > 4 else ""))
    return ours


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="crashctl fits per round")
    ap.add_argument("--rounds", type=int, default=3, help="rounds, each of one baseline call")
    ap.add_argument("--maxfev", type=int, default=200,
                    help="max_nfev of the baseline fit")
    args = ap.parse_args(argv)

    pulse = cc.datasets.nhtsa_10146()
    kin = pulse.integrate()
    fits = [bench_fit(cls, kin, args) for cls in (TwoStage, ThreeStage)]
    warm = [bench_compare(pulse, kin, args, COMPARED, f"(b) compare of {', '.join(COMPARED)}"),
            bench_compare(pulse, kin, args, cc.fitting.DEFAULT_MODELS,
                          f"(c) compare of its {len(cc.fitting.DEFAULT_MODELS)} default models",
                          method="LSODA")]
    print(f"targets: a staged-law fit under 50 ms ({', '.join(f'{1e3 * f:.1f}' for f in fits)} ms), "
          f"compare warm under 1 s ({', '.join(f'{w:.2f}' for w in warm)} s)")


if __name__ == "__main__":
    main()
