"""NASTRAN reference decks with hand-derived eigenvalues, one per mass/stiffness convention.

Each deck is small enough that its exact eigenvalues follow by hand from the
element matrices NASTRAN documents (MSC/NX: lumped CBAR mass (rho A + NSM) L/2
per end on the translations only, lumped CBEAM adds torsional inertia, COUPMASS
CBAR has none; PBAR/PBEAM K1, K2 the Timoshenko shear factors; CROD torsion
GJ/L; CONM2 offsets rigid).  With massless rotations the eigenvalues are those
of the statically condensed problem, i.e. 1/(m f) with f the static
flexibility at the masses, which is exact for these elements (cubic
Euler-Bernoulli and Przemieniecki's shear-flexible beam are exact for end
loads).  Tolerance 1e-10 relative unless stated (round-off of the condensation).
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bayesupdate.cli import main
from bayesupdate.io.nastran import read_bdf_deck, read_bdf_model
from bayesupdate.modal import solve_modes

E, NU, RHO = 7.0e4, 0.3, 2.7e-9          # N, mm, t (aluminium)
G = E / (2 * (1 + NU))
A, I1, I2, J = 80.0, 1.2e3, 2.9e3, 2.0e3  # mm^2, mm^4
L = 500.0                                  # mm
HEAD = "SOL 103\nCEND\nSPC = 1\nMETHOD = 1\nBEGIN BULK\nEIGRL,1,,,20\n"


def deck(tmp_path, bulk: str, name: str = "ref.bdf"):
    path = tmp_path / name
    path.write_text(HEAD + bulk.strip() + "\nENDDATA\n")
    return path


def all_modes(path, **kw):
    """Every finite eigenvalue of a deck (asks for all, then keeps what exists)."""
    pm = read_bdf_model(path, **kw).assemble()
    K, M = pm.stiffness(), pm.mass()
    probe = solve_modes(K, M, 1)
    n = pm.n_dof - probe.n_rigid - probe.n_massless
    return solve_modes(K, M, n), pm


def quadratic_eigs(K, M):
    """Roots of det(K - λM) = 0 for 2x2 K, M: (b ∓ sqrt(b² - 4ac)) / 2a by hand."""
    a = M[0, 0] * M[1, 1] - M[0, 1] ** 2
    b = K[0, 0] * M[1, 1] + K[1, 1] * M[0, 0] - 2 * K[0, 1] * M[0, 1]
    c = K[0, 0] * K[1, 1] - K[0, 1] ** 2
    disc = np.sqrt(b * b - 4 * a * c)
    return np.array([(b - disc) / (2 * a), (b + disc) / (2 * a)])


def cantilever(card: str, n_el: int, prop: str, coupled: bool = False, length: float = L,
               extra: str = "") -> str:
    """Clamped at grid 1, n_el elements along x, plane 1 = x-y (v along y)."""
    lines = [f"GRID,{i + 1},,{i * length / n_el},0.,0." for i in range(n_el + 1)]
    lines += [f"{card},{i + 1},10,{i + 1},{i + 2},0.,1.,0." for i in range(n_el)]
    lines += [prop, f"MAT1,1,{E},,{NU},{RHO}", "SPC1,1,123456,1"]
    if coupled:
        lines.append("PARAM,COUPMASS,1")
    return "\n".join(lines) + "\n" + extra


PBAR = f"PBAR,10,1,{A},{I1},{I2},{J}"
PBEAM_EB = f"PBEAM,10,1,{A},{I1},{I2},,{J}\n,,,,,,,,\n,0.,0."  # K1 = K2 = 0: Euler-Bernoulli


def two_mass_chain(k1, k2, m1, m2):
    """Ground -k1- m1 -k2- m2 (axial or torsional): the 2x2 closed form."""
    return quadratic_eigs(np.array([[k1 + k2, -k2], [-k2, k2]]), np.diag([m1, m2]))


def bending_two_masses(inertia, m_mid, m_tip, shear_k=0.0):
    """Cantilever, masses at L/2 and L, Timoshenko flexibility (shear_k = 0: none).

    f(x, c) for x <= c: x² (3c - x) / (6 EI) + x / (k G A) (a unit load at c).
    """
    a, b = L / 2, L
    shear = 0.0 if shear_k == 0.0 else 1.0 / (shear_k * G * A)
    F = np.array([[a**3 / 3, a**2 * (3 * b - a) / 6], [a**2 * (3 * b - a) / 6, b**3 / 3]])
    F = F / (E * inertia) + shear * np.array([[a, a], [a, b]])
    K = np.linalg.inv(F)
    return quadratic_eigs(K, np.diag([m_mid, m_tip]))


# ---------------------------------------------------------------- lumped mass
def test_lumped_cbar_two_elements_no_rotary_no_torsion(tmp_path):
    # Masses rho A L/2 at mid-span and rho A L/4 at the tip (translations only);
    # 2 bending modes per plane + 2 axial, and no torsion mode (CBAR has no
    # torsional inertia: the 1507 Hz mode of issue 12 is gone).
    sol, pm = all_modes(deck(tmp_path, cantilever("CBAR", 2, PBAR)))
    m_mid, m_tip = RHO * A * L / 2, RHO * A * L / 4
    k = 2 * E * A / L
    exact = np.sort(np.concatenate([
        bending_two_masses(I1, m_mid, m_tip), bending_two_masses(I2, m_mid, m_tip),
        two_mass_chain(k, k, m_mid, m_tip)]))
    assert sol.n_modes == 6 and sol.n_rigid == 0 and sol.n_massless == 6
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-10)


def test_lumped_cbeam_adds_torsional_inertia_only(tmp_path):
    sol, _ = all_modes(deck(tmp_path, cantilever("CBEAM", 2, PBEAM_EB)))
    m_mid, m_tip = RHO * A * L / 2, RHO * A * L / 4
    ip = RHO * (I1 + I2)
    k, kt = 2 * E * A / L, 2 * G * J / L
    exact = np.sort(np.concatenate([
        bending_two_masses(I1, m_mid, m_tip), bending_two_masses(I2, m_mid, m_tip),
        two_mass_chain(k, k, m_mid, m_tip), two_mass_chain(kt, kt, ip * L / 2, ip * L / 4)]))
    assert sol.n_modes == 8 and sol.n_massless == 4  # the bending rotations
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-10)


# --------------------------------------------------------------- coupled mass
@pytest.mark.parametrize("card, prop", [("CBAR", PBAR), ("CBEAM", PBEAM_EB)])
def test_coupmass_single_element_cantilever(tmp_path, card, prop):
    # One element, clamped: bending (v, θ) with K = EI/L³ [[12, -6L], [-6L, 4L²]] and
    # M = ρAL/420 [[156, -22L], [-22L, 4L²]] (the tip block of the cubic Hermite
    # matrices); axial λ = (EA/L) / (ρAL/3); torsion (CBEAM only) λ = (GJ/L)/(ρ Ip L/3).
    sol, _ = all_modes(deck(tmp_path, cantilever(card, 1, prop, coupled=True)))
    Mb = RHO * A * L / 420 * np.array([[156, -22 * L], [-22 * L, 4 * L * L]])
    bending = [quadratic_eigs(E * i / L**3 * np.array([[12, -6 * L], [-6 * L, 4 * L * L]]), Mb)
               for i in (I1, I2)]
    exact = [*bending[0], *bending[1], 3 * E / (RHO * L * L)]
    if card == "CBEAM":
        exact.append(3 * G * J / (RHO * (I1 + I2) * L * L))
    assert sol.n_massless == (0 if card == "CBEAM" else 1)  # CBAR: the tip torsion
    np.testing.assert_allclose(sol.eigenvalues, np.sort(exact), rtol=1e-10)


# ------------------------------------------------------------------ Timoshenko
def test_timoshenko_pbar_k_5_6_cantilever_and_simply_supported(tmp_path):
    # K1 = K2 = 5/6 (PBAR, lumped): the cantilever's two masses see the Timoshenko
    # flexibility x²(3c - x)/(6EI) + x/(kGA); a 2-element simply supported beam's
    # mid-span mass ρAL/2 sees L³/(48EI) + L/(4kGA) (Timoshenko & Gere statics).
    k = 5.0 / 6.0
    prop = f"{PBAR}\n,,,,,,,,\n,{k},{k}"
    sol, _ = all_modes(deck(tmp_path, cantilever("CBAR", 2, prop)))
    m_mid, m_tip = RHO * A * L / 2, RHO * A * L / 4
    bend = np.concatenate([bending_two_masses(I1, m_mid, m_tip, k),
                           bending_two_masses(I2, m_mid, m_tip, k)])
    got = np.sort(sol.eigenvalues)
    axial = two_mass_chain(2 * E * A / L, 2 * E * A / L, m_mid, m_tip)
    np.testing.assert_allclose(got, np.sort(np.concatenate([bend, axial])), rtol=1e-10)
    # shear flexibility lowers each bending frequency against Euler-Bernoulli
    eb = np.concatenate([bending_two_masses(I1, m_mid, m_tip), bending_two_masses(I2, m_mid,
                                                                                   m_tip)])
    assert np.all(np.sort(bend) < np.sort(eb))
    ss = ("GRID,1,,0.,0.,0.\nGRID,2,,250.,0.,0.\nGRID,3,,500.,0.,0.\n"
          "CBAR,1,10,1,2,0.,1.,0.\nCBAR,2,10,2,3,0.,1.,0.\n" + prop + "\n"
          f"MAT1,1,{E},,{NU},{RHO}\nSPC1,1,1234,1\nSPC1,1,23,3\n")
    sol, _ = all_modes(deck(tmp_path, ss, "ss.bdf"))
    m = RHO * A * L / 2
    exact = [1 / (m * (L**3 / (48 * E * i) + L / (4 * k * G * A))) for i in (I1, I2)]
    np.testing.assert_allclose(np.sort(sol.eigenvalues)[:2], np.sort(exact), rtol=1e-10)


def test_timoshenko_converges_to_the_shear_beam_closed_form(tmp_path):
    # Simply supported, 64 lumped CBARs, K = 5/6: the shear beam without rotary inertia
    # (lumped NASTRAN mass has none), ω² = (EI/ρA) β⁴ / (1 + β² EI/(kGA)), β = nπ/L.
    # A short, thick beam (L = 60 mm) so that shear matters (15 % on mode 1).  The
    # lumped-mass discretization error is O((nπ/N)²) ≈ 2e-4 for n = 2: rtol 5e-4.
    n_el, k, short = 64, 5.0 / 6.0, 60.0
    lines = [f"GRID,{i + 1},,{i * short / n_el},0.,0." for i in range(n_el + 1)]
    lines += [f"CBAR,{i + 1},10,{i + 1},{i + 2},0.,1.,0." for i in range(n_el)]
    lines += [f"{PBAR}\n,,,,,,,,\n,{k},{k}", f"MAT1,1,{E},,{NU},{RHO}",
              "SPC1,1,1234,1", f"SPC1,1,23,{n_el + 1}"]
    pm = read_bdf_model(deck(tmp_path, "\n".join(lines))).assemble()
    sol = solve_modes(pm.stiffness(), pm.mass(), 6)
    labels = np.array(pm.dofs.labels())
    trans = np.isin(labels, ["ux", "uy", "uz"])
    plane1 = [j for j in range(6) if (sol.shapes[labels == "uy", j] ** 2).sum() > 0.5 * (
        sol.shapes[trans, j] ** 2).sum()][:2]
    beta = np.array([1, 2]) * np.pi / short
    exact = E * I1 / (RHO * A) * beta**4 / (1 + beta**2 * E * I1 / (k * G * A))
    np.testing.assert_allclose(sol.eigenvalues[plane1], exact, rtol=5e-4)
    eb = E * I1 / (RHO * A) * beta**4
    assert np.all(exact < 0.9 * eb)  # the test would see Euler-Bernoulli


def test_pbeam_blank_k_is_one(tmp_path):
    prop = f"PBEAM,10,1,{A},{I1},{I2},,{J}"  # K1, K2 blank: 1.0 (MSC QRG PBEAM Remark 12)
    sol, _ = all_modes(deck(tmp_path, cantilever("CBEAM", 2, prop)))
    m_mid, m_tip = RHO * A * L / 2, RHO * A * L / 4
    bend = np.concatenate([bending_two_masses(i, m_mid, m_tip, 1.0) for i in (I1, I2)])
    got = sol.eigenvalues
    for value in bend:
        assert np.min(np.abs(got / value - 1)) < 1e-10


# ------------------------------------------------------------------ CROD torsion
def test_single_crod_with_torsion_and_a_tip_inertia(tmp_path):
    # CROD with PROD J, clamped at 1; grid 2 carries a CONM2 (mass m, I11).  Torsion
    # λ = (GJ/L) / I11 (the rod has no torsional inertia), axial λ = (EA/L) / (m + ρAL/2).
    # The transverse translations and bending rotations of grid 2 have no stiffness and
    # are constrained by AUTOSPC, as in NASTRAN.
    m, i11 = 2.0e-4, 3.0e-2
    bulk = (f"GRID,1,,0.,0.,0.\nGRID,2,,{L},0.,0.\nCROD,1,5,1,2\nPROD,5,1,{A},{J}\n"
            f"MAT1,1,{E},,{NU},{RHO}\nSPC1,1,123456,1\nCONM2,2,2,,{m}\n,{i11}\n")
    d = read_bdf_deck(deck(tmp_path, bulk))
    assert any("AUTOSPC" in note and "GRID 2 2356" in note for note in d.notes)
    pm = d.model.assemble()
    sol = solve_modes(pm.stiffness(), pm.mass(), 2)
    exact = np.sort([G * J / (L * i11), E * A / (L * (m + RHO * A * L / 2))])
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-12)
    assert pm.n_dof == 2
    with pytest.raises(Exception, match="exceeds the number of DOFs"):
        solve_modes(pm.stiffness(), pm.mass(), 3)


# ------------------------------------------------------ massless stick model
def test_massless_cbar_with_rbe2_and_offset_conm2(tmp_path):
    # A massless CBAR cantilever (no density); grid 2 at the tip carries an RBE2 to grid
    # 3, e1 further along x, and grid 3 a CONM2 at offset e2 along x with mass m and only
    # I11: the rotations of grid 2 get mass m e² only through the offset (M singular on
    # them).  Per plane the mass sees the flexibility at x = L + e of the tip loads:
    # f = L³/(3EI) + e L²/EI + e² L/EI; λ = 1/(m f).  Axial EA/(L m), torsion GJ/(L I11).
    m, i11, e1, e2 = 5.0e-3, 4.0, 30.0, 20.0
    e = e1 + e2
    bulk = (f"GRID,1,,0.,0.,0.\nGRID,2,,{L},0.,0.\nGRID,3,,{L + e1},0.,0.\n"
            f"CBAR,1,10,1,2,0.,1.,0.\nPBAR,10,1,{A},{I1},{I2},{J}\nMAT1,1,{E},,{NU}\n"
            f"SPC1,1,123456,1\nRBE2,5,2,123456,3\nCONM2,6,3,,{m},{e2},0.,0.\n,{i11}\n")
    d = read_bdf_deck(deck(tmp_path, bulk))
    pm = d.model.assemble()
    for threshold in (600, 0):  # dense condensation; the sparse path falls back densely
        sol = solve_modes(pm.stiffness(), pm.mass(), 4, dense_threshold=threshold)
        f = [L**3 / (3 * E * i) + e * L**2 / (E * i) + e * e * L / (E * i) for i in (I1, I2)]
        exact = np.sort([1 / (m * f[0]), 1 / (m * f[1]), E * A / (L * m), G * J / (L * i11)])
        np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-10)
        assert sol.n_massless == 2


def stick_bulk(n_el: int = 12, i_scale: float = 1.0) -> str:
    """Massless CBAR stick along x with CONM2 offsets (no inertia) on every outboard grid."""
    lines = [f"GRID,{i + 1},,{i * L / 4},0.,0." for i in range(n_el + 1)]
    lines += [f"CBAR,{i + 1},10,{i + 1},{i + 2},0.,1.,0." for i in range(n_el)]
    lines += [f"PBAR,10,1,{A},{I1 * i_scale},{I2},{J}", f"MAT1,1,{E},,{NU}",
              "SPC1,1,123456,1"]
    lines += [f"CONM2,{100 + i},{i + 1},,{1e-3 * (1 + 0.1 * i)},0.,{5.0 * (-1) ** i},10."
              for i in range(1, n_el + 1)]
    return "\n".join(lines) + "\n"


def test_massless_stick_model_dense_and_sparse_agree(tmp_path):
    # 60 massless CBARs (7.5 m), 60 offset CONM2s without inertia: the dense
    # condensation (refined by one inverse-iteration step) and the sparse
    # shift-invert path agree to 1e-8 (λ_1 is ~1e-12 of the condensed λ_max).
    pm = read_bdf_model(deck(tmp_path, stick_bulk(60))).assemble()
    dense = solve_modes(pm.stiffness(), pm.mass(), 8, dense_threshold=1000)
    sparse = solve_modes(pm.stiffness(), pm.mass(), 8, dense_threshold=0)
    assert dense.n_rigid == sparse.n_rigid == 0
    np.testing.assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-8)


# ------------------------------------------------- modes --n: a property test
_CANTILEVER_REF: dict = {}


def _modes_json(path, n):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["modes", str(path), "--n", str(n), "--json"]) == 0
    return json.loads(out.getvalue())


@settings(max_examples=10, deadline=None, database=None)
@given(n=st.integers(min_value=1, max_value=30))
def test_modes_gives_the_same_rigid_count_and_frequencies_for_any_n(tmp_path_factory, n):
    # The clamped 10-CBAR COUPMASS cantilever: --n 6 and --n 7 used to disagree
    # (a flexible mode counted rigid).  For every n: no rigid mode, and the first n
    # frequencies of the 30-mode run (1e-9 relative).
    if "path" not in _CANTILEVER_REF:
        path = tmp_path_factory.mktemp("modes") / "cantilever.bdf"
        path.write_text(HEAD + cantilever("CBAR", 10, PBAR, coupled=True) + "ENDDATA\n")
        _CANTILEVER_REF["path"] = path
        _CANTILEVER_REF["ref"] = _modes_json(path, 30)
    ref = _CANTILEVER_REF["ref"]
    doc = _modes_json(_CANTILEVER_REF["path"], n)
    assert doc["rigid_body_modes"] == ref["rigid_body_modes"] == 0
    np.testing.assert_allclose(doc["frequencies_hz"], ref["frequencies_hz"][:n], rtol=1e-9)


# ------------------------------------------------- the massless stick through update
def test_massless_stick_model_updates_by_gauss_newton(tmp_path):
    # 12 massless CBARs with offset CONM2s (no inertia): M singular on every rotation.
    # Synthetic test at EI1 = 0.8, EI2 = 1.15, all 24 transverse translations measured,
    # 4 modes, nearly perfect data (σ_ω = 1e-5 rad/s, E[MAC] = 1 - 1e-10): the
    # gauss-newton update recovers the truth to 1e-4.  (With σ_ω = 2e-3 rad/s the estimate
    # is 0.8019 ± 0.0006, 1.1481 ± 0.0007 for this model and for the same stick with a
    # coupled, definite mass alike: the residual estimator's own bias, DESIGN.md 4c.)
    from bayesupdate.io.jsonio import write_test_json
    from bayesupdate.measured.synthetic import simulate

    path = deck(tmp_path, stick_bulk(12), "stick.bdf")
    specs = [("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]
    pm = read_bdf_model(path, parameters=specs).assemble()
    assert solve_modes(pm.stiffness(), pm.mass(), 4).n_massless == 36
    meas = pm.dofs.indices([(g, lab) for g in range(2, 14) for lab in ("uy", "uz")])
    truth = {"EI1": 0.8, "EI2": 1.15}
    test = simulate(pm, meas, 4, truth=truth, sigma_omega=1e-5, expected_mac=1 - 1e-10,
                    rng=3)[0]
    write_test_json(tmp_path / "test.json", test)
    params = "".join(f'[[parameter]]\nname = "{n}"\ncard = "PBAR"\nid = 10\nfield = "{f}"\n'
                     f"prior_cov = 0.3\n" for n, f in (("EI1", "I1"), ("EI2", "I2")))
    (tmp_path / "case.toml").write_text(f'model = "stick.bdf"\ntest = "test.json"\n{params}')
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["update", str(tmp_path / "case.toml"), "--out", str(tmp_path / "out"),
                   "--method", "gauss-newton", "--no-report"])
    assert rc == 0
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert doc["converged"]
    for name, value in truth.items():
        assert abs(doc["estimate"][name] - value) < 1e-4, doc["estimate"]


# ------------------------------------------------------------- PBARL / PBEAML
def _polygon(points):
    """A and centroidal ∫y², ∫z², ∫yz of a polygon (z, y) by Green's theorem (shoelace)."""
    z, y = np.array(points, dtype=float).T
    z1, y1 = np.roll(z, -1), np.roll(y, -1)
    a = z * y1 - z1 * y
    A = a.sum() / 2
    zc, yc = ((z + z1) * a).sum() / (6 * A), ((y + y1) * a).sum() / (6 * A)
    iyy = ((y * y + y * y1 + y1 * y1) * a).sum() / 12 - A * yc * yc
    izz = ((z * z + z * z1 + z1 * z1) * a).sum() / 12 - A * zc * zc
    iyz = ((z * y1 + 2 * z * y + 2 * z1 * y1 + z1 * y) * a).sum() / 24 - A * yc * zc
    return A, iyy, izz, iyz


