"""Measured crash pulses: an immutable acceleration record with its metadata.

A `Pulse` holds the acceleration of one accelerometer channel (or the mean of
several) in m/s², on its time base [s], with the impact speed and mass of the
test when known and a `ChannelInfo` describing where the signal came from and
what has been done to it. Every processing step (bias removal, CFC filtering,
trimming, sign change) returns a new pulse and is recorded in
``pulse.channel.history``; `Pulse.integrate` turns the pulse into the
`crashctl.kinematics.Kinematics` shared with the models, so a test and a model
are compared with the very same metrics.

Sign convention (DESIGN §2): channels follow SAE J211 vehicle axes, X forward,
so the pulse of a frontal crash is negative and is already the vehicle's
acceleration in crashctl's convention (crush toward the barrier, velocity
starting at ``v0 > 0``). For a rear impact, flip it with ``with_sign(-1)``.
"""

import dataclasses
import numbers
import os
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.integrate import cumulative_trapezoid, trapezoid

from ._validation import positive_scalar, sample_array, time_array
from .errors import CrashDataError
from .filters import cfc_filter
from .kinematics import Kinematics
from .units import G0, parse_quantity

__all__ = ["ChannelInfo", "Pulse"]

# Largest distance of a sample time from the uniform grid through the first and
# last samples, as a fraction of the step, still counted as uniform sampling:
# loose enough for times printed with few decimals (1/30 kHz with 6 decimals is
# 1.5 %), tight enough to catch a dropped or duplicated sample (100 %).
UNIFORM_TOLERANCE = 0.05


def uniform_grid_deviation(time):
    """Mean step and worst deviation from a uniform grid of a time array.

    Returns ``(dt, index, deviation)``: the mean step ``(t[-1] - t[0]) / (n - 1)``
    [s], the sample farthest from ``t[0] + i dt`` and its distance from it as
    a fraction of ``dt``.
    """
    t = np.asarray(time, dtype=float)
    n = t.size
    dt = (t[-1] - t[0]) / (n - 1)
    dev = np.abs(t - (t[0] + dt * np.arange(n))) / dt
    i = int(np.argmax(dev))
    return float(dt), i, float(dev[i])


def _optional_quantity(name, value, quantity, unit):
    """None, a positive number in SI, or a string with a unit such as '57.09 km/h'."""
    if value is None:
        return None
    if isinstance(value, str):
        value = parse_quantity(value, quantity, unit)
    return positive_scalar(name, value)


