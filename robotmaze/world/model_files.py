"""Where the MJCF models are: the arena and the shipped robots, found without MuJoCo.

Kept apart from `robot.py` (which compiles and checks robot files, and so loads MuJoCo) so
that listing the shipped robots, as the command line's defaults do, imports nothing heavy.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def _models_dir() -> Path:
    """The MJCF models: inside the installed package (a wheel ships them as
    `robotmaze/models`), else at the top of the source checkout, where they live."""
    packaged = Path(str(importlib.resources.files("robotmaze"))) / "models"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


MODELS_DIR = _models_dir()
# A robot argument naming a body of the generated family (`world.robot_family`): "family:7".
FAMILY_PREFIX = "family:"
ROBOTS_DIR = MODELS_DIR / "robots"


def shipped_robots() -> dict[str, Path]:
    """Name -> path of every robot file in models/robots/."""
    return {p.stem: p for p in sorted(ROBOTS_DIR.glob("*.xml"))}
