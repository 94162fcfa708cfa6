"""Running IIN episodes: one agent over an episode set, resumable, writing ``episodes.jsonl``,
``summary.json`` and ``summary.md``. An episode that raises is recorded with its error and the run
goes on; a rerun skips the episodes already in ``episodes.jsonl``.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from splatsearch.executors import LOCAL, Executor, Failure
from splatsearch.sim import SCENES_DIR, SimConfig, make_simulator
from splatsearch.stats import cluster_mean_ci95, format_ci, mcnemar_exact_p, paired_difference_ci95
from splatsearch.task import Agent, nearest_instance

from . import nav_metrics as metrics


@dataclass
class NavigateConfig:
    """The simulator and the success radius of ``splatsearch navigate`` (``configs/navigate/``)."""

    sim: SimConfig = field(default_factory=SimConfig)
    success_distance: float = metrics.SUCCESS_DISTANCE  # metres from a view point that count as success (habitat-lab)
    simulator: str = "embedded"  # or "habitat": HM3D scenes through habitat-sim (splatsearch.sim.habitat)


@dataclass
class RunConfig:
    sim: SimConfig
    success_distance: float = metrics.SUCCESS_DISTANCE
    simulator: str = "embedded"  # make_simulator's kind
    scenes_dir: str = SCENES_DIR  # where habitat scenes are found (habitat-lab's dataset.scenes_dir)


def episode_key(ep) -> str:
    return f"{ep.scene_id}#{ep.episode_id}"


def row_key(row: dict) -> str:
    """:func:`episode_key` of an ``episodes.jsonl`` record."""
    return f"{row['scene_id']}#{row['episode_id']}"


def run_episode(sim, agent: Agent, episode, cfg: RunConfig, on_step: Callable[[int], None] | None = None) -> dict:
    """Run one episode to STOP or the step budget; return its habitat-style measures. ``on_step(steps)``
    is called after every step (progress)."""
    obs = sim.reset(episode)
    goal = sim.goal_observation(episode)  # its ground truth reaches only the oracle detector (sim.ground_truth)
    d0 = metrics.distance_to_goal(sim, sim.state.position, episode)
    metrics.spl(0.0, d0, 0.0)  # fails now, not after the agent's run, for an episode that starts at the goal
    t0 = time.perf_counter()
    agent.reset(goal.rgb, sim.class_of(episode.object_category), goal)
    codes = []
    while not sim.episode_over:
        before, action = sim.state.position[[0, 2]].copy(), agent.act(obs)
        obs = sim.step(action)
        codes.append(metrics.step_code(action.name, before, sim.state.position[[0, 2]]))
        if on_step is not None:
            on_step(sim.steps)
    seconds = time.perf_counter() - t0
    dist = metrics.distance_to_goal(sim, sim.state.position, episode)
    length = metrics.path_length(sim.state.trajectory)
    succ = metrics.success(sim.stopped, dist, cfg.success_distance)
    out = {"scene_id": episode.scene_id, "episode_id": episode.episode_id, "object_category": episode.object_category,
           "goal_object_id": episode.goal_object_id, "success": succ, "spl": metrics.spl(succ, d0, length),
           "distance_to_goal": dist, "start_distance": d0, "path_length": length, "steps": sim.steps,
           "stop_reason": "stop" if sim.stopped else "step_budget", "seconds": seconds,
           "trajectory": [[round(float(p[0]), 3), round(float(p[2]), 3)] for p in sim.state.trajectory],
           "step_codes": "".join(codes)}
    report = agent.episode_report()
    out["module_seconds"] = dict(report.module_seconds) or {"agent_total": seconds}
    if report.step_seconds:
        out["main_loop_s_per_step"] = float(np.median(report.step_seconds))
    if report.step_module_seconds:  # each module's median and mean seconds per step of this episode
        out["module_s_per_step"] = {k: {"median": float(np.median(v)), "mean": float(np.mean(v))}
                                    for k, v in sorted(report.step_module_seconds.items())}
    if report.map_snapshot is not None:
        out["agent_map"] = report.map_snapshot
    for k in ("stop_reason", "recognitions", "goal_class", "step_phases"):
        if getattr(report, k) is not None:
            out[f"agent_{k}"] = _jsonable(getattr(report, k))
    if report.map_snapshot is not None:
        out["matched"] = matched_instance(sim, episode, report.matched)
        out.update(goal_scores(sim, episode, report.map_snapshot.get("objects", [])))
    return out


def is_goal_instance(sim, episode, xz) -> bool:
    """Is the goal the instance of its class nearest to the world point ``xz`` (x, z)? Ground truth,
    for the report only (the agent never sees it)."""
    nearest = nearest_instance(sim.objects(), sim.class_of(episode.object_category), xz,
                               lambda o: (o.center[0], o.center[2]))
    return nearest is not None and str(nearest.object_id) == str(episode.goal_object_id)


def matched_instance(sim, episode, entry) -> str:
    """Which instance FEM's match was: "goal", "other" (the nearest instance of the goal's class is
    another one) or "none"."""
    if entry is None:
        return "none"
    return "goal" if is_goal_instance(sim, episode, np.asarray(entry.centroid)[[0, 2]]) else "other"


def goal_scores(sim, episode, objects: list) -> dict:
    """From the agent's D_O at the end (``map_snapshot()["objects"]``: x, z, class, s_max): the best
    s_max of an entry that is the goal instance (None if the goal never entered D_O) and of the rivals."""
    goal, rivals = [], []
    for x, z, category, s_max in objects:
        if category == sim.class_of(episode.object_category):
            (goal if is_goal_instance(sim, episode, (x, z)) else rivals).append(s_max)
    return {"goal_s_max": max(goal) if goal else None, "rival_s_max": max(rivals, default=0)}


def _jsonable(v):
    if isinstance(v, list):
        return [vars(x) if hasattr(x, "__dict__") else x for x in v]
    return v


def _done_keys(path: Path) -> set[str]:
    if not path.exists():
        return set()
    keys = set()
    for line in path.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:  # a line cut by a killed run: that episode reruns
            continue
        keys.add(row_key(r))
    return keys


def _run_scene(job, emit: Callable[[dict], None] | None = None, on_step=None) -> list[dict]:
    """Run one scene's episodes in order with one simulator (a worker process's unit of work); returns
    their records, or with ``emit`` hands each to it as it finishes (and returns none)."""
    episodes, make_agent, cfg = job
    sim, out = None, []
    try:
        for ep in episodes:
            try:
                if sim is None:
                    sim = make_simulator(ep.scene_id, cfg.sim, cfg.simulator, ep.scene_dataset_config, cfg.scenes_dir)
                agent = make_agent(sim, ep)
                try:
                    rec = run_episode(sim, agent, ep, cfg, on_step)
                finally:
                    agent.close()
            except Exception as e:  # record and go on: one bad episode must not end the run
                rec = _failed(ep, f"{type(e).__name__}: {e}", traceback.format_exc(limit=5))
            if emit is not None:
                emit(rec)
            else:
                out.append(rec)
    finally:
        if sim is not None:
            sim.close()
    return out


def _failed(ep, error: str, trace: str) -> dict:
    """The record of an episode that did not finish: a failure, with its error."""
    return {"scene_id": ep.scene_id, "episode_id": ep.episode_id, "object_category": ep.object_category,
            "success": 0.0, "spl": 0.0, "error": error, "traceback": trace}


def run_episodes(episodes: list, make_agent: Callable, out_dir: str | os.PathLike, cfg: RunConfig,
                 progress: bool = True, executor: Executor = LOCAL, label: str = "episodes") -> list[dict]:
    """Run ``episodes`` (already sharded/limited), appending one JSON line each to ``episodes.jsonl``.

    In this process (``executor`` local with 1 worker) a scene's episodes share one simulator; elsewhere
    (spawned processes, Ray) each episode is a task and ``make_agent`` must be picklable. Lines are
    written by this process as episodes finish, so a killed run resumes. An episode whose task was lost
    (its Ray worker died on every retry) is recorded with its error, as one that raised. The progress bar
    (``label``) counts finished episodes; in this process it also shows the running episode's step.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "episodes.jsonl"
    done = _done_keys(path)
    todo = [e for e in episodes if episode_key(e) not in done]
    by_scene: dict[str, list] = {}
    for e in todo:
        by_scene.setdefault(e.scene_id, []).append(e)
    in_process = executor.kind == "local" and executor.num_workers == 1
    jobs = [(eps, make_agent, cfg) for eps in by_scene.values()] if in_process else \
        [([e], make_agent, cfg) for eps in by_scene.values() for e in eps]
    bar = tqdm(total=len(todo), desc=label, disable=not progress)
    with open(path, "a") as f:
        def write(records):
            for rec in records:
                f.write(json.dumps(rec) + "\n")
                f.flush()
                bar.update()

        if in_process:
            def step(k: int) -> None:
                bar.set_postfix_str(f"step {k}", refresh=k % 10 == 0)

            for job in jobs:
                _run_scene(job, lambda rec: write([rec]), step)
        else:
            for records in executor.imap_unordered(_run_scene, jobs):
                write([_failed(ep, records.error, records.traceback) for ep in records.job[0]]
                      if isinstance(records, Failure) else records)
    bar.close()
    return read_results(path)


