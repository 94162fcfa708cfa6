"""Offline inpainting evaluation: metrics by hand, masked metrics ignore unmasked pixels, the
evaluator end to end on a fixture dataset and a tiny checkpoint, clear errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from datagen.shards import HarvestedSample, SampleMeta, ShardWriter
from eval.metrics import psnr, ssim
from splatsearch.cli import main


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
