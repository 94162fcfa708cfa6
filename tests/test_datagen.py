"""Datagen: a tiny harvest, its resume, check, export to Hugging Face, multi-view import, and the
trainer's loader on harvested data."""

from __future__ import annotations

import io
import shutil
import signal
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
import pytest

from splatsearch.cli import main
from splatsearch.shards import iter_samples

REPO = Path(__file__).resolve().parents[1]

#: A harvest small enough for the default test run (seconds per home).
TINY = ["sim.max_steps=30", "sim.camera.width=96", "sim.camera.height=72", "agent.look_around=true",
        "agent.nvsm.image_size=32", "agent.nvsm.occlusion_check=false", "agent.soim.f_O=1",
        "agent.gaussians.iterations=1", "min_missing=0.0", "min_object_fraction=0.0"]


def _harvest(out, scenes="0:2", extra=()):
    args = ["datagen", "harvest", "--scenes", scenes, "--out", str(out), "--config", "tiny"]
    for o in TINY + list(extra):
        args += ["--set", o]
    assert main(args) == 0


@pytest.fixture(scope="module")
def harvested(tmp_path_factory):
    out = tmp_path_factory.mktemp("harvest")
    _harvest(out)
    return out


def test_harvest_samples_are_sane(harvested):
    samples = list(iter_samples(str(harvested / "shard-*.tar")))
    assert len(samples) >= 2
    missing = np.mean([s.masks[1:].mean() for s in samples])
    assert 0.0 < missing < 1.0
    for s in samples:
        assert not s.masks[0].any()  # view 0 is the robot's own observation
        assert s.objects.shape == s.masks.shape and s.objects[1:].mean() > 0.01  # the object, in its targets
        assert s.renders.shape == s.targets.shape == (8, 32, 32, 3)
        assert s.meta.poses.shape == (8, 4, 4) and s.meta.object_class in ("tv", "sofa", "chair", "table", "plant",
                                                                             "monitor")
    # renders and simulator targets agree where the map says it has observed the scene
    obs = [(s.renders[1:][~s.masks[1:]].astype(float), s.targets[1:][~s.masks[1:]].astype(float)) for s in samples]
    mse = np.mean(np.concatenate([((a - b) ** 2).ravel() for a, b in obs]))
    assert 10 * np.log10(255 ** 2 / mse) > 12.0
    import json

    manifest = json.loads((harvested / "manifest.json").read_text())
    assert manifest["samples"] == len(samples) and manifest["homes"] == 2
    assert sum(manifest["classes"].values()) == len(samples)


