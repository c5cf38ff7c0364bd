"""Encoding labels into the network's targets and decoding its outputs back into objects.

Notation: ``P`` is the (3, 4) projection of the *network input* image (after resizing,
flipping and cropping; see :func:`affine_projection`), ``s = STRIDE = 4`` the output stride.

Encoding one object (:func:`encode`)
------------------------------------
* projected 3D centre ``(u, v) = pi(P, X_c)``; output cell ``(i, j) = floor((v, u) / s)``;
  sub-pixel offset ``o = (u, v) / s - (j, i)`` in [0, 1)^2;
* heatmap: a Gaussian of radius ``r(h_2d / s, w_2d / s)`` (CenterNet's radius for a box IoU
  of 0.7) centred on the cell, max-blended per class;
* log-depth ``log z`` of the centre (camera z);
* size ``log((l, w, h) / mean_c)``, a residual to the class mean;
* orientation ``(sin alpha, cos alpha)`` of the observation angle
  ``alpha = ry - atan2(x, z)`` (:func:`fusionmot.datasets.kitti.ry_to_alpha`), and the axis
  ``(sin 2 alpha, cos 2 alpha)``.

Decoding (:func:`decode`)
-------------------------
3x3 max-pool peak picking on the sigmoid heatmap, top-K, score threshold; then the inverse
of the above, with the centre back-projected at depth ``z`` through ``P``
(:func:`backproject`) and ``ry = alpha + atan2(x, z)``. The observation angle comes from the
axis, ``alpha_0 = atan2(sin 2a, cos 2a) / 2``, choosing ``alpha_0`` or ``alpha_0 + pi`` by the sign
of the dot product of ``(sin alpha_0, cos alpha_0)`` with the predicted ``alpha`` vector.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..datasets.kitti import ObjectLabel, alpha_to_ry, ry_to_alpha
from ..geometry import wrap_angle
from .model import STRIDE, HeadLayout

__all__ = [
    "STRIDE",
    "alpha_to_ry",
    "ry_to_alpha",
    "flip_label",
    "backproject",
    "project_centre",
    "affine_projection",
    "gaussian_radius",
    "draw_gaussian",
    "ray_channels",
    "Targets",
    "encode",
    "Decoded",
    "decode",
    "max_filter3",
    "mirror_output",
    "merge_flipped",
    "MIRROR_EDGE_RAMP",
]


def backproject(P: np.ndarray, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Camera-frame points ``(N, 3)`` that project to ``(u, v)`` at camera depth ``z``.

    With a zero-skew ``P = [[f_x, 0, c_x, p_0], [0, f_y, c_y, p_1], [0, 0, 1, p_2]]`` and
    ``w = z + p_2``: ``x = (u w - c_x z - p_0) / f_x``, ``y = (v w - c_y z - p_1) / f_y``.
    """
    u, v, z = (np.asarray(a, dtype=float) for a in (u, v, z))
    w = z + P[2, 3]
    x = (u * w - P[0, 2] * z - P[0, 3]) / P[0, 0]
    y = (v * w - P[1, 2] * z - P[1, 3]) / P[1, 1]
    return np.stack([x, y, z], axis=-1)


def project_centre(P: np.ndarray, centre: Sequence[float]) -> tuple[float, float]:
    """Pixel ``(u, v)`` of a camera-frame point through ``P``."""
    uvw = P[:, :3] @ np.asarray(centre, dtype=float) + P[:, 3]
    return float(uvw[0] / uvw[2]), float(uvw[1] / uvw[2])


