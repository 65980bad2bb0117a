"""Files written whole or not at all: the content goes to a temporary file beside the target (the same folder, so
the same file system), which is renamed onto the target only when the writing ends without an exception. On any
exception, a KeyboardInterrupt too, the temporary file is deleted and the target is left as it was; a kill leaves
the temporary file behind, never a half-written target.

The temporary file is `.<stem>.<random hex><suffix>` beside the target: hidden, and with the target's own suffix, so
a writer that picks its format by the suffix (imageio) still does, and a run's leftovers can be found by a glob
(vkt_train.metrics removes `.metrics.*.json`). It is created with the permissions `open` gives (the umask's).

    with atomic_write(folder / "record.json") as f:
        json.dump(record, f)
    with atomic_path(folder / "episode.h5") as tmp:
        with h5py.File(tmp, "w") as f: ...
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """The path of a new, empty temporary file beside `path`, for writers that open a path themselves (h5py,
    safetensors, imageio, matplotlib); renamed onto `path` when the block ends, deleted if it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(6)}{path.suffix}")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # never another writer's file
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_write(path: str | Path, newline: str | None = None) -> Iterator[TextIO]:
    """A text file open for writing (`newline` as `open`'s), its content renamed onto `path` once the block ends
    and the file is closed; deleted, `path` untouched, if the block raises."""
    with atomic_path(path) as tmp, open(tmp, "w", newline=newline) as f:
        yield f
