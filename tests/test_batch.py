"""Batch fitting over executors: process pool, threads, Dask; failures recorded, never fatal."""

import json
import os
import shutil
import signal
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import crashctl as cc
from crashctl import datasets


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder of tests: the NHTSA test, a CSV made from a known model, and a broken file."""
    root = tmp_path_factory.mktemp("tests")
    shutil.copytree(datasets.path(), root / "v10146")
    truth = cc.Kelvin(k=3e5, c=2.5e4, m=1500.0)
    r = truth.crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    np.savetxt(root / "kelvin.csv", np.column_stack([r.time, r.acceleration / cc.G0]),
               delimiter=",", header="time,acceleration", comments="")
    (root / "broken.csv").write_text("time,acceleration\n0.0,abc\n")
    return root


def test_fit_many_with_a_process_pool(folder):
    res = cc.fit_many([folder], model="kelvin",
                      prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None}, progress=False)
    by_name = {r["test"].split("/")[-1]: r for r in res.rows}
    assert set(by_name) == {"v10146", "kelvin.csv", "broken.csv"}
    assert by_name["broken.csv"]["status"] == "failed"
    assert "broken.csv" in by_name["broken.csv"]["error"]
    ok = by_name["kelvin.csv"]
    assert ok["status"] == "ok"
    assert ok["param_k"] == pytest.approx(3e5, rel=1e-6)
    assert ok["param_c"] == pytest.approx(2.5e4, rel=1e-6)
    assert len(res.failures) == 1


def test_a_results_table_in_the_folder_is_not_taken_for_a_test(tmp_path):
    truth = cc.Kelvin(k=3e5, c=2.5e4, m=1500.0)
    r = truth.crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    np.savetxt(tmp_path / "kelvin.csv", np.column_stack([r.time, r.acceleration / cc.G0]),
               delimiter=",", header="time,acceleration", comments="")
    options = dict(model="kelvin", prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None},
                   progress=False, executor=ThreadPoolExecutor(1))
    first = cc.fit_many([tmp_path], **options)
    first.to_csv(tmp_path / "results.csv")
    again = cc.fit_many([tmp_path], **options)
    assert [row["test"] for row in again.rows] == [str(tmp_path / "kelvin.csv")]
    assert again.rows[0]["status"] == "ok"


def test_rows_match_single_fits_and_keep_input_order():
    pulse = datasets.nhtsa_10146()
    others = [datasets.nhtsa_10146(ch) for ch in (94, 99)]
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many([pulse, *others], model="hybrid1", executor=pool, progress=False)
    single = cc.fit("hybrid1", pulse)
    assert res.rows[0]["sse"] == pytest.approx(single.statistics.sse, rel=1e-9)
    assert res.rows[0]["param_k1"] == pytest.approx(single.parameters["k1"], rel=1e-9)
    assert [r["status"] for r in res.rows] == ["ok"] * 3


def test_tables_are_written_atomically(tmp_path):
    res = cc.fit_many([datasets.nhtsa_10146()], model="kelvin", executor=ThreadPoolExecutor(1),
                      progress=False)
    csv_path = res.to_csv(tmp_path / "out.csv")
    header = open(csv_path).readline().strip().split(",")
    assert {"test", "model", "status", "param_k", "rmse", "error_time_of_max_crush_percent"} <= set(header)
    rows = json.loads(open(res.to_json(tmp_path / "out.json")).read())
    assert rows[0]["model"] == "kelvin" and rows[0]["status"] == "ok"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "out.json"]


def test_progress_callback_sees_every_test():
    seen = []
    cc.fit_many([datasets.nhtsa_10146()] * 3, model="spring-mass", executor=ThreadPoolExecutor(2),
                progress=lambda done, total, row: seen.append((done, total)))
    assert sorted(seen) == [(1, 3), (2, 3), (3, 3)]


def test_bad_batch_requests():
    with pytest.raises(ValueError, match="unknown model"):
        cc.fit_many([], model="hybrid3")
    with pytest.raises(TypeError, match="paths, BatchTest, Pulse or Kinematics"):
        cc.fit_many([42], model="kelvin")


def test_fit_many_on_a_local_dask_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = cc.fit_many([datasets.nhtsa_10146(), datasets.nhtsa_10146(94)], model="kelvin",
                          executor=client.get_executor(), progress=False)
    assert [r["status"] for r in res.rows] == ["ok", "ok"]
    assert res.rows[0]["sse"] == pytest.approx(cc.fit("kelvin", datasets.nhtsa_10146()).statistics.sse,
                                               rel=1e-9)


def test_rows_name_any_specification_and_hold_the_compared_metrics():
    truth = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=3e6, x_p=0.4)
    r = truth.crash(15.0, t=np.arange(0.0, 0.25, 1e-4))
    kin = cc.Kinematics(r.time, r.crush, r.velocity, r.acceleration, v0=15.0, mass=1500.0)
    with ThreadPoolExecutor(1) as pool:
        res = cc.fit_many([kin], model=cc.TwoPhase(cc.Kelvin), executor=pool, progress=False)
    row = res.rows[0]
    assert row["status"] == "ok" and row["model"] == "kelvin+unloading"
    assert row["param_x_p"] == pytest.approx(0.4, rel=1e-4)
    for key in cc.metrics.COMPARED:
        assert {f"test_{key}", f"model_{key}", f"error_{key}_percent"} <= set(row)


# ---------------------------------------------------------------------------
# finding the tests in folders

def _tsv_download(folder, spec=True, upper=False):
    """An NHTSA TSV download of test 10146 (channels 093, 094) in `folder`."""
    folder.mkdir(parents=True)
    for ch in ("093", "094"):
        lines = (datasets.path() / f"v10146.{ch}").read_text().split("\n")
        body = "Time (sec)\tACCEL (G's)\n" + "\n".join("\t".join(line.split())
                                                       for line in lines if line.strip())
        name = f"v10146tsv.{ch}"
        (folder / (name.upper() if upper else name)).write_text(body + "\n")
    if spec:
        shutil.copy(datasets.path() / "v10146.EV5", folder / ("V10146.EV5" if upper else "v10146.EV5"))
    return folder


def test_folders_are_searched_for_every_format(tmp_path):
    from crashctl.batch import find_tests

    root = tmp_path / "downloads"
    shutil.copytree(datasets.path(), root / "2018" / "v10146")          # one level deeper
    _tsv_download(root / "tsv")                                          # the TSV download
    _tsv_download(root / "bare", spec=False)                            # its channels only
    _tsv_download(root / "UPPER", upper=True)                           # V10146.EV5, V10146TSV.093
    cc.write_mme(datasets.nhtsa_10146(prepared=False), root / "mme" / "T1", test_number="T1")
    cc.write_mme(datasets.nhtsa_10146(prepared=False), root / "T2.zip", test_number="T2")
    (root / "table.TSV").write_text("time\tacceleration\n0\t0\n")
    (root / "notes.txt").write_text("not a test")
    (root / ".hidden").mkdir()
    shutil.copytree(datasets.path(), root / ".hidden" / "v10146")
    (root / "results.csv").write_text("test,model,status,error,v0\n")   # a batch's table
    side = root / "side-by-side"                                          # two specs in one folder
    side.mkdir()
    for f in datasets.path().iterdir():
        shutil.copy(f, side / f.name)
    shutil.copy(datasets.path() / "v10146.EV5", side / "v10147.EV5")
    found = [Path(p).relative_to(root).as_posix() for p in find_tests([root])]
    assert found == ["2018/v10146", "T2.zip", "UPPER", "bare", "mme/T1", "side-by-side/v10146.EV5",
                     "side-by-side/v10147.EV5", "table.TSV", "tsv"]
    # a test folder given directly is that test, a file is itself
    assert find_tests([root / "tsv", root / "notes.txt"]) == [root / "tsv", root / "notes.txt"]


def test_tsv_downloads_and_upper_case_names_are_fitted(tmp_path):
    _tsv_download(tmp_path / "tsv")
    _tsv_download(tmp_path / "UPPER", upper=True)
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many([tmp_path], model="kelvin", executor=pool, progress=False,
                          read_options={"channel": [93, 94], "average": True})
    direct = cc.fit("kelvin", datasets.nhtsa_10146([93, 94], average=True))
    assert [r["status"] for r in res.rows] == ["ok", "ok"], res.failures
    for row in res.rows:
        # TSV channels average like the EV5 download's
        assert row["channel"] == "093+094"
        assert row["param_k"] == pytest.approx(direct.parameters["k"], rel=1e-9)


# ---------------------------------------------------------------------------
# manifests: each test with its own data

def _kelvin_csv(path, k, v0, mass):
    r = cc.Kelvin(k=k, c=2.5e4, m=mass).crash(v0, t=np.arange(0.0, 0.25, 1e-4))
    np.savetxt(path, np.column_stack([r.time, r.acceleration / cc.G0]), delimiter=",",
               header="time,acceleration", comments="")


def test_a_manifest_gives_each_test_its_data(tmp_path):
    from crashctl.batch import BatchTest, read_manifest

    (tmp_path / "data").mkdir()
    _kelvin_csv(tmp_path / "data" / "slow.csv", 3e5, cc.kmh(40.0), 1500.0)
    _kelvin_csv(tmp_path / "data" / "fast.csv", 5e5, 20.0, 1.2e3)
    manifest = tmp_path / "tests.csv"
    manifest.write_text("# speeds and masses with their units\n"
                        "File, V0, Mass\n"
                        "data/slow.csv,40kmh,1.5t\n"
                        "\n"
                        "data/fast.csv, 44.74mph , 2645.5lb\n")
    tests = read_manifest(manifest)
    assert [t.path for t in tests] == [tmp_path / "data" / "slow.csv", tmp_path / "data" / "fast.csv"]
    assert tests[0].v0 == pytest.approx(cc.kmh(40.0)) and tests[0].mass == 1500.0
    assert tests[1].v0 == pytest.approx(20.0, rel=1e-4) and tests[1].mass == pytest.approx(1200.0, rel=1e-4)
    assert [t.line for t in tests] == [3, 5]
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many(tests, model="kelvin", executor=pool, progress=False,
                          prepare_options={"cfc": None})
    slow, fast = res.rows
    assert slow["status"] == fast["status"] == "ok", res.failures
    assert slow["param_k"] == pytest.approx(3e5, rel=1e-6)
    assert fast["param_k"] == pytest.approx(5e5, rel=1e-3)
    assert (slow["v0"], slow["mass"]) == (pytest.approx(cc.kmh(40.0)), 1500.0)
    assert fast["mass"] == pytest.approx(1200.0, rel=1e-4)
    assert slow["channel"] == "acceleration"
    # an empty cell takes the file's value, a channel cell chooses the channel
    manifest.write_text(f"file,v0,mass,channel\n{datasets.path()},,,94\n")
    (test,) = read_manifest(manifest)
    assert test == BatchTest(datasets.path(), None, None, 94)
    with ThreadPoolExecutor(1) as pool:
        row, = cc.fit_many([test], model="kelvin", executor=pool, progress=False).rows
    assert row["channel"] == "094" and row["v0"] == pytest.approx(cc.kmh(57.09))


@pytest.mark.parametrize("text, fragment, line", [
    ("file,v0,mass\na.csv,56.5,1719kg\n", "column 'v0': '56.5' has no unit: a speed takes km/h, m/s or mph", 2),
    ("file,v0,mass\na.csv,56.5kmh,1719\n", "'1719' has no unit: a mass takes kg, t or lb", 2),
    ("file,v0,mass\na.csv,56.5kg,1719kg\n", "unknown unit 'kg' for a speed", 2),
    ("file,v0,mass\na.csv,-5kmh,1719kg\n", "a speed must be positive", 2),
    ("file,v0\na.csv,56.5kmh\n", "missing mass", 1),
    ("file,v0,mass,speed\n", "unknown 'speed'", 1),
    ("file,v0,mass\na.csv,56.5kmh\n", "expected 3 cells", 2),
    ("file,v0,mass,channel\na.csv,56.5kmh,1t,time\n", "'time' is the time column", 2),
    ("file,v0,mass\n", "lists no tests", None),
    ("", "is empty", None),
])
def test_manifest_errors_name_the_line(tmp_path, text, fragment, line):
    from crashctl.batch import read_manifest

    (tmp_path / "m.csv").write_text(text)
    with pytest.raises(cc.CrashDataError, match=fragment) as info:
        read_manifest(tmp_path / "m.csv")
    assert info.value.line == line and info.value.path == str(tmp_path / "m.csv")


# ---------------------------------------------------------------------------
# rows and tables

def test_rows_carry_the_data_and_plain_reasons(folder):
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many([folder / "kelvin.csv", folder / "broken.csv"], model="kelvin", executor=pool, progress=False,
                          prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None})
    by_name = {Path(r["test"]).name: r for r in res.rows}
    ok, broken = by_name["kelvin.csv"], by_name["broken.csv"]
    assert list(ok)[:7] == ["test", "model", "status", "error", "v0", "mass", "channel"]
    assert (ok["v0"], ok["mass"], ok["channel"]) == (15.0, 1500.0, "acceleration")
    assert (broken["v0"], broken["mass"]) == (15.0, 1500.0)       # what was asked for
    assert broken["error"].startswith(str(folder / "broken.csv") + ", line 2: ")
    for row in res.failures:
        assert "Error" not in row["error"] and "Exception" not in row["error"]


def test_a_bug_is_reported_as_a_sentence():
    from crashctl.batch import plain_error

    assert plain_error(KeyError("x")) == "crashctl failed unexpectedly ('x'); please report it"
    assert plain_error(cc.CrashDataError("no speed\ngiven", "a.csv")) == "a.csv: no speed given"
    assert plain_error(PermissionError(13, "Permission denied", "out.csv")) == \
        "out.csv: Permission denied"


def test_tables_never_replace_an_input_or_a_foreign_file(tmp_path, folder):
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many([folder / "kelvin.csv", folder / "broken.csv"], model="kelvin",
                          executor=pool, progress=False,
                          prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None})
    text = res.to_csv()
    assert text.startswith("test,model,status,error,v0,mass,channel,") and text.count("\n") == 3
    target = tmp_path / "results.csv"
    assert res.to_csv(target) == str(target) and target.read_text() == text
    assert res.to_csv(target) == str(target)                  # its own table: replaced
    before = (folder / "kelvin.csv").read_text()
    for force in (False, True):
        with pytest.raises(ValueError, match="is a test of this batch"):
            res.to_csv(folder / "kelvin.csv", force=force)
    assert (folder / "kelvin.csv").read_text() == before
    mine = tmp_path / "mine.csv"
    mine.write_text("my,own\n1,2\n")
    with pytest.raises(FileExistsError, match="not a results table"):
        res.to_csv(mine)
    with pytest.raises(FileExistsError, match="not a results table"):
        res.to_json(mine)
    assert mine.read_text() == "my,own\n1,2\n"
    res.to_csv(mine, force=True)
    assert mine.read_text() == text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.csv", "results.csv"]


def test_to_pandas(folder):
    pd = pytest.importorskip("pandas")
    with ThreadPoolExecutor(2) as pool:
        res = cc.fit_many([folder / "kelvin.csv", folder / "broken.csv"], model="kelvin",
                          executor=pool, progress=False,
                          prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None})
    frame = res.to_pandas()
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == res.columns
    assert list(frame["status"]) == ["ok", "failed"]
    assert frame.loc[0, "param_k"] == pytest.approx(3e5, rel=1e-6)


def test_workers_are_at_most_the_cpus():
    from crashctl.batch import cpu_count

    res = cc.fit_many([datasets.nhtsa_10146()], model="spring-mass", workers=10 * cpu_count() + 1,
                      progress=False)
    assert res.rows[0]["status"] == "ok"
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="at least 1"):
            cc.fit_many([datasets.nhtsa_10146()], model="spring-mass", workers=bad)


# ---------------------------------------------------------------------------
# surviving workers and Ctrl-C

from crashctl.batch import _fit_one as _real_fit_one  # noqa: E402


def _killing_fit(item, *args):
    """The batch's fit, but a test named 'kill...' kills its worker process."""
    if Path(str(getattr(item, "path", item))).name.startswith("kill"):
        os.kill(os.getpid(), signal.SIGKILL)
    return _real_fit_one(item, *args)


