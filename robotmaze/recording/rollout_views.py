"""The Rerun layouts of rollout recordings: the 2D map, the 3D scene beside it, the plots.

The entity paths they show are those `rollout_log` writes (see its docstring); every view
takes the rollout's `prefix`, so several rollouts of one recording get a layout each.

Each layout is made to be read in a 1600 x 1000 window: short view titles, the sensors'
plot tall enough for its legend of 8 beside the lines, the events table with only the
text (which starts with the step), and, when the robot's name is given, a 3D camera that follows the
robot's chassis close enough to see its wheels and rays.
"""

from __future__ import annotations

import mujoco
import rerun as rr
import rerun.blueprint as rrb
import rerun.blueprint.encodings as rrbe

from robotmaze.recording import scene3d
from robotmaze.world.maze import MAP_MARGIN_M

TIMELINE = "step"
SCENE = "scene"  # entity path (below the prefix) of the 3D scene
CHASSIS = "chassis"  # The robot's top-level body (the robot contract).
# The chassis geom the 3D camera follows (every robot in models/robots has it): the viewer
# follows an entity that draws something, not a body's bare transform.
CHASSIS_GEOM = "chassis_visual"
# The following 3D camera's offset from the robot [m]: steep enough (70 degrees down) that
# the maze's walls never hide the robot, close enough that it fills part of the view.
FOLLOW_EYE_OFFSET_M = (0.0, -0.7, 1.9)
SENSOR_RANGE = (0.0, 1.05)  # y range of the sensors' plot (1 = nothing in range).
# The sequence views' plots keep their lines in the lower part and the legend (in the upper
# left corner) above them, so that it never covers where the lines start: the decisions,
# cues and request (+1 L, -1 R) under a legend of four lines; x and y [m], up to the maze's
# height, under a legend of two.
DECISION_PLOT_RANGE = (-1.2, 5.0)
POSITION_PLOT_HEADROOM = 1.5  # The x-and-y plot's top, as a multiple of the maze's height.
POSITION_PLOT_FLOOR_M = -0.2
# The shipped arena's (width, height) [m] (its compiled `MazeLayout.size`; a test checks):
# the views' default, for callers without a compiled maze at hand.
MAZE_SIZE_M = (3.0, 5.0)


def entity_path(prefix: str, path: str) -> str:
    """Entity path `path` placed under `prefix` (no leading slash); `path` may be empty."""
    return "/".join(part for part in (prefix.strip("/"), path) if part)


def view_path(prefix: str, path: str) -> str:
    """Absolute entity path (or query) for the blueprint."""
    return "/" + entity_path(prefix, path)


def series_view(
    prefix: str,
    name: str,
    *paths: str,
    y_range: tuple[float, float] | None = None,
    legend: str | None = None,
) -> rrb.TimeSeriesView:
    """A time-series view of the rollout under `prefix` showing the entities `paths`, on the
    y range `y_range` and with the legend in the corner `legend` (Rerun's defaults if None)."""
    return rrb.TimeSeriesView(
        name=name,
        origin=view_path(prefix, ""),
        contents=[view_path(prefix, p) for p in paths],
        axis_y=None if y_range is None else rrb.ScalarAxis(range=y_range),
        plot_legend=None if legend is None else rrb.PlotLegend(corner=legend),
    )


def events_view(prefix: str = "") -> rrb.TextLogView:
    """The rollout's events (stem passes, decisions, collisions) as a table of one column,
    the text, which starts with the step (`rollout_events.event_text`): Rerun sizes a table's
    columns itself, and a step column beside the text is cut to "#1..." in a narrow panel."""
    return rrb.TextLogView(
        name="events",
        origin=view_path(prefix, "events"),
        columns=rrb.TextLogColumns(
            timeline_columns=[rrbe.TimelineColumn(TIMELINE, visible=False)],
            text_log_columns=["body"],
        ),
    )


def sensors_view(prefix: str = "") -> rrb.TimeSeriesView:
    """The 8 rangefinders over time, on a fixed [0, 1] scale, the legend in the lower left
    corner (the readings sit mostly at the top, where nothing is in range)."""
    return rrb.TimeSeriesView(
        name="sensors (1 = nothing in range)",
        origin=view_path(prefix, "sensors"),
        axis_y=rrb.ScalarAxis(range=SENSOR_RANGE),
        plot_legend=rrb.PlotLegend(corner="LeftBottom"),
    )


def rollout_view(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    name: str | None = None,
    scene: bool = False,
    robot: str | None = None,
) -> rrb.Container:
    """The layout of one rollout: the map (`map_view`, with the 3D scene beside it when
    `scene`, following `robot` if named: see `scene_view`) on the left, the time series
    on the right."""
    maze = maps(prefix, maze_size=maze_size, scene=scene, robot=robot)
    plots = rrb.Vertical(
        sensors_view(prefix),
        rrb.TimeSeriesView(
            name="wheel commands [rad/s]", origin=view_path(prefix, "commands/wheels")
        ),
        series_view(prefix, "heading [rad]", "commands/heading", "pose/heading"),
        series_view(prefix, "cues, events, series", "cues", "series/**", "events/**"),
        row_shares=[3, 2, 2, 2],
    )
    texts = rrb.Horizontal(
        rrb.TextDocumentView(name="description", origin=view_path(prefix, "description")),
        events_view(prefix),
        column_shares=[3, 2],
    )
    return rrb.Horizontal(
        rrb.Vertical(maze, texts, row_shares=[4, 1]),
        plots,
        column_shares=[3, 2],
        name=name or prefix or "rollout",
    )


