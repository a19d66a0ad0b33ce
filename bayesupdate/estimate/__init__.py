"""Estimators and their covariances.

The paper's residual estimators, the constrained (latent-mode) estimator, inverse
eigensensitivity, the shared optimizer, covariances (Eq. 36, sandwich), a case's
stages and the comparison of two estimators' results (the staged run itself and its
second run are :mod:`bayesupdate.workflows`).
"""
