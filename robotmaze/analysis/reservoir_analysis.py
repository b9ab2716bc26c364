"""Reading the next decision out of the reservoir: PCA and classifiers on closed-loop states.

The study's claim (paper, "Reservoir state analysis" and "Reservoir State Prediction") is that
an ESN that alternates on its own holds the memory of what to do next in its dynamics: its
states fall on two sub-attractors, one per loop, and a plain classifier reads the coming
decision from them, while the 8 sensors alone do not tell it. This module measures that on a
closed loop driven by a trained model:

- `collect`: the closed loop from where training ended, with the reservoir state of every
  step (`rollout.run`'s observer hook); `step_labels`: what each step leads to.
- `pca`: explained variance, a 3D projection, and how separable the two sub-attractors are.
- `decode`: accuracy of an SVM or a KNN at telling the next decision from stem samples (the
  central corridor, where the paper took its 900 samples), tested on whole loops the
  classifier never saw (scikit-learn's `GroupKFold` over loops).
- `time_resolved`: the same classifiers applied at every step, and how soon after a decision
  the following one becomes decodable.
- `analyse`: all of it for a model file: a JSON of results, PNG figures and a Rerun recording.

Labels, for a step t of the run (decision events come from the itinerary, `Trajectory.events`):
`next_decision[t]` is the letter of the first decision event strictly after t ("" after the
last one), `loop[t]` the letter of the last decision at or before t ("" before the first),
`loop_index[t]` the number of decisions at or before t. A stem pass happens just before the
decision it leads to, so all samples of one stem pass share one `loop_index`: splitting by
`loop_index` keeps each pass, and the loop around it, on one side of a train/test split.
In a run that alternates, `next_decision` is the opposite of `loop` wherever both are set.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from dm_control.rl import control
from sklearn.base import ClassifierMixin
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from robotmaze.control import rollout
from robotmaze.errors import UsageError
from robotmaze.files import atomic_path, write_json
from robotmaze.recording import rollout_log as recording
from robotmaze.reservoir.esn import Esn
from robotmaze.world.maze import MazeLayout
from robotmaze.world.trajectory import Trajectory

# Constants.

LEFT, RIGHT = "L", "R"
DECISIONS = (LEFT, RIGHT)
CLASSIFIERS = ("svm", "knn")
DEFAULT_STEPS = 6_000  # Closed-loop steps analysed: about 15 loops of about 390 steps.
PCA_COMPONENTS = 10  # Explained-variance ratios reported.
PROJECTION_DIMS = 3  # Components kept for the 3D view.
DECODING_MAX_SAMPLES = 900  # Stem states given to the classifiers (the paper's count).
CV_FOLDS = 5  # GroupKFold splits over loops (fewer when there are fewer loops).
TIME_RESOLVED_STEPS = 2_000  # Window of the time-resolved prediction (the paper's figures).
STEM_POINTS_X_M = (1.1, 1.3, 1.5, 1.7, 1.9)  # Where along the stem passes are compared [m].
PAPER = {"svm_states": 1.0, "knn_states": 1.0, "svm_sensors": 0.57, "knn_sensors": 0.43}

FIGURES = {
    "pca": "analysis_pca.png",
    "predictions": "analysis_predictions.png",
    "trajectory": "analysis_trajectory.png",
}
FIGURE_DPI = 110

# Recording.
UNLABELLED_COLOR = (150, 150, 150)
CURRENT_COLOR = recording.ROBOT_COLOR
TRUTH_COLOR = (160, 160, 160)
TRAIL_STEPS = 60  # The current state's recent path in the 3D view [steps].
CLOUD_RADIUS_FRACTION = 0.004  # Of the projection's extent.
CURRENT_RADIUS_FRACTION = 0.02
TRAIL_RADIUS_FRACTION = 0.003
AXIS_LENGTH_FRACTION = 0.25  # PC axis arrows, of the extent.
EYE_DISTANCE_FRACTION = 1.8  # Camera distance from the cloud centre, of the extent.
PREDICTED_RADIUS_M = 0.025  # Points of the map coloured by the predicted decision.
PLOT_RANGE = (-1.3, 2.4)  # y range of the decoding plots (+1 = L, -1 = R; legend on top).
PLOT_WINDOW_STEPS = (-1_500, 300)  # Steps around the time cursor shown in the plots.


# Collecting a closed loop.


def collect(
    model: Esn,
    steps: int,
    *,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    start: tuple[float, float, float] | None = None,
    progress: bool = True,
) -> tuple[Trajectory, np.ndarray, control.Environment]:
    """Lets `model` drive alone for `steps` control steps and records its reservoir.

    The closed loop starts where training ended (`closed_loop_start` in the model file's
    metadata, or `start`), the reservoir state carried over, as in `experiment1.run_seed`.
    The model's state advances: it ends where the run ended.

    Returns:
      The trajectory (with `series["esn/heading"]`), the states (steps, units): row t is
      the reservoir state after the input of step t (the one that produced the heading of
      step t), and the environment (its task keeps the layout and the itinerary).

    Raises:
      UsageError: if the model is not trained or no start pose is known.
    """
    import robotmaze
    from robotmaze.control.esn_policy import EsnPolicy
    from robotmaze.world.task import CONTROL_TIMESTEP_S

    if not model.is_fitted:
        raise UsageError("analysis needs a trained ESN (robotmaze train)")
    if start is None:
        saved = model.metadata.get("extra", {}).get("closed_loop_start")
        if saved is None:
            raise UsageError(
                "the model has no closed_loop_start: save it with `robotmaze train` "
                "or pass start=(x, y, heading)"
            )
        start = tuple(saved)
    env = robotmaze.load(
        robot, seed=seed, time_limit=float("inf"), start=start, cues=model.config.n_inputs == 10
    )
    policy = EsnPolicy(model, env.task.robot, CONTROL_TIMESTEP_S)
    states = np.empty((steps, model.config.units)) if steps > 0 else np.empty((0, 0))

    def record(t: int) -> None:
        states[t] = model.state

    trajectory = rollout.run(
        env, policy, steps, progress=progress, description="analysis", observer=record
    )
    trajectory.series["esn/heading"] = trajectory.heading_command.copy()
    return trajectory, states, env


@dataclasses.dataclass(frozen=True)
class StepLabels:
    """What each step of a run leads to (see the module docstring for the definitions).

    Attributes:
      next_decision: (T,) "L", "R", or "" after the last decision.
      loop: (T,) the loop in progress, "L", "R", or "" before the first decision.
      loop_index: (T,) number of decisions at or before the step (0 before the first).
      in_stem: (T,) True where the robot is in the stem zone (the central corridor).
      x: (T,) robot x [m], to find points along the stem.
    """

    next_decision: np.ndarray
    loop: np.ndarray
    loop_index: np.ndarray
    in_stem: np.ndarray
    x: np.ndarray

    @property
    def steps(self) -> int:
        """Number of steps labelled."""
        return int(self.next_decision.shape[0])

    @property
    def labelled(self) -> np.ndarray:
        """(T,) True where the next decision is known."""
        return self.next_decision != ""

    def decision_steps(self) -> np.ndarray:
        """Steps of the decision events, in order."""
        return np.flatnonzero(np.diff(self.loop_index, prepend=0) > 0)


def step_labels(trajectory: Trajectory, layout: MazeLayout) -> StepLabels:
    """Labels every step of `trajectory` from its decision events and the stem zone."""
    steps = trajectory.steps
    next_decision = np.full(steps, "", dtype="<U1")
    loop = np.full(steps, "", dtype="<U1")
    loop_index = np.zeros(steps, dtype=np.int64)
    previous = 0
    for k, event in enumerate(e for e in trajectory.events if e.kind == "decision"):
        next_decision[previous : event.step] = event.label
        loop[event.step :] = event.label
        loop_index[event.step :] = k + 1
        previous = event.step
    xmin, ymin, xmax, ymax = layout.zones["stem"]
    x, y = trajectory.pose[:, 0], trajectory.pose[:, 1]
    in_stem = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
    return StepLabels(next_decision, loop, loop_index, in_stem, x.copy())


def stem_samples(labels: StepLabels, max_samples: int = DECODING_MAX_SAMPLES) -> np.ndarray:
    """Indices of the classifiers' samples: labelled stem steps, the first `max_samples`.

    Raises:
      UsageError: if there is no labelled stem step.
    """
    index = np.flatnonzero(labels.in_stem & labels.labelled)[:max_samples]
    if index.size == 0:
        raise UsageError("no stem pass before a decision: run the closed loop longer")
    return index


# Checks.


def _check_rows(what: str, **arrays: np.ndarray) -> int:
    """The common number of rows of `arrays`; UsageError if they differ or are empty."""
    rows = {name: int(np.shape(a)[0]) if np.ndim(a) else 0 for name, a in arrays.items()}
    if len(set(rows.values())) > 1:
        listed = ", ".join(f"{name} has {n}" for name, n in rows.items())
        raise UsageError(f"{what}: inputs must have one row per step ({listed})")
    n = next(iter(rows.values()))
    if n == 0:
        raise UsageError(f"{what}: no samples")
    return n


def _check_features(what: str, features: np.ndarray) -> np.ndarray:
    array = np.asarray(features, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] == 0:
        raise UsageError(f"{what}: features must be a (samples, features) array, got {array.shape}")
    if not np.isfinite(array).all():
        raise UsageError(f"{what}: features hold NaN or infinite values")
    return array


def _check_decisions(what: str, labels: np.ndarray) -> np.ndarray:
    """`labels` as a str array of "L"/"R"; UsageError for anything else or one class only."""
    array = np.asarray(labels).astype(str)
    bad = sorted(set(np.unique(array)) - set(DECISIONS))
    if bad:
        raise UsageError(f"{what}: labels must be 'L' or 'R', got {', '.join(map(repr, bad))}")
    missing = [d for d in DECISIONS if not (array == d).any()]
    if missing:
        raise UsageError(f"{what}: needs samples of both decisions, none of {missing[0]!r}")
    return array


# PCA.


def pca(states: np.ndarray, labels: StepLabels) -> dict[str, Any]:
    """PCA of the reservoir states of a run and the separability of its two sub-attractors.

    The PCA is fitted on every step (the paper: "for each position of the robot").

    Returns:
      "explained_variance": explained-variance ratios of the first `PCA_COMPONENTS`;
      "projection": (T, 3) states on PC1-PC3 (an array, not for JSON);
      "separability": {
        "pc12_linear_accuracy": training accuracy of a logistic regression on standardised
          (PC1, PC2) of every labelled step, labels = next decision. 1.0 means the two
          sub-attractors are linearly separable in the plane the paper shows.
        "stem_distance": the smallest, over `STEM_POINTS_X_M`, of the ratio between the
          distance of the mean L-bound and mean R-bound states (full reservoir space) at
          that point of the stem and the within-class spread there (RMS distance of the
          passes to their class mean). Each stem pass contributes its first state at or
          past the point. Above 1, the two kinds of pass are further apart than passes of
          one kind are from each other. None if a point has no pass of one kind.
        "stem_profile": {"x_m", "between", "within", "ratio", "passes"} per point.
      }

    Raises:
      UsageError: if states and labels differ in length, states are not a finite 2-D
        array, or one decision has no labelled step.
    """
    n = _check_rows("pca", states=np.asarray(states), labels=labels.next_decision)
    _check_rows(
        "pca",
        labels=labels.next_decision,
        loop_index=labels.loop_index,
        in_stem=labels.in_stem,
        x=labels.x,
    )
    states = _check_features("pca", states)
    labelled = labels.labelled
    _check_decisions("pca", labels.next_decision[labelled])
    components = min(PCA_COMPONENTS, n, states.shape[1])
    fitted = PCA(n_components=components).fit(states)
    projection = fitted.transform(states)
    dims = min(PROJECTION_DIMS, components)
    projection3 = np.zeros((n, PROJECTION_DIMS))
    projection3[:, :dims] = projection[:, :dims]

    plane = projection3[labelled, :2]
    linear = make_pipeline(StandardScaler(), LogisticRegression())
    linear.fit(plane, labels.next_decision[labelled])
    accuracy = float(linear.score(plane, labels.next_decision[labelled]))
    profile = _stem_profile(states, labels)
    ratios = profile["ratio"]
    return {
        "explained_variance": [float(v) for v in fitted.explained_variance_ratio_],
        "projection": projection3,
        "separability": {
            "pc12_linear_accuracy": accuracy,
            "stem_distance": None if None in ratios or not ratios else float(min(ratios)),
            "stem_profile": profile,
        },
    }


def stem_crossings(labels: StepLabels) -> list[dict[str, np.ndarray]]:
    """For each point of `STEM_POINTS_X_M`: the step at which each stem pass first reaches
    it, by the pass's next decision ({"L": steps, "R": steps}). One pass = the labelled stem
    steps of one loop index."""
    stem = labels.in_stem & labels.labelled
    passes = np.unique(labels.loop_index[stem])
    crossings = []
    for point in STEM_POINTS_X_M:
        chosen: dict[str, list[int]] = {d: [] for d in DECISIONS}
        for p in passes:
            index = np.flatnonzero(stem & (labels.loop_index == p) & (labels.x >= point))
            if index.size:
                chosen[str(labels.next_decision[index[0]])].append(int(index[0]))
        crossings.append({d: np.array(v, dtype=np.int64) for d, v in chosen.items()})
    return crossings


def _stem_profile(states: np.ndarray, labels: StepLabels) -> dict[str, list]:
    """Between- and within-class distances of stem passes at `STEM_POINTS_X_M` (see `pca`)."""
    profile: dict[str, list] = {"x_m": [], "between": [], "within": [], "ratio": [], "passes": []}
    for point, chosen in zip(STEM_POINTS_X_M, stem_crossings(labels), strict=True):
        profile["x_m"].append(point)
        profile["passes"].append({d: int(v.size) for d, v in chosen.items()})
        if not all(v.size for v in chosen.values()):
            for key in ("between", "within", "ratio"):
                profile[key].append(None)
            continue
        means = {d: states[v].mean(axis=0) for d, v in chosen.items()}
        between = float(np.linalg.norm(means[LEFT] - means[RIGHT]))
        squared = np.concatenate(
            [np.sum((states[v] - means[d]) ** 2, axis=1) for d, v in chosen.items()]
        )
        within = float(np.sqrt(np.mean(squared)))
        profile["between"].append(between)
        profile["within"].append(within)
        profile["ratio"].append(between / within if within > 0 else None)
    return profile


def stem_path(trajectory: Trajectory, labels: StepLabels) -> dict[str, list]:
    """How the robot's own path in the stem differs between L-bound and R-bound passes.

    What the sensors can tell: at each point of `STEM_POINTS_X_M`, the mean y of the L-bound
    passes minus that of the R-bound ones [m], and the same for the heading wrapped to
    [-pi, pi] [rad] (None where a kind of pass is missing). A lateral offset that depends on
    the loop just completed is a memory carried by the body, not by the reservoir.
    """
    y = trajectory.pose[:, 1]
    heading = np.angle(np.exp(1j * trajectory.pose[:, 2]))
    result: dict[str, list] = {"x_m": [], "y_offset_m": [], "heading_offset_rad": []}
    for point, chosen in zip(STEM_POINTS_X_M, stem_crossings(labels), strict=True):
        result["x_m"].append(point)
        both = all(v.size for v in chosen.values())
        for key, values in (("y_offset_m", y), ("heading_offset_rad", heading)):
            offset = values[chosen[LEFT]].mean() - values[chosen[RIGHT]].mean() if both else None
            result[key].append(None if offset is None else float(offset))
    return result


# Decoding.


def make_classifier(name: str) -> ClassifierMixin:
    """A fresh classifier: "svm" = `SVC()` (scikit-learn defaults: RBF kernel, C = 1,
    gamma "scale", as the reference code), "knn" = `KNeighborsClassifier()` (5 neighbours).
    Features are used as they are, unscaled, as in the reference."""
    if name == "svm":
        return SVC()
    if name == "knn":
        return KNeighborsClassifier()
    raise UsageError(f"classifier must be one of {', '.join(CLASSIFIERS)}, got {name!r}")


def _folds(groups: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(train sample indices, held-out groups) of `GroupKFold` over `groups`."""
    unique = np.unique(groups)
    if unique.size < 2:
        raise UsageError(f"decoding needs samples from at least 2 loops, got {unique.size}")
    splitter = GroupKFold(n_splits=min(CV_FOLDS, unique.size))
    for train, test in splitter.split(np.zeros((groups.size, 1)), groups=groups):
        yield train, np.unique(groups[test])


