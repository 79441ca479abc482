"""Outputs that appear whole or not at all.

Every file and folder crashctl writes is first written to a uniquely named
hidden sibling of its target (``.name.<random>.tmp``) and then renamed into
place. The sibling is in the same folder, hence on the same file system, so
the rename is atomic: a reader sees the old output or the new one, never a
part of it, and an exception (or Ctrl-C) while writing leaves the old output
as it was and no temporary file behind.

New files and folders get the permissions the user's umask gives, as those
made by `open` and `os.mkdir` do (`tempfile.mkstemp` and `tempfile.mkdtemp`
would make them private to their owner).

Examples
--------
>>> import tempfile, pathlib
>>> tmp = tempfile.TemporaryDirectory()
>>> target = pathlib.Path(tmp.name) / "result.txt"
>>> _ = write_text(target, "first\\n")
>>> try:
...     with atomic_file(target) as fh:
...         _ = fh.write("half a res")
...         raise RuntimeError("interrupted")
... except RuntimeError:
...     pass
>>> target.read_text()
'first\\n'
>>> sorted(p.name for p in pathlib.Path(tmp.name).iterdir())
['result.txt']
>>> tmp.cleanup()
"""

import errno
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_file", "write_text", "write_bytes", "replace_folder", "savefig"]

# a clash of 48 random bits is all but impossible; the bound only stops a
# folder that refuses every new name from looping forever
_ATTEMPTS = 100


def _target(path):
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise ValueError(f"{str(path)!r} does not name a file or folder to write")
    return path


def _sibling(path, tag):
    return path.with_name(f".{path.name}.{secrets.token_hex(6)}.{tag}")


def _missing_folder(path):
    # the error plain open(path, "w") would give, naming the target, not the temporary file
    return FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))


def _open_new(path, mode, encoding, newline):
    """A new temporary file beside `path`, opened for writing, and its name."""
    for _ in range(_ATTEMPTS):
        tmp = _sibling(path, "tmp")
        try:
            # mode "x" creates the file with 0o666 minus the umask, and never reuses one
            return open(tmp, "x" + mode[1:], encoding=encoding, newline=newline), tmp
        except FileExistsError:
            continue
        except FileNotFoundError:
            raise _missing_folder(path) from None
    raise FileExistsError(f"could not create a temporary file beside {path}")


def _new_folder(path):
    """A new, uniquely named temporary folder beside `path`."""
    for _ in range(_ATTEMPTS):
        tmp = _sibling(path, "tmp")
        try:
            os.mkdir(tmp)
            return tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temporary folder beside {path}")


