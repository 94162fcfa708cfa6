"""``splatsearch navigate replay-check``: whether two bench folders' cells hold the same rows.

The same agent on the same episode should give the same row on any machine, at any protocol version
whose episodes it cannot tell apart. This compares the rows two folders hold for the same
``(agent, split, scene_id, episode_id)`` field by field, on what an episode's outcome is made of
(:data:`OUTCOME_FIELDS`: never timings), and tabulates how many are identical and which fields differ
where they are not. It reads no SR: it is a check of reproducibility, not a result.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from splatsearch.errors import UserError

#: What a row's outcome is made of (splatsearch.runner's rows); timings and per-module records are left out.
OUTCOME_FIELDS = ("object_category", "goal_object_id", "start_distance", "trajectory", "steps", "stop_reason",
                  "success", "spl", "distance_to_goal", "path_length")


def compare_cells(a: Path, b: Path) -> list[dict]:
    """One record per (agent, split) that both folders hold: ``both`` (episodes in both), ``same`` (rows
    equal on every outcome field) and ``differ`` (field -> rows where it differs)."""
    from splatsearch.runner import read_results

    out = []
    for f in sorted(a.glob("*/*/episodes.jsonl")):
        agent, split = f.parent.parent.name, f.parent.name
        other = b / agent / split / "episodes.jsonl"
        if not other.is_file():
            continue
        theirs = {(r["scene_id"], r["episode_id"]): r for r in read_results(other)}
        pairs = [(r, theirs[k]) for r in read_results(f) if (k := (r["scene_id"], r["episode_id"])) in theirs]
        differ: dict[str, int] = {}
        same = 0
        for mine, their in pairs:
            fields = [k for k in OUTCOME_FIELDS if mine.get(k) != their.get(k)]
            same += not fields
            for k in fields:
                differ[k] = differ.get(k, 0) + 1
        out.append({"agent": agent, "split": split, "both": len(pairs), "same": same, "differ": differ})
    return out


def replay_table(records: list[dict], a: Path, b: Path) -> str:
    lines = [f"Rows of `{a}` against `{b}`: the same agent, split and episode, compared on "
             f"{', '.join(OUTCOME_FIELDS)}.", "",
             "| agent | split | episodes in both | identical | fields that differ (rows) |", "|---|---|---|---|---|"]
    for r in records:
        fields = ", ".join(f"{k} ({n})" for k, n in r["differ"].items()) or "-"
        lines.append(f"| {r['agent']} | {r['split']} | {r['both']} | {r['same']} | {fields} |")
    total, same = sum(r["both"] for r in records), sum(r["same"] for r in records)
    lines += ["", f"{same} of {total} rows identical."]
    return "\n".join(lines)


def replay_check(args: argparse.Namespace) -> int:
    a, b = Path(args.out), Path(args.against)
    for d in (a, b):
        if not d.is_dir():
            raise UserError(f"{d} is not a folder of bench cells (<agent>/<split>/episodes.jsonl)")
    records = compare_cells(a, b)
    if not records:
        raise UserError(f"{a} and {b} hold no cell of the same agent and split: nothing to compare")
    print(replay_table(records, a, b))
    return 0
