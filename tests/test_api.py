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