def map_view(
    prefix: str = "", *, maze_size: tuple[float, float] = MAZE_SIZE_M, name: str = "maze"
) -> rrb.Spatial2DView:
    """The 2D map of one rollout: walls, zones, cue band, trail, robot and rays.

    `maze_size` (width, height) [m] sets the initial view bounds. The view's origin is the
    prefix root so that the y-flip logged at `maze` applies (the 2D view draws +y down).
    """
    width, height = maze_size
    return rrb.Spatial2DView(
        name=name,
        origin=view_path(prefix, ""),
        contents=view_path(prefix, "maze/**"),
        visual_bounds=rrb.VisualBounds2D(
            x_range=[-MAP_MARGIN_M, width + MAP_MARGIN_M],
            y_range=[-height - MAP_MARGIN_M, MAP_MARGIN_M],  # flipped y
        ),
    )


def robot_in(model: mujoco.MjModel) -> str | None:
    """The name of the robot attached in `model` (the namespace of its `chassis` body, as
    `world.task.compose` attaches it), or None if it has none."""
    for body in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
        namespace, _, last = name.rpartition("/")
        if last == CHASSIS and namespace:
            return namespace
    return None


def chassis_path(prefix: str, robot: str, geom: str = CHASSIS_GEOM) -> str:
    """The entity path of the chassis geom `geom` of robot `robot` (its name, the MJCF
    namespace it is attached under) in the 3D scene of the rollout under `prefix` (as
    `scene3d` logs it: `bodies/<robot>\\/chassis/<geom>`)."""
    body = rr.escape_entity_path_part(f"{robot}/{CHASSIS}")
    return view_path(prefix, f"{SCENE}/bodies/{body}/{rr.escape_entity_path_part(geom)}")


def scene_view(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    name: str = "3D",
    robot: str | None = None,
) -> rrb.Spatial3DView:
    """The 3D scene of the rollout under `prefix`: with `robot` (its name; its chassis must
    have the geom `CHASSIS_GEOM`) an orbital camera that follows the chassis from
    `FOLLOW_EYE_OFFSET_M` behind and above, so the robot fills a good part of the view
    wherever it drives; without, `scene3d.scene_view`'s view of the whole maze."""
    root = view_path(prefix, SCENE)
    if robot is None:
        return scene3d.scene_view(root, maze_size=maze_size, name=name)
    # A tracking eye keeps its offset from the look target, which moves with the robot.
    width, height = maze_size
    look = (width / 2, height / 2, 0.0)
    return rrb.Spatial3DView(
        name=name,
        origin=root,
        contents="$origin/**",
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=[a + b for a, b in zip(look, FOLLOW_EYE_OFFSET_M, strict=True)],
            look_target=list(look),
            eye_up=[0.0, 0.0, 1.0],
            tracking_entity=chassis_path(prefix, robot),
        ),
    )


def maps(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    name: str = "maze",
    scene: bool = False,
    robot: str | None = None,
) -> rrb.View | rrb.Container:
    """The 2D map, and with `scene` the 3D scene (`scene_view`, following `robot` if named)
    beside it."""
    flat = map_view(prefix, maze_size=maze_size, name=name)
    if not scene:
        return flat
    return rrb.Horizontal(
        flat, scene_view(prefix, maze_size=maze_size, name=f"3D {name}", robot=robot)
    )


def sequence_view(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    name: str | None = None,
    scene: bool = False,
    robot: str | None = None,
) -> rrb.Container:
    """One rollout against a requested sequence: the map (cue band lit while a cue is on;
    the 3D scene beside it when `scene`, following `robot` if named), x and y over time
    (the paper's figure 7), and the requested letter against the decisions taken (+1 L,
    -1 R) with the cues."""
    positions = series_view(
        prefix,
        "x and y [m]",
        "pose/x",
        "pose/y",
        y_range=(POSITION_PLOT_FLOOR_M, POSITION_PLOT_HEADROOM * maze_size[1]),
        legend="LeftTop",
    )
    decisions = series_view(
        prefix,
        "requested vs taken (+1 L, -1 R)",
        "series/requested",
        "events/decisions",
        "cues",
        y_range=DECISION_PLOT_RANGE,
        legend="LeftTop",
    )
    return rrb.Vertical(
        maps(prefix, maze_size=maze_size, name=name or prefix or "maze", scene=scene, robot=robot),
        positions,
        decisions,
        row_shares=[5, 2, 2],
        name=name or prefix or "rollout",
    )


def blueprint(*views: rrb.Container | rrb.View) -> rrb.Blueprint:
    """A blueprint with `views` as tabs (one view: no tabs), panels folded away."""
    root = views[0] if len(views) == 1 else rrb.Tabs(*views)
    return rrb.Blueprint(
        root,
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def rollout_blueprint(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = MAZE_SIZE_M,
    scene: bool = False,
    robot: str | None = None,
) -> rrb.Blueprint:
    """The default blueprint of a one-rollout recording (see `rollout_view`)."""
    return blueprint(rollout_view(prefix, maze_size=maze_size, scene=scene, robot=robot))
