"""``splatsearch vcicn bench`` (VCICN timings and sizes) and ``splatsearch vcicn convert`` (MVInpainter-O).

The bench measures, on this machine and in one run: a tiny-preset training step through
``train/finetune.py`` (loader, accelerate, logging included) against the same model and batch size
stepped bare (loss, backward, AdamW), the loader's throughput with 2 workers, a tiny 8-view 20-step
inference, the parameter counts of both presets (built on the meta device: no weights needed) and the
seconds of one 8-view call of a checkpoint (default: the shipped one) at its resolution, per DDIM step
count, with the agent's guidance scale (what ``navigate`` runs), and its VAE's ceiling: the PSNR / SSIM
of harvested target views encoded and decoded with no diffusion (``--ceiling-data``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from splatsearch.agents import shipped_vcicn
from splatsearch.errors import UserError

TRAIN_BATCH, TRAIN_RES, VIEWS = 2, 32, 8  # configs/train/tiny.yaml


def bench(args: argparse.Namespace) -> int:
    import torch

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    results = {"device": "cpu", "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
               "load_average_1min_at_start": round(os.getloadavg()[0], 2),
               "batch": f"{TRAIN_BATCH} sequences x {VIEWS} views x {TRAIN_RES}x{TRAIN_RES}"}
    with tempfile.TemporaryDirectory() as tmp:
        from splatsearch.vcicn.synthetic import write_synthetic_shards

        shards = str(Path(tmp) / "shards" / "shard-*.tar")
        write_synthetic_shards(Path(tmp) / "shards", 32, VIEWS, size=64, seed=args.seed)
        bare_before = bare_step_seconds(args.steps, args.seed)
        results["train_step_s_tiny"] = trainer_step_seconds(shards, Path(tmp) / "run", args.steps, args.seed)
        bare_after = bare_step_seconds(args.steps, args.seed)
        results["bare_fwd_bwd_s_tiny"] = (bare_before + bare_after) / 2
        results["trainer_overhead_ratio"] = results["train_step_s_tiny"] / results["bare_fwd_bwd_s_tiny"]
        results["loader_samples_per_s"] = loader_samples_per_second(shards, args.seed)
    results["train_samples_per_s_consumed"] = TRAIN_BATCH / results["train_step_s_tiny"]
    results["loader_to_consumption_ratio"] = results["loader_samples_per_s"] / results["train_samples_per_s_consumed"]
    results["inference_s_tiny_8views_20steps"] = inference_seconds(args.seed)
    results.update(parameter_counts())
    checkpoint = args.checkpoint or shipped_vcicn()
    if checkpoint is not None:
        results["checkpoint"] = str(checkpoint)
        steps = [int(x) for x in args.inference_steps.split(",")]
        sizes = None if args.resolutions is None else [int(x) for x in args.resolutions.split(",")]
        results.update(checkpoint_inference_seconds(checkpoint, steps, args.seed, sizes))
        if args.ceiling_data is not None:
            results.update(vae_ceiling(checkpoint, args.ceiling_data))
    _print_table(results)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


def bare_step_seconds(steps: int, seed: int) -> float:
    """Median seconds of loss + backward + AdamW step on the tiny model, no trainer around it."""
    import torch

    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.loss import diffusion_loss

    torch.manual_seed(seed)
    c = build_components(load_model_config("tiny"))
    c["vae"].requires_grad_(False).eval()
    c["text_encoder"].requires_grad_(False).eval()
    g = torch.Generator().manual_seed(seed)
    views = torch.rand(TRAIN_BATCH, VIEWS, 3, TRAIN_RES, TRAIN_RES, generator=g) * 2 - 1
    batch = {"targets": views, "inputs": views, "prompts": ["a photo of a chair"] * TRAIN_BATCH,
             "masks": (torch.rand(TRAIN_BATCH, VIEWS, 1, TRAIN_RES, TRAIN_RES, generator=g) > 0.5).float()}
    opt = torch.optim.AdamW(c["unet"].parameters(), lr=1e-4)
    times = []
    for _ in range(steps + 3):
        t0 = time.perf_counter()
        loss = diffusion_loss(c["unet"], c["vae"], c["text_encoder"], c["tokenizer"], c["scheduler"], batch, g, 0.15)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(c["unet"].parameters(), 1.0)
        opt.step()
        opt.zero_grad(set_to_none=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times[3:])


def trainer_step_seconds(shards: str, out: Path, steps: int, seed: int) -> float:
    """Median seconds per optimiser step of ``train/finetune.py`` (tiny preset), run as its own process, from its
    losses.jsonl."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "train.finetune", "--config", "tiny", "--train_data", shards,
           "--output_dir", str(out), "--max_train_steps", str(steps + 3), "--checkpointing_steps", str(10 * steps),
           "--report_to", "none", "--seed", str(seed), "--dataloader_num_workers", "2"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise UserError(f"the trainer failed ({proc.returncode}): {proc.stderr.strip().splitlines()[-1:]}")
    walls = [json.loads(ln)["wall_s"] for ln in (out / "losses.jsonl").read_text().splitlines()]
    return statistics.median(b - a for a, b in zip(walls[2:], walls[3:]))


def loader_samples_per_second(shards: str, seed: int, batches: int = 40) -> float:
    """Sequences per second delivered by the training loader with 2 workers (after the first batch)."""
    from splatsearch.vcicn.data import SequenceTransform, make_train_loader

    loader = make_train_loader(shards, SequenceTransform(TRAIN_RES, VIEWS, seed=seed), TRAIN_BATCH, 2, seed=seed)
    it = iter(loader)
    next(it)
    t0 = time.perf_counter()
    for _ in range(batches):
        next(it)
    return batches * TRAIN_BATCH / (time.perf_counter() - t0)


