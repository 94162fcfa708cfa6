"""The bench's tables, built from the finished cells under a bench folder (``<agent>/<split>/``).

- Every interval is home-clustered: a home's episodes share a layout and objects, so homes are resampled
  with their episodes together (:func:`splatsearch.stats.cluster_mean_ci95`).
- A paired SR difference also gets its discordant counts (wins, losses) and the exact McNemar p-value.
- Cells are put in one table only when their provenance agrees: the same episode set per split (always
  refused otherwise) and the same code version and navigate config (refused unless ``allow_mixed``, which
  lists the cells that differ under the table).
- ``table``: the paper's Table II or III, with the paper's numbers beside ours and whether each of its SR
  orderings against the baseline holds here (:func:`ordering_verdict`). Until every cell holds its protocol
  set's episodes the table says it is partial (:func:`missing_episodes`), and no page takes it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from splatsearch.atomic import atomic_write_text
from splatsearch.errors import UserError
from splatsearch.nav_metrics import NEAR_GOAL_M
from splatsearch.protocol import SplitSpec
from splatsearch.runner import paired_differences, read_results, summarize
from splatsearch.stats import format_ci

from . import provenance

DOC_BEGIN, DOC_END = "<!-- bench:begin -->", "<!-- bench:end -->"


def doc_markers(table: str | None = None) -> tuple[str, str]:
    """The lines a page puts around a report: ``<!-- bench:II:begin -->`` ... for the paper's Table II or III
    (so that one page holds both), else ``DOC_BEGIN`` ... ``DOC_END``."""
    return (f"<!-- bench:{table}:begin -->", f"<!-- bench:{table}:end -->") if table else (DOC_BEGIN, DOC_END)


#: The paper's numbers (its Tables II and III: HM3D-val SR, SPL, HM3D-val-hard SR, SPL) for our agents
#: that stand for its rows (the comparison systems' presets: configs/agent/mod_iin.yaml, gaussnav, ieve). UniGoal
#: has no agent here (it needs an LLM): the report marks its row.
PAPER = {
    "II": {"mod_iin": ("Mod-IIN", 0.5610, 0.2330, 0.2200, 0.1354),
           "gaussnav": ("GaussNav", 0.5400, 0.0673, 0.4900, 0.0428),
           "ieve": ("IEVE", 0.6600, 0.2735, 0.5800, 0.1932),
           "splatsearch": ("SplatSearch", 0.7000, 0.3740, 0.6300, 0.2675)},
    "III": {"no_nvsm": ("w/o NVSM", 0.6200, 0.2863, 0.4300, 0.1712),
            "no_vcicn": ("w/o VCICN", 0.6500, 0.3174, 0.5800, 0.2204),
            "no_scs": ("w/o SCS", 0.6400, 0.3155, 0.5600, 0.2489),
            "no_vcs": ("w/o VCS", 0.6700, 0.3407, 0.5900, 0.2476),
            "n_r4": ("N_R = 4", 0.5500, 0.2338, 0.4700, 0.1847),
            "n_r12": ("N_R = 12", 0.6700, 0.3684, 0.6000, 0.2512),
            "r_v0.5": ("r_v = 0.5", 0.5900, 0.2198, 0.5100, 0.2086),
            "r_v2": ("r_v = 2.0", 0.6100, 0.2280, 0.5500, 0.2148),
            "splatsearch": ("SplatSearch", 0.7000, 0.3740, 0.6300, 0.2675)},
}
PAPER_SPLITS = ("val", "val_hard")  # the paper's HM3D-val and HM3D-val-hard columns
#: The paper's rows that no agent here stands for, with why; the report lists them under the table's agents.
PAPER_NOT_RUN = {"II": {"UniGoal": ((0.6900, 0.2837, 0.5900, 0.1738), "not run here: needs an LLM")}}


@dataclass
class Cell:
    """One agent on one split: its rows (over every pooled folder) and each folder's provenance."""

    agent: str
    split: str
    rows: list[dict]
    records: list[tuple[int, dict | None, int]]  # (folder index: 0 the bench, i the i-th pool; provenance; rows)


