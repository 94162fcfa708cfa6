"""SplatSearchAgent: MGM, SOIM, NVSM, VCICN, FEM and EP composed per timestep (paper IV, Fig. 2).

Per observation (RGB-D, pose):
1. MGM: occupancy and frontiers from depth; the online 3DGS map (Eq. 2-5); the value map from the
   image encoder's cosine score v_t against the goal image, with VLFM's confidence.
2. SOIM: detections of the goal's class -> masks -> object database D_O; NVSM is due for an object
   seen from f_O new viewpoints.
3. NVSM renders N_R views around its centroid from the map (main thread: the map is consistent),
   VCICN completes them beside the main loop (a worker thread, as in the paper), FEM scores them
   (s_max, Eq. in IV.E); if NVSM or VCICN fails, FEM falls back to the robot's own view.
4. EP: after a match, FMM to the free cells within tau_succ of the matched object's points, then STOP;
   otherwise the frontier maximising Eq. 9 (d_t, E_t from Eq. 10, V(f)).

Ablations of Table III are switches (``use_nvsm``, ``use_vcicn``, ``use_scs``, ``use_vcs``; N_R and
r_v are ``nvsm.n_views`` / ``nvsm.radius_m``). ``frontier_greedy`` (Mod-IIN-like) is
``recognition="frame"`` with beta = delta = 0 and no 3DGS map. Its Observation carries no ground
truth: the oracle perception backends get the simulator's (``make_backends(..., ground_truth=...)``).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import defaultdict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np

from . import geometry
from .fem import FEMConfig, goal_features, object_appearance, object_score
from .gaussians.online_map import MapConfig, OnlineGaussianMap
from .mapping import OccupancyConfig, OccupancyMap, ValueMap, ValueMapConfig, detect_frontiers
from .mapping.grid import disk_mask
from .nvsm import NovelViews, NVSMConfig, camera_in_free_space, synthesize_views
from .perception.base import dilate_mask, encode_goal
from .perception.config import BackendsConfig
from .perception.factories import Backends, make_backends
from .planner import FMMPlanner, PlannerConfig, UtilityWeights, frontier_utilities, object_score_term
from .planner.fmm import yaw_towards
from .reprojection import HybridViews, KeyframeStore, ReprojectionConfig
from .soim import ObjectDatabase, ObjectEntry, SOIMConfig
from .task import GOAL_CLASSES, Action, EpisodeReport, Observation, RobotBody, prompt_for


@dataclass
class VCICNRunConfig:
    checkpoint: str | None = None  # a VCICN diffusers folder; None: no inpainting available
    num_inference_steps: int = 20  # the paper's MVInpainter runs 50 DDIM steps
    guidance_scale: float = 1.0  # ours for the tiny model; MVInpainter uses 7.5 for novel views
    asynchronous: bool = True  # run beside the main loop (paper); False: wait, for reproducible runs
    seed: int = 0  # the diffusion noise's seed


@dataclass
class AgentConfig:
    recognition: str = "nvsm"  # "nvsm": NVSM (+ VCICN) + FEM; "frame": FEM on the robot's frame I_t
    use_nvsm: bool = True  # False = the paper's "w/o NVSM": visual context from I_t
    use_vcicn: bool = True  # False = "w/o VCICN": FEM on the raw NVSM renders
    use_scs: bool = True  # False = "w/o SCS": delta = 0
    use_vcs: bool = True  # False = "w/o VCS": beta = 0
    use_gaussian_map: bool = True  # build the 3DGS map (MGM, Eq. 2-5); False: occupancy and value maps only
    # the goal's class: "episode" the category the caller passes to reset (the episode's); "detected" SOIM's
    # detector finds it in I^g, as Mod-IIN and the paper do (IIN gives the agent only the goal image); the
    # splatsearch preset detects it
    goal_class: str = "episode"
    # ours: how near the image centre a detection must sit to name the goal's class (goal_class_of's sigma, over
    # the half diagonal). Chosen on tune, val homes 0:50 (docs/perception.md, `perception goal-class`): 0.15 names
    # the wrong class for 9 of 100 val_hard and 0 of 50 val goal images, against 11 and 7 at 0.5 (a monitor lost to
    # its table)
    goal_class_sigma: float = 0.15
    look_around: bool = True  # turn once around at the start (VLFM does the same): 360 / turn_deg - 1 turns
    tau_succ: float = 1.0  # paper: stop within 1 m of the matched centroid
    frontier_min_cells: int = 8  # ours: frontiers of fewer cells are ignored
    frontier_reached_m: float = 0.5  # a frontier this close is reached and set aside
    # ours: keep going to the last frontier chosen while the robot turns in place towards it (up to a full
    # turn), or while its Eq. 9 utility has fallen by no more than keep_frontier_drop since the last step
    # (VLFM's itm_policy rule and its 0.01, not tuned here); False re-picks the argmax of Eq. 9 at every step,
    # as the paper reads (each frame writes its score over its field of view, so the frontier the robot turns to
    # loses value as it comes into view, and re-picking flips the choice: left, right, left)
    keep_frontier: bool = True
    keep_frontier_drop: float = 0.01  # the utility drop that ends keep_frontier (VLFM's 0.01)
    verify_distance: float = 1.2  # ours: once explored, unmatched candidates are looked at from this close
    # IEVE's verification (Lei et al. 2024), a rule standing in for its learned switch policy: a candidate whose
    # s_max reaches approach_min but not tau_m is approached (verify_distance, facing it) and matched again
    # before the search goes on; 0 = off
    approach_min: int = 0
    # GaussNav (Lei et al.): explore the whole home first (nearest frontiers, no recognition), then render NVSM's
    # views of every goal-class instance of D_O from the 3DGS map, score them with FEM and go to the best match
    explore_first: bool = False
    explore_max_steps: int = 0  # explore_first: localise after this many steps if frontiers are still left; 0 = never
    map_every: int = 1  # update the 3DGS map every N steps
    # what NVSM renders: "map" the 3DGS map (paper); ours: "reprojection" the object's RGB-D keyframes
    # warped into the cameras, "hybrid" reprojection with the map filling its holes; "simulator": the
    # oracle_nvsm diagnostic
    nvsm_views: str = "map"
    # ours: FEM also scores the robot's frame at every sighting of a candidate, beside the NVSM views it
    # scores when NVSM is due (the paper matches NVSM's views, view 0 among them, only then)
    score_frames: bool = False
    reprojection: ReprojectionConfig = field(default_factory=ReprojectionConfig)
    backends: BackendsConfig = field(default_factory=BackendsConfig)
    gaussians: MapConfig = field(default_factory=MapConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    value_map: ValueMapConfig = field(default_factory=ValueMapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    utility: UtilityWeights = field(default_factory=UtilityWeights)
    soim: SOIMConfig = field(default_factory=SOIMConfig)
    nvsm: NVSMConfig = field(default_factory=NVSMConfig)
    fem: FEMConfig = field(default_factory=FEMConfig)
    vcicn: VCICNRunConfig = field(default_factory=VCICNRunConfig)

    def effective_weights(self) -> UtilityWeights:
        w = self.utility
        return UtilityWeights(w.alpha, w.beta if self.use_vcs else 0.0, w.delta if self.use_scs else 0.0, w.C,
                              w.min_object_distance)


@dataclass
class FrontierChoice:
    """The frontier EP goes to (``point``, world x-z), its Eq. 9 utility at the last step, and where and
    at which step the robot was when it chose it."""

    point: np.ndarray
    utility: float
    xz: np.ndarray
    step: int


def goal_class_of(detections: list, shape: tuple[int, int], sigma: float) -> str | None:
    """The class of the detection with the largest mask area x exp(-r^2 / (2 sigma^2)), r its mask
    centroid's distance from the image centre over the half diagonal (ours: "the largest instance near
    the centre"); None without detections."""
    h, w = shape
    best, best_score = None, 0.0
    for d in detections:
        ys, xs = np.nonzero(d.mask)
        if len(ys) == 0:
            continue
        r = np.hypot(ys.mean() - (h - 1) / 2, xs.mean() - (w - 1) / 2) / (0.5 * np.hypot(h, w))
        score = len(ys) * np.exp(-r * r / (2 * sigma * sigma))
        if score > best_score:
            best, best_score = d.category, score
    return best


