"""Build the VCICN components from a :class:`VCICNModelConfig` (random init or local weights).

The denoiser is diffusers' ``UNetMotionModel`` with 9 input channels (13 with ``reference_latents``):
SD-inpainting spatial layers, AnimateDiff motion modules attending across the N_R views, and Ref-KV
(``ref_kv.py``).
"""

from __future__ import annotations

from pathlib import Path

import torch
from diffusers import (
    AutoencoderKL,
    AutoencoderTiny,
    DDPMScheduler,
    MotionAdapter,
    UNet2DConditionModel,
    UNetMotionModel,
)
from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

from splatsearch.vcicn.config import IN_CHANNELS, LATENT_CHANNELS, VCICNModelConfig, latent_factor, unet_in_channels
from splatsearch.vcicn.ref_kv import set_ref_kv
from splatsearch.vcicn.tokenizer import build_char_tokenizer


def build_unet(cfg: VCICNModelConfig) -> UNetMotionModel:
    """The motion UNet: from local SD-inpainting + MotionAdapter weights, or random; 9 input channels, or 13
    with ``cfg.reference_latents`` (the 4 more start at zero on loaded weights: :func:`widen_conv_in`).

    Args:
        cfg: the model config; ``sd_inpaint_path`` and ``motion_adapter_path`` both set (local diffusers
            folders) or both None (random init of ``cfg.unet``).

    Returns:
        The ``UNetMotionModel`` (epsilon_theta) with Ref-KV installed as ``cfg.ref_kv`` says.

    Raises:
        ValueError: only one path set, or a UNet without 9 input channels.
    """
    if (cfg.sd_inpaint_path is None) != (cfg.motion_adapter_path is None):
        raise ValueError("model config: set both sd_inpaint_path and motion_adapter_path (local diffusers "
                         f"folders) or neither; got {cfg.sd_inpaint_path!r} and {cfg.motion_adapter_path!r}")
    if cfg.sd_inpaint_path is not None:
        unet2d = UNet2DConditionModel.from_pretrained(_require_dir(cfg.sd_inpaint_path, "unet"))
        if unet2d.config.in_channels != IN_CHANNELS:
            raise ValueError(f"{cfg.sd_inpaint_path}/unet has {unet2d.config.in_channels} input channels; VCICN "
                             "needs an SD *inpainting* UNet (9 channels: z_t, mask, z_masked)")
        adapter = MotionAdapter.from_pretrained(_require_dir(cfg.motion_adapter_path))
        unet = widen_conv_in(UNetMotionModel.from_unet2d(unet2d, motion_adapter=adapter),
                             unet_in_channels(cfg.reference_latents))
    else:
        unet = UNetMotionModel(in_channels=unet_in_channels(cfg.reference_latents), out_channels=LATENT_CHANNELS,
                               sample_size=cfg.resolution // latent_factor(cfg.vae), **cfg.unet)
    set_ref_kv(unet, cfg.ref_kv)
    return unet


def widen_conv_in(unet: UNetMotionModel, in_channels: int) -> UNetMotionModel:
    """``unet`` with ``in_channels`` inputs, the added ones weighted 0 (as diffusers' InstructPix2Pix example
    widens SD's first convolution), so that it predicts exactly what it did until it trains on them.

    Args:
        unet: a trained UNet with at most ``in_channels`` input channels.
        in_channels: the channels wanted.

    Returns:
        ``unet`` itself, its ``conv_in`` and ``config.in_channels`` replaced when they were fewer.

    Raises:
        ValueError: the UNet has more input channels than ``in_channels``.
    """
    old = unet.conv_in
    if old.in_channels == in_channels:
        return unet
    if old.in_channels > in_channels:
        raise ValueError(f"a UNet with {old.in_channels} input channels cannot take {in_channels}")
    new = torch.nn.Conv2d(in_channels, old.out_channels, old.kernel_size, old.stride, old.padding,
                          dtype=old.weight.dtype, device=old.weight.device)
    with torch.no_grad():
        new.weight.zero_()
        new.weight[:, :old.in_channels] = old.weight
        new.bias.copy_(old.bias)
    unet.conv_in = new
    unet.register_to_config(in_channels=in_channels)
    return unet


def build_vae(cfg: VCICNModelConfig) -> AutoencoderKL | AutoencoderTiny:
    """The VAE: from ``<sd_inpaint_path>/vae``, or random (``cfg.vae``; ``_class_name: AutoencoderTiny`` there
    builds diffusers' norm-free TAESD autoencoder instead of ``AutoencoderKL``).

    Args:
        cfg: the model config.

    Returns:
        The autoencoder (RGB in and out).
    """
    if cfg.sd_inpaint_path is not None:
        return AutoencoderKL.from_pretrained(_require_dir(cfg.sd_inpaint_path, "vae"))
    kwargs = dict(cfg.vae)
    name = kwargs.pop("_class_name", "AutoencoderKL")
    classes = {"AutoencoderKL": AutoencoderKL, "AutoencoderTiny": AutoencoderTiny}
    if name not in classes:
        raise ValueError(f"model config: vae._class_name {name!r} is none of {sorted(classes)}")
    return classes[name](in_channels=3, out_channels=3, **kwargs)


def build_text_encoder(cfg: VCICNModelConfig) -> tuple[CLIPTextModel, CLIPTokenizer]:
    """CLIP text encoder tau_phi (Eq. 8) and its tokenizer.

    Args:
        cfg: the model config; without ``sd_inpaint_path`` a random ``cfg.text_encoder`` and the local
            character-level tokenizer (:func:`~splatsearch.vcicn.tokenizer.build_char_tokenizer`).

    Returns:
        (text_encoder, tokenizer).
    """
    if cfg.sd_inpaint_path is not None:
        return (CLIPTextModel.from_pretrained(_require_dir(cfg.sd_inpaint_path, "text_encoder")),
                CLIPTokenizer.from_pretrained(_require_dir(cfg.sd_inpaint_path, "tokenizer")))
    tokenizer = build_char_tokenizer(cfg.text_encoder.get("max_position_embeddings", 77))
    text_cfg = CLIPTextConfig(**cfg.text_encoder, bos_token_id=tokenizer.bos_token_id,
                              eos_token_id=tokenizer.eos_token_id, pad_token_id=tokenizer.pad_token_id)
    return CLIPTextModel(text_cfg), tokenizer


def build_scheduler(cfg: VCICNModelConfig) -> DDPMScheduler:
    """Training noise schedule alpha_t of Eq. 6.

    Args:
        cfg: the model config (``cfg.scheduler``: ``DDPMScheduler`` kwargs).

    Returns:
        The ``DDPMScheduler``.
    """
    return DDPMScheduler(**cfg.scheduler)


def build_components(cfg: VCICNModelConfig) -> dict:
    """All pipeline components: unet, vae, text_encoder, tokenizer, scheduler.

    Args:
        cfg: the model config.

    Returns:
        A dict of the five components by name (the keyword arguments of ``VCICNPipeline``).
    """
    text_encoder, tokenizer = build_text_encoder(cfg)
    return {"unet": build_unet(cfg), "vae": build_vae(cfg), "text_encoder": text_encoder,
            "tokenizer": tokenizer, "scheduler": build_scheduler(cfg)}


def count_parameters(cfg: VCICNModelConfig) -> dict[str, int]:
    """Parameter counts of the architecture, built on the meta device (no memory, no weights).

    Args:
        cfg: the model config (its weight paths are ignored).

    Returns:
        Counts by name: unet, unet_motion_modules, unet_spatial, vae, text_encoder.
    """
    arch = VCICNModelConfig(**{**cfg.__dict__, "sd_inpaint_path": None, "motion_adapter_path": None})
    with torch.device("meta"):
        unet, vae = build_unet(arch), build_vae(arch)
        text_encoder, _ = build_text_encoder(arch)
    motion = sum(p.numel() for n, p in unet.named_parameters() if "motion_modules" in n)
    total = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    return {"unet": total(unet), "unet_motion_modules": motion, "unet_spatial": total(unet) - motion,
            "vae": total(vae), "text_encoder": total(text_encoder)}


def _require_dir(root: str, sub: str | None = None) -> str:
    path = Path(root) / sub if sub else Path(root)
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"{path} is not a diffusers/transformers model folder (no config.json); "
                                "point the model config at a local download in diffusers format")
    return str(path)
