"""The class registry: its contents against what the shipped weights, the simulator, the KITTI
code and the tracker use."""

from __future__ import annotations

import pytest
import torch

from fusionmot.classes import (
    CLASS_NAMES,
    CLASSES,
    KITTI_TRACKING_CLASSES,
    UNKNOWN_PLOT_COLOUR,
    class_info,
    from_kitti_type,
    plot_colour,
)


def test_names_order_and_kitti_types() -> None:
    assert CLASS_NAMES == ("car", "pedestrian", "cyclist")
    assert [c.kitti_type for c in CLASSES] == ["Car", "Pedestrian", "Cyclist"]
    assert KITTI_TRACKING_CLASSES == ("car", "pedestrian")
    for c in CLASSES:
        assert class_info(c.name) is c
        assert from_kitti_type(c.kitti_type) == c.name
    for other in ("Van", "Truck", "Person_sitting", "DontCare", "car"):
        assert from_kitti_type(other) is None
    with pytest.raises(ValueError, match=r"unknown class 'van'.*'car', 'pedestrian', 'cyclist'"):
        class_info("van")
    with pytest.raises(ValueError, match="unknown class"):
        class_info(None)  # type: ignore[arg-type]


def test_the_shipped_weights_were_trained_with_the_registrys_classes_and_size_anchors() -> None:
    """The detector reads its anchors from its weights file; new training and the training
    scenes take them from the registry, so the two must agree for the shipped weights."""
    from fusionmot.camera.detector import WEIGHTS_PATH
    from fusionmot.camera.refine import GROUND_REFINER_PATH, REFINER_PATH
    from fusionmot.camera.train import TrainConfig
    from fusionmot.sim.scenes import SceneGenConfig

    if not WEIGHTS_PATH.is_file():
        pytest.skip("shipped weights not built yet")
    payload = torch.load(WEIGHTS_PATH, map_location="cpu", weights_only=True)
    assert tuple(payload["classes"]) == CLASS_NAMES
    for name in CLASS_NAMES:
        assert tuple(payload["dim_means"][name]) == class_info(name).render_dims
        assert TrainConfig().dim_means[name] == class_info(name).render_dims
        assert SceneGenConfig().classes[name].dims_mean == class_info(name).render_dims
    for path in (REFINER_PATH, GROUND_REFINER_PATH):
        refiner = torch.load(path, map_location="cpu", weights_only=True)
        assert tuple(refiner["classes"]) == CLASS_NAMES


def test_the_simulator_kitti_code_and_plots_read_the_registry() -> None:
    from fusionmot.apps.kitti import _KITTI_TYPE
    from fusionmot.datasets.kitti import KITTI_TYPES
    from fusionmot.eval.kitti import KITTI_CLASSES
    from fusionmot.sim.scenario import AGENT_KINDS, DEFAULT_COLORS, DEFAULT_DIMS
    from fusionmot.sim.world import OBJECT_KINDS

    assert KITTI_TYPES == {"Car": "car", "Pedestrian": "pedestrian", "Cyclist": "cyclist"}
    assert _KITTI_TYPE == {"car": "Car", "pedestrian": "Pedestrian", "cyclist": "Cyclist"}
    assert KITTI_CLASSES == ("car", "pedestrian")
    assert AGENT_KINDS == CLASS_NAMES and OBJECT_KINDS[:3] == CLASS_NAMES
    assert DEFAULT_DIMS["car"] == (3.9, 1.6, 1.56) == class_info("car").kitti_dims
    assert DEFAULT_DIMS["pedestrian"] == (0.8, 0.6, 1.73)
    assert DEFAULT_DIMS["cyclist"] == (1.76, 0.6, 1.74)
    assert DEFAULT_COLORS["car"] == (0.7, 0.1, 0.1) == class_info("car").render_colour
    assert [plot_colour(c) for c in CLASS_NAMES] == ["tab:red", "tab:blue", "tab:orange"]
    assert plot_colour("van") == UNKNOWN_PLOT_COLOUR == "tab:purple"


def test_the_trackers_default_boxes_are_the_registrys_track_dims() -> None:
    """``tracking/config.py`` still spells these out; the registry holds the same values."""
    from fusionmot.tracking.config import DEFAULT_PER_CLASS, TrackerConfig

    assert TrackerConfig().classes == CLASS_NAMES
    for name in CLASS_NAMES:
        assert DEFAULT_PER_CLASS[name].default_dims == class_info(name).track_dims
    assert class_info("car").track_dims == (4.5, 1.8, 1.6)
