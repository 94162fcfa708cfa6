"""Export harvested shards: reshard as webdataset, or a Hugging Face dataset with a dataset card.

The Hugging Face layout has one row per sample: ``key``, ``class``, ``prompt``, ``scene_id``,
``object_id``, ``renders`` / ``masks`` / ``targets`` / ``objects`` (lists of PNG images, one per view;
``objects`` is empty for samples stored without object masks) and ``meta``
(the sample's JSON), written with ``Dataset.save_to_disk``; ``README.md`` holds the statistics and
``sample_grid.png`` a picture of a few samples.
"""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from splatsearch.errors import UserError
from splatsearch.grids import sample_grid
from splatsearch.shards import (
    HarvestedSample,
    SampleMeta,
    ShardWriter,
    expand_shards,
    iter_samples,
    shard_samples,
)


def export_webdataset(src: str, out: Path, samples_per_shard: int) -> int:
    n = 0
    with ShardWriter(out, max_samples=samples_per_shard) as w:
        for s in iter_samples(src):
            w.write(s)
            n += 1
    return n


def _features():
    from datasets import Features, Image, Sequence, Value

    return Features({"key": Value("string"), "class": Value("string"), "prompt": Value("string"),
                     "scene_id": Value("string"), "object_id": Value("string"),
                     "renders": Sequence(Image()), "masks": Sequence(Image()), "targets": Sequence(Image()),
                     "objects": Sequence(Image()), "meta": Value("string")})


def _row(s: HarvestedSample) -> dict:
    from PIL import Image

    return {"key": s.key, "class": s.meta.object_class, "prompt": s.meta.prompt, "scene_id": s.meta.scene_id,
            "object_id": str(s.meta.object_id), "renders": [Image.fromarray(v) for v in s.renders],
            "masks": [Image.fromarray(m.astype(np.uint8) * 255) for m in s.masks],
            "targets": [Image.fromarray(v) for v in s.targets],
            "objects": [] if s.objects is None else [Image.fromarray(m.astype(np.uint8) * 255) for m in s.objects],
            "meta": s.meta.to_json()}


def sample_from_row(row: dict) -> HarvestedSample:
    """A row of the exported Hugging Face dataset -> :class:`HarvestedSample` (the inverse of export)."""
    meta = SampleMeta.from_json(row["meta"], row["key"])
    return HarvestedSample(row["key"], np.stack([np.asarray(v.convert("RGB")) for v in row["renders"]]),
                           np.stack([np.asarray(m.convert("L")) > 127 for m in row["masks"]]),
                           np.stack([np.asarray(v.convert("RGB")) for v in row["targets"]]), meta,
                           np.stack([np.asarray(m.convert("L")) > 127 for m in row["objects"]]) if row.get("objects")
                           else None)


def export_hf(src: str, out: Path) -> int:
    from datasets import Dataset

    paths = expand_shards(src)
    for path in paths:  # an unreadable shard is one error naming it, not the datasets generator's traceback
        shard_samples(path)
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    ds = Dataset.from_generator(lambda: (_row(s) for s in iter_samples(paths)), features=_features())
    ds.save_to_disk(str(tmp))
    first = list(itertools.islice(iter_samples(paths), 4))
    if first:
        cv2.imwrite(str(tmp / "sample_grid.png"), sample_grid(first)[..., ::-1])
    (tmp / "README.md").write_text(dataset_card(ds, paths))
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return len(ds)


def verify_hf(src: str, out: Path) -> int:
    """Read the exported dataset back and compare every sample with its source: key, renders, masks,
    targets, object masks and metadata, exactly. Returns the number compared; raises :class:`UserError` naming the first
    sample that differs."""
    from datasets import load_from_disk

    ds, paths = load_from_disk(str(out)), expand_shards(src)
    expected = sum(shard_samples(p) for p in paths)
    if len(ds) != expected:
        raise UserError(f"{out} holds {len(ds)} samples but {src} a different number, {expected}; export it again")
    n = 0
    for n, (a, row) in enumerate(zip(iter_samples(paths), ds), 1):
        b = sample_from_row(row)
        same = (a.key == b.key and a.meta.to_json() == b.meta.to_json() and np.array_equal(a.renders, b.renders)
                and np.array_equal(a.masks, b.masks) and np.array_equal(a.targets, b.targets)
                and (a.objects is None) == (b.objects is None)
                and (a.objects is None or np.array_equal(a.objects, b.objects)))
        if not same:
            raise UserError(f"sample {a.key}: the exported row {n - 1} of {out} differs from the source; export again")
    return n


def dataset_card(ds, paths: list[str]) -> str:
    classes: dict[str, int] = {}
    missing = []
    for meta in ds["meta"]:
        d = json.loads(meta)
        classes[d["class"]] = classes.get(d["class"], 0) + 1
        if "missing" in d:
            missing.append(d["missing"])
    rows = "\n".join(f"| {k} | {v} |" for k, v in sorted(classes.items()))
    miss = f"{np.mean(missing):.3f}" if missing else "n/a"
    return f"""---
license: apache-2.0
task_categories: [image-to-image]
tags: [multi-view, inpainting, 3d-gaussian-splatting, embodied-ai, splatsearch]
---
# SplatSearch VCICN harvest

Multi-view inpainting sequences harvested by running SplatSearch without VCICN (paper V.A) in
embedded procedural homes: per sample, N_R views around one object rendered from the robot's online
3DGS map (`renders`), the masks of unobserved pixels (`masks`, 255 = missing; view 0 is the robot's
own observation and unmasked) and the simulator's complete render at the same camera (`targets`).
`meta` holds poses (OpenCV camera-to-world), intrinsics, the centroid and r_v.

- samples: {len(ds)} from {len(paths)} shards
- mean missing fraction (views 1..): {miss}

| class | samples |
|---|---|
{rows}

![samples](sample_grid.png)

Load with `datasets.load_from_disk(<this folder>)`.
"""
