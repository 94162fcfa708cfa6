"""A TEST DOUBLE of the habitat_sim names that splatsearch.sim.habitat uses. It is NOT habitat-sim.

Signatures and data layouts follow habitat-sim v0.3.4 (tag 24dfda7a): ``src_python/habitat_sim/simulator.py``,
``agent/agent.py``, ``agent/controls/default_controls.py``, ``src/esp/bindings/*Bindings.cpp`` (as read for
/tmp/habitat_api.md's summary, kept in the adapter's docstring). Behind them stands the embedded simulator:
``scene_id`` names an embedded home (``embedded/<split>/<index>``), the renderer draws the sensors, and its
navigability grid plays the navmesh. So the adapter runs end to end here, up to what the double models:
no physics, no navmesh islands, no multi-floor scenes, and ``get_topdown_view`` at the grid's 5 cm only.
Tests put this folder on ``sys.path``; nothing in the package imports it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from splatsearch import geometry
from splatsearch.sim import EmbeddedSimulator, SimConfig

__version__ = "0.3.4-double"

HM3D_NAMES = {"sofa": "couch", "plant": "potted plant", "tv": "tv_monitor"}  # to exercise the adapter's mapping
#: Raw names the adapter's mapping does not know, per embedded object id (tests set it: HM3D's names vary)
RAW_NAMES: dict[int, str] = {}


class SensorType(enum.Enum):
    NONE = 0
    COLOR = 1
    DEPTH = 2
    SEMANTIC = 4


class SensorSubType(enum.Enum):
    NONE = 0
    PINHOLE = 1


@dataclass
class CameraSensorSpec:
    uuid: str = "rgba_camera"
    sensor_type: SensorType = SensorType.COLOR
    sensor_subtype: SensorSubType = SensorSubType.PINHOLE
    resolution: list = field(default_factory=lambda: [128, 128])  # [H, W]
    position: list = field(default_factory=lambda: [0.0, 1.5, 0.0])  # relative to the agent's body
    orientation: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    hfov: float = 90.0  # degrees


@dataclass
class SimulatorConfiguration:
    scene_id: str = ""
    scene_dataset_config_file: str = "default"
    enable_physics: bool = False
    allow_sliding: bool = True
    navmesh_settings: object = None


class _NavMeshSettings:
    def set_defaults(self):
        self.agent_radius, self.agent_height = 0.1, 1.5


class nav:  # noqa: N801 (habitat_sim.nav is a module)
    NavMeshSettings = _NavMeshSettings


@dataclass
class Quaternion:
    """numpy-quaternion's ``quaternion(w, x, y, z)``, with its attributes."""

    w: float = 1.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


def _quat(rotation) -> Quaternion:
    if isinstance(rotation, Quaternion):
        return rotation
    x, y, z, w = (float(v) for v in rotation)  # set_state's list order: [x, y, z, w]
    return Quaternion(w, x, y, z)


@dataclass
class SixDOFPose:
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: object = field(default_factory=Quaternion)


@dataclass
class AgentState:
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: object = field(default_factory=Quaternion)
    sensor_states: dict = field(default_factory=dict)


@dataclass
class ActuationSpec:
    amount: float
    constraint: float | None = None


@dataclass
class ActionSpec:
    name: str
    actuation: ActuationSpec | None = None


@dataclass
class AgentConfiguration:
    height: float = 1.5
    radius: float = 0.1
    sensor_specifications: list = field(default_factory=list)
    action_space: dict = field(default_factory=dict)


class agent:  # noqa: N801 (habitat_sim.agent is a module)
    AgentConfiguration = AgentConfiguration
    ActionSpec = ActionSpec
    ActuationSpec = ActuationSpec
    AgentState = AgentState
    SixDOFPose = SixDOFPose


@dataclass
class Configuration:
    sim_cfg: SimulatorConfiguration
    agents: list


@dataclass
class MultiGoalShortestPath:
    requested_start: np.ndarray = None
    requested_ends: np.ndarray = None
    geodesic_distance: float = math.inf
    points: list = field(default_factory=list)


class _Range3D:
    def __init__(self, lo, hi):
        self._lo, self._hi = np.asarray(lo, float), np.asarray(hi, float)

    def center(self):
        return 0.5 * (self._lo + self._hi)

    def size(self):
        return self._hi - self._lo


class _Category:
    def __init__(self, name):
        self._name = name

    def name(self, mapping: str = "") -> str:
        return self._name


