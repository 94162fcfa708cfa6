"""Validation during fine-tuning: the loss of Eq. 8 on held-out sequences and a picture of completions."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from splatsearch.vcicn.data import to_device
from splatsearch.vcicn.loss import diffusion_loss
from splatsearch.vcicn.pipeline import VCICNPipeline, to_uint8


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


def vae_ceiling(vae, batches: list[dict], device: torch.device) -> dict[str, float]:
    """PSNR (dB) and SSIM of the validation targets through the (frozen) VAE alone, mean over every view: the
    ceiling of any completion in this latent space
    (:func:`~splatsearch.vcicn.conditioning.reconstruct_views`)."""
    from splatsearch.image_metrics import mean_psnr_ssim
    from splatsearch.vcicn.conditioning import reconstruct_views

    pairs = []
    for batch in batches:
        targets = batch["targets"].to(device)
        pairs += zip(to_uint8(reconstruct_views(vae, targets).cpu()).reshape(-1, *targets.shape[-2:], 3),
                     to_uint8(targets.cpu()).reshape(-1, *targets.shape[-2:], 3))
    psnr_db, ssim = mean_psnr_ssim(pairs)
    return {"vae_psnr": psnr_db, "vae_ssim": ssim}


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
    missing = masks[:, :, 0].cpu().numpy() > 0.5                               # (B, F, R, R)
    tiles, labels = [], []
    for b in range(out.shape[0]):
        tiles += [[masked_view(v, m) for v, m in zip(to_uint8(inputs.cpu())[b], missing[b])], list(out[b]),
                  list(to_uint8(batch["targets"].cpu())[b])]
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
