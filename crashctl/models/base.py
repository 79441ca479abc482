"""The model protocol: declared parameters, one state-space source, derived systems.

A crashctl model is a frozen dataclass whose fields are declared with
`parameter` (role, unit, physical bounds, whether a fit holds it) and whose
dynamics are stated once, by `CrashModel._arrays`: the state matrix A, the
input column(s) B, the initial state per unit impact speed, and the output
rows C, D. Everything else is derived from that source — the crush
polynomials (`crash_polynomials`, which feed the compiled fit and sweep
kernels), the transfer function, the poles, the exact modal responses — or,
where a model keeps a faster closed form, checked against it by a test.
Energies come from the declared elements (`_elements`). A subclass with a
``name`` registers itself in `crashctl.MODELS`.
"""

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from .. import modal
from .._validation import positive_array, positive_scalar, time_array
from ..defaults import MAX_SAMPLES, RESPONSE_SAMPLES, SAMPLES_PER_PERIOD
from ..errors import ModelError
from ..metrics import separation_time, time_of_max_crush
from . import events
from .registry import MODELS

__all__ = ["Parameter", "parameter", "CrashModel", "ROLES"]

#: parameter roles and their SI units
ROLES = {"stiffness": "N/m", "damping": "N·s/m", "mass": "kg", "other": ""}

_META = "crashctl"


@dataclass(frozen=True)
class Parameter:
    """The declaration of one model parameter.

    Attributes
    ----------
    name : str
    role : {'stiffness', 'damping', 'mass', 'other'}
    unit : str
        SI unit (from the role unless given).
    description : str
    lower, upper : float
        Physical bounds; a value must satisfy ``lower < value < upper``.
    fixed : bool
        Whether a fit holds it instead of searching it (the masses: a fit
        takes the test's mass, and splits it where a model has several).
    """

    name: str
    role: str
    unit: str
    description: str = ""
    lower: float = 0.0
    upper: float = np.inf
    fixed: bool = False

    def check(self, value):
        """`value` as a float, or a `ModelError` naming the parameter and its bounds.

        Parameters
        ----------
        value : float
            The value to check.
        """
        value = positive_scalar(self.name, value) if self.lower >= 0 else float(value)
        if not self.lower < value < self.upper:
            raise ModelError(f"{self.name} must lie between {self.lower:g} and {self.upper:g} "
                             f"{self.unit}, got {value!r}")
        return value


def parameter(role, description="", *, unit=None, lower=0.0, upper=np.inf, fixed=None):
    """Declare a model parameter (a dataclass field carrying its `Parameter`).

    Parameters
    ----------
    role : {'stiffness', 'damping', 'mass', 'other'}
    description : str, optional
    unit : str, optional
        Default: the role's SI unit.
    lower, upper : float, optional
        Physical bounds (exclusive), default positive.
    fixed : bool, optional
        Held by a fit; default True for masses.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> f = parameter("stiffness", "front spring")
    >>> f.metadata["crashctl"]["role"]
    'stiffness'
    """
    if role not in ROLES:
        raise ModelError(f"unknown parameter role {role!r}; expected one of {', '.join(ROLES)}")
    meta = dict(role=role, unit=ROLES[role] if unit is None else unit, description=description,
                lower=float(lower), upper=float(upper),
                fixed=(role == "mass") if fixed is None else bool(fixed))
    return dataclasses.field(metadata={_META: meta})


