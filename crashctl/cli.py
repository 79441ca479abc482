"""The ``crashctl`` command: crash-test reports, fits, simulations and the seed paper.

Subcommands (``crashctl SUBCOMMAND --help`` for each):

``report [FILE ...]``
    Read a test, filter and integrate it, fit every model and write a
    report folder (summary.md, results.json, PNG figures).
``fit [FILE] --model NAME``
    Fit one model; print its parameters, statistics and metrics (``--json``).
``batch FOLDER ... --model NAME``
    Fit one model to every test in folders, in parallel, into a CSV table.
``simulate MODEL --PARAMETER VALUE ... --v0 ...``
    Kinematics and metrics of a model with given parameters (each model
    takes its own, ``crashctl simulate --help`` lists them) or, for a model
    that offers them, characteristic coefficients.
``convert MODEL --PARAMETER VALUE ...``
    The dynamically equivalent model of a model that has one (the seed
    paper's two hybrids, by its (7)–(9)).
``paper``
    Reproduce the model results of the seed paper beside its printed values.

Every model the command knows comes from the registry `crashctl.MODELS`:
its name, its parameter flags and their units (by each parameter's role),
whether it takes coefficients, which mass its response refers to.

FILE is an NHTSA test (folder, ``vNNNNN.EV5`` spec, channel file
``vNNNNN.CCC`` or TSV download ``vNNNNNtsv.CCC``, or a .zip of them), an
ISO-MME test (folder, ``.mme`` file or .zip) or a CSV/TSV table; the format is
told from the extension and, where that is ambiguous, the content. The word
``builtin`` (also the default when FILE is omitted) is NHTSA test 10146
shipped with crashctl.

Units are explicit: speeds take a unit suffix (``57.09kmh``, ``15.86m/s``)
and are m/s without one; masses are kg (``1719``, ``1.719t``); stiffnesses
N/m (``kN/m`` allowed), damping N·s/m (``Ns/m``, ``kNs/m``), times s (``ms``).

Errors a user can act on (a missing file, a wrong format, an impossible
parameter, an unknown option) print one line ``crashctl: error: ...`` on
stderr and exit with status 2. Anything else is a bug and shows its traceback.
"""

import argparse
import contextlib
import inspect
import json
import os
import shlex
import sys
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .defaults import CFC
from .errors import CrashctlError, CrashDataError
from .io import BUILTIN, atomic, prepare_test, read_test
from .metrics import COMPARED, METRICS, crash_metrics
from .models import MODELS, ROLES, CrashModel, get_model
from .models.registry import TWO_PHASE_SUFFIX, spec_name
from .units import parse_quantity, to_kmh

__all__ = ["main", "build_parser", "read_test", "prepare_test"]

