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


def instance_discrimination(n_scenes: int = 4, seed: int = 0) -> dict:
    """Is instance-level discrimination a real problem here? For every goal-class object, two
    robot-like goal images (``val`` sampling) from different viewpoints: SIFT inliers between the
    two ("same") against those between the first and the second image of every other instance of
    its class in the same home ("other")."""
    import numpy as np

    from splatsearch.perception.sift import SiftMatcher
    from splatsearch.sim import GOAL_CLASSES, make_simulator
    from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

    sift = SiftMatcher()
    same, other, wins = [], [], []
    for i in range(n_scenes):
        sim = make_simulator(f"embedded/val/{i}")
        gen = EpisodeGenerator(sim, EpisodeConfig(images_per_goal=2), "val", np.random.default_rng([seed, i]))
        images = {}
        for o in sim.objects():
            if o.category in GOAL_CLASSES:
                igs = gen.image_goals(o)
                if len(igs) == 2:
                    images[o.object_id] = (o.category, [sim.render(g.pose_c2w(), g.intrinsics(), (256, 256)).rgb
                                                        for g in igs])
        for oid, (cat, (a, b)) in images.items():
            rivals = [v[1][1] for k, v in images.items() if k != oid and v[0] == cat]
            if not rivals:
                continue
            s = sift.correspondences(a, b)
            o = [sift.correspondences(a, r) for r in rivals]
            same.append(s)
            other.extend(o)
            wins.append(float(s > max(o)))
        sim.close()
    return {"sift_objects": len(same), "sift_pairs_other": len(other),
            "sift_same_instance_median": float(np.median(same)) if same else 0.0,
            "sift_other_instance_median": float(np.median(other)) if other else 0.0,
            "sift_same_instance_mean": float(np.mean(same)) if same else 0.0,
            "sift_other_instance_mean": float(np.mean(other)) if other else 0.0,
            "sift_same_beats_all_others_frac": float(np.mean(wins)) if wins else 0.0}


def bench(args: argparse.Namespace) -> int:
    import numpy as np

    from splatsearch import geometry
    from splatsearch.report import print_table, write_json
    from splatsearch.sim import Action, make_simulator
    from splatsearch.sim.episode_generation import generate_scene_episodes
    from splatsearch.sim.scene import build_scene

    t = time.perf_counter()
    for i in range(3):
        build_scene(f"embedded/train/{i}")
    scene_build_s = (time.perf_counter() - t) / 3
    sim = make_simulator("embedded/train/0")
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
    res.update(instance_discrimination())
    print_table(res, TARGETS, "embedded simulator (one process)")
    write_json(args.json, res, TARGETS)
    return 0
