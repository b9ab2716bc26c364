"""The whole study in one run: both experiments and the reservoir analysis, one report.

`robotmaze study` runs, on the embedded defaults (the reference robot, the tuned presets):

1. the tutor datasets: the plain alternation (experiment 1) and the cued one, whose tutor
   walls force a random sequence while the cue of the next loop is lit (experiment 2);
2. experiment 1 (`experiment1.drive_seeds`): uncued ESNs (the default `uncued_blend`), open loop
   and closed loop, each also asked for the sequences of the negative control (it cannot
   see the cues); and as many trained by the paper's method (`uncued_physics`, plain
   cloning of the unwrapped heading: closed loop only), so the report has both rows;
3. the reservoir analysis of the best uncued run: PCA and decoding of the next decision, and
   where its memory lives (splitter cells, lesions, state transplants: `analysis.memory`,
   at the sizes of `MEMORY`; `Options.memory` skips it);
4. experiment 2 (`experiment2.drive_seeds`): cued ESNs (`cued_physics`) on the requested sequences;

and writes `results/study.json`, `results/study.md` (every row of the paper's results
table beside ours, with what differs and why we think so: `study_report`), the analysis
figures in `results/study/`, and `recordings/study.rrd`, whose default blueprint has one tab
per experiment and one for the report (`study_recording`).

Sizes: "quick" (4 uncued and 2 cued runs) and "full" (the
paper's 50 runs of each). Every random choice flows from `seed`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotmaze.analysis.collect import DEFAULT_STEPS as DEFAULT_ANALYSIS_STEPS
from robotmaze.analysis.lesions import LESION_DOSES
from robotmaze.analysis.memory import MemoryOptions
from robotmaze.analysis.report import Analysis
from robotmaze.control import loop_time
from robotmaze.errors import UsageError
from robotmaze.experiments import (
    experiment1,
    experiment2,
    jobs,
    paper,
    study_recording,
    study_report,
)
from robotmaze.experiments.analysis_pipeline import figure_outputs, run_analysis
from robotmaze.experiments.closed_loop import training_sequence
from robotmaze.experiments.engine import Outcome, completed
from robotmaze.experiments.inputs import generate_datasets
from robotmaze.learning.dataset import Dataset
from robotmaze.recording.streams import Live
from robotmaze.reservoir.config import (
    DEFAULT_UNCUED_PRESET,
    PAPER_UNCUED_PRESET,
    EsnConfig,
    load_config,
)


@dataclasses.dataclass(frozen=True, kw_only=True)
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


_PAPER_SIZE = {
    "steps": paper.DATASET_STEPS,
    "closed_loop_steps": paper.CLOSED_LOOP_STEPS,
    "analysis_steps": DEFAULT_ANALYSIS_STEPS,
}
SIZES = {
    "quick": StudySize(name="quick", uncued_runs=4, cued_runs=2, **_PAPER_SIZE),
    "full": StudySize(name="full", uncued_runs=50, cued_runs=50, **_PAPER_SIZE),
}
# The memory measures of the analysed run, by size ("custom" keeps its base size's): the
# lesion runs and transplants are closed loops of their own. Quick: a control and one dose
# of each unit set, 2 runs each, 2 transplanted passages (about half a minute on 2 cores);
# full: the whole dose-response, refitted too (on the model's own tutor data), 5 runs each,
# 10 passages, and the forced RRLL run for prospective and retrospective cells.
MEMORY = {
    "quick": MemoryOptions(lesion_doses=(0.0, 0.10), lesion_runs=2, transplant_runs=2),
    "full": MemoryOptions(
        lesion_doses=LESION_DOSES, lesion_runs=5, transplant_runs=10, forced_steps=20_000
    ),
}
REFIT_SIZES = ("full",)  # The sizes whose lesions are also refitted.
# The committed report of the default study, set beside a user's run when present (a clone).
REFERENCE_REPORT = Path(__file__).resolve().parents[2] / "results" / "study.json"
SEQUENCES = experiment2.DEFAULT_SEQUENCES
CONTROL_SEQUENCES = experiment2.DEFAULT_CONTROL_SEQUENCES


def _configs(uncued_config: str, cued_config: str, paper_config: str) -> dict[str, EsnConfig]:
    configs = {
        "uncued": load_config(uncued_config),
        "cued": load_config(cued_config),
        "paper": load_config(paper_config),
    }
    if configs["uncued"].cued or configs["paper"].cued or not configs["cued"].cued:
        raise UsageError("the study needs uncued configs with 8 inputs and a cued one with 10")
    return configs


def _datasets(
    size: StudySize,
    configs: dict[str, EsnConfig],
    given: dict[str, Dataset | None],
    *,
    seed: int,
    workers: int,
    scheduler: str | None = None,
    robot: str | None,
    say: Callable[[str], None],
    progress: bool = True,
) -> dict[str, Dataset]:
    """The uncued and cued tutor datasets: those `given`, the others generated."""
    needed = {  # Training steps of each dataset's configs (the paper's row uses the uncued).
        "uncued": max(configs["uncued"].train_steps, configs["paper"].train_steps),
        "cued": configs["cued"].train_steps,
    }
    for kind, train_steps in needed.items():
        if size.steps <= train_steps and given[kind] is None:
            raise UsageError(
                f"{size.steps} tutor steps leave nothing to test after the {kind} config's "
                f"{train_steps} training steps: use more steps"
            )
    sequences = {"uncued": "RL", "cued": training_sequence(seed)}
    wanted = [kind for kind in ("uncued", "cued") if given[kind] is None]
    data = dict(given)
    if wanted:
        say(f"tutor data: {len(wanted)} dataset(s) of {size.steps} steps")
        made = generate_datasets(
            robot,
            [sequences[k] for k in wanted],
            steps=size.steps,
            seed=seed,
            workers=workers,
            scheduler=scheduler,
            progress=progress,
        )
        data.update(zip(wanted, made, strict=True))
    for kind, found in data.items():
        if found.steps <= needed[kind]:
            raise UsageError(
                f"the {kind} dataset has {found.steps} steps, no more than the "
                f"{needed[kind]} training steps: nothing is left to test"
            )
    return data


def _analyse(
    best: experiment1.RunResult,
    size: StudySize,
    robot: str | None,
    memory: MemoryOptions | None = None,
) -> Analysis:
    """The reservoir analysis of the best uncued run (with its `memory` measures, if any)."""
    with tempfile.TemporaryDirectory(prefix="robotmaze-study-") as folder:
        path = Path(folder) / f"uncued_{best.seed}.npz"
        path.write_bytes(best.model)
        return run_analysis(
            path,
            steps=size.analysis_steps,
            robot=robot,
            seed=best.seed,
            progress=False,
            memory=memory,
        )


def memory_options(size_name: str, data: Dataset) -> MemoryOptions:
    """The memory measures of a study of size `size_name` ("quick" or "full"), whose
    analysed ESN was trained on `data` (the lesions of `REFIT_SIZES` are refitted on it)."""
    options = MEMORY[size_name]
    if size_name in REFIT_SIZES:
        options = dataclasses.replace(options, lesion_data=data)
    return options


class _Progress:
    """The study's log lines (`[study  12 s] ...`) and the timing of each part."""

    def __init__(self, show: bool) -> None:
        self.show = show
        self.started = self.tick = time.perf_counter()
        self.timings: dict[str, float] = {}

    def say(self, text: str) -> None:
        if self.show:
            print(f"[study {time.perf_counter() - self.started:5.0f} s] {text}", flush=True)

    def done(self, key: str, *, since_start: bool = False) -> None:
        """Times the part that just ended (from the start of the study, or of the part)."""
        now = time.perf_counter()
        self.timings[key] = now - (self.started if since_start else self.tick)
        self.tick = now


