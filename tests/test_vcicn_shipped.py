"""The VCICN checkpoint shipped in the package (splatsearch/models/vcicn_embedded): its size and files, its
loading with stock diffusers / transformers classes, and one 8-view completion of a held-out harvested
sample (tests/data/vcicn_heldout_sample.tar, a train home the checkpoint never saw) that fills the missing
pixels closer to the simulator's views than the raw render does, keeping every known pixel."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from splatsearch.image_metrics import psnr
from splatsearch.layout import SHIPPED_VCICN
from splatsearch.shards import iter_samples

SAMPLE = Path(__file__).parent / "data" / "vcicn_heldout_sample.tar"


def test_the_shipped_folder_is_small_safetensors_with_a_model_card():
    files = [p for p in SHIPPED_VCICN.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) <= 25 * 2 ** 20
    weights = [p for p in files if p.suffix in (".safetensors", ".bin", ".pt", ".ckpt")]
    assert {p.parent.name for p in weights} == {"unet", "vae", "text_encoder"}
    assert all(p.suffix == ".safetensors" for p in weights)
    card = (SHIPPED_VCICN / "MODEL_CARD.md").read_text()
    assert "configs/train/embedded.yaml" in card and "eval inpaint" in card


def test_stock_classes_load_it_and_it_completes_eight_views():
    from diffusers import AutoencoderKL, DDPMScheduler, UNetMotionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    from splatsearch.vcicn.pipeline import VCICNPipeline

    index = json.loads((SHIPPED_VCICN / "model_index.json").read_text())
    unet = UNetMotionModel.from_pretrained(SHIPPED_VCICN / "unet")
    assert unet.config.in_channels == 9
    pipe = VCICNPipeline(unet=unet, vae=AutoencoderKL.from_pretrained(SHIPPED_VCICN / "vae"),
                         text_encoder=CLIPTextModel.from_pretrained(SHIPPED_VCICN / "text_encoder"),
                         tokenizer=CLIPTokenizer.from_pretrained(SHIPPED_VCICN / "tokenizer"),
                         scheduler=DDPMScheduler.from_pretrained(SHIPPED_VCICN / "scheduler"), ref_kv=index["ref_kv"])
    pipe.set_progress_bar_config(disable=True)
    (sample,) = list(iter_samples(str(SAMPLE)))
    assert sample.renders.shape == (8, unet.config.sample_size * 8, unet.config.sample_size * 8, 3)
    from splatsearch.agents import load_agent_config

    run = load_agent_config("splatsearch").vcicn  # as the full agent runs it
    out = pipe(sample.renders[None], sample.masks[None], sample.meta.prompt,
               num_inference_steps=run.num_inference_steps,
               guidance_scale=run.guidance_scale, generator=torch.Generator().manual_seed(0)).images[0]
    assert out.shape == sample.renders.shape and out.dtype == np.uint8
    known = ~sample.masks
    np.testing.assert_array_equal(out[known], sample.renders[known])
    filled = np.mean([psnr(o, t, m) for o, t, m in zip(out[1:], sample.targets[1:], sample.masks[1:])])
    raw = np.mean([psnr(r, t, m) for r, t, m in zip(sample.renders[1:], sample.targets[1:], sample.masks[1:])])
    assert filled > raw + 1.0, (filled, raw)


def test_agents_take_the_shipped_checkpoint_when_none_is_given(capsys):
    from splatsearch.agents import AgentFactory

    factory = AgentFactory("splatsearch")
    assert factory.checkpoint == str(SHIPPED_VCICN) and factory.agent_cfg.use_vcicn
    assert "shipped checkpoint" in capsys.readouterr().err
    assert AgentFactory("no_vcicn").checkpoint is None


@pytest.mark.parametrize("name", ["unet", "vae", "text_encoder"])
def test_weights_are_finite(name):
    from safetensors.torch import load_file

    (path,) = (SHIPPED_VCICN / name).glob("*.safetensors")
    assert all(torch.isfinite(t).all() for t in load_file(path).values())


def test_the_vae_ceiling_of_the_shipped_checkpoint_on_the_held_out_views():
    """Issue 27's measurement: the held-out sample's 8 target views through the shipped VAE alone give
    18.0-19.8 dB each (a 32x32 thumbnail scaled back up gives 27.3 dB); the bench's and the eval's numbers
    come from this path. The eval's ``vae`` method pastes it into the holes only."""
    from eval.bench_vcicn import vae_ceiling
    from eval.inpaint import InpaintEvalConfig, complete
    from splatsearch.vcicn.pipeline import VCICNPipeline

    pipe = VCICNPipeline.from_pretrained(SHIPPED_VCICN)
    (sample,) = list(iter_samples(str(SAMPLE)))
    recon = pipe.reconstruct(sample.targets[None])[0]
    per_view = [psnr(a, b) for a, b in zip(recon, sample.targets)]
    assert recon.shape == sample.targets.shape and recon.dtype == np.uint8
    assert 17.5 < min(per_view) and max(per_view) < 20.5, per_view
    c = vae_ceiling(str(SHIPPED_VCICN), str(SAMPLE))
    assert c["vae_ceiling_views"] == 8 and c["vae_ceiling_psnr_db"] == pytest.approx(np.mean(per_view))
    filled = complete("vae", sample, pipe, InpaintEvalConfig())
    holes = sample.masks[1:]
    np.testing.assert_array_equal(filled[holes], recon[1:][holes])
    np.testing.assert_array_equal(filled[~holes], sample.renders[1:][~holes])


