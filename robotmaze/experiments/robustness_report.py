"""The report and the recording of `robotmaze robustness`: the table
(`results/robustness.md`), the sweep figure (`robustness_sweep.png`: the fraction of runs
that succeed per value) and `recordings/robustness.rrd`, one entity subtree per condition
(the first run's rollouts).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from matplotlib.figure import Figure

from robotmaze.experiments.run_statistics import wilson_interval
from robotmaze.files import atomic_path
from robotmaze.recording import rollout_log as recording
from robotmaze.recording.streams import Live
from robotmaze.world.model_files import FAMILY_PREFIX
from robotmaze.world.task import load

if TYPE_CHECKING:  # robustness imports this module: its types only for the annotations.
    from robotmaze.experiments.engine import Outcome, Writer
    from robotmaze.experiments.robustness import ConditionResult

KINDS = ("transfer", "retrain")  # ESNs trained on the reference robot, or on this body.
FIGURE_DPI = 110
FIGURE_NAME = "robustness_sweep.png"  # Beside the results JSON.


def _cued_cells(row: dict[str, Any]) -> str:
    cued, runs = row["cued_sequence_accuracy"], row["runs"]
    if cued is None:
        return "- | - |"
    followed = cued["followed_runs"]
    return (
        f"{cued['transfer']:.2f} / {cued['retrain']:.2f} ({cued['sequence']}) | "
        f"{followed['transfer']}/{runs} / {followed['retrain']}/{runs} |"
    )


def markdown(summary: dict[str, Any]) -> str:
    """The table: one row per condition of the results JSON."""
    rows = [
        "| condition | tutor alternates | NRMSE (retrained) | transfer alternating | "
        "retrain alternating | collisions (transfer / retrain) | cued accuracy "
        "(transfer / retrain) | cued runs following (transfer / retrain) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    conditions = summary["conditions"]
    for r in conditions:
        collisions = [sum(r[f"{kind}_collisions"]) for kind in KINDS]
        rows.append(
            f"| {r['condition']} | {'yes' if r['tutor_alternates'] else 'no'} | "
            f"{r['open_loop_nrmse_retrained']:.4f} | "
            f"{r['transfer_alternating_runs']}/{r['runs']} | "
            f"{r['retrain_alternating_runs']}/{r['runs']} | "
            f"{collisions[0]} / {collisions[1]} | " + _cued_cells(r)
        )
    bodies = [r for r in conditions if str(r["robot"]).startswith(FAMILY_PREFIX)]
    if bodies:
        rows.append(random_bodies_row(bodies))
    return (
        "# Robustness\n\n"
        + "\n".join(rows)
        + (f"\n\n{random_bodies_note(bodies)}" if bodies else "")
        + (
            f"\n\n{_run_length(conditions)}; "
            "a run alternates with no repeated decision, no collision and no off-course move. "
            "Cued accuracy: the fraction of the cued ESNs' decisions that took the requested "
            "loop (mean over runs); a cued run follows when every decision does, with no "
            "collision and no off-course move.\n"
        )
        + "".join(
            f"\nNot measured: {failed['run']}: {failed['error']}\n"
            for failed in summary.get("failed_runs", [])
        )
    )


def _rate(successes: int, runs: int) -> str:
    low, high = wilson_interval(successes, runs)
    return f"{successes}/{runs} [{low:.2f}, {high:.2f}]"


def random_bodies_row(bodies: list[dict[str, Any]]) -> str:
    """The table's "random bodies" row: the generated bodies' conditions (`--bodies`)
    summed, each count with its Wilson 95% interval."""
    runs = sum(r["runs"] for r in bodies)
    tutor = sum(r["tutor_alternates"] for r in bodies)
    nrmse = sum(r["open_loop_nrmse_retrained"] for r in bodies) / len(bodies)
    alternating = [sum(r[f"{kind}_alternating_runs"] for r in bodies) for kind in KINDS]
    collisions = [sum(sum(r[f"{kind}_collisions"]) for r in bodies) for kind in KINDS]
    cued = [r["cued_sequence_accuracy"] for r in bodies]
    if all(c is not None for c in cued):
        followed = [sum(c["followed_runs"][kind] for c in cued) for kind in KINDS]
        accuracy = [sum(c[kind] for c in cued) / len(cued) for kind in KINDS]
        cued_cells = (
            f"{accuracy[0]:.2f} / {accuracy[1]:.2f} ({cued[0]['sequence']}) | "
            f"{_rate(followed[0], runs)} / {_rate(followed[1], runs)} |"
        )
    else:
        cued_cells = "- | - |"
    return (
        f"| random bodies ({len(bodies)}) | {_rate(tutor, len(bodies))} | {nrmse:.4f} | "
        f"{_rate(alternating[0], runs)} | {_rate(alternating[1], runs)} | "
        f"{collisions[0]} / {collisions[1]} | " + cued_cells
    )


def random_bodies_note(bodies: list[dict[str, Any]]) -> str:
    """What the "random bodies" row sums."""
    first, last = bodies[0]["robot"], bodies[-1]["robot"]
    return (
        f"Random bodies: the {len(bodies)} generated bodies {first} to {last} (`robotmaze "
        "make-robot`, the default ranges) summed, tutor over bodies, the ESNs over bodies x "
        "seeds; [low, high]: Wilson 95% interval."
    )


def _run_length(conditions: list[dict[str, Any]]) -> str:
    """How long the closed loops ran: steps, or judged in loops at each body's pace."""
    loops = conditions[0].get("loops")
    if loops is None:
        return f"{conditions[0]['closed_loop_steps']} closed-loop steps per run"
    return (
        f"every closed loop judged in {loops} loops, for the steps each body needs at the pace "
        "of its own tutor data (the tutor check too), up to "
        f"{max(c['closed_loop_steps'] for c in conditions)} steps"
    )


