"""Oracle detector and segmenter: the simulator's ground truth standing in for YOLOv7 and MobileSAM.

These two classes are the only place in the agent's perception that reads ground truth. Whoever drives
the agent hands it to them at construction: ``ground_truth``, usually ``sim.ground_truth``, maps an
observation the simulator returned to its rendered instance and class images, so they see exactly what
is visible in the frame.
:class:`OracleViews` is a diagnostic, not a stand-in: NVSM's cameras rendered by the simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..sim.base import GroundTruth
from ..task import CLASSES, Observation
from .base import Detection, box_of_mask

#: ``obs -> GroundTruth`` of an observation (``Simulator.ground_truth``).
GroundTruthSource = Callable[[Observation], GroundTruth]


class OracleDetector:
    """Every visible instance of the wanted classes with at least ``min_pixels`` pixels, score 1."""

    def __init__(self, ground_truth: GroundTruthSource, min_pixels: int = 200):
        self.ground_truth, self.min_pixels = ground_truth, min_pixels

    def detect(self, obs: Observation, classes: Sequence[str] | None = None) -> list[Detection]:
        gt = self.ground_truth(obs)
        wanted = set(CLASSES[1:] if classes is None else classes)
        unknown = wanted - set(CLASSES)
        if unknown:
            raise ValueError(f"unknown classes {sorted(unknown)}; known: {list(CLASSES[1:])}")
        ids, counts = np.unique(gt.instance[gt.instance > 0], return_counts=True)
        out = []
        for inst, n in zip(ids, counts):
            if n < self.min_pixels:
                continue
            mask = gt.instance == inst
            category = CLASSES[int(np.bincount(gt.semantic[mask]).argmax())]
            if category in wanted:
                out.append(Detection(category, 1.0, box_of_mask(mask)))
        return out


class OracleSegmenter:
    """The mask of the instance that covers most of each detection's box (a box prompt, as SAM takes)."""

    def __init__(self, ground_truth: GroundTruthSource):
        self.ground_truth = ground_truth

    def segment(self, obs: Observation, detections: list[Detection]) -> list[Detection]:
        gt = self.ground_truth(obs)
        out = []
        for d in detections:
            x0, y0, x1, y1 = d.box
            inside = gt.instance[y0:y1, x0:x1]
            inside = inside[inside > 0]
            if inside.size == 0:
                continue
            inst = int(np.bincount(inside).argmax())
            out.append(Detection(d.category, d.score, d.box, gt.instance == inst))
        return out


class OracleViews:
    """A diagnostic view source for NVSM: the simulator renders NVSM's cameras, so the novel views are
    perfect and nothing is missing (opacity 1). It bounds what the 3DGS map's renders could give FEM
    (the ``oracle_nvsm`` agent preset); it reads the scene itself, so it is never a result."""

    def __init__(self, sim):
        self.sim = sim

    def render_views(self, poses_c2w: np.ndarray, K: np.ndarray, width: int, height: int):
        from ..gaussians.online_map import MapRender

        rs = [self.sim.render(p, K, (width, height)) for p in np.asarray(poses_c2w).reshape(-1, 4, 4)]
        return MapRender(np.stack([r.rgb for r in rs]), np.stack([r.depth for r in rs]),
                         np.ones((len(rs), height, width), np.float32))

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, width: int, height: int):
        from ..gaussians.online_map import MapRender

        r = self.render_views(np.asarray(pose_c2w)[None], K, width, height)
        return MapRender(r.rgb[0], r.depth[0], r.opacity[0])
