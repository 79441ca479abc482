"""The exact crash response of a linear model: kinematics, metrics, energies."""

import dataclasses
from functools import cached_property

import numpy as np

from .. import modal
from ..errors import ModelError
from ..kinematics import Kinematics
from . import events

__all__ = ["CrashResponse"]


class CrashResponse(Kinematics):
    """Exact crash response of a model: kinematics, metrics and energies.

    A `crashctl.Kinematics` (so ``.plot()``, ``.to_pandas()``, ``.metrics``,
    ``.max_crush``, ...) with the model's states and energy bookkeeping.

    Attributes
    ----------
    model : CrashModel
    model_states : ndarray, shape (n_states, T)
        The physical states (named by ``model.state_names``).
    barrier_force : ndarray
        The force between the structure and the barrier [N], compression
        positive.
    """

    def __init__(self, model, v0, t):
        A, _, z1, C, _ = model._system
        states = model._free_states(v0, t)
        rows = C[list(model._crash_output_rows)] @ states
        extra = model.response_extras(rows)
        super().__init__(t, rows[0], rows[1], rows[2], v0=v0, mass=model.total_mass, extra=extra,
                         title=f"Crash response of {model!r}", sysname=model.name)
        self.model = model
        self.model_states = states
        self._z0 = v0 * z1

    @cached_property
    def _crush_residues(self):
        """Residues of the measured mass's crush, or None if poles nearly repeat."""
        A, _, _, C, _ = self.model._system
        row = C[self.model._crash_output_rows[0]]
        R, clustered = modal._expansion_residues(A[None], self._z0[None], row[None, None],
                                                 self.model.poles()[None])
        return None if clustered[0] else R[0, 0]

    def _exact(self, t, order):
        """The `order`-th time derivative of the measured mass's crush at times t (exact)."""
        t = np.atleast_1d(np.asarray(t, float))
        poles = self.model.poles()
        R = self._crush_residues
        if R is not None:
            return (R * poles ** order * np.exp(np.multiply.outer(t, poles))).real.sum(axis=-1)
        A, _, _, C, _ = self.model._system
        row = C[self.model._crash_output_rows[0]]
        for _ in range(order):
            row = row @ A
        return modal.modal_response(A, self._z0, row[None], t, poles=poles)[0]

    def _zero(self, order, i, guess):
        """Zero of the `order`-th derivative next to samples i, i + 1, refined exactly.

        The bracket is widened by a sample on each side, since the sampled
        sign change can sit on a sample whose exact value has the other sign.
        """
        t = self.time
        lo, hi = t[max(i - 1, 0)], t[min(i + 2, t.size - 1)]
        R = self._crush_residues
        if R is not None:
            zero = events.expansion_zero(R, self.model.poles(), order, lo, hi)
        else:
            f_lo, f_hi = self._exact([lo, hi], order)
            # below the rounding of the modal sum Newton only dithers
            zero = events.zero_of(lambda x: self._exact(x, order)[0],
                                  lambda x: self._exact(x, order + 1)[0], lo, hi, guess,
                                  noise=4 * np.finfo(float).eps * max(abs(f_lo), abs(f_hi)))
        return zero if np.isfinite(zero) else guess

    @cached_property
    def metrics(self):
        """Crash metrics with every event found on the exact solution.

        The events inside the record are those of the exact search that
        `crashctl.sweep` runs (`crashctl.models.events.exact_metrics`), so a
        response and a sweep agree on every design and the metrics do not
        depend on the time grid. Where no separation falls in the record, the
        peak deceleration is the exact jerk zero at the largest sampled
        deceleration. Where the poles nearly repeat, each event is refined
        from its sampled bracket on the state-space solution instead.
        An elastic crash's restitution is 1, not 1 + rounding
        (`crashctl.models.events.restitution`), and the energy it dissipates 0.
        """
        m = Kinematics.metrics.func(self)
        exact = events.exact_metrics(self.model, self.v0) if self._crush_residues is not None \
            else None
        changes = self._events(m) if exact is None else self._record_events(m, exact)
        t_s = changes.get("separation_time", m.separation_time)
        if np.isfinite(t_s):
            v_r = changes.get("rebound_velocity", m.rebound_velocity)
            e = events.restitution(abs(v_r) / self.v0)
            changes.update(restitution=e, delta_v=self.v0 + abs(v_r),
                           mean_deceleration=(self.v0 + abs(v_r)) / t_s)
            if self.mass is not None:
                changes["energy_dissipated"] = (1 - e * e) * m.energy_absorbed
        return dataclasses.replace(m, **changes)

    def _record_events(self, m, exact):
        """The exact events that fall inside the record, as changes of the sampled metrics."""
        end = self.time[-1]
        nan = float("nan")
        changes = {key: nan for key in ("time_of_max_crush", "max_crush", "separation_time",
                                        "rebound_velocity", "restitution")}
        if not exact["time_of_max_crush"] <= end:
            return {**changes, **self._peak(self.time.size)}
        changes.update(time_of_max_crush=exact["time_of_max_crush"], max_crush=exact["max_crush"])
        if not exact["separation_time"] <= end:
            return {**changes, **self._peak(self.time.size)}
        changes.update({key: exact[key] for key in ("separation_time", "rebound_velocity",
                                                    "peak_deceleration",
                                                    "time_of_peak_deceleration")})
        return changes

    def _events(self, m):
        """Each sampled event refined from its bracket (poles that nearly repeat)."""
        t = self.time
        if not np.isfinite(m.time_of_max_crush):
            return self._peak(t.size)
        i = min(int(np.searchsorted(t, m.time_of_max_crush)) - 1, t.size - 2)
        t_m = self._zero(1, i, m.time_of_max_crush)
        changes = {"time_of_max_crush": t_m, "max_crush": float(self._exact(t_m, 0)[0])}
        stop = t.size
        if np.isfinite(m.separation_time):
            j = min(int(np.searchsorted(t, m.separation_time)) - 1, t.size - 2)
            t_s = self._zero(2, j, m.separation_time)
            changes.update(separation_time=t_s, rebound_velocity=float(self._exact(t_s, 1)[0]))
            stop = j + 2
        changes.update(self._peak(stop))
        return changes

    def _peak(self, stop):
        """The exact peak deceleration at the jerk zero next to the largest sampled one."""
        t = self.time
        k = int(np.argmin(self.acceleration[:stop]))
        if 0 < k < stop - 1:
            jerk = self._exact([t[k - 1], t[k + 1]], 3)
            if jerk[0] < 0 < jerk[1]:
                t_p = self._zero(3, k, t[k])
                return {"time_of_peak_deceleration": t_p,
                        "peak_deceleration": float(-self._exact(t_p, 2)[0])}
        return {}

    @cached_property
    def _energies(self):
        model = self.model
        p = {k: np.float64(v) for k, v in model.parameters.items()}
        springs, dampers = model._elements(p)
        A = model._system[0]
        stored = {name: 0.5 * k * (s @ self.model_states) ** 2 for name, k, s in springs}
        dissipated = {name: modal.quadratic_integral(A, self._z0, c * np.outer(d, d), self.time,
                                                     self.model_states)
                      for name, c, d in dampers}
        return stored, dissipated

    @property
    def barrier_force(self):
        """The force between the structure and the barrier [N], compression positive.

        A model declares the elements that bear on the barrier in
        ``barrier_elements`` (the names of springs and dampers of its
        `_elements`, in parallel between the barrier and the first mass: a
        two-mass model's front element ``("k1", "c1")``); their forces
        k δ + c δ' add up to the barrier force. A single-mass model need not
        declare them: its junctions are massless, so the barrier force is
        the force on the mass, m·(−a). A linear model's force turns negative
        where its structure would pull the car back (a damper after the
        maximum crush): the model's own force, not clipped at zero.

        Raises
        ------
        ModelError
            For a model of several masses that declares no
            ``barrier_elements``, or declares an element it does not have.

        Examples
        --------
        >>> import crashctl as cc
        >>> r = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
        >>> round(float(r.barrier_force[0]))      # the damper's c·v0 at impact
        300000
        """
        model = self.model
        names = getattr(model, "barrier_elements", None)
        if names is None:
            if len(model.parameters_with_role("mass")) > 1:
                raise ModelError(f"{type(model).__name__} has several masses and declares no "
                                 f"barrier_elements: its barrier force is not m·(−a) of one "
                                 f"mass; declare the elements that bear on the barrier")
            return -model.total_mass * self.acceleration
        springs, dampers = model._elements({k: np.float64(v) for k, v in model.parameters.items()})
        rows = {name: k * s for name, k, s in springs}
        rows.update({name: c * d for name, c, d in dampers})
        unknown = [n for n in names if n not in rows]
        if unknown:
            raise ModelError(f"{type(model).__name__}.barrier_elements names "
                             f"{', '.join(unknown)}, not among its elements "
                             f"{', '.join(rows)}")
        return sum(rows[n] for n in names) @ self.model_states

    @property
    def initial_energy(self):
        """½ M v0² [J], the energy to absorb (M the total mass)."""
        return 0.5 * self.model.total_mass * self.v0 ** 2

    @property
    def kinetic_energy(self):
        """Kinetic energy of the mass(es) [J]."""
        return self.model.kinetic_energy_of(self.model_states)

    @property
    def absorbed_energy(self):
        """Energy taken from the mass(es) so far, ½ M v0² − kinetic [J]."""
        return self.initial_energy - self.kinetic_energy

    @property
    def spring_energy(self):
        """Energy stored in each spring, ½ k δ(t)² [J], by spring name."""
        return dict(self._energies[0])

    @property
    def damper_energy(self):
        """Energy dissipated so far in each damper, ∫ c δ'² dt [J], by damper name."""
        return dict(self._energies[1])

    @property
    def stored_energy(self):
        """Total energy stored in the springs [J]."""
        return sum(self._energies[0].values())

    @property
    def dissipated_energy(self):
        """Total energy dissipated in the dampers so far [J] (zeros for a spring-mass model)."""
        return sum(self._energies[1].values(), np.zeros_like(self.time))

    def columns(self):
        """The samples as named columns with their units, then the energies [J].

        `Kinematics.columns` (time, crush, velocity, acceleration and any
        further outputs), then the kinetic energy, the energy stored in each
        spring and the energy dissipated so far in each damper; ``to_pandas``
        makes a DataFrame of them.

        Returns
        -------
        dict of str to ndarray

        Examples
        --------
        >>> import crashctl as cc
        >>> r = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
        >>> list(r.columns())[4:]
        ['kinetic energy [J]', 'spring k energy [J]', 'damper c energy [J]']
        """
        out = super().columns()
        out["kinetic energy [J]"] = self.kinetic_energy
        out.update({f"spring {k} energy [J]": v for k, v in self.spring_energy.items()})
        out.update({f"damper {k} energy [J]": v for k, v in self.damper_energy.items()})
        return out

    def energies(self):
        """All energy histories [J] as a dict (kinetic, stored and dissipated per element)."""
        out = {"kinetic": self.kinetic_energy, "absorbed": self.absorbed_energy}
        out.update({f"spring {k}": v for k, v in self.spring_energy.items()})
        out.update({f"damper {k}": v for k, v in self.damper_energy.items()})
        return out
