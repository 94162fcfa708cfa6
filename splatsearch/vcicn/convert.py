"""Convert an MVInpainter-O checkpoint (the paper's initialisation, V.B) to a VCICN diffusers folder.

MVInpainter saves accelerate/DeepSpeed state (``pytorch_model/mp_rank_00_model_states.pt``, weights
under ``module``) of an AnimateDiff-style UNet with peft LoRA on the spatial attention. Conversion:
1. merge LoRA: ``W = base_layer.W + (alpha / r) B A``;
2. rename AnimateDiff motion modules to diffusers' (as diffusers'
   ``convert_animatediff_motion_module_to_diffusers.py``): drop ``.temporal_transformer``,
   ``attention_blocks.i`` -> ``attn{i+1}``, ``norms.i`` -> ``norm{i+1}``, ``ff_norm`` -> ``norm3``;
3. drop what UNetMotionModel has no slot for: the sinusoidal ``pos_encoder`` buffers (recomputed),
   flow grouping (``flow_*``, not used by SplatSearch) and the cross-view PE (``view_abs_pe*``,
   ``pe_scale``); they are listed in the report, never silently lost.
VAE, text encoder and tokenizer (frozen in MVInpainter) come from the base pipeline.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import torch

LORA_A = re.compile(r"^(?P<module>.+)\.lora_A(?:\.(?P<adapter>[^.]+))?\.weight$")
DROPPED = {"pos_encoder": re.compile(r"\.pos_encoder\."), "flow grouping": re.compile(r"(^|\.)flow_"),
           "cross-view PE": re.compile(r"(^|\.)(view_abs_pe|pe_scale)")}
RECOMPUTED = re.compile(r"\.pos_embed\.pe$")  # diffusers' sinusoidal buffers: not in MVInpainter's dict
MOTION_RENAMES = ((".temporal_transformer", ""), (".attention_blocks.0", ".attn1"), (".attention_blocks.1", ".attn2"),
                  (".norms.0", ".norm1"), (".norms.1", ".norm2"), (".ff_norm", ".norm3"))


@dataclass
class ConversionReport:
    loaded: int = 0
    lora_merged: int = 0
    missing: list[str] = field(default_factory=list)      # our keys the checkpoint did not provide (kept from base)
    unexpected: list[str] = field(default_factory=list)   # converted keys our model has no slot for
    dropped: dict[str, list[str]] = field(default_factory=dict)  # by reason
    widened: list[str] = field(default_factory=list)  # tensors zero-padded to the model's shape (conv_in)

    def summary(self) -> str:
        """The counts, then up to 20 missing and 20 unexpected keys, one per line."""
        lines = [f"loaded {self.loaded} tensors ({self.lora_merged} LoRA-merged)",
                 f"missing (kept from the base model): {len(self.missing)}",
                 f"unexpected (ignored): {len(self.unexpected)}"]
        lines += [f"dropped ({why}): {len(keys)}" for why, keys in self.dropped.items() if keys]
        lines += [f"widened: {w}" for w in self.widened]
        lines += [f"  missing: {k}" for k in self.missing[:20]] + [f"  unexpected: {k}" for k in self.unexpected[:20]]
        return "\n".join(lines)


def load_mvinpainter_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Weights of an MVInpainter checkpoint folder (accelerate/DeepSpeed), ``.pt``/``.bin`` or ``.safetensors``.

    Args:
        path: the checkpoint folder (``pytorch_model/mp_rank_00_model_states.pt`` and the like) or file.

    Returns:
        The tensors by name, unwrapped from ``module`` / ``state_dict`` / ``model`` and without the
        ``module.`` / ``unet.`` prefixes (non-tensor entries dropped).

    Raises:
        FileNotFoundError: no checkpoint at ``path``.
    """
    p = Path(path)
    if p.is_dir():
        candidates = [p / "pytorch_model" / "mp_rank_00_model_states.pt", p / "mp_rank_00_model_states.pt",
                      p / "pytorch_model.bin", p / "model.safetensors"]
        found = [c for c in candidates if c.is_file()]
        if not found:
            raise FileNotFoundError(f"{p} holds none of {[str(c.relative_to(p)) for c in candidates]}; pass the "
                                    "MVInpainter-O checkpoint folder (its accelerate save_state output) or the file")
        p = found[0]
    if not p.is_file():
        raise FileNotFoundError(f"MVInpainter checkpoint {p} does not exist")
    if p.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(p))
    else:
        state = torch.load(p, map_location="cpu", weights_only=False)
    for wrapper in ("module", "state_dict", "model"):
        if isinstance(state, dict) and isinstance(state.get(wrapper), dict):
            state = state[wrapper]
    return {k.removeprefix("module.").removeprefix("unet."): v for k, v in state.items() if torch.is_tensor(v)}


