"""A small easy home for agent tests: one 5 x 4 m room, two chairs and a plant, real textures."""

from __future__ import annotations

import numpy as np

from splatsearch.sim import EmbeddedSimulator, SimConfig
from splatsearch.sim.base import CameraSpec, ObjectInfo
from splatsearch.sim.objects import ObjectBuilder, transform_parts
from splatsearch.sim.scene import Room, Scene, _footprint, _room_shell, _TextureBank

#: (category, floor position x/z, quarter turns)
OBJECTS = (("chair", (1.2, 1.0), 0), ("chair", (4.0, 3.0), 2), ("plant", (4.2, 0.8), 0))


def small_home() -> Scene:
    rng = np.random.default_rng(3)
    tex = _TextureBank(rng)
    room = Room(0, "office", np.array([0.0, 0.0]), np.array([5.0, 4.0]))
    parts = _room_shell(room, [], tex("floor"), tex("wall"), tex("ceiling"))
    inst, objs, object_parts = [0] * len(parts), [], {}
    builder = ObjectBuilder(rng, tex)
    for oid, (cat, (x, z), turns) in enumerate(OBJECTS, start=1):
        local = transform_parts(builder.build(cat), turns, np.zeros(3))
        lo, hi = _footprint(local)
        placed = transform_parts(local, 0, np.array([x - 0.5 * (lo[0] + hi[0]), 0.0, z - 0.5 * (lo[2] + hi[2])]))
        plo, phi = _footprint(placed)
        object_parts[oid] = list(range(len(parts), len(parts) + len(placed)))
        parts += placed
        inst += [oid] * len(placed)
        objs.append(ObjectInfo(oid, cat, tuple(map(float, 0.5 * (plo + phi))), tuple(map(float, phi - plo)), 0,
                               "office"))
    return Scene("embedded/test/0", 0, [room], [], parts, inst, objs, np.stack(tex.images), np.zeros(2),
                 np.array([5.0, 4.0]), object_parts)


def small_sim(width: int = 160, height: int = 120, max_steps: int = 150) -> EmbeddedSimulator:
    cfg = SimConfig(camera=CameraSpec(width=width, height=height), max_steps=max_steps)
    return EmbeddedSimulator("embedded/test/0", cfg, scene=small_home())
