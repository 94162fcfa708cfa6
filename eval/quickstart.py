"""``splatsearch quickstart --out DIR``: the whole toolkit once, small, on this CPU.

generate episodes -> harvest a small training set -> fine-tune the tiny VCICN with
``accelerate launch train/finetune.py`` -> evaluate it offline -> run a handful of val_hard episodes
with it and with the frontier_greedy baseline on the same episodes -> one summary (``summary.md``).
Each step is the command a user would run (printed before it runs), so the quickstart doubles as a
worked example; a rerun resumes where it stopped.
"""

from __future__ import annotations

import argparse
import itertools
import json
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from splatsearch.errors import UserError
from splatsearch.stats import format_ci

REPO = Path(__file__).resolve().parents[1]
#: navigated on the same episodes: the Mod-IIN-like baseline, then SplatSearch with the fine-tuned VCICN
NAVIGATE_AGENTS = ("frontier_greedy", "splatsearch")


@dataclass
class QuickstartConfig:
    train_homes: int = 3  # harvested for training
    heldout_homes: int = 1  # harvested for validation and the offline evaluation
    harvest_preset: str = "tiny"  # configs/datagen/ preset of the harvests
    harvest_steps: int = 120  # exploration steps per harvested home
    view_size: int = 64  # NVSM / VCICN resolution (MVInpainter-O: 256)
    train_steps: int = 300  # VCICN fine-tuning steps
    vae_pretrain_steps: int = 300  # the VAE's steps on the harvested views first
    eval_limit: int = 8  # held-out samples of the offline evaluation
    episode_homes: int = 2  # val homes the navigation episodes come from
    episodes_per_home: int = 2  # episodes generated per home
    navigate_limit: int = 3  # val_hard episodes navigated
    navigate_camera: tuple[int, int] = (160, 120)  # robot camera while navigating (default: 320x240)
    navigate_steps: int = 500  # the default budget: a first episode that succeeded needed 491 steps
    seed: int = 0  # the seed of every step


def _run(cmd: list[str], log: list[str]) -> None:
    line = " ".join(shlex.quote(c) for c in cmd)
    print(f"\n$ {line}", flush=True)
    log.append(line)
    subprocess.run(cmd, check=True, cwd=REPO)


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "splatsearch.cli", *args]


def quickstart(args: argparse.Namespace) -> int:
    from splatsearch.config import load_config, save_config

    cfg = load_config(QuickstartConfig, "quickstart", args.config, args.overrides)
    out = Path(args.out).resolve()
    save_config(cfg, out)
    t0, log, times = time.perf_counter(), [], {}
    size = str(cfg.view_size)
    harvest_set = ["--config", cfg.harvest_preset, "--set", f"sim.max_steps={cfg.harvest_steps}",
                   "--set", f"agent.nvsm.image_size={size}", "--seed", str(cfg.seed)]

    def step(name: str, *cmds: list[str]) -> None:
        t = time.perf_counter()
        for c in cmds:
            _run(c, log)
        times[name] = time.perf_counter() - t

    n_train, n_held = cfg.train_homes, cfg.heldout_homes
    step("episodes", _cli("episodes", "generate", "--split", "val_hard", "--scenes", f"0:{cfg.episode_homes}",
                          "--per-scene", str(cfg.episodes_per_home), "--seed", str(cfg.seed), "--out",
                          str(out / "episodes")))
    step("harvest", _cli("datagen", "harvest", "--split", "train", "--scenes", f"0:{n_train}", "--out",
                         str(out / "data" / "train"), *harvest_set),
         _cli("datagen", "harvest", "--split", "train", "--scenes", f"{n_train}:{n_train + n_held}", "--out",
              str(out / "data" / "heldout"), *harvest_set),
         _cli("datagen", "check", str(out / "data" / "train")))
    ckpt = out / "vcicn"
    step("finetune", [sys.executable, "-m", "accelerate.commands.launch", "--quiet", "--cpu", "--num_processes", "1",
                      "--num_machines", "1", "--mixed_precision", "no", "--dynamo_backend", "no",
                      "--num_cpu_threads_per_process", "1", "-m", "train.finetune", "--config", "tiny",
                      "--train_data", str(out / "data" / "train" / "shard-*.tar"),
                      "--validation_data", str(out / "data" / "heldout" / "shard-*.tar"),
                      "--output_dir", str(ckpt), "--resolution", size, "--max_train_steps", str(cfg.train_steps),
                      "--vae_pretrain_steps", str(cfg.vae_pretrain_steps), "--seed", str(cfg.seed),
                      "--resume_from_checkpoint", "latest"])
    step("evaluate", _cli("eval", "inpaint", "--checkpoint", str(ckpt), "--data", str(out / "data" / "heldout"),
                          "--out", str(out / "eval"), "--methods", "vcicn,vae,telea,none", "--limit",
                          str(cfg.eval_limit)))
    nav_args = ["--episodes", str(out / "episodes"), "--split", "val_hard", "--limit", str(cfg.navigate_limit),
                "--pictures", "--num-workers", "2", "--agent-set", f"nvsm.image_size={size}",
                "--agent-set", "vcicn.asynchronous=false", "--set", f"sim.camera.width={cfg.navigate_camera[0]}",
                "--set", f"sim.camera.height={cfg.navigate_camera[1]}", "--set", f"sim.max_steps={cfg.navigate_steps}"]
    step("navigate", *[_cli("navigate", "run", "--agent", agent, *(["--checkpoint", str(ckpt)] if agent == "splatsearch"
                                                                  else []), "--out", str(out / "navigate" / agent),
                            *nav_args) for agent in NAVIGATE_AGENTS])
    summary = write_summary(out, cfg, times, time.perf_counter() - t0, log)
    print("\n" + summary)
    return 0


