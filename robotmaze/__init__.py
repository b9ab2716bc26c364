"""robotmaze: implicit vs explicit memory of a reservoir-driven robot in a MuJoCo 8-maze.

The public scripting API: what a headless rollout script needs, without reaching into the
subpackages.

    import robotmaze

    env = robotmaze.load("heavy", seed=0, tutor_walls=True)       # a dm_control Environment
    tutor = robotmaze.BraitenbergTutor.for_env(env, seed=0)
    log = robotmaze.run(env, tutor, 3000)                          # a Trajectory
    summary = robotmaze.summarize(env, log, controller="tutor")    # JSON-ready dict
    robotmaze.write_recording("recordings/tutor.rrd", env, log)    # the .rrd

    env, esn = robotmaze.load_esn_policy("esn.npz")                 # a trained ESN, alone

The layers below (`world`, `reservoir`, `control`, `learning`, `analysis`, `recording`,
`experiments`) are documented in their own `__init__`.
"""

import os

__version__ = "0.1.0"  # Before the imports below: lower modules record it in their files.

# Headless rendering; dm_control reads this when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

from robotmaze.control.body_poses import run
from robotmaze.control.esn_policy import EsnPolicy, esn_closed_loop, load_esn_policy
from robotmaze.control.rollout import summarize
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.errors import UsageError
from robotmaze.files import write_json
from robotmaze.recording.rollout_log import write_rollout
from robotmaze.world.task import load
from robotmaze.world.trajectory import Trajectory

__all__ = [
    "BraitenbergTutor",
    "EsnPolicy",
    "Trajectory",
    "UsageError",
    "esn_closed_loop",
    "load",
    "load_esn_policy",
    "run",
    "summarize",
    "write_json",
    "write_recording",
]


def write_recording(
    path: str | os.PathLike,
    env,
    trajectory: Trajectory,
    *,
    name: str = "rollout",
    description: str = "",
) -> None:
    """Writes a rollout of `env` to the Rerun file `path` (atomically), with its layout,
    and the 3D scene when the rollout recorded its bodies' poses (`robotmaze.run`)."""
    write_rollout(
        path,
        env.task.layout,
        trajectory,
        recording_name=name,
        description=description,
        model=env.physics.model.ptr,
    )
