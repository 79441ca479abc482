"""The fitted test: one file gives one answer, and the test is compared at the model's speed."""

import json

import numpy as np
import pytest

import crashctl as cc
from crashctl.cli import main


def test_a_file_read_and_fitted_gives_the_command_lines_answer(capsys):
    path = cc.datasets.path() / "v10146.093"
    api = cc.fit("kelvin", cc.read_nhtsa(path))
    assert main(["fit", str(path), "--model", "kelvin", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    for name, value in api.parameters.items():
        assert cli["parameters"][name] == pytest.approx(value, rel=1e-9)
    # the built-in, prepared pulse is the same test
    builtin = cc.fit("kelvin", cc.datasets.nhtsa_10146())
    assert builtin.parameters == pytest.approx(api.parameters, rel=1e-9)


def test_a_raw_pulse_can_still_be_fitted_as_it_is():
    raw = cc.read_nhtsa(cc.datasets.path() / "v10146.093")
    prepared = cc.fit("kelvin", raw)
    unfiltered = cc.fit("kelvin", raw.trim(0.0), prepare=False)
    assert unfiltered.test.metrics.peak_deceleration > 1.05 * prepared.test.metrics.peak_deceleration


def test_the_test_is_integrated_at_the_speed_the_model_runs_at():
    truth = cc.Kelvin(k=6e5, c=2e4, m=1500.0)
    response = truth.crash(15.0)
    pulse = cc.Pulse(response.time, response.acceleration, v0=15.0, mass=1500.0)
    result = cc.fit("kelvin", pulse, v0=20.0, prepare=False)
    assert result.test.v0 == 20.0
    np.testing.assert_allclose(result.test.velocity[0], 20.0)
    kin = cc.fit("kelvin", response, v0=20.0)
    assert kin.test.v0 == 20.0 and kin.test.velocity[0] == pytest.approx(20.0)


def test_a_free_mass_split_reaches_the_better_two_mass_optimum():
    # on [0, t_m] of the built-in test the usual starts all run into the valley where
    # the coupling goes rigid (cost 0.7485); seeds from fixed splits find 0.6941
    from crashctl.fitting.problem import _Problem, fit_window, objective_weights

    kin = cc.datasets.nhtsa_10146().integrate()
    result = cc.fit("two-mass", kin, window="tm", objective="kinematics")
    (start, stop), _ = fit_window(kin, "tm")
    problem = _Problem(cc.TwoMass, kin.window(start, stop), kin.v0, kin.mass,
                       objective_weights("kinematics", None), None)
    theta = problem.theta_of(result.parameters)
    assert float(problem.cost(np.atleast_2d(theta))[0]) < 0.6942
