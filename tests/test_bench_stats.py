"""The bench's paired statistics against hand-computed cases, the episodes lost at the goal, and
`navigate report` (the paper's orderings, the episode hours, `--doc` rewriting only the region between the
bench markers, a paper table refused for a page until its cells are whole)."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from navigate.tables import ordering_verdict
from splatsearch.cli import main
from splatsearch.runner import paired_differences, write_summary
from splatsearch.stats import paired_difference_ci95


def test_paired_difference_by_hand():
    # differences 1, 0, 0, 1, 0, 0, 1, 0: mean 3/8, and no resample of them can leave [0, 1]
    a = [1, 1, 0, 1, 0, 1, 1, 0]
    b = [0, 1, 0, 0, 0, 1, 0, 0]
    d = paired_difference_ci95(a, b)
    assert d.mean == pytest.approx(0.375) and d.n == 8
    assert 0.0 <= d.low < 0.375 < d.high <= 1.0
    assert paired_difference_ci95(a, b) == d  # a fixed seed: the same interval every time
    assert paired_difference_ci95(b, a).mean == pytest.approx(-0.375)


def test_pairing_removes_the_spread_shared_by_both_samples():
    # b spreads over [0.1, 0.9]; a is b plus 0.08-0.12: every mean of resampled differences is in there
    b = np.array([0.1, 0.5, 0.9, 0.3, 0.7, 0.2, 0.8, 0.4])
    a = b + np.array([0.10, 0.12, 0.08, 0.10, 0.11, 0.09, 0.10, 0.10])
    d = paired_difference_ci95(a, b)
    assert d.mean == pytest.approx(0.1)
    assert 0.08 <= d.low < 0.1 < d.high <= 0.12


def test_paired_difference_degenerate_cases():
    same = paired_difference_ci95([0.5, 0.7, 0.2], [0.25, 0.45, -0.05])  # every difference 0.25
    assert same == (pytest.approx(0.25), pytest.approx(0.25), pytest.approx(0.25), 3)
    one = paired_difference_ci95([1.0], [0.0])
    assert one.mean == 1.0 and one.n == 1 and math.isnan(one.low) and math.isnan(one.high)
    none = paired_difference_ci95([], [])
    assert none.n == 0 and math.isnan(none.mean)
    with pytest.raises(ValueError, match="one length"):
        paired_difference_ci95([1, 0, 1], [1])  # would broadcast silently


def _row(scene, i, success, spl, distance=2.0, matched=None, stopped=True):
    r = {"scene_id": scene, "episode_id": str(i), "success": float(success), "spl": spl, "distance_to_goal": distance,
         "steps": 10, "stop_reason": "stop" if stopped else "step_budget"}
    if matched is not None:
        r.update(matched=matched, module_seconds={}, agent_recognitions=[], goal_s_max=None)
    return r


def test_episodes_are_paired_by_id_not_by_order():
    base = [_row("s/0", 0, 1, 0.5), _row("s/0", 1, 0, 0.0), _row("s/1", 0, 0, 0.0)]
    mine = [_row("s/1", 0, 1, 0.8), _row("s/0", 0, 1, 0.6), _row("s/2", 0, 1, 1.0)]  # s/2 has no pair
    p = paired_differences(mine, base)
    assert p["n"] == 2
    assert p["success"]["mean"] == pytest.approx(0.5)  # s/1#0: 1 - 0, s/0#0: 1 - 1
    assert p["spl"]["mean"] == pytest.approx(0.45)  # (0.8 - 0) and (0.6 - 0.5)


def write_cell(folder, name, split, rows, commit="c0ffee" * 6 + "beef", episodes="e" * 64, sim=None):
    """A finished bench cell as `navigate run` leaves it: episodes.jsonl, summary.json and provenance.json
    (written here by hand, so that a test chooses its commit, episode set and navigate config)."""
    cell = folder / name / split
    cell.mkdir(parents=True)
    (cell / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    write_summary(rows, cell, name)
    (cell / "provenance.json").write_text(json.dumps({
        "agent": name, "episodes_sha256": episodes, "navigate_config": {"sim": sim or {"max_steps": 400}},
        "runs": [{"commit": commit, "dirty": False, "diff_sha256": None, "rows_before": 0}]}))
    return cell


def test_report_tables_and_doc_region(tmp_path, capsys):
    base = [_row("s/0", i, s, 0.5 * s, matched="none") for i, s in enumerate([1, 0, 0, 1])]
    mine = [_row("s/0", 0, 1, 0.9, matched="goal"), _row("s/0", 1, 1, 0.8, matched="goal"),
            _row("s/0", 2, 0, 0.0, 0.03, matched="goal", stopped=False),  # matched, never stopped, 3 cm away
            _row("s/0", 3, 0, 0.0, 0.4, matched="other")]  # stopped 0.4 m from the goal
    for name, rows in (("frontier_greedy", base), ("splatsearch", mine)):
        write_cell(tmp_path / "nav", name, "val", rows)
    doc = tmp_path / "bench.md"
    doc.write_text("# Bench\nkept above\n<!-- bench:begin -->\nold table\n<!-- bench:end -->\nkept below\n")
    args = ["navigate", "report", "--out", str(tmp_path / "nav"), "--doc", str(doc)]
    assert main(args) == 0
    text = doc.read_text()
    assert text.startswith("# Bench\nkept above\n<!-- bench:begin -->\n")
    assert text.endswith("<!-- bench:end -->\nkept below\n")
    assert "old table" not in text and text.count("<!-- bench:begin -->") == 1
    table = (tmp_path / "nav" / "table.md").read_text()
    assert table in text
    # SR 0.5 - 0.5 = +0.000 (1 win: episode 1, 1 loss: episode 3; McNemar p = 1), SPL (0.9 + 0.8) / 4 - 0.25
    # = +0.175, over 4 pairs in one home (so no interval)
    paired = next(line for line in table.splitlines() if line.startswith("| splatsearch | val | 4 (1h) |"))
    assert "| +0.000 [-] | 1 / 1 | 1.000 | +0.175 [-] |" in paired
    assert "Every cell: code c0ffeec, navigate config" in table
    assert "| splatsearch | val | 4 | 1 | 2 |" in table  # 1 matched without STOP; 2 within 0.5 m, no success
    assert "| splatsearch | val | - | 0.000 |" in table  # no row records the goal class; goal in D_O: none of 4
    assert "| frontier_greedy | val | 4 | 0 | 0 |" in table
    assert json.loads((tmp_path / "nav" / "table.json").read_text())["splatsearch"]["val"]["paired"]["n"] == 4
    assert main(args) == 0 and doc.read_text() == text  # regenerating changes nothing
    assert main(["navigate", "report", "--out", str(tmp_path / "nav"), "--baseline", "splatsearch"]) == 0
    assert (tmp_path / "nav" / "table.md").read_text() == table  # another baseline never overwrites it
    assert "| frontier_greedy | val | 4 (1h) | +0.000 [" in (tmp_path / "nav" / "table_vs_splatsearch.md").read_text()
    doc.write_text("no markers here\n")
    capsys.readouterr()
    assert main(args) == 2 and "needs the lines <!-- bench:begin -->" in capsys.readouterr().err  # a UserError


def tiny_protocol(folder, episodes, agents=("frontier_greedy", "splatsearch")):
    """A protocol file whose set ``tiny`` has ``episodes`` val_hard episodes (one per home) and whose Tables II
    and III list ``agents``, with the bench.json that `navigate bench --table II` leaves in ``folder``."""
    pfile = folder.parent / "protocol.yaml"
    pfile.write_text(
        "version: 1\nsets:\n  tiny:\n"
        f"    val_hard: {{scenes: '0:{episodes}', per_scene: 1, seed: 0, sha256: {'e' * 64}}}\ntables:\n"
        + "".join(f"  {t}: {{set: tiny, baseline: {agents[0]}, agents: [{', '.join(agents)}]}}\n"
                  for t in ("II", "III")))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "bench.json").write_text(json.dumps({"protocol": "tiny", "table": "II", "protocol_file": str(pfile)}))


def test_one_page_holds_table_ii_and_table_iii_each_between_its_own_markers(tmp_path, capsys):
    tiny_protocol(tmp_path / "t2", 2)
    for name in ("frontier_greedy", "splatsearch"):
        write_cell(tmp_path / "t2", name, "val_hard", [_row("s/0", i, s, 0.5 * s) for i, s in enumerate([1, 0])])
    doc = tmp_path / "bench.md"
    page = ("top: prose may name `<!-- bench:II:begin -->`\n<!-- bench:begin -->\ntune\n<!-- bench:end -->\n"
            "<!-- bench:II:begin -->\nstale two\n"
            "<!-- bench:II:end -->\nmiddle\n<!-- bench:III:begin -->\nstale three\n<!-- bench:III:end -->\nend\n")
    doc.write_text(page)
    assert main(["navigate", "report", "--out", str(tmp_path / "t2"), "--table", "II", "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert "stale two" not in text and "stale three" in text and "**Table II**" in text
    assert text.replace((tmp_path / "t2" / "table.md").read_text(), "stale two\n") == page  # nothing else moved
    doc.write_text("top\n<!-- bench:begin -->\ntune\n<!-- bench:end -->\n")
    capsys.readouterr()
    assert main(["navigate", "report", "--out", str(tmp_path / "t2"), "--table", "III", "--doc", str(doc)]) == 2
    assert "needs the lines <!-- bench:III:begin --> and <!-- bench:III:end -->" in capsys.readouterr().err


def test_a_paper_table_says_it_is_partial_and_no_page_takes_it_until_every_cell_is_whole(tmp_path, capsys):
    """The protocol's set has 3 episodes: splatsearch holds 2 of them and no_nvsm, one of the table's
    agents, none; the table opens by saying so, and --doc refuses it (rc 2) without touching the page."""
    out = tmp_path / "t2"
    tiny_protocol(out, 3, ("frontier_greedy", "splatsearch", "no_nvsm"))
    write_cell(out, "frontier_greedy", "val_hard", [_row(f"s/{i}", 0, 1, 0.5) for i in range(3)])
    write_cell(out, "splatsearch", "val_hard", [_row(f"s/{i}", 0, 1, 0.5) for i in range(2)])
    doc = tmp_path / "bench.md"
    page = "<!-- bench:II:begin -->\nNot yet.\n<!-- bench:II:end -->\n"
    doc.write_text(page)
    capsys.readouterr()
    assert main(["navigate", "report", "--out", str(out), "--doc", str(doc)]) == 2
    captured = capsys.readouterr()
    assert "not writing Table II from partial cells (splatsearch val_hard: 2 of 3; no_nvsm val_hard: 0 of 3)" \
        in captured.err
    assert (out / "table.md").read_text().startswith(
        "**Partial, not a result:** these cells do not hold the protocol set's episodes yet (splatsearch val_hard: "
        "2 of 3; no_nvsm")
    assert doc.read_text() == page
    for name in ("splatsearch", "no_nvsm"):
        shutil.rmtree(out / name, ignore_errors=True)
        write_cell(out, name, "val_hard", [_row(f"s/{i}", 0, 1, 0.5) for i in range(3)])
    assert main(["navigate", "report", "--out", str(out), "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert "**Table II**" in text and "Partial" not in text and "Not yet." not in text


def test_a_paper_table_of_another_episode_set_is_partial_too(tmp_path, capsys):
    """Whole cells run on other episodes than the protocol's (another protocol version's): the table says
    so at its top and --doc refuses it."""
    out = tmp_path / "t2"
    tiny_protocol(out, 2)
    for name in ("frontier_greedy", "splatsearch"):
        write_cell(out, name, "val_hard", [_row(f"s/{i}", 0, 1, 0.5) for i in range(2)], episodes="f" * 64)
    doc = tmp_path / "bench.md"
    doc.write_text("<!-- bench:II:begin -->\nNot yet.\n<!-- bench:II:end -->\n")
    capsys.readouterr()
    assert main(["navigate", "report", "--out", str(out), "--doc", str(doc)]) == 2
    err = capsys.readouterr().err
    assert "frontier_greedy val_hard: episodes ffffffffffff, not the protocol's eeeeeeeeeeee" in err
    assert "splatsearch val_hard: episodes ffffffffffff" in err and "Not yet." in doc.read_text()
    assert (out / "table.md").read_text().startswith("**Partial, not a result:**")


def test_report_pools_a_second_episode_set_pairing_within_each(tmp_path, capsys):
    """--pool: a second folder with the same episode ids (another episode set) joins the cells; each
    episode is paired with the baseline's in its own folder, and nothing is written under --out."""
    sets = {"a": ([1, 0], [1, 1]), "b": ([0, 0], [1, 0])}  # (frontier_greedy, splatsearch) successes
    for folder, (base, mine) in sets.items():
        for name, succ in (("frontier_greedy", base), ("splatsearch", mine)):
            write_cell(tmp_path / folder, name, "val_hard", [_row("s/0", i, s, 0.5 * s) for i, s in enumerate(succ)],
                       episodes=folder * 64)
    assert main(["navigate", "report", "--out", str(tmp_path / "a"), "--pool", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    # 4 pairs: differences 0, 1 (set a) and 1, 0 (set b): mean +0.5; SR 3/4 against 1/4
    assert "| splatsearch | val_hard | 4 (1h) | +0.500 [" in out  # one home: the same home in both sets
    assert "| splatsearch | 0.750 [" in out and "| frontier_greedy | 0.250 [" in out
    assert not (tmp_path / "a" / "table.md").exists()


def test_stops_without_a_match_are_counted_by_reason():
    from splatsearch.runner import summarize

    reasons = ["explored", "frontiers unreachable", "no reachable frontier", "matched", None, "explored"]
    rows = [{**_row(f"s/{i}", 0, 0, 0.0), **({"agent_stop_reason": r} if r else {})} for i, r in enumerate(reasons)]
    s = summarize(rows)
    assert (s["explored_stops"], s["unreachable_stops"], s["homes"]) == (2, 2, 6)


def test_the_share_of_episodes_that_searched_for_a_wrong_goal_class_by_hand():
    from splatsearch.runner import summarize

    rows = [_row("s/0", i, 0, 0.0) | {"object_category": "chair"} for i in range(5)]
    for r, told in zip(rows, ["chair", "bed", "chair", None, "sofa"]):  # one row records no class
        r["agent_goal_class"] = told
    assert summarize(rows)["goal_class_wrong"] == 2 / 4
    assert summarize(rows[3:4])["goal_class_wrong"] is None


def test_episodes_out_of_steps_and_their_steps_without_moving_by_hand():
    """budget_outs counts the episodes that used the whole budget; budget_still_share is the share of their
    steps after which the position did not change, over those episodes only (a stopped one does not count)."""
    from splatsearch.nav_metrics import steps_without_moving
    from splatsearch.runner import summarize

    spin = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.25, 0.0], [0.25, 0.0]]  # 3 of 4 steps in place
    walk = [[0.0, 0.0], [0.25, 0.0], [0.5, 0.0], [0.5, 0.25], [0.5, 0.25]]  # 1 of 4
    assert steps_without_moving(spin) == (3, 4) and steps_without_moving(walk) == (1, 4)
    assert steps_without_moving([[1.0, 2.0]]) == (0, 0)
    rows = [{**_row("s/0", 0, 0, 0.0, stopped=False), "trajectory": spin},
            {**_row("s/1", 1, 0, 0.0, stopped=False), "trajectory": walk},
            {**_row("s/2", 2, 1, 0.5), "trajectory": spin}]
    s = summarize(rows)
    assert s["budget_outs"] == 2 and s["budget_still_share"] == 4 / 8
    assert summarize(rows[2:])["budget_still_share"] is None


