"""``splatsearch perception bench``: speed of SOIM, NVSM and FEM, and how much of NVSM's views is missing.

A short exploration of one embedded home (turn a full circle, walk a few steps, turn again) builds the
online 3DGS map and the object database with the configured backends (oracle + SIFT by default).
"""

from __future__ import annotations

import argparse
import time

TARGETS = {"soim_ms_per_frame": "<= 30", "nvsm_8views_ms": "<= 1000", "fem_sift_8pairs_ms": "<= 400"}


def _explore(sim, rng, forward: int):
    """Observations of a full turn, ``forward`` steps ahead (turning away from walls), another full turn."""
    from splatsearch.sim import Action

    obs = [sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-3, 3)))]
    turns = round(360.0 / sim.cfg.turn_deg)
    obs += [sim.step(Action.TURN_LEFT) for _ in range(turns)]
    for _ in range(forward):
        o = sim.step(Action.MOVE_FORWARD)
        obs.append(o if not o.collided else sim.step(Action.TURN_LEFT))
    obs += [sim.step(Action.TURN_LEFT) for _ in range(turns)]
    return obs


def measure(cfg, scene_id: str, seed: int, forward: int = 4) -> dict:
    import numpy as np

    from splatsearch.fem import object_score
    from splatsearch.gaussians.online_map import OnlineGaussianMap
    from splatsearch.nvsm import synthesize_views
    from splatsearch.perception import make_backends
    from splatsearch.sim import GOAL_CLASSES, EmbeddedSimulator
    from splatsearch.soim import ObjectDatabase

    backends = make_backends(cfg.backends)
    sim = EmbeddedSimulator(scene_id)
    gmap, db = OnlineGaussianMap(), ObjectDatabase(cfg.soim, seed)
    soim_s, map_s = [], []
    for obs in _explore(sim, np.random.default_rng(seed), forward):
        t = time.perf_counter()
        gmap.update(obs.rgb, obs.depth, obs.K, obs.pose_c2w)
        map_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        dets = backends.segmenter.segment(obs, backends.detector.detect(obs, GOAL_CLASSES))
        db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, gmap)
        soim_s.append(time.perf_counter() - t)
    res = {"scene": scene_id, "frames": len(soim_s), "gaussians": len(gmap), "objects": len(db),
           "map_update_ms_per_frame": 1e3 * float(np.mean(map_s)), "soim_ms_per_frame": 1e3 * float(np.mean(soim_s))}
    nvsm_s, fem_s, missing, renders = [], [], [], []
    for entry in db.entries:
        t = time.perf_counter()
        views = synthesize_views(entry, gmap, backends.matcher, cfg.nvsm)
        nvsm_s.append(time.perf_counter() - t)
        missing.append(float(views.masks[1:].mean()))
        renders.append(views.renders)
        goal = sim.render(views.poses_c2w[1], views.Ks[1], (cfg.nvsm.image_size,) * 2).rgb  # any goal-sized image
        t = time.perf_counter()
        object_score(goal, views.images, backends.matcher, cfg.fem)
        fem_s.append(time.perf_counter() - t)
    sim.close()
    if db.entries:
        res.update({"nvsm_8views_ms": 1e3 * float(np.mean(nvsm_s)), "fem_sift_8pairs_ms": 1e3 * float(np.mean(fem_s)),
                    "mask_missing_fraction": float(np.mean(missing)),
                    "nvsm_renders_per_object": float(np.mean(renders))})
    return res


def bench(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config
    from splatsearch.perception.config import PerceptionConfig

    from .report import print_table, write_json

    cfg = load_config(PerceptionConfig, "perception", args.config, args.overrides)
    res = measure(cfg, args.scene, args.seed, args.forward)
    print_table(res, TARGETS, f"SOIM / NVSM / FEM on {args.scene} ({cfg.backends.detector} detector, "
                              f"{cfg.backends.matcher} matcher)")
    write_json(args.json, res, TARGETS)
    return 0


def register(sub) -> None:
    from splatsearch.cli import add_config_args

    p = sub.add_parser("perception", help="SOIM / NVSM / FEM tools")
    s = p.add_subparsers(dest="perception_command", metavar="ACTION", required=True)
    b = s.add_parser("bench", help="SOIM ms/frame, NVSM ms per 8 views, FEM ms per 8 SIFT pairs, missing fraction "
                                   "(default backends: oracle detector/segmenter = simulator ground truth, SIFT)")
    add_config_args(b, "perception", "default")
    b.add_argument("--scene", default="embedded/val/0", help="embedded scene id (default: embedded/val/0)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--forward", type=int, default=4, help="steps walked between the two full turns")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.set_defaults(func=bench)
