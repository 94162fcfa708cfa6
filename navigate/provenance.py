"""Where a navigation run's cell came from: ``provenance.json`` beside its ``episodes.jsonl``.

It records the code (commit, and whether the tree was dirty, with a hash of the difference), the machine
each run ran on (CPU, libraries, OpenGL renderer: protocol version 1's episodes moved with the machine), the
resolved navigate and agent configs with their hashes, the VCICN checkpoint's hash when VCICN runs, and
the hash of the episode set the cell's episodes were selected from. A cell that is resumed keeps one
record per run, and a run during which the checkout changed says so (run benches from a checkout that
stays put, e.g. a ``git worktree``). A resume whose configs, checkpoint or episode set differ from the
recorded ones is refused, naming the keys that differ (the rows would otherwise mix two experiments).
``navigate report`` reads these records to refuse tables that mix episode sets or commits.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import time
from pathlib import Path

from splatsearch.atomic import atomic_write_text
from splatsearch.config import differing_keys
from splatsearch.errors import UserError

FILE = "provenance.json"
#: What a checkpoint's hash covers: its weights and its configs (not its model card or pictures).
CHECKPOINT_SUFFIXES = (".safetensors", ".bin", ".json", ".txt")


def code_version(source: Path | None = None) -> dict:
    """The git commit of the checkout that holds this code, whether its tree is dirty (tracked changes or
    untracked files that git does not ignore) and a hash of that difference; commit None when the code
    is not in a git checkout (an installed wheel), with the package's version instead."""
    import splatsearch

    root = Path(source or Path(splatsearch.__file__).resolve().parent.parent)

    def git(*a: str) -> str:
        return subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True, check=True).stdout

    try:
        if Path(git("rev-parse", "--show-toplevel").strip()).resolve() != root.resolve():
            raise subprocess.CalledProcessError(1, "git")
        commit, status = git("rev-parse", "HEAD").strip(), git("status", "--porcelain")
        diff = git("diff", "HEAD", "--binary") + status if status else ""
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "version": splatsearch.__version__, "dirty": None, "diff_sha256": None}
    return {"commit": commit, "dirty": bool(status),
            "diff_sha256": hashlib.sha256(diff.encode()).hexdigest() if status else None}


#: The libraries whose releases can move a cell's rows (numerics, image processing, learning, rendering).
LIBRARIES = ("numpy", "scipy", "opencv-python-headless", "torch", "diffusers", "moderngl", "scikit-fmm", "numba")


