"""The hybrid (spring–spring–damper) models of the seed paper.

============  ======================================  ==============================
model         structure (barrier on the left)         equation of motion
============  ======================================  ==============================
Hybrid1       k1 ∥ (k2 — c)                           x''' + k2/c x'' + (k1+k2)/m x' + k1 k2/(c m) x = 0
Hybrid2       k2 — (k1 ∥ c)                           x''' + (k1+k2)/c x'' + k2/m x' + k1 k2/(c m) x = 0
============  ======================================  ==============================

Both have the characteristic equation s³ − t s² + u s − v = 0 (the paper's
signs, Table 1); equal (t, u, v) make them dynamically equivalent, (7)–(9).
"""

from dataclasses import dataclass

import numpy as np

from .._validation import positive_scalar
from ..errors import ModelError
from .base import CrashModel, parameter, single_mass_system, zeros
from .events import exact_metrics

__all__ = ["Hybrid1", "Hybrid2"]


class _Hybrid(CrashModel):
    """Shared by the two hybrid (spring–spring–damper) models."""

    compare_two_phase = True

    @property
    def coefficients(self):
        """(t, u, v) of s³ − t s² + u s − v in the paper's signs (Table 1) [1/s, 1/s², 1/s³]."""
        _, a, b, c = self.characteristic_polynomial()
        return float(-a), float(b), float(-c)

    def equivalents(self):
        """Both equivalent hybrids, ``{"hybrid1": ..., "hybrid2": ...}`` (this one included)."""
        other = self.equivalent()
        return {self.name: self, other.name: other}

    def fit_notes(self):
        """Say when the hybrid is close to a two-element model.

        Judged against the crash's own rate, π/2 over the time of maximum
        crush: √(k1/m) would vanish as k1 → 0 and call a Maxwell limit a
        Kelvin one.
        """
        h1 = self.equivalents()["hybrid1"]
        t_m = exact_metrics(h1, 1.0)
        t_m = np.nan if t_m is None else t_m["time_of_max_crush"]
        rate = np.pi / (2 * t_m) if np.isfinite(t_m) else np.sqrt((h1.k1 + h1.k2) / h1.m)
        if h1.k2 > 1e2 * rate * h1.c:
            # the arm relaxes much faster than the crash moves: a plain damper
            return [self._kelvin_note(rate)]
        if h1.k1 < 1e-3 * min(h1.k2, rate * h1.c):
            return [f"k1 → 0 (k1/k2 = {self.k1 / self.k2:.2g}): the spring k1 carries almost "
                    "nothing against the damper and the hybrid degenerates to a Maxwell model "
                    "(k2, c)"]
        return []

    @staticmethod
    def _check_coefficients(t, u, v, m):
        for name, value in (("t", t), ("u", u), ("v", v)):
            if isinstance(value, bool) or not np.isfinite(float(value)):
                raise ModelError(f"coefficient {name} must be a finite number, got {value!r}")
        t, u, v, m = float(t), float(u), float(v), positive_scalar("m", m)
        for cond, ok in (("t < 0", t < 0), ("u > 0", u > 0), ("v < 0", v < 0),
                         ("u*t < v", u * t < v)):
            if not ok:
                raise ModelError(f"no positive k1, k2, c realize t={t!r}, u={u!r}, v={v!r}: "
                                 f"the condition {cond} is violated (u*t = {u * t!r})")
        return t, u, v, m

    @property
    def constraints(self):
        """The paper's coefficient conditions (Section 5.1) and whether they hold.

        ``u*t < v < 0`` is what positive k1, k2, c require; the paper's second
        condition ``v*m < t`` mixes units (it reads k1 > 1 N/m) and is reported
        for completeness only.
        """
        t, u, v = self.coefficients
        return {"t < 0": t < 0, "u > 0": u > 0, "v < 0": v < 0, "u*t < v < 0": u * t < v < 0,
                "v*m < t < 0 (paper, dimensionally inconsistent)": v * self.m < t < 0}

    # -- the paper's closed forms ------------------------------------------------
    @property
    def beta(self):
        """The real root β [1/s] (the most negative one when all three are real)."""
        return float(self._cubic_roots()[0].real)

    @property
    def epsilon(self):
        """ε [1/s], the real part of the complex pair ε ± iω, from the paper's formula."""
        t, u, v = self.coefficients
        beta = self.beta
        return (u - v / beta) / (2 * beta)

    @property
    def omega(self):
        """ω [rad/s] of the complex pair ε ± iω (NaN unless the roots are a real one and a complex pair)."""
        if self.pole_case != "one real root and a complex pair":
            return np.nan
        t, u, v = self.coefficients
        return float(np.sqrt(abs(self.epsilon ** 2 - v / self.beta)))

    def _cubic_roots(self):
        """Roots of s³ − t s² + u s − v; real roots first (ascending), then the pair."""
        t, u, v = self.coefficients
        r = np.roots([1.0, -t, u, -v])
        real = np.abs(r.imag) <= 1e-9 * np.abs(r).max()
        return np.concatenate([np.sort(r[real].real),
                               r[~real][np.argsort(r[~real].imag)]]).astype(complex)

    def closed_form(self, v0, t):
        """Crush, velocity, acceleration from the closed-form solutions.

        One real root and a complex pair: the paper's (10)–(12) with β, ε, ω,
        p, q. Three distinct real roots: the sum of three exponentials. A double
        or triple real root: the confluent forms with t·e^{rt} (and t²·e^{rt}).

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        t : array_like
            Times [s].

        Returns
        -------
        x, v, a : ndarray
            Crush [m], velocity [m/s], acceleration [m/s²].

        Examples
        --------
        >>> h = Hybrid1.from_coefficients(-32.75, 684.60, -500.00, m=873.0)
        >>> x, v, a = h.closed_form(35 / 3.6, [0.0, 0.1044])
        >>> float(x[1].round(3)), float(v[0].round(4)), bool(abs(a[0]) < 1e-9)
        (0.516, 9.7222, True)
        """
        v0 = positive_scalar("v0", v0)
        tt = np.asarray(t, dtype=float)
        case = self.pole_case
        coef_t, _, _ = self.coefficients
        if case == "one real root and a complex pair":
            b, e, w = self.beta, self.epsilon, self.omega
            den = (b - e) ** 2 + w ** 2
            p = v0 * 2 * e / den
            q = v0 * (b ** 2 - e ** 2 + w ** 2) / (w * den)
            eb, ee = np.exp(b * tt), np.exp(e * tt)
            cs, sn = np.cos(w * tt), np.sin(w * tt)
            pc_qs = p * cs + q * sn
            ps_qc = p * sn - q * cs
            x = -p * eb + ee * pc_qs
            v = -p * b * eb + ee * (e * pc_qs - w * ps_qc)
            a = -p * b ** 2 * eb + ee * ((e ** 2 - w ** 2) * pc_qs - 2 * e * w * ps_qc)
            return x, v, a
        r = np.sort(np.real(np.roots([1.0, -coef_t, self.coefficients[1], -self.coefficients[2]])))
        if case == "three distinct real roots":
            x = v = a = 0.0
            for i in range(3):
                others = [r[j] for j in range(3) if j != i]
                amp = v0 * (r[i] - coef_t) / ((r[i] - others[0]) * (r[i] - others[1]))
                ex = amp * np.exp(r[i] * tt)
                x, v, a = x + ex, v + r[i] * ex, a + r[i] ** 2 * ex
            return x, v, a
        if case == "a triple real root":
            s = r.mean()
            # x = v0 [t + (s - t_coef) t²/2] e^{s t}
            f = v0 * (tt + 0.5 * (s - coef_t) * tt ** 2)
            df = v0 * (1 + (s - coef_t) * tt)
            d2f = v0 * (s - coef_t)
            ex = np.exp(s * tt)
            return f * ex, (df + s * f) * ex, (d2f + 2 * s * df + s * s * f) * ex
        # double root s (multiplicity 2) and a simple root s1
        gaps = np.abs(np.diff(r))
        if gaps[0] < gaps[1]:
            s, s1 = 0.5 * (r[0] + r[1]), r[2]
        else:
            s, s1 = 0.5 * (r[1] + r[2]), r[0]
        A1 = v0 * (s1 - coef_t) / (s1 - s) ** 2
        B = -A1
        Cc = v0 * (s - coef_t) / (s - s1)
        e1, es = np.exp(s1 * tt), np.exp(s * tt)
        x = A1 * e1 + (B + Cc * tt) * es
        v = A1 * s1 * e1 + (s * (B + Cc * tt) + Cc) * es
        a = A1 * s1 ** 2 * e1 + (s * s * (B + Cc * tt) + 2 * s * Cc) * es
        return x, v, a


