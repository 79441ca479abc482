"""The Burgers model: a Maxwell element in series with a Kelvin element.

Between the barrier and the mass, spring k1 in series with damper c1 (the
Maxwell element) and spring k2 parallel to damper c2 (the Kelvin element);
one force F passes through the chain:

    m x'' = −F,   F = k1 d1 = c1 y1' = k2 d2 + c2 d2',   x = y1 + d1 + d2,

with d1, d2 the springs' deflections and y1 the Maxwell damper's stroke,
which stays as a permanent crush. A fourth-order linear model with a pole
at s = 0; c2 → ∞ leaves the Maxwell model (k1, c1), c1 → ∞ the hybrid 2
model (its series spring k1, its Kelvin element k2 ∥ c2).
"""

from dataclasses import dataclass

import numpy as np

from .base import CrashModel, parameter, single_mass_system, zeros
from .hybrid import Hybrid2

__all__ = ["Burgers"]


@dataclass(frozen=True, repr=False)
class Burgers(CrashModel):
    """Burgers model: (k1 — c1) — (k2 ∥ c2) in series between barrier and mass.

    States: crush x, velocity v and the deflections d1, d2 of the two
    springs (the Maxwell damper's stroke is x − d1 − d2).

    Parameters
    ----------
    k1 : float
        Stiffness of the Maxwell element's spring [N/m].
    c1 : float
        Damping coefficient of the Maxwell element's damper [N·s/m].
    k2 : float
        Stiffness of the Kelvin element's spring [N/m].
    c2 : float
        Damping coefficient of the Kelvin element's damper [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> import crashctl as cc
    >>> car = cc.Burgers(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0)
    >>> r = car.crash(15.0)
    >>> round(float(r.max_crush), 3), round(1e3 * float(r.time_of_max_crush), 1)
    (0.845, 107.5)
    >>> float(car.poles()[-1].real)    # the damper's permanent stroke
    0.0
    """

    k1: float = parameter("stiffness", "the Maxwell element's spring")
    c1: float = parameter("damping", "the Maxwell element's damper, in series with k1")
    k2: float = parameter("stiffness", "the Kelvin element's spring")
    c2: float = parameter("damping", "the Kelvin element's damper, parallel to k2")
    m: float = parameter("mass", "the vehicle")
    name = "burgers"
    state_names = ("x", "v", "d1", "d2")

    @classmethod
    def _arrays(cls, p):
        k1, c1, k2, c2, m = p["k1"], p["c1"], p["k2"], p["c2"], p["m"]
        A = zeros(p, 4, 4)
        A[..., 0, 1] = 1.0
        A[..., 1, 2] = -k1 / m
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k1 / c1 - k1 / c2
        A[..., 2, 3] = k2 / c2
        A[..., 3, 2] = k1 / c2
        A[..., 3, 3] = -k2 / c2
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 0.0, 0.0))

    @classmethod
    def _elements(cls, p):
        k1, c1, k2, c2 = p["k1"], p["c1"], p["k2"], p["c2"]
        return ([("k1", k1, np.array([0.0, 0.0, 1.0, 0.0])),
                 ("k2", k2, np.array([0.0, 0.0, 0.0, 1.0]))],
                [("c1", c1, np.array([0.0, 0.0, k1 / c1, 0.0])),
                 ("c2", c2, np.array([0.0, 0.0, k1 / c2, -k2 / c2]))])

    def fit_notes(self):
        """Say when the model is close to one of its limits (hybrid 2 or Maxwell)."""
        notes = []
        structure = np.sqrt(min(self.k1, self.k2) / self.m)
        if self.k1 / self.c1 < 1e-2 * structure:
            # the Maxwell damper relaxes far slower than the structure moves: locked
            notes.append(f"k1/c1 = {self.k1 / self.c1:.3g} 1/s is slow against the structure "
                         f"({structure:.3g} 1/s): the Maxwell damper hardly strokes and the "
                         f"model is the hybrid 2 limit {self.hybrid2_limit()!r}")
        if self.k2 / self.c2 < 1e-2 * structure:
            notes.append(f"k2/c2 = {self.k2 / self.c2:.3g} 1/s is slow against the structure "
                         f"({structure:.3g} 1/s): the Kelvin element hardly deflects and the "
                         "model is the Maxwell limit (k1, c1)")
        return notes

    def hybrid2_limit(self):
        """The hybrid 2 model of a locked Maxwell damper (c1 → ∞): k1 in series with k2 ∥ c2.

        Returns
        -------
        Hybrid2
        """
        return Hybrid2(k1=self.k2, k2=self.k1, c=self.c2, m=self.m)