def call_seconds(pipe, resolution: int, steps: int, guidance: float, seed: int, repeats: int = 1) -> float:
    """Fastest of ``repeats`` calls of ``pipe`` on one sequence of 8 random views and masks at
    ``resolution``, after a 1-step warm-up."""
    import numpy as np
    import torch

    pipe.set_progress_bar_config(disable=True)
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (1, VIEWS, resolution, resolution, 3), dtype=np.uint8)
    masks = rng.random((1, VIEWS, resolution, resolution)) > 0.5
    pipe(images, masks, "a photo of a chair", num_inference_steps=1, guidance_scale=guidance)  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        pipe(images, masks, "a photo of a chair", num_inference_steps=steps, guidance_scale=guidance,
             generator=torch.Generator().manual_seed(seed))
        times.append(time.perf_counter() - t0)
    return min(times)


def inference_seconds(seed: int) -> float:
    """One sequence of 8 views at the tiny preset's resolution, 20 DDIM steps, CFG 7.5 (random weights)."""
    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.pipeline import VCICNPipeline

    cfg = load_model_config("tiny")
    return call_seconds(VCICNPipeline(**build_components(cfg)), cfg.resolution, 20, 7.5, seed)


def checkpoint_inference_seconds(folder: str, steps: list[int], seed: int, resolutions: list[int] | None = None,
                                 repeats: int = 3) -> dict:
    """Fastest of ``repeats`` 8-view calls of the pipeline in ``folder``, at each of ``resolutions`` (default:
    the checkpoint's) and each DDIM step count, with the agent's guidance scale; keyed
    ``inference_s_checkpoint_<res>px_<n>steps``."""
    from splatsearch.agents import load_agent_config
    from splatsearch.vcicn.config import latent_factor
    from splatsearch.vcicn.pipeline import VCICNPipeline

    pipe = VCICNPipeline.from_pretrained(folder)
    factor = latent_factor(pipe.vae.config)
    step = factor * 2 ** (len(pipe.unet.config.block_out_channels) - 1)  # the VAE's factor, the UNet's downsamples
    resolutions = resolutions or [pipe.unet.config.sample_size * factor]
    for res in resolutions:
        if res % step:
            raise UserError(f"--resolutions {res}: not a multiple of {step}, the view size this checkpoint's "
                            "VAE and UNet divide without remainder")
    guidance = load_agent_config("splatsearch").vcicn.guidance_scale
    out = {"checkpoint_guidance_scale": guidance}
    for res in resolutions:
        for n in steps:
            out[f"inference_s_checkpoint_{res}px_{n}steps"] = call_seconds(pipe, res, n, guidance, seed, repeats)
    return out


def vae_ceiling(folder: str, data: str, limit: int = 20) -> dict:
    """PSNR (dB) and SSIM of the target views of ``data`` (a harvest folder, shard or glob; its first
    ``limit`` samples) through the checkpoint's VAE alone: the ceiling of any of its completions."""
    from splatsearch.image_metrics import mean_psnr_ssim
    from splatsearch.shards import iter_samples
    from splatsearch.vcicn.pipeline import VCICNPipeline

    pipe = VCICNPipeline.from_pretrained(folder)
    pairs = []
    for n, sample in enumerate(iter_samples(data)):
        if n >= limit:
            break
        pairs += zip(pipe.reconstruct(sample.targets[None])[0], sample.targets)
    if not pairs:
        raise UserError(f"--ceiling-data {data} holds no sample")
    psnr_db, ssim = mean_psnr_ssim(pairs)
    return {"vae_ceiling_views": len(pairs), "vae_ceiling_psnr_db": psnr_db, "vae_ceiling_ssim": ssim}


def parameter_counts() -> dict:
    from splatsearch.vcicn.build import count_parameters
    from splatsearch.vcicn.config import load_model_config

    return {f"params_{name}": count_parameters(load_model_config(name)) for name in ("tiny", "sd15")}


def _print_table(results: dict) -> None:
    rows = []
    for key, value in results.items():
        if isinstance(value, dict):
            rows += [(f"{key}.{k}", f"{v / 1e6:.2f} M") for k, v in value.items()]
        else:
            rows.append((key, f"{value:.4g}" if isinstance(value, float) else str(value)))
    width = max(len(k) for k, _ in rows)
    print("\n".join(f"{k:<{width}}  {v}" for k, v in rows))


def convert(args: argparse.Namespace) -> int:
    from splatsearch.vcicn.convert import convert_mvinpainter
    from splatsearch.vcicn.pipeline import VCICNPipeline

    if args.base is not None:
        base = VCICNPipeline.from_pretrained(args.base)
    else:
        from splatsearch.vcicn.build import build_components
        from splatsearch.vcicn.config import load_model_config

        cfg = load_model_config(args.config, args.overrides)
        if cfg.sd_inpaint_path is None:
            raise UserError("convert needs the frozen parts (VAE, text encoder, tokenizer): pass "
                             "--base <VCICN folder> or --set sd_inpaint_path=<SD1.5-inpainting folder> "
                             "--set motion_adapter_path=<folder>")
        base = VCICNPipeline(**build_components(cfg))
    report = convert_mvinpainter(args.checkpoint, base, args.output_dir, args.lora_alpha)
    print(report.summary())
    print(f"wrote {args.output_dir}")
    return 0
