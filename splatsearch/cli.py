"""The ``splatsearch`` console script.

Each command group lives with the package it drives and exposes ``register(subparsers)``; this
module only lists them by dotted name, so importing the library never imports the applications.
Command modules keep heavy imports (torch, diffusers, moderngl) inside their handlers, so
``--help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from . import __version__
from .errors import UserError

#: The entry-point group through which each application registers its commands (pyproject.toml): a
#: ``register_<group>(subparsers)`` of its ``commands.py``, so that the library names no application.
COMMANDS_ENTRY_POINTS = "splatsearch.commands"


def command_groups() -> list:
    """The installed command groups (:data:`COMMANDS_ENTRY_POINTS`), in their names' order."""
    from importlib.metadata import entry_points

    found = sorted(entry_points(group=COMMANDS_ENTRY_POINTS), key=lambda e: e.name)
    if not found:
        raise SystemExit(f"splatsearch: no command is registered under the entry points {COMMANDS_ENTRY_POINTS!r}: "
                         "install the project (pip install -e . in a checkout) so that they exist")
    return found


def add_config_args(parser: argparse.ArgumentParser, group: str, default: str | None, config: str) -> None:
    """``--config`` (a preset of ``configs/<group>/`` or a YAML path) and ``--set key.sub=value``.

    ``config`` names the command's config dataclass (``"module:Class"``); the ``--set`` example in the
    help is a real key of it, found when the help is shown, so ``--help`` imports nothing heavy.
    """
    parser.add_argument("--config", default=default,
                        help=f"preset name in configs/{group}/ or a .yaml path (default: {default})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=_SetHelp(config, group, default))


class _SetHelp(str):
    """``--set``'s help text; argparse formats help with ``%``, which is when the example is made."""

    def __new__(cls, config: str, group: str, preset: str | None):
        self = super().__new__(cls, "override a config field (repeatable)")
        self.config, self.group, self.preset = config, group, preset
        return self

    def config_class(self) -> type:
        module, name = self.config.split(":")
        return getattr(importlib.import_module(module), name)

    def __mod__(self, params):
        key, value = override_example(self.config_class())
        return (f"override a field of the resolved config (as written beside the outputs), e.g. --set "
                f"{key}={value}; repeatable").replace("%", "%%") % params


def override_example(cls: type) -> tuple[str, object]:
    """(dotted key, default) of the first number among the most deeply nested fields of dataclass ``cls``."""
    import dataclasses
    import typing

    best: tuple[int, str, object] | None = None

    def walk(c: type, prefix: str, depth: int) -> None:
        nonlocal best
        hints = typing.get_type_hints(c)
        for f in dataclasses.fields(c):
            value = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], f"{prefix}{f.name}.", depth + 1)
            elif hints[f.name] in (int, float) and (best is None or depth > best[0]):
                best = (depth, prefix + f.name, value)

    walk(cls, "", 0)
    if best is None:
        raise TypeError(f"{cls.__name__} has no int or float field to show as a --set example")
    return best[1], best[2]


#: What Ctrl-C prints (exit status 130); every long command resumes, and none leaves half-written files.
INTERRUPTED = "interrupted; rerun the same command to resume"


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> (i, n): this process takes items i, i+n, i+2n, ..."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must look like i/n (e.g. 0/4), got {text!r}") from None
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard {text}: need 0 <= i < n")
    return i, n


def add_scenes_dir_arg(parser: argparse.ArgumentParser) -> None:
    """``--scenes-dir``: where habitat scenes are, as habitat-lab's ``dataset.scenes_dir``."""
    from .sim import SCENES_DIR

    parser.add_argument("--scenes-dir", default=SCENES_DIR,
                        help="with --sim habitat: the folder the episodes' scene ids are relative to, as habitat-lab's "
                             "dataset.scenes_dir (an id starting data/scene_datasets/ loses that prefix first) "
                             "(default: %(default)s)")


def positive_int(text: str) -> int:
    """A count (``--limit``, ``--num-workers``, ``--per-scene``, ...): an integer >= 1, else one clear error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (1 or more), got {value}")
    return value


def parse_range(text: str) -> range:
    """``"A:B"`` -> range(A, B) (scene indices)."""
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected A:B (e.g. 0:10), got {text!r}") from None
    if b <= a or a < 0:
        raise argparse.ArgumentTypeError(f"empty or negative range {text!r}")
    return range(a, b)


def set_torch_threads(n: int) -> None:
    """Torch's intra-op threads for this process and the processes it spawns (through OMP_NUM_THREADS)."""
    os.environ["OMP_NUM_THREADS"] = str(n)
    import torch

    torch.set_num_threads(n)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="splatsearch",
        description="SplatSearch toolkit: embedded simulator, 3DGS mapping, VCICN data/training/evaluation, "
                    "and Instance Image Goal Navigation.")
    parser.add_argument("--torch-threads", type=positive_int,
                        default=int(os.environ.get("SPLATSEARCH_TORCH_THREADS", 1)),
                        help="torch intra-op threads (default 1: on a 2-core CPU, torch's threads fighting numba's "
                             "and the simulator's make the online map 10-20x slower)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for entry in command_groups():
        entry.load()(sub)
    return parser


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--scenes -1:1`` as ``--scenes=-1:1``: argparse takes a value that starts with '-' and is no plain
    number for an option, and would say "expected one argument" instead of what is wrong with the range."""
    out: list[str] = []
    for a in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and re.fullmatch(r"-\d*:-?\d*", a):
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_ranges(sys.argv[1:] if argv is None else list(argv)))
    set_torch_threads(args.torch_threads)
    try:
        rc = args.func(args)
    except (UserError, FileNotFoundError) as e:  # user errors: one clear line; anything else is a bug
        print(f"splatsearch: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
