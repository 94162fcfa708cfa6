"""``splatsearch episodes generate|show``: InstanceImageNav episodes in embedded homes."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from splatsearch.errors import UserError
from splatsearch.sim import SimConfig
from splatsearch.sim.episode_generation import EpisodeConfig


@dataclass
class EpisodesCommandConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    episodes: EpisodeConfig = field(default_factory=EpisodeConfig)


def home_split(split: str) -> str:
    """val_hard re-samples the goal images of val's homes (as HM3D-val-hard does with HM3D-val)."""
    return "val" if split == "val_hard" else split


def generate(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config

    cfg = load_config(EpisodesCommandConfig, "episodes", args.config, args.overrides)
    total = write_split(Path(args.out), args.split, args.scenes, args.per_scene, args.seed, cfg)
    print(f"wrote {total} episodes to {Path(args.out) / args.split}")
    return 0


def write_split(root: Path, split: str, scenes: range, per_scene: int, seed: int, cfg: EpisodesCommandConfig) -> int:
    """``root/<split>/content/<home>.json.gz`` for each home of ``scenes``; resumes (a home's file is
    deterministic in its home, split, count and seed, so a finished one is kept). Returns the episodes written."""
    from tqdm import tqdm

    from splatsearch.sim.episode_generation import generate_scene_episodes
    from splatsearch.sim.episodes import save_scene_episodes, scene_basename, write_split_index
    from splatsearch.sim.scene import SPLITS

    if split not in SPLITS:
        raise UserError(f"unknown split {split!r}; choose one of {SPLITS}")
    _record_or_check(root / split, cfg, per_scene, seed)
    write_split_index(root, split)
    total = 0
    for index in tqdm(scenes, desc=f"{split} homes"):
        scene_id = f"embedded/{home_split(split)}/{index}"
        path = root / split / "content" / f"{scene_basename(scene_id)}.json.gz"
        if path.exists():
            continue
        eps = generate_scene_episodes(scene_id, split, per_scene, seed, cfg.sim, cfg.episodes)
        save_scene_episodes(eps, path)
        total += len(eps)
    return total


def _record_or_check(folder: Path, cfg: EpisodesCommandConfig, per_scene: int, seed: int) -> None:
    """A split folder's config and arguments, recorded by its first run; a rerun (which resumes, keeping the
    homes already written) with others is refused, naming them."""
    from splatsearch.config import check_resume, check_resume_args, save_config

    check_resume(folder / "episodes_config.yaml", cfg)
    check_resume_args(folder, "episodes_args.yaml", {"per_scene": per_scene, "seed": seed})
    save_config(cfg, folder, "episodes_config.yaml")


def write_twins(root: Path, split: str, twin: str, scenes: range, per_scene: int, seed: int,
                cfg: EpisodesCommandConfig) -> int:
    """``root/val`` and ``root/val_hard``, the second re-sampling the first's goal images episode by episode
    (:func:`~splatsearch.sim.episode_generation.generate_twins`), one content file per home in each; resumes
    (a home whose two files exist is kept). Returns the val episodes written."""
    from tqdm import tqdm

    from splatsearch.sim.episode_generation import generate_twins
    from splatsearch.sim.episodes import save_scene_episodes, scene_basename, write_split_index

    if (split, twin) != ("val", "val_hard"):
        raise UserError(f"a protocol split can only be val_hard re-sampled from val (got {twin} twin_of {split})")
    for s in (split, twin):
        _record_or_check(root / s, cfg, per_scene, seed)
        write_split_index(root, s)
    total = 0
    for index in tqdm(scenes, desc=f"{split} + {twin} homes"):
        scene_id = f"embedded/{split}/{index}"
        paths = [root / s / "content" / f"{scene_basename(scene_id)}.json.gz" for s in (split, twin)]
        if all(p.exists() for p in paths):
            continue
        val, hard = generate_twins(scene_id, per_scene, seed, cfg.sim, cfg.episodes)
        save_scene_episodes(hard, paths[1])
        save_scene_episodes(val, paths[0])
        total += len(val)
    return total


def protocol(args: argparse.Namespace) -> int:
    """Every split of the protocol's sets (``--sets``, default all) under ``<out>/<set>/<split>``, each
    checked against the protocol's hash; a mismatch is an error naming the split (the bench refuses it).
    A protocol that ships its episodes (version 2 on) is copied from them; ``--regenerate`` generates them
    on this machine instead, which tells whether this machine's generator reproduces the shipped ones."""
    from splatsearch.config import load_config
    from splatsearch.protocol import load_protocol, set_folder, split_episodes

    proto = load_protocol(args.protocol)
    names = [s for s in args.sets.split(",") if s] if args.sets else list(proto.sets)
    generate_here = args.regenerate or proto.episodes is None
    # the protocol's episode preset (read only when they are generated here)
    cfg = load_config(EpisodesCommandConfig, "episodes", proto.generator) if generate_here else None
    rows = ["| set | split | homes | per home | seed | episodes | sha256 | protocol's |", "|" + "---|" * 8]
    bad = []
    for name in names:
        specs = proto.split_specs(name)
        twins = {spec.twin_of: split for split, spec in specs.items() if spec.twin_of}
        for split, spec in specs.items():
            if not generate_here:
                copy_split(set_folder(proto.episodes, name) / split, set_folder(args.out, name) / split)
            elif split in twins:
                write_twins(set_folder(args.out, name), split, twins[split], spec.scenes, spec.per_scene, spec.seed,
                            cfg)
            elif not spec.twin_of:
                write_split(set_folder(args.out, name), split, spec.scenes, spec.per_scene, spec.seed, cfg)
        for split, spec in specs.items():
            episodes, got = split_episodes(args.out, name, split)
            ok = got == spec.sha256
            bad += [] if ok else [f"{name}/{split}"]
            rows.append(f"| {name} | {split} | {spec.scenes.start}:{spec.scenes.stop} | {spec.per_scene} | "
                        f"{spec.seed} | {len(episodes)} | {got[:12]} | "
                        f"{'same' if ok else 'DIFFERS ' + spec.sha256[:12]} |")
    print("\n".join(rows))
    if bad and not generate_here:
        raise UserError(f"the episodes of {', '.join(bad)} under {args.out} differ from {proto.path}'s: the folder "
                        f"held other files before, or {proto.episodes} was edited; write them into an empty folder "
                        "from a clean checkout")
    if bad:
        shipped = (f"; the protocol's own episodes ship in {proto.episodes}: write them without --regenerate"
                   if proto.episodes else "")
        raise UserError(f"the episodes of {', '.join(bad)} under {args.out} differ from {proto.path}'s: this machine's "
                        "generator is not the one that froze the protocol (another version of the code or of its "
                        f"libraries, or another machine), and `navigate bench --protocol` will refuse them{shipped}")
    print(f"wrote the protocol's episodes under {args.out}; every split matches {proto.path}")
    return 0


def copy_split(src: Path, dst: Path) -> None:
    """A shipped split folder copied to ``dst`` whole (through a temporary folder, so that a stopped copy
    leaves nothing half-written); a ``dst`` that exists is kept, and the caller's hash check judges it."""
    import shutil

    if dst.exists():
        return
    if not (src / "content").is_dir():
        raise UserError(f"{src} holds no content/ folder of episodes: restore it from the checkout")
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp)
    tmp.rename(dst)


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
        sim = make_simulator(scene_id, cfg.sim, args.sim, eps[0].scene_dataset_config, args.scenes_dir)
        try:
            hard = resample(sim, eps, cfg.episodes, np.random.default_rng([args.seed, i]))
        finally:
            sim.close()
        save_scene_episodes(hard, path)
        total += len(hard)
    print(f"wrote {total} val_hard episodes to {root / 'val_hard'}")
    return 0


