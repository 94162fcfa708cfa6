"""The bench protocol: frozen sets of homes whose episodes are the same bytes on every machine, a cell's
provenance (a resume that differs is refused), and a report that refuses to mix episode sets or code."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from navigate import provenance
from splatsearch.agents import preset_names
from splatsearch.cli import main
from splatsearch.protocol import load_protocol
from test_bench_stats import _row, write_cell

#: A protocol of 2 homes: tune's first two, whose episodes are the shipped protocol's homes 0:2
#: (a home's episodes depend on its index, split, count and seed only). The hashes pin them.
TINY = {"version": 1,
        "sets": {"tune": {"purpose": "test",
                          "val_hard": {"scenes": "0:2", "per_scene": 2, "seed": 1,
                                       "sha256": "7516f680a4fc9586dba9d531d9968f04756f32e4e693a69e8d3f80c9976f0b53"},
                          "val": {"scenes": "0:2", "per_scene": 1, "seed": 0,
                                  "sha256": "c2f1eb99f527fb4244036b66c7f4603d8b29246cceb296d36fd15e9f8dd1287a"}}},
        "bench": {"config": "cpu_bench", "agent_set": []},
        "tables": {"II": {"set": "tune", "baseline": "frontier_greedy", "agents": ["oracle"]}}}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny protocol's file and its episodes, written once by `episodes protocol`."""
    root = tmp_path_factory.mktemp("protocol")
    (root / "protocol.yaml").write_text(yaml.safe_dump(TINY))
    assert main(["episodes", "protocol", "--protocol", str(root / "protocol.yaml"), "--out", str(root / "eps")]) == 0
    return root


def test_the_shipped_protocol_freezes_disjoint_tune_and_test_homes():
    p = load_protocol()
    tune, test = p.split_specs("tune"), p.split_specs("test")
    assert (tune["val_hard"].scenes, tune["val_hard"].per_scene, tune["val"].per_scene) == (range(0, 50), 2, 2)
    assert test["val_hard"].scenes == test["val"].scenes == range(100, 300)
    assert test["val_hard"].per_scene == test["val"].per_scene == 1  # one episode per home
    assert not set(tune["val_hard"].scenes) & set(test["val_hard"].scenes)
    assert all(re.fullmatch("[0-9a-f]{64}", s.sha256) for specs in p.sets.values() for s in specs.values())
    agents = set(preset_names()) | {"oracle"}
    assert p.table("II").set == "test" and set(p.table("II").agents) <= agents
    assert p.table("III").baseline == "splatsearch" and set(p.table("III").agents) <= agents
    assert {"no_nvsm", "no_vcicn", "no_scs", "no_vcs", "n_r4", "n_r12", "r_v0.5", "r_v2"} <= set(p.table("III").agents)


def test_protocol_episodes_are_the_same_bytes_every_time(tiny, tmp_path):
    """Written again into another folder: every file has the same bytes (gzip without a time stamp), and
    the episodes hash to the protocol's pinned values, so another machine gets these episodes or an error."""
    assert main(["episodes", "protocol", "--protocol", str(tiny / "protocol.yaml"), "--out", str(tmp_path)]) == 0
    first = sorted(p.relative_to(tiny / "eps") for p in (tiny / "eps").rglob("*.json.gz"))
    assert first == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.json.gz")) and len(first) == 6
    for rel in first:
        assert (tiny / "eps" / rel).read_bytes() == (tmp_path / rel).read_bytes(), rel


def test_protocol_with_another_seed_is_an_error(tiny, tmp_path, capsys):
    changed = json.loads(json.dumps(TINY))
    changed["sets"]["tune"]["val"]["seed"] = 5  # the pinned hash no longer describes what is generated
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(changed))
    assert main(["episodes", "protocol", "--protocol", str(tmp_path / "p.yaml"), "--out", str(tmp_path / "e")]) == 2
    assert "tune/val under" in capsys.readouterr().err


def test_the_shipped_episode_files_hash_to_the_protocols_values():
    from splatsearch.protocol import PROTOCOL_FILE, split_episodes

    for path, version in ((PROTOCOL_FILE, 4), (PROTOCOL_FILE.with_name("protocol_v3.yaml"), 3)):
        p = load_protocol(path)
        assert p.version == version and p.episodes is not None and p.episodes.is_dir()
        for name, specs in p.sets.items():
            for split, spec in specs.items():
                episodes, got = split_episodes(p.episodes, name, split)
                assert (len(episodes), got) == (spec.episodes, spec.sha256), f"v{version} {name}/{split}"