def test_module_seconds_per_step_by_hand(tmp_path):
    """Per module: the median over episodes of each episode's median, and the mean over all steps (an
    episode weighs by its steps); a module an episode never ran counts 0 there; summary.md tabulates it."""
    from splatsearch.runner import module_step_seconds

    rows = [{"scene_id": "a", "episode_id": "1", "success": 1.0, "spl": 0.5, "distance_to_goal": 0.0, "steps": 10,
             "module_s_per_step": {"map": {"median": 0.1, "mean": 0.2}, "nvsm": {"median": 0.0, "mean": 0.05}}},
            {"scene_id": "b", "episode_id": "2", "success": 0.0, "spl": 0.0, "distance_to_goal": 3.0, "steps": 30,
             "module_s_per_step": {"map": {"median": 0.3, "mean": 0.4}}},
            {"scene_id": "c", "episode_id": "3", "success": 0.0, "spl": 0.0, "distance_to_goal": 3.0, "steps": 20,
             "module_s_per_step": {"map": {"median": 0.2, "mean": 0.1}}}]
    s = module_step_seconds(rows)
    assert s["map"]["median"] == pytest.approx(0.2)
    assert s["map"]["mean"] == pytest.approx((10 * 0.2 + 30 * 0.4 + 20 * 0.1) / 60)
    assert s["nvsm"] == pytest.approx({"median": 0.0, "mean": 10 * 0.05 / 60})
    write_summary(rows, tmp_path, "t")
    assert "| map | 0.2000 | 0.2667 |" in (tmp_path / "summary.md").read_text()



