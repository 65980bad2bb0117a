"""One run at a time on a stage's output folder: `vkt prepare`, `import`, `pretrain`, `fit-head`, `evaluate` (the
commands with --fresh) hold a lock on the folder they write while they run, and a second run on the same folder
refuses at once, in one line naming the holder (pid, host, start time, command).

The lock is a file of LOCKS at the repository root, named after the folder (`.locks/runs+pretrain+vkt_general.lock`):
outside every DVC output, so it never becomes part of one's hash, and gitignored and dvcignored. Its process holds
flock(2) on it and writes who it is into it. The kernel drops a flock when its process ends, however it ends
(SIGKILL, a killed `dvc repro`'s stage, a Slurm task that reached its time limit and is requeued), so the next run
takes a dead run's lock over, saying whose it was; a run that ends removes its lock file (and .locks/ when it was
the last). Under torchrun, or the distributed tasks of a Slurm job (which set RANK alike), rank 0 holds the lock for
every rank. A file system that supports no flock (ENOSYS, EOPNOTSUPP, ENOLCK: Lustre mounted without `flock`,
some FUSE mounts) gets a warning and the run goes on unguarded, rather than no run at all.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

log = logging.getLogger(__name__)
LOCKS = Path(".locks")
UNSUPPORTED = (errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOLCK)  # flock(2) on a file system that has none


class OutputInUse(OSError):
    """Another run holds the output folder's lock; the message names it."""


def lock_path(folder: Path) -> Path:
    return LOCKS / f"{Path(folder).as_posix().strip('/').replace('/', '+')}.lock"


@contextmanager
def output_lock(folder: Path, command: str) -> Iterator[None]:
    """Hold the lock of `folder` for the block (see the module) as `command` ("vkt pretrain vkt_general");
    OutputInUse when another run holds it."""
    if int(os.environ.get("RANK", "0")) != 0:
        yield
        return
    path = lock_path(folder)
    fd = _acquire(path, folder)
    if fd is None:
        yield
        return
    try:
        if previous := _holder(fd):
            log.info("%s: taking over the lock of %s, which ended without releasing it", folder, _describe(previous))
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(), "command": command}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        yield
    finally:
        path.unlink(missing_ok=True)  # before the flock is dropped: a run that opens the file after gets a new one
        os.close(fd)
        with contextlib.suppress(OSError):  # the last run leaves no .locks/ (others' locks keep it)
            path.parent.rmdir()


def _acquire(path: Path, folder: Path) -> int | None:
    """A descriptor of `path` holding its flock; OutputInUse, naming the holder, when another process holds it;
    None, with a warning, where the file system supports no flock (the run goes on unguarded)."""
    while True:
        path.parent.mkdir(exist_ok=True)
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:  # .locks/ removed by a run that ended between our mkdir and our open
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise OutputInUse(
                f"{folder} is in use by another run: {_describe(holder) if holder else 'one starting up'}; it holds "
                f"{path} until it ends (wait for it, or end it)"
            ) from None
        except OSError as err:
            if err.errno not in UNSUPPORTED:
                raise
            os.close(fd)
            path.unlink(missing_ok=True)
            log.warning(
                "%s: the file system of %s takes no locks (%s; Lustre mounted without flock is one): a second run "
                "on it at the same time would not be refused",
                folder,
                path,
                os.strerror(err.errno),
            )
            return None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)  # the file was removed by the run that ended between our open and our flock: open it again


def _holder(fd: int) -> dict | None:
    try:
        holder = json.loads(os.pread(fd, 4096, 0) or b"null")
    except ValueError:
        return None
    return holder if isinstance(holder, dict) else None


def _describe(holder: dict) -> str:
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(float(holder.get("started", 0))))
    return f"pid {holder.get('pid')} on host {holder.get('host')} since {started} ({holder.get('command')})"
