"""usable_cpus counts the CPUs this process may run on (its allocation), not the node's cores."""

from __future__ import annotations

import os

from vkt_data import usable_cpus


def test_usable_cpus_follow_the_affinity_not_the_node(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {4, 5, 6}, raising=False)
    assert usable_cpus() == 3


def test_usable_cpus_fall_back_to_the_cpu_count_without_affinity(monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)
    assert usable_cpus() == 6
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert usable_cpus() == 1
