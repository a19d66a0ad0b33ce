"""NASTRAN bulk data: reading, closed forms, round trip, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from bayesupdate.errors import InputError
from bayesupdate.fem import Bar, Beam3D, LumpedMass, Model, ScalarMass, ScalarSpring, Spring6
from bayesupdate.fem.examples import example
from bayesupdate.io.nastran import (
    LADDER_BDF_PARAMETERS,
    ladder_bdf_path,
    read_bdf_deck,
    read_bdf_model,
    write_ladder_bdf,
    write_model_bdf,
    write_updated_bdf,
)

HEAD = "SOL 103\nCEND\nTITLE = test\nMETHOD = 1\n{case}BEGIN BULK\nEIGRL,1,,,10\n"

# Steel cantilever, 1000 mm, 20 CBEAMs along x, v = global z (plane 1 = x-z), I1 != I2.
E, NU, RHO, A, I1, I2, J, L, N = 2.0e5, 0.3, 7.85e-9, 100.0, 900.0, 2500.0, 1500.0, 1000.0, 20


def deck(tmp_path, bulk: str, case: str = "", name: str = "model.bdf", head: bool = True):
    path = tmp_path / name
    path.write_text((HEAD.format(case=case) if head else "") + bulk.strip() + "\nENDDATA\n")
    return path


def cantilever_bulk(coupled: bool = True, k: str = "0.,0.", extra: str = "") -> str:
    lines = [f"GRID,{i + 1},,{i * L / N},0.,0." for i in range(N + 1)]
    lines += [f"CBEAM,{i + 1},10,{i + 1},{i + 2},0.,0.,1." for i in range(N)]
    lines += [f"PBEAM,10,1,{A},{I1},{I2},,{J}", ",,,,,,,,", f",{k}",
              f"MAT1,1,{E},,{NU},{RHO}", "SPC1,1,123456,1"]
    if coupled:
        lines.append("PARAM,COUPMASS,1")
    return "\n".join(lines) + "\n" + extra


def spectrum(pm, p=None):
    lam, vec = sla.eigh(pm.stiffness(p, dense=True), pm.mass(p, dense=True))
    return lam, vec


def hz(lam):
    return np.sqrt(np.abs(lam)) / (2 * np.pi)


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.abs(a - b).max() / np.abs(b).max()


# ------------------------------------------------------------------ ladder frame
def test_shipped_ladder_bdf_gives_the_builtin_k_and_m(rng):
    builtin = example("ladder-frame").assemble()
    read = read_bdf_model(ladder_bdf_path(), parameters=LADDER_BDF_PARAMETERS).assemble()
    assert read.dofs.free == builtin.dofs.free
    assert read.names == builtin.names
    for p in (None, rng.uniform(0.5, 1.5, builtin.n_params)):
        assert rel(read.stiffness(p, dense=True), builtin.stiffness(p, dense=True)) < 1e-9
        assert rel(read.mass(p, dense=True), builtin.mass(p, dense=True)) < 1e-9


def test_shipped_ladder_bdf_is_what_write_ladder_bdf_writes(tmp_path):
    fresh = write_ladder_bdf(tmp_path / "ladder.bdf")
    assert fresh.read_text() == ladder_bdf_path().read_text()
    d = read_bdf_deck(fresh)
    assert d.coupled_mass and d.spc_sets == () and d.wtmass == 1.0
    assert any("EIGRL" in note for note in d.notes)


def test_updated_ladder_bdf_gives_the_builtin_model_at_p(tmp_path):
    values = {name: 1.0 for name, *_ in LADDER_BDF_PARAMETERS}
    values.update(K_thx=0.5, I1=0.9, J=1.1)
    out = write_updated_bdf(ladder_bdf_path(), tmp_path / "out" / "ladder_upd.bdf", values,
                            LADDER_BDF_PARAMETERS)
    assert out.exists() and not list(out.parent.glob("*.tmp"))
    builtin = example("ladder-frame").assemble()
    p = np.array([values[n] for n in builtin.names])
    updated = read_bdf_model(out).assemble()
    assert rel(updated.stiffness(dense=True), builtin.stiffness(p, dense=True)) < 1e-9
    assert rel(updated.mass(dense=True), builtin.mass(p, dense=True)) < 1e-9


def test_write_model_bdf_round_trips_bars_springs_masses_and_constraints(tmp_path):
    model = Model(name="mixed")
    for nid, xyz in ((1, (0, 0, 0)), (2, (1, 0, 0)), (3, (1, 1, 0)), (4, (1, 1, 0.5))):
        model.add_node(nid, *xyz)
    model.add(Bar(1, (1, 2), {"E": 7.0e4, "A": 3.0, "rho": 2.7e-9}, group="a"))
    model.add(Bar(2, (2, 3), {"E": 7.0e4, "A": 5.0, "rho": 2.7e-9, "nsm": 1e-9}, group="b"))
    model.add(Bar(3, (1, 3), {"E": 7.0e4, "A": 5.0, "rho": 2.7e-9, "nsm": 1e-9}, group="b"))
    model.add(ScalarSpring(4, (3,), {"k": 25.0}, label="uz"))
    model.add(LumpedMass(5, (4,), {"m": 1.0e-6, "Izz": 2.0e-6}))
    model.add(Beam3D(6, (3, 4), dict(E=7.0e4, nu=0.33, A=1.0, I1=2.0, I2=3.0, J=4.0,
                                     rho=2.7e-9), v=(1, 0, 0)))
    model.fix(1)
    model.fix(2, ["uz"])
    d = read_bdf_deck(write_model_bdf(model, tmp_path / "mixed.bdf"))
    assert d.spc_sets == (1,) and d.coupled_mass
    a, b = d.model.assemble(), model.assemble()
    assert a.dofs.free == b.dofs.free
    assert rel(a.stiffness(dense=True), b.stiffness(dense=True)) < 1e-12
    assert rel(a.mass(dense=True), b.mass(dense=True)) < 1e-12


# --------------------------------------------------------------- closed forms
def test_cantilever_cbeam_frequencies_match_euler_bernoulli(tmp_path):
    """Cantilever beta_n L = 1.87510, 4.69409 (Blevins, Formulas for Natural Frequency, T8-1)."""
    pm = read_bdf_model(deck(tmp_path, cantilever_bulk(), case="SPC = 1\n")).assemble()
    lam, vec = spectrum(pm)
    f = hz(lam)
    labels = np.array(pm.dofs.labels())
    # plane 1 (x-v, v = z) bends with I1 and moves in z; plane 2 moves in y with I2
    for label, inertia in (("uz", I1), ("uy", I2)):
        share = (vec[labels == label] ** 2).sum(axis=0) / (vec**2).sum(axis=0)
        got = f[share > 0.5][:2]
        exact = np.array([1.87510407, 4.69409113]) ** 2 / (2 * np.pi * L**2) * np.sqrt(
            E * inertia / (RHO * A))
        assert np.allclose(got, exact, rtol=1e-4), (label, got, exact)


def test_cantilever_cbeam_equals_builtin_beam3d(tmp_path):
    # Lumped CBEAM mass is NASTRAN's (MSC/NX): translations (rho A + NSM) L/2 per end and
    # torsional inertia, no bending rotary inertia (issue 12; DESIGN.md 4d).  Until
    # issue 12 this compared with the HRZ lumping (rotary m L^3/78), which NASTRAN lacks.
    pm = read_bdf_model(deck(tmp_path, cantilever_bulk(coupled=False), case="SPC = 1\n"))
    model = Model()
    for i in range(N + 1):
        model.add_node(i + 1, i * L / N)
    for i in range(N):
        model.add(Beam3D(i + 1, (i + 1, i + 2), dict(E=E, nu=NU, A=A, I1=I1, I2=I2, J=J,
                                                      rho=RHO), v=(0, 0, 1), lumped=True,
                         lumped_rotations=False))
    model.fix(1)
    a, b = pm.assemble(), model.assemble()
    assert rel(a.stiffness(dense=True), b.stiffness(dense=True)) < 1e-12
    assert rel(a.mass(dense=True), b.mass(dense=True)) < 1e-12
    # the bending rotations carry no mass; each torsional rotation rho (I1 + I2) L / 2 * 2
    m = a.mass(dense=True)
    labels = np.array(a.dofs.labels())
    assert np.all(m[np.ix_(labels == "ry", labels == "ry")] == 0.0)
    rx = np.flatnonzero(labels == "rx")
    assert np.allclose(np.diag(m)[rx[:-1]], RHO * (I1 + I2) * L / N, rtol=1e-14)


def test_crod_fixed_free_bar_brackets_the_closed_form(tmp_path):
    """Fixed-free bar f_n = (2n-1)/(4L) sqrt(E/rho); consistent mass above, lumped below."""
    n = 40
    lines = [f"GRID,{i + 1},,{i * L / n},0.,0.,,23" for i in range(n + 1)]
    lines += [f"CROD,{i + 1},5,{i + 1},{i + 2}" for i in range(n)]
    lines += ["PROD,5,1,50.", f"MAT1,1,{E},,{NU},{RHO}", "SPC1,3,1,1"]
    exact = np.array([1, 3]) / (4 * L) * np.sqrt(E / RHO)
    f = {}
    for coupled in (True, False):
        bulk = "\n".join(lines + (["PARAM,COUPMASS,1"] if coupled else []))
        pm = read_bdf_model(deck(tmp_path, bulk, head=False)).assemble()  # bulk only: SPC 3 on
        assert pm.n_dof == n
        f[coupled] = hz(spectrum(pm)[0])[:2]
        assert np.allclose(f[coupled], exact, rtol=2e-3)
    assert np.all(f[True] > exact) and np.all(f[False] < exact)


# ------------------------------------------------------------ card semantics
def test_mat1_g_blank_is_e_over_2_1_plus_nu(tmp_path):
    derived = read_bdf_model(deck(tmp_path, cantilever_bulk(), case="SPC = 1\n"))
    assert derived.elements[1].props["G"] == pytest.approx(E / (2 * (1 + NU)), rel=1e-15)
    explicit = cantilever_bulk().replace(f"MAT1,1,{E},,{NU}", f"MAT1,1,{E},{E / 2.6},")
    given = read_bdf_model(deck(tmp_path, explicit, case="SPC = 1\n", name="g.bdf"))
    assert rel(given.assemble().stiffness(dense=True),
               derived.assemble().stiffness(dense=True)) < 1e-14
    neither = cantilever_bulk().replace(f"MAT1,1,{E},,{NU}", f"MAT1,1,{E},,")
    with pytest.raises(InputError, match="G is 0"):
        read_bdf_model(deck(tmp_path, neither, name="e.bdf"))


def test_wtmass_scales_every_mass_and_no_stiffness(tmp_path):
    tip = f"CONM2,100,{N + 1},,1.e-5\n"
    base = read_bdf_model(deck(tmp_path, cantilever_bulk(extra=tip))).assemble()
    scaled = read_bdf_deck(deck(tmp_path, cantilever_bulk(extra=tip + "PARAM,WTMASS,0.25\n"),
                                name="w.bdf"))
    assert scaled.wtmass == 0.25
    pm = scaled.model.assemble()
    assert rel(pm.mass(dense=True), 0.25 * base.mass(dense=True)) < 1e-14
    assert rel(pm.stiffness(dense=True), base.stiffness(dense=True)) < 1e-14


def test_conm2_inertia_and_offset_give_the_rigid_body_mass_matrix(tmp_path):
    m, ixx, iyy, izz, r = 2.0e-4, 3.0, 5.0, 7.0, np.array([10.0, -20.0, 30.0])
    bulk = cantilever_bulk()
    ref = read_bdf_model(deck(tmp_path, bulk, case="SPC = 1\n")).assemble()
    on = f"CONM2,100,{N + 1},,{m},,,,\n,{ixx},,{iyy},,,{izz}\n"
    off = f"CONM2,100,{N + 1},,{m},{r[0]},{r[1]},{r[2]}\n,{ixx},,{iyy},,,{izz}\n"
    skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    t = np.block([[np.eye(3), -skew], [np.zeros((3, 3)), np.eye(3)]])  # u_cg = u + theta x r
    local = np.diag([m, m, m, ixx, iyy, izz])
    for text, expected in ((on, local), (off, t.T @ local @ t)):
        pm = read_bdf_model(deck(tmp_path, bulk + text, case="SPC = 1\n", name="c.bdf"))
        pm = pm.assemble()
        idx = pm.dofs.indices([(N + 1, lab) for lab in ("ux", "uy", "uz", "rx", "ry", "rz")])
        added = pm.mass(dense=True) - ref.mass(dense=True)
        assert np.allclose(added[np.ix_(idx, idx)], expected, rtol=1e-12, atol=1e-12)
        assert np.abs(added).sum() == pytest.approx(np.abs(expected).sum(), rel=1e-12)
    with pytest.raises(InputError, match="I21, I31, I32"):
        read_bdf_model(deck(tmp_path, bulk + f"CONM2,100,{N + 1},,{m}\n,1.,.5,1.,,,1.\n",
                            name="p.bdf"))


def test_spc_sets_apply_only_when_case_control_selects_them(tmp_path):
    bulk = cantilever_bulk() + f"SPC1,2,123456,{N + 1}\n"
    n_free = 6 * (N + 1)
    one = read_bdf_deck(deck(tmp_path, bulk, case="SPC = 1\n"))
    assert one.spc_sets == (1,) and one.model.assemble().n_dof == n_free - 6
    assert any("[2] not selected" in note for note in one.notes)
    none = read_bdf_deck(deck(tmp_path, bulk, name="free.bdf"))
    assert none.spc_sets == () and none.model.assemble().n_dof == n_free
    both = read_bdf_deck(deck(tmp_path, bulk + "SPCADD,7,1,2\n", case="SPC = 7\n",
                              name="add.bdf"))
    assert both.spc_sets == (1, 2) and both.model.assemble().n_dof == n_free - 12
    bulk_only = read_bdf_deck(deck(tmp_path, bulk, head=False, name="bulk.bdf"))
    assert bulk_only.spc_sets == (1, 2)
    with pytest.raises(InputError, match="different SPC sets"):
        read_bdf_model(deck(tmp_path, bulk, case="SUBCASE 1\nSPC = 1\nSUBCASE 2\nSPC = 2\n",
                            name="sub.bdf"))
    with pytest.raises(InputError, match="SPC = 9"):
        read_bdf_model(deck(tmp_path, bulk, case="SPC = 9\n", name="nine.bdf"))


def test_celas_springs_and_mass_give_sqrt_k_over_m(tmp_path):
    bulk = ("GRID,1,,0.,0.,0.,,23456\nGRID,2,,0.,0.,0.,,23456\n"
            "CELAS2,1,400.,1,1\nCELAS1,2,7,1,1,2,1\nPELAS,7,100.\n"
            "CONM2,3,1,,1.\nCONM2,4,2,,1.\n")
    pm = read_bdf_model(deck(tmp_path, bulk, head=False)).assemble()
    lam = spectrum(pm)[0]  # k1 = 400 to ground, k2 = 100 between two unit masses
    assert np.allclose(lam, np.linalg.eigvalsh([[500.0, -100.0], [-100.0, 100.0]]), rtol=1e-12)
    # C1 != C2 (x of grid 1 to y of grid 2) is a legal CELAS: k (u1x - u2y)^2.  A mass on
    # a grid without any stiffness (grid 3) is constrained by AUTOSPC, NASTRAN's default.
    skew = read_bdf_deck(deck(tmp_path, bulk.replace("CELAS1,2,7,1,1,2,1", "CELAS1,2,7,1,1,2,2")
                              .replace("GRID,2,,0.,0.,0.,,23456", "GRID,2,,0.,0.,0.,,13456")
                              + "GRID,3,,1.,0.,0.\nCONM2,5,3,,1.\n",
                              head=False, name="skew.bdf"))
    pm = skew.model.assemble()
    assert pm.dofs.free == ((1, "ux"), (2, "uy"))
    assert any("AUTOSPC" in note and "GRID 3 123" in note for note in skew.notes)
    assert np.allclose(spectrum(pm)[0], np.linalg.eigvalsh([[500.0, -100.0], [-100.0, 100.0]]),
                       rtol=1e-12)
    assert np.allclose(pm.stiffness(dense=True), [[500.0, -100.0], [-100.0, 100.0]], rtol=1e-15)


def test_cbush_in_a_rectangular_cid_equals_spring6_axes(tmp_path):
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    rates = [1.0e3, 2.0e3, 3.0e3, 4.0e5, 5.0e5, 6.0e5]
    bulk = ("GRID,1,,0.,0.,0.\nGRID,2,,0.,0.,0.\nCBUSH,1,2,1,2,,,,5\n"
            f"PBUSH,2,K,{','.join(map(str, rates))}\n"
            f"CORD2R,5,,0.,0.,0.,0.,0.,1.\n,{c},{s},0.\n")
    pm = read_bdf_model(deck(tmp_path, bulk, head=False)).assemble()
    model = Model()
    model.add_node(1, 0.0)
    model.add_node(2, 0.0)
    axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    names = ("k_ux", "k_uy", "k_uz", "k_rx", "k_ry", "k_rz")
    model.add(Spring6(1, (1, 2), dict(zip(names, rates)), axes=axes))
    assert rel(pm.stiffness(dense=True), model.assemble().stiffness(dense=True)) < 1e-14
    apart = bulk.replace("GRID,2,,0.,0.,0.", "GRID,2,,1.,0.,0.")
    with pytest.raises(InputError, match="coincident"):
        read_bdf_model(deck(tmp_path, apart, head=False, name="apart.bdf"))


def test_cbeam_g0_rbe2_and_cp_coordinates(tmp_path):
    base = ("GRID,1,,0.,0.,0.\nGRID,2,,100.,0.,0.\nGRID,3,,0.,0.,50.\n"
            "PBEAM,10,1,10.,20.,30.,,40.\n,,,,,,,,\n,0.,0.\n"
            f"MAT1,1,{E},,{NU},{RHO}\nPARAM,COUPMASS,1\n")
    by_x = read_bdf_model(deck(tmp_path, base + "CBEAM,1,10,1,2,0.,0.,50.\n", head=False))
    by_g0 = read_bdf_model(deck(tmp_path, base + "CBEAM,1,10,1,2,3\n", head=False, name="g.bdf"))
    assert rel(by_g0.assemble().stiffness(dense=True), by_x.assemble().stiffness(dense=True)) == 0
    # a GRID in a translated CORD2R, an RBE2 carrying a CONM2, against the same Model by hand
    bulk = (base.replace("GRID,3,,0.,0.,50.", "GRID,3,8,0.,0.,50.")
            + "CORD2R,8,,100.,0.,0.,100.,0.,1.\n,101.,0.,0.\nCBEAM,1,10,1,2,0.,0.,1.\n"
            + "RBE2,5,2,123456,3\nCONM2,6,3,,1.e-4,5.,0.,0.\n,2.,,3.,,,4.\n")
    read = read_bdf_model(deck(tmp_path, bulk, head=False, name="rbe.bdf"))
    assert np.allclose(read.nodes[3], [100.0, 0.0, 50.0])
    # the offset mass sits on a new node 4, linked to the RBE2's independent node 2
    model = Model()
    for nid, x, z in ((1, 0.0, 0.0), (2, 100.0, 0.0), (3, 100.0, 50.0), (4, 105.0, 50.0)):
        model.add_node(nid, x, 0.0, z)
    model.add(Beam3D(1, (1, 2), dict(E=E, nu=NU, A=10.0, I1=20.0, I2=30.0, J=40.0, rho=RHO),
                     v=(0, 0, 1)))
    model.add(LumpedMass(6, (4,), {"m": 1.0e-4, "Ixx": 2.0, "Iyy": 3.0, "Izz": 4.0}))
    model.add_rigid_link(2, [3])
    model.add_rigid_link(2, [4])
    a, b = read.assemble(), model.assemble()
    assert a.dofs.free == b.dofs.free
    assert rel(a.mass(dense=True), b.mass(dense=True)) < 1e-14


def test_shear_factors_mean_what_nastran_means(tmp_path):
    # MSC QRG: PBEAM K1/K2 blank = 1.0 (shear-flexible, Remark 12), 0.0 = Euler-Bernoulli;
    # PBAR K1/K2 blank = infinite shear stiffness, a value = shear-flexible (Remark 5).
    path = deck(tmp_path, cantilever_bulk(k=""), case="SPC = 1\n")
    d = read_bdf_deck(path)
    assert d.model.elements[1].shear == (1.0, 1.0)
    assert any("Timoshenko" in note and "PBEAM 10" in note for note in d.notes)
    neglected = read_bdf_deck(path, shear="neglect")
    assert neglected.model.elements[1].shear == (0.0, 0.0)
    assert any("neglected on request" in note for note in neglected.notes)
    assert read_bdf_model(deck(tmp_path, cantilever_bulk(), name="eb.bdf")).elements[1].shear \
        == (0.0, 0.0)
    # shear flexibility lowers the frequencies (Timoshenko < Euler-Bernoulli)
    f_t = hz(spectrum(d.model.assemble())[0][:4])
    f_eb = hz(spectrum(neglected.model.assemble())[0][:4])
    assert np.all(f_t < f_eb)
    pbar = ("GRID,1,,0.,0.,0.\nGRID,2,,100.,0.,0.\nCBAR,1,20,1,2,0.,0.,1.\n"
            f"MAT1,1,{E},,{NU},{RHO}\nPBAR,20,1,10.,20.,30.,40.\n")
    blank = read_bdf_model(deck(tmp_path, pbar, head=False, name="pbar.bdf"))
    assert blank.elements[1].shear == (0.0, 0.0)
    given = read_bdf_model(deck(tmp_path, pbar + ",,,,,,,,\n,.8,.7\n", head=False, name="k.bdf"))
    assert given.elements[1].shear == (0.8, 0.7)
    with pytest.raises(InputError, match="I1 of beam3d element 1 enters its stiffness "
                                         "nonlinearly"):
        read_bdf_model(path, parameters=[("I1s", "PBEAM", 10, "I1")]).assemble()
    read_bdf_model(path, parameters=[("Es", "MAT1", 1, "E")]).assemble()  # E/G held: linear


# ------------------------------------------------------------------ round trip
def test_updated_bdf_reread_gives_the_updated_frequencies(tmp_path):
    src = deck(tmp_path, cantilever_bulk(), case="SPC = 1\n")
    specs = [("I1s", "PBEAM", 10, "I1", 0.03), ("Es", "MAT1", 1, "E", 0.05)]
    model = read_bdf_model(src, parameters=specs).assemble()
    p = {"I1s": 0.9, "Es": 1.05}
    out = write_updated_bdf(src, tmp_path / "upd.bdf", p, specs)
    updated = read_bdf_model(out).assemble()
    assert rel(updated.stiffness(dense=True), model.stiffness([0.9, 1.05], dense=True)) < 1e-14
    # the lowest modes; eigenvalues round off by about eps * lambda_max (1e11 here)
    f_upd, f_p = hz(spectrum(updated)[0][:6]), hz(spectrum(model, [0.9, 1.05])[0][:6])
    assert np.allclose(f_upd, f_p, rtol=1e-8)
    assert np.allclose(f_upd[0] / hz(spectrum(model)[0][0]), np.sqrt(0.9 * 1.05), rtol=1e-6)


def test_updated_bdf_writes_added_effects(tmp_path):
    bulk = cantilever_bulk() + f"GRID,99,,{L},0.,0.\n"
    src = deck(tmp_path, bulk, case="SPC = 1\n")
    effects = [{"card": "CONM2", "node": N + 1, "mass": 2.0e-5, "inertia": (1.0, 2.0, 3.0)},
               {"card": "CELAS2", "node": N + 1, "component": 3, "k": 50.0},
               {"card": "CBUSH", "nodes": (N + 1, 99), "k": [1e3, 1e3, 1e3, 1e5, 1e5, 1e5]}]
    out = write_updated_bdf(src, tmp_path / "fx.bdf", {}, [], effects)
    before, after = read_bdf_model(src).assemble(), read_bdf_model(out).assemble()
    tip = [before.dofs.index(N + 1, lab) for lab in ("ux", "uy", "uz", "rx", "ry", "rz")]
    dm = after.mass(dense=True)[np.ix_(tip, tip)] - before.mass(dense=True)[np.ix_(tip, tip)]
    assert np.allclose(dm, np.diag([2e-5, 2e-5, 2e-5, 1.0, 2.0, 3.0]), atol=1e-15)
    assert after.n_dof == before.n_dof + 6  # node 99, joined by the CBUSH
    k_after = after.stiffness(dense=True)
    iz = after.dofs.index(N + 1, "uz")
    assert k_after[iz, iz] - before.stiffness(dense=True)[tip[2], tip[2]] == pytest.approx(
        50.0 + 1e3, rel=1e-12)
    with pytest.raises(InputError, match="unknown GRID 555"):
        write_updated_bdf(src, tmp_path / "x.bdf", {}, [], [{"card": "CONM2", "node": 555,
                                                             "mass": 1.0}])


# ------------------------------------------------------------------- bad input
@pytest.mark.parametrize("bulk, words", [
    (cantilever_bulk() + "GRID,90,,0.,1.,0.\nGRID,91,,1.,1.,0.\nCQUAD4,90,7,1,2,91,90\n"
     "PSHELL,7,1,1.\n", ["unsupported bulk data cards", "CQUAD4 (1)", "PSHELL (1)"]),
    ("CORD2R,5,,0.,0.,0.,0.,0.,1.\n,1.,0.,0.\nGRID,1,,0.,0.,0.,5\n", ["GRID 1", "CD = 5"]),
    (cantilever_bulk().replace("CBEAM,3,10,3,4,0.,0.,1.", "CBEAM,3,10,3,4,0.,0.,1.\n"
                               ",,,0.,0.,5."), ["CBEAM 3", "offsets WA/WB"]),
    ("GRID,1,,abc,0.,0.\n", ["line 1: GRID 1: field 4 (X1) = 'abc' is not a real number"]),
    # pyNastran drops fields past the ninth of a free-field line: grids 8-10 unconstrained
    (cantilever_bulk() + "SPC1,2,246,2,3,4,5,6,7,8,9,10\n",
     ["SPC1 has 12 free-field fields on one line", "continuation line"]),
    ("GRID,1,,0.,0.,0.\nCROD,1,5,1,2\nPROD,5,1,1.\nMAT1,1,1.,,.3\n",
     ["line 2: CROD 1 refers to GRID 2, which is not in the bulk data"]),
    ("GRID,1,,0.,0.,0.\nGRID,2,,1.,0.,0.\nCBEAM,1,10,1,2,0.,0.,1.\n"
     f"PBEAM,10,1,{A},{I1},{I2},,{J}\n,,,,,,,,\n,YES,1.,{2 * A},{I1},{I2},,{J}\n,0.,0.\n"
     f"MAT1,1,{E},,{NU},{RHO}\n", ["PBEAM 10", "tapered"]),
])
def test_bad_bulk_data_is_one_line_naming_the_file_and_the_problem(tmp_path, bulk, words):
    path = deck(tmp_path, bulk, head=False, name="bad_input.bdf")
    with pytest.raises(InputError) as info:
        read_bdf_model(path, shear="neglect")
    text = str(info.value)
    assert "\n" not in text and "bad_input.bdf" in text
    for word in words:
        assert word in text, text


def test_parameters_as_dicts_and_field_numbers(tmp_path):
    path = deck(tmp_path, cantilever_bulk(), case="SPC = 1\n")
    specs = [{"name": "a", "card": "pbeam", "id": 10, "field": 5, "prior_cov": 0.1},
             {"name": "b", "card": "MAT1", "id": 1, "field": "rho", "initial": 1.2}]
    model = read_bdf_model(path, parameters=specs)
    assert [(q.prop, q.group, q.elements, q.prior_cov, q.initial) for q in model.parameters] == [
        ("I1", "PBEAM 10", (), 0.1, 1.0), ("rho", "", tuple(range(1, N + 1)), None, 1.2)]


def test_missing_file_bad_parameter_and_begin_bulk_without_cend(tmp_path):
    with pytest.raises(InputError, match="nowhere.bdf: no such file"):
        read_bdf_model(tmp_path / "nowhere.bdf")
    path = deck(tmp_path, cantilever_bulk(), case="SPC = 1\n")
    for spec, words in ((("x", "PBEAM", 99, "I1"), "names PBEAM 99, which is not in the bulk"),
                        (("x", "MAT1", 1, "NU"), "no parameter field 'NU'"),
                        (("x", "PBEAM", 10, "NSM"), "NSM of PBEAM 10 is zero or blank"),
                        (("x", "PBUSH", 10, "K1"), "id 10 is a PBEAM")):
        with pytest.raises(InputError, match=words) as info:
            read_bdf_model(path, parameters=[spec])
        assert "\n" not in str(info.value) and "model.bdf" in str(info.value)
    loose = tmp_path / "loose.bdf"
    loose.write_text("$ a fragment\nBEGIN BULK\nGRID,1,,0.,0.,0.\nCONM2,1,1,,2.\nENDDATA\n")
    assert read_bdf_model(loose).elements[1].props["m"] == 2.0
    loose.write_text("TITLE = x\nBEGIN BULK\nGRID,1,,0.,0.,0.\nENDDATA\n")
    with pytest.raises(InputError, match="loose.bdf: BEGIN BULK without CEND"):
        read_bdf_model(loose)


def test_write_model_bdf_round_trips_nastran_conventions(tmp_path):
    # A lumped CBAR-like beam (translations only, no torsional inertia, shear factors),
    # a lumped CBEAM-like beam (torsional inertia), a CROD with torsion, a CELAS between
    # different components and a CMASS2: written and read back to the same K and M.
    model = Model(name="conventions")
    for nid, xyz in ((1, (0, 0, 0)), (2, (100, 0, 0)), (3, (200, 0, 0)), (4, (200, 50, 0))):
        model.add_node(nid, *xyz)
    sec = dict(E=7.0e4, nu=0.33, A=10.0, I1=20.0, I2=30.0, J=40.0, rho=2.7e-9)
    model.add(Beam3D(1, (1, 2), dict(sec), v=(0, 0, 1), lumped=True, lumped_rotations=False,
                     torsional_inertia=False, shear=(0.8, 0.7), group="bar"))
    model.add(Beam3D(2, (2, 3), dict(sec), v=(0, 0, 1), lumped=True, lumped_rotations=False,
                     group="beam"))
    model.add(Bar(3, (3, 4), {"E": 7.0e4, "A": 5.0, "J": 8.0, "nu": 0.33, "rho": 2.7e-9},
                  lumped=True, group="rod"))
    model.add(ScalarSpring(4, (4, 1), {"k": 25.0}, label=("uz", "ux")))
    model.add(ScalarMass(5, (4,), {"m": 3.0e-6}, label="uy"))
    model.fix(1)
    model.fix(4, ["ux", "rx", "rz"])  # no stiffness there: NASTRAN's AUTOSPC would remove them
    d = read_bdf_deck(write_model_bdf(model, tmp_path / "conv.bdf"))
    assert not any("AUTOSPC" in note for note in d.notes)
    assert not d.coupled_mass
    assert [d.model.elements[e].kind for e in (1, 2)] == ["beam3d", "beam3d"]
    assert d.model.elements[1].shear == (0.8, 0.7) and not d.model.elements[1].torsional_inertia
    a, b = d.model.assemble(), model.assemble()
    assert a.dofs.free == b.dofs.free
    assert rel(a.stiffness(dense=True), b.stiffness(dense=True)) < 1e-12
    assert rel(a.mass(dense=True), b.mass(dense=True)) < 1e-12
    hrz = Model()
    hrz.add_node(1, 0.0)
    hrz.add_node(2, 1.0)
    hrz.add(Beam3D(1, (1, 2), dict(sec), v=(0, 0, 1), lumped=True))
    with pytest.raises(InputError, match="HRZ lumped rotary mass has no NASTRAN counterpart"):
        write_model_bdf(hrz, tmp_path / "hrz.bdf")
