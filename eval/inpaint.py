"""Offline inpainting evaluation: does a VCICN checkpoint complete sparse 3DGS renders better than
classical inpainting or none?

For each held-out harvested sample, views 1..N_R are completed by each method (``vcicn``: the
checkpoint's pipeline; ``telea`` / ``ns``: OpenCV's Telea and Navier-Stokes inpainting; ``none``: the
raw render). Against the simulator target: PSNR and SSIM on the masked pixels and on the whole image.
Multi-view consistency: mean E(v_i, v_i+1) between neighbouring completed views. The task metric:
E(I^g, v_i) between the object's goal images (rendered from val_hard viewpoints) and the completed
views, max over views (what FEM uses), averaged over goal images.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from splatsearch.stats import mean_ci95

from .metrics import psnr, ssim

METHODS = ("vcicn", "telea", "ns", "none")
METRICS = ("psnr_masked", "ssim_masked", "psnr_full", "ssim_full", "consistency", "goal_matches")


@dataclass
class InpaintEvalConfig:
    num_inference_steps: int = 20
    guidance_scale: float = 1.0
    inpaint_radius: int = 3  # OpenCV inpainting radius, pixels
    goal_images: int = 2  # val_hard goal images rendered per object
    grid_samples: int = 4
    seed: int = 0


def complete(method: str, sample, pipe, cfg: InpaintEvalConfig) -> np.ndarray:
    """Views 1..N_R of ``sample`` completed by ``method``: (N_R - 1, H, W, 3) uint8."""
    renders, masks = sample.renders, sample.masks
    if method == "none":
        return renders[1:].copy()
    if method in ("telea", "ns"):
        flag = cv2.INPAINT_TELEA if method == "telea" else cv2.INPAINT_NS
        return np.stack([cv2.inpaint(r, m.astype(np.uint8) * 255, cfg.inpaint_radius, flag)
                         for r, m in zip(renders[1:], masks[1:])])
    if method == "vcicn":
        import torch

        if pipe is None:
            raise ValueError("method vcicn needs --checkpoint (a VCICN diffusers folder)")
        out = pipe(renders[None], masks[None], sample.meta.prompt, num_inference_steps=cfg.num_inference_steps,
                   guidance_scale=cfg.guidance_scale, generator=torch.Generator().manual_seed(cfg.seed))
        return out.images[0][1:]
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


class GoalImages:
    """The goal images of a harvested sample's object, rendered from val_hard viewpoints (embedded homes)."""

    def __init__(self, cfg: InpaintEvalConfig):
        self.cfg, self._sims, self._cache = cfg, {}, {}

    def __call__(self, sample) -> list[np.ndarray]:
        from splatsearch.sim import EmbeddedSimulator
        from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

        key = (sample.meta.scene_id, sample.meta.object_id)
        if key in self._cache:
            return self._cache[key]
        if not str(sample.meta.scene_id).startswith("embedded/") or int(sample.meta.object_id) < 1:
            return []
        sim = self._sims.setdefault(sample.meta.scene_id, EmbeddedSimulator(sample.meta.scene_id))
        obj = sim.scene.object(int(sample.meta.object_id))
        gen = EpisodeGenerator(sim, EpisodeConfig(images_per_goal=self.cfg.goal_images), "val_hard",
                               np.random.default_rng([self.cfg.seed, int(sample.meta.object_id)]))
        imgs = [sim.render(g.pose_c2w(), g.intrinsics(), (g.image_dimensions[1], g.image_dimensions[0])).rgb
                for g in gen.image_goals(obj)]
        self._cache[key] = imgs
        return imgs

    def close(self) -> None:
        for s in self._sims.values():
            s.close()


