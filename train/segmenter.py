"""Train SOIM's learned segmenter (:mod:`splatsearch.perception.segnet`) on labelled frames.

    splatsearch datagen frames --split train --scenes 200:320 --out runs/frames/train
    accelerate launch train/segmenter.py --train_data 'runs/frames/train/shard-*.tar' \
        --validation_data 'runs/frames/val/shard-*.tar' --output_dir runs/soim

The repo's trainer conventions (train/finetune.py): accelerate, ``checkpoint-N`` folders every
``--checkpointing_steps`` and ``--resume_from_checkpoint latest``, a validation every
``--validation_steps`` whose best model (mean IoU over the object classes) is kept in ``best/``,
``losses.jsonl`` and ``loss_curve.png``. The loss is cross-entropy with class weights
(median frequency / frequency) ** ``--class_weight_power`` over the training frames' pixels (ours).
Batches are random crops drawn from a generator seeded by (seed, step), so a resumed run draws the
batches the uninterrupted one would have.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from splatsearch.image_metrics import iou_per_class
from train.checkpoints import EarlyStopping, checkpoint_step, resolve_resume, save_checkpoint
from train.config import run_main


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="train/segmenter.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--train_data", required=True, help="frame shards (datagen frames): a glob or a folder")
    p.add_argument("--validation_data", default=None, help="frame shards of other homes; picks best/")
    p.add_argument("--output_dir", required=True)
    p.add_argument("--max_train_steps", type=int, default=3000)
    p.add_argument("--train_batch_size", type=int, default=8)
    p.add_argument("--crop", type=int, default=96, help="square crops of the network-scale frames, pixels")
    p.add_argument("--learning_rate", type=float, default=1e-3, help="the decoder's; the backbone's is x 0.1")
    p.add_argument("--backbone_lr_scale", type=float, default=0.1)
    p.add_argument("--class_weight_power", type=float, default=0.5)
    p.add_argument("--validation_steps", type=int, default=250)
    p.add_argument("--checkpointing_steps", type=int, default=250)
    p.add_argument("--checkpoints_total_limit", type=int, default=2)
    p.add_argument("--resume_from_checkpoint", default=None, help="a checkpoint-N folder or 'latest'")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no_pretrained", action="store_true", help="start the backbone random, not from ImageNet")
    return p.parse_args(argv)


def load_frames(spec: str, scale: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(rgb (h, w, 3) uint8, class ids (h, w) uint8) of every frame, resized by ``scale``."""
    from splatsearch.frames import frame_shards, iter_frames

    out = []
    for f in iter_frames(frame_shards(spec)):
        h, w = f.semantic.shape
        size = (max(16, int(round(w * scale / 16)) * 16), max(16, int(round(h * scale / 16)) * 16))
        out.append((cv2.resize(f.rgb, size, interpolation=cv2.INTER_AREA),
                    cv2.resize(f.semantic, size, interpolation=cv2.INTER_NEAREST)))
    return out


def class_weights(frames, n_classes: int, power: float) -> torch.Tensor:
    """(median frequency / frequency) ** power per class; classes absent from the frames get 0."""
    counts = np.bincount(np.concatenate([s.ravel() for _, s in frames]), minlength=n_classes).astype(np.float64)
    freq = counts / counts.sum()
    w = np.where(counts > 0, (np.median(freq[counts > 0]) / np.maximum(freq, 1e-12)) ** power, 0.0)
    return torch.tensor(w, dtype=torch.float32)


