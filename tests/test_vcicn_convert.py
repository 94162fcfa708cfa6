"""The MVInpainter-O converter on a state dict with MVInpainter's key names, built here."""

import re

import pytest
import torch

from splatsearch.vcicn.build import build_components
from splatsearch.vcicn.config import load_model_config
from splatsearch.vcicn.convert import convert_mvinpainter
from splatsearch.vcicn.pipeline import VCICNPipeline


def _mvinpainter_names(key: str) -> str:
    """Our diffusers name -> the AnimateDiff name MVInpainter's UNet uses (inverse of the converter)."""
    if ".motion_modules." not in key:
        return key
    key = re.sub(r"(motion_modules\.\d+)\.", r"\1.temporal_transformer.", key)
    for ours, theirs in ((".attn1", ".attention_blocks.0"), (".attn2", ".attention_blocks.1"),
                         (".norm1", ".norms.0"), (".norm2", ".norms.1"), (".norm3", ".ff_norm")):
        key = key.replace(ours, theirs)
    return key


def _fake_checkpoint(tmp_path, unet):
    """An accelerate/DeepSpeed dump: LoRA on one spatial projection, flow and cross-view PE extras."""
    state = {_mvinpainter_names(k): v.clone() for k, v in unet.state_dict().items() if not k.endswith("pos_embed.pe")}
    q = "down_blocks.0.attentions.0.transformer_blocks.0.attn1.to_q"
    lora_a, lora_b = torch.randn(4, state[f"{q}.weight"].shape[1]), torch.randn(state[f"{q}.weight"].shape[0], 4)
    state[f"{q}.base_layer.weight"] = state.pop(f"{q}.weight") - lora_b @ lora_a  # merged = the original
    state[f"{q}.lora_A.default.weight"], state[f"{q}.lora_B.default.weight"] = lora_a, lora_b
    mm = next(k for k in state if "temporal_transformer" in k and k.endswith("attention_blocks.0.to_q.weight"))
    state[mm.replace("to_q.weight", "pos_encoder.pe")] = torch.zeros(1, 32, 32)
    state["flow_convs.0.weight"], state["view_abs_pe_layer.weight"] = torch.zeros(3), torch.zeros(3)
    path = tmp_path / "checkpoint-2000" / "pytorch_model" / "mp_rank_00_model_states.pt"
    path.parent.mkdir(parents=True)
    torch.save({"module": state, "global_steps": 2000}, path)
    return path.parents[1]


def test_converts_mvinpainter_names_merges_lora_and_reports(tmp_path):
    torch.manual_seed(0)
    source = build_components(load_model_config("tiny"))["unet"]
    ckpt = _fake_checkpoint(tmp_path, source)
    torch.manual_seed(1)
    base = VCICNPipeline(**build_components(load_model_config("tiny")))
    report = convert_mvinpainter(ckpt, base, tmp_path / "out")
    assert report.missing == [] and report.unexpected == [] and report.lora_merged == 1
    assert report.dropped["flow grouping"] == ["flow_convs.0.weight"]
    assert report.dropped["cross-view PE"] == ["view_abs_pe_layer.weight"] and len(report.dropped["pos_encoder"]) == 1
    loaded = VCICNPipeline.from_pretrained(tmp_path / "out").unet.state_dict()
    for k, v in source.state_dict().items():
        torch.testing.assert_close(loaded[k], v, rtol=1e-5, atol=1e-5)
    assert "missing (kept from the base model): 0" in (tmp_path / "out" / "conversion_report.txt").read_text()


def test_reports_missing_keys_and_rejects_bad_paths(tmp_path):
    source = build_components(load_model_config("tiny"))["unet"]
    state = {_mvinpainter_names(k): v for k, v in source.state_dict().items() if "conv_in" not in k}
    torch.save({"module": state}, tmp_path / "mp_rank_00_model_states.pt")
    base = VCICNPipeline(**build_components(load_model_config("tiny")))
    report = convert_mvinpainter(tmp_path, base, tmp_path / "out")
    assert report.missing == ["conv_in.bias", "conv_in.weight"]
    with pytest.raises(FileNotFoundError, match="MVInpainter-O checkpoint folder"):
        convert_mvinpainter(tmp_path / "out" / "unet", base, tmp_path / "out2")
