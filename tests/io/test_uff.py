"""UFF (universal file) modal data: round trip, precision, DOF mapping, signs, complex modes.

The dataset 55 layout and its E13.5 value format are those of the SDRC/I-DEAS
universal file description (https://www.ceas3.uc.edu/sdrluff/), as pyuff
writes and reads them.
"""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
import pyuff

from bayesupdate.fem.dofs import DofMap
from bayesupdate.fem.elements import LumpedMass, ScalarSpring
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.fem.model import Model
from bayesupdate.io.uff import read_uff_modes, write_uff_modes
from bayesupdate.io.uff_sets import uff_method_name
from bayesupdate.measured import TestDataError, TestModes
from bayesupdate.measured.synthetic import simulate
from bayesupdate.modal.eigen import solve_modes

#: Relative precision of a dataset 55 value: six significant digits (E13.5).
UFF_RTOL = 5e-6


@pytest.fixture(scope="module")
def ladder_model():
    model = example("ladder-frame")
    return model, model.assemble()


@pytest.fixture
def ladder(ladder_model, rng):
    """Six-DOF-per-node test data at the 96 LADDER sensor DOFs (values of any magnitude)."""
    model, pm = ladder_model
    dofs = pm.dofs.indices(measured_dofs("ladder-frame"))
    shapes = rng.standard_normal((dofs.size, 6)) * 10.0 ** rng.uniform(-8, 3, (dofs.size, 6))
    test = TestModes(np.sort(rng.uniform(50.0, 700.0, 6)), shapes, dofs)
    return model, pm, test


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    return pm, simulate(pm, dofs, 5, rng=3)[0]


def _max_rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    nz = b != 0
    assert np.all(a[~nz] == 0)
    return float(np.max(np.abs(a[nz] - b[nz]) / np.abs(b[nz])))


def _dataset55(nodes, r, freq, mode_n, *, ndv=None):
    """A normal-mode dataset 55; ``r`` has one row per direction (3 or 6)."""
    ndv = ndv or len(r)
    keys = {f"r{j + 1}": np.asarray(r[j], dtype=float) for j in range(ndv)}
    return pyuff.prepare_55(
        id1="NONE", id2="NONE", id3="NONE", id4="NONE", id5="NONE", model_type=1,
        analysis_type=2, data_ch=3 if ndv == 6 else 2, spec_data_type=8, data_type=2,
        n_data_per_node=ndv, load_case=1, mode_n=mode_n, freq=float(freq), modal_m=0.0,
        modal_damp_vis=0.0, modal_damp_his=0.0, node_nums=np.array(nodes, dtype=int), **keys)


def write_sets(uff, sets, mode):
    """``uff.write_datasets`` (pyuff 2.8; ``write_sets`` in 2.5, a deprecated alias in 2.8)."""
    return getattr(uff, uff_method_name(pyuff, "write_datasets"))(sets, mode=mode)


def _write(path, sets):
    write_sets(pyuff.UFF(str(path)), sets, mode="overwrite")
    return path


# ------------------------------------------------------------------ round trip
def test_round_trip_six_dof_test_modes_to_uff_precision(tmp_path, ladder):
    model, pm, test = ladder
    path = tmp_path / "ladder.uff"
    write_uff_modes(path, test, pm.dofs, node_coords=model.nodes)
    back = read_uff_modes(path, pm.dofs)
    np.testing.assert_array_equal(back.dofs, test.dofs)
    assert back.labels == tuple(str(i + 1) for i in range(6))
    # Six significant digits: every value within 5e-6 of itself, and really rounded.
    assert _max_rel(back.frequencies_hz, test.frequencies_hz) <= UFF_RTOL
    err = _max_rel(back.shapes, test.shapes)
    assert 1e-7 < err <= UFF_RTOL
    # Node coordinates go through dataset 2411 at 17 digits: exact.
    assert set(back.meta["nodes"]) == set(model.nodes)
    for n, xyz in model.nodes.items():
        np.testing.assert_array_equal(back.meta["nodes"][n], xyz)
    assert back.meta["dropped"] == []
    assert back.meta["dof_pairs"] == [pm.dofs.pair(k) for k in test.dofs]
    assert back.meta["complex"] == [False] * 6 and back.meta["complexity"] == [0.0] * 6


