"""``splatsearch perception recognition``: the paper's claim for NVSM, measured on val_hard goal images.

The SplatSearch agent without VCICN explores each home (explore-only, every goal class), keeping for
every object entry of D_O (a) the robot's own best observation of it (SOIM's reference frame) and
(b) its latest NVSM renders, masked regions left empty. Then for every val_hard goal image of the
home: does the true instance's entry score higher, by FEM's s_max, than every other entry of its
class? Counted for (a) and for (b). Entries are tied to simulator instances by nearest centroid
(metrics may read ground truth; the agent does not).
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def explore_home(scene_id: str, steps: int, seed: int, agent_overrides=()):
    """Explore one home; returns the simulator and {entry index: (category, centroid, raw, renders)}."""
    from splatsearch.agent import AgentConfig, SplatSearchAgent
    from splatsearch.config import load_config
    from splatsearch.sim import EmbeddedSimulator, SimConfig

    cfg = load_config(AgentConfig, "agent", ["splatsearch", "no_vcicn"],
                      ["use_scs=false", "use_vcs=false", *agent_overrides])
    sim = EmbeddedSimulator(scene_id, SimConfig(max_steps=steps))
    agent = SplatSearchAgent(cfg)
    views = {}
    agent.on_nvsm.append(lambda entry, v, obs: views.__setitem__(entry.index, v.images[1:]))
    rng = np.random.default_rng([seed, 7])
    obs = sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-math.pi, math.pi)))
    agent.reset(None, None)
    while not sim.episode_over:
        obs = sim.step(agent.act(obs))
    entries = {e.index: (e.category, e.centroid, e.reference.rgb, views[e.index])
               for e in agent.db.entries if e.index in views}
    agent.close()
    return sim, entries


def recognition_counts(sim, entries: dict, episodes: list, matcher) -> list[dict]:
    """Per goal image whose instance was mapped: does it win under (a) raw views and (b) NVSM renders?"""
    from splatsearch.sim.episodes import render_goal_image

    rows = []
    for ep in episodes:
        obj = sim.scene.object(int(ep.goal_object_id))
        same = {i: e for i, e in entries.items() if e[0] == obj.category}
        if len(same) < 2:
            continue  # nothing to discriminate against
        true = min(same, key=lambda i: float(np.linalg.norm(same[i][1] - np.asarray(obj.center))))
        if np.linalg.norm(same[true][1] - np.asarray(obj.center)) > 0.75:
            continue  # the goal instance itself was never mapped
        goal = render_goal_image(sim, ep)
        raw = {i: matcher.correspondences(goal, e[2]) for i, e in same.items()}
        nvsm = {i: max(matcher.correspondences(goal, v) for v in e[3]) for i, e in same.items()}
        rows.append({"episode": f"{ep.scene_id}#{ep.episode_id}", "category": obj.category, "rivals": len(same) - 1,
                     "raw_wins": all(raw[true] > s for i, s in raw.items() if i != true),
                     "nvsm_wins": all(nvsm[true] > s for i, s in nvsm.items() if i != true),
                     "raw_true": raw[true], "nvsm_true": nvsm[true]})
    return rows


def recognition(args: argparse.Namespace) -> int:
    from splatsearch.perception.sift import SiftMatcher
    from splatsearch.sim.episode_generation import generate_scene_episodes

    from .report import print_table, write_json

    matcher, rows = SiftMatcher(), []
    for i in args.scenes:
        scene_id = f"embedded/val/{i}"
        sim, entries = explore_home(scene_id, args.steps, args.seed)
        rows += recognition_counts(sim, entries, generate_scene_episodes(scene_id, "val_hard", args.per_scene,
                                                                          args.seed), matcher)
        sim.close()
    n = len(rows)
    res = {"goal_images": n, "raw_wins": sum(r["raw_wins"] for r in rows),
           "nvsm_wins": sum(r["nvsm_wins"] for r in rows),
           "raw_win_rate": sum(r["raw_wins"] for r in rows) / n if n else math.nan,
           "nvsm_win_rate": sum(r["nvsm_wins"] for r in rows) / n if n else math.nan,
           "nvsm_beats_raw": bool(n and sum(r["nvsm_wins"] for r in rows) > sum(r["raw_wins"] for r in rows))}
    print_table(res, {}, "val_hard recognition: true instance above every other instance of its class")
    write_json(args.json, {**res, "rows": rows})
    return 0


def add_parser(s) -> None:
    from splatsearch.cli import parse_range

    r = s.add_parser("recognition", help="val_hard recognition table: raw robot views vs NVSM renders (no VCICN)")
    r.add_argument("--scenes", type=parse_range, default=range(0, 3), help="val homes A:B (default 0:3)")
    r.add_argument("--steps", type=int, default=300, help="exploration steps per home")
    r.add_argument("--per-scene", type=int, default=6, help="val_hard goal images per home")
    r.add_argument("--seed", type=int, default=0, help="seed of the exploration and goal cameras (default 0)")
    r.add_argument("--json", default=None, help="also write the table to this JSON file")
    r.set_defaults(func=recognition)
