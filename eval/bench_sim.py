"""``splatsearch sim bench``: speed of the embedded simulator on this machine."""

from __future__ import annotations

import argparse
import time

TARGETS = {"render_fps_320x240": ">= 100", "render_fps_640x480": ">= 40"}


def _fps(sim, K, size, n=60) -> float:
    from splatsearch import geometry

    rng = __import__("numpy").random.default_rng(0)
    poses = [geometry.camera_pose(sim.random_navigable_point(rng), float(rng.uniform(-3, 3)), 0.88) for _ in range(8)]
    sim.render(poses[0], K, size)  # warm up
    t = time.perf_counter()
    for i in range(n):
        sim.render(poses[i % len(poses)], K, size)  # RGB + depth + instance (+ class) read back to numpy
    return n / (time.perf_counter() - t)


def bench(args: argparse.Namespace) -> int:
    import numpy as np

    from splatsearch import geometry
    from splatsearch.sim import Action, EmbeddedSimulator
    from splatsearch.sim.episode_generation import generate_scene_episodes
    from splatsearch.sim.scene import build_scene

    from .report import print_table, write_json

    t = time.perf_counter()
    for i in range(3):
        build_scene(f"embedded/train/{i}")
    scene_build_s = (time.perf_counter() - t) / 3
    sim = EmbeddedSimulator("embedded/train/0")
    res = {"scene_build_s": scene_build_s}
    for w, h in ((320, 240), (640, 480)):
        res[f"render_fps_{w}x{h}"] = _fps(sim, geometry.intrinsics_from_hfov(w, h, 79.0), (w, h))
    rng = np.random.default_rng(0)
    sim.reset_to(sim.random_navigable_point(rng), 0.0)
    n, t = 0, time.perf_counter()
    while n < 200:
        if sim.episode_over:
            sim.reset_to(sim.random_navigable_point(rng), 0.0)
        sim.step(Action(int(rng.choice([1, 1, 2, 3]))))
        n += 1
    res["step_per_s"] = n / (time.perf_counter() - t)
    sim.close()
    t = time.perf_counter()
    eps = generate_scene_episodes("embedded/val/0", "val_hard", 10, 0)
    res["episodes_per_s"] = len(eps) / (time.perf_counter() - t)
    print_table(res, TARGETS, "embedded simulator (one process)")
    write_json(args.json, res, TARGETS)
    return 0


def register(sub) -> None:
    p = sub.add_parser("sim", help="embedded simulator tools")
    s = p.add_subparsers(dest="sim_command", metavar="ACTION", required=True)
    b = s.add_parser("bench", help="renders/s, steps/s, scene build and episode generation time")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.set_defaults(func=bench)
