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
import sys

#: Command groups: dotted module path of each ``register(subparsers)``.
COMMAND_MODULES = (
    "datagen.episodes_cli",  # episodes generate / show
    "datagen.commands",  # datagen harvest / check / export / import-multiview
    "eval.bench_sim",  # sim bench
    "eval.bench_perception",  # perception bench
    "eval.bench_gaussians",  # gaussians bench
    "navigate.commands",  # navigate run / bench
    "eval.commands",  # eval inpaint
    "eval.quickstart",  # quickstart
    "eval.bench_vcicn",  # vcicn bench / convert
)


def add_config_args(parser: argparse.ArgumentParser, group: str, default: str | None) -> None:
    """``--config`` (a preset of ``configs/<group>/`` or a YAML path) and ``--set key.sub=value``."""
    parser.add_argument("--config", default=default,
                        help=f"preset name in configs/{group}/ or a .yaml path (default: {default})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field, e.g. --set camera.width=640 (repeatable)")


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> (i, n): this process takes items i, i+n, i+2n, ..."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must look like i/n (e.g. 0/4), got {text!r}") from None
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard {text}: need 0 <= i < n")
    return i, n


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
    parser.add_argument("--torch-threads", type=int, default=int(os.environ.get("SPLATSEARCH_TORCH_THREADS", 1)),
                        help="torch intra-op threads (default 1: on a 2-core CPU, torch's threads fighting numba's "
                             "and the simulator's make the online map 10-20x slower)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    set_torch_threads(args.torch_threads)
    try:
        rc = args.func(args)
    except (ValueError, FileNotFoundError) as e:  # user errors: one clear line, no traceback
        print(f"splatsearch: error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
