"""Every name prsa writes into MLflow: tag keys, run types, modes and run statuses.

This is the one home of these strings: the architecture tests refuse a literal ``prsa.*``
tag key or a run-status literal (``"FINISHED"``, ``"RUNNING"``, ...) anywhere outside
``prsa_cli/tracking/``.
"""

from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    """MLflow's run lifecycle, plus ``stale``: a RUNNING run whose process is gone (display only)."""

    RUNNING = "RUNNING"
    SCHEDULED = "SCHEDULED"
    FINISHED = "FINISHED"
    FAILED = "FAILED"
    KILLED = "KILLED"  # stopped by a signal: resumable
    STALE = "stale"


TERMINAL = (RunStatus.FINISHED, RunStatus.FAILED, RunStatus.KILLED)
RESUMABLE = (RunStatus.KILLED, RunStatus.FAILED, RunStatus.STALE)


class RunType(StrEnum):
    """What a prsa run is: a configuration (parent), a seed's training, or an evaluation."""

    CONFIG = "config"
    TRAIN = "train"
    EVAL = "eval"


class Mode(StrEnum):
    """How a training run got its policy."""

    TRAINED = "trained"
    EVALUATION_ONLY = "evaluation-only"  # a planner: nothing to train
    REUSED = "reused"  # takes the policy of another run (policy_from)
    SHIPPED = "shipped"  # a shipped policy file evaluated with prsa eval --model --log


# the names prsa gives experiments and configurations (a spec's rule, and what an import accepts)
NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}$"

# tag keys
RUN_TYPE = "prsa.run_type"  # config | train | eval
EXPERIMENT = "prsa.experiment"
CONFIGURATION = "prsa.configuration"
SEED = "prsa.seed"
SPEC_HASH = "prsa.spec_hash"
CONFIG_HASH = "prsa.config_hash"
ALGORITHM = "prsa.algorithm"
MODE = "prsa.mode"  # trained | evaluation-only | reused
EVAL_VARIANT = (
    "prsa.eval_variant"  # an evaluation with the shield and/or map guidance: 'shield', 'guide', ...
)
POLICY_FROM = "prsa.policy_from"  # a reused run: the training run whose policy and curves it took
POLICY_SHA = "prsa.policy_sha256"  # a shipped-policy run (prsa eval --model --log): its policy file
SOURCE_RUN = "prsa.source_run"  # eval run -> the train run it evaluated
ENVS = "prsa.envs"  # eval run: comma-separated env labels
HOST = "prsa.host"
PID = "prsa.pid"
PID_START = "prsa.pid_start"
STEP = "prsa.step"
CHECKPOINT = "prsa.checkpoint"  # local path of the latest checkpoint
LABEL = "prsa.label"  # the configuration's display label (tables, figures)
CONFIG_INDEX = "prsa.config_index"  # its position in the experiment (table row order)
REPORT = "prsa.report"  # the experiment's report spec, as JSON
EVAL_ENVS = "prsa.eval_envs"  # JSON list of the evaluation scenario labels
SENSOR_LEVELS = "prsa.sensor_levels"  # eval run: JSON {env label: sensor level} (or the model's fields)
REPEATS_RUN = "prsa.repeats_run"  # eval run: JSON {env label: repeats run} (1 where copies)
GIT_COMMIT = "prsa.git_commit"
GIT_DIRTY = "prsa.git_dirty"
THREADS = "prsa.threads"
VERSIONS = "prsa.versions"  # JSON {package: version}
RESUMES = "prsa.resumes"  # how many times the run was resumed
RESUME_COMMITS = "prsa.resume_commits"  # JSON [[commit, dirty], ...]: the code each resume ran
CHECKPOINT_STEP = "prsa.checkpoint_step"
LAST_EVAL_SR = "prsa.last_eval_sr"  # SR of the latest periodic evaluation
STOPPED_BY = "prsa.stopped_by"  # signals that stopped a run (KILLED: resumable)
ERROR = "prsa.error"
SWEEP_WORKER_DIED = "prsa.sweep.worker_died"  # on a run whose worker died: why
SWEEP_ATTEMPTS = "prsa.sweep.attempts"  # on a sweep's run: attempts it took
SWEEP_SUPERSEDED = "prsa.sweep.superseded"  # on a run that could not resume: why, and by which run
BUNDLE_ORIGIN = "prsa.bundle.origin_run"  # an imported run: its id where it was first recorded
BUNDLE_SOURCE = "prsa.bundle.source"  # an imported run: the bundle file and its sha256
PARENT = "mlflow.parentRunId"
RUN_NAME = "mlflow.runName"

STALE_AFTER_ENV = "PRSA_STALE_AFTER_S"
MODEL_ARTIFACT = "model/final.pt"  # the final policy: uploaded last, so also the "done" marker
ATTEMPT_CLOCK_SLACK_S = 5.0  # [s] a run started this much before its attempt still belongs to it
