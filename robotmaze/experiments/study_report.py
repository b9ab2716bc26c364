"""The study's report against the paper: one row per result of the paper's table, with the
paper's claim (`paper.ROWS`), ours, and what differs and why we think so; and its markdown.

With the memory measured, three more rows set the analysed model's splitter cells, lesions
and state transplants beside the method of the authors' follow-up (Chaix-Eichel et al.,
"The Quasi-Systematic Nature of Splitter Cells": `ANCHOR_ROWS`), which the paper itself
does not report.

Each note is conditional on the measurements: it says what was measured and gives our
reading of it only when the numbers call for it.
"""

from __future__ import annotations

from typing import Any

from robotmaze.analysis.splitter_cells import SPLITTER_P_MAX
from robotmaze.experiments import paper
from robotmaze.experiments.report_text import (
    alternation_verdict,
    format_value,
    open_loop_fit,
    run_length,
)
from robotmaze.experiments.run_statistics import mean_of_scored
from robotmaze.world.itinerary import RANDOM

SENSOR_MEMORY_ACCURACY = 0.7  # Decoding from the sensors above this: the body remembers.
SEPARABLE_ACCURACY = 0.95  # PC1-PC2 linear accuracy from which sub-attractors separate.
# The memory's rows: the splitter-cell paper's method (what it measures, not a number of
# the paper's table), beside the analysed model's results.
ANCHOR_ROWS = {
    "splitter_cells": paper.Row(
        "splitter cells of the analysed reservoir",
        "Chaix-Eichel et al.: per unit, an ANCOVA of the mean stem activity on the "
        "trajectory (LR vs RL), lateral position and orientation as covariates; a splitter "
        f"cell below p = {SPLITTER_P_MAX:g}; found in their reservoirs quasi-systematically",
    ),
    "lesions": paper.Row(
        "alternation after silencing units",
        "Chaix-Eichel et al. lesion units and count the splitter cells that appear or "
        "vanish; they do not test whether the behaviour needs them",
    ),
    "transplants": paper.Row(
        "state transplants at the stem's entry",
        "not tested by the paper or its follow-up",
    ),
}


def rows(report: dict[str, Any]) -> list[dict[str, str]]:
    """Every row of the paper's results table: the paper's claim, ours, and the difference."""
    e1, a, e2 = report["experiment1"], report["analysis"], report["experiment2"]
    found = {
        "open_loop_uncued": _open_loop_uncued(e1),
        "open_loop_cued": _open_loop_cued(e2),
        "closed_loop_uncued": _closed_loop_uncued(e1),
        **(
            {"closed_loop_uncued_paper": _closed_loop_uncued(report["experiment1_paper"])}
            if "experiment1_paper" in report
            else {}
        ),
        "decoding_states": _decoding_states(a),
        "decoding_sensors": _decoding_sensors(a),
        "pca": _pca(a),
        "closed_loop_cued": _closed_loop_cued(e2),
    }
    memory = a.get("memory")
    if memory:
        found["splitter_cells"] = _splitter_cells(memory, a)
        if memory["lesion"]:
            found["lesions"] = _lesions(memory)
        if memory["transplant"]["runs"]:
            found["transplants"] = _transplants(memory)
    claims = {**paper.ROWS, **ANCHOR_ROWS}
    return [
        {
            "key": key,
            "result": claims[key].title,
            "paper": claims[key].claim,
            "ours": ours,
            "note": note,
        }
        for key, (ours, note) in found.items()
    ]


def _fit(ol: dict[str, Any], runs: int) -> str:
    """'NRMSE m (var v), R2 m (var v), N run(s)' of an open-loop summary."""
    return f"{open_loop_fit(ol)}, {runs} run(s)"


def _open_loop_uncued(e1: dict[str, Any]) -> tuple[str, str]:
    ol = e1["open_loop"]
    return (
        f"{_fit(ol, e1['closed_loop']['runs'])}; NRMSE/std {ol['nrmse_std']['mean']:.4f}",
        "NRMSE is RMSE / (max - min) as in the reference code, measured on "
        f"{ol.get('measured_on', 'the unwrapped heading')}" + _compared_with_paper(ol, e1),
    )


