"""Plots of crash tests and models: kinematics, energies, pole-zero maps and Bode plots.

Pure helpers: each draws into the axes it is given (or new ones), returns
``(fig, axes)`` and saves nothing. They take whatever describes a crash:

- a measured test as `crashctl.Kinematics` or `crashctl.Pulse` (integrated);
- a model response `crashctl.CrashResponse`;
- a `crashctl.FitResult` (its model's response on the test's time base) or a
  `crashctl.Comparison` (all of its fits);
- for the system plots, a `crashctl.CrashModel` (or any of the above that
  carries one).

The figures follow the seed paper: `plot_kinematics` its Figs. 8–10
(acceleration in g, velocity, crush; test against models), `plot_energy` its
Fig. 11 (absorbed and kinetic energy) with the energy bookkeeping of one model
(kinetic + stored per spring + dissipated per damper = ½ M v0²),
`plot_pole_zero` and `plot_bode` the models as python-control systems
(`control.pole_zero_plot`, `control.bode_plot` on ``model.crush_tf()``, the
force on the measured mass to its crush).

Examples
--------
>>> import crashctl as cc
>>> h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
>>> fig, axes = plot_kinematics(None, h1.crash(cc.kmh(35)), h1.equivalent().crash(cc.kmh(35)))
>>> [ax.get_ylabel() for ax in axes]
['acceleration [g]', 'velocity [m/s]', 'crush [m]']
"""

import numpy as np

from .kinematics import Kinematics
from .models import MODELS, CrashResponse
from .units import G0

__all__ = ["plot_kinematics", "plot_energy", "plot_energy_breakdown", "plot_pole_zero",
           "plot_bode", "transfer_function", "curves", "plot_speeds", "speed_curves",
           "plot_collision"]

_SIGNALS = {"acceleration": ("acceleration [g]", 1.0 / G0),
            "velocity": ("velocity [m/s]", 1.0),
            "crush": ("crush [m]", 1.0)}
_TEST_STYLE = {"color": "black", "lw": 2.0}
#: one colour per registered model, by its place in the registry
_PALETTE = ("tab:gray", "tab:blue", "tab:green", "tab:red", "tab:orange", "tab:purple",
            "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "navy", "darkgoldenrod",
            "teal", "crimson", "darkviolet", "sienna")


# ---------------------------------------------------------------------------
# what is being plotted

def _expand(items):
    """Flatten Comparisons into their fits."""
    out = []
    for item in items:
        if item is None:
            continue
        if hasattr(item, "results") and hasattr(item, "best"):
            out.extend(item.results)
        elif isinstance(item, (list, tuple)):
            out.extend(_expand(item))
        else:
            out.append(item)
    return out


def _kinematics(item):
    """(Kinematics, default label, model or None) of a test, response, fit or pulse."""
    if isinstance(item, CrashResponse):
        return item, item.model.name, item.model
    if isinstance(item, Kinematics):
        model = getattr(item, "model", None)        # other model responses (two-phase, ...)
        return item, (model.name if model is not None else item.sysname), model
    if hasattr(item, "response") and hasattr(item, "model"):      # FitResult
        return item.response, item.model.name, item.model
    if hasattr(item, "integrate"):                                  # Pulse
        kin = item.integrate()
        return kin, item.channel.label, None
    raise TypeError(f"cannot plot a {type(item).__name__}: expected Kinematics, a Pulse, "
                    "a CrashResponse, a FitResult or a Comparison")


def curves(test, *models):
    """The kinematics to draw: ``[(kinematics, label, model or None), ...]``, test first.

    Parameters
    ----------
    test : Kinematics, Pulse or None
        The measured test (None: models only).
    *models : CrashResponse, FitResult or Comparison
        Model responses.

    Returns
    -------
    list of tuple

    Examples
    --------
    >>> import crashctl as cc
    >>> r = cc.Kelvin(k=4e5, c=2e4, m=1000.0).crash(10.0)
    >>> [label for _, label, _ in curves(None, r)]
    ['kelvin']
    """
    out = []
    if test is not None:
        kin, _, _ = _kinematics(test)
        out.append((kin, "test", None))
    for item in _expand(models):
        out.append(_kinematics(item))
    return out


def _registry_position(name):
    """Where a model name stands in the registry (None for an unregistered model)."""
    names = list(MODELS.all_models())
    return names.index(name) if name in names else None


def _linear(model):
    """The linear system of a model: itself, a two-phase model's loading law, or None."""
    if _is_system(model):
        return model
    law = getattr(model, "loading", None)
    return law if _is_system(law) else None


