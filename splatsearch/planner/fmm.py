"""Navigation controller: Fast Marching on the occupancy map to a goal, turned into discrete actions
(paper IV.F, after SemExp / Mod-IIN's FMM planner).

Traversible = not (occupied dilated by the robot's radius) and not a collision cell; unknown space is
traversible (optimistic), the 3x3 cells under the robot always are. The goal cells' arrival-distance
field (scikit-fmm) gives a short-term goal on a ring around the robot: turn towards it when it is
more than half a turn off the heading, else step forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import skfmm

from .. import geometry
from ..mapping.grid import MapGrid, disk_mask
from ..task import Action


@dataclass
class PlannerConfig:
    obstacle_dilation_m: float = 0.25  # the robot's radius (0.18 m) plus a margin for 0.25 m steps
    stg_ring_m: float = 0.3  # short-term goal ring radius (SemExp: 5 cells at 5 cm = 0.25 m)
    collision_step_m: float = 0.1  # a forward step that moved less marks collision cells ahead
    collision_box_m: float = 0.25  # the side of the box a blocked step marks, metres
    # ours: move forward while the short-term goal lies within this many degrees of the heading, while the goal is
    # farther than forward_within_beyond_m along the path; None: half the turn angle (turn whenever another heading
    # points closer, which zig-zags L, M, R, M along a diagonal)
    forward_within_deg: float | None = None
    forward_within_beyond_m: float = 0.0  # ours: the path distance to the goal below which turns are exact again
    window_margin_m: float = 2.0  # FMM runs over known obstacles and goals plus this margin


def yaw_towards(dxz) -> float:
    """Heading (yaw, radians) of the world direction (dx, dz) in Habitat's convention."""
    return math.atan2(-dxz[0], -dxz[1])


class FMMPlanner:
    def __init__(self, grid: MapGrid, cfg: PlannerConfig, turn_deg: float):
        """``turn_deg``: the robot's turn action (its :class:`~splatsearch.task.RobotBody`)."""
        self.grid, self.cfg, self.turn_deg = grid, cfg, turn_deg
        self.collision = np.zeros((grid.size, grid.size), bool)
        k = 2 * int(math.ceil(cfg.obstacle_dilation_m / grid.resolution)) + 1
        self._disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        self.last_distance = math.inf

    #: Obstacle dilations the planner tries in turn: the full one, then a thinner one when boxed in.
    DILATION_SCALES = (1.0, 0.6)

    def forget_collisions(self) -> None:
        """Drop every cell that blocked steps marked (:meth:`mark_collision`)."""
        self.collision[:] = False

    def traversible(self, occupied: np.ndarray, here_rc, dilation_scale: float = 1.0) -> np.ndarray:
        disk = self._disk
        if dilation_scale != 1.0:
            k = max(1, 2 * int(round(disk.shape[0] // 2 * dilation_scale)) + 1)
            disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        trav = ~(cv2.dilate(occupied.astype(np.uint8), disk) > 0) & ~self.collision
        r, c = here_rc
        trav[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True
        return trav

    def distance_field(self, trav: np.ndarray, goal_cells: np.ndarray, include=None) -> np.ndarray:
        """Arrival distance (m) from the goal cells over traversible cells (inf elsewhere); the
        marching window also covers the ``include`` cell (the robot)."""
        g = goal_cells[self.grid.inside(goal_cells)]
        out = np.full(trav.shape, np.inf)
        if len(g) == 0:
            return out
        win = self._window(trav, g if include is None else np.vstack([g, np.atleast_2d(include)]))
        sub = trav[win].copy()
        g = g - np.array([win[0].start, win[1].start])
        phi = np.ones(sub.shape)
        phi[g[:, 0], g[:, 1]] = 0.0
        sub[g[:, 0], g[:, 1]] = True
        d = skfmm.distance(np.ma.MaskedArray(phi, mask=~sub), dx=self.grid.resolution)
        field = np.where(np.ma.getmaskarray(d), np.inf, np.ma.getdata(d))
        field[~sub] = np.inf
        out[win] = field
        return out

    def _window(self, trav: np.ndarray, cells: np.ndarray) -> tuple[slice, slice]:
        """The part of the map worth marching over: known obstacles and ``cells``, plus a margin
        (FMM over the whole 30 m map every step would dominate the main loop)."""
        blocked = ~trav
        rows, cols = np.nonzero(blocked.any(axis=1))[0], np.nonzero(blocked.any(axis=0))[0]
        r = np.concatenate([rows[[0, -1]] if len(rows) else [], cells[:, 0]]).astype(int)
        c = np.concatenate([cols[[0, -1]] if len(cols) else [], cells[:, 1]]).astype(int)
        m = int(round(self.cfg.window_margin_m / self.grid.resolution))
        n = trav.shape[0]
        return slice(max(r.min() - m, 0), min(r.max() + m + 1, n)), slice(max(c.min() - m, 0), min(c.max() + m + 1, n))

    def act(self, occupied: np.ndarray, position_xz, yaw: float, goal_cells: np.ndarray,
            stop_distance: float) -> tuple[Action | None, float]:
        """Next action towards the goal cells and the geodesic distance left; ``None`` once within
        ``stop_distance`` or when the goal is unreachable (distance inf)."""
        here = tuple(int(v) for v in self.grid.to_cells(np.asarray(position_xz)))
        for scale in self.DILATION_SCALES:
            field = self.distance_field(self.traversible(occupied, here, scale), np.atleast_2d(goal_cells), here)
            d_here = field[here] if self.grid.inside(np.array(here)) else math.inf
            if math.isfinite(d_here):
                break
        self.last_distance = float(d_here)
        if not math.isfinite(d_here) or d_here <= stop_distance:
            return None, float(d_here)
        ring = int(round(self.cfg.stg_ring_m / self.grid.resolution))
        on_ring = np.argwhere(disk_mask(ring)) - ring + np.array(here)
        on_ring = on_ring[self.grid.inside(on_ring)]
        best = on_ring[np.argmin(field[on_ring[:, 0], on_ring[:, 1]])]
        target = self.grid.to_world(best) - np.asarray(position_xz)
        if np.linalg.norm(target) < 1e-6:
            return Action.MOVE_FORWARD, float(d_here)
        diff = geometry.wrap_angle(yaw_towards(target) - yaw)
        loose = self.cfg.forward_within_deg is not None and d_here > self.cfg.forward_within_beyond_m
        within = math.radians(self.cfg.forward_within_deg if loose else self.turn_deg / 2)
        if diff > within:
            return Action.TURN_LEFT, float(d_here)
        if diff < -within:
            return Action.TURN_RIGHT, float(d_here)
        return Action.MOVE_FORWARD, float(d_here)

    def mark_collision(self, position_xz, yaw: float) -> None:
        """A blocked forward step: the cells just ahead of the robot become untraversible."""
        f = geometry.yaw_forward(yaw)[[0, 2]]
        side = np.array([-f[1], f[0]])
        b = self.cfg.collision_box_m
        n = int(math.ceil(b / (0.5 * self.grid.resolution))) + 1  # half a cell apart: no gap the FMM slips through
        a, s = np.meshgrid(np.linspace(0.15, 0.15 + b, n), np.linspace(-b / 2, b / 2, n))
        pts = np.asarray(position_xz) + a.reshape(-1, 1) * f + s.reshape(-1, 1) * side
        rc = self.grid.to_cells(pts)
        rc = rc[self.grid.inside(rc)]
        self.collision[rc[:, 0], rc[:, 1]] = True
