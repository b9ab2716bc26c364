"""Robustness at a tiny size: what the table computes, checked against values that are known.

- check-robot on every shipped robot;
- the conditions, in order, from robots, perturbations and a sweep;
- the counts of a condition from given closed-loop summaries (no simulation);
- a real tiny run on the reference body, where the transfer and the retrained ESN are the
  same network (same data, same seed), so both must drive the same way, and the tutor
  alternates without a collision;
- the command end to end (`scripts/robustness.py`), every condition written.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SMALL_CUED_ESN_TOML, SMALL_ESN_TOML
from rerun.chunk import RrdReader

from robotmaze.errors import UsageError
from robotmaze.experiments import inputs, robustness, robustness_report
from robotmaze.experiments.robustness import Condition, ConditionResult, CuedResult
from robotmaze.reservoir.config import load_config
from robotmaze.world import robot

ROOT = Path(__file__).resolve().parent.parent
TUTOR_STEPS = 1_200  # About three decisions: enough for an alternation to be scored.


@pytest.mark.parametrize("name", sorted(robot.shipped_robots()))
def test_check_robot_on_every_shipped_robot(name):
    result = subprocess.run(
        [sys.executable, "-m", "robotmaze", "check-robot", name, "--json"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    params = robot.check_robot(name)
    assert found["wheel_radius_m"] == params.wheel_radius
    assert found["track_width_m"] == params.track_width
    assert len(found["sensor_angles_deg"]) == 8


def test_conditions_come_in_order_with_their_sweep_values():
    found = robustness.conditions(
        ["models/robots/compact.xml"], ["mass=1.5"], "sensor_noise=0,0.05"
    )
    assert found == [
        Condition(name="compact", robot="models/robots/compact.xml"),
        Condition(name="reference mass=1.5", perturb="mass=1.5"),
        Condition(name="sensor_noise=0", perturb="sensor_noise=0", sweep=("sensor_noise", 0.0)),
        Condition(
            name="sensor_noise=0.05", perturb="sensor_noise=0.05", sweep=("sensor_noise", 0.05)
        ),
    ]
    assert not any(c.is_reference for c in found)
    assert Condition(name="reference").is_reference
    assert robustness.conditions([], [], "") == []


def _summary(*, alternates=True, collisions=0, accuracy=None, off_course=0, decisions="RL"):
    return {
        "alternates": alternates,
        "collisions": collisions,
        "decisions": decisions,
        "decisions_taken": decisions,
        "sequence_accuracy": accuracy,
        "off_course": off_course,
        "follows": accuracy == 1.0 and collisions == 0 and off_course == 0,
    }


def _result(tutor_collisions: int) -> ConditionResult:
    cued = CuedResult(
        sequence="AABB",
        summaries={
            # Follows; a perfect accuracy with a collision does not; no decision counts 0.
            "transfer": [_summary(accuracy=1.0), _summary(accuracy=None, decisions="")],
            "retrain": [_summary(accuracy=1.0, collisions=2), _summary(accuracy=0.5)],
        },
    )
    return ConditionResult(
        condition=Condition(
            name="sensor_noise=0.1", perturb="sensor_noise=0.1", sweep=("sensor_noise", 0.1)
        ),
        tutor={"alternation_accuracy": 1.0, "collisions": tutor_collisions},
        tutor_data_collisions=3,
        nrmse_retrained=[0.01, 0.03],
        summaries={
            "transfer": [_summary(), _summary(alternates=False, collisions=5, decisions="RR")],
            "retrain": [_summary(), _summary()],
        },
        closed_loop_steps=TUTOR_STEPS,
        cued=cued,
        logs={},
        layout=None,  # Only recordings need it.
    )


def test_a_conditions_counts_come_from_its_summaries():
    found = _result(tutor_collisions=0).to_dict()
    assert found["condition"] == "sensor_noise=0.1" and found["robot"] == "reference"
    assert found["sweep"] == ("sensor_noise", 0.1)
    assert found["tutor_alternates"] is True and found["tutor_data_collisions"] == 3
    assert found["open_loop_nrmse_retrained"] == pytest.approx(0.02)
    assert (found["transfer_alternating_runs"], found["retrain_alternating_runs"]) == (1, 2)
    assert found["transfer_collisions"] == [0, 5] and found["retrain_collisions"] == [0, 0]
    assert found["transfer_decisions"] == ["RL", "RR"] and found["runs"] == 2
    cued = found["cued_sequence_accuracy"]
    assert cued["transfer"] == 0.5 and cued["retrain"] == 0.75
    assert cued["per_run"] == {"transfer": [1.0, None], "retrain": [1.0, 0.5]}
    assert cued["followed_runs"] == {"transfer": 1, "retrain": 0}
    assert cued["collisions"] == {"transfer": [0, 0], "retrain": [2, 0]}
    # A tutor that alternates but touches a wall does not pass.
    assert _result(tutor_collisions=1).to_dict()["tutor_alternates"] is False
    table = robustness_report.markdown({"conditions": [found]})
    assert (
        "| sensor_noise=0.1 | yes | 0.0200 | 1/2 | 2/2 | 5 / 0 | 0.50 / 0.75 (AABB) | 1/2 / 0/2 |"
        in table
    )


def test_the_random_bodies_row_sums_the_generated_bodies_with_intervals():
    """`--bodies N` adds the family's first N bodies after the robots, and the table sums
    them in one row, each count with its Wilson interval."""
    found = robustness.conditions(["compact.xml"], ["mass=1.5"], "", bodies=2)
    assert [c.name for c in found] == ["compact", "family:0", "family:1", "reference mass=1.5"]
    assert found[1].robot == "family:0" and not found[1].is_reference
    rows = []
    for seed, collisions in ((0, 0), (1, 1)):
        row = _result(tutor_collisions=collisions).to_dict()
        rows.append({**row, "condition": f"family:{seed}", "robot": f"family:{seed}"})
    table = robustness_report.markdown({"conditions": rows})
    # Tutor 1 of 2 bodies; transfer 1 + 1 of 4 runs, retrain 2 + 2 of 4; cued followed 1 + 1.
    assert "| random bodies (2) | 1/2 [0.09, 0.91] | 0.0200 | 2/4 [0.15, 0.85] | " in table
    assert "| 4/4 [0.51, 1.00] | 10 / 0 | 0.50 / 0.75 (AABB) | 2/4 [0.15, 0.85] / 0/4" in table
    assert "the 2 generated bodies family:0 to family:1" in table


@pytest.mark.parametrize("sweep", ["sensor_noise=abc", "sensor_noise=0,,0.1", "foo"])
def test_a_sweep_value_that_is_not_a_number_is_a_usage_error(sweep):
    with pytest.raises(UsageError, match="is not a number"):
        robustness.conditions([], [], sweep)


def test_the_sweep_figure_names_the_sequence_the_cued_esns_were_asked_for(tmp_path):
    found = _result(tutor_collisions=0).to_dict()
    found["cued_sequence_accuracy"]["sequence"] = "ABBA"
    path = tmp_path / "sweep.png"
    labels = []
    original = robustness_report.Figure.savefig

    def keep_labels(figure, *args, **kwargs):
        labels.extend(t.get_text() for t in figure.axes[0].get_legend().get_texts())
        return original(figure, *args, **kwargs)

    robustness_report.Figure.savefig = keep_labels
    try:
        robustness_report.figure({"conditions": [found]}, path)
    finally:
        robustness_report.Figure.savefig = original
    assert "cued ESN follows ABBA (transfer)" in labels
    assert not any("AABB" in label for label in labels)
    assert path.stat().st_size > 1000


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """One condition, the reference body, run for real at a tiny size (one seed)."""
    folder = tmp_path_factory.mktemp("robustness")
    (folder / "tiny.toml").write_text(SMALL_ESN_TOML)
    (folder / "tiny_cued.toml").write_text(SMALL_CUED_ESN_TOML)
    setup = robustness.setup_for(
        load_config(folder / "tiny.toml"),
        load_config(folder / "tiny_cued.toml"),
        runs=1,
        steps=3_000,
        closed_loop_steps=TUTOR_STEPS,
        cued_sequence="AABB",
    )
    uncued, cued = inputs.generate_datasets(
        None, ["RL", setup.training_sequence], steps=setup.steps, seed=0, workers=1
    )
    reference = {"uncued": uncued, "cued": cued}
    models = {
        kind: [robustness.train_reference(reference[kind], config, 0)]
        for kind, config in (("uncued", setup.config), ("cued", setup.cued_config))
    }
    result = robustness.run_condition(Condition(name="reference"), setup, models, reference)
    return result, models, reference


def test_the_tutor_alternates_on_the_reference_body(reference_run):
    result, _, reference = reference_run
    assert result.tutor["collisions"] == 0
    assert len(result.tutor["decisions"]) >= 2 and result.tutor["alternation_accuracy"] == 1.0
    assert result.tutor_alternates
    assert result.tutor_data_collisions == reference["uncued"].metadata["collisions"]


def test_on_the_reference_body_transfer_and_retrain_are_the_same_esn(reference_run):
    result, models, _ = reference_run
    transfer, retrain = result.summaries["transfer"][0], result.summaries["retrain"][0]
    for key in ("decisions", "collisions", "first_failure_step", "off_course"):
        assert transfer[key] == retrain[key], key
    saved_model = inputs.load_model_bytes(models["uncued"][0].model)
    saved = saved_model.metadata["extra"]["open_loop"]["nrmse"]
    assert result.nrmse_retrained == [saved]
    found = result.to_dict()
    assert found["transfer_alternating_runs"] == found["retrain_alternating_runs"]
    cued = found["cued_sequence_accuracy"]
    assert cued["per_run"]["transfer"] == cued["per_run"]["retrain"]
    assert cued["decisions"]["transfer"] == cued["decisions"]["retrain"]
    assert set(result.logs) == {"transfer", "retrain"}


def test_judged_in_loops_a_body_drives_the_budget_of_its_own_datas_pace(reference_run, tmp_path):
    """With `loops` the tutor check and every closed loop last the budget of that many
    loops at the pace of the body's tutor data, and the runs are judged in loops."""
    from robotmaze.control import loop_time

    _, models, reference = reference_run
    (tmp_path / "tiny.toml").write_text(SMALL_ESN_TOML)
    setup = robustness.setup_for(
        load_config(tmp_path / "tiny.toml"), None, runs=1, steps=3_000,
        closed_loop_steps=TUTOR_STEPS, cued_sequence="", loops=1,
    )  # fmt: skip
    result = robustness.run_condition(Condition(name="reference"), setup, models, reference)
    budget = loop_time.loop_time(reference["uncued"].decision_steps).budget(1)
    assert result.closed_loop_steps == budget == result.tutor["steps"]
    found = result.to_dict()
    assert found["loops"] == 1 and found["closed_loop_steps"] == budget
    for kind in ("transfer", "retrain"):
        (summary,) = result.summaries[kind]
        assert summary["steps"] == budget and summary["loop_verdict"]["loops_asked"] == 1
        assert summary["alternates"] == summary["loop_verdict"]["success"]
    assert "every closed loop judged in 1 loops" in robustness_report.markdown(
        {"conditions": [found]}
    )


