"""Typed configs: YAML presets in ``configs/`` loaded into dataclasses, ``key.sub=value`` overrides.

Every command builds its config with :func:`load_config` and writes the resolved result beside its
outputs with :func:`save_config`, so a run can always be repeated from its own folder.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .atomic import atomic_write_text
from .errors import UserError
from .layout import CONFIGS

T = TypeVar("T")

#: Root of the YAML presets (``configs/<group>/<name>.yaml``): the checkout's, or the wheel's copy.
CONFIG_ROOT = CONFIGS


class ConfigError(UserError):
    """A preset, key or value that does not fit the config dataclass."""


def preset_path(group: str, name_or_path: str | os.PathLike) -> Path:
    """Resolve a preset name (``configs/<group>/<name>.yaml``) or an explicit YAML path."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise ConfigError(f"config file {p} does not exist")
        return p
    candidate = CONFIG_ROOT / group / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = sorted(q.stem for q in (CONFIG_ROOT / group).glob("*.yaml"))
        raise ConfigError(f"unknown {group} preset {name_or_path!r}; known presets: {known} (or pass a .yaml path)")
    return candidate


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Convert a YAML value to the annotated field type, raising ConfigError naming the key."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except ConfigError:  # try the next member of the union
                continue
        raise ConfigError(f"{where}: {value!r} fits none of {tp}")
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {value!r}")
        return from_dict(tp, value, where)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        inner = args[0] if args else Any
        items = [_coerce(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected true/false, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if tp is str:
        if isinstance(value, (str, int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    return value


def from_dict(cls: type[T], data: dict, where: str = "") -> T:
    """Build dataclass ``cls`` from a nested dict; unknown keys are an error that lists the known ones."""
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ConfigError(f"unknown config key(s) {sorted(unknown)} in {where or cls.__name__}; known: {sorted(names)}")
    kwargs = {k: _coerce(v, hints[k], f"{where}.{k}" if where else k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ValueError as e:  # a dataclass's __post_init__ refusing a value
        raise ConfigError(f"{where or cls.__name__}: {e}") from None


def to_dict(cfg: Any) -> dict:
    """Plain nested dict of a config dataclass (tuples become lists, for YAML)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(cfg)


def _merge(base: dict, upd: dict) -> dict:
    out = dict(base)
    for k, v in upd.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_overrides(overrides: list[str] | tuple[str, ...]) -> dict:
    """``["a.b=1", "c=[1,2]"]`` -> ``{"a": {"b": 1}, "c": [1, 2]}``; values are parsed as YAML."""
    out: dict = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key.sub=value")
        key, raw = item.split("=", 1)
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = yaml.safe_load(raw) if raw != "" else ""
    return out


def load_config(cls: type[T], group: str | None = None,
                preset: str | os.PathLike | list[str | os.PathLike] | None = None,
                overrides: list[str] | tuple[str, ...] = ()) -> T:
    """Defaults of ``cls`` <- preset YAML(s) (``configs/<group>/<preset>.yaml`` or paths, applied in
    order: a list puts a variant on top of its base) <- overrides."""
    data = to_dict(cls())
    presets = [] if preset is None else preset if isinstance(preset, (list, tuple)) else [preset]
    for p in presets:
        path = preset_path(group or "", p)
        loaded = yaml.safe_load(path.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{path} must hold a mapping at its top level")
        data = _merge(data, loaded)
    data = _merge(data, parse_overrides(overrides))
    return from_dict(cls, data)


def save_config(cfg: Any, out_dir: str | os.PathLike, name: str = "config.yaml") -> Path:
    """Write the resolved config next to a run's outputs (atomically)."""
    return atomic_write_text(Path(out_dir) / name, yaml.safe_dump(to_dict(cfg), sort_keys=False))


def differing_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested dicts (a key missing on one side differs)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [k for key in sorted(set(a) | set(b), key=str)
                for k in differing_keys(a.get(key), b.get(key), f"{prefix}{key}.")]
    return [] if a == b else [prefix.rstrip(".")]


def check_resume(recorded: str | os.PathLike, cfg: Any) -> None:
    """Refuse to resume into a folder whose recorded config (``recorded``, as :func:`save_config` wrote it)
    differs from ``cfg``: the folder would mix two experiments. The error names the keys that differ."""
    path = Path(recorded)
    if not path.is_file():
        return
    diff = differing_keys(yaml.safe_load(path.read_text()) or {}, to_dict(cfg))
    if diff:
        raise UserError(f"{path.parent} was made with another config ({path.name}: {', '.join(diff)} differ); "
                        f"resuming would mix the two: give a new --out, or delete {path.parent} to start over")


def check_resume_args(folder: str | os.PathLike, name: str, values: dict) -> None:
    """The command-line values a folder's outputs depend on beside its config (a seed, a split, a count),
    recorded in ``folder/name`` by the first run; a rerun with other values is refused, naming them, since
    resuming would keep what the first run wrote and call it the second's."""
    path = Path(folder) / name
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, yaml.safe_dump(values, sort_keys=True))
        return
    recorded = yaml.safe_load(path.read_text()) or {}
    diff = differing_keys(recorded, values)
    if diff:
        said = ", ".join(f"--{k.replace('_', '-')} {recorded.get(k)} then, {values.get(k)} now" for k in diff)
        raise UserError(f"{path.parent} was made with other arguments ({said}; {path.name}); resuming would keep "
                        f"the first run's outputs as this one's: give a new --out, or delete {path.parent} to start "
                        "over")

