"""Fit many crash tests, in parallel, on any `concurrent.futures.Executor`.

`fit_many` reads, prepares and fits each test in a worker and collects one
row per test. It takes any executor — its own process pool by default, a
thread pool, or a Dask cluster through ``distributed.Client(...).get_executor()``
— and a failure on one test (unreadable file, no impact speed, a fit that
fails) is recorded with the file and the reason, never stopping the batch.
A worker process that dies (killed, out of memory) costs only its tests:
they are tried once more, each alone in a fresh process, and a test that
kills its worker again is a failure row saying so. Ctrl-C stops the batch
with the rows finished so far (`BatchInterrupted`).

Tests come from folders (`find_tests` searches them for every format
crashctl reads), from files, as prepared data, or from a manifest
(`read_manifest`): a table that gives each test its own impact speed, mass
and channel.
"""

import csv
import io
import json
import math
import os
import signal
import sys
from collections import deque
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from .errors import CrashctlError, CrashDataError
from .units import parse_quantity

__all__ = ["fit_many", "BatchResult", "BatchTest", "BatchInterrupted", "find_tests",
           "read_manifest"]

#: the first columns of every results table, in this order (a batch recognises its tables by them)
COLUMNS = ("test", "model", "status", "error", "v0", "mass", "channel")
_TABLE_HEADER = ",".join(COLUMNS[:4])
#: NHTSA channel files, vNNNNN.CCC and the TSV download vNNNNNtsv.CCC, in any case
_NHTSA_CHANNEL = r"^v\d+(tsv)?\.\d{3}$"
_TABLES = (".csv", ".tsv")
_ARCHIVES = (".zip",)


# ---------------------------------------------------------------------------
# what a batch fits

@dataclass(frozen=True)
class BatchTest:
    """One test of a batch with data of its own (a row of a manifest).

    Parameters
    ----------
    path : str or path-like
        The test: any file or folder `crashctl.io.read_test` reads.
    v0 : float, optional
        Impact speed [m/s]; default the file's.
    mass : float, optional
        Test mass [kg]; default the file's.
    channel : int, str or list, optional
        The channel(s) to read; default the batch's.
    line : int, optional
        The manifest line it comes from, for messages.

    Examples
    --------
    >>> from crashctl import datasets
    >>> BatchTest(datasets.path(), v0=15.0, mass=1500.0).v0
    15.0
    """

    path: object
    v0: float | None = None
    mass: float | None = None
    channel: object = None
    line: int | None = field(default=None, compare=False)


def _manifest_value(text, quantity, path, line, column):
    text = text.strip()
    if not text:
        return None
    try:
        value = parse_quantity(text, quantity)
    except ValueError as exc:
        raise CrashDataError(f"column {column!r}: {exc}", path, line) from None
    if not value > 0:
        raise CrashDataError(f"column {column!r}: a {quantity} must be positive, got {text!r}",
                             path, line)
    return value


def parse_channel(text):
    """A channel selection as typed: a curve number, a name, or a comma-separated list of them.

    Parameters
    ----------
    text : str or None
        ``"93"``, ``"93,94"``, ``"10VEHC000000ACXD"``, ``"acceleration"``.

    Returns
    -------
    int, str, list or None
        None for no text; plain numbers become ints, several items a list.

    Raises
    ------
    ValueError
        For a list without items, and for ``time``, which names the time
        column of a table, never an acceleration.

    Examples
    --------
    >>> parse_channel("93,94"), parse_channel("093"), parse_channel("ACXD")
    ([93, 94], 93, 'ACXD')
    """
    if text is None:
        return None
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise ValueError(f"no channel in {text!r}: give a curve number (93), a list (93,94), "
                         "an ISO-MME channel code or a column name")
    if any(t.lower() == "time" for t in items):
        raise ValueError("'time' is the time column of a table, not an acceleration channel; "
                         "give the acceleration's column, an NHTSA curve number or an ISO-MME "
                         "channel code")
    items = [int(t) if t.isdigit() else t for t in items]
    return items[0] if len(items) == 1 else items


