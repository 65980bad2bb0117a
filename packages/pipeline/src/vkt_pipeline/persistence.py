"""A stage output that DVC leaves in place (`persist: true`), and whether a start resumes it or begins again.

Beside its finished units (episodes, evaluation repeats) the output keeps a settings record, `{"settings": ...,
"finished": bool}`, written atomically. A start with the same settings resumes; other settings are refused by hand,
naming what changed, and begin again under DVC (`restart_if_changed`), which reruns a stage only when its code,
inputs or parameters changed, so there a finished output begins again too. `fresh` always begins again.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

from vkt_core.records import write_record
from vkt_data.store import finished_episodes

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PersistentOutput:
    folder: Path
    record: str  # the settings record's file name
    stage: str  # for messages: "prepare aloha", "evaluate vkt_general-aloha"
    units: str  # what it holds: "episodes", "repeats"
    made: str  # how they came about: "recorded", "made"

    def settings(self) -> dict | None:
        """The recorded settings record, or None when there is none (or it does not read)."""
        try:
            record = json.loads((self.folder / self.record).read_text())
        except (OSError, ValueError):
            return None
        return record if isinstance(record, dict) and isinstance(record.get("settings"), dict) else None

    def restart_reason(self, wanted: dict, done: int, fresh: bool, restart_if_changed: bool) -> str | None:
        """None to resume after the `done` finished units; else why the output begins again."""
        record = self.settings()
        if fresh:
            return "asked to (fresh)"
        if record is None:
            if done and restart_if_changed:
                return f"its {done} {self.units} have no {self.record} to say what settings they were {self.made} with"
            if done:
                log.warning(
                    "%s: %s holds %d %s but no %s, so their settings cannot be checked; keeping them (--fresh "
                    "starts again)", self.stage, self.folder, done, self.units, self.record,
                )  # fmt: skip
            return None
        if changes := _changes(record["settings"], wanted):
            if not restart_if_changed:
                raise ValueError(
                    f"{self.folder}: its {self.units} were {self.made} with other settings ({changes}); put the old "
                    "values back to resume, or pass --fresh (fresh=True) to start again"
                )
            return f"its {self.units} were {self.made} with other settings ({changes})"
        if record.get("finished") and restart_if_changed:
            return "it was complete, and DVC reruns a complete stage only when its code, inputs or parameters changed"
        return None

    def begin(self, wanted: dict, keep: set[str]) -> None:
        """Delete everything but `keep` (units of other settings, temporary files of interrupted writes: DVC does
        not empty a persistent output, the stage must) and record the work as under way."""
        if self.folder.is_dir():
            for path in sorted(self.folder.iterdir()):
                if path.name in keep or path.name == self.record:
                    continue
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink()
        self.write(wanted, finished=False)

    def start_episodes(self, wanted: dict, fresh: bool, restart_if_changed: bool, doing: str) -> int:
        """Start an episode store (prepare's recording, an import; `doing`: "recording", "importing"): keep the
        finished episodes (`restart_reason`), delete the rest and mark the work as under way; returns the number of
        finished episodes kept, where the work resumes."""
        done = finished_episodes(self.folder, verify=True)  # a corrupt episode and those after it are made again
        if (reason := self.restart_reason(wanted, done, fresh, restart_if_changed)) is not None:
            log.info("%s: %s %s again from the start: %s", self.stage, doing, self.folder, reason)
            done = 0
        elif done:
            log.info("%s: resuming %s after its %d finished episodes", self.stage, self.folder, done)
        self.begin(wanted, keep={f"episode_{i:06d}.h5" for i in range(done)})
        return done

    def write(self, settings: dict, finished: bool) -> None:
        write_record(self.folder / self.record, {"finished": finished, "settings": settings})


def _changes(old: dict, new: dict) -> str:
    """The settings that differ, as `name: old -> new` (dotted names), or '' when none does."""
    before, after = _flat(old), _flat(new)
    shown = {name: (json.dumps(before[name]) if name in before else "(absent)") for name in {**before, **after}}
    now = {name: (json.dumps(after[name]) if name in after else "(absent)") for name in shown}
    return ", ".join(f"{name}: {shown[name]} -> {now[name]}" for name in shown if shown[name] != now[name])


def _flat(values: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        flat |= _flat(value, f"{name}.") if isinstance(value, dict) and value else {name: value}
    return flat
