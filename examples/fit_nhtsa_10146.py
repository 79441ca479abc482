"""Fit every crash model to NHTSA test 10146 (2018 Toyota Camry, 57.09 km/h, rigid barrier).

The test ships with crashctl. The rear-seat crossmember accelerometer (channel
093) is bias-corrected, CFC 60 filtered and integrated to velocity and crush;
every model `crashctl.compare` fits by default (each registered model, and
the two-phase ones) is fitted to the crush history and ranked by RMSE; the
figures compare test and models like the seed paper's Figs. 8-11.

Run:  python examples/fit_nhtsa_10146.py [--out DIR] [--show]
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
    folder = arg or os.environ.get("CRASHCTL_EXAMPLES_OUT") or tempfile.mkdtemp(prefix="crashctl-fit-")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="folder for the figures")
    ap.add_argument("--show", action="store_true", help="also show the figures on screen")
    args = ap.parse_args(argv)
    if not args.show:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import crashctl as cc
    from crashctl import plotting

    out = output_folder(args.out)

    raw = cc.datasets.nhtsa_10146(prepared=False)          # as recorded, in m/s²
    pulse = raw.prepare(cfc=60)                            # bias, CFC 60, t >= 0
    test = pulse.integrate()                               # Kinematics: crush, velocity, acceleration
    m = test.metrics
    print(f"{pulse.channel.label}: v0 = {cc.to_kmh(test.v0):.2f} km/h, mass {test.mass:g} kg")
    print(f"test: C = {m.max_crush:.3f} m at t_m = {1e3 * m.time_of_max_crush:.1f} ms, "
          f"peak {m.peak_deceleration_g:.1f} g, rebound {m.rebound_velocity:.2f} m/s, e = {m.restitution:.3f}")

    start = time.perf_counter()
    comparison = cc.compare(pulse)
    print(f"fitted {len(comparison.results)} models in {time.perf_counter() - start:.2f} s")
    print(comparison.table())
    print()
    print(comparison["hybrid1"].report())
    best = comparison.best
    print(f"\nbest: {best.model!r}, crush RMSE {best.statistics.rmse * 1e3:.2f} mm, "
          f"R² = {best.statistics.rsquare:.5f}")

    fig, axes = raw.plot(label="raw")
    pulse.plot(axes=axes, label="CFC 60", events=False)
    fig.savefig(out / "pulse_raw_vs_cfc60.png", dpi=110, bbox_inches="tight")
    fig, _ = plotting.plot_kinematics(test, comparison, title="NHTSA 10146: test and fitted models")
    fig.savefig(out / "kinematics.png", dpi=110, bbox_inches="tight")
    fig, _ = plotting.plot_energy(test, best, comparison["hybrid1"], breakdown=0)
    fig.savefig(out / "energy.png", dpi=110, bbox_inches="tight")
    print(f"figures: {out}")
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
