"""The Simulator protocol and the data it exchanges (docs/formats.md gives the conventions).

The embedded procedural simulator (:mod:`splatsearch.sim.embedded`) implements it; a habitat-sim
adapter would implement the same. The agent's :class:`~splatsearch.task.Observation` carries no ground
truth: a simulator keeps the :class:`GroundTruth` of what it returned, and ``Simulator.ground_truth``
hands it to the callers that may read it (oracle perception, episode generation and metrics).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..errors import UserError
from ..task import Action, Observation, RobotBody

if TYPE_CHECKING:
    from .navgrid import NavGrid


@dataclass(frozen=True)
class CameraSpec:
    """The robot's RGB-D camera (Habitat IIN v1 defaults, at this machine's default resolution)."""

    width: int = 320  # pixels (Habitat IIN: 640; ours 320 for CPU speed)
    height: int = 240  # pixels (Habitat IIN: 480)
    hfov_deg: float = 79.0  # horizontal field of view, degrees (Habitat IIN)
    min_depth: float = 0.0  # metres; depth outside [min, max] is reported as 0 (invalid)
    max_depth: float = 10.0  # metres (Habitat IIN)
    height_m: float = RobotBody.camera_height_m  # camera height above the floor


@dataclass
class SimConfig:
    """What every simulator here takes: the agent and its camera as Habitat IIN v1 (habitat-lab's
    instance_imagenav task), 320x240 by default."""

    camera: CameraSpec = field(default_factory=CameraSpec)
    forward_step_m: float = 0.25  # MOVE_FORWARD, metres (Habitat's FORWARD_STEP_SIZE)
    turn_deg: float = RobotBody.turn_deg  # TURN_LEFT / TURN_RIGHT, degrees (Habitat's TURN_ANGLE)
    agent_radius: float = 0.18  # the robot's collision radius, metres (Habitat IIN)
    agent_height: float = 0.88  # the robot's height, metres (Habitat IIN)
    max_steps: int = 500  # step budget of an episode (Habitat's IIN uses 1000)
    grid_resolution: float = 0.05  # navigability grid, metres per cell
    allow_sliding: bool = False  # Habitat's default for IIN is no sliding along walls

    def __post_init__(self):
        for key in ("forward_step_m", "turn_deg", "agent_radius", "agent_height", "max_steps", "grid_resolution"):
            if not getattr(self, key) > 0:
                raise ValueError(f"{key} must be > 0, got {getattr(self, key)}")


@dataclass
class Render:
    """One camera's images: RGB uint8 (H, W, 3), z-depth float32 metres (H, W, 0 = nothing),
    instance ids int32 (H, W, 0 = none) and class ids int32 (H, W, 0 = none)."""

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    semantic: np.ndarray


@dataclass
class GroundTruth:
    """What only oracle perception, episode generation and metrics may read."""

    instance: np.ndarray  # (H, W) int32
    semantic: np.ndarray  # (H, W) int32 class ids (see sim.objects.CLASSES)
    position: np.ndarray  # (3,) agent floor position, world


class GroundTruthLog:
    """The ground truth of the last ``keep`` observations a simulator returned, found by the
    observation's identity: the only way ground truth reaches oracle perception."""

    def __init__(self, keep: int = 4):
        self._items: deque[tuple[Observation, GroundTruth]] = deque(maxlen=keep)

    def record(self, obs: Observation, gt: GroundTruth) -> Observation:
        self._items.append((obs, gt))
        return obs

    def __call__(self, obs: Observation) -> GroundTruth:
        for seen, gt in reversed(self._items):
            if seen is obs:
                return gt
        raise ValueError("no ground truth for this observation: the oracle backends read the simulator's ground "
                         "truth of the observations it returned last; pass ground_truth=sim.ground_truth to "
                         "make_backends, or use a learned detector/segmenter (backends.detector=...)")


