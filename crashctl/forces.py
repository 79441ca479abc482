"""Barrier force records and force–deflection curves.

A rigid load-cell barrier measures the force the car puts on it, the sum of
the longitudinal forces of its cells. `read_barrier_force` reads that sum
from an NHTSA download, an ISO-MME test or a table and returns a
`BarrierForce`: an immutable record of the force [N], compression positive,
on its time base [s], with the channels summed, the filter class and the
processing history. Its momentum balance is the first check of a barrier
test: the impulse of the force over the contact equals the test mass times
the velocity change of the car, ``BarrierForce.impulse`` against m·ΔV.

`force_deflection` puts the force (measured, or m·(−a) where none was
measured, or a model's own barrier force) against the car's crush: the
force–deflection curve of the front structure, whose area up to the maximum
crush, ∫F dx, is the energy the barrier took, to be held against ½ m v0².
`plot_force_deflection` draws a test's curve beside models'.

Examples
--------
>>> import crashctl as cc
>>> force = cc.datasets.nhtsa_10146_barrier_force()          # 176 cells, CFC 60, t >= 0
>>> pulse = cc.datasets.nhtsa_10146()
>>> kin = pulse.integrate()
>>> t_s = kin.metrics.separation_time
>>> ratio = force.impulse(stop=t_s) / (pulse.mass * kin.metrics.delta_v)
>>> bool(abs(ratio - 1) < 0.05)                          # momentum balance within 5 %
True
"""

import dataclasses
import numbers
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np
from scipy.integrate import cumulative_trapezoid, trapezoid

from ._validation import positive_scalar, sample_array, time_array
from .errors import CrashDataError
from .filters import cfc_filter
from .io.common import (_TIME_UNITS, _Archive, _check_range, _check_time, _check_times,
                        _is_number, _lines, _listdir, _MissingFileError, _number, _read_text,
                        _split, _stat_regular, _time_factor, _unit_key)
from .kinematics import Kinematics, require_pandas
from .pulse import UNIFORM_TOLERANCE, Pulse, uniform_grid_deviation

__all__ = ["BarrierForce", "read_barrier_force", "ForceDeflection", "force_deflection",
           "plot_force_deflection", "MAX_FORCE", "FORCE_UNITS"]

#: largest force magnitude a file may give [N]: a load cell of a barrier wall
#: measures a few hundred kN and the whole wall a few MN under the heaviest
#: vehicles, so 100 MN is a corrupted value or a wrong unit.
MAX_FORCE = 1e8

#: force units accepted in files and by `read_barrier_force` (lower case,
#: spaces removed) -> factor to N; ``NWT`` is the NHTSA code of the newton
FORCE_UNITS = {"n": 1.0, "nwt": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3,
               "kilonewton": 1e3, "kilonewtons": 1e3, "dan": 10.0, "lbf": 4.4482216152605}

#: the history step of a record trimmed to start at impact, the end of `BarrierForce.prepare`
_TRIMMED_AT_IMPACT = "trimmed to t >= 0 s"


def _force_factor(unit, path=None, line=None, given=""):
    """Factor to N of a force unit, or CrashDataError."""
    factor = FORCE_UNITS.get(_unit_key(unit))
    if factor is None:
        raise CrashDataError(f"unit {unit!r}{given} is not a force unit; expected N (NWT, "
                             f"newton), kN, daN or lbf", path, line)
    return factor


def _check_forces(raw, factor, lines, path, unit):
    """Forces `raw` in `unit` within ±`MAX_FORCE`, checked before they are converted."""
    _check_range(raw, MAX_FORCE / factor, path, lines,
                 lambda i: f"force {raw[i]:.6g} {unit} is beyond ±{MAX_FORCE:g} N, more than "
                           f"any barrier measures: a corrupted value or a wrong unit")


def _frozen(values):
    arr = np.array(values, dtype=float, copy=True)
    arr.setflags(write=False)
    return arr


def _integral(time, values, start, stop):
    """∫ values dt from `start` to `stop` by the trapezoidal rule, ends interpolated."""
    inside = (time > start) & (time < stop)
    t = np.concatenate([[start], time[inside], [stop]])
    y = np.concatenate([[np.interp(start, time, values)], values[inside],
                        [np.interp(stop, time, values)]])
    return float(trapezoid(y, t))


# ---------------------------------------------------------------------------
# the force record

