"""Positive control in closed loop: can a learned policy succeed at one task of an environment?

    python benchmarks/closed_loop.py metaworld
    python benchmarks/closed_loop.py kuka --out /tmp/control-kuka
    python benchmarks/closed_loop.py metaworld --controls /tmp/shorter.yaml   (other counts than controls.yaml's)

Runs `vkt control ENV` (vkt_pipeline.control): demonstrations of the task set in controls.yaml,
BCT and VKT + head pretrained on them through the pipeline's own stages and params.yaml's model, then BCT, VKT,
the image-free reference and the expert on never-demonstrated evaluation seeds. Prints `name: value` lines: the
success of each, the training and evaluation minutes, and whether the better learned policy met the target.
The work folder (default controls/ENV) keeps the data, runs, records, a filmed rollout and its frame strip.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from vkt_pipeline.control import CONTROLS, run_control, summary_lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("env", help="an environment with an entry in controls.yaml")
    parser.add_argument("--out", type=Path, default=None, help="work folder (default: controls/ENV)")
    parser.add_argument("--params", type=Path, default=Path("params.yaml"))
    parser.add_argument("--controls", type=Path, default=CONTROLS, help=f"the controls' settings (default: {CONTROLS})")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    for line in summary_lines(run_control(args.env, args.out, args.params, args.controls)):
        print(line)


if __name__ == "__main__":
    main()
