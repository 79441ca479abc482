"""How close the crash models come to five frontal rigid-barrier tests.

The tests: the built-in NHTSA 10146 (2018 Toyota Camry, 57.09 km/h), the
Camry XV50 pair NHTSA 9692 (39.6 km/h) and 8545 (56.71 km/h), and NHTSA 7504
(2012 Hyundai Accent, 56.2 km/h) and 7751 (2012 Kia Rio, 56.1 km/h), each
prepared as its accessor does (bias removed, CFC 60, t >= 0). Each model
family is fitted to each test with `crashctl.compare` (failures recorded,
not raised): linear (kelvin, hybrid1, two-mass), two-phase
(kelvin+unloading, hybrid1+unloading) and staged or nonlinear loading laws
with unloading (two-stage, three-stage, power-law). The script prints one
markdown table of the errors, model − test in percent of the test, of the
maximum crush C, its time t_m, the rebound velocity v′ and the peak
deceleration, the crush RMSE from impact to separation, and which of the
targets (C 0.5 %, t_m 2 %, v′ 10 %, peak 10 %, crush RMSE 3 mm) each fit
meets; then each test's best model by `compare`'s criterion, and the fits
that failed, with the reason.

Run:  python examples/fidelity.py [--out DIR] [--tests NAME ...] [--models NAME ...]
e.g. ``--tests "NHTSA 7504 Accent" --models kelvin two-mass`` (the table is also written to DIR/fidelity.md; DIR defaults to
$CRASHCTL_EXAMPLES_OUT, else a new temporary folder).
"""

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

#: model families, in the order of the table
LINEAR = ("kelvin", "hybrid1", "two-mass")
TWO_PHASE = ("kelvin+unloading", "hybrid1+unloading")
STAGED = ("two-stage+unloading", "three-stage+unloading", "power-law+unloading")
MODELS = LINEAR + TWO_PHASE + STAGED

#: targets: metric key -> (label, bound); |error| <= bound meets it
TARGETS = {"max_crush": ("C", 0.5), "time_of_max_crush": ("t_m", 2.0),
           "rebound_velocity": ("v′", 10.0), "peak_deceleration": ("peak", 10.0)}
#: crush RMSE over contact target [mm]
RMSE_TARGET_MM = 3.0


def tests():
    """The five tests by name, each a zero-argument loader of its prepared pulse."""
    import crashctl as cc
    from crashctl.datasets import frontal

    return {"NHTSA 10146 Camry": cc.datasets.nhtsa_10146,
            "NHTSA 9692 Camry": cc.datasets.camry_9692,
            "NHTSA 8545 Camry": cc.datasets.camry_8545,
            "NHTSA 7504 Accent": frontal.accent_7504,
            "NHTSA 7751 Rio": frontal.rio_7751}


def output_folder(arg):
    folder = arg or os.environ.get("CRASHCTL_EXAMPLES_OUT") or tempfile.mkdtemp(prefix="crashctl-fidelity-")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def fidelity_row(result):
    """The errors of one fit: percent for each target metric, crush RMSE [mm], targets met."""
    errors = {key: result.metrics[key]["error_percent"] for key in TARGETS}
    rmse_mm = 1e3 * result.contact_statistics.rmse
    met = [label for key, (label, bound) in TARGETS.items() if abs(errors[key]) <= bound]
    if rmse_mm <= RMSE_TARGET_MM:
        met.append("RMSE")
    return {"errors": errors, "rmse_mm": rmse_mm, "met": met}


def evaluate(test_names=None, models=MODELS):
    """Fit `models` to each test; {test: (pulse, Comparison, seconds)}."""
    import crashctl as cc

    loaders = tests()
    out = {}
    for name in test_names or loaders:
        pulse = loaders[name]()
        start = time.perf_counter()
        with warnings.catch_warnings():
            # an ODE law's trial parameters can overflow during the search;
            # the optimiser rejects those points, so the warnings say nothing
            warnings.simplefilter("ignore", RuntimeWarning)
            comparison = cc.compare(pulse, models=models, failures="record")
        out[name] = (pulse, comparison, time.perf_counter() - start)
    return out


def _pct(x):
    return f"{x:+.1f} %" if x == x else "n/a"


def markdown(evaluated, models=MODELS):
    """The table of every fit, the best model per test and the failures, as markdown text."""
    lines = ["| test | model | C | t_m | v′ | peak decel. | crush RMSE [mm] | targets met |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    best, failed = [], []
    for test, (pulse, comparison, _) in evaluated.items():
        fitted = {r.name: r for r in comparison.results}
        reasons = {f.name: f.reason for f in comparison.failures}
        for model in models:
            if model in fitted:
                row = fidelity_row(fitted[model])
                e = row["errors"]
                lines.append(f"| {test} | {model} | {_pct(e['max_crush'])} | "
                             f"{_pct(e['time_of_max_crush'])} | {_pct(e['rebound_velocity'])} | "
                             f"{_pct(e['peak_deceleration'])} | {row['rmse_mm']:.2f} | "
                             f"{', '.join(row['met']) or '—'} |")
            else:
                lines.append(f"| {test} | {model} | failed | | | | | |")
                failed.append(f"- {test}, {model}: {reasons.get(model, 'not fitted')}")
        b = comparison.best
        if b is not None:
            row = fidelity_row(b)
            best.append(f"- {test}: **{b.name}** (crush RMSE {row['rmse_mm']:.2f} mm; "
                        f"targets met: {', '.join(row['met']) or 'none'})")
    targets = ", ".join(f"{label} {bound:g} %" for label, bound in TARGETS.values())
    text = ["Errors are model − test, in percent of the test; crush RMSE from impact to the "
            f"test's separation. Targets: {targets}, crush RMSE {RMSE_TARGET_MM:g} mm.", "",
            *lines, "", "Best model per test (`crashctl.compare`, BIC over contact):", "", *best]
    if failed:
        text += ["", "Fits that failed:", "", *failed]
    return "\n".join(text) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="folder for fidelity.md")
    ap.add_argument("--tests", nargs="+", help="tests to fit (default: all five)")
    ap.add_argument("--models", nargs="+", default=list(MODELS), help="models to fit")
    args = ap.parse_args(argv)
    out = output_folder(args.out)
    names = tests()
    for t in args.tests or ():
        if t not in names:
            ap.error(f"unknown test {t!r}; expected one of {', '.join(map(repr, names))}")

    evaluated = evaluate(args.tests, tuple(args.models))
    for test, (pulse, comparison, seconds) in evaluated.items():
        m = pulse.metrics
        print(f"{test}: v0 = {pulse.v0 * 3.6:.2f} km/h, {pulse.mass:g} kg; C = {m.max_crush:.4f} m "
              f"at {1e3 * m.time_of_max_crush:.2f} ms, v′ = {m.rebound_velocity:.3f} m/s, "
              f"peak {m.peak_deceleration_g:.1f} g; {len(comparison.results)} fits in {seconds:.1f} s")
    print()
    text = markdown(evaluated, tuple(args.models))
    print(text)
    (out / "fidelity.md").write_text(text, encoding="utf-8")
    print(f"table: {out / 'fidelity.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
