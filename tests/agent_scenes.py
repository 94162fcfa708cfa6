"""Small easy homes for agent tests: one 5 x 4 m room, two chairs and a plant, real textures; or one
room around a table larger than the agent's old stop disk."""

from __future__ import annotations

import numpy as np

from splatsearch.sim import EmbeddedSimulator, SimConfig
from splatsearch.sim.base import CameraSpec, ObjectInfo
from splatsearch.sim.objects import ObjectBuilder, _box, _legs, transform_parts
from splatsearch.sim.scene import Room, Scene, _footprint, _room_shell, _TextureBank

#: (category, floor position x/z, quarter turns)
OBJECTS = (("chair", (1.2, 1.0), 0), ("chair", (4.0, 3.0), 2), ("plant", (4.2, 0.8), 0))
#: a 2.6 x 1.6 m table in an 8 x 5 m room: a 0.9 m disk around its centre ends inside its footprint
#: plus the planner's obstacle dilation, so no cell of that disk is reachable
LARGE_TABLE = (("table", (5.5, 2.5), 0),)


def large_table(tex) -> list:
    w, d, h = 2.6, 1.6, 0.75
    return _legs(w, d, h - 0.04, 0.06, tex("material")) + [_box(0, h - 0.04, 0, w, 0.04, d, tex("wood"))]


def small_home(objects=OBJECTS, size=(5.0, 4.0), make_parts=None) -> Scene:
    """One office of ``size`` m with ``objects``; ``make_parts(tex)`` builds their parts instead of
    the random :class:`ObjectBuilder` (for a fixed size)."""
    rng = np.random.default_rng(3)
    tex = _TextureBank(rng)
    room = Room(0, "office", np.array([0.0, 0.0]), np.array(size, float))
    parts = _room_shell(room, [], tex("floor"), tex("wall"), tex("ceiling"))
    inst, objs, object_parts = [0] * len(parts), [], {}
    builder = ObjectBuilder(rng, tex)
    for oid, (cat, (x, z), turns) in enumerate(objects, start=1):
        local = transform_parts(make_parts(tex) if make_parts else builder.build(cat), turns, np.zeros(3))
        lo, hi = _footprint(local)
        placed = transform_parts(local, 0, np.array([x - 0.5 * (lo[0] + hi[0]), 0.0, z - 0.5 * (lo[2] + hi[2])]))
        plo, phi = _footprint(placed)
        object_parts[oid] = list(range(len(parts), len(parts) + len(placed)))
        parts += placed
        inst += [oid] * len(placed)
        objs.append(ObjectInfo(oid, cat, tuple(map(float, 0.5 * (plo + phi))), tuple(map(float, phi - plo)), 0,
                               "office"))
    return Scene("embedded/test/0", 0, [room], [], parts, inst, objs, np.stack(tex.images), np.zeros(2),
                 np.array(size, float), object_parts)


def small_sim(width: int = 160, height: int = 120, max_steps: int = 150,
              scene: Scene | None = None) -> EmbeddedSimulator:
    cfg = SimConfig(camera=CameraSpec(width=width, height=height), max_steps=max_steps)
    return EmbeddedSimulator("embedded/test/0", cfg, scene=scene or small_home())


def oracle_agent(cfg, sim=None, **kw):
    """The agent with oracle perception fed by ``sim``'s ground truth (None: an agent that never perceives);
    ``cfg``'s detector and segmenter are set to the oracle."""
    from splatsearch.agent import SplatSearchAgent
    from splatsearch.perception import make_backends
    from splatsearch.sim.base import GroundTruthLog

    cfg.backends.detector = cfg.backends.segmenter = "oracle"
    truth = GroundTruthLog() if sim is None else sim.ground_truth
    return SplatSearchAgent(cfg, make_backends(cfg.backends, ground_truth=truth), **kw)