def _experiment1(
    size: StudySize,
    config: EsnConfig,
    data: Dataset,
    clock: _Progress,
    memory: MemoryOptions | None = None,
    **common: Any,
) -> tuple[list[experiment1.RunResult], Analysis, list[jobs.Failure]]:
    """Experiment 1 with the control sequences, then the analysis of its best run (with the
    `memory` measures, if any); and the seeds that failed."""
    clock.say(f"experiment 1: {size.uncued_runs} uncued ESN(s), closed loop and control")
    uncued, failed = _uncued_runs(
        data,
        config,
        size.uncued_runs,
        "experiment 1",
        description="uncued ESNs",
        control_sequences=CONTROL_SEQUENCES,
        save_model=True,
        **common,
    )
    best = experiment1.best(uncued)
    clock.done("experiment1_s")
    where = ", and where its memory lives" if memory is not None else ""
    clock.say(f"reservoir analysis of the best uncued run (seed {best.seed}){where}")
    found = _analyse(best, size, common["robot"], memory)
    clock.done("analysis_s")
    return uncued, found, failed


def _paper_method(
    size: StudySize,
    configs: dict[str, EsnConfig],
    data: Dataset,
    uncued: list[experiment1.RunResult],
    clock: _Progress,
    **common: Any,
) -> tuple[list[experiment1.RunResult], list[jobs.Failure]]:
    """Experiment 1's closed loop with the paper's training, for the report's second row:
    `uncued` itself (experiment 1's runs, not trained twice) when its config is the paper's."""
    config = configs["paper"]
    if config == configs["uncued"]:
        return uncued, []
    clock.say(f"experiment 1, the paper's training: {size.uncued_runs} uncued ESN(s)")
    runs, failed = _uncued_runs(
        data,
        config,
        size.uncued_runs,
        "experiment 1 (paper's training)",
        description="uncued ESNs, paper's training",
        **common,
    )
    clock.done("experiment1_paper_s")
    return runs, failed


