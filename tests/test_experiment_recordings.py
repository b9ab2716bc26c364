"""The layouts of the experiments' recordings (experiment 1, experiment 2, the study), built
from a description of the run alone: their tabs, and 3D views that follow the robot."""

import subprocess
import sys

import numpy as np
import rerun.blueprint as rrb
from conftest import SMALL_ESN_TOML
from rerun.chunk import RrdReader

from robotmaze.experiments import experiment1_recording, experiment2_recording, study_recording
from robotmaze.recording.rollout_views import chassis_path

ROBOT = "heavy"


def _tabs(blueprint) -> list[str]:
    return [tab.name for tab in blueprint.root_container.contents]


def _views(part):
    """Every view under a blueprint, container or view."""
    if isinstance(part, rrb.Blueprint):
        yield from _views(part.root_container)
    elif isinstance(part, rrb.Container):
        for child in part.contents:
            yield from _views(child)
    else:
        yield part


def _tracked(view) -> str | None:
    """The entity a 3D view's camera follows, or None."""
    eye = view.properties.get("EyeControls3D")
    for batch in eye.as_component_batches() if eye is not None else ():
        if "tracking_entity" in str(batch.component_descriptor()):
            return batch.as_arrow_array().to_pylist()[0]
    return None


def _follow_the_robot(blueprint, robot: str = ROBOT) -> None:
    scenes = [v for v in _views(blueprint) if isinstance(v, rrb.Spatial3DView)]
    assert scenes
    for view in scenes:
        if str(view.origin).endswith("/scene"):  # The PCA cloud is a 3D view too.
            prefix = str(view.origin).removesuffix("/scene")
            assert _tracked(view) == chassis_path(prefix, robot), view.name


def test_experiment1_tabs_name_the_seeds_and_its_scenes_follow_the_robot():
    blueprint = experiment1_recording.experiment1_blueprint(3, 7, robot=ROBOT)
    tabs = ["best run (seed 3)", "worst run (seed 7)", "open loop (best run)", "results"]
    assert _tabs(blueprint) == tabs
    _follow_the_robot(blueprint)
    without = experiment1_recording.experiment1_blueprint(3, 7)
    assert not any(_tracked(v) for v in _views(without) if isinstance(v, rrb.Spatial3DView))


def test_experiment2_shows_the_recorded_rollouts_in_the_requested_order():
    sequences = ["ABBA", "ABAB", "BBAA", "random"]
    rollouts = ["cued/BBAA", "cued/random", "cued/ABBA", "cued/ABAB"]
    blueprint = experiment2_recording.experiment2_blueprint(sequences, rollouts, robot=ROBOT)
    figure7, others, results = blueprint.root_container.contents
    assert figure7.name == experiment2_recording.FIGURE_7_TAB
    assert [v.name for v in figure7.contents] == ["cued/ABAB", "cued/random"]
    assert [v.name for v in others.contents] == ["cued/ABBA", "cued/BBAA"]  # Requested order.
    assert results.name == "results"  # No AABB tab: neither ESN drove it.
    _follow_the_robot(blueprint)
    with_control = experiment2_recording.experiment2_blueprint(
        ["AABB"], ["cued/AABB", "uncued/AABB"], robot=ROBOT
    )
    assert _tabs(with_control) == ["AABB: cued ESN vs uncued control", "results"]


def test_further_sequences_go_two_to_a_tab_so_that_their_titles_fit():
    sequences = ["ABBA", "BBAA", "AABAABBBABBAABAB"]
    rollouts = [f"cued/{n}" for n in sequences]
    blueprint = experiment2_recording.experiment2_blueprint(sequences, rollouts)
    first, second, _ = blueprint.root_container.contents
    assert [v.name for v in first.contents] == ["cued/ABBA", "cued/BBAA"]
    assert second.name == "cued ESN: other sequences (2)"
    assert [v.name for v in second.contents] == ["cued/AABAABBBABBAABAB"]
    study = study_recording.study_blueprint(
        (3.0, 5.0), (np.zeros(3), np.ones(3)), [*rollouts, "cued/ABAB", "uncued/random"]
    )
    more = [t for t in study.root_container.contents if t.name.startswith("experiment 2: more")]
    assert [len(t.contents) for t in more] == [2, 2, 1]