def _compared_with_paper(ol: dict[str, Any], e1: dict[str, Any]) -> str:
    """How our open-loop NRMSE stands against the paper's, from what was measured."""
    if e1["config"].get("target") == "heading_and_turn":
        return "; with the turn among the outputs the numbers do not compare with the paper's."
    ours, theirs = ol["nrmse"]["mean"], paper.UNCUED_OPEN_LOOP.nrmse.mean
    side = "above" if ours > theirs else "at or below"
    return f". Ours ({ours:.4f}) is {side} the paper's ({theirs:.4f})."


def _open_loop_cued(e2: dict[str, Any]) -> tuple[str, str]:
    ol = e2["open_loop"]
    return (
        f"{_fit(ol, len(e2['seeds']))}; heading RMSE {ol['heading_rmse_rad']['mean']:.3f} rad",
        f"Measured on {ol['measured_on']}, not on the unwrapped heading: the cued "
        "training sequence has repeats, and each repeated loop winds the unwrapped "
        "heading by 2 pi, which no input reveals. `cued_physics` therefore outputs "
        "(cos, sin); the numbers are not directly comparable.",
    )


def _closed_loop_uncued(e1: dict[str, Any]) -> tuple[str, str]:
    cl = e1["closed_loop"]
    kinds = [k for k in cl["first_failure_kind"] if k]
    failures = ", ".join(f"{kinds.count(k)} {k}" for k in sorted(set(kinds))) or "none"
    return (
        f"{cl['alternating_runs']} of {cl['runs']} run(s) {alternation_verdict(cl)} "
        "with no collision; a decision every "
        f"{format_value(cl['median_steps_between_decisions'], 0)} steps (median)",
        f"First failures: {failures}. Our robot touches walls physically; the authors' "
        "2D bot is clamped at walls, so its 'no collision' is not the same test."
        if kinds
        else "Every run alternates without a collision, as in the paper.",
    )


def _decoding_states(a: dict[str, Any]) -> tuple[str, str]:
    dec = a["decoding"]
    return (
        f"SVM {format_value(dec['svm_states'], 2)}, KNN {format_value(dec['knn_states'], 2)}",
        f"{dec['samples']} stem states of the best run's closed loop (seed {a['seed']}), "
        f"{dec['loops']} loops, whole loops held out ({dec['folds']}-fold GroupKFold).",
    )


def _decoding_sensors(a: dict[str, Any]) -> tuple[str, str]:
    dec = a["decoding"]
    offset = dec["stem_path"]["y_offset_m"][0]
    remembers = max(dec["svm_sensors"], dec["knn_sensors"]) > SENSOR_MEMORY_ACCURACY
    return (
        f"SVM {format_value(dec['svm_sensors'], 2)}, KNN {format_value(dec['knn_sensors'], 2)}",
        (
            "Well above the paper's: in physics the stem path depends on the loop just "
            f"finished (L-bound passes run {100 * offset:+.1f} cm from R-bound ones at "
            f"x = {dec['stem_path']['x_m'][0]} m), so the body carries part of the memory."
        )
        if offset is not None and remembers
        else "Near the paper's: the sensors alone tell little about the next decision.",
    )


def _pca(a: dict[str, Any]) -> tuple[str, str]:
    sep = a["pca"]["separability"]
    return (
        "explained variance PC1-PC3 "
        + ", ".join(f"{v:.2f}" for v in a["pca"]["explained_variance"][:3])
        + f"; PC1-PC2 linear separability {sep['pc12_linear_accuracy']:.3f}; stem "
        f"distance between / within {format_value(sep['stem_distance'], 1)}",
        (
            "Two linearly separable sub-attractors, as in the paper."
            if sep["pc12_linear_accuracy"] >= SEPARABLE_ACCURACY
            else "The two sub-attractors overlap in PC1-PC2."
        )
        + f" {a['steps']} closed-loop steps ({len(a['closed_loop']['decisions'])} loops).",
    )


