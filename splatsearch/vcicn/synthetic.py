"""Synthetic harvested samples (docs/formats.md format) for tests, benchmarks and the quickstart.

Not harvested data: each sample is a coloured disc on a two-tone background seen from N views (the
disc shifts with the view), with random rectangular holes in views 1.. as the "missing" 3DGS pixels.
Real data comes from the harvester (``datagen``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from splatsearch.shards import HarvestedSample, SampleMeta, ShardWriter
from splatsearch.task import prompt_for

CLASSES = ("chair", "sofa", "plant", "bed", "toilet", "tv_monitor")


def synthetic_sample(rng: np.random.Generator, key: str, num_views: int = 8, size: int = 32) -> HarvestedSample:
    yy, xx = np.mgrid[0:size, 0:size] / size
    colour, bg = rng.integers(40, 255, 3), rng.integers(0, 200, (2, 3))
    cx, cy, r = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.15, 0.3)
    targets, masks, objects = [], [], []
    for i in range(num_views):
        shift = 0.25 * np.sin(2 * np.pi * i / num_views)
        img = np.where((yy > 0.6)[..., None], bg[0], bg[1])
        disc = (xx - cx - shift) ** 2 + (yy - cy) ** 2 < r ** 2
        targets.append(np.where(disc[..., None], colour, img).astype(np.uint8))
        objects.append(disc)
        mask = np.zeros((size, size), bool)
        if i > 0:
            for _ in range(rng.integers(1, 4)):
                x0, y0 = rng.integers(0, size * 3 // 4, 2)
                w, h = rng.integers(size // 8, size // 2, 2)
                mask[y0:y0 + h, x0:x0 + w] = True
        masks.append(mask)
    targets, masks = np.stack(targets), np.stack(masks)
    renders = np.where(masks[..., None], 0, targets).astype(np.uint8)
    cls = CLASSES[int(rng.integers(len(CLASSES)))]
    meta = SampleMeta(object_class=cls, prompt=prompt_for(cls), scene_id="synthetic/0",
                      object_id=key, poses=np.tile(np.eye(4), (num_views, 1, 1)),
                      K=np.array([[size, 0, size / 2], [0, size, size / 2], [0, 0, 1.0]]),
                      centroid=np.zeros(3), r_v=1.5, opacity_threshold=0.5, generator_version="synthetic-1")
    return HarvestedSample(key=key, renders=renders, masks=masks, targets=targets, meta=meta,
                           objects=np.stack(objects))


def write_synthetic_shards(out_dir: str | Path, num_samples: int, num_views: int = 8, size: int = 32,
                           samples_per_shard: int = 4, seed: int = 0) -> list[Path]:
    """Write ``num_samples`` synthetic samples as ``out_dir/shard-%06d.tar``; returns the shard paths."""
    rng = np.random.default_rng(seed)
    with ShardWriter(out_dir, max_samples=samples_per_shard) as writer:
        for i in range(num_samples):
            writer.write(synthetic_sample(rng, f"synthetic{seed:03d}_{i:06d}", num_views, size))
    return writer.shards