def read_cells(out: Path, pool: list[Path] = ()) -> dict[str, dict[str, Cell]]:
    """Every finished cell (``<agent>/<split>/summary.json``) of ``out``, joined by the same cells of the
    ``pool`` folders. A row keeps its home as ``scene_id`` (the cluster) and gets ``set``, the folder's
    index, so that an episode is paired only within its own folder."""
    cells: dict[str, dict[str, Cell]] = {}
    for f in sorted(out.glob("*/*/summary.json")):
        agent, split = f.parent.parent.name, f.parent.name
        rows, records = [], []
        for i, folder in enumerate([out, *pool]):
            d = folder / agent / split
            if (d / "episodes.jsonl").is_file():
                mine = read_results(d / "episodes.jsonl")
                rows += [{**r, "set": i} for r in mine]
                records.append((i, provenance.read(d), len(mine)))
        cells.setdefault(agent, {})[split] = Cell(agent, split, rows, records)
    return cells


def check_provenance(cells: dict[str, dict[str, Cell]], allow_mixed: bool) -> list[str]:
    """Refuse cells of one split (per folder) from different episode sets; refuse, unless ``allow_mixed``,
    cells of different code versions or navigate configs (and cells without a record). Returns the
    lines that state the table's provenance (and, when mixed, which cells differ), and the machines the
    rows ran on (a machine is not refused: the same code may move with it, which the line lets a reader see)."""
    by_folder: dict[tuple[int, str], dict[str, list[str]]] = {}
    codes, configs, machines = {}, {}, {}
    for agent, splits in cells.items():
        for split, cell in splits.items():
            for i, rec, n in cell.records:
                name = f"{agent}/{split}" + (f" (pool {i})" if i else "")
                sha = rec["episodes_sha256"] if rec else "unknown"
                by_folder.setdefault((i, split), {}).setdefault(sha, []).append(name)
                codes[name] = provenance.code_ids(rec, n)
                machines[name] = provenance.machine_ids(rec, n)
                configs[name] = provenance.config_sha256(rec["navigate_config"]) if rec else "unknown"
    for (_, split), shas in by_folder.items():
        known = [s for s in shas if s != "unknown"]
        if len(known) > 1:
            parts = "; ".join(f"{s[:12]}: {', '.join(names)}" for s, names in shas.items())
            raise UserError(f"the {split} cells were run on different episode sets ({parts}); they cannot share a "
                            "table or be paired: run them on one episode folder")
    mixed = []
    code_set = {c for ids in codes.values() for c in ids}
    if len(code_set) > 1 or "unknown" in code_set:
        mixed += [f"- {name}: code {', '.join(ids)}" for name, ids in codes.items()]
    if len(set(configs.values())) > 1 or "unknown" in configs.values():
        mixed += [f"- {name}: navigate config {c[:12]}" for name, c in configs.items()]
    if mixed and not allow_mixed:
        raise UserError("the cells differ in code version or navigate config (or have no provenance.json):\n"
                        + "\n".join(mixed) + "\nrerun them at one commit, or pass --allow-mixed to tabulate them "
                                             "anyway with these differences listed under the table")
    episode_sets = "; ".join(f"{split} {next(iter(shas))[:12]}" for (i, split), shas in sorted(by_folder.items())
                             if i == 0)
    if mixed:
        lines = ["**Mixed cells** (tabulated with --allow-mixed): they differ as follows.", "", *mixed, "",
                 f"Episode sets (sha256): {episode_sets}."]
    else:
        lines = [f"Every cell: code {next(iter(code_set))}, navigate config {next(iter(configs.values()))[:12]}; "
                 f"episode sets (sha256): {episode_sets}."]
    return lines + machine_lines(machines)


