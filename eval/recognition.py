"""``splatsearch perception recognition``: the recognition lab, where every NVSM view source and
FEM matcher is judged at one fixed exploration per home.

1. **explore** (cached per home): the SplatSearch agent explores explore-only (no goal, every goal class)
   from a seeded start for ``--steps`` steps. The cache keeps D_O, the 3DGS map, the occupancy map, the
   objects' RGB-D keyframes, up to ``FRAMES_PER_OBJECT`` of the robot's frames of each object with its
   mask, and the home's val_hard goal images with the goal object's mask (ground truth of the goal
   camera, as the oracle detector would give). ``--perception learned`` explores with the default agent's
   learned SOIM and takes the goal masks from its detections instead (cached apart).
2. **views** (cached per home and camera setting): for each object, NVSM's cameras are chosen once
   (geometry only: free space and line of sight in the occupancy map, no matcher), then rendered by every
   source: ``map`` (the paper's 3DGS map), ``reprojection`` and ``hybrid`` (ours,
   :mod:`splatsearch.reprojection`), and ``simulator`` (perfect views at the same cameras, a bound).
   ``frames`` are the robot's own frames of the object.
   With ``--vcicn CHECKPOINT``, VCICN completes each object's ``map`` and ``hybrid`` views as the agent
   calls it (view 0 the NVSM crop, the missing pixels masked), as two more sources ``map+vcicn`` and
   ``hybrid+vcicn`` (cached per checkpoint): the paper's path, inpainting map renders to make them matchable.
3. **score** (seconds to minutes): for every goal image whose instance was mapped, each matcher's s_max
   of every same-class object. Reported per source and matcher: the share of goals ranked first among
   their same-class rivals (goals with at least one rival), the true-positive rate (goal s_max >= tau_m)
   and the false-positive rate (some rival >= tau_m); and per render source, PSNR and SSIM against the
   simulator on the observed pixels at the NVSM cameras.

Objects are tied to simulator instances by nearest centroid (metrics may read ground truth; the agent
does not).
"""

from __future__ import annotations

import argparse
import math
import pickle
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from splatsearch.errors import UserError
from splatsearch.task import nearest_instance

SOURCES = ("frames", "map", "reprojection", "hybrid", "simulator")
#: A bound of any NVSM: each candidate seen, besides view 0, from one perfect view at the goal camera's own pose
#: relative to the goal instance's D_O entry (``--sources goal_camera``; per goal, so not among SOURCES' renders)
GOAL_CAMERA = "goal_camera"
INPAINTED = ("map", "hybrid")  # the render sources ``--vcicn`` completes, each as a source "<name>+vcicn"
VIEW_KEYS = ("poses", "radius", "occluded")  # the entries of an object's views that are not a source

@dataclass(frozen=True)
class Variant:
    """A FEM matcher variant: SiftMatcher options, whether only keypoints on the object count
    (``fem.on_object``), and the appearance gate (``fem.appearance_min``, 0 = off; ``fem.appearance_view0``)."""

    sift: dict
    on_object: bool = False
    appearance_min: float = 0.0
    appearance_view0: bool = False

    def fem(self, nvsm_call: bool = True):
        """Its FEMConfig; a robot frame is scored alone (``nvsm_call=False``), so it has no view 0."""
        from splatsearch.fem import FEMConfig

        return FEMConfig(on_object=self.on_object, appearance_min=self.appearance_min,
                         appearance_view0=self.appearance_view0 and nvsm_call)


MATCHERS = {"sift": Variant({}), "rootsift": Variant({"root": True}), "asift": Variant({"affine_goal": True}),
            "sift_obj": Variant({}, True), "asift_obj": Variant({"affine_goal": True}, True),
            "asift_ransac1": Variant({"affine_goal": True, "ransac_px": 1.0}),
            "asift_ransac1.5": Variant({"affine_goal": True, "ransac_px": 1.5}),
            "asift_ratio0.7": Variant({"affine_goal": True, "ratio": 0.7}),
            "asift_ransac1_obj": Variant({"affine_goal": True, "ransac_px": 1.0}, True),
            "sift_colour": Variant({}, appearance_min=0.9),
            "asift_colour": Variant({"affine_goal": True}, appearance_min=0.9),
            "asift_colour0.85": Variant({"affine_goal": True}, appearance_min=0.85),
            "asift_colour_v0": Variant({"affine_goal": True}, appearance_min=0.9, appearance_view0=True),
            "asift_colour0.85_v0": Variant({"affine_goal": True}, appearance_min=0.85, appearance_view0=True),
            "asift_colour0.95_v0": Variant({"affine_goal": True}, appearance_min=0.95, appearance_view0=True)}
FRAMES_PER_OBJECT = 12
CACHE_VERSION = 2


@dataclass
class LabObject:
    """One entry of D_O after exploration, with the robot's frames of it."""

    index: int
    category: str
    centroid: np.ndarray
    points: np.ndarray
    reference: object  # soim.ReferenceView
    frames: list  # [(rgb (H, W, 3), mask (H, W))]


