"""``splatsearch navigate run|bench``: IIN episodes with an agent preset, resumable and shardable."""

from __future__ import annotations

import argparse
from pathlib import Path

from splatsearch.agents import AgentFactory, is_agent_name, load_agent_config, preset_names
from splatsearch.cli import add_config_args, add_scenes_dir_arg, parse_shard, positive_int
from splatsearch.errors import UserError
from splatsearch.executors import LOCAL, Executor, add_executor_args, executor_from_args
from splatsearch.runner import NavigateConfig
from splatsearch.sim import SCENES_DIR, SIMULATORS
from splatsearch.sim.scene import SPLITS

from . import replay, views
from .tables import DOC_BEGIN, DOC_END, doc_markers


def _navigate_config(args: argparse.Namespace) -> NavigateConfig:
    from splatsearch.config import load_config

    cfg = load_config(NavigateConfig, "navigate", args.config, args.overrides)
    if args.sim is not None:
        cfg.simulator = args.sim
    return cfg


def agent_names() -> list[str]:
    return ["oracle"] + preset_names()


def make_agent_factory(name: str, cfg: NavigateConfig, checkpoint: str | None = None, agent_overrides=()):
    """``(sim, episode) -> agent``: the A* oracle, or an agent preset of configs/agent/."""
    if name == "oracle":
        from splatsearch.oracle_agent import OracleFactory

        return OracleFactory(cfg.success_distance)
    return AgentFactory(name, checkpoint, agent_overrides)


def select(episodes: list, shard: tuple[int, int] | None, limit: int | None) -> list:
    if shard is not None:
        i, n = shard
        episodes = episodes[i::n]
    return episodes[:limit] if limit is not None else episodes


def run_agent(name: str, episodes: list, out: Path, cfg: NavigateConfig, source: dict, checkpoint=None,
              agent_overrides=(), pictures: bool = False, executor: Executor = LOCAL, animation: bool = False,
              scenes_dir: str = SCENES_DIR, rerun: str | None = None) -> dict:
    """Run one agent preset over ``episodes`` into ``out``; returns the summary. ``source``: the episode
    set they were selected from (``sha256``, ``episodes``) and the selection (``shard``, ``limit``), for the
    cell's provenance; a resume with other configs, checkpoint or episode set is refused."""
    from splatsearch.config import save_config, to_dict
    from splatsearch.runner import RunConfig, read_results, run_episodes, write_summary

    from . import provenance

    factory = make_agent_factory(name, cfg, checkpoint, agent_overrides)
    agent_cfg = factory.agent_cfg if isinstance(factory, AgentFactory) else None
    used_checkpoint = factory.checkpoint if agent_cfg is not None and agent_cfg.use_vcicn else None
    cell = provenance.describe(name, source["sha256"], source["episodes"], to_dict(cfg),
                               None if agent_cfg is None else to_dict(agent_cfg), used_checkpoint,
                               {k: source[k] for k in ("shard", "limit", "skipped_categories") if k in source})
    jsonl = out / "episodes.jsonl"
    provenance.record_run(out, cell, len(read_results(jsonl)) if jsonl.exists() else 0)
    save_config(cfg, out)
    if agent_cfg is not None:
        save_config(agent_cfg, out, "agent_config.yaml")
    recording = None
    if rerun:
        from splatsearch.recording import RecordingFactory, RunRecording

        if executor.kind != "local" or executor.num_workers != 1:
            raise UserError("--rerun records in this process: run with --num-workers 1 and --executor local")
        recording = RunRecording(rerun)
        factory = RecordingFactory(factory, recording)
    try:
        rows = run_episodes(episodes, factory, out, RunConfig(cfg.sim, cfg.success_distance, cfg.simulator,
                                                              scenes_dir),
                            executor=executor, label=f"{name} {out.name}" if out.name in SPLITS else name)
    finally:
        if recording is not None:
            print(f"wrote {recording.close()} (open it with: rerun {rerun})")
    provenance.finish_run(out)
    if pictures or animation:
        from splatsearch.pictures import save_episode_pictures

        save_episode_pictures(rows, episodes, out / "pictures", animation, name, cfg.simulator, scenes_dir)
    return write_summary(rows, out, f"{name}")


