"""The whole study in one run: both experiments and the reservoir analysis, one report.

`robotmaze study` runs, on the embedded defaults (the reference robot, the tuned presets):

1. the tutor datasets: the plain alternation (experiment 1) and the cued one, whose tutor
   walls force a random sequence while the cue of the next loop is lit (experiment 2);
2. experiment 1: uncued ESNs (`uncued_physics`), open loop and closed loop, each also
   asked for the sequences of the negative control (it cannot see the cues);
3. the reservoir analysis of the best uncued run: PCA and decoding of the next decision;
4. experiment 2: cued ESNs (`cued_physics`) on the requested sequences;

and writes `results/study.json`, `results/study.md` (every row of the paper's results
table beside ours, with what differs and why we think so), the analysis figures in
`results/study/`, and `recordings/study.rrd`, whose default blueprint has one tab per
experiment and one for the report.

Sizes: "quick" (a few minutes on 2 cores: 4 uncued and 2 cued runs) and "full" (the
paper's 50 runs of each). Every random choice flows from `seed`.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.errors import UsageError
from robotmaze.experiments import experiment1, experiment2
from robotmaze.learning.dataset import Dataset
from robotmaze.reservoir import esn
from robotmaze.world.itinerary import RANDOM
from robotmaze.world.trajectory import Trajectory


@dataclasses.dataclass(frozen=True)
class StudySize:
    """How much of the study to run.

    Attributes:
      name: "quick", "full" or "custom".
      steps: length of each tutor dataset [control steps].
      uncued_runs, cued_runs: ESN seeds of experiments 1 and 2.
      closed_loop_steps: steps each ESN drives alone, per requested sequence.
      analysis_steps: closed-loop steps of the reservoir analysis.
    """

    name: str
    steps: int
    uncued_runs: int
    cued_runs: int
    closed_loop_steps: int
    analysis_steps: int

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self)[1:]:
            if getattr(self, field.name) < 1:
                raise UsageError(
                    f"study {field.name} must be >= 1, got {getattr(self, field.name)}"
                )


SIZES = {
    "quick": StudySize("quick", 50_000, 4, 2, 7_000, 7_200),
    "full": StudySize("full", 50_000, 50, 50, 7_000, 7_200),
}
SEQUENCES = experiment2.DEFAULT_SEQUENCES
CONTROL_SEQUENCES = experiment2.DEFAULT_CONTROL_SEQUENCES
PAPER_ROWS = {  # REFERENCE.md, "Results to reproduce".
    "open_loop_uncued": "NRMSE 0.0171 (var 5.4e-6), R2 0.9962 (var 1.0e-6), 50 runs",
    "open_loop_cued": "NRMSE 0.0050 (var 1.2e-7), R2 0.9997 (var 2.0e-9), 50 runs",
    "closed_loop_uncued": "alternates L/R at the stem, no collision, a decision about every "
    "350 steps",
    "decoding_states": "SVM 1.0, KNN 1.0",
    "decoding_sensors": "SVM 0.57, KNN 0.43",
    "pca": "two symmetric, linearly separable sub-attractors (5000 steps, 7 loops)",
    "closed_loop_cued": "follows ABAB, AABB and an arbitrary sequence such as AABAABBBABBAABAB",
}
ROW_TITLES = {
    "open_loop_uncued": "open-loop NRMSE / R2 without cues",
    "open_loop_cued": "open-loop NRMSE / R2 with cues",
    "closed_loop_uncued": "closed loop without cues",
    "decoding_states": "next decision decoded from reservoir states",
    "decoding_sensors": "next decision decoded from the 8 sensors",
    "pca": "PCA of the reservoir states",
    "closed_loop_cued": "closed loop with cues",
}


@dataclasses.dataclass
class UncuedRun:
    """One uncued seed: experiment 1's result plus the control sequences it was asked for."""

    run: experiment1.RunResult
    control: dict[str, dict[str, Any]]
    trajectories: dict[str, Trajectory]
    model_path: str


