"""Experiment 2: with cues the rule becomes explicit, and a cued ESN follows any sequence.

The tutor walls force a random training sequence of loops (repeats and alternations alike,
so the cue, not the history, predicts the next loop) while the cue of the loop about to be
taken is lit in the stem band. For each seed a cued ESN is trained on those data and an
uncued one on the plain alternation (experiment 1); both then drive alone from where
training ended while the task lights the cue for the next letter of each requested
sequence. The cued ESN should follow every sequence, also random ones it never saw; the
uncued one, blind to the cues, keeps alternating (the negative control).

`scripts/experiment2.py` is the command line; `results/experiment2.json` keeps the keys of
`summarize` (`open_loop.*`, `sequences.{SEQ}.accuracy`, `uncued_control.{SEQ}.accuracy`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from robotmaze.experiments.experiment1 import drive
from robotmaze.learning.dataset import Dataset
from robotmaze.reservoir import esn
from robotmaze.world.itinerary import LEFT, RANDOM, parse_sequence, random_sequence
from robotmaze.world.trajectory import Trajectory

PAPER_SEQUENCES = ("ABAB", "AABB", "AABAABBBABBAABAB")  # The paper's figure 7 and text.
DEFAULT_SEQUENCES = (*PAPER_SEQUENCES, RANDOM)
DEFAULT_CONTROL_SEQUENCES = ("AABB", RANDOM)
CUED_CONFIG = "cued_physics"
UNCUED_CONFIG = "uncued_physics"
PAPER_OPEN_LOOP = {
    "nrmse": {"mean": 0.0050, "var": 1.2e-7},
    "r2": {"mean": 0.9997, "var": 2.0e-9},
}
# SeedSequence stream keys: the training sequence and the test sequences come from
# different streams of the same seed, so a test sequence is never the training one.
_TRAINING_STREAM, _TEST_STREAM = 1, 2


def training_sequence(seed: int) -> str:
    """The random loop sequence the tutor walls force in the cued dataset of `seed`."""
    return random_sequence(np.random.SeedSequence([seed, _TRAINING_STREAM]))


def requested_sequence(name: str, run_seed: int) -> str:
    """The L/R letters a sequence name stands for: the letters themselves, or for
    "random" a fresh random sequence drawn from the run's seed."""
    if name.strip().lower() == RANDOM:
        return random_sequence(np.random.SeedSequence([run_seed, _TEST_STREAM]))
    return parse_sequence(name)


def check_sequences(names: Sequence[str]) -> list[str]:
    """The names, validated (letters L/R/A/B, or "random"), duplicates removed.

    Raises:
      UsageError: on an invalid sequence string.
    """
    unique = list(dict.fromkeys(names))
    for name in unique:
        requested_sequence(name, 0)
    return unique


def requested_series(trajectory: Trajectory, sequence: str) -> np.ndarray:
    """(T,) the requested letter at every step as +1 (L, top) or -1 (R, bottom)."""
    letters = np.array([1.0 if c == LEFT else -1.0 for c in sequence])
    decided = np.zeros(trajectory.steps, np.int64)
    for event in trajectory.events:
        if event.kind == "decision":
            decided[event.step + 1 :] += 1
    return letters[decided % len(letters)]


@dataclasses.dataclass
class RunResult:
    """One seed: the cued ESN's open-loop scores and, per requested sequence, the closed-loop
    summaries of the cued ESN and of the uncued control (and, with `keep`, the rollouts)."""

    seed: int
    open_loop: dict[str, float]
    cued: dict[str, dict[str, Any]]
    uncued: dict[str, dict[str, Any]]
    timings: dict[str, float]
    trajectories: dict[str, Trajectory] = dataclasses.field(default_factory=dict)


def follow(
    model: esn.Esn,
    start: Sequence[float],
    names: Sequence[str],
    seed: int,
    steps: int,
    *,
    robot: str | None,
    perturb: str | None,
    keep: bool,
    prefix: str,
    trajectories: dict[str, Trajectory],
) -> dict[str, dict[str, Any]]:
    """Drives `model` once per sequence, each from the same checkpoint (independent runs)."""
    checkpoint = model.checkpoint()
    summaries = {}
    for name in names:
        model.restore(checkpoint)
        sequence = requested_sequence(name, seed)
        summary, log = drive(
            model, start, steps, robot=robot, perturb=perturb, seed=seed, sequence=sequence
        )
        summary["follows"] = bool(
            summary["sequence_accuracy"] == 1.0
            and summary["collisions"] == 0
            and summary["off_course"] == 0
        )
        summaries[name] = summary
        if keep:
            log.series["requested"] = requested_series(log, sequence)
            trajectories[f"{prefix}/{name}"] = log
    model.restore(checkpoint)
    return summaries


