"""State-estimation accuracy against ground truth: the paper's Tables II and III.

Each frame, confirmed tracks are matched one-to-one to ground-truth agents and the errors of
the matched pairs are accumulated per agent:

* position ``e_pos = || (x, y)_track - (x, y)_truth ||`` [m];
* heading ``e_psi = wrap(psi_track - psi_truth)`` [deg] (no pi folding: a flipped track is
  an error);
* speed ``e_v = v_track - v_truth`` [m/s] and yaw rate ``e_omega`` [deg/s].

For each quantity ``RMSE = sqrt(mean(e^2))``, ``MAE = mean(|e|)``, ``MaAE = max(|e|)`` (the
paper's columns), over the frames in which the agent is matched **and visible** (the caller
says which agents some sensor could observe; ``score_invisible=True`` scores coasting frames
too). Position errors are against the true **box centre**; a LiDAR centroid of
the visible surface is biased towards the sensor and this is not corrected for.

Matching (ids kept, as in CLEAR-MOT)
------------------------------------
1. An agent whose previous match (track id) is still a confirmed track within ``gate`` of it
   keeps that track.
2. The remaining agents and tracks are assigned by the Hungarian algorithm on the centre
   distance, pairs farther than ``gate`` [m] being forbidden.

Track-level figures per agent
-----------------------------
* **id switches**: frames where the agent is matched to a different track id than at its
  previous match;
* **fragmentations**: times a run of matched visible frames is interrupted (unmatched while
  visible) and later resumed;
* **time to confirm** [s]: from the first frame the agent is visible to its first match;
* **coverage**: matched visible frames / visible frames.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from .._validate import bool_flag, positive_float
from ..geometry import wrap_angle

__all__ = [
    "TruthLike",
    "TrackSnapshot",
    "StateEvaluator",
    "AgentResult",
    "ErrorStats",
    "StateEvalResult",
    "QUANTITIES",
    "PAPER_TABLE_II",
    "PAPER_TABLE_III",
    "table2_markdown",
    "table3_markdown",
    "tracking_markdown",
    "paper_comparison_markdown",
]

#: Error quantities and their report units.
QUANTITIES = ("pos", "psi_deg", "v", "omega_deg")
_UNITS = {"pos": "m", "psi_deg": "deg", "v": "m/s", "omega_deg": "deg/s"}
_LABELS = {"pos": "pos [m]", "psi_deg": "psi [deg]", "v": "v [m/s]", "omega_deg": "omega [deg/s]"}

#: The paper's Table II (simulated urban scene): RMSE, MAE, MaAE per agent.
PAPER_TABLE_II: dict[str, dict[str, dict[str, float]]] = {
    "cyclist_1": {
        "rmse": {"pos": 0.253, "psi_deg": 13.34, "v": 0.334, "omega_deg": 9.386},
        "mae": {"pos": 0.207, "psi_deg": 7.351, "v": 0.174, "omega_deg": 6.019},
        "maae": {"pos": 0.697, "psi_deg": 31.87, "v": 1.157, "omega_deg": 35.15},
    },
    "car_1": {
        "rmse": {"pos": 0.516, "psi_deg": 5.946, "v": 0.574, "omega_deg": 7.936},
        "mae": {"pos": 0.406, "psi_deg": 3.391, "v": 0.438, "omega_deg": 5.767},
        "maae": {"pos": 0.955, "psi_deg": 17.38, "v": 1.622, "omega_deg": 31.31},
    },
    "car_2": {
        "rmse": {"pos": 0.408, "psi_deg": 5.123, "v": 0.498, "omega_deg": 7.241},
        "mae": {"pos": 0.312, "psi_deg": 2.954, "v": 0.354, "omega_deg": 4.965},
        "maae": {"pos": 0.875, "psi_deg": 15.24, "v": 1.421, "omega_deg": 24.12},
    },
    "car_3": {
        "rmse": {"pos": 0.492, "psi_deg": 5.561, "v": 0.524, "omega_deg": 7.532},
        "mae": {"pos": 0.361, "psi_deg": 3.465, "v": 0.398, "omega_deg": 5.482},
        "maae": {"pos": 0.894, "psi_deg": 16.54, "v": 1.574, "omega_deg": 28.63},
    },
    "pedestrian_1": {
        "rmse": {"pos": 0.143, "psi_deg": 17.79, "v": 0.184, "omega_deg": 11.32},
        "mae": {"pos": 0.107, "psi_deg": 12.04, "v": 0.137, "omega_deg": 7.521},
        "maae": {"pos": 0.379, "psi_deg": 47.16, "v": 0.669, "omega_deg": 37.47},
    },
    "pedestrian_2": {
        "rmse": {"pos": 0.158, "psi_deg": 18.27, "v": 0.214, "omega_deg": 11.86},
        "mae": {"pos": 0.112, "psi_deg": 12.47, "v": 0.158, "omega_deg": 7.864},
        "maae": {"pos": 0.385, "psi_deg": 53.14, "v": 0.884, "omega_deg": 40.35},
    },
    "pedestrian_3": {
        "rmse": {"pos": 0.167, "psi_deg": 15.39, "v": 0.193, "omega_deg": 9.945},
        "mae": {"pos": 0.132, "psi_deg": 10.58, "v": 0.125, "omega_deg": 6.361},
        "maae": {"pos": 0.401, "psi_deg": 41.37, "v": 0.563, "omega_deg": 32.75},
    },
}

#: The paper's Table III (real-world test, one tracked vehicle): per mode.
PAPER_TABLE_III: dict[str, dict[str, dict[str, float]]] = {
    "camera": {
        "rmse": {"pos": 0.1804, "psi_deg": 2.171, "v": 0.2782, "omega_deg": 3.674},
        "mae": {"pos": 0.1271, "psi_deg": 1.663, "v": 0.2016, "omega_deg": 2.809},
        "maae": {"pos": 1.015, "psi_deg": 11.017, "v": 0.8787, "omega_deg": 16.227},
    },
    "lidar": {
        "rmse": {"pos": 0.1671, "psi_deg": 3.035, "v": 0.2811, "omega_deg": 4.517},
        "mae": {"pos": 0.097, "psi_deg": 1.877, "v": 0.201, "omega_deg": 3.286},
        "maae": {"pos": 0.845, "psi_deg": 31.939, "v": 1.238, "omega_deg": 22.803},
    },
    "fused": {
        "rmse": {"pos": 0.1378, "psi_deg": 2.329, "v": 0.273, "omega_deg": 4.15},
        "mae": {"pos": 0.085, "psi_deg": 1.786, "v": 0.196, "omega_deg": 3.185},
        "maae": {"pos": 0.797, "psi_deg": 9.614, "v": 0.873, "omega_deg": 14.744},
    },
}


class TruthLike(Protocol):
    """What the evaluator needs from a ground-truth record (e.g. ``AgentTruth``)."""

    name: str
    cls: str

    @property
    def state(self) -> np.ndarray: ...


@dataclass(frozen=True)
class TrackSnapshot:
    """A frozen copy of a track's estimate at one frame (tracks mutate in place)."""

    id: int
    cls: str
    state: np.ndarray
    confirmed: bool = True

    @classmethod
    def of(cls, track: Any) -> TrackSnapshot:
        """Snapshot a :class:`fusionmot.types.Track` (or anything with id/cls/state)."""
        confirmed = bool(getattr(track, "is_confirmed", True))
        return cls(int(track.id), str(track.cls), np.array(track.state, dtype=float), confirmed)