@contextmanager
def atomic_file(path, mode="w", *, encoding=None, newline=None):
    """Write a file through a temporary sibling that replaces `path` only when complete.

    Parameters
    ----------
    path : str or path-like
        The file to write. Its folder must exist.
    mode : {'w', 'wb'}
        Text or binary.
    encoding, newline : str, optional
        As for `open`, text mode only.

    Yields
    ------
    file object
        Open on a new temporary file in the folder of `path`; write to it,
        but do not close it.

    Raises
    ------
    FileNotFoundError
        If the folder of `path` does not exist.
    ValueError
        For a mode other than 'w' and 'wb', or an encoding or newline in
        binary mode.

    Notes
    -----
    When the block ends normally the file is flushed, synced to the disk and
    renamed onto `path` (`os.replace`), replacing any file there. When the
    block raises (KeyboardInterrupt included) the temporary file is removed,
    `path` is left untouched and the exception propagates. The new file has
    the permissions the umask gives, not those of the file it replaces.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> target = pathlib.Path(tmp.name) / "table.csv"
    >>> with atomic_file(target, newline="") as fh:
    ...     _ = fh.write("time,acceleration\\r\\n")
    >>> target.read_bytes()
    b'time,acceleration\\r\\n'
    >>> tmp.cleanup()
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    if mode == "wb" and (encoding is not None or newline is not None):
        raise ValueError("binary mode takes no encoding or newline")
    path = _target(path)
    fh, tmp = _open_new(path, mode, encoding, newline)
    try:
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text(path, text, *, encoding="utf-8", newline=None):
    """Write `text` to the file `path` atomically (see `atomic_file`).

    Parameters
    ----------
    path : str or path-like
    text : str
    encoding : str, default 'utf-8'
    newline : str, optional
        As for `open`: None writes ``\\n`` as the platform's line ending,
        ``''`` writes the text as it is.

    Returns
    -------
    pathlib.Path
        `path`.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> write_text(pathlib.Path(tmp.name) / "notes.txt", "57.09 km/h").read_text()
    '57.09 km/h'
    >>> tmp.cleanup()
    """
    with atomic_file(path, "w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path, data):
    """Write `data` to the file `path` atomically (see `atomic_file`).

    Parameters
    ----------
    path : str or path-like
    data : bytes-like

    Returns
    -------
    pathlib.Path
        `path`.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> write_bytes(pathlib.Path(tmp.name) / "raw.bin", b"\\x00\\x01").read_bytes()
    b'\\x00\\x01'
    >>> tmp.cleanup()
    """
    with atomic_file(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def _is_empty_folder(path):
    return not any(path.iterdir())


def _check_folder(target, replaceable, *, again=False):
    """Raise FileExistsError unless `target` is absent or a folder that may be replaced."""
    if not os.path.lexists(target):
        return
    if not target.is_dir():
        raise FileExistsError(f"{target} exists and is a file, not a folder written by "
                              f"crashctl; it was not replaced: choose another folder")
    if replaceable(target):
        return
    if again:
        raise FileExistsError(f"{target} changed while the new output was written: it now "
                              f"holds files not written by crashctl; it was not replaced and "
                              f"the new output was discarded: choose another folder")
    raise FileExistsError(f"{target} exists and was not written by crashctl; it was not "
                          f"replaced: choose another folder")


def _remove(path):
    if path.is_symlink() or not path.is_dir():
        path.unlink()
    else:
        shutil.rmtree(path, ignore_errors=True)


def _swap(new, target):
    """Rename the folder `new` to `target`, removing what was there only once it is in place."""
    if not os.path.lexists(target):
        os.rename(new, target)
        return
    for _ in range(_ATTEMPTS):
        old = _sibling(target, "old")
        if not os.path.lexists(old):
            break
    else:
        raise FileExistsError(f"could not find a free name beside {target}")
    os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException as exc:
        try:
            os.rename(old, target)
        except OSError:
            raise OSError(f"{target} could not be replaced, and its previous contents could "
                          f"not be moved back from {old}") from exc
        raise
    _remove(old)


@contextmanager
def replace_folder(target, *, replaceable=None):
    """Build a folder in a temporary sibling, then put it in the place of `target`.

    Parameters
    ----------
    target : str or path-like
        The folder to write. Missing parent folders are created.
    replaceable : callable, optional
        ``replaceable(folder) -> bool``: whether an existing folder at
        `target` may be replaced, typically because it holds an earlier
        output of crashctl. Default: only an empty folder may be.

    Yields
    ------
    pathlib.Path
        A new, empty temporary folder beside `target`, to write the output
        into.

    Raises
    ------
    FileExistsError
        If `target` is a file, or a folder that is not `replaceable`: before
        the block runs and, checked again, before the swap (so files put
        into `target` meanwhile are not lost). `target` is then untouched.

    Notes
    -----
    When the block ends normally an existing `target` is renamed away, the
    new folder renamed into its place and the old one removed only then; if
    the second rename fails the old folder is put back. When the block
    raises (KeyboardInterrupt included) the temporary folder is removed,
    `target` is left untouched and the exception propagates. Each rename is
    atomic, the swap as a whole is not: for a moment `target` is absent.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> tmp = tempfile.TemporaryDirectory()
    >>> target = pathlib.Path(tmp.name) / "report"
    >>> def ours(folder):
    ...     return (folder / "results.json").exists()
    >>> for run in ("first", "second"):
    ...     with replace_folder(target, replaceable=ours) as folder:
    ...         _ = (folder / "results.json").write_text(run)
    >>> (target / "results.json").read_text()
    'second'
    >>> sorted(p.name for p in pathlib.Path(tmp.name).iterdir())
    ['report']
    >>> tmp.cleanup()
    """
    target = _target(target)
    allowed = _is_empty_folder if replaceable is None else replaceable
    _check_folder(target, allowed)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_folder(target)
    try:
        yield tmp
        _check_folder(target, allowed, again=True)
        _swap(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def savefig(fig, path, **kwargs):
    """Save a matplotlib figure to `path` atomically (see `atomic_file`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Left open: closing it is the caller's business.
    path : str or path-like
        The image file; its suffix gives the format (``.png``, ``.pdf``,
        ``.svg``, ...), png when it has none.
    **kwargs
        Passed to `matplotlib.figure.Figure.savefig` (``dpi``,
        ``bbox_inches``, ``format`` to override the suffix, ...).

    Returns
    -------
    pathlib.Path
        `path`.

    Raises
    ------
    ValueError
        For a format matplotlib cannot write; no file is left behind.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from matplotlib.figure import Figure
    >>> fig = Figure()
    >>> _ = fig.add_subplot().plot([0.0, 0.1], [0.0, -45.0])
    >>> tmp = tempfile.TemporaryDirectory()
    >>> out = savefig(fig, pathlib.Path(tmp.name) / "pulse.png", dpi=50)
    >>> out.read_bytes()[1:4]
    b'PNG'
    >>> tmp.cleanup()
    """
    path = _target(path)
    kwargs.setdefault("format", path.suffix[1:].lower() or "png")
    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, **kwargs)
    return path
