"""Starting points of a fit: a coarse grid about the test's own scales.

Every free parameter is searched about the scale of its role — a stiffness
about the Kelvin stiffness whose maximum crush and its time match the
test's, a damping coefficient about the critical damping of that stiffness,
a mass split over a few fractions — so the grid knows no model, only the
roles its parameters declare. The candidates are ranked by their cost on a
thinned record and the best few, distinct in log space, are iterated.
"""

import math

import numpy as np

from ..errors import FitError


def _kelvin_guess(v0, c_max, t_m, m):
    """Kelvin k, c whose closed-form maximum crush and its time match the test's.

    For an underdamped Kelvin model C/(v0 t_m) = exp(-ζφ/√(1-ζ²)) sin φ / φ
    with φ = atan2(√(1-ζ²), ζ), decreasing from 2/π (ζ = 0) to 1/e (ζ → 1);
    the test's ratio is clipped into that range and solved for ζ.
    """
    from scipy.optimize import brentq

    def ratio(z):
        # scalar math: brentq calls this some thirty times
        s = math.sqrt(1 - z * z)
        phi = math.atan2(s, z)
        return math.exp(-z * phi / s) * math.sin(phi) / phi

    target = min(max(c_max / (v0 * t_m), ratio(0.98) + 1e-9), 2 / math.pi - 1e-6)
    zeta = brentq(lambda z: ratio(z) - target, 1e-6, 0.98)
    s = math.sqrt(1 - zeta ** 2)
    wn = math.atan2(s, zeta) / (s * t_m)
    return m * wn ** 2, 2 * zeta * wn * m


def _scales(problem, test_metrics):
    """The Kelvin stiffness and damping of the test, and the critical damping of that stiffness."""
    v0, m = problem.v0, problem.mass
    c_max, t_m = test_metrics.max_crush, test_metrics.time_of_max_crush
    if not (np.isfinite(c_max) and np.isfinite(t_m)):
        t_m = problem.t[-1] / 2
        c_max = 0.55 * v0 * t_m
    k0, c0 = _kelvin_guess(v0, c_max, t_m, m)
    k0 = max(k0, 1e-3)
    return k0, c0, 2 * np.sqrt(k0 * m)


def _axis(role, k0, ccrit, per_axis):
    """Log-space grid points of one free parameter of `role`."""
    if role == "split":
        return np.log(np.array([0.15, 0.3, 0.5]) / np.array([0.85, 0.7, 0.5]))
    if role == "stiffness":
        return np.log(k0 * np.logspace(-2 if per_axis > 9 else -1.5, 2 if per_axis > 9 else 1.5,
                                       per_axis))
    if role == "damping":
        return np.log(ccrit * np.logspace(-2.5, 1.0, per_axis + (per_axis < 9)))
    raise FitError(f"a fit has no scale to search a free parameter of role {role!r}; "
                   "declare it fixed or as a stiffness or damping")


def _kelvin_point(role, k0, c0):
    """The log-space value of a free parameter of `role` at the Kelvin guess."""
    if role == "split":
        return np.log(0.3 / 0.7)
    return np.log(k0 if role == "stiffness" else max(c0, 1e-3))


def _candidates(problem, test_metrics):
    """A coarse grid of starting points (log space) spanning plausible scales.

    Stiffness is scaled by the Kelvin stiffness of the test, damping by the
    critical damping of that stiffness; every element spans orders of
    magnitude around them (the grid also reaches the two-element limits of
    the three- and four-element models). The Kelvin guess itself comes first.
    """
    k0, c0, ccrit = _scales(problem, test_metrics)
    # points per axis: dense for one parameter (an oscillator's cost has many
    # local minima in its stiffness), coarser as the dimension grows
    per_axis = {1: 41, 2: 9, 3: 5}.get(len(problem.names), 4)
    roles = [problem.roles[name] for name in problem.names]
    axes = [_axis(role, k0, ccrit, per_axis) for role in roles]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))
    kelvin = [_kelvin_point(role, k0, c0) for role in roles]
    return np.vstack([kelvin, grid])


def _pick_starts(problem, candidates, count=3):
    """The `count` best candidates by cost on a thinned time grid, distinct in log space."""
    # a coarser thinning than the first iterations': only the ranking counts
    stride = max(1, problem.t.size // 150)
    cost = problem.cost(candidates, stride=stride)
    order = np.argsort(cost)
    chosen = []
    for i in order:
        if not np.isfinite(cost[i]):
            break
        if all(np.abs(candidates[i] - candidates[j]).max() > 0.5 for j in chosen):
            chosen.append(i)
        if len(chosen) == count:
            break
    return candidates[chosen] if chosen else candidates[order[:count]]
