"""Atomic writes: the old file survives a write that fails half-way, and a finished one replaces it."""

from __future__ import annotations

import pytest

from splatsearch.atomic import atomic_write, atomic_write_text


def test_a_failed_write_leaves_the_old_file_and_a_finished_one_replaces_it(tmp_path):
    path = atomic_write_text(tmp_path / "deep" / "record.json", "old")
    assert path.read_text() == "old"

    def half(tmp):
        tmp.write_text("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError, match="interrupted"):
        atomic_write(path, half)
    assert path.read_text() == "old"
    atomic_write_text(path, "new")
    assert path.read_text() == "new" and [p.name for p in path.parent.iterdir()] == ["record.json"]
