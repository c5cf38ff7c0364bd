"""Small input-validation helpers shared by the dataclasses and configs.

Every helper raises :class:`ValueError` whose message names the field, the
offending value and what was expected, as the project's error convention asks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "finite_float", "positive_int", "positive_float", "nonneg_float", "finite_array", "prob_float",
]


def finite_float(name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    try:
        out = float(value)
    except OverflowError:  # a Python int beyond the float range, e.g. 10**400
        digits = int(int(value).bit_length() * math.log10(2)) + 1  # str() may refuse it
        raise ValueError(f"{name} must be finite, got an int of {digits} digits") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    return out


def bool_flag(name: str, value: Any) -> bool:
    """Return ``value`` if it is a bool (``True``/``False``, not ``1`` or ``"yes"``), else raise
    ``ValueError``."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be a bool, got {value!r}")
    return value


def positive_int(name: str, value: Any) -> int:
    """Return ``value`` if it is an int >= 1 (not a bool), else raise ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    return value


def positive_float(name: str, value: Any) -> float:
    """Return ``value`` as a float > 0 or raise ``ValueError``."""
    out = finite_float(name, value)
    if out <= 0.0:
        raise ValueError(f"{name} must be > 0, got {out!r}")
    return out


def nonneg_float(name: str, value: Any) -> float:
    """Return ``value`` as a float >= 0 or raise ``ValueError``."""
    out = finite_float(name, value)
    if out < 0.0:
        raise ValueError(f"{name} must be >= 0, got {out!r}")
    return out


def prob_float(name: str, value: Any) -> float:
    """Return ``value`` as a float in [0, 1] or raise ``ValueError``."""
    out = finite_float(name, value)
    if not 0.0 <= out <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {out!r}")
    return out


def finite_array(
    name: str, value: Any, shape: Sequence[int | None] | None = None, dtype: Any = float
) -> np.ndarray:
    """Return ``value`` as a finite ndarray, checking its shape.

    Parameters
    ----------
    name : str
        Field name used in the error message.
    value : array_like
        The input.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any length.
    dtype : numpy dtype, optional
        Target dtype (default float64).
    """
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric array-like, got {value!r}") from exc
    if shape is not None:
        if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
        ):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr
