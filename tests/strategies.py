"""Hypothesis strategies for physically plausible crash models and awkward corners."""

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

import crashctl as cc


def log_uniform(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: float(10.0 ** e))


masses = log_uniform(500.0, 3000.0)
stiffnesses = log_uniform(1e3, 1e7)
dampings = log_uniform(1e2, 1e6)
speeds = st.floats(2.0, 40.0)


def _coefficients_from_roots(roots):
    r = np.asarray(roots, dtype=complex)
    t = r.sum().real
    u = (r[0] * r[1] + r[0] * r[2] + r[1] * r[2]).real
    v = np.prod(r).real
    return t, u, v


@st.composite
def hybrids_by_roots(draw):
    """Hybrids whose cubic has a chosen root configuration, including the corners:
    three distinct real roots, near-repeated and exactly repeated (double, triple) roots."""
    cls = draw(st.sampled_from([cc.Hybrid1, cc.Hybrid2]))
    m = draw(masses)
    case = draw(st.sampled_from(["complex", "real", "near-double", "double", "triple",
                                 "near-complex"]))
    scale = draw(log_uniform(5.0, 500.0))
    a = draw(st.floats(0.05, 0.9))
    b = draw(st.floats(1.2, 8.0))
    if case == "complex":
        roots = [-scale * a, -scale + 1j * scale * b, -scale - 1j * scale * b]
    elif case == "real":
        roots = [-scale * a, -scale, -scale * b]
    elif case == "near-double":
        delta = draw(log_uniform(1e-9, 1e-3))
        roots = [-scale * a, -scale, -scale * (1 + delta)]
    elif case == "double":
        roots = [-scale * a, -scale, -scale]
    elif case == "near-complex":
        delta = draw(log_uniform(1e-9, 1e-3))
        roots = [-scale * a, -scale + 1j * scale * delta, -scale - 1j * scale * delta]
    else:
        roots = [-scale, -scale, -scale]
    t, u, v = _coefficients_from_roots(roots)
    assume(u * t < v < 0)
    return cls.from_coefficients(t, u, v, m=m), case


@st.composite
def any_model(draw):
    kind = draw(st.sampled_from(["spring-mass", "kelvin", "maxwell", "hybrid1", "hybrid2",
                                 "two-mass", "hybrid-roots"]))
    if kind == "spring-mass":
        return cc.SpringMass(k=draw(stiffnesses), m=draw(masses))
    if kind in ("kelvin", "maxwell"):
        return cc.get_model(kind)(k=draw(stiffnesses), c=draw(dampings), m=draw(masses))
    if kind in ("hybrid1", "hybrid2"):
        return cc.get_model(kind)(k1=draw(stiffnesses), k2=draw(stiffnesses), c=draw(dampings),
                                  m=draw(masses))
    if kind == "two-mass":
        return cc.TwoMass(m1=draw(masses) / 2, m2=draw(masses), k1=draw(stiffnesses),
                          k2=draw(stiffnesses), c1=draw(dampings), c2=draw(dampings))
    return draw(hybrids_by_roots())[0]
