"""``splatsearch navigate views``: what FEM sees of an episode's goal object through NVSM (IV.C-E).

Runs an agent preset on one episode and, at each NVSM call on the goal instance (judged with the
simulator's ground truth, for this picture only), saves a grid: the goal image I^g beside the
map's views (missing pixels in magenta), VCICN's completions (with a checkpoint) and the simulator's
renders of the same cameras, each view labelled with its FEM correspondences E(I^g, I_i).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from splatsearch.errors import UserError


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = np.ascontiguousarray(img).copy()
    cv2.putText(out, text, (3, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3)
    cv2.putText(out, text, (3, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
    return out


def views_grid(goal: np.ndarray, rows: dict[str, np.ndarray], counts: dict[str, list[int]]) -> np.ndarray:
    """One row per entry of ``rows`` (name -> views [N, S, S, 3]): the goal image, then the views,
    each labelled with its correspondence count; the row's name is written on the goal image."""
    size = next(iter(rows.values())).shape[1]
    g = cv2.resize(goal, (size, size), interpolation=cv2.INTER_AREA)
    lines = [np.concatenate([_label(g, name)] + [_label(v, str(c)) for v, c in zip(views, counts[name])], axis=1)
             for name, views in rows.items()]
    return np.concatenate(lines, axis=0)


def goal_views(factory, sim, episode, max_calls: int = 3) -> list[dict]:
    """Run the agent ``factory(sim, episode)`` builds until ``max_calls`` NVSM calls on the goal
    instance (or the episode's end); per call its step and the rows and counts of :func:`views_grid`."""
    from splatsearch.fem import object_score
    from splatsearch.grids import masked_view
    from splatsearch.perception.oracle import OracleViews
    from splatsearch.runner import matched_instance

    agent = factory(sim, episode)
    goal_obs, calls = sim.goal_observation(episode), []
    goal = goal_obs.rgb

    def on_nvsm(entry, views, obs):
        if len(calls) >= max_calls or matched_instance(sim, episode, entry) != "goal":
            return
        size = views.images.shape[1]
        truth = OracleViews(sim).render_views(views.poses_c2w[1:], views.Ks[1], size, size).rgb
        rows = {"map": np.stack([masked_view(v, m) for v, m in zip(views.images, views.masks)])}
        if agent.pipeline is not None:
            rows["vcicn"] = agent.complete_views(entry, views)[0]
        rows["simulator"] = np.concatenate([views.images[:1], truth])
        counts = {}
        for k, v in rows.items():  # as the agent scores them: view 0 is the robot frame (fem.view0)
            images, masks = agent.fem_views(views, v)
            counts[k] = object_score(goal, images, agent.backends.matcher, agent.cfg.fem, masks, agent.goal_features,
                                     agent.goal_appearance).counts
        calls.append({"step": agent.steps, "rows": rows, "counts": counts, "goal": goal})

    agent.on_nvsm.append(on_nvsm)
    obs = sim.reset(episode)
    agent.reset(goal, sim.class_of(episode.object_category), goal_obs)
    try:
        while not sim.episode_over and len(calls) < max_calls:
            obs = sim.step(agent.act(obs))
    finally:
        agent.close()
    return calls


def views(args: argparse.Namespace) -> int:
    from splatsearch.agents import AgentFactory
    from splatsearch.config import load_config
    from splatsearch.pictures import save_rgb
    from splatsearch.runner import NavigateConfig
    from splatsearch.sim import make_simulator
    from splatsearch.sim.episodes import episode_at

    cfg = load_config(NavigateConfig, "navigate", args.config, args.overrides)
    ep = episode_at(args.episodes, args.split, args.index)
    # a frame match would end the episode before NVSM pictures the goal: FEM scores NVSM's calls only
    # (--agent-set score_frames=true puts the frames back)
    factory = AgentFactory(args.agent, args.checkpoint, ["score_frames=false", *args.agent_overrides])
    if factory.agent_cfg.recognition != "nvsm":
        raise UserError(f"agent {args.agent!r} makes no novel views; use splatsearch or one of its ablations")
    sim = make_simulator(ep.scene_id, cfg.sim)
    try:
        calls = goal_views(factory, sim, ep, args.max_calls)
    finally:
        sim.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{ep.scene_id.replace('/', '_')}_ep{ep.episode_id}"
    print(f"{ep.object_category} (object {ep.goal_object_id}) in {ep.scene_id}: "
          f"{len(calls)} NVSM call(s) on the goal instance")
    for k, c in enumerate(calls):
        path = out / f"{stem}_nvsm{k}.png"
        save_rgb(path, views_grid(c["goal"], c["rows"], c["counts"]))
        best = ", ".join(f"{name} s_max {max(n)}" for name, n in c["counts"].items())
        print(f"  step {c['step']}: {best} -> {path}")
    return 0
