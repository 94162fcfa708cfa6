"""Object classes of the embedded homes and their procedural builders.

Every object is a handful of axis-aligned boxes built in a local frame (footprint centred at the
origin, front facing local +z, floor at y = 0) with its own textures, so that instances of one
class differ in shape, proportions, texture and colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Classes placed against a wall, facing into the room.
WALL_CLASSES = ("sofa", "bed", "cabinet", "shelf", "tv")

#: Room types and how strongly each class is drawn in them (semantic context for the value map).
ROOM_CLASS_WEIGHTS = {
    "living room": {"sofa": 3.0, "tv": 2.0, "plant": 2.0, "table": 1.5, "chair": 1.0, "lamp": 1.0, "cabinet": 0.7},
    "office": {"monitor": 3.0, "chair": 2.5, "table": 1.0, "plant": 1.0, "shelf": 1.5},
    "bedroom": {"bed": 3.0, "lamp": 1.5, "cabinet": 1.5, "plant": 1.0, "chair": 1.0, "tv": 1.0},
    "dining room": {"table": 3.0, "chair": 3.0, "plant": 1.5, "cabinet": 1.0, "lamp": 0.5},
}


@dataclass
class Part:
    """One textured box: ``lo``/``hi`` corners (local or world), texture ``layer``; ``fit`` maps the
    texture once across each face (screens, book covers) instead of tiling it at ``uv_scale`` m."""

    lo: np.ndarray
    hi: np.ndarray
    layer: int
    uv_scale: float = 0.5
    fit: bool = False


def _box(cx, y0, cz, sx, sy, sz, layer, uv_scale=0.5, fit=False) -> Part:
    return Part(np.array([cx - sx / 2, y0, cz - sz / 2]), np.array([cx + sx / 2, y0 + sy, cz + sz / 2]),
                layer, uv_scale, fit)


def _legs(w, d, h, t, layer) -> list[Part]:
    return [_box(sx * (w / 2 - t / 2), 0.0, sz * (d / 2 - t / 2), t, h, t, layer)
            for sx in (-1, 1) for sz in (-1, 1)]


class ObjectBuilder:
    """Builds one instance of a class; ``tex(kind)`` allocates a fresh texture layer of that kind."""

    def __init__(self, rng: np.random.Generator, tex):
        self.rng, self.tex = rng, tex

    def u(self, a, b) -> float:
        return float(self.rng.uniform(a, b))

    def build(self, category: str) -> list[Part]:
        return getattr(self, f"_{category}")()

    def _chair(self):
        w, d, h = self.u(0.40, 0.55), self.u(0.40, 0.55), self.u(0.42, 0.50)
        frame, cushion = self.tex("wood"), self.tex("fabric")
        parts = _legs(w, d, h, self.u(0.03, 0.06), frame)
        parts.append(_box(0, h, 0, w, 0.06, d, cushion, 0.3))
        parts.append(_box(0, h + 0.06, -d / 2 + 0.03, w, self.u(0.35, 0.55), 0.05, cushion, 0.3))
        return parts

    def _sofa(self):
        w, d = self.u(1.4, 2.2), self.u(0.8, 1.0)
        fabric, legs = self.tex("fabric"), self.tex("wood")
        arm = self.u(0.12, 0.2)
        seat_h, back_h, arm_h = self.u(0.38, 0.46), self.u(0.75, 0.95), self.u(0.55, 0.7)
        parts = _legs(w, d, 0.08, 0.06, legs)
        parts.append(_box(0, 0.08, 0, w - 2 * arm, seat_h - 0.08, d, fabric, 0.4))
        parts.append(_box(0, 0.08, -d / 2 + 0.1, w, back_h - 0.08, 0.2, fabric, 0.4))
        parts += [_box(s * (w / 2 - arm / 2), 0.08, 0, arm, arm_h - 0.08, d, fabric, 0.4) for s in (-1, 1)]
        return parts

    def _table(self):
        w, d, h = self.u(0.8, 1.6), self.u(0.6, 1.0), self.u(0.72, 0.78)
        top, legs = self.tex("wood"), self.tex("material")
        return _legs(w, d, h - 0.04, self.u(0.04, 0.08), legs) + [_box(0, h - 0.04, 0, w, 0.04, d, top)]

    def _screen_parts(self, w, h, depth, y0):
        bezel, screen = self.tex("material"), self.tex("screen")
        return [_box(0, y0, 0, w, h, depth, bezel, 0.3),
                _box(0, y0 + 0.03, depth / 2 + 0.004, w - 0.06, h - 0.06, 0.008, screen, fit=True)]

    def _tv(self):
        w = self.u(0.8, 1.3)
        h = w * self.u(0.55, 0.62)
        return [_box(0, 0, 0, 0.3, 0.05, 0.2, self.tex("material"))] + self._screen_parts(w, h, 0.06, 0.05)

    def _monitor(self):
        w = self.u(0.45, 0.65)
        h = w * self.u(0.55, 0.65)
        stand = self.tex("material")
        neck = self.u(0.08, 0.16)
        return ([_box(0, 0, 0, 0.22, 0.02, 0.16, stand), _box(0, 0.02, -0.03, 0.04, neck, 0.03, stand)]
                + self._screen_parts(w, h, 0.03, 0.02 + neck))

    def _plant(self):
        pot, leaf = self.tex("material"), self.tex("leaf")
        s, ph = self.u(0.25, 0.4), self.u(0.25, 0.4)
        parts = [_box(0, 0, 0, s, ph, s, pot, 0.2)]
        y = ph
        for _ in range(int(self.rng.integers(3, 7))):
            sz = self.u(0.22, 0.45)
            off = self.rng.uniform(-0.08, 0.08, size=2)
            parts.append(_box(off[0], y - 0.05, off[1], sz, sz * self.u(0.6, 1.0), sz, leaf, 0.25))
            y += sz * 0.5
        return parts

    def _bed(self):
        w, d = self.u(1.2, 1.8), self.u(1.9, 2.1)
        frame, sheet, pillow = self.tex("wood"), self.tex("fabric"), self.tex("fabric")
        parts = [_box(0, 0, 0, w, 0.3, d, frame), _box(0, 0.3, 0.02, w - 0.04, 0.2, d - 0.08, sheet, 0.5),
                 _box(0, 0, -d / 2 + 0.04, w, self.u(0.8, 1.1), 0.08, frame)]
        parts += [_box(s * w / 4, 0.5, -d / 2 + 0.3, w / 2 - 0.1, 0.12, 0.35, pillow, 0.3) for s in (-1, 1)]
        return parts

    def _cabinet(self, w=None):
        w = w or self.u(0.6, 1.2)
        d, h = self.u(0.4, 0.5), self.u(0.5, 1.0)
        body, front = self.tex("wood"), self.tex("photo" if self.rng.random() < 0.5 else "material")
        n = int(self.rng.integers(1, 4))
        parts = [_box(0, 0, 0, w, h, d, body)]
        parts += [_box(-w / 2 + (i + 0.5) * w / n, 0.05, d / 2 + 0.01, w / n - 0.04, h - 0.1, 0.02, front, fit=True)
                  for i in range(n)]
        return parts

    def _shelf(self):
        w, d, h = self.u(0.8, 1.2), 0.32, self.u(1.5, 2.0)
        wood = self.tex("wood")
        parts = [_box(s * (w / 2 - 0.02), 0, 0, 0.04, h, d, wood) for s in (-1, 1)]
        n = int(self.rng.integers(3, 6))
        for i in range(n + 1):
            y = i * (h - 0.03) / n
            parts.append(_box(0, y, 0, w, 0.03, d, wood))
            if i < n:
                books = self.tex("photo")
                bw = self.u(0.3, w - 0.1)
                parts.append(_box(self.u(-(w - bw) / 2 + 0.05, (w - bw) / 2 - 0.05), y + 0.03, 0.02, bw,
                                  self.u(0.15, (h - 0.03) / n - 0.05), d - 0.08, books, fit=True))
        return parts

    def _lamp(self):
        metal, shade = self.tex("material"), self.tex("fabric")
        h = self.u(1.3, 1.7)
        sw = self.u(0.3, 0.45)
        return [_box(0, 0, 0, 0.28, 0.03, 0.28, metal), _box(0, 0.03, 0, 0.04, h - 0.3, 0.04, metal),
                _box(0, h - 0.35, 0, sw, 0.35, sw, shade, 0.3)]


def transform_parts(parts: list[Part], quarter_turns: int, offset: np.ndarray) -> list[Part]:
    """Rotate local parts by ``quarter_turns`` x 90 deg about +y (front +z -> +x -> -z -> -x) and move them."""
    out = []
    for p in parts:
        corners = np.array([p.lo, p.hi])
        x, z = corners[:, 0].copy(), corners[:, 2].copy()
        for _ in range(quarter_turns % 4):
            x, z = z, -x
        lo = np.array([x.min(), corners[0, 1], z.min()]) + offset
        hi = np.array([x.max(), corners[1, 1], z.max()]) + offset
        out.append(Part(lo, hi, p.layer, p.uv_scale, p.fit))
    return out

