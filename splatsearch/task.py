"""The IIN task interface: what an agent receives and returns, whatever simulator runs the episode.

Habitat's InstanceImageNav task gives the agent RGB-D, its pose and the goal image, and takes one of
four discrete actions. Nothing here carries ground truth: a simulator keeps that to itself and hands it
to oracle perception only (``Simulator.ground_truth``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


class Action(enum.IntEnum):
    """Habitat's discrete IIN actions."""

    STOP = 0
    MOVE_FORWARD = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3


@dataclass(frozen=True)
class RobotBody:
    """What an agent must know of the robot it drives: its camera's height above the floor and its turn
    action (Habitat IIN's: 0.88 m, 30 degrees). The simulator's config defaults to these and states the
    robot's; an agent reads it from its simulator (:meth:`of`)."""

    camera_height_m: float = 0.88
    turn_deg: float = 30.0

    @classmethod
    def of(cls, sim) -> RobotBody:
        """The body of the robot ``sim`` simulates (any simulator: its ``camera.height_m`` and ``turn_deg``)."""
        return cls(float(sim.camera.height_m), float(sim.turn_deg))


@dataclass
class Observation:
    """What the robot receives each step: RGB-D, its camera pose and intrinsics."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = invalid
    pose_c2w: np.ndarray  # (4, 4) float64 OpenCV camera-to-world
    K: np.ndarray  # (3, 3)
    step: int
    collided: bool


@dataclass
class EpisodeReport:
    """What an agent tells the runner about its episode, beside the simulator's own measures."""

    module_seconds: dict[str, float] = field(default_factory=dict)  # per module, summed over the episode
    step_seconds: list[float] = field(default_factory=list)  # the main loop's time per step
    step_module_seconds: dict[str, list[float]] = field(default_factory=dict)  # per module, its time in each step
    stop_reason: str | None = None
    recognitions: list | None = None  # FEM's decisions (an agent that recognises nothing: None)
    map_snapshot: dict | None = None  # the agent's map for the top-down picture (None: it keeps none)
    matched: object | None = None  # the map entry it matched (anything with a ``centroid``), judged by the runner
    goal_class: str | None = None  # the class it searched for (detected in I^g, or the episode's)
    step_phases: str | None = None  # what each step was for, a character each (nav_metrics.STEP_PHASES)


class Agent(Protocol):
    """What runs an IIN episode: habitat-lab's ``reset`` / ``act``, then ``close`` and its report."""

    def reset(self, goal_image: np.ndarray | None, category: str | None,
              goal_observation: Observation | None = None) -> None: ...

    def act(self, obs: Observation) -> Action: ...

    def close(self) -> None: ...

    def episode_report(self) -> EpisodeReport: ...


#: Class ids as rendered in the semantic image (0 = background: walls, floor, ceiling).
CLASSES = ("background", "tv", "sofa", "chair", "table", "plant", "monitor",
           "bed", "cabinet", "shelf", "lamp")
CLASS_ID = {name: i for i, name in enumerate(CLASSES)}
#: The six classes the paper trains VCICN on and navigates to.
GOAL_CLASSES = ("tv", "sofa", "chair", "table", "plant", "monitor")


def nearest_instance(instances, category: str, point, position=lambda o: o.center):
    """The instance of ``category`` among ``instances`` (anything with a ``category``) whose ``position(o)``
    is nearest ``point`` (Euclidean, in the dimensions given: (x, y, z), or (x, z) with a matching
    ``position``); None when there is none of that class."""
    p = np.asarray(point, np.float64)
    return min((o for o in instances if o.category == category), default=None,
               key=lambda o: float(np.linalg.norm(np.asarray(position(o), np.float64) - p)))


def prompt_for(category: str) -> str:
    """Text prompt for VCICN's CLIP conditioning (the goal object's class)."""
    return f"a photo of a {category}"
