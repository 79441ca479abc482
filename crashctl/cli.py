"""The ``crashctl`` command: crash-test reports, fits, simulations and the seed paper.

Subcommands (``crashctl SUBCOMMAND --help`` for each):

``report [FILE ...]``
    Read a test, filter and integrate it, fit every model and write a
    report folder (summary.md, results.json, PNG figures).
``fit [FILE] --model NAME``
    Fit one model; print its parameters, statistics and metrics (``--json``).
``simulate MODEL --k ... --c ... --m ... --v0 ...``
    Kinematics and metrics of a model with given parameters (or, for the
    hybrids, characteristic coefficients).
``convert hybrid1|hybrid2 ...``
    The dynamically equivalent other hybrid model, by the paper's (7)–(9).
``paper``
    Reproduce the model results of the seed paper beside its printed values.

FILE is an NHTSA test (folder, ``vNNNNN.EV5`` spec, channel file
``vNNNNN.CCC`` or TSV download ``vNNNNNtsv.CCC``, or a .zip of them), an
ISO-MME test (folder, ``.mme`` file or .zip) or a CSV/TSV table; the format is
told from the extension and, where that is ambiguous, the content. The word
``builtin`` (also the default when FILE is omitted) is NHTSA test 10146
shipped with crashctl.

Units are explicit: speeds take a unit suffix (``57.09kmh``, ``15.86m/s``)
and are m/s without one; masses are kg (``1719``, ``1.719t``); stiffnesses
N/m (``kN/m`` allowed), damping N·s/m (``Ns/m``, ``kNs/m``), times s (``ms``).

Errors (a missing file, a wrong format, an impossible parameter, an unknown
option) print one line ``crashctl: error: ...`` on stderr and exit with
status 2.
"""

import argparse
import contextlib
import json
import os
import shlex
import sys
import tempfile
import textwrap
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .readers import BUILTIN, CrashDataError, prepare_test, read_test
from .units import kmh, parse_quantity, to_kmh

__all__ = ["main", "build_parser", "read_test", "prepare_test", "PAPER"]

_MODEL_NAMES = ("spring-mass", "kelvin", "maxwell", "hybrid1", "hybrid2", "two-mass")
_LTI_AND_TWO_PHASE = _MODEL_NAMES + ("kelvin+unloading", "hybrid1+unloading", "hybrid2+unloading")
_PARAMS = ("k", "k1", "k2", "c", "c1", "c2", "m", "m1", "m2")


class _UsageError(Exception):
    """A command-line usage error (reported like argparse's, on one line)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but an error is one line ``crashctl: error: ...`` (exit status 2)."""

    def error(self, message):
        raise _UsageError(message)


# ---------------------------------------------------------------------------
# argument types (units are explicit)

def _quantity(quantity, unit, positive=True):
    def parse(text):
        try:
            value = parse_quantity(text, quantity, unit)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if positive and not value > 0:
            raise argparse.ArgumentTypeError(f"a {quantity} must be positive, got {text!r}")
        return value
    parse.__name__ = quantity
    return parse


_speed = _quantity("speed", "m/s")
_mass = _quantity("mass", "kg")
_stiffness = _quantity("stiffness", "N/m")
_damping = _quantity("damping", "N*s/m")
_duration = _quantity("time", "s")


