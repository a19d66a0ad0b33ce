"""Find the physics a model lacks: test, localize, propose, score, add, prune, repeat.

Updating parameters cannot fix a model that lacks a piece of physics (the
paper's LADDER needed joint springs before any update worked).  The workflow
of :func:`discover`:

1. **Is anything missing?**  Update the current parameters with the project's
   default estimator (:func:`bayesupdate.update.update`), then fit the modal
   data (:mod:`bayesupdate.evidence`) from that estimate and from the prior
   mean, keep the better fit, and test it: its χ² against χ²_ν, and whether
   every test mode has a model partner inside the noise model.  A test mode
   without one (a rigid-body mode that a support lifted, a mode the model
   lacks) is *unmatched*: it is named in the gap table, costs every model the
   same c_u (the mixture of :mod:`bayesupdate.evidence`), and fails the test.
2. **Where?**  The residual indicators of Eq. 7 (Sec. II.B, "zooming";
   :func:`bayesupdate.localize.localize`) are computed and drawn, and a
   score-test map decides: the linearized log-evidence gain of every candidate
   effect of every kind at every node and element of the model (one set of
   eigenvector derivatives for all of them), at the estimate and, when the
   estimate left its prior by more than 2 σ (it absorbed the missing effect),
   also at the prior mean; for unmatched test modes, a lift screen scores the
   stiffnesses that would raise a rigid-body mode onto them.  On models with
   more than ``max_screen`` candidates the search is restricted to the
   ``n_nodes`` nodes of largest Eq. 7 residual and their neighbours.
3. **What?**  Candidates of every registered kind (:mod:`bayesupdate.effects`):
   softer joints (existing springs, and semi-rigid member ends on any frame),
   added masses, support springs, stiffness losses, missing members.
4. **Which?**  The best ``n_refine`` of each screen, and the best ``per_kind``
   of each kind, are fitted (the current parameters plus the candidate: a 1-D
   search of the candidate's value, then Levenberg–Marquardt on all) and
   compared by their Laplace log evidence

       log Z ≈ −½ J_min − ½ log det(DᵀD + Q_p⁻¹) + ½ log det Q_p⁻¹ + priors,

   J the robust modal objective (data χ² over the paired modes, c_u per
   unmatched mode, prior), D = ∂r/∂p its residual Jacobian.  Every candidate
   adds one parameter, so the comparison is between models of equal size;
   the gain over the current model is the Occam-penalized improvement.  A
   candidate whose estimate leaves its physical range (a "loss" above
   nominal, a release that wants to be rigid) is disqualified, not reported.
5. The best qualified candidate is added if its gain exceeds ``min_gain``
   (3 nats: a Bayes factor of e³ ≈ 20).  **Pruning**: then every effect added
   before it is re-tested — refitted without it — and dropped when its
   removal costs less evidence than ``min_gain`` (a first pick that a later,
   better effect made redundant).  Repeat until the test passes, no candidate
   gains enough, or ``max_steps`` effects were added.  Candidates of the same
   step within ``min_gain`` of the chosen one are reported as not told apart.
6. **An honest stop.**  When the test still fails and no candidate of the
   library gains enough, the result says so (``verdict`` in the JSON and
   report): the model still disagrees with the test, where (the nodes and
   elements of largest Eq. 7 residual and score), and that no candidate
   explains it.

The test statistic (why the modal data judge).  The kernel's whitened residual
R̂_i is not a vector of n_dof independent N(0, 1) values: Q_i (Eq. 34) is the
diagonal of a covariance of rank ≤ n_m + 1 per mode.  Measured on the ladder
frame with the Appendix noise (14 modes, 96 sensors, I1, I2, J updated), the
misfit Σ R̂ᵀR̂ at the estimate has a null mean of about 1.7·10³ and a standard
deviation of about 1.4·10² (a parametric bootstrap; a χ² with as many degrees
of freedom would have half that spread), and the diagonal Q_i smears the
frequency information, the most precise datum, over all DOFs.  What the data
say, with the noise model of the Appendix taken literally, is the modal-data
χ² of :mod:`bayesupdate.eigensens` (A1 on λ, A2 isotropic on the unit
shapes, the modal scale factor profiled), which at its maximum is χ² with
ν = n_modes N_m − tr((DᵀD + Q_p⁻¹)⁻¹DᵀD) degrees of freedom to first order.
On the ladder, 15 noisy data sets gave T = 1351 ± 49 against ν = 1341
(√(2ν) = 52).  The same objective gives the Laplace evidence, so the test and
the ranking use one calibrated likelihood.  The false-alarm rates are
measured in ``studies/hidden_effect.py`` and ``studies/discovery_rates.py``.

Gap.  After each step the model at the modal estimate is compared with the
test over the paired modes: max and mean |frequency error| %, mean MAC, the
modal objective, Eq. 34's J of the kernel at the same parameters, the
p-value, and the unmatched test modes by name.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .effects import EFFECTS, Candidate, EffectError, Locations, generate_candidates, parse_hide
from .eigensens import EigensensitivityError
from .errors import InputError
from .evidence import (
    CandidateScore,
    FitTest,
    ModalData,
    ModalProblem,
    ModalState,
    RobustFit,
    log_evidence,
    modal_objective,
    modal_state,
    score_candidates,
)
from .fem.parametric import ParametricModel
from .localize import Localization, localize
from .modal.eigen import ModalError, solve_modes
from .residual import ResidualProblem
from .testdata.modes import TestModes
from .update import UpdateResult, prior_precision, update

__all__ = [
    "APPENDIX_SIGMA_OMEGA",
    "APPENDIX_EXPECTED_MAC",
    "CandidateScore",
    "DiscoveryResult",
    "FitTest",
    "Gap",
    "ModalState",
    "Pruned",
    "Step",
    "add_subcommands",
    "cmd_discover",
    "discover",
    "format_report",
    "gap_summary",
    "log_evidence",
    "modal_objective",
    "modal_state",
    "parse_hide",
    "score_candidates",
]

#: The Appendix's frequency noise: σ_ω² = 0.1140 (rad/s)².
APPENDIX_SIGMA_OMEGA = math.sqrt(0.1140)
#: The Appendix's shape noise, E[MAC] = 0.999.
APPENDIX_EXPECTED_MAC = 0.999
#: Share of a test shape in the model's rigid-body subspace above which an
#: unmatched test mode is named a lifted rigid-body mode.
RIGID_SHARE = 0.5


# ----------------------------------------------------------------- the gap
@dataclass(frozen=True)
class Gap:
    """Test–analysis gap of one step.

    Attributes
    ----------
    step : int
        0: the current parameters updated, before any effect; k: after k effects;
        −1: the model at its prior mean.
    max_freq_err_pct, mean_freq_err_pct : float
        Largest and mean |100 (f_model − f_test)/f_test| over the paired modes.
    mean_mac, min_mac : float
        Over the paired modes.
    diff_pct, mac : tuple of float
        Frequency error % and MAC per test mode (NaN where unmatched).
    objective : float
        The modal objective J (robust χ² + prior) at the estimate.
    residual_objective : float
        Eq. 34's J of the residual kernel at the same parameters.
    chi2_pvalue : float
        The fit test's p-value (NaN for the prior mean).
    unmatched : tuple of (int, str)
        1-based test modes with no model partner (MAC < 0.5, or a lifted
        rigid-body mode), and what they are in words.
    """

    step: int
    max_freq_err_pct: float
    mean_freq_err_pct: float
    mean_mac: float
    min_mac: float
    diff_pct: tuple[float, ...]
    mac: tuple[float, ...] = ()
    objective: float = math.nan
    residual_objective: float = math.nan
    chi2_pvalue: float = math.nan
    unmatched: tuple[tuple[int, str], ...] = ()

    def as_dict(self) -> dict:
        """JSON-ready fields."""
        return {"step": self.step, "max_freq_err_pct": _fl(self.max_freq_err_pct),
                "mean_freq_err_pct": _fl(self.mean_freq_err_pct),
                "mean_mac": _fl(self.mean_mac), "min_mac": _fl(self.min_mac),
                "objective": _fl(self.objective),
                "residual_objective": _fl(self.residual_objective),
                "chi2_pvalue": _fl(self.chi2_pvalue),
                "diff_pct": [_fl(v) for v in self.diff_pct],
                "mac": [_fl(v) for v in self.mac],
                "unmatched": [{"mode": i, "what": w} for i, w in self.unmatched]}


def _fl(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _rigid_shares(model: ParametricModel, p, test: TestModes, modes) -> dict[int, float]:
    """Share of each listed test shape in the model's rigid-body subspace at the sensors."""
    if not modes:
        return {}
    try:
        rigid = solve_modes(model.stiffness(p), model.mass(p), 1).rigid_shapes
    except ModalError:
        return {i: 0.0 for i in modes}
    if not rigid.shape[1]:
        return {i: 0.0 for i in modes}
    t = test.shapes / np.linalg.norm(test.shapes, axis=0)
    U, sv, _ = np.linalg.svd(rigid[test.dofs], full_matrices=False)
    U = U[:, sv > 1e-6 * sv.max()] if sv.size and sv.max() > 0 else U[:, :0]
    return {i: float(np.sum((U.T @ t[:, i]) ** 2)) for i in modes}