SECTIONS = {  # type: (DIMi, outline (z, y) counter-clockwise after the QRG figures, J by hand)
    "BAR": ([3.0, 5.0], [(0, 0), (3, 0), (3, 5), (0, 5)],
            5 * 27 * (1 / 3 - 0.21 * 3 / 5 * (1 - 81 / (12 * 625)))),
    "BOX": ([4.0, 6.0, 0.5, 0.3], None,
            2 * 0.3 * 0.5 * 3.7**2 * 5.5**2 / (4 * 0.3 + 6 * 0.5 - 0.09 - 0.25)),
    "I": ([10.0, 6.0, 4.0, 0.5, 0.8, 0.6],
          [(-3, 0), (3, 0), (3, 0.8), (0.25, 0.8), (0.25, 9.4), (2, 9.4), (2, 10), (-2, 10),
           (-2, 9.4), (-0.25, 9.4), (-0.25, 0.8), (-3, 0.8)],
          (4 * 0.6**3 + 6 * 0.8**3 + 9.3 * 0.5**3) / 3),
    "CHAN": ([5.0, 8.0, 0.6, 0.7],
             [(0, 0), (5, 0), (5, 0.7), (0.6, 0.7), (0.6, 7.3), (5, 7.3), (5, 8), (0, 8)],
             (2 * 4.7 * 0.7**3 + 7.3 * 0.6**3) / 3),
    "T": ([6.0, 8.0, 1.0, 0.5], [(-0.25, 0), (0.25, 0), (0.25, 7), (3, 7), (3, 8), (-3, 8),
                                 (-3, 7), (-0.25, 7)],
          (6 * 1.0 + 7.5 * 0.125) / 3),
    "L": ([5.0, 7.0, 0.6, 0.4], [(0, 0), (5, 0), (5, 0.6), (0.4, 0.6), (0.4, 7), (0, 7)],
          (4.8 * 0.6**3 + 6.7 * 0.4**3) / 3),
}


