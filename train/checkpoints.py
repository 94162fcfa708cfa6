"""Checkpoints: accelerate ``save_state`` folders whose model weights are diffusers folders.

``output_dir/checkpoint-N/`` holds the optimiser, LR scheduler, RNG and early-stopping state
(accelerate) and ``unet/`` (``UNetMotionModel.save_pretrained``), ``unet_ema/`` with EMA, or
``unet_trainable.safetensors`` (motion modules + LoRA) when training LoRA.
"""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path

from accelerate import Accelerator
from diffusers import UNetMotionModel
from diffusers.training_utils import EMAModel
from safetensors.torch import load_file, save_file

from splatsearch.errors import UserError

logger = logging.getLogger(__name__)

CHECKPOINT = re.compile(r"^checkpoint-(\d+)$")


def register_checkpoint_hooks(accelerator: Accelerator, ema: EMAModel | None, lora: bool) -> None:
    """Make ``save_state`` / ``load_state`` write and read the UNet (and EMA) as diffusers folders."""

    def save_hook(models, weights, output_dir):
        if accelerator.is_main_process:
            for model in models:
                unet = accelerator.unwrap_model(model)
                if lora:
                    trained = {n: p.detach().cpu().contiguous() for n, p in unet.named_parameters() if p.requires_grad}
                    save_file(trained, str(Path(output_dir) / "unet_trainable.safetensors"))
                else:
                    unet.save_pretrained(Path(output_dir) / "unet")
                weights.pop()  # accelerate must not write its own copy
            if ema is not None:
                ema.save_pretrained(Path(output_dir) / "unet_ema")

    def load_hook(models, input_dir):
        while models:
            unet = accelerator.unwrap_model(models.pop())
            if lora:
                state = load_file(str(Path(input_dir) / "unet_trainable.safetensors"))
                missing = {n for n, p in unet.named_parameters() if p.requires_grad} - set(state)
                if missing:
                    raise UserError(f"{input_dir}: unet_trainable.safetensors lacks {sorted(missing)[:3]}...; was the "
                                     "checkpoint written with the same --trainable / --lora_rank?")
                unet.load_state_dict(state, strict=False)
            else:
                unet.load_state_dict(UNetMotionModel.from_pretrained(Path(input_dir) / "unet").state_dict())
        if ema is not None:
            loaded = EMAModel.from_pretrained(Path(input_dir) / "unet_ema", model_cls=UNetMotionModel)
            ema.load_state_dict(loaded.state_dict())
            ema.to(accelerator.device)

    accelerator.register_save_state_pre_hook(save_hook)
    accelerator.register_load_state_pre_hook(load_hook)


def list_checkpoints(output_dir: str | Path) -> list[Path]:
    """``checkpoint-N`` folders of a run, oldest first."""
    root = Path(output_dir)
    found = [p for p in root.iterdir() if p.is_dir() and CHECKPOINT.match(p.name)] if root.is_dir() else []
    return sorted(found, key=lambda p: int(CHECKPOINT.match(p.name).group(1)))


def save_checkpoint(accelerator: Accelerator, output_dir: str | Path, step: int, total_limit: int | None) -> Path:
    """``save_state`` to ``checkpoint-<step>``, first pruning the oldest beyond ``total_limit``."""
    if accelerator.is_main_process and total_limit is not None:
        old = list_checkpoints(output_dir)
        for path in old[:max(0, len(old) - total_limit + 1)]:
            shutil.rmtree(path)
    path = Path(output_dir) / f"checkpoint-{step}"
    partial = path.with_name(path.name + ".tmp")  # renamed when every process has written: an interrupted
    if accelerator.is_main_process and partial.exists():  # save never looks like a checkpoint to resume
        shutil.rmtree(partial)
    accelerator.wait_for_everyone()
    accelerator.save_state(str(partial))
    accelerator.wait_for_everyone()
    if accelerator.is_main_process:
        if path.exists():
            shutil.rmtree(path)
        partial.rename(path)
    accelerator.wait_for_everyone()
    return path


