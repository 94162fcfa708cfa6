"""Episodes: habitat-lab IIN format, determinism, goal images, the oracle and the metrics."""

from __future__ import annotations

import gzip
import json
import re

import numpy as np
import pytest

from splatsearch import nav_metrics as metrics
from splatsearch.cli import main
from splatsearch.config import ConfigError, load_config
from splatsearch.oracle_agent import OracleAgent
from splatsearch.runner import RunConfig, run_episodes, summarize
from splatsearch.sim import EmbeddedSimulator, SimConfig
from splatsearch.sim.episodes import load_episodes, load_scene_episodes, save_scene_episodes


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("episodes")
    for split in ("val", "val_hard"):
        assert main(["episodes", "generate", "--split", split, "--scenes", "0:2", "--per-scene", "3",
                     "--seed", "7", "--out", str(root)]) == 0
    return root


def test_same_seed_same_bytes(dataset, tmp_path):
    assert main(["episodes", "generate", "--split", "val_hard", "--scenes", "0:2", "--per-scene", "3",
                 "--seed", "7", "--out", str(tmp_path)]) == 0
    for f in sorted((dataset / "val_hard" / "content").glob("*.json.gz")):
        assert f.read_bytes() == (tmp_path / "val_hard" / "content" / f.name).read_bytes()


def test_habitat_field_names_and_roundtrip(dataset, tmp_path):
    f = sorted((dataset / "val" / "content").glob("*.json.gz"))[0]
    data = json.loads(gzip.open(f, "rt").read())
    ep = data["episodes"][0]
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "goal_object_id", "goal_image_id",
                "object_category", "info", "goals", "scene_dataset_config"):
        assert key in ep
    assert ep["goals"] == []  # hoisted into the goals dict, as habitat-lab saves them
    goal = data["goals"][f"{ep['scene_id'].split('/')[-1]}_{ep['goal_object_id']}"]
    for key in ("position", "radius", "object_id", "object_name", "object_category", "room_id", "room_name",
                "view_points", "image_goals", "object_surface_area"):
        assert key in goal
    assert set(goal["view_points"][0]) == {"agent_state", "iou"}
    assert set(goal["image_goals"][0]) == {"position", "rotation", "hfov", "image_dimensions", "frame_coverage",
                                           "object_coverage"}
    assert (dataset / "val" / "val.json.gz").exists()
    eps = load_scene_episodes(f)
    out = save_scene_episodes(eps, tmp_path / "copy.json.gz")
    assert load_scene_episodes(out) == eps


def test_a_habitat_lab_file_with_its_own_fields_loads_and_keeps_them(dataset, tmp_path):
    """habitat-lab's classes carry fields our generator leaves out (Episode.additional_obj_config_paths,
    NavigationEpisode.start_room / shortest_paths, ObjectGoal.object_name_id; coverage may be absent):
    such a file loads, and saving it again keeps them."""
    f = sorted((dataset / "val" / "content").glob("*.json.gz"))[0]
    data = json.loads(gzip.open(f, "rt").read())
    for ep in data["episodes"]:
        ep.update(additional_obj_config_paths=[], start_room=None, shortest_paths=None)
    for goal in data["goals"].values():
        goal["object_name_id"] = 7
        for ig in goal["image_goals"]:
            del ig["frame_coverage"], ig["object_coverage"]
    src = tmp_path / "habitat.json.gz"
    with gzip.open(src, "wt") as out:
        out.write(json.dumps(data))
    eps = load_scene_episodes(src)
    assert eps and eps[0].goal.object_name_id == 7 and eps[0].goal.image_goals[0].frame_coverage is None
    again = json.loads(gzip.open(save_scene_episodes(eps, tmp_path / "again.json.gz"), "rt").read())
    assert next(iter(again["goals"].values()))["object_name_id"] == 7
    assert "start_room" not in again["episodes"][0]  # unset habitat-only fields are not written


