"""Lumped-parameter crash models as python-control systems.

Every model holds its physical parameters (SI units, validated, immutable)
and returns plain python-control objects: `tf` (force on the mass [N] to
crush [m]), `ss` (physical, named states), and exact crash responses from
the modal solution in `crashctl.modal`. DESIGN §3 gives the equations:

============  ======================================  ==============================
model         structure (barrier on the left)         equation of motion
============  ======================================  ==============================
SpringMass    k                                       m x'' + k x = 0
Kelvin        k ∥ c                                   m x'' + c x' + k x = 0
Maxwell       k — c in series, junction x0            m x'' + k (x − x0) = 0, k (x − x0) = c x0'
Hybrid1       k1 ∥ (k2 — c)                           x''' + k2/c x'' + (k1+k2)/m x' + k1 k2/(c m) x = 0
Hybrid2       k2 — (k1 ∥ c)                           x''' + (k1+k2)/c x'' + k2/m x' + k1 k2/(c m) x = 0
TwoMass       barrier —(k1∥c1)— m1 —(k2∥c2)— m2      paper (1), (2)
============  ======================================  ==============================

A crash at impact speed v0 is the free response from x(0) = 0, x'(0) = v0
(equivalently, the impulse response to a momentum m v0).
"""

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from . import modal
from ._validation import positive_array, positive_scalar, time_array
from .kinematics import Kinematics
from .metrics import separation_time, time_of_max_crush

__all__ = ["CrashModel", "SpringMass", "Kelvin", "Maxwell", "Hybrid1", "Hybrid2", "TwoMass",
           "CrashResponse", "MODELS", "get_model"]

_DEFAULT_SAMPLES = 2001


