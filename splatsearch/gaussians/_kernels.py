"""Numba kernels of the CPU rasterizer: front-to-back alpha compositing per 16x16 tile, and its backward.

Constants as gsplat's CUDA kernels: alpha = min(0.999, o * exp(-sigma)) with
sigma = 1/2 d^T Sigma'^-1 d (Eq. 2 in screen space); contributions with alpha < 1/255 are skipped;
a pixel stops at the Gaussian that would bring its transmittance to <= 1e-4 (that Gaussian is not
composited). Pixel centres are at (x + 0.5, y + 0.5); the background is black.

Both kernels walk a tile's depth-sorted list Gaussian by Gaussian and touch only the pixels of the
tile inside the Gaussian's screen box (exact: alpha < 1/255 outside it). Tiles run in parallel; the
backward writes one gradient row per intersection, so threads never write to the same memory.

Compiled with ``cache=True``: numba stores the machine code beside this file, or in the user-wide
cache directory when the package directory is read-only (or in ``NUMBA_CACHE_DIR`` when set).

Threads: unless ``NUMBA_THREADING_LAYER`` is set, this module selects numba's own ``workqueue`` layer
(process-wide). On our shared 2-core CPU under load, map updates with the OpenMP layer (whose idle
threads spin, competing with torch's) took 1-8 s in several runs against ~0.3 s with ``workqueue``.
Its limitation: no concurrent parallel kernels from several Python threads.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

from .projection import ALPHA_MIN

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

ALPHA_MAX = 0.999  #: alpha clamp (gsplat; Inria's original uses 0.99)
T_MIN = 1e-4  #: transmittance at which a pixel stops
N_GRAD = 10  #: per-intersection gradient row: mean2d (2), conic (3), opacity, colour (3), depth


@njit(cache=True, inline="always")
def _box(mx, my, rx, ry, x0, y0, x1, y1):
    """Pixels of the tile [x0, x1) x [y0, y1) whose centres may lie in the Gaussian's box."""
    bx0 = max(x0, int(math.floor(mx - rx - 0.5)))
    bx1 = min(x1, int(math.ceil(mx + rx + 0.5)))
    by0 = max(y0, int(math.floor(my - ry - 0.5)))
    by1 = min(y1, int(math.ceil(my + ry + 0.5)))
    return bx0, bx1, by0, by1


