"""Collisions of vehicles whose structures are nonlinear laws: the series contact integrated.

`crashctl.collide` solves linear structures exactly (`crashctl.collision`);
when a vehicle's structure is a nonlinear law of one mass
(`crashctl.models.nonlinear`: staged, power-law, rate-damper or tabulated),
alone or as the loading law of a `crashctl.TwoPhase`, it comes here. The
physics is the same: the two structures in series through a massless
interface, the same contact force F on both,

    F = F_a(y_a, y_a') = F_b(y_b, y_b'),    m_a u_a' = −F,    m_b u_b' = −F,

with y the crushes and u the ground-frame velocities toward the partner
(the closing velocity u_a + u_b is the rate of the mutual crush
y_a + y_b). The interface has no mass, so the split of the closing
velocity between the two crush rates is algebraic: where a structure's
force depends on its crush rate (a damper), the balance is solved for it
(in closed form for linear dampers, by bracketing for a velocity exponent);
where neither does (springs at both interfaces, e.g. both unloading), the
force rates balance instead, s_a'(y_a) y_a' = s_b'(y_b) y_b'. A two-phase
vehicle switches to elastic unloading F = k_u (y − x_p) at its own maximum
crush (its crush rate's zero), its law completed by force continuity.
Contact ends when F returns to zero after the common velocity.

The states (velocities, crushes, the energy each damper has dissipated)
are integrated by `scipy.integrate.solve_ivp` (Radau, rtol 1e-10: a
near-zero damper makes the split stiff) from event to event, each event
located on the dense output; after separation both vehicles fly free.
This module holds the numerics only; `crashctl.collision` makes the
response (`IntegratedCollisionResponse`) from them.
"""

import contextlib
import math
from functools import cached_property

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from .defaults import RESPONSE_SAMPLES
from .errors import ModelError
from .models.twophase import TwoPhase, _resolve_law

#: relative tolerance of the integration
_RTOL = 1e-10
#: the longest contact integrated [s]
_LONGEST = 10.0


def integrates(model):
    """Whether `collide` integrates a vehicle (its structure is a nonlinear law).

    Parameters
    ----------
    model : CrashModel, TwoPhase or RIGID_BARRIER

    Examples
    --------
    >>> import crashctl as cc
    >>> integrates(cc.TwoStage(k1=5e5, k2=2e6, d1=0.4, c=1e4, m=1500.0))
    True
    >>> integrates(cc.Kelvin(k=5e5, c=1e4, m=1500.0))
    False
    """
    law = model.loading if isinstance(model, TwoPhase) else model
    return not isinstance(law, type) and getattr(law, "linear", True) is False


class _Side:
    """One vehicle: its law's contact force, its unloading once switched, its mass."""

    unloads = "structure"

    def __init__(self, model, label):
        self.label = label
        self.model = model
        self.two_phase = isinstance(model, TwoPhase)
        law = model.loading if self.two_phase else model
        if self.two_phase and model.is_template:
            raise ModelError(f"vehicle {label} is {model!r}, a model family to fit; a collision "
                             "needs a loading model with its parameters")
        if isinstance(law, type) or not callable(getattr(law, "spring_force", None)):
            raise ModelError(
                f"vehicle {label} ({model!r}) is not a law of one mass with a contact force; "
                "a collision with a nonlinear law takes nonlinear laws (with or without "
                "unloading) and RIGID_BARRIER — a Kelvin car k, c, m is "
                "cc.TwoStage(k1=k, k2=k, d1=1.0, c=c, m=m)")
        if self.two_phase and model.plastic:
            raise ModelError(f"vehicle {label} unloads plastically (no rebound); an integrated "
                             "collision takes elastic unloading (k_u, x_p) only")
        self.law = law
        self.mass = float(law.m)
        # a linear damper c x' is inverted in closed form, any other by bracketing
        d1, d2, dm = (float(law.damper_force(v)) for v in (1.0, 2.0, -1.0))
        self.c = d1 if (math.isclose(d2, 2 * d1, rel_tol=1e-12, abs_tol=1e-300)
                        and math.isclose(dm, -d1, rel_tol=1e-12, abs_tol=1e-300)) else None
        self.damped_law = d1 > 0
        self.unloading = None  # (k_u, x_p) after the switch

    @property
    def damped(self):
        return self.damped_law and self.unloading is None

    def spring(self, y):
        if self.unloading is not None:
            k_u, x_p = self.unloading
            return k_u * (y - x_p)
        return float(self.law.spring_force(y))

    def slope(self, y):
        if self.unloading is not None:
            return self.unloading[0]
        h = 1e-7 * max(abs(y), 1e-3)
        return (float(self.law.spring_force(y + h)) - float(self.law.spring_force(y - h))) / (2 * h)

    def damper(self, w):
        return float(self.law.damper_force(w)) if self.damped else 0.0

    def rate_for(self, force, y):
        """The crush rate at which this damped structure carries `force` at crush y."""
        excess = force - self.spring(y)
        if self.c is not None:
            return excess / self.c
        return _invert(self.damper, excess)

    def stored(self, y):
        if self.unloading is not None:
            k_u, x_p = self.unloading
            return 0.5 * k_u * (y - x_p) ** 2
        return float(self.law.spring_energy(y))


