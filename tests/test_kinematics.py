"""The shared kinematics type: validation, python-control behaviour, metrics and energies."""

import math

import control as ct
import matplotlib
import numpy as np
import pytest

import crashctl as cc
from crashctl.kinematics import _METRIC_NAMES

W, V0, MASS = 20.0, 10.0, 1000.0


def spring_mass_arrays(n=201, t_end=0.3):
    t = np.linspace(0.0, t_end, n)
    return t, V0 / W * np.sin(W * t), V0 * np.cos(W * t), -V0 * W * np.sin(W * t)


@pytest.fixture
def kin():
    return cc.Kinematics(*spring_mass_arrays(), mass=MASS)


# -- validation ------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["time", "crush", "velocity", "acceleration"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_samples_name_the_array(which, bad):
    arrays = dict(zip(["time", "crush", "velocity", "acceleration"], spring_mass_arrays(11)))
    arrays[which] = arrays[which].copy()
    arrays[which][4] = bad
    message = rf"^{which} contains 1 non-finite value\(s\) \(first at index 4\)"
    with pytest.raises(ValueError, match=message):
        cc.Kinematics(arrays["time"], arrays["crush"], arrays["velocity"], arrays["acceleration"])


@pytest.mark.parametrize("time, first_bad", [([0.0, 0.1, 0.1, 0.3], 2), ([0.0, 0.2, 0.1, 0.3], 2),
                                              ([0.3, 0.2, 0.1, 0.0], 1)])
def test_time_must_be_strictly_increasing(time, first_bad):
    z = np.zeros(4)
    message = (f"time must be strictly increasing; sample {first_bad} "
               rf".*{time[first_bad]}.* does not follow sample {first_bad - 1}")
    with pytest.raises(ValueError, match=message):
        cc.Kinematics(time, z, z + 1.0, z)


@pytest.mark.parametrize("which", ["crush", "velocity", "acceleration"])
def test_mismatched_lengths_name_the_array(which):
    t, x, v, a = spring_mass_arrays(11)
    arrays = dict(crush=x, velocity=v, acceleration=a)
    arrays[which] = arrays[which][:-2]
    with pytest.raises(ValueError, match=rf"{which} has 9 samples, expected 11 \(one per time point\)"):
        cc.Kinematics(t, arrays["crush"], arrays["velocity"], arrays["acceleration"])


@pytest.mark.parametrize("which", ["time", "crush", "velocity", "acceleration"])
def test_two_dimensional_input_is_rejected(which):
    arrays = dict(zip(["time", "crush", "velocity", "acceleration"], spring_mass_arrays(11)))
    arrays[which] = np.vstack([arrays[which], arrays[which]])
    with pytest.raises(ValueError, match=rf"{which} must be 1-D, got an array of shape \(2, 11\)"):
        cc.Kinematics(arrays["time"], arrays["crush"], arrays["velocity"], arrays["acceleration"])


def test_extra_outputs_are_validated_by_name():
    t, x, v, a = spring_mass_arrays(11)
    with pytest.raises(ValueError, match=r"x1 has 10 samples, expected 11"):
        cc.Kinematics(t, x, v, a, extra={"x1": x[:-1]})
    with pytest.raises(ValueError, match=r"x1 contains 1 non-finite"):
        cc.Kinematics(t, x, v, a, extra={"x1": np.r_[x[:-1], np.nan]})


@pytest.mark.parametrize("mass", [-1.0, 0.0, np.nan, np.inf])
def test_bad_mass_is_rejected(mass):
    with pytest.raises(ValueError, match="mass must be a finite positive number"):
        cc.Kinematics(*spring_mass_arrays(11), mass=mass)


def test_bad_mass_type_and_bad_v0():
    with pytest.raises(TypeError, match="mass must be a real number"):
        cc.Kinematics(*spring_mass_arrays(11), mass="1000")
    with pytest.raises(ValueError, match="v0 must be a finite positive number, got -2.0"):
        cc.Kinematics(*spring_mass_arrays(11), v0=-2.0)


def test_too_few_samples():
    with pytest.raises(ValueError, match="time needs at least 2 samples, got 1"):
        cc.Kinematics([0.0], [0.0], [1.0], [0.0])


