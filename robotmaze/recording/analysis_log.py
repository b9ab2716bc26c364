"""Rerun views and logging of a reservoir analysis: the PCA cloud, the decoding, the map,
and where the memory lives.

`write_recording` writes an analysis (`analysis.report.Analysis`) as one .rrd file;
`log_analysis` and the views (`analysis_view`, `pca_view`, `decoding_view`, `memory_view`)
take an entity prefix, so that other recordings (the study's) can embed an analysis in a
tab of their own. Per-step data goes in columns (`send_columns`), styles are logged once.

With the memory measured (`analysis.memory.MemoryRecord`) the recording also shows the
strongest splitter cell's activity as the colour of the trail, the splitter cells' loadings
in the PCA view (`_log_loadings` says why loadings) and one state transplant run with its
moment marked (`memory_view`, `_log_memory`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib import colormaps
from matplotlib.colors import to_rgb

from robotmaze.analysis.decoding import CLASSIFIERS, TIME_RESOLVED_STEPS
from robotmaze.analysis.figures import TRAJECTORY_COLORS, UNLABELLED_COLOR
from robotmaze.analysis.labels import signed
from robotmaze.analysis.memory import FIGURE_CELLS, MemoryRecord
from robotmaze.analysis.pca import PROJECTION_DIMS
from robotmaze.analysis.report import Analysis, markdown
from robotmaze.analysis.splitter_cells import SPLITTER_P_MAX
from robotmaze.analysis.transplants import TransplantRun
from robotmaze.recording import rollout_log as recording
from robotmaze.recording import rollout_views
from robotmaze.recording.streams import Live
from robotmaze.world.maze import MAP_MARGIN_M
from robotmaze.world.trajectory import DECISION, Trajectory

CURRENT_COLOR = recording.ROBOT_COLOR
TRUTH_COLOR = (160, 160, 160)
TRAIL_STEPS = 60  # The current state's recent path in the 3D view [steps].
CLOUD_RADIUS_FRACTION = 0.004  # Of the projection's extent.
CURRENT_RADIUS_FRACTION = 0.02
TRAIL_RADIUS_FRACTION = 0.003
AXIS_LENGTH_FRACTION = 0.25  # PC axis arrows, of the extent.
EYE_DISTANCE_FRACTION = 1.8  # Camera distance from the cloud centre, of the extent.
PREDICTED_RADIUS_M = 0.025  # Points of the map coloured by the predicted decision.
PLOT_RANGE = (-1.3, 2.4)  # y range of the decoding plots (+1 = L, -1 = R; legend on top).
PLOT_WINDOW_STEPS = (-1_500, 300)  # Steps around the time cursor shown in the plots.
ACTIVITY_COLORMAP = "viridis"  # The trail's colour: the unit's lowest state blue, highest yellow.
# The part of the colour map used: its darkest quarter does not read on the dark background.
ACTIVITY_COLOR_RANGE = (0.25, 1.0)
ACTIVITY_LINE_COLOR = (94, 201, 98)  # The unit's state over time: viridis' green.
ACTIVITY_RADIUS_M = 0.02  # Points of the trail coloured by the splitter cell's state.
SCALE_SWATCHES = 7  # Points of the colour scale drawn beside the maze.
SCALE_RADIUS_M = 0.07
SCALE_OFFSET_M = 0.35  # From the maze's right edge to the colour scale.
SCALE_ROOM_M = 0.9  # Room the scale and its labels take right of the maze in the view.
LOADING_LENGTH_FRACTION = 0.5  # A loading of 1 drawn this long, of the cloud's extent.
LOADING_RADIUS_FRACTION = 0.006  # The splitter cells' loading points, of the extent.
OWN_PATH_COLOR = (150, 150, 150)  # Where the passage went with its own reservoir state.
TRANSPLANT_COLOR = (255, 60, 200)  # The robot driven by the transplanted state.
MARKER_RADIUS_M = 0.09  # The moment of transplant and the decision on the map.
PATH_RADIUS_M = 0.02


def analysis_blueprint(
    maze_size: tuple[float, float],
    cloud: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    scene: bool = False,
    robot: str | None = None,
    memory: MemoryRecord | None = None,
) -> rrb.Blueprint:
    """The map, the PCA cloud and the predictions side by side (`analysis_view`); the
    rollout (with the 3D scene when `scene`, its camera following `robot` if named), the
    memory (`memory_view`, when `memory` is given) and the results in further tabs."""
    tabs = [
        analysis_view(maze_size, cloud, splitters=memory is not None and memory.unit is not None),
        rollout_views.rollout_view(
            "run", maze_size=maze_size, name="rollout", scene=scene, robot=robot
        ),
    ]
    if memory is not None:
        tabs.append(memory_view(maze_size, memory))
    return recording.blueprint(*tabs, rrb.TextDocumentView(name="results", origin="/results"))


def pca_view(
    cloud: tuple[np.ndarray, np.ndarray] | None = None,
    prefix: str = "",
    *,
    splitters: bool = False,
) -> rrb.View:
    """The 3D PCA cloud with the current state moving through it (entities of
    `log_analysis` under `prefix`), and with `splitters` the splitter cells' loadings.

    `cloud` (min corner, max corner) of the PCA projection places the 3D camera so that the
    whole cloud is in view (the viewer's default is too close).
    """
    loadings = "; arrows: splitter cells' loadings" if splitters else ""
    return rrb.Spatial3DView(
        name=f"reservoir PCA, PC1-PC3 (white: now{loadings})",
        origin=_under(prefix, "reservoir"),
        eye_controls=_eye(cloud) if cloud is not None else None,
    )


def decoding_view(source: str, prefix: str = "") -> rrb.View:
    """The next decision decoded from `source` ("states" or "sensors") against the truth,
    around the time cursor."""
    window = rrb.VisibleTimeRange(
        recording.TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[0]),
        end=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[1]),
    )
    origin = _under(prefix, "decoding")
    return rrb.TimeSeriesView(
        name=f"next decision from the {source} (+1 L, -1 R)",
        origin=origin,
        contents=[f"{origin}/truth", *(f"{origin}/{n}_{source}" for n in CLASSIFIERS)],
        axis_y=rrb.ScalarAxis(range=PLOT_RANGE),
        plot_legend=rrb.PlotLegend(corner="LeftTop"),
        time_ranges=window,
    )


def _under(prefix: str, path: str) -> str:
    return "/" + "/".join(p for p in (prefix.strip("/"), path) if p)


def analysis_view(
    maze_size: tuple[float, float],
    cloud: tuple[np.ndarray, np.ndarray] | None = None,
    prefix: str = "",
    *,
    splitters: bool = False,
) -> rrb.Container:
    """The map coloured by the SVM's predictions, the PCA cloud (with the splitter cells'
    loadings when `splitters`) and the decoding plots."""
    return rrb.Horizontal(
        recording.map_view(
            _under(prefix, "run"),
            maze_size=maze_size,
            name=f"map: SVM on states, last {TIME_RESOLVED_STEPS:,} steps",
        ),
        pca_view(cloud, prefix, splitters=splitters),
        rrb.Vertical(decoding_view("states", prefix), decoding_view("sensors", prefix)),
        column_shares=[2, 3, 3],
        name="analysis",
    )


def _eye(cloud: tuple[np.ndarray, np.ndarray]) -> rrb.EyeControls3D:
    """An orbital camera looking at the cloud's centre from a corner above it."""
    low, high = (np.asarray(c, dtype=np.float64) for c in cloud)
    centre = 0.5 * (low + high)
    extent = float(np.max(high - low)) or 1.0
    direction = np.array([1.0, -1.0, 0.8]) / np.linalg.norm([1.0, -1.0, 0.8])
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=centre + EYE_DISTANCE_FRACTION * extent * direction,
        look_target=centre,
        eye_up=[0.0, 0.0, 1.0],
    )


