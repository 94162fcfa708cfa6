"""Model side of the trainer: load the components, choose what trains, LoRA (peft), EMA."""

from __future__ import annotations

import torch
from diffusers import UNetMotionModel
from diffusers.training_utils import EMAModel

from splatsearch.vcicn.build import build_components, widen_conv_in
from splatsearch.vcicn.config import load_model_config, unet_in_channels
from train.config import TrainConfig

#: Spatial attention projections (MVInpainter's LoRA targets); the negative look-ahead skips motion modules.
LORA_TARGETS = r"^(?!.*motion_modules).*attn[12]\.(to_q|to_k|to_v|to_out\.0)$"


def load_components(cfg: TrainConfig) -> dict:
    """unet, vae, text_encoder, tokenizer, scheduler: from a VCICN folder or the model preset; with
    ``reference_latents`` the UNet takes view 0's latent too (a loaded one is widened)."""
    if cfg.pretrained_model_name_or_path is not None:
        from splatsearch.vcicn.pipeline import VCICNPipeline

        pipe = VCICNPipeline.from_pretrained(cfg.pretrained_model_name_or_path)
        components = {name: getattr(pipe, name) for name in ("unet", "vae", "text_encoder", "tokenizer", "scheduler")}
        if cfg.reference_latents:
            widen_conv_in(components["unet"], unet_in_channels(True))
        return components
    # the training resolution is the model's (its UNet's sample_size says so in the saved config)
    overrides = [f"resolution={cfg.resolution}"] if cfg.resolution else []
    if cfg.reference_latents:
        overrides.append("reference_latents=true")
    return build_components(load_model_config(cfg.model, overrides))


def configure_trainable(unet: UNetMotionModel, cfg: TrainConfig) -> list[torch.nn.Parameter]:
    """Freeze what does not train; add LoRA for ``trainable: lora``. Returns the trained parameters."""
    if cfg.trainable == "lora":  # add_adapter freezes everything but the LoRA weights
        from peft import LoraConfig

        unet.add_adapter(LoraConfig(r=cfg.lora_rank, lora_alpha=cfg.lora_alpha, init_lora_weights="gaussian",
                                    target_modules=LORA_TARGETS))
    for name, p in unet.named_parameters():
        p.requires_grad_(cfg.trainable == "all" or "motion_modules" in name or "lora_" in name)
    if cfg.gradient_checkpointing:
        unet.enable_gradient_checkpointing()
    return [p for p in unet.parameters() if p.requires_grad]


def prepare_frozen(components: dict, device: torch.device, dtype: torch.dtype) -> None:
    """The VAE and the text encoder do not train: no grad, eval mode, in the mixed-precision dtype."""
    for name in ("vae", "text_encoder"):
        components[name].requires_grad_(False).eval().to(device)
        if dtype != torch.float32:
            components[name].to(dtype=dtype)


def make_ema(unet: UNetMotionModel, cfg: TrainConfig) -> EMAModel | None:
    if not cfg.use_ema:
        return None
    return EMAModel(unet.parameters(), decay=cfg.ema_decay, model_cls=UNetMotionModel, model_config=unet.config)


def merged_unet(unet: UNetMotionModel) -> UNetMotionModel:
    """The UNet to save: LoRA (if any) merged into the base weights and removed."""
    if getattr(unet, "peft_config", None):
        unet.fuse_lora()
        unet.unload_lora()
    return unet
