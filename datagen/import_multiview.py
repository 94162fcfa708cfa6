"""Import a user's own multi-view image sequences (the paper added 400 people from EgoBody this way,
V.A) into the harvested-sample format, with generated masks.

``FOLDER/<sequence>/*.{png,jpg}``: one sub-folder per object, its images in view order (the first is
view 0, the unmasked reference); an optional ``prompt.txt`` gives the text prompt, else the folder
name up to its first ``_`` is the class. Images are centre-cropped to squares and resized. Views
1.. get free-form masks (random strokes and blobs, as inpainting datasets use) and their renders are
the target with the masked pixels blacked out. Poses are unknown: identity, with ``poses_known``
false in the metadata.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from splatsearch.errors import UserError
from splatsearch.shards import HarvestedSample, SampleMeta
from splatsearch.task import prompt_for

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def free_form_mask(rng: np.random.Generator, size: int, coverage: tuple[float, float] = (0.1, 0.5)) -> np.ndarray:
    """bool (size, size): random thick strokes and ellipses until the coverage target is reached."""
    target = rng.uniform(*coverage)
    mask = np.zeros((size, size), np.uint8)
    while mask.mean() < target:
        if rng.random() < 0.5:
            steps = rng.normal(0, size / 6, size=(int(rng.integers(3, 7)), 2))
            pts = np.cumsum(steps, axis=0) + rng.uniform(0, size, 2)
            cv2.polylines(mask, [pts.astype(np.int32)], False, 1, int(rng.integers(size // 20 + 1, size // 6 + 2)))
        else:
            c = tuple(int(v) for v in rng.uniform(0, size, 2))
            axes = tuple(int(v) for v in rng.uniform(size / 12, size / 4, 2))
            cv2.ellipse(mask, c, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return mask.astype(bool)


def _square(img: np.ndarray, size: int) -> np.ndarray:
    h, w = img.shape[:2]
    s = min(h, w)
    y, x = (h - s) // 2, (w - s) // 2
    return cv2.resize(img[y:y + s, x:x + s], (size, size), interpolation=cv2.INTER_AREA)


def import_sequence(folder: Path, size: int, rng: np.random.Generator) -> HarvestedSample:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if len(files) < 2:
        raise UserError(f"sequence {folder} has {len(files)} images; a sequence needs at least 2 views")
    views = []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise UserError(f"{f} is not a readable image")
        views.append(_square(img[..., ::-1], size))
    targets = np.stack(views)
    masks = np.stack([np.zeros((size, size), bool)] + [free_form_mask(rng, size) for _ in views[1:]])
    renders = targets.copy()
    renders[masks] = 0
    category = folder.name.split("_")[0]
    prompt_file = folder / "prompt.txt"
    prompt = prompt_file.read_text().strip() if prompt_file.exists() else prompt_for(category)
    n = len(views)
    meta = SampleMeta(category, prompt, f"import/{folder.parent.name}", folder.name, np.tile(np.eye(4), (n, 1, 1)),
                      np.array([[size, 0, size / 2], [0, size, size / 2], [0, 0, 1]], np.float64), np.zeros(3),
                      0.0, 0.5, "splatsearch-import-multiview", extra={"poses_known": False,
                                                                        "missing": float(masks[1:].mean())})
    key = "".join(c if c.isalnum() else "_" for c in f"{folder.parent.name}_{folder.name}")
    return HarvestedSample(key, renders, masks, targets, meta)
