"""Loading a script of the repository (``studies/*.py``, ``benchmarks/*.py``) as a module.

The smoke tests of the studies and benchmarks run their ``main(...)`` small, in
the test's process; the scripts are not a package, so they are loaded from
their files.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

#: The repository's root (the folder holding ``studies`` and ``benchmarks``).
ROOT = Path(__file__).resolve().parents[1]


def load_script(relpath: str, name: str, *, register: bool = False) -> ModuleType:
    """Execute the script ``ROOT / relpath`` as a module called ``name``.

    Parameters
    ----------
    relpath : str
        Path from the repository's root, e.g. ``"studies/ladder.py"``.
    name : str
        The module's ``__name__``.
    register : bool
        Put the module in ``sys.modules`` before executing it (a script whose
        dataclasses must resolve their module by name, e.g. to be pickled).

    Returns
    -------
    module
    """
    spec = importlib.util.spec_from_file_location(name, ROOT / relpath)
    mod = importlib.util.module_from_spec(spec)
    if register:
        sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
