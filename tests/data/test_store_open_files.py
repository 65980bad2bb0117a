"""The store keeps a bounded number of episode files open, so a large dataset reads whole under the open-file limit;
a process that reaches the limit all the same is told so, not that the data is corrupt."""

from __future__ import annotations

import dataclasses
import resource
import subprocess
import sys

import pytest
import torch

from vkt_data.store import EpisodeStore, TooManyOpenFiles, write_episode


@pytest.fixture(scope="module")
def many(tmp_path_factory, make_episode):
    """120 small episodes, each with its index in its metadata."""
    root = tmp_path_factory.mktemp("many")
    episode = make_episode(steps=2, cameras=1, size=8, n_points=4)
    for i in range(120):
        write_episode(root, i, dataclasses.replace(episode, metadata={"index": i}))
    return root


def run_limited(script: str, soft: int = 100) -> subprocess.CompletedProcess:
    """`script` in a fresh interpreter whose soft limit of open files is `soft`."""
    _, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    limit = f"import resource; resource.setrlimit(resource.RLIMIT_NOFILE, ({soft}, {hard}))\n"
    return subprocess.run([sys.executable, "-c", limit + script], capture_output=True, text=True, timeout=300)


def test_a_store_of_more_episodes_than_the_open_file_limit_reads_whole(many):
    script = f"""
from vkt_data.store import EpisodeStore
store = EpisodeStore({str(many)!r})
assert [store.episode(i).metadata["index"] for i in range(len(store))] == list(range(120))
assert [store.attributes(i)["metadata"]["index"] for i in (0, 119, 5)] == [0, 119, 5]  # reopened after eviction
print("read", len(store))
"""
    done = run_limited(script)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["read", "120"]


def test_the_least_recently_used_file_is_closed_and_reopens_when_read_again(many):
    store = EpisodeStore(many, max_open=3)
    for i in (0, 1, 2, 0, 3):  # 0 was used again: 1 is the least recently used when 3 opens
        store.file(i)
    assert list(store._files) == [2, 0, 3]
    assert store.episode(1).metadata == {"index": 1} and len(store._files) == 3
    with pytest.raises(ValueError, match=r"EpisodeStore: max_open must be an integer >= 1 .*got 0"):
        EpisodeStore(many, max_open=0)


class Indices(torch.utils.data.Dataset):
    def __init__(self, store: EpisodeStore):
        self.store = store

    def __len__(self) -> int:
        return len(self.store)

    def __getitem__(self, i: int) -> int:
        return self.store.attributes(i)["metadata"]["index"]


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_loader_workers_read_correctly_with_their_own_bounded_handles(many, context):
    store = EpisodeStore(many, max_open=4)
    for i in range(4):
        store.file(i)  # the parent holds handles when the workers start
    loader = torch.utils.data.DataLoader(
        Indices(store), batch_size=None, shuffle=False, num_workers=2, multiprocessing_context=context
    )
    assert list(loader) == list(range(120))
    assert list(store._files) == [0, 1, 2, 3]  # the parent's own handles are untouched


def test_reaching_the_open_file_limit_names_the_limit_not_the_file(many):
    script = f"""
from vkt_data.store import EpisodeStore
store = EpisodeStore({str(many)!r})
held = []
try:
    while True:  # every descriptor the limit allows, taken
        held.append(open({str(many / "episode_000000.h5")!r}, "rb"))
except OSError:
    pass
try:
    store.episode(0)
except Exception as err:
    print(type(err).__name__)
    print(err)
"""
    done = run_limited(script, soft=60)
    assert done.returncode == 0, done.stderr[-2000:]
    name, message = done.stdout.split("\n", 1)
    assert name == TooManyOpenFiles.__name__, message
    assert "limit of open files (soft limit 60" in message and "`ulimit -n`" in message and "not corrupt" in message
