"""The paper-sized VCICN (configs/model/sd15.yaml, random weights: none can be downloaded) on this CPU: one
training step of the paper's recipe at 256 px with 8 views under accelerate, the pipeline it saves loaded as
the agent loads it, and one 8-view completion. Slow (minutes, about 14 GB): ``python -m pytest -m slow
tests/test_paper_scale.py -s`` prints the seconds and the peak memory that docs/paper_scale.md quotes."""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_sd15_vcicn_trains_a_step_saves_loads_and_completes_eight_views(tmp_path):
    import torch

    from splatsearch.agents import AgentFactory
    from splatsearch.vcicn.pipeline import VCICNPipeline
    from splatsearch.vcicn.synthetic import write_synthetic_shards

    write_synthetic_shards(tmp_path / "data", 2, size=256, samples_per_shard=2)
    ckpt = tmp_path / "ckpt"
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--quiet", "--config_file",
           str(ROOT / "configs" / "accelerate" / "cpu_1proc.yaml"), "--num_cpu_threads_per_process", "2",
           str(ROOT / "train" / "finetune.py"), "--config", "paper",
           "--train_data", str(tmp_path / "data" / "shard-*.tar"),
           "--output_dir", str(ckpt), "--max_train_steps", "1", "--train_batch_size", "1",
           "--gradient_accumulation_steps", "1", "--dataloader_num_workers", "0", "--report_to", "none",
           "--validation_batches", "0"]
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    train_s = time.perf_counter() - t
    assert proc.returncode == 0, proc.stderr[-3000:]
    train_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e6
    step = [r for r in (ckpt / "losses.jsonl").read_text().splitlines() if '"train"' in r]
    assert len(step) == 1

    t = time.perf_counter()
    factory = AgentFactory("splatsearch", str(ckpt), ["nvsm.image_size=256"])
    pipe = VCICNPipeline.from_pretrained(factory.checkpoint)
    pipe.set_progress_bar_config(disable=True)
    load_s = time.perf_counter() - t
    params = sum(p.numel() for p in pipe.unet.parameters())
    assert params > 1.0e9  # SD1.5's UNet with AnimateDiff's motion modules, not the tiny model
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (1, 8, 256, 256, 3), dtype=np.uint8)
    masks = np.zeros((1, 8, 256, 256), bool)
    masks[:, 1:, 64:192, 64:192] = True
    steps = factory.agent_cfg.vcicn.num_inference_steps
    t = time.perf_counter()
    out = pipe(images, masks, "a photo of a chair", num_inference_steps=steps,
               guidance_scale=factory.agent_cfg.vcicn.guidance_scale, generator=torch.Generator().manual_seed(0))
    call_s = time.perf_counter() - t
    assert out.images.shape == (1, 8, 256, 256, 3)
    assert (out.images[0][~masks[0]] == images[0][~masks[0]]).all()  # known pixels kept
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"\n| what | seconds | peak memory (GB) |\n|---|---|---|\n"
          f"| one training step (accelerate launch, whole process) | {train_s:.0f} | {train_gb:.1f} |\n"
          f"| load the saved pipeline ({params / 1e9:.2f} B UNet parameters) | {load_s:.0f} | |\n"
          f"| one 8-view call, {steps} DDIM steps | {call_s:.0f} | {peak_gb:.1f} (loading included) |")