def write_recording(
    path: str | os.PathLike | None,
    found: Analysis,
    *,
    live: Live | None = None,
    memory: MemoryRecord | None = None,
) -> None:
    """A Rerun recording of the analysis (blueprint: `analysis_blueprint`; entities: see
    `log_analysis`), with its `memory` when measured, to `path` and the live sinks of
    `live` (`recording.streams`)."""
    cloud = _cloud(found)
    scene = found.model is not None and found.trajectory.body_xpos is not None
    robot = rollout_views.robot_in(found.model) if found.model is not None else None
    with recording.recording_file(
        path,
        analysis_blueprint(found.layout.size, cloud, scene=scene, robot=robot, memory=memory),
        recording_name="reservoir analysis",
        live=live,
    ) as rec:
        log_analysis(rec, found, memory=memory)


def _cloud(found: Analysis) -> tuple[np.ndarray, np.ndarray]:
    projection = np.asarray(found.pca_result["projection"], dtype=np.float32)
    return projection.min(axis=0), projection.max(axis=0)


def log_analysis(
    rec: rr.RecordingStream,
    found: Analysis,
    prefix: str = "",
    *,
    memory: MemoryRecord | None = None,
) -> None:
    """Logs an analysis into `rec`, every entity under `prefix`.

    Entities: the rollout under `run` (`recording.log_rollout`); `reservoir/pca` (static
    cloud of PC1-PC3, coloured by next decision, grey where unknown), `reservoir/pca/current`
    (the current state on `step`) and `reservoir/pca/trail` (its last `TRAIL_STEPS` steps);
    `decoding/truth` and `decoding/<classifier>_<source>` (+1 = L, -1 = R on `step`);
    `run/maze/predicted` (static: the time-resolved window's positions coloured by the SVM's
    prediction from states); `results` (static markdown); with `memory`, the entities of
    `_log_loadings` and `_log_memory`. Per-step data goes in columns.
    """
    trajectory, results = found.trajectory, found.results
    report = markdown(results)
    run = _under(prefix, "run")[1:]
    recording.log_rollout(
        rec, found.layout, trajectory, prefix=run, description=report, model=found.model
    )
    _log_pca(rec, found, prefix)
    _log_decoding(rec, found, prefix)
    start, stop = found.resolved["svm_states"].window
    predicted = found.resolved["svm_states"].predictions[start:stop]
    rec.log(
        f"{run}/maze/predicted",
        rr.Points2D(
            trajectory.pose[start:stop, :2],
            colors=_colors(predicted),
            radii=PREDICTED_RADIUS_M,
            draw_order=10.0,
        ),
        static=True,
        strict=True,
    )
    rec.log(
        _under(prefix, "results")[1:],
        rr.TextDocument(report, media_type=rr.MediaType.MARKDOWN),
        static=True,
        strict=True,
    )
    if memory is not None:
        _log_loadings(rec, found, memory, prefix)
        _log_memory(rec, found, memory, prefix)