@dataclass
class _SemanticObject:
    id: str
    semantic_id: int
    category: _Category
    aabb: _Range3D


class _PathFinder:
    def __init__(self, grid):
        self._nav, self.is_loaded = grid, True

    def get_bounds(self):
        """Bounds whose top-down samples, at their corners as habitat-sim's ``get_topdown_view`` takes them
        (pixel (r, c) at min + (c, r) * mpp), fall on the centres of the embedded grid's cells."""
        lo = self._nav.origin + 0.5 * self._nav.res
        hi = lo + (np.array(self._nav.shape[::-1]) - 1) * self._nav.res
        return np.array([lo[0], 0.0, lo[1]]), np.array([hi[0], 3.0, hi[1]])

    def get_topdown_view(self, meters_per_pixel: float, height: float, eps: float = 0.5) -> np.ndarray:
        if abs(meters_per_pixel - self._nav.res) > 1e-9:
            raise NotImplementedError(f"the double's top-down view is at {self._nav.res} m per pixel only")
        return self._nav.navigable.copy()

    def find_path(self, path: MultiGoalShortestPath) -> bool:
        start, ends = np.asarray(path.requested_start, float), np.atleast_2d(np.asarray(path.requested_ends, float))
        path.geodesic_distance = self._nav.geodesic_distance(start[[0, 2]], ends[:, [0, 2]])
        return math.isfinite(path.geodesic_distance)


class _Sensor:
    """As habitat-sim's, it draws into one buffer it keeps: an observation not copied changes at the next draw."""

    def __init__(self, sim, spec: CameraSensorSpec):
        self._sim, self.spec, self._obs = sim, spec, None

    def draw_observation(self):
        drawn = self._sim._draw(self.spec)
        if self._obs is None or self._obs.shape != drawn.shape:
            self._obs = drawn
        else:
            self._obs[...] = drawn

    def get_observation(self):
        return self._obs


class _SceneNode:
    """The agent's scene node: v0.3.3's sensor removal deletes a sensor's subtree from it."""

    def __init__(self):
        self.deleted: list[str] = []


class _SensorFactory:
    @staticmethod
    def delete_subtree_sensor(node: _SceneNode, uuid: str) -> None:
        node.deleted.append(uuid)


class bindings:  # noqa: N801 (habitat_sim.bindings is a module)
    SensorFactory = _SensorFactory


class Agent:
    def __init__(self, sim, cfg: AgentConfiguration):
        self._sim, self.agent_config = sim, cfg
        self._state = AgentState(np.zeros(3), Quaternion())
        self.scene_node = _SceneNode()
        self._sensors = dict(sim._sensors)  # habitat-sim: the scene node's subtree sensors

    def get_state(self) -> AgentState:
        s = self._state
        poses = {u: SixDOFPose(*self._sim._sensor_pose(u)) for u in self._sim._sensors}
        return AgentState(np.array(s.position, np.float32), s.rotation, poses)

    def set_state(self, state: AgentState, reset_sensors: bool = True, infer_sensor_states: bool = True,
                  is_initial: bool = False) -> None:
        self._state = AgentState(np.asarray(state.position, np.float64), _quat(state.rotation), {})
        self._sim._placed = {} if infer_sensor_states else {u: (np.asarray(p.position, float), _quat(p.rotation))
                                                            for u, p in state.sensor_states.items()}

    @property
    def yaw(self) -> float:
        q = self._state.rotation
        return geometry.yaw_from_quat_xyzw([q.x, q.y, q.z, q.w])

    def act(self, name: str) -> bool:
        spec = self.agent_config.action_space[name]
        s = self._state
        if name in ("turn_left", "turn_right"):
            sign = 1.0 if name == "turn_left" else -1.0  # rotation about +Y by +-amount degrees
            yaw = self.yaw + sign * math.radians(spec.actuation.amount)
            s.rotation = _quat(geometry.quat_xyzw_from_yaw(yaw))
            return False
        if name != "move_forward":
            raise KeyError(f"the double has no action {name!r}")
        target = s.position + spec.actuation.amount * geometry.yaw_forward(self.yaw)
        nav = self._sim._embedded.nav
        if nav.segment_free(s.position[[0, 2]], target[[0, 2]]):
            s.position = target
            return False
        if self._sim.config.sim_cfg.allow_sliding:
            raise NotImplementedError("the double does not slide along walls")
        return True  # blocked: the navmesh filter shortened the move to nothing


