"""Lumped-parameter crash models as python-control systems.

Every model holds its physical parameters (SI units, validated, immutable)
and returns plain python-control objects: `tf` (force on the mass [N] to
crush [m]), `ss` (physical, named states), and exact crash responses from
the modal solution in `crashctl.modal`. The protocol a model follows is in
`crashctl.models.base`, the registry of names in
`crashctl.models.registry`; each family of models has its own module:

==================  =====================================================
module              models
==================  =====================================================
``elementary``      `SpringMass`, `Kelvin`, `Maxwell`
``hybrid``          `Hybrid1`, `Hybrid2` (the seed paper's)
``twomass``         `TwoMass` (the seed paper's two-mass model)
``burgers``         `Burgers` (Maxwell in series with Kelvin)
any other module    its models: each module here is imported, which registers them
``twophase``        `TwoPhase`: any of them loading, then elastic unloading
==================  =====================================================

A crash at impact speed v0 is the free response from x(0) = 0, x'(0) = v0
(equivalently, the impulse response to a momentum m v0).
"""

import importlib
import pkgutil

from .base import ROLES, CrashModel, Parameter, parameter
from .registry import MODELS, get_model, resolve, spec_name
from .response import CrashResponse
from .elementary import Kelvin, Maxwell, SpringMass  # noqa: E402  (registration order)
from .hybrid import Hybrid1, Hybrid2
from .twomass import TwoMass
from .twophase import TwoPhase, TwoPhaseResponse

# every other module of this package defines models too: importing it registers them,
# so a new model is one new module
for _module in pkgutil.iter_modules(__path__):
    if not _module.name.startswith("_"):
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["CrashModel", "Parameter", "parameter", "ROLES", "MODELS", "get_model", "resolve",
           "spec_name", "CrashResponse", "TwoPhase", "TwoPhaseResponse"]
for _cls in MODELS.values():
    globals()[_cls.__name__] = _cls
    __all__.append(_cls.__name__)
del _module, _cls
