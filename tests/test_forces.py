"""Barrier force records, force–deflection curves and the models' barrier forces.

The measured checks are momentum balances: over the contact, the impulse of
the summed barrier force must equal the test mass times the velocity change
of the car integrated from its accelerometer. Measured (bias removed, CFC 60,
from impact to the pulse's separation): NHTSA 10146 (channel 093, 1719 kg)
32.39 kN·s against m·ΔV = 31.40 kN·s, +3.2 %; NHTSA 8545 (crossmember mean,
1664 kg) 31.15 kN·s against 28.71 kN·s, +8.5 %. The tolerances below are 5 %
and 10 %: a load-cell wall and an accelerometer of one test agree to a few
per cent, and the processed 8545 curves of the source less well.
"""

import dataclasses
import zipfile

import numpy as np
import pytest
from scipy.integrate import solve_ivp, trapezoid

import crashctl as cc
from crashctl import datasets
from crashctl.errors import CrashDataError, ModelError
from crashctl.forces import (BarrierForce, force_deflection, plot_force_deflection,
                             read_barrier_force)

CELLS = tuple(range(107, 633, 3))


@pytest.fixture(scope="module")
def force_10146():
    return datasets.nhtsa_10146_barrier_force()


@pytest.fixture(scope="module")
def pulse_10146():
    return datasets.nhtsa_10146()


def _member(name):
    with zipfile.ZipFile(datasets.barrier_path()) as zf:
        return zf.read(name).decode("latin-1")


def _columns(text):
    values = np.array(text.split(), dtype=float).reshape(-1, 2)
    return values[:, 0], values[:, 1]


def _nhtsa_folder(folder, curves, edit=None, listed=()):
    """An NHTSA test folder of test 10146 whose spec lists only `curves` (their files
    copied, changed by `edit`) and the rows of `listed` (without files)."""
    spec = _member("v10146.EV5")
    lines, inside = [], False
    for line in spec.splitlines():
        if line.startswith("-----"):
            inside = "INSTRUMENTATION" in line
        elif inside and int(line.split("|")[1]) not in curves + tuple(listed):
            continue
        lines.append(line)
    (folder / "v10146.EV5").write_text("\n".join(lines) + "\n", encoding="latin-1")
    for curve in curves:
        text = _member(f"v10146.{curve:03d}") if curve != 93 else \
            (datasets.path() / "v10146.093").read_text()
        if edit is not None:
            text = edit(curve, text)
        (folder / f"v10146.{curve:03d}").write_text(text, encoding="latin-1")
    return folder


# ---------------------------------------------------------------------------
# reading NHTSA load cells


def test_every_fx_cell_of_the_wall_is_found(force_10146):
    raw = datasets.nhtsa_10146_barrier_force(prepared=False)
    # curve 109 is a cell's Mz written with axis XG: left out by its unit, NWM
    assert raw.channels == tuple(f"{c:03d}" for c in CELLS) and "109" not in raw.channels
    assert raw.test == "10146" and raw.filter_class is None
    assert len(raw) == 3500 and raw.time[0] == pytest.approx(-0.05) and raw.sampling_rate == 1e4
    assert "sign flipped so that compression is positive" in raw.history
    assert force_10146.filter_class == 60.0 and force_10146.time[0] == pytest.approx(0.0)
    assert force_10146.is_prepared and not raw.is_prepared


