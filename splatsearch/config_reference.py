"""The configuration reference: every key of every preset group, with its type, default, one line of meaning
and whether the paper chose its value, written from the config dataclasses themselves.

A key's meaning is its field's ``help`` metadata (the trainer's flags), else the comment on its line, else
the comment lines just above it. The groups come from the entry-point group ``splatsearch.configs``
(pyproject.toml), so the library names no application; ``splatsearch config reference`` writes the page.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import io
import json
import re
import textwrap
import tokenize
import typing
from functools import cache
from pathlib import Path

#: The entry-point group naming each preset group's dataclass (``configs/<group>/``).
CONFIGS_ENTRY_POINTS = "splatsearch.configs"


def config_groups() -> dict[str, type]:
    """Preset group -> its config dataclass, in the groups' name order."""
    from importlib.metadata import entry_points

    return {e.name: e.load() for e in sorted(entry_points(group=CONFIGS_ENTRY_POINTS), key=lambda e: e.name)}


@cache
def _comments(cls: type) -> dict[str, str]:
    """Field name -> the comment on its line in ``cls``'s source, else the comment lines just above it."""
    lines, _ = inspect.getsourcelines(cls)
    src = textwrap.dedent("".join(lines))
    comment = {t.start[0]: t.string.lstrip("#").strip() for t in tokenize.generate_tokens(io.StringIO(src).readline)
               if t.type == tokenize.COMMENT}
    text = src.splitlines()
    out = {}
    for i, line in enumerate(text, 1):
        m = re.match(r"\s*(\w+)\s*:", line)
        if not m or line.lstrip().startswith("#"):
            continue
        above, j = [], i - 1
        while j in comment and text[j - 1].lstrip().startswith("#"):
            above.insert(0, comment[j])
            j -= 1
        said = comment.get(i) or " ".join(above)
        out.setdefault(m.group(1), said)
    return out


def meaning(cls: type, f: dataclasses.Field) -> str:
    """One line saying what field ``f`` of ``cls`` sets ('' where its code says nothing)."""
    return " ".join((f.metadata.get("help") or _comments(cls).get(f.name, "")).split())


def chosen_by(text: str) -> str:
    """Whose value a meaning line says it is: the paper's, Habitat's, MVInpainter's, or ours (the rest)."""
    low = text.lower()
    if low.startswith("ours") or "(ours" in low:
        return "ours"
    if re.search(r"\bpaper\b|\beq\. ?\d|\biv\.[a-e]\b", low) and "not given in the paper" not in low:
        return "paper"
    if "habitat" in low:
        return "Habitat"
    if "mvinpainter" in low:
        return "MVInpainter"
    return "ours"


def _type_name(tp) -> str:
    return re.sub(r"\b(typing|builtins)\.", "", tp.__name__ if isinstance(tp, type) else str(tp))


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "required"
    return json.dumps(list(value) if isinstance(value, tuple) else value)


def rows(cls: type, groups: dict[str, type], prefix: str = ""):
    """(key, type, default, meaning, chosen by) of every field of ``cls``, nested configs flattened; a
    nested config that is a group of its own is one row pointing at it."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, key = hints[f.name], prefix + f.name
        if dataclasses.is_dataclass(tp):
            own = next((g for g, c in groups.items() if c is tp), None)
            if own is not None:
                yield key, tp.__name__, "-", f"the {own} group: see [{own}](#{own})", "-"
            else:
                yield from rows(tp, groups, key + ".")
            continue
        said = meaning(cls, f)
        yield key, _type_name(tp), _default(f), said, chosen_by(said) if said else ""


def undocumented(groups: dict[str, type] | None = None) -> list[str]:
    """The ``group.key`` of every field whose code says nothing of it."""
    groups = groups or config_groups()
    return [f"{g}.{r[0]}" for g, cls in groups.items() for r in rows(cls, groups) if not r[3]]


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def reference_markdown(groups: dict[str, type] | None = None) -> str:
    """docs/configuration.md: a section per preset group, a row per key."""
    groups = groups or config_groups()
    lines = ["# Configuration reference", "",
             "Every key of every preset group (`configs/<group>/*.yaml`, `--config`, `--set key=value`), written",
             "from the config dataclasses by `splatsearch config reference --out docs/configuration.md` (a test",
             "fails when it is stale or a key lacks its line). *Default*: the dataclass's; a group's presets",
             "(`default.yaml` and the others) state what they change. *Chosen by*: the paper, Habitat or",
             "MVInpainter where the key's line says so, else ours.", "",
             "Groups: " + ", ".join(f"[{g}](#{g})" for g in groups), ""]
    for group, cls in groups.items():
        module = cls.__module__
        lines += [f"## {group}", "", f"`{module}.{cls.__name__}`; presets in `configs/{group}/`.", "",
                  "| key | type | default | meaning | chosen by |", "|---|---|---|---|---|"]
        lines += [f"| `{k}` | {_cell(t)} | `{_cell(d)}` | {_cell(m)} | {c} |" for k, t, d, m, c in rows(cls, groups)]
        lines.append("")
    return "\n".join(lines)


def reference(args: argparse.Namespace) -> int:
    from .atomic import atomic_write_text
    from .errors import UserError

    missing = undocumented()
    if missing:
        raise UserError(f"{len(missing)} config keys say nothing of themselves ({', '.join(missing[:5])}...): "
                        "give each a comment on its line")
    text = reference_markdown()
    if args.out:
        atomic_write_text(Path(args.out), text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def register_config(sub) -> None:
    p = sub.add_parser("config", help="the configuration's reference")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    r = actions.add_parser("reference", help="every key of every preset group: type, default, meaning, chosen by")
    r.add_argument("--out", default=None, help="write the page here (e.g. docs/configuration.md); default: print")
    r.set_defaults(func=reference)
