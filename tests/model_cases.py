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

#: nonlinear laws (`crashctl.models.nonlinear`): name -> parameters of a plausible car
NONLINEAR_CASES = {
    "power-law": dict(k=8e5, n=1.5, c=5e3, m=1500.0),
    "two-stage": dict(k1=2e5, k2=1.2e6, d1=0.3, c=1e4, m=1500.0),
    "three-stage": dict(k1=3e5, k2=1e6, k3=4e5, d1=0.2, d2=0.45, c=8e3, m=1500.0),
    "rate-damper": dict(k=4e5, c=2e4, alpha=0.5, m=1500.0),
    "tabulated": dict(crush=(0.0, 0.2, 0.6), force=(0.0, 1e5, 3e5), m=1500.0),
}


def nonlinear_example(name):
    """The example law of a registered nonlinear name."""
    return cc.MODELS[name](**NONLINEAR_CASES[name])
