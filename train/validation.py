"""Validation during fine-tuning: the loss of Eq. 8 on held-out sequences and a picture of completions."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch

from splatsearch.vcicn.loss import diffusion_loss
from splatsearch.vcicn.pipeline import VCICNPipeline
from train.data import to_device


@torch.no_grad()
def validation_loss(unet, components: dict, batches: list[dict], seed: int, device: torch.device) -> float:
    """Mean L_D over ``batches``; batch i always gets the same noise and timesteps (seed, i)."""
    losses = []
    for i, batch in enumerate(batches):
        gen = torch.Generator(device).manual_seed(seed * 7919 + 1_000_003 + i)
        batch = to_device(batch, device)
        losses.append(diffusion_loss(unet, components["vae"], components["text_encoder"], components["tokenizer"],
                                     components["scheduler"], batch, gen).item())
    return float(np.mean(losses))


@torch.no_grad()
def completion_grid(pipe: VCICNPipeline, batch: dict, steps: int, guidance: float, seed: int) -> np.ndarray:
    """uint8 labelled picture: per sequence a row of inputs (missing pixels magenta), VCICN's completions
    and the targets; one column per view, with its missing fraction."""
    from splatsearch.grids import labelled_grid, masked_view

    masks = batch["masks"].clone()
    masks[:, 0] = 0
    inputs = batch["inputs"] * (masks < 0.5)
    out = pipe(inputs, masks, batch["prompts"], num_inference_steps=steps, guidance_scale=guidance,
               generator=torch.Generator().manual_seed(seed)).images           # (B, F, R, R, 3)
    to_u8 = lambda x: ((x.clamp(-1, 1) + 1) * 127.5).round().byte().permute(0, 1, 3, 4, 2).cpu().numpy()  # noqa: E731
    missing = masks[:, :, 0].cpu().numpy() > 0.5                               # (B, F, R, R)
    tiles, labels = [], []
    for b in range(out.shape[0]):
        tiles += [[masked_view(v, m) for v, m in zip(to_u8(inputs)[b], missing[b])], list(out[b]),
                  list(to_u8(batch["targets"])[b])]
        labels += [[f"seq {b}", "input"], [f"seq {b}", "VCICN"], [f"seq {b}", "target"]]
    cols = [["view 0", "reference"]] + [[f"view {i}", f"{missing[:, i].mean():.0%} missing"]
                                        for i in range(1, missing.shape[1])]
    return labelled_grid(tiles, labels, cols, f"Prompts: {'; '.join(batch['prompts'])}. Magenta: missing "
                         f"pixels VCICN fills (header: mean over the sequences); {steps} DDIM steps, "
                         f"guidance {guidance}.")


def save_grid(grid: np.ndarray, out_dir: str | Path, step: int) -> Path:
    path = Path(out_dir) / "validation" / f"step-{step:06d}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), grid[..., ::-1])
    return path


def loss_curve(losses_jsonl: Path, png: Path) -> float | None:
    """Plot the training and validation loss of ``losses.jsonl`` (train/finetune.py) into ``png``;
    returns the last logged training loss."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(x) for x in losses_jsonl.read_text().splitlines() if x.strip()]
    train = [(r["step"], r["loss"]) for r in rows if r.get("split") == "train"]
    val = [(r["step"], r["loss"]) for r in rows if r.get("split") == "validation"]
    fig, ax = plt.subplots(figsize=(5, 3))
    if train:
        ax.plot(*zip(*train), label="train", lw=0.8)
    if val:
        ax.plot(*zip(*val), "o-", label="validation")
    ax.set_xlabel("step")
    ax.set_ylabel("L_D (Eq. 8)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return train[-1][1] if train else None