def _colors(letters: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours of decision letters ("" = unlabelled)."""
    table = {**recording.LOOP_COLORS, "": UNLABELLED_COLOR}
    return np.array([table[str(c)] for c in letters], np.uint8)


def _log_pca(rec: rr.RecordingStream, found: Analysis, prefix: str) -> None:
    """The PCA cloud, its axes, and the current state with its trail (see `log_analysis`)."""
    root = _under(prefix, "reservoir")[1:]
    steps = found.trajectory.steps
    projection = np.asarray(found.pca_result["projection"], dtype=np.float32)
    extent = float(np.ptp(projection, axis=0).max()) or 1.0
    time_column = [rr.TimeColumn(recording.TIMELINE, sequence=np.arange(steps))]
    rec.log(
        f"{root}/pca",
        rr.Points3D(
            projection,
            colors=_colors(found.labels.next_decision),
            radii=CLOUD_RADIUS_FRACTION * extent,
        ),
        static=True,
        strict=True,
    )
    rec.log(
        f"{root}/axes",
        rr.Arrows3D(
            origins=np.tile(projection.min(axis=0), (PROJECTION_DIMS, 1)),
            vectors=AXIS_LENGTH_FRACTION * extent * np.eye(PROJECTION_DIMS),
            labels=[f"PC{i + 1}" for i in range(PROJECTION_DIMS)],
            colors=[(220, 60, 60), (60, 200, 60), (80, 120, 255)],
        ),
        static=True,
        strict=True,
    )
    _log_columns(
        rec,
        f"{root}/pca/current",
        rr.Points3D.from_fields(radii=CURRENT_RADIUS_FRACTION * extent, colors=CURRENT_COLOR),
        time_column,
        rr.Points3D.columns(positions=projection),
    )
    back = np.clip(np.arange(steps)[:, None] + np.arange(1 - TRAIL_STEPS, 1), 0, None)
    _log_columns(
        rec,
        f"{root}/pca/trail",
        rr.LineStrips3D.from_fields(radii=TRAIL_RADIUS_FRACTION * extent, colors=CURRENT_COLOR),
        time_column,
        rr.LineStrips3D.columns(strips=projection[back]).partition(np.ones(steps, np.int64)),
    )


def _log_decoding(rec: rr.RecordingStream, found: Analysis, prefix: str) -> None:
    """The true next decision and every classifier's prediction (see `log_analysis`)."""
    root = _under(prefix, "decoding")[1:]
    labels = found.labels
    known = np.flatnonzero(labels.labelled)
    _log_columns(
        rec,
        f"{root}/truth",
        rr.SeriesLines(names="true next decision", colors=TRUTH_COLOR, widths=4.0),
        [rr.TimeColumn(recording.TIMELINE, sequence=known)],
        rr.Scalars.columns(scalars=[signed(c) for c in labels.next_decision[known]]),
    )
    styles = {
        "svm": lambda name: rr.SeriesPoints(
            names=name, colors=(220, 40, 40), markers="circle", marker_sizes=2.0
        ),
        "knn": lambda name: rr.SeriesLines(names=name, colors=(40, 170, 70), widths=1.5),
    }
    time_column = [rr.TimeColumn(recording.TIMELINE, sequence=np.arange(labels.steps))]
    for key, result in found.resolved.items():
        name = key.split("_")[0]
        _log_columns(
            rec,
            f"{root}/{key}",
            styles[name](name.upper()),
            time_column,
            rr.Scalars.columns(scalars=[signed(c) for c in result.predictions]),
        )


def _log_columns(
    rec: rr.RecordingStream,
    entity: str,
    style: rr.AsComponents,
    times: list[rr.TimeColumn],
    columns: Iterable[rr.ComponentColumn],
) -> None:
    """A static style for `entity`, then its per-step data in columns."""
    rec.log(entity, style, static=True, strict=True)
    rec.send_columns(entity, times, columns, strict=True)


def memory_view(
    maze_size: tuple[float, float], memory: MemoryRecord, prefix: str = ""
) -> rrb.Container:
    """The "memory" tab: the trail coloured by the strongest splitter cell's state (its
    colour scale beside the maze), the state transplant run on its own map, and the cell's
    activity over time with the description (entities of `_log_memory` under `prefix`).
    A part the memory lacks (no splitter cell, no transplant) is left out."""
    root = _under(prefix, "memory")
    panels: list[rrb.View | rrb.Container] = []
    if memory.unit is not None:
        panels.append(
            _memory_map(
                maze_size,
                prefix,
                f"unit {memory.unit}'s state on the trail (strongest splitter cell)",
                [f"{root}/trail/**", _under(prefix, "run/maze/robot")],
                room=SCALE_ROOM_M,
            )
        )
    shown = memory.transplant
    if shown is not None:
        panels.append(
            _memory_map(
                maze_size,
                prefix,
                f"state transplant at step {shown.step:,}: reservoir {shown.reservoir_next}, "
                f"body {shown.body_next}, took {shown.taken or '-'}",
                [f"{root}/transplant/maze/**"],
            )
        )
    texts: list[rrb.View] = []
    if memory.unit is not None:
        window = rrb.VisibleTimeRange(
            recording.TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[0]),
            end=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[1]),
        )
        texts.append(
            rrb.TimeSeriesView(
                name=f"unit {memory.unit}'s state; true next decision (+1 L, -1 R)",
                origin=root,
                contents=[
                    f"{root}/activity",
                    f"{root}/transplant/marker",
                    _under(prefix, "decoding/truth"),
                ],
                plot_legend=rrb.PlotLegend(corner="LeftTop"),
                time_ranges=window,
            )
        )
    texts.append(rrb.TextDocumentView(name="memory: what is shown", origin=f"{root}/description"))
    panels.append(rrb.Vertical(*texts, row_shares=[2, 3][: len(texts)]))
    return rrb.Horizontal(*panels, name="memory")  # Equal columns: two tall maps, texts.


