"""Every JSON record file is written by vkt_core.records.write_record. These writers used to write a NaN as the
literal `NaN` (not JSON: DVC's plots and other readers refuse it); now each refuses it, naming the key, and leaves
the file it would have replaced as it was. The finite case is written as before (same keys, same layout)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from vkt_core.evaluation import EvaluationRecord
from vkt_core.records import read_record, write_record
from vkt_data import ActionNormalisation
from vkt_pipeline.policies import write_policy


def test_action_normalisation_with_a_nan_std_is_refused_and_the_saved_one_kept(tmp_path):
    ActionNormalisation(mean=((0.0, 1.0),), std=((1.0, 2.0),)).save(tmp_path)
    saved = (tmp_path / "action_normalisation.json").read_text()
    assert saved == '{"mean": [[0.0, 1.0]], "std": [[1.0, 2.0]]}'  # one line, as before
    with pytest.raises(ValueError, match=r"action_normalisation\.json: std\[0\]\[1\] is nan"):
        ActionNormalisation(mean=((0.0, 1.0),), std=((1.0, math.nan),)).save(tmp_path)
    assert (tmp_path / "action_normalisation.json").read_text() == saved
    assert ActionNormalisation.load(tmp_path).std == ((1.0, 2.0),)


def test_an_evaluation_record_reads_back_as_written_and_one_with_a_nan_is_refused(tmp_path):
    lengths, episodes = (1.0, 0.0, 0.0, 0.0, 0.0), ({"seed": 7, "length": 1},)
    per_task = {"open_drawer": 1.0, "push_blue_block": 0.0}
    record = EvaluationRecord("average_length", 1.0, per_task, success_at_length=lengths, episodes=episodes)
    write_record(tmp_path / "repeat_0.json", {"policy": "p", "repeat": 0, **record.to_json()})
    assert EvaluationRecord.from_json(read_record(tmp_path / "repeat_0.json")) == record
    with pytest.raises(ValueError, match=r"repeat_1\.json: value is nan, not a finite number"):
        write_record(tmp_path / "repeat_1.json", replace(record, value=math.nan).to_json())
    assert not (tmp_path / "repeat_1.json").exists()


def test_a_policy_description_with_a_nan_is_refused(tmp_path):
    path = write_policy(tmp_path / "p", {"env": "aloha", "backbone": "vkt_general"})
    assert path.read_text() == json.dumps({"env": "aloha", "backbone": "vkt_general"}, indent=2)
    with pytest.raises(ValueError, match=r"policy\.json: head\.final_l1 is inf, not a finite number"):
        write_policy(tmp_path / "q", {"env": "aloha", "head": {"final_l1": math.inf}})
    assert not (tmp_path / "q" / "policy.json").exists()