#: default model of ``fit`` and ``batch``
_DEFAULT_FIT_MODEL = "hybrid1"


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
    try:
        return spec_name(str(text).strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _lti_model_name(text):
    try:
        return get_model(str(text).strip()).name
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
# what the registered models take

def _parameter_flags():
    """Every registered model's parameters: name -> [(model name, Parameter)].

    In the order of the roles (stiffnesses, dampers, masses, others), each
    role's names in the order the registry first declares them.
    """
    flags = {}
    for model, cls in MODELS.items():
        for spec in cls.parameter_specs():
            flags.setdefault(spec.name, []).append((model, spec))
    roles = list(ROLES)
    return dict(sorted(flags.items(), key=lambda item: roles.index(item[1][0][1].role)))


def _coefficient_names(cls):
    """The characteristic coefficients ``cls.from_coefficients`` takes, () if it offers none.

    The arguments of ``from_coefficients`` that are not physical parameters
    of the model are its coefficients; the others (e.g. the mass) are given
    as parameters.
    """
    make = getattr(cls, "from_coefficients", None)
    if not callable(make):
        return ()
    names = [p.name for p in inspect.signature(make).parameters.values()
             if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    return tuple(n for n in names if n not in cls.parameter_names())


def _coefficient_parameters(cls):
    """The physical parameters ``cls.from_coefficients`` takes besides the coefficients."""
    make = cls.from_coefficients
    return tuple(p.name for p in inspect.signature(make).parameters.values()
                 if p.name in cls.parameter_names())


def _with_coefficients():
    """Registered models offering ``from_coefficients``: name -> coefficient names."""
    return {name: _coefficient_names(cls) for name, cls in MODELS.items()
            if _coefficient_names(cls)}


def _convertible():
    """Registered models that state dynamically equivalent forms of themselves."""
    return tuple(name for name, cls in MODELS.items()
                 if cls.equivalents is not CrashModel.equivalents)


def _flags(names):
    return ", ".join(f"--{n}" for n in names)


def _parameter_value(spec, text):
    """A parameter's value [SI] from its flag's text, read in the unit of its role."""
    name = f"--{spec.name}"
    if spec.role == "other":
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"argument {name}: expected a number [{spec.unit or 'SI'}], "
                             f"got {text!r}") from None
    else:
        try:
            # the role's quantity, its SI unit as the default ('N·s/m' spelled as typed)
            value = parse_quantity(text, spec.role, spec.unit.replace("·", "*"))
        except ValueError as exc:
            raise ValueError(f"argument {name}: {exc}") from None
    if spec.lower >= 0 and not value > 0:
        raise ValueError(f"argument {name}: a {spec.role if spec.role != 'other' else 'value'} "
                         f"must be positive, got {text!r}")
    return value


def _given(args, prefix):
    """The flags of one kind the user gave: name -> value, in the parser's order."""
    return {key[len(prefix):]: value for key, value in vars(args).items()
            if key.startswith(prefix) and value is not None}


def _build_model(name, args, what):
    """The model `name` from its parameter flags or, if it offers them, coefficients."""
    cls = get_model(name)
    specs = {spec.name: spec for spec in cls.parameter_specs()}
    params = _given(args, "param_")
    coefs = _given(args, "coef_")
    wanted = cls.parameter_names()
    flags = _flags(wanted)
    own = _coefficient_names(cls)
    if coefs:
        offering = _with_coefficients()
        every = "/".join(f"--{n}" for n in dict.fromkeys(n for c in offering.values() for n in c))
        if not own or set(coefs) - set(own):
            raise ValueError(f"{what} {cls.name}: {every} are characteristic coefficients of "
                             f"the models that have them only ({', '.join(offering)}); "
                             f"give {flags}")
        rest = _coefficient_parameters(cls)
        missing = [f"--{n}" for n in own if n not in coefs]
        absent = [f"--{n}" for n in rest if n not in params]
        extra = [f"--{n}" for n in params if n not in rest]
        if missing or absent or extra:
            needs = ", ".join(f"--{n}" for n in own) + "".join(f" and --{n}" for n in rest)
            raise ValueError(f"{what} {cls.name} from coefficients needs {needs}"
                             + (f"; missing {', '.join(missing + absent)}"
                                if missing or absent else "")
                             + (f"; {'/'.join(f'--{n}' for n in own)} and {', '.join(extra)} "
                                "exclude each other" if extra else ""))
        values = {n: _parameter_value(specs[n], params[n]) for n in rest}
        return cls.from_coefficients(**coefs, **values)
    extra = [f"--{n}" for n in params if n not in wanted]
    missing = [f"--{n}" for n in wanted if n not in params]
    if extra or missing:
        alt = (f" (or {_flags(own)} and {_flags(_coefficient_parameters(cls))})" if own else "")
        raise ValueError(f"{what} {cls.name} takes {flags}{alt}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; {', '.join(extra)} {'is' if len(extra) == 1 else 'are'} not "
                            f"a parameter of {cls.name}" if extra else ""))
    return cls(**{n: _parameter_value(specs[n], params[n]) for n in wanted})


def _measured_text(model):
    """'(m2, the passenger compartment, ...)' for a model whose response refers to one mass."""
    if model.measured is None:
        return ""
    spec = {s.name: s for s in model.parameter_specs()}[model.measured]
    return f" ({model.measured}, {spec.description})" if spec.description else f" ({model.measured})"


def _other_masses(model):
    """The masses a crash response does not refer to, with their outputs.

    ``[(mass name, (crush, velocity, acceleration output names))]``: a
    model's extra outputs are the crush, velocity and acceleration of each
    of its other masses, in the order the masses are declared.
    """
    if model.measured is None:
        return []
    others = [n for n in model.parameters_with_role("mass") if n != model.measured]
    outputs = tuple(model.extra_outputs)
    if len(outputs) < 3 * len(others):
        return []
    return [(n, outputs[3 * i:3 * i + 3]) for i, n in enumerate(others)]


def _other_mass_metrics(model, response):
    out = {}
    for mass, (x, v, a) in _other_masses(model):
        out[mass] = crash_metrics(response.time, response.output(x), response.output(v),
                                  response.output(a), v0=response.v0, mass=getattr(model, mass))
    return out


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
    out = []
    for metric in METRICS:
        value = getattr(metrics, metric.key)
        shown = metric.display(value) if value is not None else None
        out.append(f"{indent}{metric.label:<38}{_fmt(shown, '12.5g')} {metric.display_unit}")
    return out


