"""What the VCICN trainer (train/finetune.py) and the VAE's pretraining (train/vae.py) both read: the
sequence transform of the trainer's settings, the VAE's batches and the decoded validation batches."""

from __future__ import annotations

from splatsearch.errors import UserError
from splatsearch.vcicn.config import latent_factor
from splatsearch.vcicn.data import SequenceTransform, make_train_loader, make_validation_batches, readable_shards
from train.config import TrainConfig


def validation_batches(cfg: TrainConfig, components: dict) -> list:
    """The decoded validation batches of ``--validation_data`` ([] without it)."""
    if not cfg.validation_data:
        return []
    val_shards, _ = readable_shards(cfg.validation_data, cfg.bad_shards)
    batches = make_validation_batches(val_shards, sequence_transform(cfg, components), cfg.train_batch_size,
                                      cfg.validation_batches, cfg.bad_shards)
    if not batches:
        raise UserError(f"--validation_data {cfg.validation_data} holds no sample")
    return batches


def vae_loader(cfg: TrainConfig, components: dict, shards: list[str] | None = None):
    """``skip_batches -> loader`` of the VAE pretraining's batches (``--vae_batch_size`` sequences)."""
    shards = shards if shards is not None else readable_shards(cfg.train_data, cfg.bad_shards)[0]
    transform = sequence_transform(cfg, components)
    return lambda skip: make_train_loader(shards, transform, cfg.vae_batch_size or cfg.train_batch_size, 0,
                                          cfg.shuffle_buffer, cfg.seed, skip_batches=skip, bad_shards=cfg.bad_shards)


def sequence_transform(cfg: TrainConfig, components: dict) -> SequenceTransform:
    """The views' transform of the trainer's settings, at ``--resolution`` or the model's own size."""
    resolution = cfg.resolution or components["unet"].config.sample_size * latent_factor(components["vae"].config)
    return SequenceTransform(resolution, cfg.num_views, cfg.mask_dilation, cfg.random_mask_prob,
                             cfg.target_masked_prob, cfg.seed, cfg.object_mask_prob, cfg.object_mask_dilation)