class CrashModel:
    """Common behaviour of the lumped-parameter models (not instantiated directly)."""

    name = "model"
    #: state names of `ss` (physical: crush, velocity, junction displacement, ...)
    state_names = ()
    input_names = ("F",)
    output_names = ("crush", "velocity", "acceleration")

    def __post_init__(self):
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name,
                               positive_scalar(field.name, getattr(self, field.name)))

    # -- parameters -------------------------------------------------------
    @classmethod
    def parameter_names(cls):
        """Names of the physical parameters, in constructor order."""
        # looked up in the class's own namespace: a subclass has its own fields
        names = cls.__dict__.get("_parameter_names")
        if names is None:
            names = tuple(f.name for f in dataclasses.fields(cls))
            cls._parameter_names = names
        return names

    @property
    def parameters(self):
        """The physical parameters as a dict (SI units)."""
        return {name: getattr(self, name) for name in self.parameter_names()}

    @property
    def total_mass(self):
        """Total mass [kg]."""
        return self.m

    def __repr__(self):
        args = ", ".join(f"{k}={v:.6g}" for k, v in self.parameters.items())
        return f"{type(self).__name__}({args})"

    # -- arrays (vectorised over parameter arrays) --------------------------
    @classmethod
    def _arrays(cls, p):
        """A, B, initial state per unit v0, output C, D for parameter arrays `p`."""
        raise NotImplementedError

    @classmethod
    def _elements(cls, p):
        """Springs [(name, k, s)] with deflection s·z and dampers [(name, c, d)] with rate d·z."""
        raise NotImplementedError

    @classmethod
    def crash_polynomials(cls, **params):
        """Numerator and monic denominator of the measured mass's crush per unit v0.

        X(s) = v0 N(s) / D(s) (`TwoMass`: the crush of m2). Coefficients are
        highest power first, with the parameters' broadcast shape in front.
        Plain arithmetic on the parameters, so complex arguments give
        complex-step derivatives.

        Examples
        --------
        >>> num, den = Kelvin.crash_polynomials(k=4e5, c=8e3, m=1000.0)
        >>> num.tolist(), den.tolist()
        ([1.0], [1.0, 8.0, 400.0])
        """
        p = {k: np.asarray(params[k]) for k in cls.parameter_names()}
        num, den = cls._polynomials(p)
        coefs = [np.asarray(c) for c in (*num, *den)]
        both = np.empty(np.broadcast_shapes(*(c.shape for c in coefs)) + (len(coefs),),
                        np.result_type(*coefs))
        for i, c in enumerate(coefs):
            both[..., i] = c
        return both[..., :len(num)], both[..., len(num):]

    @classmethod
    def _batch_params(cls, params):
        missing = set(cls.parameter_names()) - set(params)
        extra = set(params) - set(cls.parameter_names())
        if missing or extra:
            raise TypeError(f"{cls.__name__} takes parameters {', '.join(cls.parameter_names())}"
                            + (f"; missing {', '.join(sorted(missing))}" if missing else "")
                            + (f"; unknown {', '.join(sorted(extra))}" if extra else ""))
        arrays = np.broadcast_arrays(*(positive_array(k, params[k]) for k in cls.parameter_names()))
        return dict(zip(cls.parameter_names(), arrays))

    @cached_property
    def _system(self):
        return self._arrays({k: np.float64(v) for k, v in self.parameters.items()})

    # -- python-control systems ------------------------------------------------
    def ss(self):
        """State-space model with named physical states, input force and outputs.

        Returns
        -------
        control.StateSpace
            Input force on the mass [N]; outputs crush [m], velocity [m/s],
            acceleration [m/s²] (`TwoMass`: of each mass).
        """
        A, B, _, C, D = self._system
        return ct.ss(A, B, C, D, states=list(self.state_names), inputs=list(self.input_names),
                     outputs=list(self.output_names), name=self.name)

    def tf(self):
        """Transfer function from force on the mass [N] to crush [m].

        Returns
        -------
        control.TransferFunction
        """
        num, den = self._tf_polynomials()
        return ct.tf(num, den, inputs=list(self.input_names), outputs=["crush"], name=self.name)

    def _tf_polynomials(self):
        raise NotImplementedError

    def characteristic_polynomial(self):
        """Monic characteristic polynomial coefficients, highest power first."""
        _, den = self._tf_polynomials()
        return np.asarray(den, dtype=float) / den[0]

    def poles(self):
        """Poles [1/s], sorted by real then imaginary part.

        The roots of the characteristic polynomial, so that a structural zero
        pole (the Maxwell model's permanent set) is exactly zero rather than
        an eigenvalue of the state matrix perturbed by rounding.
        """
        return self._poles

    @cached_property
    def _poles(self):
        den = self.characteristic_polynomial()
        zeros = 0
        while zeros < den.size - 1 and den[den.size - 1 - zeros] == 0:
            zeros += 1
        roots = np.concatenate([np.roots(den[:den.size - zeros]), np.zeros(zeros)])
        return np.sort(roots.astype(complex))

    @property
    def pole_case(self):
        """Which configuration the poles are in (e.g. three distinct real roots)."""
        return modal.pole_case(self.poles())

    # -- crash responses -------------------------------------------------------
    def _free_states(self, v0, t):
        A, _, z1, _, _ = self._system
        return modal.modal_response(A, v0 * z1, np.eye(A.shape[0]), t, poles=self.poles())

    def default_time(self, v0, n=None):
        """A time grid [s] from impact through separation and the start of the rebound.

        The horizon doubles until the deceleration ends after the maximum
        crush; it then covers 1.25 × the separation time. A model that never
        separates (e.g. an overdamped Maxwell model settling at a permanent
        crush) is followed until its slowest mode has decayed. By default
        2001 samples, more where the fastest oscillation would otherwise get
        fewer than 16 a period (at most 100 001), so that the sampled events
        start next to the exact ones.
        """
        p = self.poles()

        def grid(span):
            if n is not None:
                return np.linspace(0.0, span, n)
            per_period = 16 * span * np.abs(p.imag).max() / (2 * np.pi)
            return np.linspace(0.0, span, int(min(max(_DEFAULT_SAMPLES, per_period + 1), 100_001)))

        fastest = np.abs(p).max()
        # the structural zero pole (a permanent set) is exactly zero; every other decays
        slowest = np.abs(p[np.abs(p) > 0]).min()
        horizon = 2 * np.pi / fastest
        limit = 30.0 / slowest
        while True:
            t = np.linspace(0.0, horizon, 1001)
            x, v, a = self._crash_rows(v0, t)[:3]
            t_m, i = time_of_max_crush(t, v, a)
            if i is not None:
                t_sep, j = separation_time(t, a, start=i)
                if j is not None:
                    return grid(1.25 * t_sep)
            if horizon >= limit:
                return grid(horizon)
            horizon = min(2 * horizon, limit)

    def _crash_rows(self, v0, t):
        A, _, z1, C, _ = self._system
        return modal.modal_response(A, v0 * z1, C, t, poles=self.poles())

    def crash(self, v0, t=None):
        """Exact crash response at impact speed `v0` [m/s].

        Parameters
        ----------
        v0 : float
            Impact speed [m/s] (use `crashctl.kmh` for km/h).
        t : array_like, optional
            Times [s], increasing, ``t >= 0``. Default: `default_time`.

        Returns
        -------
        CrashResponse
        """
        v0 = positive_scalar("v0", v0)
        t = self.default_time(v0) if t is None else time_array(t)
        if t[0] < 0:
            raise ValueError(f"crash times must be >= 0 (t = 0 is first contact), got t[0] = {t[0]}")
        return CrashResponse(self, v0, t)

    @classmethod
    def crash_batch(cls, v0, t, outputs=("crush", "velocity", "acceleration"), **params):
        """Crush, velocity and acceleration of many parameter sets at once.

        Parameters
        ----------
        v0 : float or array_like
            Impact speed(s) [m/s], broadcast against the parameters.
        t : array_like, shape (T,)
            Times [s], ``t >= 0``.
        outputs : sequence of str, optional
            Which of ``"crush"``, ``"velocity"``, ``"acceleration"`` to return
            (`TwoMass`: of m2), in this order.
        **params : array_like
            The model's parameters as broadcastable arrays (SI units).

        Returns
        -------
        ndarray, shape (..., len(outputs), T)
            Crush [m], velocity [m/s], acceleration [m/s²] as requested.

        Examples
        --------
        >>> import numpy as np
        >>> y = Kelvin.crash_batch(10.0, np.linspace(0, 0.1, 5),
        ...                        k=[1e5, 2e5], c=2e3, m=1000.0)
        >>> y.shape
        (2, 3, 5)
        """
        p = cls._batch_params(params)
        v0 = positive_array("v0", v0)
        A, _, z1, C, _ = cls._arrays(p)
        shape = np.broadcast_shapes(v0.shape, A.shape[:-2])
        A = np.broadcast_to(A, shape + A.shape[-2:])
        z0 = np.broadcast_to(v0[..., None] * z1, shape + z1.shape[-1:])
        names = ("crush", "velocity", "acceleration")
        unknown = [o for o in outputs if o not in names]
        if unknown or not outputs:
            raise ValueError(f"outputs must be a non-empty selection of {names}, got {outputs!r}")
        rows = [cls._crash_output_rows[names.index(o)] for o in outputs]
        C = np.broadcast_to(C, shape + C.shape[-2:])[..., rows, :]
        return modal.modal_response(A, z0, C, time_array(t, min_samples=1))

    #: rows of C that are crush, velocity, acceleration of the measured mass
    _crash_output_rows = [0, 1, 2]


