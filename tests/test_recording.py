"""`navigate run --rerun FILE.rrd`: the episode as a Rerun recording, read back with Rerun's own reader."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from splatsearch.cli import main

pytest.importorskip("rerun")


def _rerun_cli(args: list[str], config_home) -> subprocess.CompletedProcess:
    env = {**os.environ, "XDG_CONFIG_HOME": str(config_home)}  # its analytics off, in a config of its own
    subprocess.run([shutil.which("rerun"), "analytics", "disable"], env=env, capture_output=True, check=True)
    return subprocess.run([shutil.which("rerun"), *args], env=env, capture_output=True, text=True, timeout=120)


def test_an_episode_recorded_for_rerun_reads_back_with_its_entities(tmp_path):
    assert main(["episodes", "generate", "--split", "val_hard", "--scenes", "0:1", "--per-scene", "1", "--out",
                 str(tmp_path / "ep")]) == 0
    rrd = tmp_path / "run.rrd"
    assert main(["navigate", "run", "--agent", "splatsearch", "--episodes", str(tmp_path / "ep"), "--split",
                 "val_hard", "--limit", "1", "--out", str(tmp_path / "nav"), "--rerun", str(rrd),
                 "--set", "sim.max_steps=40", "--set", "sim.camera.width=160", "--set", "sim.camera.height=120",
                 "--agent-set", "vcicn.asynchronous=false"]) == 0
    assert rrd.is_file() and not list(tmp_path.glob("*.tmp"))  # written whole, then renamed
    verify = _rerun_cli(["rrd", "verify", str(rrd)], tmp_path / "config")
    assert verify.returncode == 0, verify.stderr
    printed = _rerun_cli(["rrd", "print", str(rrd)], tmp_path / "config").stdout
    for entity in ("goal_image", "camera/rgb", "camera/depth", "map/robot", "occupancy", "value_map",
                   "occupancy/candidates", "nvsm/", "vcicn/"):
        assert f"/val_0/episode_0/{entity}" in printed, entity


def test_rerun_refuses_parallel_workers(tmp_path, capsys):
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:1", "--per-scene", "1", "--out",
                 str(tmp_path / "ep")]) == 0
    assert main(["navigate", "run", "--agent", "oracle", "--episodes", str(tmp_path / "ep"), "--split", "val",
                 "--out", str(tmp_path / "nav"), "--rerun", str(tmp_path / "x.rrd"), "--num-workers", "2"]) == 2
    assert "--num-workers 1" in capsys.readouterr().err and not (tmp_path / "x.rrd").exists()