def test_the_report_s_wide_tables_become_lists_for_the_viewer():
    wide = "x" * study_recording.TABLE_MAX_CHARS
    text = (
        "# report\n\n| result | paper | ours |\n|---|---|---|\n"
        f"| decoding | SVM 1.0 \\| KNN 1.0 | {wide} |\n| PCA | two | `three` |\n\nAfter."
    )
    assert study_recording.viewer_markdown(text).split("\n") == [
        "# report",
        "",
        "- **decoding**",
        "  - paper: SVM 1.0 \\| KNN 1.0",
        f"  - ours: {wide}",
        "- **PCA**",
        "  - paper: two",
        "  - ours: `three`",
        "",
        "After.",
    ]
    narrow = "| a | b |\n|---|---|\n| 1 | 2 |"
    assert study_recording.viewer_markdown(narrow) == narrow


def test_the_study_scenes_follow_the_robot_and_the_pca_camera_frames_the_cloud():
    cloud = (np.array([-2.0, -1.0, -0.5]), np.array([2.0, 1.0, 0.5]))
    rollouts = ["cued/AABB", "cued/random", "uncued/AABB"]
    blueprint = study_recording.study_blueprint(
        (3.0, 5.0), cloud, rollouts, scene=True, robot=ROBOT
    )
    assert _tabs(blueprint) == [
        "experiment 1: memory without cues",
        "experiment 2: cues make it explicit",
        "report",
        "rollout",
    ]
    _follow_the_robot(blueprint)
    (pca,) = [v for v in _views(blueprint) if str(v.origin) == "/experiment1/reservoir"]
    eye = {str(b.component_descriptor()): b.as_arrow_array().to_pylist()
           for b in pca.properties["EyeControls3D"].as_component_batches()}  # fmt: skip
    (look,) = [v for k, v in eye.items() if "look_target" in k]
    np.testing.assert_allclose(look[0], [0.0, 0.0, 0.0])  # The cloud's centre.


def test_experiment1_logs_the_open_loop_beside_the_closed_loops(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_ESN_TOML)
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "experiment1", "--config", "small.toml",
         "--steps", "3000", "--runs", "1", "--closed-loop-steps", "200", "--workers", "1",
         "--analysis-steps", "0", "--out", "e1.json", "--rrd", "e1.rrd"],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    steps = {}
    for chunk in RrdReader(tmp_path / "e1.rrd").store().stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path in ("/open_loop/prediction", "/best/pose/x") and not chunk.is_static:
            found = batch.column("step").to_pylist()
            steps.setdefault(chunk.entity_path, []).extend(found)
    # Held-out steps 2500..2999 on the closed loops' timeline from 0: the cursor of a
    # closed loop of 200 steps falls inside the open loop.
    assert min(steps["/open_loop/prediction"]) == 0
    assert max(steps["/open_loop/prediction"]) == 3000 - 2500 - 1
    assert max(steps["/best/pose/x"]) <= max(steps["/open_loop/prediction"])


def test_a_run_description_names_its_failure_or_says_none():
    """Not "first failure step None": a run without a failure says so in words."""
    run = {"steps": 7000, "decisions": "RLRL", "collisions": 0, "first_failure_step": None}
    text = experiment1_recording._description("best", 3, run)
    assert "first failure: none." in text and "None" not in text
    failed = {**run, "first_failure_step": 4940, "first_failure_kind": "collision"}
    assert "first failure: collision at step 4,940." in experiment1_recording._description(
        "worst", 1, failed
    )
