"""Episodes in habitat-lab's InstanceImageNav format (docs/formats.md).

A dataset folder holds ``<split>/<split>.json.gz`` (``{"episodes": []}``) and one
``<split>/content/<scene basename>.json.gz`` per scene, shaped ``{"episodes": [...], "goals": {...}}``
keyed as habitat-lab keys them (:func:`goal_key`). Field names are habitat-lab's, so its loader reads our
files and ours reads its files, optional fields absent; anything extra lives under ``info``.
"""

from __future__ import annotations

import gzip
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .. import geometry
from ..atomic import atomic_write
from ..errors import UserError


@dataclass
class ImageGoal:
    position: list[float]  # camera position, world
    rotation: list[float]  # [x, y, z, w] of the camera (Habitat: -Z forward, Y up)
    hfov: float  # degrees
    image_dimensions: list[int]  # [H, W]
    frame_coverage: float | None = None
    object_coverage: float | None = None

    def pose_c2w(self) -> np.ndarray:
        return geometry.habitat_camera_to_c2w(self.position, self.rotation)

    def intrinsics(self) -> np.ndarray:
        h, w = self.image_dimensions
        return geometry.intrinsics_from_hfov(w, h, self.hfov)

    def camera(self) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """What ``Simulator.render`` takes: pose c2w (4, 4), K (3, 3) and (width, height)."""
        return self.pose_c2w(), self.intrinsics(), (self.image_dimensions[1], self.image_dimensions[0])


@dataclass
class Goal:
    position: list[float]
    radius: float | None  # habitat-lab's optional fields are None when a file leaves them out
    object_id: int
    object_name: str | None
    object_category: str | None
    room_id: int | None
    room_name: str | None
    view_points: list[dict]  # [{"agent_state": {"position", "rotation"}, "iou"}]
    image_goals: list[ImageGoal]
    object_surface_area: float | None = None
    object_name_id: int | None = None  # habitat-lab's ObjectGoal field; our episodes leave it out

    def view_point_positions(self) -> np.ndarray:
        return np.array([vp["agent_state"]["position"] for vp in self.view_points], dtype=np.float64)


@dataclass
class Episode:
    episode_id: str
    scene_id: str
    start_position: list[float]
    start_rotation: list[float]  # [x, y, z, w]
    goal_object_id: str
    goal_image_id: int
    object_category: str
    scene_dataset_config: str = "default"  # habitat-lab's default; our generator writes "embedded"
    info: dict = field(default_factory=dict)
    goals: list[Goal] = field(default_factory=list)
    # habitat-lab's Episode / NavigationEpisode fields, so that its files load as they ship; ours leave them out
    additional_obj_config_paths: list = field(default_factory=list)
    start_room: str | None = None
    shortest_paths: list | None = None

    @property
    def goal(self) -> Goal:
        return self.goals[0]

    @property
    def image_goal(self) -> ImageGoal:
        return self.goal.image_goals[self.goal_image_id]


def render_goal_image(sim, episode: Episode):
    """The episode's goal image I^g: ``sim`` renders its image-goal camera (uint8 [H, W, 3])."""
    return sim.goal_observation(episode).rgb


def scene_basename(scene_id: str) -> str:
    return os.path.basename(scene_id)


def goal_key(scene_id: str, object_id) -> str:
    """habitat-lab's ``InstanceImageGoalNavEpisode.goal_key``: the scene's basename with ``.glb``, then
    ``.basis``, stripped, and the goal object's id (``TEEsavR23oF.basis.glb``, 12 -> ``TEEsavR23oF_12``)."""
    sid = scene_basename(scene_id)
    for ext in (".glb", ".basis"):
        sid = sid[: -len(ext)] if sid.endswith(ext) else sid
    return f"{sid}_{object_id}"


#: Goal fields habitat-lab's goal classes (NavigationGoal, ObjectGoal, InstanceImageGoal) make optional,
#: as they are when a file leaves them out.
_GOAL_OPTIONAL = {"radius": None, "object_name": None, "object_category": None, "room_id": None,
                  "room_name": None, "view_points": None, "object_surface_area": None, "object_name_id": None}


#: habitat-lab fields written only when set (so that our files keep their bytes and their keys).
_HABITAT_ONLY = {"additional_obj_config_paths": [], "start_room": None, "shortest_paths": None,
                 "object_name_id": None}


def _without_unset(d: dict) -> dict:
    return {k: v for k, v in d.items() if not (k in _HABITAT_ONLY and v == _HABITAT_ONLY[k])}


def _goal_to_json(g: Goal) -> dict:
    d = _without_unset(asdict(g))
    d["image_goals"] = [asdict(i) for i in g.image_goals]
    return d


