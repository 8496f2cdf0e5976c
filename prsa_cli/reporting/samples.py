"""From evaluation record sets to per-task samples (:class:`.statistics.Sample`).

A task is one fixed evaluation task (``EpisodeRecord.task_id``): its episodes (the repeats of a
deterministic policy are identical copies) are pooled into one value, so a task counts once.
An episode without a task id (a sampled task) is a task of its own.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.evaluation.metrics import metric_value
from prsa_cli.reporting.eval_sets import EvalSet
from prsa_cli.reporting.statistics import FloatArray, Sample, make_sample


def task_values(records: Sequence[EpisodeRecord], metric: str) -> dict[tuple[int, int], float]:
    """``metric`` (display units) per task: key (0, task_id), or (1, position) for a sampled task."""
    groups: dict[tuple[int, int], list[EpisodeRecord]] = defaultdict(list)
    for i, r in enumerate(records):
        groups[(0, r.task_id) if r.task_id is not None else (1, i)].append(r)
    return {key: metric_value(metric, recs) for key, recs in groups.items()}


def sample_of(
    sets: Sequence[EvalSet], envs: Sequence[str], metric: str, select: Callable[[EvalSet], bool]
) -> tuple[Sample, tuple[int, ...]]:
    """The :class:`Sample` of the sets ``select`` picks, over ``envs``; only seeds with every env.

    Returns the sample and the seeds in it. Tasks are the union of the seeds' tasks per env;
    a task a seed did not run is NaN there (left out of that seed's mean). The configuration is
    deterministic when every seed's episode records of these envs are equal (a planner's seeds).
    """
    mine = [s for s in sets if select(s) and s.env in envs]
    by_seed: dict[int, dict[str, list[EpisodeRecord]]] = defaultdict(lambda: defaultdict(list))
    for s in mine:
        by_seed[s.seed][s.env] += s.records
    seeds = tuple(sorted(seed for seed, per_env in by_seed.items() if set(per_env) >= set(envs)))
    arrays: list[FloatArray] = []
    for env in envs:
        per_seed = [task_values(by_seed[seed][env], metric) for seed in seeds]
        keys = sorted({k for values in per_seed for k in values})
        grid = np.full((len(seeds), len(keys)), np.nan)
        for i, values in enumerate(per_seed):
            for j, key in enumerate(keys):
                grid[i, j] = values.get(key, np.nan)
        arrays.append(grid)
    if not seeds:
        return Sample((), ()), ()
    first = [by_seed[seeds[0]][env] for env in envs]
    identical = len(seeds) > 1 and all([by_seed[seed][env] for env in envs] == first for seed in seeds)
    return make_sample(arrays, seeds, deterministic=identical), seeds
