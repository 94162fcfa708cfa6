"""Top-down pictures of an embedded home: navigability, objects by class, start, goal, view points,
a trajectory, and the agent's own map at the end of the episode (value map as a heat overlay,
frontiers as orange rings, its objects with their FEM score s_max)."""

from __future__ import annotations

import cv2
import numpy as np

from splatsearch.sim.objects import CLASS_ID, CLASSES

_PALETTE = np.array([[200, 200, 200]] + [[int(c) for c in cv2.applyColorMap(np.uint8([[i * 255 // len(CLASSES)]]),
                                                                          cv2.COLORMAP_TURBO)[0, 0, ::-1]]
                                          for i in range(1, len(CLASSES))], np.uint8)


def _value_overlay(img: np.ndarray, nav, value_map: dict) -> None:
    """Blend the agent's value map (higher = warmer) into the navigable cells of the picture."""
    v = np.asarray(value_map["values"], np.float64)
    if v.size == 0:
        return
    rc = np.argwhere(nav.navigable)
    xz = nav.origin + (rc[:, ::-1] + 0.5) * nav.res
    ij = np.floor((xz[:, ::-1] - np.asarray(value_map["origin"])[::-1]) / value_map["step_m"]).astype(int)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < v.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < v.shape[1])
    rc, vals = rc[ok], v[ij[ok, 0], ij[ok, 1]]
    rc, vals = rc[np.isfinite(vals)], vals[np.isfinite(vals)]
    if len(vals) == 0:
        return
    span = max(vals.max() - vals.min(), 1e-6)
    heat = cv2.applyColorMap(((vals - vals.min()) / span * 255).astype(np.uint8)[None], cv2.COLORMAP_INFERNO)[0, :, ::-1]
    img[rc[:, 0], rc[:, 1]] = (0.45 * heat + 0.55 * img[rc[:, 0], rc[:, 1]]).astype(np.uint8)


def topdown(sim, episode=None, trajectory=None, scale: int = 3, agent_map: dict | None = None) -> np.ndarray:
    """RGB picture (rows = z, cols = x) of ``sim``'s home, upsampled ``scale`` times."""
    nav = sim.nav
    img = np.full((*nav.shape, 3), 255, np.uint8)
    img[nav.navigable] = (235, 235, 235)
    img[nav.occupied] = (90, 90, 90)
    if agent_map and "value_map" in agent_map:
        _value_overlay(img, nav, agent_map["value_map"])
    for o in sim.objects():
        r0, c0 = nav.to_cell(o.box_min[[0, 2]])
        r1, c1 = nav.to_cell(o.box_max[[0, 2]])
        img[max(r0, 0):r1 + 1, max(c0, 0):c1 + 1] = _PALETTE[CLASS_ID[o.category]]
    img = cv2.resize(img, (nav.shape[1] * scale, nav.shape[0] * scale), interpolation=cv2.INTER_NEAREST)

    def px(p):
        r, c = nav.to_cell(np.asarray(p)[[0, 2]] if len(p) == 3 else p)
        return int(c * scale + scale // 2), int(r * scale + scale // 2)

    if episode is not None:
        for vp in episode.goal.view_point_positions()[::3]:
            cv2.circle(img, px(vp), 1, (60, 180, 60), -1)
        g = episode.goal
        cv2.drawMarker(img, px(g.position), (220, 0, 0), cv2.MARKER_STAR, 14, 2)
        cv2.circle(img, px(episode.start_position), 5, (0, 90, 255), 2)
        cv2.drawMarker(img, px(episode.image_goal.position), (200, 0, 200), cv2.MARKER_TRIANGLE_UP, 10, 2)
    if trajectory is not None and len(trajectory) > 1:
        pts = np.array([px(p) for p in trajectory], np.int32)
        cv2.polylines(img, [pts], False, (0, 60, 220), 2)
    for o in sim.objects():
        cv2.putText(img, o.category[:3], px(o.center), cv2.FONT_HERSHEY_PLAIN, 0.7, (0, 0, 0), 1)
    if agent_map:
        for x, z in agent_map.get("frontiers", []):
            cv2.circle(img, px((x, z)), 5, (255, 140, 0), 2)
        for x, z, category, score in agent_map.get("objects", []):
            c = px((x, z))
            cv2.rectangle(img, (c[0] - 3, c[1] - 3), (c[0] + 3, c[1] + 3), (0, 150, 150), 1)
            cv2.putText(img, str(score), (c[0] + 4, c[1] + 10), cv2.FONT_HERSHEY_PLAIN, 0.7, (0, 110, 110), 1)
    return img


def save_rgb(path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write image {path}")


def save_animation(path, sim, episode, trajectory, frames: int = 40) -> None:
    """An animated GIF of the trajectory growing over the top-down map (``frames`` frames)."""
    from PIL import Image

    n = len(trajectory)
    cuts = sorted({max(2, round(n * (k + 1) / frames)) for k in range(frames)})
    images = [Image.fromarray(topdown(sim, episode, trajectory[:c])) for c in cuts]
    images[0].save(path, save_all=True, append_images=images[1:], duration=120, loop=0)


def save_episode_pictures(rows: list[dict], episodes: list, folder, animation: bool = False) -> None:
    """One top-down picture per finished episode, with its trajectory (and a GIF with ``animation``)."""
    from pathlib import Path

    from splatsearch.sim import EmbeddedSimulator

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    by_key = {f"{e.scene_id}#{e.episode_id}": e for e in episodes}
    sims = {}
    for r in rows:
        ep = by_key.get(f"{r['scene_id']}#{r['episode_id']}")
        if ep is None or "trajectory" not in r:
            continue
        sim = sims.setdefault(ep.scene_id, EmbeddedSimulator(ep.scene_id))
        traj = [[x, 0.0, z] for x, z in r["trajectory"]]
        stem = folder / f"{ep.scene_id.replace('/', '_')}_ep{ep.episode_id}"
        save_rgb(stem.with_suffix(".png"), topdown(sim, ep, traj, agent_map=r.get("agent_map")))
        if animation:
            save_animation(stem.with_suffix(".gif"), sim, ep, traj)
    for s in sims.values():
        s.close()
