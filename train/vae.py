"""Pretraining the tiny preset's VAE (ours, not in the paper).

SD / MVInpainter bring a trained VAE; the tiny preset's starts random, and a frozen random VAE
cannot decode anything the UNet learns. So before fine-tuning, ``--vae_pretrain_steps`` fits it as
an autoencoder of the training views (:func:`vae_loss`), then sets ``scaling_factor`` to 1 / std of
its latents (SD's recipe for unit-variance diffusion latents) and saves it to
``<output_dir>/vae_pretrained``. A rerun or a resumed run loads that folder instead of training again;
only the main process trains, the others wait and load it.

A long pretraining resumes: every ``--vae_checkpointing_steps`` its state goes to
``<output_dir>/vae_pretrained.partial/state.pt`` (written atomically), and with ``--validation_data``
the VAE's ceiling on the validation targets (:func:`~train.validation.vae_ceiling`) is
appended to ``vae_pretrained.partial/ceiling.jsonl``. Alone, without fine-tuning the UNet after it:

    python -m train.vae --config embedded_f4 --train_data 'DIR/shard-*.tar' --validation_data ... --output_dir OUT
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from accelerate.logging import get_logger

from splatsearch.vcicn.conditioning import VAE, vae_latents

logger = get_logger(__name__, log_level="INFO")


def vae_folder(output_dir: str) -> Path:
    return Path(output_dir) / "vae_pretrained"


def _views(batch: dict, crop: int | None = None, noise: torch.Generator | None = None) -> torch.Tensor:
    """The complete (target) views of a batch as (B * F, 3, R, R) in [-1, 1]; with ``crop``, one random
    ``crop`` x ``crop`` window of them (the same for the batch, drawn from ``noise``)."""
    x = batch["targets"].flatten(0, 1)
    if crop is None or crop >= x.shape[-1]:
        return x
    y0, x0 = (int(v) for v in torch.randint(0, x.shape[-1] - crop + 1, (2,), generator=noise))
    return x[..., y0:y0 + crop, x0:x0 + crop]


def vae_loss(rec: torch.Tensor, x: torch.Tensor, kl: torch.Tensor | None, kl_weight: float,
             gradient_weight: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(loss, reconstruction term): L1 + MSE of the pixels, plus ``gradient_weight`` x the L1 of the
    horizontal and vertical finite differences (the edges a blurry decoder loses), plus ``kl_weight`` x KL
    (``kl`` None: a deterministic autoencoder)."""
    reconstruction = (rec - x).abs().mean() + ((rec - x) ** 2).mean()
    if gradient_weight:
        dx = lambda t: t[..., :, 1:] - t[..., :, :-1]  # noqa: E731
        dy = lambda t: t[..., 1:, :] - t[..., :-1, :]  # noqa: E731
        reconstruction = reconstruction + gradient_weight * (
            F.l1_loss(dx(rec), dx(x)) + F.l1_loss(dy(rec), dy(x)))
    return reconstruction + (0.0 if kl is None else kl_weight * kl.mean()), reconstruction


def vae_lr(cfg, step: int) -> float:
    """The VAE pretraining's learning rate at ``step`` (0-based): ``vae_learning_rate``, then a half cosine to 0
    over the last ``vae_lr_decay_steps`` of ``vae_pretrain_steps``."""
    decay = min(cfg.vae_lr_decay_steps, cfg.vae_pretrain_steps)
    start = cfg.vae_pretrain_steps - decay
    if decay <= 0 or step < start:
        return cfg.vae_learning_rate
    return cfg.vae_learning_rate * 0.5 * (1.0 + math.cos(math.pi * (step - start) / decay))


