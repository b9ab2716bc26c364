"""The experiment commands: `experiment1`, `experiment2`, `robustness` and `study`.

Each parses its flags (those of the former `scripts/*.py`, which now call these), calls its
library function in `robotmaze.experiments` and prints a short summary.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from robotmaze.cli.arguments import (
    add_esn_arguments,
    add_output_arguments,
    add_run_arguments,
    add_scheduler_argument,
    non_negative_int,
    positive_int,
    seed,
    steps,
)
from robotmaze.cli.tools import figure_paths
from robotmaze.experiments import experiment1, experiment2, robustness, robustness_report, study
from robotmaze.experiments.reservoir_analysis import DEFAULT_STEPS as ANALYSIS_STEPS
from robotmaze.experiments.runs import FailedRunsError
from robotmaze.experiments.summaries import format_value
from robotmaze.files import check_outputs
from robotmaze.learning.dataset import Dataset
from robotmaze.recording import streams
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET, PAPER_UNCUED_PRESET

T = TypeVar("T")
EXIT_RUNS_FAILED = 1  # Some runs raised; the others' results were written.


def _call(function: Callable[..., T], args: argparse.Namespace) -> T:
    """`function` called with the parsed flags named as its parameters (the experiments'
    library functions take every flag of their command under the same name; the
    live-viewing flags go as one `live`)."""
    names = inspect.signature(function).parameters
    values = {name: getattr(args, name) for name in names if hasattr(args, name)}
    if "live" in names:
        values["live"] = streams.Live.from_args(args)
    return function(**values)


def _open_loop_line(results: dict[str, Any], runs: int) -> str:
    ol = results["open_loop"]
    return (
        f"open loop over {runs} runs: NRMSE {ol['nrmse']['mean']:.4f} "
        f"(var {ol['nrmse']['var']:.1e}), R2 {ol['r2']['mean']:.4f} (var {ol['r2']['var']:.1e})"
    )


def _seconds(results: dict[str, Any]) -> float:
    """Tutor data and runs [s] (the analysis and the files aside)."""
    return results["timings"]["generate_s"] + results["timings"]["runs_s"]


def _check_outputs(args: argparse.Namespace) -> None:
    """The report (JSON and markdown beside it) and the recording, before any work."""
    out = Path(args.out)
    check_outputs(out, out.with_suffix(".md"), args.rrd, inputs=[getattr(args, "data", None)])


def _reports_failed_runs(command: Callable[[argparse.Namespace], int]) -> Callable:
    """`command`, ending with exit status 1 and one line on stderr naming each failed run
    (seed or condition) and its error when some runs raised (`runs.FailedRunsError`; the
    others' results were written, the failed ones marked)."""

    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except FailedRunsError as error:
            print(f"robotmaze {args.command}: error: {error}", file=sys.stderr)
            return EXIT_RUNS_FAILED

    return run


@_reports_failed_runs
def _cmd_experiment1(args: argparse.Namespace) -> int:
    _check_outputs(args)
    results = _call(experiment1.experiment, args)
    cl = results["closed_loop"]
    print(
        f"{_open_loop_line(results, cl['runs'])}\n"
        f"closed loop: {cl['alternating_runs']} of {cl['runs']} runs alternate for "
        f"{args.closed_loop_steps} steps\n{args.out}  {args.rrd}  ({_seconds(results):.0f} s)"
    )
    return 0


@_reports_failed_runs
def _cmd_experiment2(args: argparse.Namespace) -> int:
    _check_outputs(args)
    results = _call(experiment2.experiment, args)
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
    _check_outputs(args)
    results = _call(robustness_report.experiment, args)
    print(robustness_report.markdown(results))
    return 0


@_reports_failed_runs
def _cmd_study(args: argparse.Namespace) -> int:
    out = Path(args.out)
    # The figures go to a folder named after the report unless told otherwise.
    figures = Path(args.figures) if args.figures is not None else out.with_suffix("")
    outputs = (out, out.with_suffix(".md"), args.rrd, *figure_paths(figures))
    check_outputs(*outputs, inputs=[args.data, args.cued_data])
    size = study.SIZES[args.size]
    overrides = {
        "steps": args.steps,
        "uncued_runs": args.runs,
        "cued_runs": args.cued_runs,
        "closed_loop_steps": args.closed_loop_steps,
        "analysis_steps": args.analysis_steps,
    }
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if overrides:
        size = dataclasses.replace(size, name="custom", **overrides)
    report = study.run(
        size,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        robot=args.robot,
        data=Dataset.load(args.data) if args.data else None,
        cued_data=Dataset.load(args.cued_data) if args.cued_data else None,
        uncued_config=args.uncued_config,
        cued_config=args.cued_config,
        paper_config=args.paper_config,
        out=args.out,
        rrd=args.rrd,
        figures_dir=figures,
        progress=not args.quiet,
        live=streams.Live.from_args(args),
    )
    print()
    for row in report["rows"]:
        print(f"{row['result']}:\n  paper: {row['paper']}\n  ours:  {row['ours']}")
    print(
        f"\nreport: {args.out} and {Path(args.out).with_suffix('.md')}\n"
        f"recording: {args.rrd}  (open with: rerun {args.rrd})"
    )
    return 0


def _add_experiment1(sub: Any) -> None:
    p = sub.add_parser(
        "experiment1",
        help="experiment 1, headless: tutor data, many ESNs, open- and closed-loop results",
        description=experiment1.__doc__.split("\n\n")[0],
    )
    add_run_arguments(p, runs=50, closed_loop_steps=7_000)
    add_esn_arguments(
        p,
        config=DEFAULT_UNCUED_PRESET,
        config_help=f"ESN preset or TOML file (default: {DEFAULT_UNCUED_PRESET}; the paper's "
        f"plain cloning: {PAPER_UNCUED_PRESET})",
    )
    p.add_argument("--data", type=Path, help="use this dataset instead of generating one")
    add_output_arguments(p, "experiment1")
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
        description=experiment2.__doc__.split("\n\n")[0],
    )
    add_run_arguments(p, runs=10, closed_loop_steps=7_000)
    p.add_argument(
        "--sequences",
        nargs="+",
        default=list(experiment2.DEFAULT_SEQUENCES),
        help="requested sequences for the cued ESN (A/B or L/R letters, or 'random')",
    )
    p.add_argument(
        "--control-sequences",
        nargs="*",
        default=list(experiment2.DEFAULT_CONTROL_SEQUENCES),
        help="requested sequences for the uncued control (none: skip the control)",
    )
    add_esn_arguments(p, config=experiment2.CUED_CONFIG, config_help="cued ESN preset or TOML file")
    add_output_arguments(p, "experiment2")
    p.set_defaults(func=_cmd_experiment2)


