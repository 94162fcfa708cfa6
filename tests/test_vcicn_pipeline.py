"""VCICNPipeline: paste-back of known pixels, save/load round trip, clear errors for bad folders."""

import json

import numpy as np
import pytest
import torch
from diffusers import UNetMotionModel

from splatsearch.vcicn.build import build_components
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.pipeline import VCICNPipeline


@pytest.fixture(scope="module")
def pipe():
    torch.manual_seed(0)
    p = VCICNPipeline(**build_components(load_model_config("tiny")))
    for m in (p.unet, p.vae, p.text_encoder):
        m.eval()
    p.set_progress_bar_config(disable=True)
    return p


def _inputs(b=2, f=8, size=32, seed=0):
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (b, f, size, size, 3), dtype=np.uint8)
    masks = rng.random((b, f, size, size)) > 0.6
    masks[:, 0, :4, :4] = True  # ignored: view 0 is the reference
    return images, masks


def _run(pipe, images, masks, **kw):
    return pipe(images, masks, ["a photo of a chair", "a photo of a sofa"][:len(images)], num_inference_steps=3,
                guidance_scale=2.0, generator=torch.Generator().manual_seed(0), **kw).images


def test_known_pixels_are_returned_unchanged(pipe):
    images, masks = _inputs()
    out = _run(pipe, images, masks)
    assert out.shape == images.shape and out.dtype == np.uint8
    known = ~masks
    known[:, 0] = True
    np.testing.assert_array_equal(out[known], images[known])
    assert (out[masks & ~known] != images[masks & ~known]).any()  # the holes were filled, not copied


def test_tensor_input_matches_numpy_input(pipe):
    images, masks = _inputs(b=1)
    as_tensor = torch.from_numpy(images).permute(0, 1, 4, 2, 3).float() / 127.5 - 1
    np.testing.assert_array_equal(_run(pipe, as_tensor, torch.from_numpy(masks)), _run(pipe, images, masks))


def test_save_load_round_trip(pipe, tmp_path):
    pipe.save_pretrained(tmp_path)
    for sub in ("unet", "vae", "text_encoder", "tokenizer", "scheduler"):
        assert (tmp_path / sub).is_dir()
    loaded = VCICNPipeline.from_pretrained(tmp_path)
    loaded.set_progress_bar_config(disable=True)
    for name in ("unet", "vae", "text_encoder"):
        a, b = getattr(pipe, name).state_dict(), getattr(loaded, name).state_dict()
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    images, masks = _inputs(b=1)
    np.testing.assert_array_equal(_run(loaded, images, masks), _run(pipe, images, masks))
    unet = UNetMotionModel.from_pretrained(tmp_path / "unet")
    assert unet.config.in_channels == 9


def test_clear_errors_for_bad_folders(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        VCICNPipeline.from_pretrained(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no model_index.json"):
        VCICNPipeline.from_pretrained(tmp_path)
    (tmp_path / "model_index.json").write_text(json.dumps({"_class_name": "StableDiffusionPipeline"}))
    with pytest.raises(ValueError, match="not a VCICNPipeline"):
        VCICNPipeline.from_pretrained(tmp_path)


def test_input_errors(pipe):
    images, masks = _inputs(b=1)
    with pytest.raises(ValueError, match="do not match"):
        pipe(images, masks[:, :, :16], "x", num_inference_steps=1)
    with pytest.raises(ValueError, match="multiples of 8"):
        pipe(images[:, :, :30, :30], masks[:, :, :30, :30], "x", num_inference_steps=1)
    with pytest.raises(ValueError, match="prompts"):
        pipe(images, masks, ["a", "b"], num_inference_steps=1)
