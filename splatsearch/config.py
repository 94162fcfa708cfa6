"""Typed configs: YAML presets in ``configs/`` loaded into dataclasses, ``key.sub=value`` overrides.

The dataclasses are the schema; OmegaConf's structured configs merge the presets and the overrides onto
it, check each value's type and resolve ``${...}`` interpolations, and the errors are one line that names
the key (an unknown one lists the known keys; a bad value says what the key takes).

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
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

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


_EXPECTED = {int: "an integer", float: "a number", bool: "true/false", str: "a string"}


def _expected(tp: Any) -> str:
    """What a value of annotation ``tp`` must be, in the words an error gives."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _expected(a) for a in args)
    if origin is tuple and args and args[-1] is not Ellipsis:
        return f"a list of {len(args)}"
    if origin in (list, tuple):
        return "a list"
    if dataclasses.is_dataclass(tp):
        return f"a mapping for {tp.__name__}"
    if tp is dict or origin is dict:
        return "a mapping"
    return _EXPECTED.get(tp, getattr(tp, "__name__", str(tp)))


def _field_type(owner: Any, name: str) -> Any:
    return typing.get_type_hints(owner).get(name) if dataclasses.is_dataclass(owner) else None


def _one_line(e: OmegaConfBaseException, cls: type) -> ConfigError:
    """OmegaConf's multi-line error as one line that names the key and what it takes."""
    key = e.full_key or ""
    owner = e.object_type if dataclasses.is_dataclass(e.object_type) else cls
    name = key.rsplit(".", 1)[-1]
    where = key.rsplit(".", 1)[0] if "." in key else owner.__name__
    if isinstance(e, ConfigKeyError) and _field_type(owner, name) is None:
        known = sorted(f.name for f in dataclasses.fields(owner))
        return ConfigError(f"unknown config key {name!r} in {where}; known: {known}")
    said = str(e.msg).splitlines()[0] if e.msg else type(e).__name__
    tp = _field_type(owner, name)
    return ConfigError(f"{key or cls.__name__}: expected {_expected(tp)}; {said}" if tp is not None
                       else f"{key or cls.__name__}: {said}")


def _build(cls: type[T], layers: list) -> T:
    """``cls``'s schema (its dataclass, OmegaConf's structured config) merged with ``layers`` in order,
    interpolations resolved, as a ``cls`` instance (its ``__post_init__`` checks run)."""
    try:
        schema = OmegaConf.structured(cls)
        OmegaConf.set_readonly(schema, False)  # frozen dataclasses (CameraSpec) are values, not locked nodes
        merged = OmegaConf.merge(schema, *layers)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as e:
        raise _one_line(e, cls) from None
    except ValueError as e:  # a dataclass's __post_init__ refusing a value
        raise ConfigError(f"{_refusing(merged) or cls.__name__}: {e}") from None


def _refusing(node: DictConfig, prefix: str = "") -> str:
    """The dotted key of the deepest config inside ``node`` whose dataclass refuses its values ('' if none)."""
    for key in node:
        child = node._get_node(key)
        if isinstance(child, DictConfig) and dataclasses.is_dataclass(OmegaConf.get_type(child)):
            try:
                OmegaConf.to_object(child)
            except ValueError:
                return _refusing(child, f"{prefix}{key}.") or f"{prefix}{key}"
    return ""


def from_dict(cls: type[T], data: dict) -> T:
    """Build dataclass ``cls`` from a nested dict; unknown keys are an error that lists the known ones."""
    return _build(cls, [data])


def to_dict(cfg: Any) -> dict:
    """Plain nested dict of a config dataclass (tuples become lists, as YAML reads them back)."""

    def plain(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return [plain(x) for x in v] if isinstance(v, (list, tuple)) else v

    return plain(OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True))


def parse_overrides(overrides: list[str] | tuple[str, ...]) -> DictConfig:
    """``["a.b=1", "c=[1,2]"]`` as a config (OmegaConf's dotlist: values parsed as YAML)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key.sub=value")
    return OmegaConf.from_dotlist(list(overrides))


def load_config(cls: type[T], group: str | None = None,
                preset: str | os.PathLike | list[str | os.PathLike] | None = None,
                overrides: list[str] | tuple[str, ...] = ()) -> T:
    """Defaults of ``cls`` <- preset YAML(s) (``configs/<group>/<preset>.yaml`` or paths, applied in
    order: a list puts a variant on top of its base) <- overrides; OmegaConf merges them onto ``cls``'s
    schema, checks each value's type and resolves ``${...}`` interpolations."""
    presets = [] if preset is None else preset if isinstance(preset, (list, tuple)) else [preset]
    layers = []
    for p in presets:
        path = preset_path(group or "", p)
        loaded = yaml.safe_load(path.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{path} must hold a mapping at its top level")
        layers.append(loaded)
    return _build(cls, [*layers, parse_overrides(overrides)])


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