@dataclass
class Recognition:
    """One FEM decision about an object, and how its views were made."""

    entry: int
    s_max: int
    match: bool
    source: str  # "vcicn", "nvsm" (raw renders), "frame" (robot view), "fallback:<why>"
    step: int


NVSM_VIEWS = ("map", "reprojection", "hybrid", "simulator")


class SplatSearchAgent:
    name = "splatsearch"
    MOVED_M = 0.05  # the robot has moved when its x-z changed by more than this (a step is 0.25 m)

    def __init__(self, cfg: AgentConfig, backends: Backends | None = None, pipeline=None, view_source=None,
                 body: RobotBody | None = None):
        """``view_source``: what NVSM renders instead of the 3DGS map (``perception.oracle.OracleViews``
        for the ``nvsm_views="simulator"`` diagnostic); None renders the map. ``body``: the robot's camera
        height and turn action, ``RobotBody.of(sim)`` (default: the default simulator's)."""
        if cfg.recognition not in ("nvsm", "frame"):
            raise ValueError(f"recognition must be 'nvsm' or 'frame', got {cfg.recognition!r}")
        if cfg.nvsm_views not in NVSM_VIEWS:
            raise ValueError(f"nvsm_views must be one of {NVSM_VIEWS}, got {cfg.nvsm_views!r}")
        if cfg.goal_class not in ("detected", "episode"):
            raise ValueError(f"goal_class must be 'detected' or 'episode', got {cfg.goal_class!r}")
        if cfg.explore_first and not (cfg.recognition == "nvsm" and cfg.use_nvsm and cfg.use_gaussian_map):
            raise ValueError("explore_first renders the 3DGS map's views of D_O: set recognition=nvsm, use_nvsm=true "
                             "and use_gaussian_map=true")
        if cfg.nvsm_views == "hybrid" and self.uses_nvsm(cfg) and not cfg.use_gaussian_map:
            raise ValueError("nvsm_views='hybrid' fills holes from the 3DGS map: set use_gaussian_map=true")
        if (cfg.nvsm_views == "simulator") != (view_source is not None):
            raise ValueError(f"nvsm_views={cfg.nvsm_views!r} needs view_source "
                             f"{'= OracleViews(sim)' if cfg.nvsm_views == 'simulator' else 'None'}")
        self.cfg, self.view_source, self.body = cfg, view_source, body or RobotBody()
        self.backends = backends or make_backends(cfg.backends)
        self.pipeline = pipeline if cfg.use_vcicn else None
        self.on_nvsm: list[Callable[[ObjectEntry, NovelViews, Observation], None]] = []
        self.on_sighting: list[Callable[[ObjectEntry, np.ndarray, Observation], None]] = []  # entry, mask, frame
        self.on_completion: list[Callable[[ObjectEntry, NovelViews, np.ndarray, str], None]] = []  # VCICN's fills
        self._pool = ThreadPoolExecutor(max_workers=1) if self.pipeline is not None else None

    @property
    def initial_turns(self) -> int:
        """TURN_LEFTs that look once around at the start (``look_around``): a full circle of headings."""
        return self.full_turn - 1 if self.cfg.look_around else 0

    @property
    def full_turn(self) -> int:
        """Turns that bring the robot back to its heading."""
        return round(360.0 / self.body.turn_deg)

    @staticmethod
    def uses_nvsm(cfg: AgentConfig) -> bool:
        """Does recognition go through NVSM's views (not the robot's frame alone)?"""
        return cfg.recognition == "nvsm" and cfg.use_nvsm

    # ---- episode life cycle ------------------------------------------------------------------
    def reset(self, goal_image: np.ndarray | None, category: str | None, goal_observation: Observation | None = None):
        """A new episode: the goal image I^g and its class (IIN's task input). ``goal_image`` None
        means explore only (the harvester's mode), looking for every goal class. ``goal_observation``:
        the goal camera's observation, for SOIM's detector to find the goal object in I^g when
        ``fem.on_object`` or ``fem.appearance_min`` (the oracle detector reads its ground truth, as it
        does for frames)."""
        cfg = self.cfg
        if goal_image is not None and cfg.goal_class == "detected":
            category = self._goal_class(goal_image, goal_observation)
        self.goal_image, self.category = goal_image, category
        self.classes = [category] if category else list(GOAL_CLASSES)
        self.occupancy = self.value_map = self.planner = None  # built around the first observation
        self.floor_y: float | None = None  # world height of the floor under the robot, set by each act
        self.gmap = OnlineGaussianMap(cfg.gaussians) if cfg.use_gaussian_map else None
        self.db = ObjectDatabase(cfg.soim)
        self.keyframes = KeyframeStore(cfg.reprojection) if cfg.nvsm_views in ("reprojection", "hybrid") else None
        needs_goal_mask = cfg.fem.on_object or cfg.fem.appearance_min > 0
        self.goal_mask = self._goal_mask(goal_observation) if goal_image is not None and needs_goal_mask else None
        self.goal_features = (goal_features(goal_image, self.backends.matcher,
                                            self.goal_mask if cfg.fem.on_object else None)
                              if goal_image is not None else None)
        self.goal_appearance = (object_appearance(goal_image, self.goal_mask)
                                if goal_image is not None and cfg.fem.appearance_min > 0 else None)
        self.goal_embedding = (encode_goal(self.backends.encoder, goal_image[None])[0]
                               if goal_image is not None and cfg.use_scs else None)
        self.scores: dict[int, int] = {}
        self.recognitions: list[Recognition] = []
        self.pending: list[tuple[int, Future]] = []
        self.matched: ObjectEntry | None = None
        self.visited_frontiers: list[np.ndarray] = []  # reached: set aside for the episode
        self.frontiers_left = 0  # frontiers the last choice saw (none left: the home is explored)
        self.last_frontier: FrontierChoice | None = None
        self.verified: set[int] = set()
        self.ambiguous: set[int] = set()  # approach_min <= s_max < tau_m, to approach (IEVE)
        self.approached: set[int] = set()
        self.explored_at: int | None = None  # explore_first: the step at which no frontier was left
        self.steps, self.last_action, self.last_position = 0, None, None
        self.step_phases: list[str] = []  # what each step was for (nav_metrics.STEP_PHASES)
        self.phase = "l"
        self.module_seconds: dict[str, float] = defaultdict(float)
        self.step_seconds: list[float] = []
        self.step_module_seconds: dict[str, list[float]] = defaultdict(list)
        self.stop_reason: str | None = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)

    # ---- one timestep --------------------------------------------------------------------------
    def act(self, obs: Observation) -> Action:
        t0, before = time.perf_counter(), dict(self.module_seconds)
        self.steps += 1
        pose = obs.pose_c2w
        self.floor_y = float(pose[1, 3]) - self.body.camera_height_m  # the floor under the robot, from its camera
        xz, yaw = pose[:3, 3][[0, 2]], geometry.yaw_from_pose(pose)
        if self.occupancy is None:  # maps are centred on where the robot starts
            self.occupancy = OccupancyMap(self.cfg.occupancy, xz)
            self.value_map = ValueMap(self.occupancy.grid, self.cfg.value_map)
            self.planner = FMMPlanner(self.occupancy.grid, self.cfg.planner, self.body.turn_deg)
        if self.last_action == Action.MOVE_FORWARD and self.last_position is not None and \
                np.linalg.norm(xz - self.last_position) < self.cfg.planner.collision_step_m:
            self.planner.mark_collision(xz, yaw)
        self._mgm(obs)
        entries = self._soim(obs)
        self._recognise(obs, entries)
        with self._timer("ep"):
            action = self._ep(xz, yaw)
        self.step_phases.append("s" if action == Action.STOP else self.phase)
        self.last_action, self.last_position = action, xz
        # the main loop's own time (MGM + SOIM + NVSM + FEM + EP), VCICN excluded
        spent = {k: v - before.get(k, 0.0) for k, v in self.module_seconds.items()}
        self.step_seconds.append(time.perf_counter() - t0 - spent.get("vcicn", 0.0))
        for k, v in spent.items():
            self.step_module_seconds[k].append(v)
        return action

    @contextlib.contextmanager
    def _timer(self, name: str):
        t = time.perf_counter()
        yield
        self.module_seconds[name] += time.perf_counter() - t

    # ---- MGM ----------------------------------------------------------------------------------
    def _mgm(self, obs: Observation) -> None:
        with self._timer("mgm_occupancy"):
            self.occupancy.update(obs.depth, obs.K, obs.pose_c2w, self.floor_y)
        if self.gmap is not None and (self.steps - 1) % self.cfg.map_every == 0:
            with self._timer("mgm_gaussians"):
                self.gmap.update(obs.rgb, obs.depth, obs.K, obs.pose_c2w)
        if self.goal_embedding is not None:
            with self._timer("mgm_value_map"):
                v = float(self.backends.encoder.encode(obs.rgb[None])[0] @ self.goal_embedding)
                hfov = geometry.hfov_from_intrinsics(obs.K, obs.rgb.shape[1])
                f = obs.pose_c2w[:3, 2][[0, 2]]
                self.value_map.update(v, self.occupancy.last_fov, self.occupancy.free, obs.pose_c2w[:3, 3][[0, 2]],
                                      f, hfov)

    # ---- SOIM ---------------------------------------------------------------------------------
    def _soim(self, obs: Observation) -> list[tuple[ObjectEntry, bool]]:
        """Entries seen in this frame, with whether NVSM is due for them and their mask in the frame."""
        with self._timer("soim"):
            dets = self.backends.detector.detect(obs, self.classes)
            if not dets:
                return []
            dets = self.backends.segmenter.segment(obs, dets)
            sightings = self.db.observe(obs.rgb, obs.depth, obs.K, obs.pose_c2w, dets, self.gmap, self.floor_y)
            sightings = [s for s in sightings if s.entry is not None]
            if self.keyframes is not None:
                self.keyframes.add(obs.rgb, obs.depth, obs.K, obs.pose_c2w,
                                   [(s.entry.index, s.entry.centroid) for s in sightings])
        for hook in self.on_sighting:
            for sg in sightings:
                hook(sg.entry, dets[sg.detection].mask, obs)
        return [(s.entry, s.nvsm_due, dets[s.detection].mask) for s in sightings]

    def _goal_class(self, goal_image: np.ndarray, goal_obs: Observation | None) -> str | None:
        """The class of I^g's goal object: SOIM's detections of the goal classes in it, the largest after
        weighting each by how near its centroid is to the image centre (:func:`goal_class_of`); None when
        nothing is detected (the agent then looks for every goal class)."""
        if goal_obs is None:  # the goal image alone (IIN gives no depth with it)
            h, w = goal_image.shape[:2]
            goal_obs = Observation(goal_image, np.zeros((h, w), np.float32), np.eye(4), np.eye(3), 0, False)
        dets = self.backends.detector.detect(goal_obs, list(GOAL_CLASSES))
        return goal_class_of(self.backends.segmenter.segment(goal_obs, dets) if dets else [], goal_image.shape[:2],
                             self.cfg.goal_class_sigma)

    def _goal_mask(self, goal_obs: Observation | None) -> np.ndarray | None:
        """The goal object's mask in I^g: SOIM's detector and segmenter on the goal camera, the largest
        detection of the goal's class, dilated; None when nothing is found (FEM then uses all of I^g)."""
        if goal_obs is None or self.category is None:
            return None
        dets = self.backends.detector.detect(goal_obs, [self.category])
        dets = self.backends.segmenter.segment(goal_obs, dets) if dets else []
        if not dets:
            return None
        return dilate_mask(max(dets, key=lambda d: int(d.mask.sum())).mask, self.cfg.fem.goal_mask_dilate_px)

    def _nvsm_source(self, entry: ObjectEntry):
        """What NVSM renders for ``entry`` (``nvsm_views``); None when there is nothing to render."""
        if self.view_source is not None:
            return self.view_source
        if self.cfg.nvsm_views == "map":
            return self.gmap
        views = self.keyframes.views(entry.index, entry.centroid)
        if self.cfg.nvsm_views == "hybrid":
            return HybridViews(views, self.gmap, self.cfg.nvsm.opacity_threshold)
        return views

    # ---- NVSM + VCICN + FEM ------------------------------------------------------------------------
    def _recognise(self, obs: Observation, entries: list[tuple[ObjectEntry, bool, np.ndarray]]) -> None:
        self._collect(block=False)
        if self.cfg.explore_first:  # recognition waits for the whole home's map (_localise_in_map)
            return
        frames_only = self.cfg.recognition == "frame" or not self.cfg.use_nvsm or \
            (self.cfg.nvsm_views == "map" and self.gmap is None)
        for entry, due, mask in entries:
            if self.matched is not None:
                break
            if (frames_only or self.cfg.score_frames) and self.goal_image is not None:
                self._score_frame(entry, obs, mask, "frame")
            if frames_only or not due or self.matched is not None:
                continue
            try:
                with self._timer("nvsm"):
                    views = synthesize_views(entry, self._nvsm_source(entry), self.backends.matcher, self.cfg.nvsm,
                                             lambda pose: self._camera_free(pose, entry),  # noqa: B023 (called here)
                                             floor_y=self.floor_y)
            except ValueError as e:  # the paper's fallback: match the robot's own view
                if self.goal_image is not None:
                    self._score_frame(entry, obs, mask, f"fallback:nvsm:{e}")
                continue
            for hook in self.on_nvsm:
                hook(entry, views, obs)
            if self.goal_image is None:
                continue
            if self.pipeline is None:
                self._score(entry, *self.fem_views(views, views.images), "nvsm")
            elif self._pool is not None and self.cfg.vcicn.asynchronous:
                self.pending.append((entry.index, views, self._pool.submit(self.complete_views, entry, views)))
            else:
                self._finish(entry.index, views, *self.complete_views(entry, views))
        self._collect(block=not self.cfg.vcicn.asynchronous)

    def episode_report(self) -> EpisodeReport:
        n = len(self.step_seconds)  # a module first timed at step k spent nothing in the steps before
        per_step = {k: [0.0] * (n - len(v)) + v for k, v in self.step_module_seconds.items()}
        return EpisodeReport(dict(self.module_seconds), list(self.step_seconds), per_step, self.stop_reason,
                             self.recognitions, self.map_snapshot(), self.matched, self.category,
                             "".join(self.step_phases))

    def map_snapshot(self, stride: int = 4) -> dict:
        """The agent's map at the end of an episode, compact, for pictures: frontiers, the objects of
        D_O with their s_max, and the value map (every ``stride``-th cell of its mapped box)."""
        if self.occupancy is None:
            return {}
        g = self.occupancy.grid
        frontiers = detect_frontiers(self.occupancy.free, self.occupancy.explored, self.cfg.frontier_min_cells)
        out = {"frontiers": g.to_world(np.array([f.cell for f in frontiers]).reshape(-1, 2)).round(2).tolist(),
               "objects": [[round(float(e.centroid[0]), 2), round(float(e.centroid[2]), 2), e.category,
                            int(self.scores.get(e.index, 0))] for e in self.db.entries]}
        rows, cols = np.nonzero(self.value_map.confidence > 0)
        if len(rows):
            r0, c0 = rows.min(), cols.min()
            v = self.value_map.value[r0:rows.max() + 1:stride, c0:cols.max() + 1:stride]
            m = self.value_map.confidence[r0:rows.max() + 1:stride, c0:cols.max() + 1:stride] > 0
            out["value_map"] = {"origin": g.to_world(np.array([r0, c0])).tolist(), "step_m": stride * g.resolution,
                                "values": np.where(m, v, np.nan).round(3).tolist()}
        return out

    def _camera_free(self, pose: np.ndarray, entry: ObjectEntry) -> bool:
        return camera_in_free_space(self.occupancy, pose, entry.points, self.cfg.nvsm.wall_clearance_m,
                                    self.cfg.nvsm.object_margin_m)

    def complete_views(self, entry: ObjectEntry, views: NovelViews) -> tuple[np.ndarray, str, float]:
        """VCICN on one object's views (worker thread); returns the views FEM should score."""
        import torch

        t = time.perf_counter()
        try:
            out = self.pipeline(views.images[None], views.masks[None], prompt_for(entry.category),
                                num_inference_steps=self.cfg.vcicn.num_inference_steps,
                                guidance_scale=self.cfg.vcicn.guidance_scale,
                                generator=torch.Generator().manual_seed(self.cfg.vcicn.seed))
            return out.images[0], "vcicn", time.perf_counter() - t
        except Exception as e:  # noqa: BLE001 - the paper's fallback: the robot's own view
            return views.images[:1], f"fallback:vcicn:{type(e).__name__}: {e}", time.perf_counter() - t

    def _finish(self, index: int, views: NovelViews, images: np.ndarray, source: str, seconds: float) -> None:
        self.module_seconds["vcicn"] += seconds
        for hook in self.on_completion:
            hook(self.db.entries[index], views, images, source)
        self._score(self.db.entries[index], *self.fem_views(views, images), source)

    def fem_views(self, views: NovelViews, images: np.ndarray) -> tuple[list, list]:
        """What FEM scores for one NVSM call: ``images`` (its renders, or VCICN's completions; the first
        ``len(images)`` views) with each view's object mask. View 0 is the whole robot frame, its SOIM mask
        grown as frames' are (``fem.view0="frame"``, the paper's I_0), or NVSM's square crop ("crop")."""
        images, masks = list(images), list(views.object_masks[:len(images)])
        if self.cfg.fem.view0 == "frame":
            ref = views.reference
            images[0], masks[0] = ref.rgb, dilate_mask(ref.mask, self.cfg.nvsm.object_mask_dilate_px)
        elif self.cfg.fem.view0 != "crop":
            raise ValueError(f"fem.view0 must be 'frame' or 'crop', got {self.cfg.fem.view0!r}")
        return images, masks

    def _collect(self, block: bool) -> None:
        still = []
        for index, views, fut in self.pending:
            if block or fut.done():
                self._finish(index, views, *fut.result())
            else:
                still.append((index, views, fut))
        self.pending = still

    def _score_frame(self, entry: ObjectEntry, obs: Observation, mask: np.ndarray, source: str) -> None:
        """FEM on the robot's frame, the object's SOIM mask grown as NVSM's projected masks are, so that
        the appearance gate reads frames and NVSM views alike."""
        self._score(entry, obs.rgb[None], dilate_mask(mask, self.cfg.nvsm.object_mask_dilate_px)[None], source)

    def _score(self, entry: ObjectEntry, images, masks, source: str) -> None:
        """FEM on ``images`` (N images (H, W, 3)); ``masks`` (N (H, W)) where they show the object (for
        ``fem.on_object`` and the appearance gate)."""
        with self._timer("fem"):
            s = object_score(self.goal_image, images, self.backends.matcher, self.cfg.fem, masks,
                             self.goal_features, self.goal_appearance)
        self.scores[entry.index] = max(self.scores.get(entry.index, 0), s.s_max)
        self.recognitions.append(Recognition(entry.index, s.s_max, s.match, source, self.steps))
        if s.match and self.matched is None:
            self.matched = entry
        elif (not s.match and self.cfg.approach_min and s.s_max >= self.cfg.approach_min
              and entry.index not in self.approached):
            self.ambiguous.add(entry.index)

    def _localise_in_map(self) -> None:
        """GaussNav's goal localisation, once the home is explored: NVSM's views of every object of D_O rendered
        from the 3DGS map, FEM's s_max for each; the best, if it reaches tau_m, is the match."""
        self.explored_at = self.steps
        for entry in self.db.entries:
            try:
                with self._timer("nvsm"):
                    views = synthesize_views(entry, self._nvsm_source(entry), self.backends.matcher, self.cfg.nvsm,
                                             lambda pose: self._camera_free(pose, entry),  # noqa: B023 (called here)
                                             floor_y=self.floor_y)
            except ValueError:
                continue
            self._score(entry, *self.fem_views(views, views.images), "nvsm")
        matched = [e for e in self.db.entries if self.scores.get(e.index, 0) >= self.cfg.fem.tau_m]
        self.matched = max(matched, key=lambda e: self.scores[e.index]) if matched else None

    # ---- EP -------------------------------------------------------------------------------------
    def _ep(self, xz: np.ndarray, yaw: float) -> Action:
        """EP's action (Eq. 9-10), and in ``phase`` what it is for (:data:`~splatsearch.nav_metrics.STEP_PHASES`)."""
        if self.steps <= self.initial_turns:
            self.phase = "l"
            return Action.TURN_LEFT
        occ = self.occupancy
        if self.matched is not None:
            self.phase = "g"
            goal = self._stop_cells(self.matched, xz)  # within a cell is there: a blocked step may not get closer
            action, _ = self.planner.act(occ.occupied, xz, yaw, goal, stop_distance=occ.grid.resolution)
            if action is None:
                self.stop_reason = "matched"
                return Action.STOP
            return action
        if self.cfg.explore_first and self.explored_at is None and 0 < self.cfg.explore_max_steps <= self.steps:
            return self._after_exploration(xz, yaw, "exploration budget spent")
        if self.ambiguous:  # IEVE: get closer to confirm, best candidate first
            self.phase = "a"
            entry = max((self.db.entries[i] for i in self.ambiguous), key=lambda e: self.scores.get(e.index, 0))
            action = self._approach(entry, xz, yaw)
            if action is not None:
                return action
            self.ambiguous.discard(entry.index)  # facing it from verify_distance: this frame's sighting rescored it
            self.approached.add(entry.index)
        unreachable: list[np.ndarray] = []
        self.phase = "f"
        for _ in range(8):  # choose a frontier; set it aside for good once reached, for this step if unreachable
            target = self._best_frontier(xz, unreachable)
            if target is None and self.cfg.explore_first:
                return self._after_exploration(xz, yaw, "explored")
            if target is None:
                return self._verify_candidates(xz, yaw)
            action, dist = self.planner.act(occ.occupied, xz, yaw, occ.grid.to_cells(target[None]),
                                            stop_distance=self.cfg.frontier_reached_m)
            if action is not None:
                return action
            (self.visited_frontiers if math.isfinite(dist) else unreachable).append(target)
        if self.cfg.explore_first:
            return self._after_exploration(xz, yaw, "no reachable frontier")
        self.stop_reason = "no reachable frontier"
        return Action.STOP

    def _after_exploration(self, xz: np.ndarray, yaw: float, why: str) -> Action:
        """``explore_first``: the home is explored (``why``): localise the goal in the map once and go to it,
        else stop."""
        if self.explored_at is None and self.goal_image is not None:
            self._localise_in_map()
            if self.matched is not None:
                return self._ep(xz, yaw)
        self.stop_reason = why
        return Action.STOP

    def _verify_candidates(self, xz: np.ndarray, yaw: float) -> Action:
        """No frontier left to go to, and no match: visit the unverified candidates of the goal's class,
        best score first, and face each from ``verify_distance`` so SOIM and FEM see it up close. Then stop:
        "explored" when no frontier is left, "frontiers unreachable" when some are, out of the planner's reach."""
        todo = [e for e in self.db.entries if e.index not in self.verified] if self.goal_image is not None else []
        if not todo:
            self.stop_reason = "frontiers unreachable" if self.frontiers_left else "explored"
            return Action.STOP
        entry = max(todo, key=lambda e: self.scores.get(e.index, 0))
        self.phase = "v"
        action = self._approach(entry, xz, yaw)
        if action is not None:
            return action
        self.verified.add(entry.index)  # facing it now: this frame's sighting rescored it
        return Action.TURN_LEFT

    def _approach(self, entry: ObjectEntry, xz: np.ndarray, yaw: float) -> Action | None:
        """The action that takes the robot within ``verify_distance`` of ``entry`` and turns it to face it; None
        once it does (or the planner reaches no closer cell and it faces it)."""
        goal = self._disk_cells(entry.centroid[[0, 2]], self.cfg.verify_distance)
        action, _ = self.planner.act(self.occupancy.occupied, xz, yaw, goal, stop_distance=0.0)
        if action is not None:
            return action
        diff = geometry.wrap_angle(yaw_towards(entry.centroid[[0, 2]] - xz) - yaw)
        if abs(diff) > math.radians(self.body.turn_deg) / 2:
            return Action.TURN_LEFT if diff > 0 else Action.TURN_RIGHT
        return None

    def _away_from(self, pts: np.ndarray, cells: np.ndarray, aside) -> tuple[np.ndarray, np.ndarray]:
        """The frontiers (world points, cells) farther than ``frontier_reached_m`` from every point of ``aside``."""
        if not len(aside) or not len(pts):
            return pts, cells
        far = np.linalg.norm(pts[:, None] - np.array(aside)[None], axis=2).min(axis=1) > self.cfg.frontier_reached_m
        return pts[far], cells[far]

    def _frontier_distances(self, cells: np.ndarray, xz: np.ndarray) -> np.ndarray:
        """Geodesic distance (m) from the robot to each frontier cell as the planner plans (inf where out of
        reach): with the full obstacle dilation, else the thinner one (``FMMPlanner.act``'s fallback). When
        neither reaches a frontier, the cells that blocked steps marked (``FMMPlanner.mark_collision``) are
        forgotten once and the distances taken again: in a tight spot they can seal the way out."""
        occ = self.occupancy
        here = tuple(int(v) for v in occ.grid.to_cells(xz))
        for forget in (False, True):
            if forget:
                if not self.planner.collision.any():
                    break
                self.planner.forget_collisions()
            for scale in self.planner.DILATION_SCALES:
                trav = self.planner.traversible(occ.occupied, here, scale)
                dist = self.planner.distance_field(trav, np.array([here]))[cells[:, 0], cells[:, 1]]
                if np.isfinite(dist).any():
                    return dist
        return dist

    def _disk_cells(self, centre_xz: np.ndarray, radius: float) -> np.ndarray:
        g = self.occupancy.grid
        rad = int(radius / g.resolution)
        return np.argwhere(disk_mask(rad)) - rad + g.to_cells(centre_xz)

    def _stop_cells(self, entry: ObjectEntry, xz: np.ndarray) -> np.ndarray:
        """Where to STOP after a match: the known-free cells within ``tau_succ`` - 0.1 m of the object's
        points (x, z) that the planner reaches from here; if there are none, the reachable cell nearest
        the object, so the agent always stops. (Success is STOP within 0.1 m of a view point, and view
        points lie within ``tau_succ`` of the object's box: the margin keeps the stop inside that band.)
        A disk around the centroid alone can lie inside a large object, never reached."""
        occ, g = self.occupancy, self.occupancy.grid
        here = tuple(int(v) for v in g.to_cells(xz))
        cells = g.to_cells(np.asarray(entry.points)[:, [0, 2]])
        away = np.ones(occ.occupied.shape, np.uint8)
        away[tuple(cells[g.inside(cells)].T)] = 0
        dist = cv2.distanceTransform(away, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * g.resolution
        for scale in self.planner.DILATION_SCALES:  # as the planner plans
            trav = self.planner.traversible(occ.occupied, here, scale)
            reach = np.isfinite(self.planner.distance_field(trav, np.array([here]), here))
            target = reach & occ.free & (dist <= self.cfg.tau_succ - 0.1)
            if target.any():
                return np.argwhere(target)
        return np.argwhere(reach & (dist == dist[reach].min()))[:1]

    def _best_frontier(self, xz: np.ndarray, unreachable=()) -> np.ndarray | None:
        """The frontier of highest utility (Eq. 9) that the planner reaches, or None; frontiers near a
        reached one (``visited_frontiers``) or near one of ``unreachable`` (this step's) are left out."""
        occ = self.occupancy
        frontiers = detect_frontiers(occ.free, occ.explored, self.cfg.frontier_min_cells)
        cells = np.array([f.cell for f in frontiers]).reshape(-1, 2)
        pts = occ.grid.to_world(cells) if len(cells) else np.zeros((0, 2))
        pts, cells = self._away_from(pts, cells, self.visited_frontiers)
        self.frontiers_left = len(pts)
        pts, cells = self._away_from(pts, cells, unreachable)
        if len(pts) == 0:
            return None
        dist = self._frontier_distances(cells, xz)
        w = self.cfg.effective_weights()
        ids = [i for i in self.scores]
        cents = np.array([self.db.entries[i].centroid[[0, 2]] for i in ids]).reshape(-1, 2)
        E = object_score_term(pts, cents, np.array([self.scores[i] for i in ids], float), self.cfg.fem.tau_m, w)
        V = np.array([self.value_map.frontier_value(tuple(c)) for c in cells]) if w.delta else np.zeros(len(pts))
        u = frontier_utilities(dist, E, V, w)
        if not np.isfinite(u).any():
            return None
        i = self._kept_frontier(pts, u, xz)
        if i is None:
            i = int(np.argmax(u))
            self.last_frontier = FrontierChoice(pts[i], float(u[i]), np.array(xz, float), self.steps)
        else:
            self.last_frontier.point, self.last_frontier.utility = pts[i], float(u[i])
        return pts[i]

    def _kept_frontier(self, pts: np.ndarray, u: np.ndarray, xz: np.ndarray) -> int | None:
        """The index in ``pts`` of the last frontier chosen (the nearest within ``frontier_reached_m``: frontiers
        are detected anew each step) if the robot has only turned since choosing it, for at most a full turn,
        or if its utility ``u`` has fallen by no more than ``keep_frontier_drop`` since the last step; else None,
        and Eq. 9's argmax decides."""
        last = self.last_frontier
        if not self.cfg.keep_frontier or last is None:
            return None
        d = np.linalg.norm(pts - last.point, axis=1)
        i = int(np.argmin(d))
        if d[i] > self.cfg.frontier_reached_m or not np.isfinite(u[i]):
            return None
        turning = (np.linalg.norm(np.asarray(xz) - last.xz) < self.MOVED_M
                   and self.steps - last.step <= self.full_turn)
        return i if turning or u[i] + self.cfg.keep_frontier_drop >= last.utility else None
