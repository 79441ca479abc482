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
``twophase``        `TwoPhase`: any of them loading, then elastic unloading
==================  =====================================================

A crash at impact speed v0 is the free response from x(0) = 0, x'(0) = v0
(equivalently, the impulse response to a momentum m v0).
"""

from .base import ROLES, CrashModel, Parameter, parameter
from .registry import MODELS, get_model, resolve
from .response import CrashResponse
from .elementary import Kelvin, Maxwell, SpringMass  # noqa: E402  (registration order)
from .hybrid import Hybrid1, Hybrid2
from .twomass import TwoMass
from .burgers import Burgers
from .twophase import TwoPhase, TwoPhaseResponse

__all__ = ["CrashModel", "Parameter", "parameter", "ROLES", "MODELS", "get_model", "resolve",
           "CrashResponse", "SpringMass", "Kelvin", "Maxwell", "Hybrid1", "Hybrid2", "TwoMass",
           "Burgers", "TwoPhase", "TwoPhaseResponse"]