def gap_summary(model: ParametricModel, p: np.ndarray | None, test: TestModes, *,
                step: int = 0, objective: float = math.nan,
                residual_objective: float = math.nan, pvalue: float = math.nan,
                fit: RobustFit | None = None) -> Gap:
    """Compare the model at ``p`` with the test over its paired modes, as a :class:`Gap`.

    A test mode is paired when its MAC partner has MAC ≥ 0.5; the others are
    *unmatched* and named: a rigid-body mode of the model lifted to a test
    frequency (more than half of its shape in the model's rigid-body modes at
    the sensors), or a mode the model lacks.
    ``fit`` (a :class:`~bayesupdate.evidence.RobustFit` at ``p``) is computed
    when not given.
    """
    p = model.check_p(p)
    if fit is None:
        fit = ModalProblem(model, ModalData(test)).fit(p)
    f_t = test.frequencies_hz
    candidates = [i for i in range(test.n_modes)
                  if not (fit.pairing[i] >= 0 and fit.mac[i] >= 0.5)]
    shares = _rigid_shares(model, p, test, candidates)
    diff, mac, unmatched = [], [], []
    for i in range(test.n_modes):
        paired = fit.pairing[i] >= 0 and fit.mac[i] >= 0.5
        lifted = not paired and shares.get(i, 0.0) >= RIGID_SHARE
        if paired:
            fm = math.sqrt(max(fit.eigenvalues[fit.pairing[i]], 0.0)) / (2 * math.pi)
            diff.append(100.0 * (fm - f_t[i]) / f_t[i])
            mac.append(float(fit.mac[i]))
            continue
        diff.append(math.nan)
        mac.append(float(fit.mac[i]) if fit.pairing[i] >= 0 else math.nan)
        if lifted:
            what = (f"{f_t[i]:.4g} Hz: a rigid-body mode of the model lifted to a test "
                    f"frequency ({shares[i]:.2f} of its shape in the model's rigid-body modes): "
                    "a support or suspension stiffness the model lacks")
        else:
            best = f", best MAC {fit.mac[i]:.2f}" if fit.pairing[i] >= 0 else ""
            what = f"{f_t[i]:.4g} Hz: no model partner{best}: a mode the model lacks"
        unmatched.append((i + 1, what))
    d = np.abs([x for x in diff if np.isfinite(x)])
    m = np.array([x for x, y in zip(mac, diff) if np.isfinite(y)])
    return Gap(step, float(d.max()) if d.size else math.nan,
               float(d.mean()) if d.size else math.nan,
               float(m.mean()) if m.size else math.nan, float(m.min()) if m.size else math.nan,
               tuple(diff), tuple(mac), float(objective), float(residual_objective),
               float(pvalue), tuple(unmatched))


