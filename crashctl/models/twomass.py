"""The two-mass model of the seed paper: barrier —(k1 ∥ c1)— m1 —(k2 ∥ c2)— m2.

Equations (1), (2) of the paper; both masses start at the impact speed.
The accelerometer sits on m2, the passenger compartment, so a crash
response and a fit refer to m2.
"""

from dataclasses import dataclass

import control as ct
import numpy as np

from .base import CrashModel, parameter

__all__ = ["TwoMass"]


@dataclass(frozen=True, repr=False)
class TwoMass(CrashModel):
    """Two-mass model: barrier —(k1 ∥ c1)— m1 —(k2 ∥ c2)— m2 (paper (1), (2)).

    m1 is the front structure, m2 the passenger compartment (where the
    accelerometer sits); both start at v0. The crash response's ``crush``,
    ``velocity``, ``acceleration`` are those of m2; ``x1``, ``v1``, ``a1`` and
    ``relative_crush`` (x2 − x1) are extra outputs; its ``barrier_force`` is
    the front element's, k1 x1 + c1 x1'.

    Parameters
    ----------
    m1, m2 : float
        Masses [kg].
    k1, k2 : float
        Stiffnesses [N/m].
    c1, c2 : float
        Damping coefficients [N·s/m].

    Examples
    --------
    The paper's Section 2.3 example:

    >>> tm = TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
    >>> [round(x, 1) for x in tm.coefficients]
    [62.2, 5074.0, 49350.9, 1880511.1]
    """

    m1: float = parameter("mass", "the front structure")
    m2: float = parameter("mass", "the passenger compartment, where the accelerometer sits")
    k1: float = parameter("stiffness", "the front structure against the barrier")
    k2: float = parameter("stiffness", "the coupling of the two masses")
    c1: float = parameter("damping", "the front structure against the barrier")
    c2: float = parameter("damping", "the coupling of the two masses")
    name = "two-mass"
    aliases = ("2-mass",)
    state_names = ("x1", "v1", "x2", "v2")
    input_names = ("F1", "F2")
    output_names = ("x1", "x2", "v1", "v2", "a1", "a2")
    _crash_output_rows = (1, 3, 5, 0, 2, 4)
    extra_outputs = ("x1", "v1", "a1")
    measured = "m2"
    mass_velocities = {"m1": 1, "m2": 3}
    unloads = "front"
    #: the elements between the barrier and m1: the barrier force is k1 x1 + c1 x1'
    barrier_elements = ("k1", "c1")

    def response_extras(self, rows):
        """m1's crush, velocity, acceleration and the relative crush x2 − x1.

        Parameters
        ----------
        rows : ndarray, shape (6, T)
            The output rows of a crash response: x2, v2, a2, x1, v1, a1.
        """
        extra = super().response_extras(rows)
        extra["relative_crush"] = rows[0] - rows[3]
        return extra

    @classmethod
    def _polynomials(cls, p):
        m1, m2, k1, k2, c1, c2 = (p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2"))
        mm = m1 * m2
        one = np.ones_like(k1 / mm)
        num = [one, (c1 + c2) / m1 + c2 / m2, (k1 + k2) / m1 + k2 / m2]
        den = [one, (m1 * c2 + m2 * (c1 + c2)) / mm, (m1 * k2 + m2 * (k1 + k2) + c1 * c2) / mm,
               (k1 * c2 + k2 * c1) / mm, k1 * k2 / mm]
        return num, den

    @classmethod
    def _arrays(cls, p):
        m1, m2, k1, k2, c1, c2 = (p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2"))
        shape = np.broadcast_shapes(*(np.shape(a) for a in (m1, m2, k1, k2, c1, c2)))
        dtype = np.result_type(float, m1, m2, k1, k2, c1, c2)
        A = np.zeros(shape + (4, 4), dtype)
        A[..., 0, 1] = 1.0
        A[..., 2, 3] = 1.0
        A[..., 1, 0] = -(k1 + k2) / m1
        A[..., 1, 1] = -(c1 + c2) / m1
        A[..., 1, 2] = k2 / m1
        A[..., 1, 3] = c2 / m1
        A[..., 3, 0] = k2 / m2
        A[..., 3, 1] = c2 / m2
        A[..., 3, 2] = -k2 / m2
        A[..., 3, 3] = -c2 / m2
        B = np.zeros(shape + (4, 2), dtype)
        B[..., 1, 0] = 1.0 / m1
        B[..., 3, 1] = 1.0 / m2
        C = np.zeros(shape + (6, 4), dtype)
        C[..., 0, 0] = C[..., 1, 2] = C[..., 2, 1] = C[..., 3, 3] = 1.0
        C[..., 4, :] = A[..., 1, :]
        C[..., 5, :] = A[..., 3, :]
        D = np.zeros(shape + (6, 2), dtype)
        D[..., 4, 0] = 1.0 / m1
        D[..., 5, 1] = 1.0 / m2
        z = np.zeros(shape + (4,))
        z[..., [1, 3]] = 1.0  # both masses start at v0
        return A, B, z, C, D

    @classmethod
    def _elements(cls, p):
        return ([("k1", p["k1"], np.array([1.0, 0, 0, 0])), ("k2", p["k2"], np.array([-1.0, 0, 1, 0]))],
                [("c1", p["c1"], np.array([0, 1.0, 0, 0])), ("c2", p["c2"], np.array([0, -1.0, 0, 1]))])

    @property
    def coefficients(self):
        """(t, u, v, w) of s⁴ + t s³ + u s² + v s + w (Section 2.2, u without the misprint).

        Parameters
        ----------
        rows : ndarray, shape (6, T)
            The output rows of a crash response: x2, v2, a2, x1, v1, a1.
        """
        return tuple(float(a) for a in self.characteristic_polynomial()[1:])

    def equivalents(self):
        """Every two-mass model with these masses and the same response, by name.

        The measured crush x2 fixes five coefficients, (c1 + c2)/m1 + c2/m2,
        (k1 + k2)/m1 + k2/m2, c1 c2/(m1 m2), (k1 c2 + k2 c1)/(m1 m2) and
        k1 k2/(m1 m2); for given masses c2 and k2 each solve a quadratic, so
        up to two physical parameter sets share one response, and no crash
        test of m2 alone tells them apart.

        Returns
        -------
        dict
            ``{"two-mass": self}``, and ``"two-mass (alternative)"`` where a
            second positive set exists.

        Examples
        --------
        >>> tm = TwoMass(m1=450, m2=900, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3)
        >>> alt = tm.equivalents()["two-mass (alternative)"]
        >>> round(alt.k1), round(alt.c1)
        (1039500, 14700)
        """
        m1, m2 = self.m1, self.m2
        mm, r = m1 * m2, 1.0 + m1 / m2
        a1 = (self.c1 + self.c2) / m1 + self.c2 / m2
        a2 = (self.k1 + self.k2) / m1 + self.k2 / m2
        cc, kk = self.c1 * self.c2, self.k1 * self.k2
        b3 = self.k1 * self.c2 + self.k2 * self.c1
        found = {self.name: self}
        for c2 in np.roots([r, -m1 * a1, cc]):
            for k2 in np.roots([r, -m1 * a2, kk]):
                c1, k1 = m1 * a1 - r * c2, m1 * a2 - r * k2
                values = np.array([k1, k2, c1, c2])
                if np.iscomplexobj(values) and np.abs(values.imag).max() > 1e-9 * np.abs(values).max():
                    continue
                k1, k2, c1, c2 = values.real
                if min(k1, k2, c1, c2) <= 0 or abs(k1 * c2 + k2 * c1 - b3) > 1e-9 * b3:
                    continue
                same = np.allclose([k1, k2, c1, c2], [self.k1, self.k2, self.c1, self.c2],
                                   rtol=1e-9)
                if not same:
                    found[f"{self.name} (alternative)"] = TwoMass(m1=m1, m2=m2, k1=k1, k2=k2,
                                                                  c1=c1, c2=c2)
        return found

    def tf(self):
        """2×2 transfer function from the forces on m1, m2 [N] to crushes x1, x2 [m]."""
        m1, m2, k1, k2, c1, c2 = self.m1, self.m2, self.k1, self.k2, self.c1, self.c2
        den = list(m1 * m2 * np.array([1.0, *self.coefficients]))
        coupling = [c2, k2]
        num = [[[m2, c2, k2], coupling], [coupling, [m1, c1 + c2, k1 + k2]]]
        return ct.tf(num, [[den, den], [den, den]], inputs=list(self.input_names),
                     outputs=["x1", "x2"], name=self.name)

    def crush_tf(self):
        """Transfer function from the force on m2 [N] to its crush x2 [m]."""
        return self.tf()[1, 1]
