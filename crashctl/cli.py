"""The ``crashctl`` command: crash-test reports, fits, simulations and the seed paper.

Subcommands (``crashctl SUBCOMMAND --help`` for each):

``report [FILE ...]``
    Read a test, filter and integrate it, fit every model and write a
    report folder (summary.md, results.json, PNG figures) with the pulse
    severity of the test and each model, the force–deflection curves (and
    the barrier force's momentum and energy balance when the test has its
    load cells or ``--barrier FILE`` is given) and, for a test with chest
    channels, each occupant's fitted restraint; for a
    car-to-car test (two vehicles with pulses, or ``--partner FILE``) the
    report of the two vehicles' relative motion, without fits.
``fit [FILE] --model NAME``
    Fit one model; print its parameters, statistics and metrics (``--json``).
``batch FOLDER ... --model NAME``
    Fit one model to every test in folders (or listed in a manifest), in
    parallel, into a CSV table.
``simulate MODEL --PARAMETER VALUE ... --v0 ...``
    Kinematics and metrics of a model with given parameters (each model
    takes its own, ``crashctl simulate --help`` lists them; a two-phase
    model ``NAME+unloading`` also ``--k_u`` and/or ``--x_p``) or, for a
    model that offers them, characteristic coefficients; or of a fitted
    model, ``--from results.json``.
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

Units are explicit: speeds and masses always take a unit (``57.09kmh``,
``15.86m/s``, ``35mph``; ``1719kg``, ``1.719t``, ``3790lb``), and so do
times (``--window 0,150ms``, ``--duration 200ms``); a bare number there is
an error that names the units. Stiffnesses are N/m (``kN/m`` allowed) and
damping N·s/m (``Ns/m``, ``kNs/m``) without a unit.

Outputs are written whole or not at all (`crashctl.io.atomic`). An output
file that exists is replaced only with ``--force``, an input never; a report
replaces an earlier crashctl report, and goes into any other folder only
with ``--force`` (keeping the files there).

Errors a user can act on (a missing file, a wrong format, an impossible
parameter, an unknown option) print one line ``crashctl: error: ...`` on
stderr and exit with status 2. Anything else is a bug and shows its traceback.

Building the parser and ``crashctl --help`` import none of the numerical
modules (python-control, SciPy, matplotlib, numba, the models): each
command's options are added when that command is parsed, and each command
imports what it needs when it runs.
"""

import argparse
import contextlib
import inspect
import json
import math
import os
import re
import shlex
import sys
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .defaults import CFC, MAX_SAMPLES, RESPONSE_SAMPLES
from .errors import CrashctlError, CrashDataError
from .units import parse_quantity, to_kmh

__all__ = ["main", "build_parser", "read_test", "prepare_test"]

#: default model of ``fit`` and ``batch``
_DEFAULT_FIT_MODEL = "hybrid1"
#: the SAE J211-1 channel frequency classes
_CFC_CLASSES = (60, 180, 600, 1000)
#: seconds numba takes to compile one of the fit's entry kernels with its callees, roughly
#: (for the notice; the three took 15-17 s together on a 2-core machine)
_COMPILE_SECONDS_PER_KERNEL = 5.0


def __getattr__(name):
    # the readers are the command's, but importing them costs what --help must not
    if name in ("read_test", "prepare_test"):
        from . import io

        return getattr(io, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _UsageError(Exception):
    """A command-line usage error (reported like argparse's, on one line)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but an error is one line ``crashctl: error: ...`` (exit status 2).

    A command's parser may add its arguments only when it is used
    (`populate`), so that building the whole parser stays cheap.
    """

    def __init__(self, *args, populate=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._populate = populate

    def populate(self):
        """Add the arguments of this command now, once."""
        if self._populate is not None:
            populate, self._populate = self._populate, None
            populate(self)
        return self

    def error(self, message):
        raise _UsageError(message)


class _Commands(argparse._SubParsersAction):
    """Subcommands whose arguments are added when the command is chosen."""

    def __call__(self, parser, namespace, values, option_string=None):
        chosen = self._name_parser_map.get(values[0])
        if chosen is not None:
            chosen.populate()
        super().__call__(parser, namespace, values, option_string)


# ---------------------------------------------------------------------------
# argument types (units are explicit)

def _quantity(quantity, positive=True):
    def parse(text):
        try:
            value = parse_quantity(text, quantity)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if positive and not value > 0:
            raise argparse.ArgumentTypeError(f"a {quantity} must be positive, got {text!r}")
        return value
    parse.__name__ = quantity
    return parse


_speed = _quantity("speed")
_mass = _quantity("mass")
_duration = _quantity("time")


def _coefficient(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _cfc(text):
    if str(text).strip().lower() in ("none", "off"):
        return None
    try:
        value = float(text)
    except ValueError:
        value = None
    if value not in _CFC_CLASSES:
        raise argparse.ArgumentTypeError(
            f"a CFC class is one of the SAE J211 classes "
            f"{', '.join(str(c) for c in _CFC_CLASSES)}, or 'none' not to filter; got {text!r}")
    return float(value)


def _count(what, minimum):
    """An argparse type: a whole number of `what`, at least `minimum`."""
    def parse(text):
        try:
            n = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"a number of {what} is a whole number (at least "
                                             f"{minimum}), got {text!r}") from None
        if n < minimum:
            raise argparse.ArgumentTypeError(f"a number of {what} must be at least {minimum}, "
                                             f"got {text!r}")
        return n
    parse.__name__ = what
    return parse


_samples = _count("samples", 3)
_workers = _count("worker processes", 1)


_NUMBER = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _window(text):
    text = str(text).strip()
    if text in ("end", "separation", "tm"):
        return text
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"a window is 'end', 'separation', 'tm' or START,STOP "
                                         f"with a unit (0,150ms or 0.01s,0.15s), got {text!r}")
    start, stop = parts
    try:
        stop_s = parse_quantity(stop, "time")
        number = _NUMBER.match(stop)
        # a bare START takes the unit of STOP: 0,150ms is 0 to 150 ms
        start_s = parse_quantity(start, "time", stop[number.end():].strip() if number else None)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"window {text!r}: {exc}") from None
    if not 0 <= start_s < stop_s:
        raise argparse.ArgumentTypeError(f"a window needs 0 <= START < STOP, got {text!r}")
    return (start_s, stop_s)


def _model_name(text):
    from .models.registry import spec_name

    try:
        return spec_name(str(text).strip())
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