def affine_projection(
    P: np.ndarray, scale: float = 1.0, crop_x: float = 0.0, flip_width: float | None = None
) -> np.ndarray:
    """``P`` of an image that was resized by ``scale``, then cropped at ``crop_x``, then flipped.

    Pixel maps compose as ``u' = A u`` with ``A = diag(s, s, 1)``, then ``u' - x_0``, so
    ``P' = A P`` (rows 0 and 1). A horizontal flip of a ``W``-wide image maps ``u -> W - u``; to
    keep ``f_x > 0`` it is expressed as a mirrored *world* (``x -> -x``, labels flipped with
    :func:`flip_label`) seen through ``P'' = [[f_x, 0, W - c_x, W p_2 - p_0], ...]``.
    """
    out = np.asarray(P, dtype=float).copy()
    out[:2] *= scale
    out[0, 2:] -= crop_x * out[2, 2:]
    if flip_width is not None:
        out[0, 2] = flip_width - out[0, 2]
        out[0, 3] = flip_width * out[2, 3] - out[0, 3]
    return out


def flip_label(label: ObjectLabel, width: float) -> ObjectLabel:
    """The label of the mirrored world used with a flipped image (see :func:`affine_projection`).

    ``x -> -x``, ``ry -> pi - ry`` (so ``alpha -> pi - alpha``), image box mirrored in ``width``.
    """
    x, y, z = label.centre
    x1, y1, x2, y2 = label.box2d
    return ObjectLabel(
        cls=label.cls,
        centre=(-x, y, z),
        dims=label.dims,
        ry=float(wrap_angle(math.pi - label.ry)),
        box2d=(width - x2, y1, width - x1, y2),
        truncated=label.truncated,
        occluded=label.occluded,
    )


def gaussian_radius(height: float, width: float, min_overlap: float = 0.7) -> float:
    """CenterNet's heatmap radius: the largest corner shift keeping IoU >= ``min_overlap``.

    The three cases (both corners shifted inwards, outwards, one of each) each give a
    quadratic ``a r^2 + b r + c = 0`` in the radius; the smallest root is returned.
    """
    h, w, m = float(height), float(width), float(min_overlap)
    b1 = h + w
    c1 = w * h * (1 - m) / (1 + m)
    r1 = (b1 - math.sqrt(b1**2 - 4 * c1)) / 2
    b2 = 2 * (h + w)
    c2 = (1 - m) * w * h
    r2 = (b2 - math.sqrt(b2**2 - 16 * c2)) / 8
    a3 = 4 * m
    b3 = -2 * m * (h + w)
    c3 = (m - 1) * w * h
    r3 = (-b3 + math.sqrt(b3**2 - 4 * a3 * c3)) / (2 * a3) / 2
    return max(0.0, min(r1, r2, r3))


def draw_gaussian(heatmap: np.ndarray, col: int, row: int, radius: int) -> None:
    """Max-blend ``exp(-(dx^2 + dy^2) / (2 sigma^2))``, ``sigma = (2 r + 1) / 6``, into (H, W)."""
    H, W = heatmap.shape
    sigma = (2 * radius + 1) / 6.0
    ys, xs = np.ogrid[-radius : radius + 1, -radius : radius + 1]
    g = np.exp(-(xs * xs + ys * ys) / (2 * sigma * sigma))
    x0, x1 = max(0, col - radius), min(W, col + radius + 1)
    y0, y1 = max(0, row - radius), min(H, row + radius + 1)
    if x0 >= x1 or y0 >= y1:
        return
    patch = g[y0 - row + radius : y1 - row + radius, x0 - col + radius : x1 - col + radius]
    np.maximum(heatmap[y0:y1, x0:x1], patch, out=heatmap[y0:y1, x0:x1])


def ray_channels(P: np.ndarray, out_h: int, out_w: int) -> np.ndarray:
    """Ray directions ``((u - c_x) / f_x, (v - c_y) / f_y)`` at the output-cell centres, (2, H, W).

    Cell ``(i, j)`` covers input pixels ``[s j, s j + s)``; its centre is ``u = s (j + 0.5)``.
    """
    u = STRIDE * (np.arange(out_w) + 0.5)
    v = STRIDE * (np.arange(out_h) + 0.5)
    ru = (u - P[0, 2]) / P[0, 0]
    rv = (v - P[1, 2]) / P[1, 1]
    out = np.empty((2, out_h, out_w), dtype=np.float32)
    out[0] = ru[None, :]
    out[1] = rv[:, None]
    return out


