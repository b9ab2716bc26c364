"""The Rerun layouts of rollout recordings: the 2D map, the 3D scene beside it, the plots.

The entity paths they show are those `rollout_log` writes (see its docstring); every view
takes the rollout's `prefix`, so several rollouts of one recording get a layout each.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from robotmaze.palette import MAP_MARGIN_M
from robotmaze.recording import scene3d

TIMELINE = "step"
SCENE = "scene"  # entity path (below the prefix) of the 3D scene


def entity_path(prefix: str, path: str) -> str:
    """Entity path `path` placed under `prefix` (no leading slash); `path` may be empty."""
    return "/".join(part for part in (prefix.strip("/"), path) if part)


def view_path(prefix: str, path: str) -> str:
    """Absolute entity path (or query) for the blueprint."""
    return "/" + entity_path(prefix, path)


def series_view(prefix: str, name: str, *paths: str) -> rrb.TimeSeriesView:
    """A time-series view of the rollout under `prefix` showing the entities `paths`."""
    return rrb.TimeSeriesView(
        name=name, origin=view_path(prefix, ""), contents=[view_path(prefix, p) for p in paths]
    )


def rollout_view(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = (3.0, 5.0),
    name: str | None = None,
    scene: bool = False,
) -> rrb.Container:
    """The layout of one rollout: the map (`map_view`, with the 3D scene beside it when
    `scene`) on the left, the time series on the right."""
    maze = maps(prefix, maze_size=maze_size, scene=scene)
    plots = rrb.Vertical(
        rrb.TimeSeriesView(name="sensors", origin=view_path(prefix, "sensors")),
        rrb.TimeSeriesView(
            name="wheel commands [rad/s]", origin=view_path(prefix, "commands/wheels")
        ),
        series_view(prefix, "heading [rad]", "commands/heading", "pose/heading"),
        series_view(prefix, "cues, events, series", "cues", "series/**", "events/**"),
    )
    texts = rrb.Horizontal(
        rrb.TextDocumentView(name="description", origin=view_path(prefix, "description")),
        rrb.TextLogView(name="events", origin=view_path(prefix, "events")),
    )
    return rrb.Horizontal(
        rrb.Vertical(maze, texts, row_shares=[4, 1]),
        plots,
        column_shares=[3, 2],
        name=name or prefix or "rollout",
    )


def map_view(
    prefix: str = "", *, maze_size: tuple[float, float] = (3.0, 5.0), name: str = "maze"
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


def maps(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = (3.0, 5.0),
    name: str = "maze",
    scene: bool = False,
) -> rrb.View | rrb.Container:
    """The 2D map, and with `scene` the 3D scene (`scene3d.scene_view`) beside it."""
    flat = map_view(prefix, maze_size=maze_size, name=name)
    if not scene:
        return flat
    return rrb.Horizontal(
        flat, scene3d.scene_view(view_path(prefix, SCENE), maze_size=maze_size, name=f"3D {name}")
    )


def sequence_view(
    prefix: str = "",
    *,
    maze_size: tuple[float, float] = (3.0, 5.0),
    name: str | None = None,
    scene: bool = False,
) -> rrb.Container:
    """One rollout against a requested sequence: the map (cue band lit while a cue is on;
    the 3D scene beside it when `scene`), x and y over time (the paper's figure 7), and the
    requested letter against the decisions taken (+1 L, -1 R) with the cues."""
    return rrb.Vertical(
        maps(prefix, maze_size=maze_size, name=f"maze: {name or prefix}", scene=scene),
        series_view(prefix, "x and y [m]", "pose/x", "pose/y"),
        series_view(
            prefix,
            "requested (+1 L, -1 R), decisions, cues",
            "series/requested",
            "events/decisions",
            "cues",
        ),
        row_shares=[3, 1, 1],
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
    prefix: str = "", *, maze_size: tuple[float, float] = (3.0, 5.0), scene: bool = False
) -> rrb.Blueprint:
    """The default blueprint of a one-rollout recording (see `rollout_view`)."""
    return blueprint(rollout_view(prefix, maze_size=maze_size, scene=scene))
