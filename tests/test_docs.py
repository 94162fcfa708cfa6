"""What a reader relies on: the configuration reference covers every key and is current, and the code and
presets say what they do, not which issue made them."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_config_key_says_what_it_is_and_the_reference_is_current():
    from splatsearch.config_reference import config_groups, reference_markdown, undocumented

    groups = config_groups()
    assert {"agent", "train", "sim", "navigate", "datagen", "model", "perception"} <= set(groups)
    assert undocumented(groups) == [], "give each of these fields a comment on its line (or a help)"
    page = (ROOT / "docs" / "configuration.md").read_text()
    assert page == reference_markdown(groups), \
        "docs/configuration.md is stale: splatsearch config reference --out docs/configuration.md"
    assert "| `fem.tau_m` | int | `7` |" in page and "| `sim` | SimConfig | `-` | the sim group" in page


def test_a_field_without_a_line_is_found(tmp_path):
    from dataclasses import dataclass, field

    from splatsearch.config_reference import chosen_by, reference_markdown, undocumented

    @dataclass
    class Probe:
        said: int = 3  # paper: N_R
        told: float = field(default=0.5, metadata={"help": "ours: a help line"})
        silent: bool = True

    assert undocumented({"probe": Probe}) == ["probe.silent"]
    assert "| `said` | int | `3` | paper: N_R | paper |" in reference_markdown({"probe": Probe})
    assert (chosen_by("ours: x"), chosen_by("r_v (not given in the paper)"), chosen_by("Habitat IIN")) == \
        ("ours", "ours", "Habitat")


def test_no_code_or_preset_names_an_issue():
    found = [f"{p.relative_to(ROOT)}:{i}" for d in ("splatsearch", "datagen", "train", "eval", "navigate", "configs")
             for p in sorted((ROOT / d).rglob("*")) if p.suffix in (".py", ".yaml", ".txt", ".sh")
             and "episodes_v" not in str(p)
             for i, line in enumerate(p.read_text().splitlines(), 1) if re.search(r"\b[Ii]ssues? \d+", line)]
    assert found == [], "say what the code does, not which issue made it"


def test_the_results_page_holds_the_committed_tables_as_written():
    page = (ROOT / "docs" / "results.md").read_text()
    for table, folder in (("II", "table2"), ("III", "table3")):
        held = page.split(f"<!-- bench:{table}:begin -->\n", 1)[1].split(f"\n<!-- bench:{table}:end -->", 1)[0]
        assert held == (ROOT / "results" / "bench" / folder / "table.md").read_text().strip(), folder
    assert page.index("## Today") < 200  # today's result on the first screen


JOB_PAGES = ("harvest", "train", "evaluate", "navigate", "perception_models", "habitat", "scale", "paper_scale")


def test_the_readme_is_short_and_reaches_each_job_page_in_one_click():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    for job in JOB_PAGES:
        page = ROOT / "docs" / f"{job}.md"
        assert f"](docs/{job}.md)" in readme and len(page.read_text().splitlines()) <= 200, job
    index = (ROOT / "docs" / "index.md").read_text()
    linked = set(re.findall(r"\]\(([\w.]+\.md)", index))
    assert {f"{j}.md" for j in JOB_PAGES} | {"results.md", "configuration.md"} <= linked
    for name in linked:
        assert (ROOT / "docs" / name).is_file(), name