def read_results(path: str | os.PathLike) -> list[dict]:
    rows = []
    for line in Path(path).read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


#: The agent's stop reasons (``agent_stop_reason``) for frontiers left on its map that it could not reach.
UNREACHABLE_STOPS = ("frontiers unreachable", "no reachable frontier")


def summarize(rows: list[dict]) -> dict:
    """SR and SPL with 95% home-clustered bootstrap intervals (a home's episodes are resampled together:
    ``scene_id`` is the cluster), and the run's other means."""
    homes = [r["scene_id"] for r in rows]
    sr, *sr_ci = cluster_mean_ci95([r["success"] for r in rows], homes)
    spl, *spl_ci = cluster_mean_ci95([r["spl"] for r in rows], homes)
    ok = [r for r in rows if "error" not in r]
    timed = [r["seconds"] for r in ok if r.get("seconds")]
    return {"episodes": len(rows), "homes": len(set(homes)), "errors": len(rows) - len(ok), "success_rate": sr,
            "success_rate_ci95": sr_ci, "spl": spl, "spl_ci95": spl_ci,
            "successes": int(sum(r["success"] for r in rows)),
            "mean_distance_to_goal": (sum(r["distance_to_goal"] for r in ok) / len(ok)) if ok else None,
            "mean_steps": (sum(r["steps"] for r in ok) / len(ok)) if ok else None,
            "main_loop_s_per_step": (float(np.median([r["main_loop_s_per_step"] for r in ok]))
                                     if ok and all("main_loop_s_per_step" in r for r in ok) else None),
            "module_s_per_step": module_step_seconds(ok),
            "episodes_per_hour": 3600.0 / float(np.mean(timed)) if timed else None,
            "near_goal_no_success": sum(r["distance_to_goal"] < metrics.NEAR_GOAL_M and not r["success"] for r in ok),
            "explored_stops": sum(r.get("agent_stop_reason") == "explored" for r in ok),
            "unreachable_stops": sum(r.get("agent_stop_reason") in UNREACHABLE_STOPS for r in ok),
            "goal_class_wrong": goal_class_wrong(ok),
            **budget_summary(ok),
            **recognition_summary(ok)}


