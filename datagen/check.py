"""``splatsearch datagen check DIR [--repair]``: every shard readable, every sample whole and consistent;
in a harvest folder also every home's shard against its record, and ``--repair`` harvests the bad homes
again from their records and ``harvest_config.yaml``."""

from __future__ import annotations

import json
import re
import sys
import tarfile
from pathlib import Path

from splatsearch.errors import UserError
from splatsearch.executors import LOCAL, Executor
from splatsearch.shards import BadShardError, decode_sample, iter_records, shard_samples

_HOME_SHARD = re.compile(r"^shard-(\d+)\.tar$")


def check_dataset(root: Path, repair: bool = False, executor: Executor = LOCAL) -> int:
    """Print a summary; return 0 when every sample is valid (or was repaired), 1 naming the bad ones."""
    shards = sorted(root.glob("shard-*.tar")) if root.is_dir() else [root]
    if not shards and not (root / "homes").is_dir():
        print(f"check: no shard-*.tar in {root}", file=sys.stderr)
        return 1
    n, classes, missing, size, bad = 0, {}, [], None, {}
    for shard in shards:
        try:
            shard_samples(shard)  # a truncated or corrupt tar fails here
            for record in iter_records([str(shard)]):
                s = decode_sample(record)
                if "sha256" not in record:
                    raise UserError(f"sample {s.key}: no {s.key}.sha256 checksum (written before checksums "
                                     "existed); re-harvest it, or `datagen export` the data to add them")
                if size is None:
                    size = s.renders.shape[1:3]
                elif s.renders.shape[1:3] != size:
                    raise UserError(f"sample {s.key}: size {s.renders.shape[1:3]} differs from the dataset's {size}")
                n += 1
                classes[s.meta.object_class] = classes.get(s.meta.object_class, 0) + 1
                missing.append(float(s.masks[1:].mean()))
        except BadShardError as e:
            bad[shard.name] = e.problem
        except (ValueError, tarfile.TarError, OSError, KeyError) as e:
            bad[shard.name] = str(e)
    homes = _bad_homes(root, bad) if (root / "homes").is_dir() else {}
    for name, problem in bad.items():
        print(f"check: {name}: BAD: {problem}", file=sys.stderr)
    for i, problem in homes.items():
        print(f"check: home {i}: BAD: {problem}", file=sys.stderr)
    if bad or homes:
        if repair and homes:
            return _repair(root, homes, executor)
        fix = ("rerun the `datagen harvest` command that wrote them, or `splatsearch datagen check --repair "
               f"{root}`: either harvests these homes again" if homes else "rewrite or remove these shards")
        print(f"check: {len(bad)} of {len(shards)} shards bad; {fix}", file=sys.stderr)
        return 1
    mean_missing = sum(missing) / len(missing) if missing else 0.0
    print(f"check: OK: {n} samples in {len(shards)} shards, views {size}, classes {classes}, "
          f"mean missing fraction (views 1..) {mean_missing:.3f}")
    return 0


def _bad_homes(root: Path, bad_shards: dict[str, str]) -> dict[int, str]:
    """Home index -> problem, for every home with a record or a shard whose shard does not match."""
    from .harvest import home_problem

    indices = {int(p.stem.split("-")[1]) for p in (root / "homes").glob("home-*.json")}
    indices |= {int(m.group(1)) for p in root.glob("shard-*.tar") if (m := _HOME_SHARD.match(p.name))}
    out = {}
    for i in sorted(indices):
        problem = home_problem(root, i)
        if problem == "not harvested yet":
            problem = f"shard-{i:06d}.tar has no record (its harvest was interrupted)"
        if problem is None and f"shard-{i:06d}.tar" in bad_shards:
            problem = f"shard-{i:06d}.tar matches its record but does not decode: {bad_shards[f'shard-{i:06d}.tar']}"
        if problem is not None:
            out[i] = problem
    return out


def _repair(root: Path, homes: dict[int, str], executor: Executor) -> int:
    """Harvest ``homes`` again with the folder's config and each record's scene and seed."""
    from splatsearch.config import load_config, to_dict

    from .harvest import HarvestConfig, harvest_homes, record_path, write_manifest

    manifest = root / "manifest.json"
    default_seed = json.loads(manifest.read_text())["seed"] if manifest.is_file() else None
    cfg = load_config(HarvestConfig, preset=root / "harvest_config.yaml")
    jobs, unknown = [], []
    for i in homes:
        try:
            record = json.loads(record_path(root, i).read_text())
            jobs.append((record["scene_id"], str(root), cfg, record.get("seed", default_seed), i))
        except (OSError, ValueError, KeyError):
            unknown.append(i)
    lost = unknown + [job[4] for job in jobs if job[3] is None]
    if lost:
        print(f"check: cannot repair homes {lost}: their record (scene, seed) is lost; rerun the `datagen harvest` "
              "command that wrote the folder", file=sys.stderr)
        return 1
    print(f"check: repairing homes {sorted(homes)}", file=sys.stderr)
    harvest_homes(jobs, root, executor)
    write_manifest(root, to_dict(cfg), default_seed if default_seed is not None else jobs[0][3])
    return check_dataset(root)
