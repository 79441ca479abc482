"""The ``crashctl`` command, end to end: through ``crashctl.cli.main`` and once as a process."""

import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import crashctl as cc
from crashctl import cli, plotting, report
from crashctl.cli import main
from crashctl.paper import PAPER
from model_cases import CASES, V0, example


def run(*argv):
    """Run the command in-process; returns (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    status = main([str(a) for a in argv], stdout=out, stderr=err)
    return status, out.getvalue(), err.getvalue()


def assert_one_line_error(status, out, err, *fragments):
    assert status == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("crashctl: error: ")
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0]


def close(a, b, rel=1e-9):
    # JSON writes a value that does not exist (NaN) as null
    a, b = (None if isinstance(x, float) and math.isnan(x) else x for x in (a, b))
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


@pytest.fixture(scope="module")
def builtin_comparison():
    return cc.compare(cc.datasets.nhtsa_10146(), models=report.DEFAULT_MODELS)


@pytest.fixture(scope="module")
def built_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report") / "crashctl-report"
    status, out, err = run("report", "--out", folder)
    return folder, status, out, err


# ---------------------------------------------------------------------------
# report

def test_report_writes_the_folder(built_report):
    folder, status, out, err = built_report
    assert status == 0
    assert Path(out.strip()) == folder.resolve()
    assert sorted(p.name for p in folder.iterdir()) == sorted([*report.DATA_FILES, *report.FIGURES])
    for name in report.FIGURES:
        assert (folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # progress on stderr, one prefixed line per step
    lines = err.strip().splitlines()
    assert all(line.startswith("crashctl: ") for line in lines)
    assert any(f"fitted {len(report.DEFAULT_MODELS)} models" in line for line in lines)
    assert not any("error" in line for line in lines)
    # nothing left beside it
    assert sorted(p.name for p in folder.parent.iterdir()) == ["crashctl-report"]


def test_report_results_agree_with_compare(built_report, builtin_comparison):
    folder = built_report[0]
    data = json.loads((folder / "results.json").read_text())
    assert {"crashctl_version", "command", "test", "options", "ranking", "best", "models",
            "figures"} <= set(data)
    assert data["crashctl_version"] == cc.__version__
    assert data["command"] == f"crashctl report --out {folder}"
    assert data["ranking"] == [r.model.name for r in builtin_comparison]
    assert data["best"] == builtin_comparison.best.model.name
    assert list(data["models"]) == data["ranking"]
    assert data["figures"] == list(report.FIGURES)
    test = builtin_comparison.best.test
    for key, value in test.metrics.as_dict().items():
        assert close(data["test"]["metrics"][key], value), key
    assert data["test"]["channel"]["code"] == "093"
    assert data["test"]["channel"]["filter_class"] == 60.0
    assert data["test"]["v0_kmh"] == pytest.approx(57.09)
    for rank, r in enumerate(builtin_comparison, 1):
        entry = data["models"][r.model.name]
        assert entry["rank"] == rank
        assert entry["model"] == r.model.name
        for k, v in r.parameters.items():
            assert close(entry["parameters"][k], v), (r.model.name, k)
        for k, v in r.standard_errors.items():
            assert close(entry["standard_errors"][k], v, rel=1e-6), (r.model.name, k)
        for k, v in r.statistics.as_dict().items():
            assert close(entry["statistics"][k], v), (r.model.name, k)
        for k, row in r.metrics.items():
            assert close(entry["metrics"]["test"][k], row["test"])
            assert close(entry["metrics"]["model"][k], row["model"])
        if r.coefficients is None:
            assert entry["coefficients"] is None
        else:
            np.testing.assert_allclose(entry["coefficients"], r.coefficients, rtol=1e-9)
        if isinstance(r.model, cc.CrashModel):
            np.testing.assert_allclose(np.array(entry["poles"]) @ [1, 1j], r.model.poles(),
                                       rtol=1e-9)
            assert entry["pole_case"] == r.model.pole_case
        else:  # a two-phase model is not a linear system
            assert "poles" not in entry
    h1 = data["models"]["hybrid1"]["equivalent_hybrids"]
    h2 = data["models"]["hybrid2"]["equivalent_hybrids"]
    for name in ("hybrid1", "hybrid2"):
        for k in ("k1", "k2", "c"):
            assert h1[name][k] == pytest.approx(h2[name][k], rel=1e-4)


def test_report_summary_holds_the_tables(built_report, builtin_comparison):
    text = (built_report[0] / "summary.md").read_text()
    assert text.startswith("# Crash-model report: 10146-093")
    for heading in ("## Test", "## Ranking", "## Models", "## Figures"):
        assert heading in text
    best = builtin_comparison.best
    assert (f"| 1 | {best.model.name} | {best.contact_statistics.p} | 0.0 | "
            f"{best.statistics.rmse * 1e3:.2f} |") in text
    second = builtin_comparison.results[1]
    assert (f"| 2 | {second.model.name} | {second.contact_statistics.p} | "
            f"{builtin_comparison.deltas[1]:.1f} |") in text
    assert report.DEFAULT_MODELS == ("spring-mass", "kelvin", "maxwell", "hybrid1", "hybrid2",
                                     "two-mass", "burgers", "kelvin+unloading",
                                     "hybrid1+unloading", "hybrid2+unloading",
                                     "two-stage+unloading", "three-stage+unloading",
                                     "power-law+unloading")
    for r in builtin_comparison:
        assert f"`{r.model!r}`" in text
    assert f"| maximum dynamic crush C | {best.test.max_crush:.4g} | m |" in text
    for name in report.FIGURES:
        assert f"]({name})" in text


def test_report_replaces_an_old_report_only_when_complete(tmp_path, monkeypatch):
    folder = tmp_path / "r"
    status, out, err = run("report", "--out", folder, "--no-figures", "-q", "--models", "kelvin")
    assert status == 0 and err == ""
    (folder / "stale.txt").write_text("from an old report")

    def broken(*args, **kwargs):
        raise ValueError("the Bode plot broke")

    # a failure midway leaves the old report as it was and nothing half-written
    monkeypatch.setattr(plotting, "plot_bode", broken)
    status, out, err = run("report", "--out", folder, "-q", "--models", "kelvin,hybrid1")
    assert_one_line_error(status, out, err, "the Bode plot broke")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    assert (folder / "stale.txt").exists()
    assert json.loads((folder / "results.json").read_text())["ranking"] == ["kelvin"]
    monkeypatch.undo()
    # a successful run replaces the report (a file of the user's in it is kept)
    status, out, err = run("report", "--out", folder, "-q", "--models", "kelvin,hybrid1")
    assert status == 0
    assert (folder / "stale.txt").read_text() == "from an old report"
    assert set(json.loads((folder / "results.json").read_text())["ranking"]) == {"kelvin", "hybrid1"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_report_failing_figure_leaves_no_folder(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device", "energy.png")

    monkeypatch.setattr(plotting, "plot_energy", broken)
    status, out, err = run("report", "--out", tmp_path / "new" / "report", "--models", "kelvin")
    assert status == 2 and out == ""
    lines = err.strip().splitlines()
    assert lines[-1] == "crashctl: error: energy.png: No space left on device"
    assert sum("error" in line for line in lines) == 1 and "Traceback" not in err
    assert list((tmp_path / "new").iterdir()) == []


def test_report_refuses_to_replace_other_folders(tmp_path):
    (tmp_path / "mine.txt").write_text("precious")
    status, out, err = run("report", "--out", tmp_path, "-q")
    assert_one_line_error(status, out, err, "is not a crashctl report", "with --force")
    assert (tmp_path / "mine.txt").read_text() == "precious"
    # forced, the report goes into the folder and the user's file stays
    status, out, err = run("report", "--out", tmp_path, "-q", "--force", "--no-figures",
                           "--models", "kelvin")
    assert status == 0, err
    assert (tmp_path / "mine.txt").read_text() == "precious"
    assert json.loads((tmp_path / "results.json").read_text())["ranking"] == ["kelvin"]
    target = tmp_path / "file"
    target.write_text("x")
    assert_one_line_error(*run("report", "--out", target), "is not a folder")


def test_report_of_several_tests(tmp_path):
    mme = cc.write_mme(cc.datasets.nhtsa_10146(prepared=False), tmp_path / "T1.zip")
    status, out, err = run("report", "builtin", mme, "--out", tmp_path / "all", "--no-figures",
                           "-q", "--models", "kelvin,hybrid1")
    assert status == 0
    folder = tmp_path / "all"
    index = json.loads((folder / "results.json").read_text())
    names = [t["name"] for t in index["tests"]]
    assert len(names) == 2 and len(set(names)) == 2
    for t in index["tests"]:
        sub = json.loads((folder / t["folder"] / "results.json").read_text())
        assert sub["ranking"] == t["ranking"]
    assert "| test | source |" in (folder / "summary.md").read_text()


# ---------------------------------------------------------------------------
# reading tests of every format through the command

def test_formats_are_told_apart(tmp_path):
    raw = cc.datasets.nhtsa_10146(prepared=False)
    cc.write_mme(raw, tmp_path / "T1", test_number="T1")
    cc.write_mme(raw, tmp_path / "T2.zip", test_number="T2")
    rows = "\n".join(f"{t:.4f},{a:.6f}" for t, a in zip(raw.time, raw.acceleration_g))
    (tmp_path / "pulse.csv").write_text("time,acceleration\n" + rows)
    flipped = "\n".join(f"{t:.4f}\t{-a:.6f}" for t, a in zip(raw.time, raw.acceleration_g))
    (tmp_path / "rear.tsv").write_text("time\tacceleration\n" + flipped)
    with zipfile.ZipFile(tmp_path / "nhtsa.zip", "w") as zf:
        for f in cc.datasets.path().iterdir():
            if f.name.startswith("v10146"):
                zf.write(f, f"v10146/{f.name}")
    expected = cc.datasets.nhtsa_10146().metrics.max_crush
    cases = [tmp_path / "T1", tmp_path / "T1" / "T1.mme", tmp_path / "T1" / "Channel" / "T1.001",
             tmp_path / "T2.zip", tmp_path / "nhtsa.zip", cc.datasets.path(),
             cc.datasets.path() / "v10146.EV5", cc.datasets.path() / "v10146.093"]
    for path in cases:
        pulse, source = cli.read_test(path)
        assert source == str(path)
        assert pulse.prepare().metrics.max_crush == pytest.approx(expected, rel=1e-6), path
    for name in ("pulse.csv", "rear.tsv"):
        status, out, err = run("fit", tmp_path / name, "--model", "kelvin", "--json",
                               "--v0", "57.09kmh", "--mass", "1719kg")
        assert status == 0, err
        data = json.loads(out)
        assert data["metrics"]["test"]["max_crush"] == pytest.approx(expected, rel=1e-4), name
        assert ("sign flipped" in data["test"]["history"]) == (name == "rear.tsv")
        assert err == ""


def test_fit_of_a_channel_already_filtered_is_not_filtered_again(tmp_path):
    mme = cc.write_mme(cc.datasets.nhtsa_10146(), tmp_path / "F.zip")   # CFC 60 already
    status, out, err = run("fit", mme, "--model", "kelvin", "--verbose")
    assert status == 0
    assert "crashctl: already filtered at CFC 60; not filtered again" in err.splitlines()


# ---------------------------------------------------------------------------
# fit

def test_fit_json(builtin_comparison):
    status, out, err = run("fit", "builtin", "--model", "hybrid1", "--json")
    assert status == 0 and err == ""
    data = json.loads(out)          # exactly one JSON object
    assert {"model", "parameters", "coefficients", "statistics", "metrics"} <= set(data)
    assert data["model"] == "hybrid1"
    assert set(data["statistics"]) == {"sse", "rsquare", "adjrsquare", "rmse", "n", "p", "n_eff",
                                      "aic", "aicc", "bic"}
    keys = {"max_crush", "time_of_max_crush", "rebound_velocity", "restitution", "peak_deceleration",
            "time_of_peak_deceleration"}
    assert set(data["metrics"]["test"]) == keys and set(data["metrics"]["model"]) == keys
    r = builtin_comparison["hybrid1"]
    for k, v in r.parameters.items():
        assert close(data["parameters"][k], v)
    np.testing.assert_allclose(data["coefficients"], r.coefficients, rtol=1e-9)
    assert close(data["statistics"]["rmse"], r.statistics.rmse)
    assert data["statistics"]["n"] == r.statistics.n
    assert close(data["metrics"]["model"]["peak_deceleration"], r.metrics["peak_deceleration"]["model"])
    # a model without coefficients
    status, out, err = run("fit", "--model", "kelvin", "--json")
    assert json.loads(out)["coefficients"] is None


def test_fit_text_and_options():
    status, out, err = run("fit", "--model", "maxwell", "--window", "0,120ms", "--objective",
                           "kinematics", "--v0", "57.09kmh", "--mass", "1.719t", "-v")
    assert status == 0
    assert "Maxwell fitted on 0.0000–0.1200 s" in out
    assert "parameters:" in out and "RMSE" in out and "peak deceleration" in out
    assert err.startswith("crashctl: read built-in NHTSA test 10146")


# ---------------------------------------------------------------------------
# simulate, convert

def test_simulate_text_json_plot_and_csv(tmp_path):
    h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    r = h1.crash(cc.kmh(35))
    status, out, err = run("simulate", "hybrid1", "--t", "-32.75", "--u", "684.60", "--v", "-500",
                           "--m", "873kg", "--v0", "35kmh", "--plot", tmp_path / "h.png",
                           "--csv", tmp_path / "h.csv")
    assert status == 0
    assert f"{r.max_crush:12.5g}" in out and f"{r.time_of_max_crush * 1e3:12.5g}" in out
    assert h1.pole_case in out
    assert (tmp_path / "h.png").read_bytes()[:4] == b"\x89PNG"
    table = np.loadtxt(tmp_path / "h.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1], r.crush, rtol=1e-8, atol=1e-12)
    status, out, err = run("simulate", "kelvin", "--k", "400kN/m", "--c", "20kNs/m", "--m", "1000kg",
                           "--v0", "10m/s", "--json")
    data = json.loads(out)
    expected = cc.Kelvin(k=4e5, c=2e4, m=1000.0).crash(10.0)
    assert data["parameters"] == {"k": 4e5, "c": 2e4, "m": 1000.0}
    assert close(data["metrics"]["max_crush"], expected.max_crush)
    assert close(data["metrics"]["restitution"], expected.restitution)
    assert data["pole_case"] == cc.Kelvin(k=4e5, c=2e4, m=1000.0).pole_case
    status, out, err = run("simulate", "two-mass", "--m1", "450kg", "--m2", "0.9t", "--k1", 1099000,
                           "--k2", 693000, "--c1", 13300, "--c2", 9800, "--v0", "50kmh", "--json",
                           "--duration", "200ms", "--samples", 4001)
    data = json.loads(out)
    assert data["time"] == {"start": 0.0, "stop": 0.2, "samples": 4001}
    assert data["front_mass_metrics"]["max_crush"] < data["metrics"]["max_crush"]


def test_convert_round_trip():
    k1, k2, c, m = 13328.0, 584330.0, 17842.0, 873.0
    status, out, err = run("convert", "hybrid1", "--k1", k1, "--k2", k2, "--c", c, "--m", f"{m}kg", "--json")
    assert status == 0
    to = json.loads(out)["to"]
    assert to["model"] == "hybrid2"
    p = to["parameters"]
    # (7)-(9) give back the hybrid 1
    assert p["k1"] * p["k2"] / (p["k1"] + p["k2"]) == pytest.approx(k1, rel=1e-12)
    assert p["k2"] ** 2 / (p["k1"] + p["k2"]) == pytest.approx(k2, rel=1e-12)
    assert p["k2"] ** 2 / (p["k1"] + p["k2"]) ** 2 * p["c"] == pytest.approx(c, rel=1e-12)
    status, out, err = run("convert", "hybrid2", "--k1", repr(p["k1"]), "--k2", repr(p["k2"]),
                           "--c", repr(p["c"]), "--m", f"{m}kg", "--json")
    back = json.loads(out)["to"]
    assert back["model"] == "hybrid1"
    for key, value in (("k1", k1), ("k2", k2), ("c", c), ("m", m)):
        assert back["parameters"][key] == pytest.approx(value, rel=1e-12)
    status, out, err = run("convert", "hybrid1", "--t", "-32.75", "--u", "684.6", "--v", "-500",
                           "--m", "873kg")
    assert status == 0
    assert "Hybrid2(k1=13632.3, k2=597656, c=18665.3, m=873)" in out


def test_simulate_burgers_matches_the_model():
    status, out, err = run("simulate", "burgers", "--k1", "1e6", "--c1", "6e4", "--k2", "5e5",
                           "--c2", "4e4", "--m", "1.5t", "--v0", "54kmh", "--json")
    assert status == 0, err
    data = json.loads(out)
    model = cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0)
    expected = model.crash(15.0).metrics.as_dict()
    assert data["model"] == "burgers"
    assert data["parameters"] == model.parameters
    for key, value in expected.items():
        assert close(data["metrics"][key], value), key
    np.testing.assert_allclose(np.array(data["poles"]) @ [1, 1j], model.poles(), rtol=1e-9)


def test_simulate_help_lists_every_registered_model():
    status, out, err = run("simulate", "--help")
    assert status == 0
    for name, cls in cc.MODELS.items():
        assert name in out
        for parameter in cls.parameter_names():
            assert f"--{parameter} " in out, (name, parameter)
        # the help states each model's own flags
        assert f"{name}: " + " ".join(f"--{p}" for p in cls.parameter_names()) in " ".join(out.split())


@pytest.mark.parametrize("name", list(cc.MODELS))
def test_simulate_takes_every_registered_model(name):
    argv = ["simulate", name, "--v0", f"{V0}m/s", "--json"]
    model = cc.MODELS[name]
    for parameter, value in CASES[name].items():
        unit = "kg" if parameter in model.parameters_with_role("mass") else ""
        argv += [f"--{parameter}", f"{value!r}{unit}"]
    status, out, err = run(*argv)
    assert status == 0, err
    expected = example(name).crash(V0)
    assert close(json.loads(out)["metrics"]["max_crush"], expected.max_crush)


@pytest.mark.parametrize("bug", [TypeError, RuntimeError, KeyError])
def test_a_bug_shows_its_traceback(monkeypatch, bug):
    def broken(*args, **kwargs):
        raise bug("a bug inside crashctl")

    monkeypatch.setattr(cli, "_cmd_convert", broken)
    with pytest.raises(bug, match="a bug inside crashctl"):
        run("convert", "hybrid1", "--k1", 1, "--k2", 2, "--c", 3, "--m", "4kg")


def test_an_error_of_crashctl_is_one_line(monkeypatch):
    def refused(*args, **kwargs):
        raise cc.CrashctlError("the request cannot be met\non this data")

    monkeypatch.setattr(cli, "_cmd_paper", refused)
    assert_one_line_error(*run("paper"), "the request cannot be met on this data")
    # with --debug it shows its traceback instead
    with pytest.raises(cc.CrashctlError):
        run("--debug", "paper")


# ---------------------------------------------------------------------------
# paper

def test_paper_prints_computed_values_beside_the_paper():
    status, out, err = run("paper")
    assert status == 0
    t, u, v = PAPER["table2"].values()
    h1 = cc.Hybrid1.from_coefficients(t, u, v, m=PAPER["mass"])
    h2 = h1.equivalent()
    r = h1.crash(cc.kmh(35))
    tm = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    computed = [h1.k1, h1.k2, h1.c, h2.k1, h2.k2, h2.c, 100 * r.max_crush,
                1e3 * r.time_of_max_crush, h1.beta, h1.epsilon, h1.omega, *tm.coefficients[:3]]
    for value in computed:
        assert f"{value:.6g}" in out, value
    assert "1880511" in out                           # w, with all its digits
    for line, paper in (("hybrid1 k2 [N/m]", "584330"), ("hybrid2 c [N·s/m]", "18665"),
                        ("hybrid1 C [cm]", "52"), ("hybrid1 t_m [ms]", "104")):
        row = next(x for x in out.splitlines() if x.strip().startswith(line))
        assert row.split()[-3] == paper if "%" in row else paper in row
    assert "misprint" in out and "dimensionally inconsistent" in out


def test_paper_json_and_figures(tmp_path):
    status, out, err = run("paper", "--json", "--out", tmp_path / "figs")
    assert status == 0
    data = json.loads(out)
    rows = {(s["title"].split(":")[0], r["quantity"]): r for s in data["sections"] for r in s["rows"]}
    c = rows[("Table 4", "hybrid1 C")]
    assert c["paper"] == 52.0 and c["crashctl"] == pytest.approx(51.618, abs=1e-3)
    assert rows[("Section 5.1", "u·t < v < 0")]["crashctl"] is True
    assert rows[("Table 3", "hybrid2 k1")]["crashctl"] == pytest.approx(13632.3, abs=0.1)
    written = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert written == ["paper_bode.png", "paper_energy.png", "paper_kinematics.png",
                       "paper_pole_zero.png", "paper_two_mass.png"]
    assert err.count("crashctl: wrote") == 5


# ---------------------------------------------------------------------------
# errors: one line, status 2, no traceback

@pytest.mark.parametrize("argv, fragment", [
    (["report", "no-such-file.csv"], "no-such-file.csv: no such file or folder"),
    (["fit", "no-such-folder/", "--model", "kelvin"], "no such file or folder"),
    (["report", "--bogus"], "unrecognized arguments: --bogus"),
    (["fit", "--model", "hybrid3"], "unknown model 'hybrid3'"),
    (["fit", "--v0", "fast"], "cannot read 'fast' as a speed"),
    (["fit", "--v0", "57.09g"], "unknown unit 'g' for a speed"),
    (["fit", "--mass=-5kg"], "a mass must be positive"),
    (["fit", "--window", "soon"], "a window is 'end'"),
    (["fit", "--cfc", "6000"], "one of the SAE J211 classes 60, 180, 600, 1000, or 'none'"),
    (["fit", "--channel", "77"], "77"),
    (["simulate", "kelvin", "--k", "1e5", "--v0", "10m/s"], "missing --c, --m"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1000kg", "--k2", "5", "--v0", "10m/s"],
     "--k2 is not a parameter of kelvin"),
    (["simulate", "hybrid1", "--t", "1", "--u", "2", "--v", "3", "--m", "1kg", "--v0", "1m/s"],
     "t < 0 is violated"),
    (["simulate", "kelvin", "--t", "-1", "--u", "2", "--v", "-1", "--m", "1kg", "--v0", "1m/s"],
     "models that have them only (hybrid1, hybrid2)"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1000kg"], "required: --v0"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1000kg", "--v0", "10m/s",
      "--plot", "missing-folder/x.png"], "does not exist"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1000kg", "--v0", "10m/s",
      "--plot", "x.nope"], "unknown figure format"),
    # speeds, masses and times carry their unit
    (["fit", "--v0", "56.5"], "'56.5' has no unit: a speed takes km/h, m/s or mph, e.g. 56.5kmh, "
                              "15.7m/s or 35mph"),
    (["fit", "--mass", "1719"], "'1719' has no unit: a mass takes kg, t or lb, e.g. 1719kg, 1.719t "
                                "or 3790lb"),
    (["fit", "--window", "0,0.15"], "'0.15' has no unit: a time takes s or ms"),
    (["batch", ".", "--v0", "15"], "argument --v0: '15' has no unit"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1000", "--v0", "10m/s"],
     "argument --m: '1000' has no unit: a mass takes kg, t or lb"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1t", "--v0", "10m/s",
      "--duration", "2"], "argument --duration: '2' has no unit: a time takes s or ms"),
    (["convert", "hybrid1", "--k1", "1e4", "--k2", "5e5", "--c", "2e4", "--m", "873"],
     "argument --m: '873' has no unit"),
    # values that make no sense
    (["fit", "--cfc", "0.001"], "a CFC class is one of the SAE J211 classes 60, 180, 600, 1000"),
    (["report", "--cfc", "0"], "a CFC class is one of the SAE J211 classes"),
    (["fit", "--channel", "time"], "'time' is the time column of a table"),
    (["fit", "--channel", "93,Time"], "'time' is the time column of a table"),
    (["fit", "--channel", ","], "no channel in ','"),
    (["fit", "--channel", "t", "--time-column", "t"], "--channel t: is the time column"),
    (["simulate", "kelvin", "--samples", "0"], "argument --samples: a number of samples must be at "
                                               "least 3, got '0'"),
    (["simulate", "kelvin", "--samples=-5"], "must be at least 3, got '-5'"),
    (["simulate", "kelvin", "--samples", "many"], "a number of samples is a whole number"),
    (["simulate", "kelvin+unloading", "--k", "1e5", "--c", "1e3", "--m", "1t", "--v0", "10m/s"],
     "the unloading law needs --k_u and/or --x_p"),
    (["simulate", "kelvin", "--k", "1e5", "--c", "1e3", "--m", "1t", "--k_u", "1e6",
      "--v0", "10m/s"], "--k_u is not a parameter of kelvin"),
    (["simulate", "--k", "1e5", "--v0", "10m/s"], "give the MODEL to simulate"),
    (["simulate", "--from", "nothing.json"], "nothing.json: no such file"),
    (["batch", "--model", "kelvin"], "give the folders or files of the tests"),
    (["batch", ".", "--workers", "0"],
     "argument --workers: a number of worker processes must be at least 1"),
    (["convert", "kelvin"], "invalid choice: 'kelvin'"),
    (["convert", "hybrid1", "--k1", "1"], "missing --k2, --c, --m"),
    ([], "give a command"),
])
def test_errors_are_one_line(tmp_path, monkeypatch, argv, fragment):
    monkeypatch.chdir(tmp_path)
    status, out, err = run(*argv)
    assert_one_line_error(status, out, err, fragment)
    assert list(tmp_path.iterdir()) == []            # nothing written


def test_wrong_formats_are_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.csv").write_text("time,acceleration\n0.0,1.0\n0.001,oops\n")
    (tmp_path / "bad.zip").write_text("not a zip")
    (tmp_path / "empty").mkdir()
    (tmp_path / "nospeed.csv").write_text("time,acceleration\n0.0,0.0\n0.001,-1.0\n0.002,0.0\n")
    for argv, fragment in ((["fit", "bad.csv"], "bad.csv, line 3"),
                           (["fit", "bad.zip"], "not a readable zip"),
                           (["report", "empty"], "cannot tell the format"),
                           (["fit", "nospeed.csv", "--cfc", "none"], "give one with --v0")):
        assert_one_line_error(*run(*argv), fragment)
    # a valid class the sampling cannot carry
    rows = "\n".join(f"{i * 1e-3:.4f},{-np.sin(np.pi * i / 100):.6f}" for i in range(-20, 200))
    (tmp_path / "slow.csv").write_text("time,acceleration\n" + rows + "\n")
    assert_one_line_error(*run("fit", "slow.csv", "--cfc", "180", "--v0", "30kmh", "--mass", "1t"),
                          "below 10 x CFC")


def test_library_messages_name_arguments_and_the_command_line_its_flags(tmp_path):
    # the library says v0= (SI units); the command line translates into its flags
    path = tmp_path / "nospeed.csv"
    path.write_text("time,acceleration\n0.0,0.0\n0.001,-1.0\n0.002,0.0\n")
    with pytest.raises(ValueError, match=r"give one \(v0=, in m/s\)") as info:
        cc.io.prepare_test(cc.read_csv(path), cfc=None)
    assert "--" not in str(info.value)
    assert_one_line_error(*run("fit", path, "--cfc", "none"), "give one with --v0 (e.g. --v0 56kmh)")
    assert_one_line_error(*run("fit", path, "--cfc", "none", "--v0", "30kmh"),
                          "give one with --mass (e.g. --mass 1719kg)")


def test_help_and_version():
    status, out, err = run("--help")
    assert status == 0 and "report" in out and "57.09kmh" in out
    for command in ("report", "fit", "simulate", "convert", "paper"):
        status, out, err = run(command, "--help")
        assert status == 0 and out.startswith(f"usage: crashctl {command}")
    fit_help = " ".join(run("fit", "--help")[1].split())
    assert "speeds and masses always take a unit" in fit_help and "35mph" in fit_help
    status, out, err = run("--version")
    assert status == 0 and out.strip() == f"crashctl {cc.__version__}"


# ---------------------------------------------------------------------------
# as a process: python -m crashctl

def test_python_m_crashctl_report(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "crashctl", "report", "--out", "rep"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert Path(proc.stdout.strip()) == (tmp_path / "rep").resolve()
    assert "Traceback" not in proc.stderr
    data = json.loads((tmp_path / "rep" / "results.json").read_text())
    assert len(data["ranking"]) == len(report.DEFAULT_MODELS)
    assert all((tmp_path / "rep" / f).exists() for f in report.FIGURES)
    proc = subprocess.run([sys.executable, "-m", "crashctl", "fit", "nothing.ev5"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip() == "crashctl: error: nothing.ev5: no such file or folder"


# -- batch ------------------------------------------------------------------------------------

def test_batch_fits_a_folder_and_records_failures(tmp_path):
    import shutil

    tests = tmp_path / "tests"
    tests.mkdir()
    shutil.copytree(cc.datasets.path(), tests / "v10146")
    (tests / "broken.csv").write_text("time,acceleration\n0.0,abc\n")
    table = tmp_path / "results.csv"
    status, out, err = run("batch", str(tests), "--model", "kelvin", "--out", str(table),
                           "--workers", "1", "-q")
    assert status == 1, err                          # some tests failed
    assert "fitted kelvin to 1 of 2 tests (1 failed" in out
    assert table.read_text().startswith("test,model,status,error,v0,mass,channel,")
    rows = list(csv.DictReader(table.open()))
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 1 and "v10146" in ok[0]["test"]
    direct = cc.fit("kelvin", cc.datasets.nhtsa_10146())
    assert float(ok[0]["param_k"]) == pytest.approx(direct.parameters["k"], rel=1e-9)
    assert float(ok[0]["v0"]) == pytest.approx(cc.kmh(57.09))
    assert float(ok[0]["mass"]) == 1719.0 and ok[0]["channel"] == "093"
    assert "broken.csv, line 2" in err


def test_batch_errors(tmp_path):
    assert_one_line_error(*run("batch", str(tmp_path / "nowhere"), "--model", "kelvin"),
                          "no such file or folder")
    assert_one_line_error(*run("batch", str(tmp_path), "--model", "hybrid3"), "hybrid3")
    assert_one_line_error(*run("batch", str(tmp_path), "--out", str(tmp_path / "a" / "b.csv")),
                          "does not exist")


# ---------------------------------------------------------------------------
# units on the command line

def test_mph_and_lb_give_the_same_fit_as_kmh_and_kg():
    base = json.loads(run("fit", "--model", "kelvin", "--json", "--v0", "57.09kmh",
                          "--mass", "1719kg")[1])
    imperial = json.loads(run("fit", "--model", "kelvin", "--json", "--v0", f"{57.09 / 1.609344!r}mph",
                              "--mass", f"{1719 / 0.45359237!r}lb")[1])
    assert imperial["test"]["v0"] == pytest.approx(base["test"]["v0"], rel=1e-12)
    assert imperial["test"]["mass"] == pytest.approx(1719.0, rel=1e-12)
    assert imperial["parameters"]["k"] == pytest.approx(base["parameters"]["k"], rel=1e-6)


def test_a_window_takes_the_unit_of_its_stop():
    for window in ("0,120ms", "0s,0.12s", "0ms,0.12s", "0.0,120ms"):
        status, out, err = run("fit", "--model", "kelvin", "--window", window, "--json")
        assert status == 0, err
        assert json.loads(out)["window"] == pytest.approx([0.0, 0.12]), window
    assert cli._window("10,150ms") == pytest.approx((0.01, 0.15))


# ---------------------------------------------------------------------------
# outputs: never over an input or a file crashctl did not write

def _kelvin(*more):
    return ("simulate", "kelvin", "--k", "400kN/m", "--c", "20kNs/m", "--m", "1t", "--v0", "36kmh",
            *more)


def test_existing_outputs_need_force(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for option, name in (("--csv", "a.csv"), ("--plot", "a.png")):
        Path(name).write_text("mine")
        assert_one_line_error(*run(*_kelvin(option, name)),
                              f"{option} {name}: exists; add --force to replace it")
        assert Path(name).read_text() == "mine"
        status, out, err = run(*_kelvin(option, name, "--force", "--json"))
        assert status == 0, err
        assert Path(name).read_bytes() != b"mine"
    assert_one_line_error(*run(*_kelvin("--csv", "b.png", "--plot", "b.png")),
                          "--plot and --csv name the same file")
    # new files get the permissions the umask gives, and nothing is left beside them
    umask = os.umask(0)
    os.umask(umask)
    assert run(*_kelvin("--csv", "new.csv", "--plot", "new.png"))[0] == 0
    for name in ("new.csv", "new.png", "a.csv"):
        assert Path(name).stat().st_mode & 0o777 == 0o666 & ~umask, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.png", "new.csv", "new.png"]


def test_an_input_is_never_an_output(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("fit.json").write_text(run("fit", "--model", "kelvin", "--json")[1])
    before = Path("fit.json").read_text()
    for option in ("--csv", "--plot"):
        name = "fit.json" if option == "--csv" else "./fit.json"
        assert_one_line_error(*run("simulate", "--from", "fit.json", option, name, "--force"),
                              f"{option} fit.json: is an input of this command")
    assert Path("fit.json").read_text() == before
    # a report never replaces the test it reads, nor a folder holding it
    shutil.copytree(cc.datasets.path(), "v10146")
    for out in ("v10146", "."):
        assert_one_line_error(*run("report", "v10146", "--out", out, "--force", "-q"),
                              f"--out {out}: is (or holds) the input v10146")
    assert sorted(p.name for p in Path("v10146").iterdir()) == sorted(
        p.name for p in cc.datasets.path().iterdir())


def test_paper_out_needs_a_folder(tmp_path):
    target = tmp_path / "figs"
    target.write_text("a file")
    assert_one_line_error(*run("paper", "--out", target),
                          f"--out {target}: is a file; --out takes a folder")
    assert target.read_text() == "a file"
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "paper_bode.png").write_text("mine")
    assert_one_line_error(*run("paper", "--out", folder, "-q"),
                          "paper_bode.png exists there; add --force to replace")
    assert (folder / "paper_bode.png").read_text() == "mine"
    assert run("paper", "--out", folder, "-q", "--force")[0] == 0
    assert (folder / "paper_bode.png").read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------------------
# startup: the parser imports nothing heavy; the first run says it compiles

def _python(code, **env):
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, **env))
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


_HEAVY = ("control", "scipy", "matplotlib", "numba", "pandas", "crashctl.models",
          "crashctl.io", "crashctl.pulse", "crashctl.kinematics", "crashctl.fitting",
          "crashctl.report", "crashctl.plotting", "crashctl._kernels")


def test_help_imports_nothing_heavy():
    out = _python("import io, sys\n"
                  "import crashctl.cli as cli\n"
                  "cli.build_parser()\n"
                  "assert cli.main(['--help'], stdout=io.StringIO()) == 0\n"
                  "assert cli.main(['--version'], stdout=io.StringIO()) == 0\n"
                  f"print(sorted(m for m in {_HEAVY!r} if m in sys.modules))")
    assert out.strip() == "[]"


def test_the_package_imports_its_names_when_used():
    out = _python("import sys\n"
                  "import crashctl as cc\n"
                  f"print(sorted(m for m in {_HEAVY!r} if m in sys.modules))\n"
                  "import crashctl.sweep\n"           # the submodule does not hide the function
                  "print(cc.fit.__name__, cc.Kelvin.__name__, cc.sweep.__name__,\n"
                  "      cc.metrics.__name__, cc.TwoPhase.__name__, cc.G0)\n"
                  "print(set(cc.__all__) <= set(dir(cc)), len(cc.__all__) == len(set(cc.__all__)))\n"
                  "from crashctl import *\n"
                  "print(Hybrid1.__name__, callable(sweep))\n"
                  "try:\n"
                  "    cc.no_such_name\n"
                  "except AttributeError as exc:\n"
                  "    print(exc)\n")
    lines = out.strip().splitlines()
    assert lines[0] == "[]"
    assert lines[1:] == ["fit Kelvin sweep crashctl.metrics TwoPhase 9.80665", "True True",
                         "Hybrid1 True", "module 'crashctl' has no attribute 'no_such_name'"]
    assert {"Kelvin", "fit", "sweep", "MODELS", "TwoPhase", "datasets"} <= set(cc.__all__)


def test_a_cold_cache_is_noticed(tmp_path):
    code = "from crashctl import cli; print(cli._kernels_to_compile())"
    assert int(_python(code, NUMBA_CACHE_DIR=str(tmp_path))) > 0      # nothing compiled there
    cc.fit("hybrid1", cc.datasets.nhtsa_10146())
    assert cli._kernels_to_compile() == 0                              # compiled here


def test_the_compile_notice_comes_first_and_once(monkeypatch):
    monkeypatch.setattr(cli, "_kernels_to_compile", lambda: 3)
    status, out, err = run("fit", "--model", "kelvin", "--json")
    assert status == 0
    assert err.splitlines() == ["crashctl: compiling the numerical kernels once after installing "
                                "(about 15 s)..."]
    json.loads(out)
    for argv in (["fit", "--model", "kelvin", "-q"], [*_kelvin("-q")], ["paper", "-q"]):
        assert run(*argv)[2] == "", argv
    assert run(*_kelvin())[2].startswith("crashctl: compiling the numerical kernels once")
    # convert compiles nothing
    assert run("convert", "hybrid1", "--k1", "1e4", "--k2", "5e5", "--c", "2e4", "--m", "873kg")[2] == ""
    monkeypatch.setattr(cli, "_kernels_to_compile", lambda: 0)
    assert run("fit", "--model", "kelvin", "--json")[2] == ""


# ---------------------------------------------------------------------------
# simulate: every model the fitter knows, fitted models, long durations

@pytest.mark.parametrize("name", list(cc.MODELS))
def test_simulate_takes_every_two_phase_model(name):
    law = example(name)
    argv = ["simulate", f"{name}+unloading", "--v0", f"{V0}m/s", "--json", "--k_u", "1e8"]
    for parameter, value in CASES[name].items():
        unit = "kg" if parameter in law.parameters_with_role("mass") else ""
        argv += [f"--{parameter}", f"{value!r}{unit}"]
    status, out, err = run(*argv)
    assert status == 0, err
    data = json.loads(out)
    expected = cc.TwoPhase(law, k_u=1e8).crash(V0)
    assert data["model"] == f"{name}+unloading" and data["poles"] is None
    assert data["from_force_continuity"] == ["x_p"]
    assert data["parameters"]["x_p"] == pytest.approx(expected.switch["x_p"], rel=1e-12)
    assert data["loading"]["model"] == name
    for key, value in expected.metrics.as_dict().items():
        assert close(data["metrics"][key], value), key


def test_simulate_a_two_phase_model_as_text_and_files(tmp_path):
    status, out, err = run("simulate", "kelvin+unloading", "--k", "400kN/m", "--c", "25kNs/m",
                           "--m", "1.5t", "--k_u", "2e6", "--x_p", "30cm", "--v0", "54kmh",
                           "--csv", tmp_path / "r.csv", "--plot", tmp_path / "r.png")
    assert status == 0, err
    r = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6, x_p=0.3).crash(15.0)
    assert "unloading: k_u = 2e+06 N/m about x_p = 0.3 m, from t_m = " in out
    assert f"{r.max_crush:12.5g}" in out and f"{r.separation_time * 1e3:12.5g}" in out
    table = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1], r.crush, rtol=1e-8, atol=1e-12)
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"


def test_simulate_from_a_fit_and_a_report(tmp_path):
    fit_json = tmp_path / "fit.json"
    fit_json.write_text(run("fit", "--model", "kelvin+unloading", "--json")[1])
    fitted = cc.fit("kelvin+unloading", cc.datasets.nhtsa_10146())
    status, out, err = run("simulate", "--from", fit_json, "--json")
    assert status == 0, err
    data = json.loads(out)
    expected = fitted.model.crash(cc.kmh(57.09))
    assert data["model"] == "kelvin+unloading" and data["v0"] == pytest.approx(cc.kmh(57.09))
    for key, value in expected.metrics.as_dict().items():
        assert close(data["metrics"][key], value, rel=1e-9), key
    # another impact speed (the fitted permanent crush must lie below the maximum crush there)
    data = json.loads(run("simulate", "--from", fit_json, "--v0", "60kmh", "--json")[1])
    assert data["v0"] == pytest.approx(cc.kmh(60))
    assert_one_line_error(*run("simulate", "--from", fit_json, "--v0", "40kmh"),
                          "must lie below the maximum crush")
    # a report's results.json: its best model, or the one asked for
    folder = tmp_path / "rep"
    assert run("report", "--out", folder, "--models", "kelvin,hybrid1", "--no-figures", "-q")[0] == 0
    results = json.loads((folder / "results.json").read_text())
    best = json.loads(run("simulate", "--from", folder / "results.json", "--json")[1])
    assert best["model"] == results["best"]
    other = json.loads(run("simulate", "--from", folder / "results.json", "--model", "hybrid1",
                           "--json")[1])
    assert other["parameters"] == results["models"]["hybrid1"]["parameters"]
    assert_one_line_error(*run("simulate", "--from", folder / "results.json", "--model", "maxwell"),
                          "holds no fit of maxwell; it has ")
    assert_one_line_error(*run("simulate", "kelvin", "--from", fit_json),
                          "choose one of its models with --model NAME")
    assert_one_line_error(*run("simulate", "--from", fit_json, "--k", "1e5"),
                          "takes the parameters from the file; leave out --k")
    (tmp_path / "x.json").write_text("[1, 2]")
    assert_one_line_error(*run("simulate", "--from", tmp_path / "x.json"),
                          "is not a JSON file of crashctl results")


def test_a_long_duration_keeps_the_crash_resolved(tmp_path):
    model, v0 = cc.Kelvin(k=4e5, c=2e4, m=1000.0), cc.kmh(36)
    default = model.default_time(v0)
    t_sep = model.crash(v0).separation_time
    inside = np.count_nonzero(default <= t_sep)
    for duration in ("0.5s", "5s", "60s"):
        csv_path = tmp_path / f"{duration}.csv"
        status, out, err = run(*_kelvin("--duration", duration, "--csv", csv_path, "-q"))
        assert status == 0, err
        time = np.loadtxt(csv_path, delimiter=",", skiprows=1)[:, 0]
        assert time[-1] == pytest.approx(float(duration[:-1]))
        # (the CSV's 9 digits may round the sample at t_sep up)
        assert np.count_nonzero(time <= t_sep * (1 + 1e-8)) >= inside, duration
        assert np.all(np.diff(time) > 0)
    # fewer samples than the crash needs: more, and said so
    status, out, err = run(*_kelvin("--duration", "200ms", "--samples", "101", "--json"))
    data = json.loads(out)
    assert data["time"]["samples"] > 101
    assert err.startswith(f"crashctl: {data['time']['samples']} samples instead of 101, so that "
                          "the crash keeps the sampling of the default grid")


def test_simulate_plot_labels_the_time_axis_once(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(cli, "_savefig", lambda fig, path: saved.append(fig))
    assert run(*_kelvin("--plot", tmp_path / "k.png", "-q"))[0] == 0
    (fig,) = saved
    labels = [ax.get_xlabel() for ax in fig.axes]
    assert labels.count("time [ms]") == 1 and labels[-1] == "time [ms]"


# ---------------------------------------------------------------------------
# batch from the command line

def _kelvin_test(path, k=3e5, v0=15.0, mass=1500.0):
    r = cc.Kelvin(k=k, c=2.5e4, m=mass).crash(v0, t=np.arange(0.0, 0.25, 1e-4))
    np.savetxt(path, np.column_stack([r.time, r.acceleration / cc.G0]), delimiter=",",
               header="time,acceleration", comments="")


def test_batch_with_a_manifest(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("data").mkdir()
    _kelvin_test(Path("data/a.csv"), k=3e5, v0=15.0, mass=1500.0)
    _kelvin_test(Path("data/b.csv"), k=6e5, v0=cc.kmh(50), mass=1200.0)
    Path("tests.csv").write_text("file,v0,mass\ndata/a.csv,15m/s,1.5t\ndata/b.csv,50kmh,1200kg\n")
    status, out, err = run("batch", "--manifest", "tests.csv", "--model", "kelvin", "--cfc", "none",
                           "--workers", "1", "-q", "--out", "r.csv", "--json", "r.json")
    assert status == 0, err
    rows = list(csv.DictReader(open("r.csv")))
    assert [float(r["param_k"]) for r in rows] == [pytest.approx(3e5, rel=1e-5),
                                                   pytest.approx(6e5, rel=1e-5)]
    assert [float(r["mass"]) for r in rows] == [1500.0, 1200.0]
    assert float(rows[1]["v0"]) == pytest.approx(cc.kmh(50))
    assert [r["status"] for r in json.loads(Path("r.json").read_text())] == ["ok", "ok"]
    # the outputs are checked before anything runs
    assert_one_line_error(*run("batch", "--manifest", "tests.csv", "--out", "r.csv"),
                          "--out r.csv: exists; add --force to replace it")
    for target in ("tests.csv", "data/a.csv"):
        assert_one_line_error(*run("batch", "--manifest", "tests.csv", "--out", target, "--force"),
                              f"--out {target}: is an input of this command")
    assert_one_line_error(*run("batch", "data", "--out", "x.csv", "--json", "x.csv"),
                          "--out and --json name the same file")
    Path("bad.csv").write_text("file,v0,mass\ndata/a.csv,15,1.5t\n")
    assert_one_line_error(*run("batch", "--manifest", "bad.csv"),
                          "bad.csv, line 2: column 'v0': '15' has no unit")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "data", "r.csv", "r.json",
                                                          "tests.csv"]


def test_batch_exit_status(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "broken.csv").write_text("time,acceleration\n0.0,abc\n")
    (tmp_path / "bad" / "empty.csv").write_text("time,acceleration\n")
    status, out, err = run("batch", tmp_path / "bad", "--out", tmp_path / "r.csv", "--workers", "1",
                           "-q")
    assert status == 2 and out == ""
    lines = err.strip().splitlines()
    assert [line.split(": ")[1] for line in lines[:2]] == ["failed"] * 2
    assert lines[-1] == (f"crashctl: error: none of the 2 tests could be fitted; the table "
                         f"{tmp_path / 'r.csv'} says why for each")
    assert len(list(csv.DictReader((tmp_path / "r.csv").open()))) == 2
    help_text = " ".join(run("batch", "--help")[1].split())
    assert "Exit status: 0 when every test was fitted; 1 when some failed" in help_text
    assert "2 when none could be fitted" in help_text and "130 when interrupted" in help_text


def test_batch_workers_are_capped(tmp_path):
    from crashctl.batch import cpu_count

    _kelvin_test(tmp_path / "a.csv")
    status, out, err = run("batch", tmp_path / "a.csv", "--v0", "15m/s", "--mass", "1.5t",
                           "--cfc", "none", "--model", "kelvin", "--workers", "1000", "-q",
                           "--out", tmp_path / "r.csv")
    assert status == 0, err
    assert err == f"crashctl: --workers 1000 is more than the {cpu_count()} CPUs here; using {cpu_count()}\n"


def test_batch_ctrl_c_writes_the_finished_rows(tmp_path):
    import signal

    tests = tmp_path / "tests"
    for i in range(8):
        shutil.copytree(cc.datasets.path(), tests / f"t{i}")
    proc = subprocess.Popen([sys.executable, "-m", "crashctl", "batch", "tests", "--model",
                             "two-mass", "--workers", "1", "--out", "out.csv"], cwd=tmp_path,
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=0)
    seen = ""
    while "] 1/8" not in seen:                     # the progress bar shows the first row
        char = proc.stderr.read(1)
        assert char, seen
        seen += char
    proc.send_signal(signal.SIGINT)
    rest = proc.stderr.read()
    assert proc.wait(timeout=60) == 130
    assert "Traceback" not in rest
    assert "crashctl: interrupted after " in rest and "the others are marked interrupted" in rest
    rows = list(csv.DictReader((tmp_path / "out.csv").open()))
    assert len(rows) == 8 and rows[0]["status"] == "ok"
    assert {r["status"] for r in rows[1:]} <= {"ok", "interrupted"} and rows[-1]["status"] == "interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "tests"]


def test_fit_saves_a_model_that_collide_reads(tmp_path):
    model_file = tmp_path / "camry.json"
    status, out, err = run("fit", "builtin", "--model", "kelvin", "--save", model_file, "-q")
    assert status == 0
    model = cc.load_model(model_file)
    assert isinstance(model, cc.Kelvin)
    status, out, err = run("fit", "builtin", "--model", "kelvin", "--save", model_file, "-q")
    assert_one_line_error(status, out, err, "exists; add --force")
    status, out, err = run("collide", model_file, model_file, "--v-a", "40kmh", "--v-b", "40kmh",
                           "--mass-b", "2578.5kg", "--json")
    assert status == 0, err
    data = json.loads(out)
    expected = cc.collide(model, model.replace(m=2578.5), cc.kmh(40), cc.kmh(40))
    assert close(data["restitution"], expected.restitution)
    assert close(data["a"]["absorbed_energy"], expected.a.absorbed_energy)
    # the same structure in both cars: one force, equal crush, equal shares of the energy
    assert close(data["a"]["absorbed_energy"] / data["energy_absorbed"], 0.5, rel=1e-6)
    status, out, err = run("collide", model_file, "barrier", "--v-a", "57.09kmh")
    assert status == 0 and "vehicle A" in out and "vehicle B" not in out


def test_collide_refuses_what_it_cannot_do(tmp_path):
    status, out, err = run("collide", tmp_path / "none.json", "barrier", "--v-a", "40kmh")
    assert_one_line_error(status, out, err, "no such model file")
    status, out, err = run("collide", "barrier", "barrier", "--v-a", "40")
    assert_one_line_error(status, out, err, "has no unit")


# ---------------------------------------------------------------------------
# across impact speeds, and the figure of a collision

def test_fit_across_speeds_from_the_command_line(tmp_path):
    status, out, err = run("fit", "builtin:camry-9692", "builtin:camry-8545", "--model",
                           "kelvin+unloading", "--predict", "48kmh", "--json", "-q")
    assert status == 0, err
    data = json.loads(out)
    expected = cc.fitting.fit_speeds("kelvin+unloading",
                                     [cc.datasets.camry_9692(), cc.datasets.camry_8545()])
    assert data["laws"] == expected.laws and data["model"] == "kelvin+unloading"
    for name, law in expected.parameters.items():
        assert close(data["parameters"][name]["reference"], law.reference, rel=1e-6)
    (p,) = data["predictions"]
    truth = expected.predict(cc.kmh(48))
    assert close(p["metrics"]["max_crush"], truth.metrics["max_crush"], rel=1e-6)
    lo, hi = p["intervals"]["restitution"]
    assert lo < p["metrics"]["restitution"] < hi
    assert [t["v0"] for t in data["tests"]] == [pytest.approx(cc.kmh(39.6)),
                                                 pytest.approx(cc.kmh(56.71))]
    # text, per-test speeds and masses given in order, and what is refused
    status, out, err = run("fit", "builtin:camry-9692", "builtin:camry-8545", "--model", "kelvin",
                           "--v0", "39.6kmh", "--v0", "56.71kmh", "--mass", "1690kg",
                           "--speed-law", "k=power", "-q")
    assert status == 0, err
    assert "laws (given): k power" in out
    assert_one_line_error(*run("fit", "builtin:camry-9692", "builtin:camry-8545", "--v0", "40kmh",
                               "--v0", "50kmh", "--v0", "60kmh"), "--v0 is given 3 times for 2")
    assert_one_line_error(*run("fit", "builtin:camry-1"), "unknown built-in test")
    assert_one_line_error(*run("fit", "builtin", "--speed-law", "k=cubic"), "a speed law is auto")


def test_collide_plot(tmp_path, monkeypatch):
    saved = []
    monkeypatch.setattr(cli, "_savefig", lambda fig, path: saved.append((fig, path)))
    model_file = tmp_path / "car.json"
    cc.save_model(cc.Kelvin(k=8e5, c=2e4, m=1500.0), model_file)
    status, out, err = run("collide", model_file, model_file, "--v-a", "50kmh", "--plot",
                           tmp_path / "c.png", "-q")
    assert status == 0, err
    ((fig, path),) = saved
    assert path == str(tmp_path / "c.png")
    loop = fig.axes[3]
    r = cc.collide(cc.Kelvin(k=8e5, c=2e4, m=1500.0), cc.Kelvin(k=8e5, c=2e4, m=1500.0),
                   cc.kmh(50))
    x, f = loop.lines[0].get_data()
    assert max(x) == pytest.approx(r.max_mutual_crush, rel=1e-3)
    assert max(f) == pytest.approx(r.contact_force.max() / 1e3, rel=1e-9)
    assert_one_line_error(*run("collide", model_file, "barrier", "--v-a", "50kmh", "--plot",
                               tmp_path / "c.xyz"), "unknown figure format")
