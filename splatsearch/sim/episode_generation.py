"""Generating InstanceImageNav episodes in embedded homes.

- View points: navigable cells within ``view_point_radius`` of the object's box (footprint) from
  which the object is in line of sight, at ``view_point_spacing`` (GOAT-bench spaces them 0.1-0.25 m).
- Goal images: ``val``/``train``/``test`` from robot-like cameras near the object; ``val_hard`` by the
  paper's re-sampling (r in [0.5, 2.5] m, azimuth in (0, pi], camera height 1.0-2.0 m, look-at
  perturbed by U[-10, 10] deg), rejecting cameras inside geometry, with the object occluded
  (``object_coverage``: visible / unoccluded pixels) or too small in the frame (``frame_coverage``).
- Starts: reachable, with geodesic distance to the view points in a configured range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .. import geometry
from ..task import GOAL_CLASSES
from .base import ObjectInfo
from .embedded import EmbeddedSimulator
from .episodes import Episode, Goal, ImageGoal
from .lattice import lattice_path
from .scene import parse_scene_id


@dataclass
class EpisodeConfig:
    goal_image_size: int = 256  # square goal images
    goal_hfov_deg: float = 79.0  # the goal camera's field of view (habitat IIN)
    view_point_radius: float = 1.0  # metres from the object's box (habitat IIN)
    view_point_spacing: float = 0.1  # metres between view points on the ring (habitat IIN)
    min_view_points: int = 8  # ours: goals with fewer navigable view points are skipped
    images_per_goal: int = 2  # goal images drawn per goal object
    min_geodesic_m: float = 2.0  # shortest start-to-goal path, metres
    max_geodesic_m: float = 20.0  # longest start-to-goal path, metres
    min_frame_coverage: float = 0.03  # fraction of the goal image covered by the object
    min_object_coverage: float = 0.7  # visible / unoccluded object pixels (GOAT-bench keeps > 0.7)
    hard_radius_m: tuple[float, float] = (0.5, 2.5)  # paper, HM3D-val-hard
    hard_height_m: tuple[float, float] = (1.0, 2.0)  # paper: val-hard's camera height above the floor
    hard_jitter_deg: float = 10.0  # paper: val-hard's camera perturbation, degrees
    easy_radius_m: tuple[float, float] = (0.8, 2.0)  # ours: robot-like goal cameras for val/train/test
    camera_tries: int = 60  # ours: goal cameras tried per goal image before giving up
    # val_hard's azimuth: the paper samples it in (0, pi]; True (protocol versions 1-3) also mirrors the camera
    # through the object's centre half the time, so the azimuth covers the full circle
    hard_full_circle: bool = True
    # ours (protocol version 4 on): refuse a start from which the robot's own actions reach no view point
    # (splatsearch.sim.lattice; a navigable start can be boxed in by furniture), trying up to start_tries
    # starts, and round the goal cameras' floats to this many decimals (None: as computed), so that every
    # machine writes the same bytes
    require_lattice_path: bool = False
    start_tries: int = 5  # starts tried per episode under require_lattice_path
    success_distance: float = 0.1  # habitat-lab's success distance, for require_lattice_path
    round_decimals: int | None = None  # decimals of the goal cameras' floats; None: as computed


def _line_of_sight(blocked: np.ndarray, nav, points_xz: np.ndarray, target_xz: np.ndarray) -> np.ndarray:
    """Whether each point sees ``target`` on the top-down grid of tall obstacles ``blocked``."""
    n = 48
    t = np.linspace(0.0, 1.0, n)[None, :, None]
    samples = points_xz[:, None, :] + t * (target_xz[None, None, :] - points_xz[:, None, :])
    cells = np.floor((samples - nav.origin) / nav.res).astype(int)
    r = np.clip(cells[..., 1], 0, blocked.shape[0] - 1)
    c = np.clip(cells[..., 0], 0, blocked.shape[1] - 1)
    return ~blocked[r, c].any(axis=1)


def sample_goal_camera(center: np.ndarray, cfg: EpisodeConfig, rng: np.random.Generator, hard: bool,
                       camera_height_m: float, floor_y: float = 0.0) -> np.ndarray:
    """A goal camera (c2w, 4x4) looking at ``center`` with +-``hard_jitter_deg`` of yaw and pitch. ``hard``:
    the paper's HM3D-val-hard, at ``hard_radius_m`` and ``hard_height_m`` above ``floor_y`` from the object;
    otherwise robot-like, at ``easy_radius_m`` and the robot's camera height."""
    c = np.asarray(center, np.float64)
    if hard:
        r = rng.uniform(*cfg.hard_radius_m)
        theta = math.pi - rng.uniform(0.0, math.pi)  # (0, pi]
        height = floor_y + rng.uniform(*cfg.hard_height_m)
        eye = np.array([c[0] + r * math.cos(theta), height, c[2] + r * math.sin(theta)])
        if cfg.hard_full_circle and rng.random() < 0.5:  # azimuth measured from a random side of the object
            eye[[0, 2]] = 2 * c[[0, 2]] - eye[[0, 2]]
    else:
        r = rng.uniform(*cfg.easy_radius_m)
        a = rng.uniform(-math.pi, math.pi)
        eye = np.array([c[0] + r * math.cos(a), floor_y + camera_height_m, c[2] + r * math.sin(a)])
    pose = geometry.look_at(eye, c)
    jitter = math.radians(cfg.hard_jitter_deg)
    yaw, pitch = rng.uniform(-jitter, jitter, size=2)
    rot = geometry.rotmat_from_quat_wxyz([math.cos(yaw / 2), 0, math.sin(yaw / 2), 0])  # about world up
    R = rot @ pose[:3, :3]
    tilt = geometry.rotmat_from_quat_wxyz([math.cos(pitch / 2), math.sin(pitch / 2), 0, 0])  # camera x
    pose[:3, :3] = R @ tilt
    return pose