@dataclass(frozen=True, eq=False, repr=False)
class BarrierForce:
    """An immutable barrier force record: force [N], compression positive, versus time [s].

    Parameters
    ----------
    time : array_like
        Strictly increasing time [s], t = 0 at first contact; pre-impact
        samples (t < 0) are allowed. Filtering needs uniform sampling.
    force : array_like
        Force on the barrier [N], positive in compression (the car pushing
        on it).
    filter_class : float, optional
        CFC class applied so far (None: unfiltered, apart from the data
        acquisition's anti-aliasing prefilter).
    channels : tuple of str, optional
        The channels summed (NHTSA curve numbers, ISO-MME channel codes, a
        column name).
    test : str, optional
        Test number or name.
    source : str or path-like, optional
        The file or folder the record was read from.
    history : tuple of str, optional
        Processing steps applied, oldest first.

    Examples
    --------
    A half-sine force of 500 kN over 80 ms has an impulse of 2/π · 500 kN · 80 ms:

    >>> import numpy as np
    >>> t = np.arange(-100, 1500) * 1e-4
    >>> f = BarrierForce(t, np.where((t > 0) & (t < 0.08), 5e5 * np.sin(np.pi * t / 0.08), 0.0))
    >>> round(f.impulse() / (2 / np.pi * 5e5 * 0.08), 4)
    1.0
    >>> f  # doctest: +NORMALIZE_WHITESPACE
    BarrierForce(1600 samples, t = -0.01 ... 0.1499 s, dt = 0.0001 s, peak 500 kN at 40 ms,
                 impulse 25.46 kN·s)
    """

    time: np.ndarray
    force: np.ndarray
    filter_class: float | None = None
    channels: tuple = ()
    test: str = ""
    source: str | None = None
    history: tuple = field(default=())

    def __post_init__(self):
        time = time_array(self.time)
        force = sample_array("force", self.force, time.size)
        object.__setattr__(self, "time", _frozen(time))
        object.__setattr__(self, "force", _frozen(force))
        if self.filter_class is not None:
            object.__setattr__(self, "filter_class",
                               positive_scalar("filter_class", self.filter_class))
        for key in ("channels", "history"):
            value = getattr(self, key)
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                raise TypeError(f"BarrierForce.{key} must be a sequence of str, got {value!r}")
            object.__setattr__(self, key, tuple(value))
        if not isinstance(self.test, str):
            raise TypeError(f"BarrierForce.test must be a str, got {self.test!r}")
        if self.source is not None:
            if not isinstance(self.source, (str, os.PathLike)):
                raise TypeError(f"source must be a str or path, got {self.source!r}")
            object.__setattr__(self, "source", os.fspath(self.source))

    def _replace(self, step, **changes):
        return dataclasses.replace(self, history=self.history + (step,), **changes)

    # ---- views -------------------------------------------------------------

    def __len__(self):
        return int(self.time.size)

    def __repr__(self):
        parts = [f"{len(self)} samples", f"t = {self.time[0]:.6g} ... {self.time[-1]:.6g} s"]
        if uniform_grid_deviation(self.time)[2] <= UNIFORM_TOLERANCE:
            parts.append(f"dt = {self.dt:.6g} s")
        parts.append(f"peak {self.peak_force / 1e3:.4g} kN at "
                     f"{self.time_of_peak_force * 1e3:.4g} ms")
        if self.time[-1] > 0:
            parts.append(f"impulse {self.impulse() / 1e3:.4g} kN·s")
        if len(self.channels) > 1:
            parts.append(f"{len(self.channels)} channels")
        elif self.channels:
            parts.append(f"channel {self.channels[0]!r}")
        if self.filter_class is not None:
            parts.append(f"CFC {self.filter_class:g}")
        if self.test:
            parts.append(f"test {self.test}")
        return f"BarrierForce({', '.join(parts)})"

    @property
    def dt(self):
        """Sample interval [s]; CrashDataError if the sampling is not uniform."""
        dt, i, dev = uniform_grid_deviation(self.time)
        if dev > UNIFORM_TOLERANCE:
            raise CrashDataError(f"the force record is not uniformly sampled: sample {i} "
                                 f"(t = {self.time[i]:.6g} s) is {dev:.3g} steps off the "
                                 f"uniform grid; filtering needs uniform sampling")
        return dt

    @property
    def sampling_rate(self):
        """Sampling rate [Hz] (uniform sampling only)."""
        return float(round(1.0 / self.dt, 9))

    @property
    def peak_force(self):
        """Largest compressive force [N]."""
        return float(self.force.max())

    @property
    def time_of_peak_force(self):
        """Time of `peak_force` [s]."""
        return float(self.time[int(np.argmax(self.force))])

    def _tolerance(self):
        # times read from text carry rounding; compare with a small fraction of a step
        return 1e-6 * float(np.median(np.diff(self.time)))

    @property
    def is_prepared(self):
        """Whether the record was prepared (`prepare`): trimmed to start at impact."""
        return _TRIMMED_AT_IMPACT in self.history

    # ---- processing --------------------------------------------------------

    def remove_bias(self, until=0.0):
        """Subtract the mean of the samples before `until` (the pre-impact offset).

        Parameters
        ----------
        until : float, default 0.0
            End of the bias window [s].

        Returns
        -------
        BarrierForce

        Raises
        ------
        CrashDataError
            If no sample lies before `until`.

        Examples
        --------
        >>> BarrierForce([-2e-3, -1e-3, 0.0, 1e-3], [50.0, 50.0, 1e4, 50.0]).remove_bias().force
        array([   0.,    0., 9950.,    0.])
        """
        until = float(until)
        mask = self.time < until - self._tolerance()
        if not mask.any():
            raise CrashDataError(f"no force samples before t = {until:g} s (the record starts "
                                 f"at {self.time[0]:g} s): no pre-impact data to estimate the "
                                 f"offset from")
        bias = float(self.force[mask].mean())
        return self._replace(f"offset {bias:+.4g} N removed (mean of {int(mask.sum())} "
                             f"samples, t < {until:g} s)", force=self.force - bias)

    def filter(self, cfc=60):
        """Filter with the phaseless SAE J211-1 CFC filter (`crashctl.filters.cfc_filter`).

        Parameters
        ----------
        cfc : float, default 60
            Channel frequency class.

        Returns
        -------
        BarrierForce
            With ``filter_class`` the lower of the old class and `cfc`.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(2000) * 1e-4
        >>> f = BarrierForce(t, 1e5 + 1e4 * np.sin(2 * np.pi * 2000 * t)).filter(60)
        >>> f.filter_class, bool(np.abs(f.force[500:1500] - 1e5).max() < 1.0)
        (60.0, True)
        """
        cfc = positive_scalar("cfc", cfc)
        old = self.filter_class
        return self._replace(f"CFC {cfc:g} filter (SAE J211-1, phaseless)",
                             force=cfc_filter(self.force, self.dt, cfc),
                             filter_class=cfc if old is None else min(old, cfc))

    def trim(self, start=0.0, stop=None):
        """Keep the samples with ``start <= t`` (and ``t <= stop`` if given).

        Parameters
        ----------
        start : float, default 0.0
            First time kept [s].
        stop : float, optional
            Last time kept [s].

        Returns
        -------
        BarrierForce
        """
        tol = self._tolerance()
        keep = self.time >= float(start) - tol
        if stop is not None:
            if float(stop) <= float(start):
                raise CrashDataError(f"trim: stop = {stop!r} s must be after start = {start!r} s")
            keep &= self.time <= float(stop) + tol
        if keep.sum() < 2:
            raise CrashDataError(f"trim to [{start}, {stop}] s leaves {int(keep.sum())} "
                                 f"sample(s) of the record [{self.time[0]:g}, "
                                 f"{self.time[-1]:g}] s; need at least 2")
        rng = f"t >= {float(start):g} s" + ("" if stop is None else f", t <= {float(stop):g} s")
        return self._replace(f"trimmed to {rng}", time=self.time[keep], force=self.force[keep])

    def with_sign(self, sign):
        """The record with its sign kept, flipped, or chosen so that compression is positive.

        Parameters
        ----------
        sign : {1, -1, 'auto'}
            Factor applied to the force; ``'auto'`` flips the record if its
            impulse over ``t >= 0`` is negative (NHTSA load cells read
            compression negative).

        Returns
        -------
        BarrierForce

        Examples
        --------
        >>> BarrierForce([0.0, 0.01, 0.02], [0.0, -3e5, 0.0]).with_sign("auto").force.tolist()
        [0.0, 300000.0, 0.0]
        """
        if isinstance(sign, str) and sign == "auto":
            keep = self.time >= -self._tolerance()
            if keep.sum() < 2:
                raise CrashDataError("sign='auto' needs at least 2 force samples at t >= 0")
            factor = -1.0 if trapezoid(self.force[keep], self.time[keep]) < 0 else 1.0
            step = "sign flipped so that compression is positive"
        elif (isinstance(sign, numbers.Real) and not isinstance(sign, bool)
              and float(sign) in (1.0, -1.0)):
            factor, step = float(sign), "sign flipped"
        else:
            raise CrashDataError(f"sign must be 1, -1 or 'auto', got {sign!r}")
        if factor == 1.0:
            return self
        # 0.0 - f rather than -f: no negative zeros in the flipped record
        return self._replace(step, force=0.0 - self.force)

    def prepare(self, cfc=60):
        """Offset removal (where there are pre-impact samples), CFC filter, trim to t >= 0.

        As `crashctl.io.prepare_test` prepares a pulse: a record already
        filtered at `cfc` or a lower class is not filtered again.

        Parameters
        ----------
        cfc : float or None, default 60
            Channel frequency class; None skips filtering.

        Returns
        -------
        BarrierForce

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(-100, 1000) * 1e-4
        >>> f = BarrierForce(t, np.where(t < 0, 300.0, 2e5 + 300.0)).prepare()
        >>> float(f.time[0]), f.filter_class, [h.split()[0] for h in f.history]
        (0.0, 60.0, ['offset', 'CFC', 'trimmed'])
        """
        record = self
        if (self.time < -self._tolerance()).any():
            record = record.remove_bias(0.0)
        if cfc is not None:
            old = record.filter_class
            if old is None or old > cfc:
                record = record.filter(cfc)
        return record.trim(0.0)

    # ---- integrals and resampling ------------------------------------------

    def impulse(self, stop=None, *, start=0.0):
        """The impulse ∫ F dt [N·s] from `start` (impact) to `stop` (the record's end).

        Trapezoidal rule over the samples, the force interpolated at the ends.

        Parameters
        ----------
        stop : float, optional
            End [s], e.g. the separation time of the test; default the end
            of the record.
        start : float, default 0.0
            Beginning [s]; t = 0 is first contact.

        Returns
        -------
        float

        Raises
        ------
        CrashDataError
            If the span is empty or not inside the record.

        Examples
        --------
        >>> BarrierForce([0.0, 0.1, 0.2], [0.0, 1e5, 0.0]).impulse(stop=0.1)
        5000.0
        """
        start = float(start)
        stop = float(self.time[-1]) if stop is None else float(stop)
        tol = self._tolerance()
        if not (self.time[0] - tol <= start < stop <= self.time[-1] + tol):
            raise CrashDataError(f"impulse from {start:g} s to {stop:g} s: the span must be "
                                 f"increasing and inside the record [{self.time[0]:g}, "
                                 f"{self.time[-1]:g}] s")
        return _integral(self.time, self.force, start, stop)

    def at(self, time):
        """The force [N] at other times, linearly interpolated between samples.

        Parameters
        ----------
        time : array_like
            Times [s] inside the record.

        Returns
        -------
        ndarray

        Raises
        ------
        CrashDataError
            If a time lies outside the record.
        """
        t = np.asarray(time, dtype=float)
        tol = self._tolerance()
        if t.size and (t.min() < self.time[0] - tol or t.max() > self.time[-1] + tol):
            raise CrashDataError(f"times {t.min():g} ... {t.max():g} s reach outside the force "
                                 f"record [{self.time[0]:g}, {self.time[-1]:g}] s")
        return np.interp(t, self.time, self.force)

    def columns(self):
        """The samples as named columns with their units: ``time [s]``, ``force [N]``."""
        return {"time [s]": self.time, "force [N]": self.force}

    def to_pandas(self):
        """The samples as a `pandas.DataFrame` (pandas is needed, not a dependency).

        Examples
        --------
        >>> BarrierForce([0.0, 1e-3], [0.0, 1e3]).to_pandas().columns.tolist()
        ['time [s]', 'force [N]']
        """
        return require_pandas("to_pandas").DataFrame(self.columns())