def test_non_numeric_input_is_a_type_error():
    t, x, v, a = spring_mass_arrays(3)
    with pytest.raises(TypeError, match="velocity must be a 1-D array of real numbers"):
        cc.Kinematics(t, x, ["a", "b", "c"], a)


def test_inputs_are_copied_as_float_arrays():
    t, x, v, a = spring_mass_arrays(11)
    k = cc.Kinematics(list(t), list(x), list(v), list(a), mass=int(MASS))
    assert k.mass == MASS and isinstance(k.mass, float)
    np.testing.assert_array_equal(k.time, t)
    np.testing.assert_array_equal(k.crush, x)
    np.testing.assert_array_equal(k.velocity, v)
    np.testing.assert_array_equal(k.acceleration, a)
    assert k.v0 == V0


# -- python-control behaviour --------------------------------------------------------------------

def test_is_time_response_data(kin):
    assert isinstance(kin, ct.TimeResponseData)
    assert kin.output_labels == ["crush", "velocity", "acceleration"]
    assert kin.outputs.shape == (3, kin.time.size)


def test_to_pandas_columns_and_values():
    t, x, v, a = spring_mass_arrays(21)
    k = cc.Kinematics(t, x, v, a, extra={"x1": 2 * x, "relative_crush": -x, "mode": x})
    df = k.to_pandas()
    # python-control's TimeResponseData.to_pandas names the columns without units
    assert list(ct.TimeResponseData.to_pandas(k).columns)[:4] == ["time", "crush", "velocity",
                                                                  "acceleration"]
    assert list(df.columns) == ["time [s]", "crush [m]", "velocity [m/s]", "acceleration [m/s²]",
                                "x1 [m]", "relative_crush [m]", "mode"]
    np.testing.assert_array_equal(df["time [s]"], t)
    np.testing.assert_array_equal(df["crush [m]"], x)
    np.testing.assert_array_equal(df["velocity [m/s]"], v)
    np.testing.assert_array_equal(df["acceleration [m/s²]"], a)
    np.testing.assert_array_equal(df["x1 [m]"], 2 * x)
    assert len(df) == 21


def test_model_responses_add_their_energies_to_the_table():
    r = cc.Hybrid1(k1=1.3e4, k2=5.8e5, c=1.8e4, m=873.0).crash(cc.kmh(35))
    df = r.to_pandas()
    assert list(df.columns)[4:] == ["kinetic energy [J]", "spring k1 energy [J]",
                                    "spring k2 energy [J]", "damper c energy [J]"]
    np.testing.assert_allclose(df.iloc[:, 4:].sum(axis=1), r.initial_energy, rtol=1e-9)
    two = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3).crash(15.0)
    assert list(two.to_pandas().columns)[4:8] == ["x1 [m]", "v1 [m/s]", "a1 [m/s²]",
                                                  "relative_crush [m]"]
    phased = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6).crash(15.0)
    df = phased.to_pandas()
    np.testing.assert_allclose(df[["kinetic energy [J]", "stored energy [J]",
                                   "dissipated energy [J]"]].sum(axis=1),
                               phased.initial_energy, rtol=1e-6)


def test_to_pandas_says_how_to_get_pandas(kin, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"to_pandas needs pandas.*pip install pandas"):
        kin.to_pandas()


def test_repr_is_one_line_with_the_metrics(kin):
    text = repr(kin)
    assert text.startswith("Kinematics(201 samples, 0–300 ms, v0 = 10 m/s, mass = 1000 kg; ")
    assert "C = 0.5 m at t_m = 78.54 ms" in text and "\n" not in text
    assert "object at 0x" not in text
    r = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    assert repr(r).startswith("CrashResponse(Kelvin(k=400000, c=20000, m=1500), ")
    stops_late = cc.Kinematics(*spring_mass_arrays(11, t_end=0.05), mass=MASS)
    assert "no maximum crush in the record" in repr(stops_late)
    html = kin._repr_html_()
    assert html.startswith("<table>") and "maximum dynamic crush C" in html
    assert "<td>0.5</td><td>m</td>" in html


def test_plot_works_under_agg(kin):
    assert matplotlib.get_backend().lower() == "agg"
    cplt = kin.plot()
    assert isinstance(cplt, ct.ControlPlot)
    axes = np.asarray(cplt.axes).ravel()
    assert axes.size == 3
    for ax, row in zip(axes, kin.outputs):
        ys = [line.get_ydata() for line in ax.get_lines()]
        assert any(np.array_equal(y, row) for y in ys)
    cplt.figure.canvas.draw()


