"""The tool commands: `rollout`, `generate`, `train`, `analyse` and `check-robot`.

Each command imports what it needs when it runs (MuJoCo for all, ReservoirPy, Rerun,
scikit-learn and Matplotlib only where used): `check-robot` loads no ESN, no Rerun and no
analysis.
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path
from typing import Any

from robotmaze.cli import defaults, signals_held
from robotmaze.cli.arguments import (
    ROBOT_HELP,
    add_controller_arguments,
    add_tutor_arguments,
    add_world_arguments,
    noise_rad,
    non_negative_int,
    npz_path,
    seed,
    steps,
)
from robotmaze.errors import UsageError
from robotmaze.recording import live_flags

# The simulation, the ESN, Rerun and the analysis are imported inside the commands that
# use them, so that building the parsers (`robotmaze --help`) loads none of them.


def _rollout_env(args: argparse.Namespace) -> tuple[Any, Any, bool]:
    """The environment, the policy and whether tutor walls are on, from the flags."""
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.control.esn_policy import load_esn_policy
        from robotmaze.control.tutor import BraitenbergTutor
        from robotmaze.world.itinerary import resolve_sequence
        from robotmaze.world.task import load

    sequence = resolve_sequence(args.sequence, args.seed)
    if args.controller == "esn":
        if not args.model:
            raise UsageError("--controller esn needs --model PATH (from `robotmaze train`)")
        env, policy = load_esn_policy(
            args.model, args.robot, seed=args.seed, sequence=sequence, perturb=args.perturb
        )
        return env, policy, False
    env = load(
        args.robot,
        seed=args.seed,
        time_limit=float("inf"),
        tutor_walls=args.tutor_walls,
        sequence=sequence,
        perturb=args.perturb,
    )
    policy = BraitenbergTutor.for_env(env, heading_noise_rad=args.heading_noise, seed=args.seed)
    return env, policy, args.tutor_walls


def _cmd_rollout(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.control import posed_rollout, rollout
        from robotmaze.control.console import rollout_lines
        from robotmaze.files import check_outputs, published_together, write_result
        from robotmaze.recording import rollout_log as recording
        from robotmaze.recording import streams
        from robotmaze.world.robot import resolve

    rrd = Path(args.rrd or f"recordings/{args.controller}.rrd")
    summary_path = Path(args.summary) if args.summary else rrd.with_suffix(".json")
    check_outputs(rrd, summary_path, inputs=[args.model, resolve(args.robot)])
    live = streams.Live.from_args(args)
    streams.check_live(live)
    env, policy, tutor_walls = _rollout_env(args)
    log = posed_rollout.run(
        env, policy, args.steps, progress=not args.quiet, description=args.controller
    )
    if args.controller == "esn":
        log.series["esn/heading"] = log.heading_command.copy()
    summary = rollout.summarize(
        env,
        log,
        controller=args.controller,
        seed=args.seed,
        tutor_walls=tutor_walls,
        model=args.model,
        perturbations=env.task.perturbations.to_dict(),
    )
    with published_together():  # The recording and its summary, or neither.
        recording.write_rollout(
            rrd,
            env.task.layout,
            log,
            recording_name=f"{args.controller} on {env.task.robot.name}",
            description=_describe(summary),
            model=env.physics.model.ptr,
            live=live,
        )
        write_result(summary_path, summary)
    blown = rollout.unstable(log)
    if blown is not None:  # Saved up to there, and said in one line: exit status 2.
        raise UsageError(
            f"the physics became unstable at step {blown.step} ({blown.label}); the run "
            f"stops there: {summary_path} (first_failure_kind unstable) and {rrd}"
        )
    print(
        f"{rollout_lines(summary)}\n"
        f"recording: {rrd}  (open with: rerun {shlex.quote(str(rrd))})\nsummary:   {summary_path}"
    )
    return 0


def _describe(summary: dict) -> str:
    """The recording's description: the run's numbers first (`rollout_lines`, what the
    console printed), so that they show in the small panel without scrolling, then what the
    views show and every summary key."""
    from robotmaze.control.console import rollout_lines

    rows = "\n".join(f"| {k} | {v} |" for k, v in summary.items() if k != "decision_steps")
    numbers = "\n\n".join(rollout_lines(summary).splitlines())
    return (
        f"# robotmaze rollout: {summary['controller']} on {summary['robot']}\n\n"
        f"{numbers}\n\n"
        "The robot drives the figure-eight maze (MuJoCo physics). Left: the map with the "
        "robot, its 8 rangefinder rays and the tutor walls while they are on, and beside it "
        "the same in 3D (the MuJoCo bodies, wheels turning); right: the "
        "sensor values, wheel commands and headings on the `step` timeline. "
        "L = top loop, R = bottom loop.\n\n| key | value |\n|---|---|\n" + rows + "\n"
    )


def _cmd_generate(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.files import check_outputs
        from robotmaze.learning import dataset
        from robotmaze.world.itinerary import resolve_sequence
        from robotmaze.world.robot import resolve

    out = args.out
    check_outputs(out, inputs=[resolve(args.robot)])
    data, _ = dataset.generate(
        args.robot,
        sequence=resolve_sequence(args.sequence, args.seed),
        steps=args.steps,
        seed=args.seed,
        heading_noise_rad=args.heading_noise,
        perturb=args.perturb,
        progress=not args.quiet,
        modes=args.modes,
    )
    sha = data.save(out)
    meta = data.metadata
    asked = f"sequence {meta['sequence']}"
    if "modes" in meta:
        asked = f"modes {meta['modes']['spec']} ({len(meta['modes']['stretches'])} stretches)"
    print(
        f"{data.steps} steps on {meta['robot']}, {asked}: "
        f"{len(meta['decisions'])} decisions, {len(data.stem_passes)} stem passes, "
        f"{meta['collisions']} collisions\n{out}  sha256 {sha}"
    )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.files import check_outputs, write_result
        from robotmaze.learning import training

    out = args.out
    check_outputs(out, out.with_suffix(".json"), inputs=[args.data, args.config])
    method = {
        "method": args.method,
        "dagger_rounds": args.dagger_rounds,
        "dagger_steps": args.dagger_steps,
    }
    model, result = training.train_file(args.data, args.config, args.seed, **method)
    model.save(out, extra=result["extra"])
    report = {
        "model": str(out),
        "config": model.config.to_dict(),
        "seed": args.seed,
        "train_steps": result["train_steps"],
        "test_steps": result["test_steps"],
        "open_loop": result["metrics"],
        "timings": result["timings"],
        **{k: result["extra"][k] for k in ("data_sha256", "closed_loop_start")},
    }
    if "on_policy" in result["extra"]:  # Only after on-policy training: plain is unchanged.
        report["on_policy"] = result["extra"]["on_policy"]
    write_result(out.with_suffix(".json"), report)
    m = result["metrics"]
    print(
        f"open loop on {result['test_steps']} held-out steps: NRMSE {m['nrmse']:.4f} "
        f"(range), {m['nrmse_std']:.4f} (std), R2 {m['r2']:.4f}; "
        f"fit {result['timings']['fit_seconds']:.1f} s\n{out}  (+ {out.with_suffix('.json')})"
    )
    return 0


def figure_paths(folder: str | Path) -> list[Path]:
    """The PNG files an analysis writes into `folder` (`analysis.figures.FIGURES`), so that
    they are checked with the other outputs before any work."""
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.analysis.figures import FIGURES

    return [Path(folder) / name for name in FIGURES.values()]


def memory_figure_paths(folder: str | Path) -> list[Path]:
    """The PNG files the memory measures add in `folder` (`analysis.figures.MEMORY_FIGURES`)."""
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.analysis.figures import MEMORY_FIGURES

    return [Path(folder) / name for name in MEMORY_FIGURES.values()]


def _cmd_analyse(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        from robotmaze.experiments import analysis_pipeline as analysis
        from robotmaze.files import check_outputs
        from robotmaze.recording import streams

    # The figures go beside the results unless told otherwise (`runs/` by default).
    figures = Path(args.figures) if args.figures is not None else Path(args.out).parent
    drawn = figure_paths(figures) + (memory_figure_paths(figures) if args.memory else [])
    check_outputs(args.out, args.rrd, *drawn, inputs=[args.model])
    streams.check_live(streams.Live.from_args(args))
    memory = _memory_options(args, analysis)
    results = analysis.analyse(
        args.model,
        steps=args.steps,
        rrd=args.rrd,
        out=args.out,
        figures_dir=figures,
        robot=args.robot,
        seed=args.seed,
        progress=not args.quiet,
        live=streams.Live.from_args(args),
        memory=memory,
    )
    if results.get("not_analysed"):
        cl = results["closed_loop"]
        print(
            f"not analysed: {results['not_analysed']} (the closed loop took "
            f"{cl['decisions'] or 'no loop'} in {args.steps} steps, "
            f"{cl['collisions']} collision steps, first failure at step "
            f"{cl['first_failure_step']}: {cl['first_failure_kind']}); its rollout and "
            f"summary: {args.rrd or '-'}  {args.out}"
        )
        return 0
    d, p = results["decoding"], results["pca"]
    print(
        f"next decision decoded from reservoir states: SVM {d['svm_states']:.2f}, "
        f"KNN {d['knn_states']:.2f}; from the 8 sensors: SVM {d['svm_sensors']:.2f}, "
        f"KNN {d['knn_sensors']:.2f} ({d['samples']} stem states, split by loop)\n"
        f"decodable {d['decodable_after_steps']} steps after the previous decision; "
        f"PCA explained variance {[round(v, 3) for v in p['explained_variance'][:3]]}, "
        f"PC1-PC2 linear separability {p['separability']['pc12_linear_accuracy']:.3f}\n"
        + _memory_line(results["memory"])
        + f"{args.out}"
        + (f"  {args.rrd}" if args.rrd else "")
    )
    return 0


def _memory_options(args: argparse.Namespace, analysis: Any) -> Any:
    """The `MemoryOptions` of the flags (None with --no-memory); the lesion dataset read
    and checked against the model before any work."""
    if not args.memory:
        return None
    sizes = {
        "lesion_doses": args.lesion_doses,
        "lesion_runs": args.lesion_runs,
        "lesion_steps": args.lesion_steps,
        "transplant_runs": args.transplant_runs,
        "forced_steps": args.forced_steps,
    }
    options = {key: value for key, value in sizes.items() if value is not None}
    if args.lesion_data is not None:
        options["lesion_data"] = analysis.lesion_dataset(args.lesion_data, args.model)
    return analysis.MemoryOptions(**options)


def _memory_line(memory: dict[str, Any] | None) -> str:
    """The summary line of the memory measures ("" when skipped)."""
    if memory is None:
        return ""
    splitter = memory["splitter_fraction"]
    t = memory["transplant"]
    lesioned = ", ".join(
        f"{row['kind']} {row['dose']:.0%}{' refit' if row['refit'] else ''} "
        f"{row['alternating']}/{row['runs']}"
        for row in memory["lesion"]
    )
    return (
        f"splitter cells {'-' if splitter is None else f'{splitter:.1%}'} of the units; "
        f"transplants follow the reservoir {t['follows_reservoir']}/{t['runs']}, the body "
        f"{t['follows_body']}/{t['runs']}; alternating after lesions: {lesioned or '-'}\n"
    )


def _cmd_check_robot(args: argparse.Namespace) -> int:
    with signals_held():  # Ctrl-C waits until the imports are done.
        import numpy as np

        from robotmaze.world.robot import check_robot
        from robotmaze.world.task import load

    params = check_robot(args.robot)
    load(params.path)  # Composed with the arena and compiled, as `rollout` does.
    report = {
        "name": params.name,
        "path": str(params.path),
        "wheel_radius_m": params.wheel_radius,
        "track_width_m": params.track_width,
        "mass_kg": round(params.mass, 6),
        "sensor_angles_deg": np.degrees(params.sensor_angles).round(3).tolist(),
        "sensor_cutoffs_m": params.sensor_cutoffs.tolist(),
        "sensor_heights_m": params.sensor_heights.tolist(),
        "wheel_ctrlrange_rad_s": params.wheel_ctrlrange.tolist(),
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for key, value in report.items():
            print(f"{key:24s} {value}")
        print("ok: follows the robot contract")
    return 0


def _add_rollout(sub: Any) -> None:
    p = sub.add_parser("rollout", help="drive the robot headless; write a .rrd and a summary")
    add_controller_arguments(p, steps_help="control steps")
    live_flags.add_args(p, save_help="recording path (default recordings/CONTROLLER.rrd)")
    p.add_argument("--summary", help="JSON summary path (default: the .rrd path with .json)")
    add_tutor_arguments(p)
    add_world_arguments(p)
    p.set_defaults(func=_cmd_rollout)


def _add_generate(sub: Any) -> None:
    p = sub.add_parser("generate", help="record a tutor dataset (.npz) for training an ESN")
    p.add_argument("--steps", type=steps, default=defaults.DATASET_STEPS)
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument(
        "--heading-noise",
        type=noise_rad,
        default=defaults.DATASET_HEADING_NOISE_RAD,
        help="std of noise on the heading sent to the wheels each step [rad]",
    )
    p.add_argument("--out", required=True, type=npz_path, help="output .npz path")
    p.add_argument(
        "--modes",
        metavar="SPEC",
        help="mix the two modes instead of --sequence: comma-separated stretches MODE:LOOPS, "
        "MODE 'alternate' (cues off, the walls force the loop other than the one taken "
        "last) or 'cued' (random letters, the cue band shows each), LOOPS N or LO-HI drawn "
        "from --seed; the stretches follow in order, repeated. E.g. alternate:2-4,cued:2-4 "
        "(docs/experiment3.md); the schedule is stored in the dataset's metadata",
    )
    add_world_arguments(p)
    p.set_defaults(func=_cmd_generate)


def _add_train(sub: Any) -> None:
    p = sub.add_parser("train", help="train an ESN on a tutor dataset; print open-loop scores")
    p.add_argument("--data", required=True, help="dataset .npz from `robotmaze generate`")
    p.add_argument(
        "--config",
        default=defaults.DEFAULT_UNCUED_PRESET,
        help="preset (uncued_blend, the default: leak 0.1 and the heading_and_turn target, "
        "the physical maze's best (issue 12); uncued_physics: the paper's plain cloning of "
        "the unwrapped heading, tuned for physics; cued_physics: its cued twin for "
        "experiment 2; uncued_dagger: leak 0.1, (cos, sin) target and on-policy training; "
        "uncued, cued: the paper's table; uncued_code: the authors' code) or a TOML file",
    )
    p.add_argument("--seed", type=seed, default=0, help="decides every reservoir matrix")
    p.add_argument(
        "--method",
        choices=defaults.TRAINING_METHODS,
        help="plain: ridge on the tutor data (the paper's cloning); dagger: then on-policy "
        "rounds, the tutor labelling the ESN's own closed loop (default: the config's "
        "`training`, plain for every preset but uncued_dagger)",
    )
    p.add_argument(
        "--dagger-rounds",
        type=non_negative_int,
        help="on-policy rounds (default: the config's dagger_rounds, 3)",
    )
    p.add_argument(
        "--dagger-steps",
        type=steps,
        help="closed-loop steps per on-policy round (default: the config's dagger_steps, 8000)",
    )
    p.add_argument(
        "--out", required=True, type=npz_path, help="model .npz path (a .json report beside it)"
    )
    p.set_defaults(func=_cmd_train)


def _add_analyse(sub: Any) -> None:
    p = sub.add_parser(
        "analyse", help="PCA of the reservoir and decoding of the next decision (closed loop)"
    )
    p.add_argument("--model", required=True, help="ESN model .npz from `robotmaze train`")
    p.add_argument("--steps", type=steps, default=defaults.ANALYSIS_STEPS, help="closed-loop steps")
    live_flags.add_args(p, save_help="also write a Rerun recording here")
    p.add_argument("--out", default="runs/analysis.json", help="results JSON path")
    p.add_argument("--figures", help="folder for the PNG figures (default: --out's folder)")
    p.add_argument("--robot", help=f"{ROBOT_HELP} (default: reference)")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    memory = p.add_argument_group(
        "where the memory lives",
        "splitter cells, lesions, state transplants and the body's signal (the lesion and "
        "transplant runs are closed loops of their own: size them here)",
    )
    memory.add_argument(
        "--memory",
        action=argparse.BooleanOptionalAction,
        default=True,
        help='measure them (default: on; --no-memory writes "memory": null)',
    )
    memory.add_argument(
        "--lesion-doses",
        type=_fractions,
        help="fractions of the units silenced, comma-separated, e.g. 0,0.02,0.05,0.1,0.2,0.4 "
        f"(default: {','.join(map(str, defaults.LESION_DOSES))})",
    )
    memory.add_argument(
        "--lesion-runs",
        type=non_negative_int,
        help=f"closed loops per lesion (default: {defaults.LESION_RUNS}; 0: none)",
    )
    memory.add_argument(
        "--lesion-steps",
        type=steps,
        help=f"steps of each lesion run (default: {defaults.LESION_STEPS})",
    )
    memory.add_argument(
        "--lesion-data",
        help="the model's tutor dataset .npz: each lesion is then also refitted on it "
        "(a reservoir run over the training steps per lesion)",
    )
    memory.add_argument(
        "--transplant-runs",
        type=non_negative_int,
        help=f"passages transplanted, 4 closed loops each (default: {defaults.TRANSPLANT_RUNS}; "
        "0: none)",
    )
    memory.add_argument(
        "--forced-steps",
        type=non_negative_int,
        help="tutor steps forced through RRLL whose sensors drive the reservoir open loop, "
        "for prospective and retrospective cells (default: 0, none; about 3500 per crossing of "
        "each kind: ~30000 for 9 of each, fewer give the ANCOVA little power at p < 1e-4)",
    )
    p.set_defaults(func=_cmd_analyse)


def _fractions(text: str) -> tuple[float, ...]:
    """Comma-separated fractions in [0, 1] (`--lesion-doses`)."""
    try:
        values = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected fractions like 0,0.1,0.4, got {text!r}"
        ) from None
    if not values or any(not 0.0 <= v <= 1.0 for v in values):
        raise argparse.ArgumentTypeError(f"expected fractions in [0, 1], got {text!r}")
    return values


def _add_check_robot(sub: Any) -> None:
    p = sub.add_parser("check-robot", help="check a robot file against the robot contract")
    p.add_argument("robot", help=ROBOT_HELP)
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.set_defaults(func=_cmd_check_robot)


# Each adds its sub-command's parser (to the sub-parsers of `robotmaze`).
PARSERS = (_add_rollout, _add_generate, _add_train, _add_analyse, _add_check_robot)
