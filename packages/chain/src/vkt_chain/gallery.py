"""Render every shipped robot in its simulator with its visual kinematic chain drawn on top.

    vkt-chain-gallery --out reports/figures/chains            # all robots, one PNG each plus gallery.png
    vkt-chain-gallery --robots panda aloha --points 200

Each image is the simulator's own render of the robot in its home posture; the red dots are the chain that
vkt_chain computes from the robot model, the joint positions and the camera parameters alone.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import torch
from tqdm import tqdm

from vkt_chain.chain import render_chain
from vkt_chain.draw import draw_point_sets, save_png, side_by_side
from vkt_chain.scenes import open_scene
from vkt_chain.spec import load_robot_spec, robot_names

log = logging.getLogger(__name__)


def render_gallery(out: Path, robots: list[str], n_points: int = 100) -> list[Path]:
    """One PNG per robot in `out`, plus `gallery.png` with all of them side by side."""
    written, tiles = [], []
    for name in tqdm(robots, desc="gallery", unit="robot"):
        spec = load_robot_spec(name)
        scene = open_scene(spec)
        try:
            q = spec.home_posture()
            scene.set_joint_positions(q)
            image, camera = scene.render(spec.gallery)
        finally:
            scene.close()
        points = render_chain(spec.chain(), torch.from_numpy(q), camera, n_points=n_points)
        overlay = draw_point_sets(image, [points])
        written.append(save_png(overlay, out / f"{name}.png"))
        tiles.append(overlay)
        log.info("%s: %d of %d chain points visible -> %s", name, int(points.visible.sum()), n_points, written[-1])
    written.append(save_png(side_by_side(tiles), out / "gallery.png"))
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("reports/figures/chains"), help="output folder")
    parser.add_argument("--robots", nargs="+", default=robot_names(), help="robot names or spec YAML files")
    parser.add_argument("--points", type=int, default=100, help="points per chain (N)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for path in render_gallery(args.out, args.robots, args.points):
        log.info("wrote %s", path)


if __name__ == "__main__":
    main()
