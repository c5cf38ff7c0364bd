"""fusionmot.io imports without its optional packages and names the extra when one is needed."""

from __future__ import annotations

import subprocess
import sys

import pytest

CODE = """
import sys
for name in ("rosbags", "foxglove", "rerun", "mcap", "cv2"):
    sys.modules[name] = None  # import fails as if not installed
import numpy as np
from types import SimpleNamespace
import fusionmot.io as fio
pts, _ = fio.decode_pointcloud2(SimpleNamespace(**fio.pack_pointcloud2(np.ones((3, 4)))))
assert pts.shape == (3, 4)
for call, extra in ((lambda: fio.Recording("x.bag"), "ros"),
                    (lambda: fio.BagWriter("x.bag", "ros1"), "ros"),
                    (lambda: fio.FoxgloveWriter("x.mcap"), "viz"),
                    (lambda: fio.RerunWriter("x.rrd"), "viz")):
    try:
        call()
    except ImportError as exc:
        assert f"fusionmot[{extra}]" in str(exc), str(exc)
    else:
        raise AssertionError("no ImportError")
print("ok")
"""


def test_optional_packages_are_imported_lazily(tmp_path):
    out = subprocess.run([sys.executable, "-c", CODE], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
    assert list(tmp_path.iterdir()) == []


def test_import_error_names_package_and_extra(monkeypatch):
    from fusionmot.io._deps import require

    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ImportError, match=r"'rerun-sdk' for testing: install it with pip install "
                                          r"'fusionmot\[viz\]'"):
        require("rerun", "testing")
