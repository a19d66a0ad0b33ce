"""Unmeasured DOFs coupled to no sensor (issue 13, item 1): every kernel path.

The model is a straight CBAR cantilever measured in translations at 5 grids
(tests/cantilever.py): its torsion DOFs form an unmeasured block that touches
no sensor.  Reference: the dense normal-equation path (``backend="dense"``),
which never looked at the block structure; the condensed projection (Schur
complement of Z_oo by blocks) and the sparse null-space path must agree with
it to rounding (misfit, Eq. 34 variances, expanded shapes, Jacobian), as the
condensed tests require on the built-in examples.

On the free–free beam the torsional rigid rotation is invisible to the
sensors and W = K⁺ annihilates M Φ_r, so φ_o is not determined along the
rx block; every path takes the minimum-norm φ_o there (φ_rx = 0: nothing in
the data twists the beam), and the misfit, which is unique, must agree.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.estimate.update import update
from bayesupdate.io.casefile import read_case_file
from bayesupdate.kernel.residual import ResidualProblem
from bayesupdate.workflows.staged import run_stages
from tests.cantilever import TRUTH, model_and_test, rx_dofs, write_case
from tests.kernel.test_condensed import _reference

WEIGHTINGS = ("identity", "flexibility", "flexibility-updated", "mass-flexibility")
_CACHE: dict = {}


def _problem(tmp_path_factory, free=False, comps="ux,uy,uz", noisy=True):
    key = (free, comps, noisy)
    if key not in _CACHE:
        folder = tmp_path_factory.mktemp("cantilever")
        _CACHE[key] = model_and_test(folder, free=free, comps=comps, noisy=noisy)
    return _CACHE[key]


def _refused_massless(model, test, p):
    """NASTRAN's lumped CBAR mass leaves the rotations massless: W = M^½K⁺ is refused."""
    assert np.sum(model.mass(p).diagonal() == 0) > 0
    for backend in ("dense", "condensed", "sparse"):
        with pytest.raises(ValueError, match="massless DOFs"):
            ResidualProblem(model, test, weighting="mass-flexibility",
                            backend=backend).evaluate(p, jacobian=False)


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


def _every_path(model, test, weighting, p, *, logdet=False, sparse_jacobian=True):
    """The dense, condensed (no Jacobian) and sparse evaluations at ``p``.

    ``logdet``: log det N on the dense and condensed paths; ``sparse_jacobian``:
    the Jacobian on the sparse path.
    """
    def evaluate(backend, **kw):
        return ResidualProblem(model, test, weighting=weighting, backend=backend).evaluate(p, **kw)

    return (evaluate("dense", logdet=logdet),
            evaluate("condensed", jacobian=False, logdet=logdet),
            evaluate("sparse", jacobian=sparse_jacobian))


def test_the_torsion_block_touches_no_sensor(tmp_path_factory):
    model, test = _problem(tmp_path_factory)
    prob = ResidualProblem(model, test, backend="condensed")
    prob.evaluate(jacobian=False)                      # old code: ValueError in _blocks
    groups = prob._condensed_plan.groups
    lonely = [g for g in groups if g.cols.shape[1] == 0]
    assert len(lonely) == 1
    assert sorted(lonely[0].rows.ravel().tolist()) == rx_dofs(model).tolist()


@pytest.mark.parametrize("comps", ["ux,uy,uz", "uy,uz"])
@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_condensed_and_sparse_match_dense(tmp_path_factory, weighting, comps):
    model, test = _problem(tmp_path_factory, comps=comps)
    p = model.initial * 1.02
    if weighting == "mass-flexibility":
        _refused_massless(model, test, p)
        return
    ref, cond, sparse = _every_path(model, test, weighting, p, logdet=True)
    # arbiter: QR least squares of the same predictor-corrector (tests/kernel/test_condensed.py);
    # the dense normal equations square cond(Z_o) (W = I in mm and rad: 2e-9 on Q_i)
    J_qr, q_qr, phi_qr = _reference(ResidualProblem(model, test, weighting=weighting), p)
    assert ref.misfit == pytest.approx(J_qr, rel=1e-9)
    for ev in (cond, sparse):
        assert ev.misfit == pytest.approx(J_qr, rel=1e-9)
        for a, q, phi in zip(ev.modes, q_qr, phi_qr):
            assert _rel(a.phi, phi) < 1e-9
            np.testing.assert_allclose(a.q, q, rtol=1e-9)
    for a, b in zip(cond.modes, ref.modes):
        assert a.logdet_N == pytest.approx(b.logdet_N, abs=1e-6)
    for a, b in zip(sparse.modes, ref.modes):
        assert _rel(a.jac, b.jac) < 1e-6