def test_planar_data_drops_the_unmeasured_direction(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "truss.uff"
    write_uff_modes(path, test, pm.dofs)
    back = read_uff_modes(path, pm.dofs)
    np.testing.assert_array_equal(back.dofs, test.dofs)
    assert _max_rel(back.shapes, test.shapes) <= UFF_RTOL
    # uz (zero at every node in every mode) is not measured, and the planar model has none.
    assert ("uz" in {lab for _, lab in back.meta["dropped"]})
    assert all(lab in ("ux", "uy", "uz") for _, lab in back.meta["dropped"])


def test_rows_come_back_grouped_by_node_in_file_order(tmp_path, ladder):
    _, pm, test = ladder
    order = np.random.default_rng(0).permutation(test.n_meas)
    shuffled = TestModes(test.frequencies_hz, test.shapes[order], test.dofs[order])
    path = tmp_path / "s.uff"
    write_uff_modes(path, shuffled, pm.dofs)
    back = read_uff_modes(path, pm.dofs)
    nodes = [pm.dofs.pair(int(k))[0] for k in shuffled.dofs]
    first = list(dict.fromkeys(nodes))
    expect = sorted(shuffled.dofs, key=lambda k: (first.index(pm.dofs.pair(int(k))[0]), k))
    np.testing.assert_array_equal(back.dofs, expect)
    row = {int(k): i for i, k in enumerate(shuffled.dofs)}
    ref = shuffled.shapes[[row[int(k)] for k in back.dofs]]
    assert _max_rel(back.shapes, ref) <= UFF_RTOL


def test_model_modes_round_trip_over_every_dof(tmp_path, truss):
    pm, _ = truss
    sol = solve_modes(pm.stiffness(), pm.mass(), 4)
    path = tmp_path / "model.uff"
    write_uff_modes(path, sol, pm.dofs)
    back = read_uff_modes(path, pm.dofs)
    np.testing.assert_array_equal(back.dofs, np.arange(pm.n_dof))
    assert _max_rel(back.frequencies_hz, sol.frequencies_hz) <= UFF_RTOL
    assert _max_rel(back.shapes, sol.shapes) <= UFF_RTOL


def test_mode_selection_keeps_file_numbers(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "t.uff"
    write_uff_modes(path, test, pm.dofs)
    back = read_uff_modes(path, pm.dofs, modes=[4, 2])
    assert back.labels == ("4", "2")
    assert _max_rel(back.frequencies_hz, test.frequencies_hz[[3, 1]]) <= UFF_RTOL
    with pytest.raises(TestDataError, match=r"t\.uff: mode 6 is out of range: the file has 5"):
        read_uff_modes(path, pm.dofs, modes=[6])


def test_write_is_atomic_and_leaves_no_partial_file(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "t.uff"
    write_uff_modes(path, test, pm.dofs)
    before = path.read_bytes()
    bad = TestModes(test.frequencies_hz, test.shapes, np.array([0, 1, 2, 3, 4, 5, 999]))
    with pytest.raises(TestDataError, match=r"t\.uff: a DOF index is out of range"):
        write_uff_modes(path, bad, pm.dofs)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["t.uff"]
    with pytest.raises(TestDataError, match="does not exist"):
        write_uff_modes(tmp_path / "no" / "t.uff", test, pm.dofs)


def test_generalized_coordinates_are_refused(tmp_path):
    dm = DofMap(((1, "ux"), (-1, "ux")))
    test = TestModes(np.array([3.0]), np.array([[1.0], [0.5]]), np.array([0, 1]))
    with pytest.raises(TestDataError, match="generalized coordinate"):
        write_uff_modes(tmp_path / "g.uff", test, dm)
    assert not (tmp_path / "g.uff").exists()


# ------------------------------------------------------------- DOF mapping
def _constrained_model() -> Model:
    """Nodes 1, 2 free (ux), node 3 a rigid-link dependent of 2, node 4 constrained."""
    m = Model(name="chain")
    for n, x in ((1, 0.0), (2, 1.0), (3, 1.0), (4, 2.0)):
        m.add_node(n, x)
    m.add(ScalarSpring(1, (1,), {"k": 100.0}, label="ux"))
    m.add(ScalarSpring(2, (1, 2), {"k": 100.0}, label="ux"))
    m.add(ScalarSpring(3, (1, 4), {"k": 100.0}, label="ux"))
    for eid, n in ((4, 1), (5, 2), (6, 3)):
        m.add(LumpedMass(eid, (n,), {"m": 1.0}, dim=1))
    m.fix(4, "ux")
    m.add_rigid_link(2, [3], labels=("ux",))
    return m


def _file_at(tmp_path, nodes, name="m.uff"):
    """A two-mode file with ux measured at the given nodes."""
    n = len(nodes)
    r1 = np.linspace(1.0, 2.0, n)
    sets = [_dataset55(nodes, [r1, np.zeros(n), np.zeros(n)], 5.0, 1),
            _dataset55(nodes, [-r1[::-1], np.zeros(n), np.zeros(n)], 9.0, 2)]
    return _write(tmp_path / name, sets)


@pytest.mark.parametrize("node, why", [
    (3, r"test node 3 direction ux: DOF ux of node 3 is a dependent DOF of a rigid link to "
        r"node 2"),
    (4, r"test node 4 direction ux: DOF ux of node 4 is constrained \(SPC\)"),
    (99, r"test node 99 direction ux: node 99 is not in the model"),
])
def test_a_test_dof_the_model_lacks_is_named(tmp_path, node, why):
    dm = _constrained_model().assemble().dofs
    path = _file_at(tmp_path, [1, node])
    with pytest.raises(TestDataError, match=rf"m\.uff: {why}") as info:
        read_uff_modes(path, dm)
    assert "\n" not in str(info.value)


def test_a_direction_the_model_lacks_at_a_known_node(tmp_path):
    dm = _constrained_model().assemble().dofs
    sets = [_dataset55([1, 2], [[1.0, 2.0], [0.5, 0.0], [0.0, 0.0]], 5.0, 1)]
    path = _write(tmp_path / "m.uff", sets)
    message = r"m\.uff: test node 1 direction uy: the model has no DOF uy at node 1$"
    with pytest.raises(TestDataError, match=message):
        read_uff_modes(path, dm)


def test_every_missing_dof_is_counted(tmp_path):
    dm = _constrained_model().assemble().dofs
    path = _file_at(tmp_path, [1, 3, 4, 99])
    with pytest.raises(TestDataError, match=r"\(and 2 more test DOFs the model lacks\)"):
        read_uff_modes(path, dm)


def test_sign_map_flips_named_rows(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "t.uff"
    write_uff_modes(path, test, pm.dofs)
    plain = read_uff_modes(path, pm.dofs)
    node, label = pm.dofs.pair(int(test.dofs[1]))
    one = read_uff_modes(path, pm.dofs, sign_map={(node, label): -1})
    expect = plain.shapes.copy()
    expect[1] *= -1
    np.testing.assert_array_equal(one.shapes, expect)
    every = read_uff_modes(path, pm.dofs, sign_map={"ux": -1})
    ux = np.array([lab == "ux" for _, lab in plain.meta["dof_pairs"]])
    np.testing.assert_array_equal(every.shapes[ux], -plain.shapes[ux])
    np.testing.assert_array_equal(every.shapes[~ux], plain.shapes[~ux])
    with pytest.raises(TestDataError, match=r"sign_map\[.*\] = 2; a sign is \+1 or -1"):
        read_uff_modes(path, pm.dofs, sign_map={"ux": 2})


def test_direction_map_from_a_rotated_test_frame(tmp_path, truss):
    pm, test = truss
    # The test frame calls the model's uy "uz" with the opposite sign.
    swapped = DofMap(tuple((n, {"uy": "uz"}.get(lab, lab)) for n, lab in pm.dofs.free))
    path = tmp_path / "rot.uff"
    flipped = TestModes(test.frequencies_hz, test.shapes * np.array(
        [[-1.0] if pm.dofs.pair(int(k))[1] == "uy" else [1.0] for k in test.dofs]), test.dofs)
    write_uff_modes(path, flipped, swapped)
    with pytest.raises(TestDataError, match=r"direction uz: the model has no DOF uz"):
        read_uff_modes(path, pm.dofs)
    back = read_uff_modes(path, pm.dofs, direction_map={"uz": "-uy"})
    np.testing.assert_array_equal(back.dofs, test.dofs)
    assert _max_rel(back.shapes, test.shapes) <= UFF_RTOL
    assert {lab for _, lab in back.meta["test_dofs"]} == {"ux", "uz"}


def test_two_test_directions_on_one_model_dof_are_refused(tmp_path):
    dm = DofMap(((1, "ux"), (1, "uy"), (2, "ux"), (2, "uy")))
    sets = [_dataset55([1, 2], [[1.0, 2.0], [0.5, 0.1], [0.0, 0.0]], 5.0, 1)]
    path = _write(tmp_path / "d.uff", sets)
    with pytest.raises(TestDataError, match=r"d\.uff: test node 1 direction uy \(model direction "
                                            r"ux\) and test direction ux of node 1 both map to "
                                            r"model DOF ux of node 1"):
        read_uff_modes(path, dm, direction_map={"uy": "ux"})


# ---------------------------------------------------------- data set variants
def test_complex_modes_are_rotated_to_their_dominant_phase(tmp_path):
    dm = DofMap(tuple((n, lab) for n in (1, 2, 3) for lab in ("ux", "uy", "uz")))
    phi = np.array([[1.0, 0.2, -0.3], [0.5, -1.0, 0.1], [-0.7, 0.4, 0.9]])  # (node, dir)
    lam = complex(-0.02 * 2 * np.pi * 40.0, 2 * np.pi * 40.0)
    sets = []
    for k, (alpha, eps) in enumerate(((0.7, 0.0), (-2.0, 0.05)), start=1):
        psi = phi * np.exp(1j * alpha) * (1 + 1j * eps * np.array([1.0, -1.0, 0.5])[:, None])
        sets.append(pyuff.prepare_55(
            id1="NONE", id2="NONE", id3="NONE", id4="NONE", id5="NONE", model_type=1,
            analysis_type=3, data_ch=2, spec_data_type=8, data_type=5, n_data_per_node=3,
            r1=psi[:, 0].copy(), r2=psi[:, 1].copy(), r3=psi[:, 2].copy(),
            node_nums=np.array([1, 2, 3]), load_case=1, mode_n=k, eig=lam * k,
            modal_a=0j, modal_b=0j))
    path = _write(tmp_path / "c.uff", sets)
    back = read_uff_modes(path, dm)
    np.testing.assert_allclose(back.frequencies_hz, [abs(lam) / (2 * np.pi),
                                                      2 * abs(lam) / (2 * np.pi)], rtol=UFF_RTOL)
    flat = phi.ravel()
    s0 = back.shapes[:, 0]
    # A mono-phase mode comes back as ±φ (six digits), with no residual complexity.
    np.testing.assert_allclose(s0 * np.sign(s0 @ flat), flat, rtol=0, atol=1e-5)
    assert back.meta["complexity"][0] < 1e-5
    # A slightly complex one keeps its complexity on record and its shape close to φ.
    mac = (back.shapes[:, 1] @ flat) ** 2 / (back.shapes[:, 1] @ back.shapes[:, 1] * flat @ flat)
    assert mac > 0.99 and 0.01 < back.meta["complexity"][1] < 0.05
    assert back.meta["complex"] == [True, True]


def test_nodes_may_be_omitted_in_some_modes(tmp_path):
    dm = DofMap(((1, "ux"), (2, "ux"), (3, "ux")))
    sets = [_dataset55([1, 2, 3], [[1.0, 2.0, 3.0], [0, 0, 0], [0, 0, 0]], 5.0, 1),
            _dataset55([1, 3], [[1.0, -1.0], [0, 0], [0, 0]], 9.0, 2)]  # node 2 all-zero: omitted
    back = read_uff_modes(_write(tmp_path / "o.uff", sets), dm)
    np.testing.assert_array_equal(back.dofs, [0, 1, 2])
    np.testing.assert_array_equal(back.shapes, [[1.0, 1.0], [2.0, 0.0], [3.0, -1.0]])


def test_frf_sets_are_kept_and_other_sets_skipped(tmp_path):
    dm = DofMap(((1, "ux"), (2, "ux")))
    freq = np.linspace(0.0, 100.0, 11)
    frf = pyuff.prepare_58(
        func_type=4, rsp_node=2, rsp_dir=1, ref_node=1, ref_dir=1, data=(1 + 1j) * freq,
        x=freq, id1="FRF", rsp_ent_name="NONE", ref_ent_name="NONE", abscissa_spacing=1,
        abscissa_spec_data_type=18, ordinate_spec_data_type=12, orddenom_spec_data_type=13)
    static = _dataset55([1, 2], [[1.0, 2.0], [0, 0], [0, 0]], 5.0, 1)
    static["analysis_type"] = 5  # a frequency-response ODS, not a mode
    static["freq_step_n"] = 1
    sets = [frf, static, _dataset55([1, 2], [[1.0, 2.0], [0, 0], [0, 0]], 7.0, 1)]
    path = _write(tmp_path / "f.uff", sets)
    back = read_uff_modes(path, dm)
    assert back.n_modes == 1 and back.frequencies_hz[0] == 7.0
    assert len(back.meta["frf"]) == 1 and back.meta["frf"][0]["rsp_node"] == 2
    np.testing.assert_allclose(back.meta["frf"][0]["data"], (1 + 1j) * freq)
    assert "2:55(analysis type 5)" in back.meta["skipped_sets"]
    assert "frf" not in read_uff_modes(path, dm, read_frf=False).meta


def test_pyuff_warnings_are_recorded_not_raised(tmp_path, truss, monkeypatch):
    pm, test = truss
    path = tmp_path / "t.uff"
    write_uff_modes(path, test, pm.dofs)
    read = uff_method_name(pyuff, "read_datasets")
    original = getattr(pyuff.UFF, read)

    def noisy(self, *args, **kwargs):
        warnings.warn("pyuff internals", FutureWarning, stacklevel=1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(pyuff.UFF, read, noisy)
    back = read_uff_modes(path, pm.dofs)  # pytest turns escaping warnings into errors
    assert back.meta["uff_warnings"][0] == "FutureWarning: pyuff internals"


def test_pyuff_warnings_when_writing_are_returned(tmp_path, truss, monkeypatch):
    pm, test = truss
    assert write_uff_modes(tmp_path / "a.uff", test, pm.dofs) == []
    original = pyuff.prepare_55

    def noisy(**kwargs):
        warnings.warn("text truncated", UserWarning, stacklevel=1)
        return original(**kwargs)

    monkeypatch.setattr(pyuff, "prepare_55", noisy)
    notes = write_uff_modes(tmp_path / "b.uff", test, pm.dofs)
    assert notes == ["UserWarning: text truncated"] * test.n_modes
    assert read_uff_modes(tmp_path / "b.uff", pm.dofs).n_modes == test.n_modes


# ------------------------------------------------------------ data set 2414
def test_2414_round_trip_to_uff_precision(tmp_path, ladder):
    # Data set 2414 (analysis data at nodes, normal modes), as NX/Simcenter write them:
    # written by write_uff_modes(dataset=2414) and read back to the frequencies and the
    # shapes at six significant digits, like data set 55.
    model, pm, test = ladder
    path = tmp_path / "ladder_2414.unv"
    write_uff_modes(path, test, pm.dofs, node_coords=model.nodes, dataset=2414)
    assert " 2414" in path.read_text() and "    55\n" not in path.read_text()
    back = read_uff_modes(path, pm.dofs)
    np.testing.assert_array_equal(back.dofs, test.dofs)
    assert _max_rel(back.frequencies_hz, test.frequencies_hz) <= UFF_RTOL
    assert _max_rel(back.shapes, test.shapes) <= UFF_RTOL
    assert back.meta["mode_numbers"] == list(range(1, 7))
    assert set(back.meta["nodes"]) == set(model.nodes)
    with pytest.raises(TestDataError, match="dataset=58"):
        write_uff_modes(tmp_path / "x.unv", test, pm.dofs, dataset=58)


def _hand_2414(nodes_values, freq, mode_n, ndv=3):
    """A 2414 normal mode written by hand after the I-DEAS layout (records 1-15)."""
    lines = ["    -1", "  2414", f"{mode_n:10d}", f"MODE {mode_n}", "         1",
             "hand-written", "NONE", "NONE", "NONE", "NONE",
             f"{1:10d}{2:10d}{3 if ndv == 6 else 2:10d}{8:10d}{2:10d}{ndv:10d}",
             f"{0:10d}{0:10d}{1:10d}{0:10d}{1:10d}{mode_n:10d}{0:10d}{0:10d}",
             f"{0:10d}{0:10d}",
             "  0.00000e+00  " + f"{freq:.5e}" + "  0.00000e+00  1.00000e+00  2.50000e-02"
             "  0.00000e+00",
             "  0.00000e+00  0.00000e+00  0.00000e+00  0.00000e+00  0.00000e+00  0.00000e+00"]
    for n, vals in nodes_values:
        lines.append(f"{n:10d}")
        lines.append("".join(f"{v:13.5e}" for v in vals))
    lines.append("    -1")
    return "\n".join(lines) + "\n"


def _three_node_dofs():
    return DofMap(tuple((n, lab) for n in (1, 2, 3) for lab in ("ux", "uy", "uz")))


def test_a_hand_written_2414_reads_its_frequency_mode_number_and_shape(tmp_path):
    shape = [(1, (0.1, -0.2, 0.3)), (2, (0.5, 0.0, -0.7)), (3, (1.0, 0.25, 0.0))]
    path = tmp_path / "hand.unv"
    path.write_text(_hand_2414(shape, 12.345, 3) + _hand_2414(shape[::-1], 45.678, 4))
    back = read_uff_modes(path, _three_node_dofs())
    np.testing.assert_allclose(back.frequencies_hz, [12.345, 45.678], rtol=1e-15)
    assert back.meta["mode_numbers"] == [3, 4]
    assert back.meta["damping"] == [0.025, 0.025] and back.meta["modal_mass"] == [1.0, 1.0]
    dofs = _three_node_dofs()
    got = {dofs.pair(k): v for k, v in zip(back.dofs, back.shapes[:, 0])}
    for n, vals in shape:
        for lab, v in zip(("ux", "uy", "uz"), vals):
            assert got.get((n, lab), 0.0) == v


def test_local_displacement_systems_are_refused_in_one_line(tmp_path, truss):
    # A 2411 node whose displacement coordinate system is local (a TestLab file with
    # 90-degree rotated systems): its values are not global components; refused, never
    # read as if global.
    pm, test = truss
    path = tmp_path / "local.uff"
    write_uff_modes(path, test, pm.dofs)
    nodes = sorted({pm.dofs.pair(k)[0] for k in test.dofs})
    cs = np.zeros(len(nodes), dtype=int)
    cs[1] = 7
    local = pyuff.prepare_2411(node_nums=np.array(nodes), def_cs=np.zeros_like(cs),
                               disp_cs=cs, color=np.zeros_like(cs),
                               x=np.zeros(len(nodes)), y=np.zeros(len(nodes)),
                               z=np.zeros(len(nodes)))
    write_sets(pyuff.UFF(str(path)), [local], mode="add")
    with pytest.raises(TestDataError) as info:
        read_uff_modes(path, pm.dofs)
    text = str(info.value)
    assert "\n" not in text and "local.uff" in text
    assert f"test node {nodes[1]} has its displacements in local coordinate system 7" in text


def test_free_text_between_data_sets_is_skipped_as_pyuff_does(tmp_path, truss):
    pm, test = truss
    path = tmp_path / "simufact.uff"
    write_uff_modes(path, test, pm.dofs)
    text = path.read_text()
    first_end = text.index("    -1\n", text.index("    -1\n") + 1) + len("    -1\n")
    path.write_text(text[:first_end] + "Simufact free text\n  between data sets\n"
                    + text[first_end:])
    back = read_uff_modes(path, pm.dofs)
    plain = tmp_path / "plain.uff"
    plain.write_text(text)
    np.testing.assert_array_equal(back.shapes, read_uff_modes(plain, pm.dofs).shapes)
    np.testing.assert_array_equal(back.frequencies_hz, read_uff_modes(plain, pm.dofs)
                                  .frequencies_hz)
    assert back.meta["text_between"] == [text[:first_end].count("\n") + 1]


def test_a_rotated_data_set_18_system_is_transformed_like_a_hand_rotation(tmp_path):
    # Node 2 measures in system 5 of a data set 18: origin 0, +x point (0, 1, 0), +xz point
    # (0, 0, 1), so e_x = global y, e_z = global z, e_y = e_z x e_x = -global x (a 90-degree
    # turn about z).  Local values (a, b, c) are the global (-b, a, c): write the global
    # shape turned by hand into node 2's system and read back the global shape.
    glob = {1: (0.1, -0.2, 0.3), 2: (0.5, 0.25, -0.7), 3: (1.0, 0.4, 0.2)}
    written = {n: ((v[1], -v[0], v[2]) if n == 2 else v) for n, v in glob.items()}
    r = np.array([written[n] for n in (1, 2, 3)]).T
    cs = pyuff.prepare_18(cs_num=[5], cs_type=[0], ref_cs_num=[0], color=[8], method=[1],
                          cs_name=["turned"], ref_o=np.zeros((1, 3)),
                          x_point=np.array([[0.0, 1.0, 0.0]]),
                          xz_point=np.array([[0.0, 0.0, 1.0]]))
    nodes = pyuff.prepare_2411(node_nums=np.array([1, 2, 3]), def_cs=np.zeros(3, int),
                               disp_cs=np.array([0, 5, 0]), color=np.zeros(3, int),
                               x=np.zeros(3), y=np.zeros(3), z=np.zeros(3))
    path = _write(tmp_path / "turned.uff", [cs, nodes, _dataset55([1, 2, 3], r, 10.0, 1)])
    back = read_uff_modes(path, _three_node_dofs())
    dofs = _three_node_dofs()
    got = {dofs.pair(k): v for k, v in zip(back.dofs, back.shapes[:, 0])}
    for n, vals in glob.items():
        for lab, v in zip(("ux", "uy", "uz"), vals):
            assert got[(n, lab)] == pytest.approx(v, rel=1e-12, abs=1e-15)
    assert back.meta["rotated_to_global"] == [2]
