"""Labelled frames for SOIM's learned segmenter (issue 28): RGB-D frames of training homes with the
simulator's instance and class images, one shard per home.

Each home gives ``per_home`` frames: robot cameras at random navigable points (some turned toward an
object, since objects cover little of a random frame), and goal cameras around objects (the episodes'
own sampler, so the goal images' viewpoints are in the data too). One shard per home, written whole and
then recorded as the VCICN harvest does (``datagen.harvest``: resumable, checked by SHA-256).

Shard entries per frame ``<key>``: ``rgb.png`` (H, W, 3), ``semantic.png`` (uint8 class ids of
``splatsearch.task.CLASSES``), ``instance.png`` (uint16 instance ids, 0 none), ``depth.png`` (uint16 mm),
and ``ahead.json``: per object class, the horizontal distance to its nearest instance inside the camera's
horizontal field of view, seen or not (null: none), the label of the value map's context head
(:mod:`splatsearch.perception.context`). Shards harvested before it have no ``ahead.json``.
"""

from __future__ import annotations

import io
import json
import math
import tarfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from splatsearch import geometry
from splatsearch.atomic import atomic_write, atomic_write_text
from splatsearch.errors import UserError
from splatsearch.perception.context import classes_ahead
from splatsearch.shards import encode_png
from splatsearch.sim import SimConfig, make_simulator
from splatsearch.sim.episode_generation import EpisodeConfig, sample_goal_camera
from splatsearch.task import CLASSES

from .harvest import record_path, shard_fingerprint, shard_path


@dataclass
class FramesConfig:
    sim: SimConfig = field(default_factory=SimConfig)  # the robot's camera: the bench's 320x240
    episodes: EpisodeConfig = field(default_factory=EpisodeConfig)  # the goal cameras' size and sampler
    per_home: int = 48  # ours
    toward_object: float = 0.25  # ours: share of robot frames turned toward a random object (+-20 deg)
    goal_cameras: float = 0.25  # ours: share of frames at goal cameras (half the paper's hard ones)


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
    for path in paths:
        with tarfile.open(path) as tar:
            groups: dict[str, dict[str, bytes]] = {}
            for m in tar.getmembers():
                key, _, ext = m.name.partition(".")
                groups.setdefault(key, {})[ext] = tar.extractfile(m).read()
            for key, files in groups.items():
                yield decode_frame(key, files, str(path))


def write_frames(path: Path, frames: list[Frame]) -> None:
    """One tar of ``frames``, written whole (``.tmp`` then renamed)."""
    def write(tmp: Path) -> None:
        with tarfile.open(tmp, "w") as tar:
            for f in frames:
                for ext, data in encode_frame(f).items():
                    info = tarfile.TarInfo(f"{f.key}.{ext}")
                    info.size, info.mtime = len(data), 0
                    tar.addfile(info, io.BytesIO(data))
    atomic_write(path, write)


def home_frames(sim, cfg: FramesConfig, rng: np.random.Generator, prefix: str) -> list[Frame]:
    """``cfg.per_home`` labelled frames of one home (see the module docstring for the camera mix)."""
    objects = sim.objects()
    size = cfg.episodes.goal_image_size
    goal_K = geometry.intrinsics_from_hfov(size, size, cfg.episodes.goal_hfov_deg)
    frames = []
    for i in range(cfg.per_home):
        u = rng.random()
        if objects and u < cfg.goal_cameras:
            obj = objects[rng.integers(len(objects))]
            pose = sample_goal_camera(np.asarray(obj.center), cfg.episodes, rng, bool(rng.random() < 0.5),
                                      sim.camera.height_m)
            r, K, width = sim.render(pose, goal_K, (size, size)), goal_K, size
        else:
            p = sim.random_navigable_point(rng)
            yaw = float(rng.uniform(-math.pi, math.pi))
            if objects and u < cfg.goal_cameras + cfg.toward_object:
                c = np.asarray(objects[rng.integers(len(objects))].center, np.float64)
                eye = np.array([p[0], sim.camera.height_m, p[2]])
                yaw = geometry.yaw_from_pose(geometry.look_at(eye, [c[0], eye[1], c[2]]))
                yaw += math.radians(rng.uniform(-20, 20))
            pose = sim.camera_pose(p, yaw)
            r, K, width = sim.render(pose, sim.K, (sim.camera.width, sim.camera.height)), sim.K, sim.camera.width
        frames.append(Frame(f"{prefix}_{i:04d}", r.rgb, r.semantic.astype(np.uint8), r.instance.astype(np.uint16),
                            r.depth.astype(np.float32), classes_ahead(objects, pose, K, width)))
    return frames


def harvest_frames_home(job: tuple) -> dict:
    """One home's shard and record (``datagen.harvest.harvest_homes``'s job for frames)."""
    scene_id, out, cfg, seed, index = job
    out = Path(out)
    sim = make_simulator(scene_id, cfg.sim)
    try:
        frames = home_frames(sim, cfg, np.random.default_rng([seed, index]), scene_id.replace("/", "_"))
    finally:
        sim.close()
    shard = shard_path(out, index)
    write_frames(shard, frames)
    pixels = np.bincount(np.concatenate([f.semantic.ravel() for f in frames]), minlength=len(CLASSES))
    record = {"scene_id": scene_id, "home_index": index, "seed": seed, "samples": len(frames),
              "class_pixels": {c: int(n) for c, n in zip(CLASSES, pixels)}, "shard": shard_fingerprint(shard)}
    atomic_write_text(record_path(out, index), json.dumps(record, indent=2))  # last: a home with a record is done
    return record


def write_frames_manifest(out_dir: Path) -> dict:
    """``manifest.json`` of a frames folder: frames, homes, and object pixels per class."""
    from .harvest import read_records

    records = read_records(out_dir)
    pixels = {c: sum(r["class_pixels"][c] for r in records) for c in CLASSES[1:]}
    manifest = {"frames": sum(r["samples"] for r in records), "homes": len(records), "object_pixels": pixels,
                "shards": sorted(p.name for p in out_dir.glob("shard-*.tar"))}
    atomic_write_text(out_dir / "manifest.json", json.dumps(manifest, indent=2))
    return manifest
