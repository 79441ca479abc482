"""Reproduce the model results of the seed paper with the crashctl Python API.

Pawlus, Robbersmyr, Karimi, Fanghol: "The performance investigation of
viscoelastic hybrid models in vehicle crash event representation".

- Table 2 -> Table 3: the two hybrid models from the fitted characteristic
  coefficients (Table 1 inverted), and their equivalence (7)-(9);
- Table 4, model side: maximum dynamic crush C and its time t_m at 35 km/h;
- Section 3.4: the roots beta, epsilon +- i omega and the closed form (10);
- Section 2.3: the two-mass example's characteristic polynomial and its
  response (Fig. 2);
- figures like Figs. 8-11 (model side) and Fig. 2.

Every number printed as "crashctl" is computed; the numbers in
``crashctl.paper.PAPER`` are quoted from the paper and only used as inputs or
for comparison (``crashctl paper`` prints the full comparison).

Run:  python examples/reproduce_paper.py [--out DIR] [--show]
(figures go to DIR, else $CRASHCTL_EXAMPLES_OUT, else a new temporary folder).
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

import matplotlib


def output_folder(arg):
    folder = arg or os.environ.get("CRASHCTL_EXAMPLES_OUT") or tempfile.mkdtemp(prefix="crashctl-paper-")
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
    import numpy as np

    import crashctl as cc
    from crashctl import plotting
    from crashctl.paper import PAPER    # the values printed in the paper

    out = output_folder(args.out)
    t, u, v = (PAPER["table2"][k] for k in "tuv")
    m = PAPER["mass"]
    v0 = cc.kmh(PAPER["v0_kmh"])

    # Table 2 -> Table 3 (Table 1 inverted), and (7)-(9)
    h1 = cc.Hybrid1.from_coefficients(t, u, v, m=m)
    h2 = h1.equivalent()
    print("Table 3: hybrid parameters from Table 2        crashctl        paper")
    for h in (h1, h2):
        for name, paper in PAPER["table3"][h.name].items():
            print(f"  {h.name} {name:<3}{'':32}{getattr(h, name):>10.6g}{paper:>13g}")
    k12, k22, c2 = h2.k1, h2.k2, h2.c
    print(f"(7)-(9) from hybrid 2: k1 = {k12 * k22 / (k12 + k22):.6g}, k2 = {k22 ** 2 / (k12 + k22):.6g}, "
          f"c = {k22 ** 2 / (k12 + k22) ** 2 * c2:.6g}  (hybrid 1: {h1.k1:.6g}, {h1.k2:.6g}, {h1.c:.6g})")

    # Section 3.4: roots and the closed form
    print(f"roots: beta = {h1.beta:.6g} 1/s, epsilon = {h1.epsilon:.6g} 1/s, omega = {h1.omega:.6g} rad/s "
          f"({h1.pole_case}); numeric poles {np.round(h1.poles(), 4)}")

    # Table 4, model side
    r1, r2 = h1.crash(v0), h2.crash(v0)
    x_closed, _, _ = h1.closed_form(v0, [r1.time_of_max_crush])
    C_paper, tm_paper = PAPER["table4"]["model"]["C"], PAPER["table4"]["model"]["t_m"]
    print(f"Table 4 (model, {PAPER['v0_kmh']:g} km/h): C = {100 * r1.max_crush:.2f} cm (paper {C_paper:g}), "
          f"t_m = {1e3 * r1.time_of_max_crush:.1f} ms (paper {tm_paper:g}); "
          f"closed form (10) at t_m: {100 * x_closed[0]:.2f} cm")
    print(f"hybrid 1 and hybrid 2 crush differ by at most {np.abs(r1.crush - h2.crash(v0, r1.time).crush).max():.2e} m")
    me = r1.metrics
    print(f"energies: dE = {me.energy_absorbed / 1e3:.2f} kJ, e = {me.restitution:.4f}, "
          f"dE' = (1 - e²) dE = {me.energy_dissipated / 1e3:.2f} kJ")

    # Section 2.3: the two-mass example
    example = PAPER["two_mass"]
    tm = cc.TwoMass(**{k: example[k] for k in cc.TwoMass.parameter_names()})
    tr = tm.crash(cc.kmh(example["v0_kmh"]))
    coeffs = ", ".join(f"{c:.7g} (paper {p:.7g})"
                       for c, p in zip(tm.coefficients, example["polynomial"].values()))
    print(f"two-mass s^4 + t s^3 + u s^2 + v s + w: {coeffs}")
    front = cc.crash_metrics(tr.time, tr.output("x1"), tr.output("v1"), tr.output("a1"), v0=tr.v0)
    print(f"Fig. 2: fore-frame m1 peaks at {front.max_crush:.3f} m ({1e3 * front.time_of_max_crush:.1f} ms), "
          f"aft-frame m2 at {tr.max_crush:.3f} m ({1e3 * tr.time_of_max_crush:.1f} ms)")

    # figures
    fig, _ = plotting.plot_kinematics(None, r1, r2, title="Hybrid models at 35 km/h (Figs. 8-10, model side)")
    fig.savefig(out / "paper_kinematics.png", dpi=110, bbox_inches="tight")
    fig, axes = plt.subplots(3, 1, figsize=(7, 10), sharex=True)
    plotting.plot_energy(None, r1, r2, breakdown=0, axes=axes[:2])
    plotting.plot_energy_breakdown(r2, axes[2])
    fig.savefig(out / "paper_energy.png", dpi=110, bbox_inches="tight")
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(tr.time * 1e3, tr.output("x1"), label="x1, fore-frame m1")
    ax.plot(tr.time * 1e3, tr.crush, label="x2, aft-frame m2")
    ax.set(xlabel="time [ms]", ylabel="displacement [m]", title="Two-mass example at 50 km/h (Fig. 2)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(out / "paper_two_mass.png", dpi=110, bbox_inches="tight")
    print(f"figures: {out}")
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