# --------------------------------------------------------------- workflow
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
                "step": self.index, "value": _fl(c.value(est)),
                "interval_95": [_fl(lo), _fl(hi)],
                "parameter": c.name, "estimate": _fl(est), "std": _fl(std),
                "quantity": c.quantity, "description": self.description,
                "log_evidence_gain": _fl(s.log_evidence_gain),
                "indistinguishable_from": [r.candidate.name for r in self.alternatives],
                "runner_up": [{"parameter": r.candidate.name, "kind": r.candidate.kind,
                               "log_evidence_gain": _fl(r.score)}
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
                "removal_cost": _fl(self.cost)}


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
            "tests": [{"statistic": _fl(s.test.statistic), "dof": _fl(s.test.dof),
                       "pvalue": _fl(s.test.pvalue), "alpha": s.test.alpha,
                       "outlier_modes": [i + 1 for i in s.test.outliers],
                       "passed": s.test.passed} for s in self.states],
            "parameters": [{"name": n, "estimate": _fl(v), "std": _fl(sd)}
                           for n, v, sd in zip(final.result.names, final.estimate,
                                               final.result.std_gn)],
            "residual_estimate_step0": [] if self.initial_update is None else [
                _fl(v) for v in self.initial_update.estimate],
            **({"meta": self.meta} if self.meta else {}),
        }


