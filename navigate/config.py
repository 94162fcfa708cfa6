"""``NavigateConfig``: the simulator and the success radius of ``splatsearch navigate`` (``configs/navigate/``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from splatsearch.sim.embedded import SimConfig

from .metrics import SUCCESS_DISTANCE


@dataclass
class NavigateConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    success_distance: float = SUCCESS_DISTANCE
    simulator: str = "embedded"  # or "habitat": HM3D scenes through habitat-sim (splatsearch.sim.habitat)