def test_the_generator_writes_the_shipped_version_4_files(tmp_path):
    """The first homes of tune, generated here with the protocol's preset, are the shipped bytes."""
    from datagen.episodes import EpisodesCommandConfig, write_twins
    from splatsearch.config import load_config

    p = load_protocol()
    spec = p.split_specs("tune")["val"]
    write_twins(tmp_path, "val", "val_hard", range(0, 3), spec.per_scene, spec.seed,
                load_config(EpisodesCommandConfig, "episodes", p.generator))
    for split in ("val", "val_hard"):
        for home in range(3):
            rel = f"{split}/content/{home}.json.gz"
            assert (tmp_path / rel).read_bytes() == (p.episodes / "tune" / rel).read_bytes(), rel


def test_a_protocol_that_ships_its_episodes_is_copied_and_checked(tiny, tmp_path, capsys):
    """`episodes protocol` copies the shipped files byte for byte; --regenerate generates them here (this
    machine reproduces the tiny set); a folder that held other episodes before is refused."""
    shipped = tmp_path / "protocol.yaml"
    shipped.write_text(yaml.safe_dump({**TINY, "episodes": str(tiny / "eps")}))
    assert main(["episodes", "protocol", "--protocol", str(shipped), "--out", str(tmp_path / "copy")]) == 0
    files = sorted(p.relative_to(tiny / "eps") for p in (tiny / "eps").rglob("*.json.gz"))
    assert files and all((tiny / "eps" / f).read_bytes() == (tmp_path / "copy" / f).read_bytes() for f in files)
    assert not list((tmp_path / "copy").rglob("*.tmp"))
    regenerate = ["episodes", "protocol", "--protocol", str(shipped), "--regenerate", "--out", str(tmp_path / "gen")]
    assert main(regenerate) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert "| tune | val | 0:2 | 1 | 0 | 2 |" in table[2]
    assert table[1] == "|---|---|---|---|---|---|---|---|" and {line.count("|") for line in table} == {9}
    other = tmp_path / "stale" / "tune" / "val"
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:2", "--per-scene", "1", "--seed", "3",
                 "--out", str(other.parent)]) == 0
    capsys.readouterr()
    assert main(["episodes", "protocol", "--protocol", str(shipped), "--out", str(tmp_path / "stale")]) == 2
    err = capsys.readouterr().err
    assert "tune/val under" in err and "into an empty folder" in err


def test_a_protocol_whose_shipped_folder_is_gone_names_it(tmp_path, capsys):
    gone = tmp_path / "protocol.yaml"
    gone.write_text(yaml.safe_dump({**TINY, "episodes": "nowhere"}))
    assert main(["episodes", "protocol", "--protocol", str(gone), "--out", str(tmp_path / "e")]) == 2
    assert f"ships its episodes in {tmp_path / 'nowhere'}, which does not exist" in capsys.readouterr().err


def test_bench_refuses_episodes_that_are_not_the_protocols(tiny, tmp_path, capsys):
    (tmp_path / "other" / "tune").mkdir(parents=True)
    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:2", "--per-scene", "1", "--seed", "3",
                 "--out", str(tmp_path / "other" / "tune")]) == 0
    capsys.readouterr()
    args = ["navigate", "bench", "--protocol", "tune", "--protocol-file", str(tiny / "protocol.yaml"), "--agents",
            "oracle", "--splits", "val", "--episodes", str(tmp_path / "other"), "--out", str(tmp_path / "nav")]
    assert main(args) == 2
    assert "are not the protocol's tune/val" in capsys.readouterr().err
    assert not (tmp_path / "nav" / "oracle").exists()