@pytest.mark.parametrize("weighting", ["flexibility", "mass-flexibility"])
def test_free_free_invisible_rigid_rotation(tmp_path_factory, weighting):
    """W = K⁺ on a free–free straight beam: the rx block is free; φ_rx = 0 on every path."""
    model, test = _problem(tmp_path_factory, free=True, noisy=False)
    rx = rx_dofs(model)
    p = model.initial * 1.02
    if weighting == "mass-flexibility":
        _refused_massless(model, test, p)
        return
    ref, cond, sparse = _every_path(model, test, weighting, p, logdet=True, sparse_jacobian=False)
    scale = max(np.abs(m.phi).max() for m in ref.modes)
    for ev in (ref, cond, sparse):
        assert np.all(np.isfinite(ev.misfit))
        assert max(np.abs(m.phi[rx]).max() for m in ev.modes) < 1e-9 * scale
        assert ev.misfit == pytest.approx(ref.misfit, rel=1e-9)
    # log det N is the pseudo-determinant on both paths that give it
    for a, b in zip(cond.modes, ref.modes):
        assert np.isfinite(b.logdet_N) and a.logdet_N == pytest.approx(b.logdet_N, abs=1e-8)


def test_free_free_noisy_condensed_matches_dense(tmp_path_factory):
    """With noise, Q_i (Eq. 34) depends on φ_o: the rule φ_rx = 0 must be the same."""
    model, test = _problem(tmp_path_factory, free=True)
    p = model.initial * 1.02
    ref = ResidualProblem(model, test, weighting="flexibility", backend="dense").evaluate(p)
    cond = ResidualProblem(model, test, weighting="flexibility", backend="condensed").evaluate(
        p, jacobian=False)
    assert cond.misfit == pytest.approx(ref.misfit, rel=1e-9)
    for a, b in zip(cond.modes, ref.modes):
        assert _rel(a.q, b.q) < 1e-9


@pytest.mark.parametrize("free", [False, True])
def test_gauss_newton_recovers_the_truth(tmp_path_factory, free):
    model, test = _problem(tmp_path_factory, free=free)
    res = update(model, test, method="gauss-newton", weighting="flexibility")
    assert res.converged, res.reason
    z = (res.estimate - np.array([TRUTH[n] for n in model.names])) / res.std
    assert np.all(np.abs(z) < 3.0), z


def test_staged_reductions_with_a_decoupled_block(tmp_path):
    """Guyan with a torsion DOF kept, Craig–Bampton whose torsion modes couple to no sensor."""
    stages = """
[solver]
method = "gauss-newton"

[[stage]]
name = "guyan"
parameters = ["I1", "I2"]
modes = [1, 2, 3, 4]
reduction = "guyan"
extra_dofs = [[11, "rx"], [11, "ry"], [11, "rz"], [6, "rx"]]

[[stage]]
name = "craig-bampton"
parameters = ["I1", "I2", "M_tip"]
modes = [1, 2, 3, 4]
reduction = "craig-bampton"
n_modes = 8

[[stage]]
name = "projected"
parameters = ["I1", "I2", "M_tip"]
modes = [1, 2, 3, 4]
"""
    spec = read_case_file(write_case(tmp_path, extra=stages))
    results = run_stages(spec)
    assert all(r.converged for _, r in results), [r.reason for _, r in results]
    last = results[-1][1]
    z = (last.estimate - np.array([TRUTH[n] for n in last.names])) / last.std
    assert np.all(np.abs(z) < 3.0), z


