"""A tiny textured home and a small 3DGS map of it, shared by the SOIM / NVSM / FEM tests."""

from __future__ import annotations

import functools

import numpy as np

from splatsearch import geometry
from splatsearch.sim import EmbeddedSimulator
from splatsearch.sim.base import GroundTruth, GroundTruthLog, ObjectInfo, Observation
from splatsearch.sim.objects import Part
from splatsearch.sim.scene import Scene

#: Two chairs 3 m apart and a table, on a 6 x 6 m floor.
BOXES = {1: ("chair", (1.5, 0.0, 1.5), (0.5, 0.8, 0.5)),
         2: ("chair", (4.5, 0.0, 1.5), (0.5, 0.8, 0.5)),
         3: ("table", (3.0, 0.0, 4.0), (1.0, 0.7, 0.6))}
W, H = 160, 120
#: The ground truth of every observation :func:`observe` made (the oracle backends' source in these tests).
TRUTH = GroundTruthLog(keep=1 << 12)


def scene() -> Scene:
    parts, inst, objs = [Part(np.array([0.0, -0.05, 0.0]), np.array([6.0, 0.0, 6.0]), 0)], [0], []
    for i, (cat, (x, y, z), (sx, sy, sz)) in BOXES.items():
        parts.append(Part(np.array([x - sx / 2, y, z - sz / 2]), np.array([x + sx / 2, y + sy, z + sz / 2]), i))
        inst.append(i)
        objs.append(ObjectInfo(i, cat, (x, y + sy / 2, z), (sx, sy, sz), 0, "office"))
    tex = np.random.default_rng(0).integers(0, 255, size=(4, 32, 32, 3), dtype=np.uint8)
    return Scene("embedded/test/0", 0, [], [], parts, inst, objs, tex, np.zeros(2), np.array([6.0, 6.0]),
                 {i: [i] for i in BOXES})


def simulator() -> EmbeddedSimulator:
    return EmbeddedSimulator("embedded/test/0", scene=scene())


def orbit_pose(center, azimuth_deg: float, radius: float = 1.6, height: float = 0.9) -> np.ndarray:
    c = np.asarray(center, np.float64)
    a = np.radians(azimuth_deg)
    eye = np.array([c[0] + radius * np.sin(a), height, c[2] + radius * np.cos(a)])
    return geometry.look_at(eye, c)


def observe(sim: EmbeddedSimulator, pose: np.ndarray, size=(W, H)) -> Observation:
    """An Observation from any camera of the tiny home; its ground truth goes to :data:`TRUTH`."""
    K = geometry.intrinsics_from_hfov(size[0], size[1], 79.0)
    r = sim.render(pose, K, size)
    return TRUTH.record(Observation(r.rgb, r.depth, pose, K, 0, False),
                        GroundTruth(r.instance, r.semantic, pose[:3, 3].copy()))


#: Azimuths (degrees) of the four frames the small map is built from, around chair 1.
ORBIT = (0.0, 90.0, 180.0, 270.0)


@functools.lru_cache(maxsize=1)
def chair_frames():
    """The tiny home, four ground-truth-carrying observations around chair 1, and an online 3DGS map
    built from them (one Adam iteration per frame: small and fast, not a good map)."""
    from splatsearch.gaussians.online_map import MapConfig, OnlineGaussianMap

    sim = simulator()
    center = np.asarray(sim.scene.object(1).center)
    frames = [observe(sim, orbit_pose(center, az)) for az in ORBIT]
    gmap = OnlineGaussianMap(MapConfig(iterations=1))
    for obs in frames:
        gmap.update(obs.rgb, obs.depth, obs.K, obs.pose_c2w)
    return sim, frames, gmap


def ideal_map(frames, stride: int = 2):
    """A map whose Gaussians sit exactly on the surfaces the frames see (one per ``stride`` pixels)."""
    import torch

    from splatsearch.gaussians import Gaussians
    from splatsearch.gaussians.online_map import OnlineGaussianMap

    pts = []
    for obs in frames:
        p = geometry.backproject(obs.depth, obs.K, obs.pose_c2w)[::stride, ::stride]
        pts.append(p[obs.depth[::stride, ::stride] > 0])
    pts = torch.tensor(np.concatenate(pts), dtype=torch.float32)
    g = Gaussians.from_points(pts, torch.full_like(pts, 0.5), torch.full((len(pts),), 0.01), 0.9)
    return OnlineGaussianMap(gaussians=g)
