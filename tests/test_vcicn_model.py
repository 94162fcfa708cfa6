"""VCICN model: channel order, shapes, Ref-KV coupling, reference mask, parameter counts."""

import pytest
import torch
from diffusers.models.attention_processor import AttnProcessor2_0

from splatsearch.vcicn.build import build_components, build_unet, count_parameters, widen_conv_in
from splatsearch.vcicn.conditioning import latent_masks, predict_noise, reads_reference_latents, unet_input
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.loss import diffusion_loss, masked_mse
from splatsearch.vcicn.ref_kv import RefKVAttnProcessor, set_ref_kv


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    c = build_components(load_model_config("tiny"))
    c["unet"].eval()
    return c


def test_channel_order_and_shapes(tiny):
    unet = tiny["unet"]
    assert unet.config.in_channels == 9 and unet.conv_in.in_channels == 9
    z_t, m, z_m = torch.full((2, 8, 4, 4, 4), 1.0), torch.full((2, 8, 1, 4, 4), 2.0), torch.full((2, 8, 4, 4, 4), 3.0)
    x = unet_input(z_t, m, z_m)
    assert x.shape == (2, 8, 9, 4, 4)
    assert (x[:, :, :4] == 1).all() and (x[:, :, 4] == 2).all() and (x[:, :, 5:] == 3).all()  # SD-inpainting order
    eps = predict_noise(unet, torch.randn(2, 8, 9, 4, 4), torch.tensor([10, 900]), torch.randn(2, 77, 32))
    assert eps.shape == (2, 8, 4, 4, 4)
    masks = torch.zeros(1, 8, 1, 32, 32)
    masks[:, :, :, :8, :8] = 1
    lm = latent_masks(masks, (4, 4))
    assert lm.shape == (1, 8, 1, 4, 4) and lm[0, 0, 0, 0, 0] == 1 and lm[0, 0, 0, 1, 1] == 0


def test_reference_latents_give_every_view_view_zeros_latent(tiny):
    """unet_input with reference latents: channels 9..12 of every view are view 0's masked latent."""
    g = torch.Generator().manual_seed(0)
    z_t, m, z_m = torch.randn(2, 8, 4, 4, 4, generator=g), torch.rand(2, 8, 1, 4, 4, generator=g), \
        torch.randn(2, 8, 4, 4, 4, generator=g)
    x = unet_input(z_t, m, z_m, reference_latents=True)
    assert x.shape == (2, 8, 13, 4, 4)
    torch.testing.assert_close(x[:, :, :9], unet_input(z_t, m, z_m))
    for view in range(8):
        torch.testing.assert_close(x[:, view, 9:], z_m[:, 0])
    assert not reads_reference_latents(tiny["unet"])
    unet = build_unet(load_model_config("tiny", ["reference_latents=true"]))
    assert reads_reference_latents(unet) and unet.conv_in.in_channels == 13
    assert predict_noise(unet, x, torch.tensor([10, 900]), torch.randn(2, 77, 32)).shape == (2, 8, 4, 4, 4)


def test_a_widened_unet_predicts_what_it_did_whatever_the_new_channels():
    """widen_conv_in: the added input channels start at weight 0 (InstructPix2Pix), so the 9-channel UNet's
    prediction is unchanged until training moves them; narrowing is refused."""
    torch.manual_seed(0)
    unet = build_unet(load_model_config("tiny")).eval()
    g = torch.Generator().manual_seed(2)
    x, text, t = torch.randn(1, 8, 9, 4, 4, generator=g), torch.randn(1, 77, 32, generator=g), torch.tensor([300])
    with torch.no_grad():
        before = predict_noise(unet, x, t, text)
        widen_conv_in(unet, 13)
        after = predict_noise(unet, torch.cat([x, 5 * torch.randn(1, 8, 4, 4, 4, generator=g)], dim=2), t, text)
    assert unet.config.in_channels == 13 and reads_reference_latents(unet)
    torch.testing.assert_close(after, before)
    with pytest.raises(ValueError, match="13 input channels cannot take 9"):
        widen_conv_in(unet, 9)


def test_ref_kv_only_on_spatial_self_attention(tiny):
    procs = tiny["unet"].attn_processors
    ref = [n for n, p in procs.items() if getattr(p, "ref_kv", False)]
    assert ref and all(n.endswith("attn1.processor") and "motion_modules" not in n for n in ref)
    assert all(not isinstance(p, RefKVAttnProcessor) for n, p in procs.items() if "motion_modules" in n)