class Simulator033:
    """``habitat_sim.Simulator(Configuration)`` of the released 0.3.3 build, over an embedded home: no
    ``sensors`` / ``get_sensor`` / ``remove_sensor`` (habitat-sim #2621 added them), sensors in ``_sensors``.
    ``scene_id`` is a path whose tail names the embedded home (``.../embedded/<split>/<index>``)."""

    def __init__(self, config: Configuration):
        self.config = config
        (agent_cfg,) = config.agents
        path = config.sim_cfg.scene_id
        if "embedded/" not in path:
            raise FileNotFoundError(f"the double opens embedded homes only, not {path!r}")
        self.scene_path = path
        self._embedded = EmbeddedSimulator(path[path.index("embedded/"):], SimConfig())
        self.pathfinder = _PathFinder(self._embedded.nav)
        self._sensors = {s.uuid: _Sensor(self, s) for s in agent_cfg.sensor_specifications}
        self._agents = [Agent(self, agent_cfg)]
        self._placed: dict = {}
        lo, hi = self.pathfinder.get_bounds()
        objs = [_SemanticObject("Unknown_0", 0, _Category("Unknown"), _Range3D(lo, hi))]  # HM3D's object 0
        objs += [_SemanticObject(f"{self._raw_name(o)}_{o.object_id}", o.object_id, _Category(self._raw_name(o)),
                                 _Range3D(o.box_min, o.box_max)) for o in self._embedded.objects()]
        self.semantic_scene = type("SemanticScene", (), {"objects": objs})()

    @staticmethod
    def _raw_name(o) -> str:
        return RAW_NAMES.get(o.object_id, HM3D_NAMES.get(o.category, o.category))

    def get_agent(self, agent_id: int = 0) -> Agent:
        return self._agents[agent_id]

    def add_sensor(self, spec: CameraSensorSpec, agent_id: int = 0) -> None:
        if spec.uuid in self._sensors:
            raise ValueError(f"a sensor {spec.uuid!r} is already attached")  # habitat-sim refuses a duplicate uuid
        self._agents[agent_id].agent_config.sensor_specifications.append(spec)
        self._sensors[spec.uuid] = self._agents[agent_id]._sensors[spec.uuid] = _Sensor(self, spec)

    def get_sensor_observations(self, agent_ids: int = 0) -> dict:
        out = {}
        for uuid, s in self._sensors.items():
            s.draw_observation()
            out[uuid] = s.get_observation()
        return out

    def step(self, action, dt: float = 1.0 / 60.0) -> dict:
        collided = self._agents[0].act(action)
        return {**self.get_sensor_observations(), "collided": collided}

    def close(self, destroy: bool = True) -> None:
        self._embedded.close()

    # --- the double's own rendering --------------------------------------------------------------
    def _sensor_pose(self, uuid: str):
        if uuid in self._placed:
            return self._placed[uuid]
        a, spec = self._agents[0], self._sensors[uuid].spec
        return a._state.position + np.array([0.0, spec.position[1], 0.0]), a._state.rotation

    def _draw(self, spec: CameraSensorSpec) -> np.ndarray:
        position, q = self._sensor_pose(spec.uuid)
        h, w = spec.resolution
        c2w = geometry.habitat_camera_to_c2w(position, [q.x, q.y, q.z, q.w])
        r = self._embedded.render(c2w, geometry.intrinsics_from_hfov(w, h, spec.hfov), (w, h))
        if spec.sensor_type == SensorType.COLOR:
            return np.concatenate([r.rgb, np.full((h, w, 1), 255, np.uint8)], axis=2)  # RGBA uint8
        if spec.sensor_type == SensorType.DEPTH:
            return r.depth.astype(np.float32)
        return r.instance.astype(np.uint32)


class Simulator(Simulator033):
    """v0.3.4 (habitat-sim #2621): ``sensors``, ``get_sensor`` and ``remove_sensor``."""

    @property
    def sensors(self) -> dict:
        return self._sensors

    def get_sensor(self, uuid: str) -> _Sensor:
        return self._sensors[uuid]

    def remove_sensor(self, uuid: str) -> None:
        del self._sensors[uuid]  # like v0.3.4, the spec stays in agent_config.sensor_specifications
        self._agents[0]._sensors.pop(uuid, None)