@dataclass
class Targets:
    """Training targets of one image (numpy; collated into a batch by the trainer).

    Attributes
    ----------
    heatmap : (C, H, W) float32
        Per-class Gaussians, 1 at object centres.
    weight : (H, W) float32
        Heatmap loss weight: 0 inside ignore regions, 1 elsewhere.
    index : (M,) int64
        Flat output-cell index ``i W + j`` of each object slot.
    mask : (M,) float32
        1 for used slots.
    cls : (M,) int64
        Class index.
    offset : (M, 2) float32
    log_depth : (M,) float32
    log_dims : (M, 3) float32
        ``log(dims / class mean)``.
    rot : (M, 2) float32
        ``(sin alpha, cos alpha)``.
    rot2 : (M, 2) float32
        ``(sin 2 alpha, cos 2 alpha)``.
    """

    heatmap: np.ndarray
    weight: np.ndarray
    index: np.ndarray
    mask: np.ndarray
    cls: np.ndarray
    offset: np.ndarray
    log_depth: np.ndarray
    log_dims: np.ndarray
    rot: np.ndarray
    rot2: np.ndarray


def encode(
    labels: Sequence[ObjectLabel],
    P: np.ndarray,
    out_shape: tuple[int, int],
    classes: Sequence[str],
    dim_means: Mapping[str, tuple[float, float, float]],
    max_objects: int = 64,
    max_occlusion: int = 2,
    max_truncation: float = 0.5,
    min_depth: float = 1.0,
    min_radius: int = 2,
) -> Targets:
    """Build the targets of one image (see the module docstring).

    Objects of an unknown class, too occluded (``occluded > max_occlusion``), too truncated,
    nearer than ``min_depth`` or whose centre falls outside the output grid become *ignore*
    regions (heatmap weight 0 over their 2D box) instead of positives or negatives.

    The Gaussian radius is at least ``min_radius`` cells: distant objects span only a cell or
    two at stride 4, and with a one-cell peak the neighbouring cells (nearly the same receptive
    field) are full negatives, which caps the learnable peak score near 0.5; a radius of 2
    turns them into penalty-reduced negatives (weight ``(1 - 0.49)^4``).
    """
    H, W = out_shape
    C = len(classes)
    heat = np.zeros((C, H, W), dtype=np.float32)
    weight = np.ones((H, W), dtype=np.float32)
    t = Targets(
        heatmap=heat,
        weight=weight,
        index=np.zeros(max_objects, dtype=np.int64),
        mask=np.zeros(max_objects, dtype=np.float32),
        cls=np.zeros(max_objects, dtype=np.int64),
        offset=np.zeros((max_objects, 2), dtype=np.float32),
        log_depth=np.zeros(max_objects, dtype=np.float32),
        log_dims=np.zeros((max_objects, 3), dtype=np.float32),
        rot=np.zeros((max_objects, 2), dtype=np.float32),
        rot2=np.zeros((max_objects, 2), dtype=np.float32),
    )
    k = 0
    for lab in labels:
        x1, y1, x2, y2 = (b / STRIDE for b in lab.box2d)
        ignore = (
            lab.cls not in classes
            or lab.occluded > max_occlusion
            or lab.truncated > max_truncation
            or lab.centre[2] < min_depth
        )
        if not ignore:
            u, v = project_centre(P, lab.centre)
            cu, cv = u / STRIDE, v / STRIDE
            j, i = math.floor(cu), math.floor(cv)
            ignore = not (0 <= j < W and 0 <= i < H) or k >= max_objects
        if ignore:
            c0, r0 = max(0, math.floor(x1)), max(0, math.floor(y1))
            c1, r1 = min(W, math.ceil(x2)), min(H, math.ceil(y2))
            if c1 > c0 and r1 > r0:
                weight[r0:r1, c0:c1] = 0.0
            continue
        c = classes.index(lab.cls)
        radius = max(min_radius, int(gaussian_radius(max(y2 - y1, 1.0), max(x2 - x1, 1.0))))
        draw_gaussian(heat[c], j, i, radius)
        t.index[k] = i * W + j
        t.mask[k] = 1.0
        t.cls[k] = c
        t.offset[k] = (cu - j, cv - i)
        t.log_depth[k] = math.log(lab.centre[2])
        t.log_dims[k] = np.log(np.asarray(lab.dims) / np.asarray(dim_means[lab.cls]))
        a = lab.alpha
        t.rot[k] = (math.sin(a), math.cos(a))
        t.rot2[k] = (math.sin(2 * a), math.cos(2 * a))
        k += 1
    # positives stay positives even when an ignore box overlaps them
    weight[heat.max(axis=0) >= 1.0] = 1.0
    return t


