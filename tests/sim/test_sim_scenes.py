"""Random training scenes: seeded renders, datasets in the KITTI object layout, frame sources."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from fusionmot.datasets.kitti import KittiObjectFolder
from fusionmot.sim.render import RENDER_VERSION
from fusionmot.sim.scenes import (
    ClassGen,
    RenderedFrames,
    SceneGenConfig,
    render_sample,
    training_calib,
    training_renders,
    write_sim_dataset,
)


def test_a_written_dataset_reads_back_scaled_and_is_kept_on_a_rerun(tmp_path: Path) -> None:
    root = write_sim_dataset(tmp_path / "d", 2, seed=5, scale=0.5)
    folder = KittiObjectFolder(root)
    assert folder.names == ["000000", "000001"]
    calib = training_calib()
    for i in range(2):
        frame = folder[i]
        assert frame.image.shape == (188, 621, 3)  # 1242 x 375 halved, rounded
        np.testing.assert_allclose(frame.P2[:2], calib.P[:2] * 0.5, rtol=1e-12)
        np.testing.assert_allclose(frame.P2[2], calib.P[2], rtol=1e-12)
        _, labels, _ = render_sample(calib, np.random.default_rng([5, i]))
        assert [lab.cls for lab in frame.labels] == [lab.cls for lab in labels]
        for got, want in zip(frame.labels, labels, strict=True):
            np.testing.assert_allclose(got.centre, want.centre, atol=1e-4)
            np.testing.assert_allclose(got.box2d, np.array(want.box2d) * 0.5, atol=0.006)
            assert got.occluded == want.occluded
    label = root / "label_2" / "000001.txt"
    label.write_text(label.read_text() + "\n")  # a frame already there is not redone
    write_sim_dataset(root, 3, seed=5, scale=0.5)
    assert label.read_text().endswith("\n\n") and len(KittiObjectFolder(root)) == 3
    with pytest.raises(ValueError, match="n_frames"):
        write_sim_dataset(tmp_path / "e", 0, seed=5)


def test_training_renders_are_keyed_by_seed_scale_and_renderer_version(tmp_path: Path) -> None:
    root = training_renders(tmp_path, 1, seed=3, scale=0.25)
    assert root == tmp_path / f"seed3_s0.25_r{RENDER_VERSION}"
    assert len(KittiObjectFolder(root)) == 1


def test_rendered_frames_are_render_sample_by_seed_and_index() -> None:
    frames = RenderedFrames.from_overrides({"hilly": 1.0, "clutter": [0, 0]})
    assert frames.scene == SceneGenConfig(hilly=1.0, clutter=(0, 0))
    again = pickle.loads(pickle.dumps(frames))  # worker processes get a copy
    image, calib, labels, ground = again(4, 2)
    want_image, want_labels, world = render_sample(training_calib(), np.random.default_rng([4, 2]),
                                                   frames.scene)  # fmt: skip
    np.testing.assert_array_equal(image, want_image)
    assert labels == want_labels and calib.width == 1242
    x, y = np.array([5.0, 30.0, 60.0]), np.zeros(3)
    np.testing.assert_array_equal(ground(x, y), world.ground.height(x, y))
    assert frames.describe()["hilly"] == 1.0
    assert RenderedFrames().describe() != frames.describe()
    with pytest.raises(ValueError, match=r"scene: unknown key\(s\) \['hily'\]"):
        RenderedFrames.from_overrides({"hily": 1.0})


def test_scene_config_refuses_an_unknown_class_and_bad_counts() -> None:
    gen = ClassGen((0, 1), (3.0, 10.0), (4.0, 1.8, 1.5), (0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="unknown class 'van'"):
        SceneGenConfig(classes={"van": gen})
    with pytest.raises(ValueError, match="ClassGen.count"):
        ClassGen((2, 1), (3.0, 10.0), (4.0, 1.8, 1.5), (0.1, 0.1, 0.1))