def _pole_text(model):
    from .report import _pole_text as text

    return f"{text(model)} ({model.pole_case})"


def _coefficient_text(model, prefix="characteristic polynomial"):
    """'characteristic polynomial s³ − t s² + u s − v: t = ..., ...' (None without coefficients)."""
    from .report import polynomial_text

    if model.coefficients is None:
        return None
    values = ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuvwxyz", model.coefficients))
    text = polynomial_text(model)
    return f"{prefix} {text}: {values}" if text else f"characteristic coefficients: {values}"


def _savefig(fig, path):
    """Save a figure to `path` whole or not at all, and close it."""
    import matplotlib.pyplot as plt

    try:
        return atomic.savefig(fig, path, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)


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
    from .report import equivalents

    d = {"model": result.model.name,
         "parameters": dict(result.parameters),
         "standard_errors": dict(result.standard_errors),
         "coefficients": None if result.coefficients is None else list(result.coefficients),
         "statistics": result.statistics.as_dict(),
         "metrics": {"test": {k: result.metrics[k]["test"] for k in COMPARED},
                     "model": {k: result.metrics[k]["model"] for k in COMPARED},
                     "error_percent": {k: result.metrics[k]["error_percent"] for k in COMPARED}},
         "window": list(result.window), "objective": dict(result.objective),
         "notes": list(result.notes),
         "test": {"source": source, "channel": pulse.channel.label, "v0": pulse.v0,
                  "mass": pulse.mass, "filter_class": pulse.channel.filter_class,
                  "history": list(pulse.channel.history)}}
    forms = equivalents(result.model)
    if forms:
        # the key keeps the name readers of earlier output know
        d["equivalent_hybrids"] = {name: m.parameters for name, m in forms.items()}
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
    # only the fitting options the user chose: a two-phase fit chooses its own and
    # accepts none, every other fit has the same defaults
    options = {k: getattr(args, k) for k in ("window", "objective") if getattr(args, k) is not None}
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


def _others(model):
    """The dynamically equivalent forms of a model other than itself, in registry order."""
    from .report import equivalents

    return [m for name, m in equivalents(model).items() if name != model.name]


def _simulate_dict(model, response):
    d = {"model": model.name, "parameters": model.parameters,
         "coefficients": None if model.coefficients is None else list(model.coefficients),
         "v0": response.v0, "v0_kmh": to_kmh(response.v0),
         "poles": [[p.real, p.imag] for p in model.poles()], "pole_case": model.pole_case,
         "metrics": response.metrics.as_dict(),
         "time": {"start": float(response.time[0]), "stop": float(response.time[-1]),
                  "samples": int(response.time.size)}}
    others = _others(model)
    if others:
        d["equivalent"] = {"model": others[0].name, "parameters": others[0].parameters}
    masses = _other_mass_metrics(model, response)
    if masses:
        d["mass_metrics"] = {name: m.as_dict() for name, m in masses.items()}
        # the key of the first unmeasured mass (the two-mass model's front structure) as before
        d["front_mass_metrics"] = next(iter(d["mass_metrics"].values()))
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
        with atomic.atomic_file(args.csv, "w", encoding="utf-8", newline="") as fh:
            np.savetxt(fh, data, delimiter=",", header=header, comments="", fmt="%.9g")
        progress(f"wrote {args.csv}")
    if args.json:
        print(_json(d), file=out)
        return 0
    lines = [f"{model!r} at v0 = {response.v0:.6g} m/s ({to_kmh(response.v0):.6g} km/h)"]
    coefficients = _coefficient_text(model)
    if coefficients:
        lines.append(coefficients)
    lines.append(f"poles [1/s]: {_pole_text(model)}")
    lines += [f"equivalent: {other!r}" for other in _others(model)]
    lines.append(f"time: 0–{response.time[-1] * 1e3:.4g} ms, {response.time.size} samples")
    lines.append(f"metrics{_measured_text(model)}:")
    lines += _metrics_lines(response.metrics)
    descriptions = {s.name: s.description for s in model.parameter_specs()}
    for mass, f in _other_mass_metrics(model, response).items():
        about = f" ({descriptions[mass]})" if descriptions.get(mass) else ""
        lines.append(f"mass {mass}{about}: maximum crush {_fmt(f.max_crush, '.5g')} m at "
                     f"{_fmt(f.time_of_max_crush * 1e3, '.5g')} ms")
    print("\n".join(lines), file=out)
    return 0


