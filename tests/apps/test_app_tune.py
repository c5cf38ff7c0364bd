"""``fusionmot tune``: the grid, the objective, the train-only guard, and a sweep on local Ray."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

from fusionmot.apps import tune
from fusionmot.cli import main
from fusionmot.config import load_yaml, packaged_config

BASE = load_yaml(packaged_config("kitti.yaml"))


def _grid(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "grid.yaml"
    path.write_text(text)
    return path


def test_overrides_set_dotted_keys_in_a_copy() -> None:
    out = tune.apply_overrides(BASE, {"tracker.per_class.car.camera_gate": 40.0,
                                      "tracker.per_class.car.camera_max_distance": 5.0,
                                      "kitti.rrc2d.min_iou": 0.3})
    assert out["tracker"]["per_class"]["car"]["camera_gate"] == 40.0
    assert out["tracker"]["per_class"]["car"]["camera_max_distance"] == 5.0  # not in the YAML
    assert out["kitti"]["rrc2d"]["min_iou"] == 0.3
    assert BASE["tracker"]["per_class"]["car"]["camera_gate"] == 20.0  # the base is untouched
    assert tune.apply_overrides(BASE, {"kitti.output_max_age": 2})["kitti"]["output_max_age"] == 2
    with pytest.raises(ValueError, match=r"grid key 'tracker.mode.x': 'tracker.mode' is "
                                         r"'camera', not a mapping"):
        tune.apply_overrides(BASE, {"tracker.mode.x": 1})


def test_grid_keys_and_values_are_validated_by_the_config_loaders(tmp_path: Path) -> None:
    grid = tune.load_grid(_grid(tmp_path, "tracker.per_class.car.camera_gate: [10, 20, 40]\n"
                                          "kitti.box2d: [blend, projection]\n"), BASE)
    assert grid.keys == ("tracker.per_class.car.camera_gate", "kitti.box2d") and grid.size == 6
    cases = {
        "tracker.per_class.car.camera_gat: [10]\n":
            r"grid key 'tracker.per_class.car.camera_gat' = 10: .*unknown key\(s\) "
            r"\['camera_gat'\]",
        "kitti.detectors.pointrcnn.birth_min_score.car: [0.9, 2.0]\n":
            r"grid key 'kitti.detectors.pointrcnn.birth_min_score.car' = 2.0: .*\[0, 1\]",
        "kitti.box2d: [blend, sideways]\n": r"grid key 'kitti.box2d' = 'sideways'",
        "lidar.voxel: [0.1]\n": r"grid key 'lidar.voxel': unknown section 'lidar'",
        "kitti.box2d: blend\n": r"grid key 'kitti.box2d' must list the values to try",
        "kitti.box2d: []\n": r"must list the values",
        "[1, 2]\n": r"must map dotted config keys",
        "kitti..box2d: [blend]\n": r"is not a dotted config key",
    }
    for text, message in cases.items():
        with pytest.raises(ValueError, match=message):
            tune.load_grid(_grid(tmp_path, text), BASE)


def test_points_are_the_product_or_a_seeded_sample_of_it() -> None:
    grid = tune.Grid(("a", "b"), ((1, 2, 3), ("x", "y")))
    every = grid.points()
    assert every == [{"a": a, "b": b} for a in (1, 2, 3) for b in ("x", "y")]
    sample = grid.points(samples=4, seed=7)
    assert len(sample) == 4 and all(p in every for p in sample)
    assert len({json.dumps(p) for p in sample}) == 4  # without replacement
    assert sample == sorted(sample, key=every.index)  # in product order
    assert grid.points(samples=4, seed=7) == sample
    assert any(grid.points(samples=4, seed=s) != sample for s in range(8))
    assert grid.points(samples=99) == every
    with pytest.raises(ValueError, match="--samples must be >= 1"):
        grid.points(samples=0)


def test_objective_parses_and_ranks() -> None:
    table = {"car": {"HOTA": 70.0, "IDSW": 4}, "pedestrian": {"HOTA": 50.0, "IDSW": 2}}
    assert tune.Objective.parse("mean.HOTA").value(table) == 60.0
    assert tune.Objective.parse("HOTA") == tune.Objective("mean", "HOTA")
    assert tune.Objective.parse("pedestrian.HOTA").value(table) == 50.0
    assert tune.Objective.parse("car.IDSW").higher_is_better is False
    assert tune.Objective.parse("mean.HOTA").higher_is_better is True
    for bad in ("car.hota", "truck.HOTA", "mean.GT_IDs", ""):
        with pytest.raises(ValueError, match="--objective must be CLASS.METRIC"):
            tune.Objective.parse(bad)
    with pytest.raises(ValueError, match="class 'car' was not evaluated"):
        tune.Objective.parse("car.HOTA").value({"pedestrian": {"HOTA": 1.0}})


def test_held_out_splits_are_refused_before_anything_is_read(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "no_such_folder"
    for split in ("val", "all"):
        with pytest.raises(ValueError, match=f"--split '{split}' is refused: tuning reads the "
                                             "train split only"):
            tune.run_tune(None, tmp_path / "no_grid.yaml", missing, split, tmp_path / "o")
        assert main(["tune", "--grid", str(tmp_path / "no_grid.yaml"), "--split", split,
                     "--data", str(missing), "--out", str(tmp_path / "o")]) == 2
        assert "is refused" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.shared_data
def test_a_seqmap_outside_the_train_split_is_refused(shared_data: Path, tmp_path: Path) -> None:
    kitti = shared_data / "kitti"
    seqmap = tmp_path / "mixed.seqmap"
    seqmap.write_text("0003 empty 000000 000144\n0001 empty 000000 000447\n")
    with pytest.raises(ValueError, match=r"outside the train split: \['0001'\]"):
        tune.train_sequences(kitti, str(seqmap))
    seqs, name = tune.train_sequences(kitti, "train")
    assert name == "train" and len(seqs) == 10 and "0001" not in dict(seqs)


def test_without_ray_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'fusionmot\[tune\]'"):
        tune._import_ray()


@pytest.mark.slow  # one local Ray session (several seconds to start) and two KITTI runs
@pytest.mark.shared_data
def test_a_two_point_sweep_on_local_ray_matches_a_direct_kitti_run(
    shared_data: Path, tmp_path: Path, capsys
) -> None:
    pytest.importorskip("ray")
    kitti = shared_data / "kitti"
    seqmap = tmp_path / "two.seqmap"  # two short train sequences: cars (0003), people (0017)
    seqmap.write_text("0003 empty 000000 000144\n0017 empty 000000 000145\n")
    grid = _grid(tmp_path, "kitti.detectors.pointrcnn.output_min_score.car: [0.5, 0.85]\n")
    out = tmp_path / "tune"
    assert main(["tune", "--grid", str(grid), "--data", str(kitti), "--split", str(seqmap),
                 "--out", str(out), "--num-cpus", "2", "--no-progress"]) == 0
    assert "best point" in capsys.readouterr().out
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["rank"] for r in rows] == ["1", "2"]
    assert {r["kitti.detectors.pointrcnn.output_min_score.car"] for r in rows} == {"0.5", "0.85"}
    scores = [float(r["mean.HOTA"]) for r in rows]
    assert scores[0] > scores[1]  # sorted, and the two settings do differ
    for r in rows:
        assert float(r["mean.HOTA"]) == pytest.approx(
            (float(r["car.HOTA"]) + float(r["pedestrian.HOTA"])) / 2, abs=1e-12)
    assert (out / "results.md").read_text().count("\n| ") == 3  # header and two points

    direct = tmp_path / "direct"
    assert main(["kitti", "--config", str(out / "best.yaml"), "--data", str(kitti),
                 "--split", str(seqmap), "--out", str(direct), "--no-progress"]) == 0
    table = json.loads((direct / "metrics.json").read_text())["metrics"]
    assert float(rows[0]["car.HOTA"]) == table["car"]["HOTA"]
    assert float(rows[0]["pedestrian.HOTA"]) == table["pedestrian"]["HOTA"]
    summary = json.loads((out / "tune.json").read_text())
    assert summary["split"] == "two" and summary["sequences"] == ["0003", "0017"]
    assert summary["rows"][0]["metrics"] == table