def test_robustness_script_writes_every_condition(tmp_path):
    (tmp_path / "tiny.toml").write_text(SMALL_ESN_TOML)
    (tmp_path / "tiny_cued.toml").write_text(SMALL_CUED_ESN_TOML)
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "robustness.py"),
            "--robots",
            str(ROOT / "models" / "robots" / "compact.xml"),
            "--bodies",
            "1",
            "--first-body",
            "1",  # Body 0 is slow: no decision in the test's short datasets.
            "--perturb",
            "mass=1.5",
            "--sweep",
            "sensor_noise=0,0.05",
            "--runs",
            "1",
            "--steps",
            "3000",
            "--closed-loop-steps",
            "300",
            "--config",
            "tiny.toml",
            "--cued-config",
            "tiny_cued.toml",
            "--workers",
            "2",
            "--out",
            "results/robustness.json",
            "--rrd",
            "recordings/robustness.rrd",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "results" / "robustness.json").read_text())
    names = [c["condition"] for c in report["conditions"]]
    assert names == [
        "compact",
        "family:1",
        "reference mass=1.5",
        "sensor_noise=0",
        "sensor_noise=0.05",
    ]
    assert [c["sweep"] for c in report["conditions"]] == [
        None,
        None,
        None,
        ["sensor_noise", 0.0],
        ["sensor_noise", 0.05],
    ]
    assert report["seeds"] == [0] and report["config"]["units"] == 300
    for condition in report["conditions"]:
        assert condition["runs"] == 1 and condition["closed_loop_steps"] == 300
        cued = condition["cued_sequence_accuracy"]
        assert cued["sequence"] == "AABB" and len(cued["per_run"]["retrain"]) == 1
    markdown = (tmp_path / "results" / "robustness.md").read_text()
    # The header's rule, a row per condition and the random bodies' row.
    assert markdown.startswith("# Robustness") and markdown.count("\n| ") == 2 + len(names)
    assert "| random bodies (1) |" in markdown
    assert (tmp_path / "results" / "robustness_sweep.png").stat().st_size > 1000
    paths = set(
        RrdReader(tmp_path / "recordings" / "robustness.rrd").store().schema().entity_paths()
    )
    assert {"/conditions/c0/transfer/maze/robot", "/conditions/c4/retrain/maze/robot"} <= paths


def test_bad_input_is_one_line_and_status_2(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "robustness.py"),
            "--cued-sequence",
            "XYZ",
            "--out",
            str(tmp_path / "r.json"),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "robustness" in result.stderr and not (tmp_path / "r.json").exists()


def test_a_condition_that_failed_is_named_under_the_table():
    found = _result(tutor_collisions=0).to_dict()
    failed = {"run": "condition heavy", "error": "UsageError: no decision", "traceback": ""}
    table = robustness_report.markdown({"conditions": [found], "failed_runs": [failed]})
    assert "Not measured: condition heavy: UsageError: no decision" in table
    assert "Not measured" not in robustness_report.markdown({"conditions": [found]})
