"""The quickstart end to end at an even smaller size than its default: every stage runs and the
summary names its results."""

from __future__ import annotations

import json

from splatsearch.cli import main

TINIER = ["train_homes=1", "heldout_homes=1", "harvest_steps=30", "view_size=32", "train_steps=3",
          "vae_pretrain_steps=3", "eval_limit=1", "episode_homes=1", "episodes_per_home=1", "navigate_limit=1",
          "navigate_steps=20"]


def test_quickstart_smoke(tmp_path):
    args = ["quickstart", "--out", str(tmp_path)]
    for o in TINIER:
        args += ["--set", o]
    assert main(args) == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "Offline inpainting" in summary and "SR " in summary
    assert (tmp_path / "loss_curve.png").is_file()
    assert json.loads((tmp_path / "navigate" / "summary.json").read_text())["episodes"] == 1
    assert set(json.loads((tmp_path / "eval" / "summary.json").read_text())["methods"]) == {"vcicn", "telea", "none"}
