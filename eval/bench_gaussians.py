"""``splatsearch gaussians bench``: speed of the 3DGS rasterizer and the online map, and the map's quality.

Rasterizer: a synthetic room of Gaussians on five walls (deterministic), timed forward (no grad) and
forward + backward, and against the dense pure-torch reference on a scene small enough for it.
Map: an embedded-simulator trajectory (a turn on the spot, then forward runs with turns), one
:meth:`OnlineGaussianMap.update` per frame; quality at held-out poses near the trajectory (position
+-0.15 m, yaw +-15 deg), on pixels the map renders with opacity >= 0.5. Timings are minima over
repeats (the CPU is shared); the 1-minute load average at start and end says how contended they were.
"""

from __future__ import annotations

import argparse
import math
import os
import time

TARGETS = {"fwd_ms_100k_320x240": "<= 100", "fwdbwd_ms_100k_320x240": "<= 250", "map_update_ms_320x240": "<= 150",
           "novel_views_8x256_ms": "<= 1000", "heldout_psnr_db": ">= 22", "heldout_depth_median_err_m": "<= 0.05"}


def wall_scene(n: int, seed: int = 0):
    """``n`` Gaussians on the walls, floor and ceiling of a 4 x 3 x 4 m room seen from its middle (z = 0,
    looking down +z); 1-4 cm anisotropic scales, random colours and opacities."""
    import torch

    from splatsearch.gaussians import Gaussians

    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, 2, generator=g) * 2 - 1
    face = torch.randint(0, 5, (n,), generator=g)
    p = torch.stack([2 * u[:, 0], 1.5 * u[:, 1], torch.full((n,), 4.0)], 1)  # back wall
    side = (face == 1) | (face == 2)
    p[side, 0] = torch.where(face[side] == 1, -2.0, 2.0)
    p[side, 2] = 2 + 2 * u[side, 0]
    flat = (face == 3) | (face == 4)
    p[flat, 1] = torch.where(face[flat] == 3, 1.5, -1.5)
    p[flat, 2] = 2 + 2 * u[flat, 1]
    log_scales = torch.log(torch.rand(n, 3, generator=g) * 0.03 + 0.01)
    return Gaussians(p, torch.randn(n, 4, generator=g), log_scales, torch.randn(n, generator=g) + 1.0,
                     torch.rand(n, 3, generator=g))


def _min_ms(fn, repeats: int) -> float:
    fn()  # warm up (numba loads its cache, torch allocates)
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def rasterizer_timings(rasterizer, scene, width: int, height: int, repeats: int) -> tuple[float, float]:
    """(forward ms without grad, forward + backward ms) of ``rasterizer`` on ``scene`` from the room's middle."""
    import torch

    from splatsearch import geometry

    viewmats = torch.eye(4)[None]
    Ks = torch.tensor(geometry.intrinsics_from_hfov(width, height, 79.0), dtype=torch.float32)[None]

    def fwd():
        with torch.no_grad():
            rasterizer(scene, viewmats, Ks, width, height)

    def fwdbwd():
        rgb, depth, alpha = rasterizer(scene, viewmats, Ks, width, height)
        (rgb.sum() + depth.sum() + alpha.sum()).backward()

    fwd_ms = _min_ms(fwd, repeats)
    scene.requires_grad_(True)
    both_ms = _min_ms(fwdbwd, repeats)
    scene.requires_grad_(False)
    return fwd_ms, both_ms


def trajectory(sim, rng, n_frames: int):
    """Observations of a scripted exploration: a full turn on the spot, then forward runs, turning
    (randomly left or right) after a collision or every 6 steps."""
    from splatsearch.sim import Action

    obs = [sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-math.pi, math.pi)))]
    actions = [Action.TURN_LEFT] * int(round(360 / sim.turn_deg))
    while len(obs) < n_frames:
        a = actions.pop(0) if actions else Action.MOVE_FORWARD
        o = sim.step(a)
        obs.append(o)
        if a == Action.MOVE_FORWARD and (o.collided or len(obs) % 6 == 0):
            actions = [Action(int(rng.choice([Action.TURN_LEFT, Action.TURN_RIGHT])))] * int(rng.integers(1, 4))
    return obs


def heldout_poses(poses, rng, every: int = 3):
    """Poses near the trajectory: every ``every``-th pose moved up to 0.15 m horizontally and turned
    up to 15 deg about the vertical."""
    import numpy as np

    from splatsearch import geometry

    out = []
    for c2w in poses[::every]:
        eye = c2w[:3, 3] + np.array([rng.uniform(-0.15, 0.15), 0.0, rng.uniform(-0.15, 0.15)])
        a = math.radians(rng.uniform(-15, 15))
        R_y = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
        out.append(geometry.look_at(eye, eye + R_y @ c2w[:3, 2]))
    return out


