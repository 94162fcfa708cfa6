"""``splatsearch perception bench``: speed of SOIM, NVSM and FEM, and how much of NVSM's views is missing;
``splatsearch perception calibrate``: tau_m from goal-image pairs (IV.E).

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
    turns = round(360.0 / sim.turn_deg)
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
    from splatsearch.sim import GOAL_CLASSES, make_simulator
    from splatsearch.soim import ObjectDatabase

    sim = make_simulator(scene_id)
    backends = make_backends(cfg.backends, ground_truth=sim.ground_truth)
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
        object_score(goal, views.images, backends.matcher, cfg.fem, views.object_masks)
        fem_s.append(time.perf_counter() - t)
    sim.close()
    if db.entries:
        res.update({"nvsm_8views_ms": 1e3 * float(np.mean(nvsm_s)), "fem_sift_8pairs_ms": 1e3 * float(np.mean(fem_s)),
                    "mask_missing_fraction": float(np.mean(missing)),
                    "nvsm_renders_per_object": float(np.mean(renders))})
    return res


def bench(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config
    from splatsearch.recognition import PerceptionConfig
    from splatsearch.report import print_table, write_json

    cfg = load_config(PerceptionConfig, "perception", args.config, args.overrides)
    res = measure(cfg, args.scene, args.seed, args.forward)
    print_table(res, TARGETS, f"SOIM / NVSM / FEM on {args.scene} ({cfg.backends.detector} detector, "
                              f"{cfg.backends.matcher} matcher)")
    write_json(args.json, res, TARGETS)
    return 0


def goal_pairs(scene_ids, split: str, seed: int, matcher, fem=None) -> tuple[list[int], list[int]]:
    """E between two goal images of one instance (positives) and between a goal image and one of every
    other instance of its class in the same home (negatives), from the episode generator's goal views.
    E is FEM's (``fem.object_score`` under ``fem``, a FEMConfig: ASIFT on the first image where the matcher
    has it); each image's instance mask (ground truth) is its object mask, for ``fem.on_object`` and the
    appearance gate."""
    import numpy as np

    from splatsearch.fem import FEMConfig, goal_features, object_appearance, object_score
    from splatsearch.sim import GOAL_CLASSES, make_simulator
    from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

    fem = fem or FEMConfig()

    def score(a, b) -> int:
        (ia, ma), (ib, mb) = a, b
        fg = goal_features(ia, matcher, ma if fem.on_object else None)
        ga = object_appearance(ia, ma) if fem.appearance_min > 0 else None
        return object_score(ia, ib[None], matcher, fem, mb[None], fg, ga).s_max

    pos, neg = [], []
    for i, scene_id in enumerate(scene_ids):
        sim = make_simulator(scene_id)
        gen = EpisodeGenerator(sim, EpisodeConfig(images_per_goal=2), split, np.random.default_rng([seed, i]))
        images = {}
        for o in sim.objects():
            goals = gen.image_goals(o) if o.category in GOAL_CLASSES else []
            if len(goals) == 2:
                rs = [sim.render(*g.camera()) for g in goals]
                images[o.object_id] = (o.category, [(r.rgb, r.instance == o.object_id) for r in rs])
        for oid, (cat, (a, b)) in images.items():
            rivals = [v[1][1] for k, v in images.items() if k != oid and v[0] == cat]
            if rivals:
                pos.append(score(a, b))
                neg.extend(score(a, r) for r in rivals)
        sim.close()
    return pos, neg


def calibrate(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config
    from splatsearch.fem import calibrate_tau_m
    from splatsearch.perception import make_matcher
    from splatsearch.recognition import PerceptionConfig
    from splatsearch.report import write_json

    cfg = load_config(PerceptionConfig, "perception", args.config, args.overrides)
    matcher = make_matcher(cfg.backends.matcher, cfg.backends.matcher_path, cfg.backends)
    pos, neg = goal_pairs([f"embedded/{args.split}/{i}" for i in args.scenes], args.split, args.seed, matcher,
                          cfg.fem)
    c = calibrate_tau_m(pos, neg)
    print(f"tau_m = {c.tau_m} ({cfg.backends.matcher}): precision {c.precision:.3f}, recall {c.recall:.3f}, "
          f"F1 {c.f1:.3f} on {len(pos)} positive / {len(neg)} negative pairs; set fem.tau_m={c.tau_m}")
    write_json(args.json, {"matcher": cfg.backends.matcher, "positive_pairs": len(pos), "negative_pairs": len(neg),
                           "tau_m": c.tau_m, "precision": c.precision, "recall": c.recall, "f1": c.f1, "roc": c.roc})
    return 0
