"""Batch fitting over executors: process pool, threads, Dask; failures recorded, never fatal."""

import json
import shutil
from concurrent.futures import ThreadPoolExecutor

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
    with pytest.raises(TypeError, match="paths, Pulse or Kinematics"):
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