def read_manifest(path):
    """The tests a manifest lists, each with its own impact speed, mass and channel.

    A manifest is a CSV table with the columns ``file``, ``v0`` and
    ``mass`` and optionally ``channel`` (any order, any case). Speeds and
    masses carry their units as on the command line (``56.5kmh``,
    ``15.7m/s``, ``35mph``; ``1719kg``, ``1.719t``, ``3790lb``); an empty
    cell takes the file's value. Files are relative to the manifest's
    folder. Blank lines and lines starting with ``#`` are skipped.

    Parameters
    ----------
    path : str or path-like
        The manifest.

    Returns
    -------
    list of BatchTest

    Raises
    ------
    CrashDataError
        For a missing column, an unknown one, a value without a unit or
        with a wrong one, naming the manifest and the line.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = (Path(tmp) / "tests.csv").write_text("file,v0,mass\\nv10146,56.5kmh,1719kg\\n")
    ...     [(t.path.name, round(t.v0, 3), t.mass) for t in read_manifest(Path(tmp) / "tests.csv")]
    [('v10146', 15.694, 1719.0)]
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise CrashDataError("no such file", path) from None
    except UnicodeDecodeError:
        raise CrashDataError("is not a text file (a manifest is a CSV table)", path) from None
    numbered = [(i, line) for i, line in enumerate(text.splitlines(), 1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise CrashDataError("is empty; a manifest is a CSV table with the columns file, v0, "
                             "mass (and optionally channel)", path)
    rows = list(csv.reader([line for _, line in numbered]))
    header = [h.strip().lower() for h in rows[0]]
    known = ("file", "v0", "mass", "channel")
    unknown = [h for h in header if h not in known]
    missing = [h for h in known[:3] if h not in header]
    if unknown or missing or len(set(header)) != len(header):
        raise CrashDataError(
            "a manifest has the columns file, v0, mass and optionally channel"
            + (f"; missing {', '.join(missing)}" if missing else "")
            + (f"; unknown {', '.join(repr(h) for h in unknown)}" if unknown else "")
            + ("; a column is named twice" if len(set(header)) != len(header) else ""),
            path, numbered[0][0])
    tests = []
    for (line, _), cells in zip(numbered[1:], rows[1:]):
        if len(cells) != len(header):
            raise CrashDataError(f"expected {len(header)} cells ({', '.join(header)}), got "
                                 f"{len(cells)}", path, line)
        row = dict(zip(header, cells))
        name = row["file"].strip()
        if not name:
            raise CrashDataError("the file cell is empty", path, line)
        try:
            channel = parse_channel(row.get("channel") or None)
        except ValueError as exc:
            raise CrashDataError(f"column 'channel': {exc}", path, line) from None
        tests.append(BatchTest(path.parent / name,
                               v0=_manifest_value(row["v0"], "speed", path, line, "v0"),
                               mass=_manifest_value(row["mass"], "mass", path, line, "mass"),
                               channel=channel, line=line))
    if not tests:
        raise CrashDataError("lists no tests, only its header", path)
    return tests


def _is_results_table(path):
    """Whether a CSV file is a results table a batch wrote (its first columns are ours)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return fh.readline().startswith(_TABLE_HEADER)
    except (OSError, UnicodeDecodeError):
        return False


def _is_results_json(path):
    try:
        with open(path, encoding="utf-8") as fh:
            rows = json.load(fh)
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(rows, list) and all(isinstance(r, dict) and set(COLUMNS[:3]) <= set(r)
                                          for r in rows)


def _test_folder(entries):
    """What a folder's entries make of it: 'test' (one test), 'specs' (several), or None."""
    import re

    files = [e for e in entries if e.is_file()]
    specs = [f for f in files if f.suffix.lower() in (".ev5", ".mme")]
    if len(specs) > 1:
        return "specs"
    if specs or any(re.match(_NHTSA_CHANNEL, f.name, re.IGNORECASE) for f in files):
        return "test"
    return None


def _search(folder, out):
    try:
        entries = sorted((e for e in folder.iterdir() if not e.name.startswith(".")),
                         key=lambda e: e.name)
    except OSError as exc:
        raise CrashDataError(f"cannot list the folder ({exc.strerror or exc})", folder) from None
    kind = _test_folder(entries)
    if kind == "test":
        out.append(folder)
        return
    for e in entries:
        suffix = e.suffix.lower()
        if e.is_dir():
            _search(e, out)
        elif kind == "specs" and suffix in (".ev5", ".mme"):
            out.append(e)         # several tests side by side, each read from its spec
        elif suffix in _ARCHIVES or (suffix in _TABLES and not _is_results_table(e)):
            out.append(e)


