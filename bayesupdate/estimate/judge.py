"""The paper's estimator judged beside the default one, in every report.

The default estimator (``constrained``, :mod:`bayesupdate.estimate.constrained`) is
consistent with few sensors; the paper's SB-EBE estimators minimize the
dynamic residual and are biased there (errors in variables,
docs/DESIGN.md §4c).
Every update report puts both side by side: estimates, standard deviations
(the Laplace form of the constrained estimator; Eq. 36 for the paper's), and
their distance in units of the default's σ.

A parameter is flagged where the difference is more than :data:`FLAG_SIGMA`
of its own standard deviation if both estimators were right.  From the same
data, an efficient estimator d and a consistent one p differ by
Var(p − d) = Var(p) − Var(d) (Hausman 1978); the default is efficient when its
noise model holds, so σ_Δ² = σ_p² − σ_d², and never less than σ_d² (the paper's
Eq. 36 σ can be too small where it is biased, and a difference is not measured
more finely than the default's σ).  A paper's estimate within its own wide
interval is then no disagreement; a biased one with a tight σ still is.  Every
interval (±1.96 σ) that misses a known truth is flagged too.

This module compares results it is given; the second run that produces the other
family's results is :func:`bayesupdate.workflows.judge.judge_case`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .conflict import CONFLICT_Z

__all__ = ["FLAG_SIGMA", "Z95", "EstimatorComparison", "compare_estimators", "fit_test_lines",
           "prior_conflict_lines", "staged_values"]

#: Distance, in the default estimator's σ, above which the two estimates disagree.
FLAG_SIGMA = 2.0
#: Half-width of a 95 % Gaussian interval, in σ.
Z95 = 1.959964


def staged_values(names: Sequence[str], results: Sequence[tuple]) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """Estimate and σ of every parameter in ``names`` after staged results.

    Each parameter takes the values of the last stage that freed it (NaN if
    none did).

    Parameters
    ----------
    names : sequence of str
    results : sequence of (Stage, UpdateResult)

    Returns
    -------
    estimate, std : ndarray, shape (n_p,)
    """
    est = np.full(len(names), np.nan)
    std = np.full(len(names), np.nan)
    index = {n: j for j, n in enumerate(names)}
    for _, res in results:
        for k, n in enumerate(res.names):
            if n in index:
                est[index[n]] = res.estimate[k]
                std[index[n]] = res.std[k] if np.isfinite(res.std[k]) else res.std_gn[k]
    return est, std


@dataclass(frozen=True)
class EstimatorComparison:
    """Two estimators' results on one case, parameter by parameter.

    Attributes
    ----------
    names : list of str
        The parameters both updated.
    labels : tuple of str
        (default estimator, paper's estimator), e.g. ``("constrained", "gauss-newton")``.
    estimate, std : ndarray, shape (2, n_p)
        Rows: default, paper.
    distance_sigma : ndarray, shape (n_p,)
        (p_paper − p_default) / σ_default.
    truth : ndarray, shape (n_p,) or None
    """

    names: list[str]
    labels: tuple[str, str]
    estimate: np.ndarray
    std: np.ndarray
    distance_sigma: np.ndarray
    truth: np.ndarray | None = None

    @property
    def difference_sigma(self) -> np.ndarray:
        """(p_paper − p_default) / σ_Δ, σ_Δ² = max(σ_paper² − σ_default², σ_default²) (module)."""
        sd, sp = self.std
        with np.errstate(divide="ignore", invalid="ignore"):
            return (self.estimate[1] - self.estimate[0]) / np.sqrt(
                np.maximum(sp**2 - sd**2, sd**2))

    @property
    def disagree(self) -> list[str]:
        """Parameters whose difference is more than :data:`FLAG_SIGMA` σ_Δ (module docstring)."""
        return [n for n, z in zip(self.names, self.difference_sigma) if abs(z) > FLAG_SIGMA]

    def misses(self, row: int) -> list[str]:
        """Parameters whose 95 % interval of estimator ``row`` (0 default, 1 paper) misses truth."""
        if self.truth is None:
            return []
        z = np.abs(self.estimate[row] - self.truth) / self.std[row]
        return [n for n, zz, t in zip(self.names, z, self.truth)
                if np.isfinite(t) and not (zz <= Z95)]

    def warnings(self) -> list[str]:
        """One line per finding, for stderr."""
        out = []
        if self.disagree:
            out.append(f"warning: the paper's estimator ({self.labels[1]}) and the default "
                       f"({self.labels[0]}) disagree on " + ", ".join(self.disagree)
                       + f": by more than {FLAG_SIGMA:g} sigma of their difference")
        for row, label in enumerate(self.labels):
            miss = self.misses(row)
            if miss:
                out.append(f"warning: the 95 % intervals of {label} miss the truth for "
                           + ", ".join(miss))
        return out

    def as_dict(self) -> dict:
        """JSON-ready fields (``result.json`` → ``"paper_comparison"``)."""

        def fl(x):
            x = float(x)
            return x if np.isfinite(x) else None

        rows = []
        for j, n in enumerate(self.names):
            row = {"name": n,
                   self.labels[0]: {"estimate": fl(self.estimate[0, j]), "std": fl(self.std[0, j])},
                   self.labels[1]: {"estimate": fl(self.estimate[1, j]), "std": fl(self.std[1, j])},
                   "distance_sigma": fl(self.distance_sigma[j]),
                   "difference_sigma": fl(self.difference_sigma[j]),
                   "disagree": bool(abs(self.difference_sigma[j]) > FLAG_SIGMA)}
            if self.truth is not None:
                row["truth"] = fl(self.truth[j])
            rows.append(row)
        return {"default": self.labels[0], "paper": self.labels[1], "flag_sigma": FLAG_SIGMA,
                "parameters": rows, "disagree": self.disagree,
                "misses_truth": {self.labels[0]: self.misses(0), self.labels[1]: self.misses(1)}}

    def markdown(self) -> str:
        """A Markdown table: both estimates ± σ, the distance, flags and the truth."""
        has_truth = self.truth is not None
        head = (f"| Parameter | {self.labels[0]} (default) | {self.labels[1]} (paper) "
                f"| Distance (default σ) | Difference (σ_Δ) |" + (" Truth |" if has_truth else ""))
        rule = "|---|---:|---:|---:|---:|" + ("---:|" if has_truth else "")
        lines = [head, rule]
        miss = [set(self.misses(0)), set(self.misses(1))]
        for j, n in enumerate(self.names):
            cells = []
            for row in (0, 1):
                mark = " ✗" if n in miss[row] else ""
                cells.append(f"{self.estimate[row, j]:.4g} ± {self.std[row, j]:.2g}{mark}")
            d, z = self.distance_sigma[j], self.difference_sigma[j]
            flag = " **⚠**" if abs(z) > FLAG_SIGMA else ""
            line = f"| {n} | {cells[0]} | {cells[1]} | {d:+.2f} | {z:+.2f}{flag} |"
            if has_truth:
                line += f" {self.truth[j]:.4g} |"
            lines.append(line)
        notes = [f"Distance: (paper − default) / σ_default. Difference: the same over σ_Δ, "
                 f"its σ if both were right, √(σ_paper² − σ_default²) and at least σ_default "
                 f"(Hausman 1978); **⚠** marks more than {FLAG_SIGMA:g} σ_Δ."]
        if has_truth:
            notes.append("✗ marks a 95 % interval (±1.96 σ) that misses the truth.")
        return "\n".join(lines) + "\n\n" + " ".join(notes)


def compare_estimators(
    names: Sequence[str],
    default: tuple[str, np.ndarray, np.ndarray],
    paper: tuple[str, np.ndarray, np.ndarray],
    truth: Mapping[str, float] | None = None,
) -> EstimatorComparison:
    """Compare two estimators' estimates and standard deviations.

    Parameters
    ----------
    names : sequence of str
        Parameter names (NaN entries, parameters an estimator did not update,
        are dropped).
    default, paper : (label, estimate, std)
        Each estimate and std of shape (n_p,).
    truth : mapping, optional
        Known true values by name.

    Returns
    -------
    EstimatorComparison
    """
    est = np.vstack([np.asarray(default[1], float), np.asarray(paper[1], float)])
    std = np.vstack([np.asarray(default[2], float), np.asarray(paper[2], float)])
    keep = np.all(np.isfinite(est), axis=0)
    kept = [n for n, k in zip(names, keep) if k]
    est, std = est[:, keep], std[:, keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = (est[1] - est[0]) / std[0]
    t = None
    if truth:
        t = np.array([float(truth.get(n, np.nan)) for n in kept])
    return EstimatorComparison(kept, (default[0], paper[0]), est, std, dist, t)


def fit_test_lines(results) -> list[str]:
    """One line per stage with a χ² goodness-of-fit test; a warning where the last has p < 0.01.

    Earlier stages of a staged update hold some parameters at values the data
    contradict by design, so only the final stage's test can warn.

    Parameters
    ----------
    results : sequence of (Stage, UpdateResult)

    Returns
    -------
    list of str
    """
    out = []
    many = len(results) > 1
    for stage, res in results:
        gof = res.goodness_of_fit
        if gof is None:
            continue
        where = f"stage {stage.name}: " if many else ""
        text = (f"{where}chi-square of the modal data {gof.chi2:.1f} on {gof.dof:.1f} degrees "
                f"of freedom, p = {gof.p_value:.3g}")
        if gof.p_value < 0.01 and stage is results[-1][0]:  # earlier stages hold parameters
            text = (f"warning: {text}: the model cannot fit the test data to their noise "
                    "model; its intervals describe the wrong model")
            worst = [m for m in (res.mode_fit or []) if m["worst"]]
            if worst:
                worst.sort(key=lambda m: m["p_value"])
                text += "; worst modes: " + ", ".join(
                    f"{m['mode']} (chi2 {m['chi2']:.1f} on {m['dof']}, "
                    f"{'frequency' if m['chi2_frequency'] >= m['chi2_shape'] else 'shape'})"
                    for m in worst[:4])
        out.append(text)
    return out


def prior_conflict_lines(results) -> tuple[list[str], str]:
    """The final stage's prior-data conflict check: warning lines and a Markdown table.

    Earlier stages hold parameters at values the data contradict by design, so
    only the final stage is checked (:mod:`bayesupdate.estimate.conflict`).

    Parameters
    ----------
    results : sequence of (Stage, UpdateResult)

    Returns
    -------
    warnings : list of str
        ``warning: prior-data conflict: ...`` (one line), or none.
    markdown : str
        z of every parameter, its space and what the data alone say ('' without a check).
    """
    if not results:
        return [], ""
    check = results[-1][1].prior_conflict
    if check is None:
        return [], ""
    warn = check.warning()
    rows = ["| parameter | Gaussian in | z | data alone | prior center | verdict |",
            "|---|---|---|---|---|---|"]
    bad = set(check.conflicts)
    for j, name in enumerate(check.names):
        z = check.z[j]
        if name in check.uninformed:
            verdict, ztxt = "not informed by the data", "–"
        elif not np.isfinite(z):
            verdict, ztxt = "no prior", "–"
        else:
            verdict, ztxt = ("**conflict**" if j in bad else "agrees"), f"{z:+.2f}"
        back = np.exp if check.spaces[j] == "ln p" else float
        rows.append(f"| {name} | {check.spaces[j]} | {ztxt} | "
                    f"{float(back(check.data_estimate[j])):.4g} | "
                    f"{float(back(check.prior_center[j])):.4g} | {verdict} |")
    rows.append("")
    rows.append(f"Overall D² = {check.d2:.1f} on {check.dof} parameters, p = {check.p_value:.3g}; "
                f"a conflict is |z| > {CONFLICT_Z:g} (Box 1980; Evans & Moshonov 2006).")
    return ([f"warning: {warn}"] if warn else []), "\n".join(rows)
