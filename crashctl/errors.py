"""The exceptions crashctl raises on purpose.

Every error crashctl raises for a reason a user can act on is a
`CrashctlError`; the command line prints those as one line with exit
status 2 and lets anything else (a bug) show its traceback. The errors
about values are also `ValueError`, so ``except ValueError`` keeps working.

Examples
--------
>>> import crashctl as cc
>>> try:
...     cc.Kelvin(k=-1.0, c=1e4, m=1000.0)
... except cc.CrashctlError as exc:
...     print(type(exc).__name__, "-", exc)
ModelError - k must be a finite positive number, got -1.0
"""

__all__ = ["CrashctlError", "CrashDataError", "ModelError", "FitError"]


class CrashctlError(Exception):
    """Base of every error crashctl raises on purpose."""


class CrashDataError(CrashctlError, ValueError):
    """Malformed or unsuitable crash-test data.

    Attributes
    ----------
    path : str or None
        The file (or archive member, ``archive.zip!member``) at fault.
    line : int or None
        The 1-based line number, where there is one.
    reason : str
        The message without the location.
    """

    def __init__(self, reason, path=None, line=None):
        self.reason = reason
        self.path = None if path is None else str(path)
        self.line = line
        where = self.path or ""
        if line is not None:
            where = f"{where}, line {line}" if where else f"line {line}"
        super().__init__(f"{where}: {reason}" if where else reason)


class ModelError(CrashctlError, ValueError):
    """A model or parameter that cannot be built: a value out of its physical bounds,
    an unknown model name, coefficients no positive parameters realize."""


class FitError(CrashctlError, ValueError):
    """A fit that cannot be set up or run on the data given (window, weights, samples)."""