# ---------------------------------------------------------------------------
# reading: one channel's samples, then the cells summed

# plain decimals only, two to a line: the fast path for the many cells of a barrier
_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_XY_TEXT = re.compile(rf"(?:[ \t]*{_NUM}[ \t]+{_NUM}[ \t]*(?:\r?\n|\Z))+", re.ASCII)


def _parse_xy(text, where):
    """Time, value and line numbers of a two-column channel file.

    A file of nothing but two plain decimals a line is split in one go; any
    other (a header, blank lines, a malformed or non-finite value) is read
    line by line by the NHTSA reader, which names the offending line.
    """
    if _XY_TEXT.fullmatch(text):
        values = np.array(text.split(), dtype=float).reshape(-1, 2)
        if np.isfinite(values).all():
            return values[:, 0], values[:, 1], np.arange(1, values.shape[0] + 1)
    from .io.nhtsa import _parse_xy as parse_lines

    return parse_lines(text, where)


def _remove_offset(time, value):
    """The channel without its own pre-impact mean, and that mean (None: no samples before 0)."""
    tol = 1e-6 * float(np.median(np.diff(time)))
    before = time < -tol
    if not before.any():
        return value, None
    bias = float(value[before].mean())
    return value - bias, bias


def _sum_cells(cells, kind):
    """Sum channels ``[(code, time, force [N], where)]`` that share one time base.

    Each cell's own pre-impact offset is removed first (where the records
    start before impact): the cells of a wall carry offsets of their own,
    some ten newtons each, which over hundreds of cells would add up.
    """
    code0, t0, _, where0 = cells[0]
    total = np.zeros_like(t0)
    offsets = []
    for code, t, f, where in cells:
        if t.size != t0.size or not np.allclose(t, t0, rtol=0, atol=1e-6 * (t0[1] - t0[0])):
            raise CrashDataError(f"{kind} channel {code} is sampled differently from channel "
                                 f"{code0} ({t.size} samples from {t[0]:g} s, step "
                                 f"{(t[-1] - t[0]) / (t.size - 1):.6g} s, against {t0.size} "
                                 f"from {t0[0]:g} s, step {(t0[-1] - t0[0]) / (t0.size - 1):.6g} "
                                 f"s; mixed sampling cannot be summed)", where)
        f, bias = _remove_offset(t, f)
        offsets.append(bias)
        total += f
    if any(b is None for b in offsets):
        step = "no samples before impact: the channels' offsets could not be removed"
    else:
        step = (f"each channel's pre-impact offset removed (mean over t < 0; "
                f"{min(offsets):+.4g} ... {max(offsets):+.4g} N, sum {sum(offsets):+.4g} N)")
    return t0, total, step