def _episodes(root, split: str | None, args: argparse.Namespace, simulator: str) -> tuple[list, dict]:
    """The episodes a run takes (sharded, limited) and the ``source`` record of :func:`run_agent`. With
    habitat, an episode whose category maps to none of our classes is skipped, and the skipped are counted."""
    import sys
    from collections import Counter

    from splatsearch.sim.episodes import episodes_sha256, load_episodes

    every = load_episodes(root, split)
    source = {"sha256": episodes_sha256(every), "episodes": len(every), "shard": args.shard, "limit": args.limit}
    if simulator == "habitat":
        from splatsearch.sim.habitat import class_of

        skipped = Counter(e.object_category for e in every if class_of(e.object_category) is None)
        if skipped:
            print(f"skipping {sum(skipped.values())} of {len(every)} episodes whose category is none of ours: "
                  + ", ".join(f"{c} ({n})" for c, n in sorted(skipped.items())), file=sys.stderr)
            every = [e for e in every if e.object_category not in skipped]
            source["skipped_categories"] = dict(skipped)
    return select(every, args.shard, args.limit), source


def run(args: argparse.Namespace) -> int:
    executor = executor_from_args(args)
    cfg = _navigate_config(args)
    episodes, source = _episodes(args.episodes, args.split, args, cfg.simulator)
    s = run_agent(args.agent, episodes, Path(args.out), cfg, source, args.checkpoint, args.agent_overrides,
                  args.pictures, executor, args.animation, args.scenes_dir, args.rerun)
    print(f"{args.agent}: {s['episodes']} episodes, SR {s['success_rate']:.3f}, SPL {s['spl']:.3f} "
          f"({s['errors']} errors) -> {Path(args.out) / 'summary.json'}")
    uses_vcicn = args.agent != "oracle" and load_agent_config(args.agent, args.agent_overrides).use_vcicn
    if uses_vcicn and "vcicn_calls" in s:
        print(f"VCICN completed the views of {s['vcicn_calls']} NVSM calls in {s['vcicn_episodes']} of "
              f"{s['episodes']} episodes ({s['vcicn_failures']} failed: the robot's own view was scored)"
              + ("; it was never called: no candidate of the goal's class was due for NVSM" if not s["vcicn_calls"]
                 else ""))
    if s["module_s_per_step"]:
        from splatsearch.runner import module_table

        print(module_table(s))
    return 0


def _check_agents(agents: list[str]) -> None:
    unknown = [a for a in agents if a != "oracle" and not is_agent_name(a)]
    if unknown:
        raise UserError(f"unknown agent(s) {', '.join(unknown)}; choose from {', '.join(agent_names())}")


def bench(args: argparse.Namespace) -> int:
    """The paper's Table II/III layout: SR and SPL per agent and split, with 95% intervals. With
    ``--protocol SET`` (or ``--table``), the protocol's episodes of that set, checked against its hashes,
    at the protocol's settings; ``--table`` also takes the table's agents and baseline."""
    import json

    from splatsearch.atomic import atomic_write_text
    from splatsearch.protocol import check_set_episodes, load_protocol, set_folder

    executor = executor_from_args(args)
    root, table = args.episodes, None
    if args.protocol or args.table:
        proto = load_protocol(args.protocol_file)
        table = proto.table(args.table) if args.table else None
        set_name = args.protocol or table.set
        args.agents = args.agents or ",".join(table.agents if table else ())
        args.splits = args.splits or ",".join(proto.split_specs(set_name))
        if args.config == "default":
            args.config = proto.config
        args.agent_overrides = [*proto.agent_set, *args.agent_overrides]
        check_set_episodes(proto, root, set_name, args.splits.split(","))
        root = set_folder(root, set_name)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        atomic_write_text(Path(args.out) / "bench.json", json.dumps(
            {"protocol": set_name, "protocol_version": proto.version, "protocol_file": str(proto.path),
             "table": args.table}, indent=2))
    args.agents = args.agents or DEFAULT_AGENTS
    args.splits = args.splits or "val,val_hard"
    agents, splits = args.agents.split(","), args.splits.split(",")
    _check_agents(agents)
    cfg = _navigate_config(args)
    for split in splits:
        episodes, source = _episodes(root, split, args, cfg.simulator)
        for name in agents:
            run_agent(name, episodes, Path(args.out) / name / split, cfg, source, args.checkpoint,
                      args.agent_overrides, executor=executor, scenes_dir=args.scenes_dir)
    return report(args)


