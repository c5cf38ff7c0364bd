"""Bird's-eye plots and animations of tracks, measurements and ground truth (matplotlib).

* :func:`plot_errors` -- error over time per agent (pos, psi, v, omega), one run;
* :func:`plot_bev_tracks` -- map-frame bird's-eye view of ground-truth paths and track paths;
* :func:`animate_bev` -- animated ego-frame bird's-eye GIF: LiDAR points, cluster centroids,
  camera detections, tracks with ids and velocity arrows, ground-truth boxes.

matplotlib (and imageio for the GIF) are imported inside the functions, so importing this
module is cheap. Figures use the non-interactive Agg backend.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .classes import plot_colour
from .geometry import rot2d

__all__ = ["BevFrame", "plot_errors", "plot_bev_tracks", "animate_bev", "box_outline"]

_QUANT = (
    ("pos", "position error [m]"),
    ("psi_deg", "heading error [deg]"),
    ("v", "speed error [m/s]"),
    ("omega_deg", "yaw-rate error [deg/s]"),
)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def box_outline(x: float, y: float, psi: float, l: float, w: float) -> np.ndarray:
    """Closed (5, 2) outline of a footprint rectangle, for plotting."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]], dtype=float) * [l / 2, w / 2]
    return half @ rot2d(psi).T + [x, y]


def plot_errors(result: Any, path: str | Path, title: str = "") -> Path:
    """Plot the per-frame errors of every agent of one :class:`StateEvalResult`.

    Signed errors for psi, v and omega; the position error is a distance.
    """
    plt = _plt()
    fig, axes = plt.subplots(len(_QUANT), 1, figsize=(9, 9), sharex=True)
    for name, agent in result.agents.items():
        t = agent.series["t"]
        for ax, (q, _) in zip(axes, _QUANT, strict=True):
            ax.plot(t, agent.series[q], lw=1.2, label=name)
    for ax, (_, label) in zip(axes, _QUANT, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.5)
    axes[-1].set_xlabel("time [s]")
    axes[0].legend(ncol=4, fontsize=8, loc="upper right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_bev_tracks(
    truth_paths: Mapping[str, np.ndarray],
    track_paths: Mapping[int, np.ndarray],
    path: str | Path,
    ego_path: np.ndarray | None = None,
    static: Sequence[tuple[str, float, float, float, tuple[float, float, float]]] = (),
    title: str = "",
    label_min_frames: int = 20,
    label_spacing: float = 8.0,
) -> Path:
    """Map-frame bird's-eye view: ground-truth paths (thick) and track paths (thin, by id).

    Each track is drawn; its id is written once, at its last position, for the tracks that
    lived at least ``label_min_frames`` frames and, longest-lived first, only where no other
    label lies within ``label_spacing`` (so that the short tracks of clutter in ``lidar`` mode
    do not bury the picture under their ids).

    Parameters
    ----------
    truth_paths : mapping of name to ndarray (K, 2)
        Map positions of each agent (NaN rows are gaps).
    track_paths : mapping of track id to ndarray (K, 2)
        Map positions of each confirmed track over its life.
    ego_path : ndarray (K, 2), optional
        The ego's path.
    static : sequence of (kind, x, y, psi, dims)
        Static objects to draw as footprints.
    title : str
        The title (a default one when empty).
    label_min_frames : int
        Tracks reported in fewer frames than this get no id label.
    label_spacing : float
        Least distance between two id labels [m].
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 9))
    for kind, x, y, psi, dims in static:
        o = box_outline(x, y, psi, dims[0], dims[1])
        ax.fill(o[:, 0], o[:, 1], color="0.85" if kind == "building" else "0.7", lw=0)
    if ego_path is not None:
        ax.plot(ego_path[:, 0], ego_path[:, 1], "k--", lw=1.5, label="ego")
    for name, p in truth_paths.items():
        ax.plot(p[:, 0], p[:, 1], lw=5, alpha=0.35, label=f"{name} (truth)")
    cmap = plt.get_cmap("tab20")
    colours = {}
    for k, (tid, p) in enumerate(sorted(track_paths.items())):
        colours[tid] = cmap(k % 20)
        ax.plot(p[:, 0], p[:, 1], lw=1.2, color=colours[tid])
    # frame the ego's surroundings (agents may drive far away after leaving the sensors)
    if ego_path is not None:
        pts = ego_path[np.all(np.isfinite(ego_path[:, :2]), axis=1), :2]
        margin = 45.0
    else:
        pts = np.vstack(list(truth_paths.values()))
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        margin = 10.0
    view = None
    if len(pts):
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        view = (lo, hi)
    for tid, where in _label_positions(track_paths, label_min_frames, label_spacing, view):
        ax.annotate(str(tid), where, fontsize=7, color=colours[tid])
    ax.set_aspect("equal")
    ax.set_xlabel("map x [m]")
    ax.set_ylabel("map y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or "tracks (thin, labelled by id) vs ground truth (thick)")
    ax.text(0.01, 0.01, f"ids: tracks of >= {label_min_frames} frames, one label per "
            f"{label_spacing:g} m", transform=ax.transAxes, fontsize=7, color="0.3")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _label_positions(
    track_paths: Mapping[int, np.ndarray], min_frames: int, spacing: float,
    view: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[tuple[int, np.ndarray]]:
    """``(id, position)`` of the tracks to label (:func:`plot_bev_tracks`): at least
    ``min_frames`` positions, longest first, none within ``spacing`` [m] of an earlier one;
    the position is the track's last one inside ``view`` (``(low, high)`` corners [m])."""
    lived = []
    for tid, p in track_paths.items():
        finite = np.all(np.isfinite(p[:, :2]), axis=1)
        if np.count_nonzero(finite) < min_frames:
            continue
        if view is not None:
            finite &= np.all((p[:, :2] >= view[0]) & (p[:, :2] <= view[1]), axis=1)
        good = np.flatnonzero(finite)
        if len(good):
            lived.append((-len(np.flatnonzero(np.isfinite(p[:, 0]))), tid, p[good[-1], :2]))
    placed: list[tuple[int, np.ndarray]] = []
    for _, tid, where in sorted(lived, key=lambda item: item[:2]):
        if all(np.hypot(*(where - other)) >= spacing for _, other in placed):
            placed.append((tid, where))
    return placed


