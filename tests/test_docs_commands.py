"""Every command the README and docs/ show in a ```bash block parses: its flags exist, its values fit them,
its presets exist, and every --set / --agent-set key is a key of the command's config (issue 25.7: a
documented `--set camera.width=640 camera.height=480` failed). The commands are not run here (the
README's two commands are, in test_quickstart and CI); what breaks a documented command's interface
fails here."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def documented_commands(text: str) -> list[str]:
    """The ``splatsearch`` and ``train/finetune.py`` command lines of a page's ```bash blocks: continuation
    lines joined, comments dropped, the block's own ``NAME="..."`` variables substituted; a line still
    holding a shell variable or a placeholder (``...``, ``<folder>``) is left out."""
    def expand(s: str, env: dict[str, str]) -> str:
        return re.sub(r"\$(\w+)", lambda v: env.get(v.group(1), v.group(0)), s)

    out = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        env: dict[str, str] = {}
        for line in re.sub(r"\s*\\\n\s*", " ", block).splitlines():
            line = line.split(" #", 1)[0].strip()
            if m := re.fullmatch(r'([A-Z_]+)="(.*)"', line):
                env[m.group(1)] = expand(m.group(2), env)
                continue
            line = expand(line, env)
            for part in re.split(r"&&|;|\|", line):
                part = part.strip()
                if (part.startswith("splatsearch ") or "train/finetune.py" in part) and "$" not in part \
                        and "..." not in part and "<" not in part:
                    out.append(part)
    return out


def inline_commands(text: str) -> list[str]:
    """Inline ``splatsearch ...`` code spans that are whole commands, not templates: no placeholder
    (an upper-case word such as DIR, ``{a,b}`` choices, ``[optional]`` parts, ``<x>``, ``...``, ``|``)."""
    spans = re.findall(r"`(splatsearch [^`]+)`", text)
    return [c for c in spans if not re.search(r"\b[A-Z]{1,}[A-Z0-9_]*\b|[{}\[\]<>|]|\.\.\.|\$", c)]


#: (page, command, whole): a bash block's command is whole; an inline span may name a command without its
#: required arguments (`splatsearch vcicn convert` turns ...), so those are not asked for.
COMMANDS = [(page.name, c, True) for page in PAGES for c in documented_commands(page.read_text())]
COMMANDS += [(page.name, c, False) for page in PAGES for c in inline_commands(page.read_text())
             if (page.name, c, True) not in COMMANDS]


def test_the_docs_show_commands():
    assert len(COMMANDS) > 20 and {"README.md", "bench.md", "vcicn.md", "paper_scale.md"} <= {p for p, *_ in COMMANDS}


def test_commands_are_extracted_with_their_variables():
    text = '```bash\nS="--config cpu_bench"\nsplatsearch navigate bench --agents a \\\n  --out o $S  # note\n```\n'
    assert documented_commands(text) == ["splatsearch navigate bench --agents a --out o --config cpu_bench"]


def _set_actions(parser):
    return {a.dest: a for a in parser._actions}


@pytest.mark.parametrize("page, command, whole", COMMANDS, ids=[f"{p}:{c[:70]}" for p, c, _ in COMMANDS])
def test_documented_command_parses_and_its_keys_exist(page, command, whole):
    argv = shlex.split(command)
    if "train/finetune.py" in command:
        from train.config import parse_args

        rest = argv[next(i for i, a in enumerate(argv) if a.endswith("train/finetune.py")) + 1:]
        if "--train_data" not in rest:
            rest += ["--train_data", "x.tar"]
        parse_args(rest)  # flags, values, the preset and its --set keys
        return
    from splatsearch.agents import load_agent_config
    from splatsearch.cli import build_parser
    from splatsearch.config import load_config

    parser = build_parser()
    sub = parser
    for word in argv[1:3]:  # the command's own parser, for its --set help (which names its config class)
        choices = next(a for a in sub._actions if hasattr(a, "choices") and isinstance(a.choices, dict))
        sub = choices.choices[word]
        if not any(hasattr(a, "choices") and isinstance(a.choices, dict) for a in sub._actions):
            break
    actions = _set_actions(sub)
    for a in actions.values():
        a.required = a.required and whole
    args = parser.parse_args(argv[1:])  # argparse: exit 2 on an unknown flag or a bad value
    if "overrides" in actions:
        helper = actions["overrides"].help
        load_config(helper.config_class(), helper.group, args.config, args.overrides)
    for agent in {getattr(args, "agent", None), *(getattr(args, "agents", "") or "").split(",")} - {None, "", "oracle"}:
        load_agent_config(agent, getattr(args, "agent_overrides", ()))
