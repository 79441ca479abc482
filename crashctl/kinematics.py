"""The kinematics type shared by measured pulses and model responses.

`Kinematics` is a python-control `TimeResponseData` whose first three outputs
are crush [m], velocity [m/s] and acceleration [m/s²]. So it plots with
``.plot()``, converts with ``.to_pandas()`` (columns named with their units),
and carries the crash metrics of DESIGN §4 as attributes computed by
`crashctl.metrics.crash_metrics`.
"""

import html
import re
from functools import cached_property

import control as ct
import numpy as np

from ._validation import positive_scalar, sample_array, time_array
from .errors import CrashDataError
from .metrics import METRICS, crash_metrics

__all__ = ["Kinematics", "column_unit", "require_pandas"]

_METRIC_NAMES = ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                 "restitution", "delta_v", "peak_deceleration", "time_of_peak_deceleration",
                 "mean_deceleration", "energy_absorbed", "energy_dissipated", "peak_deceleration_g")
_UNITS = {"time": "s", "crush": "m", "velocity": "m/s", "acceleration": "m/s²"}
# further outputs are named like a two-mass model's: x1, v1, a1, relative_crush
_EXTRA_UNITS = ((re.compile(r"x\d*|.*crush"), "m"), (re.compile(r"v\d*|.*velocity"), "m/s"),
                (re.compile(r"a\d*|.*acceleration"), "m/s²"))


def column_unit(label):
    """The SI unit of a kinematics output, told from its label ('' when it cannot be told).

    Parameters
    ----------
    label : str
        An output label: ``"crush"``, ``"velocity"``, ``"acceleration"``,
        or a further output such as a two-mass model's ``"x1"``, ``"v1"``,
        ``"a1"`` or ``"relative_crush"``.

    Returns
    -------
    str

    Examples
    --------
    >>> column_unit("crush"), column_unit("v1"), column_unit("relative_crush"), column_unit("mode")
    ('m', 'm/s', 'm', '')
    """
    if label in _UNITS:
        return _UNITS[label]
    for pattern, unit in _EXTRA_UNITS:
        if pattern.fullmatch(label):
            return unit
    return ""


def require_pandas(what):
    """Import pandas for `what`, or say how to install it.

    pandas is not a dependency of crashctl: only the ``to_pandas`` methods
    need it.

    Parameters
    ----------
    what : str
        What needs it, for the message.

    Returns
    -------
    module
        pandas.

    Raises
    ------
    ImportError
        When pandas is not installed.

    Examples
    --------
    >>> require_pandas("a table").DataFrame({"crush [m]": [0.0, 0.1]}).shape
    (2, 1)
    """
    try:
        import pandas
    except ImportError:
        raise ImportError(f"{what} needs pandas, which is not installed; install it with "
                          "'python -m pip install pandas'") from None
    return pandas


def _named(label, unit):
    return f"{label} [{unit}]" if unit else label


def _html_table(caption, head, rows):
    """A small HTML table (notebook display) of text cells."""
    cells = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
                   for row in rows)
    return (f"<table><caption style=\"text-align:left\">{html.escape(caption)}</caption>"
            f"<thead><tr>{cells}</tr></thead><tbody>{body}</tbody></table>")


def _number(value, digits=4, factor=1.0):
    return "—" if value is None or not np.isfinite(value) else f"{value * factor:.{digits}g}"


