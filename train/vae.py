"""Pretraining the tiny preset's VAE (ours, not in the paper).

SD / MVInpainter bring a trained VAE; the tiny preset's starts random, and a frozen random VAE
cannot decode anything the UNet learns. So before fine-tuning, ``--vae_pretrain_steps`` fits it as
an autoencoder of the training views (L1 + MSE reconstruction, a small KL term), then sets
``scaling_factor`` to 1 / std of its latents (SD's recipe for unit-variance diffusion latents) and
saves it to ``<output_dir>/vae_pretrained``. A rerun or a resumed run loads that folder instead of
training again; only the main process trains, the others wait and load it.
"""

from __future__ import annotations

from pathlib import Path

import torch
from accelerate.logging import get_logger
from diffusers import AutoencoderKL

logger = get_logger(__name__, log_level="INFO")


def vae_folder(output_dir: str) -> Path:
    return Path(output_dir) / "vae_pretrained"


def _views(batch: dict) -> torch.Tensor:
    """The complete (target) views of a batch as (B * F, 3, R, R) in [-1, 1]."""
    return batch["targets"].flatten(0, 1)


def fit_vae(vae: AutoencoderKL, loader, steps: int, lr: float, kl_weight: float, seed: int,
            progress: bool = True) -> list[float]:
    """Train ``vae`` in place for ``steps`` batches of ``loader`` (with a progress bar); returns the
    reconstruction losses."""
    from tqdm import tqdm

    torch.manual_seed(seed)
    vae.train().requires_grad_(True)
    opt = torch.optim.AdamW(vae.parameters(), lr=lr)
    losses = []
    bar = tqdm(total=steps, desc="VAE pretraining", disable=not progress)
    for step, batch in enumerate(loader):
        if step >= steps:
            break
        x = _views(batch)
        dist = vae.encode(x).latent_dist
        rec = vae.decode(dist.sample()).sample
        loss_rec = (rec - x).abs().mean() + ((rec - x) ** 2).mean()
        loss = loss_rec + kl_weight * dist.kl().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(loss_rec.detach()))
        bar.update(1)
        bar.set_postfix(reconstruction=f"{losses[-1]:.4f}")
    bar.close()
    vae.eval().requires_grad_(False)
    with torch.no_grad():
        z = torch.cat([vae.encode(_views(b)).latent_dist.mode() for _, b in zip(range(4), loader)])
    vae.register_to_config(scaling_factor=float(1.0 / z.std()))
    return losses


def pretrained_vae(components: dict, cfg, accelerator, make_loader) -> None:
    """Replace ``components["vae"]`` by the pretrained one (training it first if it is not saved yet)."""
    folder = vae_folder(cfg.output_dir)
    if accelerator.is_main_process and not (folder / "config.json").is_file():
        losses = fit_vae(components["vae"], make_loader(), cfg.vae_pretrain_steps, cfg.vae_learning_rate,
                         cfg.vae_kl_weight, cfg.seed)
        tmp = folder.with_name(folder.name + ".tmp")
        components["vae"].save_pretrained(tmp)
        (tmp / "losses.txt").write_text("\n".join(f"{v:.5f}" for v in losses) + "\n")
        tmp.rename(folder)
        logger.info(f"VAE pretrained for {len(losses)} steps: reconstruction loss {losses[0]:.4f} -> "
                    f"{losses[-1]:.4f}, scaling_factor {components['vae'].config.scaling_factor:.4f}")
    accelerator.wait_for_everyone()
    components["vae"] = AutoencoderKL.from_pretrained(folder)
