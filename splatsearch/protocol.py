"""The bench protocol (``configs/bench/protocol.yaml``): frozen sets of val homes with their episodes,
the settings every table runs at, and the paper's tables.

- ``tune``: where every choice is made; ``test``: reporting only, never used for a choice.
- Each set's splits (val, val_hard) are generated from (homes, episodes per home, seed) and pinned by
  :func:`~splatsearch.sim.episodes.episodes_sha256`, so a bench on another machine runs the same episodes
  or refuses to run.
- Since version 2 the episode files themselves ship beside the protocol (``episodes:``, a folder laid out
  as ``episodes protocol --out`` writes it): version 1 only pinned their hashes, and on another machine
  the same code generated other episodes (docs/bench.md, "Protocol versions").
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from splatsearch.cli import parse_range
from splatsearch.config import CONFIG_ROOT
from splatsearch.errors import UserError

#: The protocol file shipped with the presets.
PROTOCOL_FILE = CONFIG_ROOT / "bench" / "protocol.yaml"


@dataclass(frozen=True)
class SplitSpec:
    """One split of a set: ``episodes generate --split S --scenes A:B --per-scene K --seed N`` and its hash.
    ``twin_of`` (version 4 on): the split whose episodes this one re-samples the goal images of (val_hard of
    val, as the paper builds HM3D-val-hard), so every episode has a twin there with the same start and goal
    object; ``count``: the episodes the split holds, where generation drops some (a goal with no hard image)."""

    split: str
    scenes: range
    per_scene: int
    seed: int
    sha256: str
    twin_of: str | None = None
    count: int | None = None

    @property
    def episodes(self) -> int:
        return len(self.scenes) * self.per_scene if self.count is None else self.count


@dataclass(frozen=True)
class Table:
    """A paper table: its agents, the agent each is paired against, and the set it reports on by default."""

    name: str
    set: str
    baseline: str
    agents: tuple[str, ...]


@dataclass(frozen=True)
class Protocol:
    version: int
    path: Path
    sets: dict[str, dict[str, SplitSpec]]  # set -> split -> spec
    purposes: dict[str, str]
    config: str  # the navigate preset of every table
    agent_set: tuple[str, ...]  # agent overrides of every table
    tables: dict[str, Table] = field(default_factory=dict)
    episodes: Path | None = None  # the shipped episode files (version 2 on), or None: generate them
    generator: str = "default"  # the configs/episodes preset that generates them (version 4: protocol_v4)

    def split_specs(self, set_name: str) -> dict[str, SplitSpec]:
        if set_name not in self.sets:
            raise UserError(f"{self.path}: no set {set_name!r}; its sets: {sorted(self.sets)}")
        return self.sets[set_name]

    def table(self, name: str) -> Table:
        if name not in self.tables:
            raise UserError(f"{self.path}: no table {name!r}; its tables: {sorted(self.tables)}")
        return self.tables[name]


def load_protocol(path: str | os.PathLike | None = None) -> Protocol:
    """Read a protocol file (default: :data:`PROTOCOL_FILE`); a missing or malformed field is a UserError."""
    p = Path(path) if path is not None else PROTOCOL_FILE
    if not p.is_file():
        raise UserError(f"protocol file {p} does not exist (the shipped one is {PROTOCOL_FILE})")
    try:
        d = yaml.safe_load(p.read_text())
        sets, purposes = {}, {}
        for name, s in d["sets"].items():
            purposes[name] = str(s.get("purpose", ""))
            specs = {split: v for split, v in s.items() if split != "purpose"}
            sets[name] = {split: _split_spec(split, v, specs) for split, v in specs.items()}
        tables = {str(k): Table(str(k), str(t["set"]), str(t["baseline"]), tuple(t["agents"]))
                  for k, t in (d.get("tables") or {}).items()}
        bench = d.get("bench") or {}
        proto = Protocol(int(d["version"]), p, sets, purposes, str(bench.get("config", "default")),
                         tuple(bench.get("agent_set") or ()), tables,
                         p.parent / str(d["episodes"]) if d.get("episodes") else None,
                         str(d.get("generator", "default")))
    except (KeyError, TypeError, ValueError, AttributeError, yaml.YAMLError) as e:
        raise UserError(f"{p} is not a bench protocol file ({type(e).__name__}: {e}); see {PROTOCOL_FILE}") from None
    if proto.episodes is not None and not proto.episodes.is_dir():
        raise UserError(f"{p} ships its episodes in {proto.episodes}, which does not exist: restore that folder "
                        "from the checkout")
    return proto


def protocol_of_cells(recorded: str | None, set_name: str, hashes: set[str]) -> Protocol:
    """The protocol a bench folder ran under: of its recorded file (where it still exists) and the shipped
    ones (``configs/bench/protocol*.yaml``: today's and earlier versions kept for their cells), the first whose
    set ``set_name`` holds episodes of ``hashes`` (the cells' episode hashes); else the recorded file, else
    today's."""
    shipped = sorted(PROTOCOL_FILE.parent.glob("protocol*.yaml"))
    candidates = [Path(recorded)] if recorded and Path(recorded).is_file() else []
    for path in [*candidates, *shipped]:
        proto = load_protocol(path)
        if set_name in proto.sets and hashes & {spec.sha256 for spec in proto.sets[set_name].values()}:
            return proto
    return load_protocol(candidates[0] if candidates else None)


def _split_spec(split: str, v: dict, specs: dict) -> SplitSpec:
    """A split of the protocol file; a twin takes its homes, count per home and seed from the split it twins."""
    twin = v.get("twin_of")
    src = specs[twin] if twin else v
    count = v.get("episodes")
    return SplitSpec(split, parse_range(str(src["scenes"])), int(src["per_scene"]), int(src["seed"]), str(v["sha256"]),
                     str(twin) if twin else None, int(count) if count is not None else None)


def set_folder(root: str | os.PathLike, set_name: str) -> Path:
    """Where ``episodes protocol --out ROOT`` writes a set: ``ROOT/<set>/<split>/content/*.json.gz``."""
    return Path(root) / set_name


def split_episodes(root: str | os.PathLike, set_name: str, split: str) -> tuple[list, str]:
    """The episodes of one split of a set folder and their :func:`~splatsearch.sim.episodes.episodes_sha256`."""
    from splatsearch.sim.episodes import episodes_sha256, load_episodes

    episodes = load_episodes(set_folder(root, set_name), split)
    return episodes, episodes_sha256(episodes)


def check_set_episodes(protocol: Protocol, root: str | os.PathLike, set_name: str, splits) -> None:
    """Refuse a set folder whose episodes differ from the protocol's (or that lacks a split)."""
    folder = set_folder(root, set_name)
    specs = protocol.split_specs(set_name)
    for split in splits:
        if split not in specs:
            raise UserError(f"{protocol.path}: set {set_name!r} has no split {split!r}; its splits: {sorted(specs)}")
        if not (folder / split).is_dir():
            raise UserError(f"{folder / split} does not exist: write the protocol's episodes with "
                            f"`splatsearch episodes protocol --out {root}`")
        _, got = split_episodes(root, set_name, split)
        if got != specs[split].sha256:
            raise UserError(f"the episodes of {folder / split} (sha256 {got[:12]}) are not the protocol's "
                            f"{set_name}/{split} ({specs[split].sha256[:12]}); write them again with "
                            f"`splatsearch episodes protocol --out {root}` into an empty folder")
