"""The LiDAR kernels are cached on disk, and still work where numba cannot cache."""

from __future__ import annotations

import logging

import numpy as np
import pytest

numba = pytest.importorskip("numba")


def _dispatchers() -> list[tuple[str, object]]:
    from numba.core.registry import CPUDispatcher

    from fusionmot.lidar import cluster, ground, processor

    out = []
    for mod in (cluster, ground, processor):
        for name in dir(mod):
            obj = getattr(mod, name)
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod.__name__:
                out.append((f"{mod.__name__}.{name}", obj))
    return out


def test_every_kernel_is_cached_on_disk() -> None:
    from numba.core.caching import NullCache

    kernels = _dispatchers()
    assert len(kernels) >= 15
    uncached = [name for name, d in kernels if isinstance(d._cache, NullCache)]
    assert uncached == []


def test_every_kernel_sets_fastmath_explicitly() -> None:
    """numba lets a kernel without the option inherit its first caller's fastmath flags
    (and caches that code), which changed a ring index on a ring edge."""
    implicit = [name for name, d in _dispatchers() if "fastmath" not in d.targetoptions]
    assert implicit == []


def test_njit_falls_back_to_no_cache(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """numba raises at decoration when no cache directory is writable (read-only install,
    no writable home): the kernel is then compiled without a cache, with one warning."""
    from fusionmot import _jit

    real = numba.njit

    def no_locator(*args: object, **kwargs: object) -> object:
        if kwargs.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file 'x'")
        return real(*args, **kwargs)

    monkeypatch.setattr(_jit.nb, "njit", no_locator)
    monkeypatch.setattr(_jit, "_warned", False)

    def add_one(a):
        return a + 1

    with caplog.at_level(logging.WARNING, logger="fusionmot._jit"):
        f = _jit.njit(nogil=True)(add_one)
        g = _jit.njit()(add_one)
    assert f(np.int64(2)) == 3 and g(1.5) == 2.5
    assert caplog.text.count("NUMBA_CACHE_DIR") == 1

    def other_error(*args: object, **kwargs: object) -> object:
        raise RuntimeError("something else")

    monkeypatch.setattr(_jit.nb, "njit", other_error)
    with pytest.raises(RuntimeError, match="something else"):
        _jit.njit()(add_one)