def _channel_type(text):
    from .batch import parse_channel

    try:
        return parse_channel(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


# ---------------------------------------------------------------------------
# what the registered models take

def _parameter_flags(models):
    """The parameters of the given models: name -> [(model name, Parameter)].

    In the order of the roles (stiffnesses, dampers, masses, others), each
    role's names in the order the registry first declares them; `models`
    maps names to classes or two-phase templates.
    """
    from .models import ROLES

    flags = {}
    for model, cls in models.items():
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


def _with_coefficients(models):
    """Those of `models` (name -> class) offering ``from_coefficients``: name -> coefficients."""
    return {name: _coefficient_names(cls) for name, cls in models.items()
            if _coefficient_names(cls)}


def _convertible():
    """Registered models that state dynamically equivalent forms of themselves."""
    from .models import MODELS, CrashModel

    return tuple(name for name, cls in MODELS.items()
                 if cls.equivalents is not CrashModel.equivalents)


def _simulated():
    """Every model ``simulate`` takes: name -> class, then name+unloading -> two-phase template."""
    from .models import MODELS
    from .models.registry import TWO_PHASE_SUFFIX, resolve

    models = dict(MODELS.items())
    models.update({f"{name}{TWO_PHASE_SUFFIX}": resolve(f"{name}{TWO_PHASE_SUFFIX}")
                   for name in MODELS})
    return models


def _unloading_specs(template):
    """The parameters a two-phase template adds to its loading law's."""
    own = set(template.loading.parameter_names())
    return tuple(s for s in template.parameter_specs() if s.name not in own)


def _flags(names):
    return ", ".join(f"--{n}" for n in names)


#: units of parameters with role 'other' that have a quantity, -> that quantity
_OTHER_QUANTITIES = {"m": "length", "s": "time"}


def _parameter_value(spec, text):
    """A parameter's value [SI] from its flag's text, read in the unit of its role.

    Masses need a unit; stiffnesses, dampers and lengths are in their SI
    unit without one.
    """
    name = f"--{spec.name}"
    try:
        if spec.role == "mass":
            value = parse_quantity(text, "mass")
        elif spec.role != "other":
            # the role's quantity, its SI unit as the default ('N·s/m' spelled as typed)
            value = parse_quantity(text, spec.role, spec.unit.replace("·", "*"))
        elif spec.unit in _OTHER_QUANTITIES:
            value = parse_quantity(text, _OTHER_QUANTITIES[spec.unit], spec.unit)
        else:
            try:
                value = float(text)
            except ValueError:
                raise ValueError(f"expected a number [{spec.unit or 'SI'}], got {text!r}") from None
    except ValueError as exc:
        raise ValueError(f"argument {name}: {exc}") from None
    if spec.role == "other":
        if spec.lower >= 0 and value < spec.lower:
            raise ValueError(f"argument {name}: must not be negative, got {text!r}")
    elif not value > 0:
        raise ValueError(f"argument {name}: a {spec.role} must be positive, got {text!r}")
    return value


def _given(args, prefix):
    """The flags of one kind the user gave: name -> value, in the parser's order."""
    return {key[len(prefix):]: value for key, value in vars(args).items()
            if key.startswith(prefix) and value is not None}


def _build_law(cls, params, coefs, what, shown=None):
    """A linear model of class `cls` from its parameter flags or, if it offers them, coefficients."""
    from .models import MODELS

    shown = shown or cls.name
    specs = {spec.name: spec for spec in cls.parameter_specs()}
    wanted = cls.parameter_names()
    flags = _flags(wanted)
    own = _coefficient_names(cls)
    if coefs:
        offering = _with_coefficients(MODELS)
        every = "/".join(f"--{n}" for n in dict.fromkeys(n for c in offering.values() for n in c))
        if not own or set(coefs) - set(own):
            raise ValueError(f"{what} {shown}: {every} are characteristic coefficients of "
                             f"the models that have them only ({', '.join(offering)}); "
                             f"give {flags}")
        rest = _coefficient_parameters(cls)
        missing = [f"--{n}" for n in own if n not in coefs]
        absent = [f"--{n}" for n in rest if n not in params]
        extra = [f"--{n}" for n in params if n not in rest]
        if missing or absent or extra:
            needs = ", ".join(f"--{n}" for n in own) + "".join(f" and --{n}" for n in rest)
            raise ValueError(f"{what} {shown} from coefficients needs {needs}"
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
        raise ValueError(f"{what} {shown} takes {flags}{alt}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; {', '.join(extra)} {'is' if len(extra) == 1 else 'are'} not "
                            f"a parameter of {shown}" if extra else ""))
    return cls(**{n: _parameter_value(specs[n], params[n]) for n in wanted})


def _build_model(name, args, what):
    """The model `name` (a two-phase one too) from its flags."""
    from .models import TwoPhase
    from .models.registry import resolve

    spec = resolve(name)
    params = _given(args, "param_")
    coefs = _given(args, "coef_")
    if not isinstance(spec, TwoPhase):
        return _build_law(spec, params, coefs, what)
    extra = {s.name: s for s in _unloading_specs(spec)}
    unloading = {n: params.pop(n) for n in list(params) if n in extra}
    if not unloading:
        raise ValueError(f"{what} {spec.name}: the unloading law needs "
                         f"{' and/or '.join('--' + n for n in extra)} (one left out follows "
                         f"from force continuity at the maximum crush), besides the "
                         f"{spec.loading.name} flags {_flags(spec.loading.parameter_names())}")
    law = _build_law(spec.loading, params, coefs, what, shown=spec.name)
    return TwoPhase(law, **{n: _parameter_value(extra[n], t) for n, t in unloading.items()})


def _model_from_parameters(name, parameters, where):
    """A model (a two-phase one too) from a results file's name and parameters [SI]."""
    from .models import TwoPhase
    from .models.registry import resolve

    try:
        spec = resolve(name)
    except ValueError as exc:
        raise CrashDataError(f"model {name!r}: {exc}", where) from None
    law = spec.loading if isinstance(spec, TwoPhase) else spec
    missing = [n for n in law.parameter_names() if parameters.get(n) is None]
    if missing:
        raise CrashDataError(f"model {name} has no {', '.join(missing)} in its parameters", where)
    model = law(**{n: float(parameters[n]) for n in law.parameter_names()})
    if isinstance(spec, TwoPhase):
        unloading = {s.name: parameters.get(s.name) for s in _unloading_specs(spec)}
        model = TwoPhase(model, **{k: None if v is None else float(v) for k, v in unloading.items()})
    return model


def _from_results(path, name):
    """The model `name` (default: the file's best or only one) and the test's v0 from a results file.

    Reads the JSON of ``crashctl fit --json`` or a report's ``results.json``.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CrashDataError("no such file", path) from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise CrashDataError(f"is not a JSON file of crashctl results ({exc})", path) from None
    if not isinstance(data, dict):
        raise CrashDataError("is not a JSON file of crashctl results", path)
    if "tests" in data and "models" not in data:
        raise CrashDataError("is the index of several reports; give the results.json of one "
                             "of them (in its subfolder)", path)
    if isinstance(data.get("models"), dict):
        entries, best = data["models"], data.get("best")
    elif "model" in data and isinstance(data.get("parameters"), dict):
        entries, best = {data["model"]: data}, data["model"]
    else:
        raise CrashDataError("holds no fitted model (expected the output of 'crashctl fit "
                             "--json' or a report's results.json)", path)
    if name is None:
        name = best if best in entries else next(iter(entries))
    elif name not in entries:
        raise CrashDataError(f"holds no fit of {name}; it has {', '.join(entries)}", path)
    entry = entries[name]
    model = _model_from_parameters(entry.get("model", name), entry.get("parameters") or {}, path)
    test = data.get("test") or entry.get("test") or {}
    return model, test.get("v0")


def _measured_text(model):
    """'(m2, the passenger compartment, ...)' for a model whose response refers to one mass."""
    if getattr(model, "measured", None) is None:
        return ""
    spec = {s.name: s for s in model.parameter_specs()}[model.measured]
    return f" ({model.measured}, {spec.description})" if spec.description else f" ({model.measured})"


def _other_masses(model):
    """The masses a crash response does not refer to, with their outputs.

    ``[(mass name, (crush, velocity, acceleration output names))]``: a
    model's extra outputs are the crush, velocity and acceleration of each
    of its other masses, in the order the masses are declared.
    """
    if getattr(model, "measured", None) is None:
        return []
    others = [n for n in model.parameters_with_role("mass") if n != model.measured]
    outputs = tuple(model.extra_outputs)
    if len(outputs) < 3 * len(others):
        return []
    return [(n, outputs[3 * i:3 * i + 3]) for i, n in enumerate(others)]


def _other_mass_metrics(model, response):
    from .metrics import crash_metrics

    out = {}
    for mass, (x, v, a) in _other_masses(model):
        out[mass] = crash_metrics(response.time, response.output(x), response.output(v),
                                  response.output(a), v0=response.v0, mass=getattr(model, mass))
    return out


# ---------------------------------------------------------------------------
# the compiled kernels

def _kernels_to_compile():
    """How many of the kernels a fit compiles have neither code in this process nor a cache entry."""
    try:
        from . import _kernels
    except ImportError:
        return 0
    return _kernels.uncompiled()


def _announce_compiling(args, err):
    """One line on stderr before a command that will compile the kernels first (not with --quiet)."""
    if getattr(args, "quiet", False):
        return
    cold = _kernels_to_compile()
    if cold:
        seconds = max(5, 5 * round(cold * _COMPILE_SECONDS_PER_KERNEL / 5))
        print(f"crashctl: compiling the numerical kernels once after installing "
              f"(about {seconds} s)...", file=err, flush=True)


# ---------------------------------------------------------------------------
# reading a test

def _describe(pulse):
    return (f"{pulse.channel.label}: {len(pulse)} samples at {pulse.sampling_rate:g} Hz, "
            f"{pulse.time[0] * 1e3:.4g}…{pulse.time[-1] * 1e3:.4g} ms"
            + ("" if pulse.v0 is None else f", v0 = {to_kmh(pulse.v0):.4g} km/h")
            + ("" if pulse.mass is None else f", mass {pulse.mass:g} kg"))


def _read_options(args):
    """The options of `crashctl.io.read_test` the flags give."""
    column = args.time_column
    column = int(column) if str(column).isdigit() else column
    channel = args.channel
    chosen = channel if isinstance(channel, list) else [channel]
    if channel is not None and any(str(c).lower() == str(column).lower() for c in chosen):
        raise ValueError(f"--channel {args.channel}: is the time column (--time-column "
                         f"{args.time_column}); give the acceleration channel")
    return dict(channel=channel, average=args.average, unit=args.unit, time_unit=args.time_unit,
                time_column=column)


def _load(args, path, progress):
    from .io import BUILTIN, prepare_test, read_test

    pulse, source = read_test(BUILTIN if path is None else path, **_read_options(args))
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
    from .metrics import METRICS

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

    if getattr(model, "coefficients", None) is None:
        return None
    values = ", ".join(f"{n} = {c:.6g}" for n, c in zip("tuvwxyz", model.coefficients))
    text = polynomial_text(model)
    return f"{prefix} {text}: {values}" if text else f"characteristic coefficients: {values}"


def _savefig(fig, path):
    """Save a figure to `path` whole or not at all, and close it."""
    import matplotlib.pyplot as plt

    from .io import atomic

    try:
        return atomic.savefig(fig, path, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)


def _same_path(a, b):
    """Whether two paths name the same file or folder (that need not exist)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def _check_output(path, option, *, figure=False, force=False, inputs=()):
    """Fail early (before any work) on an output file that cannot or may not be written.

    An input is never an output; a file that exists is replaced only with
    `force` (``--force``).
    """
    path = Path(path)
    for source in inputs:
        if source is not None and _same_path(path, source):
            raise ValueError(f"{option} {path}: is an input of this command; write the output "
                             "to another file")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{option} {path}: the folder {parent} does not exist")
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; give a file name")
    if (path.exists() or path.is_symlink()) and not force:
        raise ValueError(f"{option} {path}: exists; add --force to replace it")
    if figure:
        from matplotlib.figure import Figure

        supported = Figure().canvas.get_supported_filetypes()
        fmt = path.suffix.lstrip(".").lower()
        if fmt not in supported:
            raise ValueError(f"{option} {path}: unknown figure format {path.suffix or '(none)'!r}; "
                             f"use one of {', '.join('.' + f for f in sorted(supported))}")


def _distinct_outputs(*named):
    """No two outputs of one command name the same file."""
    given = [(option, path) for option, path in named if path]
    for i, (option, path) in enumerate(given):
        for other, second in given[i + 1:]:
            if _same_path(path, second):
                raise ValueError(f"{option} and {other} name the same file {path}; give two")


def _use_agg():
    """Draw without a display: the command only writes files."""
    if "matplotlib.pyplot" not in sys.modules:
        import matplotlib

        matplotlib.use("Agg")


# ---------------------------------------------------------------------------
# subcommands

def _cmd_report(args, out, err, progress, argv):
    from . import datasets, report
    from .io import BUILTIN

    paths = args.files or [None]
    target = Path(args.out).resolve()
    from .io.crashtest import vehicles_of

    # an NHTSA test's vehicles, read once (a .zip is unpacked for them)
    listed = [vehicles_of(path) for path in paths]
    pair = _car_to_car_kind(args, paths, listed)
    if pair is not None and (args.barrier is not None or args.no_occupants):
        raise ValueError(f"{'--barrier' if args.barrier is not None else '--no-occupants'}: is "
                         "for a barrier test; a car-to-car report has no barrier force and "
                         "fits no occupant")
    if args.barrier is not None and len(paths) > 1:
        raise ValueError(f"--barrier {args.barrier}: is the force record of one test; give one "
                         f"FILE, not {len(paths)}")
    for path in paths + ([args.partner] if args.partner else []) + (
            [args.barrier] if args.barrier else []):
        source = datasets.path() if path in (None, BUILTIN) else Path(path)
        if _same_path(target, source) or source.resolve().is_relative_to(target):
            raise ValueError(f"--out {args.out}: is (or holds) the input {source}; a report never "
                             "replaces its test, choose another output folder")
    try:
        report.check_target(args.out, force=args.force)
    except report.ReportError as exc:
        if args.force or "force" not in str(exc):
            raise
        raise report.ReportError(f"{exc} with --force") from None
    if pair is not None:
        return _cmd_car_to_car(args, out, progress, argv, paths[0], pair, listed[0])
    for path, vehicles in zip(paths, listed):
        for warning in _one_vehicle_of_two(path, vehicles):
            print(f"crashctl: warning: {warning}", file=err, flush=True)
    _announce_compiling(args, err)
    # Reading, preparing and fitting take about a second; their progress lines are held
    # back until they succeed, so that a wrong file or parameter is reported on one line.
    held = []
    tests = [_load(args, path, held.append) for path in paths]
    found = [report.find_channels(pulse, barrier=args.barrier is None,
                                  occupants=not args.no_occupants) for pulse, _ in tests]
    if args.barrier is not None:
        found[0].barrier, found[0].barrier_source = _barrier(args, tests[0][0], held.append)
        found[0].barrier_reason = None
    else:
        for path, channels in zip(paths, found):
            # the shipped table of test 8545 carries its summed barrier force as a column
            if str(path).lower() == "builtin:camry-8545":
                channels.barrier = datasets.camry_8545_barrier_force()
                channels.barrier_source = channels.barrier.source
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
        folder = report.write_report(pulse, args.out, source=source, comparison=comparison,
                                     force=args.force, channels=found[0], **options)
    else:
        folder = report.write_reports([(p, s, c) for (p, s), c in zip(tests, fits)], args.out,
                                      force=args.force, speed_model=args.speed_model,
                                      speed_laws=args.speed_law, channels=found, **options)
    print(str(Path(folder).resolve()), file=out)
    return 0


def _barrier(args, pulse, progress):
    """The barrier force of ``--barrier FILE``, prepared like the pulse, and its source.

    A record that does not cover the crash is an error here, before any work: the
    user asked for the check it makes.
    """
    from .forces import force_deflection, read_barrier_force

    force = read_barrier_force(args.barrier).prepare(pulse.channel.filter_class)
    force_deflection(pulse.integrate(), force, prepare=False)
    progress(f"read barrier force {args.barrier} — {len(force.channels)} "
             f"channel{'s' if len(force.channels) > 1 else ''}, peak "
             f"{force.peak_force / 1e3:.4g} kN at {force.time_of_peak_force * 1e3:.4g} ms")
    return force, str(args.barrier)


_PARTNER_OPTIONS = ("partner_channel", "partner_v0", "partner_mass")


def _one_vehicle_of_two(path, vehicles):
    """A warning for a test of two `vehicles` of which one pulse is on disk (a barrier report)."""
    if vehicles is None or len(vehicles) < 2:
        return []
    with_pulse = [n for n, v in vehicles.items() if v["pulse"]]
    if len(with_pulse) != 1:
        return []
    return [f"{path}: lists {len(vehicles)} vehicles, but only vehicle {with_pulse[0]}'s pulse is "
            "on disk: reported as a barrier test of that vehicle, whose crush is then its "
            "travel toward a partner that gives way; for a car-to-car report give the other "
            "vehicle's test with --partner FILE"]


def _car_to_car_kind(args, paths, vehicles):
    """'ev5' (an NHTSA test of two vehicles with pulses), 'partner' (--partner) or None.

    `vehicles` holds `crashctl.io.crashtest.vehicles_of` of each path.
    """
    given = [f"--{name.replace('_', '-')}" for name in _PARTNER_OPTIONS
             if getattr(args, name) is not None]
    if args.partner is not None:
        if len(paths) != 1:
            raise ValueError(f"--partner {args.partner}: a car-to-car report is of one test; "
                             f"give one FILE (the other vehicle), not {len(paths)}")
        if paths[0] is None or str(paths[0]).lower().startswith("builtin"):
            raise ValueError(f"--partner {args.partner}: give the other vehicle's test as FILE; "
                             "the built-in test is a barrier test")
        listed = vehicles[0]
        if listed is not None and sum(v["pulse"] for v in listed.values()) >= 2:
            raise ValueError(f"--partner {args.partner}: {paths[0]} is a test of two vehicles "
                             "with both pulses already; leave out --partner")
        kind = "partner"
    else:
        kind = None
        for path, listed in zip(paths, vehicles):
            if listed is None or sum(v["pulse"] for v in listed.values()) < 2:
                continue
            if len(paths) > 1:
                raise ValueError(f"{path}: is a car-to-car test (two vehicles with pulses); "
                                 "report it alone, not with other tests")
            kind = "ev5"
    if kind is None and given:
        raise ValueError(f"{given[0]}: is for a car-to-car test (an NHTSA test of two "
                         "vehicles with pulses, or --partner FILE)")
    if kind is not None:
        from .fitting import DEFAULT_MODELS

        fitting = [("--models", args.models != tuple(DEFAULT_MODELS)),
                   ("--window", args.window != "end"), ("--objective", args.objective != "crush"),
                   ("--speed-model", args.speed_model is not None),
                   ("--speed-law", args.speed_law != "auto")]
        for option, set_ in fitting:
            if set_:
                raise ValueError(f"{option}: no model is fitted in a car-to-car report (the "
                                 "report of the relative motion of the two measured vehicles)")
    return kind


def _car_to_car_vehicle(pulse, speed, mass, args, progress, *, what, speed_flag, mass_flag):
    """A vehicle's pulse prepared for a car-to-car report, with its speed (>= 0) and mass."""
    from .io import prepare_test

    if speed is None:
        raise ValueError(f"{what}: no impact speed in the file; give {speed_flag} (its speed "
                         "toward the other vehicle, e.g. 40kmh; 0kmh for a vehicle at rest)")
    if mass is None:
        raise ValueError(f"{what}: no test mass in the file; give {mass_flag} (e.g. 1500kg)")
    # the pulse carries a positive speed only; a vehicle at rest is prepared with a
    # stand-in, which none of the steps (sign, bias, filter, trim) depends on
    prepared = prepare_test(pulse, v0=speed if speed > 0 else 1.0, mass=mass, sign=args.sign,
                            cfc=args.cfc, progress=lambda m: progress(f"{what}: {m}"))
    return prepared, speed, mass


def _cmd_car_to_car(args, out, progress, argv, path, kind, vehicles):
    from . import report
    from .io import read_test

    held = []
    options = _read_options(args)
    if kind == "ev5":
        numbers = [n for n, v in vehicles.items() if v["pulse"]]
        if len(numbers) != 2:
            raise ValueError(f"{path}: lists {len(numbers)} vehicles with pulses "
                             f"({', '.join(map(str, numbers))}); a car-to-car report takes two")
        pulses = []
        for number, channel in zip(numbers, (args.channel, args.partner_channel)):
            pulse, _ = read_test(path, channel=channel, average=args.average, unit=args.unit,
                                 vehicle=number)
            held.append(f"read {path}, vehicle {number} — {_describe(pulse)}")
            # a speed of 0 recorded for a vehicle is a vehicle at rest, which a pulse
            # (whose speed is positive) cannot carry
            recorded = vehicles[number]["speed"]
            pulses.append((pulse, pulse.v0 if pulse.v0 is not None else recorded))
        labels = tuple(f"vehicle {n}" for n in numbers)
        sources = (f"{path}, vehicle {numbers[0]}", f"{path}, vehicle {numbers[1]}")
        what = labels
    else:
        pulse_a, source_a = read_test(path, **options)
        held.append(f"read {source_a} — {_describe(pulse_a)}")
        pulse_b, source_b = read_test(args.partner, **dict(options, channel=args.partner_channel))
        held.append(f"read {source_b} (partner) — {_describe(pulse_b)}")
        pulses = [(pulse_a, pulse_a.v0), (pulse_b, pulse_b.v0)]
        labels = ("vehicle", "partner")
        sources = (source_a, source_b)
        what = (str(path), f"--partner {args.partner}")
    prepared = []
    for (pulse, speed), v0, mass, name, flags in zip(
            pulses, (args.v0, args.partner_v0), (args.mass, args.partner_mass), what,
            (("--v0", "--mass"), ("--partner-v0", "--partner-mass"))):
        prepared.append(_car_to_car_vehicle(
            pulse, speed if v0 is None else v0, pulse.mass if mass is None else mass, args,
            held.append, what=name, speed_flag=flags[0], mass_flag=flags[1]))
    (pa, va, ma), (pb, vb, mb) = prepared
    test = report.CarToCar(pa, pb, v_a=va, v_b=vb, mass_a=ma, mass_b=mb, labels=labels,
                           sources=sources)
    for message in held:
        progress(message)
    progress(f"car-to-car test: closing speed {to_kmh(test.closing_speed):.4g} km/h, common "
             f"velocity at {test.time_of_common_velocity * 1e3:.4g} ms, e = "
             f"{test.restitution:.3g}, ΔV {to_kmh(test.a.delta_v):.4g} and "
             f"{to_kmh(test.b.delta_v):.4g} km/h; no models fitted")
    _use_agg()
    processing = {"cfc": "none" if args.cfc is None else args.cfc, "sign": args.sign}
    folder = report.write_car_to_car_report(test, args.out, command="crashctl " + shlex.join(argv),
                                            options=processing, figures=not args.no_figures,
                                            progress=progress, force=args.force)
    print(str(Path(folder).resolve()), file=out)
    return 0


def _fit_dict(result, pulse, source):
    from .metrics import COMPARED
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


def _per_test(values, n, option):
    """`values` of a repeatable option, one per test: none, one for all, or one each."""
    if not values:
        return [None] * n
    if len(values) == 1:
        return list(values) * n
    if len(values) != n:
        raise ValueError(f"{option} is given {len(values)} times for {n} tests; give it once "
                         "(for every test) or once per test, in their order")
    return list(values)


def _load_tests(args, progress):
    """The tests of ``fit``: (pulse, source, label) of each FILE and manifest row."""
    from . import batch
    from .io import prepare_test, read_test

    files = list(args.files) or ([] if args.manifest else [None])
    v0s, masses = _per_test(args.v0, len(files), "--v0"), _per_test(args.mass, len(files), "--mass")
    rows = [(f, None, v, m) for f, v, m in zip(files, v0s, masses)]
    if args.manifest:
        if len(args.v0 or ()) > 1 or len(args.mass or ()) > 1:
            raise ValueError("with --manifest, each test's speed and mass are the manifest's; "
                             "give --v0/--mass at most once (for the FILEs)")
        rows += [(t.path, t.channel, t.v0, t.mass) for t in batch.read_manifest(args.manifest)]
    tests = []
    options = _read_options(args)
    for path, channel, v0, mass in rows:
        read = dict(options, channel=channel) if channel is not None else options
        pulse, source = read_test(BUILTIN_PATH if path is None else path, **read)
        progress(f"read {source} — {_describe(pulse)}")
        pulse = prepare_test(pulse, v0=v0, mass=mass, sign=args.sign, cfc=args.cfc,
                             progress=progress)
        label = pulse.channel.test or Path(str(path or "builtin")).stem
        tests.append((pulse, source, str(label)))
    labels = [t[2] for t in tests]
    if len(set(labels)) < len(labels):
        # two tests with one name (two channels of a test, say) are told apart by their order
        tests = [(p, s, f"{label}#{i + 1}") for i, (p, s, label) in enumerate(tests)]
    return tests


BUILTIN_PATH = "builtin"


def _cmd_fit_speeds(args, out, err, progress):
    from .fitting.speeds import fit_speeds

    if args.save:
        raise ValueError("--save writes the model of one test; across speeds the model depends "
                         "on the impact speed (fit one test to save its model)")
    if args.window != "end" or args.objective != "crush":
        from .models import TwoPhase
        from .models.registry import resolve

        if isinstance(resolve(args.model), TwoPhase):
            raise ValueError(f"{args.model} is fitted stage by stage with its own windows and "
                             "objectives; give no --window or --objective")
    _announce_compiling(args, err)
    tests = _load_tests(args, progress if args.verbose else (lambda msg: None))
    laws = "auto" if args.speed_law is None else args.speed_law
    options = {} if "+" in args.model else dict(window=args.window, objective=args.objective)
    fit = fit_speeds(args.model, [p for p, _, _ in tests], laws, labels=[t[2] for t in tests],
                     mass_split=args.mass_split, prepare=False, **options)
    predictions = [fit.predict(v) for v in (args.predict or ())]
    if args.json:
        from .report import speeds_dict

        d = speeds_dict(fit, predictions)
        for row, (_, source, _) in zip(d["tests"], sorted(tests, key=lambda t: t[0].v0)):
            row["source"] = source
        print(_json(d), file=out)
        return 0
    for pulse, source, label in tests:
        print(f"test {label}: {source} — {_describe(pulse)}", file=out)
    print(fit.report(), file=out)
    for p in predictions:
        print("", file=out)
        print("prediction: " + p.report(), file=out)
    return 0


def _cmd_fit(args, out, err, progress, argv):
    from .fitting import fit

    several = len(args.files) > 1 or args.manifest
    if several or args.speed_law is not None or args.predict:
        return _cmd_fit_speeds(args, out, err, progress)
    args.file = args.files[0] if args.files else None
    args.v0 = _per_test(args.v0, 1, "--v0")[0]
    args.mass = _per_test(args.mass, 1, "--mass")[0]
    _announce_compiling(args, err)
    pulse, source = _load(args, args.file, progress if args.verbose else (lambda msg: None))
    if args.save:
        _check_output(args.save, "--save", force=args.force, inputs=[args.file])
    result = fit(args.model, pulse, window=args.window, objective=args.objective,
                 mass_split=args.mass_split)
    if args.save:
        from .io.atomic import write_text

        write_text(args.save, result.model.to_json() + "\n")
        progress(f"saved the fitted model to {args.save}")
    if args.json:
        print(_json(_fit_dict(result, pulse, source)), file=out)
    else:
        print(f"test: {source} — {_describe(pulse)}", file=out)
        print(result.report(), file=out)
    return 0


def _cmd_batch(args, out, err, progress, argv):
    from . import batch

    if not args.paths and not args.manifest:
        raise ValueError("give the folders or files of the tests to fit, or --manifest FILE")
    missing = [f for f in args.paths if not os.path.exists(f)]
    if missing:
        raise FileNotFoundError(f"no such file or folder: {missing[0]}")
    tests = batch.find_tests(args.paths)
    if args.manifest:
        tests += batch.read_manifest(args.manifest)
    inputs = [t.path if isinstance(t, batch.BatchTest) else t for t in tests]
    inputs = [p for p in inputs if isinstance(p, (str, os.PathLike)) and os.path.isfile(p)]
    inputs += [args.manifest] if args.manifest else []
    _check_output(args.out, "--out", force=args.force, inputs=inputs)
    if args.json:
        _check_output(args.json, "--json", force=args.force, inputs=inputs)
        _distinct_outputs(("--out", args.out), ("--json", args.json))
    if not tests:
        raise ValueError(f"no crash tests found in {', '.join(args.paths)}")
    workers, cpus = args.workers, batch.cpu_count()
    if workers is not None and workers > cpus:
        print(f"crashctl: --workers {workers} is more than the {cpus} CPUs here; using {cpus}",
              file=err, flush=True)
        workers = cpus
    prepare_options = dict(v0=args.v0, mass=args.mass, sign=args.sign, cfc=args.cfc)
    # only the fitting options the user chose: a two-phase fit chooses its own and
    # accepts none, every other fit has the same defaults
    options = {k: getattr(args, k) for k in ("window", "objective") if getattr(args, k) is not None}
    _announce_compiling(args, err)
    try:
        result = batch.fit_many(tests, model=args.model, workers=workers,
                                progress=not args.quiet, read_options=_read_options(args),
                                prepare_options=prepare_options, **options)
        interrupted = False
    except batch.BatchInterrupted as stop:
        result, interrupted = stop.result, True
    # the targets were checked (absent, or --force) before the batch began
    path = result.to_csv(args.out, force=True)
    if args.json:
        result.to_json(args.json, force=True)
    rows = result.rows
    fitted = sum(r["status"] == "ok" for r in rows)
    if interrupted:
        tried = sum(r["status"] != "interrupted" for r in rows)
        print(f"crashctl: interrupted after {tried} of {len(rows)} tests ({fitted} fitted); "
              f"the table {path} holds the finished rows, the others are marked interrupted",
              file=err, flush=True)
        return 130
    failed = result.failures
    for row in failed:
        print(f"crashctl: failed: {row['test']}: {row['error']}", file=err)
    if not fitted:
        print(f"crashctl: error: none of the {len(rows)} tests could be fitted; the table {path} "
              "says why for each", file=err)
        return 2
    print(f"fitted {args.model} to {fitted} of {len(rows)} tests"
          + (f" ({len(failed)} failed, see the 'error' column)" if failed else "")
          + f"; table: {path}", file=out)
    return 1 if failed else 0


def _others(model):
    """The dynamically equivalent forms of a linear model other than itself, in registry order."""
    from .models import CrashModel
    from .report import equivalents

    if not isinstance(model, CrashModel):
        return []
    return [m for name, m in equivalents(model).items() if name != model.name]


def _poles(model):
    return [[p.real, p.imag] for p in model.poles()]


def _simulate_dict(model, response):
    from .models import CrashModel

    linear = isinstance(model, CrashModel)
    coefficients = getattr(model, "coefficients", None)
    d = {"model": model.name, "parameters": dict(model.parameters),
         "coefficients": None if coefficients is None else list(coefficients),
         "v0": response.v0, "v0_kmh": to_kmh(response.v0),
         "poles": _poles(model) if linear else None,
         "pole_case": model.pole_case if linear else None,
         "metrics": response.metrics.as_dict(),
         "time": {"start": float(response.time[0]), "stop": float(response.time[-1]),
                  "samples": int(response.time.size)}}
    if not linear:
        law, switch = model.loading, response.switch
        d["parameters"].update(k_u=switch["k_u"], x_p=switch["x_p"])
        d["from_force_continuity"] = [k for k in ("k_u", "x_p") if model.parameters[k] is None]
        d["loading"] = {"model": law.name, "parameters": law.parameters, "poles": _poles(law),
                        "pole_case": law.pole_case}
        d["switch"] = {k: v for k, v in switch.items() if np.ndim(v) == 0}
    others = _others(model)
    if others:
        d["equivalent"] = {"model": others[0].name, "parameters": others[0].parameters}
    masses = _other_mass_metrics(model, response) if linear else {}
    if masses:
        d["mass_metrics"] = {name: m.as_dict() for name, m in masses.items()}
        # the key of the first unmeasured mass (the two-mass model's front structure) as before
        d["front_mass_metrics"] = next(iter(d["mass_metrics"].values()))
    return d


def _time_grid(model, v0, duration, samples):
    """The times of a simulation, and a note when they are more than `samples`.

    Never coarser over the crash than the model's default grid (which
    resolves its events), whatever the duration: up to some 50 crash
    durations one uniform grid as fine, beyond that the default grid over
    the crash and the free motion after it more coarsely.
    """
    if duration is None and samples is None:
        return None, None
    base = model.default_time(v0)
    end, step = float(base[-1]), float(base[-1] / (base.size - 1))
    stop = end if duration is None else duration
    wanted = RESPONSE_SAMPLES if samples is None else samples
    fine = int(math.ceil(stop / step - 1e-9)) + 1
    if stop <= end or max(wanted, fine) <= MAX_SAMPLES:
        t = np.linspace(0.0, stop, max(wanted, fine))
    else:
        tail = max(wanted - base.size, RESPONSE_SAMPLES)
        t = np.concatenate([base, np.linspace(end, stop, tail + 1)[1:]])
    note = None
    if samples is not None and t.size > samples:
        note = (f"{t.size} samples instead of {samples}, so that the crash keeps the sampling "
                f"of the default grid (a sample every {step * 1e3:.3g} ms)")
    return t, note


def _simulate_text(model, response, d):
    from .models import CrashModel

    lines = [f"{model!r} at v0 = {response.v0:.6g} m/s ({to_kmh(response.v0):.6g} km/h)"]
    coefficients = _coefficient_text(model)
    if coefficients:
        lines.append(coefficients)
    if isinstance(model, CrashModel):
        lines.append(f"poles [1/s]: {_pole_text(model)}")
    else:
        law, s = model.loading, response.switch
        lines.append(f"loading law {law!r}, poles [1/s]: {_pole_text(law)}")
        continuity = d["from_force_continuity"]
        lines.append(f"unloading: k_u = {s['k_u']:.6g} N/m about x_p = {s['x_p']:.6g} m"
                     + (f" ({' and '.join(continuity)} from force continuity)" if continuity
                        else "")
                     + f", from t_m = {_fmt(s['t_m'] * 1e3, '.5g')} ms to separation at "
                       f"{_fmt(s['t_sep'] * 1e3, '.5g')} ms")
    lines += [f"equivalent: {other!r}" for other in _others(model)]
    lines.append(f"time: 0–{response.time[-1] * 1e3:.4g} ms, {response.time.size} samples")
    lines.append(f"metrics{_measured_text(model)}:")
    lines += _metrics_lines(response.metrics)
    descriptions = {s.name: s.description for s in model.parameter_specs()}
    masses = _other_mass_metrics(model, response) if isinstance(model, CrashModel) else {}
    for mass, f in masses.items():
        about = f" ({descriptions[mass]})" if descriptions.get(mass) else ""
        lines.append(f"mass {mass}{about}: maximum crush {_fmt(f.max_crush, '.5g')} m at "
                     f"{_fmt(f.time_of_max_crush * 1e3, '.5g')} ms")
    return "\n".join(lines)


def _cmd_simulate(args, out, err, progress, argv):
    if args.source is not None:
        if args.model is not None:
            raise ValueError("simulate --from FILE takes the model from the file; choose one of "
                             "its models with --model NAME, not as MODEL")
        given = _given(args, "param_") or _given(args, "coef_")
        if given:
            raise ValueError(f"simulate --from FILE takes the parameters from the file; leave "
                             f"out {_flags(given)}")
        model, v0 = _from_results(args.source, args.from_model)
        v0 = args.v0 if args.v0 is not None else v0
        if v0 is None:
            raise ValueError(f"{args.source}: states no impact speed; give --v0")
    else:
        if args.model is None:
            raise ValueError("give the MODEL to simulate and its parameters, or --from FILE "
                             "(the JSON of 'crashctl fit --json' or a report's results.json)")
        if args.from_model is not None:
            raise ValueError("--model chooses a model of --from FILE; without a file, give the "
                             "model as MODEL")
        if args.v0 is None:
            raise ValueError("the following arguments are required: --v0")
        model, v0 = _build_model(args.model, args, "simulate"), args.v0
    inputs = [args.source] if args.source else []
    if args.plot:
        _check_output(args.plot, "--plot", figure=True, force=args.force, inputs=inputs)
    if args.csv:
        _check_output(args.csv, "--csv", force=args.force, inputs=inputs)
    _distinct_outputs(("--plot", args.plot), ("--csv", args.csv))
    _announce_compiling(args, err)
    t, note = _time_grid(model, v0, args.duration, args.samples)
    if note:
        progress(note)
    response = model.crash(v0, t=t)
    d = _simulate_dict(model, response)
    if args.plot:
        _use_agg()
        import matplotlib.pyplot as plt

        from . import plotting

        fig, axes = plt.subplots(4, 1, figsize=(7.0, 10.0), sharex=True)
        plotting.plot_kinematics(None, response, axes=axes[:3],
                                 title=f"{model!r} at {to_kmh(v0):.4g} km/h")
        plotting.plot_energy_breakdown(response, axes[3], title="")
        # the axes share the time axis: its label once, at the bottom
        for ax in axes[:-1]:
            ax.set_xlabel("")
        _savefig(fig, args.plot)
        progress(f"wrote {args.plot}")
    if args.csv:
        from .io import atomic

        header = "time [s],crush [m],velocity [m/s],acceleration [m/s^2]"
        data = np.column_stack([response.time, response.crush, response.velocity,
                                response.acceleration])
        with atomic.atomic_file(args.csv, "w", encoding="utf-8", newline="") as fh:
            np.savetxt(fh, data, delimiter=",", header=header, comments="", fmt="%.9g")
        progress(f"wrote {args.csv}")
    if args.json:
        print(_json(d), file=out)
        return 0
    print(_simulate_text(model, response, d), file=out)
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

    folder = None if args.out is None else Path(args.out)
    if folder is not None and folder.exists() and not folder.is_dir():
        raise ValueError(f"--out {folder}: is a file; --out takes a folder (made if need be), "
                         "which the figures are written into")
    _announce_compiling(args, err)
    sections = paper.rows()
    if folder is not None:
        _use_agg()
        import matplotlib.pyplot as plt

        figures = paper.figures()
        try:
            there = [name for name in figures if (folder / name).exists()]
            if there and not args.force:
                raise ValueError(f"--out {folder}: {', '.join(there)} "
                                 f"{'exists' if len(there) == 1 else 'exist'} there; add --force "
                                 "to replace")
            folder.mkdir(parents=True, exist_ok=True)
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

_UNITS_HELP = ("Units: speeds and masses always take a unit (57.09kmh, 15.86m/s, 35mph; "
               "1719kg, 1.719t, 3790lb), and so do times (0,150ms, 200ms, 0.2s); stiffness is "
               "N/m (or kN/m) and damping N·s/m (Ns/m, kNs/m) without one.")
_FORCE_HELP = "replace output files that exist (an input is never replaced)"


def _add_data_options(p, file_nargs, repeat=False):
    if file_nargs is None:
        pass  # the command declares its own positional arguments
    elif repeat:
        p.add_argument("files", nargs="*", metavar="FILE",
                       help="crash test(s) (formats as for 'report'); 'builtin' or omitted: "
                            "NHTSA test 10146 shipped with crashctl, builtin:camry-9692 and "
                            "builtin:camry-8545 the Camry XV50 pair; several tests: one model "
                            "across their impact speeds (--speed-law)")
    elif file_nargs == "*":
        p.add_argument("files", nargs="*", metavar="FILE",
                       help="crash test(s): NHTSA EV5 folder/.EV5/channel/TSV (or .zip), ISO-MME "
                            "folder/.mme/.zip, or CSV; 'builtin' or none: NHTSA test 10146 "
                            "shipped with crashctl; several: one report per test")
    else:
        p.add_argument("file", nargs="?", default=None, metavar="FILE",
                       help="crash test (formats as for 'report'); 'builtin' or omitted: "
                            "NHTSA test 10146 shipped with crashctl")
    g = p.add_argument_group("test data")
    g.add_argument("--channel", type=_channel_type,
                   help="NHTSA curve number(s) (93 or 93,94) or description substring; ISO-MME "
                        "channel code/name/number; CSV: the acceleration column (default "
                        "'acceleration'); builtin default 93")
    g.add_argument("--average", action="store_true",
                   help="average the selected NHTSA channels (e.g. --channel 93,94 --average)")
    g.add_argument("--cfc", type=_cfc, default=float(CFC), metavar="CLASS",
                   help=f"SAE J211 CFC filter class: "
                        f"{', '.join(str(c) for c in _CFC_CLASSES)} (default {CFC:g}), or none "
                        "not to filter; a channel already filtered at this class or lower is "
                        "not filtered again")
    each = (" (repeat it once per test, in their order, or give it once for every test)"
            if repeat else "")
    g.add_argument("--v0", type=_speed, metavar="SPEED", action="append" if repeat else None,
                   help="impact speed with its unit (57.09kmh, 15.86m/s, 35.5mph), overrides "
                        "the file's" + each)
    g.add_argument("--mass", type=_mass, metavar="MASS", action="append" if repeat else None,
                   help="test mass with its unit (1719kg, 1.719t, 3790lb), overrides the file's"
                        + each)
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
                        "or START,STOP with a unit (0,150ms)")
    f.add_argument("--objective", choices=("crush", "kinematics", "all"), default="crush",
                   help="fit the crush (default, the paper's fit), crush and velocity, or all "
                        "three signals")
    return f


