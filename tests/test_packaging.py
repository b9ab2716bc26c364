"""The wheel works away from the checkout: it ships the models, the presets and every module.

Builds a wheel from a copy of the source tree (so stale `build/` files of the checkout
cannot leak in, and nothing is written into the checkout), installs it without its
dependencies into a fresh venv that sees this environment's packages, and runs a 200-step
rollout from a directory outside the checkout. About 15 s.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# What the wheel is built from; the rest of the checkout is left behind.
_SOURCE_ITEMS = ("pyproject.toml", "README.md", "robotmaze", "models")


def _run(argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(argv, capture_output=True, text=True, **kwargs)
    assert result.returncode == 0, f"{argv}\n{result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, Path]:
    """A fresh venv with the wheel installed; its python, the wheel and a work directory."""
    base = tmp_path_factory.mktemp("packaging")
    source = base / "source"
    source.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "build", "*.egg-info")
    for item in _SOURCE_ITEMS:
        if (ROOT / item).is_dir():
            shutil.copytree(ROOT / item, source / item, ignore=ignore)
        else:
            shutil.copy2(ROOT / item, source / item)
    wheels = base / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)])
    (wheel,) = wheels.glob("robotmaze-*.whl")
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    # The venv sees this environment's dependencies (mujoco, dm-control, ...) through a
    # .pth line, after its own site-packages, so `robotmaze` comes from the wheel.
    site = Path(
        _run([str(python), "-c", "import site; print(site.getsitepackages()[0])"]).stdout.strip()
    )
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
          "--no-index", "-q", str(wheel)])  # fmt: skip
    work = base / "elsewhere"
    work.mkdir()
    return {"python": python, "wheel": wheel, "work": work, "source": source, "venv": venv}


def test_the_wheel_holds_every_module_and_model(installed):
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        names = set(wheel.namelist())
    source = installed["source"]
    modules = {p.relative_to(source).as_posix() for p in (source / "robotmaze").rglob("*.py")}
    assert modules - names == set(), "add the new package to pyproject's packages list"
    models = {
        "robotmaze/models/" + p.relative_to(source / "models").as_posix()
        for p in (source / "models").rglob("*")
        if p.suffix in (".xml", ".md")
    }
    assert models and models - names == set()
    presets = {p.name for p in (source / "robotmaze" / "reservoir" / "presets").glob("*.toml")}
    assert presets and {f"robotmaze/reservoir/presets/{n}" for n in presets} <= names


_INSPECT = """
import json, robotmaze
from importlib import resources
from robotmaze.world import robot, task
try:
    from robotmaze.reservoir.config import PRESETS, load_config
except ImportError:  # Before the reservoir restructure.
    from robotmaze.reservoir.esn import PRESETS, load_config
presets = sorted(p.name for p in (resources.files("robotmaze.reservoir") / "presets").iterdir()
                 if p.name.endswith(".toml"))
print(json.dumps({
    "package": robotmaze.__file__,
    "models": str(robot.MODELS_DIR),
    "arena": str(task.ARENA_PATH),
    "robots": sorted(robot.shipped_robots()),
    "presets": presets,
    "configs": {name: load_config(name).units for name in PRESETS},
}))
"""


def test_installed_package_reads_its_own_models_and_presets(installed):
    venv, work = installed["venv"], installed["work"]
    result = _run([str(installed["python"]), "-c", _INSPECT], cwd=work)
    found = json.loads(result.stdout)
    for key in ("package", "models", "arena"):
        assert Path(found[key]).is_relative_to(venv), (key, found[key])
    assert found["robots"] == ["compact", "heavy", "reference"]
    source_presets = sorted(
        p.name for p in (installed["source"] / "robotmaze" / "reservoir" / "presets").glob("*.toml")
    )
    assert found["presets"] == source_presets
    assert all(units > 0 for units in found["configs"].values())


def test_a_rollout_runs_from_the_installed_package(installed):
    work = installed["work"]
    script = installed["venv"] / "bin" / "robotmaze"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    _run([str(script), "rollout", "--steps", "200", "--quiet", "--rrd", "out/r.rrd"],
         cwd=work, env=env)  # fmt: skip
    summary = json.loads((work / "out" / "r.json").read_text())
    assert summary["steps"] == 200 and summary["robot"] == "reference"
    assert Path(summary["robot_file"]).is_relative_to(installed["venv"])
    assert (work / "out" / "r.rrd").stat().st_size > 0