def test_ordering_verdict_by_hand():
    nan = float("nan")
    assert ordering_verdict(+0.41, {"mean": 0.2, "low": 0.05, "high": 0.35}) == "holds"
    assert ordering_verdict(-0.20, {"mean": -0.2, "low": -0.35, "high": -0.05}) == "holds"  # an ablation below
    assert ordering_verdict(-0.20, {"mean": 0.2, "low": 0.05, "high": 0.35}) == "reversed"
    assert ordering_verdict(+0.41, {"mean": 0.08, "low": -0.04, "high": 0.20}) == \
        "not resolved (our mean on the paper's side)"
    assert ordering_verdict(-0.05, {"mean": 0.08, "low": -0.04, "high": 0.20}) == \
        "not resolved (our mean on the other side)"
    assert ordering_verdict(+0.41, {"mean": 1.0, "low": nan, "high": nan}).startswith("not resolved")  # one home
    assert ordering_verdict(+0.41, {"mean": nan, "low": nan, "high": nan}) == "not resolved (no pairs)"
    # both methods must agree: BCa wholly below 0 with the percentile interval reaching 0 is not resolved
    split = {"mean": -0.01, "low": -0.059, "high": -0.001, "percentile": [-0.030, 0.0]}
    assert ordering_verdict(-0.20, split) == "not resolved (our mean on the paper's side; BCa and percentile disagree)"
    assert ordering_verdict(-0.20, {**split, "percentile": [-0.030, -0.001]}) == "holds"
    assert ordering_verdict(+0.20, {**split, "percentile": [-0.030, -0.001]}) == "reversed"


