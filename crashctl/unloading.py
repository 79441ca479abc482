"""Two-phase crash models: a viscoelastic loading law, then elastic unloading.

A real car loads viscoelastically but unloads almost elastically from a
permanent crush (Huang, *Vehicle Crash Mechanics*, 2002). `TwoPhase` follows
any single-mass linear model (the loading law) until the velocity first
reaches zero, at the maximum crush C; from there the structure unloads along

    F = k_u (x − x_p),   m x'' = −F,

from x = C, v = 0, until the contact force is zero (x = x_p, separation);
then the car moves freely at the rebound velocity
v' = −(C − x_p) √(k_u/m). Either parameter may be left to force continuity
at the switch, k_u (C − x_p) = F_m with F_m the loading law's force at
maximum crush. Limits: x_p = C is purely plastic (no rebound, e = 0);
x_p = 0 with continuity unloads along the secant F_m / C, for a spring-mass
loading law its own stiffness (e = 1).
"""

from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from ._validation import positive_scalar, time_array
from .kinematics import Kinematics
from .models import CrashModel, TwoMass

__all__ = ["TwoPhase", "TwoPhaseResponse"]


@dataclass(frozen=True)
class TwoPhase:
    """A loading law followed by elastic unloading about a permanent crush.

    Parameters
    ----------
    loading : CrashModel
        Any single-mass crashctl model (spring-mass, Kelvin, Maxwell, hybrids).
    k_u : float, optional
        Unloading stiffness [N/m]; default: from `x_p` and force continuity.
    x_p : float, optional
        Permanent crush [m], ``0 <= x_p < C`` (checked against the maximum
        crush C at the impact speed of `crash`); default: from `k_u` and
        force continuity.

    Examples
    --------
    >>> import crashctl as cc
    >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
    >>> r = car.crash(15.0)
    >>> bool(r.restitution < cc.Kelvin(k=4e5, c=2.5e4, m=1500.0).crash(15.0).restitution)
    True
    """

    loading: CrashModel
    k_u: float | None = None
    x_p: float | None = None
    plastic: bool = False

    def __post_init__(self):
        if not isinstance(self.loading, CrashModel):
            raise TypeError(f"loading must be a crashctl model, got {type(self.loading).__name__}")
        if isinstance(self.loading, TwoMass):
            raise ValueError("a two-mass loading law is not supported: its unloading would "
                             "need a law for each spring; use a single-mass loading law")
        if self.plastic:
            return
        if self.k_u is None and self.x_p is None:
            raise ValueError("give k_u (N/m) or x_p (m), or both; the one left out follows "
                             "from force continuity at maximum crush")
        if self.k_u is not None:
            object.__setattr__(self, "k_u", positive_scalar("k_u", self.k_u))
        if self.x_p is not None:
            if isinstance(self.x_p, bool) or not np.isfinite(float(self.x_p)) or float(self.x_p) < 0:
                raise ValueError(f"x_p must be a finite crush >= 0 m, got {self.x_p!r}")
            object.__setattr__(self, "x_p", float(self.x_p))

    @classmethod
    def purely_plastic(cls, loading):
        """No unloading: the car stays at its maximum crush (e = 0)."""
        return cls(loading, plastic=True)

    @classmethod
    def purely_elastic(cls, loading):
        """Unloading to zero crush with force continuity (x_p = 0, k_u = F_m / C)."""
        return cls(loading, x_p=0.0)

    @property
    def name(self):
        return f"{self.loading.name}+unloading"

    @property
    def m(self):
        return self.loading.m

    @property
    def total_mass(self):
        return self.loading.m

    @property
    def parameters(self):
        """Loading-law parameters and the unloading law's (None where continuity sets it)."""
        out = dict(self.loading.parameters)
        out.update(k_u=self.k_u, x_p=self.x_p)
        return out

    def __repr__(self):
        law = "plastic" if self.plastic else ", ".join(
            f"{k}={v:.6g}" for k, v in (("k_u", self.k_u), ("x_p", self.x_p)) if v is not None)
        return f"TwoPhase({self.loading!r}, {law})"

    # -- the switch ------------------------------------------------------------------------
    def switch(self, v0):
        """State at maximum crush and the unloading law at impact speed `v0` [m/s].

        Returns
        -------
        dict
            ``t_m`` [s], ``C`` [m], ``F_m`` [N] (loading force at t_m), ``k_u``
            [N/m], ``x_p`` [m], ``omega_u`` [rad/s], ``t_sep`` [s],
            ``v_rebound`` [m/s].
        """
        v0 = positive_scalar("v0", v0)
        met = self.loading.crash(v0).metrics
        t_m, C = met.time_of_max_crush, met.max_crush
        if not np.isfinite(t_m):
            raise ValueError(f"{self.loading!r} never stops at v0 = {v0:g} m/s: there is no "
                             "maximum crush to unload from")
        resp = self.loading.crash(v0, t=np.array([0.0, t_m]))
        F_m = -self.m * float(resp._exact(t_m, 2)[0])
        if self.plastic:
            return dict(t_m=t_m, C=C, F_m=F_m, k_u=np.inf, x_p=C, omega_u=np.inf, t_sep=t_m,
                        v_rebound=0.0)
        k_u, x_p = self.k_u, self.x_p
        if x_p is not None and not x_p < C:
            raise ValueError(f"x_p = {x_p:g} m must lie below the maximum crush C = {C:.6g} m "
                             f"of the loading law at v0 = {v0:g} m/s")
        if k_u is None:
            k_u = F_m / (C - x_p)
            if not k_u > 0:
                raise ValueError(f"the loading force at maximum crush is {F_m:.6g} N: no "
                                 "positive unloading stiffness continues it")
        elif x_p is None:
            x_p = C - F_m / k_u
            if x_p < 0:
                raise ValueError(f"k_u = {k_u:g} N/m continues the force {F_m:.6g} N at maximum "
                                 f"crush only with x_p = {x_p:.4g} m < 0; give a stiffer k_u "
                                 f"(>= {F_m / C:.6g} N/m) or x_p")
        stored = float(resp.stored_energy[-1])
        if 0.5 * k_u * (C - x_p) ** 2 > stored * (1 + 1e-9):
            raise ValueError(f"k_u = {k_u:.6g} N/m about x_p = {x_p:.6g} m would return "
                             f"{0.5 * k_u * (C - x_p) ** 2:.6g} J, more than the {stored:.6g} J the "
                             "loading law stores at maximum crush")
        w = np.sqrt(k_u / self.m)
        return dict(t_m=t_m, C=C, F_m=F_m, k_u=k_u, x_p=x_p, omega_u=w,
                    t_sep=t_m + np.pi / (2 * w), v_rebound=-(C - x_p) * w)

    # -- responses ---------------------------------------------------------------------------
    def default_time(self, v0, n=2001):
        """Impact through separation and on to 1.25 × the separation time."""
        s = self.switch(v0)
        end = 1.25 * s["t_sep"] if s["t_sep"] > s["t_m"] else 1.25 * s["t_m"]
        return np.linspace(0.0, end, n)

    def crash(self, v0, t=None):
        """Exact piecewise crash response at impact speed `v0` [m/s].

        Returns
        -------
        TwoPhaseResponse
        """
        v0 = positive_scalar("v0", v0)
        t = self.default_time(v0) if t is None else time_array(t)
        if t[0] < 0:
            raise ValueError(f"crash times must be >= 0, got t[0] = {t[0]}")
        return TwoPhaseResponse(self, v0, t)

    def evaluate(self, v0, t, switch=None):
        """Crush [m], velocity [m/s], acceleration [m/s²] at times t (exact, piecewise)."""
        s = self.switch(v0) if switch is None else switch
        t = np.asarray(t, dtype=float)
        x, v, a = (np.empty_like(t) for _ in range(3))
        load = t <= s["t_m"]
        if load.any():
            resp = self.loading.crash(v0, t=np.concatenate([[0.0], t[load]]) if t[load][0] > 0
                                      else t[load])
            off = 1 if t[load][0] > 0 else 0
            x[load], v[load], a[load] = (row[off:] for row in (resp.crush, resp.velocity,
                                                               resp.acceleration))
        if self.plastic:
            rest = ~load
            x[rest], v[rest], a[rest] = s["C"], 0.0, 0.0
            return x, v, a
        unl = (t > s["t_m"]) & (t <= s["t_sep"])
        tau = t[unl] - s["t_m"]
        amp, w = s["C"] - s["x_p"], s["omega_u"]
        x[unl] = s["x_p"] + amp * np.cos(w * tau)
        v[unl] = -amp * w * np.sin(w * tau)
        a[unl] = -amp * w * w * np.cos(w * tau)
        free = t > s["t_sep"]
        x[free] = s["x_p"] + s["v_rebound"] * (t[free] - s["t_sep"])
        v[free] = s["v_rebound"]
        a[free] = 0.0
        return x, v, a

    # -- as a python-control system -----------------------------------------------------------
    def nlsys(self, v0=None):
        """The two-phase model as a `control.NonlinearIOSystem`.

        Input: external force on the mass ``F`` [N] (toward the barrier
        positive); outputs ``crush`` [m], ``velocity`` [m/s],
        ``acceleration`` [m/s²]. States: the loading law's, then ``C``, the
        running maximum crush, from which the phase follows (loading while
        the crush grows at its maximum), so the system can be connected to
        other blocks (an occupant, a restraint) with `control.interconnect`.
        Reloading beyond C is not modelled: the unloading line continues.
        The unloading law is that of `switch` at impact speed `v0` (needed
        when `k_u` or `x_p` follow from force continuity).

        Examples
        --------
        >>> import numpy as np, control as ct, crashctl as cc
        >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
        >>> sys = car.nlsys(v0=15.0)
        >>> sys.ninputs, sys.noutputs, sys.nstates
        (1, 3, 3)
        """
        A, B, _, C, _ = self.loading._system
        n = A.shape[0]
        m = self.m
        crush_row = C[0]
        # unloading moves the crush through one state and freezes the others
        crush_index = int(np.argmax(np.abs(crush_row)))
        law = None
        if not self.plastic:
            if self.k_u is not None and self.x_p is not None:
                law = (self.k_u, self.x_p)
            elif v0 is None:
                raise ValueError("this unloading law follows from force continuity at the impact "
                                 "speed: give v0 to nlsys")
            else:
                sw = self.switch(v0)
                law = (sw["k_u"], sw["x_p"])

        def loading(z, cmax):
            x = float(crush_row @ z)
            return z[1] > 0 and x >= cmax - 1e-12 * max(abs(cmax), 1e-9)

        def unloading_force(z, cmax, F):
            x = float(crush_row @ z)
            if law is None:  # plastic: the structure holds the car at C against any push
                return F if (x >= cmax and F > 0) else 0.0
            return max(law[0] * (x - law[1]), 0.0)

        def update(t, state, u, params):
            z, cmax = state[:n], state[n]
            F = float(np.atleast_1d(u)[0])
            if loading(z, cmax):
                dz = A @ z + B[:, 0] * F
                return np.concatenate([dz, [max(float(crush_row @ dz), 0.0)]])
            dz = np.zeros(n)
            dz[crush_index] = z[1] / crush_row[crush_index]
            dz[1] = (F - unloading_force(z, cmax, F)) / m
            return np.concatenate([dz, [0.0]])

        def output(t, state, u, params):
            z, cmax = state[:n], state[n]
            F = float(np.atleast_1d(u)[0])
            if loading(z, cmax):
                acc = float(A[1] @ z) + F / m
            else:
                acc = (F - unloading_force(z, cmax, F)) / m
            return np.array([float(crush_row @ z), z[1], acc])

        return ct.nlsys(update, output, inputs=["F"], outputs=["crush", "velocity", "acceleration"],
                        states=[*self.loading.state_names, "C"], name=self.name)

    def initial_state(self, v0):
        """The `nlsys` state at impact: velocity v0, nothing deflected."""
        return np.concatenate([v0 * self.loading._system[2], [0.0]])


