"""The shipped chest channels of NHTSA 10146: what they are and how they line up."""

import numpy as np
import pytest

import crashctl as cc
from crashctl.datasets.occupants import CHEST_CFC, CHEST_CHANNELS, nhtsa_10146_chest
from crashctl.filters import cfc_filter


@pytest.mark.parametrize("seat, name, peak_g", [("driver", "DRIVER CHEST X", 39.36),
                                                ("passenger", "PASSENGER CHEST X", 40.61)])
def test_chest_channels_are_read_as_the_specification_lists_them(seat, name, peak_g):
    chest = nhtsa_10146_chest(seat)
    raw = nhtsa_10146_chest(seat, prepared=False)
    assert chest.channel.name == name and chest.channel.code == f"{CHEST_CHANNELS[seat]:03d}"
    assert chest.channel.axis == "XL" and chest.channel.filter_class == CHEST_CFC
    # the raw channel keeps its pre-trigger; the prepared one starts at first contact
    assert raw.time[0] == pytest.approx(-0.05) and raw.time.size == 3500
    assert chest.time[0] == 0.0 and chest.time.size == 3000
    # decelerated in the crash: negative on the dummy's forward X axis
    assert chest.acceleration_g.min() == pytest.approx(-peak_g, abs=0.005)
    assert chest.acceleration_g.max() < 0.25 * peak_g


def test_chests_share_the_vehicle_pulse_time_base():
    vehicle = cc.datasets.nhtsa_10146()
    for seat in CHEST_CHANNELS:
        chest = nhtsa_10146_chest(seat)
        assert np.array_equal(chest.time, vehicle.time)
        assert chest.v0 == vehicle.v0


def test_preparation_is_bias_then_the_chest_filter():
    raw = nhtsa_10146_chest(prepared=False)
    chest = nhtsa_10146_chest()
    pre = raw.time < 0
    a = raw.acceleration - raw.acceleration[pre].mean()
    h = raw.time[1] - raw.time[0]
    expected = cfc_filter(a, h, CHEST_CFC)[~pre]
    assert chest.acceleration == pytest.approx(expected, rel=1e-12, abs=1e-9)
    # another class on request
    assert nhtsa_10146_chest(cfc=60.0).channel.filter_class == 60.0
