"""The tiny preset's VAE pretraining (train/vae.py): it learns to reconstruct, sets a scaling factor for
unit-variance latents, resumes where it stopped to the same weights, and its edge term scores blur."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import torch

from splatsearch.vcicn.build import build_vae
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.data import SequenceTransform, make_train_loader, make_validation_batches
from splatsearch.vcicn.synthetic import write_synthetic_shards
from train.vae import fit_vae, vae_loss, vae_lr


def _cfg(steps, every=1000, gradient_weight=0.0, crop=None, decay=0):
    return SimpleNamespace(seed=0, vae_pretrain_steps=steps, vae_learning_rate=2e-3, vae_kl_weight=1e-6,
                           vae_gradient_weight=gradient_weight, vae_checkpointing_steps=every, vae_crop=crop,
                           vae_lr_decay_steps=decay)


def _loader(tmp_path):
    return lambda skip: make_train_loader(str(tmp_path / "shard-*.tar"), SequenceTransform(32), 2, 0, 8, 0,  # noqa: E731
                                          skip_batches=skip)


def _vae():
    torch.manual_seed(0)
    return build_vae(load_model_config("tiny"))


def test_vae_pretraining_reconstructs_and_rescales(tmp_path):
    write_synthetic_shards(tmp_path, 4, size=32)
    vae = _vae()
    losses = fit_vae(vae, _loader(tmp_path), _cfg(40))
    assert len(losses) == 40 and np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])
    x = next(iter(_loader(tmp_path)(0)))["targets"].flatten(0, 1)
    with torch.no_grad():
        z = vae.encode(x).latent_dist.mode() * vae.config.scaling_factor
    assert 0.5 < float(z.std()) < 2.0  # the scaling factor makes diffusion latents about unit variance
    assert not any(p.requires_grad for p in vae.parameters())


def test_the_learning_rate_decays_along_a_half_cosine_over_the_last_steps():
    cfg = _cfg(10, decay=4)
    assert [vae_lr(cfg, s) for s in range(6)] == [2e-3] * 6
    np.testing.assert_allclose([vae_lr(cfg, s) for s in (6, 8, 9)],
                               [2e-3, 1e-3, 2e-3 * 0.5 * (1 + np.cos(0.75 * np.pi))])
    assert vae_lr(_cfg(10), 9) == 2e-3  # no decay by default


def test_a_stopped_pretraining_resumes_to_the_same_weights_and_logs_its_ceiling(tmp_path):
    """On 16 px crops of 32 px views, stopped after 3 of 6 steps and resumed; the ceiling is of whole views."""
    write_synthetic_shards(tmp_path / "data", 4, size=32)
    val = make_validation_batches(str(tmp_path / "data" / "shard-*.tar"), SequenceTransform(32), 2, 1)
    straight = _vae()
    fit_vae(straight, _loader(tmp_path / "data"), _cfg(6, gradient_weight=0.5, crop=16, decay=4))
    stopped = _vae()  # stopped by a shorter run, resumed by one that decays its learning rate from step 2 on
    fit_vae(stopped, _loader(tmp_path / "data"), _cfg(3, every=3, gradient_weight=0.5, crop=16), tmp_path / "state",
            val)
    resumed = _vae()
    losses = fit_vae(resumed, _loader(tmp_path / "data"), _cfg(6, every=3, gradient_weight=0.5, crop=16, decay=4),
                     tmp_path / "state", val)
    assert len(losses) == 6
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b)
    rows = [json.loads(line) for line in (tmp_path / "state" / "ceiling.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [3, 6] and all(5 < r["vae_psnr"] < 60 for r in rows)


def test_the_gradient_term_scores_a_blurred_reconstruction_worse():
    x = torch.zeros(1, 3, 16, 16)
    x[..., ::2] = 1.0  # stripes: all edges
    blurred = torch.full_like(x, 0.5)  # the same mean, no edges: the L1 + MSE of both is the same
    shifted = x + 0.5  # also 0.5 from x everywhere, but with x's edges
    kl = torch.zeros(1)
    plain = [float(vae_loss(r, x, kl, 0.0, 0.0)[1]) for r in (blurred, shifted)]
    edges = [float(vae_loss(r, x, kl, 0.0, 1.0)[1]) for r in (blurred, shifted)]
    assert plain[0] == plain[1] and edges[0] > edges[1] + 0.5


def test_an_autoencoder_tiny_preset_trains_saves_and_inpaints(tmp_path):
    """tiny_f4_taesd: diffusers' AutoencoderTiny at f = 4 through the pretraining, a pipeline round trip
    and an 8-view call (32 px views -> 8x8 latents)."""
    from diffusers import AutoencoderTiny

    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import latent_factor
    from splatsearch.vcicn.pipeline import VCICNPipeline

    write_synthetic_shards(tmp_path / "data", 4, size=32)
    torch.manual_seed(0)
    components = build_components(load_model_config("tiny_f4_taesd", ["resolution=32"]))
    vae = components["vae"]
    assert isinstance(vae, AutoencoderTiny) and latent_factor(vae.config) == 4
    losses = fit_vae(vae, _loader(tmp_path / "data"), _cfg(30))
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])
    VCICNPipeline(**components).save_pretrained(tmp_path / "pipe")
    pipe = VCICNPipeline.from_pretrained(tmp_path / "pipe")
    assert isinstance(pipe.vae, AutoencoderTiny) and pipe.vae.config.scaling_factor == vae.config.scaling_factor
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (1, 8, 32, 32, 3), dtype=np.uint8)
    masks = rng.random((1, 8, 32, 32)) > 0.5
    out = pipe(images, masks, "a photo of a chair", num_inference_steps=2, guidance_scale=1.0)
    assert out.images.shape == (1, 8, 32, 32, 3)
    assert np.array_equal(out.images[~masks], images[~masks])  # known pixels pasted back
