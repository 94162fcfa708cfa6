"""The VCICN input x_t of Eq. 7, prompt embeddings tau_phi(c), and one denoiser call.

Layouts: views are (B, F, C, H, W) at the VCICN boundary (B sequences of F = N_R views, pixels in
[-1, 1]); masks (B, F, 1, H, W) with 1 = missing. ``UNetMotionModel`` itself wants (B, C, F, h, w)
and text embeddings repeated per view, (B*F, 77, D); :func:`predict_noise` hides both.

Channel order is SD-inpainting's ``[z_t, M, z(1-M)]`` (the paper writes Eq. 7 as
``[z_t, z(1-M), M]``; the SD order is what SD / MVInpainter weights expect).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers import AutoencoderKL, AutoencoderTiny, UNetMotionModel
from transformers import CLIPTextModel, CLIPTokenizer

from splatsearch.vcicn.config import unet_in_channels

VAE = AutoencoderKL | AutoencoderTiny  # SD's KL autoencoder, or a norm-free TAESD-style one (tiny_f4)


def force_reference_mask(masks: torch.Tensor) -> torch.Tensor:
    """Masks (B, F, 1, H, W) with view 0's set to 0: the robot's observation is the reference (IV.D).

    Args:
        masks: [B, F, 1, H, W] float masks, 1 = missing.

    Returns:
        [B, F, 1, H, W] a copy with ``[:, 0]`` zero.
    """
    masks = masks.clone()
    masks[:, 0] = 0
    return masks


def masked_views(views: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """I (1 - M) in pixel space: (B, F, 3, H, W) with missing pixels set to 0 (mid-grey in [-1, 1]).

    Args:
        views: [B, F, 3, H, W] float pixels in [-1, 1].
        masks: [B, F, 1, H, W] float masks, >= 0.5 = missing.

    Returns:
        [B, F, 3, H, W] in the dtype of ``views``.
    """
    return views * (masks < 0.5).to(views.dtype)


def vae_latents(vae: VAE, x: torch.Tensor, generator: torch.Generator | None = None,
                sample: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
    """(unscaled latents, KL per image or None) of images x (N, 3, H, W): ``AutoencoderKL``'s posterior sample
    (or mode, ``sample=False``); ``AutoencoderTiny`` is deterministic and has no KL."""
    out = vae.encode(x)
    if isinstance(vae, AutoencoderTiny):
        return out.latents, None
    dist = out.latent_dist
    return (dist.sample(generator) if sample else dist.mode()), dist.kl()


def encode_views(vae: VAE, views: torch.Tensor, generator: torch.Generator | None = None,
                 sample: bool = True) -> torch.Tensor:
    """VAE latents z (B, F, 4, H/f, W/f), scaled; ``sample=False`` takes the posterior mode.

    Args:
        vae: the VAE, ``AutoencoderKL`` or ``AutoencoderTiny`` (``views`` are cast to its dtype).
        views: [B, F, 3, H, W] float pixels in [-1, 1].
        generator: random generator of the posterior sample.
        sample: sample the posterior (True) or take its mode.

    Returns:
        [B, F, 4, H/f, W/f] latents x ``vae.config.scaling_factor``, in the VAE's dtype (f: :func:`latent_factor`).
    """
    b, f = views.shape[:2]
    z, _ = vae_latents(vae, views.flatten(0, 1).to(vae.dtype), generator, sample)
    return (z * vae.config.scaling_factor).unflatten(0, (b, f))


def decode_views(vae: VAE, z: torch.Tensor) -> torch.Tensor:
    """Latents (B, F, 4, h, w), scaled as :func:`encode_views` returns them -> pixels (B, F, 3, H, W), float32.

    Args:
        vae: the VAE (``z`` is cast to its dtype).
        z: [B, F, 4, h, w] latents x ``vae.config.scaling_factor``.

    Returns:
        [B, F, 3, H, W] float32 decoded pixels (not clamped).
    """
    out = vae.decode(z.flatten(0, 1).to(vae.dtype) / vae.config.scaling_factor).sample
    return out.unflatten(0, z.shape[:2]).float()


@torch.no_grad()
def reconstruct_views(vae: VAE, views: torch.Tensor) -> torch.Tensor:
    """The views through the VAE alone, D(E(I)) with the posterior mode and no diffusion: whatever the
    UNet predicts, VCICN decodes latents of this space, so this is the ceiling of any completion.

    Args:
        vae: the VAE.
        views: [B, F, 3, H, W] float pixels in [-1, 1].

    Returns:
        [B, F, 3, H, W] float32 decoded pixels, clamped to [-1, 1].
    """
    return decode_views(vae, encode_views(vae, views, sample=False)).clamp(-1, 1)


def latent_masks(masks: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Down-sampled masks M-hat (B, F, 1, h, w), nearest (as SD-inpainting and MVInpainter).

    Args:
        masks: [B, F, 1, H, W] float masks, 1 = missing.
        size: (h, w) of the latents.

    Returns:
        [B, F, 1, h, w] in the dtype of ``masks``.
    """
    return F.interpolate(masks.flatten(0, 1), size=size, mode="nearest").unflatten(0, masks.shape[:2])