def _codes_text(codes):
    codes = list(codes)
    return ", ".join(codes) if len(codes) <= 8 else \
        f"{', '.join(codes[:4])}, ..., {', '.join(codes[-2:])}"


# ---- NHTSA -----------------------------------------------------------------

def _is_barrier_cell(ch):
    """An EV5 instrumentation row of a barrier force along X.

    Object (vehicle) number 0 is the barrier; the axis is the first letter of
    the axis code (``XG``); the unit must be a force (``NWT``): a load cell's
    moments are in ``NWM`` and may carry any axis code.
    """
    return (ch.vehicle == 0 and ch.axis.upper().startswith("X")
            and _unit_key(ch.y_unit) in FORCE_UNITS)


def _nhtsa_cell(spec, ch, text, where):
    """Time [s] and force [N] of one NHTSA barrier cell, checked against its spec row."""
    factor = _force_factor(ch.y_unit, spec.path, ch.line)
    t_factor = _time_factor(ch.x_unit, spec.path, ch.line, "x unit (field 7)")
    time, value, lines = _parse_xy(text, where)
    time = time * t_factor
    _check_times(time, lines, where)
    _check_forces(value, factor, lines, where, ch.y_unit)
    dt = _check_time(time, lines, where)
    expected = ch.last_point - ch.first_point + 1
    if time.size != expected:
        hint = " (truncated file?)" if time.size < expected else ""
        raise CrashDataError(f"holds {time.size} samples but the spec ({spec.path.name}, "
                             f"line {ch.line}) declares {expected} (points {ch.first_point} to "
                             f"{ch.last_point}){hint}", where, int(lines[-1]))
    if ch.time_step_us:
        step = ch.time_step_us * 1e-6
        if abs(dt - step) > 1e-3 * step:
            raise CrashDataError(f"time step {dt:.6g} s differs from the spec's "
                                 f"{ch.time_step_us:g} µs (line {ch.line})", where)
        if abs(time[0] - ch.first_point * step) > 0.5 * step:
            raise CrashDataError(f"first time {time[0]:.6g} s differs from the spec's first "
                                 f"point {ch.first_point} x {ch.time_step_us:g} µs "
                                 f"(line {ch.line})", where, int(lines[0]))
    return time, value * factor


def _read_nhtsa_cells(spec, files, read, display, source):
    """The barrier force of an EV5 spec from its channel files (curve -> key)."""
    cells = sorted(c for c, ch in spec.channels.items() if _is_barrier_cell(ch))
    if not cells:
        objects = sorted({ch.vehicle for ch in spec.channels.values()})
        raise CrashDataError(f"the INSTRUMENTATION section lists no barrier force channel "
                             f"(object 0, axis X, a force unit such as NWT); the objects "
                             f"instrumented are {objects}: not a load-cell barrier test",
                             spec.path)
    missing = [c for c in cells if c not in files]
    if len(missing) == len(cells):
        raise CrashDataError(f"none of the {len(cells)} barrier force channels listed in the "
                             f"spec ({_codes_text(f'{c:03d}' for c in cells)}) has its file "
                             f"beside it: download the test with its barrier channels",
                             spec.path)
    if missing:
        raise CrashDataError(f"{len(missing)} of the {len(cells)} barrier force channels "
                             f"listed in the spec have no file beside it "
                             f"({_codes_text(f'{c:03d}' for c in missing)}); the barrier "
                             f"force is the sum of all of them", spec.path)
    read_cells = []
    for c in cells:
        key = files[c]
        time, force = _nhtsa_cell(spec, spec.channels[c], read(key), display(key))
        read_cells.append((f"{c:03d}", time, force, display(key)))
    time, total, step = _sum_cells(read_cells, "barrier")
    codes = tuple(code for code, *_ in read_cells)
    history = (f"read from {spec.path.name} ({spec.title}): {len(codes)} barrier force "
               f"channels {_codes_text(codes)}", step, f"sum of {len(codes)} channels")
    return BarrierForce(time, total, channels=codes, test=spec.test_number, source=source,
                        history=history)


def _read_nhtsa_folder(spec_path, source):
    from .io.nhtsa import _Ev5Spec, _nhtsa_files

    spec = _Ev5Spec(spec_path)
    files = _nhtsa_files(spec_path.parent, spec_path.stem)
    return _read_nhtsa_cells(spec, files, _read_text, str, source)


def _read_nhtsa_archive(archive, spec_name, source):
    """An NHTSA barrier force from a zip: the spec unpacked, the cells read in place."""
    from .io.crashtest import _in_archive
    from .io.nhtsa import _Ev5Spec

    with tempfile.TemporaryDirectory(prefix="crashctl-zip-") as tmp:
        spec_file = archive.extract([spec_name], tmp)[0]
        try:
            spec = _Ev5Spec(spec_file)
        except CrashDataError as exc:
            raise _in_archive(exc, tmp, archive) from None
        folder = str(PurePosixPath(spec_name).parent)
        prefix = "" if folder == "." else folder + "/"
        pattern = re.compile(rf"^{re.escape(spec_file.stem)}(tsv)?\.(\d{{3,4}})$", re.IGNORECASE)
        files = {}
        for name in archive.members:
            if not name.startswith(prefix) or "/" in name[len(prefix):]:
                continue
            match = pattern.match(name[len(prefix):])
            if match and (int(match.group(2)) not in files or not match.group(1)):
                files[int(match.group(2))] = name
        try:
            return _read_nhtsa_cells(spec, files, archive.text, archive.display, source)
        except CrashDataError as exc:
            raise _in_archive(exc, tmp, archive) from None


