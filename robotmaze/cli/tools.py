"""The `robotmaze` command line.

Every sub-command runs headless. Bad input (a missing or contract-breaking robot file,
an invalid sequence, a bad number) ends with one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from robotmaze.errors import UsageError

EXIT_USAGE = 2


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {value}")
    return value


def _npz_path(text: str) -> Path:
    path = Path(text)
    if path.suffix != ".npz":
        raise argparse.ArgumentTypeError(f"must end in .npz, got {text!r}")
    return path


def _cmd_rollout(args: argparse.Namespace) -> int:
    from robotmaze.control import rollout
    from robotmaze.control.tutor import BraitenbergTutor
    from robotmaze.files import write_json
    from robotmaze.recording import rollout_log as recording
    from robotmaze.world.itinerary import resolve_sequence
    from robotmaze.world.task import CONTROL_TIMESTEP_S, load

    sequence = resolve_sequence(args.sequence, args.seed)
    if args.controller == "esn":
        from robotmaze.control.esn_policy import EsnPolicy
        from robotmaze.reservoir.esn import Esn

        if not args.model:
            raise UsageError("--controller esn needs --model PATH (from `robotmaze train`)")
        model = Esn.load(args.model)
        start = model.metadata.get("extra", {}).get("closed_loop_start")
        env = load(
            args.robot,
            seed=args.seed,
            time_limit=float("inf"),
            cues=model.config.n_inputs == 10,
            sequence=sequence,
            start=tuple(start) if start else None,
            perturb=args.perturb,
        )
        policy = EsnPolicy(model, env.task.robot, CONTROL_TIMESTEP_S)
        tutor_walls = False
    else:
        env = load(
            args.robot,
            seed=args.seed,
            time_limit=float("inf"),
            tutor_walls=args.tutor_walls,
            sequence=sequence,
            perturb=args.perturb,
        )
        policy = BraitenbergTutor(
            env.task.robot,
            CONTROL_TIMESTEP_S,
            heading_noise_rad=args.heading_noise,
            random=np.random.default_rng(args.seed),
        )
        tutor_walls = args.tutor_walls
    log = rollout.run(env, policy, args.steps, progress=not args.quiet, description=args.controller)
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
    rrd = Path(args.rrd or f"recordings/{args.controller}.rrd")
    recording.write_rollout(
        rrd,
        env.task.layout,
        log,
        recording_name=f"{args.controller} on {env.task.robot.name}",
        description=_describe(summary),
    )
    summary_path = Path(args.summary) if args.summary else rrd.with_suffix(".json")
    write_json(summary_path, summary)
    accuracy = summary["sequence_accuracy"]
    print(
        f"{summary['steps']} steps, {summary['collisions']} collisions, "
        f"{len(summary['decisions'])} loops: {summary['decisions'] or '-'}\n"
        f"requested {summary['requested'] or '-'}: sequence accuracy "
        f"{'-' if accuracy is None else f'{accuracy:.2f}'} over "
        f"{len(summary['decisions_taken'])} decisions\n"
        f"recording: {rrd}  (open with: rerun {rrd})\nsummary:   {summary_path}"
    )
    return 0


def _describe(summary: dict) -> str:
    rows = "\n".join(f"| {k} | {v} |" for k, v in summary.items() if k != "decision_steps")
    return (
        f"# robotmaze rollout: {summary['controller']} on {summary['robot']}\n\n"
        "The robot drives the figure-eight maze (MuJoCo physics). Left: the map with the "
        "robot, its 8 rangefinder rays and the tutor walls while they are on; right: the "
        "sensor values, wheel commands and headings on the `step` timeline. "
        "L = top loop, R = bottom loop.\n\n| key | value |\n|---|---|\n" + rows + "\n"
    )


def _cmd_generate(args: argparse.Namespace) -> int:
    from robotmaze.learning import dataset
    from robotmaze.world.itinerary import resolve_sequence

    out = args.out
    data, _ = dataset.generate(
        args.robot,
        sequence=resolve_sequence(args.sequence, args.seed),
        steps=args.steps,
        seed=args.seed,
        heading_noise_rad=args.heading_noise,
        perturb=args.perturb,
        progress=not args.quiet,
    )
    sha = data.save(out)
    meta = data.metadata
    print(
        f"{data.steps} steps on {meta['robot']}, sequence {meta['sequence']}: "
        f"{len(meta['decisions'])} decisions, {len(data.stem_passes)} stem passes, "
        f"{meta['collisions']} collisions\n{out}  sha256 {sha}"
    )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from robotmaze.files import write_json
    from robotmaze.learning import training

    out = args.out
    model, result = training.train_file(args.data, args.config, args.seed)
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
    write_json(out.with_suffix(".json"), report)
    m = result["metrics"]
    print(
        f"open loop on {result['test_steps']} held-out steps: NRMSE {m['nrmse']:.4f} "
        f"(range), {m['nrmse_std']:.4f} (std), R2 {m['r2']:.4f}; "
        f"fit {result['timings']['fit_seconds']:.1f} s\n{out}  (+ {out.with_suffix('.json')})"
    )
    return 0


def _cmd_analyse(args: argparse.Namespace) -> int:
    from robotmaze.analysis import reservoir_analysis as analysis

    results = analysis.analyse(
        args.model,
        steps=args.steps,
        rrd=args.rrd,
        out=args.out,
        figures_dir=args.figures,
        robot=args.robot,
        seed=args.seed,
        progress=not args.quiet,
    )
    d, p = results["decoding"], results["pca"]
    print(
        f"next decision decoded from reservoir states: SVM {d['svm_states']:.2f}, "
        f"KNN {d['knn_states']:.2f}; from the 8 sensors: SVM {d['svm_sensors']:.2f}, "
        f"KNN {d['knn_sensors']:.2f} ({d['samples']} stem states, split by loop)\n"
        f"decodable {d['decodable_after_steps']} steps after the previous decision; "
        f"PCA explained variance {[round(v, 3) for v in p['explained_variance'][:3]]}, "
        f"PC1-PC2 linear separability {p['separability']['pc12_linear_accuracy']:.3f}\n"
        f"{args.out}" + (f"  {args.rrd}" if args.rrd else "")
    )
    return 0


def _cmd_check_robot(args: argparse.Namespace) -> int:
    from robotmaze.world.robot import check_robot

    params = check_robot(args.robot)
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


def _cmd_study(args: argparse.Namespace) -> int:
    import dataclasses

    from robotmaze.experiments import study
    from robotmaze.learning.dataset import Dataset

    size = study.SIZES["full" if args.full else "quick"]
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
        robot=args.robot,
        data=Dataset.load(args.data) if args.data else None,
        cued_data=Dataset.load(args.cued_data) if args.cued_data else None,
        uncued_config=args.uncued_config,
        cued_config=args.cued_config,
        out=args.out,
        rrd=args.rrd,
        figures_dir=args.figures,
        progress=not args.quiet,
    )
    print()
    for row in report["rows"]:
        print(f"{row['result']}:\n  paper: {row['paper']}\n  ours:  {row['ours']}")
    print(f"\nreport: {args.out} and {Path(args.out).with_suffix('.md')}\n"
          f"recording: {args.rrd}  (open with: rerun {args.rrd})")  # fmt: skip
    return 0


def dataset_defaults() -> dict[str, float]:
    """Defaults of `robotmaze generate`, from the dataset module."""
    from robotmaze.learning import dataset

    return {"steps": dataset.DEFAULT_STEPS, "heading_noise_rad": dataset.DEFAULT_HEADING_NOISE_RAD}


def _add_world_arguments(p: argparse.ArgumentParser) -> None:
    """The robot, the tutor walls' sequence, perturbations and the progress bar."""
    p.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    p.add_argument(
        "--sequence",
        default="RL",
        help="loops requested, repeated: L/R or A/B letters (A = L = top loop), or 'random' "
        "for 64 random letters drawn from --seed; the tutor walls force them and, for a cued "
        "ESN, the cues ask for them",
    )
    p.add_argument(
        "--perturb",
        help="robot perturbations, e.g. friction=0.5,mass=1.5,sensor_noise=0.02,"
        "wheel_gain=0.9,sensor_angle_deg=3 (see robotmaze/variations.py)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robotmaze",
        description="A physically simulated reproduction of 'From implicit learning to "
        "explicit representations' (reservoir computing in an 8-maze).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("rollout", help="drive the robot headless; write a .rrd and a summary")
    p.add_argument(
        "--controller",
        choices=["tutor", "esn"],
        default="tutor",
        help="the Braitenberg tutor (with tutor walls) or a trained ESN (without them)",
    )
    p.add_argument("--model", help="ESN model .npz (from `robotmaze train`) for --controller esn")
    p.add_argument("--steps", type=_positive_int, default=10_000, help="control steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rrd", help="recording path (default recordings/CONTROLLER.rrd)")
    p.add_argument("--summary", help="JSON summary path (default: the .rrd path with .json)")
    p.add_argument(
        "--tutor-walls",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="switch tutor walls on (default) or let the tutor drive without them",
    )
    p.add_argument(
        "--heading-noise",
        type=float,
        default=0.0,
        help="std of noise on the heading sent to the wheels each step [rad]",
    )
    _add_world_arguments(p)
    p.set_defaults(func=_cmd_rollout)

    p = sub.add_parser("generate", help="record a tutor dataset (.npz) for training an ESN")
    p.add_argument("--steps", type=_positive_int, default=dataset_defaults()["steps"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--heading-noise",
        type=float,
        default=dataset_defaults()["heading_noise_rad"],
        help="std of noise on the heading sent to the wheels each step [rad]",
    )
    p.add_argument("--out", required=True, type=_npz_path, help="output .npz path")
    _add_world_arguments(p)
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("train", help="train an ESN on a tutor dataset; print open-loop scores")
    p.add_argument("--data", required=True, help="dataset .npz from `robotmaze generate`")
    p.add_argument(
        "--config",
        default="uncued_physics",
        help="preset (uncued_physics: tuned for the physical maze, the default; cued_physics: "
        "its cued twin for experiment 2; uncued, cued: the paper's table; uncued_code: the "
        "authors' code) or a TOML file",
    )
    p.add_argument("--seed", type=int, default=0, help="decides every reservoir matrix")
    p.add_argument(
        "--out", required=True, type=_npz_path, help="model .npz path (a .json report beside it)"
    )
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "analyse", help="PCA of the reservoir and decoding of the next decision (closed loop)"
    )
    p.add_argument("--model", required=True, help="ESN model .npz from `robotmaze train`")
    p.add_argument("--steps", type=_positive_int, default=7_200, help="closed-loop steps")
    p.add_argument("--rrd", help="also write a Rerun recording here")
    p.add_argument("--out", default="results/analysis.json", help="results JSON path")
    p.add_argument("--figures", default="results", help="folder for the PNG figures")
    p.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_analyse)

    p = sub.add_parser(
        "study",
        help="the whole study: tutor data, experiments 1 and 2, the reservoir analysis; "
        "one report against the paper and one recording",
    )
    size = p.add_mutually_exclusive_group()
    size.add_argument(
        "--quick",
        action="store_true",
        help="4 uncued and 2 cued ESNs, a few minutes on 2 cores (the default)",
    )
    size.add_argument("--full", action="store_true", help="the paper's 50 runs of each")
    p.add_argument("--seed", type=int, default=0, help="decides every random choice")
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    p.add_argument("--robot", help="robot name or MJCF path (default: reference)")
    p.add_argument("--out", default="results/study.json", help="report JSON (and .md beside)")
    p.add_argument("--rrd", default="recordings/study.rrd", help="recording path")
    p.add_argument("--figures", default="results/study", help="folder for the PNG figures")
    p.add_argument("--data", help="uncued tutor dataset .npz to use instead of generating")
    p.add_argument("--cued-data", help="cued tutor dataset .npz to use instead of generating")
    p.add_argument("--uncued-config", default="uncued_physics", help="uncued ESN preset or TOML")
    p.add_argument("--cued-config", default="cued_physics", help="cued ESN preset or TOML")
    p.add_argument("--steps", type=_positive_int, help="override: tutor dataset length")
    p.add_argument("--runs", type=_positive_int, help="override: uncued ESN runs")
    p.add_argument("--cued-runs", type=_positive_int, help="override: cued ESN runs")
    p.add_argument(
        "--closed-loop-steps", type=_positive_int, help="override: closed-loop steps per run"
    )
    p.add_argument(
        "--analysis-steps", type=_positive_int, help="override: steps of the reservoir analysis"
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("check-robot", help="check a robot file against the robot contract")
    p.add_argument("robot", help="robot name or MJCF path")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.set_defaults(func=_cmd_check_robot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `robotmaze` console script."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except UsageError as error:
        print(f"robotmaze {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"robotmaze {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