def _fit(name: str, features: np.ndarray, labels: np.ndarray) -> ClassifierMixin:
    present = np.unique(labels)
    if present.size < 2:
        raise UsageError(
            f"decoding: a training fold holds only {present[0]!r} samples; run more loops"
        )
    return make_classifier(name).fit(features, labels)


def decode(
    features: np.ndarray, labels: np.ndarray, groups: np.ndarray, *, classifier: str = "svm"
) -> float:
    """Accuracy at predicting the next decision from `features`, on loops never trained on.

    The samples are split by `groups` (the loop index) with scikit-learn's `GroupKFold`
    (`CV_FOLDS` splits, fewer if there are fewer loops): each split trains the classifier
    (`make_classifier`) on the other loops and predicts its own; the accuracy is the fraction
    of all samples predicted right when held out.

    Args:
      features: (N, F) reservoir states or sensor values, one row per sample.
      labels: (N,) "L" or "R", the decision at the next intersection.
      groups: (N,) loop index of each sample.
      classifier: "svm" or "knn".

    Raises:
      UsageError: on inputs of different lengths, labels other than L/R, one class only,
        fewer than two loops, or an unknown classifier.
    """
    _check_rows(
        "decode",
        features=np.asarray(features),
        labels=np.asarray(labels),
        groups=np.asarray(groups),
    )
    features = _check_features("decode", features)
    labels = _check_decisions("decode", labels)
    groups = np.asarray(groups)
    make_classifier(classifier)
    correct = 0
    for train, test_groups in _folds(groups):
        test = np.isin(groups, test_groups)
        model = _fit(classifier, features[train], labels[train])
        correct += int(np.sum(model.predict(features[test]) == labels[test]))
    return correct / labels.size


