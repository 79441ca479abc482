"""Collisions between two vehicles: front structures in series through a massless interface.

Two vehicles, each any crashctl model (the mass is the model's), meet head
on: vehicle a drives toward b at ``v_a``, b toward a at ``v_b`` (both
speeds >= 0 along the line of impact, in the ground frame; b is at rest by
default). Their front structures are in series through a massless
interface: the contact force F is the same on both, each structure deflects
by its own law, and contact ends when F returns to zero after the time of
common velocity; then both fly apart freely.

The physics, written once for every model. A model's states are, with a
rigid barrier, deflections (positions relative to the barrier) and mass
velocities; its structure's force on the barrier is the rate of loss of its
momentum, ``F = −Σ m_i v_i'``. In a collision the barrier is the interface,
moving at σ' (in a's direction); every linear structure depends only on
relative velocities, so with ground-frame velocities a vehicle's states
obey

    z_a' = A_a z_a − σ' A_a e_a,     z_b' = A_b z_b + σ' A_b e_b,

with ``e`` the model's initial state per unit speed (a unit velocity of
every mass). The interface has no mass, so the two structures' forces
balance. Where a structure has a direct feedthrough of its deflection rate
(a damper at the interface: Kelvin, the two-mass front) that balance is
algebraic in σ'; where neither has one (springs at both interfaces) it is
kept by its derivative, and the interface moves so that the force rates
balance. Either way σ' is a linear function of the states, and the pair is
one linear system whose states are both models' states (`CollisionSystem`,
with `CollisionSystem.ss` a python-control interconnection of the two
vehicles through the interface).

Its solution is exact: the relative motion (the centre of mass moves
uniformly, and with springs at both interfaces the forces stay equal) is a
small linear system solved by its eigen-expansion, and each event — the
common velocity (maximum mutual crush), each vehicle's maximum deflection,
the end of contact — is a zero found on that expansion by the compiled
safeguarded Newton of `crashctl.sweep`. A two-phase vehicle
(`crashctl.TwoPhase`) unloads from its own maximum deflection along
F = k_u (x − x_p); a parameter it leaves to force continuity follows from
the contact force at that instant. So each phase is linear, and the
response is exact piecewise.

Signs and names: every velocity is toward the partner, so a's velocity
falls from ``v_a`` and b's from ``v_b`` (b's goes negative when a pushes it
away); a vehicle's crush is the displacement of its mass toward the
interface (its structure's deflection while in contact; after separation,
relative to the interface continued at its velocity at separation, as a
two-phase model's crush continues after it leaves a barrier). The mutual
crush is the sum of the two, the closing velocity its rate.
"""

from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from . import modal
from ._validation import time_array
from .collision_integrated import integrated_run, integrates
from .defaults import MAX_SAMPLES, RESPONSE_SAMPLES, SAMPLES_PER_PERIOD
from .errors import ModelError
from .kinematics import Kinematics
from .metrics import CrashMetrics
from .models.base import CrashModel
from .models.events import restitution as _elastic_restitution
from .models.twophase import TwoPhase, _resolve_law, unloading_of
from .units import G0

__all__ = ["RIGID_BARRIER", "collide", "CollisionSystem", "CollisionResponse",
           "IntegratedCollisionResponse", "VehicleResponse", "collision_metrics",
           "CollisionMetrics", "VehicleMetrics"]


class _RigidBarrier:
    """The immovable, rigid partner: ``collide(car, RIGID_BARRIER, v)`` is ``car.crash(v)``."""

    _instance = None

    def __new__(cls):
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self):
        return "RIGID_BARRIER"

    def __reduce__(self):
        return "RIGID_BARRIER"


#: the rigid, immovable partner (a sentinel): a collision with it is a barrier crash
RIGID_BARRIER = _RigidBarrier()

# two events closer than this (relative to their time) are one
_SIMULTANEOUS = 1e-10


# ---------------------------------------------------------------------------
# one side of the collision

@dataclass
class _Stage:
    """What one vehicle's structure does in a phase of the contact.

    ``A`` is the vehicle's state matrix in the phase (barrier-frame meaning,
    as `CrashModel._arrays`), ``o`` the offset about which it is linear (the
    state is z = y + o, the structure's force linear in y), ``active`` the
    states that move (the others are frozen at ``o``); the elements give the
    energies: springs (k, row, ref) store ½ k (row·z − ref)², dampers (c, row)
    dissipate c (rate)², the rate being row·z relative to the interface.
    """

    kind: str  # "loading", "unloading" or "rigid"
    A: np.ndarray
    o: np.ndarray
    active: np.ndarray
    springs: list
    dampers: list


class _Vehicle:
    """A model as one side of a collision: its arrays, masses, stages and free flight."""

    def __init__(self, model, label):
        self.label = label
        self.model = model
        self.two_phase = isinstance(model, TwoPhase)
        law = model.loading if self.two_phase else model
        self.law = law
        A, B, z1, C, _ = (np.asarray(a, float) for a in law._system)
        self.A, self.z1, self.n = A, z1, A.shape[0]
        rows = law._crash_output_rows
        self.cr, self.cv = C[rows[0]], C[rows[1]]
        self.b_meas = B[:, -1]
        self.M = np.zeros(self.n)
        for name, index in law.mass_velocities.items():
            self.M[index] = getattr(law, name)
        self.mass = float(self.M.sum())
        self.vel = int(np.argmax(np.abs(self.cv)))
        self.unloads = law.unloads
        if self.unloads not in ("structure", "front"):
            raise ModelError(f"{type(law).__name__} unloads {law.unloads!r}; a collision "
                             "needs a single-mass structure or a two-mass front")
        p = {k: np.float64(v) for k, v in law.parameters.items()}
        springs, dampers = law._elements(p)
        self.springs = [(float(k), np.asarray(s, float), 0.0) for _, k, s in springs]
        self.dampers = [(float(c), np.asarray(d, float)) for _, c, d in dampers]

    @property
    def plastic(self):
        return self.two_phase and self.model.plastic

    def loading(self):
        return _Stage("loading", self.A, np.zeros(self.n), np.arange(self.n), self.springs,
                      self.dampers)

    def stored(self, stage, z):
        """Energy [J] in the springs of `stage` at states z (n,) or (n, T)."""
        return sum((0.5 * k * (row @ z - ref) ** 2 for k, row, ref in stage.springs),
                   np.zeros(np.shape(z)[1:]))

    def unloading(self, z, force, v_a, v_b):
        """The unloading stage from states z at the switch, where the contact force is `force`.

        Returns the stage and the switch record (C, F_m, k_u, x_p, plastic work).
        """
        model, law = self.model, self.law
        stored = float(self.stored(self.loading(), z))
        where = (f"the maximum crush of vehicle {self.label} in this collision "
                 f"(v_a = {v_a:g}, v_b = {v_b:g} m/s)")
        crush = float(self.cr @ z)
        if self.plastic:
            o = z.copy()
            o[self.vel] = 0.0
            stage = _Stage("rigid", np.zeros((self.n, self.n)), o, np.array([self.vel]), [], [])
            return stage, dict(C=crush, F_m=force, k_u=np.inf, x_p=crush, plastic_work=stored)
        if self.unloads == "structure":
            k_u, x_p = _resolve_law(model.k_u, model.x_p, crush, force, stored, where,
                                    elastic=model.elastic)
            ci = int(np.argmax(np.abs(self.cr)))
            A = np.zeros((self.n, self.n))
            A[ci, self.vel] = 1.0 / self.cr[ci]
            A[self.vel] = -k_u * self.cr / self.mass
            o = z.copy()
            o[self.vel] = 0.0
            o[ci] = (x_p - (self.cr @ z - self.cr[ci] * z[ci])) / self.cr[ci]
            stage = _Stage("unloading", A, o, np.array(sorted({ci, self.vel})),
                           [(k_u, self.cr, x_p)], [])
            returned = 0.5 * k_u * (crush - x_p) ** 2
        else:
            front = unloading_of(law)
            x1 = float(z[0])
            k_u, x_p = _resolve_law(model.k_u, model.x_p, x1, force, 0.5 * law.k1 * x1 ** 2,
                                    f"the front crush x1 at {where}", elastic=model.elastic)
            coupling_row = np.array([-1.0, 0.0, 1.0, 0.0])
            stage = _Stage("unloading", front.unloading_matrix(k_u),
                           np.array([x_p, 0.0, x_p, 0.0]), np.arange(4),
                           [(k_u, np.array([1.0, 0.0, 0.0, 0.0]), x_p),
                            (law.k2, coupling_row, 0.0)],
                           [(law.c2, np.array([0.0, -1.0, 0.0, 1.0]))])
            returned = 0.5 * k_u * (x1 - x_p) ** 2 + 0.5 * law.k2 * float(coupling_row @ z) ** 2
        return stage, dict(C=crush, F_m=force, k_u=k_u, x_p=x_p, plastic_work=stored - returned)

    @cached_property
    def free_matrix(self):
        """The state matrix after contact: nothing acts on the barrier side any more."""
        if self.unloads == "front":
            return unloading_of(self.law).free_matrix
        # the mass flies free; its crush moves with it, the structure's other states rest
        ci = int(np.argmax(np.abs(self.cr)))
        A = np.zeros((self.n, self.n))
        A[ci, self.vel] = 1.0 / self.cr[ci]
        return A

    def free_states(self, z_s, tau, sigma, sign):
        """States at times tau after separation (interface continued at σ' = sigma)."""
        A = self.free_matrix
        w = A @ self.z1
        if self.unloads == "front":
            Z = modal.modal_response(A, z_s, np.eye(self.n), tau)
        else:
            Z = z_s[:, None] + np.outer(A @ z_s, tau)
        return Z + sign * sigma * np.outer(w, tau)


