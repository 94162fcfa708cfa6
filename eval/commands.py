"""The command groups of eval/: ``sim``, ``perception``, ``gaussians`` and ``vcicn`` (benches and tools),
``eval`` (offline inpainting evaluation) and ``quickstart``. Handlers live in their modules and import
their heavy dependencies when they run, so ``--help`` stays fast."""

from __future__ import annotations

import argparse
from pathlib import Path

from splatsearch.cli import add_config_args, add_scenes_dir_arg, parse_range, positive_int
from splatsearch.errors import UserError

from . import (
    bench_gaussians,
    bench_perception,
    bench_sim,
    bench_vcicn,
    check_habitat,
    goal_class,
    quickstart,
    recognition,
    soim,
    value_encoder,
)


def inpaint(args: argparse.Namespace) -> int:
    from splatsearch.agents import load_agent_config
    from splatsearch.config import load_config, save_config

    from .inpaint import METHODS, GoalScorer, InpaintEvalConfig, evaluate, summary_markdown

    methods = args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise UserError(f"unknown method(s) {unknown}; choose from {','.join(METHODS)}")
    cfg = load_config(InpaintEvalConfig, "eval", args.config, args.overrides)
    run = load_agent_config(cfg.agent).vcicn  # VCICN as the agent runs it, unless the config says otherwise
    cfg.num_inference_steps = run.num_inference_steps if cfg.num_inference_steps is None else cfg.num_inference_steps
    cfg.guidance_scale = run.guidance_scale if cfg.guidance_scale is None else cfg.guidance_scale
    pipe = None
    if "vcicn" in methods:
        if args.checkpoint is None:
            raise UserError("--methods includes vcicn: give --checkpoint (a VCICN diffusers folder, e.g. the "
                             "output_dir of train/finetune.py), or drop vcicn from --methods")
        from splatsearch.vcicn.pipeline import VCICNPipeline

        pipe = VCICNPipeline.from_pretrained(args.checkpoint)
        pipe.set_progress_bar_config(disable=True)  # one bar: the samples'
        if cfg.ref_kv is not None:
            from splatsearch.vcicn.ref_kv import set_ref_kv

            set_ref_kv(pipe.unet, cfg.ref_kv)
    data = str(Path(args.data) / "shard-*.tar") if Path(args.data).is_dir() else args.data
    out = Path(args.out)
    save_config(cfg, out)
    summary = evaluate(data, out, methods, pipe, cfg, GoalScorer(cfg.agent), args.limit)
    print(summary_markdown(summary, methods))
    print(f"-> {out / 'summary.json'}, grids in {out / 'grids'}")
    return 0


def register_eval(sub) -> None:
    p = sub.add_parser("eval", help="offline evaluation")
    s = p.add_subparsers(dest="eval_command", metavar="ACTION", required=True)
    i = s.add_parser("inpaint", help="complete held-out harvested views with VCICN / Telea / none and score them")
    i.add_argument("--checkpoint", default=None, help="VCICN diffusers folder (needed for the vcicn method)")
    i.add_argument("--data", required=True, help="harvest folder or shard glob with simulator targets")
    i.add_argument("--out", required=True, help="folder for summary.json/.md, samples.jsonl and grids/")
    i.add_argument("--methods", default="vcicn,vae,telea,none",
                   help="comma list of vcicn (the checkpoint), vae (the targets through the checkpoint's VAE alone: "
                        "the ceiling of any fill in its latent space), telea and ns (OpenCV's Telea and Navier-Stokes "
                        "inpainting), view0 (each hole takes view 0's pixel at the same position: what the "
                        "reference holds there, with no correspondence), view0_warp (Telea, with view 0's pixel "
                        "wherever view 0 sees the hole's surface point, by the simulator's depth: a bound on "
                        "copying from the reference), none (the raw render) "
                        "(default: vcicn,vae,telea,none)")
    i.add_argument("--limit", type=positive_int, default=None, help="at most N samples")
    add_config_args(i, "eval", "default", "eval.inpaint:InpaintEvalConfig")
    i.set_defaults(func=inpaint)


