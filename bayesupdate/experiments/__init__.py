"""Monte Carlo noise experiments.

Coverage of the intervals over replicated synthetic tests
(:func:`.montecarlo.run_montecarlo` and its :class:`.montecarlo.MonteCarloOptions`).
"""

from .montecarlo import MonteCarloOptions

__all__ = ["MonteCarloOptions"]
