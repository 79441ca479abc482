"""The seed paper's model results, recomputed beside the values it prints.

Pawlus, Robbersmyr, Karimi, Fanghol: "The performance investigation of
viscoelastic hybrid models in vehicle crash event representation". `PAPER`
holds the only numbers quoted from it: the inputs (Table 2, the mass and
speed, the two-mass example's parameters) and the values the results are
compared with. `rows` recomputes Tables 1, 3 and 4, Sections 2.3, 3.3, 3.4
and 5.1 and the energies of Fig. 11; `table` lays the rows out as text;
`figures` draws the model side of Figs. 2, 8–11 and the models as
python-control systems. ``crashctl paper`` prints and saves them.

Examples
--------
>>> sections = rows()
>>> title, table3 = sections[1]
>>> title.split(":")[0]
'Table 3'
>>> label, unit, value, paper = table3[0]
>>> label, unit, round(value), paper
('hybrid1 k1', 'N/m', 13328, 13328.0)
"""

import textwrap

import numpy as np

from .metrics import crash_metrics
from .models import Hybrid1, Hybrid2, TwoMass
from .units import kmh

__all__ = ["PAPER", "models", "rows", "table", "figures"]

#: Values quoted from the seed paper: its inputs and the results they are compared with.
PAPER = {
    "table2": {"t": -32.75, "u": 684.60, "v": -500.00},            # [1/s, 1/s², 1/s³]
    "mass": 873.0,                                                  # [kg]
    "v0_kmh": 35.0,                                                 # [km/h]
    "table3": {"hybrid1": {"k1": 13328.0, "k2": 584330.0, "c": 17842.0},
               "hybrid2": {"k1": 13632.0, "k2": 597660.0, "c": 18665.0}},   # [N/m, N/m, N·s/m]
    "table4": {"test": {"C": 51.0, "t_m": 76.0}, "model": {"C": 52.0, "t_m": 104.0}},  # [cm, ms]
    "fig7_fit": {"rmse": 0.02278, "sse": 0.9079},
    "two_mass": {"m1": 450.0, "m2": 900.0, "c1": 13300.0, "c2": 9800.0,
                 "k1": 1099000.0, "k2": 693000.0, "v0_kmh": 50.0,
                 "polynomial": {"t": 62.0, "u": 5074.0, "v": 49350.0, "w": 1880511.0}},
}

# the paper's two hybrids, in the order it discusses them
_HYBRIDS = (Hybrid1, Hybrid2)


def models():
    """The paper's models: both hybrids from Table 2 and the two-mass example.

    Returns
    -------
    dict
        ``{"hybrid1": Hybrid1, "hybrid2": Hybrid2, "two-mass": TwoMass}``.

    Examples
    --------
    >>> m = models()
    >>> round(m["hybrid2"].k1), m["two-mass"].m2
    (13632, 900.0)
    """
    t2 = PAPER["table2"]
    out = {cls.name: cls.from_coefficients(t2["t"], t2["u"], t2["v"], m=PAPER["mass"])
           for cls in _HYBRIDS}
    tm = PAPER["two_mass"]
    out[TwoMass.name] = TwoMass(**{k: tm[k] for k in TwoMass.parameter_names()})
    return out