def _uncued_seed(
    data: Dataset,
    config: esn.EsnConfig,
    seed: int,
    size: StudySize,
    controls: Sequence[str],
    model_dir: str,
    robot: str | None,
) -> UncuedRun:
    """Trains an uncued ESN, lets it drive (alternation), then asks it for `controls`."""
    model, start, run = experiment1.train_and_drive(
        data, config, seed, size.closed_loop_steps, robot=robot, keep=True
    )
    path = str(Path(model_dir) / f"uncued_{seed}.npz")
    model.save(path, extra={"closed_loop_start": start})
    trajectories: dict[str, Trajectory] = {}
    control = experiment2.follow(
        model, start, controls, seed, size.closed_loop_steps, robot=robot, perturb=None,
        keep=True, prefix="uncued", trajectories=trajectories,
    )  # fmt: skip
    return UncuedRun(run, control, trajectories, path)


def run(
    size: StudySize,
    *,
    seed: int = 0,
    workers: int = 2,
    robot: str | None = None,
    data: Dataset | None = None,
    cued_data: Dataset | None = None,
    uncued_config: str = experiment2.UNCUED_CONFIG,
    cued_config: str = experiment2.CUED_CONFIG,
    out: str | os.PathLike = "results/study.json",
    rrd: str | os.PathLike = "recordings/study.rrd",
    figures_dir: str | os.PathLike = "results/study",
    progress: bool = True,
) -> dict[str, Any]:
    """Runs the study and writes its report, figures and recording; returns the report.

    `data` and `cued_data` replace the generated tutor datasets (for example files made
    once with `robotmaze generate`).

    Raises:
      UsageError: on a bad config or dataset, or a dataset too short for the configs.
    """
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from robotmaze.analysis import reservoir_analysis as analysis
    from robotmaze.files import write_json, write_text
    from robotmaze.learning import dataset

    configs = {"uncued": esn.load_config(uncued_config), "cued": esn.load_config(cued_config)}
    if configs["uncued"].n_inputs != 8 or configs["cued"].n_inputs != 10:
        raise UsageError("the study needs an uncued config with 8 inputs and a cued one with 10")
    for kind, config in configs.items():
        if size.steps <= config.train_steps and (data if kind == "uncued" else cued_data) is None:
            raise UsageError(
                f"{size.steps} tutor steps leave nothing to test after the {kind} config's "
                f"{config.train_steps} training steps: use more steps"
            )
    timings: dict[str, float] = {}
    started = time.perf_counter()

    def say(text: str) -> None:
        if progress:
            print(f"[study {time.perf_counter() - started:5.0f} s] {text}", flush=True)

    training_sequence = experiment2.training_sequence(seed)
    wanted = [
        (sequence, given)
        for sequence, given in (("RL", data), (training_sequence, cued_data))
        if given is None
    ]
    if wanted:
        say(f"tutor data: {len(wanted)} dataset(s) of {size.steps} steps")
        made = Parallel(n_jobs=min(workers, len(wanted)))(
            delayed(dataset.generate)(robot, sequence=sequence, steps=size.steps, seed=seed,
                                      progress=False)
            for sequence, _ in wanted
        )  # fmt: skip
        made_by_sequence = {sequence: d for (sequence, _), (d, _) in zip(wanted, made, strict=True)}
        if data is None:
            data = made_by_sequence["RL"]
        if cued_data is None:
            cued_data = made_by_sequence[training_sequence]
    for kind, given in (("uncued", data), ("cued", cued_data)):
        if given.steps <= configs[kind].train_steps:
            raise UsageError(
                f"the {kind} dataset has {given.steps} steps, no more than the "
                f"{configs[kind].train_steps} training steps: nothing is left to test"
            )
    timings["data_s"] = time.perf_counter() - started

    with tempfile.TemporaryDirectory(prefix="robotmaze-study-") as model_dir:
        say(f"experiment 1: {size.uncued_runs} uncued ESN(s), closed loop and control")
        tick = time.perf_counter()
        jobs = Parallel(n_jobs=workers, return_as="generator_unordered")(
            delayed(_uncued_seed)(data, configs["uncued"], seed + i, size,
                                  CONTROL_SEQUENCES, model_dir, robot)
            for i in range(size.uncued_runs)
        )  # fmt: skip
        uncued: list[UncuedRun] = []
        for done in tqdm(jobs, total=size.uncued_runs, desc="uncued ESNs", disable=not progress):
            uncued.append(done)
            best = max(uncued, key=lambda u: experiment1.score(u.run))
            for u in uncued:  # Only the best run's rollouts stay in memory.
                if u is not best:
                    u.run.trajectory = u.run.predictions = None
                    u.trajectories = {}
        uncued.sort(key=lambda u: u.run.seed)
        best = max(uncued, key=lambda u: experiment1.score(u.run))
        timings["experiment1_s"] = time.perf_counter() - tick

        say(f"reservoir analysis of the best uncued run (seed {best.run.seed})")
        tick = time.perf_counter()
        found = analysis.run_analysis(
            best.model_path, steps=size.analysis_steps, robot=robot, seed=best.run.seed,
            progress=False,
        )  # fmt: skip
        figures = analysis.write_figures(
            figures_dir, found.trajectory, found.labels, found.pca_result, found.resolved,
            found.layout,
        )  # fmt: skip
        found.results["figures"] = [str(p) for p in figures]
        timings["analysis_s"] = time.perf_counter() - tick

    say(f"experiment 2: {size.cued_runs} cued ESN(s) on {', '.join(SEQUENCES)}")
    tick = time.perf_counter()
    jobs = Parallel(n_jobs=workers, return_as="generator_unordered")(
        delayed(experiment2.run_seed)(
            cued_data, None, seed + i, size.closed_loop_steps, sequences=SEQUENCES,
            control_sequences=(), cued_config=configs["cued"], robot=robot, keep=True,
        )
        for i in range(size.cued_runs)
    )  # fmt: skip
    cued: list[experiment2.RunResult] = []
    for done in tqdm(jobs, total=size.cued_runs, desc="cued ESNs", disable=not progress):
        cued.append(done)
        best_cued = max(cued, key=experiment2.score)
        for c in cued:
            if c is not best_cued:
                c.trajectories = {}
    cued.sort(key=lambda c: c.seed)
    best_cued = max(cued, key=experiment2.score)
    timings["experiment2_s"] = time.perf_counter() - tick

    report = _report(size, seed, uncued, cued, found.results, data, cued_data, configs)
    report["recorded"] = {"uncued_seed": best.run.seed, "cued_seed": best_cued.seed}
    timings["total_s"] = time.perf_counter() - started
    report["timings"] = timings

    say("writing the report and the recording")
    write_json(out, report)
    write_text(Path(out).with_suffix(".md"), markdown(report))
    _write_recording(rrd, found, best, best_cued, data, report)
    say(f"done: {out}, {Path(out).with_suffix('.md')}, {rrd}")
    return report


