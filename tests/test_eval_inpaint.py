"""Offline inpainting evaluation: metrics by hand, masked metrics ignore unmasked pixels, multi-view
consistency on a plane seen by shifted cameras, the evaluator end to end on a fixture dataset and a
tiny checkpoint, clear errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from eval.inpaint import InpaintEvalConfig, complete
from splatsearch.cli import main
from splatsearch.errors import UserError
from splatsearch.gaussians.ssim import C1
from splatsearch.image_metrics import psnr, ssim, view_consistency
from splatsearch.shards import HarvestedSample, SampleMeta, ShardWriter


def test_psnr_of_a_known_error():
    a = np.zeros((8, 8, 3), np.uint8)
    b = a.copy()
    b[...] = 10  # MSE 100 -> 10 log10(255^2 / 100)
    assert psnr(a, b) == pytest.approx(10 * math.log10(255 ** 2 / 100))
    assert psnr(a, a) == math.inf
    assert math.isnan(psnr(a, b, np.zeros((8, 8), bool)))


def test_ssim_matches_scikit_image():
    rng = np.random.default_rng(0)
    a = rng.integers(0, 255, (40, 48, 3), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(-40, 40, a.shape), 0, 255).astype(np.uint8)
    ref = structural_similarity(a, b, channel_axis=2, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                data_range=255)
    assert ssim(a, b) == pytest.approx(ref, abs=2e-3)


def test_masked_metrics_ignore_unmasked_pixels():
    rng = np.random.default_rng(1)
    target = rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)
    mask = np.zeros((32, 32), bool)
    mask[8:24, 8:24] = True
    good = target.copy()
    good[mask] = 0
    worse = good.copy()
    worse[~mask] = 255 - worse[~mask]  # change only the unmasked pixels
    assert psnr(good, target, mask) == psnr(worse, target, mask)
    assert psnr(good, target) != psnr(worse, target)
    assert ssim(good, target, mask) == ssim(worse, target, mask)
    assert ssim(good, target) != ssim(worse, target)


def test_masked_ssim_by_hand():
    rng = np.random.default_rng(2)
    target = rng.integers(100, 255, (32, 32, 3), dtype=np.uint8)  # bright texture
    hole = np.zeros((32, 32), bool)
    hole[10:13, 10:13] = True
    black = target.copy()
    black[hole] = 0  # mu_x = var_x = cov = 0: SSIM = C1 C2 / ((mu_y^2 + C1)(var_y + C2)) < C1 / mu_y^2
    assert 0.0 <= ssim(black, target, hole) < C1 / (100 / 255) ** 2
    perfect = 255 - target  # wrong everywhere but in the hole
    perfect[hole] = target[hole]
    assert ssim(perfect, target, hole) == pytest.approx(1.0)
    a, b = np.full((32, 32, 3), 51, np.uint8), np.full((32, 32, 3), 204, np.uint8)  # constant: SSIM = luminance term
    x, y = 0.2, 0.8
    assert ssim(a, b, hole) == pytest.approx((2 * x * y + C1) / (x * x + y * y + C1))


def _plane_views(n=3, shift=4, size=32):
    """n cameras 0.25 m apart along x facing a plane 2 m ahead (f = size): view i+1 sees view i's pixel
    (u, v) at (u - shift, v). Texture: a smooth pattern; returns targets, depths, poses, K."""
    f, z = float(size), 2.0
    K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1]])
    u = np.arange(size + shift * (n - 1))
    v = np.arange(size)[:, None]
    tex = np.stack(np.broadcast_arrays(120 + 60 * np.sin(u / 3 + v / 5), 120 + 60 * np.cos(u / 4), 80 + 3 * v), -1)
    targets = np.stack([tex[:, shift * i: shift * i + size] for i in range(n)]).astype(np.uint8)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n) * shift * z / f
    return targets, np.full((n, size, size), z, np.float32), poses, K


def test_view_consistency_by_hand():
    targets, depths, poses, K = _plane_views(n=2)
    masks = np.zeros((2, 32, 32), bool)
    masks[0, 8:20, 8:20] = True  # completed in view 0 only, all of it seen by view 1 (u - 4 >= 0)
    assert view_consistency(targets, masks, depths, poses, K) == math.inf  # the true views agree exactly
    off = targets.copy()
    off[0][masks[0]] += 10  # the completion is 10 off what view 1 sees there: MSE 100
    assert view_consistency(off, masks, depths, poses, K) == pytest.approx(10 * math.log10(255 ** 2 / 100))
    hidden = depths.copy()
    hidden[1] = 1.0  # view 1 sees something nearer: no pixel of view 0 is visible there
    assert math.isnan(view_consistency(off, masks, depths=hidden, poses=poses, K=K))


def test_consistency_ranks_ground_truth_first_and_empty_holes_last():
    targets, depths, poses, K = _plane_views(n=4)
    masks = np.zeros((4, 32, 32), bool)
    for i in range(4):  # a hole on the same patch of the plane in every view, plus one of each view's own
        masks[i, 6:18, 14 - 4 * i: 26 - 4 * i] = True
        masks[i, 22:28, 4 + 5 * i: 12 + 5 * i] = True
    renders = targets.copy()
    renders[masks] = 0
    meta = SampleMeta("chair", "a photo of a chair", "import/test", 1, poses, K, np.zeros(3), 1.0, 0.5, "test")
    sample = HarvestedSample("s", renders, masks, targets, meta)
    score = {m: view_consistency(complete(m, sample, None, InpaintEvalConfig()), masks[1:], depths[1:], poses[1:], K)
             for m in ("none", "telea", "ns")}
    truth = view_consistency(targets[1:], masks[1:], depths[1:], poses[1:], K)
    assert truth >= max(score.values()) and score["none"] < min(score["telea"], score["ns"])


def _fixture_shards(root, with_targets=True):
    rng = np.random.default_rng(0)
    with ShardWriter(root) as w:
        for k in range(2):
            targets = rng.integers(0, 255, (4, 32, 32, 3), dtype=np.uint8)
            masks = np.zeros((4, 32, 32), bool)
            masks[1:, 10:22, 10:22] = True
            renders = targets.copy()
            renders[masks] = 0
            meta = SampleMeta("chair", "a photo of a chair", "import/test", k, np.tile(np.eye(4), (4, 1, 1)),
                              np.eye(3), np.zeros(3), 1.0, 0.5, "test")
            w.write(HarvestedSample(f"s{k}", renders, masks, targets, meta))
    if not with_targets:
        import tarfile

        src = sorted(root.glob("shard-*.tar"))[0]
        dst = root / "no_targets.tar"
        with tarfile.open(src) as a, tarfile.open(dst, "w") as b:
            for m in a.getmembers():
                if "target" not in m.name:
                    b.addfile(m, a.extractfile(m))
        src.unlink()


def test_evaluator_writes_its_files(tmp_path):
    from splatsearch.vcicn.build import build_components
    from splatsearch.vcicn.config import load_model_config
    from splatsearch.vcicn.pipeline import VCICNPipeline

    _fixture_shards(tmp_path / "data")
    ckpt = tmp_path / "ckpt"
    VCICNPipeline(**build_components(load_model_config("tiny"))).save_pretrained(ckpt)
    out = tmp_path / "eval"
    assert main(["eval", "inpaint", "--checkpoint", str(ckpt), "--data", str(tmp_path / "data"), "--out", str(out),
                 "--methods", "vcicn,telea,none", "--set", "num_inference_steps=2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples"] == 2 and set(summary["methods"]) == {"vcicn", "telea", "none"}
    # Telea fills the black holes with surrounding colours: better than leaving them black
    assert summary["methods"]["telea"]["psnr_masked"] > summary["methods"]["none"]["psnr_masked"]
    assert (out / "summary.md").exists() and len(list((out / "grids").glob("*.png"))) == 2


def test_clear_errors(tmp_path, capsys):
    not_ckpt = tmp_path / "nope"
    not_ckpt.mkdir()
    _fixture_shards(tmp_path / "data")
    assert main(["eval", "inpaint", "--checkpoint", str(not_ckpt), "--data", str(tmp_path / "data"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "model_index.json" in capsys.readouterr().err  # names what is missing and the fix
    _fixture_shards(tmp_path / "nt", with_targets=False)
    assert main(["eval", "inpaint", "--data", str(tmp_path / "nt" / "no_targets.tar"), "--out", str(tmp_path / "o2"),
                 "--methods", "telea"]) == 2
    assert "target" in capsys.readouterr().err
    assert main(["eval", "inpaint", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "o3")]) == 2
    assert "--checkpoint" in capsys.readouterr().err


def test_paired_with_none_by_hand():
    from eval.inpaint import paired_with

    def row(key, method, goal, rival):
        return {"key": key, "method": method, "goal_matches": goal, "goal_matched": float(goal >= 10),
                "rival_matches": rival, "rival_matched": float(rival >= 10) if np.isfinite(rival) else math.nan}

    rows = [row("a", "vcicn", 12, math.nan), row("a", "none", 10, math.nan),
            row("b", "vcicn", 5, 2), row("b", "none", 5, 0),
            row("c", "vcicn", 3, 0), row("c", "none", 7, 0)]
    p = paired_with(rows, "vcicn")
    assert p["goal_matches"]["difference"] == pytest.approx(-2 / 3) and p["goal_matches"]["n"] == 3
    assert p["goal_matches"]["raised"] == pytest.approx(1 / 3) and p["goal_matches"]["lowered"] == pytest.approx(1 / 3)
    assert p["goal_matched"]["difference"] == pytest.approx(0.0)  # a: 1 - 1; b, c: 0 - 0
    assert p["rival_matches"]["n"] == 2 and p["rival_matches"]["difference"] == pytest.approx(1.0)
    assert p["rival_matches"]["raised"] == 0.5 and p["rival_matches"]["lowered"] == 0.0
    lo, hi = p["goal_matches"]["ci95"]
    assert lo <= -2 / 3 <= hi


def test_goal_scorer_is_the_presets_fem():
    """The full agent's FEM (ASIFT on the goal, colour gate, tau_m) matches a view that is the goal image
    and not an unrelated texture; a grey-on-colour view fails the colour gate whatever it shows."""
    import cv2

    from eval.inpaint import GoalImage, GoalScorer

    rng = np.random.default_rng(3)
    tex = cv2.resize(rng.integers(0, 255, (32, 32, 3), dtype=np.uint8), (128, 128), interpolation=cv2.INTER_NEAREST)
    tex = cv2.GaussianBlur(tex, (3, 3), 0)
    mask = np.ones((128, 128), bool)
    scorer = GoalScorer("splatsearch")
    other = cv2.GaussianBlur(cv2.resize(rng.integers(0, 255, (32, 32, 3), dtype=np.uint8), (128, 128),
                                        interpolation=cv2.INTER_NEAREST), (3, 3), 0)
    same, unrelated = scorer.s_max([GoalImage(tex, mask)], np.stack([tex, other]), np.stack([mask, mask])), \
        scorer.s_max([GoalImage(tex, mask)], np.stack([other, other]), np.stack([mask, mask]))
    assert same[0] >= scorer.fem.tau_m > unrelated[0]
    grey = np.repeat(cv2.cvtColor(tex, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=2)
    assert scorer.fem.appearance_min > 0 and scorer.s_max([GoalImage(tex, mask)], grey[None], mask[None]) == [0]


def test_a_truncated_shard_is_one_error_naming_it_before_any_work(tmp_path, capsys):
    """Issue 25.3: eval inpaint evaluated the good shard, then died with tarfile's ReadError."""
    import shutil

    _fixture_shards(tmp_path / "a")
    _fixture_shards(tmp_path / "b")
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(next((tmp_path / "a").glob("shard-*.tar")), data / "shard-000000.tar")
    bad = data / "shard-000001.tar"
    shutil.copy(next((tmp_path / "b").glob("shard-*.tar")), bad)
    bad.write_bytes(bad.read_bytes()[:30000])  # as `truncate -s 30000`
    capsys.readouterr()
    assert main(["eval", "inpaint", "--data", str(data), "--out", str(tmp_path / "o"), "--methods", "telea"]) == 2
    err = capsys.readouterr().err.splitlines()[-1]  # after the progress bar: one line, no traceback
    assert err.startswith(f"splatsearch: error: shard {bad} is unreadable") and "datagen check" in err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_covering_the_object_leaves_it_to_view_0():
    """``object_mask_dilation``: views 1.. lose the object (and a ring), black as harvested holes; view 0 keeps it."""
    from eval.inpaint import cover_object
    from splatsearch.vcicn.synthetic import synthetic_sample

    s = synthetic_sample(np.random.default_rng(0), "k", 8, 32)
    c = cover_object(s, 1)
    assert not c.masks[0].any() and np.array_equal(c.renders[0], s.renders[0])
    assert c.masks[1:][s.objects[1:]].all() and c.masks.sum() > (s.masks | s.objects).sum() - s.objects[0].sum()
    assert (c.renders[c.masks] == 0).all() and np.array_equal(c.renders[~c.masks], s.renders[~c.masks])
    assert np.array_equal(c.targets, s.targets) and (s.masks <= c.masks).all()


