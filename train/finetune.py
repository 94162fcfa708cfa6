"""Fine-tune VCICN (paper V.B): ``accelerate launch train/finetune.py --config configs/train/<preset>.yaml``.

Several processes on a CPU-only machine: ``accelerate launch --multi_gpu --num_processes 2 train/finetune.py``
(torchrun + gloo; accelerate's ``--cpu`` flag starts a single process unless MPI is set up).

Diffusers conventions: Accelerator with gradient accumulation and mixed precision, frozen VAE and
text encoder, optional EMA / LoRA, ``get_scheduler``, ``save_state`` checkpoints written as diffusers
folders, ``--resume_from_checkpoint latest``, validation and early stopping, a final
``VCICNPipeline.save_pretrained(output_dir)``. Every process draws its noise from a generator seeded
by (seed, micro-step, process), and the loader is seeded too, so a resumed run continues exactly.
Writes ``config.yaml`` and ``losses.jsonl`` (one line per optimiser step, with the seconds since the
first batch was asked for, and one per validation). Logs (Python ``logging``, INFO) diffusers' run
banner (samples, batch sizes, accumulation, steps, output folder) and, at the end, where the pipeline
was saved. An unreadable shard is one error naming
it (``--bad_shards skip`` trains without it); Ctrl-C prints one line and exits 130.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from accelerate import Accelerator
from accelerate.logging import get_logger
from accelerate.utils import ProjectConfiguration, set_seed
from diffusers.optimization import get_scheduler
from tqdm.auto import tqdm

from splatsearch.config import save_config, to_dict
from splatsearch.pictures import loss_curve
from splatsearch.vcicn.data import (
    make_train_loader,
    readable_shards,
    to_device,
    view_size_warning,
)
from splatsearch.vcicn.loss import diffusion_loss
from train.checkpoints import (
    EarlyStopping,
    check_rerun,
    checkpoint_step,
    register_checkpoint_hooks,
    resolve_resume,
    save_checkpoint,
)
from train.config import TrainConfig, parse_args, run_main
from train.loaders import sequence_transform, vae_loader, validation_batches
from train.setup import configure_trainable, load_components, make_ema, merged_unet, prepare_frozen
from train.vae import pretrained_vae
from train.validation import completion_grid, save_grid, vae_ceiling, validation_loss

logger = get_logger(__name__, log_level="INFO")
WEIGHT_DTYPES = {"no": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}


@dataclass
class Run:
    """What one training process holds."""

    cfg: TrainConfig
    accelerator: Accelerator
    components: dict        # vae, text_encoder, tokenizer, scheduler (frozen) and the unwrapped unet
    unet: torch.nn.Module   # prepared (DDP-wrapped when multi-process)
    optimizer: torch.optim.Optimizer
    lr_scheduler: object
    ema: object | None
    stopper: EarlyStopping
    log_path: Path
    train_shards: list[str]  # the readable ones (--bad_shards skip leaves the others out)
    train_samples: int
    resume_path: Path | None  # the checkpoint --resume_from_checkpoint names (None: a new run)


def setup(cfg: TrainConfig) -> Run:
    out = Path(cfg.output_dir)
    accelerator = Accelerator(
        cpu=not _has_accelerator(),  # lets torchrun-launched processes on a CPU-only machine form a gloo group
        gradient_accumulation_steps=cfg.gradient_accumulation_steps, mixed_precision=cfg.mixed_precision,
        log_with=None if cfg.report_to == "none" else cfg.report_to,
        project_config=ProjectConfiguration(project_dir=str(out), logging_dir=str(out / cfg.logging_dir)))
    set_seed(cfg.seed)
    resume_path = resolve_resume(out, cfg.resume_from_checkpoint)  # a wrong name fails before the VAE's pretraining
    for key in check_rerun(out, cfg, resume_path):
        logger.warning(f"resuming {resume_path} with {key} = {getattr(cfg, key)} (config.yaml records the new value)")
    shards, samples = readable_shards(cfg.train_data, cfg.bad_shards)
    components = load_components(cfg)
    if (warning := view_size_warning(shards, sequence_transform(cfg, components).resolution)) is not None:
        logger.warning(warning)
    if cfg.vae_pretrain_steps > 0:
        pretrained_vae(components, cfg, accelerator, vae_loader(cfg, components, shards),
                       validation_batches(cfg, components) if accelerator.is_main_process else None)
    prepare_frozen(components, accelerator.device, WEIGHT_DTYPES[accelerator.mixed_precision])
    unet = components["unet"]
    params = configure_trainable(unet, cfg)
    ema = make_ema(unet, cfg)
    if ema is not None:
        ema.to(accelerator.device)
    optimizer = torch.optim.AdamW(params, lr=cfg.learning_rate, betas=(cfg.adam_beta1, cfg.adam_beta2),
                                  weight_decay=cfg.adam_weight_decay, eps=cfg.adam_epsilon)
    lr_scheduler = get_scheduler(cfg.lr_scheduler, optimizer,
                                 num_warmup_steps=cfg.lr_warmup_steps * accelerator.num_processes,
                                 num_training_steps=cfg.max_train_steps * accelerator.num_processes)
    register_checkpoint_hooks(accelerator, ema, lora=cfg.trainable == "lora")
    prepared, optimizer, lr_scheduler = accelerator.prepare(unet, optimizer, lr_scheduler)
    stopper = EarlyStopping(cfg.early_stopping_patience, cfg.early_stopping_min_delta)
    accelerator.register_for_checkpointing(stopper)
    return Run(cfg, accelerator, components, prepared, optimizer, lr_scheduler, ema, stopper, out / "losses.jsonl",
               shards, samples, resume_path)


def resume(run: Run) -> int:
    """Load the checkpoint named by ``--resume_from_checkpoint``; returns the global step to continue from."""
    path = run.resume_path
    if path is None:
        if run.cfg.resume_from_checkpoint is not None:
            logger.info(f"no checkpoint in {run.cfg.output_dir}: starting a new run")
        _truncate_log(run.log_path, 0, run.accelerator)
        return 0
    logger.info(f"resuming from {path}")
    run.accelerator.load_state(str(path))
    step = checkpoint_step(path)
    _truncate_log(run.log_path, step, run.accelerator)
    return step


def train_micro_step(run: Run, batch: dict, micro_step: int) -> torch.Tensor:
    """One forward/backward of L_D (Eq. 8); the optimiser steps when accumulation is complete."""
    acc, c = run.accelerator, run.components
    seed = np.random.SeedSequence([run.cfg.seed, micro_step, acc.process_index]).generate_state(1)[0]
    gen = torch.Generator(acc.device).manual_seed(int(seed))
    with acc.accumulate(run.unet):
        loss = diffusion_loss(run.unet, c["vae"], c["text_encoder"], c["tokenizer"], c["scheduler"],
                              to_device(batch, acc.device), gen, run.cfg.prompt_dropout, run.cfg.masked_loss_weight)
        acc.backward(loss)
        if acc.sync_gradients:
            acc.clip_grad_norm_(run.unet.parameters(), run.cfg.max_grad_norm)
        run.optimizer.step()
        run.lr_scheduler.step()
        run.optimizer.zero_grad(set_to_none=True)
    return loss.detach()


BEST = "best"  # output_dir/best: the pipeline at the lowest validation loss so far, with its step.json


def validate(run: Run, batches: list[dict], step: int, ceiling: dict) -> bool:
    """Validation loss + completion grid (main process), logged with the VAE's ``ceiling`` (:func:`vae_ceiling`
    of these batches); the pipeline at a new lowest loss goes to ``output_dir/best``. Returns True if early
    stopping says stop."""
    acc, unet = run.accelerator, run.accelerator.unwrap_model(run.unet)
    out = Path(run.cfg.output_dir)
    stop = torch.zeros((), device=acc.device)
    if acc.is_main_process:
        if run.ema is not None:
            run.ema.store(unet.parameters())
            run.ema.copy_to(unet.parameters())
        unet.eval()
        loss = validation_loss(unet, run.components, batches, run.cfg.seed, acc.device)
        grid = completion_grid(_pipeline(run, unet), batches[0], run.cfg.validation_inference_steps,
                               run.cfg.validation_guidance_scale, run.cfg.seed)
        stop += run.stopper.update(loss, step)
        if run.stopper.best_step == step:  # LoRA is merged into a copy: training goes on with the adapters
            best = copy.deepcopy(unet) if getattr(unet, "peft_config", None) else unet
            save_pipeline(_pipeline(run, merged_unet(best)), out / BEST)
            (out / BEST / "step.json").write_text(json.dumps({"step": step, "validation_loss": loss}) + "\n")
        unet.train()
        if run.ema is not None:
            run.ema.restore(unet.parameters())
        save_grid(grid, out, step)
        acc.log({"validation_loss": loss, **ceiling}, step=step)
        logger.info(f"step {step}: validation loss {loss:.4f}; the VAE alone on the validation targets (the ceiling "
                    f"of any completion): {ceiling['vae_psnr']:.2f} dB PSNR, SSIM {ceiling['vae_ssim']:.3f}")
        _log_images(acc, grid, step)
        _append_log(run.log_path, {"step": step, "split": "validation", "loss": loss, **ceiling})
        loss_curve(run.log_path, out / "loss_curve.png")
    acc.wait_for_everyone()
    return bool(acc.reduce(stop, reduction="sum").item() > 0)


def make_loaders(run: Run, start_step: int):
    """The endless training loader (resumed past ``start_step``) and the validation batches (main process)."""
    cfg, acc = run.cfg, run.accelerator
    transform = sequence_transform(cfg, run.components)
    loader = make_train_loader(run.train_shards, transform, cfg.train_batch_size, cfg.dataloader_num_workers,
                               cfg.shuffle_buffer, cfg.seed, acc.process_index, acc.num_processes,
                               skip_batches=start_step * cfg.gradient_accumulation_steps, bad_shards=cfg.bad_shards)
    return loader, validation_batches(cfg, run.components) if acc.is_main_process else []


def train(run: Run, start_step: int) -> int:
    """The loop: micro-steps, then per optimiser step EMA, logging, checkpoints, validation, early stopping."""
    cfg, acc = run.cfg, run.accelerator
    accum = cfg.gradient_accumulation_steps
    loader, val_batches = make_loaders(run, start_step)
    # the frozen VAE's ceiling on the validation targets: computed once, logged at every validation
    ceiling = vae_ceiling(run.components["vae"], val_batches, acc.device) if val_batches else {}
    step, micro, running = start_step, start_step * accum, 0.0
    bar = tqdm(total=cfg.max_train_steps, initial=step, desc="steps", disable=not acc.is_local_main_process)
    run.unet.train()
    start = time.perf_counter()
    try:
        for batch in loader:
            if step >= cfg.max_train_steps:
                break
            loss = train_micro_step(run, batch, micro)
            micro += 1
            running += acc.gather(loss).mean().item() / accum
            if not acc.sync_gradients:
                continue
            step += 1
            if run.ema is not None:
                run.ema.step(run.unet.parameters())
            record = {"step": step, "split": "train", "loss": running, "lr": run.lr_scheduler.get_last_lr()[0],
                      "wall_s": round(time.perf_counter() - start, 4)}
            acc.log({"train_loss": running, "lr": record["lr"]}, step=step)
            if acc.is_main_process:
                _append_log(run.log_path, record)
            bar.update(1)
            bar.set_postfix(loss=f"{running:.4f}")
            running = 0.0
            if step % cfg.checkpointing_steps == 0:
                save_checkpoint(acc, cfg.output_dir, step, cfg.checkpoints_total_limit)
            if cfg.validation_data and step % cfg.validation_steps == 0 and validate(run, val_batches, step, ceiling):
                logger.info(f"early stopping at step {step}: best validation loss {run.stopper.best:.4f} "
                            f"at step {run.stopper.best_step}")
                break
    finally:  # the bar's line ends before any error is printed
        bar.close()
    return step


def save_final(run: Run, step: int) -> None:
    """``VCICNPipeline.save_pretrained(output_dir)`` (EMA weights if kept; LoRA merged) and a summary."""
    acc = run.accelerator
    acc.wait_for_everyone()
    if acc.is_main_process:
        unet = acc.unwrap_model(run.unet)
        if run.ema is not None:
            run.ema.copy_to(unet.parameters())
        pipe = _pipeline(run, merged_unet(unet).eval())
        save_pipeline(pipe, Path(run.cfg.output_dir))
        loss_curve(run.log_path, Path(run.cfg.output_dir) / "loss_curve.png")
        summary = {"steps": step, "best_validation_loss": None if math.isinf(run.stopper.best) else run.stopper.best,
                   "best_validation_step": run.stopper.best_step, "num_processes": acc.num_processes}
        (Path(run.cfg.output_dir) / "training_summary.json").write_text(json.dumps(summary, indent=2))
    logger.info(f"saved the VCICN pipeline after {step} steps to {Path(run.cfg.output_dir).resolve()} "
                "(load it with VCICNPipeline.from_pretrained, or pass it as --checkpoint)")
    acc.end_training()


def save_pipeline(pipe, out: Path) -> None:
    """``save_pretrained`` into a temporary folder, then move each part into ``out`` (checkpoints and logs
    stay), ``model_index.json`` last: an interrupted save leaves no index beside missing parts. The frozen
    VAE and text encoder are saved in full precision, and then put back in the dtype they ran in."""
    import shutil

    partial = out / ".pipeline.tmp"
    if partial.exists():
        shutil.rmtree(partial)
    frozen = [m for m in (pipe.vae, pipe.text_encoder) if m.dtype != torch.float32]
    dtypes = [m.dtype for m in frozen]
    for m in frozen:
        m.to(dtype=torch.float32)
    pipe.save_pretrained(partial)
    for m, dtype in zip(frozen, dtypes):
        m.to(dtype=dtype)
    for part in sorted(partial.iterdir(), key=lambda p: p.name == "model_index.json"):  # the index last
        target = out / part.name
        if target.is_dir():
            shutil.rmtree(target)
        part.replace(target)
    partial.rmdir()


def banner(run: Run, start_step: int) -> list[str]:
    """What the run is about to do, as diffusers' training examples log it."""
    cfg, acc = run.cfg, run.accelerator
    total = cfg.train_batch_size * cfg.gradient_accumulation_steps * acc.num_processes
    return ["***** Running training *****",
            f"  Num examples = {run.train_samples} (in {len(run.train_shards)} shards)",
            f"  Instantaneous batch size per device = {cfg.train_batch_size}",
            f"  Total train batch size (w. parallel, distributed & accumulation) = {total}",
            f"  Gradient Accumulation steps = {cfg.gradient_accumulation_steps}",
            f"  Total optimization steps = {cfg.max_train_steps}"
            + (f", resuming at step {start_step}" if start_step else ""),
            f"  Output dir = {Path(cfg.output_dir).resolve()}"]


