"""The residual kernel.

Z_i = W (K - λ_i M), the projection of the unmeasured DOFs (Eq. 12), R, B, c, d
and Q (Eqs. 16-34), the weightings W, and reduced problems.
"""