class TwoPhaseResponse(Kinematics):
    """Exact piecewise response of a `TwoPhase` model, with its metrics and energies."""

    def __init__(self, model, v0, t):
        s = model.switch(v0)
        x, v, a = model.evaluate(v0, t, switch=s)
        super().__init__(t, x, v, a, v0=v0, mass=model.m, title=f"Crash response of {model!r}",
                         sysname=model.name)
        self.model = model
        self.switch = s

    @cached_property
    def metrics(self):
        """Exact metrics: t_m and C from the loading law, separation and rebound in closed form."""
        import dataclasses

        m = Kinematics.metrics.func(self)
        s = self.switch
        load = self.model.loading.crash(self.v0).metrics
        e = abs(s["v_rebound"]) / self.v0
        peak_unl = s["k_u"] * (s["C"] - s["x_p"]) / self.model.m if not self.model.plastic else 0.0
        peak, t_peak = load.peak_deceleration, load.time_of_peak_deceleration
        if not np.isfinite(peak) or peak_unl > peak:
            peak, t_peak = peak_unl, s["t_m"]
        dv = self.v0 + abs(s["v_rebound"])
        return dataclasses.replace(
            m, max_crush=s["C"], time_of_max_crush=s["t_m"], separation_time=s["t_sep"],
            rebound_velocity=s["v_rebound"], restitution=e, delta_v=dv,
            peak_deceleration=peak, time_of_peak_deceleration=t_peak,
            mean_deceleration=dv / s["t_sep"] if s["t_sep"] > 0 else np.nan,
            energy_dissipated=(1 - e * e) * m.energy_absorbed)

    @property
    def initial_energy(self):
        return 0.5 * self.model.m * self.v0 ** 2

    @cached_property
    def _energies(self):
        s = self.switch
        t = self.time
        load = t <= s["t_m"]
        stored = np.zeros_like(t)
        dissipated = np.zeros_like(t)
        if load.any():
            tl = t[load] if t[load][0] == 0 else np.concatenate([[0.0], t[load]])
            off = 0 if t[load][0] == 0 else 1
            r = self.model.loading.crash(self.v0, t=tl)
            stored[load] = r.stored_energy[off:]
            dissipated[load] = r.dissipated_energy[off:]
        rest = ~load
        if rest.any():
            r_m = self.model.loading.crash(self.v0, t=np.array([0.0, s["t_m"]]))
            d_m = float(r_m.dissipated_energy[-1])
            if self.model.plastic:
                stored[rest] = 0.0
            else:
                x = self.crush[rest]
                stored[rest] = np.where(self.time[rest] <= s["t_sep"],
                                        0.5 * s["k_u"] * (x - s["x_p"]) ** 2, 0.0)
            # dampers up to t_m, plus the plastic work of the switch (the loading
            # springs' energy that the unloading spring does not take over)
            dissipated[rest] = d_m + self.plastic_work
        return stored, dissipated

    @cached_property
    def plastic_work(self):
        """Energy dissipated at the switch [J]: loading-spring energy not returned on unloading."""
        s = self.switch
        r_m = self.model.loading.crash(self.v0, t=np.array([0.0, s["t_m"]]))
        returned = 0.0 if self.model.plastic else 0.5 * s["k_u"] * (s["C"] - s["x_p"]) ** 2
        return float(r_m.stored_energy[-1]) - returned

    @property
    def kinetic_energy(self):
        return 0.5 * self.model.m * self.velocity ** 2

    @property
    def stored_energy(self):
        """Energy in the loading springs, then in the unloading spring until separation [J]."""
        return self._energies[0]

    @property
    def dissipated_energy(self):
        """Energy dissipated in the dampers, plus the plastic work at the switch [J]."""
        return self._energies[1]

    @property
    def returned_energy(self):
        """Energy given back by the unloading spring, ½ k_u (C − x_p)² = ½ m v′² [J]."""
        s = self.switch
        return 0.0 if self.model.plastic else 0.5 * s["k_u"] * (s["C"] - s["x_p"]) ** 2