def _add_model_parameters(p, models):
    """One flag per parameter of the given models, and the coefficients of those offering them."""
    g = p.add_argument_group("model parameters (masses with a unit, the others in SI units "
                             "unless a unit is given)")
    for name, declared in _parameter_flags(models).items():
        linear = [model for model, _ in declared if "+" not in model]
        units = {spec.unit for _, spec in declared}
        roles = {spec.role for _, spec in declared}
        unit = units.pop() if len(units) == 1 else None
        role = roles.pop() if len(roles) == 1 else "parameter"
        what = role if role != "other" else _OTHER_QUANTITIES.get(unit, "parameter")
        descriptions = {spec.description for _, spec in declared}
        about = f" ({descriptions.pop()})" if descriptions != {""} and len(descriptions) == 1 \
            else ""
        g.add_argument(f"--{name}", dest=f"param_{name}",
                       metavar="MASS" if role == "mass" else what.upper() if role == "other"
                       else unit or "VALUE",
                       help=f"{what} {name}" + (f" [{unit}]" if unit else "") + about
                            + (f" of {', '.join(linear)}" if linear
                               else " of every two-phase model (NAME+unloading)"))
    offering = _with_coefficients({m: c for m, c in models.items() if isinstance(c, type)})
    if not offering:
        return
    from .models import MODELS

    names = dict.fromkeys(n for c in offering.values() for n in c)
    rest = dict.fromkeys(n for m in offering for n in _coefficient_parameters(MODELS[m]))
    h = p.add_argument_group(f"characteristic coefficients instead of the parameters "
                             f"({', '.join(offering)}; with {_flags(rest)})")
    for name in names:
        h.add_argument(f"--{name}", dest=f"coef_{name}", type=_coefficient, metavar="NUMBER",
                       help=f"coefficient {name} [SI], with the signs of the model's "
                            "from_coefficients")


