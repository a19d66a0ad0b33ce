"""Find the physics a model lacks: test, localize, propose, score, add, prune, repeat.

Updating parameters cannot fix a model that lacks a piece of physics (the
paper's LADDER needed joint springs before any update worked).  The workflow
of :func:`discover`:

1. **Is anything missing?**  Update the current parameters with the project's
   default estimator (:func:`bayesupdate.estimate.update.update`), then fit the modal
   data (:mod:`bayesupdate.discovery.evidence`) from that estimate and from the prior
   mean, keep the better fit, and test it: its χ² against χ²_ν, and whether
   every test mode has a model partner inside the noise model.  A test mode
   without one (a rigid-body mode that a support lifted, a mode the model
   lacks) is *unmatched*: it is named in the gap table, costs every model the
   same c_u (the mixture of :mod:`bayesupdate.discovery.evidence`), and fails the test.
2. **Where?**  The residual indicators of Eq. 7 (Sec. II.B, "zooming";
   :func:`bayesupdate.discovery.localize.localize`) are computed and drawn, and a
   score-test map decides: the linearized log-evidence gain of every candidate
   effect of every kind at every node and element of the model (one set of
   eigenvector derivatives for all of them), at the estimate and, when the
   estimate left its prior by more than 2 σ (it absorbed the missing effect),
   also at the prior mean; for unmatched test modes, a lift screen scores the
   stiffnesses that would raise a rigid-body mode onto them.  On models with
   more than ``max_screen`` candidates the search is restricted to the
   ``n_nodes`` nodes of largest Eq. 7 residual and their neighbours.
3. **What?**  Candidates of every registered kind (:mod:`bayesupdate.discovery.effects`):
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
χ² of :mod:`bayesupdate.estimate.eigensens` (A1 on λ, A2 isotropic on the unit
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

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..estimate.eigensens import EigensensitivityError
from ..estimate.update import update
from ..fem.dofs import ModelError
from ..fem.parametric import ParametricModel
from ..kernel.residual import ResidualProblem
from ..measured.modes import TestModes
from ..measured.noise_rule import APPENDIX_EXPECTED_MAC, APPENDIX_SIGMA_OMEGA
from ..modal.eigen import ModalError
from ..options import Options
from .effects import EFFECTS, Candidate, EffectError, Locations, generate_candidates
from .evidence import (
    FitTest,
    ModalData,
    ModalProblem,
    ModalState,
    log_evidence,
    modal_objective,
    modal_state,
)
from .findings import DiscoveryResult, Pruned, Step, format_report
from .gap import Gap, finite_or_none, gap_summary
from .hide import parse_hide
from .localize import Localization, localize
from .scoring import CandidateScore, score_candidates

__all__ = [
    "APPENDIX_SIGMA_OMEGA",
    "APPENDIX_EXPECTED_MAC",
    "CandidateScore",
    "DiscoverOptions",
    "DiscoveryResult",
    "FitTest",
    "Gap",
    "ModalState",
    "Pruned",
    "Step",
    "discover",
    "format_report",
    "gap_summary",
    "log_evidence",
    "modal_objective",
    "modal_state",
    "parse_hide",
    "score_candidates",
]



# --------------------------------------------------------------- workflow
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


@dataclass(frozen=True)
class DiscoverOptions(Options):
    """How :func:`discover` searches; each field is also a keyword of :func:`discover`.

    Attributes
    ----------
    kinds : tuple of str or None
        Effect kinds to consider (default: every kind in :data:`EFFECTS`).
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
    """

    kinds: tuple[str, ...] | None = field(
        default=None, metadata={"help": "comma list of effect kinds (default all: {kinds})"})
    weighting: str = "flexibility"
    alpha: float = field(default=0.01, metadata={"help": "level of the fit test"})
    min_gain: float = 3.0
    max_steps: int = 3
    n_refine: int = 6
    per_kind: int = 2
    max_iter: int = 15
    max_screen: int = 6000
    n_nodes: int = 6
    prune: bool = True
    initial: str = "update"

    owner = "discover()"

    def __post_init__(self) -> None:
        if self.kinds is not None:
            object.__setattr__(self, "kinds", tuple(self.kinds))


def discover(
    model: ParametricModel,
    test: TestModes,
    options: DiscoverOptions | None = None,
    *,
    fixed: dict[str, float] | Sequence[str] | None = None,
    **changes: Any,
) -> DiscoveryResult:
    """Find, name and add the effects the model lacks (module docstring).

    Parameters
    ----------
    model : ParametricModel
        The current model; its parameters (those not ``fixed``) are updated.
    test : TestModes
        Test modes with a noise model (``sigma_omega`` > 0, ``expected_mac`` < 1).
    options : DiscoverOptions, optional
        The search's settings (default :class:`DiscoverOptions`()).
    fixed : dict or sequence of str, optional
        Parameters held (at the given values, or at their initial values).
    **changes
        Fields of :class:`DiscoverOptions` to change (``kinds=["added_mass"]``,
        ``alpha=0.05``, ``max_steps=1``, ...).

    Returns
    -------
    DiscoveryResult

    Raises
    ------
    InputError
        Unknown kinds or parameters, no noise model, or modes the modal fit
        cannot use (a repeated eigenvalue: one line saying which).
    TypeError
        A keyword that is not a field of :class:`DiscoverOptions`.
    """
    opts = (options or DiscoverOptions()).with_changes(changes)
    try:
        return _discover(model, test, opts, fixed)
    except EigensensitivityError as exc:
        raise InputError(f"discover: {exc}") from None


def _check(model: ParametricModel, test: TestModes, opts: DiscoverOptions) -> None:
    """Refuse unknown kinds, test data without a noise model, an unknown ``initial``."""
    if opts.kinds is not None:
        unknown = [k for k in opts.kinds if k not in EFFECTS]
        if unknown:
            raise InputError(f"unknown effect kinds {unknown}; choose from {', '.join(EFFECTS)}")
    if not (test.sigma_omega and test.expected_mac is not None and test.expected_mac < 1):
        raise InputError("discover needs the test's noise model: sigma_omega > 0 (Eq. A1) and "
                         "expected_mac < 1 (Eq. A2)")
    if opts.initial not in ("update", "prior"):
        raise InputError(f"initial={opts.initial!r}: use 'update' or 'prior'")
    test.check_against(model.n_dof)


def _discover(model: ParametricModel, test: TestModes, opts: DiscoverOptions,
              fixed: dict[str, float] | Sequence[str] | None) -> DiscoveryResult:
    _check(model, test, opts)
    alpha, weighting, min_gain = opts.alpha, opts.weighting, opts.min_gain
    values: dict[str, float] = {}
    if fixed:
        try:
            values = model.held(fixed)
        except ModelError as err:
            raise InputError(f"cannot fix: {err}") from None
        model = model.fixed(values)
    data = ModalData(test)
    nominal_fit = ModalProblem(model, data).fit(model.initial)
    nominal = gap_summary(model, None, test, step=-1, fit=nominal_fit)
    first = None
    if model.n_params:
        state = modal_state(model, data, model.initial, alpha=alpha)
        if opts.initial == "update":
            try:
                # discovery expects the model to be wrong: a rejected fit is its cue, not a
                # reason to search other starts
                first = update(model, test, weighting=weighting, tol=1e-5, search="off")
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
            prec = st.model.prior.precision_p
            res_j = ev.misfit + float(dp @ (prec * dp))
            maps.append(localize(st.model, ev))
        except (InputError, ValueError, np.linalg.LinAlgError, ModalError):
            res_j = math.nan
            maps.append(Localization(np.zeros(st.model.n_dof), {}, {}))
        gaps.append(gap_summary(st.model, st.estimate, test, step=step,
                                objective=st.result.objective, residual_objective=res_j,
                                # no mode inside the noise model: nothing to test
                                pvalue=st.test.pvalue if np.any(st.fit.inlier) else math.nan,
                                fit=st.fit))
        states.append(st)

    record(state, 0)
    found: list[Step] = []
    pruned: list[Pruned] = []
    reason = ""
    last_ranking: list[CandidateScore] = []
    for step in range(1, opts.max_steps + 1):
        if state.test.passed:
            break
        _, cands = _search_locations(state.model, maps[-1], opts.n_nodes, opts.max_screen,
                                     opts.kinds, values)
        neutral = {n_base + k: s.candidate.neutral for k, s in enumerate(found)}
        ranking = score_candidates(state, data, cands, n_refine=opts.n_refine,
                                   per_kind=opts.per_kind, max_iter=opts.max_iter,
                                   reset=range(n_base), neutral=neutral)
        last_ranking = ranking
        scores.append(_score_map(ranking))
        best = next((r for r in ranking if r.qualified), None)
        if best is None or not best.log_evidence_gain > min_gain:
            g = "none" if best is None else f"{best.log_evidence_gain:.3g} ({best.candidate.name})"
            reason = (f"the model still disagrees with the test (p = {state.test.pvalue:.3g}"
                      + _unmatched_note(gaps[-1])
                      + f") and no candidate of the library explains it: none gains more than "
                      f"{min_gain} nats of log evidence (best qualified: {g})")
            break
        found.append(Step(step, best, ranking, min_gain))
        state = best.state
        if opts.prune and len(found) > 1:
            state, dropped = _prune(state, base, n_base, found, data, opts, step)
            for d in dropped:
                found.remove(d.step)
            pruned += dropped
        record(state, step)
    for k, s in enumerate(found):  # the final model's estimate of each effect
        s.estimate = float(state.estimate[n_base + k])
        s.std = float(state.result.std_gn[n_base + k])
    reason = reason or _reason(state, found, pruned, gaps[-1], opts)
    verdict = _verdict(state, found, gaps[-1], maps[-1], scores[-1] if scores else None,
                       last_ranking)
    return DiscoveryResult(found, gaps, nominal, states, maps, scores, first, reason,
                           pruned=pruned, verdict=verdict)


def _unmatched_note(gap: Gap) -> str:
    """``", 2 unmatched test mode(s)"``, or nothing when every test mode has a partner."""
    return f", {len(gap.unmatched)} unmatched test mode(s)" if gap.unmatched else ""


def _reason(state: ModalState, found: Sequence[Step], pruned: Sequence[Pruned], gap: Gap,
            opts: DiscoverOptions) -> str:
    """Why the search stopped, when it was not for want of a candidate."""
    p, alpha = state.test.pvalue, opts.alpha
    # the pair's p is Bonferroni's 2 min(p_T, p_f), capped at 1: both are named
    both = (f"p = {p:.3g}: χ² p = {state.test.chi2_pvalue:.3g}, "
            f"frequency p = {state.test.frequency_pvalue:.3g}")
    if state.test.passed and not found and not pruned:
        return f"the fit test passes at step 0 ({both}; level {alpha})"
    if state.test.passed:
        return f"the fit test passes with {len(found)} added effect(s) ({both})"
    return (f"stopped after {opts.max_steps} added effect(s); the model still disagrees "
            f"with the test (p = {p:.3g} < {alpha}" + _unmatched_note(gap) + ")")


def _verdict(state: ModalState, found: Sequence[Step], gap: Gap, where_map: Localization,
             score_map: dict | None, ranking: Sequence[CandidateScore]) -> dict:
    """The verdict of the JSON and the report: agrees, or where it disagrees and why."""
    verdict = {"agrees": bool(state.test.passed), "explained": bool(state.test.passed),
               "effects": [s.candidate.name for s in found]}
    if state.test.passed:
        verdict["message"] = ("nothing missing: the model agrees with the test" if not found
                              else "the model with the effects found agrees with the test")
        return verdict
    where = _where(where_map, score_map)
    verdict.update(where)
    verdict["unmatched_modes"] = [{"mode": i, "what": w} for i, w in gap.unmatched]
    best = next((r for r in ranking if r.qualified), None)
    verdict["best_candidate"] = None if best is None else {
        "parameter": best.candidate.name,
        "log_evidence_gain": finite_or_none(best.log_evidence_gain)}
    verdict["message"] = (
        "the model still disagrees with the test; no candidate of the library explains "
        f"{'it' if not found else 'the rest'}; the disagreement is largest at GRIDs "
        f"{', '.join(str(n) for n in where['nodes_eq7'][:6]) or '(no residual map)'} "
        "(Eq. 7 residual)"
        + (f" and the unmatched test modes {[i for i, _ in gap.unmatched]}"
           if gap.unmatched else ""))
    return verdict


def _prune(state: ModalState, base: ParametricModel, n_base: int, found: list[Step],
           data: ModalData, opts: DiscoverOptions,
           step: int) -> tuple[ModalState, list[Pruned]]:
    """Drop effects whose removal costs less than ``min_gain`` (the cheapest first, repeated).

    Parameters
    ----------
    state : ModalState
        The current model with every effect of ``found``, fitted.
    base : ParametricModel
        The model without the effects; its ``n_base`` parameters come first.
    n_base : int
    found : list of Step
        The effects added, in order (the last is kept).
    data : ModalData
    opts : DiscoverOptions
        ``min_gain``, ``alpha`` and ``max_iter`` are used.
    step : int
        The current step, recorded on each dropped effect.

    Returns
    -------
    state : ModalState
        The model without the dropped effects, fitted.
    dropped : list of Pruned
    """
    min_gain, alpha, max_iter = opts.min_gain, opts.alpha, opts.max_iter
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
