"""Stiffness-damping design study: maximum crush against peak deceleration.

The seed paper concludes that "a stiffer vehicle absorbs less of the total
crush energy ... decreasing the intrusion ... but produces higher occupant's
acceleration". This script maps that trade-off for the Kelvin and the hybrid 1
models fitted to NHTSA test 10146 (57.09 km/h, 1719 kg): stiffness and
damping are scaled from 1/4 to 4 times the fitted values on a grid, every
design's crash is computed at once with ``Model.crash_batch`` (the exact modal
solution, vectorised over the grid), and its metrics with
``crashctl.metrics.crash_metrics``, the same function used for tests. The
figure shows iso-lines of maximum dynamic crush C [m] and peak deceleration
[g] over the k-c plane, the fitted design and the design with the lowest peak
deceleration whose crush stays within the test's.

Run:  python examples/design_study.py [--grid N] [--out DIR] [--show]
(figures go to DIR, else $CRASHCTL_EXAMPLES_OUT, else a new temporary folder).
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import matplotlib


def output_folder(arg):
    folder = arg or os.environ.get("CRASHCTL_EXAMPLES_OUT") or tempfile.mkdtemp(prefix="crashctl-design-")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def grid_metrics(cls, v0, t, rows):
    """Max crush [m] and peak deceleration [m/s²] of every design; rows: list of parameter dicts."""
    import numpy as np

    from crashctl.metrics import crash_metrics

    crush = np.full((len(rows), len(next(iter(rows[0].values())))), np.nan)
    peak = np.full_like(crush, np.nan)
    for i, params in enumerate(rows):
        y = cls.crash_batch(v0, t, **params)          # (designs, 3, T): crush, velocity, acceleration
        for j in range(y.shape[0]):
            m = crash_metrics(t, y[j, 0], y[j, 1], y[j, 2], v0=v0)
            crush[i, j], peak[i, j] = m.max_crush, m.peak_deceleration
    return crush, peak


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=61, help="points per axis (default 61)")
    ap.add_argument("--out", help="folder for the figures")
    ap.add_argument("--show", action="store_true", help="also show the figures on screen")
    args = ap.parse_args(argv)
    if args.grid < 5:
        ap.error("--grid must be at least 5")
    if not args.show:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.ticker import MaxNLocator

    import crashctl as cc

    out = output_folder(args.out)
    test = cc.datasets.nhtsa_10146().integrate()
    v0, mass = test.v0, test.mass
    C_test, peak_test = test.max_crush, test.peak_deceleration
    kelvin = cc.fit("kelvin", test).model
    hybrid = cc.fit("hybrid1", test).model
    print(f"NHTSA 10146: v0 = {cc.to_kmh(v0):.2f} km/h, m = {mass:g} kg; test C = {C_test:.3f} m, "
          f"peak {cc.ms2_to_g(peak_test):.1f} g")
    print(f"fitted: {kelvin!r}\n        {hybrid!r}")

    n = args.grid
    scale = np.geomspace(0.25, 4.0, n)
    t = np.linspace(0.0, 1.0, 2001)                   # long enough for the softest designs
    studies = {
        "kelvin": (cc.Kelvin, kelvin.k * scale, kelvin.c * scale, "k [N/m]", "c [N·s/m]",
                   [dict(k=kelvin.k * scale, c=kelvin.c * s, m=mass) for s in scale]),
        "hybrid1": (cc.Hybrid1, hybrid.k1 * scale, hybrid.c * scale,
                    f"k1 [N/m] (k2 = {hybrid.k2 / hybrid.k1:.3g} k1)", "c [N·s/m]",
                    [dict(k1=hybrid.k1 * scale, k2=hybrid.k2 * scale, c=hybrid.c * s, m=mass)
                     for s in scale]),
    }
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2))
    for ax, (name, (cls, ks, cs, xlabel, ylabel, rows)) in zip(axes, studies.items()):
        start = time.perf_counter()
        crush, peak = grid_metrics(cls, v0, t, rows)    # rows: damping, columns: stiffness
        elapsed = time.perf_counter() - start
        peak_g = cc.ms2_to_g(peak)
        base = crush[n // 2, n // 2], peak_g[n // 2, n // 2]
        ok = np.isfinite(crush) & (crush <= C_test)
        i, j = np.unravel_index(np.argmin(np.where(ok, peak_g, np.inf)), peak_g.shape)
        print(f"{name}: {n * n} designs in {elapsed:.2f} s ({n * n / elapsed:,.0f} designs/s); "
              f"C {np.nanmin(crush):.3f}-{np.nanmax(crush):.3f} m, peak "
              f"{np.nanmin(peak_g):.1f}-{np.nanmax(peak_g):.1f} g")
        print(f"  fitted design: C = {base[0]:.3f} m, peak {base[1]:.1f} g")
        print(f"  lowest peak with C <= {C_test:.3f} m: {peak_g[i, j]:.1f} g at "
              f"{xlabel.split()[0]} = {ks[j]:.4g} N/m ({scale[j]:.2f} x), c = {cs[i]:.4g} N·s/m "
              f"({scale[i]:.2f} x), C = {crush[i, j]:.3f} m")
        K, Cd = np.meshgrid(ks, cs)
        ax.contourf(K, Cd, np.where(ok, 1.0, np.nan), levels=[0.5, 1.5], colors=["#d8f0d8"])
        nice = MaxNLocator(10)
        cl = ax.contour(K, Cd, crush, levels=nice.tick_values(np.nanmin(crush), np.nanmax(crush)),
                        colors="tab:blue", linewidths=1.0)
        ax.clabel(cl, fmt="%.2g m", fontsize="small")
        ax.contour(K, Cd, crush, levels=[C_test], colors="tab:green", linewidths=2.5)
        pl = ax.contour(K, Cd, peak_g, levels=nice.tick_values(np.nanmin(peak_g), np.nanmax(peak_g)),
                        colors="tab:red", linestyles="--", linewidths=1.0)
        ax.clabel(pl, fmt="%.0f g", fontsize="small")
        ax.plot(ks[n // 2], cs[n // 2], "k*", ms=12, label="fitted to NHTSA 10146")
        ax.plot(ks[j], cs[i], "o", color="tab:green", mec="k", ms=8,
                label=f"lowest peak with C ≤ {C_test:.2f} m")
        ax.set(xscale="log", yscale="log", xlabel=xlabel, ylabel=ylabel, title=name)
        ax.legend(loc="lower left", fontsize="small")
    fig.suptitle(f"NHTSA 10146 designs at {cc.to_kmh(v0):.2f} km/h: maximum crush C [m] (blue; green "
                 f"the test's {C_test:.2f} m, shaded within it) and peak deceleration [g] (red)",
                 fontsize="medium")
    fig.tight_layout()
    fig.savefig(out / "design_study.png", dpi=110, bbox_inches="tight")
    print(f"figures: {out}")
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
