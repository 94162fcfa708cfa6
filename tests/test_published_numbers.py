"""The README's Table II result quotes only what `navigate report` wrote from the committed cells: every SR
or SPL with its interval, and every paired difference with its wins / losses and McNemar p, is a line of
results/bench/table2's tables (the issue's rule: a published number comes from a command anyone can rerun)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "results" / "bench" / "table2"


def _section(text: str, title: str) -> str:
    return text.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]


def _table_ii_prose() -> str:
    """docs/bench.md's words on Table II: between its heading and the table the report writes."""
    page = (ROOT / "docs" / "bench.md").read_text()
    return page.split("### Table II: test", 1)[1].split("<!-- bench:II:begin -->", 1)[0]


@pytest.mark.parametrize("quoted", [_section((ROOT / "README.md").read_text(), "Result: Table II on the test homes"),
                                    _table_ii_prose()], ids=["README", "docs/bench.md"])
def test_table_ii_is_quoted_from_its_cells(quoted):
    quoted = " ".join(quoted.split())  # a number and its interval may wrap across lines
    tables = "\n".join(p.read_text() for p in sorted(TABLES.glob("table*.md")))
    assert "Partial" not in (TABLES / "table.md").read_text()
    intervals = re.findall(r"[+-]?\d\.\d{3} \[[+-]?\d\.\d{3}, [+-]?\d\.\d{3}\]", quoted)
    assert len(intervals) >= 6
    for x in intervals:
        assert x in tables, x
    for wins, losses, p in re.findall(r"\((\d+) wins / (\d+) losses, McNemar p = (\d\.\d{3})\)", quoted) + \
            re.findall(r"\((\d+) / (\d+), p = (\d\.\d{3})\)", quoted) + \
            re.findall(r"\((\d+) wins, (\d+) losses, McNemar p = (\d\.\d{3})\)", quoted):
        assert f"| {wins} / {losses} | {p} |" in tables, (wins, losses, p)