def register_sim(sub) -> None:
    p = sub.add_parser("sim", help="simulator tools: the embedded bench, the habitat adapter's check")
    s = p.add_subparsers(dest="sim_command", metavar="ACTION", required=True)
    b = s.add_parser("bench", help="renders/s, steps/s, scene build and episode generation time")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.set_defaults(func=bench_sim.bench)
    c = s.add_parser("check-habitat", help="on a machine with habitat-sim 0.3.4 and HM3D: frames, depth units, "
                                           "actions, geodesics, the goal image and an oracle episode through "
                                           "the habitat adapter, as a pass/fail table")
    c.add_argument("--episodes", required=True, help="habitat-lab IIN episodes: dataset folder, split folder or "
                                                     "content file")
    c.add_argument("--split", default=None, help="split inside a dataset folder (default: all)")
    c.add_argument("--index", type=int, default=0, help="the episode to check (default 0)")
    c.add_argument("--scene", default=None, help="the scene's .glb (default: the episode's scene_id under "
                                                 "--scenes-dir, as habitat-lab resolves it)")
    add_scenes_dir_arg(c)
    add_config_args(c, "navigate", "default", "splatsearch.runner:NavigateConfig")
    c.set_defaults(func=check_habitat.check_habitat)


def register_perception(sub) -> None:
    p = sub.add_parser("perception", help="SOIM / NVSM / FEM tools")
    s = p.add_subparsers(dest="perception_command", metavar="ACTION", required=True)
    b = s.add_parser("bench", help="SOIM ms/frame, NVSM ms per 8 views, FEM ms per 8 SIFT pairs, missing fraction "
                                   "(default backends: oracle detector/segmenter = simulator ground truth, SIFT)")
    add_config_args(b, "perception", "default", "splatsearch.recognition:PerceptionConfig")
    b.add_argument("--scene", default="embedded/val/0", help="embedded scene id (default: embedded/val/0)")
    b.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    b.add_argument("--forward", type=positive_int, default=4, help="steps walked between the two full turns")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.set_defaults(func=bench_perception.bench)
    c = s.add_parser("calibrate", help="pick fem.tau_m from same-instance / other-instance goal-image pairs "
                                       "(ROC, precision, recall at tau_m)")
    add_config_args(c, "perception", "default", "splatsearch.recognition:PerceptionConfig")
    c.add_argument("--split", default="val", help="embedded split whose homes give the pairs (default: val)")
    c.add_argument("--scenes", type=parse_range, default=range(0, 4), help="scene indices A:B (default: 0:4)")
    c.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    c.add_argument("--json", default=None, help="also write the numbers and the ROC to this JSON file")
    c.set_defaults(func=bench_perception.calibrate)
    _recognition_parser(s)
    m = s.add_parser("soim", help="the learned segmenter on labelled frames of unseen homes: IoU, detection "
                                  "precision / recall, ms per frame; with --episodes the goal-class error rate")
    m.add_argument("--data", required=True, help="frames folder or shard glob (splatsearch datagen frames)")
    m.add_argument("--segmenter", default=None, help="segmenter folder (default: the shipped one)")
    m.add_argument("--min-pixels", type=positive_int, default=200, help="SOIM's min-pixel rule (default 200)")
    m.add_argument("--min-score", type=float, default=0.5, help="backends.learned_min_score (default 0.5)")
    m.add_argument("--depth-jump", type=float, default=0.1, help="backends.learned_depth_jump (default 0.1)")
    m.add_argument("--episodes", default=None, help="a protocol folder (episodes protocol --out): also score the "
                                                    "goal class detected in each episode's goal image")
    m.add_argument("--set-name", default="tune", help="the protocol set of --episodes (default: tune)")
    m.add_argument("--split", default="val_hard", help="its split (default: val_hard)")
    m.add_argument("--out", required=True, help="folder for soim.json and soim.md")
    m.set_defaults(func=soim.soim)
    g = s.add_parser("goal-class", help="the goal's class detected in each episode's goal image against its category, "
                                        "for each centre weight sigma of the agent's rule (goal_class_sigma)")
    g.add_argument("--episodes", required=True, help="a protocol folder (episodes protocol --out)")
    g.add_argument("--set-name", default="tune", help="the protocol set (default: tune, where choices are made)")
    g.add_argument("--splits", type=lambda v: v.split(","), default=["val_hard", "val"],
                   help="comma list of its splits (default: val_hard,val)")
    g.add_argument("--sigmas", type=lambda v: [float(x) for x in v.split(",")], default=[0.5, 0.35, 0.25, 0.15, 0.1],
                   help="comma list of sigmas; the first is the one the others are compared with "
                        "(default: 0.5,0.35,0.25,0.15,0.1)")
    g.add_argument("--segmenter", default=None, help="segmenter folder (default: the shipped one)")
    g.add_argument("--min-pixels", type=positive_int, default=200, help="SOIM's min-pixel rule (default 200)")
    g.add_argument("--min-score", type=float, default=0.5, help="backends.learned_min_score (default 0.5)")
    g.add_argument("--depth-jump", type=float, default=0.1, help="backends.learned_depth_jump (default 0.1)")
    g.add_argument("--out", required=True, help="folder for goal_class.json and goal_class.md")
    g.set_defaults(func=goal_class.goal_class)
    v = s.add_parser("encoder", help="value-map encoders: ROC AUC of cosine(frame, goal image) for the goal's class "
                                     "being in the frame, on labelled frames of unseen homes; ms per frame")
    v.add_argument("--data", required=True, help="frames folder or shard glob (splatsearch datagen frames)")
    v.add_argument("--encoders", default="color_histogram,efficientnet_lite0@120,efficientnet_lite0@224",
                   help="comma list of NAME[@SIZE] (SIZE: backends.encoder_image_size)")
    v.add_argument("--min-pixels", type=positive_int, default=200, help="the goal's class counts from this many pixels")
    v.add_argument("--ahead-m", type=float, default=3.0,
                   help="where the frames have ahead labels, also the AUC for the goal's class within this many "
                        "metres ahead (the context head's label; default 3)")
    v.add_argument("--out", required=True, help="folder for encoders.json and encoders.md")
    v.set_defaults(func=value_encoder.encoder_bench)


