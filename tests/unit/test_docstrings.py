"""Every public name of ``import gaitsynth as gs`` is documented; functions in numpydoc form."""

import inspect

import pytest

import gaitsynth as gs

PUBLIC = [n for n in gs.__all__ if n != "__version__"]


def test_all_lists_only_what_exists():
    assert len(PUBLIC) == len(set(PUBLIC))
    for name in PUBLIC:
        assert hasattr(gs, name), name


@pytest.mark.parametrize("name", PUBLIC)
def test_public_name_has_a_docstring(name):
    obj = getattr(gs, name)
    doc = inspect.getdoc(obj if (inspect.isclass(obj) or callable(obj)) else type(obj))
    assert doc and len(doc) >= 30, f"{name} has no real docstring"
    if inspect.isfunction(obj):
        for section in ("Parameters", "Returns"):
            assert f"{section}\n----" in doc, f"{name}: no numpydoc {section} section"
        source = inspect.getsource(obj)
        if "GaitsynthError" in source or "raise " in source:
            assert "Raises\n----" in doc, f"{name} raises but has no Raises section"