def test_ref_kv_with_one_view_is_plain_attention(tiny):
    attn = next(m for n, m in tiny["unet"].named_modules() if n.endswith("attentions.0.transformer_blocks.0.attn1"))
    h = torch.randn(3, 16, attn.to_q.in_features)
    torch.testing.assert_close(RefKVAttnProcessor()(attn, h, num_views=1), AttnProcessor2_0()(attn, h))


def _coupling(unet, x, text):
    """How much view 3's prediction moves when only view 0's input changes."""
    x2 = x.clone()
    x2[:, 0] += torch.randn_like(x2[:, 0])
    t = torch.tensor([500])
    with torch.no_grad():
        return (predict_noise(unet, x, t, text)[:, 3] - predict_noise(unet, x2, t, text)[:, 3]).abs().mean().item()


def test_ref_kv_couples_views(tiny):
    unet = tiny["unet"]
    g = torch.Generator().manual_seed(1)
    x, text = torch.randn(1, 8, 9, 4, 4, generator=g), torch.randn(1, 77, 32, generator=g)
    on = _coupling(unet, x, text)
    set_ref_kv(unet, False)
    try:
        off = _coupling(unet, x, text)
    finally:
        set_ref_kv(unet, True)
    assert off > 0  # the motion modules couple views too
    assert on > off


def test_ref_kv_attention_reads_view_zero(tiny):
    """At the attention layer: view 3's output depends on view 0 with Ref-KV, not at all without."""
    attn = next(m for n, m in tiny["unet"].named_modules() if n.endswith("attentions.0.transformer_blocks.0.attn1"))
    h = torch.randn(8, 16, attn.to_q.in_features)  # one sequence of 8 views, 16 tokens each
    h2 = h.clone()
    h2[0] += 1.0
    for ref_kv, moves in ((True, True), (False, False)):
        proc = RefKVAttnProcessor(ref_kv=ref_kv)
        delta = (proc(attn, h, num_views=8)[3] - proc(attn, h2, num_views=8)[3]).abs().max().item()
        assert (delta > 1e-4) is moves


def test_reference_mask_is_forced_empty(tiny):
    g = torch.Generator().manual_seed(0)
    views = torch.rand(1, 8, 3, 32, 32, generator=g) * 2 - 1
    masks = (torch.rand(1, 8, 1, 32, 32, generator=g) > 0.5).float()
    losses = []
    for m0 in (0.0, 1.0):
        masks[:, 0] = m0
        batch = {"targets": views, "inputs": views, "masks": masks, "prompts": ["a photo of a chair"]}
        with torch.no_grad():
            losses.append(diffusion_loss(tiny["unet"], tiny["vae"], tiny["text_encoder"], tiny["tokenizer"],
                                         tiny["scheduler"], batch, torch.Generator().manual_seed(3)).item())
    assert losses[0] == losses[1]


def test_the_masked_weight_counts_missing_latents_more():
    """masked_mse: the plain MSE at weight 1; at weight w a weighted mean with the missing positions w times."""
    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(2, 8, 4, 6, 6, generator=g), torch.randn(2, 8, 4, 6, 6, generator=g)
    mask = (torch.rand(2, 8, 1, 6, 6, generator=g) > 0.8).float()
    torch.testing.assert_close(masked_mse(pred, target, mask), torch.nn.functional.mse_loss(pred, target))
    err = (pred - target) ** 2
    hole, known = err[mask.expand_as(err) > 0], err[mask.expand_as(err) == 0]
    expected = (10 * hole.sum() + known.sum()) / (10 * hole.numel() + known.numel())
    torch.testing.assert_close(masked_mse(pred, target, mask, 10.0), expected)
    in_holes = target + mask * 1.0  # errors only where latents are missing
    assert masked_mse(in_holes, target, mask, 10.0) > 2 * masked_mse(in_holes, target, mask)


def test_parameter_counts_of_presets():
    tiny, sd = count_parameters(load_model_config("tiny")), count_parameters(load_model_config("sd15"))
    assert 1.0e6 < tiny["unet"] < 3.0e6
    assert round(sd["unet_spatial"] / 1e6, 1) == 859.5 and round(sd["unet_motion_modules"] / 1e6, 1) == 417.1
    assert round(sd["vae"] / 1e6, 1) == 83.7 and round(sd["text_encoder"] / 1e6, 1) == 123.1