def test_swapped_references_give_each_sample_the_view_0_of_another():
    from eval.inpaint import swapped_references
    from splatsearch.vcicn.synthetic import synthetic_sample

    rng = np.random.default_rng(0)
    samples = [synthetic_sample(rng, f"k{i}", 4, 16) for i in range(4)]
    swapped = list(swapped_references(samples))
    assert [s.key for s in swapped] == ["k0", "k1", "k2", "k3"]
    for s, own, donor in zip(swapped, samples, [samples[1], samples[0], samples[1], samples[2]]):
        assert np.array_equal(s.renders[0], donor.renders[0]) and np.array_equal(s.renders[1:], own.renders[1:])
        assert np.array_equal(s.targets, own.targets) and np.array_equal(s.masks, own.masks)
    assert not np.array_equal(swapped[0].renders[0], samples[0].renders[0])
    with pytest.raises(UserError, match="at least 2 samples"):
        list(swapped_references(samples[:1]))
    with pytest.raises(UserError, match="differ in size"):
        list(swapped_references([samples[0], synthetic_sample(rng, "big", 4, 32)]))


def test_view0_fills_each_hole_with_the_reference_pixel_at_its_position():
    from splatsearch.vcicn.synthetic import synthetic_sample

    s = synthetic_sample(np.random.default_rng(0), "k", 4, 16)
    assert s.masks[1:].any()
    filled = complete("view0", s, None, InpaintEvalConfig())
    for v in range(1, 4):
        m = s.masks[v]
        assert np.array_equal(filled[v - 1][m], s.renders[0][m])
        assert np.array_equal(filled[v - 1][~m], s.renders[v][~m])