def rows():
    """The paper's model results recomputed: ``[(title, [(label, unit, crashctl, paper)])]``.

    ``paper`` is the paper's value (None where it prints none); booleans
    state whether a condition or an observation of the paper holds.

    Returns
    -------
    list of (str, list of tuple)

    Examples
    --------
    >>> table4 = dict((title.split(":")[0], r) for title, r in rows())["Table 4"]
    >>> label, unit, value, paper = table4[0]
    >>> label, unit, round(value, 1), paper
    ('hybrid1 C', 'cm', 51.6, 52.0)
    """
    P = PAPER
    m, v0 = P["mass"], kmh(P["v0_kmh"])
    t2 = P["table2"]
    units3 = (("k1", "N/m"), ("k2", "N/m"), ("c", "N·s/m"))
    paper_models = models()
    sections = []

    # Table 1 evaluated at the paper's Table 3 parameters: do they give Table 2?
    out = []
    for cls in _HYBRIDS:
        h = cls(**P["table3"][cls.name], m=m)
        for name, unit, value in zip("tuv", ("1/s", "1/s²", "1/s³"), h.coefficients):
            out.append((f"{cls.name} {name}", unit, value, t2[name]))
    sections.append(("Table 1: t, u, v of s³ − t s² + u s − v from Table 3 (paper: Table 2)", out))

    # Table 3 from Table 2
    out = []
    hybrids = {cls.name: paper_models[cls.name] for cls in _HYBRIDS}
    for name, h in hybrids.items():
        for key, unit in units3:
            out.append((f"{name} {key}", unit, getattr(h, key), P["table3"][name][key]))
    sections.append((f"Table 3: hybrid parameters from Table 2 (t = {t2['t']:g}, u = {t2['u']:g}, "
                     f"v = {t2['v']:g}, m = {m:g} kg)", out))

    # Equivalence (7)-(9): hybrid 1 from the paper's own hybrid 2
    k12, k22, c2 = (P["table3"]["hybrid2"][k] for k in ("k1", "k2", "c"))
    eq = {"k1": k12 * k22 / (k12 + k22), "k2": k22 ** 2 / (k12 + k22),
          "c": k22 ** 2 / (k12 + k22) ** 2 * c2}
    via_model = Hybrid2(k1=k12, k2=k22, c=c2, m=m).equivalent()
    out = []
    for key, unit in units3:
        out.append((f"{key} by (7)–(9)", unit, eq[key], P["table3"]["hybrid1"][key]))
        out.append((f"{key} by Hybrid2.equivalent()", unit, getattr(via_model, key),
                    P["table3"]["hybrid1"][key]))
    sections.append(("Section 3.3: hybrid 1 from the paper's hybrid 2 by (7)–(9) "
                     "(paper: Table 3, hybrid 1)", out))

    # Roots, Section 3.4
    h1, h2 = hybrids["hybrid1"], hybrids["hybrid2"]
    r = h1.poles()
    out = [("β, the real root", "1/s", h1.beta, None),
           ("ε, formula of 3.4", "1/s", h1.epsilon, None),
           ("ω, formula of 3.4", "rad/s", h1.omega, None),
           ("ε, numeric roots", "1/s", float(r[np.abs(r.imag) > 0].real[0]), None),
           ("ω, numeric roots", "rad/s", float(np.abs(r.imag).max()), None)]
    sections.append((f"Section 3.4: roots of the cubic ({h1.pole_case}; paper: no values)", out))

    # Section 5.1 constraints
    t, u, v = t2["t"], t2["u"], t2["v"]
    out = [("u·t < v < 0", "", bool(u * t < v < 0), True),
           ("v·m < t < 0 (dimensionally inconsistent)", "", bool(v * m < t < 0), True)]
    sections.append(("Section 5.1: constraints on t, u, v (paper: Table 2 satisfies them)", out))

    # Table 4, model side
    r1, r2 = h1.crash(v0), h2.crash(v0)
    out = []
    for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
        out.append((f"{name} C", "cm", 100 * resp.max_crush, P["table4"]["model"]["C"]))
        out.append((f"{name} t_m", "ms", 1e3 * resp.time_of_max_crush, P["table4"]["model"]["t_m"]))
    x, _, _ = h1.closed_form(v0, [r1.time_of_max_crush])
    out.append(("hybrid1 C by the closed form (10)", "cm", 100 * float(x[0]),
                P["table4"]["model"]["C"]))
    out.append(("real car C (paper's test)", "cm", None, P["table4"]["test"]["C"]))
    out.append(("real car t_m (paper's test)", "ms", None, P["table4"]["test"]["t_m"]))
    sections.append((f"Table 4: maximum dynamic crush C and its time t_m at {P['v0_kmh']:g} km/h",
                     out))

    # Energies (Fig. 11, eqs. (13)-(16)) and the energy absorbers
    me = r1.metrics

    def at(resp, values, time):
        return float(np.interp(time, resp.time, values)) / 1e3

    t_m, t_sep = me.time_of_max_crush, me.separation_time
    out = [("ΔE = ½mv0² (15)", "kJ", me.energy_absorbed / 1e3, None),
           ("e = |v′|/v0 (13)", "", me.restitution, None),
           ("rebound velocity v′", "m/s", me.rebound_velocity, None),
           ("ΔE′ = (1 − e²)ΔE (16)", "kJ", me.energy_dissipated / 1e3, None)]
    for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
        out.append((f"{name} damper c: dissipated by t_sep", "kJ",
                    at(resp, resp.damper_energy["c"], t_sep), None))
    for key in ("k1", "k2"):
        for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
            out.append((f"{name} spring {key}: stored at t_m", "kJ",
                        at(resp, resp.spring_energy[key], t_m), None))
    sections.append(("Fig. 11: energies (paper: plotted only). The mass's energy and the damper's "
                     "dissipation agree for both hybrids; the springs share the stored energy "
                     "differently (the paper's 'no equivalence among the absorbers')", out))

    # Two-mass example, Section 2.3
    tm_p = P["two_mass"]
    tm = paper_models["two-mass"]
    m1, m2, k1, k2, c1, c2 = (tm_p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2"))
    printed_u = (m1 * k2 + m2 * (k1 + k2 + c1 * c2)) / (m1 * m2)
    out = [(name, unit, value, tm_p["polynomial"][name])
           for name, unit, value in zip("tuvw", ("1/s", "1/s²", "1/s³", "1/s⁴"), tm.coefficients)]
    out.append(("u as printed in 2.2 (misprint)", "1/s²", printed_u, tm_p["polynomial"]["u"]))
    tr = tm.crash(kmh(tm_p["v0_kmh"]))
    front = crash_metrics(tr.time, tr.output("x1"), tr.output("v1"), tr.output("a1"),
                          v0=tr.v0, mass=m1)
    out += [("fore-frame m1: maximum displacement", "m", front.max_crush, None),
            ("fore-frame m1: its time", "ms", 1e3 * front.time_of_max_crush, None),
            ("aft-frame m2: maximum displacement", "m", tr.max_crush, None),
            ("aft-frame m2: its time", "ms", 1e3 * tr.time_of_max_crush, None),
            ("m1 deforms less than m2", "", bool(front.max_crush < tr.max_crush), True),
            ("m1 peaks before m2", "", bool(front.time_of_max_crush < tr.time_of_max_crush), True)]
    sections.append((f"Section 2.3: two-mass example at {tm_p['v0_kmh']:g} km/h, "
                     "s⁴ + t s³ + u s² + v s + w (Fig. 2 only plotted)", out))
    return sections


def _cell(value, width):
    if value is None:
        return f"{'—':>{width}}"
    if isinstance(value, (bool, np.bool_)):
        return f"{'yes' if value else 'no':>{width}}"
    if not np.isfinite(value):
        return f"{'—':>{width}}"
    # all the integer digits of a large value (the two-mass w has seven)
    digits = 6 if value == 0 else max(6, int(np.floor(np.log10(abs(value)))) + 1)
    return f"{value:>{width}.{digits}g}"


def _difference(value, paper):
    if (value is None or paper is None or isinstance(value, (bool, np.bool_))
            or isinstance(paper, bool) or paper == 0 or not np.isfinite(value)):
        return ""
    d = 100 * (value - paper) / abs(paper)
    return f"{d:+.0f} %" if abs(d) >= 100 else f"{d:+.2g} %"


def table(sections=None):
    """The rows as text: each section's quantities, crashctl's value, the paper's, the difference.

    Parameters
    ----------
    sections : list, optional
        As returned by `rows` (default: computed).

    Returns
    -------
    str

    Examples
    --------
    >>> text = table()
    >>> any(line.strip().startswith("hybrid1 k1 [N/m]") for line in text.splitlines())
    True
    """
    sections = rows() if sections is None else sections
    lines = ["Pawlus et al., hybrid models of a vehicle crash: the model results recomputed.",
             "'crashctl' values are computed by crashctl; 'paper' values are quoted from the paper.",
             ""]
    for title, entries in sections:
        lines += textwrap.wrap(title, 88, subsequent_indent="  ")
        lines += [f"  {'quantity':<46}{'crashctl':>12}{'paper':>11}{'difference':>11}"]
        for label, unit, value, paper in entries:
            q = label + (f" [{unit}]" if unit else "")
            lines.append(f"  {q:<46}{_cell(value, 12)}{_cell(paper, 11)}"
                         f"{_difference(value, paper):>11}")
        lines.append("")
    lines.append("\n".join(textwrap.wrap(
        f"Not reproduced: the Fig. 7 fit to the test (paper: RMSE = {PAPER['fig7_fit']['rmse']} m, "
        f"SSE = {PAPER['fig7_fit']['sse']} m²) needs the paper's measurement, which is not "
        "distributed; the test side of Table 4 is quoted only.", 88)))
    return "\n".join(lines)


def figures():
    """The paper's figures, model side, by file name (nothing is saved).

    ``paper_kinematics.png`` (Figs. 8–10), ``paper_energy.png`` (Fig. 11
    and hybrid 2's energy bookkeeping), ``paper_two_mass.png`` (Fig. 2),
    ``paper_pole_zero.png`` and ``paper_bode.png`` (the models as
    python-control systems).

    Returns
    -------
    dict
        File name → matplotlib Figure; closing them is the caller's business.

    Examples
    --------
    >>> import matplotlib.pyplot as plt
    >>> figs = figures()
    >>> sorted(figs)[:2]
    ['paper_bode.png', 'paper_energy.png']
    >>> plt.close("all")
    """
    import matplotlib.pyplot as plt

    from . import plotting

    paper_models = models()
    h1, h2, tm = paper_models["hybrid1"], paper_models["hybrid2"], paper_models["two-mass"]
    v0 = kmh(PAPER["v0_kmh"])
    r1, r2 = h1.crash(v0), h2.crash(v0)
    out = {}
    fig, _ = plotting.plot_kinematics(None, r1, r2, title=f"Hybrid models at {PAPER['v0_kmh']:g} "
                                      "km/h (model side of the paper's Figs. 8–10)")
    out["paper_kinematics.png"] = fig
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 10.0), sharex=True)
    plotting.plot_energy(None, r1, r2, breakdown=0, axes=axes[:2])
    plotting.plot_energy_breakdown(r2, axes[2])
    out["paper_energy.png"] = fig
    tr = tm.crash(kmh(PAPER["two_mass"]["v0_kmh"]))
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    ax.plot(tr.time * 1e3, tr.output("x1"), label="x1, fore-frame m1")
    ax.plot(tr.time * 1e3, tr.crush, label="x2, aft-frame m2")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("displacement [m]")
    ax.set_title(f"Two-mass example at {PAPER['two_mass']['v0_kmh']:g} km/h (the paper's Fig. 2)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    out["paper_two_mass.png"] = fig
    fig, _ = plotting.plot_pole_zero(h1, h2, tm)
    out["paper_pole_zero.png"] = fig
    fig, _ = plotting.plot_bode(h1, h2, tm)
    out["paper_bode.png"] = fig
    return out