def _memory_map(
    maze_size: tuple[float, float], prefix: str, name: str, contents: list[str], room: float = 0.0
) -> rrb.Spatial2DView:
    """A 2D map of the maze (the rollout's walls and zones) with `contents`, `room` [m] to
    spare right of the maze."""
    width, height = maze_size
    run = _under(prefix, "run")
    return rrb.Spatial2DView(
        name=name,
        origin=_under(prefix, ""),
        contents=[f"{run}/maze/walls", f"{run}/maze/zones/**", *contents],
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-MAP_MARGIN_M, width + MAP_MARGIN_M + room],
            y_range=[-height - MAP_MARGIN_M, MAP_MARGIN_M],  # flipped y, as `map_view`
        ),
    )


def _trajectory_color(kind: str) -> tuple[int, int, int]:
    """The splitter-cell figures' colour of a trajectory kind, lightened halfway to white
    so that it reads on the viewer's dark background."""
    rgb = np.asarray(to_rgb(TRAJECTORY_COLORS[kind]))
    return tuple(int(v) for v in np.round(255 * (0.5 + 0.5 * rgb)))


def _log_loadings(
    rec: rr.RecordingStream, found: Analysis, memory: MemoryRecord, prefix: str
) -> None:
    """The splitter cells in the PCA view, as loadings: `reservoir/splitter_cells` (static:
    one point per splitter cell at the cloud's centre plus its correlations with PC1-PC3,
    coloured by the trajectory it prefers, LR or RL, in the splitter figure's colours) and
    `reservoir/splitter_cells/strongest` (arrows from the centre to the `FIGURE_CELLS`
    strongest, labelled with their unit).

    A splitter cell is a unit, a direction in the state space, not a state: its loading
    shows at once whether the splitter cells are what tells the two sub-attractors apart
    (their loadings lie along the axis that separates the L-bound and R-bound states, LR-
    and RL-preferring cells at opposite ends) or load on other axes. Colouring the states
    by the cells' mean activity would mostly repeat the cloud's next-decision colours
    (LR- and RL-preferring cells cancel in the mean).
    """
    if memory.unit is None:
        return
    root = _under(prefix, "reservoir/splitter_cells")[1:]
    projection = np.asarray(found.pca_result["projection"], dtype=np.float32)
    low, high = projection.min(axis=0), projection.max(axis=0)
    extent = float(np.max(high - low)) or 1.0
    centre = 0.5 * (low + high)
    ends = centre + LOADING_LENGTH_FRACTION * extent * memory.loadings[:, :PROJECTION_DIMS]
    colors = np.array([_trajectory_color(str(k)) for k in memory.prefers], np.uint8)
    rec.log(
        root,
        rr.Points3D(ends, colors=colors, radii=LOADING_RADIUS_FRACTION * extent),
        static=True,
        strict=True,
    )
    top = slice(0, FIGURE_CELLS)
    rec.log(
        f"{root}/strongest",
        rr.Arrows3D(
            origins=np.tile(centre, (len(ends[top]), 1)),
            vectors=ends[top] - centre,
            colors=colors[top],
            labels=[
                f"unit {u} ({k})"
                for u, k in zip(memory.splitter_cells[top], memory.prefers[top], strict=True)
            ],
            show_labels=True,
        ),
        static=True,
        strict=True,
    )