def figure(summary: dict[str, Any], path: Path) -> None:
    """The sweep: fraction of runs alternating (uncued) and following (cued) per value."""
    sweep = [r for r in summary["conditions"] if r["sweep"]]
    axis = sweep[0]["sweep"][0]
    x = [r["sweep"][1] for r in sweep]
    fig = Figure(figsize=(6, 3.5))
    ax = fig.subplots()
    for kind in KINDS:
        alternating = [r[f"{kind}_alternating_runs"] / r["runs"] for r in sweep]
        ax.plot(x, alternating, "o-", label=f"uncued ESN alternates ({kind})")
    cued = sweep[0]["cued_sequence_accuracy"]
    if cued is not None:
        for kind, marker in zip(KINDS, ("s:", "^:"), strict=True):
            followed = [
                r["cued_sequence_accuracy"]["followed_runs"][kind] / r["runs"] for r in sweep
            ]
            ax.plot(x, followed, marker, label=f"cued ESN follows {cued['sequence']} ({kind})")
    ax.plot(x, [float(r["tutor_alternates"]) for r in sweep], "k--", label="tutor alternates")
    ax.set_xlabel(axis)
    ax.set_ylabel("fraction of runs that succeed")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, format="png", dpi=FIGURE_DPI)


def extra_outputs(
    outcome: Outcome[ConditionResult], summary: dict[str, Any], out: Path, rrd: Path
) -> dict[Path, Writer]:
    """The sweep figure beside the results (none without a sweep)."""
    if not any(r["sweep"] for r in summary["conditions"]):
        return {}
    return {out.with_name(FIGURE_NAME): lambda path: figure(summary, path)}


def write_recording(
    outcome: Outcome[ConditionResult],
    summary: dict[str, Any],
    path: str | os.PathLike,
    live: Live | None = None,
) -> None:
    """One rollout view per condition and kind (`conditions/c<i>/<kind>`), the 3D scene
    beside each map (the condition's body, perturbations applied); streamed live as `live`
    asks."""
    views, parts = [], []
    for i, result in enumerate(outcome.runs):
        condition = result.condition
        model = load(condition.robot, perturb=condition.perturb).physics.model.ptr
        for kind, log in result.logs.items():
            prefix = f"conditions/c{i}/{kind}"
            name = f"{condition.name}: {kind}"
            size = result.layout.size
            views.append(recording.rollout_view(prefix, maze_size=size, name=name, scene=True))
            parts.append((prefix, log, result.layout, name, model))
    with recording.recording_file(
        path, recording.blueprint(*views), recording_name="robustness", live=live
    ) as rec:
        for prefix, log, layout, name, model in parts:
            recording.log_rollout(
                rec, layout, log, prefix=prefix, description=f"# {name}", model=model
            )
