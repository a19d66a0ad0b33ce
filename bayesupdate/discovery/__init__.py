"""Finding the effect a model lacks.

Effect kinds and their registry (:mod:`.effects`, the built-in kinds in
:mod:`.kinds`, registered here on import), their matrices (:mod:`.matrices`),
hidden effects for synthetic tests (:mod:`.hide`), localization (Eq. 7),
evidence and the discovery workflow (:func:`.discover.discover` and its
:class:`.discover.DiscoverOptions`; the scoring of candidates,
:func:`.scoring.score_candidates` and its :class:`.scoring.ScoringOptions`).
"""

from . import kinds  # noqa: F401  (registers the built-in effect kinds)
from .discover import DiscoverOptions
from .scoring import ScoringOptions

__all__ = ["DiscoverOptions", "ScoringOptions"]
