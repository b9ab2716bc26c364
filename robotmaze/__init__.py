"""robotmaze: implicit vs explicit memory of a reservoir-driven robot in a MuJoCo 8-maze."""

import os

__version__ = "0.1.0"  # Before the imports below: lower modules record it in their files.

# Headless rendering; dm_control reads this when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from robotmaze.world.task import load

__all__ = ["load"]
