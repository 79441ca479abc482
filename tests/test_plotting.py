"""The plotting helpers: what they draw is the data they were given."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

import crashctl as cc
from crashctl import plotting
from crashctl.units import G0


@pytest.fixture(scope="module")
def test_kin():
    return cc.datasets.nhtsa_10146().integrate()


@pytest.fixture(scope="module")
def comparison(test_kin):
    return cc.compare(test_kin, models=("kelvin", "hybrid1", "hybrid2"))


@pytest.fixture(scope="module")
def paper_hybrids():
    h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    return h1, h1.equivalent()


def _data_lines(ax):
    """Lines with more than one point (the curves, not markers or reference lines)."""
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def test_kinematics_draws_test_and_models_in_their_units(test_kin, comparison):
    fig, axes = plotting.plot_kinematics(test_kin, comparison)
    assert [ax.get_ylabel() for ax in axes] == ["acceleration [g]", "velocity [m/s]", "crush [m]"]
    assert axes[-1].get_xlabel() == "time [ms]"
    for ax, signal, factor in zip(axes, ("acceleration", "velocity", "crush"), (1 / G0, 1, 1)):
        lines = _data_lines(ax)
        assert [ln.get_label() for ln in lines] == ["test"] + [r.model.name for r in comparison]
        np.testing.assert_allclose(lines[0].get_xdata(), test_kin.time * 1e3)
        np.testing.assert_allclose(lines[0].get_ydata(), getattr(test_kin, signal) * factor)
        by_label = {ln.get_label(): ln for ln in lines}
        for r in comparison:
            np.testing.assert_allclose(by_label[r.model.name].get_ydata(),
                                       getattr(r.response, signal) * factor)
    # the maximum crush of every curve is marked on the crush axes
    markers = [ln for ln in axes[2].get_lines() if len(ln.get_xdata()) == 1]
    assert len(markers) == 4
    np.testing.assert_allclose(markers[0].get_ydata(), [test_kin.max_crush])
    # equivalent hybrids coincide; hybrid 2 is dashed so that both show
    assert by_label["hybrid2"].get_linestyle() == "--"
    assert fig is axes[0].figure


def test_kinematics_accepts_every_kind_of_input(test_kin, comparison, paper_hybrids):
    pulse = cc.datasets.nhtsa_10146()
    fit = comparison["kelvin"]
    response = paper_hybrids[0].crash(cc.kmh(35))
    fig, axes = plotting.plot_kinematics(pulse, fit, response, signals=("crush",),
                                         labels=["measured", "fit", "paper"])
    assert len(axes) == 1
    assert [ln.get_label() for ln in _data_lines(axes[0])] == ["measured", "fit", "paper"]
    # a Pulse is integrated exactly as Pulse.integrate does
    np.testing.assert_allclose(_data_lines(axes[0])[0].get_ydata(), pulse.integrate().crush)
    # models only
    fig, axes = plotting.plot_kinematics(None, response, events=False)
    assert [ln.get_label() for ln in _data_lines(axes[0])] == ["hybrid1"]


def test_kinematics_draws_into_given_axes(test_kin):
    fig, axes = plt.subplots(2, 1)
    out_fig, out_axes = plotting.plot_kinematics(test_kin, signals=("velocity", "crush"), axes=axes,
                                                 title="mine")
    assert out_fig is fig and list(out_axes) == list(axes)
    assert axes[0].get_title() == "mine"


@pytest.mark.parametrize("kwargs, match", [
    (dict(signals=("jerk",)), "signals"),
    (dict(signals=()), "signals"),
    (dict(labels=["a", "b", "c"]), "one label per curve"),
    (dict(axes=[None]), "3 Axes"),
])
def test_kinematics_rejects_bad_arguments(test_kin, kwargs, match):
    if "axes" in kwargs:
        _, ax = plt.subplots()
        kwargs = {"axes": [ax]}
    with pytest.raises(ValueError, match=match):
        plotting.plot_kinematics(test_kin, **kwargs)


def test_nothing_or_wrong_things_to_plot():
    with pytest.raises(ValueError, match="nothing to plot"):
        plotting.plot_kinematics(None)
    with pytest.raises(TypeError, match="cannot plot a str"):
        plotting.plot_kinematics("test.csv")
    with pytest.raises(TypeError, match="crash model"):
        plotting.plot_pole_zero(42)
    with pytest.raises(ValueError, match="at least one model"):
        plotting.plot_bode()


def test_energy_breakdown_adds_up_to_the_impact_energy(paper_hybrids):
    r = paper_hybrids[1].crash(cc.kmh(35))
    fig, ax = plotting.plot_energy_breakdown(r)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["kinetic", "spring k1", "spring k2", "damper c", "½ M v0²"]
    e0 = r.initial_energy / 1e3
    top = ax.collections[-1].get_paths()[0].vertices[:, 1]
    # the upper edge of the stack is flat at ½ M v0², sample by sample
    assert np.isclose(top, e0, rtol=1e-9).sum() >= r.time.size
    assert top.max() == pytest.approx(e0, rel=1e-9)
    total = r.kinetic_energy + r.stored_energy + r.dissipated_energy
    np.testing.assert_allclose(total, r.initial_energy, rtol=1e-9)


def test_energy_breakdown_of_two_masses_counts_both_masses():
    tm = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    r = tm.crash(cc.kmh(50))
    _, ax = plotting.plot_energy_breakdown(r)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "kinetic", "spring k1", "spring k2", "damper c1", "damper c2", "½ M v0²"]
    top = ax.collections[-1].get_paths()[0].vertices[:, 1]
    assert top.max() == pytest.approx(0.5 * 1350 * cc.kmh(50) ** 2 / 1e3, rel=1e-9)


def test_energy_like_fig_11(test_kin, comparison):
    fig, axes = plotting.plot_energy(test_kin, comparison["hybrid1"], comparison["kelvin"])
    assert len(axes) == 2
    lines = {ln.get_label(): ln for ln in axes[0].get_lines()}
    np.testing.assert_allclose(lines["test absorbed"].get_ydata(), test_kin.absorbed_energy / 1e3)
    np.testing.assert_allclose(lines["test kinetic"].get_ydata(), test_kin.kinetic_energy / 1e3)
    h1 = comparison["hybrid1"].response
    np.testing.assert_allclose(lines["hybrid1 absorbed"].get_ydata() + lines["hybrid1 kinetic"].get_ydata(),
                               h1.initial_energy / 1e3)
    assert axes[1].get_title().startswith("energy of the hybrid1 model")
    # breakdown by name, by index, or none
    _, axes = plotting.plot_energy(test_kin, comparison, breakdown="kelvin")
    assert axes[1].get_title().startswith("energy of the kelvin model")
    _, axes = plotting.plot_energy(test_kin, comparison, breakdown=2)   # rank order
    assert axes[1].get_title().startswith(f"energy of the {comparison.results[2].model.name} model")
    _, axes = plotting.plot_energy(test_kin, breakdown=False)
    assert len(axes) == 1
    with pytest.raises(ValueError, match="no model 'maxwell'"):
        plotting.plot_energy(test_kin, comparison, breakdown="maxwell")


def test_energy_needs_a_mass(test_kin):
    massless = cc.Kinematics(test_kin.time, test_kin.crush, test_kin.velocity, test_kin.acceleration)
    with pytest.raises(ValueError, match="no mass"):
        plotting.plot_energy(massless)
    with pytest.raises(TypeError, match="model response"):
        plotting.plot_energy_breakdown(test_kin)


def test_pole_zero_map_shows_the_poles_and_zeros(paper_hybrids):
    h1, h2 = paper_hybrids
    fig, ax = plotting.plot_pole_zero(h1, h2)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["hybrid1", "hybrid2"]
    points = np.concatenate([np.column_stack([ln.get_xdata(), ln.get_ydata()])
                             for ln in ax.get_lines() if ln.get_linestyle() == "None"])
    for p in list(h1.poles()) + [h1.coefficients[0]]:      # the zero of both is s = t
        assert np.min(np.hypot(points[:, 0] - np.real(p), points[:, 1] - np.imag(p))) < 1e-9
    assert ax.get_xlabel() == "real part [1/s]"


def test_pole_zero_and_bode_take_fits_and_two_mass(comparison):
    tm = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    fig, ax = plotting.plot_pole_zero(comparison, tm)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [r.model.name for r in comparison] + ["two-mass (F2 → x2)"]
    fig, axes = plotting.plot_bode(comparison["hybrid1"], tm.crash(10.0), labels=["fit", "two-mass"])
    assert axes.shape == (2,)
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["fit", "two-mass"]


def test_bode_magnitude_is_the_transfer_function(paper_hybrids):
    h1, h2 = paper_hybrids
    fig, axes = plotting.plot_bode(h1, h2, omega_limits=(1e-3, 1000.0), omega_num=200)
    mag_lines = [ln for ln in axes[0].get_lines() if len(ln.get_xdata()) > 2]
    assert len(mag_lines) == 2
    w = mag_lines[0].get_xdata()
    G = h1.tf()
    expected = np.abs(G(1j * w))
    np.testing.assert_allclose(mag_lines[0].get_ydata(), expected, rtol=1e-9)
    np.testing.assert_allclose(mag_lines[1].get_ydata(), expected, rtol=1e-9)   # equivalence
    # static compliance 1/k1 of hybrid 1
    assert mag_lines[0].get_ydata()[0] == pytest.approx(1 / h1.k1, rel=1e-3)
    assert axes[0].get_ylabel() == "magnitude [m/N]"


def test_transfer_function_is_siso():
    tm = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    G = plotting.transfer_function(tm)
    assert (G.ninputs, G.noutputs) == (1, 1)
    np.testing.assert_allclose(np.sort_complex(G.poles()), np.sort_complex(tm.poles()), rtol=1e-9)
    k = cc.Kelvin(k=4e5, c=2e4, m=1000.0)
    assert plotting.transfer_function(k.crash(10.0)).ninputs == 1


@pytest.mark.skipif(not hasattr(cc, "TwoPhase"), reason="no two-phase models in this version")
def test_models_that_are_not_linear_systems(test_kin):
    car = cc.TwoPhase(cc.Kelvin(k=1.7e5, c=2.6e4, m=1719.0), k_u=2e6)
    r = car.crash(test_kin.v0)
    fig, axes = plotting.plot_kinematics(test_kin, r)
    assert [ln.get_label() for ln in _data_lines(axes[0])] == ["test", "kelvin+unloading"]
    assert _data_lines(axes[0])[1].get_linestyle() == "-."
    _, ax = plotting.plot_energy_breakdown(r)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "kinetic", "stored", "dissipated", "½ M v0²"]
    with pytest.raises(TypeError, match="not a linear time-invariant system"):
        plotting.plot_pole_zero(r)


def test_a_comparison_shows_two_phase_fits_by_their_loading_law(test_kin):
    comparison = cc.compare(test_kin, models=("kelvin", "kelvin+unloading"))
    fig, ax = plotting.plot_pole_zero(comparison)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert sorted(labels) == ["kelvin", "kelvin+unloading: loading law"]
    law = comparison["kelvin+unloading"].model.loading
    points = np.concatenate([ln.get_xdata() + 1j * ln.get_ydata() for ln in ax.get_lines()
                             if ln.get_linestyle() == "None"])
    for p in law.poles():
        assert np.min(np.abs(points - p)) < 1e-9
    fig, axes = plotting.plot_bode(comparison)
    lines = {ln.get_label(): ln for ln in axes[0].get_lines()}
    assert lines["kelvin+unloading: loading law"].get_linestyle() == "-."


def test_every_registered_model_has_its_own_colour():
    from model_cases import CASES, example

    colours = [plotting._model_style(example(name), 0)["color"] for name in CASES]
    assert len(set(colours)) == len(colours)


def test_a_pole_far_off_scale_is_left_out_of_the_view():
    degenerate = cc.Hybrid1(k1=7e5, k2=1e13, c=1.4e3, m=1719.0)    # k2 at a search bound
    kelvin = cc.Kelvin(k=1.7e5, c=2.6e4, m=1719.0)
    fig, ax = plotting.plot_pole_zero(kelvin, degenerate)
    lo, hi = ax.get_xlim()
    assert lo > -1e3 and "beyond the view" in ax.get_title()
    fig, axes = plotting.plot_bode(kelvin, degenerate)
    assert axes[0].get_xlim()[1] <= 1e4


# ---------------------------------------------------------------------------
# readable figures: legends beside the curves, views that fit the test

def _overlaps(a, b):
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _legend_clear_of_every_axes(fig):
    """The figure's legends cover no axes' plotting area, and stay inside the saved figure."""
    fig.canvas.draw()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for legend in legends:
        box = legend.get_window_extent()
        assert not any(_overlaps(box, ax.get_window_extent()) for ax in fig.axes)
        assert box.x1 <= fig.bbox.x1 + 1 and box.y0 >= fig.bbox.y0 - 1


def test_legends_stand_beside_the_curves(test_kin, comparison):
    everything = [comparison, cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4,
                                         c2=9.8e3)]
    for fig, _ in (plotting.plot_kinematics(test_kin, comparison),
                   plotting.plot_energy(test_kin, comparison),
                   plotting.plot_energy_breakdown(comparison.best),
                   plotting.plot_pole_zero(*everything),
                   plotting.plot_bode(*everything)):
        _legend_clear_of_every_axes(fig)
        plt.close(fig)


def test_in_given_axes_the_legend_stays_inside(test_kin):
    fig, axes = plt.subplots(2, 1)
    plotting.plot_kinematics(test_kin, signals=("velocity", "crush"), axes=axes)
    fig.canvas.draw()
    box = axes[0].get_legend().get_window_extent()
    assert _overlaps(box, axes[0].get_window_extent())
    plt.close(fig)


def test_the_energy_legend_names_each_curve_once(test_kin, comparison):
    fig, axes = plotting.plot_energy(test_kin, comparison["hybrid1"], comparison["kelvin"])
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [
        "test", "hybrid1", "kelvin", "absorbed (solid)", "kinetic (dotted)"]
    plt.close(fig)


def test_the_view_fits_the_test_not_the_worst_model(test_kin):
    spring = cc.fit("spring-mass", test_kin)       # 0.45 m RMSE: far off the test
    fig, axes = plotting.plot_kinematics(test_kin, spring)
    for ax, signal, factor in zip(axes, ("acceleration", "velocity", "crush"), (1 / G0, 1, 1)):
        values = getattr(test_kin, signal) * factor
        span = values.max() - values.min()
        lo, hi = ax.get_ylim()
        assert lo >= values.min() - 0.25 * span - 1e-9 and hi <= values.max() + 0.25 * span + 1e-9
        assert lo < values.min() and hi > values.max()
    assert axes[2].get_ylim()[1] < spring.response.max_crush       # the model leaves the view
    _, axes = plotting.plot_kinematics(test_kin, spring, view="all")
    assert axes[2].get_ylim()[1] > spring.response.max_crush
    with pytest.raises(ValueError, match="view must be"):
        plotting.plot_kinematics(test_kin, view="tight")
    plt.close("all")


def test_the_bode_plot_has_its_title(paper_hybrids):
    fig, axes = plotting.plot_bode(*paper_hybrids)
    assert axes[0].get_title() == "Bode plot: force → crush"
    _, axes = plotting.plot_bode(*paper_hybrids, title=None)
    assert axes[0].get_title() == ""
    plt.close("all")


def test_plot_speeds_draws_tests_line_and_band():
    import numpy as np

    truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
    tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
    fit = cc.fitting.fit_speeds("kelvin", tests)
    curves = plotting.speed_curves(fit, samples=5)
    fig, axes = plotting.plot_speeds(fit, curves=curves)
    assert axes.shape == (6,)
    # the model's crush grows in proportion to v0; the tests sit on the line
    x, y = axes[0].lines[0].get_data()
    assert np.allclose(y / x, y[0] / x[0], rtol=1e-6)
    points = axes[0].lines[1].get_data()
    assert np.allclose(points[1], [truth.crash(v).max_crush for v in (10.0, 15.0)], rtol=1e-4)
    e = curves["restitution"][0]
    assert np.allclose(curves["energy_dissipated"][0], (1 - e ** 2) * 0.5 * 1500.0 * curves["v0"] ** 2)


def test_plot_collision_shows_both_vehicles_and_the_loop():
    car = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
    r = cc.collide(car, car.replace(m=2000.0), cc.kmh(50), cc.kmh(30))
    fig, axes = plotting.plot_collision(r)
    va, vb = (axes[0].lines[i].get_data()[1] for i in (0, 1))
    assert va[0] == pytest.approx(50.0) and vb[0] == pytest.approx(30.0)
    assert min(axes[1].lines[0].get_data()[1]) == pytest.approx(-r.a.peak_deceleration / cc.G0,
                                                                rel=1e-3)
    with pytest.raises(TypeError, match="CollisionResponse"):
        plotting.plot_collision(car.crash(10.0))