@dataclass
class BevFrame:
    """What one animation frame shows (ego frame).

    Attributes
    ----------
    t : float
        Time [s].
    points : ndarray, shape (N, 3)
        LiDAR points to draw (already subsampled).
    clusters : ndarray, shape (C, 2)
        LiDAR measurements (cluster centres).
    camera : list of tuple
        ``(x, y, psi, cls)`` of camera detections.
    tracks : list of tuple
        ``(id, x, y, psi, v, l, w, cls)`` of confirmed tracks.
    truth : list of tuple
        ``(name, x, y, psi, l, w)`` of ground-truth agents.
    """

    t: float
    points: np.ndarray
    clusters: np.ndarray
    camera: list[tuple[float, float, float, str]] = field(default_factory=list)
    tracks: list[tuple[int, float, float, float, float, float, float, str]] = field(
        default_factory=list
    )
    truth: list[tuple[str, float, float, float, float, float]] = field(default_factory=list)


def animate_bev(
    frames: Sequence[BevFrame],
    path: str | Path,
    fps: float = 5.0,
    extent: tuple[float, float, float, float] = (-10.0, 60.0, -35.0, 35.0),
    size_px: int = 560,
    title: str = "",
) -> Path:
    """Write an animated GIF of ego-frame bird's-eye views, with a legend below the view.

    LiDAR points are grey dots (darker = higher), cluster centres black crosses, camera
    detections coloured triangles with a heading tick, ground truth green dashed boxes, tracks
    solid boxes (colour = class) with their id and a velocity line ending in a dot (length =
    1 s of motion).

    Parameters
    ----------
    frames : sequence of BevFrame
        The frames, in order (at least one).
    path : path
        The GIF to write.
    fps : float
        Frames per second of the GIF.
    extent : (float, float, float, float)
        ``(x_min, x_max, y_min, y_max)`` of the view in the ego frame [m].
    size_px : int
        Width of the GIF [px] (its height adds the legend's rows).
    title : str
        Text before the time in each frame's corner.
    """
    import imageio.v2 as imageio
    from matplotlib.collections import LineCollection

    plt = _plt()
    if not frames:
        raise ValueError("animate_bev needs at least one frame")
    title_text = title
    dpi = 80
    legend_px = 50  # the legend's rows below the view
    fig = plt.figure(figsize=(size_px / dpi, (size_px + legend_px) / dpi), dpi=dpi)
    ax = fig.add_axes((0.11, (legend_px + 40) / (size_px + legend_px), 0.85,
                       (size_px - 60) / (size_px + legend_px)))
    x0, x1, y0, y1 = extent
    ax.set_xlim(y1, y0)  # y to the left, as seen from above with x up
    ax.set_ylim(x0, x1)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (forward)")
    ax.grid(alpha=0.2)
    ax.plot([0], [0], marker=(3, 0, 0), color="k", ms=10)
    # artists created once and updated per frame (ax.clear() per frame is ~5x slower)
    pts = ax.scatter([], [], s=0.3, c=[], cmap="Greys", vmin=-1.5, vmax=3.0, linewidths=0)
    truth_lc = LineCollection([], colors="g", linestyles="--", linewidths=0.8)
    track_lc = LineCollection([], linewidths=1.5)
    cam_lc = LineCollection([], linewidths=0.8)
    ax.add_collection(truth_lc)
    ax.add_collection(track_lc)
    ax.add_collection(cam_lc)
    (clus,) = ax.plot([], [], "kx", ms=4, mew=0.8)
    cam_pts = ax.scatter([], [], marker="^", s=25)
    vel_lc = LineCollection([], linewidths=1.2)  # velocity: 1 s of motion, dot at the tip
    ax.add_collection(vel_lc)
    tips = ax.scatter([], [], s=8)
    title = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top")
    dynamic = [pts, truth_lc, track_lc, cam_lc, clus, cam_pts, vel_lc, tips, title]
    _bev_legend(fig, sorted({c for f in frames for *_, c in (*f.tracks, *f.camera)}))
    for artist in dynamic:
        artist.set_animated(True)
    # blitting: the axes, ticks and grid are drawn once; each frame redraws only the artists
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for f in frames:
        labels = []
        if len(f.points):
            pts.set_offsets(np.column_stack([f.points[:, 1], f.points[:, 0]]))
            pts.set_array(np.clip(f.points[:, 2], -0.5, 3.0))
        else:
            pts.set_offsets(np.empty((0, 2)))
        truth_lc.set_segments(
            [box_outline(x, y, psi, l, w)[:, ::-1] for _n, x, y, psi, l, w in f.truth]
        )
        track_lc.set_segments(
            [box_outline(x, y, psi, l, w)[:, ::-1] for _i, x, y, psi, _v, l, w, _c in f.tracks]
        )
        track_lc.set_color([plot_colour(c) for *_, c in f.tracks])
        clus.set_data(f.clusters[:, 1], f.clusters[:, 0])
        if f.camera:
            cam = np.array([(y, x) for x, y, _p, _c in f.camera])
            cam_pts.set_offsets(cam)
            cam_pts.set_color([plot_colour(c) for *_, c in f.camera])
            cam_lc.set_segments(
                [[(y, x), (y + 1.2 * math.sin(p), x + 1.2 * math.cos(p))]
                 for x, y, p, _ in f.camera]
            )
            cam_lc.set_color([plot_colour(c) for *_, c in f.camera])
        else:
            cam_pts.set_offsets(np.empty((0, 2)))
            cam_lc.set_segments([])
        colors = [plot_colour(c) for *_, c in f.tracks]
        ends = [((y, x), (y + v * math.sin(p), x + v * math.cos(p)))
                for _i, x, y, p, v, *_ in f.tracks]
        vel_lc.set_segments(ends)
        vel_lc.set_color(colors)
        tips.set_offsets(np.array([e[1] for e in ends]).reshape(-1, 2))
        tips.set_color(colors)
        for tid, x, y, _p, _v, _l, _w, cls in f.tracks:
            if y0 < y < y1 and x0 < x < x1:
                labels.append(ax.text(y + 0.8, x + 0.8, str(tid), fontsize=8, weight="bold",
                                      color=plot_colour(cls), animated=True))
        title.set_text(f"{title_text}  t = {f.t:5.1f} s")
        fig.canvas.restore_region(background)
        for artist in dynamic + labels:
            ax.draw_artist(artist)
        fig.canvas.blit(fig.bbox)
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        for t in labels:
            t.remove()
    plt.close(fig)
    path = Path(path)
    imageio.mimsave(path, images, duration=1.0 / fps, loop=0)
    return path


def _bev_legend(fig: Any, classes: Sequence[str]) -> None:
    """The GIF's legend below its axes: what each mark is, and the colour of each class."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Line2D([], [], ls="", marker="o", ms=3, color="0.45", label="LiDAR points"),
        Line2D([], [], ls="", marker="x", ms=5, mew=1, color="k", label="LiDAR clusters"),
        Line2D([], [], ls="", marker="^", ms=6, color="0.3", label="camera detections"),
        Line2D([], [], ls="--", lw=1, color="g", label="ground truth"),
        Line2D([], [], lw=1.5, color="0.3", label="tracks (id)"),
        Line2D([], [], lw=1.2, color="0.3", marker="o", ms=3,
               label="track velocity (1 s)"),
    ]
    handles += [Patch(color=plot_colour(c), label=c) for c in classes]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=7, frameon=False,
               handlelength=1.8, columnspacing=1.2, borderaxespad=0.3)