def test_cells_are_summed_with_their_own_offsets_removed(tmp_path):
    # 093 an accelerometer, 109 a cell's Mz with axis code XG
    folder = _nhtsa_folder(tmp_path, (93, 107, 110, 113), listed=(109,))
    # three corner cells carry little load: their sign is given, not told from the impulse
    force = read_barrier_force(folder, sign=-1)
    assert force.channels == ("107", "110", "113")
    expected = 0.0
    for curve in (107, 110, 113):
        t, v = _columns(_member(f"v10146.{curve:03d}"))
        expected = expected - (v - v[t < 0].mean())       # compression reads negative
    np.testing.assert_allclose(force.force, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(force.time, t, rtol=0, atol=0)
    # the spec itself and a zip of the folder give the same record
    np.testing.assert_array_equal(read_barrier_force(folder / "v10146.EV5", sign=-1).force,
                                  force.force)
    archive = tmp_path / "t.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in folder.iterdir():
            zf.write(p, f"v10146/{p.name}")
    np.testing.assert_array_equal(read_barrier_force(archive, sign=-1).force, force.force)
    assert read_barrier_force(folder, sign=1).force[1000] == pytest.approx(-force.force[1000])


def test_shipped_archive_equals_the_sum_of_its_cells(force_10146):
    raw = datasets.nhtsa_10146_barrier_force(prepared=False)
    total = 0.0
    for curve in CELLS:
        t, v = _columns(_member(f"v10146.{curve:03d}"))
        total = total - (v - v[t < 0].mean())
    np.testing.assert_allclose(raw.force, total, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------
# momentum and energy balances


def test_impulse_is_m_delta_v_on_10146(force_10146, pulse_10146):
    kin = pulse_10146.integrate()
    t_s = kin.metrics.separation_time
    impulse = force_10146.impulse(stop=t_s)
    m_dv = pulse_10146.mass * (pulse_10146.v0 - np.interp(t_s, kin.time, kin.velocity))
    assert m_dv == pytest.approx(pulse_10146.mass * kin.metrics.delta_v, rel=1e-6)
    assert impulse / m_dv == pytest.approx(1.0, abs=0.05)           # measured +3.2 %
    # the impulse is the trapezoidal rule, the end interpolated
    keep = force_10146.time <= t_s
    t = np.append(force_10146.time[keep], t_s)
    f = np.append(force_10146.force[keep], np.interp(t_s, force_10146.time, force_10146.force))
    assert impulse == pytest.approx(trapezoid(f, t), rel=1e-12)
    # filtering moves force in time, not momentum: the raw sum has the same impulse
    raw = datasets.nhtsa_10146_barrier_force(prepared=False)
    assert raw.impulse(stop=t_s) == pytest.approx(impulse, rel=2e-3)


def test_impulse_is_m_delta_v_on_8545():
    pulse = datasets.camry_8545()
    force = datasets.camry_8545_barrier_force()
    kin = pulse.integrate()
    np.testing.assert_allclose(force.time, pulse.time, rtol=0, atol=1e-12)
    ratio = force.impulse(stop=kin.metrics.separation_time) / (pulse.mass * kin.metrics.delta_v)
    assert ratio == pytest.approx(1.0, abs=0.10)                     # measured +8.5 %
    assert force.filter_class == 60.0 and force.prepare().force.tolist() == force.force.tolist()


@pytest.mark.parametrize("test", ["10146", "8545"])
def test_absorbed_energy(test, force_10146):
    if test == "10146":
        pulse, force = datasets.nhtsa_10146(), force_10146
    else:
        pulse, force = datasets.camry_8545(), datasets.camry_8545_barrier_force()
    kin = pulse.integrate()
    t_m = kin.metrics.time_of_max_crush
    # m·(−a) against the crush is ½ m v0² at the maximum crush, to the quadrature
    own = force_deflection(pulse)
    assert own.kinetic_energy == pytest.approx(0.5 * pulse.mass * pulse.v0 ** 2, rel=1e-12)
    assert own.ratio == pytest.approx(1.0, abs=2e-3)
    assert own.origin.startswith("m·(−a)")
    # the measured force: ∫F dx is ∫F v dt, computed here independently
    curve = force_deflection(pulse, force)
    keep = kin.time <= t_m
    f = np.interp(kin.time[keep], force.time, force.force)
    assert curve.energy == pytest.approx(trapezoid(f * kin.velocity[keep], kin.time[keep]),
                                         rel=5e-3)
    # the crossmember keeps its speed while the front is stopped, so its crush
    # overstates the centre of mass's and the ratio exceeds 1 (measured 1.16 and 1.21)
    assert 1.0 < curve.ratio < 1.3
    assert curve.max_crush == pytest.approx(kin.max_crush, abs=1e-6)
    df = curve.to_pandas()
    assert df.columns.tolist() == ["time [s]", "crush [m]", "force [N]", "work [J]"]
    assert df["work [J]"].iloc[-1] == pytest.approx(curve.work[-1])


# ---------------------------------------------------------------------------
# ISO-MME and tables


def _mme_channel(folder, number, code, unit, values, dt=1e-4, t0=-0.01, cfc="NOVALUE"):
    header = (f"Data format edition number  :1.6\nChannel code                :{code}\n"
              f"Name of the channel         :barrier {code}\nUnit                        :{unit}\n"
              f"Sampling interval           :{dt:.6E}\nTime of first sample        :{t0:.6E}\n"
              f"Number of samples           :{len(values)}\nReference channel           :implicit\n"
              f"Channel frequency class     :{cfc}\n")
    (folder / "Channel" / f"T1.{number:03d}").write_text(
        header + "".join(f"{v:.9E}\n" for v in values))


def _mme_test(folder, channels):
    (folder / "Channel").mkdir(parents=True)
    (folder / "T1.mme").write_text("Data format edition number  :1.6\n"
                                   "Laboratory test ref. number :T1\n")
    chn = [f"Number of channels          :{len(channels)}"]
    for number, (code, unit, values, cfc) in enumerate(channels, start=1):
        chn.append(f"Name of channel {number:03d}         :{code} / barrier")
        _mme_channel(folder, number, code, unit, values, cfc=cfc)
    (folder / "Channel" / "T1.chn").write_text("\n".join(chn) + "\n")
    return folder


def _half_sine(peak, t):
    return np.where((t > 0) & (t < 0.08), peak * np.sin(np.pi * t / 0.08), 0.0)


def test_mme_barrier_cells(tmp_path):
    t = -0.01 + 1e-4 * np.arange(1100)
    cells = [("B0LOMA010100FOX0", "kN", -_half_sine(200.0, t) + 0.3, "NOVALUE"),
             ("B0LOMA010200FOX0", "N", -_half_sine(1e5, t) - 40.0, "NOVALUE"),
             ("10VEHC000000ACX0", "g", -_half_sine(30.0, t), "NOVALUE"),
             ("B0LOMA010100FOY0", "N", np.full(t.size, 7e4), "NOVALUE")]
    folder = _mme_test(tmp_path / "T1", cells)
    force = read_barrier_force(folder)
    assert force.channels == ("B0LOMA010100FOX0", "B0LOMA010200FOX0") and force.test == "T1"
    np.testing.assert_allclose(force.force, _half_sine(3e5, t), rtol=1e-9, atol=1e-3)
    assert force.impulse() == pytest.approx(2 / np.pi * 3e5 * 0.08, rel=1e-4)
    assert force.filter_class is None
    # a sum channel is read alone, and its filter class is kept
    cells.append(("B0LOMASU0000FOXD", "N", -_half_sine(3e5, t), "60"))
    folder = _mme_test(tmp_path / "T2", cells)
    total = read_barrier_force(folder / "T1.mme")
    assert total.channels == ("B0LOMASU0000FOXD",) and total.filter_class == 60.0
    np.testing.assert_allclose(total.force, force.force, rtol=1e-9, atol=1e-3)
    assert total.prepare().filter_class == 60.0 and \
        not any(h.startswith("CFC") for h in total.prepare().history)


def test_csv_force_column(tmp_path):
    t = np.arange(-50, 1500) * 1e-4
    f = tmp_path / "wall.csv"
    rows = "".join(f"{1e3 * ti:.1f},{-fi:.6f},0\n" for ti, fi in zip(t, _half_sine(400.0, t)))
    f.write_text("t [ms],Fx [kN],other\n" + rows)
    force = read_barrier_force(f, time="t", force="Fx", unit="kN", time_unit="ms")
    np.testing.assert_allclose(force.force, _half_sine(4e5, t), rtol=0, atol=1e-3)
    assert force.channels == ("Fx [kN]",) and force.history[-1].startswith("sign flipped")
    with pytest.raises(CrashDataError, match="states its unit"):
        read_barrier_force(f, time="t", force="Fx", unit="N", time_unit="ms")
    with pytest.raises(CrashDataError, match="not a force unit"):
        read_barrier_force(f, time="t", force="Fx", unit="g", time_unit="ms")
    with pytest.raises(CrashDataError, match="no force column 'force'"):
        read_barrier_force(f, time="t", time_unit="ms")


# ---------------------------------------------------------------------------
# errors


def test_a_test_without_barrier_channels_is_refused(tmp_path):
    with pytest.raises(CrashDataError, match="no barrier force channel"):
        read_barrier_force(_nhtsa_folder(tmp_path, (93,)))
    # the shipped accelerometer folder: its spec lists the cells, none of their files is there
    with pytest.raises(CrashDataError, match="none of the 176 barrier force channels"):
        read_barrier_force(datasets.path())


def test_missing_cell_file_is_refused(tmp_path):
    folder = _nhtsa_folder(tmp_path, (107, 110, 113))
    (folder / "v10146.110").unlink()
    with pytest.raises(CrashDataError, match=r"1 of the 3 barrier force channels .* \(110\)"):
        read_barrier_force(folder)


def test_nan_sample_is_refused_with_its_line(tmp_path):
    def nan(curve, text):
        lines = text.splitlines(keepends=True)
        if curve == 110:
            lines[1200] = lines[1200].split("\t")[0] + "\tNaN\n"
        return "".join(lines)

    folder = _nhtsa_folder(tmp_path, (107, 110), edit=nan)
    with pytest.raises(CrashDataError, match=r"v10146\.110, line 1201: value is 'NaN'"):
        read_barrier_force(folder)


def test_mixed_sampling_is_refused(tmp_path):
    # a cell recorded at 5 kHz, its spec row saying so: the cells cannot be summed
    def slow(curve, text):
        return "".join(text.splitlines(keepends=True)[::2]) if curve == 113 else text

    folder = _nhtsa_folder(tmp_path, (107, 110, 113), edit=slow)
    spec = (folder / "v10146.EV5").read_text(encoding="latin-1")
    spec = spec.replace("|0.0|-500|2999|100|AM|P|BARRIER K-03 Fx",
                        "|0.0|-250|1499|200|AM|P|BARRIER K-03 Fx")
    (folder / "v10146.EV5").write_text(spec, encoding="latin-1")
    with pytest.raises(CrashDataError, match="113 is sampled differently from channel 107"):
        read_barrier_force(folder)


def test_other_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_barrier_force(tmp_path / "nothing.csv")
    (tmp_path / "x.bin").write_bytes(b"\x00")
    with pytest.raises(CrashDataError, match="cannot tell the format"):
        read_barrier_force(tmp_path / "x.bin")
    with pytest.raises(CrashDataError, match="beyond"):
        f = tmp_path / "big.csv"
        f.write_text("time,force\n0,0\n0.001,2e8\n0.002,0\n")
        read_barrier_force(f)
    force = BarrierForce([0.0, 0.1, 0.2], [0.0, 1e5, 0.0])
    with pytest.raises(CrashDataError, match="no force samples before"):
        force.remove_bias()
    with pytest.raises(CrashDataError, match="inside the record"):
        force.impulse(stop=0.3)
    with pytest.raises(CrashDataError, match="non-finite"):
        BarrierForce([0.0, 0.1], [0.0, np.nan])
    with pytest.raises(dataclasses.FrozenInstanceError):
        force.force = None
    with pytest.raises(ValueError):
        force.force[0] = 1.0


# ---------------------------------------------------------------------------
# models' barrier forces


def _ode(rhs, z0, t):
    sol = solve_ivp(rhs, (0.0, t[-1]), z0, t_eval=t, rtol=1e-11, atol=1e-13, method="DOP853")
    return sol.y


def test_kelvin_barrier_force_against_an_ode():
    k, c, m, v0 = 4e5, 2e4, 1500.0, 15.0
    r = cc.Kelvin(k=k, c=c, m=m).crash(v0)
    x, v = _ode(lambda t, z: [z[1], -(k * z[0] + c * z[1]) / m], [0.0, v0], r.time)
    np.testing.assert_allclose(r.barrier_force, k * x + c * v, rtol=0,
                               atol=1e-6 * r.barrier_force.max())


def test_two_mass_barrier_force_is_the_front_elements():
    m1, m2, k1, k2, c1, c2, v0 = 450.0, 900.0, 1.099e6, 6.93e5, 1.33e4, 9.8e3, 15.0
    r = cc.TwoMass(m1=m1, m2=m2, k1=k1, k2=k2, c1=c1, c2=c2).crash(v0)

    def rhs(t, z):                                   # the paper's equations (1), (2)
        x1, v1, x2, v2 = z
        coupling = k2 * (x2 - x1) + c2 * (v2 - v1)
        return [v1, (coupling - k1 * x1 - c1 * v1) / m1, v2, -coupling / m2]

    x1, v1, _, _ = _ode(rhs, [0.0, v0, 0.0, v0], r.time)
    peak = np.abs(r.barrier_force).max()
    np.testing.assert_allclose(r.barrier_force, k1 * x1 + c1 * v1, rtol=0, atol=1e-6 * peak)
    # the momentum of both masses: F = −(m1 a1 + m2 a2)
    np.testing.assert_allclose(r.barrier_force, -(m1 * r.output("a1") + m2 * r.acceleration),
                               rtol=0, atol=1e-8 * peak)
    # not the force on either mass alone
    assert np.abs(r.barrier_force + (m1 + m2) * r.acceleration).max() > 0.05 * peak


# the elements that carry the barrier force of each single-mass model
_BEARING = {"spring-mass": ("k",), "kelvin": ("k", "c"), "maxwell": ("k",),
            "hybrid1": ("k1", "k2"), "hybrid2": ("k2",), "burgers": ("k1",)}


@pytest.mark.parametrize("name", sorted(_BEARING))
def test_single_mass_barrier_force_is_the_elements_force(name):
    from model_cases import CASES, V0, example

    model = example(name)
    r = model.crash(V0)
    springs, dampers = model._elements({k: np.float64(v) for k, v in CASES[name].items()})
    rows = {n: k * s for n, k, s in springs} | {n: c * d for n, c, d in dampers}
    expected = sum(rows[n] for n in _BEARING[name]) @ r.model_states
    peak = np.abs(expected).max()
    np.testing.assert_allclose(r.barrier_force, expected, rtol=0, atol=1e-9 * peak)
    curve = force_deflection(r)
    assert curve.label == name and curve.ratio == pytest.approx(1.0, abs=2e-3)


def test_a_model_of_several_masses_must_declare_its_barrier_elements():
    class Undeclared(cc.TwoMass):
        barrier_elements = None

    class Wrong(cc.TwoMass):
        barrier_elements = ("k3",)

    params = dict(m1=450.0, m2=900.0, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    with pytest.raises(ModelError, match="declares no barrier_elements"):
        Undeclared(**params).crash(15.0).barrier_force
    with pytest.raises(ModelError, match="k3, not among its elements k1, k2, c1, c2"):
        Wrong(**params).crash(15.0).barrier_force


def test_plot_force_deflection(force_10146, pulse_10146):
    test = force_deflection(pulse_10146, force_10146)
    kelvin = cc.Kelvin(k=7.2e5, c=1.4e3, m=1719.0).crash(pulse_10146.v0)
    two_mass = cc.TwoMass(m1=732.0, m2=987.0, k1=1e6, k2=1e6, c1=2e4, c2=2e4).crash(pulse_10146.v0)
    fig, ax = plot_force_deflection(test, kelvin, two_mass)
    assert ax.get_xlabel() == "crush [mm]" and ax.get_ylabel() == "barrier force [kN]"
    lines = ax.get_lines()
    assert [ln.get_label() for ln in lines[:3]] == ["test", "kelvin", "two-mass"]
    np.testing.assert_allclose(lines[0].get_xdata(), test.crush * 1e3)
    np.testing.assert_allclose(lines[1].get_ydata(), kelvin.barrier_force / 1e3)
    np.testing.assert_allclose(lines[2].get_ydata(), two_mass.barrier_force / 1e3)
    fig2, ax2 = plot_force_deflection(None, kelvin, ax=ax)
    assert ax2 is ax and fig2 is fig
    with pytest.raises(TypeError):
        plot_force_deflection(None)


def test_force_record_repr_and_table(force_10146):
    text = repr(force_10146)
    assert text.startswith("BarrierForce(3000 samples") and "176 channels" in text
    assert "CFC 60" in text and "test 10146" in text
    df = force_10146.to_pandas()
    assert df.columns.tolist() == ["time [s]", "force [N]"] and len(df) == 3000
    assert cc.read_barrier_force is read_barrier_force and cc.BarrierForce is BarrierForce