@dataclasses.dataclass
class TimeResolved:
    """A classifier's prediction of the next decision at every step of a run.

    Attributes:
      predictions: (T,) "L" or "R" at every step; the prediction at a step comes from a
        classifier that was not trained on that step's loop.
      window: (start, stop) steps of the evaluation window (the last `TIME_RESOLVED_STEPS`).
      accuracy: fraction of labelled steps of the window predicted right (every position,
        not just the stem).
      decision_steps: steps of the decisions whose following interval lies in the window.
      decodable_after: for each of them, the number of steps after the decision until the
        prediction settles on the following decision: the first offset from which every
        prediction up to the following decision is that decision (0 = right from the turn);
        None if the prediction is wrong just before the following decision.
      interval_steps: for each of them, the steps until the following decision (a loop).
    """

    predictions: np.ndarray
    window: tuple[int, int]
    accuracy: float | None
    decision_steps: list[int]
    decodable_after: list[int | None]
    interval_steps: list[int]

    @property
    def decodable_after_steps(self) -> float | None:
        """Median of `decodable_after` over the decisions that settled (None if none did)."""
        settled = [d for d in self.decodable_after if d is not None]
        return float(np.median(settled)) if settled else None

    def summary(self) -> dict[str, Any]:
        """The JSON-ready numbers (no per-step arrays)."""
        return {
            "window": list(self.window),
            "accuracy": self.accuracy,
            "decision_steps": self.decision_steps,
            "decodable_after": self.decodable_after,
            "decodable_after_steps": self.decodable_after_steps,
            "interval_steps": self.interval_steps,
        }