def is_complete(path: Path) -> bool:
    """Does ``path`` hold what ``accelerator.save_state`` writes last: the optimiser and the RNG states?
    (A folder emptied or cut short by hand has not; our own saves are renamed from ``.tmp`` when whole.)"""
    return any(path.glob("optimizer*.bin")) and any(path.glob("random_states_*.pkl"))


def resolve_resume(output_dir: str | Path, value: str | None) -> Path | None:
    """``--resume_from_checkpoint``: a folder, or ``latest``: the newest complete one, each newer incomplete
    one named in a warning (None if the run has no complete checkpoint yet). An incomplete folder named
    explicitly is an error."""
    if value is None:
        return None
    if value == "latest":
        found = list_checkpoints(output_dir)
        while found and not is_complete(found[-1]):
            logger.warning(f"{found[-1]} is incomplete (no optimiser or RNG state): resuming from the checkpoint "
                           "before it")
            found.pop()
        return found[-1] if found else None
    path = Path(value)
    if not path.is_dir():
        path = Path(output_dir) / value
    if not path.is_dir() or not CHECKPOINT.match(path.name):
        raise FileNotFoundError(f"--resume_from_checkpoint {value}: no checkpoint-N folder there; use 'latest' or "
                                f"one of {[p.name for p in list_checkpoints(output_dir)]}")
    if not is_complete(path):
        raise UserError(f"--resume_from_checkpoint {value}: {path} is incomplete (no optimiser or RNG state); resume "
                        f"from another (one of {[p.name for p in list_checkpoints(output_dir) if is_complete(p)]}) "
                        "or with 'latest'")
    return path


#: Settings a resumed run may change: where to resume from, and how long to train (extending a run).
RESUMABLE_CHANGES = ("resume_from_checkpoint", "max_train_steps")


def check_rerun(output_dir: str | Path, cfg, resume_path: Path | None) -> list[str]:
    """Refuse a run that would mix with the one already in ``output_dir``: a new run (no
    ``--resume_from_checkpoint``) where checkpoints exist, or a resume whose settings differ from the
    recorded ``config.yaml`` in any key but :data:`RESUMABLE_CHANGES`. Returns those changed keys (to log)."""
    import yaml

    from splatsearch.config import differing_keys, to_dict

    out = Path(output_dir)
    found = list_checkpoints(out)
    if resume_path is None and cfg.resume_from_checkpoint is None and found:
        raise UserError(f"{out} holds {found[-1].name} of an earlier run: resume it with --resume_from_checkpoint "
                        "latest, or give a new --output_dir (starting over here would overwrite its losses.jsonl)")
    recorded = out / "config.yaml"
    if resume_path is None or not recorded.is_file():
        return []
    diff = differing_keys(yaml.safe_load(recorded.read_text()) or {}, to_dict(cfg))
    if bad := [k for k in diff if k not in RESUMABLE_CHANGES]:
        raise UserError(f"--resume_from_checkpoint: {recorded} was written with other settings ({', '.join(bad)} "
                        f"differ); resume with the run's own settings (only {', '.join(RESUMABLE_CHANGES)} may "
                        "change), or give a new --output_dir")
    return [k for k in diff if k != "resume_from_checkpoint"]


def checkpoint_step(path: Path) -> int:
    return int(CHECKPOINT.match(path.name).group(1))


class EarlyStopping:
    """Stop when the validation loss has not improved by ``min_delta`` for ``patience`` validations.

    Registered with ``accelerator.register_for_checkpointing`` so it resumes with the run.
    """

    def __init__(self, patience: int | None, min_delta: float = 0.0):
        self.patience, self.min_delta = patience, min_delta
        self.best, self.best_step, self.bad = float("inf"), -1, 0

    def update(self, loss: float, step: int) -> bool:
        """Record a validation loss; True when training should stop."""
        if loss < self.best - self.min_delta:
            self.best, self.best_step, self.bad = loss, step, 0
        else:
            self.bad += 1
        return self.patience is not None and self.bad >= self.patience

    def state_dict(self) -> dict:
        return {"best": self.best, "best_step": self.best_step, "bad": self.bad}

    def load_state_dict(self, state: dict) -> None:
        self.best, self.best_step, self.bad = state["best"], state["best_step"], state["bad"]

