"""``splatsearch datagen check DIR``: every shard readable, every sample whole and consistent."""

from __future__ import annotations

import sys
import tarfile
from pathlib import Path

from .shards import decode_sample, iter_records


def check_dataset(root: Path) -> int:
    """Print a summary; return 0 when every sample is valid, 1 naming the first bad one otherwise."""
    shards = sorted(root.glob("shard-*.tar")) if root.is_dir() else [root]
    if not shards:
        print(f"check: no shard-*.tar in {root}", file=sys.stderr)
        return 1
    n, classes, missing, size = 0, {}, [], None
    for shard in shards:
        try:
            with tarfile.open(shard) as tf:  # a truncated or corrupt tar fails here
                tf.getmembers()
            for record in iter_records([str(shard)]):
                s = decode_sample(record)
                if "sha256" not in record:
                    raise ValueError(f"sample {s.key}: no {s.key}.sha256 checksum (written before checksums "
                                     "existed); re-harvest it, or `datagen export` the data to add them")
                if size is None:
                    size = s.renders.shape[1:3]
                elif s.renders.shape[1:3] != size:
                    raise ValueError(f"sample {s.key}: size {s.renders.shape[1:3]} differs from the dataset's {size}")
                n += 1
                classes[s.meta.object_class] = classes.get(s.meta.object_class, 0) + 1
                missing.append(float(s.masks[1:].mean()))
        except (ValueError, tarfile.TarError, OSError, KeyError) as e:
            print(f"check: {shard.name}: BAD: {e}", file=sys.stderr)
            return 1
    mean_missing = sum(missing) / len(missing) if missing else 0.0
    print(f"check: OK: {n} samples in {len(shards)} shards, views {size}, classes {classes}, "
          f"mean missing fraction (views 1..) {mean_missing:.3f}")
    return 0
