"""An episode's failure kind, read from the policy that drove it (through any deployment layers).

A policy that gave up (MoveBase with no plan: ``gave_up``, after its oscillation recovery ran
out: ``oscillated``) ends "lost" like one still trying at T_max; the kind tells them apart
(:func:`prsa_cli.env.metrics.failure_kind`). Fixed task lists and mission legs both use it.
"""

from __future__ import annotations

from typing import Any

from prsa_cli.env.metrics import EpisodeRecord, failure_kind


def _innermost(policy: Any) -> Any:
    """The policy under the deployment layers (shield, map guide: each keeps it as ``.policy``)."""
    seen = 0
    while hasattr(policy, "policy") and seen < 8:
        policy, seen = policy.policy, seen + 1
    return policy


def with_failure(record: EpisodeRecord, policy: Any) -> EpisodeRecord:
    """``record`` with its failure kind, from its outcome and whether ``policy`` gave up."""
    inner = _innermost(policy)
    gave_up = bool(getattr(inner, "gave_up", False))
    kind = failure_kind(record.outcome, gave_up, bool(getattr(inner, "oscillated", False)))
    return record.model_copy(update={"failure": kind})