def _score_map(ranking: Sequence[CandidateScore]) -> dict:
    node: dict[int, float] = {}
    element: dict[int, float] = {}
    for s in ranking:
        if not np.isfinite(s.linear_gain):
            continue
        for n in s.candidate.nodes or ((s.candidate.node,) if s.candidate.node else ()):
            node[n] = max(node.get(n, -math.inf), s.linear_gain)
        if s.candidate.element is not None:
            e = s.candidate.element
            element[e] = max(element.get(e, -math.inf), s.linear_gain)
    return {"node": node, "element": element}


def _search_locations(model: ParametricModel, loc: Localization, n_nodes: int,
                      max_screen: int, kinds, fixed) -> tuple[Locations, list[Candidate]]:
    """Every node and element if the candidate count allows, else the top residual nodes."""
    geo = model.geometry
    if geo is not None and hasattr(geo, "nodes"):
        everywhere = Locations(tuple(sorted(geo.nodes)), tuple(sorted(geo.elements)), fixed)
    else:
        everywhere = Locations(tuple(dict.fromkeys(model.dofs.nodes().tolist())), (), fixed)
    cands = generate_candidates(model, everywhere, kinds)
    if len(cands) <= max_screen:
        return everywhere, cands
    top = [n for n, _ in loc.top_nodes(n_nodes)]
    near: list[int] = list(top)
    if geo is not None:
        for e in geo.elements.values():
            if any(n in top for n in e.nodes):
                near += list(e.nodes)
    where = Locations(tuple(dict.fromkeys(near)), tuple(e for e, _ in loc.top_elements(n_nodes)),
                      fixed)
    return where, generate_candidates(model, where, kinds)


def _build(base: ParametricModel, effects: Sequence[Candidate]) -> ParametricModel:
    m = base
    for c in effects:
        m = c.attach(m)
    return m


def _extras(effects: Sequence[Candidate]) -> dict:
    return {c.name: c for c in effects}


def _where(result_maps: Localization, score_map: dict | None, k: int = 6) -> dict:
    nodes = [n for n, _ in result_maps.top_nodes(k)]
    elements = [e for e, _ in result_maps.top_elements(k)]
    scored = []
    if score_map:
        scored = [n for n, _ in sorted(score_map["node"].items(), key=lambda t: -t[1])[:k]]
    return {"nodes_eq7": nodes, "elements_eq7": elements, "nodes_score": scored}


