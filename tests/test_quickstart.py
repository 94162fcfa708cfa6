"""The quickstart: its summary says what the numbers mean (fast), and end to end at an even smaller
size than its default, every stage runs (slow: ``python -m pytest -m slow``)."""

from __future__ import annotations

import json

import pytest

from eval.quickstart import QuickstartConfig, write_summary
from splatsearch.cli import main

TINIER = ["train_homes=1", "heldout_homes=1", "harvest_steps=30", "view_size=32", "train_steps=3",
          "vae_pretrain_steps=3", "eval_limit=1", "episode_homes=1", "episodes_per_home=1", "navigate_limit=1",
          "navigate_steps=20"]


@pytest.mark.slow
def test_quickstart_smoke(tmp_path):
    args = ["quickstart", "--out", str(tmp_path)]
    for o in TINIER:
        args += ["--set", o]
    assert main(args) == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "Offline inpainting" in summary and "SR " in summary
    assert (tmp_path / "loss_curve.png").is_file()
    for agent in ("frontier_greedy", "splatsearch"):  # both on the same episode
        assert json.loads((tmp_path / "navigate" / agent / "summary.json").read_text())["episodes"] == 1
        assert f"### {agent}" in summary
    assert set(json.loads((tmp_path / "eval" / "summary.json").read_text())["methods"]) == {"vcicn", "telea", "none"}


def test_summary_says_budget_where_robots_ended_and_what_to_expect_of_the_tiny_model(tmp_path):
    (tmp_path / "data" / "train").mkdir(parents=True)
    (tmp_path / "data" / "train" / "manifest.json").write_text(json.dumps(
        {"samples": 52, "homes": 3, "classes": {"chair": 52}, "missing_fraction": {"mean": 0.16}}))
    (tmp_path / "vcicn").mkdir()
    (tmp_path / "vcicn" / "losses.jsonl").write_text("".join(json.dumps(r) + "\n" for r in (
        {"step": 1, "split": "train", "loss": 0.5}, {"step": 1, "split": "validation", "loss": 0.09},
        {"step": 2, "split": "train", "loss": 0.37}, {"step": 2, "split": "validation", "loss": 0.11})))
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "summary.md").write_text("# Inpainting\n\n| table |\n")
    metrics = {m: {"psnr_masked": v} for m, v in (("vcicn", 16.2), ("telea", 18.5), ("none", 12.0))}
    (tmp_path / "eval" / "summary.json").write_text(json.dumps({"methods": metrics}))
    rows = [{"scene_id": "embedded/val/0", "episode_id": "0", "success": 0.0, "steps": 250,
             "stop_reason": "step_budget",
             "distance_to_goal": 2.31, "start_distance": 7.11, "path_length": 29.0},
            {"scene_id": "embedded/val/1", "episode_id": "0", "success": 1.0, "steps": 180, "stop_reason": "stop",
             "distance_to_goal": 0.05, "start_distance": 4.0, "path_length": 6.0}]
    for agent, sr in (("frontier_greedy", 0.0), ("splatsearch", 0.5)):
        (tmp_path / "navigate" / agent).mkdir(parents=True)
        (tmp_path / "navigate" / agent / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        (tmp_path / "navigate" / agent / "summary.json").write_text(json.dumps(
            {"episodes": 2, "success_rate": sr, "success_rate_ci95": [0.09, 0.91], "spl": 0.3, "spl_ci95": [0.0, 0.6],
             "errors": 0}))
    text = write_summary(tmp_path, QuickstartConfig(navigate_steps=250), {"navigate": 1.0}, 60.0, [])
    assert "Step budget 250 per episode" in text and "1 of 2 episodes used it up" in text
    assert "embedded/val/0 episode 0: out of steps after 250 steps, 2.31 m from the goal" in text
    assert "embedded/val/1 episode 0: success after 180 steps, 0.05 m from the goal" in text
    assert "### frontier_greedy\n\nSR 0.000" in text and "### splatsearch (with the checkpoint)\n\nSR 0.500" in text
    assert "not expected to beat Telea" in text and "16.2 dB for VCICN and 18.5 dB for Telea" in text
    assert "| VCICN, 5 DDIM steps |" in text  # the shipped checkpoint's scores, from its card
    # the validation loss, not the last training batch's (0.37)
    assert "validation loss (held-out home) 0.1100 at the last step (2), lowest 0.0900 at step 1" in text


def test_summary_quotes_the_shipped_checkpoints_held_out_scores_from_its_card(tmp_path):
    """Issue 27: the quickstart's summary says what the shipped model scores, read from its model card (the
    Evaluation section's first table), so a new card's numbers reach it; a card without one is refused."""
    from eval.quickstart import shipped_scores
    from splatsearch.errors import UserError

    text = "\n".join(shipped_scores())
    assert "| VCICN, 5 DDIM steps | 18.33" in text and "| Telea | 19.58" in text and "Navier" in text
    card = tmp_path / "MODEL_CARD.md"
    card.write_text("# x\n\n## Evaluation\n\nwords\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\nmore\n\n| c |\n"
                    "\n## Next\n| d |\n")
    assert shipped_scores(card)[2:5] == ["| a | b |", "|---|---|", "| 1 | 2 |"] and shipped_scores(card)[5] == ""
    card.write_text("# x\n\n## Evaluation\n\nno table\n\n## Next\n\n| d |\n")
    with pytest.raises(UserError, match="no table under '## Evaluation'"):
        shipped_scores(card)
