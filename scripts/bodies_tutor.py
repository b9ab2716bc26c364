"""The tutor as control on the body family: can the tutor drive every generated body?

For the family's bodies 0..N-1 (`robotmaze.world.robot_family`, default ranges unless
--ranges), the Braitenberg tutor drives each with tutor walls (what `robotmaze rollout
--controller tutor --robot FILE` does). A probe run measures the body's loop time
(`control.loop_time`); the judged run is then as long as that body needs for --loops loops
(capped at --max-steps). A body succeeds when its first --loops loops are completed and
alternate with no collision or other failure before the last one ends.

Writes results/bodies_tutor.json and .md: per body the loops completed, alternation,
collisions, steps per loop and traits; the success rate with its Wilson 95% interval.

    python scripts/bodies_tutor.py --bodies 30
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from robotmaze.control import loop_time, rollout
from robotmaze.control.tutor import BraitenbergTutor
from robotmaze.errors import UsageError
from robotmaze.experiments.run_statistics import wilson_interval
from robotmaze.files import check_outputs, write_report, write_result
from robotmaze.world import robot_family
from robotmaze.world.task import load

PROBE_STEPS = 2_500  # Enough for 3 decisions at up to about 800 steps a loop.
MAX_STEPS = 30_000  # 18 loops at up to about 1500 steps a loop.
SEQUENCE = "RL"
TASK_SEED = 0


def drive(robot: Path, steps: int) -> tuple[Any, dict[str, Any]]:
    """The tutor's run on `robot` with tutor walls: its trajectory and summary."""
    env = load(robot, seed=TASK_SEED, time_limit=float("inf"), tutor_walls=True, sequence=SEQUENCE)
    policy = BraitenbergTutor.for_env(env, seed=TASK_SEED)
    log = rollout.run(env, policy, steps, progress=False)
    return log, rollout.summarize(env, log)


def judge_body(
    seed: int, ranges: robot_family.Ranges, folder: Path, loops: int, max_steps: int
) -> dict[str, Any]:
    """One body's row: its traits, its loop time, the verdict in loops."""
    path = folder / f"family_{seed}.xml"
    body = robot_family.write_robot(seed, ranges, path)
    _, probe_summary = drive(path, PROBE_STEPS)
    try:
        pace = loop_time.loop_time(probe_summary["decision_steps"])
        steps = min(pace.budget(loops), max_steps)
    except UsageError:  # Fewer than two decisions: give it the longest run.
        pace, steps = None, max_steps
    log, summary = drive(path, steps)
    if len(summary["decision_steps"]) >= 2:
        pace = loop_time.loop_time(summary["decision_steps"])
    verdict = loop_time.judge(log, loops, pace)
    window = verdict.end_step + 1 if verdict.end_step is not None else log.steps
    return {
        "seed": seed,
        "success": verdict.success,
        "steps": log.steps,
        "loops_completed": verdict.loops_completed,
        "alternated": verdict.alternated,
        "alternation_accuracy": summary["alternation_accuracy"],
        "collisions": int(log.collisions[:window].sum()),
        "collisions_whole_run": summary["collisions"],
        "failure_step": verdict.failure[0] if verdict.failure else None,
        "failure_kind": verdict.failure[1] if verdict.failure else None,
        "steps_per_loop": pace.loop_steps if pace else None,
        "first_decision_step": pace.first_decision_step if pace else None,
        "decisions": summary["decisions"],
        "traits": {
            **body.to_dict(),
            "speed_requirement_rad_s": robot_family.speed_requirement_rad_s(
                body.wheel_radius_m, body.track_width_m
            ),
        },
    }


