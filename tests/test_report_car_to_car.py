"""``crashctl report`` on a car-to-car test: two measured vehicles, their relative motion.

The tests are synthetic: two Kelvin cars collided by `crashctl.collide`,
sampled at 10 kHz like an NHTSA test and written as a two-vehicle EV5 test
(the structure of the shipped test 10146) or as two CSV pulses. The
report's numbers are checked against the collision's own.
"""

import csv
import json

import numpy as np
import pytest

import crashctl as cc
from crashctl import report
from crashctl.cli import main
from crashctl.io.nhtsa import nhtsa_vehicles, read_nhtsa

CAR_A = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
CAR_B = cc.Kelvin(k=1.2e6, c=3e4, m=2000.0)
V_A, V_B = 50.0, 30.0          # km/h, toward each other
DT = 1e-4                      # 10 kHz, as NHTSA records
FIRST, LAST = -500, 2999       # sample numbers of the record, as test 10146's
# Unfiltered (--cfc none), the measured kinematics are the collision's, sampled and
# integrated by the trapezoidal rule: events to a fraction of a sample, speeds to 1e-3 m/s.
TIME_TOL = 0.2 * DT
# after the end of contact the sampled acceleration is exactly zero, so the measured end of
# contact is the first sample of free flight: up to one sample late
SEPARATION_TOL = DT
SPEED_TOL = 1e-3
# CFC 60 smooths the Kelvin dampers' force step at first contact and the kink at the end of
# contact, which it spreads over some 2 ms
FILTERED_TIME_TOL = 1e-3
FILTERED_SEPARATION_TOL = 2e-3
FILTERED_REL = 0.02


def run(*argv):
    import io

    out, err = io.StringIO(), io.StringIO()
    status = main([str(a) for a in argv], stdout=out, stderr=err)
    return status, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def collision():
    t = np.arange(0, LAST + 1) * DT
    return cc.collide(CAR_A, CAR_B, cc.kmh(V_A), cc.kmh(V_B), t=t)


def _pulse_g(response_side):
    """The side's acceleration [g] over the whole record, zero before first contact."""
    pre = np.zeros(-FIRST)
    return np.concatenate([pre, response_side.acceleration / cc.G0])


def _instrument(vehicle, curve, speed, description):
    fields = [str(vehicle), str(curve), "AC", "NA", "FLLR", "XG", "SEC", "G'S", "2800",
              "MFG: SYNTHETIC", "01/JAN/2020", "800", "21", f"{speed:.2f}", str(FIRST), str(LAST),
              "100", "AM", "P", description]
    return "|".join(fields)


def _vehicle_row(vehicle, mass, speed):
    # 42 fields at least: field 11 the test weight [kg], field 42 the vehicle's speed [km/h]
    fields = [""] * 44
    fields[0], fields[1], fields[3] = str(vehicle), "16", "2018"
    fields[10] = f"{mass:g}"
    fields[41] = f"{speed:.2f}"
    return "|".join(fields)


def write_ev5(folder, collision, *, speed_b=V_B, mass_b=CAR_B.m, curves=(93, 193),
              with_b=True):
    """A two-vehicle NHTSA test 99001 in `folder`: spec and the two vehicles' channel files."""
    folder.mkdir(parents=True, exist_ok=True)
    test = ["V5", "SYNTHETIC HEAD-ON TEST OF TWO VEHICLES", "VEHICLE CRASHWORTHINESS", "01/JAN/2020",
            "LAB", "X", "Y", "VTV", "VTB", "CON", "DRY", "22", "OTH", "OTH",
            f"{V_A + V_B:.2f}", "0", "0", "0", "634", "DAS"]
    lines = ["# Source: NHTSA Vehicle Database - Test Number: 99001", "----- EV5 -----",
             "----- TEST -----", "|".join(test), "----- VEHICLE -----",
             _vehicle_row(1, CAR_A.m, V_A), _vehicle_row(2, mass_b, speed_b),
             "----- BARRIER -----", "----- OCCUPANT -----", "----- RESTRAINT -----",
             "----- INSTRUMENTATION -----",
             _instrument(1, curves[0], V_A, "LEFT REAR SEAT CROSSMEMBER X"),
             _instrument(2, curves[1], speed_b, "LEFT REAR SEAT CROSSMEMBER X"),
             "----- END -----"]
    (folder / "v99001.EV5").write_text("\n".join(lines) + "\n", encoding="latin-1")
    t = np.arange(FIRST, LAST + 1) * DT
    sides = [(curves[0], collision.a)] + ([(curves[1], collision.b)] if with_b else [])
    for curve, side in sides:
        data = np.column_stack([t, _pulse_g(side)])
        np.savetxt(folder / f"v99001.{curve:03d}", data, fmt=("%.6f", "%.9g"), delimiter="\t")
    return folder