def discover(
    model: ParametricModel,
    test: TestModes,
    *,
    kinds: Sequence[str] | None = None,
    fixed: dict[str, float] | Sequence[str] | None = None,
    weighting: str = "flexibility",
    alpha: float = 0.01,
    min_gain: float = 3.0,
    max_steps: int = 3,
    n_refine: int = 6,
    per_kind: int = 2,
    max_iter: int = 15,
    max_screen: int = 6000,
    n_nodes: int = 6,
    prune: bool = True,
    initial: str = "update",
) -> DiscoveryResult:
    """Find, name and add the effects the model lacks (module docstring).

    Parameters
    ----------
    model : ParametricModel
        The current model; its parameters (those not ``fixed``) are updated.
    test : TestModes
        Test modes with a noise model (``sigma_omega`` > 0, ``expected_mac`` < 1).
    kinds : sequence of str, optional
        Effect kinds to consider (default: every kind in :data:`EFFECTS`).
    fixed : dict or sequence of str, optional
        Parameters held (at the given values, or at their initial values).
    weighting : str
        W of Eq. 32 of the Eq. 7 indicators (and of a residual step-0 update).
    alpha : float
        Level of the fit test ("something is missing" when p < alpha).
    min_gain : float
        Smallest log-evidence gain for adding an effect, and smallest removal
        cost for keeping one (nats).
    max_steps : int
        Most effects added.
    n_refine, per_kind : int
        Best-screened candidates fitted per step and screen, overall and per kind.
    max_iter : int
        Iterations of each candidate's fit.
    max_screen : int
        Largest number of candidates screened over the whole model; beyond it
        only the ``n_nodes`` nodes of largest Eq. 7 residual and their
        neighbours are searched.
    n_nodes : int
    prune : bool
        Re-test the effects already added after each new one (module docstring).
    initial : {"update", "prior"}
        Step 0 starts from the default estimator's update and the prior mean
        (``"update"``), or from the prior mean only (``"prior"``, faster; the
        modal fit is the same objective).

    Returns
    -------
    DiscoveryResult

    Raises
    ------
    InputError
        Unknown kinds or parameters, no noise model, or modes the modal fit
        cannot use (a repeated eigenvalue: one line saying which).
    """
    try:
        return _discover(model, test, kinds=kinds, fixed=fixed, weighting=weighting,
                         alpha=alpha, min_gain=min_gain, max_steps=max_steps, n_refine=n_refine,
                         per_kind=per_kind, max_iter=max_iter, max_screen=max_screen,
                         n_nodes=n_nodes, prune=prune, initial=initial)
    except EigensensitivityError as exc:
        raise InputError(f"discover: {exc}") from None