def time_resolved(
    features: np.ndarray,
    labels: StepLabels,
    samples: np.ndarray,
    *,
    classifier: str = "svm",
    window_steps: int = TIME_RESOLVED_STEPS,
) -> TimeResolved:
    """Predicts the next decision at every step from classifiers trained on stem samples.

    The training samples are `features[samples]` (stem states, see `stem_samples`) with
    their next decision, split by loop as in `decode`: the classifier of each split predicts
    every step (stem or not) of the loops it held out; steps of loops with no sample (the
    run's last, unfinished loop) are predicted by a classifier trained on all samples.
    `decodable_after` is then measured after each decision in the last `window_steps`.

    Args:
      features: (T, F) one row per step of the run.
      labels: the run's `StepLabels`.
      samples: indices of the training samples (labelled steps).
      classifier: "svm" or "knn".
      window_steps: length of the evaluation window [steps].

    Raises:
      UsageError: on mismatched lengths, samples outside the run or unlabelled, or what
        `decode` refuses.
    """
    steps = _check_rows("time_resolved", features=np.asarray(features), labels=labels.next_decision)
    features = _check_features("time_resolved", features)
    samples = np.asarray(samples, dtype=np.int64)
    if samples.ndim != 1 or samples.size == 0 or samples.min() < 0 or samples.max() >= steps:
        raise UsageError(f"time_resolved: samples must be step indices in [0, {steps})")
    targets = _check_decisions("time_resolved", labels.next_decision[samples])
    if window_steps < 1:
        raise UsageError(f"time_resolved: window_steps must be at least 1, got {window_steps}")
    make_classifier(classifier)
    groups = labels.loop_index[samples]
    predictions = np.full(steps, "", dtype="<U1")
    for train, test_groups in _folds(groups):
        model = _fit(classifier, features[samples[train]], targets[train])
        rows = np.isin(labels.loop_index, test_groups)
        predictions[rows] = model.predict(features[rows])
    rest = predictions == ""
    if rest.any():
        predictions[rest] = _fit(classifier, features[samples], targets).predict(features[rest])

    start = max(0, steps - window_steps)
    in_window = np.zeros(steps, dtype=bool)
    in_window[start:] = True
    scored = in_window & labels.labelled
    accuracy = float(np.mean(predictions[scored] == labels.next_decision[scored]))
    decisions = labels.decision_steps()
    chosen, after, intervals = [], [], []
    for a, b in itertools.pairwise(decisions):
        if a < start:
            continue
        right = predictions[a:b] == labels.next_decision[a]
        wrong = np.flatnonzero(~right)
        chosen.append(int(a))
        intervals.append(int(b - a))
        after.append(None if not right[-1] else int(wrong[-1] + 1) if wrong.size else 0)
    return TimeResolved(
        predictions=predictions,
        window=(start, steps),
        accuracy=accuracy if scored.any() else None,
        decision_steps=chosen,
        decodable_after=after,
        interval_steps=intervals,
    )


