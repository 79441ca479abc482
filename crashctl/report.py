"""The crash-model report: fit every model to a test and write the findings to a folder.

`write_report` is what ``crashctl report`` runs. For one test it writes

``summary.md``
    Markdown tables: the test's metrics; the ranking of the models; for each
    model its parameters with standard errors, characteristic coefficients,
    poles, goodness of fit and the errors of its metrics; the files.
``results.json``
    The same numbers, machine-readable, in SI units (``null`` where a value
    does not exist, e.g. a model that never separates from the barrier),
    and the list of the files the report wrote.
``timeseries.csv``
    The test's crush, velocity and acceleration and every model's, on the
    test's time base, one column each, named with its unit.
``kinematics.png``, ``energy.png``, ``pole_zero.png``, ``bode.png``
    Test against models like the seed paper's Figs. 8–10 and 11, and the
    fitted models as python-control systems.
``force_deflection.png``
    Barrier force against crush: the test's measured force (where there is
    one) and m·(−a) of its pulse, and each model's own barrier force.
``occupants.png``
    For a test with chest channels: each occupant's measured chest
    deceleration, the fitted restraint's and the same restraint driven by
    the best model.

The summary and results.json also hold the pulse severity metrics (OLC,
ESW, v0/t_m, t_m) of the test and every model; the barrier force's
impulse over the contact against m·ΔV and its work ∫F dx to the maximum
crush against ½ m v0², when the barrier force was measured (an NHTSA test
whose load cells are on disk, the built-in test 10146, or a record given
by the caller); and each occupant's restraint fitted to its chest channel
(`crashctl.fit_occupant`). What cannot be computed for a model or an
occupant is stated with its reason, never an aborted report.

A model that cannot be fitted to the test is a row of the ranking with the
reason, and the others are reported; only a test that never stops (or
that no model fits) is an error.

The report is assembled in a hidden temporary folder beside the target and
moved into place only when it is complete (`crashctl.io.atomic.replace_folder`):
an error or an interrupt never leaves a half-written report or a temporary
folder, and an existing report is replaced only by a finished one. A report
never loses a file of the user's: it replaces only the files an earlier
report wrote there (listed in its ``results.json``) and carries every other
file and folder over into the new report (`replace_folder`). A folder that
is not a crashctl report is replaced only when forced, its files kept too;
a read-only folder never is.

A car-to-car test — two vehicles measured in one head-on collision — gets
a report of its own (`CarToCar`, `write_car_to_car_report`): each
vehicle's pulse integrated from its own impact speed, their relative
motion (closing velocity, mutual crush), each vehicle's ΔV and peak
deceleration, the time of common velocity, the restitution and the crush
energy, in ``summary.md``, ``results.json``, ``timeseries.csv`` and the
figure ``car_to_car.png``. The barrier metrics, which do not apply to a
vehicle that meets another, are not reported, and no model is fitted.

Everything model-specific the report states — parameter units, characteristic
coefficients, poles, equivalent models, which mass a response refers to — it
asks the model for, so a newly registered model is reported like the others.
"""

import csv
import dataclasses
import io
import json
import math
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

import numpy as np
from scipy.integrate import cumulative_trapezoid

from . import __version__, plotting
from .errors import CrashctlError, CrashDataError, FitError
from .fitting import DEFAULT_MODELS, compare
from .fitting.problem import filter_class
from .io import atomic
from .kinematics import Kinematics, column_unit
from .metrics import COMPARED, METRICS, _peak, hermite_interpolate
from .models import MODELS
from .plotting import _is_system, _linear
from .severity import pulse_severity
from .units import G0, to_kmh

#: the report tables' column headings of the compared metrics
_HEADINGS = {"max_crush": "C", "time_of_max_crush": "t_m", "rebound_velocity": "v′",
             "restitution": "e", "peak_deceleration": "peak decel.",
             "time_of_peak_deceleration": "t_peak"}
_METRIC_HEAD = " | ".join(_HEADINGS[k] for k in COMPARED) + " |"
_METRIC_RULE = "---:|" * len(COMPARED)

__all__ = ["DEFAULT_MODELS", "DATA_FILES", "FIGURES", "ReportError", "fit_models", "write_report",
           "TestChannels", "find_channels", "Channels",
           "write_reports", "results_dict", "summary_markdown", "timeseries_columns",
           "timeseries_csv", "jsonable", "check_target", "replace_folder", "report_files",
           "polynomial_text", "equivalents", "across_speeds", "speeds_dict", "CarToCar",
           "CarToCarVehicle", "CAR_TO_CAR_FILES", "CAR_TO_CAR_FIGURE", "car_to_car_columns",
           "car_to_car_dict", "car_to_car_markdown", "write_car_to_car_report"]

#: the files every report writes besides its figures
DATA_FILES = ("summary.md", "results.json", "timeseries.csv")
#: the figures a report may write, in the order it writes them: the last two only for a test
#: that has the channels for them (a force–deflection curve of m·(−a) it always has)
FIGURES = ("kinematics.png", "energy.png", "pole_zero.png", "bode.png", "force_deflection.png",
           "occupants.png")
_MARKER = "crashctl_version"
#: the key of results.json that lists the files the report wrote
_FILES = "files"
# a folder that holds more files of the user's than this is not a report folder
# gone astray but a workspace, which a report should not be swapped into
_MAX_KEPT = 10_000
#: names of the characteristic coefficients, in the order a model gives them
_COEFFICIENT_NAMES = "tuvwxyz"
_SUPERSCRIPTS = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")


# ---------------------------------------------------------------------------
# small helpers

def jsonable(value):
    """`value` with numpy scalars and arrays, tuples and non-finite floats made JSON-ready.

    NaN and ±inf become None (``null``), so the output is strict JSON.

    Parameters
    ----------
    value : object
        Nested dicts, lists and tuples of numbers, numpy values and strings.

    Returns
    -------
    object

    Examples
    --------
    >>> import numpy as np
    >>> jsonable({"a": np.float64(1.5), "b": (1, float("nan")), "c": np.arange(2)})
    {'a': 1.5, 'b': [1, None], 'c': [0, 1]}
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, complex):
        return [jsonable(value.real), jsonable(value.imag)]
    return value


def _cell(text):
    """`text` for one cell of a Markdown table."""
    return text.replace("|", "\\|").replace("\n", " ")


def _num(x, digits=4, factor=1.0):
    """A number for a table: `digits` significant digits, '—' when it does not exist."""
    if x is None or not np.isfinite(x):
        return "—"
    return f"{x * factor:.{digits}g}"


def _percent(x):
    return "—" if x is None or not np.isfinite(x) else f"{x:+.1f} %"


def _poles(model):
    return [[float(p.real), float(p.imag)] for p in model.poles()]


def _pole_text(model):
    parts = []
    for p in model.poles():
        if abs(p.imag) < 1e-12 * max(abs(p), 1e-300):
            parts.append(f"{p.real:.4g}")
        elif p.imag > 0:
            parts.append(f"{p.real:.4g} ± {p.imag:.4g}i")
    return ", ".join(parts)


def _registry_order(names):
    """`names` sorted by where they stand in the model registry (unregistered ones last)."""
    order = {name: i for i, name in enumerate(MODELS)}
    return sorted(names, key=lambda name: order.get(name, len(order)))


def equivalents(model):
    """A model's dynamically equivalent forms by name, in registry order ({} if it has none).

    A two-phase model answers for its loading law.

    Parameters
    ----------
    model : CrashModel or TwoPhase

    Returns
    -------
    dict
        Name → model, the model itself included.

    Examples
    --------
    >>> import crashctl as cc
    >>> list(equivalents(cc.Hybrid2(k1=1.36e4, k2=5.98e5, c=1.87e4, m=873.0)))
    ['hybrid1', 'hybrid2']
    >>> equivalents(cc.Kelvin(k=4e5, c=2e4, m=1500.0))
    {}
    """
    law = _linear(model)
    found = {} if law is None else law.equivalents()
    return {name: found[name] for name in _registry_order(found)}


def polynomial_text(model, coefficients=None):
    """The characteristic polynomial written in the convention of the model's coefficients.

    The model states its coefficients (``model.coefficients``) with the signs
    its source uses; they are matched against the monic characteristic
    polynomial to write it out, e.g. ``s³ − t s² + u s − v`` for the seed
    paper's hybrids. A two-phase model answers for its loading law.

    Parameters
    ----------
    model : CrashModel or TwoPhase
    coefficients : sequence of float, optional
        Default: the model's.

    Returns
    -------
    str or None
        None when the model has no coefficients, or they do not match its
        polynomial term by term.

    Examples
    --------
    >>> import crashctl as cc
    >>> polynomial_text(cc.Hybrid1(k1=1.3e4, k2=5.8e5, c=1.8e4, m=873.0))
    's³ − t s² + u s − v'
    >>> polynomial_text(cc.TwoMass(m1=450, m2=900, k1=1.1e6, k2=6.9e5, c1=1.3e4, c2=9.8e3))
    's⁴ + t s³ + u s² + v s + w'
    """
    law = _linear(model)
    if law is None:
        return None
    coefficients = law.coefficients if coefficients is None else coefficients
    if coefficients is None:
        return None
    poly = law.characteristic_polynomial()
    n = len(poly) - 1
    if len(coefficients) != n or n > len(_COEFFICIENT_NAMES):
        return None
    text = "s" + str(n).translate(_SUPERSCRIPTS)
    for i, (name, c) in enumerate(zip(_COEFFICIENT_NAMES, coefficients)):
        p = poly[i + 1]
        if math.isclose(p, c, rel_tol=1e-9, abs_tol=0.0):
            sign = "+"
        elif math.isclose(p, -c, rel_tol=1e-9, abs_tol=0.0):
            sign = "−"
        else:
            return None
        power = n - 1 - i
        term = name if power == 0 else f"{name} s" + ("" if power == 1 else
                                                      str(power).translate(_SUPERSCRIPTS))
        text += f" {sign} {term}"
    return text


def _coefficients_line(model, coefficients, prefix):
    """One sentence with a model's characteristic coefficients."""
    names = _COEFFICIENT_NAMES
    values = ", ".join(f"{n} = {c:.6g}" for n, c in zip(names, coefficients))
    text = polynomial_text(model, coefficients)
    if text is None:
        return f"{prefix} coefficients: {values}"
    # signs other than the monic polynomial's are the convention the model's source uses
    convention = " (paper's signs)" if " − " in text else ""
    return f"{prefix} polynomial {text}{convention}: {values}"


def _test_name(kin, pulse):
    if pulse is not None:
        info = pulse.channel
        stem = f"{info.test}" if info.test else (Path(pulse.source).stem if pulse.source else "test")
        name = f"{stem}-{info.code}" if info.code else stem
    else:
        name = kin.sysname or "test"
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._") or "test"


def _split(data):
    """(Kinematics, Pulse or None) of a Pulse or Kinematics."""
    if isinstance(data, Kinematics):
        kin, pulse = data, None
    elif hasattr(data, "integrate"):
        kin, pulse = data.integrate(), data
    else:
        raise TypeError(f"a report needs a Pulse or Kinematics, got {type(data).__name__}")
    if kin.mass is None:
        raise ValueError("the test has no mass, needed to fit the models; give its mass [kg]")
    if kin.time[0] < 0:
        kin = kin.window(0.0, None)
    return kin, pulse


# ---------------------------------------------------------------------------
# what the test measured besides its pulse: barrier force, occupants' chests

#: the figures a report draws when the test has the channels for them
BARRIER_FIGURE = "force_deflection.png"
OCCUPANT_FIGURE = "occupants.png"
# what a severity, force or occupant computation may raise on data it cannot use: the
# report then states the reason instead of stopping
_RECOVERABLE = (CrashctlError, ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError)


def _reason(exc):
    return str(exc).strip() or type(exc).__name__


class TestChannels:
    """The channels of a test besides its pulse that a report uses.

    Attributes
    ----------
    barrier : crashctl.forces.BarrierForce or None
        The measured barrier force, prepared (offset, CFC, t >= 0).
    barrier_source : str or None
        Where it came from.
    barrier_reason : str or None
        Why a barrier force the test lists could not be read (None when
        it was, or when the test lists none).
    chests : list of (str, Pulse)
        Each occupant's label and chest X acceleration, as read (raw).
    chest_reason : str or None
        Why the chest channels the test lists could not be read.
    """

    __test__ = False           # not a test class, whatever pytest thinks of the name

    def __init__(self, barrier=None, barrier_source=None, barrier_reason=None, chests=(),
                 chest_reason=None):
        self.barrier, self.barrier_source = barrier, barrier_source
        self.barrier_reason, self.chest_reason = barrier_reason, chest_reason
        self.chests = list(chests)

    def __repr__(self):
        force = "none" if self.barrier is None else f"{len(self.barrier.channels)} channel(s)"
        return f"TestChannels(barrier {force}, {len(self.chests)} chest channel(s))"


def _nhtsa_spec(pulse):
    """The EV5 specification (path) beside the files a pulse was read from, or the .zip
    holding them; None for anything else."""
    source = getattr(pulse, "source", None)
    if not source:
        return None
    # an average of channels names its files joined by the path separator
    first = Path(str(source).split(os.pathsep)[0])
    if first.suffix.lower() in (".ev5", ".zip") and first.is_file():
        return first
    folder = first if first.is_dir() else first.parent
    try:
        specs = [p for p in folder.iterdir() if p.suffix.lower() == ".ev5" and p.is_file()]
    except OSError:
        return None
    return specs[0] if len(specs) == 1 else None


