"""What a reservoir analysis found: the bundle of its results and their markdown report.

`Analysis` holds the JSON-ready results and the arrays behind them, so that figures
(`analysis.figures`) and recordings (`recording.analysis_log`) are drawn from one run
without re-running it; `experiments.analysis_pipeline.run_analysis` makes it.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from robotmaze.analysis.decoding import TimeResolved
from robotmaze.analysis.labels import StepLabels
from robotmaze.world.maze import MazeLayout
from robotmaze.world.trajectory import Trajectory

if TYPE_CHECKING:  # The memory module loads the reservoir: its type only, for the field.
    from robotmaze.analysis.memory import MemoryRecord

# The paper's decoding accuracies (figures 4-5): the next decision from reservoir states
# and from the 8 sensors.
PAPER = {"svm_states": 1.0, "knn_states": 1.0, "svm_sensors": 0.57, "knn_sensors": 0.43}
# When the paper's SVM on states settles on the next decision (its words).
PAPER_DECODABLE_AFTER = "a few dozen steps after the turn"


@dataclasses.dataclass
class Analysis:
    """Everything an analysis measured, for figures and recordings.

    Attributes:
      results: the JSON-ready results (see `experiments.analysis_pipeline.run_analysis`).
      trajectory: the closed loop analysed.
      labels: its `StepLabels`.
      pca_result: `pca.pca` of its states (with the (T, 3) "projection").
      resolved: `decoding.time_resolved` per "<classifier>_<source>".
      layout: the maze it ran in.
      model: the compiled MuJoCo model it ran (for the recording's 3D scene), or None.
      stem_traces: with the memory measured, the strongest splitter cells' activity over
        the stem by trajectory (`analysis.memory.stem_traces`), and `traced_cells` those
        cells; None and [] otherwise.
      memory_record: with the memory measured, the arrays its recording shows
        (`analysis.memory.record`: a splitter cell's activity, a transplant run); None
        otherwise.
    """

    results: dict[str, Any]
    trajectory: Trajectory
    labels: StepLabels
    pca_result: dict[str, Any]
    resolved: dict[str, TimeResolved]
    layout: MazeLayout
    model: Any = None
    stem_traces: dict[str, np.ndarray] | None = None
    traced_cells: list[int] = dataclasses.field(default_factory=list)
    memory_record: MemoryRecord | None = None


def markdown(results: dict[str, Any]) -> str:
    """The results as a short markdown report, beside the paper's numbers."""
    d, sep = results["decoding"], results["pca"]["separability"]
    ev = results["pca"]["explained_variance"]
    rows = "\n".join(
        f"| {key.replace('_', ' from ')} | {d[key]:.3f} | {PAPER[key]:.2f} |" for key in PAPER
    )
    after = d["decodable_after_steps"]
    stem = sep["stem_distance"]
    return (
        f"# Reservoir analysis\n\n{results['steps']} closed-loop steps, decisions "
        f"`{results['closed_loop']['decisions'] or '-'}`.\n\n"
        f"## Decoding the next decision\n\n{d['samples']} stem samples from {d['loops']} "
        f"loops, {d['split']} ({d['folds']} folds).\n\n| classifier | ours | paper |\n"
        f"|---|---|---|\n{rows}\n\nThe SVM on states settles on the following decision "
        f"{'-' if after is None else f'{after:.0f}'} steps (median) after a decision "
        f"(paper: {PAPER_DECODABLE_AFTER}).\n\n## PCA\n\nExplained variance of PC1-PC3: "
        + ", ".join(f"{v:.3f}" for v in ev[:3])
        + f".\nLinear accuracy on PC1-PC2: {sep['pc12_linear_accuracy']:.3f}; stem distance "
        f"(between / within, worst point): {'-' if stem is None else f'{stem:.2f}'}.\n"
        + memory_markdown(results.get("memory"))
    )


def _fraction(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _rate(count: int, runs: int, interval: list[float] | None) -> str:
    if not runs:
        return "-"
    spread = "" if interval is None else f" [{interval[0]:.2f}, {interval[1]:.2f}]"
    return f"{count}/{runs}{spread}"


def memory_markdown(memory: dict[str, Any] | None) -> str:
    """The "Where the memory lives" section of the report ("" when it was not measured)."""
    if not memory:
        return ""
    cells, body = memory["cells"], memory["body"]
    crossings = ", ".join(f"{k} {n}" for k, n in sorted(cells["crossings"].items())) or "none"
    lines = [
        "\n## Where the memory lives\n",
        f"Stem crossings: {crossings}. Fractions of the {cells['units']} units (ANCOVA of "
        f"the mean stem activity on the trajectory, lateral position and heading as "
        f"covariates, p < {cells['p_max']:g}, as Chaix-Eichel et al.):\n",
        "| cells | fraction |",
        "|---|---|",
        f"| splitter (LR vs RL) | {_fraction(memory['splitter_fraction'])} |",
        f"| prospective (LR vs LL) | {_fraction(memory['prospective_fraction'])} |",
        f"| retrospective (LR vs RR) | {_fraction(memory['retrospective_fraction'])} |",
        f"| place | {_fraction(memory['place_fraction'])} |",
        f"| head direction | {_fraction(memory['head_direction_fraction'])} |",
    ]
    forced = memory.get("forced")
    if forced:
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(forced["crossings"].items())) or "none"
        lines.append(
            f"\nProspective and retrospective cells from the reservoir driven open loop by the "
            f"tutor forced through RRLL (crossings: {kinds}; no readout feedback, so these are "
            f"the reservoir's own, trained or not): splitter "
            f"{_fraction(forced['splitter_fraction'])} there."
        )
        for row in forced.get("lesioned", []):
            if row["appeared"] is None:
                continue
            lines.append(
                f"After silencing {row['dose']:.0%} {row['kind']} units there: splitter "
                f"{_fraction(row['splitter_fraction'])}, {row['appeared']} splitter cells "
                f"appeared, {row['vanished']} vanished among the units left."
            )
    reference = memory.get("reference")
    if reference:
        lines.append(
            f"\nStrongest splitter cell: unit {reference['unit']}, F = {reference['f']:.1f}, "
            f"p = {reference['p']:.2g} (statsmodels; ours F = {reference['ours_f']:.1f})."
        )
    if memory["lesion"]:
        lines += [
            "\n### Lesions (units held at 0, out of the readout)\n",
            "| units | dose | readout | silenced (splitter cells) | alternating |",
            "|---|---|---|---|---|",
        ]
        for row in memory["lesion"]:
            lines.append(
                f"| {row['kind']} | {row['dose']:.0%} | {'refitted' if row['refit'] else 'kept'} "
                f"| {row['units']} ({row['splitters']}) | "
                f"{_rate(row['alternating'], row['runs'], row.get('interval'))} |"
            )
    transplant = memory["transplant"]
    if transplant["runs"]:
        lines += [
            "\n### Transplants at the stem's entry\n",
            "| run | next decision follows the reservoir | follows the body |",
            "|---|---|---|",
        ]
        for name, counts in (
            ("another passage's state, own body", transplant["state"]),
            ("own state, another passage's body", transplant["body"]),
            ("both transplants", transplant),
        ):
            reservoir, follows_body = (
                _rate(counts[key], counts["runs"], counts.get(f"{key}_interval"))
                for key in ("follows_reservoir", "follows_body")
            )
            lines.append(f"| {name} | {reservoir} | {follows_body} |")
        base, reset = transplant["baseline"], transplant["reset"]
        lines.append(
            f"\nUntouched passages restarted at the entry take their own loop in "
            f"{base['follows_passage']}/{base['runs']}; with the mean stem state the robot "
            f"takes the body's loop in {reset['follows_body']}/{reset['runs']} "
            f"(decisions `{reset['decisions'] or '-'}`, - = none)."
        )
    lateral = ", ".join(f"{k} {v:.3f} m" for k, v in sorted(body["lateral_m"].items()))
    lines.append(
        f"\n### What the body carries\n\nThe next decision from the body's lateral position "
        f"and heading alone: SVM {body['svm_body']:.3f}, KNN {body['knn_body']:.3f}; with the "
        f"position along the stem: SVM {body['svm_body_path']:.3f}, KNN "
        f"{body['knn_body_path']:.3f}; from the states with the pose regressed out: SVM "
        f"{body['svm_states_without_body']:.3f}, "
        f"KNN {body['knn_states_without_body']:.3f} ({body['samples']} stem samples; mean "
        f"lateral position before {lateral}).\n"
    )
    return "\n".join(lines)