# The whole analysis.


@dataclasses.dataclass
class Analysis:
    """Everything an analysis measured, for figures and recordings (`run_analysis`)."""

    results: dict[str, Any]
    trajectory: Trajectory
    labels: StepLabels
    pca_result: dict[str, Any]
    resolved: dict[str, TimeResolved]
    layout: MazeLayout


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
) -> dict[str, Any]:
    """Runs a model's closed loop and analyses its reservoir: PCA, decoding, timing.

    Args:
      model_path: a model file written by `robotmaze train`.
      steps: closed-loop steps (the paper's PCA: 5000 steps, 7 loops).
      rrd: if given, a Rerun recording of it all (see `write_recording`).
      out: if given, the results as JSON (atomically).
      figures_dir: where the PNG figures `FIGURES` go; None for none.
      robot, seed: as `robotmaze.load`.
      progress: show the closed loop's progress bar.

    Returns:
      `run_analysis(...).results`, with the figures written listed under "figures".

    Raises:
      UsageError: as `run_analysis`.
    """
    found = run_analysis(model_path, steps=steps, robot=robot, seed=seed, progress=progress)
    results, timings = found.results, found.results["timings"]
    if figures_dir is not None:
        tick = time.perf_counter()
        written = write_figures(
            figures_dir, found.trajectory, found.labels, found.pca_result, found.resolved,
            found.layout,
        )  # fmt: skip
        results["figures"] = [str(p) for p in written]
        timings["figures_s"] = time.perf_counter() - tick
    if rrd is not None:
        tick = time.perf_counter()
        write_recording(rrd, found)
        timings["recording_s"] = time.perf_counter() - tick
    timings["total_s"] += sum(timings.get(k, 0.0) for k in ("figures_s", "recording_s"))
    if out is not None:
        write_json(out, results)
    return results


