"""The README's Table II result and docs/bench.md's words on Tables II and III quote only what `navigate report`
wrote from the committed cells: every SR or SPL with its interval, and every paired difference with its wins /
losses and McNemar p, is a line of that table's folder of tables under results/bench (the issue's rule: a
published number comes from a command anyone can rerun)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "results" / "bench"


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def _prose(table: str, heading: str) -> str:
    """docs/bench.md's words on a table: between its heading and the table the report writes."""
    page = (ROOT / "docs" / "bench.md").read_text()
    return page.split(f"### Table {table}: {heading}", 1)[1].split(f"<!-- bench:{table}:begin -->", 1)[0]


@pytest.mark.parametrize("quoted,folder", [
    (_section((ROOT / "README.md").read_text(), "Result: Table II on the test homes"), "table2"),
    (_section((ROOT / "docs" / "results.md").read_text(),
              "Today: Table II on the test homes (protocol version 3, commit b2a8270)"), "table2"),
    (_prose("II", "test"), "table2"), (_prose("III", "tune"), "table3")],
    ids=["README", "docs/results.md", "docs/bench.md Table II", "docs/bench.md Table III"])
def test_tables_are_quoted_from_their_cells(quoted, folder):
    quoted = " ".join(quoted.split())  # a number and its interval may wrap across lines
    tables = "\n".join(p.read_text() for p in sorted((BENCH / folder).glob("table*.md")))
    assert "Partial" not in (BENCH / folder / "table.md").read_text()
    intervals = re.findall(r"[+-]?\d\.\d{3} \[[+-]?\d\.\d{3}, [+-]?\d\.\d{3}\]", quoted)
    assert len(intervals) >= 6
    for x in intervals:
        assert x in tables, x
    for wins, losses, p in re.findall(r"\((\d+) wins / (\d+) losses, McNemar p = (\d\.\d{3})\)", quoted) + \
            re.findall(r"\((\d+) / (\d+), p = (\d\.\d{3})\)", quoted) + \
            re.findall(r"\((\d+) wins, (\d+) losses, McNemar p = (\d\.\d{3})\)", quoted):
        assert f"| {wins} / {losses} | {p} |" in tables, (wins, losses, p)