def test_val_hard_goal_images_show_their_object(dataset):
    eps = load_episodes(dataset, "val_hard")
    assert len(eps) == 6
    sims = {}
    for ep in eps:
        sim = sims.setdefault(ep.scene_id, EmbeddedSimulator(ep.scene_id))
        for ig in ep.goal.image_goals:
            r = sim.render(*ig.camera())
            frac = (r.instance == ep.goal.object_id).mean()
            assert frac >= 0.03, (ep.episode_id, frac)
            assert 1.0 <= ig.position[1] <= 2.0  # the paper's elevated goal cameras
            eye, centre = np.asarray(ig.position), np.asarray(ep.goal.position)
            assert 0.5 - 1e-9 <= np.hypot(*(eye - centre)[[0, 2]]) <= 2.5 + 1e-9  # r in [0.5, 2.5] m
            to_object = (centre - eye) / np.linalg.norm(centre - eye)
            off = np.degrees(np.arccos(np.clip(ig.pose_c2w()[:3, 2] @ to_object, -1, 1)))
            assert off <= np.hypot(10, 10) + 0.5  # the look-at perturbed by at most 10 degrees each way
    for s in sims.values():
        s.close()


def test_view_points_are_navigable_and_near_the_object(dataset):
    ep = load_episodes(dataset, "val")[0]
    sim = EmbeddedSimulator(ep.scene_id)
    obj = sim.scene.object(int(ep.goal_object_id))
    vps = ep.goal.view_point_positions()
    assert all(sim.nav.is_navigable(p[[0, 2]]) for p in vps)
    outside = np.maximum(obj.box_min[[0, 2]] - vps[:, [0, 2]], vps[:, [0, 2]] - obj.box_max[[0, 2]])
    d = np.linalg.norm(np.maximum(outside, 0), axis=1)
    assert d.max() <= 1.0 + 1e-6
    assert ep.info["geodesic_distance"] >= 2.0
    sim.close()


def test_oracle_reaches_every_goal(dataset, tmp_path):
    eps = load_episodes(dataset)
    rows = run_episodes(eps, lambda sim, ep: OracleAgent(sim, ep), tmp_path, RunConfig(SimConfig()), progress=False)
    s = summarize(rows)
    assert s["errors"] == 0 and s["success_rate"] == 1.0 and s["spl"] >= 0.9, s
    # resume: a rerun finds every episode done and adds nothing
    again = run_episodes(eps, lambda sim, ep: OracleAgent(sim, ep), tmp_path, RunConfig(SimConfig()), progress=False)
    assert len(again) == len(rows)


def test_crashing_agent_is_recorded_and_run_goes_on(dataset, tmp_path):
    class Broken:
        def reset(self, goal_image, category, goal_observation=None):
            raise RuntimeError("boom")

        def close(self):  # the runner closes an agent whose episode failed
            pass

    eps = load_episodes(dataset, "val")[:2]
    rows = run_episodes(eps, lambda sim, ep: Broken(), tmp_path, RunConfig(SimConfig()), progress=False)
    assert len(rows) == 2 and all("boom" in r["error"] for r in rows)


def test_metrics_by_hand():
    assert metrics.success(True, 0.05) == 1.0 and metrics.success(True, 0.2) == 0.0
    assert metrics.success(False, 0.0) == 0.0
    assert metrics.spl(1.0, 4.0, 5.0) == pytest.approx(0.8)
    assert metrics.spl(1.0, 4.0, 3.0) == 1.0 and metrics.spl(0.0, 4.0, 4.0) == 0.0
    assert metrics.path_length([[0, 0, 0], [3, 0, 4], [3, 0, 5]]) == pytest.approx(6.0)


def test_clear_errors(tmp_path, capsys):
    assert main(["episodes", "generate", "--split", "nosuch", "--scenes", "0:1", "--out", str(tmp_path)]) == 2
    assert "unknown split" in capsys.readouterr().err
    bad = tmp_path / "bad.json.gz"
    with gzip.open(bad, "wt") as f:
        json.dump({"foo": []}, f)
    with pytest.raises(ValueError, match="not a habitat-lab InstanceImageNav"):
        load_scene_episodes(bad)
    (tmp_path / "plain.json.gz").write_text("not gzip")
    with pytest.raises(ValueError, match="not a gzipped JSON"):
        load_scene_episodes(tmp_path / "plain.json.gz")
    with pytest.raises(FileNotFoundError):
        load_episodes(tmp_path / "missing")


