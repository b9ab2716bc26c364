"""Running independent jobs in worker processes: the one seam every multi-run command uses.

Experiments 1 and 2, the robustness table and the study each run many independent jobs (one
ESN seed, one tutor dataset, one condition) and collect them as they complete, with a progress
bar counting them. `run_jobs` is that loop, written once; a job is a picklable callable
without arguments (a module-level function bound with `functools.partial`), so another
backend (Dask, issue 15) can replace the body of `run_jobs` and nothing else.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import TypeVar

from joblib import Parallel, delayed
from tqdm import tqdm

from robotmaze.learning import dataset
from robotmaze.learning.dataset import Dataset

T = TypeVar("T")
Job = Callable[[], T]


def _indexed(index: int, job: Job[T]) -> tuple[int, T]:
    return index, job()


def run_jobs(
    jobs: Sequence[Job[T]],
    *,
    workers: int,
    description: str = "runs",
    unit: str = "run",
    progress: bool = True,
    on_result: Callable[[list[T]], None] | None = None,
) -> list[T]:
    """Runs every job in up to `workers` worker processes (in this process for one) and
    returns their results in the order of `jobs`.

    Results are collected as they complete, in any order, with a progress bar counting
    them; after each, `on_result` sees the results so far (in completion order), e.g. to
    drop the rollouts of all but the best run (`summaries.keep_best`).
    """
    calls = Parallel(n_jobs=max(1, min(workers, len(jobs))), return_as="generator_unordered")(
        delayed(_indexed)(i, job) for i, job in enumerate(jobs)
    )
    done: dict[int, T] = {}
    collected: list[T] = []
    for index, result in tqdm(
        calls, total=len(jobs), desc=description, unit=unit, disable=not progress
    ):
        done[index] = result
        collected.append(result)
        if on_result is not None:
            on_result(collected)
    return [done[i] for i in range(len(jobs))]


def run_seeds(
    job: Callable[..., T],
    seeds: Sequence[int],
    *,
    workers: int,
    description: str = "ESN runs",
    progress: bool = True,
    on_result: Callable[[list[T]], None] | None = None,
) -> list[T]:
    """`job(seed=s)` for every seed (`run_jobs`), in seed order; `on_result` sees the results
    after each completes and once more, all of them in seed order, at the end."""
    calls = [functools.partial(job, seed=s) for s in seeds]
    results = run_jobs(
        calls, workers=workers, description=description, progress=progress, on_result=on_result
    )
    if on_result is not None:
        on_result(results)
    return results


def generate_datasets(
    robot: str | None,
    sequences: Sequence[str],
    *,
    steps: int,
    seed: int,
    workers: int,
    perturb: str | None = None,
) -> list[Dataset]:
    """Tutor datasets, one per sequence of loops the tutor walls force (in that order)."""
    jobs = [
        functools.partial(_generate, robot, sequence=s, steps=steps, seed=seed, perturb=perturb)
        for s in sequences
    ]
    return run_jobs(jobs, workers=workers, progress=False)


def _generate(robot: str | None, **options) -> Dataset:
    data, _ = dataset.generate(robot, progress=False, **options)
    return data