def _closed_loop_cued(e2: dict[str, Any]) -> tuple[str, str]:
    sequences, control = e2["sequences"], e2["uncued_control"]
    all_followed = all(s["accuracy"] == 1.0 for s in sequences.values())
    alternation = mean_of_scored(a for s in control.values() for a in s["alternation_accuracy"])
    return (
        "; ".join(
            f"{name} {format_value(s['accuracy'])} ({s['followed_runs']}/{s['runs']} runs)"
            for name, s in sequences.items()
        )
        + "; uncued control: "
        + "; ".join(f"{name} {format_value(s['accuracy'])}" for name, s in control.items()),
        (
            "Every requested sequence followed"
            if all_followed
            else "Not every sequence followed in every run"
        )
        + f", {run_length(e2)}; `{RANDOM}` is a fresh sequence per run. "
        + "The uncued ESN, blind to the cues, does not follow them: "
        + (
            "it keeps alternating whatever is requested."
            if alternation == 1.0
            else f"{format_value(alternation, 2)} of its consecutive decisions alternate "
            "(a run that fails stops alternating too)."
        ),
    )


def _rate(count: int, runs: int, interval: list[float] | None) -> str:
    """'k/n [lo, hi]' (the 95% Wilson interval), '-' without runs."""
    if not runs:
        return "-"
    return f"{count}/{runs}" + (
        "" if interval is None else f" [{interval[0]:.2f}, {interval[1]:.2f}]"
    )


def _apart(a: list[float] | None, b: list[float] | None) -> bool:
    """Whether two intervals do not overlap."""
    return a is not None and b is not None and (a[1] < b[0] or b[1] < a[0])


def _splitter_cells(memory: dict[str, Any], a: dict[str, Any]) -> tuple[str, str]:
    cells = memory["cells"]
    crossings = ", ".join(f"{k} {n}" for k, n in sorted(cells["crossings"].items())) or "none"
    fraction = memory["splitter_fraction"]
    ours = (
        f"splitter {format_value(fraction)} of {cells['units']} units; prospective "
        f"{format_value(memory['prospective_fraction'])}, retrospective "
        f"{format_value(memory['retrospective_fraction'])}; place "
        f"{format_value(memory['place_fraction'])}, head direction "
        f"{format_value(memory['head_direction_fraction'])}"
    )
    measured = (
        f"The anchor's test on the closed loop of the best run (seed {a['seed']}, "
        f"{a['steps']} steps; crossings {crossings}; fractions from: "
        f"{memory['fractions_from']}), covariates measured in the physics. A p-value "
        "threshold: the fraction grows with the crossings tested."
    )
    if fraction is None:
        return ours, measured + " Too few crossings of both kinds for the test."
    reading = (
        " Splitter cells are there, as the anchor finds in its simulated reservoirs."
        if fraction > 0
        else " No unit passes the test at this size."
    )
    return ours, measured + reading


def _lesions(memory: dict[str, Any]) -> tuple[str, str]:
    rows = memory["lesion"]
    ours = "; ".join(
        f"{row['kind']} {row['dose']:.0%}{' refitted' if row['refit'] else ''} "
        f"{_rate(row['alternating'], row['runs'], row.get('interval'))}"
        for row in rows
    )
    sizes = memory.get("sizes", {})
    note = (
        f"Closed loops that alternate ({sizes.get('lesion_steps', '?')} steps from a passage "
        "of the recorded run) with the units held at 0 and out of the readout; splitter: the "
        "strongest splitter cells, random: as many random units, readout: the largest "
        "readout weights."
    )
    splitter = {(r["dose"], r["refit"]): r for r in rows if r["kind"] == "splitter"}
    random = {(r["dose"], r["refit"]): r for r in rows if r["kind"] == "random"}
    shared = sorted(set(splitter) & set(random))
    if not shared:
        return ours, note
    apart = [k for k in shared if _apart(splitter[k].get("interval"), random[k].get("interval"))]
    if apart:
        worse = [k for k in apart if splitter[k]["alternating"] < random[k]["alternating"]]
        reading = (
            " Silencing splitter cells ends the alternation more often than silencing as "
            "many random units: the alternation needs them."
            if len(worse) == len(apart)
            else " The splitter and random lesions differ, not always the same way."
        )
    else:
        reading = (
            " The splitter and random lesions do not differ beyond their intervals at this size."
        )
    return ours, note + reading


