"""Two more frontal rigid-barrier tests: a 2012 Hyundai Accent and a 2012 Kia Rio.

NHTSA tests 7504 (2012 Hyundai Accent GLS, NCAP, 56.2 km/h, 1330 kg) and
7751 (2012 Kia Rio LX, NCAP, 56.1 km/h, 1377 kg), U.S. government work:
curve 94, the right rear-seat crossmember X accelerometer, 10 kHz,
t = −0.02 … 0.2999 s (3200 samples), as measured (the data acquisition's
2800 Hz prefilter only, no CFC filter), converted from g to m/s² at the
source. Two sedans of one Hyundai/Kia platform at the NCAP speed, for
measuring the models on more than one test. See ``README.md`` in `path()`.
"""

import dataclasses
from importlib import resources

from ..io import read_csv
from ..units import kmh

__all__ = ["path", "accent_7504", "rio_7751", "FRONTAL_TESTS"]

#: the tests: file, impact speed [km/h], test mass [kg], vehicle and test type
FRONTAL_TESTS = {
    7504: {"file": "nhtsa_7504.csv", "v0_kmh": 56.2, "mass": 1330.0,
           "vehicle": "2012 Hyundai Accent GLS 4-door sedan",
           "test": "NCAP full frontal rigid barrier"},
    7751: {"file": "nhtsa_7751.csv", "v0_kmh": 56.1, "mass": 1377.0,
           "vehicle": "2012 Kia Rio LX 4-door sedan",
           "test": "NCAP full frontal rigid barrier"},
}
_FOLDER = "frontal"
# what was done to the curves before they were taken
_SOURCE_STEPS = ("NHTSA curve 094 (FLRR, XG, G's, PREFIL 2800 Hz, DASTAT AM), "
                 "converted at the source: g × 9.80665 to m/s², sign and time base unchanged",)


def path():
    """The folder of the files (``nhtsa_7504.csv``, ``nhtsa_7751.csv``, ``README.md``).

    Returns
    -------
    importlib.resources.abc.Traversable
        A `pathlib.Path` when the package is on the file system.

    Examples
    --------
    >>> sorted(p.name for p in path().iterdir() if p.name.endswith(".csv"))
    ['nhtsa_7504.csv', 'nhtsa_7751.csv']
    """
    return resources.files(__package__).joinpath(_FOLDER)


def _load(test, prepared, cfc):
    info = FRONTAL_TESTS[test]
    with resources.as_file(path().joinpath(info["file"])) as file:
        pulse = read_csv(file, time="t_s", acceleration="accel_mps2", unit="m/s2",
                         v0=kmh(info["v0_kmh"]), mass=info["mass"])
    channel = pulse.channel.replace(
        code="094", name="RIGHT REAR SEAT CROSSMEMBER X", location="FLRR", axis="XG",
        test=str(test), status="P", history=pulse.channel.history + _SOURCE_STEPS)
    pulse = dataclasses.replace(
        pulse, channel=channel,
        source=f"NHTSA test {test}, {info['vehicle']} (crashctl.datasets.frontal)")
    # unfiltered with 20 ms before impact, like the built-in NHTSA 10146:
    # preparing is the same bias removal, CFC filter and trim
    return pulse.prepare(cfc) if prepared else pulse


def accent_7504(*, prepared=True, cfc=60):
    """NHTSA test 7504: a 2012 Hyundai Accent into a rigid barrier at 56.2 km/h, 1330 kg.

    Parameters
    ----------
    prepared : bool, default True
        Remove the pre-impact bias (mean over t < 0), filter with CFC `cfc`
        and trim to t >= 0 (`Pulse.prepare`); False gives the record as
        measured, t = −0.02 … 0.2999 s.
    cfc : float, default 60
        Channel frequency class used when `prepared`.

    Returns
    -------
    crashctl.Pulse
        Right rear-seat crossmember X (NHTSA curve 094), 10 kHz, with
        v0 = 56.2 km/h and mass = 1330 kg.

    Examples
    --------
    >>> raw = accent_7504(prepared=False)
    >>> len(raw.time), round(raw.v0 * 3.6, 1), raw.mass, raw.channel.filter_class
    (3200, 56.2, 1330.0, None)
    >>> pulse = accent_7504()
    >>> round(pulse.metrics.max_crush, 3), round(1e3 * pulse.metrics.time_of_max_crush, 1)
    (0.539, 61.5)
    >>> pulse.channel.filter_class, pulse.is_prepared
    (60.0, True)
    """
    return _load(7504, prepared, cfc)


def rio_7751(*, prepared=True, cfc=60):
    """NHTSA test 7751: a 2012 Kia Rio into a rigid barrier at 56.1 km/h, 1377 kg.

    Parameters
    ----------
    prepared : bool, default True
        As for `accent_7504`.
    cfc : float, default 60
        As for `accent_7504`.

    Returns
    -------
    crashctl.Pulse
        Right rear-seat crossmember X (NHTSA curve 094), 10 kHz, with
        v0 = 56.1 km/h and mass = 1377 kg.

    Examples
    --------
    >>> raw = rio_7751(prepared=False)
    >>> len(raw.time), round(raw.v0 * 3.6, 1), raw.mass
    (3200, 56.1, 1377.0)
    >>> pulse = rio_7751()
    >>> round(pulse.metrics.max_crush, 3), round(1e3 * pulse.metrics.time_of_max_crush, 1)
    (0.574, 65.3)
    """
    return _load(7751, prepared, cfc)
