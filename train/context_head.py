"""Train the value map's context head (:mod:`splatsearch.perception.context`) on labelled frames.

    splatsearch datagen frames --split train --scenes 600:800 --out runs/frames/context
    python -m train.context_head --train_data runs/frames/context --validation_data runs/frames/context_val \
        --output_dir runs/context

The robot frames of ``--train_data`` (goal-camera frames left out: the agent embeds the goal image with
SOIM, not the head) go through the shipped SOIM segmenter (or ``--segmenter``) once; the head then fits
their :func:`~splatsearch.perception.context.context_features` to the ``ahead.json`` labels (a class
within ``--radius_m`` inside the field of view) with full-batch AdamW on the binary cross-entropy.
Every ``--validation_steps`` the validation frames' cross-entropy is logged, and the best head is the
output (``config.json``, ``model.safetensors``), with ``losses.jsonl`` and ``loss_curve.png``. A run takes
seconds after the features, so it has no checkpoints to resume from, unlike the repo's other trainers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from splatsearch.errors import UserError
from train.config import run_main


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="train/context_head.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--train_data", required=True, help="frame shards with ahead.json (datagen frames): glob or folder")
    p.add_argument("--validation_data", required=True, help="frame shards of other homes; picks the kept head")
    p.add_argument("--output_dir", required=True)
    p.add_argument("--segmenter", default=None, help="SOIM segmenter folder (default: the shipped one)")
    p.add_argument("--radius_m", type=float, default=3.0, help="'within a few metres' (ours, default 3)")
    p.add_argument("--hidden", type=int, default=32)
    p.add_argument("--max_train_steps", type=int, default=3000)
    p.add_argument("--learning_rate", type=float, default=1e-2)
    p.add_argument("--weight_decay", type=float, default=1e-3)
    p.add_argument("--validation_steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torch_threads", type=int, default=1,
                   help="torch intra-op threads (default 1: SOIM on 2 threads of a busy 2-core CPU is 6x slower)")
    return p.parse_args(argv)


def load_features(spec: str, soim, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(features (N, 2C), labels (N, C - 1) float) of the robot frames of ``spec``."""
    from splatsearch.frames import frame_shards, iter_frames
    from splatsearch.perception.context import context_features

    paths = frame_shards(spec)
    from tqdm import tqdm

    x, y = [], []
    for f in tqdm(iter_frames(paths), desc=f"frames of {spec}", unit="frame", mininterval=10):
        if f.ahead is None:
            raise UserError(f"frame {f.key} of {spec} has no ahead.json: it was harvested before the context "
                            "labels; harvest the homes again (splatsearch datagen frames, a new --out)")
        if f.rgb.shape[:2] == (256, 256):  # a goal camera
            continue
        x.append(context_features(soim.probabilities(f.rgb)))
        y.append(f.ahead <= radius_m)
    return np.stack(x), np.stack(y).astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_main("train/context_head.py", lambda: train(args))


def train(args: argparse.Namespace) -> None:
    import torch
    import torch.nn.functional as F

    from splatsearch.perception.context import ContextHead
    from splatsearch.perception.learned import LearnedSOIM
    from splatsearch.pictures import loss_curve

    torch.set_num_threads(args.torch_threads)
    out = Path(args.output_dir)
    soim = LearnedSOIM(args.segmenter)
    t0 = time.perf_counter()
    x, y = load_features(args.train_data, soim, args.radius_m)
    vx, vy = load_features(args.validation_data, soim, args.radius_m)
    print(f"context head: {len(x)} training and {len(vx)} validation robot frames, features in "
          f"{time.perf_counter() - t0:.0f} s; positives per class {np.round(y.mean(0), 3).tolist()}", file=sys.stderr)
    head = ContextHead(soim.classes, args.radius_m, args.hidden, args.seed)
    opt = torch.optim.AdamW(head.net.parameters(), lr=args.learning_rate, weight_decay=args.weight_decay)
    x, y, vx, vy = (torch.as_tensor(a) for a in (x, y, vx, vy))
    out.mkdir(parents=True, exist_ok=True)
    log, rows = out / "losses.jsonl", []
    best, best_step, best_state = float("inf"), 0, None
    for step in range(1, args.max_train_steps + 1):
        loss = F.binary_cross_entropy_with_logits(head.net(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
        rows.append({"step": step, "split": "train", "loss": loss.item()})
        if step % args.validation_steps == 0:
            with torch.no_grad():
                v = F.binary_cross_entropy_with_logits(head.net(vx), vy).item()
            rows.append({"step": step, "split": "validation", "loss": v})
            if v < best:
                best, best_step = v, step
                best_state = {k: t.clone() for k, t in head.net.state_dict().items()}
    head.net.load_state_dict(best_state)
    head.save_pretrained(out)
    log.write_text("".join(json.dumps(r) + "\n" for r in rows))
    loss_curve(log, out / "loss_curve.png", ylabel="binary cross-entropy")
    print(f"kept the head of step {best_step} (validation BCE {best:.4f}) in {out}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