def _uncued_runs(
    data: Dataset, config: EsnConfig, runs: int, part: str, **drive: Any
) -> tuple[list[experiment1.RunResult], list[jobs.Failure]]:
    """Experiment 1's runs of `config` (`experiment1.drive_seeds` with `drive`), and the
    seeds that failed, named with the `part` of the study."""
    done, failed = completed(
        functools.partial(experiment1.drive_seeds, data, config, runs=runs, **drive)
    )
    return done, _named(failed, part)


def _named(failures: Sequence[jobs.Failure], part: str) -> list[jobs.Failure]:
    """The failures with the part of the study in their label ("experiment 1, seed 3")."""
    return [dataclasses.replace(f, label=f"{part}, {f.label}") for f in failures]


def _experiment2(
    size: StudySize, config: EsnConfig, data: Dataset, clock: _Progress, **common: Any
) -> tuple[list[experiment2.RunResult], list[jobs.Failure]]:
    """Experiment 2 without its control (the uncued ESNs of experiment 1 drove it); and the
    seeds that failed."""
    clock.say(f"experiment 2: {size.cued_runs} cued ESN(s) on {', '.join(SEQUENCES)}")
    cued, failed = completed(
        functools.partial(
            experiment2.drive_seeds,
            data,
            None,
            runs=size.cued_runs,
            sequences=SEQUENCES,
            control_sequences=(),
            config=config,
            description="cued ESNs",
            **common,
        )
    )
    clock.done("experiment2_s")
    return cued, _named(failed, "experiment 2")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Options:
    """What `robotmaze study` takes.

    Attributes:
      size: "quick" or "full" (`SIZES`); `steps`, `runs`, `cued_runs`, `closed_loop_steps`
        and `analysis_steps` override its parts (the size is then "custom").
      seed: decides every random choice.
      workers: local worker processes, or those of an embedded Dask cluster.
      scheduler: a Dask scheduler's address ("local": an embedded one), or None.
      robot: a shipped robot's name or a robot file (None: the reference).
      data, cued_data: tutor dataset files to use instead of generating them.
      uncued_config, cued_config: the ESN presets or TOML files of experiments 1 and 2.
      paper_config: the preset of the report's second closed-loop row, the paper's training
        (as many ESNs as `uncued_config`, on the same data, closed loop only); when it is
        `uncued_config`'s config, experiment 1's runs are that row, not trained twice.
      figures: the folder of the analysis figures (None: no figures).
      compare_with: a study report set beside this one in the markdown (None, or a missing
        default file: none); a caller writing over that report passes None.
      memory: measure where the analysed run's memory lives (`MEMORY` of `size`); False
        skips it (no memory rows, "memory" null).
      progress: print the study's log lines.
      loops: judge every closed loop of experiments 1 and 2 in this many loops at the pace
        of its tutor data (`loop_time.run_length`), not over `closed_loop_steps` (None).
      max_closed_loop_steps: with `loops`, the longest closed loop.
    """

    size: str = "quick"
    steps: int | None = None
    runs: int | None = None
    cued_runs: int | None = None
    closed_loop_steps: int | None = None
    analysis_steps: int | None = None
    seed: int = 0
    workers: int = 2
    scheduler: str | None = None
    robot: str | None = None
    data: Path | None = None
    cued_data: Path | None = None
    uncued_config: str = DEFAULT_UNCUED_PRESET
    cued_config: str = experiment2.CUED_CONFIG
    paper_config: str = PAPER_UNCUED_PRESET
    figures: Path | None = None
    compare_with: Path | None = REFERENCE_REPORT
    memory: bool = True
    progress: bool = True
    loops: int | None = None
    max_closed_loop_steps: int = loop_time.MAX_CLOSED_LOOP_STEPS

    def __post_init__(self) -> None:
        loop_time.check_run_length(self.loops, self.max_closed_loop_steps)

    def study_size(self) -> StudySize:
        """`SIZES[size]` with the parts given here instead."""
        if self.size not in SIZES:
            raise UsageError(f"unknown study size {self.size!r}: use one of {', '.join(SIZES)}")
        overrides = {
            "steps": self.steps,
            "uncued_runs": self.runs,
            "cued_runs": self.cued_runs,
            "closed_loop_steps": self.closed_loop_steps,
            "analysis_steps": self.analysis_steps,
        }
        given = {k: v for k, v in overrides.items() if v is not None}
        size = SIZES[self.size]
        return dataclasses.replace(size, name="custom", **given) if given else size


