"""``splatsearch sim check-habitat``: run on your own machine, with habitat-sim and HM3D, to check that the
habitat adapter (splatsearch/sim/habitat.py, never run against a real habitat-sim where it was written)
gives what the rest of the toolkit expects. It prints a pass/fail table; exit status 0 when all pass."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np


def checks(sim, episode, run_cfg) -> list[tuple[str, bool, str]]:
    """(check, passed, detail) rows for ``sim`` (a HabitatSimulator, or any Simulator) on ``episode``;
    ``run_cfg``: the runner's :class:`~splatsearch.runner.RunConfig` (success distance)."""
    from splatsearch import geometry
    from splatsearch.oracle_agent import OracleAgent
    from splatsearch.runner import run_episode
    from splatsearch.task import Action

    rows: list[tuple[str, bool, str]] = []

    def check(name: str, test: Callable[[], tuple[bool, str]]) -> None:
        try:
            ok, detail = test()
        except Exception as e:  # a failing check is a row of the table, not the end of the command
            ok, detail = False, f"{type(e).__name__}: {e}"
        rows.append((name, bool(ok), detail))

    cam = sim.camera
    obs = sim.reset(episode)

    def frames():
        shapes = (obs.rgb.shape, obs.rgb.dtype, obs.depth.shape, obs.depth.dtype)
        return shapes == ((cam.height, cam.width, 3), np.uint8, (cam.height, cam.width), np.float32), str(shapes)

    def depth_units():
        valid = obs.depth[obs.depth > 0]
        median = float(np.median(valid)) if valid.size else math.nan
        ok = valid.size > 0.2 * obs.depth.size and 0.2 < median < cam.max_depth
        return ok, f"{valid.size / obs.depth.size:.0%} valid, median {median:.2f} m (metres, 0 = invalid)"

    def ground_truth():
        gt = sim.ground_truth(obs)
        return gt.instance.shape == obs.depth.shape and gt.instance.max() > 0, f"{len(np.unique(gt.instance))} ids"

    def turn():
        yaw0 = sim.state.yaw
        sim.step(Action.TURN_LEFT)
        turned = math.degrees(geometry.wrap_angle(sim.state.yaw - yaw0))
        return abs(turned - sim.turn_deg) < 1e-3, f"TURN_LEFT turned {turned:+.2f} deg (want +{sim.turn_deg})"

    def forward():
        p0, yaw = sim.state.position.copy(), sim.state.yaw
        moved = sim.step(Action.MOVE_FORWARD)
        step = sim.state.position - p0
        along = float(step @ geometry.yaw_forward(yaw))
        ok = moved.collided or abs(along - sim.forward_step_m) < 0.02
        return ok, f"moved {along:.3f} m along the heading (collided: {moved.collided})"

    def geodesic():
        sim.reset(episode)
        want = float(episode.info.get("geodesic_distance", math.nan))
        got = sim.geodesic_distance(sim.state.position, episode.goal.view_point_positions())
        return abs(got - want) <= 0.05 * want + 0.1, f"{got:.2f} m against the episode's {want:.2f} m"

    def goal_image():
        goal = sim.goal_observation(episode)
        seen = int((sim.ground_truth(goal).instance == int(episode.goal_object_id)).sum())
        return seen > 0, f"goal object {episode.goal_object_id} covers {seen} px of I^g"

    def oracle():
        r = run_episode(sim, OracleAgent(sim, episode, run_cfg.success_distance), episode, run_cfg)
        return r["success"] == 1.0, f"success {r['success']:.0f} in {r['steps']} steps, {r['distance_to_goal']:.2f} m"

    for name, test in (("frames: shapes and dtypes", frames), ("depth in metres", depth_units),
                       ("ground truth for the oracle", ground_truth), ("TURN_LEFT is +turn_deg", turn),
                       ("MOVE_FORWARD is forward_step_m", forward), ("geodesic = info.geodesic_distance", geodesic),
                       ("goal image shows the goal object", goal_image), ("oracle episode succeeds", oracle)):
        check(name, test)
    return rows


def episode_file_check(root, split) -> tuple[str, bool, str]:
    """The user's episode file as our loader reads it: every episode finds its goal under habitat-lab's
    goal key, and how many episodes have a category that we map to none of our classes (they are skipped)."""
    from collections import Counter

    from splatsearch.errors import UserError
    from splatsearch.sim.episodes import load_episodes
    from splatsearch.sim.habitat import class_of

    name = "episode file: every goal found"
    try:
        episodes = load_episodes(root, split)
    except UserError as e:
        return name, False, str(e)
    unsupported = Counter(e.object_category for e in episodes if class_of(e.object_category) is None)
    skipped = f"; {sum(unsupported.values())} skipped, category not ours: " + ", ".join(
        f"{c} ({n})" for c, n in sorted(unsupported.items())) if unsupported else ""
    return name, True, f"{len(episodes)} episodes, each with its goal{skipped}"


def check_habitat(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config
    from splatsearch.runner import NavigateConfig, RunConfig
    from splatsearch.sim import make_simulator
    from splatsearch.sim.episodes import episode_at

    cfg = load_config(NavigateConfig, "navigate", args.config, args.overrides)
    file_row = episode_file_check(args.episodes, args.split)
    ep = episode_at(args.episodes, args.split, args.index)
    sim = make_simulator(args.scene or ep.scene_id, cfg.sim, "habitat", ep.scene_dataset_config,
                         None if args.scene else args.scenes_dir)
    try:
        rows = [file_row, *checks(sim, ep, RunConfig(cfg.sim, cfg.success_distance, "habitat", args.scenes_dir))]
    finally:
        sim.close()
    width = max(len(r[0]) for r in rows)
    print(f"habitat adapter on {ep.scene_id}, episode {ep.episode_id}\n{'check'.ljust(width)} | result | detail")
    for name, ok, detail in rows:
        print(f"{name.ljust(width)} | {'PASS' if ok else 'FAIL'}   | {detail}")
    failed = sum(not ok for _, ok, _ in rows)
    print(f"{len(rows) - failed} of {len(rows)} checks pass")
    return 1 if failed else 0