@dataclass
class LabGoal:
    episode: str
    category: str
    center: np.ndarray  # the goal instance's box centre, world
    image: np.ndarray
    mask: np.ndarray | None  # the goal object in the image (dilated), None if not visible
    pitch_deg: float | None = None  # how far the goal camera looks below the horizon (caches before: None)
    pose_c2w: np.ndarray | None = None  # the goal camera, OpenCV camera-to-world (caches before: None)


def _atomic_pickle(obj, path: Path) -> None:
    from splatsearch.atomic import atomic_write

    atomic_write(path, lambda tmp: tmp.write_bytes(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)))


def _agent_config(overrides=(), perception: str = "oracle"):
    """The lab's agent: the splatsearch preset explore-only, with ``perception`` "oracle" (the simulator's
    masks) or "learned" (the default agent's SOIM)."""
    from splatsearch.agents import load_agent_config

    name = "splatsearch" if perception == "learned" else f"splatsearch@{perception}"
    return load_agent_config(name, ["use_vcicn=false", "use_scs=false", "use_vcs=false", "use_nvsm=false",
                                             "nvsm_views=hybrid", *overrides])


def explore_home(job) -> Path:
    """Step 1 for one home (a worker process); returns the cache file."""
    scene_id, cache, sim_cfg, steps, per_scene, seed, perception = job
    import cv2

    from splatsearch.agent import SplatSearchAgent
    from splatsearch.perception import make_backends
    from splatsearch.sim import RobotBody, make_simulator
    from splatsearch.sim.episode_generation import generate_scene_episodes

    path = Path(cache) / "explore" / f"{scene_id.replace('/', '_')}.pkl"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = _agent_config(perception=perception)
    sim = make_simulator(scene_id, replace(sim_cfg, max_steps=steps))
    agent = SplatSearchAgent(cfg, make_backends(cfg.backends, ground_truth=sim.ground_truth), body=RobotBody.of(sim))
    frames = defaultdict(list)
    agent.on_sighting.append(lambda e, m, o: frames[e.index].append((o.rgb, m)))
    rng = np.random.default_rng([seed, 7])
    obs = sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-math.pi, math.pi)))
    agent.reset(None, None)
    while not sim.episode_over:
        obs = sim.step(agent.act(obs))
    objects = []
    for e in agent.db.entries:
        f = frames[e.index]
        keep = np.unique(np.linspace(0, len(f) - 1, min(len(f), FRAMES_PER_OBJECT)).round().astype(int))
        objects.append(LabObject(e.index, e.category, e.centroid, e.points, e.reference, [f[i] for i in keep]))
    goals = []
    kernel = np.ones((2 * cfg.fem.goal_mask_dilate_px + 1,) * 2, np.uint8)
    for ep in generate_scene_episodes(scene_id, "val_hard", per_scene, seed):
        obj = sim.object(int(ep.goal_object_id))
        r = sim.render(*ep.image_goal.camera())
        m = r.instance == obj.object_id if perception == "oracle" else _detected_mask(agent, r.rgb, obj.category)
        pose = ep.image_goal.pose_c2w()
        forward = pose[:3, 2]  # the camera looks along its +z
        goals.append(LabGoal(f"{ep.scene_id}#{ep.episode_id}", obj.category, np.asarray(obj.center), r.rgb,
                             cv2.dilate(m.astype(np.uint8), kernel).astype(bool) if m.any() else None,
                             float(np.degrees(np.arcsin(np.clip(-forward[1], -1.0, 1.0)))), pose))
    agent.gmap.save(path.with_suffix(".map.pt"))
    _atomic_pickle({"version": CACHE_VERSION, "scene_id": scene_id, "objects": objects, "goals": goals,
                    "keyframes": agent.keyframes, "occupancy": agent.occupancy, "steps": steps}, path)
    agent.close()
    sim.close()
    return path


def _detected_mask(agent, rgb: np.ndarray, category: str) -> np.ndarray:
    """The goal object's mask in a goal image as the agent's (learned) SOIM finds it: its largest detection
    of ``category``, all False when there is none."""
    from splatsearch.task import Observation

    obs = Observation(rgb, np.zeros(rgb.shape[:2], np.float32), np.eye(4), np.eye(3), 0, False)
    dets = agent.backends.segmenter.segment(obs, agent.backends.detector.detect(obs, [category]))
    return max(dets, key=lambda d: int(d.mask.sum())).mask if dets else np.zeros(rgb.shape[:2], bool)


