"""The `experiment3` command: one ESN for both modes, switching mid-run.

Its flags build `experiments.experiment3.Options` one for one (`OPTION_FLAGS`, as for the
other experiment commands in `cli.experiments`); the experiment is imported when the
command runs, so building the parser imports no scientific library.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from robotmaze.cli.arguments import add_esn_arguments, add_run_arguments, positive_int
from robotmaze.cli.experiments import (
    _add_outputs,
    _check_outputs,
    _live,
    _reports_failed_runs,
    _seconds,
)

COMMAND = "experiment3"
# Defaults the parser shows; `experiment3.Options` holds the same (a test checks).
RUNS, DATA_SEEDS, DATASET_STEPS, CLOSED_LOOP_STEPS = 10, 1, 100_000, 12_000
MIXED_PRESET = "mixed"
TRAINING_MODES, TEST_MODES = "alternate:2-4,cued:2-4", "cued:2-4,alternate:2-4"
# The figure `--figures` writes (`analysis.mode_states.FIGURE_NAME`; a test checks).
FIGURE_NAME = "experiment3_mode_states.png"

# Experiment option -> the parsed flag (argparse dest) it comes from.
OPTION_FLAGS: dict[str, str] = {
    "runs": "runs",
    "data_seeds": "data_seeds",
    "steps": "steps",
    "closed_loop_steps": "closed_loop_steps",
    "workers": "workers",
    "scheduler": "scheduler",
    "modes": "modes",
    "test_modes": "test_modes",
    "config": "config",
    "robot": "robot",
    "seed": "seed",
    "controls": "controls",
    "sequences": "sequences",
    "short_modes": "short_modes",
    "figures": "figures",
    "states": "states",
}
# The harder tasks' sequences and short spec the help suggests (`experiment3.HARDER_SEQUENCES`
# and `SHORT_MODES`; a test checks).
HARDER_SEQUENCES, SHORT_MODES = ("ABAB", "AABB", "random", "runs"), "cued:1-2,alternate:1-2"


def options(args: argparse.Namespace) -> Any:
    """`experiment3.Options` from the parsed flags (`OPTION_FLAGS`)."""
    from robotmaze.experiments import experiment3

    values = {option: getattr(args, f) for option, f in OPTION_FLAGS.items()}
    values["sequences"] = tuple(values["sequences"])
    if values["figures"] is not None:
        values["figures"] = str(values["figures"])
    return experiment3.Options(**values)


@_reports_failed_runs
def _cmd_experiment3(args: argparse.Namespace) -> int:
    from robotmaze.experiments import engine, experiment3
    from robotmaze.experiments.report_text import format_value

    figures = [] if args.figures is None else [Path(args.figures) / FIGURE_NAME]
    _check_outputs(args, *figures)
    results = engine.execute(
        experiment3, options(args), out=args.out, rrd=args.rrd, live=_live(args)
    )
    for name, key in (("cues on ", "cued"), ("cues off", "uncued")):
        m = results[key]
        print(
            f"{name}: accuracy {format_value(m['accuracy'])}, {m['runs_at_target']} of "
            f"{m['runs']} runs at >= {results['target_accuracy']}"
        )
    for task in results["harder"]:
        print(
            f"{task['sequence']} under {task['test_modes']}: cues on "
            f"{format_value(task['cued']['accuracy'])}, cues off "
            f"{format_value(task['uncued']['accuracy'])}"
        )
    s = results["switches"]
    print(
        f"{s['total']} switches, {s['followed_within_one_loop']} followed within one loop; "
        f"{results['collision_free_runs']} of {len(results['runs'])} runs without a collision"
        f"\n{args.out}  {args.rrd}  {' '.join(str(f) for f in figures if f.exists())}  "
        f"({_seconds(results):.0f} s)"
    )
    return 0


def _add_experiment3(sub: Any) -> None:
    p = sub.add_parser(
        COMMAND,
        help="experiment 3, headless: one cued ESN alternates when no cue is lit and follows "
        "the cues when they are, switching mid-run",
        description="Experiment 3: both modes in one network. An ESN trained on a mixed "
        "tutor dataset (robotmaze generate --modes) drives alone while the cues switch off "
        "and on at loop boundaries (docs/experiment3.md).",
    )
    add_run_arguments(
        p, runs=RUNS, closed_loop_steps=CLOSED_LOOP_STEPS, runs_help="ESN seeds per dataset"
    )
    p.set_defaults(steps=DATASET_STEPS)  # The mixed preset trains on 95,000 of them.
    p.add_argument(
        "--data-seeds",
        type=positive_int,
        default=DATA_SEEDS,
        help="mixed tutor datasets, seeds from --seed on (each trains --runs ESNs)",
    )
    p.add_argument(
        "--modes",
        default=TRAINING_MODES,
        metavar="SPEC",
        help="the tutor datasets' mode spec: stretches MODE:LOOPS, MODE alternate or cued, "
        "LOOPS N or LO-HI (see `robotmaze generate --help`)",
    )
    p.add_argument(
        "--test-modes",
        default=TEST_MODES,
        metavar="SPEC",
        help="the closed loops' mode spec, drawn from each ESN seed",
    )
    add_esn_arguments(
        p,
        config=MIXED_PRESET,
        config_help=f"cued ESN preset or TOML file (default: {MIXED_PRESET}, the cued "
        "network's settings)",
    )
    p.add_argument(
        "--controls",
        action="store_true",
        help="also train and drive experiment 1's uncued ESN and experiment 2's cued ESN of "
        "each pair under the same schedules (about three times the work)",
    )
    p.add_argument(
        "--sequences",
        nargs="+",
        default=(),
        metavar="SEQ",
        help="harder tasks: drive each ESN again once per cued sequence (L/R or A/B letters, "
        f"'random', or 'runs': random runs of 3-4 equal letters), e.g. "
        f"{' '.join(HARDER_SEQUENCES)}",
    )
    p.add_argument(
        "--short-modes",
        metavar="SPEC",
        help="also drive every --sequences task under this spec (short stretches, e.g. "
        f"{SHORT_MODES})",
    )
    p.add_argument(
        "--figures",
        type=Path,
        metavar="DIR",
        help=f"write the best run's PCA by mode x next decision there ({FIGURE_NAME})",
    )
    p.add_argument(
        "--states",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="analyse every run's reservoir states: mode and decision decoding, PCA, loops "
        "after a switch (default: on; --no-states: faster, no 'mode_states')",
    )
    _add_outputs(p, COMMAND)
    p.set_defaults(func=_cmd_experiment3)


# Each adds its sub-command's parser (to the sub-parsers of `robotmaze`).
PARSERS = (_add_experiment3,)