def machine() -> dict:
    """What besides the code a run's rows may depend on: the CPU model and count, Python, the versions of
    :data:`LIBRARIES` and the embedded simulator's OpenGL renderer (None where no context opens)."""
    import os
    import platform
    from importlib import metadata

    cpuinfo = Path("/proc/cpuinfo")
    fields = dict(ln.split(":", 1) for ln in (cpuinfo.read_text().split("\n\n")[0].splitlines()
                                               if cpuinfo.is_file() else []) if ":" in ln)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    cpu = (f"{fields['model name']} (family {fields.get('cpu family')}, model {fields.get('model')})"
           if "model name" in fields else platform.processor() or platform.machine())
    libraries = {}
    for name in LIBRARIES:
        try:
            libraries[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libraries[name] = None
    try:
        from splatsearch.sim.renderer import SceneRenderer

        info = SceneRenderer.context().info
        gl = f"{info['GL_RENDERER']}; {info['GL_VERSION']}"
    except Exception:  # no EGL here: the record says so rather than failing the bench
        gl = None
    return {"cpu": cpu, "cpus": os.cpu_count(),
            "python": platform.python_version(), "libraries": libraries, "gl": gl}


def machine_id(m: dict | None) -> str:
    """A short name of a :func:`machine` record: ``CPU xN, GL renderer, numpy V, torch V``."""
    if not m:
        return "unknown"
    lib = m.get("libraries") or {}
    return f"{m['cpu']} x{m['cpus']}, {m['gl'] or 'no GL'}, numpy {lib.get('numpy')}, torch {lib.get('torch')}"


def code_id(version: dict) -> str:
    """A short name of a code version: ``abc1234``, ``abc1234+dirty.<diff>``, or ``version 0.1.0``."""
    if version.get("commit") is None:
        return f"version {version.get('version')}"
    c = version["commit"][:7]
    return f"{c}+dirty.{version['diff_sha256'][:8]}" if version.get("dirty") else c


def config_sha256(cfg: dict | None) -> str | None:
    return None if cfg is None else hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()


def checkpoint_sha256(folder: str | Path) -> str:
    """SHA-256 over a checkpoint folder's weight and config files (relative path and bytes, in path order)."""
    folder = Path(folder)
    h = hashlib.sha256()
    for f in sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix in CHECKPOINT_SUFFIXES):
        h.update(f.relative_to(folder).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        h.update(b"\0")
    return h.hexdigest()


def describe(agent: str, split_sha256: str, split_episodes: int, navigate_cfg: dict, agent_cfg: dict | None,
             checkpoint: str | None, selection: dict) -> dict:
    """A cell's provenance, less its runs: what must stay the same for its rows to belong together."""
    return {"agent": agent, "episodes_sha256": split_sha256, "split_episodes": split_episodes,
            "selection": selection, "navigate_config": navigate_cfg, "agent_config": agent_cfg,
            "config_sha256": config_sha256({"navigate": navigate_cfg, "agent": agent_cfg}),
            "checkpoint": checkpoint, "checkpoint_sha256": checkpoint_sha256(checkpoint) if checkpoint else None}


def read(out: str | Path) -> dict | None:
    p = Path(out) / FILE
    return json.loads(p.read_text()) if p.is_file() else None


def record_run(out: str | Path, cell: dict, rows_before: int) -> dict:
    """Add this run to ``out``'s provenance (after checking that it continues the same experiment) and
    return the whole record. ``rows_before``: rows ``episodes.jsonl`` already holds."""
    out = Path(out)
    old = read(out)
    run = {**code_version(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "rows_before": rows_before,
           "machine": machine()}
    if old is None:
        rec = {**cell, "runs": [run]}
    else:
        diff = [k for k in ("agent", "episodes_sha256", "checkpoint_sha256") if old.get(k) != cell[k]]
        diff += [f"navigate_config.{k}" for k in differing_keys(old.get("navigate_config"), cell["navigate_config"])]
        diff += [f"agent_config.{k}" for k in differing_keys(old.get("agent_config"), cell["agent_config"])]
        if diff:
            raise UserError(f"{out} holds a run that differs from this one in {', '.join(diff)}; resuming would mix "
                            f"them: give a new --out, or delete {out} to start over")
        rec = {**old, "selection": cell["selection"], "runs": old["runs"] + [run]}
    atomic_write_text(out / FILE, json.dumps(rec, indent=2))
    return rec


def finish_run(out: str | Path) -> None:
    """Close the last run of ``out``'s record: when the checkout changed while it ran (another commit, or
    other uncommitted changes), its rows may come from either version, and ``code_changed`` says to which."""
    out = Path(out)
    rec = read(out)
    now = code_version()
    start = {k: rec["runs"][-1].get(k) for k in now}
    if now != start:
        rec["runs"][-1]["code_changed"] = code_id(now)
        atomic_write_text(out / FILE, json.dumps(rec, indent=2))


def _row_run_ids(rec: dict | None, rows: int, name) -> list[str]:
    """``name(run)`` of each run of a cell of ``rows`` rows that added rows, in order and without repeats;
    ``unknown`` for rows written before the cell had a record, or for a cell without one."""
    if rec is None:
        return ["unknown"]
    runs = rec["runs"]
    ends = [r["rows_before"] for r in runs[1:]] + [rows]
    ids = [name(r) for r, end in zip(runs, ends) if end > r["rows_before"]]
    return (["unknown"] if runs[0]["rows_before"] else []) + sorted(set(ids), key=ids.index)


def code_ids(rec: dict | None, rows: int) -> list[str]:
    """The code versions whose rows a cell of ``rows`` rows holds."""
    return _row_run_ids(rec, rows, lambda r: code_id(r) + (f" (changed to {r['code_changed']} while it ran)"
                                                          if r.get("code_changed") else ""))


def machine_ids(rec: dict | None, rows: int) -> list[str]:
    """The machines (:func:`machine_id`) whose rows a cell of ``rows`` rows holds (``unknown`` for runs
    recorded before runs named their machine)."""
    return _row_run_ids(rec, rows, lambda r: machine_id(r.get("machine")))