def main(argv: list[str] | None = None) -> int:
    def body():
        cfg = parse_args(argv)
        run = setup(cfg)
        logger.info(run.accelerator.state, main_process_only=False)
        if run.accelerator.is_main_process:
            save_config(cfg, cfg.output_dir)
            run.accelerator.init_trackers("vcicn", config=_flat(to_dict(cfg)))
        start = resume(run)
        for line in banner(run, start):
            logger.info(line)
        save_final(run, train(run, start))

    return run_main("finetune", body, INTERRUPTED)


#: What Ctrl-C prints: the checkpoints stay, and a rerun without --resume_from_checkpoint is refused beside them.
INTERRUPTED = "interrupted; resume with the same command and --resume_from_checkpoint latest"


def _pipeline(run: Run, unet):
    from splatsearch.vcicn.pipeline import VCICNPipeline

    c = run.components
    pipe = VCICNPipeline(unet=unet, vae=c["vae"], text_encoder=c["text_encoder"], tokenizer=c["tokenizer"],
                         scheduler=c["scheduler"], ref_kv=_uses_ref_kv(unet))
    pipe.set_progress_bar_config(disable=True)
    return pipe


def _has_accelerator() -> bool:
    backend = getattr(torch, "accelerator", None)  # torch >= 2.6
    return backend.is_available() if backend is not None else torch.cuda.is_available()


def _uses_ref_kv(unet) -> bool:
    return any(getattr(p, "ref_kv", False) for p in unet.attn_processors.values())


def _log_images(acc: Accelerator, grid: np.ndarray, step: int) -> None:
    for tracker in acc.trackers:
        if tracker.name == "tensorboard":
            tracker.writer.add_images("validation/inputs_completions_targets", grid[None], step, dataformats="NHWC")


def _append_log(path: Path, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


def _truncate_log(path: Path, step: int, acc: Accelerator) -> None:
    """Drop log lines past ``step`` (a resumed run rewrites them)."""
    if acc.is_main_process and path.is_file():
        kept = [ln for ln in path.read_text().splitlines() if ln and json.loads(ln)["step"] <= step]
        path.write_text("".join(ln + "\n" for ln in kept))


def _flat(d: dict) -> dict:
    return {k: v if isinstance(v, (int, float, str, bool)) else str(v) for k, v in d.items()}


if __name__ == "__main__":
    sys.exit(main())