def _coefficient(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _cfc(text):
    if str(text).strip().lower() in ("none", "off", "0"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a CFC class is a number (60, 180, ...) or 'none', "
                                         f"got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"a CFC class must be positive, got {text!r}")
    return value


def _window(text):
    text = str(text).strip()
    if text in ("end", "separation", "tm"):
        return text
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"a window is 'end', 'separation', 'tm' or START,STOP "
                                         f"(seconds, or with a unit: 0,150ms), got {text!r}")
    try:
        start, stop = (parse_quantity(p, "time", "s") for p in parts)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    if not 0 <= start < stop:
        raise argparse.ArgumentTypeError(f"a window needs 0 <= START < STOP, got {text!r}")
    return (start, stop)


def _model_name(text):
    from .models import get_model

    text = str(text).strip()
    suffix = "+unloading" if text.lower().endswith("+unloading") else ""
    try:
        return get_model(text[:len(text) - len(suffix)]).name + suffix
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _lti_model_name(text):
    from .models import get_model

    try:
        return get_model(text).name
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _models_list(text):
    names = [_model_name(t) for t in str(text).split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one model")
    return tuple(dict.fromkeys(names))


def _sign(text):
    if text in ("1", "+1", "-1", "auto"):
        return text if text == "auto" else int(text)
    raise argparse.ArgumentTypeError(f"sign is 1, -1 or auto, got {text!r}")


# ---------------------------------------------------------------------------
# reading a test

def _channel(text):
    """--channel: a list for commas, ints for plain numbers."""
    if text is None:
        return None
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    items = [int(t) if t.isdigit() else t for t in items]
    return items[0] if len(items) == 1 else items


def _describe(pulse):
    return (f"{pulse.channel.label}: {len(pulse)} samples at {pulse.sampling_rate:g} Hz, "
            f"{pulse.time[0] * 1e3:.4g}…{pulse.time[-1] * 1e3:.4g} ms"
            + ("" if pulse.v0 is None else f", v0 = {to_kmh(pulse.v0):.4g} km/h")
            + ("" if pulse.mass is None else f", mass {pulse.mass:g} kg"))


def _load(args, path, progress):
    pulse, source = read_test(path, channel=_channel(args.channel), average=args.average,
                              unit=args.unit, time_unit=args.time_unit,
                              time_column=int(args.time_column) if str(args.time_column).isdigit()
                              else args.time_column)
    progress(f"read {source} — {_describe(pulse)}")
    pulse = prepare_test(pulse, v0=args.v0, mass=args.mass, sign=args.sign, cfc=args.cfc,
                         progress=progress)
    return pulse, source


# ---------------------------------------------------------------------------
# output helpers

def _json(obj):
    from .report import jsonable

    return json.dumps(jsonable(obj), indent=2, allow_nan=False)


def _fmt(x, spec=".6g"):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "—"
    return format(x, spec)


def _metrics_lines(metrics, indent="  "):
    from .report import _METRICS

    out = []
    for key, label, unit, factor in _METRICS:
        value = getattr(metrics, key)
        out.append(f"{indent}{label:<38}{_fmt(value * factor if value is not None else None, '12.5g')} {unit}")
    return out


def _pole_text(model):
    from .report import _pole_text as text

    return f"{text(model)} ({model.pole_case})"


def _savefig(fig, path):
    """Save a figure to `path` through a temporary file (no partial file on error)."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        fig.savefig(tmp, format=fmt, dpi=120, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _check_output(path, option, figure=False):
    """Fail early (before any work) on an output file that cannot be written."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: the folder {parent} does not exist")
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    if figure:
        from matplotlib.figure import Figure

        supported = Figure().canvas.get_supported_filetypes()
        fmt = path.suffix.lstrip(".").lower()
        if fmt not in supported:
            raise ValueError(f"{option} {path}: unknown figure format {path.suffix or '(none)'!r}; "
                             f"use one of {', '.join('.' + f for f in sorted(supported))}")


def _use_agg():
    """Draw without a display: the command only writes files."""
    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")


# ---------------------------------------------------------------------------
# subcommands

def _cmd_report(args, out, err, progress, argv):
    from . import report

    paths = args.files or [None]
    report.check_target(args.out)
    # Reading, preparing and fitting take about a second; their progress lines are held
    # back until they succeed, so that a wrong file or parameter is reported on one line.
    held = []
    tests = [_load(args, path, held.append) for path in paths]
    fits = [report.fit_models(pulse, models=args.models, window=args.window,
                              objective=args.objective, progress=held.append)
            for pulse, _ in tests]
    for message in held:
        progress(message)
    _use_agg()
    command = "crashctl " + shlex.join(argv)
    options = dict(models=args.models, window=args.window, objective=args.objective,
                   command=command, figures=not args.no_figures, progress=progress)
    if len(tests) == 1:
        (pulse, source), comparison = tests[0], fits[0]
        folder = report.write_report(pulse, args.out, source=source, comparison=comparison, **options)
    else:
        folder = report.write_reports([(p, s, c) for (p, s), c in zip(tests, fits)], args.out,
                                      **options)
    print(str(Path(folder).resolve()), file=out)
    return 0


def _fit_dict(result, pulse, source):
    keys = ("max_crush", "time_of_max_crush", "rebound_velocity", "restitution",
            "peak_deceleration")
    d = {"model": result.model.name,
         "parameters": dict(result.parameters),
         "standard_errors": dict(result.standard_errors),
         "coefficients": None if result.coefficients is None else list(result.coefficients),
         "statistics": result.statistics.as_dict(),
         "metrics": {"test": {k: result.metrics[k]["test"] for k in keys},
                     "model": {k: result.metrics[k]["model"] for k in keys},
                     "error_percent": {k: result.metrics[k]["error_percent"] for k in keys}},
         "window": list(result.window), "objective": dict(result.objective),
         "notes": list(result.notes),
         "test": {"source": source, "channel": pulse.channel.label, "v0": pulse.v0,
                  "mass": pulse.mass, "filter_class": pulse.channel.filter_class,
                  "history": list(pulse.channel.history)}}
    if result.hybrid1 is not None:
        d["equivalent_hybrids"] = {"hybrid1": result.hybrid1.parameters,
                                   "hybrid2": result.hybrid2.parameters}
    return d


def _cmd_fit(args, out, err, progress, argv):
    from .fitting import fit

    pulse, source = _load(args, args.file, progress if args.verbose else (lambda msg: None))
    result = fit(args.model, pulse, window=args.window, objective=args.objective,
                 mass_split=args.mass_split)
    if args.json:
        print(_json(_fit_dict(result, pulse, source)), file=out)
    else:
        print(f"test: {source} — {_describe(pulse)}", file=out)
        print(result.report(), file=out)
    return 0


def _cmd_batch(args, out, err, progress, argv):
    from concurrent.futures import ProcessPoolExecutor

    from .batch import fit_many

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    missing = [f for f in args.paths if not os.path.exists(f)]
    if missing:
        raise FileNotFoundError(f"no such file or folder: {missing[0]}")
    _check_output(args.out, "--out")
    if args.json:
        _check_output(args.json, "--json")
    read_options = dict(channel=_channel(args.channel), average=args.average, unit=args.unit,
                        time_unit=args.time_unit,
                        time_column=int(args.time_column) if str(args.time_column).isdigit()
                        else args.time_column)
    prepare_options = dict(v0=args.v0, mass=args.mass, sign=args.sign, cfc=args.cfc)
    options = {} if args.model.endswith("+unloading") else dict(window=args.window,
                                                                objective=args.objective)
    executor = ProcessPoolExecutor(args.workers) if args.workers else None
    try:
        result = fit_many(args.paths, model=args.model, executor=executor,
                          progress=not args.quiet, read_options=read_options,
                          prepare_options=prepare_options, **options)
    finally:
        if executor is not None:
            executor.shutdown()
    if not result.rows:
        raise ValueError(f"no crash tests found in {', '.join(args.paths)}")
    path = result.to_csv(args.out)
    if args.json:
        result.to_json(args.json)
    failed = result.failures
    for row in failed:
        print(f"crashctl: failed: {row['test']}: {row['error']}", file=err)
    print(f"fitted {args.model} to {len(result.rows) - len(failed)} of {len(result.rows)} tests"
          + (f" ({len(failed)} failed, see the 'error' column)" if failed else "") + f"; table: {path}",
          file=out)
    return 0


def _given(args, names):
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}


