"""Bad input: every malformed file gives one line naming the file and the problem.

Each case writes one malformed file (UFF, test.json, matrix case, TOML case,
bulk data), reads it, and checks that the error is an
:class:`~bayesupdate.errors.InputError` whose message is a single line that
names the offending file, says what is wrong, and that nothing was written.
Matrix cases are also run through ``bayesupdate update CASE --out OUT``:
exit status 2, one line on standard error, and no ``OUT``.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.cli import main
from bayesupdate.errors import InputError
from bayesupdate.fem.examples import example, measured_dofs
from bayesupdate.io.casefile import read_case_file
from bayesupdate.io.jsonio import read_test_json, write_test_json
from bayesupdate.io.matrixcase import read_matrix_case, write_matrix_case
from bayesupdate.io.uff import read_uff_modes, write_uff_modes
from bayesupdate.measured.synthetic import simulate


@pytest.fixture(scope="module")
def truss():
    pm = example("planar-truss").assemble()
    dofs = pm.dofs.indices(measured_dofs("planar-truss"))
    return pm, simulate(pm, dofs, 5, rng=5)[0]


@pytest.fixture(scope="module")
def building():
    pm = example("shear-building").assemble()
    dofs = pm.dofs.indices(measured_dofs("shear-building"))
    return pm, simulate(pm, dofs, 3, rng=6)[0]


# --------------------------------------------------------------------- helpers
def _uff_lines(tmp_path, truss) -> list[str]:
    pm, test = truss
    good = tmp_path / "good.uff"
    write_uff_modes(good, test, pm.dofs)
    lines = good.read_text().splitlines(keepends=True)
    good.unlink()
    return lines


def _block_ends(lines: list[str]) -> list[int]:
    """Line index of every closing delimiter."""
    tags = [i for i, line in enumerate(lines) if line.rstrip("\n") == "    -1"]
    return tags[1::2]


def _uff(tmp_path, truss, mutate) -> Path:
    lines = mutate(_uff_lines(tmp_path, truss))
    path = tmp_path / "bad.uff"
    path.write_text("".join(lines))
    return path


def _json(tmp_path, truss, **changes) -> Path:
    _, test = truss
    path = tmp_path / "test.json"
    write_test_json(path, test)
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))  # allow_nan: writes NaN as the bare word
    return path


def _matrix_case(tmp_path, building) -> Path:
    root = tmp_path / "case"
    write_matrix_case(root, *building)
    return root


def _replace(path: Path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, count))


def _case_file(tmp_path, truss, body: str, with_test: bool = True) -> Path:
    if with_test:
        write_test_json(tmp_path / "t.json", truss[1])
    path = tmp_path / "case.toml"
    path.write_text(body)
    return path


def _truss_dofs(truss):
    return truss[0].dofs


# ------------------------------------------------------------------ the cases
# Each entry: (builder(tmp_path, truss, building) -> (bad file, reader), pattern).
CASES = {}


def case(name, pattern):
    def register(builder):
        CASES[name] = (builder, pattern)
        return builder
    return register


@case("uff-truncated", r"truncated file: the data set starting at line \d+ has no closing")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, lambda ls: ls[:_block_ends(ls)[0] + 8])
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-without-55", r"no mode shapes: the file has no data set 55")
def _(tmp_path, truss, building):
    import pyuff

    from bayesupdate.io.uff_sets import uff_method_name

    path = tmp_path / "nodes.uff"
    write = getattr(pyuff.UFF(str(path)), uff_method_name(pyuff, "write_datasets"))
    write([pyuff.prepare_2411(
        node_nums=np.array([1, 2]), def_cs=np.zeros(2, int), disp_cs=np.zeros(2, int),
        color=np.zeros(2, int), x=np.array([0.0, 1.0]), y=np.zeros(2), z=np.zeros(2))],
        mode="overwrite")
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-empty", r"empty file")
def _(tmp_path, truss, building):
    path = tmp_path / "empty.uff"
    path.write_text("\n  \n")
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-not-a-universal-file", r"not a universal file")
def _(tmp_path, truss, building):
    path = tmp_path / "modes.uff"
    path.write_text("mode 1 55.8 Hz\n")
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-node-not-in-model", r"test node 999 direction ux: node 999 is not in the model")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, lambda ls: [
        "       999\n" if line == "         2\n" else line for line in ls])
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-constrained-dof", r"test node 2 direction ux: DOF ux of node 2 is constrained")
def _(tmp_path, truss, building):
    model = example("planar-truss")
    model.fix(2)
    dofs = model.assemble().dofs
    path = _uff(tmp_path, truss, lambda ls: ls)
    return path, lambda p: read_uff_modes(p, dofs)


def _frequency(value: str):
    def mutate(ls):
        i = 9  # record 8 of the first data set: frequency, modal mass, damping
        ls[i] = value + ls[i][13:]
        return ls
    return mutate


@case("uff-nan-frequency", r"data set 1 \(type 55, line 1\) \(mode 1\): frequency is nan")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, _frequency("          nan"))
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-negative-frequency", r"\(mode 1\): negative frequency -55\.8")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, _frequency(" -5.58297e+01"))
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-duplicate-mode", r"duplicate mode: mode number 1 of load case 1 appears twice "
                            r"\(data sets 1 and 6\)")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, lambda ls: ls + ls[:_block_ends(ls)[0] + 1])
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-malformed-values", r"data set 2 \(type 55, line \d+\) is malformed \(pyuff cannot "
                              r"parse it\)")
def _(tmp_path, truss, building):
    def mutate(ls):
        i = _block_ends(ls)[0] + 12  # the first values line of the second data set
        ls[i] = "  garbage" + ls[i][9:]
        return ls
    path = _uff(tmp_path, truss, mutate)
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


# pyuff 2.5 parses the truncated set and the reader counts its records; pyuff 2.8
# refuses it itself
@case("uff-shape-wrong-length", r"data set 1 .* is malformed(: 7 nodes but 6 complete value "
                                r"records \(truncated\?\)| \(pyuff cannot parse it\))")
def _(tmp_path, truss, building):
    path = _uff(tmp_path, truss, lambda ls: ls[:_block_ends(ls)[0] - 1] + ls[_block_ends(ls)[0]:])
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("uff-nan-shape", r"\(mode 1\): a shape value is NaN or infinite")
def _(tmp_path, truss, building):
    def mutate(ls):
        ls[11] = "          nan" + ls[11][13:]
        return ls
    path = _uff(tmp_path, truss, mutate)
    return path, lambda p: read_uff_modes(p, _truss_dofs(truss))


@case("json-nan-frequency", r"frequencies_hz\[1\] is nan \(NaN and Infinity are not allowed\)")
def _(tmp_path, truss, building):
    f = truss[1].frequencies_hz.tolist()
    f[1] = float("nan")
    return _json(tmp_path, truss, frequencies_hz=f), read_test_json


@case("json-negative-frequency", r"frequencies_hz\[0\] = -1\.5 is not positive")
def _(tmp_path, truss, building):
    f = truss[1].frequencies_hz.tolist()
    f[0] = -1.5
    return _json(tmp_path, truss, frequencies_hz=f), read_test_json


@case("json-shapes-wrong-length", r"shapes\[2\] has 6 values but 'dofs' lists 7 DOFs")
def _(tmp_path, truss, building):
    shapes = truss[1].shapes.T.tolist()
    shapes[2] = shapes[2][:6]
    return _json(tmp_path, truss, shapes=shapes), read_test_json


@case("json-duplicate-mode", r"duplicate mode: modes 0 and 1 have the same frequency and shape")
def _(tmp_path, truss, building):
    _, test = truss
    shapes = test.shapes.T.tolist()
    f = test.frequencies_hz.tolist()
    return _json(tmp_path, truss, shapes=[shapes[0]] + shapes,
                 frequencies_hz=[f[0]] + f), read_test_json


@case("matrix-K-not-symmetric", r"K\.mtx: matrix is not symmetric")
def _(tmp_path, truss, building):
    root = _matrix_case(tmp_path, building)
    _replace(root / "K.mtx", "symmetric", "general")
    text = (root / "K.mtx").read_text()
    (root / "K.mtx").write_text(text.replace("5 5 9\n", "5 5 10\n") + "1 5 1E7\n")
    return root / "K.mtx", lambda p: read_matrix_case(p.parent)


# One text replaced in one file of the matrix case: (name, pattern, file, old, new).
MATRIX_EDITS = [
    ("matrix-M-not-positive-definite", r"M\.mtx: matrix is not positive definite",
     "M.mtx", "\n3 3 2E5", "\n3 3 -2E5"),
    ("matrix-K-nan", r"K\.mtx: matrix contains NaN or inf", "K.mtx", "\n2 2 8E8", "\n2 2 nan"),
    ("matrix-malformed-parameters-csv", r"parameters\.csv:3: initial and prior_cov must be "
                                        r"numbers", "parameters.csv", "k2,1.0,", "k2,one,"),
]


def _matrix_edit_builder(name: str, old: str, new: str):
    def build(tmp_path, truss, building):
        root = _matrix_case(tmp_path, building)
        _replace(root / name, old, new)
        return root / name, lambda p: read_matrix_case(p.parent)
    return build


for _name, _pattern, _file, _old, _new in MATRIX_EDITS:
    case(_name, _pattern)(_matrix_edit_builder(_file, _old, _new))


@case("matrix-test-dof-out-of-range", r"test\.json: .*DOF index 7 is out of range for a model "
                                      r"of 5 DOFs")
def _(tmp_path, truss, building):
    root = _matrix_case(tmp_path, building)
    data = json.loads((root / "test.json").read_text())
    data["dofs"][-1] = 7
    (root / "test.json").write_text(json.dumps(data))
    return root / "test.json", lambda p: read_matrix_case(p.parent)


@case("matrix-parameter-without-derivatives", r"case: parameter 'k6' has neither dK_k6\.mtx "
                                              r"nor dM_k6\.mtx")
def _(tmp_path, truss, building):
    root = _matrix_case(tmp_path, building)
    with open(root / "parameters.csv", "a") as fh:
        fh.write("k6,1.0,\n")
    return root, read_matrix_case


@case("matrix-malformed-mtx", r"dK_k3\.mtx: not a readable Matrix Market file")
def _(tmp_path, truss, building):
    root = _matrix_case(tmp_path, building)
    (root / "dK_k3.mtx").write_text("%%MatrixMarket matrix coordinate real symmetric\n5 5 x\n")
    return root / "dK_k3.mtx", lambda p: read_matrix_case(p.parent)


# TOML case files: (name, pattern, the file's text, whether t.json is written beside it).
CASE_FILES = [
    ("case-unknown-key", r"unknown top-level key 'tset'",
     'example = "planar-truss"\ntset = "t.json"\n', True),
    ("case-parameter-naming-no-property", r"\[\[parameter\]\] 1 \('Ex'\): parameter 'Ex': none "
                                          r"of its elements has property 'I1'",
     'example = "planar-truss"\ntest = "t.json"\n[[parameter]]\nname = "Ex"\n'
     'property = "I1"\ngroup = "top"\n', True),
    ("case-missing-test-file", r"test = 'modes\.uff': file not found",
     'example = "planar-truss"\ntest = "modes.uff"\n', False),
    ("case-stage-unknown-parameter", r"\[\[stage\]\] 2 parameters: 'E3' is not a parameter of "
                                     r"the case \(it has E1, E2\)",
     'example = "planar-truss"\ntest = "t.json"\n[[stage]]\nparameters = ["E1"]\n'
     '[[stage]]\nparameters = ["E1", "E3"]\n', True),
    ("case-modes-out-of-range", r"modes: mode 6 is out of range \(the test has 5 modes",
     'example = "planar-truss"\ntest = "t.json"\nmodes = [1, 6]\n', True),
    ("case-unknown-solver-key", r"unknown \[solver\] key 'iterations'",
     'example = "planar-truss"\ntest = "t.json"\n[solver]\niterations = 5\n', True),
    ("case-invalid-toml", r"invalid TOML: .*line 2",
     'example = "planar-truss"\ntest = t.json\n', True),
]


def _case_file_builder(body: str, with_test: bool):
    def build(tmp_path, truss, building):
        return _case_file(tmp_path, truss, body, with_test=with_test), read_case_file
    return build


for _name, _pattern, _body, _with_test in CASE_FILES:
    case(_name, _pattern)(_case_file_builder(_body, _with_test))


@case("case-bad-uff-test", r"case\.toml: .*bad\.uff: truncated file")
def _(tmp_path, truss, building):
    uff = _uff(tmp_path, truss, lambda ls: ls[:_block_ends(ls)[0] + 8])
    body = f'example = "planar-truss"\ntest = "{uff.name}"\n'
    return _case_file(tmp_path, truss, body, with_test=False), read_case_file


# -------------------------------------------------------------------- the test
def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_there_are_at_least_twenty_cases():
    assert len(CASES) >= 20


@pytest.mark.parametrize("name", sorted(CASES))
def test_one_line_naming_the_file_and_the_problem(tmp_path, truss, building, name):
    builder, pattern = CASES[name]
    bad, reader = builder(tmp_path, truss, building)
    before = _listing(tmp_path)
    with pytest.raises(InputError) as info:
        reader(bad)
    text = str(info.value)
    assert "\n" not in text, text
    assert str(bad) in text, text
    assert re.search(pattern, text), text
    assert _listing(tmp_path) == before  # no partial output


MATRIX_CASES = sorted(n for n in CASES if n.startswith("matrix-"))


@pytest.mark.parametrize("name", MATRIX_CASES)
def test_cli_update_exits_2_with_one_line_and_no_output(tmp_path, truss, building, name, capsys):
    builder, pattern = CASES[name]
    bad, _ = builder(tmp_path, truss, building)
    root = tmp_path / "case"
    out = tmp_path / "out"
    assert main(["update", str(root), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    line = captured.err.rstrip("\n")
    assert "\n" not in line and line.startswith("bayesupdate update: error: ")
    assert str(bad) in line and re.search(pattern, line), line
    assert not out.exists()
    assert not any(p.name.startswith(".out") for p in tmp_path.iterdir())


def test_bulk_data_with_an_unsupported_card(tmp_path, truss):
    nastran = pytest.importorskip("bayesupdate.io.nastran")
    bdf = tmp_path / "solid.bdf"
    grids = "".join(f"GRID,{i},,{x}.,{y}.,{z}.\n" for i, (x, y, z) in enumerate(
        [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1),
         (0, 1, 1)], start=1))
    bdf.write_text(grids + "CHEXA,1,1,1,2,3,4,5,6,\n,7,8\nPSOLID,1,1\n"
                   "MAT1,1,2.1E5,,0.3,7.85E-9\n")
    with pytest.raises(InputError) as info:
        out = nastran.read_bdf_model(bdf)
        if hasattr(out, "assemble"):
            out.assemble()
    text = str(info.value)
    assert "\n" not in text and str(bdf) in text and "CHEXA" in text, text
    # ... and through a case file.
    write_test_json(tmp_path / "t.json", truss[1])
    path = tmp_path / "case.toml"
    path.write_text('model = "solid.bdf"\ntest = "t.json"\n[[parameter]]\nname = "E"\n'
                    'card = "MAT1"\nid = 1\nfield = "E"\n')
    with pytest.raises(InputError) as info:
        read_case_file(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and "CHEXA" in text, text


def test_the_suite_leaves_good_files_readable(tmp_path, truss, building):
    """The unmutated files read fine: the failures above come from the mutations."""
    pm, test = truss
    write_uff_modes(tmp_path / "good.uff", test, pm.dofs)
    assert read_uff_modes(tmp_path / "good.uff", pm.dofs).n_modes == 5
    root = _matrix_case(tmp_path, building)
    assert read_matrix_case(root).model.n_dof == 5
    shutil.rmtree(root)
