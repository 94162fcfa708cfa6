"""``TrainConfig``: every setting of ``train/finetune.py``, one flag per field (diffusers' names).

Precedence: field defaults < ``--config`` preset (``configs/train/<name>.yaml`` or a path) <
``--set key=value`` < explicit ``--flag value``.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from dataclasses import dataclass, field

from splatsearch.errors import UserError


def _f(default, help: str, **kw):
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class TrainConfig:
    # Model and data
    model: str = _f("tiny", "model preset in configs/model/ or a YAML path (architecture; local weights paths)")
    pretrained_model_name_or_path: str | None = _f(None, "a VCICN pipeline folder to start from (e.g. a converted "
                                                          "MVInpainter-O); overrides the model preset's weights")
    train_data: str | None = _f(None, "training shards: path, glob or brace pattern (webdataset .tar)")
    validation_data: str | None = _f(None, "validation shards (same format); none: no validation")
    output_dir: str = _f("runs/vcicn", "checkpoints, logs, losses.jsonl and the final pipeline")
    logging_dir: str = _f("logs", "tensorboard folder, relative to output_dir")
    seed: int = _f(0, "seed of everything: init, data order, masks, noise")
    resolution: int | None = _f(None, "training size in pixels (square); default: the model preset's")
    num_views: int = _f(8, "views per sequence, N_R (paper: 8)")
    reference_latents: bool = _f(False, "concatenate view 0's latent to every view's UNet input (13 channels; ours, "
                                        "not the paper's: a path to view 0 the UNet cannot miss). A loaded UNet of 9 "
                                        "channels is widened, the new ones starting at 0")
    # Loader
    dataloader_num_workers: int = _f(2, "loader worker processes per training process")
    shuffle_buffer: int = _f(64, "samples held for shuffling")
    bad_shards: str = _f("fail", "a shard or sample that cannot be read: fail (one error naming it) or skip (warn, "
                                 "count and train on the rest)", choices=("fail", "skip"))
    mask_dilation: int = _f(0, "dilate the harvested masks by this many pixels")
    random_mask_prob: float = _f(0.0, "probability of adding random rectangles to a view's mask (views 1..)")
    object_mask_prob: float = _f(0.0, "probability of masking the whole object in a view (views 1..), so that only "
                                      "view 0 shows it (MVInpainter's object masks; needs samples with object "
                                      "masks, as harvests store them)")
    object_mask_dilation: int = _f(4, "dilate those object masks by this many pixels (ours)")
    target_masked_prob: float = _f(0.0, "probability of conditioning on the target masked with the harvested mask "
                                        "instead of the render")
    masked_loss_weight: float = _f(1.0, "weight of the missing latent positions in the training MSE, against 1 for "
                                        "the known ones (ours; 1 = Eq. 8's plain MSE). Validation loss stays plain")
    prompt_dropout: float = _f(0.15, "probability of replacing the prompt by '' "
                                     "(classifier-free guidance; MVInpainter 0.15)")
    # Optimisation
    train_batch_size: int = _f(1, "sequences per process per micro-step")
    gradient_accumulation_steps: int = _f(1, "micro-steps per optimiser step")
    max_train_steps: int = _f(10000, "optimiser steps")
    learning_rate: float = _f(1e-4, "AdamW learning rate")
    adam_beta1: float = _f(0.9, "AdamW beta1")
    adam_beta2: float = _f(0.999, "AdamW beta2")
    adam_weight_decay: float = _f(0.01, "AdamW weight decay")
    adam_epsilon: float = _f(1e-8, "AdamW epsilon")
    max_grad_norm: float = _f(1.0, "gradient clipping norm")
    lr_scheduler: str = _f("constant_with_warmup", "diffusers get_scheduler name (constant, cosine, linear, ...)")
    lr_warmup_steps: int = _f(500, "warm-up optimiser steps")
    mixed_precision: str | None = _f(None, "no | fp16 | bf16 (frozen VAE and text encoder run in it; the UNet "
                                           "stays fp32); default: accelerate's (launch --mixed_precision or its "
                                           "config file), as in diffusers' examples",
                                     choices=("no", "fp16", "bf16"))
    gradient_checkpointing: bool = _f(False, "recompute UNet activations in the backward pass")
    trainable: str = _f("all", "all | motion_modules | lora "
                               "(motion modules + LoRA on spatial attention, as MVInpainter)",
                        choices=("all", "motion_modules", "lora"))
    lora_rank: int = _f(128, "LoRA rank (MVInpainter: 128)")
    lora_alpha: int = _f(128, "LoRA alpha")
    use_ema: bool = _f(False, "keep an EMA of the UNet weights (used for validation and the final save)")
    ema_decay: float = _f(0.9999, "EMA decay")
    # Checkpoints, validation, logging
    checkpointing_steps: int = _f(2000, "save_state every N optimiser steps (output_dir/checkpoint-N)")
    checkpoints_total_limit: int | None = _f(None, "keep at most this many checkpoints")
    resume_from_checkpoint: str | None = _f(None, "a checkpoint-N folder or 'latest'")
    validation_steps: int = _f(500, "validate every N optimiser steps")
    validation_batches: int = _f(4, "validation batches for the loss")
    validation_inference_steps: int = _f(20, "DDIM steps of the validation grid")
    validation_guidance_scale: float = _f(7.5, "CFG scale of the validation grid (MVInpainter: 7.5 for novel views)")
    early_stopping_patience: int | None = _f(None, "stop after this many validations without a lower loss")
    early_stopping_min_delta: float = _f(0.0, "improvement smaller than this does not count")
    vae_pretrain_steps: int = _f(0, "fit a randomly initialised VAE (tiny preset) as an autoencoder of the "
                                    "training views for this many steps first (ours; 0 = keep the VAE as loaded)")
    vae_learning_rate: float = _f(1e-3, "AdamW learning rate of the VAE pretraining")
    vae_lr_decay_steps: int = _f(0, "decay the VAE's learning rate to 0 along a half cosine over the last N of "
                                    "--vae_pretrain_steps (ours; 0 = constant). A function of the step, so a "
                                    "resumed run with a longer --vae_pretrain_steps decays from where it stands")
    vae_kl_weight: float = _f(1e-6, "weight of the KL term in the VAE pretraining")
    vae_gradient_weight: float = _f(0.0, "weight of the image-gradient L1 term in the VAE pretraining (keeps edges)")
    vae_batch_size: int | None = _f(None, "sequences per VAE pretraining batch (x num_views views); "
                                          "default: train_batch_size")
    vae_crop: int | None = _f(None, "train the VAE on random square crops of this size (ours: 4x fewer pixels per "
                                    "step at half the side; the VAE is convolutional); default: whole views")
    vae_checkpointing_steps: int = _f(500, "save the VAE pretraining's state (resumable) and measure its "
                                           "ceiling on --validation_data every N of its steps")
    report_to: str = _f("tensorboard", "accelerate tracker: tensorboard | wandb | all | none")


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def build_parser(defaults: TrainConfig | None = None, preset: str | None = None) -> argparse.ArgumentParser:
    """The trainer's flags; their help shows ``defaults`` (the chosen ``--config`` preset's values)."""
    from splatsearch.cli import override_example

    defaults = defaults or TrainConfig()
    shown = f"--config {preset}'s" if preset else "without --config"
    parser = argparse.ArgumentParser(description="Fine-tune VCICN (paper V.B). Launch with `accelerate launch`. "
                                                 f"Defaults shown: {shown}.")
    parser.add_argument("--config", default=None, help="preset in configs/train/ (tiny, paper) or a YAML path")
    key, value = override_example(TrainConfig)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a config field, e.g. --set {key}={value}; repeatable (a --flag wins)")
    hints = typing.get_type_hints(TrainConfig)
    for f in dataclasses.fields(TrainConfig):
        tp = hints[f.name]
        base = next((a for a in typing.get_args(tp) if a is not type(None)), tp)
        kw = {"type": _bool, "nargs": "?", "const": True} if base is bool else {"type": base}
        if "choices" in f.metadata:
            kw["choices"] = f.metadata["choices"]
        parser.add_argument(f"--{f.name}", default=None,
                            help=f"{f.metadata['help']} (default: {getattr(defaults, f.name)})", **kw)
    return parser


def parse_args(argv: list[str] | None = None) -> TrainConfig:
    from splatsearch.config import load_config

    pre = argparse.ArgumentParser(add_help=False)  # --config and --set first, so that --help shows their values
    pre.add_argument("--config", default=None)
    pre.add_argument("--set", dest="overrides", action="append", default=[])
    known, _ = pre.parse_known_args(argv)
    base = load_config(TrainConfig, "train", known.config, known.overrides)
    args = build_parser(base, known.config).parse_args(argv)
    flags = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
             if getattr(args, f.name) is not None}
    cfg = dataclasses.replace(base, **flags)
    check_config(cfg)
    return cfg


def check_config(cfg: TrainConfig) -> None:
    if cfg.train_data is None:
        raise UserError("no --train_data: pass webdataset shards, e.g. --train_data 'data/train/shard-*.tar'")
    if cfg.use_ema and cfg.trainable == "lora":
        raise UserError("--use_ema with --trainable lora is not supported: use one of them")
    for name in ("train_batch_size", "gradient_accumulation_steps", "max_train_steps", "checkpointing_steps",
                 "validation_steps", "num_views", "vae_checkpointing_steps"):
        if getattr(cfg, name) < 1:
            raise UserError(f"--{name} must be >= 1, got {getattr(cfg, name)}")


def run_main(prog: str, body, interrupted: str | None = None) -> int:
    """A training script's exit code: 0 when ``body()`` returns; bad data or settings are one line
    ``<prog>: error: ...`` (2), Ctrl-C one line too (130, ``interrupted``: how to resume), without a traceback.
    SIGTERM counts as Ctrl-C: it is what ``accelerate launch`` sends its script when the launcher alone gets
    the Ctrl-C, so the line is the same whether the launcher or its whole process group is interrupted."""
    import logging
    import signal
    import sys
    import threading

    from splatsearch.cli import INTERRUPTED

    def terminated(signum, frame):
        raise KeyboardInterrupt

    logging.basicConfig(format="%(asctime)s - %(levelname)s - %(name)s - %(message)s", datefmt="%m/%d/%Y %H:%M:%S",
                        level=logging.INFO)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminated) if main_thread else None
    try:
        body()
    except (UserError, FileNotFoundError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(interrupted or INTERRUPTED, file=sys.stderr, flush=True)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    return 0
