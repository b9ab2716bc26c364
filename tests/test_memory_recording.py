"""The memory in the analysis recording: the trail coloured by the strongest splitter cell,
the splitter cells' loadings in the PCA view, one state transplant with its moment marked;
and nothing of it without the memory. Read back from the .rrd file.

One real tutor run (3,000 steps, alternating; a few seconds) with synthetic reservoir
states: unit 0 a planted splitter cell (higher on LR crossings), unit 1 tracking the
lateral position, the rest noise. The tutor's own run stands in for the transplanted run,
so no ESN is trained.
"""

from __future__ import annotations

import numpy as np
import pytest
import rerun.chunk as rrc

import robotmaze
from robotmaze.analysis import memory, splitter_cells, transplants
from robotmaze.analysis.body_signal import body_decoding
from robotmaze.analysis.decoding import decode_sources
from robotmaze.analysis.labels import step_labels
from robotmaze.analysis.pca import pca, stem_path
from robotmaze.analysis.report import Analysis
from robotmaze.control import rollout
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.learning import dataset
from robotmaze.recording import analysis_log
from robotmaze.world.maze import arena_layout

STEPS = 3_000  # About 7 stem crossings of the tutor, both kinds.
UNITS = 8
MEMORY_ENTITIES = {
    "/reservoir/splitter_cells",
    "/reservoir/splitter_cells/strongest",
    "/memory/trail/points",
    "/memory/trail/scale",
    "/memory/activity",
    "/memory/transplant/maze/own_path",
    "/memory/transplant/maze/path",
    "/memory/transplant/maze/moment",
    "/memory/transplant/maze/robot",
    "/memory/transplant/marker",
    "/memory/transplant/events",
    "/memory/description",
}


@pytest.fixture(scope="module")
def analysed():
    """(Analysis, states, MemoryRecord) of a tutor run with a planted splitter cell."""
    _, trajectory = dataset.generate(steps=STEPS, seed=0, progress=False)
    layout = arena_layout()
    labels = step_labels(trajectory, layout)
    rng = np.random.default_rng(0)
    lr = np.char.add(labels.loop, labels.next_decision) == "LR"
    states = 0.01 * rng.standard_normal((STEPS, UNITS))
    states[:, 0] += 0.3 * lr
    states[:, 1] = 4.0 * trajectory.pose[:, 1] + 1e-3 * rng.standard_normal(STEPS)
    pca_result = pca(states, labels)
    decoding, resolved = decode_sources({"states": states, "sensors": trajectory.ranges}, labels)
    decoding["stem_path"] = stem_path(trajectory, labels)
    cells = splitter_cells.classify(states, trajectory, labels)
    cells.pop("_ancova")
    fractions = [k for k in cells if k.endswith("_fraction")]
    found = {k: cells.pop(k) for k in fractions}  # As `memory.measure` lays them out.
    crossings = splitter_cells.stem_crossings(trajectory, labels)
    passages = transplants.passages(states, trajectory, crossings)
    found |= {
        "cells": cells,
        "reference": None,
        "lesion": [],
        "transplant": transplants.transplant(passages, 1, lambda state, pose: "L"),
        "body": body_decoding(states, trajectory, labels),
    }
    results = {
        "steps": STEPS,
        "closed_loop": {"decisions": trajectory.decisions()},
        "pca": {k: pca_result[k] for k in ("explained_variance", "separability")},
        "decoding": decoding,
        "memory": found,
    }
    analysis = Analysis(results, trajectory, labels, pca_result, resolved, layout)
    logs = [trajectory] * len(transplants.RUN_ORDER)  # The tutor's run as every run's log.
    record = memory.record(
        states, pca_result["projection"], trajectory, labels, found, logs, transplant_runs=1
    )
    return analysis, states, record


def _rows(path, entity: str, component: str) -> list:
    """Every row of one component of `entity` in the recording at `path`, in step order."""
    rows = []
    for chunk in rrc.RrdReader(path).stream().filter(content=entity).to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        names = [f.name for f in batch.schema]
        column = next((n for n in names if n.endswith(f":{component}")), None)
        if column is None:  # A chunk of the entity's other components (its style).
            continue
        steps = batch.column("step").to_pylist() if "step" in names else [-1] * len(batch)
        rows += zip(steps, batch.column(column).to_pylist(), strict=True)
    return [value for _, value in sorted(rows, key=lambda row: row[0])]


def test_the_record_holds_the_planted_splitter_cell(analysed):
    analysis, states, record = analysed
    assert record.unit == 0 and record.splitter_cells.tolist() == [0]
    assert np.array_equal(record.activity, states[:, 0])
    assert record.prefers.tolist() == ["LR"]
    assert record.loadings.shape == (1, 3) and np.all(np.abs(record.loadings) <= 1.0)
    # The planted cell is what separates the states: it loads on PC1 above all.
    assert abs(record.loadings[0, 0]) > 0.5
    shown = record.transplant
    passages = transplants.passages(
        states, analysis.trajectory, splitter_cells.stem_crossings(analysis.trajectory,
                                                                   analysis.labels)
    )  # fmt: skip
    recipient, donor = transplants.pairs(passages, 1)[0]
    assert (shown.step, shown.donor_step) == (recipient.step, donor.step)
    assert (shown.body_next, shown.reservoir_next) == (recipient.next, donor.next)
    assert shown.taken == analysis.trajectory.decisions()[0]