def test_config_overrides_and_unknown_keys():
    cfg = load_config(SimConfig, "sim", "default", ["camera.width=640", "max_steps=100"])
    assert cfg.camera.width == 640 and cfg.max_steps == 100 and cfg.camera.height == 240
    with pytest.raises(ConfigError, match="unknown config key"):
        load_config(SimConfig, "sim", "default", ["camera.widht=640"])
    with pytest.raises(ConfigError, match="expected an integer"):
        load_config(SimConfig, "sim", "default", ["max_steps=lots"])
    with pytest.raises(ConfigError, match="unknown sim preset"):
        load_config(SimConfig, "sim", "nosuch")
    with pytest.raises(ConfigError, match=r"^camera.hfov_deg: expected a number; "):
        load_config(SimConfig, "sim", "default", ["camera.hfov_deg=[1,2]"])
    with pytest.raises(ConfigError, match=r"^SimConfig: max_steps must be > 0, got 0$"):
        load_config(SimConfig, "sim", "default", ["max_steps=0"])  # the dataclass's own check, one line
    # a value stated once and referred to: OmegaConf's interpolation, resolved into the dataclass
    cfg = load_config(SimConfig, "sim", "default", ["camera.height_m=1.1", "agent_height=${camera.height_m}"])
    assert cfg.agent_height == 1.1 and isinstance(cfg.camera, type(SimConfig().camera))


def test_navigate_run_writes_pictures_and_an_animation(dataset, tmp_path):
    from PIL import Image

    assert main(["navigate", "run", "--agent", "oracle", "--episodes", str(dataset), "--split", "val", "--limit", "1",
                 "--out", str(tmp_path), "--animation"]) == 0
    gif = sorted((tmp_path / "pictures").glob("*.gif"))
    assert len(gif) == 1 and Image.open(gif[0]).n_frames > 1
    assert (tmp_path / "summary.md").exists() and (tmp_path / "episodes.jsonl").exists()
    from splatsearch.pictures import episode_title

    row = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    ep = load_episodes(str(dataset), "val")[0]
    title = episode_title(ep, row, "oracle")
    assert title[0].startswith(f"{ep.scene_id} episode {ep.episode_id}: find the {ep.object_category}")
    assert title[1].startswith(f"oracle: SUCCESS after {row['steps']} steps; ended")
    png = Image.open(gif[0].with_suffix(".png"))
    assert png.width > Image.open(gif[0]).width + 200  # the legend beside the map, the title above it
    assert png.height > Image.open(gif[0]).height


def test_episode_pictures_build_one_simulator_per_home_and_close_it(dataset, tmp_path, monkeypatch):
    import splatsearch.sim
    from splatsearch.pictures import save_episode_pictures

    every = load_episodes(str(dataset), "val")
    eps = [e for e in every if e.scene_id == every[0].scene_id]
    built, closed = [], []

    def counting(scene_id, cfg=None, kind="embedded", scene_dataset_config="default", scenes_dir=None):
        sim = EmbeddedSimulator(scene_id, cfg)
        built.append(scene_id)
        real_close = sim.close
        sim.close = lambda: (closed.append(scene_id), real_close())
        return sim

    monkeypatch.setattr(splatsearch.sim, "make_simulator", counting)
    rows = [{"scene_id": e.scene_id, "episode_id": e.episode_id, "trajectory": [e.start_position[::2]], "steps": 1,
             "success": 0.0, "spl": 0.0, "distance_to_goal": 1.0, "start_distance": 2.0, "path_length": 0.0,
             "stop_reason": "stop"} for e in eps]
    assert len(rows) >= 2
    save_episode_pictures(rows, eps, tmp_path)
    assert built == closed == [eps[0].scene_id] and len(list(tmp_path.glob("*.png"))) == len(rows)


