"""The recording of experiment 2 (`recordings/experiment2.rrd`): the paper's figure 7, the
cued ESN beside the uncued control, the results table; `log_runs` is shared with the study's
recording."""

from __future__ import annotations

import os
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any

from robotmaze.experiments.report_text import format_value
from robotmaze.recording import panels
from robotmaze.recording import rollout_log as recording
from robotmaze.recording.rollout_views import MAZE_SIZE_M
from robotmaze.recording.streams import Live
from robotmaze.world.itinerary import RANDOM
from robotmaze.world.maze import MazeLayout
from robotmaze.world.task import load
from robotmaze.world.trajectory import Trajectory

if TYPE_CHECKING:  # experiment2 imports this module: its types only for the annotations.
    from robotmaze.experiments.engine import Outcome
    from robotmaze.experiments.experiment2 import RunResult


def log_runs(
    rec: Any,
    layout: MazeLayout,
    trajectories: dict[str, Trajectory],
    summaries: dict[str, dict[str, dict[str, Any]]],
    root: str = "",
    model: Any = None,
) -> None:
    """Logs rollouts keyed "cued/SEQ" or "uncued/SEQ" under `root`, each described by its
    summary (`summaries[kind][SEQ]`): what was requested, what was taken; in 3D too given
    the compiled `model`."""
    for key, trajectory in trajectories.items():
        kind, name = key.split("/")
        summary = summaries[kind][name]
        recording.log_rollout(
            rec,
            layout,
            trajectory,
            prefix="/".join(p for p in (root, key) if p),
            description=f"# {kind} ESN, requested {name}\n\n"
            f"Requested `{summary['requested']}`, taken `{summary['decisions_taken']}`: "
            f"accuracy {format_value(summary['sequence_accuracy'])}, collisions "
            f"{summary['collisions']}.",
            model=model,
        )


FIGURE_7_TAB = "cued ESN: ABAB and random (figure 7)"
# Rollouts side by side in a tab of further sequences: each with its 3D scene, so that a
# title such as "3D cued ESN, AABAABBBABBAABAB" fits in a 1600-pixel-wide window.
MORE_PER_TAB = 2


def _pair(
    rollouts: Collection[str],
    maze_size: tuple[float, float],
    names: Sequence[str],
    title: str,
    robot: str | None = None,
) -> Any:
    """Side-by-side sequence views (with the 3D scene, following `robot` if named) of those
    of `names` that are among `rollouts`, or None."""
    present = [n for n in names if n in rollouts]
    if not present:
        return None
    return panels.horizontal(
        *(
            recording.sequence_view(n, maze_size=maze_size, name=n, scene=True, robot=robot)
            for n in present
        ),
        name=title,
    )


def parts(rollouts: Sequence[str]) -> list[tuple[Sequence[str], str]]:
    """`rollouts` cut into tabs of `MORE_PER_TAB`, each with its title's suffix ("", " (2)",
    ...)."""
    return [
        (rollouts[start : start + MORE_PER_TAB], f" ({start // MORE_PER_TAB + 1})" if start else "")
        for start in range(0, len(rollouts), MORE_PER_TAB)
    ]


def experiment2_blueprint(
    sequences: Sequence[str],
    rollouts: Collection[str],
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    robot: str | None = None,
) -> Any:
    """The recording's tabs: figure 7 (ABAB and random), the cued ESN against the uncued
    control on AABB, the cued ESN's other `sequences` (the requested ones, in their order),
    the results table; each sequence tab shows those of its rollouts ("cued/SEQ",
    "uncued/SEQ") that are among `rollouts` (the recorded ones), the maps of a maze of
    `maze_size` (width, height) [m] in 3D too (the camera following `robot` if named); a
    tab with none is left out. Built from these alone, so that the layout can be drawn
    (and digested) without running the experiment."""
    others = [f"cued/{n}" for n in sequences if n not in ("ABAB", RANDOM, "AABB")]
    tabs = [
        _pair(rollouts, maze_size, ["cued/ABAB", f"cued/{RANDOM}"], FIGURE_7_TAB, robot),
        _pair(
            rollouts,
            maze_size,
            ["cued/AABB", "uncued/AABB"],
            "AABB: cued ESN vs uncued control",
            robot,
        ),
        *(
            _pair(rollouts, maze_size, part, "cued ESN: other sequences" + suffix, robot)
            for part, suffix in parts([o for o in others if o in rollouts])
        ),
        panels.text_view("results", "/results"),
    ]
    return recording.blueprint(*(t for t in tabs if t is not None))


def write_recording(
    outcome: Outcome[RunResult],
    summary: dict[str, Any],
    path: str | os.PathLike,
    live: Live | None = None,
) -> None:
    """`recordings/experiment2.rrd`: the paper's figure 7 (x and y over time for ABAB and a
    random sequence) beside the map with the cue band lit, the uncued control next to the
    cued ESN on AABB, and the results table, each in its own tab, of the best run; the maps
    in 3D too; streamed live as `live` asks."""
    from robotmaze.experiments.experiment2 import best, markdown

    env = load(outcome.extra["robot"])
    layout, model = env.task.layout, env.physics.model.ptr
    run = best(outcome.runs)
    with recording.recording_file(
        str(path),
        experiment2_blueprint(
            summary["sequences"],
            run.trajectories,
            maze_size=layout.size,
            robot=recording.robot_in(model),
        ),
        recording_name="experiment 2",
        live=live,
    ) as rec:
        summaries = {"cued": run.cued, "uncued": run.uncued}
        log_runs(rec, layout, run.trajectories, summaries, model=model)
        panels.log_markdown(rec, "results", markdown(summary))