@njit(parallel=True, fastmath=True, cache=True)
def rasterize_forward(means2d, conics, colors, opacities, depths, radii, gids, offsets,
                      n_cams, height, width, tiles_x, tiles_y, tile,
                      out_rgb, out_depth, out_T, out_last):
    """Composite every tile. Per-pair inputs [P, ...] (``gids`` indexes them); outputs [C, H, W(, 3)]
    (every pixel is written).

    Args:
        means2d: [P, 2] float32 screen-space means of the (camera, Gaussian) pairs, pixels.
        conics: [P, 3] float32 (a, b, c) of each pair's inverse 2D covariance [[a, b], [b, c]].
        colors: [P, 3] float32 RGB of each pair's Gaussian.
        opacities: [P] float32 opacity o of each pair's Gaussian, in (0, 1).
        depths: [P] float32 camera z of each pair, metres.
        radii: [P, 2] int32 half-widths (x, y) of each pair's screen box, pixels.
        gids: [M] int32 pair index of each depth-sorted tile intersection (``Bins.pair_ids``).
        offsets: [C * tiles_y * tiles_x + 1] int64: tile t's intersections are ``gids[offsets[t]:offsets[t + 1]]``.
        n_cams: number of cameras C.
        height: image height H, pixels.
        width: image width W, pixels.
        tiles_x: tiles per image row.
        tiles_y: tiles per image column.
        tile: tile side, pixels (:data:`~splatsearch.gaussians.tiles.TILE`).
        out_rgb: [C, H, W, 3] float32, written: the composited colour.
        out_depth: [C, H, W] float32, written: the alpha-weighted camera z, metres.
        out_T: [C, H, W] float32, written: the final transmittance.
        out_last: [C, H, W] int64, written: one past the last composited intersection of each pixel.

    Returns:
        None; the results are written into the ``out_*`` arrays.
    """
    per_cam = tiles_x * tiles_y
    for t in prange(n_cams * per_cam):
        c = t // per_cam
        ty = (t % per_cam) // tiles_x
        tx = t % tiles_x
        x0, y0 = tx * tile, ty * tile
        x1, y1 = min(x0 + tile, width), min(y0 + tile, height)
        T = np.ones((tile, tile), dtype=np.float32)
        acc = np.zeros((tile, tile, 4), dtype=np.float32)  # colour (3) and alpha-weighted depth
        last_k = np.zeros((tile, tile), dtype=np.int64)
        done = np.zeros((tile, tile), dtype=np.bool_)
        n_pix = (x1 - x0) * (y1 - y0)
        n_done = 0
        for k in range(offsets[t], offsets[t + 1]):
            g = gids[k]
            mx, my = means2d[g, 0], means2d[g, 1]
            bx0, bx1, by0, by1 = _box(mx, my, radii[g, 0], radii[g, 1], x0, y0, x1, y1)
            ca, cb, cc = conics[g, 0], conics[g, 1], conics[g, 2]
            o = opacities[g]
            sigma_max = math.log(o / ALPHA_MIN)  # alpha < 1/255 beyond it: skip without exp
            r, gg, b, z = colors[g, 0], colors[g, 1], colors[g, 2], depths[g]
            for py in range(by0, by1):
                dy = py + 0.5 - my
                ly = py - y0
                for px in range(bx0, bx1):
                    lx = px - x0
                    if done[ly, lx]:
                        continue
                    dx = px + 0.5 - mx
                    sigma = 0.5 * (ca * dx * dx + cc * dy * dy) + cb * dx * dy
                    if sigma < 0.0 or sigma > sigma_max:
                        continue
                    alpha = min(ALPHA_MAX, o * math.exp(-sigma))
                    if alpha < ALPHA_MIN:
                        continue
                    t_next = T[ly, lx] * (1.0 - alpha)
                    if t_next <= T_MIN:
                        done[ly, lx] = True
                        n_done += 1
                        continue
                    w = alpha * T[ly, lx]
                    acc[ly, lx, 0] += w * r
                    acc[ly, lx, 1] += w * gg
                    acc[ly, lx, 2] += w * b
                    acc[ly, lx, 3] += w * z
                    T[ly, lx] = t_next
                    last_k[ly, lx] = k + 1
            if n_done == n_pix:
                break
        for py in range(y0, y1):
            for px in range(x0, x1):
                ly, lx = py - y0, px - x0
                out_rgb[c, py, px, 0] = acc[ly, lx, 0]
                out_rgb[c, py, px, 1] = acc[ly, lx, 1]
                out_rgb[c, py, px, 2] = acc[ly, lx, 2]
                out_depth[c, py, px] = acc[ly, lx, 3]
                out_T[c, py, px] = T[ly, lx]
                out_last[c, py, px] = last_k[ly, lx]


