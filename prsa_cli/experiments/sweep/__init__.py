"""``prsa sweep``: every (configuration, seed) of an experiment as a background job.

* :mod:`.driver`: planning from the store, scheduling, retries, the live view's state;
* :mod:`.jobs`: a job as a worker receives it, :func:`run_job`, and the sweep's options;
* :mod:`.backends`: where jobs run: a local pool of spawned processes, or Ray.
"""

from prsa_cli.experiments.sweep.driver import (
    JobState,
    JobStatus,
    SweepResult,
    check_options,
    plan_jobs,
    run_sweep,
    threads_of,
    worker_env,
)
from prsa_cli.experiments.sweep.jobs import BackendName, Job, JobOutcome, SweepOptions, machine_cpus, run_job

__all__ = [
    "BackendName",
    "Job",
    "JobOutcome",
    "JobState",
    "JobStatus",
    "SweepOptions",
    "SweepResult",
    "check_options",
    "machine_cpus",
    "plan_jobs",
    "run_job",
    "run_sweep",
    "threads_of",
    "worker_env",
]
