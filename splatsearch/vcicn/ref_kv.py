"""Ref-KV attention (MVInpainter, the VCICN's reference conditioning of paper IV.D).

In every *spatial* self-attention (``attn1`` of the UNet's transformer blocks, not the motion
modules) each view's keys and values are concatenated with those of view 0, the unmasked robot
observation, so every view can copy appearance from the reference. It adds no parameters, so SD /
MVInpainter weights load unchanged. The number of views reaches the processor through
``cross_attention_kwargs={"num_views": F}``; without it (a plain ``UNetMotionModel`` call) the
processor is ordinary attention.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from diffusers.models.attention_processor import Attention


class RefKVAttnProcessor:
    """Scaled-dot-product attention with optional Ref-KV; accepts (and may ignore) ``num_views``.

    ``ref_kv=False`` is plain attention: installed on the cross-attentions (``attn2``), which receive
    the same ``cross_attention_kwargs``, and used to switch Ref-KV off.
    """

    def __init__(self, ref_kv: bool = True):
        """A processor with Ref-KV on or off.

        Args:
            ref_kv: concatenate view 0's keys and values in self-attention (False: plain attention).
        """
        self.ref_kv = ref_kv

    def __call__(self, attn: Attention, hidden_states: torch.Tensor,  # (B*F, L, C) or (B*F, C, h, w)
                 encoder_hidden_states: torch.Tensor | None = None, attention_mask: torch.Tensor | None = None,
                 temb: torch.Tensor | None = None, num_views: int | None = None) -> torch.Tensor:
        """Run one diffusers ``Attention`` block: Ref-KV in self-attention when ``ref_kv`` and ``num_views``.

        Args:
            attn: the attention module (its projections and norms are used).
            hidden_states: [B*F, L, C] tokens or [B*F, C, h, w] features; each sequence's F views adjacent.
            encoder_hidden_states: [B*F, L', D] cross-attention context; None for self-attention.
            attention_mask: optional attention mask, as diffusers' processors take it.
            temb: unused (diffusers' processor signature).
            num_views: F; None disables Ref-KV.

        Returns:
            The attention output, the shape of ``hidden_states``.
        """
        residual = hidden_states
        spatial_shape = None
        if hidden_states.ndim == 4:
            n, c, h, w = hidden_states.shape
            spatial_shape = (n, c, h, w)
            hidden_states = hidden_states.view(n, c, h * w).transpose(1, 2)
        if attn.group_norm is not None:
            hidden_states = attn.group_norm(hidden_states.transpose(1, 2)).transpose(1, 2)
        batch, length, _ = hidden_states.shape

        context = hidden_states if encoder_hidden_states is None else encoder_hidden_states
        if encoder_hidden_states is not None and attn.norm_cross:
            context = attn.norm_encoder_hidden_states(context)
        query, key, value = attn.to_q(hidden_states), attn.to_k(context), attn.to_v(context)  # (B*F, L, C)
        if self.ref_kv and num_views and encoder_hidden_states is None:
            key, value = _with_reference(key, num_views), _with_reference(value, num_views)  # (B*F, 2L, C)

        heads, head_dim = attn.heads, key.shape[-1] // attn.heads
        query, key, value = (x.view(batch, -1, heads, head_dim).transpose(1, 2) for x in (query, key, value))
        if attn.norm_q is not None:
            query, key = attn.norm_q(query), attn.norm_k(key)
        if attention_mask is not None:
            attention_mask = attn.prepare_attention_mask(attention_mask, length, batch)
            attention_mask = attention_mask.view(batch, heads, -1, attention_mask.shape[-1])
        out = F.scaled_dot_product_attention(query, key, value, attn_mask=attention_mask)  # (B*F, heads, L, d)
        out = out.transpose(1, 2).reshape(batch, -1, heads * head_dim).to(query.dtype)
        out = attn.to_out[1](attn.to_out[0](out))
        if spatial_shape is not None:
            out = out.transpose(-1, -2).reshape(spatial_shape)
        if attn.residual_connection:
            out = out + residual
        return out / attn.rescale_output_factor


def _with_reference(x: torch.Tensor, num_views: int) -> torch.Tensor:
    """(B*F, L, C) -> (B*F, 2L, C): each view's tokens followed by view 0's tokens of its sequence."""
    bf, length, c = x.shape
    seq = x.view(bf // num_views, num_views, length, c)
    ref = seq[:, :1].expand(-1, num_views, -1, -1)
    return torch.cat([seq, ref], dim=2).view(bf, 2 * length, c)


def set_ref_kv(unet: torch.nn.Module, enabled: bool = True) -> None:
    """Install Ref-KV on spatial ``attn1`` (``enabled``) and plain view-aware attention elsewhere.

    Motion-module attention keeps diffusers' default processor (it never gets ``num_views``).

    Args:
        unet: the ``UNetMotionModel`` (its processors are replaced in place).
        enabled: Ref-KV on (True) or plain attention on the spatial ``attn1`` too (False).
    """
    processors = {}
    for name, proc in unet.attn_processors.items():
        if "motion_modules" in name:
            processors[name] = proc
        else:
            processors[name] = RefKVAttnProcessor(ref_kv=enabled and name.endswith("attn1.processor"))
    unet.set_attn_processor(dict(processors))  # set_attn_processor consumes its dict: pass a copy
