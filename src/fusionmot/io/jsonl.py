"""``tracks.jsonl``: one JSON object per confirmed track per output time.

Keys: ``t`` [s], ``id``, ``class``, ``status``, ``x``, ``y`` [m], ``psi`` [rad] (ego frame),
``v`` [m/s], ``omega`` [rad/s], ``covariance`` (the 5x5 state covariance as nested lists) and,
when the ego pose in the odometry frame is given, ``x_odom``, ``y_odom`` [m] (the track's
position in that frame).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..types import Track
from ._atomic import AtomicPath
from ._scene import check_time, to_odom

__all__ = ["track_records", "TracksJsonlWriter"]


def track_records(t: float, tracks: Iterable[Track],
                  odom_pose: Sequence[float] | None = None,
                  confirmed_only: bool = True) -> list[dict[str, Any]]:
    """The ``tracks.jsonl`` objects of one output time.

    Parameters
    ----------
    t : float
        Output time [s].
    tracks : iterable of Track
        The tracker's tracks; only confirmed ones unless ``confirmed_only`` is False.
    odom_pose : (x, y, yaw), optional
        Ego pose in the odometry frame [m, m, rad]; adds ``x_odom`` and ``y_odom``.
    """
    out = []
    for tr in tracks:
        if confirmed_only and not tr.is_confirmed:
            continue
        x, y, psi, v, omega = (float(s) for s in tr.state)
        rec: dict[str, Any] = {
            "t": float(t), "id": int(tr.id), "class": tr.cls, "status": tr.status.value,
            "x": x, "y": y, "psi": psi, "v": v, "omega": omega,
            "covariance": [[float(c) for c in row] for row in tr.covariance],
        }
        if odom_pose is not None:
            rec["x_odom"], rec["y_odom"] = to_odom(odom_pose, x, y)
        out.append(rec)
    return out


class TracksJsonlWriter:
    """Write ``tracks.jsonl`` (see the module docstring), atomically.

    Lines go to a temporary file beside ``path``, renamed onto it by :meth:`close`; a failure
    inside the ``with`` block removes the temporary file and leaves ``path`` as it was.

    Examples
    --------
    >>> with TracksJsonlWriter("tracks.jsonl") as out:                 # doctest: +SKIP
    ...     out.write(t, tracker.step(...), odom_pose=(x, y, yaw))
    """

    def __init__(self, path: str | Path) -> None:
        self._atomic = AtomicPath(path)
        self.path = self._atomic.final
        self._fh = self._atomic.tmp.open("w", encoding="utf-8")
        self._last: float | None = None
        self.n_records = 0

    def write(self, t: float, tracks: Iterable[Track],
              odom_pose: Sequence[float] | None = None) -> int:
        """Write the confirmed tracks of output time ``t`` [s]; returns how many.

        Raises
        ------
        ValueError
            If ``t`` goes back in time or a value is not finite (naming the track).
        """
        if self._fh.closed:
            raise ValueError(f"TracksJsonlWriter for {str(self.path)!r} is closed")
        t = check_time(f"tracks.jsonl {str(self.path)!r}", t, self._last)
        self._last = t
        lines = []
        for rec in track_records(t, tracks, odom_pose):
            try:
                lines.append(json.dumps(rec, allow_nan=False, separators=(",", ":")))
            except ValueError as exc:
                raise ValueError(f"track {rec['id']} at t = {t} s has a non-finite value: "
                                 f"{rec}") from exc
        if lines:
            self._fh.write("\n".join(lines) + "\n")
        self.n_records += len(lines)
        return len(lines)

    def close(self) -> Path:
        """Finish and rename onto ``path``; returns ``path``."""
        if not self._fh.closed:
            self._fh.close()
            return self._atomic.commit()
        return self.path

    def abort(self) -> None:
        """Remove the partial output."""
        if not self._fh.closed:
            self._fh.close()
        self._atomic.discard()

    def __enter__(self) -> TracksJsonlWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