def _cmd_convert(args, out, err, progress, argv):
    model = _build_model(args.model, args, "convert")
    others = _others(model)
    if not others:
        raise ValueError(f"convert {model.name}: the model states no dynamically equivalent form")
    other = others[0]
    if args.json:
        print(_json({"from": {"model": model.name, "parameters": model.parameters},
                     "to": {"model": other.name, "parameters": other.parameters},
                     "coefficients": None if model.coefficients is None
                     else list(model.coefficients)}), file=out)
        return 0
    units = {}
    for spec in (*model.parameter_specs(), *other.parameter_specs()):
        units.setdefault(spec.name, spec.unit)
    lines = [f"{model.name} → {other.name}: the dynamically equivalent model "
             "(the same transfer function)",
             f"  from: {model!r}", f"  to:   {other!r}", "",
             f"  {'':<12}{model.name:>14}{other.name:>14}"]
    for name, unit in units.items():
        cells = "".join(f"{getattr(m, name):14.6g}" if name in m.parameters else f"{'—':>14}"
                        for m in (model, other))
        lines.append(f"  {name + ' [' + unit + ']':<12}{cells}")
    coefficients = _coefficient_text(model, "characteristic polynomial of both,")
    if coefficients:
        lines += ["", f"  {coefficients}"]
    print("\n".join(lines), file=out)
    return 0


