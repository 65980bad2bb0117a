"""Files written whole or not at all: the content goes to a temporary file beside the target (the same folder, so
the same file system), which is renamed onto the target only when the writing ends without an exception. On any
exception, a KeyboardInterrupt too, the temporary file is deleted and the target is left as it was; a kill leaves
the temporary file behind, never a half-written target.

The temporary file is `.<stem>.<random hex><suffix>` beside the target: hidden, and with the target's own suffix, so
a writer that picks its format by the suffix (imageio) still does, and a run's leftovers can be found by a glob
(vkt_train.metrics removes `.metrics.*.json`). It is created with the permissions `open` gives (the umask's).

    with atomic_write(folder / "record.json") as f:
        json.dump(record, f)
    with atomic_path(folder / "weights.safetensors") as tmp:
        save_file(tensors, tmp)
    atomic_bytes(folder / "episode.h5", buffer.getbuffer())  # h5py wrote into an io.BytesIO

A write that fails for want of space (a full file system or quota, ENOSPC / EDQUOT; the file size limit of
`ulimit -f`, EFBIG: Python ignores SIGXFSZ, so the write fails instead of killing the process) raises NoSpaceError,
one line naming the target and the space it needed (`atomic_bytes`) or had taken when it failed, whatever the
writing library raised (safetensors' SafetensorError, torch.save's RuntimeError, which names no cause). A writer
that keeps its own temporary folder (vkt_train's checkpoints) passes its failure through `space_error`. HDF5 must
not write to the disk itself: when its writes fail it cannot close the file (h5py prints "Exception ignored" for
every open object, then the interpreter crashes at exit), so an HDF5 file is built in memory and written whole.
"""

from __future__ import annotations

import errno
import os
import resource
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)  # a full file system, a full quota, the file size limit
FREE_BELOW = 1 << 20  # bytes: a file system this full cannot take a write's next chunk


class NoSpaceError(OSError):
    """A write that failed for want of space; its message names the file and the space."""


@contextmanager
def atomic_path(path: str | Path, size: int | None = None) -> Iterator[Path]:
    """The path of a new, empty temporary file beside `path`, for writers that open a path themselves
    (safetensors, imageio, matplotlib); renamed onto `path` when the block ends, deleted if it raises (a
    NoSpaceError when it failed for want of space: `size`, the bytes the block writes, where known)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(6)}{path.suffix}")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # never another writer's file
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as err:
        full = space_error(err, path, tmp, size) if isinstance(err, Exception) else None
        tmp.unlink(missing_ok=True)
        if full is not None:
            raise full from err
        raise


def atomic_bytes(path: str | Path, data: bytes | memoryview) -> Path:
    """`data` written whole onto `path`, or nothing written (a NoSpaceError naming the bytes it needed)."""
    with atomic_path(path, len(data)) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def space_error(err: Exception, path: Path, written: Path, size: int | None = None) -> NoSpaceError | None:
    """`err`, raised while writing `written` (a temporary file or folder) for `path`, as a NoSpaceError when it
    failed for want of space (call it before deleting `written`); None when it failed for another reason. Told by
    the errno or its words anywhere in the exception's chain, else (a library that names no cause) by `written`
    having reached the file size limit or the file system having no room left."""
    so_far = sum(p.stat().st_size for p in (written, *written.rglob("*")) if p.is_file()) if written.exists() else 0
    reason = next((os.strerror(code) for e in _chain(err) for code in SPACE if _says(e, code)), None)
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    unexplained = reason is None and isinstance(err, OSError | RuntimeError)  # what I/O failures are raised as
    if unexplained and limit != resource.RLIM_INFINITY and so_far >= limit:
        reason = os.strerror(errno.EFBIG)
    elif unexplained and _free_bytes(written.parent) < FREE_BELOW:
        reason = os.strerror(errno.ENOSPC)
    if reason is None:
        return None
    if reason == os.strerror(errno.EFBIG) and limit != resource.RLIM_INFINITY:
        reason += f" (the file size limit, ulimit -f, is {limit} bytes)"
    needed = f"it needs {size} bytes" if size is not None else f"{so_far} bytes written when it failed"
    return NoSpaceError(f"cannot write {path}: {reason}; {needed}, none kept")


def _chain(err: BaseException) -> Iterator[BaseException]:
    seen = set()
    while err is not None and id(err) not in seen:
        seen.add(id(err))
        yield err
        err = err.__cause__ or err.__context__


def _says(err: BaseException, code: int) -> bool:
    return getattr(err, "errno", None) == code or os.strerror(code) in str(err)


def _free_bytes(folder: Path) -> int:
    try:
        stats = os.statvfs(folder)
    except OSError:
        return FREE_BELOW
    return stats.f_bavail * stats.f_frsize


@contextmanager
def atomic_write(path: str | Path, newline: str | None = None) -> Iterator[TextIO]:
    """A text file open for writing (`newline` as `open`'s), its content renamed onto `path` once the block ends
    and the file is closed; deleted, `path` untouched, if the block raises."""
    with atomic_path(path) as tmp, open(tmp, "w", newline=newline) as f:
        yield f
