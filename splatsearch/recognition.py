"""The recognition half of the agent's configuration (paper IV.B SOIM, IV.C NVSM, IV.E FEM) with its perception
backends: what ``configs/perception/default.yaml`` sets, and what ``perception calibrate`` and the recognition lab
read. Each part's config lives beside the module it configures."""

from __future__ import annotations

from dataclasses import dataclass, field

from .fem import FEMConfig
from .nvsm import NVSMConfig
from .perception.config import BackendsConfig
from .soim import SOIMConfig


@dataclass
class PerceptionConfig:
    backends: BackendsConfig = field(default_factory=BackendsConfig)
    soim: SOIMConfig = field(default_factory=SOIMConfig)
    nvsm: NVSMConfig = field(default_factory=NVSMConfig)
    fem: FEMConfig = field(default_factory=FEMConfig)
