"""The sweep's one-line-per-change log (no terminal): a job resumed from a checkpoint says so,
instead of a step count it does not know yet."""

from __future__ import annotations

import io

from rich.console import Console

from prsa_cli.cli.sweep import live_view
from prsa_cli.experiments.sweep import JobState, SweepResult
from prsa_cli.experiments.sweep.jobs import Job


def _job(seed: int, resume: str | None) -> JobState:
    job = Job(f"r1 s{seed}", "r1", seed, "hash", "{}", "{}", "parent", 0, resume_run_id=resume)
    return JobState(job, total_steps=1000)


def test_a_resumed_job_is_logged_as_resuming_its_run() -> None:
    out = io.StringIO()
    console = Console(file=out, force_terminal=False, width=200)
    result = SweepResult("tiny", "local", "a test pool", [_job(0, None), _job(1, "0123456789abcdef")])
    with live_view(console, result) as report:
        for state in result.jobs:
            state.status, state.attempts = "running", 1
        report()
    lines = out.getvalue().splitlines()
    assert "r1 s0: running (attempt 1, step 0)" in lines
    assert "r1 s1: running (attempt 1, resuming run 0123456789ab from its last checkpoint)" in lines