def _is_system(model):
    # a nonlinear law has the protocol's crush_tf too, which refuses it
    return (not isinstance(model, type) and getattr(model, "linear", True)
            and callable(getattr(model, "crush_tf", None)))


def _model_style(model, index):
    """Line style of a model's curves: its colour, dashed or dash-dotted where it needs telling apart."""
    style = {"lw": 1.4}
    # a two-phase model takes its loading law's colour
    law = getattr(model, "loading", None)
    base = model if law is None else law
    position = _registry_position(getattr(base, "name", None))
    style["color"] = f"C{index % 10}" if position is None else _PALETTE[position % len(_PALETTE)]
    equivalents = getattr(base, "equivalents", None)
    if not isinstance(base, type) and callable(equivalents):
        names = [n for n in equivalents() if _registry_position(n) is not None]
        if names and min(names, key=_registry_position) != base.name:
            style["ls"] = "--"      # drawn over an equivalent model, whose curves it covers
    if law is not None:
        style["ls"] = "-."      # a loading law with elastic unloading
        style["lw"] = 1.1
    return style


def _labels(labels, n, defaults):
    if labels is None:
        return list(defaults)
    labels = list(labels)
    if len(labels) != n:
        raise ValueError(f"labels must give one label per curve ({n}), got {len(labels)}")
    return labels


def _figure(n, figsize, **kwargs):
    """A new figure with `n` axes in a column, laid out so that legends beside the axes fit."""
    import matplotlib.pyplot as plt

    return plt.subplots(n, 1, squeeze=False, figsize=figsize, layout="constrained", **kwargs)


def _legend(ax, **kwargs):
    """A legend beside `ax` where the layout makes room for it, else inside, where it covers least.

    Inside, a legend of many curves covers some of them whatever its place;
    beside the axes it covers none. A constrained layout (the figures these
    functions make) shrinks the axes to fit it; in axes of another layout,
    the caller's, it stays inside.
    """
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    if isinstance(ax.figure.get_layout_engine(), ConstrainedLayoutEngine):
        return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)
    return ax.legend(loc="best", **kwargs)


def _axes(axes, n, figsize):
    if axes is None:
        fig, axes = _figure(n, figsize, sharex=True)
        return fig, axes[:, 0]
    axes = np.atleast_1d(np.asarray(axes, dtype=object)).ravel()
    if axes.size != n:
        raise ValueError(f"axes must hold {n} Axes, got {axes.size}")
    return axes[0].figure, axes


# ---------------------------------------------------------------------------
# kinematics (Figs. 8-10) and energies (Fig. 11)

def plot_kinematics(test, *models, signals=("acceleration", "velocity", "crush"), axes=None,
                    labels=None, events=True, title=None, view="test"):
    """Test against models: acceleration [g], velocity [m/s], crush [m] over time [ms].

    The seed paper's Figs. 8–10 in one column of axes.

    Parameters
    ----------
    test : Kinematics, Pulse or None
        The measured test, drawn in black (None: models only).
    *models : CrashResponse, FitResult or Comparison
        Model responses, drawn in one colour per model (a model with a
        dynamically equivalent form registered before it dashed, so that it
        shows over that one; two-phase models dash-dotted).
    signals : sequence of str, optional
        Which of ``"acceleration"``, ``"velocity"``, ``"crush"`` to plot, top to bottom.
    axes : sequence of matplotlib Axes, optional
        One per signal; new ones by default.
    labels : sequence of str, optional
        Legend labels, test first.
    events : bool, default True
        Mark each curve's maximum crush (C, t_m) on the crush axes.
    title : str, optional
        Title of the top axes.
    view : {'test', 'all'}, default 'test'
        With a test, ``'test'`` scales each axes to the test's range and a
        margin of a quarter of it either side, so that a model far off the
        test (a spring-mass fit, say) leaves the view rather than squeeze the
        test and the close fits into a sliver of it; ``'all'`` shows every
        curve whole.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes

    Notes
    -----
    In a figure the function makes, the legend stands beside the top axes,
    where it covers no curve; in axes given to it, it goes inside, where it
    covers least.

    Examples
    --------
    >>> import crashctl as cc
    >>> test = cc.datasets.nhtsa_10146().integrate()
    >>> fit = cc.fit("kelvin", test)
    >>> fig, axes = plot_kinematics(test, fit, signals=("crush",))
    >>> len(axes), len(axes[0].lines) >= 2
    (1, True)
    """
    if view not in ("test", "all"):
        raise ValueError(f"view must be 'test' or 'all', got {view!r}")
    signals = tuple(signals)
    bad = [s for s in signals if s not in _SIGNALS]
    if bad or not signals:
        raise ValueError(f"signals must be a non-empty selection of {tuple(_SIGNALS)}, got {signals!r}")
    items = curves(test, *models)
    if not items:
        raise ValueError("nothing to plot: give a test and/or model responses")
    names = _labels(labels, len(items), [label for _, label, _ in items])
    fig, axes = _axes(axes, len(signals), (8.6, 2.3 * len(signals) + 0.7))
    for i, ((kin, _, model), label) in enumerate(zip(items, names)):
        style = _TEST_STYLE if model is None and i == 0 and test is not None else \
            _model_style(model, i)
        for ax, signal in zip(axes, signals):
            _, factor = _SIGNALS[signal]
            ax.plot(kin.time * 1e3, getattr(kin, signal) * factor, label=label, **style)
            if events and signal == "crush" and np.isfinite(kin.max_crush):
                ax.plot(kin.time_of_max_crush * 1e3, kin.max_crush, "o", ms=4,
                        color=style["color"])
    for ax, signal in zip(axes, signals):
        ax.set_ylabel(_SIGNALS[signal][0])
        ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
        ax.grid(True, alpha=0.3)
        if view == "test" and test is not None and items[0][2] is None:
            values = getattr(items[0][0], signal) * _SIGNALS[signal][1]
            lo, hi = float(values.min()), float(values.max())
            pad = 0.25 * (hi - lo) or 1.0
            low, high = ax.get_ylim()
            ax.set_ylim(max(low, lo - pad), min(high, hi + pad))
    axes[-1].set_xlabel("time [ms]")
    _legend(axes[0], fontsize="small")
    if title:
        axes[0].set_title(title)
    return fig, axes