def _mean_var(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    return {"mean": float(array.mean()), "var": float(array.var())}


def _report(
    size: StudySize,
    seed: int,
    uncued: Sequence[UncuedRun],
    cued: Sequence[experiment2.RunResult],
    found: dict[str, Any],
    data: Dataset,
    cued_data: Dataset,
    configs: dict[str, esn.EsnConfig],
) -> dict[str, Any]:
    """The report: experiment 1, the analysis, experiment 2, and the rows against the paper."""
    runs = [u.run for u in uncued]
    exp1 = experiment1.summarize(runs, configs["uncued"], data, {})
    exp1.pop("timings")
    gaps = [
        float(np.median(np.diff(r.closed_loop["decision_steps"])))
        for r in runs
        if len(r.closed_loop["decision_steps"]) > 1
    ]
    exp1["closed_loop"]["median_steps_between_decisions"] = float(np.median(gaps)) if gaps else None
    exp2 = experiment2.summarize(cued, configs["cued"], cued_data, data, {"workers": 0})
    exp2.pop("timings")
    # The control sequences were driven by the uncued ESNs of experiment 1.
    exp2["uncued_control"] = experiment2.sequence_table([u.control for u in uncued])
    report = {
        "size": dataclasses.asdict(size),
        "seed": seed,
        "experiment1": exp1,
        "analysis": {
            "seed": max(runs, key=experiment1.score).seed,
            "steps": found["steps"],
            "closed_loop": found["closed_loop"],
            "pca": found["pca"],
            "decoding": {k: v for k, v in found["decoding"].items() if k != "time_resolved"},
            "figures": found["figures"],
        },
        "experiment2": exp2,
    }
    report["rows"] = rows(report)
    return report


def _fmt(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def rows(report: dict[str, Any]) -> list[dict[str, str]]:
    """Every row of the paper's results table: the paper's claim, ours, and the difference.

    The explanations are conditional on the measurements: each says what was measured and
    gives our reading of it only when the numbers call for it.
    """
    e1, a, e2 = report["experiment1"], report["analysis"], report["experiment2"]
    ol1, cl1, ol2 = e1["open_loop"], e1["closed_loop"], e2["open_loop"]
    dec, sep = a["decoding"], a["pca"]["separability"]
    n1, n2 = cl1["runs"], len(e2["seeds"])
    kinds = [k for k in cl1["first_failure_kind"] if k]
    failures = ", ".join(f"{kinds.count(k)} {k}" for k in sorted(set(kinds))) or "none"
    offset = dec["stem_path"]["y_offset_m"][0]
    sequences = e2["sequences"]
    control = e2["uncued_control"]
    all_followed = all(s["accuracy"] == 1.0 for s in sequences.values())
    alternations = [a for s in control.values() for a in s["alternation_accuracy"] if a is not None]
    control_alternation = float(np.mean(alternations)) if alternations else None
    result = {
        "open_loop_uncued": (
            f"NRMSE {ol1['nrmse']['mean']:.4f} (var {ol1['nrmse']['var']:.1e}), R2 "
            f"{ol1['r2']['mean']:.4f} (var {ol1['r2']['var']:.1e}), {n1} run(s); NRMSE/std "
            f"{ol1['nrmse_std']['mean']:.4f}",
            "NRMSE is RMSE / (max - min) as in the reference code. Another ESN: "
            "`uncued_physics` (the authors' code values, 1400 units, 45,000 training steps). "
            "The paper's table fits worse on physics data and does not close the loop "
            "(README, experiment 1).",
        ),
        "open_loop_cued": (
            f"NRMSE {ol2['nrmse']['mean']:.4f} (var {ol2['nrmse']['var']:.1e}), R2 "
            f"{ol2['r2']['mean']:.4f} (var {ol2['r2']['var']:.1e}), {n2} run(s); heading RMSE "
            f"{ol2['heading_rmse_rad']['mean']:.3f} rad",
            f"Measured on {ol2['measured_on']}, not on the unwrapped heading: the cued "
            "training sequence has repeats, and each repeated loop winds the unwrapped "
            "heading by 2 pi, which no input reveals. `cued_physics` therefore outputs "
            "(cos, sin); the numbers are not directly comparable.",
        ),
        "closed_loop_uncued": (
            f"{cl1['alternating_runs']} of {n1} run(s) alternate for {cl1['steps']} steps with "
            "no collision; a decision every "
            f"{_fmt(cl1['median_steps_between_decisions'], 0)} steps (median)",
            f"First failures: {failures}. Our robot touches walls physically; the authors' "
            "2D bot is clamped at walls, so its 'no collision' is not the same test."
            if kinds
            else "Every run alternates without a collision, as in the paper.",
        ),
        "decoding_states": (
            f"SVM {_fmt(dec['svm_states'], 2)}, KNN {_fmt(dec['knn_states'], 2)}",
            f"{dec['samples']} stem states of the best run's closed loop (seed {a['seed']}), "
            f"{dec['loops']} loops, whole loops held out ({dec['folds']}-fold GroupKFold).",
        ),
        "decoding_sensors": (
            f"SVM {_fmt(dec['svm_sensors'], 2)}, KNN {_fmt(dec['knn_sensors'], 2)}",
            (
                "Well above the paper's: in physics the stem path depends on the loop just "
                f"finished (L-bound passes run {100 * offset:+.1f} cm from R-bound ones at "
                f"x = {dec['stem_path']['x_m'][0]} m), so the body carries part of the memory."
            )
            if offset is not None and max(dec["svm_sensors"], dec["knn_sensors"]) > 0.7
            else "Near the paper's: the sensors alone tell little about the next decision.",
        ),
        "pca": (
            "explained variance PC1-PC3 "
            + ", ".join(f"{v:.2f}" for v in a["pca"]["explained_variance"][:3])
            + f"; PC1-PC2 linear separability {sep['pc12_linear_accuracy']:.3f}; stem "
            f"distance between / within {_fmt(sep['stem_distance'], 1)}",
            (
                "Two linearly separable sub-attractors, as in the paper."
                if sep["pc12_linear_accuracy"] >= 0.95
                else "The two sub-attractors overlap in PC1-PC2."
            )
            + f" {a['steps']} closed-loop steps ({len(a['closed_loop']['decisions'])} loops).",
        ),
        "closed_loop_cued": (
            "; ".join(
                f"{name} {_fmt(s['accuracy'])} ({s['followed_runs']}/{s['runs']} runs)"
                for name, s in sequences.items()
            )
            + "; uncued control: "
            + "; ".join(f"{name} {_fmt(s['accuracy'])}" for name, s in control.items()),
            (
                "Every requested sequence followed"
                if all_followed
                else "Not every sequence followed in every run"
            )
            + f", {e2['steps']} steps per run; `{RANDOM}` is a fresh sequence per run. "
            + "The uncued ESN, blind to the cues, does not follow them: "
            + (
                "it keeps alternating whatever is requested."
                if control_alternation == 1.0
                else f"{_fmt(control_alternation, 2)} of its consecutive decisions alternate "
                "(a run that fails stops alternating too)."
            ),
        ),
    }
    return [
        {"key": key, "result": ROW_TITLES[key], "paper": PAPER_ROWS[key], "ours": ours,
         "note": note}
        for key, (ours, note) in result.items()
    ]  # fmt: skip


def markdown(report: dict[str, Any]) -> str:
    """`results/study.md`: the paper's results table with ours beside it."""
    size = report["size"]
    lines = [
        "# robotmaze study: the paper's results and ours",
        "",
        f"Size `{size['name']}`: {size['uncued_runs']} uncued and {size['cued_runs']} cued "
        f"ESNs, {size['steps']}-step tutor datasets, {size['closed_loop_steps']} closed-loop "
        f"steps per run, seed {report['seed']}. MuJoCo physics, the reference robot.",
        "",
        "| result | paper | ours | what differs, and why we think so |",
        "|---|---|---|---|",
        *(f"| {r['result']} | {r['paper']} | {r['ours']} | {r['note']} |" for r in report["rows"]),
        "",
    ]
    timings = report.get("timings")
    if timings:
        lines.append(
            "Timings: "
            + ", ".join(f"{k.removesuffix('_s')} {v:.0f} s" for k, v in timings.items())
            + "."
        )
    return "\n".join(lines) + "\n"


def _write_recording(
    path: str | os.PathLike,
    found: Any,
    best: UncuedRun,
    best_cued: experiment2.RunResult,
    data: Dataset,
    report: dict[str, Any],
) -> None:
    """`recordings/study.rrd` (see `study_blueprint`)."""
    import rerun as rr

    from robotmaze.analysis import reservoir_analysis as analysis
    from robotmaze.recording import rollout_log as recording

    layout = found.layout
    projection = np.asarray(found.pca_result["projection"])
    cloud = (projection.min(axis=0), projection.max(axis=0))
    trajectories = {**best_cued.trajectories, **best.trajectories}
    with recording.recording_file(
        path, study_blueprint(layout.size, cloud, sorted(trajectories)), recording_name="study"
    ) as rec:
        analysis.log_analysis(rec, found, prefix="experiment1")
        # On `step` from 0, beside the closed loop (step 0 = the first held-out step).
        train_steps = report["experiment1"]["config"]["train_steps"]
        time_column = [
            rr.TimeColumn(recording.TIMELINE, sequence=np.arange(data.steps - train_steps))
        ]
        for name, values, color in (
            ("tutor", data.target[train_steps:], analysis.TRUTH_COLOR),
            ("ESN", best.run.predictions, recording.COMMAND_COLOR),
        ):
            entity = f"experiment1/open_loop/{name}"
            rec.log(entity, rr.SeriesLines(names=name, colors=color), static=True, strict=True)
            rec.send_columns(entity, time_column, rr.Scalars.columns(scalars=values), strict=True)
        experiment2.log_runs(
            rec, layout, trajectories, {"cued": best_cued.cued, "uncued": best.control},
            root="experiment2",
        )  # fmt: skip
        rec.log(
            "results",
            rr.TextDocument(markdown(report), media_type=rr.MediaType.MARKDOWN),
            static=True,
            strict=True,
        )


def study_blueprint(
    maze_size: tuple[float, float],
    cloud: tuple[np.ndarray, np.ndarray],
    rollouts: Sequence[str],
) -> Any:
    """Tabs: experiment 1 (the map with robot and rays, the sensors, the ESN against the
    tutor, the PCA cloud with the live state, the decoding), experiment 2 (each requested
    sequence: the map with the cue band, x and y, requested against taken), the report."""
    import rerun.blueprint as rrb

    from robotmaze.analysis import reservoir_analysis as analysis
    from robotmaze.recording import rollout_log as recording

    exp1 = rrb.Horizontal(
        rrb.Vertical(
            recording.map_view("experiment1/run", maze_size=maze_size, name="uncued ESN alone"),
            rrb.TimeSeriesView(name="sensors", origin="/experiment1/run/sensors"),
            row_shares=[3, 1],
        ),
        rrb.Vertical(
            analysis.pca_view(cloud, "experiment1"),
            rrb.TimeSeriesView(
                name="open loop on held-out tutor data: ESN vs tutor heading [rad]",
                origin="/experiment1/open_loop",
            ),
            row_shares=[3, 1],
        ),
        rrb.Vertical(
            analysis.decoding_view("states", "experiment1"),
            analysis.decoding_view("sensors", "experiment1"),
        ),
        column_shares=[2, 3, 2],
        name="experiment 1: memory without cues",
    )
    order = [f"cued/{RANDOM}", "cued/AABB", "uncued/AABB"]
    shown = [p for p in order if p in rollouts]
    exp2 = rrb.Horizontal(
        *(
            recording.sequence_view(
                f"experiment2/{p}", maze_size=maze_size, name=p.replace("/", " ESN, ")
            )
            for p in shown
        ),
        name="experiment 2: cues make it explicit",
    )
    others = [p for p in rollouts if p not in shown]
    tabs = [exp1, exp2, rrb.TextDocumentView(name="report", origin="/results")]
    if others:
        tabs.append(
            rrb.Horizontal(
                *(
                    recording.sequence_view(
                        f"experiment2/{p}", maze_size=maze_size, name=p.replace("/", " ESN, ")
                    )
                    for p in others
                ),
                name="experiment 2: more sequences",
            )
        )
    tabs.append(recording.rollout_view("experiment1/run", maze_size=maze_size, name="rollout"))
    return recording.blueprint(*tabs)
