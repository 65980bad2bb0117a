"""The one shape of an evaluation's result, whatever the protocol: `EvaluationRecord`.

Every environment's protocol returns one (the per-task episodes of Meta-World and ALOHA, Calvin's sequences, Kuka's
trials, the real CALVIN's sequences); the evaluate stage writes it as JSON beside what it knows (policy, run, seeds)
and the aggregate stage reads it back into results.csv rows, so no reader guesses a protocol from its fields.

    record = EvaluationRecord("success_rate", 0.5, per_task={"push": 0.5}, episodes=(...))
    write_record(path, {"policy": name, **record.to_json()})
    EvaluationRecord.from_json(read_record(path)).rows()   # [("success_rate", "", 0.5), ("success_rate", "push", 0.5)]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Real

SUCCESS_RATE, AVERAGE_LENGTH = "success_rate", "average_length"  # the headlines the protocols report


@dataclass(frozen=True)
class EvaluationRecord:
    metric: str  # the headline's name: SUCCESS_RATE, or AVERAGE_LENGTH for evaluation sequences
    value: float  # the headline
    per_task: Mapping[str, float] = field(default_factory=dict)  # task -> its success rate
    groups: Mapping[str, tuple[int, int]] = field(default_factory=dict)  # a group of trials (Kuka's object) -> k, n
    success_at_length: Sequence[float] = ()  # sequences: the share that solved at least k subtasks, k = 1, 2, ...
    episodes: Sequence[Mapping] = ()  # every episode as the protocol logs it: a "success" or a sequence's "length"
    details: Mapping[str, object] = field(default_factory=dict)  # what else the protocol says of itself

    def to_json(self) -> dict:
        return {
            "metric": self.metric,
            "value": self.value,
            "per_task": dict(self.per_task),
            "groups": {name: {"successes": k, "trials": n} for name, (k, n) in self.groups.items()},
            "success_at_length": list(self.success_at_length),
            "episodes": [dict(e) for e in self.episodes],
            "details": dict(self.details),
        }

    @classmethod
    def from_json(cls, data: Mapping) -> EvaluationRecord:
        """The record in JSON `data` (an evaluation record file's fields; others, such as the policy's name, are
        left out); a field missing or of the wrong type is named."""
        metric, value = _field(data, "metric", str), _field(data, "value", Real)
        per_task = {str(t): _number(v, f"per_task.{t}") for t, v in _optional(data, "per_task", Mapping).items()}
        groups = {}
        for name, counts in _optional(data, "groups", Mapping).items():
            k, n = (_field(counts, key, int, f"groups.{name}.") for key in ("successes", "trials"))
            if not 0 <= k <= n:
                raise ValueError(f"groups.{name}: expected 0 <= successes <= trials, got {k} of {n}")
            groups[str(name)] = (k, n)
        lengths = _optional(data, "success_at_length", list)
        lengths = tuple(_number(v, f"success_at_length[{i}]") for i, v in enumerate(lengths))
        episodes, details = tuple(_field(data, "episodes", list)), _optional(data, "details", Mapping)
        return cls(metric, float(value), per_task, groups, lengths, episodes, dict(details))

    def rows(self) -> list[tuple[str, str, float]]:
        """(metric, task, value) rows for results.csv: the headline (task ""), each task's and group's success
        rate, and the success at each sequence length k (`success_step_k`)."""
        rows = [(self.metric, "", self.value)]
        rows += [(SUCCESS_RATE, task, value) for task, value in self.per_task.items()]
        rows += [(SUCCESS_RATE, name, k / n) for name, (k, n) in self.groups.items()]
        rows += [(f"success_step_{k}", "", v) for k, v in enumerate(self.success_at_length, start=1)]
        return rows

    def episode_values(self) -> list[tuple[str, float]]:
        """(task, value) of every episode under the headline: a sequence's completed length for the average
        length, else its success (0 or 1); task "" where the protocol names none."""
        if self.metric == AVERAGE_LENGTH:
            return [(str(e.get("task", "")), float(_field(e, "length", Real, "episodes[]."))) for e in self.episodes]
        return [(str(e.get("task", "")), float(bool(_field(e, "success", int, "episodes[]."))))
                for e in self.episodes]  # fmt: skip


def _field(data: Mapping, key: str, kind: type, where: str = ""):
    if not isinstance(data, Mapping) or key not in data:
        raise ValueError(f"{where}{key}: missing; an evaluation record has {key!r}")
    value = data[key]
    if not isinstance(value, kind) or (kind is not str and isinstance(value, str)):
        raise ValueError(f"{where}{key}: expected {kind.__name__}, got {type(value).__name__} {value!r}")
    return value


def _optional(data: Mapping, key: str, kind: type):
    """`data[key]`, empty where the protocol has none to give (no groups, no sequences)."""
    return _field(data, key, kind) if key in data else {} if kind is Mapping else kind()


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    return float(value)