def _goal_from_json(d: dict, where: str) -> Goal:
    try:
        d = {**_GOAL_OPTIONAL, **d}
        d["image_goals"] = [ImageGoal(**i) for i in d["image_goals"]]
        d["view_points"] = d["view_points"] or []
        return Goal(**d)
    except (KeyError, TypeError) as e:
        raise UserError(f"{where}: goal is not an InstanceImageNav goal ({e})") from None


def save_scene_episodes(episodes: list[Episode], path: str | os.PathLike) -> Path:
    """Write one scene's episodes as habitat-lab IIN JSON.gz (goals hoisted into ``goals``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    goals, eps = {}, []
    for ep in episodes:
        goals[goal_key(ep.scene_id, ep.goal_object_id)] = _goal_to_json(ep.goal)
        d = _without_unset(asdict(ep))
        d["goals"] = []
        eps.append(d)

    def write(tmp):
        with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as gz:  # mtime=0: same bytes
            gz.write(json.dumps({"episodes": eps, "goals": goals}).encode())

    return atomic_write(path, write)


def _read_json_gz(path: Path) -> dict:
    try:
        with gzip.open(path, "rt") as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError, EOFError) as e:
        raise UserError(f"{path} is not a gzipped JSON episode file ({e}); "
                         "generate one with `splatsearch episodes generate`") from None


def load_scene_episodes(path: str | os.PathLike) -> list[Episode]:
    path = Path(path)
    data = _read_json_gz(path)
    if not isinstance(data, dict) or "episodes" not in data or "goals" not in data:
        raise UserError(f"{path} is not a habitat-lab InstanceImageNav content file: it needs top-level "
                         "'episodes' and 'goals'")
    out = []
    for i, d in enumerate(data["episodes"]):
        try:
            d = dict(d)
            d["info"] = d.get("info") or {}  # habitat-lab's Episode.info defaults to None
            key = goal_key(d["scene_id"], d["goal_object_id"])
            d["goals"] = [_goal_from_json(data["goals"][key], f"{path} goal {key}")]
            out.append(Episode(**d))
        except (KeyError, TypeError) as e:
            raise UserError(f"{path}: episode {i} is not an InstanceImageNav episode ({e!r})") from None
    return out


def load_episodes(root: str | os.PathLike, split: str | None = None) -> list[Episode]:
    """All episodes under a dataset folder (``<root>/<split>/content/*.json.gz``), a split folder,
    or one content file; sorted by scene then episode id."""
    root = Path(root)
    if root.is_file():
        return load_scene_episodes(root)
    if not root.exists():
        raise FileNotFoundError(f"episode path {root} does not exist; create it with `splatsearch episodes generate`")
    if split is not None:
        root = root / split
        if not root.is_dir():
            have = sorted(p.name for p in root.parent.iterdir() if (p / "content").is_dir())
            raise FileNotFoundError(f"no split folder {root}; {root.parent} holds the splits {have}: name one of them "
                                    "(--split / --splits)")
    files = sorted(root.glob("content/*.json.gz")) or sorted(root.glob("*/content/*.json.gz"))
    if not files:
        raise UserError(f"{root} holds no InstanceImageNav content files (<split>/content/*.json.gz)")
    eps = [e for f in files for e in load_scene_episodes(f)]
    return sorted(eps, key=_episode_order)



def _episode_order(e: Episode):
    return e.scene_id, int(e.episode_id) if e.episode_id.isdigit() else e.episode_id


def episodes_sha256(episodes: list[Episode]) -> str:
    """SHA-256 of an episode set's content (every field of every episode, in :func:`load_episodes`'s
    order): equal for the same episodes however they were compressed or split into files."""
    import hashlib

    text = json.dumps([asdict(e) for e in sorted(episodes, key=_episode_order)], sort_keys=True,
                      separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def episode_at(root: str | os.PathLike, split: str | None, index: int) -> Episode:
    """Episode ``index`` of :func:`load_episodes` (``--index`` of the commands), or a UserError."""
    episodes = load_episodes(root, split)
    if not 0 <= index < len(episodes):
        raise UserError(f"--index {index} is outside the {len(episodes)} episodes of {root}")
    return episodes[index]

def write_split_index(root: str | os.PathLike, split: str) -> None:
    """Habitat's ``<split>/<split>.json.gz`` with an empty episode list (episodes live in content/)."""
    p = Path(root) / split / f"{split}.json.gz"
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as raw, gzip.GzipFile(filename=p.name[:-3], fileobj=raw, mode="wb", mtime=0) as gz:
        gz.write(json.dumps({"episodes": []}).encode())  # mtime=0: the same bytes on every run
