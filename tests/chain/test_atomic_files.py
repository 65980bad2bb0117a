"""Files written whole or not at all: the content lands on the target only once written, from a temporary file in
the target's own folder; a write that raises leaves the old target as it was and no temporary file behind."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from vkt_chain.atomic_files import atomic_path, atomic_write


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
