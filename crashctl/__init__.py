"""crashctl: lumped-parameter vehicle crash models as python-control systems.

Models of a car hitting a rigid barrier (spring–mass, Kelvin, Maxwell, the two
hybrid spring–spring–damper models and the two-mass model) built as
python-control transfer functions and state-space systems from their physical
parameters, with exact crash responses, metrics and energies.
"""

from .kinematics import Kinematics
from .metrics import CrashMetrics, crash_metrics
from .models import (MODELS, CrashModel, CrashResponse, Hybrid1, Hybrid2, Kelvin, Maxwell,
                     SpringMass, TwoMass, get_model)
from .units import G0, g_to_ms2, kmh, ms2_to_g, to_kmh

__version__ = "0.1.0"

__all__ = ["Kinematics", "CrashMetrics", "crash_metrics", "MODELS", "CrashModel",
           "CrashResponse", "Hybrid1", "Hybrid2", "Kelvin", "Maxwell", "SpringMass", "TwoMass",
           "get_model", "G0", "g_to_ms2", "kmh", "ms2_to_g", "to_kmh"]
