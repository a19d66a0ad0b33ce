"""The matrix-case test.json format: round trip, layout, one clear error per problem."""

import json
import os
import stat

import numpy as np
import pytest

from bayesupdate.io.jsonio import read_test_json, write_test_json
from bayesupdate.measured import TestDataError, TestModes

GOOD = {
    "dofs": [0, 3, 7],
    "frequencies_hz": [1.5, 4.25],
    "shapes": [[1.0, 0.5, -0.25], [0.0, 1.0, 2.0]],
}


def _write(tmp_path, content, name="test.json"):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def _with(**changes):
    data = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    return data


def test_read_layout(tmp_path):
    t = read_test_json(_write(tmp_path, GOOD))
    np.testing.assert_array_equal(t.dofs, [0, 3, 7])
    np.testing.assert_array_equal(t.frequencies_hz, [1.5, 4.25])
    # JSON lists modes; TestModes.shapes is (n_meas, n_modes).
    assert t.shapes.shape == (3, 2)
    np.testing.assert_array_equal(t.shapes[:, 0], GOOD["shapes"][0])
    np.testing.assert_array_equal(t.shapes[:, 1], GOOD["shapes"][1])
    assert t.perfect and t.labels == ("1", "2") and t.meta == {}


def test_round_trip_full(tmp_path, rng):
    test = TestModes(
        frequencies_hz=np.sort(rng.uniform(1, 100, 4)),  # ascending: no order warning
        shapes=rng.standard_normal((5, 4)),
        dofs=np.array([9, 2, 4, 11, 0]),
        sigma_omega=0.3376,
        expected_mac=0.999,
        labels=("B1", "B2", "T1", "L1"),
        meta={"truth": {"E1": 0.6, "E2": 1.4}, "frequencies_hz_estimator2": rng.uniform(1, 100, 4),
              "shapes_true": np.zeros((5, 4))},
    )
    path = tmp_path / "test.json"
    write_test_json(path, test)
    back = read_test_json(path)
    np.testing.assert_array_equal(back.frequencies_hz, test.frequencies_hz)  # bit for bit
    np.testing.assert_array_equal(back.shapes, test.shapes)
    np.testing.assert_array_equal(back.dofs, test.dofs)
    assert back.sigma_omega == test.sigma_omega and back.expected_mac == test.expected_mac
    assert back.labels == test.labels
    assert back.meta["truth"] == {"E1": 0.6, "E2": 1.4}
    np.testing.assert_array_equal(back.meta["frequencies_hz_estimator2"],
                                  test.meta["frequencies_hz_estimator2"])
    assert "shapes_true" not in back.meta  # not part of the format
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o644


def test_round_trip_minimal_writes_only_required_keys(tmp_path):
    path = tmp_path / "out.json"
    write_test_json(path, read_test_json(_write(tmp_path, GOOD)))
    assert json.loads(path.read_text()) == GOOD


def test_labels_and_estimator2_are_allowed(tmp_path):
    data = _with(labels=["a", "b"], frequencies_hz_estimator2=[1.49, 4.3], sigma_omega=0.1,
                 expected_mac=0.99, truth={"k": 2})
    t = read_test_json(_write(tmp_path, data))
    assert t.labels == ("a", "b") and t.sigma_omega == 0.1 and t.expected_mac == 0.99
    assert t.meta["truth"] == {"k": 2.0}
    np.testing.assert_array_equal(t.meta["frequencies_hz_estimator2"], [1.49, 4.3])


