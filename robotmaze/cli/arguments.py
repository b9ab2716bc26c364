"""Argument types and argument groups shared by the sub-commands.

Numbers are checked where they are parsed: a bad one is an argparse error (exit status 2,
no traceback), the same for every command. Nothing here imports a simulation, an ESN or
Rerun: building every parser (`robotmaze --help`) stays light.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from robotmaze.cli import defaults
from robotmaze.cli.defaults import MAX_STEPS
from robotmaze.errors import argparse_type, check_nonnegative, check_seed
from robotmaze.experiments import dask_backend
from robotmaze.recording import live_flags

# What a robot argument may be (`world.robot.resolve`).
ROBOT_HELP = (
    "a shipped robot's name (reference, compact, heavy), family:SEED for a generated body "
    "(`robotmaze make-robot`), or an MJCF path"
)

_argument = argparse_type


# A seed in [0, 2**32) (numpy's RandomState), for every --seed.
seed = _argument(check_seed)
# A finite std >= 0 [rad], for --heading-noise (rollout and generate alike).
noise_rad = _argument(lambda text: check_nonnegative(text, "--heading-noise", "rad"))


def _whole_number(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected a number >= {low}, got {value}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (runs, steps, workers)."""
    return _whole_number(text, 1)


def non_negative_int(text: str) -> int:
    """A whole number >= 0 (0: skip that part)."""
    return _whole_number(text, 0)


def steps(text: str) -> int:
    """A run length in [1, MAX_STEPS] (1,000,000 steps: 14 h of simulated time)."""
    value = positive_int(text)
    if value > MAX_STEPS:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_STEPS:,} steps (14 h of simulated time), got {value:,}"
        )
    return value


def npz_path(text: str) -> Path:
    """An output path ending in .npz."""
    path = Path(text)
    if path.suffix != ".npz":
        raise argparse.ArgumentTypeError(f"must end in .npz, got {text!r}")
    return path


def add_world_arguments(p: argparse.ArgumentParser) -> None:
    """The robot, the tutor walls' sequence, perturbations and the progress bar."""
    p.add_argument("--robot", help=f"{ROBOT_HELP} (default: reference)")
    p.add_argument(
        "--sequence",
        default="RL",
        help="loops requested, repeated: L/R or A/B letters (A = L = top loop), or 'random' "
        "for 64 random letters drawn from --seed; the tutor walls force them and, for a cued "
        "ESN, the cues ask for them",
    )
    p.add_argument(
        "--perturb",
        help="robot perturbations, e.g. friction=0.5,mass=1.5,sensor_noise=0.02,"
        "wheel_gain=0.9,sensor_angle_deg=3 (see robotmaze/world/variations.py)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_run_arguments(
    p: argparse.ArgumentParser, *, runs: int, closed_loop_steps: int, runs_help: str | None = None
) -> None:
    """What every multi-run experiment takes: how many runs, of which length, on how many
    worker processes (default: one per core), from which seed, on which robot."""
    p.add_argument("--runs", type=positive_int, default=runs, help=runs_help)
    p.add_argument("--steps", type=steps, default=50_000, help="tutor dataset length")
    p.add_argument("--closed-loop-steps", type=steps, default=closed_loop_steps)
    p.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1)
    add_scheduler_argument(p)


def add_loop_arguments(p: argparse.ArgumentParser) -> None:
    """--loops K and --max-closed-loop-steps: each closed loop judged in loops at the pace of
    its body's tutor data (`control.loop_time`), not over --closed-loop-steps."""
    p.add_argument(
        "--loops",
        type=positive_int,
        help="judge each closed loop in K loops, not steps: it drives the steps its body needs "
        "for K loops at the pace of its tutor data (the median steps between decisions) and "
        "alternates when K loops are completed, alternating, with no failure before the "
        f"K-th ends; --closed-loop-steps is then unused (e.g. --loops {defaults.LOOPS}, about "
        "the reference robot's loops in 7000 steps; default: judged in steps)",
    )
    p.add_argument(
        "--max-closed-loop-steps",
        type=steps,
        default=defaults.MAX_CLOSED_LOOP_STEPS,
        help="with --loops, the longest closed loop (a very slow body's budget is cut to it)",
    )


def add_scheduler_argument(p: argparse.ArgumentParser) -> None:
    """--scheduler ADDRESS: the runs on a Dask cluster (default: $DASK_SCHEDULER_ADDRESS,
    else local worker processes, no Dask)."""
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=dask_backend.scheduler_address(None),
        help="run on the Dask scheduler at ADDRESS (e.g. tcp://host:8786), or 'local' for an "
        "embedded cluster of --workers processes whose dashboard URL is printed (default: "
        f"${dask_backend.ENVIRONMENT_VARIABLE}, else local worker processes without Dask)",
    )


def add_esn_arguments(p: argparse.ArgumentParser, *, config: str, config_help: str) -> None:
    """The ESN config, the robot and the seed of the data and of the first ESN."""
    p.add_argument("--config", default=config, help=config_help)
    p.add_argument("--robot", help=f"{ROBOT_HELP} (default: reference)")
    p.add_argument("--seed", type=seed, default=0, help="data seed and first ESN seed")


def add_output_arguments(p: argparse.ArgumentParser, name: str) -> None:
    """--out runs/NAME.json (git-ignored: a run never writes over the committed results in
    results/), --save/--rrd recordings/NAME.rrd and the live-viewing flags
    (`recording.live_flags`)."""
    p.add_argument("--out", type=Path, default=Path(f"runs/{name}.json"))
    live_flags.add_args(p, default=Path(f"recordings/{name}.rrd"), path_type=Path)


def add_controller_arguments(p: argparse.ArgumentParser, *, steps_help: str) -> None:
    """Who drives (the tutor or a trained ESN), for how many steps, from which seed, with
    or without tutor walls, and with how much heading noise: `rollout` and `view` alike."""
    p.add_argument(
        "--controller",
        choices=["tutor", "esn"],
        default="tutor",
        help="the Braitenberg tutor (with tutor walls) or a trained ESN (without them)",
    )
    p.add_argument("--model", help="ESN model .npz (from `robotmaze train`) for --controller esn")
    p.add_argument("--steps", type=steps, default=10_000, help=steps_help)
    p.add_argument("--seed", type=seed, default=0)


def add_tutor_arguments(p: argparse.ArgumentParser) -> None:
    """--tutor-walls and --heading-noise: how the tutor drives (`rollout` and `view`)."""
    p.add_argument(
        "--tutor-walls",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="switch tutor walls on (default) or let the tutor drive without them",
    )
    p.add_argument(
        "--heading-noise",
        type=noise_rad,
        default=0.0,
        help="std of noise on the heading sent to the wheels each step [rad]",
    )
