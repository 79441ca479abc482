"""The report folder: what it holds, what it replaces and keeps, and models that cannot be fitted."""

import csv
import json
import os
import stat

import numpy as np
import pytest

import crashctl as cc
from crashctl import fitting, plotting, report
from crashctl.errors import CrashctlError, CrashDataError, FitError
from crashctl.report import ReportError

MODELS = ("kelvin", "maxwell")
# the fits alone: the barrier force and occupant sections have tests of their own
FAST = dict(models=MODELS, figures=False, channels=None)


@pytest.fixture(scope="module")
def crash():
    """A synthetic test that stops and separates: a Kelvin crash at 15 m/s."""
    return cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)


@pytest.fixture(scope="module")
def builtin():
    return cc.datasets.nhtsa_10146()


def listing(folder):
    """Every file and folder below `folder`, as sorted relative paths."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def results(folder):
    return json.loads((folder / "results.json").read_text(encoding="utf-8"))


def only_the_report_beside(folder):
    """Nothing but `folder` in its parent: no temporary or old copy left behind."""
    return sorted(p.name for p in folder.parent.iterdir()) == [folder.name]


# ---------------------------------------------------------------------------
# what a report folder holds

def test_the_report_lists_the_files_it_wrote(tmp_path, builtin):
    folder = report.write_report(builtin, tmp_path / "r", models=("kelvin", "hybrid1"))
    names = results(folder)["files"]
    assert sorted(names) == sorted(os.listdir(folder)) == sorted([*report.DATA_FILES,
                                                                  *report.FIGURES])
    assert report.report_files(folder) == set(names)
    summary = (folder / "summary.md").read_text(encoding="utf-8")
    files = summary.split("## Files", 1)[1]
    for name in names:
        assert f"| [{name}]({name}) |" in files
    assert only_the_report_beside(folder)


def test_timeseries_holds_test_and_models_on_the_test_time_base(tmp_path, builtin):
    folder = report.write_report(builtin, tmp_path / "r", models=("kelvin", "kelvin+unloading",
                                                                 "two-mass"), figures=False)
    with open(folder / "timeseries.csv", newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    comparison = cc.compare(builtin, models=("kelvin", "kelvin+unloading", "two-mass"))
    test = comparison.best.test
    expected = ["time [s]", "test crush [m]", "test velocity [m/s]", "test acceleration [m/s²]"]
    for r in comparison:
        expected += [f"{r.name} crush [m]", f"{r.name} velocity [m/s]",
                     f"{r.name} acceleration [m/s²]"]
    assert header == expected
    assert data.shape == (test.time.size, len(expected))
    np.testing.assert_allclose(data[:, 0], test.time, rtol=1e-9)
    np.testing.assert_allclose(data[:, 1], test.crush, rtol=1e-9, atol=1e-12)
    by_name = dict(zip(header, data.T))
    for r in comparison:
        for signal, unit in (("crush", "m"), ("velocity", "m/s"), ("acceleration", "m/s²")):
            np.testing.assert_allclose(by_name[f"{r.name} {signal} [{unit}]"],
                                       getattr(r.response, signal), rtol=1e-9, atol=1e-9)


def test_output_gets_the_users_normal_mode(tmp_path, crash):
    old = os.umask(0o027)
    try:
        folder = report.write_report(crash, tmp_path / "r", **FAST)
    finally:
        os.umask(old)
    assert stat.S_IMODE(folder.stat().st_mode) == 0o750
    for name in report.DATA_FILES:
        assert stat.S_IMODE((folder / name).stat().st_mode) == 0o640, name


# ---------------------------------------------------------------------------
# replacing a report never loses a file of the user's

def test_rerun_keeps_the_users_files(tmp_path, crash):
    folder = report.write_report(crash, tmp_path / "r", models=("kelvin",), figures=False)
    (folder / "notes.md").write_text("my notes")
    (folder / "input").mkdir()
    (folder / "input" / "pulse.csv").write_text("time,acceleration\n")
    (folder / "empty").mkdir()
    (folder / "link").symlink_to("notes.md")
    inode = (folder / "notes.md").stat().st_ino
    report.write_report(crash, folder, **FAST)
    assert listing(folder) == sorted(["empty", "input", "input/pulse.csv", "link", "notes.md",
                                      *report.DATA_FILES])
    assert (folder / "notes.md").read_text() == "my notes"
    assert (folder / "notes.md").stat().st_ino == inode      # the same file, not a copy
    assert os.readlink(folder / "link") == "notes.md"
    assert results(folder)["ranking"] == ["kelvin", "maxwell"]
    # the user's files are not the report's, so the next run keeps them too
    assert "notes.md" not in results(folder)["files"]
    assert only_the_report_beside(folder)


def test_only_the_files_of_the_earlier_report_are_replaced(tmp_path, builtin):
    folder = report.write_report(builtin, tmp_path / "r", models=("kelvin",))
    (folder / "bode-notes.txt").write_text("mine")
    report.write_report(builtin, folder, models=("kelvin",), figures=False)
    # the earlier report's figures went with it; the user's file stayed
    assert sorted(os.listdir(folder)) == sorted([*report.DATA_FILES, "bode-notes.txt"])


def test_a_report_of_an_earlier_crashctl_is_recognised(tmp_path, crash):
    folder = tmp_path / "old"
    folder.mkdir()
    # results.json of crashctl 0.1.0: no list of files, but its figures
    (folder / "results.json").write_text(json.dumps({"crashctl_version": "0.1.0",
                                                     "figures": ["kinematics.png"]}))
    for name in ("summary.md", "kinematics.png", "notes.md"):
        (folder / name).write_text(name)
    assert report.report_files(folder) == {"results.json", "summary.md", "kinematics.png"}
    report.write_report(crash, folder, **FAST)
    assert sorted(os.listdir(folder)) == sorted([*report.DATA_FILES, "notes.md"])
    # an index of several reports names its subfolders, whose own files are the report's
    index = tmp_path / "index"
    (index / "a").mkdir(parents=True)
    (index / "results.json").write_text(json.dumps({"crashctl_version": "0.1.0",
                                                    "tests": [{"folder": "a"}]}))
    (index / "a" / "results.json").write_text(json.dumps({"crashctl_version": "0.1.0",
                                                          "figures": ["../../escape.png"]}))
    assert report.report_files(index) == {"results.json", "summary.md", "a/results.json",
                                          "a/summary.md"}


def test_a_folder_that_is_not_a_report_is_refused_unless_forced(tmp_path, crash):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    with pytest.raises(ReportError, match="is not a crashctl report") as info:
        report.check_target(folder)
    assert isinstance(info.value, CrashctlError) and isinstance(info.value, ValueError)
    assert "force" in str(info.value) and "--" not in str(info.value)
    with pytest.raises(ReportError, match="is not a crashctl report"):
        report.write_report(crash, folder, **FAST)
    assert os.listdir(folder) == ["thesis.tex"] and only_the_report_beside(folder)
    report.check_target(folder, force=True)
    report.write_report(crash, folder, force=True, **FAST)
    assert sorted(os.listdir(folder)) == sorted([*report.DATA_FILES, "thesis.tex"])
    assert (folder / "thesis.tex").read_text() == "precious"
    # now a report: replaced without force, the file still kept
    report.write_report(crash, folder, **FAST)
    assert (folder / "thesis.tex").read_text() == "precious"
    # an empty folder or none at all is fine
    (tmp_path / "empty").mkdir()
    report.check_target(tmp_path / "empty")
    report.check_target(tmp_path / "absent" / "deeper")


def test_a_file_is_never_replaced(tmp_path, crash):
    target = tmp_path / "report"
    target.write_text("a file")
    for force in (False, True):
        with pytest.raises(ReportError, match="is not a folder"):
            report.write_report(crash, target, force=force, **FAST)
    assert target.read_text() == "a file"


def test_a_users_file_where_the_new_report_writes_one_is_refused(tmp_path, crash):
    folder = tmp_path / "old"
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"crashctl_version": "0.1.0", "figures": []}))
    (folder / "timeseries.csv").write_text("my own table")
    with pytest.raises(ReportError, match="timeseries.csv: was not written by crashctl"):
        report.write_report(crash, folder, **FAST)
    assert (folder / "timeseries.csv").read_text() == "my own table"
    assert only_the_report_beside(folder)
    report.write_report(crash, folder, force=True, **FAST)
    assert (folder / "timeseries.csv").read_text().startswith("time [s],")


def test_a_file_put_in_the_folder_while_the_report_runs_is_kept(tmp_path, crash, monkeypatch):
    folder = report.write_report(crash, tmp_path / "r", **FAST)
    real = report.timeseries_csv

    def meanwhile(*args, **kwargs):
        (folder / "late.md").write_text("written during the run")
        return real(*args, **kwargs)

    monkeypatch.setattr(report, "timeseries_csv", meanwhile)
    report.write_report(crash, folder, **FAST)
    assert (folder / "late.md").read_text() == "written during the run"


def test_a_file_put_in_the_folder_at_the_swap_stops_it(tmp_path, crash, monkeypatch):
    folder = report.write_report(crash, tmp_path / "r", models=("kelvin",), figures=False)
    (folder / "notes.md").write_text("v1")
    before = {name: (folder / name).read_bytes() for name in os.listdir(folder)}
    real = report._carry_over

    def then_another(*args, **kwargs):
        real(*args, **kwargs)
        (folder / "later.md").write_text("after the files were carried over")
        (folder / "notes.md").write_text("v2, edited")

    monkeypatch.setattr(report, "_carry_over", then_another)
    with pytest.raises(ReportError, match=r"changed while the report was written \(later.md, "
                                          r"notes.md\)"):
        report.write_report(crash, folder, **FAST)
    # nothing replaced, nothing lost, nothing left beside it
    after = {name: (folder / name).read_bytes() for name in os.listdir(folder)}
    assert after.pop("later.md") == b"after the files were carried over"
    assert after.pop("notes.md") == b"v2, edited"
    before.pop("notes.md")
    assert after == before
    assert only_the_report_beside(folder)


@pytest.mark.parametrize("interrupt", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_report_leaves_nothing_behind(tmp_path, builtin, monkeypatch, interrupt):
    folder = report.write_report(builtin, tmp_path / "r", models=("kelvin",), figures=False)
    before = {name: (folder / name).read_bytes() for name in os.listdir(folder)}

    def stop(*args, **kwargs):
        raise interrupt("stopped")

    monkeypatch.setattr(plotting, "plot_energy", stop)
    with pytest.raises(interrupt):
        report.write_report(builtin, folder, models=("kelvin",))
    assert {name: (folder / name).read_bytes() for name in os.listdir(folder)} == before
    assert only_the_report_beside(folder)
    # a new folder that never got finished does not appear at all
    with pytest.raises(interrupt):
        report.write_reports([(builtin, "builtin")], tmp_path / "new" / "all", models=("kelvin",))
    assert os.listdir(tmp_path / "new") == []


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
@pytest.mark.parametrize("where", [".", "archive"])
def test_a_read_only_folder_is_refused(tmp_path, crash, where):
    folder = report.write_report(crash, tmp_path / "r", **FAST)
    (folder / "archive").mkdir()
    (folder / "archive" / "old.csv").write_text("1,2")
    locked = folder / where
    before = listing(folder)
    locked.chmod(0o555)
    try:
        for force in (False, True):
            with pytest.raises(ReportError, match="read-only"):
                report.write_report(crash, folder, force=force, **FAST)
    finally:
        locked.chmod(0o755)
    assert listing(folder) == before and only_the_report_beside(folder)


def test_several_reports_keep_the_users_files_in_their_folders(tmp_path, builtin):
    tests = [(builtin, "builtin"), (builtin, "builtin again")]
    folder = report.write_reports(tests, tmp_path / "all", models=("kelvin",), figures=False)
    data = results(folder)
    subs = [t["folder"] for t in data["tests"]]
    assert len(set(subs)) == 2
    assert sorted(data["files"]) == sorted(["summary.md", "results.json"]
                                           + [f"{s}/{f}" for s in subs for f in report.DATA_FILES])
    (folder / subs[0] / "notes.md").write_text("about the first test")
    report.write_reports(tests[:1], folder, models=("kelvin",), figures=False)
    # the second test's folder went with the earlier report, the notes on the first stayed
    assert listing(folder) == sorted(["results.json", "summary.md", subs[0],
                                      *(f"{subs[0]}/{f}" for f in (*report.DATA_FILES,
                                                                  "notes.md"))])


# ---------------------------------------------------------------------------
# a model that cannot be fitted is a row with its reason

def test_a_model_that_cannot_be_fitted_is_a_row_of_the_report(tmp_path, builtin, monkeypatch):
    real = fitting.fit

    def fit(model, data, **options):
        if fitting.model_name(model) == "maxwell":
            raise FitError("the optimiser found no finite cost")
        return real(model, data, **options)

    monkeypatch.setattr(fitting, "fit", fit)
    lines = []
    folder = report.write_report(builtin, tmp_path / "r", models=("kelvin", "maxwell", "hybrid1"),
                                 figures=False, progress=lines.append)
    data = results(folder)
    assert data["ranking"] == ["hybrid1", "kelvin"]
    assert data["failures"] == [{"model": "maxwell",
                                 "reason": "the optimiser found no finite cost."}]
    assert "maxwell" not in data["models"]
    summary = (folder / "summary.md").read_text(encoding="utf-8")
    ranking = summary.split("## Ranking", 1)[1].split("## Models", 1)[0]
    rows = [line for line in ranking.splitlines() if line.startswith("|")]
    assert rows[0].endswith("| note |")
    assert rows[-1].startswith("| — | maxwell | — |")
    assert rows[-1].endswith("| not fitted: the optimiser found no finite cost. |")
    assert len({row.count("|") for row in rows}) == 1      # every row has every column
    assert "### — maxwell (not fitted)" in summary
    with open(folder / "timeseries.csv", encoding="utf-8") as fh:
        header = fh.readline()
    assert "hybrid1 crush [m]" in header and "maxwell" not in header
    assert "could not fit maxwell: the optimiser found no finite cost." in lines


def test_a_test_that_ends_before_separation_is_still_reported(tmp_path):
    short = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0, t=np.linspace(0.0, 0.1, 1001))
    folder = report.write_report(short, tmp_path / "r", models=("kelvin", "kelvin+unloading"),
                                 figures=False)
    data = results(folder)
    assert data["ranking"] == ["kelvin"]
    [failure] = data["failures"]
    assert failure["model"] == "kelvin+unloading"
    assert "separates" in failure["reason"]


def test_only_a_test_that_never_stops_or_that_nothing_fits_is_an_error(tmp_path, monkeypatch):
    t = np.linspace(0.0, 0.03, 301)
    never = cc.Kinematics(t, 15.0 * t - 50 * t ** 2, 15.0 - 100 * t, np.full(t.size, -100.0),
                          mass=1500.0)
    with pytest.raises(CrashDataError, match="the test never stops"):
        report.write_report(never, tmp_path / "r", **FAST)
    assert not (tmp_path / "r").exists() and os.listdir(tmp_path) == []

    def fit(model, data, **options):
        raise FitError("no fit today")

    monkeypatch.setattr(fitting, "fit", fit)
    crash = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    with pytest.raises(FitError, match="none of the models could be fitted: no fit today."):
        report.write_report(crash, tmp_path / "r", **FAST)
    assert os.listdir(tmp_path) == []


def test_a_comparison_keeps_its_failures(crash, monkeypatch):
    def broken(model, data, **options):
        raise FitError("broken")

    short = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0, t=np.linspace(0.0, 0.1, 1001))
    with pytest.raises(FitError, match="separates"):
        cc.compare(short, models=("kelvin", "kelvin+unloading"))
    comparison = cc.compare(short, models=("kelvin", "kelvin+unloading"), failures="record")
    assert [r.name for r in comparison] == ["kelvin"] and len(comparison) == 1
    [failure] = comparison.failures
    assert failure.name == "kelvin+unloading" and failure.reason.endswith(".")
    lines = comparison.table().splitlines()
    assert lines[-2].startswith("   —  kelvin+unloading not fitted: ")
    assert lines[-1].startswith("ranked by BIC of the crush from impact to separation")
    df = comparison.to_pandas()
    assert df.index.tolist() == ["kelvin", "kelvin+unloading"]
    assert df["rank"].tolist()[0] == 1 and df["rank"].isna().tolist() == [False, True]
    assert df.loc["kelvin+unloading", "failure"] == failure.reason
    assert np.isnan(df.loc["kelvin+unloading", "contact RMSE [m]"])
    assert "not fitted: kelvin+unloading" in repr(comparison)
    assert "not fitted: " in comparison._repr_html_()
    with pytest.raises(ValueError, match="failures must be"):
        cc.compare(crash, models=("kelvin",), failures="ignore")
    # a name that is no model is a mistake, not a failure to record
    with pytest.raises(cc.ModelError):
        cc.compare(crash, models=("kelvin", "no-such-model"), failures="record")
    monkeypatch.setattr(fitting, "fit", broken)
    nothing = cc.compare(crash, models=("kelvin",), failures="record")
    assert nothing.best is None and nothing.results == ()


# ---------------------------------------------------------------------------
# notes: a parameter at its search bound is said, in the fit and in the report

def test_a_parameter_at_its_search_bound_is_noted(tmp_path, crash, builtin):
    # a Kelvin test: the best hybrid 1 has an infinitely stiff arm spring
    result = cc.fit("hybrid1", crash)
    assert result.parameters["k2"] == pytest.approx(1e13, rel=1e-3)
    assert "k2 ran to its search bound (1e+13)" in result.notes
    # a Maxwell test: the best hybrid has no parallel spring
    result = cc.fit("hybrid2", cc.Maxwell(k=6e5, c=2e4, m=1500.0).crash(15.0))
    assert "k1 ran to its search bound (1e-06)" in result.notes
    # a two-phase fit keeps its loading law's notes
    phased = cc.fit("hybrid1+unloading", builtin)
    assert any(n.startswith("k2 ran to its search bound") for n in phased.notes)
    folder = report.write_report(crash, tmp_path / "r", models=("hybrid1",), figures=False)
    assert "Note: k2 ran to its search bound (1e+13)" in (folder / "summary.md").read_text()
    assert "k2 ran to its search bound (1e+13)" in results(folder)["models"]["hybrid1"]["notes"]
    # nothing is said of a parameter the data decide
    assert not any("search bound" in n for n in cc.fit("kelvin", crash).notes)


# ---------------------------------------------------------------------------
# notebooks: short reprs, HTML tables, DataFrames

def test_fit_results_show_and_export_their_tables(crash):
    result = cc.fit("kelvin", crash)
    text = repr(result)
    assert text.startswith("FitResult(kelvin: k = 4e+05 ± ") and "crush RMSE" in text
    assert "\n" not in text and len(text) < 250
    html = result._repr_html_()
    assert html.count("<table>") == 2 and "maximum dynamic crush C" in html
    params = result.to_pandas()
    assert params.index.tolist() == ["k", "c", "m"]
    assert params.loc["k", "value"] == pytest.approx(4e5, rel=1e-6)
    assert params.loc["k", "unit"] == "N/m" and params["fitted"].tolist() == [True, True, False]
    assert np.isnan(params.loc["m", "standard error"])
    metrics = result.to_pandas("metrics")
    assert metrics.index.tolist() == list(cc.metrics.COMPARED)
    assert metrics.loc["max_crush", "test"] == pytest.approx(crash.max_crush)
    stats = result.to_pandas("statistics")
    assert stats.index.tolist() == ["crush", "velocity", "acceleration", "contact crush"]
    assert stats.loc["crush", "RMSE"] == result.statistics.rmse
    with pytest.raises(ValueError, match="table must be"):
        result.to_pandas("poles")
    comparison = cc.compare(crash, models=("kelvin", "spring-mass"))
    assert repr(comparison).startswith("Comparison(2 fits, best first by BIC: kelvin ΔBIC 0, ")
    assert comparison._repr_html_().count("<tr>") == 3
    df = comparison.to_pandas()
    assert df.columns.tolist()[:2] == ["rank", "contact RMSE [m]"]
    assert df.loc["spring-mass", "RMSE [m]"] == comparison["spring-mass"].statistics.rmse


def test_several_tests_of_one_vehicle_get_a_page_across_speeds(tmp_path):
    import json

    import numpy as np

    t = np.arange(0.0, 0.25, 1e-3)
    tests = [cc.Kelvin(k=4e5 * (v / 12) ** -0.5, c=2e4, m=1500.0).crash(v, t=t)
             for v in (9.0, 12.0, 15.0)]
    folder = report.write_reports([(k, f"synthetic {i}") for i, k in enumerate(tests)],
                                  tmp_path / "r", models=("kelvin",), figures=True)
    text = (folder / "summary.md").read_text()
    assert "## Across impact speeds" in text and "![" in text and "(speeds.png)" in text
    data = json.loads((folder / "results.json").read_text())
    speeds = data["across_speeds"]
    assert speeds["model"] == "kelvin" and speeds["laws"]["k"] == "power"
    assert speeds["parameters"]["k"]["exponent"] == pytest.approx(-0.5, abs=1e-5)
    assert "speeds.png" in data["files"] and (folder / "speeds.png").is_file()
    # tests of different vehicles get no speed model, and say why
    other = [tests[0], cc.Kelvin(k=4e5, c=2e4, m=2500.0).crash(12.0, t=t)]
    folder = report.write_reports([(k, "x") for k in other], tmp_path / "o", models=("kelvin",),
                                  figures=False)
    assert "masses differ by" in (folder / "summary.md").read_text()
