"""Monte Carlo noise experiments.

Coverage of the intervals over replicated synthetic tests.
"""
