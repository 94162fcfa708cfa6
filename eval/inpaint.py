"""Offline inpainting evaluation: does a VCICN checkpoint complete sparse 3DGS renders better than
classical inpainting or none, and does it change what FEM decides?

For each held-out harvested sample, views 1..N_R are completed by each method (``vcicn``: the checkpoint's
pipeline; ``telea`` / ``ns``: OpenCV's Telea and Navier-Stokes inpainting; ``view0``: each hole takes view 0's
pixel at the same image position, what the reference holds where the holes are without any correspondence (the
views are centred on the object); ``view0_warp``: Telea's fill, with view 0's pixel wherever view 0 sees the
hole's surface point (the simulator's depth and the known poses: a bound on what copying from the reference can
add); ``none``: the raw render). Against the simulator target: PSNR and SSIM on
the masked pixels and on the whole image (masked SSIM takes its window statistics from masked pixels only).
Multi-view consistency: how well each completed pixel agrees with the neighbouring view's pixel of the same
surface point, found with the known poses and the simulator's depth (:func:`splatsearch.image_metrics.view_consistency`,
dB).

The task metrics are FEM's (paper IV.E), with the matcher, colour gate and tau_m of an agent preset
(``agent``, the full agent's by default): s_max = max_i E(I^g, v_i) over views 0..N_R (view 0 the
observation, as harvested; 1..N_R completed), each view's E read inside the object's true mask.
``goal_matches`` is s_max against the object's own goal images, rendered from val_hard viewpoints
(mean over them) and ``goal_matched`` the share of those with s_max >= tau_m; ``rival_*`` the same against
the goal images of the nearest other instance of the object's class in its home (a completion that
raises those makes false positives). :func:`paired_with` compares each method with ``none`` sample by sample.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from splatsearch.errors import UserError
from splatsearch.image_metrics import correspondences, psnr, ssim, view_consistency
from splatsearch.stats import format_ci, mean_ci95, paired_difference_ci95

METHODS = ("vcicn", "vae", "telea", "ns", "view0", "view0_warp", "none")
METRICS = ("psnr_masked", "ssim_masked", "psnr_full", "ssim_full", "consistency", "goal_matches", "goal_matched",
           "rival_matches", "rival_matched")
PAIRED = ("goal_matches", "goal_matched", "rival_matches", "rival_matched")  # compared with "none", sample by sample


@dataclass
class InpaintEvalConfig:
    agent: str = "splatsearch"  # the agent preset whose VCICN settings and FEM (matcher, colour gate, tau_m) are used
    num_inference_steps: int | None = None  # None: the agent's (vcicn.num_inference_steps); MVInpainter runs 50
    guidance_scale: float | None = None  # None: the agent's (vcicn.guidance_scale)
    inpaint_radius: int = 3  # OpenCV inpainting radius, pixels
    goal_images: int = 2  # val_hard goal images rendered per object
    ref_kv: bool | None = None  # None: as the checkpoint was saved; false: Ref-KV off (does VCICN copy view 0?)
    # None: the harvested masks; N: also mask the object in views 1.. (its stored mask dilated by N px), so that
    # only view 0 shows it, as the trainer's --object_mask_prob 1 does (a test of Ref-KV)
    object_mask_dilation: int | None = None
    # true: each sample's view 0 (the reference) is the previous sample's, another object, so that the fills can only
    # be right without it: does VCICN use view 0 at all, through Ref-KV or the motion modules? Read its
    # masked PSNR only: the goal_* and rival_* columns then score the other object's view 0 too
    swap_reference: bool = False
    grid_samples: int = 4  # samples drawn in the picture of completions
    seed: int = 0  # the diffusion noise's seed


def cover_object(sample, dilation: int):
    """``sample`` with its object masked in views 1.. (:func:`splatsearch.vcicn.data.object_masks`, every view) and the
    renders black there, as the harvest leaves missing pixels."""
    from splatsearch.vcicn.data import SequenceTransform, object_masks

    tf = SequenceTransform(sample.renders.shape[1], sample.num_views, object_mask_prob=1.0,
                           object_mask_dilation=dilation)
    covered = object_masks(sample, tf, np.random.default_rng(0))
    covered[0] = False
    masks = sample.masks | covered
    return dataclasses.replace(sample, masks=masks, renders=np.where(masks[..., None], 0, sample.renders).astype(
        np.uint8))


def swapped_references(samples):
    """``samples`` with each one's view 0 replaced by the previous sample's (the first takes the second's);
    views 1.., their masks and the targets stay the sample's own."""
    def swap(sample, other):
        if other.renders.shape[1:] != sample.renders.shape[1:]:
            raise UserError(f"swap_reference: samples {sample.key} and {other.key} differ in size "
                            f"({sample.renders.shape[1:3]} vs {other.renders.shape[1:3]}); use one harvest")
        renders = sample.renders.copy()
        renders[0] = other.renders[0]
        return dataclasses.replace(sample, renders=renders)

    it = iter(samples)
    first, second = next(it, None), next(it, None)
    if first is None:
        return
    if second is None:
        raise UserError("swap_reference needs at least 2 samples")
    yield swap(first, second)
    yield swap(second, first)
    previous = second
    for sample in it:
        yield swap(sample, previous)
        previous = sample


def complete(method: str, sample, pipe, cfg: InpaintEvalConfig, depths: np.ndarray | None = None) -> np.ndarray:
    """Views 1..N_R of ``sample`` completed by ``method``: (N_R - 1, H, W, 3) uint8. ``depths``: the true
    z-depth of views 0..N_R, which ``view0_warp`` needs."""
    renders, masks = sample.renders, sample.masks
    if method == "none":
        return renders[1:].copy()
    if method == "view0_warp":
        if depths is None:
            raise UserError(f"method view0_warp needs the simulator's depth of sample {sample.key}'s views: it runs "
                            "on harvests of the embedded homes only")
        out, poses, K = complete("telea", sample, pipe, cfg), sample.meta.poses, sample.meta.K
        for i in range(1, len(renders)):
            v, u, qv, qu = correspondences(masks[i], depths[i], poses[i], depths[0], poses[0], K)
            out[i - 1][v, u] = renders[0][qv, qu]
        return out
    if method in ("telea", "ns"):
        flag = cv2.INPAINT_TELEA if method == "telea" else cv2.INPAINT_NS
        return np.stack([cv2.inpaint(r, m.astype(np.uint8) * 255, cfg.inpaint_radius, flag)
                         for r, m in zip(renders[1:], masks[1:])])
    if method == "view0":
        return np.where(masks[1:, ..., None], renders[0][None], renders[1:])
    if method == "vcicn":
        import torch

        if pipe is None:
            raise UserError("method vcicn needs --checkpoint (a VCICN diffusers folder)")
        out = pipe(renders[None], masks[None], sample.meta.prompt, num_inference_steps=cfg.num_inference_steps,
                   guidance_scale=cfg.guidance_scale, generator=torch.Generator().manual_seed(cfg.seed))
        return out.images[0][1:]
    if method == "vae":  # the ceiling: the targets through VCICN's VAE, pasted into the holes as VCICN's output is
        if pipe is None:
            raise UserError("method vae needs --checkpoint (a VCICN diffusers folder): it is that VCICN's VAE")
        return np.where(masks[1:, ..., None], pipe.reconstruct(sample.targets[None])[0][1:], renders[1:])
    raise UserError(f"unknown method {method!r}; choose from {METHODS}")


@dataclass
class GoalImage:
    """One goal image I^g of an object with its true mask, as the simulator renders it."""

    rgb: np.ndarray   # (H, W, 3) uint8
    mask: np.ndarray  # (H, W) bool: the object
    fem_inputs: tuple | None = field(default=None, repr=False)  # its features and appearance, once computed


class SceneOracle:
    """What the simulator knows of a harvested sample's embedded home: goal images of its object and of
    the nearest other instance of its class, rendered from val_hard viewpoints, and the true depth and
    object mask of its views."""

    def __init__(self, cfg: InpaintEvalConfig):
        self.cfg, self._sims, self._goals = cfg, {}, {}

    def _sim(self, sample):
        from splatsearch.sim import make_simulator

        if not str(sample.meta.scene_id).startswith("embedded/"):
            return None
        if sample.meta.scene_id not in self._sims:  # one simulator per home, built once
            self._sims[sample.meta.scene_id] = make_simulator(sample.meta.scene_id)
        return self._sims[sample.meta.scene_id]

    def goal_images(self, sample, object_id: int | None = None) -> list[GoalImage]:
        """Goal images of ``object_id`` (default: the sample's object) in the sample's home."""
        from splatsearch.sim.episode_generation import EpisodeConfig, EpisodeGenerator

        sim = self._sim(sample)
        object_id = int(sample.meta.object_id) if object_id is None else object_id
        key = (sample.meta.scene_id, object_id)
        if key not in self._goals:
            imgs = []
            if sim is not None and object_id >= 1:
                gen = EpisodeGenerator(sim, EpisodeConfig(images_per_goal=self.cfg.goal_images), "val_hard",
                                       np.random.default_rng([self.cfg.seed, object_id]))
                renders = [sim.render(*g.camera()) for g in gen.image_goals(sim.object(object_id))]
                imgs = [GoalImage(r.rgb, r.instance == object_id) for r in renders]
            self._goals[key] = imgs
        return self._goals[key]

    def rival(self, sample) -> int | None:
        """The nearest other instance of the sample's class in its home (None: there is none)."""
        sim = self._sim(sample)
        if sim is None or int(sample.meta.object_id) < 1:
            return None
        me = sim.object(int(sample.meta.object_id))
        others = [o for o in sim.objects() if o.category == me.category and o.object_id != me.object_id]
        if not others:
            return None
        return min(others, key=lambda o: float(np.linalg.norm(np.subtract(o.center, me.center)))).object_id

    def views(self, sample) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
        """z-depth (N_R, H, W) and the object's mask (N_R, H, W) in views 0..N_R; (None, None) outside the
        embedded homes. Raises if the simulator no longer renders the sample's targets (the home changed
        since the harvest)."""
        sim = self._sim(sample)
        if sim is None:
            return None, None
        h, w = sample.targets.shape[1:3]
        renders = [sim.render(pose, sample.meta.K, (w, h)) for pose in sample.meta.poses]
        if not all(np.array_equal(r.rgb, t) for r, t in zip(renders[1:], sample.targets[1:])):
            raise UserError(f"sample {sample.key}: the simulator's views of {sample.meta.scene_id} differ from the "
                             f"sample's targets (harvested by {sample.meta.generator_version}); re-harvest it")
        return (np.stack([r.depth for r in renders]),
                np.stack([r.instance == int(sample.meta.object_id) for r in renders]))

    def close(self) -> None:
        for s in self._sims.values():
            s.close()


class GoalScorer:
    """FEM's s_max (paper IV.E) of an object's views against goal images, with an agent preset's matcher,
    colour gate and tau_m; each goal's features are computed once."""

    def __init__(self, agent_preset: str = "splatsearch"):
        from splatsearch.agents import load_agent_config
        from splatsearch.perception.factories import make_matcher

        agent = load_agent_config(agent_preset)
        self.fem, self.dilate_px = agent.fem, agent.nvsm.object_mask_dilate_px
        self.matcher = make_matcher(agent.backends.matcher, agent.backends.matcher_path, agent.backends)

    def s_max(self, goals: list[GoalImage], views, object_masks) -> list[int]:
        """s_max of ``views`` (N, H, W, 3) uint8 against each goal; ``object_masks`` (N, H, W) bool, grown
        as the agent grows NVSM's projected masks."""
        from splatsearch.fem import goal_features, object_appearance, object_score
        from splatsearch.perception.base import dilate_mask

        masks = [dilate_mask(m, self.dilate_px) for m in object_masks]
        out = []
        for g in goals:
            if g.fem_inputs is None:
                g.fem_inputs = (goal_features(g.rgb, self.matcher, g.mask if self.fem.on_object else None),
                                object_appearance(g.rgb, g.mask) if self.fem.appearance_min > 0 else None)
            features, appearance = g.fem_inputs
            out.append(object_score(g.rgb, views, self.matcher, self.fem, masks, features, appearance).s_max)
        return out


def score(views: np.ndarray, sample, truth: tuple, goals: tuple[list, list], scorer: GoalScorer | None) -> dict:
    """The metrics of one method on one sample: ``views`` its views 1..N_R; ``truth`` the depth and object
    masks of views 0..N_R (or Nones); ``goals`` the object's and its rival's goal images. Consistency and
    the FEM metrics are nan where the truth or the goals are missing."""
    targets, masks = sample.targets[1:], sample.masks[1:]
    depths, object_masks = truth
    m = {"psnr_masked": _mean([psnr(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "ssim_masked": _mean([ssim(v, t, k) for v, t, k in zip(views, targets, masks)]),
         "psnr_full": _mean([psnr(v, t) for v, t in zip(views, targets)]),
         "ssim_full": _mean([ssim(v, t) for v, t in zip(views, targets)]),
         "consistency": (view_consistency(views, masks, depths[1:], sample.meta.poses[1:], sample.meta.K)
                         if depths is not None else math.nan)}
    fem_views = np.concatenate([sample.renders[:1], views])
    for name, g in zip(("goal", "rival"), goals):
        s = scorer.s_max(g, fem_views, object_masks) if g and scorer is not None and object_masks is not None else []
        m[f"{name}_matches"] = _mean(s)
        m[f"{name}_matched"] = _mean([x >= scorer.fem.tau_m for x in s])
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
    if "none" in methods:
        out["paired_with_none"] = {m: paired_with(rows, m) for m in methods if m != "none"}
    return out


def paired_with(rows: list[dict], method: str, baseline: str = "none") -> dict:
    """``method`` against ``baseline`` on the samples where both have a value, for each of :data:`PAIRED`:
    the mean difference with its paired-bootstrap 95% interval, the number of pairs, and the shares of
    pairs that ``method`` raises and lowers."""
    by = {(r["key"], r["method"]): r for r in rows}
    out = {}
    for k in PAIRED:
        pairs = [(by[key, method][k], by[key, baseline][k]) for key, m in by if m == method and (key, baseline) in by]
        pairs = np.array([p for p in pairs if np.isfinite(p).all()], np.float64).reshape(-1, 2)
        d = paired_difference_ci95(pairs[:, 0], pairs[:, 1])
        n = len(pairs)
        out[k] = {"difference": d.mean, "ci95": [d.low, d.high], "n": n,
                  "raised": float(np.mean(pairs[:, 0] > pairs[:, 1])) if n else math.nan,
                  "lowered": float(np.mean(pairs[:, 0] < pairs[:, 1])) if n else math.nan}
    return out


def summary_markdown(summary: dict, methods: list[str]) -> str:
    lines = [f"# Inpainting evaluation ({summary['samples']} samples)", "",
             "| method | " + " | ".join(METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    for m in methods:
        s = summary["methods"][m]
        lines.append(f"| {m} | " + " | ".join(format_ci(s[k], s[k + '_ci95']) for k in METRICS) + " |")
    lines += ["", "Masked metrics use only the missing pixels of views 1..N_R (masked SSIM: window statistics from "
              "missing pixels only). consistency (dB): PSNR between each completed pixel and the neighbouring "
              "view's pixel of the same surface point (known poses, simulator depth). goal_matches: FEM's s_max "
              "(the agent preset's matcher and colour gate, max over views 0..N_R) against the object's val_hard "
              "goal images; goal_matched: the share of them with s_max >= tau_m; rival_*: the same against the "
              "goal images of the nearest other instance of its class. [low, high]: 95% BCa bootstrap interval "
              "over samples."]
    if "paired_with_none" in summary:
        lines += ["", "Against `none`, sample by sample: the mean difference with its paired-bootstrap 95% interval, "
                  "and the shares of samples where the method raises and lowers the value.", "",
                  "| method | metric | difference | n | raised | lowered |", "|---|---|---|---|---|---|"]
        for m, paired in summary["paired_with_none"].items():
            for k, d in paired.items():
                lines.append(f"| {m} | {k} | {format_ci(d['difference'], d['ci95'])} | {d['n']} | "
                             f"{d['raised']:.3f} | {d['lowered']:.3f} |")
    return "\n".join(lines) + "\n"


def evaluate(data: str, out: Path, methods: list[str], pipe, cfg: InpaintEvalConfig, scorer: GoalScorer | None,
             limit: int | None = None, progress: bool = True) -> dict:
    from tqdm import tqdm

    from splatsearch.shards import iter_samples

    out.mkdir(parents=True, exist_ok=True)
    (out / "grids").mkdir(exist_ok=True)
    oracle = SceneOracle(cfg)
    rows = []
    samples = swapped_references(iter_samples(data)) if cfg.swap_reference else iter_samples(data)
    try:
        for n, sample in enumerate(tqdm(samples, desc="samples", total=limit, disable=not progress)):
            if limit is not None and n >= limit:
                break
            if cfg.object_mask_dilation is not None:
                sample = cover_object(sample, cfg.object_mask_dilation)
            rival = oracle.rival(sample)
            goals = (oracle.goal_images(sample), oracle.goal_images(sample, rival) if rival is not None else [])
            truth = oracle.views(sample)
            completions = {m: complete(m, sample, pipe, cfg, truth[0]) for m in methods}
            scores = {m: score(views, sample, truth, goals, scorer) for m, views in completions.items()}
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