def machine_lines(machines: dict[str, list[str]]) -> list[str]:
    """``Machines: ...`` under a table, from each cell's :func:`~navigate.provenance.machine_ids`: one machine
    named once, several each with the cells whose rows ran on it; nothing when no run named its machine."""
    cells_of: dict[str, list[str]] = {}
    for name, ids in machines.items():
        for m in ids:
            cells_of.setdefault(m, []).append(name)
    if set(cells_of) <= {"unknown"}:
        return []
    if len(cells_of) == 1:
        return ["", f"Machine: {next(iter(cells_of))}."]
    return ["", "Machines (the same code may move with the machine):",
            *[f"- {m}: {', '.join(names)}" for m, names in cells_of.items()]]


def _signed_ci(d: dict) -> str:
    ci = "-" if math.isnan(d["low"]) else f"{d['low']:+.3f}, {d['high']:+.3f}"
    return "-" if math.isnan(d["mean"]) else f"{d['mean']:+.3f} [{ci}]"


def _num(v, fmt="{:.3f}") -> str:
    return "-" if v is None else fmt.format(v)


def missing_episodes(cells: dict[str, dict[str, Cell]], agents, expected: dict[str, SplitSpec]) -> list[str]:
    """What a protocol table still lacks: ``"<agent> <split>: n of N"`` for each of ``agents`` (the table's)
    and each agent with a cell, on each split of ``expected`` (the set's splits) that some cell runs, where
    the agent's cell holds fewer than N rows (or is absent: 0); and ``"<agent> <split>: episodes X, not the
    protocol's Y"`` for a cell run on another episode set (another protocol version's, say)."""
    splits = [s for s in expected if any(s in c for c in cells.values())]
    held = {(a, s): len(cells[a][s].rows) if s in cells.get(a, {}) else 0
            for a in dict.fromkeys([*agents, *cells]) for s in splits}
    short = [f"{a} {s}: {n} of {expected[s].episodes}" for (a, s), n in held.items() if n < expected[s].episodes]
    foreign = [f"{a} {s}: episodes {rec['episodes_sha256'][:12]}, not the protocol's {expected[s].sha256[:12]}"
               for a, by_split in cells.items() for s, cell in by_split.items() if s in expected
               for i, rec, _ in cell.records if i == 0 and rec and rec["episodes_sha256"] != expected[s].sha256]
    return short + foreign


