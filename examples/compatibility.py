"""Crash compatibility: the Camry of NHTSA test 10146 against a heavier, stiffer partner.

A two-phase Kelvin model is fitted to the built-in test (a 1719 kg Toyota
Camry into a rigid barrier at 57.09 km/h); its unloading stiffness k_u is
kept and its permanent crush left to force continuity, so the model holds
at whatever crush a collision gives it (the fitted x_p belongs to the
test's own crush). The partner is the same structure scaled by λ = 1.5 in
mass, stiffness, damping and unloading stiffness: a vehicle designed to
pass the same barrier test (frontal stiffness grows with mass, so that
ω = sqrt(k/m) and the barrier pulse stay the same). Its barrier crash is
the Camry's, crush for crush, so whatever differs between the two in a
collision is compatibility alone.

The script collides them head on at several closing speeds (each vehicle at
half of it), prints how crush, deceleration, velocity change and crush
energy split, and maps two ratios apart: a heavier partner of the same
stiffness (the lighter car sees the higher deceleration; the energy splits
evenly) and a stiffer partner of the same mass (the stiffer car absorbs
less of the energy; the decelerations are equal), over a grid of both
with `crashctl.collision.collision_metrics`.

Run:  python examples/compatibility.py [--out DIR] [--show]
(figures go to DIR, else $CRASHCTL_EXAMPLES_OUT, else a new temporary folder).
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

#: the partner's scale: mass, stiffness, damping and unloading stiffness times 1.5
SCALE = 1.5
#: closing speeds [km/h], each vehicle driving at half
CLOSING_KMH = (40.0, 60.0, 80.0, 100.0)


def output_folder(arg):
    folder = (arg or os.environ.get("CRASHCTL_EXAMPLES_OUT")
              or tempfile.mkdtemp(prefix="crashctl-compat-"))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def scaled(car, factor):
    """The same structure in a car `factor` times as heavy, with the same barrier pulse."""
    import crashctl as cc

    law = car.loading
    return cc.TwoPhase(law.replace(k=factor * law.k, c=factor * law.c, m=factor * law.m),
                       k_u=factor * car.k_u)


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
    from crashctl.collision import RIGID_BARRIER, collide, collision_metrics

    out = output_folder(args.out)
    g = cc.ms2_to_g
    test = cc.datasets.nhtsa_10146()
    fitted = cc.fit("kelvin+unloading", test).model
    camry = cc.TwoPhase(fitted.loading, k_u=fitted.k_u)
    partner = scaled(camry, SCALE)
    v_test = test.v0
    print(f"fitted: {fitted!r}")
    print(f"Camry:   {camry!r}\npartner: {partner!r}")
    for name, car in (("Camry", camry), ("partner", partner)):
        r = collide(car, RIGID_BARRIER, v_test)
        print(f"  {name:8s} into a rigid barrier at {cc.to_kmh(v_test):.2f} km/h: "
              f"C = {r.max_crush:.3f} m, peak {g(r.peak_deceleration):.1f} g, "
              f"e = {r.restitution:.3f}")

    # -- head on at several closing speeds ------------------------------------------------
    print(f"\nhead on, each at half the closing speed (partner {SCALE:g} x the Camry's mass "
          "and stiffness):")
    print(" closing  mutual C  Camry C  partner C  Camry g  partner g  Camry ΔV  partner ΔV"
          "  Camry E   Camry EBS  partner EBS      e")
    runs = {}
    for kmh in CLOSING_KMH:
        v = cc.kmh(kmh / 2)
        r = collide(camry, partner, v, v)
        runs[kmh] = r
        print(f" {kmh:5.0f}    {r.max_mutual_crush:7.3f}  {r.a.max_crush:7.3f}  "
              f"{r.b.max_crush:8.3f}"
              f"  {g(r.a.peak_deceleration):7.1f}  {g(r.b.peak_deceleration):8.1f}"
              f"  {cc.to_kmh(r.a.delta_v):6.1f}    {cc.to_kmh(r.b.delta_v):6.1f}"
              f"   {100 * r.a.absorbed_energy / r.energy_absorbed:5.1f} %"
              f"  {cc.to_kmh(r.a.ebs):6.1f}     {cc.to_kmh(r.b.ebs):6.1f}     {r.restitution:.3f}")
    r = runs[CLOSING_KMH[1]]
    print(f"the lighter Camry takes {r.a.absorbed_energy / r.b.absorbed_energy:.2f} x the "
          f"partner's energy and {r.a.peak_deceleration / r.b.peak_deceleration:.2f} x its "
          f"deceleration (one contact force: on 1/{SCALE:g} of the mass, {SCALE:g} x the "
          f"deceleration; through 1/{SCALE:g} of the stiffness, {SCALE:g} x the crush energy)")

    # -- mass and stiffness apart ------------------------------------------------------------
    heavier = cc.TwoPhase(camry.loading.replace(m=SCALE * camry.loading.m), k_u=camry.k_u)
    stiffer = cc.TwoPhase(camry.loading.replace(k=SCALE * camry.loading.k), k_u=SCALE * camry.k_u)
    v = cc.kmh(CLOSING_KMH[1] / 2)
    print(f"\nat {CLOSING_KMH[1]:.0f} km/h closing, one ratio at a time:")
    for label, other in (("heavier, same stiffness", heavier), ("stiffer, same mass", stiffer),
                         ("heavier and stiffer", partner)):
        r = collide(camry, other, v, v)
        print(f"  {label:24s}: Camry takes {100 * r.a.absorbed_energy / r.energy_absorbed:5.1f} % "
              f"of ΔE = {r.energy_absorbed / 1e3:.1f} kJ, decelerations "
              f"{g(r.a.peak_deceleration):.1f} / {g(r.b.peak_deceleration):.1f} g, "
              f"ΔV {cc.to_kmh(r.a.delta_v):.1f} / "
              f"{cc.to_kmh(r.b.delta_v):.1f} km/h")

    # a map of both ratios; up to common velocity a two-phase car loads along its
    # (here nearly undamped) Kelvin law, so the linear law gives the split at once
    law = camry.loading
    mass_ratio = np.linspace(0.5, 2.5, 81)
    stiffness_ratio = np.linspace(0.5, 2.5, 81)
    Mr, Kr = np.meshgrid(mass_ratio, stiffness_ratio)
    start = time.perf_counter()
    grid = collision_metrics(law, law, v, v, b_params=dict(m=law.m * Mr, k=law.k * Kr,
                                                           c=law.c * Kr))
    elapsed = time.perf_counter() - start
    print(f"\n{Mr.size} partners (mass x stiffness ratios 0.5-2.5) in {elapsed * 1e3:.0f} ms with "
          "collision_metrics")
    share = grid.a.absorbed_energy / grid.energy_absorbed
    decel = grid.a.peak_deceleration / grid.b.peak_deceleration

    # -- figures --------------------------------------------------------------------------------
    r = runs[CLOSING_KMH[1]]
    t_ms = 1e3 * r.time
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    for vehicle, label, style in ((r.a, "Camry", "-"), (r.b, f"partner ({SCALE:g} x)", "--")):
        axes[0, 0].plot(t_ms, vehicle.crush, style, label=label)
        axes[0, 1].plot(t_ms, cc.to_kmh(vehicle.velocity), style, label=label)
        axes[1, 0].plot(t_ms, -cc.ms2_to_g(vehicle.acceleration), style, label=label)
        axes[1, 1].plot(t_ms, vehicle.structure_energy / 1e3, style, label=f"{label}: structure")
    axes[0, 0].plot(t_ms, r.crush, ":", color="k", label="mutual crush")
    axes[1, 1].plot(t_ms, r.total_kinetic_energy / 1e3, ":", color="k", label="kinetic (both)")
    for i, ax in enumerate(axes.flat):
        for event, name, dash in ((r.time_of_common_velocity, "common velocity", "-"),
                                  (r.separation_time, "separation", "-.")):
            ax.axvline(1e3 * event, color="0.6", lw=0.8, ls=dash, label=name if i == 0 else None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    axes[0, 0].set(ylabel="crush [m]")
    axes[0, 1].set(ylabel="velocity toward the other [km/h]")
    axes[1, 0].set(ylabel="deceleration [g]", xlabel="time [ms]")
    axes[1, 1].set(ylabel="energy [kJ]", xlabel="time [ms]")
    fig.suptitle(f"Camry (NHTSA 10146 fit) head on with the same structure scaled {SCALE:g} x, "
                 f"{CLOSING_KMH[1]:.0f} km/h closing", fontsize="medium")
    fig.tight_layout()
    fig.savefig(out / "compatibility_collision.png", dpi=110, bbox_inches="tight")

    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    cs = axes[0].contour(Mr, Kr, 100 * share, levels=np.arange(20, 85, 5), colors="tab:blue")
    axes[0].clabel(cs, fmt="%.0f %%", fontsize="small")
    axes[0].set(title="Camry's share of the crush energy ΔE")
    cs = axes[1].contour(Mr, Kr, decel, levels=[0.6, 0.75, 1.0, 1.25, 1.5, 2.0],
                         colors="tab:red")
    axes[1].clabel(cs, fmt="%.3g", fontsize="small")
    axes[1].set(title="peak deceleration, Camry / partner")
    for ax in axes:
        ax.plot([1, SCALE], [1, SCALE], "k*--", ms=10, label="the same structure, scaled")
        ax.set(xlabel="partner mass / Camry mass", ylabel="partner stiffness / Camry stiffness")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize="small")
    fig.suptitle(f"What the partner's mass and stiffness do at {CLOSING_KMH[1]:.0f} km/h closing "
                 "(loading law of the fit)", fontsize="medium")
    fig.tight_layout()
    fig.savefig(out / "compatibility_ratios.png", dpi=110, bbox_inches="tight")
    print(f"figures: {out}")
    if args.show:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