def _build_model(name, args, what):
    """The model `name` from --k... parameters or (hybrids) --t/--u/--v and --m."""
    from .models import get_model

    cls = get_model(name)
    params = _given(args, _PARAMS)
    coefs = _given(args, ("t", "u", "v"))
    wanted = cls.parameter_names()
    flags = ", ".join(f"--{n}" for n in wanted)
    if coefs:
        if not hasattr(cls, "from_coefficients"):
            raise ValueError(f"{what} {cls.name}: --t/--u/--v are characteristic coefficients of "
                             f"the hybrid models only; give {flags}")
        missing = [f"--{n}" for n in ("t", "u", "v") if n not in coefs]
        extra = [f"--{n}" for n in params if n != "m"]
        if missing or extra or "m" not in params:
            raise ValueError(f"{what} {cls.name} from coefficients needs --t, --u, --v and --m"
                             + (f"; missing {', '.join(missing + ([] if 'm' in params else ['--m']))}"
                                if missing or "m" not in params else "")
                             + (f"; --t/--u/--v and {', '.join(extra)} exclude each other"
                                if extra else ""))
        return cls.from_coefficients(coefs["t"], coefs["u"], coefs["v"], m=params["m"])
    extra = [f"--{n}" for n in params if n not in wanted]
    missing = [f"--{n}" for n in wanted if n not in params]
    if extra or missing:
        alt = " (or --t, --u, --v and --m)" if hasattr(cls, "from_coefficients") else ""
        raise ValueError(f"{what} {cls.name} takes {flags}{alt}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; {', '.join(extra)} {'is' if len(extra) == 1 else 'are'} not "
                            f"a parameter of {cls.name}" if extra else ""))
    return cls(**{n: params[n] for n in wanted})


def _simulate_dict(model, response):
    d = {"model": model.name, "parameters": model.parameters,
         "coefficients": None if model.coefficients is None else list(model.coefficients),
         "v0": response.v0, "v0_kmh": to_kmh(response.v0),
         "poles": [[p.real, p.imag] for p in model.poles()], "pole_case": model.pole_case,
         "metrics": response.metrics.as_dict(),
         "time": {"start": float(response.time[0]), "stop": float(response.time[-1]),
                  "samples": int(response.time.size)}}
    if hasattr(model, "equivalent"):
        eq = model.equivalent()
        d["equivalent"] = {"model": eq.name, "parameters": eq.parameters}
    if model.name == "two-mass":
        from .metrics import crash_metrics

        front = crash_metrics(response.time, response.output("x1"), response.output("v1"),
                              response.output("a1"), v0=response.v0, mass=model.m1)
        d["front_mass_metrics"] = front.as_dict()
    return d


