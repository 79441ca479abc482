"""Occupant channels of the shipped NHTSA test 10146: the chest X accelerations.

The driver (Hybrid III 50th percentile male) and front passenger (Hybrid
III 5th percentile female) chest X accelerometers, curves 13 and 59 of the
test's EV5 specification, sit beside its vehicle channels in
`crashctl.datasets.path()`; `nhtsa_10146_chest` reads them on the vehicle
pulse's time base, for `crashctl.occupant.fit_occupant`.
"""

from ..errors import CrashDataError
from ..io import builtin, read_nhtsa

__all__ = ["CHEST_CHANNELS", "CHEST_CFC", "nhtsa_10146_chest"]

#: SAE J211-1 channel class for chest accelerations
CHEST_CFC = 180.0

#: NHTSA 10146 chest X channels by seat
CHEST_CHANNELS = {"driver": 13, "passenger": 59}


def nhtsa_10146_chest(seat="driver", *, prepared=True, cfc=CHEST_CFC):
    """The chest X acceleration of an NHTSA 10146 occupant (Hybrid III 50 % driver, 5 % passenger).

    Parameters
    ----------
    seat : {"driver", "passenger"}
        Driver chest X (curve 13) or passenger chest X (curve 59), in g in
        the dummy's local axes, X forward, so a frontal crash decelerates
        the chest with negative values: crashctl's sign, kept as it is.
    prepared : bool, default True
        Remove the pre-impact bias, filter with CFC `cfc` (SAE J211-1: 180
        for the chest) and trim to t >= 0; False gives the raw channel.
    cfc : float, default 180
        Channel frequency class when `prepared`.

    Returns
    -------
    crashctl.Pulse
        10 kHz, on the vehicle pulse's time base.

    Examples
    --------
    >>> from crashctl.datasets.occupants import nhtsa_10146_chest
    >>> chest = nhtsa_10146_chest("passenger")
    >>> chest.channel.name, round(float(-chest.acceleration_g.min()), 1)
    ('PASSENGER CHEST X', 40.6)
    """
    try:
        curve = CHEST_CHANNELS[seat]
    except KeyError:
        raise CrashDataError(f"seat must be one of {', '.join(CHEST_CHANNELS)}, "
                             f"got {seat!r}") from None
    pulse = read_nhtsa(builtin.folder(), curve)
    return pulse.prepare(cfc) if prepared else pulse
