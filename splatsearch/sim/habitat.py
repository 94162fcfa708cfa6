"""habitat-sim behind the :class:`~splatsearch.sim.base.Simulator` protocol: HM3D scenes and habitat-lab's
InstanceImageNav episodes as they ship (``navigate run --sim habitat``).

**Not run against a real habitat-sim here**: it does not install on this machine (PyPI has no Linux
wheel). The adapter is written against the public source of habitat-sim v0.3.4 (tag 24dfda7a:
``src_python/habitat_sim/simulator.py``, ``agent/agent.py``, ``utils/settings.py``) and habitat-lab
v0.3.4 (``habitat/sims/habitat_simulator/habitat_simulator.py``, ``tasks/nav/instance_image_nav_task.py``),
and tested through a double of those names in ``tests/habitat_double/``, which is not habitat-sim.

What it maps, following habitat-lab's IIN v1 setup:
- RGB, depth and semantic pinhole sensors at the configured camera (habitat: 0.88 m, 640x480, HFOV 79);
  depth in metres, 0 outside [min_depth, max_depth] as the embedded simulator's.
- STOP (which habitat-sim has no action for: habitat-lab only marks it), MOVE_FORWARD and TURN_LEFT/RIGHT
  with ``allow_sliding`` from :class:`SimConfig`, ``"collided"`` from the step's observation.
- The pathfinder for geodesic distances and, through ``get_topdown_view``, the :class:`NavGrid` that the
  oracle agent and the pictures read.
- The semantic scene for the instances and their boxes; HM3D category names map to the classes of
  :mod:`splatsearch.task` (:data:`HM3D_CLASSES`).
- Any camera (goal images, the ``oracle_nvsm`` diagnostic) is rendered as habitat-lab's
  ``InstanceImageGoalSensor`` renders the goal image: temporary sensors placed at a world pose with
  ``set_state(..., infer_sensor_states=False)``, then removed (``Simulator.remove_sensor`` after 0.3.3; the
  released 0.3.3's ``delete_subtree_sensor``, as habitat-lab v0.3.3 does).
- Scene files as habitat-lab's dataset loader finds them (:func:`scene_path`, ``--scenes-dir``); goals keyed
  as its ``goal_key``; the episode's goal object registered under the episode's category at reset.
"""

from __future__ import annotations

import math
import os
import re

import numpy as np

from .. import geometry
from ..errors import UserError
from ..task import CLASS_ID, Action, Observation
from . import SCENES_DIR
from .base import AgentState, CameraSpec, GroundTruth, GroundTruthLog, ObjectInfo, Render, SimConfig, SimulatorBase
from .navgrid import NavGrid

#: HM3D-semantics category names -> our classes (splatsearch.task.CLASSES); anything else is background.
HM3D_CLASSES = {"chair": "chair", "couch": "sofa", "sofa": "sofa", "tv": "tv", "tv_monitor": "tv",
                "television": "tv", "plant": "plant", "potted plant": "plant", "table": "table",
                "monitor": "monitor", "computer monitor": "monitor", "bed": "bed", "cabinet": "cabinet",
                "shelf": "shelf", "lamp": "lamp"}

INSTALL = ("habitat-sim is needed for --sim habitat, and it has no Linux wheel on PyPI: install the released 0.3.3 "
           "with conda (conda install -c conda-forge -c aihabitat habitat-sim=0.3.3 withbullet headless), or a "
           "later build (the aihabitat-nightly channel, or from source at v0.3.4), then pip install -e '.[habitat]'")
SENSORS = {"rgb": "COLOR", "depth": "DEPTH", "semantic": "SEMANTIC"}
ACTIONS = {Action.MOVE_FORWARD: "move_forward", Action.TURN_LEFT: "turn_left", Action.TURN_RIGHT: "turn_right"}


def import_habitat_sim():
    """habitat_sim, or a :class:`UserError` that names the install. Either sensor API renders a camera:
    ``Simulator.get_sensor`` / ``remove_sensor`` (habitat-sim #2621, after 0.3.3), or the released 0.3.3's
    ``Simulator._sensors`` with ``bindings.SensorFactory.delete_subtree_sensor``; told apart by feature,
    not by version string (the v0.3.4 tag still reports 0.3.3)."""
    try:
        import habitat_sim
    except ImportError:
        raise UserError(INSTALL) from None
    if sensor_api(habitat_sim) is None:
        raise UserError(f"habitat-sim {getattr(habitat_sim, '__version__', '?')} has neither Simulator.remove_sensor "
                        f"nor bindings.SensorFactory.delete_subtree_sensor, one of which rendering any camera needs: "
                        f"{INSTALL}")
    return habitat_sim


