"""Simulators behind one protocol: the embedded procedural homes (default) and their episodes."""

from ..errors import UserError
from ..task import CLASSES, GOAL_CLASSES
from .base import Action, CameraSpec, ObjectInfo, Observation, Render, RobotBody, SimConfig, Simulator
from .embedded import EmbeddedSimulator
from .scene import SPLITS, build_scene, parse_scene_id

__all__ = ["Action", "CameraSpec", "ObjectInfo", "Observation", "Render", "RobotBody", "Simulator", "EmbeddedSimulator",
           "SimConfig", "CLASSES", "GOAL_CLASSES", "SIMULATORS", "SCENES_DIR", "SPLITS", "build_scene",
           "parse_scene_id", "make_simulator"]


#: The simulators ``make_simulator`` builds (``navigate run --sim``).
SIMULATORS = ("embedded", "habitat")


#: habitat-lab's ``dataset.scenes_dir`` default, which episodes' scene ids are relative to.
SCENES_DIR = "data/scene_datasets"


def make_simulator(scene_id: str, cfg: SimConfig | None = None, kind: str = "embedded",
                   scene_dataset_config: str = "default", scenes_dir: str = SCENES_DIR) -> Simulator:
    """The simulator for ``scene_id``: an embedded home (``embedded/<split>/<index>``, built from its seed),
    or with ``kind="habitat"`` an HM3D scene through habitat-sim (:mod:`splatsearch.sim.habitat`), its file
    found under ``scenes_dir`` as habitat-lab finds it."""
    if kind == "habitat":
        from .habitat import HabitatSimulator

        return HabitatSimulator(scene_id, cfg, scene_dataset_config, scenes_dir)
    if kind != "embedded":
        raise UserError(f"unknown simulator {kind!r}; choose one of {SIMULATORS}")
    parse_scene_id(scene_id)  # raises a clear error for anything else
    return EmbeddedSimulator(scene_id, cfg)
