"""Encode -> decode round trips, angle conversions and the projection bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from fusionmot.camera.model import HeadLayout
from fusionmot.camera.targets import (
    MIRROR_EDGE_RAMP,
    STRIDE,
    affine_projection,
    alpha_to_ry,
    backproject,
    decode,
    encode,
    flip_label,
    gaussian_radius,
    max_filter3,
    merge_flipped,
    project_centre,
    ry_to_alpha,
)
from fusionmot.classes import CLASS_NAMES as CLASSES
from fusionmot.datasets.kitti import ObjectLabel, box_from_label, kitti_p2_calib, label_from_box
from fusionmot.geometry import Box3D

DIM_MEANS = {"car": (4.2, 1.8, 1.55), "pedestrian": (0.75, 0.6, 1.72), "cyclist": (1.75, 0.6, 1.72)}
P_HALF = affine_projection(kitti_p2_calib().P, scale=0.5)


def _label(cls: str, x: float, z: float, ry: float, dims=(4.0, 1.7, 1.5)) -> ObjectLabel:
    centre = (x, 1.65 - dims[2] / 2, z)
    uvs = []
    for dx in (-1, 1):
        for dz in (-1, 1):
            uvs.append(project_centre(P_HALF, (x + dx * dims[1] / 2, centre[1], z + dz * 1.0)))
    uvs = np.array(uvs)
    box2d = (uvs[:, 0].min(), uvs[:, 1].min() - 10, uvs[:, 0].max(), uvs[:, 1].max() + 10)
    return ObjectLabel(cls, centre, dims, ry, tuple(float(b) for b in box2d))


def _fake_output(t, layout: HeadLayout, H: int, W: int) -> torch.Tensor:
    """A network output that reproduces the targets exactly (logits from the heatmap)."""
    out = torch.zeros(layout.total, H, W)
    heat = torch.from_numpy(t.heatmap).clamp(1e-6, 1 - 1e-6)
    out[layout.heatmap] = torch.log(heat / (1 - heat))
    for k in np.nonzero(t.mask)[0]:
        i, j = divmod(int(t.index[k]), W)
        out[layout.offset, i, j] = torch.from_numpy(t.offset[k])
        out[layout.log_depth.start, i, j] = float(t.log_depth[k])
        out[layout.dims, i, j] = torch.from_numpy(t.log_dims[k])
        out[layout.rot, i, j] = torch.from_numpy(t.rot[k])
        out[layout.rot2, i, j] = torch.from_numpy(t.rot2[k])
    return out


def _four_labels(cyclist_ry: float = 3.0) -> list[ObjectLabel]:
    return [
        _label("car", -3.0, 12.0, 0.3),
        _label("car", 4.0, 27.5, -2.0),
        _label("pedestrian", 1.5, 8.0, 1.2, (0.8, 0.6, 1.75)),
        _label("cyclist", -6.0, 33.0, cyclist_ry, (1.8, 0.6, 1.7)),
    ]


def _assert_decodes_to(dec, labels: list[ObjectLabel]) -> None:
    """``dec`` holds exactly ``labels``' boxes (centre, dims, full yaw, class), each certain."""
    assert len(dec) == len(labels)
    for lab in labels:
        k = int(np.argmin(np.linalg.norm(dec.centre - np.array(lab.centre), axis=1)))
        np.testing.assert_allclose(dec.centre[k], lab.centre, atol=1e-4)
        np.testing.assert_allclose(dec.dims[k], lab.dims, rtol=1e-5)
        assert abs(math.remainder(dec.ry[k] - lab.ry, 2 * math.pi)) < 1e-5
        assert CLASSES[dec.cls[k]] == lab.cls
        assert dec.score[k] > 0.99
        assert dec.axis_sigma[k] == pytest.approx(0.0, abs=1e-3)
        assert dec.side_margin[k] == pytest.approx(1.0, rel=1e-6)  # (sin, cos) alpha kept whole


def test_encode_decode_round_trip_returns_the_boxes() -> None:
    labels = _four_labels()
    H, W = 48, 160
    t = encode(labels, P_HALF, (H, W), CLASSES, DIM_MEANS)
    assert t.mask.sum() == 4
    layout = HeadLayout(3)
    dim_arr = np.array([DIM_MEANS[c] for c in CLASSES])
    dec = decode(_fake_output(t, layout, H, W), P_HALF, layout, dim_arr, threshold=0.5)
    _assert_decodes_to(dec, labels)