def plot_energy_breakdown(response, ax=None, *, title=None):
    """Where a model's impact energy ½ M v0² is at every instant, stacked [kJ].

    Kinetic energy of the mass(es), energy stored in each spring and energy
    dissipated so far in each damper; the stack adds up to ½ M v0² (the
    dashed line) at every time.

    Parameters
    ----------
    response : CrashResponse or FitResult
        A model's crash response.
    ax : matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : Axes

    Examples
    --------
    >>> import crashctl as cc
    >>> r = cc.Hybrid1(k1=1.3e4, k2=5.8e5, c=1.8e4, m=873.0).crash(cc.kmh(35))
    >>> fig, ax = plot_energy_breakdown(r)
    >>> [t.get_text() for t in ax.get_legend().get_texts()]
    ['kinetic', 'spring k1', 'spring k2', 'damper c', '½ M v0²']
    """
    kin, _, model = _kinematics(response)
    if isinstance(kin, CrashResponse):
        parts = {"kinetic": kin.kinetic_energy}
        parts.update({f"spring {k}": v for k, v in kin.spring_energy.items()})
        parts.update({f"damper {k}": v for k, v in kin.damper_energy.items()})
    elif model is not None and all(hasattr(kin, a) for a in
                                   ("kinetic_energy", "stored_energy", "dissipated_energy")):
        # a model response without per-element bookkeeping (e.g. two-phase models)
        parts = {"kinetic": kin.kinetic_energy, "stored": kin.stored_energy,
                 "dissipated": kin.dissipated_energy}
    else:
        raise TypeError("the energy breakdown needs a model response (CrashResponse or FitResult)")
    if ax is None:
        fig, ax = _figure(1, (8.6, 3.2))
        ax = ax[0, 0]
    else:
        fig = ax.figure
    t = kin.time * 1e3
    ax.stackplot(t, *(v / 1e3 for v in parts.values()), labels=list(parts), alpha=0.75)
    ax.axhline(kin.initial_energy / 1e3, color="black", ls="--", lw=1.0, label="½ M v0²")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("energy [kJ]")
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize="small")
    ax.set_title(title if title is not None else
                 f"energy of the {model.name} model: kinetic + stored + dissipated = ½ M v0²",
                 fontsize="medium")
    return fig, ax


