"""Experiment 3: one cued ESN under a schedule of mode switches, end to end at a tiny size
(a 300-unit ESN on 6,000 mixed tutor steps, 2,500 closed-loop steps, once more for a
harder task; about 25 s), and the command's flags."""

import argparse
import dataclasses
import json

import pytest

from robotmaze.analysis import mode_states
from robotmaze.cli import experiment3 as command
from robotmaze.control import mode_scoring
from robotmaze.errors import UsageError
from robotmaze.experiments import engine, experiment3
from robotmaze.reservoir.config import load_config
from robotmaze.world.modes import ModeSchedule

TINY_CUED_TOML = """
preset = "cued_physics"
units = 300
train_steps = 4500
warmup = 300
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    for add in command.PARSERS:
        add(sub)
    return sub.choices[command.COMMAND]


def test_every_flag_builds_one_option_and_the_defaults_agree():
    fields = {f.name for f in dataclasses.fields(experiment3.Options)}
    assert set(command.OPTION_FLAGS) == fields
    parser = _parser()
    dests = {a.dest for a in parser._actions if a.dest != "help"}
    outputs = {"out", "rrd", "spawn", "connect", "serve", "headless"}
    assert set(command.OPTION_FLAGS.values()) == dests - outputs
    built = command.options(parser.parse_args([]))
    for field in dataclasses.fields(built):
        if field.name != "workers":
            assert getattr(built, field.name) == field.default, field.name
    assert str(parser.parse_args([]).out).startswith("runs/")
    assert command.HARDER_SEQUENCES == experiment3.HARDER_SEQUENCES
    assert command.SHORT_MODES == experiment3.SHORT_MODES
    assert command.FIGURE_NAME == mode_states.FIGURE_NAME
    harder = command.options(parser.parse_args(["--sequences", "ABAB", "runs", "--figures", "f"]))
    assert harder.sequences == ("ABAB", "runs") and harder.figures == "f"


def test_the_mixed_preset_is_a_cued_network_trained_plainly():
    config = load_config(experiment3.MIXED_CONFIG)
    assert config.cued and config.training == "plain"
    assert config.input_scaling_vector()[-2:].tolist() == [3.0, 3.0]
    blend = experiment3.load_config("uncued_blend")
    assert config.train_steps == 95_000 < experiment3.Options().steps
    assert dataclasses.replace(config, n_inputs=8, cue_scaling=None, train_steps=45_000) == blend


def test_the_test_schedule_is_not_the_training_one():
    test = experiment3.test_schedule(experiment3.TEST_MODES, 0, 12_000)
    data = ModeSchedule.for_steps(experiment3.TEST_MODES, 0, 12_000)
    assert test.modes != data.modes
    assert len(test.stretches(31)) >= 7  # 31 loops of 12,000 steps: >= 6 switches.


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"modes": "sometimes:2"}, "MODE"),
        ({"config": "uncued"}, "not cued"),
        ({"steps": 100}, "--steps"),
        ({"sequences": ("ABX",)}, "random or runs"),
        ({"short_modes": "cued:1"}, "needs --sequences"),
        ({"sequences": ("AABB",), "short_modes": "cued"}, "MODE:N"),
    ],
)
def test_bad_options_are_refused_before_any_work(change, match):
    with pytest.raises(UsageError, match=match):
        experiment3.run(experiment3.Options(**change))


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    folder = tmp_path_factory.mktemp("experiment3")
    config = folder / "tiny.toml"
    config.write_text(TINY_CUED_TOML)
    options = experiment3.Options(
        runs=1,
        steps=6000,
        closed_loop_steps=2500,
        modes="alternate:1-2,cued:1-2",
        test_modes="cued:1-2,alternate:1-2",
        config=str(config),
        sequences=("random", "AABB"),
        figures=str(folder / "figures"),
    )
    out = folder / "experiment3.json"
    summary = engine.execute(experiment3, options, out=out, rrd=folder / "experiment3.rrd")
    return summary, out


def test_the_results_name_both_modes_per_run(executed):
    summary, out = executed
    assert json.loads(out.read_text())["runs"] == json.loads(json.dumps(summary["runs"]))
    (run,) = summary["runs"]
    for key in ("cued_accuracy", "uncued_accuracy", "switches", "collisions", "stretches"):
        assert key in run
    # A 300-unit ESN collides within its first loops (the scores are not the point here).
    assert len(run["marks"]) == len(run["decisions"]) == len(run["modes"])
    assert run["switches"] == max(len(run["stretches"]) - 1, 0)
    assert (run["collisions"] == 0) == (run["first_collision_step"] is None)
    assert summary["cued"]["runs"] == 1 and len(summary["cued"]["wilson_95"]) == 2
    assert summary["data"][0]["modes"]["spec"] == "alternate:1-2,cued:1-2"
    markdown = out.with_suffix(".md").read_text()
    assert "cues on (sequence)" in markdown and run["marks"] in markdown
    assert out.with_suffix(".rrd").stat().st_size > 0


def test_the_harder_tasks_and_the_mode_states_are_reported(executed):
    summary, out = executed
    (run,) = summary["runs"]
    random, aabb = run["harder"]
    assert (random["sequence"], aabb["sequence"]) == ("random", "LLRR")
    assert all(t["test_modes"] == "cued:1-2,alternate:1-2" for t in run["harder"])
    # "random" under the test spec is the run's own closed loop.
    for key in ("cued_accuracy", "uncued_accuracy", "switches", "collisions", "marks"):
        assert random[key] == run[key]
    cued = "".join(c for c, m in zip(aabb["letters"], aabb["modes"], strict=True) if m == "c")
    assert cued == ("LLRR" * 10)[: len(cued)]
    assert aabb["repeats"] + aabb["alternations"] <= aabb["modes"].count("c")
    assert [t["sequence"] for t in summary["harder"]] == ["random", "LLRR"]
    assert summary["harder"][1]["cued"]["runs"] == 1
    markdown = out.with_suffix(".md").read_text()
    assert "## Harder tasks" in markdown and "`LLRR`" in markdown
    assert "## Where the mode lives" in markdown
    figure = out.parent / "figures" / mode_states.FIGURE_NAME
    analysed = run["mode_states"] is not None
    assert summary["mode_states"]["runs_analysed"] == int(analysed)
    assert figure.exists() == analysed
    if analysed:
        assert set(run["mode_states"]["decoding"]) == set(mode_states.QUESTIONS)
        assert run["mode_states"]["clusters"]["space"].startswith("full")


def _run(seed: int, modes: str, decided: str, collisions: int = 0) -> experiment3.RunResult:
    letters = "L" * len(modes)
    scored = mode_scoring.score(modes, letters, decided, previous="R")
    closed = {"collisions": collisions, "off_course": 0, "decisions_taken": decided,
              "modes": modes, "first_collision_step": 10 if collisions else None}  # fmt: skip
    open_loop = dict.fromkeys(experiment3.OPEN_LOOP_KEYS, 0.5)
    blind = {"cued_accuracy": 0.5, "uncued_accuracy": 1.0, "switches": 9, "collisions": 0}
    controls = {"uncued_control": blind}
    return experiment3.RunResult(0, seed, open_loop, closed, scored, {}, controls=controls)


def test_the_summary_counts_runs_per_mode_and_clean_runs():
    modes = "ca" * 6  # A switch every loop: 10 switches in the 11 decisions below.
    runs = [
        _run(0, modes, "LRLRLRLRLRL"),  # All right.
        _run(1, modes, "LRLRLRLRLRL", collisions=3),  # All right, but collided.
        _run(2, modes, "LRLLLRLRLRL"),  # One of the 5 uncued loops wrong.
    ]
    config = load_config(experiment3.MIXED_CONFIG)
    outcome = engine.Outcome(
        runs, [], 3, {}, {"options": experiment3.Options(), "config": config, "data": []}
    )
    summary = experiment3.summarize(outcome)
    assert [r["uncued_accuracy"] for r in summary["runs"]] == [1.0, 1.0, 0.8]
    assert summary["cued"]["runs_at_target"] == 3 and summary["uncued"]["runs_at_target"] == 2
    assert summary["clean_runs"]["runs"] == 1  # Seed 1 collided, seed 2 missed a loop.
    assert summary["collision_free_runs"] == 2
    assert summary["switches"]["min_per_run"] == 10
    assert summary["recorded"] == {"best": [0, 0], "worst": [0, 2]}
    assert "1 of 3 runs meet every target" in experiment3.markdown(summary)
    control = summary["controls"]["uncued_control"]
    assert control["cued"]["runs_at_target"] == 0 and control["uncued"]["runs_at_target"] == 3
    assert "| uncued control, cues on | 0.500 | 0 of 3 |" in experiment3.markdown(summary)


def test_a_run_drives_the_single_mode_controls_under_the_same_schedule(tmp_path):
    from robotmaze.learning import dataset

    mixed, _ = dataset.generate(steps=6000, seed=1, modes="cued:1,alternate:1", progress=False)
    alternation, _ = dataset.generate(steps=6000, seed=1, progress=False)
    (tmp_path / "cued.toml").write_text(TINY_CUED_TOML)
    (tmp_path / "uncued.toml").write_text(TINY_CUED_TOML.replace("cued_physics", "uncued_blend"))
    cued, uncued = (experiment3.load_config(tmp_path / f"{n}.toml") for n in ("cued", "uncued"))
    run = experiment3.run_seed(
        mixed, 1, 0, config=cued, steps=1500, test_modes="cued:1,alternate:1",
        controls=[("uncued_control", alternation, uncued)],
    )  # fmt: skip
    control = run.to_dict()["controls"]["uncued_control"]
    assert set(control) == {*experiment3.CONTROL_KEYS, "decisions", "marks"}
    assert len(control["marks"]) == len(control["decisions"])
    assert run.timings["controls_s"] > 0
    # Without the state analysis the same closed loop is driven, and no states are read.
    plain = experiment3.run_seed(
        mixed, 1, 0, config=cued, steps=1500, test_modes="cued:1,alternate:1",
        analyse_states=False,
    )  # fmt: skip
    assert plain.closed_loop["decisions_taken"] == run.closed_loop["decisions_taken"]
    assert plain.score == run.score
    assert plain.state_analysis is None and plain.state_view is None
    assert plain.to_dict()["mode_states"] is None