@dataclass(frozen=True, repr=False)
class Hybrid1(_Hybrid):
    """First hybrid model: spring k1 in parallel with the Maxwell arm k2 — c.

    States: crush x, velocity v, and the deflection d2 of spring k2 (the
    damper's stroke is x − d2).

    Parameters
    ----------
    k1, k2 : float
        Stiffnesses [N/m].
    c : float
        Damping coefficient [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    The paper's Table 2 coefficients give its Table 3 parameters:

    >>> h = Hybrid1.from_coefficients(t=-32.75, u=684.60, v=-500.00, m=873.0)
    >>> round(h.k1), round(h.k2), round(h.c)
    (13328, 584328, 17842)
    >>> h.pole_case
    'one real root and a complex pair'
    """

    k1: float = parameter("stiffness", "the spring parallel to the Maxwell arm")
    k2: float = parameter("stiffness", "the Maxwell arm's spring")
    c: float = parameter("damping", "the Maxwell arm's damper")
    m: float = parameter("mass", "the vehicle")
    name = "hybrid1"
    aliases = ("hybrid-1",)
    state_names = ("x", "v", "d2")

    @classmethod
    def _polynomials(cls, p):
        k1, k2, c, m = p["k1"], p["k2"], p["c"], p["m"]
        one = np.ones_like(k1 / m)
        t = -k2 / c
        return [one, -t], [one, -t, (k1 + k2) / m, k1 * k2 / (c * m)]

    @classmethod
    def _arrays(cls, p):
        k1, k2, c, m = p["k1"], p["k2"], p["c"], p["m"]
        A = zeros(p, 3, 3)
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k1 / m
        A[..., 1, 2] = -k2 / m
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k2 / c
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 0.0))

    @classmethod
    def _elements(cls, p):
        k1, k2, c = p["k1"], p["k2"], p["c"]
        return ([("k1", k1, np.array([1.0, 0.0, 0.0])), ("k2", k2, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([0.0, 0.0, k2 / c]))])

    @classmethod
    def from_coefficients(cls, t, u, v, m):
        """The hybrid 1 model with characteristic coefficients (t, u, v) (Table 1).

        Parameters
        ----------
        t, u, v : float
            Coefficients of s³ − t s² + u s − v [1/s, 1/s², 1/s³]; positive
            k1, k2, c exist only for t < 0, u > 0, v < 0, u·t < v.
        m : float
            Mass [kg].
        """
        t, u, v, m = cls._check_coefficients(t, u, v, m)
        k1 = v * m / t
        k2 = m * (u - v / t)
        return cls(k1=k1, k2=k2, c=k2 / -t, m=m)

    def _kelvin_note(self, rate):
        return (f"k2/c = {self.k2 / self.c:.3g} 1/s is fast against the crash ({rate:.3g} 1/s, "
                "π/2 over the time of maximum crush): the Maxwell arm k2 — c acts as a plain "
                "damper and the hybrid degenerates to a Kelvin model (k1, c)")

    def equivalent(self):
        """The dynamically equivalent `Hybrid2` (same transfer function), (7)–(9)."""
        return Hybrid2.from_coefficients(*self.coefficients, m=self.m)