def test_a_few_discordant_episodes_hold_by_bca_alone_and_the_verdict_does_not():
    """Issue 49: with 3 of 100 episodes (in 3 of 50 homes) 0.3 shorter in SPL and the rest tied, BCa moved the
    interval's upper end below 0 where the percentile interval of the same resamples stops at 0 (a resample
    without those homes differs by exactly 0); an ordering must not hang on the method."""
    base = [_row(f"s/{h}", e, 1, 0.5) for h in range(50) for e in range(2)]
    worse = {"s/0", "s/1", "s/2"}
    mine = [{**r, "spl": r["spl"] - (0.3 if r["scene_id"] in worse and r["episode_id"] == "0" else 0.0)}
            for r in base]
    p = paired_differences(mine, base)
    assert p["spl"]["mean"] == pytest.approx(-0.009)
    assert p["spl"]["percentile"][1] == 0.0 and p["spl"]["high"] < 0.0
    assert ordering_verdict(-0.05, p["spl"]) == \
        "not resolved (our mean on the paper's side; BCa and percentile disagree)"


def test_table_report_gives_the_paper_orderings_and_the_episode_hours(tmp_path, capsys):
    """Table II: splatsearch succeeds in 4 homes where mod_iin fails (the paper's ordering holds, every paired
    difference +1); no_nvsm has no paper row in Table II, so no ordering. 12 rows of 600 s: 2 h."""
    rows = {"mod_iin": [0, 0, 0, 0], "splatsearch": [1, 1, 1, 1], "no_nvsm": [1, 0, 1, 0]}
    for name, succ in rows.items():
        write_cell(tmp_path / "t2", name, "val_hard",
                   [{**_row(f"s/{i}", 0, s, 0.5 * s), "seconds": 600.0} for i, s in enumerate(succ)])
    assert main(["navigate", "report", "--out", str(tmp_path / "t2"), "--table", "II"]) == 0
    out = capsys.readouterr().out
    assert ("| splatsearch | val_hard | 0.63 - 0.22 = +0.41 | +1.000 [+1.000, +1.000] | [+1.000, +1.000] | holds | "
            "0.268 - 0.135 = +0.132 | +0.500 [+0.500, +0.500] | [+0.500, +0.500] | holds |") in out
    assert "| no_nvsm | val_hard | 0." not in out and "| splatsearch | val |" not in out  # no row, no cell
    assert "the table's 12 episodes took 2.0 h of one process" in out