def batch(frames, rng: np.random.Generator, size: int, crop: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``size`` random crops (flipped half the time), padded with ignored pixels where a frame is smaller."""
    xs = np.zeros((size, crop, crop, 3), np.uint8)
    ys = np.full((size, crop, crop), 255, np.uint8)
    for i in range(size):
        rgb, sem = frames[rng.integers(len(frames))]
        h, w = sem.shape
        y0, x0 = rng.integers(max(1, h - crop + 1)), rng.integers(max(1, w - crop + 1))
        r, s = rgb[y0:y0 + crop, x0:x0 + crop], sem[y0:y0 + crop, x0:x0 + crop]
        if rng.random() < 0.5:
            r, s = r[:, ::-1], s[:, ::-1]
        xs[i, :r.shape[0], :r.shape[1]], ys[i, :s.shape[0], :s.shape[1]] = r, s
    return torch.from_numpy(xs).permute(0, 3, 1, 2).float() / 255.0, torch.from_numpy(ys).long()


def confusion(net, frames, n_classes: int) -> np.ndarray:
    """Pixel confusion matrix (true, predicted) of the network on whole frames."""
    cm = np.zeros((n_classes, n_classes), np.int64)
    net.eval()
    with torch.no_grad():
        for rgb, sem in frames:
            x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0
            logits = F.interpolate(net(x), size=sem.shape, mode="bilinear", align_corners=False)
            pred = logits.argmax(1)[0].numpy()
            cm += np.bincount(sem.ravel().astype(np.int64) * n_classes + pred.ravel(),
                              minlength=n_classes * n_classes).reshape(n_classes, n_classes)
    net.train()
    return cm


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_main("train/segmenter.py", lambda: train(args))


def train(args: argparse.Namespace) -> None:
    from accelerate import Accelerator
    from tqdm import tqdm

    from splatsearch.perception.segnet import SegNet, SegNetConfig
    from splatsearch.pictures import loss_curve

    out = Path(args.output_dir)
    acc = Accelerator(cpu=True)
    cfg = SegNetConfig()
    frames = load_frames(args.train_data, cfg.input_scale)
    val = load_frames(args.validation_data, cfg.input_scale) if args.validation_data else []
    n = len(cfg.classes)
    weights = class_weights(frames, n, args.class_weight_power)
    net = SegNet(cfg, pretrained=not args.no_pretrained)
    backbone = [p for name, p in net.named_parameters() if name.startswith(("stem", "blocks"))]
    decoder = [p for name, p in net.named_parameters() if not name.startswith(("stem", "blocks"))]
    opt = torch.optim.AdamW([{"params": backbone, "lr": args.learning_rate * args.backbone_lr_scale},
                             {"params": decoder, "lr": args.learning_rate}], weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.LambdaLR(  # cosine to 0 (a float: numpy scalars do not load back)
        opt, lambda s: float(0.5 * (1 + np.cos(np.pi * min(s, args.max_train_steps) / args.max_train_steps))))
    net, opt, sched = acc.prepare(net, opt, sched)
    best = EarlyStopping(None)
    acc.register_for_checkpointing(best)
    log = out / "losses.jsonl"
    path = resolve_resume(out, args.resume_from_checkpoint)
    step = 0
    if path is not None:
        acc.load_state(str(path))
        step = checkpoint_step(path)
    out.mkdir(parents=True, exist_ok=True)
    if log.is_file():  # a resumed run rewrites the lines past its checkpoint
        log.write_text("".join(ln + "\n" for ln in log.read_text().splitlines() if json.loads(ln)["step"] <= step))
    print(f"segmenter: {len(frames)} training frames, {len(val)} validation frames, class weights "
          f"{np.round(weights.numpy(), 2).tolist()}, from step {step} of {args.max_train_steps}", file=sys.stderr)
    bar, start = tqdm(total=args.max_train_steps, initial=step, desc="steps"), time.perf_counter()
    net.train()
    while step < args.max_train_steps:
        x, y = batch(frames, np.random.default_rng([args.seed, step]), args.train_batch_size, args.crop)
        logits = F.interpolate(net(x), size=y.shape[-2:], mode="bilinear", align_corners=False)
        loss = F.cross_entropy(logits, y, weight=weights, ignore_index=255)
        acc.backward(loss)
        opt.step()
        sched.step()
        opt.zero_grad()
        step += 1
        with open(log, "a") as f:
            f.write(json.dumps({"step": step, "split": "train", "loss": loss.item(),
                                "wall_s": round(time.perf_counter() - start, 2)}) + "\n")
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.3f}")
        if val and step % args.validation_steps == 0:
            iou = iou_per_class(confusion(acc.unwrap_model(net), val, n))
            miou = float(np.nanmean(iou[1:]))
            with open(log, "a") as f:
                f.write(json.dumps({"step": step, "split": "validation", "loss": 1.0 - miou, "miou_objects": miou,
                                    "iou": dict(zip(cfg.classes, np.round(iou, 4).tolist()))}) + "\n")
            bar.write(f"step {step}: validation mIoU over the objects {miou:.3f}")
            best.update(1.0 - miou, step)
            if best.best_step == step:
                acc.unwrap_model(net).save_pretrained(out / "best")
        if step % args.checkpointing_steps == 0:
            save_checkpoint(acc, out, step, args.checkpoints_total_limit)
    bar.close()
    final = acc.unwrap_model(net)
    final.save_pretrained(out)
    if not (out / "best").is_dir():
        shutil.copytree(out, out / "best", ignore=shutil.ignore_patterns("checkpoint-*", "best", "*.jsonl", "*.png"))
    loss_curve(log, out / "loss_curve.png", ylabel="cross-entropy; validation: 1 - mIoU")


if __name__ == "__main__":
    sys.exit(main())