@pytest.mark.parametrize("kind", sorted(SECTIONS))
def test_pbarl_section_properties_against_the_outline(tmp_path, kind):
    # A, I1 = ∫y², I2 = ∫z², I12 = ∫yz of the outline by Green's theorem (an
    # independent computation); J by hand from the library formula (module docstring
    # of bayesupdate.io.nastran.sections).  ROD and TUBE: πr⁴/4, πr⁴/2.
    from bayesupdate.io.nastran.sections import section_properties

    dims, outline, j = SECTIONS[kind]
    if outline is None:  # BOX: outer minus inner rectangle
        b, h, t1, t2 = dims
        exact = (b * h - (b - 2 * t2) * (h - 2 * t1), (b * h**3 - (b - 2 * t2) * (h - 2 * t1)**3)
                 / 12, (h * b**3 - (h - 2 * t1) * (b - 2 * t2)**3) / 12, 0.0)
    else:
        exact = _polygon(outline)
    got = section_properties(kind, dims)
    np.testing.assert_allclose(got[:3], exact[:3], rtol=1e-12)
    assert abs(got[3] - exact[3]) <= 1e-12 * got[1]
    assert got[4] == pytest.approx(j, rel=1e-12)
    r = section_properties("ROD", [2.0])
    np.testing.assert_allclose(r, [4 * np.pi, 4 * np.pi, 4 * np.pi, 0.0, 8 * np.pi], rtol=1e-15)
    t = section_properties("TUBE", [2.0, 1.5])
    np.testing.assert_allclose(t[1], np.pi * (16 - 1.5**4) / 4, rtol=1e-15)