def _vehicle(model, label):
    if model is RIGID_BARRIER:
        return None
    law = model.loading if isinstance(model, TwoPhase) else model
    if not getattr(law, "linear", True):
        raise ModelError(f"vehicle {label}: {type(law).__name__} is a nonlinear law; the "
                         "linear pair (CollisionSystem) and collision_metrics take linear "
                         "structures only (collide integrates a nonlinear one)")
    if isinstance(model, TwoPhase):
        if model.is_template:
            raise ModelError(f"vehicle {label} is {model!r}, a model family to fit; a collision "
                             "needs a loading model with its parameters")
        return _Vehicle(model, label)
    if isinstance(model, type) and issubclass(model, CrashModel):
        raise ModelError(f"vehicle {label} is the model class {model.__name__}; give a model "
                         f"with its parameters, e.g. {model.__name__}(...)")
    if isinstance(model, CrashModel):
        return _Vehicle(model, label)
    raise ModelError(f"vehicle {label} must be a crashctl model, a TwoPhase model or "
                     f"RIGID_BARRIER, got {model!r} of type {type(model).__name__}")


def _speed(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{name} must be a speed in m/s, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0:
        raise ModelError(f"{name} must be a finite speed >= 0 m/s toward the other vehicle, "
                         f"got {value!r}")
    return value


def _speeds(va, vb, v_a, v_b):
    v_a, v_b = _speed("v_a", v_a), _speed("v_b", v_b)
    for vehicle, speed, name in ((va, v_a, "v_a"), (vb, v_b, "v_b")):
        if vehicle is None and speed != 0:
            raise ModelError(f"RIGID_BARRIER is immovable: {name} must be 0, got {speed:g} m/s")
    if va is None and vb is None:
        raise ModelError("a collision needs at least one vehicle; both are RIGID_BARRIER")
    if not v_a + v_b > 0:
        raise ModelError("the closing speed v_a + v_b is zero: the vehicles never meet")
    return v_a, v_b


# ---------------------------------------------------------------------------
# the interconnection of two stages

class _Contact:
    """Both structures in series through the massless interface, in one phase.

    The full state Y = (z_a − o_a, z_b − o_b) obeys Y' = A Y with
    A = blockdiag(A_a, A_b) + w s: w is how the interface velocity σ' moves
    the states, s the row that gives σ' from the force balance (or, where a
    structure is held rigid, from its mass's velocity). Rows over Y give
    every output: `crush`, `velocity`, `rate`, ``force``, ``s``.
    """

    def __init__(self, va, sa, vb, sb):
        self.va, self.sa, self.vb, self.sb = va, sa, vb, sb
        na = va.n if va is not None else 0
        nb = vb.n if vb is not None else 0
        self.na, self.N = na, na + nb
        N = self.N
        A = np.zeros((N, N))
        w = np.zeros(N)
        Fa = np.zeros(N)
        Fb = np.zeros(N)
        g_a = g_b = h_a = h_b = 0.0
        if va is not None:
            A[:na, :na] = sa.A
            w[:na] = -(sa.A @ va.z1)
            f = -(va.M @ sa.A)
            Fa[:na] = f
            g_a, h_a = float(f @ va.z1), float(f @ sa.A @ va.z1)
        if vb is not None:
            A[na:, na:] = sb.A
            w[na:] = sb.A @ vb.z1
            f = -(vb.M @ sb.A)
            Fb[na:] = f
            g_b, h_b = float(f @ vb.z1), float(f @ sb.A @ vb.z1)
        self.h = (h_a, h_b)
        rigid_a = va is None or sa.kind == "rigid"
        rigid_b = vb is None or sb.kind == "rigid"
        s = np.zeros(N)
        if rigid_a and rigid_b:
            # a rigid barrier and a held structure (or two): the interface moves with both
            self.mode = "rigid"
            if va is not None:
                s[va.vel] = 1.0
            elif vb is not None:
                s[na + vb.vel] = -1.0
        elif rigid_b:
            self.mode = "rigid"
            if vb is not None:
                s[na + vb.vel] = -1.0
        elif rigid_a:
            self.mode = "rigid"
            if va is not None:
                s[va.vel] = 1.0
        elif g_a + g_b > 0:
            # a damper at an interface: the balance F_a = F_b fixes σ' algebraically
            self.mode = "damped"
            s = (Fa - Fb) / (g_a + g_b)
        else:
            # springs at both interfaces: the force rates balance
            self.mode = "elastic"
            if not h_a + h_b > 0:
                raise ModelError("neither structure resists a deflection at its interface")
            s = (Fa @ A - Fb @ A) / (h_a + h_b)
        self.s = s
        self.A = A + np.outer(w, s)
        self.w = w
        self.force = (Fa - g_a * s) if not rigid_a else (Fb + g_b * s)
        self.mismatch = (Fa - Fb) if self.mode == "elastic" else None
        # a held structure's mass is pushed by the other side's force
        for vehicle, stage, off in ((va, sa, 0), (vb, sb, na)):
            if vehicle is not None and stage.kind == "rigid" and not (rigid_a and rigid_b):
                self.A[off + vehicle.vel] = -self.force / vehicle.mass
        act = []
        if va is not None:
            act += list(sa.active)
        if vb is not None:
            act += [na + i for i in sb.active]
        self.active = np.array(act, int)
        O = np.zeros(N)
        if va is not None:
            O[:na] = sa.o
        if vb is not None:
            O[na:] = sb.o
        self.O = O

    # -- rows over Y -----------------------------------------------------------
    def slot(self, side, row):
        out = np.zeros(self.N)
        if side == "a":
            out[:self.na] = row
        else:
            out[self.na:] = row
        return out

    def rate(self, side, row):
        """Row of the rate of row·z relative to the interface (a damper's stroke rate)."""
        vehicle = self.va if side == "a" else self.vb
        sign = -1.0 if side == "a" else 1.0
        return self.slot(side, row) + sign * float(row @ vehicle.z1) * self.s

    def crush(self, side):
        return self.slot(side, (self.va if side == "a" else self.vb).cr)

    def velocity(self, side):
        return self.slot(side, (self.va if side == "a" else self.vb).cv)

    def sides(self):
        return [s for s, v in (("a", self.va), ("b", self.vb)) if v is not None]

    def energies(self, side, Y):
        """Stored energy of a side's stage at Y (N, T) and its dampers' rate rows."""
        vehicle, stage = (self.va, self.sa) if side == "a" else (self.vb, self.sb)
        Z = Y + self.O[:, None]
        z = Z[:self.na] if side == "a" else Z[self.na:]
        return vehicle.stored(stage, z), [(c, self.rate(side, d)) for c, d in stage.dampers]

    def flow(self, Y0):
        """The exact solution of this phase from Y0 (the interface already balanced)."""
        act = self.active
        A = self.A if act.size == self.N else self.A[act][:, act]
        X0 = Y0[act]
        vehicles = [(v, off) for v, off in ((self.va, 0), (self.vb, self.na)) if v is not None]
        if len(vehicles) < 2:
            return _Flow(A, np.eye(act.size), X0, np.zeros(act.size), act)
        z1 = np.concatenate([self.va.z1, -self.vb.z1])
        M = np.concatenate([self.va.M, -self.vb.M])
        e, p = z1[act], M[act]
        c = float(p @ X0 / (p @ e))
        rows, pivots = [p], [int(np.flatnonzero(act == self.va.vel)[0])]
        if self.mode == "elastic":
            ell = self.mismatch[act]
            b_states = [i for i, j in enumerate(act) if j >= self.na and
                        self.vb.M[j - self.na] == 0]
            rows.append(ell)
            pivots.append(b_states[int(np.argmax(np.abs(ell[b_states])))])
        K = np.array(rows)
        free = np.array([i for i in range(act.size) if i not in pivots], int)
        T = np.zeros((act.size, free.size))
        T[free, np.arange(free.size)] = 1.0
        if len(pivots) == 1:
            T[pivots[0]] = -K[0, free] / K[0, pivots[0]]
        else:
            T[pivots] = -np.linalg.solve(K[:, pivots], K[:, free])
        return _Flow(A, T, X0 - c * e, c * e, act, free)


def _gap(lam):
    """How nearly the poles repeat: min |p_i − p_j| / max(|p_i|, |p_j|, 1e-3 max |p|)."""
    if lam.size < 2:
        return np.inf
    mod = np.abs(lam)
    d = np.abs(lam[:, None] - lam[None, :])
    scale = np.maximum(np.maximum(mod[:, None], mod[None, :]), max(1e-3 * mod.max(), 1e-300))
    np.fill_diagonal(d, np.inf)
    return float((d / scale).min())


class _Flow:
    """Exact solution X(τ) = X_c + T exp(A_r τ) r0 of one phase on its active states.

    X_c is the uniform motion of the centre of mass (static in these
    coordinates); r0 the relative state, of which A_r = (A T)[free] is the
    dynamics. Output rows over the full state Y are evaluated by their
    eigen-expansion, or, where its poles nearly repeat, by the confluent-safe
    modal kernel.
    """

    def __init__(self, A, T, Xrel, Xc, act, free=None):
        self.A, self.T, self.Xc, self.act = A, T, Xc, act
        free = np.arange(act.size) if free is None else free
        self.r0 = Xrel[free]
        self.Ar = (A @ T)[free]
        m = self.Ar.shape[0]
        if m == 0:
            self.lam = np.zeros(0, complex)
            self.TV, self.coef, self.exact = np.zeros((act.size, 0)), np.zeros(0), True
            self.scales = None
            return
        lam, V = np.linalg.eig(self.Ar)
        mod = np.abs(lam)
        lam = np.where(mod <= 1e-13 * mod.max(), 0.0, lam)
        try:
            coef = np.linalg.solve(V, self.r0.astype(complex))
        except np.linalg.LinAlgError:
            coef = None
        ok = coef is not None and bool(np.isfinite(coef).all())
        if ok:
            # the eigen-expansion serves unless it cancels (nearly parallel eigenvectors)
            # or poles (nearly) coincide: then the confluent-safe kernel does
            norm = float(np.sqrt(self.r0 @ self.r0))
            cancel = float(np.abs(coef).sum()) / norm if norm > 0 else 1.0
            ok = cancel <= 1 / modal.CLUSTER_TOL and (norm == 0 or _gap(lam) >= 1e-9)
        self.lam, self.exact = lam, ok
        self.TV, self.coef = (T @ V, coef) if ok else (None, None)
        if not ok:
            self.poles = modal.eigenvalues(self.Ar)
        p = (lam if ok else self.poles).tolist()
        live = [abs(x) for x in p if x != 0]
        if live:
            # the compiled scan's steps, as a sweep takes them for one design
            h_osc = np.pi / (3 * max(max(abs(x.imag) for x in p), 1e-300))
            typical = np.exp(sum(np.log(live)) / len(live))
            from . import _kernels

            h = min((2 * np.pi / typical) / (_kernels.GRID - 1), h_osc)
            self.scales = (h, 60.0 / min(live), h_osc)
        else:
            self.scales = None

    def _rows(self, rows):
        rows = np.atleast_2d(rows)
        return rows[:, self.act]

    def residues(self, row):
        """Complex residues of row·Y over all eigenvalues (exact flows)."""
        return (row[self.act] @ self.TV) * self.coef

    def values(self, rows, tau):
        """Rows (k, N) of Y at times tau (T,): (k, T)."""
        R = self._rows(rows)
        tau = np.atleast_1d(np.asarray(tau, float))
        const = (R @ self.Xc)[:, None]
        if self.lam.size == 0:
            return np.broadcast_to(const, (R.shape[0], tau.size)).copy()
        if self.exact:
            res = (R @ self.TV) * self.coef
            return const + (res @ np.exp(np.outer(self.lam, tau))).real
        return const + modal.modal_response(self.Ar, self.r0, R @ self.T, tau, poles=self.poles)

    def states(self, tau):
        """The full Y (n_act rows scattered into N by the caller) at times tau: (n_act, T)."""
        tau = np.atleast_1d(np.asarray(tau, float))
        if self.lam.size == 0:
            return np.repeat(self.Xc[:, None], tau.size, axis=1)
        if self.exact:
            return self.Xc[:, None] + (self.TV @ (self.coef[:, None] *
                                                  np.exp(np.outer(self.lam, tau)))).real
        return self.Xc[:, None] + modal.modal_response(self.Ar, self.r0, self.T, tau,
                                                       poles=self.poles)

    def falling_zero(self, row, start=0.0):
        """First time τ >= start at which row·Y falls through zero (NaN if it never does).

        A function already at zero and falling at `start` (an event that
        coincides with the phase's start) gives `start`.
        """
        if self.scales is None:
            return np.nan
        h, limit, h_osc = self.scales
        if not self.exact:
            f0, d0 = self.values(np.vstack([row, self.derivative(row)[0]]), [start])[:, 0]
            tol = 1e-12 * self._size(row, start)
            if f0 < -tol or (abs(f0) <= tol and d0 < 0):
                return start
            return self._falling_zero_sampled(row, start, h, limit)
        R = self.residues(row)
        terms = R * np.exp(self.lam * start)
        const = float(row[self.act] @ self.Xc)
        f0 = float(terms.sum().real) + const
        d0 = float((terms * self.lam).sum().real)
        tol = 1e-12 * (float(np.abs(terms).sum()) + abs(const))
        if f0 < -tol or (abs(f0) <= tol and d0 < 0):
            return start
        from . import _kernels

        keep = self.lam.imag >= 0
        p = np.ascontiguousarray(self.lam[keep])
        c = np.ascontiguousarray(R[keep] * np.where(p.imag > 0, 2.0, 1.0))
        K = p.size
        c1 = c * p
        work = np.empty((3, K), complex)
        lo, hi = _kernels._crossing(c, c1, c1 * p, p, K, float(start), h, False, start + limit,
                                    h_osc, work[0], work[1], work[2])
        if not np.isfinite(lo):
            return np.nan
        return float(_kernels._newton(c, c1, p, K, lo, hi))

    def _size(self, row, tau):
        if self.exact and self.lam.size:
            return float(np.abs(self.residues(row) * np.exp(self.lam * tau)).sum()) + \
                abs(float(row[self.act] @ self.Xc))
        return float(np.abs(self.values(row, [tau])).max()) + 1e-300

    def derivative(self, rows):
        """Rows (k, N) of Y' from rows of Y: the dynamics on the active states."""
        rows = np.atleast_2d(rows)
        out = np.zeros(rows.shape)
        out[:, self.act] = rows[:, self.act] @ self.A
        return out

    def _falling_zero_sampled(self, row, start, h, limit):
        from .models.events import zero_of

        drow = self.derivative(row)
        span = 64 * h
        t0 = start
        while t0 < start + limit:
            tau = np.linspace(t0, t0 + span, 129)
            y = self.values(row, tau)[0]
            hit = np.flatnonzero((y[:-1] > 0) & (y[1:] <= 0))
            if hit.size:
                lo, hi = tau[hit[0]], tau[hit[0] + 1]
                return zero_of(lambda x: self.values(row, [x])[0, 0],
                               lambda x: self.values(drow, [x])[0, 0], lo, hi,
                               noise=4 * np.finfo(float).eps * self._size(row, lo))
            t0 += span
            span *= 2
        return np.nan

    def maximum(self, row, lo, hi):
        """Largest value of row·Y on [lo, hi] and where (exact at an interior maximum)."""
        p = self.lam if self.exact else self.poles
        turns = (hi - lo) * (np.abs(p.imag).max() if p.size else 0.0) / (2 * np.pi)
        # a few samples a period find the largest lobe; Newton refines it
        n = int(min(max(257, SAMPLES_PER_PERIOD * 4 * turns + 1), 20001))
        tau = np.linspace(lo, hi, n)
        y = self.values(row, tau)[0]
        k = int(np.argmax(y))
        best, where = float(y[k]), float(tau[k])
        if 0 < k < n - 1 and self.exact and self.lam.size:
            from . import _kernels
            drow = self.derivative(row)
            keep = self.lam.imag >= 0
            pk = np.ascontiguousarray(self.lam[keep])
            c = np.ascontiguousarray(self.residues(drow[0])[keep] * np.where(pk.imag > 0, 2.0, 1.0))
            t = float(_kernels._newton(c, c * pk, pk, pk.size, tau[k - 1], tau[k + 1]))
            if np.isfinite(t):
                v = float(self.values(row, [t])[0, 0])
                if v >= best:
                    best, where = v, t
        return best, where

    def damper_integral(self, row, c, tau):
        """∫_0^τ c (row·Y)² ds at times tau, exactly (the energy a damper dissipates)."""
        tau = np.atleast_1d(np.asarray(tau, float))
        if self.lam.size == 0:
            return c * float(row[self.act] @ self.Xc) ** 2 * tau
        if self.exact:
            R = self.residues(row)
            S = self.lam[:, None] + self.lam[None, :]
            x = S[..., None] * tau
            small = np.abs(x) < 1e-8
            with np.errstate(over="ignore", invalid="ignore"):
                E = np.where(small, tau * (1 + 0.5 * x),
                             np.expm1(x) / np.where(small, 1.0, S[..., None]))
            return c * np.einsum("j,k,jkt->t", R, R, E).real
        Rr = row[self.act] @ self.T
        Q = c * np.outer(Rr, Rr)
        states = modal.modal_response(self.Ar, self.r0, np.eye(self.r0.size), tau, poles=self.poles)
        return modal.quadratic_integral(self.Ar, self.r0, Q, tau, states)


# ---------------------------------------------------------------------------
# the event pass: phases from impact to separation

@dataclass
class _Phase:
    t0: float
    t1: float
    contact: _Contact
    flow: _Flow
    Y0: np.ndarray


class _Run:
    """The phases of one collision, their events and the exact state at every switch."""

    def __init__(self, va, vb, v_a, v_b):
        self.va, self.vb, self.v_a, self.v_b = va, vb, v_a, v_b
        sides = [s for s, v in (("a", va), ("b", vb)) if v is not None]
        self.sides = sides
        stages = {s: self.vehicle(s).loading() for s in sides}
        Z = np.concatenate([v_a * va.z1 if va is not None else np.zeros(0),
                            v_b * vb.z1 if vb is not None else np.zeros(0)])
        self.phases = []
        self.switches = {}
        self.max_crush = {s: (np.nan, np.nan) for s in sides}
        self.plastic = {s: [] for s in sides}  # (time, energy) of each switch's plastic work
        self.t_c = self.max_mutual = np.nan
        self.t_sep = np.nan
        t = 0.0
        pending = {s: True for s in sides}
        for _ in range(4 * len(sides) + 4):
            contact = _Contact(va, stages.get("a"), vb, stages.get("b"))
            Y = Z - contact.O
            if contact.mode == "elastic":
                Y = self._balance(contact, Y, t)
            flow = contact.flow(Y)
            u = {s: flow.falling_zero(contact.crush(s) @ contact.A) for s in sides
                 if pending[s]}
            vc = sum((contact.velocity(s) for s in sides), np.zeros(contact.N))
            tau_c = flow.falling_zero(vc) if np.isnan(self.t_c) else np.nan
            start = tau_c if np.isnan(self.t_c) else 0.0
            tau_f = flow.falling_zero(contact.force, start) if np.isfinite(start) else np.nan
            if contact.mode == "rigid" and all(stages[s].kind == "rigid" for s in sides):
                tau_f = 0.0  # held on both sides (or by a barrier) at common velocity: done
            changing = [tau_f] + [u[s] for s in u if self.vehicle(s).two_phase]
            tau = float(np.nanmin(changing)) if np.isfinite(changing).any() else np.inf
            near = tau * (1 + _SIMULTANEOUS) + 1e-300
            for s, tu in u.items():
                if tu <= near:
                    crush = flow.values(contact.crush(s), [tu])[0, 0] + contact.crush(s) @ contact.O
                    self.max_crush[s] = (float(t + tu), float(crush))
                    pending[s] = False
            if np.isnan(self.t_c) and tau_c <= near:
                self.t_c = float(t + tau_c)
                delta = sum((contact.crush(s) for s in sides), np.zeros(contact.N))
                self.max_mutual = float(flow.values(delta, [tau_c])[0, 0] + delta @ contact.O)
            self.phases.append(_Phase(t, t + tau, contact, flow, Y))
            if not np.isfinite(tau):
                break  # contact never ends (e.g. a structure settling at a permanent set)
            Y1 = np.zeros(contact.N)
            Y1[contact.active] = flow.states([tau])[:, 0]
            Z = Y1 + contact.O
            t = float(t + tau)
            if tau_f <= near:
                self.t_sep = t
                self.Z_sep = Z
                self.sigma_sep = float(contact.s @ Y1)
                break
            force = float(contact.force @ Y1)
            for s in sides:
                if self.vehicle(s).two_phase and s in u and u[s] <= near and \
                        stages[s].kind == "loading":
                    z = Z[:contact.na] if s == "a" else Z[contact.na:]
                    stage, record = self.vehicle(s).unloading(z, force, v_a, v_b)
                    stages[s] = stage
                    record["time"] = t
                    self.switches[s] = record
                    self.plastic[s].append((t, record["plastic_work"]))
        else:
            raise ModelError("the collision did not settle into separation or a lasting contact")

    def vehicle(self, side):
        return self.va if side == "a" else self.vb

    def _balance(self, contact, Y, t):
        """Move the massless interface so that two springs' forces balance (after a switch)."""
        mismatch = float(contact.mismatch @ Y)
        h = contact.h[0] + contact.h[1]
        scale = abs(float(contact.force @ Y)) + abs(mismatch)
        if abs(mismatch) <= 1e-13 * scale:
            return Y
        before = {s: contact.energies(s, Y[:, None])[0][0] for s in self.sides}
        Y = Y + (mismatch / h) * contact.w
        # the springs' energy the jump releases is lost there: each structure's
        # share is what its own springs give up
        for s in self.sides:
            self.plastic[s].append((t, before[s] - contact.energies(s, Y[:, None])[0][0]))
        return Y

    # -- time grid -----------------------------------------------------------
    def default_time(self):
        events = [self.t_sep, self.t_c] + [self.max_crush[s][0] for s in self.sides]
        finite = [e for e in events if np.isfinite(e)]
        if np.isfinite(self.t_sep):
            span = 1.25 * self.t_sep
        else:
            scales = self.phases[-1].flow.scales
            span = max([1.25 * e for e in finite] + [scales[1] / 2 if scales else 1.0])
        fastest = max((np.abs(ph.flow.lam.imag).max() if ph.flow.lam.size else 0.0)
                      for ph in self.phases)
        per_period = SAMPLES_PER_PERIOD * span * fastest / (2 * np.pi)
        return np.linspace(0.0, span, int(min(max(RESPONSE_SAMPLES, per_period + 1), MAX_SAMPLES)))


# ---------------------------------------------------------------------------
# responses

class VehicleResponse(ct.TimeResponseData):
    """One vehicle's part of a collision: its kinematics, crush, metrics and energy share.

    Outputs ``crush`` [m] (its mass's displacement toward the interface: its
    structure's deflection while in contact), ``velocity`` [m/s] (ground
    frame, toward the partner), ``acceleration`` [m/s²] of the model's
    measured mass (for a two-mass model also ``x1``, ``v1``, ``a1``); its
    energies over time are `structure_energy`, `stored_energy`,
    `dissipated_energy` and `kinetic_energy`.

    Attributes
    ----------
    model : CrashModel or TwoPhase
    speed : float
        Its speed at impact [m/s].
    mass : float
        Its total mass [kg].
    max_crush, time_of_max_crush : float
        Its maximum deflection [m] and when [s] (its own, not the mutual one).
    delta_v : float
        Velocity change of its centre of mass over the contact [m/s].
    peak_deceleration, time_of_peak_deceleration : float
        Largest deceleration of its measured mass in contact [m/s²], when [s].
    absorbed_energy : float
        Its share of the crush energy [J]: what its structure has taken at
        the time of common velocity (stored and dissipated); for single-mass
        vehicles the two shares add up to ΔE = ½ μ v_rel² (a two-mass
        vehicle's masses still move against each other then).
    energy_dissipated : float
        What its structure keeps at separation [J].
    equivalent_barrier_speed : float
        sqrt(2 E / m) [m/s], the rigid-barrier speed at which it would absorb
        its share E.
    """

    def __init__(self, response, side):
        run = response._run
        vehicle = run.vehicle(side)
        self.model = vehicle.model
        self.side = side
        self.speed = run.v_a if side == "a" else run.v_b
        self.mass = vehicle.mass
        rows = response._samples[side]
        labels = ["crush", "velocity", "acceleration"]
        outputs = [rows["crush"], rows["velocity"], rows["acceleration"]]
        if vehicle.unloads == "front":
            labels += ["x1", "v1", "a1"]
            outputs += [rows["x1"], rows["v1"], rows["a1"]]
        super().__init__(response.time, np.vstack(outputs), output_labels=labels,
                         issiso=False, plot_inputs=False,
                         title=f"Vehicle {side} in a collision: {self.model!r}",
                         sysname=getattr(self.model, "name", side))
        self._response = response

    @property
    def crush(self):
        """Crush [m] over time."""
        return self.outputs[0]

    @property
    def velocity(self):
        """Velocity toward the partner [m/s] over time."""
        return self.outputs[1]

    @property
    def acceleration(self):
        """Acceleration [m/s²] over time (negative while it is slowed)."""
        return self.outputs[2]

    @property
    def structure_energy(self):
        """Energy its structure has taken so far [J]: stored, dissipated and plastic work."""
        return self._response._energies[self.side]["work"]

    @property
    def stored_energy(self):
        """Energy in its structure's springs [J]."""
        return self._response._energies[self.side]["stored"]

    @property
    def dissipated_energy(self):
        """Energy its structure has dissipated so far (dampers, plastic work) [J]."""
        return self._response._energies[self.side]["dissipated"]

    @property
    def kinetic_energy(self):
        """Kinetic energy of its masses in the ground frame [J]."""
        return self._response._energies[self.side]["kinetic"]

    @property
    def max_crush(self):
        return self._response._vehicle_metrics[self.side]["max_crush"]

    @property
    def time_of_max_crush(self):
        return self._response._vehicle_metrics[self.side]["time_of_max_crush"]

    @property
    def delta_v(self):
        return self._response._vehicle_metrics[self.side]["delta_v"]

    @property
    def peak_deceleration(self):
        return self._response._vehicle_metrics[self.side]["peak_deceleration"]

    @property
    def time_of_peak_deceleration(self):
        return self._response._vehicle_metrics[self.side]["time_of_peak_deceleration"]

    @property
    def absorbed_energy(self):
        return self._response._vehicle_metrics[self.side]["absorbed_energy"]

    @property
    def energy_dissipated(self):
        return self._response._vehicle_metrics[self.side]["energy_dissipated"]

    @property
    def equivalent_barrier_speed(self):
        return float(np.sqrt(2 * self.absorbed_energy / self.mass))

    ebs = equivalent_barrier_speed

    @property
    def velocity_after(self):
        """Velocity of its centre of mass after separation [m/s] (NaN without separation)."""
        return self._response._vehicle_metrics[self.side]["velocity_after"]

    def __repr__(self):
        return (f"VehicleResponse({self.side}: {self.model!r}; C = {self.max_crush:.4g} m, "
                f"ΔV = {self.delta_v:.4g} m/s, peak {self.peak_deceleration / G0:.4g} g, "
                f"E = {self.absorbed_energy:.4g} J, EBS = {self.equivalent_barrier_speed:.4g} m/s)")


class CollisionResponse(Kinematics):
    """Exact response of a collision: the relative motion, and each vehicle's part.

    A `crashctl.Kinematics` of the relative motion: ``crush`` is the mutual
    crush (the sum of the two crushes), ``velocity`` the closing velocity,
    ``acceleration`` their rate; its ``v0`` is the closing speed and its
    ``mass`` the reduced mass μ = m_a m_b / (m_a + m_b) (m_a against a rigid
    barrier), so ``.metrics`` are the collision's: ``max_crush`` the maximum
    mutual crush at the time of common velocity, ``separation_time`` the end
    of contact, ``restitution`` e = relative separation over relative
    approach velocity (of the centres of mass), ``energy_absorbed``
    ΔE = ½ μ v_rel² and ``energy_dissipated`` ΔE' = (1 − e²) ΔE. Further
    outputs: each vehicle's crush, velocity, acceleration, the contact
    force and the interface velocity. Contact ends when the contact force
    returns to zero (for a linear two-mass model against a barrier, its
    own crash response ends when m2's pulse does, a little later).

    Attributes
    ----------
    a, b : VehicleResponse
        Each vehicle's part (``b`` is None against `RIGID_BARRIER`).
    system : CollisionSystem or None
        The linear system of the pair (None where a vehicle unloads).
    events : dict
        Times [s] of the common velocity, each vehicle's maximum crush and
        switch to unloading, and separation.
    """

    def __init__(self, run, t):
        self._run = run
        self.time_input = t
        samples = self._sample(run, t)
        self._samples = samples
        va, vb = run.va, run.vb
        mass_a = va.mass if va is not None else np.inf
        mass_b = vb.mass if vb is not None else np.inf
        mu = 1.0 / (1.0 / mass_a + 1.0 / mass_b)
        rel = samples["relative"]
        extra = {}
        for s in run.sides:
            for key in ("crush", "velocity", "acceleration"):
                extra[f"{s}_{key}"] = samples[s][key]
        extra["contact_force"] = rel["force"]
        extra["interface_velocity"] = rel["sigma"]
        super().__init__(t, rel["crush"], rel["velocity"], rel["acceleration"],
                         v0=run.v_a + run.v_b, mass=mu, extra=extra,
                         title="Collision of " + " and ".join(
                             repr(v.model) if v is not None else "RIGID_BARRIER"
                             for v in (va, vb)), sysname="collision")
        self.reduced_mass = mu
        self.a = VehicleResponse(self, "a") if va is not None else None
        self.b = VehicleResponse(self, "b") if vb is not None else None
        linear = all(v is None or not v.two_phase for v in (va, vb))
        self.system = CollisionSystem(va.model if va is not None else RIGID_BARRIER,
                                      vb.model if vb is not None else RIGID_BARRIER) \
            if linear else None

    # -- sampling ----------------------------------------------------------------
    @staticmethod
    def _sample(run, t):
        """Kinematics at times t: each phase's exact solution, then free flight."""
        na = run.va.n if run.va is not None else 0
        N = na + (run.vb.n if run.vb is not None else 0)
        T = t.size
        Z = np.zeros((N, T))
        force, sigma = np.zeros(T), np.zeros(T)
        acc = {s: np.zeros(T) for s in run.sides}
        acc1 = {s: np.zeros(T) for s in run.sides}
        pieces = []
        for k, ph in enumerate(run.phases):
            c = ph.contact
            mask = (t <= ph.t1) if k == 0 else (t > ph.t0) & (t <= ph.t1)
            if not mask.any():
                pieces.append((mask, None))
                continue
            tau = t[mask] - ph.t0
            Y = np.zeros((N, tau.size))
            Y[c.active] = ph.flow.states(tau)
            Z[:, mask] = Y + c.O[:, None]
            rows = np.vstack([c.force, c.s] + [c.velocity(s) @ c.A for s in run.sides]
                             + [c.slot(s, _v1_row(run.vehicle(s))) @ c.A for s in run.sides])
            vals = rows @ Y
            force[mask], sigma[mask] = vals[0], vals[1]
            for i, s in enumerate(run.sides):
                acc[s][mask] = vals[2 + i]
                acc1[s][mask] = vals[2 + len(run.sides) + i]
            pieces.append((mask, Y))
        free = t > run.t_sep if np.isfinite(run.t_sep) else np.zeros(T, bool)
        if free.any():
            tau = t[free] - run.t_sep
            sigma[free] = run.sigma_sep
            for s in run.sides:
                vehicle = run.vehicle(s)
                sl = slice(0, na) if s == "a" else slice(na, N)
                sign = -1.0 if s == "a" else 1.0
                Z[sl, free] = vehicle.free_states(run.Z_sep[sl], tau, run.sigma_sep, sign)
                dZ = vehicle.free_matrix @ Z[sl, free]
                acc[s][free] = dZ[vehicle.vel]
                acc1[s][free] = dZ[_v1_index(vehicle)]
        out = {"Z": Z, "pieces": pieces, "free": free}
        delta, vc, rel_acc = np.zeros(T), np.zeros(T), np.zeros(T)
        for s in run.sides:
            vehicle = run.vehicle(s)
            z = Z[:na] if s == "a" else Z[na:]
            rows = dict(crush=vehicle.cr @ z, velocity=vehicle.cv @ z, acceleration=acc[s])
            if vehicle.unloads == "front":
                rows.update(x1=z[0], v1=z[1], a1=acc1[s])
            out[s] = rows
            delta += rows["crush"]
            vc += rows["velocity"]
            rel_acc += acc[s]
        out["relative"] = dict(crush=delta, velocity=vc, acceleration=rel_acc, force=force,
                               sigma=sigma)
        return out

    @cached_property
    def _energies(self):
        """Per vehicle: stored, dissipated (dampers and plastic work) and kinetic energy [J]."""
        run, t, samples = self._run, self.time, self._samples
        na = run.va.n if run.va is not None else 0
        N = na + (run.vb.n if run.vb is not None else 0)
        T = t.size
        Z = samples["Z"]
        out = {}
        for s in run.sides:
            vehicle = run.vehicle(s)
            sl = slice(0, na) if s == "a" else slice(na, N)
            stored, dissipated = np.zeros(T), np.zeros(T)
            carried = 0.0
            last = None
            for ph, (mask, Y) in zip(run.phases, samples["pieces"]):
                c = ph.contact
                if Y is not None:
                    stored[mask] = c.energies(s, Y)[0]
                tau = t[mask] - ph.t0
                # the energy dissipated up to the phase's end is carried into the next phase
                ends = np.concatenate([tau, [ph.t1 - ph.t0]]) if np.isfinite(ph.t1) else tau
                dampers = c.energies(s, np.zeros((N, 1)))[1]
                if dampers and ends.size:
                    integral = sum(ph.flow.damper_integral(row, cc, ends) for cc, row in dampers)
                    dissipated[mask] = carried + integral[:tau.size]
                    if np.isfinite(ph.t1):
                        carried += float(integral[-1])
                else:
                    dissipated[mask] = carried
                last = ph
            free = samples["free"]
            if free.any():
                c = last.contact
                zs = run.Z_sep[sl]
                at_sep = float(c.energies(s, (run.Z_sep - c.O)[:, None])[0][0])
                if vehicle.unloads == "front":
                    # the coupling still works; the front keeps its energy of separation
                    law = vehicle.law
                    tau = t[free] - run.t_sep
                    z = Z[sl][:, free]
                    front = at_sep - 0.5 * law.k2 * float(zs[2] - zs[0]) ** 2
                    stored[free] = front + 0.5 * law.k2 * (z[2] - z[0]) ** 2
                    Q = law.c2 * np.outer([0, -1.0, 0, 1.0], [0, -1.0, 0, 1.0])
                    states = modal.modal_response(vehicle.free_matrix, zs, np.eye(4), tau)
                    dissipated[free] = carried + modal.quadratic_integral(
                        vehicle.free_matrix, zs, Q, tau, states)
                else:
                    stored[free] = at_sep
                    dissipated[free] = carried
            for when, energy in run.plastic[s]:
                dissipated[t > when] += energy  # a sample at the switch is before it
            z = Z[sl]
            out[s] = dict(stored=stored, dissipated=dissipated, work=stored + dissipated,
                          kinetic=0.5 * (vehicle.M @ z ** 2), momentum=vehicle.M @ z)
        return out

    # -- the collision's metrics -------------------------------------------------
    @cached_property
    def metrics(self):
        """The collision's metrics, every event found on the exact solution.

        ``max_crush`` and ``time_of_max_crush`` are the maximum mutual crush
        and the time of common velocity, ``separation_time`` the end of
        contact, ``rebound_velocity`` the closing velocity of the centres of
        mass after it (negative: they part), ``restitution`` e = |that| /
        closing speed, ``delta_v`` the change of the closing velocity,
        ``peak_deceleration`` the largest relative deceleration in contact,
        ``energy_absorbed`` ΔE = ½ μ v_rel² and ``energy_dissipated``
        ΔE' = (1 − e²) ΔE.
        """
        run = self._run
        v0 = self.v0
        after = self._after()
        if np.isfinite(run.t_sep):
            v_reb = after["a"] + (after["b"] if "b" in after else 0.0)
            # vehicles that leave together (a plastic collision) part at zero, not at rounding
            v_reb = v_reb if v_reb < -1e-12 * v0 else 0.0
            e = _elastic_restitution(abs(v_reb) / v0)
            dv = v0 - v_reb
        else:
            v_reb = e = dv = np.nan
        peak, t_peak = self._peak(self._relative_acceleration_rows())
        E = 0.5 * self.mass * v0 ** 2
        return CrashMetrics(
            v0=v0, mass=self.mass, max_crush=run.max_mutual, time_of_max_crush=run.t_c,
            separation_time=run.t_sep, rebound_velocity=v_reb, restitution=e, delta_v=dv,
            peak_deceleration=peak, time_of_peak_deceleration=t_peak,
            mean_deceleration=dv / run.t_sep if np.isfinite(run.t_sep) else np.nan,
            energy_absorbed=E, energy_dissipated=(1 - e * e) * E if np.isfinite(e) else np.nan)

    def _after(self):
        """Each centre of mass's velocity just after separation [m/s] (toward the partner)."""
        run = self._run
        out = {}
        if not np.isfinite(run.t_sep):
            return {s: np.nan for s in run.sides}
        na = run.va.n if run.va is not None else 0
        for s in run.sides:
            vehicle = run.vehicle(s)
            z = run.Z_sep[:na] if s == "a" else run.Z_sep[na:]
            out[s] = float(vehicle.M @ z / vehicle.mass)
        return out

    def _relative_acceleration_rows(self):
        return lambda c: sum((c.velocity(s) for s in self._run.sides), np.zeros(c.N))[None] \
            @ c.A

    def _peak(self, row_of, negate=True):
        """Largest −(row·Y) over the contact (each phase's maximum, exactly)."""
        run = self._run
        best, where = -np.inf, np.nan
        for ph in run.phases:
            hi = ph.t1 if np.isfinite(ph.t1) else max(self.time[-1], ph.t0)
            if not hi > ph.t0:
                continue
            row = row_of(ph.contact)[0]
            value, tau = ph.flow.maximum(-row if negate else row, 0.0, hi - ph.t0)
            if value > best:
                best, where = value, ph.t0 + tau
        return (float(best), float(where)) if np.isfinite(best) else (np.nan, np.nan)

    def _energy_at(self, side, when):
        """The energy side's structure has taken at time `when` [J] (exact)."""
        run = self._run
        if not np.isfinite(when):
            return np.nan
        na = run.va.n if run.va is not None else 0
        N = na + (run.vb.n if run.vb is not None else 0)
        carried = 0.0
        for ph in run.phases:
            c = ph.contact
            end = min(when, ph.t1) - ph.t0
            dampers = c.energies(side, np.zeros((N, 1)))[1]
            dissipated = sum((float(ph.flow.damper_integral(row, cc, [end])[0])
                              for cc, row in dampers), 0.0)
            if when <= ph.t1:
                Y = np.zeros((N, 1))
                Y[c.active] = ph.flow.states([end])
                stored = float(c.energies(side, Y)[0][0])
                plastic = sum(e for t, e in run.plastic[side] if t < when)
                return stored + carried + dissipated + plastic
            carried += dissipated
        # after separation (single-mass structures rest; a two-mass coupling moves on)
        return float(np.interp(when, self.time, self._energies[side]["work"]))

    @cached_property
    def _vehicle_metrics(self):
        run = self._run
        after = self._after()
        out = {}
        for s in run.sides:
            vehicle = run.vehicle(s)
            t_max, C = run.max_crush[s]
            speed = run.v_a if s == "a" else run.v_b
            peak, t_peak = self._peak(lambda c, s=s: c.velocity(s)[None] @ c.A)
            out[s] = dict(max_crush=C, time_of_max_crush=t_max,
                          delta_v=speed - after[s] if np.isfinite(after[s]) else np.nan,
                          velocity_after=after[s], peak_deceleration=peak,
                          time_of_peak_deceleration=t_peak,
                          absorbed_energy=self._energy_at(s, run.t_c),
                          energy_dissipated=self._energy_at(s, run.t_sep))
        return out

    # -- names of the collision's quantities ---------------------------------------
    @property
    def time_of_common_velocity(self):
        """Time of common velocity [s], the maximum mutual crush's."""
        return self._run.t_c

    @property
    def max_mutual_crush(self):
        """Maximum mutual crush [m], the sum of the two crushes at common velocity."""
        return self._run.max_mutual

    @property
    def closing_speed(self):
        """Closing speed v_a + v_b at impact [m/s]."""
        return self.v0

    @property
    def mutual_crush(self):
        """Mutual crush over time [m]."""
        return self.crush

    @property
    def closing_velocity(self):
        """Closing velocity over time [m/s]."""
        return self.velocity

    @property
    def contact_force(self):
        """Contact force over time [N] (zero after separation)."""
        return self.output("contact_force")

    @property
    def events(self):
        """Times [s] of the collision's events: ``common_velocity``, ``separation``, each
        vehicle's ``max_crush_a``, ``max_crush_b`` and, for a two-phase vehicle, its
        switch ``unloading_a`` / ``unloading_b``."""
        run = self._run
        out = {"common_velocity": run.t_c, "separation": run.t_sep}
        for s in run.sides:
            out[f"max_crush_{s}"] = run.max_crush[s][0]
            if s in run.switches:
                out[f"unloading_{s}"] = run.switches[s]["time"]
        return out

    @property
    def switches(self):
        """Each two-phase vehicle's switch to unloading: time, C, F_m, k_u, x_p, plastic work."""
        return {s: dict(r) for s, r in self._run.switches.items()}

    @property
    def momentum(self):
        """Total momentum in a's direction over time [kg·m/s] (constant between vehicles)."""
        s = self._energies
        return sum((s[side]["momentum"] * (1 if side == "a" else -1) for side in self._run.sides),
                   np.zeros(self.time.size))

    @property
    def total_kinetic_energy(self):
        """Kinetic energy of both vehicles in the ground frame [J]."""
        return sum((self._energies[s]["kinetic"] for s in self._run.sides),
                   np.zeros(self.time.size))

    @property
    def initial_energy(self):
        """½ m_a v_a² + ½ m_b v_b² [J]."""
        run = self._run
        return sum(0.5 * run.vehicle(s).mass * (run.v_a if s == "a" else run.v_b) ** 2
                   for s in run.sides)

    @property
    def stored_energy(self):
        """Energy stored in both structures' springs [J]."""
        return sum((self._energies[s]["stored"] for s in self._run.sides), np.zeros(self.time.size))

    @property
    def dissipated_energy(self):
        """Energy dissipated so far by both structures (dampers, plastic work) [J]."""
        return sum((self._energies[s]["dissipated"] for s in self._run.sides),
                   np.zeros(self.time.size))


# ---------------------------------------------------------------------------
# the linear system of a pair

def _v1_index(vehicle):
    return 1 if vehicle.unloads == "front" else vehicle.vel


def _v1_row(vehicle):
    row = np.zeros(vehicle.n)
    row[_v1_index(vehicle)] = 1.0
    return row


class CollisionSystem:
    """Two linear vehicles in series through a massless interface, as one linear system.

    Its states are both models' states (``a_x``, ``a_v``, ..., ``b_x``, ...):
    deflections relative to the interface, mass velocities in the ground
    frame, each toward the partner.

    Parameters
    ----------
    a, b : CrashModel or RIGID_BARRIER
        The vehicles (linear models; b may be `RIGID_BARRIER`).

    Examples
    --------
    Two spring-mass cars: springs in series, the reduced mass oscillating on them:

    >>> import numpy as np, crashctl as cc
    >>> from crashctl.collision import CollisionSystem
    >>> pair = CollisionSystem(cc.SpringMass(k=1e6, m=1000.0), cc.SpringMass(k=1e6, m=1000.0))
    >>> pair.poles().round(3)        # sqrt(k_series / mu) = sqrt(5e5 / 500)
    array([0.-31.623j, 0.+31.623j])
    >>> pair.ss().nstates
    4
    """

    def __init__(self, a, b):
        va, vb = _vehicle(a, "a"), _vehicle(b, "b")
        for v in (va, vb):
            if v is not None and v.two_phase:
                raise ModelError(f"vehicle {v.label} ({v.model!r}) unloads: the pair is linear "
                                 "only phase by phase; use collide for its response")
        if va is None and vb is None:
            raise ModelError("a collision needs at least one vehicle; both are RIGID_BARRIER")
        self.a, self.b = a, b
        self._va, self._vb = va, vb
        self._contact = _Contact(va, va.loading() if va else None, vb, vb.loading() if vb else None)

    @property
    def A(self):
        """The state matrix of both models' states (ground-frame velocities)."""
        return self._contact.A.copy()

    def _reduced(self):
        c = self._contact
        z = np.concatenate([self._va.z1 if self._va else np.zeros(0),
                            self._vb.z1 if self._vb else np.zeros(0)])
        # the relative motion per unit closing speed (a at the closing speed, b at rest)
        Z0 = np.concatenate([z[:c.na], np.zeros(c.N - c.na)]) if self._va else z
        return c.flow(Z0)

    def poles(self):
        """Poles of the relative motion [1/s] (the centre of mass and, with springs at both
        interfaces, the force balance are left out), sorted."""
        f = self._reduced()
        return np.sort(np.linalg.eigvals(f.Ar).astype(complex))

    def crush_polynomials(self):
        """Numerator and monic denominator of the mutual crush per unit closing speed."""
        from .models.base import state_space_polynomials

        f = self._reduced()
        c = self._contact
        delta = sum((c.crush(s) for s in c.sides()), np.zeros(c.N))
        num, den = state_space_polynomials(f.Ar, f.r0, delta[f.act] @ f.T)
        return np.array([float(x) for x in num]), np.array([float(x) for x in den])

    def tf(self):
        """Transfer function from a pair of forces pressing the vehicles together [N] to the
        mutual crush [m]; a collision at closing speed v is the impulse μ v of it.

        For single-mass vehicles the pair acts on the masses; μ is the reduced
        mass (m_a against a rigid barrier).
        """
        num, den = self.crush_polynomials()
        masses = [v.mass for v in (self._va, self._vb) if v is not None]
        mu = 1.0 / sum(1.0 / m for m in masses)
        return ct.tf(num / mu, den, inputs=["F"], outputs=["mutual_crush"], name="collision")

    def ss(self):
        """The pair as a python-control interconnection of the two vehicles and the interface.

        Each vehicle is a state-space system in its own direction, driven by
        the interface velocity w toward it (z' = A z − w A e + B F), with its
        contact force f z − g w among its outputs; the interface is a static
        block that sets w from the balance of the two forces (of their rates,
        with springs at both interfaces). Inputs: external forces on each
        vehicle's masses (``a_F``, ..., toward the partner); outputs:
        ``mutual_crush``, ``closing_velocity``, ``contact_force``, and each
        vehicle's ``a_crush``, ``a_velocity``, ``a_acceleration``, ...; states
        ``a_x``, ``a_v``, ..., ``b_x``, ... (both models' states).

        Returns
        -------
        control.StateSpace
        """
        c = self._contact
        vehicles = [(s, v) for s, v in (("a", self._va), ("b", self._vb)) if v is not None]
        blocks, weight = [], 0.0
        for side, v in vehicles:
            A, B = v.A, np.asarray(v.law._system[1], float)
            w = -(A @ v.z1)
            f = -(v.M @ A)
            g, h = float(f @ v.z1), float(f @ A @ v.z1)
            # the part of the force (or its rate) that the interface velocity does not set
            if c.mode == "elastic":
                free_C, free_D, weight = f @ A, f @ B, weight + h
            else:
                free_C, free_D, weight = f, np.zeros(B.shape[1]), weight + g
            m = B.shape[1]
            Cm = np.vstack([free_C, f, v.cr, v.cv, v.cv @ A])
            Dm = np.zeros((5, m + 1))
            Dm[0, :m] = free_D
            Dm[1, m] = -g
            Dm[4, :m] = v.cv @ B
            Dm[4, m] = float(v.cv @ w)
            blocks.append(ct.ss(A, np.column_stack([B, w]), Cm, Dm,
                                inputs=[*v.law.input_names, "w"],
                                outputs=["free", "force", "crush", "velocity", "acceleration"],
                                states=list(v.law.state_names), name=side))
        sides = [s for s, _ in vehicles]
        connections = []
        if len(vehicles) == 2:
            blocks.append(ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                                np.array([[1.0 / weight, -1.0 / weight]]),
                                inputs=["fa", "fb"], outputs=["w"], name="interface"))
            # σ' toward b is a's interface velocity and minus b's
            connections = [["interface.fa", "a.free"], ["interface.fb", "b.free"],
                           ["a.w", "interface.w"], ["b.w", "-interface.w"]]
        inplist = [f"{s}.{n}" for s, v in vehicles for n in v.law.input_names]
        inputs = [f"{s}_{n}" for s, v in vehicles for n in v.law.input_names]
        outlist = [[f"{s}.crush" for s in sides], [f"{s}.velocity" for s in sides],
                   f"{sides[0]}.force"]
        outputs = ["mutual_crush", "closing_velocity", "contact_force"]
        for s in sides:
            outlist += [f"{s}.crush", f"{s}.velocity", f"{s}.acceleration"]
            outputs += [f"{s}_crush", f"{s}_velocity", f"{s}_acceleration"]
        # against a rigid barrier the interface stands still: a's w is left at zero
        return ct.interconnect(blocks, connections=connections or False, inplist=inplist,
                               outlist=outlist,
                               inputs=inputs, outputs=outputs, name="collision",
                               states=[f"{s}_{n}" for s, v in vehicles for n in v.law.state_names],
                               check_unused=False)

    def crash(self, v_a, v_b=0.0, t=None):
        """The collision of the pair at speeds v_a, v_b (`collide`).

        Parameters
        ----------
        v_a, v_b : float
            Speeds of a toward b and of b toward a at impact [m/s].
        t : array_like, optional
            Times [s]; default: impact to 1.25 × the end of contact.

        Returns
        -------
        CollisionResponse
        """
        return collide(self.a, self.b, v_a, v_b, t)