def _log_memory(
    rec: rr.RecordingStream, found: Analysis, memory: MemoryRecord, prefix: str
) -> None:
    """The memory tab's entities (`memory_view`), under `memory`:

    - `trail` (static, y flipped as the rollout's map): the closed loop's positions coloured
      by the strongest splitter cell's state (`ACTIVITY_COLORMAP`, from its lowest to its
      highest over the run); `trail/scale`: the colour scale's swatches with their values;
    - `activity`: that state on `step`;
    - `transplant/maze` (y flipped): `own_path` (static: where the passage went with its
      own state, the recorded run), `path` (static: the transplanted run, in the colour
      of the loop it took), `moment` and `decision` (static markers, labelled),
      `robot` (the transplanted robot on `step`, from the moment of transplant on);
      `transplant/marker` (a point on the plot at that moment) and `transplant/events`
      (the transplant and the run's decision as text on `step`);
    - `description` (static markdown: what each panel shows, the colour scale in words).
    """
    root = _under(prefix, "memory")[1:]
    width = found.layout.size[0]
    if memory.unit is not None:
        _log_trail(rec, found, memory, root, width)
    if memory.transplant is not None:
        _log_transplant(rec, found, memory.transplant, root)
    rec.log(
        f"{root}/description",
        rr.TextDocument(memory_description(found, memory), media_type=rr.MediaType.MARKDOWN),
        static=True,
        strict=True,
    )