class CrashModel:
    """The protocol every lumped-parameter model follows (not instantiated directly).

    A subclass declares ``name`` (and optional ``aliases``), its parameters
    with `parameter`, ``state_names``, and `_arrays` (and `_elements` for the
    energies). Optional class attributes say how the rest of crashctl treats
    it: ``measured`` (which mass a crash response and a fit refer to, when
    there are several), ``mass_velocities`` (the state holding each mass's
    velocity, for the kinetic energy), ``in_compare`` (whether `crashctl.compare`
    fits it on its own by default), ``compare_two_phase`` (whether it fits
    it as a two-phase loading law by default),
    ``unloads`` (what unloads in a two-phase model: ``"structure"`` or
    ``"front"``).
    """

    name = None
    aliases = ()
    #: state names of `ss` (physical: crush, velocity, element deflections, ...)
    state_names = ()
    input_names = ("F",)
    output_names = ("crush", "velocity", "acceleration")
    #: rows of C that are crush, velocity, acceleration of the measured mass (then extras)
    _crash_output_rows = (0, 1, 2)
    #: names of further rows of `_crash_output_rows`, kept in a crash response
    extra_outputs = ()
    measured = None
    mass_velocities = {"m": 1}
    compare_two_phase = False
    in_compare = True
    unloads = "structure"
    #: whether the dynamics are linear (state space `_arrays`): what tf/ss, the modal
    #: kernels, sweeps and the compiled linear fitter need (`crashctl.models.nonlinear`
    #: models say False)
    linear = True

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.__dict__.get("name"):
            MODELS.register(cls)

    def __post_init__(self):
        for spec in self.parameter_specs():
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))

    # -- parameters -------------------------------------------------------
    @classmethod
    def parameter_specs(cls):
        """The declared parameters (`Parameter`), in constructor order."""
        specs = cls.__dict__.get("_specs")
        if specs is None:
            # fields declared without `parameter` are data (a tabulated law's table)
            specs = tuple(Parameter(name=f.name, **f.metadata[_META])
                          for f in dataclasses.fields(cls) if _META in f.metadata)
            cls._specs = specs
        return specs

    @classmethod
    def parameter_names(cls):
        """Names of the physical parameters, in constructor order."""
        return tuple(s.name for s in cls.parameter_specs())

    @classmethod
    def parameters_with_role(cls, role):
        """Names of the parameters of one role (``"stiffness"``, ``"damping"``, ``"mass"``).

        Parameters
        ----------
        role : {"stiffness", "damping", "mass", "other"}
        """
        return tuple(s.name for s in cls.parameter_specs() if s.role == role)

    @property
    def parameters(self):
        """The physical parameters as a dict name → value (SI units)."""
        return {name: getattr(self, name) for name in self.parameter_names()}

    def replace(self, **changes):
        """A new, validated model with some parameters changed.

        Parameters
        ----------
        **changes : float
            New values of parameters by name (SI units).

        Examples
        --------
        >>> from crashctl import Kelvin
        >>> Kelvin(k=4e5, c=2e4, m=1500.0).replace(m=1800.0)
        Kelvin(k=400000, c=20000, m=1800)
        """
        unknown = set(changes) - set(self.parameter_names())
        if unknown:
            raise ModelError(f"{type(self).__name__} has no parameter {', '.join(sorted(unknown))}; "
                             f"its parameters are {', '.join(self.parameter_names())}")
        return dataclasses.replace(self, **changes)

    def to_json(self, indent=2):
        """The model as JSON: its registered name and parameters (`crashctl.load_model` reads it).

        Parameters
        ----------
        indent : int or None, optional
            Indentation of the JSON text.

        Returns
        -------
        str

        Examples
        --------
        >>> from crashctl import Kelvin, load_model
        >>> load_model(Kelvin(k=4e5, c=2e4, m=1500.0).to_json()) == Kelvin(k=4e5, c=2e4, m=1500.0)
        True
        """
        from .serialize import to_json

        return to_json(self, indent=indent)

    @property
    def total_mass(self):
        """Total mass [kg]."""
        return float(sum(getattr(self, n) for n in self.parameters_with_role("mass")))

    def __repr__(self):
        args = ", ".join(f"{k}={v:.6g}" for k, v in self.parameters.items())
        return f"{type(self).__name__}({args})"

    # -- derived quantities a model may offer ------------------------------------
    @property
    def coefficients(self):
        """Characteristic coefficients in the model's own convention, or None."""
        return None

    @property
    def constraints(self):
        """Conditions on the coefficients and whether they hold (empty if none)."""
        return {}

    def equivalents(self):
        """Dynamically equivalent models by name (the model itself included), or {}."""
        return {}

    def fit_notes(self):
        """Sentences on degenerate limits a fitted model is close to."""
        return []

    # -- the single source: state space ---------------------------------------------
    @classmethod
    def _arrays(cls, p):
        """A, B, initial state per unit v0, output C, D for parameter arrays `p`.

        Must accept complex parameter arrays (complex-step derivatives).
        """
        raise NotImplementedError

    @classmethod
    def _elements(cls, p):
        """Springs [(name, k, s)] with deflection s·z and dampers [(name, c, d)] with rate d·z."""
        raise NotImplementedError

    @classmethod
    def _polynomials(cls, p):
        """Numerator and monic denominator of the crush per unit v0, from `_arrays`.

        A model may override this with a cheaper closed form; a test checks
        it against this derivation.
        """
        A, _, z1, C, _ = cls._arrays(p)
        return state_space_polynomials(A, z1, C[..., cls._crash_output_rows[0], :])

    @classmethod
    def crash_polynomials(cls, **params):
        """Numerator and monic denominator of the measured mass's crush per unit v0.

        X(s) = v0 N(s) / D(s). Coefficients are highest power first, with the
        parameters' broadcast shape in front. Plain arithmetic on the
        parameters, so complex arguments give complex-step derivatives.

        Parameters
        ----------
        **params : float or array_like
            The model's parameters (SI units), broadcastable; complex values allowed.

        Examples
        --------
        >>> from crashctl import Kelvin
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
            acceleration [m/s²] (of each mass where there are several).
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
        return self.crush_tf()

    def crush_tf(self):
        """SISO transfer function from the force on the measured mass [N] to its crush [m].

        The crush per unit impact speed is N(s)/D(s); an impact is an impulse
        of momentum m v0, so the force-to-crush transfer function is N/(m D).
        """
        num, den = (np.asarray(a, float) for a in self.crash_polynomials(**self.parameters))
        mass = getattr(self, self.measured or "m")
        return ct.tf(num / mass, den, inputs=[self.input_names[-1]], outputs=["crush"],
                     name=self.name)

    def characteristic_polynomial(self):
        """Monic characteristic polynomial coefficients, highest power first."""
        return np.asarray(self.crash_polynomials(**self.parameters)[1], dtype=float)

    def poles(self):
        """Poles [1/s], sorted by real then imaginary part.

        The roots of the characteristic polynomial, so that a structural zero
        pole (a permanent set) is exactly zero rather than an eigenvalue of
        the state matrix perturbed by rounding.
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

    def _crash_rows(self, v0, t):
        A, _, z1, C, _ = self._system
        return modal.modal_response(A, v0 * z1, C[list(self._crash_output_rows)], t,
                                    poles=self.poles())

    def kinetic_energy_of(self, states):
        """Kinetic energy [J] of the masses for state histories `states` (n_states, T).

        Parameters
        ----------
        states : ndarray, shape (n_states, T)
            State histories (``state_names``).
        """
        return sum(0.5 * getattr(self, m) * states[i] ** 2 for m, i in self.mass_velocities.items())

    def response_extras(self, rows):
        """Further named outputs of a crash response from its output rows (default none).

        Parameters
        ----------
        rows : ndarray, shape (len(_crash_output_rows), T)
            The output rows of a crash response.
        """
        return dict(zip(self.extra_outputs, rows[3:]))

    def default_time(self, v0, n=None):
        """A time grid [s] from impact through separation and the start of the rebound.

        The grid covers 1.25 × the separation time, the end of deceleration
        after the maximum crush, both found on the exact solution however
        late they come (where poles nearly repeat, a horizon that doubles
        until the sampled response shows them). A model that never
        separates (e.g. an overdamped Maxwell model settling at a permanent
        crush) is followed until its slowest mode has decayed. By default
        2001 samples, more where the fastest oscillation would otherwise get
        fewer than 16 a period (at most 100 001), so that the sampled events
        start next to the exact ones.

        Parameters
        ----------
        v0 : float
            Impact speed [m/s].
        n : int, optional
            Number of samples (default: as above).
        """
        p = self.poles()

        def grid(span):
            if n is not None:
                return np.linspace(0.0, span, n)
            per_period = SAMPLES_PER_PERIOD * span * np.abs(p.imag).max() / (2 * np.pi)
            return np.linspace(0.0, span,
                               int(min(max(RESPONSE_SAMPLES, per_period + 1), MAX_SAMPLES)))

        fastest = np.abs(p).max()
        # the structural zero pole (a permanent set) is exactly zero; every other decays
        slowest = np.abs(p[np.abs(p) > 0]).min()
        limit = 30.0 / slowest
        exact = events.exact_metrics(self, v0)
        if exact is not None:
            # the events themselves say how far to go, however slow the structure
            if np.isfinite(exact["separation_time"]):
                return grid(1.25 * exact["separation_time"])
            if np.isfinite(exact["time_of_max_crush"]):
                return grid(max(1.25 * exact["time_of_max_crush"], limit))
            return grid(limit)
        horizon = 2 * np.pi / fastest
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
        from .response import CrashResponse

        v0 = positive_scalar("v0", v0)
        t = self.default_time(v0) if t is None else time_array(t)
        if t[0] < 0:
            raise ModelError(f"crash times must be >= 0 (t = 0 is first contact), got t[0] = {t[0]}")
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
            (of the measured mass), in this order.
        **params : array_like
            The model's parameters as broadcastable arrays (SI units).

        Returns
        -------
        ndarray, shape (..., len(outputs), T)
            Crush [m], velocity [m/s], acceleration [m/s²] as requested.

        Examples
        --------
        >>> import numpy as np
        >>> from crashctl import Kelvin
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
            raise ModelError(f"outputs must be a non-empty selection of {names}, got {outputs!r}")
        rows = [cls._crash_output_rows[names.index(o)] for o in outputs]
        C = np.broadcast_to(C, shape + C.shape[-2:])[..., rows, :]
        return modal.modal_response(A, z0, C, time_array(t, min_samples=1))