# ---- ISO-MME ---------------------------------------------------------------

def _is_mme_barrier(code):
    """A 16-character ISO/TS 13499 code of a fixed-barrier force along X.

    Test object ``B`` (fixed barrier; ``M``, a mobile barrier, is a vehicle
    of its own), any position and locations, dimension ``FO`` (force),
    direction ``X``, any filter class: ``B0FBAR000000FOX0``,
    ``B0LOMA0103000FOXD`` ... A redundant channel (fine location 1 ``RD``)
    is left out, as it would count its cell twice.
    """
    code = code.upper()
    return (len(code) == 16 and code[0] == "B" and code[12:14] == "FO" and code[14] == "X"
            and code[6:8] != "RD")


def _is_mme_sum(code):
    # fine location 1 or 2 'SU': a channel that is already the sum of the cells
    return "SU" in (code[6:8].upper(), code[8:10].upper())


def _read_mme_barrier(path, source):
    from .io.mme import (_check_format, _filter_class, _implicit_time, _mme_channel_list,
                         _mme_reference_time, _MmeHeader, _MmeSource)

    src = _MmeSource(path)
    try:
        mme_name = src.display(src.mme)
        mme = _MmeHeader(src.text(src.mme), mme_name, data=False)
        _check_format(mme)
        listing, chn_name = _mme_channel_list(src)
        where = chn_name or mme_name
        rows = [row for row in listing if _is_mme_barrier(row[1])]
        if not rows:
            codes = ", ".join(f"{n:03d} {c}".strip() for n, c, _ in listing) or "none"
            raise CrashDataError(f"no fixed-barrier force channel along X (ISO/TS 13499 code "
                                 f"B...........FOX., e.g. B0FBAR000000FOX0) among the channels: "
                                 f"{codes}", where)
        sums = [row for row in rows if _is_mme_sum(row[1])]
        if len(sums) > 1:
            raise CrashDataError(f"{len(sums)} barrier force channels are sums "
                                 f"({', '.join(r[1] for r in sums)}); expected one", where)
        rows = sums or rows
        files = src.channel_files()
        cells, classes = [], []
        for number, code, _ in rows:
            member = files.get(number)
            if member is None:
                raise CrashDataError(f"barrier channel {number:03d} {code} is listed but its "
                                     f"file Channel/{src.stem}.{number:03d} is missing", where)
            name = src.display(member)
            header = _MmeHeader(src.text(member), name, data=True)
            unit = header.require("Unit")
            factor = _force_factor(unit, name, header.line("Unit"))
            count = header.number("Number of samples")
            values = header.values
            if count != int(count) or values.size != count:
                raise CrashDataError(f"holds {values.size} values but 'Number of samples' "
                                     f"is {count:g}", name, header.line("Number of samples"))
            _check_forces(values, factor, header.value_lines, name, unit)
            if (header.get("Reference channel") or "implicit").strip().lower() == "explicit":
                time, t_lines, t_name = _mme_reference_time(src, header, listing, name)
                _check_times(time, t_lines, t_name)
                _check_time(time, t_lines, t_name)
            else:
                time, _ = _implicit_time(header, int(count), name)
            if time.size != values.size:
                raise CrashDataError(f"reference time channel has {time.size} samples, this "
                                     f"channel {values.size}", name)
            cells.append((header.get("Channel code") or code, time, values * factor, name))
            classes.append(_filter_class(header, header.get("Channel code") or code, name))
        time, total, step = _sum_cells(cells, "barrier")
        codes = tuple(c for c, *_ in cells)
        # a sum is filtered no more than its least filtered cell
        filter_class = None if any(c is None for c in classes) else max(classes)
        what = "barrier force sum channel" if sums else f"{len(codes)} barrier force channels"
        history = (f"read from {PurePosixPath(str(src.mme)).name}: {what} {_codes_text(codes)}",
                   step) + (() if sums else (f"sum of {len(codes)} channels",))
        return BarrierForce(time, total, filter_class=filter_class, channels=codes,
                            test=mme.get("Test number") or mme.get("Laboratory test ref. number")
                            or src.stem, source=source, history=history)
    finally:
        src.close()


# ---- tables ----------------------------------------------------------------

def _read_force_table(path, time, force, unit, time_unit, delimiter, filter_class):
    from .io.table import _check_header_unit, _column, _sniff_delimiter

    factor = _force_factor(unit, given=" (unit=)")
    t_factor = _time_factor(time_unit, given=" (time_unit=)")
    text = _read_text(path)
    header, t_col, f_col = None, None, None
    times, values, lines = [], [], []
    for lineno, line in _lines(text, path):
        if line.startswith("#"):
            continue
        if delimiter is None and t_col is None:
            delimiter = _sniff_delimiter(line)
        cells = _split(line, delimiter)
        if t_col is None:
            if all(_is_number(c) for c in cells if c):
                t_col = _column(time, None, path, "time")
                f_col = _column(force, None, path, "force")
            else:
                header = cells
                t_col = _column(time, header, path, "time")
                f_col = _column(force, header, path, "force")
                _check_header_unit(header[t_col], t_factor, _TIME_UNITS, "time_unit",
                                   time_unit, path, lineno)
                _check_header_unit(header[f_col], factor, FORCE_UNITS, "unit", unit, path,
                                   lineno)
                continue
        if len(cells) <= max(t_col, f_col):
            raise CrashDataError(f"row has {len(cells)} column(s), the time and force columns "
                                 f"need {max(t_col, f_col) + 1}: {line[:60]!r} (truncated "
                                 f"file?)", path, lineno)
        times.append(_number(cells[t_col], path, lineno, "time"))
        values.append(_number(cells[f_col], path, lineno, "force"))
        lines.append(lineno)
    if not times:
        raise CrashDataError("holds no data rows (empty or truncated file)", path)
    t = np.asarray(times) * t_factor
    raw, lines = np.asarray(values), np.asarray(lines)
    _check_times(t, lines, path)
    _check_forces(raw, factor, lines, path, unit)
    _check_time(t, lines, path)
    column = header[f_col].strip() if header is not None else f"column {f_col}"
    return BarrierForce(t, raw * factor, filter_class=filter_class, channels=(column,),
                        source=str(path), history=(f"read from {Path(path).name}",))


