"""Strict YAML loading for frozen-dataclass configs.

Each module defines its own frozen dataclass config (``TrackerConfig``, ``LidarConfig``,
...) and validates its values in ``__post_init__``. This module turns nested mappings
into those dataclasses, refusing unknown keys with a message that lists the valid ones.

The default configs ship inside the package (``fusionmot/configs/``, read through
:mod:`importlib.resources`), so an installed wheel finds them from any working directory;
the repository's top-level ``configs/`` is a byte-identical copy to read and edit.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import yaml

__all__ = [
    "from_dict",
    "load_yaml",
    "to_dict",
    "CONFIG_DIR",
    "packaged_config",
    "available_configs",
    "available_scenarios",
]

T = TypeVar("T")

_CONFIGS = resources.files(__package__).joinpath("configs")

#: The folder of the configs shipped in the package (``default.yaml``, ``kitti.yaml``,
#: ``sim/<scenario>.yaml``, ...), wherever fusionmot is installed. pip always installs onto
#: the file system, so this is a real folder.
CONFIG_DIR = Path(str(_CONFIGS))


def available_configs() -> list[str]:
    """Names of the packaged configs, relative to :data:`CONFIG_DIR` (``"sim/urban.yaml"``)."""
    names: list[str] = []
    stack: list[tuple[str, Any]] = [("", _CONFIGS)]
    while stack:
        prefix, folder = stack.pop()
        for entry in folder.iterdir():
            if entry.is_dir():
                stack.append((f"{prefix}{entry.name}/", entry))
            elif entry.name.endswith(".yaml"):
                names.append(prefix + entry.name)
    return sorted(names)


def available_scenarios() -> list[str]:
    """Names of the packaged simulation scenarios (``sim/<name>.yaml``), e.g. ``["urban"]``."""
    return sorted(n[len("sim/") : -len(".yaml")] for n in available_configs()
                  if n.startswith("sim/") and n.count("/") == 1)


def packaged_config(name: str) -> Path:
    """The file of a packaged config, by name: ``"default"``, ``"kitti.yaml"``, ``"sim/urban"``.

    Use it where a path is wanted, e.g. ``TrackerConfig.from_yaml(packaged_config("default"))``.

    Raises
    ------
    ValueError
        If no packaged config has that name; the message lists the ones there are.
    """
    if not isinstance(name, str):
        raise ValueError(f"config name must be a string, got {name!r}")
    key = name if name.endswith(".yaml") else f"{name}.yaml"
    available = available_configs()
    if key not in available:
        raise ValueError(f"no packaged config {name!r}; packaged configs: {available}")
    return CONFIG_DIR / key


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _convert(tp: Any, value: Any, where: str) -> Any:
    """Convert a YAML value into the annotated type ``tp`` (dataclasses, mappings, tuples)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if _is_dataclass_type(tp):
        if isinstance(value, tp):
            return value
        return from_dict(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        if len(non_none) == 1:
            return _convert(non_none[0], value, where)
        return value
    if origin in (dict, typing.Mapping) or tp in (dict,):
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a mapping, got {value!r}")
        key_tp, val_tp = args if args else (Any, Any)
        return {k: _convert(val_tp, v, f"{where}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a sequence, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ValueError(f"{where} must have {len(args)} elements, got {value!r}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in pairs)
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def from_dict(cls: type[T], data: Any, where: str | None = None) -> T:
    """Build the frozen dataclass ``cls`` from a mapping, recursing into nested configs.

    Raises
    ------
    ValueError
        If ``data`` is not a mapping or holds a key ``cls`` does not define.
    """
    where = where or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(
            f"{where}: unknown key(s) {unknown}; valid keys are {sorted(fields)}"
        )
    kwargs = {name: _convert(hints[name], value, f"{where}.{name}") for name, value in data.items()}
    return cls(**kwargs)


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key repeated in one mapping.

    Plain YAML loaders keep the last value of a repeated key silently; in a config file that
    is nearly always an editing mistake (two ``sigma_accel:`` lines), so it is an error here,
    in the spirit of unknown keys being errors.
    """


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode) -> dict:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # "<<: *anchor": its keys may be overridden, as YAML intends
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} is not a plain value (a list or mapping)",
                key_node.start_mark,
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None,
                f"key {key!r} is repeated (lines {seen[key] + 1} and "
                f"{key_node.start_mark.line + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    loader.flatten_mapping(node)
    return dict(loader.construct_pairs(node, deep=True))


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates
)


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file, with an error naming the file when it cannot be parsed.

    Raises
    ------
    ValueError
        If the file does not exist, is not UTF-8 text, is not valid YAML, or repeats a key
        within one mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {str(path)!r} does not exist")
    try:
        with path.open("r", encoding="utf-8") as fh:
            return yaml.load(fh, Loader=_StrictLoader)  # a SafeLoader: no arbitrary objects
    except yaml.YAMLError as exc:
        raise ValueError(f"config file {str(path)!r} is not valid YAML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(f"config file {str(path)!r} is not UTF-8 text: {exc}") from exc


def to_dict(config: Any) -> Any:
    """Turn a (nested) dataclass config back into plain YAML-serialisable data."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {f.name: to_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, dict):
        return {k: to_dict(v) for k, v in config.items()}
    if isinstance(config, (list, tuple)):
        return [to_dict(v) for v in config]
    return config