def _frozen(arr):
    arr = np.array(arr, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


#: the history step of a pulse trimmed to start at impact, the end of its preparation
_TRIMMED_AT_IMPACT = "trimmed to t >= 0 s"


@dataclass(frozen=True)
class ChannelInfo:
    """Where a pulse came from and what has been done to it.

    Parameters
    ----------
    code : str
        Channel identifier in its source: the NHTSA curve number (``'093'``),
        the ISO-MME channel code (``'10VEHC000000ACXD'``) or a column name.
    name : str
        Description of the channel (``'LEFT REAR SEAT CROSSMEMBER X'``).
    unit : str
        The unit of the values in the source file (``"G'S"``, ``'g'``,
        ``'m/s**2'``); the pulse itself is always in m/s².
    location : str
        Sensor location code in the source (NHTSA attachment such as
        ``'FLLR'``, ISO-MME ``Location``).
    axis : str
        Measuring axis or direction (``'XG'``, ``'X'``).
    filter_class : float or None
        CFC class applied so far (None: unfiltered, apart from any
        anti-aliasing prefilter of the data acquisition).
    sample_interval : float or None
        Sample interval declared by the source [s].
    test : str
        Test number or name.
    status : str
        Channel status in the source (NHTSA ``'P'`` primary / ``'R'`` redundant).
    history : tuple of str
        Processing steps applied, oldest first.

    Examples
    --------
    >>> info = ChannelInfo(code="093", name="LEFT REAR SEAT CROSSMEMBER X", unit="G'S")
    >>> info.with_step("CFC 60").history
    ('CFC 60',)
    """

    code: str = ""
    name: str = ""
    unit: str = "m/s**2"
    location: str = ""
    axis: str = ""
    filter_class: float | None = None
    sample_interval: float | None = None
    test: str = ""
    status: str = ""
    history: tuple = ()

    def __post_init__(self):
        for key in ("code", "name", "unit", "location", "axis", "test", "status"):
            value = getattr(self, key)
            if not isinstance(value, str):
                raise TypeError(f"ChannelInfo.{key} must be a str, got {value!r}")
        for key in ("filter_class", "sample_interval"):
            value = getattr(self, key)
            if value is not None:
                object.__setattr__(self, key, positive_scalar(f"ChannelInfo.{key}", value))
        history = self.history
        if isinstance(history, str) or not all(isinstance(h, str) for h in history):
            raise TypeError(f"ChannelInfo.history must be a sequence of str, got {history!r}")
        object.__setattr__(self, "history", tuple(history))

    def replace(self, **changes):
        """A copy with some fields changed.

        Parameters
        ----------
        **changes
            New values of fields by name.
        """
        return dataclasses.replace(self, **changes)

    def with_step(self, step):
        """A copy with `step` appended to the processing history.

        Parameters
        ----------
        step : str
            What was done to the channel (e.g. ``"CFC 60"``).
        """
        return dataclasses.replace(self, history=self.history + (str(step),))

    @property
    def label(self):
        """Short text naming the channel, for plots and messages."""
        return " ".join(s for s in (self.code, self.name) if s) or "pulse"


@dataclass(frozen=True, eq=False, repr=False)
class Pulse:
    """An immutable measured crash pulse (acceleration in m/s² versus time).

    Parameters
    ----------
    time : array_like
        Strictly increasing time [s], t = 0 at first contact; pre-trigger
        samples (t < 0) are allowed. Filtering needs uniform sampling.
    acceleration : array_like
        Acceleration [m/s²] in the vehicle's X direction (SAE J211: negative
        while a frontal crash stops the car). Use `Pulse.from_g` for data in g.
    v0 : float or str, optional
        Impact speed [m/s] (or a string with a unit, ``'57.09 km/h'``);
        needed to integrate.
    mass : float or str, optional
        Test mass [kg] (or ``'1719 kg'``); needed for the energies.
    channel : ChannelInfo, optional
        Channel metadata and processing history.
    source : str or path-like, optional
        The file the pulse was read from.

    Attributes
    ----------
    acceleration_g : ndarray
        The acceleration in g.
    dt, sampling_rate : float
        Sample interval [s] and rate [Hz] (uniform sampling only).
    metrics : CrashMetrics
        The crash metrics of `integrate` (needs `v0`).

    Examples
    --------
    A half-sine pulse of 20 g peak and 100 ms, from 10 m/s:

    >>> import numpy as np
    >>> t = np.arange(-100, 1500) * 1e-4
    >>> a = np.where((t >= 0) & (t <= 0.1), -20 * np.sin(np.pi * t / 0.1), 0.0)
    >>> p = Pulse.from_g(t, a, v0=10.0, mass=1500.0)
    >>> p.sampling_rate
    10000.0
    >>> m = p.prepare(cfc=60).metrics
    >>> round(m.peak_deceleration_g, 1), round(m.time_of_max_crush, 4)
    (20.0, 0.0706)
    """

    time: np.ndarray
    acceleration: np.ndarray
    v0: float | None = None
    mass: float | None = None
    channel: ChannelInfo = field(default_factory=ChannelInfo)
    source: str | None = None

    def __post_init__(self):
        time = time_array(self.time)
        acc = sample_array("acceleration", self.acceleration, time.size)
        object.__setattr__(self, "time", _frozen(time))
        object.__setattr__(self, "acceleration", _frozen(acc))
        object.__setattr__(self, "v0", _optional_quantity("v0", self.v0, "speed", "m/s"))
        object.__setattr__(self, "mass", _optional_quantity("mass", self.mass, "mass", "kg"))
        if not isinstance(self.channel, ChannelInfo):
            raise TypeError(f"channel must be a ChannelInfo, got {type(self.channel).__name__}")
        if self.source is not None:
            if not isinstance(self.source, (str, os.PathLike)):
                raise TypeError(f"source must be a str or path, got {self.source!r}")
            object.__setattr__(self, "source", os.fspath(self.source))

    @classmethod
    def from_g(cls, time, acceleration_g, **kwargs):
        """Make a pulse from an acceleration in g (the unit most data is in).

        Keyword arguments are those of `Pulse`; the channel's unit defaults to g.

        Parameters
        ----------
        time : array_like
            Sample times [s].
        acceleration_g : array_like
            Acceleration [g].
        **kwargs
            Passed to `Pulse`.

        Examples
        --------
        >>> p = Pulse.from_g([0.0, 0.001, 0.002], [0.0, -1.0, 0.0])
        >>> float(p.acceleration[1])
        -9.80665
        """
        kwargs.setdefault("channel", ChannelInfo(unit="g"))
        return cls(time, np.asarray(acceleration_g, dtype=float) * G0, **kwargs)

    def _replace(self, **changes):
        return dataclasses.replace(self, **changes)

    # ---- views -------------------------------------------------------------

    def __len__(self):
        return int(self.time.size)

    def __repr__(self):
        parts = [f"{len(self)} samples", f"t = {self.time[0]:.6g} ... {self.time[-1]:.6g} s"]
        if self.is_uniform:
            parts.append(f"dt = {self.dt:.6g} s")
        parts.append(f"min {self.acceleration_g.min():.4g} g")
        parts.append("v0 unknown" if self.v0 is None else f"v0 = {self.v0:.6g} m/s")
        if self.mass is not None:
            parts.append(f"mass = {self.mass:.6g} kg")
        if self.channel.code or self.channel.name:
            parts.append(f"channel {self.channel.label!r}")
        if self.channel.filter_class is not None:
            parts.append(f"CFC {self.channel.filter_class:g}")
        return f"Pulse({', '.join(parts)})"

    @property
    def acceleration_g(self):
        """Acceleration in g (``acceleration / G0``)."""
        return self.acceleration / G0

    @property
    def is_uniform(self):
        """True if the samples are uniformly spaced in time."""
        return uniform_grid_deviation(self.time)[2] <= UNIFORM_TOLERANCE

    @property
    def dt(self):
        """Sample interval [s]; ValueError if the sampling is not uniform."""
        dt, i, dev = uniform_grid_deviation(self.time)
        if dev > UNIFORM_TOLERANCE:
            steps = np.diff(self.time)
            raise CrashDataError(
                f"the pulse is not uniformly sampled: steps range from {steps.min():.6g} to "
                f"{steps.max():.6g} s and sample {i} (t = {self.time[i]:.6g} s) is "
                f"{dev:.3g} steps off the uniform grid; filtering needs uniform sampling, "
                f"resample first (for example with numpy.interp)")
        return dt

    @property
    def sampling_rate(self):
        """Sampling rate [Hz] (uniform sampling only)."""
        return float(round(1.0 / self.dt, 9))

    def _step_tolerance(self):
        # times read from text carry rounding; compare with a small fraction of a step
        return 1e-6 * float(np.median(np.diff(self.time)))

    # ---- processing ----------------------------------------------------------

    def remove_bias(self, until=0.0):
        """Subtract the mean of the samples before `until` (the pre-impact offset).

        Parameters
        ----------
        until : float, default 0.0
            End of the bias window [s]: samples with ``t < until`` are averaged.

        Returns
        -------
        Pulse

        Raises
        ------
        ValueError
            If no sample lies before `until`.

        Examples
        --------
        >>> p = Pulse.from_g([-0.002, -0.001, 0.0, 0.001], [0.5, 0.5, -10.0, 0.5])
        >>> p.remove_bias().acceleration_g.round(6).tolist()
        [0.0, 0.0, -10.5, 0.0]
        """
        until = float(until)
        mask = self.time < until - self._step_tolerance()
        if not mask.any():
            raise CrashDataError(f"no samples before t = {until:g} s (the record starts at "
                             f"{self.time[0]:g} s), so there is no pre-impact data to "
                             f"estimate the bias from; give a later `until` or skip "
                             f"bias removal")
        bias = float(self.acceleration[mask].mean())
        step = (f"bias {bias / G0:+.4g} g removed (mean of {int(mask.sum())} samples, "
                f"t < {until:g} s)")
        return self._replace(acceleration=self.acceleration - bias,
                             channel=self.channel.with_step(step))

    def filter(self, cfc=60):
        """Filter with the phaseless SAE J211-1 CFC filter (`crashctl.filters.cfc_filter`).

        Parameters
        ----------
        cfc : float, default 60
            Channel frequency class; 60 is the class for integrating vehicle
            structure accelerations to velocity and crush.

        Returns
        -------
        Pulse
            With ``channel.filter_class`` set (to the lower class if the
            pulse was already filtered).

        Raises
        ------
        ValueError
            If the sampling is not uniform or slower than ``10 * cfc``.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(2000) * 1e-4
        >>> p = Pulse(t, np.sin(2 * np.pi * 2000 * t)).filter(60)
        >>> p.channel.filter_class, bool(abs(p.acceleration[500:1500]).max() < 1e-3)
        (60.0, True)
        """
        cfc = positive_scalar("cfc", cfc)
        filtered = cfc_filter(self.acceleration, self.dt, cfc)
        old = self.channel.filter_class
        info = self.channel.replace(filter_class=cfc if old is None else min(old, cfc))
        return self._replace(acceleration=filtered,
                             channel=info.with_step(f"CFC {cfc:g} filter (SAE J211-1, phaseless)"))

    def trim(self, start=0.0, stop=None):
        """Keep the samples with ``start <= t`` (and ``t <= stop`` if given).

        Parameters
        ----------
        start : float, default 0.0
            First time kept [s]: the first sample is the first at or after it.
        stop : float, optional
            Last time kept [s].

        Returns
        -------
        Pulse

        Examples
        --------
        >>> p = Pulse([-0.001, 0.0, 0.001, 0.002], [0.0, -1.0, -2.0, 0.0])
        >>> p.trim().time.tolist(), p.trim(stop=0.001).time.tolist()
        ([0.0, 0.001, 0.002], [0.0, 0.001])
        """
        tol = self._step_tolerance()
        keep = self.time >= float(start) - tol
        if stop is not None:
            if float(stop) <= float(start):
                raise CrashDataError(f"trim: stop = {stop!r} s must be after start = {start!r} s")
            keep &= self.time <= float(stop) + tol
        if keep.sum() < 2:
            raise CrashDataError(f"trim to [{start}, {stop}] s leaves {int(keep.sum())} sample(s) of "
                             f"the record [{self.time[0]:g}, {self.time[-1]:g}] s; need at least 2")
        rng = f"t >= {float(start):g} s" + ("" if stop is None else f", t <= {float(stop):g} s")
        # the preparation's last step, recognised by `is_prepared`
        return self._replace(time=self.time[keep], acceleration=self.acceleration[keep],
                             channel=self.channel.with_step(f"trimmed to {rng}"))

    @property
    def is_prepared(self):
        """Whether the pulse was prepared for integration (`prepare`, or
        `crashctl.io.prepare_test`): trimmed to start at impact, so its bias,
        filter and sign were settled before.

        Examples
        --------
        >>> p = Pulse([-0.001, 0.0, 0.001, 0.002], [0.0, -1.0, -2.0, 0.0])
        >>> p.is_prepared, p.trim(0.0).is_prepared
        (False, True)
        """
        return _TRIMMED_AT_IMPACT in self.channel.history

    def with_sign(self, sign):
        """The pulse with its sign kept, flipped, or chosen automatically.

        crashctl wants the acceleration negative while the car is being
        stopped (DESIGN §2). A frontal crash measured on the SAE J211 X axis
        (forward) already is; a rear impact measured the same way is positive
        and needs ``with_sign(-1)``.

        Parameters
        ----------
        sign : {1, -1, 'auto'}
            Factor applied to the acceleration. ``'auto'`` flips the pulse if
            its net velocity change over ``t >= 0`` is positive, so the
            result always slows the car down.

        Returns
        -------
        Pulse

        Examples
        --------
        >>> p = Pulse([0.0, 0.01, 0.02], [0.0, 50.0, 0.0])   # a rear impact
        >>> p.with_sign("auto").acceleration.tolist()
        [0.0, -50.0, 0.0]
        """
        if isinstance(sign, str):
            if sign != "auto":
                raise CrashDataError(f"sign must be 1, -1 or 'auto', got {sign!r}")
            keep = self.time >= -self._step_tolerance()
            if keep.sum() < 2:
                raise CrashDataError("sign='auto' needs at least 2 samples at t >= 0")
            dv = trapezoid(self.acceleration[keep], self.time[keep])
            factor = -1.0 if dv > 0 else 1.0
        elif (isinstance(sign, numbers.Real) and not isinstance(sign, bool)
              and float(sign) in (1.0, -1.0)):
            factor = float(sign)
        else:
            raise CrashDataError(f"sign must be 1, -1 or 'auto', got {sign!r}")
        if factor == 1.0:
            return self
        # 0.0 - a rather than -a: no negative zeros in the flipped record
        return self._replace(acceleration=0.0 - self.acceleration,
                             channel=self.channel.with_step("sign flipped"))

    def with_v0(self, v0):
        """The pulse with impact speed `v0` [m/s] (or a string such as ``'57.09 km/h'``).

        Parameters
        ----------
        v0 : float or str
            Impact speed [m/s], or a number with a unit (``km/h``, ``m/s``).

        Examples
        --------
        >>> round(Pulse([0.0, 0.001], [0.0, 0.0]).with_v0("36 km/h").v0, 9)
        10.0
        """
        if v0 is None:
            raise CrashDataError("v0 must be a positive speed [m/s], not None")
        return self._replace(v0=v0)

    def with_mass(self, mass):
        """The pulse with test mass `mass` [kg] (or a string such as ``'1.719 t'``).

        Parameters
        ----------
        mass : float or str
            Test mass [kg], or a number with a unit (``kg``, ``t``).

        Examples
        --------
        >>> Pulse([0.0, 0.001], [0.0, 0.0]).with_mass(1719).mass
        1719.0
        """
        if mass is None:
            raise CrashDataError("mass must be a positive mass [kg], not None")
        return self._replace(mass=mass)

    def prepare(self, cfc=60):
        """Bias removal (if there is pre-trigger data), CFC filter, trim to t >= 0.

        The usual preparation of a vehicle pulse before integration
        (DESIGN §5). The filter runs over the whole record, pre-trigger data
        included, before trimming, so that its end effects at t = 0 are small.

        Parameters
        ----------
        cfc : float or None, default 60
            Channel frequency class; None skips filtering.

        Returns
        -------
        Pulse

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(-100, 1000) * 1e-4
        >>> p = Pulse.from_g(t, np.where(t < 0, 0.2, -10.0 + 0.2)).prepare()
        >>> float(p.time[0]), len(p.channel.history)
        (0.0, 3)
        """
        pulse = self
        if (self.time < -self._step_tolerance()).any():
            pulse = pulse.remove_bias(0.0)
        if cfc is not None:
            pulse = pulse.filter(cfc)
        return pulse.trim(0.0)

    # ---- kinematics --------------------------------------------------------

    def integrate(self):
        """Velocity and crush from the acceleration, from t = 0, as `Kinematics`.

        ``v(t) = v0 + ∫₀ᵗ a dt`` and ``x(t) = ∫₀ᵗ v dt`` by the cumulative
        trapezoidal rule over the samples with t >= 0.

        Returns
        -------
        crashctl.kinematics.Kinematics
            With this pulse's `v0` and `mass`.

        Raises
        ------
        ValueError
            If `v0` is unknown, or the record does not reach back to t = 0.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.linspace(0, 0.2, 2001)
        >>> kin = Pulse(t, np.full(t.size, -100.0), v0=10.0).integrate()
        >>> round(kin.max_crush, 6), round(kin.time_of_max_crush, 6)
        (0.5, 0.1)
        """
        if self.v0 is None:
            raise CrashDataError("the pulse has no impact speed: give one with with_v0(v0) "
                             "[m/s] (or v0= when reading) before integrating")
        keep = self.time >= -self._step_tolerance()
        if keep.sum() < 2:
            raise CrashDataError(f"the pulse has fewer than 2 samples at t >= 0 (record "
                             f"[{self.time[0]:g}, {self.time[-1]:g}] s); t = 0 must be "
                             f"first contact")
        t = self.time[keep]
        first_step = t[1] - t[0]
        if t[0] > first_step * (1 + 1e-6):
            raise CrashDataError(f"the record starts at t = {t[0]:g} s, more than one sample "
                             f"after first contact (t = 0): velocity and crush would miss "
                             f"the start of the crash")
        a = self.acceleration[keep]
        v = self.v0 + cumulative_trapezoid(a, t, initial=0.0)
        x = cumulative_trapezoid(v, t, initial=0.0)
        return Kinematics(t, x, v, a, v0=self.v0, mass=self.mass,
                          title=f"Crash pulse {self.channel.label}",
                          sysname=self.channel.code or "pulse")

    @cached_property
    def metrics(self):
        """Crash metrics (`crashctl.metrics.CrashMetrics`) of `integrate`."""
        return self.integrate().metrics

    # ---- plotting ------------------------------------------------------------

    def plot(self, axes=None, *, label=None, events=True, **kwargs):
        """Plot acceleration [g] and, when `v0` is known, velocity [m/s] and crush [m].

        Parameters
        ----------
        axes : sequence of matplotlib Axes, optional
            One axes (acceleration only) or three (acceleration, velocity,
            crush) to draw into, for overlaying pulses; new ones by default.
        label : str, optional
            Legend label; default the channel label.
        events : bool, default True
            Mark the time of maximum crush and separation.
        **kwargs
            Passed to ``Axes.plot``.

        Returns
        -------
        fig : matplotlib.figure.Figure
        axes : ndarray of Axes

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(0, 0.2, 1e-4)
        >>> p = Pulse.from_g(t, -20 * np.sin(np.pi * np.minimum(t, 0.1) / 0.1), v0=10.0)
        >>> fig, axes = p.plot()
        >>> len(axes)
        3
        """
        import matplotlib.pyplot as plt

        kin = self.integrate() if self.v0 is not None else None
        nrows = 1 if kin is None else 3
        if axes is None:
            fig, axes = plt.subplots(nrows, 1, sharex=True, squeeze=False,
                                     figsize=(6.4, 2.2 * nrows + 0.6))
            axes = axes[:, 0]
        else:
            axes = np.atleast_1d(np.asarray(axes, dtype=object))
            if axes.size not in (1, 3):
                raise CrashDataError(f"axes must hold 1 or 3 Axes, got {axes.size}")
            if axes.size == 3 and kin is None:
                raise CrashDataError("velocity and crush need v0; give one with with_v0()")
            fig = axes[0].figure
            kin = kin if axes.size == 3 else None
        label = self.channel.label if label is None else label
        axes[0].plot(self.time * 1e3, self.acceleration_g, label=label, **kwargs)
        axes[0].set_ylabel("acceleration [g]")
        if kin is not None:
            axes[1].plot(kin.time * 1e3, kin.velocity, label=label, **kwargs)
            axes[1].set_ylabel("velocity [m/s]")
            axes[2].plot(kin.time * 1e3, kin.crush, label=label, **kwargs)
            axes[2].set_ylabel("crush [m]")
            if events:
                m = kin.metrics
                for ax in axes:
                    for t_event in (m.time_of_max_crush, m.separation_time):
                        if np.isfinite(t_event):
                            ax.axvline(t_event * 1e3, color="0.6", lw=0.8, ls="--")
        for ax in axes:
            ax.axhline(0.0, color="0.8", lw=0.6)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [ms]")
        axes[0].legend(loc="best", fontsize="small")
        return fig, axes