def render_home(job) -> Path:
    """Step 2 for one home: every object's NVSM cameras rendered by each of ``sources`` (and, with
    :data:`GOAL_CAMERA` among them, each goal's same-class candidates from the goal camera); returns the
    cache file. Without "map" or "hybrid" the 3DGS map renders nothing: the cameras do not depend on the
    source (no occlusion check), so the simulator's views stand at the same cameras."""
    explore_path, nvsm_overrides, tag, sources = job
    from splatsearch.gaussians.online_map import OnlineGaussianMap
    from splatsearch.nvsm import camera_in_free_space, object_masks, synthesize_views
    from splatsearch.perception.oracle import OracleViews
    from splatsearch.reprojection import HybridViews
    from splatsearch.sim import make_simulator
    from splatsearch.soim import ObjectEntry

    explore_path = Path(explore_path)
    path = explore_path.parent.parent / "views" / tag / explore_path.name
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    state = pickle.loads(explore_path.read_bytes())
    if state.get("version") != CACHE_VERSION:
        raise UserError(f"{explore_path} was cached by another version of the lab: "
                         f"delete {explore_path.parent.parent}")
    cfg = _agent_config([f"nvsm.{o}" for o in nvsm_overrides])
    nv_cfg = replace(cfg.nvsm, occlusion_check=False)
    gmap = OnlineGaussianMap.load(explore_path.with_suffix(".map.pt"))
    sim = make_simulator(state["scene_id"])
    oracle = OracleViews(sim)
    first = gmap if {"map", "hybrid"} & set(sources) else oracle
    views = {}
    for o in state["objects"]:
        entry = ObjectEntry(o.index, o.category, o.points, np.zeros(0, np.int64), o.centroid, True, [], o.reference)
        try:
            nv = synthesize_views(entry, first, None, nv_cfg, lambda p: camera_in_free_space(
                state["occupancy"], p, o.points, nv_cfg.wall_clearance_m, nv_cfg.object_margin_m),  # noqa: B023
                floor_y=float(o.reference.pose_c2w[1, 3]) - sim.camera.height_m)  # the floor, as the agent's
        except ValueError:
            continue  # no camera stays above the floor: the agent falls back to its frame too
        reproj = state["keyframes"].views(o.index, o.centroid)
        size, K, poses = nv_cfg.image_size, nv.Ks[1], nv.poses_c2w[1:]
        out = {"poses": nv.poses_c2w, "radius": nv.radius_m, "occluded": nv.occluded}
        renders = {"map": None, "reprojection": reproj, "hybrid": HybridViews(reproj, gmap, nv_cfg.opacity_threshold),
                   "simulator": oracle}
        for name, src in ((k, v) for k, v in renders.items() if k in sources):
            r = src.render_views(poses, K, size, size) if src is not None else None
            rgb = nv.images[1:] if r is None else r.rgb
            opacity = nv.opacity[1:] if r is None else r.opacity
            depth = r.depth if r is not None else gmap.render_views(poses, K, size, size).depth
            obj = object_masks(o.points, poses, K, size, depth, nv_cfg.object_mask_dilate_px)
            out[name] = (np.concatenate([nv.images[:1], rgb]), np.concatenate([nv.object_masks[:1], obj]),
                         np.concatenate([np.zeros((1, size, size), bool), opacity < nv_cfg.opacity_threshold]))
        views[o.index] = out
    if GOAL_CAMERA in sources:
        _goal_camera_views(state, views, oracle, nv_cfg)
    sim.close()
    _atomic_pickle(views, path)
    return path


def _goal_camera_views(state: dict, views: dict, oracle, nv_cfg) -> None:
    """Into ``views[o][GOAL_CAMERA][episode]``: per goal, each same-class candidate ``o`` rendered by the
    simulator from the goal camera moved by ``o``'s offset from the goal's D_O entry (so the true entry is
    seen from the goal camera itself), at NVSM's size and field of view; with the object's mask."""
    from splatsearch import geometry
    from splatsearch.nvsm import object_masks

    size = nv_cfg.image_size
    K = geometry.intrinsics_from_hfov(size, size, nv_cfg.hfov_deg)
    for goal in state["goals"]:
        true, same = _true_entry(goal, state["objects"])
        if true is None or goal.pose_c2w is None:
            continue
        for o in same:
            if o.index not in views:
                continue
            pose = np.array(goal.pose_c2w, np.float64)
            pose[:3, 3] += np.asarray(o.centroid) - np.asarray(true.centroid)
            r = oracle.render_views(pose[None], K, size, size)
            mask = object_masks(o.points, pose[None], K, size, r.depth, nv_cfg.object_mask_dilate_px)[0]
            views[o.index].setdefault(GOAL_CAMERA, {})[goal.episode] = (r.rgb[0], mask)


def checkpoint_tag(checkpoint: str) -> str:
    """``vcicn_`` and a digest of every file in a VCICN folder: its completions' cache key."""
    import hashlib

    h = hashlib.sha1()
    for f in sorted(p for p in Path(checkpoint).rglob("*") if p.is_file()):
        h.update(str(f.relative_to(checkpoint)).encode())
        h.update(f.read_bytes())
    return f"vcicn_{h.hexdigest()[:10]}"