def write_bench_tables(out: Path, agents: list[str], splits: list[str], baseline: str, pool: list[Path] = (),
                       table: str | None = None, allow_mixed: bool = False, name: str = "table",
                       expected: dict[str, SplitSpec] | None = None, table_agents=()) -> tuple[str, list[str]]:
    """table.md / table.json over every finished cell under ``out``, so benches run in parts share one
    table; a missing cell is -. Each cell is summarised again from its ``episodes.jsonl``, so the intervals
    are always today's. Every agent's cell gets its SR and SPL minus ``baseline``'s over the episodes both
    ran (``paired`` in table.json).

    ``pool``: more bench folders (another episode set) whose cells join ``out``'s; an episode is paired
    with the baseline's in its own folder, and clustered by its home, which two folders may share. The
    pooled tables are returned only: nothing is written under ``out``; otherwise ``<name>.md`` and
    ``<name>.json`` (the caller names a table against another baseline than the default one
    ``table_vs_<baseline>``, so that the default table is never overwritten).

    ``expected`` (a protocol set's splits) with ``table_agents``: the cells the table needs;
    the table opens by saying it is partial while any lacks episodes. Returns the markdown and what is
    lacking (:func:`missing_episodes`; empty without ``expected``)."""
    cells = read_cells(out, pool)
    if not cells:
        raise UserError(f"{out}: no <agent>/<split>/summary.json (run navigate bench --out {out})")
    notes = check_provenance(cells, allow_mixed)
    agents = [a for a in agents if a in cells] + sorted(set(cells) - set(agents))
    splits = sorted(set(splits) | {s for c in cells.values() for s in c})
    summary = {a: {s: summarize(c.rows) for s, c in cells[a].items()} for a in cells}
    for a in cells:
        for s in cells[a]:
            if a != baseline and s in cells.get(baseline, {}):
                summary[a][s]["paired"] = {"baseline": baseline,
                                           **paired_differences(cells[a][s].rows, cells[baseline][s].rows)}
    twins = {split: spec.twin_of for split, spec in (expected or {}).items() if spec.twin_of}
    for a in cells:
        for split, twin in twins.items():
            if split in cells[a] and twin in cells[a]:
                summary[a][split]["twin_drop"] = {"from": twin, **paired_differences(cells[a][twin].rows,
                                                                                      cells[a][split].rows)}
    lacking = missing_episodes(cells, table_agents, expected) if expected else []
    lines = ["**Partial, not a result:** these cells do not hold the protocol set's episodes yet ("
             + "; ".join(lacking) + "). No number below is to be read or published until every cell is whole; "
             "`navigate bench` resumes them.", ""] if lacking else []
    paper = PAPER.get(table or "", {})
    lines += [f"**Table {table}**, in the paper's layout, with the paper's numbers beside ours.", ""] if table else []
    lines += _main_table(summary, agents, splits, paper, PAPER_NOT_RUN.get(table or "", {}))
    lines += ["", "[low, high]: 95% home-clustered bootstrap intervals (homes resampled with their episodes, BCa, "
              "9999 resamples, seed 0); (n) episodes, over (h) homes."
              + (" Paper: the paper's HM3D-val / HM3D-val-hard numbers for the row it stands for "
                 "(each comparison system's stand-in: docs/baselines.md)." if paper else "")]
    lines += _paired_table(summary, agents, splits, baseline)
    lines += _twin_drops(summary, agents, splits, paper)
    lines += _paper_orderings(summary, agents, baseline, paper)
    lines += _diagnostics(summary, agents, splits)
    rows = [r for c in cells.values() for cell in c.values() for r in cell.rows]
    hours = sum(r.get("seconds") or 0.0 for r in rows) / 3600
    took = f"{hours:.1f} h" if hours >= 0.1 else f"{hours * 60:.1f} min"
    lines += ["", f"Time: the table's {len(rows)} episodes took {took} of one process in all (the sum of their "
              "rows' seconds: each episode's loop, without loading its home); `--num-workers N` runs N at once.", "",
              *notes]
    md = "\n".join(lines) + "\n"
    if not pool:
        atomic_write_text(out / f"{name}.md", md)
        atomic_write_text(out / f"{name}.json", json.dumps(summary, indent=2))
    return md, lacking


def _main_table(summary: dict, agents: list[str], splits: list[str], paper: dict, not_run: dict) -> list[str]:
    def sr_spl(c: dict | None) -> str:
        if c is None:
            return "- | -"
        return (f"{format_ci(c['success_rate'], c['success_rate_ci95'])} ({c['episodes']}, {c['homes']}h) | "
                f"{format_ci(c['spl'], c['spl_ci95'])}")

    head = "| agent | " + " | ".join(f"{s} SR (n, h) | {s} SPL" for s in splits) + " |"
    rule = "|---|" + "---|---|" * len(splits)
    if paper:
        head += " paper row | " + " | ".join(f"paper {s} SR / SPL" for s in PAPER_SPLITS) + " |"
        rule += "---|" * (1 + len(PAPER_SPLITS))
    lines = [head, rule]
    for a in agents:
        line = f"| {a} | " + " | ".join(sr_spl(summary[a].get(s)) for s in splits) + " |"
        if paper:
            p = paper.get(a)
            line += (f" {p[0]} | {p[1]:.2f} / {p[2]:.3f} | {p[3]:.2f} / {p[4]:.3f} |" if p else " - | - | - |")
        lines.append(line)
    for row, (p, why) in not_run.items():
        lines.append(f"| ({why}) | " + " | ".join("- | -" for _ in splits) +
                     (f" | {row} | {p[0]:.2f} / {p[1]:.3f} | {p[2]:.2f} / {p[3]:.3f} |" if paper else " |"))
    return lines