@contextmanager
def _nhtsa_test(path):
    """(EV5 spec, curve numbers with a file, where to read a channel from) of an NHTSA test
    folder or zip; None when `path` is not one."""
    import tempfile

    from .io.common import _Archive
    from .io.nhtsa import _Ev5Spec, _nhtsa_files

    if path.suffix.lower() != ".zip":
        try:
            spec = _Ev5Spec(path)
        except CrashctlError:
            yield None
            return
        yield spec, set(_nhtsa_files(path.parent, path.stem)), path
        return
    with _Archive(path) as archive, tempfile.TemporaryDirectory(prefix="crashctl-") as tmp:
        specs = [n for n in archive.members if n.lower().endswith(".ev5")]
        if len(specs) != 1 or any(n.lower().endswith(".mme") for n in archive.members):
            yield None
            return
        try:
            spec = _Ev5Spec(archive.extract([specs[0]], tmp)[0])
        except CrashctlError:
            yield None
            return
        folder = str(PurePosixPath(specs[0]).parent)
        prefix = "" if folder == "." else folder + "/"
        pattern = re.compile(rf"^{re.escape(spec.path.stem)}(tsv)?\.(\d{{3,4}})$", re.IGNORECASE)
        curves = {int(m.group(2)) for n in archive.members if n.startswith(prefix)
                  for m in [pattern.match(n[len(prefix):])] if m}
        yield spec, curves, path


def _pulse_vehicle(spec, pulse):
    """The EV5 vehicle number of the pulse's channel (None if it cannot be told)."""
    vehicles = set()
    for code in str(pulse.channel.code or "").split("+"):
        if code.isdigit() and int(code) in spec.channels:
            vehicles.add(spec.channels[int(code)].vehicle)
    return vehicles.pop() if len(vehicles) == 1 else None


def _is_chest_x(ch):
    """An occupant's chest accelerometer along X: seat location 01, 02, ..., attachment CHST."""
    return (ch.sensor.upper() == "AC" and ch.attachment.upper() == "CHST"
            and ch.axis.upper().startswith("X") and ch.location.isdigit()
            and int(ch.location) != 0)


def _builtin_barrier(spec, cfc):
    """The shipped barrier force of the built-in test 10146, when `spec` is its specification."""
    from . import datasets

    try:
        if spec.resolve().parent != Path(datasets.path()).resolve():
            return None
    except OSError:
        return None
    return datasets.nhtsa_10146_barrier_force(prepared=False).prepare(cfc)


def find_channels(pulse, *, barrier=True, occupants=True):
    """The barrier force and chest channels of an NHTSA test that a pulse was read from.

    Only the test's EV5 specification is read to find them, so a test
    without them costs next to nothing. The barrier force is the sum of the
    barrier's X load cells (`crashctl.read_barrier_force`) when the
    INSTRUMENTATION section lists them with their files beside it; for the
    built-in test 10146, whose 176 cells ship in a separate archive
    (`crashctl.datasets.barrier_path`), it is that archive's. The chest
    channels are each occupant's primary chest X accelerometer with a file
    on disk. A pulse that is not from an NHTSA test on disk has neither.

    Parameters
    ----------
    pulse : Pulse
        The vehicle pulse as read (its ``source`` names its files).
    barrier, occupants : bool, default True
        Look for the barrier force and for the chest channels.

    Returns
    -------
    TestChannels
        A channel the spec lists but that cannot be read is no error: its
        reason is in ``barrier_reason`` / ``chest_reason``.
    """
    from .forces import _is_barrier_cell, read_barrier_force
    from .io import read_test

    found = TestChannels()
    path = _nhtsa_spec(pulse) if hasattr(pulse, "channel") else None
    if path is None:
        return found
    with _nhtsa_test(path) as test:
        if test is None:
            return found
        spec, on_disk, where = test
        cfc = pulse.channel.filter_class
        if barrier:
            cells = [c for c, ch in spec.channels.items() if _is_barrier_cell(ch)]
            try:
                force = _builtin_barrier(path, cfc) if path.suffix.lower() == ".ev5" else None
                if force is not None:
                    found.barrier_source = force.source
                elif cells and any(c in on_disk for c in cells):
                    force = read_barrier_force(where).prepare(cfc)
                    found.barrier_source = f"{len(force.channels)} barrier load cells of {where}"
                elif cells:
                    found.barrier_reason = (f"the test lists {len(cells)} barrier load cells, "
                                            f"but none of their files is beside "
                                            f"{spec.path.name}")
                found.barrier = force
            except _RECOVERABLE as exc:
                found.barrier_reason = _reason(exc)
        if occupants:
            vehicle = _pulse_vehicle(spec, pulse)
            seats = {}
            for c, ch in sorted(spec.channels.items()):
                if not _is_chest_x(ch) or c not in on_disk or (vehicle is not None
                                                               and ch.vehicle != vehicle):
                    continue
                seat = (ch.vehicle, int(ch.location))
                # the primary sensor of a seat, not its redundant twin
                if seat not in seats or (ch.status.upper() == "P"
                                         and seats[seat].status.upper() != "P"):
                    seats[seat] = ch
            try:
                for seat, ch in sorted(seats.items()):
                    chest, _ = read_test(where, channel=ch.curve)
                    found.chests.append((f"{ch.description} ({ch.code})", chest))
            except _RECOVERABLE as exc:
                found.chests = []
                found.chest_reason = _reason(exc)
    return found


def _severity(kin):
    """(PulseSeverity, None) or (None, why it cannot be computed)."""
    try:
        return pulse_severity(kin), None
    except _RECOVERABLE as exc:
        return None, _reason(exc)


class _BarrierCheck:
    """The barrier force's momentum and energy balance, and the force–deflection curves."""

    def __init__(self, kin, comparison, force=None, source=None, reason=None):
        from .forces import force_deflection

        self.force, self.source, self.reason = force, source, reason
        self.impulse = self.momentum = self.span = None
        self.measured = None
        if force is not None:
            try:
                # over the contact: from impact to separation, or to the end of the record
                # common to force and pulse when the test does not separate inside it
                end = min(float(force.time[-1]), float(kin.time[-1]))
                t_sep = kin.metrics.separation_time
                stop = min(t_sep, end) if np.isfinite(t_sep) else end
                delta_v = (kin.metrics.delta_v if np.isfinite(t_sep) and stop == t_sep
                           else kin.v0 - float(np.interp(stop, kin.time, kin.velocity)))
                self.span = (0.0, stop)
                self.impulse = force.impulse(stop=stop)
                self.momentum = kin.mass * delta_v
                cells = len(force.channels)
                self.measured = force_deflection(
                    kin, force, prepare=False,
                    label="test: barrier force" + (f" ({cells} cells)" if cells > 1 else ""))
            except _RECOVERABLE as exc:
                self.reason = f"the barrier force record could not be used: {_reason(exc)}"
                self.impulse = self.momentum = self.span = self.measured = None
        # m·(−a) of the test: the curve there always is, measured force or not
        self.inertial = dataclasses.replace(force_deflection(kin, label="test: m·(−a)"),
                                            origin="m·(−a) of the test's pulse")
        self.models = {}
        for r in comparison.results:
            try:
                # a model of one mass has massless junctions: its m·(−a) is its barrier force
                curve = dataclasses.replace(force_deflection(r.response, label=r.model.name),
                                            origin="the model's barrier force")
                self.models[r.model.name] = (curve, None)
            except _RECOVERABLE as exc:
                self.models[r.model.name] = (None, _reason(exc))

    @property
    def ratio(self):
        if self.impulse is None or not self.momentum:
            return None
        return self.impulse / self.momentum

    @staticmethod
    def _curve(curve):
        if curve is None:
            return None
        return {"origin": curve.origin, "peak_force": curve.peak_force,
                "max_crush": curve.max_crush, "energy_to_max_crush": curve.energy,
                "kinetic_energy": curve.kinetic_energy, "energy_ratio": curve.ratio}

    def as_dict(self):
        force = self.force
        return {"measured": self.measured is not None, "source": self.source,
                "reason": self.reason,
                "channels": None if force is None else len(force.channels),
                "filter_class": None if force is None else force.filter_class,
                "history": None if force is None else list(force.history),
                "peak_force": None if force is None else force.peak_force,
                "time_of_peak_force": None if force is None else force.time_of_peak_force,
                "impulse_span": None if self.span is None else list(self.span),
                "impulse": self.impulse, "momentum_change": self.momentum,
                "impulse_ratio": self.ratio,
                "test": self._curve(self.measured),
                "test_inertial": self._curve(self.inertial),
                "models": {name: {**(self._curve(c) or {}), "reason": why}
                           for name, (c, why) in self.models.items()}}


class _OccupantCheck:
    """One occupant's restraint fitted to its chest channel, and its prediction."""

    def __init__(self, label, pulse, chest, best):
        from .filters import cfc_filter
        from .occupant import fit_occupant

        self.label, self.fit, self.reason = label, None, None
        self.prediction = self.prediction_chest = None
        self.prediction_reason = None
        self.measured_channel = chest
        try:
            self.fit = fit_occupant(pulse, chest)
        except _RECOVERABLE as exc:
            self.reason = _reason(exc)
            return
        if best is None:
            self.prediction_reason = "no fitted vehicle model"
            return
        self.best = best.model.name
        try:
            response = self.fit.occupant.response(best.response)
            chest = response.chest_acceleration
            dt = float(response.time[1] - response.time[0])
            # the same filter as the measured chest and the fitted model's chest, so that
            # the three peaks are comparable
            if self.fit.cfc is not None:
                chest = cfc_filter(chest, dt, self.fit.cfc)
            self.prediction = response
            self.prediction_chest = chest
            self.prediction_peak = _peak(response.time, chest)
        except _RECOVERABLE as exc:
            self.prediction = self.prediction_chest = None
            self.prediction_reason = _reason(exc)

    def as_dict(self):
        out = {"label": self.label, "channel": self.measured_channel.channel.code,
               "channel_name": self.measured_channel.channel.name, "reason": self.reason}
        fit = self.fit
        if fit is None:
            return out
        (pm, tm), (pp, tp) = fit.measured_peak, fit.model_peak
        out.update(law=fit.law, parameters=dict(fit.parameters),
                   standard_errors=dict(fit.standard_errors), window=list(fit.window),
                   cfc=fit.cfc, rmse=fit.rmse, rsquare=fit.rsquare, n=fit.n,
                   measured_peak_chest_deceleration=pm, measured_time_of_peak=tm,
                   model_peak_chest_deceleration=pp, model_time_of_peak=tp,
                   engagement_time=fit.response.engagement_time,
                   engagement_velocity=fit.response.engagement_velocity,
                   max_relative_displacement=fit.response.max_relative_displacement,
                   prediction={"vehicle_model": getattr(self, "best", None),
                               "peak_chest_deceleration": (None if self.prediction is None
                                                           else self.prediction_peak[0]),
                               "time_of_peak": (None if self.prediction is None
                                                else self.prediction_peak[1]),
                               "engagement_velocity": (None if self.prediction is None else
                                                       self.prediction.engagement_velocity),
                               "reason": self.prediction_reason})
        return out


class Channels:
    """What a report computes besides the fits: severity, barrier balance, occupants.

    Parameters
    ----------
    kin : Kinematics
        The test (t >= 0).
    comparison : crashctl.Comparison
    pulse : Pulse, optional
        The prepared vehicle pulse (needed for the occupants).
    found : TestChannels, optional
        The test's barrier force and chest channels (`find_channels`);
        default none: the force–deflection curves are then m·(−a).
    progress : callable, optional
    """

    def __init__(self, kin, comparison, *, pulse=None, found=None, progress=None):
        progress = progress or (lambda msg: None)
        found = found or TestChannels()
        self.severity = {"test": _severity(kin)}
        for r in comparison.results:
            self.severity[r.model.name] = _severity(r.response)
        self.barrier = _BarrierCheck(kin, comparison, found.barrier, found.barrier_source,
                                     found.barrier_reason)
        if self.barrier.ratio is not None:
            progress(f"barrier force: impulse {self.barrier.impulse / 1e3:.4g} kN·s = "
                     f"{self.barrier.ratio:.4f} × m·ΔV")
        self.occupants = []
        self.occupant_reason = found.chest_reason
        if found.chests and pulse is None:
            self.occupant_reason = "the test is not a pulse (no time base for the chest channels)"
        elif found.chests:
            for label, chest in found.chests:
                check = _OccupantCheck(label, pulse, chest, comparison.best)
                self.occupants.append(check)
                progress(f"occupant {label}: " + (
                    f"could not fit the restraint: {check.reason}" if check.fit is None else
                    f"restraint fitted, chest peak {check.fit.measured_peak[0] / G0:.1f} g "
                    f"measured, {check.fit.model_peak[0] / G0:.1f} g model"))

    def severity_dict(self, name):
        value, reason = self.severity.get(name, (None, "not computed"))
        if value is None:
            return None, reason
        return value.as_dict(), (value.olc.reason or None)

    def as_dict(self):
        return {"barrier": self.barrier.as_dict(),
                "occupants": [o.as_dict() for o in self.occupants],
                "occupants_reason": self.occupant_reason}


# ---------------------------------------------------------------------------
# the report's content

