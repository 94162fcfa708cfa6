"""Per-instance textures for the embedded homes: real photographs shipped in scikit-image's wheel,
cropped, colour-shifted and mixed with procedural patterns, so that every instance looks its own
and SIFT finds features on furniture, walls and floors. Deterministic for a given generator.
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

TEX_SIZE = 128

#: Photographs inside scikit-image's wheel (no download): grey ones are tinted.
PHOTOS = ("astronaut.png", "coffee.png", "chelsea.png", "rocket.jpg", "hubble_deep_field.jpg",
          "retina.jpg", "ihc.png", "motorcycle_left.png", "logo.png", "camera.png", "coins.png",
          "moon.png", "page.png", "text.png", "horse.png", "cell.png", "microaneurysms.png")
MATERIALS = ("brick.png", "grass.png", "gravel.png")


@functools.cache
def _skimage_image(name: str) -> np.ndarray:
    import skimage.data

    path = Path(skimage.data.__file__).parent / name
    if not path.is_file():
        raise FileNotFoundError(f"texture source {path} is missing: reinstall scikit-image")
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _crop(rng: np.random.Generator, name: str, size: int = TEX_SIZE) -> np.ndarray:
    im = _skimage_image(name)
    h, w = im.shape[:2]
    side = int(rng.uniform(0.25, 0.8) * min(h, w))
    y, x = rng.integers(0, h - side + 1), rng.integers(0, w - side + 1)
    return cv2.resize(im[y:y + side, x:x + side], (size, size), interpolation=cv2.INTER_AREA)


def _tint(img: np.ndarray, color: np.ndarray, amount: float) -> np.ndarray:
    grey = img.astype(np.float32).mean(axis=2, keepdims=True) / 255.0
    tinted = grey * color[None, None, :]
    return np.clip((1 - amount) * img + amount * tinted, 0, 255).astype(np.uint8)


def _pattern(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """A procedural pattern with sharp structure (stripes, checks, plaid, dots, noise blobs)."""
    c1, c2 = rng.uniform(20, 235, size=3), rng.uniform(20, 235, size=3)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    kind = rng.integers(0, 5)
    period = rng.uniform(8, 32)
    if kind == 0:  # stripes at an angle
        a = rng.uniform(0, np.pi)
        m = (np.sin((x * np.cos(a) + y * np.sin(a)) * 2 * np.pi / period) > 0)
    elif kind == 1:  # checks
        m = ((x // period).astype(int) + (y // period).astype(int)) % 2 == 0
    elif kind == 2:  # plaid
        m = (np.sin(x * 2 * np.pi / period) > 0.3) ^ (np.sin(y * 2 * np.pi / (period * 1.3)) > 0.3)
    elif kind == 3:  # dots
        m = ((x % period - period / 2) ** 2 + (y % period - period / 2) ** 2) < (period / 3.2) ** 2
    else:  # blobby noise
        noise = rng.standard_normal((size // 8, size // 8)).astype(np.float32)
        m = cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC) > 0
    img = np.where(m[..., None], c1, c2)
    img += rng.normal(0, 8, size=img.shape)  # grain, so flat areas still have some texture
    return np.clip(img, 0, 255).astype(np.uint8)


def _wood(rng: np.random.Generator, size: int = TEX_SIZE) -> np.ndarray:
    """Floor planks: rows of boards with grain and seams."""
    base = rng.uniform(80, 200, size=3) * np.array([1.0, 0.75, 0.5])
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    board = (y // 16).astype(int)
    offset = rng.uniform(0, size, size=board.max() + 1)[board]
    grain = np.sin((x + offset) * 0.3 + np.sin(y * 0.5) * 2) * 12
    shade = rng.uniform(-25, 25, size=board.max() + 1)[board]
    img = base[None, None, :] + (grain + shade)[..., None]
    img[(y % 16) < 1.5] *= 0.45  # seams between boards
    img[((x + offset) % size) < 1.5] *= 0.5
    return np.clip(img, 0, 255).astype(np.uint8)


def make_texture(rng: np.random.Generator, kind: str) -> np.ndarray:
    """One (TEX_SIZE, TEX_SIZE, 3) uint8 texture for ``kind`` in {screen, photo, fabric, wood,
    material, floor, wall, ceiling, leaf}."""
    color = rng.uniform(60, 255, size=3)
    if kind == "screen":  # tv/monitor content: a photograph, barely tinted
        return _crop(rng, PHOTOS[rng.integers(0, 9)])
    if kind == "photo":
        return _tint(_crop(rng, PHOTOS[rng.integers(0, len(PHOTOS))]), color, rng.uniform(0.2, 0.7))
    if kind == "fabric":
        mix = rng.uniform(0.2, 0.6)
        return np.clip((1 - mix) * _pattern(rng) + mix * _crop(rng, PHOTOS[rng.integers(0, len(PHOTOS))]),
                       0, 255).astype(np.uint8)
    if kind in ("wood", "floor"):
        return _wood(rng) if rng.random() < 0.6 else _tint(_crop(rng, MATERIALS[rng.integers(0, 3)]),
                                                            color, 0.7)
    if kind == "leaf":
        return _tint(_crop(rng, "grass.png"), np.array([60, 170, 60]) * rng.uniform(0.7, 1.3), 0.85)
    if kind == "wall":
        pat = _pattern(rng)
        return np.clip(0.55 * pat + 0.45 * color, 0, 255).astype(np.uint8)
    if kind == "ceiling":
        return _tint(_crop(rng, "gravel.png"), np.array([235, 235, 230]), 0.9)
    if kind == "material":
        return _tint(_crop(rng, MATERIALS[rng.integers(0, 3)]), color, 0.6)
    raise ValueError(f"unknown texture kind {kind!r}")