BAD_CASES = {
    "invalid JSON": ('{"dofs": [0, 1],}', "invalid JSON at line 1"),
    "top level": ("[1, 2]", "top level must be a JSON object"),
    "missing key": (_with(shapes=None), "missing required key 'shapes'"),
    "unknown key": (_with(units="mm"), "unknown key 'units'"),
    "duplicate key": ('{"dofs": [0], "dofs": [1]}', "key 'dofs' appears twice"),
    "shape length": (_with(shapes=[[1.0, 0.5, -0.25], [0.0, 1.0]]),
                     "shapes[1] has 2 values but 'dofs' lists 3 DOFs"),
    "mode count": (_with(shapes=[[1.0, 0.5, -0.25]]), "'shapes' has 1 modes but"),
    "NaN frequency": ('{"dofs": [0], "frequencies_hz": [1.0, NaN], "shapes": [[1], [2]]}',
                      "frequencies_hz[1] is nan (NaN and Infinity are not allowed)"),
    "NaN shape": ('{"dofs": [0, 1], "frequencies_hz": [1.0], "shapes": [[1, NaN]]}',
                  "shapes[0][1] is nan"),
    "Infinity": ('{"dofs": [0], "frequencies_hz": [Infinity], "shapes": [[1]]}',
                 "frequencies_hz[0] is inf"),
    "negative frequency": (_with(frequencies_hz=[1.5, -4.25]),
                           "frequencies_hz[1] = -4.25 is not positive"),
    "zero frequency": (_with(frequencies_hz=[0, 4.25]), "frequencies_hz[0] = 0.0 is not positive"),
    "string frequency": (_with(frequencies_hz=["1.5", 4.25]),
                         "frequencies_hz[0] = '1.5' is not a number"),
    "duplicate DOF": (_with(dofs=[0, 3, 0]), "duplicate DOF 0 (dofs[0] and dofs[2])"),
    "negative DOF": (_with(dofs=[0, -3, 7]), "dofs[1] = -3 is negative"),
    "float DOF": (_with(dofs=[0, 3.5, 7]), "dofs[1] = 3.5 is not an integer"),
    "bool DOF": (_with(dofs=[0, True, 7]), "dofs[1] = True is not an integer"),
    "duplicate mode": (_with(frequencies_hz=[1.5, 1.5], shapes=[[1, 2, 3], [1, 2, 3]]),
                       "duplicate mode: modes 0 and 1 have the same frequency and shape"),
    "zero shape": (_with(shapes=[[0, 0, 0], [0.0, 1.0, 2.0]]), "shapes[0] is all zeros"),
    "expected_mac": (_with(expected_mac=1.2), "'expected_mac' = 1.2 must lie in (0, 1]"),
    "sigma_omega": (_with(sigma_omega=-0.1), "'sigma_omega' = -0.1 is negative"),
    "truth value": (_with(truth={"k": "big"}), "truth['k'] = 'big' is not a number"),
    "labels count": (_with(labels=["a"]), "'labels' has 1 entries but there are 2 modes"),
    "estimator2 count": (_with(frequencies_hz_estimator2=[1.0]),
                         "'frequencies_hz_estimator2' has 1 entries"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_malformed_file_gives_one_clear_error(tmp_path, case):
    content, expected = BAD_CASES[case]
    path = _write(tmp_path, content)
    with pytest.raises(TestDataError) as info:
        read_test_json(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ")
    assert expected in msg
    assert "\n" not in msg


def test_missing_file(tmp_path):
    path = tmp_path / "nope.json"
    with pytest.raises(TestDataError, match="nope.json: file not found"):
        read_test_json(path)


def _listing(directory):
    return sorted(p.name for p in directory.iterdir())


def test_write_failure_leaves_the_old_file_intact(tmp_path, monkeypatch):
    path = _write(tmp_path, GOOD)
    before = path.read_text()
    good = read_test_json(path)
    bad = TestModes(good.frequencies_hz, good.shapes, good.dofs, meta={"truth": {"k": np.nan}})
    with pytest.raises(TestDataError, match="truth\\['k'\\] is not finite"):
        write_test_json(path, bad)
    assert path.read_text() == before and _listing(tmp_path) == ["test.json"]

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(TestDataError, match="cannot write the file"):
        write_test_json(path, good.with_noise(0.1, 0.99))
    assert path.read_text() == before and _listing(tmp_path) == ["test.json"]


def test_write_keeps_permissions_of_an_existing_file(tmp_path):
    path = _write(tmp_path, GOOD)
    os.chmod(path, 0o600)
    write_test_json(path, read_test_json(path).with_noise(0.2, None))
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert read_test_json(path).sigma_omega == 0.2


def test_write_into_missing_directory(tmp_path):
    t = read_test_json(_write(tmp_path, GOOD))
    with pytest.raises(TestDataError, match="does not exist"):
        write_test_json(tmp_path / "no" / "test.json", t)