def inpaint_home(job) -> Path:
    """Step 2, ``--vcicn``, for one home: VCICN's completion of each object's :data:`INPAINTED` views (their
    missing pixels; view 0, NVSM's crop, is known), with the agent's DDIM steps, guidance, seed and prompt
    (``SplatSearchAgent.complete_views``); writes the views with sources "<name>+vcicn" added and returns
    that cache file."""
    explore_path, views_path, checkpoint, tag = job
    import torch

    from splatsearch.task import prompt_for
    from splatsearch.vcicn.pipeline import VCICNPipeline

    views_path = Path(views_path)
    path = views_path.parent.parent / f"{views_path.parent.name}+{tag}" / views_path.name
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    category = {o.index: o.category for o in pickle.loads(Path(explore_path).read_bytes())["objects"]}
    views = pickle.loads(views_path.read_bytes())
    run = _agent_config().vcicn
    pipe = VCICNPipeline.from_pretrained(checkpoint)
    pipe.set_progress_bar_config(disable=True)
    for index, v in views.items():
        for source in INPAINTED:
            images, objects, missing = v[source]
            out = pipe(images[None], missing[None], prompt_for(category[index]),
                       num_inference_steps=run.num_inference_steps, guidance_scale=run.guidance_scale,
                       generator=torch.Generator().manual_seed(run.seed)).images[0]
            v[f"{source}+vcicn"] = (out, objects, missing)
    _atomic_pickle(views, path)
    return path


def sources_of(views: dict) -> tuple[str, ...]:
    """The sources a home's views can be scored under: the robot's frames, then each rendered source of any
    object (:data:`GOAL_CAMERA` views exist only for the goals' classes)."""
    rendered = dict.fromkeys(k for v in views.values() for k in v) if views else dict.fromkeys(SOURCES[1:])
    return ("frames", *(k for k in rendered if k not in VIEW_KEYS))


def _matcher(variant: str):
    from splatsearch.perception.sift import SiftMatcher

    return SiftMatcher(**MATCHERS[variant].sift)


def _true_entry(goal: LabGoal, objects: list[LabObject], max_distance: float = 0.75):
    """The D_O entry of the goal instance: the same-class entry nearest its centre, if within 0.75 m."""
    same = [o for o in objects if o.category == goal.category]
    if not same:
        return None, []
    true = nearest_instance(same, goal.category, goal.center, lambda o: o.centroid)
    if np.linalg.norm(true.centroid - goal.center) > max_distance:
        return None, same
    return true, same


def _object_views(o: LabObject, views: dict, source: str, view0: str = "frame",
                  goal: LabGoal | None = None) -> tuple[list, list]:
    """The images FEM scores for ``o`` under ``source``, with the object's mask in each (in frames,
    SOIM's mask grown as the agent grows it). Rendered sources share view 0: the whole reference frame
    (``view0="frame"``, as the agent's ``fem.view0``) or NVSM's crop of it ("crop"); :data:`GOAL_CAMERA`
    is view 0 and ``goal``'s camera view."""
    from splatsearch.nvsm import NVSMConfig
    from splatsearch.perception.base import dilate_mask

    px = NVSMConfig().object_mask_dilate_px
    if source == "frames":
        return [f[0] for f in o.frames], [dilate_mask(f[1], px) for f in o.frames]
    if source == GOAL_CAMERA:
        image, mask = views[o.index][GOAL_CAMERA][goal.episode]
        return [o.reference.rgb, image], [dilate_mask(o.reference.mask, px), mask]
    imgs, masks, _ = views[o.index][source]
    imgs, masks = list(imgs), list(masks)
    if view0 == "frame":
        imgs[0], masks[0] = o.reference.rgb, dilate_mask(o.reference.mask, px)
    return imgs, masks


class _HomeScorer:
    """FEM's E of every view of one home's objects against a goal, per matcher variant; each view's
    features and appearance are computed once per home (they do not depend on the goal side)."""

    def __init__(self, views: dict, view0: str = "frame"):
        self.views, self.view0, self._features, self._appearance = views, view0, {}, {}

    def goal(self, variant: str, matcher, goal: LabGoal):
        """The goal side: its features and (gated variants) its appearance."""
        from splatsearch.fem import goal_features, object_appearance

        v = MATCHERS[variant]
        return (goal_features(goal.image, matcher, goal.mask if v.on_object else None),
                object_appearance(goal.image, goal.mask) if v.appearance_min > 0 else None)

    def counts(self, variant: str, matcher, goal_side, o: LabObject, source: str,
               goal: LabGoal | None = None) -> tuple[list, list[int]]:
        """``o``'s images under ``source`` and E of each against the goal, 0 where the gate rejects it."""
        from splatsearch.fem import gated_views, object_appearance

        v, (fg, ga) = MATCHERS[variant], goal_side
        imgs, masks = _object_views(o, self.views, source, self.view0, goal)
        if source == GOAL_CAMERA:
            source = f"{GOAL_CAMERA}:{goal.episode}"  # its views differ per goal
        key = (matcher.root, v.on_object, o.index, source)
        if key not in self._features:
            self._features[key] = [matcher.features(im, "view", m if v.on_object else None)
                                   for im, m in zip(imgs, masks)]
        keep = range(len(imgs))
        if v.appearance_min > 0:  # as FEM does: only views that pass the colour test are matched
            if (o.index, source) not in self._appearance:
                self._appearance[o.index, source] = [object_appearance(im, m) for im, m in zip(imgs, masks)]
            similarity = [float(ga @ a) for a in self._appearance[o.index, source]]
            keep = set(gated_views(similarity, v.fem(source != "frames")))
        return imgs, [matcher.correspondences_of(fg, f) if i in keep else 0 for i, f in enumerate(self._features[key])]