def run_seed(
    cued_data: Dataset,
    uncued_data: Dataset | None,
    seed: int,
    steps: int,
    *,
    sequences: Sequence[str] = DEFAULT_SEQUENCES,
    control_sequences: Sequence[str] = DEFAULT_CONTROL_SEQUENCES,
    cued_config: esn.EsnConfig | None = None,
    uncued_config: esn.EsnConfig | None = None,
    robot: str | None = None,
    perturb: str | None = None,
    keep: bool = False,
) -> RunResult:
    """Trains the cued ESN (and, given `uncued_data`, the uncued control) with `seed` and
    lets each drive `steps` steps per requested sequence."""
    from robotmaze.learning.training import train

    started = time.perf_counter()
    cued_config = cued_config or esn.load_config(CUED_CONFIG)
    model, result = train(cued_data, cued_config, seed)
    trajectories: dict[str, Trajectory] = {}
    options = {"robot": robot, "perturb": perturb, "keep": keep, "trajectories": trajectories}
    start = result["extra"]["closed_loop_start"]
    cued = follow(model, start, sequences, seed, steps, prefix="cued", **options)
    cued_done = time.perf_counter()
    uncued: dict[str, dict[str, Any]] = {}
    if uncued_data is not None and control_sequences:
        control, control_result = train(
            uncued_data, uncued_config or esn.load_config(UNCUED_CONFIG), seed
        )
        start = control_result["extra"]["closed_loop_start"]
        uncued = follow(control, start, control_sequences, seed, steps, prefix="uncued", **options)
    return RunResult(
        seed=seed,
        open_loop=result["metrics"],
        cued=cued,
        uncued=uncued,
        timings={
            "fit_s": result["timings"]["fit_seconds"],
            "cued_s": cued_done - started,
            "uncued_s": time.perf_counter() - cued_done,
            "total_s": time.perf_counter() - started,
        },
        trajectories=trajectories,
    )