def find_tests(paths):
    """Every crash test in folders: the tests a batch of them fits, in a stable order.

    A folder holding one NHTSA test (a ``vNNNNN.EV5`` spec, channel files
    ``vNNNNN.CCC`` or the TSV download ``vNNNNNtsv.CCC``) or one ISO-MME
    test (``<test>.mme``) is a test; one holding several specs gives each
    spec; any other folder is searched, its subfolders too, for test
    folders, .zip archives and CSV/TSV tables. Names match in any case
    (``V10146.EV5``); hidden files and results tables a batch wrote are
    skipped. Anything that is not a folder is taken as it is.

    Parameters
    ----------
    paths : iterable
        Folders, files, or anything else `fit_many` takes (kept as is).

    Returns
    -------
    list

    Examples
    --------
    >>> from crashctl import datasets
    >>> find_tests([datasets.path()]) == [datasets.path()]
    True
    """
    out = []
    for item in paths:
        if isinstance(item, (str, os.PathLike)) and Path(item).is_dir():
            _search(Path(item), out)
        else:
            out.append(item)
    return out


# ---------------------------------------------------------------------------
# one test, in a worker

def plain_error(exc):
    """The reason a test failed, as a sentence for its row (no Python class names).

    Parameters
    ----------
    exc : BaseException

    Examples
    --------
    >>> plain_error(FileNotFoundError(2, "No such file or directory", "a.csv"))
    'a.csv: No such file or directory'
    >>> plain_error(ZeroDivisionError("division by zero"))
    'crashctl failed unexpectedly (division by zero); please report it'
    """
    if isinstance(exc, OSError) and not isinstance(exc, CrashctlError) and exc.filename:
        text = f"{exc.filename}: {exc.strerror or exc}"
    elif isinstance(exc, (CrashctlError, ValueError, OSError)):
        text = str(exc) or "failed"
    else:  # a bug inside crashctl: say so, and what it said
        text = f"crashctl failed unexpectedly ({exc or 'without a message'}); please report it"
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


def _name(item):
    if isinstance(item, BatchTest):
        return str(item.path)
    if isinstance(item, (str, os.PathLike)):
        return str(item)
    source = getattr(item, "source", None)
    return "" if source is None else str(source)


def _base_row(item, model, prepare_options, read_options):
    own = item if isinstance(item, BatchTest) else BatchTest(None)
    v0 = own.v0 if own.v0 is not None else prepare_options.get("v0")
    mass = own.mass if own.mass is not None else prepare_options.get("mass")
    channel = own.channel if own.channel is not None else read_options.get("channel")
    if isinstance(channel, (list, tuple)):
        channel = "+".join(str(c) for c in channel)
    return {"test": _name(item), "model": model, "status": "failed", "error": "",
            "v0": "" if v0 is None else v0, "mass": "" if mass is None else mass,
            "channel": "" if channel is None else channel}


def _fit_one(item, model, read_options, prepare_options, fit_options):
    """Read, prepare and fit one test; a row dict (never raises for the test's own faults)."""
    from .fitting import fit
    from .io import prepare_test, read_test
    from .models.registry import spec_name

    row = _base_row(item, spec_name(model), prepare_options, read_options)
    try:
        if isinstance(item, (str, os.PathLike, BatchTest)):
            path, read, prepare = item, dict(read_options), dict(prepare_options)
            if isinstance(item, BatchTest):
                path = item.path
                read.update({} if item.channel is None else {"channel": item.channel})
                prepare.update({k: v for k, v in (("v0", item.v0), ("mass", item.mass))
                                if v is not None})
            pulse, _ = read_test(path, **read)
            data = prepare_test(pulse, **prepare)
        else:
            data = item
        result = fit(model, data, **fit_options)
    except Exception as exc:  # a batch records every failure of a test and goes on
        row["error"] = plain_error(exc)
        return row
    channel = getattr(data, "channel", None)
    row.update(status="ok", error="", v0=data.v0, mass=data.mass,
               channel=row["channel"] if channel is None else channel.code)
    row.update({f"param_{k}": v for k, v in result.parameters.items()})
    if result.coefficients is not None:
        row.update({f"coef_{n}": c for n, c in zip("tuvw", result.coefficients)})
    row.update({k: v for k, v in result.statistics.as_dict().items()})
    from .metrics import COMPARED

    for key in COMPARED:
        row[f"test_{key}"] = result.metrics[key]["test"]
        row[f"model_{key}"] = result.metrics[key]["model"]
        row[f"error_{key}_percent"] = result.metrics[key]["error_percent"]
    row["notes"] = "; ".join(result.notes)
    return row