def _recognition_parser(s) -> None:
    r = s.add_parser("recognition", help="the recognition lab: val_hard goals against NVSM views from every source "
                                         "(frames, 3DGS map, reprojection, hybrid, simulator) and every matcher")
    add_config_args(r, "navigate", "cpu_bench", "splatsearch.runner:NavigateConfig")
    r.add_argument("--scenes", type=parse_range, default=range(25, 45),
                   help="val homes A:B (default 25:45, apart from the bench's 0:25, so that nothing is tuned on it)")
    r.add_argument("--steps", type=positive_int, default=300, help="exploration steps per home (default 300)")
    r.add_argument("--per-scene", type=positive_int, default=5, help="val_hard goal images per home (default 5)")
    r.add_argument("--seed", type=int, default=0, help="seed of the starts and of the episodes")
    r.add_argument("--nvsm", action="append", default=[], metavar="KEY=VALUE",
                   help="NVSM camera setting for the views, e.g. --nvsm radius_mode=object (cached per setting)")
    r.add_argument("--matchers", default="sift,asift,asift_colour_v0",
                   help=f"comma list of {', '.join(recognition.MATCHERS)} (default: sift,asift,asift_colour_v0: "
                        "plain SIFT, ASIFT, and the splatsearch preset's FEM, ASIFT with the "
                        "appearance gate that view 0 passing opens for the whole call)")
    r.add_argument("--sources", default=",".join(recognition.SOURCES[1:]),
                   help=f"comma list of the rendered sources to score beside the robot's frames (default: "
                        f"{','.join(recognition.SOURCES[1:])}); {recognition.GOAL_CAMERA}: each candidate from the "
                        "goal camera's own pose, a bound of any NVSM; without map and hybrid no 3DGS view is "
                        "rendered (cached per set)")
    r.add_argument("--view0", choices=("frame", "crop"), default="frame",
                   help="FEM's view 0 of the rendered sources: the whole robot frame (default, as fem.view0) or "
                        "NVSM's square crop of it")
    r.add_argument("--cache", default="runs/lab",
                   help="explorations and views are cached under this folder, one subfolder per robot camera size "
                        "(default runs/lab: runs/lab/robot_160x120/explore, .../views)")
    r.add_argument("--out", default="runs/lab/report", help="table.md, rows.json and failure pictures")
    r.add_argument("--num-workers", type=positive_int, default=2, help="processes for exploring and rendering")
    r.add_argument("--perception", choices=("oracle", "learned"), default="oracle",
                   help="SOIM while exploring and the goal images' masks: oracle (the simulator's, as every lab "
                        "table so far; default) or learned (the default agent's segmenter); cached apart")
    r.add_argument("--vcicn", metavar="CHECKPOINT",
                   help="also score the map and hybrid views as VCICN completes them (sources map+vcicn, "
                        "hybrid+vcicn), with this VCICN folder, or 'shipped' for the package's; cached per checkpoint")
    r.set_defaults(func=recognition.recognition)