def markdown(results: dict[str, Any]) -> str:
    """The report: the rate, then one row per body."""
    low, high = results["wilson_95"]
    rows = []
    for r in results["bodies"]:
        t = r["traits"]
        pace = f"{r['steps_per_loop']:.0f}" if r["steps_per_loop"] else "-"
        failure = f"{r['failure_kind']} at {r['failure_step']}" if r["failure_kind"] else "-"
        rows.append(
            f"| {r['seed']} | {'yes' if r['success'] else 'no'} | {r['loops_completed']} | "
            f"{'yes' if r['alternated'] else 'no'} | {r['collisions']} | {pace} | {failure} | "
            f"{t['chassis_shape']} {t['chassis_half_size_m']:.3f} | {t['wheel_radius_m']:.4f} | "
            f"{t['track_width_m']:.3f} | {t['total_mass_kg']:.2f} | {t['caster_layout']}"
            f"{' dragging' if t['dragging_casters'] else ''} | {t['sensor_height_m']:.3f} | "
            f"{t['kv']:.2f} | {t['force_range_n_m']:.2f} | {t['ctrlrange_rad_s']:.1f} | "
            f"{t['side_cutoff_m']:.3f} |"
        )
    return (
        f"# The tutor on {results['n']} generated bodies\n\n"
        f"The Braitenberg tutor, with tutor walls, drives bodies 0..{results['n'] - 1} of the "
        "body family (`robotmaze make-robot`, default ranges). Each run is as long as the "
        f"body needs for {results['loops']} loops (its loop time measured in a "
        f"{PROBE_STEPS}-step probe, plus one loop of slack, at most {results['max_steps']:,} "
        f"steps). Success: {results['loops']} loops completed, alternating, with no "
        "collision or other failure before the last one ends (a stall: no stem pass for "
        f"{loop_time.STALL_LOOPS} of the body's loop times, at least "
        f"{rollout.STALL_STEPS} steps).\n\n"
        f"**{results['successes']} of {results['n']} bodies succeed: "
        f"{results['rate']:.2f}, Wilson 95% interval [{low:.3f}, {high:.3f}].**\n\n"
        "| seed | success | loops | alternated | collisions | steps/loop | first failure | "
        "chassis [m] | wheel radius [m] | track [m] | mass [kg] | casters | sensor height "
        "[m] | kv | force [N m] | ctrlrange [rad/s] | side cut-off [m] |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
        + "\n".join(rows)
        + "\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bodies", type=int, default=30, help="bodies 0..N-1 of the family")
    parser.add_argument("--ranges", help="a ranges TOML (default: the family's defaults)")
    parser.add_argument("--loops", type=int, default=loop_time.DEFAULT_LOOPS)
    parser.add_argument("--max-steps", type=int, default=MAX_STEPS)
    parser.add_argument("--out", type=Path, default=Path("results/bodies_tutor.json"))
    args = parser.parse_args(argv)
    try:
        check_outputs(args.out, args.out.with_suffix(".md"))
        ranges = (
            robot_family.ranges_from_toml(args.ranges) if args.ranges else robot_family.Ranges()
        )
        bodies = []
        with tempfile.TemporaryDirectory(prefix="bodies_tutor_") as folder:
            for seed in range(args.bodies):
                start = time.monotonic()
                row = judge_body(seed, ranges, Path(folder), args.loops, args.max_steps)
                bodies.append(row)
                print(
                    f"body {seed}: {'ok' if row['success'] else 'FAIL'} "
                    f"{row['loops_completed']} loops, {row['collisions']} collisions, "
                    f"{row['steps_per_loop']} steps/loop, {row['failure_kind']} "
                    f"({time.monotonic() - start:.0f} s)",
                    file=sys.stderr,
                    flush=True,
                )
    except UsageError as error:
        print(f"bodies_tutor: error: {error}", file=sys.stderr)
        return 2
    successes = sum(r["success"] for r in bodies)
    results = {
        "n": len(bodies),
        "successes": successes,
        "rate": successes / len(bodies),
        "wilson_95": list(wilson_interval(successes, len(bodies))),
        "loops": args.loops,
        "probe_steps": PROBE_STEPS,
        "max_steps": args.max_steps,
        "sequence": SEQUENCE,
        "task_seed": TASK_SEED,
        "ranges": dataclasses.asdict(ranges),
        "bodies": bodies,
    }
    write_result(args.out, results)
    write_report(args.out.with_suffix(".md"), markdown(results))
    low, high = results["wilson_95"]
    print(f"{successes}/{len(bodies)} bodies: {results['rate']:.2f} [{low:.3f}, {high:.3f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
