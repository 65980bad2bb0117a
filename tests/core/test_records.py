"""JSON record files: finite numbers only, refused by key path before anything is written; null for what was not
measured; a truncated file named when read."""

from __future__ import annotations

import json
import math

import pytest

from vkt_core.records import read_record, read_rows, write_record


def test_a_nan_is_refused_naming_its_key_path_and_the_old_record_is_left_as_it_was(tmp_path):
    path = tmp_path / "held_out.json"
    write_record(path, {"replicates": []})
    record = {"replicates": [{"episodes": [{"chain_emd": [1.5, math.nan]}]}]}
    message = r"held_out\.json: replicates\[0\]\.episodes\[0\]\.chain_emd\[1\] is nan, not a finite number"
    with pytest.raises(ValueError, match=message):
        write_record(path, record)
    assert json.loads(path.read_text()) == {"replicates": []}  # not half-written, not replaced
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left


def test_infinity_in_rows_is_refused_and_nothing_is_written(tmp_path):
    with pytest.raises(ValueError, match=r"metrics\.json: \[1\]\.grad_norm is inf"):
        write_record(tmp_path / "metrics.json", [{"step": 1, "grad_norm": 1.0}, {"step": 2, "grad_norm": math.inf}])
    assert list(tmp_path.iterdir()) == []


def test_null_is_how_a_record_says_not_measured(tmp_path):
    path = write_record(
        tmp_path / "sub" / "metrics.json", [{"step": 5, "validation/chain_emd/aloha": None}], indent=None
    )
    assert path.read_text() == '[{"step": 5, "validation/chain_emd/aloha": null}]'
    assert read_rows(path) == [{"step": 5, "validation/chain_emd/aloha": None}]


def test_finite_records_keep_the_indentation_asked_for(tmp_path):
    record = {"dataset": "toy", "l1": {"vkt": 0.25}}
    assert write_record(tmp_path / "a.json", record).read_text() == json.dumps(record, indent=2)
    assert write_record(tmp_path / "b.json", record, indent=1).read_text() == json.dumps(record, indent=1)
    assert write_record(tmp_path / "c.json", record, indent=None).read_text() == json.dumps(record)


def test_a_truncated_record_is_named_with_what_to_do(tmp_path):
    path = tmp_path / "repeat_0.json"
    path.write_text('{"policy": "bct_general-aloha", "val')
    with pytest.raises(ValueError, match=r"repeat_0\.json: not a valid JSON record \(.*\); delete it to have it"):
        read_record(path)
    with pytest.raises(ValueError, match=r"repeat_0\.json: not a valid JSON record"):
        read_rows(path)


def test_a_record_of_the_wrong_shape_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text("[]")
    with pytest.raises(ValueError, match=r"metrics\.json: expected a JSON object \(a record\), got list"):
        read_record(path)
    path.write_text("{}")
    with pytest.raises(ValueError, match=r"metrics\.json: expected a JSON array \(rows\), got dict"):
        read_rows(path)
