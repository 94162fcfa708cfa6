"""train/finetune.py end to end on the tiny preset: resume, checkpoints, validation, early stopping,
final pipeline folder, LoRA, 2 processes, overfitting four samples."""

import json
import logging
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from accelerate.state import AcceleratorState

from splatsearch.vcicn.synthetic import write_synthetic_shards
from train.finetune import main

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


def test_mixed_precision_comes_from_accelerate_unless_a_flag_names_it(shards, tmp_path, monkeypatch):
    """As in diffusers' examples: no --mixed_precision takes accelerate's (launch --mixed_precision sets
    ACCELERATE_MIXED_PRECISION); the frozen VAE runs in it and the UNet stays fp32."""
    from train.config import parse_args
    from train.finetune import setup

    base = ["--config", "tiny", "--train_data", shards[0], "--output_dir", str(tmp_path), "--report_to", "none",
            "--vae_pretrain_steps", "0"]
    assert parse_args(base).mixed_precision is None
    monkeypatch.setenv("ACCELERATE_MIXED_PRECISION", "bf16")
    for flags, want in (([], "bf16"), (["--mixed_precision", "no"], "no")):
        AcceleratorState._reset_state(True)
        run = setup(parse_args(base + flags))
        assert run.accelerator.mixed_precision == want
        assert run.components["vae"].dtype == (torch.bfloat16 if want == "bf16" else torch.float32)
        assert next(run.unet.parameters()).dtype == torch.float32
    AcceleratorState._reset_state(True)


def test_resume_gives_the_same_next_losses(tmp_path, shards):
    common = ["--max_train_steps", "6", "--checkpointing_steps", "3", "--train_batch_size", "1"]
    straight = _train(tmp_path / "a", shards, *common)
    assert sorted(straight) == [1, 2, 3, 4, 5, 6]
    (tmp_path / "b").mkdir()
    shutil.copytree(tmp_path / "a" / "checkpoint-3", tmp_path / "b" / "checkpoint-3")
    (tmp_path / "b" / "checkpoint-5").mkdir()  # issue 25.4: an empty newer one is passed over, not loaded
    resumed = _train(tmp_path / "b", shards, *common, "--resume_from_checkpoint", "latest")
    assert sorted(resumed) == [4, 5, 6]
    np.testing.assert_allclose([resumed[s] for s in (4, 5, 6)], [straight[s] for s in (4, 5, 6)], rtol=1e-5)


def test_a_rerun_that_would_mix_with_the_run_in_its_folder_is_refused(tmp_path, shards, capsys):
    """Rerunning the trainer without --resume_from_checkpoint beside checkpoint-2 started over from step 0 and
    rewrote losses.jsonl; a resume with another --learning_rate, --train_data or --resolution took them silently.
    Only resume_from_checkpoint and max_train_steps may change (extending a run)."""
    out = tmp_path / "run"
    common = ["--checkpointing_steps", "2", "--train_batch_size", "1"]
    _train(out, shards, "--max_train_steps", "2", *common)
    losses = (out / "losses.jsonl").read_text()
    for extra, named in (([], "holds checkpoint-2 of an earlier run: resume it with --resume_from_checkpoint"),
                         (["--resume_from_checkpoint", "latest", "--learning_rate", "0.5"], "learning_rate differ"),
                         (["--resume_from_checkpoint", "latest", "--train_data", shards[1]], "train_data differ")):
        AcceleratorState._reset_state(True)
        capsys.readouterr()
        assert main(["--config", "tiny", "--train_data", shards[0], "--output_dir", str(out), "--report_to", "none",
                     "--dataloader_num_workers", "0", "--lr_warmup_steps", "2", "--vae_pretrain_steps", "0",
                     "--max_train_steps", "2", *common, *extra]) == 2
        assert named in capsys.readouterr().err
        assert (out / "losses.jsonl").read_text() == losses
    resumed = _train(out, shards, "--max_train_steps", "3", *common, "--resume_from_checkpoint", "latest")
    assert sorted(resumed) == [1, 2, 3]  # extended by one step