def _mean_var(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    return {"mean": float(array.mean()), "var": float(array.var())}


def sequence_table(per_run: Sequence[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """name -> accuracy (mean over runs) and the per-run facts behind it."""
    table = {}
    for name in per_run[0] if per_run else ():
        summaries = [run[name] for run in per_run]
        accuracies = [s["sequence_accuracy"] for s in summaries]
        scored = [a for a in accuracies if a is not None]
        table[name] = {
            "accuracy": float(np.mean(scored)) if scored else None,
            "accuracy_per_run": accuracies,
            "followed_runs": sum(s["follows"] for s in summaries),
            "runs": len(summaries),
            "decisions_per_run": [len(s["decisions_taken"]) for s in summaries],
            "requested": [s["requested"] for s in summaries],
            "decisions": [s["decisions_taken"] for s in summaries],
            "collisions": [s["collisions"] for s in summaries],
            "off_course": [s["off_course"] for s in summaries],
            "alternation_accuracy": [s["alternation_accuracy"] for s in summaries],
        }
    return table


def summarize(
    runs: Sequence[RunResult],
    config: esn.EsnConfig,
    cued_data: Dataset,
    uncued_data: Dataset | None,
    timings: dict[str, float],
) -> dict[str, Any]:
    """The results JSON: the cued open-loop table, sequence accuracies, the control."""
    keys = ("nrmse", "nrmse_std", "r2", "heading_rmse_rad")
    return {
        "open_loop": {
            **{key: _mean_var([r.open_loop[key] for r in runs]) for key in keys},
            "measured_on": "the readout's outputs: (cos, sin) of the heading"
            if config.target == "heading_vector"
            else "the unwrapped heading",
            "paper": PAPER_OPEN_LOOP,
        },
        "sequences": sequence_table([r.cued for r in runs]),
        "uncued_control": sequence_table([r.uncued for r in runs]),
        "steps": runs[0].cued[next(iter(runs[0].cued))]["steps"] if runs else 0,
        "training_sequence": cued_data.metadata["sequence"],
        "config": config.to_dict(),
        "seeds": [r.seed for r in runs],
        "data": {
            "cued": cued_data.metadata,
            "uncued": uncued_data.metadata if uncued_data is not None else None,
        },
        "timings": {
            **timings,
            "per_run_mean_s": {
                key: float(np.mean([r.timings[key] for r in runs])) for key in runs[0].timings
            },
        },
    }


def score(run: RunResult) -> tuple:
    """Orders runs from worst to best: sequences followed, mean accuracy, then NRMSE."""
    accuracies = [s["sequence_accuracy"] or 0.0 for s in run.cued.values()]
    followed = sum(s["follows"] for s in run.cued.values())
    return (followed, float(np.mean(accuracies)), -run.open_loop["nrmse"])


def format_accuracy(value: float | None) -> str:
    """An accuracy for a table: three decimals, or '-' when there was no decision."""
    return "-" if value is None else f"{value:.3f}"


def markdown_table(results: dict[str, Any]) -> str:
    """The open-loop table beside the paper's, and the sequence accuracies, cued and not."""
    ol = results["open_loop"]
    runs = len(results["seeds"])
    rows = [
        "| | NRMSE (range) | NRMSE (std) | R2 | heading RMSE [rad] |",
        "|---|---|---|---|---|",
        f"| ours, mean over {runs} runs | {ol['nrmse']['mean']:.4f} | "
        f"{ol['nrmse_std']['mean']:.4f} | {ol['r2']['mean']:.4f} | "
        f"{ol['heading_rmse_rad']['mean']:.4f} |",
        f"| ours, variance | {ol['nrmse']['var']:.2e} | {ol['nrmse_std']['var']:.2e} | "
        f"{ol['r2']['var']:.2e} | {ol['heading_rmse_rad']['var']:.2e} |",
        "| paper, mean over 50 runs | 0.0050 | - | 0.9997 | - |",
        "| paper, variance | 1.2e-07 | - | 2.0e-09 | - |",
    ]
    lines = [
        "# Experiment 2: open loop (cued ESN)",
        "",
        *rows,
        "",
        f"Measured on {ol['measured_on']}; the paper's on the unwrapped heading.",
        "",
        f"# Closed loop: requested sequences, {results['steps']} steps per run",
        "",
        "| requested | cued ESN: accuracy | runs followed | uncued control: accuracy | "
        "runs followed | uncued: alternation |",
        "|---|---|---|---|---|---|",
    ]
    control = results["uncued_control"]
    for name, cued in results["sequences"].items():
        other = control.get(name)
        if other:
            scored = [a for a in other["alternation_accuracy"] if a is not None]
            alternation = float(np.mean(scored)) if scored else None
            rest = (
                f"{format_accuracy(other['accuracy'])} | {other['followed_runs']} of "
                f"{other['runs']} | {format_accuracy(alternation)} |"
            )
        else:
            rest = "not run | - | - |"
        lines.append(
            f"| {name} | {format_accuracy(cued['accuracy'])} | {cued['followed_runs']} of "
            f"{cued['runs']} | " + rest
        )
    lines += [
        "",
        "Accuracy: the fraction of decisions that took the requested loop (mean over runs). "
        "A run *follows* a sequence when every decision matches, with no collision and no "
        "off-course move. Alternation: the fraction of consecutive decisions that differ. "
        "`random`: a fresh random sequence per run, drawn from a seed stream the training "
        "sequence does not use.",
        "",
        f"Training sequence (tutor walls, repeated): `{results['training_sequence']}`",
        "",
    ]
    return "\n".join(lines)


def log_runs(
    rec: Any,
    layout: Any,
    trajectories: dict[str, Trajectory],
    summaries: dict[str, dict[str, dict[str, Any]]],
    root: str = "",
) -> None:
    """Logs rollouts keyed "cued/SEQ" or "uncued/SEQ" under `root`, each described by its
    summary (`summaries[kind][SEQ]`): what was requested, what was taken."""
    from robotmaze.recording import rollout_log as recording

    for key, trajectory in trajectories.items():
        kind, name = key.split("/")
        summary = summaries[kind][name]
        recording.log_rollout(
            rec, layout, trajectory, prefix="/".join(p for p in (root, key) if p),
            description=f"# {kind} ESN, requested {name}\n\n"
            f"Requested `{summary['requested']}`, taken `{summary['decisions_taken']}`: "
            f"accuracy {format_accuracy(summary['sequence_accuracy'])}, collisions "
            f"{summary['collisions']}.",
        )  # fmt: skip


def write_recording(path: str, layout: Any, run: RunResult, results: dict[str, Any]) -> None:
    """`recordings/experiment2.rrd`: the paper's figure 7 (x and y over time for ABAB and a
    random sequence) beside the map with the cue band lit, the uncued control next to the
    cued ESN on AABB, and the results table, each in its own tab."""
    import rerun as rr
    import rerun.blueprint as rrb

    from robotmaze.recording import rollout_log as recording

    def pair(names: Sequence[str], title: str) -> rrb.Container | None:
        present = [n for n in names if n in run.trajectories]
        if not present:
            return None
        return rrb.Horizontal(
            *(recording.sequence_view(n, maze_size=layout.size, name=n) for n in present),
            name=title,
        )

    tabs = [
        pair(["cued/ABAB", f"cued/{RANDOM}"], "cued ESN: ABAB and random (figure 7)"),
        pair(["cued/AABB", "uncued/AABB"], "AABB: cued ESN vs uncued control"),
        pair(
            [f"cued/{n}" for n in results["sequences"] if n not in ("ABAB", RANDOM, "AABB")],
            "cued ESN: other sequences",
        ),
        rrb.TextDocumentView(name="results", origin="/results"),
    ]
    with recording.recording_file(
        path,
        recording.blueprint(*(t for t in tabs if t is not None)),
        recording_name="experiment 2",
    ) as rec:
        log_runs(rec, layout, run.trajectories, {"cued": run.cued, "uncued": run.uncued})
        rec.log(
            "results",
            rr.TextDocument(markdown_table(results), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