def test_plot_with_extra_outputs_and_title():
    t, x, v, a = spring_mass_arrays(21)
    k = cc.Kinematics(t, x, v, a, extra={"x1": 2 * x}, title="Test 10146", sysname="camry")
    assert k.title == "Test 10146" and k.sysname == "camry"
    cplt = k.plot()
    assert np.asarray(cplt.axes).size == 4


# -- outputs, metrics ---------------------------------------------------------------------------

def test_output_by_name(kin):
    np.testing.assert_array_equal(kin.output("velocity"), kin.velocity)
    np.testing.assert_array_equal(kin.output("crush"), kin.outputs[0])


def test_unknown_output_is_a_key_error_listing_names():
    k = cc.Kinematics(*spring_mass_arrays(11), extra={"x1": np.zeros(11)})
    with pytest.raises(KeyError, match="no output 'x2'; available: crush, velocity, acceleration, x1"):
        k.output("x2")


def test_metric_attributes_delegate_to_metrics(kin):
    met = kin.metrics
    assert isinstance(met, cc.CrashMetrics)
    assert kin.metrics is met                           # computed once
    for name in _METRIC_NAMES:
        ours, theirs = getattr(kin, name), getattr(met, name)
        assert ours == theirs or (math.isnan(ours) and math.isnan(theirs)), name
    expected = cc.crash_metrics(kin.time, kin.crush, kin.velocity, kin.acceleration, v0=kin.v0,
                                mass=kin.mass)
    assert met == expected
    # and they are right for the spring-mass record
    assert kin.max_crush == pytest.approx(V0 / W, rel=1e-8)
    assert kin.time_of_max_crush == pytest.approx(np.pi / (2 * W), rel=1e-9)
    assert kin.restitution == pytest.approx(1.0, abs=1e-7)


def test_metric_names_cover_the_metrics():
    fields = set(cc.CrashMetrics.__dataclass_fields__) - {"v0", "mass"}
    # every metric field, plus the peak in g (a property of CrashMetrics)
    assert set(_METRIC_NAMES) == fields | {"peak_deceleration_g"}


def test_unknown_attribute_is_an_attribute_error(kin):
    with pytest.raises(AttributeError, match="Kinematics has no attribute 'max_crsh'"):
        kin.max_crsh
    assert not hasattr(kin, "max_crsh")


def test_metrics_use_given_v0_and_mass():
    t, x, v, a = spring_mass_arrays()
    k = cc.Kinematics(t, x, v, a, v0=12.5, mass=800.0)
    assert k.v0 == 12.5
    assert k.metrics.v0 == 12.5
    assert k.energy_absorbed == pytest.approx(0.5 * 800.0 * 12.5 ** 2)
    assert k.restitution == pytest.approx(V0 / 12.5, rel=1e-7)
    nomass = cc.Kinematics(t, x, v, a)
    assert nomass.mass is None and math.isnan(nomass.energy_absorbed)


def test_metrics_of_a_record_without_events():
    t, x, v, a = spring_mass_arrays(20, t_end=0.05)   # ends before t_m = pi / 40
    k = cc.Kinematics(t, x, v, a, mass=MASS)
    assert math.isnan(k.max_crush) and math.isnan(k.separation_time)
    assert math.isfinite(k.energy_absorbed)


# -- energies ---------------------------------------------------------------------------------

