"""An episode as a Rerun recording (``navigate run --rerun FILE.rrd``), the way robotics users look at runs.

Per step (timeline ``step``): the robot's RGB and depth, its position on the top-down map; every
``map_every`` steps the agent's occupancy and value maps (Eq. 1's VLFM-style map) and D_O's candidates with
their s_max; per NVSM call, each view, its missing-pixel mask and VCICN's fill; the goal image I^g once.
Entities live under ``<episode>/``. Needs ``pip install -e '.[rerun]'``; open the file with ``rerun FILE.rrd``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import UserError


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise UserError("--rerun records with the rerun-sdk: pip install -e '.[rerun]' (or pip install rerun-sdk)") \
            from None
    return rr


def episode_path(episode) -> str:
    """The entity root of an episode: its scene and id, e.g. ``val_3/episode_0`` for embedded/val/3 episode 0."""
    return f"{'_'.join(str(episode.scene_id).split('/')[-2:])}/episode_{episode.episode_id}"


class RunRecording:
    """One ``.rrd`` for a run's episodes, written to ``path.tmp`` and renamed by :meth:`close` (a run cut short
    leaves no half-written recording under ``path``)."""

    def __init__(self, path: str | os.PathLike, map_every: int = 10):
        rr = _rerun()
        self.path, self.map_every = Path(path), map_every
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self.rec = rr.RecordingStream("splatsearch")
        self.rec.save(str(self._tmp))

    def close(self) -> Path:
        self.rec.flush()
        self.rec.disconnect()
        self._tmp.replace(self.path)
        return self.path


class RecordedAgent:
    """The agent ``inner`` with every step and NVSM call of its episode written to ``recording``."""

    def __init__(self, inner, recording: RunRecording, sim, episode):
        self.inner, self.recording, self.sim, self.root = inner, recording, sim, episode_path(episode)
        self.steps = 0
        for hook, fn in (("on_nvsm", self._nvsm), ("on_completion", self._completion)):
            if hasattr(inner, hook):
                getattr(inner, hook).append(fn)

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def _log(self, path: str, item) -> None:
        self.recording.rec.log(f"{self.root}/{path}", item)

    def reset(self, goal_rgb, category, goal_obs=None):
        rr = _rerun()
        self.recording.rec.set_time("step", sequence=0)
        if goal_rgb is not None:
            self._log("goal_image", rr.Image(np.asarray(goal_rgb)))
        return self.inner.reset(goal_rgb, category, goal_obs)

    def act(self, obs):
        rr = _rerun()
        self.recording.rec.set_time("step", sequence=self.steps)
        self._log("camera/rgb", rr.Image(obs.rgb))
        self._log("camera/depth", rr.DepthImage(obs.depth, meter=1.0))
        action = self.inner.act(obs)
        xz = obs.pose_c2w[[0, 2], 3]
        self._log("map/robot", rr.Points2D([xz], radii=0.1, colors=[(255, 60, 60)]))
        self._log("map/action", rr.TextLog(action.name))
        if self.steps % self.recording.map_every == 0:
            self._maps()
        self.steps += 1
        return action

    def _maps(self) -> None:
        """The occupancy and value maps as images (one pixel per cell) and D_O's candidates on them."""
        rr = _rerun()
        occ, value = getattr(self.inner, "occupancy", None), getattr(self.inner, "value_map", None)
        if occ is None:
            return
        img = np.full(occ.explored.shape + (3,), 40, np.uint8)
        img[occ.explored] = (200, 200, 200)
        img[occ.occupied] = (30, 30, 120)
        self._log("occupancy", rr.Image(img))
        if value is not None:
            shown = np.where(value.confidence > 0, value.value, np.nan).astype(np.float32)
            self._log("value_map", rr.DepthImage(np.nan_to_num(shown, nan=0.0), colormap="viridis"))
        db, scores = getattr(self.inner, "db", None), getattr(self.inner, "scores", {})
        if db is not None and db.entries:
            cells = occ.grid.to_cells(np.array([e.centroid[[0, 2]] for e in db.entries]))
            labels = [f"{e.category} s_max={int(scores.get(e.index, 0))}" for e in db.entries]
            self._log("occupancy/candidates", rr.Points2D(cells[:, ::-1], labels=labels, radii=2.0))

    def _nvsm(self, entry, views, obs) -> None:
        rr = _rerun()
        for k, (image, mask) in enumerate(zip(views.images, views.masks)):
            self._log(f"nvsm/{entry.category}_{entry.index}/view_{k}", rr.Image(image))
            self._log(f"nvsm/{entry.category}_{entry.index}/view_{k}/missing",
                      rr.SegmentationImage(np.asarray(mask > 0.5, np.uint8)))

    def _completion(self, entry, views, images, source) -> None:
        rr = _rerun()
        for k, image in enumerate(images):
            self._log(f"vcicn/{entry.category}_{entry.index}/view_{k}", rr.Image(np.asarray(image)))
        self._log(f"vcicn/{entry.category}_{entry.index}/source", rr.TextLog(source))


class RecordingFactory:
    """``(sim, episode) -> agent`` of ``factory``, each agent recorded into one :class:`RunRecording`."""

    def __init__(self, factory, recording: RunRecording):
        self.factory, self.recording = factory, recording

    def __getattr__(self, name):
        return getattr(self.factory, name)

    def __call__(self, sim, episode=None):
        return RecordedAgent(self.factory(sim, episode), self.recording, sim, episode)