def test_pbarl_angle_cantilever_bends_about_its_principal_axes(tmp_path):
    # One lumped CBAR, PBARL L (I12 != 0), tip CONM2 mass m, clamped: the tip compliance
    # in (y, z) is L³/(3E(I1 I2 - I12²)) [[I2, -I12], [-I12, I1]] (unsymmetric bending,
    # ε = -y v'' - z w''), so λ = 1/(m μ) for its eigenvalues μ; axial λ = EA/(L m).
    # The PBEAML form gives the same (plus the torsion it carries).
    from bayesupdate.io.nastran.sections import section_properties

    dims = [5.0, 7.0, 0.6, 0.4]
    A_, i1, i2, i12, _ = section_properties("L", dims)
    m = 0.05
    bulk = (f"GRID,1,,0.,0.,0.\nGRID,2,,{L},0.,0.\nCBAR,1,10,1,2,0.,1.,0.\n"
            f"PBARL,10,1,,L\n,{','.join(map(str, dims))}\nMAT1,1,{E},,{NU}\n"
            f"SPC1,1,123456,1\nCONM2,2,2,,{m}\n")
    d = read_bdf_deck(deck(tmp_path, bulk))
    assert any("PBARL/PBEAML" in note for note in d.notes)
    pm = d.model.assemble()
    sol = solve_modes(pm.stiffness(), pm.mass(), 3)
    C = L**3 / (3 * E * (i1 * i2 - i12**2)) * np.array([[i2, -i12], [-i12, i1]])
    exact = np.sort([*(1 / (m * np.linalg.eigvalsh(C))), E * A_ / (L * m)])
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-10)
    beam = bulk.replace("CBAR", "CBEAM").replace("PBARL,10,1,,L", "PBEAML,10,1,,L")
    pm = read_bdf_model(deck(tmp_path, beam, "beaml.bdf")).assemble()
    sol = solve_modes(pm.stiffness(), pm.mass(), 3)
    np.testing.assert_allclose(sol.eigenvalues, exact, rtol=1e-10)


