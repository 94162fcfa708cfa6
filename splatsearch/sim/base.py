"""The Simulator protocol and the data it exchanges (DESIGN.md, "Interfaces").

The embedded procedural simulator (:mod:`splatsearch.sim.embedded`) implements it; a habitat-sim
adapter would implement the same. ``Observation.gt`` is ground truth: only oracle perception,
episode generation and metrics may read it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np


class Action(enum.IntEnum):
    """Habitat's discrete IIN actions."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass(frozen=True)
class CameraSpec:
    """The robot's RGB-D camera (Habitat IIN v1 defaults, at this machine's default resolution)."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 79.0
    min_depth: float = 0.0  # metres; depth outside [min, max] is reported as 0 (invalid)
    max_depth: float = 10.0
    height_m: float = 0.88  # camera height above the floor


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


@dataclass
class Observation:
    """What the robot receives each step: RGB-D, its camera pose and intrinsics, and ground truth."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = invalid
    pose_c2w: np.ndarray  # (4, 4) float64 OpenCV camera-to-world
    K: np.ndarray  # (3, 3)
    step: int
    collided: bool
    gt: GroundTruth | None = None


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
    camera: CameraSpec

    def reset(self, episode) -> Observation: ...

    def step(self, action: Action) -> Observation: ...

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> Render: ...

    def geodesic_distance(self, a: Sequence[float], ends: np.ndarray) -> float: ...

    def objects(self) -> list[ObjectInfo]: ...
