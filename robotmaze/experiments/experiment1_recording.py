"""The recording of experiment 1 (`recordings/experiment1.rrd`): the best and the worst
closed loops (in 3D too), the open-loop prediction against the target, and the table, each
in its own tab."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

from robotmaze.recording import panels
from robotmaze.recording import rollout_log as recording
from robotmaze.recording.rollout_views import MAZE_SIZE_M
from robotmaze.recording.streams import Live
from robotmaze.world.task import load

if TYPE_CHECKING:  # experiment1 imports this module: its types only for the annotations.
    from robotmaze.experiments.engine import Outcome
    from robotmaze.experiments.experiment1 import RunResult


def write_recording(
    outcome: Outcome[RunResult],
    results: dict[str, Any],
    path: str | os.PathLike,
    live: Live | None = None,
) -> None:
    """The best and worst runs of `outcome` (by `experiment1.score`), the best run's
    open-loop prediction on the held-out tutor data (its steps counted from 0, as the
    closed loops'), and `results` as the markdown table; streamed live as `live`
    asks."""
    from robotmaze.experiments.experiment1 import best, markdown, worst

    env = load(outcome.extra["robot"])
    layout, model = env.task.layout, env.physics.model.ptr
    top, bottom, data = best(outcome.runs), worst(outcome.runs), outcome.extra["data"]
    train_steps = results["config"]["train_steps"]
    with recording.recording_file(
        str(path),
        experiment1_blueprint(
            top.seed, bottom.seed, maze_size=layout.size, robot=recording.robot_in(model)
        ),
        recording_name="experiment 1",
        live=live,
    ) as rec:
        for prefix, run in (("best", top), ("worst", bottom)):
            summary = run.closed_loop
            recording.log_rollout(
                rec,
                layout,
                run.trajectory,
                prefix=prefix,
                description=_description(prefix, run.seed, summary),
                model=model,
            )
        # On `step` from 0, beside the closed loops (step 0 = the first held-out step), so
        # that the time cursor of the closed loops falls inside it.
        steps = np.arange(data.steps - train_steps)
        series = {"target": data.target[train_steps:], "prediction": top.predictions}
        for name, values in series.items():
            panels.log_series(rec, f"open_loop/{name}", steps, values, name)
        panels.log_markdown(rec, "results", markdown(results))


def experiment1_blueprint(
    best_seed: int,
    worst_seed: int,
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    robot: str | None = None,
) -> Any:
    """The recording's tabs: the best and the worst run (seeds `best_seed`, `worst_seed`;
    the map and the 3D scene of a maze of `maze_size` (width, height) [m], its camera
    following `robot` if named, and the time series), the best run's open loop, the
    results table. Built from these alone, so that the layout can be drawn (and digested)
    without running the experiment."""
    return recording.blueprint(
        *(
            recording.rollout_view(
                prefix,
                maze_size=maze_size,
                name=f"{prefix} run (seed {seed})",
                scene=True,
                robot=robot,
            )
            for prefix, seed in (("best", best_seed), ("worst", worst_seed))
        ),
        panels.time_series_view("open loop (best run)", "/open_loop"),
        panels.text_view("results", "/results"),
    )


def _description(prefix: str, seed: int, summary: dict) -> str:
    """The description panel of a closed-loop run: its seed, length, decisions, collisions
    and first failure ("none" when it has none)."""
    step, kind = summary["first_failure_step"], summary.get("first_failure_kind")
    failure = "none" if step is None else f"{kind or 'failure'} at step {step:,}"
    return (
        f"# {prefix} run: seed {seed}\n\nESN alone, no tutor walls, {summary['steps']:,} "
        f"steps. Decisions `{summary['decisions'] or '-'}`, collisions "
        f"{summary['collisions']}, first failure: {failure}."
    )
