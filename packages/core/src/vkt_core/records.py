"""JSON record files, written and read one way: evaluation records, held-out errors, a stage's settings record,
policy descriptions, checkpoint and fit metadata, normalisation statistics, learning curves, Open-X results.

A record holds finite numbers only. JSON has no NaN or infinity (Python would write `NaN` or `-Infinity`, which
other JSON readers, DVC's plots among them, reject), so `write_record` refuses one, naming where it is
(`replicates[0].episodes[3].chain_emd[2]`), before anything is written. A number that was not measured (a forecast
step no view saw, a learning curve with no held-out episode) is written as null, by the code that knows why it is
missing, and whoever reads that field handles null; a NaN that reaches the writer is a bug, refused here.

    write_record(folder / "repeat_0.json", record)            # indented by 2, written whole (vkt_core.atomic_files)
    write_record(run / "metrics.json", rows, indent=None)  # a list of rows, on one line
    record = read_record(folder / "repeat_0.json")            # a truncated file is named, with what to do about it
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from vkt_core.atomic_files import atomic_write

Record = dict | list


def non_finite(record: object, where: str = "") -> tuple[str, float] | None:
    """The first NaN or infinite number of a JSON-like `record` and where it is (`episodes[3].max_reward`)."""
    if isinstance(record, float):
        return None if math.isfinite(record) else (where or "(the record)", record)
    if isinstance(record, dict):
        items = ((f"{where}.{k}" if where else str(k), v) for k, v in record.items())
    elif isinstance(record, list | tuple):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(record))
    else:
        return None
    return next((found for key, value in items if (found := non_finite(value, key)) is not None), None)


def write_record(path: str | Path, record: Record, indent: int | None = 2) -> Path:
    """`record` as JSON at `path` (its folder made), written whole or not at all; a NaN or an infinity anywhere
    in it is refused, naming its key path, and nothing is written. `indent` as json.dumps's (None: one line)."""
    path = Path(path)
    bad = non_finite(record)
    if bad is not None:
        raise ValueError(f"{path}: {bad[0]} is {bad[1]}, not a finite number; a JSON record holds finite numbers only")
    text = json.dumps(record, indent=indent, allow_nan=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as f:
        f.write(text)
    return path


def read_record(path: str | Path) -> dict:
    """The JSON record (an object) at `path`; a file that is not valid JSON (truncated or damaged) or not an object
    is refused naming the file."""
    record = _read(path)
    if not isinstance(record, dict):
        raise ValueError(f"{path}: expected a JSON object (a record), got {type(record).__name__}")
    return record


def read_rows(path: str | Path) -> list:
    """The JSON rows (an array: a learning curve's metrics.json) at `path`, refused as `read_record` refuses."""
    rows = _read(path)
    if not isinstance(rows, list):
        raise ValueError(f"{path}: expected a JSON array (rows), got {type(rows).__name__}")
    return rows


def _read(path: str | Path) -> object:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a valid JSON record ({err}); delete it to have it written again") from err