def convert_state_dict(state: dict[str, torch.Tensor], lora_alpha: float | None = None
                       ) -> tuple[dict[str, torch.Tensor], ConversionReport]:
    """MVInpainter/AnimateDiff names -> UNetMotionModel names (steps 1-3 of the module docstring).

    Args:
        state: the tensors by name (:func:`load_mvinpainter_state_dict`); not modified.
        lora_alpha: LoRA alpha (scale alpha / r); None means alpha = r (scale 1).

    Returns:
        The converted tensors by UNetMotionModel name, and a :class:`ConversionReport` with
        ``lora_merged`` and ``dropped`` filled.
    """
    report = ConversionReport(dropped={why: [] for why in DROPPED})
    state, report.lora_merged = _merge_lora(dict(state), lora_alpha)
    out = {}
    for key, value in state.items():
        why = next((w for w, pattern in DROPPED.items() if pattern.search(key)), None)
        if why is not None:
            report.dropped[why].append(key)
            continue
        if ".motion_modules." in key:
            for old, new in MOTION_RENAMES:
                key = key.replace(old, new)
        out[key] = value
    return out, report


def load_into_unet(unet: torch.nn.Module, converted: dict[str, torch.Tensor], report: ConversionReport) -> None:
    """Copy converted weights into ``unet`` (shapes checked); fills the report's missing / unexpected.

    Args:
        unet: the ``UNetMotionModel`` to load into (in place, non-strict).
        converted: tensors by name from :func:`convert_state_dict`.
        report: its report; ``missing``, ``unexpected`` and ``loaded`` are set.

    MVInpainter's ``conv_in`` (SD-inpainting's 9 input channels) into a UNet with more (``reference_latents``'
    13) is widened, the added channels weighted 0 (as :func:`~splatsearch.vcicn.build.widen_conv_in` does).

    Raises:
        ValueError: a tensor whose shape differs from the model's.
    """
    own = unet.state_dict()
    converted = dict(converted)
    w = converted.get("conv_in.weight")
    if w is not None and "conv_in.weight" in own and w.shape[1] < own["conv_in.weight"].shape[1] and \
            w.shape[0] == own["conv_in.weight"].shape[0]:  # MVInpainter's 9 inputs into --reference_latents' 13
        extra = own["conv_in.weight"].shape[1] - w.shape[1]
        converted["conv_in.weight"] = torch.cat([w, w.new_zeros(w.shape[0], extra, *w.shape[2:])], dim=1)
        report.widened = [f"conv_in.weight: {w.shape[1]} -> {w.shape[1] + extra} input channels, the added ones 0"]
    bad_shape = [k for k in converted if k in own and own[k].shape != converted[k].shape]
    if bad_shape:
        k = bad_shape[0]
        raise ValueError(f"{len(bad_shape)} tensors do not fit the model, e.g. {k}: checkpoint "
                         f"{tuple(converted[k].shape)} vs model {tuple(own[k].shape)}; is the base the sd15 preset?")
    result = unet.load_state_dict(converted, strict=False)
    report.missing = sorted(k for k in result.missing_keys if not RECOMPUTED.search(k))
    report.unexpected = sorted(result.unexpected_keys)
    report.loaded = len(converted) - len(report.unexpected)


def _merge_lora(state: dict, lora_alpha: float | None) -> tuple[dict, int]:
    merged = 0
    for key in [k for k in state if LORA_A.match(k)]:
        m = LORA_A.match(key)
        module, adapter = m["module"], f".{m['adapter']}" if m["adapter"] else ""
        a, b = state.pop(key), state.pop(f"{module}.lora_B{adapter}.weight")
        base = state.pop(f"{module}.base_layer.weight", None)
        if base is None:
            base = state.pop(f"{module}.weight")
        scale = 1.0 if lora_alpha is None else lora_alpha / a.shape[0]
        # in float32: MVInpainter saves fp16 (DeepSpeed), and the merged weight goes into an fp32 model
        state[f"{module}.weight"] = base.float() + scale * (b.float() @ a.float())
        if f"{module}.base_layer.bias" in state:
            state[f"{module}.bias"] = state.pop(f"{module}.base_layer.bias")
        merged += 1
    return state, merged


def convert_mvinpainter(checkpoint: str | Path, base, output_dir: str | Path,
                        lora_alpha: float | None = None) -> ConversionReport:
    """Load ``checkpoint`` into the UNet of ``base`` (a VCICNPipeline) and save the pipeline to ``output_dir``.

    Args:
        checkpoint: the MVInpainter-O checkpoint folder or file (:func:`load_mvinpainter_state_dict`).
        base: the ``VCICNPipeline`` whose UNet receives the weights (modified in place).
        output_dir: where the pipeline and ``conversion_report.txt`` are written.
        lora_alpha: LoRA alpha, as in :func:`convert_state_dict`.

    Returns:
        The :class:`ConversionReport`.

    Raises:
        ValueError: no tensor of the checkpoint matched the model.
    """
    converted, report = convert_state_dict(load_mvinpainter_state_dict(checkpoint), lora_alpha)
    load_into_unet(base.unet, converted, report)
    if report.loaded == 0:
        raise ValueError(f"no tensor of {checkpoint} matched the model; is it an MVInpainter-O checkpoint?")
    base.save_pretrained(output_dir)
    (Path(output_dir) / "conversion_report.txt").write_text(report.summary() + "\n")
    return report
