"""Barrier force records shipped with crashctl, and the engine channels of test 10146.

``nhtsa_v10146_barrier/v10146_barrier.zip`` holds, unchanged, the EV5
specification of NHTSA test 10146, the Fx channels of its 176 barrier load
cells and the engine X accelerometers 095 (top) and 096 (bottom); see the
``README.md`` beside it. The Camry test 8545 (`crashctl.datasets.camry`)
carries its summed barrier force as a column of its table.
"""

import dataclasses
import functools
import tempfile
from importlib import resources
from pathlib import Path

from ..forces import read_barrier_force
from ..io import read_nhtsa
from ..io.common import _Archive
from .camry import CAMRY_TESTS
from .camry import path as camry_path

__all__ = ["barrier_path", "nhtsa_10146_barrier_force", "nhtsa_10146_engine",
           "camry_8545_barrier_force"]

_FOLDER = "nhtsa_v10146_barrier"
_ARCHIVE = "v10146_barrier.zip"
_ENGINE = {95: "top of engine X", 96: "bottom of engine X (no valid data after 67 ms)"}


def barrier_path():
    """The archive of NHTSA test 10146's barrier load cells (``v10146_barrier.zip``).

    Returns
    -------
    importlib.resources.abc.Traversable
        A `pathlib.Path` when the package is on the file system.

    Examples
    --------
    >>> barrier_path().name
    'v10146_barrier.zip'
    """
    return resources.files(__package__).joinpath(_FOLDER, _ARCHIVE)


@functools.lru_cache(maxsize=1)
def _raw_10146():
    # 176 files to parse: read once; the record is immutable
    with resources.as_file(barrier_path()) as file:
        force = read_barrier_force(file)
    return dataclasses.replace(force, source=f"NHTSA test 10146, 176 barrier load cells "
                                             f"(crashctl.datasets.{_ARCHIVE})")


def nhtsa_10146_barrier_force(*, prepared=True, cfc=60):
    """The barrier force of NHTSA test 10146 (2018 Toyota Camry, 57.09 km/h, 1719 kg).

    The sum of the Fx of the barrier's 176 load cells, each cell's own
    pre-impact offset removed, compression positive.

    Parameters
    ----------
    prepared : bool, default True
        Remove the offset of the sum (mean over t < 0), filter with CFC
        `cfc` and trim to t >= 0 (`BarrierForce.prepare`); False gives the
        sum from t = −50 ms, unfiltered.
    cfc : float, default 60
        Channel frequency class used when `prepared`.

    Returns
    -------
    crashctl.forces.BarrierForce

    Examples
    --------
    >>> f = nhtsa_10146_barrier_force()
    >>> len(f.channels), f.filter_class, round(f.peak_force / 1e3), round(f.impulse() / 1e3, 1)
    (176, 60.0, 678, 32.4)
    """
    force = _raw_10146()
    return force.prepare(cfc) if prepared else force


def nhtsa_10146_engine(channel=95, *, prepared=True, cfc=60):
    """An engine X accelerometer of NHTSA test 10146: 95 top, 96 bottom of the engine.

    Channel 096 ends at 66.9 ms (the specification notes no valid data
    after 67 ms), before the car's maximum crush at 74 ms.

    Parameters
    ----------
    channel : {95, 96}
        Curve number.
    prepared : bool, default True
        Remove the pre-impact bias, filter with CFC `cfc`, trim to t >= 0
        (`Pulse.prepare`); False gives the raw channel.
    cfc : float, default 60
        Channel frequency class used when `prepared`.

    Returns
    -------
    crashctl.Pulse
        With v0 = 57.09 km/h and mass = 1719 kg from the test specification.

    Examples
    --------
    >>> bottom = nhtsa_10146_engine(96)
    >>> bottom.channel.name, round(1e3 * float(bottom.time[-1]), 1)
    ('BOTTOM OF ENGINE X: No valid data after 67ms', 66.9)
    """
    if isinstance(channel, bool) or channel not in _ENGINE:
        raise ValueError(f"channel must be 95 ({_ENGINE[95]}) or 96 ({_ENGINE[96]}), "
                         f"got {channel!r}")
    names = ["v10146.EV5", f"v10146.{channel:03d}"]
    with resources.as_file(barrier_path()) as file, _Archive(file) as archive, \
            tempfile.TemporaryDirectory(prefix="crashctl-datasets-") as tmp:
        archive.extract(names, tmp)
        pulse = read_nhtsa(Path(tmp), channel)
    pulse = dataclasses.replace(pulse, source=f"NHTSA test 10146 channel {channel:03d} "
                                              f"(crashctl.datasets.{_ARCHIVE})")
    return pulse.prepare(cfc) if prepared else pulse


def camry_8545_barrier_force(*, prepared=True):
    """The summed barrier force of NHTSA test 8545 (2014 Toyota Camry, 56.71 km/h, 1664 kg).

    The ``barrier_force_N`` column of the table of `crashctl.datasets.camry_8545`,
    as processed at the source: the rigid barrier's summed load cells,
    compression positive, CFC 60, resampled at 1 kHz, t = −10 … 250 ms.

    Parameters
    ----------
    prepared : bool, default True
        Trim to t >= 0. The offset was removed at the source over a longer
        window than the 10 ms before impact kept here, so, as for the
        pulse, preparing is trimming.

    Returns
    -------
    crashctl.forces.BarrierForce

    Examples
    --------
    >>> f = camry_8545_barrier_force()
    >>> f.filter_class, f.sampling_rate, round(f.peak_force / 1e3)
    (60.0, 1000.0, 916)
    """
    info = CAMRY_TESTS[8545]
    with resources.as_file(camry_path().joinpath(info["file"])) as file:
        force = read_barrier_force(file, time="time_s", force="barrier_force_N", unit="N",
                                   filter_class=60.0, sign=1)
    force = dataclasses.replace(
        force, test="8545",
        source=f"NHTSA test 8545, {info['vehicle']} (crashctl.datasets.camry_8545_barrier_force)",
        history=force.history + ("offset removed at the source (mean over [-20, 0) ms)",
                                 "CFC 60 filter at the source (SAE J211-1)",
                                 "resampled at 1 kHz at the source"))
    return force.trim(0.0) if prepared else force
