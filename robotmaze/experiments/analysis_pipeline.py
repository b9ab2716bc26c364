"""The reservoir analysis of a model file: closed loop, PCA, decoding, JSON, figures, .rrd.

The study's claim (paper, "Reservoir state analysis" and "Reservoir State Prediction") is that
an ESN that alternates on its own holds the memory of what to do next in its dynamics: its
states fall on two sub-attractors, one per loop, and a plain classifier reads the coming
decision from them, while the 8 sensors alone do not tell it. `run_analysis` measures that
on a closed loop driven by a trained model (`analysis.collect`, `analysis.labels`,
`analysis.pca`, `analysis.decoding`); with `memory` options it also asks where that memory
lives, by splitter cells, lesions, state transplants and the body's own signal
(`analysis.memory`). `analyse` also writes what it found: the results as JSON, the figures
(`analysis.figures`) and a Rerun recording (`recording.analysis_log`).
`robotmaze analyse`, the study and experiment 1 call these.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robotmaze.analysis.collect import DEFAULT_STEPS, collect
from robotmaze.analysis.decoding import decode_sources
from robotmaze.analysis.figures import FIGURES, write_figures, write_memory_figures
from robotmaze.analysis.labels import OneDecisionOnlyError, step_labels
from robotmaze.analysis.memory import (
    FIGURE_CELLS,
    MemoryOptions,
    measure,
    record,
    stem_traces,
)
from robotmaze.analysis.pca import pca, stem_path
from robotmaze.analysis.report import PAPER, PAPER_DECODABLE_AFTER, Analysis
from robotmaze.control import rollout
from robotmaze.errors import UsageError
from robotmaze.experiments.run_statistics import wilson_interval
from robotmaze.files import published_together, write_result
from robotmaze.learning.dataset import Dataset, file_sha256
from robotmaze.recording.analysis_log import write_recording
from robotmaze.recording.rollout_log import write_rollout
from robotmaze.recording.streams import Live
from robotmaze.reservoir.network import Esn

__all__ = [
    "DEFAULT_STEPS",
    "Analysis",
    "MemoryOptions",
    "analyse",
    "lesion_dataset",
    "outputs",
    "run_analysis",
    "save_figures",
]

DEFAULT_MEMORY = MemoryOptions()  # `analyse`'s memory measures: a few seconds' worth.
# What of the closed loop's summary (`rollout.summarize`) the results keep.
CLOSED_LOOP_KEYS = (
    "decisions",
    "decision_steps",
    "collisions",
    "first_failure_step",
    "first_failure_kind",
    "alternation_accuracy",
)


def analyse(
    model_path: str | os.PathLike,
    *,
    steps: int = DEFAULT_STEPS,
    rrd: str | os.PathLike | None = None,
    out: str | os.PathLike | None = None,
    figures_dir: str | os.PathLike | None = "results",
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    progress: bool = True,
    live: Live | None = None,
    memory: MemoryOptions | None = DEFAULT_MEMORY,
) -> dict[str, Any]:
    """Runs a model's closed loop and analyses its reservoir: PCA, decoding, timing, and
    where its memory lives.

    Args:
      model_path: a model file written by `robotmaze train`.
      steps: closed-loop steps (the paper's PCA: 5000 steps, 7 loops).
      rrd: if given, a Rerun recording of it all (see `recording.analysis_log`).
      out: if given, the results as JSON (atomically).
      figures_dir: where the PNG figures `analysis.figures.FIGURES` go; None for none.
      robot, seed: as `robotmaze.load`.
      progress: show the closed loop's progress bar.
      live: stream the recording to a viewer too (`recording.streams`); with it the
        recording is made even without `rrd`.
      memory: the sizes of the memory measures (`analysis.memory.MemoryOptions`); None
        skips them ("memory" is then null).

    Returns:
      `run_analysis(...).results`, with the figures written listed under "figures".

    Raises:
      UsageError: as `run_analysis`.
    """
    try:
        found = run_analysis(
            model_path, steps=steps, robot=robot, seed=seed, progress=progress, memory=memory
        )
    except UnanalysableError as failed:
        return failed.write(rrd=rrd, out=out, live=live)
    results, timings = found.results, found.results["timings"]
    results.setdefault("memory", None)
    if figures_dir is not None:
        tick = time.perf_counter()
        save_figures(found, figures_dir)
        timings["figures_s"] = time.perf_counter() - tick
    if rrd is not None or (live is not None and live.enabled):
        tick = time.perf_counter()
        write_recording(rrd, found, live=live, memory=found.memory_record)
        timings["recording_s"] = time.perf_counter() - tick
    timings["total_s"] += sum(timings.get(k, 0.0) for k in ("figures_s", "recording_s"))
    if out is not None:
        write_result(out, results)
    return results


class UnanalysableError(UsageError):
    """A closed loop with nothing to tell apart (it never took both loops: it failed early,
    or circled one loop). The run itself is what a researcher wants to see: `write` saves
    its summary (`"pca"`, `"decoding"` and `"memory"` null, `"not_analysed"` saying why)
    and its rollout recording."""

    def __init__(self, model: str, steps: int, trajectory: Any, env: Any, reason: str) -> None:
        super().__init__(f"{model}: not analysed: {reason}")
        self.model, self.steps, self.trajectory, self.env = model, steps, trajectory, env
        self.reason = reason

    def write(
        self,
        *,
        rrd: str | os.PathLike | None,
        out: str | os.PathLike | None,
        live: Live | None = None,
    ) -> dict[str, Any]:
        """The results JSON (written to `out` if given) and the rollout's recording."""
        summary = rollout.summarize(self.env, self.trajectory)
        results: dict[str, Any] = {
            "model": self.model,
            "steps": self.steps,
            "closed_loop": {k: summary[k] for k in CLOSED_LOOP_KEYS},
            "not_analysed": self.reason,
            "pca": None,
            "decoding": None,
            "memory": None,
            "figures": [],
        }
        with published_together():  # The recording and its results, or neither.
            if rrd is not None or (live is not None and live.enabled):
                write_rollout(
                    rrd,
                    self.env.task.layout,
                    self.trajectory,
                    recording_name=f"not analysed: {Path(self.model).name}",
                    description=f"# {Path(self.model).name}: not analysed\n\n{self.reason}",
                    model=self.env.physics.model.ptr,
                    live=live,
                )
            if out is not None:
                write_result(out, results)
        return results


def run_analysis(
    model_path: str | os.PathLike,
    *,
    steps: int = DEFAULT_STEPS,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    progress: bool = True,
    memory: MemoryOptions | None = None,
) -> Analysis:
    """The closed loop of a model file and the analysis of its reservoir (see `analyse`).

    Returns:
      An `Analysis` (with `memory`, its `memory_record` too) whose results hold: "pca"
      {"explained_variance", "separability"}, "decoding" {"svm_states", "knn_states",
      "svm_sensors", "knn_sensors", "samples", "decodable_after_steps" (the SVM on
      states), "stem_path", "time_resolved" per classifier, the split used}, the run's
      "closed_loop" summary, "paper", "figures", "timings"; with `memory`, also "memory"
      (`analysis.memory.measure`, each lesion row and transplant count with its Wilson
      interval).

    Raises:
      UsageError: on a bad model file, or a run too short to decode (fewer than two loops
        with a stem pass).
    """
    started = time.perf_counter()
    timings: dict[str, float] = {}
    model = Esn.load(model_path)
    trajectory, states, env = collect(model, steps, robot=robot, seed=seed, progress=progress)
    layout = env.task.layout
    labels = step_labels(trajectory, layout)
    timings["closed_loop_s"] = time.perf_counter() - started

    tick = time.perf_counter()
    try:
        pca_result = pca(states, labels)
    except OneDecisionOnlyError as error:
        raise UnanalysableError(str(model_path), steps, trajectory, env, str(error)) from None
    timings["pca_s"] = time.perf_counter() - tick

    tick = time.perf_counter()
    decoding, resolved = decode_sources({"states": states, "sensors": trajectory.ranges}, labels)
    decoding["stem_path"] = stem_path(trajectory, labels)
    decoding["time_resolved"] = {key: r.summary() for key, r in resolved.items()}
    timings["decoding_s"] = time.perf_counter() - tick

    summary = rollout.summarize(env, trajectory)
    results: dict[str, Any] = {
        "model": str(model_path),
        "steps": steps,
        "closed_loop": {k: summary[k] for k in CLOSED_LOOP_KEYS},
        "pca": {
            "explained_variance": pca_result["explained_variance"],
            "separability": pca_result["separability"],
        },
        "decoding": decoding,
        "paper": {**PAPER, "decodable_after": PAPER_DECODABLE_AFTER},
        "figures": [],
        "timings": timings,
    }
    if memory is not None:
        tick = time.perf_counter()
        fresh = Esn.load(model_path)  # As saved: the memory runs restart its noise there.
        logs: list = []
        measured = measure(
            fresh, states, trajectory, labels, memory, robot=robot, seed=seed, transplant_logs=logs
        )
        results["memory"] = with_intervals(measured)
        cells = measured["cells"]["splitter_cells"][:FIGURE_CELLS]
        traces = stem_traces(states, trajectory, labels, cells)
        shown = record(
            states,
            pca_result["projection"],
            trajectory,
            labels,
            measured,
            logs,
            memory.transplant_runs,
        )
        timings["memory_s"] = time.perf_counter() - tick
    timings["total_s"] = time.perf_counter() - started
    mj_model = env.physics.model.ptr  # for the recording's 3D scene
    if memory is None:
        return Analysis(results, trajectory, labels, pca_result, resolved, layout, mj_model)
    return Analysis(
        results,
        trajectory,
        labels,
        pca_result,
        resolved,
        layout,
        mj_model,
        stem_traces=traces,
        traced_cells=cells,
        memory_record=shown,
    )


def with_intervals(memory: dict[str, Any]) -> dict[str, Any]:
    """`memory` with the 95% Wilson interval of every rate: each lesion row's alternating
    runs ("interval") and the transplants' decisions that follow the reservoir and the body
    ("follows_reservoir_interval", "follows_body_interval"), pooled and per condition."""
    for row in memory["lesion"]:
        row["interval"] = list(wilson_interval(row["alternating"], row["runs"]))
    transplant = memory["transplant"]
    for counts in (transplant, transplant["state"], transplant["body"]):
        for key in ("follows_reservoir", "follows_body"):
            counts[f"{key}_interval"] = list(wilson_interval(counts[key], counts["runs"]))
    return memory


def lesion_dataset(path: str | os.PathLike, model_path: str | os.PathLike) -> Dataset:
    """The tutor dataset at `path`, checked to be the one the model file was trained on
    (its sha256 against the model's `data_sha256`, when the model records one).

    Raises:
      UsageError: for a file that is not a dataset, or another dataset than the model's.
    """
    data = Dataset.load(path)
    expected = Esn.load(model_path).metadata.get("extra", {}).get("data_sha256", "")
    if expected and file_sha256(path) != expected:
        raise UsageError(
            f"{path} is not the dataset {model_path} was trained on (sha256 differs): "
            "refits need the model's own training data"
        )
    return data


def save_figures(
    found: Analysis, figures_dir: str | os.PathLike, *, memory_figures: bool = True
) -> list[Path]:
    """Writes the figures of `found` into `figures_dir` (`analysis.figures.write_figures`,
    and, with `memory_figures`, `write_memory_figures` when the memory was measured) and
    lists them under `found.results["figures"]`; returns their paths."""
    written = write_figures(
        figures_dir,
        found.trajectory,
        found.labels,
        found.pca_result,
        found.resolved,
        found.layout,
    )
    memory = found.results.get("memory")
    if memory_figures and memory is not None and found.stem_traces is not None:
        written += write_memory_figures(figures_dir, found.stem_traces, found.traced_cells, memory)
    found.results["figures"] = [str(p) for p in written]
    return written


def figure_outputs(found: Analysis, figures_dir: Path) -> dict[Path, Callable[[Path], None]]:
    """The figures of an analysis as path -> writer, for publishing them with other files
    (`engine.publish`); `found.results["figures"]` lists them. The memory's figures
    (`analysis.figures.MEMORY_FIGURES`) are not among them."""
    figures = [Path(figures_dir) / name for name in FIGURES.values()]
    drawn: dict[str, Path] = {}
    scratch: list[tempfile.TemporaryDirectory] = []

    def figure(name: str) -> Callable[[Path], None]:
        def write(path: Path) -> None:
            if not drawn:  # The figures are drawn together, once, beside their temporaries.
                scratch.append(tempfile.TemporaryDirectory(dir=path.parent, prefix=".figures-"))
                for drawn_path in save_figures(found, scratch[0].name, memory_figures=False):
                    drawn[drawn_path.name] = drawn_path
                found.results["figures"] = [str(p) for p in figures]
            os.replace(drawn.pop(name), path)
            if not drawn:
                scratch.pop().cleanup()

        return write

    found.results["figures"] = [str(p) for p in figures]
    return {path: figure(path.name) for path in figures}


def outputs(
    found: Analysis, *, out: Path, figures_dir: Path, rrd: Path
) -> dict[Path, Callable[[Path], None]]:
    """The files of an analysis as path -> writer, for publishing them with others
    (`engine.publish`): the figures, the results JSON (listing them) and the recording."""
    writers = figure_outputs(found, figures_dir)
    writers[out] = lambda path: write_result(path, found.results)
    writers[rrd] = lambda path: write_recording(path, found, memory=found.memory_record)
    return writers
