"""Models saved as JSON and loaded back: every registered model, two-phase models, errors."""

import json

import numpy as np
import pytest

import crashctl as cc
from crashctl.models.serialize import from_dict, load_model, save_model, to_dict, to_json

from model_cases import CASES, example


def models():
    kelvin = example("kelvin")
    return ([example(name) for name in CASES] +
            [cc.TwoPhase(kelvin, k_u=2e6), cc.TwoPhase(kelvin, x_p=0.3),
             cc.TwoPhase(kelvin, k_u=3e6, x_p=0.4), cc.TwoPhase.purely_plastic(kelvin),
             cc.TwoPhase.purely_elastic(example("hybrid1")),
             cc.TwoPhase(example("two-mass"), k_u=5e6), cc.TwoPhase(cc.Burgers),
             cc.TwoPhase(cc.Kelvin), cc.Hybrid1])


def test_every_registered_model_has_a_case_here():
    assert set(CASES) == set(cc.MODELS)


@pytest.mark.parametrize("model", models(), ids=repr)
def test_a_model_round_trips_exactly(model, tmp_path):
    text = to_json(model)
    assert load_model(text) == model
    assert from_dict(json.loads(text)) == model
    path = save_model(model, tmp_path / "car.json")
    assert load_model(path) == model and load_model(str(path)) == model
    assert json.loads(text)["format"] == "crashctl-model"


def test_floats_keep_every_digit_and_the_file_says_its_units():
    car = cc.Hybrid1.from_coefficients(t=-32.75, u=684.60, v=-500.00, m=873.0)
    data = json.loads(to_json(car))
    assert data["units"] == {"k1": "N/m", "k2": "N/m", "c": "N·s/m", "m": "kg"}
    back = load_model(to_json(car, indent=None))
    assert back.parameters == car.parameters
    assert np.array_equal(back.tf().den[0][0], car.tf().den[0][0])
    two = json.loads(to_json(cc.TwoPhase(car, k_u=3e6)))
    assert two["model"] == "hybrid1+unloading" and two["parameters"]["x_p"] is None
    assert two["units"]["k_u"] == "N/m" and two["units"]["x_p"] == "m"


def test_aliases_and_spelling_of_names_are_accepted():
    assert load_model({"model": "Hybrid_1", "parameters": CASES["hybrid1"]}) == example("hybrid1")
    assert load_model({"model": "kelvin-voigt+unloading",
                       "parameters": dict(CASES["kelvin"], k_u=2e6, x_p=None)}) == \
        cc.TwoPhase(example("kelvin"), k_u=2e6)


@pytest.mark.parametrize("data, match", [
    ({"model": "kelvinn", "parameters": {}}, "unknown model 'kelvinn'"),
    ({"model": "warp+unloading", "parameters": {}}, "unknown model 'warp\\+unloading'"),
    ({"model": 3, "parameters": {}}, "'model' must be a model name"),
    ({"model": "kelvin", "parameters": {"k": 4e5, "m": 1500.0}}, "missing c"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], z=1.0)}, "unknown z"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], k=-4e5)}, "k must be"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], c=0.0)}, "c must be"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], m="heavy")}, "m must be a number"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], m=True)}, "m must be a number"),
    ({"model": "kelvin", "parameters": dict(CASES["kelvin"], m=None)}, "m of kelvin"),
    ({"model": "kelvin", "parameters": [1, 2, 3]}, "'parameters' must be an object"),
    ({"model": "kelvin+unloading", "parameters": dict(CASES["kelvin"], k_u=None, x_p=None)},
     "give k_u"),
    ({"model": "kelvin+unloading", "parameters": dict(CASES["kelvin"], k_u=-1.0)}, "k_u must be"),
    ({"model": "kelvin+unloading", "parameters": dict(CASES["kelvin"], x_p=-0.1)}, "x_p must be"),
    ({"model": "kelvin", "parameters": CASES["kelvin"], "plastic": True}, "only a two-phase"),
    ({"model": "kelvin", "parameters": CASES["kelvin"], "colour": "red"}, "unknown field"),
    ({"model": "kelvin", "parameters": CASES["kelvin"], "units": {"k": "kN/m"}}, "must be in N/m"),
    ({"model": "kelvin", "parameters": CASES["kelvin"], "version": 2}, "version 2"),
    ({"model": "kelvin", "parameters": CASES["kelvin"], "format": "other"}, "format 'other'"),
    ([1, 2], "a model is a JSON object"),
])
def test_what_is_not_a_model_is_refused_naming_it(data, match):
    with pytest.raises(cc.ModelError, match=match):
        load_model(data) if isinstance(data, dict) else from_dict(data)


def test_text_and_files_that_are_not_models_are_refused(tmp_path):
    with pytest.raises(cc.ModelError, match="not JSON"):
        load_model('{"model": "kelvin", ')
    with pytest.raises(cc.ModelError, match="cannot read the model file"):
        load_model(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"model": "kelvin", "parameters": {"k": 1.0}}))
    with pytest.raises(cc.ModelError, match="bad.json"):
        load_model(bad)
    with pytest.raises(cc.ModelError, match="only crashctl models"):
        to_json("kelvin")
    with pytest.raises(cc.ModelError, match="reads JSON text"):
        load_model(42)


def test_a_loaded_model_crashes_as_the_saved_one():
    car = cc.TwoPhase(example("hybrid2"), k_u=3e6)
    back = load_model(to_dict(car))
    r, s = car.crash(15.0), back.crash(15.0)
    assert np.array_equal(r.crush, s.crush) and r.restitution == s.restitution
