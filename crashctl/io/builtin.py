"""Where the crash test shipped with crashctl is, and the name that stands for it.

The files of NHTSA test 10146 are package data of `crashctl.datasets`; the
readers find them here, and `crashctl.datasets` builds on this module, so
neither imports the other's package to locate them.
"""

import atexit
import shutil
import tempfile
from importlib import resources
from pathlib import Path

__all__ = ["BUILTIN", "LABEL", "folder"]

#: the name that stands for the built-in NHTSA test 10146
BUILTIN = "builtin"
#: how the built-in test is described as a source
LABEL = "built-in NHTSA test 10146 (crashctl.datasets.nhtsa_10146)"

_PACKAGE = "crashctl"
_PARTS = ("datasets", "nhtsa_v10146")
_extracted = None


def folder():
    """The folder holding the NHTSA 10146 files (``v10146.EV5``, ``v10146.093``, ...).

    The files are found with `importlib.resources`, so this works from an
    installed wheel too; if the package is not on the file system (a zip
    import) they are copied once to a temporary folder, removed at exit.

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> sorted(p.name for p in folder().iterdir() if p.suffix == ".EV5")
    ['v10146.EV5']
    """
    global _extracted
    # from the top package, not crashctl.datasets, which imports the readers
    data = resources.files(_PACKAGE)
    for part in _PARTS:
        data = data.joinpath(part)
    if isinstance(data, Path):
        return data
    if _extracted is None:
        target = Path(tempfile.mkdtemp(prefix="crashctl-datasets-"))
        atexit.register(shutil.rmtree, target, ignore_errors=True)
        for item in data.iterdir():
            if item.is_file():
                (target / item.name).write_bytes(item.read_bytes())
        _extracted = target
    return _extracted