def test_where_the_steps_go_by_hand(tmp_path, capsys):
    """Each row's step_codes (M moved, B blocked, L / R turned, S stop): the shares over all steps and over the
    episodes that ran out of steps. 10 steps: 4 M, 2 B, 3 turns, 1 S; the budget-out episode's 6: 2 M, 2 B, 2 L."""
    from splatsearch.nav_metrics import step_code, step_shares

    assert [step_code("MOVE_FORWARD", [0, 0], [0.25, 0]), step_code("MOVE_FORWARD", [0, 0], [0.004, 0]),
            step_code("TURN_LEFT", [0, 0], [0, 0]), step_code("STOP", [1, 1], [1, 1])] == ["M", "B", "L", "S"]
    rows = [{**_row("s/0", 0, 1, 0.5), "step_codes": "MMRS"},
            {**_row("s/1", 0, 0, 0.0, stopped=False), "step_codes": "MBLBML"}]
    shares = step_shares([r["step_codes"] for r in rows])
    assert (shares["moved"], shares["blocked"], shares["stop"], shares["still"]) == (0.4, 0.2, 0.1, 0.6)
    assert shares["turned left"] + shares["turned right"] == pytest.approx(0.3)
    write_cell(tmp_path / "nav", "splatsearch", "val", rows)
    assert main(["navigate", "report", "--out", str(tmp_path / "nav")]) == 0
    table = (tmp_path / "nav" / "table.md").read_text()
    assert "| splatsearch | val | all | 0.400 | 0.200 | 0.300 | 0.100 | 0.600 |" in table
    assert "| splatsearch | val | out of steps | 0.333 | 0.333 | 0.333 | 0.000 | 0.667 |" in table