# ---------------------------------------------------------------------------
# the public entry points

class IntegratedCollisionResponse(CollisionResponse):
    """A collision with a nonlinear law: the integrated response, with every quantity
    of `CollisionResponse` (``system`` is None).

    Made by `collide` from the dense solution of
    `crashctl.collision_integrated.integrated_run`; its samples, energies
    and metrics are read off that solution (the peak force refined on it).
    """

    def __init__(self, run, t):
        self._run = run
        self.time_input = t
        Z, force, rates = run.states(t)
        self._Z = Z
        va, vb = run.va, run.vb
        mass_b = vb.mass if vb is not None else np.inf
        mu = 1.0 / (1.0 / va.mass + 1.0 / mass_b)
        samples = {"a": dict(crush=Z[2], velocity=Z[0], acceleration=-force / va.mass)}
        if vb is not None:
            samples["b"] = dict(crush=Z[3], velocity=Z[1], acceleration=-force / vb.mass)
        delta = sum(samples[s]["crush"] for s in run.sides)
        vc = sum(samples[s]["velocity"] for s in run.sides)
        rel_acc = sum(samples[s]["acceleration"] for s in run.sides)
        sigma = Z[0] - rates[0]
        samples["relative"] = dict(crush=delta, velocity=vc, acceleration=rel_acc,
                                   force=force, sigma=sigma)
        self._samples = samples
        extra = {f"{s}_{k}": samples[s][k] for s in run.sides
                 for k in ("crush", "velocity", "acceleration")}
        extra["contact_force"] = force
        extra["interface_velocity"] = sigma
        Kinematics.__init__(self, t, delta, vc, rel_acc, v0=run.v_a + run.v_b, mass=mu,
                            extra=extra, title="Collision of " + " and ".join(
                                repr(v.model) if v is not None else "RIGID_BARRIER"
                                for v in (va, vb)), sysname="collision")
        self.reduced_mass = mu
        self.a = VehicleResponse(self, "a")
        self.b = VehicleResponse(self, "b") if vb is not None else None
        self.system = None

    def _work(self, side, t, Z):
        """Stored, dissipated and kinetic energy of one side at times t with states Z."""
        run = self._run
        vehicle = run.vehicle(side)
        index = 2 if side == "a" else 3
        stored = np.empty(t.size)
        for mask, _, laws in run.pieces(t):
            with run.laws_in_force(laws):
                stored[mask] = [vehicle.stored(y) for y in Z[index, mask]]
        free = t > run.t_sep if np.isfinite(run.t_sep) else np.zeros(t.size, bool)
        if free.any():
            with run.laws_in_force(run.segments[-1][3]):
                stored[free] = vehicle.stored(run.z_sep[index])
        dissipated = np.array(Z[4 if side == "a" else 5], float)
        for when, energy in run.plastic[side]:
            dissipated[t > when] += energy
        velocity = Z[0 if side == "a" else 1]
        return dict(stored=stored, dissipated=dissipated, work=stored + dissipated,
                    kinetic=0.5 * vehicle.mass * velocity ** 2,
                    momentum=vehicle.mass * velocity)

    @cached_property
    def _energies(self):
        return {s: self._work(s, self.time, self._Z) for s in self._run.sides}

    def _after(self):
        run = self._run
        if not np.isfinite(run.t_sep):
            return {s: np.nan for s in run.sides}
        return {s: float(run.z_sep[0 if s == "a" else 1]) for s in run.sides}

    def _energy_at(self, side, when):
        if not np.isfinite(when):
            return np.nan
        run = self._run
        Z, _, _ = run.states([when])
        return float(self._work(side, np.array([when]), Z)["work"][0])

    @cached_property
    def metrics(self):
        run = self._run
        v0 = self.v0
        after = self._after()
        if np.isfinite(run.t_sep):
            v_reb = sum(after.values())
            v_reb = v_reb if v_reb < -1e-12 * v0 else 0.0
            e = _elastic_restitution(abs(v_reb) / v0)
            dv = v0 - v_reb
        else:
            v_reb = e = dv = np.nan
        peak_f, t_peak = run.peak_force
        inverse = sum(1.0 / run.vehicle(s).mass for s in run.sides)
        E = 0.5 * self.mass * v0 ** 2
        return CrashMetrics(
            v0=v0, mass=self.mass, max_crush=run.max_mutual, time_of_max_crush=run.t_c,
            separation_time=run.t_sep, rebound_velocity=v_reb, restitution=e, delta_v=dv,
            peak_deceleration=peak_f * inverse, time_of_peak_deceleration=t_peak,
            mean_deceleration=dv / run.t_sep if np.isfinite(run.t_sep) else np.nan,
            energy_absorbed=E,
            energy_dissipated=(1 - e * e) * E if np.isfinite(e) else np.nan)

    @cached_property
    def _vehicle_metrics(self):
        run = self._run
        after = self._after()
        peak_f, t_peak = run.peak_force
        out = {}
        for s in run.sides:
            vehicle = run.vehicle(s)
            t_max, C = run.max_crush[s]
            speed = run.v_a if s == "a" else run.v_b
            out[s] = dict(max_crush=C, time_of_max_crush=t_max,
                          delta_v=speed - after[s] if np.isfinite(after[s]) else np.nan,
                          velocity_after=after[s], peak_deceleration=peak_f / vehicle.mass,
                          time_of_peak_deceleration=t_peak,
                          absorbed_energy=self._energy_at(s, run.t_c),
                          energy_dissipated=self._energy_at(s, run.t_sep))
        return out


