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

What unloads is the loading law's to say (`CrashModel.unloads`): a
single-mass structure unloads as a whole, the two-mass model's front
element unloads while its coupling stays linear. Everything that differs
between the two — the switch, the trajectory, metrics, energies, the
nonlinear system, and what a two-phase fit needs — is one strategy object
per loading law (`unloading_of`), chosen through `_UNLOADS`.
"""

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from .. import modal
from .._validation import positive_scalar, time_array
from ..kinematics import Kinematics
from ..errors import ModelError
from .base import ROLES, CrashModel, Parameter
from .registry import MODELS, TWO_PHASE_SUFFIX

__all__ = ["TwoPhase", "TwoPhaseResponse"]


def _resolve_law(k_u, x_p, crush, force, stored, what, elastic=False):
    """The unloading law (k_u, x_p) from the one(s) given and force continuity, validated.

    `crush` and `force` are the unloading element's deflection and force at
    the switch, `stored` the energy its loading spring holds there; `what`
    names that deflection in the messages. `elastic`: the law that continues
    the force and returns all of `stored` (see `TwoPhase.purely_elastic`).
    """
    if elastic:
        if not (force > 0 and stored > 0):
            raise ModelError(f"the force ({force:.6g} N) and stored energy ({stored:.6g} J) at "
                             f"{what} leave no elastic unloading")
        # ½ k_u (C − x_p)² = S and k_u (C − x_p) = F_m
        return force ** 2 / (2 * stored), max(crush - 2 * stored / force, 0.0)
    if x_p is not None and not x_p < crush:
        raise ModelError(f"x_p = {x_p:g} m must lie below {what} = {crush:.6g} m")
    if k_u is None:
        k_u = force / (crush - x_p)
        if not k_u > 0:
            raise ModelError(f"the force at maximum crush is {force:.6g} N: no positive "
                             "unloading stiffness continues it")
    elif x_p is None:
        x_p = crush - force / k_u
        if x_p < 0:
            raise ModelError(f"k_u = {k_u:g} N/m continues the force {force:.6g} N at maximum "
                             f"crush only with x_p = {x_p:.4g} m < 0; give a stiffer k_u "
                             f"(>= {force / crush:.6g} N/m) or x_p")
    if 0.5 * k_u * (crush - x_p) ** 2 > stored * (1 + 1e-9):
        raise ModelError(f"k_u = {k_u:.6g} N/m about x_p = {x_p:.6g} m would return "
                         f"{0.5 * k_u * (crush - x_p) ** 2:.6g} J, more than the {stored:.6g} J "
                         "the loading law stores at maximum crush")
    return k_u, x_p


@dataclass(frozen=True)
class TwoPhase:
    """A loading law followed by elastic unloading about a permanent crush.

    Parameters
    ----------
    loading : CrashModel or model class
        Any crashctl model; a model class makes a template, the family a fit
        identifies (``cc.fit(cc.TwoPhase(cc.Kelvin), test)``). What unloads
        is the loading law's (`CrashModel.unloads`): a single-mass structure
        unloads as a whole; for `TwoMass` the loading ends when the passenger
        compartment m2 stops, then the front element k1 ∥ c1 unloads,
        F1 = k_u (x1 − x_p), with x_p the front's permanent crush, while the
        coupling k2 ∥ c2 stays linear; separation when F1 reaches zero.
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
    >>> cc.TwoPhase(cc.Kelvin).name
    'kelvin+unloading'
    """

    loading: CrashModel
    k_u: float | None = None
    x_p: float | None = None
    plastic: bool = False
    elastic: bool = False

    def __post_init__(self):
        if self.is_template:
            if self.k_u is not None or self.x_p is not None or self.plastic or self.elastic:
                raise ModelError(f"TwoPhase({self.loading.__name__}) is a model family to fit; "
                                 "an unloading law needs a loading model with its parameters")
            return
        if not isinstance(self.loading, CrashModel):
            raise TypeError(f"loading must be a crashctl model or model class, "
                            f"got {type(self.loading).__name__}")
        self._unloading.validate(self)
        if self.elastic and (self.plastic or self.k_u is not None or self.x_p is not None):
            raise ModelError("purely elastic unloading sets k_u and x_p itself; give neither, "
                             "and not plastic")
        if self.plastic or self.elastic:
            return
        if self.k_u is None and self.x_p is None:
            raise ModelError("give k_u (N/m) or x_p (m), or both; the one left out follows "
                             "from force continuity at maximum crush")
        if self.k_u is not None:
            object.__setattr__(self, "k_u", positive_scalar("k_u", self.k_u))
        if self.x_p is not None:
            if isinstance(self.x_p, bool) or not np.isfinite(float(self.x_p)) or float(self.x_p) < 0:
                raise ModelError(f"x_p must be a finite crush >= 0 m, got {self.x_p!r}")
            object.__setattr__(self, "x_p", float(self.x_p))

    @classmethod
    def purely_plastic(cls, loading):
        """No unloading: the car stays at its maximum crush (e = 0).

        Parameters
        ----------
        loading : CrashModel
            A loading law whose structure unloads as a whole (single-mass).
        """
        return cls(loading, plastic=True)

    @classmethod
    def purely_elastic(cls, loading):
        """Unloading that returns all the energy the loading law's springs hold at maximum crush.

        The unloading line continues the force F_m at maximum crush and gives
        back the stored energy S: k_u = F_m² / (2 S), x_p = C − 2 S / F_m. For
        a loading law whose force at maximum crush is all spring (spring-mass,
        Kelvin: the velocity is zero there) that is x_p = 0 and the secant
        F_m / C, so a spring-mass loading law keeps e = 1; where a damper has
        stroked (Maxwell, the hybrids, Burgers) the stroke stays as the
        permanent crush, and the rebound carries exactly the stored energy.

        Parameters
        ----------
        loading : CrashModel
            The loading law.

        Examples
        --------
        >>> import crashctl as cc
        >>> car = cc.TwoPhase.purely_elastic(cc.Maxwell(k=1e6, c=6e4, m=1500.0))
        >>> r = car.crash(15.0)
        >>> t_m = r.metrics.time_of_max_crush
        >>> stored = car.loading.crash(15.0, t=[0.0, t_m]).stored_energy[-1]
        >>> bool(abs(r.returned_energy - stored) < 1e-6 * stored)
        True
        """
        return cls(loading, elastic=True)

    @property
    def is_template(self):
        """Whether this names a family to fit (a loading-law class) rather than a model."""
        return isinstance(self.loading, type) and issubclass(self.loading, CrashModel)

    @property
    def name(self):
        return f"{self.loading.name}{TWO_PHASE_SUFFIX}"

    @cached_property
    def _unloading(self):
        """How the loading law unloads: the strategy every phase-dependent step delegates to."""
        return unloading_of(self.loading)

    def replace(self, **changes):
        """A new, validated two-phase model with some parameters changed.

        ``k_u``, ``x_p`` change the unloading law; any other name changes the
        loading law (``replace(m=...)`` puts the structure into a heavier or
        lighter car and keeps the unloading law).

        Parameters
        ----------
        **changes : float
            New values by name (SI units).

        Examples
        --------
        >>> import crashctl as cc
        >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
        >>> car.replace(m=1800.0).loading.m
        1800.0
        """
        if self.is_template and changes:
            raise ModelError(f"{self!r} is a model family to fit; it has no parameters to change")
        own = {k: changes.pop(k) for k in ("k_u", "x_p") if k in changes}
        loading = self.loading.replace(**changes) if changes else self.loading
        return dataclasses.replace(self, loading=loading, **own)

    @property
    def m(self):
        """The moving mass [kg] (for a two-mass loading law, m1 + m2)."""
        return self.loading.total_mass

    @property
    def total_mass(self):
        return self.loading.total_mass

    def to_json(self, indent=2):
        """The two-phase model as JSON (`crashctl.load_model` reads it).

        Parameters
        ----------
        indent : int or None, optional
            Indentation of the JSON text.

        Returns
        -------
        str
        """
        from .serialize import to_json

        return to_json(self, indent=indent)

    def parameter_specs(self):
        """The loading law's declared parameters, then the unloading law's ``k_u``, ``x_p``."""
        return (*self.loading.parameter_specs(),
                Parameter("k_u", "stiffness", ROLES["stiffness"], "the unloading stiffness"),
                Parameter("x_p", "other", "m", "the permanent crush", lower=0.0))

    @property
    def parameters(self):
        """Loading-law parameters and the unloading law's (None where continuity sets it)."""
        out = dict(self.loading.parameters)
        out.update(k_u=self.k_u, x_p=self.x_p)
        return out

    def __repr__(self):
        if self.is_template:
            return f"TwoPhase({self.loading.__name__})"
        law = "plastic" if self.plastic else "elastic" if self.elastic else ", ".join(
            f"{k}={v:.6g}" for k, v in (("k_u", self.k_u), ("x_p", self.x_p)) if v is not None)
        return f"TwoPhase({self.loading!r}, {law})"

    # -- the switch ------------------------------------------------------------------------
    def switch(self, v0):
        """State at maximum crush and the unloading law at impact speed `v0` [m/s].

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].

        Returns
        -------
        dict
            ``t_m`` [s], ``C`` [m], ``F_m`` [N] (loading force at t_m), ``k_u``
            [N/m], ``x_p`` [m], ``t_sep`` [s], ``v_rebound`` [m/s], and what
            the unloading needs besides (``omega_u`` [rad/s] for a structure
            unloading as a whole, the states for an unloading front).
        """
        return self._unloading.switch(self, positive_scalar("v0", v0))

    def _law_at(self, v0):
        """The unloading law (k_u, x_p) at impact speed `v0`, or None if purely plastic."""
        if self.plastic:
            return None
        if self.k_u is not None and self.x_p is not None:
            return self.k_u, self.x_p
        if v0 is None:
            raise ModelError("this unloading law follows from force continuity at the impact "
                             "speed: give v0 to nlsys")
        sw = self.switch(v0)
        return sw["k_u"], sw["x_p"]

    # -- responses ---------------------------------------------------------------------------
    def default_time(self, v0, n=2001):
        """Impact through separation and on to 1.25 × the separation time.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        n : int, optional
            Number of samples.
        """
        s = self.switch(v0)
        end = 1.25 * s["t_sep"] if s["t_sep"] > s["t_m"] else 1.25 * s["t_m"]
        return np.linspace(0.0, end, n)

    def crash(self, v0, t=None):
        """Exact piecewise crash response at impact speed `v0` [m/s].

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        t : array_like, optional
            Times [s], increasing, ``t >= 0``. Default: `default_time`.

        Returns
        -------
        TwoPhaseResponse
        """
        if self.is_template:
            raise ModelError(f"{self!r} has no parameters to simulate; fit it or give a loading model")
        v0 = positive_scalar("v0", v0)
        t = self.default_time(v0) if t is None else time_array(t)
        if t[0] < 0:
            raise ModelError(f"crash times must be >= 0, got t[0] = {t[0]}")
        return TwoPhaseResponse(self, v0, t)

    def evaluate(self, v0, t, switch=None):
        """Crush [m], velocity [m/s], acceleration [m/s²] at times t (exact, piecewise).

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        t : array_like
            Times [s], ``t >= 0``.
        switch : dict, optional
            The `switch` at `v0`, when already at hand.

        Examples
        --------
        >>> import crashctl as cc
        >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), x_p=0.3)
        >>> x, v, a = car.evaluate(15.0, [car.switch(15.0)["t_sep"]])
        >>> round(float(x[0]), 6)
        0.3
        """
        s = self.switch(v0) if switch is None else switch
        return self._unloading.trajectory(self, v0, np.asarray(t, dtype=float), s)[:3]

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
        when `k_u` or `x_p` follow from force continuity). For a two-mass
        loading law the input force acts on m2 and the outputs are m2's.

        Parameters
        ----------
        v0 : float, optional
            Impact speed [m/s] at which force continuity sets the unloading law.

        Examples
        --------
        >>> import numpy as np, control as ct, crashctl as cc
        >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6)
        >>> sys = car.nlsys(v0=15.0)
        >>> sys.ninputs, sys.noutputs, sys.nstates
        (1, 3, 3)
        """
        return self._unloading.nlsys(self, v0)

    def initial_state(self, v0):
        """The `nlsys` state at impact: velocity v0, nothing deflected.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        """
        if not self.loading.linear:
            return np.array([0.0, float(v0), 0.0])
        return np.concatenate([v0 * self.loading._system[2], [0.0]])


class TwoPhaseResponse(Kinematics):
    """Exact piecewise response of a `TwoPhase` model, with its metrics and energies."""

    def __init__(self, model, v0, t):
        s = model.switch(v0)
        x, v, a, extra, self._Z = model._unloading.trajectory(model, v0, np.asarray(t, float), s)
        super().__init__(t, x, v, a, v0=v0, mass=model.m, extra=extra,
                         title=f"Crash response of {model!r}", sysname=model.name)
        self.model = model
        self.switch = s

    @cached_property
    def metrics(self):
        """Exact metrics: t_m and C from the loading law, separation and rebound in closed form."""
        return self.model._unloading.metrics(self, Kinematics.metrics.func(self))

    @property
    def initial_energy(self):
        return 0.5 * self.model.m * self.v0 ** 2

    @property
    def barrier_force(self):
        """The force between the structure and the barrier [N], compression positive.

        A single-mass loading law: m·(−a) (its junctions are massless); a
        two-mass one: the front element's, k1 x1 + c1 x1' while loading,
        k_u (x1 − x_p) while unloading; zero after separation.

        Examples
        --------
        >>> import crashctl as cc
        >>> r = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6).crash(15.0)
        >>> round(float(r.barrier_force[0]))      # the damper's c·v0 at impact
        375000
        """
        return self.model._unloading.barrier_force(self)

    @cached_property
    def _energies(self):
        return self.model._unloading.energies(self)

    @cached_property
    def plastic_work(self):
        """Energy dissipated at the switch [J]: loading-spring energy not returned on unloading."""
        return self.model._unloading.plastic_work(self)

    @property
    def kinetic_energy(self):
        return self.model._unloading.kinetic_energy(self)

    @property
    def stored_energy(self):
        """Energy in the loading springs, then in the unloading spring until separation [J]."""
        return self._energies[0]

    @property
    def dissipated_energy(self):
        """Energy dissipated in the dampers, plus the plastic work at the switch [J]."""
        return self._energies[1]

    def columns(self):
        """The samples as named columns with their units, then the energies [J].

        `Kinematics.columns` (time, crush, velocity, acceleration and any
        further outputs), then the kinetic, stored and dissipated energy
        (the plastic work at the switch included); ``to_pandas`` makes a
        DataFrame of them.

        Returns
        -------
        dict of str to ndarray

        Examples
        --------
        >>> import crashctl as cc
        >>> r = cc.TwoPhase(cc.Kelvin(k=4e5, c=2.5e4, m=1500.0), k_u=2e6).crash(15.0)
        >>> list(r.columns())[4:]
        ['kinetic energy [J]', 'stored energy [J]', 'dissipated energy [J]']
        """
        out = super().columns()
        out["kinetic energy [J]"] = self.kinetic_energy
        out["stored energy [J]"] = self.stored_energy
        out["dissipated energy [J]"] = self.dissipated_energy
        return out

    @property
    def returned_energy(self):
        """Energy given back by the unloading spring, ½ k_u (C − x_p)² = ½ m v′² [J].

        For a two-mass loading law ½ k_u (x1 − x_p)² at the switch, part of
        which stays in the masses' relative motion after separation.
        """
        return self.model._unloading.returned_energy(self)


# ---------------------------------------------------------------------------
# what unloads: the strategies a two-phase model and its fit delegate to

class _Unloading:
    """How a loading law unloads (the protocol of the strategies below).

    `TwoPhase` and its response ask it for everything that differs between
    what unloads — the switch, the piecewise trajectory, metrics, energies,
    the nonlinear system — and `crashctl.fitting.fit_two_phase` for the
    state at maximum crush (`loaded`) and the response to a trial unloading
    law (`unloading`).
    """

    #: permanent sets x_p, as fractions of the unloading element's deflection
    #: at maximum crush, a two-phase fit starts its search from
    set_starts = ()

    def __init__(self, law):
        self.law = law

    def validate(self, model):
        """Raise if the unloading law `model` asks for is not defined for this loading law."""

    def loaded(self, v0):
        """The state at maximum crush at impact speed `v0`.

        A dict with ``t_m`` [s], ``C`` [m] (the measured crush), the unloading
        element's ``deflection`` [m] and force ``F_m`` [N] there, and the
        energy ``stored`` [J] its loading springs hold.
        """
        raise NotImplementedError

    def unloading(self, loaded, tau, k_u, x_p):
        """Measured crush and velocity at times `tau` after maximum crush (held before it).

        Raises `ModelError` for a law under which contact never ends.
        """
        raise NotImplementedError

    def barrier_force(self, response):
        """The force between the structure and the barrier [N] over the response's time.

        A single-mass structure's junctions are massless: the force on the
        barrier is the force on the car, m·(−a), zero after separation.
        """
        return -response.model.m * response.acceleration


class _WholeStructure(_Unloading):
    """A single-mass loading law: the structure unloads as a whole.

    From x = C, v = 0 the car follows m x'' = −k_u (x − x_p) until x = x_p,
    then moves freely at v′ = −(C − x_p) √(k_u/m): all in closed form.
    """

    set_starts = (0.5, 0.8, 0.95)

    def loaded(self, v0):
        law = self.law
        met = law.crash(v0).metrics
        t_m, C = met.time_of_max_crush, met.max_crush
        if not np.isfinite(t_m):
            raise ModelError(f"{law!r} never stops at v0 = {v0:g} m/s: there is no "
                             "maximum crush to unload from")
        resp = law.crash(v0, t=np.array([0.0, t_m]))
        F_m = -law.total_mass * float(resp._exact(t_m, 2)[0])
        return dict(t_m=t_m, C=C, deflection=C, F_m=F_m, stored=float(resp.stored_energy[-1]))

    def switch(self, model, v0):
        s = self.loaded(v0)
        t_m, C, F_m = s["t_m"], s["C"], s["F_m"]
        if model.plastic:
            return dict(t_m=t_m, C=C, F_m=F_m, k_u=np.inf, x_p=C, omega_u=np.inf, t_sep=t_m,
                        v_rebound=0.0)
        k_u, x_p = _resolve_law(model.k_u, model.x_p, C, F_m, s["stored"],
                                f"the maximum crush C of the loading law at v0 = {v0:g} m/s",
                                elastic=model.elastic)
        w = np.sqrt(k_u / model.m)
        return dict(t_m=t_m, C=C, F_m=F_m, k_u=k_u, x_p=x_p, omega_u=w,
                    t_sep=t_m + np.pi / (2 * w), v_rebound=-(C - x_p) * w)

    def unloading(self, loaded, tau, k_u, x_p):
        # the closed form of `trajectory`, from the loading law's own t_m
        C = loaded["C"]
        w = np.sqrt(k_u / self.law.total_mass)
        amp = C - x_p
        phase = np.clip(w * tau, 0.0, np.pi / 2)
        beyond = np.maximum(w * tau - np.pi / 2, 0.0) / w
        x = np.where(tau <= 0, C, x_p + amp * np.cos(phase) - amp * w * beyond)
        v = np.where(tau <= 0, 0.0, -amp * w * np.sin(phase))
        return x, v

    def trajectory(self, model, v0, t, s):
        """Crush, velocity, acceleration, extra outputs (None) and states (None) at times t."""
        x, v, a = (np.empty_like(t) for _ in range(3))
        load = t <= s["t_m"]
        if load.any():
            resp = self.law.crash(v0, t=np.concatenate([[0.0], t[load]]) if t[load][0] > 0
                                  else t[load])
            off = 1 if t[load][0] > 0 else 0
            x[load], v[load], a[load] = (row[off:] for row in (resp.crush, resp.velocity,
                                                               resp.acceleration))
        if model.plastic:
            rest = ~load
            x[rest], v[rest], a[rest] = s["C"], 0.0, 0.0
            return x, v, a, None, None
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
        return x, v, a, None, None

    def metrics(self, response, m):
        s = response.switch
        model = response.model
        load = self.law.crash(response.v0).metrics
        e = abs(s["v_rebound"]) / response.v0
        peak_unl = s["k_u"] * (s["C"] - s["x_p"]) / model.m if not model.plastic else 0.0
        peak, t_peak = load.peak_deceleration, load.time_of_peak_deceleration
        if not np.isfinite(peak) or peak_unl > peak:
            peak, t_peak = peak_unl, s["t_m"]
        dv = response.v0 + abs(s["v_rebound"])
        return dataclasses.replace(
            m, max_crush=s["C"], time_of_max_crush=s["t_m"], separation_time=s["t_sep"],
            rebound_velocity=s["v_rebound"], restitution=e, delta_v=dv,
            peak_deceleration=peak, time_of_peak_deceleration=t_peak,
            mean_deceleration=dv / s["t_sep"] if s["t_sep"] > 0 else np.nan,
            energy_dissipated=(1 - e * e) * m.energy_absorbed)

    def energies(self, response):
        s = response.switch
        t = response.time
        load = t <= s["t_m"]
        stored = np.zeros_like(t)
        dissipated = np.zeros_like(t)
        if load.any():
            tl = t[load] if t[load][0] == 0 else np.concatenate([[0.0], t[load]])
            off = 0 if t[load][0] == 0 else 1
            r = self.law.crash(response.v0, t=tl)
            stored[load] = r.stored_energy[off:]
            dissipated[load] = r.dissipated_energy[off:]
        rest = ~load
        if rest.any():
            r_m = self.law.crash(response.v0, t=np.array([0.0, s["t_m"]]))
            d_m = float(r_m.dissipated_energy[-1])
            if response.model.plastic:
                stored[rest] = 0.0
            else:
                x = response.crush[rest]
                stored[rest] = np.where(t[rest] <= s["t_sep"],
                                        0.5 * s["k_u"] * (x - s["x_p"]) ** 2, 0.0)
            # dampers up to t_m, plus the plastic work of the switch (the loading
            # springs' energy that the unloading spring does not take over)
            dissipated[rest] = d_m + response.plastic_work
        return stored, dissipated

    def plastic_work(self, response):
        s = response.switch
        r_m = self.law.crash(response.v0, t=np.array([0.0, s["t_m"]]))
        return float(r_m.stored_energy[-1]) - self.returned_energy(response)

    def kinetic_energy(self, response):
        return 0.5 * response.model.m * response.velocity ** 2

    def returned_energy(self, response):
        s = response.switch
        return 0.0 if response.model.plastic else 0.5 * s["k_u"] * (s["C"] - s["x_p"]) ** 2

    def nlsys(self, model, v0):
        A, B, _, C, _ = self.law._system
        n = A.shape[0]
        m = model.m
        crush_row = C[0]
        # unloading moves the crush through one state and freezes the others
        crush_index = int(np.argmax(np.abs(crush_row)))
        law = model._law_at(v0)

        def loading(z, cmax):
            x = float(crush_row @ z)
            return z[1] > 0 and x >= cmax - 1e-6 * abs(cmax) - 1e-9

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
                        states=[*self.law.state_names, "C"], name=model.name)


class _FrontElement(_Unloading):
    """A two-mass loading law whose front element unloads; the coupling stays linear.

    Loading: the linear two-mass model until the passenger compartment m2
    first stops (its maximum crush, the one compared with a test). Then the
    front element k1 ∥ c1 unloads elastically, F1 = k_u (x1 − x_p), while the
    coupling k2 ∥ c2 between the masses stays as it was; contact ends when
    F1 reaches zero (x1 = x_p); then both masses fly free, still coupled. The
    unloading phase is linear about the equilibrium x1 = x2 = x_p, the free
    phase linear, so both come from the modal kernel exactly.
    """

    # each trial law costs a search for its separation: one permanent set to start from
    set_starts = (0.8,)

    def __init__(self, law):
        super().__init__(law)
        self.A, _, self.z1, _, _ = law._system
        self.M = law.m1 + law.m2

    def validate(self, model):
        if model.plastic:
            raise ModelError("purely plastic unloading is defined for single-mass loading "
                             "laws; give a two-mass loading law k_u or x_p")

    def unloading_matrix(self, k_u):
        tm = self.law
        A = self.A.copy()
        A[1, 0] = -(k_u + tm.k2) / tm.m1
        A[1, 1] = -tm.c2 / tm.m1
        return A

    @cached_property
    def free_matrix(self):
        """The state matrix after separation: the coupling alone."""
        return self.unloading_matrix(0.0)

    def states(self, A, z0, t):
        return modal.modal_response(A, z0, np.eye(4), np.atleast_1d(np.asarray(t, float)))

    def loaded(self, v0):
        tm = self.law
        met = tm.crash(v0).metrics
        t_m, C = met.time_of_max_crush, met.max_crush
        if not np.isfinite(t_m):
            raise ModelError(f"{tm!r} never stops at v0 = {v0:g} m/s: there is no maximum crush "
                             "to unload from")
        z_m = self.states(self.A, v0 * self.z1, [t_m])[:, 0]
        x1m, v1m = z_m[0], z_m[1]
        return dict(t_m=t_m, C=C, deflection=x1m, F_m=tm.k1 * x1m + tm.c1 * v1m,
                    stored=0.5 * tm.k1 * x1m ** 2, z_m=z_m)

    def switch(self, model, v0):
        tm = self.law
        s = self.loaded(v0)
        t_m, C, z_m, x1m, F_m, stored = (s[k] for k in ("t_m", "C", "z_m", "deflection", "F_m",
                                                         "stored"))
        k_u, x_p = _resolve_law(model.k_u, model.x_p, x1m, F_m, stored,
                                f"the front crush x1 at the maximum crush of m2 (v0 = {v0:g} m/s)",
                                elastic=model.elastic)
        A_u, off, tau_s, z_s = self.unloading_law(z_m, k_u, x_p)
        t_sep = t_m + tau_s
        v_reb = (tm.m1 * z_s[1] + tm.m2 * z_s[3]) / self.M
        return dict(t_m=t_m, C=C, F_m=F_m, k_u=k_u, x_p=x_p, t_sep=t_sep, v_rebound=v_reb,
                    z_m=z_m, z_s=z_s, x1m=x1m, stored_front=stored, A_u=A_u, offset=off)

    def _separation(self, A_u, y_m, k_u):
        """Time after t_m at which x1 first returns to x_p (y1 = 0), exactly."""
        p = modal.eigenvalues(A_u)
        R, clustered = modal._expansion_residues(A_u[None], np.asarray(y_m, float)[None],
                                                 np.eye(4)[None, :1], p[None])
        if clustered[0]:
            def y1(tau):
                return self.states(A_u, y_m, np.atleast_1d(tau))[0]
        else:
            # the residue expansion of x1 - x_p, evaluated without the kernel's overhead
            R = R[0, 0]

            def y1(tau):
                return (R * np.exp(np.multiply.outer(np.atleast_1d(tau), p))).real.sum(axis=-1)
        horizon = 2 * np.pi / np.abs(p).max()
        limit = 60.0 / np.abs(p[np.abs(p) > 0]).min()
        while True:
            tau = np.linspace(0.0, horizon, 401)
            y = y1(tau)
            hit = np.flatnonzero((y[:-1] > 0) & (y[1:] <= 0))
            if hit.size:
                lo, hi = tau[hit[0]], tau[hit[0] + 1]
                break
            if horizon >= limit:
                raise ModelError("the front never returns to its permanent crush x_p: no "
                                 "separation (the coupling holds the car against the barrier)")
            horizon *= 2
        for _ in range(60):  # bisection: the first crossing of one grid step, to 2^-60 of it
            mid = 0.5 * (lo + hi)
            if y1(mid)[0] > 0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def unloading_law(self, z_m, k_u, x_p):
        """Unloading matrix, offset, separation time after t_m and state there."""
        A_u = self.unloading_matrix(k_u)
        off = np.array([x_p, 0.0, x_p, 0.0])
        tau_s = self._separation(A_u, z_m - off, k_u)
        z_s = self.states(A_u, z_m - off, [tau_s])[:, 0] + off
        return A_u, off, tau_s, z_s

    def unloading(self, loaded, tau, k_u, x_p):
        z_m = loaded["z_m"]
        A_u, off, tau_s, z_s = self.unloading_law(z_m, k_u, x_p)
        Z = np.empty((4, tau.size))
        unl, free = (tau >= 0) & (tau <= tau_s), tau > tau_s
        Z[:, tau < 0] = z_m[:, None]
        Z[:, unl] = self.states(A_u, z_m - off, tau[unl]) + off[:, None]
        Z[:, free] = self.states(self.free_matrix, z_s, tau[free] - tau_s)
        return Z[2], Z[3]

    def barrier_force(self, response):
        """The front element's force on the barrier [N]: k1 x1 + c1 x1' while loading,
        k_u (x1 − x_p) while unloading, zero after separation."""
        s, law, t = response.switch, self.law, response.time
        x1, v1 = response.output("x1"), response.output("v1")
        return np.where(t <= s["t_m"], law.k1 * x1 + law.c1 * v1,
                        np.where(t <= s["t_sep"], s["k_u"] * (x1 - s["x_p"]), 0.0))

    def trajectory(self, model, v0, t, s):
        """Crush, velocity, acceleration of m2, the extra outputs and the states at times t."""
        Z = np.empty((4, t.size))
        acc = np.empty((2, t.size))
        phases = [(t <= s["t_m"], self.A, v0 * self.z1, 0.0, np.zeros(4)),
                  ((t > s["t_m"]) & (t <= s["t_sep"]), s["A_u"], s["z_m"] - s["offset"],
                   s["t_m"], s["offset"]),
                  (t > s["t_sep"], self.free_matrix, s["z_s"], s["t_sep"], np.zeros(4))]
        for mask, A, y0, t0, off in phases:
            if mask.any():
                Y = self.states(A, y0, t[mask] - t0)
                Z[:, mask] = Y + off[:, None]
                dY = A @ Y
                acc[:, mask] = dY[[1, 3]]
        extra = {"x1": Z[0], "v1": Z[1], "a1": acc[0], "relative_crush": Z[2] - Z[0]}
        return Z[2], Z[3], acc[1], extra, Z

    def metrics(self, response, m):
        from ..metrics import _peak

        s = response.switch
        e = abs(s["v_rebound"]) / response.v0
        contact = response.time <= s["t_sep"]
        peak, t_peak = _peak(response.time[contact], response.acceleration[contact])
        dv = response.v0 + abs(s["v_rebound"])
        return dataclasses.replace(
            m, max_crush=s["C"], time_of_max_crush=s["t_m"], separation_time=s["t_sep"],
            rebound_velocity=s["v_rebound"], restitution=e, delta_v=dv,
            peak_deceleration=peak, time_of_peak_deceleration=t_peak,
            mean_deceleration=dv / s["t_sep"], energy_dissipated=(1 - e * e) * m.energy_absorbed)

    def energies(self, response):
        """Stored and dissipated energy histories [J] over the three phases."""
        tm = self.law
        s, t, Z, v0 = response.switch, response.time, response._Z, response.v0
        stored = np.empty(t.size)
        dissipated = np.empty(t.size)
        Q1 = tm.c1 * np.outer([0, 1.0, 0, 0], [0, 1.0, 0, 0])
        Q2 = tm.c2 * np.outer([0, -1.0, 0, 1.0], [0, -1.0, 0, 1.0])
        coupling = 0.5 * tm.k2 * (Z[2] - Z[0]) ** 2
        load = t <= s["t_m"]
        unl = (t > s["t_m"]) & (t <= s["t_sep"])
        free = t > s["t_sep"]
        z0 = v0 * self.z1

        def integral(A, y0, Q, tau, Y):
            return modal.quadratic_integral(A, y0, Q, tau, Y) if tau.size else np.zeros(0)

        if load.any():
            stored[load] = 0.5 * tm.k1 * Z[0, load] ** 2 + coupling[load]
            dissipated[load] = integral(self.A, z0, Q1 + Q2, t[load], Z[:, load])
        grid_m = np.array([s["t_m"]])
        d_m = float(integral(self.A, z0, Q1 + Q2, grid_m, self.states(self.A, z0, grid_m))[0])
        plastic = s["stored_front"] - 0.5 * s["k_u"] * (s["x1m"] - s["x_p"]) ** 2
        y_m = s["z_m"] - s["offset"]
        if unl.any():
            tau = t[unl] - s["t_m"]
            Y = Z[:, unl] - s["offset"][:, None]
            stored[unl] = 0.5 * s["k_u"] * (Z[0, unl] - s["x_p"]) ** 2 + coupling[unl]
            dissipated[unl] = d_m + plastic + integral(s["A_u"], y_m, Q2, tau, Y)
        if free.any():
            tau_s = np.array([s["t_sep"] - s["t_m"]])
            d_s = d_m + plastic + float(integral(s["A_u"], y_m, Q2, tau_s,
                                                 self.states(s["A_u"], y_m, tau_s))[0])
            stored[free] = coupling[free]
            dissipated[free] = d_s + integral(self.free_matrix, s["z_s"], Q2,
                                              t[free] - s["t_sep"], Z[:, free])
        return stored, dissipated

    def plastic_work(self, response):
        s = response.switch
        return float(s["stored_front"] - 0.5 * s["k_u"] * (s["x1m"] - s["x_p"]) ** 2)

    def kinetic_energy(self, response):
        tm = self.law
        return 0.5 * (tm.m1 * response.output("v1") ** 2 + tm.m2 * response.velocity ** 2)

    def returned_energy(self, response):
        s = response.switch
        return 0.5 * s["k_u"] * (s["x1m"] - s["x_p"]) ** 2

    def nlsys(self, model, v0):
        tm = self.law
        A, B, _, _, _ = tm._system
        k_u, x_p = model._law_at(v0)
        A_u = self.free_matrix  # the coupling alone; the front's force is added while in contact

        def loading(z, cmax):
            return z[3] > 0 and z[2] >= cmax - 1e-12 * max(abs(cmax), 1e-9)

        def derivative(z, cmax, F):
            if loading(z, cmax):
                return A @ z + B[:, 1] * F
            dz = A_u @ z + B[:, 1] * F
            dz[1] -= max(k_u * (z[0] - x_p), 0.0) / tm.m1  # the unloading front, in contact
            return dz

        def update(t, state, u, params):
            z, cmax = state[:4], state[4]
            dz = derivative(z, cmax, float(np.atleast_1d(u)[0]))
            return np.concatenate([dz, [max(dz[2], 0.0) if loading(z, cmax) else 0.0]])

        def output(t, state, u, params):
            z, cmax = state[:4], state[4]
            dz = derivative(z, cmax, float(np.atleast_1d(u)[0]))
            return np.array([z[2], z[3], dz[3]])

        return ct.nlsys(update, output, inputs=["F"], outputs=["crush", "velocity", "acceleration"],
                        states=[*tm.state_names, "C"], name=model.name)


class _NonlinearStructure(_WholeStructure):
    """A nonlinear single-mass loading law (`crashctl.models.nonlinear`) unloading as a whole.

    The loading phase is the law's own response up to its maximum crush,
    where the velocity is zero, so the force there is the spring's,
    F_m = F_s(C), and the energy stored its work, S = ∫0^C F_s dx; the
    unloading is the same closed form as for a linear law.
    """

    def loaded(self, v0):
        law = self.law
        ev = law.events(v0)
        C = ev["max_crush"]
        return dict(t_m=ev["time_of_max_crush"], C=C, deflection=C,
                    F_m=float(law.spring_force(C)), stored=float(law.spring_energy(C)))

    def metrics(self, response, m):
        # the loading law's peak up to its maximum crush, not that of its own rebound
        s = response.switch
        ev = self.law.events(response.v0)
        peak, t_peak = ev["peak_loading_deceleration"], ev["time_of_peak_loading_deceleration"]
        out = super().metrics(response, m)
        peak_unl = 0.0 if response.model.plastic else s["k_u"] * (s["C"] - s["x_p"]) / \
            response.model.m
        if peak_unl > peak:
            peak, t_peak = peak_unl, s["t_m"]
        return dataclasses.replace(out, peak_deceleration=peak, time_of_peak_deceleration=t_peak)

    def nlsys(self, model, v0):
        law = self.law
        m = model.m
        unl = model._law_at(v0)

        def growing(x, v, cmax):
            # x and C integrate the same velocity while loading, so they agree to
            # round-off; the band must still exceed the finite-difference steps of
            # an implicit solver's Jacobian (some 1e-8 of the state), or a perturbed
            # C > x switches the phase inside the Jacobian and the Newton iteration
            # stalls with C frozen near 0
            return v > 0 and x >= cmax - 1e-6 * abs(cmax) - 1e-9

        def force(z, F):
            x, v, cmax = z
            if growing(x, v, cmax):
                return max(float(law.contact_force(x, v)), 0.0) if x >= 0 else 0.0
            if unl is None:  # plastic: the structure holds the car at C against any push
                return F if (x >= cmax and F > 0) else 0.0
            return max(unl[0] * (x - unl[1]), 0.0)

        def update(t, z, u, params):
            F = float(np.atleast_1d(u)[0])
            a = (F - force(z, F)) / m
            return np.array([z[1], a, z[1] if growing(*z) else 0.0])

        def output(t, z, u, params):
            F = float(np.atleast_1d(u)[0])
            return np.array([z[0], z[1], (F - force(z, F)) / m])

        return ct.nlsys(update, output, inputs=["F"], outputs=["crush", "velocity", "acceleration"],
                        states=[*law.state_names, "C"], name=model.name)


#: what unloads (`CrashModel.unloads`) -> the strategy of a two-phase model of it
_UNLOADS = {"structure": _WholeStructure, "front": _FrontElement}


def unloading_of(law):
    """How the loading law `law` (a model) unloads: the strategy for its two-phase model.

    Parameters
    ----------
    law : CrashModel
        The loading law; its ``unloads`` picks the strategy.

    Examples
    --------
    >>> import crashctl as cc
    >>> from crashctl.models.twophase import unloading_of
    >>> s = unloading_of(cc.Kelvin(k=4e5, c=2e4, m=1500.0)).loaded(15.0)
    >>> round(s["C"], 4) == round(s["deflection"], 4)
    True
    """
    if not getattr(law, "linear", True):
        return _NonlinearStructure(law)
    try:
        strategy = _UNLOADS[law.unloads]
    except KeyError:
        raise ModelError(f"{type(law).__name__} unloads {law.unloads!r}; a two-phase model "
                         f"unloads one of {', '.join(_UNLOADS)}") from None
    return strategy(law)


# "kelvin+unloading" names TwoPhase(Kelvin)
MODELS.register_composite(TWO_PHASE_SUFFIX, TwoPhase)
