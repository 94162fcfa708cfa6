"""navigate replay-check: rows of two bench folders compared on their outcome fields, never on timings."""

from __future__ import annotations

from splatsearch.cli import main
from test_bench_stats import _row, write_cell


def _rows(seconds):
    return [{**_row("s/0", i, i % 2, 0.5 * (i % 2)), "trajectory": [[0.0, 0.0], [0.25, float(i)]],
             "seconds": seconds} for i in range(4)]


def test_replay_check_counts_identical_rows_and_names_the_fields_that_differ(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    write_cell(a, "frontier_greedy", "val", _rows(1.0))
    moved = _rows(9.0)  # other timings everywhere: not a difference
    moved[1]["trajectory"] = [[0.0, 0.0], [0.0, 0.25]]
    moved[2].update(success=1.0, spl=0.7)
    write_cell(b, "frontier_greedy", "val", moved[:3])  # episode 3 only in a: not compared
    write_cell(a, "oracle", "val", _rows(1.0))  # only in a: no row of the table
    assert main(["navigate", "replay-check", "--out", str(a), "--against", str(b)]) == 0
    out = capsys.readouterr().out
    assert "| frontier_greedy | val | 3 | 1 | trajectory (1), success (1), spl (1) |" in out
    assert "1 of 3 rows identical." in out and "| oracle |" not in out


def test_replay_check_of_folders_without_common_cells_is_an_error(tmp_path, capsys):
    write_cell(tmp_path / "a", "oracle", "val", _rows(1.0))
    write_cell(tmp_path / "b", "oracle", "val_hard", _rows(1.0))
    assert main(["navigate", "replay-check", "--out", str(tmp_path / "a"), "--against", str(tmp_path / "b")]) == 2
    assert "hold no cell of the same agent and split" in capsys.readouterr().err
    assert main(["navigate", "replay-check", "--out", str(tmp_path / "a"), "--against", str(tmp_path / "c")]) == 2
    assert "is not a folder of bench cells" in capsys.readouterr().err
