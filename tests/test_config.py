"""The strict YAML -> frozen dataclass loader."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from fusionmot.config import (
    available_configs,
    available_scenarios,
    from_dict,
    load_yaml,
    packaged_config,
    to_dict,
)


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


# ----------------------------------------------------------------------------- packaged configs

REPO_CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize(
    ("name", "repo_file"),
    [("default", "default.yaml"), ("kitti.yaml", "kitti.yaml"), ("sim/urban", "sim/urban.yaml"),
     ("camera_only", "camera_only.yaml")],
)
def test_packaged_config_by_name_is_the_shipped_file(name: str, repo_file: str) -> None:
    path = packaged_config(name)
    assert path.is_file() and path.read_bytes() == (REPO_CONFIGS / repo_file).read_bytes()


def test_packaged_config_refuses_unknown_names_and_lists_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"no packaged config 'defualt'.*'default\.yaml'"):
        packaged_config("defualt")
    with pytest.raises(ValueError, match="no packaged config"):
        packaged_config("../../pyproject.toml")  # nothing outside the package
    with pytest.raises(ValueError, match="must be a string"):
        packaged_config(REPO_CONFIGS / "default.yaml")  # type: ignore[arg-type]


def test_available_configs_and_scenarios_are_the_repository_files() -> None:
    assert available_configs() == sorted(
        p.relative_to(REPO_CONFIGS).as_posix() for p in REPO_CONFIGS.rglob("*.yaml"))
    assert available_scenarios() == sorted(p.stem for p in (REPO_CONFIGS / "sim").glob("*.yaml"))
    assert "urban" in available_scenarios()


def test_packaged_configs_load_from_any_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fusionmot import TrackerConfig
    from fusionmot.sim.scenario import Scenario, scenario_path

    monkeypatch.chdir(tmp_path)
    assert TrackerConfig.from_yaml(packaged_config("default")) == TrackerConfig()
    assert scenario_path("urban") == packaged_config("sim/urban.yaml")
    repo_urban = Scenario.from_yaml(REPO_CONFIGS / "sim" / "urban.yaml")
    assert Scenario.load("urban").config == repo_urban.config
    # a .yaml name is a path, relative to the working directory
    (tmp_path / "mine.yaml").write_text((REPO_CONFIGS / "sim" / "slope.yaml").read_text())
    assert scenario_path("mine.yaml") == Path("mine.yaml")
    assert Scenario.load("mine.yaml").config == Scenario.load("slope").config


def test_unknown_scenario_lists_the_packaged_names() -> None:
    from fusionmot.sim.scenario import Scenario

    with pytest.raises(ValueError, match=r"unknown scenario 'urbna'; packaged scenarios: \[.*"
                                         r"'urban'.*\] \(or give the path of a \.yaml file\)"):
        Scenario.load("urbna")
