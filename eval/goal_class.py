"""``splatsearch perception goal-class``: the goal's class from the goal image I^g.

The agent names the class it searches for from SOIM's detections in I^g (``splatsearch.agent.goal_class_of``:
the largest mask weighted by exp(-r^2 / (2 sigma^2)), r its centroid's distance from the image centre over the
half diagonal). For each ``sigma`` this scores how often that class is not the episode's category, over a
protocol set's episodes, each goal image rendered and segmented once; and which episodes another sigma
changes against the first (fixed: now right; broken: now wrong), also written one id a line
(``changed_<split>_sigma<s>.txt``) for ``episodes select``. The class is the only thing sigma changes, so only
these episodes can move when sigma moves, and a bench of them at both sigmas measures its effect on SR.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from splatsearch.atomic import atomic_write_text
from splatsearch.task import GOAL_CLASSES, Observation


def goal_image_detections(soim, episodes) -> list[tuple]:
    """(episode, SOIM's detections with masks in its goal image, the image's shape) for each episode; the goal
    image comes without depth, as the agent gets it."""
    from splatsearch.sim import make_simulator

    out, sims = [], {}
    for ep in episodes:
        sim = sims.get(ep.scene_id) or sims.setdefault(ep.scene_id, make_simulator(ep.scene_id))
        goal = sim.goal_observation(ep)
        obs = Observation(goal.rgb, np.zeros(goal.depth.shape, np.float32), np.eye(4), np.eye(3), 0, False)
        out.append((ep, soim.segment(obs, soim.detect(obs, list(GOAL_CLASSES))), goal.rgb.shape[:2]))
    for sim in sims.values():
        sim.close()
    return out


def goal_class_errors(detected: list[tuple], sigma: float) -> dict:
    """How often :func:`~splatsearch.agent.goal_class_of` at ``sigma`` names another class than the episode's
    (``wrong``; ``none_detected``: no detection at all), with the class per episode."""
    from splatsearch.agent import goal_class_of

    rows = [{"episode": f"{ep.scene_id}#{ep.episode_id}", "category": ep.object_category,
             "detected": goal_class_of(dets, shape, sigma)} for ep, dets, shape in detected]
    wrong = sum(r["detected"] != r["category"] for r in rows)
    return {"sigma": sigma, "episodes": len(rows), "wrong": wrong,
            "none_detected": sum(r["detected"] is None for r in rows),
            "error_rate": wrong / max(len(rows), 1), "rows": rows}


def changed(first: dict, other: dict) -> dict:
    """The episodes whose class differs between two :func:`goal_class_errors` results of the same episodes:
    ``fixed`` (wrong in ``first``, right in ``other``), ``broken`` (the reverse), ``still_wrong``."""
    pairs = list(zip(first["rows"], other["rows"]))
    diff = [(a, b) for a, b in pairs if a["detected"] != b["detected"]]
    return {"changed": len(diff),
            "fixed": sum(a["detected"] != a["category"] and b["detected"] == b["category"] for a, b in diff),
            "broken": sum(a["detected"] == a["category"] and b["detected"] != b["category"] for a, b in diff),
            "still_wrong": sum(a["detected"] != a["category"] and b["detected"] != b["category"] for a, b in diff),
            "episodes": [a["episode"] for a, _ in diff]}


def markdown(results: dict[str, list[dict]], title: str) -> str:
    lines = [f"# {title}", "", "| split | sigma | wrong | episodes | error rate | nothing detected | "
             "changed vs the first sigma (fixed / broken / still wrong) |", "|---|---|---|---|---|---|---|"]
    for split, per_sigma in results.items():
        for res in per_sigma:
            c = res["changed"]
            lines.append(f"| {split} | {res['sigma']:g} | {res['wrong']} | {res['episodes']} | "
                         f"{res['error_rate']:.3f} | {res['none_detected']} | "
                         f"{c['changed']} ({c['fixed']} / {c['broken']} / {c['still_wrong']}) |")
    return "\n".join(lines) + "\n"


def goal_class(args: argparse.Namespace) -> int:
    from splatsearch.perception.learned import LearnedSOIM
    from splatsearch.protocol import split_episodes

    soim = LearnedSOIM(args.segmenter, args.min_pixels, args.min_score, args.depth_jump)
    results = {}
    for split in args.splits:
        episodes, _ = split_episodes(args.episodes, args.set_name, split)
        detected = goal_image_detections(soim, episodes)
        per_sigma = [goal_class_errors(detected, s) for s in args.sigmas]
        for res in per_sigma:  # against the first sigma, once: the table's column and the id files below
            res["changed"] = changed(per_sigma[0], res)
        results[split] = per_sigma
        print(f"{split}: {len(episodes)} goal images", file=sys.stderr)
    out = Path(args.out)
    atomic_write_text(out / "goal_class.json", json.dumps({"segmenter": str(soim.path), "episodes": args.episodes,
                                                           "set": args.set_name, "results": results}, indent=2))
    for split, per_sigma in results.items():  # the episodes each sigma changes, for `episodes select --ids @FILE`
        for res in per_sigma[1:]:
            atomic_write_text(out / f"changed_{split}_sigma{res['sigma']:g}.txt",
                              "".join(f"{i}\n" for i in res["changed"]["episodes"]))
    text = markdown(results, f"The goal's class from I^g: {args.episodes} {args.set_name}")
    atomic_write_text(out / "goal_class.md", text)
    print(text)
    return 0
