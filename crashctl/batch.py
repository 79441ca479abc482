"""Fit many crash tests, in parallel, on any `concurrent.futures.Executor`.

`fit_many` reads, prepares and fits each test in a worker and collects one
row per test. It takes any executor — the default process pool of this
machine, a thread pool, or a Dask cluster through
``distributed.Client(...).get_executor()`` — and a failure on one test
(unreadable file, no impact speed, a fit that fails) is recorded with the
file and the reason, never stopping the batch.
"""

import csv
import io
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from .fitting import fit
from .io import atomic, prepare_test, read_test
from .kinematics import Kinematics
from .metrics import COMPARED
from .models.registry import spec_name

__all__ = ["fit_many", "BatchResult"]


def _fit_one(item, model, read_options, prepare_options, fit_options):
    """Read, prepare and fit one test; a row dict (never raises)."""
    name = item if isinstance(item, (str, os.PathLike)) else getattr(item, "source", None)
    row = {"test": str(name) if name is not None else "", "model": spec_name(model)}
    try:
        if isinstance(item, (str, os.PathLike)):
            pulse, _ = read_test(item, **read_options)
            data = prepare_test(pulse, **prepare_options)
        else:
            data = item
        result = fit(model, data, **fit_options)
    except Exception as exc:  # a batch records every failure and goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(status="ok", error="")
    row.update({f"param_{k}": v for k, v in result.parameters.items()})
    if result.coefficients is not None:
        row.update({f"coef_{n}": c for n, c in zip("tuvw", result.coefficients)})
    row.update({k: v for k, v in result.statistics.as_dict().items()})
    for key in COMPARED:
        row[f"test_{key}"] = result.metrics[key]["test"]
        row[f"model_{key}"] = result.metrics[key]["model"]
        row[f"error_{key}_percent"] = result.metrics[key]["error_percent"]
    row["notes"] = "; ".join(result.notes)
    return row


@dataclass(frozen=True)
class BatchResult:
    """One row per test (in input order): parameters, statistics, metrics or the error.

    Attributes
    ----------
    rows : tuple of dict
    """

    rows: tuple

    @property
    def failures(self):
        """The rows of the tests that could not be fitted."""
        return [r for r in self.rows if r["status"] != "ok"]

    @property
    def columns(self):
        cols = []
        for r in self.rows:
            cols += [k for k in r if k not in cols]
        return cols

    def to_csv(self, path=None):
        """Write the table as CSV (atomically) or return it as text when `path` is None.

        Parameters
        ----------
        path : str or path-like, optional
            The file to write.
        """
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, lineterminator="\n")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: r.get(k, "") for k in self.columns})
        return self._write(buf.getvalue(), path)

    def to_json(self, path=None):
        """Write the rows as a JSON list (NaN as null, atomically) or return the text.

        Parameters
        ----------
        path : str or path-like, optional
            The file to write.
        """
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v
        text = json.dumps([{k: clean(v) for k, v in r.items()} for r in self.rows], indent=1)
        return self._write(text + "\n", path)

    @staticmethod
    def _write(text, path):
        if path is None:
            return text
        return str(atomic.write_text(path, text, newline=""))


def _is_results_table(path):
    """Whether a CSV file is a results table a batch wrote (its first columns are ours)."""
    try:
        with open(path, newline="") as fh:
            return fh.readline().startswith("test,model,status,error")
    except (OSError, UnicodeDecodeError):
        return False


def _expand(items):
    """Files from folders: every NHTSA spec, ISO-MME test, CSV table or zip inside.

    A results table written by a batch (e.g. ``--out`` inside the folder) is
    not a test and is skipped.
    """
    out = []
    for item in items:
        if isinstance(item, (str, os.PathLike)) and Path(item).is_dir():
            folder = Path(item)
            specs = sorted(folder.glob("*.EV5")) + sorted(folder.glob("*.ev5"))
            if specs or list(folder.glob("*.mme")):
                out.append(folder)  # a single test folder
                continue
            found = sorted(p for p in folder.iterdir()
                           if (p.suffix.lower() in (".zip", ".ev5", ".mme")
                               or (p.suffix.lower() == ".csv" and not _is_results_table(p)))
                           or (p.is_dir() and (any(p.glob("*.EV5")) or any(p.glob("*.mme")))))
            out += found
        else:
            out.append(item)
    return out


def fit_many(tests, model="hybrid1", *, executor=None, progress=None, read_options=None,
             prepare_options=None, **fit_options):
    """Fit one model to many crash tests.

    Parameters
    ----------
    tests : iterable of path, Pulse or Kinematics
        Files or folders (a folder of tests is expanded: each NHTSA or ISO-MME
        test folder, .EV5, .mme, .zip or .csv inside, except results tables a
        batch wrote) or prepared data.
    model : str, model class or TwoPhase, default 'hybrid1'
        Any model specification `crashctl.fit` takes (``"kelvin+unloading"``,
        ``cc.TwoPhase(cc.Kelvin)``, ...); each row names it canonically.
    executor : concurrent.futures.Executor, optional
        Where the fits run. Default: a process pool with one worker per core.
        A Dask cluster: ``distributed.Client(...).get_executor()``.
    progress : bool or callable, optional
        True: a progress bar on stderr; a callable is called with
        ``(done, total, row)`` after each test. Default: the bar when stderr
        is a terminal.
    read_options, prepare_options : dict, optional
        For reading files (``channel``, ``unit``, ...) and preparing them
        (``cfc``, ``v0``, ``mass``, ``sign``).
    **fit_options
        Passed to `crashctl.fit` (window, objective, ...).

    Returns
    -------
    BatchResult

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
    items = _expand(list(tests))
    for it in items:
        if not isinstance(it, (str, os.PathLike, Kinematics)) and not hasattr(it, "integrate"):
            raise TypeError(f"fit_many takes paths, Pulse or Kinematics objects, got "
                            f"{type(it).__name__}")
    spec_name(model)  # an unknown model is an error of the request, not of each test
    read_options = dict(read_options or {})
    prepare_options = dict(prepare_options or {})
    if progress is None:
        progress = sys.stderr.isatty()
    report = _bar if progress is True else (progress or None)
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=os.cpu_count() or 1)
    rows = [None] * len(items)
    try:
        futures = {executor.submit(_fit_one, it, model, read_options, prepare_options,
                                   fit_options): i for i, it in enumerate(items)}
        for done, fut in enumerate(as_completed(futures), 1):
            i = futures[fut]
            try:
                rows[i] = fut.result()
            except Exception as exc:  # the worker itself died (e.g. a lost cluster node)
                rows[i] = {"test": str(items[i]), "model": spec_name(model),
                           "status": "failed", "error": f"{type(exc).__name__}: {exc}"}
            if report:
                report(done, len(items), rows[i])
    finally:
        if own:
            executor.shutdown()
    if report is _bar and items:
        sys.stderr.write("\n")
    return BatchResult(tuple(rows))


def _bar(done, total, row, width=30):
    filled = int(width * done / max(total, 1))
    failed = "" if row.get("status") == "ok" else f"  (failed: {Path(row['test']).name})"
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total}{failed:<40}")
    sys.stderr.flush()
