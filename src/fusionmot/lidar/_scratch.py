"""Scratch arrays that the numba kernels reuse from one scan to the next.

Fresh memory costs a page fault per 4 KiB page on first touch (about 1 us each on the
benchmark machine, a few MiB per 124k-point scan), so the kernels take their large temporary
arrays from here instead of allocating them on every call. Arrays that are returned to the
caller are always fresh.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["Scratch"]


class Scratch:
    """Named per-thread scratch arrays, grown on demand and kept between calls.

    Each thread gets its own arrays, so one segmenter or processor may be used from several
    threads at once (the kernels release the GIL).

    Examples
    --------
    >>> scratch = Scratch()
    >>> buf = scratch.get("bins", 1000, np.int32)   # contents are undefined
    >>> buf.shape
    (1000,)
    """

    def __init__(self) -> None:
        self._local = threading.local()

    def get(self, name: str, n: int, dtype: type | np.dtype) -> np.ndarray:
        """A C-contiguous array of ``n`` items of ``dtype``, with undefined contents.

        The array stays valid until the next ``get`` of the same ``name`` on this thread.
        """
        bufs: dict[str, np.ndarray] = self._local.__dict__.setdefault("bufs", {})
        buf = bufs.get(name)
        dt = np.dtype(dtype)
        if buf is None or buf.dtype != dt or buf.shape[0] < n:
            size = n if buf is None else max(n, buf.shape[0] + buf.shape[0] // 4)
            buf = np.empty(size, dt)
            bufs[name] = buf
        return buf[:n]
