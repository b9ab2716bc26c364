"""The MuJoCo viewer commands: `export-scene` and `view`.

`export-scene` writes the arena with a robot as one standalone MJCF file
(`world.scene_export`), which `python -m mujoco.viewer --mjcf=scene.xml` opens. `view`
drives the tutor or a trained ESN in MuJoCo's passive viewer (`mujoco.viewer.launch_passive`)
in real time; where there is no display it says so in one line (exit status 2) and names
what works headless instead.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
import warnings
from typing import TYPE_CHECKING, Any, Protocol

from robotmaze.cli import signals_held
from robotmaze.cli.arguments import (
    ROBOT_HELP,
    add_controller_arguments,
    add_tutor_arguments,
    add_world_arguments,
)
from robotmaze.errors import UsageError, first_line

if TYPE_CHECKING:  # dm_control and MuJoCo are imported by the commands, not the parsers.
    from dm_control.rl import control

# What to do instead of `view` where no window can open.
HEADLESS_ALTERNATIVES = (
    "write the scene with `robotmaze export-scene --out scene.xml` and open it where there "
    "is a display (python -m mujoco.viewer --mjcf=scene.xml), or record the run with "
    "`robotmaze rollout` and open the .rrd with `rerun`"
)
VIEW_IDLE_POLL_S = 0.05  # How often a finished run checks whether the window was closed.


def check_display() -> None:
    """Checks that a window can open (GLFW, as MuJoCo's viewer uses), before any work.

    On Linux and the BSDs a display server is needed (X11's DISPLAY or WAYLAND_DISPLAY);
    GLFW is then initialised here, in the main thread, because the viewer initialises it in
    a thread of its own, where a failure ends the whole process (MuJoCo's fatal error,
    exit status 1) before the CLI could say what happened.

    Raises:
      UsageError: where there is no display, or it cannot be opened.
    """
    if sys.platform in ("darwin", "win32"):
        return  # A desktop session (macOS needs `mjpython`: `launch_passive` says so).
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError(
            "no display (neither DISPLAY nor WAYLAND_DISPLAY is set), so MuJoCo's viewer "
            f"cannot open a window: {HEADLESS_ALTERNATIVES}"
        )
    import glfw

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        opened = glfw.init()
    if not opened:
        why = _glfw_reason(caught[-1].message) if caught else "GLFW could not initialise"
        raise UsageError(f"cannot open a window ({why}): {HEADLESS_ALTERNATIVES}")


def _glfw_reason(warning: BaseException) -> str:
    """GLFW's description from its warning, "(65550) b'X11: Failed to open display :99'"."""
    text = first_line(warning)
    match = re.fullmatch(r"\(\d+\) b(['\"])(?P<why>.*)\1", text)
    return match["why"] if match else text


class Viewer(Protocol):
    """What `drive` needs of a viewer (`mujoco.viewer.Handle`)."""

    def is_running(self) -> bool: ...

    def sync(self) -> None: ...

    def lock(self) -> Any: ...


def drive(
    env: control.Environment,
    policy: Any,
    steps: int,
    viewer: Viewer,
    *,
    realtime: bool = True,
    progress: bool = False,
) -> int:
    """Resets `env`, runs `policy` for `steps` control steps and shows each in `viewer`.

    Each step holds the viewer's lock while the policy acts and the physics steps (the
    viewer reads the same MjData), then syncs the window; with `realtime`, it then waits
    out the rest of the control timestep, so one simulated second takes one second.

    Returns:
      The number of steps run: fewer than `steps` when the window was closed.

    Raises:
      UsageError: if the physics becomes unstable (the step and MuJoCo's warning).
    """
    from dm_control.rl import control
    from tqdm import tqdm

    timestep = env.reset()
    policy.reset(timestep.observation)
    period_s = env.control_timestep()
    deadline = time.perf_counter()
    for t in tqdm(range(steps), desc="view", unit="step", disable=not progress):
        if not viewer.is_running():
            return t
        with viewer.lock():
            action = policy(timestep.observation)
            try:
                timestep = env.step(action)
            except control.PhysicsError as error:
                raise UsageError(
                    f"the physics became unstable at step {t} ({first_line(error)})"
                ) from None
        viewer.sync()
        if realtime:  # A step that ran late is not made up for by rushing the next ones.
            deadline = max(deadline + period_s, time.perf_counter())
            time.sleep(max(0.0, deadline - time.perf_counter()))
    return steps


def _cmd_export_scene(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.world.scene_export import export_scene

    scene = export_scene(args.robot, args.out)
    files = "".join(f"\n  + {path}" for path in scene.assets)
    print(
        f"{scene.path}: the 8-maze with {scene.robot.name} at the start (keyframe "
        f"'start'){files}\nopen with: python -m mujoco.viewer --mjcf={scene.path}"
    )
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    # MuJoCo and dm_control are imported before GLFW starts (`check_display`), as they were
    # when the module imported them: the other way round, the process hung at exit once the
    # viewer had run (seen in tests/test_scene_export.py).
    with signals_held():  # Ctrl-C waits until the imports are done.
        import mujoco.viewer

        from robotmaze.cli.tools import _rollout_env
        from robotmaze.world import task  # noqa: F401 (dm_control, imported before GLFW)
    check_display()  # Before the environment is built.
    env, policy, _ = _rollout_env(args)

    physics = env.physics
    try:
        viewer = mujoco.viewer.launch_passive(physics.model.ptr, physics.data.ptr)
    except RuntimeError as error:  # macOS outside `mjpython`.
        raise UsageError(f"{first_line(error)}: {HEADLESS_ALTERNATIVES}") from None
    with viewer:
        ran = drive(env, policy, args.steps, viewer, realtime=True, progress=not args.quiet)
        decisions = "".join(e.label for e in env.task.events() if e.kind == "decision")
        print(
            f"{ran} steps, loops: {decisions or '-'}; close the window (or Ctrl-C) to end",
            flush=True,
        )
        while viewer.is_running():
            time.sleep(VIEW_IDLE_POLL_S)
    return 0


def _add_export_scene(sub: Any) -> None:
    p = sub.add_parser(
        "export-scene",
        help="write the maze with a robot as one standalone MJCF file (for mujoco.viewer)",
    )
    p.add_argument("--robot", help=f"{ROBOT_HELP} (default: reference)")
    p.add_argument("--out", default="scene.xml", help="the .xml file to write (default scene.xml)")
    p.set_defaults(func=_cmd_export_scene)


def _add_view(sub: Any) -> None:
    p = sub.add_parser(
        "view", help="drive the tutor or an ESN in MuJoCo's viewer, in real time (needs a display)"
    )
    add_controller_arguments(p, steps_help="control steps (20 per second)")
    add_tutor_arguments(p)
    add_world_arguments(p)
    p.set_defaults(func=_cmd_view)


# Each adds its sub-command's parser (to the sub-parsers of `robotmaze`).
PARSERS = (_add_export_scene, _add_view)
