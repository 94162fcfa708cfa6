"""Agent presets (``configs/agent/``) and the picklable factory that builds one agent per simulator.

A preset is layered: the dataclass defaults of :class:`~splatsearch.agent.AgentConfig` <- the perception
preset ``configs/perception/default.yaml`` (SOIM, NVSM, FEM and the backends, which
``perception calibrate`` and the recognition lab read too) <- ``configs/agent/splatsearch.yaml`` <- the
named ablation, which lists only what differs <- ``key=value`` overrides. ``NAME@PERCEPTION`` adds the
perception preset ``configs/perception/PERCEPTION.yaml`` right after the default one: ``splatsearch@oracle``
is the full agent with the simulator's ground truth as SOIM's detector and segmenter (a diagnostic).

An agent that uses VCICN and is given no checkpoint takes the one shipped with the package
(:data:`~splatsearch.layout.SHIPPED_VCICN`, trained on the embedded homes), and says so.
"""

from __future__ import annotations

import sys

from . import config
from .config import load_config
from .errors import UserError


def preset_names() -> list[str]:
    """The agent presets of ``configs/agent/``."""
    return sorted(p.stem for p in (config.CONFIG_ROOT / "agent").glob("*.yaml"))


def is_agent_name(name: str) -> bool:
    """Is ``name`` a preset of ``configs/agent/``, or ``PRESET@PERCEPTION`` with a perception preset?"""
    preset, _, perception = name.partition("@")
    return preset in preset_names() and (not perception or (config.CONFIG_ROOT / "perception" /
                                                            f"{perception}.yaml").is_file())


def load_agent_config(name: str, overrides=()):
    """The agent preset ``name`` (see the module docstring for its layers)."""
    from .agent import AgentConfig

    preset, _, perception = name.partition("@")
    root = config.CONFIG_ROOT / "perception"
    presets = [root / "default.yaml", *([root / f"{perception}.yaml"] if perception else []), "splatsearch"]
    return load_config(AgentConfig, "agent", presets if preset == "splatsearch" else [*presets, preset], overrides)


def shipped_vcicn() -> str | None:
    """The VCICN folder shipped with the package, or None where this installation has none."""
    from .layout import SHIPPED_VCICN

    return str(SHIPPED_VCICN) if (SHIPPED_VCICN / "model_index.json").is_file() else None


class AgentFactory:
    """``(sim, episode) -> SplatSearchAgent`` for an agent preset; picklable, so that worker processes
    build their own. The VCICN pipeline and the backends are loaded once per process, on first use; the
    oracle backends read the ground truth of the simulator of the agent built last."""

    def __init__(self, name: str, checkpoint: str | None = None, agent_overrides=()):
        if not is_agent_name(name):
            raise UserError(f"unknown agent preset {name!r}; available: {preset_names()}, each also as "
                            "NAME@oracle (oracle perception)")
        self.name, self.checkpoint = name, checkpoint
        self.agent_cfg = load_agent_config(name, agent_overrides)
        if self.agent_cfg.use_vcicn and checkpoint is None:
            checkpoint = self.checkpoint = shipped_vcicn()
            if checkpoint is None:
                print(f"{name}: no --checkpoint given and none shipped, so VCICN is off and FEM scores the raw "
                      "NVSM renders (the no_vcicn ablation)", file=sys.stderr)
                self.agent_cfg.use_vcicn = False
            else:
                print(f"{name}: no --checkpoint given: VCICN is the shipped checkpoint {checkpoint} (trained on "
                      "the embedded homes; its MODEL_CARD.md says how)", file=sys.stderr)
        if self.agent_cfg.use_vcicn:
            from .vcicn.pipeline import check_vcicn_folder

            check_vcicn_folder(checkpoint)  # fail now, not in every episode
        self._loaded, self._sim = None, None

    def __getstate__(self):
        return {**self.__dict__, "_loaded": None, "_sim": None}

    def _ground_truth(self, obs):
        """The oracle backends' source: the simulator of the agent built last (backends outlive scenes)."""
        return self._sim.ground_truth(obs)

    def __call__(self, sim, episode=None):
        from .agent import SplatSearchAgent
        from .task import RobotBody

        if self._loaded is None:
            from .perception.factories import make_backends

            pipeline = None
            if self.agent_cfg.use_vcicn:
                from diffusers.utils import logging as diffusers_logging
                from transformers.utils import logging as transformers_logging

                from .vcicn.pipeline import VCICNPipeline

                for lib in (diffusers_logging, transformers_logging):  # no loading bars inside the episodes' bar
                    lib.disable_progress_bar()
                pipeline = VCICNPipeline.from_pretrained(self.checkpoint)
                pipeline.set_progress_bar_config(disable=True)
            self._loaded = (make_backends(self.agent_cfg.backends, ground_truth=self._ground_truth), pipeline)
        self._sim = sim
        views = None
        if self.agent_cfg.nvsm_views == "simulator":
            from .perception.oracle import OracleViews

            views = OracleViews(sim)
        return SplatSearchAgent(self.agent_cfg, *self._loaded, view_source=views, body=RobotBody.of(sim))
