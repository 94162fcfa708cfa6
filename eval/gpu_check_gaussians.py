"""Check the CUDA backend (gsplat) against the CPU one on the same scenes and time both.

Standalone, for a CUDA machine with ``pip install -e .[cuda]``::

    python eval/gpu_check_gaussians.py

Prints, per scene, the largest and mean differences of the rendered RGB, depth and alpha, the cosine
similarity of every parameter's gradient, and forward / forward+backward times of both backends.
Nothing else depends on it.
"""

from __future__ import annotations

import sys
import time

import torch

from eval.bench_gaussians import wall_scene
from splatsearch import geometry
from splatsearch.gaussians import CPURasterizer, CUDARasterizer, Gaussians

SCENES = ((20_000, 160, 120), (100_000, 320, 240))


def _loss(out):
    rgb, depth, alpha = out
    return (rgb * torch.tensor([0.3, -0.5, 1.0], device=rgb.device)).sum() + 0.1 * depth.sum() + (alpha ** 2).sum()


def _run(rasterizer, g: Gaussians, viewmats, Ks, w: int, h: int, sync) -> dict:
    with torch.no_grad():
        rasterizer(g, viewmats, Ks, w, h)  # warm up (JIT build / numba cache)
        sync()
        t = time.perf_counter()
        rasterizer(g, viewmats, Ks, w, h)
        sync()
        fwd = time.perf_counter() - t
    g.requires_grad_(True)
    t = time.perf_counter()
    out = rasterizer(g, viewmats, Ks, w, h)
    grads = torch.autograd.grad(_loss(out), list(g.tensors().values()))
    sync()
    both = time.perf_counter() - t
    g.requires_grad_(False)
    return {"out": [o.detach().cpu() for o in out], "grads": [x.cpu() for x in grads], "fwd_ms": 1e3 * fwd,
            "fwdbwd_ms": 1e3 * both}


def main() -> int:
    if not torch.cuda.is_available():
        print("gpu_check_gaussians: no CUDA device; run this on a GPU machine", file=sys.stderr)
        return 2
    cuda = CUDARasterizer()
    rows = []
    for n, w, h in SCENES:
        g = wall_scene(n)
        pose = geometry.look_at([0.3, 0.2, 0.0], [0.0, 0.0, 4.0])
        viewmats = torch.tensor(geometry.invert_pose(pose), dtype=torch.float32)[None]
        Ks = torch.tensor(geometry.intrinsics_from_hfov(w, h, 79.0), dtype=torch.float32)[None]
        cpu = _run(CPURasterizer(), g, viewmats, Ks, w, h, lambda: None)
        g_cuda = Gaussians(**{k: v.cuda() for k, v in g.tensors().items()})
        gpu = _run(cuda, g_cuda, viewmats.cuda(), Ks.cuda(), w, h, torch.cuda.synchronize)
        row = {"scene": f"{n // 1000}k {w}x{h}"}
        for name, a, b in zip(("rgb", "depth", "alpha"), cpu["out"], gpu["out"]):
            row[f"{name} max|d|"] = (a - b).abs().max().item()
            row[f"{name} mean|d|"] = (a - b).abs().mean().item()
        for name, a, b in zip(g.tensors(), cpu["grads"], gpu["grads"]):
            row[f"cos grad {name}"] = torch.nn.functional.cosine_similarity(a.flatten(), b.flatten(), dim=0).item()
        for k in ("fwd_ms", "fwdbwd_ms"):
            row[f"cpu {k}"], row[f"cuda {k}"] = cpu[k], gpu[k]
        rows.append(row)
    keys = list(rows[0])
    width = max(len(k) for k in keys)
    print(f"{'':{width}} | " + " | ".join(f"{r['scene']:>14}" for r in rows))
    for k in keys[1:]:
        print(f"{k:{width}} | " + " | ".join(f"{r[k]:14.5g}" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