def unet_input(z_t: torch.Tensor, mask_latents: torch.Tensor, masked_latents: torch.Tensor,
               reference_latents: bool = False) -> torch.Tensor:
    """x_t of Eq. 7 in SD order: (B, F, 4 + 1 + 4, h, w); with ``reference_latents`` (ours) view 0's
    masked latent, which is E(I_0) since view 0's mask is 0 (:func:`force_reference_mask`), appended to every
    view: (B, F, 13, h, w).

    Args:
        z_t: [B, F, 4, h, w] noisy latents.
        mask_latents: [B, F, 1, h, w] down-sampled masks M-hat (cast to the dtype of ``z_t``).
        masked_latents: [B, F, 4, h, w] latents of the masked views (cast likewise).
        reference_latents: append ``masked_latents[:, 0]`` to each view's channels.

    Returns:
        [B, F, 9, h, w], or [B, F, 13, h, w] with ``reference_latents``, in the dtype of ``z_t``.
    """
    parts = [z_t, mask_latents.to(z_t.dtype), masked_latents.to(z_t.dtype)]
    if reference_latents:
        parts.append(masked_latents[:, :1].to(z_t.dtype).expand_as(z_t))
    return torch.cat(parts, dim=2)


def reads_reference_latents(unet: UNetMotionModel) -> bool:
    """Whether ``unet`` takes view 0's latent as 4 more input channels (its config: 13 instead of 9); a UNet
    wrapped for data-parallel training (``DistributedDataParallel``) is read through its ``module``."""
    return getattr(unet, "module", unet).config.in_channels == unet_in_channels(True)


@torch.no_grad()
def encode_prompts(tokenizer: CLIPTokenizer, text_encoder: CLIPTextModel, prompts: list[str]) -> torch.Tensor:
    """tau_phi(c): CLIP last hidden states (B, 77, D), padded to the tokenizer's max length.

    Args:
        tokenizer: the CLIP tokenizer (prompts are truncated to its ``model_max_length``, 77).
        text_encoder: the CLIP text encoder.
        prompts: B prompts.

    Returns:
        [B, 77, D] embeddings on the text encoder's device, in its dtype (no gradient).
    """
    ids = tokenizer(prompts, padding="max_length", max_length=tokenizer.model_max_length, truncation=True,
                    return_tensors="pt").input_ids.to(text_encoder.device)
    return text_encoder(ids).last_hidden_state


def predict_noise(unet: UNetMotionModel, x_t: torch.Tensor, timesteps: torch.Tensor,
                  text_embeddings: torch.Tensor) -> torch.Tensor:
    """epsilon_theta(x_t, tau_phi(c), t): x_t (B, F, C, h, w), timesteps (B,), text (B, 77, D) -> (B, F, 4, h, w).

    Args:
        unet: the motion UNet (Ref-KV reads ``num_views`` = F).
        x_t: [B, F, C, h, w] UNet input (:func:`unet_input`; C = 9, or 13 with reference latents).
        timesteps: [B] int diffusion timestep of each sequence, shared by its views.
        text_embeddings: [B, 77, D] prompt embeddings (:func:`encode_prompts`).

    Returns:
        [B, F, 4, h, w] predicted noise.
    """
    num_views = x_t.shape[1]
    sample = x_t.permute(0, 2, 1, 3, 4)  # (B, C, F, h, w): UNetMotionModel reads frames from dim 2
    context = text_embeddings.repeat_interleave(num_views, dim=0)  # (B*F, 77, D)
    eps = unet(sample, timesteps, encoder_hidden_states=context,
               cross_attention_kwargs={"num_views": num_views}).sample  # (B, 4, F, h, w)
    return eps.permute(0, 2, 1, 3, 4)