def goal_class_wrong(rows: list[dict]) -> float | None:
    """The share of episodes whose agent searched for another class than the goal's (``agent_goal_class``,
    the class SOIM detected in I^g, against the episode's ``object_category``); None where no row records
    the agent's class."""
    told = [r for r in rows if r.get("agent_goal_class") is not None]
    return sum(r["agent_goal_class"] != r["object_category"] for r in told) / len(told) if told else None


def budget_summary(rows: list[dict]) -> dict:
    """The episodes that ran out of steps (``budget_outs``), and the share of their steps without moving
    (``budget_still_share``: turns, look-arounds, blocked moves; :func:`metrics.steps_without_moving`)."""
    outs = [r for r in rows if r.get("stop_reason") == "step_budget"]
    counts = [metrics.steps_without_moving(r["trajectory"]) for r in outs if "trajectory" in r]
    still, steps = sum(c[0] for c in counts), sum(c[1] for c in counts)
    return {"budget_outs": len(outs), "budget_still_share": still / steps if steps else None,
            "step_shares": metrics.step_shares([r["step_codes"] for r in rows if "step_codes" in r]),
            "budget_step_shares": metrics.step_shares([r["step_codes"] for r in outs if "step_codes" in r]),
            "still_by_phase": metrics.still_by_phase(*_phased(rows)),
            "budget_still_by_phase": metrics.still_by_phase(*_phased(outs))}


def _phased(rows: list[dict]) -> tuple[list[str], list[str]]:
    """The step codes and phases of the rows that record both."""
    both = [r for r in rows if "step_codes" in r and "agent_step_phases" in r]
    return [r["step_codes"] for r in both], [r["agent_step_phases"] for r in both]