def test_heading_axis_spread_from_the_length_of_the_axis_vector() -> None:
    """A unit axis vector is certain; one of length R has circular std sqrt(-2 ln R) / 2."""
    labels = [_label("car", -3.0, 12.0, 0.3), _label("car", 4.0, 27.5, -2.0)]
    H, W = 48, 160
    t = encode(labels, P_HALF, (H, W), CLASSES, DIM_MEANS)
    layout = HeadLayout(3)
    out = _fake_output(t, layout, H, W)
    assert list(np.nonzero(t.mask)[0]) == [0, 1]  # target slot k is label k
    i, j = divmod(int(t.index[1]), W)
    out[layout.rot2, i, j] *= 0.8  # the network hedges on the second car's axis
    out[layout.rot, i, j] *= 0.25  # ... and on its front / back
    dim_arr = np.array([DIM_MEANS[c] for c in CLASSES])
    dec = decode(out, P_HALF, layout, dim_arr, threshold=0.5)
    sure, short = (
        int(np.argmin(np.linalg.norm(dec.centre - np.array(lab.centre), axis=1)))
        for lab in labels
    )
    assert dec.axis_sigma[sure] == pytest.approx(0.0, abs=1e-3)
    assert dec.axis_sigma[short] == pytest.approx(0.5 * math.sqrt(-2 * math.log(0.8)), rel=1e-6)
    # the side margin is |r . (sin, cos)(alpha)| with |r| = 1 (then 0.25) and r along alpha
    assert dec.side_margin[sure] == pytest.approx(1.0, rel=1e-6)
    assert dec.side_margin[short] == pytest.approx(0.25, rel=1e-6)
    # the heading itself is unchanged by the shorter vectors
    for lab in labels:
        k = int(np.argmin(np.linalg.norm(dec.centre - np.array(lab.centre), axis=1)))
        assert abs(math.remainder(dec.ry[k] - lab.ry, 2 * math.pi)) < 1e-5


def test_ignored_objects_zero_the_heatmap_weight_and_are_not_targets() -> None:
    occluded = ObjectLabel(
        "car", (0.0, 0.9, 20.0), (4, 1.7, 1.5), 0.0, (100, 40, 140, 70), occluded=3
    )
    dontcare = ObjectLabel("ignore", (0.0, 0.0, 1.0), (1, 1, 1), 0.0, (200, 40, 240, 80))
    t = encode([occluded, dontcare], P_HALF, (48, 160), CLASSES, DIM_MEANS)
    assert t.mask.sum() == 0 and t.heatmap.max() == 0
    assert t.weight[12, 30] == 0 and t.weight[15, 55] == 0 and t.weight[2, 2] == 1


def test_alpha_ry_conversion() -> None:
    # object straight ahead: alpha == ry; object at 45 deg to the right (x = z): alpha = ry - pi/4
    assert ry_to_alpha(0.3, 0.0, 10.0) == pytest.approx(0.3)
    assert ry_to_alpha(0.3, 10.0, 10.0) == pytest.approx(0.3 - math.pi / 4)
    assert alpha_to_ry(-math.pi / 2, -5.0, 5.0) == pytest.approx(-math.pi / 4 - math.pi / 2)
    rng = np.random.default_rng(0)
    ry, x, z = rng.uniform(-math.pi, math.pi, 50), rng.uniform(-20, 20, 50), rng.uniform(1, 60, 50)
    back = alpha_to_ry(ry_to_alpha(ry, x, z), x, z)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back - ry))), 0.0, atol=1e-12)
    # wrap to (-pi, pi]
    assert ry_to_alpha(3.0, -10.0, 1.0) <= math.pi


