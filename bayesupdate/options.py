"""Options dataclasses: a function's settings as one frozen value, changed field by field.

The base of every options class (:class:`~bayesupdate.estimate.options.UpdateOptions`,
:class:`~bayesupdate.measured.synthetic.SimulateOptions`, ``SampleOptions``,
``DiscoverOptions``, ``MonteCarloOptions``, ...): the function that takes one also
takes its fields as keywords, each changing one field (``update(model, test, opts,
tol=1e-10)``).  It lies on the bottom floor (docs/layers.md), beside ``errors``, so
that every layer may derive from it.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, TypeVar

__all__ = ["Options"]

_O = TypeVar("_O", bound="Options")


class Options:
    """A frozen dataclass of settings (subclasses are ``@dataclass(frozen=True)``)."""

    #: The function the options belong to, for error messages.
    owner = "this function"

    def with_changes(self: _O, changes: dict[str, Any]) -> _O:
        """These options with some fields changed (an unknown name is a TypeError).

        Parameters
        ----------
        changes : dict
            Field name → new value.

        Returns
        -------
        Options
            ``self`` when ``changes`` is empty, else a new object.
        """
        names = [f.name for f in fields(self)]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise TypeError(f"{self.owner} got unexpected keyword arguments {unknown}; its "
                            f"options are {names}")
        return replace(self, **changes) if changes else self
