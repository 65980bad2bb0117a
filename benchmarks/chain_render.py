"""Batched chain rendering against a per-sample Python loop.

1024 joint configurations of the Panda x 3 cameras x N = 100 points, in float32 on the CPU. Prints one
`name: value` line per figure. Target on the 2-core machine: points_per_second >= 1e6, ratio_vs_loop >= 20.

    .venv/bin/python benchmarks/chain_render.py [--configs 1024] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from vkt_chain import Camera, load_robot_spec, render_chain


def cameras(width: int = 224, height: int = 224) -> list[Camera]:
    """Front, left and right views of the workspace, 1.5 m from the robot's base."""
    K = np.array([[200.0, 0, (width - 1) / 2], [0, 200.0, (height - 1) / 2], [0, 0, 1]])
    views = []
    for yaw in (0.0, 0.9, -0.9):
        eye = np.array([1.5 * np.cos(yaw), 1.5 * np.sin(yaw), 0.8])
        forward = np.array([0.0, 0.0, 0.4]) - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        R = np.stack([right, down, forward])
        views.append(Camera.from_opencv(K, R, -R @ eye, width, height))
    return views


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--configs", type=int, default=1024)
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    spec = load_robot_spec("panda")
    chain, views = spec.chain(), cameras()
    low, high = (torch.from_numpy(x).float() for x in spec.load_model().joint_limits.T)
    q = low + (high - low) * torch.rand(args.configs, len(low), generator=torch.Generator().manual_seed(0))
    n_points = args.configs * len(views) * args.points

    def batched():
        return render_chain(chain, q, views, n_points=args.points)

    def loop():
        return [render_chain(chain, q[i], camera, n_points=args.points) for i in range(len(q)) for camera in views]

    with torch.inference_mode():
        batched(), loop()  # warm up
        batched_s = best_time(batched, args.repeats)
        loop_s = best_time(loop, max(1, args.repeats // 2))
    print(f"threads: {torch.get_num_threads()}")
    print(f"points_per_render: {n_points}")
    print(f"batched_seconds: {batched_s:.4f}")
    print(f"loop_seconds: {loop_s:.3f}")
    print(f"points_per_second: {n_points / batched_s:.3g}")
    print(f"loop_points_per_second: {n_points / loop_s:.3g}")
    print(f"ratio_vs_loop: {loop_s / batched_s:.1f}")


if __name__ == "__main__":
    main()
