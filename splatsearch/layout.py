"""Where the presets (``configs``) and the shipped models are.

In a checkout the presets sit beside ``splatsearch/`` (docs/architecture.md); a wheel (``pip install .``)
carries them inside the package, under ``splatsearch/configs``. The applications (``datagen``, ``train``,
``eval``, ``navigate``) are installed beside the library in either case.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent

#: The presets, ``configs/<group>/<name>.yaml`` (``$SPLATSEARCH_CONFIGS`` overrides).
CONFIGS = Path(os.environ.get("SPLATSEARCH_CONFIGS") or (
    _PACKAGE / "configs" if (_PACKAGE / "configs").is_dir() else _PACKAGE.parent / "configs"))

#: The VCICN pipeline trained on the embedded homes, shipped in the package (its MODEL_CARD.md: data,
#: commands, numbers); agents that use VCICN take it when no checkpoint is given.
SHIPPED_VCICN = _PACKAGE / "models" / "vcicn_embedded"
