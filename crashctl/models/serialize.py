"""Models as JSON: a model's name and parameters, saved and loaded exactly.

A model is its registered name and its physical parameters (SI units), so
that is what a model file holds::

    {
      "format": "crashctl-model",
      "version": 1,
      "model": "kelvin",
      "parameters": {"k": 400000.0, "c": 20000.0, "m": 1500.0},
      "units": {"k": "N/m", "c": "N·s/m", "m": "kg"}
    }

A two-phase model is named ``"<loading law>+unloading"``; its parameters are
the loading law's, then ``k_u`` and ``x_p`` (``null`` for the one force
continuity sets), and ``"plastic": true`` marks `TwoPhase.purely_plastic`.
A model that carries data besides its parameters (`crashctl.models.nonlinear.Tabulated`:
its force–deflection table, ``data_fields``) writes it under ``"data"`` as
lists of numbers. A template (a family to fit, ``TwoPhase(Kelvin)``) or a model class has
``"parameters": null``. Floats are written with all their digits, so a
model loads back equal to the one saved. Whatever cannot be a model — an
unknown name, a missing, unknown or impossible parameter, a unit other than
the SI one — is a `crashctl.ModelError` that names it.
"""

import json
import math
import numbers
from pathlib import Path

from ..errors import ModelError
from .base import ROLES, CrashModel
from .registry import MODELS, TWO_PHASE_SUFFIX, get_model
from .twophase import TwoPhase

__all__ = ["to_dict", "from_dict", "to_json", "load_model", "save_model", "FORMAT", "VERSION"]

#: the ``format`` field of a model file
FORMAT = "crashctl-model"
#: the version of the format this module writes (and the newest it reads)
VERSION = 1

_KEYS = {"format", "version", "model", "parameters", "units", "plastic", "elastic", "data"}
_TWO_PHASE_UNITS = {"k_u": ROLES["stiffness"], "x_p": "m"}


def _units(model):
    law = model.loading if isinstance(model, TwoPhase) else model
    units = {s.name: s.unit for s in law.parameter_specs()}
    if isinstance(model, TwoPhase):
        units.update(_TWO_PHASE_UNITS)
    return units


def to_dict(model):
    """The plain-data form of a model (what `to_json` writes).

    Parameters
    ----------
    model : CrashModel, model class or TwoPhase
        A model with its parameters, a registered model class or a
        two-phase model (a template too).

    Returns
    -------
    dict

    Examples
    --------
    >>> import crashctl as cc
    >>> to_dict(cc.Kelvin(k=4e5, c=2e4, m=1500.0))["parameters"]
    {'k': 400000.0, 'c': 20000.0, 'm': 1500.0}
    >>> car = cc.TwoPhase(cc.Kelvin(k=4e5, c=2e4, m=1500.0), k_u=2e6)
    >>> to_dict(car)["parameters"]["x_p"] is None      # set by force continuity
    True
    """
    out = {"format": FORMAT, "version": VERSION}
    if isinstance(model, TwoPhase):
        out["model"] = model.name
        if model.is_template:
            out["parameters"] = None
            return out
        out["parameters"] = {k: (None if v is None else float(v))
                             for k, v in model.parameters.items()}
        if model.plastic:
            out["parameters"].update(k_u=None, x_p=None)
            out["plastic"] = True
        if model.elastic:
            out["parameters"].update(k_u=None, x_p=None)
            out["elastic"] = True
    elif isinstance(model, type) and issubclass(model, CrashModel) and model.name:
        out["model"] = model.name
        out["parameters"] = None
        return out
    elif isinstance(model, CrashModel) and type(model).name:
        out["model"] = model.name
        out["parameters"] = {k: float(v) for k, v in model.parameters.items()}
    else:
        raise ModelError(f"only crashctl models can be saved, got {model!r} of type "
                         f"{type(model).__name__}")
    law = model.loading if isinstance(model, TwoPhase) else model
    if getattr(law, "data_fields", ()):
        out["data"] = {k: [float(v) for v in getattr(law, k)] for k in law.data_fields}
    out["units"] = _units(model)
    return out