# ---------------------------------------------------------------------------
# the table

def _same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


@dataclass(frozen=True)
class BatchResult:
    """One row per test (in input order): parameters, statistics, metrics or the error.

    Every row starts with ``test``, ``model``, ``status`` (``ok``,
    ``failed`` or ``interrupted``), ``error`` (the reason, a sentence),
    ``v0`` [m/s], ``mass`` [kg] and ``channel``; a fitted test then has its
    parameters (``param_<name>``, SI units), coefficients, goodness of fit
    and metrics.

    Attributes
    ----------
    rows : tuple of dict
    """

    rows: tuple

    @property
    def failures(self):
        """The rows of the tests that could not be fitted (interrupted ones included)."""
        return [r for r in self.rows if r["status"] != "ok"]

    @property
    def interrupted(self):
        """Whether the batch was stopped before every test was tried."""
        return any(r["status"] == "interrupted" for r in self.rows)

    @property
    def columns(self):
        """Column names: the common ones first, then those of the rows in order."""
        cols = list(COLUMNS)
        for r in self.rows:
            cols += [k for k in r if k not in cols]
        return cols

    def to_csv(self, path=None, *, force=False):
        """Write the table as CSV (atomically), or return its text when `path` is None.

        Parameters
        ----------
        path : str or path-like, optional
            The file to write.
        force : bool, default False
            Replace an existing file that is not a results table a batch
            wrote. A test of the batch is never replaced.

        Returns
        -------
        str
            The CSV text, or the path written.

        Raises
        ------
        FileExistsError
            If `path` exists, is not a results table and `force` is not set.
        ValueError
            If `path` is one of the batch's tests.
        """
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: r.get(k, "") for k in self.columns})
        return self._write(buf.getvalue(), path, force, _is_results_table)

    def to_json(self, path=None, *, force=False):
        """Write the rows as a JSON list (NaN as null, atomically), or return the text.

        Parameters
        ----------
        path : str or path-like, optional
            The file to write.
        force : bool, default False
            As for `to_csv`.

        Returns
        -------
        str
            The JSON text, or the path written.
        """
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v
        text = json.dumps([{k: clean(v) for k, v in r.items()} for r in self.rows], indent=1)
        return self._write(text + "\n", path, force, _is_results_json)

    def to_pandas(self):
        """The table as a `pandas.DataFrame`, one row per test, columns as in `to_csv`.

        Examples
        --------
        >>> from concurrent.futures import ThreadPoolExecutor
        >>> import crashctl as cc
        >>> tests = [cc.Kelvin(k=3e5, c=2e4, m=1500.0).crash(15.0)]
        >>> with ThreadPoolExecutor(1) as pool:
        ...     frame = cc.fit_many(tests, model="kelvin", executor=pool, progress=False).to_pandas()
        >>> frame.loc[0, "status"], round(frame.loc[0, "param_k"])
        ('ok', 300000)
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("BatchResult.to_pandas needs pandas: python -m pip install pandas") \
                from None
        return pd.DataFrame([{k: r.get(k) for k in self.columns} for r in self.rows],
                            columns=self.columns)

    def _write(self, text, path, force, ours):
        if path is None:
            return text
        from .io import atomic

        path = Path(path)
        for r in self.rows:
            test = r.get("test")
            if test and Path(test).is_file() and path.exists() and _same_file(test, path):
                raise ValueError(f"{path}: is a test of this batch; a results table never "
                                 "replaces one")
        if path.exists() and not path.is_dir() and not force and not ours(path):
            raise FileExistsError(f"{path}: exists and is not a results table crashctl wrote; "
                                  "refusing to replace it")
        return str(atomic.write_text(path, text, newline=""))


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a batch; `result` holds the rows finished before it.

    The tests not finished are rows with status ``interrupted``.

    Attributes
    ----------
    result : BatchResult
    """

    def __init__(self, result):
        super().__init__("the batch was interrupted")
        self.result = result


# ---------------------------------------------------------------------------
# running the batch