def run(options: Options) -> Outcome[experiment1.RunResult]:
    """The tutor datasets, experiment 1 (and its closed loop with the paper's training), the
    analysis of its best run and experiment 2. `runs` are experiment 1's; `extra` holds the
    other parts for the report and the recording.

    Raises:
      UsageError: on a bad config or dataset, or a dataset too short for the configs
        (checked before any data is generated).
    """
    size = options.study_size()
    configs = _configs(options.uncued_config, options.cued_config, options.paper_config)
    reference = _reference(options.compare_with)
    given = {
        "uncued": Dataset.load(options.data) if options.data else None,
        "cued": Dataset.load(options.cued_data) if options.cued_data else None,
    }
    workers = jobs.workers_used(options.workers, options.scheduler)
    clock = _Progress(options.progress)
    datasets = _datasets(
        size,
        configs,
        given,
        seed=options.seed,
        workers=workers,
        scheduler=options.scheduler,
        robot=options.robot,
        say=clock.say,
        progress=options.progress,
    )
    clock.done("data_s")
    common = {
        "closed_loop_steps": size.closed_loop_steps,
        "seed": options.seed,
        "workers": workers,
        "scheduler": options.scheduler,
        "robot": options.robot,
        "progress": options.progress,
        "loops": options.loops,
        "max_closed_loop_steps": options.max_closed_loop_steps,
    }
    memory = memory_options(options.size, datasets["uncued"]) if options.memory else None
    uncued, found, failed = _experiment1(
        size, configs["uncued"], datasets["uncued"], clock, memory, **common
    )
    paper_runs, failed_paper = _paper_method(
        size, configs, datasets["uncued"], uncued, clock, **common
    )
    cued, failed_cued = _experiment2(size, configs["cued"], datasets["cued"], clock, **common)
    figures = figure_outputs(found, options.figures) if options.figures is not None else {}
    clock.done("total_s", since_start=True)
    clock.say("writing the report and the recording")
    return Outcome(
        runs=uncued,
        failures=failed + failed_paper + failed_cued,
        total=size.uncued_runs * (1 + (paper_runs is not uncued)) + size.cued_runs,
        timings=clock.timings,
        extra={
            "size": size,
            "seed": options.seed,
            "robot": options.robot,
            "workers": workers,
            "configs": configs,
            "datasets": datasets,
            "paper_runs": paper_runs,
            "cued": cued,
            "analysis": found,
            "memory": memory,
            "figures": figures,
            "reference": reference,
        },
    )


def summarize(outcome: Outcome[experiment1.RunResult]) -> dict[str, Any]:
    """The report (`results/study.json`): experiment 1 and its paper's-training row, the
    analysis, experiment 2, the rows against the paper, the failed runs and the timings."""
    extra = outcome.extra
    report = _report(
        extra["size"],
        extra["seed"],
        outcome.runs,
        extra["cued"],
        extra["analysis"].results,
        extra["datasets"],
        extra["configs"],
        extra["paper_runs"],
        extra.get("memory"),
    )
    report["robot"] = extra["robot"]
    jobs.mark_failures(report, outcome.failures)
    report["timings"] = outcome.timings
    report["workers"] = extra["workers"]
    return report


def report(outcome: Outcome[experiment1.RunResult], summary: dict[str, Any]) -> str:
    """The markdown report (`study_report.markdown`), beside the compared report if any."""
    return study_report.markdown(summary, outcome.extra["reference"])


def extra_outputs(
    outcome: Outcome[experiment1.RunResult], summary: dict[str, Any], out: Path, rrd: Path
) -> dict[Path, Any]:
    """The analysis figures (`Options.figures`)."""
    return outcome.extra["figures"]


