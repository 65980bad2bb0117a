"""Every JSON record file is written by vkt_core.records.write_record. These writers used to write a NaN as the
literal `NaN` (not JSON: DVC's plots and other readers refuse it); now each refuses it, naming the key, and leaves
the file it would have replaced as it was. The finite case is written as before (same keys, same layout)."""

from __future__ import annotations

import json
import math

import pytest

from vkt_data import ActionNormalisation
from vkt_envs.calvin.sequence_eval import SequenceResult, write_sequence_record
from vkt_pipeline.policies import write_policy


def test_action_normalisation_with_a_nan_std_is_refused_and_the_saved_one_kept(tmp_path):
    ActionNormalisation(mean=((0.0, 1.0),), std=((1.0, 2.0),)).save(tmp_path)
    saved = (tmp_path / "action_normalisation.json").read_text()
    assert saved == '{"mean": [[0.0, 1.0]], "std": [[1.0, 2.0]]}'  # one line, as before
    with pytest.raises(ValueError, match=r"action_normalisation\.json: std\[0\]\[1\] is nan"):
        ActionNormalisation(mean=((0.0, 1.0),), std=((1.0, math.nan),)).save(tmp_path)
    assert (tmp_path / "action_normalisation.json").read_text() == saved
    assert ActionNormalisation.load(tmp_path).std == ((1.0, 2.0),)


def test_a_calvin_sequence_record_with_a_nan_field_is_refused(tmp_path):
    result = SequenceResult(index=0, seed=7, tasks=("open_drawer", "push_blue_block"), successes=(True, False),
                            steps=(40, 120))  # fmt: skip
    record = write_sequence_record(tmp_path / "run_0.json", [result], policy="p")
    assert record["average_length"] == 1.0 and json.loads((tmp_path / "run_0.json").read_text()) == record
    with pytest.raises(ValueError, match=r"run_1\.json: value is nan, not a finite number"):
        write_sequence_record(tmp_path / "run_1.json", [result], value=math.nan)
    assert not (tmp_path / "run_1.json").exists()


def test_a_policy_description_with_a_nan_is_refused(tmp_path):
    path = write_policy(tmp_path / "p", {"env": "aloha", "backbone": "vkt_general"})
    assert path.read_text() == json.dumps({"env": "aloha", "backbone": "vkt_general"}, indent=2)
    with pytest.raises(ValueError, match=r"policy\.json: head\.final_l1 is inf, not a finite number"):
        write_policy(tmp_path / "q", {"env": "aloha", "head": {"final_l1": math.inf}})
    assert not (tmp_path / "q" / "policy.json").exists()