def _scored(o: LabObject, views: dict, source: str, goal: LabGoal) -> bool:
    """Has ``o`` views under ``source`` for ``goal``?"""
    if source == "frames":
        return True
    if o.index not in views:
        return False
    return source != GOAL_CAMERA or goal.episode in views[o.index].get(GOAL_CAMERA, {})


def score_home(explore_path: Path, views_path: Path, matchers: list[str], view0: str = "frame") -> list[dict]:
    """Step 3 for one home: one row per (goal, source, matcher) with the true and best-rival s_max. s_max is
    FEM's (max over an object's views of E)."""
    state = pickle.loads(Path(explore_path).read_bytes())
    views = pickle.loads(Path(views_path).read_bytes())
    scorer = _HomeScorer(views, view0)
    rows = []
    for variant in matchers:
        matcher = _matcher(variant)
        for goal in state["goals"]:
            true, same = _true_entry(goal, state["objects"])
            if true is None:
                continue
            side = scorer.goal(variant, matcher, goal)
            for source in sources_of(views):
                scores = {o.index: max(scorer.counts(variant, matcher, side, o, source, goal)[1])
                          for o in same if _scored(o, views, source, goal)}
                if true.index not in scores:
                    continue
                rivals = [s for i, s in scores.items() if i != true.index]
                rows.append({"episode": goal.episode, "category": goal.category, "source": source, "matcher": variant,
                             "true": scores[true.index], "rival": max(rivals) if rivals else None,
                             "rivals": len(rivals), "pitch": getattr(goal, "pitch_deg", None)})
    return rows


def fidelity_home(explore_path: Path, views_path: Path) -> dict:
    """Per render source: the observed pixels' PSNR / SSIM against the simulator, over every NVSM view."""
    from splatsearch.image_metrics import psnr, ssim

    views = pickle.loads(Path(views_path).read_bytes())
    out = defaultdict(list)
    for v in views.values():
        if "simulator" not in v:
            break  # nothing to compare with
        sim_rgb = v["simulator"][0]
        for source in sources_of(views)[1:]:
            if source in ("simulator", GOAL_CAMERA):
                continue
            rgb, _, missing = v[source]
            for k in range(1, len(rgb)):
                seen = ~missing[k]
                if seen.sum() >= 64:
                    out[source].append((psnr(rgb[k], sim_rgb[k], seen), ssim(rgb[k], sim_rgb[k], seen),
                                        float(missing[k].mean())))
    return out


def _score_job(job) -> tuple[list[dict], dict]:
    explore_path, views_path, matchers, view0 = job
    return score_home(explore_path, views_path, matchers, view0), dict(fidelity_home(explore_path, views_path))


def summarize(rows: list[dict], taus: dict[str, int]) -> list[dict]:
    """Per (source, matcher): goals, rank-1 share among goals with rivals, TPR and FPR at tau_m."""
    table = []
    for variant in dict.fromkeys(r["matcher"] for r in rows):
        tau = taus[variant]
        for source in dict.fromkeys(r["source"] for r in rows):
            sel = [r for r in rows if r["matcher"] == variant and r["source"] == source]
            if not sel:
                continue
            rival = [r for r in sel if r["rivals"]]
            table.append({"source": source, "matcher": variant, "tau_m": tau, "goals": len(sel),
                          "with_rivals": len(rival),
                          "rank1": float(np.mean([r["true"] > 0 and r["true"] > r["rival"] for r in rival]))
                          if rival else math.nan,
                          "tpr": float(np.mean([r["true"] >= tau for r in sel])),
                          "fpr": float(np.mean([r["rival"] >= tau for r in rival])) if rival else math.nan})
    return table


#: The goal images' pitch bands of the ceiling table: how far the goal camera looks down, degrees.
PITCH_BANDS = ((None, 30.0), (30.0, 50.0), (50.0, None))


def _band(lo: float | None, hi: float | None) -> str:
    return f"< {hi:.0f}" if lo is None else f"> {lo:.0f}" if hi is None else f"{lo:.0f}-{hi:.0f}"


def pitch_markdown(rows: list[dict], taus: dict[str, int]) -> str:
    """:func:`summarize`'s ranked-first share per goal-pitch band (:data:`PITCH_BANDS`), per source and
    matcher; rows without a pitch (caches made before it was recorded) are left out."""
    pitched = [r for r in rows if r.get("pitch") is not None]
    if not pitched:
        return ""
    heads = [_band(lo, hi) for lo, hi in PITCH_BANDS]
    lines = ["## Ranked first by how far the goal image looks down (degrees below the horizon)", "",
             "| source | matcher | " + " | ".join(f"{h} (goals)" for h in heads) + " |",
             "|---|---|" + "---|" * len(heads)]
    cells: dict[tuple, list[str]] = defaultdict(list)
    for lo, hi in PITCH_BANDS:
        band = [r for r in pitched if (lo is None or r["pitch"] > lo) and (hi is None or r["pitch"] <= hi)]
        got = {(t["source"], t["matcher"]): t for t in summarize(band, taus)} if band else {}
        for key in dict.fromkeys((r["source"], r["matcher"]) for r in pitched):
            t = got.get(key)
            cells[key].append("-" if t is None or math.isnan(t["rank1"]) else f"{t['rank1']:.3f} ({t['with_rivals']})")
    lines += [f"| {s} | {m} | " + " | ".join(v) + " |" for (s, m), v in cells.items()]
    return "\n".join(lines) + "\n"


