"""``VCICNPipeline``: renders + masks + prompt in, completed views out (paper IV.D, reverse diffusion).

A diffusers ``DiffusionPipeline``: ``save_pretrained`` writes ``model_index.json``, ``unet/``, ``vae/``,
``text_encoder/``, ``tokenizer/``, ``scheduler/``; ``from_pretrained`` reads them back (and
``UNetMotionModel.from_pretrained(<dir>/unet)`` opens the denoiser alone).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from diffusers import AutoencoderKL, DDIMScheduler, DiffusionPipeline, SchedulerMixin, UNetMotionModel
from diffusers.utils import BaseOutput
from transformers import CLIPTextModel, CLIPTokenizer

from splatsearch.errors import UserError
from splatsearch.vcicn.conditioning import (
    decode_views,
    encode_prompts,
    encode_views,
    force_reference_mask,
    latent_masks,
    masked_views,
    predict_noise,
    reads_reference_latents,
    reconstruct_views,
    unet_input,
)
from splatsearch.vcicn.ref_kv import set_ref_kv

COMPONENTS = ("unet", "vae", "text_encoder", "tokenizer", "scheduler")


@dataclass
class VCICNPipelineOutput(BaseOutput):
    images: np.ndarray  # (B, F, H, W, 3) uint8; known pixels are the input's, unchanged


class VCICNPipeline(DiffusionPipeline):
    """Multi-view inpainting with DDIM, classifier-free guidance and paste-back of known pixels.

    The stored scheduler's config (the training schedule) is turned into a DDIM scheduler per call.
    """

    model_cpu_offload_seq = "text_encoder->unet->vae"

    def __init__(self, unet: UNetMotionModel, vae: AutoencoderKL, text_encoder: CLIPTextModel,
                 tokenizer: CLIPTokenizer, scheduler: SchedulerMixin, ref_kv: bool = True):
        """Register the components (as :func:`~splatsearch.vcicn.build.build_components` makes them).

        Args:
            unet: the ``UNetMotionModel`` epsilon_theta (9 input channels, or 13 with reference latents).
            vae: the ``AutoencoderKL``.
            text_encoder: the CLIP text encoder tau_phi.
            tokenizer: its tokenizer.
            scheduler: the training noise schedule; each call makes a DDIM scheduler from its config.
            ref_kv: install Ref-KV attention on the UNet (saved in the pipeline config).
        """
        super().__init__()
        self.register_modules(unet=unet, vae=vae, text_encoder=text_encoder, tokenizer=tokenizer,
                              scheduler=scheduler)
        self.register_to_config(ref_kv=ref_kv)
        set_ref_kv(unet, ref_kv)  # attention processors are not saved with the weights

    @classmethod
    def from_pretrained(cls, pretrained_model_name_or_path, **kwargs) -> VCICNPipeline:
        """Load a VCICN folder written by ``save_pretrained``, checked first (:func:`check_vcicn_folder`).

        Args:
            pretrained_model_name_or_path: the local folder.
            **kwargs: passed to ``DiffusionPipeline.from_pretrained`` (``torch_dtype``, ...).

        Returns:
            The pipeline.
        """
        check_vcicn_folder(pretrained_model_name_or_path)
        return super().from_pretrained(pretrained_model_name_or_path, **kwargs)

    @torch.no_grad()
    def __call__(self, images, masks, prompt: str | list[str], num_inference_steps: int = 50,
                 guidance_scale: float = 7.5, negative_prompt: str = "",
                 generator: torch.Generator | None = None) -> VCICNPipelineOutput:
        """Complete B sequences of F views.

        Args:
            images: [B, F, 3, H, W] float tensor in [-1, 1], or [B, F, H, W, 3] uint8 array / nested lists;
                H and W must be multiples of 8.
            masks: [B, F, 1, H, W] or [B, F, H, W], tensor or array; nonzero = missing. View 0's is ignored.
            prompt: one per sequence (or one for all).
            num_inference_steps: DDIM steps (>= 1).
            guidance_scale: classifier-free guidance weight (>= 0); guidance is used when > 1.
            negative_prompt: the unconditional prompt of the guidance.
            generator: (CPU) random generator of the initial noise.

        Returns:
            :class:`VCICNPipelineOutput` whose ``images`` [B, F, H, W, 3] uint8 keep the input's known pixels
            (for tensor input: its uint8 rounding).
        """
        # 1. Check and normalise inputs
        views, known_u8, m = self._prepare_inputs(images, masks)
        b, f, _, h, w = views.shape
        prompts = [prompt] * b if isinstance(prompt, str) else list(prompt)
        self.check_inputs(views, prompts, num_inference_steps, guidance_scale)
        device, dtype = self._execution_device, self.unet.dtype
        views, m = views.to(device), force_reference_mask(m.to(device))

        # 2. Text embeddings; unconditional first when guiding
        cfg = guidance_scale > 1.0
        text = encode_prompts(self.tokenizer, self.text_encoder, ([negative_prompt] * b if cfg else []) + prompts)
        text = text.to(dtype)

        # 3. Conditioning latents: mask and masked views (Eq. 7)
        z_masked = encode_views(self.vae, masked_views(views, m), sample=False).to(dtype)  # (B, F, 4, h/8, w/8)
        m_lat = latent_masks(m, z_masked.shape[-2:]).to(dtype)

        # 4. DDIM timesteps and initial noise
        scheduler = DDIMScheduler.from_config(self.scheduler.config)
        scheduler.set_timesteps(num_inference_steps, device=device)
        latents = torch.randn(z_masked.shape, generator=generator, dtype=torch.float32).to(device, dtype)
        latents = latents * scheduler.init_noise_sigma

        # 5. Denoising loop
        reference = reads_reference_latents(self.unet)
        for t in self.progress_bar(scheduler.timesteps):
            x = unet_input(scheduler.scale_model_input(latents, t), m_lat, z_masked, reference)
            if cfg:
                x = torch.cat([x, x])
            eps = predict_noise(self.unet, x, t.expand(x.shape[0]), text)
            if cfg:
                eps_uncond, eps_text = eps.chunk(2)
                eps = eps_uncond + guidance_scale * (eps_text - eps_uncond)
            latents = scheduler.step(eps, t, latents, generator=generator).prev_sample

        # 6. Decode, then paste the known pixels back exactly
        out = to_uint8(decode_views(self.vae, latents).cpu())                  # (B, F, H, W, 3)
        missing = m.cpu()[:, :, 0, :, :, None].numpy() > 0.5                     # (B, F, H, W, 1)
        self.maybe_free_model_hooks()
        return VCICNPipelineOutput(images=np.where(missing, out, known_u8))

    def reconstruct(self, images) -> np.ndarray:
        """The views through the VAE alone (:func:`~splatsearch.vcicn.conditioning.reconstruct_views`): the
        ceiling of what any completion of this pipeline can draw.

        Args:
            images: [B, F, H, W, 3] uint8 array; H and W multiples of 8.

        Returns:
            [B, F, H, W, 3] uint8.
        """
        images = np.asarray(images)
        views, _, _ = self._prepare_inputs(images, np.zeros(images.shape[:4]))
        return to_uint8(reconstruct_views(self.vae, views.to(self._execution_device)).cpu())

    def check_inputs(self, views: torch.Tensor, prompts: list[str], num_inference_steps: int,
                     guidance_scale: float) -> None:
        """Raise ValueError for inputs the pipeline cannot run.

        Args:
            views: [B, F, 3, H, W] views; H and W multiples of 8, F at most the motion modules' max length.
            prompts: B prompts.
            num_inference_steps: DDIM steps, >= 1.
            guidance_scale: classifier-free guidance weight, >= 0.
        """
        b, f, c, h, w = views.shape
        if c != 3 or h % 8 or w % 8:
            raise ValueError(f"images must be (B, F, 3, H, W) with H and W multiples of 8; got {tuple(views.shape)}")
        if len(prompts) != b:
            raise ValueError(f"got {len(prompts)} prompts for {b} sequences: pass one per sequence or a string")
        if f > self.unet.config.motion_max_seq_length:
            raise ValueError(f"{f} views exceed the motion modules' max length "
                             f"{self.unet.config.motion_max_seq_length}")
        if num_inference_steps < 1 or guidance_scale < 0:
            raise ValueError(f"need num_inference_steps >= 1 and guidance_scale >= 0; got {num_inference_steps}, "
                             f"{guidance_scale}")

    @staticmethod
    def _prepare_inputs(images, masks) -> tuple[torch.Tensor, np.ndarray, torch.Tensor]:
        """-> views (B, F, 3, H, W) in [-1, 1], the known pixels as uint8 (B, F, H, W, 3), masks (B, F, 1, H, W)."""
        if isinstance(images, torch.Tensor):
            views = images.float().clamp(-1, 1)
            known = to_uint8(views)
        else:
            known = np.asarray(images)
            if known.dtype != np.uint8 or known.ndim != 5 or known.shape[-1] != 3:
                raise ValueError(f"numpy images must be uint8 (B, F, H, W, 3); got {known.dtype} {known.shape}")
            views = torch.from_numpy(known).permute(0, 1, 4, 2, 3).float() / 127.5 - 1
        m = torch.as_tensor(np.asarray(masks) if not isinstance(masks, torch.Tensor) else masks)
        m = (m > 0).float()
        if m.ndim == 4:
            m = m[:, :, None]
        if m.shape[:2] + m.shape[3:] != views.shape[:2] + views.shape[3:] or m.shape[2] != 1:
            raise ValueError(f"masks {tuple(m.shape)} do not match images {tuple(views.shape)}: need (B, F, 1, H, W) "
                             "or (B, F, H, W) with the images' B, F, H, W")
        return views, known, m


def to_uint8(x: torch.Tensor) -> np.ndarray:
    """(B, F, 3, H, W) in [-1, 1] -> (B, F, H, W, 3) uint8."""
    return ((x.clamp(-1, 1) + 1) * 127.5).round().to(torch.uint8).permute(0, 1, 3, 4, 2).numpy()


def check_vcicn_folder(path) -> None:
    """Raise a clear error unless ``path`` is a VCICN diffusers folder (pipeline ``save_pretrained``).

    Args:
        path: the folder: ``model_index.json`` naming ``VCICNPipeline`` and one subfolder per component.

    Raises:
        FileNotFoundError: no such folder, no ``model_index.json`` or a missing component.
        UserError: ``model_index.json`` names another pipeline class, or a weights file is unreadable.
    """
    root = Path(path)
    fix = "pass a folder written by VCICNPipeline.save_pretrained or train/finetune.py (its --output_dir)"
    if not root.is_dir():
        raise FileNotFoundError(f"VCICN checkpoint folder {root} does not exist; {fix}")
    index = root / "model_index.json"
    if not index.is_file():
        raise FileNotFoundError(f"{root} has no model_index.json, so it is not a diffusers pipeline folder; {fix}"
                                " (an accelerate checkpoint-N folder is resumed with --resume_from_checkpoint)")
    name = json.loads(index.read_text()).get("_class_name")
    if name != VCICNPipeline.__name__:
        raise UserError(f"{root} holds a {name!r} pipeline, not a VCICNPipeline; {fix}, or convert an "
                         "MVInpainter-O checkpoint with `splatsearch vcicn convert`")
    missing = [c for c in COMPONENTS if not (root / c).is_dir()]
    if missing:
        raise FileNotFoundError(f"VCICN folder {root} lacks {missing}; {fix}")
    from safetensors import SafetensorError, safe_open

    for weights in sorted(root.glob("*/*.safetensors")):
        try:
            with safe_open(str(weights), "pt"):  # reads the header, which must cover the whole file
                pass
        except (SafetensorError, OSError) as e:
            raise UserError(f"{weights} is not a readable safetensors file ({e}): the checkpoint is damaged or "
                            f"was copied in part; copy it again, or {fix}") from None
