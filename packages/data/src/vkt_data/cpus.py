"""The CPUs this process may run on: its allocation (Slurm's, taskset's, a container's cpuset), not the node's."""

from __future__ import annotations

import os


def usable_cpus() -> int:
    """The CPUs this process may run on (`os.sched_getaffinity` where the OS has it, else `os.cpu_count()`), >= 1.

    `os.cpu_count()` counts the node: 16 workers on 16 allocated CPUs of a 64-core node would start 4 threads each.
    """
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1
