"""Scoring candidate effects: the score test, reduced-basis screens and the refined fits.

Each candidate is screened cheaply on the current model's modal state
(:mod:`.evidence`), the promising ones are refined by a fit, and their log-evidence
gain is what :func:`~bayesupdate.discovery.discover.discover` ranks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..estimate.eigensens import (
    EigensensitivityError,
)
from ..measured.modes import TestModes
from ..modal.eigen import ModalError, solve_modes
from ..options import Options
from .effects import Candidate
from .evidence import ModalState, modal_state
from .findings import CandidateScore
from .modal_fit import (
    CLOSE_GAP,
    ModalData,
    ModalProblem,
    RobustFit,
    as_data,
)
from .reanalysis import Reanalysis

__all__ = ["CandidateScore", "ScoringOptions", "score_candidates"]

#: Candidates of each kind that the secant screen sees: the largest score-test magnitudes
#: and the largest score-test gains.
SHORT_MAGNITUDE, SHORT_GAIN = 32, 16
#: Secant gains within SCREEN_TIE nats or a share SCREEN_REL of a family's last pick are fitted
#: too, MAX_TIES of them: the screen holds the other parameters and reduces the basis, and a
#: missing member 4 % below the pick was the truth (grillage trial 15)
SCREEN_TIE, SCREEN_REL, MAX_TIES = 1.0, 0.05, 4
#: Candidates of each family whose best secant-screen value is refined by a golden-section
#: search: the GOLDEN_TOP best (more than a family's picks, ``per_kind`` = 2, and its ties),
#: and any within a share GOLDEN_REL of the best gain (frame joint trial 10: the true release
#: screened 5 % below a dozen look-alikes on the grid, and only its refined value ties them)
GOLDEN_TOP, GOLDEN_REL = 6, 0.10


def _family(c: Candidate) -> str:
    """The group a candidate is short-listed and picked in: its kind, releases apart.

    A modelled joint's stiffness and a member end released into a spring are
    both joint springs, but a model has a few of the first and hundreds of
    the second: ranked together, a soft modelled joint is crowded out.
    """
    return c.kind if c.release is None else f"{c.kind}/release"


def _screen_mask(fit: RobustFit, data: ModalData) -> np.ndarray:
    """Rows of the stacked residual kept by the score test (close modes: eigenvalue only)."""
    n_t, n_m = data.n_modes, data.m.size
    keep = np.ones((n_t, 1 + n_m))
    f = np.sqrt(np.maximum(fit.eigenvalues, 0.0))
    for i, j in enumerate(fit.pairing):
        if j < 0:
            continue
        others = np.delete(f, j)
        if others.size and np.min(np.abs(others - f[j])) < CLOSE_GAP * f[j]:
            keep[i, 1:] = 0.0
    return keep.ravel()


def _screen(state: ModalState, candidates: Sequence[Candidate],
            problem: ModalProblem | None = None) -> list[CandidateScore]:
    """Score test of every candidate: Schur-complement Gauss–Newton gain at the current fit.

    The shape rows of a test mode whose model partner lies within
    :data:`CLOSE_GAP` (relative frequency) of another model mode are left
    out: there a tiny change rotates the pair, and those derivatives would
    swamp every candidate's column (the eigenvalue rows stay).
    """
    model, fit = state.model, state.fit
    data = state.data
    problem = problem or ModalProblem(model, data)
    if fit.jac is None:
        problem.jacobian(fit)
    keep = _screen_mask(fit, data)
    r, J = fit.residual * keep, fit.jac * keep[:, None]
    prec = model.prior.precision_p
    p = state.estimate
    A = J.T @ J + np.diag(prec)
    g = J.T @ r + prec * (p - model.initial)
    Jc = problem.columns(fit, [c.screen_dK for c in candidates],
                         [c.screen_dM for c in candidates]) * keep[:, None]
    try:
        Ainv_h = np.linalg.solve(A, J.T @ Jc)
        Ainv_g = np.linalg.solve(A, g)
    except np.linalg.LinAlgError:
        Ainv_h, Ainv_g = np.zeros((p.size, len(candidates))), np.zeros(p.size)
    hc = J.T @ Jc
    jj = np.einsum("ij,ij->j", Jc, Jc)
    jr = Jc.T @ r
    out = []
    for k, c in enumerate(candidates):
        gauss = c.gaussian_prior
        pc = 1.0 / c.prior_std**2 if gauss else 0.0
        s = float(jj[k] + pc - hc[:, k] @ Ainv_h[:, k])
        gt = float(jr[k] + pc * (c.screen_zero - c.initial) - hc[:, k] @ Ainv_g)
        if not (s > 0 and np.isfinite(s) and np.isfinite(gt)):
            out.append(CandidateScore(c, -math.inf, note="no sensitivity"))
            continue
        step = -gt / s
        mag = 0.5 * gt**2 / s
        if not c.screen_sign_ok(step):
            out.append(CandidateScore(c, -math.inf, step, note="would leave its bounds",
                                      magnitude=mag))
            continue
        if gauss:
            gain = 0.5 * gt**2 / s + 0.5 * math.log(pc / s) + c.log_prior_normalizer()
        else:  # a share prior: its density and its width (as for a release's compliance)
            gain = (0.5 * gt**2 / s - 0.5 * math.log(s + c.evidence_precision(step))
                    + c.screen_log_prior(step))
        out.append(CandidateScore(c, float(gain), float(step), magnitude=mag))
    return out


def _lift_screen(state: ModalState, candidates: Sequence[Candidate],
                 scores: list[CandidateScore]) -> None:
    """Score candidates on unmatched test modes near the model's rigid-body modes.

    A stiffness p ΔK added to a model with rigid-body modes Φ_R lifts them to
    the eigenpairs of p Φ_Rᵀ ΔK Φ_R (first order, Φ_Rᵀ M Φ_R = I).  For each
    unmatched test mode the lifted shape of largest MAC gives its predicted χ²
    (shape part; the value p puts it at the test frequency), and a gain
    ½ (c_u − χ²) when that is below c_u.  Updates ``scores`` in place.
    """
    fit, data, model = state.fit, state.data, state.model
    unmatched = fit.unmatched
    if not unmatched:
        return
    try:
        sol = solve_modes(model.stiffness(state.estimate), model.mass(state.estimate), 1)
    except ModalError:
        return
    R = sol.rigid_shapes
    if R.shape[1] == 0:
        return
    Rm = R[data.m]
    for k, c in enumerate(candidates):
        dK = c.screen_dK
        if dK is None or c.multiplier or dK.nnz == 0:
            continue
        A = R.T @ (dK @ R)
        A = 0.5 * (A + A.T)
        w, y = np.linalg.eigh(A)
        best = None
        for lam_c, v in zip(w, y.T):
            if lam_c <= 1e-12 * max(1.0, float(np.abs(w).max())):
                continue
            a = Rm @ v
            aa = float(a @ a)
            if aa <= 0:
                continue
            for i in unmatched:
                t = data.t[:, i]
                mac = float(a @ t) ** 2 / aa
                chi2 = (1.0 - mac) / data.s_phi[i] ** 2
                gain = 0.5 * (data.c_u[i] - chi2)
                value = data.lam_t[i] / lam_c
                if gain > 0 and (best is None or gain > best[0]):
                    best = (gain, value)
        if best is not None and best[0] > scores[k].linear_gain:
            scores[k] = CandidateScore(c, float(best[0]), float(best[1] - c.zero),
                                       note="lifts a rigid-body mode to an unmatched test mode",
                                       lift_value=float(best[1]),
                                       magnitude=max(scores[k].magnitude, float(best[0])))


def _secant_screen(state: ModalState, scores: list[CandidateScore],
                   base: float | None = None) -> dict[str, tuple]:
    """Reduced-basis (secant) screen: {name: (gain, best value)} for the scored candidates.

    Each candidate is evaluated at a few finite values (:meth:`Candidate.secant_values`)
    with the current parameters held: gain = ½ (J − J_c(v) − prior_c(v)) at
    the best v, no Occam term (a ranking, not the evidence).  Robust where the
    score test is not — close modes that mix, a strongly non-linear joint, a
    rigid-body mode lifted onto an unmatched test mode.  For the
    :data:`GOLDEN_TOP` best of each family and those within
    :data:`GOLDEN_REL` of its best, the best of the few values is refined by a
    golden-section search (:func:`_golden`).
    ``base`` is the misfit the gain is measured from (default the state's:
    another line's state is screened against the current model's misfit).
    """
    out: dict[str, tuple] = {}
    if not scores:
        return out
    try:
        re = Reanalysis(state)
    except (ModalError, np.linalg.LinAlgError, ValueError, RuntimeError):
        return out
    base = state.fit.misfit if base is None else float(base)
    fit = state.fit
    lost = fit.lost
    grid: dict[str, tuple] = {}  # name: (best (J, v) of the grid, J(v), grid, bound, family)
    for s in scores:
        c = s.candidate
        try:
            rows = c.local_change(c.zero)[0]
            if rows.size == 0:
                continue
            V_m, V_r, Kr = re.basis(rows)
        except (np.linalg.LinAlgError, ValueError, IndexError):
            continue
        values = list(c.secant_values(s.step, s.lift_value))
        if lost and c.release is None and not c.multiplier:
            values += re.match(c, V_m, V_r, Kr, lost)

        def held(v, c=c, V_m=V_m, V_r=V_r, Kr=Kr) -> float:
            """2 × (−gain) at v with the base parameters held (∞ where it cannot be solved)."""
            try:
                _, dk, dm = c.local_change(v)
            except np.linalg.LinAlgError:
                return math.inf
            f = re.fit(V_m, V_r, Kr, dk, dm)
            if f is None:
                return math.inf
            if not c.gaussian_prior:
                prior = -2.0 * c.evidence_term(v)
            else:
                prior = ((v - c.initial) / c.prior_std) ** 2
            return f.misfit + prior - base

        best = min(((held(v), v) for v in values), key=lambda t: t[0])
        grid[c.name] = (best, held, values, c.upper, _family(c))
    # a narrow basin between the grid's values (see _golden), searched for the best few
    # of every family alike: a finer search for some kinds only would rank them above
    # the others; far below a family's best (its picks and ties) it would rarely pick one
    for fam in dict.fromkeys(g[4] for g in grid.values()):
        members = sorted((name for name, g in grid.items() if g[4] == fam),
                         key=lambda name: grid[name][0][0])
        lead = -0.5 * grid[members[0]][0][0]  # the family's best grid gain
        near = [name for name in members[GOLDEN_TOP:]
                if lead > 0 and -0.5 * grid[name][0][0] >= (1.0 - GOLDEN_REL) * lead]
        for name in members[:GOLDEN_TOP] + near:
            start, held, values, top, _ = grid[name]
            if np.isfinite(start[0]):
                grid[name] = (_golden(held, start, values, top), *grid[name][1:])
    for name, ((j, v), *_) in grid.items():
        out[name] = (-0.5 * j, v) if np.isfinite(j) else (-math.inf, math.nan)
    return out


def _golden(fun, start: tuple[float, float], values: Sequence[float], top: float = math.inf,
            n_iter: int = 8) -> tuple[float, float]:
    """Golden-section search of ln v between the grid's neighbours of its best value.

    A multiplier's misfit can have a basin narrower than the grid's steps
    (a soft joint at 0.27 whose modes cross: 1.4·10³ there, 4·10⁴ at the
    grid's 0.25).

    Parameters
    ----------
    fun : callable
        v ↦ the misfit to minimize.
    start : (float, float)
        The grid's best (misfit, v).
    values : sequence of float
        The grid.
    top : float
        The parameter's upper bound.

    Returns
    -------
    (float, float)
        The best (misfit, v) found, ``start`` if none is better.
    """
    grid = sorted(v for v in dict.fromkeys(values) if v > 0)
    v0 = start[1]
    if v0 <= 0 or v0 not in grid:
        return start
    k = grid.index(v0)
    lo = math.log(grid[k - 1]) if k > 0 else math.log(v0) - 0.5
    hi = math.log(grid[k + 1]) if k + 1 < len(grid) else math.log(v0) + 0.1
    hi = min(hi, math.log(top)) if top > v0 else math.log(v0)
    best = [start]

    def f(x: float) -> float:
        v = math.exp(x)
        j = fun(v)
        if j < best[0][0]:
            best[0] = (j, v)
        return j

    r = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - r * (hi - lo), lo + r * (hi - lo)
    fa, fb = f(a), f(b)
    for _ in range(n_iter):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - r * (hi - lo)
            fa = f(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + r * (hi - lo)
            fb = f(b)
    return best[0]


def _refine(state: ModalState, score: CandidateScore, lines: Sequence, max_iter: int,
            tol: float, extra_values: Sequence[float] = ()) -> CandidateScore:
    """Fit the model with the candidate: a 1-D search of its value on each line, then LM."""
    c = score.candidate
    data = state.data
    try:
        new = c.attach(state.model)
    except Exception as exc:  # noqa: BLE001 - a candidate that cannot be built is skipped
        return CandidateScore(c, score.linear_gain, score.step, -math.inf, note=str(exc))
    values = list(c.trial_values(score.step, score.lift_value)) + [
        float(v) for v in extra_values if np.isfinite(v)]
    problem = ModalProblem(new, data)
    prec = new.prior.precision_p

    def objective(base: np.ndarray, v: float) -> float:
        pp = np.append(base, v)
        try:
            f = problem.fit(pp)
        except (ModalError, np.linalg.LinAlgError):
            return math.inf
        dp = pp - new.initial
        return f.misfit + float(dp @ (prec * dp))

    trials = []
    for li, base in enumerate(lines):
        line = [(objective(base, v), v) for v in values]
        line = [t for t in line if np.isfinite(t[0])]
        if line and c.multiplier:
            line.append(_golden(lambda v, base=base: objective(base, v),
                                min(line, key=lambda t: t[0]), values, c.upper))
        trials += [(j, li, np.append(base, v)) for j, v in line]
    if not trials:
        return CandidateScore(c, score.linear_gain, score.step, -math.inf,
                              note="the model cannot be solved at any trial value")
    best = min(trials, key=lambda t: (t[0], t[1]))
    extras = dict(state.extras)
    extras[c.name] = c
    try:
        st = modal_state(new, data, best[2], alpha=state.test.alpha, max_iter=max_iter,
                         tol=tol, extras=extras)
    except (EigensensitivityError, ModalError, np.linalg.LinAlgError) as exc:
        return CandidateScore(c, score.linear_gain, score.step, -math.inf, note=str(exc))
    cov = st.result.covariance
    std = float(np.sqrt(cov[-1, -1])) if cov.size and np.isfinite(cov[-1, -1]) else math.nan
    est = float(st.estimate[-1])
    gain = float(st.log_evidence - state.log_evidence)
    why = c.out_of_bounds(est, std)
    return CandidateScore(c, score.linear_gain, score.step, gain, est, std, st,
                          note=why or "", disqualified=bool(why), lift_value=score.lift_value)


def _siblings(picks: Sequence[CandidateScore],
              ranked: Sequence[CandidateScore]) -> list[CandidateScore]:
    """The other component sets of every picked member-end release (and its whole joint).

    The score test linearizes a release at rigid; between the component sets
    of one member end (all rotations, one axis, translations) that ranking
    is a poor guide to the fitted one, so they are fitted together.
    """
    ends = {(s.candidate.element, s.candidate.node) for s in picks
            if s.candidate.release is not None}
    grids = {node for _, node in ends}
    if not ends:
        return []
    return [s for s in ranked if s.candidate.release is not None and (
        (s.candidate.element, s.candidate.node) in ends
        or (s.candidate.element is None and s.candidate.node in grids))]


@dataclass(frozen=True)
class ScoringOptions(Options):
    """How :func:`score_candidates` screens and fits; each field is also its keyword.

    Attributes
    ----------
    n_refine, per_kind : int
        Best-screened candidates fitted, overall and per kind.
    max_iter : int
        Iterations of each candidate's fit.
    tol : float
        Its convergence threshold on the relative step.
    n_short : int
        Largest score-test magnitudes of each line short-listed for the secant screen.
    """

    n_refine: int = 6
    per_kind: int = 2
    max_iter: int = 15
    tol: float = 1e-5
    n_short: int = 60

    owner = "score_candidates()"


def score_candidates(state: ModalState, test: TestModes | ModalData | None,
                     candidates: Sequence[Candidate], options: ScoringOptions | None = None, *,
                     reset: Sequence[int] = (), neutral: Mapping[int, float] | None = None,
                     **changes: Any) -> list[CandidateScore]:
    """Screen every candidate by its score test, then fit the best ``n_refine``.

    The score test is made at the current estimate and, when ``reset`` names
    parameters and one of them lies more than 2 prior standard deviations from
    its prior mean, also at the estimate with those reset to their prior mean
    (an estimate that absorbed a missing effect can be far from the truth, and
    a linearization there a poor guide); with unmatched test modes the lift
    screen adds its scores.  The best ``n_refine`` of each screen and the best
    ``per_kind`` of each kind in each screen are fitted (a strongly non-linear
    effect — a joint at a fraction of its rate — can rank low overall against
    the linear kinds, but first among its own kind), and the best score test of
    each kind (the secant screen holds the current parameters, which may have
    absorbed the effect: a missing mass imitated by a lower modulus), with every component set
    of each picked member-end release.  Each fit starts from the
    best of a 1-D search of the candidate's value on the same one or two
    lines, then runs Levenberg–Marquardt on all parameters.

    Parameters
    ----------
    state : ModalState
        The current model, fitted.
    test : TestModes or ModalData or None
        The data (default: the state's).
    candidates : sequence of Candidate
    options : ScoringOptions, optional
        The screen's and the fits' settings (default :class:`ScoringOptions`()).
    reset : sequence of int
        Indices of the parameters reset to their prior mean for the second line.
    neutral : mapping of int to float, optional
        Parameters set to these values (the effects already added, at no effect)
        for a further line.
    **changes
        Fields of :class:`ScoringOptions` to change (``n_refine=2``, ``max_iter=10``, ...).

    Returns
    -------
    list of CandidateScore
        The qualified fits first, by log-evidence gain, then the disqualified
        and failed fits, then the rest by screening score.
    """
    opts = (options or ScoringOptions()).with_changes(changes)
    if not candidates:
        return []
    if state.data is None:
        state.data = as_data(test)
    lines, line_states, screens = _lines(state, list(candidates), reset, neutral)
    short = _shortlist(line_states, screens, opts)
    for ls in line_states:
        secant = _secant_screen(ls, list(short.values()), state.fit.misfit)
        for name, (g, v) in secant.items():
            if g > short[name].secant_gain:
                short[name].secant_gain, short[name].secant_value = g, v
    chosen = _choose(short, opts)
    refined = []
    for s in chosen.values():
        r = _refine(state, s, lines, opts.max_iter, opts.tol, (s.secant_value,))
        r.magnitude, r.secant_gain, r.secant_value = s.magnitude, s.secant_gain, s.secant_value
        refined.append(r)
    refined.sort(key=lambda s: (not s.qualified,
                                -(s.log_evidence_gain if s.log_evidence_gain is not None
                                  and np.isfinite(s.log_evidence_gain) else -math.inf)))
    best_screen: dict[str, CandidateScore] = {}
    for sc in screens:
        for s in sc:
            old = best_screen.get(s.candidate.name)
            if old is None or s.linear_gain > old.linear_gain:
                best_screen[s.candidate.name] = s
    rest = sorted((s for n, s in best_screen.items() if n not in chosen),
                  key=lambda s: -s.linear_gain)
    return refined + rest


def _lines(state: ModalState, candidates: list[Candidate], reset: Sequence[int],
           neutral: Mapping[int, float] | None) -> tuple[list, list, list]:
    """The lines the candidates are screened and fitted on, their states and their screens.

    Returns
    -------
    lines : list of ndarray, each (n_p,)
        The estimate, then (when it moved far) the estimate with ``reset`` at
        the prior mean, then the estimate with ``neutral`` set.
    line_states : list of ModalState
        The states of the lines whose model could be solved.
    screens : list of list of CandidateScore
        The score test and lift screen of each of those states.
    """
    lines = [state.estimate]
    line_states = [state]
    first = _screen(state, candidates)
    _lift_screen(state, candidates, first)
    screens = [first]
    extra_lines = []
    if len(reset):
        idx = list(reset)
        p = state.estimate.copy()
        p[idx] = state.model.initial[idx]
        std = state.model.prior.std_p
        with np.errstate(invalid="ignore", divide="ignore"):
            far = np.abs(state.estimate[idx] - p[idx]) / std[idx]
        moved = ~np.isclose(state.estimate[idx], p[idx], rtol=1e-3)
        # an estimate that has absorbed the effect (far from its prior), or one fitted
        # to a test whose modes the model has lost (mis-paired: grillage support trial
        # 12 lowers E 3.5 % and the true spring screens 300× worse there)
        if np.any(far > 2.0) or np.any(~np.isfinite(std[idx]) & moved) or (
                state.fit.lost and np.any(moved)):
            extra_lines.append(p)
    if neutral:
        p = state.estimate.copy()
        for j, v in neutral.items():
            p[int(j)] = float(v)
        extra_lines.append(p)
    for p in extra_lines:
        lines.append(p)
        try:
            other = modal_state(state.model, state.data, p, alpha=state.test.alpha,
                                max_iter=0, extras=state.extras)
        except (EigensensitivityError, ModalError, np.linalg.LinAlgError):
            continue
        line_states.append(other)
        sc = _screen(other, candidates)
        _lift_screen(other, candidates, sc)
        screens.append(sc)
    return lines, line_states, screens


def _shortlist(line_states: Sequence[ModalState], screens: Sequence[list[CandidateScore]],
               opts: ScoringOptions) -> dict[str, CandidateScore]:
    """The candidates the secant screen sees, by name (the best score of each)."""
    # shortlist: the largest score-test magnitudes (whatever the sign of the step),
    # the best of each kind, the lift picks and the siblings of picked releases
    per_kind = opts.per_kind
    short: dict[str, CandidateScore] = {}
    for ls, sc in zip(line_states, screens):
        by_mag = sorted(sc, key=lambda s: -s.magnitude)
        finite = [s for s in by_mag if np.isfinite(s.magnitude)]
        picks = finite[:opts.n_short]
        by_gain = sorted(finite, key=lambda s: -s.linear_gain)
        for kind in dict.fromkeys(_family(s.candidate) for s in finite):
            # many of a kind (every unjoined pair of nearby grids a missing member) and a
            # strongly non-linear one among them: the score test ranks it ~10-25th of its kind
            picks += [s for s in finite
                      if _family(s.candidate) == kind][:max(per_kind, SHORT_MAGNITUDE)]
            picks += [s for s in by_gain if _family(s.candidate) == kind][:SHORT_GAIN]
        picks += [s for s in finite if s.lift_value is not None][:max(per_kind, 4)]
        picks += _siblings(picks, finite)
        if ls.fit.lost:
            # test modes the model has lost: the score test is blind to what would bring
            # them back (a stiff spring pinning a free grid moves every mode), the
            # secant screen's matching values are not — every added quantity is screened
            picks += [s for s in sc if s.candidate.release is None
                      and not s.candidate.multiplier]
        for s in picks:
            old = short.get(s.candidate.name)
            if old is None or s.linear_gain > old.linear_gain:
                short[s.candidate.name] = s
    return short


def _choose(short: dict[str, CandidateScore],
            opts: ScoringOptions) -> dict[str, CandidateScore]:
    """The short-listed candidates that are fitted, by name, in the order of their picking."""
    per_kind = opts.per_kind
    ranked = sorted(short.values(), key=lambda s: (-s.secant_gain, -s.linear_gain))
    ranked = [s for s in ranked if np.isfinite(s.secant_gain) or np.isfinite(s.linear_gain)]
    chosen: dict[str, CandidateScore] = {}
    picks = ranked[:opts.n_refine]
    by_linear = sorted(ranked, key=lambda s: -s.linear_gain)
    for kind in dict.fromkeys(_family(s.candidate) for s in ranked):
        family = [s for s in ranked if _family(s.candidate) == kind]
        picks += family[:per_kind]
        # and those the screen cannot tell from them (a spring at either end of an
        # axially rigid member): the fits decide, and the report names the ties —
        # ties of a gain, not of candidates that change nothing (an in-plane spring
        # on a grillage measured out of plane)
        last = family[per_kind - 1].secant_gain if len(family) > per_kind else -math.inf
        if last > SCREEN_TIE:
            floor = last - max(SCREEN_TIE, SCREEN_REL * last)
            picks += [s for s in family[per_kind:] if s.secant_gain >= floor][:MAX_TIES]
        # and the kind's best score test: the secant screen holds the current parameters,
        # so an effect they have absorbed (a missing mass that a lower modulus imitates at
        # step 0) screens badly there, while the score test moves them with it
        picks += [s for s in by_linear if _family(s.candidate) == kind
                  and np.isfinite(s.linear_gain)][:1]
    for s in picks:
        chosen.setdefault(s.candidate.name, s)
    return chosen