def fit_vae(vae: VAE, make_loader, cfg, state_dir: Path | None = None, val_batches: list | None = None,
            progress: bool = True) -> list[float]:
    """Train ``vae`` in place for ``cfg.vae_pretrain_steps`` batches of ``make_loader(skip_batches)`` (with a
    progress bar), resuming from ``state_dir/state.pt`` when it is there; returns the reconstruction losses."""
    from tqdm import tqdm

    from train.validation import vae_ceiling

    noise = torch.Generator().manual_seed(cfg.seed)  # the posterior samples' own stream (a loader draws from torch's)
    vae.train().requires_grad_(True)
    opt = torch.optim.AdamW(vae.parameters(), lr=cfg.vae_learning_rate)
    losses: list[float] = []
    state_file = state_dir / "state.pt" if state_dir else None
    if state_file is not None and state_file.is_file():
        state = torch.load(state_file, weights_only=False)
        vae.load_state_dict(state["vae"])
        opt.load_state_dict(state["optimizer"])
        noise.set_state(state["rng"])
        losses = state["losses"]
    steps = cfg.vae_pretrain_steps
    bar = tqdm(total=steps, initial=len(losses), desc="VAE pretraining", disable=not progress)
    if losses:
        bar.write(f"VAE pretraining resumed at step {len(losses)} from {state_file}")
    start = time.perf_counter()
    for batch in make_loader(len(losses)):
        if len(losses) >= steps:
            break
        x = _views(batch, cfg.vae_crop, noise)
        z, kl = vae_latents(vae, x, noise)
        loss, reconstruction = vae_loss(vae.decode(z).sample, x, kl, cfg.vae_kl_weight, cfg.vae_gradient_weight)
        for group in opt.param_groups:
            group["lr"] = vae_lr(cfg, len(losses))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(float(reconstruction.detach()))
        bar.update(1)
        bar.set_postfix(reconstruction=f"{losses[-1]:.4f}")
        if state_file is not None and (len(losses) % cfg.vae_checkpointing_steps == 0 or len(losses) == steps):
            _save_state(state_file, vae, opt, noise, losses)
            if val_batches:
                vae.eval()
                ceiling = {"step": len(losses), **vae_ceiling(vae, val_batches, torch.device("cpu")),
                           "wall_s": round(time.perf_counter() - start, 1)}
                vae.train()
                with open(state_dir / "ceiling.jsonl", "a") as f:
                    f.write(json.dumps(ceiling) + "\n")
                bar.write(f"VAE step {len(losses)}: ceiling {ceiling['vae_psnr']:.2f} dB PSNR, "
                          f"SSIM {ceiling['vae_ssim']:.3f} on the validation targets")
    bar.close()
    vae.eval().requires_grad_(False)
    with torch.no_grad():
        z = torch.cat([vae_latents(vae, _views(b), sample=False)[0] for _, b in zip(range(4), make_loader(0))])
    vae.register_to_config(scaling_factor=float(1.0 / z.std()))
    return losses


def _save_state(path: Path, vae, opt, noise: torch.Generator, losses: list[float]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"vae": vae.state_dict(), "optimizer": opt.state_dict(), "rng": noise.get_state(),
                "losses": losses}, tmp)
    os.replace(tmp, path)


def pretrained_vae(components: dict, cfg, accelerator, make_loader, val_batches: list | None = None) -> None:
    """Replace ``components["vae"]`` by the pretrained one (training it first if it is not saved yet)."""
    folder = vae_folder(cfg.output_dir)
    partial = folder.with_name(folder.name + ".partial")
    if accelerator.is_main_process and not (folder / "config.json").is_file():
        losses = fit_vae(components["vae"], make_loader, cfg, partial, val_batches)
        tmp = folder.with_name(folder.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        components["vae"].save_pretrained(tmp)
        (tmp / "losses.txt").write_text("\n".join(f"{v:.5f}" for v in losses) + "\n")
        if (partial / "ceiling.jsonl").is_file():
            shutil.copy(partial / "ceiling.jsonl", tmp / "ceiling.jsonl")
        tmp.rename(folder)
        shutil.rmtree(partial, ignore_errors=True)
        logger.info(f"VAE pretrained for {len(losses)} steps: reconstruction loss {losses[0]:.4f} -> "
                    f"{losses[-1]:.4f}, scaling_factor {components['vae'].config.scaling_factor:.4f}")
    accelerator.wait_for_everyone()
    components["vae"] = type(components["vae"]).from_pretrained(folder)


def main(argv: list[str] | None = None) -> int:
    """Pretrain the VAE of ``--output_dir`` only (the trainer's flags), and print its ceiling."""
    from accelerate import Accelerator

    from splatsearch.errors import UserError
    from train.config import parse_args, run_main
    from train.loaders import vae_loader, validation_batches
    from train.setup import load_components
    from train.validation import vae_ceiling

    def body():
        cfg = parse_args(argv)
        if cfg.vae_pretrain_steps < 1:
            raise UserError("--vae_pretrain_steps must be >= 1 to pretrain a VAE")
        components = load_components(cfg)
        val = validation_batches(cfg, components)
        pretrained_vae(components, cfg, Accelerator(cpu=True), vae_loader(cfg, components), val)
        if val:
            c = vae_ceiling(components["vae"], val, torch.device("cpu"))
            print(f"VAE ceiling on {cfg.validation_data}: {c['vae_psnr']:.2f} dB PSNR, SSIM {c['vae_ssim']:.3f}")

    return run_main("vae", body)


if __name__ == "__main__":
    sys.exit(main())
