"""Top-down pictures of an embedded home: navigability, objects by class, start, goal, view points,
a trajectory, and the agent's own map at the end of the episode (value map as a heat overlay,
frontiers as orange rings, its objects with their FEM score s_max); :func:`episode_picture` adds a
title (episode, agent, outcome), a legend of every marker and class, and a scale bar."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from splatsearch.task import CLASS_ID, CLASSES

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
    levels = ((vals - vals.min()) / span * 255).astype(np.uint8)[None]
    heat = cv2.applyColorMap(levels, cv2.COLORMAP_INFERNO)[0, :, ::-1]
    img[rc[:, 0], rc[:, 1]] = (0.45 * heat + 0.55 * img[rc[:, 0], rc[:, 1]]).astype(np.uint8)


#: Marker colours (RGB), shared by the map and its legend.
START, GOAL, GOAL_CAMERA, VIEW_POINTS = (0, 90, 255), (220, 0, 0), (200, 0, 200), (60, 180, 60)
PATH, END, FRONTIER, AGENT_OBJECT = (0, 60, 220), (0, 0, 0), (255, 140, 0), (0, 150, 150)
STUCK = (230, 0, 140)
STUCK_RADIUS_M, STUCK_MIN_STEPS = 0.3, 40  # ours: the last 40 steps or more all within 0.3 m of where it ended
FLOOR, OBSTACLE = (235, 235, 235), (90, 90, 90)
FONT, LABEL_SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.35


class _Labels:
    """Greedy placement of text labels that do not overlap each other, the markers or the picture's edge."""

    def __init__(self, img: np.ndarray):
        self.img, self.taken = img, []

    def block(self, x0: int, y0: int, x1: int, y1: int) -> None:
        self.taken.append((x0, y0, x1, y1))

    def put(self, text: str, box: tuple[int, int, int, int], color=(0, 0, 0)) -> bool:
        """Write ``text`` inside, above, below, right of or left of ``box`` (x0, y0, x1, y1), at the first
        free place; returns False (and writes nothing) when none is free."""
        (w, h), base = cv2.getTextSize(text, FONT, LABEL_SCALE, 1)
        x0, y0, x1, y1 = box
        cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
        for x, y in ((cx - w // 2, cy + h // 2), (cx - w // 2, y0 - 3), (cx - w // 2, y1 + h + 3),
                     (x1 + 3, cy + h // 2), (x0 - w - 3, cy + h // 2)):
            rect = (x - 1, y - h - 1, x + w + 1, y + base)
            inside = rect[0] >= 0 and rect[1] >= 0 and rect[2] < self.img.shape[1] and rect[3] < self.img.shape[0]
            if inside and not any(_overlap(rect, t) for t in self.taken):
                patch = self.img[rect[1]:rect[3], rect[0]:rect[2]]  # a pale box behind the text keeps it legible
                patch[:] = (0.35 * patch + 0.65 * 255).astype(np.uint8)
                cv2.putText(self.img, text, (x, y), FONT, LABEL_SCALE, color, 1, cv2.LINE_AA)
                self.taken.append(rect)
                return True
        return False


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def stuck_steps(trajectory) -> int:
    """How many of the last steps stayed within ``STUCK_RADIUS_M`` of where the robot ended (x, z or x, y, z
    points); 0 when fewer than ``STUCK_MIN_STEPS`` did (the robot was moving at the end)."""
    pts = np.asarray(trajectory, np.float64)
    if len(pts) == 0:
        return 0
    xz = pts[:, [0, 2]] if pts.shape[1] == 3 else pts
    far = np.linalg.norm(xz - xz[-1], axis=1) > STUCK_RADIUS_M
    k = len(xz) - (int(np.nonzero(far)[0][-1]) + 1 if far.any() else 0)
    return k if k >= STUCK_MIN_STEPS else 0


def topdown(sim, episode=None, trajectory=None, scale: int = 3, agent_map: dict | None = None) -> np.ndarray:
    """RGB picture (rows = z, cols = x) of ``sim``'s home, upsampled ``scale`` times; object labels are
    placed so that they do not overlap (one that finds no free place is left out: its colour says it)."""
    nav = sim.nav
    img = np.full((*nav.shape, 3), 255, np.uint8)
    img[nav.navigable] = FLOOR
    img[nav.occupied] = OBSTACLE
    if agent_map and "value_map" in agent_map:
        _value_overlay(img, nav, agent_map["value_map"])
    boxes = []
    for o in sim.objects():
        r0, c0 = nav.to_cell(o.box_min[[0, 2]])
        r1, c1 = nav.to_cell(o.box_max[[0, 2]])
        img[max(r0, 0):r1 + 1, max(c0, 0):c1 + 1] = _PALETTE[CLASS_ID[o.category]]
        boxes.append((o.category, (max(c0, 0) * scale, max(r0, 0) * scale, (c1 + 1) * scale, (r1 + 1) * scale)))
    img = cv2.resize(img, (nav.shape[1] * scale, nav.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    labels = _Labels(img)

    def px(p):
        r, c = nav.to_cell(np.asarray(p)[[0, 2]] if len(p) == 3 else p)
        return int(c * scale + scale // 2), int(r * scale + scale // 2)

    def mark(p, radius):
        x, y = px(p)
        labels.block(x - radius, y - radius, x + radius, y + radius)

    if episode is not None:
        for vp in episode.goal.view_point_positions()[::3]:
            cv2.circle(img, px(vp), 1, VIEW_POINTS, -1)
        g = episode.goal
        cv2.drawMarker(img, px(g.position), GOAL, cv2.MARKER_STAR, 14, 2)
        cv2.circle(img, px(episode.start_position), 5, START, 2)
        cv2.drawMarker(img, px(episode.image_goal.position), GOAL_CAMERA, cv2.MARKER_TRIANGLE_UP, 10, 2)
        for p, r in ((g.position, 7), (episode.start_position, 6), (episode.image_goal.position, 6)):
            mark(p, r)
    if trajectory is not None and len(trajectory) > 1:
        pts = np.array([px(p) for p in trajectory], np.int32)
        cv2.polylines(img, [pts], False, PATH, 2)
        cv2.drawMarker(img, px(trajectory[-1]), END, cv2.MARKER_TILTED_CROSS, 10, 2)
        mark(trajectory[-1], 6)
        if stuck_steps(trajectory):
            cv2.circle(img, px(trajectory[-1]), max(6, int(round(STUCK_RADIUS_M / nav.res * scale))), STUCK, 2)
    if agent_map:
        for x, z in agent_map.get("frontiers", []):
            cv2.circle(img, px((x, z)), 5, FRONTIER, 2)
        for x, z, _category, score in agent_map.get("objects", []):
            c = px((x, z))
            cv2.rectangle(img, (c[0] - 3, c[1] - 3), (c[0] + 3, c[1] + 3), AGENT_OBJECT, 1)
            labels.block(c[0] - 3, c[1] - 3, c[0] + 3, c[1] + 3)
            labels.put(str(score), (c[0] - 3, c[1] - 3, c[0] + 3, c[1] + 3), (0, 110, 110))
    for category, box in sorted(boxes, key=lambda b: -(b[1][2] - b[1][0]) * (b[1][3] - b[1][1])):
        labels.put(category, box)
    return img


def episode_picture(sim, episode, trajectory=None, agent_map: dict | None = None, title: list[str] = (),
                    scale: int = 3) -> np.ndarray:
    """:func:`topdown` with a title above it and, on its right, a legend of every marker and class shown
    and a scale bar."""
    img = topdown(sim, episode, trajectory, scale, agent_map)
    legend = _legend(sim, episode, trajectory, agent_map, scale / sim.nav.res)
    h = max(img.shape[0], legend.shape[0])
    pad = lambda a: np.pad(a, ((0, h - a.shape[0]), (0, 0), (0, 0)), constant_values=255)  # noqa: E731
    body = np.concatenate([pad(img), pad(legend)], axis=1)
    lines = [ln for t in title for ln in wrap(t, body.shape[1] - 8, 0.45)]
    head = text_block(lines, body.shape[1], 18 * len(lines) + 8, 0.45) if lines else body[:0]
    return np.concatenate([head, body], axis=0)


def _legend(sim, episode, trajectory, agent_map, px_per_m: float, width: int = 230) -> np.ndarray:
    out = np.full((1000, width, 3), 255, np.uint8)
    y = 14

    def row(text, draw):
        nonlocal y
        draw((14, y - 4))
        cv2.putText(out, text, (30, y), FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
        y += 17

    def square(color):
        return lambda c: cv2.rectangle(out, (c[0] - 6, c[1] - 6), (c[0] + 6, c[1] + 6), color, -1)

    if episode is not None:
        row("start", lambda c: cv2.circle(out, c, 5, START, 2))
        row("goal object", lambda c: cv2.drawMarker(out, c, GOAL, cv2.MARKER_STAR, 14, 2))
        row("goal image camera", lambda c: cv2.drawMarker(out, c, GOAL_CAMERA, cv2.MARKER_TRIANGLE_UP, 10, 2))
        row("success view points (STOP", lambda c: [cv2.circle(out, (c[0] + dx, c[1]), 1, VIEW_POINTS, -1)
                                                     for dx in (-4, 0, 4)])
        row("   within 0.1 m of one)", lambda c: None)
    if trajectory is not None and len(trajectory) > 1:
        row("robot's path", lambda c: cv2.line(out, (c[0] - 7, c[1]), (c[0] + 7, c[1]), PATH, 2))
        row("where it ended", lambda c: cv2.drawMarker(out, c, END, cv2.MARKER_TILTED_CROSS, 10, 2))
        if stuck_steps(trajectory):
            row(f"stuck: its last {stuck_steps(trajectory)} steps", lambda c: cv2.circle(out, c, 6, STUCK, 2))
            row(f"   within {STUCK_RADIUS_M} m of the end", lambda c: None)
    if agent_map:
        row("frontier (agent's map)", lambda c: cv2.circle(out, c, 5, FRONTIER, 2))
        row("object in the agent's map,", lambda c: cv2.rectangle(out, (c[0] - 3, c[1] - 3), (c[0] + 3, c[1] + 3),
                                                                  AGENT_OBJECT, 1))
        row("   with its FEM score s_max", lambda c: None)
        if "value_map" in agent_map:
            def ramp(c):
                levels = np.linspace(0, 255, 14).astype(np.uint8)[None]
                bar = cv2.applyColorMap(levels, cv2.COLORMAP_INFERNO)[0, :, ::-1]
                out[c[1] - 5:c[1] + 6, c[0] - 7:c[0] + 7] = (0.45 * bar + 0.55 * np.array(FLOOR)).astype(np.uint8)
            row("value map: low .. high", ramp)
    row("floor", square(FLOOR))
    row("wall or obstacle", square(OBSTACLE))
    classes = sorted({o.category for o in sim.objects()}, key=lambda c: CLASS_ID[c])
    for c in classes:
        row(c, square(tuple(int(v) for v in _PALETTE[CLASS_ID[c]])))
    y += 6
    bar = int(round(px_per_m))
    cv2.line(out, (14, y), (14 + bar, y), (0, 0, 0), 2)
    for x in (14, 14 + bar):
        cv2.line(out, (x, y - 4), (x, y + 4), (0, 0, 0), 1)
    cv2.putText(out, "1 m", (20 + bar, y + 4), FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return out[:y + 12]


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


def episode_title(episode, row: dict | None = None, agent: str = "") -> list[str]:
    """Title lines: the episode and its goal; with a result row, the agent, outcome and where it ended,
    the agent's own stop reason, and whether it was stuck at the end (:func:`stuck_steps`)."""
    lines = [f"{episode.scene_id} episode {episode.episode_id}: find the {episode.object_category} "
             f"(object {episode.goal_object_id}) of the goal image"]
    if row is not None:
        if "error" in row:
            outcome = f"ERROR: {row['error']}"
        else:
            outcome = "SUCCESS" if row["success"] else ("FAILURE: stopped too far from the goal"
                                                        if row.get("stop_reason") == "stop" else
                                                        "FAILURE: step budget used up")
            outcome += (f" after {row['steps']} steps; ended {row['distance_to_goal']:.2f} m from the goal "
                        f"(geodesic; started {row['start_distance']:.2f} m), path {row['path_length']:.1f} m, "
                        f"SPL {row['spl']:.2f}")
        lines.append(f"{agent + ': ' if agent else ''}{outcome}")
        why = [f"the agent's stop reason: {row['agent_stop_reason']}"] if row.get("agent_stop_reason") else []
        if (k := stuck_steps(row.get("trajectory", []))):
            why.append(f"stuck: its last {k} steps within {STUCK_RADIUS_M} m of where it ended")
        if why:
            lines.append("; ".join(why))
    return lines


def save_episode_pictures(rows: list[dict], episodes: list, folder, animation: bool = False, agent: str = "",
                          simulator: str = "embedded", scenes_dir: str | None = None) -> None:
    """One labelled top-down picture per finished episode, with its trajectory (and a GIF with ``animation``);
    ``simulator``, ``scenes_dir``: make_simulator's."""

    from splatsearch.sim import SCENES_DIR, make_simulator

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    by_key = {f"{e.scene_id}#{e.episode_id}": e for e in episodes}
    sims = {}
    for r in rows:
        ep = by_key.get(f"{r['scene_id']}#{r['episode_id']}")
        if ep is None or "trajectory" not in r:
            continue
        if ep.scene_id not in sims:  # one simulator per home, built once
            sims[ep.scene_id] = make_simulator(ep.scene_id, kind=simulator, scenes_dir=scenes_dir or SCENES_DIR,
                                               scene_dataset_config=ep.scene_dataset_config)
        sim = sims[ep.scene_id]
        traj = [[x, 0.0, z] for x, z in r["trajectory"]]
        stem = folder / f"{ep.scene_id.replace('/', '_')}_ep{ep.episode_id}"
        save_rgb(stem.with_suffix(".png"), episode_picture(sim, ep, traj, r.get("agent_map"),
                                                           episode_title(ep, r, agent)))
        if animation:
            save_animation(stem.with_suffix(".gif"), sim, ep, traj)
    for s in sims.values():
        s.close()


def loss_curve(losses_jsonl: Path, png: Path, ylabel: str = "L_D (Eq. 8)") -> float | None:
    """Plot the training and validation loss of ``losses.jsonl`` (train/finetune.py) into ``png``;
    returns the last logged training loss."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(x) for x in losses_jsonl.read_text().splitlines() if x.strip()]
    train = [(r["step"], r["loss"]) for r in rows if r.get("split") == "train"]
    val = [(r["step"], r["loss"]) for r in rows if r.get("split") == "validation"]
    fig, ax = plt.subplots(figsize=(5, 3))
    if train:
        ax.plot(*zip(*train), label="train", lw=0.8)
    if val:
        ax.plot(*zip(*val), "o-", label="validation")
    ax.set_xlabel("step")
    ax.set_ylabel(ylabel)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return train[-1][1] if train else None


def text_block(lines: list[str], width: int, height: int, scale: float = 0.4, align: str = "left") -> np.ndarray:
    """A white ``height`` x ``width`` RGB image with ``lines`` of black text, top to bottom."""
    out = np.full((height, width, 3), 255, np.uint8)
    step = int(22 * scale) + 4
    for i, line in enumerate(lines):
        (w, _), _ = cv2.getTextSize(line, FONT, scale, 1)
        x = max(2, (width - w) // 2) if align == "center" else 3
        cv2.putText(out, line, (x, step * (i + 1)), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def wrap(text: str, width: int, scale: float) -> list[str]:
    """``text`` broken into lines no wider than ``width`` pixels."""
    lines = [""]
    for word in text.split():
        trial = f"{lines[-1]} {word}".strip()
        if lines[-1] and cv2.getTextSize(trial, FONT, scale, 1)[0][0] > width:
            lines.append(word)
        else:
            lines[-1] = trial
    return lines
