"""The kinematics type shared by measured pulses and model responses.

`Kinematics` is a python-control `TimeResponseData` whose first three outputs
are crush [m], velocity [m/s] and acceleration [m/s²]. So it plots with
``.plot()``, converts with ``.to_pandas()``, and carries the crash metrics of
DESIGN §4 as attributes computed by `crashctl.metrics.crash_metrics`.
"""

from functools import cached_property

import control as ct
import numpy as np

from ._validation import positive_scalar, sample_array, time_array
from .errors import CrashDataError
from .metrics import crash_metrics

__all__ = ["Kinematics"]

_METRIC_NAMES = ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                 "restitution", "delta_v", "peak_deceleration", "time_of_peak_deceleration",
                 "mean_deceleration", "energy_absorbed", "energy_dissipated", "peak_deceleration_g")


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
    >>> list(kin.to_pandas().columns)
    ['time', 'crush', 'velocity', 'acceleration']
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

    @cached_property
    def metrics(self):
        """The `CrashMetrics` of these kinematics."""
        return crash_metrics(self.time, self.crush, self.velocity, self.acceleration,
                             v0=self.v0, mass=self.mass)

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
