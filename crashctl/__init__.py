"""crashctl: lumped-parameter vehicle crash models as python-control systems.

Models of a car hitting a rigid barrier (spring–mass, Kelvin, Maxwell, the two
hybrid spring–spring–damper models and the two-mass model) built as
python-control transfer functions and state-space systems from their physical
parameters, with exact crash responses, metrics and energies.
"""

from . import datasets
from .batch import BatchResult, fit_many
from .filters import cfc_filter, cfc_magnitude
from .fitting import Comparison, FitResult, GoodnessOfFit, compare, fit
from .kinematics import Kinematics
from .metrics import CrashMetrics, crash_metrics
from .errors import CrashctlError, CrashDataError, FitError, ModelError
from .models import (MODELS, Burgers, CrashModel, CrashResponse, Hybrid1, Hybrid2, Kelvin, Maxwell,
                     Parameter, SpringMass, TwoMass, TwoPhase, TwoPhaseResponse, get_model)
from .pulse import ChannelInfo, Pulse
from .readers import read_csv, read_mme, read_nhtsa, write_mme
from .sweep import SweepResult, sweep
from .units import G0, g_to_ms2, kmh, ms2_to_g, to_kmh

__version__ = "0.1.0"

__all__ = ["datasets", "BatchResult", "fit_many", "cfc_filter", "cfc_magnitude", "Comparison", "FitResult", "GoodnessOfFit",
           "compare", "fit", "ChannelInfo", "Pulse", "CrashDataError", "read_csv", "read_mme",
           "read_nhtsa", "write_mme", "SweepResult", "sweep", "TwoPhase", "TwoPhaseResponse", "Kinematics", "CrashMetrics", "crash_metrics", "MODELS", "CrashModel",
           "CrashResponse", "Hybrid1", "Hybrid2", "Kelvin", "Maxwell", "SpringMass", "TwoMass",
           "Burgers", "Parameter", "CrashctlError", "ModelError", "FitError",
           "get_model", "G0", "g_to_ms2", "kmh", "ms2_to_g", "to_kmh"]
