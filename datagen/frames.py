"""Labelled frames for SOIM's learned segmenter: RGB-D frames of training homes with the
simulator's instance and class images, one shard per home.

Each home gives ``per_home`` frames: robot cameras at random navigable points (some turned toward an
object, since objects cover little of a random frame), and goal cameras around objects (the episodes'
own sampler, so the goal images' viewpoints are in the data too). One shard per home (the format:
:mod:`splatsearch.frames`), written whole and then recorded as the VCICN harvest does (``datagen.harvest``:
resumable, checked by SHA-256).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from splatsearch import geometry
from splatsearch.atomic import atomic_write_text
from splatsearch.frames import Frame, write_frames
from splatsearch.perception.context import classes_ahead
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
