"""The default ESN on the body family, judged in loops, with the tutor as control.

For bodies 0..N-1 of the body family (`robotmaze make-robot`, default ranges unless
--ranges) x --data-seeds tutor datasets (seeds --seed, --seed + 1, ...): the body's tutor
data as long as the default training needs (its fit, then --test-loops of the body's loop
times), the default ESN trained on it as `robotmaze train` does, then driving alone for the
steps the body needs for --loops loops, judged in loops; the tutor's own run (the dataset)
judged the same way as control (`robotmaze.experiments.bodies`).

Writes results/bodies.json, .md and .png: per run the verdicts, the first failure's kind
and place, the open-loop R2, the body's traits (drawn and measured: loop steps, speed per
step, wheel lag); the success rate with its Wilson 95% interval, failures by kind and
place, and each trait's point-biserial correlation with failure.

    python scripts/bodies.py --bodies 30 --data-seeds 2 --workers 2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robotmaze.control import loop_time
from robotmaze.errors import UsageError
from robotmaze.experiments import bodies, jobs
from robotmaze.files import check_outputs, handle_termination
from robotmaze.reservoir.config import DEFAULT_UNCUED_PRESET


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bodies", type=int, default=bodies.DEFAULT_BODIES, help="bodies 0..N-1")
    p.add_argument(
        "--data-seeds", type=int, default=bodies.DEFAULT_DATA_SEEDS, help="datasets per body"
    )
    p.add_argument("--seed", type=int, default=0, help="the first data seed (and ESN seed)")
    p.add_argument(
        "--loops", type=int, default=loop_time.DEFAULT_LOOPS, help="loops a run must complete"
    )
    p.add_argument(
        "--test-loops",
        type=int,
        default=bodies.TEST_LOOPS,
        help="the body's loop times of held-out tutor data after the config's train_steps",
    )
    p.add_argument("--config", default=DEFAULT_UNCUED_PRESET, help="ESN preset or TOML file")
    p.add_argument("--ranges", type=Path, help="a ranges TOML (default: the family's)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--scheduler", help='a Dask scheduler address ("local": an embedded one)')
    p.add_argument(
        "--max-closed-loop-steps",
        type=int,
        default=bodies.MAX_CLOSED_LOOP_STEPS,
        help="the longest closed loop",
    )
    p.add_argument("--out", type=Path, default=Path("results/bodies.json"))
    p.add_argument("--figure", type=Path, help="the figure (default: OUT with .png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    handle_termination()
    figure = args.figure or args.out.with_suffix(".png")
    options = bodies.Options(
        bodies=args.bodies,
        data_seeds=args.data_seeds,
        seed=args.seed,
        loops=args.loops,
        test_loops=args.test_loops,
        config=args.config,
        ranges=args.ranges,
        workers=args.workers,
        scheduler=args.scheduler,
        max_closed_loop_steps=args.max_closed_loop_steps,
        progress=not args.no_progress,
    )
    try:
        bodies.check_body_options(options)
        check_outputs(args.out, args.out.with_suffix(".md"), figure, inputs=[args.ranges])
        results, failures = bodies.measure(options)
        bodies.write_outputs(results, args.out, figure)
        total = options.bodies * options.data_seeds
        jobs.raise_failures(failures, total, str(args.out))
    except UsageError as error:
        print(f"bodies: error: {error}", file=sys.stderr)
        return 2
    except jobs.FailedRunsError as error:
        print(f"bodies: {error}", file=sys.stderr)
        return 1
    esn, tutor = results["esn"], results["tutor"]
    print(
        f"ESN {esn['successes']}/{esn['runs']} runs where the tutor succeeds "
        f"(tutor {tutor['successes']}/{tutor['runs']}); {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
