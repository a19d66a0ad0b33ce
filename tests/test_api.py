"""The curated public API of ``bayesupdate/__init__.py``: every name resolves, lazily."""

from __future__ import annotations

import importlib
import subprocess
import sys

import bayesupdate


def test_every_public_name_is_the_object_of_its_module():
    for name, module in bayesupdate._API.items():  # noqa: SLF001 - the table under test
        obj = getattr(bayesupdate, name)
        assert obj is getattr(importlib.import_module(f"bayesupdate.{module}"), name), name
    assert set(bayesupdate._API) <= set(bayesupdate.__all__)  # noqa: SLF001


def test_import_is_cheap_and_loads_on_first_use():
    code = ("import sys, bayesupdate; a = 'bayesupdate.estimate.update' in sys.modules; "
            "bayesupdate.update; b = 'bayesupdate.estimate.update' in sys.modules; print(a, b)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_an_unknown_name_is_an_attribute_error():
    try:
        bayesupdate.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("no AttributeError")


def test_update_of_an_unassembled_model_says_what_to_pass():
    import pytest

    from bayesupdate.fem.examples import example

    built = example("planar-truss")  # a Model: elements and parameters, not yet assembled
    pm = built.assemble()
    test = bayesupdate.simulate(pm, [1, 2, 3, 4], 2, rng=0)[0]
    with pytest.raises(TypeError, match=r"pass model\.assemble\(\)") as err:
        bayesupdate.update(built, test)
    assert "\n" not in str(err.value) and "Model" in str(err.value)
    with pytest.raises(TypeError, match="test must be a TestModes"):
        bayesupdate.update(pm, {"frequencies_hz": [1.0]})


def test_a_test_modes_prints_short():
    import numpy as np

    test = bayesupdate.TestModes(np.arange(1.0, 13.0), np.ones((200, 12)) + np.eye(200, 12),
                                 np.arange(200), sigma_omega=0.3, expected_mac=0.999)
    text = str(test)
    assert repr(test) == text and "\n" not in text and len(text) < 160
    assert "12 modes at 200 measured DOFs" in text and "sigma_omega=0.3" in text
    assert "expected_mac=0.999" in text and "..." in text
    assert "perfect data" in str(test.with_noise(None, None))
