"""One table of example models: every registered model has a row.

Tests that hold for every model take their models from here
(``pytest.mark.parametrize("name", CASES)``); `test_model_protocol.py`
fails when a registered model has no row, so a new model is tested
everywhere by adding one.
"""

import crashctl as cc

#: model name -> physical parameters of a plausible car (SI units)
CASES = {
    "spring-mass": dict(k=4e5, m=1500.0),
    "kelvin": dict(k=4e5, c=2e4, m=1500.0),
    "maxwell": dict(k=1e6, c=6e4, m=1500.0),
    "hybrid1": dict(k1=1.3e4, k2=5.8e5, c=1.8e4, m=873.0),
    "hybrid2": dict(k1=1.36e4, k2=5.98e5, c=1.87e4, m=873.0),
    "two-mass": dict(m1=450.0, m2=900.0, k1=1.099e6, k2=6.93e5, c1=1.33e4, c2=9.8e3),
    "burgers": dict(k1=1e6, c1=6e4, k2=5e5, c2=4e4, m=1500.0),
}
#: impact speed of the examples [m/s]
V0 = 15.0


def example(name):
    """The example model of a registered name."""
    return cc.MODELS[name](**CASES[name])