def write_recording(
    outcome: Outcome[experiment1.RunResult],
    summary: dict[str, Any],
    path: Path,
    live: Live | None = None,
) -> None:
    """The recording of the best runs and the report (`study_recording`), streamed live as
    `live` asks."""
    study_recording.write_recording(
        path,
        outcome.extra["analysis"],
        experiment1.best(outcome.runs),
        experiment2.best(outcome.extra["cued"]),
        outcome.extra["datasets"]["uncued"],
        summary,
        report(outcome, summary),
        live=live,
    )


def _reference(path: Path | None) -> dict[str, Any] | None:
    """The report to compare with: None when `path` is None, or is the committed report
    (`REFERENCE_REPORT`) and absent or unreadable (an installed package has none).

    Raises:
      UsageError: when another report is asked for and cannot be read.
    """
    if path is None:
        return None
    try:
        found = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        if Path(path) == REFERENCE_REPORT:
            return None
        raise UsageError(
            f"cannot read the report to compare with, {path}: {error}; give a study JSON"
        ) from None
    if not isinstance(found, dict) or "rows" not in found:
        raise UsageError(f"{path} is not a study report (no rows): give a study JSON")
    return found


def _without_timings(summary: dict[str, Any]) -> dict[str, Any]:
    """An experiment's summary in the report: the study times its parts itself."""
    return {key: value for key, value in summary.items() if key != "timings"}


def _median_gap(runs: Sequence[experiment1.RunResult]) -> float | None:
    """The median over runs of each run's median steps between decisions."""
    gaps = [
        float(np.median(np.diff(r.closed_loop["decision_steps"])))
        for r in runs
        if len(r.closed_loop["decision_steps"]) > 1
    ]
    return float(np.median(gaps)) if gaps else None


def _report(
    size: StudySize,
    seed: int,
    uncued: Sequence[experiment1.RunResult],
    cued: Sequence[experiment2.RunResult],
    found: dict[str, Any],
    datasets: dict[str, Dataset],
    configs: dict[str, EsnConfig],
    paper_runs: Sequence[experiment1.RunResult],
    memory: MemoryOptions | None = None,
) -> dict[str, Any]:
    """The report: experiment 1 (and its closed loop with the paper's training), the
    analysis (with its `memory` measures: `memory_summary`), experiment 2, and the rows
    against the paper (and against the splitter-cell paper's method for the memory)."""
    exp1 = _without_timings(experiment1.measured(uncued, configs["uncued"], datasets["uncued"], {}))
    exp1["closed_loop"]["median_steps_between_decisions"] = _median_gap(uncued)
    exp1_paper = _without_timings(
        experiment1.measured(paper_runs, configs["paper"], datasets["uncued"], {})
    )
    exp1_paper["closed_loop"]["median_steps_between_decisions"] = _median_gap(paper_runs)
    exp2 = _without_timings(
        experiment2.measured(cued, configs["cued"], datasets["cued"], datasets["uncued"], {})
    )
    # The control sequences were driven by the uncued ESNs of experiment 1.
    exp2["uncued_control"] = experiment2.sequence_table([u.control for u in uncued])
    report = {
        "size": dataclasses.asdict(size),
        "seed": seed,
        "experiment1": exp1,
        "experiment1_paper": exp1_paper,
        "analysis": {
            "seed": experiment1.best(uncued).seed,
            "steps": found["steps"],
            "closed_loop": found["closed_loop"],
            "pca": found["pca"],
            "decoding": {k: v for k, v in found["decoding"].items() if k != "time_resolved"},
            "memory": memory_summary(found.get("memory"), memory),
            "figures": found["figures"],
        },
        "experiment2": exp2,
    }
    report["rows"] = study_report.rows(report)
    report["recorded"] = {
        "uncued_seed": experiment1.best(uncued).seed,
        "cued_seed": experiment2.best(cued).seed,
    }
    return report


def memory_summary(
    memory: dict[str, Any] | None, options: MemoryOptions | None
) -> dict[str, Any] | None:
    """The analysis' memory results in the report, without the unit lists (the analysis'
    own JSON has them), with the sizes they were measured at under "sizes"; None when the
    memory was not measured."""
    if memory is None or options is None:
        return None
    cells = {k: v for k, v in memory["cells"].items() if not k.endswith("_cells")}
    sizes = {
        "lesion_doses": list(options.lesion_doses),
        "lesion_runs": options.lesion_runs,
        "lesion_steps": options.lesion_steps,
        "lesion_refit": options.lesion_data is not None,
        "transplant_runs": options.transplant_runs,
        "transplant_steps": options.transplant_steps,
        "forced_steps": options.forced_steps,
    }
    return {**memory, "cells": cells, "sizes": sizes}