def test_map_labels_never_overlap():
    from splatsearch.pictures import _Labels, _overlap

    labels = _Labels(np.full((120, 160, 3), 255, np.uint8))
    placed = [labels.put(text, (60, 50, 80, 70)) for text in ("chair", "table", "plant", "sofa", "bed", "tv")]
    assert placed[:3] == [True] * 3 and not all(placed)  # inside, above, below the box; then it runs out
    rects = labels.taken
    assert not any(_overlap(a, b) for i, a in enumerate(rects) for b in rects[i + 1:])


def test_bench_in_parts_shares_one_table(dataset, tmp_path):
    for split in ("val", "val_hard"):
        assert main(["navigate", "bench", "--agents", "oracle", "--splits", split, "--limit", "2",
                     "--episodes", str(dataset), "--out", str(tmp_path)]) == 0
    table = (tmp_path / "table.md").read_text()
    row = next(line for line in table.splitlines() if line.startswith("| oracle |"))
    # both splits' cells (2 of 2; every home succeeded, so the clustered interval has no width), from two runs
    assert len(re.findall(r"1\.000 \[(1\.000, 1\.000|-)\] \(2, [12]h\)", row)) == 2, table
    assert set(json.loads((tmp_path / "table.json").read_text())["oracle"]) == {"val", "val_hard"}


def test_matched_instance_is_judged_by_the_nearest_instance_of_the_class(dataset):
    from types import SimpleNamespace

    from splatsearch.runner import goal_scores, matched_instance

    ep = next(e for e in load_episodes(dataset, "val")
              if sum(o.category == e.object_category for o in EmbeddedSimulator(e.scene_id).objects()) > 1)
    sim = EmbeddedSimulator(ep.scene_id)
    same = [o for o in sim.objects() if o.category == ep.object_category]
    goal = next(o for o in same if str(o.object_id) == ep.goal_object_id)
    other = next(o for o in same if o is not goal)
    assert matched_instance(sim, ep, SimpleNamespace(centroid=np.asarray(goal.center) + 0.05)) == "goal"
    assert matched_instance(sim, ep, SimpleNamespace(centroid=np.asarray(other.center))) == "other"
    assert matched_instance(sim, ep, None) == "none"
    cat = ep.object_category
    objects = [[goal.center[0], goal.center[2], cat, 9], [other.center[0], other.center[2], cat, 3],
               [goal.center[0], goal.center[2], "no such class", 30]]
    assert goal_scores(sim, ep, objects) == {"goal_s_max": 9, "rival_s_max": 3}
    assert goal_scores(sim, ep, objects[1:]) == {"goal_s_max": None, "rival_s_max": 3}


def test_an_episode_picture_says_why_the_agent_stopped_and_where_it_was_stuck(dataset):
    """Issue 25.13: a robot that ends its episode pressed against a doorway for 300 steps."""
    from splatsearch.pictures import STUCK, episode_picture, episode_title, stuck_steps

    ep = load_episodes(str(dataset), "val")[0]
    x, _, z = ep.start_position
    moving = [[x + 0.05 * i, z] for i in range(60)]
    stuck = moving + [[x + 0.01 * (i % 3), z] for i in range(300)]  # back at the start, there to the end
    assert stuck_steps(moving) == 0 and stuck_steps(stuck) == 300 and stuck_steps([]) == 0
    row = {"success": 0.0, "stop_reason": "step_budget", "steps": 360, "distance_to_goal": 2.0, "start_distance": 5.0,
           "path_length": 4.0, "spl": 0.0, "agent_stop_reason": None, "trajectory": stuck}
    title = episode_title(ep, row, "splatsearch")
    assert title[2] == "stuck: its last 300 steps within 0.3 m of where it ended"
    title = episode_title(ep, {**row, "agent_stop_reason": "frontiers unreachable", "trajectory": moving})
    assert title[2] == "the agent's stop reason: frontiers unreachable"
    sim = EmbeddedSimulator(ep.scene_id)
    try:
        with_ring = episode_picture(sim, ep, [[a, 0.0, b] for a, b in stuck])
        without = episode_picture(sim, ep, [[a, 0.0, b] for a, b in moving])
    finally:
        sim.close()
    assert (with_ring == STUCK).all(axis=-1).sum() > 20 and not (without == STUCK).all(axis=-1).any()


