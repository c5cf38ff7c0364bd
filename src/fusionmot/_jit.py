"""``njit``: numba's ``njit`` with an on-disk cache, and without it when there is nowhere to write.

The compiled kernels (LiDAR processing, the tracker's filter loops) are compiled once per
machine and kept in numba's on-disk cache, so later processes load them instead of compiling
(cold compile: seconds; a warm first call pays only numba's own start-up, a few hundred
milliseconds). numba looks for a writable cache directory
in this order:

1. ``$NUMBA_CACHE_DIR`` if that environment variable is set (set it before numba is imported);
2. ``__pycache__`` next to the source files (a source checkout or a writable site-packages);
3. the user cache directory, ``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba`` (an installed,
   read-only site-packages);

the cache is keyed by the source's content and the CPU, so it survives reinstalls of the same
version and is rebuilt for a different CPU. When none of them is writable (a read-only file
system with no writable home, some containers), ``numba.njit(cache=True)`` raises
``RuntimeError: cannot cache function ...: no locator available`` as the module is imported;
this decorator then compiles without a cache instead (every process pays the compile) and
logs a warning once, naming ``NUMBA_CACHE_DIR`` as the fix.

``fastmath`` is always passed explicitly (default False): numba lets a kernel without the
option inherit the fastmath flags of the kernel that calls it, compiles it once for
whichever caller reaches it first, and caches that; its rounding (a division by a
loop-invariant turned into a multiplication by the reciprocal, say) would then depend on the
order of first calls.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numba as nb

__all__ = ["njit"]

log = logging.getLogger(__name__)
_warned = False


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(cache=True, fastmath=False, **options)``, falling back to ``cache=False``
    (see above)."""
    options.setdefault("fastmath", False)

    def decorate(func: Callable[..., Any]) -> Any:
        global _warned
        try:
            return nb.njit(cache=True, **options)(func)
        except RuntimeError as exc:
            if "no locator available" not in str(exc):
                raise
            if not _warned:
                log.warning(
                    "numba finds no writable cache directory (%s); the compiled kernels are "
                    "compiled in every process. Set NUMBA_CACHE_DIR to a writable directory.",
                    exc,
                )
                _warned = True
            return nb.njit(cache=False, **options)(func)

    return decorate
