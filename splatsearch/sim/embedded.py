"""The embedded procedural simulator: Habitat's agent and actions in a home built from a seed."""

from __future__ import annotations

import math

import numpy as np

from .. import geometry
from ..errors import UserError
from ..task import CLASS_ID
from .base import (
    Action,
    AgentState,
    GroundTruth,
    GroundTruthLog,
    ObjectInfo,
    Observation,
    Render,
    SimConfig,
    SimulatorBase,
)
from .navgrid import NavGrid
from .renderer import SceneRenderer
from .scene import Scene, build_scene


class EmbeddedSimulator(SimulatorBase):
    """Implements :class:`splatsearch.sim.base.Simulator` on :func:`splatsearch.sim.scene.build_scene`."""

    def __init__(self, scene_id: str, cfg: SimConfig | None = None, scene: Scene | None = None):
        self.cfg = cfg or SimConfig()
        self.camera = self.cfg.camera
        self.scene = scene or build_scene(scene_id)
        self.scene_id = self.scene.scene_id
        self.nav = NavGrid.from_parts(self.scene.parts, self.scene.bounds_lo, self.scene.bounds_hi,
                                      self.cfg.agent_radius, self.cfg.agent_height, self.cfg.grid_resolution)
        self.renderer = SceneRenderer(self.scene.parts, self.scene.part_instance, self.scene.textures)
        self.K = geometry.intrinsics_from_hfov(self.camera.width, self.camera.height, self.camera.hfov_deg)
        self._inst2class = np.zeros(len(self.scene.objects) + 1, np.int32)
        for o in self.scene.objects:
            self._inst2class[o.object_id] = CLASS_ID[o.category]
        self.state: AgentState | None = None
        self._truth = GroundTruthLog()
        self.steps = 0
        self.stopped = False

    # --- Simulator protocol ------------------------------------------------------------------
    def reset(self, episode) -> Observation:
        """Place the agent at an episode's ``start_position`` / ``start_rotation`` ([x, y, z, w])."""
        self._check_scene(episode)
        return self.reset_to(episode.start_position, geometry.yaw_from_quat_xyzw(episode.start_rotation))

    def reset_to(self, position, yaw: float) -> Observation:
        p = np.array([position[0], 0.0, position[2]], dtype=np.float64)
        if not self.nav.is_navigable(p[[0, 2]]):
            raise UserError(f"start position {list(position)} is not navigable in {self.scene_id}")
        self.state = AgentState(p, float(yaw), [p.copy()])
        self.steps, self.stopped = 0, False
        return self._observe(False)

    def step(self, action: Action) -> Observation:
        action = self._begin_step(action)
        collided = False
        if action == Action.MOVE_FORWARD:
            collided = not self._move_forward()
        else:
            sign = 1.0 if action == Action.TURN_LEFT else -1.0
            self.state.yaw = geometry.wrap_angle(self.state.yaw + sign * math.radians(self.cfg.turn_deg))
        self.state.trajectory.append(self.state.position.copy())
        return self._observe(collided)

    def render(self, pose_c2w: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> Render:
        """Any camera: ``size`` = (width, height); depth outside the camera's range is 0."""
        w, h = int(size[0]), int(size[1])
        rgb, depth, inst = self.renderer.render(np.asarray(pose_c2w, np.float64), np.asarray(K, np.float64), w, h)
        depth = depth.copy()
        depth[(depth > self.camera.max_depth) | (depth < self.camera.min_depth)] = 0.0
        return Render(rgb, depth, inst, self._inst2class[np.clip(inst, 0, len(self._inst2class) - 1)])

    def object(self, object_id: int) -> ObjectInfo:
        return self.scene.object(object_id)

    def class_of(self, category: str) -> str:
        return category  # the embedded homes' episodes are written in the task's classes

    def geodesic_distance(self, a, ends) -> float:
        ends = np.atleast_2d(np.asarray(ends, dtype=np.float64))
        return self.nav.geodesic_distance(np.asarray(a, np.float64)[[0, 2]], ends[:, [0, 2]])

    def objects(self) -> list[ObjectInfo]:
        return list(self.scene.objects)

    # --- helpers -----------------------------------------------------------------------------
    def camera_pose(self, position=None, yaw=None) -> np.ndarray:
        s = self.state
        return geometry.camera_pose(s.position if position is None else position, s.yaw if yaw is None else yaw,
                                    self.camera.height_m)

    def random_navigable_point(self, rng: np.random.Generator) -> np.ndarray:
        xz = self.nav.random_reachable(rng)
        return np.array([xz[0], 0.0, xz[1]])

    def forward_target(self, position, yaw) -> np.ndarray:
        return np.asarray(position, np.float64) + self.cfg.forward_step_m * geometry.yaw_forward(yaw)

    def _move_forward(self) -> bool:
        s = self.state
        target = self.forward_target(s.position, s.yaw)
        if self.nav.segment_free(s.position[[0, 2]], target[[0, 2]]):
            s.position = target
            return True
        if self.cfg.allow_sliding:  # move as far as is free along the heading
            for frac in np.linspace(0.9, 0.1, 9):
                t = s.position + frac * (target - s.position)
                if self.nav.segment_free(s.position[[0, 2]], t[[0, 2]]):
                    s.position = t
                    break
        return False

    def _observe(self, collided: bool) -> Observation:
        pose = self.camera_pose()
        r = self.render(pose, self.K, (self.camera.width, self.camera.height))
        return self._truth.record(Observation(r.rgb, r.depth, pose, self.K.copy(), self.steps, collided),
                                  GroundTruth(r.instance, r.semantic, self.state.position.copy()))

    def close(self) -> None:
        self.renderer.release()