def test_select_writes_the_named_episodes_as_a_dataset_and_names_an_unknown_id(tmp_path, capsys):
    from splatsearch.cli import main
    from splatsearch.sim.episodes import load_episodes

    assert main(["episodes", "generate", "--split", "val", "--scenes", "0:2", "--per-scene", "2", "--seed", "0",
                 "--out", str(tmp_path / "all")]) == 0
    every = load_episodes(tmp_path / "all", "val")
    ids = [f"{every[i].scene_id}#{every[i].episode_id}" for i in (3, 0)]
    (tmp_path / "ids.txt").write_text("\n".join(ids) + "\n")
    assert main(["episodes", "select", "--episodes", str(tmp_path / "all"), "--split", "val", "--ids",
                 "@" + str(tmp_path / "ids.txt"), "--out", str(tmp_path / "some")]) == 0
    some = load_episodes(tmp_path / "some", "val")
    assert sorted(f"{e.scene_id}#{e.episode_id}" for e in some) == sorted(ids)
    assert [e for e in every if f"{e.scene_id}#{e.episode_id}" in ids] == some  # the same episodes, whole
    capsys.readouterr()
    assert main(["episodes", "select", "--episodes", str(tmp_path / "all"), "--split", "val", "--ids",
                 "embedded/val/9#0", "--out", str(tmp_path / "none")]) == 2
    assert "holds no episode embedded/val/9#0" in capsys.readouterr().err


def test_generate_with_another_seed_or_count_into_a_folder_is_refused_naming_it(tmp_path, capsys):
    """A rerun resumes home by home, so one with another --seed printed "wrote 0 episodes" over the first
    run's files; it is refused, the files left as they were."""
    args = ["episodes", "generate", "--split", "val", "--scenes", "0:1", "--per-scene", "1", "--out", str(tmp_path)]
    assert main([*args, "--seed", "0"]) == 0
    before = (tmp_path / "val" / "content" / "0.json.gz").read_bytes()
    capsys.readouterr()
    assert main([*args, "--seed", "7"]) == 2
    assert "--seed 0 then, 7 now" in capsys.readouterr().err
    assert main([*args, "--seed", "0", "--set", "episodes.camera_tries=5"]) == 2
    assert "episodes.camera_tries differ" in capsys.readouterr().err
    assert (tmp_path / "val" / "content" / "0.json.gz").read_bytes() == before
    assert main([*args, "--seed", "0"]) == 0  # the same command resumes


def test_resample_hard_keeps_val_starts_and_goals_and_redraws_only_the_goal_images(dataset, tmp_path):
    """`episodes resample-hard` in the embedded homes: each val episode's twin has its start, goal object and view
    points, and goal images drawn as val_hard's (1-2 m high), passing the generator's coverage tests."""
    assert main(["episodes", "resample-hard", "--episodes", str(dataset), "--split", "val", "--out",
                 str(tmp_path)]) == 0
    val = {(e.scene_id, e.episode_id): e for e in load_episodes(dataset, "val")}
    hard = load_episodes(tmp_path, "val_hard")
    assert hard and len(hard) <= len(val)
    for h in hard:
        v = val[(h.scene_id, h.episode_id)]
        assert (h.start_position, h.start_rotation, h.goal_object_id) == (v.start_position, v.start_rotation,
                                                                          v.goal_object_id)
        assert h.goal.view_points == v.goal.view_points
        assert all(1.0 <= ig.position[1] <= 2.0 and ig.object_coverage >= 0.7 for ig in h.goal.image_goals)
