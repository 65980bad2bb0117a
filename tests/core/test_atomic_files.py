"""Files written whole or not at all: the content lands on the target only once written, from a temporary file in
the target's own folder; a write that raises leaves the old target as it was and no temporary file behind."""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from vkt_core.atomic_files import NoSpaceError, atomic_path, atomic_write


def test_the_content_lands_from_a_temporary_file_beside_the_target(tmp_path):
    target = tmp_path / "record.json"
    target.write_text("old")
    with atomic_write(target) as f:
        f.write('{"a": 1}')
        f.flush()
        tmp = Path(f.name)
        assert tmp.parent == target.parent and tmp.read_text() == '{"a": 1}'
        assert target.read_text() == "old"  # not yet renamed
    assert target.read_text() == '{"a": 1}'
    assert list(tmp_path.iterdir()) == [target]
    assert tmp.name.startswith(".record.") and tmp.suffix == ".json"  # vkt_train.metrics globs `.metrics.*.json`


def test_a_path_for_writers_that_open_it_themselves(tmp_path):
    target = tmp_path / "clip.gif"
    with atomic_path(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".gif" and tmp.is_file()  # the suffix picks a format
        tmp.write_bytes(b"GIF89a")
    assert target.read_bytes() == b"GIF89a"
    assert list(tmp_path.iterdir()) == [target]


def test_newline_is_passed_to_open(tmp_path):
    with atomic_write(tmp_path / "rows.csv", newline="") as f:
        f.write("a\r\nb\r\n")
    assert (tmp_path / "rows.csv").read_bytes() == b"a\r\nb\r\n"


@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
@pytest.mark.parametrize("opener", ["file", "path"])
def test_an_exception_mid_write_leaves_the_target_untouched_and_no_temporary_file(tmp_path, error, opener):
    target = tmp_path / "metrics.json"
    target.write_text("old")
    with pytest.raises(error):
        if opener == "file":
            with atomic_write(target) as f:
                f.write("half")
                raise error
        else:
            with atomic_path(target) as tmp:
                tmp.write_text("half")
                raise error
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]


def test_a_new_target_is_not_created_by_a_failed_write(tmp_path):
    with pytest.raises(RuntimeError), atomic_write(tmp_path / "new.json"):
        raise RuntimeError
    assert list(tmp_path.iterdir()) == []


def test_the_target_gets_the_permissions_open_gives(tmp_path):
    umask = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "shared.txt") as f:
            f.write("x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "shared.txt").stat().st_mode) == 0o644


def test_a_full_disk_is_named_with_the_file_and_its_size_so_far(tmp_path):
    target = tmp_path / "record.json"
    with pytest.raises(NoSpaceError) as raised, atomic_write(target) as f:
        f.write("x" * 100)
        f.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # what a write on a full file system raises
    message = f"cannot write {target}: No space left on device; 100 bytes written when it failed, none kept"
    assert str(raised.value) == message
    assert list(tmp_path.iterdir()) == []


WRITER = """
import resource, sys
from vkt_core.atomic_files import atomic_bytes, atomic_path
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
if sys.argv[1] == "bytes":
    atomic_bytes(sys.argv[2], b"x" * 10000)
else:  # a library that writes up to the limit and then raises naming no cause (torch.save)
    with atomic_path(sys.argv[2]) as tmp, open(tmp, "wb") as f:
        try:
            f.write(b"x" * 10000)
        except OSError:
            raise RuntimeError("unexpected pos 576 vs 534") from None
"""


@pytest.mark.parametrize(
    ("how", "size"), [("bytes", "it needs 10000 bytes"), ("library", "4096 bytes written when it failed")]
)
def test_the_file_size_limit_is_named_with_the_space_needed_or_taken(tmp_path, how, size):
    target = tmp_path / "episode.h5"
    done = subprocess.run([sys.executable, "-c", WRITER, how, str(target)], capture_output=True, text=True)
    assert done.returncode == 1 and done.stderr.strip().splitlines()[-1] == (
        f"vkt_core.atomic_files.NoSpaceError: cannot write {target}: File too large (the file size limit, ulimit -f, "
        f"is 4096 bytes); {size}, none kept"
    ), done.stderr  # Python ignores SIGXFSZ: the write fails instead of killing the process
    assert list(tmp_path.iterdir()) == []