def _discover(model, test, *, kinds, fixed, weighting, alpha, min_gain, max_steps, n_refine,
              per_kind, max_iter, max_screen, n_nodes, prune, initial) -> DiscoveryResult:
    if kinds is not None:
        unknown = [k for k in kinds if k not in EFFECTS]
        if unknown:
            raise InputError(f"unknown effect kinds {unknown}; choose from {', '.join(EFFECTS)}")
    if not (test.sigma_omega and test.expected_mac is not None and test.expected_mac < 1):
        raise InputError("discover needs the test's noise model: sigma_omega > 0 (Eq. A1) and "
                         "expected_mac < 1 (Eq. A2)")
    if initial not in ("update", "prior"):
        raise InputError(f"initial={initial!r}: use 'update' or 'prior'")
    test.check_against(model.n_dof)
    values: dict[str, float] = {}
    if fixed:
        unknown = sorted(set(fixed) - set(model.names))
        if unknown:
            raise InputError(f"cannot fix unknown parameters {unknown}; the model has "
                             f"{model.names}")
        values = dict(fixed) if isinstance(fixed, dict) else {
            n: float(model.initial[model.names.index(n)]) for n in fixed}
        model = model.fixed(values)
    data = ModalData(test)
    nominal_fit = ModalProblem(model, data).fit(model.initial)
    nominal = gap_summary(model, None, test, step=-1, fit=nominal_fit)
    first = None
    if model.n_params:
        state = modal_state(model, data, model.initial, alpha=alpha)
        if initial == "update":
            try:
                first = update(model, test, weighting=weighting, tol=1e-5)
            except (InputError, ValueError, np.linalg.LinAlgError, ModalError):
                first = None
            if first is not None and np.all(np.isfinite(first.estimate)) and not np.allclose(
                    first.estimate, model.initial):
                other = modal_state(model, data, first.estimate, alpha=alpha)
                if other.result.objective < state.result.objective:
                    state = other
    else:  # nothing to update: the model as it is
        state = modal_state(model, data, None, alpha=alpha, max_iter=0)
    base, n_base = model, model.n_params

    states: list[ModalState] = []
    gaps: list[Gap] = []
    maps: list[Localization] = []
    scores: list[dict] = []

    def record(st: ModalState, step: int) -> None:
        try:
            problem = ResidualProblem(st.model, test, weighting=weighting)
            try:
                ev = problem.evaluate(st.estimate, jacobian=False)
            except ValueError:  # the condensed kernel's path can fail where the full one works
                ev = problem.evaluate(st.estimate, jacobian=True)
            dp = st.estimate - st.model.initial
            prec, _ = prior_precision(st.model)
            res_j = ev.misfit + float(dp @ (prec * dp))
            maps.append(localize(st.model, ev))
        except (InputError, ValueError, np.linalg.LinAlgError, ModalError):
            res_j = math.nan
            maps.append(Localization(np.zeros(st.model.n_dof), {}, {}))
        gaps.append(gap_summary(st.model, st.estimate, test, step=step,
                                objective=st.result.objective, residual_objective=res_j,
                                pvalue=st.test.pvalue, fit=st.fit))
        states.append(st)

    record(state, 0)
    found: list[Step] = []
    pruned: list[Pruned] = []
    reason = ""
    last_ranking: list[CandidateScore] = []
    for step in range(1, max_steps + 1):
        if state.test.passed:
            break
        _, cands = _search_locations(state.model, maps[-1], n_nodes, max_screen, kinds, values)
        neutral = {n_base + k: s.candidate.neutral for k, s in enumerate(found)}
        ranking = score_candidates(state, data, cands, n_refine=n_refine, per_kind=per_kind,
                                   max_iter=max_iter, reset=range(n_base), neutral=neutral)
        last_ranking = ranking
        scores.append(_score_map(ranking))
        best = next((r for r in ranking if r.qualified), None)
        if best is None or not best.log_evidence_gain > min_gain:
            g = "none" if best is None else f"{best.log_evidence_gain:.3g} ({best.candidate.name})"
            reason = (f"the model still disagrees with the test (p = {state.test.pvalue:.3g}"
                      + (f", {len(gaps[-1].unmatched)} unmatched test mode(s)"
                         if gaps[-1].unmatched else "")
                      + f") and no candidate of the library explains it: none gains more than "
                      f"{min_gain} nats of log evidence (best qualified: {g})")
            break
        found.append(Step(step, best, ranking, min_gain))
        state = best.state
        if prune and len(found) > 1:
            state, dropped = _prune(state, base, n_base, found, data, min_gain, alpha, max_iter,
                                    step)
            for d in dropped:
                found.remove(d.step)
            pruned += dropped
        record(state, step)
    effects = [s.candidate for s in found]
    for k, s in enumerate(found):  # the final model's estimate of each effect
        s.estimate = float(state.estimate[n_base + k])
        s.std = float(state.result.std_gn[n_base + k])
    p = state.test.pvalue
    if not reason:
        if state.test.passed and not found and not pruned:
            reason = f"the fit test passes at step 0 (p = {p:.3g} >= {alpha})"
        elif state.test.passed:
            reason = f"the fit test passes with {len(found)} added effect(s) (p = {p:.3g})"
        else:
            reason = (f"stopped after {max_steps} added effect(s); the model still disagrees "
                      f"with the test (p = {p:.3g} < {alpha}"
                      + (f", {len(gaps[-1].unmatched)} unmatched test mode(s)"
                         if gaps[-1].unmatched else "") + ")")
    verdict = {"agrees": bool(state.test.passed), "explained": bool(state.test.passed),
               "effects": [c.name for c in effects]}
    if state.test.passed:
        verdict["message"] = ("nothing missing: the model agrees with the test" if not found
                              else "the model with the effects found agrees with the test")
    else:
        where = _where(maps[-1], scores[-1] if scores else None)
        verdict.update(where)
        verdict["unmatched_modes"] = [{"mode": i, "what": w} for i, w in gaps[-1].unmatched]
        best = next((r for r in last_ranking if r.qualified), None)
        verdict["best_candidate"] = None if best is None else {
            "parameter": best.candidate.name, "log_evidence_gain": _fl(best.log_evidence_gain)}
        verdict["message"] = (
            "the model still disagrees with the test; no candidate of the library explains "
            f"{'it' if not found else 'the rest'}; the disagreement is largest at GRIDs "
            f"{', '.join(str(n) for n in where['nodes_eq7'][:6]) or '(no residual map)'} "
            "(Eq. 7 residual)"
            + (f" and the unmatched test modes {[i for i, _ in gaps[-1].unmatched]}"
               if gaps[-1].unmatched else ""))
    return DiscoveryResult(found, gaps, nominal, states, maps, scores, first, reason,
                           pruned=pruned, verdict=verdict)