def _paired_table(summary: dict, agents: list[str], splits: list[str], baseline: str) -> list[str]:
    rows = [f"| {a} | {s} | {p['n']} ({p['homes']}h) | {_signed_ci(p['success'])} | {p['wins']} / {p['losses']} | "
            f"{p['mcnemar_p']:.3f} | {_signed_ci(p['spl'])} |"
            for a in agents for s in splits if (p := summary[a].get(s, {}).get("paired"))]
    lines = ["", f"Paired against {baseline} over the same episodes (matched by id): the mean difference in SR and "
             "SPL with its home-clustered paired-bootstrap 95% interval; for SR also the discordant episodes (wins: "
             f"this agent succeeded and {baseline} failed; losses: the reverse) and the exact McNemar p-value "
             "(two-sided binomial test on them); - where undefined."]
    if not rows:
        return lines + ["", f"No agent shares a split with {baseline}."]
    return lines + ["", "| agent | split | n paired (h) | ΔSR [95% CI] | wins / losses | McNemar p | ΔSPL [95% CI] |",
                    "|---|---|---|---|---|---|---|", *rows]


def _twin_drops(summary: dict, agents: list[str], splits: list[str], paper: dict) -> list[str]:
    """Each agent's SR and SPL on a split minus its twin split (protocol version 4: val minus val_hard over
    twin episodes, which differ only in the goal image), paired, beside the paper's drop."""
    rows = []
    for a in agents:
        for s in splits:
            if d := summary[a].get(s, {}).get("twin_drop"):
                p = paper.get(a)
                rows.append(f"| {a} | {d['from']} - {s} | {d['n']} ({d['homes']}h) | {_signed_ci(d['success'])} | "
                            f"{d['wins']} / {d['losses']} | {d['mcnemar_p']:.3f} | {_signed_ci(d['spl'])} | "
                            f"{f'{p[1] - p[3]:+.2f}' if p else '-'} |")
    if not rows:
        return []
    return ["", "The goal image's cost: each agent's SR and SPL on val minus val_hard over the twin episodes "
            "(the same start and goal object, only the goal image re-sampled), paired, with the home-clustered 95% "
            "interval; wins: succeeded on val only; losses: on val_hard only. Paper: its HM3D-val minus "
            "HM3D-val-hard SR.", "",
            "| agent | splits | n twins (h) | ΔSR [95% CI] | wins / losses | McNemar p | ΔSPL [95% CI] | paper ΔSR |",
            "|---|---|---|---|---|---|---|---|", *rows]


def ordering_verdict(paper_delta: float, ours: dict) -> str:
    """Whether the paper's ordering of an agent against the baseline (the sign of ``paper_delta``) holds in
    ``ours`` (a paired difference: mean, low, high, the BCa interval, and ``percentile``, that interval's
    [low, high]): ``holds`` when both 95% intervals lie wholly on the paper's side of 0, ``reversed`` when both
    lie wholly on the other side, else ``not resolved`` with the side our mean falls on (and, where one
    interval alone excludes 0, that the methods disagree). With few discordant episodes BCa stretches or
    shrinks an interval's end where the percentile interval does not: a verdict must not hang on that."""
    if math.isnan(ours["mean"]):
        return "not resolved (no pairs)"
    if paper_delta == 0:
        return "not resolved (the paper ties them)"
    side = 1.0 if paper_delta > 0 else -1.0
    verdicts = set()
    for low, high in ((ours["low"], ours["high"]), tuple(ours.get("percentile") or (ours["low"], ours["high"]))):
        low, high = sorted((side * low, side * high))  # on the paper's side: > 0 (NaN: no interval)
        verdicts.add("holds" if low > 0 else "reversed" if high < 0 else "")
    if len(verdicts) == 1 and "" not in verdicts:
        return verdicts.pop()
    where = "our mean on the paper's side" if side * ours["mean"] > 0 else "our mean on the other side"
    return f"not resolved ({where}{'' if verdicts == {''} else '; BCa and percentile disagree'})"