def run_analysis(
    model_path: str | os.PathLike,
    *,
    steps: int = DEFAULT_STEPS,
    robot: str | os.PathLike | None = None,
    seed: int = 0,
    progress: bool = True,
) -> Analysis:
    """The closed loop of a model file and the analysis of its reservoir (see `analyse`).

    Returns:
      An `Analysis` whose results hold:
      The results: "pca" {"explained_variance", "separability"}, "decoding" {"svm_states",
      "knn_states", "svm_sensors", "knn_sensors", "samples", "decodable_after_steps" (the
      SVM on states), "time_resolved" per classifier, the split used}, the run's
      "closed_loop" summary, "paper", "figures", "timings".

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
    pca_result = pca(states, labels)
    timings["pca_s"] = time.perf_counter() - tick

    tick = time.perf_counter()
    samples = stem_samples(labels)
    groups = labels.loop_index[samples]
    targets = labels.next_decision[samples]
    inputs = {"states": states, "sensors": trajectory.ranges}
    decoding: dict[str, Any] = {}
    resolved: dict[str, TimeResolved] = {}
    for source, features in inputs.items():
        for name in CLASSIFIERS:
            key = f"{name}_{source}"
            decoding[key] = decode(features[samples], targets, groups, classifier=name)
            resolved[key] = time_resolved(features, labels, samples, classifier=name)
    decoding["samples"] = int(samples.size)
    decoding["loops"] = int(np.unique(groups).size)
    decoding["folds"] = min(CV_FOLDS, decoding["loops"])
    decoding["split"] = "GroupKFold over loops (whole loops held out), pooled accuracy"
    decoding["decodable_after_steps"] = resolved["svm_states"].decodable_after_steps
    decoding["stem_path"] = stem_path(trajectory, labels)
    decoding["time_resolved"] = {key: r.summary() for key, r in resolved.items()}
    timings["decoding_s"] = time.perf_counter() - tick

    summary = rollout.summarize(env, trajectory)
    results: dict[str, Any] = {
        "model": str(model_path),
        "steps": steps,
        "closed_loop": {
            k: summary[k]
            for k in (
                "decisions",
                "decision_steps",
                "collisions",
                "first_failure_step",
                "first_failure_kind",
                "alternation_accuracy",
            )
        },
        "pca": {
            "explained_variance": pca_result["explained_variance"],
            "separability": pca_result["separability"],
        },
        "decoding": decoding,
        "paper": {**PAPER, "decodable_after": "a few dozen steps after the turn"},
        "figures": [],
        "timings": timings,
    }
    timings["total_s"] = time.perf_counter() - started
    return Analysis(results, trajectory, labels, pca_result, resolved, layout)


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
        "(paper: a few dozen).\n\n## PCA\n\nExplained variance of PC1-PC3: "
        + ", ".join(f"{v:.3f}" for v in ev[:3])
        + f".\nLinear accuracy on PC1-PC2: {sep['pc12_linear_accuracy']:.3f}; stem distance "
        f"(between / within, worst point): {'-' if stem is None else f'{stem:.2f}'}.\n"
    )


# Figures.


def write_figures(
    figures_dir: str | os.PathLike,
    trajectory: Trajectory,
    labels: StepLabels,
    pca_result: dict[str, Any],
    resolved: dict[str, TimeResolved],
    layout: MazeLayout,
) -> list[Path]:
    """Writes the PNG figures `FIGURES` into `figures_dir`, each atomically.

    `analysis_pca.png`: PC1-PC2 coloured by next decision and by loop in progress, PC1-PC3
    in 3D, and the map of positions (the paper's figure 6); `analysis_predictions.png`: the
    classifiers' predictions over the time-resolved window, from states and from sensors
    (figures 4-5, top); `analysis_trajectory.png`: the window's trajectory coloured by the
    SVM's prediction, from states and from sensors (figures 4-5, bottom).

    Raises:
      UsageError: if matplotlib is not installed.
    """
    try:
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
    except ImportError as error:
        raise UsageError("figures need matplotlib: pip install matplotlib") from error

    def color(letters: np.ndarray) -> np.ndarray:
        table = {**recording.LOOP_COLORS, "": UNLABELLED_COLOR}
        return np.array([table[str(c)] for c in letters]) / 255.0

    legend = [
        Line2D([], [], ls="", marker="o", color=np.array(recording.LOOP_COLORS[d]) / 255, label=d)
        for d in DECISIONS
    ]
    directory = Path(figures_dir)
    projection = pca_result["projection"]
    ev = pca_result["explained_variance"] + [0.0] * PROJECTION_DIMS
    axis = [f"PC{i + 1} ({100 * ev[i]:.1f} %)" for i in range(PROJECTION_DIMS)]
    xy = trajectory.pose[:, :2]
    start, stop = resolved["svm_states"].window
    written = []

    fig = Figure(figsize=(12, 10), layout="constrained")
    panels = fig.subplots(2, 2)
    for ax, letters, title in (
        (panels[0, 0], labels.next_decision, "coloured by the next decision"),
        (panels[0, 1], labels.loop, "coloured by the loop in progress"),
    ):
        ax.scatter(projection[:, 0], projection[:, 1], s=2, c=color(letters))
        ax.set(xlabel=axis[0], ylabel=axis[1], title=f"Reservoir states, {title}")
        ax.legend(handles=legend, loc="best")
    panels[1, 0].remove()
    ax3 = fig.add_subplot(2, 2, 3, projection="3d")
    ax3.scatter(*projection.T, s=1, c=color(labels.next_decision))
    ax3.set(xlabel=axis[0], ylabel=axis[1], zlabel=axis[2], title="PC1-PC3, next decision")
    _draw_map(panels[1, 1], layout)
    panels[1, 1].scatter(xy[:, 0], xy[:, 1], s=2, c=color(labels.next_decision))
    panels[1, 1].set_title(f"Positions, {trajectory.steps} steps, coloured by next decision")
    written.append(_save(fig, directory / FIGURES["pca"]))

    fig = Figure(figsize=(12, 6), layout="constrained")
    steps = np.arange(start, stop)
    truth = np.array([_signed(c) for c in labels.next_decision[start:stop]])
    for ax, source in zip(fig.subplots(2, 1, sharex=True), ("states", "sensors"), strict=True):
        ax.fill_between(steps, 0, truth, step="post", color="0.85", label="next decision")
        for s in labels.decision_steps():
            if start <= s < stop:
                ax.axvline(s, color="0.5", lw=0.8, ls=":")
        svm = resolved[f"svm_{source}"].predictions[start:stop]
        knn = resolved[f"knn_{source}"].predictions[start:stop]
        ax.plot(steps, [_signed(c) for c in knn], lw=1.2, color="tab:green", label="KNN")
        ax.plot(steps, [0.9 * _signed(c) for c in svm], ".", ms=2, color="tab:red", label="SVM")
        acc = {n: resolved[f"{n}_{source}"].accuracy for n in CLASSIFIERS}
        ax.set(
            ylim=(-1.3, 1.3),
            yticks=[-1, 1],
            yticklabels=["R", "L"],
            title=f"Next decision predicted from the {source} (window accuracy: SVM "
            f"{acc['svm']:.2f}, KNN {acc['knn']:.2f}; dotted lines: decisions)",
        )
        ax.legend(loc="upper right", ncols=3)
    ax.set_xlabel("step")
    written.append(_save(fig, directory / FIGURES["predictions"]))

    fig = Figure(figsize=(10, 8), layout="constrained")
    for ax, source in zip(fig.subplots(1, 2), ("states", "sensors"), strict=True):
        _draw_map(ax, layout)
        predicted = resolved[f"svm_{source}"].predictions[start:stop]
        ax.scatter(xy[start:stop, 0], xy[start:stop, 1], s=4, c=color(predicted))
        ax.set_title(f"SVM prediction from the {source}\nsteps {start}-{stop}")
        ax.legend(handles=legend, loc="upper right")
    written.append(_save(fig, directory / FIGURES["trajectory"]))
    return written


def _signed(letter: str) -> float:
    """+1 for L, -1 for R, 0 for unknown (the plots' and the recording's convention)."""
    return 1.0 if letter == LEFT else -1.0 if letter == RIGHT else 0.0


def _draw_map(ax: Any, layout: MazeLayout) -> None:
    """The maze walls on matplotlib axes, in metres, +y up."""
    from matplotlib.patches import Polygon

    for corners in layout.walls:
        ax.add_patch(Polygon(corners, closed=True, color="0.6"))
    width, height = layout.size
    margin = recording.MAP_MARGIN_M
    ax.set(
        xlim=(-margin, width + margin),
        ylim=(-margin, height + margin),
        aspect="equal",
        xlabel="x [m]",
        ylabel="y [m]",
    )


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=FIGURE_DPI)
    return path


# Recording.


def analysis_blueprint(
    maze_size: tuple[float, float], cloud: tuple[np.ndarray, np.ndarray] | None = None
) -> rrb.Blueprint:
    """The map, the PCA cloud and the predictions side by side (`analysis_view`); the
    rollout and the results in further tabs."""
    return recording.blueprint(
        analysis_view(maze_size, cloud),
        recording.rollout_view("run", maze_size=maze_size, name="rollout"),
        rrb.TextDocumentView(name="results", origin="/results"),
    )


def pca_view(cloud: tuple[np.ndarray, np.ndarray] | None = None, prefix: str = "") -> rrb.View:
    """The 3D PCA cloud with the current state moving through it (entities of
    `log_analysis` under `prefix`).

    `cloud` (min corner, max corner) of the PCA projection places the 3D camera so that the
    whole cloud is in view (the viewer's default is too close).
    """
    return rrb.Spatial3DView(
        name="reservoir PCA (PC1-PC3; white: current state)",
        origin=_under(prefix, "reservoir"),
        eye_controls=_eye(cloud) if cloud is not None else None,
    )


def decoding_view(source: str, prefix: str = "") -> rrb.View:
    """The next decision decoded from `source` ("states" or "sensors") against the truth,
    around the time cursor."""
    window = rrb.VisibleTimeRange(
        recording.TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[0]),
        end=rrb.TimeRangeBoundary.cursor_relative(seq=PLOT_WINDOW_STEPS[1]),
    )
    origin = _under(prefix, "decoding")
    return rrb.TimeSeriesView(
        name=f"next decision from the {source} (+1 L, -1 R)",
        origin=origin,
        contents=[f"{origin}/truth", *(f"{origin}/{n}_{source}" for n in CLASSIFIERS)],
        axis_y=rrb.ScalarAxis(range=PLOT_RANGE),
        plot_legend=rrb.PlotLegend(corner="LeftTop"),
        time_ranges=window,
    )


def _under(prefix: str, path: str) -> str:
    return "/" + "/".join(p for p in (prefix.strip("/"), path) if p)


def analysis_view(
    maze_size: tuple[float, float],
    cloud: tuple[np.ndarray, np.ndarray] | None = None,
    prefix: str = "",
) -> rrb.Container:
    """The map coloured by the SVM's predictions, the PCA cloud and the decoding plots."""
    return rrb.Horizontal(
        recording.map_view(
            _under(prefix, "run"),
            maze_size=maze_size,
            name=f"maze: SVM on states, last {TIME_RESOLVED_STEPS} steps",
        ),
        pca_view(cloud, prefix),
        rrb.Vertical(decoding_view("states", prefix), decoding_view("sensors", prefix)),
        column_shares=[2, 3, 3],
        name="analysis",
    )


def _eye(cloud: tuple[np.ndarray, np.ndarray]) -> rrb.EyeControls3D:
    """An orbital camera looking at the cloud's centre from a corner above it."""
    low, high = (np.asarray(c, dtype=np.float64) for c in cloud)
    centre = 0.5 * (low + high)
    extent = float(np.max(high - low)) or 1.0
    direction = np.array([1.0, -1.0, 0.8]) / np.linalg.norm([1.0, -1.0, 0.8])
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=centre + EYE_DISTANCE_FRACTION * extent * direction,
        look_target=centre,
        eye_up=[0.0, 0.0, 1.0],
    )


def write_recording(path: str | os.PathLike, found: Analysis) -> None:
    """A Rerun recording of the analysis (blueprint: `analysis_blueprint`; entities: see
    `log_analysis`)."""
    cloud = _cloud(found)
    with recording.recording_file(
        path, analysis_blueprint(found.layout.size, cloud), recording_name="reservoir analysis"
    ) as rec:
        log_analysis(rec, found)


def _cloud(found: Analysis) -> tuple[np.ndarray, np.ndarray]:
    projection = np.asarray(found.pca_result["projection"], dtype=np.float32)
    return projection.min(axis=0), projection.max(axis=0)


def log_analysis(rec: rr.RecordingStream, found: Analysis, prefix: str = "") -> None:
    """Logs an analysis into `rec`, every entity under `prefix`.

    Entities: the rollout under `run` (`recording.log_rollout`); `reservoir/pca` (static
    cloud of PC1-PC3, coloured by next decision, grey where unknown), `reservoir/pca/current`
    (the current state on `step`) and `reservoir/pca/trail` (its last `TRAIL_STEPS` steps);
    `decoding/truth` and `decoding/<classifier>_<source>` (+1 = L, -1 = R on `step`);
    `run/maze/predicted` (static: the time-resolved window's positions coloured by the SVM's
    prediction from states); `results` (static markdown). Per-step data goes in columns.
    """
    trajectory, labels, layout = found.trajectory, found.labels, found.layout
    resolved, results = found.resolved, found.results

    def at(path: str) -> str:
        return _under(prefix, path)[1:]

    steps = trajectory.steps
    projection = np.asarray(found.pca_result["projection"], dtype=np.float32)
    extent = float(np.ptp(projection, axis=0).max()) or 1.0
    colors = {**recording.LOOP_COLORS, "": UNLABELLED_COLOR}
    time_column = [rr.TimeColumn(recording.TIMELINE, sequence=np.arange(steps))]
    recording.log_rollout(rec, layout, trajectory, prefix=at("run"), description=markdown(results))
    rec.log(
        at("reservoir/pca"),
        rr.Points3D(
            projection,
            colors=np.array([colors[str(c)] for c in labels.next_decision], np.uint8),
            radii=CLOUD_RADIUS_FRACTION * extent,
        ),
        static=True,
        strict=True,
    )
    rec.log(
        at("reservoir/axes"),
        rr.Arrows3D(
            origins=np.tile(projection.min(axis=0), (PROJECTION_DIMS, 1)),
            vectors=AXIS_LENGTH_FRACTION * extent * np.eye(PROJECTION_DIMS),
            labels=[f"PC{i + 1}" for i in range(PROJECTION_DIMS)],
            colors=[(220, 60, 60), (60, 200, 60), (80, 120, 255)],
        ),
        static=True,
        strict=True,
    )
    rec.log(
        at("reservoir/pca/current"),
        rr.Points3D.from_fields(radii=CURRENT_RADIUS_FRACTION * extent, colors=CURRENT_COLOR),
        static=True,
        strict=True,
    )
    rec.send_columns(
        at("reservoir/pca/current"),
        time_column,
        rr.Points3D.columns(positions=projection),
        strict=True,
    )
    rec.log(
        at("reservoir/pca/trail"),
        rr.LineStrips3D.from_fields(radii=TRAIL_RADIUS_FRACTION * extent, colors=CURRENT_COLOR),
        static=True,
        strict=True,
    )
    back = np.clip(np.arange(steps)[:, None] + np.arange(1 - TRAIL_STEPS, 1), 0, None)
    rec.send_columns(
        at("reservoir/pca/trail"),
        time_column,
        rr.LineStrips3D.columns(strips=projection[back]).partition(np.ones(steps, np.int64)),
        strict=True,
    )

    known = np.flatnonzero(labels.labelled)
    rec.log(
        at("decoding/truth"),
        rr.SeriesLines(names="true next decision", colors=TRUTH_COLOR, widths=4.0),
        static=True,
        strict=True,
    )
    rec.send_columns(
        at("decoding/truth"),
        [rr.TimeColumn(recording.TIMELINE, sequence=known)],
        rr.Scalars.columns(scalars=[_signed(c) for c in labels.next_decision[known]]),
        strict=True,
    )
    styles = {
        "svm": lambda name: rr.SeriesPoints(
            names=name, colors=(220, 40, 40), markers="circle", marker_sizes=2.0
        ),
        "knn": lambda name: rr.SeriesLines(names=name, colors=(40, 170, 70), widths=1.5),
    }
    for key, result in resolved.items():
        name = key.split("_")[0]
        rec.log(at(f"decoding/{key}"), styles[name](name.upper()), static=True, strict=True)
        rec.send_columns(
            at(f"decoding/{key}"),
            time_column,
            rr.Scalars.columns(scalars=[_signed(c) for c in result.predictions]),
            strict=True,
        )

    start, stop = resolved["svm_states"].window
    predicted = resolved["svm_states"].predictions[start:stop]
    rec.log(
        at("run/maze/predicted"),
        rr.Points2D(
            trajectory.pose[start:stop, :2],
            colors=np.array([colors[str(c)] for c in predicted], np.uint8),
            radii=PREDICTED_RADIUS_M,
            draw_order=10.0,
        ),
        static=True,
        strict=True,
    )
    rec.log(
        at("results"),
        rr.TextDocument(markdown(results), media_type=rr.MediaType.MARKDOWN),
        static=True,
        strict=True,
    )
