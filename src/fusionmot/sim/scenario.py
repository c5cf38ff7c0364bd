"""YAML-defined driving scenarios with exact ground truth.

A scenario is an ego vehicle and a set of agents (cars, cyclists, pedestrians) that move in
a flat-or-sloped *map* frame, plus static clutter (parked cars, walls, poles, vegetation,
buildings). Each frame the simulator emits

* a :class:`~fusionmot.sim.world.World` snapshot in the ego frame (for the sensor models),
* the ego's :class:`~fusionmot.types.EgoMotion` (speeds over ground, body frame),
* the ground truth of every agent: relative ``x, y, psi`` in the ego frame and absolute
  ``v, omega``, the state the tracker estimates (paper, eq. for ``x = (x, y, psi, v, omega)``).

Motion
------
Every mover follows a *profile* of keyframes ``(t, v, omega)`` or ``(t, v, steer)``; speed and
yaw rate (or steering angle) are linear in time between keyframes, so accelerations are
piecewise constant and no quantity jumps. Two motion models turn the profile into a path:

``ctrv``
    Constant turn rate and velocity within each integration sub-step: the yaw rate is the
    profile's ``omega`` (pedestrians turning, the ego).
``bicycle``
    Kinematic bicycle: ``omega = v tan(delta) / L`` with steering angle ``delta`` and
    wheelbase ``L``. The box centre is taken as the reference point and the side-slip
    angle ``beta`` is neglected (small at urban lateral accelerations), so the velocity
    stays along the heading, as the tracker's CTRV model assumes.

Positions are integrated in closed form per sub-step (default 5 ms) with the mid-step
``v`` and ``omega`` (exact CTRV arcs), so the frame-to-frame truth is consistent with the
tracker's motion model to well below a millimetre per frame for constant controls.

Frames
------
The map frame is x east-ish, y north-ish, z up, with the ego starting where the YAML puts
it. The ego frame is the ego's yaw-only body frame (x forward, y left, z up, origin on the
ground under the ego's reference point). The ego's pitch and roll on a slope are neglected:
a grade ahead therefore appears as a rising/falling ground in the ego frame, which is the
case a ground-removal stage must handle. The map ground is a piecewise grade along map x
plus a cross slope along map y; in the ego frame it is approximated by rotating the grade
by the ego's heading (exact on a single-grade road and for an ego driving along map x).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import finite_float, nonneg_float, positive_float
from ..classes import CLASS_NAMES, CLASSES
from ..config import available_scenarios, from_dict, load_yaml, packaged_config
from ..geometry import Box3D, wrap_angle
from ..types import EgoMotion
from .world import OBJECT_KINDS, Ground, SceneObject, World

__all__ = [
    "Keyframe",
    "AgentConfig",
    "EgoConfig",
    "ClutterConfig",
    "ClutterRowConfig",
    "GroundConfig",
    "ScenarioConfig",
    "AgentTruth",
    "Frame",
    "Scenario",
    "PathGrid",
    "integrate_path",
    "AGENT_KINDS",
    "DEFAULT_DIMS",
    "scenario_path",
]

#: Kinds an agent can be: the road-user classes of :mod:`fusionmot.classes`.
AGENT_KINDS = CLASS_NAMES

#: Default box ``(l, w, h)`` [m] per kind (the registry's ``kitti_dims``, close to the KITTI
#: mean sizes, for the road users).
DEFAULT_DIMS: dict[str, tuple[float, float, float]] = {
    **{c.name: c.kitti_dims for c in CLASSES},
    "wall": (10.0, 0.3, 2.5),
    "pole": (0.3, 0.3, 4.0),
    "vegetation": (2.5, 2.5, 2.5),
    "building": (15.0, 10.0, 12.0),
}

#: Default RGB colour per kind, for rendering.
DEFAULT_COLORS: dict[str, tuple[float, float, float]] = {
    **{c.name: c.render_colour for c in CLASSES},
    "wall": (0.6, 0.6, 0.55),
    "pole": (0.3, 0.3, 0.3),
    "vegetation": (0.2, 0.55, 0.2),
    "building": (0.55, 0.5, 0.45),
}


@dataclass(frozen=True)
class Keyframe:
    """Control at time ``t``: speed and either yaw rate (ctrv) or steering angle (bicycle).

    Attributes
    ----------
    t : float
        Time [s] from the scenario start.
    v : float
        Speed over ground [m/s], >= 0.
    omega_deg : float
        Yaw rate [deg/s] (``ctrv`` model).
    steer_deg : float
        Front-wheel steering angle [deg] (``bicycle`` model), |steer| < 60.
    """

    t: float
    v: float
    omega_deg: float = 0.0
    steer_deg: float = 0.0

    def __post_init__(self) -> None:
        nonneg_float("Keyframe.t", self.t)
        nonneg_float("Keyframe.v", self.v)
        finite_float("Keyframe.omega_deg", self.omega_deg)
        if abs(finite_float("Keyframe.steer_deg", self.steer_deg)) >= 60.0:
            raise ValueError(f"Keyframe.steer_deg must be in (-60, 60), got {self.steer_deg}")


def _check_profile(where: str, profile: tuple[Keyframe, ...]) -> None:
    if not profile:
        raise ValueError(f"{where}.profile must hold at least one Keyframe")
    times = [k.t for k in profile]
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ValueError(f"{where}.profile times must be strictly increasing, got {times}")


@dataclass(frozen=True)
class EgoConfig:
    """The ego vehicle: start pose in the map and its speed / yaw-rate profile (ctrv)."""

    start: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    profile: tuple[Keyframe, ...] = (Keyframe(t=0.0, v=8.0),)

    def __post_init__(self) -> None:
        finite_float("EgoConfig.heading_deg", self.heading_deg)
        for i, s in enumerate(self.start):
            finite_float(f"EgoConfig.start[{i}]", s)
        _check_profile("EgoConfig", self.profile)


@dataclass(frozen=True)
class AgentConfig:
    """A moving road user.

    Attributes
    ----------
    name : str
        Unique name used in reports (``car_1``).
    kind : str
        ``car``, ``pedestrian`` or ``cyclist``.
    start : tuple of float
        Map position at ``t = 0`` [m].
    heading_deg : float
        Map heading at ``t = 0`` [deg].
    profile : tuple of Keyframe
        Speed and turn controls.
    model : str
        ``ctrv`` (keyframes give ``omega_deg``) or ``bicycle`` (``steer_deg``).
    wheelbase : float
        Bicycle wheelbase [m].
    dims : tuple of float, optional
        ``(l, w, h)`` [m]; the kind's default when omitted.
    color : tuple of float, optional
        RGB in [0, 1].
    """

    name: str
    kind: str
    start: tuple[float, float]
    heading_deg: float
    profile: tuple[Keyframe, ...]
    model: str = "ctrv"
    wheelbase: float = 2.7
    dims: tuple[float, float, float] | None = None
    color: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("AgentConfig.name must be a non-empty string")
        if self.kind not in AGENT_KINDS:
            raise ValueError(f"AgentConfig.kind must be one of {AGENT_KINDS}, got {self.kind!r}")
        if self.model not in ("ctrv", "bicycle"):
            raise ValueError(f"AgentConfig.model must be 'ctrv' or 'bicycle', got {self.model!r}")
        positive_float("AgentConfig.wheelbase", self.wheelbase)
        finite_float("AgentConfig.heading_deg", self.heading_deg)
        for i, s in enumerate(self.start):
            finite_float(f"AgentConfig.start[{i}]", s)
        if self.dims is not None:
            for d in self.dims:
                positive_float(f"AgentConfig({self.name}).dims", d)
        _check_profile(f"AgentConfig({self.name})", self.profile)


@dataclass(frozen=True)
class ClutterConfig:
    """One static object: a clutter kind, or a parked (``moving = False``) road user."""

    kind: str
    position: tuple[float, float]
    heading_deg: float = 0.0
    dims: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"ClutterConfig.kind must be one of {OBJECT_KINDS}, got {self.kind!r}")
        finite_float("ClutterConfig.heading_deg", self.heading_deg)
        if self.dims is not None:
            for d in self.dims:
                positive_float("ClutterConfig.dims", d)


@dataclass(frozen=True)
class ClutterRowConfig:
    """Objects placed along a segment from ``start`` to ``end`` every ``spacing`` metres.

    Each placement is jittered by ``N(0, jitter^2)`` along and across the row and kept with
    probability ``fill`` (seeded), which gives irregular rows of parked cars, poles or trees.
    """

    kind: str
    start: tuple[float, float]
    end: tuple[float, float]
    spacing: float
    heading_deg: float | None = None
    dims: tuple[float, float, float] | None = None
    jitter: float = 0.0
    fill: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(
                f"ClutterRowConfig.kind must be one of {OBJECT_KINDS}, got {self.kind!r}"
            )
        positive_float("ClutterRowConfig.spacing", self.spacing)
        nonneg_float("ClutterRowConfig.jitter", self.jitter)
        if not 0.0 < self.fill <= 1.0:
            raise ValueError(f"ClutterRowConfig.fill must be in (0, 1], got {self.fill}")


@dataclass(frozen=True)
class GroundConfig:
    """Map ground: piecewise grade along map x plus a cross slope along map y."""

    breaks: tuple[float, ...] = ()
    grades: tuple[float, ...] = (0.0,)
    cross_slope: float = 0.0

    def __post_init__(self) -> None:
        Ground(breaks=self.breaks, grades=self.grades, cross_slope=self.cross_slope)


@dataclass(frozen=True)
class ScenarioConfig:
    """A complete scenario.

    Attributes
    ----------
    name : str
        Scenario name.
    duration : float
        Length [s].
    rate : float
        Frame rate [Hz].
    seed : int
        Seed of the clutter placement (and of nothing else in the truth).
    substep : float
        Integration step [s].
    ego, agents, clutter, rows, ground
        The content, see the respective configs.
    """

    name: str = "scenario"
    duration: float = 20.0
    rate: float = 10.0
    seed: int = 0
    substep: float = 0.005
    ego: EgoConfig = field(default_factory=EgoConfig)
    agents: tuple[AgentConfig, ...] = ()
    clutter: tuple[ClutterConfig, ...] = ()
    rows: tuple[ClutterRowConfig, ...] = ()
    ground: GroundConfig = field(default_factory=GroundConfig)

    def __post_init__(self) -> None:
        positive_float("ScenarioConfig.duration", self.duration)
        positive_float("ScenarioConfig.rate", self.rate)
        if positive_float("ScenarioConfig.substep", self.substep) > 1.0 / self.rate:
            raise ValueError(
                f"ScenarioConfig.substep must be <= 1/rate = {1 / self.rate}, got {self.substep}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"ScenarioConfig.seed must be an int, got {self.seed!r}")
        names = [a.name for a in self.agents]
        if len(set(names)) != len(names):
            raise ValueError(f"ScenarioConfig.agents names must be unique, got {names}")


@dataclass(frozen=True)
class AgentTruth:
    """Ground truth of one agent at one frame.

    ``x, y, psi`` are relative to the ego (ego frame), ``v, omega`` absolute over ground,
    exactly the tracker's state ``(x, y, psi, v, omega)``. ``map_*`` are the map-frame pose.
    """

    name: str
    id: int
    cls: str
    x: float
    y: float
    psi: float
    v: float
    omega: float
    dims: tuple[float, float, float]
    z: float
    map_x: float
    map_y: float
    map_psi: float

    @property
    def state(self) -> np.ndarray:
        """``(x, y, psi, v, omega)`` as a (5,) array."""
        return np.array([self.x, self.y, self.psi, self.v, self.omega])


@dataclass(frozen=True)
class Frame:
    """One simulated instant.

    Attributes
    ----------
    index : int
        Frame number.
    t : float
        Time [s].
    ego : EgoMotion
        The ego's motion over the interval since the previous frame, as
        :meth:`fusionmot.Tracker.step` takes it: with ``T`` the frame interval, ``omega`` is
        the heading change over ``T`` divided by ``T`` and ``(v, vy)`` the displacement,
        expressed in the previous frame's body axes, divided by ``T``. That is the
        discretisation of the paper's ego-frame model (translate by ``T (v, vy)``, then
        rotate by ``omega T``), so static points are compensated exactly. In frame 0 (no
        interval yet) it equals :attr:`ego_instant`.
    ego_pose : tuple of float
        Ego ``(x, y, psi)`` in the map [m, m, rad].
    world : World
        Everything in the ego frame, for the sensors.
    truth : tuple of AgentTruth
        The moving agents.
    ego_instant : EgoMotion
        The ego's instantaneous speed and yaw rate at ``t`` (body frame). Passing these to
        the tracker instead of :attr:`ego` biases every prediction while the ego accelerates
        or turns (``docs/decisions.md#ego-motion-over-the-interval``).
    """

    index: int
    t: float
    ego: EgoMotion
    ego_pose: tuple[float, float, float]
    world: World
    truth: tuple[AgentTruth, ...]
    ego_instant: EgoMotion

    def truth_by_name(self) -> dict[str, AgentTruth]:
        """Map name -> truth."""
        return {a.name: a for a in self.truth}


# ----------------------------------------------------------------------------- motion


def _profile_arrays(profile: tuple[Keyframe, ...], model: str) -> tuple[np.ndarray, ...]:
    t = np.array([k.t for k in profile])
    v = np.array([k.v for k in profile])
    u = np.radians([k.steer_deg if model == "bicycle" else k.omega_deg for k in profile])
    return t, v, np.asarray(u, dtype=float)


def _controls(
    t: np.ndarray | float, tk: np.ndarray, vk: np.ndarray, uk: np.ndarray, model: str,
    wheelbase: float,
) -> tuple[np.ndarray, np.ndarray]:
    v = np.interp(t, tk, vk)
    u = np.interp(t, tk, uk)
    w = v * np.tan(u) / wheelbase if model == "bicycle" else u
    return v, w


@dataclass(frozen=True)
class PathGrid:
    """A mover's path on its integration grid, and at any time between grid points.

    Sub-step ``i`` runs from ``t[i]`` to ``t[i + 1]`` with constant speed ``v[i]`` and yaw
    rate ``omega[i]`` (the profile's values at its middle): a chain of CTRV arcs.
    :meth:`sample` interpolates the grid (what :func:`integrate_path` and the frames at
    ``k / rate`` use); :meth:`state` integrates from the grid point before the time asked
    (what :meth:`Scenario.frame_at` uses).

    Attributes
    ----------
    t : ndarray, shape (n + 1,)
        Grid times [s] from 0.
    x, y, psi : ndarray, shape (n + 1,)
        Map pose at the grid times [m, m, rad] (``psi`` unwrapped).
    v, omega : ndarray, shape (n,)
        Speed [m/s] and yaw rate [rad/s] of each sub-step.
    profile_t, profile_v, profile_u : ndarray
        The keyframes (``u`` is the yaw rate [rad/s] or the steering angle [rad]).
    model : str
        ``ctrv`` or ``bicycle``.
    wheelbase : float
        Bicycle wheelbase [m].
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    profile_t: np.ndarray
    profile_v: np.ndarray
    profile_u: np.ndarray
    model: str
    wheelbase: float

    @classmethod
    def integrate(
        cls,
        start: tuple[float, float],
        heading: float,
        profile: tuple[Keyframe, ...],
        t_end: float,
        model: str = "ctrv",
        wheelbase: float = 2.7,
        substep: float = 0.005,
    ) -> PathGrid:
        """Integrate a profile from 0 to (at least) ``t_end`` [s] (see :func:`integrate_path`)."""
        tk, vk, uk = _profile_arrays(profile, model)
        n_sub = int(np.ceil(t_end / substep - 1e-9))
        grid = np.linspace(0.0, n_sub * substep, n_sub + 1)
        mid = 0.5 * (grid[:-1] + grid[1:])
        v_mid, w_mid = _controls(mid, tk, vk, uk, model, wheelbase)
        h = np.diff(grid)
        dpsi = w_mid * h
        psi = heading + np.concatenate([[0.0], np.cumsum(dpsi)])
        p0 = psi[:-1]
        small = np.abs(dpsi) < 1e-9
        w_safe = np.where(small, 1.0, w_mid)
        dx = np.where(small, v_mid * h * np.cos(p0),
                      v_mid / w_safe * (np.sin(p0 + dpsi) - np.sin(p0)))
        dy = np.where(small, v_mid * h * np.sin(p0),
                      v_mid / w_safe * (np.cos(p0) - np.cos(p0 + dpsi)))
        x = start[0] + np.concatenate([[0.0], np.cumsum(dx)])
        y = start[1] + np.concatenate([[0.0], np.cumsum(dy)])
        return cls(grid, x, y, psi, v_mid, w_mid, tk, vk, uk, model, wheelbase)

    def controls(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The profile's speed [m/s] and yaw rate [rad/s] at ``t`` [s] (linear in time)."""
        return _controls(t, self.profile_t, self.profile_v, self.profile_u, self.model,
                         self.wheelbase)

    def sample(self, times: np.ndarray) -> np.ndarray:
        """``(len(times), 5)`` ``(x, y, psi, v, omega)`` by linear interpolation between grid
        points (exact on the grid; what :func:`integrate_path` returns)."""
        xs = np.interp(times, self.t, self.x)
        ys = np.interp(times, self.t, self.y)
        ps = np.interp(times, self.t, self.psi)
        v_t, w_t = self.controls(times)
        return np.column_stack([xs, ys, ps, v_t, w_t])

    def state(self, t: float) -> np.ndarray:
        """``(x, y, psi, v, omega)`` at any ``t`` in the grid's span [s].

        From the grid point before ``t``, the piece up to ``t`` is integrated as a grid
        sub-step is (a CTRV arc with the controls at the piece's middle), so a grid time
        gives its grid point, and a path whose speed is linear and yaw rate constant in
        time is exact at any ``t``; ``v`` and ``omega`` are the profile's instantaneous
        values at ``t``.
        """
        n = len(self.v)
        i = min(max(int(np.searchsorted(self.t, t, side="right")) - 1, 0), n - 1)
        h = float(t - self.t[i])
        p0 = float(self.psi[i])
        v_mid, w_mid = self.controls(self.t[i] + 0.5 * h)
        v, w = float(v_mid), float(w_mid)
        dpsi = w * h
        if abs(dpsi) < 1e-9:
            dx, dy = v * h * np.cos(p0), v * h * np.sin(p0)
        else:
            dx = v / w * (np.sin(p0 + dpsi) - np.sin(p0))
            dy = v / w * (np.cos(p0) - np.cos(p0 + dpsi))
        v_t, w_t = self.controls(t)
        return np.array([self.x[i] + dx, self.y[i] + dy, p0 + dpsi, float(v_t), float(w_t)])


def integrate_path(
    start: tuple[float, float],
    heading: float,
    profile: tuple[Keyframe, ...],
    times: np.ndarray,
    model: str = "ctrv",
    wheelbase: float = 2.7,
    substep: float = 0.005,
) -> np.ndarray:
    """Integrate a mover's profile and sample it at ``times``.

    Per sub-step of length ``h`` with mid-step speed ``v`` and yaw rate ``w``
    (``w = v tan(delta) / L`` for the bicycle) the exact CTRV arc is applied::

        x += v/w (sin(psi + w h) - sin psi),  y += v/w (cos psi - cos(psi + w h)),  psi += w h

    (``x += v h cos psi``, ``y += v h sin psi`` when ``|w h| < 1e-9``). Requested times
    between grid points are interpolated linearly (error O(substep^2)); all of them lie on
    the grid when ``substep`` divides the frame interval. :meth:`PathGrid.state` integrates
    the piece from the grid point before a time instead (any time, no interpolation).

    Returns
    -------
    ndarray, shape (len(times), 5)
        ``(x, y, psi, v, omega)`` in the map frame; ``psi`` unwrapped.
    """
    times = np.asarray(times, dtype=float)
    t_end = float(times.max()) if len(times) else 0.0
    grid = PathGrid.integrate(start, heading, profile, t_end, model, wheelbase, substep)
    return grid.sample(times)


def _motion_between(start: np.ndarray, end: np.ndarray, dt: float) -> EgoMotion:
    """:class:`EgoMotion` of a mover from map state ``start`` to ``end`` (rows ``(x, y, psi,
    ...)``) over ``dt`` [s]: the displacement in the start's body axes and the heading change,
    divided by ``dt`` (see :attr:`Frame.ego`)."""
    x0, y0, p0 = start[:3]
    c, s = np.cos(p0), np.sin(p0)
    dx, dy = end[0] - x0, end[1] - y0
    return EgoMotion(
        v=float(c * dx + s * dy) / dt,
        vy=float(-s * dx + c * dy) / dt,
        omega=float(wrap_angle(end[2] - p0)) / dt,
    )


# ----------------------------------------------------------------------------- scenario


def scenario_path(name: str | Path) -> Path:
    """The YAML file of a scenario: a packaged scenario's name (``urban``) or a path.

    Anything ending in ``.yaml`` / ``.yml`` is taken as a path (relative to the working
    directory), everything else as the name of a scenario shipped in the package
    (``fusionmot/configs/sim/<name>.yaml``, the same files as the repository's
    ``configs/sim/``), so ``Scenario.load("urban")`` works from any directory.

    Raises
    ------
    ValueError
        If ``name`` is not a path and no packaged scenario has that name; the message lists
        the packaged names.
    """
    p = Path(name)
    if p.suffix in (".yaml", ".yml"):
        return p
    available = available_scenarios()
    if str(name) not in available:
        raise ValueError(
            f"unknown scenario {str(name)!r}; packaged scenarios: {available} "
            "(or give the path of a .yaml file)"
        )
    return packaged_config(f"sim/{name}.yaml")


class Scenario:
    """A scenario ready to simulate.

    Parameters
    ----------
    config : ScenarioConfig
        The scenario.
    seed : int, optional
        Overrides ``config.seed`` (clutter placement).

    Examples
    --------
    >>> scen = Scenario.load("urban", seed=0)   # doctest: +SKIP
    >>> for frame in scen.frames():               # doctest: +SKIP
    ...     scan = lidar.scan(frame.world, rng=...)
    """

    def __init__(self, config: ScenarioConfig, seed: int | None = None) -> None:
        if not isinstance(config, ScenarioConfig):
            raise ValueError(f"config must be a ScenarioConfig, got {type(config).__name__}")
        self.config = config
        self.seed = config.seed if seed is None else int(seed)
        n = int(np.floor(config.duration * config.rate + 1e-9)) + 1
        self.times = np.arange(n) / config.rate
        self._ground_map = config.ground
        ego = config.ego
        self._ego = integrate_path(
            ego.start, np.radians(ego.heading_deg), ego.profile, self.times,
            substep=config.substep,
        )
        self._agents: list[tuple[AgentConfig, np.ndarray, tuple[float, float, float]]] = []
        for a in config.agents:
            path = integrate_path(
                a.start, np.radians(a.heading_deg), a.profile, self.times, a.model, a.wheelbase,
                config.substep,
            )
            self._agents.append((a, path, a.dims or DEFAULT_DIMS[a.kind]))
        self._static = self._place_clutter()
        self._continuous: tuple[PathGrid, list[PathGrid]] | None = None

    # -- construction helpers
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], seed: int | None = None) -> Scenario:
        """Build from a mapping holding a ``scenario:`` section (other sections ignored)."""
        if not isinstance(data, Mapping) or "scenario" not in data:
            raise ValueError("a scenario file must have a top-level 'scenario:' section")
        return cls(from_dict(ScenarioConfig, data["scenario"], "scenario"), seed=seed)

    @classmethod
    def from_yaml(cls, path: str | Path, seed: int | None = None) -> Scenario:
        """Load the ``scenario:`` section of a YAML file."""
        return cls.from_mapping(load_yaml(path), seed=seed)

    @classmethod
    def load(cls, name: str | Path, seed: int | None = None) -> Scenario:
        """Load a packaged scenario by name (``"urban"``) or a scenario file by path."""
        return cls.from_yaml(scenario_path(name), seed=seed)

    def _place_clutter(self) -> list[tuple[str, float, float, float, tuple[float, float, float]]]:
        rng = np.random.default_rng(self.seed)
        out = []
        for c in self.config.clutter:
            dims = c.dims or DEFAULT_DIMS[c.kind]
            out.append((c.kind, *c.position, float(np.radians(c.heading_deg)), dims))
        for row in self.config.rows:
            a, b = np.asarray(row.start, float), np.asarray(row.end, float)
            length = float(np.linalg.norm(b - a))
            along = (b - a) / max(length, 1e-9)
            across = np.array([-along[1], along[0]])
            heading = (
                np.arctan2(along[1], along[0])
                if row.heading_deg is None
                else np.radians(row.heading_deg)
            )
            n = int(np.floor(length / row.spacing)) + 1
            for i in range(n):
                jit = rng.normal(0.0, row.jitter, 2) if row.jitter else np.zeros(2)
                keep = rng.random() < row.fill
                if not keep:
                    continue
                p = a + along * (i * row.spacing + jit[0]) + across * jit[1]
                out.append((row.kind, float(p[0]), float(p[1]), float(heading),
                            row.dims or DEFAULT_DIMS[row.kind]))
        return out

    # -- frames
    def __len__(self) -> int:
        return len(self.times)

    @property
    def agent_names(self) -> list[str]:
        """Names of the moving agents, in id order."""
        return [a.name for a, _, _ in self._agents]

    @property
    def agent_classes(self) -> dict[str, str]:
        """Map agent name -> class."""
        return {a.name: a.kind for a, _, _ in self._agents}

    def ego_ground(self, k: int) -> Ground:
        """The map ground expressed in the ego frame of frame ``k`` (see module notes)."""
        ex, _, epsi = self._ego[k, :3]
        return self._ground_at(ex, epsi)

    def _ground_at(self, ex: float, epsi: float) -> Ground:
        """The map ground in the ego frame of an ego at map ``x = ex`` heading ``epsi``."""
        g = self._ground_map
        c, s = np.cos(epsi), np.sin(epsi)
        cos_safe = c if abs(c) > 1e-3 else 1e-3
        # grade at the ego's map x, used for the cross-slope mixing term
        idx = int(np.searchsorted(np.asarray(g.breaks, float), ex, side="right"))
        g_here = g.grades[idx]
        breaks = tuple(float((b - ex) / cos_safe) for b in g.breaks)
        grades = tuple(float(gr * c + g.cross_slope * s) for gr in g.grades)
        if cos_safe < 0:  # driving towards -x: reverse the order along ego x
            breaks = tuple(reversed(breaks))
            grades = tuple(reversed(grades))
        cross = float(g.cross_slope * c - g_here * s)
        # Ground.height integrates grades from ego x = 0: heights are relative to the ground
        # under the ego (origin on the ground).
        return Ground(z0=0.0, breaks=breaks, grades=grades, cross_slope=cross)

    def frame(self, k: int) -> Frame:
        """Build frame ``k`` (0-based)."""
        if not 0 <= k < len(self.times):
            raise ValueError(f"frame index must be in [0, {len(self.times)}), got {k}")
        return self._build_frame(k, float(self.times[k]), self._ego[k],
                                 [path[k] for _, path, _ in self._agents],
                                 self._ego_over_interval(k))

    def _build_frame(
        self, index: int, t: float, ego_row: np.ndarray, agent_rows: list[np.ndarray],
        ego: EgoMotion,
    ) -> Frame:
        """The frame of an ego in map state ``ego_row`` and agents in ``agent_rows``, each
        ``(x, y, psi, v, omega)``."""
        ex, ey, epsi, ev, ew = ego_row
        c, s = np.cos(epsi), np.sin(epsi)
        ground = self._ground_at(ex, epsi)

        def to_ego(px: float, py: float) -> tuple[float, float]:
            dx, dy = px - ex, py - ey
            return c * dx + s * dy, -s * dx + c * dy

        objects: list[SceneObject] = []
        truth: list[AgentTruth] = []
        for i, ((a, _, dims), row) in enumerate(zip(self._agents, agent_rows, strict=True)):
            mx, my, mpsi, v, w = row
            x, y = to_ego(mx, my)
            psi = float(wrap_angle(mpsi - epsi))
            z = float(ground.height(x, y)) + dims[2] / 2.0
            box = Box3D(x, y, z, *dims, psi)
            color = a.color or DEFAULT_COLORS[a.kind]
            objects.append(SceneObject(i + 1, a.kind, box, color, True, a.name))
            truth.append(
                AgentTruth(
                    a.name, i + 1, a.kind, float(x), float(y), psi, float(v), float(w),
                    tuple(float(d) for d in dims), z, float(mx), float(my),
                    float(wrap_angle(mpsi)),
                )
            )
        base = len(self._agents) + 1
        for j, (kind, px, py, ph, dims) in enumerate(self._static):
            x, y = to_ego(px, py)
            z = float(ground.height(x, y)) + dims[2] / 2.0
            box = Box3D(x, y, z, *dims, float(wrap_angle(ph - epsi)))
            name = f"parked_{kind}_{j}" if kind in AGENT_KINDS else f"{kind}_{j}"
            objects.append(SceneObject(base + j, kind, box, DEFAULT_COLORS[kind], False, name))
        world = World(t=t, objects=tuple(objects), ground=ground)
        return Frame(
            index=index,
            t=t,
            ego=ego,
            ego_pose=(float(ex), float(ey), float(wrap_angle(epsi))),
            world=world,
            truth=tuple(truth),
            ego_instant=EgoMotion(v=float(ev), omega=float(ew)),
        )

    def _ego_over_interval(self, k: int) -> EgoMotion:
        """Ego motion over ``(t_{k-1}, t_k]`` in the tracker's discretisation (see Frame.ego)."""
        ex, ey, epsi, ev, ew = self._ego[k]
        if k == 0:
            return EgoMotion(v=float(ev), omega=float(ew))
        dt = float(self.times[k] - self.times[k - 1])
        return _motion_between(self._ego[k - 1], self._ego[k], dt)

    # -- any time
    def _grids(self) -> tuple[PathGrid, list[PathGrid]]:
        """The ego's and the agents' paths on their integration grids, over the duration."""
        if self._continuous is None:
            cfg, end = self.config, self.config.duration
            ego = cfg.ego
            self._continuous = (
                PathGrid.integrate(ego.start, np.radians(ego.heading_deg), ego.profile, end,
                                   substep=cfg.substep),
                [PathGrid.integrate(a.start, np.radians(a.heading_deg), a.profile, end,
                                    a.model, a.wheelbase, cfg.substep) for a in cfg.agents],
            )
        return self._continuous

    def _check_time(self, t: float, what: str = "t") -> float:
        t = finite_float(what, t)
        end = self.config.duration
        if not -1e-9 <= t <= end + 1e-9:
            raise ValueError(f"{what} must be in [0, duration = {end}] s, got {t!r}")
        return min(max(t, 0.0), end)

    def ego_state_at(self, t: float) -> np.ndarray:
        """Ego ``(x, y, psi, v, omega)`` in the map at any time ``t`` [s] in ``[0, duration]``
        (``psi`` unwrapped; ``v``, ``omega`` instantaneous)."""
        return self._grids()[0].state(self._check_time(t))

    def agent_state_at(self, name: str, t: float) -> np.ndarray:
        """Map-frame ``(x, y, psi, v, omega)`` of agent ``name`` at any time ``t`` [s]."""
        t = self._check_time(t)
        for (a, _, _), grid in zip(self._agents, self._grids()[1], strict=True):
            if a.name == name:
                return grid.state(t)
        raise ValueError(f"unknown agent {name!r}; agents are {self.agent_names}")

    def ego_pose_at(self, t: float) -> tuple[float, float, float]:
        """Ego ``(x, y, psi)`` in the map at time ``t`` [m, m, rad], ``psi`` wrapped."""
        x, y, psi = self.ego_state_at(t)[:3]
        return float(x), float(y), float(wrap_angle(psi))

    def ego_instant_at(self, t: float) -> EgoMotion:
        """The ego's instantaneous speed and yaw rate at ``t`` [s] (what an odometry sensor
        reports; body frame, no side slip)."""
        state = self.ego_state_at(t)
        return EgoMotion(v=float(state[3]), omega=float(state[4]))

    def ego_motion(self, t0: float, t1: float) -> EgoMotion:
        """The ego's motion from ``t0`` to ``t1`` [s] in the tracker's discretisation (as
        :attr:`Frame.ego`: displacement in the body axes at ``t0`` and heading change, each
        divided by ``t1 - t0``); the instantaneous speeds at ``t1`` when ``t1 == t0``."""
        t0, t1 = self._check_time(t0, "t0"), self._check_time(t1, "t1")
        if t1 < t0:
            raise ValueError(f"ego_motion needs t1 >= t0, got t0={t0!r}, t1={t1!r}")
        if t1 == t0:
            return self.ego_instant_at(t1)
        grid = self._grids()[0]
        return _motion_between(grid.state(t0), grid.state(t1), t1 - t0)

    def frame_at(self, t: float, since: float | None = None) -> Frame:
        """The scenario at any time ``t`` [s] in ``[0, duration]``: world, truth and ego.

        Positions come from the integration grid and the piece since its last point
        (:meth:`PathGrid.state`); at a frame time ``k / rate`` (when ``substep`` divides
        ``1 / rate``) this is :meth:`frame` (``k``) to round-off.

        Parameters
        ----------
        t : float
            Time [s].
        since : float, optional
            Start [s] of the interval that :attr:`Frame.ego` covers; by default the previous
            frame time ``t - 1 / rate`` (or 0). ``since == t`` gives the instantaneous speeds,
            as frame 0 has.

        Returns
        -------
        Frame
            Its ``index`` is the frame number when ``t`` is a frame time (within 1e-9 s), else
            -1.
        """
        t = self._check_time(t)
        if since is None:
            since = max(t - 1.0 / self.config.rate, 0.0)
        since = self._check_time(since, "since")
        if since > t:
            raise ValueError(f"since must be <= t, got since={since!r}, t={t!r}")
        k = int(round(t * self.config.rate))
        index = k if k < len(self.times) and abs(self.times[k] - t) <= 1e-9 else -1
        ego_grid, agent_grids = self._grids()
        return self._build_frame(index, t, ego_grid.state(t), [g.state(t) for g in agent_grids],
                                 self.ego_motion(since, t))

    def frames(self) -> Iterator[Frame]:
        """Iterate over all frames in time order."""
        for k in range(len(self.times)):
            yield self.frame(k)

    def ego_path(self) -> np.ndarray:
        """``(n_frames, 5)`` ego ``(x, y, psi, v, omega)`` in the map frame."""
        return self._ego.copy()

    def agent_path(self, name: str) -> np.ndarray:
        """``(n_frames, 5)`` map-frame ``(x, y, psi, v, omega)`` of agent ``name``."""
        for a, path, _ in self._agents:
            if a.name == name:
                return path.copy()
        raise ValueError(f"unknown agent {name!r}; agents are {self.agent_names}")

    def static_objects(self) -> list[tuple[str, float, float, float, tuple[float, float, float]]]:
        """Static objects in the map frame as ``(kind, x, y, psi, dims)``."""
        return list(self._static)
