"""The report's pulse severity, barrier force and occupant sections."""

import io
import json

import numpy as np
import pytest

import crashctl as cc
from crashctl import occupant, report
from crashctl.cli import main
from crashctl.datasets.occupants import nhtsa_10146_chest
from crashctl.errors import CrashDataError, FitError
from crashctl.units import G0

MODELS = ("kelvin", "hybrid1")


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    status = main([str(a) for a in argv], stdout=out, stderr=err)
    return status, out.getvalue(), err.getvalue()


def results(folder):
    return json.loads((folder / "results.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def builtin():
    return cc.datasets.nhtsa_10146()


@pytest.fixture(scope="module")
def comparison(builtin):
    return cc.compare(builtin, models=MODELS)


@pytest.fixture(scope="module")
def found(builtin):
    return report.find_channels(builtin)


@pytest.fixture(scope="module")
def built(tmp_path_factory, builtin, comparison, found):
    """The built-in test's report, with its barrier force and chest channels found."""
    folder = tmp_path_factory.mktemp("channels") / "r"
    report.write_report(builtin, folder, models=MODELS, comparison=comparison, channels=found)
    return folder, results(folder), (folder / "summary.md").read_text(encoding="utf-8")


def section(text, heading):
    return text.split(f"## {heading}", 1)[1].split("\n## ", 1)[0]


# ---------------------------------------------------------------------------
# pulse severity

def test_the_severity_table_states_the_test_and_each_model(built, builtin, comparison):
    _, data, text = built
    s = builtin.integrate().severity
    table = section(text, "Pulse severity")
    assert (f"| test | {s.olc_g:.4g} | {1e3 * s.olc.t1:.4g} | {1e3 * s.olc.t2:.4g} | "
            f"{s.esw_g:.4g} | {s.mean_deceleration_to_stop_g:.4g} | "
            f"{1e3 * s.time_to_zero_velocity:.4g} | {s.max_crush:.4g} |") in table
    assert data["test"]["severity"]["olc"] == pytest.approx(s.olc.value, rel=1e-12)
    assert data["test"]["severity"]["esw"] == pytest.approx(s.esw, rel=1e-12)
    for r in comparison:
        m = r.response.severity
        assert f"| {r.model.name} | {m.olc_g:.4g} |" in table
        assert data["models"][r.model.name]["severity"]["olc"] == pytest.approx(m.olc.value,
                                                                                  rel=1e-12)
        assert data["models"][r.model.name]["severity_reason"] is None


def test_a_model_whose_severity_fails_gets_a_dash(monkeypatch, builtin, comparison):
    real = report.pulse_severity

    def failing(kin):
        if getattr(getattr(kin, "model", None), "name", None) == "hybrid1":
            raise CrashDataError("no velocity zero in the response")
        return real(kin)

    monkeypatch.setattr(report, "pulse_severity", failing)
    kin = builtin.integrate()
    channels = report.Channels(kin, comparison)
    table = section(report.summary_markdown(kin, comparison, channels=channels),
                    "Pulse severity")
    assert "| hybrid1 | — | — | — | — | — | — | — | not computed: no velocity zero" in table
    assert f"| test | {kin.severity.olc_g:.4g} |" in table
    data = report.results_dict(kin, comparison, channels=channels)
    assert data["models"]["hybrid1"]["severity"] is None
    assert "no velocity zero" in data["models"]["hybrid1"]["severity_reason"]
    assert data["models"]["kelvin"]["severity"]["olc"] is not None


# ---------------------------------------------------------------------------
# barrier force

def test_the_builtin_test_finds_its_barrier_force_and_chests(found):
    assert found.barrier is not None and len(found.barrier.channels) == 176
    assert [label for label, _ in found.chests] == ["DRIVER CHEST X (013)",
                                                    "PASSENGER CHEST X (059)"]


def test_the_barrier_section_balances_momentum_and_energy(built, builtin):
    folder, data, text = built
    b = data["barrier"]
    kin = builtin.integrate()
    force = cc.datasets.nhtsa_10146_barrier_force()
    t_s = kin.metrics.separation_time
    assert b["impulse"] == pytest.approx(force.impulse(stop=t_s), rel=1e-12)
    assert b["momentum_change"] == pytest.approx(kin.mass * kin.metrics.delta_v, rel=1e-12)
    assert b["impulse_ratio"] == pytest.approx(1.03, abs=0.01)
    curve = cc.force_deflection(kin, force)
    assert b["test"]["energy_to_max_crush"] == pytest.approx(curve.energy, rel=1e-9)
    assert b["test"]["kinetic_energy"] == pytest.approx(0.5 * kin.mass * kin.v0 ** 2)
    assert f"| impulse / m·ΔV | {b['impulse_ratio']:.4f} | |" in section(
        text, "Barrier force and force–deflection")
    assert set(b["models"]) == set(MODELS)
    assert (folder / "force_deflection.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_barrier_file_gives_an_impulse_ratio_near_one(tmp_path):
    folder = tmp_path / "r"
    status, out, err = run("report", "builtin", "--barrier", cc.datasets.barrier_path(),
                           "--no-occupants", "--no-figures", "--models", "kelvin", "-q",
                           "--out", folder)
    assert status == 0, err
    data = results(folder)
    assert data["barrier"]["measured"] and data["barrier"]["channels"] == 176
    assert abs(data["barrier"]["impulse_ratio"] - 1) < 0.05
    assert data["barrier"]["source"] == str(cc.datasets.barrier_path())
    assert data["occupants"] == []
    assert "## Occupants" not in (folder / "summary.md").read_text(encoding="utf-8")


def test_cli_barrier_file_is_checked_before_any_work(tmp_path):
    short = tmp_path / "force.csv"
    force = cc.datasets.nhtsa_10146_barrier_force()
    np.savetxt(short, np.column_stack([force.time[:300], force.force[:300]]), delimiter=",",
               header="time,force", comments="")
    status, out, err = run("report", "--barrier", short, "--out", tmp_path / "r", "-q")
    assert status == 2 and out == "" and "does not cover the crash" in err
    status, out, err = run("report", "builtin", "builtin", "--barrier", short,
                           "--out", tmp_path / "r", "-q")
    assert status == 2 and "is the force record of one test" in err
    assert not (tmp_path / "r").exists()


def test_without_a_measured_force_the_figure_is_m_a(tmp_path):
    crash = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    folder = report.write_report(crash, tmp_path / "r", models=("kelvin",))
    data = results(folder)
    assert "force_deflection.png" in data["files"] and "occupants.png" not in data["files"]
    assert not data["barrier"]["measured"] and data["barrier"]["impulse"] is None
    assert data["barrier"]["test_inertial"]["energy_ratio"] == pytest.approx(1.0, abs=1e-3)
    text = (folder / "summary.md").read_text(encoding="utf-8")
    assert "No barrier force measured: the test's force–deflection curve is m·(−a)" in text


# ---------------------------------------------------------------------------
# occupants

def test_the_occupant_section_states_the_measured_chest_peak(built):
    folder, data, text = built
    occupants = {o["channel"]: o for o in data["occupants"]}
    assert set(occupants) == {"013", "059"}
    for seat, code in (("driver", "013"), ("passenger", "059")):
        chest = nhtsa_10146_chest(seat)
        peak = float(-chest.acceleration.min())
        o = occupants[code]
        assert o["measured_peak_chest_deceleration"] == pytest.approx(peak, rel=2e-3)
        assert o["measured_time_of_peak"] == pytest.approx(
            float(chest.time[np.argmin(chest.acceleration)]), abs=2e-4)
        assert o["engagement_velocity"] > 0
        assert o["prediction"]["vehicle_model"] == data["best"]
        assert o["prediction"]["peak_chest_deceleration"] > 0
        assert f"| {o['label']} | {o['measured_peak_chest_deceleration'] / G0:.4g} |" in \
            section(text, "Occupants")
    assert (folder / "occupants.png").read_bytes()[:4] == b"\x89PNG"


def test_a_failed_occupant_fit_is_a_row_with_its_reason(monkeypatch, builtin, comparison,
                                                        found):
    def failing(*args, **kwargs):
        raise FitError("no start gives a finite residual")

    monkeypatch.setattr(occupant, "fit_occupant", failing)
    kin = builtin.integrate()
    found = report.TestChannels(chests=found.chests[:1])
    channels = report.Channels(kin, comparison, pulse=builtin, found=found)
    text = section(report.summary_markdown(kin, comparison, channels=channels), "Occupants")
    assert "| DRIVER CHEST X (013) | — | — | — | — | — | not fitted: no start gives a finite " \
           "residual |" in text
    data = report.results_dict(kin, comparison, channels=channels)
    assert data["occupants"][0]["reason"] == "no start gives a finite residual"


def test_an_nhtsa_zip_has_its_barrier_force_found():
    from crashctl.io import read_test

    pulse, _ = read_test(str(cc.datasets.barrier_path()), channel=95)
    found = report.find_channels(pulse.prepare(60), occupants=False)
    assert found.barrier is not None and len(found.barrier.channels) == 176
    assert found.barrier_reason is None and found.chests == []
