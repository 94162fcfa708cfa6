"""Where the applications (``datagen``, ``train``, ``eval``, ``navigate``) and the presets (``configs``) are.

In a checkout they sit beside ``splatsearch/`` (docs/architecture.md). A wheel (``pip install .``)
installs only the ``splatsearch`` package: the applications go inside it, under ``splatsearch/_apps``, and
the presets under ``splatsearch/configs``, so that no top-level ``eval`` or ``train`` lands in
site-packages beside another distribution's. :func:`use_applications` puts their folder on ``sys.path``
for this process (and the processes it spawns), which ``splatsearch``'s entry point does first.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_WHEEL_APPS = _PACKAGE / "_apps"

#: The folder holding ``datagen/``, ``train/``, ``eval/`` and ``navigate/``.
APPLICATIONS = _WHEEL_APPS if _WHEEL_APPS.is_dir() else _PACKAGE.parent
#: The presets, ``configs/<group>/<name>.yaml`` (``$SPLATSEARCH_CONFIGS`` overrides).
CONFIGS = Path(os.environ.get("SPLATSEARCH_CONFIGS") or (
    _PACKAGE / "configs" if (_PACKAGE / "configs").is_dir() else _PACKAGE.parent / "configs"))

#: The VCICN pipeline trained on the embedded homes, shipped in the package (its MODEL_CARD.md: data,
#: commands, numbers); agents that use VCICN take it when no checkpoint is given.
SHIPPED_VCICN = _PACKAGE / "models" / "vcicn_embedded"


def use_applications() -> None:
    """Make ``import datagen`` (and train, eval, navigate) find this installation's applications."""
    if str(APPLICATIONS) not in sys.path:
        sys.path.insert(0, str(APPLICATIONS))
