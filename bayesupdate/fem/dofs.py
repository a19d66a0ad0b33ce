"""Degree-of-freedom bookkeeping: the contract between a model and test data.

Every node carries up to six DOFs labelled ``ux uy uz rx ry rz``.  A
:class:`DofMap` numbers the *free* DOFs of an assembled model (those touched
by an element, not constrained and not eliminated by a rigid link) and maps
``(node id, label)`` to the global index used by K and M, and back.  It keeps
the constrained and the dependent DOFs too, so that a request for one of them
fails with a message that says what happened to it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["DOF_LABELS", "DofMap", "label_index", "ModelError"]

DOF_LABELS: tuple[str, ...] = ("ux", "uy", "uz", "rx", "ry", "rz")


class ModelError(InputError):
    """A model definition that cannot be assembled (one clear message)."""


def label_index(label: str) -> int:
    """Return the position 0..5 of a DOF label.

    Parameters
    ----------
    label : str
        One of ``ux uy uz rx ry rz`` (case-insensitive; ``tx`` and ``x`` are
        accepted for ``ux`` and so on, and NASTRAN component digits 1..6).
    """
    key = str(label).strip().lower()
    aliases = {
        "1": "ux", "2": "uy", "3": "uz", "4": "rx", "5": "ry", "6": "rz",
        "x": "ux", "y": "uy", "z": "uz", "tx": "ux", "ty": "uy", "tz": "uz",
    }
    key = aliases.get(key, key)
    try:
        return DOF_LABELS.index(key)
    except ValueError:
        choices = ", ".join(DOF_LABELS)
        raise ModelError(f"unknown DOF label {label!r}; use one of {choices}") from None


@dataclass(frozen=True)
class DofMap:
    """Map between ``(node id, label)`` pairs and global DOF indices.

    Parameters
    ----------
    free : sequence of (int, str)
        The free DOFs in global order: entry ``k`` is the DOF with index ``k``.
    constrained : set of (int, str)
        DOFs removed by single-point constraints.
    dependent : dict
        DOFs eliminated by rigid links, mapped to the independent node id.
    """

    free: tuple[tuple[int, str], ...]
    constrained: frozenset[tuple[int, str]] = frozenset()
    dependent: dict[tuple[int, str], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        index = {}
        for k, (node, label) in enumerate(self.free):
            key = (int(node), DOF_LABELS[label_index(label)])
            if key in index:
                raise ModelError(f"DOF {key} appears twice in the DOF map")
            index[key] = k
        object.__setattr__(self, "_index", index)

    @property
    def n_dof(self) -> int:
        """Number of free DOFs."""
        return len(self.free)

    def has(self, node: int, label: str) -> bool:
        """True when the DOF ``label`` at ``node`` is free in the model."""
        return (int(node), label) in self._index  # type: ignore[attr-defined]

    def find(self, key: tuple[int, str]) -> int | None:
        """Global index of the free DOF ``key = (node, label)``, or None."""
        return self._index.get(key)  # type: ignore[attr-defined]

    def __len__(self) -> int:
        return len(self.free)

    def index(self, node: int, label: str) -> int:
        """Global index of the DOF ``label`` at ``node``.

        Raises
        ------
        ModelError
            If the DOF is constrained, dependent, or not in the model.
        """
        key = (int(node), DOF_LABELS[label_index(label)])
        k = self._index.get(key)  # type: ignore[attr-defined]
        if k is not None:
            return k
        if key in self.constrained:
            raise ModelError(f"DOF {key[1]} of node {key[0]} is constrained (SPC) in the model")
        if key in self.dependent:
            raise ModelError(
                f"DOF {key[1]} of node {key[0]} is a dependent DOF of a rigid link to node "
                f"{self.dependent[key]}; refer to the independent node instead"
            )
        raise ModelError(f"the model has no DOF {key[1]} at node {key[0]}")

    def indices(self, pairs: Iterable[tuple[int, str]]) -> np.ndarray:
        """Global indices of a sequence of ``(node, label)`` pairs, shape ``(k,)``."""
        return np.array([self.index(n, lab) for n, lab in pairs], dtype=int)

    def pair(self, k: int) -> tuple[int, str]:
        """The ``(node, label)`` pair of global index ``k``."""
        return self.free[k]

    def nodes(self) -> np.ndarray:
        """Node id of every free DOF, shape ``(n_dof,)``."""
        return np.array([n for n, _ in self.free], dtype=int)

    def labels(self) -> list[str]:
        """Label of every free DOF, length ``n_dof``."""
        return [lab for _, lab in self.free]

    def select(self, keep: Sequence[int]) -> DofMap:
        """The map of a subset of DOFs (after a reduction), in the order given."""
        keep = list(int(k) for k in keep)
        return DofMap(tuple(self.free[k] for k in keep), self.constrained, dict(self.dependent))

    @classmethod
    def plain(cls, n_dof: int) -> DofMap:
        """A map for matrices with no geometry: DOF ``k`` is ``(k, 'ux')``."""
        return cls(tuple((k, "ux") for k in range(n_dof)))
