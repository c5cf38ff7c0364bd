"""fusionmot as an installed package: packaged configs, dependencies, and a real wheel.

The slow test builds a wheel from a clean copy of the sources, ``pip install``s it into a fresh
virtual environment outside the checkout and runs the CLI, the packaged configs and examples
from an unrelated working directory. To skip reinstalling torch and open3d, the fresh
environment sees this environment's third-party packages through a ``.pth`` file, added after
the install; the test asserts that ``fusionmot`` itself is imported from the wheel.
"""

from __future__ import annotations

import email.parser
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

import fusionmot
from fusionmot.config import CONFIG_DIR, available_configs

REPO = Path(__file__).resolve().parents[1]

#: Extras that are not runtime features and so stay out of ``all``.
NOT_RUNTIME_EXTRAS = {"dev", "bench"}


def _tree(root: Path) -> dict[str, bytes]:
    """Relative path -> bytes of every file under ``root`` (caches excluded)."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and "__pycache__" not in p.parts
    }


def test_packaged_configs_are_the_repository_configs() -> None:
    """``src/fusionmot/configs`` (shipped) and ``configs/`` (read by users) cannot drift."""
    top, packaged = _tree(REPO / "configs"), _tree(REPO / "src" / "fusionmot" / "configs")
    assert sorted(top) == sorted(packaged), (
        "configs/ and src/fusionmot/configs/ hold different files: "
        f"only in configs/: {sorted(set(top) - set(packaged))}, "
        f"only in the package: {sorted(set(packaged) - set(top))}"
    )
    differ = [name for name in top if top[name] != packaged[name]]
    assert not differ, f"edit both copies: these differ between configs/ and the package: {differ}"
    assert available_configs() == sorted(top)
    assert Path(CONFIG_DIR).resolve() == (REPO / "src" / "fusionmot" / "configs").resolve()


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def _names(requirements: list[str]) -> set[str]:
    out = set()
    for req in requirements:
        name = req.split(";")[0].split("[")[0]
        for sep in "<>=!~ ":
            name = name.split(sep)[0]
        out.add(name.strip().lower())
    return out


def _extras(spec: list[str]) -> set[str]:
    """The extras a ``fusionmot[a,b]`` self-reference pulls in."""
    out: set[str] = set()
    for req in spec:
        if req.startswith("fusionmot["):
            out |= {e.strip() for e in req[len("fusionmot[") : req.index("]")].split(",")}
    return out


def test_dependencies_and_extras() -> None:
    """filterpy (benchmarks and tests only) is no core dependency; ``all`` is every runtime
    extra; ``dev`` includes ``bench``."""
    project = _pyproject()["project"]
    extras = project["optional-dependencies"]
    assert "filterpy" not in _names(project["dependencies"])
    assert "filterpy" in _names(extras["bench"])
    assert "bench" in _extras(extras["dev"])
    runtime = set(extras) - NOT_RUNTIME_EXTRAS - {"all"}
    missing = runtime - _extras(extras["all"])
    assert not missing, f"add the runtime extra(s) {sorted(missing)} to `all` in pyproject.toml"
    # the library never imports filterpy
    offenders = [
        p.relative_to(REPO).as_posix()
        for p in (REPO / "src").rglob("*.py")
        if any(line.lstrip().startswith(("import filterpy", "from filterpy"))
               for line in p.read_text(encoding="utf-8").splitlines())
    ]
    assert not offenders, f"src/ imports filterpy (a bench/dev-only dependency): {offenders}"


def test_version_has_one_source() -> None:
    project = _pyproject()["project"]
    assert "version" not in project and "version" in project["dynamic"]
    dynamic = _pyproject()["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "fusionmot.__version__"}


# --------------------------------------------------------------------------------------------
# A real wheel in a fresh virtual environment
# --------------------------------------------------------------------------------------------

_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "*.nbi", "*.nbc")


def _run(cmd: list[str | Path], cwd: Path, env: dict[str, str] | None = None,
         timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    if check and proc.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {proc.returncode}\n"
                    f"stdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-4000:]}")
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A wheel built with pip from a clean copy of the sources (no stale build/ or caches)."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src-copy"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    for lic in REPO.glob("LICEN[CS]E*"):
        shutil.copy2(lic, src / lic.name)
    shutil.copytree(REPO / "src", src / "src", ignore=_IGNORE)
    dist = root / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, src], cwd=root)
    wheels = sorted(dist.glob("fusionmot-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.mark.slow
def test_wheel_holds_configs_weights_and_metadata(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        meta_name = next(n for n in names if n.endswith(".dist-info/METADATA"))
        meta = email.parser.Parser().parsestr(zf.read(meta_name).decode())
        for rel, data in _tree(REPO / "configs").items():
            assert zf.read(f"fusionmot/configs/{rel}") == data, rel
    weights = sorted(p.name for p in (REPO / "src/fusionmot/camera/weights").glob("*.pt"))
    assert weights, "no camera weights in the source tree"
    for w in weights:
        assert f"fusionmot/camera/weights/{w}" in names
    assert "fusionmot/py.typed" in names
    assert meta["Version"] == fusionmot.__version__
    core = [r for r in meta.get_all("Requires-Dist") if "extra ==" not in r]
    assert "filterpy" not in _names(core)
    assert {"bench", "dev", "all"} <= set(meta.get_all("Provides-Extra"))


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv outside the checkout with the wheel ``pip install``ed (``--no-deps``); the
    third-party packages of this environment are visible through a ``.pth`` file."""
    root = tmp_path_factory.mktemp("venv") / "venv"
    assert not root.resolve().is_relative_to(REPO.resolve())
    _run([sys.executable, "-m", "venv", "--without-pip", root], cwd=root.parent)
    python = root / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps", wheel],
         cwd=root.parent)
    purelib = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                        cwd=root.parent).stdout.strip())
    ours = [p for p in [*site.getsitepackages(), sysconfig.get_path("purelib"),
                        sysconfig.get_path("platlib")] if Path(p).is_dir()]
    # A plain directory line only appends it to sys.path: the .pth files in it (this
    # checkout's editable install among them) are not processed.
    (purelib / "zz_fusionmot_test_deps.pth").write_text("\n".join(dict.fromkeys(ours)) + "\n")
    return root


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "FUSIONMOT_KITTI_DATA")}
    env.update(MPLBACKEND="Agg", **extra)
    return env