def map_quality(m, sim, poses, K, width: int, height: int) -> dict:
    """PSNR (mean over views) and median |depth error| (over all pixels) where opacity >= 0.5."""
    import numpy as np

    psnrs, errors, cover = [], [], []
    for pose in poses:
        gt = sim.render(pose, K, (width, height))
        r = m.render(pose, K, width, height)
        sel = r.opacity >= 0.5
        cover.append(sel.mean())
        if sel.sum() == 0:
            continue
        mse = np.mean((gt.rgb[sel].astype(np.float64) - r.rgb[sel]) ** 2) / 255.0 ** 2
        psnrs.append(10 * math.log10(1.0 / max(mse, 1e-10)))
        d = sel & (gt.depth > 0)
        errors.append(np.abs(gt.depth[d] - r.depth[d]))
    return {"heldout_psnr_db": float(np.mean(psnrs)),
            "heldout_depth_median_err_m": float(np.median(np.concatenate(errors))),
            "heldout_coverage": float(np.mean(cover)), "heldout_views": len(poses)}


def bench_map(cfg, scene_id: str, n_frames: int, seed: int, repeats: int) -> dict:
    """Map the trajectory ``repeats`` times (updates are deterministic); a frame's time is its minimum."""
    import numpy as np

    from splatsearch import geometry
    from splatsearch.gaussians.online_map import OnlineGaussianMap
    from splatsearch.sim import make_simulator

    rng = np.random.default_rng(seed)
    sim = make_simulator(scene_id)
    obs = trajectory(sim, rng, n_frames)
    ms = np.full(len(obs), np.inf)
    for _ in range(repeats):
        m = OnlineGaussianMap(cfg)
        for i, o in enumerate(obs):
            ms[i] = min(ms[i], 1e3 * m.update(o.rgb, o.depth, o.K, o.pose_c2w).seconds)
    h, w = obs[0].depth.shape
    res = {"map_update_ms_320x240" if (w, h) == (320, 240) else f"map_update_ms_{w}x{h}": float(np.median(ms)),
           "map_update_ms_max": float(np.max(ms[1:])), "frames": len(obs), "gaussians_after_episode": len(m)}
    res.update(map_quality(m, sim, heldout_poses([o.pose_c2w for o in obs], rng), obs[0].K, w, h))

    # NVSM's use: N_R = 8 views at 256x256 on a circle of radius 1 m around a point 1.5 m ahead.
    last = obs[-1].pose_c2w
    centre = last[:3, 3] + 1.5 * last[:3, 2]
    eyes = [centre + np.array([math.cos(a), 0.0, math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    views = np.stack([geometry.look_at(e, centre) for e in eyes])
    K256 = geometry.intrinsics_from_hfov(256, 256, 79.0)
    res["novel_views_8x256_ms"] = _min_ms(lambda: m.render_views(views, K256, 256, 256), 3)
    sim.close()
    return res


def bench(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config
    from splatsearch.gaussians import CPURasterizer
    from splatsearch.gaussians._reference import reference_rasterize
    from splatsearch.gaussians.online_map import MapConfig
    from splatsearch.report import print_table, write_json

    cfg = load_config(MapConfig, "gaussians", args.config, args.overrides)
    fast = CPURasterizer()
    res = {"load_avg_1min_at_start": os.getloadavg()[0]}  # the CPU is shared: > 1 means contended timings
    res["fwd_ms_100k_320x240"], res["fwdbwd_ms_100k_320x240"] = rasterizer_timings(fast, wall_scene(100_000), 320, 240,
                                                                                    args.repeats)
    res["fwd_ms_20k_160x120"], res["fwdbwd_ms_20k_160x120"] = rasterizer_timings(fast, wall_scene(20_000), 160, 120,
                                                                                  args.repeats)
    small = wall_scene(2_000)
    _, fast_ms = rasterizer_timings(fast, small, 160, 120, args.repeats)
    _, ref_ms = rasterizer_timings(reference_rasterize, small, 160, 120, 1)
    res["speedup_vs_reference"] = ref_ms / fast_ms  # forward + backward, 2k Gaussians, 160x120
    res.update(bench_map(cfg, args.scene, args.frames, args.seed, max(1, args.repeats // 2)))
    res["load_avg_1min_at_end"] = os.getloadavg()[0]
    print_table(res, TARGETS, f"3DGS rasterizer (CPU) and online map ({args.scene}, {res['frames']} frames)")
    write_json(args.json, res, TARGETS)
    return 0