def report(args: argparse.Namespace) -> int:
    """Write (and print) the bench's tables from the cells under ``--out``; with ``--doc``, also
    into that page between its bench markers. The table (II or III) comes from ``--table``, or from the
    ``bench.json`` that ``navigate bench --table`` left in the folder; its baseline, agents and set from the
    protocol. A table whose cells lack some of the set's episodes says so at its top, and ``--doc`` refuses it."""
    import json

    from splatsearch.protocol import load_protocol, protocol_of_cells

    from .tables import update_doc, write_bench_tables

    out = Path(args.out)
    meta = json.loads((out / "bench.json").read_text()) if (out / "bench.json").is_file() else {}
    table = args.table or meta.get("table")
    protocol_file = meta.get("protocol_file")
    expected, table_agents, default = None, (), BASELINE
    if table:
        hashes = {json.loads(p.read_text()).get("episodes_sha256") for p in out.glob("*/*/provenance.json")}
        proto = protocol_of_cells(protocol_file, meta.get("protocol") or load_protocol().table(table).set, hashes)
        spec = proto.table(table)
        default, table_agents = spec.baseline, spec.agents
        expected = proto.split_specs(meta.get("protocol") or spec.set)
    baseline = args.baseline or default
    name = "table" if baseline == default else f"table_vs_{baseline}"
    md, lacking = write_bench_tables(
        out, [a for a in args.agents.split(",") if a], [s for s in args.splits.split(",") if s], baseline,
        [Path(d) for d in args.pool], table, args.allow_mixed, name, expected, table_agents)
    print(md)
    if args.doc:
        if lacking:
            raise UserError(f"{args.doc}: not writing Table {table} from partial cells ({'; '.join(lacking)}); run "
                            f"`navigate bench --table {table}` until every cell is whole (it resumes)")
        update_doc(Path(args.doc), md, table)
        print(f"rewrote the bench tables in {args.doc}")
    return 0


BASELINE = "frontier_greedy"  # the agent every other is paired against by default (the paper's Mod-IIN)
DEFAULT_AGENTS = "splatsearch,no_nvsm,no_vcicn,no_scs,no_vcs,frontier_greedy,oracle"


def _common(p) -> None:
    p.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    p.add_argument("--out", required=True, help="run folder (episodes.jsonl, summary.json, summary.md); resumes")
    p.add_argument("--checkpoint", default=None, help="VCICN diffusers folder (from train/finetune.py); default: "
                                                      "the one shipped in splatsearch/models/vcicn_embedded")
    p.add_argument("--shard", type=parse_shard, default=None, help="i/n: run every n-th episode from i")
    p.add_argument("--limit", type=positive_int, default=None, help="at most N episodes per split (after sharding)")
    add_executor_args(p, "episode")
    p.add_argument("--sim", choices=SIMULATORS, default=None,
                   help="embedded (the default) or habitat: the episodes' HM3D scenes through habitat-sim")
    add_scenes_dir_arg(p)
    p.add_argument("--agent-set", dest="agent_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override an agent config field, e.g. --agent-set nvsm.radius_m=1.0")
    add_config_args(p, "navigate", "default", "splatsearch.runner:NavigateConfig")


def _report_args(p) -> None:
    p.add_argument("--baseline", default=None,
                   help="every agent's SR and SPL minus this agent's over the same episodes, with paired 95%% "
                        f"intervals (default: --table's, else {BASELINE})")
    p.add_argument("--table", default=None, choices=("II", "III"),
                   help="the paper's table: its agents, baseline and (without --protocol) set, from the protocol; "
                        "the report puts the paper's numbers beside ours")
    p.add_argument("--allow-mixed", action="store_true",
                   help="tabulate cells of different code versions or navigate configs, listing them under the "
                        "table (cells of different episode sets are refused always)")
    p.add_argument("--doc", default=None, help=f"also write the tables into this page between {DOC_BEGIN} and "
                                               f"{DOC_END}, or with a table (II, III) between "
                                               f"{doc_markers('II')[0]} and {doc_markers('II')[1]} and so on, "
                                               "so that one page holds both (e.g. docs/bench.md)")


