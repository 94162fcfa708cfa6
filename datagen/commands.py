"""``splatsearch datagen harvest|check|export|import-multiview``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from splatsearch.cli import add_config_args, add_scenes_dir_arg, parse_range, parse_shard, positive_int
from splatsearch.errors import UserError
from splatsearch.executors import add_executor_args, executor_from_args
from splatsearch.sim import SIMULATORS

from . import episodes


def harvest(args: argparse.Namespace) -> int:
    from splatsearch.config import check_resume, check_resume_args, load_config, save_config, to_dict
    from splatsearch.sim.scene import SPLITS

    from .harvest import HarvestConfig, harvest_homes, home_problem, refuse_other_outputs, write_manifest

    if args.split not in SPLITS:
        raise UserError(f"unknown split {args.split!r}; choose one of {SPLITS}")
    executor = executor_from_args(args)
    cfg = load_config(HarvestConfig, "datagen", args.config, args.overrides)
    out = Path(args.out)
    refuse_other_outputs(out)
    check_resume(out / "harvest_config.yaml", cfg)
    check_resume_args(out, "harvest_args.yaml", {"split": args.split, "seed": args.seed})
    save_config(cfg, out, "harvest_config.yaml")
    homes = list(args.scenes)
    if args.shard is not None:
        homes = homes[args.shard[0]::args.shard[1]]
    problems = {i: home_problem(out, i) for i in homes}
    todo = [i for i in homes if problems[i] is not None]
    for i in todo:
        if problems[i] != "not harvested yet":
            print(f"harvest: home {i}: {problems[i]}; harvesting it again", file=sys.stderr)
    print(f"harvest: {len(homes) - len(todo)} of {len(homes)} homes already done (shards match their records), "
          f"{len(todo)} to go", file=sys.stderr)
    home_split = "val" if args.split == "val_hard" else args.split
    harvest_homes([(f"embedded/{home_split}/{i}", str(out), cfg, args.seed, i) for i in todo], out, executor)
    m = write_manifest(out, to_dict(cfg), args.seed)
    print(f"{m['samples']} samples from {m['homes']} homes ({len(m['skipped'])} skipped) in {out}; "
          f"per class {m['classes']}")
    return 0


def frames(args: argparse.Namespace) -> int:
    from splatsearch.config import check_resume, load_config, save_config

    from .frames import FramesConfig, harvest_frames_home, write_frames_manifest
    from .harvest import harvest_homes, home_problem

    executor = executor_from_args(args)
    cfg = load_config(FramesConfig, "datagen", args.config, args.overrides)
    out = Path(args.out)
    check_resume(out / "frames_config.yaml", cfg)
    save_config(cfg, out, "frames_config.yaml")
    todo = [i for i in args.scenes if home_problem(out, i) is not None]
    print(f"frames: {len(args.scenes) - len(todo)} of {len(args.scenes)} homes already done, {len(todo)} to go",
          file=sys.stderr)
    split = "val" if args.split == "val_hard" else args.split
    harvest_homes([(f"embedded/{split}/{i}", str(out), cfg, args.seed, i) for i in todo], out, executor,
                  job=harvest_frames_home)
    m = write_frames_manifest(out)
    print(f"{m['frames']} frames from {m['homes']} homes in {out}; object pixels per class {m['object_pixels']}")
    return 0


def export(args: argparse.Namespace) -> int:
    from .export import export_hf, export_webdataset, verify_hf

    src = str(Path(args.inp) / "shard-*.tar") if Path(args.inp).is_dir() else args.inp
    if args.format == "webdataset":
        n = export_webdataset(src, Path(args.out), args.samples_per_shard)
    else:
        n = export_hf(src, Path(args.out))
    print(f"exported {n} samples to {args.out} ({args.format})")
    if args.verify:
        if args.format != "hf":
            raise UserError("--verify reads back a Hugging Face export: use it with --format hf")
        print(f"verified: all {verify_hf(src, Path(args.out))} samples read back equal to the source "
              "(renders, masks, targets, metadata)")
    return 0


def import_multiview(args: argparse.Namespace) -> int:
    import shutil

    import numpy as np

    from splatsearch.shards import ShardWriter

    from .import_multiview import IMAGE_SUFFIXES, import_sequence

    root, out = Path(args.inp), Path(args.out)
    if not root.exists():
        raise FileNotFoundError(f"--in {root} does not exist: give a folder of sequence folders, "
                                f"{root}/<sequence>/*.png|jpg")
    if not root.is_dir():
        raise UserError(f"--in {root} is a file: give a folder of sequence folders, <folder>/<sequence>/*.png|jpg")
    seqs = sorted(p for p in root.iterdir() if p.is_dir())
    loose = [p.name for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
    if not seqs:
        raise UserError(f"--in {root} holds no sequence folder" + (
            f" but {len(loose)} images ({loose[0]}, ...): put each sequence's images in a folder of its own, "
            f"{root}/<sequence>/" if loose else ": each sequence is a sub-folder of images, <sequence>/*.png|jpg"))
    existed = out.exists()
    rng = np.random.default_rng(args.seed)
    n, bad = 0, []
    with ShardWriter(out, max_samples=args.samples_per_shard) as w:
        for seq in seqs:
            try:
                w.write(import_sequence(seq, args.size, rng))
                n += 1
            except ValueError as e:  # record and skip a bad sequence
                bad.append(str(e))
    for b in bad:
        print(f"skipped: {b}", file=sys.stderr)
    if not n:
        if not existed:
            shutil.rmtree(out, ignore_errors=True)
        raise UserError(f"imported none of the {len(seqs)} sequences of {root}: {bad[0]}" + (
            f" (and {len(bad) - 1} more, above)" if len(bad) > 1 else ""))
    print(f"imported {n} sequences into {out} ({len(bad)} skipped)")
    return 0


def bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    return run_bench(args)


def check(args: argparse.Namespace) -> int:
    from .check import check_dataset

    return check_dataset(Path(args.dir), args.repair, executor_from_args(args))


def _add_home_args(parser, seeded: str) -> None:
    """``--split``, ``--scenes``, ``--out`` and ``--seed`` of a command that writes one shard per home."""
    parser.add_argument("--split", default="train", help="embedded split whose homes are used (default: train)")
    parser.add_argument("--scenes", type=parse_range, required=True, help="home indices A:B")
    parser.add_argument("--out", required=True, help="dataset folder (shards, homes/ records, manifest.json)")
    parser.add_argument("--seed", type=int, default=0, help=f"seed of {seeded} (default 0); same seed, same shards")


def register_datagen(sub) -> None:
    p = sub.add_parser("datagen", help="harvest, check and export VCICN training data")
    s = p.add_subparsers(dest="datagen_command", metavar="ACTION", required=True)
    h = s.add_parser("harvest", help="run SplatSearch without VCICN over homes; every NVSM trigger is a sample",
                     description="Run SplatSearch without VCICN over each home; every NVSM trigger becomes one "
                                 "8-view sample. Resumes: rerun the same command and homes whose shard matches "
                                 "its record are kept; a missing or changed shard is harvested again.")
    _add_home_args(h, "the start poses")
    h.add_argument("--shard", type=parse_shard, default=None, help="i/n: take every n-th home from i")
    add_executor_args(h, "home")
    add_config_args(h, "datagen", "default", "datagen.harvest:HarvestConfig")
    h.set_defaults(func=harvest)
    f = s.add_parser("frames", help="labelled RGB-D frames (class and instance images) for SOIM's segmenter",
                     description="Render labelled frames of each home: robot cameras at random navigable points "
                                 "and goal cameras around objects, with the simulator's class and instance "
                                 "images. One shard per home; resumes as harvest does.")
    _add_home_args(f, "the cameras")
    add_executor_args(f, "home")
    add_config_args(f, "datagen", None, "datagen.frames:FramesConfig")
    f.set_defaults(func=frames)
    e = s.add_parser("export", help="reshard as webdataset, or write a Hugging Face dataset with a card")
    e.add_argument("--in", dest="inp", required=True, help="harvest folder or shard glob")
    e.add_argument("--out", required=True, help="output folder")
    e.add_argument("--format", choices=("webdataset", "hf"), default="hf",
                   help="webdataset: reshard; hf: a Hugging Face dataset with a card (default: hf)")
    e.add_argument("--samples-per-shard", type=positive_int, default=1000, help="webdataset shard size (default 1000)")
    e.add_argument("--verify", action="store_true",
                   help="read the Hugging Face export back and compare every sample with the source")
    e.set_defaults(func=export)
    m = s.add_parser("import-multiview", help="turn folders of multi-view images into samples with generated masks")
    m.add_argument("--in", dest="inp", required=True,
                   help="FOLDER/<sequence>/*.png|jpg, one folder per object, images in view order; its class is the "
                        "folder's name up to the first _ (person_001: person) and its prompt the class's, unless "
                        "the folder holds a prompt.txt")
    m.add_argument("--out", required=True, help="dataset folder for the shards")
    m.add_argument("--size", type=positive_int, default=256, help="square view size in pixels (default 256)")
    m.add_argument("--seed", type=int, default=0, help="seed of the generated masks (default 0)")
    m.add_argument("--samples-per-shard", type=positive_int, default=1000, help="samples per shard (default 1000)")
    m.set_defaults(func=import_multiview)
    b = s.add_parser("bench", help="harvest speed (1 and 2 workers), missing fraction, render/target alignment")
    b.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    b.add_argument("--homes", type=positive_int, default=2, help="homes per measurement")
    b.add_argument("--steps", type=positive_int, default=60, help="exploration steps per home")
    b.add_argument("--ray", action="store_true", help="also harvest the 2-worker homes on a local Ray (2 CPUs): "
                                                      "its speed, and whether its shards are the local pool's bytes")
    b.set_defaults(func=bench)
    c = s.add_parser("check", help="validate every shard (and, in a harvest folder, every home's shard against "
                                   "its record); non-zero exit naming the bad ones")
    c.add_argument("dir", help="dataset folder or one shard")
    c.add_argument("--repair", action="store_true", help="harvest the bad homes of a harvest folder again")
    add_executor_args(c, "repaired home")
    c.set_defaults(func=check)


def register_episodes(sub) -> None:
    p = sub.add_parser("episodes", help="generate or show InstanceImageNav episodes")
    s = p.add_subparsers(dest="episodes_command", metavar="ACTION", required=True)
    g = s.add_parser("generate", help="write habitat-lab IIN JSON.gz episodes for embedded homes")
    g.add_argument("--split", required=True, help="train, val, val_hard or test")
    g.add_argument("--scenes", type=parse_range, required=True, help="home indices A:B")
    g.add_argument("--per-scene", type=positive_int, default=5, help="episodes per home")
    g.add_argument("--seed", type=int, default=0, help="seed of the starts, goals and goal cameras (default 0)")
    g.add_argument("--out", required=True, help="dataset folder (<out>/<split>/content/*.json.gz)")
    add_config_args(g, "episodes", "default", "datagen.episodes:EpisodesCommandConfig")
    g.set_defaults(func=episodes.generate)
    r = s.add_parser("protocol", help="every split of the bench protocol's sets (configs/bench/protocol.yaml), "
                                      "checked against the protocol's hashes")
    r.add_argument("--out", required=True, help="folder of the sets (<out>/<set>/<split>/content/*.json.gz)")
    r.add_argument("--sets", default="", help="comma list of the protocol's sets (default: all: tune,test)")
    r.add_argument("--protocol", default=None, help="a protocol file (default: configs/bench/protocol.yaml)")
    r.add_argument("--regenerate", action="store_true",
                   help="generate the episodes on this machine instead of copying the ones the protocol ships, "
                        "and say whether they match (a check of this machine's generator)")
    r.set_defaults(func=episodes.protocol)
    h = s.add_parser("resample-hard", help="the paper's val-hard from val episodes (ours or habitat-lab's): the "
                                           "same starts and goals, goal images re-sampled at 0.5-2.5 m, 1-2 m high")
    h.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    h.add_argument("--split", default="val", help="split inside a dataset folder (default: val)")
    h.add_argument("--sim", choices=SIMULATORS, default="embedded", help="the scenes' simulator (default: embedded)")
    add_scenes_dir_arg(h)
    h.add_argument("--seed", type=int, default=0, help="seed of the goal cameras (default 0)")
    h.add_argument("--out", required=True, help="dataset folder (<out>/val_hard/content/*.json.gz)")
    add_config_args(h, "episodes", "default", "datagen.episodes:EpisodesCommandConfig")
    h.set_defaults(func=episodes.resample_hard)
    e = s.add_parser("select", help="some episodes of a split, named by id, as a dataset of their own")
    e.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    e.add_argument("--split", required=True, help="split inside a dataset folder")
    e.add_argument("--ids", required=True, help="comma list of scene#episode_id, or @FILE with one a line "
                                                "(e.g. perception goal-class's changed_*.txt)")
    e.add_argument("--out", required=True, help="dataset folder (<out>/<split>/content/*.json.gz)")
    e.set_defaults(func=episodes.select)
    w = s.add_parser("show", help="write an episode's goal image and a top-down map")
    w.add_argument("--episodes", required=True, help="dataset folder, split folder or content file")
    w.add_argument("--split", default=None, help="split inside a dataset folder (default: all)")
    w.add_argument("--index", type=int, default=0, help="episode index within the split (default 0)")
    w.add_argument("--out", required=True, help="folder for the goal image and the map")
    w.set_defaults(func=episodes.show)