def write_summary(out: Path, cfg: QuickstartConfig, times: dict, total_s: float, log: list[str]) -> str:
    manifest = json.loads((out / "data" / "train" / "manifest.json").read_text())
    from splatsearch.pictures import loss_curve

    loss_curve(out / "vcicn" / "losses.jsonl", out / "loss_curve.png")
    val = validation_losses(out / "vcicn" / "losses.jsonl")
    inpaint = (out / "eval" / "summary.md").read_text().split("\n", 2)[2].strip()
    methods = json.loads((out / "eval" / "summary.json").read_text())["methods"]
    navigation = []
    for agent in NAVIGATE_AGENTS:
        folder = out / "navigate" / agent
        nav = json.loads((folder / "summary.json").read_text())
        episodes = [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines() if x.strip()]
        pictures = sorted((folder / "pictures").glob("*.png"))
        navigation += [f"### {agent}{' (with the checkpoint)' if agent == 'splatsearch' else ''}", "",
                       f"SR {format_ci(nav['success_rate'], nav['success_rate_ci95'])}, SPL "
                       f"{format_ci(nav['spl'], nav['spl_ci95'])} ({nav['errors']} errors; 95% intervals)", "",
                       *navigation_note(episodes, cfg), "",
                       "Trajectories: " + ", ".join(str(p) for p in pictures), ""]
    lines = [
        "# SplatSearch quickstart", "",
        f"Wall time {total_s / 60:.1f} min: " + ", ".join(f"{k} {v:.0f} s" for k, v in times.items()) + ".", "",
        f"- dataset: {manifest['samples']} training samples from {manifest['homes']} homes, per class "
        f"{manifest['classes']}; mean missing fraction {manifest['missing_fraction']['mean']:.3f}",
        f"- fine-tuning: VAE pretrained {cfg.vae_pretrain_steps} steps, then {cfg.train_steps} steps of the tiny "
        f"VCICN; validation loss (held-out home) {_validation_words(val)}; curve: {out / 'loss_curve.png'}", "",
        "## Offline inpainting (held-out home)", "", inpaint, "", inpaint_note(methods, cfg, manifest["samples"]), "",
        *shipped_scores(),
        f"Grids: {out / 'eval' / 'grids'}", "",
        f"## Navigation: the same {cfg.navigate_limit} val_hard episodes for {' and '.join(NAVIGATE_AGENTS)}", "",
        *navigation,
        "## Commands run", "", "```", *log, "```"]
    text = "\n".join(lines) + "\n"
    (out / "summary.md").write_text(text)
    return text


