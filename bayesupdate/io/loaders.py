"""Where models and cases come from: built-in examples, matrix cases, files.

:func:`load_model` accepts a built-in example name (``planar-truss``,
``ladder-frame``, ``shear-building``) or a matrix case directory.
:func:`load_case` accepts a matrix case directory or a TOML case file.  Both raise
:class:`~bayesupdate.errors.InputError` with one line naming the problem.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import InputError
from ..fem.parametric import ParametricModel
from .matrixcase import read_matrix_case

__all__ = ["load_model", "load_case", "example_names", "parse_truth_args", "check_model_test",
           "MIN_BEST_MAC"]

#: A test whose best-correlated mode has a MAC below this with every model mode of
#: the initial model is refused as not this model's test (a truss test on the ladder
#: frame: best 0.59; the shipped cases: 1.00, the worst legitimate mode 0.81).
MIN_BEST_MAC = 0.7


def parse_truth_args(items) -> dict[str, float]:
    """``--truth name=value ...`` as a dict; a malformed or non-finite item is an InputError."""
    import math

    out: dict[str, float] = {}
    for item in items or ():
        name, sep, val = str(item).partition("=")
        try:
            if not sep:
                raise ValueError
            value = float(val)
        except ValueError:
            raise InputError(f"--truth {item!r}: expected name=value") from None
        if not math.isfinite(value):
            raise InputError(f"--truth {item!r}: the value must be finite")
        out[name.strip()] = value
    return out


def example_names() -> list[str]:
    """Names of the built-in examples."""
    from ..fem.examples import EXAMPLES

    return sorted(EXAMPLES)


def load_model(spec: str | os.PathLike) -> ParametricModel:
    """A parametric model from an example name or a matrix case directory."""
    text = str(spec)
    if text in example_names():
        from ..fem.examples import example

        return example(text).assemble()
    path = Path(text)
    if path.is_dir():
        return read_matrix_case(path).model
    if path.suffix.lower() in (".bdf", ".dat", ".nas", ".blk"):
        from .nastran import read_bdf_deck
        from .nastran.read import check_has_mass

        deck = read_bdf_deck(path)
        model = deck.model.assemble()
        check_has_mass(model, path)
        for note in deck.notes:
            if "SPC" in note:  # boundary conditions not as the deck may seem to say
                print(f"note: {path}: {note}", file=sys.stderr)
        return model
    if not path.exists():
        raise InputError(f"{text}: not a built-in example ({', '.join(example_names())}) "
                         "and no such file or directory")
    raise InputError(f"{text}: not a model this version reads (a matrix case directory, "
                     "a NASTRAN bulk data file or an example name)")


def load_case(spec: str | os.PathLike):
    """A model with its test data from a matrix case directory or a TOML case file.

    Returns
    -------
    bayesupdate.io.casefile.CaseSpec
        With ``.model``, ``.test``, ``.truth``, ``.solver`` and ``.stages``.
    """
    from .casefile import load_case_any

    return load_case_any(spec)


def check_model_test(rows, where: str) -> None:
    """Refuse at once a test that does not belong to the model (before any update work).

    Parameters
    ----------
    rows : list of CorrelationRow
        The initial model-test comparison (Table 4 form,
        :func:`bayesupdate.modal.tables.correlate`).
    where : str
        The case, for the message.

    Raises
    ------
    InputError
        When no test mode correlates with any mode of the initial model
        (every MAC below :data:`MIN_BEST_MAC`): the test DOFs do not measure
        this model (a test file of another model, or DOF indices of another
        numbering).
    """
    macs = [float(r.mac) for r in rows]
    if macs and max(macs) < MIN_BEST_MAC:
        raise InputError(f"{where}: the test does not correlate with the model (best MAC "
                         f"{max(macs):.2f} < {MIN_BEST_MAC} over {len(macs)} test modes): its "
                         "DOFs do not measure this model (a test of another model?)")