def _paper_orderings(summary: dict, agents: list[str], baseline: str, paper: dict) -> list[str]:
    """Each of the paper's SR and SPL orderings against the baseline (agents with a paper row, on the paper's
    splits) beside ours, each interval by both methods, with :func:`ordering_verdict`."""
    if baseline not in paper:
        return []

    def percentile(d: dict) -> str:
        low, high = d.get("percentile") or (math.nan, math.nan)
        return "-" if math.isnan(low) else f"[{low:+.3f}, {high:+.3f}]"

    rows = []
    for a in (a for a in agents if a in paper and a != baseline):
        for k, s in enumerate(PAPER_SPLITS):
            if p := summary[a].get(s, {}).get("paired"):
                cells = []
                for j, m, d in ((1, "success", 2), (2, "spl", 3)):  # PAPER: (row, SR, SPL) per split
                    ours, base = paper[a][j + 2 * k], paper[baseline][j + 2 * k]
                    cells.append(f"{ours:.{d}f} - {base:.{d}f} = {ours - base:+.{d}f} | {_signed_ci(p[m])} | "
                                 f"{percentile(p[m])} | {ordering_verdict(ours - base, p[m])}")
                rows.append(f"| {a} | {s} | {' | '.join(cells)} |")
    if not rows:
        return []
    return ["", f"The paper's orderings against {baseline} (its SR and SPL differences) and ours: holds where both "
            "our paired 95% intervals (BCa, and the percentile interval of the same resamples) lie wholly on the "
            "paper's side of 0, reversed where both lie wholly on the other side, else not resolved.", "",
            "| agent | split | paper ΔSR | our ΔSR [BCa 95% CI] | percentile | SR ordering | paper ΔSPL | "
            "our ΔSPL [BCa 95% CI] | percentile | SPL ordering |", "|---|---|---|---|---|---|---|---|---|---|", *rows]