def _models_epilog(models, two_phase=False):
    """Each model's flags, for the end of a command's help."""
    from .models.registry import TWO_PHASE_SUFFIX, resolve

    lines = []
    for name, cls in models.items():
        if not isinstance(cls, type):
            continue
        own = _coefficient_names(cls)
        alt = (f" (or {' '.join('--' + n for n in own)} "
               f"{' '.join('--' + n for n in _coefficient_parameters(cls))})" if own else "")
        lines.append(f"{name}: {' '.join('--' + n for n in cls.parameter_names())}{alt}")
    text = "Parameters of each model: " + "; ".join(lines) + ". "
    if two_phase:
        first = next(iter(models))
        extra = _unloading_specs(resolve(f"{first}{TWO_PHASE_SUFFIX}"))
        text += (f"Each also as NAME{TWO_PHASE_SUFFIX}, a two-phase model (loading, then elastic "
                 f"unloading): NAME's flags and {' and/or '.join('--' + s.name for s in extra)} "
                 "(one left out follows from force continuity). ")
    return text


def _report_options(p):
    from .fitting import DEFAULT_MODELS
    from .models import MODELS
    from .models.registry import TWO_PHASE_SUFFIX

    f = _add_data_options(p, "*")
    f.add_argument("--models", type=_models_list, default=tuple(DEFAULT_MODELS), metavar="LIST",
                   help="comma-separated models to fit, any of " + ", ".join(MODELS)
                        + f", each also with {TWO_PHASE_SUFFIX} for a two-phase model (loading, "
                          "then elastic unloading) (default: " + ",".join(DEFAULT_MODELS) + ")")
    p.add_argument("--out", default="crashctl-report", metavar="DIR",
                   help="report folder (default ./crashctl-report); an existing crashctl report "
                        "there is replaced once the new one is complete, any other folder only "
                        "with --force")
    p.add_argument("--force", action="store_true",
                   help="write the report into an --out folder that is not a crashctl report "
                        "(its files are kept; never a folder that holds an input)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    b = p.add_argument_group(
        "barrier force and occupants (an NHTSA test whose EV5 lists barrier Fx load cells or "
        "occupant chest X accelerometers with their files beside it has them found; the "
        "built-in test 10146 has both)")
    b.add_argument("--barrier", metavar="FILE",
                   help="the barrier force record of the test (NHTSA folder/.EV5/.zip with the "
                        "barrier load cells, ISO-MME test, or a table with columns 'time' [s] "
                        "and 'force' [N]), t = 0 at first contact: the report checks its "
                        "impulse against m·ΔV and its work ∫F dx against ½ m v0², and draws it "
                        "in force_deflection.png (without it, m·(−a) of the pulse); filtered "
                        "at the pulse's --cfc")
    b.add_argument("--no-occupants", action="store_true",
                   help="do not fit the occupants' restraints to the test's chest channels "
                        "(the section 'Occupants' and occupants.png)")
    c = p.add_argument_group(
        "car-to-car test (a head-on collision of two measured vehicles: an NHTSA test whose "
        "two vehicles have pulses, or FILE with --partner); the report gives the relative "
        "motion and fits no model")
    c.add_argument("--partner", metavar="FILE",
                   help="the other vehicle's pulse (any format FILE takes; a table with "
                        "--unit, --time-unit and --time-column as FILE's), t = 0 at the same "
                        "first contact")
    c.add_argument("--partner-channel", type=_channel_type, metavar="CHANNEL",
                   help="its channel, as --channel (for an NHTSA test of two vehicles: vehicle "
                        "2's; --channel is then vehicle 1's)")
    c.add_argument("--partner-v0", type=_quantity("speed", positive=False), metavar="SPEED",
                   help="its speed toward the other vehicle with a unit (40kmh; 0kmh at rest), "
                        "overrides the file's; --v0 is the other vehicle's")
    c.add_argument("--partner-mass", type=_mass, metavar="MASS",
                   help="its test mass with a unit (1500kg), overrides the file's; --mass is "
                        "the other vehicle's")
    s = p.add_argument_group("several tests of one vehicle at different impact speeds")
    s.add_argument("--speed-model", type=_model_name, metavar="MODEL",
                   help="the model fitted across the tests' speeds (the index's section 'Across "
                        "impact speeds' and speeds.png); default the one ranked best over them")
    s.add_argument("--speed-law", type=_speed_law, default="auto", metavar="LAW",
                   help="its laws of the impact speed: auto (default), constant, linear, power, "
                        "or PARAMETER=LAW,...")


