"""crashctl: lumped-parameter vehicle crash models as python-control systems.

Models of a car hitting a rigid barrier (spring–mass, Kelvin, Maxwell, the two
hybrid spring–spring–damper models, the two-mass model, Burgers and any
model registered in `crashctl.MODELS`) built as python-control transfer
functions and state-space systems from their physical parameters, with exact
crash responses, metrics and energies; readers of crash-test data, fitting,
sweeps and batch work on top.
"""

from . import datasets, models
from .batch import BatchResult, fit_many
from .errors import CrashctlError, CrashDataError, FitError, ModelError
from .filters import cfc_filter, cfc_magnitude
from .fitting import Comparison, FitResult, GoodnessOfFit, compare, fit
from .kinematics import Kinematics
from .metrics import CrashMetrics, crash_metrics
from .models import *  # noqa: F403  (the protocol, the registry, every registered model)
from .pulse import ChannelInfo, Pulse
from .io import read_csv, read_mme, read_nhtsa, write_mme
from .sweep import SweepResult, sweep
from .units import G0, g_to_ms2, kmh, ms2_to_g, to_kmh

__version__ = "0.1.0"

__all__ = ["datasets", "models", "BatchResult", "fit_many", "CrashctlError", "CrashDataError",
           "FitError", "ModelError", "cfc_filter", "cfc_magnitude", "Comparison", "FitResult",
           "GoodnessOfFit", "compare", "fit", "Kinematics", "CrashMetrics", "crash_metrics",
           *models.__all__, "ChannelInfo", "Pulse", "read_csv", "read_mme", "read_nhtsa",
           "write_mme", "SweepResult", "sweep", "G0", "g_to_ms2", "kmh", "ms2_to_g", "to_kmh"]
