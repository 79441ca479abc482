"""A test that no road vehicle's crash looks like is refused before anything is fitted to it."""

import numpy as np
import pytest

import crashctl as cc
from crashctl.io import prepare_test
from crashctl.plausibility import PlausibilityWarning, check_test


@pytest.fixture(scope="module")
def real():
    return cc.datasets.nhtsa_10146()


def variant(real, acceleration=None, time=None, v0=None):
    return cc.Pulse(real.time if time is None else time,
                    real.acceleration if acceleration is None else acceleration,
                    v0=real.v0 if v0 is None else v0, mass=real.mass)


def test_the_built_in_test_is_plausible(real):
    assert check_test(real.integrate()) == []


@pytest.mark.parametrize("make, cause", [
    (lambda r: variant(r, acceleration=np.zeros(r.time.size)), "never decelerates"),
    (lambda r: variant(r, acceleration=np.random.default_rng(0).normal(0, 0.5, r.time.size)),
     "does not stop within its record"),
    (lambda r: variant(r, acceleration=r.acceleration * cc.G0), "faster than it came"),
    (lambda r: variant(r, acceleration=r.acceleration / cc.G0), "unit or sign wrong|acceleration's unit"),
    (lambda r: prepare_test(variant(r), sign=-1), "sign"),
    (lambda r: variant(r, v0=cc.kmh(1e9)), "beyond any vehicle crash test"),
    (lambda r: variant(r, time=r.time * 1e3), "times in ms read as s"),
    (lambda r: variant(r).trim(0.0, 0.040), "record cut before the maximum crush"),
    (lambda r: variant(r).trim(0.0, 0.005), "does not stop"),
    (lambda r: variant(r, acceleration=r.acceleration * 20), "peak deceleration is"),
])
def test_nonsense_is_refused_with_its_likely_cause(real, make, cause):
    pulse = make(real)
    with pytest.raises(cc.CrashDataError, match=cause):
        check_test(pulse.integrate())
    with pytest.raises(cc.CrashDataError, match=cause):
        cc.fit("kelvin", pulse)


def test_a_speed_given_in_kmh_as_ms_is_refused_or_warned(real):
    # 56.5 taken as m/s is 203 km/h: the car does not stop within the record
    with pytest.raises(cc.CrashDataError):
        cc.fit("kelvin", variant(real, v0=56.5))


def test_an_unusual_but_possible_test_warns(real):
    fast = variant(real, acceleration=real.acceleration * 4.0, v0=real.v0 * 2.4)
    with pytest.warns(PlausibilityWarning, match="far above crash-test speeds"):
        found = check_test(fast.integrate())
    assert any("peak deceleration" in w for w in found)


def test_model_kinematics_are_not_held_to_road_vehicle_ranges():
    # a stiff toy structure is a valid model; its response is fitted as it is
    toy = cc.Kelvin(k=1e3, c=10.0, m=1500.0).crash(40.0)
    assert cc.fit("kelvin", toy).parameters["k"] == pytest.approx(1e3, rel=1e-6)