def test_the_still_steps_by_what_they_were_for_by_hand(tmp_path):
    """Each row's agent_step_phases beside its step_codes: the steps that left the robot where it was, per phase,
    as shares of all steps. Of 10 steps the still ones are l:L twice, f:B, g:B, v:L and s:S; of the budget-out
    episode's 6 steps, l:L, f:B, g:B and v:L (its f:M and v:M moved)."""
    from splatsearch.nav_metrics import still_by_phase

    rows = [{**_row("s/0", 0, 1, 0.5), "step_codes": "LMMS", "agent_step_phases": "lffs"},
            {**_row("s/1", 0, 0, 0.0, stopped=False), "step_codes": "LBMBML", "agent_step_phases": "lffgvv"}]
    shares = still_by_phase([r["step_codes"] for r in rows], [r["agent_step_phases"] for r in rows])
    assert (shares["look around"], shares["frontier"], shares["to the goal"], shares["verify"], shares["stop"]) == \
        (0.2, 0.1, 0.1, 0.1, 0.1)
    with pytest.raises(ValueError, match="differ in length"):
        still_by_phase(["MM"], ["f"])
    write_cell(tmp_path / "nav", "splatsearch", "val", rows)
    assert main(["navigate", "report", "--out", str(tmp_path / "nav")]) == 0
    table = (tmp_path / "nav" / "table.md").read_text()
    assert "| episodes | look around | frontier | approach | verify | to the goal | stop | still |" in table
    assert "| splatsearch | val | all | 0.200 | 0.100 | 0.000 | 0.100 | 0.100 | 0.100 | 0.600 |" in table
    assert "| splatsearch | val | out of steps | 0.167 | 0.167 | 0.000 | 0.167 | 0.167 | 0.000 | 0.667 |" in table
