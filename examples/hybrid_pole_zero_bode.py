"""The two hybrid models as python-control systems: poles, zeros, Bode plot, equivalence.

A crashctl model returns plain python-control objects: ``model.tf()`` is the
transfer function from a force on the mass [N] to the crush [m], ``model.ss()``
a state-space model with physical states. Hybrid 1 (k1 parallel to k2-c) and
hybrid 2 (k2 in series with k1||c) related by the paper's (7)-(9) have
different structures and state spaces but one transfer function,
G(s) = (1/m)(s - t)/(s³ - t s² + u s - v), so their poles, zeros, frequency
responses and crash responses coincide. The crash at v0 is the impulse
response of m·v0·G(s).

The hybrids are those of the seed paper (its Table 2 coefficients, m = 873 kg)
and the hybrid 1 fitted to NHTSA test 10146.

Run:  python examples/hybrid_pole_zero_bode.py [--out DIR] [--show]
(figures go to DIR, else $CRASHCTL_EXAMPLES_OUT, else a new temporary folder).
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

import matplotlib


def output_folder(arg):
    folder = arg or os.environ.get("CRASHCTL_EXAMPLES_OUT") or tempfile.mkdtemp(prefix="crashctl-pz-")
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
    import control as ct
    import matplotlib.pyplot as plt
    import numpy as np

    import crashctl as cc
    from crashctl import plotting

    out = output_folder(args.out)

    # the seed paper's hybrids (Table 2 -> Table 3) and one fitted to a real test
    paper_h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    test = cc.datasets.nhtsa_10146()
    fitted_h1 = cc.fit("hybrid1", test).model

    for label, h1, v0 in (("paper (Table 2)", paper_h1, cc.kmh(35.0)),
                          ("NHTSA 10146 fit", fitted_h1, test.v0)):
        h2 = h1.equivalent()
        G1, G2 = h1.tf(), h2.tf()
        print(f"== {label}: {h1!r}\n   equivalent {h2!r}")
        print(G1)
        # the same transfer function: compare normalised coefficients
        n1, d1 = G1.num[0][0] / G1.den[0][0][0], G1.den[0][0] / G1.den[0][0][0]
        n2, d2 = G2.num[0][0] / G2.den[0][0][0], G2.den[0][0] / G2.den[0][0][0]
        print(f"   |num1 - num2| / |num1| = {np.abs(n1 - n2).max() / np.abs(n1).max():.1e}, "
              f"|den1 - den2| / |den1| = {np.abs(d1 - d2).max() / np.abs(d1).max():.1e}")
        print(f"   poles  {np.round(ct.poles(G1), 4)}  ({h1.pole_case})")
        print(f"   zeros  {np.round(ct.zeros(G1), 4)}  (s = t = -k2/c of hybrid 1)")
        wn, zeta, _ = ct.damp(G1, doprint=False)
        print("   natural frequencies [rad/s] " + ", ".join(f"{w:.3f}" for w in wn)
              + "; damping ratios " + ", ".join(f"{z:.3f}" for z in zeta))
        print(f"   static compliance G(0) = {ct.dcgain(G1):.4e} m/N: 1/k1 of hybrid 1 = {1 / h1.k1:.4e}, "
              f"1/k1 + 1/k2 of hybrid 2 = {1 / h2.k1 + 1 / h2.k2:.4e}")
        # different physical states, same input-output behaviour
        S1, S2 = h1.ss(), h2.ss()
        print(f"   states: hybrid 1 {S1.state_labels}, hybrid 2 {S2.state_labels}")
        w = np.logspace(-1, 3, 200)
        F1, F2 = ct.frequency_response(G1, w), ct.frequency_response(G2, w)
        print(f"   max |G1(jw) - G2(jw)| / |G1(jw)| over 0.1-1000 rad/s: "
              f"{np.max(np.abs(F1.complex - F2.complex) / np.abs(F1.complex)):.1e}")
        # the crash at v0 is the impulse response to a momentum m v0
        t = np.linspace(0.0, 0.3, 601)
        imp = ct.impulse_response(h1.m * v0 * G1, t)
        crash = h1.crash(v0, t)
        print(f"   crash at {cc.to_kmh(v0):.4g} km/h: C = {crash.max_crush:.4f} m at "
              f"{1e3 * crash.time_of_max_crush:.1f} ms; max |impulse response - crash| = "
              f"{np.abs(imp.outputs - crash.crush).max():.1e} m")

    h1, h2 = paper_h1, paper_h1.equivalent()
    # python-control's own plots of the plain systems ...
    cplt = ct.pole_zero_plot([h1.tf(), h2.tf()], title="Hybrid 1 and hybrid 2 (paper): pole-zero map")
    cplt.figure.savefig(out / "pole_zero_ct.png", dpi=110, bbox_inches="tight")
    cplt = ct.bode_plot([h1.tf(), h2.tf()], title="Hybrid 1 and hybrid 2 (paper): Bode plot")
    cplt.figure.savefig(out / "bode_ct.png", dpi=110, bbox_inches="tight")
    # ... and crashctl's helpers, paper and fitted hybrids together
    fig, _ = plotting.plot_pole_zero(h1, h2, fitted_h1, fitted_h1.equivalent(),
                                     labels=["paper hybrid1", "paper hybrid2", "10146 hybrid1",
                                             "10146 hybrid2"])
    fig.savefig(out / "pole_zero.png", dpi=110, bbox_inches="tight")
    fig, _ = plotting.plot_bode(h1, h2, fitted_h1, fitted_h1.equivalent(),
                                labels=["paper hybrid1", "paper hybrid2", "10146 hybrid1",
                                        "10146 hybrid2"])
    fig.savefig(out / "bode.png", dpi=110, bbox_inches="tight")
    print(f"figures: {out}")
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
