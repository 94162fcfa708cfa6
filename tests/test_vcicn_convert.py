"""The MVInpainter-O converter on a checkpoint whose names and shapes follow MVInpainter's own model code.

The fixture is written from ewrfcas/MVInpainter (commit 323d7f6), not from our converter:
``models/animatediff/animatediff_unet_models.py`` (AnimateDiffModel: conv_in, time_embedding,
down/mid/up blocks, conv_norm_out, conv_out, ``flow_convs`` when ``enable_flow``),
``models/animatediff/unet_blocks.py`` (each block's ``resnets``, ``attentions``, ``motion_modules``,
``downsamplers``/``upsamplers``; no mid-block motion module), ``models/animatediff/attention.py``
(BasicTransformerBlock: attn1, norm1, attn2, norm2, ff, norm3, and with ``cross_view_pe`` a
``view_abs_pe_layer`` embedding and a ``pe_scale`` LayerScale ``gamma``),
``models/animatediff/motion_module.py`` (VanillaTemporalModule: ``temporal_transformer`` with
``attention_blocks``, ``norms``, ``ff``, ``ff_norm`` and a ``pos_encoder.pe`` buffer per attention
block, max_len 32 from ``configs/animatediff/inference-v3.yaml``) and ``test_removal.py`` (peft LoRA,
adapter "default", alpha = r, on to_q/to_k/to_v/to_out.0 of every spatial ``attentions`` module; the
weights are ``torch.load(.../pytorch_model/mp_rank_00_model_states.pt)["module"]``).
"""

import pytest
import torch

from splatsearch.vcicn.build import build_components
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.convert import convert_mvinpainter
from splatsearch.vcicn.pipeline import VCICNPipeline

#: The tiny preset without a mid-block motion module, as MVInpainter-O (motion_module_mid_block: false).
OVERRIDES = ["unet.use_motion_mid_block=false"]
CH, LAYERS, CROSS, RANK = (32, 64), 2, 32, 4