def test_correlations_are_pearsons_and_zero_for_a_constant():
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal((50, 2)), rng.standard_normal((50, 3))
    a[:, 1] = 2.0
    found = memory.correlations(a, b)
    assert found.shape == (2, 3)
    assert found[0] == pytest.approx([np.corrcoef(a[:, 0], b[:, k])[0, 1] for k in range(3)])
    assert np.all(found[1] == 0.0)


def test_the_first_state_run_is_the_log_of_the_state_transplant():
    """`transplant` calls `decide` in `RUN_ORDER`: the "state" run is the donor's reservoir
    on the recipient's body."""
    found = [
        transplants.Passage(np.full(2, float(i)), np.array([i, 0.0, 0.0]), "LR"[i % 2], 10 * i)
        for i in range(3)
    ]
    calls = []

    def decide(state, pose):
        calls.append((state[0], pose[0]))
        return "L"

    transplants.transplant(found, 1, decide)
    assert len(calls) == len(transplants.RUN_ORDER)
    recipient, donor = transplants.pairs(found, 1)[0]
    assert calls[transplants.RUN_ORDER.index("state")] == (donor.state[0], recipient.pose[0])
    env = robotmaze.load(seed=0)
    runs = [rollout.run(env, BraitenbergTutor.for_env(env, seed=0), 5, progress=False)]
    assert transplants.first_state_run(found, 1, runs) is None  # Too few logs: none shown.
    assert transplants.first_state_run(found, 0, runs * 4) is None  # No pair run.


def test_the_recording_shows_the_memory(analysed, tmp_path):
    analysis, states, record = analysed
    path = tmp_path / "analysis.rrd"
    analysis_log.write_recording(path, analysis, memory=record)
    reader = rrc.RrdReader(path)
    entities = {str(p) for p in reader.store().schema().entity_paths()}
    assert entities >= MEMORY_ENTITIES
    assert "/reservoir/pca" in entities and "/run/maze/robot" in entities  # Kept.
    # The unit's activity on `step`, as many rows as the run.
    activity = np.array(_rows(path, "/memory/activity", "scalars"))
    assert np.array_equal(activity[:, 0], states[:, 0])
    # The trail's colour follows the activity: its highest step is the scale's top colour.
    colors = np.array(_rows(path, "/memory/trail/points", "colors")[0])
    scale = np.array(_rows(path, "/memory/trail/scale", "colors")[0])
    assert colors.shape == (STEPS,) and scale.shape == (analysis_log.SCALE_SWATCHES,)
    assert colors[np.argmax(states[:, 0])] == scale[-1]
    assert colors[np.argmin(states[:, 0])] == scale[0]
    labels = _rows(path, "/memory/trail/scale", "labels")[0]
    assert labels[0] == f"{states[:, 0].min():+.2f}" and labels[-1] == f"{states[:, 0].max():+.2f}"
    # The moment of transplant: a marker at the recipient's entry, on the plot and the map.
    shown = record.transplant
    marker = rrc.RrdReader(path).stream().filter(content="/memory/transplant/marker")
    steps = [
        s for c in marker.to_chunks() if not c.is_static
        for s in c.to_record_batch().column("step").to_pylist()
    ]  # fmt: skip
    assert steps == [shown.step]
    moment = _rows(path, "/memory/transplant/maze/moment", "positions")[0]
    assert np.allclose(moment, shown.trajectory.pose[:1, :2])  # float32 in the file
    assert len(_rows(path, "/memory/transplant/maze/robot", "positions")) == shown.trajectory.steps
    events = _rows(path, "/memory/transplant/events", "text")
    assert f"step {shown.donor_step:,}" in events[0][0] and shown.taken in events[1][0]
    # The loadings: one point per splitter cell, an arrow for each of the strongest.
    assert len(_rows(path, "/reservoir/splitter_cells", "positions")[0]) == 1
    text = _rows(path, "/memory/description", "text")[0][0]
    assert f"Unit {record.unit}" in text and "lowest state" in text
    tabs = analysis_log.analysis_blueprint(analysis.layout.size, memory=record).root_container
    assert [str(tab.name) for tab in tabs.contents] == ["analysis", "rollout", "memory", "results"]
    memory_tab = tabs.contents[2]
    maps = [str(view.name) for view in memory_tab.contents[:2]]
    assert maps == [
        f"unit {record.unit}'s state on the trail (strongest splitter cell)",
        f"state transplant at step {shown.step:,}: reservoir {shown.reservoir_next}, body "
        f"{shown.body_next}, took {shown.taken}",
    ]


def test_without_the_memory_the_recording_is_as_before(analysed, tmp_path):
    analysis, _, _ = analysed
    path = tmp_path / "analysis.rrd"
    analysis_log.write_recording(path, analysis)
    entities = {str(p) for p in rrc.RrdReader(path).store().schema().entity_paths()}
    assert not entities & MEMORY_ENTITIES
    assert not any(e.startswith("/memory") for e in entities)
    assert "/reservoir/pca" in entities and "/results" in entities
    tabs = analysis_log.analysis_blueprint(analysis.layout.size).root_container
    assert [str(tab.name) for tab in tabs.contents] == ["analysis", "rollout", "results"]
