"""The own bulk data reader: parser units, one-line errors, and a cross-check against pyNastran.

The parser tests need nothing but bayesupdate.  The cross-check (card by card
and model by model: the same entries, identical K and M sparsity, K and M
values and frequencies to 1e-10 relative) needs pyNastran 1.4 and is skipped
where it does not install (numpy 2).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import stat
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from bayesupdate.errors import InputError
from bayesupdate.io.nastran import (
    LADDER_BDF_PARAMETERS,
    ladder_bdf_path,
    read_bdf_model,
    write_model_bdf,
    write_updated_bdf,
)
from bayesupdate.io.nastran.bulk import parse_real
from bayesupdate.io.nastran.cards import CardReader
from bayesupdate.io.nastran.cardwriter import card_lines, format_real
from bayesupdate.io.nastran.read import load_bdf
from bayesupdate.modal import solve_modes

E, NU, RHO = 2.0e5, 0.3, 7.85e-9
HEAD = "SOL 103\nCEND\nSPC = 1\nMETHOD = 1\nBEGIN BULK\n"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def small(*fields) -> str:
    """A small-field line: each field in 8 columns."""
    return "".join(f"{f:<8}" for f in fields).rstrip()


def large(name, *fields) -> list[str]:
    """A large-field card: NAME* then four 16-column fields a line, '*' continuations."""
    out, fields = [], list(fields)
    for k in range(0, len(fields), 4):
        head = f"{name}*" if k == 0 else "*"
        out.append(f"{head:<8}" + "".join(f"{f:>16}" for f in fields[k:k + 4]))
    return out


# ---------------------------------------------------------------- parser units
@pytest.mark.parametrize("text, value", [
    ("1.", 1.0), ("7.", 7.0), (".5", 0.5), ("-.5", -0.5), ("1.-3", 1e-3), ("2.5+4", 2.5e4),
    (".5D0", 0.5), ("1.5d-2", 0.015), ("1.E5", 1e5), ("1e5", 1e5), ("-2.5E+03", -2500.0),
    ("+3.", 3.0), ("1.23-10", 1.23e-10),
])
def test_nastran_real_formats(text, value):
    assert parse_real(text) == value


@pytest.mark.parametrize("text", ["1", "-12", "abc", "1+5", "1.2.3", "", "1.-", "E5"])
def test_not_a_nastran_real(text):
    assert parse_real(text) is None


def _beam_deck(bulk: list[str]) -> str:
    return "\n".join([HEAD.rstrip(), *bulk, f"MAT1,1,{E},,{NU},{RHO}", "ENDDATA"]) + "\n"


def test_free_small_and_large_field_give_the_same_model(tmp_path):
    free = ["GRID,1,,0.,0.,0.", "GRID,2,,100.,0.,0.", "CBEAM,1,10,1,2,0.,0.,1.",
            "PBEAM,10,1,10.,20.,30.,,40.", "+,,,,,,,,", "+,0.,0.", "SPC1,1,123456,1"]
    fixed = [small("GRID", 1, "", "0.", "0.", "0."), small("GRID", 2, "", "100.", "0.", "0."),
             small("CBEAM", 1, 10, 1, 2, "0.", "0.", "1.", "", "+B1"),
             small("PBEAM", 10, 1, "10.", "20.", "30.", "", "40.", "", "+P1"),
             small("+P1", "", "", "", "", "", "", "", "", "+P2"), small("+P2", "0.", "0."),
             small("SPC1", 1, 123456, 1)]
    big = [*large("GRID", 1, "", "0.", "0."), "*       0.", *large("GRID", 2, "", "100.", "0."),
           "*       0.", *large("CBEAM", 1, 10, 1, 2, "0.", "0.", "1."),
           *large("PBEAM", 10, 1, "1.+1", "2.+1", "30.", "", ".4+2"), "*", "*",
           *large("", "0.", "0.")[0:1]]
    big[-1] = "*" + big[-1][1:]
    big.append("SPC1,1,123456,1")
    mixed = [*large("GRID", 1, "", "0.", "0."), "*       0.", "GRID,2,,100.,0.,0.",
             "CBEAM,1,10,1,2,0.,0.,1.", small("PBEAM", 10, 1, "10.", "20.", "30.", "", "40."),
             "        ", ",,,,,,,,", "        0.      0.", "SPC1,1,123456,1"]
    models = []
    for k, bulk in enumerate((free, fixed, big, mixed)):
        pm = read_bdf_model(write(tmp_path / f"f{k}.bdf", _beam_deck(bulk))).assemble()
        models.append((pm.stiffness(dense=True), pm.mass(dense=True)))
    for K, M in models[1:]:
        assert np.array_equal(K, models[0][0]) and np.array_equal(M, models[0][1])


def test_tabs_comments_and_blank_continuation(tmp_path):
    text = ("$ a comment line\nSOL 103 $ executive\nCEND\n$ case control comment\nSPC = 1\n"
            "BEGIN BULK\nGRID\t1\t\t0.\t0.\t0. $ trailing comment\nGRID,2,,1.,0.,0.\n"
            "CROD,1,5,1,2\n$ between cards\nPROD,5,1,2.\nMAT1,1,100.,,.3,1.\n"
            "SPC1\t1\t123456\t1\nENDDATA\nGRID,99,,junk after ENDDATA\n")
    pm = read_bdf_model(write(tmp_path / "tabs.bdf", text)).assemble()
    assert pm.dofs.free == ((2, "ux"),)
    assert pm.stiffness(dense=True)[0, 0] == pytest.approx(200.0, rel=1e-15)


def test_include_relative_quoted_over_lines_and_nested(tmp_path):
    (tmp_path / "sub" / "deeper").mkdir(parents=True)
    write(tmp_path / "sub" / "deeper" / "mat.inc", "MAT1,1,100.,,.3,1.\n")
    write(tmp_path / "sub" / "grids.bdf", "GRID,1,,0.,0.,0.\nGRID,2,,1.,0.,0.\n"
          "INCLUDE 'deeper/mat.inc'\n")
    main = write(tmp_path / "main.bdf", HEAD + "INCLUDE 'sub/\n  grids.bdf'\nCROD,1,5,1,2\n"
                 "include sub/deeper/../deeper/mat2.inc\nSPC1,1,123456,1\nENDDATA\n")
    write(tmp_path / "sub" / "deeper" / "mat2.inc", "PROD,5,1,2.\n")
    pm = read_bdf_model(main).assemble()
    assert pm.stiffness(dense=True)[0, 0] == pytest.approx(200.0, rel=1e-15)
    write(tmp_path / "main.bdf", HEAD + "INCLUDE 'nowhere.bdf'\nENDDATA\n")
    with pytest.raises(InputError, match=r"main.bdf line 6: INCLUDE 'nowhere.bdf': no such"):
        read_bdf_model(main)


def _error(tmp_path, text: str, name: str = "bad.bdf") -> str:
    with pytest.raises(InputError) as info:
        read_bdf_model(write(tmp_path / name, text))
    message = str(info.value)
    assert "\n" not in message and name in message and "Traceback" not in message
    return message


def test_errors_name_file_line_and_card(tmp_path):
    grids = "GRID,1,,0.,0.,0.\nGRID,2,,1.,0.,0.\n"
    rest = "CROD,1,5,1,2\nPROD,5,1,2.\nMAT1,1,100.,,.3,1.\nENDDATA\n"
    text = _error(tmp_path, grids + "GRID,2,,2.,0.,0.\n" + rest)
    assert "bad.bdf line 3: duplicate GRID 2: GRID 2 is already defined at line 2" in text
    # an identical repeat is harmless (NASTRAN and pyNastran accept it)
    read_bdf_model(write(tmp_path / "same.bdf", grids + "GRID,2,,1.,0.,0.\n" + rest))
    text = _error(tmp_path, grids + "CROD,1,5,1,2\nPROD,5,1,2.\nMAT1,1,100.,,.3,1.\nCB")
    assert "line 6: the last card 'CB' is not a known card" in text and "cut short" in text
    text = _error(tmp_path, grids + "MAT1,1,100.,,.3,1.\nPROD,5,1,2.\nCROD,1,5,1")
    assert "line 5: CROD 1: field 5 (G2) is blank" in text and "without ENDDATA" in text
    text = _error(tmp_path, grids + rest.replace("PROD,5,1,2.", "PROD,5,1,2.x"))
    assert "line 4: PROD 5: field 4 (A) = '2.x' is not a real number" in text
    text = _error(tmp_path, grids + rest.replace("PROD,5,1,2.", "PROD,5,1,2"))
    assert "PROD 5: field 4 (A) = '2' is not a real number (an integer needs a decimal" in text
    text = _error(tmp_path, grids + rest.replace("PROD,5", "PROD,6"))
    assert "line 3: CROD 1 refers to property 5 (PROD), which is not in the bulk data" in text
    text = _error(tmp_path, grids + rest.replace("MAT1,1", "MAT1,2"))
    assert "line 4: PROD 5 refers to material 1, which is not in the bulk data" in text
    text = _error(tmp_path, HEAD + "GRID,1,7,0.,0.,0.\nCONM2,1,1,,1.\nENDDATA\n")
    assert "line 6: GRID 1 refers to coordinate system CP = 7" in text
    text = _error(tmp_path, HEAD + "SOL 103\n")
    assert "line 6" in text


def test_a_written_deck_has_the_ordinary_file_mode(tmp_path):
    umask = os.umask(0o022)
    try:
        out = write_updated_bdf(ladder_bdf_path(), tmp_path / "u.bdf",
                                {n: 1.0 for n, *_ in LADDER_BDF_PARAMETERS},
                                LADDER_BDF_PARAMETERS)
        model = write_model_bdf(read_bdf_model(ladder_bdf_path()), tmp_path / "m.bdf")
    finally:
        os.umask(umask)
    for path in (out, model):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_updated_copy_keeps_the_deck_and_each_cards_format(tmp_path):
    src = write(tmp_path / "src.bdf", HEAD + "$ my comment\n"
                "GRID,1,,0.,0.,0.\nGRID,2,,100.,0.,0.\n"
                + small("CBEAM", 1, 10, 1, 2, "0.", "0.", "1.") + "\n"
                + small("PBEAM", 10, 1, "10.", "20.", "30.", "", "40.") + "\n"
                + "+\n" + small("+", "0.", "0.") + "\n"
                + "\n".join(large("MAT1", 1, "2.+5", "", ".3", "7.85-9")) + "\n"
                + "SPC1,1,123456,1\nPARAM,COUPMASS,1\nENDDATA\n")
    specs = [("I1", "PBEAM", 10, "I1"), ("E", "MAT1", 1, "E"), ("J", "PBEAM", 10, "J")]
    p = {"I1": 0.5, "E": 1.1, "J": 1 / 3}
    out = write_updated_bdf(src, tmp_path / "out.bdf", p, specs)
    lines = out.read_text().splitlines()
    assert lines[0].startswith("$ bayesupdate: updated copy of src.bdf")
    assert "$ my comment" in lines and "SPC1,1,123456,1" in lines
    # I1 = 10 fits its 8 columns, J = 40/3 does not: the PBEAM is rewritten in large field
    assert any(line.startswith("PBEAM*") for line in lines)
    mat = [line for line in lines if line.startswith("MAT1*")]
    assert mat and "2.2+5" in mat[0]  # large field stays large, E * 1.1
    model = read_bdf_model(src, parameters=specs).assemble()
    updated = read_bdf_model(out).assemble()
    q = [p[name] for name in model.names]
    rel = np.abs(updated.stiffness(dense=True) - model.stiffness(q, dense=True)).max()
    assert rel <= 1e-14 * np.abs(model.stiffness(q, dense=True)).max()
    free = write(tmp_path / "free.bdf", src.read_text().replace(
        "\n".join(large("MAT1", 1, "2.+5", "", ".3", "7.85-9")), "MAT1,1,2.+5,,.3,7.85-9"))
    out = write_updated_bdf(free, tmp_path / "out2.bdf", {"E": 1.5}, [("E", "MAT1", 1, "E")])
    assert "MAT1,1,300000.,,.3,7.85-9" in out.read_text().splitlines()


def test_card_writer_fits_the_field_and_round_trips():
    for value in (1 / 3, -2.0 / 7, 1e-300, 6.02214076e23, 100.0, -0.0, 123456789.0):
        for width in (8, 16):
            text = format_real(value, width)
            assert len(text) <= width and parse_real(text) is not None
            assert parse_real(text) == pytest.approx(value, rel=10.0 ** -(width - 7),
                                                     abs=1e-300)
    assert format_real(2.5e-7, 8) == "2.5-7" and format_real(0.5) == ".5"
    assert card_lines(["GRID", 1, None, 0.0, 1.5, 2.0]) == [
        "GRID           1              0.     1.5      2."]


# ------------------------------------------------------- the pyNastran cross-check
def pynastran_bdf(path: Path):
    """The deck as pyNastran 1.4 reads it (what bayesupdate read until issue 33)."""
    bdf_module = pytest.importorskip("pyNastran.bdf.bdf")
    from cpylog import SimpleLogger

    text = path.read_text()
    has_cend = re.search(r"^\s*CEND\b", text, re.I | re.M) is not None
    begin = re.search(r"^[ \t]*BEGIN[ \t]+BULK.*$", text, re.I | re.M)
    source: str | io.StringIO = str(path)
    if not has_cend and begin:
        source = io.StringIO(text[begin.end():].lstrip("\r\n"))
    bdf = bdf_module.BDF(log=SimpleLogger(level="critical",
                                          log_func=lambda *args: None))
    with contextlib.redirect_stdout(io.StringIO()):
        bdf.read_bdf(source, xref=False, punch=not has_cend, validate=True)
        bdf.cross_reference()
    return bdf


ATTRIBUTES = {
    "GRID": ("nid", "cp", "cd", "ps", "seid"),
    "CROD": ("eid", "pid", "nodes"), "CONROD": ("eid", "nodes", "mid", "A", "j", "nsm"),
    "CBAR": ("eid", "pid", "nodes", "g0", "x", "pa", "pb", "wa", "wb"),
    "CBEAM": ("eid", "pid", "nodes", "g0", "x", "pa", "pb", "wa", "wb", "sa", "sb"),
    "CELAS1": ("eid", "pid", "nodes", "c1", "c2"), "CELAS2": ("eid", "k", "nodes", "c1", "c2"),
    "CBUSH": ("eid", "pid", "nodes", "cid"),
    "CMASS1": ("eid", "pid", "nodes", "c1", "c2"), "CMASS2": ("eid", "mass", "nodes", "c1", "c2"),
    "CONM2": ("eid", "nid", "cid", "mass", "X", "I"),
    "RBE2": ("eid", "gn", "cm", "Gmi"),
    "RBE3": ("eid", "refgrid", "refc", "weights", "comps", "Gijs", "Gmi"),
    "PROD": ("pid", "mid", "A", "j", "nsm"),
    "PBAR": ("pid", "mid", "A", "i1", "i2", "j", "nsm", "k1", "k2", "i12"),
    "PBEAM": ("pid", "mid", "A", "i1", "i2", "i12", "j", "nsm", "k1", "k2", "s1", "s2", "nsia",
              "nsib", "cwa", "cwb", "m1a", "m2a", "m1b", "m2b", "n1a", "n2a", "n1b", "n2b"),
    "PBARL": ("pid", "mid", "group", "beam_type", "dim", "nsm"),
    "PBEAML": ("pid", "mid", "group", "beam_type", "dim", "nsm"),
    "PELAS": ("pid", "k", "ge"), "PMASS": ("pid", "mass"),
    "PBUSH": ("pid", "vars", "Ki", "mass"), "MAT1": ("mid", "e", "g", "nu", "rho"),
    "SPC": ("nodes", "components"), "SPC1": ("nodes", "components"), "SPCADD": ("sets",),
}
STORES = ("nodes", "elements", "masses", "rigid_elements", "properties", "materials")


def _plain(value):
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def compare_cards(own, ref) -> int:
    """Assert the same entries with the same fields; the number of entries compared."""
    n = 0
    for store in STORES:
        mine, theirs = getattr(own, store), getattr(ref, store)
        assert sorted(mine) == sorted(theirs), store
        for key, entry in mine.items():
            other = theirs[key]
            assert entry.type == other.type, (store, key)
            for attr in ATTRIBUTES[entry.type]:
                assert _plain(getattr(entry, attr)) == _plain(getattr(other, attr)), (
                    entry.type, key, attr, getattr(entry, attr), getattr(other, attr))
            if store == "nodes":
                assert np.array_equal(entry.get_position(), other.get_position()), key
            n += 1
    for store in ("spcs", "spcadds"):
        mine, theirs = getattr(own, store), getattr(ref, store)
        assert sorted(mine) == sorted(theirs), store
        for sid, cards in mine.items():
            assert len(cards) == len(theirs[sid])
            for a, b in zip(cards, theirs[sid]):
                for attr in ATTRIBUTES[a.type]:
                    assert _plain(getattr(a, attr)) == _plain(getattr(b, attr)), (a.type, attr)
                n += 1
    for cid, coord in own.coords.items():
        other = ref.Coord(cid)
        assert np.allclose(coord.beta(), other.beta(), rtol=0, atol=1e-15), cid
        assert np.allclose(coord.origin, other.origin, rtol=1e-15, atol=1e-12), cid
    assert {k: v.values[0] for k, v in own.params.items()} == {
        k: v.values[0] for k, v in ref.params.items()}
    return n


def _model(bdf, path: Path, shear: str):
    counts = Counter({k.upper(): v for k, v in bdf.card_count.items()})
    reader = CardReader(bdf, path, counts, shear)
    reader.build()
    return reader


def _rel(a, b) -> float:
    scale = np.abs(b).max()
    return float(np.abs(a - b).max() / scale) if scale else float(np.abs(a - b).max())


def compare_models(path: Path, shear: str = "timoshenko") -> dict[str, float]:
    """Cards, K, M and frequencies of a deck, own reader against pyNastran."""
    ref_bdf = pynastran_bdf(path)
    own_bdf, _, _ = load_bdf(path)
    n_cards = compare_cards(own_bdf, ref_bdf)
    own, ref = _model(own_bdf, path, shear), _model(ref_bdf, path, shear)
    assert own.notes == ref.notes and own.spc_sets == ref.spc_sets
    assert (own.wtmass, own.coupled) == (ref.wtmass, ref.coupled)
    a, b = own.model.assemble(), ref.model.assemble()
    assert a.dofs.free == b.dofs.free
    out = {"cards": n_cards}
    for what in ("stiffness", "mass"):
        x, y = getattr(a, what)().tocsr(), getattr(b, what)().tocsr()
        x.sort_indices()
        y.sort_indices()
        assert np.array_equal(x.indptr, y.indptr) and np.array_equal(x.indices, y.indices)
        out[what] = _rel(x.data, y.data)
        assert out[what] <= 1e-14, (what, out[what])
    K, M = a.stiffness(), a.mass()
    if np.any(M.diagonal() > 0):
        probe = solve_modes(K, M, 1)
        n = min(12, a.n_dof - probe.n_rigid - probe.n_massless)
        if n > 0:
            fa = solve_modes(K, M, n).frequencies_hz
            fb = solve_modes(b.stiffness(), b.mass(), n).frequencies_hz
            out["frequency"] = _rel(fa, fb)
            assert out["frequency"] <= 1e-10
    return out


def feature_deck(tmp_path: Path) -> Path:
    """One deck with every supported card and format: fixed, large, free, INCLUDE, THRU."""
    write(tmp_path / "props.inc", "\n".join([
        "PBARL,20,1,,BOX", ",30.,20.,2.,3.", "PBEAML,21,1,MSCBML0,I",
        ",40.,20.,25.,2.,3.,4.,0.,YES", ",1.,,,,,,,0.",
        "PBAR,22,1,50.,400.,300.,200.", ",,,,,,,,", ",.85,.75",
        "PELAS,30,1.+3,,,31,2.5+3", "PMASS,40,1.-3,41,2.-3",
        "PBUSH,50,K,1.+3,2.+3,3.+3,4.+5,5.+5,6.+5", ",,B,1.,1.", "PROD,60,1,12.,5.",
    ]) + "\n")
    bulk = [
        "GRDSET,,1,,,,,,", "CORD2R,1,,0.,0.,0.,0.,0.,1.", ",1.,0.,0.",
        "CORD2C,2,1,10.,0.,0.,10.,0.,1.", ",11.,0.,0.", "CORD2S,3,2,0.,0.,0.,0.,0.,1.",
        ",1.,0.,0.", "CORD1R,4,1,2,3", "CORD2R,5,,0.,0.,0.,0.,0.,1.", ",.8660254,.5,0.",
        *large("GRID", 1, 0, "0.", "0."), "*       0.",
        small("GRID", 2, 0, "100.", "0.", "0."),
        "GRID,3,0,100.,50.,0.", "GRID,4,,100.,90.,45.", "GRID,5,2,5.,30.,2.",
        "GRID,6,1,200.,0.,0.", "GRID,7,1,200.,0.,0.", "GRID,8,0,300.,0.,0.,,6",
        "BAROR,,20,,,0.,0.,1.", "CBAR,1,,1,2", "CBAR,2,22,2,3,1", "CBEAM,3,21,3,4,0.,0.,1.",
        "CROD,4,60,4,5", "CONROD,5,6,8,1,7.,3.", "CBAR,17,22,2,6,0.,0.,1.",
        "CELAS1,6,30,6,1,7,1", "CELAS2,7,5.,7,2", "CELAS1,8,31,8,3,,", "CBUSH,9,50,6,7,,,,5",
        "CMASS1,10,40,5,3", "CMASS2,11,1.-4,8,2",
        "CMASS1,12,41,6,1,7,1",
        "CONM2,13,4,,.01,1.,2.,3.", ",1.,,2.,,,3.", "RBE2,14,2,123456,20,21",
        "GRID,20,0,100.,5.,0.", "GRID,21,0,100.,-5.,0.", "GRID,22,3,10.,45.,30.",
        "RBE3,15,,22,123,1.,123,1,2", ",3,,2.,123,4", "CONM2,16,22,,.02",
        "MAT1,1,7.+4,,.33,2.7-9", "INCLUDE 'props.inc'", "PARAM,WTMASS,1.",
        "SPC,1,1,123,,8,456", "SPC1,2,12,20,THRU,21", "SPC1,2,456,5", "SPCADD,9,1,2",
        "PARAM,COUPMASS,1", "EIGRL,1,,,20",
    ]
    text = ("SOL 103\nCEND\nSUBCASE 1\nSPC = 9\nMETHOD = 1\nBEGIN BULK\n"
            + "\n".join(bulk) + "\nENDDATA\n")
    return write(tmp_path / "features.bdf", text)


def collected_decks(tmp_path: Path) -> list[tuple[Path, str]]:
    """The decks the NASTRAN tests read, written afresh, and the shipped ones."""
    from tests import cantilever, grillage
    from tests.discovery.test_discover_frames import write_grillage
    from tests.discovery.test_discover_portal import write_portal
    from tests.discovery.test_discover_signpost import write_signpost
    from tests.io import test_nastran as tn
    from tests.io import test_nastran_reference as tr

    decks = [(ladder_bdf_path(), "timoshenko"), (feature_deck(tmp_path), "timoshenko")]
    out = tmp_path / "decks"
    out.mkdir()
    for k, text in enumerate([cantilever.bdf_text(), cantilever.bdf_text(free=True),
                              grillage.bdf_text(), grillage.bdf_text(conm2=True)]):
        decks.append((write(out / f"text{k}.bdf", text), "timoshenko"))
    decks.append((write_grillage(out / "g.bdf", joint=(6, 7, 5, 3.0e6)), "timoshenko"))
    decks.append((write_grillage(out / "gs.bdf", spring=(1, 3, 60.0)), "timoshenko"))
    decks.append((write_portal(out / "portal.bdf", 1.0e8), "timoshenko"))
    decks.append((write_signpost(out / "sign.bdf", 2.0), "timoshenko"))
    for k, bulk in enumerate([tn.cantilever_bulk(), tn.cantilever_bulk(coupled=False),
                              tn.cantilever_bulk(k=""),
                              tn.cantilever_bulk(extra=f"CONM2,100,{tn.N + 1},,1.e-5\n"
                                                 "PARAM,WTMASS,0.25\n")]):
        decks.append((tn.deck(out, bulk, case="SPC = 1\n", name=f"tn{k}.bdf"), "timoshenko"))
    for k, (card, prop) in enumerate([("CBAR", tr.PBAR), ("CBEAM", tr.PBEAM_EB),
                                      ("CBAR", tr.PBAR + "\n,,,,,,,,\n,.8333333,.8333333")]):
        for coupled in (False, True):
            decks.append((tr.deck(out, tr.cantilever(card, 4, prop, coupled),
                                  f"tr{k}{coupled}.bdf"), "timoshenko"))
    decks.append((tr.deck(out, tr.stick_bulk(12), "stick.bdf"), "timoshenko"))
    for path in sorted(Path(tr.__file__).parents[1].rglob("*.bdf")):
        decks.append((path, "timoshenko"))
    return decks


def test_own_reader_reads_every_deck_as_pynastran(tmp_path):
    pytest.importorskip("pyNastran")
    figures = []
    for path, shear in collected_decks(tmp_path):
        figures.append(compare_models(path, shear))
    assert len(figures) >= 20
    assert max(f.get("frequency", 0.0) for f in figures) <= 1e-10
    assert sum(f["cards"] for f in figures) > 700


def test_feature_deck_model_is_what_pynastran_gives(tmp_path):
    pytest.importorskip("pyNastran")
    figures = compare_models(feature_deck(tmp_path))
    assert figures["cards"] >= 40