def mirror_output(flipped: torch.Tensor, layout: HeadLayout) -> torch.Tensor:
    """Map the raw output of a mirror image back onto the image (the flip test's second pass).

    ``flipped`` is the output ``(C_total, H, W)`` for the network input mirrored about its
    vertical centre line (the *padded* input, so that output cell ``j`` of one is cell
    ``W - 1 - j`` of the other; the cell centres ``s (j + 0.5)`` are symmetric), with the ray
    channels of the mirrored world (``affine_projection(P, flip_width=W_input)``). Mirroring
    maps ``alpha -> pi - alpha`` (see :func:`flip_label`) and the sub-pixel offset ``o_u`` to
    ``1 - o_u``; the vertical offset, depth, its scale and the dims do not change. Decoding
    the result through the image's ``P`` gives the boxes that decoding ``flipped`` through
    the mirrored world's ``P`` and mirroring them back (``x -> -x``, ``ry -> pi - ry``) gives.
    """
    if flipped.ndim != 3 or flipped.shape[0] != layout.total:
        raise ValueError(
            f"flipped must have shape ({layout.total}, H, W), got {tuple(flipped.shape)}"
        )
    back = torch.flip(flipped, dims=(2,)).clone()
    off_u = layout.offset.start
    back[off_u] = 1.0 - back[off_u]
    back[layout.rot.start + 1] = -back[layout.rot.start + 1]  # cos(pi - a) = -cos a
    back[layout.rot2.start] = -back[layout.rot2.start]  # sin(2 pi - 2 a) = -sin 2a
    return back


#: Width [network-input px] over which :func:`merge_flipped` fades the mirror pass out
#: towards the right edge of the image content (see there).
MIRROR_EDGE_RAMP = 64.0