def test_cli_update_on_the_hand_written_cantilever(tmp_path, capsys):
    case = write_case(tmp_path)
    out = tmp_path / "out"
    assert main(["update", str(case), "--out", str(out), "--method", "gauss-newton",
                 "--no-report", "--quiet"]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["converged"]
    for row in doc["parameters"]:
        assert abs(row["estimate"] - TRUTH[row["name"]]) < 3.0 * row["std"], row


# ----------------------------------------------------------- free-free grillage in uz
_GRILLAGE: dict = {}


def _grillage(tmp_path_factory, conm2=False):
    from tests.grillage import write_case as write_grillage

    if conm2 not in _GRILLAGE:
        case = write_grillage(tmp_path_factory.mktemp("grillage"), conm2=conm2)
        spec = read_case_file(case)
        _GRILLAGE[conm2] = (case, spec.model, spec.test)
    return _GRILLAGE[conm2]


def test_free_free_grillage_sparse_flexibility_is_the_elastic_flexibility(tmp_path_factory):
    """W = K⁺ of the free–free grillage on the sparse path against Σ_f φ_f φ_fᵀ / λ_f.

    Reference: the dense generalized eigen-decomposition (scipy.linalg.eigh) of the
    grillage with a definite mass (CONM2s with inertia).  The sparse border's
    static-pivoting LU passed its normwise probe with a relative residual of 5e-4
    and gave W wrong by 400 %.
    """
    import scipy.linalg as sla

    from bayesupdate.kernel.weighting import make_weight, rigid_body_modes

    _, model, _ = _grillage(tmp_path_factory, conm2=True)
    K, M = model.stiffness(), model.mass()
    rigid = rigid_body_modes(K, M)
    assert rigid.shape[1] == 6
    lam, V = sla.eigh(K.toarray(), M.toarray())
    flex = V[:, 6:]
    G = (flex / lam[6:]) @ flex.T
    X = np.random.default_rng(0).standard_normal((model.n_dof, 3))
    for dense in (True, False):
        W = make_weight("flexibility", K, M, dense=dense, rigid=rigid)
        assert _rel(W.apply(X), G @ X) < 1e-9


@pytest.mark.parametrize("conm2", [False, True])
@pytest.mark.parametrize("weighting", ["flexibility", "flexibility-updated"])
def test_free_free_grillage_eq34_same_on_every_path(tmp_path_factory, conm2, weighting):
    """Eq. 34 variances and misfit: sparse and condensed against dense (1e-9).

    The in-plane block (ux, uy, rz) touches no sensor and holds three rigid-body
    motions the sensors cannot see.  Before the fix the sparse Q_i differed by up
    to 4e-4 (relative) and the misfit by 1.5e-4.
    """
    _, model, test = _grillage(tmp_path_factory, conm2=conm2)
    p = model.initial * 1.02
    ref, cond, sparse = _every_path(model, test, weighting, p)
    for ev in (cond, sparse):
        assert ev.misfit == pytest.approx(ref.misfit, rel=1e-9)
        for a, b in zip(ev.modes, ref.modes):
            assert _rel(a.q, b.q) < 1e-9
    for a, b in zip(sparse.modes, ref.modes):
        assert _rel(a.jac, b.jac) < 1e-6


@pytest.mark.parametrize("weighting", [None, "identity", "flexibility", "flexibility-updated"])
def test_cli_update_on_the_free_free_grillage(tmp_path_factory, tmp_path, capsys, weighting):
    """`update` (gauss-newton with each weighting, and the default method) recovers the truth.

    Within 3σ of the reported posterior standard deviation.  flexibility-updated
    stops where no damped Gauss–Newton step decreases J (its Jacobian holds W
    fixed while J moves W), so only its estimate is checked, not its flag.
    """
    case, _, _ = _grillage(tmp_path_factory)
    out = tmp_path / "out"
    argv = ["update", str(case), "--out", str(out), "--no-report", "--quiet"]
    if weighting is not None:
        argv += ["--method", "gauss-newton", "--weighting", weighting, "--no-compare"]
    rc = main(argv)
    doc = json.loads((out / "result.json").read_text())
    if weighting != "flexibility-updated":
        assert rc == 0 and doc["converged"], doc["reason"]
    from tests.grillage import TRUTH as GRILLAGE_TRUTH

    for row in doc["parameters"]:
        assert abs(row["estimate"] - GRILLAGE_TRUTH[row["name"]]) < 3.0 * row["std"], row


def test_cli_grillage_mass_flexibility_on_massless_rotations_is_one_line(tmp_path_factory, tmp_path,
                                                                capsys):
    case, _, _ = _grillage(tmp_path_factory)
    assert main(["update", str(case), "--out", str(tmp_path / "o"), "--method",
                 "gauss-newton", "--weighting", "mass-flexibility", "--no-report",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "massless DOFs" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