def write_csv(path, side):
    t = np.arange(FIRST, LAST + 1) * DT
    np.savetxt(path, np.column_stack([t, _pulse_g(side)]), fmt="%.9g", delimiter=",",
               header="time,acceleration", comments="")
    return path


def results(folder):
    return json.loads((folder / "results.json").read_text(encoding="utf-8"))


def check_against(r, collision, time_tol=TIME_TOL, speed_tol=SPEED_TOL, rel=0.0,
                  separation_tol=SEPARATION_TOL):
    c, a, b = r["collision"], r["vehicles"]["a"], r["vehicles"]["b"]
    assert c["closing_speed_kmh"] == pytest.approx(V_A + V_B, abs=1e-9)
    assert c["time_of_common_velocity"] == pytest.approx(collision.time_of_common_velocity,
                                                         abs=time_tol)
    assert c["separation_time"] == pytest.approx(collision.metrics.separation_time,
                                                 abs=max(time_tol, separation_tol))
    assert c["restitution"] == pytest.approx(collision.restitution,
                                             abs=speed_tol / collision.closing_speed, rel=rel)
    assert a["delta_v"] == pytest.approx(collision.a.delta_v, abs=speed_tol, rel=rel)
    assert b["delta_v"] == pytest.approx(collision.b.delta_v, abs=speed_tol, rel=rel)
    assert c["max_mutual_crush"] == pytest.approx(collision.max_mutual_crush, abs=1e-5, rel=rel)
    mu = CAR_A.m * CAR_B.m / (CAR_A.m + CAR_B.m)
    assert c["reduced_mass"] == pytest.approx(mu, rel=1e-12)
    assert c["energy_absorbed"] == pytest.approx(collision.energy_absorbed, rel=1e-12)
    assert c["energy_dissipated"] == pytest.approx(
        (1 - c["restitution"] ** 2) * c["energy_absorbed"], rel=1e-12)
    assert c["energy_dissipated"] == pytest.approx(collision.energy_dissipated, rel=max(rel, 1e-4))


# ---------------------------------------------------------------------------
# the synthetic EV5 is what the reader reads

