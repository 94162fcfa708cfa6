"""Harvesting VCICN training data (paper V.A): SplatSearch without VCICN explores each training home;
at every NVSM trigger the N_R masked 3DGS renders around the object become one sample, together
with the simulator's complete render at the same cameras (the target the paper needed but does not
spell out).

One shard per home (``shard-<home>.tar``, written under a temporary name and renamed) and then a
record ``homes/home-<home>.json`` with the shard's size, SHA-256 and sample count. A rerun keeps a home
only when its shard still matches its record (:func:`home_problem`) and harvests the others again;
``manifest.json`` sums up counts per class, missing-pixel statistics, skipped samples with their
reasons, the config, seed and code version.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from splatsearch import __version__
from splatsearch.agent import AgentConfig, SplatSearchAgent
from splatsearch.atomic import atomic_write_text
from splatsearch.errors import UserError
from splatsearch.executors import LOCAL, Executor, Failure
from splatsearch.nvsm import NVSMConfig
from splatsearch.perception import make_backends
from splatsearch.perception.config import BackendsConfig
from splatsearch.shards import HarvestedSample, SampleMeta, ShardWriter
from splatsearch.sim import EmbeddedSimulator, RobotBody, SimConfig, make_simulator
from splatsearch.task import nearest_instance, prompt_for

GENERATOR = f"splatsearch-harvest/{__version__}"


@dataclass
class HarvestConfig:
    sim: SimConfig = field(default_factory=lambda: SimConfig(max_steps=300))
    # the splatsearch preset's views (hybrid: what the agent matches) at the bench's NVSM size
    # SOIM on the oracle (the simulator's masks): the samples' objects and targets are ground truth either way
    agent: AgentConfig = field(default_factory=lambda: AgentConfig(
        use_vcicn=False, use_scs=False, use_vcs=False, nvsm_views="hybrid", nvsm=NVSMConfig(image_size=128),
        backends=BackendsConfig(detector="oracle", segmenter="oracle")))
    min_missing: float = 0.02  # views 1.. missing less than this on average: nothing to inpaint, skipped
    max_missing: float = 0.97  # ... more than this: nothing to condition on, skipped
    min_object_fraction: float = 0.02  # the object must cover this much of the targets (views 1..) on average
    # a view whose render shows the object (on >= min_object_fraction of its pixels) but whose target shows
    # it on fewer than this share of those pixels looks at something else (a wall the sparse map lacks); ours,
    # not chosen by measurement
    min_target_object_ratio: float = 0.25


def _gt_object(sim: EmbeddedSimulator, category: str, centroid: np.ndarray):
    """The simulator object of this class nearest the SOIM centroid (metadata only; the agent never sees it)."""
    return nearest_instance(sim.objects(), category, centroid)


def make_sample(sim: EmbeddedSimulator, key: str, entry, views,
                cfg: HarvestConfig) -> tuple[HarvestedSample | None, str | None, dict]:
    """Targets at the NVSM cameras, degeneracy checks; returns (sample or None, skip reason, stats)."""
    size = views.images.shape[1:3]
    targets, inst = [], []
    for pose, K in zip(views.poses_c2w, views.Ks):
        r = sim.render(pose, K, (size[1], size[0]))
        targets.append(r.rgb)
        inst.append(r.instance)
    targets = np.stack(targets)
    obj = _gt_object(sim, entry.category, entry.centroid)
    missing = float(views.masks[1:].mean())
    object_fraction = float(np.mean([(i == obj.object_id).mean() for i in inst[1:]])) if obj else 0.0
    observed = ~views.masks[1:]
    diff = (views.images[1:].astype(np.float64) - targets[1:].astype(np.float64)) ** 2
    mse = float(diff[observed].mean()) if observed.any() else math.nan
    shown = views.object_masks[1:].reshape(len(inst) - 1, -1).sum(1)  # the object's pixels in each render
    seen = [int((i == obj.object_id).sum()) if obj else 0 for i in inst[1:]]
    lost = [k + 1 for k, (a, b) in enumerate(zip(shown, seen))
            if a >= cfg.min_object_fraction * inst[0].size and b < cfg.min_target_object_ratio * a]
    stats = {"missing": missing, "object_fraction": object_fraction, "target_lost_views": len(lost),
             "psnr_observed": 10 * math.log10(255.0 ** 2 / mse) if mse and mse > 0 else math.nan}
    reason = None
    if missing < cfg.min_missing:
        reason = f"masks nearly empty beyond view 0 (missing {missing:.3f})"
    elif missing > cfg.max_missing:
        reason = f"masks nearly full (missing {missing:.3f})"
    elif object_fraction < cfg.min_object_fraction:
        reason = f"object mostly outside the views (covers {object_fraction:.3f})"
    elif lost:
        reason = f"the targets of views {lost} do not show the object their renders show"
    if reason:
        return None, reason, stats
    meta = SampleMeta(object_class=entry.category, prompt=prompt_for(entry.category), scene_id=sim.scene_id,
                      object_id=int(obj.object_id) if obj else -1, poses=views.poses_c2w, K=views.Ks[1],
                      centroid=views.centroid, r_v=float(views.radius_m),
                      opacity_threshold=float(cfg.agent.nvsm.opacity_threshold), generator_version=GENERATOR,
                      extra={"K_view0": views.Ks[0].tolist(), "soim_entry": int(entry.index),
                             "elevation_deg": float(views.elevation_deg), **stats})
    objects = np.stack([i == obj.object_id for i in inst]) if obj else None  # the object in each target
    return HarvestedSample(key, views.images, views.masks, targets, meta, objects), None, stats


def harvest_home(scene_id: str, out_dir: Path, cfg: HarvestConfig, seed: int, home_index: int) -> dict:
    """Explore one home and write its shard; returns this home's record for the manifest."""
    sim = make_simulator(scene_id, cfg.sim)
    agent = SplatSearchAgent(cfg.agent, make_backends(cfg.agent.backends, ground_truth=sim.ground_truth),
                             body=RobotBody.of(sim))
    rng = np.random.default_rng([seed, home_index])
    record = {"scene_id": scene_id, "home_index": home_index, "seed": seed, "samples": 0, "skipped": [],
              "classes": {}, "missing": [], "psnr_observed": []}
    samples: list[HarvestedSample] = []

    def on_nvsm(entry, views, obs):
        key = f"{scene_id.replace('/', '_')}_{len(samples) + len(record['skipped']):04d}"
        sample, reason, stats = make_sample(sim, key, entry, views, cfg)
        if sample is None:
            record["skipped"].append({"key": key, "class": entry.category, "reason": reason})
            return
        samples.append(sample)
        record["classes"][entry.category] = record["classes"].get(entry.category, 0) + 1
        record["missing"].append(stats["missing"])
        record["psnr_observed"].append(stats["psnr_observed"])

    agent.on_nvsm.append(on_nvsm)
    try:
        obs = sim.reset_to(sim.random_navigable_point(rng), float(rng.uniform(-math.pi, math.pi)))
        agent.reset(None, None)
        while not sim.episode_over:
            obs = sim.step(agent.act(obs))
        record["steps"] = sim.steps
    finally:
        agent.close()
        sim.close()
    shard = shard_path(out_dir, home_index)
    shard.unlink(missing_ok=True)  # a redone home that now has no sample keeps no old shard
    if samples:
        with ShardWriter(out_dir, max_samples=1 << 30, start_index=home_index) as writer:
            for s in samples:
                writer.write(s)
    record["samples"] = len(samples)
    record["shard"] = shard_fingerprint(shard) if samples else None
    # last: a home with a record is done
    atomic_write_text(record_path(out_dir, home_index), json.dumps(record, indent=2))
    return record


