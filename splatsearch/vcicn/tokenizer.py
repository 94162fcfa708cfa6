"""A CLIP tokenizer built locally (no download) for the tiny preset.

Its vocabulary is CLIP's byte alphabet, each byte also as a word end (``a</w>``), and no merges: a
character-level BPE that tokenizes any prompt. It is a real ``CLIPTokenizer``, so it saves and loads
with the pipeline (``tokenizer/``) like SD's.
"""

from __future__ import annotations

from transformers import CLIPTokenizer

BOS, EOS = "<|startoftext|>", "<|endoftext|>"


def _byte_alphabet() -> list[str]:
    """The 256 printable stand-ins of GPT-2/CLIP byte-level BPE, in byte order."""
    printable = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) \
        + list(range(ord("®"), ord("ÿ") + 1))
    codes, extra = list(printable), 0
    for b in range(256):
        if b not in printable:
            printable.append(b)
            codes.append(256 + extra)
            extra += 1
    return [chr(c) for _, c in sorted(zip(printable, codes))]


def build_char_tokenizer(model_max_length: int = 77) -> CLIPTokenizer:
    """Character-level ``CLIPTokenizer``: 514 ids (256 bytes, 256 word ends, BOS, EOS).

    Args:
        model_max_length: the padded / truncated sequence length (the text encoder's max positions).

    Returns:
        The tokenizer.
    """
    chars = _byte_alphabet()
    tokens = chars + [c + "</w>" for c in chars] + [BOS, EOS]
    vocab = {t: i for i, t in enumerate(tokens)}
    return CLIPTokenizer(vocab=vocab, merges=[], model_max_length=model_max_length)
