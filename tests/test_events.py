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
