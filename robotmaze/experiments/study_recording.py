"""`recordings/study.rrd`: one tab per experiment and one for the report.

Experiment 1: the best uncued run's closed loop (the map with robot and rays, the sensors),
its open loop against the tutor, the PCA cloud with the live state, the decoding.
Experiment 2: each requested sequence (the map with the cue band, x and y, requested
against taken), the cued ESN's and the uncued control's.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.analysis.report import Analysis
from robotmaze.experiments import experiment1, experiment2, experiment2_recording
from robotmaze.learning.dataset import Dataset
from robotmaze.recording import panels
from robotmaze.recording import rollout_log as recording
from robotmaze.recording.analysis_log import TRUTH_COLOR, decoding_view, log_analysis, pca_view
from robotmaze.recording.rollout_views import sensors_view
from robotmaze.recording.streams import Live
from robotmaze.world.itinerary import RANDOM

EXPERIMENT2_SHOWN = (f"cued/{RANDOM}", "cued/AABB", "uncued/AABB")  # The first tab's order.
# The map's and the sensors' rows in experiment 1's tab: the sensors' plot tall enough for
# its legend of 8 in a 1000-pixel-high window.
EXPERIMENT1_ROW_SHARES = (2, 1)
# Characters of a markdown table row beyond which the viewer's text panel, 1600 pixels
# wide, cuts the table off on the right (about 8 pixels a character, no wrapping in cells).
TABLE_MAX_CHARS = 180
_CELL_SEPARATOR = re.compile(r"(?<!\\)\|")  # A "|" not escaped as "\|".


def viewer_markdown(markdown: str) -> str:
    """`markdown` with each table wider than `TABLE_MAX_CHARS` written as a list, one item
    per row (its first cell in bold, the other cells below it, each named by its column),
    so that the viewer's text panel shows every cell; narrower tables and the other lines
    are left as they are."""
    lines = markdown.split("\n")
    out: list[str] = []
    start = 0
    while start < len(lines):
        end = start
        while end < len(lines) and lines[end].lstrip().startswith("|"):
            end += 1
        table = lines[start:end]
        if len(table) < 2 or max(len(row) for row in table) <= TABLE_MAX_CHARS:
            out.extend(table or lines[start : start + 1])
            start = max(end, start + 1)
            continue
        header, *rows = (_cells(row) for row in table)
        rows = [r for r in rows if not all(set(c) <= set("-: ") for c in r)]  # The rule.
        for row in rows:
            out.append(f"- **{row[0]}**")
            out.extend(
                f"  - {name}: {cell}" for name, cell in zip(header[1:], row[1:], strict=False)
            )
        start = end
    return "\n".join(out)


def _cells(row: str) -> list[str]:
    """The cells of a markdown table row ("| a | b |" -> ["a", "b"])."""
    return [cell.strip() for cell in _CELL_SEPARATOR.split(row.strip())[1:-1]]


def write_recording(
    path: str | os.PathLike,
    found: Analysis,
    best: experiment1.RunResult,
    best_cued: experiment2.RunResult,
    data: Dataset,
    report: dict[str, Any],
    markdown: str,
    *,
    live: Live | None = None,
) -> None:
    """Writes the study's recording (see `study_blueprint`; the 3D scenes from the
    analysis's model); `markdown` is the report; streamed live as `live` asks."""
    layout = found.layout
    projection = np.asarray(found.pca_result["projection"])
    cloud = (projection.min(axis=0), projection.max(axis=0))
    trajectories = {**best_cued.trajectories, **best.control_trajectories}
    scene = found.model is not None
    robot = recording.robot_in(found.model) if scene else None
    with recording.recording_file(
        path,
        study_blueprint(layout.size, cloud, sorted(trajectories), scene=scene, robot=robot),
        recording_name="study",
        live=live,
    ) as rec:
        log_analysis(rec, found, prefix="experiment1")
        # On `step` from 0, beside the closed loop (step 0 = the first held-out step).
        train_steps = report["experiment1"]["config"]["train_steps"]
        steps = np.arange(data.steps - train_steps)
        for name, values, color in (
            ("tutor", data.target[train_steps:], TRUTH_COLOR),
            ("ESN", best.predictions, recording.COMMAND_COLOR),
        ):
            panels.log_series(rec, f"experiment1/open_loop/{name}", steps, values, name, color)
        experiment2_recording.log_runs(
            rec,
            layout,
            trajectories,
            {"cued": best_cued.cued, "uncued": best.control},
            root="experiment2",
            model=found.model,
        )
        panels.log_markdown(rec, "results", viewer_markdown(markdown))


def _sequences_tab(
    maze_size: tuple[float, float],
    rollouts: Sequence[str],
    name: str,
    scene: bool = False,
    robot: str | None = None,
) -> Any:
    return panels.horizontal(
        *(
            recording.sequence_view(
                f"experiment2/{p}",
                maze_size=maze_size,
                name=p.replace("/", " ESN, "),
                scene=scene,
                robot=robot,
            )
            for p in rollouts
        ),
        name=name,
    )


def study_blueprint(
    maze_size: tuple[float, float],
    cloud: tuple[np.ndarray, np.ndarray],
    rollouts: Sequence[str],
    *,
    scene: bool = False,
    robot: str | None = None,
) -> Any:
    """Tabs: experiment 1 (the map with robot and rays, the sensors, the ESN against the
    tutor, the PCA cloud with the live state, the decoding), experiment 2 (each requested
    sequence: the map with the cue band, x and y, requested against taken), the report,
    and the analysed run's rollout. `cloud` is the PCA projection's (min, max) corners,
    `rollouts` experiment 2's recorded ones ("cued/SEQ", "uncued/SEQ"); with `scene` the
    maps are in 3D too, the camera following `robot` if named. Built from these alone, so
    that the layout can be drawn (and digested) without running the study."""
    exp1 = panels.horizontal(
        panels.vertical(
            recording.map_view("experiment1/run", maze_size=maze_size, name="uncued ESN alone"),
            sensors_view("experiment1/run"),
            row_shares=list(EXPERIMENT1_ROW_SHARES),
        ),
        panels.vertical(
            pca_view(cloud, "experiment1"),
            panels.time_series_view(
                "open loop on held-out tutor data: ESN vs tutor heading [rad]",
                "/experiment1/open_loop",
            ),
            row_shares=[3, 1],
        ),
        panels.vertical(
            decoding_view("states", "experiment1"),
            decoding_view("sensors", "experiment1"),
        ),
        column_shares=[2, 3, 2],
        name="experiment 1: memory without cues",
    )
    shown = [p for p in EXPERIMENT2_SHOWN if p in rollouts]
    others = [p for p in rollouts if p not in shown]
    tabs = [
        exp1,
        _sequences_tab(maze_size, shown, "experiment 2: cues make it explicit", scene, robot),
        panels.text_view("report", "/results"),
    ]
    for part, suffix in experiment2_recording.parts(others):
        name = "experiment 2: more sequences" + suffix
        tabs.append(_sequences_tab(maze_size, part, name, scene, robot))
    tabs.append(
        recording.rollout_view(
            "experiment1/run", maze_size=maze_size, name="rollout", scene=scene, robot=robot
        )
    )
    return recording.blueprint(*tabs)
