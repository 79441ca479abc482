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
moved into place only when it is complete: an error never leaves a
half-written report, and an existing report is replaced only by a finished one.
A target that exists but is not a crashctl report (nor empty) is never replaced.
"""

import json
import math
import os
import re
import secrets
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import __version__, plotting
from .fitting import DEFAULT_MODELS, compare
from .kinematics import Kinematics
from .models import CrashModel, TwoMass
from .units import G0, to_kmh

__all__ = ["DEFAULT_MODELS", "fit_models", "write_report", "write_reports", "results_dict", "summary_markdown",
           "jsonable", "check_target", "replace_folder"]

#: The models fitted by default, in the order of the seed paper's discussion.

FIGURES = ("kinematics.png", "energy.png", "pole_zero.png", "bode.png")
_MARKER = "crashctl_version"

_METRICS = (  # key, label, unit, factor from SI
    ("max_crush", "maximum dynamic crush C", "m", 1.0),
    ("time_of_max_crush", "time of maximum crush t_m", "ms", 1e3),
    ("separation_time", "separation (end of contact)", "ms", 1e3),
    ("rebound_velocity", "rebound velocity v′", "m/s", 1.0),
    ("restitution", "coefficient of restitution e", "", 1.0),
    ("delta_v", "velocity change ΔV", "m/s", 1.0),
    ("peak_deceleration", "peak deceleration", "g", 1 / G0),
    ("time_of_peak_deceleration", "time of peak deceleration", "ms", 1e3),
    ("mean_deceleration", "mean deceleration ΔV/t_sep", "g", 1 / G0),
    ("energy_absorbed", "crush energy ΔE = ½mv0²", "kJ", 1e-3),
    ("energy_dissipated", "dissipated energy ΔE′ = (1 − e²)ΔE", "kJ", 1e-3),
)
_FIT_METRICS = ("max_crush", "time_of_max_crush", "rebound_velocity", "restitution",
                "peak_deceleration")
_UNITS = {"k": "N/m", "c": "N·s/m", "m": "kg", "x": "m"}


# ---------------------------------------------------------------------------
# small helpers

def jsonable(value):
    """`value` with numpy scalars and arrays, tuples and non-finite floats made JSON-ready.

    NaN and ±inf become None (``null``), so the output is strict JSON.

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
        raise ValueError("the test has no mass, needed to fit the models; give one (--mass, kg)")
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
        fit's ``FitResult.as_dict()`` plus ``rank``, ``poles``, ``pole_case``,
        ``statistics_by_signal`` and, for hybrids, ``equivalent_hybrids``),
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
        if isinstance(result.model, CrashModel):
            entry["poles"] = _poles(result.model)
            entry["pole_case"] = result.model.pole_case
        if result.hybrid1 is not None:
            entry["equivalent_hybrids"] = {"hybrid1": result.hybrid1.parameters,
                                           "hybrid2": result.hybrid2.parameters}
            entry["constraints"] = dict(result.constraints)
        models[result.model.name] = entry
    return jsonable({_MARKER: __version__, "command": command, "test": test,
                     "options": dict(options or {}),
                     "ranking": [r.model.name for r in comparison.results],
                     "best": comparison.best.model.name, "models": models,
                     "figures": list(figures)})