def _cmd_paper(args, out, err, progress, argv):
    from . import paper

    sections = paper.rows()
    if args.out:
        _use_agg()
        import matplotlib.pyplot as plt

        folder = Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        figures = paper.figures()
        try:
            for name, fig in figures.items():
                _savefig(fig, folder / name)
                progress(f"wrote {folder / name}")
        finally:
            for fig in figures.values():
                plt.close(fig)
    if args.json:
        print(_json({"sections": [{"title": title, "rows": [
            {"quantity": label, "unit": unit, "crashctl": value, "paper": quoted}
            for label, unit, value, quoted in rows]} for title, rows in sections]}), file=out)
        return 0
    print(paper.table(sections), file=out)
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
    g.add_argument("--cfc", type=_cfc, default=float(CFC), metavar="CLASS",
                   help=f"SAE J211 CFC filter class (default {CFC:g}); 'none' to skip; a channel "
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


def _add_model_parameters(p, models):
    """One flag per parameter of the given models, and the coefficients of those offering them."""
    g = p.add_argument_group("model parameters (SI units unless a unit is given)")
    for name, declared in _parameter_flags().items():
        declared = [(model, spec) for model, spec in declared if model in models]
        if not declared:
            continue
        units = {spec.unit for _, spec in declared}
        roles = {spec.role for _, spec in declared}
        unit = units.pop() if len(units) == 1 else None
        role = roles.pop() if len(roles) == 1 else "parameter"
        what = role if role != "other" else "parameter"
        g.add_argument(f"--{name}", dest=f"param_{name}", metavar=unit or "VALUE",
                       help=f"{what} {name}" + (f" [{unit}]" if unit else "")
                            + f" of {', '.join(model for model, _ in declared)}")
    offering = {m: c for m, c in _with_coefficients().items() if m in models}
    if not offering:
        return
    names = dict.fromkeys(n for c in offering.values() for n in c)
    rest = dict.fromkeys(n for m in offering for n in _coefficient_parameters(MODELS[m]))
    h = p.add_argument_group(f"characteristic coefficients instead of the parameters "
                             f"({', '.join(offering)}; with {_flags(rest)})")
    for name in names:
        h.add_argument(f"--{name}", dest=f"coef_{name}", type=_coefficient, metavar="NUMBER",
                       help=f"coefficient {name} [SI], with the signs of the model's "
                            "from_coefficients")


def _models_epilog(models):
    """Each model's flags, for the end of a command's help."""
    lines = []
    for name in models:
        cls = MODELS[name]
        own = _coefficient_names(cls)
        alt = (f" (or {' '.join('--' + n for n in own)} "
               f"{' '.join('--' + n for n in _coefficient_parameters(cls))})" if own else "")
        lines.append(f"{name}: {' '.join('--' + n for n in cls.parameter_names())}{alt}")
    return "Parameters of each model: " + "; ".join(lines) + ". "


def build_parser():
    """The argparse parser of the ``crashctl`` command.

    The model choices and parameter flags come from the registry
    `crashctl.MODELS`, so every registered model is offered.

    Examples
    --------
    >>> args = build_parser().parse_args(["simulate", "kelvin", "--k", "400kN/m", "--c", "2e4",
    ...                                   "--m", "1500", "--v0", "15"])
    >>> args.model, args.param_k
    ('kelvin', '400kN/m')
    """
    from .fitting import DEFAULT_MODELS

    names = tuple(MODELS)
    convertible = _convertible()
    two_phase = (f"each also with {TWO_PHASE_SUFFIX} for a two-phase model (loading, then "
                 "elastic unloading)")
    parser = _Parser(prog="crashctl", allow_abbrev=False,
                     description="Lumped-parameter vehicle crash models as python-control "
                                 "systems: crash-test reports, model fits, simulations and the "
                                 "seed paper's results.",
                     epilog=_UNITS_HELP + " Errors print one line and exit with status 2.")
    parser.add_argument("--version", action="version", version=f"crashctl {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("report", allow_abbrev=False, epilog=_UNITS_HELP,
                       help="fit every model to a test and write a report folder",
                       description=f"Read a crash test, filter (CFC {CFC:g}) and integrate it, "
                                   "fit every model and write a report folder: summary.md, "
                                   "results.json and PNG figures. Progress goes to stderr; "
                                   "the report's path is printed on stdout.")
    f = _add_data_options(p, "*")
    f.add_argument("--models", type=_models_list, default=tuple(DEFAULT_MODELS), metavar="LIST",
                   help="comma-separated models to fit, any of " + ", ".join(names)
                        + f", {two_phase} (default: " + ",".join(DEFAULT_MODELS) + ")")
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
    f.add_argument("--model", type=_model_name, default=_DEFAULT_FIT_MODEL, metavar="MODEL",
                   help="model to fit: " + ", ".join(names) + f", {two_phase} "
                        f"(default {_DEFAULT_FIT_MODEL})")
    f.add_argument("--mass-split", type=float, metavar="RATIO",
                   help="a model with two masses only: the first mass's share of the total, "
                        "fitted when not given")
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
    f.add_argument("--model", type=_model_name, default=_DEFAULT_FIT_MODEL, metavar="MODEL",
                   help=f"model to fit (default {_DEFAULT_FIT_MODEL}; {TWO_PHASE_SUFFIX} for a "
                        "two-phase model)")
    p.add_argument("--out", default="results.csv", metavar="FILE",
                   help="CSV table to write (default results.csv)")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes (default one per core)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    # the fitting options reach the fit only when given (see _cmd_batch)
    p.set_defaults(handler=_cmd_batch, window=None, objective=None)

    p = sub.add_parser("simulate", allow_abbrev=False, epilog=_models_epilog(names) + _UNITS_HELP,
                       help="crash response of a model with given parameters",
                       description="Exact crash response of a model at impact speed --v0: "
                                   "poles, kinematics and metrics.")
    p.add_argument("model", type=_lti_model_name, metavar="MODEL", help=", ".join(names))
    _add_model_parameters(p, names)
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

    p = sub.add_parser("convert", allow_abbrev=False,
                       epilog=_models_epilog(convertible) + _UNITS_HELP,
                       help="a dynamically equivalent model (the same transfer function)",
                       description="Convert a model into its dynamically equivalent model of "
                                   "another structure (the same transfer function; for the "
                                   "paper's hybrids its eqs. (7)–(9)).")
    p.add_argument("model", choices=convertible, metavar="{" + ",".join(convertible) + "}",
                   help="the model given")
    _add_model_parameters(p, convertible)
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
    parser.commands = tuple(sub.choices)
    return parser


def _one_line(text):
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def main(argv=None, *, stdout=None, stderr=None):
    """Run the ``crashctl`` command; returns the exit status (0 ok, 2 error).

    A `crashctl.CrashctlError`, an `OSError` or a `ValueError` (a bad file,
    value or option) is printed as one line ``crashctl: error: ...`` and
    gives status 2; any other exception is a bug and propagates with its
    traceback.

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
        commands = parser.commands
        return fail(f"give a command: {', '.join(commands[:-1])} or {commands[-1]} "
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
    # Much of the library still raises a plain ValueError for a bad value; a TypeError,
    # RuntimeError or any other exception is a bug and keeps its traceback.
    except (CrashctlError, OSError, ValueError) as exc:
        if debug:
            raise
        if isinstance(exc, OSError) and not isinstance(exc, CrashDataError) and exc.filename:
            return fail(f"{exc.filename}: {exc.strerror or exc}")
        return fail(exc)
    except KeyboardInterrupt:
        print("crashctl: interrupted", file=err)
        return 130