def _log_trail(
    rec: rr.RecordingStream, found: Analysis, memory: MemoryRecord, root: str, width: float
) -> None:
    """The trail coloured by the strongest splitter cell, its scale, and its activity."""
    activity = memory.activity
    low, high = float(activity.min()), float(activity.max())
    rec.log(f"{root}/trail", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True, strict=True)
    rec.log(
        f"{root}/trail/points",
        rr.Points2D(
            found.trajectory.pose[:, :2],
            colors=activity_colors(activity, low, high),
            radii=ACTIVITY_RADIUS_M,
            draw_order=5.0,
        ),
        static=True,
        strict=True,
    )
    values = np.linspace(low, high, SCALE_SWATCHES)
    height = found.layout.size[1]
    rec.log(
        f"{root}/trail/scale",
        rr.Points2D(
            np.column_stack(
                [
                    np.full(SCALE_SWATCHES, width + SCALE_OFFSET_M),
                    np.linspace(0.25 * height, 0.75 * height, SCALE_SWATCHES),
                ]
            ),
            colors=activity_colors(values, low, high),
            radii=SCALE_RADIUS_M,
            labels=[f"{v:+.2f}" for v in values],
            show_labels=True,
            draw_order=40.0,
        ),
        static=True,
        strict=True,
    )
    _log_columns(
        rec,
        f"{root}/activity",
        rr.SeriesLines(names=f"unit {memory.unit}", colors=ACTIVITY_LINE_COLOR, widths=2.0),
        [rr.TimeColumn(recording.TIMELINE, sequence=np.arange(activity.size))],
        rr.Scalars.columns(scalars=activity),
    )


def activity_colors(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """(N, 3) uint8: `values` from `low` to `high` on `ACTIVITY_COLORMAP`'s
    `ACTIVITY_COLOR_RANGE` (a constant unit gets the range's middle)."""
    start, stop = ACTIVITY_COLOR_RANGE
    span = high - low
    scaled = (np.asarray(values, dtype=np.float64) - low) / span if span > 0 else 0.5
    where = start + (stop - start) * np.clip(scaled, 0.0, 1.0)
    return np.round(255 * colormaps[ACTIVITY_COLORMAP](where)[..., :3]).astype(np.uint8)


def _log_transplant(
    rec: rr.RecordingStream, found: Analysis, shown: TransplantRun, root: str
) -> None:
    """The transplant run on its map, its moment and decision marked (see `_log_memory`)."""
    maze = f"{root}/transplant/maze"
    run = shown.trajectory
    steps = shown.step + np.arange(run.steps)
    own = found.trajectory.pose[shown.step : shown.step + run.steps, :2]
    rec.log(maze, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True, strict=True)
    rec.log(
        f"{maze}/own_path",
        rr.LineStrips2D(
            [own],
            colors=OWN_PATH_COLOR,
            radii=PATH_RADIUS_M,
            labels=f"own state: {shown.body_next}",
            draw_order=5.0,
        ),
        static=True,
        strict=True,
    )
    taken_color = recording.LOOP_COLORS.get(shown.taken, UNLABELLED_COLOR)
    rec.log(
        f"{maze}/path",
        rr.LineStrips2D([run.pose[:, :2]], colors=taken_color, radii=PATH_RADIUS_M, draw_order=6.0),
        static=True,
        strict=True,
    )
    rec.log(
        f"{maze}/moment",
        rr.Points2D(
            run.pose[:1, :2],
            colors=TRANSPLANT_COLOR,
            radii=MARKER_RADIUS_M,
            labels=f"transplant, step {shown.step:,}",
            show_labels=True,
            draw_order=35.0,
        ),
        static=True,
        strict=True,
    )
    decided = _decision_step(run)
    if decided is not None:
        rec.log(
            f"{maze}/decision",
            rr.Points2D(
                run.pose[decided : decided + 1, :2],
                colors=taken_color,
                radii=MARKER_RADIUS_M,
                labels=f"took {shown.taken}: {_follows(shown.taken, shown)}",
                show_labels=True,
                draw_order=35.0,
            ),
            static=True,
            strict=True,
        )
    time = [rr.TimeColumn(recording.TIMELINE, sequence=steps)]
    _log_columns(
        rec,
        f"{maze}/robot",
        rr.Points2D.from_fields(
            radii=recording.ROBOT_RADIUS_M, colors=TRANSPLANT_COLOR, draw_order=30.0
        ),
        time,
        rr.Points2D.columns(positions=run.pose[:, :2]),
    )
    _log_columns(
        rec,
        f"{root}/transplant/marker",
        rr.SeriesPoints(
            names="state transplant", colors=TRANSPLANT_COLOR, markers="diamond", marker_sizes=8.0
        ),
        [rr.TimeColumn(recording.TIMELINE, sequence=[shown.step])],
        rr.Scalars.columns(scalars=[0.0]),
    )
    texts = [
        f"transplant: state of step {shown.donor_step:,} ({shown.reservoir_next}) into a "
        f"body bound {shown.body_next}"
    ]
    at = [shown.step]
    if decided is not None:
        texts.append(f"transplanted: decision {shown.taken}, {_follows(shown.taken, shown)}")
        at.append(int(steps[decided]))
    rec.send_columns(
        f"{root}/transplant/events",
        indexes=[rr.TimeColumn(recording.TIMELINE, sequence=at)],
        columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)),
        strict=True,
    )


