"""The one record every evaluation protocol returns: what it writes is what the aggregate stage reads back, its
rows are results.csv's, and a record file that lacks a field or holds the wrong kind of value is named."""

from __future__ import annotations

import pytest

from vkt_core.evaluation import EvaluationRecord


def test_a_records_rows_are_its_headline_tasks_groups_and_sequence_lengths():
    record = EvaluationRecord(
        "average_length", 1.5, {"open_drawer": 0.9}, groups={"cup": (3, 4)}, success_at_length=(0.8, 0.5),
        episodes=({"length": 2, "task": "open_drawer"}, {"length": 1}),
    )  # fmt: skip
    assert record.rows() == [
        ("average_length", "", 1.5), ("success_rate", "open_drawer", 0.9), ("success_rate", "cup", 0.75),
        ("success_step_1", "", 0.8), ("success_step_2", "", 0.5),
    ]  # fmt: skip
    assert record.episode_values() == [("open_drawer", 2.0), ("", 1.0)]  # a sequence counts its length
    successes = EvaluationRecord("success_rate", 0.5, episodes=({"success": True, "task": "push"}, {"success": False}))
    assert successes.episode_values() == [("push", 1.0), ("", 0.0)]
    assert EvaluationRecord.from_json(record.to_json()) == record


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"metric": None}, r"metric: missing"),
        ({"value": "0.5"}, r"value: expected Real, got str '0\.5'"),
        ({"per_task": {"push": "1/2"}}, r"per_task\.push: expected a number, got str '1/2'"),
        ({"groups": {"cup": {"successes": 1}}}, r"groups\.cup\.trials: missing"),
        ({"success_at_length": [0.5, None]}, r"success_at_length\[1\]: expected a number, got NoneType"),
        ({"episodes": {"seed": 1}}, r"episodes: expected list, got dict"),
    ],
)
def test_a_record_file_with_a_field_missing_or_malformed_is_named(change, message):
    data = EvaluationRecord("success_rate", 0.5, {"push": 0.5}, episodes=({"success": True},)).to_json()
    data |= change
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(ValueError, match=message):
        EvaluationRecord.from_json(data)
