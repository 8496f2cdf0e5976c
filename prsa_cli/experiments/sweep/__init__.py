"""``prsa sweep``: every (configuration, seed) of one or several experiments as a background job.

* :mod:`.plan`: the experiments, the jobs classified from the store, what each waits for;
* :mod:`.schedule`: each job's expected cost, the longest-first order, the simulated makespan;
* :mod:`.driver`: running the queue on a backend, retries, the live view's state;
* :mod:`.jobs`: a job as a worker receives it, :func:`run_job`, and the sweep's options;
* :mod:`.backends`: where jobs run: a local pool of spawned processes, or Ray.
"""

from prsa_cli.experiments.sweep.driver import SweepResult, plan, run_sweep, worker_env
from prsa_cli.experiments.sweep.jobs import (
    BackendName,
    Job,
    JobOutcome,
    OrderName,
    SweepOptions,
    machine_cpus,
    run_job,
)
from prsa_cli.experiments.sweep.plan import (
    JobState,
    JobStatus,
    check_options,
    load_experiments,
    plan_jobs,
    plan_sweep,
    threads_of,
)

__all__ = [
    "BackendName",
    "Job",
    "JobOutcome",
    "JobState",
    "JobStatus",
    "OrderName",
    "SweepOptions",
    "SweepResult",
    "check_options",
    "load_experiments",
    "machine_cpus",
    "plan",
    "plan_jobs",
    "plan_sweep",
    "run_job",
    "run_sweep",
    "threads_of",
    "worker_env",
]