def test_an_oblique_massless_mechanism_is_named_by_grid_and_component(tmp_path):
    # A torsion rod at 45 degrees in x-y: grid 2's rotations have no mass, rz no stiffness
    # (AUTOSPC removes it) and rx, ry only the torsion about (1, 1, 0)/√2, so the rotation
    # about (1, -1, 0)/√2 has neither: refused naming GRID 2, components 45 and the file.
    bulk = (f"GRID,1,,0.,0.,0.\nGRID,2,,100.,100.,0.\nCROD,1,5,1,2\nPROD,5,1,{A},{J}\n"
            f"MAT1,1,{E},,{NU},{RHO}\nSPC1,1,123456,1\n")
    with pytest.raises(Exception) as info:
        read_bdf_model(deck(tmp_path, bulk, "oblique.bdf"))
    text = str(info.value)
    assert "oblique.bdf" in text and "GRID 2: components 45 have no mass and no stiffness" in text
    assert "\n" not in text


def test_rbe3_reference_grid_follows_the_weighted_average(tmp_path):
    # RBE3: reference grid 4 at the centroid of grids 1-3 (an equilateral triangle), equal
    # weights on components 123: the least-squares rigid fit moves the reference point
    # with the mean translation of the three grids (Σ r_i = 0).  Each grid has springs k to
    # ground in x, y, z; grid 4 carries a CONM2 of mass m: λ = 3k/m three times, the rest
    # massless.
    k, m, a = 50.0, 2.0, 100.0
    c, s = -a / 2, a * np.sqrt(3) / 2
    grids = f"GRID,1,,{a},0.,0.\nGRID,2,,{c},{s},0.\nGRID,3,,{c},{-s},0.\nGRID,4,,0.,0.,0.\n"
    springs = "".join(f"CELAS2,{10 * g + d},{k},{g},{d}\n" for g in (1, 2, 3) for d in (1, 2, 3))
    bulk = grids + springs + f"RBE3,20,,4,123456,1.,123,1,2\n,3\nCONM2,30,4,,{m}\n"
    d = read_bdf_deck(deck(tmp_path, bulk + "SPC1,1,456,1\n", "rbe3.bdf"))
    pm = d.model.assemble()
    assert pm.dofs.n_dof == 9  # grids 1-3 translations; grid 4 is dependent
    sol = solve_modes(pm.stiffness(), pm.mass(), 3)
    np.testing.assert_allclose(sol.eigenvalues, [3 * k / m] * 3, rtol=1e-12)
    assert sol.n_massless == 6
    # grid 4 follows the mean: its uz row of T is (1/3, 1/3, 1/3) on the grids' uz
    con = [cn for cn in d.model.constraints if cn.dependent == (4, "uz")][0]
    weights = {dof: coef for dof, coef in con.terms}
    for g in (1, 2, 3):
        assert weights[(g, "uz")] == pytest.approx(1 / 3, rel=1e-12)


