"""The models against five frontal rigid-barrier tests (examples/fidelity.py).

The fits are made once for the module, by the example's own `evaluate`, so
that what is checked here is what the script prints. The figures asserted
are the ones the script's table gives for crashctl 0.1.0; the tolerances say
how far a figure may move before it is a change to explain, not noise.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import crashctl as cc
from crashctl.datasets import frontal

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fidelity.py"


def _example():
    spec = importlib.util.spec_from_file_location("fidelity_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fidelity():
    return _example()


@pytest.fixture(scope="module")
def evaluated(fidelity):
    return fidelity.evaluate()


# ---- the shipped data -------------------------------------------------------

@pytest.mark.parametrize("loader, test, v0_kmh, mass, delta_v_kmh", [
    (frontal.accent_7504, "7504", 56.2, 1330.0, 58.08),
    (frontal.rio_7751, "7751", 56.1, 1377.0, 57.78),
])
def test_frontal_dataset_as_recorded(loader, test, v0_kmh, mass, delta_v_kmh):
    raw = loader(prepared=False)
    assert len(raw.time) == 3200
    assert raw.time[0] == pytest.approx(-0.02, abs=1e-12)
    assert raw.time[-1] == pytest.approx(0.2999, abs=1e-12)
    assert raw.dt == pytest.approx(1e-4, rel=1e-9)
    assert raw.v0 == pytest.approx(cc.kmh(v0_kmh), rel=1e-12)
    assert raw.mass == mass
    assert raw.channel.filter_class is None
    assert (raw.channel.code, raw.channel.axis, raw.channel.test) == ("094", "XG", test)
    # the source's own check of the conversion: trapezoidal delta-V over t >= 0
    # to 0.01 km/h, which a dropped or repeated sample would break
    t, a = raw.time[raw.time >= 0], raw.acceleration[raw.time >= 0]
    dv = -np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(t)) * 3.6
    assert dv == pytest.approx(delta_v_kmh, abs=0.005)
    # frontal pulse in SAE J211 X: negative while the car is stopped
    assert raw.acceleration[(raw.time > 0.01) & (raw.time < 0.05)].mean() < -100.0


@pytest.mark.parametrize("loader, v0_kmh, mass", [
    (frontal.accent_7504, 56.2, 1330.0), (frontal.rio_7751, 56.1, 1377.0)])
def test_frontal_dataset_prepared(loader, v0_kmh, mass):
    pulse = loader()
    assert pulse.is_prepared and pulse.channel.filter_class == 60.0
    assert len(pulse.time) == 3000 and pulse.time[0] == 0.0
    assert (pulse.v0, pulse.mass) == (pytest.approx(cc.kmh(v0_kmh)), mass)
    assert loader(cfc=180).channel.filter_class == 180.0


def test_frontal_folder_has_its_provenance():
    text = frontal.path().joinpath("README.md").read_text(encoding="utf-8")
    for fact in ("7504", "7751", "Ryvexuz/crash-sim", "f3826a048d2f926e6dee9ee69e9b3290ad77e1be",
                 "not the original NHTSA downloads", "m/s²", "2800 Hz", "unfiltered"):
        assert fact in text


# ---- the fits ---------------------------------------------------------------

#: the tests, in the order of the table
TESTS = ("NHTSA 10146 Camry", "NHTSA 9692 Camry", "NHTSA 8545 Camry", "NHTSA 7504 Accent",
         "NHTSA 7751 Rio")

#: kelvin+unloading per test: C, t_m, v′, peak errors [%] and crush RMSE over contact [mm]
KELVIN_UNLOADING = {"NHTSA 10146 Camry": (0.3, 2.3, 3.2, -29.4, 3.25),
                    "NHTSA 9692 Camry": (0.3, -0.2, 3.1, -28.1, 2.45),
                    "NHTSA 8545 Camry": (0.2, -2.6, -3.9, -16.7, 1.47),
                    "NHTSA 7504 Accent": (0.3, -6.2, -306.4, -25.8, 2.88),
                    "NHTSA 7751 Rio": (0.1, -4.4, -7.8, -33.4, 1.85)}


def test_every_model_fits_every_test(evaluated, fidelity):
    assert list(evaluated) == list(TESTS)
    for test, (_, comparison, _) in evaluated.items():
        assert [f.name for f in comparison.failures] == [], (test, comparison.failures)
        assert sorted(r.name for r in comparison.results) == sorted(fidelity.MODELS)


def test_best_model_per_test(evaluated, fidelity):
    # a staged or nonlinear law wins every test, and meets the crush targets:
    # C within 0.5 %, RMSE 3 mm; which of the three wins is within the spread
    # of their fits (0.1-0.2 mm of RMSE apart), so it is not pinned here
    for test, (_, comparison, _) in evaluated.items():
        best = comparison.best
        assert best.name in fidelity.STAGED, (test, best.name)
        row = fidelity.fidelity_row(best)
        assert abs(row["errors"]["max_crush"]) <= 0.5, test
        assert row["rmse_mm"] <= 3.0, test
        assert {"C", "RMSE"} <= set(row["met"]), test


def test_two_phase_kelvin_figures(evaluated, fidelity):
    # 0.15 % and 0.05 mm: the table's rounding and the optimiser's spread, no more
    for test, expected in KELVIN_UNLOADING.items():
        row = fidelity.fidelity_row(evaluated[test][1]["kelvin+unloading"])
        got = [row["errors"][k] for k in fidelity.TARGETS] + [row["rmse_mm"]]
        for name, g, e in zip(("C", "t_m", "v′", "peak", "RMSE"), got, expected):
            assert g == pytest.approx(e, abs=0.15 if name != "RMSE" else 0.05), (test, name)


def test_linear_models_miss_the_timing(evaluated, fidelity):
    # the single-phase linear laws are late on every test: t_m more than 2 % late
    for test, (_, comparison, _) in evaluated.items():
        for model in fidelity.LINEAR:
            row = fidelity.fidelity_row(comparison[model])
            assert row["errors"]["time_of_max_crush"] > 2.0, (test, model)
            assert "t_m" not in row["met"]


def test_markdown_table(evaluated, fidelity):
    text = fidelity.markdown(evaluated)
    rows = [line for line in text.splitlines() if line.startswith("| NHTSA")]
    assert len(rows) == len(TESTS) * len(fidelity.MODELS)
    for test, (_, comparison, _) in evaluated.items():
        assert f"- {test}: **{comparison.best.name}**" in text
    assert all(not math.isnan(float(c.strip().rstrip(" %")))
               for r in rows for c in r.split("|")[3:7] if c.strip() != "failed")


def test_script_writes_its_table(fidelity, tmp_path, capsys):
    assert fidelity.main(["--out", str(tmp_path), "--tests", "NHTSA 7751 Rio",
                          "--models", "kelvin", "two-mass"]) == 0
    out = capsys.readouterr().out
    table = (tmp_path / "fidelity.md").read_text(encoding="utf-8")
    assert "| NHTSA 7751 Rio | two-mass |" in table and table in out


# ---- the README's section ---------------------------------------------------

README = Path(__file__).resolve().parents[1] / "README.md"


def _section():
    text = README.read_text(encoding="utf-8")
    return text.split("## Staged and nonlinear loading laws, on five tests", 1)[1].split("\n## ", 1)[0]


def _cells(line):
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_readme_table_is_what_the_script_computes(evaluated, fidelity):
    # each figure within the table's rounding and the optimisers' spread (as above)
    readme = [_cells(line) for line in _section().splitlines() if line.startswith("| NHTSA")]
    computed = [_cells(line) for line in fidelity.markdown(evaluated).splitlines()
                if line.startswith("| NHTSA")]
    assert [r[:2] for r in readme] == [c[:2] for c in computed]
    for r, c in zip(readme, computed):
        for col, (a, b) in enumerate(zip(r[2:7], c[2:7])):
            tol = 0.05 if col == 4 else 0.15
            assert float(a.rstrip(" %")) == pytest.approx(float(b.rstrip(" %")), abs=tol), (r, c)
    flat = " ".join(_section().split())
    for test, (_, comparison, _) in evaluated.items():
        best = comparison.best
        code = test.split()[1]
        rmse = f"{1e3 * best.contact_statistics.rmse:.2f} mm"
        assert f"{code} ({rmse})" in flat and f"{best.name} on" in flat, (test, best.name, rmse)


def test_readme_reasons_for_the_misses(evaluated):
    flat = " ".join(_section().split())
    # the falling force: peak long before t_m, little of it left at t_m
    lead, left = [], []
    for test in ("NHTSA 8545 Camry", "NHTSA 7504 Accent", "NHTSA 7751 Rio"):
        kin = evaluated[test][1].best.test
        m = kin.metrics
        lead.append(1e3 * (m.time_of_max_crush - m.time_of_peak_deceleration))
        i = np.searchsorted(kin.time, m.time_of_max_crush)
        left.append(100 * -kin.acceleration[i] / m.peak_deceleration)
    assert f"peaks {min(lead):.0f}–{max(lead):.0f} ms before t_m" in flat
    assert f"fallen to {min(left):.0f}–{max(left):.0f} % of its peak" in flat
    # the swings about the best staged fit up to t_m
    rms = []
    for test, (_, comparison, _) in evaluated.items():
        r = comparison["three-stage+unloading"]
        kin = r.test
        inside = kin.time <= kin.metrics.time_of_max_crush
        model = r.model.crash(kin.v0, t=kin.time).acceleration
        rms.append(np.sqrt(np.mean((kin.acceleration - model)[inside] ** 2)) / cc.G0)
    assert f"misses it by {min(rms):.1f}–{max(rms):.1f} g RMS" in flat, rms
    # the Accent's soft unloading spring
    accent = evaluated["NHTSA 7504 Accent"][1]["kelvin+unloading"]
    model, test = accent.model, accent.test.metrics
    response = model.crash(accent.test.v0)
    mantissa, exponent = f"{model.k_u:.1e}".split("e+0")
    assert f"k_u = {mantissa}·10{'⁰¹²³⁴⁵⁶⁷⁸⁹'[int(exponent)]} N/m about x_p = {model.x_p:.3f} m" in flat
    assert (f"separate at {1e3 * response.separation_time:.0f} ms instead of "
            f"{1e3 * test.separation_time:.0f} ms, rebounding at "
            f"{abs(response.rebound_velocity):.1f} m/s against the test's "
            f"{abs(test.rebound_velocity):.2f} m/s") in flat
    assert (f"unloading phase is short "
            f"({1e3 * (test.separation_time - test.time_of_max_crush):.1f} ms, "
            f"e = {test.restitution:.3f})") in flat