def test_the_bench_times_the_shipped_call_at_the_sizes_asked_and_refuses_one_it_cannot_divide():
    """``vcicn bench --resolutions 128,256`` (issue 27: what 256 px costs): one key per size and step count,
    the larger call the slower; a size the VAE and UNet cannot divide is refused with the multiple to use."""
    from eval.bench_vcicn import checkpoint_inference_seconds
    from splatsearch.errors import UserError

    out = checkpoint_inference_seconds(str(SHIPPED_VCICN), [1], 0, [64, 128], repeats=1)
    assert set(out) == {"checkpoint_guidance_scale", "inference_s_checkpoint_64px_1steps",
                        "inference_s_checkpoint_128px_1steps"}
    assert out["inference_s_checkpoint_128px_1steps"] > out["inference_s_checkpoint_64px_1steps"] > 0
    with pytest.raises(UserError, match="not a multiple of 16"):
        checkpoint_inference_seconds(str(SHIPPED_VCICN), [1], 0, [100], repeats=1)


@pytest.fixture
def damaged(tmp_path):
    """The shipped checkpoint with its UNet's weights cut in half, as an interrupted copy leaves them."""
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(SHIPPED_VCICN, bad)
    weights = bad / "unet" / "diffusion_pytorch_model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    return bad


def test_a_damaged_checkpoint_is_one_line_before_any_work(damaged, tmp_path, capsys):
    """`eval inpaint --checkpoint BAD` ended in a 52-line traceback, `navigate run --checkpoint BAD` exited 0 with
    "SR 0.000 (1 errors)": both are one line naming the file, exit 2, before any sample or episode."""
    from splatsearch.cli import main

    eps = tmp_path / "eps"
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:1", "--per-scene", "1", "--out",
                 str(eps)]) == 0
    capsys.readouterr()
    for args in (["eval", "inpaint", "--checkpoint", str(damaged), "--data", str(SAMPLE), "--out", str(tmp_path / "e")],
                 ["navigate", "run", "--agent", "splatsearch", "--episodes", str(eps), "--split", "val",
                  "--checkpoint", str(damaged), "--out", str(tmp_path / "n")]):
        assert main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "diffusion_pytorch_model.safetensors is not a readable safetensors file" in err[0]
    assert not (tmp_path / "n" / "episodes.jsonl").exists()
