"""Offline inpainting evaluation: does a VCICN checkpoint complete sparse 3DGS renders better than
classical inpainting or none?

For each held-out harvested sample, views 1..N_R are completed by each method (``vcicn``: the
checkpoint's pipeline; ``telea`` / ``ns``: OpenCV's Telea and Navier-Stokes inpainting; ``none``: the
raw render). Against the simulator target: PSNR and SSIM on the masked pixels and on the whole image
(masked SSIM takes its window statistics from masked pixels only). Multi-view consistency: how well
each completed pixel agrees with the neighbouring view's pixel of the same surface point, found with
the known poses and the simulator's depth (:func:`eval.metrics.view_consistency`, dB). The task metric:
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

from splatsearch.errors import UserError
from splatsearch.stats import format_ci, mean_ci95

from .metrics import psnr, ssim, view_consistency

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
            raise UserError("method vcicn needs --checkpoint (a VCICN diffusers folder)")
        out = pipe(renders[None], masks[None], sample.meta.prompt, num_inference_steps=cfg.num_inference_steps,
                   guidance_scale=cfg.guidance_scale, generator=torch.Generator().manual_seed(cfg.seed))
        return out.images[0][1:]
    raise UserError(f"unknown method {method!r}; choose from {METHODS}")


class SceneOracle:
    """What the simulator knows of a harvested sample's embedded home: the goal images of its object,
    rendered from val_hard viewpoints, and the true depth of its views (for the consistency metric)."""

    def __init__(self, cfg: InpaintEvalConfig):
        self.cfg, self._sims, self._goals = cfg, {}, {}

    def _sim(self, sample):
        from splatsearch.sim import make_simulator

        if not str(sample.meta.scene_id).startswith("embedded/"):
            return None
        if sample.meta.scene_id not in self._sims:  # one simulator per home, built once
            self._sims[sample.meta.scene_id] = make_simulator(sample.meta.scene_id)
        return self._sims[sample.meta.scene_id]

    def goal_images(self, sample) -> list[np.ndarray]:
        from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

        key = (sample.meta.scene_id, sample.meta.object_id)
        if key in self._goals:
            return self._goals[key]
        sim = self._sim(sample)
        if sim is None or int(sample.meta.object_id) < 1:
            return []
        obj = sim.object(int(sample.meta.object_id))
        gen = EpisodeGenerator(sim, EpisodeConfig(images_per_goal=self.cfg.goal_images), "val_hard",
                               np.random.default_rng([self.cfg.seed, int(sample.meta.object_id)]))
        imgs = [sim.render(*g.camera()).rgb for g in gen.image_goals(obj)]
        self._goals[key] = imgs
        return imgs

    def depths(self, sample) -> np.ndarray | None:
        """z-depth (N_R - 1, H, W) of views 1..N_R, None outside the embedded homes. Raises if the
        simulator no longer renders the sample's targets (the home changed since the harvest)."""
        sim = self._sim(sample)
        if sim is None:
            return None
        h, w = sample.targets.shape[1:3]
        renders = [sim.render(pose, sample.meta.K, (w, h)) for pose in sample.meta.poses[1:]]
        if not all(np.array_equal(r.rgb, t) for r, t in zip(renders, sample.targets[1:])):
            raise UserError(f"sample {sample.key}: the simulator's views of {sample.meta.scene_id} differ from the "
                             f"sample's targets (harvested by {sample.meta.generator_version}); re-harvest it")
        return np.stack([r.depth for r in renders])

    def close(self) -> None:
        for s in self._sims.values():
            s.close()


def score(views: np.ndarray, sample, goals: list[np.ndarray], depths: np.ndarray | None, matcher) -> dict:
    """The metrics of one method on one sample (views 1..N_R); consistency is nan without ``depths``."""
    targets, masks = sample.targets[1:], sample.masks[1:]
    m = {"psnr_masked": _mean([psnr(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "ssim_masked": _mean([ssim(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "psnr_full": _mean([psnr(v, t) for v, t in zip(views, targets)]),
         "ssim_full": _mean([ssim(v, t) for v, t in zip(views, targets)]),
         "consistency": (view_consistency(views, masks, depths, sample.meta.poses[1:], sample.meta.K)
                         if depths is not None else math.nan)}
    m["goal_matches"] = _mean([max(matcher.correspondences(g, v) for v in views) for g in goals]) if goals else math.nan
    return m


def _mean(xs) -> float:
    xs = [x for x in xs if np.isfinite(x)]
    return float(np.mean(xs)) if xs else math.nan


def grid(sample, completions: dict[str, np.ndarray], scores: dict[str, dict]) -> np.ndarray:
    """Rows: input (missing pixels magenta), mask, each method with its masked PSNR / SSIM, target;
    columns: views 1..N_R with their missing fraction."""
    from splatsearch.grids import labelled_grid, masked_view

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
            mean, *ci = mean_ci95(r[k] for r in mine)
            out["methods"][m][k], out["methods"][m][f"{k}_ci95"] = mean, ci
    return out


def summary_markdown(summary: dict, methods: list[str]) -> str:
    lines = [f"# Inpainting evaluation ({summary['samples']} samples)", "",
             "| method | " + " | ".join(METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    for m in methods:
        s = summary["methods"][m]
        lines.append(f"| {m} | " + " | ".join(format_ci(s[k], s[k + '_ci95']) for k in METRICS) + " |")
    lines += ["", "Masked metrics use only the missing pixels of views 1..N_R (masked SSIM: window statistics from "
              "missing pixels only). consistency (dB): PSNR between each completed pixel and the neighbouring "
              "view's pixel of the same surface point (known poses, simulator depth). goal_matches: SIFT "
              "correspondences with val_hard goal images, max over views. [low, high]: 95% BCa bootstrap "
              "interval over samples."]
    return "\n".join(lines) + "\n"


def evaluate(data: str, out: Path, methods: list[str], pipe, cfg: InpaintEvalConfig, matcher,
             limit: int | None = None, progress: bool = True) -> dict:
    from tqdm import tqdm

    from splatsearch.shards import iter_samples

    out.mkdir(parents=True, exist_ok=True)
    (out / "grids").mkdir(exist_ok=True)
    oracle = SceneOracle(cfg)
    rows = []
    try:
        for n, sample in enumerate(tqdm(iter_samples(data), desc="samples", total=limit, disable=not progress)):
            if limit is not None and n >= limit:
                break
            g, depths = oracle.goal_images(sample), oracle.depths(sample)
            completions = {m: complete(m, sample, pipe, cfg) for m in methods}
            scores = {m: score(views, sample, g, depths, matcher) for m, views in completions.items()}
            rows += [{"key": sample.key, "method": m, **s} for m, s in scores.items()]
            if n < cfg.grid_samples:
                cv2.imwrite(str(out / "grids" / f"{sample.key}.png"), grid(sample, completions, scores)[..., ::-1])
    finally:
        oracle.close()
    if not rows:
        raise UserError(f"no samples in {data}")
    (out / "samples.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    summary = summarize(rows, methods)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(summary_markdown(summary, methods))
    return summary