def cpu_count():
    """The CPUs this process may run on (its affinity where the system says).

    Examples
    --------
    >>> cpu_count() >= 1
    True
    """
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _ignore_sigint():
    # Ctrl-C is the parent's to handle: it stops the batch and ends the workers; a worker
    # that took it itself would die with a traceback of its own
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _new_pool(workers):
    return ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)


def _processes(pool):
    return list((getattr(pool, "_processes", None) or {}).values())


def _end_pool(pool, now=False):
    """Shut a pool of our own down; `now` also ends its running workers (Ctrl-C)."""
    processes = _processes(pool)
    pool.shutdown(wait=not now, cancel_futures=True)
    if now:
        for process in processes:
            try:
                process.terminate()
            except (OSError, ValueError, AttributeError):
                pass


def _crash_description(pool, own):
    """How the workers of a broken pool ended: 'killed by SIGKILL', 'exited with status 3'.

    A pool of our own is shut down first, so that its workers have ended.
    """
    processes = _processes(pool)
    if own:
        pool.shutdown(wait=True, cancel_futures=True)
    causes = []
    for process in processes:
        code = getattr(process, "exitcode", None)
        if code is None or code == -signal.SIGTERM:   # the pool ends the others with SIGTERM
            continue
        if code < 0:
            try:
                causes.append(f"killed by {signal.Signals(-code).name}")
            except ValueError:
                causes.append(f"killed by signal {-code}")
        elif code > 0:
            causes.append(f"exited with status {code}")
    return ", ".join(dict.fromkeys(causes))


