"""Simulators behind one protocol: the embedded procedural homes (default) and their episodes."""

from ..task import CLASSES, GOAL_CLASSES
from .base import Action, CameraSpec, ObjectInfo, Observation, Render, Simulator
from .embedded import EmbeddedSimulator, SimConfig
from .scene import SPLITS, build_scene, parse_scene_id

__all__ = ["Action", "CameraSpec", "ObjectInfo", "Observation", "Render", "Simulator", "EmbeddedSimulator",
           "SimConfig", "CLASSES", "GOAL_CLASSES", "SPLITS", "build_scene", "parse_scene_id", "make_simulator"]


def make_simulator(scene_id: str, cfg: SimConfig | None = None) -> Simulator:
    """The simulator for ``scene_id``: ``embedded/<split>/<index>`` homes are built from their seed."""
    parse_scene_id(scene_id)  # raises a clear error for anything else
    return EmbeddedSimulator(scene_id, cfg)