@njit(parallel=True, fastmath=True, cache=True)
def rasterize_backward(means2d, conics, colors, opacities, depths, radii, gids, offsets,
                       n_cams, height, width, tiles_x, tiles_y, tile,
                       final_T, last, v_rgb, v_depth, v_alpha, out_grad):
    """Gradients of a loss through :func:`rasterize_forward`, back to front.

    With T_i the transmittance in front of Gaussian i and S the colour composited behind it,
    dC/dalpha_i = c_i T_i - S / (1 - alpha_i) and d(1 - T_final)/dalpha_i = T_final / (1 - alpha_i).

    Args:
        means2d, conics, colors, opacities, depths, radii, gids, offsets: the per-pair inputs and the
            tile lists of the forward pass, as in :func:`rasterize_forward`.
        n_cams, height, width, tiles_x, tiles_y, tile: the image and tile grid, as in :func:`rasterize_forward`.
        final_T: [C, H, W] float32 final transmittance (the forward's ``out_T``).
        last: [C, H, W] int64 one past the last composited intersection (the forward's ``out_last``).
        v_rgb: [C, H, W, 3] float32 incoming gradient w.r.t. the composited colour.
        v_depth: [C, H, W] float32 incoming gradient w.r.t. the alpha-weighted depth.
        v_alpha: [C, H, W] float32 incoming gradient w.r.t. the accumulated alpha 1 - T_final.
        out_grad: [M, 10] float32 zeros, written: one row per intersection (:data:`N_GRAD`): mean2d (2),
            conic (3), opacity, colour (3), depth.

    Returns:
        None; the gradients are written into ``out_grad`` (rows of intersections no pixel composited stay 0).
    """
    per_cam = tiles_x * tiles_y
    for t in prange(n_cams * per_cam):
        c = t // per_cam
        ty = (t % per_cam) // tiles_x
        tx = t % tiles_x
        x0, y0 = tx * tile, ty * tile
        x1, y1 = min(x0 + tile, width), min(y0 + tile, height)
        T = np.empty((tile, tile), dtype=np.float32)
        S = np.zeros((tile, tile, 4), dtype=np.float32)  # colour (3) and depth composited behind
        k_end = offsets[t]
        for py in range(y0, y1):
            for px in range(x0, x1):
                T[py - y0, px - x0] = final_T[c, py, px]
                k_end = max(k_end, last[c, py, px])
        for k in range(k_end - 1, offsets[t] - 1, -1):
            g = gids[k]
            mx, my = means2d[g, 0], means2d[g, 1]
            bx0, bx1, by0, by1 = _box(mx, my, radii[g, 0], radii[g, 1], x0, y0, x1, y1)
            ca, cb, cc = conics[g, 0], conics[g, 1], conics[g, 2]
            o = opacities[g]
            sigma_max = math.log(o / ALPHA_MIN)
            r, gg, b, z = colors[g, 0], colors[g, 1], colors[g, 2], depths[g]
            g_mx = g_my = g_a = g_b = g_c = g_o = g_r = g_g = g_bl = g_z = 0.0
            for py in range(by0, by1):
                dy = py + 0.5 - my
                for px in range(bx0, bx1):
                    if k >= last[c, py, px]:
                        continue
                    dx = px + 0.5 - mx
                    sigma = 0.5 * (ca * dx * dx + cc * dy * dy) + cb * dx * dy
                    if sigma < 0.0 or sigma > sigma_max:
                        continue
                    vis = math.exp(-sigma)
                    alpha = min(ALPHA_MAX, o * vis)
                    if sigma < 0.0 or alpha < ALPHA_MIN:
                        continue
                    ly, lx = py - y0, px - x0
                    inv = 1.0 / (1.0 - alpha)
                    Ti = T[ly, lx] * inv
                    w = alpha * Ti
                    vr, vg, vb = v_rgb[c, py, px, 0], v_rgb[c, py, px, 1], v_rgb[c, py, px, 2]
                    vd = v_depth[c, py, px]
                    g_r += w * vr
                    g_g += w * vg
                    g_bl += w * vb
                    g_z += w * vd
                    v_a = ((r * Ti - S[ly, lx, 0] * inv) * vr + (gg * Ti - S[ly, lx, 1] * inv) * vg
                           + (b * Ti - S[ly, lx, 2] * inv) * vb + (z * Ti - S[ly, lx, 3] * inv) * vd
                           + final_T[c, py, px] * inv * v_alpha[c, py, px])
                    S[ly, lx, 0] += w * r
                    S[ly, lx, 1] += w * gg
                    S[ly, lx, 2] += w * b
                    S[ly, lx, 3] += w * z
                    T[ly, lx] = Ti
                    if o * vis <= ALPHA_MAX:
                        g_o += vis * v_a
                        v_sigma = -o * vis * v_a
                        g_a += 0.5 * dx * dx * v_sigma
                        g_b += dx * dy * v_sigma
                        g_c += 0.5 * dy * dy * v_sigma
                        g_mx -= (ca * dx + cb * dy) * v_sigma
                        g_my -= (cb * dx + cc * dy) * v_sigma
            row = out_grad[k]
            row[0], row[1], row[2], row[3], row[4] = g_mx, g_my, g_a, g_b, g_c
            row[5], row[6], row[7], row[8], row[9] = g_o, g_r, g_g, g_bl, g_z