def test_the_synthetic_ev5_reads_as_two_vehicles(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    found = nhtsa_vehicles(folder)
    assert list(found) == [1, 2] and all(v["pulse"] for v in found.values())
    assert found[2]["mass"] == CAR_B.m and found[2]["speed"] == pytest.approx(cc.kmh(V_B))
    b = read_nhtsa(folder, vehicle=2)
    assert b.mass == CAR_B.m and b.v0 == pytest.approx(cc.kmh(V_B))
    np.testing.assert_allclose(b.acceleration[-FIRST:], collision.b.acceleration, rtol=1e-8,
                               atol=1e-9)


# ---------------------------------------------------------------------------
# the report of an EV5 test of two vehicles

def test_report_of_a_two_vehicle_ev5_matches_the_collision(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    status, out, err = run("report", folder, "--out", tmp_path / "r", "--cfc", "none")
    assert status == 0, err
    target = tmp_path / "r"
    assert out.strip() == str(target.resolve())
    r = results(target)
    assert r["kind"] == "car-to-car" and r["models"] == {}
    assert sorted(r["files"]) == sorted(["summary.md", "results.json", "timeseries.csv",
                                         "car_to_car.png"])
    assert sorted(p.name for p in target.iterdir()) == sorted(r["files"])
    assert r["vehicles"]["a"]["mass"] == CAR_A.m and r["vehicles"]["b"]["mass"] == CAR_B.m
    check_against(r, collision)
    a, b = r["vehicles"]["a"], r["vehicles"]["b"]
    # the pulses are sampled, so the peaks are those of the samples (interpolated between them)
    assert a["peak_deceleration"] == pytest.approx(collision.a.peak_deceleration, rel=2e-3)
    assert b["peak_deceleration"] == pytest.approx(collision.b.peak_deceleration, rel=2e-3)
    assert r["collision"]["momentum_balance"] == pytest.approx(1.0, abs=1e-4)
    assert r["collision"]["kinetic_energy_lost"] == pytest.approx(
        r["collision"]["energy_dissipated"], rel=1e-4)
    summary = (target / "summary.md").read_text(encoding="utf-8")
    assert summary.startswith("# Car-to-car crash report: 99001")
    assert f"| time of common velocity | {r['collision']['time_of_common_velocity'] * 1e3:.4g} | ms |" \
        in summary
    assert f"| {r['collision']['restitution']:.4g} |" in summary
    for side in (a, b):
        assert f"| {side['delta_v'] * 3.6:.4g} |" in summary
    assert "maximum dynamic crush" not in summary and "## Ranking" not in summary
    assert "vehicle 1" in err and "vehicle 2" in err and "no models fitted" in err


def test_the_timeseries_holds_both_vehicles_and_the_mutual_crush(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    status, _, err = run("report", folder, "--out", tmp_path / "r", "--cfc", "none",
                         "--no-figures")
    assert status == 0, err
    path = tmp_path / "r" / "timeseries.csv"
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    assert header == ["time [s]", "a acceleration [m/s²]", "a velocity [m/s]",
                      "a displacement [m]", "b acceleration [m/s²]", "b velocity [m/s]",
                      "b displacement [m]", "closing velocity [m/s]", "mutual crush [m]"]
    data = dict(zip(header, np.loadtxt(path, delimiter=",", skiprows=1).T))
    # opposite directions: the mutual crush is a's travel less b's, b's counted in a's direction
    np.testing.assert_allclose(data["mutual crush [m]"],
                               data["a displacement [m]"] - (-data["b displacement [m]"]),
                               atol=1e-9)
    np.testing.assert_allclose(data["mutual crush [m]"], collision.mutual_crush, atol=2e-5)
    np.testing.assert_allclose(data["b velocity [m/s]"], collision.b.velocity, atol=SPEED_TOL)
    assert results(tmp_path / "r")["files"] == ["summary.md", "results.json", "timeseries.csv"]


def test_report_filtered_at_cfc60_stays_close(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    status, _, err = run("report", folder, "--out", tmp_path / "r", "--no-figures")
    assert status == 0, err
    r = results(tmp_path / "r")
    assert r["options"]["cfc"] == 60.0
    check_against(r, collision, time_tol=FILTERED_TIME_TOL, speed_tol=SPEED_TOL,
                  rel=FILTERED_REL, separation_tol=FILTERED_SEPARATION_TOL)


def test_a_struck_vehicle_at_rest(tmp_path):
    t = np.arange(0, LAST + 1) * DT
    parked = cc.collide(CAR_A, CAR_B, cc.kmh(V_A), 0.0, t=t)
    folder = write_ev5(tmp_path / "v99001", parked, speed_b=0.0)
    status, _, err = run("report", folder, "--out", tmp_path / "r", "--cfc", "none",
                         "--no-figures")
    assert status == 0, err
    r = results(tmp_path / "r")
    assert r["vehicles"]["b"]["speed"] == 0.0
    assert r["collision"]["time_of_common_velocity"] == pytest.approx(
        parked.time_of_common_velocity, abs=TIME_TOL)
    assert r["collision"]["restitution"] == pytest.approx(parked.restitution, abs=1e-4)
    assert r["vehicles"]["b"]["delta_v"] == pytest.approx(parked.b.delta_v, abs=SPEED_TOL)


def test_a_wrong_mass_shows_in_the_momentum_balance(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    status, _, err = run("report", folder, "--out", tmp_path / "r", "--cfc", "none",
                         "--partner-mass", "3000kg", "--no-figures")
    assert status == 0, err
    r = results(tmp_path / "r")
    assert r["vehicles"]["b"]["mass"] == 3000.0
    assert r["collision"]["momentum_balance"] == pytest.approx(2000.0 / 3000.0, rel=1e-3)
    assert any("momentum is not conserved" in note for note in r["notes"])


# ---------------------------------------------------------------------------
# --partner: the other vehicle's pulse from a file of its own

def test_report_with_a_partner_csv(tmp_path, collision):
    a = write_csv(tmp_path / "a.csv", collision.a)
    b = write_csv(tmp_path / "b.csv", collision.b)
    status, _, err = run("report", a, "--v0", f"{V_A}kmh", "--mass", "1500kg", "--partner", b,
                         "--partner-v0", f"{V_B}kmh", "--partner-mass", "2t", "--cfc", "none",
                         "--out", tmp_path / "r")
    assert status == 0, err
    r = results(tmp_path / "r")
    assert r["vehicles"]["a"]["source"] == str(a) and r["vehicles"]["b"]["source"] == str(b)
    assert r["vehicles"]["b"]["label"] == "partner"
    check_against(r, collision)
    assert (tmp_path / "r" / "car_to_car.png").stat().st_size > 0


def test_a_partner_pulse_on_another_time_base_is_resampled(tmp_path, collision):
    a = write_csv(tmp_path / "a.csv", collision.a)
    t = np.arange(0, 1501) * 2 * DT
    slow = cc.collide(CAR_A, CAR_B, cc.kmh(V_A), cc.kmh(V_B), t=t)
    b = tmp_path / "b.csv"
    np.savetxt(b, np.column_stack([t, slow.b.acceleration / cc.G0]), fmt="%.9g", delimiter=",",
               header="time,acceleration", comments="")
    status, _, err = run("report", a, "--v0", f"{V_A}kmh", "--mass", "1500kg", "--partner", b,
                         "--partner-v0", f"{V_B}kmh", "--partner-mass", "2000kg", "--cfc",
                         "none", "--no-figures", "--out", tmp_path / "r")
    assert status == 0, err
    # b's samples are 0.2 ms apart: its first sample of free flight is up to 0.2 ms late
    check_against(results(tmp_path / "r"), collision, speed_tol=5e-3, separation_tol=2 * DT)


# ---------------------------------------------------------------------------
# errors

def one_line_error(status, out, err, *fragments):
    assert status == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("crashctl: error: "), err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_a_partner_without_speed_is_an_error(tmp_path, collision):
    a = write_csv(tmp_path / "a.csv", collision.a)
    b = write_csv(tmp_path / "b.csv", collision.b)
    one_line_error(*run("report", a, "--v0", "50kmh", "--mass", "1500kg", "--partner", b,
                        "--partner-mass", "2000kg", "--out", tmp_path / "r"),
                   "--partner", "no impact speed", "--partner-v0", "0kmh")
    one_line_error(*run("report", a, "--v0", "50kmh", "--mass", "1500kg", "--partner", b,
                        "--partner-v0", "30kmh", "--out", tmp_path / "r"),
                   "no test mass", "--partner-mass")
    one_line_error(*run("report", a, "--partner", b, "--partner-v0", "30kmh",
                        "--partner-mass", "2t", "--out", tmp_path / "r"),
                   "a.csv", "no impact speed", "--v0")
    one_line_error(*run("report", a, "--v0", "50kmh", "--mass", "1500kg", "--partner", b,
                        "--partner-v0", "30", "--partner-mass", "2t", "--out", tmp_path / "r"),
                   "--partner-v0")
    assert not (tmp_path / "r").exists()


def test_partner_options_need_a_car_to_car_test(tmp_path, collision):
    a = write_csv(tmp_path / "a.csv", collision.a)
    one_line_error(*run("report", a, "--v0", "50kmh", "--mass", "1500kg", "--partner-v0",
                        "30kmh", "--out", tmp_path / "r"),
                   "--partner-v0", "car-to-car")
    one_line_error(*run("report", a, a, "--partner", a, "--out", tmp_path / "r"),
                   "--partner", "one FILE")
    one_line_error(*run("report", "--partner", a, "--out", tmp_path / "r"),
                   "--partner", "built-in")


def test_fitting_options_are_refused_in_car_to_car_mode(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    one_line_error(*run("report", folder, "--models", "kelvin", "--out", tmp_path / "r"),
                   "--models", "no model is fitted")
    one_line_error(*run("report", folder, "--partner", folder / "v99001.093",
                        "--out", tmp_path / "r"),
                   "two vehicles", "leave out --partner")


def test_a_two_vehicle_test_among_others_is_an_error(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    one_line_error(*run("report", folder, "builtin", "--out", tmp_path / "r"),
                   "car-to-car", "alone")


def test_vehicles_that_never_reach_a_common_velocity(tmp_path, collision):
    folder = write_ev5(tmp_path / "v99001", collision)
    # a tenfold speed: the measured pulses cannot stop it within the record
    one_line_error(*run("report", folder, "--v0", "500kmh", "--cfc", "none",
                        "--out", tmp_path / "r"),
                   "never reach a common velocity")


def test_a_two_vehicle_test_with_one_pulse_is_not_car_to_car(tmp_path, collision):
    # with vehicle 2's file missing the test is not recognised as car-to-car
    folder = write_ev5(tmp_path / "v99001", collision, with_b=False)
    assert [v["pulse"] for v in nhtsa_vehicles(folder).values()] == [True, False]
    one_line_error(*run("report", folder, "--partner-v0", "30kmh", "--out", tmp_path / "r"),
                   "--partner-v0", "car-to-car")


def test_car_to_car_api_checks_its_speeds(collision):
    t = collision.time
    a = cc.Pulse(t, collision.a.acceleration, v0=cc.kmh(V_A), mass=CAR_A.m)
    b = cc.Pulse(t, collision.b.acceleration, mass=CAR_B.m)
    with pytest.raises(cc.CrashDataError, match="vehicle 2: no impact speed"):
        report.CarToCar(a, b)
    with pytest.raises(cc.CrashDataError, match="at rest"):
        report.CarToCar(a, b, v_a=0.0, v_b=0.0)
    test = report.CarToCar(a, b, v_b=cc.kmh(V_B))
    assert test.common_velocity == pytest.approx(
        np.interp(collision.time_of_common_velocity, t, collision.a.velocity), abs=1e-3)


def test_a_barrier_report_of_one_vehicle_of_two_says_so(tmp_path, collision):
    # vehicle 2's file missing: a barrier report of vehicle 1, with a warning that names
    # the way to the car-to-car report (it may still fail: a struck car need not stop)
    folder = write_ev5(tmp_path / "v99001", collision, with_b=False)
    status, out, err = run("report", folder, "--cfc", "none", "--no-figures",
                           "--models", "kelvin", "--out", tmp_path / "r")
    warning = [line for line in err.splitlines() if line.startswith("crashctl: warning:")]
    assert len(warning) == 1, err
    assert "lists 2 vehicles, but only vehicle 1's pulse is on disk" in warning[0]
    assert "--partner FILE" in warning[0]
    assert err.index("crashctl: warning:") < (err.index("crashctl: error:")
                                              if "crashctl: error:" in err else len(err))


def test_a_zipped_two_vehicle_download_is_a_car_to_car_test(tmp_path, collision):
    # NHTSA downloads come as archives: the same test zipped gives the same report
    import zipfile

    from crashctl.io import read_test
    from crashctl.io.crashtest import vehicles_of

    folder = write_ev5(tmp_path / "v99001", collision)
    archive = tmp_path / "v99001.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in sorted(folder.iterdir()):
            z.write(f, f"v99001/{f.name}")
    assert vehicles_of(archive) == nhtsa_vehicles(folder)
    b, source = read_test(archive, vehicle=2)
    assert b.v0 == pytest.approx(cc.kmh(V_B)) and b.mass == CAR_B.m
    np.testing.assert_array_equal(b.acceleration, read_nhtsa(folder, vehicle=2).acceleration)
    status, out, err = run("report", archive, "--out", tmp_path / "z", "--cfc", "none",
                           "--no-figures")
    assert status == 0, err
    zipped = results(tmp_path / "z")
    assert zipped["kind"] == "car-to-car"
    status, out, err = run("report", folder, "--out", tmp_path / "f", "--cfc", "none",
                           "--no-figures")
    assert status == 0, err
    assert zipped["collision"] == results(tmp_path / "f")["collision"]
    # a vehicle number of a format that holds one is refused, naming the file
    with pytest.raises(cc.CrashDataError, match="v99001.093.*vehicle = 2 picks a vehicle"):
        read_test(folder / "v99001.093", vehicle=2)
