"""Benchmark reports: one table on stdout and the same numbers as JSON."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path


def machine() -> dict:
    return {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}


def print_table(results: dict, targets: dict | None = None, title: str = "benchmark") -> None:
    """``key | value | target`` rows; targets are strings such as ``">= 100"``."""
    targets = targets or {}
    rows = [(k, f"{v:.4g}" if isinstance(v, float) else str(v), targets.get(k, "")) for k, v in results.items()]
    w0 = max(len(r[0]) for r in rows + [("metric", "", "")])
    w1 = max(len(r[1]) for r in rows + [("", "value", "")])
    print(f"\n{title}\n{'metric'.ljust(w0)} | {'value'.rjust(w1)} | target")
    print(f"{'-' * w0}-+-{'-' * w1}-+-------")
    for k, v, t in rows:
        print(f"{k.ljust(w0)} | {v.rjust(w1)} | {t}")


def write_json(path: str | os.PathLike | None, results: dict, targets: dict | None = None) -> None:
    if path is None:
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"results": results, "targets": targets or {}, "machine": machine()}, indent=2))
