"""The crash-model report: fit every model to a test and write the findings to a folder.

`write_report` is what ``crashctl report`` runs. For one test it writes

``summary.md``
    Markdown tables: the test's metrics; the ranking of the models; for each
    model its parameters with standard errors, characteristic coefficients,
    poles, goodness of fit and the errors of its metrics.
``results.json``
    The same numbers, machine-readable, in SI units (``null`` where a value
    does not exist, e.g. a model that never separates from the barrier).
``kinematics.png``, ``energy.png``, ``pole_zero.png``, ``bode.png``
    Test against models like the seed paper's Figs. 8–10 and 11, and the
    fitted models as python-control systems.

The report is assembled in a hidden temporary folder beside the target and
moved into place only when it is complete (`crashctl.io.atomic.replace_folder`):
an error never leaves a half-written report, and an existing report is
replaced only by a finished one. A target that exists but is not a crashctl
report (nor empty) is never replaced.

Everything model-specific the report states — parameter units, characteristic
coefficients, poles, equivalent models, which mass a response refers to — it
asks the model for, so a newly registered model is reported like the others.
"""

import json
import math
import re
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import __version__, plotting
from .fitting import DEFAULT_MODELS, compare
from .io import atomic
from .kinematics import Kinematics
from .metrics import COMPARED, METRICS
from .models import MODELS
from .plotting import _is_system, _linear
from .units import G0, to_kmh

__all__ = ["DEFAULT_MODELS", "fit_models", "write_report", "write_reports", "results_dict", "summary_markdown",
           "jsonable", "check_target", "replace_folder", "polynomial_text", "equivalents"]

FIGURES = ("kinematics.png", "energy.png", "pole_zero.png", "bode.png")
_MARKER = "crashctl_version"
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
                 figures=()):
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

    Returns
    -------
    dict
        Keys ``crashctl_version``, ``command``, ``test``, ``options``,
        ``ranking``, ``best``, ``models`` (by name, in rank order; each the
        fit's ``FitResult.as_dict()`` plus ``rank``, ``statistics_by_signal``,
        for a linear model ``poles`` and ``pole_case``, and for a model with
        dynamically equivalent forms (or a loading law with them)
        ``equivalent_hybrids``, their parameters by name, and ``constraints``),
        ``figures``.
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
    return jsonable({_MARKER: __version__, "command": command, "test": test,
                     "options": dict(options or {}),
                     "ranking": [r.model.name for r in comparison.results],
                     "best": comparison.best.model.name, "models": models,
                     "figures": list(figures)})