def _add_robustness(sub: Any) -> None:
    p = sub.add_parser(
        "robustness",
        help="robustness: does the alternation survive another body, and does retraining "
        "restore it?",
        description=robustness.__doc__.split("\n\n")[0],
    )
    p.add_argument("--robots", nargs="*", default=robustness_report.default_robots())
    p.add_argument("--perturb", nargs="*", default=list(robustness_report.DEFAULT_PERTURBATIONS))
    p.add_argument("--sweep", default=robustness_report.DEFAULT_SWEEP)
    add_run_arguments(p, runs=2, closed_loop_steps=4_000, runs_help="ESN seeds per condition")
    p.add_argument("--config", default=DEFAULT_UNCUED_PRESET, help="uncued ESN preset or TOML")
    p.add_argument("--cued-config", default="cued_physics")
    p.add_argument(
        "--cued-sequence", default="AABB", help="what the cued ESNs are asked for ('' : skip)"
    )
    add_output_arguments(p, "robustness")
    p.set_defaults(func=_cmd_robustness)


def _add_study(sub: Any) -> None:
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
    p.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    p.add_argument("--out", default="results/study.json", help="report JSON (and .md beside)")
    streams.add_args(p, default="recordings/study.rrd")
    p.add_argument(
        "--figures", help="folder for the PNG figures (default: --out without its suffix)"
    )
    p.add_argument("--data", help="uncued tutor dataset .npz to use instead of generating")
    p.add_argument("--cued-data", help="cued tutor dataset .npz to use instead of generating")
    p.add_argument(
        "--uncued-config", default=DEFAULT_UNCUED_PRESET, help="uncued ESN preset or TOML"
    )
    p.add_argument("--cued-config", default="cued_physics", help="cued ESN preset or TOML")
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
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_study)


# Each adds its sub-command's parser (to the sub-parsers of `robotmaze`).
PARSERS = (_add_experiment1, _add_experiment2, _add_robustness, _add_study)
