"""Every public function and method documents each of its parameters.

Public means: named in ``crashctl.__all__`` (functions and classes, with
their public methods) and the public functions of the public modules. A
parameter is documented when its name heads an entry of the docstring's
numpydoc ``Parameters`` section (``name : type`` or ``a, b : type``).
"""

import inspect
import re

import pytest

import crashctl as cc

_SKIP = {"self", "cls"}


def _documented(doc):
    """Names that head an entry of the Parameters (or Other Parameters) section."""
    names = set()
    lines = inspect.cleandoc(doc or "").splitlines()
    inside = False
    for i, line in enumerate(lines):
        if i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip()):
            inside = line.strip() in ("Parameters", "Other Parameters")
            continue
        if inside and line and not line[0].isspace() and not re.fullmatch(r"-{3,}", line):
            head = line.split(" : ")[0] if " : " in line else line
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _callables():
    seen = set()
    for name in cc.__all__:
        obj = getattr(cc, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj) and obj.__module__.startswith("crashctl"):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                func = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
                if inspect.isfunction(func) and (obj, attr) not in seen:
                    seen.add((obj, attr))
                    yield f"{name}.{attr}", func


def _missing(func):
    params = [p for p in inspect.signature(func).parameters.values() if p.name not in _SKIP]
    if not params:
        return []
    documented = _documented(func.__doc__)
    return [p.name for p in params if p.name not in documented]


CALLABLES = dict(_callables())


@pytest.mark.parametrize("name", sorted(CALLABLES))
def test_parameters_are_documented(name):
    func = CALLABLES[name]
    missing = _missing(func)
    assert not missing, f"{name} does not document {', '.join(missing)} in its Parameters section"


def test_the_checker_finds_an_undocumented_parameter():
    def documented(a, b, *args, c=1, **options):
        """Something.

        Parameters
        ----------
        a, b : float
            Two.
        *args
            More.
        c : int, optional
        **options
            Passed on.
        """

    def undocumented(a, b):
        """Something.

        Parameters
        ----------
        a : float
        """

    assert _missing(documented) == []
    assert _missing(undocumented) == ["b"]