def _invert(f, target):
    """w with f(w) = target for an increasing f through 0."""
    if target == 0:
        return 0.0
    hi = 1.0 if target > 0 else -1.0
    for _ in range(200):
        if (f(hi) - target) * np.sign(target) >= 0:
            break
        hi *= 2.0
    lo = 0.0
    return brentq(lambda w: f(w) - target, min(lo, hi), max(lo, hi), xtol=1e-14, rtol=1e-14)


class _IntegratedRun:
    """The integrated contact: its phases' dense solutions, events and switches."""

    def __init__(self, sa, sb, v_a, v_b):
        self.va, self.vb, self.v_a, self.v_b = sa, sb, float(v_a), float(v_b)
        self.sides = ["a"] + (["b"] if sb is not None else [])
        self.t_c = self.max_mutual = self.t_sep = np.nan
        self.max_crush = {s: (np.nan, np.nan) for s in self.sides}
        self.switches = {}
        self.plastic = {s: [] for s in self.sides}
        self.segments = []  # (t0, t1, dense solution, unloading laws in force)
        self._integrate()

    def vehicle(self, side):
        return self.va if side == "a" else self.vb

    def default_time(self):
        """Impact to 1.25 × the end of contact (or of the integration)."""
        end = self.t_sep if np.isfinite(self.t_sep) else self.segments[-1][1]
        return np.linspace(0.0, 1.25 * end, RESPONSE_SAMPLES)

    # -- the contact ---------------------------------------------------------------
    def split(self, z):
        """Contact force and each crush rate at states z = (u_a, u_b, y_a, y_b, D_a, D_b)."""
        u_a, u_b, y_a, y_b = z[0], z[1], z[2], z[3]
        a, b = self.va, self.vb
        closing = u_a + u_b
        if b is None:
            w_a = u_a
            return a.spring(y_a) + a.damper(w_a), w_a, 0.0
        if a.damped and b.damped:
            if a.c is not None and b.c is not None:
                w_a = (b.spring(y_b) - a.spring(y_a) + b.c * closing) / (a.c + b.c)
            else:
                w_a = brentq(lambda w: a.spring(y_a) + a.damper(w) - b.spring(y_b)
                             - b.damper(closing - w), *_bracket(closing))
        elif a.damped:
            w_a = a.rate_for(b.spring(y_b), y_a)
        elif b.damped:
            w_a = closing - b.rate_for(a.spring(y_a), y_b)
        else:
            ka, kb = a.slope(y_a), b.slope(y_b)
            w_a = closing * kb / (ka + kb) if ka + kb > 0 else 0.5 * closing
        w_b = closing - w_a
        force = a.spring(y_a) + a.damper(w_a)
        return force, w_a, w_b

    def rhs(self, _, z):
        force, w_a, w_b = self.split(z)
        out = [-force / self.va.mass, 0.0, w_a, w_b, self.va.damper(w_a) * w_a, 0.0]
        if self.vb is not None:
            out[1] = -force / self.vb.mass
            out[5] = self.vb.damper(w_b) * w_b
        return out

    def _rebalance(self, z, t):
        """After a switch with no damper left: move the interface so that the springs' forces
        agree (the energy that releases is plastic work of the side that gives it up)."""
        a, b = self.va, self.vb
        if b is None or a.damped or b.damped:
            return z
        total = z[2] + z[3]
        gap = a.spring(z[2]) - b.spring(z[3])
        if abs(gap) <= 1e-12 * (abs(a.spring(z[2])) + abs(b.spring(z[3]))):
            return z
        y_a = brentq(lambda y: a.spring(y) - b.spring(total - y), -abs(total) - 1.0,
                     abs(total) + 1.0, xtol=1e-15)
        new = np.array(z, float)
        for side, old, y in (("a", z[2], y_a), ("b", z[3], total - y_a)):
            vehicle = self.vehicle(side)
            self.plastic[side].append((t, vehicle.stored(old) - vehicle.stored(y)))
        new[2], new[3] = y_a, total - y_a
        return new

    # -- events --------------------------------------------------------------------
    def _events(self):
        events = []

        def closing(_, z):
            return z[0] + z[1]
        closing.direction = -1
        events.append(("common", closing))

        def contact(_, z):
            return self.split(z)[0]
        contact.direction = -1
        contact.terminal = True
        events.append(("separation", contact))
        for i, s in enumerate(self.sides):
            if not np.isnan(self.max_crush[s][0]):
                continue

            def rate(_, z, i=i):
                return self.split(z)[1 + i]
            rate.direction = -1
            rate.terminal = self.vehicle(s).two_phase
            events.append((s, rate))
        return events

    def _integrate(self):
        z = np.array([self.v_a, self.v_b, 0.0, 0.0, 0.0, 0.0])
        t0 = 0.0
        # each pass runs to the next terminal event: a two-phase side's switch, or separation
        for _ in range(8):
            named = self._events()
            sol = solve_ivp(self.rhs, (t0, t0 + _LONGEST), z, method="Radau", rtol=_RTOL,
                            atol=1e-12 * max(self.v_a + self.v_b, 1.0), dense_output=True,
                            events=[f for _, f in named])
            if sol.status < 0:
                raise ModelError(f"the collision could not be integrated: {sol.message}")
            t1 = float(sol.t[-1])
            laws = {s: self.vehicle(s).unloading for s in self.sides}
            self.segments.append((t0, t1, sol.sol, laws))
            switched = []
            for (name, _), times, states in zip(named, sol.t_events, sol.y_events):
                # an event at the segment's own start is the one that began it
                keep = [(float(tt), y) for tt, y in zip(times, states) if tt > t0]
                if not keep:
                    continue
                when, state = keep[0]
                if name == "common" and np.isnan(self.t_c):
                    self.t_c, self.max_mutual = when, float(state[2] + state[3])
                elif name == "separation" and when >= t1:
                    self.t_sep, self.z_sep = when, state
                elif name in self.sides and np.isnan(self.max_crush[name][0]):
                    self.max_crush[name] = (when, float(state[2 if name == "a" else 3]))
                    if self.vehicle(name).two_phase and when >= t1:
                        switched.append((name, state, when))
            if np.isfinite(self.t_sep):
                return
            if sol.status == 0:
                raise ModelError(f"the vehicles did not separate within {_LONGEST:g} s of contact")
            for name, state, when in switched:
                self._switch(name, state, when)
            z, t0 = self._rebalance(sol.y[:, -1], t1), t1
        raise ModelError("the collision did not settle into separation")

    def _switch(self, side, state, when):
        vehicle = self.vehicle(side)
        index = 2 if side == "a" else 3
        crush = float(state[index])
        force = self.split(state)[0]
        stored = vehicle.stored(crush)
        model = vehicle.model
        where = (f"the maximum crush of vehicle {side} in this collision "
                 f"(v_a = {self.v_a:g}, v_b = {self.v_b:g} m/s)")
        k_u, x_p = _resolve_law(model.k_u, model.x_p, crush, force, stored, where,
                                elastic=model.elastic)
        vehicle.unloading = (k_u, x_p)
        returned = 0.5 * k_u * (crush - x_p) ** 2
        self.switches[side] = dict(time=when, C=crush, F_m=force, k_u=k_u, x_p=x_p,
                                   plastic_work=stored - returned)
        self.plastic[side].append((when, stored - returned))

    # -- dense states ------------------------------------------------------------------
    def pieces(self, t):
        """(samples of t in it, dense solution, unloading laws) of each integrated segment."""
        for k, (t0, t1, sol, laws) in enumerate(self.segments):
            mask = (t <= t1) if k == 0 else (t > t0) & (t <= t1)
            if mask.any():
                yield mask, sol, laws

    @contextlib.contextmanager
    def laws_in_force(self, laws):
        """Each side's unloading law as it was in a segment (``None``: still loading)."""
        saved = {s: self.vehicle(s).unloading for s in self.sides}
        for s in self.sides:
            self.vehicle(s).unloading = laws[s]
        try:
            yield
        finally:
            for s in self.sides:
                self.vehicle(s).unloading = saved[s]

    def states(self, t):
        """States (6, T) and contact force (T,) at times t (free flight after separation)."""
        t = np.asarray(t, float)
        Z = np.full((6, t.size), np.nan)
        force = np.zeros(t.size)
        rates = np.zeros((2, t.size))
        for mask, sol, laws in self.pieces(t):
            Z[:, mask] = sol(t[mask])
            with self.laws_in_force(laws):
                for j in np.flatnonzero(mask):
                    force[j], rates[0, j], rates[1, j] = self.split(Z[:, j])
        free = t > self.t_sep if np.isfinite(self.t_sep) else np.zeros(t.size, bool)
        if free.any():
            z = self.z_sep
            tau = t[free] - self.t_sep
            # each crush relative to the interface continued at its velocity at separation
            sigma = z[0] - self.split(z)[1]
            Z[0, free], Z[1, free] = z[0], z[1]
            Z[2, free] = z[2] + (z[0] - sigma) * tau
            Z[3, free] = z[3] + (z[1] + sigma) * tau
            Z[4, free], Z[5, free] = z[4], z[5]
            force[free] = 0.0
            rates[0, free], rates[1, free] = z[0] - sigma, z[1] + sigma
        return Z, force, rates

    @cached_property
    def peak_force(self):
        """The largest contact force over the contact [N] and when [s] (refined)."""
        best, where = -np.inf, np.nan
        for t0, t1, sol, laws in self.segments:
            grid = np.linspace(t0, t1, 801)
            Z, f, _ = self.states(grid)
            i = int(np.nanargmax(f))
            if f[i] > best:
                lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
                res = minimize_scalar(lambda s: -self.states([s])[1][0], bounds=(lo, hi),
                                      method="bounded", options={"xatol": 1e-12})
                value, at = (-res.fun, res.x) if -res.fun >= f[i] else (f[i], grid[i])
                best, where = float(value), float(at)
        return best, where


def _bracket(closing):
    span = max(abs(closing), 1.0)
    return -1e3 * span, 1e3 * span


def integrated_run(a, b, v_a, v_b=0.0):
    """The integrated contact of vehicle `a` with `b` (None: the rigid barrier).

    `crashctl.collide` calls it for a pair with a nonlinear law, after
    checking the speeds, and makes its response from it.

    Parameters
    ----------
    a, b : NonlinearModel or TwoPhase of one (b may be None)
        The vehicles.
    v_a, v_b : float
        Their speeds toward each other at impact [m/s].

    Returns
    -------
    _IntegratedRun
        The phases' dense solutions, the events (``t_c``, ``max_mutual``,
        ``t_sep``, ``max_crush``), the switches to unloading and the
        plastic work, and `states` at any times.

    Examples
    --------
    >>> import crashctl as cc
    >>> law = cc.TwoStage(k1=5e5, k2=2e6, d1=0.4, c=1.5e4, m=1500.0)
    >>> run = integrated_run(law, None, 15.0)
    >>> bool(abs(run.max_mutual - law.crash(15.0).max_crush) < 1e-9)
    True
    """
    return _IntegratedRun(_Side(a, "a"), None if b is None else _Side(b, "b"), v_a, v_b)
