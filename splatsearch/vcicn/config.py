"""Typed model config of VCICN (paper IV.D); presets in ``configs/model/{tiny,sd15}.yaml``.

The architecture blocks (``unet``, ``vae``, ``text_encoder``, ``scheduler``) are the keyword
arguments of the diffusers / transformers classes they build, so a preset reads like the
``config.json`` files of a diffusers folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: SD-inpainting input channels, in this order: z_t (4), mask (1), z_masked (4); see ``conditioning``.
IN_CHANNELS = 9
LATENT_CHANNELS = 4


@dataclass
class VCICNModelConfig:
    name: str = "tiny"                        # the preset's name, recorded in the checkpoint
    resolution: int = 64                      # pixels, square; latents: resolution / latent_factor (MVInpainter-O: 256)
    num_views: int = 8                        # N_R
    ref_kv: bool = True                       # MVInpainter's Ref-KV in spatial self-attention
    # Ours, not the paper's: view 0's latent E(I_0) concatenated to every view's UNet input, 13
    # channels in all, a path to view 0 that the tiny UNet cannot miss (with Ref-KV alone it ignored view 0).
    reference_latents: bool = False
    unet: dict = field(default_factory=dict)          # UNetMotionModel kwargs (in_channels: unet_in_channels)
    vae: dict = field(default_factory=dict)           # AutoencoderKL kwargs
    text_encoder: dict = field(default_factory=dict)  # CLIPTextConfig kwargs
    scheduler: dict = field(default_factory=dict)     # DDPMScheduler kwargs (training noise schedule, Eq. 6)
    # Local weights (diffusers layout). None: random init of the architecture above.
    sd_inpaint_path: str | None = None        # SD1.5-inpainting folder: unet/ vae/ text_encoder/ tokenizer/
    motion_adapter_path: str | None = None    # AnimateDiff MotionAdapter folder


def unet_in_channels(reference_latents: bool) -> int:
    """The UNet's input channels: SD-inpainting's 9, plus view 0's 4 latent channels with ``reference_latents``."""
    return IN_CHANNELS + (LATENT_CHANNELS if reference_latents else 0)


def latent_factor(vae_config) -> int:
    """Pixels per latent along a side: 2 ** (VAE blocks - 1) (SD: 8), from a VAE's config or config dict
    (``AutoencoderKL``'s ``block_out_channels`` or ``AutoencoderTiny``'s ``encoder_block_out_channels``)."""
    get = vae_config.get if isinstance(vae_config, dict) else lambda k: getattr(vae_config, k, None)
    blocks = get("block_out_channels") or get("encoder_block_out_channels")
    return 2 ** (len(blocks) - 1)


def load_model_config(preset: str = "tiny", overrides: list[str] | tuple[str, ...] = ()) -> VCICNModelConfig:
    """``configs/model/<preset>.yaml`` (or a YAML path) with ``key.sub=value`` overrides.

    Args:
        preset: a preset name (``tiny``, ``sd15``) or the path of a YAML file.
        overrides: ``key.sub=value`` strings applied on top of the preset.

    Returns:
        The :class:`VCICNModelConfig`.
    """
    from splatsearch.config import load_config

    return load_config(VCICNModelConfig, "model", preset, overrides)