def _single_mass_outputs(A, m, crush_row):
    """C, D for outputs crush, velocity, acceleration; the velocity is state 1."""
    n = A.shape[-1]
    shape = A.shape[:-2]
    C = np.zeros(shape + (3, n))
    C[..., 0, :] = crush_row
    C[..., 1, 1] = 1.0
    C[..., 2, :] = A[..., 1, :]
    D = np.zeros(shape + (3, 1))
    D[..., 2, 0] = 1.0 / m
    return C, D


def _input_column(shape, n, m, row=1):
    B = np.zeros(shape + (n, 1))
    B[..., row, 0] = 1.0 / m
    return B


def _unit_velocity(shape, n, rows=(1,)):
    z = np.zeros(shape + (n,))
    for r in rows:
        z[..., r] = 1.0
    return z


def _assemble(A, m, crush_row=(1.0, 0.0, 0.0)):
    shape = A.shape[:-2]
    n = A.shape[-1]
    C, D = _single_mass_outputs(A, m, np.asarray(crush_row[:n]))
    return A, _input_column(shape, n, m), _unit_velocity(shape, n), C, D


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

    k: float
    m: float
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
        A = np.zeros(k.shape + (2, 2))
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k / m
        return _assemble(A, m)

    @classmethod
    def _elements(cls, p):
        return [("k", p["k"], np.array([1.0, 0.0]))], []

    def _tf_polynomials(self):
        return [1.0], [self.m, 0.0, self.k]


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

    k: float
    c: float
    m: float
    name = "kelvin"
    state_names = ("x", "v")

    @classmethod
    def _polynomials(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        one = np.ones_like(k / m)
        return [one], [one, c / m, k / m]

    @classmethod
    def _arrays(cls, p):
        k, c, m = p["k"], p["c"], p["m"]
        A = np.zeros(k.shape + (2, 2))
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k / m
        A[..., 1, 1] = -c / m
        return _assemble(A, m)

    @classmethod
    def _elements(cls, p):
        return [("k", p["k"], np.array([1.0, 0.0]))], [("c", p["c"], np.array([0.0, 1.0]))]

    def _tf_polynomials(self):
        return [1.0], [self.m, self.c, self.k]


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

    k: float
    c: float
    m: float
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
        A = np.zeros(k.shape + (3, 3))
        A[..., 0, 1] = 1.0
        A[..., 1, 2] = -k / m
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k / c
        return _assemble(A, m)

    @classmethod
    def _elements(cls, p):
        k, c = p["k"], p["c"]
        return ([("k", k, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([0.0, 0.0, k / c]))])

    def _tf_polynomials(self):
        return [1.0, self.k / self.c], [self.m, self.m * self.k / self.c, self.k, 0.0]


class _Hybrid(CrashModel):
    """Shared by the two hybrid (spring–spring–damper) models."""

    @property
    def coefficients(self):
        """(t, u, v) of s³ − t s² + u s − v in the paper's signs (Table 1) [1/s, 1/s², 1/s³]."""
        raise NotImplementedError

    def _tf_polynomials(self):
        t, u, v = self.coefficients
        return [1.0 / self.m, -t / self.m], [1.0, -t, u, -v]

    @staticmethod
    def _check_coefficients(t, u, v, m):
        for name, value in (("t", t), ("u", u), ("v", v)):
            if isinstance(value, bool) or not np.isfinite(float(value)):
                raise ValueError(f"coefficient {name} must be a finite number, got {value!r}")
        t, u, v, m = float(t), float(u), float(v), positive_scalar("m", m)
        for cond, ok in (("t < 0", t < 0), ("u > 0", u > 0), ("v < 0", v < 0),
                         ("u*t < v", u * t < v)):
            if not ok:
                raise ValueError(f"no positive k1, k2, c realize t={t!r}, u={u!r}, v={v!r}: "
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

    k1: float
    k2: float
    c: float
    m: float
    name = "hybrid1"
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
        A = np.zeros(k1.shape + (3, 3))
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = -k1 / m
        A[..., 1, 2] = -k2 / m
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k2 / c
        return _assemble(A, m)

    @classmethod
    def _elements(cls, p):
        k1, k2, c = p["k1"], p["k2"], p["c"]
        return ([("k1", k1, np.array([1.0, 0.0, 0.0])), ("k2", k2, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([0.0, 0.0, k2 / c]))])

    @property
    def coefficients(self):
        return (-self.k2 / self.c, (self.k1 + self.k2) / self.m,
                -self.k1 * self.k2 / (self.c * self.m))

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

    k1: float
    k2: float
    c: float
    m: float
    name = "hybrid2"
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
        A = np.zeros(k1.shape + (3, 3))
        A[..., 0, 0] = -k1 / c
        A[..., 0, 2] = k2 / c
        A[..., 1, 2] = -k2 / m
        A[..., 2, 0] = k1 / c
        A[..., 2, 1] = 1.0
        A[..., 2, 2] = -k2 / c
        return _assemble(A, m, crush_row=(1.0, 0.0, 1.0))

    @classmethod
    def _elements(cls, p):
        k1, k2, c = p["k1"], p["k2"], p["c"]
        return ([("k1", k1, np.array([1.0, 0.0, 0.0])), ("k2", k2, np.array([0.0, 0.0, 1.0]))],
                [("c", c, np.array([-k1 / c, 0.0, k2 / c]))])

    @property
    def coefficients(self):
        return (-(self.k1 + self.k2) / self.c, self.k2 / self.m,
                -self.k1 * self.k2 / (self.c * self.m))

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

    def equivalent(self):
        """The dynamically equivalent `Hybrid1` (same transfer function), (7)–(9)."""
        return Hybrid1.from_coefficients(*self.coefficients, m=self.m)


@dataclass(frozen=True, repr=False)
class TwoMass(CrashModel):
    """Two-mass model: barrier —(k1 ∥ c1)— m1 —(k2 ∥ c2)— m2 (paper (1), (2)).

    m1 is the front structure, m2 the passenger compartment (where the
    accelerometer sits); both start at v0. The crash response's ``crush``,
    ``velocity``, ``acceleration`` are those of m2; ``x1``, ``v1``, ``a1`` and
    ``relative_crush`` (x2 − x1) are extra outputs.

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

    m1: float
    m2: float
    k1: float
    k2: float
    c1: float
    c2: float
    name = "two-mass"
    state_names = ("x1", "v1", "x2", "v2")
    input_names = ("F1", "F2")
    output_names = ("x1", "x2", "v1", "v2", "a1", "a2")
    _crash_output_rows = [1, 3, 5, 0, 2, 4]

    @property
    def total_mass(self):
        return self.m1 + self.m2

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
        shape = m1.shape
        A = np.zeros(shape + (4, 4))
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
        B = np.zeros(shape + (4, 2))
        B[..., 1, 0] = 1.0 / m1
        B[..., 3, 1] = 1.0 / m2
        C = np.zeros(shape + (6, 4))
        C[..., 0, 0] = C[..., 1, 2] = C[..., 2, 1] = C[..., 3, 3] = 1.0
        C[..., 4, :] = A[..., 1, :]
        C[..., 5, :] = A[..., 3, :]
        D = np.zeros(shape + (6, 2))
        D[..., 4, 0] = 1.0 / m1
        D[..., 5, 1] = 1.0 / m2
        return A, B, _unit_velocity(shape, 4, rows=(1, 3)), C, D

    @classmethod
    def _elements(cls, p):
        return ([("k1", p["k1"], np.array([1.0, 0, 0, 0])), ("k2", p["k2"], np.array([-1.0, 0, 1, 0]))],
                [("c1", p["c1"], np.array([0, 1.0, 0, 0])), ("c2", p["c2"], np.array([0, -1.0, 0, 1]))])

    @property
    def coefficients(self):
        """(t, u, v, w) of s⁴ + t s³ + u s² + v s + w (Section 2.2, u without the misprint)."""
        m1, m2, k1, k2, c1, c2 = self.m1, self.m2, self.k1, self.k2, self.c1, self.c2
        mm = m1 * m2
        return ((m1 * c2 + m2 * (c1 + c2)) / mm, (m1 * k2 + m2 * (k1 + k2) + c1 * c2) / mm,
                (k1 * c2 + k2 * c1) / mm, k1 * k2 / mm)

    def _tf_polynomials(self):
        return None, [1.0, *self.coefficients]

    def tf(self):
        """2×2 transfer function from the forces on m1, m2 [N] to crushes x1, x2 [m]."""
        m1, m2, k1, k2, c1, c2 = self.m1, self.m2, self.k1, self.k2, self.c1, self.c2
        den = list(m1 * m2 * np.array([1.0, *self.coefficients]))
        coupling = [c2, k2]
        num = [[[m2, c2, k2], coupling], [coupling, [m1, c1 + c2, k1 + k2]]]
        return ct.tf(num, [[den, den], [den, den]], inputs=list(self.input_names),
                     outputs=["x1", "x2"], name=self.name)

    def _crash_rows(self, v0, t):
        A, _, z1, C, _ = self._system
        return modal.modal_response(A, v0 * z1, C[self._crash_output_rows], t, poles=self.poles())


class CrashResponse(Kinematics):
    """Exact crash response of a model: kinematics, metrics and energies.

    A `crashctl.Kinematics` (so ``.plot()``, ``.to_pandas()``, ``.metrics``,
    ``.max_crush``, ...) with the model's states and energy bookkeeping.

    Attributes
    ----------
    model : CrashModel
    model_states : ndarray, shape (n_states, T)
        The physical states (named by ``model.state_names``).
    """

    def __init__(self, model, v0, t):
        A, _, z1, C, _ = model._system
        states = model._free_states(v0, t)
        rows = C[model._crash_output_rows] @ states
        extra = {}
        if isinstance(model, TwoMass):
            extra = {"x1": rows[3], "v1": rows[4], "a1": rows[5], "relative_crush": rows[0] - rows[3]}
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
        """Zero of the `order`-th derivative next to samples i, i + 1 (Newton, bisection-safe).

        The bracket is widened by a sample on each side, since the sampled
        sign change can sit on a sample whose exact value has the other sign.
        """
        t = self.time
        lo, hi = t[max(i - 1, 0)], t[min(i + 2, t.size - 1)]
        f_lo, f_hi = self._exact([lo, hi], order)
        if np.sign(f_lo) == np.sign(f_hi):
            return guess
        x = guess if lo < guess < hi else 0.5 * (lo + hi)
        # below the rounding of the modal sum Newton only dithers
        R = self._crush_residues
        if R is not None:
            poles = self.model.poles()
            noise = 4 * np.finfo(float).eps * float(
                np.abs(R * poles ** order * np.exp(poles * lo)).sum())
        else:
            noise = 4 * np.finfo(float).eps * max(abs(f_lo), abs(f_hi))
        for _ in range(60):
            f, df = self._exact(x, order)[0], self._exact(x, order + 1)[0]
            if abs(f) <= noise:
                return x
            if np.sign(f) == np.sign(f_lo):
                lo, f_lo = x, f
            else:
                hi = x
            new = x - f / df if df != 0 else 0.5 * (lo + hi)
            if not lo < new < hi:
                new = 0.5 * (lo + hi)
            if abs(new - x) <= 1e-15 * abs(x):
                return new
            x = new
        return x

    @cached_property
    def metrics(self):
        """Crash metrics with every event refined on the exact solution.

        The events are first located between samples (as for a measured
        pulse), then the velocity zero, the end of deceleration and the jerk
        zero at the peak deceleration are found by Newton steps on the modal
        solution itself, so the metrics do not depend on the time grid.
        """
        m = Kinematics.metrics.func(self)
        t = self.time
        if not np.isfinite(m.time_of_max_crush):
            return m
        i = min(int(np.searchsorted(t, m.time_of_max_crush)) - 1, t.size - 2)
        t_m = self._zero(1, i, m.time_of_max_crush)
        changes = {"time_of_max_crush": t_m, "max_crush": float(self._exact(t_m, 0)[0])}
        stop = t.size
        if np.isfinite(m.separation_time):
            j = min(int(np.searchsorted(t, m.separation_time)) - 1, t.size - 2)
            t_s = self._zero(2, j, m.separation_time)
            v_r = float(self._exact(t_s, 1)[0])
            e = abs(v_r) / self.v0
            changes.update(separation_time=t_s, rebound_velocity=v_r, restitution=e,
                           delta_v=self.v0 + abs(v_r), mean_deceleration=(self.v0 + abs(v_r)) / t_s)
            if self.mass is not None:
                changes["energy_dissipated"] = (1 - e * e) * m.energy_absorbed
            stop = j + 2
        k = int(np.argmin(self.acceleration[:stop]))
        if 0 < k < stop - 1:
            jerk = self._exact([t[k - 1], t[k + 1]], 3)
            if jerk[0] < 0 < jerk[1]:
                t_p = self._zero(3, k, t[k])
                changes.update(time_of_peak_deceleration=t_p,
                               peak_deceleration=float(-self._exact(t_p, 2)[0]))
        return dataclasses.replace(m, **changes)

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
    def initial_energy(self):
        """½ M v0² [J], the energy to absorb (M the total mass)."""
        return 0.5 * self.model.total_mass * self.v0 ** 2

    @property
    def kinetic_energy(self):
        """Kinetic energy of the mass(es) [J]."""
        if isinstance(self.model, TwoMass):
            return 0.5 * (self.model.m1 * self.output("v1") ** 2 + self.model.m2 * self.velocity ** 2)
        return 0.5 * self.model.m * self.velocity ** 2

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

    def energies(self):
        """All energy histories [J] as a dict (kinetic, stored and dissipated per element)."""
        out = {"kinetic": self.kinetic_energy, "absorbed": self.absorbed_energy}
        out.update({f"spring {k}": v for k, v in self.spring_energy.items()})
        out.update({f"damper {k}": v for k, v in self.damper_energy.items()})
        return out


MODELS = {cls.name: cls for cls in (SpringMass, Kelvin, Maxwell, Hybrid1, Hybrid2, TwoMass)}


def get_model(model):
    """Return the model class for a class or a name such as ``"hybrid1"`` or ``"two-mass"``.

    Examples
    --------
    >>> get_model("kelvin").__name__
    'Kelvin'
    """
    if isinstance(model, type) and issubclass(model, CrashModel) and model in MODELS.values():
        return model
    if isinstance(model, CrashModel):
        return type(model)
    key = str(model).strip().lower().replace("_", "-").replace(" ", "-")
    aliases = {"springmass": "spring-mass", "twomass": "two-mass", "hybrid-1": "hybrid1",
               "hybrid-2": "hybrid2"}
    key = aliases.get(key, key)
    if key not in MODELS:
        raise ValueError(f"unknown model {model!r}; expected one of {', '.join(MODELS)}")
    return MODELS[key]