@dataclass(frozen=True)
class ErrorStats:
    """RMSE, MAE and MaAE of one quantity (NaN when there are no samples)."""

    rmse: float
    mae: float
    maae: float
    n: int

    @classmethod
    def of(cls, errors: Sequence[float] | np.ndarray) -> ErrorStats:
        """Statistics of signed or absolute errors."""
        e = np.abs(np.asarray(errors, dtype=float))
        if e.size == 0:
            return cls(math.nan, math.nan, math.nan, 0)
        return cls(
            float(np.sqrt(np.mean(e * e))), float(np.mean(e)), float(np.max(e)), int(e.size)
        )


@dataclass
class AgentResult:
    """Everything measured for one agent in one run."""

    name: str
    cls: str
    stats: dict[str, ErrorStats]
    id_switches: int
    fragmentations: int
    time_to_confirm: float | None
    frames_visible: int
    frames_matched_visible: int
    frames_matched: int
    track_ids: list[int]
    series: dict[str, np.ndarray] = field(repr=False)

    @property
    def coverage(self) -> float:
        """Matched visible frames / visible frames (NaN when never visible)."""
        if self.frames_visible == 0:
            return math.nan
        return self.frames_matched_visible / self.frames_visible

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (the issue's ``metrics.json`` agent entry plus extras)."""
        def block(attr: str) -> dict[str, float | None]:
            return {q: _num(getattr(self.stats[q], attr)) for q in QUANTITIES}

        return {
            "class": self.cls,
            "rmse": block("rmse"),
            "mae": block("mae"),
            "maae": block("maae"),
            "id_switches": self.id_switches,
            "coverage": _num(self.coverage),
            "fragmentations": self.fragmentations,
            "time_to_confirm": _num(self.time_to_confirm),
            "frames_visible": self.frames_visible,
            "frames_matched": self.frames_matched,
            "track_ids": list(self.track_ids),
        }


def _num(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(float(x), 6)


@dataclass
class StateEvalResult:
    """Per-agent results of one run plus the pooled statistics (Table III's columns)."""

    agents: dict[str, AgentResult]
    pooled: dict[str, ErrorStats]
    times: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """``{"agents": {...}, "summary": {...}}`` for ``metrics.json``."""
        summary: dict[str, Any] = {
            k: {q: _num(getattr(self.pooled[q], k)) for q in QUANTITIES}
            for k in ("rmse", "mae", "maae")
        }
        summary["id_switches"] = sum(a.id_switches for a in self.agents.values())
        summary["fragmentations"] = sum(a.fragmentations for a in self.agents.values())
        cov = [a.coverage for a in self.agents.values() if a.frames_visible]
        summary["coverage"] = _num(float(np.mean(cov))) if cov else None
        return {"agents": {n: a.to_dict() for n, a in self.agents.items()}, "summary": summary}


class StateEvaluator:
    """Accumulates frames of (truth, confirmed tracks) and computes the error tables.

    Parameters
    ----------
    gate : float
        Largest centre distance [m] of a track-truth match.
    score_invisible : bool
        Also accumulate errors in frames where the agent is not visible (a track coasting
        on its prediction behind an occluder or beyond the sensors' range). Off by default,
        as benchmarks score only where the ground truth is observable (KITTI, nuScenes);
        matching and id bookkeeping run in every frame regardless.

    Examples
    --------
    >>> ev = StateEvaluator(gate=2.0)
    >>> # per frame: ev.add_frame(t, frame.truth, tracks, visible={"car_1", ...})
    >>> # result = ev.result()
    """

    def __init__(self, gate: float = 2.0, score_invisible: bool = False) -> None:
        self.gate = positive_float("StateEvaluator.gate", gate)
        self.score_invisible = bool_flag("StateEvaluator.score_invisible", score_invisible)
        self._times: list[float] = []
        self._classes: dict[str, str] = {}
        self._last_id: dict[str, int] = {}
        self._rows: dict[str, list[tuple[float, int | None, bool, np.ndarray | None]]] = {}
        self._switches: dict[str, int] = {}

    def add_frame(
        self,
        t: float,
        truth: Iterable[TruthLike],
        tracks: Iterable[Any],
        visible: Iterable[str] | None = None,
    ) -> dict[str, int]:
        """Match one frame and record it.

        Parameters
        ----------
        t : float
            Time [s], increasing.
        truth : iterable of TruthLike
            Ground truth of the agents present (``name``, ``cls``, ``state``).
        tracks : iterable
            Confirmed tracks (:class:`~fusionmot.types.Track` or :class:`TrackSnapshot`);
            tentative ones are ignored.
        visible : iterable of str, optional
            Names of agents some sensor could see this frame (for coverage, fragmentation,
            time to confirm); all agents when ``None``.

        Returns
        -------
        dict of str to int
            Agent name -> matched track id for this frame.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self._times and t <= self._times[-1]:
            raise ValueError(f"t must increase, got {t} after {self._times[-1]}")
        truth = list(truth)
        snaps = [s if isinstance(s, TrackSnapshot) else TrackSnapshot.of(s) for s in tracks]
        snaps = [s for s in snaps if s.confirmed]
        names = [a.name for a in truth]
        if len(set(names)) != len(names):
            raise ValueError(f"truth names must be unique per frame, got {names}")
        vis = set(names) if visible is None else set(visible)
        gt = np.array([np.asarray(a.state, dtype=float) for a in truth]).reshape(-1, 5)
        tr = np.array([s.state for s in snaps]).reshape(-1, 5)
        if not np.all(np.isfinite(gt)):
            raise ValueError("truth states must be finite")
        if not np.all(np.isfinite(tr)):
            raise ValueError("track states must be finite")
        dist = np.hypot(gt[:, None, 0] - tr[None, :, 0], gt[:, None, 1] - tr[None, :, 1])
        match: dict[int, int] = {}  # truth index -> track index
        id_index = {s.id: j for j, s in enumerate(snaps)}
        # 1. keep previous matches inside the gate
        for i, a in enumerate(truth):
            j = id_index.get(self._last_id.get(a.name, -1))
            if j is not None and dist[i, j] <= self.gate and j not in match.values():
                match[i] = j
        # 2. Hungarian on the rest
        free_i = [i for i in range(len(truth)) if i not in match]
        free_j = [j for j in range(len(snaps)) if j not in match.values()]
        if free_i and free_j:
            sub = dist[np.ix_(free_i, free_j)]
            cost = np.where(sub <= self.gate, sub, 1e6)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols, strict=True):
                if sub[r, c] <= self.gate:
                    match[free_i[r]] = free_j[c]
        out: dict[str, int] = {}
        for i, a in enumerate(truth):
            self._classes.setdefault(a.name, a.cls)
            rows_a = self._rows.setdefault(a.name, [])
            self._switches.setdefault(a.name, 0)
            if i in match:
                s = snaps[match[i]]
                e = _errors(s.state, gt[i])
                prev = self._last_id.get(a.name)
                if prev is not None and prev != s.id:
                    self._switches[a.name] += 1
                self._last_id[a.name] = s.id
                rows_a.append((t, s.id, a.name in vis, e))
                out[a.name] = s.id
            else:
                rows_a.append((t, None, a.name in vis, None))
        self._times.append(t)
        return out

    def result(self) -> StateEvalResult:
        """Per-agent and pooled statistics of everything added so far."""
        agents: dict[str, AgentResult] = {}
        pooled: dict[str, list[float]] = {q: [] for q in QUANTITIES}
        for name, rows in self._rows.items():
            errs = np.array(
                [r[3] for r in rows if r[3] is not None and (r[2] or self.score_invisible)]
            ).reshape(-1, 4)
            stats = {q: ErrorStats.of(errs[:, k]) for k, q in enumerate(QUANTITIES)}
            for k, q in enumerate(QUANTITIES):
                pooled[q].extend(errs[:, k].tolist())
            vis_rows = [r for r in rows if r[2]]
            matched_vis = [r[1] is not None for r in vis_rows]
            frags = 0
            seen_match = False
            gap = False
            for m in matched_vis:
                if m:
                    if gap and seen_match:
                        frags += 1
                    seen_match, gap = True, False
                elif seen_match:
                    gap = True
            ttc = None
            if vis_rows:
                t_vis = vis_rows[0][0]
                first = next((r[0] for r in rows if r[1] is not None and r[0] >= t_vis), None)
                ttc = None if first is None else first - t_vis
            ids: list[int] = []
            for r in rows:
                if r[1] is not None and r[1] not in ids:
                    ids.append(r[1])
            t_arr = np.array([r[0] for r in rows])
            series = {"t": t_arr}
            for k, q in enumerate(QUANTITIES):
                series[q] = np.array([math.nan if r[3] is None else r[3][k] for r in rows])
            series["visible"] = np.array([r[2] for r in rows])
            agents[name] = AgentResult(
                name=name,
                cls=self._classes[name],
                stats=stats,
                id_switches=self._switches[name],
                fragmentations=frags,
                time_to_confirm=ttc,
                frames_visible=len(vis_rows),
                frames_matched_visible=int(sum(matched_vis)),
                frames_matched=int(sum(r[1] is not None for r in rows)),
                track_ids=ids,
                series=series,
            )
        return StateEvalResult(
            agents=agents,
            pooled={q: ErrorStats.of(v) for q, v in pooled.items()},
            times=np.array(self._times),
        )


def _errors(track: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(e_pos [m], e_psi [deg], e_v [m/s], e_omega [deg/s])`` of one matched pair."""
    return np.array(
        [
            math.hypot(track[0] - truth[0], track[1] - truth[1]),
            math.degrees(float(wrap_angle(track[2] - truth[2]))),
            track[3] - truth[3],
            math.degrees(track[4] - truth[4]),
        ]
    )


# ----------------------------------------------------------------------------- tables


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.{digits}f}"


def table2_markdown(result: StateEvalResult, title: str = "") -> str:
    """Table II: RMSE / MAE / MaAE of pos, psi, v, omega per agent."""
    head = "| agent | " + " | ".join(
        f"{k.upper()} {_LABELS[q]}" for k in ("rmse", "mae", "maae") for q in QUANTITIES
    ) + " |"
    sep = "|---" * (1 + 3 * len(QUANTITIES)) + "|"
    lines = ([f"**{title}**", ""] if title else []) + [head, sep]
    for name, a in result.agents.items():
        cells = [_fmt(getattr(a.stats[q], k)) for k in ("rmse", "mae", "maae") for q in QUANTITIES]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table3_markdown(results: Mapping[str, StateEvalResult], title: str = "") -> str:
    """Table III: pooled errors per mode (columns in the given order)."""
    modes = list(results)
    lines = ([f"**{title}**", ""] if title else []) + [
        "| metric | quantity | " + " | ".join(modes) + " |",
        "|---|---|" + "---|" * len(modes),
    ]
    for k in ("rmse", "mae", "maae"):
        for q in QUANTITIES:
            cells = [_fmt(getattr(results[m].pooled[q], k), 4) for m in modes]
            lines.append(f"| {k.upper()} | {_LABELS[q]} | " + " | ".join(cells) + " |")
    for label, fn in (
        ("id switches", lambda r: str(sum(a.id_switches for a in r.agents.values()))),
        ("fragmentations", lambda r: str(sum(a.fragmentations for a in r.agents.values()))),
        ("mean coverage", lambda r: _fmt(float(np.nanmean(
            [a.coverage for a in r.agents.values()] or [math.nan])))),
    ):
        lines.append(f"| tracks | {label} | " + " | ".join(fn(results[m]) for m in modes) + " |")
    return "\n".join(lines) + "\n"


def tracking_markdown(results: Mapping[str, StateEvalResult]) -> str:
    """Per agent and mode: coverage, id switches, fragmentations, time to confirm."""
    modes = list(results)
    lines = [
        "| agent | " + " | ".join(
            f"{m} cov / IDs / frag / ttc [s]" for m in modes
        ) + " |",
        "|---" * (1 + len(modes)) + "|",
    ]
    names = list(next(iter(results.values())).agents) if results else []
    for n in names:
        cells = []
        for m in modes:
            a = results[m].agents[n]
            cells.append(
                f"{_fmt(a.coverage, 2)} / {a.id_switches} / {a.fragmentations} / "
                f"{_fmt(a.time_to_confirm, 1)}"
            )
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def paper_comparison_markdown(result: StateEvalResult) -> str:
    """Our RMSE next to the paper's Table II RMSE, with a pass mark where ours is lower."""
    lines = [
        "| agent | " + " | ".join(f"RMSE {_LABELS[q]} ours / paper" for q in QUANTITIES) + " |",
        "|---" * (1 + len(QUANTITIES)) + "|",
    ]
    for name, a in result.agents.items():
        ref = PAPER_TABLE_II.get(name)
        cells = []
        for q in QUANTITIES:
            ours = a.stats[q].rmse
            if ref is None:
                cells.append(_fmt(ours))
                continue
            if not math.isfinite(ours):
                cells.append(f"- / {ref['rmse'][q]:g} (no match)")
                continue
            ok = ours < ref["rmse"][q]
            cells.append(f"{_fmt(ours)} / {ref['rmse'][q]:g} {'ok' if ok else 'WORSE'}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def beats_paper(result: StateEvalResult, metric: str = "rmse") -> dict[str, dict[str, bool]]:
    """Per agent and quantity: is our ``metric`` below the paper's Table II value?"""
    out: dict[str, dict[str, bool]] = {}
    for name, a in result.agents.items():
        ref = PAPER_TABLE_II.get(name)
        if ref is None:
            continue
        out[name] = {
            q: bool(math.isfinite(getattr(a.stats[q], metric))
                    and getattr(a.stats[q], metric) < ref[metric][q])
            for q in QUANTITIES
        }
    return out


def write_json(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write ``data`` as indented JSON (NaN-free: use :meth:`StateEvalResult.to_dict`)."""
    Path(path).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")


__all__ += ["beats_paper", "write_json"]