def _diagnostics(summary: dict, agents: list[str], splits: list[str]) -> list[str]:
    lines = ["", "How FEM decided, per agent and split: the share of episodes whose goal class, detected in I^g, was "
             "wrong (the agent searched for another class), whose goal instance entered D_O, whose "
             "goal entry got s_max > 0, and whose match was the goal or another instance of its class (judged with "
             "the simulator's ground truth, for this report only); NVSM calls per episode and the seconds of NVSM + "
             "VCICN per call; the main loop's median seconds per step (VCICN excluded); episodes per hour of one "
             "process (3600 s over the mean seconds an episode's agent loop took).", "",
             "| agent | split | goal class wrong | goal in D_O | goal s_max > 0 | matched goal | matched other | "
             "NVSM calls / ep | NVSM+VCICN s / call | main loop s / step | episodes / h |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for a in agents:
        for s in splits:
            if s in summary[a]:
                c = summary[a][s]
                lines.append(f"| {a} | {s} | {_num(c.get('goal_class_wrong'))} | {_num(c.get('goal_in_db'))} | "
                             f"{_num(c.get('goal_scored'))} | "
                             f"{_num(c.get('matched_goal'))} | {_num(c.get('matched_other'))} | "
                             f"{_num(c.get('nvsm_calls_per_episode'), '{:.1f}')} | "
                             f"{_num(c.get('nvsm_vcicn_s_per_call'), '{:.2f}')} | "
                             f"{_num(c['main_loop_s_per_step'])} | {_num(c['episodes_per_hour'], '{:.0f}')} |")
    lines += ["", f"Episodes lost at the goal: FEM matched (the goal or another instance) but the agent never called "
              f"STOP; the episode ended within {NEAR_GOAL_M} m of a goal view point without success. Stops without a "
              "match: the agent stopped with no frontier left (explored), or with frontiers on its map that the "
              "planner could not reach (unreachable). Out of steps: the episodes that used the whole step budget, "
              "and the share of their steps after which the robot stood where it was (turns, look-arounds, "
              "blocked moves).", "",
              f"| agent | split | episodes | matched, no STOP | within {NEAR_GOAL_M} m, no success | "
              "stopped: explored | stopped: unreachable | out of steps | their steps without moving |",
              "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {a} | {s} | {c['episodes']} | {_num(c.get('matched_no_stop'), '{}')} | "
              f"{_num(c.get('near_goal_no_success'), '{}')} | {_num(c.get('explored_stops'), '{}')} | "
              f"{_num(c.get('unreachable_stops'), '{}')} | {_num(c.get('budget_outs'), '{}')} | "
              f"{_num(c.get('budget_still_share'), '{:.2f}')} |"
              for a in agents for s in splits if (c := summary[a].get(s))]
    return lines + _step_table(summary, agents, splits)


def _share_rows(summary: dict, agents: list[str], splits: list[str], key: str, cells) -> list[str]:
    """A row per agent, split and episode set (all, and those out of steps: ``budget_<key>``) of the summary's
    ``key`` shares, its cells written by ``cells(shares)``."""
    rows = []
    for a in agents:
        for s in splits:
            c = summary[a].get(s) or {}
            for which, shares in (("all", c.get(key)), ("out of steps", c.get(f"budget_{key}"))):
                if shares:
                    rows.append(f"| {a} | {s} | {which} | {cells(shares)} |")
    return rows


def _step_table(summary: dict, agents: list[str], splits: list[str]) -> list[str]:
    """What the steps did (the rows' ``step_codes``): the share of all steps that moved the robot forward, were
    blocked forward steps, turns and the STOP, and of the steps of the episodes that ran out of steps."""
    rows = _share_rows(summary, agents, splits, "step_shares", lambda x: (
        f"{x['moved']:.3f} | {x['blocked']:.3f} | {x['turned left'] + x['turned right']:.3f} | {x['stop']:.3f} | "
        f"{x['still']:.3f}"))
    if not rows:
        return []
    return ["", "Where the steps go: the share of steps that moved the robot forward, that were forward steps it "
            "could not take (blocked), turns and the STOP, over all the episodes' steps and over those of the "
            "episodes that ran out of steps; still: every step that left the robot where it was.", "",
            "| agent | split | episodes | moved | blocked | turned | stop | still |",
            "|---|---|---|---|---|---|---|---|", *rows, *_phase_table(summary, agents, splits)]


def _phase_table(summary: dict, agents: list[str], splits: list[str]) -> list[str]:
    """The steps that left the robot where it was, by what they were for (the rows' ``agent_step_phases``):
    each phase's share of all steps."""
    from splatsearch.nav_metrics import STEP_PHASES

    names = list(STEP_PHASES.values())
    rows = _share_rows(summary, agents, splits, "still_by_phase", lambda x: " | ".join(
        [*(f"{x[n]:.3f}" for n in names), f"{sum(x.values()):.3f}"]))
    if not rows:
        return []
    return ["", "The steps that left the robot where it was, by what they were for: each phase's share of all "
            "steps (look around: the initial turn; frontier: on the way to one; approach: IEVE's; verify: a "
            "candidate visited once no frontier is left; to the goal: EP after a match).", "",
            "| agent | split | episodes | " + " | ".join(names) + " | still |",
            "|---|---|---|" + "---|" * (len(names) + 1), *rows]


def update_doc(doc: Path, md: str, table: str | None = None) -> None:
    """Replace what lies between the marker lines of ``table`` (:func:`doc_markers`, each a line of its own,
    so that prose may name them) in ``doc`` by ``md``, the rest untouched."""
    begin, end = doc_markers(table)
    lines = doc.read_text().split("\n")
    i = lines.index(begin) if begin in lines else -1
    j = lines.index(end, i + 1) if i >= 0 and end in lines[i + 1:] else -1
    if j < 0:
        raise UserError(f"{doc}: needs the lines {begin} and {end} (in that order) around the "
                        + (f"Table {table} report" if table else "tables"))
    atomic_write_text(doc, "\n".join([*lines[:i + 1], md.rstrip("\n"), *lines[j:]]))
