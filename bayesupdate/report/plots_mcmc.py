"""Plots of MCMC samples against the Laplace approximation (matplotlib, imported lazily).

Figures are drawn with matplotlib's object API on an Agg canvas, so the global
pyplot backend of the caller is neither needed nor changed.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..options import Options

__all__ = ["PairPlotOptions", "marginal_plot", "pair_plot"]


def _require_matplotlib():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib is a dependency
        raise ImportError("plotting needs matplotlib: pip install matplotlib") from err
    return Figure, FigureCanvasAgg


def _new_figure(width: float, height: float):
    """A matplotlib figure (inches) on an Agg canvas of its own; pyplot is not touched."""
    Figure, FigureCanvasAgg = _require_matplotlib()
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike, title: str, dpi: int) -> str:
    """Title (if any), tight layout, write ``path`` (format from the suffix); returns it."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = os.fspath(path)
    fig.savefig(path, dpi=dpi)
    return path


def _normal_pdf(x: np.ndarray, mu: float, sd: float) -> np.ndarray:
    """The density of N(mu, sd²) at ``x``."""
    return np.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * np.sqrt(2 * np.pi))


@dataclass(frozen=True)
class PairPlotOptions(Options):
    """How :func:`pair_plot` draws; each field is also its keyword.

    Attributes
    ----------
    title : str
        Figure title (default none).
    bins : int
        Histogram bins on the diagonal (default 40).
    max_points : int
        Largest number of points drawn per scatter panel (default 5000).
    seed : int
        Seed of the subset drawn for the scatter panels (default 0).
    """

    title: str = ""
    bins: int = 40
    max_points: int = 5000
    seed: int = 0

    owner = "pair_plot()"


def _diagonal_panel(ax, x: np.ndarray, mu: float, sd: float, truth: float | None,
                    bins: int, legend: bool) -> None:
    """The histogram of one parameter's samples, its Laplace marginal and the truth."""
    ax.hist(x, bins=bins, density=True, color="0.75", label="MCMC")
    lo = min(x.min(), mu - 4 * sd)
    hi = max(x.max(), mu + 4 * sd)
    grid = np.linspace(lo, hi, 300)
    ax.plot(grid, _normal_pdf(grid, mu, sd), color="C3", label="Laplace")
    if truth is not None:
        ax.axvline(truth, color="k", lw=1.2, label="truth")
    ax.set_yticks([])
    if legend:
        ax.legend(fontsize="small", frameon=False)


def _pair_panel(ax, pts: np.ndarray, mu: np.ndarray, S: np.ndarray, truth: list) -> None:
    """Samples of one pair (x, y) with the Laplace 1σ and 2σ ellipses and the truth.

    ``pts`` (n, 2), ``mu`` (2,), ``S`` (2, 2) and ``truth`` (2 entries, ``None`` where
    unknown) are of the pair, the x parameter first.
    """
    t = np.linspace(0.0, 2.0 * np.pi, 200)
    circle = np.vstack([np.cos(t), np.sin(t)])
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="0.4", alpha=0.4)
    L = np.linalg.cholesky(0.5 * (S + S.T))
    for r, style in ((1.0, "-"), (2.0, "--")):
        e = mu[:, None] + r * (L @ circle)
        ax.plot(e[0], e[1], style, color="C3", lw=1.2)
    ax.plot(mu[0], mu[1], "+", color="C3", ms=8)
    if truth[0] is not None and truth[1] is not None:
        ax.plot(truth[0], truth[1], "*", color="k", ms=10, label="truth")


def pair_plot(
    samples: np.ndarray,
    names: Sequence[str],
    laplace_mean: np.ndarray,
    laplace_cov: np.ndarray,
    path: str | os.PathLike,
    *,
    truth: Sequence[float | None] | None = None,
    options: PairPlotOptions | None = None,
    **overrides,
) -> str:
    """MCMC pair plot with the Laplace approximation N(p̂, Q̂_p) (Eq. 36) over it.

    Diagonal: histogram (density) of each parameter with the Laplace marginal
    N(p̂_j, Q̂_jj) as a curve.  Below it: the samples of each pair (a random
    subset of at most ``max_points``) with the Laplace 1σ and 2σ ellipses of the
    pair's 2-D marginal, the contours at Mahalanobis distance 1 and 2 (holding
    39 % and 86 % of a 2-D Gaussian).  Above the diagonal: empty.  A known truth
    (synthetic data) is a black vertical line on the diagonal and a black star in
    the pair panels; the axes widen to show it.

    Parameters
    ----------
    samples : ndarray, shape (n, n_p)
        Posterior samples after the burn-in.
    names : sequence of str
        The n_p parameter names.
    laplace_mean : ndarray, shape (n_p,)
    laplace_cov : ndarray, shape (n_p, n_p)
    path : path
        Output file; the format follows the suffix (``.png``, ``.pdf``, ``.svg``).
    truth : sequence of float or None, optional
        The true value of each parameter (``None`` where unknown).
    options : PairPlotOptions, optional
        Title, bins, points and seed (default :class:`PairPlotOptions`()).
    **overrides
        Fields of :class:`PairPlotOptions` to change (``title="..."``, ``seed=1``).

    Returns
    -------
    str
        ``path``.
    """
    opts = (options if options is not None else PairPlotOptions()).with_changes(overrides)
    X = np.asarray(samples, dtype=float)
    mu = np.asarray(laplace_mean, dtype=float)
    S = np.asarray(laplace_cov, dtype=float)
    n_p = X.shape[1] if X.ndim == 2 else 0
    if X.ndim != 2 or len(names) != n_p or mu.shape != (n_p,) or S.shape != (n_p, n_p):
        raise ValueError("pair_plot needs samples (n, n_p), n_p names, laplace_mean (n_p,) "
                         "and laplace_cov (n_p, n_p)")
    truth = [None] * n_p if truth is None else [None if t is None else float(t) for t in truth]
    if len(truth) != n_p:
        raise ValueError(f"pair_plot: truth has {len(truth)} entries for {n_p} parameters")
    rng = np.random.default_rng(opts.seed)
    pts = X if X.shape[0] <= opts.max_points else X[rng.choice(X.shape[0], opts.max_points,
                                                              replace=False)]
    size = 2.4 * max(n_p, 1)
    fig = _new_figure(size, size)
    axes = fig.subplots(n_p, n_p, squeeze=False)
    sd = np.sqrt(np.diag(S))
    for i in range(n_p):
        for j in range(n_p):
            ax = axes[i, j]
            if j > i:
                ax.set_axis_off()
                continue
            if i == j:
                _diagonal_panel(ax, X[:, j], mu[j], sd[j], truth[j], opts.bins, legend=i == 0)
            else:
                _pair_panel(ax, pts[:, [j, i]], mu[[j, i]], S[np.ix_([j, i], [j, i])],
                            [truth[j], truth[i]])
            if i == n_p - 1:
                ax.set_xlabel(names[j])
            if j == 0 and i > 0:
                ax.set_ylabel(names[i])
    return _save(fig, path, opts.title, dpi=120)


