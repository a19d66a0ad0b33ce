"""Estimators and their covariances.

The paper's residual estimators, the constrained (latent-mode) estimator, inverse
eigensensitivity, the shared optimizer, covariances (Eq. 36, sandwich), staged runs
and the judge.
"""
