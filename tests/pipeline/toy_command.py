"""`python toy_command.py ARGS...`: `vkt ARGS...` in the current folder, with the toy planar arm
(tests/helpers/toy_env.py) registered as environment "toy" and its robot in ./robot: a toy stage as a process of
its own."""

from __future__ import annotations

import sys
from pathlib import Path

from pytest import MonkeyPatch

sys.path.insert(0, str(Path(__file__).parents[1]))  # a script of its own: the tests' helpers package
from helpers.toy_env import register_toy
from vkt_pipeline.cli import main

if __name__ == "__main__":
    register_toy(MonkeyPatch(), Path("robot"))
    main(sys.argv[1:])
