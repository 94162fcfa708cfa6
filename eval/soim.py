"""``splatsearch perception soim``: SOIM's learned segmenter against the simulator's labels.

On labelled frames of homes it never saw (``datagen frames``):
- per-class mask IoU (pixels of the class map against the class image);
- detection precision and recall at SOIM's min-pixel rule: the ground-truth instances with at least
  ``min_pixels`` visible pixels against the learned detections, one-to-one, same class, mask IoU >= 0.5;
- milliseconds per frame of the learned detector + segmenter (one network call and the instance cut).
With ``--episodes ROOT --set-name S``: how often the goal class detected in each episode's goal image
(``splatsearch.agent.goal_class_of`` at the agent's default sigma) is not the episode's category
(``eval.goal_class``, which ``perception goal-class`` runs over several sigmas).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from splatsearch.atomic import atomic_write_text
from splatsearch.task import CLASSES, Observation


def match_instances(pred: list, truth: list[tuple[str, np.ndarray]], min_iou: float = 0.5) -> int:
    """How many of ``pred`` (Detections with masks) match a ``truth`` (class, mask) one-to-one: same class,
    mask IoU >= ``min_iou``, greedily by IoU."""
    pairs = []
    for i, d in enumerate(pred):
        for j, (cat, m) in enumerate(truth):
            if cat == d.category:
                inter = int((d.mask & m).sum())
                if inter:
                    iou = inter / int((d.mask | m).sum())
                    if iou >= min_iou:
                        pairs.append((iou, i, j))
    used_p, used_t = set(), set()
    for _, i, j in sorted(pairs, reverse=True):
        if i not in used_p and j not in used_t:
            used_p.add(i)
            used_t.add(j)
    return len(used_p)


def true_instances(frame, min_pixels: int) -> list[tuple[str, np.ndarray]]:
    """(class, mask) of every simulator instance of a labelled frame with at least ``min_pixels`` pixels."""
    out = []
    ids, counts = np.unique(frame.instance[frame.instance > 0], return_counts=True)
    for inst, n in zip(ids, counts):
        if n >= min_pixels:
            m = frame.instance == inst
            out.append((CLASSES[int(np.bincount(frame.semantic[m]).argmax())], m))
    return out


def evaluate_frames(soim, frames) -> dict:
    """IoU per class, detection precision / recall per class, and seconds per frame, over ``frames``."""
    from splatsearch.image_metrics import iou_per_class

    n = len(CLASSES)
    cm = np.zeros((n, n), np.int64)
    tp, n_pred, n_true = (dict.fromkeys(CLASSES[1:], 0) for _ in range(3))
    seconds = []
    for f in frames:
        obs = Observation(f.rgb, f.depth, np.eye(4), np.eye(3), 0, False)
        t0 = time.perf_counter()
        dets = soim.segment(obs, soim.detect(obs))
        seconds.append(time.perf_counter() - t0)
        label = soim.probabilities(f.rgb).argmax(0)
        cm += np.bincount(f.semantic.ravel().astype(np.int64) * n + label.ravel(), minlength=n * n).reshape(n, n)
        truth = true_instances(f, soim.min_pixels)
        for c in CLASSES[1:]:
            p = [d for d in dets if d.category == c]
            t = [x for x in truth if x[0] == c]
            n_pred[c] += len(p)
            n_true[c] += len(t)
            tp[c] += match_instances(p, t)
    iou = iou_per_class(cm)
    rows = {c: {"iou": None if np.isnan(iou[k]) else float(iou[k]), "pixels": int(cm[k].sum()),
                "detections": n_pred[c], "instances": n_true[c],
                "precision": tp[c] / n_pred[c] if n_pred[c] else None,
                "recall": tp[c] / n_true[c] if n_true[c] else None} for k, c in enumerate(CLASSES) if k}
    total_tp, total_p, total_t = sum(tp.values()), sum(n_pred.values()), sum(n_true.values())
    return {"frames": len(seconds), "classes": rows, "mean_iou_objects": float(np.nanmean(iou[1:])),
            "background_iou": float(iou[0]), "precision": total_tp / max(total_p, 1),
            "recall": total_tp / max(total_t, 1),
            "ms_per_frame": {"robot": 1000 * float(np.median([s for s, f in zip(seconds, frames)
                                                             if f.rgb.shape[:2] == (240, 320)] or [np.nan]))}}


def prediction_grid(soim, frames, path: Path) -> Path:
    """Rows of frame | simulator classes | predicted classes (one colour per class), for a person to look at."""
    import cv2

    palette = (np.random.default_rng(3).integers(60, 255, (len(CLASSES), 3))).astype(np.uint8)
    palette[0] = 0
    rows = []
    for f in frames:
        pred = soim.probabilities(f.rgb).argmax(0)
        row = [cv2.resize(im, (160, 120), interpolation=cv2.INTER_NEAREST)
               for im in (f.rgb, palette[f.semantic], palette[pred])]
        rows.append(np.concatenate(row, 1))
    grid = np.concatenate(rows, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), grid[..., ::-1])
    return path


def markdown(result: dict, title: str) -> str:
    lines = [f"# {title}", "", "| class | IoU | precision | recall | instances |", "|---|---|---|---|---|"]

    def f(v):
        return "-" if v is None else f"{v:.3f}"

    for c, r in result["frames"]["classes"].items():
        lines.append(f"| {c} | {f(r['iou'])} | {f(r['precision'])} | {f(r['recall'])} | {r['instances']} |")
    fr = result["frames"]
    lines += [f"| **all objects** | {fr['mean_iou_objects']:.3f} (mean) | {fr['precision']:.3f} | {fr['recall']:.3f} | "
              f"{sum(r['instances'] for r in fr['classes'].values())} |", "",
              f"Background IoU {fr['background_iou']:.3f}; {fr['frames']} frames; "
              f"{fr['ms_per_frame']['robot']:.1f} ms per 320x240 frame (detector + segmenter, 1 thread)."]
    if "goal_class" in result:
        g = result["goal_class"]
        lines += ["", f"Goal class from the goal image: {g['wrong']} of {g['episodes']} wrong "
                      f"({g['error_rate']:.3f}), {g['none_detected']} with nothing detected."]
    return "\n".join(lines) + "\n"


def soim(args: argparse.Namespace) -> int:
    from splatsearch.frames import iter_frames
    from splatsearch.perception.learned import LearnedSOIM
    from splatsearch.shards import expand_shards

    data = str(Path(args.data) / "shard-*.tar") if Path(args.data).is_dir() else args.data
    frames = list(iter_frames(expand_shards(data)))
    soim_ = LearnedSOIM(args.segmenter, args.min_pixels, args.min_score, args.depth_jump)
    result = {"segmenter": str(soim_.path), "data": args.data, "min_pixels": args.min_pixels,
              "min_score": args.min_score, "depth_jump": args.depth_jump, "frames": evaluate_frames(soim_, frames)}
    if args.episodes:
        from eval.goal_class import goal_class_errors, goal_image_detections
        from splatsearch.agent import AgentConfig
        from splatsearch.protocol import split_episodes

        episodes, _ = split_episodes(args.episodes, args.set_name, args.split)
        result["goal_class"] = goal_class_errors(goal_image_detections(soim_, episodes),
                                                 AgentConfig.goal_class_sigma)
    out = Path(args.out)
    atomic_write_text(out / "soim.json", json.dumps(result, indent=2))
    text = markdown(result, f"SOIM's learned segmenter on {args.data}")
    atomic_write_text(out / "soim.md", text)
    robot = [f for f in frames if f.rgb.shape[:2] == (240, 320)]
    prediction_grid(soim_, robot[:: max(1, len(robot) // 6)][:6], out / "predictions.png")
    print(text)
    print(f"wrote {out / 'soim.json'}, {out / 'soim.md'} and {out / 'predictions.png'}", file=sys.stderr)
    return 0
