"""Start-up of the ``crashctl`` command: --help against numpy's import, warm and cold fits.

Times, each in a fresh subprocess and as the median of several runs:

- ``python -c "import numpy"``, the floor any numerical command stands on;
- ``crashctl --help``, which should cost little more (the parser imports no
  numerical module);
- ``crashctl fit builtin`` with the compiled kernels in the cache (warm);
- ``crashctl fit builtin`` with an empty cache (``NUMBA_CACHE_DIR`` set to a
  new folder for each run), the first run after installing, which compiles
  the kernels (cold);
- ``crashctl report`` (the Quick start's main job, into a temporary folder),
  cold and warm: it fits every default model and so compiles more kernels
  than one fit.

Prints each median with its spread and the difference between ``--help``
and the numpy import. Targets: help within 0.5 s of numpy, warm fit under
3 s, cold fit under 20 s.

Run: ``python benchmarks/bench_startup.py`` (``--repeat``, ``--cold-repeat``).
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

TARGETS = {"help - numpy": 0.5, "warm fit": 3.0, "cold fit": 20.0}


def _timed(argv, env=None):
    """Wall time [s] of one run of `argv` in a subprocess; fails loudly if the run fails."""
    start = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr}")
    return elapsed


def _runs(argv, repeat, env=None, fresh_cache=False):
    times = []
    for _ in range(repeat):
        if fresh_cache:
            with tempfile.TemporaryDirectory(prefix="crashctl-bench-cache-") as cache:
                times.append(_timed(argv, dict(env or os.environ, NUMBA_CACHE_DIR=cache)))
        else:
            times.append(_timed(argv, env))
    return times


def _line(label, times):
    spread = f"{min(times):.3f}–{max(times):.3f}" if len(times) > 1 else f"{times[0]:.3f}"
    return f"{label:<26}{statistics.median(times):8.3f} s   (n = {len(times)}, {spread} s)"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of numpy, --help and warm fit")
    ap.add_argument("--cold-repeat", type=int, default=3, help="runs of the cold fit")
    args = ap.parse_args(argv)

    python = sys.executable
    command = [python, "-m", "crashctl"]
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("NUMBA_CACHE_DIR", None)          # the warm runs use the user's own cache
    _timed([*command, "fit", "builtin", "-q"], env)   # fills that cache once

    # interleaved, so that numpy and --help see the same state of a noisy machine
    numpy_times, help_times = [], []
    for _ in range(args.repeat):
        numpy_times += _runs([python, "-c", "import numpy"], 1, env)
        help_times += _runs([*command, "--help"], 1, env)
    warm = _runs([*command, "fit", "builtin"], args.repeat, env)
    cold = _runs([*command, "fit", "builtin", "-q"], args.cold_repeat, env, fresh_cache=True)
    with tempfile.TemporaryDirectory(prefix="crashctl-bench-report-") as out:
        report = [*command, "report", "-q", "--force", "--out", os.path.join(out, "report")]
        report_cold = _runs(report, args.cold_repeat, env, fresh_cache=True)
        _timed(report, env)                   # fills the user's cache with the report's kernels
        report_warm = _runs(report, args.cold_repeat, env)

    print(_line('python -c "import numpy"', numpy_times))
    print(_line("crashctl --help", help_times))
    print(_line("crashctl fit builtin, warm", warm))
    print(_line("crashctl fit builtin, cold", cold))
    print(_line("crashctl report, cold", report_cold))
    print(_line("crashctl report, warm", report_warm))
    results = {"help - numpy": statistics.median(help_times) - statistics.median(numpy_times),
               "warm fit": statistics.median(warm), "cold fit": statistics.median(cold)}
    print(f"--help costs {results['help - numpy']:+.3f} s over the numpy import")
    for key, value in results.items():
        print(f"  {key:<14}{value:8.3f} s  target < {TARGETS[key]:g} s: "
              f"{'met' if value < TARGETS[key] else 'missed'}")


if __name__ == "__main__":
    main()