def _rounded(values, decimals: int | None) -> list[float]:
    return [float(v) if decimals is None else round(float(v), decimals) for v in values]


def image_goal(pose: np.ndarray, cfg: EpisodeConfig, size: int, frame_coverage: float,
               object_coverage: float | None) -> ImageGoal:
    """The goal camera ``pose`` (c2w) as habitat's ImageGoal, its floats rounded to ``cfg.round_decimals``."""
    pos, rot = geometry.c2w_to_habitat_camera(pose)
    return ImageGoal(_rounded(pos, cfg.round_decimals), _rounded(rot, cfg.round_decimals), cfg.goal_hfov_deg,
                     [size, size], frame_coverage, object_coverage)


class EpisodeGenerator:
    def __init__(self, sim: EmbeddedSimulator, cfg: EpisodeConfig, split: str, rng: np.random.Generator):
        self.sim, self.cfg, self.split, self.rng = sim, cfg, split, rng
        self.nav = sim.nav

    # --- goals -------------------------------------------------------------------------------
    def _tall_blockers(self, obj: ObjectInfo) -> np.ndarray:
        """Top-down cells of parts that rise above the camera, except the object itself."""
        blocked = np.zeros(self.nav.shape, bool)
        own = set(self.sim.scene.object_parts.get(obj.object_id, []))
        for i, p in enumerate(self.sim.scene.parts):
            if i in own or p.hi[1] < self.sim.camera.height_m or p.lo[1] > self.sim.camera.height_m:
                continue
            c0, r0 = np.floor((p.lo[[0, 2]] - self.nav.origin) / self.nav.res).astype(int)
            c1, r1 = np.ceil((p.hi[[0, 2]] - self.nav.origin) / self.nav.res).astype(int)
            blocked[max(r0, 0):r1, max(c0, 0):c1] = True
        return blocked

    def view_points(self, obj: ObjectInfo) -> np.ndarray:
        """(N, 3) navigable, reachable points within the radius of the box that see the object."""
        lo, hi = obj.box_min[[0, 2]], obj.box_max[[0, 2]]
        R, s = self.cfg.view_point_radius, self.cfg.view_point_spacing
        xs = np.arange(lo[0] - R, hi[0] + R + 1e-9, s)
        zs = np.arange(lo[1] - R, hi[1] + R + 1e-9, s)
        pts = np.stack(np.meshgrid(xs, zs), -1).reshape(-1, 2)
        d = np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1)
        pts = pts[d <= R]
        cells = np.floor((pts - self.nav.origin) / self.nav.res).astype(int)
        ok = ((cells[:, 1] >= 0) & (cells[:, 1] < self.nav.shape[0]) & (cells[:, 0] >= 0) &
              (cells[:, 0] < self.nav.shape[1]))
        pts, cells = pts[ok], cells[ok]
        pts = pts[self.nav.reachable[cells[:, 1], cells[:, 0]]]
        if len(pts) == 0:
            return np.zeros((0, 3))
        pts = pts[_line_of_sight(self._tall_blockers(obj), self.nav, pts, np.asarray(obj.center)[[0, 2]])]
        return np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)

    def _camera_free(self, eye: np.ndarray) -> bool:
        lo, hi = self.sim.scene.bounds_lo + 0.1, self.sim.scene.bounds_hi - 0.1
        if not (lo[0] < eye[0] < hi[0] and lo[1] < eye[2] < hi[1] and 0.1 < eye[1] < 2.5):
            return False
        return not any(np.all(eye > p.lo - 0.05) and np.all(eye < p.hi + 0.05) for p in self.sim.scene.parts
                       if p.hi[1] - p.lo[1] > 0.06)  # floors and ceilings are thin slabs below/above

    def _coverage(self, obj: ObjectInfo, pose: np.ndarray, K: np.ndarray, size: int) -> tuple[float, float]:
        r = self.sim.render(pose, K, (size, size))
        visible = int((r.instance == obj.object_id).sum())
        _, _, alone = self.sim.renderer.render(pose, K, size, size, parts=self.sim.scene.object_parts[obj.object_id])
        unoccluded = int((alone == obj.object_id).sum())
        if unoccluded == 0:
            return 0.0, 0.0
        return visible / float(size * size), visible / float(unoccluded)

    def _sample_camera(self, obj: ObjectInfo) -> np.ndarray:
        return sample_goal_camera(np.asarray(obj.center), self.cfg, self.rng, self.split == "val_hard",
                                  self.sim.camera.height_m)

    def image_goals(self, obj: ObjectInfo) -> list[ImageGoal]:
        cfg, size = self.cfg, self.cfg.goal_image_size
        K = geometry.intrinsics_from_hfov(size, size, cfg.goal_hfov_deg)
        out = []
        for _ in range(cfg.camera_tries):
            if len(out) >= cfg.images_per_goal:
                break
            pose = self._sample_camera(obj)
            eye = pose[:3, 3]
            if self.split != "val_hard" and not self.nav.is_navigable(eye[[0, 2]]):
                continue
            if not self._camera_free(eye):
                continue
            frame_cov, obj_cov = self._coverage(obj, pose, K, size)
            if frame_cov < cfg.min_frame_coverage or obj_cov < cfg.min_object_coverage:
                continue
            out.append(image_goal(pose, cfg, size, round(frame_cov, 4), round(obj_cov, 4)))
        return out

    def goal(self, obj: ObjectInfo) -> Goal | None:
        vps = self.view_points(obj)
        if len(vps) < self.cfg.min_view_points:
            return None
        images = self.image_goals(obj)
        if not images:
            return None
        size = np.asarray(obj.size)
        area = 2 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2])
        view_points = [{"agent_state": {"position": [float(v) for v in p], "rotation": [0.0, 0.0, 0.0, 1.0]},
                        "iou": 0.0} for p in vps]
        radius = float(0.5 * np.linalg.norm(size[[0, 2]]))
        radius = radius if self.cfg.round_decimals is None else round(radius, self.cfg.round_decimals)
        return Goal(list(map(float, obj.center)), radius, obj.object_id,
                    f"{obj.category}_{obj.object_id}", obj.category, obj.room_id, obj.room_name, view_points,
                    images, float(area))

    # --- episodes ----------------------------------------------------------------------------
    def start_for(self, goal: Goal) -> tuple[np.ndarray, float] | None:
        ends = goal.view_point_positions()
        field = self.nav.distance_field(ends[:, [0, 2]])
        ok = self.nav.reachable & (field >= self.cfg.min_geodesic_m) & (field <= self.cfg.max_geodesic_m)
        cells = np.argwhere(ok)
        if len(cells) == 0:
            return None
        r, c = cells[self.rng.integers(0, len(cells))]
        xz = self.nav.to_world((r, c))
        p = np.array([xz[0], 0.0, xz[1]])
        return p, self.sim.geodesic_distance(p, ends)

    def _start(self, goal: Goal) -> tuple[np.ndarray, float, float] | None:
        """A start (position, geodesic distance, yaw) for ``goal``; with ``require_lattice_path``, one from which
        :func:`~splatsearch.sim.lattice.lattice_path` reaches a view point (``start_tries`` tries), else None."""
        cfg = self.cfg
        for _ in range(cfg.start_tries if cfg.require_lattice_path else 1):
            start = self.start_for(goal)
            if start is None:
                return None
            yaw = float(self.rng.uniform(-math.pi, math.pi))
            if not cfg.require_lattice_path or lattice_path(
                    self.nav, start[0][[0, 2]], yaw, goal.view_point_positions()[:, [0, 2]], self.sim.forward_step_m,
                    self.sim.turn_deg, cfg.success_distance) is not None:
                return start[0], start[1], yaw
        return None

    def generate(self, per_scene: int, first_id: int = 0) -> list[Episode]:
        objs = [o for o in self.sim.objects() if o.category in GOAL_CLASSES]
        self.rng.shuffle(objs)
        goals = []
        for o in objs:
            g = self.goal(o)
            if g is not None:
                goals.append(g)
            if len(goals) >= per_scene:
                break
        episodes = []
        for i in range(per_scene):
            if not goals:
                break
            g = goals[i % len(goals)]
            start = self._start(g)
            if start is None:
                continue
            p, geo, yaw = start
            eucl = float(np.min(np.linalg.norm(g.view_point_positions() - p, axis=1)))
            d = self.cfg.round_decimals
            geo, eucl = _rounded([geo, eucl], d)
            episodes.append(Episode(
                episode_id=str(first_id + len(episodes)), scene_id=self.sim.scene_id, scene_dataset_config="embedded",
                start_position=[float(v) for v in p], start_rotation=_rounded(geometry.quat_xyzw_from_yaw(yaw), d),
                goal_object_id=str(g.object_id), goal_image_id=int(self.rng.integers(0, len(g.image_goals))),
                object_category=g.object_category,
                info={"geodesic_distance": geo, "euclidean_distance": eucl, "split": self.split},
                goals=[g]))
        return episodes