def _transplants(memory: dict[str, Any]) -> tuple[str, str]:
    t = memory["transplant"]
    reservoir = _rate(t["follows_reservoir"], t["runs"], t.get("follows_reservoir_interval"))
    body = _rate(t["follows_body"], t["runs"], t.get("follows_body_interval"))
    base, reset = t["baseline"], t["reset"]
    ours = (
        f"the next decision follows the reservoir {reservoir}, the body {body} (another "
        f"passage's state: {t['state']['follows_reservoir']}/{t['state']['runs']} the "
        f"reservoir; another passage's body: {t['body']['follows_reservoir']}/"
        f"{t['body']['runs']} the reservoir)"
    )
    note = (
        f"At the stem's entry of {base['runs']} passage(s) the reservoir state of a passage "
        "bound for the other loop is put in (same ESN, same body), and the converse; "
        f"untouched passages take their own loop in {base['follows_passage']}/{base['runs']}, "
        f"the mean stem state the body's in {reset['follows_body']}/{reset['runs']}."
    )
    ci_reservoir = t.get("follows_reservoir_interval")
    ci_body = t.get("follows_body_interval")
    if _apart(ci_reservoir, ci_body):
        reading = (
            " The decision follows the reservoir, not the body: the memory is in the "
            "reservoir, as the paper reads it."
            if t["follows_reservoir"] > t["follows_body"]
            else " The decision follows the body, not the reservoir: against the paper's "
            "reading, the body carries the memory."
        )
    else:
        reading = " Reservoir and body are not told apart beyond their intervals at this size."
    return ours, note + reading


def _robot(report: dict[str, Any]) -> str:
    robot = report.get("robot")
    return "the reference robot" if robot is None else f"the robot `{robot}`"


def markdown(report: dict[str, Any], reference: dict[str, Any] | None = None) -> str:
    """`results/study.md`: the paper's results table with ours beside it, and, given the
    `reference` report (the committed run), its results too, so that a user sees at once
    whether the numbers were reproduced."""
    size = report["size"]
    if reference is not None:
        theirs = {row["key"]: row["ours"] for row in reference.get("rows", [])}
        rows = [
            "| result | paper | ours | reference run | what differs, and why we think so |",
            "|---|---|---|---|---|",
            *(
                f"| {r['result']} | {r['paper']} | {r['ours']} | {theirs.get(r['key'], '-')} "
                f"| {r['note']} |"
                for r in report["rows"]
            ),
        ]
    else:
        rows = [
            "| result | paper | ours | what differs, and why we think so |",
            "|---|---|---|---|",
            *(
                f"| {r['result']} | {r['paper']} | {r['ours']} | {r['note']} |"
                for r in report["rows"]
            ),
        ]
    lines = [
        "# robotmaze study: the paper's results and ours",
        "",
        f"Size `{size['name']}`: {size['uncued_runs']} uncued and {size['cued_runs']} cued "
        f"ESNs, {size['steps']}-step tutor datasets, {_closed_loop_length(report)}, "
        f"seed {report['seed']}. MuJoCo physics, {_robot(report)}.",
        "",
        *rows,
        "",
    ]
    anchored = [r["result"] for r in report["rows"] if r["key"] in ANCHOR_ROWS]
    if anchored:
        lines += [
            f"The memory's rows ({'; '.join(anchored)}) set the analysed model beside the "
            "method of the authors' follow-up (Chaix-Eichel et al., bioRxiv "
            "10.1101/2024.06.07.597927), not beside the paper, which reports no single "
            "units, lesions or transplants; rates carry their 95% Wilson interval.",
            "",
        ]
    if reference is not None:
        size = reference.get("size", {})
        lines += [
            f"Reference run: the committed report (size `{size.get('name', '?')}`, seed "
            f"{reference.get('seed', '?')}). Same seed, size and machine give the same numbers.",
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


def _closed_loop_length(report: dict[str, Any]) -> str:
    """The size line's closed loops: their steps, or the loops they were judged in."""
    loops = report["experiment1"]["closed_loop"].get("loops")
    if loops is None:
        return f"{report['size']['closed_loop_steps']} closed-loop steps per run"
    return f"closed loops judged in {loops} loops at the pace of the tutor data"
