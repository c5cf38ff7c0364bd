"""Write-then-rename for every output file or folder of :mod:`fusionmot.io`.

An output is written under a hidden temporary name in the folder of its final path and
renamed onto that path only once it is complete, so that a run that fails half-way leaves no
half-written output (and leaves an existing file of that name as it was).
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

__all__ = ["AtomicPath"]


class AtomicPath:
    """A temporary path beside ``final`` that :meth:`commit` renames onto ``final``.

    Parameters
    ----------
    final : str or Path
        The output's path. Its folder must exist.
    overwrite : bool
        Whether :meth:`commit` may replace an existing ``final`` (a file, or a folder for
        directory outputs such as ROS 2 bags). When False an existing ``final`` is a
        ``ValueError`` raised here, before anything is written.
    """

    def __init__(self, final: str | Path, overwrite: bool = True) -> None:
        self.final = Path(final)
        parent = self.final.parent
        if not parent.is_dir():
            raise ValueError(f"output folder {str(parent)!r} of {str(self.final)!r} does not exist")
        if self.final.exists() and not overwrite:
            raise ValueError(f"output {str(self.final)!r} exists already (not overwriting)")
        self.overwrite = overwrite
        self.tmp = parent / f".{self.final.name}.{uuid.uuid4().hex[:8]}.tmp"
        self.done = False

    def commit(self) -> Path:
        """Rename the temporary path onto the final one; returns the final path."""
        if self.done:
            return self.final
        if not self.tmp.exists():
            raise ValueError(f"nothing was written to {str(self.tmp)!r} for {str(self.final)!r}")
        if self.final.is_dir() and not self.final.is_symlink():
            if not self.overwrite:
                raise ValueError(f"output {str(self.final)!r} exists already (not overwriting)")
            shutil.rmtree(self.final)
        os.replace(self.tmp, self.final)
        self.done = True
        return self.final

    def discard(self) -> None:
        """Remove the temporary path (after a failure); the final path is left untouched."""
        self.done = True
        if self.tmp.is_dir() and not self.tmp.is_symlink():
            shutil.rmtree(self.tmp, ignore_errors=True)
        elif self.tmp.exists() or self.tmp.is_symlink():
            self.tmp.unlink(missing_ok=True)
