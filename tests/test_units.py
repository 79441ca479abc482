"""Units: conversions and the parser of values typed with their unit."""

import math

import pytest

import crashctl as cc
from crashctl.units import accepted_units, parse_quantity


@pytest.mark.parametrize("text, quantity, si", [
    ("56.5kmh", "speed", 56.5 / 3.6), ("56.5 km/h", "speed", 56.5 / 3.6),
    ("15.7m/s", "speed", 15.7), ("35mph", "speed", 35 * 0.44704), ("35 MPH", "speed", 35 * 0.44704),
    ("1719kg", "mass", 1719.0), ("1.719t", "mass", 1719.0), ("3790lb", "mass", 3790 * 0.45359237),
    ("3790 lbs", "mass", 3790 * 0.45359237),
    ("150ms", "time", 0.15), ("0.15s", "time", 0.15), ("75cm", "length", 0.75),
    ("400kN/m", "stiffness", 4e5), ("20kNs/m", "damping", 2e4), ("45g", "acceleration", 45 * cc.G0),
])
def test_values_with_units(text, quantity, si):
    assert parse_quantity(text, quantity) == pytest.approx(si, rel=1e-15)


def test_mph_and_lb_are_exact_by_definition():
    # 1 mile = 1609.344 m, 1 lb = 0.45359237 kg
    assert parse_quantity("3600mph", "speed") == pytest.approx(1609.344, rel=1e-15)
    assert parse_quantity("1lb", "mass") == 0.45359237
    assert cc.to_kmh(parse_quantity("35mph", "speed")) == pytest.approx(56.327, abs=1e-3)


@pytest.mark.parametrize("text, quantity, units, example", [
    ("56.5", "speed", "km/h, m/s or mph", "56.5kmh"),
    ("1719", "mass", "kg, t or lb", "3790lb"),
    ("0.15", "time", "s or ms", "150ms"),
])
def test_a_bare_number_is_an_error_naming_the_units(text, quantity, units, example):
    with pytest.raises(cc.ModelError) as info:
        parse_quantity(text, quantity)
    message = str(info.value)
    assert f"{text!r} has no unit" in message
    assert units in message and example in message
    assert isinstance(info.value, ValueError)


def test_a_default_unit_still_reads_bare_numbers():
    # the file readers' values, whose unit the file states elsewhere
    assert parse_quantity("15.86", "speed", "m/s") == 15.86
    assert parse_quantity("1719", "mass", "kg") == 1719.0
    assert parse_quantity("3790", "mass", "lb") == pytest.approx(1719.115, abs=1e-3)


@pytest.mark.parametrize("text, quantity, fragment", [
    ("57g", "speed", "unknown unit 'g' for a speed"),
    ("10kg", "speed", "expected km/h, m/s or mph"),
    ("3mph", "mass", "expected kg, t or lb"),
    ("fast", "speed", "cannot read 'fast' as a speed"),
    ("", "mass", "cannot read '' as a mass"),
    ("1e999kmh", "speed", "is not finite"),
])
def test_wrong_values(text, quantity, fragment):
    with pytest.raises(cc.ModelError, match=fragment):
        parse_quantity(text, quantity)


def test_accepted_units():
    assert accepted_units("speed") == "km/h, m/s or mph"
    assert accepted_units("mass") == "kg, t or lb"
    assert accepted_units("time") == "s or ms"


def test_conversions_round_trip():
    assert cc.kmh(cc.to_kmh(12.3)) == pytest.approx(12.3, rel=1e-15)
    assert cc.ms2_to_g(cc.g_to_ms2(45.0)) == pytest.approx(45.0, rel=1e-15)
    assert math.isclose(cc.kmh(36.0), 10.0)
