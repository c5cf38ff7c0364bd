"""The strict YAML -> frozen dataclass loader."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from fusionmot.config import from_dict, load_yaml, to_dict


@dataclass(frozen=True)
class Inner:
    gate: float = 1.0
    pair: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Outer:
    name: str = "a"
    inner: Inner = field(default_factory=Inner)
    per_class: dict[str, Inner] = field(default_factory=dict)
    maybe: Inner | None = None


def test_nested_mapping_builds_dataclasses() -> None:
    cfg = from_dict(
        Outer, {"name": "b", "inner": {"gate": 3, "pair": [1, 2]}, "per_class": {"car": {}},
                "maybe": {"gate": 2.0}}
    )
    assert cfg.inner == Inner(gate=3.0, pair=(1, 2))
    assert isinstance(cfg.inner.gate, float)
    assert cfg.per_class["car"] == Inner()
    assert cfg.maybe == Inner(gate=2.0)
    assert from_dict(Outer, to_dict(cfg)) == cfg


def test_unknown_key_is_an_error_that_names_it() -> None:
    with pytest.raises(ValueError, match=r"Outer.inner: unknown key\(s\) \['gat'\]"):
        from_dict(Outer, {"inner": {"gat": 1.0}})


def test_wrong_shapes_are_errors() -> None:
    with pytest.raises(ValueError, match="Outer.inner.pair must have 2 elements"):
        from_dict(Outer, {"inner": {"pair": [1, 2, 3]}})
    with pytest.raises(ValueError, match="Outer must be a mapping"):
        from_dict(Outer, [1, 2])


def test_load_yaml_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        load_yaml(bad)
    with pytest.raises(ValueError, match="does not exist"):
        load_yaml(tmp_path / "missing.yaml")


def test_load_yaml_refuses_a_repeated_key_and_names_both_lines(tmp_path: Path) -> None:
    """A plain YAML loader keeps the last of two keys silently."""
    path = tmp_path / "dup.yaml"
    path.write_text("tracker:\n  per_class:\n    car:\n      sigma_accel: 1.0\n"
                    "      sigma_accel: 3.0\n")
    with pytest.raises(ValueError, match=r"dup\.yaml.*'sigma_accel' is repeated \(lines 4 and 5\)"):
        load_yaml(path)
    # the same key in different mappings, anchors and merges are fine
    path.write_text("a: &base {x: 1, y: 2}\nb:\n  <<: *base\n  x: 3\nc: {x: 1}\n")
    assert load_yaml(path) == {"a": {"x": 1, "y": 2}, "b": {"x": 3, "y": 2}, "c": {"x": 1}}


def test_load_yaml_refuses_a_list_as_a_key(tmp_path: Path) -> None:
    path = tmp_path / "key.yaml"
    path.write_text("? [1, 2]\n: 3\n")
    with pytest.raises(ValueError, match=r"key\.yaml.*key \[1, 2\] is not a plain value"):
        load_yaml(path)


def test_load_yaml_names_a_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes("tracker: {mode: 'fus\xe9'}\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"latin1\.yaml' is not UTF-8 text"):
        load_yaml(path)