class Kinematics(ct.TimeResponseData):
    """Crush, velocity and acceleration of a crash, with its metrics.

    Parameters
    ----------
    time : array_like
        Strictly increasing time [s], t = 0 at first contact.
    crush, velocity, acceleration : array_like
        Crush toward the barrier [m], velocity [m/s] (starts at ``v0 > 0``),
        acceleration [m/s²] (negative while the car is stopped).
    v0 : float, optional
        Impact speed [m/s]; default ``velocity[0]``.
    mass : float, optional
        Mass [kg], for the energies.
    extra : dict of str to array_like, optional
        Further outputs (for example the crush of each mass of a two-mass model).
    title, sysname : str, optional
        Labels used by ``plot()``.

    Attributes
    ----------
    metrics : CrashMetrics
        All metrics; the common ones are also attributes: ``max_crush``,
        ``time_of_max_crush``, ``separation_time``, ``rebound_velocity``,
        ``restitution``, ``delta_v``, ``peak_deceleration``, ...

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 0.2, 2001)
    >>> w, v0 = 20.0, 10.0
    >>> kin = Kinematics(t, v0 / w * np.sin(w * t), v0 * np.cos(w * t),
    ...                  -v0 * w * np.sin(w * t), mass=1000.0)
    >>> round(kin.max_crush, 6)
    0.5
    >>> kin
    Kinematics(2001 samples, 0–200 ms, v0 = 10 m/s, mass = 1000 kg; C = 0.5 m at t_m = 78.54 ms, peak deceleration 20.39 g)
    >>> list(kin.to_pandas().columns)
    ['time [s]', 'crush [m]', 'velocity [m/s]', 'acceleration [m/s²]']
    """

    def __init__(self, time, crush, velocity, acceleration, *, v0=None, mass=None,
                 extra=None, title=None, sysname=None):
        time = time_array(time)
        n = time.size
        rows = [sample_array("crush", crush, n), sample_array("velocity", velocity, n),
                sample_array("acceleration", acceleration, n)]
        labels = ["crush", "velocity", "acceleration"]
        for name, values in (extra or {}).items():
            rows.append(sample_array(name, values, n))
            labels.append(name)
        if v0 is None and not rows[1][0] > 0:
            raise CrashDataError(f"the velocity starts at {rows[1][0]!r} m/s, but a crash record starts "
                             "at the impact speed v0 > 0 (DESIGN conventions: velocity toward the "
                             "barrier); give v0= or flip the sign")
        self.v0 = float(rows[1][0]) if v0 is None else positive_scalar("v0", v0)
        self.mass = None if mass is None else positive_scalar("mass", mass)
        super().__init__(time, np.vstack(rows), output_labels=labels, issiso=False,
                         plot_inputs=False, title=title or "Crash kinematics",
                         sysname=sysname or "crash")

    @property
    def crush(self):
        """Crush x(t) [m]."""
        return self.outputs[0]

    @property
    def velocity(self):
        """Velocity v(t) [m/s]."""
        return self.outputs[1]

    @property
    def acceleration(self):
        """Acceleration a(t) [m/s²]."""
        return self.outputs[2]

    def output(self, name):
        """The output row called `name` (one of ``output_labels``).

        Parameters
        ----------
        name : str
            An output label, e.g. ``"x1"`` of a two-mass response.
        """
        try:
            return self.outputs[self.output_labels.index(name)]
        except ValueError:
            raise KeyError(f"no output {name!r}; available: {', '.join(self.output_labels)}") from None

    def columns(self):
        """The samples as named columns with their units, time first.

        Returns
        -------
        dict of str to ndarray
            ``"time [s]"``, ``"crush [m]"``, ``"velocity [m/s]"``,
            ``"acceleration [m/s²]"`` and any further outputs (a two-mass
            model's ``"x1 [m]"``, ...); a model response adds its energies [J].

        Examples
        --------
        >>> import numpy as np
        >>> t = np.linspace(0.0, 0.1, 11)
        >>> list(Kinematics(t, 10 * t, 10 - t, -np.ones(11)).columns())
        ['time [s]', 'crush [m]', 'velocity [m/s]', 'acceleration [m/s²]']
        """
        out = {_named("time", "s"): self.time}
        for label, row in zip(self.output_labels, self.outputs):
            out[_named(label, column_unit(label))] = row
        return out

    def to_pandas(self):
        """The samples as a `pandas.DataFrame`, one column per signal, named with its unit.

        python-control's `TimeResponseData.to_pandas` names the columns by
        the output labels alone (``crush``, ...); a crash record mixes
        metres, m/s and m/s², so here every column says its unit (see
        `columns`). pandas is needed, but not a dependency of crashctl.

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        ImportError
            If pandas is not installed.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.linspace(0.0, 0.1, 11)
        >>> df = Kinematics(t, 10 * t, 10 - t, -np.ones(11)).to_pandas()
        >>> df.shape, df.columns[3]
        ((11, 4), 'acceleration [m/s²]')
        """
        pandas = require_pandas("to_pandas")
        return pandas.DataFrame(self.columns())

    def _describe(self):
        """The words of the repr after the class name: what the record is, then its metrics."""
        t = self.time
        head = [f"{t.size} samples", f"{_number(t[0], 4, 1e3)}–{_number(t[-1], 4, 1e3)} ms",
                f"v0 = {self.v0:.4g} m/s"]
        if self.mass is not None:
            head.append(f"mass = {self.mass:.6g} kg")
        m = self.metrics
        if np.isfinite(m.max_crush):
            tail = [f"C = {m.max_crush:.4g} m at t_m = {m.time_of_max_crush * 1e3:.4g} ms"]
        else:
            tail = ["no maximum crush in the record"]
        if np.isfinite(m.peak_deceleration):
            tail.append(f"peak deceleration {m.peak_deceleration_g:.4g} g")
        return ", ".join(head) + "; " + ", ".join(tail)

    def __repr__(self):
        model = getattr(self, "model", None)
        what = "" if model is None else f"{model!r}, "
        return f"{type(self).__name__}({what}{self._describe()})"

    def _repr_html_(self):
        model = getattr(self, "model", None)
        caption = f"{type(self).__name__}" + ("" if model is None else f" of {model!r}") + \
            f": {self.time.size} samples, v0 = {self.v0:.4g} m/s" + \
            ("" if self.mass is None else f", mass = {self.mass:.6g} kg")
        m = self.metrics
        rows = [(metric.label, _number(getattr(m, metric.key), 4, metric.factor),
                 metric.display_unit) for metric in METRICS
                if self.mass is not None or metric.unit != "J"]
        return _html_table(caption, ("metric", "value", "unit"), rows)

    @cached_property
    def metrics(self):
        """The `CrashMetrics` of these kinematics."""
        return crash_metrics(self.time, self.crush, self.velocity, self.acceleration,
                             v0=self.v0, mass=self.mass)

    @cached_property
    def severity(self):
        """The pulse severity metrics (`crashctl.severity.PulseSeverity`): OLC, ESW, ...

        The occupant load criterion (Euro NCAP: 65 mm free flight, 235 mm
        restraint), the equivalent square wave, the mean deceleration to the
        velocity zero and its time, for a test and a model response alike.

        Examples
        --------
        >>> import crashctl as cc
        >>> s = cc.datasets.nhtsa_10146().integrate().severity
        >>> round(s.olc_g, 2), round(1e3 * s.time_to_zero_velocity, 1)
        (29.26, 74.2)
        """
        from .severity import pulse_severity

        return pulse_severity(self)

    def __getattr__(self, name):
        # metric attributes (max_crush, ...) are read from the cached metrics object
        if name in _METRIC_NAMES:
            return getattr(self.metrics, name)
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")

    def _require_mass(self):
        if self.mass is None:
            raise CrashDataError("these kinematics have no mass; give mass= to compute energies")
        return self.mass

    @property
    def kinetic_energy(self):
        """Kinetic energy ½ m v(t)² [J]."""
        return 0.5 * self._require_mass() * self.velocity ** 2

    @property
    def absorbed_energy(self):
        """Crush energy absorbed so far, ½ m (v0² − v(t)²) [J] (the paper's Fig. 11)."""
        return 0.5 * self._require_mass() * (self.v0 ** 2 - self.velocity ** 2)

    def window(self, start=None, stop=None):
        """The samples with ``start <= time <= stop`` as new kinematics.

        Parameters
        ----------
        start, stop : float, optional
            Times [s]; default the record's ends.
        """
        keep = np.ones(self.time.size, bool)
        if start is not None:
            keep &= self.time >= start
        if stop is not None:
            keep &= self.time <= stop
        if keep.sum() < 2:
            raise CrashDataError(f"the window [{start}, {stop}] s holds fewer than 2 samples of "
                             f"the record [{self.time[0]}, {self.time[-1]}] s")
        extra = {lab: self.outputs[i][keep] for i, lab in enumerate(self.output_labels) if i >= 3}
        return Kinematics(self.time[keep], self.crush[keep], self.velocity[keep],
                          self.acceleration[keep], v0=self.v0, mass=self.mass, extra=extra,
                          title=self.title, sysname=self.sysname)
