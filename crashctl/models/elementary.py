"""The one- and two-element models: spring–mass, Kelvin and Maxwell.

============  ======================================  ==============================
model         structure (barrier on the left)         equation of motion
============  ======================================  ==============================
SpringMass    k                                       m x'' + k x = 0
Kelvin        k ∥ c                                   m x'' + c x' + k x = 0
Maxwell       k — c in series, junction x0            m x'' + k (x − x0) = 0, k (x − x0) = c x0'
============  ======================================  ==============================
"""

from dataclasses import dataclass

import numpy as np

from .base import CrashModel, parameter, single_mass_system, zeros

__all__ = ["SpringMass", "Kelvin", "Maxwell"]


@dataclass(frozen=True, repr=False)
class SpringMass(CrashModel):
    """Spring–mass model: m x'' + k x = 0.

    Parameters
    ----------
    k : float
        Stiffness [N/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> model = SpringMass(k=1e6, m=1000.0)
    >>> r = model.crash(10.0)
    >>> round(r.max_crush, 6), round(r.restitution, 6)
    (0.316228, 1.0)
    """

    k: float = parameter("stiffness", "the structure's spring")
    m: float = parameter("mass", "the vehicle")
    name = "spring-mass"
    state_names = ("x", "v")

    @classmethod
    def _polynomials(cls, p):
        k, m = p["k"], p["m"]
        one = np.ones_like(k / m)
        return [one], [one, 0 * one, k / m]

    @classmethod
    def _arrays(cls, p):
        k, m = p["k"], p["m"]
        A = zeros(p, 2, 2)
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k / m
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 0.0))

    @classmethod
    def _elements(cls, p):
        return [("k", p["k"], np.array([1.0, 0.0]))], []



@dataclass(frozen=True, repr=False)
class Kelvin(CrashModel):
    """Kelvin (Kelvin–Voigt) model: spring k parallel to damper c, m x'' + c x' + k x = 0.

    Parameters
    ----------
    k : float
        Stiffness [N/m].
    c : float
        Damping coefficient [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> Kelvin(k=5e5, c=1.5e4, m=1000.0).poles().round(3)
    array([-7.5-21.065j, -7.5+21.065j])
    """

    k: float = parameter("stiffness", "the spring")
    c: float = parameter("damping", "the damper, parallel to the spring")
    m: float = parameter("mass", "the vehicle")
    name = "kelvin"
    aliases = ("kelvin-voigt",)
    compare_two_phase = True
    state_names = ("x", "v")

    @classmethod
    def _polynomials(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        one = np.ones_like(k / m)
        return [one], [one, c / m, k / m]

    @classmethod
    def _arrays(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        A = zeros(p, 2, 2)
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k / m
        A[..., 1, 1] = -c / m
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 0.0))

    @classmethod
    def _elements(cls, p):
        return [("k", p["k"], np.array([1.0, 0.0]))], [("c", p["c"], np.array([0.0, 1.0]))]



@dataclass(frozen=True, repr=False)
class Maxwell(CrashModel):
    """Maxwell model: spring k in series with damper c (junction displacement x0).

    m x'' + k (x − x0) = 0 and k (x − x0) = c x0'. It has a pole at s = 0:
    the damper's stroke is permanent. States: crush x, velocity v and the
    spring's deflection d = x − x0 (a state of its own, so that a very stiff
    spring's small deflection is not a difference of two large numbers).

    Parameters
    ----------
    k : float
        Stiffness [N/m].
    c : float
        Damping coefficient [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> Maxwell(k=5e5, c=5e4, m=1000.0).characteristic_polynomial()
    array([  1.,  10., 500.,   0.])
    """

    k: float = parameter("stiffness", "the spring")
    c: float = parameter("damping", "the damper, in series with the spring")
    m: float = parameter("mass", "the vehicle")
    name = "maxwell"
    state_names = ("x", "v", "d")

    @classmethod
    def _polynomials(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        one = np.ones_like(k / m)
        return [one, k / c], [one, k / c, k / m, 0 * one]

    @classmethod
    def _arrays(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        A = zeros(p, 3, 3)
        A[..., 0, 1] = 1.0
        A[..., 1, 2] = -k / m
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k / c
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 0.0))

    @classmethod
    def _elements(cls, p):
        k, c = p["k"], p["c"]
        return ([("k", k, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([0.0, 0.0, k / c]))])