def validation_losses(losses_jsonl: Path) -> list[tuple[int, float]]:
    """(step, loss) of each validation of ``losses.jsonl`` (train/finetune.py), in order."""
    rows = [json.loads(x) for x in losses_jsonl.read_text().splitlines() if x.strip()]
    return [(r["step"], r["loss"]) for r in rows if r.get("split") == "validation"]


def _validation_words(val: list[tuple[int, float]]) -> str:
    if not val:
        return "not measured (no validation ran)"
    best = min(val, key=lambda v: v[1])
    return f"{val[-1][1]:.4f} at the last step ({val[-1][0]}), lowest {best[1]:.4f} at step {best[0]}"


def inpaint_note(methods: dict, cfg: QuickstartConfig, samples: int) -> str:
    """What the inpainting table means at this size."""
    text = (f"At this size VCICN is a tiny random-initialised model ({cfg.view_size} px views, {cfg.train_steps} "
            f"steps on {samples} samples; the paper fine-tunes MVInpainter-O at 256 px for 10k steps at batch 64), "
            "so it is not expected to beat Telea's classical inpainting; the quickstart shows that every stage "
            "runs, not the paper's numbers.")
    if "vcicn" in methods and "telea" in methods:
        v, t = methods["vcicn"]["psnr_masked"], methods["telea"]["psnr_masked"]
        text += f" Here PSNR on the missing pixels is {v:.1f} dB for VCICN and {t:.1f} dB for Telea."
    if "vae" in methods:
        text += (f" The targets through VCICN's VAE alone score {methods['vae']['psnr_masked']:.1f} dB there: no "
                 "fill in its latent space can do better.")
    return text


def shipped_scores(card: Path | None = None) -> list[str]:
    """What the checkpoint shipped in the package (the one ``navigate`` takes without ``--checkpoint``) scores on
    its held-out homes: the first table of its model card's Evaluation section, read from the card."""
    from splatsearch.layout import SHIPPED_VCICN

    card = card or SHIPPED_VCICN / "MODEL_CARD.md"
    section = card.read_text().split("\n## Evaluation", 1)
    lines = section[1].split("\n## ", 1)[0].splitlines() if len(section) == 2 else []
    start = next((i for i, ln in enumerate(lines) if ln.startswith("|")), None)
    if start is None:
        raise UserError(f"{card} has no table under '## Evaluation': restore the model card from the repository")
    table = list(itertools.takewhile(lambda ln: ln.startswith("|"), lines[start:]))
    return [f"The checkpoint shipped in the package, which `navigate` takes when no --checkpoint is given, scores "
            f"on its held-out homes (from {card}, which says how it was trained and measured):", "", *table, ""]


def navigation_note(episodes: list[dict], cfg: QuickstartConfig) -> list[str]:
    """The step budget, how many episodes used it up, and where each robot ended relative to its goal."""
    ok = [e for e in episodes if "error" not in e]
    ran_out = sum(e.get("stop_reason") == "step_budget" for e in ok)
    lines = [f"Step budget {cfg.navigate_steps} per episode (the default is 500; Habitat's IIN uses 1000): "
             f"{ran_out} of {len(ok)} episodes used it up without calling STOP. Success needs STOP within 0.1 m "
             "of a view point of the goal (view points lie within 1 m of the object). Where each robot ended:", ""]
    for e in ok:
        outcome = "success" if e["success"] else ("stopped" if e.get("stop_reason") == "stop" else "out of steps")
        lines.append(f"- {e['scene_id']} episode {e['episode_id']}: {outcome} after {e['steps']} steps, "
                     f"{e['distance_to_goal']:.2f} m from the goal (geodesic; it started {e['start_distance']:.2f} "
                     f"m away), path {e['path_length']:.1f} m")
    return lines