def test_bench_checks_every_agent_name_before_running(tiny, tmp_path, capsys):
    args = ["navigate", "bench", "--agents", "oracle,bogus", "--splits", "val", "--episodes",
            str(tiny / "eps" / "tune"), "--out", str(tmp_path / "nav")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "unknown agent(s) bogus" in err and "oracle" in err and "frontier_greedy" in err
    assert not (tmp_path / "nav").exists()


def test_a_protocol_bench_records_provenance_and_refuses_a_changed_resume(tiny, tmp_path, capsys):
    out = tmp_path / "nav"
    args = ["navigate", "bench", "--table", "II", "--protocol-file", str(tiny / "protocol.yaml"), "--splits", "val",
            "--limit", "1", "--episodes", str(tiny / "eps"), "--out", str(out)]
    assert main(args) == 0
    rec = json.loads((out / "oracle" / "val" / "provenance.json").read_text())
    assert rec["episodes_sha256"] == TINY["sets"]["tune"]["val"]["sha256"] and rec["split_episodes"] == 2
    assert rec["navigate_config"]["sim"]["max_steps"] == 400  # the protocol's bench preset, cpu_bench
    assert rec["selection"] == {"shard": None, "limit": 1} and rec["checkpoint_sha256"] is None
    here = provenance.machine()
    assert rec["runs"][0] == {**provenance.code_version(), "started": rec["runs"][0]["started"], "rows_before": 0,
                              "machine": here}
    assert here["cpus"] >= 1 and here["libraries"]["numpy"] == np.__version__ and "llvmpipe" in here["gl"]
    assert json.loads((out / "bench.json").read_text())["table"] == "II"
    table = (out / "table.md").read_text()
    assert "**Table II**" in table and "Every cell: code " in table
    assert f"Machine: {provenance.machine_id(here)}." in table
    capsys.readouterr()
    assert main([*args, "--set", "sim.max_steps=300"]) == 2  # the same cell at another budget: refused
    assert "differs from this one in navigate_config.sim.max_steps" in capsys.readouterr().err
    assert main(args) == 0  # the same command resumes (nothing left to run) and adds a run without rows
    rec = json.loads((out / "oracle" / "val" / "provenance.json").read_text())
    assert [r["rows_before"] for r in rec["runs"]] == [0, 1]
    assert provenance.code_ids(rec, 1) == [provenance.code_id(rec["runs"][0])]


def test_code_ids_name_only_the_runs_that_added_rows():
    run = {"dirty": False, "diff_sha256": None}
    rec = {"runs": [{**run, "commit": "a" * 40, "rows_before": 0}, {**run, "commit": "b" * 40, "rows_before": 3},
                    {**run, "commit": "c" * 40, "rows_before": 3}]}
    assert provenance.code_ids(rec, 3) == ["aaaaaaa"]  # runs b and c added nothing
    assert provenance.code_ids(rec, 5) == ["aaaaaaa", "ccccccc"]
    dirty = {"commit": "d" * 40, "dirty": True, "diff_sha256": "f" * 64}
    assert provenance.code_id(dirty) == "ddddddd+dirty.ffffffff"
    assert provenance.code_ids({"runs": [{**dirty, "rows_before": 2}]}, 4) == ["unknown", "ddddddd+dirty.ffffffff"]
    assert provenance.code_ids(None, 4) == ["unknown"]


def test_machines_under_a_table_name_the_cells_of_each():
    from navigate.tables import machine_lines

    a = {"cpu": "CPU A", "cpus": 2, "gl": "llvmpipe", "libraries": {"numpy": "2.4.6", "torch": "2.13.0"}}
    b = {**a, "cpu": "CPU B"}
    rec = {"runs": [{"commit": "a" * 40, "rows_before": 0, "machine": a}, {"commit": "a" * 40, "rows_before": 3,
                                                                          "machine": b}]}
    assert provenance.machine_ids(rec, 3) == ["CPU A x2, llvmpipe, numpy 2.4.6, torch 2.13.0"]
    both = provenance.machine_ids(rec, 5)
    assert both == [provenance.machine_id(a), provenance.machine_id(b)]
    lines = machine_lines({"x/val": both, "y/val": provenance.machine_ids(rec, 3)})
    assert lines[1].startswith("Machines") and lines[2] == f"- {provenance.machine_id(a)}: x/val, y/val"
    assert lines[3] == f"- {provenance.machine_id(b)}: x/val"
    assert machine_lines({"x/val": ["unknown"]}) == []  # cells recorded before runs named their machine
    assert provenance.machine_ids({"runs": [{"rows_before": 0}]}, 2) == ["unknown"]


def test_differing_keys_name_nested_fields():
    from splatsearch.config import differing_keys

    a = {"sim": {"camera": {"width": 160}, "max_steps": 400}, "x": 1}
    b = {"sim": {"camera": {"width": 320}, "max_steps": 400}, "y": 2}
    assert differing_keys(a, b) == ["sim.camera.width", "x", "y"]
    assert differing_keys(a, a) == []


def _two_cells(folder, name="frontier_greedy", **baseline):
    rows = [_row(f"s/{h}", 0, s, 0.5 * s) for h, s in enumerate([1, 0, 1, 0])]
    write_cell(folder, name, "val_hard", rows, **baseline)
    write_cell(folder, "splatsearch", "val_hard", [_row(f"s/{h}", 0, 1, 0.6) for h in range(4)])


def test_report_refuses_cells_of_different_episode_sets_always(tmp_path, capsys):
    _two_cells(tmp_path, episodes="f" * 64)
    for extra in ([], ["--allow-mixed"]):
        assert main(["navigate", "report", "--out", str(tmp_path), *extra]) == 2
        assert "different episode sets" in capsys.readouterr().err


def test_report_refuses_cells_of_different_commits_unless_allowed(tmp_path, capsys):
    _two_cells(tmp_path, commit="1234567" + "0" * 33)
    assert main(["navigate", "report", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "frontier_greedy/val_hard: code 1234567" in err and "splatsearch/val_hard: code c0ffeec" in err
    assert main(["navigate", "report", "--out", str(tmp_path), "--allow-mixed"]) == 0
    table = (tmp_path / "table.md").read_text()
    assert "**Mixed cells**" in table and "- frontier_greedy/val_hard: code 1234567" in table


def test_report_refuses_cells_of_different_navigate_configs(tmp_path, capsys):
    _two_cells(tmp_path, sim={"max_steps": 300})
    assert main(["navigate", "report", "--out", str(tmp_path)]) == 2
    assert "navigate config" in capsys.readouterr().err


def test_report_in_the_papers_table_layout(tmp_path):
    """--table II: the paper's numbers beside ours (UniGoal's row marked as not run), paired against Mod-IIN
    with wins, losses and McNemar's p; --table III pairs against splatsearch by default."""
    _two_cells(tmp_path, name="mod_iin")
    assert main(["navigate", "report", "--out", str(tmp_path), "--table", "II"]) == 0
    table = (tmp_path / "table.md").read_text()
    assert "| mod_iin | 0.500 [" in table and "(4, 4h)" in table
    assert "Mod-IIN | 0.56 / 0.233 | 0.22 / 0.135 |" in table and "SplatSearch | 0.70 / 0.374 | 0.63 / 0.268 |" in table
    assert "| (not run here: needs an LLM) | - | - | UniGoal | 0.69 / 0.284 | 0.59 / 0.174 |" in table
    # splatsearch succeeds in all 4 homes, mod_iin in 2: 2 wins, 0 losses, p = 2 * 1/4 = 0.5
    assert "| splatsearch | val_hard | 4 (4h) | +0.500 [" in table and "| 2 / 0 | 0.500 |" in table
    assert main(["navigate", "report", "--out", str(tmp_path), "--table", "III"]) == 0
    assert "| mod_iin | val_hard | 4 (4h) | -0.500 [" in (tmp_path / "table.md").read_text()


def test_report_gives_each_agents_drop_from_val_to_its_val_hard_twins(tmp_path):
    """Protocol version 4: val_hard's episodes are val's twins (same ids), so each agent's val minus val_hard is
    paired episode by episode: mod_iin succeeds on 3 of 4 val twins and 1 of their val_hard ones (2 twins won on
    val only, none on val_hard only: a drop of +0.5 SR), splatsearch on all 4 of both (no drop)."""
    out = tmp_path / "t"
    out.mkdir()
    pfile = tmp_path / "protocol.yaml"
    pfile.write_text("version: 4\nsets:\n  tiny:\n"
                     f"    val: {{scenes: '0:4', per_scene: 1, seed: 0, sha256: {'e' * 64}}}\n"
                     f"    val_hard: {{twin_of: val, sha256: {'e' * 64}}}\n"
                     "tables:\n  II: {set: tiny, baseline: mod_iin, agents: [mod_iin, splatsearch]}\n")
    (out / "bench.json").write_text(json.dumps({"protocol": "tiny", "table": "II", "protocol_file": str(pfile)}))
    for name, val, hard in (("mod_iin", [1, 1, 1, 0], [1, 0, 0, 0]), ("splatsearch", [1] * 4, [1] * 4)):
        write_cell(out, name, "val", [_row(f"s/{h}", 0, v, 0.5 * v) for h, v in enumerate(val)])
        write_cell(out, name, "val_hard", [_row(f"s/{h}", 0, v, 0.5 * v) for h, v in enumerate(hard)])
    assert main(["navigate", "report", "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "| mod_iin | val - val_hard | 4 (4h) | +0.500 [" in table and "| 2 / 0 | 0.500 |" in table
    assert "| +0.34 |" in table  # the paper's Mod-IIN: 0.56 - 0.22
    assert "| splatsearch | val - val_hard | 4 (4h) | +0.000 [" in table
    drop = json.loads((out / "table.json").read_text())["mod_iin"]["val_hard"]["twin_drop"]
    assert (drop["from"], drop["n"], drop["success"]["mean"]) == ("val", 4, 0.5)


def test_a_missing_split_names_the_splits_there(tiny, tmp_path, capsys):
    folder = tmp_path / "eps"
    (folder / "val_hard").mkdir(parents=True)
    (folder / "val_hard" / "content").symlink_to(tiny / "eps" / "tune" / "val_hard" / "content")
    args = ["navigate", "bench", "--agents", "oracle", "--episodes", str(folder), "--out", str(tmp_path / "n")]
    assert main(args) == 2
    assert "holds the splits ['val_hard']: name one of them (--split / --splits)" in capsys.readouterr().err


def test_a_run_during_which_the_checkout_changed_says_so(tmp_path, monkeypatch):
    cell = {"agent": "oracle", "episodes_sha256": "e" * 64, "checkpoint_sha256": None, "navigate_config": {},
            "agent_config": None}
    monkeypatch.setattr(provenance, "code_version", lambda: {"commit": "a" * 40, "dirty": False, "diff_sha256": None})
    provenance.record_run(tmp_path, cell, 0)
    provenance.finish_run(tmp_path)  # unchanged: nothing to say
    assert "code_changed" not in provenance.read(tmp_path)["runs"][-1]
    monkeypatch.setattr(provenance, "code_version", lambda: {"commit": "b" * 40, "dirty": False, "diff_sha256": None})
    provenance.finish_run(tmp_path)
    assert provenance.code_ids(provenance.read(tmp_path), 3) == ["aaaaaaa (changed to bbbbbbb while it ran)"]


def test_one_process_writes_each_episode_as_it_finishes(tiny, tmp_path):
    """Issue 25.9: in one process a scene's episodes were written together when the scene ended."""
    from splatsearch.oracle_agent import OracleFactory
    from splatsearch.runner import RunConfig, run_episodes
    from splatsearch.sim import SimConfig
    from splatsearch.sim.episodes import load_episodes

    episodes = load_episodes(tiny / "eps" / "tune", "val_hard")[:2]  # one home's two episodes
    assert episodes[0].scene_id == episodes[1].scene_id
    lines_seen, oracle = [], OracleFactory(0.1)

    def make_agent(sim, ep):
        path = tmp_path / "episodes.jsonl"
        lines_seen.append(len(path.read_text().splitlines()) if path.exists() else 0)
        return oracle(sim, ep)

    rows = run_episodes(episodes, make_agent, tmp_path, RunConfig(SimConfig()), progress=False)
    assert lines_seen == [0, 1] and len(rows) == 2


def test_navigate_run_into_a_folder_of_another_agent_is_refused(tiny, tmp_path, capsys):
    """Issue 25.1: the second run printed "frontier_greedy: 2 episodes" over splatsearch's rows."""
    base = ["navigate", "run", "--episodes", str(tiny / "eps" / "tune"), "--split", "val", "--limit", "1",
            "--config", "cpu_bench", "--out", str(tmp_path)]
    assert main([*base, "--agent", "oracle"]) == 0
    rows = (tmp_path / "episodes.jsonl").read_text()
    capsys.readouterr()
    assert main([*base, "--agent", "frontier_greedy"]) == 2
    assert "differs from this one in agent, " in capsys.readouterr().err
    assert (tmp_path / "episodes.jsonl").read_text() == rows


def test_the_bench_constraints_pin_every_library_the_wave_recorded():
    """configs/bench/constraints.txt pins each library a run records, at the versions the committed
    cells of the wave recorded (their local build tags aside: torch 2.13.0+cpu is torch==2.13.0)."""
    from splatsearch.config import CONFIG_ROOT

    lines = [ln for ln in (CONFIG_ROOT / "bench" / "constraints.txt").read_text().splitlines()
             if ln and not ln.startswith("#")]
    pins = dict(ln.split("==") for ln in lines)
    assert set(provenance.LIBRARIES) <= set(pins) and len(pins) == len(lines)
    records = [run["machine"] for p in (Path(__file__).parents[1] / "results" / "bench").rglob("provenance.json")
               for run in json.loads(p.read_text())["runs"] if run.get("machine")]
    assert records, "no committed cell records its machine"
    for m in records:
        assert {k: v.split("+")[0] for k, v in m["libraries"].items()} == {k: pins[k] for k in provenance.LIBRARIES}