def generate_scene_episodes(scene_id: str, split: str, per_scene: int, seed: int, sim_cfg=None,
                            cfg: EpisodeConfig | None = None) -> list[Episode]:
    """Episodes of one home; deterministic in (scene, split, seed)."""
    _, index = parse_scene_id(scene_id)
    sim = EmbeddedSimulator(scene_id, sim_cfg)
    try:
        rng = np.random.default_rng([seed, index, ["train", "val", "val_hard", "test"].index(split)])
        return EpisodeGenerator(sim, cfg or EpisodeConfig(), split, rng).generate(per_scene)
    finally:
        sim.close()


def rendered_hard_goals(sim, obj: ObjectInfo, cfg: EpisodeConfig, rng: np.random.Generator,
                        floor_y: float) -> list[ImageGoal]:
    """val-hard goal cameras for any simulator (a habitat scene has no parts to test a camera against):
    :func:`sample_goal_camera`'s distribution, kept when a render at the camera is not inside or against
    a wall (half its depth valid, its 5th percentile >= 0.1 m) and the object covers ``min_frame_coverage``.
    **Ours:** the object-coverage test of the embedded homes needs the object rendered alone, which
    habitat cannot do, so it is left out (``object_coverage`` None)."""
    size = cfg.goal_image_size
    K = geometry.intrinsics_from_hfov(size, size, cfg.goal_hfov_deg)
    out: list[ImageGoal] = []
    for _ in range(cfg.camera_tries):
        if len(out) >= cfg.images_per_goal:
            break
        pose = sample_goal_camera(np.asarray(obj.center), cfg, rng, True, sim.camera.height_m, floor_y)
        r = sim.render(pose, K, (size, size))
        valid = r.depth > 0
        if valid.mean() < 0.5 or np.percentile(r.depth[valid], 5) < 0.1:
            continue
        coverage = float((r.instance == obj.object_id).mean())
        if coverage < cfg.min_frame_coverage:
            continue
        out.append(image_goal(pose, cfg, size, round(coverage, 4), None))
    return out