def sensor_api(hs) -> str | None:
    """``"registry"`` (get_sensor / remove_sensor), ``"subtree"`` (0.3.3: _sensors and delete_subtree_sensor),
    or None."""
    if hasattr(hs.Simulator, "remove_sensor") and hasattr(hs.Simulator, "get_sensor"):
        return "registry"
    factory = getattr(getattr(hs, "bindings", None), "SensorFactory", None)
    return "subtree" if hasattr(factory, "delete_subtree_sensor") else None


def class_of(hm3d_category: str) -> str | None:
    """Our class for an HM3D category name, None if none: the name as HM3D writes it (any case), else its
    last word, which names the thing in HM3D's compound names ("office chair", "wooden_table";
    "tv stand" stays a stand)."""
    name = hm3d_category.strip().lower()
    if name in HM3D_CLASSES:
        return HM3D_CLASSES[name]
    words = re.split(r"[\s_/-]+", name)
    return HM3D_CLASSES.get(words[-1]) if words else None


#: habitat-lab's ``DEFAULT_SCENE_PATH_PREFIX``: a scene id that starts with it is taken relative to the
#: working folder's data/scene_datasets, whatever ``scenes_dir`` says.
SCENE_PATH_PREFIX = "data/scene_datasets/"


def scene_path(scene_id: str, scenes_dir: str | None) -> str:
    """The scene file habitat-lab's dataset loader opens: ``scenes_dir`` joined to the episode's
    ``scene_id``, less ``data/scene_datasets/`` when the id starts with it; the id as it is without one."""
    if scenes_dir is None:
        return scene_id
    if scene_id.startswith(SCENE_PATH_PREFIX):
        scene_id = scene_id[len(SCENE_PATH_PREFIX):]
    return os.path.join(scenes_dir, scene_id)


def configuration(hs, scene_id: str, cfg: SimConfig, scene_dataset_config: str = "default"):
    """The ``habitat_sim.Configuration`` of habitat-lab's ``create_sim_config`` for this camera and agent."""
    sim_cfg = hs.SimulatorConfiguration()
    sim_cfg.scene_id = scene_id
    sim_cfg.scene_dataset_config_file = scene_dataset_config
    sim_cfg.enable_physics = False
    sim_cfg.allow_sliding = cfg.allow_sliding
    sim_cfg.navmesh_settings = hs.nav.NavMeshSettings()
    sim_cfg.navmesh_settings.set_defaults()
    sim_cfg.navmesh_settings.agent_radius = cfg.agent_radius
    sim_cfg.navmesh_settings.agent_height = cfg.agent_height
    sensors = [_camera_spec(hs, uuid, kind, cfg.camera.height, cfg.camera.width, cfg.camera.hfov_deg,
                            [0.0, cfg.camera.height_m, 0.0]) for uuid, kind in SENSORS.items()]
    actions = {name: hs.agent.ActionSpec(name, hs.agent.ActuationSpec(amount=amount)) for name, amount in
               (("move_forward", cfg.forward_step_m), ("turn_left", cfg.turn_deg), ("turn_right", cfg.turn_deg))}
    agent = hs.agent.AgentConfiguration(height=cfg.agent_height, radius=cfg.agent_radius,
                                        sensor_specifications=sensors, action_space=actions)
    return hs.Configuration(sim_cfg, [agent])


def _camera_spec(hs, uuid: str, kind: str, height: int, width: int, hfov_deg: float, position):
    spec = hs.CameraSensorSpec()
    spec.uuid = uuid
    spec.sensor_type = getattr(hs.SensorType, kind)
    spec.sensor_subtype = hs.SensorSubType.PINHOLE
    spec.resolution = [int(height), int(width)]  # habitat's order: [H, W]
    spec.position = list(position)
    spec.hfov = float(hfov_deg)
    return spec


def _yaw(rotation) -> float:
    """Heading of a habitat agent rotation (numpy-quaternion: ``.x .y .z .w``)."""
    return geometry.yaw_from_quat_xyzw([rotation.x, rotation.y, rotation.z, rotation.w])