def _prune(state: ModalState, base: ParametricModel, n_base: int, found: list[Step],
           data: ModalData, min_gain: float, alpha: float, max_iter: int,
           step: int) -> tuple[ModalState, list[Pruned]]:
    """Drop effects whose removal costs less than ``min_gain`` (the cheapest first, repeated)."""
    dropped: list[Pruned] = []
    current = list(found)
    exempt = current[-1]  # just added: its removal cost is its gain
    while len(current) > 1:
        costs = []
        for j, s in enumerate(current):
            if s is exempt and not dropped:
                continue
            rest = [x.candidate for x in current if x is not s]
            try:
                m = _build(base, rest)
                start = np.delete(state.estimate, n_base + j)
                st = modal_state(m, data, start, alpha=alpha, max_iter=max_iter,
                                 extras=_extras(rest))
            except (EffectError, EigensensitivityError, ModalError, np.linalg.LinAlgError):
                continue
            costs.append((state.log_evidence - st.log_evidence, j, st))
        if not costs:
            break
        cost, j, st = min(costs, key=lambda t: t[0])
        if not cost < min_gain:
            break
        dropped.append(Pruned(current[j], step, float(cost)))
        current.pop(j)
        state = st
    return state, dropped


# ------------------------------------------------------------ command line
def _mode_list(text: str | None, n: int) -> list[int] | None:
    """1-based list "1,2,5-8" -> 0-based positions."""
    if not text:
        return None
    out: list[int] = []
    for part in text.split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part.strip())
        if not m:
            raise InputError(f"--modes {text!r}: expected a list such as 1,2,5-8")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if lo < 1 or hi < lo or hi > n:
            raise InputError(f"--modes {text!r}: mode numbers must lie in 1..{n}")
        out += list(range(lo - 1, hi))
    if len(set(out)) != len(out):
        raise InputError(f"--modes {text!r}: a mode is listed twice")
    return out


def _read_test(path: str, model: ParametricModel) -> TestModes:
    from pathlib import Path

    if Path(path).suffix.lower() in (".uff", ".unv"):
        from .testdata.uff import read_uff_modes

        return read_uff_modes(path, model.dofs)
    from .testdata.jsonio import read_test_json

    return read_test_json(path)