def test_ego_camera_label_round_trip_and_kitti_yaw_convention() -> None:
    calib = kitti_p2_calib()
    # a car heading along ego +x (away from the camera) has KITTI ry = -pi/2
    lab = label_from_box("car", Box3D(20.0, 2.0, 0.75, 4.0, 1.8, 1.5, 0.0), calib)
    assert lab.ry == pytest.approx(-math.pi / 2)
    # heading to the ego's right (-y) is camera +x: ry = 0
    lab = label_from_box("car", Box3D(20.0, 2.0, 0.75, 4.0, 1.8, 1.5, -math.pi / 2), calib)
    assert lab.ry == pytest.approx(0.0, abs=1e-12)
    box = Box3D(14.0, -3.0, 0.8, 4.1, 1.8, 1.6, 2.5)
    back = box_from_label(label_from_box("car", box, calib), calib)
    np.testing.assert_allclose([back.x, back.y, back.z, back.psi], [14, -3, 0.8, 2.5], atol=1e-9)
    assert label_from_box("car", Box3D(-5.0, 0.0, 0.75, 4, 1.8, 1.5, 0.0), calib) is None


def test_backproject_inverts_projection_with_p2_translation() -> None:
    P = kitti_p2_calib().P
    pts = np.array([[2.0, 0.5, 10.0], [-7.0, 1.0, 45.0]])
    uv = np.array([project_centre(P, p) for p in pts])
    np.testing.assert_allclose(backproject(P, uv[:, 0], uv[:, 1], pts[:, 2]), pts, atol=1e-9)


def test_affine_projection_crop_scale_flip() -> None:
    P = kitti_p2_calib().P
    X = np.array([3.0, 0.8, 17.0])
    u, v = project_centre(P, X)
    u2, v2 = project_centre(affine_projection(P, scale=0.5, crop_x=40.0), X)
    assert (u2, v2) == pytest.approx((0.5 * u - 40.0, 0.5 * v))
    # flipped image of width W sees the mirrored world at u' = W - u
    W = 1242.0
    lab = ObjectLabel("car", tuple(X), (4, 1.8, 1.5), 0.4, (10, 20, 30, 40))
    fl = flip_label(lab, W)
    u3, v3 = project_centre(affine_projection(P, flip_width=W), fl.centre)
    assert (u3, v3) == pytest.approx((W - u, v))
    assert fl.alpha == pytest.approx(math.remainder(math.pi - lab.alpha, 2 * math.pi))
    assert fl.box2d == (W - 30, 20, W - 10, 40)


def test_merged_flip_test_output_decodes_to_the_boxes() -> None:
    """The mirror image's targets (encoded from the labels mirrored as in training: flip_label
    and affine_projection), mapped back by merge_flipped, agree with the image's own: the merge
    decodes to the original boxes. A wrong sign or offset in the mapping moves or turns them."""
    labels = _four_labels(cyclist_ry=2.6)
    H, W = 48, 160
    layout = HeadLayout(3)
    t = encode(labels, P_HALF, (H, W), CLASSES, DIM_MEANS)
    width = float(W * STRIDE)
    P_mirror = affine_projection(P_HALF, flip_width=width)
    t_mirror = encode([flip_label(lab, width) for lab in labels], P_mirror, (H, W), CLASSES,
                      DIM_MEANS)  # fmt: skip
    merged = merge_flipped(
        _fake_output(t, layout, H, W), _fake_output(t_mirror, layout, H, W), layout
    )
    dim_arr = np.array([DIM_MEANS[c] for c in CLASSES])
    _assert_decodes_to(decode(merged, P_HALF, layout, dim_arr, threshold=0.5), labels)


def test_merge_flipped_averages_log_depth_and_heatmap_probabilities() -> None:
    layout = HeadLayout(3)
    a = torch.zeros(layout.total, 4, 8)
    b = torch.zeros(layout.total, 4, 8)
    a[layout.log_depth.start] = math.log(10.0)
    b[layout.log_depth.start] = math.log(40.0)
    a[0, 1, 2] = math.log(0.9 / 0.1)  # p = 0.9 at column 2; the mirror says 0.5 at column 5
    out = merge_flipped(a, b, layout)
    np.testing.assert_allclose(out[layout.log_depth.start].exp().numpy(), 20.0, rtol=1e-6)
    assert float(torch.sigmoid(out[0, 1, 2])) == pytest.approx(0.7, rel=1e-5)
    assert float(torch.sigmoid(out[0, 1, 5])) == pytest.approx(0.5, rel=1e-5)
    # a mirrored offset o_u is 1 - o_u here; a vertical offset is the same
    b[layout.offset.start] = 0.25
    b[layout.offset.start + 1] = 0.25
    out = merge_flipped(a, b, layout)
    assert float(out[layout.offset.start, 0, 0]) == pytest.approx(0.5 * 0.75)
    assert float(out[layout.offset.start + 1, 0, 0]) == pytest.approx(0.5 * 0.25)
    with pytest.raises(ValueError, match="must both have shape"):
        merge_flipped(a, b[:, :, :4], layout)