def test_a_killed_worker_costs_only_its_test(tmp_path, monkeypatch):
    from crashctl import batch

    for name in ("a", "kill", "b", "c", "d"):
        _kelvin_csv(tmp_path / f"{name}.csv", 3e5, 15.0, 1500.0)
    monkeypatch.setattr(batch, "_fit_one", _killing_fit)
    seen = []
    res = cc.fit_many([tmp_path], model="kelvin", workers=2, progress=lambda *a: seen.append(a[0]),
                      prepare_options={"v0": 15.0, "mass": 1500.0, "cfc": None})
    status = {Path(r["test"]).name: r["status"] for r in res.rows}
    assert status == {"a.csv": "ok", "b.csv": "ok", "c.csv": "ok", "d.csv": "ok",
                      "kill.csv": "failed"}
    (killed,) = res.failures
    assert killed["error"] == ("the worker process fitting this test crashed (killed by SIGKILL), "
                               "and again when it was tried alone in a fresh process "
                               "(out of memory?)")
    assert sorted(seen) == [1, 2, 3, 4, 5]


def test_ctrl_c_keeps_the_finished_rows():
    from crashctl.batch import BatchInterrupted

    def stop_after_two(done, total, row):
        if done == 2:
            raise KeyboardInterrupt

    tests = [datasets.nhtsa_10146()] * 5
    with ThreadPoolExecutor(1) as pool, pytest.raises(BatchInterrupted) as info:
        cc.fit_many(tests, model="spring-mass", executor=pool, progress=stop_after_two)
    assert isinstance(info.value, KeyboardInterrupt)
    result = info.value.result
    assert [r["status"] for r in result.rows] == ["ok", "ok"] + ["interrupted"] * 3
    assert result.interrupted and len(result.failures) == 3
    assert result.rows[2]["error"] == "not fitted: the batch was interrupted"