def results_dict(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                 figures=(), files=None, channels=None):
    """Everything the report states, as a JSON-ready dict (SI units).

    Parameters
    ----------
    kin : Kinematics
        The test (t >= 0).
    comparison : crashctl.Comparison
        The fits, ranked.
    pulse : Pulse, optional
        The processed pulse (for its channel and processing history).
    source : str, optional
        Where the test came from, as the user named it.
    command : str, optional
        The command line that produced the report.
    options : dict, optional
        The fitting options used.
    figures : sequence of str
        File names of the figures.
    files : sequence of str, optional
        Every file the report writes; default `DATA_FILES` and `figures`.
    channels : Channels, optional
        The severity metrics, barrier force balance and occupant fits
        (default: computed, without barrier force or occupants).

    Returns
    -------
    dict
        Keys ``crashctl_version``, ``command``, ``test`` (with its
        ``severity``: `crashctl.severity.PulseSeverity.as_dict`, SI),
        ``options``,
        ``ranking``, ``best``, ``models`` (by name, in rank order; each the
        fit's ``FitResult.as_dict()`` plus ``rank``, ``statistics_by_signal``,
        for a linear model ``poles`` and ``pole_case``, and for a model with
        dynamically equivalent forms (or a loading law with them)
        ``equivalent_hybrids``, their parameters by name, and ``constraints``),
        ``failures`` (``{"model", "reason"}`` of each model that could not
        be fitted), ``barrier`` (the impulse of the measured barrier force
        against m·ΔV and the work ∫F dx to the maximum crush against ½ m v0²
        of the test and each model), ``occupants`` (each occupant's fitted
        restraint, measured and model chest peaks, relative velocity at
        engagement and the chest peak predicted with the best model),
        ``figures`` and ``files``, the files the report wrote: replacing the
        report replaces those and keeps any other. Each model's entry holds
        its ``severity`` too (``null`` with ``severity_reason`` when it
        cannot be computed).
    """
    if channels is None:
        channels = Channels(kin, comparison)
    test = {"name": _test_name(kin, pulse), "source": source,
            "v0": kin.v0, "v0_kmh": to_kmh(kin.v0), "mass": kin.mass,
            "samples": int(kin.time.size), "start": float(kin.time[0]), "stop": float(kin.time[-1]),
            "metrics": kin.metrics.as_dict()}
    test["severity"], test["severity_reason"] = channels.severity_dict("test")
    if pulse is not None:
        info = pulse.channel
        test["channel"] = {"code": info.code, "name": info.name, "unit": info.unit,
                           "test": info.test, "filter_class": info.filter_class,
                           "sample_interval": info.sample_interval}
        test["history"] = list(info.history)
    models = {}
    for rank, result in enumerate(comparison.results, 1):
        entry = {"rank": rank, **result.as_dict()}
        entry["statistics_by_signal"] = {k: v.as_dict() for k, v in result.statistics_by_signal.items()}
        contact = getattr(result, "contact_statistics", None)
        if contact is not None:
            entry["contact_statistics"] = contact.as_dict()
        if _is_system(result.model):
            entry["poles"] = _poles(result.model)
            entry["pole_case"] = result.model.pole_case
        forms = equivalents(result.model)
        if forms:
            # the key keeps the name readers of earlier reports know
            entry["equivalent_hybrids"] = {name: m.parameters for name, m in forms.items()}
            entry["constraints"] = dict(_linear(result.model).constraints)
        entry["severity"], entry["severity_reason"] = channels.severity_dict(result.model.name)
        models[result.model.name] = entry
    best = comparison.best
    return jsonable({_MARKER: __version__, "command": command, "test": test,
                     "options": dict(options or {}),
                     "ranking": [r.model.name for r in comparison.results],
                     "best": None if best is None else best.model.name, "models": models,
                     "failures": [f.as_dict() for f in getattr(comparison, "failures", ())],
                     **channels.as_dict(), "figures": list(figures),
                     _FILES: list(files) if files is not None else [*DATA_FILES, *figures]})


def summary_markdown(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                     figures=(), files=None, channels=None):
    """The report's ``summary.md`` text.

    Parameters
    ----------
    kin, comparison, pulse, source, command, options, figures, files, channels
        As for `results_dict`.

    Returns
    -------
    str
        Markdown.
    """
    if channels is None:
        channels = Channels(kin, comparison)
    name = _test_name(kin, pulse)
    lines = [f"# Crash-model report: {name}", ""]
    if command:
        lines += [f"Produced by `{command}` (crashctl {__version__}).", ""]
    lines += ["## Test", ""]
    rows = [("source", source or "—")]
    if pulse is not None:
        rows.append(("channel", pulse.channel.label))
        rows.append(("processing", "; ".join(pulse.channel.history) or "—"))
    rows += [("impact speed v0", f"{kin.v0:.4g} m/s ({to_kmh(kin.v0):.4g} km/h)"),
             ("mass", f"{kin.mass:.6g} kg"),
             ("record", f"{kin.time.size} samples, {kin.time[0] * 1e3:.4g}–{kin.time[-1] * 1e3:.4g} ms")]
    if options:
        rows.append(("fit", ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                                      for k, v in options.items())))
    lines += ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows] + [""]
    m = kin.metrics
    lines += ["| metric | value | unit |", "|---|---:|---|"]
    for metric in METRICS:
        lines.append(f"| {metric.label} | {_num(getattr(m, metric.key), 4, metric.factor)} | "
                     f"{metric.display_unit} |")
    contact = [getattr(r, "contact_statistics", None) for r in comparison.results]
    has_contact = all(c is not None for c in contact)
    rmse = [r.statistics.rmse for r in comparison.results]
    criterion = getattr(comparison, "criterion", None)
    if criterion is not None and getattr(comparison, "scores", ()):
        rule = (f"by the {criterion.upper().replace('AICC', 'AICc')} of the crush from impact to "
                f"the test's separation, the same span for every model, counting "
                f"n_eff = {comparison.n_eff:.4g} independent samples (`crashctl.compare`)")
    elif has_contact and [c.rmse for c in contact] == sorted(c.rmse for c in contact):
        rule = ("by the RMSE of the crush from impact to the test's separation (contact RMSE), "
                "the same span for every model")
    elif rmse == sorted(rmse):
        rule = "by the RMSE of the crush over the fitted window"
    else:
        rule = "as `crashctl.compare` ranks them"
    # the criterion's difference from the best and the parameters it counts, where ranked by one
    deltas = tuple(getattr(comparison, "deltas", ()) or ()) if criterion is not None else ()
    ic = criterion.upper().replace("AICC", "AICc") if deltas else ""
    counted = (f" k is the number of fitted parameters the criterion counts, Δ{ic} its "
               f"difference from the best model's (above 10: very strong evidence against it)."
               if deltas else "")
    lines += ["", "## Ranking", "",
              f"Ranked {rule}.{counted} RMSE, R² and adj. R² are those of the crush over each "
              "model's fitted window (MATLAB `gof` definitions). Errors are model − test, "
              "relative to the test.", ""]
    failures = tuple(getattr(comparison, "failures", ()))
    # a column for the reasons only where a model failed, so that a complete ranking
    # keeps the table readers (and the README) know
    note = " note |" if failures else ""
    head = ("| rank | model |" + (f" k | Δ{ic} |" if deltas else "") + " RMSE [mm] |"
            + (" contact RMSE [mm] |" if has_contact else ""))
    lines += [head + " R² | adj. R² | " + _METRIC_HEAD + note,
              "|---:|---|" + ("---:|---:|" if deltas else "") + "---:|"
              + ("---:|" if has_contact else "") + "---:|---:|" + _METRIC_RULE
              + ("---|" if failures else "")]
    for rank, r in enumerate(comparison.results, 1):
        st = r.statistics
        errs = " | ".join(_percent(r.metrics[k]["error_percent"]) for k in COMPARED)
        extra = f" {r.contact_statistics.rmse * 1e3:.2f} |" if has_contact else ""
        score = f" {r.contact_statistics.p} | {deltas[rank - 1]:.1f} |" if deltas else ""
        lines.append(f"| {rank} | {r.model.name} |{score} {st.rmse * 1e3:.2f} |{extra} "
                     f"{st.rsquare:.5f} | {st.adjrsquare:.5f} | {errs} |"
                     + (" |" if failures else ""))
    blanks = " — |" * (3 + len(COMPARED) + has_contact + 2 * bool(deltas))
    for failure in failures:
        lines.append(f"| — | {failure.name} |{blanks} not fitted: {_cell(failure.reason)} |")
    lines += ["", "## Models", ""]
    for rank, r in enumerate(comparison.results, 1):
        model = r.model
        lines += [f"### {rank}. {model.name}", "", f"`{model!r}`", "",
                  "| parameter | value | standard error | unit |", "|---|---:|---:|---|"]
        units = {spec.name: spec.unit for spec in model.parameter_specs()}
        for k, v in r.parameters.items():
            se = r.standard_errors.get(k)
            lines.append(f"| {k} | {_num(v, 6)} | {'fixed' if se is None else _num(se, 3)} | "
                         f"{units.get(k, '')} |")
        lines.append("")
        if r.coefficients is not None:
            lines += [_coefficients_line(model, r.coefficients, "Characteristic"), ""]
        forms = equivalents(model)
        if forms:
            lines += ["Dynamically equivalent models (the same transfer function): "
                      + " and ".join(f"`{m!r}`" for m in forms.values()) + ".", ""]
        if _is_system(model):
            lines += [f"Poles [1/s]: {_pole_text(model)} ({model.pole_case}).", ""]
        st = r.statistics
        lines += [f"Goodness of fit (crush, {r.window[0] * 1e3:.4g}–{r.window[1] * 1e3:.4g} ms): "
                  f"SSE = {st.sse:.4g} m², R² = {st.rsquare:.5f}, adj. R² = {st.adjrsquare:.5f}, "
                  f"RMSE = {st.rmse * 1e3:.3f} mm, n = {st.n}.", ""]
        lines += ["| metric | test | model | error |", "|---|---:|---:|---:|"]
        for metric in METRICS:
            if metric.key not in COMPARED:
                continue
            row = r.metrics[metric.key]
            unit = metric.display_unit
            lines.append(f"| {metric.label}{' [' + unit + ']' if unit else ''} | "
                         f"{_num(row['test'], 4, metric.factor)} | "
                         f"{_num(row['model'], 4, metric.factor)} | "
                         f"{_percent(row['error_percent'])} |")
        lines.append("")
        for note in r.notes:
            lines += [f"Note: {note}", ""]
    for failure in failures:
        lines += [f"### — {failure.name} (not fitted)", "", f"The fit failed: {failure.reason}", ""]
    lines += _severity_markdown(channels, comparison)
    lines += _barrier_markdown(channels.barrier, kin)
    lines += _occupants_markdown(channels)
    if figures:
        lines += ["## Figures", ""]
        captions = {"kinematics.png": "Acceleration, velocity and crush: test and models "
                                      "(the paper's Figs. 8–10)",
                    "energy.png": "Crush energy (the paper's Fig. 11) and the best model's "
                                  "energy bookkeeping",
                    "pole_zero.png": "Pole-zero map of the fitted models (force → crush; "
                                     "two-phase models by their loading law)",
                    "bode.png": "Bode plot of the fitted models (force → crush; two-phase "
                                "models by their loading law)",
                    BARRIER_FIGURE: "Force–deflection: barrier force against crush, the test's "
                                    + ("measured force and " if channels.barrier.measured
                                       is not None else "")
                                    + "m·(−a), and each model's own barrier force",
                    OCCUPANT_FIGURE: "Chest deceleration of each occupant: measured, the "
                                     "fitted restraint model, and the same restraint driven by "
                                     "the best vehicle model"}
        for f in figures:
            lines += [f"![{captions.get(f, f)}]({f})", "", f"*{captions.get(f, f)}.*", ""]
    contents = {"summary.md": "this summary",
                "results.json": "the same numbers, machine-readable (SI units), and the list of "
                                "the files the report wrote",
                "timeseries.csv": "time [s]; the test's and every fitted model's crush [m], "
                                  "velocity [m/s] and acceleration [m/s²], on the test's time "
                                  "base, one column each",
                "kinematics.png": "figure: acceleration, velocity and crush",
                "energy.png": "figure: crush energy and energy bookkeeping",
                "pole_zero.png": "figure: pole-zero map", "bode.png": "figure: Bode plot",
                BARRIER_FIGURE: "figure: force–deflection curves",
                OCCUPANT_FIGURE: "figure: occupants' chest deceleration"}
    lines += ["## Files", "", "| file | contents |", "|---|---|"]
    lines += [f"| [{f}]({f}) | {contents.get(f, '')} |"
              for f in (files if files is not None else [*DATA_FILES, *figures])]
    lines += ["", "Replacing this report replaces only these files; anything else in the folder "
                  "is kept.", ""]
    return "\n".join(lines).rstrip() + "\n"


def _g(x):
    return _num(x, 4, 1 / G0)