def summary_markdown(kin, comparison, *, pulse=None, source=None, command=None, options=None,
                     figures=()):
    """The report's ``summary.md`` text (arguments as for `results_dict`)."""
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
    for key, label, unit, factor in _METRICS:
        lines.append(f"| {label} | {_num(getattr(m, key), 4, factor)} | {unit} |")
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
        errs = " | ".join(_percent(r.metrics[k]["error_percent"]) for k in _FIT_METRICS)
        extra = f" {r.contact_statistics.rmse * 1e3:.2f} |" if has_contact else ""
        lines.append(f"| {rank} | {r.model.name} | {st.rmse * 1e3:.2f} |{extra} {st.rsquare:.5f} | "
                     f"{st.adjrsquare:.5f} | {errs} |")
    lines += ["", "## Models", ""]
    for rank, r in enumerate(comparison.results, 1):
        model = r.model
        lines += [f"### {rank}. {model.name}", "", f"`{model!r}`", "",
                  "| parameter | value | standard error | unit |", "|---|---:|---:|---|"]
        for k, v in r.parameters.items():
            se = r.standard_errors.get(k)
            lines.append(f"| {k} | {_num(v, 6)} | {'fixed' if se is None else _num(se, 3)} | "
                         f"{_UNITS.get(k[0], '')} |")
        lines.append("")
        if r.coefficients is not None:
            if isinstance(model, TwoMass):
                lines.append("Characteristic polynomial s⁴ + t s³ + u s² + v s + w: "
                             + ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuvw", r.coefficients)))
            else:
                lines.append("Characteristic polynomial s³ − t s² + u s − v (paper's signs): "
                             + ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuv", r.coefficients)))
            lines.append("")
        if r.hybrid1 is not None:
            lines += [f"Dynamically equivalent hybrids (same transfer function, eqs. (7)–(9)): "
                      f"`{r.hybrid1!r}` and `{r.hybrid2!r}`.", ""]
        if isinstance(model, CrashModel):
            lines += [f"Poles [1/s]: {_pole_text(model)} ({model.pole_case}).", ""]
        st = r.statistics
        lines += [f"Goodness of fit (crush, {r.window[0] * 1e3:.4g}–{r.window[1] * 1e3:.4g} ms): "
                  f"SSE = {st.sse:.4g} m², R² = {st.rsquare:.5f}, adj. R² = {st.adjrsquare:.5f}, "
                  f"RMSE = {st.rmse * 1e3:.3f} mm, n = {st.n}.", ""]
        lines += ["| metric | test | model | error |", "|---|---:|---:|---:|"]
        for key, label, unit, factor in _METRICS:
            if key not in _FIT_METRICS:
                continue
            row = r.metrics[key]
            lines.append(f"| {label}{' [' + unit + ']' if unit else ''} | "
                         f"{_num(row['test'], 4, factor)} | {_num(row['model'], 4, factor)} | "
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
                    "pole_zero.png": "Pole-zero map of the fitted models (force → crush)",
                    "bode.png": "Bode plot of the fitted models (force → crush)"}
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
    shown = [comparison.best]
    for name in ("hybrid1", "hybrid2"):
        hits = [r for r in results if r.model.name == name]
        if hits and hits[0] is not comparison.best:
            shown.append(hits[0])
            break
    fig, _ = plotting.plot_energy(kin, *shown, breakdown=True)
    save(fig, "energy.png")
    lti = [r for r in results if isinstance(r.model, CrashModel)]
    if lti:
        fig, _ = plotting.plot_pole_zero(*lti)
        save(fig, "pole_zero.png")
        fig, _ = plotting.plot_bode(*lti)
        save(fig, "bode.png")
    return written


# ---------------------------------------------------------------------------
# writing

def _is_replaceable(target):
    """True if `target` is an empty folder or a crashctl report (results.json with the marker)."""
    if not any(target.iterdir()):
        return True
    try:
        data = json.loads((target / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and _MARKER in data


def check_target(target):
    """Raise ValueError unless `target` may become a report folder (absent, empty or a report).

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


def _new_folder(parent, prefix):
    """A new, uniquely named folder with the default permissions (mkdtemp's are private)."""
    for _ in range(100):
        path = Path(parent) / f"{prefix}{secrets.token_hex(6)}"
        try:
            os.mkdir(path)
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"could not create a temporary folder in {parent}")


@contextmanager
def replace_folder(target):
    """Build a folder in a temporary sibling, then move it to `target` (atomically per rename).

    Yields the temporary folder. On success an existing `target` (an empty
    folder or an earlier crashctl report) is renamed away, the new folder
    renamed into place and the old one removed; on any error the temporary
    folder is removed and `target` is untouched.

    Raises
    ------
    ValueError
        If `target` is a file, or a non-empty folder that is not a crashctl report.
    """
    target = Path(target)
    check_target(target)
    parent = target.parent if str(target.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_folder(parent, f".{target.name}.tmp-")
    try:
        yield tmp
        if target.exists():
            old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{target.name}.old-"))
            old.rmdir()
            os.rename(target, old)
            try:
                os.rename(tmp, target)
            except BaseException:
                os.rename(old, target)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