def _harvest_command(out) -> list[str]:
    return [sys.executable, "-m", "splatsearch.cli", "datagen", "harvest", "--scenes", "0:2", "--out", str(out),
            "--config", "tiny", *[a for o in TINY for a in ("--set", o)]]


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_resume_after_sigkill_gives_the_same_bytes(harvested, tmp_path):
    """A harvest killed (SIGKILL) while it explores home 1, then rerun: every file (shards byte for
    byte, so masks, targets and JSON too; home records; manifest) equals the uninterrupted harvest's."""
    out = tmp_path / "h"
    proc = subprocess.Popen(_harvest_command(out), cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (out / "homes" / "home-000000.json").exists():  # home 0 done: home 1 is being explored
        assert proc.poll() is None and time.monotonic() < deadline, "the harvest ended before home 0 was done"
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "homes" / "home-000001.json").exists() and not (out / "manifest.json").exists()
    subprocess.run(_harvest_command(out), cwd=REPO, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _files(out) == _files(harvested)


def test_check_catches_truncated_shards_and_missing_views(harvested, tmp_path, capsys):
    assert main(["datagen", "check", str(harvested)]) == 0
    shard = sorted(harvested.glob("shard-*.tar"))[0]
    cut = tmp_path / "cut"
    cut.mkdir()
    data = shard.read_bytes()
    (cut / shard.name).write_bytes(data[: len(data) // 2])
    assert main(["datagen", "check", str(cut)]) == 1
    lacking = tmp_path / "lacking"
    lacking.mkdir()
    with tarfile.open(shard) as src, tarfile.open(lacking / shard.name, "w") as dst:
        for m in src.getmembers():
            if not m.name.endswith("view3.target.png"):
                dst.addfile(m, src.extractfile(m))
    assert main(["datagen", "check", str(lacking)]) == 1
    assert "view 3" in capsys.readouterr().err
    edited = tmp_path / "edited"  # one JSON value changed, the file still whole and valid
    edited.mkdir()
    with tarfile.open(shard) as src, tarfile.open(edited / shard.name, "w") as dst:
        for m in src.getmembers():
            data = src.extractfile(m).read()
            if m.name.endswith(".json"):
                assert b'"r_v": 1.5' in data
                data = data.replace(b'"r_v": 1.5', b'"r_v": 2.5')
            m.size = len(data)
            dst.addfile(m, io.BytesIO(data))
    assert main(["datagen", "check", str(edited)]) == 1
    assert "sha256" in capsys.readouterr().err


def test_export_to_hf_roundtrips_the_arrays(harvested, tmp_path):
    from datasets import load_from_disk

    from datagen.export import sample_from_row

    assert main(["datagen", "export", "--in", str(harvested), "--out", str(tmp_path / "hf"), "--format", "hf",
                 "--verify"]) == 0
    ds = load_from_disk(str(tmp_path / "hf"))
    originals = list(iter_samples(str(harvested / "shard-*.tar")))
    assert len(ds) == len(originals)
    back = sample_from_row(ds[0])
    assert np.array_equal(back.renders, originals[0].renders) and np.array_equal(back.masks, originals[0].masks)
    assert np.array_equal(back.targets, originals[0].targets) and np.array_equal(back.objects, originals[0].objects)
    assert (tmp_path / "hf" / "README.md").exists() and (tmp_path / "hf" / "sample_grid.png").exists()
    assert main(["datagen", "export", "--in", str(harvested), "--out", str(tmp_path / "wds"), "--format",
                 "webdataset", "--samples-per-shard", "2"]) == 0
    assert len(list(iter_samples(str(tmp_path / "wds" / "shard-*.tar")))) == len(originals)
    from datagen.export import verify_hf
    from splatsearch.errors import UserError

    ds.select(range(1, len(ds))).save_to_disk(str(tmp_path / "short"))  # one sample lost
    with pytest.raises(UserError, match="different number"):
        verify_hf(str(harvested / "shard-*.tar"), tmp_path / "short")
    ds.select([1, 0, *range(2, len(ds))]).save_to_disk(str(tmp_path / "swapped"))
    with pytest.raises(UserError, match="differs from the source"):
        verify_hf(str(harvested / "shard-*.tar"), tmp_path / "swapped")


def test_import_multiview(tmp_path):
    import cv2

    rng = np.random.default_rng(0)
    for name in ("person_001", "chair_002"):
        d = tmp_path / "in" / name
        d.mkdir(parents=True)
        for i in range(4):
            cv2.imwrite(str(d / f"{i:02d}.png"), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    (tmp_path / "in" / "empty_003").mkdir()
    assert main(["datagen", "import-multiview", "--in", str(tmp_path / "in"), "--out", str(tmp_path / "out"),
                 "--size", "32"]) == 0
    samples = list(iter_samples(str(tmp_path / "out" / "shard-*.tar")))
    assert [s.meta.object_class for s in samples] == ["chair", "person"]
    for s in samples:
        assert not s.masks[0].any() and s.masks[1:].any()
        assert (s.renders[s.masks] == 0).all() and np.array_equal(s.renders[~s.masks], s.targets[~s.masks])


def test_trainer_loader_reads_a_harvested_dataset(harvested):
    from splatsearch.vcicn.data import SequenceTransform, make_train_loader

    loader = make_train_loader(str(harvested / "shard-*.tar"), SequenceTransform(resolution=32), batch_size=2,
                               num_workers=0, seed=0)
    batch = next(iter(loader))
    assert batch["inputs"].shape[0] == 2 and batch["inputs"].shape[1] == 8


def _renders(folder):
    return [s.renders.tobytes() for s in iter_samples(str(folder / "shard-*.tar"))]


def _corrupt(shard):
    """Same size, one byte changed inside the last image: only the checksum can tell."""
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))


def test_resume_redoes_a_home_whose_shard_no_longer_matches_its_record(harvested, tmp_path, capsys):
    copy = tmp_path / "h"
    shutil.copytree(harvested, copy)
    first = sorted(copy.glob("shard-*.tar"))[0]
    home = int(first.stem.split("-")[1])
    first.write_bytes(first.read_bytes()[:-4096])  # truncated
    capsys.readouterr()
    _harvest(copy)
    err = capsys.readouterr().err
    assert f"home {home}: {first.name} is" in err and "harvesting it again" in err
    assert "1 of 2 homes already done" in err
    assert _renders(copy) == _renders(harvested)
    _corrupt(first)
    capsys.readouterr()
    _harvest(copy)
    assert "does not match its record's SHA-256" in capsys.readouterr().err
    assert _renders(copy) == _renders(harvested)


def test_check_names_the_bad_home_and_repair_redoes_it(harvested, tmp_path, capsys):
    copy = tmp_path / "h"
    shutil.copytree(harvested, copy)
    first = sorted(copy.glob("shard-*.tar"))[0]
    home = int(first.stem.split("-")[1])
    _corrupt(first)
    capsys.readouterr()
    assert main(["datagen", "check", str(copy)]) == 1
    err = capsys.readouterr().err
    assert f"home {home}: BAD: {first.name} does not match its record's SHA-256" in err and "--repair" in err
    assert main(["datagen", "check", "--repair", str(copy)]) == 0
    assert "check: OK" in capsys.readouterr().out
    assert _renders(copy) == _renders(harvested)


def test_ctrl_c_during_a_harvest_is_one_line_exit_130_and_no_partial_file(tmp_path, ctrl_c_raises):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "h"
    # 16 homes: on an idle machine 4 homes finish in about 6 s, before the signal would come
    cmd = [sys.executable, "-m", "splatsearch.cli", "datagen", "harvest", "--scenes", "0:16", "--out", str(out),
           "--config", "tiny", "--num-workers", "2"]
    for o in TINY:
        cmd += ["--set", o]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    line = proc.stderr.readline()
    assert "to go" in line, line
    time.sleep(5)  # the workers are exploring (and writing shards) by now
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "interrupted; rerun the same command to resume"
    assert not list(out.rglob("*.tmp"))


@pytest.mark.parametrize("changed,named,kept", [
    (["--set", "agent.nvsm.image_size=48"], "agent.nvsm.image_size differ", "harvest_config.yaml"),
    (["--seed", "5"], "--seed 0 then, 5 now", "manifest.json"),
    (["--split", "val"], "--split train then, val now", "manifest.json")])
def test_resume_with_another_config_seed_or_split_is_refused_naming_it(harvested, tmp_path, capsys, changed, named,
                                                                       kept):
    """A rerun with a changed --set (issue 25.1), --seed or --split printed "2 of 2 homes already done", kept the
    first run's shards and overwrote the recorded config, or wrote the new seed into manifest.json: refused,
    with nothing rewritten."""
    copy = tmp_path / "h"
    shutil.copytree(harvested, copy)
    before = (copy / kept).read_text()
    args = ["datagen", "harvest", "--scenes", "0:2", "--out", str(copy), "--config", "tiny",
            *[a for o in TINY for a in ("--set", o)], *changed]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert named in err and "give a new --out" in err
    assert (copy / kept).read_text() == before


@pytest.mark.parametrize("marker", ["model_index.json", "checkpoint-10", "episodes.jsonl"])
def test_a_harvest_into_a_checkpoint_or_a_navigation_run_is_refused(tmp_path, capsys, marker):
    out = tmp_path / "other"
    out.mkdir()
    (out / marker).mkdir() if marker.startswith("checkpoint-") else (out / marker).write_text("{}")
    capsys.readouterr()
    assert main(["datagen", "harvest", "--scenes", "0:1", "--out", str(out), "--config", "tiny"]) == 2
    assert f"{out} holds {marker}" in capsys.readouterr().err and not list(out.glob("shard-*"))


def test_a_bad_step_budget_or_a_negative_range_is_one_line(tmp_path, capsys):
    out = tmp_path / "h"
    assert main(["datagen", "harvest", "--scenes", "0:1", "--out", str(out), "--set", "sim.max_steps=-3"]) == 2
    assert "sim: max_steps must be > 0, got -3" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["datagen", "harvest", "--scenes", "-1:1", "--out", str(out)])
    assert e.value.code == 2 and "empty or negative range '-1:1'" in capsys.readouterr().err


def test_export_of_a_truncated_shard_is_one_error_naming_it(harvested, tmp_path, capsys):
    """Issue 25.3: `datagen export --format hf` died with datasets' DatasetGenerationError."""
    copy = tmp_path / "h"
    shutil.copytree(harvested, copy)
    bad = sorted(copy.glob("shard-*.tar"))[-1]
    bad.write_bytes(bad.read_bytes()[:30000])
    capsys.readouterr()
    assert main(["datagen", "export", "--in", str(copy), "--out", str(tmp_path / "hf"), "--format", "hf",
                 "--verify"]) == 2
    assert capsys.readouterr().err.splitlines()[-1].startswith(f"splatsearch: error: shard {bad} is unreadable")
    assert not (tmp_path / "hf").exists()


def test_import_multiview_errors_name_the_layout_and_leave_nothing(tmp_path, capsys):
    """Issue 25.8: images directly in --in gave "imported 0 sequences (0 skipped)", exit 1, an empty folder."""
    import cv2

    flat = tmp_path / "flat"
    flat.mkdir()
    for i in range(3):
        cv2.imwrite(str(flat / f"{i}.png"), np.zeros((8, 8, 3), np.uint8))
    out = tmp_path / "out"
    assert main(["datagen", "import-multiview", "--in", str(flat), "--out", str(out)]) == 2
    assert "holds no sequence folder but 3 images" in capsys.readouterr().err and not out.exists()
    assert main(["datagen", "import-multiview", "--in", str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    (flat / "one_view").mkdir()
    cv2.imwrite(str(flat / "one_view" / "0.png"), np.zeros((8, 8, 3), np.uint8))
    assert main(["datagen", "import-multiview", "--in", str(flat), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "imported none of the 1 sequences" in err and "at least 2 views" in err and not out.exists()


def test_a_sample_whose_target_sees_a_wall_where_the_render_shows_the_object_is_skipped():
    """Views 1..3 of 16x16 px: the renders show the object on 40 pixels each. Its targets show it on 40, 20
    and 4 of them: only the last is lost (4 < 0.25 x 40), and the sample is skipped naming that view."""
    from types import SimpleNamespace

    from datagen.harvest import HarvestConfig, make_sample

    n, size = 4, 16
    on_target = [40, 40, 20, 4]

    class Sim:
        scene_id = "embedded/train/0"

        def objects(self):
            return [SimpleNamespace(category="chair", object_id=7, center=np.zeros(3))]

        def render(self, pose, K, wh):
            inst = np.zeros((size, size), np.int32)
            inst.flat[:on_target[int(pose[0, 3])]] = 7
            return SimpleNamespace(rgb=np.zeros((size, size, 3), np.uint8), instance=inst)

    shown = np.zeros((n, size, size), bool)
    shown.reshape(n, -1)[:, :40] = True
    poses = np.stack([np.eye(4)] * n)
    poses[:, 0, 3] = np.arange(n)
    masks = np.zeros((n, size, size), bool)
    masks[1:, :4] = True  # 25% missing
    views = SimpleNamespace(images=np.zeros((n, size, size, 3), np.uint8), masks=masks, poses_c2w=poses,
                            Ks=np.stack([np.eye(3)] * n), object_masks=shown, centroid=np.zeros(3), radius_m=1.5,
                            elevation_deg=0.0)
    entry = SimpleNamespace(category="chair", centroid=np.zeros(3), index=0)
    sample, reason, stats = make_sample(Sim(), "k", entry, views, HarvestConfig())
    assert sample is None and reason == "the targets of views [3] do not show the object their renders show"
    assert stats["target_lost_views"] == 1
    on_target[3] = 10  # 10 >= 0.25 x 40: every target shows it
    sample, reason, stats = make_sample(Sim(), "k", entry, views, HarvestConfig())
    assert reason is None and sample.meta.extra["target_lost_views"] == 0
    assert sample.objects.reshape(n, -1).sum(1).tolist() == on_target  # the object's pixels in each target