def merge_flipped(
    output: torch.Tensor,
    flipped: torch.Tensor,
    layout: HeadLayout,
    content_width: float | None = None,
) -> torch.Tensor:
    """Average the raw output of an image with that of its mirror image (flip test).

    ``flipped`` is mapped back by :func:`mirror_output` and averaged with ``output``: the
    heatmap as probabilities (returned as logits again, so :func:`decode` takes the result
    unchanged), the rest as raw values.

    Both passes see the same object through a differently mirrored receptive field, so their
    errors are partly independent and the average has a lower heading error
    (``docs/camera.md#flip_test``).

    The mirrored pass sees the input's zero padding on its left, which training never
    shows, and near the image's right edge it finds fewer objects. With ``content_width``
    (the image's width before padding, network-input px) less than the padded width, the
    weight of the mirror pass at an output column whose centre lies ``d`` px left of that
    edge is
    ``0.5 min(1, max(0, d) / MIRROR_EDGE_RAMP)``, and the image's own pass has the rest:
    the mirror pass fades out over the last 64 px (128 px of a KITTI frame), which recovers
    the cars near the right edge that the plain average lost (``docs/camera.md#merge_flipped``).

    Parameters
    ----------
    output, flipped : torch.Tensor, shape (layout.total, H, W)
        Raw outputs of the image and of its mirror image (padded input mirrored whole).
    layout : HeadLayout
    content_width : float, optional
        Width of the image content in the network input [px], ``<= W * STRIDE``. ``None``,
        or the whole width (no padding, nothing unusual for the mirror pass to see), averages
        every column equally.
    """
    if output.shape != flipped.shape or output.ndim != 3 or output.shape[0] != layout.total:
        raise ValueError(
            f"output and flipped must both have shape ({layout.total}, H, W), got "
            f"{tuple(output.shape)} and {tuple(flipped.shape)}"
        )
    back = mirror_output(flipped, layout)
    width = output.shape[2] * STRIDE
    if content_width is not None and (
        isinstance(content_width, bool)
        or not isinstance(content_width, numbers.Real)
        or not 0 < content_width <= width  # False for NaN
    ):
        raise ValueError(
            f"content_width must be a number in (0, {width}] (network-input px), got "
            f"{content_width!r}"
        )
    w_mirror: torch.Tensor | float = 0.5
    if content_width is not None and content_width < width:  # padded: fade the mirror out
        u = (torch.arange(output.shape[2], dtype=output.dtype) + 0.5) * STRIDE
        w_mirror = 0.5 * torch.clamp((content_width - u) / MIRROR_EDGE_RAMP, 0.0, 1.0)
    merged = output + w_mirror * (back - output)
    p_own, p_back = torch.sigmoid(output[layout.heatmap]), torch.sigmoid(back[layout.heatmap])
    merged[layout.heatmap] = torch.logit(p_own + w_mirror * (p_back - p_own), eps=1e-7)
    return merged


@dataclass(frozen=True)
class Decoded:
    """Decoded objects of one image, in the network-input camera (arrays of length N).

    Attributes
    ----------
    cls : (N,) int64
    score : (N,) float64
        Heatmap peak value in [0, 1].
    centre : (N, 3) float64
        Camera-frame 3D centre [m].
    depth_sigma : (N,) float64
        Standard deviation of the centre's depth [m] (Laplacian scale ``b`` of log-depth:
        ``sigma_z = sqrt(2) b z``).
    dims : (N, 3) float64
        ``(l, w, h)`` [m].
    alpha, ry : (N,) float64
        Observation angle and yaw about camera +y [rad].
    uv : (N, 2) float64
        Projected centre in network-input pixels.
    axis_sigma : (N,) float64
        Spread of the heading axis [rad], from the length ``R`` of the regressed
        ``(sin 2 alpha, cos 2 alpha)``: trained towards a unit vector, the output is the mean
        of the directions the network finds plausible, so ``R`` is their mean resultant length
        and ``sqrt(-2 ln R) / 2`` their circular standard deviation (halved: the angle is
        doubled). 0 where ``R >= 1``. A short ``R`` goes with a large heading error
        (``docs/camera.md#axis_sigma``).
    side_margin : (N,) float64
        ``|r . (sin, cos)(alpha_0)|``, the margin of the front/back choice (its logistic loss
        is ``softplus(-4 margin)``): a small margin goes with more flips
        (``docs/camera.md#axis_sigma``).
    """

    cls: np.ndarray
    score: np.ndarray
    centre: np.ndarray
    depth_sigma: np.ndarray
    dims: np.ndarray
    alpha: np.ndarray
    ry: np.ndarray
    uv: np.ndarray
    axis_sigma: np.ndarray
    side_margin: np.ndarray

    def __len__(self) -> int:
        return len(self.score)


