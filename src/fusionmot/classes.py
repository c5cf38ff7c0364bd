"""The one registry of road-user classes: names, KITTI names, sizes, colours.

Everything the package knows *per class* that is not a tuning value of one component lives
here, so that a class is added or renamed in one place. Tuning values (the tracker's noise
levels, the detector's heading floors, the noise model's error rates, the evaluation
ranges) stay with the component they tune.

Three size tables, three concepts (each ``(l, w, h)`` [m]):

* :attr:`ClassInfo.kitti_dims`: a typical object of the class, close to the KITTI means.
  The simulator's scenarios give it to an agent without ``dims``, and the detection-noise
  model to its ghosts.
* :attr:`ClassInfo.render_dims`: the mean size of the road users that the training scenes
  draw (:class:`fusionmot.sim.scenes.SceneGenConfig`), and the size anchors that the CNN's
  size residuals refer to (``TrainConfig.dim_means``). The two are one concept: the anchor
  is the mean of what the network is shown. The shipped weights were trained with these
  values and store their own copy (``dim_means`` in the weights file), which is what
  :class:`fusionmot.camera.MonoDetector` uses, so changing them here changes only new
  training runs and new training scenes.
* :attr:`ClassInfo.track_dims`: the box the tracker assumes for a track of the class until
  a camera detection gives its size (``ClassParams.default_dims``, also spelt out in
  ``configs/default.yaml``). It is larger for cars than the KITTI mean, and the tracker's
  visible-surface correction of LiDAR centroids uses it, so unifying it with either table
  would move the tracker's figures; it is kept apart.

Order: :data:`CLASS_NAMES` is the order of the heatmap channels of detectors trained here
(a loaded detector uses the order its weights file records).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "ClassInfo",
    "CLASSES",
    "CLASS_NAMES",
    "KITTI_TRACKING_CLASSES",
    "class_info",
    "from_kitti_type",
    "plot_colour",
    "UNKNOWN_PLOT_COLOUR",
]

Dims = tuple[float, float, float]
RGB = tuple[float, float, float]


@dataclass(frozen=True)
class ClassInfo:
    """What the package knows about one road-user class.

    Attributes
    ----------
    name : str
        Lower-case name used everywhere in the code (``CameraMeasurement.cls``, configs).
    kitti_type : str
        KITTI's label ``type`` of the class (``Car``); KITTI's other types (``Van``,
        ``Truck``, ``Person_sitting``, ``DontCare``, ...) map to no class.
    kitti_tracking : bool
        Whether the KITTI tracking benchmark evaluates the class (cars and pedestrians).
    kitti_dims : (float, float, float)
        A typical object, ``(l, w, h)`` [m], close to the KITTI means (module docstring).
    render_dims : (float, float, float)
        Mean ``(l, w, h)`` [m] of the rendered training road users and the CNN's size
        anchors (module docstring).
    track_dims : (float, float, float)
        ``(l, w, h)`` [m] the tracker assumes until a camera measures the box.
    render_colour : (float, float, float)
        RGB in [0, 1] of the class in a simulated scenario (rendered images).
    plot_colour : str
        Matplotlib colour of the class in plots (:mod:`fusionmot.viz`).
    """

    name: str
    kitti_type: str
    kitti_tracking: bool
    kitti_dims: Dims
    render_dims: Dims
    track_dims: Dims
    render_colour: RGB
    plot_colour: str


#: The registry, in :data:`CLASS_NAMES` order.
CLASSES: tuple[ClassInfo, ...] = (
    ClassInfo(
        name="car",
        kitti_type="Car",
        kitti_tracking=True,
        kitti_dims=(3.9, 1.6, 1.56),
        render_dims=(4.2, 1.8, 1.55),
        track_dims=(4.5, 1.8, 1.6),
        render_colour=(0.7, 0.1, 0.1),
        plot_colour="tab:red",
    ),
    ClassInfo(
        name="pedestrian",
        kitti_type="Pedestrian",
        kitti_tracking=True,
        kitti_dims=(0.8, 0.6, 1.73),
        render_dims=(0.75, 0.6, 1.72),
        track_dims=(0.6, 0.6, 1.75),
        render_colour=(0.2, 0.3, 0.8),
        plot_colour="tab:blue",
    ),
    ClassInfo(
        name="cyclist",
        kitti_type="Cyclist",
        kitti_tracking=False,
        kitti_dims=(1.76, 0.6, 1.74),
        render_dims=(1.75, 0.6, 1.72),
        track_dims=(1.8, 0.6, 1.7),
        render_colour=(0.9, 0.6, 0.1),
        plot_colour="tab:orange",
    ),
)

#: The class names, in the heatmap-channel order of detectors trained here.
CLASS_NAMES: tuple[str, ...] = tuple(c.name for c in CLASSES)
#: The classes the KITTI tracking benchmark evaluates.
KITTI_TRACKING_CLASSES: tuple[str, ...] = tuple(c.name for c in CLASSES if c.kitti_tracking)
#: Plot colour of a class the registry does not know.
UNKNOWN_PLOT_COLOUR = "tab:purple"

_BY_NAME = {c.name: c for c in CLASSES}
_BY_KITTI = {c.kitti_type: c for c in CLASSES}


def class_info(name: str) -> ClassInfo:
    """The registry entry of class ``name``.

    Raises
    ------
    ValueError
        If ``name`` is not a class of the registry (the message lists them).
    """
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown class {name!r}; the classes are {CLASS_NAMES}") from None


def from_kitti_type(kitti_type: str) -> str | None:
    """The class name of a KITTI label type (``"Car"`` -> ``"car"``); ``None`` for the types
    that are no class here (``Van``, ``DontCare``, ...)."""
    info = _BY_KITTI.get(kitti_type)
    return None if info is None else info.name


def plot_colour(name: str) -> str:
    """Matplotlib colour of class ``name``; :data:`UNKNOWN_PLOT_COLOUR` for another name."""
    info = _BY_NAME.get(name)
    return UNKNOWN_PLOT_COLOUR if info is None else info.plot_colour