def cmd_discover(args) -> int:
    """``discover MODEL --test TEST --out OUT [...]``: discovery.json, report.md, figures."""
    from .outputs import check_output_dir, staged_output
    from .plots_discover import plot_discovery
    from .sources import load_model

    check_output_dir(args.out, args.force)
    if str(args.model).lower().endswith(".toml"):
        from .casefile import load_case_any

        # a case file: its parametric model (parameters, priors) and, without --test, its test
        spec = load_case_any(args.model)
        model = spec.model
        test = spec.test if args.test is None else _read_test(args.test, model)
    elif args.test is None:
        raise InputError(f"{args.model}: --test is needed (only a .toml case file brings "
                         "its own test data)")
    else:
        model = load_model(args.model)
        test = _read_test(args.test, model)
    test.check_against(model.n_dof)
    modes = _mode_list(args.modes, test.n_modes)
    if modes is not None:
        test = test.select(modes)
    sigma = args.sigma_omega if args.sigma_omega is not None else (
        test.sigma_omega if test.sigma_omega else APPENDIX_SIGMA_OMEGA)
    emac = args.expected_mac if args.expected_mac is not None else (
        test.expected_mac if test.expected_mac is not None and test.expected_mac < 1
        else APPENDIX_EXPECTED_MAC)
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f"--sigma-omega {sigma}: must be a positive rad/s value")
    if not (0 < emac < 1):
        raise InputError(f"--expected-mac {emac}: must lie in (0, 1)")
    test = test.with_noise(sigma, emac)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()] if args.kinds else None
    fixed: dict[str, float] = {}
    for item in args.fix or ():
        name, sep, val = item.partition("=")
        if name not in model.names:
            raise InputError(f"--fix {item!r}: unknown parameter; the model has "
                             f"{', '.join(model.names)}")
        try:
            fixed[name] = float(val) if sep else float(model.initial[model.names.index(name)])
        except ValueError:
            raise InputError(f"--fix {item!r}: expected NAME or NAME=VALUE") from None
    result = discover(model, test, kinds=kinds, fixed=fixed or None, alpha=args.alpha)
    doc = result.as_dict()
    doc["model"], doc["test"] = str(args.model), str(args.test or args.model)
    doc["noise"] = {"sigma_omega": sigma, "expected_mac": emac}
    report = format_report(result, doc)
    with staged_output(args.out, force=args.force) as tmp:
        (tmp / "discovery.json").write_text(json.dumps(doc, indent=2))
        (tmp / "report.md").write_text(report)
        plot_discovery(result, tmp)
    if not args.quiet:
        print(report)
        print(f"wrote {args.out}/discovery.json, report.md and figures")
    return 0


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
    lines += [f"Fit test (modal χ² at its maximum, over the paired modes): step 0 T = "
              f"{t0.statistic:.5g} with ν = {t0.dof:.5g}, p = {t0.pvalue:.3g} (level "
              f"{t0.alpha})" + (f"; test modes outside the noise model (χ² above the cost "
                                f"of an unmatched mode): {[i + 1 for i in t0.outliers]}"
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


def add_subcommands(sub) -> None:
    """Add the ``discover`` subcommand to an argparse subparsers action."""
    p = sub.add_parser("discover", help="find, name and add the effect a model lacks")
    p.add_argument("model", help="built-in example name, NASTRAN .bdf, matrix case dir, or "
                                 ".toml case file (its parameters and, without --test, its "
                                 "test data)")
    p.add_argument("--test", default=None, help="test.json or a universal file (.uff/.unv); "
                                                "required unless MODEL is a .toml case file")
    p.add_argument("--out", required=True, help="output directory for discovery.json, "
                                                "report.md and the figures (refused if "
                                                "non-empty, unless --force)")
    p.add_argument("--force", action="store_true", help="replace the files of a non-empty --out")
    p.add_argument("--sigma-omega", type=float, default=None,
                   help="frequency noise, rad/s (A1; default: the test file's, else the "
                        f"Appendix's {APPENDIX_SIGMA_OMEGA:.4f})")
    p.add_argument("--expected-mac", type=float, default=None,
                   help="shape noise as E[MAC] (A2; default: the test file's, else 0.999)")
    p.add_argument("--modes", default=None, help="test modes to use, 1-based (e.g. 1-8,10)")
    p.add_argument("--kinds", default=None,
                   help=f"comma list of effect kinds (default all: {', '.join(EFFECTS)})")
    p.add_argument("--fix", nargs="*", metavar="NAME[=VALUE]", help="parameters held fixed")
    p.add_argument("--alpha", type=float, default=0.01, help="level of the fit test")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_discover)
