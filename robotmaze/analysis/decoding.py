"""Reading the next decision out of the reservoir: classifiers on stem states and sensors.

The paper ("Reservoir State Prediction", figures 4-5) trains an SVM and a KNN on 900 stem
states to tell the coming decision, and finds that the reservoir tells it while the 8
sensors do not. `decode` measures that accuracy on whole loops the classifier never saw
(scikit-learn's `GroupKFold` over loops); `time_resolved` applies the same classifiers at
every step, and measures how soon after a decision the following one becomes decodable.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
from sklearn.base import ClassifierMixin
from sklearn.metrics import accuracy_score
from sklearn.model_selection import GroupKFold, cross_val_predict
from sklearn.neighbors import KNeighborsClassifier
from sklearn.svm import SVC

from robotmaze.analysis.labels import (
    StepLabels,
    check_decisions,
    check_features,
    check_rows,
    stem_samples,
)
from robotmaze.errors import UsageError

CLASSIFIERS = ("svm", "knn")
CV_FOLDS = 5  # GroupKFold splits over loops (fewer when there are fewer loops).
TIME_RESOLVED_STEPS = 2_000  # Window of the time-resolved prediction (the paper's figures).
SPLIT = "GroupKFold over loops (whole loops held out), pooled accuracy"


def make_classifier(name: str) -> ClassifierMixin:
    """A fresh classifier: "svm" = `SVC()` (scikit-learn defaults: RBF kernel, C = 1,
    gamma "scale", as the reference code), "knn" = `KNeighborsClassifier()` (5 neighbours).
    Features are used as they are, unscaled, as in the reference."""
    if name == "svm":
        return SVC()
    if name == "knn":
        return KNeighborsClassifier()
    raise UsageError(f"classifier must be one of {', '.join(CLASSIFIERS)}, got {name!r}")


def loop_folds(groups: np.ndarray, labels: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, held-out) sample indices of `GroupKFold` over the loops `groups` (`CV_FOLDS`
    splits, one per loop if fewer), each training fold checked to hold both decisions.

    Raises:
      UsageError: with fewer than two loops, or a training fold of one decision (a message
        that says what to do, where scikit-learn's would not).
    """
    unique = np.unique(groups)
    if unique.size < 2:
        raise UsageError(f"decoding needs samples from at least 2 loops, got {unique.size}")
    splitter = GroupKFold(n_splits=min(CV_FOLDS, unique.size))
    folds = list(splitter.split(np.zeros((groups.size, 1)), groups=groups))
    for train, _ in folds:
        present = np.unique(labels[train])
        if present.size < 2:
            raise UsageError(
                f"decoding: a training fold holds only {present[0]!r} samples; run more loops"
            )
    return folds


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
    check_rows(
        "decode",
        features=np.asarray(features),
        labels=np.asarray(labels),
        groups=np.asarray(groups),
    )
    features = check_features("decode", features)
    labels = check_decisions("decode", labels)
    groups = np.asarray(groups)
    make_classifier(classifier)
    predicted = cross_val_predict(
        make_classifier(classifier), features, labels, cv=loop_folds(groups, labels)
    )
    return float(accuracy_score(labels, predicted))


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
    steps = check_rows("time_resolved", features=np.asarray(features), labels=labels.next_decision)
    features = check_features("time_resolved", features)
    samples = np.asarray(samples, dtype=np.int64)
    if samples.ndim != 1 or samples.size == 0 or samples.min() < 0 or samples.max() >= steps:
        raise UsageError(f"time_resolved: samples must be step indices in [0, {steps})")
    targets = check_decisions("time_resolved", labels.next_decision[samples])
    if window_steps < 1:
        raise UsageError(f"time_resolved: window_steps must be at least 1, got {window_steps}")
    make_classifier(classifier)
    groups = labels.loop_index[samples]
    predictions = np.full(steps, "", dtype="<U1")
    for train, test in loop_folds(groups, targets):
        model = make_classifier(classifier).fit(features[samples[train]], targets[train])
        rows = np.isin(labels.loop_index, np.unique(groups[test]))
        predictions[rows] = model.predict(features[rows])
    rest = predictions == ""
    if rest.any():
        everything = make_classifier(classifier).fit(features[samples], targets)  # Both kinds.
        predictions[rest] = everything.predict(features[rest])
    return _scored(predictions, labels, window_steps)


def _scored(predictions: np.ndarray, labels: StepLabels, window_steps: int) -> TimeResolved:
    """`predictions` of every step, scored over the last `window_steps` (see `TimeResolved`)."""
    steps = labels.steps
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


def decode_sources(
    sources: dict[str, np.ndarray], labels: StepLabels
) -> tuple[dict[str, Any], dict[str, TimeResolved]]:
    """Every classifier on every source: the stem decoding and the time-resolved prediction.

    Args:
      sources: name -> (T, F) features of every step of the run (for example "states" ->
        the reservoir states, "sensors" -> the ranges).
      labels: the run's `StepLabels`.

    Returns:
      The JSON-ready accuracies {"<classifier>_<source>": `decode` accuracy, ..., "samples",
      "loops", "folds", "split", "decodable_after_steps" (the SVM on "states" if given)},
      and the `time_resolved` result of each "<classifier>_<source>".

    Raises:
      UsageError: as `stem_samples`, `decode` and `time_resolved`.
    """
    samples = stem_samples(labels)
    groups = labels.loop_index[samples]
    targets = labels.next_decision[samples]
    decoding: dict[str, Any] = {}
    resolved: dict[str, TimeResolved] = {}
    for source, features in sources.items():
        for name in CLASSIFIERS:
            key = f"{name}_{source}"
            decoding[key] = decode(features[samples], targets, groups, classifier=name)
            resolved[key] = time_resolved(features, labels, samples, classifier=name)
    decoding["samples"] = int(samples.size)
    decoding["loops"] = int(np.unique(groups).size)
    decoding["folds"] = min(CV_FOLDS, decoding["loops"])
    decoding["split"] = SPLIT
    states = resolved.get("svm_states")
    decoding["decodable_after_steps"] = None if states is None else states.decodable_after_steps
    return decoding, resolved