def register_gaussians(sub) -> None:
    p = sub.add_parser("gaussians", help="3D Gaussian Splatting map tools")
    s = p.add_subparsers(dest="gaussians_command", metavar="ACTION", required=True)
    b = s.add_parser("bench", help="rasterizer speed, online-map update time and held-out quality")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.add_argument("--scene", default="embedded/train/0", help="embedded scene of the mapping trajectory")
    b.add_argument("--frames", type=positive_int, default=40, help="frames of the mapping trajectory (>= 30)")
    b.add_argument("--repeats", type=positive_int, default=5, help="timing repeats (the minimum is reported)")
    b.add_argument("--seed", type=int, default=0, help="seed of the map's initialisation (default 0)")
    add_config_args(b, "gaussians", "default", "splatsearch.gaussians.online_map:MapConfig")
    b.set_defaults(func=bench_gaussians.bench)


def register_vcicn(subparsers) -> None:
    parser = subparsers.add_parser("vcicn", help="VCICN multi-view inpainting: bench, convert weights")
    sub = parser.add_subparsers(dest="vcicn_command", metavar="SUBCOMMAND")
    sub.required = True
    bench = sub.add_parser("bench", help="time training, loading and inference of the tiny preset; parameter counts")
    bench.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    bench.add_argument("--steps", type=positive_int, default=20, help="timed training steps (after 3 warm-up steps)")
    bench.add_argument("--seed", type=int, default=0, help="seed of the random model and data (default 0)")
    bench.add_argument("--threads", type=positive_int, default=None,
                       help="torch intra-op threads (default: torch's); 1 is steadier on a CPU shared with other jobs")
    bench.add_argument("--checkpoint", default=None,
                       help="VCICN folder whose 8-view inference is timed (default: the shipped one)")
    bench.add_argument("--inference-steps", default="20,10,5",
                       help="DDIM step counts timed on the checkpoint (default: 20,10,5)")
    bench.add_argument("--resolutions", default=None,
                       help="comma list of view sizes (px) the checkpoint's call is timed at, e.g. 128,256 "
                            "(default: the checkpoint's own)")
    sample = Path(__file__).resolve().parents[1] / "tests" / "data" / "vcicn_heldout_sample.tar"
    bench.add_argument("--ceiling-data", default=str(sample) if sample.exists() else None,
                       help="harvested samples whose targets go through the checkpoint's VAE alone: the ceiling of "
                            "any completion (default: a checkout's tests/data/vcicn_heldout_sample.tar)")
    bench.set_defaults(func=bench_vcicn.bench)
    convert = sub.add_parser("convert", help="MVInpainter-O checkpoint -> VCICN diffusers folder")
    convert.add_argument("--checkpoint", required=True, help="MVInpainter-O checkpoint folder or .pt/.safetensors")
    convert.add_argument("--output_dir", required=True, type=Path, help="the VCICN diffusers folder to write")
    convert.add_argument("--lora_alpha", type=float, default=None, help="LoRA alpha (default: = rank, scale 1)")
    add_config_args(convert, "model", "sd15", "splatsearch.vcicn.config:VCICNModelConfig")
    convert.add_argument("--base", default=None,
                         help="a VCICN folder to take VAE/text encoder/tokenizer from "
                              "(default: --config's local paths)")
    convert.set_defaults(func=bench_vcicn.convert)


def register_quickstart(sub) -> None:
    p = sub.add_parser("quickstart", help="harvest -> fine-tune -> evaluate -> navigate, small, on this CPU")
    p.add_argument("--out", required=True, help="run folder; a rerun with the same folder resumes")
    add_config_args(p, "quickstart", "default", "eval.quickstart:QuickstartConfig")
    p.set_defaults(func=quickstart.quickstart)
