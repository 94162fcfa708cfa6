"""``splatsearch eval inpaint``: offline inpainting evaluation of a VCICN checkpoint."""

from __future__ import annotations

import argparse
from pathlib import Path

from splatsearch.cli import add_config_args


def inpaint(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config, save_config
    from splatsearch.perception.sift import SiftMatcher

    from .inpaint import METHODS, InpaintEvalConfig, evaluate, summary_markdown

    methods = args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; choose from {','.join(METHODS)}")
    cfg = load_config(InpaintEvalConfig, "eval", args.config, args.overrides)
    pipe = None
    if "vcicn" in methods:
        if args.checkpoint is None:
            raise ValueError("--methods includes vcicn: give --checkpoint (a VCICN diffusers folder, e.g. the "
                             "output_dir of train/finetune.py), or drop vcicn from --methods")
        from splatsearch.vcicn.pipeline import VCICNPipeline

        pipe = VCICNPipeline.from_pretrained(args.checkpoint)
    data = str(Path(args.data) / "shard-*.tar") if Path(args.data).is_dir() else args.data
    out = Path(args.out)
    save_config(cfg, out)
    summary = evaluate(data, out, methods, pipe, cfg, SiftMatcher(), args.limit)
    print(summary_markdown(summary, methods))
    print(f"-> {out / 'summary.json'}, grids in {out / 'grids'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("eval", help="offline evaluation")
    s = p.add_subparsers(dest="eval_command", metavar="ACTION", required=True)
    i = s.add_parser("inpaint", help="complete held-out harvested views with VCICN / Telea / none and score them")
    i.add_argument("--checkpoint", default=None, help="VCICN diffusers folder (needed for the vcicn method)")
    i.add_argument("--data", required=True, help="harvest folder or shard glob with simulator targets")
    i.add_argument("--out", required=True, help="folder for summary.json/.md, samples.jsonl and grids/")
    i.add_argument("--methods", default="vcicn,telea,none",
                   help="comma list of vcicn (the checkpoint), telea and ns (OpenCV's Telea and Navier-Stokes "
                        "inpainting), none (the raw render) (default: vcicn,telea,none)")
    i.add_argument("--limit", type=int, default=None, help="at most N samples")
    add_config_args(i, "eval", "default", "eval.inpaint:InpaintEvalConfig")
    i.set_defaults(func=inpaint)