def _cmd_simulate(args, out, err, progress, argv):
    model = _build_model(args.model, args, "simulate")
    if args.plot:
        _check_output(args.plot, "--plot", figure=True)
    if args.csv:
        _check_output(args.csv, "--csv")
    t = None
    if args.duration is not None or args.samples is not None:
        n = args.samples or 2001
        if n < 3:
            raise ValueError(f"--samples must be at least 3, got {n}")
        stop = args.duration if args.duration is not None else model.default_time(args.v0)[-1]
        t = np.linspace(0.0, stop, n)
    response = model.crash(args.v0, t=t)
    d = _simulate_dict(model, response)
    if args.plot:
        _use_agg()
        import matplotlib.pyplot as plt

        from . import plotting

        fig, axes = plt.subplots(4, 1, figsize=(7.0, 10.0), sharex=True)
        plotting.plot_kinematics(None, response, axes=axes[:3],
                                 title=f"{model!r} at {to_kmh(args.v0):.4g} km/h")
        plotting.plot_energy_breakdown(response, axes[3], title="")
        _savefig(fig, args.plot)
        progress(f"wrote {args.plot}")
    if args.csv:
        header = "time [s],crush [m],velocity [m/s],acceleration [m/s^2]"
        data = np.column_stack([response.time, response.crush, response.velocity,
                                response.acceleration])
        np.savetxt(args.csv, data, delimiter=",", header=header, comments="", fmt="%.9g")
        progress(f"wrote {args.csv}")
    if args.json:
        print(_json(d), file=out)
        return 0
    lines = [f"{model!r} at v0 = {response.v0:.6g} m/s ({to_kmh(response.v0):.6g} km/h)"]
    if d["coefficients"] is not None:
        if model.name == "two-mass":
            lines.append("characteristic polynomial s⁴ + t s³ + u s² + v s + w: "
                         + ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuvw", d["coefficients"])))
        else:
            lines.append("characteristic polynomial s³ − t s² + u s − v: "
                         + ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuv", d["coefficients"])))
    lines.append(f"poles [1/s]: {_pole_text(model)}")
    if "equivalent" in d:
        lines.append(f"equivalent: {model.equivalent()!r}")
    lines.append(f"time: 0–{response.time[-1] * 1e3:.4g} ms, {response.time.size} samples")
    lines.append("metrics" + (" (m2, the passenger compartment):" if model.name == "two-mass" else ":"))
    lines += _metrics_lines(response.metrics)
    if model.name == "two-mass":
        f = d["front_mass_metrics"]
        lines.append(f"front mass m1: maximum crush {_fmt(f['max_crush'], '.5g')} m at "
                     f"{_fmt(f['time_of_max_crush'] * 1e3, '.5g')} ms")
    print("\n".join(lines), file=out)
    return 0


def _cmd_convert(args, out, err, progress, argv):
    model = _build_model(args.model, args, "convert")
    other = model.equivalent()
    if args.json:
        print(_json({"from": {"model": model.name, "parameters": model.parameters},
                     "to": {"model": other.name, "parameters": other.parameters},
                     "coefficients": list(model.coefficients)}), file=out)
        return 0
    units = {"k1": "N/m", "k2": "N/m", "c": "N·s/m", "m": "kg"}
    lines = [f"{model.name} → {other.name}: the dynamically equivalent model "
             "(same transfer function; eqs. (7)–(9))",
             f"  from: {model!r}", f"  to:   {other!r}", "",
             f"  {'':<12}{model.name:>14}{other.name:>14}"]
    for name, unit in units.items():
        lines.append(f"  {name + ' [' + unit + ']':<12}{getattr(model, name):14.6g}"
                     f"{getattr(other, name):14.6g}")
    t, u, v = model.coefficients
    lines += ["", f"  characteristic polynomial of both, s³ − t s² + u s − v: "
                  f"t = {t:.6g}, u = {u:.6g}, v = {v:.6g}"]
    print("\n".join(lines), file=out)
    return 0


# ---------------------------------------------------------------------------
# the seed paper

#: Values quoted from the seed paper (Pawlus, Robbersmyr, Karimi, Fanghol: "The performance
#: investigation of viscoelastic hybrid models in vehicle crash event representation").
#: These are the only numbers typed into ``crashctl paper``: its inputs (Table 2, the
#: mass and speed, the two-mass example's parameters) and the values it is compared with.
PAPER = {
    "table2": {"t": -32.75, "u": 684.60, "v": -500.00},            # [1/s, 1/s², 1/s³]
    "mass": 873.0,                                                  # [kg]
    "v0_kmh": 35.0,                                                 # [km/h]
    "table3": {"hybrid1": {"k1": 13328.0, "k2": 584330.0, "c": 17842.0},
               "hybrid2": {"k1": 13632.0, "k2": 597660.0, "c": 18665.0}},   # [N/m, N/m, N·s/m]
    "table4": {"test": {"C": 51.0, "t_m": 76.0}, "model": {"C": 52.0, "t_m": 104.0}},  # [cm, ms]
    "fig7_fit": {"rmse": 0.02278, "sse": 0.9079},
    "two_mass": {"m1": 450.0, "m2": 900.0, "c1": 13300.0, "c2": 9800.0,
                 "k1": 1099000.0, "k2": 693000.0, "v0_kmh": 50.0,
                 "polynomial": {"t": 62.0, "u": 5074.0, "v": 49350.0, "w": 1880511.0}},
}


def _paper_rows():
    """The paper's model results recomputed: [(title, [(label, unit, crashctl, paper)])].

    ``paper`` is the paper's value (None where it prints none); booleans
    state whether a condition or an observation of the paper holds.
    """
    from .metrics import crash_metrics
    from .models import Hybrid1, Hybrid2, TwoMass

    P = PAPER
    m, v0 = P["mass"], kmh(P["v0_kmh"])
    t2 = P["table2"]
    units3 = (("k1", "N/m"), ("k2", "N/m"), ("c", "N·s/m"))
    sections = []

    # Table 1 evaluated at the paper's Table 3 parameters: do they give Table 2?
    rows = []
    for cls in (Hybrid1, Hybrid2):
        h = cls(**P["table3"][cls.name], m=m)
        for name, unit, value in zip("tuv", ("1/s", "1/s²", "1/s³"), h.coefficients):
            rows.append((f"{cls.name} {name}", unit, value, t2[name]))
    sections.append(("Table 1: t, u, v of s³ − t s² + u s − v from Table 3 (paper: Table 2)",
                     rows))

    # Table 3 from Table 2
    rows = []
    hybrids = {cls.name: cls.from_coefficients(t2["t"], t2["u"], t2["v"], m=m)
               for cls in (Hybrid1, Hybrid2)}
    for name, h in hybrids.items():
        for key, unit in units3:
            rows.append((f"{name} {key}", unit, getattr(h, key), P["table3"][name][key]))
    sections.append((f"Table 3: hybrid parameters from Table 2 (t = {t2['t']:g}, u = {t2['u']:g}, "
                     f"v = {t2['v']:g}, m = {m:g} kg)", rows))

    # Equivalence (7)-(9): hybrid 1 from the paper's own hybrid 2
    k12, k22, c2 = (P["table3"]["hybrid2"][k] for k in ("k1", "k2", "c"))
    eq = {"k1": k12 * k22 / (k12 + k22), "k2": k22 ** 2 / (k12 + k22),
          "c": k22 ** 2 / (k12 + k22) ** 2 * c2}
    via_model = Hybrid2(k1=k12, k2=k22, c=c2, m=m).equivalent()
    rows = []
    for key, unit in units3:
        rows.append((f"{key} by (7)–(9)", unit, eq[key], P["table3"]["hybrid1"][key]))
        rows.append((f"{key} by Hybrid2.equivalent()", unit, getattr(via_model, key),
                     P["table3"]["hybrid1"][key]))
    sections.append(("Section 3.3: hybrid 1 from the paper's hybrid 2 by (7)–(9) "
                     "(paper: Table 3, hybrid 1)", rows))

    # Roots, Section 3.4
    h1, h2 = hybrids["hybrid1"], hybrids["hybrid2"]
    r = h1.poles()
    rows = [("β, the real root", "1/s", h1.beta, None),
            ("ε, formula of 3.4", "1/s", h1.epsilon, None),
            ("ω, formula of 3.4", "rad/s", h1.omega, None),
            ("ε, numeric roots", "1/s", float(r[np.abs(r.imag) > 0].real[0]), None),
            ("ω, numeric roots", "rad/s", float(np.abs(r.imag).max()), None)]
    sections.append((f"Section 3.4: roots of the cubic ({h1.pole_case}; paper: no values)", rows))

    # Section 5.1 constraints
    t, u, v = t2["t"], t2["u"], t2["v"]
    rows = [("u·t < v < 0", "", bool(u * t < v < 0), True),
            ("v·m < t < 0 (dimensionally inconsistent)", "", bool(v * m < t < 0), True)]
    sections.append(("Section 5.1: constraints on t, u, v (paper: Table 2 satisfies them)", rows))

    # Table 4, model side
    r1, r2 = h1.crash(v0), h2.crash(v0)
    rows = []
    for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
        rows.append((f"{name} C", "cm", 100 * resp.max_crush, P["table4"]["model"]["C"]))
        rows.append((f"{name} t_m", "ms", 1e3 * resp.time_of_max_crush, P["table4"]["model"]["t_m"]))
    x, _, _ = h1.closed_form(v0, [r1.time_of_max_crush])
    rows.append(("hybrid1 C by the closed form (10)", "cm", 100 * float(x[0]),
                 P["table4"]["model"]["C"]))
    rows.append(("real car C (paper's test)", "cm", None, P["table4"]["test"]["C"]))
    rows.append(("real car t_m (paper's test)", "ms", None,
                 P["table4"]["test"]["t_m"]))
    sections.append((f"Table 4: maximum dynamic crush C and its time t_m at {P['v0_kmh']:g} km/h",
                     rows))

    # Energies (Fig. 11, eqs. (13)-(16)) and the energy absorbers
    me = r1.metrics

    def at(resp, values, time):
        return float(np.interp(time, resp.time, values)) / 1e3

    t_m, t_sep = me.time_of_max_crush, me.separation_time
    rows = [("ΔE = ½mv0² (15)", "kJ", me.energy_absorbed / 1e3, None),
            ("e = |v′|/v0 (13)", "", me.restitution, None),
            ("rebound velocity v′", "m/s", me.rebound_velocity, None),
            ("ΔE′ = (1 − e²)ΔE (16)", "kJ", me.energy_dissipated / 1e3, None)]
    for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
        rows.append((f"{name} damper c: dissipated by t_sep", "kJ",
                     at(resp, resp.damper_energy["c"], t_sep), None))
    for key in ("k1", "k2"):
        for name, resp in (("hybrid1", r1), ("hybrid2", r2)):
            rows.append((f"{name} spring {key}: stored at t_m", "kJ",
                         at(resp, resp.spring_energy[key], t_m), None))
    sections.append(("Fig. 11: energies (paper: plotted only). The mass's energy and the damper's "
                     "dissipation agree for both hybrids; the springs share the stored energy "
                     "differently (the paper's 'no equivalence among the absorbers')", rows))

    # Two-mass example, Section 2.3
    tm_p = P["two_mass"]
    tm = TwoMass(**{k: tm_p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2")})
    m1, m2, k1, k2, c1, c2 = (tm_p[k] for k in ("m1", "m2", "k1", "k2", "c1", "c2"))
    printed_u = (m1 * k2 + m2 * (k1 + k2 + c1 * c2)) / (m1 * m2)
    rows = [(name, unit, value, tm_p["polynomial"][name])
            for name, unit, value in zip("tuvw", ("1/s", "1/s²", "1/s³", "1/s⁴"), tm.coefficients)]
    rows.append(("u as printed in 2.2 (misprint)", "1/s²", printed_u, tm_p["polynomial"]["u"]))
    tr = tm.crash(kmh(tm_p["v0_kmh"]))
    front = crash_metrics(tr.time, tr.output("x1"), tr.output("v1"), tr.output("a1"),
                          v0=tr.v0, mass=m1)
    rows += [("fore-frame m1: maximum displacement", "m", front.max_crush, None),
             ("fore-frame m1: its time", "ms", 1e3 * front.time_of_max_crush, None),
             ("aft-frame m2: maximum displacement", "m", tr.max_crush, None),
             ("aft-frame m2: its time", "ms", 1e3 * tr.time_of_max_crush, None),
             ("m1 deforms less than m2", "", bool(front.max_crush < tr.max_crush), True),
             ("m1 peaks before m2", "", bool(front.time_of_max_crush < tr.time_of_max_crush), True)]
    sections.append((f"Section 2.3: two-mass example at {tm_p['v0_kmh']:g} km/h, "
                     "s⁴ + t s³ + u s² + v s + w (Fig. 2 only plotted)", rows))
    models = {"hybrid1": h1, "hybrid2": h2, "two-mass": tm}
    return sections, models


def _cell(value, width):
    if value is None:
        return f"{'—':>{width}}"
    if isinstance(value, (bool, np.bool_)):
        return f"{'yes' if value else 'no':>{width}}"
    if not np.isfinite(value):
        return f"{'—':>{width}}"
    digits = 6 if value == 0 else max(6, int(np.floor(np.log10(abs(value)))) + 1)
    return f"{value:>{width}.{digits}g}"


def _difference(value, paper):
    if (value is None or paper is None or isinstance(value, (bool, np.bool_))
            or isinstance(paper, bool) or paper == 0 or not np.isfinite(value)):
        return ""
    d = 100 * (value - paper) / abs(paper)
    return f"{d:+.0f} %" if abs(d) >= 100 else f"{d:+.2g} %"


def _paper_figures(folder, models, progress):
    import matplotlib.pyplot as plt

    from . import plotting

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    v0 = kmh(PAPER["v0_kmh"])
    h1, h2, tm = models["hybrid1"], models["hybrid2"], models["two-mass"]
    r1, r2 = h1.crash(v0), h2.crash(v0)
    written = []

    def save(fig, name):
        _savefig(fig, folder / name)
        written.append(folder / name)
        progress(f"wrote {folder / name}")

    fig, _ = plotting.plot_kinematics(None, r1, r2, title=f"Hybrid models at {PAPER['v0_kmh']:g} "
                                      "km/h (model side of the paper's Figs. 8–10)")
    save(fig, "paper_kinematics.png")
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 10.0), sharex=True)
    plotting.plot_energy(None, r1, r2, breakdown=0, axes=axes[:2])
    plotting.plot_energy_breakdown(r2, axes[2])
    save(fig, "paper_energy.png")
    tr = tm.crash(kmh(PAPER["two_mass"]["v0_kmh"]))
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    ax.plot(tr.time * 1e3, tr.output("x1"), label="x1, fore-frame m1")
    ax.plot(tr.time * 1e3, tr.crush, label="x2, aft-frame m2")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("displacement [m]")
    ax.set_title(f"Two-mass example at {PAPER['two_mass']['v0_kmh']:g} km/h (the paper's Fig. 2)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, "paper_two_mass.png")
    fig, _ = plotting.plot_pole_zero(h1, h2, tm)
    save(fig, "paper_pole_zero.png")
    fig, _ = plotting.plot_bode(h1, h2, tm)
    save(fig, "paper_bode.png")
    return written


def _cmd_paper(args, out, err, progress, argv):
    sections, models = _paper_rows()
    if args.out:
        _use_agg()
        _paper_figures(args.out, models, progress)
    if args.json:
        print(_json({"sections": [{"title": title, "rows": [
            {"quantity": label, "unit": unit, "crashctl": value, "paper": paper}
            for label, unit, value, paper in rows]} for title, rows in sections]}), file=out)
        return 0
    lines = ["Pawlus et al., hybrid models of a vehicle crash: the model results recomputed.",
             "'crashctl' values are computed by crashctl; 'paper' values are quoted from the paper.",
             ""]
    for title, rows in sections:
        lines += textwrap.wrap(title, 88, subsequent_indent="  ")
        lines += [f"  {'quantity':<46}{'crashctl':>12}{'paper':>11}{'difference':>11}"]
        for label, unit, value, paper in rows:
            q = label + (f" [{unit}]" if unit else "")
            lines.append(f"  {q:<46}{_cell(value, 12)}{_cell(paper, 11)}"
                         f"{_difference(value, paper):>11}")
        lines.append("")
    lines.append("\n".join(textwrap.wrap(
        f"Not reproduced: the Fig. 7 fit to the test (paper: RMSE = {PAPER['fig7_fit']['rmse']} m, "
        f"SSE = {PAPER['fig7_fit']['sse']} m²) needs the paper's measurement, which is not "
        "distributed; the test side of Table 4 is quoted only.", 88)))
    print("\n".join(lines), file=out)
    return 0


# ---------------------------------------------------------------------------
# the parser

_UNITS_HELP = ("Units: speeds take a unit (57.09kmh, 15.86m/s) and are m/s without one; "
               "masses kg (1719, 1.719t); stiffness N/m (kN/m); damping N·s/m (Ns/m, kNs/m); "
               "times s (ms).")


def _add_data_options(p, file_nargs):
    if file_nargs is None:
        pass  # the command declares its own positional arguments
    elif file_nargs == "*":
        p.add_argument("files", nargs="*", metavar="FILE",
                       help="crash test(s): NHTSA EV5 folder/.EV5/channel/TSV (or .zip), ISO-MME "
                            "folder/.mme/.zip, or CSV; 'builtin' or none: NHTSA test 10146 "
                            "shipped with crashctl; several: one report per test")
    else:
        p.add_argument("file", nargs="?", default=BUILTIN, metavar="FILE",
                       help="crash test (formats as for 'report'); 'builtin' or omitted: "
                            "NHTSA test 10146 shipped with crashctl")
    g = p.add_argument_group("test data")
    g.add_argument("--channel", help="NHTSA curve number(s) (93 or 93,94) or description "
                                     "substring; ISO-MME channel code/name/number; CSV: the "
                                     "acceleration column (default 'acceleration'); "
                                     "builtin default 93")
    g.add_argument("--average", action="store_true",
                   help="average the selected NHTSA channels (e.g. --channel 93,94 --average)")
    g.add_argument("--cfc", type=_cfc, default=60.0, metavar="CLASS",
                   help="SAE J211 CFC filter class (default 60); 'none' to skip; a channel "
                        "already filtered at this class or lower is not filtered again")
    g.add_argument("--v0", type=_speed, metavar="SPEED",
                   help="impact speed, overrides the file's (57.09kmh, or m/s without a unit)")
    g.add_argument("--mass", type=_mass, metavar="MASS",
                   help="test mass [kg], overrides the file's")
    g.add_argument("--sign", type=_sign, default="auto", metavar="{1,-1,auto}",
                   help="factor on the acceleration; auto (default) flips a pulse that speeds "
                        "the car up, so that a frontal crash is negative (SAE J211 X axis)")
    g.add_argument("--unit", help="acceleration unit of a CSV or bare channel file: g "
                                  "(default) or m/s2")
    g.add_argument("--time-unit", default="s", help="time unit of a CSV file: s (default) or ms")
    g.add_argument("--time-column", default="time",
                   help="time column of a CSV file (name or 0-based index; default 'time')")
    f = p.add_argument_group("fitting")
    f.add_argument("--window", type=_window, default="end", metavar="WINDOW",
                   help="fitted time span: end (the whole record, default), separation, tm, "
                        "or START,STOP (seconds, or with a unit: 0,150ms)")
    f.add_argument("--objective", choices=("crush", "kinematics", "all"), default="crush",
                   help="fit the crush (default, the paper's fit), crush and velocity, or all "
                        "three signals")
    return f


def _add_model_parameters(p):
    g = p.add_argument_group("model parameters (SI units unless a unit is given)")
    for name in ("k", "k1", "k2"):
        g.add_argument(f"--{name}", type=_stiffness, metavar="N/m", help=f"stiffness {name} [N/m]")
    for name in ("c", "c1", "c2"):
        g.add_argument(f"--{name}", type=_damping, metavar="Ns/m",
                       help=f"damping coefficient {name} [N·s/m]")
    for name in ("m", "m1", "m2"):
        g.add_argument(f"--{name}", type=_mass, metavar="kg", help=f"mass {name} [kg]")
    h = p.add_argument_group("hybrid models: characteristic coefficients instead of k1, k2, c "
                             "(s³ − t s² + u s − v, paper's signs: t < 0, u > 0, v < 0; with --m)")
    h.add_argument("--t", type=_coefficient, metavar="1/s", help="coefficient t [1/s]")
    h.add_argument("--u", type=_coefficient, metavar="1/s²", help="coefficient u [1/s²]")
    h.add_argument("--v", type=_coefficient, metavar="1/s³", help="coefficient v [1/s³]")


def build_parser():
    """The argparse parser of the ``crashctl`` command."""
    parser = _Parser(prog="crashctl", allow_abbrev=False,
                     description="Lumped-parameter vehicle crash models as python-control "
                                 "systems: crash-test reports, model fits, simulations and the "
                                 "seed paper's results.",
                     epilog=_UNITS_HELP + " Errors print one line and exit with status 2.")
    parser.add_argument("--version", action="version", version=f"crashctl {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an unexpected error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("report", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="fit every model to a test and write a report folder",
                       description="Read a crash test, filter (CFC 60) and integrate it, fit "
                                   "every model and write a report folder: summary.md, "
                                   "results.json and PNG figures. Progress goes to stderr; "
                                   "the report's path is printed on stdout.")
    f = _add_data_options(p, "*")
    f.add_argument("--models", type=_models_list, default=_LTI_AND_TWO_PHASE, metavar="LIST",
                   help="comma-separated models to fit, any of " + ", ".join(_MODEL_NAMES)
                        + " or a single-mass one with +unloading (default: "
                        + ",".join(_LTI_AND_TWO_PHASE) + ")")
    p.add_argument("--out", default="crashctl-report", metavar="DIR",
                   help="report folder (default ./crashctl-report); an existing crashctl report "
                        "there is replaced once the new one is complete")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_cmd_report)

    p = sub.add_parser("fit", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="fit one model to a test",
                       description="Fit one model to a crash test and print its parameters, "
                                   "goodness of fit and metrics.")
    f = _add_data_options(p, "?")
    f.add_argument("--model", type=_model_name, default="hybrid1", metavar="MODEL",
                   help="model to fit: " + ", ".join(_MODEL_NAMES) + ", or a single-mass one "
                        "with +unloading for a two-phase model (default hybrid1)")
    f.add_argument("--mass-split", type=float, metavar="RATIO",
                   help="two-mass only: m1/(m1+m2), fitted when not given")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (SI units) instead of the text report")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="progress lines on stderr (reading, filtering)")
    p.set_defaults(handler=_cmd_fit, quiet=False)

    p = sub.add_parser("batch", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="fit one model to every test in folders, in parallel",
                       description="Fit one model to many crash tests (every NHTSA or ISO-MME "
                                   "test folder, .EV5, .mme, .zip or .csv in the folders given) "
                                   "on a process pool and write one row per test to a CSV table. "
                                   "A test that fails is a row with the reason; the batch goes on.")
    p.add_argument("paths", nargs="+", metavar="FOLDER", help="folders of tests, or test files")
    f = _add_data_options(p, None)
    f.add_argument("--model", type=_model_name, default="hybrid1", metavar="MODEL",
                   help="model to fit (default hybrid1; +unloading for a two-phase model)")
    p.add_argument("--out", default="results.csv", metavar="FILE",
                   help="CSV table to write (default results.csv)")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes (default one per core)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_batch)

    p = sub.add_parser("simulate", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="crash response of a model with given parameters",
                       description="Exact crash response of a model at impact speed --v0: "
                                   "poles, kinematics and metrics.")
    p.add_argument("model", type=_lti_model_name, metavar="MODEL", help=", ".join(_MODEL_NAMES))
    _add_model_parameters(p)
    p.add_argument("--v0", type=_speed, required=True, metavar="SPEED",
                   help="impact speed (35kmh, or m/s without a unit)")
    p.add_argument("--duration", type=_duration, metavar="TIME",
                   help="simulated time (s, or 200ms); default through separation")
    p.add_argument("--samples", type=int, metavar="N", help="number of time samples (default 2001)")
    p.add_argument("--plot", metavar="FILE", help="save kinematics and energies as a figure "
                                                  "(.png, .pdf, .svg)")
    p.add_argument("--csv", metavar="FILE", help="save time, crush, velocity, acceleration (SI) as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_cmd_simulate)

    p = sub.add_parser("convert", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="the equivalent other hybrid model, by (7)-(9)",
                       description="Convert a hybrid model into the dynamically equivalent "
                                   "hybrid of the other kind (the same transfer function, the "
                                   "paper's eqs. (7)–(9)).")
    p.add_argument("model", choices=("hybrid1", "hybrid2"), metavar="{hybrid1,hybrid2}",
                   help="the model given")
    _add_model_parameters(p)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(handler=_cmd_convert, quiet=False)

    p = sub.add_parser("paper", allow_abbrev=False,
                       help="reproduce the seed paper's model results",
                       description="Recompute the seed paper's model results (Tables 1, 3, 4, "
                                   "the two-mass example) and print them beside the paper's "
                                   "own values.")
    p.add_argument("--out", metavar="DIR", help="also save the figures (PNG) into DIR")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(handler=_cmd_paper)
    return parser


def _one_line(text):
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def main(argv=None, *, stdout=None, stderr=None):
    """Run the ``crashctl`` command; returns the exit status (0 ok, 2 error).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).
    stdout, stderr : file, optional
        Where to write (default the process's).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> main(["convert", "hybrid2", "--k1", "13632", "--k2", "597660", "--c", "18665",
    ...       "--m", "873", "--json"], stdout=out)
    0
    >>> import json
    >>> round(json.loads(out.getvalue())["to"]["parameters"]["k1"])
    13328
    """
    out = sys.stdout if stdout is None else stdout
    err = sys.stderr if stderr is None else stderr
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    debug = "--debug" in argv

    def fail(message):
        print(f"crashctl: error: {_one_line(message)}", file=err)
        return 2

    try:
        with contextlib.redirect_stdout(out):      # --help, --version
            args = parser.parse_args(argv)
    except _UsageError as exc:
        return fail(exc)
    except SystemExit as exc:        # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    if args.command is None:
        return fail("give a command: report, fit, simulate, convert or paper "
                    "(crashctl --help, crashctl COMMAND --help)")
    quiet = getattr(args, "quiet", False)

    def progress(message):
        if not quiet:
            print(f"crashctl: {message}", file=err, flush=True)

    try:
        with warnings.catch_warnings():
            if not debug:
                # numerical warnings of trial points inside the fitter are not the user's business
                warnings.simplefilter("ignore", RuntimeWarning)
            return args.handler(args, out, err, progress, argv)
    except BrokenPipeError:
        # the reader of stdout went away (crashctl paper | head): stop quietly
        if out is sys.stdout:
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            except (OSError, ValueError):
                pass
        return 1
    except (CrashDataError, ValueError, TypeError, FileNotFoundError, OSError,
            RuntimeError) as exc:
        if debug:
            raise
        if isinstance(exc, OSError) and not isinstance(exc, CrashDataError) and exc.filename:
            return fail(f"{exc.filename}: {exc.strerror or exc}")
        return fail(exc)
    except KeyboardInterrupt:
        print("crashctl: interrupted", file=err)
        return 130
