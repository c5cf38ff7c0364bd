"""The network: a small single-stage monocular 3D detector (CenterNet / SMOKE family) in torch.

Architecture (input ``(B, 3, H, W)`` with ``H, W`` multiples of 32, output stride 4)::

    stem    conv3x3/2                         -> C1 @ 1/2
    stage2  conv3x3/2, residual block         -> C2 @ 1/4
    stage3  conv3x3/2, residual block         -> C3 @ 1/8
    stage4  conv3x3/2, residual block         -> C4 @ 1/16
    stage5  conv3x3/2, residual block (dil.)  -> C4 @ 1/32
    neck    top-down: upsample x2 + 1x1 lateral + conv3x3, down to 1/4 (FPN-style)
    head    concat 2 ray channels ((u - c_x) / f_x, (v - c_y) / f_y) -> conv3x3 -> 1x1 outputs
            (the stride-4 level and the head are kept narrow: they dominate the cost)

The two *ray channels* give every output cell its viewing direction, so depth can be learned
from where an object stands in the image (its ground contact row) as well as from its apparent
size; with them the network is not translation invariant and can be trained on horizontal crops.

Output channels (see :class:`HeadLayout`): class heatmap logits, sub-pixel offset of the
projected 3D centre, log-depth, log Laplacian scale of the log-depth (aleatoric depth
uncertainty), log size ratio to the class mean ``(l, w, h)``, ``(sin, cos)`` of the
observation angle alpha and ``(sin, cos)`` of ``2 alpha``.

Why two orientation outputs: a regression of ``(sin alpha, cos alpha)`` alone collapses to the
zero vector wherever front and back look alike (the L1 optimum of a two-peaked target is its
median), which gives no heading at all (``docs/camera.md#two-orientation-outputs``).
``2 alpha`` is the same for both and is learnt precisely; the ``alpha`` vector then only has
to pick one of the two solutions (see :func:`fusionmot.camera.targets.decode`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

__all__ = ["ModelConfig", "HeadLayout", "MonoNet"]

#: Network output stride [px of the network input per output cell].
STRIDE = 4

#: The backbone and neck modules of :class:`MonoNet` (:meth:`MonoNet.features`): what a
#: bfloat16 :meth:`MonoNet.inference_copy` runs in bfloat16.
FEATURE_MODULES = (
    "stem", "stage2", "stage3", "stage4", "stage5",
    "lat5", "lat4", "lat3", "lat2", "reduce3", "smooth4", "smooth3", "smooth2",
)  # fmt: skip


def fold_batchnorm(net: nn.Module) -> None:
    """Fold, in place, each ``BatchNorm2d`` that directly follows a ``Conv2d`` in an
    ``nn.Sequential`` of ``net`` into that convolution (``fuse_conv_bn_eval``, eval-mode
    statistics); the BatchNorm becomes an ``nn.Identity``."""
    for mod in net.modules():
        if isinstance(mod, nn.Sequential) and len(mod) >= 2:
            conv, bn = mod[0], mod[1]
            if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                mod[0], mod[1] = fuse_conv_bn_eval(conv, bn), nn.Identity()


@dataclass(frozen=True)
class ModelConfig:
    """Width of the network.

    Attributes
    ----------
    channels : tuple of int
        ``(C1, C2, C3, C4)`` channels at strides 2, 4, 8, 16 (stride 32 reuses C4).
    neck : int
        Channels of the top-down path at strides 8 and 16.
    head : int
        Channels at stride 4 (last top-down level and the head), where most of the compute is.
    num_classes : int
        Heatmap channels.
    separate_rot : bool
        Give the four orientation outputs their own 3x3 conv branch instead of sharing the one
        head conv with heatmap, depth and size. Off by default (the shipped weights have none):
        no clear gain (``docs/camera.md#separate_rot``).
    """

    channels: tuple[int, int, int, int] = (16, 32, 64, 96)
    neck: int = 48
    head: int = 32
    num_classes: int = 3
    separate_rot: bool = False

    def __post_init__(self) -> None:
        if len(self.channels) != 4 or any(int(c) < 4 for c in self.channels):
            raise ValueError(f"ModelConfig.channels must be 4 ints >= 4, got {self.channels}")
        for name in ("neck", "head"):
            if int(getattr(self, name)) < 4:
                raise ValueError(f"ModelConfig.{name} must be >= 4, got {getattr(self, name)}")
        if int(self.num_classes) < 1:
            raise ValueError(f"ModelConfig.num_classes must be >= 1, got {self.num_classes}")


@dataclass(frozen=True)
class HeadLayout:
    """Slices of the output channels."""

    num_classes: int

    @property
    def heatmap(self) -> slice:
        return slice(0, self.num_classes)

    @property
    def offset(self) -> slice:
        return slice(self.num_classes, self.num_classes + 2)

    @property
    def log_depth(self) -> slice:
        return slice(self.num_classes + 2, self.num_classes + 3)

    @property
    def log_scale(self) -> slice:
        return slice(self.num_classes + 3, self.num_classes + 4)

    @property
    def dims(self) -> slice:
        return slice(self.num_classes + 4, self.num_classes + 7)

    @property
    def rot(self) -> slice:
        """``(sin alpha, cos alpha)``: the direction (decides front from back)."""
        return slice(self.num_classes + 7, self.num_classes + 9)

    @property
    def rot2(self) -> slice:
        """``(sin 2 alpha, cos 2 alpha)``: the axis, well defined even when front/back is not."""
        return slice(self.num_classes + 9, self.num_classes + 11)

    @property
    def total(self) -> int:
        return self.num_classes + 11


def _conv_bn(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class _Residual(nn.Module):
    """``relu(x + bn(conv(relu(bn(conv(x))))))``."""

    def __init__(self, c: int, dilation: int = 1) -> None:
        super().__init__()
        self.conv1 = _conv_bn(c, c, dilation=dilation)
        self.conv2 = nn.Conv2d(c, c, 3, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.bn2(self.conv2(self.conv1(x))))


class MonoNet(nn.Module):
    """The detector network (see the module docstring for the layout).

    ``forward(image, rays)`` takes a normalised image ``(B, 3, H, W)`` and the ray channels
    ``(B, 2, H / 4, W / 4)`` and returns raw outputs ``(B, HeadLayout.total, H / 4, W / 4)``.
    """

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = ModelConfig() if config is None else config
        c1, c2, c3, c4 = (int(c) for c in cfg.channels)
        n, nh = int(cfg.neck), int(cfg.head)
        self.layout = HeadLayout(int(cfg.num_classes))
        self.stem = _conv_bn(3, c1, stride=2)
        self.stage2 = nn.Sequential(_conv_bn(c1, c2, stride=2), _Residual(c2))
        self.stage3 = nn.Sequential(_conv_bn(c2, c3, stride=2), _Residual(c3))
        self.stage4 = nn.Sequential(_conv_bn(c3, c4, stride=2), _Residual(c4))
        self.stage5 = nn.Sequential(_conv_bn(c4, c4, stride=2), _Residual(c4, dilation=2))
        self.lat5 = nn.Conv2d(c4, n, 1)
        self.lat4 = nn.Conv2d(c4, n, 1)
        self.lat3 = nn.Conv2d(c3, n, 1)
        self.lat2 = nn.Conv2d(c2, nh, 1)
        self.reduce3 = nn.Conv2d(n, nh, 1)
        self.smooth4 = _conv_bn(n, n)
        self.smooth3 = _conv_bn(n, n)
        self.smooth2 = _conv_bn(nh, nh)
        self.head = nn.Conv2d(nh + 2, nh, 3, padding=1)
        self.out = nn.Conv2d(nh, self.layout.total, 1)
        self.rot_head: nn.Module | None = None
        if cfg.separate_rot:
            self.rot_head = nn.Sequential(
                nn.Conv2d(nh + 2, nh, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(nh, 4, 1)
            )
        self._init_outputs()

    def _init_outputs(self) -> None:
        lay = self.layout
        with torch.no_grad():
            self.out.weight.mul_(0.1)
            self.out.bias.zero_()
            self.out.bias[lay.heatmap] = -math.log((1 - 0.01) / 0.01)  # prior 0.01 (focal loss)
            self.out.bias[lay.offset] = 0.5
            self.out.bias[lay.log_depth] = math.log(20.0)
            self.out.bias[lay.rot.stop - 1] = 1.0  # cos alpha
            self.out.bias[lay.rot2.stop - 1] = 1.0  # cos 2 alpha
            if self.rot_head is not None:
                last = self.rot_head[-1]
                last.weight.mul_(0.1)
                last.bias.copy_(torch.tensor([0.0, 1.0, 0.0, 1.0]))

    def inference_copy(self, dtype: torch.dtype = torch.float32) -> MonoNet:
        """A copy for inference: BatchNorm folded into its convolution, channels-last memory.

        Each ``BatchNorm2d`` that follows a ``Conv2d`` becomes part of the convolution's
        weights and bias (``torch.nn.utils.fusion.fuse_conv_bn_eval``, with the running
        statistics, so eval mode only); the outputs equal ``self.eval()``'s to float
        rounding. Channels-last (NHWC) tensors suit torch's CPU convolutions better; together
        the network runs about a quarter faster on one core (``docs/camera.md#inference_copy``).
        Feed it ``image.contiguous(memory_format=torch.channels_last)``; the copy does not
        follow later changes of ``self``.

        Parameters
        ----------
        dtype : torch.float32 or torch.bfloat16
            Type of the backbone and neck (:data:`FEATURE_MODULES`). With ``torch.bfloat16``
            they run in bfloat16, about twice as fast on a CPU with native bfloat16 and slower
            than float32 on one without (``docs/camera.md#precision``). The image is cast on
            entry; the ray channels, the head and the output stay float32. The head is kept in
            float32 because its outputs need more than bfloat16's 8 significant bits: in
            bfloat16, log-depth steps by 2^-6, 1.6 % of the depth.

        Returns
        -------
        MonoNet
            A new network in eval mode; ``self`` (and its training mode) is left unchanged.

        Raises
        ------
        ValueError
            If ``dtype`` is neither ``torch.float32`` nor ``torch.bfloat16``.
        """
        if dtype not in (torch.float32, torch.bfloat16):
            raise ValueError(
                f"inference_copy dtype must be torch.float32 or torch.bfloat16, got {dtype!r}"
            )
        net = copy.deepcopy(self).eval()
        fold_batchnorm(net)
        for mod in net.modules():
            if isinstance(mod, _Residual):
                mod.conv2, mod.bn2 = fuse_conv_bn_eval(mod.conv2, mod.bn2), nn.Identity()
        for name in FEATURE_MODULES:
            getattr(net, name).to(dtype)
        return net.to(memory_format=torch.channels_last)

    def features(self, image: torch.Tensor) -> torch.Tensor:
        """Backbone and neck: ``(B, 3, H, W)`` -> ``(B, head, H / 4, W / 4)``."""
        x2 = self.stage2(self.stem(image))
        x3 = self.stage3(x2)
        x4 = self.stage4(x3)
        x5 = self.stage5(x4)
        p = self.lat5(x5)
        p = self.smooth4(self.lat4(x4) + F.interpolate(p, scale_factor=2.0, mode="nearest"))
        p = self.smooth3(self.lat3(x3) + F.interpolate(p, scale_factor=2.0, mode="nearest"))
        p = F.interpolate(self.reduce3(p), scale_factor=2.0, mode="nearest")
        return self.smooth2(self.lat2(x2) + p)

    def forward(self, image: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        # the casts are no-ops except in a bfloat16 inference copy (or under autocast), whose
        # features run in bfloat16 while the rays and the head stay float32
        p = self.features(image.to(self.stem[0].weight.dtype))
        with torch.autocast(device_type=image.device.type, enabled=False):
            x = torch.cat([p.to(rays.dtype), rays], dim=1)
            out = self.out(F.relu(self.head(x)))
            if self.rot_head is not None:
                rot = self.rot_head(x)
                out = torch.cat([out[:, : self.layout.rot.start], rot], dim=1)
        return out