def test_kinetic_and_absorbed_energy(kin):
    np.testing.assert_allclose(kin.kinetic_energy, 0.5 * MASS * kin.velocity ** 2, rtol=1e-15)
    np.testing.assert_allclose(kin.absorbed_energy, 0.5 * MASS * (V0 ** 2 - kin.velocity ** 2),
                               rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(kin.kinetic_energy + kin.absorbed_energy, 0.5 * MASS * V0 ** 2,
                               rtol=1e-14)
    assert kin.absorbed_energy[0] == 0.0
    # spring-mass: all the energy is in the spring at maximum crush, ½ k C²
    i = int(np.argmin(np.abs(kin.velocity)))
    assert kin.absorbed_energy[i] == pytest.approx(0.5 * (W * W * MASS) * kin.crush[i] ** 2, rel=1e-12)


def test_absorbed_energy_uses_the_given_v0():
    t, x, v, a = spring_mass_arrays()
    k = cc.Kinematics(t, x, v, a, v0=11.0, mass=MASS)
    np.testing.assert_allclose(k.absorbed_energy, 0.5 * MASS * (11.0 ** 2 - v ** 2), rtol=1e-14)


@pytest.mark.parametrize("prop", ["kinetic_energy", "absorbed_energy"])
def test_energies_need_the_mass(prop):
    k = cc.Kinematics(*spring_mass_arrays(11))
    with pytest.raises(ValueError, match="these kinematics have no mass; give mass= to compute"):
        getattr(k, prop)


# -- window -------------------------------------------------------------------------------------

def test_window_keeps_samples_inside_and_everything_else():
    t, x, v, a = spring_mass_arrays(301)
    k = cc.Kinematics(t, x, v, a, mass=MASS, extra={"x1": 2 * x}, title="T", sysname="s")
    w = k.window(0.05, 0.2)
    keep = (t >= 0.05) & (t <= 0.2)
    assert isinstance(w, cc.Kinematics)
    np.testing.assert_array_equal(w.time, t[keep])
    np.testing.assert_array_equal(w.crush, x[keep])
    np.testing.assert_array_equal(w.velocity, v[keep])
    np.testing.assert_array_equal(w.acceleration, a[keep])
    np.testing.assert_array_equal(w.output("x1"), 2 * x[keep])
    assert w.output_labels == k.output_labels
    assert w.v0 == k.v0 and w.mass == k.mass and w.title == "T" and w.sysname == "s"
    assert w.time[0] >= 0.05 and w.time[-1] <= 0.2
    # the original is unchanged
    assert k.time.size == 301


def test_window_open_ends_and_bounds_on_samples():
    t, x, v, a = spring_mass_arrays(31, t_end=0.3)
    k = cc.Kinematics(t, x, v, a)
    np.testing.assert_array_equal(k.window().time, t)
    np.testing.assert_array_equal(k.window(start=0.1).time, t[t >= 0.1])
    np.testing.assert_array_equal(k.window(stop=0.1).time, t[t <= 0.1])
    assert k.window(t[3], t[5]).time.size == 3            # inclusive at both ends


def test_window_metrics_are_those_of_the_window():
    t, x, v, a = spring_mass_arrays(301)
    k = cc.Kinematics(t, x, v, a, mass=MASS)
    w = k.window(stop=0.06)                              # before t_m = pi / 40 ~ 0.0785
    assert math.isnan(w.max_crush) and not math.isnan(k.max_crush)
    w2 = k.window(start=0.01)
    assert w2.time_of_max_crush == pytest.approx(k.time_of_max_crush, rel=1e-12)
    assert w2.restitution == pytest.approx(k.restitution, rel=1e-12)


def test_window_with_too_few_samples():
    k = cc.Kinematics(*spring_mass_arrays(31, t_end=0.3))
    with pytest.raises(ValueError, match=r"the window \[0.101, 0.105\] s holds fewer than 2 samples"):
        k.window(0.101, 0.105)
    with pytest.raises(ValueError, match="fewer than 2 samples"):
        k.window(0.3, None)


def test_velocity_starting_at_rest_is_a_clear_error_not_a_crash():
    """v0 defaults to velocity[0], which DESIGN 2 says is the impact speed (> 0). A record
    that starts at rest (e.g. a relative velocity) must be rejected with a ValueError that
    names v0 / velocity, or give NaN metrics; it must not raise ZeroDivisionError later."""
    t = np.linspace(0.0, 1.0, 101)
    v = np.sin(2 * np.pi * t)                    # starts at 0, crosses zero at 0.5 s
    x = (1 - np.cos(2 * np.pi * t)) / (2 * np.pi)
    a = 2 * np.pi * np.cos(2 * np.pi * t)
    try:
        k = cc.Kinematics(t, x, v, a, mass=MASS)
    except ValueError as err:
        assert "v0" in str(err) or "velocity" in str(err)
        return
    met = k.metrics
    assert not (math.isfinite(met.restitution) and met.restitution > 0)