def plot_energy(test, *models, breakdown=True, axes=None, labels=None):
    """Crush energy like the paper's Fig. 11, and one model's energy bookkeeping.

    The top axes show, for the test and each model, the energy absorbed so
    far ½ M (v0² − v(t)²) (solid) and the kinetic energy ½ M v(t)² (dotted),
    in kJ. The bottom axes (`breakdown`) stack one model's kinetic, stored
    (per spring) and dissipated (per damper) energy (`plot_energy_breakdown`).

    Parameters
    ----------
    test : Kinematics, Pulse or None
        The measured test; it needs a mass.
    *models : CrashResponse, FitResult or Comparison
    breakdown : bool, int, str, CrashResponse or FitResult, default True
        Which model's breakdown to draw: True the first model, an index or a
        model name among `models`, or another response; False for none.
    axes : sequence of Axes, optional
        Two (one without a breakdown).
    labels : sequence of str, optional
        Legend labels, test first.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes

    Examples
    --------
    >>> import crashctl as cc
    >>> r = cc.Kelvin(k=4e5, c=2e4, m=1000.0).crash(10.0)
    >>> fig, axes = plot_energy(None, r)
    >>> len(axes)
    2
    """
    from matplotlib.lines import Line2D

    items = curves(test, *models)
    if not items:
        raise ValueError("nothing to plot: give a test and/or model responses")
    model_items = [(kin, label) for kin, label, model in items if model is not None]
    chosen = None
    if breakdown is not False and breakdown is not None:
        if breakdown is True:
            chosen = model_items[0][0] if model_items else None
        elif isinstance(breakdown, (int, np.integer)) and not isinstance(breakdown, bool):
            chosen = model_items[int(breakdown)][0]
        elif isinstance(breakdown, str):
            hits = [kin for kin, label in model_items if label == breakdown]
            if not hits:
                raise ValueError(f"no model {breakdown!r} to break down; have "
                                 f"{', '.join(label for _, label in model_items) or 'none'}")
            chosen = hits[0]
        else:
            chosen = _kinematics(breakdown)[0]
    n = 2 if chosen is not None else 1
    fig, axes = _axes(axes, n, (8.6, 3.0 * n + 0.6))
    names = _labels(labels, len(items), [label for _, label, _ in items])
    ax = axes[0]
    # one legend entry per curve's colour and one per kind of energy, not one per line
    handles = []
    for i, ((kin, _, model), label) in enumerate(zip(items, names)):
        if kin.mass is None:
            raise ValueError(f"{label}: the kinematics have no mass, so no energies")
        style = _TEST_STYLE if model is None and i == 0 and test is not None else \
            _model_style(model, i)
        t = kin.time * 1e3
        ax.plot(t, kin.absorbed_energy / 1e3, label=f"{label} absorbed", **style)
        dotted = dict(style, ls=":")
        ax.plot(t, kin.kinetic_energy / 1e3, label=f"{label} kinetic", **dotted)
        handles.append(Line2D([], [], label=label, **style))
    handles += [Line2D([], [], color="0.35", lw=1.4, label="absorbed (solid)"),
                Line2D([], [], color="0.35", lw=1.4, ls=":", label="kinetic (dotted)")]
    ax.set_ylabel("energy [kJ]")
    if n == 1:
        ax.set_xlabel("time [ms]")
    ax.grid(True, alpha=0.3)
    _legend(ax, handles=handles, fontsize="small")
    ax.set_title("crush energy: absorbed ½M(v0² − v²) and kinetic ½Mv²", fontsize="medium")
    if chosen is not None:
        plot_energy_breakdown(chosen, axes[1])
    return fig, axes


# ---------------------------------------------------------------------------
# python-control views

def _model(item):
    """The linear model of a model, a response or a fit."""
    for candidate in (item, getattr(item, "model", None)):
        if _is_system(candidate):
            return candidate
        if getattr(candidate, "loading", None) is not None:
            raise TypeError(f"{candidate.name} is not a linear time-invariant system (it switches "
                            "to unloading); plot its loading law, model.loading")
    raise TypeError(f"expected a crash model, a CrashResponse or a FitResult, got {type(item).__name__}")


def transfer_function(model):
    """The SISO force-to-crush transfer function plotted for a model [m/N].

    ``model.crush_tf()``: from the force on the measured mass to its crush
    (for `TwoMass`, whose ``tf()`` is 2×2, from the force on m2 to the
    crush of m2, the passenger compartment where the accelerometer sits).

    Parameters
    ----------
    model : CrashModel, CrashResponse or FitResult

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    TypeError
        For anything else, and for a two-phase model (not a linear system;
        its loading law, ``model.loading``, is).

    Examples
    --------
    >>> import crashctl as cc
    >>> tm = cc.TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    >>> G = transfer_function(tm)
    >>> G.ninputs, G.noutputs, G.output_labels
    (1, 1, ['x2'])
    """
    return _model(model).crush_tf()


#: poles and zeros this many times faster than the median are kept out of the default view
_SPREAD = 1e4


