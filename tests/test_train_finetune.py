"""train/finetune.py end to end on the tiny preset: resume, checkpoints, validation, early stopping,
final pipeline folder, LoRA, 2 processes, overfitting four samples."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from accelerate.state import AcceleratorState

from train.finetune import main
from train.synthetic import write_synthetic_shards

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_shards")
    write_synthetic_shards(root / "train", 8, size=32)
    write_synthetic_shards(root / "val", 2, size=32, seed=1)
    return str(root / "train" / "shard-*.tar"), str(root / "val" / "shard-*.tar")


def _train(out, shards, *extra):
    AcceleratorState._reset_state(True)
    args = ["--config", "tiny", "--train_data", shards[0], "--output_dir", str(out), "--report_to", "none",
            "--dataloader_num_workers", "0", "--lr_warmup_steps", "2", "--vae_pretrain_steps", "0", *extra]
    assert main(args) == 0
    return _losses(out)


def _losses(out, split="train"):
    lines = [json.loads(ln) for ln in (Path(out) / "losses.jsonl").read_text().splitlines()]
    return {r["step"]: r["loss"] for r in lines if r["split"] == split}


def test_resume_gives_the_same_next_losses(tmp_path, shards):
    common = ["--max_train_steps", "6", "--checkpointing_steps", "3", "--train_batch_size", "1"]
    straight = _train(tmp_path / "a", shards, *common)
    assert sorted(straight) == [1, 2, 3, 4, 5, 6]
    (tmp_path / "b").mkdir()
    shutil.copytree(tmp_path / "a" / "checkpoint-3", tmp_path / "b" / "checkpoint-3")
    resumed = _train(tmp_path / "b", shards, *common, "--resume_from_checkpoint", "latest")
    assert sorted(resumed) == [4, 5, 6]
    np.testing.assert_allclose([resumed[s] for s in (4, 5, 6)], [straight[s] for s in (4, 5, 6)], rtol=1e-5)


def test_validation_early_stopping_checkpoints_and_final_folder(tmp_path, shards):
    out = tmp_path / "run"
    _train(out, shards, "--validation_data", shards[1], "--max_train_steps", "5", "--validation_steps", "1",
           "--validation_inference_steps", "2", "--validation_batches", "1", "--train_batch_size", "1",
           "--early_stopping_patience", "1", "--early_stopping_min_delta", "100",
           "--checkpointing_steps", "1", "--checkpoints_total_limit", "1", "--use_ema")
    summary = json.loads((out / "training_summary.json").read_text())
    assert summary["steps"] == 2 and summary["best_validation_step"] == 1  # no 100-unit improvement: stop
    assert sorted(_losses(out, "validation")) == [1, 2]
    assert sorted(p.name for p in out.glob("checkpoint-*")) == ["checkpoint-2"]
    assert (out / "checkpoint-2" / "unet" / "config.json").is_file() and (out / "checkpoint-2" / "unet_ema").is_dir()
    assert (out / "validation" / "step-000002.png").is_file() and (out / "config.yaml").is_file()
    from splatsearch.vcicn.pipeline import VCICNPipeline
    VCICNPipeline.from_pretrained(out)
    with pytest.raises(FileNotFoundError, match="checkpoint-N"):
        _train(tmp_path / "run", shards, "--resume_from_checkpoint", "checkpoint-99")


def test_lora_trains_motion_modules_and_merges(tmp_path, shards):
    from diffusers import UNetMotionModel

    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.pipeline import VCICNPipeline

    VCICNPipeline(**build_components(load_model_config("tiny"))).save_pretrained(tmp_path / "base")
    base = UNetMotionModel.from_pretrained(tmp_path / "base" / "unet").state_dict()
    _train(tmp_path / "lora", shards, "--pretrained_model_name_or_path", str(tmp_path / "base"), "--trainable", "lora",
           "--lora_rank", "4", "--lora_alpha", "4", "--max_train_steps", "2", "--train_batch_size", "1", "--checkpointing_steps", "1",
           "--learning_rate", "1e-2")
    assert (tmp_path / "lora" / "checkpoint-1" / "unet_trainable.safetensors").is_file()
    tuned = UNetMotionModel.from_pretrained(tmp_path / "lora" / "unet").state_dict()
    assert tuned.keys() == base.keys()  # merged: no LoRA keys left
    assert torch.equal(tuned["conv_in.weight"], base["conv_in.weight"])
    q = "down_blocks.0.attentions.0.transformer_blocks.0.attn1.to_q.weight"
    mm = next(k for k in base if "motion_modules" in k and k.endswith("to_q.weight"))
    assert not torch.equal(tuned[q], base[q]) and not torch.equal(tuned[mm], base[mm])


def test_overfitting_four_samples_halves_the_loss(tmp_path):
    write_synthetic_shards(tmp_path / "four", 4, size=32)
    losses = _train(tmp_path / "run", (str(tmp_path / "four" / "shard-*.tar"),), "--max_train_steps", "100",
                    "--train_batch_size", "4", "--prompt_dropout", "0", "--learning_rate", "2e-3",
                    "--checkpointing_steps", "1000", "--lr_warmup_steps", "5")
    values = [losses[s] for s in sorted(losses)]
    assert np.mean(values[-10:]) < 0.5 * np.mean(values[:10])


def test_two_process_cpu_training(tmp_path, shards):
    out = tmp_path / "ddp"
    # accelerate's --cpu flag would start one process (multi-CPU needs MPI there); --multi_gpu starts torchrun,
    # and the script joins a gloo group on the CPU when no accelerator is present.
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu", "--num_processes", "2", "--num_machines", "1",
           "--mixed_precision", "no", "--dynamo_backend", "no", str(ROOT / "train" / "finetune.py"),
           "--config", "tiny", "--train_data", shards[0], "--validation_data", shards[1], "--output_dir", str(out),
           "--max_train_steps", "3", "--checkpointing_steps", "2", "--validation_steps", "3",
           "--validation_inference_steps", "2", "--report_to", "none", "--dataloader_num_workers", "1",
           "--vae_pretrain_steps", "2"]  # the main process fits the VAE, the other waits and loads it
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((out / "training_summary.json").read_text())["num_processes"] == 2
    assert sorted(_losses(out)) == [1, 2, 3] and (out / "checkpoint-2" / "unet").is_dir()
    assert (out / "vae_pretrained" / "config.json").is_file()
    assert (out / "model_index.json").is_file()