def module_step_seconds(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per module: the median over episodes of its median seconds per step, and its mean seconds per step
    over all steps (a module that runs on some steps only, as NVSM, has median 0 and a mean above it)."""
    rows = [r for r in rows if "module_s_per_step" in r]
    names = sorted({k for r in rows for k in r["module_s_per_step"]})
    steps = sum(r["steps"] for r in rows)
    return {k: {"median": float(np.median([r["module_s_per_step"].get(k, {"median": 0.0})["median"] for r in rows])),
                "mean": sum(r["module_s_per_step"].get(k, {"mean": 0.0})["mean"] * r["steps"] for r in rows) / steps}
            for k in names}


def recognition_summary(rows: list[dict]) -> dict:
    """How FEM decided: the share of episodes whose match was the goal / another instance, whose goal
    entered D_O and got a non-zero s_max, NVSM calls
    per episode and the seconds of NVSM + VCICN per call (the issue's ``nvsm_vcicn_s_per_call``); and the
    number of episodes where FEM matched (the goal or not) but the agent never called STOP."""
    rows = [r for r in rows if "matched" in r]
    if not rows:
        return {}
    calls = [sum(1 for x in r.get("agent_recognitions", []) if x["source"] != "frame") for r in rows]
    secs = sum(r["module_seconds"].get("nvsm", 0.0) + r["module_seconds"].get("vcicn", 0.0) for r in rows)
    scored = [r for r in rows if "goal_s_max" in r]
    return {"matched_goal": sum(r["matched"] == "goal" for r in rows) / len(rows),
            "matched_other": sum(r["matched"] == "other" for r in rows) / len(rows),
            "goal_in_db": sum(r["goal_s_max"] is not None for r in scored) / len(scored) if scored else None,
            "goal_scored": sum(bool(r["goal_s_max"]) for r in scored) / len(scored) if scored else None,
            "matched_no_stop": sum(r["matched"] != "none" and r["stop_reason"] != "stop" for r in rows),
            "nvsm_calls_per_episode": float(np.mean(calls)),
            "nvsm_vcicn_s_per_call": secs / sum(calls) if sum(calls) else None,
            **vcicn_use(rows)}


def vcicn_use(rows: list[dict]) -> dict:
    """How often VCICN completed an NVSM call's views (recognitions of source ``vcicn``), in how many episodes,
    and how often it failed (the robot's own view scored instead, ``fallback:vcicn:...``)."""
    sources = [[x["source"] for x in r.get("agent_recognitions", [])] for r in rows]
    return {"vcicn_calls": sum(s.count("vcicn") for s in sources),
            "vcicn_episodes": sum("vcicn" in s for s in sources),
            "vcicn_failures": sum(x.startswith("fallback:vcicn") for s in sources for x in s)}


def paired_differences(rows: list[dict], baseline: list[dict], seed: int = 0) -> dict:
    """SR and SPL of ``rows`` minus ``baseline`` over the episodes both ran (matched by their ``set``, scene
    and episode id), each as :func:`~splatsearch.stats.paired_difference_ci95` with the pairs clustered by
    home (mean, low, high, n: BCa; ``percentile``: the percentile interval's low and high, which
    :func:`navigate.tables.ordering_verdict` also asks); and for SR the discordant pairs (``wins``: only
    ``rows`` succeeded, ``losses``: only ``baseline``) with their exact McNemar p-value."""
    def key(r: dict) -> tuple:
        return r.get("set", 0), row_key(r)

    base = {key(r): r for r in baseline}
    pairs = [(r, base[key(r)]) for r in rows if key(r) in base]
    homes = [r["scene_id"] for r, _ in pairs]
    wins = sum(a["success"] > b["success"] for a, b in pairs)
    losses = sum(a["success"] < b["success"] for a, b in pairs)
    def interval(m: str, method: str) -> dict:
        return paired_difference_ci95([a[m] for a, _ in pairs], [b[m] for _, b in pairs], seed, clusters=homes,
                                      method=method)._asdict()

    return {"n": len(pairs), "homes": len(set(homes)), "wins": wins, "losses": losses,
            "mcnemar_p": mcnemar_exact_p(wins, losses),
            **{m: {**interval(m, "BCa"), "percentile": [interval(m, "percentile")[k] for k in ("low", "high")]}
               for m in ("success", "spl")}}


def module_table(s: dict) -> str:
    """The seconds per step of each module and of the main loop (VCICN excluded), as a markdown table."""
    lines = ["| module | median s / step | mean s / step |", "|---|---|---|"]
    lines += [f"| {k} | {v['median']:.4f} | {v['mean']:.4f} |" for k, v in s["module_s_per_step"].items()]
    if s.get("main_loop_s_per_step") is not None:
        lines.append(f"| main loop (VCICN excluded) | {s['main_loop_s_per_step']:.4f} | - |")
    return "\n".join(lines)


def write_summary(rows: list[dict], out_dir: str | os.PathLike, title: str) -> dict:
    s = summarize(rows)
    out = Path(out_dir)
    (out / "summary.json").write_text(json.dumps(s, indent=2))
    md = [f"# {title}", "", "| episodes | homes | errors | SR | SPL |", "|---|---|---|---|---|",
          f"| {s['episodes']} | {s['homes']} | {s['errors']} | "
          f"{format_ci(s['success_rate'], s['success_rate_ci95'])} | {format_ci(s['spl'], s['spl_ci95'])} |", "",
          "[low, high]: 95% home-clustered bootstrap intervals (a home's episodes resampled together; BCa)."]
    if s["module_s_per_step"]:
        md += ["", module_table(s)]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    return s



