"""The navigation-policy contract every driver of the env implements.

A learned agent (``agents.trainer.AgentPolicy``), a planner (``planners.planner_policy``:
APF, MoveBase) and a deployment wrapper around either (``planners.map_guide.GuidedPolicy``,
``safety.ShieldedPolicy``) all drive an episode the same way, so one evaluation loop
(``evaluation.episodes.run_tasks``) runs them all.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class NavigationPolicy(Protocol):
    """``reset(env)`` at the start of every episode, then ``act(obs, env)`` at every step.

    ``act`` returns the action a in [-1, 1]^2 (float32) of eq. (13). ``env`` is the
    (wrapped) gymnasium env: a planner reads what it may know from ``env.unwrapped``; a
    learned policy reads only ``obs``. A policy that can give up (MoveBase) exposes
    ``give_up_reason: str | None``; the episode record then carries it as its note.
    """

    def reset(self, env: Any) -> None: ...

    def act(self, obs: NDArray[np.float32], env: Any) -> NDArray[Any]: ...