class _Runner:
    """Runs the tests on a pool, replacing a broken one and retrying what its crash cost."""

    def __init__(self, items, submit, executor, workers, report, base_row):
        self.items, self.submit, self.report, self.base_row = items, submit, report, base_row
        self.rows = [None] * len(items)
        self.cause = ""
        self.done = 0
        self.own = executor is None
        self.workers = workers
        self.pool = _new_pool(workers) if executor is None else executor
        # at most this many tests in flight: when a worker dies, only these are suspects
        self.limit = workers if executor is None else getattr(executor, "_max_workers", None)
        self.running = {}

    def finish(self, i, row):
        self.rows[i] = row
        self.done += 1
        if self.report:
            self.report(self.done, len(self.items), row)

    def drain(self, queue, limit):
        """Run the tests of `queue`; the ones in flight when the pool broke (empty if it did not)."""
        while queue or self.running:
            while queue and (limit is None or len(self.running) < limit):
                i = queue.popleft()
                try:
                    self.running[self.submit(self.pool, self.items[i])] = i
                except BrokenExecutor:
                    queue.appendleft(i)
                    return self._broken()
            done, _ = wait(list(self.running), return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                if isinstance(fut.exception(), BrokenExecutor):
                    broken = True
                    continue
                self._take(fut)
            if broken:
                return self._broken()
        return []

    def _take(self, fut):
        i = self.running.pop(fut)
        exc = fut.exception()
        if isinstance(exc, KeyboardInterrupt):    # a worker took the Ctrl-C
            raise KeyboardInterrupt
        if exc is None:
            self.finish(i, fut.result())
        else:  # the worker could not return (e.g. a lost cluster node)
            row = self.base_row(i)
            row["error"] = f"the worker could not fit it: {plain_error(exc)}"
            self.finish(i, row)

    def _broken(self):
        """Collect what finished before the pool broke; start a fresh pool; the suspects."""
        suspects = []
        for fut in list(self.running):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                self._take(fut)
            else:
                suspects.append(self.running.pop(fut))
        self.cause = _crash_description(self.pool, own=self.own)
        self.pool = _new_pool(self.workers)
        self.own, self.limit = True, self.workers
        return suspects

    def run(self):
        queue = deque(range(len(self.items)))
        suspects = []
        while queue:
            suspects += self.drain(queue, self.limit)
        # each test in flight when a worker died, once more, alone: a second crash is its own
        for i in sorted(suspects):
            if self.drain(deque([i]), 1):
                row = self.base_row(i)
                how = f" ({self.cause})" if self.cause else ""
                row["error"] = (f"the worker process fitting this test crashed{how}, and again "
                                "when it was tried alone in a fresh process (out of memory?)")
                self.finish(i, row)
        return self.rows

    def close(self, now=False):
        if self.own:
            _end_pool(self.pool, now=now)


def fit_many(tests, model="hybrid1", *, executor=None, workers=None, progress=None,
             read_options=None, prepare_options=None, **fit_options):
    """Fit one model to many crash tests.

    Parameters
    ----------
    tests : iterable of path, BatchTest, Pulse or Kinematics
        Files or folders (a folder is searched for tests, see `find_tests`),
        tests with data of their own (`BatchTest`, e.g. from `read_manifest`)
        or prepared data.
    model : str, model class or TwoPhase, default 'hybrid1'
        Any model specification `crashctl.fit` takes (``"kelvin+unloading"``,
        ``cc.TwoPhase(cc.Kelvin)``, ...); each row names it canonically.
    executor : concurrent.futures.Executor, optional
        Where the fits run. Default: a process pool of `workers` processes.
        A Dask cluster: ``distributed.Client(...).get_executor()``.
    workers : int, optional
        Worker processes of the default pool: at most, and by default, one
        per CPU.
    progress : bool or callable, optional
        True: a progress bar on stderr; a callable is called with
        ``(done, total, row)`` after each test. Default: the bar when stderr
        is a terminal.
    read_options, prepare_options : dict, optional
        For reading files (``channel``, ``unit``, ...) and preparing them
        (``cfc``, ``v0``, ``mass``, ``sign``); a `BatchTest`'s own v0, mass
        and channel take precedence.
    **fit_options
        Passed to `crashctl.fit` (window, objective, ...).

    Returns
    -------
    BatchResult

    Raises
    ------
    BatchInterrupted
        On Ctrl-C (a `KeyboardInterrupt`), with the rows finished so far.

    Notes
    -----
    When a worker process of a process pool dies (killed, out of memory),
    the pool is replaced and the batch goes on; the tests that were in
    flight are tried again, each alone in a fresh process, and one that
    crashes its worker again is a failure row that says so.

    Examples
    --------
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> import crashctl as cc
    >>> tests = [cc.Kelvin(k=k, c=2e4, m=1500.0).crash(15.0) for k in (3e5, 6e5)]
    >>> with ThreadPoolExecutor(2) as pool:
    ...     batch = cc.fit_many(tests, model="kelvin", executor=pool, progress=False)
    >>> [(row["model"], round(row["param_k"])) for row in batch.rows]
    [('kelvin', 300000), ('kelvin', 600000)]
    """
    from .kinematics import Kinematics
    from .models.registry import spec_name

    items = find_tests(list(tests))
    for it in items:
        if not isinstance(it, (str, os.PathLike, BatchTest, Kinematics)) and \
                not hasattr(it, "integrate"):
            raise TypeError(f"fit_many takes paths, BatchTest, Pulse or Kinematics objects, got "
                            f"{type(it).__name__}")
    name = spec_name(model)  # an unknown model is an error of the request, not of each test
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers
                                or workers < 1):
        raise ValueError(f"the number of workers must be a whole number of at least 1, "
                         f"got {workers!r}")
    workers = min(int(workers or cpu_count()), cpu_count())
    read_options = dict(read_options or {})
    prepare_options = dict(prepare_options or {})
    if progress is None:
        progress = sys.stderr.isatty()
    report = _bar if progress is True else (progress or None)

    def submit(pool, item):
        return pool.submit(_fit_one, item, model, read_options, prepare_options, fit_options)

    if not items:
        return BatchResult(())
    def base_row(i):
        return _base_row(items[i], name, prepare_options, read_options)

    runner = _Runner(items, submit, executor, workers, report, base_row)
    try:
        rows = runner.run()
    except KeyboardInterrupt:
        runner.close(now=True)
        if report is _bar:
            sys.stderr.write("\n")
        rows = list(runner.rows)
        for i, row in enumerate(rows):
            if row is None:
                rows[i] = base_row(i)
                rows[i].update(status="interrupted",
                               error="not fitted: the batch was interrupted")
        raise BatchInterrupted(BatchResult(tuple(rows))) from None
    runner.close()
    if report is _bar:
        sys.stderr.write("\n")
    return BatchResult(tuple(rows))


def _bar(done, total, row, width=30):
    filled = int(width * done / max(total, 1))
    failed = "" if row.get("status") == "ok" else f"  (failed: {Path(row['test']).name})"
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total}{failed:<40}")
    sys.stderr.flush()
