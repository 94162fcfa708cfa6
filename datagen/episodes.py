"""``splatsearch episodes generate|show``: InstanceImageNav episodes in embedded homes."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from splatsearch.errors import UserError
from splatsearch.sim.embedded import SimConfig
from splatsearch.sim.episode_generation import EpisodeConfig


@dataclass
class EpisodesCommandConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    episodes: EpisodeConfig = field(default_factory=EpisodeConfig)


def home_split(split: str) -> str:
    """val_hard re-samples the goal images of val's homes (as HM3D-val-hard does with HM3D-val)."""
    return "val" if split == "val_hard" else split


def generate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from splatsearch.config import load_config, save_config
    from splatsearch.sim.episode_generation import generate_scene_episodes
    from splatsearch.sim.episodes import save_scene_episodes, scene_basename, write_split_index
    from splatsearch.sim.scene import SPLITS

    if args.split not in SPLITS:
        raise UserError(f"unknown split {args.split!r}; choose one of {SPLITS}")
    cfg = load_config(EpisodesCommandConfig, "episodes", args.config, args.overrides)
    root = Path(args.out)
    save_config(cfg, root / args.split, "episodes_config.yaml")
    write_split_index(root, args.split)
    total = 0
    for index in tqdm(args.scenes, desc=f"{args.split} homes"):
        scene_id = f"embedded/{home_split(args.split)}/{index}"
        path = root / args.split / "content" / f"{scene_basename(scene_id)}.json.gz"
        if path.exists():  # resume: scenes are deterministic, a finished one is kept
            continue
        eps = generate_scene_episodes(scene_id, args.split, args.per_scene, args.seed, cfg.sim, cfg.episodes)
        save_scene_episodes(eps, path)
        total += len(eps)
    print(f"wrote {total} episodes to {root / args.split}")
    return 0


def resample_hard(args: argparse.Namespace) -> int:
    """The paper's val-hard from val episodes (ours or habitat-lab's), goal images re-sampled in each scene's
    simulator (``--sim``): one content file per scene under ``<out>/val_hard``; resumes."""
    from collections import defaultdict

    import numpy as np
    from tqdm import tqdm

    from splatsearch.config import load_config, save_config
    from splatsearch.sim import make_simulator
    from splatsearch.sim.episode_generation import resample_hard as resample
    from splatsearch.sim.episodes import load_episodes, save_scene_episodes, scene_basename, write_split_index

    cfg = load_config(EpisodesCommandConfig, "episodes", args.config, args.overrides)
    root = Path(args.out)
    save_config(cfg, root / "val_hard", "episodes_config.yaml")
    write_split_index(root, "val_hard")
    by_scene = defaultdict(list)
    for ep in load_episodes(args.episodes, args.split):
        by_scene[ep.scene_id].append(ep)
    total = 0
    for i, (scene_id, eps) in enumerate(tqdm(sorted(by_scene.items()), desc="scenes")):
        path = root / "val_hard" / "content" / f"{scene_basename(scene_id)}.json.gz"
        if path.exists():  # resume: a finished scene is kept
            continue
        sim = make_simulator(scene_id, cfg.sim, args.sim, eps[0].scene_dataset_config)
        try:
            hard = resample(sim, eps, cfg.episodes, np.random.default_rng([args.seed, i]))
        finally:
            sim.close()
        save_scene_episodes(hard, path)
        total += len(hard)
    print(f"wrote {total} val_hard episodes to {root / 'val_hard'}")
    return 0


def show(args: argparse.Namespace) -> int:
    from navigate.visualize import episode_picture, episode_title, save_rgb
    from splatsearch.sim import make_simulator
    from splatsearch.sim.episodes import episode_at, render_goal_image

    ep = episode_at(args.episodes, args.split, args.index)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sim = make_simulator(ep.scene_id)
    goal = render_goal_image(sim, ep)
    stem = f"{ep.scene_id.replace('/', '_')}_ep{ep.episode_id}"
    save_rgb(out / f"{stem}_goal.png", goal)
    save_rgb(out / f"{stem}_map.png", episode_picture(sim, ep, title=episode_title(ep)))
    print(f"{ep.object_category} (object {ep.goal_object_id}) in {ep.scene_id}: "
          f"{out / (stem + '_goal.png')}, {out / (stem + '_map.png')}")
    sim.close()
    return 0
