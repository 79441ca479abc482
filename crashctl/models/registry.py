"""The registry of models: names and aliases to classes, filled by registration.

A model class registers itself when it is defined (a subclass of
`crashctl.CrashModel` with a ``name``); `get_model` looks names up, and
`resolve` turns any model specification a user may give — a name, an
alias, a class, an instance, a ``"<name>+unloading"`` string or a
`crashctl.TwoPhase` — into the one object fitting and the command line use.
The ``+unloading`` suffix is parsed here and nowhere else.
"""

from collections.abc import Mapping

from ..errors import ModelError

__all__ = ["MODELS", "get_model", "resolve", "require_linear", "TWO_PHASE_SUFFIX"]

TWO_PHASE_SUFFIX = "+unloading"


def _key(name):
    return str(name).strip().lower().replace("_", "-").replace(" ", "-")


class ModelRegistry(Mapping):
    """Model classes by name; aliases are looked up too, iteration gives the names.

    Linear models (``CrashModel.linear``) are the mapping's items: everything
    that iterates the registry — the command line's model lists, `compare`'s
    defaults, the report, the figures — takes state-space models. Nonlinear
    models (`crashctl.models.nonlinear`) register under their names too and
    are found by lookup (``MODELS["power-law"]``, `get_model`, `resolve`),
    but are listed separately, by `nonlinear`; `all_models` gives both.

    Examples
    --------
    >>> import crashctl as cc
    >>> cc.MODELS["Hybrid_1"] is cc.Hybrid1
    True
    >>> "kelvin" in cc.MODELS
    True
    """

    def __init__(self):
        self._classes = {}
        self._nonlinear = {}
        self._aliases = {}
        self._composites = {}

    @property
    def nonlinear(self):
        """The nonlinear model classes by name (not among the mapping's items)."""
        return dict(self._nonlinear)

    def all_models(self):
        """Every registered class by name: the linear ones, then the nonlinear ones."""
        return {**self._classes, **self._nonlinear}

    def register_composite(self, suffix, cls):
        """Let ``"<model name><suffix>"`` name ``cls(model class)`` (e.g. ``+unloading``).

        Parameters
        ----------
        suffix : str
        cls : type
            Called with a registered model class; its instances resolve to themselves.
        """
        self._composites[_key(suffix)] = cls

    def register(self, cls):
        """Add a model class under its ``name`` and ``aliases``.

        Parameters
        ----------
        cls : type
            A `crashctl.CrashModel` subclass with a ``name``.
        """
        name = _key(cls.name)
        for key in (name, *(_key(a) for a in cls.aliases)):
            owner = self._aliases.get(key)
            if owner is not None and owner != name:
                raise ModelError(f"model name {key!r} of {cls.__name__} is taken by {owner!r}")
            self._aliases[key] = name
        # the compact spelling of a hyphenated name ("twomass") is an alias too
        self._aliases.setdefault(name.replace("-", ""), name)
        (self._classes if getattr(cls, "linear", True) else self._nonlinear)[name] = cls
        return cls

    def __getitem__(self, name):
        key = self._aliases.get(_key(name))
        if key is None:
            raise KeyError(name)
        return self._classes.get(key) or self._nonlinear[key]

    def __iter__(self):
        return iter(self._classes)

    def __len__(self):
        return len(self._classes)

    def __repr__(self):
        return f"ModelRegistry({', '.join(self._classes)})"


MODELS = ModelRegistry()


def get_model(model):
    """Return the model class for a class, an instance or a name such as ``"hybrid1"``.

    Parameters
    ----------
    model : str, model class or model
        A name or alias (case, ``_`` and spaces do not matter), a registered class or an instance.

    Examples
    --------
    >>> get_model("kelvin").__name__
    'Kelvin'
    """
    classes = tuple(MODELS.all_models().values())
    if isinstance(model, type) and model in classes:
        return model
    if type(model) in classes:
        return type(model)
    try:
        return MODELS[model]
    except (KeyError, TypeError):
        raise ModelError(f"unknown model {model!r}; expected one of "
                         f"{', '.join(MODELS.all_models())}") from None


def require_linear(model, what, instead):
    """The model class of `model`, or a `ModelError` if it is not a linear model.

    Parameters
    ----------
    model : str, model class or model
        As for `get_model`.
    what : str
        What needs a linear model (for the message), e.g. ``"sweep"``.
    instead : str
        What works for a nonlinear model instead.

    Examples
    --------
    >>> require_linear("kelvin", "sweep", "crash()").__name__
    'Kelvin'
    >>> require_linear("power-law", "sweep", "a loop over PowerLaw(...).crash(v0)")
    Traceback (most recent call last):
        ...
    crashctl.errors.ModelError: sweep needs a linear model (state space); PowerLaw ('power-law') is nonlinear: use a loop over PowerLaw(...).crash(v0)
    """
    cls = get_model(model)
    if not getattr(cls, "linear", True):
        raise ModelError(f"{what} needs a linear model (state space); {cls.__name__} "
                         f"({cls.name!r}) is nonlinear: use {instead}")
    return cls


def resolve(spec):
    """A model class, or a `crashctl.TwoPhase` template, for any model specification.

    Parameters
    ----------
    spec : str, model class, model or TwoPhase
        A name (``"<name>+unloading"`` for a two-phase model), a class, an instance or a
        `crashctl.TwoPhase`.

    Examples
    --------
    >>> resolve("kelvin+unloading")
    TwoPhase(Kelvin)
    >>> resolve("hybrid-1").__name__
    'Hybrid1'
    """
    composites = MODELS._composites
    if isinstance(spec, tuple(composites.values())):
        return spec
    if isinstance(spec, str):
        for suffix, cls in composites.items():
            if _key(spec).endswith(suffix):
                return cls(get_model(_key(spec)[:-len(suffix)]))
    return get_model(spec)


def spec_name(spec):
    """The canonical name of a model specification (``"hybrid1+unloading"``, ``"two-mass"``).

    Parameters
    ----------
    spec : str, model class, model or TwoPhase
        As for `resolve`.
    """
    return resolve(spec).name