def _speed_law(text):
    """``auto``, a law for every parameter, or ``NAME=LAW,...`` (the others constant)."""
    from .fitting.speeds import LAWS

    text = str(text).strip()
    if text == "auto" or text in LAWS:
        return text
    laws = {}
    for part in text.split(","):
        name, sep, law = (x.strip() for x in part.partition("="))
        if not sep or not name or law not in LAWS:
            raise argparse.ArgumentTypeError(
                f"a speed law is auto, one of {', '.join(LAWS)} for every parameter, or "
                f"PARAMETER=LAW,... (c=power,x_p=linear); got {text!r}")
        laws[name] = law
    return laws


def _fit_options(p):
    from .models import MODELS
    from .models.registry import TWO_PHASE_SUFFIX

    f = _add_data_options(p, "*", repeat=True)
    f.add_argument("--model", type=_model_name, default=_DEFAULT_FIT_MODEL, metavar="MODEL",
                   help="model to fit: " + ", ".join(MODELS) + f", each also with "
                        f"{TWO_PHASE_SUFFIX} for a two-phase model (loading, then elastic "
                        f"unloading) (default {_DEFAULT_FIT_MODEL})")
    f.add_argument("--mass-split", type=float, metavar="RATIO",
                   help="a model with two masses only: the first mass's share of the total, "
                        "fitted when not given")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (SI units) instead of the text report")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="progress lines on stderr (reading, filtering)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no line on stderr when the kernels are compiled first")
    p.add_argument("--save", metavar="FILE",
                   help="also write the fitted model as JSON (for crashctl collide, "
                        "crashctl.load_model)")
    p.add_argument("--force", action="store_true", help="replace an existing --save file")
    s = p.add_argument_group("across impact speeds (several tests of one vehicle)")
    s.add_argument("--speed-law", type=_speed_law, metavar="LAW",
                   help="how each parameter follows the impact speed: auto (chosen per "
                        "parameter by BIC; the default with several tests), constant, linear, "
                        "power, or PARAMETER=LAW,... (the others constant); a two-phase model's "
                        "k_u and x_p too")
    s.add_argument("--predict", type=_speed, action="append", metavar="SPEED",
                   help="also predict a test at this impact speed (with its unit, e.g. 48kmh) "
                        "with 95 %% intervals; repeatable")
    s.add_argument("--manifest", metavar="FILE",
                   help="a CSV table of the tests (columns file, v0, mass[, channel], as for "
                        "crashctl batch), after the FILEs")