def max_filter3(x: torch.Tensor) -> torch.Tensor:
    """Maximum over each 3x3 neighbourhood of a ``(C, H, W)`` float tensor, the border
    padded with -inf: ``F.max_pool2d(x[None], 3, stride=1, padding=1)[0]`` exactly (a
    maximum has no rounding), as a row and then a column maximum of shifted views, about 10
    times faster on one core at 3 x 48 x 160 (the pooling kernel has a high fixed cost)."""
    if x.ndim != 3:
        raise ValueError(f"x must have shape (C, H, W), got {tuple(x.shape)}")
    C, H, W = x.shape
    pad = torch.full((C, H + 2, W + 2), -math.inf, dtype=x.dtype)
    pad[:, 1:-1, 1:-1] = x
    rows = torch.maximum(torch.maximum(pad[:, :, :-2], pad[:, :, 1:-1]), pad[:, :, 2:])
    return torch.maximum(torch.maximum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])


def decode(
    output: torch.Tensor,
    P: np.ndarray,
    layout: HeadLayout,
    dim_means: np.ndarray,
    threshold: float = 0.3,
    top_k: int = 50,
) -> Decoded:
    """Decode the raw output ``(C_total, H, W)`` of one image (see the module docstring).

    Parameters
    ----------
    output : torch.Tensor, shape (layout.total, H, W)
        Raw network output (heatmap as logits).
    P : ndarray, shape (3, 4)
        Projection of the network-input image.
    layout : HeadLayout
    dim_means : ndarray, shape (num_classes, 3)
        Class mean ``(l, w, h)`` [m], in heatmap-channel order.
    threshold : float
        Minimum peak score.
    top_k : int
        Maximum number of peaks considered.
    """
    if output.ndim != 3 or output.shape[0] != layout.total:
        raise ValueError(
            f"output must have shape ({layout.total}, H, W), got {tuple(output.shape)}"
        )
    _, H, W = output.shape
    heat = torch.sigmoid(output[layout.heatmap]).contiguous()
    peaks = heat * (max_filter3(heat) == heat)
    C = heat.shape[0]
    scores, flat = torch.topk(peaks.reshape(-1), min(top_k, C * H * W))
    keep = scores >= threshold
    scores, flat = scores[keep], flat[keep]
    cls = flat // (H * W)
    cell = flat % (H * W)
    i, j = cell // W, cell % W
    reg = output[:, i, j].T.double()  # (N, total)
    off = reg[:, layout.offset]
    u = ((j.double() + off[:, 0]) * STRIDE).numpy()
    v = ((i.double() + off[:, 1]) * STRIDE).numpy()
    log_z = reg[:, layout.log_depth.start].numpy()
    z = np.exp(log_z)
    b = np.exp(np.clip(reg[:, layout.log_scale.start].numpy(), -7.0, 3.0))
    cls_np = cls.numpy().astype(np.int64)
    dims = np.exp(np.clip(reg[:, layout.dims].numpy(), -3.0, 3.0)) * dim_means[cls_np]
    rot = reg[:, layout.rot].numpy()
    rot2 = reg[:, layout.rot2].numpy()
    alpha0 = 0.5 * np.arctan2(rot2[:, 0], rot2[:, 1])
    margin = np.sin(alpha0) * rot[:, 0] + np.cos(alpha0) * rot[:, 1]
    front = margin >= 0.0
    resultant = np.clip(np.hypot(rot2[:, 0], rot2[:, 1]), 1e-6, 1.0)
    alpha = np.asarray(wrap_angle(np.where(front, alpha0, alpha0 + np.pi)), dtype=float)
    centre = backproject(P, u, v, z)
    ry = alpha_to_ry(alpha, centre[:, 0], centre[:, 2]) if len(z) else np.zeros(0)
    return Decoded(
        cls=cls_np,
        score=scores.double().numpy(),
        centre=centre.reshape(-1, 3),
        depth_sigma=math.sqrt(2.0) * b * z,
        dims=dims.reshape(-1, 3),
        alpha=np.asarray(alpha, dtype=float).reshape(-1),
        ry=np.asarray(ry, dtype=float).reshape(-1),
        uv=np.stack([u, v], axis=-1).reshape(-1, 2),
        axis_sigma=(0.5 * np.sqrt(-2.0 * np.log(resultant))).reshape(-1),
        side_margin=np.abs(margin).reshape(-1),
    )
