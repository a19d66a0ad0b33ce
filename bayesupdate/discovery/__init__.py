"""Finding the effect a model lacks.

Effect kinds, localization (Eq. 7), evidence and the discovery workflow.
"""