def _severity_markdown(channels, comparison):
    """The section "Pulse severity": the test's and each model's OLC, ESW, v0/t_m and t_m."""
    lines = ["## Pulse severity", "",
             "OLC: occupant load criterion (Euro NCAP: 65 mm free flight, 235 mm restraint); "
             "ESW: equivalent square wave v0²/(2C); v0/t_m: mean deceleration to the velocity "
             "zero at t_m. The same functions for the test and each model "
             "(`crashctl.severity.pulse_severity`).", "",
             "| | OLC [g] | OLC t1 [ms] | OLC t2 [ms] | ESW [g] | v0/t_m [g] | t_m [ms] | C [m] "
             "| note |", "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    rows = [("test", "test")] + [(r.model.name, r.model.name) for r in comparison.results]
    for label, key in rows:
        value, reason = channels.severity.get(key, (None, "not computed"))
        if value is None:
            lines.append(f"| {label} |" + " — |" * 7 + f" not computed: {_cell(reason)} |")
            continue
        o = value.olc
        lines.append(f"| {label} | {_g(o.value)} | {_num(o.t1, 4, 1e3)} | {_num(o.t2, 4, 1e3)} | "
                     f"{_g(value.esw)} | {_g(value.mean_deceleration_to_stop)} | "
                     f"{_num(value.time_to_zero_velocity, 4, 1e3)} | {_num(value.max_crush)} | "
                     f"{_cell(o.reason) if o.reason else ''} |")
    return lines + [""]


def _channels_text(n):
    return "one channel" if n == 1 else f"{n} channels summed"


def _barrier_markdown(check, kin):
    """The section on the barrier force: momentum and energy balance, force–deflection."""
    lines = ["## Barrier force and force–deflection", ""]
    force = check.force if check.measured is not None else None
    if force is not None:
        cfc = "unfiltered" if force.filter_class is None else f"CFC {force.filter_class:g}"
        lines += [f"Measured barrier force: {_cell(check.source or force.source or '—')} "
                  f"({_channels_text(len(force.channels))}, {cfc}); peak "
                  f"{force.peak_force / 1e3:.4g} kN at {force.time_of_peak_force * 1e3:.4g} ms.",
                  "", "| quantity | value | unit |", "|---|---:|---|",
                  f"| impulse ∫F dt over the contact, {check.span[0] * 1e3:.4g}–"
                  f"{check.span[1] * 1e3:.4g} ms | {check.impulse / 1e3:.5g} | kN·s |",
                  f"| m·ΔV of the vehicle (test mass × velocity change) | "
                  f"{check.momentum / 1e3:.5g} | kN·s |",
                  f"| impulse / m·ΔV | {check.ratio:.4f} | |",
                  f"| ∫F dx to the maximum crush (measured force against the pulse's crush) | "
                  f"{_num(check.measured.energy, 5, 1e-3)} | kJ |",
                  f"| ½ m v0² | {check.measured.kinetic_energy / 1e3:.5g} | kJ |",
                  f"| ∫F dx / ½ m v0² | {_num(check.measured.ratio, 4)} | |", "",
                  "The impulse ratio checks the force and the acceleration channels against "
                  "each other. The crush is the accelerometer's: where that point keeps its "
                  "speed while the front of the car is already stopped, its crush overstates "
                  "the centre of mass's and ∫F dx exceeds ½ m v0².", ""]
    else:
        head = (f"The barrier force could not be used ({_cell(check.reason)})"
                if check.force is not None else "No barrier force measured" +
                (f" ({_cell(check.reason)})" if check.reason else ""))
        lines += [f"{head}: the test's force–deflection curve is m·(−a) of its pulse, whose "
                  "work to the maximum crush is ½ m v0² by construction.", ""]
    lines += ["| curve | force | peak force [kN] | max crush [mm] | ∫F dx to C [kJ] | "
              "∫F dx / ½ m v0² |", "|---|---|---:|---:|---:|---:|"]
    curves = ([("test", check.measured, None)] if check.measured is not None else []) + \
        [("test", check.inertial, None)] + \
        [(name, c, why) for name, (c, why) in check.models.items()]
    for name, curve, why in curves:
        if curve is None:
            lines.append(f"| {name} | not computed: {_cell(why or '—')} |" + " — |" * 4)
            continue
        lines.append(f"| {name} | {_cell(curve.origin)} | {curve.peak_force / 1e3:.4g} | "
                     f"{curve.max_crush * 1e3:.4g} | {_num(curve.energy, 4, 1e-3)} | "
                     f"{_num(curve.ratio, 4)} |")
    return lines + [""]


def _occupants_markdown(channels):
    """The section "Occupants" (nothing when the test has no chest channels)."""
    if not channels.occupants and not channels.occupant_reason:
        return []
    lines = ["## Occupants", ""]
    if not channels.occupants:
        return lines + [f"No occupant fitted: {_cell(channels.occupant_reason)}.", ""]
    fits = [o for o in channels.occupants if o.fit is not None]
    lines += ["Each occupant's restraint (a Kelvin law with slack, per unit mass) fitted to "
              "its chest X acceleration driven by the vehicle pulse (`crashctl.fit_occupant`); "
              "model chest decelerations are filtered at the chest channel's class. The "
              "prediction drives the same restraint with the best vehicle model's response "
              "instead of the measured pulse.", "",
              "| occupant | ω [rad/s] | ζ | gap [mm] | chest RMSE [g] | R² | note |",
              "|---|---:|---:|---:|---:|---:|---|"]
    for o in channels.occupants:
        if o.fit is None:
            lines.append(f"| {_cell(o.label)} | — | — | — | — | — | not fitted: "
                         f"{_cell(o.reason)} |")
            continue
        p, se = o.fit.parameters, o.fit.standard_errors

        def pm(key, factor=1.0, digits=4):
            err = se.get(key)
            text = _num(p[key], digits, factor)
            return text if err is None or not np.isfinite(err) else \
                f"{text} ± {_num(err, 2, factor)}"

        lines.append(f"| {_cell(o.label)} | {pm('omega')} | {pm('zeta')} | {pm('gap', 1e3)} | "
                     f"{_g(o.fit.rmse)} | {o.fit.rsquare:.4f} | {o.fit.law} law, "
                     f"{o.fit.window[0] * 1e3:.4g}–{o.fit.window[1] * 1e3:.4g} ms |")
    if fits:
        best = next((o.best for o in fits if hasattr(o, "best")), None)
        lines += ["", "| occupant | measured chest peak [g] | at [ms] | model chest peak [g] | "
                      "at [ms] | engagement [ms] | ΔV relative to the vehicle at engagement "
                      f"[m/s] | predicted chest peak{f' ({best})' if best else ''} [g] | at [ms] |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for o in fits:
            (pm_, tm), (pp, tp) = o.fit.measured_peak, o.fit.model_peak
            if o.prediction is None:
                pred = f"— ({_cell(o.prediction_reason or '—')}) | —"
            else:
                pred = f"{_g(o.prediction_peak[0])} | {_num(o.prediction_peak[1], 4, 1e3)}"
            lines.append(f"| {_cell(o.label)} | {_g(pm_)} | {_num(tm, 4, 1e3)} | {_g(pp)} | "
                         f"{_num(tp, 4, 1e3)} | {_num(o.fit.response.engagement_time, 4, 1e3)} | "
                         f"{_num(o.fit.response.engagement_velocity, 4)} | {pred} |")
    return lines + [""]


def _plot_barrier(check):
    """The figure force_deflection.png."""
    from .forces import plot_force_deflection

    models = [_in_contact(c) for c, _ in check.models.values() if c is not None]
    test = check.measured if check.measured is not None else check.inertial
    fig, ax = plot_force_deflection(test, *models)
    if check.measured is not None:
        # m·(−a) beside the measured force: where they part, the accelerometer is not
        # moving with the structure that loads the barrier
        ax.plot(check.inertial.crush * 1e3, check.inertial.force / 1e3, color="0.45", lw=1.2,
                ls="--", label=check.inertial.label)
    # the test's crush sets the scale: a model that misses it badly must not squeeze the test
    reach = max(float(np.nanmax(test.crush)), float(np.nanmax(check.inertial.crush)))
    ax.set_xlim(min(0.0, float(np.nanmin(test.crush))) * 1e3 - 20, 1.25e3 * reach)
    ax.legend(loc="upper left", fontsize="x-small", ncol=2)
    ax.set_title("Force–deflection: test and fitted models")
    return fig


def _in_contact(curve):
    """A model's force–deflection curve up to the end of its contact (force back to zero)."""
    import dataclasses

    after = np.flatnonzero((curve.time > curve.time_of_max_crush) & (curve.force <= 0.0))
    if not np.isfinite(curve.time_of_max_crush) or after.size == 0:
        return curve
    stop = after[0] + 1
    return dataclasses.replace(curve, time=curve.time[:stop], crush=curve.crush[:stop],
                               force=curve.force[:stop], work=curve.work[:stop])


def _plot_occupants(occupants):
    """The figure occupants.png: one panel per occupant."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(occupants), 1, figsize=(6.4, 2.9 * len(occupants)),
                             squeeze=False, sharex=True)
    for ax, o in zip(axes[:, 0], occupants):
        fit = o.fit
        ax.plot(fit.time * 1e3, -fit.measured / G0, color="black", lw=1.6, label="measured")
        ax.plot(fit.time * 1e3, -fit.model / G0, lw=1.3, label="fitted restraint")
        if o.prediction is not None:
            ax.plot(o.prediction.time * 1e3, -o.prediction_chest / G0, lw=1.1, ls="--",
                    label=f"predicted with {o.best}")
        ax.set_title(o.label, fontsize="medium")
        ax.set_ylabel("chest deceleration [g]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("time [ms]")
    fig.tight_layout()
    return fig


def _save_figures(folder, kin, comparison, progress, channels=None):
    """Draw and save the report's figures into `folder`; returns their file names."""
    import matplotlib.pyplot as plt

    written = []

    def save(fig, name):
        try:
            fig.savefig(folder / name, dpi=120, bbox_inches="tight")
        finally:
            plt.close(fig)
        written.append(name)
        progress(f"wrote {name}")

    results = list(comparison.results)
    fig, _ = plotting.plot_kinematics(kin, *results, title="Test and fitted models")
    save(fig, "kinematics.png")
    # beside the best fit, the first registered of the linear models with equivalent forms
    # (the seed paper's subject), unless that is the best fit
    shown = [comparison.best]
    order = {name: i for i, name in enumerate(MODELS)}
    paired = [r for r in results if r is not comparison.best and _is_system(r.model)
              and equivalents(r.model)]
    if paired:
        shown.append(min(paired, key=lambda r: order.get(r.model.name, len(order))))
    fig, _ = plotting.plot_energy(kin, *shown, breakdown=True)
    save(fig, "energy.png")
    if any(_linear(r.model) is not None for r in results):
        fig, _ = plotting.plot_pole_zero(comparison)
        save(fig, "pole_zero.png")
        fig, _ = plotting.plot_bode(comparison)
        save(fig, "bode.png")
    if channels is not None:
        save(_plot_barrier(channels.barrier), BARRIER_FIGURE)
        fitted = [o for o in channels.occupants if o.fit is not None]
        if fitted:
            save(_plot_occupants(fitted), OCCUPANT_FIGURE)
    return written


# ---------------------------------------------------------------------------
# the report folder: what an earlier report wrote, what else is kept

class ReportError(CrashctlError, ValueError):
    """A folder the report may not be written to: a file, a folder that is not a
    crashctl report, a read-only folder, or files of the user's in the way."""


def _relative(name):
    """`name` as a plain relative path inside a folder (POSIX), or None."""
    if not isinstance(name, str) or not name:
        return None
    path = PurePosixPath(name)
    if path.is_absolute() or ".." in path.parts or str(path) == ".":
        return None
    return str(path)


def report_files(folder):
    """The files a crashctl report in `folder` wrote, as relative paths; None if it is none.

    A report lists its files in its ``results.json`` (key ``files``); for a
    report of an earlier crashctl, which did not, they are ``results.json``,
    ``summary.md`` and the figures it names, and for an index of several
    reports those of each test's subfolder.

    Parameters
    ----------
    folder : str or path-like

    Returns
    -------
    set of str or None
        None when `folder` holds no ``results.json`` written by crashctl.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "results.json").write_text(
    ...         '{"crashctl_version": "0.1.0", "files": ["summary.md", "results.json"]}')
    ...     sorted(report_files(tmp)), report_files(Path(tmp) / "elsewhere")
    (['results.json', 'summary.md'], None)
    """
    folder = Path(folder)
    try:
        data = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or _MARKER not in data:
        return None
    files = data.get(_FILES)
    if isinstance(files, list):
        return {name for name in map(_relative, files) if name} | {"results.json"}
    found = {"results.json", "summary.md"}
    found.update(name for name in map(_relative, data.get("figures") or ()) if name)
    for test in data.get("tests") or ():
        sub = _relative(test.get("folder")) if isinstance(test, dict) else None
        if sub and "/" not in sub:
            found.update(f"{sub}/{name}" for name in report_files(folder / sub) or ())
    return found


def _writable(path, st):
    # root may write anywhere, so a folder without a single write bit is taken as the
    # owner's wish that it stay as it is, not only one this process cannot change
    return os.access(path, os.W_OK | os.X_OK) and bool(st.st_mode & 0o222)


def _kept(target, force):
    """What replacing the folder `target` keeps: relative path → signature of each entry
    that is not a file of the report there (every entry, for a folder that is none).

    A file's signature (inode, size, modification time) tells when it is changed or
    replaced; a folder's is ``None``. Raises ReportError when `target` may not be replaced.
    """
    if not os.path.lexists(target):
        return {}
    if not target.is_dir():
        raise ReportError(f"{target}: exists and is not a folder; choose another output folder")
    manifest = report_files(target)
    if manifest is None:
        if not force and any(target.iterdir()):
            raise ReportError(
                f"{target}: exists and is not a crashctl report (no results.json written by "
                "crashctl); refusing to replace it: choose another output folder, or force the "
                "report into this one (its files are kept)")
        manifest = set()
    # the folders of the report's own files; any other folder is the user's, kept whole
    own = {str(parent) for name in manifest for parent in PurePosixPath(name).parents}
    device = os.stat(target).st_dev
    kept = {}

    def walk(path, prefix):
        st = os.stat(path)
        if not _writable(path, st):
            raise ReportError(f"{path}: the folder is read-only (no write permission); the "
                              "report does not replace it: make it writable or choose another "
                              "output folder")
        if st.st_dev != device:
            raise ReportError(f"{path}: is on another file system than {target} (a mount "
                              "point), so its files cannot be kept in a new report folder; "
                              "choose another output folder")
        with os.scandir(path) as entries:
            entries = sorted(entries, key=lambda e: e.name)
        for entry in entries:
            name = prefix + entry.name
            if entry.is_dir(follow_symlinks=False):
                if name not in own:
                    kept[name] = None
                walk(entry.path, name + "/")
            elif name not in manifest:
                info = entry.stat(follow_symlinks=False)
                kept[name] = (info.st_ino, info.st_size, info.st_mtime_ns)
            if len(kept) > _MAX_KEPT:
                raise ReportError(f"{target}: holds more than {_MAX_KEPT} files not written by "
                                  "crashctl, which a new report would have to keep; choose an "
                                  "output folder of the report's own")

    walk(target, "")
    return kept


def _link_or_copy(src, dst):
    """Put the file (or symbolic link) `src` at `dst`: a hard link, else a copy."""
    try:
        # the same file, not a copy: nothing is duplicated, and a file still being
        # written to keeps its data
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        if os.path.islink(src):
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)


def _carry_over(target, folder, kept, force):
    """Put the entries `kept` of `target` into the new report `folder`.

    A file of the user's where the new report writes one of the same name is
    replaced when `force`, else a ReportError; a file and a folder of one
    name cannot be merged either way.
    """
    def in_the_way(src, what):
        return ReportError(f"{src}: was not written by crashctl, and the new report writes {what} "
                           "in its place; it was not replaced: move it away or choose another "
                           "output folder")

    made = []
    for name in sorted(kept):          # a folder sorts before its contents
        src, dst = target / name, folder / name
        if kept[name] is None:
            if not os.path.lexists(dst):
                os.mkdir(dst)
                made.append((src, dst))
            elif dst.is_symlink() or not dst.is_dir():
                raise in_the_way(src, "a file")
            continue                   # else merged into the report's folder of that name
        try:
            # a folder of the earlier report that the new one does not write
            dst.parent.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise in_the_way(src, "a file") from None
        if os.path.lexists(dst):
            if dst.is_dir() and not dst.is_symlink():
                raise in_the_way(src, "a folder")
            if force:
                continue
            raise ReportError(f"{src}: was not written by crashctl, and the new report writes a "
                              "file of that name; it was not replaced: move it away, or force the "
                              "report to replace it")
        _link_or_copy(src, dst)
    for src, dst in reversed(made):
        shutil.copystat(src, dst)


class _Replacement:
    """What replacing a report folder keeps, checked once more at the swap."""

    def __init__(self, target, force):
        self.target, self.force = target, force
        self.carried = None
        self.changed = ()
        _kept(target, force)

    def carry_over(self, folder):
        self.carried = _kept(self.target, self.force)
        _carry_over(self.target, folder, self.carried, self.force)

    def replaceable(self, target):
        if self.carried is None:        # the check before the report is written, made already
            return True
        now = _kept(Path(target), self.force)
        self.changed = sorted(name for name in now.keys() | self.carried.keys()
                              if now.get(name, 0) != self.carried.get(name, 0))
        return not self.changed


def check_target(target, *, force=False):
    """Raise ReportError unless a report may be written to the folder `target`.

    It may be if it is absent, empty or an earlier crashctl report; a folder
    that is none of these only when `force`. Either way every file in it that
    the earlier report did not write is kept (see `replace_folder`). A file,
    a read-only folder, a folder holding a mount point or more than 10 000
    files of the user's is refused even when `force`.

    Parameters
    ----------
    target : str or path-like
    force : bool, default False
        Also write the report into a folder that is not a crashctl report.

    Raises
    ------
    ReportError
        If `target` may not become a report folder (also a ValueError).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     check_target(Path(tmp) / "new-report")
    ...     _ = (Path(tmp) / "notes.md").write_text("mine")
    ...     try:
    ...         check_target(tmp)
    ...     except ReportError as exc:
    ...         print("refused:", "is not a crashctl report" in str(exc))
    ...     check_target(tmp, force=True)
    refused: True
    """
    _kept(Path(target), force)


@contextmanager
def replace_folder(target, *, force=False):
    """Build a report folder in a temporary sibling, then put it in the place of `target`.

    `crashctl.io.atomic.replace_folder` with what a report may replace: an
    absent or empty folder, an earlier crashctl report or, when `force`, any
    folder. Only the files the earlier report wrote (its ``results.json``
    lists them) are replaced: every other entry of `target` — notes, input
    files, folders — is carried over into the new report, as a hard link
    where the file system allows (the same file, not a copy), once the block
    is done. Just before the swap `target` is checked again: if anything of
    the user's appeared or changed in it since it was carried over, nothing
    is replaced and the new report is discarded.

    Parameters
    ----------
    target : str or path-like
        The report folder; missing parent folders are created.
    force : bool, default False
        Also replace a folder that is not a crashctl report (keeping its
        files), and a file of the user's that has the name of one of the new
        report's files.

    Yields
    ------
    pathlib.Path
        A new, empty temporary folder to write the report into.

    Raises
    ------
    ReportError
        If `target` may not be replaced (see `check_target`), or changed
        while the report was written; `target` is then untouched and no
        temporary folder is left behind, as on any other error or interrupt.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     for run in ("first", "second"):
    ...         with replace_folder(Path(tmp) / "report") as folder:
    ...             _ = (folder / "results.json").write_text(
    ...                 '{"crashctl_version": "0", "files": ["results.json"]}')
    ...         _ = (Path(tmp) / "report" / "notes.md").write_text(f"after the {run} run")
    ...     print((Path(tmp) / "report" / "notes.md").read_text(),
    ...           sorted(p.name for p in Path(tmp).iterdir()))
    after the second run ['report']
    """
    target = Path(target)
    replacement = _Replacement(target, force)
    try:
        with atomic.replace_folder(target, replaceable=replacement.replaceable) as tmp:
            yield tmp
            replacement.carry_over(tmp)
    except FileExistsError as exc:
        if not replacement.changed:
            raise
        shown = ", ".join(replacement.changed[:5]) + (", ..." if len(replacement.changed) > 5 else "")
        raise ReportError(f"{target}: changed while the report was written ({shown}); it was "
                          "not replaced and the new report was discarded: run it again") from exc


# ---------------------------------------------------------------------------
# writing

def fit_models(data, *, models=DEFAULT_MODELS, window="end", objective="crush", progress=None):
    """Fit the report's models to a test (`crashctl.compare`), saying what was found.

    A model that cannot be fitted is recorded with the reason
    (``Comparison.failures``) and the others are fitted.

    Parameters
    ----------
    data : Pulse or Kinematics
    models, window, objective
        As for `write_report`.
    progress : callable, optional
        Called with a line on the test, a line on the fits and one per model
        that could not be fitted.

    Returns
    -------
    crashctl.Comparison

    Raises
    ------
    CrashDataError
        If the test never stops (its velocity does not reach zero in the record).
    FitError
        If none of the models could be fitted.
    """
    import time

    progress = progress or (lambda msg: None)
    kin, pulse = _split(data)
    m = kin.metrics
    if not np.isfinite(m.time_of_max_crush):
        raise CrashDataError(
            f"the test never stops: its velocity stays above zero over the whole record "
            f"({kin.time[0] * 1e3:.4g}–{kin.time[-1] * 1e3:.4g} ms, from {kin.v0:.4g} m/s to "
            f"{kin.velocity[-1]:.4g} m/s), so there is no crash to fit; check the impact speed, "
            "the sign of the pulse and the channel")
    progress(f"test {_test_name(kin, pulse)}: C = {m.max_crush:.3f} m at t_m = "
             f"{m.time_of_max_crush * 1e3:.1f} ms, peak {m.peak_deceleration / G0:.1f} g, "
             f"v0 = {to_kmh(kin.v0):.2f} km/h, mass {kin.mass:g} kg")
    start = time.perf_counter()
    # the pulse as it is (a report prepares nothing), so that its filter class sets the
    # independent samples each fit and the ranking count, as `compare(pulse)` does
    whole = pulse is not None and pulse.time[0] >= 0
    comparison = compare(pulse if whole else kin, models=tuple(models), window=window,
                         objective=objective, failures="record", prepare=False,
                         cfc=None if pulse is None else filter_class(pulse, prepare=False))
    if not comparison.results:
        reasons = {f.reason for f in comparison.failures}
        raise FitError("none of the models could be fitted: " + (
            reasons.pop() if len(reasons) == 1 else
            " ".join(f"{f.name}: {f.reason}" for f in comparison.failures)))
    contact = all(getattr(r, "contact_statistics", None) is not None for r in comparison.results)
    progress(f"fitted {len(comparison.results)} models in {time.perf_counter() - start:.2f} s: "
             + ", ".join(f"{r.model.name} "
                         f"{(r.contact_statistics if contact else r.statistics).rmse * 1e3:.1f} mm"
                         for r in comparison.results)
             + (" (crush RMSE, impact to separation)" if contact else " (crush RMSE)"))
    for failure in comparison.failures:
        progress(f"could not fit {failure.name}: {failure.reason}")
    return comparison


def timeseries_columns(kin, comparison):
    """The columns of ``timeseries.csv``: the test's and every model's kinematics on its time base.

    Parameters
    ----------
    kin : Kinematics
        The test (t >= 0).
    comparison : crashctl.Comparison
        The fits, ranked.

    Returns
    -------
    dict of str to ndarray
        ``"time [s]"``, then ``"test crush [m]"``, ``"test velocity [m/s]"``,
        ``"test acceleration [m/s²]"`` and the same three for each fitted
        model in rank order (``"kelvin crush [m]"``, ...), SI units. For a
        model with two masses they are those of the measured one.

    Examples
    --------
    >>> import crashctl as cc
    >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    >>> columns = timeseries_columns(test, cc.compare(test, models=("kelvin",)))
    >>> list(columns)[-3:]
    ['kelvin crush [m]', 'kelvin velocity [m/s]', 'kelvin acceleration [m/s²]']
    """
    columns = {"time [s]": kin.time}
    signals = ("crush", "velocity", "acceleration")

    def add(name, response):
        for signal in signals:
            columns[f"{name} {signal} [{column_unit(signal)}]"] = getattr(response, signal)

    add("test", kin)
    for r in comparison.results:
        response = r.response
        if response.time.shape != kin.time.shape or not np.array_equal(response.time, kin.time):
            response = r.model.crash(r.test.v0, t=kin.time)
        add(r.model.name, response)
    return columns


def timeseries_csv(kin, comparison):
    """The text of ``timeseries.csv`` (see `timeseries_columns`): a header row, then one row per sample.

    Parameters
    ----------
    kin, comparison
        As for `timeseries_columns`.

    Returns
    -------
    str
        Comma-separated, ten significant digits, ``\\n`` line ends.

    Examples
    --------
    >>> import crashctl as cc
    >>> test = cc.Kelvin(k=4e5, c=2e4, m=1500.0).crash(15.0)
    >>> text = timeseries_csv(test, cc.compare(test, models=("kelvin",)))
    >>> print(text.splitlines()[0])
    time [s],test crush [m],test velocity [m/s],test acceleration [m/s²],kelvin crush [m],kelvin velocity [m/s],kelvin acceleration [m/s²]
    >>> len(text.splitlines()) == test.time.size + 1
    True
    """
    columns = timeseries_columns(kin, comparison)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(columns)
    np.savetxt(buf, np.column_stack(list(columns.values())), fmt="%.10g", delimiter=",")
    return buf.getvalue()


def _found_channels(channels, pulse):
    """The TestChannels a report uses: found (``"auto"``), none (None) or as given."""
    if isinstance(channels, TestChannels):
        return channels
    if channels is None or pulse is None:
        return TestChannels()
    if channels != "auto":
        raise TypeError(f"channels must be 'auto', None or a TestChannels, got {channels!r}")
    return find_channels(pulse)


def _write_one(folder, data, *, models, window, objective, source, command, figures, progress,
               comparison=None, channels="auto"):
    """Write one report into `folder`; returns (kin, pulse, comparison, the files written)."""
    kin, pulse = _split(data)
    if comparison is None:
        comparison = fit_models(kin, models=models, window=window, objective=objective,
                                progress=progress)
    found = _found_channels(channels, pulse)
    computed = Channels(kin, comparison, pulse=pulse, found=found, progress=progress)
    options = {"models": ", ".join(models), "window": window, "objective": objective}
    if pulse is not None and pulse.channel.filter_class is not None:
        options = {"cfc": pulse.channel.filter_class, **options}
    names = _save_figures(folder, kin, comparison, progress, computed) if figures else []
    files = [*DATA_FILES, *names]
    (folder / "timeseries.csv").write_text(timeseries_csv(kin, comparison), encoding="utf-8")
    kwargs = dict(pulse=pulse, source=source, command=command, options=options, figures=names,
                  channels=computed)
    (folder / "summary.md").write_text(summary_markdown(kin, comparison, **kwargs), encoding="utf-8")
    (folder / "results.json").write_text(
        json.dumps(results_dict(kin, comparison, **kwargs), indent=2, allow_nan=False) + "\n",
        encoding="utf-8")
    progress("wrote " + ", ".join(DATA_FILES))
    return kin, pulse, comparison, files


def write_report(data, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                 objective="crush", source=None, command=None, figures=True, progress=None,
                 comparison=None, force=False, channels="auto"):
    """Fit every model to one test and write the report folder.

    Besides the fits it states the pulse severity metrics (OLC, ESW, v0/t_m,
    t_m) of the test and of every model, the force–deflection curves (with
    the barrier force's impulse against m·ΔV and its work against ½ m v0²
    when the barrier force was measured) and, when the test has chest
    channels, each occupant's restraint fitted to its chest
    (`crashctl.fit_occupant`).

    Parameters
    ----------
    data : Pulse or Kinematics
        The test, prepared (filtered, t = 0 at first contact) and with v0 and mass.
    out : str or path-like, default 'crashctl-report'
        The report folder. An existing crashctl report (or empty folder)
        there is replaced once the new report is complete; files in it that
        the earlier report did not write are kept (see `replace_folder`).
    models : sequence of str
        The models to fit (names as for `crashctl.fit`).
    window, objective : str or tuple
        Passed to `crashctl.compare`.
    source : str, optional
        Where the test came from, for the summary.
    command : str, optional
        The command line, for the summary.
    figures : bool, default True
        Write the PNG figures.
    progress : callable, optional
        Called with a line of text after each step.
    comparison : crashctl.Comparison, optional
        The fits (`fit_models`), if already done.
    force : bool, default False
        Also write into a folder that is not a crashctl report, keeping its files.
    channels : 'auto', None or TestChannels, default 'auto'
        The test's barrier force and chest channels: ``'auto'`` finds them
        beside an NHTSA pulse (`find_channels`), None uses none (the
        force–deflection curve is then m·(−a) alone), or as given.

    Returns
    -------
    pathlib.Path
        The report folder.

    Raises
    ------
    ReportError
        If `out` may not be replaced (`check_target`).
    CrashDataError, FitError
        If the test never stops, or no model could be fitted (`fit_models`);
        a model that cannot be fitted is a row of the report with its reason.
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out, force=force) as tmp:
        _write_one(tmp, data, models=models, window=window, objective=objective, source=source,
                   command=command, figures=figures, progress=progress, comparison=comparison,
                   channels=channels)
    return out


def speeds_dict(fit, predictions=()):
    """A fit across impact speeds (`crashctl.fitting.fit_speeds`) as a JSON-ready dict (SI units).

    Parameters
    ----------
    fit : SpeedFit
    predictions : sequence of SpeedPrediction, optional

    Returns
    -------
    dict
        Keys ``model``, ``laws``, ``criterion``, ``laws_chosen``, ``v_ref``,
        ``parameters`` (each law's ``law``, ``reference``, ``reference_se``,
        ``exponent``, ``exponent_se``, ``unit``), ``statistics``, ``tests``
        (each test's ``label``, ``v0``, ``mass``, ``parameters``,
        ``standard_errors``, ``statistics`` and ``metrics``), ``evidence``,
        ``predictions`` and ``notes``.
    """
    def law(f):
        return {"law": f.law, "reference": f.reference, "reference_se": f.reference_se,
                "exponent": f.exponent, "exponent_se": f.exponent_se, "unit": f.unit}

    def parameters(model):
        loading = getattr(model, "loading", None)
        if loading is None:
            return dict(model.parameters)
        return {**loading.parameters, "k_u": model.k_u, "x_p": model.x_p}

    return jsonable({
        "model": fit.name, "laws": dict(fit.laws), "criterion": fit.criterion,
        "laws_chosen": bool(fit.evidence), "v_ref": fit.v_ref,
        "parameters": {k: law(v) for k, v in fit.parameters.items()},
        "statistics": fit.statistics.as_dict(),
        "tests": [{"label": label, "v0": v0, "mass": mass, "parameters": dict(r.parameters),
                   "standard_errors": dict(r.standard_errors),
                   "statistics": r.statistics.as_dict(),
                   "metrics": {"test": {k: r.metrics[k]["test"] for k in COMPARED},
                               "model": {k: r.metrics[k]["model"] for k in COMPARED},
                               "error_percent": {k: r.metrics[k]["error_percent"]
                                                 for k in COMPARED}}}
                  for label, v0, mass, r in zip(fit.labels, fit.speeds, fit.masses, fit.tests)],
        "evidence": [dict(row) for row in fit.evidence],
        "predictions": [{"v0": p.v0, "v0_kmh": to_kmh(p.v0), "mass": p.mass,
                         "model": {"model": p.model.name, "parameters": parameters(p.model)},
                         "extrapolated": p.extrapolated, "level": p.level,
                         "metrics": dict(p.metrics), "standard_errors": dict(p.standard_errors),
                         "intervals": {k: list(v) for k, v in p.intervals.items()}}
                        for p in predictions],
        "notes": list(fit.notes)})


def _speed_model(comparisons):
    """The model ranked best over several tests: the least sum of ranks among those fitted to all."""
    ranks = {}
    for comparison in comparisons:
        for rank, r in enumerate(comparison.results, 1):
            ranks.setdefault(r.model.name, []).append(rank)
    common = {name: sum(r) for name, r in ranks.items() if len(r) == len(comparisons)}
    return min(common, key=lambda name: (common[name], name)) if common else None


def across_speeds(kins, comparisons, labels, *, model=None, laws="auto", progress=None):
    """The fit across impact speeds of a report on several tests of one vehicle.

    Tests are taken as one vehicle at several speeds when there are two or
    more, their masses lie within `crashctl.fitting.speeds.MASS_TOLERANCE`
    of each other and no two share a speed (within 1 %).

    Parameters
    ----------
    kins : sequence of Kinematics
        The tests (t >= 0).
    comparisons : sequence of Comparison
        Their fits (for the default model).
    labels : sequence of str
    model : str, optional
        The model to fit across speeds; default the one ranked best over
        the tests (the least sum of ranks among the models fitted to all).
    laws : optional
        As for `crashctl.fitting.fit_speeds` (default ``"auto"``).
    progress : callable, optional

    Returns
    -------
    fit : SpeedFit or None
        None when the tests are not one vehicle at several speeds, or the fit failed.
    reason : str or None
        Why there is no fit (None when there is one).
    """
    from .fitting.speeds import MASS_TOLERANCE, fit_speeds

    progress = progress or (lambda msg: None)
    if len(kins) < 2:
        return None, "a single test"
    masses = np.array([k.mass for k in kins], float)
    spread = (masses.max() - masses.min()) / masses.mean()
    if spread > MASS_TOLERANCE:
        return None, (f"the tests' masses differ by {100 * spread:.1f} %, more than the "
                      f"{100 * MASS_TOLERANCE:g} % of one vehicle")
    speeds = np.sort([k.v0 for k in kins])
    if np.any(np.diff(speeds) / speeds[:-1] < 0.01):
        return None, "two tests are at the same impact speed"
    model = model or _speed_model(comparisons)
    if model is None:
        return None, "no model was fitted to every test"
    try:
        fit = fit_speeds(model, list(kins), laws, labels=list(labels), prepare=False)
    except CrashctlError as exc:
        progress(f"could not fit {model} across speeds: {exc}")
        return None, f"{model} could not be fitted across speeds: {exc}"
    progress(f"fitted {model} across {len(kins)} speeds: {_law_summary(fit)}")
    return fit, None


def _law_summary(fit):
    varying = [f"{k} {law}" for k, law in fit.laws.items() if law != "constant"]
    return ", ".join(varying) if varying else "all constant"


def _speeds_markdown(fit, reason, figure):
    """The index's section on the tests across impact speeds."""
    lines = ["## Across impact speeds", ""]
    if fit is None:
        return lines + [f"No model across impact speeds: {reason}.", ""]
    lo, hi = fit.speed_range
    how = (f"chosen per parameter by {fit.criterion.upper()}" if fit.evidence else "given")
    lines += [f"One {fit.name} model fitted jointly to the {len(fit.speeds)} tests "
              f"({to_kmh(lo):.4g}–{to_kmh(hi):.4g} km/h), each parameter following a law of the "
              f"impact speed ({how}; reference speed v_ref = {to_kmh(fit.v_ref):.4g} km/h): "
              f"{_law_summary(fit)}. Crush RMSE {fit.statistics.rmse * 1e3:.3g} mm over all "
              "tests.", "",
              "| parameter | law | p_ref | standard error | exponent | standard error | unit |",
              "|---|---|---:|---:|---:|---:|---|"]
    for name, law in fit.parameters.items():
        lines.append(f"| {name} | {law.law} | {_num(law.reference, 6)} | "
                     f"{_num(law.reference_se, 3)} | "
                     f"{'—' if law.exponent is None else _num(law.exponent, 4)} | "
                     f"{'—' if law.exponent_se is None else _num(law.exponent_se, 3)} | "
                     f"{law.unit} |")
    lines += ["", "| test | v0 [km/h] | mass [kg] | crush RMSE [mm] | " + _METRIC_HEAD,
              "|---|---:|---:|---:|" + _METRIC_RULE]
    for label, v0, mass, r in zip(fit.labels, fit.speeds, fit.masses, fit.tests):
        errs = " | ".join(_percent(r.metrics[k]["error_percent"]) for k in COMPARED)
        lines.append(f"| {_cell(label)} | {to_kmh(v0):.4g} | {mass:.6g} | "
                     f"{r.statistics.rmse * 1e3:.2f} | {errs} |")
    lines += ["", "Errors are the speed model's at each test's speed − test, relative to the test.",
              ""]
    if fit.evidence:
        lines += [f"Evidence ({fit.criterion.upper()}, the five best sets of laws"
                  + (" of each stage" if any("stage" in r for r in fit.evidence) else "") + "):",
                  "", "| stage | laws | unknowns | Δ | weight |", "|---|---|---:|---:|---:|"]
        stages = dict.fromkeys(r.get("stage", "—") for r in fit.evidence)
        for stage in stages:
            for row in [r for r in fit.evidence if r.get("stage", "—") == stage][:5]:
                lines.append(f"| {stage} | {row['laws']} | {row['k']} | {_num(row['delta'], 4)} | "
                             f"{row['weight']:.3f} |")
        lines.append("")
    for note in fit.notes:
        lines += [f"Note: {note}", ""]
    if figure:
        caption = ("Maximum crush, its time, peak deceleration, restitution, rebound velocity and "
                   "dissipated energy against impact speed: the tests (points), the speed model "
                   "(line) and its 95 % prediction band (the laws' uncertainty only)")
        lines += [f"![{caption}]({figure})", "", f"*{caption}.*", ""]
    return lines


def write_reports(tests, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                  objective="crush", command=None, figures=True, progress=None, force=False,
                  speed_model=None, speed_laws="auto", channels="auto"):
    """One report per test in subfolders of `out`, with an index (``summary.md``, ``results.json``).

    Parameters
    ----------
    tests : sequence of (data, source) or (data, source, comparison)
        Each test (Pulse or Kinematics), where it came from and, optionally,
        its fits (`fit_models`).
    out, models, window, objective, command, figures, progress, force
        As for `write_report`.
    speed_model : str, optional
        When the tests are one vehicle at several speeds (`across_speeds`),
        the model fitted across them; default the one ranked best over them.
        The index then has a section "Across impact speeds" and the figure
        ``speeds.png``, and its results.json the key ``across_speeds``.
    speed_laws : optional
        Its laws (`crashctl.fitting.fit_speeds`; default ``"auto"``).
    channels : 'auto', None or sequence of TestChannels, default 'auto'
        Each test's barrier force and chest channels, as for `write_report`
        (a sequence: one per test, in their order).

    Returns
    -------
    pathlib.Path
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out, force=force) as tmp:
        index, used, files = [], set(), ["summary.md", "results.json"]
        kins, comparisons = [], []
        tests = list(tests)
        if channels is None or isinstance(channels, str):
            channels = [channels] * len(tests)
        channels = list(channels)
        if len(channels) != len(tests):
            raise ValueError(f"channels: {len(channels)} given for {len(tests)} tests")
        for (data, source, *done), found in zip(tests, channels):
            kin, pulse = _split(data)
            name = base = _test_name(kin, pulse)
            i = 2
            while name in used:
                name, i = f"{base}-{i}", i + 1
            used.add(name)
            folder = tmp / name
            folder.mkdir()
            progress(f"report {name} ({source})")
            _, _, comparison, written = _write_one(
                folder, data, models=models, window=window, objective=objective, source=source,
                command=command, figures=figures, progress=progress,
                comparison=done[0] if done else None, channels=found)
            files += [f"{name}/{f}" for f in written]
            kins.append(kin)
            comparisons.append(comparison)
            best = comparison.best
            index.append({"name": name, "folder": name, "source": source,
                          "ranking": [r.model.name for r in comparison.results],
                          "failures": [f.as_dict() for f in comparison.failures],
                          "best": best.model.name, "best_rmse": best.statistics.rmse,
                          "max_crush": kin.max_crush, "time_of_max_crush": kin.time_of_max_crush})
        lines = ["# Crash-model reports", ""]
        if command:
            lines += [f"Produced by `{command}` (crashctl {__version__}).", ""]
        failed = any(row["failures"] for row in index)
        lines += ["| test | source | C [m] | t_m [ms] | best model | crush RMSE [mm] |"
                  + (" not fitted |" if failed else ""),
                  "|---|---|---:|---:|---|---:|" + ("---|" if failed else "")]
        for row in index:
            lines.append(f"| [{row['name']}]({row['folder']}/summary.md) | {row['source']} | "
                         f"{_num(row['max_crush'])} | {_num(row['time_of_max_crush'], 4, 1e3)} | "
                         f"{row['best']} | {row['best_rmse'] * 1e3:.2f} |"
                         + (f" {', '.join(f['model'] for f in row['failures']) or '—'} |"
                            if failed else ""))
        lines += ["", "Each test's folder holds its own summary.md, results.json, timeseries.csv "
                      "and figures.", ""]
        fit, reason = across_speeds(kins, comparisons, [row["name"] for row in index],
                                    model=speed_model, laws=speed_laws, progress=progress)
        figure = None
        if fit is not None and figures:
            import matplotlib.pyplot as plt

            fig, _ = plotting.plot_speeds(fit)
            try:
                fig.savefig(tmp / "speeds.png", dpi=120, bbox_inches="tight")
            finally:
                plt.close(fig)
            figure = "speeds.png"
            files.append(figure)
            progress("wrote speeds.png")
        if fit is not None or reason not in ("a single test",):
            lines += _speeds_markdown(fit, reason, figure)
        (tmp / "summary.md").write_text("\n".join(lines), encoding="utf-8")
        (tmp / "results.json").write_text(json.dumps(jsonable(
            {_MARKER: __version__, "command": command, "tests": index,
             "across_speeds": None if fit is None else speeds_dict(fit),
             "across_speeds_reason": reason, _FILES: files}), indent=2,
            allow_nan=False) + "\n", encoding="utf-8")
    return out


# ---------------------------------------------------------------------------
# car-to-car tests: two measured vehicles, no barrier

#: the files a car-to-car report writes besides its figure
CAR_TO_CAR_FILES = ("summary.md", "results.json", "timeseries.csv")
CAR_TO_CAR_FIGURE = "car_to_car.png"
# momentum balances worse than this point at a wrong mass, speed, sign or channel
_MOMENTUM_TOLERANCE = 0.10


def _hermite_at(time, y, dy, when):
    """y at time `when` on the cubic Hermite interpolant with slope dy (NaN outside the record)."""
    if not np.isfinite(when) or when < time[0] or when > time[-1]:
        return np.nan
    i = min(int(np.searchsorted(time, when, side="right")) - 1, time.size - 2)
    return float(hermite_interpolate(time[i], time[i + 1], y[i], y[i + 1], dy[i], dy[i + 1],
                                     when))


class CarToCarVehicle:
    """One vehicle of a measured head-on collision.

    Attributes
    ----------
    label, source : str
        Its name in the report, and where its pulse came from.
    pulse : Pulse
        Its prepared pulse (t >= 0), on the collision's time base.
    speed : float
        Its speed toward the partner at impact [m/s], >= 0.
    mass : float
        Its test mass [kg].
    time, acceleration, velocity, displacement : ndarray
        In its own SAE J211 X axis (forward, toward the partner): the
        velocity starts at `speed`, the displacement is its travel over the
        ground toward the partner (not a crush: a moving partner gives way).
    delta_v : float
        Its velocity change from impact to the end of contact [m/s].
    velocity_after : float
        Its velocity toward the partner at the end of contact [m/s]
        (negative: pushed back).
    peak_deceleration, time_of_peak_deceleration : float
        Its largest deceleration up to the end of contact [m/s²], and when [s].
    """

    def __init__(self, label, source, pulse, time, acceleration, speed, mass, t_sep, stop):
        self.label, self.source, self.pulse = label, source, pulse
        self.speed, self.mass = float(speed), float(mass)
        self.time, self.acceleration = time, acceleration
        self.velocity = speed + cumulative_trapezoid(acceleration, time, initial=0.0)
        self.displacement = cumulative_trapezoid(self.velocity, time, initial=0.0)
        self.velocity_after = _hermite_at(time, self.velocity, acceleration, t_sep)
        self.delta_v = self.speed - self.velocity_after
        self.peak_deceleration, self.time_of_peak_deceleration = _peak(time[:stop],
                                                                       acceleration[:stop])

    def as_dict(self):
        """Its numbers as a JSON-ready dict (SI units)."""
        info = self.pulse.channel
        return jsonable({"label": self.label, "source": self.source, "speed": self.speed,
                         "speed_kmh": to_kmh(self.speed), "mass": self.mass,
                         "channel": {"code": info.code, "name": info.name, "unit": info.unit,
                                     "test": info.test, "filter_class": info.filter_class,
                                     "sample_interval": info.sample_interval},
                         "history": list(info.history), "delta_v": self.delta_v,
                         "velocity_after": self.velocity_after,
                         "peak_deceleration": self.peak_deceleration,
                         "time_of_peak_deceleration": self.time_of_peak_deceleration})


class CarToCar:
    """A measured head-on collision of two vehicles: each vehicle's pulse and their relative motion.

    A barrier test's metrics do not apply to a vehicle that meets another
    one: it never stops, and its "crush" would be its travel over the
    ground. What does apply is the relative motion. Each pulse is
    integrated from its own vehicle's impact speed, in its own forward axis
    (so the two move in opposite directions on the ground), and the
    relative motion is their sum: the relative (closing) velocity
    v_rel = v_a + v_b and the mutual crush x_a + x_b, the difference of the
    two vehicles' displacements on the ground. Its metrics are those of a
    crash of the reduced mass μ = m_a m_b / (m_a + m_b) at the closing speed
    (`relative`, a `crashctl.Kinematics`): the maximum mutual crush at the
    time of common velocity (v_rel = 0), the end of contact (the relative
    deceleration ends), the restitution e = |relative separation velocity| /
    relative approach velocity, the crush energy ΔE = ½ μ v_rel² and its
    dissipated part ΔE′ = (1 − e²) ΔE, the seed paper's (13)–(16) for two
    vehicles.

    Parameters
    ----------
    a, b : Pulse
        Each vehicle's prepared pulse (filtered, t = 0 at first contact, the
        acceleration negative while it is slowed: SAE J211 X forward). `b`
        is resampled onto `a`'s time base where the two differ.
    v_a, v_b : float, optional
        Their speeds toward each other at impact [m/s], >= 0 (0: at rest),
        not both zero; default each pulse's ``v0``.
    mass_a, mass_b : float, optional
        Their test masses [kg]; default each pulse's ``mass``.
    labels : (str, str), optional
        Their names in the report.
    sources : (str, str), optional
        Where each pulse came from.

    Attributes
    ----------
    a, b : CarToCarVehicle
    time : ndarray
    relative : Kinematics
        Mutual crush, closing velocity and relative acceleration, with
        ``v0`` the closing speed and ``mass`` the reduced mass.
    metrics : CrashMetrics
        ``relative.metrics``.
    time_of_common_velocity, separation_time, restitution, max_mutual_crush,
    closing_speed, reduced_mass, energy_absorbed, energy_dissipated : float
    common_velocity : float
        Both vehicles' velocity at the time of common velocity, in a's
        direction of travel [m/s] (measured on a).
    momentum_balance : float
        m_a ΔV_a / (m_b ΔV_b): 1 when the record conserves momentum; far
        from 1, a mass, a speed, a sign or a channel is wrong.
    kinetic_energy_lost : float
        Both vehicles' kinetic energy at impact less that at the end of
        contact [J], from their own velocities: the measured counterpart of
        ΔE′ (equal to it when momentum is conserved).

    Raises
    ------
    CrashDataError
        If a speed is negative or unknown, both are zero, a mass is
        unknown, the two records do not overlap from t = 0, or the vehicles
        never reach a common velocity in the record.

    Examples
    --------
    Two Kelvin cars measured as a collision predicts them:

    >>> import numpy as np
    >>> import crashctl as cc
    >>> t = np.arange(3000) * 1e-4
    >>> r = cc.collide(cc.Kelvin(k=8e5, c=2e4, m=1500.0), cc.Kelvin(k=1.2e6, c=3e4, m=2000.0),
    ...                cc.kmh(50), cc.kmh(30), t=t)
    >>> test = CarToCar(cc.Pulse(t, r.a.acceleration, v0=cc.kmh(50), mass=1500.0),
    ...                 cc.Pulse(t, r.b.acceleration, v0=cc.kmh(30), mass=2000.0))
    >>> round(test.time_of_common_velocity * 1e3, 2), round(r.time_of_common_velocity * 1e3, 2)
    (56.2, 56.2)
    >>> round(test.restitution, 3), round(r.restitution, 3)
    (0.455, 0.455)
    """

    def __init__(self, a, b, *, v_a=None, v_b=None, mass_a=None, mass_b=None,
                 labels=("vehicle 1", "vehicle 2"), sources=(None, None)):
        speeds, masses = [], []
        for pulse, v0, mass, label in ((a, v_a, mass_a, labels[0]), (b, v_b, mass_b, labels[1])):
            v0 = pulse.v0 if v0 is None else v0
            mass = pulse.mass if mass is None else mass
            if v0 is None or not np.isfinite(v0) or v0 < 0:
                raise CrashDataError(f"{label}: {'no' if v0 is None else f'a speed of {v0!r} m/s as'}"
                                     " impact speed; a car-to-car test needs each vehicle's speed "
                                     "toward the other, >= 0 (0: at rest)")
            if mass is None or not np.isfinite(mass) or mass <= 0:
                raise CrashDataError(f"{label}: {'no' if mass is None else f'a mass of {mass!r} kg as'}"
                                     " test mass; a car-to-car test needs both vehicles' masses [kg]")
            speeds.append(float(v0))
            masses.append(float(mass))
        if not sum(speeds) > 0:
            raise CrashDataError("both vehicles are at rest (impact speeds 0): there is no "
                                 "collision; give the moving vehicle's speed")
        time, acc_a = self._from_zero(a, labels[0])
        tb, acc_b = self._from_zero(b, labels[1])
        if tb.size != time.size or not np.allclose(tb, time, rtol=0, atol=1e-6 * (time[1] - time[0])):
            stop = min(time[-1], tb[-1])
            if stop <= time[0] or tb[0] > time[1]:
                raise CrashDataError(f"the two records do not overlap from first contact "
                                     f"({labels[0]}: {time[0]:g}–{time[-1]:g} s, {labels[1]}: "
                                     f"{tb[0]:g}–{tb[-1]:g} s)")
            keep = time <= stop
            time, acc_a = time[keep], acc_a[keep]
            # a's time base is kept; b's pulse, filtered already, is resampled linearly onto it
            acc_b = np.interp(time, tb, acc_b)
        self.time = time
        self.reduced_mass = masses[0] * masses[1] / (masses[0] + masses[1])
        closing = speeds[0] + speeds[1]
        va = speeds[0] + cumulative_trapezoid(acc_a, time, initial=0.0)
        vb = speeds[1] + cumulative_trapezoid(acc_b, time, initial=0.0)
        self.relative = Kinematics(
            time, cumulative_trapezoid(va + vb, time, initial=0.0), va + vb, acc_a + acc_b,
            v0=closing, mass=self.reduced_mass, title="Relative motion of the two vehicles",
            sysname="relative")
        m = self.relative.metrics
        if not np.isfinite(m.time_of_max_crush):
            raise CrashDataError(
                f"the vehicles never reach a common velocity: their closing velocity stays "
                f"above zero over the whole record (from {closing:.4g} m/s to "
                f"{self.relative.velocity[-1]:.4g} m/s at {time[-1] * 1e3:.4g} ms); check both "
                "impact speeds, masses, the signs of the pulses and the channels")
        t_sep = m.separation_time
        stop = time.size
        if np.isfinite(t_sep):
            stop = min(int(np.searchsorted(time, t_sep)) + 2, time.size)
        self.a = CarToCarVehicle(labels[0], sources[0], a, time, acc_a, speeds[0], masses[0],
                                 t_sep, stop)
        self.b = CarToCarVehicle(labels[1], sources[1], b, time, acc_b, speeds[1], masses[1],
                                 t_sep, stop)

    @staticmethod
    def _from_zero(pulse, label):
        tol = 1e-6 * float(np.median(np.diff(pulse.time)))
        keep = pulse.time >= -tol
        if keep.sum() < 3:
            raise CrashDataError(f"{label}: fewer than 3 samples at t >= 0 (t = 0 must be first "
                                 "contact)", pulse.source)
        return pulse.time[keep], pulse.acceleration[keep]

    @property
    def metrics(self):
        return self.relative.metrics

    @property
    def time_of_common_velocity(self):
        """Time of common velocity [s]: the closing velocity's zero, the maximum mutual crush's."""
        return self.metrics.time_of_max_crush

    @property
    def max_mutual_crush(self):
        """Maximum mutual crush [m], at the time of common velocity."""
        return self.metrics.max_crush

    @property
    def separation_time(self):
        """End of contact [s]: the relative deceleration ends."""
        return self.metrics.separation_time

    @property
    def separation_velocity(self):
        """Relative velocity at the end of contact [m/s] (negative: they part)."""
        return self.metrics.rebound_velocity

    @property
    def restitution(self):
        """e = |relative separation velocity| / relative approach velocity."""
        return self.metrics.restitution

    @property
    def closing_speed(self):
        """Relative approach velocity v_a + v_b at impact [m/s]."""
        return self.relative.v0

    @property
    def energy_absorbed(self):
        """Crush energy ΔE = ½ μ v_rel² [J]."""
        return self.metrics.energy_absorbed

    @property
    def energy_dissipated(self):
        """Its dissipated part ΔE′ = (1 − e²) ΔE [J]."""
        return self.metrics.energy_dissipated

    @property
    def common_velocity(self):
        return _hermite_at(self.time, self.a.velocity, self.a.acceleration,
                           self.time_of_common_velocity)

    @property
    def momentum_balance(self):
        return (self.a.mass * self.a.delta_v) / (self.b.mass * self.b.delta_v)

    @property
    def kinetic_energy_lost(self):
        return sum(0.5 * v.mass * (v.speed ** 2 - v.velocity_after ** 2) for v in (self.a, self.b))

    def collision_dict(self):
        """The relative motion's numbers as a JSON-ready dict (SI units)."""
        m = self.metrics
        return jsonable({
            "closing_speed": self.closing_speed, "closing_speed_kmh": to_kmh(self.closing_speed),
            "reduced_mass": self.reduced_mass,
            "time_of_common_velocity": self.time_of_common_velocity,
            "common_velocity": self.common_velocity,
            "max_mutual_crush": self.max_mutual_crush, "separation_time": self.separation_time,
            "separation_velocity": self.separation_velocity, "restitution": self.restitution,
            "relative_delta_v": m.delta_v,
            "peak_relative_deceleration": m.peak_deceleration,
            "energy_absorbed": self.energy_absorbed, "energy_dissipated": self.energy_dissipated,
            "kinetic_energy_lost": self.kinetic_energy_lost,
            "momentum_balance": self.momentum_balance})