def register_navigate(sub) -> None:
    p = sub.add_parser("navigate", help="run Instance Image Goal Navigation episodes")
    s = p.add_subparsers(dest="navigate_command", metavar="ACTION", required=True)
    r = s.add_parser("run", help="run an agent over an episode set (episodes.jsonl, summary.json, summary.md)")
    r.add_argument("--agent", default="splatsearch",
                   help=f"oracle, or a preset of configs/agent/: {', '.join(agent_names()[1:])} "
                        "(default: splatsearch); "
                        "PRESET@oracle gives it oracle perception (the simulator's masks and classes)")
    r.add_argument("--split", default=None, help="split inside a dataset folder (default: all)")
    r.add_argument("--pictures", action="store_true", help="a top-down picture per episode")
    r.add_argument("--animation", action="store_true", help="also an animated GIF of each trajectory")
    r.add_argument("--rerun", metavar="FILE.rrd", default=None,
                   help="also record the episodes run now as a Rerun recording (RGB-D per step, the maps, D_O's "
                        "candidates, NVSM's views and VCICN's fills; pip install -e '.[rerun]'; open: rerun FILE.rrd)")
    _common(r)
    r.set_defaults(func=run)
    b = s.add_parser("bench", help="Table II/III: SR and SPL per agent and split with 95%% intervals")
    b.add_argument("--agents", default="", help="comma list of agents (as --agent of navigate run) (default: "
                                                "--table's, else " + DEFAULT_AGENTS + ")")
    b.add_argument("--splits", default="", help="comma list of splits (default: the protocol set's, else val,val_hard)")
    b.add_argument("--protocol", default=None, metavar="SET",
                   help="a set of the bench protocol (tune or test): --episodes is then the folder that "
                        "`splatsearch episodes protocol --out` wrote, checked against the protocol's hashes, and "
                        "--config / --agent-set default to the protocol's bench settings")
    b.add_argument("--protocol-file", default=None, help="a protocol file (default: configs/bench/protocol.yaml)")
    _report_args(b)
    _common(b)
    b.set_defaults(func=bench, pool=[])
    t = s.add_parser("report", help="the bench's tables from the finished cells under --out, without running; "
                                    "--doc rewrites them in a page (docs/bench.md)")
    t.add_argument("--out", required=True, help="a navigate bench --out folder")
    t.add_argument("--agents", default="", help="row order (default: every agent found)")
    t.add_argument("--splits", default="", help="column order (default: every split found)")
    t.add_argument("--pool", action="append", default=[], metavar="DIR",
                   help="another bench --out folder (another episode set) whose cells are pooled with --out's, "
                        "each episode paired within its own folder; repeatable; writes no table files")
    _report_args(t)
    t.set_defaults(func=report)
    c = s.add_parser("replay-check", help="whether two bench folders hold the same rows for the same agent, split "
                                          "and episode (outcome fields, not timings): a reproducibility check")
    c.add_argument("--out", required=True, help="a navigate bench --out folder")
    c.add_argument("--against", required=True, help="another bench folder (another machine, commit or protocol "
                                                    "version) with cells of the same agents and splits")
    c.set_defaults(func=replay.replay_check)

    _views_parser(s)


def _views_parser(s) -> None:
    v = s.add_parser("views", help="what FEM sees of an episode's goal through NVSM: map, VCICN and simulator views")
    v.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    v.add_argument("--split", default=None, help="split inside a dataset folder (default: all)")
    v.add_argument("--index", type=int, default=0, help="episode index within the split")
    v.add_argument("--agent", default="splatsearch", help="splatsearch or one of its ablation presets")
    v.add_argument("--checkpoint", default=None, help="VCICN diffusers folder: adds VCICN's completions")
    v.add_argument("--max-calls", type=positive_int, default=3, help="NVSM calls on the goal instance to picture")
    v.add_argument("--out", required=True, help="folder for the pictures")
    v.add_argument("--agent-set", dest="agent_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override an agent config field, e.g. --agent-set nvsm.radius_m=1.0")
    add_config_args(v, "navigate", "default", "splatsearch.runner:NavigateConfig")
    v.set_defaults(func=views.views)
