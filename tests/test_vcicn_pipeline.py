"""VCICNPipeline: paste-back of known pixels, save/load round trip, clear errors for bad folders; what
reaches ``unet.conv_in`` in training and inference (channels 0-3 z_t, 4 the latent mask, all 0 for
view 0, 5-8 the encoded masked views); Ref-KV against a hand-written softmax over [K_i; K_0]."""

import json
import math

import numpy as np
import pytest
import torch
from diffusers import UNetMotionModel

from splatsearch.vcicn.build import build_components
from splatsearch.vcicn.conditioning import encode_views, force_reference_mask, latent_masks, masked_views
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.loss import diffusion_loss
from splatsearch.vcicn.pipeline import VCICNPipeline
from splatsearch.vcicn.ref_kv import RefKVAttnProcessor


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


B, NV, SIZE = 2, 4, 32


@pytest.fixture()
def conv_in_inputs(pipe):
    """Every input of ``unet.conv_in``, as (B, F, 9, h, w)."""
    seen = []
    hook = pipe.unet.conv_in.register_forward_pre_hook(lambda mod, args: seen.append(args[0].unflatten(0, (-1, NV))))
    yield seen
    hook.remove()


def _views(seed=0):
    g = torch.Generator().manual_seed(seed)
    views = torch.rand(B, NV, 3, SIZE, SIZE, generator=g) * 2 - 1
    masks = (torch.rand(B, NV, 1, SIZE, SIZE, generator=g) > 0.5).float()  # view 0's holes must be ignored
    return views, masks


def _expected_conditioning(vae, views, masks):
    m = force_reference_mask(masks)
    z_masked = encode_views(vae, masked_views(views, m), sample=False)
    return latent_masks(m, z_masked.shape[-2:]), z_masked


def test_training_loss_feeds_z_t_mask_and_masked_latents(pipe, conv_in_inputs, monkeypatch):
    views, masks = _views()
    noised = []
    add_noise = pipe.scheduler.add_noise
    monkeypatch.setattr(pipe.scheduler, "add_noise", lambda *a: noised.append(add_noise(*a)) or noised[-1])
    batch = {"targets": views, "inputs": views, "masks": masks, "prompts": ["a chair", "a sofa"]}
    with torch.no_grad():
        diffusion_loss(pipe.unet, pipe.vae, pipe.text_encoder, pipe.tokenizer, pipe.scheduler, batch,
                       torch.Generator().manual_seed(1))
        m_lat, z_masked = _expected_conditioning(pipe.vae, views, masks)
    (x,) = conv_in_inputs
    torch.testing.assert_close(x[:, :, :4], noised[0])
    torch.testing.assert_close(x[:, :, 4:5], m_lat)
    assert (x[:, 0, 4] == 0).all() and x[:, 1:, 4].sum() > 0
    torch.testing.assert_close(x[:, :, 5:], z_masked)


@pytest.mark.parametrize("guidance", [1.0, 3.0])
def test_pipeline_feeds_z_t_mask_and_masked_latents(pipe, conv_in_inputs, guidance):
    views, masks = _views(1)
    pipe(views, masks, ["a chair", "a sofa"], num_inference_steps=2, guidance_scale=guidance,
         generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        m_lat, z_masked = _expected_conditioning(pipe.vae, views, masks)
    z_T = torch.randn(z_masked.shape, generator=torch.Generator().manual_seed(5))  # DDIM: init sigma 1
    assert len(conv_in_inputs) == 2
    for x in conv_in_inputs:
        halves = x.chunk(2) if guidance > 1 else (x,)  # classifier-free guidance: [unconditional; text]
        for h in halves:
            torch.testing.assert_close(h[:, :, 4:5], m_lat)
            torch.testing.assert_close(h[:, :, 5:], z_masked)
            assert (h[:, 0, 4] == 0).all()
    for h in conv_in_inputs[0].chunk(2) if guidance > 1 else conv_in_inputs[:1]:
        torch.testing.assert_close(h[:, :, :4], z_T)  # the first step sees the initial noise


def test_ref_kv_by_hand_with_two_sequences(pipe):
    """out_i = W_o softmax(Q_i [K_i; K_0]^T / sqrt(d)) [V_i; V_0] per head, view 0 of the same sequence."""
    attn = next(m for n, m in pipe.unet.named_modules() if n.endswith("attentions.0.transformer_blocks.0.attn1"))
    c, tokens, heads = attn.to_q.in_features, 5, attn.heads
    h = torch.randn(B * NV, tokens, c, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        out = RefKVAttnProcessor()(attn, h, num_views=NV)
        q, k, v = attn.to_q(h), attn.to_k(h), attn.to_v(h)
        d = attn.to_q.out_features // heads
        want = torch.empty_like(out)
        for s in range(B):
            for i in range(NV):
                n, n0 = s * NV + i, s * NV
                per_head = []
                for j in range(heads):
                    cols = slice(j * d, (j + 1) * d)
                    keys = torch.cat([k[n, :, cols], k[n0, :, cols]])  # [K_i; K_0]: (2 tokens, d)
                    vals = torch.cat([v[n, :, cols], v[n0, :, cols]])
                    per_head.append(torch.softmax(q[n, :, cols] @ keys.T / math.sqrt(d), dim=-1) @ vals)
                want[n] = attn.to_out[0](torch.cat(per_head, dim=-1))
        torch.testing.assert_close(out, want, atol=1e-5, rtol=1e-5)
        h2 = h.clone()
        h2[NV:] = torch.randn(NV, tokens, c)  # a new second sequence leaves the first one's output alone
        np.testing.assert_array_equal(RefKVAttnProcessor()(attn, h2, num_views=NV)[:NV].numpy(), out[:NV].numpy())