class MVInpainterState:
    """AnimateDiffModel's state dict for the tiny geometry, module by module as MVInpainter builds it."""

    def __init__(self, seed=0):
        self.g, self.state = torch.Generator().manual_seed(seed), {}

    def t(self, name, *shape):
        self.state[name] = torch.randn(*shape, generator=self.g)

    def linear(self, p, i, o, bias=True, lora=False):
        w = f"{p}.base_layer" if lora else p  # peft wraps the layer: base_layer + lora_A/B.default
        self.t(f"{w}.weight", o, i)
        if bias:
            self.t(f"{w}.bias", o)
        if lora:
            self.t(f"{p}.lora_A.default.weight", RANK, i)
            self.t(f"{p}.lora_B.default.weight", o, RANK)

    def conv(self, p, i, o, k):
        self.t(f"{p}.weight", o, i, k, k)
        self.t(f"{p}.bias", o)

    def norm(self, p, c):
        self.t(f"{p}.weight", c)
        self.t(f"{p}.bias", c)

    def attention(self, p, c, context, lora):
        for proj, i in (("to_q", c), ("to_k", context), ("to_v", context)):
            self.linear(f"{p}.{proj}", i, c, bias=False, lora=lora)
        self.linear(f"{p}.to_out.0", c, c, lora=lora)

    def feed_forward(self, p, c):
        self.linear(f"{p}.net.0.proj", c, 8 * c)  # GEGLU: 2 x 4c
        self.linear(f"{p}.net.2", 4 * c, c)

    def resnet(self, p, i, o):
        self.norm(f"{p}.norm1", i)
        self.conv(f"{p}.conv1", i, o, 3)
        self.linear(f"{p}.time_emb_proj", 4 * CH[0], o)
        self.norm(f"{p}.norm2", o)
        self.conv(f"{p}.conv2", o, o, 3)
        if i != o:
            self.conv(f"{p}.conv_shortcut", i, o, 1)

    def spatial(self, p, c):  # Transformer3DModel, 1 BasicTransformerBlock with cross_view_pe
        self.norm(f"{p}.norm", c)
        self.conv(f"{p}.proj_in", c, c, 1)
        b = f"{p}.transformer_blocks.0"
        self.attention(f"{b}.attn1", c, c, lora=True)
        self.norm(f"{b}.norm1", c)
        self.attention(f"{b}.attn2", c, CROSS, lora=True)
        self.norm(f"{b}.norm2", c)
        self.feed_forward(f"{b}.ff", c)
        self.norm(f"{b}.norm3", c)
        self.t(f"{b}.view_abs_pe_layer.weight", 2, c // 2)
        self.t(f"{b}.pe_scale.gamma", c)
        self.conv(f"{p}.proj_out", c, c, 1)

    def motion(self, p, c):  # VanillaTemporalModule, 1 block of two Temporal_Self attentions
        tt = f"{p}.temporal_transformer"
        self.norm(f"{tt}.norm", c)
        self.linear(f"{tt}.proj_in", c, c)
        b = f"{tt}.transformer_blocks.0"
        for k in (0, 1):
            self.attention(f"{b}.attention_blocks.{k}", c, c, lora=False)
            self.t(f"{b}.attention_blocks.{k}.pos_encoder.pe", 1, 32, c)
            self.norm(f"{b}.norms.{k}", c)
        self.feed_forward(f"{b}.ff", c)
        self.norm(f"{b}.ff_norm", c)
        self.linear(f"{tt}.proj_out", c, c)

    def build(self) -> dict:
        self.conv("conv_in", 9, CH[0], 3)
        self.linear("time_embedding.linear_1", CH[0], 4 * CH[0])
        self.linear("time_embedding.linear_2", 4 * CH[0], 4 * CH[0])
        out = CH[0]
        for i, cross in enumerate((True, False)):  # CrossAttnDownBlock3D, DownBlock3D
            inp, out = out, CH[i]
            for j in range(LAYERS):
                self.resnet(f"down_blocks.{i}.resnets.{j}", inp if j == 0 else out, out)
                if cross:
                    self.spatial(f"down_blocks.{i}.attentions.{j}", out)
                self.motion(f"down_blocks.{i}.motion_modules.{j}", out)
            if i < len(CH) - 1:
                self.conv(f"down_blocks.{i}.downsamplers.0.conv", out, out, 3)
        self.spatial("mid_block.attentions.0", CH[-1])
        for j in (0, 1):
            self.resnet(f"mid_block.resnets.{j}", CH[-1], CH[-1])
        rev, prev = CH[::-1], CH[-1]
        for i, cross in enumerate((False, True)):  # UpBlock3D, CrossAttnUpBlock3D
            out, skip_in = rev[i], rev[min(i + 1, len(CH) - 1)]
            for j in range(LAYERS + 1):
                skip = skip_in if j == LAYERS else out
                self.resnet(f"up_blocks.{i}.resnets.{j}", (prev if j == 0 else out) + skip, out)
                if cross:
                    self.spatial(f"up_blocks.{i}.attentions.{j}", out)
                self.motion(f"up_blocks.{i}.motion_modules.{j}", out)
            if i < len(CH) - 1:
                self.conv(f"up_blocks.{i}.upsamplers.0.conv", out, out, 3)
            prev = out
        self.norm("conv_norm_out", CH[0])
        self.conv("conv_out", CH[0], 4, 3)
        self.t("flow_convs.encoder.0.weight", 8, 2, 3, 3)  # the flow encoder: no slot in UNetMotionModel
        return self.state


def _save(state, root):
    path = root / "checkpoint-2000" / "pytorch_model" / "mp_rank_00_model_states.pt"
    path.parent.mkdir(parents=True)
    torch.save({"module": state, "global_steps": 2000}, path)
    return path.parents[1]


def _base():
    return VCICNPipeline(**build_components(load_model_config("tiny", OVERRIDES)))


def test_converts_a_checkpoint_with_mvinpainter_names(tmp_path):
    state = MVInpainterState().build()
    report = convert_mvinpainter(_save(state, tmp_path), _base(), tmp_path / "out")
    spatial = sum(k.endswith("transformer_blocks.0.norm1.weight") and "attentions" in k for k in state)
    motion = sum(k.endswith("temporal_transformer.norm.weight") for k in state)
    assert report.missing == [] and report.unexpected == []  # every slot filled, every tensor placed
    assert report.lora_merged == 8 * spatial  # q, k, v, out of attn1 and attn2
    assert len(report.dropped["pos_encoder"]) == 2 * motion and report.dropped["flow grouping"] == [
        "flow_convs.encoder.0.weight"]
    assert len(report.dropped["cross-view PE"]) == 2 * spatial
    got = VCICNPipeline.from_pretrained(tmp_path / "out").unet.state_dict()
    theirs = "up_blocks.1.motion_modules.2.temporal_transformer.transformer_blocks.0."
    ours = "up_blocks.1.motion_modules.2.transformer_blocks.0."
    for a, b in (("attention_blocks.0.to_q.weight", "attn1.to_q.weight"), ("attention_blocks.1.to_q.weight",
                 "attn2.to_q.weight"), ("norms.0.weight", "norm1.weight"), ("norms.1.weight", "norm2.weight"),
                 ("ff_norm.weight", "norm3.weight")):
        torch.testing.assert_close(got[ours + b], state[theirs + a])
    torch.testing.assert_close(got["down_blocks.0.motion_modules.1.proj_out.bias"],
                               state["down_blocks.0.motion_modules.1.temporal_transformer.proj_out.bias"])
    out = "up_blocks.1.attentions.2.transformer_blocks.0.attn1.to_out.0"  # LoRA merged, W = W0 + B A
    torch.testing.assert_close(got[f"{out}.weight"], state[f"{out}.base_layer.weight"]
                               + state[f"{out}.lora_B.default.weight"] @ state[f"{out}.lora_A.default.weight"])
    torch.testing.assert_close(got[f"{out}.bias"], state[f"{out}.base_layer.bias"])


def test_reports_missing_keys_and_rejects_bad_paths(tmp_path):
    state = {k: v for k, v in MVInpainterState().build().items() if not k.startswith("conv_in")}
    torch.save({"module": state}, tmp_path / "mp_rank_00_model_states.pt")
    base = _base()
    report = convert_mvinpainter(tmp_path, base, tmp_path / "out")
    assert report.missing == ["conv_in.bias", "conv_in.weight"]
    with pytest.raises(FileNotFoundError, match="MVInpainter-O checkpoint folder"):
        convert_mvinpainter(tmp_path / "out" / "unet", base, tmp_path / "out2")


def test_an_fp16_checkpoint_merges_lora_in_float32(tmp_path):
    """MVInpainter saves its DeepSpeed state in fp16: W0 + B A is formed and kept in float32 (the model's dtype),
    not rounded back to fp16 first."""
    state = {k: v.half() for k, v in MVInpainterState().build().items()}
    convert_mvinpainter(_save(state, tmp_path), _base(), tmp_path / "out")
    got = VCICNPipeline.from_pretrained(tmp_path / "out").unet.state_dict()
    out = "up_blocks.1.attentions.2.transformer_blocks.0.attn1.to_out.0"
    want = state[f"{out}.base_layer.weight"].float() + \
        state[f"{out}.lora_B.default.weight"].float() @ state[f"{out}.lora_A.default.weight"].float()
    torch.testing.assert_close(got[f"{out}.weight"], want, rtol=1e-6, atol=1e-7)
    assert not torch.equal(want.half().float(), want)  # fp16 rounding would have changed it


def test_conv_in_is_widened_for_a_model_with_reference_latents(tmp_path):
    """MVInpainter's conv_in has SD-inpainting's 9 input channels; a VCICN with --reference_latents has 13: the
    checkpoint's 9 are loaded and the 4 more start at 0, so the model predicts what MVInpainter-O did."""
    state = MVInpainterState().build()
    base = VCICNPipeline(**build_components(load_model_config("tiny", [*OVERRIDES, "reference_latents=true"])))
    report = convert_mvinpainter(_save(state, tmp_path), base, tmp_path / "out")
    w = VCICNPipeline.from_pretrained(tmp_path / "out").unet.state_dict()["conv_in.weight"]
    assert w.shape[1] == 13 and report.widened and report.missing == [] and report.unexpected == []
    torch.testing.assert_close(w[:, :9], state["conv_in.weight"])
    assert not w[:, 9:].any()
