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

Everything model-specific the report states — parameter units, characteristic
coefficients, poles, equivalent models, which mass a response refers to — it
asks the model for, so a newly registered model is reported like the others.
"""

import csv
import io
import json
import math
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

import numpy as np

from . import __version__, plotting
from .errors import CrashctlError, CrashDataError, FitError
from .fitting import DEFAULT_MODELS, compare
from .io import atomic
from .kinematics import Kinematics, column_unit
from .metrics import COMPARED, METRICS
from .models import MODELS
from .plotting import _is_system, _linear
from .units import G0, to_kmh

__all__ = ["DEFAULT_MODELS", "DATA_FILES", "FIGURES", "ReportError", "fit_models", "write_report",
           "write_reports", "results_dict", "summary_markdown", "timeseries_columns",
           "timeseries_csv", "jsonable", "check_target", "replace_folder", "report_files",
           "polynomial_text", "equivalents"]

#: the files every report writes besides its figures
DATA_FILES = ("summary.md", "results.json", "timeseries.csv")
FIGURES = ("kinematics.png", "energy.png", "pole_zero.png", "bode.png")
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
# the report's content

def results_dict(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                 figures=(), files=None):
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

    Returns
    -------
    dict
        Keys ``crashctl_version``, ``command``, ``test``, ``options``,
        ``ranking``, ``best``, ``models`` (by name, in rank order; each the
        fit's ``FitResult.as_dict()`` plus ``rank``, ``statistics_by_signal``,
        for a linear model ``poles`` and ``pole_case``, and for a model with
        dynamically equivalent forms (or a loading law with them)
        ``equivalent_hybrids``, their parameters by name, and ``constraints``),
        ``failures`` (``{"model", "reason"}`` of each model that could not
        be fitted), ``figures`` and ``files``, the files the report wrote:
        replacing the report replaces those and keeps any other.
    """
    test = {"name": _test_name(kin, pulse), "source": source,
            "v0": kin.v0, "v0_kmh": to_kmh(kin.v0), "mass": kin.mass,
            "samples": int(kin.time.size), "start": float(kin.time[0]), "stop": float(kin.time[-1]),
            "metrics": kin.metrics.as_dict()}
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
        models[result.model.name] = entry
    best = comparison.best
    return jsonable({_MARKER: __version__, "command": command, "test": test,
                     "options": dict(options or {}),
                     "ranking": [r.model.name for r in comparison.results],
                     "best": None if best is None else best.model.name, "models": models,
                     "failures": [f.as_dict() for f in getattr(comparison, "failures", ())],
                     "figures": list(figures),
                     _FILES: list(files) if files is not None else [*DATA_FILES, *figures]})


def summary_markdown(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                     figures=(), files=None):
    """The report's ``summary.md`` text.

    Parameters
    ----------
    kin, comparison, pulse, source, command, options, figures, files
        As for `results_dict`.

    Returns
    -------
    str
        Markdown.
    """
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
    if has_contact and [c.rmse for c in contact] == sorted(c.rmse for c in contact):
        rule = ("by the RMSE of the crush from impact to the test's separation (contact RMSE), "
                "the same span for every model")
    elif rmse == sorted(rmse):
        rule = "by the RMSE of the crush over the fitted window"
    else:
        rule = "as `crashctl.compare` ranks them"
    lines += ["", "## Ranking", "",
              f"Ranked {rule}. RMSE, R² and adj. R² are those of the crush over each model's "
              "fitted window (MATLAB `gof` definitions). Errors are model − test, relative to "
              "the test.", ""]
    failures = tuple(getattr(comparison, "failures", ()))
    # a column for the reasons only where a model failed, so that a complete ranking
    # keeps the table readers (and the README) know
    note = " note |" if failures else ""
    head = "| rank | model | RMSE [mm] |" + (" contact RMSE [mm] |" if has_contact else "")
    lines += [head + " R² | adj. R² | C | t_m | v′ | e | peak decel. |" + note,
              "|---:|---|---:|" + ("---:|" if has_contact else "") + "---:|---:|---:|---:|---:|---:|---:|"
              + ("---|" if failures else "")]
    for rank, r in enumerate(comparison.results, 1):
        st = r.statistics
        errs = " | ".join(_percent(r.metrics[k]["error_percent"]) for k in COMPARED)
        extra = f" {r.contact_statistics.rmse * 1e3:.2f} |" if has_contact else ""
        lines.append(f"| {rank} | {r.model.name} | {st.rmse * 1e3:.2f} |{extra} {st.rsquare:.5f} | "
                     f"{st.adjrsquare:.5f} | {errs} |" + (" |" if failures else ""))
    blanks = " — |" * (8 + has_contact)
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
    if figures:
        lines += ["## Figures", ""]
        captions = {"kinematics.png": "Acceleration, velocity and crush: test and models "
                                      "(the paper's Figs. 8–10)",
                    "energy.png": "Crush energy (the paper's Fig. 11) and the best model's "
                                  "energy bookkeeping",
                    "pole_zero.png": "Pole-zero map of the fitted models (force → crush; "
                                     "two-phase models by their loading law)",
                    "bode.png": "Bode plot of the fitted models (force → crush; two-phase "
                                "models by their loading law)"}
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
                "pole_zero.png": "figure: pole-zero map", "bode.png": "figure: Bode plot"}
    lines += ["## Files", "", "| file | contents |", "|---|---|"]
    lines += [f"| [{f}]({f}) | {contents.get(f, '')} |"
              for f in (files if files is not None else [*DATA_FILES, *figures])]
    lines += ["", "Replacing this report replaces only these files; anything else in the folder "
                  "is kept.", ""]
    return "\n".join(lines).rstrip() + "\n"