def test_validation_early_stopping_checkpoints_and_final_folder(tmp_path, shards, capsys):
    out = tmp_path / "run"
    _train(out, shards, "--validation_data", shards[1], "--max_train_steps", "5", "--validation_steps", "1",
           "--validation_inference_steps", "2", "--validation_batches", "1", "--train_batch_size", "1",
           "--early_stopping_patience", "1", "--early_stopping_min_delta", "100",
           "--checkpointing_steps", "1", "--checkpoints_total_limit", "1", "--use_ema")
    summary = json.loads((out / "training_summary.json").read_text())
    assert summary["steps"] == 2 and summary["best_validation_step"] == 1  # no 100-unit improvement: stop
    assert sorted(_losses(out, "validation")) == [1, 2]
    val = [json.loads(ln) for ln in (out / "losses.jsonl").read_text().splitlines() if '"validation"' in ln]
    assert all(0.0 < r["vae_ssim"] <= 1.0 and 0.0 < r["vae_psnr"] < 60.0 for r in val)  # the VAE's ceiling
    assert val[0]["vae_psnr"] == val[1]["vae_psnr"]  # the frozen VAE: the same ceiling at every validation
    assert (out / "checkpoint-2" / "unet" / "config.json").is_file() and (out / "checkpoint-2" / "unet_ema").is_dir()
    assert (out / "validation" / "step-000002.png").is_file() and (out / "config.yaml").is_file()
    assert (out / "loss_curve.png").is_file()
    from diffusers import UNetMotionModel

    from splatsearch.vcicn.pipeline import VCICNPipeline
    VCICNPipeline.from_pretrained(out)
    # the lowest validation loss (step 1) is kept as a pipeline of its own, its weights the EMA's of that step
    best = json.loads((out / "best" / "step.json").read_text())
    assert best["step"] == 1 and best["validation_loss"] == pytest.approx(_losses(out, "validation")[1])
    a, b = (UNetMotionModel.from_pretrained(p / "unet").state_dict() for p in (out / "best", out))
    assert any(not torch.equal(a[k], b[k]) for k in a)  # one step later the weights differ
    VCICNPipeline.from_pretrained(out / "best")
    AcceleratorState._reset_state(True)
    assert main(["--config", "tiny", "--train_data", shards[0], "--output_dir", str(out), "--report_to", "none",
                 "--resume_from_checkpoint", "checkpoint-99"]) == 2
    assert "checkpoint-N" in capsys.readouterr().err
    (out / "checkpoint-7").mkdir()
    AcceleratorState._reset_state(True)
    assert main(["--config", "tiny", "--train_data", shards[0], "--output_dir", str(out), "--report_to", "none",
                 "--resume_from_checkpoint", "checkpoint-7"]) == 2
    assert "checkpoint-7 is incomplete" in capsys.readouterr().err
    assert not (out / "vae_pretrained").exists()  # both refused before the VAE's pretraining (a tiny default)


def test_lora_trains_motion_modules_and_merges(tmp_path, shards):
    from diffusers import UNetMotionModel

    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.pipeline import VCICNPipeline

    VCICNPipeline(**build_components(load_model_config("tiny"))).save_pretrained(tmp_path / "base")
    base = UNetMotionModel.from_pretrained(tmp_path / "base" / "unet").state_dict()
    _train(tmp_path / "lora", shards, "--pretrained_model_name_or_path", str(tmp_path / "base"), "--trainable", "lora",
           "--lora_rank", "4", "--lora_alpha", "4", "--max_train_steps", "2", "--train_batch_size", "1",
           "--checkpointing_steps", "1",
           "--learning_rate", "1e-2")
    assert (tmp_path / "lora" / "checkpoint-1" / "unet_trainable.safetensors").is_file()
    tuned = UNetMotionModel.from_pretrained(tmp_path / "lora" / "unet").state_dict()
    assert tuned.keys() == base.keys()  # merged: no LoRA keys left
    assert torch.equal(tuned["conv_in.weight"], base["conv_in.weight"])
    q = "down_blocks.0.attentions.0.transformer_blocks.0.attn1.to_q.weight"
    mm = next(k for k in base if "motion_modules" in k and k.endswith("to_q.weight"))
    assert not torch.equal(tuned[q], base[q]) and not torch.equal(tuned[mm], base[mm])


