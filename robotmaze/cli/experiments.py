"""The experiment commands: `experiment1`, `experiment2`, `robustness`, `training-methods`
and `study`.

Each parses its flags, builds its experiment's `Options` explicitly (`OPTION_FLAGS`: every
option from one flag, a test checks that no flag and no option is left out), runs it and
prints a short summary. The experiment code is imported inside the commands, so that
building the parser (`robotmaze --help`) imports no scientific library beyond what the
shared argument types need.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robotmaze.cli.arguments import (
    ROBOT_HELP,
    add_esn_arguments,
    add_loop_arguments,
    add_output_arguments,
    add_run_arguments,
    add_scheduler_argument,
    non_negative_int,
    positive_int,
    seed,
    steps,
)
from robotmaze.cli.defaults import DEFAULT_UNCUED_PRESET, PAPER_UNCUED_PRESET, STUDY_REFERENCE

EXIT_RUNS_FAILED = 1  # Some runs raised; the others' results were written.
OUTPUT_DIR = Path("runs")  # Where a command's results go by default: git ignores it.
CUED_PRESET = "cued_physics"
# Defaults the parser shows; the experiments' `Options` hold the same (a test checks).
EXPERIMENT1_RUNS, EXPERIMENT2_RUNS, ROBUSTNESS_RUNS = 50, 10, 2
CLOSED_LOOP_STEPS, ROBUSTNESS_CLOSED_LOOP_STEPS = 7_000, 4_000
ANALYSIS_STEPS = 7_200
ROBUSTNESS_PERTURBATIONS = ("friction=0.5", "wheel_gain=0.9")
ROBUSTNESS_SWEEP = "sensor_noise=0,0.01,0.02,0.04,0.08"
TRAINING_DATA_SEEDS, TRAINING_ESN_SEEDS = (0, 11, 23, 1, 2), (0, 1)
TRAINING_STEPS, TRAINING_LONG_STEPS = 7_000, 20_000
TRAINING_METHODS = ("plain", "dagger", "blend")

# Per command: experiment option -> the parsed flag (argparse dest) it comes from.
OPTION_FLAGS: dict[str, dict[str, str]] = {
    "experiment1": {
        "runs": "runs",
        "steps": "steps",
        "closed_loop_steps": "closed_loop_steps",
        "workers": "workers",
        "scheduler": "scheduler",
        "config": "config",
        "robot": "robot",
        "seed": "seed",
        "data": "data",
        "analysis_steps": "analysis_steps",
        "loops": "loops",
        "max_closed_loop_steps": "max_closed_loop_steps",
    },
    "experiment2": {
        "runs": "runs",
        "steps": "steps",
        "closed_loop_steps": "closed_loop_steps",
        "workers": "workers",
        "scheduler": "scheduler",
        "sequences": "sequences",
        "control_sequences": "control_sequences",
        "config": "config",
        "robot": "robot",
        "seed": "seed",
        "loops": "loops",
        "max_closed_loop_steps": "max_closed_loop_steps",
    },
    "robustness": {
        "robots": "robots",
        "bodies": "bodies",
        "first_body": "first_body",
        "perturb": "perturb",
        "sweep": "sweep",
        "runs": "runs",
        "steps": "steps",
        "closed_loop_steps": "closed_loop_steps",
        "config": "config",
        "cued_config": "cued_config",
        "cued_sequence": "cued_sequence",
        "workers": "workers",
        "scheduler": "scheduler",
        "loops": "loops",
        "max_closed_loop_steps": "max_closed_loop_steps",
    },
    "training-methods": {
        "data_seeds": "data_seeds",
        "esn_seeds": "esn_seeds",
        "steps": "steps",
        "long_steps": "long_steps",
        "robot": "robot",
        "perturb": "perturb",
        "methods": "methods",
        "workers": "workers",
        "scheduler": "scheduler",
        "command": "report_command",
    },
    "study": {
        "size": "size",
        "steps": "steps",
        "runs": "runs",
        "cued_runs": "cued_runs",
        "closed_loop_steps": "closed_loop_steps",
        "analysis_steps": "analysis_steps",
        "seed": "seed",
        "workers": "workers",
        "scheduler": "scheduler",
        "robot": "robot",
        "data": "data",
        "cued_data": "cued_data",
        "uncued_config": "uncued_config",
        "cued_config": "cued_config",
        "paper_config": "paper_config",
        "figures": "figures",
        "compare_with": "compare_with",
        "memory": "memory",
        "progress": "progress",
        "loops": "loops",
        "max_closed_loop_steps": "max_closed_loop_steps",
    },
}
# Flags of every experiment command that are not options: where the outputs go, how the
# recording is watched.
OUTPUT_FLAGS = ("out", "rrd", "spawn", "connect", "serve", "headless")


def _options(command: str, options_type: type, args: argparse.Namespace) -> Any:
    """`options_type` built from the parsed flags as `OPTION_FLAGS[command]` maps them;
    lists become tuples (the options are frozen)."""
    values = {}
    for option, flag in OPTION_FLAGS[command].items():
        value = getattr(args, flag)
        values[option] = tuple(value) if isinstance(value, list) else value
    return options_type(**values)


def _open_loop_line(results: dict[str, Any], runs: int) -> str:
    from robotmaze.experiments.report_text import open_loop_fit

    return f"open loop over {runs} runs: {open_loop_fit(results['open_loop'])}"


def _seconds(results: dict[str, Any]) -> float:
    """Tutor data and runs [s] (the analysis and the files aside)."""
    return results["timings"]["generate_s"] + results["timings"]["runs_s"]


def _check_outputs(
    args: argparse.Namespace, *more: Path, inputs: list[str | None] | None = None
) -> None:
    """The report (JSON and markdown beside it), the recording and `more`, the input files
    (default: `--data`, where the command has it) and the scheduler's address, before any
    work."""
    from robotmaze.experiments.dask_backend import check_address
    from robotmaze.files import check_outputs

    check_address(getattr(args, "scheduler", None))
    out = Path(args.out)
    if inputs is None:
        inputs = [getattr(args, "data", None)]
    check_outputs(out, out.with_suffix(".md"), args.rrd, *more, inputs=inputs)


def _live(args: argparse.Namespace) -> Any:
    from robotmaze.recording import streams

    return streams.Live.from_args(args)


def _execute(command: str, experiment: Any, args: argparse.Namespace, **more: Any) -> dict:
    """`experiment` run with the options `command`'s flags give (the outputs checked before
    any work, the recording streamed as asked); its results JSON."""
    from robotmaze.experiments import engine

    _check_outputs(args)
    options = _options(command, experiment.Options, args)
    return engine.execute(experiment, options, out=args.out, rrd=args.rrd, live=_live(args), **more)


def _reports_failed_runs(command: Callable[[argparse.Namespace], int]) -> Callable:
    """`command`, ending with exit status 1 and one line on stderr naming each failed run
    (seed or condition) and its error when some runs raised (`jobs.FailedRunsError`; the
    others' results were written, the failed ones marked)."""

    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        from robotmaze.experiments.jobs import FailedRunsError

        try:
            return command(args)
        except FailedRunsError as error:
            print(f"robotmaze {args.command}: error: {error}", file=sys.stderr)
            return EXIT_RUNS_FAILED

    return run


@_reports_failed_runs
def _cmd_experiment1(args: argparse.Namespace) -> int:
    from robotmaze.experiments import experiment1
    from robotmaze.experiments.report_text import alternation_verdict

    results = _execute("experiment1", experiment1, args)
    cl = results["closed_loop"]
    print(
        f"{_open_loop_line(results, cl['runs'])}\n"
        f"closed loop: {cl['alternating_runs']} of {cl['runs']} runs "
        f"{alternation_verdict(cl)}\n{args.out}  {args.rrd}  ({_seconds(results):.0f} s)"
    )
    return 0


@_reports_failed_runs
def _cmd_experiment2(args: argparse.Namespace) -> int:
    from robotmaze.experiments import experiment2
    from robotmaze.experiments.report_text import format_value

    results = _execute("experiment2", experiment2, args)
    print(_open_loop_line(results, len(results["seeds"])))
    for name, row in results["sequences"].items():
        control = results["uncued_control"].get(name)
        print(
            f"{name:>18s}: cued accuracy {format_value(row['accuracy'])} "
            f"({row['followed_runs']} of {row['runs']} runs follow)"
            + (f"; uncued {format_value(control['accuracy'])}" if control else "")
        )
    print(f"{args.out}  {args.rrd}  ({_seconds(results):.0f} s)")
    return 0


@_reports_failed_runs
def _cmd_robustness(args: argparse.Namespace) -> int:
    from robotmaze.experiments import robustness

    results = _execute("robustness", robustness, args)
    print(robustness.markdown(results))
    return 0


@_reports_failed_runs
def _cmd_training_methods(args: argparse.Namespace) -> int:
    from robotmaze.experiments import training_methods

    results = _execute("training-methods", training_methods, args, partial=True)
    print(training_methods.markdown(results, args.report_command).split("\n\n| data seed")[0])
    shown = results["recorded_pair"] is not None
    print(f"{args.out}  {args.rrd if shown else '(no failing plain run to show)'}")
    return 0


@_reports_failed_runs
def _cmd_study(args: argparse.Namespace) -> int:
    from robotmaze.cli.tools import figure_paths
    from robotmaze.experiments import engine, study

    out = Path(args.out)
    # The figures go to a folder named after the report unless told otherwise.
    if args.figures is None:
        args.figures = out.with_suffix("")
    _check_outputs(args, *figure_paths(args.figures), inputs=[args.data, args.cued_data])
    options = _options("study", study.Options, args)
    compared = options.compare_with
    if compared is not None and out.exists() and compared.exists() and out.samefile(compared):
        options = dataclasses.replace(options, compare_with=None)  # It replaces that report.
    report = engine.execute(study, options, out=out, rrd=args.rrd, live=_live(args))
    print()
    for row in report["rows"]:
        print(f"{row['result']}:\n  paper: {row['paper']}\n  ours:  {row['ours']}")
    print(
        f"\nreport: {args.out} and {out.with_suffix('.md')}\n"
        f"recording: {args.rrd}  (open with: rerun {args.rrd})"
    )
    return 0


def _add_outputs(p: argparse.ArgumentParser, name: str) -> None:
    """--out runs/NAME.json (git-ignored: a run never writes over the committed results in
    results/), --save/--rrd recordings/NAME.rrd and the live-viewing flags."""
    add_output_arguments(p, name)
    p.set_defaults(out=OUTPUT_DIR / f"{name}.json")


def _add_experiment1(sub: Any) -> None:
    p = sub.add_parser(
        "experiment1",
        help="experiment 1, headless: tutor data, many ESNs, open- and closed-loop results",
        description="Experiment 1: ESNs trained on the tutor's data alternate on their own "
        "(or do not).",
    )
    add_run_arguments(p, runs=EXPERIMENT1_RUNS, closed_loop_steps=CLOSED_LOOP_STEPS)
    add_loop_arguments(p)
    add_esn_arguments(
        p,
        config=DEFAULT_UNCUED_PRESET,
        config_help=f"ESN preset or TOML file (default: {DEFAULT_UNCUED_PRESET}; the paper's "
        f"plain cloning: {PAPER_UNCUED_PRESET})",
    )
    p.add_argument("--data", type=Path, help="use this dataset instead of generating one")
    _add_outputs(p, "experiment1")
    p.add_argument(
        "--analysis-steps",
        type=non_negative_int,
        default=ANALYSIS_STEPS,
        help="closed-loop steps for the reservoir analysis of the best run (0: skip it)",
    )
    p.set_defaults(func=_cmd_experiment1)


def _add_experiment2(sub: Any) -> None:
    p = sub.add_parser(
        "experiment2",
        help="experiment 2, headless: cued ESNs follow requested sequences, uncued do not",
        description="Experiment 2: with cues the rule becomes explicit, and a cued ESN "
        "follows any sequence.",
    )
    add_run_arguments(p, runs=EXPERIMENT2_RUNS, closed_loop_steps=CLOSED_LOOP_STEPS)
    add_loop_arguments(p)
    p.add_argument(
        "--sequences",
        nargs="+",
        default=["ABAB", "AABB", "AABAABBBABBAABAB", "random"],
        help="requested sequences for the cued ESN (A/B or L/R letters, or 'random')",
    )
    p.add_argument(
        "--control-sequences",
        nargs="*",
        default=["AABB", "random"],
        help="requested sequences for the uncued control (none: skip the control)",
    )
    add_esn_arguments(p, config=CUED_PRESET, config_help="cued ESN preset or TOML file")
    _add_outputs(p, "experiment2")
    p.set_defaults(func=_cmd_experiment2)


def _add_robustness(sub: Any) -> None:
    p = sub.add_parser(
        "robustness",
        help="robustness: does the alternation survive another body, and does retraining "
        "restore it?",
        description="Robustness: does the alternation survive another body, and does "
        "retraining restore it?",
    )
    from robotmaze.world.model_files import shipped_robots

    robots = [str(path) for path in shipped_robots().values()]
    p.add_argument("--robots", nargs="*", default=robots)
    p.add_argument(
        "--bodies",
        type=non_negative_int,
        default=0,
        help="also N bodies of the generated family (family:SEED from --first-body on), each "
        "a condition, together the table's 'random bodies' row (best with --loops 18)",
    )
    p.add_argument(
        "--first-body",
        type=seed,
        default=0,
        help="the family seed of the first of --bodies (default: 0)",
    )
    p.add_argument("--perturb", nargs="*", default=list(ROBUSTNESS_PERTURBATIONS))
    p.add_argument("--sweep", default=ROBUSTNESS_SWEEP)
    add_run_arguments(
        p,
        runs=ROBUSTNESS_RUNS,
        closed_loop_steps=ROBUSTNESS_CLOSED_LOOP_STEPS,
        runs_help="ESN seeds per condition",
    )
    add_loop_arguments(p)
    p.add_argument("--config", default=DEFAULT_UNCUED_PRESET, help="uncued ESN preset or TOML")
    p.add_argument("--cued-config", default=CUED_PRESET)
    p.add_argument(
        "--cued-sequence", default="AABB", help="what the cued ESNs are asked for ('' : skip)"
    )
    _add_outputs(p, "robustness")
    p.set_defaults(func=_cmd_robustness)


def _add_training_methods(sub: Any) -> None:
    p = sub.add_parser(
        "training-methods",
        help="training methods compared: alternating runs out of N per method",
        description="Training methods compared: how often the uncued ESN alternates when "
        "trained by plain cloning, and by the cures tried against its closed-loop failures.",
    )
    p.add_argument(
        "--data-seeds",
        type=seed,
        nargs="+",
        default=list(TRAINING_DATA_SEEDS),
        help="one tutor dataset per seed",
    )
    p.add_argument(
        "--esn-seeds",
        type=seed,
        nargs="+",
        default=list(TRAINING_ESN_SEEDS),
        help="ESN seeds trained per dataset and method",
    )
    p.add_argument(
        "--steps",
        type=steps,
        default=TRAINING_STEPS,
        help="the shorter length scored, read off the same closed loop",
    )
    p.add_argument(
        "--long-steps",
        type=steps,
        default=TRAINING_LONG_STEPS,
        help="closed-loop steps per run (the longer length scored)",
    )
    p.add_argument("--robot", help=ROBOT_HELP)
    p.add_argument("--perturb", help='perturbations, e.g. "sensor_noise=0.02"')
    p.add_argument("--workers", type=positive_int, default=1, help="worker processes")
    p.add_argument("--scheduler", help='a Dask scheduler address, or "local"')
    p.add_argument(
        "--methods", nargs="+", choices=list(TRAINING_METHODS), default=list(TRAINING_METHODS)
    )
    # The command line the report names (set by scripts/closed_loop_training.py).
    p.add_argument("--report-command", default="", help=argparse.SUPPRESS)
    _add_outputs(p, "training_methods")
    p.set_defaults(func=_cmd_training_methods)


def _add_study(sub: Any) -> None:
    from robotmaze.recording import streams

    p = sub.add_parser(
        "study",
        help="the whole study: tutor data, experiments 1 and 2, the reservoir analysis; "
        "one report against the paper and one recording",
    )
    size = p.add_mutually_exclusive_group()
    for name, text in (
        ("quick", "4 uncued and 2 cued ESNs, a few minutes on 2 cores (the default)"),
        ("full", "the paper's 50 runs of each"),
    ):
        size.add_argument(f"--{name}", dest="size", action="store_const", const=name, help=text)
    p.set_defaults(size="quick")
    p.add_argument("--seed", type=seed, default=0, help="decides every random choice")
    p.add_argument("--workers", type=positive_int, default=2, help="worker processes (default 2)")
    add_scheduler_argument(p)
    p.add_argument("--robot", help=f"{ROBOT_HELP} (default: reference)")
    p.add_argument(
        "--out", default=str(OUTPUT_DIR / "study.json"), help="report JSON (and .md beside)"
    )
    streams.add_args(p, default="recordings/study.rrd")
    p.add_argument(
        "--figures",
        type=Path,
        help="folder for the PNG figures (default: --out without its suffix)",
    )
    p.add_argument(
        "--compare-with",
        type=Path,
        default=STUDY_REFERENCE,
        help="a study report set beside this one in the markdown (default: the committed "
        "results/study.json, when present and not the one written)",
    )
    p.add_argument(
        "--data", type=Path, help="uncued tutor dataset .npz to use instead of generating"
    )
    p.add_argument(
        "--cued-data", type=Path, help="cued tutor dataset .npz to use instead of generating"
    )
    p.add_argument(
        "--uncued-config", default=DEFAULT_UNCUED_PRESET, help="uncued ESN preset or TOML"
    )
    p.add_argument("--cued-config", default=CUED_PRESET, help="cued ESN preset or TOML")
    p.add_argument(
        "--paper-config",
        default=PAPER_UNCUED_PRESET,
        help="uncued ESN preset or TOML of the report's second closed-loop row, the paper's "
        f"training (default: {PAPER_UNCUED_PRESET})",
    )
    p.add_argument("--steps", type=steps, help="override: tutor dataset length")
    p.add_argument("--runs", type=positive_int, help="override: uncued ESN runs")
    p.add_argument("--cued-runs", type=positive_int, help="override: cued ESN runs")
    p.add_argument("--closed-loop-steps", type=steps, help="override: closed-loop steps per run")
    p.add_argument("--analysis-steps", type=steps, help="override: steps of the reservoir analysis")
    add_loop_arguments(p)
    p.add_argument(
        "--memory",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="measure where the analysed run's memory lives: splitter cells, lesions, state "
        "transplants, sized by --quick / --full (default: on; --no-memory: no memory rows)",
    )
    p.add_argument("--quiet", dest="progress", action="store_false", help="no progress output")
    p.set_defaults(func=_cmd_study)


# Each adds its sub-command's parser (to the sub-parsers of `robotmaze`).
PARSERS = (
    _add_experiment1,
    _add_experiment2,
    _add_robustness,
    _add_training_methods,
    _add_study,
)
