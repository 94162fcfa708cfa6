"""Labelled frames, the shard format SOIM's segmenter and the value map's context head learn from: RGB-D frames
with the simulator's instance and class images, one webdataset tar per home (``datagen frames`` writes
them), read and written through webdataset as the VCICN shards are.

Entries per frame ``<key>``: ``rgb.png`` (H, W, 3), ``semantic.png`` (uint8 class ids of
``splatsearch.task.CLASSES``), ``instance.png`` (uint16 instance ids, 0 none), ``depth.png`` (uint16 mm),
and ``ahead.json``: per object class, the horizontal distance to its nearest instance inside the camera's
horizontal field of view, seen or not (null: none), the label of the value map's context head
(:mod:`splatsearch.perception.context`). Shards written before it have no ``ahead.json``.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import webdataset as wds

from .atomic import atomic_write
from .errors import UserError
from .shards import encode_png, iter_records
from .task import CLASSES


@dataclass
class Frame:
    key: str
    rgb: np.ndarray  # (H, W, 3) uint8
    semantic: np.ndarray  # (H, W) uint8 class ids
    instance: np.ndarray  # (H, W) uint16
    depth: np.ndarray  # (H, W) float32 metres, 0 = nothing
    ahead: np.ndarray | None = None  # (len(CLASSES) - 1,) float32 metres to each class ahead, inf = none

    def validate(self) -> None:
        h, w = self.rgb.shape[:2]
        for name in ("semantic", "instance", "depth"):
            if getattr(self, name).shape != (h, w):
                raise UserError(f"frame {self.key}: {name} is {getattr(self, name).shape}, rgb is {(h, w)}")
        if self.semantic.max(initial=0) >= len(CLASSES):
            raise UserError(f"frame {self.key}: class id {self.semantic.max()} beyond the {len(CLASSES)} classes")
        if self.ahead is not None and np.shape(self.ahead) != (len(CLASSES) - 1,):
            raise UserError(f"frame {self.key}: ahead has shape {np.shape(self.ahead)}, not ({len(CLASSES) - 1},)")


def encode_frame(f: Frame) -> dict[str, bytes]:
    f.validate()
    depth_mm = np.clip(np.round(f.depth * 1000.0), 0, 65535).astype(np.uint16)
    out = {"rgb.png": encode_png(f.rgb[..., ::-1]), "semantic.png": encode_png(f.semantic.astype(np.uint8)),
           "instance.png": encode_png(f.instance.astype(np.uint16)), "depth.png": encode_png(depth_mm)}
    if f.ahead is not None:
        out["ahead.json"] = json.dumps({c: None if not np.isfinite(d) else round(float(d), 3)
                                        for c, d in zip(CLASSES[1:], f.ahead)}).encode()
    return out


def decode_frame(key: str, files: dict[str, bytes], where: str) -> Frame:
    missing = {"rgb.png", "semantic.png", "instance.png", "depth.png"} - set(files)
    if missing:
        raise UserError(f"{where}: frame {key} lacks {sorted(missing)}; harvest the home again "
                        "(splatsearch datagen frames, same command)")

    def read(name: str, flags: int) -> np.ndarray:
        img = cv2.imdecode(np.frombuffer(files[name], np.uint8), flags)
        if img is None:
            raise UserError(f"{where}: {key}.{name} is not a readable PNG; harvest the home again")
        return img

    f = Frame(key, read("rgb.png", cv2.IMREAD_COLOR)[..., ::-1].copy(), read("semantic.png", cv2.IMREAD_GRAYSCALE),
              read("instance.png", cv2.IMREAD_UNCHANGED), read("depth.png", cv2.IMREAD_UNCHANGED) / 1000.0)
    f.depth = f.depth.astype(np.float32)
    if "ahead.json" in files:
        d = json.loads(files["ahead.json"])
        f.ahead = np.array([np.inf if d.get(c) is None else d[c] for c in CLASSES[1:]], np.float32)
    f.validate()
    return f


def frame_shards(spec: str) -> list[Path]:
    """The shards of a frames folder (its ``shard-*.tar``) or of a glob; a clear error where none match."""
    from splatsearch.shards import expand_shards

    if Path(spec).is_dir():
        spec = str(Path(spec) / "shard-*.tar")
    paths = expand_shards(spec)
    if not paths:
        raise UserError(f"no frame shards match {spec!r}; make them with splatsearch datagen frames")
    return paths


def iter_frames(paths) -> Iterator[Frame]:
    """Every frame of the given shard files, in order."""
    for record in iter_records(str(p) for p in paths):
        files = {k: v for k, v in record.items() if not k.startswith("__")}
        yield decode_frame(record["__key__"], files, record["__url__"])


def write_frames(path: Path, frames: list[Frame]) -> None:
    """One webdataset tar of ``frames``, written whole (``.tmp`` then renamed)."""
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as stream, wds.TarWriter(stream, encoder=False, mtime=0) as tar:
            for f in frames:
                tar.write({"__key__": f.key, **encode_frame(f)})
    atomic_write(path, write)
