"""The harvested-sample format (docs/formats.md, "Harvested samples"): webdataset tar shards.

One sample = N_R views around one object, stored as ``<key>.view{i}.render.png`` (the 3DGS render),
``<key>.view{i}.mask.png`` (uint8 {0, 255}, 255 = missing) and ``<key>.view{i}.target.png`` (the
simulator's complete render at the same pose) for i < N_R, plus ``<key>.json`` (:class:`SampleMeta`).
Optionally ``<key>.view{i}.object.png`` (uint8 {0, 255}, 255 = the goal object's pixels in the target),
for every view or none: the harvest writes it; older and imported samples lack it.
View 0 is the robot's own observation, so its mask is empty. ``<key>.sha256`` holds the hex SHA-256
of the sample's other files (:func:`sample_checksum`), so a changed byte of any of them is caught when
it is read (``datagen check`` also requires it; readers accept samples written before it existed).
Shards are ``shard-%06d.tar``, written under a temporary name and renamed when complete; tar headers
carry a fixed mtime (0), so writing the same samples again gives the same bytes. Readable by
webdataset and by ``datasets`` ("webdataset" builder). Keys contain no dots (webdataset splits the
key at the first dot).
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import tarfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import webdataset as wds

from .errors import UserError

FILES_PER_VIEW = ("render", "mask", "target")
OPTIONAL_PER_VIEW = "object"  # the object's mask in the target: all views or none


@dataclass
class SampleMeta:
    """``<key>.json``: where the views come from. Poses are camera-to-world, OpenCV, float64."""

    object_class: str           # "class" on disk: chair, sofa, plant, bed, toilet, tv_monitor, ...
    prompt: str                 # text prompt of the goal object's class (VCICN's c, Eq. 8)
    scene_id: str
    object_id: int | str
    poses: np.ndarray           # (N, 4, 4)
    K: np.ndarray               # (3, 3) intrinsics, pixels
    centroid: np.ndarray        # (3,) world frame, metres
    r_v: float                  # viewpoint sphere radius, metres (paper IV.C)
    opacity_threshold: float    # accumulated 3DGS opacity below which a pixel is "missing"
    generator_version: str
    extra: dict = field(default_factory=dict)  # further keys, kept as read

    def to_json(self) -> str:
        return json.dumps({"class": self.object_class, "prompt": self.prompt, "scene_id": self.scene_id,
                           "object_id": self.object_id, "poses": np.asarray(self.poses).tolist(),
                           "K": np.asarray(self.K).tolist(), "centroid": np.asarray(self.centroid).tolist(),
                           "r_v": self.r_v, "opacity_threshold": self.opacity_threshold,
                           "generator_version": self.generator_version, **self.extra})

    @classmethod
    def from_json(cls, text: str | bytes, key: str = "?") -> SampleMeta:
        d = json.loads(text)
        required = ("class", "prompt", "scene_id", "object_id", "poses", "K", "centroid", "r_v",
                    "opacity_threshold", "generator_version")
        missing = [k for k in required if k not in d]
        if missing:
            raise UserError(f"sample {key}: {key}.json lacks {missing}; re-harvest it with datagen "
                             "(the format is in docs/formats.md, 'Harvested samples')")
        known = {k: d.pop(k) for k in required}
        return cls(object_class=known["class"], prompt=known["prompt"], scene_id=known["scene_id"],
                   object_id=known["object_id"], poses=np.asarray(known["poses"], np.float64),
                   K=np.asarray(known["K"], np.float64), centroid=np.asarray(known["centroid"], np.float64),
                   r_v=float(known["r_v"]), opacity_threshold=float(known["opacity_threshold"]),
                   generator_version=str(known["generator_version"]), extra=d)


@dataclass
class HarvestedSample:
    """N views of one object, in memory."""

    key: str
    renders: np.ndarray   # (N, H, W, 3) uint8, the sparse 3DGS renders (view 0: the observation)
    masks: np.ndarray     # (N, H, W) bool, True = missing (to inpaint)
    targets: np.ndarray   # (N, H, W, 3) uint8, complete views at the same poses
    meta: SampleMeta
    objects: np.ndarray | None = None  # (N, H, W) bool, True = the object in the target; None if not stored

    @property
    def num_views(self) -> int:
        return self.renders.shape[0]

    def validate(self) -> None:
        """Raise ValueError naming the sample and the fix if the arrays do not fit together."""
        k, n = self.key, self.renders.shape[0] if self.renders.ndim == 4 else -1
        if not k or "." in k or "/" in k:
            raise ValueError(f"sample key {k!r} must be non-empty without '.' or '/' (webdataset splits keys at dots)")
        if self.renders.ndim != 4 or self.renders.shape[-1] != 3 or self.renders.dtype != np.uint8:
            raise ValueError(f"sample {k}: renders must be uint8 (N, H, W, 3), got {self.renders.dtype} "
                             f"{self.renders.shape}")
        size = self.renders.shape[1:3]
        arrays = [("targets", self.targets, (n, *size, 3)), ("masks", self.masks, (n, *size))]
        if self.objects is not None:
            arrays.append(("objects", self.objects, (n, *size)))
        for name, arr, shape in arrays:
            if arr.shape != shape:
                raise ValueError(f"sample {k}: {name} are {arr.shape} but renders are {self.renders.shape}; "
                                 f"render, mask and target of every view must share one size (re-harvest or resize "
                                 "all three together)")
        if self.masks[0].any():
            raise ValueError(f"sample {k}: view 0 is the robot's observation and must have an empty mask "
                             f"({int(self.masks[0].sum())} pixels are marked missing)")
        if np.asarray(self.meta.poses).shape != (n, 4, 4):
            raise ValueError(f"sample {k}: {n} views but poses of shape {np.asarray(self.meta.poses).shape}; "
                             "write one 4x4 camera-to-world pose per view")


class ShardWriter:
    """Write samples to ``out_dir/shard-%06d.tar``, a new shard every ``max_samples`` or ``max_bytes``.

    Each shard is written as ``shard-%06d.tar.tmp`` and renamed when closed, so a shard that exists is
    whole. Use as a context manager; ``shards`` lists the finished ones.
    """

    def __init__(self, out_dir: str | os.PathLike, max_samples: int = 1000, max_bytes: int = 1 << 30,
                 start_index: int = 0):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.max_samples, self.max_bytes, self.index = max_samples, max_bytes, start_index
        self.shards: list[Path] = []
        self._tar: wds.TarWriter | None = None
        self._count = self._bytes = 0

    def write(self, sample: HarvestedSample) -> None:
        sample.validate()
        if self._tar is None or self._count >= self.max_samples or self._bytes >= self.max_bytes:
            self._open_next()
        record = encode_sample(sample)
        self._tar.write(record)
        self._count += 1
        self._bytes += sum(len(v) for k, v in record.items() if k != "__key__")

    def close(self) -> None:
        if self._tar is None:
            return
        self._tar.close()
        self._file.close()
        final = self._tmp.with_suffix("")  # drop ".tmp"
        self._tmp.replace(final)
        self.shards.append(final)
        self._tar = None

    def _open_next(self) -> None:
        self.close()
        self._tmp = self.out_dir / f"shard-{self.index:06d}.tar.tmp"
        self._file = open(self._tmp, "wb")
        self._tar = wds.TarWriter(self._file, encoder=False, mtime=0)
        self.index, self._count, self._bytes = self.index + 1, 0, 0

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        elif self._tar is not None:  # leave no half-written shard behind
            self._tar.close()
            self._file.close()
            self._tmp.unlink(missing_ok=True)


def encode_sample(sample: HarvestedSample) -> dict[str, Any]:
    """-> a webdataset record ``{"__key__": key, "view0.render.png": bytes, ..., "json": bytes}``."""
    record: dict[str, Any] = {"__key__": sample.key, "json": sample.meta.to_json().encode()}
    for i in range(sample.num_views):
        record[f"view{i}.render.png"] = encode_png(sample.renders[i][..., ::-1])
        record[f"view{i}.mask.png"] = encode_png(sample.masks[i].astype(np.uint8) * 255)
        record[f"view{i}.target.png"] = encode_png(sample.targets[i][..., ::-1])
        if sample.objects is not None:
            record[f"view{i}.{OPTIONAL_PER_VIEW}.png"] = encode_png(sample.objects[i].astype(np.uint8) * 255)
    record["sha256"] = sample_checksum(record).encode()
    return record


def sample_checksum(record: dict[str, Any]) -> str:
    """Hex SHA-256 over the record's files (name, length, bytes; sorted by name), its ``sha256`` and
    webdataset's ``__key__``/``__url__`` fields left out."""
    h = hashlib.sha256()
    for name in sorted(k for k in record if not k.startswith("_") and k != "sha256"):
        data = record[name]
        h.update(name.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


def decode_sample(record: dict[str, Any]) -> HarvestedSample:
    """A raw webdataset record -> :class:`HarvestedSample`, validated (ValueError naming key and fix)."""
    key = record.get("__key__", "?")
    where = f"sample {key}" + (f" in {record['__url__']}" if "__url__" in record else "")
    if "json" not in record:
        raise UserError(f"{where}: no {key}.json; every sample needs its metadata (see docs/formats.md)")
    meta = SampleMeta.from_json(record["json"], key)
    n = len(meta.poses)
    views = {}
    for i in range(n):
        present = [f for f in FILES_PER_VIEW if f"view{i}.{f}.png" in record]
        if len(present) < len(FILES_PER_VIEW):
            lacking = [f"{key}.view{i}.{f}.png" for f in FILES_PER_VIEW if f not in present]
            raise UserError(f"{where}: view {i} of {n} is incomplete, missing {lacking}; re-harvest the sample "
                             "or remove it from the shard")
        views[i] = [_unpng(record[f"view{i}.{f}.png"], f == "mask", f"{where} view {i} {f}") for f in FILES_PER_VIEW]
    extra = sorted(k for k in record if k.startswith(f"view{n}."))
    if extra:
        raise UserError(f"{where}: files {extra} beyond the {n} poses in its json; write one pose per view")
    names = [f"view{i}.{OPTIONAL_PER_VIEW}.png" for i in range(n)]
    stored = [name for name in names if name in record]
    if stored and len(stored) < n:
        raise UserError(f"{where}: {len(stored)} of its {n} views have an {OPTIONAL_PER_VIEW} mask; a sample "
                         "stores it for every view or none; re-harvest the sample")
    objects = _stack([_unpng(record[name], True, f"{where} {name}") > 127 for name in names], where,
                     OPTIONAL_PER_VIEW) if stored else None
    sample = HarvestedSample(key=key, meta=meta,
                             renders=_stack([v[0] for v in views.values()], where, "render"),
                             masks=_stack([v[1] > 127 for v in views.values()], where, "mask"),
                             targets=_stack([v[2] for v in views.values()], where, "target"), objects=objects)
    sample.validate()
    if "sha256" in record and bytes(record["sha256"]).decode() != sample_checksum(record):
        raise UserError(f"{where}: its files do not match {key}.sha256: a file changed after it was written; "
                         "re-harvest the sample")
    return sample


def expand_shards(spec: str | os.PathLike | Iterable[str | os.PathLike]) -> list[str]:
    """Shard paths from paths, globs (``data/*.tar``) or brace patterns (``shard-{000000..000009}.tar``)."""
    specs = [spec] if isinstance(spec, (str, os.PathLike)) else list(spec)
    paths: list[str] = []
    for s in specs:
        for pattern in wds.shardlists.expand_urls(str(s)):
            found = sorted(glob.glob(pattern)) if glob.has_magic(pattern) else [pattern]
            missing = [p for p in found if not os.path.isfile(p)]
            if not found or missing:
                raise FileNotFoundError(f"no shard file matches {pattern!r}; harvest data first or check the "
                                        "path (e.g. --train_data 'data/train/shard-*.tar')")
            paths.extend(found)
    return paths


def iter_records(paths: Iterable[str]) -> Iterator[dict[str, Any]]:
    """Raw webdataset records (bytes, not decoded) of the shards, in order."""
    return wds.tarfile_samples({"url": p} for p in paths)


def iter_samples(paths: str | os.PathLike | Iterable[str | os.PathLike]) -> Iterator[HarvestedSample]:
    """Decoded, validated samples of the shards, in order. Every shard's tar is read through first
    (:func:`shard_samples`), so that an unreadable shard is one :class:`BadShardError` naming it before any
    sample is yielded, not a tarfile traceback half-way through a run."""
    shards = expand_shards(paths)
    for path in shards:
        shard_samples(path)
    for record in iter_records(shards):
        yield decode_sample(record)


class BadShardError(UserError):
    """A shard that cannot be read or decoded; the message names it and the fix (:meth:`of`).

    torch re-raises an error from a DataLoader worker with the worker's whole traceback as its message;
    this class keeps only its own last message from that.
    """

    def __init__(self, message: str):
        if "Original Traceback" in message and "BadShardError: " in message:
            message = message.rsplit("BadShardError: ", 1)[1].strip()
        super().__init__(message)
        self.problem = message

    @classmethod
    def of(cls, shard: str | os.PathLike, problem: str) -> BadShardError:
        folder = Path(shard).parent
        err = cls(f"shard {shard} is unreadable: {problem}. Run `splatsearch datagen check {folder}` to list the "
                  f"bad shards; where {folder} is a harvest (it holds a manifest.json), `splatsearch datagen check "
                  f"--repair {folder}` harvests them again; or leave them out (the trainer: --bad_shards skip)")
        err.problem = f"{shard}: {problem}"
        return err


def shard_samples(path: str | os.PathLike) -> int:
    """Samples in a shard, counted from its tar headers (nothing decoded); BadShardError if the tar is
    truncated or corrupt. A tar cut at a member boundary reads as a shorter archive, so the
    end-of-archive marker (two zero blocks after the last member) must be there too."""
    try:
        with tarfile.open(path) as tf:
            names = {m.name.split(".", 1)[0] for m in tf.getmembers() if m.isfile()}
            tf.fileobj.seek(tf.offset)
            if tf.fileobj.read(2 * tarfile.BLOCKSIZE) != bytes(2 * tarfile.BLOCKSIZE):
                raise tarfile.ReadError("truncated: no end-of-archive marker after the last member")
        return len(names)
    except (tarfile.TarError, OSError) as e:
        raise BadShardError.of(path, f"{type(e).__name__}: {e}") from None


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of an image as OpenCV writes it (BGR for 3 channels; 8 or 16 bit)."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise ValueError(f"could not PNG-encode an image of shape {img.shape}")
    return buf.tobytes()


def _unpng(data: bytes, gray: bool, where: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR)
    if img is None:
        raise UserError(f"{where}: not a readable PNG (corrupt shard?); re-harvest the sample")
    return img if gray else img[..., ::-1]


def _stack(views: list[np.ndarray], where: str, what: str) -> np.ndarray:
    shapes = {v.shape for v in views}
    if len(shapes) > 1:
        raise UserError(f"{where}: the {what} images have different sizes {sorted(shapes)}; all views of a "
                         "sample must share one size")
    return np.stack(views)