def test_merge_flipped_fades_the_mirror_pass_out_at_the_right_edge_of_the_content() -> None:
    """With content_width, the mirror pass's weight falls from 1/2 to 0 over the last
    MIRROR_EDGE_RAMP px before the content's right edge (and stays 0 in the padding)."""
    layout = HeadLayout(3)
    a = torch.zeros(layout.total, 4, 40)  # 160 px wide; the content is 150 px
    b = torch.zeros(layout.total, 4, 40)
    a[layout.log_depth.start] = math.log(10.0)
    b[layout.log_depth.start] = math.log(40.0)  # the same in every column: mirroring is moot
    a[0] = math.log(0.9 / 0.1)
    out = merge_flipped(a, b, layout, content_width=150)
    assert MIRROR_EDGE_RAMP == 64.0
    # column j's centre is 4 j + 2 px: d = 150 - (4 j + 2) px from the edge
    for j, w_mirror in ((0, 0.5), (20, 0.5), (29, 0.25), (33, 0.125), (37, 0.0), (39, 0.0)):
        want_depth = math.exp(math.log(10.0) + w_mirror * math.log(4.0))
        assert float(out[layout.log_depth.start, 2, j].exp()) == pytest.approx(want_depth), j
        want_p = 0.9 + w_mirror * (0.5 - 0.9)
        assert float(torch.sigmoid(out[0, 1, j])) == pytest.approx(want_p, rel=1e-5), j
    # no padding (the content fills the width): no fade anywhere, as without content_width
    full = merge_flipped(a, b, layout, content_width=160.0)
    torch.testing.assert_close(full, merge_flipped(a, b, layout))
    assert float(torch.sigmoid(full[0, 1, 39])) == pytest.approx(0.7, rel=1e-5)
    for bad in (0, 161, float("nan"), "150", True):
        with pytest.raises(ValueError, match=r"content_width must be a number in \(0, 160\]"):
            merge_flipped(a, b, layout, content_width=bad)  # type: ignore[arg-type]


def test_gaussian_radius_grows_with_box_and_offsets_in_unit_square() -> None:
    assert 0 < gaussian_radius(5, 5) < gaussian_radius(20, 20)
    t = encode([_label("car", 1.0, 15.0, 0.0)], P_HALF, (48, 160), CLASSES, DIM_MEANS)
    assert np.all((t.offset[0] >= 0) & (t.offset[0] < 1))
    i, j = divmod(int(t.index[0]), 160)
    u, v = project_centre(P_HALF, (1.0, 1.65 - 0.75, 15.0))
    assert (j, i) == (int(u // STRIDE), int(v // STRIDE))
    assert t.heatmap[0, i, j] == 1.0


def test_max_filter3_is_max_pool2d_exactly() -> None:
    """The decoder's 3x3 peak filter against torch's pooling: plateaus (ties), corners and
    edges (the -inf padding), a NaN (propagated), single rows and columns, strided input."""
    from torch.nn import functional as F

    gen = torch.Generator().manual_seed(0)
    plateaus = torch.round(4 * torch.rand(2, 9, 11, generator=gen))
    cases = [torch.rand(3, 48, 160, generator=gen), torch.rand(2, 1, 7, generator=gen),
             torch.rand(1, 5, 1, generator=gen), plateaus,
             torch.rand(14, 48, 160, generator=gen).permute(0, 2, 1)[:3]]  # fmt: skip
    cases[0][1, 10, 20] = math.nan
    cases[0][0, 0, 0] = 2.0  # a corner peak
    for x in cases:
        ref = F.max_pool2d(x[None], 3, stride=1, padding=1)[0]
        got = max_filter3(x)
        assert got.shape == x.shape
        assert torch.equal(torch.isnan(got), torch.isnan(ref))
        assert torch.equal(torch.nan_to_num(got, nan=-1.0), torch.nan_to_num(ref, nan=-1.0))
    assert torch.isnan(max_filter3(cases[0])[1, 9:12, 19:22]).all()
    with pytest.raises(ValueError, match=r"shape \(C, H, W\)"):
        max_filter3(torch.zeros(1, 1, 4, 4))