def resample_hard(sim, episodes: list[Episode], cfg: EpisodeConfig, rng: np.random.Generator) -> list[Episode]:
    """The paper's val-hard from a scene's val episodes: the same starts and goals, each goal's images
    re-sampled once (shared by its episodes, as habitat's format keeps one goal per object); an episode whose
    goal gets no image is dropped. In an embedded home the goal cameras pass the generator's own tests
    (:meth:`EpisodeGenerator.image_goals`: the object's coverage of the frame and its unoccluded share), in
    any other simulator :func:`rendered_hard_goals`'."""
    embedded = EpisodeGenerator(sim, cfg, "val_hard", rng) if isinstance(sim, EmbeddedSimulator) else None
    images: dict[str, list[ImageGoal]] = {}
    out = []
    for ep in episodes:
        key = str(ep.goal_object_id)
        if key not in images:
            obj = sim.object(int(key))
            images[key] = (embedded.image_goals(obj) if embedded is not None else
                           rendered_hard_goals(sim, obj, cfg, rng, float(ep.start_position[1])))
        if not images[key]:
            continue
        goal = dataclasses.replace(ep.goal, image_goals=images[key])
        out.append(dataclasses.replace(ep, goals=[goal], goal_image_id=int(rng.integers(0, len(images[key]))),
                                       info={**ep.info, "split": "val_hard"}))
    return out


def generate_twins(scene_id: str, per_scene: int, seed: int, sim_cfg=None,
                   cfg: EpisodeConfig | None = None) -> tuple[list[Episode], list[Episode]]:
    """One home's val episodes and their val_hard twins (:func:`resample_hard`: the same episode ids,
    starts and goal objects, only the goal images re-sampled), as the paper builds HM3D-val-hard from
    HM3D-val; a val episode whose goal gets no hard image is left out of both. Deterministic in (scene, seed)."""
    _, index = parse_scene_id(scene_id)
    cfg = cfg or EpisodeConfig()
    sim = EmbeddedSimulator(scene_id, sim_cfg)
    try:
        val = EpisodeGenerator(sim, cfg, "val", np.random.default_rng([seed, index, 1])).generate(per_scene)
        hard = resample_hard(sim, val, cfg, np.random.default_rng([seed, index, 2]))
    finally:
        sim.close()
    twinned = {ep.episode_id for ep in hard}
    return [ep for ep in val if ep.episode_id in twinned], hard
