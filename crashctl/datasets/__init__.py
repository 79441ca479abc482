"""Crash-test data shipped with crashctl.

``nhtsa_v10146``: NHTSA test 10146, a 2018 Toyota Camry LE in the NCAP full
frontal rigid-barrier test at 57.09 km/h, test weight 1719 kg, sampled at
10 kHz from -0.05 to 0.2999 s. Seven channels of the EV5 ASCII download are
included: the rear-seat crossmember X accelerometers 093 (left), 094 (right)
and their redundant twins 099, 100, the engine-top X accelerometer 095, and
the driver and passenger chest X accelerometers 013 and 059
(`crashctl.datasets.occupants`).
NHTSA data is U.S. government work. See ``README.md`` in `path()`.

``camry_xv50``: two frontal rigid-barrier tests of one Toyota Camry body
generation, NHTSA 9692 at 39.6 km/h and 8545 at 56.71 km/h (`camry_9692`,
`camry_8545`), for models across impact speeds; see `crashctl.datasets.camry`.
Test 8545 also gives its summed barrier force (`camry_8545_barrier_force`).

``frontal``: NHTSA 7504 (2012 Hyundai Accent, 56.2 km/h, 1330 kg) and 7751
(2012 Kia Rio, 56.1 km/h, 1377 kg), right rear-seat crossmember X, 10 kHz,
unfiltered (`accent_7504`, `rio_7751`); see `crashctl.datasets.frontal`.

``nhtsa_v10146_barrier``: the barrier side of test 10146, an archive of the
Fx channels of its 176 barrier load cells with the EV5 specification, and
the engine X accelerometers 095 (top) and 096 (bottom):
`nhtsa_10146_barrier_force`, `nhtsa_10146_engine`, `barrier_path`; see
`crashctl.datasets.barrier`.
"""

from ..io import builtin, read_nhtsa
from .barrier import (barrier_path, camry_8545_barrier_force, nhtsa_10146_barrier_force,
                      nhtsa_10146_engine)
from .camry import camry_8545, camry_9692
from .frontal import accent_7504, rio_7751

__all__ = ["path", "nhtsa_10146", "camry_9692", "camry_8545", "accent_7504", "rio_7751",
           "barrier_path", "nhtsa_10146_barrier_force", "nhtsa_10146_engine", "camry_8545_barrier_force"]


def path():
    """The folder holding the NHTSA 10146 files (see `crashctl.io.builtin.folder`).

    Returns
    -------
    pathlib.Path

    Examples
    --------
    >>> sorted(p.name for p in path().iterdir() if p.suffix == ".EV5")
    ['v10146.EV5']
    """
    return builtin.folder()


def nhtsa_10146(channel=93, *, prepared=True, cfc=60, average=False):
    """The crash pulse of NHTSA test 10146 (2018 Toyota Camry, 57.09 km/h, 1719 kg).

    Parameters
    ----------
    channel : int, str or list, default 93
        Curve number: 93 / 94 left / right rear-seat crossmember X, 99 / 100
        their redundant twins, 95 top of engine X; or a description
        substring; None selects the primary crossmember channels 93 and 94.
    prepared : bool, default True
        Remove the pre-impact bias (mean over t < 0), filter with CFC `cfc`
        and trim to t >= 0 (`Pulse.prepare`); False gives the raw channel.
    cfc : float, default 60
        Channel frequency class used when `prepared`.
    average : bool, default False
        Average the selected channels sample by sample (with ``channel=None``:
        the mean of 93 and 94).

    Returns
    -------
    crashctl.pulse.Pulse
        With v0 = 57.09 km/h and mass = 1719 kg from the test specification.

    Examples
    --------
    >>> pulse = nhtsa_10146()
    >>> round(pulse.metrics.max_crush, 2), round(pulse.metrics.peak_deceleration_g)
    (0.75, 45)
    """
    pulse = read_nhtsa(path(), channel, average=average)
    return pulse.prepare(cfc) if prepared else pulse