def _decision_step(run: Trajectory) -> int | None:
    """The step of a run's first decision, None without one."""
    return next((e.step for e in run.events if e.kind == DECISION), None)


def _follows(taken: str, shown: TransplantRun) -> str:
    """Whose loop a transplanted run's decision is: the reservoir's, the body's, neither."""
    if taken == shown.reservoir_next:
        return "follows the reservoir"
    if taken == shown.body_next:
        return "follows the body"
    return "follows neither"


def memory_description(found: Analysis, memory: MemoryRecord) -> str:
    """The memory tab's text: what each panel shows, the colour scale in words, the
    numbers behind them (from the results' `memory`)."""
    results = found.results.get("memory") or {}
    cells = results.get("cells", {})
    lines = ["# Where the memory lives\n"]
    if memory.unit is None:
        lines.append("No splitter cell was found: the trail and the loadings are not shown.\n")
    else:
        activity = memory.activity
        reference = results.get("reference") or {}
        test = (
            f" (ANCOVA of its mean stem activity on the trajectory, lateral position and "
            f"heading as covariates: F = {reference['ours_f']:.1f}, p = {reference['ours_p']:.2g}"
            f"; a splitter cell below p = {SPLITTER_P_MAX:g})"
            if reference.get("unit") == memory.unit
            else ""
        )
        lines += [
            f"## Unit {memory.unit}, the strongest splitter cell\n",
            f"Left map: the closed loop's trail, each step coloured by unit {memory.unit}'s "
            f"state{test}. Colour scale ({ACTIVITY_COLORMAP}, the swatches right of the "
            f"maze): blue is its lowest state over the run, {activity.min():+.2f}; "
            f"green the middle; yellow its highest, {activity.max():+.2f}. Its mean stem "
            f"activity is higher on {memory.prefers[0]} passes. The white dot is the robot "
            f"now; the plot shows the same state over time, beside the true next decision.\n",
            f"{memory.splitter_cells.size} of the {cells.get('units', '?')} units are splitter "
            f"cells. In the analysis tab's PCA view each is a point at the cloud's centre plus "
            f"its correlations with PC1-PC3 (its loadings), coloured by the trajectory it "
            f"prefers (LR purple, RL red, as in the splitter figure); arrows "
            f"point to the {min(FIGURE_CELLS, memory.splitter_cells.size)} strongest. Loadings "
            f"along the axis that parts the L-bound from the R-bound states say the splitter "
            f"cells are what separates the two sub-attractors.\n",
        ]
    shown = memory.transplant
    if shown is not None:
        transplant = results.get("transplant", {})
        lines += [
            "## A state transplant\n",
            f"Middle map: at step {shown.step:,} the robot enters the stem bound for "
            f"{shown.body_next} (its body's way, grey: where it went with its own state). "
            f"There its reservoir state is replaced by the one recorded at the entry of the "
            f"passage at step {shown.donor_step:,}, bound for {shown.reservoir_next} (magenta "
            f"dot: the moment of transplant; the magenta robot drives from it on the time "
            f"line). The reservoir points to {shown.reservoir_next}, the body to "
            f"{shown.body_next}; the run took {shown.taken or 'no decision'}: "
            f"{_follows(shown.taken, shown)} (its path in the colour of that loop).\n",
        ]
        if transplant.get("runs"):
            lines.append(
                f"Over all {transplant['runs']} transplant runs the next decision follows the "
                f"reservoir in {transplant['follows_reservoir']} and the body in "
                f"{transplant['follows_body']} (results tab).\n"
            )
    return "\n".join(lines)