def _in_view(values):
    """Which of `values` lie within `_SPREAD` times the median nonzero magnitude.

    A fit that runs a parameter to its search bound leaves a pole (and a
    zero) many decades away from the others; scaling the view to it would
    flatten every other model onto the origin.
    """
    mag = np.abs(np.asarray(values))
    nonzero = mag[mag > 0]
    if not nonzero.size:
        return np.ones(mag.shape, bool)
    return mag <= _SPREAD * np.median(nonzero)


def _label(model, G):
    """A model's name, with the channel plotted where the model has several masses."""
    if getattr(model, "measured", None) is None:
        return model.name
    return f"{model.name} ({G.input_labels[0]} → {G.output_labels[0]})"


def _systems(models, labels):
    """(linear models, their transfer functions, labels, models that style them)."""
    entries = []
    for m in models:
        if hasattr(m, "results") and hasattr(m, "best"):
            # inside a Comparison a two-phase fit is shown by its loading law, named as such;
            # given on its own it is an error (it is not a linear system)
            for r in m.results:
                law = _linear(r.model)
                if law is None:
                    continue
                G = law.crush_tf()
                name = _label(law, G) if law is r.model else f"{r.model.name}: loading law"
                entries.append((law, G, name, r.model))
        else:
            for item in _expand([m]):
                law = _model(item)
                G = law.crush_tf()
                entries.append((law, G, _label(law, G), law))
    if not entries:
        raise ValueError("give at least one model" if not _expand(models) else
                         "none of the models is a linear time-invariant system")
    items, systems, defaults, styled = (list(x) for x in zip(*entries))
    return items, systems, _labels(labels, len(items), defaults), styled


def plot_pole_zero(*models, ax=None, labels=None, title="Pole-zero map: force → crush"):
    """Pole-zero map of models' force-to-crush transfer functions (`control.pole_zero_plot`).

    Poles and zeros many decades faster than the others (a fit that ran to
    a search bound) are drawn but left out of the view; the title counts them.

    Parameters
    ----------
    *models : CrashModel, CrashResponse, FitResult or Comparison
        A Comparison's two-phase fits are shown by their loading laws.
    ax : matplotlib Axes, optional
    labels : sequence of str, optional
        One per model; default the model names.
    title : str, optional

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : Axes

    Examples
    --------
    >>> import crashctl as cc
    >>> h1 = cc.Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
    >>> fig, ax = plot_pole_zero(h1, h1.equivalent())
    >>> [t.get_text() for t in ax.get_legend().get_texts()]
    ['hybrid1', 'hybrid2']
    """
    import control as ct
    from matplotlib.lines import Line2D

    items, systems, names, styled = _systems(models, labels)
    if ax is None:
        fig, ax = _figure(1, (8.0, 4.8))
        ax = ax[0, 0]
    handles = []
    for i, (G, name, model) in enumerate(zip(systems, names, styled)):
        color = _model_style(model, i)["color"]
        # every other model drawn larger, so that its markers ring those of the one before:
        # equivalent models fit alike, so they sit next to each other in a ranking
        size = 13 if i % 2 else 7
        ct.pole_zero_plot(G, ax=ax, color=color, marker_size=size, title=title)
        handles.append(Line2D([], [], color=color, marker="x", ms=7, ls="", label=name))
    _legend(ax, handles=handles, fontsize="small", title="× poles, ○ zeros",
            title_fontsize="small")
    points = np.concatenate([np.concatenate([G.poles(), G.zeros()]) for G in systems])
    shown = _in_view(points)
    if not shown.all():
        inside, outside = points[shown], points[~shown]
        re = np.concatenate([inside.real, [0.0]])
        im = np.abs(inside.imag).max(initial=0.0)
        pad_x = 0.08 * (re.max() - re.min()) or 1.0
        pad_y = 0.08 * 2 * im or 1.0
        ax.set_xlim(re.min() - pad_x, re.max() + pad_x)
        ax.set_ylim(-im - pad_y, im + pad_y)
        ax.set_title(f"{title}\n({outside.size} beyond the view, up to |s| = "
                     f"{np.abs(outside).max():.3g} 1/s)", fontsize="medium")
    ax.set_xlabel("real part [1/s]")
    ax.set_ylabel("imaginary part [rad/s]")
    ax.axvline(0.0, color="0.7", lw=0.6, zorder=0)
    return ax.figure, ax


