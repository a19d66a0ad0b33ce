"""bayesupdate.io.outputs.write_json: one JSON document, its folder created."""

from __future__ import annotations

import json

from bayesupdate.io.outputs import write_json


def test_write_json_creates_the_folder_and_round_trips(tmp_path):
    target = tmp_path / "results" / "deeper" / "doc.json"
    doc = {"rows": [{"a": 1, "b": [1.5, None]}], "name": "x"}
    assert write_json(target, doc) == target
    assert json.loads(target.read_text()) == doc
    assert target.read_text() == json.dumps(doc, indent=1)
    write_json(str(target), [1, 2], indent=2)  # replaced; a str path is taken too
    assert target.read_text() == json.dumps([1, 2], indent=2)