def car_to_car_columns(test):
    """The columns of a car-to-car report's ``timeseries.csv`` (SI units).

    Parameters
    ----------
    test : CarToCar

    Returns
    -------
    dict of str to ndarray
        ``"time [s]"``; for each vehicle (``a``, ``b``) its acceleration,
        velocity and displacement in its own forward axis; the closing
        velocity and the mutual crush.
    """
    columns = {"time [s]": test.time}
    for side, v in (("a", test.a), ("b", test.b)):
        columns[f"{side} acceleration [m/s²]"] = v.acceleration
        columns[f"{side} velocity [m/s]"] = v.velocity
        columns[f"{side} displacement [m]"] = v.displacement
    columns["closing velocity [m/s]"] = test.relative.velocity
    columns["mutual crush [m]"] = test.relative.crush
    return columns


def _car_to_car_name(test):
    info = test.a.pulse.channel
    stem = info.test or (Path(test.a.pulse.source).stem if test.a.pulse.source else "car-to-car")
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", f"{stem}").strip("._") or "car-to-car"


def car_to_car_dict(test, *, command=None, options=None, figures=(), files=None):
    """Everything a car-to-car report states, as a JSON-ready dict (SI units).

    Parameters
    ----------
    test : CarToCar
    command : str, optional
    options : dict, optional
        The processing options used.
    figures : sequence of str
    files : sequence of str, optional
        Every file the report writes; default `CAR_TO_CAR_FILES` and `figures`.

    Returns
    -------
    dict
        Keys ``crashctl_version``, ``command``, ``kind`` (``"car-to-car"``),
        ``test`` (``name``), ``options``, ``vehicles`` (``a`` and ``b``: each
        one's label, source, speed, mass, channel, history, ``delta_v``,
        ``velocity_after``, ``peak_deceleration``, ``time_of_peak_deceleration``),
        ``collision`` (`CarToCar.collision_dict`), ``models`` (empty: none is
        fitted), ``notes``, ``figures`` and ``files``.
    """
    return jsonable({_MARKER: __version__, "command": command, "kind": "car-to-car",
                     "test": {"name": _car_to_car_name(test)}, "options": dict(options or {}),
                     "vehicles": {"a": test.a.as_dict(), "b": test.b.as_dict()},
                     "collision": test.collision_dict(), "models": {},
                     "notes": _car_to_car_notes(test), "figures": list(figures),
                     _FILES: list(files) if files is not None else [*CAR_TO_CAR_FILES, *figures]})