def record_path(out_dir: Path, home_index: int) -> Path:
    return out_dir / "homes" / f"home-{home_index:06d}.json"


def shard_path(out_dir: Path, home_index: int) -> Path:
    return out_dir / f"shard-{home_index:06d}.tar"


def shard_fingerprint(path: Path) -> dict:
    """What a record remembers of its shard: name, size in bytes and SHA-256."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return {"name": path.name, "bytes": path.stat().st_size, "sha256": digest.hexdigest()}


def home_problem(out_dir: Path, home_index: int) -> str | None:
    """None if the home is done and its shard is the one its record describes; otherwise what is wrong."""
    path = record_path(out_dir, home_index)
    if not path.is_file():
        return "not harvested yet"
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return f"its record {path.name} is unreadable ({e})"
    if "shard" not in record:
        return f"its record {path.name} has no shard checksum (written before records had one)"
    shard, want = shard_path(out_dir, home_index), record["shard"]
    if want is None:
        return f"{shard.name} exists but its record says the home has no sample" if shard.exists() else None
    if not shard.is_file():
        return f"{shard.name} is missing"
    if shard.stat().st_size != want["bytes"]:
        return f"{shard.name} is {shard.stat().st_size} bytes, its record says {want['bytes']}"
    if shard_fingerprint(shard)["sha256"] != want["sha256"]:
        return f"{shard.name} does not match its record's SHA-256"
    return None


def harvest_homes(jobs: list[tuple], out_dir: Path, executor: Executor = LOCAL, job=None) -> int:
    """Harvest ``(scene_id, out, cfg, seed, index)`` jobs, one task per home on ``executor``, each with
    ``job`` (a picklable ``job tuple -> record``; default: this module's VCICN samples); returns the
    number of samples. A home that fails (after Ray's retries) leaves no record, so a rerun harvests it
    again; the others finish, and then one error names the failed homes. On Ctrl-C, the workers are
    stopped and their partial files removed before it re-raises."""
    from tqdm import tqdm

    remove_partial(out_dir)  # leftovers of a run killed outright
    if not jobs:  # every home done: no bar of nothing
        return 0
    bar, total, failed = tqdm(total=len(jobs), desc="homes"), 0, []
    try:
        for rec in executor.imap_unordered(job or _harvest_job, jobs):
            if isinstance(rec, Failure):
                failed.append(rec)
                bar.write(f"harvest: home {rec.job[4]} ({rec.job[0]}) failed: {rec.error}\n{rec.traceback}")
            else:
                total += rec["samples"]
            bar.update()
            bar.set_postfix(samples=total)
    except KeyboardInterrupt:  # the executor has stopped its workers when its generator closed
        remove_partial(out_dir)
        raise
    finally:
        bar.close()
    remove_partial(out_dir)  # a failed home's unfinished shard
    if failed:
        raise UserError(f"{len(failed)} of {len(jobs)} homes failed: "
                        + "; ".join(f"home {f.job[4]}: {f.error}" for f in failed)
                        + ". The other homes are done; rerun the same command to harvest the failed ones again")
    return total


def _harvest_job(job: tuple) -> dict:
    scene_id, out, cfg, seed, index = job
    return harvest_home(scene_id, Path(out), cfg, seed, index)


#: Files that mark a folder as another command's output: a VCICN checkpoint or a trainer's run, a navigation run.
OTHER_OUTPUTS = {"model_index.json": "a VCICN checkpoint", "losses.jsonl": "a training run",
                 "episodes.jsonl": "a navigation run", "bench.json": "a bench", "provenance.json": "a navigation run"}


def refuse_other_outputs(out_dir: Path) -> None:
    """Refuse to harvest into a folder that holds another command's output (:data:`OTHER_OUTPUTS`, or an
    accelerate ``checkpoint-N`` folder): its shards would be mixed into a checkpoint or a run."""
    found = [f"{name} ({what})" for name, what in OTHER_OUTPUTS.items() if (out_dir / name).exists()]
    found += [f"{p.name} (a training checkpoint)" for p in sorted(out_dir.glob("checkpoint-*"))[:1]]
    if found:
        raise UserError(f"{out_dir} holds {', '.join(found)}: harvest into a folder of its own (--out)")


def remove_partial(out_dir: Path) -> None:
    """Delete the ``*.tmp`` files of unfinished writes (shards, records, manifest)."""
    for p in [*out_dir.glob("*.tmp"), *out_dir.glob("homes/*.tmp")]:
        p.unlink(missing_ok=True)


def read_records(out_dir: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out_dir / "homes").glob("home-*.json"))]


def write_manifest(out_dir: Path, cfg_dict: dict, seed: int) -> dict:
    """``manifest.json``: counts per class, missing-pixel statistics, skipped samples, shards, config."""
    records = read_records(out_dir)
    classes: dict[str, int] = {}
    missing, psnr, skipped = [], [], []
    for r in records:
        for k, v in r["classes"].items():
            classes[k] = classes.get(k, 0) + v
        missing += r["missing"]
        psnr += [p for p in r["psnr_observed"] if p == p]
        skipped += [dict(s, scene_id=r["scene_id"]) for s in r["skipped"]]
    manifest = {
        "samples": int(sum(r["samples"] for r in records)), "homes": len(records), "classes": classes,
        "samples_per_home": {r["scene_id"]: r["samples"] for r in records},
        "missing_fraction": {"mean": float(np.mean(missing)) if missing else None,
                             "median": float(np.median(missing)) if missing else None},
        "target_render_psnr_on_observed": float(np.mean(psnr)) if psnr else None,
        "skipped": skipped, "shards": sorted(p.name for p in out_dir.glob("shard-*.tar")),
        "config": cfg_dict, "seed": seed, "generator_version": GENERATOR}
    atomic_write_text(out_dir / "manifest.json", json.dumps(manifest, indent=2))
    return manifest