def score(views: np.ndarray, sample, goals: list[np.ndarray], matcher) -> dict:
    """The metrics of one method on one sample (views 1..N_R)."""
    targets, masks = sample.targets[1:], sample.masks[1:]
    m = {"psnr_masked": _mean([psnr(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "ssim_masked": _mean([ssim(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "psnr_full": _mean([psnr(v, t) for v, t in zip(views, targets)]),
         "ssim_full": _mean([ssim(v, t) for v, t in zip(views, targets)]),
         "consistency": _mean([matcher.correspondences(a, b) for a, b in zip(views[:-1], views[1:])])}
    m["goal_matches"] = _mean([max(matcher.correspondences(g, v) for v in views) for g in goals]) if goals else math.nan
    return m


def _mean(xs) -> float:
    xs = [x for x in xs if np.isfinite(x)]
    return float(np.mean(xs)) if xs else math.nan


def grid(sample, completions: dict[str, np.ndarray], scores: dict[str, dict]) -> np.ndarray:
    """Rows: input (missing pixels magenta), mask, each method with its masked PSNR / SSIM, target;
    columns: views 1..N_R with their missing fraction."""
    from datagen.grids import labelled_grid, masked_view

    masks = sample.masks[1:]
    rows = [[masked_view(r, m) for r, m in zip(sample.renders[1:], masks)],
            [np.repeat(m[..., None].astype(np.uint8) * 255, 3, axis=2) for m in masks]]
    rows += [list(v) for v in completions.values()] + [list(sample.targets[1:])]
    labels = [["input", "(3DGS map)"], ["mask", "(white:", "missing)"]]
    labels += [[m, f"PSNR_m {scores[m]['psnr_masked']:.1f}", f"SSIM_m {scores[m]['ssim_masked']:.2f}"]
               for m in completions]
    labels.append(["target", "(simulator)"])
    cols = [[f"view {i + 1}", f"{m.mean():.0%} missing"] for i, m in enumerate(masks)]
    return labelled_grid(rows, labels, cols, f"{sample.key} ({sample.meta.object_class}). Magenta: missing pixels "
                         "to inpaint. PSNR_m (dB) / SSIM_m: on the missing pixels, mean over the row's views.")


def summarize(rows: list[dict], methods: list[str]) -> dict:
    out = {"methods": {}, "samples": len({r["key"] for r in rows})}
    for m in methods:
        mine = [r for r in rows if r["method"] == m]
        out["methods"][m] = {}
        for k in METRICS:
            mean, ci = mean_ci95(r[k] for r in mine)
            out["methods"][m][k], out["methods"][m][f"{k}_ci95"] = mean, ci
    return out


def summary_markdown(summary: dict, methods: list[str]) -> str:
    lines = [f"# Inpainting evaluation ({summary['samples']} samples)", "",
             "| method | " + " | ".join(METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    for m in methods:
        s = summary["methods"][m]
        lines.append(f"| {m} | " + " | ".join(f"{s[k]:.3f} ± {s[k + '_ci95']:.3f}" for k in METRICS) + " |")
    lines += ["", "Masked metrics use only the missing pixels of views 1..N_R; ± is the half-width of a 95% "
              "confidence interval over samples. goal_matches: SIFT correspondences with val_hard goal images, "
              "max over views."]
    return "\n".join(lines) + "\n"


def evaluate(data: str, out: Path, methods: list[str], pipe, cfg: InpaintEvalConfig, matcher,
             limit: int | None = None, progress: bool = True) -> dict:
    from tqdm import tqdm

    from datagen.shards import iter_samples

    out.mkdir(parents=True, exist_ok=True)
    (out / "grids").mkdir(exist_ok=True)
    goals = GoalImages(cfg)
    rows = []
    try:
        for n, sample in enumerate(tqdm(iter_samples(data), desc="samples", total=limit, disable=not progress)):
            if limit is not None and n >= limit:
                break
            g = goals(sample)
            completions = {m: complete(m, sample, pipe, cfg) for m in methods}
            scores = {m: score(views, sample, g, matcher) for m, views in completions.items()}
            rows += [{"key": sample.key, "method": m, **s} for m, s in scores.items()]
            if n < cfg.grid_samples:
                cv2.imwrite(str(out / "grids" / f"{sample.key}.png"), grid(sample, completions, scores)[..., ::-1])
    finally:
        goals.close()
    if not rows:
        raise ValueError(f"no samples in {data}")
    (out / "samples.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    summary = summarize(rows, methods)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(summary_markdown(summary, methods))
    return summary