def _collide_options(p):
    p.add_argument("a", metavar="A", help="the striking vehicle: a model file (crashctl fit "
                                          "--save)")
    p.add_argument("b", metavar="B", help="the struck vehicle: a model file, or 'barrier' for "
                                          "a rigid, immovable barrier")
    p.add_argument("--v-a", type=_speed, required=True, metavar="SPEED",
                   help="A's speed toward B (with a unit, e.g. 48.5kmh)")
    p.add_argument("--v-b", type=_quantity("speed", positive=False), default=0.0,
                   metavar="SPEED", help="B's speed toward A (default 0: B at rest)")
    p.add_argument("--mass-a", type=_mass, metavar="MASS", help="put A's structure into a car "
                                                                "of this mass")
    p.add_argument("--mass-b", type=_mass, metavar="MASS", help="the same for B")
    p.add_argument("--plot", metavar="FILE",
                   help="save a figure (.png, .pdf, .svg): both vehicles' velocities and "
                        "decelerations, the contact force, and the force–mutual-crush loop")
    p.add_argument("--force", action="store_true", help=_FORCE_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no line on stderr when the kernels are compiled first")


def _cmd_collide(args, out, err, progress, argv):
    from .collision import RIGID_BARRIER, collide
    from .models.serialize import load_model

    def vehicle(path, mass, which):
        if path.strip().lower() == "barrier":
            if mass is not None:
                raise ValueError(f"--mass-{which}: a rigid barrier has no mass")
            return RIGID_BARRIER
        if not Path(path).is_file():
            raise ValueError(f"{path}: no such model file (write one with crashctl fit --save)")
        model = load_model(Path(path))
        if mass is None:
            return model
        masses = model.parameters_with_role("mass") if hasattr(model, "parameters_with_role") \
            else model.loading.parameters_with_role("mass")
        if len(masses) != 1:
            raise ValueError(f"--mass-{which}: {path} has {len(masses)} masses; give a model "
                             "with one")
        return model.replace(**{masses[0]: mass})

    if args.plot:
        _check_output(args.plot, "--plot", figure=True, force=args.force,
                      inputs=[x for x in (args.a, args.b) if x.strip().lower() != "barrier"])
    _announce_compiling(args, err)
    a, b = vehicle(args.a, args.mass_a, "a"), vehicle(args.b, args.mass_b, "b")
    r = collide(a, b, args.v_a, args.v_b)
    if args.plot:
        _use_agg()
        from . import plotting

        fig, _ = plotting.plot_collision(r)
        _savefig(fig, args.plot)
        progress(f"wrote {args.plot}")
    summary = {"closing_speed": r.closing_speed, "restitution": r.restitution,
               "time_of_common_velocity": r.time_of_common_velocity,
               "max_mutual_crush": r.max_mutual_crush, "energy_absorbed": r.energy_absorbed,
               "energy_dissipated": r.energy_dissipated}
    sides = {}
    for name, side in (("a", r.a), ("b", r.b)):
        if side is None:
            continue
        sides[name] = {"delta_v": side.delta_v, "peak_deceleration": side.peak_deceleration,
                       "max_crush": side.max_crush, "absorbed_energy": side.absorbed_energy,
                       "equivalent_barrier_speed": side.equivalent_barrier_speed}
    if args.json:
        print(_json({**summary, **sides}), file=out)
        return 0
    print(f"closing speed {r.closing_speed * 3.6:.4g} km/h, restitution {r.restitution:.4g}, "
          f"common velocity at {1e3 * r.time_of_common_velocity:.4g} ms, maximum mutual crush "
          f"{r.max_mutual_crush:.4g} m", file=out)
    print(f"crush energy ΔE {r.energy_absorbed / 1e3:.4g} kJ, dissipated ΔE′ "
          f"{r.energy_dissipated / 1e3:.4g} kJ", file=out)
    for name, d in sides.items():
        print(f"vehicle {name.upper()}: ΔV {d['delta_v'] * 3.6:.4g} km/h, peak deceleration "
              f"{d['peak_deceleration'] / 9.80665:.4g} g, crush {d['max_crush']:.4g} m, energy "
              f"{d['absorbed_energy'] / 1e3:.4g} kJ, EBS {d['equivalent_barrier_speed'] * 3.6:.4g} "
              "km/h", file=out)
    return 0


def _batch_options(p):
    from .models.registry import TWO_PHASE_SUFFIX

    p.add_argument("paths", nargs="*", metavar="FOLDER",
                   help="folders of tests (searched, subfolders too, for every format crashctl "
                        "reads), or test files")
    p.add_argument("--manifest", metavar="FILE",
                   help="a CSV table with the columns file, v0, mass and optionally channel: "
                        "one test a row with its own data (speeds and masses with units as "
                        "here, files relative to the table; an empty cell takes the file's "
                        "value)")
    f = _add_data_options(p, None)
    f.add_argument("--model", type=_model_name, default=_DEFAULT_FIT_MODEL, metavar="MODEL",
                   help=f"model to fit (default {_DEFAULT_FIT_MODEL}; {TWO_PHASE_SUFFIX} for a "
                        "two-phase model)")
    p.add_argument("--out", default="results.csv", metavar="FILE",
                   help="CSV table to write (default results.csv): one row per test with v0 "
                        "[m/s], mass [kg], channel, the parameters (SI), goodness of fit and "
                        "metrics, or the reason it failed")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="worker processes (default, and at most, one per CPU)")
    p.add_argument("--force", action="store_true", help=_FORCE_HELP)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    # the fitting options reach the fit only when given (see _cmd_batch)
    p.set_defaults(window=None, objective=None)