def test_reference_latents_train_save_and_run(tmp_path, shards):
    """--reference_latents widens a loaded 9-channel UNet; the new channels train, and the saved pipeline
    builds its 13-channel input (a 9-channel one would not run)."""
    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.pipeline import VCICNPipeline

    VCICNPipeline(**build_components(load_model_config("tiny"))).save_pretrained(tmp_path / "base")
    _train(tmp_path / "ref", shards, "--pretrained_model_name_or_path", str(tmp_path / "base"),
           "--reference_latents", "--max_train_steps", "2", "--checkpointing_steps", "2", "--learning_rate", "1e-2")
    pipe = VCICNPipeline.from_pretrained(tmp_path / "ref")
    assert pipe.unet.config.in_channels == 13
    assert pipe.unet.conv_in.weight[:, 9:].abs().sum() > 0  # the new channels trained from 0
    views = np.random.default_rng(0).integers(0, 256, (1, 8, 32, 32, 3), dtype=np.uint8)
    masks = np.zeros((1, 8, 32, 32))
    masks[:, 1:, 8:24, 8:24] = 1
    out = pipe(views, masks, "a photo of a chair", num_inference_steps=2, guidance_scale=1.0).images
    assert out.shape == (1, 8, 32, 32, 3) and np.array_equal(out[:, 0], views[:, 0])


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
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu", "--num_processes", "2",
           "--num_machines", "1",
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


def _copy_with(src_glob, dst, change):
    """Copy the shards of ``src_glob`` into ``dst``, passing the first one's bytes through ``change``."""
    dst.mkdir()
    paths = sorted(Path(p) for p in __import__("glob").glob(src_glob))
    for i, p in enumerate(paths):
        (dst / p.name).write_bytes(change(p.read_bytes()) if i == 0 else p.read_bytes())
    return str(dst / "shard-*.tar"), dst / paths[0].name


def _run_main(args, capsys):
    AcceleratorState._reset_state(True)
    rc = main(["--config", "tiny", "--report_to", "none", "--vae_pretrain_steps", "0", "--lr_warmup_steps", "1",
               "--checkpointing_steps", "100", *args])
    return rc, capsys.readouterr()


def test_banner_and_final_line(tmp_path, shards, capsys, caplog):
    """diffusers' run banner and the final line, through Python logging at INFO."""
    caplog.set_level(logging.INFO)
    rc, io = _run_main(["--train_data", shards[0], "--output_dir", str(tmp_path / "run"), "--max_train_steps", "2",
                        "--train_batch_size", "2", "--gradient_accumulation_steps", "2",
                        "--dataloader_num_workers", "0"], capsys)
    assert rc == 0
    lines = [re.sub(r"^\[RANK \d+\] ", "", r.getMessage()) for r in caplog.records if r.name == "train.finetune"]
    at = lines.index("***** Running training *****")
    assert lines[at + 1].startswith("  Num examples = 8 (in ")
    assert lines[at + 2:at + 6] == ["  Instantaneous batch size per device = 2",
                                    "  Total train batch size (w. parallel, distributed & accumulation) = 4",
                                    "  Gradient Accumulation steps = 2", "  Total optimization steps = 2"]
    assert lines[at + 6] == f"  Output dir = {(tmp_path / 'run').resolve()}"
    assert lines[-1].startswith("saved the VCICN pipeline after 2 steps to " + str((tmp_path / "run").resolve()))


