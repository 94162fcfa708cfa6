"""``splatsearch datagen bench``: harvest throughput and data quality on this machine."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _harvest(out: Path, homes: str, steps: int, workers: int, executor: str = "local") -> tuple[float, dict]:
    import json

    cmd = [sys.executable, "-m", "splatsearch.cli", "datagen", "harvest", "--scenes", homes, "--out", str(out),
           "--num-workers", str(workers), "--executor", executor, "--set", f"sim.max_steps={steps}"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t, json.loads((out / "manifest.json").read_text())


def _shard_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("shard-*.tar"))}


def run_bench(args: argparse.Namespace) -> int:
    from splatsearch.report import print_table, write_json

    with tempfile.TemporaryDirectory() as d:
        one_s, m1 = _harvest(Path(d) / "w1", f"0:{args.homes}", args.steps, 1)
        two_s, m2 = _harvest(Path(d) / "w2", f"{args.homes}:{3 * args.homes}", args.steps, 2)
        if args.ray:  # the same homes on a local Ray with 2 CPUs: its overhead, and the same bytes
            ray_s, m3 = _harvest(Path(d) / "ray2", f"{args.homes}:{3 * args.homes}", args.steps, 2, "ray")
            same = _shard_bytes(Path(d) / "w2") == _shard_bytes(Path(d) / "ray2")
    res = {"samples_per_min": 60 * m1["samples"] / one_s,
           "samples_per_min_2_workers": 60 * m2["samples"] / two_s,
           "mean_missing_fraction": m1["missing_fraction"]["mean"],
           "target_render_psnr_on_observed": m1["target_render_psnr_on_observed"],
           "samples_per_home": (m1["samples"] + m2["samples"]) / (m1["homes"] + m2["homes"]),
           "steps_per_home": args.steps}
    for k, v in sorted({c: m1["classes"].get(c, 0) + m2["classes"].get(c, 0)
                        for c in set(m1["classes"]) | set(m2["classes"])}.items()):
        res[f"yield_{k}"] = v
    if args.ray:
        res.update(samples_per_min_2_workers_ray=60 * m3["samples"] / ray_s, ray_seconds_over_local=ray_s - two_s,
                   ray_shards_identical=same)
    targets = {"target_render_psnr_on_observed": ">= 20"}
    print_table(res, targets, f"harvest (the default harvest config, {args.steps} steps per home)")
    write_json(args.json, res, targets)
    return 0