def _first(r: dict) -> bool:
    return r["true"] > 0 and r["true"] > r["rival"]


def paired_markdown(rows: list[dict], against: str = "frames", steep_deg: float = 30.0) -> str:
    """Per (source, matcher), paired over the goals with rivals that both it and ``against`` score: ranked
    first here minus there, over all goals and over the steep ones (pitch > ``steep_deg``), with the goals
    won and lost and McNemar's exact p (NVSM's room: the steep column)."""
    from splatsearch.stats import mcnemar_exact_p

    base = {(r["episode"], r["matcher"]): r for r in rows if r["source"] == against and r["rivals"]}
    pairs: dict[tuple, list] = defaultdict(list)
    for r in rows:
        b = base.get((r["episode"], r["matcher"]))
        if r["source"] != against and r["rivals"] and b is not None:
            pairs[r["source"], r["matcher"]].append((_first(r), _first(b), r.get("pitch")))
    if not pairs:
        return ""
    lines = [f"## Ranked first against {against}, paired over goals (won / lost: ranked first on one side only)", "",
             f"| source | matcher | goals | difference | won / lost | McNemar p | steep goals (> {steep_deg:.0f}) | "
             "steep difference | steep won / lost | steep McNemar p |", "|---|---|---|---|---|---|---|---|---|---|"]
    for (source, matcher), ps in pairs.items():
        cells = []
        for sel in (ps, [p for p in ps if p[2] is not None and p[2] > steep_deg]):
            won, lost = sum(a and not b for a, b, _ in sel), sum(b and not a for a, b, _ in sel)
            cells += [str(len(sel)), f"{(won - lost) / len(sel):+.3f}" if sel else "-", f"{won} / {lost}",
                      f"{mcnemar_exact_p(won, lost):.3f}"]
        lines.append(f"| {source} | {matcher} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def calibrated_taus(rows: list[dict], source: str = "simulator") -> dict[str, int]:
    """tau_m per matcher: best F1 (``fem.calibrate_tau_m``) of true vs best-rival s_max on ``source``'s views."""
    from splatsearch.fem import calibrate_tau_m

    out = {}
    for variant in dict.fromkeys(r["matcher"] for r in rows):
        sel = [r for r in rows if r["matcher"] == variant and r["source"] == source and r["rivals"]]
        out[variant] = calibrate_tau_m([r["true"] for r in sel], [r["rival"] for r in sel]).tau_m if sel else 7
    return out


def _by_threshold(rows: list[dict], thresholds) -> tuple[list[str], dict]:
    """The matchers of ``rows`` (in order) and, per tau_m of ``thresholds``, :func:`summarize`'s row of each
    (source, matcher)."""
    matchers = list(dict.fromkeys(r["matcher"] for r in rows))
    return matchers, {t: {(x["source"], x["matcher"]): x for x in summarize(rows, dict.fromkeys(matchers, t))}
                      for t in thresholds}


def sweep_markdown(rows: list[dict], thresholds=range(8, 16), sources=("frames", "hybrid", "simulator")) -> str:
    """TPR / FPR of every matcher on ``sources`` at each tau_m of ``thresholds`` (:func:`summarize`'s), to
    read off the smallest tau_m whose false-positive rate stays under a bound and what it keeps."""
    matchers, at = _by_threshold(rows, thresholds)
    lines = ["## TPR / FPR by tau_m", "", "| source | matcher | " + " | ".join(str(t) for t in thresholds) + " |",
             "|---|---|" + "---|" * len(thresholds)]
    for m in matchers:
        for source in sources:
            if (source, m) in at[thresholds[0]]:
                cells = [f"{at[t][source, m]['tpr']:.3f} / {at[t][source, m]['fpr']:.3f}" for t in thresholds]
                lines.append(f"| {source} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def choice_markdown(rows: list[dict], thresholds=range(8, 16), sources=("frames", "hybrid")) -> str:
    """The rule that chooses tau_m and the colour gate: TPR - FPR at each tau_m of
    ``thresholds``, averaged over ``sources`` (what the agent scores: its frames and hybrid NVSM views), per
    matcher; the largest value marks the choice."""
    matchers, at = _by_threshold(rows, thresholds)
    score = {(m, t): float(np.mean([at[t][s, m]["tpr"] - at[t][s, m]["fpr"] for s in sources]))
             for m in matchers for t in thresholds if all((s, m) in at[t] for s in sources)}
    best = max(score, key=score.get) if score else None
    lines = [f"## TPR - FPR by tau_m, mean over {' and '.join(sources)} (the choice: **bold**)", "",
             "| matcher | " + " | ".join(str(t) for t in thresholds) + " |", "|---|" + "---|" * len(thresholds)]
    for m in matchers:
        if (m, thresholds[0]) in score:
            cells = [f"**{score[m, t]:.3f}**" if (m, t) == best else f"{score[m, t]:.3f}" for t in thresholds]
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The false-positive rate a matcher is compared with: plain SIFT on the robot's frames at tau_m = 7
#: (source, matcher, tau_m).
FPR_REFERENCE = ("frames", "sift", 7)


def fpr_against_reference(rows: list[dict], taus: dict[str, int], reference=FPR_REFERENCE,
                          sources=("frames", "hybrid")) -> list[dict]:
    """Per (source, matcher) at ``taus``: its FPR minus the ``reference``'s, paired over the goals with
    rivals that both scored (``stats.paired_difference_ci95``), with the goals each alone calls false."""
    from splatsearch.stats import paired_difference_ci95

    ref_source, ref_matcher, ref_tau = reference
    ref = {r["episode"]: r["rival"] >= ref_tau for r in rows
           if r["source"] == ref_source and r["matcher"] == ref_matcher and r["rivals"]}
    out = []
    for matcher in dict.fromkeys(r["matcher"] for r in rows):
        for source in sources:
            own = {r["episode"]: r["rival"] >= taus[matcher] for r in rows
                   if r["source"] == source and r["matcher"] == matcher and r["rivals"]}
            keys = sorted(own.keys() & ref.keys())
            if not keys or (source, matcher) == (ref_source, ref_matcher):
                continue
            a, b = np.array([own[k] for k in keys], float), np.array([ref[k] for k in keys], float)
            out.append({"source": source, "matcher": matcher, "tau_m": taus[matcher],
                        "difference": paired_difference_ci95(a, b), "fpr": a.mean(), "reference_fpr": b.mean(),
                        "only_this": int((a > b).sum()), "only_reference": int((b > a).sum())})
    return out


def fpr_markdown(comparisons: list[dict], reference=FPR_REFERENCE) -> str:
    source, matcher, tau = reference
    lines = [f"## FPR against {matcher} on {source} at tau_m = {tau}, paired over goals with rivals", "",
             "| source | matcher | tau_m | goals | FPR | reference FPR | difference [95% CI] | false here only | "
             "false in the reference only |", "|---|---|---|---|---|---|---|---|---|"]
    for c in comparisons:
        d = c["difference"]
        lines.append(f"| {c['source']} | {c['matcher']} | {c['tau_m']} | {d.n} | {c['fpr']:.3f} | "
                     f"{c['reference_fpr']:.3f} | {d.mean:+.3f} [{d.low:+.3f}, {d.high:+.3f}] | {c['only_this']} | "
                     f"{c['only_reference']} |")
    return "\n".join(lines) + "\n"


def markdown(table: list[dict], fidelity: dict, title: str) -> str:
    lines = [f"## {title}", "", "| source | matcher | tau_m | goals (with rivals) | ranked first | TPR | FPR |",
             "|---|---|---|---|---|---|---|"]
    for t in table:
        lines.append(f"| {t['source']} | {t['matcher']} | {t['tau_m']} | {t['goals']} ({t['with_rivals']}) | "
                     f"{t['rank1']:.3f} | {t['tpr']:.3f} | {t['fpr']:.3f} |")
    if not fidelity:
        return "\n".join(lines) + "\n"
    lines += ["", "| render source | views | PSNR on observed pixels (dB) | SSIM on observed pixels | missing share |",
              "|---|---|---|---|---|"]
    for source, vals in fidelity.items():
        a = np.asarray(vals)
        lines.append(f"| {source} | {len(a)} | {np.nanmean(a[:, 0]):.2f} | {np.nanmean(a[:, 1]):.3f} | "
                     f"{a[:, 2].mean():.3f} |")
    return "\n".join(lines) + "\n"


def failure_picture(explore_paths, views_paths, rows: list[dict], source: str, variant: str, path: Path,
                    limit: int = 6, view0: str = "frame") -> Path | None:
    """Goals whose true instance is not ranked first under (source, matcher), a row each: the goal image,
    then four views of the true object and four of the best-scoring rival, each tile with its E."""
    import cv2

    fails = [r for r in rows if r["source"] == source and r["matcher"] == variant and r["rivals"]
             and not (r["true"] > 0 and r["true"] > r["rival"])][:limit]
    if not fails:
        return None
    by_scene = {Path(p).stem: (p, v) for p, v in zip(explore_paths, views_paths)}
    matcher = _matcher(variant)
    size, lines = 96, []

    def tile(image, text):
        t = cv2.resize(np.ascontiguousarray(image), (size, size), interpolation=cv2.INTER_AREA)
        cv2.putText(t, text, (2, size - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 0), 1)
        return t

    for r in fails:
        ep, vp = by_scene[r["episode"].split("#")[0].replace("/", "_")]
        state, views = pickle.loads(Path(ep).read_bytes()), pickle.loads(Path(vp).read_bytes())
        goal = next(g for g in state["goals"] if g.episode == r["episode"])
        true, same = _true_entry(goal, state["objects"])
        scorer = _HomeScorer(views, view0)
        side = scorer.goal(variant, matcher, goal)

        def scored(o):
            return scorer.counts(variant, matcher, side, o, source, goal)  # noqa: B023 (called in this iteration)

        tiles = [tile(goal.image, f"goal {r['category']}")]
        rivals = [o for o in same if o.index != true.index and _scored(o, views, source, goal)]
        best = {o.index: scored(o) for o in rivals}
        rival = max(rivals, key=lambda o: max(best[o.index][1]))
        for who, (imgs, e) in (("true", scored(true)), ("rival", best[rival.index])):
            order = np.argsort(e)[::-1][:4]
            tiles += [tile(imgs[k], f"{who} E={e[k]}") for k in order]
        lines.append(np.concatenate(tiles, axis=1))
    width = max(line.shape[1] for line in lines)
    img = np.concatenate([np.pad(line, ((0, 0), (0, width - line.shape[1]), (0, 0))) for line in lines])
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    return path


def recognition(args: argparse.Namespace) -> int:
    import json
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from splatsearch.config import load_config
    from splatsearch.runner import NavigateConfig

    matchers = args.matchers.split(",")
    unknown = set(matchers) - set(MATCHERS)
    if unknown:
        raise UserError(f"unknown --matchers {sorted(unknown)}; known: {sorted(MATCHERS)}")
    nav = load_config(NavigateConfig, "navigate", args.config, args.overrides)
    checkpoint = args.vcicn
    if checkpoint == "shipped":
        from splatsearch.agents import shipped_vcicn

        checkpoint = shipped_vcicn()
        if checkpoint is None:
            raise UserError("--vcicn shipped: this installation ships no VCICN; give a VCICN folder's path")
    if checkpoint:
        from splatsearch.vcicn.pipeline import check_vcicn_folder

        check_vcicn_folder(checkpoint)
    # explorations differ by robot size and by perception
    cache = Path(args.cache) / (f"robot_{nav.sim.camera.width}x{nav.sim.camera.height}"
                                + ("" if args.perception == "oracle" else f"_{args.perception}"))
    homes = [f"embedded/val/{i}" for i in args.scenes]
    sources = tuple(args.sources.split(","))
    unknown = set(sources) - {*SOURCES[1:], GOAL_CAMERA}
    if unknown or (checkpoint and not set(INPAINTED) & set(sources)):
        raise UserError(f"--sources: unknown {sorted(unknown)}; known: {[*SOURCES[1:], GOAL_CAMERA]}" if unknown else
                        f"--vcicn completes {' or '.join(INPAINTED)}: add one to --sources")
    tag = "_".join(args.nvsm) or "default"
    if set(sources) != set(SOURCES[1:]):
        tag += "_sources=" + "+".join(sorted(sources))
    jobs = [(h, str(cache), nav.sim, args.steps, args.per_scene, args.seed, args.perception) for h in homes]
    with ProcessPoolExecutor(args.num_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        explored = []
        for i, p in enumerate(pool.map(explore_home, jobs)):
            explored.append(p)
            print(f"explored {i + 1}/{len(jobs)}: {p.name}", flush=True)
        rendered = list(pool.map(render_home, [(p, tuple(args.nvsm), tag, sources) for p in explored]))
        print(f"views rendered ({tag})", flush=True)
        if checkpoint:
            completed = checkpoint_tag(checkpoint)
            rendered = list(pool.map(inpaint_home, [(e, v, checkpoint, completed) for e, v in zip(explored, rendered)]))
            tag += f"+{completed}"
            print(f"views completed by VCICN {checkpoint} ({tag})", flush=True)
        scored = list(pool.map(_score_job, [(e, v, matchers, args.view0) for e, v in zip(explored, rendered)]))
    rows, fidelity = [], defaultdict(list)
    for home_rows, home_fidelity in scored:
        rows += home_rows
        for k, vals in home_fidelity.items():
            fidelity[k] += vals
    taus = calibrated_taus(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    title = (f"Recognition lab: {len({r['episode'] for r in rows})} val_hard goals in {len(homes)} homes, "
             f"{args.steps} exploration steps, NVSM {tag}, FEM's view 0: {args.view0}")
    text = markdown(summarize(rows, taus), fidelity, title)
    preset = _agent_config().fem.tau_m
    text += "\n" + markdown(summarize(rows, {m: preset for m in matchers}), {},
                            f"the same at the splatsearch preset's tau_m = {preset}")
    text += "\n" + pitch_markdown(rows, taus)
    text += "\n" + paired_markdown(rows)
    text += "\n" + sweep_markdown(rows)
    text += "\n" + choice_markdown(rows)
    comparisons = fpr_against_reference(rows, {m: preset for m in matchers})
    if comparisons:
        text += "\n" + fpr_markdown(comparisons)
    pics = [failure_picture(explored, rendered, rows, s, m, out / f"failures_{s}_{m}.png", view0=args.view0)
            for s in dict.fromkeys(r["source"] for r in rows) for m in matchers]
    (out / "table.md").write_text(text)
    (out / "rows.json").write_text(json.dumps({"taus": taus, "rows": rows}, indent=1))
    print(text)
    print(f"wrote {out / 'table.md'}, rows.json and {sum(p is not None for p in pics)} failure pictures")
    return 0