def marginal_plot(
    samples: np.ndarray,
    names: Sequence[str],
    gaussians: Sequence[tuple[str, np.ndarray, np.ndarray]],
    path: str | os.PathLike,
    *,
    truth: Sequence[float | None] | None = None,
    bins: int = 50,
    columns: int = 3,
    title: str = "",
) -> str:
    """MCMC marginal densities with Laplace Gaussians drawn over them and the truth marked.

    One panel per parameter: the histogram (density) of the samples, the
    marginal N(μ_j, Σ_jj) of every Gaussian in ``gaussians`` as a curve, and a
    vertical line at the truth.  A truth outside the panel's range (more than
    a few posterior widths away) is written in the panel with an arrow
    pointing to its side instead of stretching the axis.

    Parameters
    ----------
    samples, names
        As in :func:`pair_plot`.
    gaussians : sequence of (label, mean (n_p,), cov (n_p, n_p))
        Laplace approximations to draw (e.g. the default estimator's and the paper's).
    path : path
        Output file (format from the suffix).
    truth : sequence of float or None, optional
        True value per parameter (None: not known).
    bins : int
    columns : int
        Panels per row.
    title : str

    Returns
    -------
    str
        ``path``.
    """
    X = np.asarray(samples, dtype=float)
    n_p = X.shape[1] if X.ndim == 2 else 0
    if X.ndim != 2 or len(names) != n_p:
        raise ValueError("marginal_plot needs samples (n, n_p) and n_p names")
    for label, mu, S in gaussians:
        if np.shape(mu) != (n_p,) or np.shape(S) != (n_p, n_p):
            raise ValueError(f"the Gaussian {label!r} needs a mean (n_p,) and a cov (n_p, n_p)")
    truth = [None] * n_p if truth is None else list(truth)
    rows = max(1, int(np.ceil(n_p / columns)))
    fig = _new_figure(4.0 * columns, 3.0 * rows)
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False).ravel())
    styles = ("-", "--", ":", "-.")
    for j in range(n_p):
        ax = axes[j]
        x = X[:, j]
        ax.hist(x, bins=bins, density=True, color="0.75", label="MCMC")
        lo, hi = np.quantile(x, [0.0005, 0.9995])
        for mu, S in ((g[1], g[2]) for g in gaussians):
            sd = float(np.sqrt(S[j, j]))
            lo, hi = min(lo, mu[j] - 4 * sd), max(hi, mu[j] + 4 * sd)
        pad = 0.05 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        grid = np.linspace(lo, hi, 400)
        for k, (label, mu, S) in enumerate(gaussians):
            sd = float(np.sqrt(S[j, j]))
            ax.plot(grid, _normal_pdf(grid, mu[j], sd), styles[k % len(styles)],
                    color=f"C{k + 3}", lw=1.4, label=label)
        t = truth[j]
        if t is not None and np.isfinite(t):
            if lo <= t <= hi:
                ax.axvline(t, color="k", lw=1.2, label="truth")
            else:
                right = t > hi
                ax.annotate(f"truth {t:.4g} {'→' if right else '←'}",
                            xy=(0.98 if right else 0.02, 0.92), xycoords="axes fraction",
                            ha="right" if right else "left", va="top", fontsize="small")
        ax.set_xlim(lo, hi)
        ax.set_xlabel(names[j])
        ax.set_yticks([])
        if j == 0:
            ax.legend(fontsize="small", frameon=False, loc="upper left")
    for ax in axes[n_p:]:
        ax.set_axis_off()
    return _save(fig, path, title, dpi=110)