def select(args: argparse.Namespace) -> int:
    """The episodes of ``--split`` named by ``--ids`` (``scene#episode_id``, the form `perception goal-class`
    and the bench's rows name them; a comma list or ``@FILE``, one a line) as a dataset of their own, one
    content file per scene under ``<out>/<split>``; an id that is not there is an error naming it."""
    from collections import defaultdict

    from splatsearch.sim.episodes import load_episodes, save_scene_episodes, scene_basename, write_split_index

    text = Path(args.ids[1:]).read_text() if args.ids.startswith("@") else args.ids.replace(",", "\n")
    wanted = [line.strip() for line in text.splitlines() if line.strip()]
    if not wanted:
        raise UserError(f"--ids {args.ids!r} names no episode")
    episodes = {f"{ep.scene_id}#{ep.episode_id}": ep for ep in load_episodes(args.episodes, args.split)}
    if missing := [i for i in wanted if i not in episodes]:
        raise UserError(f"{args.episodes} ({args.split}) holds no episode {', '.join(missing)} "
                        f"(ids are scene#episode_id, e.g. {next(iter(episodes), 'embedded/val/0#0')})")
    by_scene = defaultdict(list)
    for i in dict.fromkeys(wanted):
        by_scene[episodes[i].scene_id].append(episodes[i])
    root = Path(args.out)
    write_split_index(root, args.split)
    for scene_id, eps in by_scene.items():
        save_scene_episodes(eps, root / args.split / "content" / f"{scene_basename(scene_id)}.json.gz")
    print(f"wrote {sum(map(len, by_scene.values()))} {args.split} episodes of {len(by_scene)} homes to "
          f"{root / args.split}")
    return 0


def show(args: argparse.Namespace) -> int:
    from splatsearch.pictures import episode_picture, episode_title, save_rgb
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