def plot_bode(*models, axes=None, labels=None, omega_limits=None, omega_num=None,
              title="Bode plot: force → crush"):
    """Bode plot of models' force-to-crush transfer functions (`control.bode_plot`).

    Magnitude in m/N (the static value is the structure's compliance), phase
    in degrees, frequency in rad/s. By default the frequencies span two
    decades beyond the poles, leaving out poles many decades faster than
    the others (a fit that ran to a search bound).

    Parameters
    ----------
    *models : CrashModel, CrashResponse, FitResult or Comparison
        A Comparison's two-phase fits are shown by their loading laws.
    axes : array of 2 Axes, optional
        Magnitude and phase axes.
    labels : sequence of str, optional
    omega_limits : (float, float), optional
        Frequency range [rad/s]; default two decades beyond the poles.
    omega_num : int, optional
        Number of frequencies.
    title : str, optional

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (2,)

    Examples
    --------
    >>> import crashctl as cc
    >>> fig, axes = plot_bode(cc.Kelvin(k=4e5, c=2e4, m=1000.0))
    >>> axes.shape
    (2,)
    """
    import control as ct

    items, systems, names, styled = _systems(models, labels)
    if omega_limits is None:
        p = np.abs(np.concatenate([m.poles() for m in items]))
        p = p[p > 0]
        p = p[_in_view(p)]
        p = p[p > 1e-9 * p.max()]
        omega_limits = (10 ** np.floor(np.log10(p.min() / 10)), 10 ** np.ceil(np.log10(p.max() * 10)))
    if axes is None:
        fig, axes = _figure(2, (8.0, 5.6), sharex=True)
    else:
        axes = np.asarray(axes, dtype=object).reshape(2, 1)
    for i, (G, name, model) in enumerate(zip(systems, names, styled)):
        style = _model_style(model, i)
        cp = ct.bode_plot(G, ax=axes, label=name, omega_limits=omega_limits,
                          omega_num=omega_num, title=title, **style)
    axes = np.asarray(cp.axes).ravel()
    for ax in axes:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    for ax in axes:
        # python-control's dark grid on every decade and minor tick drowns the curves
        ax.grid(True, which="major", color="0.75", lw=0.6)
        ax.grid(True, which="minor", color="0.9", lw=0.4)
    _legend(axes[0], fontsize="small")
    if title:
        axes[0].set_title(title, fontsize="medium")
    axes[0].set_ylabel("magnitude [m/N]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("frequency [rad/s]")
    return cp.figure, axes


# ---------------------------------------------------------------------------
# across impact speeds

#: the panels of `plot_speeds`: metric key, axis label, factor from SI
_SPEED_PANELS = (("max_crush", "maximum crush C [m]", 1.0),
                 ("time_of_max_crush", "time of maximum crush t_m [ms]", 1e3),
                 ("peak_deceleration", "peak deceleration [g]", 1.0 / G0),
                 ("restitution", "restitution e", 1.0),
                 ("rebound_velocity", "rebound velocity v′ [m/s]", 1.0),
                 ("energy_dissipated", "energy dissipated ΔE′ [kJ]", 1e-3))


def speed_curves(fit, speeds=None, *, level=0.95, samples=15):
    """The model line and band of `plot_speeds`: metrics and intervals over impact speed.

    Parameters
    ----------
    fit : SpeedFit
        A fit across speeds (`crashctl.fitting.fit_speeds`).
    speeds : array_like, optional
        Impact speeds [m/s]; default `samples` speeds from 0.8 times the
        slowest test to 1.2 times the fastest.
    level : float, optional
        Coverage of the band (default 0.95).
    samples : int, optional

    Returns
    -------
    dict
        ``"v0"`` (the speeds, m/s) and, for each metric of the panels,
        ``(value, lower, upper)`` arrays in SI units; NaN where the fitted
        laws give no model (a two-phase model whose permanent crush exceeds
        its maximum crush there). The dissipated energy
        ΔE′ = (1 − e²) ½ m v0² takes its band from the restitution's.

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
    >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
    >>> curves = speed_curves(cc.fitting.fit_speeds("kelvin", tests), samples=3)
    >>> np.round(curves["v0"], 2).tolist()
    [8.0, 13.0, 18.0]
    """
    from .errors import ModelError

    lo, hi = fit.speed_range
    v = (np.linspace(0.8 * lo, 1.2 * hi, int(samples)) if speeds is None
         else np.asarray(speeds, float).ravel())
    keys = [k for k, _, _ in _SPEED_PANELS if k != "energy_dissipated"]
    out = {"v0": v}
    cols = {k: np.full((3, v.size), np.nan) for k in keys}
    mass = float(np.mean(fit.masses))
    for i, v0 in enumerate(v):
        try:
            p = fit.predict(v0, mass, level=level)
        except ModelError:
            continue
        for k in keys:
            cols[k][:, i] = p.metrics[k], *p.intervals[k]
    out.update({k: tuple(c) for k, c in cols.items()})
    e, e_lo, e_hi = cols["restitution"]
    energy = 0.5 * mass * v ** 2
    # (1 − e²) falls as e rises: the band's edges swap
    out["energy_dissipated"] = ((1 - e ** 2) * energy,
                                (1 - np.clip(e_hi, 0, None) ** 2) * energy,
                                (1 - np.clip(e_lo, 0, None) ** 2) * energy)
    return out


def plot_speeds(fit, *, curves=None, level=0.95, axes=None, title=None):
    """Crash metrics against impact speed: the tests as points, the model as a line with its band.

    Six panels: maximum crush C, its time t_m, peak deceleration,
    restitution e, rebound velocity v′ and the energy dissipated ΔE′,
    against the impact speed [km/h]; each test of the fit as a point, the
    fitted laws' model (at the tests' mean mass) as a line with the
    prediction band of `SpeedFit.predict` shaded (the laws' parameter
    uncertainty only, not the scatter of repeated tests); the fitted range
    of speeds is marked.

    Parameters
    ----------
    fit : SpeedFit
    curves : dict, optional
        `speed_curves` of the fit, if computed already.
    level : float, optional
        Coverage of the band (default 0.95).
    axes : array of 6 Axes, optional
    title : str, optional

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (6,)

    Examples
    --------
    >>> import numpy as np
    >>> import crashctl as cc
    >>> truth = cc.Kelvin(k=4e5, c=2e4, m=1500.0)
    >>> tests = [truth.crash(v, t=np.arange(0, 0.2, 1e-3)) for v in (10.0, 15.0)]
    >>> fig, axes = plot_speeds(cc.fitting.fit_speeds("kelvin", tests),
    ...                         curves=None, level=0.9)
    >>> axes.shape, axes[0].get_ylabel()
    ((6,), 'maximum crush C [m]')
    """
    import matplotlib.pyplot as plt

    curves = speed_curves(fit, level=level) if curves is None else curves
    if axes is None:
        fig, axes = plt.subplots(3, 2, figsize=(9.0, 8.4), sharex=True, layout="constrained")
    axes = np.asarray(axes, dtype=object).ravel()
    if axes.size != len(_SPEED_PANELS):
        raise ValueError(f"axes must hold {len(_SPEED_PANELS)} Axes, got {axes.size}")
    fig = axes[0].figure
    x = np.asarray(curves["v0"]) * 3.6
    measured = [r.test.metrics for r in fit.tests]
    tv = np.array(fit.speeds) * 3.6
    color = _model_style(_speed_model(fit), 0)["color"]
    lo, hi = (v * 3.6 for v in fit.speed_range)
    for ax, (key, label, factor) in zip(axes, _SPEED_PANELS):
        value, lower, upper = (np.asarray(c) * factor for c in curves[key])
        ax.fill_between(x, lower, upper, color=color, alpha=0.2, lw=0,
                        label=f"{100 * level:g} % band")
        ax.plot(x, value, color=color, lw=1.6, label=f"{fit.name} ({_laws_label(fit)})")
        points = np.array([float(getattr(m, key)) for m in measured]) * factor
        ax.plot(tv, points, "o", color="black", ms=5, label="tests", zorder=3)
        ax.axvspan(lo, hi, color="0.93", zorder=0, lw=0)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[-2:]:
        ax.set_xlabel("impact speed v0 [km/h]")
    axes[0].legend(fontsize="small", loc="upper left")
    fig.suptitle(title if title is not None else
                 f"{fit.name} across impact speeds: {len(fit.speeds)} tests (fitted range "
                 "shaded grey)", fontsize="medium")
    return fig, axes


def _speed_model(fit):
    """A model of the fit, for its colour."""
    return fit.tests[0].model if fit.tests else None


def _laws_label(fit):
    varying = [f"{k} {law}" for k, law in fit.laws.items() if law != "constant"]
    return ", ".join(varying) if varying else "all constant"


# ---------------------------------------------------------------------------
# collisions between vehicles

def plot_collision(response, *, axes=None, title=None, names=("A", "B")):
    """A head-on collision: both vehicles' velocities and decelerations, and the force–crush loop.

    Left, over time [ms]: each vehicle's velocity toward the other [km/h]
    (the time of common velocity marked, where the two meet), its
    acceleration [g] (negative while it is slowed; its peak marked) and the
    contact force [kN] with the end of contact. Right: the contact force
    against the mutual crush [m], loading and unloading (the loop's area is
    the energy the structures keep), the maximum mutual crush marked.

    Parameters
    ----------
    response : CollisionResponse
        Of `crashctl.collide` (against `crashctl.RIGID_BARRIER` only vehicle A).
    axes : array of 4 Axes, optional
        Velocity, acceleration, force over time, and the loop.
    title : str, optional
    names : (str, str), optional
        The vehicles' names in the legend.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (4,)

    Examples
    --------
    >>> import crashctl as cc
    >>> car = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
    >>> r = cc.collide(car, car.replace(m=2000.0), cc.kmh(50), cc.kmh(30))
    >>> fig, axes = plot_collision(r)
    >>> [ax.get_ylabel() for ax in axes]
    ['velocity [km/h]', 'acceleration [g]', 'contact force [kN]', 'contact force [kN]']
    """
    import matplotlib.pyplot as plt

    if not hasattr(response, "contact_force") or not hasattr(response, "a"):
        raise TypeError(f"plot_collision needs a CollisionResponse (crashctl.collide), got "
                        f"{type(response).__name__}")
    if axes is None:
        fig = plt.figure(figsize=(11.0, 7.2), layout="constrained")
        grid = fig.add_gridspec(3, 2, width_ratios=(1.25, 1.0))
        left = [fig.add_subplot(grid[0, 0])]
        left += [fig.add_subplot(grid[i, 0], sharex=left[0]) for i in (1, 2)]
        axes = np.array(left + [fig.add_subplot(grid[:, 1])], dtype=object)
    axes = np.asarray(axes, dtype=object).ravel()
    if axes.size != 4:
        raise ValueError(f"axes must hold 4 Axes, got {axes.size}")
    fig = axes[0].figure
    t = response.time * 1e3
    events = response.events
    colors = ("tab:blue", "tab:red")
    for side, name, color in zip((response.a, response.b), names, colors):
        if side is None:
            continue
        label = f"{name}: {side.model.name}, {side.mass:.0f} kg, {side.speed * 3.6:.4g} km/h"
        axes[0].plot(t, side.velocity * 3.6, color=color, lw=1.6, label=label)
        axes[1].plot(t, side.acceleration / G0, color=color, lw=1.6, label=name)
        if np.isfinite(side.peak_deceleration):
            axes[1].plot(side.time_of_peak_deceleration * 1e3, -side.peak_deceleration / G0, "o",
                         color=color, ms=4)
    t_c, t_sep = events["common_velocity"], events["separation"]
    for ax in axes[:3]:
        ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
        ax.grid(True, alpha=0.3)
        if np.isfinite(t_c):
            ax.axvline(t_c * 1e3, color="0.45", ls="--", lw=0.9)
        if np.isfinite(t_sep):
            ax.axvline(t_sep * 1e3, color="0.45", ls=":", lw=0.9)
    force = response.contact_force / 1e3
    axes[2].plot(t, force, color="black", lw=1.4)
    axes[0].set_ylabel("velocity [km/h]")
    axes[1].set_ylabel("acceleration [g]")
    axes[2].set_ylabel("contact force [kN]")
    axes[2].set_xlabel("time [ms]  (dashed: common velocity, dotted: end of contact)")
    axes[0].legend(fontsize="small", loc="best")
    contact = (response.time <= t_sep) if np.isfinite(t_sep) else np.ones(t.size, bool)
    loop = axes[3]
    loop.plot(response.mutual_crush[contact], force[contact], color="black", lw=1.6)
    C = response.max_mutual_crush
    at = np.interp(t_c, response.time, force) if np.isfinite(t_c) else np.nan
    loop.plot([C], [at], "o", color="black", ms=5,
              label=f"maximum mutual crush {C:.3g} m at {t_c * 1e3:.3g} ms")
    loop.set_xlabel("mutual crush [m]")
    loop.set_ylabel("contact force [kN]")
    loop.grid(True, alpha=0.3)
    loop.legend(fontsize="small", loc="upper left")
    loop.set_title(f"force–mutual-crush loop: ΔE = {response.energy_absorbed / 1e3:.4g} kJ, "
                   f"e = {response.restitution:.3g}", fontsize="medium")
    fig.suptitle(title if title is not None else
                 f"head-on collision, closing speed {response.closing_speed * 3.6:.4g} km/h",
                 fontsize="medium")
    return fig, axes
