"""Moved to `crashctl.io`; kept only until the modules importing it from here are updated."""
from .errors import CrashDataError  # noqa: F401
from .io import BUILTIN, prepare_test, read_csv, read_mme, read_nhtsa, read_test, write_mme  # noqa: F401