def test_truncated_shard_is_one_error_or_skipped_with_a_warning(tmp_path, shards, capsys, caplog):
    data, bad = _copy_with(shards[0], tmp_path / "cut", lambda b: b[: len(b) // 2])
    rc, io = _run_main(["--train_data", data, "--output_dir", str(tmp_path / "a"), "--max_train_steps", "1",
                        "--dataloader_num_workers", "0"], capsys)
    assert rc == 2
    err = io.err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "splatsearch datagen check" in err[0], io.err
    assert "Traceback" not in io.err
    rc, io = _run_main(["--train_data", data, "--output_dir", str(tmp_path / "b"), "--max_train_steps", "1",
                        "--dataloader_num_workers", "0", "--bad_shards", "skip"], capsys)
    assert rc == 0 and "left out 1 of" in caplog.text and bad.name in caplog.text


def test_unreadable_sample_in_a_worker_is_one_error(tmp_path, shards, capsys):
    def garble_a_png(data: bytes) -> bytes:  # the tar stays whole: only decoding fails, in a loader worker
        at = data.index(b"\x89PNG")
        return data[:at] + b"\0" * 64 + data[at + 64:]

    data, bad = _copy_with(shards[0], tmp_path / "garbled", garble_a_png)
    rc, io = _run_main(["--train_data", data, "--output_dir", str(tmp_path / "a"), "--max_train_steps", "8",
                        "--dataloader_num_workers", "1", "--shuffle_buffer", "1"], capsys)
    assert rc == 2, io.err
    err = io.err.strip().splitlines()[-1]
    assert err.startswith(f"finetune: error: shard {bad} is unreadable") and "not a readable PNG" in err, io.err
    assert "Traceback" not in io.err and "^^^" not in io.err


def test_ctrl_c_in_training_is_one_line_and_130(tmp_path, shards, capsys, monkeypatch):
    import train.finetune as finetune

    def interrupted(run, start):
        raise KeyboardInterrupt

    monkeypatch.setattr(finetune, "train", interrupted)
    rc, io = _run_main(["--train_data", shards[0], "--output_dir", str(tmp_path / "a"), "--dataloader_num_workers",
                        "0"], capsys)
    assert rc == 130
    assert io.err.strip() == "interrupted; resume with the same command and --resume_from_checkpoint latest"


def test_ctrl_c_to_the_launcher_alone_prints_the_same_line(tmp_path, shards):
    """Ctrl-C to `accelerate launch` alone (not its process group) exited 130 silently: the launcher sends its
    script SIGTERM, which now ends it as Ctrl-C does, with the same line."""
    import signal
    import time

    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--quiet", "--config_file",
           str(ROOT / "configs" / "accelerate" / "cpu_1proc.yaml"), "--num_cpu_threads_per_process", "1",
           str(ROOT / "train" / "finetune.py"), "--config", "tiny", "--train_data", shards[0], "--output_dir",
           str(tmp_path / "out"), "--report_to", "none", "--dataloader_num_workers", "0", "--max_train_steps", "100000",
           "--vae_pretrain_steps", "0"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and not (tmp_path / "out" / "losses.jsonl").is_file():
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)  # to the launcher's pid only
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "interrupted; resume with the same command and --resume_from_checkpoint latest" in err.splitlines()


def test_the_readmes_launch_is_one_error_line_without_accelerates_warning(tmp_path):
    """Issue 25.5: `accelerate launch --quiet` still printed its 6-line "values were not passed" warning. Run as
    the README writes it, in an environment without OMP_NUM_THREADS (which hid the warning from this test before)."""
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--quiet", "--config_file",
           str(ROOT / "configs" / "accelerate" / "cpu_1proc.yaml"), "--num_cpu_threads_per_process", "2",
           str(ROOT / "train" / "finetune.py"),
           "--train_data", str(tmp_path / "none-*.tar"), "--output_dir", str(tmp_path / "out")]
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1  # accelerate's status for any failure of its script (the script's own is 2)
    assert "were not passed" not in proc.stderr + proc.stdout
    assert proc.stderr.strip().splitlines() == [f"finetune: error: no shard file matches '{tmp_path}/none-*.tar'; "
                                                "harvest data first or check the path (e.g. --train_data "
                                                "'data/train/shard-*.tar')"]


def test_help_shows_the_chosen_presets_defaults(capsys):
    """Issue 25.11: --help showed the dataclass's defaults whatever --config said."""
    for argv, want in ((["--config", "embedded"], "(default: 128)"), ([], "(default: None)")):
        with pytest.raises(SystemExit):
            main([*argv, "--help"])
        text = re.sub(r"\s+", " ", capsys.readouterr().out)
        assert re.search(r"--resolution RESOLUTION training size in pixels \(square\); default: the model preset's "
                         + re.escape(want), text), text


def test_training_at_another_size_than_the_views_warns(shards):
    from splatsearch.vcicn.data import readable_shards, view_size_warning

    paths, _ = readable_shards(shards[0])
    assert view_size_warning(paths, 32) is None  # the synthetic views are 32 px
    assert "training at 128 px on views of 32 px" in view_size_warning(paths, 128) and "upsampled" in \
        view_size_warning(paths, 128)