class HabitatSimulator(SimulatorBase):
    """One HM3D scene (``scene_id``: its ``.glb``, as habitat-lab's episodes name it)."""

    def __init__(self, scene_id: str, cfg: SimConfig | None = None, scene_dataset_config: str = "default",
                 scenes_dir: str | None = SCENES_DIR):
        self.hs = import_habitat_sim()
        self.cfg = cfg or SimConfig()
        self.camera: CameraSpec = self.cfg.camera
        self.scene_id = scene_id  # as the episodes name it; the file is scene_path(scene_id, scenes_dir)
        path = scene_path(scene_id, scenes_dir)
        self._sim = self.hs.Simulator(configuration(self.hs, path, self.cfg, scene_dataset_config))
        self._api = sensor_api(self.hs)
        self.K = geometry.intrinsics_from_hfov(self.camera.width, self.camera.height, self.camera.hfov_deg)
        self._objects: dict[int, ObjectInfo] = {}
        self._inst2class = np.zeros(1, np.int32)
        self._read_semantic_scene()
        self.nav: NavGrid | None = None
        self._nav_floor: float | None = None
        self._ensure_nav(float(self._sim.pathfinder.get_bounds()[0][1]))  # the lowest floor, until a reset
        self._truth = GroundTruthLog()
        self.state: AgentState | None = None
        self.steps, self.stopped = 0, False

    # --- what the protocol reads -------------------------------------------------------------
    def reset(self, episode) -> Observation:
        self._check_scene(episode)
        self.register_goal(episode)
        agent = self._sim.get_agent(0)
        state = agent.get_state()
        state.position = np.asarray(episode.start_position, np.float32)
        state.rotation = list(episode.start_rotation)  # [x, y, z, w], as set_state takes it
        state.sensor_states = {}
        agent.set_state(state)
        position = np.asarray(agent.get_state().position, np.float64)
        self._ensure_nav(float(position[1]))
        self.state = AgentState(position, geometry.yaw_from_quat_xyzw(episode.start_rotation), [position.copy()])
        self.steps, self.stopped = 0, False
        return self._observe(self._sim.get_sensor_observations(), False)

    def step(self, action: Action) -> Observation:
        action = self._begin_step(action)
        if action == Action.STOP:  # habitat-sim has no stop action: habitat-lab only marks the call
            raw, collided = self._sim.get_sensor_observations(), False
        else:
            raw = self._sim.step(ACTIONS[action])
            collided = bool(raw.get("collided", False))
        st = self._sim.get_agent(0).get_state()
        self.state.position = np.asarray(st.position, np.float64)
        self.state.yaw = _yaw(st.rotation)
        self.state.trajectory.append(self.state.position.copy())
        return self._observe(raw, collided)

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> Render:
        """Any pinhole camera (centred principal point, square pixels), as habitat-lab renders the goal
        image: temporary sensors at the camera's world pose, the agent left where it is."""
        w, h = int(size[0]), int(size[1])
        K = np.asarray(K, np.float64)
        if abs(K[0, 0] - K[1, 1]) > 1e-6 * K[0, 0] or abs(K[0, 2] - w / 2) > 0.5 or abs(K[1, 2] - h / 2) > 0.5:
            raise UserError(f"habitat renders pinhole cameras with square pixels and a centred principal point; "
                            f"got K {K.tolist()} for {w}x{h}")
        hfov = math.degrees(geometry.hfov_from_intrinsics(K, w))
        position, rotation = geometry.c2w_to_habitat_camera(np.asarray(pose_c2w, np.float64))
        agent = self._sim.get_agent(0)
        before = agent.get_state()
        uuids = {kind: f"splatsearch_render_{kind}" for kind in SENSORS}
        try:
            for key, uuid in uuids.items():
                self._sim.add_sensor(_camera_spec(self.hs, uuid, SENSORS[key], h, w, hfov, [0.0, 0.0, 0.0]))
            placed = {uuid: self.hs.agent.SixDOFPose(position=np.asarray(position, np.float32), rotation=rotation)
                      for uuid in uuids.values()}
            agent.set_state(self.hs.agent.AgentState(position=before.position, rotation=before.rotation,
                                                     sensor_states={**before.sensor_states, **placed}),
                            infer_sensor_states=False)
            raw = {}
            for key, uuid in uuids.items():
                sensor = self._sensor(uuid)
                sensor.draw_observation()
                raw[key] = np.array(sensor.get_observation())  # a copy: habitat reuses the buffer
        finally:
            for uuid in uuids.values():
                self._remove_sensor(uuid)
            specs = agent.agent_config.sensor_specifications  # remove_sensor leaves the specs behind
            specs[:] = [s for s in specs if s.uuid not in uuids.values()]
            agent.set_state(before, infer_sensor_states=True)
        rgb, depth, instance = self._images(raw)
        return Render(rgb, depth, instance, self._classes(instance))

    def geodesic_distance(self, a, ends) -> float:
        path = self.hs.MultiGoalShortestPath()
        path.requested_start = np.asarray(a, np.float32)
        path.requested_ends = np.atleast_2d(np.asarray(ends, np.float32))
        self._sim.pathfinder.find_path(path)
        return float(path.geodesic_distance)

    def objects(self) -> list[ObjectInfo]:
        return list(self._objects.values())

    def class_of(self, category: str) -> str:
        found = class_of(category)
        if found is None:
            raise UserError(f"HM3D category {category!r} maps to none of our classes; add it to "
                            "splatsearch.sim.habitat.HM3D_CLASSES")
        return found

    def object(self, object_id: int) -> ObjectInfo:
        if int(object_id) not in self._objects:
            raise UserError(f"{self.scene_id} has no object {object_id} of a known class "
                            f"({sorted(set(HM3D_CLASSES.values()))})")
        return self._objects[int(object_id)]

    def close(self) -> None:
        self._sim.close()

    def register_goal(self, episode) -> None:
        """Make the episode's goal object one of ours under the episode's category, whatever HM3D's raw name
        for it (names vary: "armchair", "office chair", ...), so that the oracle and the metrics find it."""
        oid = int(episode.goal_object_id)
        if oid in self._objects:
            return
        category = self.class_of(episode.object_category)
        found = next((o for o in self._sim.semantic_scene.objects if o is not None and int(o.semantic_id) == oid),
                     None)
        if found is None:
            raise UserError(f"{self.scene_id} has no semantic object {oid}, the goal of episode {episode.episode_id}")
        self._add_object(found, category)

    # --- helpers -----------------------------------------------------------------------------
    def _sensor(self, uuid: str):
        return self._sim.get_sensor(uuid) if self._api == "registry" else self._sim._sensors[uuid]

    def _remove_sensor(self, uuid: str) -> None:
        """The sensor gone from the simulator and the agent (0.3.3: as habitat-lab v0.3.3's InstanceImageGoalSensor)."""
        if self._api == "registry":
            if uuid in self._sim.sensors:
                self._sim.remove_sensor(uuid)
            return
        if uuid not in self._sim._sensors:
            return
        agent = self._sim.get_agent(0)
        del self._sim._sensors[uuid]
        self.hs.bindings.SensorFactory.delete_subtree_sensor(agent.scene_node, uuid)
        agent._sensors.pop(uuid, None)

    def _read_semantic_scene(self) -> None:
        objects = [o for o in self._sim.semantic_scene.objects if o is not None]
        self._inst2class = np.zeros(max([int(o.semantic_id) for o in objects], default=0) + 1, np.int32)
        for o in objects:
            category = class_of(o.category.name())
            if category is not None:
                self._add_object(o, category)

    def _add_object(self, o, category: str) -> None:
        self._inst2class[int(o.semantic_id)] = CLASS_ID[category]
        centre, extent = np.asarray(o.aabb.center(), float), np.asarray(o.aabb.size(), float)
        self._objects[int(o.semantic_id)] = ObjectInfo(int(o.semantic_id), category, tuple(centre), tuple(extent), 0,
                                                      "")

    def _ensure_nav(self, floor_y: float) -> None:
        """The top-down grid at the agent's floor (``get_topdown_view``: rows z, columns x)."""
        if self.nav is not None and self._nav_floor is not None and abs(self._nav_floor - floor_y) < 0.5:
            return
        pf = self._sim.pathfinder
        lower, _ = pf.get_bounds()
        mask = np.asarray(pf.get_topdown_view(self.cfg.grid_resolution, floor_y), bool)
        half = 0.5 * self.cfg.grid_resolution  # habitat samples pixel (r, c) at lower + (c, r) * res: cell corners,
        self.nav = NavGrid(mask, (float(lower[0]) - half, float(lower[2]) - half), self.cfg.grid_resolution)
        self._nav_floor = floor_y

    def _images(self, raw: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rgb = np.ascontiguousarray(np.asarray(raw["rgb"])[..., :3], dtype=np.uint8)
        depth = np.array(raw["depth"], np.float32)
        depth[(depth > self.camera.max_depth) | (depth < self.camera.min_depth) | ~np.isfinite(depth)] = 0.0
        return rgb, depth, np.asarray(raw["semantic"]).astype(np.int32)

    def _classes(self, instance: np.ndarray) -> np.ndarray:
        return self._inst2class[np.clip(instance, 0, len(self._inst2class) - 1)]

    def _observe(self, raw: dict, collided: bool) -> Observation:
        rgb, depth, instance = self._images(raw)
        pose = geometry.camera_pose(self.state.position, self.state.yaw, self.camera.height_m)
        return self._truth.record(Observation(rgb, depth, pose, self.K.copy(), self.steps, collided),
                                  GroundTruth(instance, self._classes(instance), self.state.position.copy()))
