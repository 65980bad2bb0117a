"""Stage `import`: a real dataset (params imports.<name>) into the episode store data/imported/<name>, through
its format's importer (vkt_data.importers), with the chains at samples.n_points; `vkt import FORMAT SOURCE NAME`
does the same from the command line, without a params entry.

Resumable as prepare is (vkt_pipeline.persistence): data/imported/<name>/import.json records the settings the
episodes are imported with (format, source, options, points per chain) and whether the import finished. A start
with the same settings keeps the finished episodes and the importer goes on after them; other settings are refused
(put them back, or --fresh), and under `dvc repro` start again, as does a finished import that DVC reruns.
"""

from __future__ import annotations

import json
import logging
import shutil
from dataclasses import asdict
from pathlib import Path

from vkt_data.importers import import_dataset
from vkt_data.store import finished_episodes
from vkt_pipeline.entries import ImportParams
from vkt_pipeline.params import Params
from vkt_pipeline.persistence import PersistentOutput
from vkt_pipeline.workspace import IMPORT_RECORD, imported_dir

log = logging.getLogger(__name__)


def import_settings(entry: ImportParams, n_points: int) -> dict:
    """What the episodes of an import are made from, as JSON gives it back."""
    return json.loads(json.dumps({**asdict(entry), "n_points": n_points}))


def import_named(params: Params, name: str, fresh: bool = False, restart_if_changed: bool = False) -> int:
    """data/imported/<name>/ from params imports.<name>; returns the number of episodes it holds."""
    if name not in params.imports:
        raise ValueError(f"unknown imported dataset {name!r}; params.yaml imports {sorted(params.imports)}")
    return import_entry(params.imports[name], name, params.samples.n_points, fresh, restart_if_changed)


def import_entry(
    entry: ImportParams, name: str, n_points: int, fresh: bool = False, restart_if_changed: bool = False
) -> int:
    """Import `entry`, named as `params.parse_import` checks, into data/imported/<name>/ (resuming: see the
    module); returns the episodes it holds."""
    source = Path(entry.source)
    if not source.is_dir() or not any(source.iterdir()):  # before anything of an earlier import is deleted
        raise FileNotFoundError(f"{source}: {'an empty folder' if source.is_dir() else 'no folder'}: nothing to import")
    out = imported_dir(name)
    wanted = import_settings(entry, n_points)
    output = PersistentOutput(out, IMPORT_RECORD, f"import {name}", "episodes", "imported")
    done = output.start_episodes(wanted, fresh, restart_if_changed, "importing")
    try:
        import_dataset(entry.format, entry.source, out, n_points=n_points, **entry.options)
    except BaseException:
        if not finished_episodes(out):  # none imported: leave no folder that looks like an import begun
            shutil.rmtree(out, ignore_errors=True)
        raise
    output.write(wanted, finished=True)
    total = finished_episodes(out)
    log.info("import %s: %d episodes in %s (%d were already there)", name, total, out, done)
    return total