def test_view0_warp_copies_what_view_0_sees_and_leaves_the_rest_to_telea():
    targets, depths, poses, K = _plane_views(n=3)
    masks = np.zeros((3, 32, 32), bool)
    masks[1:, 8:20, 4:14] = True   # seen by view 0 at u + 4 i
    masks[1:, 22:30, 26:32] = True  # u + 4 i >= 32 for view 2 and partly view 1: view 0 does not see it
    renders = targets.copy()
    renders[masks] = 0
    meta = SampleMeta("chair", "a photo of a chair", "import/test", 1, poses, K, np.zeros(3), 1.0, 0.5, "test")
    sample = HarvestedSample("s", renders, masks, targets, meta)
    cfg = InpaintEvalConfig()
    warped, telea = complete("view0_warp", sample, None, cfg, depths), complete("telea", sample, None, cfg)
    seen = np.zeros((2, 32, 32), bool)
    seen[:, 8:20, 4:14] = True
    seen[0, 22:30, 26:28] = True  # view 1's u + 4 < 32
    assert np.array_equal(warped[seen], targets[1:][seen])  # the plane's texture, copied exactly
    assert np.array_equal(warped[~seen], telea[~seen]) and not np.array_equal(telea[seen], targets[1:][seen])
    with pytest.raises(UserError, match="depth"):
        complete("view0_warp", sample, None, cfg)
