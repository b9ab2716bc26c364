"""A rollout's events in Rerun: stem passes, decisions and collision onsets.

Each kind is sent in columns on the `step` timeline, as a text log entry that starts with its
step (`event_text`: the events table shows the text alone, as a step column would be cut
in a narrow panel, Rerun having no column width) and, for stem passes
and decisions, a marker on the plots (`events/stem_passes`, `events/decisions`); decisions are
also labelled on the map (`maze/decisions`), collision onsets logged as warnings
(`events/collisions`). `rollout_log.log_rollout` calls it after the time series.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from robotmaze.palette import LOOP_COLORS
from robotmaze.recording.rollout_views import TIMELINE
from robotmaze.recording.rollout_views import entity_path as _join
from robotmaze.recording.switches import switches
from robotmaze.world.itinerary import loop_sign
from robotmaze.world.trajectory import DECISION, STEM_PASS, Trajectory

STEM_PASS_COLOR = (120, 120, 120)
COLLISION_COLOR = (220, 0, 0)


def event_text(step: int, text: str) -> str:
    """The events table's line of an event at `step`: the step, then what happened."""
    return f"{step:,}: {text}"


def log_events(rec: rr.RecordingStream, trajectory: Trajectory, prefix: str) -> None:
    """Stem passes, decisions and collision onsets as text, plot markers and map labels."""
    stem = [e.step for e in trajectory.events if e.kind == STEM_PASS]
    if stem:
        rec.send_columns(
            _join(prefix, "events/stem_passes"),
            indexes=[rr.TimeColumn(TIMELINE, sequence=stem)],
            columns=[
                *rr.TextLog.columns(
                    text=[event_text(step, "stem pass") for step in stem],
                    level=["INFO"] * len(stem),
                ),
                *rr.Scalars.columns(scalars=np.zeros(len(stem))),
            ],
            strict=True,
        )
    decisions = [e for e in trajectory.events if e.kind == DECISION]
    if decisions:
        steps = [e.step for e in decisions]
        labels = [e.label for e in decisions]
        colors = np.array([LOOP_COLORS.get(label, STEM_PASS_COLOR) for label in labels], np.uint8)
        rec.send_columns(
            _join(prefix, "events/decisions"),
            indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
            columns=[
                *rr.TextLog.columns(
                    text=[event_text(e.step, f"decision {e.label}") for e in decisions],
                    level=["INFO"] * len(labels),
                    color=colors,
                ),
                *rr.Scalars.columns(scalars=[loop_sign(label) for label in labels]),
                *rr.SeriesPoints.columns(colors=colors),
            ],
            strict=True,
        )
        # On the map each row holds every decision so far (the count is small, so the
        # quadratic size does not matter), so that all labels stay visible.
        upto = np.concatenate([np.arange(k + 1) for k in range(len(decisions))])
        rec.send_columns(
            _join(prefix, "maze/decisions"),
            indexes=[rr.TimeColumn(TIMELINE, sequence=steps)],
            columns=rr.Points2D.columns(
                positions=trajectory.pose[np.array(steps)[upto], :2],
                labels=[labels[i] for i in upto],
                colors=colors[upto],
            ).partition(np.arange(1, len(decisions) + 1)),
            strict=True,
        )
    changes, on = switches(trajectory.collisions)
    onsets = changes[on > 0]
    if onsets.size:
        rec.send_columns(
            _join(prefix, "events/collisions"),
            indexes=[rr.TimeColumn(TIMELINE, sequence=onsets)],
            columns=rr.TextLog.columns(
                text=[event_text(int(step), "collision") for step in onsets],
                level=["WARN"] * onsets.size,
                color=np.tile(np.uint8(COLLISION_COLOR), (onsets.size, 1)),
            ),
            strict=True,
        )