def _save_figures(folder, kin, comparison, progress):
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
    comparison = compare(kin, models=tuple(models), window=window, objective=objective,
                         failures="record")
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


def _write_one(folder, data, *, models, window, objective, source, command, figures, progress,
               comparison=None):
    """Write one report into `folder`; returns (kin, pulse, comparison, the files written)."""
    kin, pulse = _split(data)
    if comparison is None:
        comparison = fit_models(kin, models=models, window=window, objective=objective,
                                progress=progress)
    options = {"models": ", ".join(models), "window": window, "objective": objective}
    if pulse is not None and pulse.channel.filter_class is not None:
        options = {"cfc": pulse.channel.filter_class, **options}
    names = _save_figures(folder, kin, comparison, progress) if figures else []
    files = [*DATA_FILES, *names]
    (folder / "timeseries.csv").write_text(timeseries_csv(kin, comparison), encoding="utf-8")
    kwargs = dict(pulse=pulse, source=source, command=command, options=options, figures=names)
    (folder / "summary.md").write_text(summary_markdown(kin, comparison, **kwargs), encoding="utf-8")
    (folder / "results.json").write_text(
        json.dumps(results_dict(kin, comparison, **kwargs), indent=2, allow_nan=False) + "\n",
        encoding="utf-8")
    progress("wrote " + ", ".join(DATA_FILES))
    return kin, pulse, comparison, files


def write_report(data, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                 objective="crush", source=None, command=None, figures=True, progress=None,
                 comparison=None, force=False):
    """Fit every model to one test and write the report folder.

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
                   command=command, figures=figures, progress=progress, comparison=comparison)
    return out


def write_reports(tests, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                  objective="crush", command=None, figures=True, progress=None, force=False):
    """One report per test in subfolders of `out`, with an index (``summary.md``, ``results.json``).

    Parameters
    ----------
    tests : sequence of (data, source) or (data, source, comparison)
        Each test (Pulse or Kinematics), where it came from and, optionally,
        its fits (`fit_models`).
    out, models, window, objective, command, figures, progress, force
        As for `write_report`.

    Returns
    -------
    pathlib.Path
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out, force=force) as tmp:
        index, used, files = [], set(), ["summary.md", "results.json"]
        for data, source, *done in tests:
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
                comparison=done[0] if done else None)
            files += [f"{name}/{f}" for f in written]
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
        (tmp / "summary.md").write_text("\n".join(lines), encoding="utf-8")
        (tmp / "results.json").write_text(json.dumps(jsonable(
            {_MARKER: __version__, "command": command, "tests": index, _FILES: files}), indent=2,
            allow_nan=False) + "\n", encoding="utf-8")
    return out
