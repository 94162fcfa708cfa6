"""The VCICN training objective: forward diffusion (Eq. 6) and the epsilon MSE (Eq. 8)."""

from __future__ import annotations

import torch
from diffusers import AutoencoderKL, DDPMScheduler, UNetMotionModel
from transformers import CLIPTextModel, CLIPTokenizer

from splatsearch.vcicn.conditioning import (
    encode_prompts,
    encode_views,
    force_reference_mask,
    latent_masks,
    masked_views,
    predict_noise,
    reads_reference_latents,
    unet_input,
)


def drop_prompts(prompts: list[str], p: float, generator: torch.Generator) -> list[str]:
    """Replace each prompt by "" with probability ``p`` (classifier-free guidance training).

    Args:
        prompts: B prompts.
        p: drop probability in [0, 1].
        generator: random generator (the draws are made on its device).

    Returns:
        B prompts, some replaced by "".
    """
    keep = torch.rand(len(prompts), generator=generator, device=generator.device) >= p
    return [c if k else "" for c, k in zip(prompts, keep.tolist())]


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor,
               masked_weight: float = 1.0) -> torch.Tensor:
    """The MSE of Eq. 8 with each missing latent position weighted ``masked_weight`` times a known one (ours; 1 is
    the paper's plain MSE): a weighted mean over every element, ``mask`` (1 = missing) broadcast over channels."""
    err = (pred.float() - target.float()) ** 2
    if masked_weight == 1.0:
        return err.mean()
    w = (1.0 + (masked_weight - 1.0) * mask.float()).expand_as(err)
    return (w * err).sum() / w.sum()


def diffusion_loss(unet: UNetMotionModel, vae: AutoencoderKL, text_encoder: CLIPTextModel,
                   tokenizer: CLIPTokenizer, scheduler: DDPMScheduler, batch: dict,
                   generator: torch.Generator, prompt_dropout: float = 0.0,
                   masked_weight: float = 1.0) -> torch.Tensor:
    """L_D of Eq. 8 for one batch of sequences.

    ``batch``: ``targets`` (B, F, 3, H, W) in [-1, 1], the complete views x_0; ``inputs`` (same) the
    views that are masked to condition on; ``masks`` (B, F, 1, H, W), 1 = missing; ``prompts`` (B,).
    One timestep per sequence, shared by its views; the MSE covers all views, view 0 included.
    Latents and text embeddings are fp32 whatever the frozen models' dtype (autocast does the rest).

    Args:
        unet: the motion UNet epsilon_theta (trained).
        vae: the frozen VAE.
        text_encoder: the frozen CLIP text encoder tau_phi.
        tokenizer: its tokenizer.
        scheduler: the training noise schedule (Eq. 6).
        batch: ``targets`` [B, F, 3, H, W], ``inputs`` [B, F, 3, H, W], ``masks`` [B, F, 1, H, W] and
            ``prompts`` [B] as above (view 0's mask is forced to 0).
        generator: random generator of the latents, noise, timesteps and prompt dropout.
        prompt_dropout: probability of replacing a prompt by "" (:func:`drop_prompts`).
        masked_weight: weight of the missing latent positions in the MSE (:func:`masked_mse`).

    Returns:
        [] fp32 scalar MSE between predicted and true noise.
    """
    targets, masks = batch["targets"], force_reference_mask(batch["masks"])
    with torch.no_grad():
        z0 = encode_views(vae, targets, generator).float()                         # (B, F, 4, h, w)
        z_masked = encode_views(vae, masked_views(batch["inputs"], masks), sample=False).float()
        m = latent_masks(masks, z0.shape[-2:])                                      # (B, F, 1, h, w)
        text = encode_prompts(tokenizer, text_encoder, drop_prompts(batch["prompts"], prompt_dropout, generator))
    noise = torch.randn(z0.shape, generator=generator, device=z0.device, dtype=z0.dtype)
    t = torch.randint(0, scheduler.config.num_train_timesteps, (z0.shape[0],), generator=generator,
                      device=z0.device)
    z_t = scheduler.add_noise(z0, noise, t)                                        # Eq. 6
    eps = predict_noise(unet, unet_input(z_t, m, z_masked, reads_reference_latents(unet)), t, text.float())
    return masked_mse(eps, noise, m, masked_weight)
