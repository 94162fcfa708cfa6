"""``--executor ray`` (issue 30): the same shards and episode rows as the local executor, a killed Ray worker
costs only its task, and without Ray the option is one clear line."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from splatsearch.cli import main
from splatsearch.errors import UserError
from splatsearch.executors import Executor, Failure

ray = pytest.importorskip("ray", reason="the Ray extra: pip install -e '.[ray]'")

from test_datagen import TINY  # noqa: E402  (tests/ is on sys.path under pytest)


def _harvest(out, *extra):
    args = ["datagen", "harvest", "--scenes", "0:2", "--out", str(out), "--config", "tiny", *extra]
    for o in TINY:
        args += ["--set", o]
    assert main(args) == 0


def _shards(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("shard-*.tar"))}


@pytest.fixture(scope="module")
def local_harvest(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    _harvest(out)
    return out


def test_a_ray_harvest_writes_the_shards_of_a_local_one(local_harvest, tmp_path):
    """2 homes, a local Ray with 2 CPUs started (and shut down) by the command itself."""
    assert not ray.is_initialized()
    _harvest(tmp_path, "--executor", "ray", "--num-workers", "2")
    assert not ray.is_initialized()
    assert _shards(tmp_path) and _shards(tmp_path) == _shards(local_harvest)
    assert main(["datagen", "check", str(tmp_path)]) == 0
    records = [json.loads(p.read_text()) for p in sorted((tmp_path / "homes").glob("*.json"))]
    assert [r["home_index"] for r in records] == [0, 1]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, configure_logging=False, log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this module
    yield
    ray.shutdown()


def _die_on_first_attempt(job):
    """A harvest job whose Ray worker process dies (os._exit) the first time it runs each home."""
    from datagen.harvest import _harvest_job

    marker = Path(job[1]) / f"attempted-{job[4]}"
    if not marker.exists():
        marker.touch()
        os._exit(1)
    return _harvest_job(job)


def test_a_killed_ray_worker_costs_only_its_task(local_ray, local_harvest, tmp_path):
    from datagen.harvest import HarvestConfig, home_problem
    from splatsearch.config import load_config

    cfg = load_config(HarvestConfig, "datagen", "tiny", TINY)
    jobs = [(f"embedded/train/{i}", str(tmp_path), cfg, 0, i) for i in range(2)]
    results = list(Executor("ray", 2).imap_unordered(_die_on_first_attempt, jobs))
    assert sorted(r["home_index"] for r in results) == [0, 1]  # both retried after their workers died
    assert all((tmp_path / f"attempted-{i}").exists() for i in range(2))
    assert all(home_problem(tmp_path, i) is None for i in range(2))
    assert _shards(tmp_path) == _shards(local_harvest)


def _always_dies(job):
    os._exit(1)


def test_a_task_lost_on_every_retry_is_a_failure_not_silence(local_ray):
    out = list(Executor("ray", 2, max_retries=1).imap_unordered(_always_dies, ["a"]))
    assert len(out) == 1 and isinstance(out[0], Failure) and out[0].job == "a"
    assert "after 1 retries" in out[0].error


def test_a_navigation_run_on_ray_gives_the_local_rows(local_ray, tmp_path):
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:2", "--per-scene", "2", "--seed", "3",
                 "--out", str(tmp_path / "eps")]) == 0
    base = ["navigate", "run", "--agent", "frontier_greedy", "--episodes", str(tmp_path / "eps"), "--split", "val",
            "--set", "sim.max_steps=25", "--set", "sim.camera.width=96", "--set", "sim.camera.height=72"]
    assert main([*base, "--out", str(tmp_path / "local")]) == 0
    assert main([*base, "--out", str(tmp_path / "ray"), "--executor", "ray"]) == 0

    def rows(folder):
        timing = ("seconds", "_s", "module_s_per_step", "step_module_seconds")
        out = [json.loads(line) for line in (tmp_path / folder / "episodes.jsonl").read_text().splitlines()]
        return sorted(({k: v for k, v in r.items() if not any(t in k for t in timing)} for r in out),
                      key=lambda r: (r["scene_id"], r["episode_id"]))

    local = rows("local")
    assert len(local) == 4 and not any("error" in r for r in local)
    assert rows("ray") == local


def test_without_ray_the_option_is_one_line_naming_the_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    with pytest.raises(UserError, match=r"--executor ray needs Ray.*pip install -e '\.\[ray\]'"):
        Executor("ray")
    assert main(["datagen", "harvest", "--scenes", "0:1", "--out", "/nonexistent/x", "--executor", "ray"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[ray]'" in err[0]


def test_ray_address_without_ray_executor_is_refused(capsys):
    assert main(["datagen", "harvest", "--scenes", "0:1", "--out", "/nonexistent/x", "--ray-address", "auto"]) == 2
    assert "--ray-address needs --executor ray" in capsys.readouterr().err

