"""Where the mode lives: the reservoir states of a closed loop under a mode schedule.

One network alternates when no cue is lit and follows the cue when one is. Its states are
read three ways:

- *decoding* (an SVM, `decoding.make_classifier`, on loops it never saw: scikit-learn's
  `GroupKFold` over the loop index, as `decoding.decode`, so the steps of one stem pass and
  the loop around it are never on both sides of a split). Four questions, each asked of
  the states and of the inputs the network sees (the 8 sensors and the 2 cues), so that
  what the states add to the inputs shows:
  "mode_in_stem": the mode of the coming decision, from stem steps (where a cued decision's
  cue is lit: the inputs tell it too); "mode_cue_dark": the mode of the loop in progress,
  from the steps where no cue is lit (what the network remembers of the last stretch once
  the cue is gone; only the body's path could tell it from the inputs);
  "next_decision_uncued" and "next_decision_cued": the coming decision, from the stem steps
  before an uncued and before a cued decision (the first needs a memory of the last loop,
  the second only the cue).
- *clusters* of the stem states by mode x next decision (four groups) against the two
  decisions alone, the two modes alone and what the cue shows (three groups: dark, L, R:
  the uncued decisions together), measured by the silhouette (below) in the full
  reservoir space, and the distance between the four groups' centroids over their spread.
- *switching*: how many loops the network needed to follow each new stretch
  (`control.mode_scoring.loops_to_follow`), per kind of switch.

Why the silhouette: for each state it compares the mean distance to the states of its own
group with that to the nearest other group ((b - a) / max(a, b), averaged, in [-1, 1]), so
one number on one scale says how well a labelling cuts the states into separate clouds,
whatever the number of groups. Splitting one cloud into two lowers it (the nearest other
group is then as near as one's own), so the four-group labelling scores above the
two-decision one only if the mode really separates the states within each decision: four
sub-attractors. The centroid distances say which pairs are apart (above 1: further apart
than the states of a group are from their centroid).

The PCA (fitted on every step, as `analysis.pca`) gives the figure: PC1-PC2 by mode x next
decision (`write_figure`).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from sklearn.decomposition import PCA
from sklearn.metrics import silhouette_score
from sklearn.model_selection import cross_val_predict

from robotmaze.analysis.decoding import loop_folds, make_classifier
from robotmaze.analysis.figures import FIGURE_DPI
from robotmaze.analysis.labels import DECISIONS, StepLabels, check_features
from robotmaze.analysis.pca import PCA_COMPONENTS, PCA_SEED, PROJECTION_DIMS
from robotmaze.errors import UsageError
from robotmaze.files import atomic_path
from robotmaze.world.modes import ALTERNATE, CUED, MODE_LETTERS, MODE_NAMES
from robotmaze.world.trajectory import Trajectory

FIGURE_NAME = "experiment3_mode_states.png"
CLASSIFIER = "svm"
# Cue-dark steps given to the mode decoder: every this many steps of the run (neighbouring
# steps are nearly the same state, and an SVM on all ~10,000 would take minutes).
CUE_DARK_STRIDE_STEPS = 10
SPLIT = f"GroupKFold over loops (whole loops held out), {CLASSIFIER}, pooled accuracy"
LABELLINGS = ("decision", "mode", "cue_shown", "mode_x_decision")
# The decoding questions (module docstring): what each decodes, from which steps.
QUESTIONS = {
    "mode_in_stem": "mode of the coming decision, stem steps (a cue lit before a cued one)",
    "mode_cue_dark": "mode of the loop in progress, steps with no cue lit",
    "next_decision_uncued": "next decision, stem steps before an uncued decision",
    "next_decision_cued": "next decision, stem steps before a cued decision",
}
# The four groups: mode letter + next decision ("aL": an uncued L, "cR": a cued R).
GROUPS = tuple(f"{MODE_LETTERS[m]}{d}" for m in (ALTERNATE, CUED) for d in DECISIONS)
GROUP_COLORS = {"aL": "tab:blue", "aR": "tab:orange", "cL": "navy", "cR": "firebrick"}
GROUP_NAMES = {g: f"{'cues off' if g[0] == 'a' else 'cues on'}, next {g[1]}" for g in GROUPS}
UNLABELLED_COLOR = "0.8"


@dataclasses.dataclass(frozen=True)
class ModeStates:
    """What `analyse` found.

    Attributes:
      summary: the JSON-ready results (`analyse`).
      projection: (T, 3) the states on PC1-PC3.
      groups: (T,) each step's `GROUPS` name ("" where the next decision is unknown).
      in_stem: (T,) True at the stem steps the decoders and clusters use.
    """

    summary: dict[str, Any]
    projection: np.ndarray
    groups: np.ndarray
    in_stem: np.ndarray


def step_modes(labels: StepLabels, modes: str) -> tuple[np.ndarray, np.ndarray]:
    """(T,) the mode letter of the coming decision and (T,) that of the loop in progress at
    every step ("" where unknown), from `modes`, one letter per decision taken (at least as
    many as the run's decision events)."""
    index = labels.loop_index
    decisions = int(index.max()) if index.size else 0
    if len(modes) < decisions:
        raise ValueError(f"{decisions} decisions need as many modes, got {len(modes)}")
    table = np.array([*modes[:decisions], ""])
    coming = np.where(labels.labelled, table[np.minimum(index, decisions)], "")
    previous = np.where(index >= 1, table[np.maximum(index - 1, 0)], "")
    return coming, previous


def cross_validated(
    features: np.ndarray, labels: np.ndarray, groups: np.ndarray
) -> tuple[float | None, str]:
    """The SVM's accuracy on loops it never saw (`decoding.loop_folds`: `GroupKFold` over
    `groups`, as the decoding of the next decision splits) and ""; or None and why it
    cannot be measured (fewer than two loops, or a training fold holding one label only)."""
    try:
        folds = loop_folds(groups, labels)
    except UsageError as error:
        return None, str(error)
    predicted = cross_val_predict(make_classifier(CLASSIFIER), features, labels, cv=folds)
    return float(np.mean(predicted == labels)), ""


def _question(
    sources: dict[str, np.ndarray], rows: np.ndarray, labels: np.ndarray, groups: np.ndarray
) -> dict[str, Any]:
    """One decoding question on `rows`: the accuracy per source, the samples and loops."""
    found: dict[str, Any] = {"samples": int(rows.size), "loops": int(np.unique(groups[rows]).size)}
    found["labels"] = {
        str(k): int(n) for k, n in zip(*np.unique(labels[rows], return_counts=True), strict=True)
    }
    why = ""
    for name, features in sources.items():
        accuracy, why = cross_validated(features[rows], labels[rows], groups[rows])
        found[name] = accuracy
    found["not_measured"] = why or None
    return found


def _clusters(states: np.ndarray, group: np.ndarray) -> dict[str, Any]:
    """Silhouettes of the `LABELLINGS` of the stem states, and the four groups' centroid
    distances over their pooled spread (the module docstring)."""
    labellings = {
        "decision": np.array([g[1] for g in group]),
        "mode": np.array([g[0] for g in group]),
        "cue_shown": np.array([g if g[0] == MODE_LETTERS[CUED] else g[0] for g in group]),
        "mode_x_decision": group,
    }
    silhouettes = {
        name: float(silhouette_score(states, labelled))
        if 2 <= np.unique(labelled).size < labelled.size
        else None
        for name, labelled in labellings.items()
    }
    present = [g for g in GROUPS if (group == g).any()]
    means = {g: states[group == g].mean(axis=0) for g in present}
    squared = [np.sum((states[group == g] - means[g]) ** 2, axis=1) for g in present]
    spread = float(np.sqrt(np.mean(np.concatenate(squared)))) if present else 0.0
    ratios = {
        f"{a}-{b}": float(np.linalg.norm(means[a] - means[b]) / spread) if spread > 0 else None
        for i, a in enumerate(present)
        for b in present[i + 1 :]
    }
    scored = {k: v for k, v in silhouettes.items() if v is not None}
    return {
        "silhouette": silhouettes,
        "best_labelling": max(scored, key=scored.get) if scored else None,
        "centroid_distance_over_spread": ratios,
        "group_sizes": {g: int((group == g).sum()) for g in GROUPS},
        "space": "full reservoir state, euclidean",
    }


def switching(stretches: list[dict[str, Any]]) -> dict[str, Any]:
    """Per kind of switch ("to_cued", "to_alternate"), the loops each new stretch needed
    before it was followed (`loops_to_follow`, None: never), their histogram and mean."""
    found: dict[str, Any] = {}
    for mode in (CUED, ALTERNATE):
        loops = [s["loops_to_follow"] for s in stretches[1:] if s["mode"] == mode]
        settled = [n for n in loops if n is not None]
        histogram = {str(n): settled.count(n) for n in sorted(set(settled))}
        found[f"to_{mode}"] = {
            "loops_to_follow": loops,
            "histogram": {**histogram, "never": loops.count(None)},
            "mean_settled": float(np.mean(settled)) if settled else None,
        }
    return found


def analyse(
    states: np.ndarray,
    trajectory: Trajectory,
    labels: StepLabels,
    modes: str,
    stretches: list[dict[str, Any]],
) -> ModeStates:
    """The decoding, clusters, PCA and switching of one closed loop (module docstring).

    Args:
      states: (T, units) the reservoir state after each step's input.
      trajectory: the closed loop (its sensors and cues are the inputs decoded beside).
      labels: its `StepLabels`.
      modes: one mode letter per decision taken (the schedule's, `world.modes`).
      stretches: its switch-aware score's stretches (`mode_scoring.score`).

    Returns:
      `ModeStates`, whose summary holds "decoding" (per question of the module docstring
      {"states", "inputs": accuracy or None, "samples", "loops", "labels", "not_measured"}),
      "clusters" (`_clusters`: "silhouette" per labelling, "best_labelling",
      "centroid_distance_over_spread", "group_sizes"), "explained_variance" (the first
      `PCA_COMPONENTS`), "switching" (`switching`), "split".

    Raises:
      ValueError: if the states, labels and trajectory differ in length, or the modes are
        fewer than the decisions.
    """
    states = check_features("mode states", states)
    steps = states.shape[0]
    if labels.steps != steps or trajectory.steps != steps:
        raise ValueError(f"{steps} states need {steps} labels and steps of the trajectory")
    coming, previous = step_modes(labels, modes)
    inputs = np.hstack([trajectory.ranges, trajectory.cues]).astype(np.float64)
    sources = {"states": states, "inputs": inputs}
    groups = labels.loop_index
    stem = np.flatnonzero(labels.in_stem & labels.labelled)
    dark = ~trajectory.cues.any(axis=1) & (previous != "")
    dark_rows = np.flatnonzero(dark)[::CUE_DARK_STRIDE_STEPS]
    mode_names = np.array([MODE_NAMES.get(m, "") for m in coming])
    previous_names = np.array([MODE_NAMES.get(m, "") for m in previous])
    decoding = {
        "mode_in_stem": _question(sources, stem, mode_names, groups),
        "mode_cue_dark": _question(sources, dark_rows, previous_names, groups),
    }
    for name, mode in (("next_decision_uncued", ALTERNATE), ("next_decision_cued", CUED)):
        rows = stem[coming[stem] == MODE_LETTERS[mode]]
        decoding[name] = _question(sources, rows, labels.next_decision, groups)
    group = np.char.add(coming.astype(str), labels.next_decision.astype(str))
    group = np.where(labels.labelled & (coming != ""), group, "")
    components = min(PCA_COMPONENTS, steps, states.shape[1])
    fitted = PCA(n_components=components, random_state=PCA_SEED).fit(states)
    projection = np.zeros((steps, PROJECTION_DIMS))
    dims = min(PROJECTION_DIMS, components)
    projection[:, :dims] = fitted.transform(states)[:, :dims]
    in_stem = np.zeros(steps, bool)
    in_stem[stem] = True
    summary = {
        "decoding": decoding,
        "clusters": _clusters(states[stem], group[stem]),
        "explained_variance": [float(v) for v in fitted.explained_variance_ratio_],
        "switching": switching(stretches),
        "split": SPLIT,
    }
    return ModeStates(summary, projection, group, in_stem)


def figure(found: ModeStates, title: str = "") -> Figure:
    """PC1-PC2 of every step and of the stem steps, coloured by mode x next decision."""
    ev = [*found.summary["explained_variance"], 0.0, 0.0]
    fig = Figure(figsize=(12, 5.5), layout="constrained")
    panels = fig.subplots(1, 2)
    colors = np.array([GROUP_COLORS.get(str(g), UNLABELLED_COLOR) for g in found.groups])
    for ax, rows, what in (
        (panels[0], np.ones(found.groups.size, bool), "every step"),
        (panels[1], found.in_stem, "stem steps (decoded, clustered)"),
    ):
        ax.scatter(found.projection[rows, 0], found.projection[rows, 1], s=2, c=colors[rows])
        ax.set(
            xlabel=f"PC1 ({100 * ev[0]:.1f} %)",
            ylabel=f"PC2 ({100 * ev[1]:.1f} %)",
            title=f"Reservoir states, {what}",
        )
    handles = [
        Line2D([], [], ls="", marker="o", color=GROUP_COLORS[g], label=GROUP_NAMES[g])
        for g in GROUPS
    ]
    panels[1].legend(handles=handles, loc="best")
    if title:
        fig.suptitle(title)
    return fig


def write_figure(found: ModeStates, path: str | os.PathLike, title: str = "") -> Path:
    """`figure` saved as a PNG at `path`, atomically."""
    with atomic_path(Path(path), ".png") as tmp:
        figure(found, title).savefig(tmp, format="png", dpi=FIGURE_DPI)
    return Path(path)
