"""Procedural homes from a seed: rooms split from a footprint, walls with doorways, floor, ceiling,
and furniture whose classes depend on the room type.

Scene ids are ``embedded/<split>/<index>``; the seed of a scene follows from its id, with disjoint
seed ranges per split (``val_hard`` re-uses ``val``'s homes, as HM3D-val-hard re-samples the goal
images of HM3D-val), so an episode file is all one needs to rebuild its home.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..task import CLASS_ID, GOAL_CLASSES
from .base import ObjectInfo
from .objects import ROOM_CLASS_WEIGHTS, WALL_CLASSES, ObjectBuilder, Part, transform_parts
from .textures import make_texture

SPLITS = ("train", "val", "val_hard", "test")
_SPLIT_SEED_BASE = {"train": 0, "val": 1_000_000, "val_hard": 1_000_000, "test": 2_000_000}

WALL_HEIGHT = 2.6
DOOR_HEIGHT = 2.1
DOOR_WIDTH = 1.0
WALL_T = 0.05  # each room's wall slab; two rooms back to back make a 10 cm wall


@dataclass
class Room:
    room_id: int
    name: str
    lo: np.ndarray  # (x0, z0)
    hi: np.ndarray  # (x1, z1)


@dataclass
class Door:
    axis: int  # 0: wall at constant x, door spans z; 1: wall at constant z, door spans x
    coord: float
    a: float
    b: float


@dataclass
class Scene:
    scene_id: str
    seed: int
    rooms: list[Room]
    doors: list[Door]
    parts: list[Part]  # every box of the home, building and furniture
    part_instance: list[int]  # instance id of each part (0 = building)
    objects: list[ObjectInfo]
    textures: np.ndarray  # (L, T, T, 3) uint8
    bounds_lo: np.ndarray  # (x0, z0) of the footprint
    bounds_hi: np.ndarray
    object_parts: dict[int, list[int]] = field(default_factory=dict)

    def object(self, object_id: int) -> ObjectInfo:
        for o in self.objects:
            if o.object_id == object_id:
                return o
        raise KeyError(f"scene {self.scene_id} has no object {object_id}")


def parse_scene_id(scene_id: str) -> tuple[str, int]:
    """``embedded/<split>/<index>`` -> (split, index), with a clear error otherwise."""
    parts = str(scene_id).split("/")
    if len(parts) != 3 or parts[0] != "embedded" or parts[1] not in SPLITS or not parts[2].isdigit():
        raise UserError(f"unknown scene id {scene_id!r}: embedded scenes are named embedded/<split>/<index> "
                         f"with split in {SPLITS}, e.g. embedded/val/3")
    return parts[1], int(parts[2])


def scene_seed(scene_id: str) -> int:
    split, index = parse_scene_id(scene_id)
    return _SPLIT_SEED_BASE[split] + index


class _TextureBank:
    def __init__(self, rng):
        self.rng, self.images = rng, []

    def __call__(self, kind: str) -> int:
        self.images.append(make_texture(self.rng, kind))
        return len(self.images) - 1


def _split_rooms(rng, size, n_rooms, min_side=2.6) -> tuple[list[tuple], list[Door]]:
    rects = [(0.0, 0.0, size[0], size[1])]
    doors: list[Door] = []
    while len(rects) < n_rooms:
        order = sorted(range(len(rects)), key=lambda i: -(rects[i][2] - rects[i][0]) * (rects[i][3] - rects[i][1]))
        for idx in order:
            x0, z0, x1, z1 = rects[idx]
            axis = 0 if (x1 - x0) >= (z1 - z0) else 1  # 0: split x (wall at constant x)
            lo, hi = (x0, x1) if axis == 0 else (z0, z1)
            if hi - lo < 2 * min_side:
                continue
            # avoid a new wall ending in the middle of an existing doorway on this rect's boundary
            blocked = [(d.a - 0.5, d.b + 0.5) for d in doors if d.axis != axis and
                       ((axis == 0 and d.coord in (z0, z1)) or (axis == 1 and d.coord in (x0, x1)))]
            for _ in range(20):
                c = float(rng.uniform(lo + min_side, hi - min_side))
                if not any(a < c < b for a, b in blocked):
                    break
            else:
                continue
            span = (z0, z1) if axis == 0 else (x0, x1)
            a = float(rng.uniform(span[0] + 0.3, span[1] - 0.3 - DOOR_WIDTH))
            doors.append(Door(axis, c, a, a + DOOR_WIDTH))
            rects[idx:idx + 1] = ([(x0, z0, c, z1), (c, z0, x1, z1)] if axis == 0 else
                                  [(x0, z0, x1, c), (x0, c, x1, z1)])
            break
        else:
            break  # nothing left to split
    return rects, doors


def _room_shell(room: Room, doors: list[Door], floor: int, wall: int, ceiling: int) -> list[Part]:
    (x0, z0), (x1, z1) = room.lo, room.hi
    parts = [Part(np.array([x0, -0.05, z0]), np.array([x1, 0.0, z1]), floor, 0.8),
             Part(np.array([x0, WALL_HEIGHT, z0]), np.array([x1, WALL_HEIGHT + 0.05, z1]), ceiling, 1.0)]
    # edges: (axis of the wall, its coordinate, span lo, span hi, inward sign)
    edges = [(0, x0, z0, z1, +1), (0, x1, z0, z1, -1), (1, z0, x0, x1, +1), (1, z1, x0, x1, -1)]
    for axis, c, lo, hi, sign in edges:
        gaps = sorted((max(d.a, lo), min(d.b, hi)) for d in doors
                      if d.axis == axis and abs(d.coord - c) < 1e-9 and d.b > lo and d.a < hi)
        c0, c1 = sorted((c, c + sign * WALL_T))
        pieces, start = [], lo
        for a, b in gaps:
            pieces.append((start, a, 0.0, WALL_HEIGHT))
            pieces.append((a, b, DOOR_HEIGHT, WALL_HEIGHT))  # lintel
            start = b
        pieces.append((start, hi, 0.0, WALL_HEIGHT))
        for a, b, y0, y1 in pieces:
            if b - a < 1e-6:
                continue
            if axis == 0:
                parts.append(Part(np.array([c0, y0, a]), np.array([c1, y1, b]), wall, 0.6))
            else:
                parts.append(Part(np.array([a, y0, c0]), np.array([b, y1, c1]), wall, 0.6))
    return parts


def _footprint(parts: list[Part]) -> tuple[np.ndarray, np.ndarray]:
    lo = np.min([p.lo for p in parts], axis=0)
    hi = np.max([p.hi for p in parts], axis=0)
    return lo, hi


def _overlaps(lo, hi, boxes, margin) -> bool:
    return any(lo[0] < b[1][0] + margin and hi[0] > b[0][0] - margin and
               lo[1] < b[1][1] + margin and hi[1] > b[0][1] - margin for b in boxes)


class _Furnisher:
    """Places furniture in rooms by rejection sampling on footprints."""

    GAP = 0.5  # free space kept between objects (m), so the 0.18 m robot can pass

    def __init__(self, rng, tex, doors):
        self.rng, self.builder = rng, ObjectBuilder(rng, tex)
        self.taken: list[tuple[np.ndarray, np.ndarray]] = []
        for d in doors:  # keep 1.3 m squares around doorways free
            mid = 0.5 * (d.a + d.b)
            c = np.array([d.coord, mid]) if d.axis == 0 else np.array([mid, d.coord])
            self.taken.append((c - 0.65, c + 0.65))
        self.objects: list[tuple[str, list[Part], Room]] = []

    def place(self, room: Room, category: str, tries: int = 40) -> list[Part] | None:
        local = self.builder.build(category if category != "tv" else "tv")
        llo, lhi = _footprint(local)
        for _ in range(tries):
            if category in WALL_CLASSES:
                parts = self._against_wall(room, local, llo, lhi)
            else:
                turns = int(self.rng.integers(0, 4))
                rot = transform_parts(local, turns, np.zeros(3))
                rlo, rhi = _footprint(rot)
                half = 0.5 * (rhi - rlo)
                lo_ok = room.lo + WALL_T + 0.45 + half[[0, 2]]
                hi_ok = room.hi - WALL_T - 0.45 - half[[0, 2]]
                if np.any(hi_ok <= lo_ok):
                    return None
                xz = self.rng.uniform(lo_ok, hi_ok)
                centre = 0.5 * (rlo + rhi)
                parts = transform_parts(local, turns, np.array([xz[0] - centre[0], 0.0, xz[1] - centre[2]]))
            if parts is None:
                continue
            lo, hi = _footprint(parts)
            if not _overlaps(lo[[0, 2]], hi[[0, 2]], self.taken, self.GAP):
                self.taken.append((lo[[0, 2]], hi[[0, 2]]))
                return parts
        return None

    def _against_wall(self, room, local, llo, lhi):
        side = int(self.rng.integers(0, 4))  # 0: wall at z0 (front faces +z), 1: x1, 2: z1, 3: x0
        turns = {0: 0, 1: 3, 2: 2, 3: 1}[side]
        rot = transform_parts(local, turns, np.zeros(3))
        rlo, rhi = _footprint(rot)
        size = rhi - rlo
        (x0, z0), (x1, z1) = room.lo + WALL_T + 0.03, room.hi - WALL_T - 0.03
        if side in (0, 2):
            if x1 - x0 < size[0] + 0.2:
                return None
            x = self.rng.uniform(x0 + 0.1, x1 - size[0] - 0.1)
            z = z0 if side == 0 else z1 - size[2]
        else:
            if z1 - z0 < size[2] + 0.2:
                return None
            z = self.rng.uniform(z0 + 0.1, z1 - size[2] - 0.1)
            x = x1 - size[0] if side == 1 else x0
        return transform_parts(local, turns, np.array([x - rlo[0], 0.0, z - rlo[2]]))


def build_scene(scene_id: str) -> Scene:
    """Build the home ``scene_id`` deterministically from its seed."""
    seed = scene_seed(scene_id)
    rng = np.random.default_rng(np.random.SeedSequence([seed, int(hashlib.md5(b"splatsearch").hexdigest()[:8], 16)]))
    tex = _TextureBank(rng)
    size = rng.uniform([8.0, 6.5], [12.0, 10.0])
    n_rooms = int(rng.integers(3, 6))
    rects, doors = _split_rooms(rng, size, n_rooms)
    names = list(ROOM_CLASS_WEIGHTS)
    order = list(rng.permutation(len(names)))
    rooms = [Room(i, names[order[i % len(names)]], np.array(r[:2]), np.array(r[2:])) for i, r in enumerate(rects)]

    ceiling = tex("ceiling")
    parts: list[Part] = []
    for room in rooms:
        parts += _room_shell(room, doors, tex("floor"), tex("wall"), ceiling)
    part_instance = [0] * len(parts)

    furnisher = _Furnisher(rng, tex, doors)
    objects: list[ObjectInfo] = []
    object_parts: dict[int, list[int]] = {}

    def add(category: str, obj_parts: list[Part], room: Room) -> None:
        oid = len(objects) + 1
        lo, hi = _footprint(obj_parts)
        objects.append(ObjectInfo(oid, category, tuple(map(float, 0.5 * (lo + hi))), tuple(map(float, hi - lo)),
                                  room.room_id, room.name))
        object_parts[oid] = list(range(len(parts), len(parts) + len(obj_parts)))
        parts.extend(obj_parts)
        part_instance.extend([oid] * len(obj_parts))

    for room in rooms:
        weights = ROOM_CLASS_WEIGHTS[room.name]
        cats, w = list(weights), np.array(list(weights.values()))
        area = float(np.prod(room.hi - room.lo))
        for _ in range(int(np.clip(area / 3.0, 3, 8))):
            cat = cats[rng.choice(len(cats), p=w / w.sum())]
            _place(furnisher, room, cat, add)
    return Scene(scene_id, seed, rooms, doors, parts, part_instance, objects, np.stack(tex.images),
                 np.zeros(2), size, object_parts)


def _place(furnisher: _Furnisher, room: Room, cat: str, add) -> None:
    """Place one object of ``cat``; a tv stands on a low cabinet facing the room, a monitor on a table."""
    if cat in ("tv", "monitor"):
        support = furnisher.place(room, "cabinet" if cat == "tv" else "table")
        if support is None:
            return
        add("cabinet" if cat == "tv" else "table", support, room)
        local = furnisher.builder.build(cat)
        turns = _facing(support) if cat == "tv" else int(furnisher.rng.integers(0, 4))
        add(cat, _on_top_of(support, local, turns), room)
        return
    placed = furnisher.place(room, cat)
    if placed is not None:
        add(cat, placed, room)


def _on_top_of(support: list[Part], local: list[Part], turns: int) -> list[Part]:
    """``local`` parts turned by ``turns`` quarter turns and centred on top of ``support``."""
    slo, shi = _footprint(support)
    lo, hi = _footprint(transform_parts(local, turns, np.zeros(3)))
    centre = 0.5 * (slo + shi)
    return transform_parts(local, turns, np.array([centre[0] - 0.5 * (lo[0] + hi[0]), shi[1],
                                                   centre[2] - 0.5 * (lo[2] + hi[2])]))


def _facing(parts: list[Part]) -> int:
    """Quarter turns of a wall object, recovered from where its fit-textured front panels sit."""
    lo, hi = _footprint(parts)
    fronts = [p for p in parts if p.fit]
    if not fronts:
        return 0
    f = 0.5 * (fronts[0].lo + fronts[0].hi) - 0.5 * (lo + hi)
    if abs(f[2]) >= abs(f[0]):
        return 0 if f[2] > 0 else 2
    return 1 if f[0] > 0 else 3


def goal_objects(scene: Scene) -> list[ObjectInfo]:
    return [o for o in scene.objects if o.category in GOAL_CLASSES]


__all__ = ["Scene", "Room", "Door", "build_scene", "parse_scene_id", "scene_seed", "SPLITS", "CLASS_ID",
           "goal_objects"]
