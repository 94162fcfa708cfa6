"""``splatsearch perception encoder``: which image encoder's cosine tells the value map where the goal's
class is, measured on labelled frames of unseen homes (``datagen frames``).

Each goal-camera frame of a home (256x256, as the episodes' goal images) stands for a goal image; its
class is that of the largest instance near its centre (``splatsearch.agent.goal_class_of`` on the
simulator's instances). Every robot frame of the same home is a positive when that class covers at
least ``min_pixels`` of it; with ``--ahead-m`` (frames with ``ahead`` labels), a second AUC counts a robot
frame positive when an instance of that class stands within that many metres inside its field of view,
seen or not: VLFM's question, "is the goal that way", which the context head is trained for. The score
of a frame is the cosine of its embedding with the goal image's (Eq. 2's input, as VLFM scores frames with
BLIP-2); reported is the ROC AUC per goal image, averaged, with a bootstrap interval over homes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from splatsearch.atomic import atomic_write_text
from splatsearch.perception.base import Detection, box_of_mask, encode_goal
from splatsearch.task import CLASSES, GOAL_CLASSES


def roc_auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(score of a positive > score of a negative), ties counting one half (Mann-Whitney)."""
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (len(pos) * len(neg)))


#: The centre weight of the lab's label for a goal-camera frame's class (the agent's rule as it stood when the
#: encoders were measured; the agent's own goal_class_sigma is chosen apart, on tune's goal images).
LABEL_SIGMA = 0.5


def _goal_class(frame) -> str | None:
    from splatsearch.agent import goal_class_of

    from .soim import true_instances

    dets = [Detection(c, 1.0, box_of_mask(m), m) for c, m in true_instances(frame, 1) if c in GOAL_CLASSES]
    return goal_class_of(dets, frame.semantic.shape, LABEL_SIGMA)


def goal_aucs(frames, encoder, min_pixels: int = 200, ahead_m: float | None = None) -> dict[str, list[float]]:
    """Per home, the AUC of every goal image whose class is present in some but not all robot frames:
    in the frame (at least ``min_pixels``), or with ``ahead_m`` within that many metres inside the frame's
    field of view, seen or not (the frames' ``ahead`` labels: the context head's target)."""
    homes = defaultdict(list)
    for f in frames:
        homes[f.key.rsplit("_", 1)[0]].append(f)
    out = {}
    for home, fs in homes.items():
        goals = [(f, c) for f in fs if f.rgb.shape[:2] == (256, 256) and (c := _goal_class(f)) is not None]
        robot = [f for f in fs if f.rgb.shape[:2] != (256, 256)]
        if not goals or not robot:
            continue
        e_robot = encoder.encode(np.stack([f.rgb for f in robot]))
        e_goal = encode_goal(encoder, np.stack([g.rgb for g, _ in goals]))
        aucs = []
        for (_, c), eg in zip(goals, e_goal):
            k = CLASSES.index(c)
            positive = np.array([(f.semantic == k).sum() >= min_pixels if ahead_m is None else
                                 f.ahead[k - 1] <= ahead_m for f in robot])
            if 0 < positive.sum() < len(robot):
                s = e_robot @ eg
                aucs.append(roc_auc(s[positive], s[~positive]))
        if aucs:
            out[home] = aucs
    return out


def summarize(per_home: dict[str, list[float]], seed: int = 0, draws: int = 2000) -> dict:
    """Mean AUC over goal images, and a 95% bootstrap interval that resamples homes."""
    homes = list(per_home.values())
    mean = float(np.mean([a for h in homes for a in h]))
    rng = np.random.default_rng(seed)
    boot = []
    for _ in range(draws):
        pick = [homes[i] for i in rng.integers(len(homes), size=len(homes))]
        boot.append(np.mean([a for h in pick for a in h]))
    return {"auc": mean, "ci95": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))],
            "goals": sum(len(h) for h in homes), "homes": len(homes)}


def encoder_bench(args: argparse.Namespace) -> int:
    from splatsearch.frames import frame_shards, iter_frames
    from splatsearch.perception import make_encoder
    from splatsearch.perception.config import BackendsConfig
    frames = list(iter_frames(frame_shards(args.data)))
    ahead = all(f.ahead is not None for f in frames)  # frames harvested with ahead.json
    rows = {}
    for spec in args.encoders.split(","):
        name, _, size = spec.partition("@")
        enc = make_encoder(name, config=BackendsConfig(encoder_image_size=int(size or 120)))
        robot = next(f.rgb for f in frames if f.rgb.shape[:2] != (256, 256))
        enc.encode(robot[None])
        t0 = time.perf_counter()
        for _ in range(5):
            enc.encode(robot[None])
        ms = 200 * (time.perf_counter() - t0)
        rows[spec] = {**summarize(goal_aucs(frames, enc, args.min_pixels)), "ms_per_frame": ms}
        if ahead:
            rows[spec]["ahead"] = summarize(goal_aucs(frames, enc, args.min_pixels, args.ahead_m))
        print(f"{spec}: AUC {rows[spec]['auc']:.3f} [{rows[spec]['ci95'][0]:.3f}, {rows[spec]['ci95'][1]:.3f}] over "
              f"{rows[spec]['goals']} goal images in {rows[spec]['homes']} homes; {ms:.1f} ms per frame",
              file=sys.stderr)
    extra = f" AUC (goal class within {args.ahead_m:g} m ahead) | 95% CI |" if ahead else ""
    lines = ["| encoder | AUC (goal class in the frame) | 95% CI (homes) | goal images |" + extra + " ms per frame |",
             "|---|---|---|---|" + ("---|---|" if ahead else "") + "---|"]
    for k, r in rows.items():
        a = r.get("ahead")
        cells = f" {a['auc']:.3f} | [{a['ci95'][0]:.3f}, {a['ci95'][1]:.3f}] |" if a else ""
        lines.append(f"| {k} | {r['auc']:.3f} | [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}] | {r['goals']} |{cells} "
                     f"{r['ms_per_frame']:.1f} |")
    out = Path(args.out)
    atomic_write_text(out / "encoders.json", json.dumps({"data": args.data, "rows": rows}, indent=2))
    atomic_write_text(out / "encoders.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0