# ---- the entry point ----------------------------------------------------------

_TABLE_SUFFIXES = (".csv", ".tsv", ".txt", ".dat", ".tab")


def read_barrier_force(path, *, time="time", force="force", unit="N", time_unit="s",
                       sign="auto", filter_class=None, delimiter=None):
    """Read the barrier force of a rigid load-cell barrier test: the sum of its cells.

    The format is told from the path: an NHTSA test (a folder holding
    ``vNNNNN.EV5``, the ``.EV5`` itself, or a .zip of them), an ISO-MME test
    (a folder holding ``<test>.mme``, the ``.mme``, or a .zip), or a table
    (``.csv``, ``.tsv``, ``.txt``, ``.dat``, ``.tab``) with a force column.

    - **NHTSA**: every channel of the EV5 INSTRUMENTATION section on object
      (vehicle number) 0, the barrier, along X (axis code ``XG``, ``XL``, ...)
      in a force unit (``NWT``, the newton; a cell's moments in ``NWM`` are
      left out whatever their axis code) is read from its file
      ``vNNNNN.CCC`` (or ``vNNNNNtsv.CCC``) beside the spec; all of them must
      be there. Each is checked against its spec row (sample count, step).
    - **ISO-MME** (ISO/TS 13499): every channel whose 16-character code has
      test object ``B`` (fixed barrier), dimension ``FO`` (force) and
      direction ``X`` — ``B0FBAR000000FOX0``, the cells of a load-cell matrix
      ``B0LOMA...FOX.`` — at any position, location and filter class,
      except redundant ones (fine location 1 ``RD``). If one of them is a sum
      (fine location 1 or 2 ``SU``) it alone is read. The filter class of
      the result is the highest of its channels' (None if one is unfiltered).
    - **Table**: the columns `time` and `force` (names or 0-based indices,
      as `crashctl.read_csv` takes them) in `time_unit` and `unit`.

    NHTSA and ISO-MME channels must share one time base. Each channel's own
    pre-impact offset (its mean over t < 0) is removed before the channels
    are summed; a table's single column is kept as it is (`BarrierForce.prepare`
    removes its offset).

    Parameters
    ----------
    path : str or path-like
        The test folder, spec, archive or table.
    time, force : str or int, optional
        Table columns (default ``'time'``, ``'force'``).
    unit : str, default 'N'
        Force unit of a table (``N``, ``kN``, ``daN``, ``lbf``); NHTSA and
        ISO-MME channels carry their own.
    time_unit : str, default 's'
        Time unit of a table, ``'s'`` or ``'ms'``.
    sign : {'auto', 1, -1}, default 'auto'
        ``'auto'`` makes compression positive (the NHTSA cells read it
        negative); 1 keeps the sum as recorded, -1 flips it.
    filter_class : float, optional
        CFC class a table was already filtered at (None: unfiltered), so
        that `BarrierForce.prepare` does not filter it again.
    delimiter : str, optional
        Column separator of a table (default: tab, ';' or ',' as found,
        else whitespace).

    Returns
    -------
    BarrierForce
        Force [N], compression positive, on the channels' time base, as
        recorded apart from the offsets (use `BarrierForce.prepare` before
        integrating).

    Raises
    ------
    CrashDataError
        For a missing or unreadable file, a test without barrier force
        channels, a channel listed but missing, channels sampled on
        different time bases, a value that is not a finite number (NaN) or
        is beyond ±`MAX_FORCE`, a time base that is not increasing and
        uniform (with the file and line), or a unit that is not a force.

    Examples
    --------
    >>> from crashctl import datasets
    >>> force = read_barrier_force(datasets.barrier_path())
    >>> len(force.channels), force.channels[:3], force.test
    (176, ('107', '110', '113'), '10146')
    >>> round(force.prepare().peak_force / 1e3)                 # kN, CFC 60
    678
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise _MissingFileError("no such file or folder", p)
    if p.is_dir():
        entries = [e for e in _listdir(p) if e.is_file()]
        specs = [e for e in entries if e.suffix.lower() == ".ev5"]
        if len(specs) > 1:
            raise CrashDataError(f"holds {len(specs)} EV5 specifications "
                                 f"({', '.join(e.name for e in specs)}); give one of them", p)
        if specs:
            record = _read_nhtsa_folder(specs[0], source)
        elif any(e.suffix.lower() == ".mme" for e in entries) or any(
                e.is_dir() and any(f.suffix.lower() == ".mme" for f in _listdir(e))
                for e in _listdir(p)):
            record = _read_mme_barrier(p, source)
        else:
            raise CrashDataError("holds neither an NHTSA test (vNNNNN.EV5) nor an ISO-MME test "
                                 "(<test>.mme)", p)
    else:
        _stat_regular(p)        # a FIFO or a device is refused before anything opens it
        suffix = p.suffix.lower()
        if suffix == ".ev5":
            record = _read_nhtsa_folder(p, source)
        elif suffix == ".mme":
            record = _read_mme_barrier(p, source)
        elif suffix == ".zip":
            with _Archive(p) as archive:
                mmes = [n for n in archive.members if n.lower().endswith(".mme")]
                specs = sorted((n for n in archive.members if n.lower().endswith(".ev5")),
                               key=lambda n: (n.count("/"), n))
                if not mmes and len(specs) > 1:
                    raise CrashDataError(f"holds {len(specs)} EV5 specifications; expected "
                                         f"one test", p)
                if not mmes and specs:
                    record = _read_nhtsa_archive(archive, specs[0], source)
                elif not mmes:
                    raise CrashDataError(f"the zip archive holds neither an ISO-MME test "
                                         f"(.mme) nor an NHTSA test (.EV5)"
                                         f"{archive.ignored()}", p)
            if mmes:
                record = _read_mme_barrier(p, source)
        elif suffix in _TABLE_SUFFIXES:
            record = _read_force_table(p, time, force, unit, time_unit, delimiter,
                                       filter_class)
        else:
            raise CrashDataError(f"cannot tell the format from {p.name!r}: expected an NHTSA "
                                 f"test (folder, .EV5 or .zip), an ISO-MME test (folder, .mme "
                                 f"or .zip) or a table ({', '.join(_TABLE_SUFFIXES)})", p)
    return record.with_sign(sign)


# ---------------------------------------------------------------------------
# force against deflection

@dataclass(frozen=True, eq=False, repr=False)
class ForceDeflection:
    """A force–deflection curve: barrier force against crush, with its work.

    Made by `force_deflection`; the arrays are on the crush's time base.

    Attributes
    ----------
    time : ndarray
        Time [s] from impact.
    crush : ndarray
        Crush x(t) [m] of the car (of the measured mass for a model).
    force : ndarray
        Barrier force [N], compression positive.
    work : ndarray
        ∫₀ˣ F dx [J] along the curve: the energy taken up to each instant
        (decreasing while the structure springs back).
    v0 : float
        Impact speed [m/s].
    mass : float
        Mass [kg] (a model's total mass).
    time_of_max_crush : float
        t_m [s] of the kinematics (NaN if the record ends before it).
    label : str
        What the curve is of (``'test'``, a model's name).
    origin : str
        Where the force came from.
    model : CrashModel or None
        The model of a model's curve (None for a test).
    energy : float
        ∫F dx from impact to the maximum crush [J] (NaN without one).
    kinetic_energy : float
        ½ m v0² [J].
    ratio : float
        ``energy / kinetic_energy``.
    """

    time: np.ndarray
    crush: np.ndarray
    force: np.ndarray
    work: np.ndarray
    v0: float
    mass: float
    time_of_max_crush: float
    label: str = ""
    origin: str = ""
    model: object = None

    @property
    def energy(self):
        """∫F dx from impact to the maximum crush [J] (NaN if the record has none)."""
        if not np.isfinite(self.time_of_max_crush):
            return float("nan")
        return float(np.interp(self.time_of_max_crush, self.time, self.work))

    @property
    def kinetic_energy(self):
        """½ m v0² [J], the energy to absorb."""
        return 0.5 * self.mass * self.v0 ** 2

    @property
    def ratio(self):
        """∫F dx to the maximum crush over ½ m v0²."""
        return self.energy / self.kinetic_energy

    @property
    def max_crush(self):
        """Largest crush of the curve [m]."""
        return float(self.crush.max())

    @property
    def peak_force(self):
        """Largest barrier force of the curve [N]."""
        return float(self.force.max())

    def __len__(self):
        return int(self.time.size)

    def __repr__(self):
        head = f"{self.label}: " if self.label else ""
        return (f"ForceDeflection({head}{len(self)} samples, peak {self.peak_force / 1e3:.4g} kN, "
                f"max crush {self.max_crush:.4g} m; ∫F dx to max crush {self.energy / 1e3:.4g} kJ"
                f" = {self.ratio:.4g} × ½mv0² ({self.kinetic_energy / 1e3:.4g} kJ))")

    def columns(self):
        """The samples as named columns: time [s], crush [m], force [N], work [J]."""
        return {"time [s]": self.time, "crush [m]": self.crush, "force [N]": self.force,
                "work [J]": self.work}

    def to_pandas(self):
        """The samples as a `pandas.DataFrame` (pandas is needed, not a dependency).

        Examples
        --------
        >>> import crashctl as cc
        >>> curve = force_deflection(cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0))
        >>> curve.to_pandas().columns.tolist()
        ['time [s]', 'crush [m]', 'force [N]', 'work [J]']
        """
        return require_pandas("to_pandas").DataFrame(self.columns())


def _kinematics_force(kin):
    """The barrier force [N] a kinematics record implies, and where it comes from."""
    force = getattr(kin, "barrier_force", None)
    if force is not None:
        return np.asarray(force, dtype=float), "the model's barrier force"
    if "a1" in kin.output_labels:
        # −M·a of one measured mass is not the barrier force of several masses
        raise TypeError(f"{type(kin).__name__} describes several masses (outputs "
                        f"{', '.join(kin.output_labels)}) but carries no barrier_force, and "
                        f"m·(−a) of the measured mass is not the barrier force of several")
    if kin.mass is None:
        raise CrashDataError("the kinematics have no mass, so m·a cannot stand for the "
                             "barrier force; give mass= when reading, or force=")
    return -kin.mass * kin.acceleration, "m·(−a): no force measured"


def force_deflection(test, force=None, *, prepare=True, label=None):
    """The force–deflection curve of a test or a model response, and its energy.

    Parameters
    ----------
    test : Pulse, Kinematics or model response
        The crush. A `Pulse` not yet prepared is prepared as the command
        line prepares it (`crashctl.io.prepare_test`: offset removal, CFC
        60 unless already filtered at that class or lower, the sign that
        decelerates the car, t >= 0) unless `prepare` is False, and
        integrated; `Kinematics` (a model's `CrashResponse` too) are used as
        they are, from t = 0.
    force : BarrierForce, optional
        The measured barrier force, prepared (unless `prepare` is False or
        it is already) and interpolated onto the crush's time base over the
        span both cover. Default: the response's own ``barrier_force`` for a
        model, else m·(−a), the force on the car its deceleration implies
        (for a car as one rigid mass, the barrier force).
    prepare : bool, default True
        Prepare a raw Pulse and a raw BarrierForce.
    label : str, optional
        Name of the curve in plots; default ``'test'``, or the model's name.

    Returns
    -------
    ForceDeflection
        Arrays, ``energy`` (∫F dx to the maximum crush), ``kinetic_energy``
        (½ m v0²), ``ratio``, ``to_pandas()``.

    Raises
    ------
    CrashDataError
        If the mass or impact speed is unknown, or the force record does
        not cover the crash from impact to the maximum crush.

    Notes
    -----
    ∫F dx with x the displacement of the centre of mass is exactly the
    kinetic energy the car lost, ½ m v0² at the maximum crush; with m·(−a)
    as the force it is that by construction (to the quadrature). With a
    measured force and the crush of one accelerometer the ratio differs
    from 1 by how far that point's motion departs from the centre of
    mass's: a rear-seat accelerometer keeps its speed while the front and
    the engine are already being stopped, and its crush overstates the
    centre of mass's, so the ratio comes out above 1.

    Examples
    --------
    >>> import crashctl as cc
    >>> test = force_deflection(cc.datasets.nhtsa_10146(), cc.datasets.nhtsa_10146_barrier_force())
    >>> round(test.peak_force / 1e3), round(test.energy / 1e3), round(test.kinetic_energy / 1e3)
    (678, 250, 216)
    >>> own = force_deflection(cc.datasets.nhtsa_10146())         # m·(−a) of the crossmember
    >>> round(own.ratio, 3)
    1.0
    """
    from .io import prepare_test

    if isinstance(test, Pulse):
        if test.mass is None or test.v0 is None:
            raise CrashDataError("the pulse needs its impact speed and mass for a "
                                 "force–deflection curve; give v0= and mass=", test.source)
        pulse = prepare_test(test, sign="auto") if prepare and not test.is_prepared else test
        kin = pulse.integrate()
        default_label, model = "test", None
    elif isinstance(test, Kinematics):
        kin = test.window(0.0, None) if test.time[0] < 0 else test
        model = getattr(test, "model", None)
        default_label = "test" if model is None else getattr(model, "name", None) or "model"
    else:
        raise TypeError(f"force_deflection needs a Pulse or Kinematics (a model response), "
                        f"got {type(test).__name__}")
    if kin.mass is None:
        raise CrashDataError("the test has no mass; give mass= when reading it")
    if force is None:
        values, origin = _kinematics_force(kin)
        time, crush = kin.time, kin.crush
    else:
        if not isinstance(force, BarrierForce):
            raise TypeError(f"force must be a BarrierForce, got {type(force).__name__}")
        if prepare and not force.is_prepared:
            force = force.prepare()
        tol = force._tolerance()
        span = (kin.time >= force.time[0] - tol) & (kin.time <= force.time[-1] + tol)
        t_m = kin.metrics.time_of_max_crush
        if not span.any() or kin.time[span][0] > kin.time[0] + tol or (
                np.isfinite(t_m) and kin.time[span][-1] < t_m):
            raise CrashDataError(f"the force record [{force.time[0]:g}, {force.time[-1]:g}] s "
                                 f"does not cover the crash from impact to the maximum crush "
                                 f"(t = 0 ... {t_m:g} s)", force.source)
        time, crush = kin.time[span], kin.crush[span]
        values = force.at(time)
        origin = "measured barrier force" + (f" ({len(force.channels)} channels)"
                                             if len(force.channels) > 1 else "")
    work = cumulative_trapezoid(values, crush, initial=0.0)
    return ForceDeflection(_frozen(time), _frozen(crush), _frozen(values), _frozen(work),
                           v0=float(kin.v0), mass=float(kin.mass),
                           time_of_max_crush=float(kin.metrics.time_of_max_crush),
                           label=default_label if label is None else str(label), origin=origin,
                           model=model)


def _curves(items):
    """ForceDeflection curves of test curves, responses, fit results and comparisons."""
    out = []
    for item in items:
        if item is None:
            continue
        if isinstance(item, ForceDeflection):
            out.append(item)
        elif isinstance(item, (list, tuple)):
            out.extend(_curves(item))
        elif hasattr(item, "results") and hasattr(item, "best"):          # a Comparison
            out.extend(_curves(item.results))
        elif hasattr(item, "response") and hasattr(item, "model"):        # a FitResult
            out.append(force_deflection(item.response, label=item.model.name))
        elif isinstance(item, (Pulse, Kinematics)):
            out.append(force_deflection(item))
        else:
            raise TypeError(f"cannot draw a force–deflection curve of a {type(item).__name__}: "
                            f"expected a ForceDeflection, a Pulse, Kinematics, a model "
                            f"response, a FitResult or a Comparison")
    return out


def plot_force_deflection(test_curve, *model_responses, ax=None):
    """Draw barrier force [kN] against crush [mm]: the test's curve and each model's.

    Parameters
    ----------
    test_curve : ForceDeflection, Pulse, Kinematics or None
        The test (a `force_deflection` curve, or what it takes: a Pulse is
        drawn with m·(−a)); None draws the models only.
    *model_responses : CrashResponse, ForceDeflection, FitResult or Comparison
        Models; a response is drawn with its own ``barrier_force``.
    ax : matplotlib Axes, optional
        Axes to draw into; new ones by default.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib Axes

    Examples
    --------
    >>> import crashctl as cc
    >>> test = force_deflection(cc.datasets.nhtsa_10146(), cc.datasets.nhtsa_10146_barrier_force())
    >>> model = cc.Kelvin(k=7.2e5, c=1.4e3, m=1719.0).crash(cc.kmh(57.09))
    >>> fig, ax = plot_force_deflection(test, model)
    >>> ax.get_xlabel(), ax.get_ylabel(), [t.get_text() for t in ax.get_legend().get_texts()]
    ('crush [mm]', 'barrier force [kN]', ['test', 'kelvin'])
    """
    import matplotlib.pyplot as plt

    tests = _curves([test_curve])
    models = _curves(model_responses)
    if not tests and not models:
        raise TypeError("plot_force_deflection needs a test curve or at least one model")
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
    else:
        fig = ax.figure
    for curve in tests:
        ax.plot(curve.crush * 1e3, curve.force / 1e3, color="black", lw=2.0, label=curve.label)
    from .plotting import _model_style

    for i, curve in enumerate(models):
        # a model keeps the colour and line style it has in the other figures
        style = {"lw": 1.4} if curve.model is None else _model_style(curve.model, i)
        ax.plot(curve.crush * 1e3, curve.force / 1e3, label=curve.label, **style)
    ax.axhline(0.0, color="0.8", lw=0.6)
    ax.set_xlabel("crush [mm]")
    ax.set_ylabel("barrier force [kN]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig, ax