def collide(a, b, v_a, v_b=0.0, t=None):
    """Exact response of a head-on collision between two vehicles.

    Linear structures, and two-phase ones, are solved exactly phase by
    phase. Where a structure is a nonlinear law (staged, power-law,
    rate-damper, tabulated; alone or unloading as a `TwoPhase`), the series
    contact is integrated instead (`crashctl.collision_integrated`, to
    rtol 1e-10); its partner must then be a nonlinear law too, or
    `RIGID_BARRIER`.

    Parameters
    ----------
    a, b : CrashModel, TwoPhase or RIGID_BARRIER
        The vehicles, each any crashctl model with its parameters (its mass
        is the model's: ``model.replace(m=...)`` changes it); either may be
        `RIGID_BARRIER`, the immovable partner.
    v_a : float
        Speed of a toward b at impact [m/s], >= 0.
    v_b : float, optional
        Speed of b toward a at impact [m/s], >= 0 (default 0: b at rest).
    t : array_like, optional
        Times [s], increasing, ``t >= 0`` (t = 0 is first contact). Default:
        impact to 1.25 × the end of contact.

    Returns
    -------
    CollisionResponse

    Raises
    ------
    ModelError
        For a vehicle that is not a model with parameters, a speed that is
        negative or not finite, a zero closing speed, a moving barrier, or a
        two-phase vehicle whose unloading law does not fit its maximum crush
        in this collision.

    Examples
    --------
    A car into an identical parked car: each takes half the crush energy,
    and the parked one leaves faster than the other, by e times 50 km/h:

    >>> import crashctl as cc
    >>> from crashctl.collision import collide
    >>> car = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
    >>> r = collide(car, car, cc.kmh(50))
    >>> round(r.a.absorbed_energy / r.energy_absorbed, 6), round(r.restitution, 3)
    (0.5, 0.463)
    >>> round(cc.to_kmh(r.a.velocity_after), 2), round(cc.to_kmh(-r.b.velocity_after), 2)
    (13.43, 36.57)
    """
    if a is RIGID_BARRIER:
        raise ModelError("vehicle a is RIGID_BARRIER; put the moving vehicle first: "
                         "collide(car, RIGID_BARRIER, v)")
    integrated = integrates(a) or (b is not RIGID_BARRIER and integrates(b))
    if integrated:
        v_a, v_b = _speeds(True, None if b is RIGID_BARRIER else True, v_a, v_b)
        run = integrated_run(a, None if b is RIGID_BARRIER else b, v_a, v_b)
    else:
        va, vb = _vehicle(a, "a"), _vehicle(b, "b")
        v_a, v_b = _speeds(va, vb, v_a, v_b)
        run = _Run(va, vb, v_a, v_b)
    if t is None:
        t = run.default_time()
    else:
        t = time_array(t)
        if t[0] < 0:
            raise ModelError(f"collision times must be >= 0 (t = 0 is first contact), "
                             f"got t[0] = {t[0]}")
    return (IntegratedCollisionResponse if integrated else CollisionResponse)(run, t)


