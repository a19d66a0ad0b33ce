"""The gap between a model and the test: frequency errors, MACs and the fit test per step.

:func:`gap_summary` is what the discovery workflow reports before and after
each effect it adds (:class:`Gap`), and names the test modes outside the
noise model, a lifted rigid-body mode among them (:data:`RIGID_SHARE`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fem.parametric import ParametricModel
from ..measured.modes import TestModes
from ..modal.eigen import ModalError, solve_modes
from .modal_fit import (
    ModalData,
    ModalProblem,
    RobustFit,
)

__all__ = ["RIGID_SHARE", "Gap", "gap_summary"]

#: Share of a test shape in the model's rigid-body subspace above which an
#: unmatched test mode is named a lifted rigid-body mode.
RIGID_SHARE = 0.5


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
        return {"step": self.step, "max_freq_err_pct": finite_or_none(self.max_freq_err_pct),
                "mean_freq_err_pct": finite_or_none(self.mean_freq_err_pct),
                "mean_mac": finite_or_none(self.mean_mac), "min_mac": finite_or_none(self.min_mac),
                "objective": finite_or_none(self.objective),
                "residual_objective": finite_or_none(self.residual_objective),
                "chi2_pvalue": finite_or_none(self.chi2_pvalue),
                "diff_pct": [finite_or_none(v) for v in self.diff_pct],
                "mac": [finite_or_none(v) for v in self.mac],
                "unmatched": [{"mode": i, "what": w} for i, w in self.unmatched]}


def finite_or_none(x) -> float | None:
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
    ``fit`` (a :class:`~bayesupdate.discovery.modal_fit.RobustFit` at ``p``) is computed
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
