"""Packaging and presets: the wheel lists every package folder, the library and its four applications land
at the top of site-packages as they sit in a checkout, and the agent presets stand on the perception
preset."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import splatsearch.config
from splatsearch import layout
from splatsearch.agents import load_agent_config

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
ROOT = Path(__file__).resolve().parents[1]
APPLICATIONS = ("datagen", "train", "eval", "navigate")


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_in_the_wheel_and_the_applications_sit_beside_the_library():
    st = _setuptools()
    listed = set(st["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "splatsearch").rglob("__init__.py")}
    assert found <= listed, f"add {sorted(found - listed)} to [tool.setuptools] packages in pyproject.toml"
    for app in APPLICATIONS:
        assert app in listed and app not in st.get("package-dir", {})  # installed under its own name
        assert not list((ROOT / app).glob("*/__init__.py")), f"{app} grew a subpackage: list it in pyproject.toml"
    assert st["package-dir"] == {"splatsearch.configs": "configs"}
    assert {p.split(".")[0] for p in listed} == {"splatsearch", *APPLICATIONS}


def test_no_module_edits_sys_path():
    """The applications import as installed packages, in a checkout (pip install -e) and a wheel alike."""
    import re

    edits = [f"{p.relative_to(ROOT)}" for d in ("splatsearch", *APPLICATIONS) for p in (ROOT / d).rglob("*.py")
             if re.search(r"sys\.path\.(insert|append)", p.read_text())]
    assert edits == []


def test_the_wheel_carries_every_file_of_the_shipped_vcicn():
    from fnmatch import fnmatch

    from splatsearch.layout import SHIPPED_VCICN

    patterns = _setuptools()["package-data"]["splatsearch"]
    files = [p.relative_to(ROOT / "splatsearch").as_posix() for p in SHIPPED_VCICN.rglob("*") if p.is_file()]
    assert files and "models/vcicn_embedded/unet/diffusion_pytorch_model.safetensors" in files
    missing = [f for f in files if not any(fnmatch(f, p) and f.count("/") == p.count("/") for p in patterns)]
    assert not missing, f"add patterns for {missing} to [tool.setuptools.package-data] in pyproject.toml"


def test_a_checkout_finds_its_presets_and_applications_beside_the_package():
    import train.finetune

    assert layout.CONFIGS == ROOT / "configs"
    assert Path(train.finetune.__file__).resolve() == ROOT / "train" / "finetune.py"


def test_the_agent_presets_stand_on_the_perception_preset(tmp_path, monkeypatch):
    """Editing configs/perception/default.yaml reaches every agent; the agent presets and overrides win."""
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    perception = tmp_path / "configs" / "perception" / "default.yaml"
    perception.write_text(perception.read_text().replace("  f_O: 3 ", "  f_O: 5 ").replace("tau_m: 7 ", "tau_m: 9 "))
    monkeypatch.setattr(splatsearch.config, "CONFIG_ROOT", tmp_path / "configs")
    assert load_agent_config("no_nvsm").soim.f_O == 5
    assert load_agent_config("splatsearch").fem.tau_m == 10  # configs/agent/splatsearch.yaml sets it
    assert load_agent_config("splatsearch", ["soim.f_O=2"]).soim.f_O == 2


def _flat(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def test_agent_presets_state_only_what_differs_from_the_layer_below():
    import yaml

    from splatsearch.agent import AgentConfig
    from splatsearch.config import load_config, to_dict

    below = dict(_flat(to_dict(load_config(AgentConfig, "agent", [ROOT / "configs" / "perception" / "default.yaml"]))))
    full = dict(_flat(to_dict(load_agent_config("splatsearch"))))
    for path in sorted((ROOT / "configs" / "agent").glob("*.yaml")):
        base = below if path.stem == "splatsearch" else full
        same = [k for k, v in _flat(yaml.safe_load(path.read_text()) or {}) if base.get(k) == v]
        assert not same, f"{path.name} restates {same}: drop them (the layer below already says so)"


def test_default_presets_are_the_dataclasses_and_the_others_state_only_what_differs():
    """Each preset group (the entry points splatsearch.configs) and its dataclass: a group's ``default.yaml`` is
    the annotated defaults and must equal the dataclass; any other preset states only what differs (the agent
    presets stand on the perception preset instead: the tests above)."""
    import yaml

    from splatsearch.config import load_config, to_dict
    from splatsearch.config_reference import config_groups

    groups = {g: c for g, c in config_groups().items() if g != "agent"}
    # bench holds the bench protocol (splatsearch.protocol reads it; tests/test_bench_protocol.py)
    assert {p.name for p in (ROOT / "configs").iterdir()} == {*groups, "agent", "accelerate", "bench"}
    for group, cls in groups.items():
        defaults = dict(_flat(to_dict(cls())))
        for path in sorted((ROOT / "configs" / group).glob("*.yaml")):
            if path.stem == "default":
                assert load_config(cls, group, "default") == cls(), f"{path} differs from {cls.__name__}'s defaults"
                continue
            same = [k for k, v in _flat(yaml.safe_load(path.read_text()) or {}) if defaults.get(k) == v]
            assert not same, f"{path} restates {same}: drop them ({cls.__name__} already says so)"


def test_the_library_names_no_application_and_the_commands_come_from_entry_points():
    """The library imports no application (lint-imports' contract) and names none in a string either (a module
    path handed to importlib): the applications register their commands through the entry-point group
    `splatsearch.commands`, so every command group a user types is there."""
    import re
    from importlib.metadata import entry_points

    root = Path(__file__).resolve().parents[1] / "splatsearch"
    named = [f"{p.relative_to(root)}: {m.group(0)}" for p in root.rglob("*.py")
             for m in re.finditer(r"['\"](datagen|train|eval|navigate)\.[a-z_]+", p.read_text())]
    assert named == []
    groups = {e.value for e in entry_points(group="splatsearch.commands")}
    assert {g.split(":")[0] for g in groups} == {"datagen.commands", "eval.commands", "navigate.commands",
                                                 "splatsearch.config_reference"}
    from splatsearch.cli import build_parser

    commands = build_parser()._subparsers._group_actions[0].choices
    assert {"episodes", "datagen", "sim", "perception", "gaussians", "navigate", "eval", "quickstart", "vcicn",
            "config"} <= \
        set(commands)