def to_json(model, indent=2):
    """The model as JSON text: its name and parameters (SI units), exactly.

    Parameters
    ----------
    model : CrashModel, model class or TwoPhase
    indent : int or None, optional
        Indentation of the JSON (None: one line).

    Returns
    -------
    str

    Examples
    --------
    >>> import crashctl as cc
    >>> car = cc.TwoPhase(cc.Hybrid1(k1=1.3e4, k2=5.8e5, c=1.8e4, m=873.0), x_p=0.3)
    >>> load_model(to_json(car)) == car
    True
    """
    return json.dumps(to_dict(model), indent=indent, ensure_ascii=False, allow_nan=False) + "\n"


def save_model(model, path):
    """Write the model to a JSON file, whole or not at all.

    Parameters
    ----------
    model : CrashModel, model class or TwoPhase
    path : str or path-like
        The file to write (replaced if it exists).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    from ..io.atomic import write_text

    path = Path(path)
    write_text(path, to_json(model))
    return path


def _number(name, value, where):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"{where}: parameter {name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ModelError(f"{where}: parameter {name} must be finite, got {value!r}")
    return value


def from_dict(data, where="model"):
    """The model that `to_dict` describes, validated.

    Parameters
    ----------
    data : dict
        ``model`` (a registered name, ``"<name>+unloading"``) and
        ``parameters`` (name → value in SI units, or None for a template or
        class), optionally ``format``, ``version``, ``units``, ``plastic``, ``elastic``.
    where : str, optional
        What to call the source in messages (a file name).

    Returns
    -------
    CrashModel, model class or TwoPhase

    Examples
    --------
    >>> from_dict({"model": "spring-mass", "parameters": {"k": 1e6, "m": 1000.0}})
    SpringMass(k=1e+06, m=1000)
    """
    if not isinstance(data, dict):
        raise ModelError(f"{where}: a model is a JSON object with 'model' and 'parameters', "
                         f"got {type(data).__name__}")
    unknown = set(data) - _KEYS
    if unknown:
        raise ModelError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}; a model has "
                         f"{', '.join(sorted(_KEYS))}")
    if data.get("format", FORMAT) != FORMAT:
        raise ModelError(f"{where}: format {data['format']!r} is not {FORMAT!r}")
    version = data.get("version", VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= VERSION:
        raise ModelError(f"{where}: version {version!r} is not one this crashctl reads "
                         f"(1 to {VERSION})")
    name = data.get("model")
    if not isinstance(name, str):
        raise ModelError(f"{where}: 'model' must be a model name such as 'kelvin' or "
                         f"'kelvin{TWO_PHASE_SUFFIX}', got {name!r}")
    two_phase = name.strip().lower().endswith(TWO_PHASE_SUFFIX)
    law_name = name.strip()[:-len(TWO_PHASE_SUFFIX)] if two_phase else name
    try:
        cls = get_model(law_name)
    except ModelError:
        raise ModelError(f"{where}: unknown model {name!r}; expected one of {', '.join(MODELS)}, "
                         f"or one of them with {TWO_PHASE_SUFFIX!r}") from None
    params = data.get("parameters")
    plastic = data.get("plastic", False)
    if not isinstance(plastic, bool):
        raise ModelError(f"{where}: 'plastic' must be true or false, got {plastic!r}")
    elastic = data.get("elastic", False)
    if not isinstance(elastic, bool):
        raise ModelError(f"{where}: 'elastic' must be true or false, got {elastic!r}")
    if elastic and not two_phase:
        raise ModelError(f"{where}: only a two-phase model ('{cls.name}{TWO_PHASE_SUFFIX}') "
                         "can be purely elastic")
    if plastic and not two_phase:
        raise ModelError(f"{where}: only a two-phase model ('{cls.name}{TWO_PHASE_SUFFIX}') "
                         "can be plastic")
    if params is None:
        if plastic:
            raise ModelError(f"{where}: a plastic model needs its loading law's parameters")
        return TwoPhase(cls) if two_phase else cls
    if not isinstance(params, dict):
        raise ModelError(f"{where}: 'parameters' must be an object of name: value, got "
                         f"{type(params).__name__}")
    own = ("k_u", "x_p") if two_phase else ()
    expected = (*cls.parameter_names(), *own)
    missing = [k for k in cls.parameter_names() if k not in params]
    extra = [k for k in params if k not in expected]
    if missing or extra:
        raise ModelError(f"{where}: {name} takes parameters {', '.join(expected)}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; unknown {', '.join(extra)}" if extra else ""))
    units = data.get("units")
    if units is not None:
        if not isinstance(units, dict):
            raise ModelError(f"{where}: 'units' must be an object of name: unit")
        si = {s.name: s.unit for s in cls.parameter_specs()}
        si.update(_TWO_PHASE_UNITS if two_phase else {})
        for key, unit in units.items():
            if key not in si:
                raise ModelError(f"{where}: a unit for {key!r}, which {name} does not have")
            if unit != si[key]:
                raise ModelError(f"{where}: parameter {key} must be in {si[key]} (SI), "
                                 f"the file says {unit!r}")
    values = {k: _number(k, params[k], where) for k in expected if k in params}
    law_values = {k: values[k] for k in cls.parameter_names()}
    if any(v is None for v in law_values.values()):
        raise ModelError(f"{where}: parameter(s) "
                         f"{', '.join(k for k, v in law_values.items() if v is None)} of "
                         f"{cls.name} must be numbers, got null")
    data_fields = getattr(cls, "data_fields", ())
    table = data.get("data")
    if data_fields:
        if not isinstance(table, dict) or set(table) != set(data_fields):
            raise ModelError(f"{where}: {name} needs 'data' with {', '.join(data_fields)} "
                             f"(lists of numbers), got {table!r:.80}")
        law_values.update({k: table[k] for k in data_fields})
    elif table is not None:
        raise ModelError(f"{where}: {name} takes no 'data'")
    try:
        law = cls(**law_values)
        if not two_phase:
            return law
        if plastic:
            if values.get("k_u") is not None or values.get("x_p") is not None:
                raise ModelError("a plastic model has no unloading law: give k_u and x_p null")
            return TwoPhase.purely_plastic(law)
        if elastic:
            if values.get("k_u") is not None or values.get("x_p") is not None:
                raise ModelError("a purely elastic model sets its unloading law itself: give "
                                 "k_u and x_p null")
            return TwoPhase.purely_elastic(law)
        return TwoPhase(law, k_u=values.get("k_u"), x_p=values.get("x_p"))
    except (ModelError, TypeError) as exc:
        raise ModelError(f"{where}: {name}: {exc}") from None


def load_model(source):
    """A model from JSON text, a JSON file or its dict (as `to_json` and `save_model` write).

    Parameters
    ----------
    source : str, path-like or dict
        JSON text (a string starting with ``{``), the path of a JSON file,
        or the parsed object.

    Returns
    -------
    CrashModel, model class or TwoPhase

    Raises
    ------
    ModelError
        For a file that cannot be read, text that is not JSON, or anything
        that does not describe a model (naming what is wrong).

    Examples
    --------
    >>> load_model('{"model": "kelvin", "parameters": {"k": 4e5, "c": 2e4, "m": 1500}}')
    Kelvin(k=400000, c=20000, m=1500)
    >>> load_model('{"model": "kelvin", "parameters": {"k": -4e5, "c": 2e4, "m": 1500}}')
    Traceback (most recent call last):
        ...
    crashctl.errors.ModelError: model: kelvin: k must be a finite positive number, got -400000.0
    """
    if isinstance(source, dict):
        return from_dict(source)
    if isinstance(source, str) and source.lstrip().startswith("{"):
        text, where = source, "model"
    elif isinstance(source, (str, Path)) or hasattr(source, "__fspath__"):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ModelError(f"cannot read the model file {path}: {exc}") from None
        where = str(path)
    else:
        raise ModelError(f"load_model reads JSON text, a file or a dict, got "
                         f"{type(source).__name__}")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{where}: not JSON ({exc.msg} at line {exc.lineno}, column "
                         f"{exc.colno})") from None
    return from_dict(data, where)
