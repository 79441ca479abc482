"""crashctl: lumped-parameter vehicle crash models as python-control systems.

Models of a car hitting a rigid barrier (spring–mass, Kelvin, Maxwell, the two
hybrid spring–spring–damper models, the two-mass model, Burgers and any
model registered in `crashctl.MODELS`) built as python-control transfer
functions and state-space systems from their physical parameters, with exact
crash responses, metrics and energies; readers of crash-test data, fitting,
sweeps and batch work on top.

The names below are imported when first used (PEP 562), so that
``import crashctl`` — and the ``crashctl`` command's start — does not pay
for python-control, SciPy, matplotlib and numba before they are needed.
"""

import importlib
import importlib.util
import sys
import types

__version__ = "0.1.0"

#: public name -> the submodule that defines it
_EXPORTS = {
    "BatchResult": "batch", "fit_many": "batch",
    "CrashctlError": "errors", "CrashDataError": "errors", "FitError": "errors",
    "ModelError": "errors",
    "cfc_filter": "filters", "cfc_magnitude": "filters",
    "BarrierForce": "forces", "read_barrier_force": "forces", "ForceDeflection": "forces",
    "force_deflection": "forces", "plot_force_deflection": "forces",
    "NonlinearModel": "models.nonlinear", "NonlinearResponse": "models.nonlinear",
    "PowerLaw": "models.nonlinear", "TwoStage": "models.nonlinear",
    "ThreeStage": "models.nonlinear", "RateDamper": "models.nonlinear",
    "Tabulated": "models.nonlinear",
    "Occupant": "occupant", "OccupantResponse": "occupant", "OccupantFit": "occupant",
    "fit_occupant": "occupant",
    "OLCResult": "severity", "PulseSeverity": "severity", "pulse_severity": "severity",
    "occupant_load_criterion": "severity", "olc": "severity",
    "equivalent_square_wave": "severity", "mean_deceleration_to_stop": "severity",
    "time_to_zero_velocity": "severity",
    "Comparison": "fitting", "FitResult": "fitting", "GoodnessOfFit": "fitting",
    "compare": "fitting", "fit": "fitting", "FitFailure": "fitting",
    "fit_speeds": "fitting", "SpeedFit": "fitting",
    "collide": "collision", "RIGID_BARRIER": "collision", "CollisionResponse": "collision",
    "CollisionSystem": "collision", "VehicleResponse": "collision",
    "collision_metrics": "collision", "CollisionMetrics": "collision",
    "VehicleMetrics": "collision",
    "load_model": "models.serialize", "save_model": "models.serialize",
    "PlausibilityWarning": "plausibility",
    "Kinematics": "kinematics",
    "CrashMetrics": "metrics", "crash_metrics": "metrics",
    "ChannelInfo": "pulse", "Pulse": "pulse",
    "read_csv": "io", "read_mme": "io", "read_nhtsa": "io", "write_mme": "io",
    "SweepResult": "sweep", "sweep": "sweep",
    "G0": "units", "g_to_ms2": "units", "kmh": "units", "ms2_to_g": "units", "to_kmh": "units",
}
#: the names before and after the models' (the protocol, the registry, every registered model)
_BEFORE_MODELS = ["datasets", "models", "BatchResult", "fit_many", "CrashctlError",
                  "CrashDataError", "FitError", "ModelError", "cfc_filter", "cfc_magnitude",
                  "Comparison", "FitResult", "GoodnessOfFit", "compare", "fit", "Kinematics",
                  "CrashMetrics", "crash_metrics"]
_AFTER_MODELS = ["ChannelInfo", "Pulse", "read_csv", "read_mme", "read_nhtsa", "write_mme",
                 "BarrierForce", "read_barrier_force", "ForceDeflection", "force_deflection",
                 "plot_force_deflection",
                 "NonlinearModel", "NonlinearResponse", "PowerLaw", "TwoStage", "ThreeStage",
                 "RateDamper", "Tabulated",
                 "Occupant", "OccupantResponse", "OccupantFit", "fit_occupant",
                 "OLCResult", "PulseSeverity", "pulse_severity", "occupant_load_criterion",
                 "olc", "equivalent_square_wave", "mean_deceleration_to_stop",
                 "time_to_zero_velocity",
                 "SweepResult", "sweep", "G0", "g_to_ms2", "kmh", "ms2_to_g", "to_kmh",
                 "FitFailure", "fit_speeds", "SpeedFit", "collide", "RIGID_BARRIER",
                 "CollisionResponse", "CollisionSystem", "VehicleResponse", "collision_metrics",
                 "CollisionMetrics", "VehicleMetrics", "load_model", "save_model",
                 "PlausibilityWarning"]


class _Package(types.ModuleType):
    """The package module: a submodule named like a function keeps that name for the function."""

    def __setattr__(self, name, value):
        # Importing crashctl.sweep binds the module to the name 'sweep' here, where the
        # function sweep belongs (as `from .sweep import sweep` left it before).
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name) == name:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def _submodule(name):
    return importlib.import_module(f"{__name__}.{name}")


def __getattr__(name):
    if name == "__all__":
        value = [*_BEFORE_MODELS, *_submodule("models").__all__, *_AFTER_MODELS]
    elif name in _EXPORTS:
        value = getattr(_submodule(_EXPORTS[name]), name)
    elif name.startswith("__"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    elif importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return _submodule(name)
    else:
        models = _submodule("models")
        if name not in models.__all__:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(models, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__getattr__("__all__")))
