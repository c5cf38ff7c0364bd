"""State-estimation accuracy of a stream tracker's output against a simulator's truth.

An unsynchronised run (:class:`fusionmot.StreamTracker`, ``fusionmot track`` on a recording)
reports its confirmed tracks at output stamps of its own: every processed LiDAR frame by
default. This module scores them the way :mod:`fusionmot.eval.state` scores a synchronous run
(the paper's Tables II and III): at every **truth stamp** (the LiDAR stamps of a simulated
drive), the confirmed tracks output at that stamp (within ``tolerance``; none if there was no
output then) are matched to the truth there, keeping ids, by
:class:`~fusionmot.eval.state.StateEvaluator`; errors count where the agent is visible.

Visibility (:func:`visible_agents`) is ``fusionmot demo``'s: within the class's evaluation
radius, and at least ``min_lidar_points`` LiDAR returns or a camera-visible fraction of at
least ``min_camera_visible``.

Files: ``truth.jsonl`` (:func:`write_truth_jsonl`, written by ``fusionmot sim-bag`` beside the
bag): a first line ``{"header": {...}}`` (scenario, seed, ...), then one object per truth
stamp ``{"t", "visible": [names], "agents": [{"name", "class", "x", "y", "psi", "v", "omega",
...}]}`` in the ego frame at ``t`` (SI, radians). ``tracks.jsonl``: :mod:`fusionmot.io.jsonl`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import finite_float, nonneg_float, positive_float
from .state import StateEvalResult, StateEvaluator, TrackSnapshot, TruthLike

__all__ = [
    "AgentState",
    "TruthStamp",
    "visible_agents",
    "write_truth_jsonl",
    "read_truth_jsonl",
    "read_tracks_jsonl",
    "StreamEvaluator",
    "score_stream",
    "score_tracks_jsonl",
]

#: Agent fields of a truth.jsonl line, beside ``name`` and ``class``.
_STATE_KEYS = ("x", "y", "psi", "v", "omega")


@dataclass(frozen=True)
class AgentState:
    """One agent's true state at one stamp: ``x, y, psi`` in the ego frame, ``v, omega``
    absolute (the tracker's state), as :class:`fusionmot.sim.scenario.AgentTruth` has it."""

    name: str
    cls: str
    x: float
    y: float
    psi: float
    v: float
    omega: float

    @property
    def state(self) -> np.ndarray:
        """``(x, y, psi, v, omega)``, shape (5,)."""
        return np.array([self.x, self.y, self.psi, self.v, self.omega])

    @classmethod
    def of(cls, truth: TruthLike) -> AgentState:
        """From anything with ``name``, ``cls`` and ``state`` (e.g. ``AgentTruth``)."""
        return cls(str(truth.name), str(truth.cls), *(float(v) for v in truth.state))


@dataclass(frozen=True)
class TruthStamp:
    """The truth at one stamp.

    Attributes
    ----------
    t : float
        Stamp [s].
    agents : tuple
        Truth records (``name``, ``cls``, ``state``), e.g. :class:`AgentState`.
    visible : frozenset of str
        Names of the agents a sensor could observe (:func:`visible_agents`).
    """

    t: float
    agents: tuple[TruthLike, ...]
    visible: frozenset[str]


def visible_agents(
    truth: Iterable[Any],
    lidar_points: Mapping[str, int],
    camera_visible: Mapping[str, float],
    max_range: Mapping[str, float],
    min_lidar_points: int = 10,
    min_camera_visible: float = 0.3,
) -> frozenset[str]:
    """Names of the agents that count as visible (``fusionmot demo``'s rule).

    Parameters
    ----------
    truth : iterable
        Agents with ``name``, ``cls``, ``x``, ``y`` (ego frame [m]).
    lidar_points : mapping of str to int
        LiDAR returns per agent name.
    camera_visible : mapping of str to float
        Visible fraction in the camera image per agent name.
    max_range : mapping of str to float
        Evaluation radius per class [m].
    """
    out = set()
    for a in truth:
        if a.cls not in max_range:
            raise ValueError(f"max_range has no radius for class {a.cls!r} (agent {a.name!r})")
        if math.hypot(a.x, a.y) > max_range[a.cls]:
            continue
        if (lidar_points.get(a.name, 0) >= min_lidar_points
                or camera_visible.get(a.name, 0.0) >= min_camera_visible):
            out.add(a.name)
    return frozenset(out)


# ----------------------------------------------------------------------------- files


def write_truth_jsonl(
    path: str | Path, stamps: Iterable[TruthStamp], header: Mapping[str, Any] | None = None,
    extra: Mapping[float, Mapping[str, Mapping[str, Any]]] | None = None,
) -> Path:
    """Write ``truth.jsonl`` (module docstring) under a temporary name, then rename it.

    ``extra[t][name]`` adds fields to an agent's record (e.g. its LiDAR returns).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(json.dumps({"header": dict(header or {})}, allow_nan=False) + "\n")
            for st in stamps:
                more = (extra or {}).get(st.t, {})
                agents = []
                for a in st.agents:
                    rec: dict[str, Any] = {"name": a.name, "class": a.cls}
                    rec.update(zip(_STATE_KEYS, (float(v) for v in a.state), strict=True))
                    rec.update(more.get(a.name, {}))
                    agents.append(rec)
                line = {"t": float(st.t), "visible": sorted(st.visible), "agents": agents}
                fh.write(json.dumps(line, allow_nan=False, separators=(",", ":")) + "\n")
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _json_lines(path: Path) -> Iterable[tuple[int, Any]]:
    if not path.is_file():
        raise ValueError(f"{str(path)!r} does not exist or is not a file")
    with path.open(encoding="utf-8") as fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                yield n, json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{str(path)!r} line {n} is not JSON: {exc}") from exc


def read_truth_jsonl(path: str | Path) -> tuple[dict[str, Any], list[TruthStamp]]:
    """Read ``truth.jsonl``: its header and its stamps in time order.

    Raises
    ------
    ValueError
        For a missing file, a line that is not JSON or lacks a field (file and line named),
        or stamps that do not increase.
    """
    path = Path(path)
    header: dict[str, Any] = {}
    stamps: list[TruthStamp] = []
    for n, rec in _json_lines(path):
        where = f"{str(path)!r} line {n}"
        if not isinstance(rec, dict):
            raise ValueError(f"{where} must be a JSON object, got {rec!r:.80}")
        if "header" in rec:
            header = dict(rec["header"])
            continue
        try:
            t = finite_float(f"{where}: t", rec["t"])
            agents = tuple(AgentState(str(a["name"]), str(a["class"]),
                                      *(finite_float(f"{where}: {a['name']}.{k}", a[k])
                                        for k in _STATE_KEYS)) for a in rec["agents"])
            visible = frozenset(str(v) for v in rec["visible"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{where} lacks a field of a truth record: {exc!r}") from exc
        if stamps and t <= stamps[-1].t:
            raise ValueError(f"{where}: stamps must increase, got t = {t} after {stamps[-1].t}")
        stamps.append(TruthStamp(t, agents, visible))
    return header, stamps


def read_tracks_jsonl(path: str | Path) -> dict[float, list[TrackSnapshot]]:
    """Read ``tracks.jsonl`` (:mod:`fusionmot.io.jsonl`): output time [s] -> its tracks.

    Only the times that have a track appear (the writer writes one line per track).

    Raises
    ------
    ValueError
        For a missing file or a line without ``t``, ``id``, ``class`` or a state field.
    """
    path = Path(path)
    out: dict[float, list[TrackSnapshot]] = {}
    for n, rec in _json_lines(path):
        where = f"{str(path)!r} line {n}"
        try:
            t = finite_float(f"{where}: t", rec["t"])
            state = np.array([finite_float(f"{where}: {k}", rec[k]) for k in _STATE_KEYS])
            snap = TrackSnapshot(int(rec["id"]), str(rec["class"]), state,
                                 rec.get("status", "confirmed") == "confirmed")
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{where} lacks a field of a track record: {exc!r}") from exc
        out.setdefault(t, []).append(snap)
    return out


# ----------------------------------------------------------------------------- scoring


class StreamEvaluator:
    """Scores output stamps against truth stamps (module docstring).

    Parameters
    ----------
    gate : float
        Track-truth matching gate [m] (:class:`~fusionmot.eval.state.StateEvaluator`).
    score_invisible : bool
        Also score frames where the agent is not visible.
    tolerance : float
        An output belongs to a truth stamp at most this far [s] away (stamps that went
        through a bag's integer nanoseconds differ from the simulator's by ~1e-16 s).

    Examples
    --------
    >>> ev = StreamEvaluator(gate=2.0)
    >>> # ev.add_truth(TruthStamp(t, frame.truth, visible)) per LiDAR stamp
    >>> # ev.add_output(f.t, f.tracks) per StreamFrame with "lidar" in f.sensors
    >>> # table2_markdown(ev.result())
    """

    def __init__(self, gate: float = 2.0, score_invisible: bool = False,
                 tolerance: float = 1e-6) -> None:
        self.gate = positive_float("StreamEvaluator.gate", gate)
        self.score_invisible = bool(score_invisible)
        self.tolerance = nonneg_float("StreamEvaluator.tolerance", tolerance)
        self._truth: list[TruthStamp] = []
        self._outputs: list[tuple[float, list[Any]]] = []
        self.unmatched_outputs = 0

    def add_truth(self, stamp: TruthStamp) -> None:
        """Add the truth at one stamp (stamps in any order, each once)."""
        if not isinstance(stamp, TruthStamp):
            raise ValueError(f"stamp must be a TruthStamp, got {type(stamp).__name__}")
        finite_float("TruthStamp.t", stamp.t)
        self._truth.append(stamp)

    def add_output(self, t: float, tracks: Sequence[Any]) -> None:
        """Add the tracker's confirmed tracks output at ``t`` [s] (``Track`` or
        ``TrackSnapshot``; tentative ones are ignored)."""
        t = finite_float("output t", t)
        self._outputs.append((t, [s if isinstance(s, TrackSnapshot) else TrackSnapshot.of(s)
                                  for s in tracks]))

    def result(self) -> StateEvalResult:
        """Match every truth stamp in time order and return Table II's statistics.

        Raises
        ------
        ValueError
            If there is no truth, two truth stamps or two outputs are closer than
            ``tolerance``, or outputs were given and none lies at a truth stamp (e.g. the
            output came at ``--rate`` times, not at the LiDAR stamps).
        """
        if not self._truth:
            raise ValueError("StreamEvaluator has no truth stamps to score against")
        truth = sorted(self._truth, key=lambda s: s.t)
        times = np.array([s.t for s in truth])
        if np.any(np.diff(times) <= self.tolerance):
            raise ValueError(f"truth stamps must be more than tolerance = {self.tolerance} s "
                             "apart (one per stamp)")
        at: dict[int, list[Any]] = {}
        self.unmatched_outputs = 0
        for t, tracks in sorted(self._outputs, key=lambda o: o[0]):
            j = int(np.searchsorted(times, t))
            near = [k for k in (j - 1, j) if 0 <= k < len(times)]
            k = min(near, key=lambda k: abs(times[k] - t))
            if abs(times[k] - t) > self.tolerance:
                self.unmatched_outputs += 1
                continue
            if k in at:
                raise ValueError(f"two outputs at truth stamp t = {times[k]} s")
            at[k] = tracks
        if self._outputs and not at:
            raise ValueError(
                f"none of the {len(self._outputs)} output times lies within {self.tolerance} s "
                f"of a truth stamp (truth {times[0]:.3f} .. {times[-1]:.3f} s): the tracks must "
                "be output at the truth (LiDAR) stamps"
            )
        ev = StateEvaluator(gate=self.gate, score_invisible=self.score_invisible)
        for k, st in enumerate(truth):
            ev.add_frame(st.t, st.agents, at.get(k, []), st.visible)
        return ev.result()


def score_stream(
    truth: Iterable[TruthStamp],
    outputs: Mapping[float, Sequence[Any]] | Iterable[tuple[float, Sequence[Any]]],
    gate: float = 2.0,
    score_invisible: bool = False,
    tolerance: float = 1e-6,
) -> StateEvalResult:
    """Score outputs (time -> tracks) against truth stamps (see :class:`StreamEvaluator`)."""
    ev = StreamEvaluator(gate, score_invisible, tolerance)
    for st in truth:
        ev.add_truth(st)
    items = outputs.items() if isinstance(outputs, Mapping) else outputs
    for t, tracks in items:
        ev.add_output(t, tracks)
    return ev.result()


def score_tracks_jsonl(
    tracks: str | Path, truth: str | Path, gate: float = 2.0, score_invisible: bool = False,
    tolerance: float = 1e-6,
) -> StateEvalResult:
    """Score a ``tracks.jsonl`` against a ``truth.jsonl`` (both named by path).

    Every truth stamp is scored; one without a line in ``tracks.jsonl`` had no confirmed
    track.
    """
    _, stamps = read_truth_jsonl(truth)
    return score_stream(stamps, read_tracks_jsonl(tracks), gate, score_invisible, tolerance)