@pytest.mark.slow
def test_installed_wheel_works_from_anywhere(venv: Path, tmp_path: Path) -> None:
    """``fusionmot --version``, the packaged configs and scenarios, a short demo and an example,
    all run by the wheel's own ``fusionmot`` from a directory that is not the checkout."""
    python, cli = venv / "bin" / "python", venv / "bin" / "fusionmot"
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = _env()

    out = _run([cli, "--version"], cwd=work, env=env).stdout.strip()
    assert out == f"fusionmot {fusionmot.__version__}"

    check = (
        "import fusionmot, pathlib, sys\n"
        "from fusionmot import TrackerConfig\n"
        "from fusionmot.apps.kitti import load_config\n"
        "from fusionmot.camera.detector import WEIGHTS_PATH\n"
        "from fusionmot.config import CONFIG_DIR, packaged_config\n"
        "from fusionmot.sim.scenario import Scenario\n"
        "venv = pathlib.Path(sys.argv[1]).resolve()\n"
        "here = pathlib.Path(fusionmot.__file__).resolve()\n"
        "assert here.is_relative_to(venv), f'fusionmot imported from {here}, not the wheel'\n"
        "assert CONFIG_DIR.resolve().is_relative_to(venv), CONFIG_DIR\n"
        "assert WEIGHTS_PATH.is_file(), WEIGHTS_PATH\n"
        "assert TrackerConfig.from_yaml(packaged_config('default')) == TrackerConfig()\n"
        "assert TrackerConfig.from_yaml(packaged_config('lidar_only')).mode == 'lidar'\n"
        "load_config()\n"
        "scen = Scenario.load('urban')\n"
        "print(len(scen.times), fusionmot.__file__)\n"
    )
    printed = _run([python, "-c", check, venv], cwd=work, env=env).stdout
    assert int(printed.split()[0]) > 1

    report = tmp_path / "demo"
    _run([cli, "demo", "--camera", "noise", "--lidar-seg", "labels", "--frames", "3",
          "--no-gif", "--no-progress", "--out", report], cwd=work, env=env)
    assert (report / "metrics.json").is_file() and (report / "tables.md").is_file()

    loop = _run([python, REPO / "examples" / "custom_sensor_loop.py"], cwd=work, env=env).stdout
    assert "id " in loop and "truth car" in loop

    # no KITTI folder given: the error names both the flag and the environment variable
    missing = _run([cli, "kitti"], cwd=work, env=env, check=False)
    assert missing.returncode == 2
    assert "--data" in missing.stderr and "FUSIONMOT_KITTI_DATA" in missing.stderr


@pytest.mark.slow
@pytest.mark.shared_data
def test_installed_wheel_runs_kitti(venv: Path, shared_data: Path, tmp_path: Path) -> None:
    """``fusionmot kitti`` and ``examples/kitti_sequence.py`` from the wheel, with the KITTI
    folder given by the environment variable, on one short labelled sequence."""
    cli, python = venv / "bin" / "fusionmot", venv / "bin" / "python"
    env = _env(FUSIONMOT_KITTI_DATA=str(shared_data / "kitti"))
    seqmap = tmp_path / "one.seqmap"
    seqmap.write_text("0003 empty 000000 000144\n")
    out = tmp_path / "kitti"
    printed = _run([cli, "kitti", "--split", seqmap, "--out", out, "--no-progress"],
                   cwd=tmp_path, env=env).stdout
    assert "| Car |" in printed and (out / "data" / "0003.txt").stat().st_size > 0
    example = _run([python, REPO / "examples" / "kitti_sequence.py", "--seq", "0003",
                    "--out", tmp_path / "example"], cwd=tmp_path, env=env).stdout
    assert "wrote" in example and "HOTA" in example