# ---------------------------------------------------------------------------
# helpers for the models' `_arrays`

def zeros(p, *dims):
    """Zeros of the parameters' broadcast shape + `dims`, complex if a parameter is."""
    values = list(p.values())
    shape = np.broadcast_shapes(*(np.shape(v) for v in values))
    return np.zeros(shape + dims, np.result_type(float, *values))


def single_mass_system(A, m, crush_row):
    """A, B, unit initial velocity, C, D of a single-mass model whose velocity is state 1.

    Outputs crush (``crush_row`` · z), velocity and acceleration (row 1 of A,
    plus F/m).
    """
    shape, n = A.shape[:-2], A.shape[-1]
    C = np.zeros(shape + (3, n), A.dtype)
    C[..., 0, :] = np.asarray(crush_row, float)[:n]
    C[..., 1, 1] = 1.0
    C[..., 2, :] = A[..., 1, :]
    D = np.zeros(shape + (3, 1), A.dtype)
    D[..., 2, 0] = 1.0 / m
    B = np.zeros(shape + (n, 1), A.dtype)
    B[..., 1, 0] = 1.0 / m
    z = np.zeros(shape + (n,))
    z[..., 1] = 1.0
    return A, B, z, C, D


def state_space_polynomials(A, z, c):
    """Numerator and monic denominator of c (sI − A)⁻¹ z, vectorised over leading axes.

    Faddeev–LeVerrier: det(sI − A) = Σ d_k s^(n−k) and adj(sI − A) =
    Σ M_k s^(n−1−k) with M_0 = I, M_k = A M_(k−1) + d_k I, d_k =
    −tr(A M_(k−1))/k: matrix products and traces only, so complex
    parameters give complex-step derivatives. Leading numerator terms that
    vanish exactly (the relative degree) are dropped, and a state no other
    state depends on (an all-zero column of A, e.g. a damper's permanent
    stroke) makes the constant term exactly zero.

    Returns
    -------
    num, den : list of ndarray
        Coefficients, highest power first.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-400.0, -8.0]])
    >>> num, den = state_space_polynomials(A, np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    >>> [float(a) for a in num], [float(a) for a in den]
    ([1.0], [1.0, 8.0, 400.0])
    """
    n = A.shape[-1]
    eye = np.eye(n)
    M = np.broadcast_to(eye, A.shape).astype(A.dtype)
    den = [np.ones(A.shape[:-2])]
    num = [np.einsum("...i,...ij,...j->...", c, M, z)]
    for k in range(1, n + 1):
        AM = A @ M
        d = -np.trace(AM, axis1=-2, axis2=-1) / k
        den.append(d)
        if k < n:
            M = AM + d[..., None, None] * eye
            num.append(np.einsum("...i,...ij,...j->...", c, M, z))
    structural = np.all(A == 0, axis=-2).any(axis=-1)
    den[-1] = np.where(structural, 0.0, den[-1])
    while len(num) > 1 and np.all(num[0] == 0):
        num.pop(0)
    return num, den
