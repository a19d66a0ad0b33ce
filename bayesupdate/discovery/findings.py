"""What :func:`~bayesupdate.discovery.discover.discover` returns, and its Markdown report.

:class:`CandidateScore` (a candidate effect, screened and perhaps fitted),
:class:`Step` (one added effect, its ranking and the candidates not told apart
from it), :class:`Pruned` (an effect dropped when a later one made it
redundant), :class:`DiscoveryResult` (the steps, the gap table, the fitted
states, the verdict; ``as_dict`` for JSON) and :func:`format_report`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..estimate.update import UpdateResult
from ..fem.parametric import ParametricModel
from .effects import Candidate
from .evidence import ModalState
from .gap import Gap, finite_or_none
from .localize import Localization

__all__ = ["CandidateScore", "DiscoveryResult", "Pruned", "Step", "format_report"]


@dataclass
class CandidateScore:
    """A scored candidate.

    Attributes
    ----------
    candidate : Candidate
    linear_gain : float
        Screening score: log-evidence gain of one Gauss–Newton step (score
        test), or of the lift screen for an unmatched mode, whichever is larger.
    step : float
        That step of the candidate parameter from its no-effect value.
    log_evidence_gain : float or None
        Laplace gain after the fit with the candidate (None if not refined,
        −inf if the fit failed or the candidate was disqualified).
    estimate, std : float
        The candidate parameter and its posterior std (NaN if not refined).
    state : ModalState or None
        The current model with the candidate, fitted.
    note : str
        Why a refinement failed or the candidate was disqualified.
    disqualified : bool
        The estimate left the kind's physical range.
    lift_value : float or None
        The value the lift screen puts an unmatched mode at.
    magnitude : float
        ½ g²/s of the score test, whatever the sign of its step.
    secant_gain, secant_value : float
        The secant screen's best gain and value, the base parameters held.
    """

    candidate: Candidate
    linear_gain: float
    step: float = 0.0
    log_evidence_gain: float | None = None
    estimate: float = math.nan
    std: float = math.nan
    state: ModalState | None = None
    note: str = ""
    disqualified: bool = False
    lift_value: float | None = None
    magnitude: float = -math.inf
    secant_gain: float = -math.inf
    secant_value: float = math.nan

    @property
    def value(self) -> float:
        """Physical value of the estimate (multiplier, mass, stiffness, fixity ...)."""
        return self.candidate.value(self.estimate)

    @property
    def score(self) -> float:
        """The refined gain if there is one, else the screening score."""
        return self.linear_gain if self.log_evidence_gain is None else self.log_evidence_gain

    @property
    def qualified(self) -> bool:
        """Refined, within its bounds, with a finite gain."""
        return (self.log_evidence_gain is not None and not self.disqualified
                and np.isfinite(self.log_evidence_gain))


@dataclass
class Step:
    """One added effect.

    Attributes
    ----------
    index : int
        1 for the first effect added.
    score : CandidateScore
        The chosen candidate, fitted.
    ranking : list of CandidateScore
        Every candidate of this step, best first.
    """

    index: int
    score: CandidateScore
    ranking: list[CandidateScore]
    tie_gap: float = 3.0
    estimate: float | None = None
    std: float | None = None

    @property
    def alternatives(self) -> list[CandidateScore]:
        """Qualified candidates within ``tie_gap`` nats of the chosen one: not told apart."""
        best = self.score.log_evidence_gain
        return [r for r in self.ranking if r is not self.score and r.qualified
                and best - r.log_evidence_gain < self.tie_gap]

    @property
    def candidate(self) -> Candidate:
        """The chosen candidate."""
        return self.score.candidate

    def _est(self) -> tuple[float, float]:
        est = self.score.estimate if self.estimate is None else self.estimate
        std = self.score.std if self.std is None else self.std
        return est, std

    @property
    def description(self) -> str:
        """The effect in words, with its estimate and 95 % interval (in the final model)."""
        return self.candidate.describe(*self._est())

    def as_dict(self) -> dict:
        """The ``found`` entry of :meth:`DiscoveryResult.as_dict`."""
        c, s = self.candidate, self.score
        est, std = self._est()
        lo, hi = c.interval(est, std)
        return {"kind": c.kind, "node": c.node, "element": c.element, "dof": c.dof,
                "step": self.index, "value": finite_or_none(c.value(est)),
                "interval_95": [finite_or_none(lo), finite_or_none(hi)],
                "parameter": c.name, "estimate": finite_or_none(est), "std": finite_or_none(std),
                "quantity": c.quantity, "description": self.description,
                "log_evidence_gain": finite_or_none(s.log_evidence_gain),
                "indistinguishable_from": [r.candidate.name for r in self.alternatives],
                "runner_up": [{"parameter": r.candidate.name, "kind": r.candidate.kind,
                               "log_evidence_gain": finite_or_none(r.score)}
                              for r in self.ranking if r is not s][:3]}


@dataclass(frozen=True)
class Pruned:
    """An effect dropped after a later one was added: its removal cost < ``min_gain``."""

    step: Step
    at_step: int
    cost: float

    def as_dict(self) -> dict:
        """JSON-ready fields."""
        return {"parameter": self.step.candidate.name, "kind": self.step.candidate.kind,
                "added_at_step": self.step.index, "removed_at_step": self.at_step,
                "removal_cost": finite_or_none(self.cost)}


@dataclass
class DiscoveryResult:
    """What :func:`discover` found, step by step.

    Attributes
    ----------
    found : list of Step
        The effects in the final model, in the order added (empty: nothing
        missing, or nothing found).
    gaps : list of Gap
        Step 0 (current parameters updated) and after each added effect (and
        its pruning).
    nominal_gap : Gap
        The model at its prior mean, before any update.
    states : list of ModalState
        The fitted model of each step (same order as ``gaps``).
    residual_maps : list of Localization
        Eq. 7 indicators at each step's estimate.
    score_maps : list of dict
        ``{"node": {id: gain}, "element": {id: gain}}``: the largest screening
        gain of the candidates at each node and element, per searched step.
    initial_update : UpdateResult or None
        The estimator's step-0 update (None for a model without parameters).
    stop_reason : str
    pruned : list of Pruned
        Effects added and later dropped.
    verdict : dict
        ``agrees`` (the final fit test passes), ``explained`` (the test
        passes, or nothing was missing), ``message``, and where the model
        still disagrees (``nodes``, ``elements``, ``unmatched_modes``).
    """

    found: list[Step]
    gaps: list[Gap]
    nominal_gap: Gap
    states: list[ModalState]
    residual_maps: list[Localization]
    score_maps: list[dict]
    initial_update: UpdateResult | None
    stop_reason: str
    meta: dict = field(default_factory=dict)
    pruned: list[Pruned] = field(default_factory=list)
    verdict: dict = field(default_factory=dict)

    @property
    def nothing_missing(self) -> bool:
        """True when the step-0 model passes the test (nothing was missing)."""
        return not self.found and self.states[0].test.passed

    @property
    def unexplained(self) -> bool:
        """True when the final model still fails the test."""
        return not self.states[-1].test.passed

    @property
    def suspect_modes(self) -> list[int]:
        """1-based test modes with no model partner at step 0 (named in the gap table)."""
        return [i for i, _ in self.gaps[0].unmatched]

    @property
    def model(self) -> ParametricModel:
        """The final model (the added effects are parameters of it)."""
        return self.states[-1].model

    def as_dict(self) -> dict:
        """JSON-ready summary: ``found``, ``gap``, ``verdict`` as documented, plus details."""
        final = self.states[-1]
        return {
            "found": [s.as_dict() for s in self.found],
            "gap": [g.as_dict() for g in self.gaps],
            "nominal_gap": self.nominal_gap.as_dict(),
            "stop_reason": self.stop_reason,
            "verdict": self.verdict,
            "pruned": [p.as_dict() for p in self.pruned],
            "suspect_modes": self.suspect_modes,
            "tests": [{"statistic": finite_or_none(s.test.statistic),
                       "dof": finite_or_none(s.test.dof),
                       "pvalue": finite_or_none(s.test.pvalue), "alpha": s.test.alpha,
                       "chi2_pvalue": finite_or_none(s.test.chi2_pvalue),
                       "frequency_statistic": finite_or_none(s.test.frequency_statistic),
                       "frequency_dof": finite_or_none(s.test.frequency_dof),
                       "frequency_pvalue": finite_or_none(s.test.frequency_pvalue),
                       "outlier_modes": [i + 1 for i in s.test.outliers],
                       "passed": s.test.passed} for s in self.states],
            "parameters": [{"name": n, "estimate": finite_or_none(v), "std": finite_or_none(sd)}
                           for n, v, sd in zip(final.result.names, final.estimate,
                                               final.result.std_gn)],
            "residual_estimate_step0": [] if self.initial_update is None else [
                finite_or_none(v) for v in self.initial_update.estimate],
            **({"meta": self.meta} if self.meta else {}),
        }


def _cell(x: float, fmt: str) -> str:
    return format(x, fmt) if x is not None and math.isfinite(x) else "—"


def format_report(result: DiscoveryResult, doc: dict | None = None) -> str:
    """A Markdown report: the verdict, the steps in words and the gap table."""
    lines = ["# Missing-effect discovery", ""]
    if doc and "model" in doc:
        lines += [f"Model `{doc['model']}`, test `{doc['test']}`, noise σ_ω = "
                  f"{doc['noise']['sigma_omega']:.4g} rad/s, E[MAC] = "
                  f"{doc['noise']['expected_mac']}.", ""]
    t0 = result.states[0].test
    if t0.outliers and t0.statistic == 0.0:  # no paired mode left to test
        lines += [f"Fit test (modal χ² at its maximum, over the paired modes): at step 0 "
                  f"every test mode is outside the noise model (χ² above the cost of an "
                  f"unmatched mode): {[i + 1 for i in t0.outliers]}; the χ² test has no "
                  f"paired mode to test.", ""]
    else:
        lines += [f"Fit test (modal χ² at its maximum, over the paired modes): step 0 T = "
                  f"{t0.statistic:.5g} with ν = {t0.dof:.5g} (p = {t0.chi2_pvalue:.3g}), the "
                  f"frequencies alone T_f = {t0.frequency_statistic:.4g} with ν_f = "
                  f"{t0.frequency_dof:.3g} (p = {t0.frequency_pvalue:.3g}); both: p = "
                  f"{t0.pvalue:.3g} (level {t0.alpha})"
                  + (f"; test modes outside the noise model (χ² above the "
                                    f"cost of an unmatched mode): "
                                    f"{[i + 1 for i in t0.outliers]}"
                                    if t0.outliers else "") + ".", ""]
    if result.gaps[0].unmatched:
        lines += ["**Unmatched test modes** at step 0 (no model partner inside the noise "
                  "model; each costs every model the same, and the search scores candidates "
                  "on them):", ""]
        lines += [f"- test mode {i}: {w}" for i, w in result.gaps[0].unmatched]
        lines.append("")
    if result.nothing_missing:
        lines += [f"**Nothing missing**: {result.stop_reason}.", ""]
    else:
        if result.found:
            lines += ["## Found", ""]
            for s in result.found:
                alt = ", ".join(r.candidate.name for r in s.alternatives)
                lines.append(f"{s.index}. **{s.candidate.kind}** — {s.description} "
                             f"(log-evidence gain {s.score.log_evidence_gain:.4g} when added"
                             + (f"; not told apart from {alt}" if alt else "") + ")")
            lines.append("")
        if result.pruned:
            lines += ["Pruned (added, then made redundant by a later effect):", ""]
            lines += [f"- {p.step.candidate.name} (step {p.step.index}), removed at step "
                      f"{p.at_step}: its removal costs {p.cost:.3g} nats" for p in result.pruned]
            lines.append("")
        if result.unexplained:
            lines += ["## Not explained", "", f"**{result.verdict.get('message', '')}.**", ""]
            v = result.verdict
            if v.get("nodes_score"):
                lines += [f"Largest score-test gains at GRIDs "
                          f"{', '.join(str(n) for n in v['nodes_score'])}.", ""]
        lines += [f"Stop: {result.stop_reason}.", ""]
    lines += ["## Gap", "", "| step | max freq err % | mean freq err % | mean MAC | modal J "
              "| residual J (Eq. 34) | p-value | unmatched |",
              "|---|---|---|---|---|---|---|---|"]
    for g in [result.nominal_gap, *result.gaps]:
        name = "prior mean" if g.step < 0 else str(g.step)
        um = ", ".join(str(i) for i, _ in g.unmatched) or "—"
        lines.append(f"| {name} | {_cell(g.max_freq_err_pct, '.4g')} | "
                     f"{_cell(g.mean_freq_err_pct, '.4g')} | {_cell(g.mean_mac, '.5f')} | "
                     f"{_cell(g.objective, '.6g')} | {_cell(g.residual_objective, '.6g')} | "
                     f"{_cell(g.chi2_pvalue, '.3g')} | {um} |")
    lines.append("")
    for s in result.found:
        lines += [f"### Step {s.index}: the best candidates", "",
                  "| candidate | kind | log-evidence gain | score test | estimate | note |",
                  "|---|---|---|---|---|---|"]
        for r in s.ranking[:10]:
            ev = "—" if r.log_evidence_gain is None or not np.isfinite(
                r.log_evidence_gain) else f"{r.log_evidence_gain:.4g}"
            est = "—" if not np.isfinite(r.estimate) else f"{r.value:.4g}"
            note = ("disqualified: " if r.disqualified else "") + r.note
            lines.append(f"| {r.candidate.name} | {r.candidate.kind} | {ev} | "
                         f"{_cell(r.linear_gain, '.4g')} | {est} | {note} |")
        lines.append("")
    return "\n".join(lines)