def test_massless_stick_model_default_update_with_noise(tmp_path):
    # The same massless stick with Appendix-like noise through the default (constrained)
    # update: consistent where the residual estimator was ~3 sigma off (test above).
    from bayesupdate.estimate.update import update

    path = deck(tmp_path, stick_bulk(12), "stick.bdf")
    specs = [("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]
    pm = read_bdf_model(path, parameters=specs).assemble()
    meas = pm.dofs.indices([(g, lab) for g in range(2, 14, 2) for lab in ("uy", "uz")])
    truth = np.array([0.8, 1.15])
    from bayesupdate.measured.synthetic import simulate

    z = []
    for seed in range(8):
        test = simulate(pm, meas, 4, truth=truth, sigma_omega=2e-3, expected_mac=0.999,
                        rng=seed)[0]
        res = update(pm, test)
        assert res.method == "constrained" and res.converged
        z.append((res.estimate - truth) / res.std)
    z = np.array(z)
    # 8 replicates: mean z within 3 standard errors (1/sqrt(8)) of 0, no |z| beyond 4
    assert np.all(np.abs(z.mean(axis=0)) < 3 / np.sqrt(8)), z
    assert np.abs(z).max() < 4.0, z


# ------------------------------------- flexible-mode counts with massless DOFs (issue 12)
def _short_stick(tmp_path, n_test):
    """2 massless CBARs with offset CONM2s: 12 DOFs, 6 massless, so 6 modes in all."""
    from bayesupdate.measured.synthetic import simulate

    pm = read_bdf_model(deck(tmp_path, stick_bulk(2), "short.bdf"), parameters=[
        ("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]).assemble()
    sol = solve_modes(pm.stiffness(), pm.mass(), 1)
    assert (pm.n_dof, sol.n_rigid, sol.n_massless) == (12, 0, 6)
    meas = pm.dofs.indices([(g, lab) for g in (2, 3) for lab in ("ux", "uy", "uz")])
    test = simulate(pm, meas, n_test, truth={"EI1": 0.9, "EI2": 1.1}, sigma_omega=1e-6,
                    expected_mac=1 - 1e-12, rng=2)[0]
    return pm, test


def test_eigensensitivity_counts_massless_dofs_out_of_the_modes(tmp_path):
    # 5 test modes of the 6 the model has: the estimator asks for n_test + 4 + 1 = 10
    # modes; n_dof - n_rigid = 12 overcounts them (ModalError "only 6 flexible modes"),
    # n_dof - n_rigid - n_massless = 6 does not.  Near-perfect data: the truth to 1e-4.
    from bayesupdate.estimate.eigensens import update_eigensensitivity

    pm, test = _short_stick(tmp_path, 5)
    res = update_eigensensitivity(pm, test)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.estimate, [0.9, 1.1], atol=1e-4)


def test_modal_likelihood_counts_massless_dofs_out_of_the_modes(tmp_path):
    # The modal likelihood solves n_test + 4 model modes, at most the flexible ones:
    # 5 test modes on the 6-mode stick; at the truth the frequency term is the noise's.
    from bayesupdate.sampling.likelihood import LogPosterior

    pm, test = _short_stick(tmp_path, 5)
    post = LogPosterior.build(pm, test, "modal")
    assert post.n_model_modes == 6
    assert np.isfinite(post(np.array([0.9, 1.1])))
    assert post(np.array([0.9, 1.1])) > post(np.array([1.0, 1.0]))


# ------------------------------ the massless stick through update, sample and discover
def _stick_case(tmp_path):
    """The 12-CBAR massless stick's deck, simulated test and case file; the update checked.

    Issue 12, "Must show": CONM2s at offsets, no inertia: M singular on every rotation,
    though its diagonal is positive.  Synthetic test at EI1 = 0.8, EI2 = 1.15,
    sigma_omega = 0.05 rad/s, E[MAC] = 0.999; ``update`` with default options puts the
    truth within 3 sigma (Eq. 36).
    """
    from bayesupdate.io.jsonio import write_test_json
    from bayesupdate.measured.synthetic import simulate

    path = deck(tmp_path, stick_bulk(12), "stick.bdf")
    specs = [("EI1", "PBAR", 10, "I1", 0.3), ("EI2", "PBAR", 10, "I2", 0.3)]
    pm = read_bdf_model(path, parameters=specs).assemble()
    assert np.all(pm.mass().diagonal() > 0) and solve_modes(
        pm.stiffness(), pm.mass(), 4).n_massless == 36
    meas = pm.dofs.indices([(g, lab) for g in range(2, 14) for lab in ("uy", "uz")])
    truth = {"EI1": 0.8, "EI2": 1.15}
    test = simulate(pm, meas, 4, truth=truth, sigma_omega=0.05, expected_mac=0.999,
                    rng=3)[0]
    write_test_json(tmp_path / "test.json", test)
    params = "".join(f'[[parameter]]\nname = "{n}"\ncard = "PBAR"\nid = 10\nfield = "{f}"\n'
                     f"prior_cov = 0.3\n" for n, f in (("EI1", "I1"), ("EI2", "I2")))
    case = tmp_path / "case.toml"
    case.write_text(f'model = "stick.bdf"\ntest = "test.json"\n{params}')
    assert main(["update", str(case), "--out", str(tmp_path / "u"), "--no-report",
                 "--quiet"]) == 0
    doc = json.loads((tmp_path / "u" / "result.json").read_text())
    assert doc["converged"]
    for row in doc["parameters"]:
        assert abs(row["estimate"] - truth[row["name"]]) < 3.0 * row["std"], row
    return path, pm, test, case


def test_massless_stick_runs_through_update_sample_and_discover(tmp_path):
    path, pm, test, case = _stick_case(tmp_path)
    # sample, reduced: a short chain runs and writes its products beside a user's file
    out = tmp_path / "s"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["sample", str(case), "--out", str(out), "--force", "--steps", "120",
                 "--quiet"]) in (0, 1)
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["n_steps"] == 120 and (out / "notes.txt").read_text() == "mine"
    assert all(np.isfinite(row["std_ratio"]) for row in comp["parameters"])

    # discover, one kind of effect: runs (it crashed in the dense eigen-solution) and
    # reports the nominal gap that the modes themselves give
    assert main(["discover", str(path), "--test", str(tmp_path / "test.json"), "--out",
                 str(tmp_path / "d"), "--kinds", "added_mass", "--quiet"]) == 0
    disc = json.loads((tmp_path / "d" / "discovery.json").read_text())
    f_model = solve_modes(pm.stiffness(), pm.mass(), 4).frequencies_hz
    diff = 100.0 * (f_model / test.frequencies_hz - 1.0)
    np.testing.assert_allclose(disc["nominal_gap"]["diff_pct"], diff, rtol=1e-6)
    assert disc["verdict"]["agrees"] is False   # EI1, EI2 are off by -20 %, +15 %


@pytest.mark.slow
def test_massless_stick_sample_agrees_with_the_laplace(tmp_path):
    _, _, _, case = _stick_case(tmp_path)
    # sample, run until its own criteria hold (50 tau, R-hat <= 1.05, bulk ESS >= 200;
    # a fixed 300-step chain met them on one processor and not on another): on this
    # nearly Gaussian posterior the chain's mean and std agree with the Laplace
    # approximation (within 0.25 sd and 25 %; the Monte Carlo error at ESS 200 is
    # 0.07 sd on the mean and 5 % on the std)
    out = tmp_path / "s"
    assert main(["sample", str(case), "--out", str(out), "--max-steps", "4000",
                 "--min-ess", "200", "--max-rhat", "1.05", "--quiet"]) == 0
    comp = json.loads((out / "comparison.json").read_text())
    assert comp["converged"]
    for row in comp["parameters"]:
        assert abs(row["mean_shift"]) < 0.25 and 0.8 < row["std_ratio"] < 1.25, row