@dataclass(frozen=True)
class VehicleMetrics:
    """One vehicle's metrics of a sweep of collisions (arrays, SI units).

    Attributes
    ----------
    max_crush, time_of_max_crush, peak_deceleration, delta_v, absorbed_energy,
    equivalent_barrier_speed : ndarray
        As `VehicleResponse`.
    """

    max_crush: np.ndarray
    time_of_max_crush: np.ndarray
    peak_deceleration: np.ndarray
    delta_v: np.ndarray
    absorbed_energy: np.ndarray
    equivalent_barrier_speed: np.ndarray


@dataclass(frozen=True)
class CollisionMetrics:
    """Metrics of many collisions at once (arrays of the broadcast shape, SI units).

    Attributes
    ----------
    closing_speed, reduced_mass, time_of_common_velocity, max_mutual_crush,
    separation_time, restitution, energy_absorbed, energy_dissipated,
    peak_deceleration : ndarray
        As `CollisionResponse` (the peak is the relative deceleration's).
    a, b : VehicleMetrics
    fallback : int
        Collisions with nearly repeated poles, computed one by one by `collide`.
    """

    closing_speed: np.ndarray
    reduced_mass: np.ndarray
    time_of_common_velocity: np.ndarray
    max_mutual_crush: np.ndarray
    separation_time: np.ndarray
    restitution: np.ndarray
    energy_absorbed: np.ndarray
    energy_dissipated: np.ndarray
    peak_deceleration: np.ndarray
    a: VehicleMetrics
    b: VehicleMetrics
    fallback: int = 0


