"""The one event finder: exact zeros of expansions and of exactly evaluated functions."""

import numpy as np
import pytest

import crashctl as cc
from crashctl.models import events

from model_cases import CASES, V0, example


def test_expansion_zero_of_a_damped_oscillation_is_exact():
    # x = e^{-a t} sin(w t): the velocity is zero where tan(w t) = w / a
    a, w = 7.0, 40.0
    residues, poles = [-1j], [complex(-a, w)]
    t = events.expansion_zero(residues, poles, 1, 0.0, 0.05)
    assert t == pytest.approx(np.arctan2(w, a) / w, rel=1e-14)


def test_no_sign_change_is_nan():
    assert np.isnan(events.expansion_zero([1.0], [-1.0], 0, 0.0, 1.0))
    assert np.isnan(events.zero_of(lambda x: x + 3, lambda x: 1.0, 0.0, 1.0))


def test_zero_of_refines_to_rounding():
    root = events.zero_of(np.cos, lambda x: -np.sin(x), 1.0, 2.0)
    assert root == pytest.approx(np.pi / 2, abs=1e-15)


@pytest.mark.parametrize("name", CASES)
def test_responses_and_sweeps_find_the_same_events(name):
    model = example(name)
    met = model.crash(V0).metrics
    swept = cc.sweep(name, V0, **CASES[name])
    for key in ("max_crush", "time_of_max_crush", "separation_time", "rebound_velocity",
                "peak_deceleration"):
        assert getattr(swept, key) == pytest.approx(getattr(met, key), rel=1e-9), key


def test_peak_deceleration_of_a_design_that_never_stops_is_exact():
    # a soft damper: the car never stops within the record; its peak comes early
    model = cc.Maxwell(k=1e6, c=1e3, m=1500.0)
    met = model.crash(15.0).metrics
    assert np.isnan(met.time_of_max_crush)
    t = np.linspace(0.0, 0.05, 200_001)
    a = cc.Maxwell.crash_batch(15.0, t, outputs=("acceleration",), **model.parameters)[0]
    assert met.peak_deceleration == pytest.approx(-a.min(), rel=1e-9)
    assert met.time_of_peak_deceleration == pytest.approx(t[np.argmin(a)], abs=1e-6)


def test_a_late_velocity_zero_of_a_near_critical_design_is_found():
    model = cc.Maxwell(k=3626.29, c=1583.35, m=2760.22)
    met = model.crash(14.342).metrics
    swept = cc.sweep("maxwell", 14.342, **model.parameters)
    assert np.isfinite(met.time_of_max_crush)
    assert met.time_of_max_crush == pytest.approx(float(swept.time_of_max_crush), rel=1e-12)


@pytest.mark.parametrize("name", [n for n in CASES if not cc.MODELS[n].measured])
def test_restitution_and_dissipation_stay_physical(name):
    for scale in (1e-6, 1.0):  # nearly elastic and as tabled
        params = {k: (v * scale if k in cc.MODELS[name].parameters_with_role("damping") else v)
                  for k, v in CASES[name].items()}
        met = cc.MODELS[name](**params).crash(V0).metrics
        if np.isfinite(met.restitution):
            assert 0.0 <= met.restitution <= 1.0
            assert met.energy_dissipated >= 0.0


def test_spring_mass_is_exactly_elastic():
    met = cc.SpringMass(k=4e5, m=1500.0).crash(V0).metrics
    assert met.restitution == 1.0 and met.energy_dissipated == 0.0