def _simulate_options(p):
    models = _simulated()
    p.epilog = _models_epilog(models, two_phase=True) + _UNITS_HELP
    p.add_argument("model", nargs="?", type=_model_name, metavar="MODEL",
                   help=", ".join(n for n in models if "+" not in n) + ", each also as "
                        "NAME+unloading (a two-phase model)")
    _add_model_parameters(p, models)
    p.add_argument("--v0", type=_speed, metavar="SPEED",
                   help="impact speed with its unit (35kmh, 9.72m/s, 21.7mph); with --from, "
                        "default the test's")
    r = p.add_argument_group("a fitted model instead of the parameters")
    r.add_argument("--from", dest="source", metavar="FILE",
                   help="the JSON of 'crashctl fit --json' or a report's results.json: simulate "
                        "its fitted model (at the test's impact speed unless --v0)")
    r.add_argument("--model", dest="from_model", type=_model_name, metavar="NAME",
                   help="which model of a report's results.json (default its best)")
    p.add_argument("--duration", type=_duration, metavar="TIME",
                   help="simulated time with its unit (200ms, 0.2s); default through "
                        "separation. The crash keeps its default sampling whatever the duration")
    p.add_argument("--samples", type=_samples, metavar="N",
                   help=f"number of time samples (default {RESPONSE_SAMPLES}); more where the "
                        "crash would get fewer than by default (said on stderr)")
    p.add_argument("--plot", metavar="FILE", help="save kinematics and energies as a figure "
                                                  "(.png, .pdf, .svg)")
    p.add_argument("--csv", metavar="FILE",
                   help="save time, crush, velocity, acceleration (SI) as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.add_argument("--force", action="store_true", help=_FORCE_HELP)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def _convert_options(p):
    from .models import MODELS

    convertible = _convertible()
    p.epilog = _models_epilog({n: MODELS[n] for n in convertible}) + _UNITS_HELP
    p.add_argument("model", choices=convertible, metavar="{" + ",".join(convertible) + "}",
                   help="the model given")
    _add_model_parameters(p, {n: MODELS[n] for n in convertible})
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")


def _paper_options(p):
    p.add_argument("--out", metavar="DIR", help="also save the figures (PNG) into the folder DIR")
    p.add_argument("--json", action="store_true", help="print the rows as one JSON object")
    p.add_argument("--force", action="store_true",
                   help="replace figures of an earlier run in DIR")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")


def build_parser():
    """The argparse parser of the ``crashctl`` command.

    The model choices and parameter flags come from the registry
    `crashctl.MODELS`, so every registered model is offered. Each command's
    options are added when the command is parsed: building the parser
    imports no model.

    Examples
    --------
    >>> args = build_parser().parse_args(["simulate", "kelvin", "--k", "400kN/m", "--c", "2e4",
    ...                                   "--m", "1500kg", "--v0", "54kmh"])
    >>> args.model, args.param_k, args.v0
    ('kelvin', '400kN/m', 15.0)
    """
    parser = _Parser(prog="crashctl", allow_abbrev=False,
                     description="Lumped-parameter vehicle crash models as python-control "
                                 "systems: crash-test reports, model fits, simulations and the "
                                 "seed paper's results.",
                     epilog=_UNITS_HELP + " Errors print one line and exit with status 2.")
    parser.add_argument("--version", action="version", version=f"crashctl {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser,
                                action=_Commands)

    sub.add_parser("report", allow_abbrev=False, epilog=_UNITS_HELP, populate=_report_options,
                   help="fit every model to a test and write a report folder",
                   description=f"Read a crash test, filter (CFC {CFC:g}) and integrate it, "
                               "fit every model and write a report folder: summary.md, "
                               "results.json and PNG figures, with the pulse severity (OLC, "
                               "ESW, v0/t_m, t_m) of the test and each model, force–deflection "
                               "curves (the measured barrier force's impulse against m·ΔV and "
                               "work against ½mv0² when there is one) and each occupant's "
                               "restraint fitted to its chest channel. A car-to-car test (an NHTSA "
                               "test of two vehicles with pulses, or FILE with --partner) gets "
                               "a report of the relative motion instead: closing velocity, "
                               "mutual crush, each vehicle's ΔV and peak deceleration, the "
                               "time of common velocity, restitution and crush energy, without "
                               "fits. Progress goes to stderr; the report's path is printed on "
                               "stdout.",
                   ).set_defaults(handler=_cmd_report)
    sub.add_parser("fit", allow_abbrev=False, epilog=_UNITS_HELP, populate=_fit_options,
                   help="fit one model to a test",
                   description="Fit one model to a crash test and print its parameters, "
                               "goodness of fit and metrics.",
                   ).set_defaults(handler=_cmd_fit)
    sub.add_parser("batch", allow_abbrev=False, populate=_batch_options,
                   help="fit one model to every test in folders, in parallel",
                   description="Fit one model to many crash tests (every NHTSA test folder, "
                               ".EV5 or TSV download, ISO-MME test, .zip or CSV/TSV table in "
                               "the folders given and their subfolders, and the tests a "
                               "--manifest lists) on a process pool and write one row per test "
                               "to a CSV table. A test that fails is a row with the reason; "
                               "the batch goes on, also when a worker process dies (its tests "
                               "are tried once more, alone).",
                   epilog="Exit status: 0 when every test was fitted; 1 when some failed (the "
                          "table's error column says why); 2 when none could be fitted or the "
                          "request is wrong; 130 when interrupted (Ctrl-C: the finished rows "
                          "are written, the others marked interrupted). " + _UNITS_HELP,
                   ).set_defaults(handler=_cmd_batch)
    sub.add_parser("simulate", allow_abbrev=False, populate=_simulate_options,
                   help="crash response of a model with given parameters",
                   description="Exact crash response of a model at impact speed --v0: "
                               "poles, kinematics and metrics; of a two-phase model "
                               "(NAME+unloading) also the unloading law; or of a fitted model "
                               "(--from results.json).",
                   ).set_defaults(handler=_cmd_simulate)
    sub.add_parser("convert", allow_abbrev=False, populate=_convert_options,
                   help="a dynamically equivalent model (the same transfer function)",
                   description="Convert a model into its dynamically equivalent model of "
                               "another structure (the same transfer function; for the "
                               "paper's hybrids its eqs. (7)–(9)).",
                   ).set_defaults(handler=_cmd_convert, quiet=False)
    sub.add_parser("collide", allow_abbrev=False, populate=_collide_options,
                   help="predict a head-on collision of two fitted vehicles",
                   description="Predict a head-on collision of two vehicles from their models "
                               "(crashctl fit --save): closing speed, restitution, crush "
                               "energy and, for each vehicle, ΔV, peak deceleration, crush, "
                               "energy share and equivalent barrier speed.",
                   epilog=_UNITS_HELP).set_defaults(handler=_cmd_collide)
    sub.add_parser("paper", allow_abbrev=False, populate=_paper_options,
                   help="reproduce the seed paper's model results",
                   description="Recompute the seed paper's model results (Tables 1, 3, 4, "
                               "the two-mass example) and print them beside the paper's "
                               "own values.",
                   ).set_defaults(handler=_cmd_paper)
    parser.commands = tuple(sub.choices)
    return parser


def _one_line(text):
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


#: the library's words for what a user gives, in the command line's: its flags and units
_FLAG_WORDS = (("give one (v0=, in m/s)", "give one with --v0 (e.g. --v0 56kmh)"),
               ("give one (mass=, in kg)", "give one with --mass (e.g. --mass 1719kg)"),
               ("give one channel (channel=)", "give one --channel"),
               ("(sign=)", "(--sign)"))


def _in_flags(message):
    """A library message as the command line says it."""
    message = str(message)
    for library, flags in _FLAG_WORDS:
        message = message.replace(library, flags)
    return message


def main(argv=None, *, stdout=None, stderr=None):
    """Run the ``crashctl`` command; returns the exit status (0 ok, 2 error).

    A `crashctl.CrashctlError`, an `OSError` or a `ValueError` (a bad file,
    value or option) is printed as one line ``crashctl: error: ...`` and
    gives status 2; any other exception is a bug and propagates with its
    traceback. ``batch`` exits with 1 when some of its tests failed; Ctrl-C
    gives 130.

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
    ...       "--m", "873kg", "--json"], stdout=out)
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
        print(f"crashctl: error: {_one_line(_in_flags(message))}", file=err)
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
            print(f"crashctl: {_in_flags(message)}", file=err, flush=True)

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