class SimulatorBase:
    """What every simulator shares of the protocol once it has a ``SimConfig`` ``cfg``, ``render``, and a
    :class:`GroundTruthLog` ``_truth``: the action sizes, the episode's end, the goal camera, and the
    ground truth of what it returned."""

    _truth: GroundTruthLog

    @property
    def turn_deg(self) -> float:
        return self.cfg.turn_deg

    @property
    def forward_step_m(self) -> float:
        return self.cfg.forward_step_m

    @property
    def episode_over(self) -> bool:
        return self.stopped or self.steps >= self.cfg.max_steps

    def _check_scene(self, episode) -> None:
        if getattr(episode, "scene_id", self.scene_id) != self.scene_id:
            raise UserError(f"episode is in scene {episode.scene_id}, this simulator holds {self.scene_id}")

    def _begin_step(self, action) -> Action:
        """The checks and the count every ``step`` starts with; STOP ends the episode here."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        if self.episode_over:
            raise RuntimeError("episode is over (STOP called or step budget spent); call reset()")
        action = Action(action)
        self.steps += 1
        self.stopped = action == Action.STOP
        return action

    def goal_observation(self, episode) -> Observation:
        """The episode's image-goal camera rendered (its RGB is I^g), with its ground truth kept. Its depth is
        all 0 (invalid): IIN gives the goal as an RGB image only."""
        pose, K, size = episode.image_goal.camera()
        r = self.render(pose, K, size)
        return self._truth.record(Observation(r.rgb, np.zeros_like(r.depth), pose, K, 0, False),
                                  GroundTruth(r.instance, r.semantic, pose[:3, 3].copy()))

    def ground_truth(self, obs: Observation) -> GroundTruth:
        return self._truth(obs)


@dataclass(frozen=True)
class ObjectInfo:
    """One object instance of a scene."""

    object_id: int  # instance id as rendered (>= 1)
    category: str
    center: tuple[float, float, float]  # world, metres (centre of the bounding box)
    size: tuple[float, float, float]  # axis-aligned bounding box extent (x, y, z), metres
    room_id: int
    room_name: str

    @property
    def box_min(self) -> np.ndarray:
        return np.asarray(self.center) - 0.5 * np.asarray(self.size)

    @property
    def box_max(self) -> np.ndarray:
        return np.asarray(self.center) + 0.5 * np.asarray(self.size)


@dataclass
class AgentState:
    position: np.ndarray  # (3,) floor position, world
    yaw: float  # radians, 0 faces -Z
    trajectory: list = field(default_factory=list)


class Simulator(Protocol):
    """What the runner, the oracle agent and the evaluation use of a simulator. A habitat-sim adapter
    implements the same: ``nav`` from the pathfinder's top-down view (``get_topdown_view``) with its
    geodesic distances, ``objects`` from the semantic scene, ``ground_truth`` from the semantic sensor."""

    camera: CameraSpec
    turn_deg: float  # TURN_LEFT / TURN_RIGHT (habitat's TURN_ANGLE)
    forward_step_m: float  # MOVE_FORWARD (habitat's FORWARD_STEP_SIZE)
    #: the top-down navigability grid (:class:`~splatsearch.sim.navgrid.NavGrid`): ``navigable``,
    #: ``to_cell``, ``inside``, ``segment_free``, ``distance_field`` and ``geodesic_distance``, for the
    #: oracle agent, the metrics and the top-down pictures
    nav: NavGrid
    #: the episode so far, for the metrics: the agent's floor position and trajectory, steps taken, and
    #: whether STOP was called (``episode_over``: STOP or the step budget spent)
    state: AgentState
    steps: int
    stopped: bool

    @property
    def episode_over(self) -> bool: ...

    def reset(self, episode) -> Observation: ...

    def step(self, action: Action) -> Observation: ...

    def goal_observation(self, episode) -> Observation:
        """The episode's goal camera (its RGB is the goal image I^g)."""

    def ground_truth(self, obs: Observation) -> GroundTruth:
        """The ground truth of an observation this simulator returned lately (for oracle perception only)."""

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> Render: ...

    def geodesic_distance(self, a: Sequence[float], ends: np.ndarray) -> float: ...

    def objects(self) -> list[ObjectInfo]: ...

    def class_of(self, category: str) -> str:
        """The task class (``splatsearch.task.CLASSES``) of an episode's ``object_category``, which is
        named in the dataset's vocabulary (HM3D's "couch" is our "sofa")."""

    def object(self, object_id: int) -> ObjectInfo:
        """The instance ``object_id`` (as rendered in ground truth's instance image)."""

    def close(self) -> None: ...
