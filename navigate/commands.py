"""``splatsearch navigate run``: IIN episodes with an agent preset, resumable and shardable."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from splatsearch.cli import add_config_args, parse_shard
from splatsearch.sim.embedded import SimConfig

from .metrics import SUCCESS_DISTANCE

AGENTS = ("oracle",)


@dataclass
class NavigateConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    success_distance: float = SUCCESS_DISTANCE


def make_agent_factory(name: str, cfg: NavigateConfig):
    """``sim -> agent`` for an agent preset name."""
    if name == "oracle":
        from .oracle import OracleAgent

        return lambda sim: OracleAgent(sim, cfg.success_distance)
    raise ValueError(f"unknown agent {name!r}; available: {AGENTS}")


def select(episodes: list, shard: tuple[int, int] | None, limit: int | None) -> list:
    if shard is not None:
        i, n = shard
        episodes = episodes[i::n]
    return episodes[:limit] if limit is not None else episodes


def run(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config, save_config
    from splatsearch.sim.episodes import load_episodes

    from .runner import RunConfig, run_episodes, write_summary
    from .visualize import save_rgb, topdown

    cfg = load_config(NavigateConfig, "navigate", args.config, args.overrides)
    factory = make_agent_factory(args.agent, cfg)
    episodes = select(load_episodes(args.episodes, args.split), args.shard, args.limit)
    out = Path(args.out)
    save_config(cfg, out)
    rows = run_episodes(episodes, factory, out, RunConfig(cfg.sim, cfg.success_distance))
    summary = write_summary(rows, out, f"{args.agent} on {args.episodes}")
    if args.pictures:
        _pictures(rows, episodes, out / "pictures", topdown, save_rgb)
    print(f"{args.agent}: {summary['episodes']} episodes, SR {summary['success_rate']:.3f}, SPL {summary['spl']:.3f} "
          f"({summary['errors']} errors) -> {out / 'summary.json'}")
    return 0


def _pictures(rows, episodes, folder: Path, topdown, save_rgb) -> None:
    from splatsearch.sim import EmbeddedSimulator

    folder.mkdir(parents=True, exist_ok=True)
    by_key = {f"{e.scene_id}#{e.episode_id}": e for e in episodes}
    sims = {}
    for r in rows:
        ep = by_key.get(f"{r['scene_id']}#{r['episode_id']}")
        if ep is None or "trajectory" not in r:
            continue
        sim = sims.setdefault(ep.scene_id, EmbeddedSimulator(ep.scene_id))
        save_rgb(folder / f"{ep.scene_id.replace('/', '_')}_ep{ep.episode_id}.png",
                 topdown(sim, ep, [[x, 0.0, z] for x, z in r["trajectory"]]))
    for s in sims.values():
        s.close()


def register(sub) -> None:
    p = sub.add_parser("navigate", help="run Instance Image Goal Navigation episodes")
    s = p.add_subparsers(dest="navigate_command", metavar="ACTION", required=True)
    r = s.add_parser("run", help="run an agent over an episode set (episodes.jsonl, summary.json, summary.md)")
    r.add_argument("--agent", default="oracle", help=f"agent preset: {', '.join(AGENTS)}")
    r.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    r.add_argument("--split", default=None, help="split inside a dataset folder (default: all)")
    r.add_argument("--out", required=True)
    r.add_argument("--shard", type=parse_shard, default=None, help="i/n: run every n-th episode from i")
    r.add_argument("--limit", type=int, default=None, help="at most N episodes (after sharding)")
    r.add_argument("--pictures", action="store_true", help="a top-down picture per episode")
    add_config_args(r, "navigate", "default")
    r.set_defaults(func=run)