def _car_to_car_notes(test):
    notes = ["no model is fitted to a car-to-car test: the models are fitted to barrier tests "
             "and collided with crashctl collide"]
    balance = test.momentum_balance
    if np.isfinite(balance) and abs(balance - 1) > _MOMENTUM_TOLERANCE:
        notes.append(f"momentum is not conserved in the record: m_a ΔV_a / (m_b ΔV_b) = "
                     f"{balance:.3g}; check the masses, speeds, signs and channels")
    if not np.isfinite(test.separation_time):
        notes.append("the contact does not end in the record: no separation velocity, "
                     "restitution or ΔV")
    return notes


def car_to_car_markdown(test, *, command=None, options=None, figures=(), files=None):
    """The ``summary.md`` text of a car-to-car report.

    Parameters
    ----------
    test, command, options, figures, files
        As for `car_to_car_dict`.

    Returns
    -------
    str
    """
    name = _car_to_car_name(test)
    lines = [f"# Car-to-car crash report: {name}", ""]
    if command:
        lines += [f"Produced by `{command}` (crashctl {__version__}).", ""]
    lines += ["A head-on collision of two vehicles, each measured. Each pulse is integrated from "
              "its own vehicle's impact speed in its own forward axis (the two travel in "
              "opposite directions); the relative motion is their sum: closing velocity "
              "v_a + v_b, mutual crush x_a + x_b (the difference of the two vehicles' "
              "displacements on the ground). A vehicle that meets another never stops and its "
              "travel is not a crush, so the barrier metrics (maximum crush, rebound of one "
              "vehicle) are not reported.", ""]
    if options:
        lines += ["Processing: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float) else
                                              f"{k} = {v}" for k, v in options.items()) + ".", ""]
    lines += ["## Vehicles", "",
              "| | vehicle | source | channel | mass [kg] | impact speed [km/h] | ΔV [km/h] | "
              "velocity after [km/h] | peak decel. [g] | t_peak [ms] |",
              "|---|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for side, v in (("a", test.a), ("b", test.b)):
        lines.append(f"| {side} | {_cell(v.label)} | {_cell(str(v.source or '—'))} | "
                     f"{_cell(v.pulse.channel.label)} | {v.mass:.6g} | {to_kmh(v.speed):.4g} | "
                     f"{_num(v.delta_v, 4, 3.6)} | {_num(v.velocity_after, 4, 3.6)} | "
                     f"{_num(v.peak_deceleration, 4, 1 / G0)} | "
                     f"{_num(v.time_of_peak_deceleration, 4, 1e3)} |")
    lines += ["", "Velocities are toward the partner; ΔV is the change from impact to the end of "
                  "contact; the peak deceleration is the largest up to the end of contact.", ""]
    for side, v in (("a", test.a), ("b", test.b)):
        lines += [f"Processing of {side}: {'; '.join(v.pulse.channel.history) or '—'}.", ""]
    c = test.collision_dict()
    rows = [("closing speed v_rel", _num(c["closing_speed"], 4, 3.6), "km/h"),
            ("reduced mass μ = m_a m_b / (m_a + m_b)", _num(c["reduced_mass"], 6), "kg"),
            ("time of common velocity", _num(c["time_of_common_velocity"], 4, 1e3), "ms"),
            ("common velocity (in a's direction)", _num(c["common_velocity"], 4, 3.6), "km/h"),
            ("maximum mutual crush", _num(c["max_mutual_crush"], 4), "m"),
            ("end of contact", _num(c["separation_time"], 4, 1e3), "ms"),
            ("relative separation velocity", _num(c["separation_velocity"], 4, 3.6), "km/h"),
            ("restitution e = separation / approach velocity", _num(c["restitution"], 4), ""),
            ("crush energy ΔE = ½ μ v_rel²", _num(c["energy_absorbed"], 4, 1e-3), "kJ"),
            ("dissipated ΔE′ = (1 − e²) ΔE", _num(c["energy_dissipated"], 4, 1e-3), "kJ"),
            ("kinetic energy lost (both velocities at the end of contact)",
             _num(c["kinetic_energy_lost"], 4, 1e-3), "kJ"),
            ("momentum balance m_a ΔV_a / (m_b ΔV_b)", _num(c["momentum_balance"], 4), "")]
    lines += ["## Relative motion", "", "| quantity | value | unit |", "|---|---:|---|"]
    lines += [f"| {k} | {v} | {u} |" for k, v, u in rows] + [""]
    for note in _car_to_car_notes(test):
        lines += [f"Note: {note}.", ""]
    if figures:
        lines += ["## Figures", ""]
        caption = ("Both vehicles' velocities (in a's direction: they meet at the time of common "
                   "velocity) and accelerations, the measured mutual crush, and each vehicle's "
                   "mass × deceleration against the mutual crush")
        for f in figures:
            lines += [f"![{caption}]({f})", "", f"*{caption}.*", ""]
    contents = {"summary.md": "this summary",
                "results.json": "the same numbers, machine-readable (SI units), and the list of "
                                "the files the report wrote",
                "timeseries.csv": "time [s]; each vehicle's acceleration [m/s²], velocity [m/s] "
                                  "and displacement [m] in its own forward axis; the closing "
                                  "velocity [m/s] and the mutual crush [m]",
                CAR_TO_CAR_FIGURE: "figure: velocities, accelerations, mutual crush"}
    lines += ["## Files", "", "| file | contents |", "|---|---|"]
    lines += [f"| [{f}]({f}) | {contents.get(f, '')} |"
              for f in (files if files is not None else [*CAR_TO_CAR_FILES, *figures])]
    lines += ["", "Replacing this report replaces only these files; anything else in the folder "
                  "is kept.", ""]
    return "\n".join(lines).rstrip() + "\n"


def _plot_car_to_car(test):
    """The car-to-car report's figure: velocities, accelerations, mutual crush, force–crush."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11.0, 7.2), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.25, 1.0))
    left = [fig.add_subplot(grid[0, 0])]
    left += [fig.add_subplot(grid[i, 0], sharex=left[0]) for i in (1, 2)]
    loop = fig.add_subplot(grid[:, 1])
    t = test.time * 1e3
    # the force–crush loop over the contact only: after it the mutual crush is a gap opening
    contact = (test.time <= test.separation_time if np.isfinite(test.separation_time)
               else np.ones(test.time.size, bool))
    colors = ("tab:blue", "tab:red")
    # b's velocity turned into a's direction: the two curves meet at the common velocity
    for v, sign, color in ((test.a, 1.0, colors[0]), (test.b, -1.0, colors[1])):
        label = f"{v.label}: {v.mass:.0f} kg, {to_kmh(v.speed):.4g} km/h"
        left[0].plot(t, sign * v.velocity * 3.6, color=color, lw=1.6, label=label)
        left[1].plot(t, v.acceleration / G0, color=color, lw=1.6, label=v.label)
        if np.isfinite(v.peak_deceleration):
            left[1].plot(v.time_of_peak_deceleration * 1e3, -v.peak_deceleration / G0, "o",
                         color=color, ms=4)
        loop.plot(test.relative.crush[contact], -v.mass * v.acceleration[contact] / 1e3,
                  color=color, lw=1.4,
                  label=f"{v.label}: −m a")
    left[2].plot(t, test.relative.crush, color="black", lw=1.6, label="mutual crush")
    t_c, t_sep = test.time_of_common_velocity, test.separation_time
    left[2].plot(t_c * 1e3, test.max_mutual_crush, "o", color="black", ms=4)
    for ax in left:
        ax.axhline(0.0, color="0.8", lw=0.6, zorder=0)
        ax.grid(True, alpha=0.3)
        ax.axvline(t_c * 1e3, color="0.45", ls="--", lw=0.9)
        if np.isfinite(t_sep):
            ax.axvline(t_sep * 1e3, color="0.45", ls=":", lw=0.9)
    left[0].set_ylabel("velocity in a's direction [km/h]")
    left[1].set_ylabel("acceleration [g]")
    left[2].set_ylabel("mutual crush [m]")
    left[2].set_xlabel("time [ms]  (dashed: common velocity, dotted: end of contact)")
    left[0].legend(fontsize="small", loc="best")
    loop.axvline(test.max_mutual_crush, color="0.45", ls="--", lw=0.9)
    loop.set_xlabel("mutual crush [m]")
    loop.set_ylabel("mass × deceleration [kN]")
    loop.grid(True, alpha=0.3)
    loop.legend(fontsize="small", loc="best")
    fig.suptitle(f"Car-to-car test {_car_to_car_name(test)}: closing speed "
                 f"{to_kmh(test.closing_speed):.4g} km/h, e = {test.restitution:.3g}")
    return fig, np.array([*left, loop], dtype=object)


def write_car_to_car_report(test, out="crashctl-report", *, command=None, options=None,
                            figures=True, progress=None, force=False):
    """Write the report folder of a measured car-to-car test.

    The folder holds ``summary.md``, ``results.json``, ``timeseries.csv``
    and the figure ``car_to_car.png``; it replaces an earlier report as
    `write_report` does (`replace_folder`). No model is fitted.

    Parameters
    ----------
    test : CarToCar
    out : str or path-like, default 'crashctl-report'
    command : str, optional
        The command line, for the summary.
    options : dict, optional
        The processing options, for the summary.
    figures : bool, default True
    progress : callable, optional
    force : bool, default False
        As for `write_report`.

    Returns
    -------
    pathlib.Path
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out, force=force) as tmp:
        names = []
        if figures:
            import matplotlib.pyplot as plt

            fig, _ = _plot_car_to_car(test)
            try:
                fig.savefig(tmp / CAR_TO_CAR_FIGURE, dpi=120, bbox_inches="tight")
            finally:
                plt.close(fig)
            names.append(CAR_TO_CAR_FIGURE)
            progress(f"wrote {CAR_TO_CAR_FIGURE}")
        columns = car_to_car_columns(test)
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(columns)
        np.savetxt(buf, np.column_stack(list(columns.values())), fmt="%.10g", delimiter=",")
        (tmp / "timeseries.csv").write_text(buf.getvalue(), encoding="utf-8")
        kwargs = dict(command=command, options=options, figures=names)
        (tmp / "summary.md").write_text(car_to_car_markdown(test, **kwargs), encoding="utf-8")
        (tmp / "results.json").write_text(
            json.dumps(car_to_car_dict(test, **kwargs), indent=2, allow_nan=False) + "\n",
            encoding="utf-8")
        progress("wrote " + ", ".join(CAR_TO_CAR_FILES))
    return out
