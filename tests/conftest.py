"""Shared fixtures: headless rendering, and rerun's CLI kept out of the home directory."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def rerun_env(tmp_path):
    """Environment for running the `rerun` CLI without touching the user's home."""
    env = dict(os.environ)
    for name in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
        path = tmp_path / name.lower()
        path.mkdir()
        env[name] = str(path)
    return env