def _batch_side(model, params, label):
    if isinstance(model, type) and issubclass(model, CrashModel):
        cls, base = model, {}
    elif isinstance(model, CrashModel):
        cls, base = type(model), dict(model.parameters)
    else:
        raise ModelError(f"vehicle {label} of a collision sweep must be a linear crashctl model "
                         f"or model class, got {model!r}")
    if not cls.linear:
        raise ModelError(f"collision_metrics sweeps linear models; {cls.__name__} is a "
                         "nonlinear law (collide integrates it, one collision at a time)")
    if cls.unloads != "structure" or cls.mass_velocities != {"m": 1}:
        raise ModelError(f"collision_metrics sweeps single-mass models; {cls.__name__} has "
                         "several masses (use collide)")
    merged = {**base, **(params or {})}
    return cls, cls._batch_params(merged)


def collision_metrics(a, b, v_a, v_b=0.0, a_params=None, b_params=None):
    """Exact metrics of many collisions of two single-mass linear vehicles at once.

    The relative motion of every pair is built from the models' arrays at
    once, its eigen-expansion taken per pair and each event found by the
    compiled root finder of `crashctl.sweep`; the energy split is the exact
    integral of the contact force times each structure's deflection rate up
    to the time of common velocity. Pairs whose poles nearly repeat are
    computed by `collide`.

    Parameters
    ----------
    a, b : CrashModel or model class
        The vehicles' models: an instance gives the parameters not swept, a
        class needs them all in the arrays.
    v_a, v_b : float or array_like
        Speeds [m/s] toward each other (broadcast).
    a_params, b_params : dict of str to array_like, optional
        Parameters of a and b as broadcastable arrays (SI units).

    Returns
    -------
    CollisionMetrics

    Examples
    --------
    >>> import numpy as np, crashctl as cc
    >>> from crashctl.collision import collision_metrics
    >>> car = cc.Kelvin(k=8e5, c=2e4, m=1500.0)
    >>> m = collision_metrics(car, car, 14.0, b_params=dict(m=[1000.0, 1500.0, 2000.0]))
    >>> (m.b.peak_deceleration / m.a.peak_deceleration).round(3).tolist()   # as m_a / m_b
    [1.5, 1.0, 0.75]
    """
    from . import _kernels

    cls_a, pa = _batch_side(a, a_params, "a")
    cls_b, pb = _batch_side(b, b_params, "b")
    v_a, v_b = np.asarray(v_a, float), np.asarray(v_b, float)
    if not (np.isfinite(v_a).all() and np.isfinite(v_b).all() and (v_a >= 0).all()
            and (v_b >= 0).all()):
        raise ModelError("v_a and v_b must be finite speeds >= 0 m/s")
    if not (v_a + v_b > 0).all():
        raise ModelError("a closing speed v_a + v_b is zero: those vehicles never meet")
    Aa, _, za, _, _ = cls_a._arrays(pa)
    Ab, _, zb, _, _ = cls_b._arrays(pb)
    shape = np.broadcast_shapes(Aa.shape[:-2], Ab.shape[:-2], v_a.shape, v_b.shape)
    S = int(np.prod(shape))
    na, nb = Aa.shape[-1], Ab.shape[-1]
    Aa = np.broadcast_to(Aa, shape + (na, na)).reshape(S, na, na)
    Ab = np.broadcast_to(Ab, shape + (nb, nb)).reshape(S, nb, nb)
    ma = np.broadcast_to(pa["m"], shape).reshape(S)
    mb = np.broadcast_to(pb["m"], shape).reshape(S)
    vc = np.broadcast_to(v_a + v_b, shape).reshape(S)
    za, zb = za.reshape(-1, na)[0], zb.reshape(-1, nb)[0]
    cra = np.asarray(cls_a._arrays({k: np.float64(1.0) for k in cls_a.parameter_names()})[3][0])
    crb = np.asarray(cls_b._arrays({k: np.float64(1.0) for k in cls_b.parameter_names()})[3][0])
    N = na + nb
    A = np.zeros((S, N, N))
    A[:, :na, :na] = Aa
    A[:, na:, na:] = Ab
    w = np.concatenate([-(Aa @ za), Ab @ zb], axis=1)
    fa = -ma[:, None] * Aa[:, 1, :]
    fb = -mb[:, None] * Ab[:, 1, :]
    Fa = np.concatenate([fa, np.zeros((S, nb))], axis=1)
    Fb = np.concatenate([np.zeros((S, na)), fb], axis=1)
    ga, gb = fa @ za, fb @ zb
    damped = (ga + gb) > 0
    if damped.any() and not damped.all():
        raise ModelError("every pair of a sweep must have a damper at an interface, or none")
    if damped.all():
        s = (Fa - Fb) / (ga + gb)[:, None]
    else:
        ha, hb = np.einsum("si,sij,j->s", fa, Aa, za), np.einsum("si,sij,j->s", fb, Ab, zb)
        s = (np.einsum("si,sij->sj", Fa, A) - np.einsum("si,sij->sj", Fb, A)) / (ha + hb)[:, None]
    A = A + w[:, :, None] * s[:, None, :]
    force = Fa - ga[:, None] * s
    # reduce to the relative motion (as _Contact.flow, pivots shared by every pair)
    M = np.zeros((S, N))
    M[:, 1], M[:, na + 1] = ma, -mb
    e = np.concatenate([za, -zb])
    rows, pivots = [M], [1]
    if not damped.all():
        ell = Fa - Fb
        cand = [na + j for j in range(nb) if j != 1]
        j = cand[int(np.argmax(np.abs(ell[:, cand]).max(axis=0)))]
        rows.append(ell)
        pivots.append(j)
    K = np.stack(rows, axis=1)
    free = np.array([i for i in range(N) if i not in pivots])
    T = np.zeros((S, N, free.size))
    T[:, free, np.arange(free.size)] = 1.0
    T[:, pivots, :] = -np.linalg.solve(K[:, :, pivots], K[:, :, free])
    Ar = (A @ T)[:, free, :]
    # relative initial state per unit closing speed
    Z0 = np.zeros((S, N))
    Z0[:, :na] = za
    c = ma / (ma + mb)
    Xrel = Z0 - c[:, None] * e
    r0 = Xrel[:, free]
    lam, V = np.linalg.eig(Ar)
    coef = np.linalg.solve(V, r0[..., None].astype(complex))[..., 0]
    TV = T @ V
    cancel = modal._cancellation(coef, r0)
    gap = modal._relative_gap(np.sort(lam, axis=-1))
    bad = ~(np.isfinite(coef).all(axis=-1) & (cancel <= 1 / modal.CLUSTER_TOL) & (gap >= 1e-9))
    delta = np.zeros(N)
    delta[:na], delta[na:] = cra, crb

    def residues(row):  # row (N,) or (S, N): complex residues (S, m) per unit closing speed
        row = np.broadcast_to(row, (S, N))
        return np.einsum("si,sim->sm", row, TV) * coef * vc[:, None]

    def kernel(R):
        keep = lam.imag >= 0
        order = np.argsort(~keep, axis=1, kind="stable")
        Rk = np.take_along_axis(np.where(keep, R * np.where(lam.imag > 0, 2.0, 1.0), 0), order, 1)
        pk = np.take_along_axis(lam, order, 1)
        Kk = keep.sum(axis=1).astype(np.int64)
        Rk[bad], Kk[bad] = 0, 0
        return np.ascontiguousarray(Rk), np.ascontiguousarray(pk), Kk

    out = {}
    for name, row in (("rel", delta), ("a", np.concatenate([cra, np.zeros(nb)])),
                      ("b", np.concatenate([np.zeros(na), crb]))):
        Rk, pk, Kk = kernel(residues(row))
        res = np.full((7, S), np.nan)
        _kernels.event_metrics(Rk, pk, Kk, np.ascontiguousarray(vc), res)
        out[name] = res
    rel = out["rel"]
    t_c, t_s = rel[1], rel[2]
    e_r = _elastic_restitution(rel[4])
    mu = ma * mb / (ma + mb)
    E = 0.5 * mu * vc ** 2
    # each structure's share: ∫_0^t_c F x_i' dt from the two expansions
    R_F = residues(force)
    shares = {}
    for name, row in (("a", np.concatenate([cra, np.zeros(nb)])),
                      ("b", np.concatenate([np.zeros(na), crb]))):
        R_u = residues(np.einsum("i,sij->sj", row, A))
        Ssum = lam[:, :, None] + lam[:, None, :]
        x = Ssum * t_c[:, None, None]
        small = np.abs(x) < 1e-8
        with np.errstate(over="ignore", invalid="ignore"):
            Eint = np.where(small, t_c[:, None, None] * (1 + 0.5 * x),
                            np.expm1(x) / np.where(small, 1.0, Ssum))
        shares[name] = np.einsum("sj,sk,sjk->s", R_F, R_u, Eint).real
    peak_rel = rel[5]
    vehicles = {}
    for name, m in (("a", ma), ("b", mb)):
        ev = out[name]
        share = shares[name]
        vehicles[name] = dict(max_crush=ev[0], time_of_max_crush=ev[1],
                              peak_deceleration=peak_rel * mu / m,
                              delta_v=(1 + e_r) * vc * mu / m, absorbed_energy=share,
                              equivalent_barrier_speed=np.sqrt(np.maximum(2 * share / m, 0.0)))
    result = dict(closing_speed=vc, reduced_mass=mu, time_of_common_velocity=t_c,
                  max_mutual_crush=rel[0], separation_time=t_s, restitution=e_r,
                  energy_absorbed=E, energy_dissipated=(1 - e_r ** 2) * E,
                  peak_deceleration=peak_rel)
    idx = np.flatnonzero(bad)
    if idx.size:
        flat_a = {k: np.broadcast_to(v, shape).reshape(S) for k, v in pa.items()}
        flat_b = {k: np.broadcast_to(v, shape).reshape(S) for k, v in pb.items()}
        va_f = np.broadcast_to(v_a, shape).reshape(S)
        vb_f = np.broadcast_to(v_b, shape).reshape(S)
        for i in idx:
            r = collide(cls_a(**{k: float(v[i]) for k, v in flat_a.items()}),
                        cls_b(**{k: float(v[i]) for k, v in flat_b.items()}),
                        float(va_f[i]), float(vb_f[i]))
            for key in ("time_of_common_velocity", "max_mutual_crush", "separation_time",
                        "restitution", "energy_absorbed", "energy_dissipated",
                        "peak_deceleration"):
                result[key][i] = getattr(r, key)
            for name in ("a", "b"):
                vr = getattr(r, name)
                for key in vehicles[name]:
                    vehicles[name][key][i] = getattr(vr, key)

    def shaped(d):
        return {k: np.asarray(v).reshape(shape) for k, v in d.items()}

    return CollisionMetrics(**shaped(result), a=VehicleMetrics(**shaped(vehicles["a"])),
                            b=VehicleMetrics(**shaped(vehicles["b"])), fallback=int(idx.size))
