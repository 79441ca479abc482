"""Two frontal rigid-barrier tests of one Toyota Camry generation (XV50) at two speeds.

NHTSA tests 9692 (2015 Camry, FMVSS 208, 39.6 km/h, 1690 kg) and 8545 (2014
Camry, NCAP, 56.71 km/h, 1664 kg), U.S. government work: the rear-seat
crossmember X pulse (mean of left and right) as processed at the source —
pre-impact bias over [−20, 0) ms removed, CFC 60, resampled at 1 kHz,
t = −10 … 250 ms. One structure at two impact speeds, the data of a
speed-dependent model (`crashctl.fitting.speeds.fit_speeds`). See
``README.md`` in `path()`.
"""

import dataclasses
from importlib import resources

from ..io import read_csv
from ..units import kmh

__all__ = ["path", "camry_9692", "camry_8545", "CAMRY_TESTS"]

#: the tests: file, impact speed [km/h], test mass [kg], vehicle and test type
CAMRY_TESTS = {
    9692: {"file": "nhtsa_9692.csv", "v0_kmh": 39.6, "mass": 1690.0,
           "vehicle": "2015 Toyota Camry", "test": "FMVSS 208 frontal rigid barrier"},
    8545: {"file": "nhtsa_8545.csv", "v0_kmh": 56.71, "mass": 1664.0,
           "vehicle": "2014 Toyota Camry", "test": "NCAP frontal rigid barrier"},
}
_FOLDER = "camry_xv50"
# what the source did to the curves before they were taken
_SOURCE_STEPS = ("bias removed at the source (mean over [-20, 0) ms)",
                 "CFC 60 filter at the source (SAE J211-1)",
                 "mean of left and right rear-seat crossmember X, resampled at 1 kHz at the source")


def path():
    """The folder of the Camry files (``nhtsa_9692.csv``, ``nhtsa_8545.csv``, ``README.md``).

    Returns
    -------
    importlib.resources.abc.Traversable
        A `pathlib.Path` when the package is on the file system.

    Examples
    --------
    >>> sorted(p.name for p in path().iterdir() if p.name.endswith(".csv"))
    ['nhtsa_8545.csv', 'nhtsa_9692.csv']
    """
    return resources.files(__package__).joinpath(_FOLDER)


def _load(test, prepared):
    info = CAMRY_TESTS[test]
    with resources.as_file(path().joinpath(info["file"])) as file:
        pulse = read_csv(file, time="time_s", acceleration="acceleration_g", unit="g",
                         v0=kmh(info["v0_kmh"]), mass=info["mass"])
    channel = pulse.channel.replace(
        name="rear-seat crossmember X, mean of left and right (NHTSA channels 031, 032)",
        axis="X", test=str(test), filter_class=60.0,
        history=pulse.channel.history + _SOURCE_STEPS)
    pulse = dataclasses.replace(
        pulse, channel=channel,
        source=f"NHTSA test {test}, {info['vehicle']} (crashctl.datasets.camry.camry_{test})")
    # the bias was removed at the source over a longer window than the 10 ms
    # of pre-impact record kept here, so preparing is trimming to impact
    return pulse.trim(0.0) if prepared else pulse


def camry_9692(*, prepared=True):
    """NHTSA test 9692: a 2015 Toyota Camry into a rigid barrier at 39.6 km/h, 1690 kg.

    Parameters
    ----------
    prepared : bool, default True
        Trim to t >= 0, which with the processing done at the source (bias
        removed, CFC 60) is the preparation `crashctl.fit` would do; False
        gives the record from t = −10 ms. Fit the latter with
        ``prepare=False``: preparing it again would remove a bias estimated
        from the last 10 ms before impact instead of the source's 20 ms.

    Returns
    -------
    crashctl.Pulse
        Rear-seat crossmember X (mean of left and right), 1 kHz, with
        v0 = 39.6 km/h and mass = 1690 kg.

    Examples
    --------
    >>> pulse = camry_9692()
    >>> round(pulse.metrics.max_crush, 3), round(1e3 * pulse.metrics.time_of_max_crush, 1)
    (0.475, 69.3)
    >>> pulse.channel.filter_class, pulse.is_prepared
    (60.0, True)
    """
    return _load(9692, prepared)


def camry_8545(*, prepared=True):
    """NHTSA test 8545: a 2014 Toyota Camry into a rigid barrier at 56.71 km/h, 1664 kg.

    Parameters
    ----------
    prepared : bool, default True
        As for `camry_9692`.

    Returns
    -------
    crashctl.Pulse
        Rear-seat crossmember X (mean of left and right), 1 kHz, with
        v0 = 56.71 km/h and mass = 1664 kg.

    Examples
    --------
    >>> pulse = camry_8545()
    >>> round(pulse.metrics.max_crush, 3), round(1e3 * pulse.metrics.time_of_max_crush, 1)
    (0.663, 70.9)
    >>> round(pulse.v0 * 3.6, 2), pulse.mass
    (56.71, 1664.0)
    """
    return _load(8545, prepared)