@dataclass(frozen=True, repr=False)
class Hybrid2(_Hybrid):
    """Second hybrid model: spring k2 in series with the Kelvin element k1 ∥ c.

    States: the Kelvin element's deflection x0 (the junction), velocity v,
    and the deflection d2 of spring k2; the crush is x = x0 + d2. Each
    element's deflection is a state, so no energy is a small difference of
    large numbers.

    Parameters
    ----------
    k1, k2 : float
        Stiffnesses [N/m].
    c : float
        Damping coefficient [N·s/m].
    m : float
        Mass [kg].

    Examples
    --------
    >>> h = Hybrid2.from_coefficients(t=-32.75, u=684.60, v=-500.00, m=873.0)
    >>> round(h.k1), round(h.k2), round(h.c)
    (13632, 597656, 18665)
    """

    k1: float = parameter("stiffness", "the Kelvin element's spring")
    k2: float = parameter("stiffness", "the spring in series with the Kelvin element")
    c: float = parameter("damping", "the Kelvin element's damper")
    m: float = parameter("mass", "the vehicle")
    name = "hybrid2"
    aliases = ("hybrid-2",)
    state_names = ("x0", "v", "d2")

    @classmethod
    def _polynomials(cls, p):
        k1, k2, c, m = p["k1"], p["k2"], p["c"], p["m"]
        one = np.ones_like(k1 / m)
        t = -(k1 + k2) / c
        return [one, -t], [one, -t, k2 / m, k1 * k2 / (c * m)]

    @classmethod
    def _arrays(cls, p):
        k1, k2, c, m = p["k1"], p["k2"], p["c"], p["m"]
        A = zeros(p, 3, 3)
        A[..., 0, 0] = -k1 / c
        A[..., 0, 2] = k2 / c
        A[..., 1, 2] = -k2 / m
        A[..., 2, 0] = k1 / c
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k2 / c
        return single_mass_system(A, m, crush_row=(1.0, 0.0, 1.0))

    @classmethod
    def _elements(cls, p):
        k1, k2, c = p["k1"], p["k2"], p["c"]
        return ([("k1", k1, np.array([1.0, 0.0, 0.0])), ("k2", k2, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([-k1 / c, 0.0, k2 / c]))])

    @classmethod
    def from_coefficients(cls, t, u, v, m):
        """The hybrid 2 model with characteristic coefficients (t, u, v) (Table 1).

        Parameters
        ----------
        t, u, v : float
            Coefficients of s³ − t s² + u s − v; as for `Hybrid1.from_coefficients`.
        m : float
            Mass [kg].
        """
        t, u, v, m = cls._check_coefficients(t, u, v, m)
        k2 = u * m
        c = k2 / (v / u - t)
        return cls(k1=-v / u * c, k2=k2, c=c, m=m)

    def _kelvin_note(self, rate):
        return (f"(k1 + k2)/c = {(self.k1 + self.k2) / self.c:.3g} 1/s is fast against the crash "
                f"({rate:.3g} 1/s, π/2 over the time of maximum crush): the series spring k2 "
                "hardly deflects and the hybrid degenerates to a Kelvin model (k1, c)")

    def equivalent(self):
        """The dynamically equivalent `Hybrid1` (same transfer function), (7)–(9)."""
        return Hybrid1.from_coefficients(*self.coefficients, m=self.m)
