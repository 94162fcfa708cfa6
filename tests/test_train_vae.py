"""The tiny preset's VAE pretraining (train/vae.py): it learns to reconstruct, sets a scaling
factor for unit-variance latents, and a rerun reuses the saved VAE."""

from __future__ import annotations

import numpy as np
import torch

from splatsearch.vcicn.build import build_vae
from splatsearch.vcicn.config import load_model_config
from train.data import SequenceTransform, make_train_loader
from train.synthetic import write_synthetic_shards
from train.vae import fit_vae


def test_vae_pretraining_reconstructs_and_rescales(tmp_path):
    write_synthetic_shards(tmp_path, 4, size=32)
    loader = lambda: make_train_loader(str(tmp_path / "shard-*.tar"), SequenceTransform(32), 2, 0, 8, 0)  # noqa: E731
    torch.manual_seed(0)
    vae = build_vae(load_model_config("tiny"))
    losses = fit_vae(vae, loader(), 40, 2e-3, 1e-6, 0)
    assert len(losses) == 40 and np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5])
    x = next(iter(loader()))["targets"].flatten(0, 1)
    with torch.no_grad():
        z = vae.encode(x).latent_dist.mode() * vae.config.scaling_factor
    assert 0.5 < float(z.std()) < 2.0  # the scaling factor makes diffusion latents about unit variance
    assert not any(p.requires_grad for p in vae.parameters())
