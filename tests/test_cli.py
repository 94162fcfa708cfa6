"""The command line as a new user meets it: help on every command, working ``--set`` examples, one-line
errors and Ctrl-C."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys

import pytest

from splatsearch.cli import INTERRUPTED, build_parser, main
from splatsearch.config import load_config
from train.config import TrainConfig
from train.config import build_parser as train_parser


def _parsers(parser: argparse.ArgumentParser, path=("splatsearch",)):
    """(command path, parser) for the parser and every subcommand below it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


ALL = list(_parsers(build_parser())) + [(("train/finetune.py",), train_parser())]
IDS = [" ".join(p) for p, _ in ALL]


@pytest.mark.parametrize("path,parser", ALL, ids=IDS)
def test_help_formats_and_every_option_says_what_it_is(path, parser):
    text = parser.format_help()  # argparse %-formats every help string here
    assert "usage:" in text
    bare = [a.option_strings for a in parser._actions
            if a.option_strings and a.help is not argparse.SUPPRESS and not (a.help or "").strip()]
    assert not bare, f"{' '.join(path)}: options without help: {bare}"


@pytest.mark.parametrize("path,parser", [(p, q) for p, q in ALL if "--set" in q._option_string_actions],
                         ids=[i for i, (p, q) in zip(IDS, ALL) if "--set" in q._option_string_actions])
def test_the_set_example_in_help_is_a_real_key(path, parser):
    action = parser._option_string_actions["--set"]
    example = re.search(r"e\.g\. --set (\S+?=\S+?);", re.sub(r"\s+", " ", parser.format_help())).group(1)
    if path == ("train/finetune.py",):
        cls, group, preset = TrainConfig, "train", None
    else:
        cls, group, preset = action.help.config_class(), action.help.group, action.help.preset
    load_config(cls, group, preset, [example])  # raises ConfigError on an unknown key


def test_help_exits_zero_from_the_console(tmp_path):
    run = subprocess.run([sys.executable, "-m", "splatsearch.cli", "navigate", "--help"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "95% intervals" in re.sub(r"\s+", " ", run.stdout) and "Traceback" not in run.stderr  # as wrapped


def test_agent_help_lists_every_preset():
    from navigate.commands import agent_names

    run = [q for p, q in ALL if p[1:] == ("navigate", "run")][0]
    text = re.sub(r"\s+", " ", run.format_help())
    for name in agent_names():
        assert name in text


def test_ctrl_c_prints_one_line_and_exits_130(monkeypatch, capsys):
    import datagen.commands

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(datagen.commands, "check", interrupted)
    assert main(["datagen", "check", "nowhere"]) == 130
    err = capsys.readouterr().err
    assert err == INTERRUPTED + "\n"


def test_a_user_error_is_one_line_and_exit_2_and_a_bug_keeps_its_traceback(tmp_path, capsys, monkeypatch):
    import datagen.commands

    assert main(["episodes", "generate", "--split", "nosuch", "--scenes", "0:1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("splatsearch: error: unknown split 'nosuch'") and err.count("\n") == 1

    def bug(args):
        raise ValueError("an internal invariant broke")

    monkeypatch.setattr(datagen.commands, "check", bug)
    with pytest.raises(ValueError, match="internal invariant"):
        main(["datagen", "check", "nowhere"])


@pytest.mark.parametrize("argv", [
    ["navigate", "run", "--episodes", "e", "--out", "o", "--limit", "0"],
    ["navigate", "run", "--episodes", "e", "--out", "o", "--limit", "-1"],  # was Python's slice: all but the last
    ["navigate", "bench", "--episodes", "e", "--out", "o", "--limit", "0"],
    ["navigate", "bench", "--episodes", "e", "--out", "o", "--num-workers", "0"],
    ["eval", "inpaint", "--data", "d", "--out", "o", "--limit", "0"],
    ["episodes", "generate", "--split", "val", "--scenes", "0:1", "--out", "o", "--per-scene", "0"],
    ["datagen", "harvest", "--split", "train", "--scenes", "0:1", "--out", "o", "--num-workers", "-2"],
    ["navigate", "run", "--episodes", "e", "--out", "o", "--limit", "two"],
])
def test_every_count_is_a_positive_integer(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert "must be a positive integer" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_version(capsys):
    import splatsearch

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"splatsearch {splatsearch.__version__}\n"