def summary_markdown(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                     figures=()):
    """The report's ``summary.md`` text.

    Parameters
    ----------
    kin, comparison, pulse, source, command, options, figures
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
    head = "| rank | model | RMSE [mm] |" + (" contact RMSE [mm] |" if has_contact else "")
    lines += [head + " R² | adj. R² | C | t_m | v′ | e | peak decel. |",
              "|---:|---|---:|" + ("---:|" if has_contact else "") + "---:|---:|---:|---:|---:|---:|---:|"]
    for rank, r in enumerate(comparison.results, 1):
        st = r.statistics
        errs = " | ".join(_percent(r.metrics[k]["error_percent"]) for k in COMPARED)
        extra = f" {r.contact_statistics.rmse * 1e3:.2f} |" if has_contact else ""
        lines.append(f"| {rank} | {r.model.name} | {st.rmse * 1e3:.2f} |{extra} {st.rsquare:.5f} | "
                     f"{st.adjrsquare:.5f} | {errs} |")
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
# writing

def _is_replaceable(target):
    """True if `target` is an empty folder or a crashctl report (results.json with the marker)."""
    target = Path(target)
    if not target.is_dir():
        return False
    if not any(target.iterdir()):
        return True
    try:
        data = json.loads((target / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and _MARKER in data


def check_target(target):
    """Raise ValueError unless `target` may become a report folder (absent, empty or a report).

    Parameters
    ----------
    target : str or path-like

    Raises
    ------
    ValueError
        If `target` is a file, or a non-empty folder that is not a crashctl report.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     check_target(Path(tmp) / "new-report")
    """
    target = Path(target)
    if target.exists():
        if not target.is_dir():
            raise ValueError(f"{target}: exists and is not a folder; choose another output folder")
        if not _is_replaceable(target):
            raise ValueError(f"{target}: exists and is not a crashctl report (no results.json "
                             "written by crashctl); refusing to replace it, choose another "
                             "output folder")


@contextmanager
def replace_folder(target):
    """Build a report folder in a temporary sibling, then move it to `target`.

    `crashctl.io.atomic.replace_folder` with the report's own test of what
    may be replaced: an empty folder or an earlier crashctl report. Yields
    the temporary folder; on success it takes the place of `target`, on
    any error it is removed and `target` is untouched.

    Parameters
    ----------
    target : str or path-like
        The report folder; missing parent folders are created.

    Raises
    ------
    ValueError
        If `target` is a file, or a non-empty folder that is not a crashctl report.
    FileExistsError
        If `target` stopped being replaceable while the report was written.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     with replace_folder(Path(tmp) / "report") as folder:
    ...         _ = (folder / "results.json").write_text('{"crashctl_version": "0"}')
    ...     sorted(p.name for p in Path(tmp).iterdir())
    ['report']
    """
    check_target(target)
    with atomic.replace_folder(target, replaceable=_is_replaceable) as tmp:
        yield tmp


def fit_models(data, *, models=DEFAULT_MODELS, window="end", objective="crush", progress=None):
    """Fit the report's models to a test (`crashctl.compare`), saying what was found.

    Parameters
    ----------
    data : Pulse or Kinematics
    models, window, objective
        As for `write_report`.
    progress : callable, optional
        Called with a line on the test and a line on the fits.

    Returns
    -------
    crashctl.Comparison
    """
    import time

    progress = progress or (lambda msg: None)
    kin, pulse = _split(data)
    m = kin.metrics
    progress(f"test {_test_name(kin, pulse)}: C = {m.max_crush:.3f} m at t_m = "
             f"{m.time_of_max_crush * 1e3:.1f} ms, peak {m.peak_deceleration / G0:.1f} g, "
             f"v0 = {to_kmh(kin.v0):.2f} km/h, mass {kin.mass:g} kg")
    start = time.perf_counter()
    comparison = compare(kin, models=tuple(models), window=window, objective=objective)
    contact = all(getattr(r, "contact_statistics", None) is not None for r in comparison.results)
    progress(f"fitted {len(comparison.results)} models in {time.perf_counter() - start:.2f} s: "
             + ", ".join(f"{r.model.name} "
                         f"{(r.contact_statistics if contact else r.statistics).rmse * 1e3:.1f} mm"
                         for r in comparison.results)
             + (" (crush RMSE, impact to separation)" if contact else " (crush RMSE)"))
    return comparison


def _write_one(folder, data, *, models, window, objective, source, command, figures, progress,
               comparison=None):
    kin, pulse = _split(data)
    if comparison is None:
        comparison = fit_models(kin, models=models, window=window, objective=objective,
                                progress=progress)
    options = {"models": ", ".join(models), "window": window, "objective": objective}
    if pulse is not None and pulse.channel.filter_class is not None:
        options = {"cfc": pulse.channel.filter_class, **options}
    names = _save_figures(folder, kin, comparison, progress) if figures else []
    kwargs = dict(pulse=pulse, source=source, command=command, options=options, figures=names)
    (folder / "results.json").write_text(
        json.dumps(results_dict(kin, comparison, **kwargs), indent=2, allow_nan=False) + "\n",
        encoding="utf-8")
    (folder / "summary.md").write_text(summary_markdown(kin, comparison, **kwargs), encoding="utf-8")
    progress("wrote summary.md, results.json")
    return kin, pulse, comparison


def write_report(data, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                 objective="crush", source=None, command=None, figures=True, progress=None,
                 comparison=None):
    """Fit every model to one test and write the report folder.

    Parameters
    ----------
    data : Pulse or Kinematics
        The test, prepared (filtered, t = 0 at first contact) and with v0 and mass.
    out : str or path-like, default 'crashctl-report'
        The report folder. An existing crashctl report (or empty folder)
        there is replaced once the new report is complete.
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

    Returns
    -------
    pathlib.Path
        The report folder.
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out) as tmp:
        _write_one(tmp, data, models=models, window=window, objective=objective, source=source,
                   command=command, figures=figures, progress=progress, comparison=comparison)
    return out


def write_reports(tests, out="crashctl-report", *, models=DEFAULT_MODELS, window="end",
                  objective="crush", command=None, figures=True, progress=None):
    """One report per test in subfolders of `out`, with an index (``summary.md``, ``results.json``).

    Parameters
    ----------
    tests : sequence of (data, source) or (data, source, comparison)
        Each test (Pulse or Kinematics), where it came from and, optionally,
        its fits (`fit_models`).
    out, models, window, objective, command, figures, progress
        As for `write_report`.

    Returns
    -------
    pathlib.Path
    """
    progress = progress or (lambda msg: None)
    out = Path(out)
    with replace_folder(out) as tmp:
        index, used = [], set()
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
            _, _, comparison = _write_one(folder, data, models=models, window=window,
                                          objective=objective, source=source, command=command,
                                          figures=figures, progress=progress,
                                          comparison=done[0] if done else None)
            best = comparison.best
            index.append({"name": name, "folder": name, "source": source,
                          "ranking": [r.model.name for r in comparison.results],
                          "best": best.model.name, "best_rmse": best.statistics.rmse,
                          "max_crush": kin.max_crush, "time_of_max_crush": kin.time_of_max_crush})
        (tmp / "results.json").write_text(json.dumps(jsonable(
            {_MARKER: __version__, "command": command, "tests": index}), indent=2,
            allow_nan=False) + "\n", encoding="utf-8")
        lines = ["# Crash-model reports", ""]
        if command:
            lines += [f"Produced by `{command}` (crashctl {__version__}).", ""]
        lines += ["| test | source | C [m] | t_m [ms] | best model | crush RMSE [mm] |",
                  "|---|---|---:|---:|---|---:|"]
        for row in index:
            lines.append(f"| [{row['name']}]({row['folder']}/summary.md) | {row['source']} | "
                         f"{_num(row['max_crush'])} | {_num(row['time_of_max_crush'], 4, 1e3)} | "
                         f"{row['best']} | {row['best_rmse'] * 1e3:.2f} |")
        (tmp / "summary.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out
